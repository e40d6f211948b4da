"""The ``regrasp`` command: demo, inspect, map, plan, show, layout.

Exit codes: 0 success (an infeasible plan is a success), 2 bad input (one line on stderr naming the
file and the problem), 1 internal error.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from regrasp_jax.errors import RegraspInputError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


def _add_task_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help="task file (.yaml or .json)")
    p.add_argument("--table-point", metavar="X,Y,Z", help="override the table point H (m)")
    p.add_argument("--resolution", metavar="NTHETA,NPHI", help="override the map resolution")
    p.add_argument("--no-cache", action="store_true", help="recompute everything (cache: $REGRASP_CACHE_DIR)")


def _load_task(args: argparse.Namespace):
    from regrasp_jax.task import load_task

    return load_task(args.task, table_point=args.table_point, resolution=args.resolution)


def _print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")


def cmd_inspect(args: argparse.Namespace) -> int:
    """``regrasp inspect TASK [--json] [--pictures DIR]``."""
    from regrasp_jax.model import load_model
    from regrasp_jax.report import inspect_report

    task = _load_task(args)
    model = load_model(task, with_robot=False, check_classes=False)
    report = inspect_report(model)
    if args.pictures:
        from regrasp_jax import viz

        out = Path(args.pictures)
        viz.save(viz.grasp_classes_figure(model.geometry, model.grasps), out / "grasps.png")
        viz.save(viz.placements_figure(model.geometry, model.placements), out / "placements.png")
    if args.json:
        _print_json(report)
    else:
        _print_inspect_text(report)
    return EXIT_OK


def _print_inspect_text(report: dict[str, Any]) -> None:
    obj = report["object"]
    print(f"object: {report['task']['object_file']}")
    print(
        f"  volume {obj['volume'] * 1e6:.2f} cm³, extents {[round(e * 1000, 1) for e in obj['extents']]} mm"
    )
    print(f"{len(report['grasps'])} grasp classes:")
    for g in report["grasps"]:
        n = [round(x, 3) for x in g["normal"]]
        print(
            f"  G{g['class']:<3} {g['kind']:<12} width {g['width'] * 1000:6.1f} mm  normal {n}"
            f"  pad area ≤ {g['contact_area'] * 1e4:.2f} cm²"
        )
    print(f"{len(report['placements'])} placement classes:")
    for p in report["placements"]:
        n = [round(x, 3) for x in p["normal"]]
        print(f"  P{p['class']:<3} normal {n}  margin {p['stability_margin'] * 1000:.1f} mm")


def cmd_map(args: argparse.Namespace) -> int:
    """``regrasp map TASK --out DIR [--json] [--pair I,J]``."""
    from regrasp_jax import viz
    from regrasp_jax.cache import atomic_save_npz
    from regrasp_jax.pipeline import map_report, prepare

    task = _load_task(args)
    out = Path(args.out).resolve()
    prep = prepare(task, use_cache=not args.no_cache, progress=not args.json, object_dir=out)
    files = {"map": str(atomic_save_npz(out / "map.npz", prep.map_arrays()))}
    fig = viz.map_table_figure(prep.fmap, prep.model.grasps, prep.model.placements)
    files["table"] = str(viz.save(fig, out / "map_table.png"))
    for pair in args.pair or []:
        i, j = _parse_pair(pair, prep.mm.n_grasp, prep.mm.n_place)
        files[f"pair_{i}_{j}"] = str(
            viz.save(viz.pair_heatmap_figure(prep.fmap, i, j), out / f"pair_G{i}_P{j}.png")
        )
    report = map_report(prep, files)
    if args.json:
        _print_json(report)
    else:
        print(
            f"map {report['n_grasp']} grasp x {report['n_place']} placement classes at "
            f"{report['n_theta']} x {report['n_phi']}: {100 * report['feasible_fraction']:.1f} % feasible "
            f"({report['seconds']:.1f} s{', from the cache' if prep.from_cache else ''})"
        )
        for name, path in files.items():
            print(f"  {name}: {path}")
    return EXIT_OK


def _parse_pair(text: str, n_grasp: int, n_place: int) -> tuple[int, int]:
    try:
        i, j = (int(x) for x in text.split(","))
    except ValueError:
        raise RegraspInputError(
            f"--pair {text!r}: expected two integers I,J", fix="e.g. --pair 3,1"
        ) from None
    if not (0 <= i < n_grasp and 0 <= j < n_place):
        raise RegraspInputError(
            f"--pair {text}: there are {n_grasp} grasp classes and {n_place} placement classes",
            fix="`regrasp inspect TASK` lists them",
        )
    return i, j


REPO = Path(__file__).resolve().parent.parent
DEMO_TASK = REPO / "scripts" / "tasks" / "l_bracket_fig1.yaml"


def cmd_demo(args: argparse.Namespace) -> int:
    """``regrasp demo [--out DIR]``: the paper's Figure 1 scene end to end."""
    from regrasp_jax import viz
    from regrasp_jax.model import load_model
    from regrasp_jax.report import inspect_report
    from regrasp_jax.task import load_task

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    print(f"regrasp demo: the L-bracket of the paper's Figure 1 ({DEMO_TASK.name}) -> {out}")
    task = load_task(DEMO_TASK)
    model = load_model(task, with_robot=True, object_dir=out)
    report = inspect_report(model)
    (out / "inspect.json").write_text(json.dumps(report, indent=2) + "\n")
    viz.save(viz.grasp_classes_figure(model.geometry, model.grasps), out / "grasps.png")
    viz.save(viz.placements_figure(model.geometry, model.placements), out / "placements.png")
    print(f"  {model.grasps.n_grasp} grasp classes, {model.placements.n_place} placements")
    for name in ("inspect.json", "grasps.png", "placements.png"):
        print(f"  wrote {out / name}")
    return EXIT_OK


COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], int], str]] = {
    "demo": (cmd_demo, "run the paper's Figure 1 scene (L-bracket, PUMA 560, parallel jaw) end to end"),
    "inspect": (cmd_inspect, "list the part's grasp and placement classes"),
    "map": (cmd_map, "compute the (theta, phi) feasibility maps of every grasp/placement pair"),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="regrasp",
        description="Minimum-regrasp planning with dense JAX feasibility maps (Tournassoud et al. 1987).",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help=COMMANDS["demo"][1])
    p.add_argument("--out", default="regrasp_demo", help="output folder (default: ./regrasp_demo)")
    p = sub.add_parser("inspect", help=COMMANDS["inspect"][1])
    _add_task_options(p)
    p.add_argument("--json", action="store_true", help="print the regrasp-inspect/1 JSON")
    p.add_argument("--pictures", metavar="DIR", help="draw the classes into DIR")
    p = sub.add_parser("map", help=COMMANDS["map"][1])
    _add_task_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for map.npz and the pictures")
    p.add_argument("--json", action="store_true", help="print the regrasp-map/1 JSON")
    p.add_argument(
        "--pair", action="append", metavar="I,J", help="also draw the large heatmap of pair (G_I, P_J)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or os.environ.get("REGRASP_DEBUG") == "1"
    if args.__dict__.get("no_cache"):
        os.environ["REGRASP_NO_CACHE"] = "1"
    handler = COMMANDS[args.command][0]
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                return handler(args)
            finally:
                _print_warnings(caught)
    except RegraspInputError as e:
        print(f"regrasp {args.command}: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("regrasp: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # an internal error: say so plainly, traceback only on request
        if debug:
            traceback.print_exc()
        print(
            f"regrasp {args.command}: internal error: {type(e).__name__}: {e} "
            "(this is a bug; rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _print_warnings(caught: list[warnings.WarningMessage]) -> None:
    """Each distinct warning once, as one line (library deprecation noise left out)."""
    seen: set[str] = set()
    for w in caught:
        text = str(w.message).strip()
        if issubclass(w.category, DeprecationWarning) or text in seen:
            continue
        seen.add(text)
        print(f"warning: {text}", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
