"""The on-disk cache: concurrent writers, damaged entries, atomic files (see also tests/test_maps.py)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from regrasp_jax.files import atomic_write_bytes, load_npz, save_npz

REPO = Path(__file__).resolve().parent.parent

_WRITER = """
import os, sys, numpy as np, jax.numpy as jnp
from pathlib import Path
from regrasp_jax.task import load_task
from regrasp_jax.model import load_model
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps import store
model = load_model(load_task(sys.argv[1]))
mm = mtypes.map_model(model)
fmap, hit = store.cached_map(
    mm, mtypes.layout_of(model, jnp.float32), 12, 12, cache_dir=Path(os.environ["REGRASP_CACHE_DIR"]), progress=False
)
np.save(sys.argv[2], fmap.rejected_by, allow_pickle=False)
"""


def test_two_processes_writing_the_same_entry_leave_a_good_one(tmp_path) -> None:
    env = {"REGRASP_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    task = str(REPO / "scripts" / "tasks" / "l_bracket_grasp.yaml")
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", textwrap.dedent(_WRITER), task, str(tmp_path / f"out{k}.npy")],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for k in range(2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err.decode()[-2000:]
    a, b = (np.load(tmp_path / f"out{k}.npy", allow_pickle=False) for k in range(2))
    np.testing.assert_array_equal(a, b)
    entries = list((tmp_path / "cache" / "maps").glob("*.npz"))
    assert len(entries) == 1, entries
    assert not list((tmp_path / "cache" / "maps").glob(".*")), "no temporary file left behind"
    with np.load(entries[0], allow_pickle=False) as d:
        np.testing.assert_array_equal(d["rejected_by"], a)


def test_truncated_entry_is_a_miss_not_a_crash(tmp_path) -> None:
    path = tmp_path / "entry.npz"
    save_npz(path, {"x": np.arange(1000)}, key="k")
    data = path.read_bytes()
    for cut in (0, 10, len(data) // 2, len(data) - 1):
        path.write_bytes(data[:cut])
        assert load_npz(path, key="k") is None
    save_npz(path, {"x": np.arange(1000)}, key="k")
    assert load_npz(path, key="other") is None  # written for another key: stale
    np.testing.assert_array_equal(load_npz(path, key="k")["x"], np.arange(1000))


def test_atomic_write_replaces_whole_files_only(tmp_path) -> None:
    path = tmp_path / "out" / "plan.json"
    atomic_write_bytes(path, b"first")
    atomic_write_bytes(path, b"second, longer")
    assert path.read_bytes() == b"second, longer"
    assert [p.name for p in path.parent.iterdir()] == ["plan.json"]


_COMPILER_CACHE = """
import json, os, sys, time
import jax, jax.numpy as jnp
from regrasp_jax.apps.cli import start_compilation_cache
folder = start_compilation_cache()
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)  # cache even this tiny kernel
t0 = time.perf_counter()
jax.jit(lambda x: jnp.sin(x) * 2.0 + jnp.cos(x)).lower(jnp.zeros(7)).compile()
print(json.dumps({"folder": str(folder) if folder else None, "config": jax.config.jax_compilation_cache_dir}))
"""


def test_compilation_cache_goes_to_the_cache_folder_and_respects_no_cache(tmp_path) -> None:
    """The CLI's compilation cache: JAX's compiled programs under $REGRASP_CACHE_DIR/xla; off with REGRASP_NO_CACHE."""
    base = {"REGRASP_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}

    def run(**extra: str) -> dict:
        out = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(_COMPILER_CACHE)],
            cwd=REPO,
            env={**base, **extra},
            capture_output=True,
            text=True,
            timeout=300,
            check=True,
        )
        return json.loads(out.stdout.strip().splitlines()[-1])

    on = run()
    assert on["folder"] == on["config"] == str(tmp_path / "cache" / "xla")
    entries = list((tmp_path / "cache" / "xla").iterdir())
    assert entries, "the compiled program is written to the cache folder"
    run()  # a second process finds it (and adds nothing new for the same program)
    assert sorted(p.name for p in (tmp_path / "cache" / "xla").iterdir() if "cache" in p.name) == sorted(
        p.name for p in entries if "cache" in p.name
    )
    off = run(REGRASP_NO_CACHE="1")
    assert off["folder"] is None and off["config"] is None
