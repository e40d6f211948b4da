"""A real browser for the explorer's tests and the README's picture: headless Chromium, run as a program.

It lives beside the tests, not in the package: the package never starts another program.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import websockets.sync.client


def find_chromium() -> str | None:
    """The path of a Chromium browser on this machine, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def new_client_of(server: Any) -> Callable[[], bool]:
    """A ``ready`` for `browser_screenshot`: whether the viser ``server`` has one client more than now."""
    before = len(server.get_clients())
    return lambda: len(server.get_clients()) > before


def browser_screenshot(
    url: str,
    out: Path,
    *,
    size: tuple[int, int] = (1400, 860),
    settle_s: float = 1.5,
    settle_timeout: float = 60.0,
    ready: Callable[[], bool] | None = None,
    chromium: str | None = None,
    timeout: float = 180.0,
) -> Path:
    """Load ``url`` in headless Chromium (software WebGL) and save a PNG screenshot at ``out``.

    The picture is taken in real time, through the DevTools protocol, once ``ready()`` holds (e.g. the
    server has the page as a client) and two pictures ``settle_s`` s apart are the same: the page has
    all its messages and has drawn them, however slow the machine (after ``settle_timeout`` s it is
    taken as it is). Chromium's own ``--screenshot`` waits a budget of virtual time instead, which a
    busy machine's page can spend before its messages come. Raises FileNotFoundError without a
    Chromium, TimeoutError when Chromium or the page does not start within ``timeout`` s.
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("no Chromium found (install the Debian package `chromium`)")
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    deadline = time.monotonic() + timeout
    # its helper processes may still write the profile for a moment after it exits
    with tempfile.TemporaryDirectory(prefix="regrasp-chromium-", ignore_cleanup_errors=True) as profile:
        cmd = [
            exe,
            "--headless",
            "--no-sandbox",  # root in containers; the page is our own localhost server
            "--disable-gpu-sandbox",
            "--use-gl=angle",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            "--no-first-run",
            "--remote-debugging-address=127.0.0.1",
            "--remote-debugging-port=0",  # Chromium writes the port it took to DevToolsActivePort
            f"--user-data-dir={profile}",
            f"--window-size={size[0]},{size[1]}",
            "about:blank",
        ]
        # its log goes to a file: a pipe nobody reads while it runs could fill and stop it
        log = tempfile.TemporaryFile(mode="w+")
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log, text=True)
        try:
            port = _devtools_port(Path(profile) / "DevToolsActivePort", proc, log, deadline)
            with _Page(port, deadline) as page:
                page.call("Page.enable")
                page.call(  # the page's viewport itself, not a window with a frame around it
                    "Emulation.setDeviceMetricsOverride",
                    width=size[0],
                    height=size[1],
                    deviceScaleFactor=1,
                    mobile=False,
                )
                page.call("Page.navigate", url=url)
                page.wait_for("Page.loadEventFired")  # until then the page is being swapped in
                while ready is not None and not ready():
                    _check_time(deadline, "the page did not connect")
                    time.sleep(0.2)
                shot = page.screenshot()
                # a page that never stops (an animation) is pictured as it is after settle_timeout s
                settled_by = min(deadline - 30.0, time.monotonic() + settle_timeout)
                while time.monotonic() < settled_by:
                    time.sleep(settle_s)
                    again = page.screenshot()
                    if again == shot:
                        break
                    shot = again
        finally:
            proc.terminate()  # lets it stop its renderer and GPU processes too
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()
    out.write_bytes(shot)
    return out


def _check_time(deadline: float, what: str) -> None:
    if time.monotonic() > deadline:
        raise TimeoutError(f"chromium: {what} before the timeout")


def _devtools_port(path: Path, proc: subprocess.Popen[str], log: IO[str], deadline: float) -> int:
    while not (path.is_file() and path.read_text().strip()):
        if proc.poll() is not None:
            log.seek(0)
            raise RuntimeError(f"chromium exited ({proc.returncode}): {log.read()[-800:]}")
        _check_time(deadline, "started no DevTools server")
        time.sleep(0.1)
    return int(path.read_text().split()[0])


class _Page:
    """A DevTools session on the browser's first page (requests answered in order)."""

    def __init__(self, port: int, deadline: float) -> None:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as reply:
            targets = json.load(reply)
        page = next(t for t in targets if t.get("type") == "page")
        self._ws = websockets.sync.client.connect(page["webSocketDebuggerUrl"], max_size=None)
        self._deadline = deadline
        self._id = 0
        self._events: list[str] = []  # the events that came while we waited for an answer

    def __enter__(self) -> _Page:
        return self

    def __exit__(self, *exc: object) -> None:
        self._ws.close()

    def _next(self, what: str) -> dict[str, Any]:
        left = self._deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"chromium: no {what} before the timeout")
        message: dict[str, Any] = json.loads(self._ws.recv(timeout=left))
        if "method" in message:
            self._events.append(message["method"])
        return message

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            message = self._next(f"answer to {method}")
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"chromium: {method}: {message['error']}")
                return message.get("result", {})

    def wait_for(self, event: str) -> None:
        while event not in self._events:
            self._next(event)

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
