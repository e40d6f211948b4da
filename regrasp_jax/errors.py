"""The one exception type users see for bad input."""

from __future__ import annotations

from pathlib import Path


class RegraspInputError(ValueError):
    """Bad input: names the file (when there is one), what is wrong and, where known, the fix.

    The CLI prints ``str(error)`` as one line on stderr and exits with code 2.
    """

    def __init__(self, problem: str, *, file: str | Path | None = None, fix: str | None = None):
        self.file = None if file is None else str(file)
        self.problem = problem
        self.fix = fix
        parts = [f"{self.file}: {problem}" if self.file else problem]
        if fix:
            parts.append(f"fix: {fix}")
        super().__init__(" — ".join(parts))


def require_file(path: Path, what: str, fix: str) -> Path:
    """``path`` when it is a file; else the `RegraspInputError` "WHAT not found" naming it, with ``fix``."""
    if not path.is_file():
        raise RegraspInputError(f"{what} not found", file=path, fix=fix)
    return path
