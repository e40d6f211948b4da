"""Traced kernels kept on disk (`maps.persist`): a loaded kernel computes what a traced one does, and any
change of the model, the arguments' shapes or what a kernel closes over gives another entry."""

from __future__ import annotations

import dataclasses
import gc

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import regrasp_jax as rj
from regrasp_jax.maps import driver, grid, persist
from regrasp_jax.maps import types as mtypes
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task
from tests.conftest import L_BRACKET_TASK


@pytest.fixture
def folder(tmp_path):
    """A kernel folder of this test's own (the session's is put back afterwards)."""
    before = persist.folder()
    persist.set_folder(tmp_path / "traced")
    yield tmp_path / "traced"
    persist.set_folder(before)


def test_fingerprints_follow_content_and_refuse_what_is_not_data() -> None:
    @dataclasses.dataclass(frozen=True)
    class Box:
        half: np.ndarray
        name: str

    a = Box(np.array([0.1, 0.2, 0.3]), "b")
    assert persist.fingerprint(a) == persist.fingerprint(Box(np.array([0.1, 0.2, 0.3]), "b"))
    assert persist.fingerprint(a) != persist.fingerprint(Box(np.array([0.1, 0.2, 0.30000001]), "b"))
    assert persist.fingerprint(a) != persist.fingerprint(Box(np.array([0.1, 0.2, 0.3], np.float32), "b"))
    assert persist.fingerprint(a) != persist.fingerprint(Box(np.array([0.1, 0.2, 0.3]), "c"))
    assert persist.fingerprint(a, skip=("name",)) == persist.fingerprint(Box(a.half, "c"), skip=("name",))
    with pytest.raises(TypeError):
        persist.fingerprint([lambda: 0])


def test_a_loaded_kernel_equals_the_traced_one(folder) -> None:
    x = jnp.linspace(0.0, 1.0, 7)

    def f(tree):
        return jnp.sin(tree["a"]) * tree["b"], jnp.cumsum(tree["a"])

    first = persist.StoredKernel("f", f, "digest", None)
    want = first({"a": x, "b": 2.0})
    assert (first.exported, first.loaded) == (1, 0)
    second = persist.StoredKernel("f", f, "digest", None)  # a new process, in effect
    got = second({"a": x, "b": 2.0})
    assert (second.exported, second.loaded) == (0, 1)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_array_equal(np.asarray(w), np.asarray(g))
    compiled = second.lower({"a": x, "b": 2.0}).compile()  # the background-compile path
    np.testing.assert_array_equal(np.asarray(compiled({"a": x, "b": 2.0})[1]), np.asarray(want[1]))
    # another model, other shapes: entries of their own
    other = persist.StoredKernel("f", f, "another digest", None)
    other({"a": x, "b": 2.0})
    other({"a": jnp.linspace(0.0, 1.0, 8), "b": 2.0})
    assert (other.exported, other.loaded) == (2, 0)
    # a damaged entry is exported again, never read as a kernel
    for path in folder.iterdir():
        path.write_bytes(b"not an export")
    again = persist.StoredKernel("f", f, "digest", None)
    np.testing.assert_array_equal(np.asarray(again({"a": x, "b": 2.0})[0]), np.asarray(want[0]))
    assert again.exported == 1


def test_without_a_folder_or_a_digest_nothing_is_written(tmp_path) -> None:
    before = persist.folder()
    persist.set_folder(None)
    try:
        k = persist.StoredKernel("g", jnp.cos, "digest", None)
        k(jnp.ones(3))
        assert (k.exported, k.loaded) == (0, 0)
    finally:
        persist.set_folder(before)
    persist.set_folder(tmp_path)
    try:
        k = persist.StoredKernel("g", jnp.cos, None, None)
        k(jnp.ones(3))
        assert (k.exported, k.loaded) == (0, 0) and not any(tmp_path.iterdir())
    finally:
        persist.set_folder(before)


# A clearance no other test uses: models of equal content share one kernel cache, and other tests keep
# the L-bracket's model alive (conftest), so these tests' models must be of a content of their own.
OWN_CLEARANCE = 0.0012345


def _fresh(task=None, clearance: float = OWN_CLEARANCE):
    model = load_model(task or load_task(L_BRACKET_TASK))
    mm = dataclasses.replace(mtypes.map_model(model), clearance=clearance)
    return mm, mtypes.layout_of(model, jnp.float32)


def test_a_new_model_of_the_same_task_loads_the_map_kernels_and_gets_the_same_map(folder) -> None:
    mm1, layout1 = _fresh()
    first = grid.compute_map(mm1, layout1, 12, 24, progress=False)
    assert driver.kernels_for(mm1).kernel("cells").exported == 1
    del mm1
    driver.forget_kernels()
    gc.collect()  # as in a new process: no live model shares its kernels
    mm2, layout2 = _fresh()
    second = grid.compute_map(mm2, layout2, 12, 24, progress=False)
    cells = driver.kernels_for(mm2).kernel("cells")
    assert (cells.exported, cells.loaded) == (0, 1)
    np.testing.assert_array_equal(first.rejected_by, second.rejected_by)
    np.testing.assert_array_equal(first.branch, second.branch)
    # a model that differs in one number traces its own kernels
    mm3 = dataclasses.replace(mm2, clearance=mm2.clearance + 1e-3)
    grid.compute_map(mm3, layout2, 12, 24, progress=False)
    assert driver.kernels_for(mm3).kernel("cells").exported == 1


def test_models_of_equal_content_share_their_kernels_and_others_do_not() -> None:
    mm1, _ = _fresh(clearance=0.0023456)
    mm2, _ = _fresh(load_task(L_BRACKET_TASK, table_point="0.6,0.05,0.3"), clearance=0.0023456)  # a query
    assert driver.model_digest(mm1) == driver.model_digest(mm2)
    assert driver.kernels_for(mm1) is driver.kernels_for(mm2)
    for changed in (
        dataclasses.replace(mm1, clearance=mm1.clearance * 2),
        dataclasses.replace(mm1, widths=mm1.widths + 1e-4),
        dataclasses.replace(mm1, table_size=mm1.table_size * 2),
    ):
        assert driver.model_digest(changed) != driver.model_digest(mm1)
        assert driver.kernels_for(changed) is not driver.kernels_for(mm1)
    # the part's contact regions come from the mesh and the gripper: another gripper, another digest
    other = dataclasses.replace(
        mm1,
        model=dataclasses.replace(
            mm1.model, gripper=dataclasses.replace(mm1.model.gripper, min_contact_area=1.0)
        ),
    )
    assert driver.model_digest(other) != driver.model_digest(mm1)


def test_a_situation_map_is_computed_once_per_model_and_situation(folder) -> None:
    task = load_task(rj.example_task("l_bracket_fig1"), resolution="12,24")
    mm, layout = _fresh(task, clearance=0.0034567)
    theta = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    first = grid.situation_map(mm, layout, task.start.pick, theta)
    name = f"situation_{len(task.start.pick.obstacles)}_float32"
    assert driver.kernels_for(mm).kernel(name).exported == 1
    again = grid.situation_map(mm, layout, task.start.pick, theta)
    assert np.shares_memory(first.codes, again.codes)  # the kept result, not a second evaluation
    assert len(list(folder.glob("situation-*.npz"))) == 1
    # another robot base is another situation map
    moved = dataclasses.replace(layout, T_world_root=layout.T_world_root.at[0, 3].add(0.05))
    grid.situation_map(mm, moved, task.start.pick, theta)
    assert len(list(folder.glob("situation-*.npz"))) == 2


def test_kernels_on_several_devices_are_not_stored(folder, monkeypatch) -> None:
    monkeypatch.setattr(jax, "device_count", lambda: 2)
    k = persist.StoredKernel("h", jnp.sin, "digest", None)
    k(jnp.ones(3))
    assert (k.exported, k.loaded) == (0, 0)


def test_batches_are_padded_to_a_few_shapes() -> None:
    assert [driver.bucket(n) for n in (0, 1, 8, 9, 3600, 4096, 4097)] == [8, 8, 8, 16, 4096, 4096, 8192]
    x = np.arange(5)
    np.testing.assert_array_equal(driver.padded(x, 8), [0, 1, 2, 3, 4, 0, 0, 0])
    assert driver.padded(x, 5) is x
