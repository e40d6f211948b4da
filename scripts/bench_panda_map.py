"""7-joint arms' maps against a 6R arm's, in one run: the Panda and iiwa tasks and the PUMA 560's, same resolution.

Each arm in its own subprocess (a fresh process: the first map includes its compile), float32 as the
command line maps: ``grid.compute_map`` twice (the first with the compile, the second warm), cells/s of
the warm one, peak RSS of the process. The Panda's map runs its fused kernel over its K = 8·ik_samples
IK candidates (`maps.fused.cells_panda`, `maps.driver.cells_kind`), the iiwa's the reference predicate
per cell over its K = 8·ik_samples candidates; the PUMA's the fused OPW kernel.
`scripts/bench_kinematics.py --panda-only` times the Panda's and the PUMA's maps with float64 verdicts in
one process, and the Panda's reference predicate per cell as the baseline.
Run: ``python scripts/bench_panda_map.py [--resolution 36] [--ik-samples 16]``; prints one JSON line per arm.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TASKS = {
    "panda": REPO / "scripts" / "tasks" / "panda_demo.yaml",
    "iiwa14": REPO / "scripts" / "tasks" / "iiwa_demo.yaml",
    "puma560": REPO / "scripts" / "tasks" / "l_bracket_grasp.yaml",
}

CHILD = """
import dataclasses, json, resource, sys, time
import jax.numpy as jnp
from regrasp_jax.maps import grid, types as mtypes
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task
path, n, n_r = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
task = load_task(path).with_overrides(resolution=(n, n))
task = dataclasses.replace(task, ik_samples=n_r)
model = load_model(task)
mm = mtypes.map_model(model)
layout = mtypes.layout_of(model, jnp.float32)
t0 = time.perf_counter()
fmap = grid.compute_map(mm, layout, n, n, progress=False)
t1 = time.perf_counter()
again = grid.compute_map(mm, layout, n, n, progress=False)
t2 = time.perf_counter()
assert (again.rejected_by == fmap.rejected_by).all()
cells = int(fmap.rejected_by.size)
print(json.dumps({
    "robot": model.robot.name, "ik_family": model.robot.ik_family, "candidates": model.robot.ik_candidates,
    "shape": list(fmap.rejected_by.shape), "cells": cells, "feasible": float(fmap.grid.mean()),
    "first_s": round(t1 - t0, 2), "warm_s": round(t2 - t1, 2), "cells_per_s": round(cells / (t2 - t1)),
    "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
}))
"""


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolution", type=int, default=36)
    p.add_argument("--ik-samples", type=int, default=16)
    args = p.parse_args(argv)
    for name, task in TASKS.items():
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(task), str(args.resolution), str(args.ik_samples)],
            check=True,
            capture_output=True,
            text=True,
        )
        print(json.dumps({"arm": name, **json.loads(out.stdout.strip().splitlines()[-1])}), flush=True)


if __name__ == "__main__":
    main()
