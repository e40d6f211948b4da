"""Benchmark of the feasibility map kernel, one run, one table.

The demo task's full map (scripts/tasks/l_bracket_fig1.yaml, every pair, 360 x 360) through
- ``fast f32`` / ``fast f64`` / ``f64 by recheck``: ``grid.compute_map`` (the product), whole map, cold
  (compile) then warm (best of ``WARM_RUNS``), twice, each in a fresh process sharing one new persistent
  compilation cache folder: the first compiles from nothing (``compile cold``), the second finds the
  compiled kernels on disk (``compile warm``). ``fast f64`` runs in float64 throughout; ``f64 by recheck``
  (what a float64 map is by default) runs the fused tests in float32 and re-decides in float64 the
  cells within float32's band of a threshold, and its verdicts are compared with ``fast f64``'s, cell
  for cell;
- ``naive JAX``: the reference predicate ``jit(vmap(maps.reference.cell_codes))``, everything per cell
  and nothing hoisted, on a random sample of cells, extrapolated, in float64 and in float32;
- ``numpy OPW IK``: scripts/_numpy_ik.py on the sample's flange poses (IK verdicts only), extrapolated;
- ``pytorch-kinematics``: batched ``PseudoInverseIK`` on a small sample (IK verdicts only), extrapolated,
with agreement of verdicts against ours. Each variant runs in its own subprocess (peak RSS = its VmHWM).
Run: ``python scripts/bench.py [--sample N] [--pk-sample N] [--only fast32,naive] [--breakdown]``
(``--breakdown``: per compiled function, seconds of tracing, lowering and XLA compilation).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
TASK = HERE / "tasks" / "l_bracket_fig1.yaml"
N = 360
VARIANTS = ("fast32", "fast64", "fast64r", "naive", "naive32", "numpy_ik", "pk_ik")
FAST = ("fast32", "fast64", "fast64r")
WARM_RUNS = 5  # warm maps per process, the best counts (the machine is shared: its noise only adds)


def machine() -> str:
    """CPU model, core count and load average."""
    model = "unknown CPU"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
            break
    load = os.getloadavg()
    return f"{model}, {os.cpu_count()} cores, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"


def peak_rss_mb() -> float:
    """VmHWM of this process, MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _setup(x64: bool):
    import jax

    jax.config.update("jax_enable_x64", x64)
    import jax.numpy as jnp

    from regrasp_jax.maps import types as mtypes
    from regrasp_jax.model import load_model
    from regrasp_jax.task import load_task

    model = load_model(load_task(TASK))
    mm = mtypes.map_model(model)
    return model, mm, mtypes.layout_of(model, jnp.float64 if x64 else jnp.float32)


def _sample_cells(mm, n: int, seed: int = 0):
    """n random cells (i, j, ϑ, φ) of the 360 x 360 map."""
    import numpy as np

    rng = np.random.default_rng(seed)
    grid = 2 * np.pi * np.arange(N) / N
    return (
        rng.integers(0, mm.n_grasp, n),
        rng.integers(0, mm.n_place, n),
        grid[rng.integers(0, N, n)],
        grid[rng.integers(0, N, n)],
    )


def _root_poses(mm, layout, cells):
    """(n, 4, 4) float64 T_root_flange of cells (numpy)."""
    import numpy as np

    from regrasp_jax.geometry.grasps import hand_frame

    i, j, th, ph = cells
    T_go = np.asarray(mm.T_object_grasp)
    out = np.empty((len(i), 4, 4))
    H = np.asarray(layout.table_point, dtype=np.float64)
    T_root_world = np.linalg.inv(np.asarray(layout.T_world_root, dtype=np.float64))
    for n in range(len(i)):
        T_of = hand_frame(np, T_go[i[n]], th[n]) @ mm.T_hand_flange
        c, s = np.cos(ph[n]), np.sin(ph[n])
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        T_wo = np.eye(4)
        T_wo[:3, :3] = Rz @ mm.R_rest[j[n]]
        T_wo[:3, 3] = H - T_wo[:3, :3] @ mm.H_object[j[n]]
        out[n] = T_root_world @ T_wo @ T_of
    return out


class _CompileLog(logging.Handler):
    """Seconds of tracing, lowering and XLA compilation (or persistent-cache loading) per jitted function."""

    PATTERN = re.compile(
        r"Finished (tracing|jaxpr to MLIR module conversion|XLA compilation of) (?:jit\()?([^ )]+)\)?"
        r"(?: for jit)? in ([0-9.e-]+) sec"
    )

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.seconds: dict[str, list[float]] = {}

    def emit(self, record: logging.LogRecord) -> None:
        m = self.PATTERN.match(record.getMessage())
        if m:
            stage = {"tracing": 0, "jaxpr to MLIR module conversion": 1}.get(m.group(1), 2)
            self.seconds.setdefault(m.group(2), [0.0, 0.0, 0.0])[stage] += float(m.group(3))

    def table(self) -> dict[str, list[float]]:
        return dict(self.seconds)


def _compile_log() -> _CompileLog:
    handler = _CompileLog()
    for name in ("jax._src.dispatch", "jax._src.interpreters.pxla", "jax._src.compiler"):
        logger = logging.getLogger(name)
        logger.addHandler(handler)
        logger.setLevel(logging.DEBUG)
        logger.propagate = False
    return handler


def run_variant(name: str, sample: int, pk_sample: int) -> dict:
    """Measure one variant in this process."""
    import numpy as np

    cells_total = None
    if name in FAST:
        from regrasp_jax.maps import grid
        from regrasp_jax.maps.driver import enable_compilation_cache

        model, mm, layout = _setup(name != "fast32")
        recheck = name != "fast64"
        # in $REGRASP_CACHE_DIR: empty (cold) or filled by the cold run (warm)
        enable_compilation_cache(Path(os.environ["REGRASP_CACHE_DIR"]) / "xla")
        log = _compile_log()
        t0 = time.perf_counter()
        grid.compute_map(mm, layout, N, N, progress=False, recheck=recheck)
        cold = time.perf_counter() - t0
        warm = []
        for _ in range(WARM_RUNS):
            t0 = time.perf_counter()
            fmap = grid.compute_map(mm, layout, N, N, progress=False, recheck=recheck)
            warm.append(time.perf_counter() - t0)
        t = min(warm)
        cells_total = fmap.rejected_by.size
        np.save(Path(os.environ["REGRASP_BENCH_OUT"]) / f"{name}_codes.npy", fmap.rejected_by)
        return {
            "cells_per_s": cells_total / t,
            "map_s": t,
            "compile_s": cold - t,
            "rss": peak_rss_mb(),
            "n": cells_total,
            "breakdown": log.table(),
        }
    model, mm, layout = _setup(name != "naive32")  # the other references run in float64
    cells_total = mm.n_grasp * mm.n_place * N * N
    cells = _sample_cells(mm, sample)
    if name in ("naive", "naive32"):
        from regrasp_jax.maps import reference as ref

        k = ref.ReferenceCells(mm, layout)
        t0 = time.perf_counter()
        k(*(x[: ref.REFERENCE_CELLS_PER_CALL] for x in cells))
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        k(*cells)
        per_cell = (time.perf_counter() - t0) / sample
        theta = 2 * np.pi * np.arange(N) / N
        t0 = time.perf_counter()
        ref.part_codes(mm, theta, layout.table_point.dtype)  # the (i, ϑ) stage, once per map
        part_s = time.perf_counter() - t0
        t = per_cell * cells_total + part_s
        return {
            "cells_per_s": cells_total / t,
            "map_s": t,
            "compile_s": compile_s,
            "rss": peak_rss_mb(),
            "n": sample,
        }
    robot = model.robot
    T = _root_poses(mm, layout, cells)
    ours = np.asarray(robot.ik(T)[1]).any(-1)
    if name == "numpy_ik":
        sys.path.insert(0, str(HERE))
        import _numpy_ik as NI

        t0 = time.perf_counter()
        v = NI.opw_valid(robot.ik_params, T[:, :3, :3], T[:, :3, 3]).any(-1)
        per_cell = (time.perf_counter() - t0) / sample
        return _extrapolated(per_cell, cells_total, sample, float((v == ours).mean()))
    import pytorch_kinematics as pk
    import torch

    sys.path.insert(0, str(HERE))
    from _pk_ik import pk_chain_and_solver

    _chain, solver = pk_chain_and_solver(robot)
    idx = np.arange(pk_sample)
    Tt = pk.Transform3d(matrix=torch.tensor(T[idx]), dtype=torch.float64)
    t0 = time.perf_counter()
    sol = solver.solve(Tt)
    per_cell = (time.perf_counter() - t0) / pk_sample
    agree = float(np.mean(np.asarray(sol.converged_any.numpy()) == np.asarray(ours)[idx]))
    return _extrapolated(per_cell, cells_total, pk_sample, agree)


def _extrapolated(per_cell: float, cells_total: int, n: int, agree: float) -> dict:
    """A sampled variant's row: its cost per cell over the whole map (no compile), verdict agreement."""
    return {
        "cells_per_s": 1 / per_cell,
        "map_s": per_cell * cells_total,
        "compile_s": 0.0,
        "rss": peak_rss_mb(),
        "n": n,
        "agree": agree,
    }


LABELS = {
    "fast32": "fast kernel, float32 (grid.compute_map)",
    "fast64": "fast kernel, float64 throughout",
    "fast64r": "fast kernel, float64 by float32 recheck",
    "naive": "naive JAX jit(vmap(cell)), float64",
    "naive32": "naive JAX jit(vmap(cell)), float32",
    "numpy_ik": "numpy OPW IK only, float64",
    "pk_ik": "pytorch-kinematics PseudoInverseIK only",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variant", help=argparse.SUPPRESS)
    ap.add_argument("--sample", type=int, default=32_768, help="cells for the naive and numpy variants")
    ap.add_argument("--pk-sample", type=int, default=200, help="cells for pytorch-kinematics")
    ap.add_argument(
        "--only", default=",".join(VARIANTS), help="comma-separated subset of " + ",".join(VARIANTS)
    )
    ap.add_argument("--breakdown", action="store_true", help="compile seconds per jitted function")
    args = ap.parse_args()
    if args.variant:
        print(json.dumps(run_variant(args.variant, args.sample, args.pk_sample)))
        return
    print(f"machine: {machine()}")
    print(f"task: {TASK.name}, all pairs, {N} x {N}; peak RSS per variant (own subprocess)")
    res = {}
    warm_cache: dict[str, dict] = {}
    out_dir = Path(tempfile.mkdtemp(prefix="regrasp-bench-out-"))  # each variant's map codes
    for v in args.only.split(","):
        cmd = [
            sys.executable,
            __file__,
            "--variant",
            v,
            "--sample",
            str(args.sample),
            "--pk-sample",
            str(args.pk_sample),
        ]
        with tempfile.TemporaryDirectory(prefix="regrasp-bench-") as cache:
            env = {
                k: x
                for k, x in os.environ.items()
                if k not in ("REGRASP_NO_CACHE", "JAX_COMPILATION_CACHE_DIR")
            }
            env["REGRASP_CACHE_DIR"] = cache  # a new, empty cache: the first run compiles everything
            env["REGRASP_BENCH_OUT"] = str(out_dir)
            runs = 2 if v in FAST else 1
            for k in range(runs):
                out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
                if out.returncode != 0:
                    print(f"{v}: failed\n{out.stderr[-2000:]}")
                    break
                r = json.loads(out.stdout.strip().splitlines()[-1])
                if k == 0:
                    res[v] = r
                else:
                    warm_cache[v] = r
    ref = res.get("fast32")
    print(
        f"\n{'variant':<42}{'cells/s':>11}{'map s':>10}{'compile s':>10}{'warm-cache':>11}{'cold/warm':>10}"
        f"{'RSS MB':>8}{'sample':>9}{'agree':>7}{'fast32 ×':>10}"
    )
    for v, r in res.items():
        ratio = f"{ref['cells_per_s'] / r['cells_per_s']:.3g}" if ref else "-"
        agree = f"{r['agree']:.1%}" if "agree" in r else ""
        w = warm_cache.get(v)
        warm = f"{w['compile_s']:.2f}" if w else ""
        cw = f"{r['compile_s'] / max(w['compile_s'], 1e-3):.3g}" if w else ""
        print(
            f"{LABELS[v]:<42}{r['cells_per_s']:>11.3g}{r['map_s']:>10.3g}{r['compile_s']:>10.2f}{warm:>11}{cw:>10}"
            f"{r['rss']:>8.0f}{r['n']:>9}{agree:>7}{ratio:>10}"
        )
    if "fast32" in res and "fast64" in res:
        print(f"float64 / float32 map time: {res['fast64']['map_s'] / res['fast32']['map_s']:.2f}")
    if "fast32" in res and "fast64r" in res:
        speed = res["fast32"]["map_s"] / res["fast64r"]["map_s"]
        print(f"float64 by recheck: {speed:.2f}x the speed of float32", end="")
        if "fast64" in res:
            import numpy as np

            a, b = (np.load(out_dir / f"{v}_codes.npy") for v in ("fast64r", "fast64"))
            print(
                f"; verdicts equal to float64 throughout in {int((a == b).sum())} of {a.size} cells", end=""
            )
        print()
    for v in ("naive", "naive32"):
        if "fast32" in res and v in res:
            print(f"fast float32 / {LABELS[v]}: {res[v]['map_s'] / res['fast32']['map_s']:.0f}x")
    print("compile s = first map - warm map in one process, from an empty persistent compilation cache;")
    print("warm-cache = the same in a second process, its kernels loaded from that cache (tracing remains).")
    print("map s of sampled variants = cost per sampled cell × all cells (naive: + its (i, ϑ) part stage);")
    print(
        "IK-only variants decide IK feasibility only (a strict subset of the predicate); agree = same verdict"
    )
    print("as our analytic IK with its FK check (regrasp_jax robot.ik) on the same flange poses.")
    if args.breakdown:
        for v, r in res.items():
            for label, run in (("cold", r), ("warm-cache", warm_cache.get(v))):
                if not run or not run.get("breakdown"):
                    continue
                print(f"\n{LABELS[v]}, {label}: seconds per jitted function (trace, lower, compile or load)")
                table = sorted(run["breakdown"].items(), key=lambda kv: -sum(kv[1]))
                for fn, (tr, lo, co) in table:
                    print(f"  {fn:<34}{tr:>7.2f}{lo:>7.2f}{co:>7.2f}")
                tot = [sum(x[k] for _, x in table) for k in range(3)]
                print(f"  {'total':<34}{tot[0]:>7.2f}{tot[1]:>7.2f}{tot[2]:>7.2f}")


if __name__ == "__main__":
    main()
