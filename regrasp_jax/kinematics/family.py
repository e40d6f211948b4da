"""What every IK family shares: the parameters pytree, the validity rule of a branch, and safe math.

A branch is valid iff it is reachable, inside the joint limits and FK(q) matches the target (the
tolerances of `regrasp_jax.tolerances`); its margin (rad) is > 0 exactly where it is valid. A family
(`kinematics.opw`, `kinematics.numeric`, …) is an `IKFamily`: a builder that derives its parameters from
a chain (or says why it does not apply) and a kernel for ONE pose, batched with ``vmap``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from regrasp_jax.kinematics.chain import Chain, chain_frames
from regrasp_jax.tolerances import ik_tolerances

TINY = 1e-30


TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class IKParams:
    """IK constants for one arm (a pytree: arrays are leaves; chain, flags and scales are static).

    OPW: ``a1 a2 b c1 c2 c3 c4`` m (0-d), ``offsets`` (6,) rad, ``signs`` (6,) ±1, ``R_root_base`` (3, 3),
    ``p_root_base`` (3,), ``R_tool_flange`` (3, 3), ``p_tool_flange`` (3,) m; ``lower``/``upper`` (6,)
    rad; ``seeds`` (64, 6) rad for the numeric fallback; ``reach_scale`` m turns reach slack into rad.
    """

    a1: Array
    a2: Array
    b: Array
    c1: Array
    c2: Array
    c3: Array
    c4: Array
    offsets: Array
    signs: Array
    lower: Array
    upper: Array
    R_root_base: Array
    p_root_base: Array
    R_tool_flange: Array
    p_tool_flange: Array
    seeds: Array
    chain: Chain
    family: str  # the `IKFamily` name: "opw", "ur", "numeric" (the Panda's params are its own pytree)
    reach_scale: float
    # A closed form fitted to a URDF whose numbers are rounded misses its FK by ``model_error`` (m and
    # rotation entries); ``polish`` Gauss-Newton steps on the URDF's own chain then make FK(q) = T exact.
    model_error: float = 0.0
    polish: int = 0

    @property
    def is_opw(self) -> bool:
        """Whether the arm has the OPW closed form."""
        return self.family == "opw"

    def describe(self) -> dict[str, Any]:
        """The OPW parameters as plain floats (for reports)."""
        out: dict[str, Any] = {k: float(getattr(self, k)) for k in ("a1", "a2", "b", "c1", "c2", "c3", "c4")}
        out["offsets"] = [float(v) for v in np.asarray(self.offsets)]
        out["signs"] = [int(v) for v in np.asarray(self.signs)]
        return out


_DATA_FIELDS = [
    "a1", "a2", "b", "c1", "c2", "c3", "c4", "offsets", "signs", "lower", "upper",
    "R_root_base", "p_root_base", "R_tool_flange", "p_tool_flange", "seeds",
]  # fmt: skip


jax.tree_util.register_dataclass(
    IKParams,
    data_fields=_DATA_FIELDS,
    meta_fields=["chain", "family", "reach_scale", "model_error", "polish"],
)


Kernel = Callable[[Any, Any, Any], tuple[Array, Array, Array]]


@dataclass(frozen=True)
class IKFamily:
    """One family of arms: ``build(chain, lower, upper)`` → (params or None, why not); ``kernel``.

    ``kernel(params, R_root_flange (3, 3), p_root_flange (3,))`` → q (K, n_joints) rad, valid (K,),
    margin (K,) rad; written for one pose. K, the candidates a pose gets, is ``n_branch`` (the closed
    forms' and the numeric fallback's 8 branches) unless ``candidates(params)`` says otherwise (the
    7R families' 8 branches at each sample of q7 or the arm angle). ``params`` is an `IKParams` for the 6R families,
    the family's own pytree otherwise (with ``family``, ``chain``, ``lower``, ``upper``,
    ``reach_scale`` and ``model_error`` as `IKParams` has them). ``n_joints``: the chains it is tried
    on. ``with_samples(params, n_r)``: the params with n_r samples of a redundant arm's free joint
    (None: the family has no free joint). ``branch_terms``: a closed form's elementwise solver
    (``kinematics.ur.ur_branch_terms``), which lets the map's fused kernel
    (``maps.fused.cells_by_branch``) solve one branch over a whole block of cells; None: the map uses
    the kernel per cell.
    """

    name: str
    n_branch: int
    build: Callable[[Chain, np.ndarray, np.ndarray], tuple[Any, str]]
    kernel: Kernel
    branch_terms: Callable[..., dict[str, Any]] | None = None
    n_joints: int = 6
    candidates: Callable[[Any], int] | None = None
    with_samples: Callable[[Any, int], Any] | None = None


def safe_sqrt(x):
    return jnp.sqrt(jnp.where(x > TINY, x, TINY))


def safe_atan2(y, x, default):
    """atan2 with a finite gradient everywhere; ``default`` where (x, y) = (0, 0)."""
    ok = x * x + y * y > TINY
    return jnp.where(ok, jnp.arctan2(jnp.where(ok, y, 0.0), jnp.where(ok, x, 1.0)), default)


def safe_acos(a):
    a = jnp.clip(a, -1.0, 1.0)
    return jnp.arctan2(safe_sqrt(1.0 - a * a), a)


def sampled_candidates(kernel: Callable[..., Any], P: Any, R_root_flange, p_root_flange, samples):
    """A 7R family's candidates for one pose: ``kernel(P, R, p, s)`` (its branches at one sample s of the
    free parameter) at each of ``samples`` (n_r,): q (n_branch·n_r, n) rad, valid and margin
    (n_branch·n_r,); row n_branch·i + branch is sample i."""
    qs, valid, margin = jax.vmap(kernel, in_axes=(None, None, None, 0))(
        P, R_root_flange, p_root_flange, samples
    )
    return qs.reshape(-1, qs.shape[-1]), valid.reshape(-1), margin.reshape(-1)


def with_n_r(P: Any, n_r: int, max_n_r: int, what: str) -> Any:
    """``P`` with n_r samples per pose of its free parameter, 1 ≤ n_r ≤ max_n_r (`ValueError` naming
    ``what`` otherwise)."""
    if not (isinstance(n_r, int) and 1 <= n_r <= max_n_r):
        raise ValueError(f"n_r = {n_r!r}: {what} must be an integer in 1..{max_n_r}")
    return dataclasses.replace(P, n_r=n_r)


def wrap_to_limits(q, lower, upper):
    """The representative q + 2πk nearest the centre of each joint's range."""
    c = jnp.broadcast_to(0.5 * (lower + upper), q.shape)
    d = q - c
    return c + d - TWO_PI * jnp.round(d / TWO_PI)


def fk_errors(chain: Chain, q, R_t, p_t):
    """Largest position (m) and rotation-entry errors of FK(q) against the target; q (..., n)."""
    R, p = chain_frames(chain, q)[-1]
    ep = jnp.max(jnp.stack([jnp.abs(p[i] - p_t[i]) for i in range(3)], axis=-1), axis=-1)
    er = jnp.max(
        jnp.stack([jnp.abs(R[i][j] - R_t[i, j]) for i in range(3) for j in range(3)], axis=-1), axis=-1
    )
    return ep, er


def pose_error(chain: Chain, q, R_t, p_t):
    """(12,) error: target minus FK position (m) and rotation entries R_t - R(q).

    The full rotation difference (|·|² = 4(1 - cos angle)) has its only zero at R = R_t; a cross-product
    error would also vanish at half-turns and trap a solver there.
    """
    R, p = chain_frames(chain, q)[-1]
    terms = [p_t[i] - p[i] for i in range(3)] + [R_t[i, j] - R[i][j] for i in range(3) for j in range(3)]
    return jnp.stack([jnp.asarray(e) for e in terms])


def newton_polish(chain: Chain, q, R_t, p_t, steps: int):
    """``steps`` Gauss-Newton steps of FK(q) → T on the chain, per branch; q (n_branch, 6) rad.

    From a closed form of a nearby ideal arm (µm away) each step squares the error, so two reach round-off.
    """

    def one(qb):
        err = lambda x: pose_error(chain, x, R_t, p_t)  # noqa: E731
        for _ in range(steps):
            e, J = err(qb), jax.jacfwd(err)(qb)
            H = J.T @ J + 1e-12 * jnp.eye(6, dtype=qb.dtype)
            qb = qb - jnp.linalg.solve(H, J.T @ e)
        return qb

    return jax.vmap(one)(q)


def base_tool_terms(P: IKParams, R_root_flange, p_root_flange) -> tuple[list[list[Any]], list[Any]]:
    """T_base_tool = inv(T_root_base) T_root_flange inv(T_tool_flange) of a closed form, as scalar sums."""
    R_rf, p_rf = jnp.asarray(R_root_flange), jnp.asarray(p_root_flange)
    Rb, pb, Rt, pt = P.R_root_base, P.p_root_base, P.R_tool_flange, P.p_tool_flange
    rr = range(3)
    A = [[sum(Rb[m, i] * R_rf[m, j] for m in rr) for j in rr] for i in rr]
    a = [sum(Rb[m, i] * (p_rf[m] - pb[m]) for m in rr) for i in rr]
    Rbt = [[sum(A[i][m] * Rt[j, m] for m in rr) for j in rr] for i in rr]
    return Rbt, [a[i] - sum(Rbt[i][m] * pt[m] for m in rr) for i in rr]


def closed_form_result(P: IKParams, br: dict[str, Any], R_root_flange, p_root_flange):
    """q (n_branch, 6) rad, valid and margin of a closed form's branches ``br`` for one pose.

    ``br``: ``q``, ``joint_slack`` (n_branch, 6) and ``reach_slack`` (n_branch,); the branches are
    polished on the URDF's chain when the closed form misses it by round-off (``P.polish``).
    """
    q, joint_slack = br["q"], br["joint_slack"]
    R_t, p_t = jnp.asarray(R_root_flange), jnp.asarray(p_root_flange)
    if P.polish:
        q = wrap_to_limits(newton_polish(P.chain, q, R_t, p_t, P.polish), P.lower, P.upper)
        joint_slack = jnp.minimum(q - P.lower[None, :], P.upper[None, :] - q)
    margin_raw = jnp.minimum(br["reach_slack"], jnp.min(joint_slack, axis=-1))
    return finish(P, q, margin_raw, R_t, p_t)


def finish(P: IKParams, q, margin_raw, R_t, p_t):
    """valid and margin (> 0 exactly where valid) from branch joints and their raw slack."""
    return finish_chain(P.chain, q, margin_raw, R_t, p_t)


def finish_chain(chain: Chain, q, margin_raw, R_t, p_t):
    """`finish` on a chain of any number of joints: q (n_branch, n) rad, margin_raw (n_branch,) rad."""
    pos_tol, rot_tol, _ = ik_tolerances(q.dtype)
    ep, er = fk_errors(chain, q, R_t, p_t)
    fk_ok = (ep <= pos_tol) & (er <= rot_tol)
    finite = jnp.all(jnp.isfinite(q), axis=-1) & jnp.isfinite(margin_raw)
    valid = (margin_raw > 0) & fk_ok & finite
    margin = jnp.where(fk_ok & finite, margin_raw, jnp.minimum(margin_raw, -pos_tol))
    margin = jnp.where(jnp.isfinite(margin), margin, -1.0)
    return jnp.where(jnp.isfinite(q), q, 0.0), valid, margin


def numeric_seeds(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """64 fixed seeds (64, 6) rad: every joint at its centre ± min(range/4, π/2), all 2^6 combinations.

    Seed k has joint j on the + side where bit j of k is set; the first 8 seeds vary joints 1, 2, 3
    (shoulder and elbow), the wrist's signs change slowest.
    """
    c = 0.5 * (lower + upper)
    d = np.minimum(0.25 * (upper - lower), 0.5 * np.pi)
    bits = (np.arange(64)[:, None] >> np.arange(6)[None, :]) & 1
    return c[None, :] + np.where(bits == 1, d[None, :], -d[None, :])


def make_params(
    p: dict[str, Any],
    chain: Chain,
    lower: np.ndarray,
    upper: np.ndarray,
    family: str,
    reach_scale: float,
    model_error: float = 0.0,
    polish: int = 0,
) -> IKParams:
    """An ``IKParams`` from a dict of OPW-style constants (``a1 … c4``, ``offsets``, ``signs``,
    ``T_root_base``, ``T_tool_flange``); families without such constants pass placeholders."""
    # put on the device from the host: jnp.asarray(x, dtype) compiles a one-op kernel per process
    f = lambda x: jax.device_put(np.asarray(x, dtype=jnp.result_type(float)))  # noqa: E731
    return IKParams(
        a1=f(p["a1"]),
        a2=f(p["a2"]),
        b=f(p["b"]),
        c1=f(p["c1"]),
        c2=f(p["c2"]),
        c3=f(p["c3"]),
        c4=f(p["c4"]),
        offsets=f(p["offsets"]),
        signs=f(p["signs"]),
        lower=f(lower),
        upper=f(upper),
        R_root_base=f(p["T_root_base"][:3, :3]),
        p_root_base=f(p["T_root_base"][:3, 3]),
        R_tool_flange=f(p["T_tool_flange"][:3, :3]),
        p_tool_flange=f(p["T_tool_flange"][:3, 3]),
        seeds=f(numeric_seeds(lower, upper)),
        chain=chain,
        family=family,
        reach_scale=reach_scale,
        model_error=float(model_error),
        polish=int(polish),
    )
