"""Minimum-regrasp search: the paper's backward chaining over interval sets, breadth first.

Grasp nodes are the grid rows (class i, ϑ_a) and the exact-angle rows (class, ϑ) computed off the grid;
two grasps are joined through placement j when their φ-rows at j share a feasible φ (a grid sample, or,
with refinement, a stretch between samples that the exact predicate confirms). Level L holds the
grasps that reach the goal with at most L table put-downs: Φ_j = union of the φ-rows of level L over
placement j, and level L + 1 adds, for each class k, the union of the ϑ-columns of q_kj at the grid φ
samples in Φ_j, plus each exact row whose φ-row meets Φ_j. The first level that holds the start gives
the fewest regrasps. The φ-rows are the grid's half-step intervals, or refined ones: ends located to
1e-6 rad on the map's predicate (`GraspRows.row_intervals`, `planning.endpoints`), or by ``refine``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
from jaxtyping import Bool, Float, Int

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.planning.intervals import TAU, IntervalSet, RowIntervals, grid_angles, grid_to_intervals

#: Exact predicate for refinement: (class (m,), placement (m,), ϑ (m,) rad, φ (m,) rad) → bool (m,).
CellPredicate = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], Any]

#: How far (rad) a refined interval is kept beyond each grid sample it holds. Refinement can put an end
#: exactly on a sample (the predicate flips within its tolerance of it); two rows sharing that sample
#: must still overlap by a positive length, else the search would see less than the grid does.
SAMPLE_MARGIN = 1e-9

#: Overlaps shorter than this (rad) are rounding, not transitions: grid-cell ends meet at the same
#: half-step angle, computed through different turns of 2π.
SLIVER = 1e-12

#: Endpoint refinement tolerance (rad).
REFINE_TOL = 1e-6


@dataclasses.dataclass(frozen=True)
class GraspRows:
    """What the search runs on: the dense grid plus rows computed at exact angles off the grid.

    grid bool (n_grasp, n_place, n_theta, n_phi); extra_class int (n_extra,); extra_theta (n_extra,)
    rad; extra bool (n_extra, n_place, n_phi); refine: optional exact `CellPredicate`, used to refine
    the interval endpoints (φ-rows and ϑ-columns) before the search. row_intervals, extra_intervals:
    optional φ-row interval sets already refined (rad; `planning.endpoints.refine_map_intervals`) of the
    grid rows, shape (n_grasp, n_place, n_theta), and of the exact rows, shape (n_extra, n_place), each
    with n = n_phi and the runs of grid / extra (one interval per run); used instead of the half-step
    rows (and of ``refine`` for those rows).
    """

    grid: Bool[np.ndarray, "n_grasp n_place n_theta n_phi"]
    extra_class: Int[np.ndarray, " n_extra"] = dataclasses.field(
        default_factory=lambda: np.zeros(0, np.int64)
    )
    extra_theta: Float[np.ndarray, " n_extra"] = dataclasses.field(default_factory=lambda: np.zeros(0))
    extra: Bool[np.ndarray, "n_extra n_place n_phi"] | None = None
    refine: CellPredicate | None = None
    row_intervals: RowIntervals | None = None
    extra_intervals: RowIntervals | None = None

    def __post_init__(self) -> None:
        grid = np.asarray(self.grid, dtype=bool)
        if grid.ndim != 4 or min(grid.shape) == 0:
            raise RegraspInputError(
                f"a feasibility grid must be (n_grasp, n_place, n_theta, n_phi), got {grid.shape}"
            )
        _, n_place, _, n_phi = grid.shape
        cls = np.asarray(self.extra_class, dtype=np.int64).reshape(-1)
        theta = np.asarray(self.extra_theta, dtype=np.float64).reshape(-1)
        extra = (
            np.zeros((0, n_place, n_phi), bool)
            if self.extra is None
            else np.asarray(self.extra, dtype=bool).reshape(-1, n_place, n_phi)
        )
        if not (cls.size == theta.size == extra.shape[0]):
            raise RegraspInputError(
                f"extra rows: {cls.size} classes, {theta.size} angles, {extra.shape[0]} rows; they must match"
            )
        if cls.size and (cls.min() < 0 or cls.max() >= grid.shape[0]):
            raise RegraspInputError(f"extra rows: a class is outside 0..{grid.shape[0] - 1}")
        if not np.all(np.isfinite(theta)):
            raise RegraspInputError("extra rows: an angle is not finite")
        for name, ri, want in (
            ("row_intervals", self.row_intervals, grid.shape[:3]),
            ("extra_intervals", self.extra_intervals, (cls.size, n_place)),
        ):
            if ri is not None and (tuple(ri.shape) != tuple(want) or ri.n != n_phi):
                raise RegraspInputError(
                    f"{name}: rows of shape {tuple(ri.shape)} over {ri.n} φ samples, "
                    f"expected {tuple(want)} over {n_phi}"
                )
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "extra_class", cls)
        object.__setattr__(self, "extra_theta", theta)
        object.__setattr__(self, "extra", extra)

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(n_grasp, n_place, n_theta, n_phi)."""
        n_grasp, n_place, n_theta, n_phi = self.grid.shape
        return int(n_grasp), int(n_place), int(n_theta), int(n_phi)

    @property
    def n_extra(self) -> int:
        """Number of exact-angle rows."""
        return int(self.extra_class.size)

    @property
    def refined_phi(self) -> bool:
        """The φ-rows' endpoints are refined (precomputed intervals or an exact predicate)."""
        return self.row_intervals is not None or self.refine is not None

    def phi_set(
        self, cls: int, j: int, *, grid_index: int | None = None, extra_index: int | None = None
    ) -> IntervalSet:
        """The φ set (rad) of one row at placement j as the search sees it.

        The grid row (cls, j, grid_index) or the exact row extra_index; refined (and kept
        `SAMPLE_MARGIN` beyond its grid samples) when `row_intervals` / `extra_intervals` are given,
        else the half-step row.
        """
        index: tuple[int, ...]
        if grid_index is not None:
            grid_row, ri, index = self.grid[cls, j, grid_index], self.row_intervals, (cls, j, grid_index)
        else:
            assert extra_index is not None and self.extra is not None
            grid_row, ri, index = self.extra[extra_index, j], self.extra_intervals, (extra_index, j)
        half = grid_to_intervals(grid_row)
        if ri is None:
            return half.row(())
        one = ri.row(index)
        fine = RowIntervals(one.lo, one.hi, np.array([0, one.count], np.int64), (), ri.n)
        return _sample_margin(fine, half).row(())


@dataclasses.dataclass(frozen=True)
class Endpoint:
    """A start or goal: for each class the ϑ set (rad) it allows, and its exact-angle rows.

    sets: class → IntervalSet; exact_rows: class → indices into `GraspRows.extra` of that class. A held
    grasp is `Endpoint.held(k, rows)`, a goal range `{g: [lo, hi]}` plus its endpoint rows, a pick or
    place situation `Endpoint.from_grid(ok)`.
    """

    sets: Mapping[int, IntervalSet] = dataclasses.field(default_factory=dict)
    exact_rows: Mapping[int, list[int]] = dataclasses.field(default_factory=dict)

    @classmethod
    def held(cls, row: int, rows: GraspRows) -> Endpoint:
        """The grasp held at the exact angle of extra row `row`."""
        c = int(rows.extra_class[row])
        return cls({c: IntervalSet.empty()}, {c: [int(row)]})

    @classmethod
    def from_grid(cls, ok: Bool[np.ndarray, "n_grasp n_theta"]) -> Endpoint:
        """A situation known at the grid samples only: ok bool (n_grasp, n_theta)."""
        ok = np.asarray(ok, dtype=bool)
        return cls({i: IntervalSet.from_grid_row(ok[i]) for i in range(ok.shape[0])}, {})

    def classes(self) -> list[int]:
        """The classes this endpoint allows anything of."""
        out = {i for i, s in self.sets.items() if not s.is_empty()}
        out |= {i for i, r in self.exact_rows.items() if r}
        return sorted(out)


@dataclasses.dataclass(frozen=True)
class Level:
    """Grasps that reach the goal within `index` put-downs (cumulative), and the placements they use.

    theta: per class its ϑ IntervalSet (rad); phi: per placement the φ IntervalSet from which a grasp
    of this level can take the part; exact_rows: extra rows of this level.
    """

    index: int
    theta: tuple[IntervalSet, ...]
    phi: tuple[IntervalSet, ...]
    exact_rows: tuple[int, ...]


@dataclasses.dataclass(frozen=True)
class Step:
    """One step of a plan, as candidate sets not yet single angles.

    kind "grasp": `cls` a grasp class, `angles` its ϑ set (rad) that works for both neighbouring
    placements (or start/goal), `samples` the grid ϑ indices in it, `exact_rows` extra rows usable too.
    kind "placement": `cls` a placement class, `angles` the φ set (rad) where the grasps before and
    after can both hold the part, `samples` the grid φ indices in it.
    """

    kind: str
    cls: int
    angles: IntervalSet
    samples: tuple[int, ...]
    exact_rows: tuple[int, ...] = ()


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """Outcome of `search`: status "solved" | "infeasible", regrasps (table put-downs) or None.

    levels: the backward-chaining levels; path: grasp 0, placement 0, grasp 1, ..., the goal grasp;
    reachable_from_start: classes the start reaches with any number of regrasps; diagnosis: why not.
    """

    status: str
    regrasps: int | None
    levels: list[Level]
    path: list[Step] | None
    reachable_from_start: list[int]
    diagnosis: str


# ---------------------------------------------------------------------------------------------- index


def _sample_margin(refined: RowIntervals, grid: RowIntervals) -> RowIntervals:
    """Refined rows kept `SAMPLE_MARGIN` beyond the first and last grid sample of each interval."""
    n = grid.n
    part = (grid.hi - grid.lo) < TAU
    s = np.rint(grid.lo * n / TAU + 0.5).astype(np.int64)
    e = np.rint(grid.hi * n / TAU - 0.5).astype(np.int64)
    s_ang = TAU * np.mod(s, n) / n + TAU * np.floor_divide(s, n)
    e_ang = TAU * np.mod(e, n) / n + TAU * np.floor_divide(e, n)
    lo = np.where(part, np.minimum(refined.lo, s_ang - SAMPLE_MARGIN), refined.lo)
    hi = np.where(part, np.maximum(refined.hi, e_ang + SAMPLE_MARGIN), refined.hi)
    return dataclasses.replace(refined, lo=lo, hi=hi)


@dataclasses.dataclass(frozen=True)
class _Family:
    """Intervals of a family of rows, flat, with the row each interval belongs to."""

    ri: RowIntervals
    owner: np.ndarray  # (n_interval,) flat row index

    @classmethod
    def of(cls, ri: RowIntervals) -> _Family:
        return cls(ri, np.repeat(np.arange(ri.n_row, dtype=np.int64), np.diff(ri.offsets)))

    def gather(self, rows: np.ndarray) -> np.ndarray:
        """Interval indices of the given flat rows, concatenated."""
        rows = np.asarray(rows, dtype=np.int64)
        start = self.ri.offsets[rows]
        count = self.ri.offsets[rows + 1] - start
        total = int(count.sum())
        if total == 0:
            return np.zeros(0, np.int64)
        first = np.cumsum(count) - count
        return np.repeat(start - first, count) + np.arange(total, dtype=np.int64)

    def union(self, rows: np.ndarray, base: IntervalSet | None = None) -> IntervalSet:
        """Union of the given flat rows' intervals (and `base`)."""
        k = self.gather(rows)
        lo, hi = self.ri.lo[k], self.ri.hi[k]
        if base is not None:
            lo, hi = np.concatenate([base.lo, lo]), np.concatenate([base.hi, hi])
        return IntervalSet.from_arrays(lo, hi)

    def meeting(self, rows: np.ndarray, s: IntervalSet) -> np.ndarray:
        """bool (len(rows),): the row overlaps s by a positive length."""
        rows = np.asarray(rows, dtype=np.int64)
        k = self.gather(rows)
        hit = _overlaps(self.ri.lo[k], self.ri.hi[k], s)
        counts = self.ri.offsets[rows + 1] - self.ri.offsets[rows]
        local = np.repeat(np.arange(rows.size), counts)
        return np.bincount(local[hit], minlength=rows.size) > 0


def _overlaps(lo: np.ndarray, hi: np.ndarray, s: IntervalSet) -> np.ndarray:
    """bool per interval [lo, hi] (canonical ends): it overlaps the set s by a positive length."""
    if s.is_empty() or lo.size == 0:
        return np.zeros(lo.shape, bool)
    if s.is_full():
        return hi > lo
    # Copies of s one turn down and up meet every overlap with an interval inside [0, 4π); they stay
    # sorted and disjoint, so the last copy starting below hi has the largest end of those that do.
    elo = np.concatenate([s.lo - TAU, s.lo, s.lo + TAU])
    ehi = np.concatenate([s.hi - TAU, s.hi, s.hi + TAU])
    k = np.searchsorted(elo, hi - SLIVER, side="left") - 1
    return (k >= 0) & (ehi[np.maximum(k, 0)] > lo + SLIVER)


def _meet(a: IntervalSet, b: IntervalSet) -> IntervalSet:
    """a ∩ b without the rounding slivers where a cell of one touches a cell of the other."""
    c = a.intersection(b)
    keep = (c.hi - c.lo) > SLIVER
    return c if bool(keep.all()) else IntervalSet(c.lo[keep], c.hi[keep])


def _meets(a: IntervalSet, b: IntervalSet) -> bool:
    return not _meet(a, b).is_empty()


@dataclasses.dataclass(frozen=True)
class _Index:
    """The search's precomputed interval families: φ-rows, ϑ-columns, exact φ-rows."""

    rows: GraspRows
    row: _Family  # shape (n_grasp, n_place, n_theta), n = n_phi
    col: _Family  # shape (n_grasp, n_place, n_phi), n = n_theta
    ext: _Family  # shape (n_extra, n_place), n = n_phi
    refined_rows: bool  # φ-rows (and exact rows) have refined endpoints
    refined_cols: bool  # ϑ-columns have refined endpoints

    @classmethod
    def build(cls, rows: GraspRows, tol: float = REFINE_TOL) -> _Index:
        n_grasp, n_place, n_theta, n_phi = rows.shape
        assert rows.extra is not None
        row = grid_to_intervals(rows.grid)
        col = grid_to_intervals(np.swapaxes(rows.grid, 2, 3))
        ext = grid_to_intervals(rows.extra) if rows.n_extra else _no_rows(n_place, n_phi)
        row_done = ext_done = False
        if rows.row_intervals is not None:
            row, row_done = _sample_margin(_same_runs(rows.row_intervals, row, "row_intervals"), row), True
        if rows.extra_intervals is not None and rows.n_extra:
            ext, ext_done = (
                _sample_margin(_same_runs(rows.extra_intervals, ext, "extra_intervals"), ext),
                True,
            )
        pred = rows.refine
        if pred is not None:
            th, ph = grid_angles(n_theta), grid_angles(n_phi)

            def on_rows(flat: np.ndarray, ang: np.ndarray) -> np.ndarray:
                i, j, a = np.unravel_index(flat, (n_grasp, n_place, n_theta))
                return np.asarray(pred(i, j, th[a], ang), dtype=bool)

            def on_cols(flat: np.ndarray, ang: np.ndarray) -> np.ndarray:
                i, j, b = np.unravel_index(flat, (n_grasp, n_place, n_phi))
                return np.asarray(pred(i, j, ang, ph[b]), dtype=bool)

            def on_ext(flat: np.ndarray, ang: np.ndarray) -> np.ndarray:
                k, j = np.unravel_index(flat, (max(rows.n_extra, 1), n_place))
                return np.asarray(pred(rows.extra_class[k], j, rows.extra_theta[k], ang), dtype=bool)

            if not row_done:
                row = _sample_margin(row.refine(on_rows, tol=tol)[0], row)
            col = _sample_margin(col.refine(on_cols, tol=tol)[0], col)
            if rows.n_extra and not ext_done:
                ext = _sample_margin(ext.refine(on_ext, tol=tol)[0], ext)
        return cls(
            rows, _Family.of(row), _Family.of(col), _Family.of(ext), rows.refined_phi, pred is not None
        )

    def row_ids(self, i: np.ndarray | int, j: np.ndarray | int, a: np.ndarray | int) -> np.ndarray:
        _, n_place, n_theta, _ = self.rows.shape
        return np.asarray((np.asarray(i) * n_place + j) * n_theta + a, dtype=np.int64).reshape(-1)

    def ext_ids(self, k: np.ndarray | int, j: np.ndarray | int) -> np.ndarray:
        n_place = self.rows.shape[1]
        return np.asarray(np.asarray(k) * n_place + j, dtype=np.int64).reshape(-1)


def _same_runs(refined: RowIntervals, grid: RowIntervals, name: str) -> RowIntervals:
    """``refined``, checked to hold one interval per run of the grid rows (same layout as ``grid``)."""
    if refined.n != grid.n or not np.array_equal(refined.offsets, grid.offsets):
        raise RegraspInputError(
            f"{name}: the refined intervals do not match the grid's runs row for row",
            fix="refine the intervals of this grid (planning.endpoints.refine_map_intervals)",
        )
    return dataclasses.replace(refined, shape=grid.shape)


def _no_rows(n_place: int, n_phi: int) -> RowIntervals:
    return RowIntervals(np.zeros(0), np.zeros(0), np.zeros(1, np.int64), (0, n_place), n_phi)


# ------------------------------------------------------------------------------------------ chaining


@dataclasses.dataclass
class _Closure:
    """Breadth-first levels from a seed; row_lev (n_grasp, n_theta), x_lev (n_extra,): first level or −1."""

    levels: list[Level]
    row_lev: np.ndarray
    x_lev: np.ndarray
    found: int | None
    exhausted: bool


def _seed(ix: _Index, end: Endpoint) -> tuple[list[IntervalSet], np.ndarray, np.ndarray]:
    """Level-0 ϑ sets, grid rows (n_grasp, n_theta) and exact rows (n_extra,) of an endpoint."""
    rows = ix.rows
    n_grasp, _, n_theta, _ = rows.shape
    theta = [end.sets.get(i, IntervalSet.empty()) for i in range(n_grasp)]
    th = grid_angles(n_theta)
    grid_rows = np.stack([s.contains(th) if not s.is_empty() else np.zeros(n_theta, bool) for s in theta])
    x = np.zeros(rows.n_extra, bool)
    for k in range(rows.n_extra):
        x[k] = bool(theta[int(rows.extra_class[k])].contains(rows.extra_theta[k]))
    for ks in end.exact_rows.values():
        x[np.asarray(ks, dtype=np.int64)] = True
    return theta, grid_rows, x


def _chain(
    ix: _Index,
    seed: tuple[list[IntervalSet], np.ndarray, np.ndarray],
    reached: Callable[[int, np.ndarray, np.ndarray], bool] | None,
    max_levels: int,
) -> _Closure:
    """Expand level by level from the seed until `reached` says so, nothing is new, or max_levels."""
    rows = ix.rows
    n_grasp, n_place, n_theta, n_phi = rows.shape
    th, ph = grid_angles(n_theta), grid_angles(n_phi)
    theta, new_rows, new_x = list(seed[0]), seed[1].copy(), seed[2].copy()
    row_lev = np.where(new_rows, 0, -1)
    x_lev = np.where(new_x, 0, -1)
    col_lev = np.full((n_place, n_phi), -1)
    phi = [IntervalSet.empty() for _ in range(n_place)]
    levels: list[Level] = []
    js = np.arange(n_place)
    level = 0
    while True:
        # Only the rows first reached at this level add to Φ: earlier ones are in it already.
        ia, aa = np.nonzero(new_rows)
        xk = np.flatnonzero(new_x)
        for j in range(n_place):
            k_ext = ix.ext.gather(ix.ext_ids(xk, j))
            if not (ia.size or k_ext.size):
                continue
            if not ix.refined_rows:
                # Half-step rows unite to the half-step intervals of their OR: one row to convert
                # instead of sorting every row's intervals.
                g = grid_to_intervals(rows.grid[ia, j, aa].any(axis=0)).row(())
                lo_r, hi_r = g.lo, g.hi
            else:
                k_row = ix.row.gather(ix.row_ids(ia, j, aa))
                lo_r, hi_r = ix.row.ri.lo[k_row], ix.row.ri.hi[k_row]
            phi[j] = IntervalSet.from_arrays(
                np.concatenate([phi[j].lo, lo_r, ix.ext.ri.lo[k_ext]]),
                np.concatenate([phi[j].hi, hi_r, ix.ext.ri.hi[k_ext]]),
            )
        levels.append(
            Level(level, tuple(theta), tuple(phi), tuple(int(k) for k in np.flatnonzero(x_lev >= 0)))
        )
        if reached is not None and reached(level, row_lev, x_lev):
            return _Closure(levels, row_lev, x_lev, level, False)
        if level >= max_levels:
            return _Closure(levels, row_lev, x_lev, None, False)
        on = np.stack([phi[j].contains(ph) if not phi[j].is_empty() else np.zeros(n_phi, bool) for j in js])
        new_cols = on & (col_lev < 0)
        col_lev[new_cols] = level
        cj, cb = np.nonzero(new_cols)
        for i in range(n_grasp):
            if not cj.size:
                continue
            if not ix.refined_cols:
                g = grid_to_intervals(rows.grid[i][cj, :, cb].any(axis=0)).row(())
                theta[i] = theta[i].union(g)
            else:
                theta[i] = ix.col.union(_col_ids(ix, i, cj, cb), theta[i])
        on_t = np.stack([s.contains(th) if not s.is_empty() else np.zeros(n_theta, bool) for s in theta])
        new_rows = on_t & (row_lev < 0)
        row_lev[new_rows] = level + 1
        new_x = np.zeros(rows.n_extra, bool)
        todo = np.flatnonzero(x_lev < 0)
        for j in range(n_place):
            if todo.size and not phi[j].is_empty():
                new_x[todo] |= ix.ext.meeting(ix.ext_ids(todo, j), phi[j])
        x_lev[new_x] = level + 1
        if not new_rows.any() and not new_x.any():
            return _Closure(levels, row_lev, x_lev, None, True)
        level += 1


def _col_ids(ix: _Index, i: int, j: np.ndarray, b: np.ndarray) -> np.ndarray:
    _, n_place, _, n_phi = ix.rows.shape
    return np.asarray((i * n_place + j) * n_phi + b, dtype=np.int64)


# ---------------------------------------------------------------------------------------------- path


@dataclasses.dataclass(frozen=True)
class _Nodes:
    """Grasp nodes of one class: grid rows a (bool (n_theta,)) and exact rows (bool (n_extra,))."""

    cls: int
    a: np.ndarray
    x: np.ndarray

    def any(self) -> bool:
        return bool(self.a.any() or self.x.any())


def _phi_union(ix: _Index, n: _Nodes, j: int) -> IntervalSet:
    """φ set (rad) at placement j where some node of n holds the part."""
    k_row = ix.row.gather(ix.row_ids(n.cls, j, np.flatnonzero(n.a)))
    k_ext = ix.ext.gather(ix.ext_ids(np.flatnonzero(n.x), j))
    return IntervalSet.from_arrays(
        np.concatenate([ix.row.ri.lo[k_row], ix.ext.ri.lo[k_ext]]),
        np.concatenate([ix.row.ri.hi[k_row], ix.ext.ri.hi[k_ext]]),
    )


def _restrict(ix: _Index, n: _Nodes, j: int, s: IntervalSet) -> _Nodes:
    """The nodes of n whose φ-row at j overlaps s."""
    a, x = np.zeros_like(n.a), np.zeros_like(n.x)
    ia, ix_ = np.flatnonzero(n.a), np.flatnonzero(n.x)
    if ia.size:
        a[ia] = ix.row.meeting(ix.row_ids(n.cls, j, ia), s)
    if ix_.size:
        x[ix_] = ix.ext.meeting(ix.ext_ids(ix_, j), s)
    return _Nodes(n.cls, a, x)


def _theta_union(ix: _Index, i: int, j: int, p: IntervalSet) -> IntervalSet:
    """ϑ set (rad) of class i given by its ϑ-columns at j over the grid φ samples in p."""
    n_phi = ix.rows.shape[3]
    b = np.flatnonzero(p.contains(grid_angles(n_phi))) if not p.is_empty() else np.zeros(0, np.int64)
    return ix.col.union(_col_ids(ix, i, np.full(b.size, j), b))


def _recover_path(
    ix: _Index,
    cl: _Closure,
    s_seed: tuple[list[IntervalSet], np.ndarray, np.ndarray],
    g_seed: tuple[list[IntervalSet], np.ndarray, np.ndarray],
    n_regrasps: int,
) -> list[Step]:
    """Walk forward from the start through the levels, then prune backward so every set is usable."""
    rows = ix.rows
    n_grasp, n_place, n_theta, n_phi = rows.shape
    th, ph = grid_angles(n_theta), grid_angles(n_phi)
    s_theta, s_rows, s_x = s_seed
    g_theta = g_seed[0]

    def within(limit: int) -> tuple[np.ndarray, np.ndarray]:
        return (cl.row_lev >= 0) & (cl.row_lev <= limit), (cl.x_lev >= 0) & (cl.x_lev <= limit)

    rows_ok, x_ok = within(n_regrasps)
    starts = [_Nodes(i, s_rows[i] & rows_ok[i], s_x & x_ok & (rows.extra_class == i)) for i in range(n_grasp)]
    if n_regrasps == 0:
        for n in starts:
            both = _meet(s_theta[n.cls], g_theta[n.cls])
            if n.any() or not both.is_empty():
                return [Step("grasp", n.cls, both, _ints(n.a), _ints(n.x))]
        raise AssertionError("start reached at level 0 but no start grasp is a goal grasp")
    nodes = [max((n for n in starts if n.any()), key=lambda n: int(n.a.sum() + n.x.sum()))]
    places: list[int] = []
    for r in range(n_regrasps, 0, -1):
        cur = nodes[-1]
        rows_ok, x_ok = within(r - 1)
        ci, ca = np.nonzero(rows_ok)
        xk = np.flatnonzero(x_ok)
        best: tuple[float, int, _Nodes] | None = None
        for j in range(n_place):
            here = _phi_union(ix, cur, j)
            if here.is_empty():
                continue
            hit = ix.row.meeting(ix.row_ids(ci, j, ca), here)
            next_a = np.zeros((n_grasp, n_theta), bool)
            next_a[ci[hit], ca[hit]] = True
            next_x = np.zeros(rows.n_extra, bool)
            next_x[xk[ix.ext.meeting(ix.ext_ids(xk, j), here)]] = True
            for i2 in range(n_grasp):
                nxt = _Nodes(i2, next_a[i2], next_x & (rows.extra_class == i2))
                if not nxt.any():
                    continue
                # The widest shared φ set leaves the plan the most room for its concrete angles.
                score = _meet(here, _phi_union(ix, nxt, j)).measure()
                if best is None or score > best[0]:
                    best = (score, j, nxt)
        if best is None:
            raise AssertionError(f"level {r} grasp has no neighbour at level {r - 1}")
        places.append(best[1])
        nodes.append(best[2])
    # Each node set so far is reachable from the one before; keeping only nodes that also reach the
    # next set makes the chain consistent both ways (a chain needs one backward sweep for that).
    for s in range(n_regrasps - 1, -1, -1):
        nodes[s] = _restrict(ix, nodes[s], places[s], _phi_union(ix, nodes[s + 1], places[s]))
    phis = [
        _meet(_phi_union(ix, nodes[s], places[s]), _phi_union(ix, nodes[s + 1], places[s]))
        for s in range(n_regrasps)
    ]
    path: list[Step] = []
    half = math.pi / n_theta
    for s, n in enumerate(nodes):
        prev = s_theta[n.cls] if s == 0 else _theta_union(ix, n.cls, places[s - 1], phis[s - 1])
        after = g_theta[n.cls] if s == n_regrasps else _theta_union(ix, n.cls, places[s], phis[s])
        angles = _meet(prev, after)
        # A grid row joined only between φ samples (refinement) has no column there: keep its cell.
        left = n.a & ~(angles.contains(th) if not angles.is_empty() else np.zeros(n_theta, bool))
        if left.any():
            angles = angles.union(IntervalSet.from_arrays(th[left] - half, th[left] + half))
        path.append(Step("grasp", n.cls, angles, _ints(n.a), _ints(n.x)))
        if s < n_regrasps:
            p = phis[s]
            on = p.contains(ph) if not p.is_empty() else np.zeros(n_phi, bool)
            path.append(Step("placement", places[s], p, _ints(on)))
    return path


def _ints(mask: np.ndarray) -> tuple[int, ...]:
    return tuple(int(k) for k in np.flatnonzero(mask))


# ----------------------------------------------------------------------------------------- search


def _check_endpoint(rows: GraspRows, end: Endpoint, name: str) -> None:
    n_grasp = rows.shape[0]
    for i in list(end.sets) + list(end.exact_rows):
        if not 0 <= int(i) < n_grasp:
            raise RegraspInputError(f"{name}: class {i} is outside 0..{n_grasp - 1}")
    for i, ks in end.exact_rows.items():
        for k in ks:
            if not 0 <= int(k) < rows.n_extra or int(rows.extra_class[k]) != int(i):
                raise RegraspInputError(f"{name}: exact row {k} is not a row of class {i}")


def _describe(rows: GraspRows, end: Endpoint) -> str:
    parts = []
    for i in end.classes():
        for k in end.exact_rows.get(i, []):
            parts.append(f"class {i} at {math.degrees(float(rows.extra_theta[k])):.1f}°")
        s = end.sets.get(i, IntervalSet.empty())
        if s.is_full():
            parts.append(f"class {i} at any angle")
        elif not s.is_empty():
            spans = ", ".join(
                f"[{math.degrees(float(a)):.1f}°, {math.degrees(float(b)):.1f}°]"
                for a, b in zip(s.lo, s.hi, strict=True)
            )
            parts.append(f"class {i} in {spans}" if s.count <= 3 else f"class {i} ({s.count} ranges)")
    return "; ".join(parts) if len(parts) <= 4 else f"classes {end.classes()}"


def _classes(rows: GraspRows, cl: _Closure) -> list[int]:
    out = {int(i) for i in np.flatnonzero((cl.row_lev >= 0).any(axis=1))}
    out |= {int(rows.extra_class[k]) for k in np.flatnonzero(cl.x_lev >= 0)}
    return sorted(out)


def search(rows: GraspRows, start: Endpoint, goal: Endpoint, *, max_regrasps: int = 10) -> SearchResult:
    """Fewest table put-downs from start to goal by backward chaining (see the module doc).

    rows: the grid (n_grasp, n_place, n_theta, n_phi) and exact rows; start, goal: `Endpoint`s;
    max_regrasps: the deepest level searched. Angles in radians.
    """
    _check_endpoint(rows, start, "start")
    _check_endpoint(rows, goal, "goal")
    ix = _Index.build(rows)
    s_seed, g_seed = _seed(ix, start), _seed(ix, goal)
    n_nodes = rows.shape[0] * rows.shape[2] + rows.n_extra
    fwd = _chain(ix, s_seed, None, n_nodes + 1)
    reach = sorted(set(_classes(rows, fwd)) | set(start.classes()))
    s_theta, s_rows, s_x = s_seed
    g_theta = g_seed[0]

    def reached(level: int, row_lev: np.ndarray, x_lev: np.ndarray) -> bool:
        if np.any(s_rows & (row_lev >= 0)) or np.any(s_x & (x_lev >= 0)):
            return True
        return level == 0 and any(_meets(a, b) for a, b in zip(s_theta, g_theta, strict=True))

    bwd = _chain(ix, g_seed, reached, max_regrasps)
    if bwd.found is not None:
        path = _recover_path(ix, bwd, s_seed, g_seed, bwd.found)
        return SearchResult("solved", bwd.found, bwd.levels, path, reach, "")
    return SearchResult(
        "infeasible",
        None,
        bwd.levels,
        None,
        reach,
        _diagnose(rows, start, goal, fwd, bwd, reach, max_regrasps),
    )


def class_regrasps(rows: GraspRows, *, max_regrasps: int | None = None) -> Int[np.ndarray, "n_grasp n_grasp"]:
    """Fewest table put-downs from each grasp class to each other, any ϑ at either end; −1: not joined.

    out[a, b] is what `search` answers from ``{a: any angle}`` to ``{b: any angle}``, for every ordered
    pair at once: one backward chain per goal class b (the search's own levels, run until nothing is
    new or ``max_regrasps``), class a's count being the first level that holds one of its rows.
    The diagonal is 0. rows: the grid (n_grasp, n_place, n_theta, n_phi) and exact rows.
    """
    ix = _Index.build(rows)
    n_grasp, _, n_theta, _ = rows.shape
    limit = n_grasp * n_theta + rows.n_extra + 1 if max_regrasps is None else int(max_regrasps)
    never = np.iinfo(np.int64).max
    out = np.full((n_grasp, n_grasp), -1, dtype=np.int64)
    for b in range(n_grasp):
        cl = _chain(ix, _seed(ix, Endpoint({b: IntervalSet.full()})), None, limit)
        first = np.where(cl.row_lev >= 0, cl.row_lev, never).min(axis=1)
        for k in np.flatnonzero(cl.x_lev >= 0):  # exact rows count for their class too
            c = int(rows.extra_class[k])
            first[c] = min(int(first[c]), int(cl.x_lev[k]))
        out[:, b] = np.where(first < never, first, -1)
        out[b, b] = 0
    return out


def _diagnose(
    rows: GraspRows,
    start: Endpoint,
    goal: Endpoint,
    fwd: _Closure,
    bwd: _Closure,
    reach: list[int],
    max_regrasps: int,
) -> str:
    n_place = rows.shape[1]
    if not start.classes():
        return "the start allows no grasp: no grasp class is feasible there"
    if not goal.classes():
        return "the goal allows no grasp: no grasp class is feasible there"
    if all(p.is_empty() for p in fwd.levels[0].phi):
        return (
            f"the start grasp is compatible with no placement: {_describe(rows, start)} can put the part "
            f"down in none of the {n_place} placements at any φ"
        )
    if all(p.is_empty() for p in bwd.levels[0].phi):
        return (
            f"the goal class is reachable from no placement: {_describe(rows, goal)} can take the part "
            f"from none of the {n_place} placements at any φ"
        )
    if bwd.exhausted:
        shared = sorted(set(reach) & set(goal.classes()))
        if shared:
            # The classes meet, their angles do not: say so, or the class lists read as a contradiction.
            return (
                f"start and goal lie in different components: the start reaches class(es) {shared} of the "
                f"goal, but only at angles outside the goal's ({_describe(rows, goal)}); "
                f"grasps that lead to the goal come from classes {_classes(rows, bwd)}"
            )
        return (
            f"start and goal lie in different components: from the start one can reach classes {reach}, "
            f"the goal needs {goal.classes()} (reachable only from classes {_classes(rows, bwd)})"
        )
    return f"no plan within {max_regrasps} regrasps: the goal needs more put-downs than that limit"


# ----------------------------------------------------------------------------------------- oracle


def _node_list(nodes: Iterable[tuple[int, int]] | np.ndarray) -> list[tuple[int, int]]:
    arr = np.asarray(nodes) if isinstance(nodes, np.ndarray) else None
    if arr is not None and arr.dtype == bool:
        return [(int(i), int(a)) for i, a in np.argwhere(arr)]
    return [(int(i), int(a)) for i, a in nodes]


def brute_force_bfs(
    grid: Bool[np.ndarray, "n_grasp n_place n_theta n_phi"],
    start_nodes: Iterable[tuple[int, int]] | Bool[np.ndarray, "n_grasp n_theta"],
    goal_nodes: Iterable[tuple[int, int]] | Bool[np.ndarray, "n_grasp n_theta"],
) -> int | None:
    """Fewest placements on a path between grasp nodes in the dense bipartite graph; None if none.

    Nodes (i, a) and (j, b), an edge iff grid[i, j, a, b]; start/goal nodes as (i, a) pairs or bool
    (n_grasp, n_theta) masks. 0 when a start node is a goal node. The independent oracle for `search`.
    """
    g = np.asarray(grid, dtype=bool)
    goal = set(_node_list(goal_nodes))
    frontier = set(_node_list(start_nodes))
    if frontier & goal:
        return 0
    seen_grasp = set(frontier)
    seen_place: set[tuple[int, int]] = set()
    depth = 0
    queue: deque[tuple[int, int]] = deque()
    while frontier:
        depth += 1
        places: set[tuple[int, int]] = set()
        for i, a in frontier:
            for j, b in np.argwhere(g[i, :, a, :]):
                pb = (int(j), int(b))
                if pb not in seen_place:
                    seen_place.add(pb)
                    places.add(pb)
        queue.extend(places)
        nxt: set[tuple[int, int]] = set()
        while queue:
            j, b = queue.popleft()
            for i, a in np.argwhere(g[:, j, :, b]):
                ia = (int(i), int(a))
                if ia not in seen_grasp:
                    seen_grasp.add(ia)
                    nxt.add(ia)
        if nxt & goal:
            return depth
        frontier = nxt
    return None


__all__ = [
    "CellPredicate",
    "Endpoint",
    "GraspRows",
    "Level",
    "SearchResult",
    "Step",
    "brute_force_bfs",
    "class_regrasps",
    "search",
]
