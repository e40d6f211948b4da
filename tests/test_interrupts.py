"""Runs that are stopped, run twice at once, or meet a read-only cache or a full disk — from the CLI.

Each test runs the ``regrasp`` entry point beside ``sys.executable`` in a subprocess, with
``REGRASP_CACHE_DIR`` in a fresh temporary folder (so every run compiles and computes cold), except
the few in-process ones that patch a write. What they prove (docs/cli.md, "Interrupted runs, the
cache, and the disk"):

* Ctrl-C (SIGINT) or SIGTERM in the middle of a map: exit 130, ``regrasp: interrupted`` as the last
  line, no cache entry and no temporary file under the cache's ``maps/``, and nothing in ``--out``
  (the outputs are written only once everything is computed, and then all together).
* Two ``regrasp plan`` processes on one cache at once: both succeed with the same plan (the plan files
  differ only in ``task.object_file``, the part's STL beside each ``--out``, and ``info.seconds``) and
  the cache holds one good entry.
* A cache folder that cannot be written: one warning line naming it, exit 0, nothing cached.
  Simulated by a read-only tmpfs (EROFS, what a read-only mount gives; needs mount rights, else
  skipped) and by a path under a regular file (ENOTDIR; works anywhere, even for root, whom chmod does
  not stop).
* A full disk under ``--out``: exit 2, one line naming the folder and "no space left", and the folder
  as it was. Simulated by a 64 kB tmpfs (skipped without mount rights) and, in-process, by a write
  patched to fail half-way with ENOSPC; the same patch raising KeyboardInterrupt gives exit 130.
* Underneath, ``files.staged_writes`` shows the outputs of a block together or not at all (cache
  entries at once), with the permissions a file written in place would have.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from commands import REGRASP, TIMEOUT_S, command_env, sigint_as_at_a_terminal

from regrasp_jax.files import load_npz

TASK = Path(__file__).resolve().parent.parent / "regrasp_jax" / "data" / "tasks" / "l_bracket_grasp.yaml"


def _env(cache: Path) -> dict[str, str]:
    return command_env(cache)


def _run(args: list[str], cache: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(REGRASP), *args], env=_env(cache), capture_output=True, text=True, timeout=TIMEOUT_S
    )


def _lines(stderr: str) -> list[str]:
    """stderr as the lines a terminal shows (a progress bar rewrites its line with \\r)."""
    return [line for line in stderr.replace("\r", "\n").splitlines() if line.strip()]


def _files(folder: Path) -> list[str]:
    """Every file under ``folder`` (hidden temporaries too), relative; folders left out."""
    if not folder.exists():
        return []
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if not p.is_dir())


def _assert_cache_entries_whole(cache: Path) -> list[Path]:
    """No temporary under ``maps/``, and every entry loads (its key is its name); the entries."""
    maps = cache / "maps"
    names = _files(maps)
    assert all(name.endswith(".npz") and not name.startswith(".") for name in names), names
    entries = sorted(maps.glob("*.npz"))
    for entry in entries:
        assert load_npz(entry, key=entry.stem) is not None, f"{entry} does not load"
    return entries


@contextlib.contextmanager
def _tmpfs(mountpoint: Path, options: str) -> Iterator[Path]:
    """A tmpfs mounted at ``mountpoint`` for the block; the test is skipped where mount is impossible."""
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    mountpoint.mkdir(parents=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mountpoint)], capture_output=True, text=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mountpoint
    finally:
        subprocess.run(["umount", str(mountpoint)], check=False)


# ------------------------------------------------------------------------------ SIGINT and SIGTERM


class _Watched:
    """A process whose stderr is read in a thread, so a test can wait for a marker in it."""

    def __init__(self, args: list[str], cache: Path, marker: str) -> None:
        self.proc = subprocess.Popen(
            [str(REGRASP), *args],
            env=_env(cache),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            preexec_fn=sigint_as_at_a_terminal,
        )
        self.marker = marker.encode()
        self.seen = threading.Event()
        self.err = bytearray()
        self.out = b""
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        while chunk := self.proc.stderr.read1(4096):
            self.err += chunk
            if self.marker in self.err:
                self.seen.set()
        self.seen.set()  # the process ended (the test then finds the marker missing)

    def finish(self) -> tuple[int, str, str]:
        assert self.proc.stdout is not None
        self.out = self.proc.stdout.read()
        code = self.proc.wait(timeout=TIMEOUT_S)
        self._reader.join(timeout=TIMEOUT_S)
        return code, self.out.decode(), self.err.decode(errors="replace")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_in_the_middle_of_a_map_exits_130_and_leaves_nothing_half_done(
    tmp_path: Path, signum: signal.Signals
) -> None:
    cache, out = tmp_path / "cache", tmp_path / "out"
    # 720 x 720: 98 chunks of cells after the compile, seconds of work left when the bar appears
    args = ["map", str(TASK), "--resolution", "720,720", "--out", str(out)]
    run = _Watched(args, cache, marker="map:")  # tqdm's bar: the rows are done, the cells begin
    try:
        assert run.seen.wait(TIMEOUT_S)
        assert run.proc.poll() is None, "the map ended before the signal"
        run.proc.send_signal(signum)
        code, stdout, stderr = run.finish()
    finally:
        if run.proc.poll() is None:
            run.proc.kill()
    assert "map:" in stderr
    assert code == 130, stderr[-2000:]
    expected = "regrasp: interrupted" + (" (SIGTERM)" if signum == signal.SIGTERM else "")
    assert _lines(stderr)[-1] == expected, stderr[-2000:]
    assert "Traceback" not in stderr
    assert "feasible" not in stdout  # the map's summary line: the run did stop in the middle
    assert _assert_cache_entries_whole(cache) == []  # stopped before the map was whole: no entry
    assert _files(out) == []


def test_the_sigterm_handler_is_the_command_lines_and_is_restored(tmp_path: Path, capsys) -> None:
    from regrasp_jax.apps.cli import main

    before = signal.getsignal(signal.SIGTERM)
    bad = tmp_path / "bad.yaml"
    bad.write_text("object: builtin:l_bracket\n")
    assert main(["inspect", str(bad)]) == 2
    assert signal.getsignal(signal.SIGTERM) is before
    assert "table: required key missing" in capsys.readouterr().err


# -------------------------------------------------------------------------------- two at once


def test_two_plans_at_once_on_one_cache_agree_and_leave_one_good_entry(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    outs = [tmp_path / f"out{k}" for k in range(2)]
    procs = [
        subprocess.Popen(
            [str(REGRASP), "plan", str(TASK), "--resolution", "36,36", "--out", str(out / "plan.json")],
            env=_env(cache),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for out in outs
    ]
    results = [p.communicate(timeout=TIMEOUT_S) for p in procs]
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err[-2000:]
    plans = [json.loads((out / "plan.json").read_text()) for out in outs]

    def comparable(plan: dict[str, Any], out: Path) -> dict[str, Any]:
        # what may differ: the part's STL is written beside each --out, and the timings
        assert plan["task"].pop("object_file") == str(out / "l_bracket.stl")
        assert set(plan["info"].pop("seconds")) >= {"map", "plan"}
        return plan

    a, b = (comparable(plan, out) for plan, out in zip(plans, outs, strict=True))
    assert a == b
    assert a["status"] == "solved"
    for out in outs:
        assert _files(out) == ["l_bracket.stl", "plan.json"]
    assert len(_assert_cache_entries_whole(cache)) == 1


# ---------------------------------------------------------------------------- a read-only cache


@pytest.mark.parametrize("how", ["read-only mount", "under a file"])
def test_a_cache_folder_that_cannot_be_written_is_a_warning_and_the_run_goes_on(
    tmp_path: Path, how: str
) -> None:
    with contextlib.ExitStack() as stack:
        if how == "read-only mount":
            cache = stack.enter_context(_tmpfs(tmp_path / "ro", "ro,size=1m"))
            reason = "read-only file system"
        else:
            (tmp_path / "a_file").write_text("not a folder\n")
            cache = tmp_path / "a_file" / "cache"
            reason = "not a directory"
        run = _run(["plan", str(TASK), "--resolution", "36,36", "--json"], cache)
        assert run.returncode == 0, run.stderr[-2000:]
        assert json.loads(run.stdout)["schema"] == "regrasp-plan/1"
        mentions = [line for line in _lines(run.stderr) if str(cache) in line]
        assert len(mentions) == 1, run.stderr
        assert mentions[0].startswith(f"warning: the cache folder {cache} cannot be written ({reason})")
        assert "Traceback" not in run.stderr and "error" not in run.stderr
        if how == "read-only mount":
            assert _files(cache) == []


def test_a_cache_entry_that_cannot_be_written_costs_the_entry_not_the_map(tmp_path: Path, mm, layout) -> None:
    from regrasp_jax.maps import store

    (tmp_path / "a_file").write_text("not a folder\n")
    blocked = tmp_path / "a_file" / "cache"
    with pytest.warns(
        UserWarning, match=r"cannot write the map cache in .*a_file/cache/maps \(not a directory\)"
    ):
        fmap, hit = store.cached_map(mm, layout, 8, 8, cache_dir=blocked, progress=False)
    assert not hit
    reference, _ = store.cached_map(mm, layout, 8, 8, cache_dir=None, progress=False)
    np.testing.assert_array_equal(fmap.rejected_by, reference.rejected_by)


# ------------------------------------------------------------------------------------ a full disk


def test_a_full_disk_under_out_is_exit_2_naming_the_folder_and_leaves_it_as_it_was(tmp_path: Path) -> None:
    with _tmpfs(tmp_path / "small", "size=64k") as disk:
        out = disk / "out"
        run = _run(
            ["map", str(TASK), "--resolution", "36,36", "--out", str(out), "--json"], tmp_path / "cache"
        )
        assert run.returncode == 2, run.stderr[-2000:]
        lines = _lines(run.stderr)
        assert len(lines) == 1, run.stderr
        # the STL and map.npz fit and were written first; the picture did not fit
        assert lines[0].startswith(f"regrasp map: error: {out}: cannot write map_table.png there: "), lines
        assert "no space left" in lines[0]
        assert run.stdout == ""
        assert _files(disk) == []  # no STL, no map.npz, no temporary: only the (empty) folder


class _FullFile:
    """A file object that writes half of what it is given, then fails as a full disk does."""

    def __init__(self, f: Any, error: BaseException) -> None:
        self._f, self._error = f, error

    def write(self, data: bytes) -> int:
        self._f.write(data[: len(data) // 2])
        self._f.flush()
        raise self._error

    def __enter__(self) -> _FullFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self._f.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._f, name)


@pytest.mark.parametrize(
    ("failure", "code"),
    [(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), 2), (KeyboardInterrupt(), 130)],
    ids=["ENOSPC", "Ctrl-C"],
)
def test_a_write_failing_half_way_leaves_no_output_of_the_run(
    tmp_path: Path, monkeypatch, capsys, failure: BaseException, code: int
) -> None:
    """In-process: the third output (the picture, after the STL and map.npz) fails half-written."""
    import regrasp_jax.files as files
    from regrasp_jax.apps.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("a file of the user's\n")
    written: list[str] = []

    def open_(path: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        f = open(path, mode, *args, **kwargs)
        if "w" in mode and Path(path).parent == out:
            written.append(Path(path).name)
            if len(written) == 3:
                return _FullFile(f, failure)
        return f

    monkeypatch.setattr(files, "open", open_, raising=False)
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    argv = ["map", str(TASK), "--resolution", "8,8", "--out", str(out), "--json"]
    assert main(argv) == code
    captured = capsys.readouterr()
    assert [name.split(".")[1] for name in written] == ["l_bracket", "map", "map_table"]
    assert _files(out) == ["keep.txt"]  # neither the STL nor map.npz, written whole before, appear
    assert captured.out == ""
    lines = _lines(captured.err)
    if code == 2:
        assert len(lines) == 1, captured.err
        assert lines[0].startswith(f"regrasp map: error: {out}: cannot write map_table.png there: ")
        assert "no space left on device" in lines[0]
    else:
        assert lines[-1] == "regrasp: interrupted"


def test_staged_writes_appear_together_or_not_at_all_with_ordinary_permissions(tmp_path: Path) -> None:
    """The library side of the above: `files.staged_writes` holds the renames back until its block ends."""
    from regrasp_jax.files import atomic_save_npz, atomic_write_bytes, save_npz, staged_writes

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt), staged_writes():
        atomic_write_bytes(out / "a.txt", b"a")
        save_npz(tmp_path / "cache" / "entry.npz", {"x": np.arange(3)}, key="k")  # never held back
        assert _files(out)[0].startswith(".a.txt.") and not (out / "a.txt").exists()
        raise KeyboardInterrupt
    assert _files(out) == []
    assert _files(tmp_path / "cache") == ["entry.npz"]
    with staged_writes():
        atomic_write_bytes(out / "a.txt", b"a")
        atomic_save_npz(out / "b.npz", {"x": np.arange(3)})
        assert not (out / "a.txt").exists()
    assert _files(out) == ["a.txt", "b.npz"]
    umask = os.umask(0o022)
    os.umask(umask)
    for name in ("a.txt", "b.npz"):  # as a file written in place would be (mkstemp's are 0600)
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~umask


def test_an_interrupt_lost_in_a_garbage_collector_callback_is_raised_again() -> None:
    # what XLA's gc callback met: Python reports an exception raised there as "Exception ignored" and
    # goes on; the command line raises it again, the same exception, where the program runs on
    import gc
    import time

    from regrasp_jax.apps.cli import REINTERRUPT_S, Terminated, interrupts_never_swallowed

    raised: list[BaseException] = []

    def callback(phase: str, info: dict) -> None:
        if phase == "start" and not raised:
            raised.append(Terminated())
            raise raised[0]

    before = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as in a run started in the background
    caught: BaseException | None = None
    try:
        with interrupts_never_swallowed():
            gc.callbacks.append(callback)
            try:
                gc.collect()
                deadline = time.monotonic() + 200 * REINTERRUPT_S  # for safety only: it comes at once
                while time.monotonic() < deadline:
                    pass
            finally:
                gc.callbacks.remove(callback)
    except KeyboardInterrupt as e:
        caught = e
    finally:
        after = signal.signal(signal.SIGINT, before)
    assert raised and caught is raised[0]  # the very exception: SIGTERM's stays SIGTERM's
    assert after == signal.SIG_IGN  # the one-shot handler put the old one back


def test_a_bar_interrupted_in_its_constructor_gets_its_line_ended(capsys) -> None:
    # tqdm's close() leaves such a bar (it drew itself, then the signal came before it was whole)
    # as it is, so the message after it would share its line
    import io

    from tqdm import tqdm

    from regrasp_jax.apps.cli import close_progress_bars

    stream = io.StringIO()
    bar = tqdm(total=10, desc="map", file=stream, leave=False)
    del bar.last_print_t  # as if interrupted before __init__ set it
    close_progress_bars()
    assert stream.getvalue().startswith("\rmap:") and stream.getvalue().endswith("\n")
    assert bar not in getattr(tqdm, "_instances", ())
