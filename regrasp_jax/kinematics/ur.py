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

import math
from dataclasses import dataclass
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
from regrasp_jax.kinematics.opw import CloseCalls, and_, chain_reach, fit_closed_form, line_meet, ry, rz
from regrasp_jax.kinematics.terms import add, axis_rot, dot3, mul, snap
from regrasp_jax.tolerances import FAMILY_DETECT_REL, WRIST_SING, ik_tolerances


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


# --------------------------------------------------------------------------------------------------
# Fast UR verdicts: every joint as a (cos, sin) pair, only arithmetic, square roots and divisions per
# pose (the map's fused kernel, `maps.fused.cells_ur`).


@dataclass(frozen=True)
class URConstants:
    """Python-float UR constants of one arm (`IKParams`' fields, this family's meaning), folded into the
    fast kernel at trace time; constants within `terms.SNAP` of 0 or ±1 are snapped so that they fold.

    ``alpha[k] = sign_k·centre_k``: joint k is at the centre of its range exactly when θ_k = alpha[k],
    so its limit test reads cos(θ_k − alpha[k]) > cos(half range) (``limit_cos``); a joint whose range
    exceeds 2π has no test (``limited[k]`` False): `family.wrap_to_limits` puts every angle within π of
    the centre, where such a range leaves slack > 0. A range of exactly 2π fails only at centre ± π,
    where the cosine test fails too.
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    k: float  # |forearm|, joint 3 to where axes 4 and 5 meet (m)
    off2: float  # offsets[1]: the upper arm's direction at q = 0 (rad)
    ang3: float  # atan2(a2, c3): the forearm's direction at q = 0 (rad)
    beta: float
    gamma: float
    signs: tuple[float, ...]
    alpha: tuple[float, ...]
    limit_cos: tuple[float, ...]
    limited: tuple[bool, ...]
    centre0: float  # joint 1's range centre: θ1 where the shoulder is singular (b = 0, W on axis 1)
    lever: float  # m: the arm's length from joint 2's axis to the tool frame, the lever of every link
    model_error: float
    R_root_base: np.ndarray
    p_root_base: np.ndarray
    R_tool_flange: np.ndarray
    p_tool_flange: np.ndarray

    @staticmethod
    def of(P: IKParams) -> URConstants:
        """Fold a UR ``IKParams`` (concrete arrays) into Python floats."""
        f = lambda x: float(np.asarray(x))  # noqa: E731
        signs = np.asarray(P.signs, dtype=np.float64)
        offsets = np.asarray(P.offsets, dtype=np.float64)
        lo = np.asarray(P.lower, dtype=np.float64)
        hi = np.asarray(P.upper, dtype=np.float64)
        half = 0.5 * (hi - lo)
        alpha = signs * 0.5 * (lo + hi)
        return URConstants(
            a1=f(P.a1), a2=f(P.a2), b=f(P.b), c1=f(P.c1), c2=f(P.c2), c3=f(P.c3), c4=f(P.c4),
            k=math.hypot(f(P.a2), f(P.c3)), off2=float(offsets[1]), ang3=math.atan2(f(P.a2), f(P.c3)),
            beta=float(offsets[4]), gamma=float(offsets[5]),
            signs=tuple(float(v) for v in signs),
            alpha=tuple(float(v) for v in alpha),
            limit_cos=tuple(float(np.cos(min(h, np.pi))) for h in half),
            limited=tuple(bool(h <= np.pi) for h in half),
            centre0=float(0.5 * (lo[0] + hi[0])),
            lever=f(P.c2) + math.hypot(f(P.a2), f(P.c3)) + abs(f(P.c4)) + abs(f(P.b)) + abs(f(P.a1))
            + float(np.linalg.norm(np.asarray(P.p_tool_flange))),
            model_error=float(P.model_error),
            R_root_base=np.asarray(P.R_root_base, dtype=np.float64),
            p_root_base=np.asarray(P.p_root_base, dtype=np.float64),
            R_tool_flange=np.asarray(P.R_tool_flange, dtype=np.float64),
            p_tool_flange=np.asarray(P.p_tool_flange, dtype=np.float64),
        )  # fmt: skip


def _cs(t: float) -> tuple[float, float]:
    """(cos t, sin t) of a constant, snapped so that products by 0 and ±1 fold away."""
    return snap(math.cos(t)), snap(math.sin(t))


def _lin(*pairs):
    """Σ c·x over (constant c, term x) pairs, folding products by 0 and ±1 at trace time."""
    out: Any = 0.0
    for c, x in pairs:
        out = add(out, mul(snap(c), x))
    return out


class Slacks(CloseCalls):
    """`CloseCalls` that also records a sure failure: some test's slack below minus its tolerance.

    A branch that fails one test surely fails whatever its close calls say, so only ``undecided``
    (a close call and no sure failure) needs the reference. A test whose inputs are barely resolved
    (the wrist near its singularity) has a tolerance wide enough to make it a close call.
    """

    def __init__(self, band: float | None):
        super().__init__(band)
        self.sure: Any = False

    def copy(self) -> Slacks:
        out = Slacks(self.band)
        out.flag, out.sure = self.flag, self.sure
        return out

    def slack(self, x, tol: Any = None):
        """Record slack x (> 0 passes) and return the test's verdict; ``tol``: the test's own close band
        (per cell; None: ``band``), farther than which from 0 its float slack has the exact one's sign."""
        if self.band is not None:
            t = self.band if tol is None else tol
            near = jnp.abs(x) < t
            self.flag = near if self.flag is False else self.flag | near
            fail = x < -t
            self.sure = fail if self.sure is False else self.sure | fail
        return x > 0

    @property
    def undecided(self) -> Any:
        """Close call and no sure failure (bool terms, or False)."""
        if self.flag is False or self.sure is False:
            return self.flag
        return self.flag & ~self.sure


def _tol(close: Slacks, roundoff: float, gain):
    """A test's close band: ``close.band`` plus its round-off bound ``roundoff`` × ``gain`` (None: the band)."""
    if close.band is None or roundoff <= 0.0:
        return None
    return close.band + roundoff * gain


def ur_limit_ok(K: URConstants, k: int, c, s, close: Slacks | None = None, tol: Any = None):
    """Joint k (model angle θ_k with cosine c, sine s) strictly inside its limits; True for > 2π ranges.

    ``tol``: the close band of the slack (cosine units), as `Slacks.slack`."""
    if not K.limited[k]:
        return True
    slack = ur_limit_slack(K, k, c, s)
    return slack > 0 if close is None else close.slack(slack, tol)


def ur_limit_slack(K: URConstants, k: int, c, s):
    """cos(θ_k − centre) − cos(half range) of joint k (> 0 inside its limits; cosine units)."""
    ca, sa = _cs(K.alpha[k])
    return add(_lin((ca, c), (sa, s)), -K.limit_cos[k])


def ur_trig_shoulder(
    K: URConstants, R_bt, p_bt, sigma, close: Slacks, roundoff: float = 0.0
) -> dict[str, Any]:
    """θ1 of one shoulder branch (σ = +1 front, −1 back; a traced scalar or a float) as (cos, sin).

    ``R_bt`` 3x3 and ``p_bt`` 3 nested lists of equally shaped arrays: T_base_tool (the tool at W).
    θ1 = atan2(w_y, w_x) − atan2(b, σ r), r = √(ρ² − b²): cos θ1 = (σ r w_x + b w_y)/ρ², sin θ1 =
    (σ r w_y − b w_x)/ρ². Returns ``c1``, ``s1``, ``ok`` (reachable: ρ² > b², joint 1 inside its
    limits; ``close`` records the slacks, joint 1's within the band plus ``roundoff`` × gain, as
    `ur_trig_variant`), ``Q`` = Rz(−θ1) R_bt (rows) and ``gain`` = 1 + |b|/r, the factor by which θ1
    multiplies the pose's round-off.
    """
    wx, wy, _ = p_bt
    dtype = wx.dtype
    tiny = jnp.asarray(TINY, dtype=dtype)
    rho2 = wx * wx + wy * wy
    h = rho2 - K.b * K.b
    r = jnp.sqrt(jnp.maximum(h, tiny))
    degenerate = rho2 <= tiny
    inv = 1.0 / jnp.where(degenerate, 1.0, rho2)
    c1 = (sigma * r * wx + K.b * wy) * inv
    s1 = (sigma * r * wy - K.b * wx) * inv
    if K.b != 0.0:
        ok: Any = close.slack(h)  # the sign of the reference's √ρ² − |b| (m²)
    else:  # W on joint 1's axis: the reference puts joint 1 at its range's centre (`safe_atan2`)
        cc, sc = _cs(K.centre0)
        c1 = jnp.where(degenerate, sigma * cc, c1)
        s1 = jnp.where(degenerate, sigma * sc, s1)
        ok = True
        if close.band is not None:  # the convention's verdicts are left to the reference
            close.flag = close.flag | (rho2 < close.band * close.band)
    gain = 1.0 + abs(K.b) / r
    ok = and_(ok, ur_limit_ok(K, 0, c1, s1, close, _tol(close, roundoff, gain)))
    R = R_bt
    Q = [
        [c1 * R[0][j] + s1 * R[1][j] for j in range(3)],
        [c1 * R[1][j] - s1 * R[0][j] for j in range(3)],
        [R[2][j] for j in range(3)],
    ]
    return {"c1": c1, "s1": s1, "ok": ok, "Q": Q, "gain": gain}


def ur_trig_variant(
    K: URConstants,
    p_bt,
    shoulder: dict[str, Any],
    w,
    close: Slacks,
    roundoff: float = 0.0,
    roundoff_m: float = 0.0,
) -> dict[str, Any]:
    """The UR closed form for one shoulder (``shoulder``: `ur_trig_shoulder`, ``close`` its slacks) and
    wrist (w = +1, −1): both elbow branches, every joint as a normalised (cos, sin) pair, no atan2.

    Returns ``valid``: 2 bools (elbow 0, 1: branch 4·wrist + 2·shoulder + elbow, as `ur_branch_terms`):
    reachable and strictly inside every joint limit, the sign of `ur_kernel`'s margin, FK check
    excluded (the closed form is exact; see `maps.fused.cells_ur`); ``trig``: per elbow six (cos, sin)
    pairs of the model angles θ; ``undecided``: per elbow, some IK test within its tolerance of its
    threshold and none beyond it on the failing side; ``gain``: the factor by which the angles
    multiply the pose's round-off (the largest, θ2–θ4's: the same for both elbows); ``joint_gains``:
    the six angles' own gains, as their limit tests' tolerances use them (θ1 … θ6); ``sin_wrist``:
    |sin(θ5 − γ)|.

    Each test's tolerance is ``close.band`` plus its round-off bound: ``roundoff`` (cosine units) or
    ``roundoff_m`` (m) times the gain of the angles it reads, (1 + |b|/r) (θ1, θ5) × (1 + 1/|sin(θ5 −
    γ)|) (θ6, θ234 divide by it; the reach) × (1 + 1/|sin e|) (θ2, θ3, θ4: the elbow angle e comes
    through an acos, θ2 moves by the 4-5 point's error over c2 sin e). The constants are the measured
    float32 error over the gain times a safety factor (`maps.fused.UR_ROUNDOFF`), so a slack farther
    than its tolerance from 0 has the float64 slack's sign: such a test is decided, the others are
    close calls. Near a singularity the gain, and with it the tolerance, grows without bound: every
    test reading its angles is a close call there, unless a test that does not read them fails surely.
    """
    wx, wy, wz = p_bt
    dtype = wx.dtype
    tiny = jnp.asarray(TINY, dtype=dtype)
    c1, s1, Q = shoulder["c1"], shoulder["s1"], shoulder["Q"]
    cb, sb = _cs(K.beta)
    cg, sg = _cs(K.gamma)
    u6 = (snap(sg * cb), cg, snap(-sg * sb))
    # θ5: axis 6's component along y is kept by joints 2-4; a = Qᵀ y in the basis (u6, u5, u6 × u5)
    av = Q[1]
    vy = _lin((u6[0], av[0]), (u6[1], av[1]), (u6[2], av[2]))
    a1_ = _lin((sb, av[0]), (cb, av[2]))
    a2_ = _lin((-sg, av[1]), (cg * cb, av[0]), (-cg * sb, av[2]))
    s_wrist = jnp.sqrt(jnp.maximum(a1_ * a1_ + a2_ * a2_, tiny))
    n5 = 1.0 / jnp.sqrt(s_wrist * s_wrist + vy * vy)
    cd, sd = vy * n5, w * s_wrist * n5  # θ5 − γ
    c5, s5 = _lin((cg, cd), (-sg, sd)), _lin((cg, sd), (sg, cd))
    # θ6 = w·π/2 − atan2(a2, a1)
    inv_s = 1.0 / s_wrist
    c6, s6 = w * a2_ * inv_s, w * a1_ * inv_s
    # θ234: Ry(θ234) = M = Q (R5 R6)ᵀ, read as the reference does, (M00 + M22, M02 − M20): a target off
    # the model by round-off (an URDF's FK within `FAMILY_VERIFY_TOL` of it) makes M no exact Ry, and
    # another reading of it would differ by that, amplified near the elbow's singularity
    R5 = axis_rot((sb, 0.0, cb), c5, s5)
    R6 = axis_rot(u6, c6, s6)
    col6 = [(R6[0][n], R6[1][n], R6[2][n]) for n in range(3)]
    N0, N2 = ([dot3(R5[r], col6[n]) for n in range(3)] for r in (0, 2))  # rows 0, 2 of R5 R6
    x234 = add(dot3(Q[0], N0), dot3(Q[2], N2))
    y234 = add(dot3(Q[0], N2), -dot3(Q[2], N0))
    n234 = 1.0 / jnp.sqrt(jnp.maximum(x234 * x234 + y234 * y234, tiny))
    c234, s234 = x234 * n234, y234 * n234
    g1 = shoulder["gain"]
    gain = g1 * (1.0 + 1.0 / s_wrist)  # θ6, θ234 and what follows from them
    if close.band is not None and roundoff > 0.0:
        # where the reference may take its wrist's convention (|sin| below WRIST_SING, ×100 for its
        # own reading of the sine) θ6 and θ234 are not this kernel's: every test after them is a close call
        gain = jnp.where(s_wrist < 100.0 * WRIST_SING + roundoff * g1, jnp.inf, gain)
    cl = close.copy()
    ok = and_(shoulder["ok"], ur_limit_ok(K, 4, c5, s5, cl, _tol(cl, roundoff, g1)))
    ok = and_(ok, ur_limit_ok(K, 5, c6, s6, cl, _tol(cl, roundoff, gain)))
    # θ2, θ3: planar 2R from joint 2's axis to where axes 4 and 5 meet
    sp, cp = _lin((cb, s234), (sb, c234)), _lin((cb, c234), (-sb, s234))  # sin, cos(θ234 + β)
    dx = c1 * wx + s1 * wy - K.a1 - K.c4 * sp
    dz = wz - K.c1 - K.c4 * cp
    D2 = dx * dx + dz * dz
    D = jnp.sqrt(jnp.maximum(D2, tiny))
    tol_d = _tol(cl, roundoff_m, gain)
    reach_ok = cl.slack(K.c2 + K.k - D, tol_d) & cl.slack(D - abs(K.c2 - K.k), tol_d)
    ok = and_(ok, reach_ok)
    g = jnp.clip((D2 - K.c2 * K.c2 - K.k * K.k) * (1.0 / (2.0 * K.c2 * K.k)), -1.0, 1.0)
    se = jnp.sqrt(jnp.maximum(1.0 - g * g, tiny))
    cA, sA = _cs(K.off2 - K.ang3)
    co, so = _cs(K.off2)
    valid: list[Any] = []
    trig: list[Any] = []
    undecided: list[Any] = []
    gain_e = gain * (1.0 + 1.0 / se)
    tol_e = _tol(cl, roundoff, gain_e)
    for e in (1.0, -1.0):  # elbow 0, 1: θ3 = off2 − ang3 ± the elbow angle
        cle = cl.copy()
        ese = e * se
        c3, s3 = _lin((cA, g), (-sA, ese)), _lin((sA, g), (cA, ese))
        ux = K.c2 * so + K.k * _lin((so, g), (co, ese))
        uz = K.c2 * co + K.k * _lin((co, g), (-so, ese))
        x2, y2 = dz * uz + dx * ux, dx * uz - dz * ux  # θ2 = atan2(dx, dz) − atan2(ux, uz)
        n2 = 1.0 / jnp.sqrt(jnp.maximum(x2 * x2 + y2 * y2, tiny))
        c2_, s2_ = x2 * n2, y2 * n2
        c23, s23 = c2_ * c3 - s2_ * s3, s2_ * c3 + c2_ * s3
        c4_, s4_ = c234 * c23 + s234 * s23, s234 * c23 - c234 * s23
        v = and_(ok, ur_limit_ok(K, 1, c2_, s2_, cle, tol_e))
        v = and_(v, ur_limit_ok(K, 2, c3, s3, cle, tol_e))
        v = and_(v, ur_limit_ok(K, 3, c4_, s4_, cle, tol_e))
        valid.append(v)
        trig.append(((c1, s1), (c2_, s2_), (c3, s3), (c4_, s4_), (c5, s5), (c6, s6)))
        undecided.append(cle.undecided)
    return {
        "valid": valid,
        "trig": trig,
        "undecided": undecided,
        "gain": gain_e,
        "joint_gains": (g1, gain_e, gain_e, gain_e, g1, gain),
        "sin_wrist": s_wrist,
    }


def ur_trig(
    K: URConstants,
    R_bt,
    p_bt,
    band: float | None = None,
    roundoff: float = 0.0,
    roundoff_m: float = 0.0,
) -> dict[str, Any]:
    """All 8 UR branches of `ur_trig_variant` for a batch of poses T_base_tool (terms as there).

    Returns ``valid`` (8 bools) and ``trig`` (8 × six (cos, sin) pairs of θ) in `ur_branch_terms`'
    branch order, ``close`` (8 bools, or False without a ``band``: `ur_trig_variant`'s ``undecided``)
    and ``gain`` (8 arrays: the angles' gain on the pose's round-off).
    """
    valid: list[Any] = [None] * 8
    trig: list[Any] = [None] * 8
    close: list[Any] = [None] * 8
    gain: list[Any] = [None] * 8
    for sh, sigma in ((0, 1.0), (1, -1.0)):
        cl = Slacks(band)
        S = ur_trig_shoulder(K, R_bt, p_bt, sigma, cl, roundoff)
        for wr, w in ((0, 1.0), (1, -1.0)):
            res = ur_trig_variant(K, p_bt, S, w, cl, roundoff, roundoff_m)
            for el in range(2):
                b = 4 * wr + 2 * sh + el
                valid[b], trig[b], close[b] = res["valid"][el], res["trig"][el], res["undecided"][el]
                gain[b] = res["gain"]
    return {"valid": valid, "trig": trig, "close": close, "gain": gain}


def ur_joint_trig(K: URConstants, k: int, c, s):
    """(cos, sin) of URDF joint q_k = sign_k θ_k from those of the model angle θ_k."""
    return c, (s if K.signs[k] > 0 else -s)
