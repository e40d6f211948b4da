"""Whole maps: monotonicity, exact row shortcuts, intervals, sharding, float32 vs float64, the cache.

Maps are 24 × 24 (float64, the L-bracket demo task) computed once for the module, under the suite's
strict JAX configuration (tests/conftest.py); the sharded map runs in a subprocess with the same.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import os
import re
import subprocess
import sys
import textwrap
import weakref
import zipfile
import zlib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from regrasp_jax import frames
from regrasp_jax.files import load_npz
from regrasp_jax.geometry.sdf import box_box_separation
from regrasp_jax.kinematics.robot import load_robot
from regrasp_jax.maps import driver, fused, grid, store
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.planning.intervals import grid_to_intervals
from regrasp_jax.task import Box, load_task

REPO = Path(__file__).resolve().parent.parent
TASK = REPO / "scripts/tasks/l_bracket_grasp.yaml"
FIG1_TASK = REPO / "scripts/tasks/l_bracket_fig1.yaml"  # same part, robot and gripper, with situations
N = 24  # θ and φ samples of every map here
ROUNDING_TIE = 1e-9  # m: a margin this close to zero is decided by the last bits of the arithmetic
TIE_CELLS_MAX = 100  # of 28 800 cells: ties come in short runs along φ (a capsule exactly at the clearance)
N_F32 = 36  # but the float32 / float64 comparison (more cells near a boundary)

WIDEN = 0.25  # rad added to both ends of every joint range for the wider robot
RAISED_CLEARANCE = 0.02  # m, against the default CLEARANCE of 1 mm
FAR = 50.0  # m an obstacle is moved up: beyond any reach of the arm
SHIFTED_CENTRE = (0.15, 0.10)  # m the table footprint moves from H: some rows become undecided
ZERO_MARGIN_TOL = 1e-12  # m / rad: a margin this close to 0 is decided by float64 round-off (two code paths)
# float32: ~1.2e-7 relative rounding through the ~100 operations of a cell, at the 1 m scale of the arm
F32_MARGIN_TOL = 1e-5


@pytest.fixture(scope="module")
def fmap(mm, layout):
    assert len(jax.devices()) == 1
    return grid.compute_map(mm, layout, N, N, progress=False)


@pytest.fixture(scope="module")
def shifted_layout(layout):
    return mtypes.Layout(
        layout.table_point, layout.table_center + jnp.asarray(SHIFTED_CENTRE), layout.T_world_root
    )


def _rows(mm, n=N):
    ii, jj, aa = np.meshgrid(np.arange(mm.n_grasp), np.arange(mm.n_place), np.arange(n), indexing="ij")
    return ii.ravel(), jj.ravel(), frames.grid_angles(n)[aa.ravel()]


# --------------------------------------------------------------------------------------------------
# Monotonicity.


def _widened_urdf(src: Path, dst: Path, widen: float) -> Path:
    text = src.read_text()

    def repl(m: re.Match) -> str:
        lo, hi = float(m.group(1)) - widen, float(m.group(2)) + widen
        return f'<limit lower="{lo!r}" upper="{hi!r}"'

    out, n = re.subn(r'<limit lower="([^"]+)" upper="([^"]+)"', repl, text)
    assert n == 6
    dst.write_text(out)
    return dst


def test_wider_joint_limits_never_remove_a_feasible_cell(model, fmap, layout, tmp_path):
    wide = load_robot(_widened_urdf(Path(model.robot.source), tmp_path / "wide.urdf", WIDEN))
    np.testing.assert_allclose(wide.lower, model.robot.lower - WIDEN)
    np.testing.assert_allclose(wide.upper, model.robot.upper + WIDEN)
    mm_wide = mtypes.map_model(dataclasses.replace(model, robot=wide))
    wider = grid.compute_map(mm_wide, layout, N, N, progress=False)
    lost = fmap.grid & ~wider.grid
    assert not lost.any(), np.argwhere(lost)[:5]
    assert (wider.grid & ~fmap.grid).sum() > 0  # the wider arm does reach more
    # only the arm's constraints can change: the hand verdicts are the same cells
    for code in (mtypes.HAND_OBJECT, mtypes.CONTACT_AREA, mtypes.HAND_TABLE):
        np.testing.assert_array_equal(wider.rejected_by == code, fmap.rejected_by == code)


def test_raising_the_clearance_never_adds_a_feasible_cell(model, fmap, layout):
    mm_clear = mtypes.map_model(model, clearance=RAISED_CLEARANCE)
    strict = grid.compute_map(mm_clear, layout, N, N, progress=False)
    added = strict.grid & ~fmap.grid
    assert not added.any(), np.argwhere(added)[:5]
    assert (fmap.grid & ~strict.grid).sum() > 0  # 2 cm does cost cells
    assert (strict.rejected_by == mtypes.HAND_TABLE).sum() >= (fmap.rejected_by == mtypes.HAND_TABLE).sum()


def _moved(box: Box, dz: float) -> Box:
    T = np.array(box.T_world_box, dtype=np.float64)
    T[2, 3] += dz
    return Box(np.asarray(box.size), T)


def test_moving_an_obstacle_away_never_removes_a_feasible_grasp(mm, layout):
    """Pick and destination of the paper's Figure 1: each obstacle in turn moved FAR up.

    `situation_map` gives the base verdicts; the moved variants run through one jitted
    `situation_codes` with the obstacles as arguments (one compile), padded to three boxes with a box
    FAR away, which is checked to change nothing against `situation_map` itself.
    """
    task = load_task(FIG1_TASK)
    theta = frames.grid_angles(N)
    i_flat = np.repeat(np.arange(mm.n_grasp), N).astype(np.int32)
    t_flat = np.tile(theta, mm.n_grasp)
    T_root = layout.T_world_root
    fn = jax.jit(
        jax.vmap(
            lambda a, t, T_wo, T_o, h_o: ref.situation_codes(mm, T_root, T_wo, T_o, h_o, a, t)[0],
            (0, 0, None, None, None),
        )
    )
    far_box = Box(np.array([0.01, 0.01, 0.01]), np.eye(4))
    far_box.T_world_box[:3, 3] = (0.0, 0.0, FAR)
    total_gain = 0
    for situation in (task.start.pick, task.goal.place):
        base = grid.situation_map(mm, layout, situation, theta)
        # the table plays no part at a situation (DESIGN.md): no hand-table / arm-table verdicts
        assert not np.isin(base.codes, [mtypes.HAND_TABLE, mtypes.ARM_TABLE]).any()
        assert base.ok.sum() > 0
        np.testing.assert_array_equal(base.branch[~base.ok], -1)
        part_ok = ~np.isin(base.codes, [mtypes.HAND_OBJECT, mtypes.CONTACT_AREA])

        def codes(obstacles, situation=situation, base=base, part_ok=part_ok):
            obstacles = (*obstacles, *[far_box] * (3 - len(obstacles)))
            T_o, h_o = ref.obstacle_arrays(obstacles, jnp.float64)
            T_wo = jnp.asarray(situation.T_world_object, dtype=jnp.float64)
            c = np.asarray(fn(jnp.asarray(i_flat), jnp.asarray(t_flat), T_wo, T_o, h_o)).reshape(
                base.codes.shape
            )
            return np.where(part_ok, c, base.codes)

        np.testing.assert_array_equal(codes(situation.obstacles), base.codes)
        for k in range(len(situation.obstacles)):
            obstacles = list(situation.obstacles)
            obstacles[k] = _moved(obstacles[k], FAR)
            moved_ok = codes(obstacles) == 0
            lost = base.ok & ~moved_ok
            assert not lost.any(), (k, np.argwhere(lost)[:5])
            total_gain += int((moved_ok & ~base.ok).sum())
    assert total_gain > 0  # some obstacle does block a grasp


# --------------------------------------------------------------------------------------------------
# Row shortcuts (hand vs table decided once per row) are exact.


@pytest.mark.parametrize("where", ["task", "shifted"])
def test_row_hand_table_shortcuts_agree_with_every_cell(mm, layout, shifted_layout, where):
    lay = layout if where == "task" else shifted_layout
    i, j, t = _rows(mm)
    phi = frames.grid_angles(N)
    tables = fused.fused_tables(mm)
    status = np.asarray(
        jax.jit(jax.vmap(lambda a, b, th: fused.row_hand_table(mm, tables, lay, a, b, th)))(
            jnp.asarray(i), jnp.asarray(j), jnp.asarray(t)
        )
    )
    center, half = ref.table_box(lay, mm)
    T_table = jnp.eye(4, dtype=jnp.float64).at[:3, 3].set(center)

    def per_cell(a, b, th, p):
        m = ref.cell_margins(mm, lay, a, b, th, p)["hand_table"]
        # the direct test: every hand box against the table box grown by the clearance
        T_wf = ref.T_world_object_at(mm, b, p, lay.table_point) @ ref.T_object_flange_at(
            mm, a, th, jnp.float64
        )
        T_boxes, halves = ref.hand_boxes(mm, jnp.asarray(mm.widths)[a], jnp.float64)
        sep = jax.vmap(lambda T, h: box_box_separation(T_wf @ T, h, T_table, half + mm.clearance))(
            T_boxes, halves
        )
        return m, jnp.min(sep)

    fn = jax.jit(jax.vmap(jax.vmap(per_cell, (None, None, None, 0)), (0, 0, 0, None)))
    margin, sep = (
        np.asarray(x) for x in fn(jnp.asarray(i), jnp.asarray(j), jnp.asarray(t), jnp.asarray(phi))
    )
    clear, blocked = status == fused.ROW_CLEAR, status == fused.ROW_BLOCKED
    assert clear.sum() > 0 and blocked.sum() > 0
    if where == "shifted":
        assert (status == fused.ROW_UNDECIDED).sum() > 0
    assert np.all(margin[clear] > 0) and np.all(sep[clear] > 0)
    assert np.all(margin[blocked] <= 0) and np.all(sep[blocked] <= 0)


def test_map_codes_agree_with_cell_codes_where_the_table_is_off_centre(mm, shifted_layout):
    """Undecided rows go through the per-cell hand-table test: map codes = `cell_codes` cell by cell."""
    fm = grid.compute_map(mm, shifted_layout, N, N, progress=False)
    i, j, t = _rows(mm)
    phi = frames.grid_angles(N)

    def one(a, b, th, p):
        code, _ = ref.cell_codes(mm, shifted_layout, a, b, th, p)
        m = ref.cell_margins(mm, shifted_layout, a, b, th, p)
        near = jnp.minimum(
            jnp.abs(m["hand_table"]), jnp.min(jnp.abs(jnp.concatenate([m["ik"], m["arm_table"]])))
        )
        return code, near

    fn = jax.jit(jax.vmap(jax.vmap(one, (None, None, None, 0)), (0, 0, 0, None)))
    code, near = (np.asarray(x) for x in fn(jnp.asarray(i), jnp.asarray(j), jnp.asarray(t), jnp.asarray(phi)))
    got = fm.rejected_by.reshape(-1, N)
    part_ok = ~np.isin(got, [mtypes.HAND_OBJECT, mtypes.CONTACT_AREA])
    differ = part_ok & (got != code)
    assert np.all(near[differ] < ZERO_MARGIN_TOL), [
        (r, c, got[r, c], code[r, c]) for r, c in np.argwhere(differ)[:5]
    ]
    assert differ.sum() <= 3
    assert (got == mtypes.HAND_TABLE).any() and (got == 0).any()


# --------------------------------------------------------------------------------------------------
# Intervals.


def test_intervals_rasterise_to_the_map_grid(fmap):
    grid = fmap.grid
    phi_rows = grid_to_intervals(grid)
    np.testing.assert_array_equal(phi_rows.rasterise(), grid)
    theta_rows = grid_to_intervals(np.swapaxes(grid, 2, 3))  # for every (i, j, φ_b): ϑ-intervals
    np.testing.assert_array_equal(np.swapaxes(theta_rows.rasterise(), 2, 3), grid)
    # membership of each interval set at the grid's samples, row by row
    rng = np.random.default_rng(7)
    n_i, n_j, n_t, _ = grid.shape
    for _ in range(60):
        idx = (int(rng.integers(n_i)), int(rng.integers(n_j)), int(rng.integers(n_t)))
        np.testing.assert_array_equal(phi_rows.row(idx).contains(fmap.phi), grid[idx])
    assert grid.any() and not grid.all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_intervals_of_rotated_map_rows_rasterise_back(fmap, data):
    """A map row rotated by k samples (so its runs wrap through 2π) still rasterises to itself."""
    i = data.draw(st.integers(0, fmap.shape[0] - 1))
    j = data.draw(st.integers(0, fmap.shape[1] - 1))
    k = data.draw(st.integers(0, N - 1))
    rows = np.roll(fmap.grid[i, j], k, axis=1)
    ri = grid_to_intervals(rows)
    np.testing.assert_array_equal(ri.rasterise(), rows)
    for a in range(N):
        s = ri.row(a)
        assert s.measure() == pytest.approx(2 * np.pi * rows[a].sum() / N, abs=1e-12)


# --------------------------------------------------------------------------------------------------
# Sharded vs unsharded.

_SHARDED = """
import os, sys
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
import jax.numpy as jnp, numpy as np
from regrasp_jax.task import load_task
from regrasp_jax.model import load_model
from regrasp_jax.maps import driver
from regrasp_jax import frames
from regrasp_jax.maps import fused
from regrasp_jax.maps import grid
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import store
assert len(jax.devices()) == 2, jax.devices()
model = load_model(load_task(sys.argv[1]))
mm = mtypes.map_model(model)
m = grid.compute_map(mm, mtypes.layout_of(model, jnp.float64), {n}, {n}, progress=False)
np.savez(sys.argv[2], rejected_by=m.rejected_by, branch=m.branch, n_devices=len(jax.devices()),
         chunk=driver.rows_chunk({n}))
"""


def test_sharded_map_equals_unsharded(fmap, mm, tmp_path):
    out = tmp_path / "sharded.npz"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["REGRASP_CACHE_DIR"] = str(tmp_path / "cache")
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_SHARDED.format(n=N)), str(TASK), str(out)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out, allow_pickle=False) as d:
        assert int(d["n_devices"]) == 2 and int(d["chunk"]) % 2 == 0
        sharded_codes, sharded_branch = d["rejected_by"], d["branch"]
    # Two devices compile other fusions, so the last bit of a float may differ: only cells whose margin
    # is a rounding error from zero (some wrist capsules sit exactly at the clearance here) may change.
    differ = np.argwhere((sharded_codes != fmap.rejected_by) | (sharded_branch != fmap.branch))
    assert len(differ) <= TIE_CELLS_MAX, len(differ)
    lay = mtypes.layout_of(mm.model, jnp.float64)
    for i, j, a, b in differ:
        m = driver.cell_margins_kernel(mm)(lay, int(i), int(j), float(fmap.theta[a]), float(fmap.phi[b]))
        reached = np.asarray(m["ik"]) > 0
        margins = [abs(float(m["hand_table"])), *np.abs(np.asarray(m["arm_table"])[reached]).tolist()]
        closest = min(margins)
        assert closest < ROUNDING_TIE, (i, j, a, b, closest)


def test_rows_chunk_is_a_multiple_of_the_devices():
    for n_dev in (1, 2, 3, 8):
        for n_phi in (1, 24, 360, 7200):
            c = driver.rows_chunk(n_phi, n_dev)
            assert c >= n_dev and c % n_dev == 0
            if c > n_dev:  # more than the minimum only when the budget allows it
                assert c * n_phi * driver.BYTES_PER_CELL <= driver.MEMORY_BUDGET
    assert driver.rows_chunk(360, 1, budget=2 * driver.MEMORY_BUDGET) >= 2 * driver.rows_chunk(360, 1) - 1


def test_a_models_kernels_are_freed_with_it(model, layout):
    """The kernel registry keeps nothing of a model alive: dropped, it and its compiled kernels go.

    A registry whose kernels held their model would keep every model of a long session (the explorer,
    a layout sweep) and its compiled programs for ever; the test suite ran out of memory maps that way.
    """
    mm = mtypes.map_model(model)
    grid.compute_map(mm, layout, 8, 8, progress=False)
    kc = driver.kernels_for(mm)
    assert driver.kernels_for(mm) is kc
    driver.cell_margins_kernel(mm)(layout, 0, 0, 0.0, 0.0)
    alive = weakref.ref(mm)
    del mm, kc
    gc.collect()
    assert alive() is None


# --------------------------------------------------------------------------------------------------
# float32 vs float64.


def _on_boundary(grid: np.ndarray) -> np.ndarray:
    """Cells with a ϑ or φ neighbour (circular) of the other verdict."""
    out = np.zeros_like(grid)
    for axis in (2, 3):
        for s in (1, -1):
            out |= np.roll(grid, s, axis=axis) != grid
    return out


def test_float32_and_float64_maps_differ_only_next_to_a_boundary(model, mm, layout):
    """36 × 36: a differing cell has a neighbour of the other verdict, or a float64 margin within
    F32_MARGIN_TOL of zero (at 36 × 36 some link capsules sit exactly at the clearance, whole rows)."""
    n = N_F32
    fmap = grid.compute_map(mm, layout, n, n, progress=False)
    f32 = grid.compute_map(mm, mtypes.layout_of(model, jnp.float32), n, n, progress=False)
    differ = f32.grid != fmap.grid
    code_differ = f32.rejected_by != fmap.rejected_by
    boundary = _on_boundary(fmap.grid) | _on_boundary(f32.grid)
    odd = np.argwhere(differ & ~boundary)
    near = []
    lay = mtypes.layout_of(model, jnp.float64)
    for i, j, a, b in odd:
        m = ref.cell_margins(mm, lay, int(i), int(j), fmap.theta[a], fmap.phi[b])
        ho = ref.hand_object_margin(mm, int(i), fmap.theta[a], jnp.float64)
        ik = np.asarray(m["ik"])
        arm = np.asarray(m["arm_table"])[ik > -F32_MARGIN_TOL]
        smallest = min(abs(float(m["hand_table"])), np.min(np.abs(ik)), abs(float(ho)), *np.abs(arm))
        near.append(smallest)
    print(
        f"\nfloat32 vs float64 ({n}x{n}, {fmap.grid.size} cells): {int(differ.sum())} verdicts differ "
        f"({int(code_differ.sum())} codes), {int((differ & boundary).sum())} next to a boundary, "
        f"{len(odd)} inside a run with a margin within {max(near, default=0):.1e} of zero"
    )
    assert np.all(np.asarray(near) < F32_MARGIN_TOL), list(zip(map(tuple, odd), near, strict=True))[:5]
    assert differ.sum() <= 0.01 * differ.size


# --------------------------------------------------------------------------------------------------
# The cache.


@pytest.fixture
def cache_env(tmp_path, monkeypatch):
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("REGRASP_NO_CACHE", raising=False)
    return tmp_path


def _same(a: grid.FeasibilityMap, b: grid.FeasibilityMap) -> None:
    for name, x in a.arrays().items():
        np.testing.assert_array_equal(b.arrays()[name], x, err_msg=name)


def _entry(cache_root: Path) -> Path:
    files = list((cache_root / "maps").glob("*.npz"))
    assert len(files) == 1, files
    return files[0]


def test_cached_map_round_trip_and_contract(mm, layout, fmap, cache_env):
    first, hit1 = store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    second, hit2 = store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    assert (hit1, hit2) == (False, True)
    _same(first, second)
    _same(fmap, second)
    path = _entry(cache_env)
    with np.load(path, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    n_g, n_p = mm.n_grasp, mm.n_place
    assert arrays["grid"].dtype == bool and arrays["grid"].shape == (n_g, n_p, N, N)
    assert arrays["rejected_by"].dtype == np.uint8
    assert arrays["rejected_by_names"].dtype.kind == "U"
    assert tuple(arrays["rejected_by_names"]) == mtypes.REJECTED_BY_NAMES
    assert arrays["T_object_flange"].shape == (n_g, N, 4, 4)
    assert arrays["T_world_object"].shape == (n_p, N, 4, 4)
    assert arrays["width"].shape == (n_g,)
    np.testing.assert_array_equal(arrays["grid"], arrays["rejected_by"] == 0)
    assert not list((cache_env / "maps").glob(".*"))  # no temporary left behind
    # a different clearance, table point or resolution is a different entry
    key = store.map_key(mm, layout, N, N, "float64")
    assert store.map_key(mtypes.map_model(mm.model, clearance=0.0015), layout, N, N, "float64") != key
    moved = dataclasses.replace(layout, table_point=layout.table_point + jnp.asarray([0.0, 0.0, 1e-3]))
    assert store.map_key(mm, moved, N, N, "float64") != key
    assert store.map_key(mm, layout, N, N + 1, "float64") != key
    assert store.map_key(mm, layout, N, N, "float32") != key


def test_cached_map_recomputes_a_truncated_entry(mm, layout, fmap, cache_env):
    store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    path = _entry(cache_env)
    data = path.read_bytes()
    for cut in (len(data) // 2, 10):
        path.write_bytes(data[:cut])
        again, hit = store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
        assert not hit
        _same(fmap, again)
        assert store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)[1]  # rewritten whole


def _flip(path: Path, pos: int) -> None:
    b = bytearray(path.read_bytes())
    b[pos] ^= 0xFF
    path.write_bytes(bytes(b))


def _member_data_offset(path: Path, name: str) -> tuple[int, int]:
    """(start, size) of a member's compressed bytes in the zip."""
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(name)
    raw = path.read_bytes()
    n_name = int.from_bytes(raw[info.header_offset + 26 : info.header_offset + 28], "little")
    n_extra = int.from_bytes(raw[info.header_offset + 28 : info.header_offset + 30], "little")
    return info.header_offset + 30 + n_name + n_extra, info.compress_size


def test_cached_map_recomputes_a_tampered_array(mm, layout, fmap, cache_env):
    """One bit of `rejected_by` flipped in an otherwise valid npz: the checksum refuses it."""
    store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    path = _entry(cache_env)
    with np.load(path, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    arrays["rejected_by"].reshape(-1)[123] ^= 1
    np.savez_compressed(path, **arrays)
    again, hit = store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    assert not hit
    _same(fmap, again)
    assert store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)[1]


def _zlib_breaking_position(path: Path, name: str) -> int:
    """The first byte of a member's deflate stream whose flip makes zlib itself fail."""
    start, size = _member_data_offset(path, name)
    raw = path.read_bytes()[start : start + size]
    for k in range(size):
        b = bytearray(raw)
        b[k] ^= 0xFF
        try:
            zlib.decompressobj(-15).decompress(bytes(b))
        except zlib.error:
            return start + k
    raise AssertionError("no flip breaks the deflate stream")


def test_cached_map_recomputes_after_a_byte_flip_in_compressed_data(mm, layout, fmap, cache_env):
    store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    path = _entry(cache_env)
    _flip(path, _zlib_breaking_position(path, "rejected_by.npy"))
    again, hit = store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    assert not hit
    _same(fmap, again)


def test_load_npz_never_raises_on_a_flipped_byte(mm, layout, cache_env):
    """Every 1/200 of the file flipped: load_npz returns None or exactly the stored arrays."""
    store.cached_map(mm, layout, N, N, cache_dir=cache_env, progress=False)
    path = _entry(cache_env)
    key = store.map_key(mm, layout, N, N, "float64")
    original = load_npz(path, key=key)
    data = path.read_bytes()
    raised = []
    for pos in range(0, len(data), max(1, len(data) // 200)):
        b = bytearray(data)
        b[pos] ^= 0xFF
        path.write_bytes(bytes(b))
        try:
            got = load_npz(path, key=key)
        except Exception as e:  # the point of the test: nothing may escape
            raised.append((pos, type(e).__name__))
            continue
        if got is not None:
            assert got.keys() == original.keys()
            for k in got:
                np.testing.assert_array_equal(got[k], original[k])
    assert not raised, json.dumps(raised[:10])


@settings(max_examples=60, deadline=None)
@given(
    a=st.lists(st.integers(0, 4), max_size=40),
    b=st.lists(st.integers(-(2**62), 2**62), min_size=40, max_size=40),
)
def test_unique_pairs_is_numpys_unique_of_the_rows(a, b):
    """The (class, ϑ bits) pairs of a map's rows: what ``np.unique(axis=0, return_inverse=True)`` gives."""
    a_, b_ = np.asarray(a, dtype=np.int64), np.asarray(b[: len(a)], dtype=np.int64) % 7  # repeats likely
    pairs, inverse = driver.unique_pairs(a_, b_)
    want, want_inverse = np.unique(np.stack([a_, b_], axis=1).reshape(-1, 2), axis=0, return_inverse=True)
    np.testing.assert_array_equal(pairs.reshape(-1, 2), want)
    np.testing.assert_array_equal(inverse, want_inverse.reshape(-1))
    np.testing.assert_array_equal(pairs[inverse].reshape(-1, 2), np.stack([a_, b_], axis=1).reshape(-1, 2))


def test_a_background_job_still_queued_runs_in_the_thread_that_needs_it() -> None:
    """`driver.Job`: queued behind a busy compile thread, ``result()`` runs it in the caller's thread at
    once; run in the background, ``result()`` gives its value; an interrupted job is run again."""
    import threading

    release = threading.Event()
    busy = driver.in_background(release.wait)  # holds the one compile thread
    ran_in: list[str] = []
    queued = driver.in_background(lambda: ran_in.append(threading.current_thread().name) or 7)
    assert queued.result() == 7 and ran_in == [threading.current_thread().name]
    calls = []

    def interrupted_once():
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return "again"

    job = driver.in_background(interrupted_once)
    with pytest.raises(KeyboardInterrupt):
        job.result()
    assert job.result() == "again" and len(calls) == 2
    release.set()
    assert busy.result() is True
    taken = threading.Event()
    later = driver.in_background(lambda: (taken.set(), threading.current_thread().name)[1])
    assert taken.wait(60)  # the compile thread has it: result() waits for its value
    assert later.result().startswith("regrasp-compile")


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_run_chunks_gives_every_call_in_order(monkeypatch, threads):
    """`driver.run_chunks`: each item's outputs, as numpy, in the items' order, however many run at once."""
    monkeypatch.setattr(driver, "host_threads", lambda: threads)
    items = list(range(23))
    outs = list(driver.run_chunks(lambda k: (jnp.full(3, k), jnp.asarray(k) * 2), items, in_flight=4))
    assert [int(a[0]) for a, _ in outs] == items and [int(b) for _, b in outs] == [2 * k for k in items]
    assert all(isinstance(a, np.ndarray) and isinstance(b, np.ndarray) for a, b in outs)
    assert list(driver.run_chunks(lambda k: jnp.asarray(k), [])) == []


def test_run_chunks_runs_each_call_in_the_callers_precision(monkeypatch):
    """x64 is a thread-local JAX setting: a worker thread runs in the caller's, not in the global one."""
    monkeypatch.setattr(driver, "host_threads", lambda: 2)
    for x64, want in ((False, np.float32), (True, np.float64)):
        with jax.enable_x64(x64):
            outs = list(driver.run_chunks(lambda k: jnp.asarray(float(k)) + 0.5, list(range(9)), in_flight=3))
        assert {o.dtype for o in outs} == {np.dtype(want)}, x64


def test_run_chunks_raises_a_workers_error(monkeypatch):
    monkeypatch.setattr(driver, "host_threads", lambda: 2)

    def call(k):
        if k == 5:
            raise ValueError("chunk 5")
        return jnp.asarray(k)

    with pytest.raises(ValueError, match="chunk 5"):
        list(driver.run_chunks(call, list(range(12)), in_flight=2))


def test_a_map_on_several_threads_equals_the_map_on_one(monkeypatch, mm, layout, fmap):
    """Chunks run at once (and smaller: they share the memory budget) give the same map, cell for cell."""
    monkeypatch.setattr(driver, "host_threads", lambda: 1)
    one = grid.compute_map(mm, layout, N, N, progress=False)
    monkeypatch.setattr(driver, "host_threads", lambda: 3)
    three = grid.compute_map(mm, layout, N, N, progress=False, budget=N * N * driver.BYTES_PER_CELL)
    for a, b in ((one, three), (one, fmap)):
        np.testing.assert_array_equal(a.rejected_by, b.rejected_by)
        np.testing.assert_array_equal(a.branch, b.branch)


def test_a_float64_kernel_compiled_where_float64_is_off_takes_float64():
    """`driver.aot_compile` in a thread whose float64 is off (a command line's compile thread): the
    float64 signature stays float64, and a float64 caller's call is accepted."""
    import concurrent.futures

    double = jax.jit(lambda x: 2.0 * x)

    def in_thread():
        with jax.enable_x64(False):
            return driver.aot_compile(double, (jax.ShapeDtypeStruct((3,), jnp.float64),), jnp.float64)

    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        compiled = pool.submit(in_thread).result()
    out = compiled(jnp.full(3, 1.0 + 1e-12, dtype=jnp.float64))
    assert out.dtype == jnp.float64 and float(out[0]) == 2.0 + 2e-12


def test_a_caller_waiting_for_a_running_job_runs_the_jobs_queued_behind_it() -> None:
    """`driver.Job`: while its job runs in the compile thread, the caller runs the queued ones; their
    errors are their own callers', not the waiting caller's."""
    import threading

    started, release = threading.Event(), threading.Event()
    busy = driver.in_background(lambda: (started.set(), release.wait(60))[1])
    assert started.wait(60)  # the compile thread is busy with it
    ran_in: list[str] = []

    def failing():
        ran_in.append(threading.current_thread().name)
        raise ValueError("its own error")

    def releasing():
        ran_in.append(threading.current_thread().name)
        release.set()
        return 5

    bad = driver.in_background(failing)
    good = driver.in_background(releasing)
    assert busy.result() is True  # ran both queued jobs meanwhile, the second released it
    here = threading.current_thread().name
    assert ran_in == [here, here]
    assert good.result() == 5
    with pytest.raises(ValueError, match="its own error"):
        bad.result()
