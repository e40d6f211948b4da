"""What the tests that run the ``regrasp`` command in processes of their own share."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

REGRASP = Path(sys.executable).with_name("regrasp")
TIMEOUT_S = 600  # for safety only: no assertion is about time


def command_env(cache: Path, *, server: bool = False, **extra: str) -> dict[str, str]:
    """The environment of a ``regrasp`` process on the cache folder ``cache``: none of the developer's
    cache, debug or compilation-cache switches; with ``server``, a running ``regrasp serve`` may answer
    (the suite otherwise sets ``REGRASP_NO_SERVER``); ``extra`` variables last."""
    env = {**os.environ, "REGRASP_CACHE_DIR": str(cache)}
    for name in ("REGRASP_NO_CACHE", "REGRASP_DEBUG", "JAX_COMPILATION_CACHE_DIR") + (
        ("REGRASP_NO_SERVER",) if server else ()
    ):
        env.pop(name, None)
    return {**env, **extra}


def sigint_as_at_a_terminal() -> None:
    """SIGINT to its default in the child: a suite started in the background (``cmd &`` in a script)
    inherits SIGINT ignored, and Python then leaves it ignored, as a user's nohup'd run wants."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
