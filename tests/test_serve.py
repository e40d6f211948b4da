"""``regrasp serve`` (``regrasp_jax.apps.serve``): commands run in the serving process give the answers
a process of their own gives, with the client's folder, output streams, exit codes and interrupts.

One serving process for the module, on a cache folder of its own (the socket is derived from it); the
commands run as a user's would, from the ``regrasp`` entry point in subprocesses, with
``REGRASP_NO_SERVER`` removed (the suite sets it, tests/conftest.py). A command was served when the
serving process's log says so.
"""

from __future__ import annotations

import copy
import json
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from commands import REGRASP, TIMEOUT_S, command_env, sigint_as_at_a_terminal

from regrasp_jax.apps import serve

TASK = Path(__file__).resolve().parent.parent / "regrasp_jax" / "data" / "tasks" / "l_bracket_grasp.yaml"


def _env(cache: Path, **extra: str) -> dict[str, str]:
    return command_env(cache, server=True, **extra)


class _Server:
    """A ``regrasp serve`` subprocess whose stdout (its log) is read in a thread."""

    def __init__(self, cache: Path, idle_timeout_min: float = 30) -> None:
        self.proc = subprocess.Popen(
            [str(REGRASP), "serve", "--idle-timeout", str(idle_timeout_min)],
            env=_env(cache),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self.ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if "serving" in line:
                self.ready.set()
        self.ready.set()

    def served(self) -> int:
        return sum(line.startswith("regrasp serve: served in") for line in self.lines)

    def wait_served(self, n: int) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        while self.served() < n and self.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    cache = tmp_path_factory.mktemp("serve") / "cache"
    srv = _Server(cache)
    assert srv.ready.wait(TIMEOUT_S) and srv.proc.poll() is None, "\n".join(srv.lines)
    srv.cache = cache  # type: ignore[attr-defined]
    yield srv
    if srv.proc.poll() is None:
        srv.proc.send_signal(signal.SIGINT)
        srv.proc.wait(timeout=TIMEOUT_S)
    assert not serve.socket_path(cache).exists()  # a stopped server takes its socket away


def _run(args: list[str], cache: Path, cwd: Path, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(REGRASP), *args],
        env=_env(cache, **env),
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )


def _comparable(plan: dict[str, Any]) -> dict[str, Any]:
    plan = copy.deepcopy(plan)
    plan["task"].pop("object_file", None)  # the part's STL beside each --out (none with --json alone)
    plan["info"].pop("seconds")
    return plan


def test_the_socket_belongs_to_the_cache_folder_and_is_short(tmp_path: Path) -> None:
    a, b = serve.socket_path(tmp_path / "a"), serve.socket_path(tmp_path / "b" / ("x" * 200))
    assert a != b and a == serve.socket_path(tmp_path / "a" / ".." / "a")
    assert len(str(b)) < 100  # a Unix socket's path has ~108 bytes
    assert serve.forward(["plan", str(TASK)], tmp_path / "nobody_serves_this") is None


def test_a_served_plan_equals_one_run_in_its_own_process(server, tmp_path: Path) -> None:
    served_before = server.served()
    run = _run(
        ["plan", str(TASK), "--resolution", "36,36", "--out", "here/plan.json"], server.cache, tmp_path
    )
    assert run.returncode == 0, run.stderr[-2000:]
    server.wait_served(served_before + 1)
    assert server.served() == served_before + 1, "\n".join(server.lines)
    assert "solved with" in run.stdout and str(tmp_path / "here" / "plan.json") in run.stdout
    alone = _run(
        ["plan", str(TASK), "--resolution", "36,36", "--out", "alone/plan.json"],
        server.cache,
        tmp_path,
        REGRASP_NO_SERVER="1",
    )
    assert alone.returncode == 0, alone.stderr[-2000:]
    assert server.served() == served_before + 1  # that one ran in its own process
    a, b = (json.loads((tmp_path / d / "plan.json").read_text()) for d in ("here", "alone"))
    assert _comparable(a) == _comparable(b)
    assert run.stdout.replace("here/", "alone/") == alone.stdout.replace("here/", "alone/")

    as_json = _run(["plan", str(TASK), "--resolution", "36,36", "--json"], server.cache, tmp_path)
    assert as_json.returncode == 0
    assert _comparable(json.loads(as_json.stdout)) == _comparable(b)  # stdout holds only the JSON


def test_bad_input_served_is_the_same_one_line_error(server, tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("object: builtin:l_bracket\n")
    run = _run(["plan", "bad.yaml"], server.cache, tmp_path)  # relative to the client's folder
    alone = _run(["plan", "bad.yaml"], server.cache, tmp_path, REGRASP_NO_SERVER="1")
    assert run.returncode == alone.returncode == 2
    assert run.stderr == alone.stderr and "table: required key missing" in run.stderr
    assert "Traceback" not in run.stderr


def test_ctrl_c_at_the_client_interrupts_the_served_command(server, tmp_path: Path) -> None:
    args = ["map", str(TASK), "--resolution", "720,720", "--table-point", "0.51,0.0,0.35", "--out", "m"]
    proc = subprocess.Popen(
        [str(REGRASP), *args],
        env=_env(server.cache),
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=sigint_as_at_a_terminal,
    )
    err = bytearray()
    assert proc.stderr is not None
    while chunk := proc.stderr.read1(4096):  # wait for the bar: the cells are being computed
        err += chunk
        if b"map:" in err:
            break
    assert proc.poll() is None, err.decode()
    # a second client meanwhile waits for its turn, and says so
    second = subprocess.Popen(
        [str(REGRASP), "inspect", str(TASK)],
        env=_env(server.cache),
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    busy = threading.Event()
    second_err: list[str] = []

    def read_second() -> None:
        assert second.stderr is not None
        for line in second.stderr:
            second_err.append(line)
            if "waiting for the serving process (busy)" in line:
                busy.set()

    reader = threading.Thread(target=read_second, daemon=True)
    reader.start()
    assert busy.wait(TIMEOUT_S) and proc.poll() is None, "".join(second_err)
    proc.send_signal(signal.SIGINT)
    out, rest = proc.communicate(timeout=TIMEOUT_S)
    err += rest
    lines = [line for line in err.decode().replace("\r", "\n").splitlines() if line.strip()]
    assert proc.returncode == 130, err.decode()[-2000:]
    assert lines[-1] == "regrasp: interrupted"
    assert b"feasible" not in out and not (tmp_path / "m").exists()
    # the server goes on serving: the waiting client gets its turn
    assert second.stdout is not None
    second_out = second.stdout.read()
    assert second.wait(timeout=TIMEOUT_S) == 0
    reader.join(timeout=TIMEOUT_S)
    assert "grasp classes" in second_out.lower(), "".join(second_err)


def test_a_second_server_for_the_same_folder_is_refused(server) -> None:
    run = subprocess.run(
        [str(REGRASP), "serve"], env=_env(server.cache), capture_output=True, text=True, timeout=TIMEOUT_S
    )
    assert run.returncode == 2
    assert "another `regrasp serve` already serves" in run.stderr


def test_a_client_with_other_jax_settings_runs_alone_and_the_server_stops(server, tmp_path: Path) -> None:
    # last in the module: it stops the server
    served_before = server.served()
    run = _run(["inspect", str(TASK)], server.cache, tmp_path, JAX_ENABLE_X64="1")
    assert run.returncode == 0, run.stderr
    server.proc.wait(timeout=TIMEOUT_S)
    assert server.served() == served_before
    assert any("another package source or JAX settings: stopping" in line for line in server.lines)


def test_an_idle_server_stops_and_takes_its_socket_away(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    srv = _Server(cache, idle_timeout_min=0.02)  # 1.2 s
    assert srv.proc.wait(timeout=TIMEOUT_S) == 0
    assert any("idle for 0.02 min: stopping" in line for line in srv.lines), srv.lines
    assert not serve.socket_path(cache).exists()
    assert serve.forward(["inspect", str(TASK)], cache) is None  # a client then runs the command itself
