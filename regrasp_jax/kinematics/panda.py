"""The Panda family: the closed form of 7R arms like the Franka Emika Panda, q7 the free parameter (8 branches).

After He & Liu 2021, "Analytical inverse kinematics for Franka Emika Panda – a geometrical solver for
7-DOF manipulators with unconventional design" (ICCMA 2021): once q7 is fixed the other six joints follow
in closed form, and sampling q7 over its range covers the redundancy. Written, as `kinematics.ur`, from
the chain's axes at q = 0 in product-of-exponentials form (T(q) = e^{ξ1 q1} … e^{ξ7 q7} M, axes u_k
through points P_k in the root frame), not from the DH table, so that any URDF of such an arm is
accepted. The family (detected within `FAMILY_DETECT_REL`, scaled by the reach for lengths):

- axes 1, 2, 3 meet at the shoulder S, u1 ⟂ u2 ⟂ u3 and u3 = ±u1 (a ZYZ spherical shoulder);
- axes 5 and 6 meet at the wrist point W, u5 ⟂ u6; neither S nor W on axis 4 (the elbow);
- axis 4 and axis 7 anywhere (the Panda's offsets a4 = 0.0825, a5 = −0.0825, a7 = 0.088 included).

The solution for one pose T and one q7 (the paper's steps, in POE terms):

1. q7 and T give the pose of link 6, G6 = T M⁻¹ e^{−ξ7 q7}: the wrist point W_t = G6 W and the axis
   of joint 6, n = R_G6 u6 (joints 5, 6 do not move W; joints 1-3 do not move S);
2. |W_t − S| depends on q4 only (rotation about axis 4 of W's lever): cos(q4 − φ) from the law of
   cosines, q4 = φ ± acos (the elbow branches; the Panda's limits keep one);
3. the shoulder rotation Q = Rot1 Rot2 Rot3 must turn S→W (q4 known) onto S→W_t, which leaves one
   angle ψ about S→W_t; axis 5, Q Rot4 u5, must be ⟂ n (axes 5, 6 keep their right angle):
   A cos ψ + B sin ψ = −C, ψ = atan2(B, A) ± acos (the paper's two "wrist" branches);
4. Q = Rot1 Rot2 Rot3 with u3 = ±u1: q2 = ±atan2(|u1 × Q u1|, u1 · Q u1) (the shoulder branches),
   q1 from Q u1, q3 from the rest; Rot5 Rot6 = (Q Rot4)ᵀ R_G6: q5 turns u6 onto it, q6 the rest.

Branch order: index = 4 elbow + 2 wrist + shoulder (elbow 0: +acos in q4; wrist 0: +acos in ψ;
shoulder 0: sin q2 ≥ 0). All 8 are computed whatever the limits; validity decides.

Conventions at singularities (never NaN):
- shoulder (axes 1 and 3 aligned): below |sin q2| = WRIST_SING² (1e-16 in float64, 1e-6 in float32;
  `ik_tolerances`) q1 is at the centre of its range and q3 takes the rotation; above it q1 comes from
  the formula and q3 from what Q leaves, which absorbs q1's round-off about the nearly aligned axes;
- reach limit (elbow stretched or folded, |W_t − S| at the end of [D_min, D_max]): the acos argument is
  clipped and the reach slack is ≤ 0;
- wrist/elbow alignments where step 3 has no unique ψ (axis 6 along S→W_t, or axis 5 along S→W):
  ψ = ±π/2 from the zero direction of the reference frame; such targets are a set of measure zero and
  FK decides the branch's validity.

Validity and margins: `family.finish_chain` (reachable, inside the limits, FK(q) = T within
`ik_tolerances`); the margin (rad, > 0 exactly where valid) is the min of the reach slack / the upper
arm's lever about axis 4, the angular slack of step 3 (how far the cone of axis 5 about S→W_t is from
losing its crossing with the plane ⟂ n) and every joint's limit slack.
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
    TINY,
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
    basis,
    cross,
    dot,
    mm,
    mmt,
    mtm,
    mtv,
    mv,
    normalised,
    rot,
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
DEFAULT_N_R = IK_SAMPLES  # q7 samples per pose (the task's ``ik_samples``)
MAX_N_R = IK_SAMPLES_MAX  # the map's int8 ``branch`` holds a candidate's index 8 i + branch ≤ 127


@dataclass(frozen=True)
class PandaParams:
    """IK constants of one Panda-like arm (a pytree: arrays are leaves; chain, scales and flags static).

    In the root frame at q = 0: ``axes`` (7, 3) unit joint axes (the ideal arm's: u3 = ±u1, u2 ⟂ u1,
    u6 ⟂ u5 exactly), ``S`` (3,) m the shoulder, ``W`` (3,) m the wrist point, ``P4``/``P7`` (3,) m points
    on axes 4 and 7, ``R_M`` (3, 3)/``p_M`` (3,) m the flange pose. Law of cosines of q4: ``r_s``/``r_w``
    (3,) m the parts of S − P4 and W − P4 ⟂ axis 4, ``dh`` m the difference of their parts along it,
    ``d_min``/``d_max`` m the range of |W − S|. ``lower``/``upper`` (7,) rad. ``reach_scale`` m turns the
    reach slack into rad; ``polish``: Gauss-Newton steps on the URDF's chain for rounded URDF numbers.
    ``n_r``: the q7 samples `panda_candidates` takes per pose as the family's kernel (the task's
    ``ik_samples``, `with_samples`).
    """

    axes: Array
    S: Array
    W: Array
    P4: Array
    P7: Array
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
        return "panda"

    @property
    def is_opw(self) -> bool:
        """Never: the OPW closed form is a 6R family's."""
        return False

    @property
    def n_candidates(self) -> int:
        """K = 8 n_r: the candidates of one pose (`panda_candidates`)."""
        return N_BRANCH * self.n_r


_DATA = ["axes", "S", "W", "P4", "P7", "R_M", "p_M", "r_s", "r_w", "dh", "d_min", "d_max", "lower", "upper"]
jax.tree_util.register_dataclass(
    PandaParams, data_fields=_DATA, meta_fields=["chain", "reach_scale", "model_error", "polish", "n_r"]
)


def derive_panda(chain: Chain) -> tuple[dict[str, Any] | None, str]:
    """The ideal Panda-like arm of a 7-joint chain from its axes at q = 0, or (None, why not, in numbers).

    Axes count as orthogonal / parallel / meeting within `FAMILY_DETECT_REL` (rad, and that fraction of
    the reach in m), as `opw.derive_opw` does; the returned arm has those relations exactly (the meeting
    points by least squares), and `build_panda` measures its FK against the chain's.
    """
    if len(chain.axes) != N_JOINTS:
        return None, f"the chain has {len(chain.axes)} joints, not 7"
    tol = FAMILY_DETECT_REL
    meet_tol = FAMILY_DETECT_REL * chain_reach(chain)
    frames, T_flange0 = chain_fk_numpy(chain, np.zeros(N_JOINTS))
    u = [unit(f[:3, :3] @ np.asarray(chain.axes[k])) for k, f in enumerate(frames)]
    pts = [f[:3, 3] for f in frames]
    for i, j in ((0, 1), (1, 2), (4, 5)):
        if abs(u[i] @ u[j]) > tol:
            return None, (
                f"joint axes {i + 1} and {j + 1} are not orthogonal (cos = {u[i] @ u[j]:.3g}, tolerance {tol:g})"
            )
    sin13 = float(np.linalg.norm(np.cross(u[0], u[2])))
    if sin13 > tol:
        return None, f"joint axes 1 and 3 are not parallel at q = 0 (sin = {sin13:.3g}, tolerance {tol:g})"
    S, miss_s = line_meet(pts[0:3], u[0:3])
    W, miss_w = line_meet(pts[4:6], u[4:6])
    for what, miss in (("1, 2, 3 (no spherical shoulder)", miss_s), ("5 and 6", miss_w)):
        if miss > meet_tol:
            return None, (
                f"joint axes {what} do not meet (off by {miss:.3g} m, more than {tol:g} of the reach, "
                f"{meet_tol:.3g} m)"
            )
    # the ideal arm: the relations above exact
    u[1] = unit(u[1] - (u[1] @ u[0]) * u[0])
    u[2] = np.sign(u[2] @ u[0]) * u[0]
    u[5] = unit(u[5] - (u[5] @ u[4]) * u[4])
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
        P7=pts[6],
        P=[S, S, S, P4, W, W, pts[6]],  # a point on each ideal axis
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


def panda_fk_numpy(p: dict[str, Any], q: np.ndarray) -> np.ndarray:
    """T_root_flange (4, 4) of the ideal arm ``p`` (`derive_panda`) at q (7,) rad, product of exponentials."""
    T = np.eye(4)
    for k in range(N_JOINTS):
        E = np.eye(4)
        E[:3, :3] = axis_rot_numpy(p["axes"][k], q[k])
        E[:3, 3] = p["P"][k] - E[:3, :3] @ p["P"][k]
        T = T @ E
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = p["R_M"], p["p_M"]
    return T @ M


def build_panda(
    chain: Chain, lower: np.ndarray, upper: np.ndarray, n: int = 200
) -> tuple[PandaParams | None, str]:
    """Panda parameters of a 7-joint chain, verified by FK on ``n`` random q inside the limits; or (None, why).

    As `opw.closed_form_fit`: the largest |chain FK − ideal-arm FK| entry decides between the closed form as
    it is (≤ `FAMILY_VERIFY_TOL`), the closed form polished on the chain (what rounded URDF numbers explain),
    or not of the family.
    """
    p, reason = derive_panda(chain)
    if p is None:
        return None, f"not a Panda-type arm: {reason}"
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    err, polish, why = closed_form_fit("Panda", chain, lower, upper, lambda q: panda_fk_numpy(p, q), n)
    if why:
        return None, why
    # put on the device from the host: jnp.asarray(x, dtype) compiles a one-op kernel per process
    f = lambda x: jax.device_put(np.asarray(x, dtype=jnp.result_type(float)))  # noqa: E731
    return PandaParams(
        **{k: f(p[k]) for k in _DATA if k not in ("lower", "upper")},
        lower=f(lower),
        upper=f(upper),
        chain=chain,
        reach_scale=float(p["reach_scale"]),
        model_error=err if polish else 0.0,
        polish=polish,
    ), ""


def panda_branches(
    P: PandaParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"], q7: Any
) -> dict[str, Array]:
    """The 8 closed-form branches for one pose and one q7 (rad): q (8, 7) rad, reach_slack (8,) rad (the
    reach slack over ``reach_scale``), wrist_slack (8,) rad (step 3's), joint_slack (8, 7) rad."""
    R_t, p_t = jnp.asarray(R_root_flange), jnp.asarray(p_root_flange)
    dtype = p_t.dtype
    q7 = jnp.asarray(q7, dtype)
    b = jnp.arange(N_BRANCH, dtype=jnp.int32)
    elbow = 1.0 - 2.0 * ((b >> 2) & 1).astype(dtype)
    wrist = 1.0 - 2.0 * ((b >> 1) & 1).astype(dtype)
    shoulder = 1.0 - 2.0 * (b & 1).astype(dtype)
    u = [vec(P.axes[k]) for k in range(N_JOINTS)]
    S, W0, P4, P7 = vec(P.S), vec(P.W), vec(P.P4), vec(P.P7)
    centre = 0.5 * (P.lower + P.upper)
    _, _, sing_eps = ik_tolerances(dtype)
    Rt = [[R_t[i, j] for j in range(3)] for i in range(3)]
    RM = [[P.R_M[i, j] for j in range(3)] for i in range(3)]

    # 1. link 6's pose G6 = T M⁻¹ e^{−ξ7 q7}: the wrist point and the axis of joint 6
    Rot7 = rot(u[6], jnp.cos(q7), jnp.sin(q7))
    A = mmt(Rt, RM)  # R_t R_Mᵀ
    R_G6 = mmt(A, Rot7)
    x = [w - c for w, c in zip(W0, P7, strict=True)]
    x = [a + c - m for a, c, m in zip(mtv(Rot7, x), P7, vec(P.p_M), strict=True)]
    W_t = [a + c for a, c in zip(mv(A, x), vec(p_t), strict=True)]
    n = mv(R_G6, u[5])

    # 2. q4 from |W_t − S| (law of cosines about axis 4)
    k, Dn = normalised([w - s for w, s in zip(W_t, S, strict=True)])
    r_s, r_w = vec(P.r_s), vec(P.r_w)
    cos0 = dot(r_s, r_w)
    sin0 = dot(r_s, cross(u[3], r_w))
    amp = jnp.sqrt(cos0 * cos0 + sin0 * sin0)  # |r_s| |r_w| > 0 (derive_panda)
    phi = jnp.arctan2(sin0, cos0)
    arg = (dot(r_s, r_s) + dot(r_w, r_w) + P.dh * P.dh - Dn * Dn) / (2.0 * amp)
    q4 = phi + elbow * safe_acos(arg)
    reach = jnp.minimum(P.d_max - Dn, Dn - P.d_min)  # m; ≤ 0 where the acos argument is clipped

    # 3. ψ about S→W_t: axis 5 (Q Rot4 u5) ⟂ n, in the frames F_d (of S→W at q4) and F_t (of S→W_t)
    c4, s4 = jnp.cos(q4), jnp.sin(q4)
    Rot4 = rot(u[3], c4, s4)
    d = [
        a + p4 - s
        for a, p4, s in zip(mv(Rot4, [w - p4 for w, p4 in zip(W0, P4, strict=True)]), P4, S, strict=True)
    ]
    dd, _ = normalised(d)
    e1d, e2d = basis(dd)
    e1t, e2t = basis(k)
    a5 = mv(Rot4, u[4])
    a_d = [dot(a5, dd), dot(a5, e1d), dot(a5, e2d)]
    n_t = [dot(n, k), dot(n, e1t), dot(n, e2t)]
    cA = n_t[1] * a_d[1] + n_t[2] * a_d[2]
    cB = n_t[2] * a_d[1] - n_t[1] * a_d[2]
    cC = n_t[0] * a_d[0]
    rr = safe_sqrt(cA * cA + cB * cB)
    psi = safe_atan2(cB, cA, 0.0) + wrist * safe_acos(-cC / jnp.maximum(rr, TINY))
    # solvable iff the cone of half-angle θa about k meets the plane ⟂ n (θn: the angle of n to k)
    th_n = jnp.arctan2(safe_sqrt(n_t[1] * n_t[1] + n_t[2] * n_t[2]), n_t[0])
    th_a = jnp.arctan2(safe_sqrt(a_d[1] * a_d[1] + a_d[2] * a_d[2]), a_d[0])
    half = 0.5 * jnp.pi
    wrist_slack = jnp.minimum(
        jnp.minimum(th_n + th_a - half, 3.0 * half - th_n - th_a), half - jnp.abs(th_n - th_a)
    )
    cp, sp = jnp.cos(psi), jnp.sin(psi)
    # Q = F_t Rx(ψ) F_dᵀ: turns S→W (q4) onto S→W_t
    cols_t = [
        k,
        [cp * a + sp * c for a, c in zip(e1t, e2t, strict=True)],
        [cp * c - sp * a for a, c in zip(e1t, e2t, strict=True)],
    ]
    cols_d = [dd, e1d, e2d]
    Q = [[sum(cols_t[m][i] * cols_d[m][j] for m in range(3)) for j in range(3)] for i in range(3)]

    # 4a. shoulder: Q = Rot1 Rot2 Rot3 with u3 = ±u1
    v = mv(Q, u[0])
    w12 = cross(u[1], u[0])
    s2_mag = safe_sqrt(dot(cross(u[0], v), cross(u[0], v)))
    q2 = jnp.arctan2(shoulder * s2_mag, dot(u[0], v))
    # Only where sin q2 is below sing_eps² is q1 the convention's: above it the formula's q1 error
    # (round-off / sin q2) is a turn about the nearly aligned axes that q3 takes back, while q1 = centre
    # would leave sin q2 · |Δq1| (up to π sing_eps²: 3e-16 in float64, 3e-6 in float32) in FK
    sing = s2_mag < sing_eps * sing_eps
    q1_reg = safe_atan2(shoulder * dot(v, u[1]), shoulder * dot(v, w12), centre[0])
    q1 = jnp.where(sing, centre[0], q1_reg)
    R12 = mm(rot(u[0], jnp.cos(q1), jnp.sin(q1)), rot(u[1], jnp.cos(q2), jnp.sin(q2)))
    # q3 from what is left: near the singularity it absorbs q1's error along the aligned axes
    q3 = angle_about(mtm(R12, Q), u[2])
    # 4b. wrist: Rot5 Rot6 = (Q Rot4)ᵀ R_G6
    N = mtm(mm(Q, Rot4), R_G6)
    Nu6 = mv(N, u[5])
    q5 = safe_atan2(dot(Nu6, cross(u[4], u[5])), dot(Nu6, u[5]), 0.0)
    Rot5 = rot(u[4], jnp.cos(q5), jnp.sin(q5))
    q6 = angle_about(mtm(Rot5, N), u[5])

    lo, hi = P.lower, P.upper
    q16 = jnp.stack(jnp.broadcast_arrays(q1, q2, q3, q4, q5, q6, jnp.zeros(N_BRANCH, dtype)), axis=-1)
    q16 = wrap_to_limits(q16, lo, hi)
    q = jnp.concatenate([q16[:, :6], jnp.broadcast_to(q7, (N_BRANCH, 1))], axis=-1)
    joint_slack = jnp.minimum(q - lo[None, :], hi[None, :] - q)
    return dict(
        q=q,
        reach_slack=jnp.broadcast_to(reach / P.reach_scale, (N_BRANCH,)),
        wrist_slack=jnp.broadcast_to(wrist_slack, (N_BRANCH,)),
        joint_slack=joint_slack,
    )


def _polish(chain: Chain, q, R_t, p_t, steps: int):
    """``steps`` Gauss-Newton steps on joints 1-6 (q7 fixed: it is the sample) of FK(q) → T; q (8, 7) rad."""

    def one(qb):
        q7 = qb[6:]
        err = lambda x: pose_error(chain, jnp.concatenate([x, q7]), R_t, p_t)  # noqa: E731

        def step(_, x):
            e, J = err(x), jax.jacfwd(err)(x)
            H = J.T @ J + 1e-12 * jnp.eye(6, dtype=x.dtype)
            return x - jnp.linalg.solve(H, J.T @ e)

        # a loop rather than unrolled steps: XLA compiles one step (the FK and its Jacobian) once
        return jnp.concatenate([jax.lax.fori_loop(0, steps, step, qb[:6]), q7])

    return jax.vmap(one)(q)


def panda_kernel(
    P: PandaParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"], q7: Any
) -> tuple[Float[Array, "8 7"], Bool[Array, " 8"], Float[Array, " 8"]]:
    """Panda IK for one pose and one q7 (rad): q (8, 7) rad, valid (8,), margin (8,) rad (> 0 exactly where
    valid: reachable, inside the limits, FK(q) = T within `ik_tolerances`)."""
    br = panda_branches(P, R_root_flange, p_root_flange, q7)
    q, joint_slack = br["q"], br["joint_slack"]
    R_t, p_t = jnp.asarray(R_root_flange), jnp.asarray(p_root_flange)
    if P.polish:
        q = _polish(P.chain, q, R_t, p_t, P.polish)
        q = jnp.concatenate([wrap_to_limits(q[:, :6], P.lower[:6], P.upper[:6]), q[:, 6:]], axis=-1)
        joint_slack = jnp.minimum(q - P.lower[None, :], P.upper[None, :] - q)
    margin_raw = jnp.minimum(jnp.minimum(br["reach_slack"], br["wrist_slack"]), jnp.min(joint_slack, axis=-1))
    return finish_chain(P.chain, q, margin_raw, R_t, p_t)


def q7_samples(P: PandaParams, n_r: int = DEFAULT_N_R) -> Float[Array, " n_r"]:
    """n_r values of q7 (rad), the midpoints of n_r equal parts of its range (the ends, where its limit
    slack is 0, are never sampled)."""
    t = (jnp.arange(n_r, dtype=P.lower.dtype) + 0.5) / n_r
    return P.lower[6] + t * (P.upper[6] - P.lower[6])


def panda_candidates(
    P: PandaParams,
    R_root_flange: Float[ArrayLike, "3 3"],
    p_root_flange: Float[ArrayLike, "3"],
    n_r: int = DEFAULT_N_R,
) -> tuple[Float[Array, "m 7"], Bool[Array, " m"], Float[Array, " m"]]:
    """Every branch at each of `q7_samples`' n_r values, for one pose: q (8·n_r, 7) rad, valid (8·n_r,),
    margin (8·n_r,) rad; row 8 i + branch is sample i. Batch over poses with ``vmap`` (n_r static)."""
    return sampled_candidates(panda_kernel, P, R_root_flange, p_root_flange, q7_samples(P, n_r))


def with_samples(P: PandaParams, n_r: int) -> PandaParams:
    """``P`` with n_r q7 samples per pose, 1 ≤ n_r ≤ `MAX_N_R` (`ValueError` otherwise)."""
    return with_n_r(P, n_r, MAX_N_R, "the Panda's q7 samples")


def family_kernel(
    P: PandaParams, R_root_flange: Float[ArrayLike, "3 3"], p_root_flange: Float[ArrayLike, "3"]
) -> tuple[Float[Array, "m 7"], Bool[Array, " m"], Float[Array, " m"]]:
    """The family's kernel: `panda_candidates` at ``P.n_r`` samples, m = 8 n_r."""
    return panda_candidates(P, R_root_flange, p_root_flange, P.n_r)


FAMILY = IKFamily(
    "panda",
    N_BRANCH,
    build_panda,
    family_kernel,
    n_joints=N_JOINTS,
    candidates=lambda P: P.n_candidates,
    with_samples=with_samples,
)


# --- the closed form elementwise, in (cos, sin) pairs: the map's fused kernel (`maps.fused.cells_panda`) ----

# Round-off of the (cos, sin) solver (`panda_trig_branches`), found through its formulas: every angle is
# a quotient of unit-vector products by conditioning terms (`cond`): sin q2 (q1 and q3 about the nearly
# aligned axes 1 and 3), the sine of q4's acos (the elbow stretched or folded: q4, and every later
# angle through it), rr = sin θn sin θa (ψ's cone) and the sine of ψ's acos (the cone tangent to the
# plane ⟂ axis 6). Two of them compound (q4's error moves ψ's argument), so an angle's (cos, sin) pair
# is off by at most ROUNDOFF / cond² (float32: q4's acos argument alone carries ~4e-7 from
# |W_t − S|² over 2|r_s||r_w| = 0.26 m²; measured worst 1.6e-6 · cond⁻² on random poses x 128
# candidates, tests/test_panda_map.py): a test that reads an angle is a close call within
# band + ROUNDOFF / cond² of its threshold (a limit in cosine units moves by at most the angle's
# error, a capsule by at most its lever times it). The reference computing in the same precision
# errs as much again: ROUNDOFF covers both.
PANDA_ROUNDOFF_F32 = 4e-6
PANDA_ROUNDOFF_F64 = 1e-14


def panda_roundoff(dtype: Any) -> float:
    """`PANDA_ROUNDOFF_F32` or `PANDA_ROUNDOFF_F64`: the solver's angle round-off at cond = 1 (rad)."""
    return PANDA_ROUNDOFF_F32 if np.dtype(dtype) == np.float32 else PANDA_ROUNDOFF_F64


def _f(x) -> float:
    return float(np.asarray(x, dtype=np.float64))


def _fv(x) -> tuple[float, float, float]:
    x = np.asarray(x, dtype=np.float64)
    return (float(x[0]), float(x[1]), float(x[2]))


@dataclass(frozen=True)
class PandaTrig:
    """Static constants of `panda_trig_branches` (Python floats and float64 numpy, built once per arm).

    ``u`` the 7 unit axes; ``S``, ``W``, ``P4`` m; per q7 sample (`q7_samples`, n_r of them): ``c7``,
    ``s7`` (n_r,) its cosine and sine, ``x7`` (n_r, 3) m and ``n7`` (n_r, 3) the wrist point and axis
    6 of link 6 in the terms of the target (G6 = T M⁻¹ e^{−ξ7 q7} puts them at W_t = R_t R_Mᵀ x7 + p_t
    and n = R_t R_Mᵀ n7); ``R_M`` the flange rotation at q = 0; q4's law of cosines: ``c0`` m² = |r_s|² + |r_w|² + dh²,
    ``amp`` m² = |r_s||r_w|, ``cos_phi``/``sin_phi`` the angle φ of q4 = φ ± acos; per joint ``centre``
    rad and ``cos_half`` the cosine of half its range (a joint is inside iff cos(q − centre) > cos_half;
    every range of the family is shorter than 2π); ``elbow_args``: per elbow branch, the acos
    arguments (lo, hi) outside which its q4 is outside the limits for every target (None: never inside).
    """

    u: tuple[tuple[float, float, float], ...]
    S: tuple[float, float, float]
    W: tuple[float, float, float]
    P4: tuple[float, float, float]
    R_M: tuple[tuple[float, float, float], ...]
    c7: np.ndarray
    s7: np.ndarray
    x7: np.ndarray
    n7: np.ndarray
    c0: float
    amp: float
    cos_phi: float
    sin_phi: float
    d_min: float
    d_max: float
    reach_scale: float
    centre: tuple[float, ...]
    cos_half: tuple[float, ...]
    elbow_args: tuple[tuple[float, float] | None, ...]

    @staticmethod
    def of(P: PandaParams) -> PandaTrig:
        """The constants of ``P`` at its ``n_r`` q7 samples."""
        axes = np.asarray(P.axes, dtype=np.float64)
        lo, hi = np.asarray(P.lower, dtype=np.float64), np.asarray(P.upper, dtype=np.float64)
        if np.any(hi - lo >= 2.0 * np.pi):
            raise ValueError("a joint range of 2π or more: the (cos, sin) limit test needs a shorter one")
        S, W, P4, P7 = (np.asarray(x, dtype=np.float64) for x in (P.S, P.W, P.P4, P.P7))
        R_M, p_M = np.asarray(P.R_M, dtype=np.float64), np.asarray(P.p_M, dtype=np.float64)
        t = (np.arange(P.n_r) + 0.5) / P.n_r
        q7 = lo[6] + t * (hi[6] - lo[6])
        x7, n7 = [], []
        for q in q7:
            Rot7 = axis_rot_numpy(axes[6], q)
            # G6 = [A Rot7ᵀ | A (Rot7ᵀ (W − P7) + P7 − p_M) + p_t] with A = R_t R_Mᵀ, at W (the reference's step 1)
            x7.append(Rot7.T @ (W - P7) + P7 - p_M)
            n7.append(Rot7.T @ axes[5])
        r_s, r_w, u4 = (np.asarray(x, dtype=np.float64) for x in (P.r_s, P.r_w, axes[3]))
        cos0, sin0 = float(r_s @ r_w), float(r_s @ np.cross(u4, r_w))
        amp = math.hypot(cos0, sin0)
        phi = math.atan2(sin0, cos0)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        elbow_args: list[tuple[float, float] | None] = []
        for e in (1.0, -1.0):  # q4 = φ + e t, t = acos(arg) ∈ [0, π]: the t at which q4 is inside
            inside = []
            for m in range(-2, 3):
                a, b = sorted((e * (lo[3] + 2 * np.pi * m - phi), e * (hi[3] + 2 * np.pi * m - phi)))
                a, b = max(a, 0.0), min(b, np.pi)
                if a < b:
                    inside.append((a, b))
            if not inside:
                elbow_args.append(None)
                continue
            t_lo, t_hi = min(a for a, _ in inside), max(b for _, b in inside)
            elbow_args.append((math.cos(t_hi), math.cos(t_lo)))  # arg = cos t falls as t grows
        return PandaTrig(
            u=tuple(_fv(a) for a in axes),
            S=_fv(S),
            W=_fv(W),
            P4=_fv(P4),
            R_M=tuple(_fv(r) for r in R_M),
            c7=np.cos(q7),
            s7=np.sin(q7),
            x7=np.stack(x7),
            n7=np.stack(n7),
            c0=float(r_s @ r_s + r_w @ r_w + _f(P.dh) ** 2),
            amp=amp,
            cos_phi=math.cos(phi),
            sin_phi=math.sin(phi),
            d_min=_f(P.d_min),
            d_max=_f(P.d_max),
            reach_scale=float(P.reach_scale),
            centre=tuple(float(c) for c in centre),
            cos_half=tuple(float(math.cos(h)) for h in half),
            elbow_args=tuple(elbow_args),
        )


def _cdot(a, b):
    """a · b of a term vector and a constant one (Python floats: zeros cost nothing)."""
    out: Any = 0.0
    for x, y in zip(a, b, strict=True):
        if y != 0.0:
            out = out + (x if y == 1.0 else -x if y == -1.0 else x * y)
    return out


def _rot_const(u, c, s, x):
    """Rot(u; c, s) x for constant unit u and x (Rodrigues: c x + s u × x + (1 − c)(u · x) u), terms."""
    # Python floats, not numpy scalars: a float64 numpy scalar is not weakly typed, and would turn a
    # float32 solver's terms into float64 from here on
    ux = float(np.dot(u, x))
    uxx = np.cross(u, x)
    return [c * float(x[m] - ux * u[m]) + s * float(uxx[m]) + float(ux * u[m]) for m in range(3)]


def panda_trig_sample(K: PandaTrig, R_root_flange, p_root_flange, c7, s7, x7, n7) -> dict[str, Any]:
    """The terms of one q7 sample that no branch changes, elementwise over a block of poses.

    ``R_root_flange`` (3 x 3 terms), ``p_root_flange`` (3 terms, m): the targets; ``c7``, ``s7``, ``x7``
    (3 terms), ``n7`` (3 terms): the sample's (`PandaTrig`). Returns k (3 terms) the unit S→W_t, its
    frame e1t, e2t, n (3 terms) axis 6 and n_t the same in that frame, R_G6 (3 x 3 terms), arg (q4's
    acos argument, clipped), sin_acos (√(1 − arg²)), reach (rad, the reach slack over
    ``reach_scale``).
    """
    Rt = R_root_flange
    A = [[_cdot(Rt[i], K.R_M[j]) for j in range(3)] for i in range(3)]  # R_t R_Mᵀ
    W_t = [dot(A[i], x7) + p_root_flange[i] for i in range(3)]
    n = [dot(A[i], n7) for i in range(3)]
    # R_G6 = A Rot7ᵀ: Rot7ᵀ's columns are Rot7's rows, Rot(u7; c7, −s7) applied to e_j
    u7 = K.u[6]
    cols = [_rot_const(u7, c7, -s7, tuple(float(i == j) for i in range(3))) for j in range(3)]
    R_G6 = [[dot(A[i], cols[j]) for j in range(3)] for i in range(3)]
    k, Dn = normalised([w - s for w, s in zip(W_t, K.S, strict=True)])
    arg_raw = (K.c0 - Dn * Dn) / (2.0 * K.amp)
    arg = jnp.clip(arg_raw, -1.0, 1.0)
    sin_acos = safe_sqrt((1.0 - arg) * (1.0 + arg))
    reach = jnp.minimum(K.d_max - Dn, Dn - K.d_min) / K.reach_scale
    e1t, e2t = basis(k)
    n_t = [dot(n, k), dot(n, e1t), dot(n, e2t)]
    return dict(k=k, e1t=e1t, e2t=e2t, n=n, n_t=n_t, R_G6=R_G6, arg=arg, sin_acos=sin_acos, reach=reach)


def panda_trig_branches(K: PandaTrig, pre: dict[str, Any], elbow: Any, wrist: Any) -> dict[str, Any]:
    """Branches 4 elbow + 2 wrist + shoulder (shoulder 0, 1) of one q7 sample, elementwise, as (cos, sin).

    ``pre``: `panda_trig_sample`; ``elbow``, ``wrist``: 0 or 1 (ints, or int32 terms). The reference's steps (`panda_branches`) with every angle a normalised
    (cos, sin) pair from arithmetic and square roots: q4 turns φ by the acos, ψ turns atan2(B, A) by its
    acos, q1 and q3 are the components of Q u1 and Qᵀ u1 across u1 (over sin q2), q5 and q6 those of
    N u6 and Nᵀ u5 (N = Rot5 Rot6). The other shoulder is q1 + π, −q2, q3 + π with the same q4-q6.
    Returns ``trig``: per shoulder the 6 pairs (c_k, s_k) of q1-q6; ``limits``: per shoulder the 6 limit
    tests cos(q_k − centre_k) − cos_half_k (> 0 iff inside); ``wrist_g`` rr² − cC² (> 0 iff step 3 has
    a solution: the sign of the reference's wrist slack), ``cond`` the smallest conditioning term
    (sin q2, the sines of q4's and ψ's acos, rr: `panda_roundoff`).
    """
    # integer signs: a traced int32 branch index keeps the terms' float dtype
    e = 1 - 2 * elbow
    w_sign = 1 - 2 * wrist
    u = K.u
    arg, sa = pre["arg"], pre["sin_acos"]
    # q4 = φ + e·acos(arg)
    c4 = K.cos_phi * arg - K.sin_phi * (e * sa)
    s4 = K.sin_phi * arg + K.cos_phi * (e * sa)
    # S→W at q4, and axis 5 turned by q4
    d = [
        a + p - s for a, p, s in zip(_rot_const(u[3], c4, s4, np.subtract(K.W, K.P4)), K.P4, K.S, strict=True)
    ]
    dd, _ = normalised(d)
    e1d, e2d = basis(dd)
    a5 = _rot_const(u[3], c4, s4, u[4])
    a_d = [dot(a5, dd), dot(a5, e1d), dot(a5, e2d)]
    n_t, k, e1t, e2t = pre["n_t"], pre["k"], pre["e1t"], pre["e2t"]
    cA = n_t[1] * a_d[1] + n_t[2] * a_d[2]
    cB = n_t[2] * a_d[1] - n_t[1] * a_d[2]
    cC = n_t[0] * a_d[0]
    rr2 = cA * cA + cB * cB
    rr = safe_sqrt(rr2)
    wrist_g = rr2 - cC * cC
    inv = 1.0 / jnp.maximum(rr, TINY)
    x = jnp.clip(-cC * inv, -1.0, 1.0)
    sx = w_sign * safe_sqrt((1.0 - x) * (1.0 + x))
    ca, sb = cA * inv, cB * inv
    cp, sp = ca * x - sb * sx, sb * x + ca * sx  # ψ = atan2(B, A) + w·acos(x)
    cols_t = [
        k,
        [cp * a + sp * c for a, c in zip(e1t, e2t, strict=True)],
        [cp * c - sp * a for a, c in zip(e1t, e2t, strict=True)],
    ]
    cols_d = [dd, e1d, e2d]
    Q = [[sum(cols_t[m][i] * cols_d[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
    # shoulder 0 (sin q2 ≥ 0): v = Q u1 = c2 u1 + s2 (c1 (u2 × u1) + s1 u2), w = Qᵀ u1 likewise for q3
    u1, u2 = u[0], u[1]
    w12 = tuple(float(x_) for x_ in np.cross(u2, u1))
    v = [_cdot(Q[i], u1) for i in range(3)]
    wq = [sum(Q[i][j] * u1[i] for i in range(3) if u1[i] != 0.0) for j in range(3)]
    vu1, vu2, vw = _cdot(v, u1), _cdot(v, u2), _cdot(v, w12)
    s2 = safe_sqrt(vu2 * vu2 + vw * vw)
    inv2 = 1.0 / jnp.maximum(s2, TINY)
    c1, s1 = vw * inv2, vu2 * inv2
    sigma = float(np.dot(u[2], u1))  # u3 = σ u1: w = c2 u1 + s2 (cos σq3 (u1 × u2) + sin σq3 u2)
    u12 = tuple(-x_ for x_ in w12)
    c3, s3 = _cdot(wq, u12) * inv2, sigma * _cdot(wq, u2) * inv2
    c2 = vu1
    # wrist: N = (Q Rot4)ᵀ R_G6 = Rot5 Rot6; N u6 = Rot5 u6, Nᵀ u5 = Rot6ᵀ u5
    R_G6 = pre["R_G6"]
    n_w = pre["n"]  # axis 6 in the root frame
    a5w = [sum(Q[i][m] * a5[m] for m in range(3)) for i in range(3)]  # axis 5 in the root frame
    Qn = [sum(Q[m][i] * n_w[m] for m in range(3)) for i in range(3)]  # Qᵀ n
    # Rot4ᵀ Qᵀ n, with Rot4ᵀ = Rot(u4; c4, −s4) applied to a term vector
    u4 = u[3]
    ud = _cdot(Qn, u4)
    cr = cross(list(u4), Qn)
    Nu6 = [c4 * (Qn[m] - ud * u4[m]) - s4 * cr[m] + ud * u4[m] for m in range(3)]
    u56 = tuple(float(x_) for x_ in np.cross(u[4], u[5]))
    c5, s5 = _cdot(Nu6, u[5]), _cdot(Nu6, u56)
    Ntu5 = [sum(R_G6[m][i] * a5w[m] for m in range(3)) for i in range(3)]  # R_G6ᵀ Q Rot4 u5
    c6, s6 = _cdot(Ntu5, u[4]), _cdot(Ntu5, u56)
    n5 = 1.0 / jnp.maximum(safe_sqrt(c5 * c5 + s5 * s5), TINY)
    n6 = 1.0 / jnp.maximum(safe_sqrt(c6 * c6 + s6 * s6), TINY)
    c5, s5, c6, s6 = c5 * n5, s5 * n5, c6 * n6, s6 * n6
    shared = [(c4, s4), (c5, s5), (c6, s6)]
    trig = [
        [(c1, s1), (c2, s2), (c3, s3), *shared],
        [(-c1, -s1), (c2, -s2), (-c3, -s3), *shared],
    ]
    cc = [math.cos(c) for c in K.centre]
    sc = [math.sin(c) for c in K.centre]
    tail = [c * cc[3 + m] + s * sc[3 + m] - K.cos_half[3 + m] for m, (c, s) in enumerate(shared)]
    limits = [
        [c * cc[m] + s * sc[m] - K.cos_half[m] for m, (c, s) in enumerate(tr[:3])] + tail for tr in trig
    ]
    cond = jnp.minimum(jnp.minimum(s2, sa), jnp.minimum(rr, jnp.abs(sx)))
    return dict(trig=trig, limits=limits, wrist_g=wrist_g, cond=cond)
