"""The ``regrasp`` command: demo, inspect, map, plan, show, layout, explore, sweep (docs/cli.md).

Exit codes: 0 success (an infeasible plan is a success), 2 bad input (one line on stderr naming the
file and the problem), 1 internal error, 130 interrupted, 141 stdout closed by its reader. The command
line owns what a library must not touch: the environment (``REGRASP_CACHE_DIR``, ``REGRASP_NO_CACHE``, ``REGRASP_DEBUG``), JAX's
persistent compilation cache, matplotlib's backend, and which files are written. ``--help`` and
``--version`` import no JAX.
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import errno
import io
import json
import logging
import math
import os
import signal
import sys
import tempfile
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from regrasp_jax.apps.serve import IDLE_TIMEOUT_MIN, SERVED
from regrasp_jax.apps.serve import forward as forward_to_server
from regrasp_jax.errors import RegraspInputError, require_file

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a Unix tool whose reader went away
REINTERRUPT_S = 0.01  # an interrupt lost in a garbage-collector callback is raised again this much later


def default_cache_dir() -> Path:
    """The cache folder: ``$REGRASP_CACHE_DIR``, else ``~/.cache/regrasp_jax``."""
    root = os.environ.get("REGRASP_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "regrasp_jax"


def cache_wanted(no_cache: bool = False) -> bool:
    """Whether caches are used: not with ``--no-cache`` nor ``REGRASP_NO_CACHE=1``."""
    return not no_cache and os.environ.get("REGRASP_NO_CACHE") != "1"


def start_compilation_cache(no_cache: bool = False) -> Path | None:
    """Keep JAX's compiled programs in ``default_cache_dir()/xla`` (off without caches); the folder."""
    from regrasp_jax.maps.driver import enable_compilation_cache

    return enable_compilation_cache(default_cache_dir() / "xla" if cache_wanted(no_cache) else None)


def writable_cache_dir() -> Path | None:
    """``default_cache_dir()`` when it can be written (its ``maps`` and ``xla`` folders take a file), else None.

    A cache folder that cannot be written (read-only, full of files it may not touch, under a path that
    is a file) gets one ``warning:`` line on stderr naming it, and the run goes on without caches: a
    cache saves time, it is never a reason to fail.
    """
    folder = default_cache_dir()
    try:
        for sub in ("maps", "xla"):
            (folder / sub).mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder / sub):
                pass
    except OSError as error:
        reason = (error.strerror or str(error)).lower()
        print(
            f"warning: the cache folder {folder} cannot be written ({reason}); running without the cache",
            file=sys.stderr,
        )
        return None
    return folder


def _cache_args(args: argparse.Namespace) -> dict[str, Any]:
    """``cache_dir`` / ``use_cache`` for the library, from the command's options and the environment.

    ``cache_dir`` is the folder `main` found writable (None: none is), else ``default_cache_dir()``.
    """
    return {
        "cache_dir": vars(args).get("usable_cache_dir", default_cache_dir()),
        "use_cache": cache_wanted(bool(getattr(args, "no_cache", False))),
    }


def _save_table(fmap: Any, model: Any, path: Path) -> str:
    """Write the grasp-placement table picture of a map (`apps.map_picture`: no matplotlib), atomically."""
    from regrasp_jax.apps.map_picture import map_table_image, png
    from regrasp_jax.files import atomic_write_bytes

    return str(atomic_write_bytes(path, png(map_table_image(fmap, model.grasps, model.placements))))


def _viz() -> Any:
    """The pictures module, drawing off-screen."""
    import matplotlib

    matplotlib.use("Agg")
    from regrasp_jax.apps import viz

    return viz


def _add_task_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help="task file (.yaml or .json)")
    p.add_argument("--table-point", metavar="X,Y,Z", help="override the table point H (m)")
    p.add_argument("--resolution", metavar="NTHETA,NPHI", help="override the map resolution")
    p.add_argument("--no-cache", action="store_true", help="recompute everything (cache: $REGRASP_CACHE_DIR)")
    p.add_argument(
        "--strict-mesh",
        action="store_true",
        default=None,
        help="refuse any mesh defect instead of repairing it (task file: strict_mesh: true)",
    )
    p.add_argument(
        "--body",
        choices=("one", "largest"),
        help="a mesh file of several bodies: refuse it (one) or keep the largest (task file: body)",
    )
    p.add_argument(
        "--package-path",
        action="append",
        metavar="DIR",
        help="a folder holding the URDF's ROS packages, for package:// meshes (repeatable; task: package_path)",
    )
    p.add_argument(
        "--no-arm-collision",
        action="store_const",
        const=False,
        dest="arm_collision",
        help="check the arm's links against nothing (outputs are marked so; task file: arm_collision: false)",
    )


def _mesh_options(args: argparse.Namespace) -> dict[str, Any]:
    """``--strict-mesh``, ``--body``, ``--package-path`` and ``--no-arm-collision`` as ``load_task``
    overrides (None: the task file's value)."""
    return {
        "strict_mesh": args.strict_mesh,
        "body": args.body,
        "package_paths": args.package_path,
        "arm_collision": args.arm_collision,
    }


def _load_task(args: argparse.Namespace):
    from regrasp_jax.task import load_task

    task = load_task(
        args.task, table_point=args.table_point, resolution=args.resolution, **_mesh_options(args)
    )
    if not task.arm_collision:
        print(
            "note: the arm's links are checked against nothing (arm_collision: false); outputs say so",
            file=sys.stderr,
        )
    return task


def _print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, indent=2) + "\n")


def cmd_inspect(args: argparse.Namespace) -> int:
    """``regrasp inspect TASK [--json] [--pictures DIR]``."""
    from regrasp_jax.apps.report import inspect_report
    from regrasp_jax.model import load_model

    task = _load_task(args)
    model = load_model(task, with_robot=False, check_classes=False)
    report = inspect_report(model)
    if args.pictures:
        viz = _viz()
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
    """``regrasp map TASK --out DIR [--json] [--pair I,J] [--no-pictures]``."""
    from regrasp_jax.files import atomic_save_npz
    from regrasp_jax.model import write_part_file
    from regrasp_jax.planning.pipeline import map_report, prepare

    if args.no_pictures and args.pair:
        raise RegraspInputError("--pair draws a heatmap, --no-pictures draws nothing", fix="give one of them")
    task = _load_task(args)
    out = Path(args.out).resolve()
    prep = prepare(task, progress=not args.json, object_dir=out, **_cache_args(args))
    pairs = [_parse_pair(pair, prep.mm.n_grasp, prep.mm.n_place) for pair in args.pair or []]
    write_part_file(prep.model)  # everything is computed and checked: the outputs follow
    files = {"map": str(atomic_save_npz(out / "map.npz", prep.map_arrays()))}
    if not args.no_pictures:
        files["table"] = _save_table(prep.fmap, prep.model, out / "map_table.png")
    for i, j in pairs:
        viz = _viz()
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


def cmd_layout(args: argparse.Namespace) -> int:
    """``regrasp layout TASK [TASK ...] [--json] [--pictures DIR] [--parameters x,y,z] [--grid N]``."""
    from regrasp_jax.layout.optimise import PARAMETER_NAMES, layout_figures, layout_report
    from regrasp_jax.task import load_task

    paths = [args.task, *args.more_tasks]
    tasks = [load_task(p, table_point=args.table_point, **_mesh_options(args)) for p in paths]
    task = tasks[0]
    resolution = (36, 36)  # coarse maps by default: the optimiser evaluates many of them
    if args.resolution:
        coarse = task.with_overrides(resolution=args.resolution)
        resolution = (coarse.n_theta, coarse.n_phi)
    text = args.params if args.params is not None else ("x,y" if len(tasks) == 1 else "x,y,z")
    params = tuple(p.strip() for p in text.split(",") if p.strip())
    if not params or not set(params) <= set(PARAMETER_NAMES) or len(set(params)) != len(params):
        raise RegraspInputError(
            f"--parameters {text!r}: choose distinct names from {list(PARAMETER_NAMES)}",
            fix="e.g. --parameters x,y,z,table_yaw",
        )
    if {"yaw", "base_yaw"} <= set(params):
        raise RegraspInputError("--parameters: yaw is another name of base_yaw; give one of them")
    if len(tasks) > 1:
        return _layout_family(args, tasks, paths, params, resolution)
    report = layout_report(task, params, resolution, grid=args.grid)
    if args.pictures:
        from regrasp_jax.maps import grid
        from regrasp_jax.maps import types as mtypes
        from regrasp_jax.model import load_model

        viz = _viz()

        out = Path(args.pictures).resolve()
        files = {
            name: str(viz.save(fig, out / f"layout_{name}.png"))
            for name, fig in layout_figures(report).items()
        }
        for label in ("initial", "optimised"):
            moved = task.with_overrides(table_point=report[label]["table_point"])
            mm = mtypes.map_model(load_model(moved, object_dir=out))
            fmap = grid.compute_map(mm, mtypes.layout_of(mm.model), *resolution, progress=False)
            files[f"table_{label}"] = _save_table(fmap, mm.model, out / f"layout_table_{label}.png")
        report["files"] = files
    public = {k: v for k, v in report.items() if k not in ("grid", "path", "resolution")}
    if args.json:
        _print_json({**public, "resolution": report["resolution"]})
    else:
        print(f"metric: {report['metric']}")
        for label in ("initial", "optimised", "grid_search"):
            entry = report.get(label)
            if entry:
                evals = f", {entry['evaluations']} map evaluations" if entry.get("evaluations") else ""
                point = [round(v, 3) for v in entry["table_point"]]
                print(f"  {label:10s} H = {point}: metric {entry['metric']:.3f}{evals}")
        for name, path in report.get("files", {}).items():
            print(f"  {name}: {path}")
    return EXIT_OK


def _layout_family(
    args: argparse.Namespace,
    tasks: list,
    paths: list[str],
    params: tuple[str, ...],
    resolution: tuple[int, int],
) -> int:
    """``regrasp layout A B ...``: the family's regrasp score (``layout.family``), per-task regrasps."""
    from regrasp_jax.layout.family import check_family, family_objective, family_report, family_slice
    from regrasp_jax.layout.optimise import layout_figures, slice_figure

    check_family(tasks)  # before any model is loaded: a wrong file fails in a second
    fo = family_objective(tasks, params, resolution)
    report = family_report(
        tasks,
        params,
        resolution,
        files=paths,
        grid=args.grid,
        n_starts=args.starts,
        steps=args.steps,
        objective=fo,
    )
    if args.pictures:
        viz = _viz()
        out = Path(args.pictures).resolve()
        figs = layout_figures(report)
        # after the report, so its evaluations are untouched; its two ends are plans already made
        rows = family_slice(
            fo, fo.params.vector(report["initial"]["values"]), fo.params.vector(report["optimised"]["values"])
        )
        figs["slice"] = slice_figure(
            rows,
            f"{len(tasks)} tasks: initial (t = 0) to optimised layout (t = 1), "
            f"{resolution[0]}×{resolution[1]} maps",
        )
        report["files"] = {name: str(viz.save(fig, out / f"layout_{name}.png")) for name, fig in figs.items()}
    public = {k: v for k, v in report.items() if k not in ("grid", "path", "resolution")}
    if args.json:
        _print_json({**public, "resolution": report["resolution"]})
    else:
        print(f"metric: {report['metric']}")
        for label in ("initial", "optimised", "grid_search"):
            entry = report.get(label)
            if entry:
                evals = f", {entry['evaluations']} evaluations" if entry.get("evaluations") else ""
                print(f"  {label:10s} {entry['values']}: metric {entry['metric']:.3f}{evals}")
        for row in report["tasks"]:
            print(
                f"  {row['task']}: regrasps {row['initial']} -> {row['optimised']} (grid {row['grid_search']})"
            )
        for name, path in report.get("files", {}).items():
            print(f"  {name}: {path}")
    return EXIT_OK


def _demo_task() -> Path:
    from regrasp_jax.resources import demo_task

    return demo_task()


def _draw_plan(plan, model, out: Path) -> dict[str, str]:
    """The plan's pictures: one page with every step, and one picture per put-down."""
    viz = _viz()

    data = plan.to_json()
    files = {"overview": str(viz.save(viz.plan_overview_figure(data, model), out / "plan_overview.png"))}
    for s in range(len(plan.placements)):
        files[f"step_{s}"] = str(viz.save(viz.plan_step_figure(data, model, s), out / f"plan_step_{s}.png"))
    return files


def _animate(plan, model, out: Path) -> dict[str, str]:
    """The plan/2's animation (GIF) and its first frame with motion (PNG); a plan/1 has none."""
    if plan.motions is None:
        raise RegraspInputError(
            "--animate needs a plan with motions (regrasp-plan/2)",
            fix="write one with `regrasp plan TASK --motions`",
        )
    _viz()  # off-screen drawing
    from regrasp_jax.apps.animate import write_animation

    gif, frame = write_animation(plan.to_json(), model, out / "plan_animation.gif")
    return {"animation": str(gif), "animation_frame": str(frame)}


def _print_plan(plan, checks, files: dict[str, str]) -> None:
    if plan.status != "solved":
        print(f"infeasible: {plan.diagnosis}")
    else:
        print(f"solved with {plan.regrasps} regrasp(s); every step verified ({len(checks)} checks)")
        for s, g in enumerate(plan.grasps):
            print(
                f"  grasp {s}: G{g.cls} ({g.kind}, {g.width * 1000:.1f} mm) at ϑ = {math.degrees(g.theta):.1f}°"
            )
            if s < len(plan.placements):
                p = plan.placements[s]
                print(f"  put down in P{p.cls} at φ = {math.degrees(p.phi):.1f}°, pick up again")
    for name, path in files.items():
        print(f"  {name}: {path}")


def _plan_and_write(
    task,
    out_json: Path | None,
    pictures: Path | None,
    *,
    cache: dict[str, Any],
    progress: bool,
    object_dir: Path | None,
    motions: bool = False,
    alternatives: int = 2,
):
    from regrasp_jax.files import atomic_write_text
    from regrasp_jax.model import write_part_file
    from regrasp_jax.planning.pipeline import solve

    checker: list[Any] = []
    if motions:
        from regrasp_jax.motion.build import compile_checker_ahead, solve_motions

        def ahead(model: Any) -> None:
            checker.append(compile_checker_ahead(model))  # compiled while the map is computed

    solution = solve(
        task, progress=progress, object_dir=object_dir, ahead=ahead if motions else None, **cache
    )
    prep, plan, checks = solution.prepared, solution.plan, solution.checks
    motion_note = ""
    if motions and plan.status == "solved":
        # a plan/2 comes back only verified; otherwise the plan/1 with the blocked segment in its diagnosis
        plan, checks, motion_note = solve_motions(
            solution, alternatives=alternatives, progress=progress, checker=checker[0].result()
        )
    write_part_file(prep.model)  # the plan is verified: its part's STL, then the outputs
    files: dict[str, str] = {}
    if out_json is not None:
        atomic_write_text(out_json, plan.dumps())  # verified inside solve(): nothing unverified is written
        files["plan"] = str(out_json)
    if pictures is not None and plan.status == "solved":
        files.update(_draw_plan(plan, prep.model, pictures))
    if motion_note:
        files["motions"] = motion_note
    return prep, plan, checks, files


def cmd_plan(args: argparse.Namespace) -> int:
    """``regrasp plan TASK [--out plan.json] [--pictures DIR] [--json]``."""
    task = _load_task(args)
    out = Path(args.out).resolve() if args.out else None
    pictures = Path(args.pictures).resolve() if args.pictures else None
    object_dir = (out.parent if out else pictures) if (out or pictures) else None
    _prep, plan, checks, files = _plan_and_write(
        task,
        out,
        pictures,
        cache=_cache_args(args),
        progress=not args.json,
        object_dir=object_dir,
        motions=args.motions,
        alternatives=args.alternatives,
    )
    if args.json:
        _print_json(plan.to_json())
    else:
        _print_plan(plan, checks, files)
    return EXIT_OK


def cmd_show(args: argparse.Namespace) -> int:
    """``regrasp show plan.json [--pictures DIR]``: the pictures of a written plan."""
    from regrasp_jax.model import load_model
    from regrasp_jax.planning.plan import Plan
    from regrasp_jax.task import task_from_resolved

    path = require_file(Path(args.plan), "plan file", "write one with `regrasp plan TASK --out plan.json`")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RegraspInputError(f"not valid JSON: {e}", file=path) from None
    try:
        plan = Plan.from_json(data)
    except RegraspInputError as e:
        raise RegraspInputError(e.problem, file=path, fix=e.fix) from None
    except (KeyError, TypeError, ValueError) as e:
        raise RegraspInputError(
            f"not a complete regrasp-plan/1, /2, /3 or /4 object ({e})", file=path
        ) from None
    if plan.status != "solved":
        print(f"infeasible plan: {plan.diagnosis}")
        return EXIT_OK
    task = task_from_resolved(plan.task, file=path)
    cache = _cache_args(args)
    model = load_model(task, cache_dir=cache["cache_dir"] if cache["use_cache"] else None)
    out = Path(args.pictures).resolve() if args.pictures else path.resolve().parent
    files = _draw_plan(plan, model, out)
    if args.animate:
        files.update(_animate(plan, model, out))
    for name, p in files.items():
        print(f"{name}: {p}")
    return EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    """``regrasp demo [--out DIR]``: the paper's Figure 1 scene end to end (map, plan, pictures)."""
    import time

    from regrasp_jax.apps.report import inspect_report
    from regrasp_jax.files import atomic_save_npz, atomic_write_text
    from regrasp_jax.task import load_task

    viz = _viz()
    t0 = time.perf_counter()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"regrasp demo: the L-bracket of the paper's Figure 1 ({_demo_task().name}), PUMA 560, parallel jaw -> {out}"
    )
    task = load_task(_demo_task())
    if args.resolution:
        task = task.with_overrides(resolution=args.resolution)
    prep, plan, checks, files = _plan_and_write(
        task,
        out / "plan.json",
        out,
        cache=_cache_args(args),
        progress=True,
        object_dir=out,
        motions=True,
        alternatives=1,  # the demo's wall time: the first plan's motions only
    )
    model = prep.model
    if plan.motions is not None:
        files.update(_animate(plan, model, out))
    atomic_write_text(out / "inspect.json", json.dumps(inspect_report(model), indent=2) + "\n")
    files["inspect"] = str(out / "inspect.json")
    files["grasps"] = str(
        viz.save(viz.grasp_classes_figure(model.geometry, model.grasps), out / "grasps.png")
    )
    files["placements"] = str(
        viz.save(viz.placements_figure(model.geometry, model.placements), out / "placements.png")
    )
    files["map"] = str(atomic_save_npz(out / "map.npz", prep.map_arrays()))
    files["map_table"] = _save_table(prep.fmap, model, out / "map_table.png")
    print(
        f"  {model.grasps.n_grasp} grasp classes, {model.placements.n_place} placements, map "
        f"{task.n_theta} x {task.n_phi}: {100 * prep.fmap.grid.mean():.1f} % feasible"
    )
    _print_plan(plan, checks, files)
    print(f"  done in {time.perf_counter() - t0:.0f} s")
    return EXIT_OK


def cmd_explore(args: argparse.Namespace) -> int:
    """``regrasp explore TASK [--host 127.0.0.1] [--port 8080] [--plan PLAN.json]``: the live page, until Ctrl-C."""
    import time

    from regrasp_jax.apps.explore import Explorer

    task = _load_task(args)
    cache = _cache_args(args)
    plan_data = None
    if args.plan:
        path = require_file(
            Path(args.plan), "plan file", "write one with `regrasp plan TASK --out plan.json`"
        )
        try:
            plan_data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise RegraspInputError(f"not valid JSON: {e}", file=path) from None
    explorer = Explorer(task, host=args.host, port=args.port, progress=True, **cache)
    try:
        if plan_data is not None:
            explorer.load_plan(plan_data)  # played back until H moves (then the new plan is)
        print(f"regrasp explore: {explorer.url} (Ctrl-C to stop)", flush=True)
        if args.host in ("127.0.0.1", "localhost", "::1"):
            print(f"  {explorer.tunnel_hint()}", flush=True)
        else:
            print(
                f"  listening on {args.host}: anyone who can reach this machine can open the page", flush=True
            )
        while True:
            time.sleep(3600)
    finally:
        explorer.stop()


def cmd_sweep(args: argparse.Namespace) -> int:
    """``regrasp sweep CATALOGUE --out DIR [--workers N | --scheduler ADDRESS]`` (`apps.sweep`)."""
    from regrasp_jax.apps.sweep import sweep_command

    return sweep_command(args, **_cache_args(args))


def cmd_serve(args: argparse.Namespace) -> int:
    from regrasp_jax.apps import serve

    def run(argv: list[str]) -> int:
        return main(argv, forward=False)

    return serve.serve(default_cache_dir(), run, idle_timeout_min=args.idle_timeout)


COMMANDS: dict[str, tuple[Callable[[argparse.Namespace], int], str]] = {
    "demo": (cmd_demo, "run the paper's Figure 1 scene (L-bracket, PUMA 560, parallel jaw) end to end"),
    "inspect": (cmd_inspect, "list the part's grasp and placement classes"),
    "plan": (cmd_plan, "find the fewest regrasps from the start grasp to the goal grasp, verified"),
    "show": (cmd_show, "draw the steps of a written plan"),
    "layout": (
        cmd_layout,
        "optimise the cell layout (one task or a family) by gradients on smooth maps, against a grid search",
    ),
    "map": (cmd_map, "compute the (theta, phi) feasibility maps of every grasp/placement pair"),
    "explore": (cmd_explore, "serve the cell, its maps and its plan live in the browser (viser)"),
    "sweep": (cmd_sweep, "every part of a catalogue at every layout, on dask.distributed (results.parquet)"),
    "serve": (
        cmd_serve,
        "keep one process running: later commands (demo, inspect, map, plan, show, layout) run in it, warm",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="regrasp",
        description="Minimum-regrasp planning with dense JAX feasibility maps (Tournassoud et al. 1987).",
    )
    parser.add_argument("--version", action="version", version=f"regrasp_jax {_version()}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help=COMMANDS["demo"][1])
    p.add_argument("--out", default="regrasp_demo", help="output folder (default: ./regrasp_demo)")
    p.add_argument("--resolution", metavar="NTHETA,NPHI", help="override the demo's map resolution")
    p.add_argument("--no-cache", action="store_true", help="recompute everything (cache: $REGRASP_CACHE_DIR)")
    # (command, --out help and whether it is required, --json help, --pictures help); None: no such option
    outputs = {
        "inspect": (None, "print the regrasp-inspect/1 JSON", "draw the classes into DIR"),
        "map": (("DIR", "folder for map.npz and the pictures", True), "print the regrasp-map/1 JSON", None),
        "plan": (
            ("PLAN.json", "write the regrasp-plan/1 JSON here", False),
            "print the plan JSON",
            "draw every step into DIR",
        ),
        "layout": (
            None,
            "print the regrasp-layout/1 JSON",
            "draw the metric over the table and the maps before/after",
        ),
    }
    for name, (out, json_help, pictures_help) in outputs.items():
        p = sub.add_parser(name, help=COMMANDS[name][1])
        _add_task_options(p)
        if out is not None:
            p.add_argument("--out", metavar=out[0], help=out[1], required=out[2])
        p.add_argument("--json", action="store_true", help=json_help)
        if pictures_help is not None:
            p.add_argument("--pictures", metavar="DIR", help=pictures_help)
        if name == "plan":
            p.add_argument(
                "--motions",
                action="store_true",
                help="also plan the arm's motions (OMPL, toppra) and write a verified regrasp-plan/2",
            )
            p.add_argument(
                "--alternatives",
                type=int,
                default=2,
                metavar="N",
                help="with --motions: time up to N plans with the fewest regrasps, keep the fastest (default 2)",
            )
        if name == "map":
            p.add_argument(
                "--pair", action="append", metavar="I,J", help="also draw the heatmap of pair (G_I, P_J)"
            )
            p.add_argument(
                "--no-pictures",
                action="store_true",
                help="write map.npz only (no map_table.png)",
            )
        if name == "layout":
            p.add_argument(
                "more_tasks",
                nargs="*",
                metavar="TASK",
                help="more task files of the same robot, gripper and cell: a product family, optimised together",
            )
            p.add_argument(
                "--parameters",
                "--params",
                dest="params",
                default=None,
                help="what may move: x, y, z (H and the table height), table_yaw, base_x, base_y, base_yaw "
                "(yaw: the same as base_yaw); default x,y for one task, x,y,z for a family",
            )
            p.add_argument(
                "--grid", type=int, default=15, help="grid-search samples per parameter (baseline)"
            )
            p.add_argument("--starts", type=int, default=3, help="optimiser starts (a family's run)")
            p.add_argument("--steps", type=int, default=5, help="gradient steps per start (a family's run)")
    p = sub.add_parser("explore", help=COMMANDS["explore"][1])
    _add_task_options(p)
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)"
    )
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if taken)")
    p.add_argument("--plan", metavar="PLAN.json", help="play back this plan (e.g. one with motions) instead")
    p = sub.add_parser("show", help=COMMANDS["show"][1])
    p.add_argument("plan", help="a plan written by `regrasp plan --out`")
    p.add_argument("--pictures", metavar="DIR", help="folder for the pictures (default: beside the plan)")
    p.add_argument("--out", dest="pictures", help=argparse.SUPPRESS)  # its name before --pictures
    p.add_argument(
        "--animate", action="store_true", help="write plan_animation.gif of a regrasp-plan/2's motions"
    )
    p = sub.add_parser("sweep", help=COMMANDS["sweep"][1])
    p.add_argument("catalogue", help="catalogue file (.yaml): the cell, the layouts and the parts")
    p.add_argument(
        "--out", metavar="DIR", required=True, help="folder for results.parquet, rows/ and the pictures"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local cluster of N worker processes (default: the cores, at most 4)",
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing dask scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--no-pictures", action="store_true", help="write results.parquet only (no sweep_*.png)")
    p.add_argument("--no-cache", action="store_true", help="recompute everything (cache: $REGRASP_CACHE_DIR)")
    p = sub.add_parser("serve", help=COMMANDS["serve"][1])
    p.add_argument(
        "--idle-timeout",
        type=float,
        default=IDLE_TIMEOUT_MIN,
        metavar="MIN",
        help=f"stop after MIN minutes without a command (default {IDLE_TIMEOUT_MIN:g}; 0: never)",
    )
    for sp in sub.choices.values():  # --debug anywhere on the line
        sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("regrasp_jax")
    except PackageNotFoundError:  # a source tree that is not installed
        return "unknown"


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that it takes the Ctrl-C path (exit 130, nothing half-written)."""


def _raise_terminated(signum: int, frame: Any) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM during the clean-up ends the process
    raise Terminated()


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises `Terminated` (a KeyboardInterrupt); the old handler is restored after.

    Only the command line does this, and only from the main thread (signal handlers live there); a
    library import never touches signal handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


# Failures of the machine, not of the program: a full disk, a read-only or foreign folder, a path whose
# folder is a file. An output that cannot be written for these reasons is the user's to fix (exit 2).
_ENVIRONMENT_ERRNOS = frozenset(
    {
        errno.ENOSPC,
        errno.EDQUOT,
        errno.EFBIG,
        errno.EROFS,
        errno.EACCES,
        errno.EPERM,
        errno.ENOTDIR,
        errno.EISDIR,
        errno.EEXIST,
        errno.ENAMETOOLONG,
    }
)
_WRITE_FIXES = {
    errno.ENOSPC: "free some space there, or write the outputs to another folder",
    errno.EDQUOT: "free some space there (disk quota), or write the outputs to another folder",
    errno.EFBIG: "write the outputs to another file system",
    errno.EROFS: "write the outputs to a folder on a writable file system",
    errno.EACCES: "write the outputs to a folder you may write to",
    errno.EPERM: "write the outputs to a folder you may write to",
    errno.ENOTDIR: "a part of the path is a file, not a folder: choose another output path",
    errno.EEXIST: "a part of the path is a file, not a folder: choose another output path",
    errno.EISDIR: "the output path is an existing folder: give a file name",
}


def _write_error_line(command: str, error: OSError, *, written: bool) -> str | None:
    """The one-line message of an output the environment refused (None: not such an error, a bug)."""
    if error.filename is None or (not written and error.errno not in _ENVIRONMENT_ERRNOS):
        return None
    path = Path(os.fsdecode(error.filename))
    reason = (error.strerror or str(error)).lower()
    if not written:  # (not one of our writers: a folder made, a file read or replaced)
        return f"regrasp {command}: error: {path}: {reason}"
    line = f"regrasp {command}: error: {path.parent}: cannot write {path.name} there: {reason}"
    fix = _WRITE_FIXES.get(error.errno or 0)
    return f"{line} — fix: {fix}" if fix else line


def close_progress_bars() -> None:
    """Close the progress bars a stopped computation left open (each clears its line).

    So that the warnings and the message that follow start lines of their own. (tqdm keeps its open
    bars in ``_instances``; an interrupted bar is otherwise closed only when the garbage collector
    finds it, maybe after the message.) A bar interrupted in its constructor, after it drew itself,
    is one tqdm's ``close`` leaves as it is: its line is ended instead.
    """
    if "tqdm" not in sys.modules:
        return
    from tqdm import tqdm

    for bar in list(getattr(tqdm, "_instances", ())):
        drawn_half_made = getattr(bar, "sp", None) is not None and not hasattr(bar, "last_print_t")
        if drawn_half_made and not getattr(bar, "disable", True):
            with contextlib.suppress(Exception):
                bar.fp.write("\n")
        bar.close()


@contextlib.contextmanager
def interrupts_never_swallowed() -> Iterator[None]:
    """Within the block, a Ctrl-C or SIGTERM that lands in a garbage-collector callback still stops the run.

    Python reports an exception raised in such a callback (XLA registers one) as "Exception ignored"
    with a traceback, and goes on as if there had been no signal. Here the interrupt is raised again,
    the same exception, where the program runs on: by a one-shot SIGINT handler that the hook has a
    thread trigger (Python runs signal handlers in the main thread, the only one a KeyboardInterrupt
    lands in).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous_hook = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        error = unraisable.exc_value
        if (
            not isinstance(error, KeyboardInterrupt)
            or threading.current_thread() is not threading.main_thread()
        ):
            previous_hook(unraisable)
            return
        before = signal.getsignal(signal.SIGINT)

        def raise_again(signum: int, frame: Any) -> None:
            signal.signal(signal.SIGINT, before if before is not None else signal.SIG_DFL)
            raise error

        signal.signal(signal.SIGINT, raise_again)
        # from another thread, a moment later: a signal tripped here would be handled here, and lost again
        # (one that lands in a callback again comes back to this hook)
        threading.Timer(REINTERRUPT_S, _thread.interrupt_main, [signal.SIGINT]).start()

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous_hook


def main(argv: Sequence[str] | None = None, *, forward: bool = True) -> int:
    """Entry point; returns the exit code.

    While ``regrasp serve`` runs for this cache folder, the commands it serves run there instead
    (`apps.serve.forward`; ``forward=False`` is how the serving process runs them itself).

    Ctrl-C and SIGTERM end a run with 130 and ``regrasp: interrupted``; every output a command writes
    is held back until the command has written them all (`files.staged_writes`), so an interrupted or
    failed run adds none of them, and a map is cached only once it is whole.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        if forward and args.command in SERVED:
            code = forward_to_server(argv, default_cache_dir())
            if code is not None:
                return code
        return _run_command(args)
    except BrokenPipeError:  # whoever read stdout stopped (`regrasp inspect T | head`): end quietly
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE


def run() -> NoReturn:
    """The ``regrasp`` console script: `main`, then an exit without the interpreter's teardown.

    Everything a command writes is on disk (and fsynced) when `main` returns. The interpreter's own
    teardown (XLA's client, every module) took 0.3–0.4 s of each command on a 2-core machine. Jobs of
    the compile thread still finish first, as the interpreter would wait for them, so that no kernel
    is left half-written in the compilation cache.
    """
    code = main()
    driver = sys.modules.get("regrasp_jax.maps.driver")
    if driver is not None:
        driver.wait_for_background()
    logging.shutdown()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BrokenPipeError:
        code = EXIT_BROKEN_PIPE
    os._exit(code)


def _stdout_to_devnull() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush at exit does not fail again."""
    with contextlib.suppress(OSError, ValueError, io.UnsupportedOperation):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _run_command(args: argparse.Namespace) -> int:
    """Run the parsed command in this process; its exit code (see `main`)."""
    debug = args.debug or os.environ.get("REGRASP_DEBUG") == "1"
    handler = COMMANDS[args.command][0]
    message: str | None = None
    code = EXIT_INTERNAL
    with sigterm_as_interrupt(), interrupts_never_swallowed():
        try:
            from regrasp_jax.files import OutputWriteError, staged_writes

            args.usable_cache_dir = writable_cache_dir()
            no_cache = bool(getattr(args, "no_cache", False)) or args.usable_cache_dir is None
            start_compilation_cache(no_cache)  # compiled kernels persist across runs
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    with staged_writes():
                        return handler(args)
                finally:
                    close_progress_bars()
                    _print_warnings(caught)
        except RegraspInputError as e:
            message, code = f"regrasp {args.command}: error: {e}", EXIT_INPUT
        except KeyboardInterrupt as e:
            signal_name = " (SIGTERM)" if isinstance(e, Terminated) else ""
            message, code = f"regrasp: interrupted{signal_name}", EXIT_INTERRUPTED
        except BrokenPipeError:  # not an internal error: `main` ends the command quietly
            raise
        except Exception as e:  # an internal error: say so plainly, traceback only on request
            if isinstance(e, OSError):
                line = _write_error_line(args.command, e, written=isinstance(e, OutputWriteError))
                if line is not None:
                    message, code = line, EXIT_INPUT
            if message is None:
                if debug:
                    traceback.print_exc()
                message = (
                    f"regrasp {args.command}: internal error: {type(e).__name__}: {e} "
                    "(this is a bug; rerun with --debug for the traceback)"
                )
        print(message, file=sys.stderr)
        return code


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
