"""The UR family: the closed form of 6R arms with three parallel middle axes and an offset wrist (8 branches).

The arms of Universal Robots (UR3/5/10/16, e-Series) and their kin: joint 1 ⟂ joint 2, joints 2, 3, 4
parallel, joint 5 ⟂ joint 4 and meeting it, joint 6 ⟂ joint 5 and meeting it; no spherical wrist. The
solution is the classic one (Hawkins 2013, "Analytic inverse kinematics for the Universal Robots
UR-5/UR-10 arms"; Andersen's ``ur_kinematics``), written from the chain's axes at q = 0 in product-of-
exponentials form rather than from DH parameters, so that any URDF (rpy joint origins, any zero pose)
of such an arm is accepted:

- the point W where axes 5 and 6 meet moves with joints 1–4 only; joints 2–4 keep its height along
  their common axis, so θ1 is the shoulder angle that puts W at that height (``b``; UR's d4);
- joint 6's axis moves with joints 1–5; joints 2–4 keep its component along their axis: θ5 = γ ± acos;
- θ6 turns the axis of joints 2–4 back into place; the rotation left is Ry(θ2 + θ3 + θ4);
- W minus the forearm's wrist offset (d5) is where axis 4 meets axis 5: a planar 2R problem for θ2, θ3.

Parameters in `IKParams` (OPW-named fields, this family's meaning; B = base frame: origin on axis 1,
z = axis 1, y = axis 2 at q = 0; the "tool" frame sits at W (q = 0) with B's orientation)::

    a1, c1     joint 2's axis in B's x-z plane (m)
    b          W's y coordinate in B (m): the summed offsets along axes 2-4 (UR's d4)
    c2         upper arm: |joint 2 → joint 3| in the x-z plane (m) (UR's |a2|)
    offsets[1] its direction at q = 0, atan2(x, z) (rad)
    a2, c3     forearm: joint 3 → meeting point of axes 4 and 5, (x, z) in B at q = 0 (m) (UR's a3)
    c4         meeting point of axes 4 and 5 → W along axis 5 (m, signed) (UR's d5)
    offsets[4] β: axis 5 at q = 0 is (sin β, 0, cos β) in B (rad)
    offsets[5] γ: axis 6 at q = 0 is cos γ·y + sin γ·(y × axis 5) in B (rad)
    signs      (1, 1, s3, s4, 1, 1): axis k of joints 3, 4 is s_k·y in B
    R/p_root_base, R/p_tool_flange: as in OPW (`kinematics.family`); UR's d6 is in T_tool_flange.

Joint angles: q1 = θ1, q2 = θ2, q3 = s3 θ3, q4 = s4 θ4, q5 = θ5, q6 = θ6 (θ5, θ6 about axes 5, 6 at
q = 0). Branch order as OPW (`kinematics.opw`): index = 4 wrist + 2 shoulder + elbow.

Conventions at singularities (never NaN):
- wrist (axis 6 parallel to axes 2–4, sin(θ5 − γ) ≈ 0): joints 2–4 and 6 share one rotation and θ234
  moves the forearm's wrist offset about W; θ234 puts the meeting point of axes 4 and 5 as near the
  middle of the elbow's reachable annulus as it can (the two wrist branches: the two such points), θ6
  takes the rest of the rotation;
- shoulder (W on the cylinder of radius |b| about axis 1): both shoulder branches meet; inside it the
  target is unreachable (reach slack < 0); with b = 0 and W on axis 1, joint 1 at its range's centre;
- reach limit (elbow stretched or folded): the acos arguments are clipped, the reach slack is ≤ 0.

Validity and margins: `family.finish` (reachable, inside the limits, FK(q) = T), margins as OPW's:
min(reach slack / c2, joint-limit slack) in rad.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.kinematics.chain import Chain, chain_fk_numpy
from regrasp_jax.kinematics.family import (
    TINY,
    IKFamily,
    IKParams,
    base_tool_terms,
    closed_form_result,
    safe_acos,
    safe_atan2,
    safe_sqrt,
    wrap_to_limits,
)
from regrasp_jax.kinematics.opw import chain_reach, fit_closed_form, line_meet, ry, rz
from regrasp_jax.tolerances import FAMILY_DETECT_REL, ik_tolerances


def axis_rot_numpy(u: np.ndarray, t: float) -> np.ndarray:
    """Rotation by t (rad) about the unit axis u (Rodrigues)."""
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def wrist_axes(beta: float, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Axes 5 and 6 at q = 0 in B from their angles β, γ (see the module docstring)."""
    u5 = np.array([np.sin(beta), 0.0, np.cos(beta)])
    y = np.array([0.0, 1.0, 0.0])
    return u5, np.cos(gamma) * y + np.sin(gamma) * np.cross(y, u5)


def ur_fk_numpy(p: dict[str, Any], theta: np.ndarray) -> np.ndarray:
    """T_base_tool (4, 4) of the UR model for angles θ (6,); tool = W with B's orientation at θ = 0."""
    u5, u6 = wrist_axes(p["offsets"][4], p["offsets"][5])
    t23, t234 = theta[1] + theta[2], theta[1] + theta[2] + theta[3]
    ang3 = np.arctan2(p["a2"], p["c3"])
    k = np.hypot(p["a2"], p["c3"])
    off2 = p["offsets"][1]
    x = p["a1"] + p["c2"] * np.sin(theta[1] + off2) + k * np.sin(t23 + ang3)
    z = p["c1"] + p["c2"] * np.cos(theta[1] + off2) + k * np.cos(t23 + ang3)
    w = np.array([x, p["b"], z]) + p["c4"] * (ry(t234) @ u5)
    T = np.eye(4)
    T[:3, :3] = rz(theta[0]) @ ry(t234) @ axis_rot_numpy(u5, theta[4]) @ axis_rot_numpy(u6, theta[5])
    T[:3, 3] = rz(theta[0]) @ w
    return T


def derive_ur(chain: Chain) -> tuple[dict[str, Any] | None, str]:
    """UR parameters of a chain from its joint axes at q = 0, or (None, why not, in numbers).

    Axes count as orthogonal / parallel / meeting within `FAMILY_DETECT_REL` (rad, and that fraction of
    the reach in m), as `opw.derive_opw` does; `build_ur` then measures the model against the URDF.
    """
    tol = FAMILY_DETECT_REL
    meet_tol = FAMILY_DETECT_REL * chain_reach(chain)
    frames, T_root_flange0 = chain_fk_numpy(chain, np.zeros(6))
    u = [f[:3, :3] @ np.asarray(chain.axes[k]) for k, f in enumerate(frames)]
    pts = [f[:3, 3] for f in frames]
    if abs(u[0] @ u[1]) > tol:
        return None, f"joint axes 1 and 2 are not orthogonal (cos = {u[0] @ u[1]:.3g}, tolerance {tol:g})"
    for k in (2, 3):
        sin = float(np.linalg.norm(np.cross(u[1], u[k])))
        if sin > tol:
            return None, f"joint axes 2 and {k + 1} are not parallel (sin = {sin:.3g}, tolerance {tol:g})"
    for i, j in ((3, 4), (4, 5)):
        if abs(u[i] @ u[j]) > tol:
            return None, (
                f"joint axes {i + 1} and {j + 1} are not orthogonal (cos = {u[i] @ u[j]:.3g}, tolerance {tol:g})"
            )
    W45, miss45 = line_meet(pts[3:5], u[3:5])
    W, miss56 = line_meet(pts[4:6], u[4:6])
    for (i, j), miss in (((4, 5), miss45), ((5, 6), miss56)):
        if miss > meet_tol:
            return None, (
                f"joint axes {i} and {j} do not meet (off by {miss:.3g} m, more than {tol:g} of the reach, "
                f"{meet_tol:.3g} m)"
            )
    z_b, y_b = u[0], u[1]
    x_b = np.cross(y_b, z_b)
    R_root_base = np.stack([x_b, y_b, z_b], axis=1)
    O = pts[0] + (-(pts[0]) @ z_b) * z_b
    B = lambda x: R_root_base.T @ (x - O)  # noqa: E731
    u5_b, u6_b = R_root_base.T @ u[4], R_root_base.T @ u[5]
    c4 = float((W - W45) @ u[4])
    W45 = W - c4 * u[4]  # on axis 5 exactly: c4 is then the offset along it
    j2, j3, w45, w = B(pts[1]), B(pts[2]), B(W45), B(W)
    v2, v3 = j3 - j2, w45 - j3
    c2 = float(np.hypot(v2[0], v2[2]))
    if c2 < 1e-6 or np.hypot(v3[0], v3[2]) < 1e-6:
        return None, "upper arm or forearm of zero length"
    beta = float(np.arctan2(u5_b[0], u5_b[2]))
    gamma = float(np.arctan2(u6_b @ np.cross([0.0, 1.0, 0.0], u5_b), u6_b[1]))
    offsets = np.array([0.0, float(np.arctan2(v2[0], v2[2])), 0.0, 0.0, beta, gamma])
    p: dict[str, Any] = dict(
        a1=float(j2[0]), a2=float(v3[0]), b=float(w[1]), c1=float(j2[2]), c2=c2, c3=float(v3[2]), c4=c4
    )
    # snap round-off (cos(π/2) = 6e-17) so that reports see exact zeros
    p["offsets"] = np.where(np.abs(offsets) < 1e-12, 0.0, offsets)
    p["signs"] = np.array([1.0, 1.0, np.sign(u[2] @ y_b), np.sign(u[3] @ y_b), 1.0, 1.0])
    T_root_base = np.eye(4)
    T_root_base[:3, :3], T_root_base[:3, 3] = R_root_base, O
    p["T_root_base"] = T_root_base
    p["T_tool_flange"] = np.linalg.inv(T_root_base @ ur_fk_numpy(p, np.zeros(6))) @ T_root_flange0
    return p, ""


def theta_of_q(p: dict[str, Any], q: np.ndarray) -> np.ndarray:
    """The model's angles θ (6,) of URDF joints q (6,) rad."""
    return np.asarray(p["signs"]) * q


def build_ur(chain: Chain, lower: np.ndarray, upper: np.ndarray) -> tuple[IKParams | None, str]:
    """UR parameters of a chain, verified by FK on random q inside the limits; or (None, why not)."""
    p, reason = derive_ur(chain)
    if p is None:
        return None, f"not a UR-type arm: {reason}"
    return fit_closed_form(
        "ur",
        chain,
        lower,
        upper,
        p,
        lambda q: p["T_root_base"] @ ur_fk_numpy(p, theta_of_q(p, q)) @ p["T_tool_flange"],
    )


def _rot_entries(ux, uy, uz, c, s):
    """Rodrigues' rotation about the (constant) unit axis (ux, uy, uz) by (cos, sin), 3x3 nested list."""
    v = 1.0 - c
    return [
        [c + ux * ux * v, ux * uy * v - uz * s, ux * uz * v + uy * s],
        [uy * ux * v + uz * s, c + uy * uy * v, uy * uz * v - ux * s],
        [uz * ux * v - uy * s, uz * uy * v + ux * s, c + uz * uz * v],
    ]


def ur_branch_terms(P: IKParams, R_base_tool: Any, p_base_tool: Any, b: Any, dtype: Any) -> dict[str, Any]:
    """The UR closed form, elementwise: model angles θ (6 terms) rad, reach slack (m), |sin(θ5 − γ)|.

    ``R_base_tool`` (3 x 3 terms) and ``p_base_tool`` (3 terms): T_base_tool as scalars or arrays of one
    shape; ``b``: the branch index 4 wrist + 2 shoulder + elbow (int32 terms that broadcast with them:
    the 8 branches at once, or one branch of a traced index).
    """
    shoulder_back = ((b >> 1) & 1) == 1
    wrist_sign = 1.0 - 2.0 * ((b >> 2) & 1).astype(dtype)
    elbow_sign = 1.0 - 2.0 * (b & 1).astype(dtype)
    Rbt = R_base_tool
    wx, wy, wz = p_base_tool
    rr = range(3)
    centre = 0.5 * (P.lower + P.upper)
    beta, gamma = P.offsets[4], P.offsets[5]
    sb_, cb_ = jnp.sin(beta), jnp.cos(beta)
    # axis 5 = (sβ, 0, cβ); y × axis 5 = (cβ, 0, -sβ); axis 6 = cγ y + sγ (y × axis 5)
    u6 = (jnp.sin(gamma) * cb_, jnp.cos(gamma), -jnp.sin(gamma) * sb_)
    _, _, sing_eps = ik_tolerances(dtype)

    # θ1: W at height b along the (turned) axis of joints 2-4
    rho2 = wx * wx + wy * wy
    r = safe_sqrt(rho2 - P.b * P.b)
    rho_slack = safe_sqrt(rho2) - jnp.abs(P.b)
    phi = safe_atan2(wy, wx, centre[0])
    th1_front, th1_back = phi - safe_atan2(P.b, r, 0.0), phi - safe_atan2(P.b, -r, jnp.pi)
    t1 = jnp.where(shoulder_back, th1_back, th1_front)
    c1, s1 = jnp.cos(t1), jnp.sin(t1)
    # Q = Rz(-θ1) R_base_tool = Ry(θ234) Rot5 Rot6, rows of terms
    Q = [
        [c1 * Rbt[0][j] + s1 * Rbt[1][j] for j in rr],
        [c1 * Rbt[1][j] - s1 * Rbt[0][j] for j in rr],
        [Rbt[2][j] + 0.0 * t1 for j in rr],
    ]
    # θ5: axis 6's component along y is kept by joints 2-4: cos(θ5 - γ) = (Q u6)_y = a·u6 with a = Qᵀ y;
    # sin(θ5 - γ) = ±|a ⟂ u6|, read in the basis e1 = u5, e2 = u6 × u5 of the plane ⟂ u6 (first-order
    # accurate near the singularity, where 1 - cos² would lose half the digits)
    sg, cg = jnp.sin(gamma), jnp.cos(gamma)
    av = [Q[1][j] for j in rr]
    vy = sum(av[j] * u6[j] for j in rr)
    a1_ = av[0] * sb_ + av[2] * cb_
    a2_ = -sg * av[1] + cg * (av[0] * cb_ - av[2] * sb_)
    s_wrist = safe_sqrt(a1_ * a1_ + a2_ * a2_)
    t5 = gamma + wrist_sign * jnp.arctan2(s_wrist, vy)
    sing = s_wrist < sing_eps
    c5, s5 = jnp.cos(t5), jnp.sin(t5)
    # θ6: Rot(u6, -θ6) b = a with b = Rot(u5, -θ5) y, whose part ⟂ u6 is (0, sin(θ5 - γ)) in (e1, e2)
    t6_reg = wrist_sign * (0.5 * jnp.pi) - safe_atan2(
        jnp.where(sing, 0.0, a2_), jnp.where(sing, 1.0, a1_), 0.0
    )
    t6_reg = jnp.where(sing, 0.0, t6_reg)
    # Ry(θ234) = Q (Rot5 Rot6)ᵀ
    R5 = _rot_entries(sb_, 0.0, cb_, c5, s5)
    R6 = _rot_entries(u6[0], u6[1], u6[2], jnp.cos(t6_reg), jnp.sin(t6_reg))
    N = [[sum(R5[i][m] * R6[m][j] for m in rr) for j in rr] for i in rr]
    M = lambda i, j: sum(Q[i][m] * N[j][m] for m in rr)  # noqa: E731
    t234_reg = safe_atan2(M(0, 2) - M(2, 0), M(0, 0) + M(2, 2), 0.0)
    # Wrist singular: joints 2, 3, 4 and 6 are parallel, θ234 + θ6 is fixed and θ234 turns the forearm's
    # offset c4 about W. Convention: the θ234 that puts where axes 4 and 5 meet at the distance
    # max(c2, k) from joint 2's axis (the middle of the 2R's reachable annulus) or as near it as the
    # circle of radius |c4| about W allows; the wrist branches take the two such points.
    k = jnp.sqrt(P.a2 * P.a2 + P.c3 * P.c3)
    wpx, wpz = c1 * wx + s1 * wy - P.a1, wz - P.c1
    Dw = safe_sqrt(wpx * wpx + wpz * wpz)
    c4a = jnp.abs(P.c4)
    D_aim = jnp.clip(jnp.maximum(P.c2, k), jnp.abs(Dw - c4a), Dw + c4a)
    alpha = safe_acos((Dw * Dw + c4a * c4a - D_aim * D_aim) / jnp.maximum(2.0 * c4a * Dw, TINY))
    ang_e = safe_atan2(wpx, wpz, 0.0) + wrist_sign * alpha  # direction of c4·axis 5
    t234_sing = ang_e + jnp.where(P.c4 >= 0, 0.0, jnp.pi) - beta
    # θ6 = the angle about axis 6 of Z = Rot5ᵀ Ry(θ234)ᵀ Q
    cs, ss = jnp.cos(t234_sing), jnp.sin(t234_sing)
    Y = [[cs * Q[0][j] - ss * Q[2][j] for j in rr], Q[1], [ss * Q[0][j] + cs * Q[2][j] for j in rr]]
    Z = [[sum(R5[m][i] * Y[m][j] for m in rr) for j in rr] for i in rr]
    vee = (Z[2][1] - Z[1][2], Z[0][2] - Z[2][0], Z[1][0] - Z[0][1])
    t6_sing = safe_atan2(sum(u6[j] * vee[j] for j in rr), Z[0][0] + Z[1][1] + Z[2][2] - 1.0, 0.0)
    t6 = jnp.where(sing, t6_sing, t6_reg)
    t234 = jnp.where(sing, t234_sing, t234_reg)
    # θ2, θ3: planar 2R from joint 2's axis to where axes 4 and 5 meet (x-z plane of the turned base)
    dx = c1 * wx + s1 * wy - P.a1 - P.c4 * jnp.sin(t234 + beta)
    dz = wz - P.c1 - P.c4 * jnp.cos(t234 + beta)
    D2 = dx * dx + dz * dz
    D = safe_sqrt(D2)
    k2 = P.a2 * P.a2 + P.c3 * P.c3
    off2 = P.offsets[1]
    ang3 = jnp.arctan2(P.a2, P.c3)
    elbow = safe_acos((D2 - P.c2 * P.c2 - k2) / (2.0 * P.c2 * k))
    t3 = off2 - ang3 + elbow_sign * elbow
    ux = P.c2 * jnp.sin(off2) + k * jnp.sin(ang3 + t3)
    uz = P.c2 * jnp.cos(off2) + k * jnp.cos(ang3 + t3)
    t2 = safe_atan2(dx, dz, 0.0) - safe_atan2(ux, uz, 0.0)
    t4 = t234 - t2 - t3
    reach = jnp.minimum(P.c2 + k - D, D - jnp.abs(P.c2 - k))  # m
    return dict(theta=[t1, t2, t3, t4, t5, t6], reach=jnp.minimum(reach, rho_slack), sin_wrist=s_wrist)


def ur_branches(
    P: IKParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"]
) -> dict[str, Array]:
    """All 8 UR branches for one pose: q (8, 6) rad, reach_slack (8,) rad, joint_slack (8, 6) rad,
    sin_wrist (8,) = |sin(θ5 − γ)| (0 at the wrist singularity)."""
    Rbt, w = base_tool_terms(P, R_root_flange, p_root_flange)
    br = ur_branch_terms(P, Rbt, w, jnp.arange(8, dtype=jnp.int32), jnp.asarray(p_root_flange).dtype)
    lo, hi = P.lower, P.upper
    theta = jnp.stack(jnp.broadcast_arrays(*br["theta"]), axis=-1)  # (8, 6)
    q = wrap_to_limits(P.signs[None, :] * theta, lo, hi)
    joint_slack = jnp.minimum(q - lo[None, :], hi[None, :] - q)
    return dict(
        q=q,
        reach_slack=br["reach"] / P.reach_scale,
        joint_slack=joint_slack,
        sin_wrist=br["sin_wrist"],
    )


def ur_kernel(
    P: IKParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"]
) -> tuple[Float[Array, "8 6"], Bool[Array, " 8"], Float[Array, " 8"]]:
    """UR IK for one pose: q (8, 6) rad, valid (8,), margin (8,) rad (> 0 exactly where valid)."""
    return closed_form_result(P, ur_branches(P, R_root_flange, p_root_flange), R_root_flange, p_root_flange)


FAMILY = IKFamily("ur", 8, build_ur, ur_kernel, ur_branch_terms)
