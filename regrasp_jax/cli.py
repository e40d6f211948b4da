"""The ``regrasp`` command."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    print("regrasp: under construction", file=sys.stderr)
    return 1
