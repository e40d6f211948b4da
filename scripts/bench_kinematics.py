"""Benchmark: our jitted FK / IK (JAX, CPU) against pytorch-kinematics FK and batched PseudoInverseIK.

Prints, per arm, FK poses/s at batches 1e3, 1e5, 1e6 (torch chunked by 1e5), and IK-feasibility decisions/s
(ours: analytic, all 8 branches + FK check; pk: PseudoInverseIK on a small sample, extrapolated), with the
agreement of the two feasibility verdicts; then the UR5e's IK solves/s, the UR closed form
(`kinematics.ur`) against the numeric fallback (`kinematics.numeric`) on the same chain and targets;
then whole-map cells/s of the demo scene on the PUMA 560 (OPW) and the UR5e (UR), against the UR
arm's reference predicate; then the Panda's IK solves/s and its map against the PUMA's and against its
own reference predicate. Run: ``python scripts/bench_kinematics.py [--quick] [--maps-only | --panda-only]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytorch_kinematics as pk  # noqa: E402
import torch  # noqa: E402

from regrasp_jax.kinematics import numeric  # noqa: E402
from regrasp_jax.kinematics.robot import load_robot  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pk_ik import pk_chain_and_solver  # noqa: E402


def _best_of(fn, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def bench_arm(name: str, batches: list[int], n_ik: int, n_pk: int) -> list[tuple[str, float, float]]:
    robot = load_robot(f"builtin:{name}")
    rows = []
    chain, solver = pk_chain_and_solver(robot)
    rng = np.random.default_rng(0)
    for n in batches:
        q = rng.uniform(robot.lower, robot.upper, size=(n, 6))
        qj = jax.device_put(q)
        robot.fk(qj).block_until_ready()  # compile for this shape
        t_ours = _best_of(lambda qj=qj: robot.fk(qj).block_until_ready())
        qt = torch.tensor(q)

        def run_pk(qt=qt):
            with torch.no_grad():
                for i in range(0, len(qt), 100_000):
                    chain.forward_kinematics(qt[i : i + 100_000]).get_matrix()

        if n < 1_000_000:
            run_pk()  # warm-up (allocator, first-call setup)
        t_pk = _best_of(run_pk, repeats=1 if n >= 1_000_000 else 3)
        rows.append((f"{name} fk  n={n:.0e}", n / t_ours, n / t_pk))

    # IK targets: half reachable (FK of q inside the limits), half random positions near the arm
    q = rng.uniform(robot.lower, robot.upper, size=(n_ik, 6))
    T = np.array(robot.fk(q))
    half = n_ik // 2
    c1 = float(robot.ik_params.c1)
    T[half:, :3, 3] = rng.uniform(-1.0, 1.0, size=(n_ik - half, 3)) + np.array([0.0, 0.0, c1])
    Tj = jax.device_put(T)
    robot.ik(Tj)[1].block_until_ready()
    t_ours = _best_of(lambda: robot.ik(Tj)[1].block_until_ready())
    ours = np.asarray(robot.ik(Tj)[1]).any(-1)

    idx = np.concatenate([np.arange(n_pk // 2), half + np.arange(n_pk - n_pk // 2)])
    Tt = pk.Transform3d(matrix=torch.tensor(T[idx]), dtype=torch.float64)
    t0 = time.perf_counter()
    sol = solver.solve(Tt)
    t_pk = time.perf_counter() - t0
    theirs = sol.converged_any.numpy()
    agree = float((theirs == ours[idx]).mean())
    rows.append((f"{name} ik  n={n_ik:.0e} (pk: {n_pk})", n_ik / t_ours, n_pk / t_pk))
    print(
        f"  {name}: verdicts agree on {agree:.1%} of {n_pk} targets "
        f"(ours feasible {ours[idx].mean():.1%}, pk converged {theirs.mean():.1%}; "
        f"ours feasible on the full set {ours.mean():.1%})"
    )
    return rows


def bench_ur(n_ik: int, n_numeric: int) -> tuple[str, float, float]:
    """UR5e IK solves/s (all 8 branches + FK check): analytic, and the numeric fallback on its chain."""
    robot = load_robot("builtin:ur5e")
    params, _ = numeric.FAMILY.build(robot.chain, robot.lower, robot.upper)
    fallback = dataclasses.replace(robot, ik_params=params)
    rng = np.random.default_rng(0)
    T = np.asarray(robot.fk(rng.uniform(robot.lower, robot.upper, size=(n_ik, 6))))
    rates = []
    for arm, n in ((robot, n_ik), (fallback, n_numeric)):
        Tj = jax.device_put(T[:n])
        arm.ik(Tj)[1].block_until_ready()  # compile for this shape
        rates.append(n / _best_of(lambda arm=arm, Tj=Tj: arm.ik(Tj)[1].block_until_ready()))
    va = np.asarray(robot.ik(T[:n_numeric])[1])
    vn = np.asarray(fallback.ik(T[:n_numeric])[1])
    print(
        f"  ur5e: analytic feasible on {va.any(-1).mean():.1%} of {n_numeric} reachable targets, "
        f"numeric on {vn.any(-1).mean():.1%}; valid branches per target {va.sum(-1).mean():.2f} vs "
        f"{vn.sum(-1).mean():.2f} (the numeric slots hold distinct branches)"
    )
    return (f"ur5e ik n={n_ik:.0e} (numeric: {n_numeric:.0e})", rates[0], rates[1])


MAP_TASKS = (("puma560 (OPW)", "l_bracket_fig1.yaml"), ("ur5e (UR)", "ur5e_demo.yaml"))


def bench_maps(res: int, n_reference: int, repeats: int = 5) -> None:
    """Whole-map cells/s of the demo scene (the same part, table and goal) on the PUMA 560 and the UR5e.

    The map in float64 verdicts (both arms' fused tests run in float32 and re-decide their close calls
    in float64: `maps.fused.cells`, `maps.fused.cells_ur`); both also in float64 throughout and as a
    float32 map (the planner's precision); and, as the baseline, the UR arm through the reference
    predicate cell by cell (``maps.reference.reference_map``, what its maps used before the fused kernel
    by branch) at ``n_reference``², warm.

    Every map is computed once first (compiles), then all six are timed in ``repeats`` interleaved
    rounds (the order reversed every other round), each the best of its rounds, in wall time and in
    the process's CPU time. Timing one arm's repeats after the other's (as this did before, best of
    3 of a 0.25 s map) compared maps measured up to a minute apart: on a shared machine whose load
    changes over seconds the ratio moved between 1.1x and 2.5x from run to run; interleaved, both arms
    see the same load, and the CPU time (both map threads' work) moves less than the wall time (under
    load the two threads often share one core, and the wall time then measures the scheduler).
    """
    import jax.numpy as jnp

    from regrasp_jax.maps import grid
    from regrasp_jax.maps import reference as ref
    from regrasp_jax.maps import types as mtypes
    from regrasp_jax.model import load_model
    from regrasp_jax.task import load_task

    tasks = Path(__file__).resolve().parent / "tasks"
    runs: dict[str, Any] = {}
    n_cells: dict[str, int] = {}
    ur_model = None
    for label, file in MAP_TASKS:
        model = load_model(load_task(tasks / file))
        mm = mtypes.map_model(model)
        variants = [("", True, jnp.float64), (" float64 throughout", False, jnp.float64)]
        variants.append((" float32 map", True, jnp.float32))
        for suffix, recheck, dtype in variants:
            layout = mtypes.layout_of(model, dtype)

            def run(mm=mm, layout=layout, recheck=recheck):
                return grid.compute_map(mm, layout, res, res, progress=False, recheck=recheck)

            t0 = time.perf_counter()
            n_cells[label + suffix] = run().rejected_by.size
            print(f"  first map {label + suffix}: {time.perf_counter() - t0:.1f} s", flush=True)
            runs[label + suffix] = run
        if not model.robot.is_opw:
            ur_model = (mm, mtypes.layout_of(model, jnp.float64))
    wall = dict.fromkeys(runs, float("inf"))
    cpu = dict.fromkeys(runs, float("inf"))
    for r in range(repeats):
        for name in list(runs)[:: 1 if r % 2 == 0 else -1]:
            c0, t0 = time.process_time(), time.perf_counter()
            runs[name]()
            wall[name] = min(wall[name], time.perf_counter() - t0)
            cpu[name] = min(cpu[name], time.process_time() - c0)
    print(
        f"\nwhole map, {res}x{res}, warm, best of {repeats} interleaved rounds "
        f"(cells/s over every (class, placement, theta, phi)):"
    )
    rates = {k: n_cells[k] / t for k, t in wall.items()}
    for k in runs:
        print(f"  {k:<36}{wall[k]:>8.3f} s {rates[k]:>12.3g} cells/s  (cpu {cpu[k]:.3f} s)")
    assert ur_model is not None
    mm, layout = ur_model
    ref.reference_map(mm, layout, n_reference, n_reference)
    t0 = time.perf_counter()
    codes, _ = ref.reference_map(mm, layout, n_reference, n_reference)
    r = codes.size / (time.perf_counter() - t0)
    print(
        f"  {'ur5e (UR) reference (baseline)':<36}{'':>10} {r:>12.3g} cells/s at {n_reference}x{n_reference}"
    )

    def ratio(suffix: str, t: dict[str, float]) -> float:
        return (
            t["ur5e (UR)" + suffix]
            / n_cells["ur5e (UR)" + suffix]
            * n_cells["puma560 (OPW)" + suffix]
            / t["puma560 (OPW)" + suffix]
        )

    print(
        f"  UR map / OPW map time per cell: {ratio('', wall):.2f}x (goal <= 1.5x; cpu {ratio('', cpu):.2f}x); "
        f"float64 throughout {ratio(' float64 throughout', wall):.2f}x; "
        f"float32 maps {ratio(' float32 map', wall):.2f}x; UR fused / UR reference: {rates['ur5e (UR)'] / r:.0f}x"
    )


PANDA_TASKS = (("puma560 (OPW)", "l_bracket_fig1.yaml"), ("panda", "panda_demo.yaml"))


def bench_panda(puma_res: int, panda_res: int, reference_res: int, n_ik: int) -> None:
    """The Panda's IK solves/s (`robot.ik`, all K = 8 n_r candidates of a pose) and its whole map against
    the PUMA 560's, in one run, per cell.

    The map of the demo scene (the paper's Figure 1 scene for each arm) as ``bench_maps`` times it:
    float64 verdicts, the fused tests in float32 with their close calls re-decided in float64, warm,
    best of 3; each arm at a size whose map takes well above timer and dispatch noise (the PUMA's
    36 x 36 map is ~15 ms, and ~5x slower per cell than its 360 x 360 one): the PUMA at ``puma_res``²,
    the Panda at ``panda_res``². As the baseline, the Panda through the reference predicate cell by
    cell (the driver's "reference" per-cell stage, float64, what its maps used before
    `maps.fused.cells_panda`) at ``reference_res``², warm, once.
    """
    import jax.numpy as jnp

    from regrasp_jax.maps import driver, grid
    from regrasp_jax.maps import types as mtypes
    from regrasp_jax.model import load_model
    from regrasp_jax.task import load_task

    robot = load_robot("builtin:panda")
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, size=(n_ik, 7))
    T = jnp.asarray(np.asarray(robot.fk(jnp.asarray(q))))
    solve = jax.jit(lambda T: robot.ik(T)[1])
    jax.block_until_ready(solve(T))
    t = _best_of(lambda: jax.block_until_ready(solve(T)))
    k = robot.ik_candidates
    print(
        f"\npanda ik (robot.ik, {k} candidates per pose, float64): {n_ik / t:.3g} poses/s, {k * n_ik / t:.3g} candidates/s"
    )
    tasks = Path(__file__).resolve().parent / "tasks"
    print(
        f"\nwhole map, warm, best of 3 (cells/s over every (class, placement, theta, phi)); the PUMA at "
        f"{puma_res}x{puma_res}, the Panda at {panda_res}x{panda_res} (sizes whose maps take well above "
        f"noise; compared per cell), the reference at {reference_res}x{reference_res}, once:"
    )
    rates: dict[str, float] = {}
    runs = [
        ("puma560 (OPW)", PANDA_TASKS[0][1], puma_res, None),
        ("panda", PANDA_TASKS[1][1], panda_res, None),
    ]
    runs.append(("panda reference (baseline)", PANDA_TASKS[1][1], reference_res, "reference"))
    for name, file, res, kind in runs:
        model = load_model(load_task(tasks / file))
        mm = mtypes.map_model(model)
        layout = mtypes.layout_of(model, jnp.float64)
        own = driver.cells_kind, driver.fast_precision
        if kind is not None:  # the per-cell reference stage, as before the fused kernel
            driver.cells_kind = lambda m: "reference"  # type: ignore[assignment]
            driver.fast_precision = lambda m, d: jnp.dtype(d)  # type: ignore[assignment]

        def run(mm=mm, layout=layout, res=res):
            return grid.compute_map(mm, layout, res, res, progress=False)

        try:
            t0 = time.perf_counter()
            fmap = run()
            first = time.perf_counter() - t0
            t = _best_of(run, repeats=1 if kind is not None else 3)
        finally:
            driver.cells_kind, driver.fast_precision = own
        rates[name] = fmap.rejected_by.size / t
        print(
            f"  {name:<28}{res:>4}x{res:<4}{t:>8.3f} s {rates[name]:>12.3g} cells/s  (first map {first:.1f} s)"
        )
    opw, fast, slow = rates["puma560 (OPW)"], rates["panda"], rates["panda reference (baseline)"]
    print(
        f"  Panda map / PUMA map time per cell: {opw / fast:.1f}x (goal <= 24x); "
        f"before (the reference per cell): {opw / slow:.1f}x; fused / reference: {fast / slow:.1f}x"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small batches (smoke test)")
    ap.add_argument("--maps-only", action="store_true", help="only the whole-map comparison")
    ap.add_argument(
        "--panda-only", action="store_true", help="only the Panda's IK and map against the PUMA's"
    )
    args = ap.parse_args()
    if args.panda_only:
        bench_panda(*((72, 24, 12, 2_000) if args.quick else (360, 72, 36, 10_000)))
        return
    if args.maps_only:
        bench_maps(72 if args.quick else 360, 12 if args.quick else 24)
        return
    batches = [1_000, 10_000] if args.quick else [1_000, 100_000, 1_000_000]
    n_ik, n_pk = (2_000, 50) if args.quick else (100_000, 100)
    print(f"device: {jax.devices()[0].platform}, torch threads {torch.get_num_threads()}, float64")
    rows = []
    for name in ("puma560", "irb120"):
        rows += bench_arm(name, batches, n_ik, n_pk)
    print(f"\n{'case':<34}{'ours /s':>14}{'pk /s':>14}{'ratio':>10}")
    for case, ours, theirs in rows:
        print(f"{case:<34}{ours:>14.3g}{theirs:>14.3g}{ours / theirs:>9.0f}x")
    case, analytic, fallback = bench_ur(n_ik, 2_000 if args.quick else 10_000)
    print(f"\n{'case':<34}{'UR analytic /s':>14}{'numeric /s':>14}{'ratio':>10}")
    print(f"{case:<34}{analytic:>14.3g}{fallback:>14.3g}{analytic / fallback:>9.0f}x")
    bench_maps(72 if args.quick else 360, 12 if args.quick else 24)
    bench_panda(*((72, 24, 12, 2_000) if args.quick else (360, 72, 36, 10_000)))


if __name__ == "__main__":
    main()
