"""What the user waits for: wall time of `regrasp map`, `plan` and `layout` on the demo task, end to end.

Each command runs in a fresh process, three times, with one new cache folder per command:
- ``cold``: an empty cache (every kernel compiles, every file is parsed);
- ``warm, new H``: the compilation cache and the parsed URDF from the cold run, another table point
  (so the map itself is computed again: what a user moving the table waits for);
- ``warm, same H``: the same command again (the map comes from the cache).
- ``served``: with ``regrasp serve`` running on that cache (a persistent process: the command line
  is sent to it and it runs the command), a first command at a new table point (the server loads the
  kernels), then one at another (the kernels are in memory): what a user with a running server waits
  for, client start-up included. A checkout without ``regrasp serve`` shows "–".
``api`` is the Python API in one process: ``solve`` at one table point, then at two others (the
seconds of the last; with the model of the first where the checkout's ``prepare`` takes one), i.e.
what a notebook or the explorer waits for when the table moves.
With ``--baseline DIR`` the same runs are made for another checkout (its package on ``PYTHONPATH``),
interleaved with this one's, and the table gives the ratio baseline / this. The map kernel's own time
is in ``python scripts/bench.py``; the numbers here are end to end (imports, parsing, compiling,
pictures, writing). Commands run as the console script ``regrasp`` does (`apps.cli.run`), with Python's default bytecode
caching (PYTHONDONTWRITEBYTECODE is dropped from their environment). Run: ``python scripts/bench_cli.py
[--baseline DIR [--baseline-site DIR]] [--resolution N] [--commands map,plan] [--no-api] [--no-served] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
ENTRY = """
import sys
try:
    from regrasp_jax.apps.cli import run  # the console script `regrasp`
except ImportError:  # a checkout from before it
    try:
        from regrasp_jax.apps.cli import main
    except ImportError:  # a checkout from before the apps/ package
        from regrasp_jax.cli import main
    sys.exit(main(sys.argv[1:]))
run()
"""
H1, H2 = "0.55,0.0,0.35", "0.58,0.04,0.35"
H3, H4 = "0.57,0.02,0.35", "0.56,0.05,0.35"  # the served runs' table points
API = """
import inspect, sys, time
from regrasp_jax.planning import pipeline
from regrasp_jax.task import load_task
task = load_task(sys.argv[1], resolution=sys.argv[2], table_point=sys.argv[3])
first = pipeline.solve(task, progress=False)
reuse = {"model": first.model} if "model" in inspect.signature(pipeline.prepare).parameters else {}
for point in sys.argv[4:]:
    t0 = time.perf_counter()
    pipeline.solve(task.with_overrides(table_point=point), progress=False, **reuse)
    seconds = time.perf_counter() - t0
print(seconds)
"""


#: extra folders on a checkout's PYTHONPATH (``--baseline-site``: the baseline's own dependency pins)
SITE: dict[Path, str] = {}


def child_env(root: Path, cache: Path | None = None) -> dict[str, str]:
    """The environment of a measured process: ``root``'s package, Python's default bytecode caching.

    PYTHONDONTWRITEBYTECODE is dropped: with it every process compiles the source of every module
    it imports again (3 s here), which a user's installed package does not.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(root), SITE.get(root, "")) if p)}
    for name in ("PYTHONDONTWRITEBYTECODE", "REGRASP_NO_CACHE", "REGRASP_NO_SERVER"):
        env.pop(name, None)
    if cache is not None:
        env["REGRASP_CACHE_DIR"] = str(cache)
    return env


def api_second_solve(root: Path, resolution: int) -> float:
    """Seconds of the Python API's third `solve` in one process, at a new table point each time."""
    env = child_env(root)
    res = f"{resolution},{resolution}"
    argv = [sys.executable, "-c", API, str(demo_task(root)), res, H1, H2, "0.56,0.03,0.35"]
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=root)
    if proc.returncode != 0:
        raise SystemExit(f"the API run failed in {root}:\n{proc.stderr[-2000:]}")
    return float(proc.stdout.strip().splitlines()[-1])


def demo_task(root: Path) -> Path:
    """The demo task file of a checkout (its location moved into the package data)."""
    for rel in ("regrasp_jax/data/tasks/l_bracket_fig1.yaml", "scripts/tasks/l_bracket_fig1.yaml"):
        if (root / rel).is_file():
            return root / rel
    raise SystemExit(f"no demo task in {root}")


def commands(root: Path, out: Path, resolution: int) -> dict[str, list[str]]:
    """The measured commands (without the table point)."""
    task = str(demo_task(root))
    res = f"{resolution},{resolution}"
    return {
        "map": ["map", task, "--out", str(out / "map"), "--resolution", res],
        "plan": ["plan", task, "--out", str(out / "plan.json"), "--resolution", res],
        "layout": ["layout", task, "--json", "--grid", "5"],
    }


def run(root: Path, argv: list[str], cache: Path) -> float:
    """Wall seconds of one CLI run in a fresh process (its package from ``root``)."""
    env = child_env(root, cache)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", ENTRY, *argv], env=env, capture_output=True, text=True, cwd=root
    )
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed in {root}:\n{proc.stderr[-2000:]}")
    return seconds


def measure(root: Path, name: str, argv: list[str], tmp: Path, served: bool = True) -> dict[str, float]:
    """Cold, warm with a new table point, and warm with the same one (then served, with ``served``)."""
    cache = Path(tempfile.mkdtemp(prefix=f"cache-{name}-", dir=tmp))
    return {
        "cold": run(root, [*argv, "--table-point", H1], cache),
        "warm, new H": run(root, [*argv, "--table-point", H2], cache),
        "warm, same H": run(root, [*argv, "--table-point", H2], cache),
        **(measure_served(root, argv, cache) if served else {}),
    }


def measure_served(root: Path, argv: list[str], cache: Path) -> dict[str, float]:
    """A served command at a new table point, then at another, with ``regrasp serve`` on ``cache``."""
    if not (root / "regrasp_jax" / "apps" / "serve.py").is_file():
        return {}
    env = child_env(root, cache)
    server = subprocess.Popen(
        [sys.executable, "-c", ENTRY, "serve", "--idle-timeout", "10"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=root,
    )
    try:
        assert server.stdout is not None
        for line in server.stdout:
            if "serving" in line:
                break
        else:
            raise SystemExit(f"regrasp serve did not start in {root}")
        return {
            "served, 1st": run(root, [*argv, "--table-point", H3], cache),
            "served, new H": run(root, [*argv, "--table-point", H4], cache),
        }
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=60)


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--baseline", type=Path, help="another checkout to compare with, in the same run")
    ap.add_argument("--resolution", type=int, default=360, help="map resolution of map and plan")
    ap.add_argument(
        "--commands", default="map,plan,layout", help="a comma-separated subset of map,plan,layout"
    )
    ap.add_argument("--no-api", action="store_true", help="leave out the api row")
    ap.add_argument(
        "--baseline-site",
        type=Path,
        help="a folder put on the baseline's PYTHONPATH after it: the baseline's own dependency pins "
        "(e.g. `pip install --target DIR ml_dtypes==0.7.0`)",
    )
    ap.add_argument("--rounds", type=int, default=1, help="interleaved rounds; the table gives medians")
    ap.add_argument("--no-served", action="store_true", help="leave out the served columns")
    args = ap.parse_args()
    roots = [("this", REPO)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    if args.baseline and args.baseline_site:
        SITE[args.baseline.resolve()] = str(args.baseline_site.resolve())
    load = os.getloadavg()[0]
    print(
        f"{os.cpu_count()} cores, load average {load:.1f}; demo task at {args.resolution}²; seconds of wall time"
    )
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        runs: dict[str, dict[str, list[dict[str, float]]]] = {}
        apis: dict[str, list[float]] = {}
        for _ in range(args.rounds):
            for name in args.commands.split(","):
                for label, root in roots:  # interleaved: both see the same machine state
                    argv = commands(root, tmp / label, args.resolution)[name]
                    runs.setdefault(name, {}).setdefault(label, []).append(
                        measure(root, name, argv, tmp, served=not args.no_served)
                    )
            if not args.no_api:
                for label, root in roots:
                    apis.setdefault(label, []).append(api_second_solve(root, args.resolution))
        rows = [
            (
                name,
                {label: {c: statistics.median(r[c] for r in rs) for c in rs[0]} for label, rs in by.items()},
            )
            for name, by in runs.items()
        ]
        api = {label: statistics.median(v) for label, v in apis.items()}
    if args.rounds > 1:
        print(f"medians of {args.rounds} interleaved rounds")
    columns = ("cold", "warm, new H", "warm, same H", "served, 1st", "served, new H")
    print(f"{'command':8} {'checkout':9} " + " ".join(f"{c:>13}" for c in columns))
    for name, results in rows:
        for label, r in results.items():
            cells = " ".join(f"{r[c]:13.2f}" if c in r else f"{'–':>13}" for c in columns)
            print(f"{name:8} {label:9} {cells}")
        if "baseline" in results:
            b, t = results["baseline"], results["this"]
            cells = " ".join(f"{b[c] / t[c]:12.2f}×" if c in b else f"{'–':>13}" for c in columns)
            print(f"{name:8} {'ratio':9} {cells}  (baseline / this)")
    for label, seconds in api.items():
        print(f"{'api':8} {label:9} {'':>8} {seconds:12.2f}   (solve at a new table point, in one process)")
    if "baseline" in api:
        print(f"{'api':8} {'ratio':9} {'':>8} {api['baseline'] / api['this']:11.2f}×")


if __name__ == "__main__":
    main()
