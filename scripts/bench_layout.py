"""Layout optimiser vs grid search: exact metric at the initial, optimised and grid-best H, evaluations.

    python scripts/bench_layout.py [TASK ...] [--resolution 36,36] [--grid 15] [--json OUT]
    python scripts/bench_layout.py --family DIR [--family DIR ...] [--params x,y,z] [--grid 6]
        [--slice 9] [--figures DIR]

Families (``--family``; ``--families``: every folder of scripts/tasks/families/): the family metric
(``regrasp_jax.layout.family.FAMILY_METRIC``, the mean over the tasks of 1/(1 + regrasps) from the
planner) at the initial layout, the optimiser's, and the best of the grid search (≤ 3 parameters) or
a Halton design of the same budget (more), with the evaluations each used and per-task regrasps;
then the exact metric and the surrogate (``family_slice``) at ``--slice`` points from the initial to
the optimised layout, printed and, with ``--figures DIR``, drawn with the best metric against
evaluations (``DIR/<family>_slice.png``, ``DIR/<family>_history.png``).

Per task, in one run: the exact one-regrasp connectivity (``regrasp_jax.layout.METRIC``) at the task's
H, at the optimiser's H, and at the best H of a grid search over the table, with the number of map
evaluations each used, and the ratios the targets are stated in (optimised ≥ initial, ≥ 95 % of the grid
best, ≤ 1/10 of its evaluations). Tasks whose cell is the same (part, robot, gripper, table, base; the
metric ignores start, goal and situations) are computed once: ``l_bracket_fig1`` shares the L-bracket
task's cell.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from regrasp_jax.layout.family import family_objective, family_report, family_slice  # noqa: E402
from regrasp_jax.layout.optimise import history_figure, layout_report, slice_figure  # noqa: E402
from regrasp_jax.model import load_model  # noqa: E402
from regrasp_jax.task import load_task  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT_TASKS = [
    "layout/l_bracket_far_corner.yaml",
    "l_bracket_grasp.yaml",
    "l_bracket_fig1.yaml",
    "t_part.yaml",
]


def _cell_key(task) -> str:
    t = task.resolved()
    return json.dumps(
        [
            task.object_source,
            task.object_scale,
            task.robot_source,
            task.gripper_source,
            t["robot_base"],
            t["table"],
        ],
        sort_keys=True,
        default=str,
    )


def bench_family(
    folder: Path, names: tuple[str, ...], res: tuple[int, int], grid: int, n_slice: int, out_dir: Path | None
) -> dict:
    """One family's report and the target ratios, printed; the initial → optimised slice (``n_slice``
    points), printed and, with ``out_dir``, drawn with the history as ``<family>_slice.png`` and
    ``<family>_history.png``."""
    paths = sorted(str(p) for p in folder.glob("*.yaml"))
    tasks = [load_task(p) for p in paths]
    t0 = time.perf_counter()
    fo = family_objective(tasks, names, res)
    rep = family_report(tasks, names, res, objective=fo, files=[Path(p).name for p in paths], grid=grid)
    seconds = time.perf_counter() - t0
    ini, opt, grd = rep["initial"], rep["optimised"], rep["grid_search"]
    ratio = opt["metric"] / grd["metric"] if grd["metric"] > 0 else float("nan")
    ev_ratio = opt["evaluations"] / grd["evaluations"]
    ok = opt["metric"] >= ini["metric"] and ratio >= 0.95 and ev_ratio <= 0.1
    print(
        f"{folder.name}: initial {ini['metric']:.4f} | optimised {opt['metric']:.4f} at "
        f"{ {k: round(v, 3) for k, v in opt['values'].items()} } ({opt['evaluations']} evals) | "
        f"{rep['baseline']} best {grd['metric']:.4f} at { {k: round(v, 3) for k, v in grd['values'].items()} } "
        f"({grd['evaluations']} evals) | optimised/baseline {ratio:.3f}, evals {ev_ratio:.3f} | "
        f"{'PASS' if ok else 'MISS'} | {seconds:.0f} s"
    )
    for row in rep["tasks"]:
        print(
            f"    {row['task']}: regrasps {row['initial']} -> {row['optimised']} (baseline {row['grid_search']})"
        )
    # after the report: the slice leaves its evaluations alone and reuses its plans at both ends
    p = fo.params
    rows = family_slice(fo, p.vector(ini["values"]), p.vector(opt["values"]), n_slice)
    taus = list(rows["surrogate"])
    heads = [f"soft tau={tau}" for tau in taus]
    print("    slice, initial (t = 0) -> optimised (t = 1):")
    print("    " + "  ".join([f"{'t':>5s}", f"{'exact':>6s}", *heads]))
    for k, t in enumerate(rows["t"]):
        soft = [f"{rows['surrogate'][tau][k]:>{len(h)}.4f}" for tau, h in zip(taus, heads, strict=True)]
        print("    " + "  ".join([f"{t:5.3f}", f"{rows['exact'][k]:6.3f}", *soft]))
    if out_dir is not None:
        import matplotlib

        matplotlib.use("Agg")  # files only, no display
        import matplotlib.pyplot as plt

        out_dir.mkdir(parents=True, exist_ok=True)
        where = f"{len(tasks)} tasks, {res[0]}x{res[1]} maps"
        fig = slice_figure(rows, f"{folder.name} ({where}): initial layout (t = 0) to optimised (t = 1)")
        fig.savefig(out_dir / f"{folder.name}_slice.png", dpi=110)
        plt.close(fig)
        fig = history_figure(rep, title=f"{folder.name} ({where}): best metric against evaluations")
        fig.savefig(out_dir / f"{folder.name}_history.png", dpi=110)
        plt.close(fig)
    return {
        "family": folder.name,
        "report": rep,
        "slice": rows,
        "ratio": ratio,
        "evaluation_ratio": ev_ratio,
        "pass": ok,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tasks", nargs="*", default=[str(HERE / "tasks" / t) for t in DEFAULT_TASKS])
    ap.add_argument("--resolution", default="36,36")
    ap.add_argument("--grid", type=int, default=15)
    ap.add_argument("--params", default="x,y")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--family", type=Path, action="append", default=[], help="a folder of task files")
    ap.add_argument("--families", action="store_true", help="every folder of scripts/tasks/families/")
    ap.add_argument("--slice", type=int, default=9, help="points of the initial → optimised slice (families)")
    ap.add_argument(
        "--figures", type=Path, default=None, help="folder for the slice and history PNGs (families)"
    )
    args = ap.parse_args()
    n_theta, n_phi = (int(v) for v in args.resolution.split(","))
    res = (n_theta, n_phi)
    names = tuple(args.params.split(","))
    families = list(args.family)
    if args.families:
        families += sorted(p for p in (HERE / "tasks" / "families").iterdir() if p.is_dir())
    if families:
        print(f"resolution {res[0]}x{res[1]}, grid {args.grid}^{len(names)}, parameters {names}")
        out = [bench_family(f, names, res, args.grid, args.slice, args.figures) for f in families]
        if args.json is not None:
            args.json.write_text(json.dumps(out, indent=1))
        return
    print(
        f"resolution {res[0]}x{res[1]}, grid {args.grid}^{len(names)}, parameters {names}, {jax.devices()[0]}"
    )
    done: dict[str, tuple[str, dict]] = {}
    rows = []
    for path in args.tasks:
        task = load_task(path)
        name = Path(path).stem
        key = _cell_key(task)
        if key in done:
            print(f"{name}: same cell as {done[key][0]} (the metric ignores start, goal and situations)")
            rep, seconds = done[key][1], 0.0
        else:
            t0 = time.perf_counter()
            rep = layout_report(task, names, res, model=load_model(task), grid=args.grid)
            seconds = time.perf_counter() - t0
            done[key] = (name, rep)
        ini, opt, grd = rep["initial"], rep["optimised"], rep["grid_search"]
        ratio = opt["metric"] / grd["metric"] if grd["metric"] > 0 else float("nan")
        ev_ratio = opt["evaluations"] / grd["evaluations"]
        ok = opt["metric"] >= ini["metric"] and ratio >= 0.95 and ev_ratio <= 0.1
        print(
            f"{name}: initial {ini['metric']:.4f} at {np.round(ini['table_point'], 3).tolist()} | "
            f"optimised {opt['metric']:.4f} at {np.round(opt['table_point'], 3).tolist()} "
            f"({opt['evaluations']} evals) | grid best {grd['metric']:.4f} at "
            f"{np.round(grd['table_point'], 3).tolist()} ({grd['evaluations']} evals) | "
            f"optimised/grid {ratio:.3f}, evals optimised/grid {ev_ratio:.3f} | "
            f"{'PASS' if ok else 'MISS'} | {seconds:.0f} s"
        )
        rows.append({"task": name, "report": rep, "ratio": ratio, "evaluation_ratio": ev_ratio, "pass": ok})
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
