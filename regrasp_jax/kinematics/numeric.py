"""The numeric family: damped least squares from 64 seeds, clustered into branches, for 6R arms without a closed form.

The seeds are the 2^6 corners of a box around the centre of the joint ranges (each joint at its centre
± a quarter of its range, at most π/2), so every combination of "shoulder, elbow, wrist this way or
that" starts somewhere. Each seed runs ``NUMERIC_ITERATIONS`` steps of damped least squares; the
converged, valid solutions are then clustered: one that lies within ``DISTINCT_RAD`` of an earlier
valid one in every joint (mod 2π) is the same branch. The first ``NUMERIC_BRANCHES`` distinct branches
fill the kernel's slots (the arms this package meets have at most 8); empty slots are invalid, with
the best margins of the seeds that did not converge. Slower than a closed form (64 solves a pose);
how many of the closed forms' branches it finds is measured in ``tests/test_ik_ur.py`` and stated in
the README. Its verdict per branch follows the same validity rule (`kinematics.family`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from regrasp_jax.kinematics.chain import Chain
from regrasp_jax.kinematics.family import (
    TWO_PI,
    IKFamily,
    IKParams,
    finish,
    fk_errors,
    make_params,
    pose_error,
    wrap_to_limits,
)
from regrasp_jax.tolerances import ik_tolerances

# Numeric fallback: iterations of damped least squares from each seed.
NUMERIC_ITERATIONS = 40


# Levenberg-Marquardt damping λ = NUMERIC_DAMPING |e|² (Yamashita-Fukushima); step capped per joint (rad).
NUMERIC_DAMPING = 1e-2


NUMERIC_MAX_STEP = 0.3


NUMERIC_BRANCHES = 8  # the kernel's branch slots, as the closed forms have


# Two valid solutions closer than this in every joint (rad, mod 2π) are one branch: converged solutions
# of one branch agree to ~1e-9 rad, distinct branches of a 6R arm differ by far more than this.
DISTINCT_RAD = 1e-4


def numeric_kernel(P: IKParams, R_root_flange, p_root_flange):
    """Damped-least-squares IK from ``P.seeds`` (64, 6), clustered: q (8, 6) rad, valid (8,), margin (8,) rad."""
    R_t = jnp.asarray(R_root_flange)
    p_t = jnp.asarray(p_root_flange)
    lo, hi = P.lower.astype(p_t.dtype), P.upper.astype(p_t.dtype)
    err = lambda q: pose_error(P.chain, q, R_t, p_t)  # noqa: E731

    def step(_, q):
        e = err(q)
        J = jax.jacfwd(err)(q)
        # damping vanishes with the error: Gauss-Newton (quadratic) near a solution
        lam = NUMERIC_DAMPING * jnp.sum(e * e) + 1e-12
        H = J.T @ J + lam * jnp.eye(6, dtype=q.dtype)
        dq = -spd_solve(H, J.T @ e)
        scale = jnp.minimum(1.0, NUMERIC_MAX_STEP / (jnp.max(jnp.abs(dq)) + 1e-30))
        q = wrap_to_limits(q + scale * dq, lo, hi)
        return jnp.clip(q, lo, hi)

    solve = lambda q0: jax.lax.fori_loop(0, NUMERIC_ITERATIONS, step, q0)  # noqa: E731
    q = jax.vmap(solve)(P.seeds.astype(p_t.dtype))
    pos_tol, rot_tol, _ = ik_tolerances(q.dtype)
    ep, er = fk_errors(P.chain, q, R_t, p_t)
    joint_slack = jnp.min(jnp.minimum(q - lo[None, :], hi[None, :] - q), axis=-1)
    margin_raw = jnp.minimum(jnp.minimum(joint_slack, (pos_tol - ep) / P.reach_scale), rot_tol - er)
    q, valid, margin = finish(P, q, margin_raw, R_t, p_t)
    return distinct_branches(q, valid, margin, NUMERIC_BRANCHES)


def spd_solve(H, b):
    """x (n,) with H x = b for a small symmetric positive definite H (n, n): Cholesky, unrolled.

    Elementwise scalar steps that vmap turns into vector operations over the batch; XLA's batched
    LAPACK solve of tiny matrices costs several times more on a CPU.
    """
    n = b.shape[-1]
    L: list[list] = [[None] * n for _ in range(n)]
    for j in range(n):
        d = H[j, j] - sum(L[j][k] * L[j][k] for k in range(j))
        L[j][j] = jnp.sqrt(jnp.maximum(d, 1e-300))
        for i in range(j + 1, n):
            L[i][j] = (H[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y: list = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x: list = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)


def distinct_branches(q, valid, margin, n_branch: int):
    """The first ``n_branch`` distinct valid solutions of (q (n_seed, 6), valid, margin), then the best others.

    A valid solution within ``DISTINCT_RAD`` (every joint, mod 2π) of an earlier valid one is a
    duplicate: it is not valid again, and its margin becomes ``-DISTINCT_RAD`` (> 0 stays exactly
    where valid). Returns q (n_branch, 6) rad, valid (n_branch,), margin (n_branch,) rad.
    """
    n_seed = q.shape[0]
    d = q[:, None, :] - q[None, :, :]
    d = d - TWO_PI * jnp.round(d / TWO_PI)
    near = jnp.max(jnp.abs(d), axis=-1) < DISTINCT_RAD
    earlier = jnp.arange(n_seed)[None, :] < jnp.arange(n_seed)[:, None]
    duplicate = jnp.any(near & earlier & valid[None, :], axis=1)
    first = valid & ~duplicate
    margin = jnp.where(valid & duplicate, jnp.minimum(margin, -DISTINCT_RAD), margin)
    # the distinct branches in seed order, then the others by decreasing margin
    key = jnp.where(first, jnp.arange(n_seed, dtype=margin.dtype) - n_seed, -margin)
    order = jnp.argsort(key)[:n_branch]
    return q[order], first[order], margin[order]


def build_numeric(chain: Chain, lower: np.ndarray, upper: np.ndarray) -> tuple[IKParams | None, str]:
    """Parameters of the numeric fallback: any 6R chain (placeholder OPW constants, unused)."""
    p = dict(a1=0.0, a2=0.0, b=0.0, c1=0.0, c2=1.0, c3=1.0, c4=0.0, offsets=np.zeros(6), signs=np.ones(6))
    p["T_root_base"] = np.eye(4)
    p["T_tool_flange"] = np.eye(4)
    return make_params(p, chain, lower, upper, "numeric", 1.0), ""


FAMILY = IKFamily("numeric", NUMERIC_BRANCHES, build_numeric, numeric_kernel)
