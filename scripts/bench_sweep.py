"""Throughput of ``regrasp sweep``: rows (parts × layouts) per minute on local clusters of 1 and 2 workers.

``python scripts/bench_sweep.py [--parts 6] [--layouts 2] [--resolution 24] [--workers 1,2]``

Each configuration sweeps the same part of the shipped catalogue (``scripts/catalogues/``, every
k-th part so that each file flavour is in) into a fresh folder with fresh caches of its own (maps,
grasp classes, parsed URDF, compiled kernels): the throughput of a first run, compilation included,
which is what a new catalogue costs. The cluster's start (worker processes importing JAX) is timed
apart from the sweep. The ratio is the 2-worker throughput over the 1-worker one, measured in the
same run (the machine is shared: only ratios within a run compare).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from dask.distributed import Client, LocalCluster

from regrasp_jax.apps.sweep import run_sweep
from regrasp_jax.catalogue.spec import Catalogue, load_catalogue

CATALOGUE = Path(__file__).resolve().parent / "catalogues" / "catalogue.yaml"


def sub_catalogue(n_parts: int, n_layouts: int, resolution: int) -> Catalogue:
    """Every k-th part of the shipped catalogue (n_parts of them), its first layouts, a coarser map."""
    full = load_catalogue(CATALOGUE)
    step = max(1, len(full.parts) // n_parts)
    parts = tuple(
        dataclasses.replace(p, task=p.task.with_overrides(resolution=(resolution, resolution)))
        for p in full.parts[::step][:n_parts]
    )
    return Catalogue(full.file, parts, full.layouts[:n_layouts])


def sweep_once(catalogue: Catalogue, workers: int, folder: Path) -> dict[str, float]:
    """One sweep on a new local cluster of ``workers`` processes, fresh caches: seconds and rows/min."""
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    client.wait_for_workers(workers)
    start = time.perf_counter() - t0
    try:
        cache = folder / "cache"
        summary = run_sweep(
            catalogue,
            folder / "out",
            client,
            cache_dir=cache,
            xla_dir=cache / "xla",
            progress=False,
            pictures=False,
        )
    finally:
        client.close()
        cluster.close()
    assert summary.errors == 0, f"{summary.errors} error rows"
    return {
        "start": start,
        "seconds": summary.seconds,
        "rows": summary.computed,
        "per_minute": 60.0 * summary.computed / summary.seconds,
    }


def main() -> None:
    """Sweep with each worker count and print the throughputs and their ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", type=int, default=6)
    ap.add_argument("--layouts", type=int, default=2)
    ap.add_argument("--resolution", type=int, default=24)
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    args = ap.parse_args()
    catalogue = sub_catalogue(args.parts, args.layouts, args.resolution)
    counts = [int(w) for w in args.workers.split(",")]
    print(
        f"{len(catalogue.parts)} parts x {len(catalogue.layouts)} layouts at {args.resolution}^2, "
        f"fresh caches per configuration"
    )
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        for w in counts:
            r = sweep_once(catalogue, w, Path(tmp) / f"w{w}")
            results[w] = r
            print(
                f"  {w} worker(s): {r['rows']:.0f} rows in {r['seconds']:.1f} s = {r['per_minute']:.1f} rows/min "
                f"(cluster start {r['start']:.1f} s)",
                flush=True,
            )
    if len(counts) >= 2:
        a, b = counts[0], counts[1]
        print(f"  scaling {b} vs {a} worker(s): {results[b]['per_minute'] / results[a]['per_minute']:.2f}x")


if __name__ == "__main__":
    main()
