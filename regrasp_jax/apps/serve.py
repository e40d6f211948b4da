"""``regrasp serve``: one process that keeps JAX, the parsed models and the compiled kernels loaded.

A fresh ``regrasp`` process spends most of a warm run importing JAX and trimesh and loading compiled
programs (docs/cli.md, "A serving process"). While ``regrasp serve`` runs, the commands in `SERVED`
send their command line to it over a Unix socket instead, and it runs them in its own process, one at
a time, with the client's working folder and ``REGRASP_*`` variables; their stdout and stderr stream
back to the client, and Ctrl-C or SIGTERM at the client interrupt the command as they would in a
process of its own (exit 130, nothing half-written). The answers are the same: the serving process
runs the same `apps.cli.main`.

A client uses the process only when it serves the same cache folder (the socket's name is derived
from it), runs the same package source, and sees the same ``JAX_*`` and ``XLA_*`` variables; else it
runs the command itself. ``REGRASP_NO_SERVER=1`` makes every client run in its own process.

This module imports nothing heavy at the top: the client side runs before any JAX is loaded.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

SERVED = frozenset({"demo", "inspect", "map", "plan", "show", "layout"})
PROTOCOL = 1
IDLE_TIMEOUT_MIN = 60.0
BUSY_NOTICE_S = 1.0  # a client waiting longer than this for a busy server says so


def socket_path(cache_dir: Path) -> Path:
    """The socket of the process serving ``cache_dir`` (short: a Unix socket path has ~100 bytes)."""
    key = hashlib.sha256(str(Path(cache_dir).expanduser().resolve()).encode()).hexdigest()[:16]
    base = os.environ.get("XDG_RUNTIME_DIR") or ""
    if not (os.path.isdir(base) and os.access(base, os.W_OK)):  # unset, or left by another session
        base = tempfile.gettempdir()
    return Path(base) / f"regrasp-{os.getuid()}-{key}.sock"


def environment_key() -> dict[str, str]:
    """What must match between a client and the server: the package's source and JAX's variables."""
    from regrasp_jax.resources import package_source_hash

    key = {"protocol": str(PROTOCOL), "source": package_source_hash(), "python": sys.version}
    key.update({k: v for k, v in os.environ.items() if k.startswith(("JAX_", "XLA_"))})
    return key


def _connect(path: Path) -> socket.socket | None:
    """A connection to the process listening on ``path``; None when none does (no socket, or one left
    by a process that died)."""
    if not path.exists():
        return None
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(str(path))
    except OSError:
        conn.close()
        return None
    return conn


def _send(conn: socket.socket, **frame: Any) -> None:
    conn.sendall((json.dumps(frame) + "\n").encode())


def _frames(conn: socket.socket) -> Iterator[dict[str, Any]]:
    """The newline-delimited JSON frames read from ``conn`` until it closes."""
    buffer = b""
    while chunk := conn.recv(65536):
        buffer += chunk
        while b"\n" in buffer:
            line, buffer = buffer.split(b"\n", 1)
            yield json.loads(line)


# ------------------------------------------------------------------------------------- the client


def forward(argv: Sequence[str], cache_dir: Path) -> int | None:
    """Run ``argv`` in the process serving ``cache_dir``; its exit code, or None when none will.

    None: no process serves this cache folder, it runs another package source or JAX settings (it
    then stops itself), or ``REGRASP_NO_SERVER=1``; the caller runs the command itself.
    """
    if os.environ.get("REGRASP_NO_SERVER") == "1":
        return None
    conn = _connect(socket_path(cache_dir))
    if conn is None:
        return None
    with conn:
        columns = os.get_terminal_size(sys.stderr.fileno()).columns if sys.stderr.isatty() else None
        env = {k: v for k, v in os.environ.items() if k.startswith("REGRASP_")}
        if columns:
            env["COLUMNS"] = str(columns)
        request = {
            "argv": list(argv),
            "cwd": os.getcwd(),
            "env": env,
            "tty": [sys.stdout.isatty(), sys.stderr.isatty()],
            "key": environment_key(),
        }
        try:
            _send(conn, **request)
        except OSError:
            return None
        return _follow(conn)


def _follow(conn: socket.socket) -> int | None:
    """Copy the server's output frames to our stdout and stderr; relay our signals; the exit code."""
    waiting = threading.Timer(
        BUSY_NOTICE_S, lambda: print("regrasp: waiting for the serving process (busy)", file=sys.stderr)
    )
    waiting.daemon = True
    waiting.start()
    accepted = False

    def relay(signum: int, frame: Any) -> None:
        if not accepted:  # not started there yet: stop here, as the command would have
            raise KeyboardInterrupt
        with contextlib.suppress(OSError):
            _send(conn, signal=signal.Signals(signum).name)

    previous = {s: signal.signal(s, relay) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for frame in _frames(conn):
            if "accepted" in frame:
                waiting.cancel()
                if not frame["accepted"]:
                    return None
                accepted = True
            elif "out" in frame:
                sys.stdout.write(frame["out"])
                sys.stdout.flush()
            elif "err" in frame:
                sys.stderr.write(frame["err"])
                sys.stderr.flush()
            elif "exit" in frame:
                return int(frame["exit"])
    except KeyboardInterrupt:
        print("regrasp: interrupted", file=sys.stderr)
        return 130
    finally:
        waiting.cancel()
        for s, handler in previous.items():
            signal.signal(s, handler)
    if not accepted:
        return None
    print("regrasp: `regrasp serve` ended during the command; run it again", file=sys.stderr)
    return 1


# ------------------------------------------------------------------------------------- the server


class _Stream(io.TextIOBase):
    """A text stream whose writes go to the client as frames of one kind (``out`` or ``err``)."""

    def __init__(self, conn: socket.socket, kind: str, tty: bool) -> None:
        self._conn, self._kind, self._tty = conn, kind, tty
        self.lost = False

    def write(self, text: str) -> int:
        if text and not self.lost:
            try:
                _send(self._conn, **{self._kind: text})
            except OSError:  # the client is gone: the command is interrupted by the watcher
                self.lost = True
        return len(text)

    def isatty(self) -> bool:
        return self._tty

    @property
    def encoding(self) -> str:  # type: ignore[override]
        return "utf-8"


class _Watcher:
    """Reads the client's frames while a command runs, and interrupts the command on its signal or exit."""

    def __init__(self, frames: Iterator[dict[str, Any]]) -> None:
        self._frames = frames  # the connection's reader, with whatever it has read past the request
        self._lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _interrupt(self, signum: int) -> None:
        import _thread

        with self._lock:
            if self._running:
                _thread.interrupt_main(signal.Signals(signum))

    def _watch(self) -> None:
        try:
            for frame in self._frames:
                name = frame.get("signal")
                if name in ("SIGINT", "SIGTERM"):
                    self._interrupt(int(getattr(signal, name)))
        except (OSError, ValueError):
            pass
        self._interrupt(signal.SIGINT)  # the client went away: nobody waits for the answer

    def done(self) -> None:
        with self._lock:
            self._running = False


def _clients_variable(name: str) -> bool:
    """Whether an environment variable is one a command takes from its client."""
    return name.startswith("REGRASP_") or name == "COLUMNS"


@contextlib.contextmanager
def _as_the_client(request: dict[str, Any], conn: socket.socket) -> Iterator[None]:
    """The client's folder, ``REGRASP_*`` variables, terminal width and streams, for one command."""
    saved_cwd = os.getcwd()
    saved_env = {k: v for k, v in os.environ.items() if _clients_variable(k)}
    out_tty, err_tty = request.get("tty", [False, False])
    try:
        os.chdir(request["cwd"])
        for k in saved_env:
            del os.environ[k]
        os.environ.update({k: str(v) for k, v in request.get("env", {}).items()})
        with (
            contextlib.redirect_stdout(_Stream(conn, "out", bool(out_tty))),
            contextlib.redirect_stderr(_Stream(conn, "err", bool(err_tty))),
        ):
            yield
    finally:
        os.chdir(saved_cwd)
        for k in [k for k in os.environ if _clients_variable(k)]:
            del os.environ[k]
        os.environ.update(saved_env)


def _handle(conn: socket.socket, run: Callable[[list[str]], int], key: dict[str, str]) -> bool | None:
    """Serve one connection: True when a command ran, None when none did, False to stop serving.

    False: the client runs another package source or JAX settings. None: a probe, or a client that
    went away while it waited.
    """
    frames = _frames(conn)
    try:
        request = next(frames)
    except (StopIteration, OSError, ValueError):
        return None
    if request.get("key") != key:
        with contextlib.suppress(OSError):
            _send(conn, accepted=False)
        print("regrasp serve: a client runs another package source or JAX settings: stopping", flush=True)
        return False
    try:
        _send(conn, accepted=True)
    except OSError:  # the client stopped while it waited
        return None
    watcher = _Watcher(frames)
    code: int | None = None
    try:
        try:
            with _as_the_client(request, conn):
                code = run(list(request["argv"]))
        finally:
            watcher.done()
    except KeyboardInterrupt:  # a signal relayed just as the command ended (it has its own handling)
        code = 130 if code is None else code
    with contextlib.suppress(OSError):
        _send(conn, exit=code)
    return True


def _warm_up() -> None:
    """Import what the served commands need, so that the first command does not wait for it."""
    import matplotlib

    matplotlib.use("Agg")
    import regrasp_jax.apps.viz
    import regrasp_jax.planning.pipeline  # noqa: F401


def serve(
    cache_dir: Path, run: Callable[[list[str]], int], *, idle_timeout_min: float = IDLE_TIMEOUT_MIN
) -> int:
    """Serve the commands of clients with ``cache_dir`` until idle for ``idle_timeout_min`` (0: never).

    ``run``: runs one command line in this process and returns its exit code (`apps.cli.main`).
    Returns 0 when it stops (idle, a client of another version, SIGTERM or Ctrl-C), 2 when another
    process already serves the folder.
    """
    path = socket_path(cache_dir)
    probe = _connect(path)
    if probe is not None:
        probe.close()
        print(
            f"regrasp serve: error: {path}: another `regrasp serve` already serves {cache_dir}",
            file=sys.stderr,
        )
        return 2
    with contextlib.suppress(FileNotFoundError):
        path.unlink()  # left by a process that died
    _warm_up()
    key = environment_key()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    old_umask = os.umask(0o177)  # the socket is this user's only
    try:
        listener.bind(str(path))
    finally:
        os.umask(old_umask)
    listener.listen(16)
    listener.settimeout(idle_timeout_min * 60 if idle_timeout_min > 0 else None)

    def on_sigterm(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    # a relayed Ctrl-C must reach the command even where this process was started with SIGINT ignored
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    print(f"regrasp serve: serving {cache_dir} on {path} (pid {os.getpid()}); Ctrl-C stops it", flush=True)
    try:
        while True:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                print(f"regrasp serve: idle for {idle_timeout_min:g} min: stopping", flush=True)
                break
            with conn:
                started = time.perf_counter()
                served = _handle(conn, run, key)
            if served is False:
                break
            if served:
                print(f"regrasp serve: served in {time.perf_counter() - started:.2f} s", flush=True)
    except KeyboardInterrupt:
        print("regrasp serve: stopped", flush=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        listener.close()
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    return 0
