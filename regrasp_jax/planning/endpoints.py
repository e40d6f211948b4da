"""Interval endpoints of the map's φ-rows to 1e-6 rad: the map's own verdict at any φ, bisected in lockstep.

The dense map (`maps.grid.compute_map`) samples each row (grasp class i, placement j, ϑ) at the n_phi
grid angles, so a run of feasible samples (`planning.intervals.grid_to_intervals`) is reported to half
a grid step of where it really ends. The regrasp search of Tournassoud, Lozano-Pérez & Mazer (1987)
works on the intervals of feasible φ themselves; here each endpoint of each run is located between its
two bracketing grid samples (the last feasible and the first infeasible one) to ``tol`` rad, on the
map's own predicate evaluated at that φ, and nowhere else: only boundary cells are evaluated.

All endpoints move in lockstep: one round evaluates every unfinished endpoint at once, in calls of one
fixed-shape jitted kernel (padded to its batch, `maps.driver.close_call_batch`), never a call per endpoint. The verdict of a probe
is `maps.reference.cell_codes` == 0 in the map's dtype (the one definition of each constraint, which the
fused map equals cell for cell, tests/test_fast_kernel.py); the same call returns the cell's deciding
margin g (min(hand-table, max over branches of min(IK, arm-table, arm-part)); g > 0 exactly where the
verdict is feasible), which places the next probes (`guided_bisection`): once at the regula-falsi root
of g between the bracket's ends, then three probes 0.9·tol apart around the next root (two neighbours
that disagree close the bracket; float32 margins put the root a few 1e-7 rad off), a plain bisection
step whenever a round did not halve the bracket. Every bracket end is a verdict, never a margin, so the
result is the certificate bisection gives (`planning.intervals.bisect_boundaries`): a point seen
feasible within ``tol`` of one seen infeasible, in about 8 probes per endpoint on the demo map (the
bracket check included) where bisection takes 17. Where a margin sits at its threshold along a whole
bracket (`RefinedRows.flat`) the verdict flips with round-off and any flip found is the boundary: such
a bracket's first round is a short comb from its feasible end, which mostly finds one at once; in
float32 a shallow boundary is blurred over ~1e-6 rad the same way.

`MapRowPredicate` is the verdict as a `planning.intervals.RowPredicate`, for `RowIntervals.refine`
(plain lockstep bisection): the reference, or the fused kernel with its close calls re-decided by the
reference exactly as ``maps.driver.compute_rows`` does (``kernel="fused"``). scripts/bench_endpoints.py
compares the three.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float, Int

from regrasp_jax.frames import TAU
from regrasp_jax.maps import fused
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps.driver import (
    Job,
    aot_compile,
    close_call_batch,
    close_call_kernel,
    grasp_verdicts,
    host,
    kernels_for,
    run_chunks,
)
from regrasp_jax.maps.fused import ROW_BLOCKED, ROW_UNDECIDED
from regrasp_jax.maps.types import Layout, MapModel
from regrasp_jax.planning.intervals import RowIntervals, grid_to_intervals
from regrasp_jax.tolerances import close_call_band

#: Queries per call of the fused verdict kernel (``MapRowPredicate(kernel="fused")``).
FUSED_CHUNK = 1024

#: Default endpoint tolerance (rad): the width of the final bracket.
ENDPOINT_TOL = 1e-6

#: Rounds after which an endpoint still wider than tol is left at its last feasible probe (reported).
MAX_ROUNDS = 64

#: Probes per round around the estimated root, and their spacing in units of tol (< 1: two neighbours
#: that disagree close the bracket).
_COMB = 3
_SPACING = 0.9

#: At most this many extra, evenly spaced probes per bracket in the slots a round's last call would pad.
_SPARE_MAX = 31

#: Probes of a flat bracket's first round, ``_SPACING``·tol apart from its feasible end: where a margin
#: sits at its threshold the verdict flips with its round-off, so a short comb finds a flip (the demo
#: map in float64 has 569 such brackets of 1812; with the comb its endpoints take 14,100 probes in 10
#: rounds instead of 16,221 in 13; 8 probes close 92 % of them at once, 4 make the fewest probes).
_FLAT_COMB = 4

#: One float below 2π: where a refined lower end that reached 2π is put, to keep lo < 2π.
_BELOW_TAU = float(np.nextafter(TAU, 0.0))


# ---------------------------------------------------------------------------------------------- kernels


def _fused_cells(m: MapModel, layout: Layout, i, j, theta, cos_phi, sin_phi):
    """Per query (FUSED_CHUNK,): the fused verdict (bool) and its close call (bool), one φ per query.

    ``compute_rows``'s cell stage for one cell: ``fused.cells`` (IK, arm-table, arm-part), the
    hand-table row test and, where it is undecided, the per-cell hand-table kernel.
    """
    tables = kernels_for(m).tables

    def one(a, b, t, c, s):
        code, _branch, close = fused.cells(m, tables, layout, a[None], b[None], t[None], c[None], s[None])
        status = fused.row_hand_table(m, tables, layout, a, b, t, close_call_band(layout.table_point.dtype))
        clear, h_close = fused.hand_table_verdicts(m, layout, a[None], b[None], t[None], c[None], s[None])
        undecided = status == ROW_UNDECIDED
        open_ = status != ROW_BLOCKED
        ok = open_ & (code[0, 0] == 0) & (~undecided | clear[0, 0])
        near = open_ & (close[0, 0] | (undecided & h_close[0, 0]))
        return ok, near

    return jax.vmap(one)(i, j, theta, cos_phi, sin_phi)


def fused_kernel(mm: MapModel) -> Any:
    """Jitted ``(i, j, ϑ, layout, cos φ, sin φ)`` (each (FUSED_CHUNK,)) → verdict, close call (bool each).

    For an arm without the fused kernel (not OPW) the reference verdict, never a close call.
    """
    kc = kernels_for(mm)
    if kc.tables.opw is not None:
        return kc.jitted("endpoint_fused", lambda m, a, b, t, lay, c, s: _fused_cells(m, lay, a, b, t, c, s))

    def reference(m, a, b, t, lay, c, s):
        code, _, _ = jax.vmap(ref.cell_verdict, (None, None, 0, 0, 0, 0))(m, lay, a, b, t, jnp.arctan2(s, c))
        return code == 0, jnp.zeros(code.shape, dtype=bool)

    return kc.jitted("endpoint_fused_reference", reference)


def _shapes(layout: Layout, n: int, *kinds: str) -> list[Any]:
    dtype = layout.table_point.dtype
    out: list[Any] = []
    for k in kinds:
        if k == "layout":
            out.append(jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), layout))
        else:
            out.append(jax.ShapeDtypeStruct((n,), jnp.int32 if k == "int" else dtype))
    return out


def compiled(mm: MapModel, layout: Layout, kind: str = "probe") -> Job:
    """The ``kind`` kernel compiled for ``layout``'s dtype in the driver's compile thread (a `Job` of the
    executable; once per model and dtype). "probe": the driver's close-call kernel
    (``maps.driver.close_call_kernel``: verdict and deciding margin of `MapRowPredicate.chunk` cells; one
    compiled program serves the map's close calls and the probes); "fused": `fused_kernel`."""
    if kind == "probe":
        return close_call_kernel(mm, layout)
    name = jnp.dtype(layout.table_point.dtype).name
    fn, args = fused_kernel(mm), _shapes(layout, FUSED_CHUNK, "int", "int", "real", "layout", "real", "real")
    dtype = layout.table_point.dtype
    return kernels_for(mm).compile_in_background(
        f"endpoint_{kind}_{name}", lambda: aot_compile(fn, args, dtype)
    )


# -------------------------------------------------------------------------------------------- predicate


@dataclasses.dataclass
class MapRowPredicate:
    """The map's verdict (code == 0) of rows (i, j, ϑ) at any φ: a `planning.intervals.RowPredicate`.

    ``pred(rows (m,) int, phi (m,) rad) → bool (m,)``: row ``rows[q]`` (an index into i, j, theta, each
    (n_row,); ϑ rad) at ``phi[q]``, as ``maps.driver.compute_rows`` decides that cell, in the layout's
    dtype. kernel "reference": `maps.reference.cell_codes` (the driver's close-call kernel); "fused": the fused kernel,
    its close calls re-decided through the driver's own close-call kernel (`fused_kernel`). ``alive``
    (n_row,) bool: rows known to pass the tests that do not depend on φ (hand-object, contact area),
    e.g. rows with a feasible cell in the map; None: found by ``maps.driver.grasp_verdicts`` on first
    use. ``calls``, ``queries`` and ``reference_cells`` count kernel calls, queries and cells the
    reference decided.
    """

    mm: MapModel
    layout: Layout
    i: Int[np.ndarray, " n_row"]
    j: Int[np.ndarray, " n_row"]
    theta: Float[np.ndarray, " n_row"]
    alive: Bool[np.ndarray, " n_row"] | None = None
    kernel: str = "reference"
    calls: int = 0
    queries: int = 0
    reference_cells: int = 0

    def __post_init__(self) -> None:
        if self.kernel not in ("reference", "fused"):
            raise ValueError(f"kernel {self.kernel!r}: expected 'reference' or 'fused'")
        self.i = np.asarray(self.i, dtype=np.int32).reshape(-1)
        self.j = np.asarray(self.j, dtype=np.int32).reshape(-1)
        self.theta = np.asarray(self.theta, dtype=np.float64).reshape(-1)
        self._known = np.zeros(self.i.size, dtype=bool)
        self._alive = np.zeros(self.i.size, dtype=bool)
        if self.alive is not None:
            self._known[:] = True
            self._alive[:] = np.asarray(self.alive, dtype=bool).reshape(-1)

    @property
    def chunk(self) -> int:
        """Probes per call of the reference kernel (`maps.driver.close_call_batch`: fewer for more IK candidates)."""
        return close_call_batch(self.mm)

    def _alive_rows(self, rows: np.ndarray) -> np.ndarray:
        todo = np.unique(rows[~self._known[rows]])
        if todo.size:
            dtype = self.layout.table_point.dtype
            hand_object, area_ok = grasp_verdicts(self.mm, self.i[todo], self.theta[todo], dtype)
            self._alive[todo] = hand_object & area_ok
            self._known[todo] = True
        return self._alive[rows]

    def __call__(self, rows: Int[np.ndarray, " m"], phi: Float[np.ndarray, " m"]) -> Bool[np.ndarray, " m"]:
        if self.kernel == "reference":
            return self.probe(rows, phi)[0]
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        phi = np.asarray(phi, dtype=np.float64).reshape(-1)
        ok = np.zeros(rows.size, dtype=bool)
        q = np.flatnonzero(self._alive_rows(rows))
        if q.size == 0:
            return ok
        dtype = self.layout.table_point.dtype
        r, p = rows[q], phi[q]
        n = FUSED_CHUNK
        rp, pp = _pad(r, n), _pad(p, n)
        ii, jj, tt = host(self.i[rp], np.int32), host(self.j[rp], np.int32), host(self.theta[rp], dtype)
        cc, ss = host(np.cos(pp), dtype), host(np.sin(pp), dtype)  # as the map computes cos φ, sin φ
        fn = compiled(self.mm, self.layout, "fused").result()
        outs = list(
            run_chunks(
                lambda s: fn(
                    ii[s : s + n], jj[s : s + n], tt[s : s + n], self.layout, cc[s : s + n], ss[s : s + n]
                ),
                range(0, rp.size, n),
            )
        )
        self.calls += len(outs)
        self.queries += int(q.size)
        verdict = np.concatenate([v for v, _ in outs])[: q.size]
        near = np.flatnonzero(np.concatenate([c for _, c in outs])[: q.size])
        if near.size:
            verdict[near] = self._close_calls(r[near], p[near])
        ok[q] = verdict
        return ok

    def probe(
        self, rows: Int[np.ndarray, " m"], phi: Float[np.ndarray, " m"]
    ) -> tuple[Bool[np.ndarray, " m"], Float[np.ndarray, " m"]]:
        """Reference verdicts (m,) bool and deciding margins g (m,) float64 (m or rad; −inf off alive rows)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        phi = np.asarray(phi, dtype=np.float64).reshape(-1)
        ok = np.zeros(rows.size, dtype=bool)
        g = np.full(rows.size, -np.inf)
        q = np.flatnonzero(self._alive_rows(rows))
        if q.size == 0:
            return ok, g
        dtype = self.layout.table_point.dtype
        n = self.chunk
        rp, pp = _pad(rows[q], n), _pad(phi[q], n)
        ii, jj, tt = host(self.i[rp], np.int32), host(self.j[rp], np.int32), host(self.theta[rp], dtype)
        ph = host(pp, dtype)
        fn = compiled(self.mm, self.layout, "probe").result()
        outs = list(
            run_chunks(
                lambda s: fn(ii[s : s + n], jj[s : s + n], tt[s : s + n], ph[s : s + n], self.layout),
                range(0, rp.size, n),
            )
        )
        self.calls += len(outs)
        self.queries += int(q.size)
        self.reference_cells += int(q.size)
        ok[q] = np.concatenate([code == 0 for code, _, _ in outs])[: q.size]
        g[q] = np.concatenate([x.astype(np.float64) for _, _, x in outs])[: q.size]
        return ok, g

    def _close_calls(self, rows: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``cell_codes == 0`` through the driver's close-call kernel (its batch shape, its dtype)."""
        dtype = self.layout.table_point.dtype
        fn = close_call_kernel(self.mm, self.layout).result()
        n = self.chunk
        rp, pp = _pad(rows, n), _pad(phi, n)
        outs = list(
            run_chunks(
                lambda s: fn(
                    host(self.i[rp[s : s + n]], np.int32),
                    host(self.j[rp[s : s + n]], np.int32),
                    host(self.theta[rp[s : s + n]], dtype),
                    host(pp[s : s + n], dtype),
                    self.layout,
                )[0],
                range(0, rp.size, n),
            )
        )
        self.calls += len(outs)
        self.reference_cells += int(rows.size)
        return np.concatenate(outs)[: rows.size] == 0


def _pad(x: np.ndarray, n: int) -> np.ndarray:
    """x padded with its first entry to a multiple of n (fixed kernel shapes)."""
    return np.concatenate([x, np.repeat(x[:1], -x.size % n)])


# ---------------------------------------------------------------------------------------- the bisection


class Prober(Protocol):
    """What `guided_bisection` probes: verdicts (m,) bool and deciding margins (m,) of rows at angles (rad),
    ``chunk`` probes a call (a round's last call is padded to it, so its spare slots are free)."""

    @property
    def chunk(self) -> int: ...

    def probe(self, rows: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def guided_bisection(
    pred: Prober,
    rows: Int[np.ndarray, " m"],
    a_in: Float[np.ndarray, " m"],
    a_out: Float[np.ndarray, " m"],
    *,
    g_in: Float[np.ndarray, " m"] | None = None,
    g_out: Float[np.ndarray, " m"] | None = None,
    flat: Bool[np.ndarray, " m"] | None = None,
    tol: float = ENDPOINT_TOL,
    max_rounds: int = MAX_ROUNDS,
) -> tuple[Float[np.ndarray, " m"], Bool[np.ndarray, " m"], int]:
    """Boundaries (m,) rad of rows ``rows`` between a_in (seen feasible) and a_out (seen infeasible).

    a_in, a_out (m,): bracket ends, rad, possibly unwrapped (the result is in their frame); they are
    assumed checked. g_in, g_out (m,): the margins there when known (else probed). Each round probes
    every open bracket (`pred.probe`) near the regula-falsi root of the margin between its ends: once
    on the first round, then ``_COMB`` probes ``_SPACING``·tol apart around it (any two neighbours that
    disagree close the bracket; the margins' own round-off puts the root's estimate a few 1e-7 rad off),
    once at the middle when the bracket is nearly closed or the last round did not halve it; the slots
    that the round's last call of ``pred.chunk`` probes would pad get evenly spaced probes across the
    brackets (up to ``_SPARE_MAX`` each: a round of few brackets shrinks them many times over). ``flat``
    (m,): brackets whose margin is within round-off of its threshold at both ends; their first round
    probes ``_FLAT_COMB`` points ``_SPACING``·tol apart from the feasible end instead (a regula-falsi
    root of round-off is no estimate). Brackets narrow on the verdicts only. Returns the feasible ends (a point seen feasible within tol of one seen
    infeasible; a_in where nothing was probed), which brackets are still wider than tol after
    max_rounds (bool (m,)), and the rounds run.
    """
    rows = np.asarray(rows, dtype=np.int64)
    x_in = np.asarray(a_in, dtype=np.float64).copy()
    x_out = np.asarray(a_out, dtype=np.float64).copy()
    m = rows.size
    if m == 0:
        return x_in, np.zeros(0, dtype=bool), 0
    if g_in is None or g_out is None:
        _, g = pred.probe(np.concatenate([rows, rows]), np.mod(np.concatenate([x_in, x_out]), TAU))
        g_in, g_out = g[:m], g[m:]
    g_in = np.asarray(g_in, dtype=np.float64).copy()
    g_out = np.asarray(g_out, dtype=np.float64).copy()
    spacing = _SPACING * tol
    first = np.ones(m, dtype=bool)
    slow = np.zeros(m, dtype=bool)
    flat_first = np.zeros(m, dtype=bool) if flat is None else np.asarray(flat, dtype=bool).copy()
    slot = np.arange(_COMB) - 0.5 * (_COMB - 1)  # comb offsets, in spacings
    flat_at = (np.arange(_FLAT_COMB) + 1.0) * spacing  # from the feasible end
    rounds = 0
    for _ in range(max_rounds):
        k = np.flatnonzero(np.abs(x_out - x_in) > tol)
        if k.size == 0:
            break
        rounds += 1
        xi, xo, gi, go = x_in[k], x_out[k], g_in[k], g_out[k]
        w = xo - xi
        width, d = np.abs(w), np.sign(w)
        with np.errstate(divide="ignore", invalid="ignore"):
            falsi = gi / (gi - go)
        falsi = np.where(np.isfinite(falsi) & (gi > 0) & (go <= 0), falsi, 0.5)
        middle = slow[k] | (width <= 2.2 * spacing)  # half of it is then within tol
        comb = ~first[k] & ~middle
        frac = np.where(middle, 0.5, falsi)
        half_span = np.where(comb, 0.5 * (_COMB - 1) * spacing, 0.0)
        clear = (1.001 * half_span + 1e-3 * spacing) / width  # every probe strictly inside the bracket
        t = np.clip(frac, clear, 1.0 - clear)
        # probe positions as fractions of the bracket from its feasible end: the comb, or one probe
        frac_at = t[:, None] + np.where(comb[:, None], slot[None, :] * spacing / width[:, None], 0.0)
        used = comb[:, None] | (slot[None, :] == slot[_COMB // 2])
        # slots the last call of the round would pad: evenly spaced probes (a small round's brackets
        # shrink many times over instead of one round after another)
        spare = min(int(-np.count_nonzero(used) % pred.chunk) // k.size, _SPARE_MAX)
        if spare:
            even = np.broadcast_to((np.arange(spare) + 1.0) / (spare + 1.0), (k.size, spare))
            frac_at = np.concatenate([frac_at, even], axis=1)
            used = np.concatenate([used, np.ones((k.size, spare), dtype=bool)], axis=1)
        fc = flat_first[k] & (width > 1.01 * flat_at[-1])  # the comb strictly inside the bracket
        if fc.any():
            flat_comb = np.where(fc[:, None], flat_at[None, :] / width[:, None], np.inf)
            frac_at = np.concatenate([frac_at, flat_comb], axis=1)
            used = np.concatenate(
                [used & ~fc[:, None], fc[:, None] & np.ones_like(flat_comb, dtype=bool)], axis=1
            )
        frac_at = np.sort(np.where(used, frac_at, np.inf), axis=1)  # in order, unused slots last
        used = np.isfinite(frac_at)
        pos = xi[:, None] + d[:, None] * np.where(used, frac_at, 0.0) * width[:, None]
        qi, qs = np.nonzero(used)
        ok_f, g_f = pred.probe(rows[k][qi], np.mod(pos[qi, qs], TAU))
        ok = np.ones(used.shape, dtype=bool)
        g = np.zeros(used.shape)
        ok[qi, qs], g[qi, qs] = ok_f, g_f
        # probes in order from the feasible end: the first infeasible one bounds the bracket
        out_mask = ~ok & used
        has_out = out_mask.any(axis=1)
        f = np.argmax(out_mask, axis=1)
        rr = np.arange(k.size)
        in_at = np.where(has_out, np.maximum(f - 1, 0), used.sum(axis=1) - 1)
        moved_in = ~has_out | (f > 0)
        new_out = np.where(has_out, pos[rr, f], xo)
        new_gout = np.where(has_out, g[rr, f], go)
        new_in = np.where(moved_in, pos[rr, in_at], xi)
        new_gin = np.where(moved_in, g[rr, in_at], gi)
        slow[k] = ~first[k] & (np.abs(new_out - new_in) > 0.5 * width)
        first[k] = False
        flat_first[k] = False
        x_in[k], g_in[k], x_out[k], g_out[k] = new_in, new_gin, new_out, new_gout
    return x_in, np.abs(x_out - x_in) > tol, rounds


# ---------------------------------------------------------------------------------------------- results


@dataclasses.dataclass(frozen=True)
class RefinedRows:
    """Interval sets of map rows with refined endpoints, and what refining them took.

    intervals: the rows' `RowIntervals` (rad, endpoints within ``tol`` of the predicate's boundary);
    extra: those of the exact-angle rows refined with them (`refine_map_intervals`), else None;
    endpoints: endpoints refined (two per interval short of the full circle); disagreements: endpoints
    kept at the grid's half-step value because the predicate contradicted the grid at their bracketing
    samples (0 when the grid is the map of the same model and layout); flat: endpoints whose margin is
    within the close-call band at both bracketing samples (a constraint at its threshold all along the
    row: such runs are the float round-off of a margin that stays ~0, not geometry; "guided" only);
    unconverged: endpoints still wider than tol after `MAX_ROUNDS`; rounds: lockstep rounds; calls,
    probes: kernel calls and cells evaluated; seconds: wall time; method: "guided" or "bisect".
    """

    intervals: RowIntervals
    extra: RowIntervals | None
    endpoints: int
    disagreements: int
    flat: int
    unconverged: int
    rounds: int
    calls: int
    probes: int
    tol: float
    seconds: float
    method: str


def refine_rows(
    mm: MapModel,
    layout: Layout,
    i: Int[np.ndarray, " n_row"],
    j: Int[np.ndarray, " n_row"],
    theta: Float[np.ndarray, " n_row"],
    feasible: Bool[np.ndarray, "n_row n_phi"],
    *,
    shape: tuple[int, ...] | None = None,
    tol: float = ENDPOINT_TOL,
    method: str = "guided",
    kernel: str = "reference",
) -> RefinedRows:
    """Interval sets of rows (i, j, ϑ) (n_row,) whose feasible φ samples are ``feasible`` (n_row, n_phi).

    ``feasible``: ``compute_rows``'s verdict (codes == 0) of these rows at ``grid_angles(n_phi)`` in
    ``layout``'s dtype (ϑ rad); ``shape``: the rows' leading shape in the result (default (n_row,)).
    Every endpoint is located between its grid samples to ``tol`` rad, all in lockstep: method
    "guided" (`guided_bisection`, reference verdicts and margins) or "bisect" (plain bisection,
    `RowIntervals.refine`, on `MapRowPredicate` with ``kernel``). Brackets the predicate contradicts
    keep their grid endpoint and are counted. The result rasterises back to ``feasible``.
    """
    if method not in ("guided", "bisect"):
        raise ValueError(f"method {method!r}: expected 'guided' or 'bisect'")
    t0 = time.perf_counter()
    feasible = np.asarray(feasible, dtype=bool)
    n_row, n_phi = feasible.shape
    grid_rows = grid_to_intervals(feasible)
    alive = np.asarray(feasible.any(axis=1), dtype=bool)
    pred = MapRowPredicate(mm, layout, i, j, theta, alive=alive, kernel=kernel)
    n_end = 2 * int(np.count_nonzero((grid_rows.hi - grid_rows.lo) < TAU))
    if method == "bisect":
        refined, kept = grid_rows.refine(pred, tol=tol)
        flat = unconverged = 0
        rounds = int(np.ceil(np.log2(max(TAU / n_phi / tol, 1.0)))) if n_end else 0
    else:
        lo, hi, kept, flat, unconverged, rounds = _refine_guided(grid_rows, pred, tol)
        refined = dataclasses.replace(grid_rows, lo=lo, hi=hi)
    return RefinedRows(
        intervals=dataclasses.replace(refined, shape=tuple(shape) if shape is not None else (n_row,)),
        extra=None,
        endpoints=n_end,
        disagreements=int(kept),
        flat=int(flat),
        unconverged=int(unconverged),
        rounds=int(rounds),
        calls=pred.calls,
        probes=pred.queries,
        tol=float(tol),
        seconds=time.perf_counter() - t0,
        method=method,
    )


def _refine_guided(
    grid_rows: RowIntervals, pred: MapRowPredicate, tol: float
) -> tuple[np.ndarray, np.ndarray, int, int, int, int]:
    """Refined lo, hi of half-step grid rows (laid out as `RowIntervals.refine` does) and counts."""
    lo, hi, n = grid_rows.lo, grid_rows.hi, grid_rows.n
    rows = np.repeat(np.arange(grid_rows.n_row, dtype=np.int64), np.diff(grid_rows.offsets))
    idx = np.flatnonzero((hi - lo) < TAU)  # the full circle has no endpoints
    if idx.size == 0:
        return lo.copy(), hi.copy(), 0, 0, 0, 0
    step = TAU / n
    s = np.rint(lo[idx] / step + 0.5).astype(np.int64)  # first feasible sample of the run
    e = np.rint(hi[idx] / step - 0.5).astype(np.int64)  # last feasible sample
    a_in = np.concatenate([_unwrapped(s, n), _unwrapped(e, n)])
    a_out = np.concatenate([_unwrapped(s - 1, n), _unwrapped(e + 1, n)])
    rr = np.concatenate([rows[idx], rows[idx]])
    # The brackets are checked at the grid's own sample angles, bit for bit (a boundary exactly on a
    # sample gets the grid's verdict); the same probes give the margins the first estimates start from.
    samples = np.mod(np.concatenate([s, e, s - 1, e + 1]), n)
    m = a_in.size
    seen, g = pred.probe(np.concatenate([rr, rr]), TAU * samples / n)
    valid = seen[:m] & ~seen[m:]
    band = close_call_band(pred.layout.table_point.dtype)
    flat = valid & (np.abs(g[:m]) < band) & (np.abs(g[m:]) < band)
    vi = np.flatnonzero(valid)
    b = a_in.copy()
    wide = np.zeros(m, dtype=bool)
    rounds = 0
    if vi.size:
        b[vi], wide[vi], rounds = guided_bisection(
            pred,
            rr[vi],
            a_in[vi],
            a_out[vi],
            g_in=g[:m][vi],
            g_out=g[m:][vi],
            flat=flat[vi],
            tol=tol,
        )
    k = idx.size
    new_lo, new_hi = lo.copy(), hi.copy()
    # invalid brackets (the grid came from another evaluation) keep the half-step endpoint
    new_lo[idx] = np.where(valid[:k], np.minimum(b[:k], _BELOW_TAU), lo[idx])
    new_hi[idx] = np.where(valid[k:], b[k:], hi[idx])
    n_bad, n_flat, n_wide = (int(np.count_nonzero(x)) for x in (~valid, flat, wide))
    return new_lo, new_hi, n_bad, n_flat, n_wide, rounds


def _unwrapped(index: np.ndarray, n: int) -> np.ndarray:
    """Angle of sample ``index`` (any integer) as θ[index mod n] + 2π·(index div n), rad."""
    index = np.asarray(index, dtype=np.int64)
    return TAU * np.mod(index, n) / n + TAU * np.floor_divide(index, n)


def _split(ri: RowIntervals, n_first: int, shapes: tuple[tuple[int, ...], tuple[int, ...]]):
    """The first n_first rows of ri and the rest, as two `RowIntervals` of the given leading shapes."""
    cut = int(ri.offsets[n_first])
    a = RowIntervals(ri.lo[:cut], ri.hi[:cut], ri.offsets[: n_first + 1].copy(), shapes[0], ri.n)
    b = RowIntervals(ri.lo[cut:], ri.hi[cut:], ri.offsets[n_first:] - cut, shapes[1], ri.n)
    return a, b


def refine_map_intervals(
    mm: MapModel,
    layout: Layout,
    fmap: Any,
    *,
    extra: Any = None,
    extra_shape: tuple[int, ...] | None = None,
    tol: float = ENDPOINT_TOL,
    method: str = "guided",
) -> RefinedRows:
    """The φ-row interval sets of a dense map, shape (n_grasp, n_place, n_theta), endpoints to ``tol`` rad.

    ``fmap``: the `maps.grid.FeasibilityMap` of (mm, layout) (grid (n_grasp, n_place, n_theta, n_phi),
    ϑ samples rad); ``extra``: exact-angle rows of the same layout over the same φ samples
    (``maps.driver.Rows``, (n_extra,) rows), refined in the same lockstep rounds into
    ``RefinedRows.extra`` of leading shape ``extra_shape`` (default (n_extra,)). Both rasterise back to
    their grids. See `refine_rows`.
    """
    n_grasp, n_place, n_theta, n_phi = fmap.shape
    ii, jj, aa = np.meshgrid(np.arange(n_grasp), np.arange(n_place), np.arange(n_theta), indexing="ij")
    i, j = ii.ravel(), jj.ravel()
    theta = np.asarray(fmap.theta, dtype=np.float64)[aa.ravel()]
    feasible = fmap.grid.reshape(-1, n_phi)
    n_map = feasible.shape[0]
    n_extra = 0 if extra is None else len(extra.i)
    if n_extra:
        i = np.concatenate([i, extra.i])
        j = np.concatenate([j, extra.j])
        theta = np.concatenate([theta, np.asarray(extra.theta, dtype=np.float64)])
        feasible = np.concatenate([feasible, np.asarray(extra.codes) == 0])
    out = refine_rows(mm, layout, i, j, theta, feasible, tol=tol, method=method)
    shapes = ((n_grasp, n_place, n_theta), tuple(extra_shape) if extra_shape is not None else (n_extra,))
    rows, rest = _split(out.intervals, n_map, shapes)
    return dataclasses.replace(out, intervals=rows, extra=rest if extra is not None else None)


__all__ = [
    "ENDPOINT_TOL",
    "FUSED_CHUNK",
    "MAX_ROUNDS",
    "MapRowPredicate",
    "Prober",
    "RefinedRows",
    "compiled",
    "fused_kernel",
    "guided_bisection",
    "refine_map_intervals",
    "refine_rows",
]
