"""The verifier's vocabulary and its numpy geometry: `Check`, `VerificationError`, box and capsule gaps,
and how deep a box sits in the part.

Boxes are compared by separating axes (15 for two boxes, 13 for a box and a triangle, exact); a
capsule's distance to a box is a dense search along its axis refined by golden section. Nothing here
comes from the planner: see `regrasp_jax.verify.plan_checks` for what is checked and with which files.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

_SEGMENT_SAMPLES = 64  # points per capsule axis; the distance error is at most length / (2·63)


@dataclass(frozen=True)
class Check:
    """One named check of a plan: passed, with a message saying what was measured."""

    name: str
    ok: bool
    detail: str


class VerificationError(RuntimeError):
    """A plan failed a check (the message lists the failed checks)."""


def box_separation(T_a: np.ndarray, half_a: np.ndarray, T_b: np.ndarray, half_b: np.ndarray) -> float:
    """Separating-axis gap (m) between two boxes: > 0 iff disjoint (numpy, 15 axes).

    The axes: both boxes' own (3 + 3) and the 9 cross products of one's with the other's, those of
    parallel edges (length ≤ 1e-9) left out; all projected at once.
    """
    R_a, R_b = T_a[:3, :3], T_b[:3, :3]
    cross = np.cross(R_a.T[:, None, :], R_b.T[None, :, :]).reshape(9, 3)
    length = np.linalg.norm(cross, axis=1)
    keep = length > 1e-9
    axes = np.concatenate([R_a.T, R_b.T, cross[keep] / length[keep, None]])
    d = T_b[:3, 3] - T_a[:3, 3]
    r_a = np.abs(axes @ R_a) @ half_a
    r_b = np.abs(axes @ R_b) @ half_b
    return float(np.max(np.abs(axes @ d) - r_a - r_b))


def segment_box_distance(a: np.ndarray, b: np.ndarray, T_box: np.ndarray, half: np.ndarray) -> float:
    """Distance (m) from segment ab to a box (negative inside): dense samples, then golden section.

    The box's signed distance is convex along a line, so the search converges to the minimum.
    """

    def f(t: np.ndarray) -> np.ndarray:
        p = (a[None] + t[:, None] * (b - a)[None] - T_box[:3, 3]) @ T_box[:3, :3]
        q = np.abs(p) - half
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    t = np.linspace(0.0, 1.0, _SEGMENT_SAMPLES)
    k = int(np.argmin(f(t)))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, len(t) - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(np.array([m1, m2]))
        if f1 < f2:
            hi = m2
        else:
            lo = m1
    return float(min(f(np.array([lo, hi, t[k]]))))


_AXIS_EPS = 1e-12  # a cross axis shorter than this (edges parallel to a box axis, m) separates nothing
_DEPTH_STEPS = 48  # bisection steps of `penetration_depth`: the box's size / 2**48, far below round-off


def triangles_overlap_box(triangles: np.ndarray, T_box: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(m,) bool: which triangles (m, 3, 3) meet the box (pose (4, 4), half extents (3,) ≥ 0), touching included.

    Separating axes (the box's 3 axes, the triangle's normal, the 9 edge × axis products): a triangle and
    a box are disjoint iff one of them separates their projections, so the verdict is exact up to
    round-off.
    """
    v = (np.asarray(triangles, dtype=np.float64) - T_box[:3, 3]) @ T_box[:3, :3]  # (m, 3, 3) box frame
    h = np.maximum(np.asarray(half, dtype=np.float64), 0.0)
    apart = np.any(v.min(axis=1) > h, axis=1) | np.any(v.max(axis=1) < -h, axis=1)
    edges = np.stack([v[:, 1] - v[:, 0], v[:, 2] - v[:, 1], v[:, 0] - v[:, 2]], axis=1)  # (m, 3, 3)
    normal = np.cross(edges[:, 0], edges[:, 1])
    apart |= np.abs(np.einsum("mi,mi->m", normal, v[:, 0])) > np.abs(normal) @ h
    for a in np.eye(3):
        axes = np.cross(a, edges)  # (m, 3 edges, 3)
        p = np.einsum("mej,mkj->mek", axes, v)  # (m, 3 edges, 3 vertices)
        r = np.abs(axes) @ h  # (m, 3 edges)
        real = np.linalg.norm(axes, axis=2) > _AXIS_EPS
        apart |= np.any(real & ((p.min(axis=2) > r) | (p.max(axis=2) < -r)), axis=1)
    return ~apart


def penetration_depth(
    triangles: np.ndarray,
    contains: Callable[[np.ndarray], np.ndarray],
    T_box: np.ndarray,
    half: np.ndarray,
    allowance: float,
) -> float:
    """How deep (m) a box sits in a closed part: the largest δ ≥ ``allowance`` such that the box shrunk by δ
    on every side still has points inside the part, or 0.0 when the box shrunk by ``allowance`` has none.

    The part is given by its surface ``triangles`` (m, 3, 3) and a point-inside test ``contains``. A
    shrunk box has points inside the part iff the part's surface meets it or its centre is inside (a box
    wholly inside the part); shrinking only removes points, so δ is found by bisection. A box whose very
    centre is inside the part gives its largest half extent.
    """

    def inside(delta: float) -> bool:
        shrunk = np.maximum(half - delta, 0.0)
        return bool(np.any(triangles_overlap_box(triangles, T_box, shrunk))) or bool(
            contains(T_box[:3, 3][None])[0]
        )

    if not inside(allowance):
        return 0.0
    lo, hi = allowance, float(np.max(half))
    if inside(hi):
        return hi
    for _ in range(_DEPTH_STEPS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(mid) else (lo, mid)
    return lo
