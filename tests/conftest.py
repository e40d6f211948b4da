"""Strict JAX for every test: float64 (precision matters for FK/IK oracles), rank promotion raises."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
# a `regrasp serve` the developer left running must not answer the suite's commands
# (tests/test_serve.py starts its own, for a cache folder of its own)
os.environ["REGRASP_NO_SERVER"] = "1"

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

# The test session keeps ONE persistent compilation cache for all its processes: the many tests that
# solve the same example task from scratch (a new model each time, the same programs) load its kernels
# instead of compiling them again, on every pytest-xdist worker and in the notebooks' kernels
# (tests/test_notebooks.py). The controlling process makes the folder before it starts the workers,
# which inherit its environment. The CLI called in-process does not move it to each test's cache
# folder; the tests that run `regrasp` in processes of their own start without it (tests/commands.py),
# and tests/test_cache.py checks that behaviour.
import atexit  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402

import regrasp_jax.maps.driver as _driver  # noqa: E402

if "REGRASP_TEST_XLA" not in os.environ:
    os.environ["REGRASP_TEST_XLA"] = tempfile.mkdtemp(prefix="regrasp-tests-xla-")
    atexit.register(shutil.rmtree, os.environ["REGRASP_TEST_XLA"], ignore_errors=True)
SESSION_XLA = Path(os.environ["REGRASP_TEST_XLA"])
# No size limit: with one, JAX locks the folder and keeps an access time per entry, and an entry that
# a process without the limit wrote (the sweep's dask workers, tests/test_sweep.py) then fails every
# later write. An entry read while another process writes it is a cache error: recompiled, not wrong.
_driver.enable_compilation_cache(SESSION_XLA)
_driver.enable_compilation_cache = lambda folder: folder


# One L-bracket model for the map tests: sharing it shares its compiled kernels across test files.
import pytest  # noqa: E402

from regrasp_jax.maps import types as mtypes  # noqa: E402
from regrasp_jax.model import load_model  # noqa: E402
from regrasp_jax.task import load_task  # noqa: E402

L_BRACKET_TASK = (
    Path(__file__).resolve().parent.parent / "regrasp_jax" / "data" / "tasks" / "l_bracket_grasp.yaml"
)


@pytest.fixture(scope="session")
def model():
    """The L-bracket task's model (part, classes, gripper, PUMA 560)."""
    return load_model(load_task(L_BRACKET_TASK))


@pytest.fixture(scope="session")
def mm(model):
    """Its static map arrays."""
    return mtypes.map_model(model)


@pytest.fixture(scope="session")
def layout(model):
    """Its layout, float64."""
    import jax.numpy as jnp

    return mtypes.layout_of(model, jnp.float64)


@pytest.fixture(scope="session")
def fmap36(model, mm):
    """Its float32 map at 36 × 36 (the pictures' tests draw it)."""
    import jax.numpy as jnp

    from regrasp_jax.maps import grid

    # The map kernels broadcast implicitly (see tests/test_feasibility.py); the pictures do not.
    with jax.numpy_rank_promotion("allow"):
        return grid.compute_map(mm, mtypes.layout_of(model, jnp.float32), 36, 36, progress=False)
