"""Signed distances as JAX kernels for ONE point or primitive pair (callers vmap); negative inside.

Every kernel is differentiable and NaN-free, gradients included: norms of vectors that may vanish go
through `_safe_norm` (the double-where trick), so kinks (box corners, edges, a degenerate segment) give
finite, if arbitrary, subgradients.

The part itself is tested by surface samples against the hand boxes (``maps.reference``), so no mesh
SDF is needed here.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from regrasp_jax._typing import ArrayLike, Scalar
from regrasp_jax.tolerances import PARALLEL_EDGE_EPS

#: Golden-section contraction per iteration, (√5 − 1)/2.
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _safe_norm(v: Float[Array, "3"]) -> Float[Array, ""]:
    """Euclidean norm with a zero (not NaN) gradient at v = 0."""
    sq = jnp.sum(v * v)
    nonzero = sq > 0.0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def sdf_box(p: Float[ArrayLike, "3"], half_extents: Float[ArrayLike, "3"]) -> Float[Array, ""]:
    """Exact signed distance (m) from p to an origin-centred, axis-aligned box; negative inside.

    p (3,) in the box frame, half_extents (3,) m.
    """
    p = jnp.asarray(p)
    q = jnp.abs(p) - jnp.asarray(half_extents, dtype=p.dtype)
    outside = _safe_norm(jnp.maximum(q, 0.0))
    inside = jnp.minimum(jnp.max(q), 0.0)
    return outside + inside


def sdf_box_posed(
    p: Float[ArrayLike, "3"], T_world_box: Float[ArrayLike, "4 4"], half_extents: Float[ArrayLike, "3"]
) -> Float[Array, ""]:
    """Signed distance (m) from world point p (3,) to the box at T_world_box (4, 4), half_extents (3,)."""
    T = jnp.asarray(T_world_box)
    p_box = T[:3, :3].T @ (jnp.asarray(p, dtype=T.dtype) - T[:3, 3])
    return sdf_box(p_box, half_extents)


def _segment_param(
    p: Float[Array, "3"], a: Float[Array, "3"], b: Float[Array, "3"]
) -> tuple[Float[Array, ""], Float[Array, "3"]]:
    """Parameter t in [0, 1] of the point of segment ab closest to p, and that point; a == b is fine."""
    ab = b - a
    denom = jnp.sum(ab * ab)
    nonzero = denom > 0.0
    t = jnp.where(nonzero, jnp.sum((p - a) * ab) / jnp.where(nonzero, denom, 1.0), 0.0)
    t = jnp.clip(t, 0.0, 1.0)
    return t, a + t * ab


def sdf_capsule(
    p: Float[ArrayLike, "3"], a: Float[ArrayLike, "3"], b: Float[ArrayLike, "3"], radius: Scalar
) -> Float[Array, ""]:
    """Signed distance (m) from p (3,) to the capsule of axis a (3,) → b (3,) and radius (m)."""
    p = jnp.asarray(p)
    a = jnp.asarray(a, dtype=p.dtype)
    b = jnp.asarray(b, dtype=p.dtype)
    _, closest = _segment_param(p, a, b)
    return _safe_norm(p - closest) - radius


def sdf_halfspace(
    p: Float[ArrayLike, "3"], normal: Float[ArrayLike, "3"], offset: Scalar
) -> Float[Array, ""]:
    """normal·p − offset (m): the signed distance to {x: normal·x ≤ offset} for a unit normal (3,)."""
    p = jnp.asarray(p)
    return jnp.sum(jnp.asarray(normal, dtype=p.dtype) * p) - offset


def box_box_separation(
    T_a: Float[ArrayLike, "4 4"],
    half_a: Float[ArrayLike, "3"],
    T_b: Float[ArrayLike, "4 4"],
    half_b: Float[ArrayLike, "3"],
) -> Float[Array, ""]:
    """Separating-axis margin (m) of two boxes: > 0 iff they are disjoint; negative = SAT penetration.

    T_a, T_b (4, 4) world poses, half_a, half_b (3,) half extents. The value is the max over the 15
    SAT axes (3 + 3 faces, 9 edge cross products, unit length) of |d·n| − r_a(n) − r_b(n): a lower
    bound on the distance, equal to it when the closest features are parallel faces, continuous and
    1-Lipschitz in the translation. Cross axes of parallel edges are masked (−inf), not NaN.
    """
    T_a = jnp.asarray(T_a)
    T_b = jnp.asarray(T_b, dtype=T_a.dtype)
    half_a = jnp.asarray(half_a, dtype=T_a.dtype)
    half_b = jnp.asarray(half_b, dtype=T_a.dtype)
    return _sat_gap(T_a[:3, :3], half_a, T_b[:3, :3], half_b, T_b[:3, 3] - T_a[:3, 3])


def _sat_gap(R_a: Array, half_a: Array, R_b: Array | None, half_b: Array, d: Array) -> Array:
    """max over the 15 SAT axes n of |d·n| − r_a(n) − r_b(n); ``R_b`` None: the identity."""
    # Rows are the box axes in the world frame.
    A = R_a.T
    B = jnp.eye(3, dtype=R_a.dtype) if R_b is None else R_b.T
    cross = jnp.cross(A[:, None, :], B[None, :, :]).reshape(9, 3)
    axes = jnp.concatenate([A, B, cross], axis=0)
    sq = jnp.sum(axes * axes, axis=1)
    valid = sq > PARALLEL_EDGE_EPS**2
    n = axes / jnp.sqrt(jnp.where(valid, sq, 1.0))[:, None]
    r_a = jnp.abs(n @ R_a) @ half_a
    r_b = jnp.abs(n if R_b is None else n @ R_b) @ half_b
    gap = jnp.abs(n @ d) - r_a - r_b
    return jnp.max(jnp.where(valid, gap, -jnp.inf))


def box_aabb_separation(
    T_a: Float[ArrayLike, "4 4"],
    half_a: Float[ArrayLike, "3"],
    center_b: Float[ArrayLike, "3"],
    half_b: Float[ArrayLike, "3"],
) -> Float[Array, ""]:
    """`box_box_separation` of a box and an axis-aligned one (centre (3,), half extents (3,)), in m.

    The same 15 axes and the same arithmetic with the second box's rotation the identity, whose
    products by 1 and sums with 0 are exact: the value equals `box_box_separation`'s bit for bit, at
    about half its cost (the table of a map is such a box).
    """
    T_a = jnp.asarray(T_a)
    half_a = jnp.asarray(half_a, dtype=T_a.dtype)
    center_b = jnp.asarray(center_b, dtype=T_a.dtype)
    half_b = jnp.asarray(half_b, dtype=T_a.dtype)
    return _sat_gap(T_a[:3, :3], half_a, None, half_b, center_b - T_a[:3, 3])


def segment_box_distance(
    a: Float[ArrayLike, "3"],
    b: Float[ArrayLike, "3"],
    T_world_box: Float[ArrayLike, "4 4"],
    half_extents: Float[ArrayLike, "3"],
    iters: int = 24,
) -> Float[Array, ""]:
    """min over t ∈ [0, 1] of the box's signed distance (m) at a + t(b − a); capsule vs box = this − radius.

    a, b (3,) world points, T_world_box (4, 4), half_extents (3,). The signed distance of a convex body
    is convex along a line, so a golden-section search brackets the minimiser; the result is never
    below the true minimum and at most |b − a|·GOLDEN**iters above it (24 iterations: ≈ 1e-5·|b − a|).
    The search points do not depend on a, b or the box (only comparisons do), so the gradient is the
    box SDF's gradient at the found t: the envelope theorem's answer.
    """
    T = jnp.asarray(T_world_box)
    R, t0 = T[:3, :3], T[:3, 3]
    a_box = R.T @ (jnp.asarray(a, dtype=T.dtype) - t0)
    b_box = R.T @ (jnp.asarray(b, dtype=T.dtype) - t0)
    half = jnp.asarray(half_extents, dtype=T.dtype)

    def f(t: Float[Array, ""]) -> Float[Array, ""]:
        return sdf_box(a_box + t * (b_box - a_box), half)

    def step(_: int, state: tuple[Array, Array, Array, Array, Array, Array]) -> tuple[Array, ...]:
        lo, hi, x1, x2, f1, f2 = state
        left = f1 <= f2  # the minimiser lies in [lo, x2]
        new_lo = jnp.where(left, lo, x1)
        new_hi = jnp.where(left, x2, hi)
        probe = jnp.where(left, new_hi - GOLDEN * (new_hi - new_lo), new_lo + GOLDEN * (new_hi - new_lo))
        f_probe = f(probe)
        new_x1 = jnp.where(left, probe, x2)
        new_x2 = jnp.where(left, x1, probe)
        new_f1 = jnp.where(left, f_probe, f2)
        new_f2 = jnp.where(left, f1, f_probe)
        return new_lo, new_hi, new_x1, new_x2, new_f1, new_f2

    zero = jnp.zeros((), dtype=T.dtype)
    one = jnp.ones((), dtype=T.dtype)
    x1 = one - GOLDEN
    x2 = zero + GOLDEN
    state = (zero, one, x1, x2, f(x1), f(x2))
    _, _, _, _, f1, f2 = jax.lax.fori_loop(0, iters, step, state)
    # The endpoints are cheap insurance for minima at t = 0 or 1 (where the bracket only converges).
    return jnp.min(jnp.stack([f1, f2, f(zero), f(one)]))


def points_in_boxes_min_sdf(
    points: Float[ArrayLike, "n_point 3"],
    T_world_box: Float[ArrayLike, "4 4"],
    half_extents: Float[ArrayLike, "3"],
) -> Float[Array, ""]:
    """Smallest signed distance (m) of points (n_point, 3) to one box (T_world_box (4, 4), half_extents (3,))."""
    d = jax.vmap(sdf_box_posed, in_axes=(0, None, None))(jnp.asarray(points), T_world_box, half_extents)
    return jnp.min(d)


__all__ = [
    "GOLDEN",
    "PARALLEL_EDGE_EPS",
    "box_box_separation",
    "points_in_boxes_min_sdf",
    "sdf_box",
    "sdf_box_posed",
    "sdf_capsule",
    "sdf_halfspace",
    "segment_box_distance",
]
