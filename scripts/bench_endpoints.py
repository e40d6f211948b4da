"""φ interval endpoints to 1e-6 rad against the dense map, one run, one table.

The demo task (scripts/tasks/l_bracket_fig1.yaml, every pair, 360 x 360, float32): the dense map
(``grid.compute_map``) and ``endpoints.refine_map_intervals`` of it, warm (their kernels compiled by a
first run), alternated so that the machine's load weighs on both alike; the median of ``--repeat`` runs.
Reports the endpoints (two per interval short of the full circle), the brackets the predicate
contradicts (kept on the grid), the flat ones (a margin at its threshold along the whole bracket), the
lockstep rounds, kernel calls and probes, and the refinement's wall time against the dense map's. Then,
once each: plain lockstep bisection (``RowIntervals.refine``) on the reference predicate and on the fused
one with its close calls; and, with ``--refined-map``, the certified coarse-to-fine map
(``maps.refine.refined_map``, default steps).
Run: ``python scripts/bench_endpoints.py [--n 360] [--repeat 5] [--refined-map]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from regrasp_jax.maps import grid
from regrasp_jax.maps import types as mtypes
from regrasp_jax.model import load_model
from regrasp_jax.planning import endpoints
from regrasp_jax.planning.intervals import grid_to_intervals
from regrasp_jax.task import load_task

TASK = Path(__file__).resolve().parent / "tasks" / "l_bracket_fig1.yaml"


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=360)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--refined-map", action="store_true", help="also time maps.refine.refined_map")
    args = ap.parse_args()
    model = load_model(load_task(TASK))
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, jnp.float32)
    n = args.n
    fmap, cold_map = _timed(lambda: grid.compute_map(mm, layout, n, n, progress=False))
    ref_rows, cold_ref = _timed(lambda: endpoints.refine_map_intervals(mm, layout, fmap))
    print(f"demo map {mm.n_grasp} x {mm.n_place} classes, {n} x {n}, float32")
    print(f"cold (compiles included): dense {cold_map:.1f} s, endpoints {cold_ref:.1f} s")
    dense_s, refine_s = [], []
    for _ in range(args.repeat):
        fmap, t = _timed(lambda: grid.compute_map(mm, layout, n, n, progress=False))
        dense_s.append(t)
        ref_rows = endpoints.refine_map_intervals(mm, layout, fmap)
        refine_s.append(ref_rows.seconds)
    r = ref_rows
    assert np.array_equal(r.intervals.rasterise(), fmap.grid)
    half = grid_to_intervals(fmap.grid)
    part = (half.hi - half.lo) < 2 * np.pi
    moved = np.concatenate([r.intervals.lo[part] - half.lo[part], r.intervals.hi[part] - half.hi[part]])
    d, e = statistics.median(dense_s), statistics.median(refine_s)
    print(
        "method | endpoints | kept on grid | flat | unconverged | rounds | kernel calls | probes (per end) "
        "| warm s (median of runs) | × dense map"
    )
    print("|".join(["---"] * 10))
    print(
        f"dense map | | | | | | | {int(fmap.grid.size):,} cells | {d:.3f} ({' '.join(f'{x:.2f}' for x in dense_s)}) | 1"
    )
    print(
        f"guided (product) | {r.endpoints} | {r.disagreements} | {r.flat} | {r.unconverged} | {r.rounds} | "
        f"{r.calls} | {r.probes:,} ({r.probes / max(r.endpoints, 1):.1f}) | "
        f"{e:.3f} ({' '.join(f'{x:.2f}' for x in refine_s)}) | {e / d:.2f}"
    )
    print(
        f"  ends moved from the half step: mean {np.degrees(np.abs(moved)).mean():.3f}°, max {np.degrees(np.abs(moved)).max():.3f}°"
    )
    print(
        f"  per run, endpoints / dense: {' '.join(f'{b / a:.2f}' for a, b in zip(dense_s, refine_s, strict=True))}"
    )
    endpoints.compiled(mm, layout, "fused").result()  # compiled before it is timed
    for kernel in ("reference", "fused"):
        _, t_dense = _timed(lambda: grid.compute_map(mm, layout, n, n, progress=False))
        b = endpoints.refine_rows(
            mm,
            layout,
            *_map_rows(fmap),
            fmap.grid.reshape(-1, n),
            shape=fmap.shape[:3],
            method="bisect",
            kernel=kernel,
        )
        same = np.array_equal(b.intervals.rasterise(), fmap.grid)
        print(
            f"bisect, {kernel} | {b.endpoints} | {b.disagreements} | | | {b.rounds} | {b.calls} | "
            f"{b.probes:,} ({b.probes / max(b.endpoints, 1):.1f}) | {b.seconds:.3f} | {b.seconds / t_dense:.2f}"
            + ("" if same else " (DOES NOT RASTERISE TO THE GRID)")
        )
    if args.refined_map:
        from regrasp_jax.maps import refine

        refine.refined_map(mm, layout, n, n, progress=False)
        _, t_dense = _timed(lambda: grid.compute_map(mm, layout, n, n, progress=False))
        rm = refine.refined_map(mm, layout, n, n, progress=False)
        print(
            f"maps.refine.refined_map {rm.steps} (certified grid, half-step ends) | | | | | | | "
            f"{rm.cells_evaluated:,} cells | {rm.seconds:.3f} | {rm.seconds / t_dense:.2f}"
        )


def _map_rows(fmap):
    n_grasp, n_place, n_theta, _ = fmap.shape
    ii, jj, aa = np.meshgrid(np.arange(n_grasp), np.arange(n_place), np.arange(n_theta), indexing="ij")
    return ii.ravel(), jj.ravel(), np.asarray(fmap.theta)[aa.ravel()]


if __name__ == "__main__":
    main()
