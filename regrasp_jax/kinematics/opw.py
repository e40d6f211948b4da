"""The OPW family: the closed form of ortho-parallel 6R arms with a spherical wrist (all 8 branches).

OPW = Brandstötter, Angerer & Hofbaur 2014, "An analytical solution of the inverse kinematics problem of
industrial serial manipulators with an ortho-parallel basis and a spherical wrist". Our OPW model, in the
OPW base frame (z = joint 1 axis, y = joint 2 axis at θ1 = 0)::

    T_base_tool(θ) = Rz(θ1) Trans(a1, b, c1) Ry(θ2) Trans(0, 0, c2) Ry(θ3) Trans(a2, 0, c3)
                     Rz(θ4) Ry(θ5) Rz(θ6) Trans(0, 0, c4),      θ_i = sign_i q_i + offset_i,

and ``T_root_flange = T_root_base T_base_tool T_tool_flange``. Its parameters are derived from the URDF's
chain at q = 0 and verified by FK on random q (`build_ik_params`).

Branch order (the paper's): index = 4 wrist + 2 shoulder + elbow; shoulder 0 = "front" (wrist on the
+x side of the shoulder), elbow 0 = θ3 + atan2(a2, c3) > 0, wrist 0 = θ5 ≥ 0 in OPW terms.

Conventions at singularities (never NaN):
- wrist (sin θ5 ≈ 0): joint 4 is put at the centre of its range (q4 = 0 for symmetric limits), joint 6
  takes the whole rotation about the aligned axes (the other wrist branch adds π to θ4 and θ6);
- shoulder (b = 0 and the wrist centre on the joint 1 axis): joint 1 at the centre of its range.

Validity of a branch = reachable AND inside the joint limits AND FK(q) matches the target (IK_POS_TOL m,
IK_ROT_TOL on rotation-matrix entries; looser for float32). A joint whose range is wider than 2π gets the
in-range representative closest to the centre of its range.

Margins (rad; > 0 exactly where valid): the min of (a) the reach slack, i.e. how far (m) the
shoulder-to-wrist length s is inside its feasible interval [|c2 - k|, c2 + k] (the ends are where the
acos arguments reach ±1), and for b ≠ 0 the slack ρ - |b| of the sqrt argument, both divided by the
reach scale c2 so that a metre of slack reads as the elbow rotation that would use it up; (b) the
joint-limit slack of every joint. Kinks: where the min switches, at the angle wrap of a joint
(centre ± π), and at the wrist singularity (θ4, θ6 jump there); gradients stay finite at all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from regrasp_jax.kinematics.chain import Chain, chain_fk_numpy
from regrasp_jax.kinematics.family import (
    TINY,
    IKFamily,
    IKParams,
    base_tool_terms,
    closed_form_result,
    make_params,
    safe_acos,
    safe_atan2,
    safe_sqrt,
    wrap_to_limits,
)
from regrasp_jax.tolerances import FAMILY_DETECT_REL, FAMILY_VERIFY_TOL, ik_tolerances

# Gauss-Newton steps after the closed form of an arm whose URDF misses the ideal family by round-off.
POLISH_STEPS = 5


def rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def opw_fk_numpy(p: dict[str, Any], theta: np.ndarray) -> np.ndarray:
    """T_base_tool (4, 4) of the OPW model for OPW angles θ (6,)."""
    R1 = rz(theta[0])
    pos = R1 @ np.array([p["a1"], p["b"], p["c1"]])
    R2 = R1 @ ry(theta[1])
    pos = pos + R2 @ np.array([0.0, 0.0, p["c2"]])
    R3 = R2 @ ry(theta[2])
    pos = pos + R3 @ np.array([p["a2"], 0.0, p["c3"]])
    R = R3 @ rz(theta[3]) @ ry(theta[4]) @ rz(theta[5])
    pos = pos + R @ np.array([0.0, 0.0, p["c4"]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, pos
    return T


def line_meet(points, dirs):
    """Least-squares point nearest to lines (point, unit direction); with its largest distance."""
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for p, d in zip(points, dirs, strict=True):
        P = np.eye(3) - np.outer(d, d)
        A += P
        rhs += P @ p
    x = np.linalg.lstsq(A, rhs, rcond=None)[0]
    dist = max(
        np.linalg.norm((np.eye(3) - np.outer(d, d)) @ (x - p)) for p, d in zip(points, dirs, strict=True)
    )
    return x, dist


def chain_reach(chain: Chain) -> float:
    """m: the summed lengths of the chain's joint-to-joint offsets, the arm's size for relative tolerances."""
    lengths = [np.linalg.norm(np.asarray(T)[:3, 3]) for T in chain.T_prev_joint[1:]]
    return float(sum(lengths) + np.linalg.norm(np.asarray(chain.T_last_flange)[:3, 3]))


def derive_opw(chain: Chain) -> tuple[dict[str, Any] | None, str]:
    """OPW parameters of a chain from its joint axes at q = 0, or (None, why not, in numbers).

    Axes count as orthogonal / parallel / meeting within `FAMILY_DETECT_REL` (rad, and that fraction of
    the arm's reach in m), so that a URDF's rounded numbers keep its family; `build_opw` then measures
    how far the closed form is from the URDF.
    """
    tol = FAMILY_DETECT_REL
    meet_tol = FAMILY_DETECT_REL * chain_reach(chain)
    frames, T_flange0 = chain_fk_numpy(chain, np.zeros(6))
    u = [f[:3, :3] @ np.asarray(chain.axes[k]) for k, f in enumerate(frames)]
    pts = [f[:3, 3] for f in frames]
    if abs(u[0] @ u[1]) > tol:
        return None, f"joint axes 1 and 2 are not orthogonal (cos = {u[0] @ u[1]:.3g}, tolerance {tol:g})"
    if np.linalg.norm(np.cross(u[1], u[2])) > tol:
        sin = np.linalg.norm(np.cross(u[1], u[2]))
        return None, f"joint axes 2 and 3 are not parallel (sin = {sin:.3g}, tolerance {tol:g})"
    cosines = [abs(u[3] @ u[1]), abs(u[3] @ u[4]), abs(u[4] @ u[5])]
    if max(cosines) > tol:
        return None, (
            "wrist axes 4-5-6 are not mutually orthogonal in sequence (no spherical wrist: "
            f"cos = {max(cosines):.3g}, tolerance {tol:g})"
        )
    W, dist = line_meet(pts[3:], u[3:])
    if dist > meet_tol:
        return None, (
            f"joint axes 4, 5, 6 do not meet at one point (off by {dist:.3g} m, more than "
            f"{FAMILY_DETECT_REL:g} of the reach, {meet_tol:.3g} m: no spherical wrist)"
        )
    z_b = u[0]
    y_b = u[1]
    x_b = np.cross(y_b, z_b)
    O = pts[0] + (-(pts[0]) @ z_b) * z_b

    def P(x):
        d = x - O
        return np.array([d @ x_b, d @ y_b, d @ z_b])

    j2, j3, w = P(pts[1]), P(pts[2]), P(W)
    a1, c1 = j2[0], j2[2]
    b = w[1]
    sign3 = 1.0 if u[2] @ y_b > 0 else -1.0
    d23 = np.array([j3[0] - a1, j3[2] - c1])
    c2 = float(np.hypot(*d23))
    off2 = float(np.arctan2(d23[0], d23[1]))
    f = np.array([u[3] @ x_b, u[3] @ y_b, u[3] @ z_b])
    d3w = np.array([w[0] - j3[0], w[2] - j3[2]])
    sign4 = 1.0 if d3w @ f[[0, 2]] >= 0 else -1.0
    f = sign4 * f
    phi = float(np.arctan2(f[0], f[2]))
    c3 = float(d3w @ np.array([f[0], f[2]]))
    a2 = float(d3w @ np.array([np.cos(phi), -np.sin(phi)]))
    off3 = phi - off2
    R_root_base = np.stack([x_b, y_b, z_b], axis=1)
    l5 = ry(phi).T @ (R_root_base.T @ u[4])
    off4 = float(np.arctan2(-l5[0], l5[1]))
    m6 = (ry(phi) @ rz(off4)).T @ (R_root_base.T @ u[5])
    off5 = float(np.arctan2(m6[0], m6[2]))
    c4 = float((T_flange0[:3, 3] - W) @ u[5])
    p: dict[str, Any] = dict(a1=float(a1), a2=a2, b=float(b), c1=float(c1), c2=c2, c3=c3, c4=c4)
    # snap round-off (cos(π/2) = 6e-17) so that reports and folding see exact zeros
    offsets = np.array([0.0, off2, off3, off4, off5, 0.0])
    p["offsets"] = np.where(np.abs(offsets) < 1e-12, 0.0, offsets)
    p["signs"] = np.array([1.0, 1.0, sign3, sign4, 1.0, 1.0])
    T_root_base = np.eye(4)
    T_root_base[:3, :3], T_root_base[:3, 3] = R_root_base, O
    T_base_tool0 = opw_fk_numpy(p, p["offsets"])
    p["T_root_base"] = T_root_base
    p["T_tool_flange"] = np.linalg.inv(T_root_base @ T_base_tool0) @ T_flange0
    if c2 < 1e-6 or np.hypot(a2, c3) < 1e-6:
        return None, "upper arm or forearm of zero length"
    return p, ""


def closed_form_fit(
    label: str, chain: Chain, lower: np.ndarray, upper: np.ndarray, model_fk, n: int = 200
) -> tuple[float, int, str]:
    """How a closed form's model fits a URDF's chain: err, polish steps, and why it is not of the family.

    ``model_fk(q)``: the closed form's root-to-flange pose (4, 4) at URDF joints q (n_joints,) rad. err is
    the largest entry of |URDF FK − model FK| over ``n`` random q inside the limits (m / rotation
    entries). Exact (≤ `FAMILY_VERIFY_TOL`): 0 steps; within what rounded URDF numbers explain: the
    closed form polished on the chain, `POLISH_STEPS`; beyond: the ``label`` family's refusal ('' else).
    """
    rng = np.random.default_rng(0)
    err = 0.0
    for _ in range(n):
        q = rng.uniform(lower, upper)
        _, T_urdf = chain_fk_numpy(chain, q)
        err = max(err, float(np.abs(T_urdf - model_fk(q)).max()))
    if err <= FAMILY_VERIFY_TOL:
        return err, 0, ""
    # each joint frame, off by up to the detection tolerance, moves the flange by up to this
    near = len(chain.axes) * FAMILY_DETECT_REL * max(chain_reach(chain), 1.0)
    if err > near:
        return (
            err,
            0,
            (
                f"the derived {label} model misses the URDF FK by {err:.3g} (m / rotation entries), more "
                f"than the {near:.3g} that rounded numbers explain"
            ),
        )
    return err, POLISH_STEPS, ""


def fit_closed_form(
    family: str, chain: Chain, lower: np.ndarray, upper: np.ndarray, p: dict[str, Any], model_fk, n: int = 200
) -> tuple[IKParams | None, str]:
    """The parameters ``p`` of a 6R closed-form ``family``, measured by FK against the URDF's chain
    (`closed_form_fit`): the family as it is, polished on the chain, or (None, why not)."""
    err, polish, why = closed_form_fit(family.upper(), chain, lower, upper, model_fk, n)
    if why:
        return None, why
    if not polish:
        return make_params(p, chain, lower, upper, family, float(p["c2"])), ""
    return make_params(p, chain, lower, upper, family, float(p["c2"]), model_error=err, polish=polish), ""


def build_opw(chain: Chain, lower: np.ndarray, upper: np.ndarray) -> tuple[IKParams | None, str]:
    """OPW parameters of a chain, verified by FK on random q inside the limits; or (None, why not)."""
    p, reason = derive_opw(chain)
    if p is None:
        return None, reason
    return fit_closed_form(
        "opw",
        chain,
        lower,
        upper,
        p,
        lambda q: p["T_root_base"] @ opw_fk_numpy(p, p["signs"] * q + p["offsets"]) @ p["T_tool_flange"],
    )


def opw_branches(P: IKParams, R_root_flange, p_root_flange) -> dict[str, Array]:
    """All 8 OPW branches for one pose with their slack terms (see the module docstring)."""
    rr = range(3)
    Rbt, pbt = base_tool_terms(P, R_root_flange, p_root_flange)
    cx, cy, cz = (pbt[i] - P.c4 * Rbt[i][2] for i in rr)

    sign, off, lo, hi = P.signs, P.offsets, P.lower, P.upper
    centre = 0.5 * (lo + hi)
    theta_centre = sign * centre + off

    rho2 = cx * cx + cy * cy
    r = safe_sqrt(rho2 - P.b * P.b)
    rho_slack = jnp.where(jnp.abs(P.b) > 0, safe_sqrt(rho2) - jnp.abs(P.b), jnp.inf)
    phi = safe_atan2(cy, cx, theta_centre[0])
    th1 = jnp.stack([phi - safe_atan2(P.b, r, 0.0), phi - safe_atan2(P.b, -r, jnp.pi)])  # (2,) shoulder
    vx = jnp.stack([r - P.a1, -(r + P.a1)])
    vz = cz - P.c1
    s2 = vx * vx + vz * vz
    s = safe_sqrt(s2)
    k2 = P.a2 * P.a2 + P.c3 * P.c3
    k = jnp.sqrt(k2)
    gamma = safe_acos((s2 - P.c2 * P.c2 - k2) / (2.0 * P.c2 * k))
    delta = safe_acos((s2 + P.c2 * P.c2 - k2) / (2.0 * s * P.c2))
    beta = safe_atan2(vx, vz, 0.0)
    psi = jnp.arctan2(P.a2, P.c3)
    reach = jnp.minimum(P.c2 + k - s, s - jnp.abs(P.c2 - k))  # (2,) m
    elbow = jnp.asarray([1.0, -1.0], dtype=vz.dtype)
    # (4,) = shoulder-major, elbow-minor
    t1 = jnp.repeat(th1, 2)
    t2 = (beta[:, None] - elbow[None, :] * delta[:, None]).reshape(4)
    t3 = (elbow[None, :] * gamma[:, None] - psi).reshape(4)
    reach4 = jnp.repeat(reach, 2)

    c1_, s1_ = jnp.cos(t1), jnp.sin(t1)
    ct, st = jnp.cos(t2 + t3), jnp.sin(t2 + t3)
    R3 = [[c1_ * ct, -s1_, c1_ * st], [s1_ * ct, c1_, s1_ * st], [-st, 0.0 * ct, ct]]
    Rw = [[sum(R3[m][i] * Rbt[m][j] for m in rr) for j in rr] for i in rr]
    _, _, sing_eps = ik_tolerances(vz.dtype)
    sb = safe_sqrt(Rw[0][2] ** 2 + Rw[1][2] ** 2)
    t5 = jnp.arctan2(sb, Rw[2][2])
    sing = sb < sing_eps
    t4_reg = safe_atan2(jnp.where(sing, 0.0, Rw[1][2]), jnp.where(sing, 1.0, Rw[0][2]), 0.0)
    t6_reg = safe_atan2(jnp.where(sing, 0.0, Rw[2][1]), jnp.where(sing, 1.0, -Rw[2][0]), 0.0)
    r11 = jnp.where(sing, Rw[0][0], 1.0)
    r21 = jnp.where(sing, Rw[1][0], 0.0)
    t4_conv = theta_centre[3]
    t6_sing = jnp.where(
        Rw[2][2] > 0, safe_atan2(r21, r11, 0.0) - t4_conv, t4_conv - safe_atan2(-r21, -r11, 0.0)
    )
    t4 = jnp.where(sing, t4_conv, t4_reg)
    t6 = jnp.where(sing, t6_sing, t6_reg)

    theta = jnp.stack(
        [
            jnp.concatenate([t1, t1]),
            jnp.concatenate([t2, t2]),
            jnp.concatenate([t3, t3]),
            jnp.concatenate([t4, t4 + jnp.pi]),
            jnp.concatenate([t5, -t5]),
            jnp.concatenate([t6, t6 + jnp.pi]),
        ],
        axis=-1,
    )  # (8, 6)
    q = wrap_to_limits(sign[None, :] * (theta - off[None, :]), lo, hi)
    joint_slack = jnp.minimum(q - lo[None, :], hi[None, :] - q)  # (8, 6)
    reach8 = jnp.concatenate([reach4, reach4]) / P.reach_scale
    return dict(
        q=q,
        reach_slack=jnp.minimum(reach8, rho_slack / P.reach_scale),
        joint_slack=joint_slack,
        sin_theta5=jnp.concatenate([sb, sb]),
    )


def opw_kernel(P: IKParams, R_root_flange, p_root_flange):
    """OPW IK for one pose: q (8, 6) rad, valid (8,), margin (8,) rad."""
    return closed_form_result(P, opw_branches(P, R_root_flange, p_root_flange), R_root_flange, p_root_flange)


FAMILY = IKFamily("opw", 8, build_opw, opw_kernel)


# --------------------------------------------------------------------------------------------------
# Fast OPW verdicts: every joint as a (cos, sin) pair, limits tested without atan2.


@dataclass(frozen=True)
class OPWConstants:
    """Python-float OPW constants of one arm, folded into the fast kernel at trace time.

    ``alpha[k] = offset_k + sign_k·centre_k``: joint k is at the centre of its range exactly when
    θ_k = alpha[k], so its limit test reads cos(θ_k − alpha[k]) > cos(half range) (``limit_cos``); a
    joint whose range exceeds 2π has no test (``limited[k]`` False).
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    signs: tuple[float, ...]
    offsets: tuple[float, ...]
    alpha: tuple[float, ...]
    limit_cos: tuple[float, ...]
    limited: tuple[bool, ...]
    R_root_base: np.ndarray
    p_root_base: np.ndarray
    R_tool_flange: np.ndarray
    p_tool_flange: np.ndarray

    @staticmethod
    def of(P: IKParams) -> OPWConstants:
        """Fold an ``IKParams`` (concrete arrays) into Python floats."""
        f = lambda x: float(np.asarray(x))  # noqa: E731
        signs = np.asarray(P.signs, dtype=np.float64)
        offsets = np.asarray(P.offsets, dtype=np.float64)
        lo = np.asarray(P.lower, dtype=np.float64)
        hi = np.asarray(P.upper, dtype=np.float64)
        half = 0.5 * (hi - lo)
        alpha = offsets + signs * 0.5 * (lo + hi)
        return OPWConstants(
            a1=f(P.a1), a2=f(P.a2), b=f(P.b), c1=f(P.c1), c2=f(P.c2), c3=f(P.c3), c4=f(P.c4),
            signs=tuple(float(v) for v in signs),
            offsets=tuple(float(v) for v in offsets),
            alpha=tuple(float(v) for v in alpha),
            limit_cos=tuple(float(np.cos(min(h, np.pi))) for h in half),
            limited=tuple(bool(h <= np.pi) for h in half),
            R_root_base=np.asarray(P.R_root_base, dtype=np.float64),
            p_root_base=np.asarray(P.p_root_base, dtype=np.float64),
            R_tool_flange=np.asarray(P.R_tool_flange, dtype=np.float64),
            p_tool_flange=np.asarray(P.p_tool_flange, dtype=np.float64),
        )  # fmt: skip


class CloseCalls:
    """Collects whether any test of a cell came within ``band`` of its threshold (a close call)."""

    def __init__(self, band: float | None):
        self.band = band
        self.flag: Any = False

    def slack(self, x):
        """Record slack x (> 0 passes) and return the test's verdict."""
        if self.band is not None:
            near = jnp.abs(x) < self.band
            self.flag = near if self.flag is False else self.flag | near
        return x > 0


def limit_ok(K: OPWConstants, k: int, c, s, close: CloseCalls | None = None):
    """Joint k (OPW angle with cosine c, sine s) strictly inside its limits; True for > 2π ranges."""
    if not K.limited[k]:
        return True
    ca, sa = math.cos(K.alpha[k]), math.sin(K.alpha[k])
    slack = c * ca + s * sa - K.limit_cos[k]
    return slack > 0 if close is None else close.slack(slack)


def and_(a, b):
    if a is True:
        return b
    if b is True:
        return a
    return a & b


def opw_trig(K: OPWConstants, R_bt, p_bt, dtype, band: float | None = None) -> dict[str, Any]:
    """OPW IK verdicts for a batch of tool poses in the OPW base frame, without any atan2.

    ``R_bt`` 3x3 and ``p_bt`` 3 nested lists of equally shaped arrays (the base-frame tool pose,
    T_base_tool = inv(T_root_base) T_root_flange inv(T_tool_flange)). Returns ``valid``: 8 bool arrays
    in the module's branch order (reachable and strictly inside every joint limit: the sign of the
    ``opw_kernel`` margin, FK check excluded since the closed form is exact), and ``trig``: per branch
    six (cos, sin) pairs of the OPW angles θ (normalised), for forward kinematics of the links; with a
    ``band``, ``close``: some test's slack (m for reach, cosine units for limits) is within it of zero.
    """
    valid: list[Any] = [None] * 8
    trig: list[Any] = [None] * 8
    close: Any = False
    for sh, sigma in ((0, 1.0), (1, -1.0)):
        for el, e in ((0, 1.0), (1, -1.0)):
            res = opw_trig_variant(K, R_bt, p_bt, dtype, sigma, e, band)
            for wr in range(2):
                valid[4 * wr + 2 * sh + el] = res["valid"][wr]
                trig[4 * wr + 2 * sh + el] = res["trig"][wr]
            if res["close"] is not False:
                close = res["close"] if close is False else close | res["close"]
    return {"valid": valid, "trig": trig, "close": close}


def opw_trig_variant(
    K: OPWConstants,
    R_bt,
    p_bt,
    dtype,
    sigma,
    e,
    band: float | None = None,
    sing_eps: float | None = None,
    resolve: float = 0.0,
) -> dict[str, Any]:
    """``opw_trig`` for one shoulder (σ = +1, −1) and elbow (e = +1, −1) variant: its two wrist branches.

    σ and e may be traced scalars, so one traced copy of this function serves all four variants (a
    ``lax.map`` over them keeps the map kernel's program small). Returns ``valid``: 2 bool arrays, the
    wrist flip 0 and 1 (branch 4·wrist + 2·shoulder + elbow), ``trig``: their six (cos, sin) pairs, and
    ``close`` as ``opw_trig``. ``sing_eps``: the wrist singularity's threshold (default ``dtype``'s);
    with a ``band``, a wrist with sin θ5 below ``resolve`` is a close call too (``dtype`` cannot resolve
    θ4 and θ6 there to the accuracy of a finer precision's verdict).
    """
    cl = CloseCalls(band)
    tiny = jnp.asarray(TINY, dtype=dtype)
    if sing_eps is None:
        sing_eps = ik_tolerances(dtype)[2]
    sq = lambda x: jnp.sqrt(jnp.maximum(x, tiny))  # noqa: E731
    cx = p_bt[0] - K.c4 * R_bt[0][2]
    cy = p_bt[1] - K.c4 * R_bt[1][2]
    cz = p_bt[2] - K.c4 * R_bt[2][2]
    rho2 = cx * cx + cy * cy
    b2 = K.b * K.b
    r = sq(rho2 - b2)
    ok_rho = cl.slack(rho2 - b2) if K.b != 0.0 else True
    degenerate = rho2 <= tiny
    inv_rho2 = 1.0 / jnp.where(degenerate, 1.0, rho2)
    k2 = K.a2 * K.a2 + K.c3 * K.c3
    k = math.sqrt(k2)
    psi = math.atan2(K.a2, K.c3)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    c_lo, c_hi = abs(K.c2 - k), K.c2 + k
    vz = cz - K.c1
    a0 = K.alpha[0]
    t4c = K.alpha[3]
    c4c, s4c = math.cos(t4c), math.sin(t4c)
    cos1 = (sigma * cx * r + cy * K.b) * inv_rho2
    sin1 = (sigma * cy * r - cx * K.b) * inv_rho2
    if K.b == 0.0:  # the shoulder singularity (wrist centre on the joint 1 axis): the range's centre
        cos1 = jnp.where(degenerate, sigma * math.cos(a0), cos1)
        sin1 = jnp.where(degenerate, sigma * math.sin(a0), sin1)
    ok1 = and_(ok_rho, limit_ok(K, 0, cos1, sin1, cl))
    vx = sigma * r - K.a1
    s2 = vx * vx + vz * vz
    s = sq(s2)
    inv_s = 1.0 / s
    ok_reach = and_(ok1, cl.slack(c_hi - s) & cl.slack(s - c_lo))
    g = jnp.clip((s2 - K.c2 * K.c2 - k2) * (1.0 / (2.0 * K.c2 * k)), -1.0, 1.0)
    d = jnp.clip((s2 + K.c2 * K.c2 - k2) * inv_s * (1.0 / (2.0 * K.c2)), -1.0, 1.0)
    sin_g, sin_d = sq(1.0 - g * g), sq(1.0 - d * d)
    cos_b, sin_b = vz * inv_s, vx * inv_s
    # rows of R_bt turned by -θ1: X (radial), Y (tangential), Z
    X = [cos1 * R_bt[0][j] + sin1 * R_bt[1][j] for j in range(3)]
    Y = [cos1 * R_bt[1][j] - sin1 * R_bt[0][j] for j in range(3)]
    Z = [R_bt[2][j] for j in range(3)]
    cos2 = cos_b * d + e * sin_b * sin_d
    sin2 = sin_b * d - e * cos_b * sin_d
    cos3 = g * cpsi + e * sin_g * spsi
    sin3 = e * sin_g * cpsi - g * spsi
    ok3 = and_(ok_reach, and_(limit_ok(K, 1, cos2, sin2, cl), limit_ok(K, 2, cos3, sin3, cl)))
    c23 = cos2 * cos3 - sin2 * sin3
    s23 = sin2 * cos3 + cos2 * sin3
    w02 = c23 * X[2] - s23 * Z[2]
    w12 = Y[2]
    w22 = s23 * X[2] + c23 * Z[2]
    w20 = s23 * X[0] + c23 * Z[0]
    w21 = s23 * X[1] + c23 * Z[1]
    sb = sq(w02 * w02 + w12 * w12)
    sing = ~cl.slack(sb - sing_eps)
    if band is not None and resolve > sing_eps:
        cl.flag = cl.flag | (sb < resolve)
    n5 = 1.0 / sq(sb * sb + w22 * w22)
    cos5, sin5 = w22 * n5, sb * n5
    inv_sb = 1.0 / sb
    n6 = 1.0 / sq(w20 * w20 + w21 * w21)
    # singular wrist: θ4 at its range's centre, θ6 takes the rotation about the aligned axes
    w00 = c23 * X[0] - s23 * Z[0]
    w10 = Y[0]
    na = 1.0 / sq(w00 * w00 + w10 * w10)
    ca, sa = w00 * na, w10 * na
    up = w22 > 0
    cos6_s = jnp.where(up, ca * c4c + sa * s4c, -(c4c * ca + s4c * sa))
    sin6_s = jnp.where(up, sa * c4c - ca * s4c, -(s4c * ca - c4c * sa))
    cos4 = jnp.where(sing, c4c, w02 * inv_sb)
    sin4 = jnp.where(sing, s4c, w12 * inv_sb)
    cos6 = jnp.where(sing, cos6_s, -w20 * n6)
    sin6 = jnp.where(sing, sin6_s, w21 * n6)
    valid: list[Any] = []
    trig: list[Any] = []
    for f in (1.0, -1.0):
        c4_, s4_ = f * cos4, f * sin4
        c5_, s5_ = cos5, f * sin5
        c6_, s6_ = f * cos6, f * sin6
        ok = and_(ok3, limit_ok(K, 3, c4_, s4_, cl))
        ok = and_(ok, limit_ok(K, 4, c5_, s5_, cl))
        ok = and_(ok, limit_ok(K, 5, c6_, s6_, cl))
        valid.append(ok)
        trig.append(((cos1, sin1), (cos2, sin2), (cos3, sin3), (c4_, s4_), (c5_, s5_), (c6_, s6_)))
    return {"valid": valid, "trig": trig, "close": cl.flag}


def joint_trig(K: OPWConstants, k: int, c, s):
    """(cos, sin) of URDF joint q_k = sign_k (θ_k − offset_k) from those of the OPW angle θ_k."""
    off, sign = K.offsets[k], K.signs[k]
    if off == 0.0:
        cq, sq_ = c, s
    else:
        co, so = math.cos(off), math.sin(off)
        cq, sq_ = c * co + s * so, s * co - c * so
    return cq, (sq_ if sign > 0 else -sq_)
