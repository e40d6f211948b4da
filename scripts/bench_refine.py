"""Certified coarse-to-fine maps against the dense map, one run, one table.

The demo task (scripts/tasks/l_bracket_fig1.yaml, every pair, 360 x 360, float32): the dense map
(``grid.compute_map``) and ``refine.refined_map`` for several level schedules. Reports the cells the map
kernel evaluates (the dense map's cell stage vs the refined map's samples), the certificate's own
samples, spans proved per level, cells that differ from the dense grid and the interval error (the
measure of the symmetric difference of the rows' interval sets, degrees), and warm wall times.
Run: ``python scripts/bench_refine.py [--n 360] [--steps 8,1 12,4,1]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from regrasp_jax.maps import grid, refine
from regrasp_jax.maps import types as mtypes
from regrasp_jax.model import load_model
from regrasp_jax.planning.intervals import grid_to_intervals
from regrasp_jax.task import load_task

TASK = Path(__file__).resolve().parent / "tasks" / "l_bracket_fig1.yaml"


def interval_error_deg(grid: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Total and largest per-row measure (deg) of the symmetric difference of the rows' interval sets."""
    a, b = grid_to_intervals(grid), grid_to_intervals(reference)
    rows = np.flatnonzero((grid != reference).any(axis=-1).reshape(-1))
    per_row = [((a.row(int(r)) & ~b.row(int(r))) | (b.row(int(r)) & ~a.row(int(r)))).measure() for r in rows]
    return float(np.degrees(np.sum(per_row))), float(np.degrees(max(per_row, default=0.0)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=360)
    ap.add_argument("--steps", nargs="+", default=["8,1", "12,4,1", "24,8,1"])
    args = ap.parse_args()
    model = load_model(load_task(TASK))
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, jnp.float32)
    n = args.n
    t0 = time.perf_counter()
    grid.compute_map(mm, layout, n, n, progress=False)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    dense = grid.compute_map(mm, layout, n, n, progress=False)
    warm = time.perf_counter() - t0
    print(f"demo map {mm.n_grasp} x {mm.n_place} classes, {n} x {n}, float32")
    print(f"dense: {warm:.2f} s warm ({cold:.1f} s cold)")
    header = "steps | kernel cells (dense → refined) | saving | certificate samples | spans proved/refined per level | cells differ | interval error total/max (deg) | warm s (× dense) | cold s"
    print(header)
    print("|".join(["---"] * 9))
    for text in args.steps:
        steps = tuple(int(s) for s in text.split(","))
        t0 = time.perf_counter()
        refine.refined_map(mm, layout, n, n, steps, progress=False)
        r_cold = time.perf_counter() - t0
        r = refine.refined_map(mm, layout, n, n, steps, progress=False)
        total, worst = interval_error_deg(r.grid, dense.grid)
        levels = " ".join(f"{a}+{b}/{c}" for a, b, c in r.spans.tolist())
        print(
            f"{text} | {r.cells_dense:,} → {r.cells_evaluated:,} | {r.saving:.2f}x | {r.certificate_samples:,} | "
            f"{levels} | {int((r.grid != dense.grid).sum())} | {total:.1f}/{worst:.1f} | "
            f"{r.seconds:.2f} ({r.seconds / warm:.1f}x) | {r_cold:.1f}"
        )


if __name__ == "__main__":
    main()
