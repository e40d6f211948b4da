"""Every notebook runs top to bottom (jupytext percent scripts in notebooks/, executed with nbclient)."""

from __future__ import annotations

import os
from pathlib import Path

import jupytext
import nbclient
import pytest

from regrasp_jax.maps.driver import XLA_CACHE_MIN_COMPILE_S

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.py"))


def test_there_are_notebooks() -> None:
    assert len(NOTEBOOKS) >= 1


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    nb = jupytext.read(path)
    if not os.environ.get("REGRASP_CACHE_DIR"):
        monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    # the kernel (a process of its own, started with this environment) loads the programs the suite's
    # other processes compiled, from the session's compilation cache (tests/conftest.py)
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", os.environ["REGRASP_TEST_XLA"])
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(XLA_CACHE_MIN_COMPILE_S))
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.output_type == "error"
    ]
    assert not errors
