"""Time a new user's first command: the README's set-up command in a fresh clone, step by step.

Each run clones the repository into a temporary folder and runs the README's first command there
(parsed from that clone's README.md, the way ``tests/test_readme.py`` reads it) in one bash shell,
with a timestamp after each ``&&`` step, so the table splits the wall time into venv creation, the
install and ``regrasp demo``. Every run starts as a new user would: a fresh clone, an empty regrasp
cache (``REGRASP_CACHE_DIR``: maps, parsed URDFs, XLA's compiled programs) and an empty matplotlib
config folder; pip's cache is the one ``--pip-cache`` names (default: an empty one per run).

``--baseline-ref GITREF`` times that commit's README command too, interleaved with this one round by
round (the order alternating), and prints the ratio of each round: on a shared machine only ratios of
runs measured side by side mean much. ``--variant LABEL=COMMAND`` times any other command the same
way (in a clone of ``--ref``), e.g. ``--variant 'no-compile=python3 -m venv .venv && ...'``.
``--pip-log`` also splits pip's time, from its own timestamped log, into resolving and downloading,
building the editable project, and installing (unpacking and byte-compiling); it adds pip's verbose
logging to every variant alike.

    python scripts/bench_install.py                              # 3 runs of the README command
    python scripts/bench_install.py --baseline-ref HEAD~3 -n 3   # interleaved with an older one
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CATEGORIES = ("venv", "install", "demo", "other")


def readme_commands(readme: str) -> list[str]:
    """The set-up commands: the bash blocks before '## Command line' (as tests/test_readme.py reads them)."""
    setup = readme.split("## Command line")[0]
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", setup, flags=re.S)]


def split_steps(command: str) -> list[str]:
    """A command line's ``&&`` steps (an ``&&`` inside quotes stays in its step)."""
    steps, cur, quote, i = [], [], "", 0
    while i < len(command):
        c = command[i]
        if quote:
            quote = "" if c == quote else quote
        elif c in "'\"":
            quote = c
        elif command.startswith("&&", i):
            steps.append("".join(cur).strip())
            cur, i = [], i + 2
            continue
        cur.append(c)
        i += 1
    steps.append("".join(cur).strip())
    return [s for s in steps if s]


def category(step: str) -> str:
    words = step.split()
    if (
        ("venv" in words and words[0].startswith("python"))
        or words[0] == "virtualenv"
        or words[:2] == ["uv", "venv"]
    ):
        return "venv"
    if words[0] in (".", "source"):
        return "venv"  # activating: part of making the venv
    if "install" in words or words[0] in ("uv", "pip", "pip3") or words[:3] == ["python", "-m", "pip"]:
        return "install"
    if words[0] == "regrasp":
        return "demo"
    return "other"


@dataclass
class Run:
    variant: str
    round: int
    clone_s: float = 0.0
    steps: list[tuple[str, str, float]] = field(default_factory=list)  # (step, category, seconds)
    rc: int = 0
    load: float = 0.0
    pip: dict[str, float] = field(default_factory=dict)
    log: Path | None = None

    def seconds(self, cat: str) -> float:
        return sum(s for _, c, s in self.steps if c == cat)

    @property
    def total(self) -> float:
        return sum(s for _, _, s in self.steps)


def _stamp(line: str) -> float | None:
    m = re.match(r"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d),(\d{3}) ", line)
    if not m:
        return None
    return datetime.strptime(m.group(1), "%Y-%m-%dT%H:%M:%S").timestamp() + int(m.group(2)) / 1000


def pip_phases(log: Path) -> dict[str, float]:
    """pip's own timestamps: resolve + download, the project's build, install (unpack + byte-compile).

    With several pip commands in one log (a separate install step), each is split and the parts add up.
    """
    out = {"resolve+download": 0.0, "builds": 0.0, "unpack+compile": 0.0, "packages": 0.0}
    if not log.exists():
        return out
    sessions: list[list[tuple[float, str]]] = []
    nested = 0  # inside a build environment's own pip (it logs to the same file)
    for line in log.read_text(errors="replace").splitlines():
        t = _stamp(line)
        if t is None:
            continue
        text = line[24:]
        if (text.startswith("Using pip ") and not nested) or not sessions:
            sessions.append([])
        if text.strip().startswith("Installing build dependencies: "):
            nested += 1 if text.strip().endswith("started") else -1
        sessions[-1].append((t, text))
    for lines in sessions:
        start, end = lines[0][0], lines[-1][0]
        installs = [t for t, s in lines if s.startswith("Installing collected packages:")]
        if not installs:
            continue
        t_install = installs[-1]  # the last one: the first may be a build environment's
        out["resolve+download"] += t_install - start
        out["unpack+compile"] += end - t_install
        started: dict[str, float] = {}
        for t, s in lines:
            m = re.match(r"\s*(.*(?:editable|wheel|build dependencies|metadata).*): (started|finished)", s)
            if m and m.group(2) == "started":
                started[m.group(1)] = t
            elif m and m.group(1) in started:
                out["builds"] += t - started.pop(m.group(1))
        done = [s for _, s in lines if s.startswith("Successfully installed ")]
        if done:
            out["packages"] += len(done[-1].split()) - 2
    return out


def run_once(variant: str, command: str | None, ref: str, rnd: int, args, work: Path) -> Run:
    run = Run(variant, rnd)
    tag = f"{variant}-{rnd}"
    where = Path(tempfile.mkdtemp(prefix=f"{tag}-", dir=work))
    clone = where / "repo"
    t = time.perf_counter()
    subprocess.run(["git", "clone", "-q", str(args.repo), str(clone)], check=True)
    subprocess.run(["git", "-C", str(clone), "checkout", "-q", "--detach", ref], check=True)
    run.clone_s = time.perf_counter() - t
    if command is None:
        commands = readme_commands((clone / "README.md").read_text())
        if not commands:
            raise SystemExit(f"{ref}: README.md has no set-up command")
        command = commands[0]
    steps = split_steps(command)
    stamps = where / "stamps"
    script = ['stamp() { echo "$1 $2 $EPOCHREALTIME" >> "$STAMPS"; }', "stamp -1 0"]
    for i, step in enumerate(steps):
        script += [step, f"rc=$?; stamp {i} $rc", '[ "$rc" -eq 0 ] || exit "$rc"']
    # a new user's shell: no venv, no PYTHONPATH, and Python writes its bytecode (.pyc) as it imports
    dropped = ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "PYTHONDONTWRITEBYTECODE")
    env = {k: v for k, v in os.environ.items() if k not in dropped}
    if os.environ.get("VIRTUAL_ENV"):  # the caller's activated venv is not the new user's
        venv_bin = str(Path(os.environ["VIRTUAL_ENV"]) / "bin")
        env["PATH"] = os.pathsep.join(d for d in env.get("PATH", "").split(os.pathsep) if d != venv_bin)
    env.update(
        STAMPS=str(stamps),
        REGRASP_CACHE_DIR=str(where / "regrasp-cache"),
        MPLCONFIGDIR=str(where / "mplconfig"),
    )
    if args.pip_cache == "cold":
        env["PIP_CACHE_DIR"] = str(where / "pip-cache")
        env["UV_CACHE_DIR"] = str(where / "uv-cache")
    elif args.pip_cache == "none":
        env["PIP_NO_CACHE_DIR"] = "1"
        env["UV_NO_CACHE"] = "1"
    elif args.pip_cache != "user":
        env["PIP_CACHE_DIR"] = str(Path(args.pip_cache).resolve())
        env["UV_CACHE_DIR"] = str(Path(args.pip_cache).resolve() / "uv")
    if args.pip_log:
        env["PIP_LOG"] = str(where / "pip.log")
    run.load = os.getloadavg()[0]
    log = args.logs / f"{tag}.log"
    with log.open("w") as f:
        f.write(f"# {variant} round {rnd} ref {ref}\n# {command}\n")
        f.flush()
        try:
            proc = subprocess.run(
                ["bash", "-c", "\n".join(script)], cwd=clone, env=env, stdout=f, stderr=subprocess.STDOUT,
                timeout=args.timeout,
            )  # fmt: skip
            run.rc = proc.returncode
        except subprocess.TimeoutExpired:
            run.rc = 124
    run.log = log
    marks = [line.split() for line in stamps.read_text().splitlines()] if stamps.exists() else []
    prev = float(marks[0][2]) if marks else 0.0
    for i, _rc, t_s in marks[1:]:
        t_f = float(t_s)
        step = steps[int(i)]
        run.steps.append((step, category(step), t_f - prev))
        prev = t_f
    if args.pip_log:
        run.pip = pip_phases(where / "pip.log")
        shutil.copy(where / "pip.log", args.logs / f"{tag}.pip.log") if (where / "pip.log").exists() else None
    if not args.keep:
        shutil.rmtree(where, ignore_errors=True)
    return run


def _ratio(a: float, b: float) -> float:
    return a / b if b else float("nan")


def print_table(runs: list[Run], pip_log: bool) -> None:
    cols = ["variant", "round", "load", "clone", *CATEGORIES[:3], "total"]
    extra = ["resolve+download", "builds", "unpack+compile", "packages"] if pip_log else []
    print("\n" + " | ".join(f"{c:>10}" for c in [*cols, *extra]))
    print("-" * (13 * (len(cols) + len(extra))))
    for r in runs:
        row = [
            f"{r.variant:>10}", f"{r.round:>10}", f"{r.load:>10.2f}", f"{r.clone_s:>10.1f}",
            *(f"{r.seconds(c):>10.1f}" for c in CATEGORIES[:3]), f"{r.total:>10.1f}",
        ]  # fmt: skip
        row += [f"{r.pip.get(k, 0.0):>10.1f}" for k in extra]
        flag = "" if r.rc == 0 else f"   FAILED rc={r.rc} (see {r.log})"
        print(" | ".join(row) + flag)
    print()
    by: dict[str, list[Run]] = {}
    for r in runs:
        by.setdefault(r.variant, []).append(r)
    print("median over rounds (seconds):")
    for v, rs in by.items():
        ok = [r for r in rs if r.rc == 0] or rs
        parts = ", ".join(f"{c} {statistics.median(r.seconds(c) for r in ok):.1f}" for c in CATEGORIES[:3])
        totals = ", ".join(f"{r.total:.1f}" for r in rs)
        print(f"  {v:>12}: total {statistics.median(r.total for r in ok):.1f} ({parts}); every run: {totals}")
    names = list(by)
    if len(names) > 1:
        base = "baseline" if "baseline" in by else names[0]
        print(f"ratios to '{base}', round by round (total; install; demo):")
        for v in names:
            if v == base:
                continue
            rows = [
                (_ratio(a.seconds("install"), b.seconds("install")), _ratio(a.seconds("demo"), b.seconds("demo")),
                 _ratio(a.total, b.total))
                for a, b in zip(by[v], by[base], strict=False)
            ]  # fmt: skip
            text = "; ".join(f"{t:.2f} ({i:.2f}; {d:.2f})" for i, d, t in rows)
            med = statistics.median(t for _, _, t in rows) if rows else float("nan")
            print(f"  {v:>12}: {text}  -> median {med:.2f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-n", "--runs", type=int, default=3, help="rounds (default 3)")
    p.add_argument("--repo", type=Path, default=REPO, help="the repository to clone (default: this one)")
    p.add_argument("--ref", default="HEAD", help="the commit whose README command is timed (default HEAD)")
    p.add_argument("--baseline-ref", help="also time this commit's README command, interleaved")
    p.add_argument(
        "--variant", action="append", default=[], metavar="LABEL=COMMAND",
        help="also time COMMAND (in a clone of --ref), interleaved; repeatable",
    )  # fmt: skip
    p.add_argument(
        "--pip-cache", default="cold",
        help="cold: an empty pip cache per run (a new user; default); none: --no-cache-dir; user: the "
        "user's own cache; or a folder to use as the cache (a warm one)",
    )  # fmt: skip
    p.add_argument("--pip-log", action="store_true", help="split pip's time from its own log")
    p.add_argument("--only-variants", action="store_true", help="time only the --variant commands")
    p.add_argument("--timeout", type=float, default=1800, help="seconds per run (default 1800)")
    p.add_argument("--work", type=Path, help="folder for the clones (default: a temporary one)")
    p.add_argument("--logs", type=Path, help="folder for each run's output (default: under --work)")
    p.add_argument("--keep", action="store_true", help="keep each run's clone and venv")
    args = p.parse_args(argv)
    args.repo = args.repo.resolve()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_install-"))
    work.mkdir(parents=True, exist_ok=True)
    args.logs = args.logs or work / "logs"
    args.logs.mkdir(parents=True, exist_ok=True)

    def sha(ref: str) -> str:
        return subprocess.run(
            ["git", "-C", str(args.repo), "rev-parse", "--verify", f"{ref}^{{commit}}"],
            check=True, capture_output=True, text=True,
        ).stdout.strip()  # fmt: skip

    ref = sha(args.ref)
    variants: list[tuple[str, str | None, str]] = [] if args.only_variants else [("readme", None, ref)]
    if args.baseline_ref:
        variants.append(("baseline", None, sha(args.baseline_ref)))
    for spec in args.variant:
        label, sep, command = spec.partition("=")
        if not sep or not command.strip():
            p.error(f"--variant {spec!r}: LABEL=COMMAND")
        variants.append((label, command.strip(), ref))
    if not variants:
        p.error("nothing to time")
    print(f"clones in {work}, logs in {args.logs}; pip cache: {args.pip_cache}; {os.cpu_count()} CPUs")
    for label, command, r in variants:
        print(f"  {label}: {r[:10]} {command or '(its README command)'}")
    runs: list[Run] = []
    for rnd in range(args.runs):
        order = variants if rnd % 2 == 0 else variants[::-1]
        for label, command, r in order:
            print(f"round {rnd}: {label} ...", end=" ", flush=True)
            run = run_once(label, command, r, rnd, args, work)
            print(f"{run.total:.1f} s" + ("" if run.rc == 0 else f" (exit {run.rc}, {run.log})"), flush=True)
            runs.append(run)
    runs.sort(key=lambda r: ([v[0] for v in variants].index(r.variant), r.round))
    print_table(runs, args.pip_log)
    return 0 if all(r.rc == 0 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
