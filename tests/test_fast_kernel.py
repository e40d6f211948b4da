"""The fused map kernel against the reference predicate (``maps.reference.reference_map``), cell by cell.

The two compute every test differently (hoisted rows and (cos, sin) limit tests vs 4x4 matmuls, atan2
and an FK check), so they may only disagree where a margin is within float round-off of zero; the fast
kernel sends its own close calls through `feasibility.cell_codes`, so in practice they agree exactly.
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_jax import frames
from regrasp_jax.kinematics import opw as OPW
from regrasp_jax.maps import driver, fused, grid
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task
from regrasp_jax.tolerances import close_call_band

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"
DEMO = TASKS / "l_bracket_fig1.yaml"
N_RANDOM = 24  # and of the random tasks
ZERO_TOL = {jnp.float64: 1e-9, jnp.float32: 1e-4}  # m / rad: a margin this close to 0 is round-off
MAX_DIFFER = 3  # cells allowed to differ per map (only at such margins)


def _near_zero(mm, layout, cells) -> np.ndarray:
    """min |margin| of each cell (i, j, a, b) over every constraint the map applies (m or rad)."""
    i, j, th, ph = cells

    def one(a, b, t, p):
        m = ref.cell_margins(mm, layout, a, b, t, p)
        return jnp.min(jnp.abs(jnp.concatenate([m["hand_table"][None], m["ik"], m["arm_table"]])))

    dtype = layout.table_point.dtype
    fn = jax.jit(jax.vmap(one))
    near = np.asarray(
        fn(jnp.asarray(i), jnp.asarray(j), jnp.asarray(th, dtype=dtype), jnp.asarray(ph, dtype=dtype))
    )
    ho = jax.vmap(lambda a, t: ref.hand_object_margin(mm, a, t, dtype))(
        jnp.asarray(i), jnp.asarray(th, dtype=dtype)
    )
    return np.minimum(near, np.abs(np.asarray(ho)))


def _compare(mm, layout, n):
    fmap = grid.compute_map(mm, layout, n, n, progress=False)
    codes, branch = ref.reference_map(mm, layout, n, n)
    differ = (fmap.rejected_by != codes) | (fmap.branch != branch)
    idx = np.argwhere(differ)
    theta, phi = frames.grid_angles(n), frames.grid_angles(n)
    near = (
        _near_zero(mm, layout, (idx[:, 0], idx[:, 1], theta[idx[:, 2]], phi[idx[:, 3]])) if len(idx) else []
    )
    tol = ZERO_TOL[jnp.dtype(layout.table_point.dtype).type]
    print(
        f"\n{mm.model.geometry.sha256[:8]} {jnp.dtype(layout.table_point.dtype).name}: {len(idx)} of {codes.size} cells differ; codes {np.bincount(codes.ravel())}"
    )
    assert np.all(np.asarray(near) < tol), [
        (tuple(c), float(m)) for c, m in zip(idx[:5], near[:5], strict=False)
    ]
    assert len(idx) <= MAX_DIFFER
    return fmap, codes


@pytest.mark.parametrize(("task", "seed"), [("t_part.yaml", 1), ("u_channel.yaml", 2), ("wedge.yaml", 3)])
def test_fast_map_equals_naive_on_random_tasks(task, seed):
    """A built-in part with the table point at a random place on the table top (rows left undecided)."""
    model = load_model(load_task(TASKS / task))
    mm = mtypes.map_model(model)
    rng = np.random.default_rng(seed)
    base = mtypes.layout_of(model, jnp.float64)
    half = 0.5 * np.asarray(model.task.table.size) - 0.05
    H = np.asarray(model.task.table.point, dtype=np.float64).copy()
    H[:2] = np.asarray(base.table_center) + rng.uniform(-half, half)
    H[2] = rng.uniform(0.25, 0.5)
    layout = mtypes.Layout(jnp.asarray(H), base.table_center, base.T_world_root)
    _compare(mm, layout, N_RANDOM)


def test_cos_sin_limit_tests_match_the_ik_kernel_with_its_fk_check():
    """`opw.opw_trig` (no atan2, no FK check) decides every branch as `opw_kernel`'s margin sign does."""
    model = load_model(load_task(DEMO))
    robot = model.robot
    assert robot is not None
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower - 0.3, robot.upper + 0.3, size=(4000, 6))
    T = np.array(robot.fk(jnp.asarray(q)))
    T[:1000, :3, 3] *= 1.6  # some out of reach
    P = robot.ik_params
    K = OPW.OPWConstants.of(P)
    Rb, pb = np.asarray(P.R_root_base), np.asarray(P.p_root_base)
    Rt, pt = np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)
    R_bt = np.einsum("ji,njk,lk->nil", Rb, T[:, :3, :3], Rt)
    p_bt = np.einsum("ji,nj->ni", Rb, T[:, :3, 3] - pb) - np.einsum("nij,j->ni", R_bt, pt)
    R_terms = [[jnp.asarray(R_bt[:, r, c]) for c in range(3)] for r in range(3)]
    p_terms = [jnp.asarray(p_bt[:, r]) for r in range(3)]
    fast = OPW.opw_trig(K, R_terms, p_terms, jnp.float64, band=1e-9)
    valid = np.stack([np.broadcast_to(np.asarray(v), (len(q),)) for v in fast["valid"]], axis=1)
    _, ref_valid, margin = (
        np.asarray(x) for x in jax.vmap(lambda t: OPW.opw_kernel(P, t[:3, :3], t[:3, 3]))(T)
    )
    differ = valid != ref_valid
    assert ref_valid.any() and (~ref_valid).any()
    assert np.all(np.abs(margin[differ]) < 1e-9), margin[differ]
    assert differ.sum() <= 2


def _random_table_point(model, seed: int) -> np.ndarray:
    """H at a random place on the task's table top, at a random height (m)."""
    rng = np.random.default_rng(seed)
    half = 0.5 * np.asarray(model.task.table.size) - 0.05
    H = np.asarray(model.task.table.point, dtype=np.float64).copy()
    H[:2] = np.asarray(model.task.table.center) + rng.uniform(-half, half)
    H[2] = rng.uniform(0.25, 0.5)
    return H


PRECISIONS = {  # the layout's dtype, and whether a float64 map is float32 re-decided (recheck)
    "float64": (jnp.float64, False),
    "float64-by-recheck": (jnp.float64, True),
    "float32": (jnp.float32, True),
}


@pytest.mark.parametrize("precision", list(PRECISIONS))
@pytest.mark.parametrize("seed", [None, 21, 22], ids=["demo", "random-21", "random-22"])
def test_fused_equals_reference_cell_for_cell(precision, seed):
    """The fused map and the reference predicate give the same code and branch in EVERY cell.

    On the demo task at its own table point and at two random table points, in each precision: the
    fused kernel re-decides its close calls through the reference, so not one cell may differ.
    """
    dtype, recheck = PRECISIONS[precision]
    model = load_model(load_task(DEMO))
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, dtype)
    if seed is not None:
        H = _random_table_point(model, seed)
        layout = mtypes.Layout(jnp.asarray(H, dtype=dtype), layout.table_center, layout.T_world_root)
    fmap = grid.compute_map(mm, layout, N_RANDOM, N_RANDOM, progress=False, recheck=recheck)
    codes, branch = ref.reference_map(mm, layout, N_RANDOM, N_RANDOM)
    np.testing.assert_array_equal(fmap.rejected_by, codes)
    np.testing.assert_array_equal(fmap.branch, branch)
    assert len(np.unique(codes)) >= 3  # the comparison decides between several constraints
    if seed is None:  # at the demo's own table point every constraint decides some cells
        assert {0, mtypes.HAND_OBJECT, mtypes.HAND_TABLE, mtypes.IK, mtypes.ARM_TABLE} <= set(
            np.unique(codes).tolist()
        )


UR_TASKS = [("ur5e_demo.yaml", None), ("families/ur5e_conveyor/t_part.yaml", 31)]
N_UR = 18  # the reference map of a UR arm runs ~1e3 cells/s on CI's CPU: 18² keeps each case under a minute


UR_KERNELS = {"float64-by-recheck": "cells_ur_for_float64", "float64": "cells_ur", "float32": "cells_ur"}


@functools.cache
def _ur_reference(task: str, seed: int | None, dtype: str):
    """A UR task's model arrays, layout and reference map (codes, branch) at N_UR², once per precision:
    float64 by recheck and float64 throughout are held to the same float64 reference."""
    model = load_model(load_task(TASKS / task))
    assert model.robot is not None and model.robot.ik_params.family == "ur"
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, dtype)
    if seed is not None:
        H = _random_table_point(model, seed)
        H[2] = np.random.default_rng(seed).uniform(0.0, 0.3)
        layout = mtypes.Layout(jnp.asarray(H, dtype=dtype), layout.table_center, layout.T_world_root)
    codes, branch = ref.reference_map(mm, layout, N_UR, N_UR)
    return mm, layout, codes, branch


@pytest.mark.parametrize("precision", list(UR_KERNELS))
@pytest.mark.parametrize(("task", "seed"), UR_TASKS, ids=["ur5e-demo", "ur5e-conveyor-random"])
def test_fused_ur_equals_reference_on_a_ur_arm(task, seed, precision):
    """The UR map's fused kernel (`fused.cells_ur`) equals the reference cell for cell.

    On the UR5e demo at its table point and a conveyor task at a random one (table low enough that the
    arm's links meet it), in each precision (float64 by float32 tests re-decided, float64 throughout,
    a float32 map against the float32 reference): code and branch in every cell, and the map did use
    the fused kernel.
    """
    dtype, recheck = PRECISIONS[precision]
    mm, layout, codes, branch = _ur_reference(task, seed, jnp.dtype(dtype).name)
    fmap = grid.compute_map(mm, layout, N_UR, N_UR, progress=False, recheck=recheck)
    assert UR_KERNELS[precision] in driver.kernels_for(mm).names()
    np.testing.assert_array_equal(fmap.rejected_by, codes)
    np.testing.assert_array_equal(fmap.branch, branch)
    assert {0, mtypes.HAND_OBJECT, mtypes.HAND_TABLE, mtypes.ARM_TABLE} <= set(np.unique(codes).tolist())
    assert len(np.unique(branch[codes == 0])) >= 2  # more than one branch serves: branch order checked


@settings(max_examples=4, deadline=None, derandomize=True)
@given(
    task=st.sampled_from(["l_bracket_fig1.yaml", "t_part.yaml", "wedge.yaml"]),
    seed=st.integers(0, 2**16),
)
def test_float64_by_recheck_equals_the_float64_map(task, seed):
    """float32 fused tests with float64 thresholds, close calls re-decided in float64: the float64 map.

    Cell for cell, code and branch, against the map computed in float64 throughout, at a random table
    point; and the float64 map did run its fused kernel in float32 (the check is not vacuous).
    """
    model = load_model(load_task(TASKS / task))
    mm = mtypes.map_model(model)
    base = mtypes.layout_of(model, jnp.float64)
    layout = mtypes.Layout(
        jnp.asarray(_random_table_point(model, seed)), base.table_center, base.T_world_root
    )
    assert driver.fast_precision(mm, jnp.float64) == np.float32
    full = grid.compute_map(mm, layout, N_RANDOM, N_RANDOM, progress=False, recheck=False)
    rechecked = grid.compute_map(mm, layout, N_RANDOM, N_RANDOM, progress=False)
    assert "cells_for_float64" in driver.kernels_for(mm).names()
    np.testing.assert_array_equal(rechecked.rejected_by, full.rejected_by)
    np.testing.assert_array_equal(rechecked.branch, full.branch)
    assert (full.rejected_by == 0).any() and (full.rejected_by != 0).any()


def _ur10e_robot(tmp_path):
    """The UR10e-sized arm of tests/test_ik_ur.py (the UR5e file with UR10e DH numbers)."""
    import test_ik_ur

    from regrasp_jax.kinematics.robot import load_robot

    path = tmp_path / "ur10e.urdf"
    path.write_text(test_ik_ur.dh_urdf(test_ik_ur.UR10E))
    return load_robot(path)


def _ur_targets(robot, rng) -> np.ndarray:
    """(n, 4, 4) flange targets: random q, and q on or near the wrist singularity (θ5 = γ), the elbow
    stretched and folded (the reach limits), the elbow's joint limit (±π) and out of reach."""
    P = robot.ik_params
    q = rng.uniform(robot.lower, robot.upper, size=(3000, 6))
    gamma = float(P.offsets[5])
    q[:500, 4] = gamma + rng.choice([0.0, np.pi], 500) + rng.normal(0, 1e-4, 500) * rng.choice([0, 1], 500)
    ang3 = float(np.arctan2(P.a2, P.c3))
    stretched = float(P.signs[2]) * (float(P.offsets[1]) - ang3)
    q[500:1000, 2] = stretched + rng.normal(0, 1e-3, 500) * rng.choice([0, 1e-3, 1], 500)
    q[1000:1500, 2] = np.pi * rng.choice([-1.0, 1.0], 500) + rng.normal(0, 1e-3, 500)  # folded, its limit
    q[:, 2] = np.clip(q[:, 2], robot.lower[2], robot.upper[2])
    T = np.array(robot.fk(jnp.asarray(q)))
    T[2500:, :3, 3] *= rng.uniform(0.9, 1.4, size=(500, 1))  # some beyond reach
    return T


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("arm", ["ur5e", "ur10e"])
def test_ur_trig_decides_every_branch_as_the_ur_kernel_with_its_fk_check(arm, dtype, tmp_path):
    """`ur.ur_trig` (no atan2, no FK check), in float64 and in float32 with the bands and resolutions
    of `fused.cells_ur`, decides every branch as the float64 `ur_kernel`'s valid, except its own close
    calls: few of those away from the targeted singular poses. Its (cos, sin) pairs on the other valid
    branches are the reference's angles within their tests' tolerances, band + round-off × gain."""
    from regrasp_jax.kinematics import ur as UR
    from regrasp_jax.kinematics.robot import load_robot

    robot = load_robot("builtin:ur5e") if arm == "ur5e" else _ur10e_robot(tmp_path)
    P = robot.ik_params
    assert P.family == "ur" and P.polish == 0
    T = _ur_targets(robot, np.random.default_rng(11))
    K = UR.URConstants.of(P)
    Rb, pb = np.asarray(P.R_root_base), np.asarray(P.p_root_base)
    Rt, pt = np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)
    R_bt = np.einsum("ji,njk,lk->nil", Rb, T[:, :3, :3], Rt)
    p_bt = np.einsum("ji,nj->ni", Rb, T[:, :3, 3] - pb) - np.einsum("nij,j->ni", R_bt, pt)
    R_terms = [[jnp.asarray(R_bt[:, r, c], dtype=dtype) for c in range(3)] for r in range(3)]
    p_terms = [jnp.asarray(p_bt[:, r], dtype=dtype) for r in range(3)]
    band = close_call_band(dtype)
    roundoff, roundoff_m = fused.ur_roundoff(K, dtype)
    out = jax.jit(lambda R, p: UR.ur_trig(K, R, p, band, roundoff, roundoff_m))(R_terms, p_terms)
    n = len(T)
    valid = np.stack([np.broadcast_to(np.asarray(v), (n,)) for v in out["valid"]], axis=1)
    close = np.stack([np.broadcast_to(np.asarray(v), (n,)) for v in out["close"]], axis=1)
    _, ref_valid, _ = (np.asarray(x) for x in jax.vmap(lambda t: UR.ur_kernel(P, t[:3, :3], t[:3, 3]))(T))
    assert ref_valid.any() and (~ref_valid).any()
    np.testing.assert_array_equal(valid[~close], ref_valid[~close])
    # the targeted singular targets make close calls; random ones a few (float64; float32: each test's
    # own tolerance, measured 0.0085 of the UR5e's branches, 0.13 with a branch's worst bound for all)
    assert close[:1500].any() and close[1500:].mean() < (1e-3 if dtype == jnp.float64 else 0.04)
    # the (cos, sin) pairs are the reference's angles on every valid branch away from singularities
    q_ref = np.asarray(jax.vmap(lambda t: UR.ur_kernel(P, t[:3, :3], t[:3, 3]))(T)[0])
    pairs = [
        [np.broadcast_arrays(np.asarray(c, np.float64), np.asarray(s, np.float64)) for c, s in br]
        for br in out["trig"]
    ]
    cos = np.stack([np.stack([c for c, _ in br], -1) for br in pairs], axis=1)  # (n, 8, 6)
    sin = np.stack([np.stack([s for _, s in br], -1) for br in pairs], axis=1)
    theta_ref = np.asarray(P.signs) * q_ref
    err = np.maximum(np.abs(cos - np.cos(theta_ref)), np.abs(sin - np.sin(theta_ref))).max(-1)
    # the bound of `fused.UR_ROUNDOFF`: the limits' tolerances cover the pairs' error
    gain = np.stack([np.broadcast_to(np.asarray(g, np.float64), (n,)) for g in out["gain"]], axis=1)
    used = ref_valid & ~close
    assert (err[used] < band + roundoff * gain[used]).all()


def test_ur_roundoff_bounds_the_float32_error_of_every_test():
    """On a sample of cells of a conveyor layout (the part off the table's centre): every value a UR kernel
    test reads in float32 (joint-limit slacks, (cos, sin) pairs, capsule ends) is the float64 kernel's
    within `fused.UR_ROUNDOFF` × its gain (m: × the lever), the round-off part of the test's tolerance."""
    model = load_model(load_task(TASKS / "families/ur5e_conveyor/t_part.yaml"))
    mm = mtypes.map_model(model)
    lay64 = mtypes.layout_of(model, jnp.float64)
    H = _random_table_point(model, 31)
    H[2] = np.random.default_rng(31).uniform(0.0, 0.3)
    lay64 = mtypes.Layout(jnp.asarray(H), lay64.table_center, lay64.T_world_root)
    tables = fused.fused_tables(mm)
    K = tables.ur
    assert K is not None
    ends = fused.ur_moving_ends(tables.capsules)
    res = 12
    theta, phi = grid.grid_angles(res), grid.grid_angles(res)
    rows = np.random.default_rng(3).choice(mm.n_grasp * mm.n_place * res, 96, replace=False)
    i, rest = np.divmod(rows, mm.n_place * res)
    j, a = np.divmod(rest, res)

    def values(lay, t, c, s):
        sc = fused.RowScene(mm, lay, i.astype(np.int32), j.astype(np.int32), t, c, s)
        R_bt, p_bt = sc.base_tool(K.R_root_base, K.p_root_base, K.R_tool_flange, K.p_tool_flange)
        return fused.ur_branch_values(K, sc.robot.chain, ends, sc.world, R_bt, p_bt)

    # op by op: the sample is small, and compiling the 8 branches twice would take most of the time
    v64 = values(lay64, theta[a], np.cos(phi), np.sin(phi))
    f32 = np.float32
    lay32 = driver.layout_as(lay64, f32)
    v32 = values(lay32, theta[a].astype(f32), np.cos(phi).astype(f32), np.sin(phi).astype(f32))
    pairs_c, links_c = fused.ur_roundoff(K, jnp.float32)
    n_used = 0
    for b64, b32 in zip(v64, v32, strict=True):
        (p64, s64, _, e64, _), (p32, s32, g32, e32, ge32) = (
            [np.asarray(x, np.float64) for x in b] for b in (b64, b32)
        )
        fin = np.isfinite(g32) & np.isfinite(s64)
        n_used += int(fin.sum())
        assert (np.abs(s64 - s32)[fin] <= pairs_c * g32[fin]).all()
        assert (np.abs(p64 - p32).max(axis=1)[fin] <= pairs_c * g32[fin]).all()
        fin_e = np.isfinite(ge32) & np.isfinite(e64).all(axis=1)
        assert (np.abs(e64 - e32).max(axis=1)[fin_e] <= links_c * ge32[fin_e]).all()
    assert n_used > 8 * 6 * 96 * res // 2  # most of the sample's tests are finite: the test has teeth


def test_fused_ur_equals_reference_on_a_rounded_urdf(tmp_path):
    """A UR5e whose URDF rounds π/2 to 1.5708 (the closed form polished on its chain by the reference,
    the kernel's bands widened to 10·model_error): the float64 map equals the reference's."""
    import test_ik_ur

    urdf = tmp_path / "ur5e_rounded.urdf"
    urdf.write_text(test_ik_ur.dh_urdf(test_ik_ur.UR5E_DH, rpy_half_pi="1.5708"))
    task = tmp_path / "task.yaml"
    text = (TASKS / "ur5e_demo.yaml").read_text().replace("robot: builtin:ur5e", f"robot: {urdf}")
    task.write_text(text)
    model = load_model(load_task(task))
    assert model.robot is not None and model.robot.ik_params.polish > 0
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, jnp.float64)
    fmap = grid.compute_map(mm, layout, 12, 12, progress=False)
    assert "cells_ur_for_float64" in driver.kernels_for(mm).names()
    codes, branch = ref.reference_map(mm, layout, 12, 12)
    np.testing.assert_array_equal(fmap.rejected_by, codes)
    np.testing.assert_array_equal(fmap.branch, branch)
    assert (codes == 0).any()
