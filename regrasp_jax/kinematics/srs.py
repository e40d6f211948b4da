"""The SRS family: the closed form of 7R arms with a spherical shoulder and wrist, the arm angle ψ sampled (8 branches).

After Shimizu, Kakuya, Yoon, Kitagaki & Kosuge 2008, "Analytical inverse kinematic computation for 7-DOF
redundant manipulators with joint limits and its application to redundancy resolution" (IEEE T-RO
24(5)): the shoulder S (axes 1-3), the elbow (axis 4) and the wrist point W (axes 5-7) make a triangle
whose shape the pose fixes; its one free turn about S→W, the arm angle ψ, parametrises the redundancy,
and once ψ is fixed the seven joints follow in closed form. Written, as `kinematics.panda`, from the
chain's axes at q = 0 in product-of-exponentials form (T(q) = e^{ξ1 q1} … e^{ξ7 q7} M, axes u_k through
points P_k in the root frame), not from the DH table, so that any URDF of such an arm is accepted (the
KUKA LBR iiwa 7/14 and their kin). The family (detected within `FAMILY_DETECT_REL`, scaled by the reach
for lengths):

- axes 1, 2, 3 meet at the shoulder S, u1 ⟂ u2 ⟂ u3 and u3 = ±u1 (a ZYZ spherical shoulder);
- axes 5, 6, 7 meet at the wrist point W, u5 ⟂ u6 ⟂ u7 and u7 = ±u5 (a ZYZ spherical wrist);
- neither S nor W on axis 4 (the elbow); axis 4 anywhere else (offsets of the elbow included).

The arm angle: the elbow point E is the foot of S's perpendicular on axis 4 (fixed in link 3; the
iiwa's elbow). ψ is the angle about S→W of E's lever (its part ⟂ S→W) from the reference half-plane:
the plane through S→W and axis 1 (Shimizu's reference plane, the arm's at θ3 = 0 for a ZYZ shoulder),
on the side of +u1 (our choice, so that ψ names one posture of the triangle S, E, W whichever the
branch: ψ = 0 is "elbow up" for an arm standing on its base). Where S→W lies along axis 1
(within the wrist tolerance of `ik_tolerances`) that plane is undefined and the one through S→W and
axis 2 takes its place: there ψ's origin jumps, which changes which q a sample gives, never whether it
is a solution.

The solution for one pose T and one ψ, in POE terms:

1. joints 5-7 do not move W: the target's wrist point is W_t = T M⁻¹ W;
2. |W_t − S| depends on q4 only (rotation about axis 4 of W's lever): cos(q4 − φ) from the law of
   cosines, q4 = φ ± acos (the elbow branches);
3. the shoulder rotation Q = Rot1 Rot2 Rot3 turns S→W (q4 known) onto S→W_t and E's lever onto the
   half-plane at ψ: Q = F_t(ψ) F_dᵀ, F_d the frame of S→W and E's lever at q1 = q2 = q3 = 0, F_t(ψ) the
   frame of S→W_t and the reference turned by ψ;
4. Q = Rot1 Rot2 Rot3 with u3 = ±u1: q2 = ±atan2(|u1 × Q u1|, u1 · Q u1) (the shoulder branches), q1
   from Q u1, q3 from the rest; Rot5 Rot6 Rot7 = (Q Rot4)ᵀ R_T R_Mᵀ likewise (the wrist branches, ±q6).

Branch order: index = 4 elbow + 2 wrist + shoulder (elbow 0: +acos in q4; wrist 0: sin q6 ≥ 0;
shoulder 0: sin q2 ≥ 0). All 8 are computed whatever the limits; validity decides.

Conventions at singularities (never NaN):
- shoulder (axes 1 and 3 aligned) and wrist (axes 5 and 7 aligned): below |sin q2| (|sin q6|) =
  WRIST_SING² (1e-16 in float64, 1e-6 in float32; `ik_tolerances`) q1 (q5) is at the centre of its range
  and q3 (q7) takes the rotation; above it q1 (q5) comes from the formula and q3 (q7) from what is left,
  which absorbs the formula's round-off about the nearly aligned axes;
- reach limit (elbow stretched or folded, |W_t − S| at the end of [D_min, D_max]): the acos argument is
  clipped and the reach slack is ≤ 0; where E's lever lies along S→W (the stretched or folded elbow of
  an arm without an offset along axis 4) F_d takes any frame about S→W, and FK decides;
- S→W_t along axis 1: the reference of ψ above.

Validity and margins: `family.finish_chain` (reachable, inside the limits, FK(q) = T within
`ik_tolerances`); the margin (rad, > 0 exactly where valid) is the min of the reach slack over the
upper arm's lever about axis 4 and every joint's limit slack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.kinematics.chain import Chain, chain_fk_numpy
from regrasp_jax.kinematics.family import (
    IKFamily,
    finish_chain,
    pose_error,
    safe_acos,
    safe_atan2,
    safe_sqrt,
    sampled_candidates,
    with_n_r,
    wrap_to_limits,
)
from regrasp_jax.kinematics.opw import chain_reach, closed_form_fit, line_meet
from regrasp_jax.kinematics.ur import axis_rot_numpy
from regrasp_jax.kinematics.vec3 import (
    angle_about,
    cross,
    dot,
    mm,
    mmt,
    mtm,
    mv,
    normalised,
    rot,
    scaled,
    unit,
    vec,
)
from regrasp_jax.tolerances import (
    FAMILY_DETECT_REL,
    IK_SAMPLES,
    IK_SAMPLES_MAX,
    ik_tolerances,
)

N_JOINTS = 7
N_BRANCH = 8
DEFAULT_N_R = IK_SAMPLES  # arm-angle samples per pose (the task's ``ik_samples``)
MAX_N_R = IK_SAMPLES_MAX  # the map's int8 ``branch`` holds a candidate's index 8 i + branch ≤ 127


@dataclass(frozen=True)
class SRSParams:
    """IK constants of one SRS arm (a pytree: arrays are leaves; chain, scales and flags static).

    In the root frame at q = 0: ``axes`` (7, 3) unit joint axes (the ideal arm's: u3 = ±u1, u7 = ±u5,
    u2 ⟂ u1, u6 ⟂ u5 exactly), ``S`` (3,) m the shoulder, ``W`` (3,) m the wrist point, ``P4`` (3,) m a
    point on axis 4, ``R_M`` (3, 3)/``p_M`` (3,) m the flange pose. Law of cosines of q4: ``r_s``/``r_w``
    (3,) m the parts of S − P4 and W − P4 ⟂ axis 4 (−r_s is E's lever from S), ``dh`` m the difference of
    their parts along it, ``d_min``/``d_max`` m the range of |W − S|. ``lower``/``upper`` (7,) rad.
    ``reach_scale`` m turns the reach slack into rad; ``polish``: Gauss-Newton steps on the URDF's chain
    for rounded URDF numbers. ``n_r``: the arm-angle samples `srs_candidates` takes per pose as the
    family's kernel (the task's ``ik_samples``, `with_samples`).
    """

    axes: Array
    S: Array
    W: Array
    P4: Array
    R_M: Array
    p_M: Array
    r_s: Array
    r_w: Array
    dh: Array
    d_min: Array
    d_max: Array
    lower: Array
    upper: Array
    chain: Chain
    reach_scale: float
    model_error: float = 0.0
    polish: int = 0
    n_r: int = DEFAULT_N_R

    @property
    def family(self) -> str:
        """The `IKFamily` name."""
        return "srs"

    @property
    def is_opw(self) -> bool:
        """Never: the OPW closed form is a 6R family's."""
        return False

    @property
    def n_candidates(self) -> int:
        """K = 8 n_r: the candidates of one pose (`srs_candidates`)."""
        return N_BRANCH * self.n_r


_DATA = ["axes", "S", "W", "P4", "R_M", "p_M", "r_s", "r_w", "dh", "d_min", "d_max", "lower", "upper"]
jax.tree_util.register_dataclass(
    SRSParams, data_fields=_DATA, meta_fields=["chain", "reach_scale", "model_error", "polish", "n_r"]
)


def derive_srs(chain: Chain) -> tuple[dict[str, Any] | None, str]:
    """The ideal SRS arm of a 7-joint chain from its axes at q = 0, or (None, why not, in numbers).

    Axes count as orthogonal / parallel / meeting within `FAMILY_DETECT_REL` (rad, and that fraction of
    the reach in m), as `panda.derive_panda` does; the returned arm has those relations exactly (the
    meeting points by least squares), and `build_srs` measures its FK against the chain's.
    """
    if len(chain.axes) != N_JOINTS:
        return None, f"the chain has {len(chain.axes)} joints, not 7"
    tol = FAMILY_DETECT_REL
    meet_tol = FAMILY_DETECT_REL * chain_reach(chain)
    frames, T_flange0 = chain_fk_numpy(chain, np.zeros(N_JOINTS))
    u = [unit(f[:3, :3] @ np.asarray(chain.axes[k])) for k, f in enumerate(frames)]
    pts = [f[:3, 3] for f in frames]
    for i, j in ((0, 1), (1, 2), (4, 5), (5, 6)):
        if abs(u[i] @ u[j]) > tol:
            return None, (
                f"joint axes {i + 1} and {j + 1} are not orthogonal (cos = {u[i] @ u[j]:.3g}, tolerance {tol:g})"
            )
    for i, j in ((0, 2), (4, 6)):
        sin = float(np.linalg.norm(np.cross(u[i], u[j])))
        if sin > tol:
            return None, (
                f"joint axes {i + 1} and {j + 1} are not parallel at q = 0 (sin = {sin:.3g}, tolerance {tol:g})"
            )
    S, miss_s = line_meet(pts[0:3], u[0:3])
    W, miss_w = line_meet(pts[4:7], u[4:7])
    for what, miss in (("1, 2, 3 (no spherical shoulder)", miss_s), ("5, 6, 7 (no spherical wrist)", miss_w)):
        if miss > meet_tol:
            return None, (
                f"joint axes {what} do not meet (off by {miss:.3g} m, more than {tol:g} of the reach, "
                f"{meet_tol:.3g} m)"
            )
    # the ideal arm: the relations above exact
    u[1] = unit(u[1] - (u[1] @ u[0]) * u[0])
    u[2] = np.sign(u[2] @ u[0]) * u[0]
    u[5] = unit(u[5] - (u[5] @ u[4]) * u[4])
    u[6] = np.sign(u[6] @ u[4]) * u[4]
    P4 = pts[3]
    rs_full, rw_full = S - P4, W - P4
    r_s = rs_full - (rs_full @ u[3]) * u[3]
    r_w = rw_full - (rw_full @ u[3]) * u[3]
    ns, nw = float(np.linalg.norm(r_s)), float(np.linalg.norm(r_w))
    if min(ns, nw) <= meet_tol:
        return None, (
            f"the shoulder or the wrist point lies on joint axis 4 ({min(ns, nw):.3g} m from it): no elbow"
        )
    dh = float((rw_full - rs_full) @ u[3])
    p: dict[str, Any] = dict(
        axes=np.stack(u),
        S=S,
        W=W,
        P4=P4,
        P=[S, S, S, P4, W, W, W],  # a point on each ideal axis
        R_M=T_flange0[:3, :3],
        p_M=T_flange0[:3, 3],
        r_s=r_s,
        r_w=r_w,
        dh=dh,
        d_min=math.hypot(dh, ns - nw),
        d_max=math.hypot(dh, ns + nw),
        reach_scale=ns,
    )
    return p, ""


def srs_fk_numpy(p: dict[str, Any], q: np.ndarray) -> np.ndarray:
    """T_root_flange (4, 4) of the ideal arm ``p`` (`derive_srs`) at q (7,) rad, product of exponentials."""
    T = np.eye(4)
    for k in range(N_JOINTS):
        E = np.eye(4)
        E[:3, :3] = axis_rot_numpy(p["axes"][k], q[k])
        E[:3, 3] = p["P"][k] - E[:3, :3] @ p["P"][k]
        T = T @ E
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = p["R_M"], p["p_M"]
    return T @ M


def build_srs(
    chain: Chain, lower: np.ndarray, upper: np.ndarray, n: int = 200
) -> tuple[SRSParams | None, str]:
    """SRS parameters of a 7-joint chain, verified by FK on ``n`` random q inside the limits; or (None, why).

    As `panda.build_panda`: the largest |chain FK − ideal-arm FK| entry decides between the closed form as
    it is (≤ `FAMILY_VERIFY_TOL`), the closed form polished on the chain (what rounded URDF numbers
    explain), or not of the family.
    """
    p, reason = derive_srs(chain)
    if p is None:
        return None, f"not an SRS arm: {reason}"
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    err, polish, why = closed_form_fit("SRS", chain, lower, upper, lambda q: srs_fk_numpy(p, q), n)
    if why:
        return None, why
    # put on the device from the host: jnp.asarray(x, dtype) compiles a one-op kernel per process
    f = lambda x: jax.device_put(np.asarray(x, dtype=jnp.result_type(float)))  # noqa: E731
    return SRSParams(
        **{k: f(p[k]) for k in _DATA if k not in ("lower", "upper")},
        lower=f(lower),
        upper=f(upper),
        chain=chain,
        reach_scale=float(p["reach_scale"]),
        model_error=err if polish else 0.0,
        polish=polish,
    ), ""


def _frame_about(k, a, b, eps):
    """The right-handed orthonormal frame (k, e1, e2) whose e1 is the part of ``a`` ⟂ the unit k, or of
    ``b`` where |k × a| < eps (then ``b`` must not be along k); Gram-Schmidt by cross products, so that it
    is orthonormal to round-off however short that part is."""
    ka = cross(k, a)
    use_a = safe_sqrt(dot(ka, ka)) >= eps
    kb = cross(k, b)
    e2, _ = normalised([jnp.where(use_a, x, y) for x, y in zip(ka, kb, strict=True)])
    e1, _ = normalised(cross(e2, k))
    return k, e1, cross(k, e1)


def _spherical(R, ua, ub, uc, sign, centre_a, sing_eps):
    """(qa, qb, qc) rad with Rot(ua, qa) Rot(ub, qb) Rot(uc, qc) = R, for ua ⟂ ub and uc = ±ua (a ZYZ
    joint triple); ``sign`` ±1 picks the branch of sin qb, ``centre_a`` is qa where the triple is singular."""
    v = mv(R, ua)  # = Rot_a Rot_b ua, since Rot_c keeps ua
    wba = cross(ub, ua)
    sb_mag = safe_sqrt(dot(cross(ua, v), cross(ua, v)))
    qb = jnp.arctan2(sign * sb_mag, dot(ua, v))
    # Only where sin qb is below sing_eps² is qa the convention's: above it the formula's qa error
    # (round-off / sin qb) is a turn about the nearly aligned axes that qc takes back, while qa = centre
    # would leave sin qb · |Δqa| (up to π sing_eps²: 3e-16 in float64, 3e-6 in float32) in FK
    sing = sb_mag < sing_eps * sing_eps
    qa_reg = safe_atan2(sign * dot(v, ub), sign * dot(v, wba), centre_a)
    qa = jnp.where(sing, centre_a, qa_reg)
    Rab = mm(rot(ua, jnp.cos(qa), jnp.sin(qa)), rot(ub, jnp.cos(qb), jnp.sin(qb)))
    # qc from what is left: near the singularity it absorbs qa's error along the aligned axes
    qc = angle_about(mtm(Rab, R), uc)
    return qa, qb, qc


def srs_branches(
    P: SRSParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"], psi: Any
) -> dict[str, Array]:
    """The 8 closed-form branches for one pose and one arm angle ψ (rad): q (8, 7) rad, reach_slack (8,)
    rad (the reach slack over ``reach_scale``), joint_slack (8, 7) rad."""
    R_t, p_t = jnp.asarray(R_root_flange), jnp.asarray(p_root_flange)
    dtype = p_t.dtype
    psi = jnp.asarray(psi, dtype)
    b = jnp.arange(N_BRANCH, dtype=jnp.int32)
    elbow = 1.0 - 2.0 * ((b >> 2) & 1).astype(dtype)
    wrist = 1.0 - 2.0 * ((b >> 1) & 1).astype(dtype)
    shoulder = 1.0 - 2.0 * (b & 1).astype(dtype)
    u = [vec(P.axes[k]) for k in range(N_JOINTS)]
    S, W0, P4 = vec(P.S), vec(P.W), vec(P.P4)
    centre = 0.5 * (P.lower + P.upper)
    _, _, sing_eps = ik_tolerances(dtype)
    Rt = [[R_t[i, j] for j in range(3)] for i in range(3)]
    RM = [[P.R_M[i, j] for j in range(3)] for i in range(3)]

    # 1. the target's wrist point W_t = T M⁻¹ W
    A = mmt(Rt, RM)  # R_t R_Mᵀ: the rotation Rot1 … Rot7
    W_t = [
        a + c
        for a, c in zip(mv(A, [w - m for w, m in zip(W0, vec(P.p_M), strict=True)]), vec(p_t), strict=True)
    ]

    # 2. q4 from |W_t − S| (law of cosines about axis 4)
    k, Dn = normalised([w - s for w, s in zip(W_t, S, strict=True)])
    r_s, r_w = vec(P.r_s), vec(P.r_w)
    cos0 = dot(r_s, r_w)
    sin0 = dot(r_s, cross(u[3], r_w))
    amp = jnp.sqrt(cos0 * cos0 + sin0 * sin0)  # |r_s| |r_w| > 0 (derive_srs)
    phi = jnp.arctan2(sin0, cos0)
    arg = (dot(r_s, r_s) + dot(r_w, r_w) + P.dh * P.dh - Dn * Dn) / (2.0 * amp)
    q4 = phi + elbow * safe_acos(arg)
    reach = jnp.minimum(P.d_max - Dn, Dn - P.d_min)  # m; ≤ 0 where the acos argument is clipped

    # 3. Q = F_t(ψ) F_dᵀ: S→W (q4) onto S→W_t, E's lever (−r_s) onto the half-plane at ψ
    Rot4 = rot(u[3], jnp.cos(q4), jnp.sin(q4))
    d = [
        a + p4 - s
        for a, p4, s in zip(mv(Rot4, [w - p4 for w, p4 in zip(W0, P4, strict=True)]), P4, S, strict=True)
    ]
    dd, _ = normalised(d)
    # E's lever along S→W (a stretched or folded elbow): any frame about S→W, here the one from axis 4
    # (⟂ the lever, so never along S→W there)
    Fd = _frame_about(dd, scaled(r_s, -1.0), u[3], sing_eps * P.reach_scale)
    # S→W_t along axis 1: the reference half-plane is the one through axis 2 (u2 ⟂ u1)
    k0, e1t, e2t = _frame_about(k, u[0], u[1], sing_eps)
    cp, sp = jnp.cos(psi), jnp.sin(psi)
    Ft = [
        k0,
        [cp * a + sp * c for a, c in zip(e1t, e2t, strict=True)],
        [cp * c - sp * a for a, c in zip(e1t, e2t, strict=True)],
    ]
    Q = [[sum(Ft[m][i] * Fd[m][j] for m in range(3)) for j in range(3)] for i in range(3)]

    # 4. the shoulder Q = Rot1 Rot2 Rot3 and the wrist Rot5 Rot6 Rot7 = (Q Rot4)ᵀ R_t R_Mᵀ, both ZYZ
    q1, q2, q3 = _spherical(Q, u[0], u[1], u[2], shoulder, centre[0], sing_eps)
    N = mtm(mm(Q, Rot4), A)
    q5, q6, q7 = _spherical(N, u[4], u[5], u[6], wrist, centre[4], sing_eps)

    lo, hi = P.lower, P.upper
    q = jnp.stack(jnp.broadcast_arrays(q1, q2, q3, q4, q5, q6, q7), axis=-1)
    q = wrap_to_limits(q, lo, hi)
    joint_slack = jnp.minimum(q - lo[None, :], hi[None, :] - q)
    return dict(
        q=q, reach_slack=jnp.broadcast_to(reach / P.reach_scale, (N_BRANCH,)), joint_slack=joint_slack
    )


def _polish(chain: Chain, q, R_t, p_t, steps: int):
    """``steps`` Gauss-Newton steps on all 7 joints of FK(q) → T; q (8, 7) rad. The redundant direction
    has no error to reduce: the small damping keeps its step to round-off, so ψ stays where it was."""

    def one(qb):
        err = lambda x: pose_error(chain, x, R_t, p_t)  # noqa: E731

        def step(_, x):
            e, J = err(x), jax.jacfwd(err)(x)
            H = J.T @ J + 1e-12 * jnp.eye(N_JOINTS, dtype=x.dtype)
            return x - jnp.linalg.solve(H, J.T @ e)

        # a loop rather than unrolled steps: XLA compiles one step (the FK and its Jacobian) once
        return jax.lax.fori_loop(0, steps, step, qb)

    return jax.vmap(one)(q)


def srs_kernel(
    P: SRSParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"], psi: Any
) -> tuple[Float[Array, "8 7"], Bool[Array, " 8"], Float[Array, " 8"]]:
    """SRS IK for one pose and one arm angle ψ (rad): q (8, 7) rad, valid (8,), margin (8,) rad (> 0
    exactly where valid: reachable, inside the limits, FK(q) = T within `ik_tolerances`)."""
    br = srs_branches(P, R_root_flange, p_root_flange, psi)
    q, joint_slack = br["q"], br["joint_slack"]
    R_t, p_t = jnp.asarray(R_root_flange), jnp.asarray(p_root_flange)
    if P.polish:
        q = wrap_to_limits(_polish(P.chain, q, R_t, p_t, P.polish), P.lower, P.upper)
        joint_slack = jnp.minimum(q - P.lower[None, :], P.upper[None, :] - q)
    margin_raw = jnp.minimum(br["reach_slack"], jnp.min(joint_slack, axis=-1))
    return finish_chain(P.chain, q, margin_raw, R_t, p_t)


def psi_samples(P: SRSParams, n_r: int = DEFAULT_N_R) -> Float[Array, " n_r"]:
    """n_r arm angles (rad) 2π i / n_r in [−π, π): sample 0 is ψ = 0 (the elbow in the reference
    half-plane, the arm's natural posture), then half a turn either way."""
    t = jnp.arange(n_r, dtype=P.lower.dtype) * (2.0 * math.pi / n_r)
    return jnp.where(t >= math.pi, t - 2.0 * math.pi, t)


def srs_candidates(
    P: SRSParams,
    R_root_flange: Float[ArrayLike, "3 3"],
    p_root_flange: Float[ArrayLike, "3"],
    n_r: int = DEFAULT_N_R,
) -> tuple[Float[Array, "m 7"], Bool[Array, " m"], Float[Array, " m"]]:
    """Every branch at each of `psi_samples`' n_r values, for one pose: q (8·n_r, 7) rad, valid (8·n_r,),
    margin (8·n_r,) rad; row 8 i + branch is sample i. Batch over poses with ``vmap`` (n_r static)."""
    return sampled_candidates(srs_kernel, P, R_root_flange, p_root_flange, psi_samples(P, n_r))


def with_samples(P: SRSParams, n_r: int) -> SRSParams:
    """``P`` with n_r arm-angle samples per pose, 1 ≤ n_r ≤ `MAX_N_R` (`ValueError` otherwise)."""
    return with_n_r(P, n_r, MAX_N_R, "the SRS arm-angle samples")


def family_kernel(
    P: SRSParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"]
) -> tuple[Float[Array, "m 7"], Bool[Array, " m"], Float[Array, " m"]]:
    """The family's kernel: `srs_candidates` at ``P.n_r`` samples, m = 8 n_r."""
    return srs_candidates(P, R_root_flange, p_root_flange, P.n_r)


FAMILY = IKFamily(
    "srs",
    N_BRANCH,
    build_srs,
    family_kernel,
    n_joints=N_JOINTS,
    candidates=lambda P: P.n_candidates,
    with_samples=with_samples,
)
