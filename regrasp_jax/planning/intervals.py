"""Circular interval sets on [0, 2π): from feasibility-grid rows, set algebra, endpoint refinement.

Canonical form (`IntervalSet`): closed intervals [lo_k, hi_k], sorted by lo, 0 ≤ lo < 2π,
lo < hi ≤ lo + 2π, disjoint and non-touching; an interval through 2π is ONE interval with hi > 2π
([350°, 370°]); the full circle is the single interval [0, 2π]. Static numpy data, float64 radians.

Grid convention: sample a of a row of n is at angle 2π·a/n; a run of True samples a0..a1 becomes
[angle(a0) − step/2, angle(a1) + step/2], so membership at the grid's samples gives the row back exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from jaxtyping import Bool, Float, Int

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.frames import TAU, grid_angles

#: One float below 2π: where a refined lower end that reached 2π itself is put, to keep lo < 2π.
_BELOW_TAU = float(np.nextafter(TAU, 0.0))

#: A row predicate: angles (m,) rad in [0, 2π) → bool (m,) (numpy or JAX).
AnglePredicate = Callable[[np.ndarray], Any]
#: A predicate over many rows: flat row indices (m,), angles (m,) → bool (m,).
RowPredicate = Callable[[np.ndarray, np.ndarray], Any]


def _unwrapped_sample(index: np.ndarray, n: int) -> np.ndarray:
    """Angle of sample `index` (any integer, may be ≥ n) as θ[index mod n] + 2π·(index div n).

    For index < 2n this is bit-for-bit what `IntervalSet.contains` compares (x or x + 2π).
    """
    index = np.asarray(index, dtype=np.int64)
    return TAU * np.mod(index, n) / n + TAU * np.floor_divide(index, n)


def _merge_sorted(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge overlapping or touching closed intervals on the line; lo sorted ascending."""
    if lo.size == 0:
        return lo, hi
    reach = np.maximum.accumulate(hi)
    new_group = np.concatenate([[True], lo[1:] > reach[:-1]])
    first = np.flatnonzero(new_group)
    last = np.concatenate([first[1:] - 1, [lo.size - 1]])
    return lo[first], reach[last]


def _canonical(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical circular form of arbitrary intervals [lo, hi] (any reals, hi > lo; others dropped).

    Intervals already in [0, 2π) keep their endpoints bit for bit unless they merge.
    """
    lo = np.asarray(lo, dtype=np.float64).ravel()
    hi = np.asarray(hi, dtype=np.float64).ravel()
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    if lo.size == 0:
        return np.zeros(0), np.zeros(0)
    if np.any(hi - lo >= TAU):
        return np.array([0.0]), np.array([TAU])
    shift = np.where((lo >= 0.0) & (lo < TAU), 0.0, np.floor(lo / TAU) * TAU)
    lo, hi = lo - shift, hi - shift
    # Rounding in the shift can land just below 0 (or lo/2π underflows), and −tiny + 2π rounds to 2π.
    under = lo < 0.0
    lo, hi = np.where(under, lo + TAU, lo), np.where(under, hi + TAU, hi)
    over = lo >= TAU
    lo, hi = np.where(over, lo - TAU, lo), np.where(over, hi - TAU, hi)
    keep = hi > lo  # a sliver can round to nothing in the shift
    lo, hi = lo[keep], hi[keep]
    if lo.size == 0:
        return np.zeros(0), np.zeros(0)
    order = np.argsort(lo, kind="stable")
    lo, hi = _merge_sorted(lo[order], hi[order])
    lo_l, hi_l = list(lo), list(hi)
    # The last interval may run through 2π into the first ones: absorb them.
    while len(lo_l) > 1 and hi_l[-1] >= lo_l[0] + TAU:
        hi_l[-1] = max(hi_l[-1], hi_l[0] + TAU)
        del lo_l[0], hi_l[0]
    if hi_l[-1] - lo_l[-1] >= TAU:
        return np.array([0.0]), np.array([TAU])
    return np.asarray(lo_l, dtype=np.float64), np.asarray(hi_l, dtype=np.float64)


@dataclasses.dataclass(frozen=True)
class IntervalSet:
    """A canonical set of closed circular intervals (rad); lo, hi float64 (k,). See the module doc."""

    lo: Float[np.ndarray, " k"]
    hi: Float[np.ndarray, " k"]

    def __post_init__(self) -> None:
        lo = np.asarray(self.lo, dtype=np.float64).reshape(-1)
        hi = np.asarray(self.hi, dtype=np.float64).reshape(-1)
        lo.flags.writeable = False
        hi.flags.writeable = False
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        if lo.shape != hi.shape:
            raise RegraspInputError(f"interval set: lo and hi differ in length ({lo.size} vs {hi.size})")
        if lo.size == 0:
            return
        ok = bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))
        ok = ok and bool(np.all((lo >= 0.0) & (lo < TAU) & (hi > lo) & (hi <= lo + TAU)))
        ok = ok and bool(np.all(hi[:-1] < lo[1:])) and bool(hi[-1] < lo[0] + TAU or lo.size == 1)
        if ok and np.any(hi - lo >= TAU):
            ok = lo.size == 1 and lo[0] == 0.0 and hi[0] == TAU
        if not ok:
            raise RegraspInputError(
                "interval set is not canonical (sorted, disjoint, 0 <= lo < 2π, lo < hi <= lo + 2π)",
                fix="build it with IntervalSet.from_arrays",
            )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, IntervalSet):
            return NotImplemented
        return bool(np.array_equal(self.lo, other.lo) and np.array_equal(self.hi, other.hi))

    def __hash__(self) -> int:
        return hash((self.lo.tobytes(), self.hi.tobytes()))

    # ------------------------------------------------------------ construction

    @classmethod
    def empty(cls) -> IntervalSet:
        """The empty set."""
        return cls(np.zeros(0), np.zeros(0))

    @classmethod
    def full(cls) -> IntervalSet:
        """The whole circle, [0, 2π]."""
        return cls(np.array([0.0]), np.array([TAU]))

    @classmethod
    def from_arrays(cls, lo: Float[np.ndarray, " k"], hi: Float[np.ndarray, " k"]) -> IntervalSet:
        """Union of arbitrary intervals [lo_k, hi_k] (rad, any reals; hi − lo ≥ 2π is the circle)."""
        return cls(*_canonical(np.asarray(lo), np.asarray(hi)))

    @classmethod
    def from_degrees(cls, lo_deg: float, hi_deg: float) -> IntervalSet:
        """One range [lo_deg, hi_deg] in degrees; needs 0 < hi − lo ≤ 360 and wraps ([350, 370] is fine)."""
        lo_deg, hi_deg = float(lo_deg), float(hi_deg)
        if not (math.isfinite(lo_deg) and math.isfinite(hi_deg) and 0.0 < hi_deg - lo_deg <= 360.0):
            raise RegraspInputError(
                f"angle range [{lo_deg}, {hi_deg}] deg needs 0 < hi - lo <= 360",
                fix="write a range through 0 as e.g. [350, 370]",
            )
        if hi_deg - lo_deg == 360.0:
            return cls.full()
        return cls.from_arrays(np.array([math.radians(lo_deg)]), np.array([math.radians(hi_deg)]))

    @classmethod
    def from_grid_row(
        cls,
        row: Bool[np.ndarray, " n"],
        *,
        refine: AnglePredicate | None = None,
        tol: float = 1e-6,
    ) -> IntervalSet:
        """Intervals of one circular grid row (n,) (half-step convention); `refine`: the exact predicate.

        With `refine`, every endpoint is bisected to `tol` rad between its two grid samples
        (`refine_endpoints`).
        """
        row = np.asarray(row, dtype=bool)
        if row.ndim != 1 or row.size == 0:
            raise RegraspInputError(f"a grid row must be 1-D and non-empty, got shape {row.shape}")
        out = grid_to_intervals(row).row(())
        if refine is not None:
            out = refine_endpoints(out, refine, row.size, tol=tol)
        return out

    # ------------------------------------------------------------ queries

    @property
    def count(self) -> int:
        """Number of intervals."""
        return int(self.lo.size)

    def is_empty(self) -> bool:
        """True for the empty set."""
        return self.lo.size == 0

    def is_full(self) -> bool:
        """True for the whole circle."""
        return self.lo.size == 1 and self.hi[0] - self.lo[0] >= TAU

    def measure(self) -> float:
        """Total length (rad)."""
        return float(np.sum(self.hi - self.lo))

    def contains(self, x: Float[np.ndarray, "*batch"] | float) -> Bool[np.ndarray, "*batch"]:
        """Membership of angles x (rad, any real, taken mod 2π), vectorised; endpoints included."""
        x = np.asarray(x, dtype=np.float64)
        xm = np.mod(x, TAU)
        xm = np.where(xm >= TAU, xm - TAU, xm)[..., None]
        xw = xm + TAU
        inside = ((self.lo <= xm) & (xm <= self.hi)) | ((self.lo <= xw) & (xw <= self.hi))
        return np.any(inside, axis=-1)

    def sample_points(self, per_interval: int = 1) -> Float[np.ndarray, " m"]:
        """per_interval evenly spaced interior angles of each interval (rad, in [0, 2π)), interval order."""
        frac = (np.arange(per_interval) + 0.5) / per_interval
        pts = self.lo[:, None] + frac[None, :] * (self.hi - self.lo)[:, None]
        return np.mod(pts, TAU).reshape(-1)

    def midpoint_of_widest(self) -> float:
        """The middle (rad, in [0, 2π)) of the widest interval: the angle with the largest margin."""
        if self.is_empty():
            raise RegraspInputError("an empty interval set has no midpoint")
        k = int(np.argmax(self.hi - self.lo))
        return float(np.mod(0.5 * (self.lo[k] + self.hi[k]), TAU))

    # ------------------------------------------------------------ algebra

    def union(self, other: IntervalSet) -> IntervalSet:
        """Set union."""
        return IntervalSet.from_arrays(
            np.concatenate([self.lo, other.lo]), np.concatenate([self.hi, other.hi])
        )

    def intersection(self, other: IntervalSet) -> IntervalSet:
        """Set intersection (pieces of zero length, touching endpoints, are dropped)."""
        if self.is_empty() or other.is_empty():
            return IntervalSet.empty()
        # Both sets live in [0, 4π); other shifted by −2π, 0, 2π meets every overlap on the line.
        shifts = np.array([-TAU, 0.0, TAU])
        o_lo = other.lo[None, :, None] + shifts[None, None, :]
        o_hi = other.hi[None, :, None] + shifts[None, None, :]
        lo = np.maximum(self.lo[:, None, None], o_lo)
        hi = np.minimum(self.hi[:, None, None], o_hi)
        return IntervalSet.from_arrays(lo.reshape(-1), hi.reshape(-1))

    def complement(self) -> IntervalSet:
        """The closure of the complement (shares the endpoints)."""
        if self.is_empty():
            return IntervalSet.full()
        if self.is_full():
            return IntervalSet.empty()
        lo = np.concatenate([self.hi[:-1], [self.hi[-1]]])
        hi = np.concatenate([self.lo[1:], [self.lo[0] + TAU]])
        if self.hi[-1] > TAU:
            lo[-1], hi[-1] = self.hi[-1] - TAU, self.lo[0]
        return IntervalSet.from_arrays(lo, hi)

    def __or__(self, other: IntervalSet) -> IntervalSet:
        return self.union(other)

    def __and__(self, other: IntervalSet) -> IntervalSet:
        return self.intersection(other)

    def __invert__(self) -> IntervalSet:
        return self.complement()

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict: {"unit": "rad", "intervals": [[lo, hi], ...], "measure": float}."""
        return {
            "unit": "rad",
            "intervals": [[float(a), float(b)] for a, b in zip(self.lo, self.hi, strict=True)],
            "measure": self.measure(),
        }


# ---------------------------------------------------------------- many rows at once


@dataclasses.dataclass(frozen=True)
class RowIntervals:
    """The interval sets of every row of a grid, CSR-like: row r is lo/hi[offsets[r]:offsets[r+1]].

    lo, hi float64 (n_interval,) rad, canonical per row; offsets int64 (n_row + 1,); shape: the
    grid's leading shape (n_row = prod(shape)); n: samples per row.
    """

    lo: Float[np.ndarray, " n_interval"]
    hi: Float[np.ndarray, " n_interval"]
    offsets: Int[np.ndarray, " n_row_plus_1"]
    shape: tuple[int, ...]
    n: int

    @property
    def n_row(self) -> int:
        """Number of rows."""
        return int(self.offsets.size - 1)

    @property
    def count(self) -> Int[np.ndarray, "*shape"]:
        """Intervals per row, shape `shape`."""
        return np.diff(self.offsets).reshape(self.shape)

    def _flat(self, index: int | tuple[int, ...]) -> int:
        index = (index,) if isinstance(index, int | np.integer) else tuple(index)
        if len(index) != len(self.shape):
            raise RegraspInputError(f"row index {index} does not match row shape {self.shape}")
        return int(np.ravel_multi_index(index, self.shape)) if self.shape else 0

    def row(self, index: int | tuple[int, ...]) -> IntervalSet:
        """The IntervalSet of one row (index into `shape`)."""
        r = self._flat(index)
        a, b = self.offsets[r], self.offsets[r + 1]
        return IntervalSet(self.lo[a:b], self.hi[a:b])

    def rasterise(self) -> Bool[np.ndarray, "*shape n"]:
        """Membership at the grid's samples, bool (*shape, n); bit-for-bit `IntervalSet.contains`."""
        n = self.n
        # Samples are looked up on the unrolled axis [0, 4π) exactly as `contains` compares them.
        ext = np.concatenate([grid_angles(n), grid_angles(n) + TAU])
        first = np.searchsorted(ext, self.lo, side="left")
        stop = np.searchsorted(ext, self.hi, side="right")
        width = 2 * n + 1
        base = np.repeat(np.arange(self.n_row, dtype=np.int64) * width, np.diff(self.offsets))
        some = stop > first
        # Disjoint intervals holding a sample have distinct first and distinct stop indices, so plain
        # assignment marks them (no np.add.at).
        up = np.zeros(self.n_row * width, dtype=np.int8)
        down = np.zeros(self.n_row * width, dtype=np.int8)
        up[(base + first)[some]] = 1
        down[(base + stop)[some]] = 1
        up -= down
        del down
        inside = np.cumsum(up.reshape(self.n_row, width), axis=1, dtype=np.int8) > 0
        out = inside[:, :n] | inside[:, n : 2 * n]
        return out.reshape((*self.shape, n))

    def refine(
        self, pred_fn: RowPredicate, *, tol: float = 1e-6, max_iter: int = 64
    ) -> tuple[RowIntervals, int]:
        """Bisect every endpoint on the exact predicate pred_fn(flat_rows (m,), angles (m,)) → bool (m,).

        Needs grid endpoints (half-step, as `grid_to_intervals` makes them). Returns the refined rows and
        the number of endpoints left at the grid value because the predicate disagreed with the grid
        at their bracketing samples. The refined rows rasterise to the same grid.
        """
        lo, hi, kept = _refine_arrays(self.lo, self.hi, self.offsets, self.n, pred_fn, tol, max_iter)
        return dataclasses.replace(self, lo=lo, hi=hi), kept


def grid_to_intervals(grid: Bool[np.ndarray, "*shape n"]) -> RowIntervals:
    """Circular intervals of every row (last axis) of a bool grid (*shape, n), half-step convention.

    Vectorised over rows: runs come from comparing each row with itself rotated by one sample.
    """
    g = np.asarray(grid, dtype=bool)
    if g.ndim < 1 or g.shape[-1] == 0:
        raise RegraspInputError(f"a grid needs a non-empty last axis, got shape {g.shape}")
    n = int(g.shape[-1])
    shape = tuple(int(s) for s in g.shape[:-1])
    n_row = math.prod(shape)
    g = g.reshape(n_row, n)
    starts = g & ~np.roll(g, 1, axis=1)
    runs = np.count_nonzero(starts, axis=1).astype(np.int64)
    s_flat = np.flatnonzero(starts)
    del starts
    e_flat = np.flatnonzero(g & ~np.roll(g, -1, axis=1))
    # Every row has as many run ends as run starts, so both flat lists share the row of each run.
    row_base = np.repeat(np.arange(n_row, dtype=np.int64) * n, runs)
    s_col = s_flat - row_base
    e_col = e_flat - row_base
    del s_flat, e_flat, row_base
    run_off = np.concatenate([[0], np.cumsum(runs)])
    has = runs > 0
    first_of, last_of = run_off[:-1][has], run_off[1:][has] - 1
    # A run through index n−1 → 0 starts last in its row but ends first: pair each start with the next
    # end, and the last start with the row's first end, one turn on.
    wraps = g[:, 0] & g[:, -1]
    if np.any(wraps):
        w_i = np.repeat(wraps, runs)
        e_next = np.concatenate([e_col[1:], [0]])
        e_first = e_col[first_of].copy()
        e_col = np.where(w_i, e_next, e_col)
        wl = wraps[has]
        e_col[last_of[wl]] = e_first[wl] + n
        del w_i, e_next
    # A run starting at sample 0 (not wrapping) would start below 0: move it one turn on, to the end.
    rot = g[:, 0] & ~g[:, -1]
    if np.any(rot):
        r_i = np.repeat(rot, runs)
        s0, e0 = s_col[first_of] + n, e_col[first_of] + n
        s_col = np.where(r_i, np.concatenate([s_col[1:], [0]]), s_col)
        e_col = np.where(r_i, np.concatenate([e_col[1:], [0]]), e_col)
        rl = rot[has]
        s_col[last_of[rl]], e_col[last_of[rl]] = s0[rl], e0[rl]
        del r_i
    lo = TAU * (s_col - 0.5) / n
    hi = TAU * (e_col + 0.5) / n
    full = ~has & g[:, 0]  # no run start but not empty: every sample True
    if np.any(full):
        counts = runs + full
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        dest = np.arange(lo.size, dtype=np.int64) + np.repeat(np.cumsum(full) - full, runs)
        lo_all, hi_all = np.empty(int(offsets[-1])), np.empty(int(offsets[-1]))
        lo_all[dest], hi_all[dest] = lo, hi
        full_at = offsets[:-1][full]
        lo_all[full_at], hi_all[full_at] = 0.0, TAU
        lo, hi = lo_all, hi_all
    else:
        offsets = run_off.astype(np.int64)
    return RowIntervals(lo=lo, hi=hi, offsets=offsets, shape=shape, n=n)


# ---------------------------------------------------------------- endpoint refinement


def bisect_boundaries(
    pred_fn: AnglePredicate,
    a_in: Float[np.ndarray, " m"],
    a_out: Float[np.ndarray, " m"],
    tol: float = 1e-6,
    max_iter: int = 64,
) -> Float[np.ndarray, " m"]:
    """Boundary (rad, float64) of pred between a_in (pred True) and a_out (pred False), to tol rad.

    pred_fn: angles (m,) in [0, 2π) → bool (m,), vectorised (numpy or JAX). a_in, a_out (m,) may be
    unwrapped (any reals); the result is in a_in's frame. It is always on the True side: a point where
    pred was seen True (a_in itself or a midpoint), within tol of a point where it was seen False, so an
    interval refined with it stays inside the predicate's set wherever pred changes at most once per
    bracket (the grid's resolution). The brackets are not checked: see `refine_endpoints`.
    """
    inside = np.asarray(a_in, dtype=np.float64).copy()
    outside = np.asarray(a_out, dtype=np.float64).copy()
    for _ in range(max_iter):
        if inside.size == 0 or np.max(np.abs(inside - outside)) <= tol:
            break
        mid = 0.5 * (inside + outside)
        ok = np.asarray(pred_fn(np.mod(mid, TAU)), dtype=bool).reshape(mid.shape)
        inside = np.where(ok, mid, inside)
        outside = np.where(ok, outside, mid)
    return inside


def _refine_arrays(
    lo: np.ndarray,
    hi: np.ndarray,
    offsets: np.ndarray,
    n: int,
    pred_fn: RowPredicate,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Refined copies of grid endpoints lo, hi (CSR rows by offsets); see `RowIntervals.refine`."""
    rows = np.repeat(np.arange(offsets.size - 1, dtype=np.int64), np.diff(offsets))
    part = (hi - lo) < TAU  # the full circle has no endpoints
    idx = np.flatnonzero(part)
    if idx.size == 0:
        return lo.copy(), hi.copy(), 0
    r = rows[idx]
    step = TAU / n
    s = np.rint(lo[idx] / step + 0.5).astype(np.int64)  # first True sample of the run
    e = np.rint(hi[idx] / step - 0.5).astype(np.int64)  # last True sample
    a_in = np.concatenate([_unwrapped_sample(s, n), _unwrapped_sample(e, n)])
    a_out = np.concatenate([_unwrapped_sample(s - 1, n), _unwrapped_sample(e + 1, n)])
    rr = np.concatenate([r, r])
    # The brackets are checked at the grid's own sample angles, bit for bit, so that a boundary lying
    # exactly on a sample gets the grid's verdict.
    samples = np.mod(np.concatenate([s, e, s - 1, e + 1]), n)
    seen = np.asarray(pred_fn(np.concatenate([rr, rr]), TAU * samples / n), dtype=bool).reshape(-1)
    valid = seen[: a_in.size] & ~seen[a_in.size :]
    vi = np.flatnonzero(valid)
    b = a_in.copy()
    rv = rr[vi]
    b[vi] = bisect_boundaries(lambda ang: pred_fn(rv, ang), a_in[vi], a_out[vi], tol, max_iter)
    # Invalid brackets (the grid came from a different evaluation) keep the half-step endpoint.
    m = idx.size
    new_lo, new_hi = lo.copy(), hi.copy()
    new_lo[idx] = np.where(valid[:m], np.minimum(b[:m], _BELOW_TAU), lo[idx])
    new_hi[idx] = np.where(valid[m:], b[m:], hi[idx])
    return new_lo, new_hi, int(np.count_nonzero(~valid))


def refine_endpoints(
    intervals: IntervalSet,
    pred_fn: AnglePredicate,
    n: int,
    *,
    tol: float = 1e-6,
    max_iter: int = 64,
) -> IntervalSet:
    """Bisect each endpoint of a grid row's intervals (half-step, n samples) on pred_fn to tol rad.

    pred_fn: angles (m,) → bool (m,), the exact predicate of the row. The result rasterises to the
    same row; endpoints whose bracketing samples disagree with pred_fn stay at the grid value.
    """
    offsets = np.array([0, intervals.count], dtype=np.int64)
    lo, hi, _ = _refine_arrays(
        intervals.lo, intervals.hi, offsets, n, lambda _rows, ang: pred_fn(ang), tol, max_iter
    )
    return IntervalSet(lo, hi)


__all__ = [
    "TAU",
    "IntervalSet",
    "RowIntervals",
    "bisect_boundaries",
    "grid_angles",
    "grid_to_intervals",
    "refine_endpoints",
]
