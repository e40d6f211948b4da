"""Per-cell constraints of the feasibility map against independent slow paths (numpy, trimesh, scipy).

One 36 × 36 float64 map of the L-bracket demo task is computed once for the module; seeded random cells
of it are re-derived here without the module's kernels: the poses from DESIGN.md's formulas, FK by
`chain_fk_numpy`, the hand against the part by trimesh point-in-mesh on dense samples, the hand and the
arm against the table by a numpy SAT and dense point sampling written in this file, and IK-infeasible
cells by a bounded multi-start least-squares IK.

Everything runs under the suite's strict JAX configuration (x64, rank promotion raises: tests/conftest.py).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from regrasp_jax.kinematics.chain import chain_fk_numpy
from regrasp_jax.maps import grid
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.tolerances import PARALLEL_EDGE_EPS, ROUNDOFF

TASK = "scripts/tasks/l_bracket_grasp.yaml"
N_THETA = N_PHI = 36
SEED = 20240611

# Tolerances (named, with their reasons).
FK_POSE_TOL = 1e-6  # m and rotation entries: DESIGN's plan "pose" tolerance = ik.POS_TOL/ROT_TOL (float64)
LIMIT_TOL = 1e-12  # rad: q must lie in [lower, upper]; only round-off of the wrap into the range allowed
FRAME_TOL = 1e-12  # the map's pose arrays vs DESIGN's formulas in float64: round-off of a few products
MESH_SAMPLE_SPACING = 1e-3  # m: interior grid step of the part; surface samples: one per MESH_SAMPLE_SPACING²
SAT_EPS = 1e-9  # m: cells whose numpy SAT gap is this close to 0 are boundary cells, verdict not compared
BOX_SAMPLE_SPACING = 2e-3  # m: spacing of the dense point samples on each hand-box face (hand-table)
SEGMENT_SAMPLES = 401  # points per capsule axis for the sampled capsule-table distance
IK_SEEDS = 20  # seeds of the multi-start numeric IK
IK_RESIDUAL_TOL = 1e-5  # |12-vector pose error| below this = "a solution": 10× the IK's own POS_TOL


@pytest.fixture(scope="module")
def fmap(mm, layout):
    return grid.compute_map(mm, layout, N_THETA, N_PHI, progress=False)


# --------------------------------------------------------------------------------------------------
# Independent numpy geometry.


def _rz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def object_flange(model, i: int, theta: float) -> np.ndarray:
    """DESIGN.md: T_object_hand = [i, k×i, k | C], i = cos ϑ u + sin ϑ v, k = w; · inv(T_flange_hand)."""
    T = np.asarray(model.grasps.T_object_grasp[i], dtype=np.float64)
    u, v, w, C = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
    hi = math.cos(theta) * u + math.sin(theta) * v
    T_oh = np.eye(4)
    T_oh[:3, 0], T_oh[:3, 1], T_oh[:3, 2], T_oh[:3, 3] = hi, np.cross(w, hi), w, C
    return T_oh @ np.linalg.inv(model.gripper.T_flange_hand)


def world_object(model, j: int, phi: float, H: np.ndarray) -> np.ndarray:
    """DESIGN.md: Trans(H) · Rz(φ) · R_j · Trans(−H_j)."""
    R = _rz(phi) @ np.asarray(model.placements.R_rest[j])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = H - R @ np.asarray(model.placements.H_object[j])
    return T


def box_corners(T: np.ndarray, half: np.ndarray) -> np.ndarray:
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], dtype=np.float64)
    return (signs * half) @ T[:3, :3].T + T[:3, 3]


def sat_gap(T_a, half_a, T_b, half_b) -> float:
    """Numpy separating-axis test of two boxes: max over the 15 axes of the projected gap (> 0: disjoint)."""
    A, B = T_a[:3, :3].T, T_b[:3, :3].T
    axes = [*A, *B]
    for a in A:
        for b in B:
            c = np.cross(a, b)
            if np.linalg.norm(c) > 1e-9:
                axes.append(c / np.linalg.norm(c))
    d = T_b[:3, 3] - T_a[:3, 3]
    best = -np.inf
    for n in axes:
        ra = np.sum(np.abs(T_a[:3, :3].T @ n) * half_a)
        rb = np.sum(np.abs(T_b[:3, :3].T @ n) * half_b)
        best = max(best, abs(n @ d) - ra - rb)
    return float(best)


def point_aabb_distance(p: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) of points (n, 3) to an axis-aligned box (0 inside)."""
    q = np.maximum(np.abs(p - center) - half, 0.0)
    return np.sqrt(np.sum(q * q, axis=-1))


def box_surface_points(T: np.ndarray, half: np.ndarray, spacing: float) -> np.ndarray:
    """Points on the six faces of a posed box on a grid of at most ``spacing`` (corners and edges included)."""
    n = [max(2, math.ceil(2 * h / spacing) + 1) for h in half]
    g = [np.linspace(-h, h, k) for h, k in zip(half, n, strict=True)]
    pts = []
    for ax in range(3):
        o = [a for a in range(3) if a != ax]
        u, v = np.meshgrid(g[o[0]], g[o[1]], indexing="ij")
        for s in (-1.0, 1.0):
            p = np.zeros((u.size, 3))
            p[:, ax] = s * half[ax]
            p[:, o[0]], p[:, o[1]] = u.ravel(), v.ravel()
            pts.append(p)
    local = np.concatenate(pts)
    return local @ T[:3, :3].T + T[:3, 3]


def table_aabb(model) -> tuple[np.ndarray, np.ndarray]:
    """DESIGN.md: top face at H.z, footprint ``size`` at ``center``, down to the floor."""
    t = model.task.table
    H = np.asarray(t.point, dtype=np.float64)
    center = np.array([t.center[0], t.center[1], 0.5 * H[2]])
    half = np.array([0.5 * t.size[0], 0.5 * t.size[1], 0.5 * H[2]])
    return center, half


def hand_states(model, width: float, retreat: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(T_flange_box, half) of the hand: jaw at ``width``, opened, opened and backed off (issue 4, (2))."""
    g = model.gripper
    opened = min(width + 2 * retreat, g.max_opening)
    out = []
    for w, back in ((width, 0.0), (opened, 0.0), (opened, retreat)):
        for b in g.boxes_at_opening(w):
            T = b.T_flange_box.copy()
            T[:3, 3] -= back * np.asarray(g.hand_i)
            out.append((T, np.asarray(b.half_extents)))
    return out


def frames_after_joints(chain, q: np.ndarray) -> list[np.ndarray]:
    """Root poses of the frames after joints 0..5 (from `chain_fk_numpy`'s frames before each joint)."""
    before, _ = chain_fk_numpy(chain, q)
    out = []
    for k in range(6):
        a = np.asarray(chain.axes[k], dtype=np.float64)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        R = np.eye(4)
        R[:3, :3] = np.eye(3) + math.sin(q[k]) * K + (1 - math.cos(q[k])) * K @ K
        out.append(before[k] @ R)
    return out


def capsule_table_distances(robot, q, T_world_root, center, half) -> np.ndarray:
    """(n_capsule,) sampled distance (m) of each capsule's axis to the table box, minus its radius."""
    frames = frames_after_joints(robot.chain, q)
    t = np.linspace(0.0, 1.0, SEGMENT_SAMPLES)[:, None]
    out = []
    for c in range(robot.n_capsule):
        k = int(robot.capsule_frame[c])
        T = T_world_root @ (np.eye(4) if k < 0 else frames[k])
        a = T[:3, :3] @ robot.capsule_a_local[c] + T[:3, 3]
        b = T[:3, :3] @ robot.capsule_b_local[c] + T[:3, 3]
        pts = a + t * (b - a)
        out.append(point_aabb_distance(pts, center, half).min() - robot.capsule_radii[c])
    return np.array(out)


def root_flange(model, fmap, i, j, a, b) -> np.ndarray:
    """inv(T_world_root) @ T_world_object[j, b] @ T_object_flange[i, a] from DESIGN's formulas."""
    H = np.asarray(model.task.table.point, dtype=np.float64)
    T_wf = world_object(model, j, fmap.phi[b], H) @ object_flange(model, i, fmap.theta[a])
    return np.linalg.inv(model.task.T_world_root) @ T_wf


def _cells(fmap, codes, n, rng):
    idx = np.argwhere(np.isin(fmap.rejected_by, codes))
    if len(idx) > n:
        idx = idx[rng.choice(len(idx), n, replace=False)]
    return [tuple(int(x) for x in r) for r in idx]


# --------------------------------------------------------------------------------------------------
# Poses.


def test_map_pose_arrays_follow_design_formulas(model, fmap):
    H = np.asarray(model.task.table.point, dtype=np.float64)
    for i in range(fmap.shape[0]):
        for a in range(0, N_THETA, 5):
            np.testing.assert_allclose(
                fmap.T_object_flange[i, a], object_flange(model, i, fmap.theta[a]), atol=FRAME_TOL
            )
    for j in range(fmap.shape[1]):
        for b in range(0, N_PHI, 5):
            np.testing.assert_allclose(
                fmap.T_world_object[j, b], world_object(model, j, fmap.phi[b], H), atol=FRAME_TOL
            )
    np.testing.assert_array_equal(fmap.theta, 2 * np.pi * np.arange(N_THETA) / N_THETA)
    np.testing.assert_array_equal(fmap.phi, 2 * np.pi * np.arange(N_PHI) / N_PHI)


def test_feasible_cells_reported_branch_reaches_target_within_limits(model, fmap):
    """200 random feasible cells: numpy FK of q[branch] = the target pose; q within the joint limits."""
    rng = np.random.default_rng(SEED)
    cells = _cells(fmap, [0], 200, rng)
    assert len(cells) == 200
    robot = model.robot
    targets = np.stack([root_flange(model, fmap, *c) for c in cells])
    q, valid = (np.asarray(x) for x in robot.ik(jnp.asarray(targets)))
    worst = 0.0
    for n, (i, j, a, b) in enumerate(cells):
        br = int(fmap.branch[i, j, a, b])
        assert 0 <= br < 8, (i, j, a, b, br)
        assert valid[n, br]
        qb = q[n, br]
        _, T = chain_fk_numpy(robot.chain, qb)
        worst = max(worst, float(np.max(np.abs(T - targets[n]))))
        assert np.all(qb >= robot.lower - LIMIT_TOL) and np.all(qb <= robot.upper + LIMIT_TOL), qb
    assert worst < FK_POSE_TOL, worst
    assert np.all(fmap.branch[fmap.rejected_by != 0] == -1)


# --------------------------------------------------------------------------------------------------
# Hand vs part (trimesh).


@pytest.fixture(scope="module")
def part_points(model):
    """Dense points of the part: vertices, even surface samples, interior grid points (trimesh.contains)."""
    mesh = model.geometry.mesh
    rng_state = np.random.RandomState(SEED)
    n_surface = math.ceil(mesh.area / MESH_SAMPLE_SPACING**2)
    surface, _ = trimesh.sample.sample_surface(mesh, n_surface, seed=rng_state)
    lo, hi = mesh.bounds
    axes = [np.arange(lo[k] + MESH_SAMPLE_SPACING / 2, hi[k], MESH_SAMPLE_SPACING) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    interior = grid[mesh.contains(grid)]
    return np.concatenate([np.asarray(mesh.vertices), surface]), interior


def _depth_in_box(points: np.ndarray, T: np.ndarray, half: np.ndarray) -> float:
    """max over points of how deep (m) a point lies inside the box (≤ 0: none inside)."""
    local = (points - T[:3, 3]) @ T[:3, :3]
    return float(np.max(np.min(half - np.abs(local), axis=1)))


def test_hand_object_verdicts_match_trimesh(model, mm, fmap, part_points):
    """Every (class, ϑ_a): hand-object rejection ⇔ a part point inside a box shrunk by the contact tolerance.

    Tolerance: MESH_SAMPLE_SPACING (1 mm), the spacing of the independent samples. A rejected pair must
    have a dense part point at least contact_tol − spacing inside a jaw-closed box; a kept pair must have
    none deeper than contact_tol + spacing.
    """
    surface, interior = part_points
    points = np.concatenate([surface, interior])
    tol = mm.contact_tol
    g = model.gripper
    rejected = fmap.rejected_by[:, 0, :, 0] == mtypes.HAND_OBJECT
    # hand-object depends on (i, ϑ) only: the same verdict in every placement and φ
    assert np.all((fmap.rejected_by == mtypes.HAND_OBJECT) == rejected[:, None, :, None])
    missed, false = [], []
    for i in range(fmap.shape[0]):
        for a in range(N_THETA):
            T_of = object_flange(model, i, fmap.theta[a])
            depth = max(
                _depth_in_box(points, T_of @ b.T_flange_box, np.asarray(b.half_extents))
                for b in g.boxes_at_opening(float(model.grasps.widths[i]))
            )
            if rejected[i, a] and depth < tol - MESH_SAMPLE_SPACING:
                false.append((i, a, depth))
            if not rejected[i, a] and depth > tol + MESH_SAMPLE_SPACING:
                missed.append((i, a, depth))
    assert not false, f"rejected by hand-object, no part point inside: {false[:5]}"
    assert not missed, f"kept, but the part is inside the hand: {missed[:5]}"


# --------------------------------------------------------------------------------------------------
# Hand vs table, arm vs table.


def test_hand_table_verdicts_match_numpy_sat_and_sampling(model, mm, fmap):
    """300 random cells past the part checks: hand-table ⇔ a hand box meets the table box grown by the clearance.

    Exact: a numpy 15-axis SAT against the table inflated by the clearance, boundary cells (|gap| <
    SAT_EPS) skipped. Sampled: a kept cell's hand surface points are all farther than the clearance from
    the table (a box outside the inflated box is); a rejected cell has one within √3·clearance plus the
    sampling error BOX_SAMPLE_SPACING/√2 (a point of the inflated box is within √3·clearance).
    """
    rng = np.random.default_rng(SEED + 1)
    cells = _cells(fmap, [mtypes.HAND_TABLE, mtypes.IK, mtypes.ARM_TABLE, 0], 300, rng)
    center, half = table_aabb(model)
    T_table = np.eye(4)
    T_table[:3, 3] = center
    c = mm.clearance
    bad, skipped, n_rej = [], 0, 0
    for i, j, a, b in cells:
        T_wo = world_object(model, j, fmap.phi[b], np.asarray(model.task.table.point))
        T_wf = T_wo @ object_flange(model, i, fmap.theta[a])
        boxes = [(T_wf @ T, h) for T, h in hand_states(model, float(model.grasps.widths[i]), mm.retreat)]
        gap = min(sat_gap(T, h, T_table, half + c) for T, h in boxes)
        dist = min(
            point_aabb_distance(box_surface_points(T, h, BOX_SAMPLE_SPACING), center, half).min()
            for T, h in boxes
        )
        rejected = fmap.rejected_by[i, j, a, b] == mtypes.HAND_TABLE
        n_rej += rejected
        if abs(gap) < SAT_EPS:
            skipped += 1
            continue
        if rejected != (gap <= 0):
            bad.append(("sat", i, j, a, b, gap))
        if not rejected and dist <= c:
            bad.append(("kept-but-close", i, j, a, b, dist))
        if rejected and dist > math.sqrt(3) * c + BOX_SAMPLE_SPACING / math.sqrt(2):
            bad.append(("rejected-but-far", i, j, a, b, dist))
    assert 30 <= n_rej <= len(cells) - 30, n_rej  # the sample holds both verdicts
    assert skipped <= 3
    assert not bad, bad[:5]


def test_arm_table_verdicts_match_sampled_capsules(model, mm, fmap):
    """Feasible cells: the reported branch's capsules are all farther than the clearance from the table.

    arm-table cells (all of them): every valid branch has a capsule within the clearance of it, up to
    the sampling error of the capsule axis (the distance along a segment is 1-Lipschitz: half a step).
    The module's separating-axis gap is only a lower bound on the distance (tight to a factor √3), so
    this also shows that it rejects no cell that is in fact clear.
    """
    rng = np.random.default_rng(SEED + 2)
    robot = model.robot
    center, half = table_aabb(model)
    T_root = np.asarray(model.task.T_world_root, dtype=np.float64)
    c = mm.clearance
    length = np.linalg.norm(robot.capsule_b_local - robot.capsule_a_local, axis=1).max()
    step = 0.5 * length / (SEGMENT_SAMPLES - 1) + 1e-12  # + round-off: some links sit exactly at c
    for codes, n in (([0], 150), ([mtypes.ARM_TABLE], 200)):
        cells = _cells(fmap, codes, n, rng)
        assert len(cells) >= 50
        targets = np.stack([root_flange(model, fmap, *cell) for cell in cells])
        q, valid = (np.asarray(x) for x in robot.ik(jnp.asarray(targets)))
        for n_, (i, j, a, b) in enumerate(cells):
            if codes == [0]:
                br = int(fmap.branch[i, j, a, b])
                d = capsule_table_distances(robot, q[n_, br], T_root, center, half)
                # a link exactly at the clearance is a tie that round-off decides (ROUNDOFF: 1e-9 m)
                assert np.all(d > c - ROUNDOFF), ((i, j, a, b), d)
            else:
                assert valid[n_].any()
                for br in np.flatnonzero(valid[n_]):
                    d = capsule_table_distances(robot, q[n_, br], T_root, center, half)
                    assert np.any(d <= c + step), ((i, j, a, b), br, d - c)


# --------------------------------------------------------------------------------------------------
# IK-infeasible cells: multi-start numeric IK.


def _fk_all(chain, q):
    return chain_fk_numpy(chain, q)[1]


def _multi_start_ik(robot, T_target, rng) -> float:
    """Best |12-vector pose error| of bounded least squares from IK_SEEDS seeds (uniform in the limits)."""
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)

    def resid(q):
        T = _fk_all(robot.chain, q)
        return np.concatenate([(T[:3, :3] - T_target[:3, :3]).ravel(), T[:3, 3] - T_target[:3, 3]])

    best = np.inf
    for _ in range(IK_SEEDS):
        q0 = rng.uniform(lo, hi)
        r = least_squares(resid, q0, bounds=(lo, hi), xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=60)
        best = min(best, float(np.linalg.norm(r.fun)))
        if best < IK_RESIDUAL_TOL:
            break
    return best


def test_ik_infeasible_cells_have_no_numeric_solution(model, fmap):
    """20 random `ik` cells: no bounded multi-start least-squares solution (residual > IK_RESIDUAL_TOL)."""
    rng = np.random.default_rng(SEED + 3)
    cells = _cells(fmap, [mtypes.IK], 20, rng)
    assert len(cells) == 20
    found = []
    for cell in cells:
        best = _multi_start_ik(model.robot, root_flange(model, fmap, *cell), rng)
        if best < IK_RESIDUAL_TOL:
            found.append((cell, best))
    assert not found, found


def test_multi_start_ik_finds_feasible_cells(model, fmap):
    """The oracle itself: it does find the solution of a few feasible cells (so 'none found' means something)."""
    rng = np.random.default_rng(SEED + 4)
    for cell in _cells(fmap, [0], 4, rng):
        assert _multi_start_ik(model.robot, root_flange(model, fmap, *cell), rng) < IK_RESIDUAL_TOL


# --------------------------------------------------------------------------------------------------
# Single-cell API vs the map.


def test_cell_codes_agree_with_map(mm, layout, fmap):
    """`cell_codes` of ONE cell (hand-table, ik, arm-table) = the map's code where the part checks passed."""
    rng = np.random.default_rng(SEED + 5)
    cells = _cells(fmap, [mtypes.HAND_TABLE, mtypes.IK, mtypes.ARM_TABLE, 0], 300, rng)
    arr = np.array(cells)
    fn = jax.jit(jax.vmap(lambda i, j, t, p: ref.cell_codes(mm, layout, i, j, t, p)))
    code, branch = fn(
        jnp.asarray(arr[:, 0]),
        jnp.asarray(arr[:, 1]),
        jnp.asarray(fmap.theta[arr[:, 2]]),
        jnp.asarray(fmap.phi[arr[:, 3]]),
    )
    want = fmap.rejected_by[tuple(arr.T)]
    diff = np.flatnonzero(np.asarray(code) != want)
    assert diff.size == 0, [(cells[k], int(np.asarray(code)[k]), int(want[k])) for k in diff[:5]]
    np.testing.assert_array_equal(np.asarray(branch)[want == 0], fmap.branch[tuple(arr.T)][want == 0])


# --------------------------------------------------------------------------------------------------
# Pieces.


def test_segment_aabb_separation_sign_matches_dense_sampling():
    """Random segments vs a box: margin > 0 ⇔ no sampled point of the segment is in the box (exact verdict)."""
    rng = np.random.default_rng(SEED + 6)
    center, half = np.array([0.1, -0.2, 0.3]), np.array([0.3, 0.2, 0.1])
    a = rng.uniform(-0.5, 0.7, size=(400, 3))
    b = a + rng.normal(scale=0.5, size=(400, 3))
    b[:20] = a[:20] + np.array([0.5, 0.0, 0.0])  # axis-parallel segments: the cross axes drop out
    fn = jax.jit(jax.vmap(ref.segment_aabb_separation, in_axes=(0, 0, None, None)))
    m = np.asarray(fn(jnp.asarray(a), jnp.asarray(b), jnp.asarray(center), jnp.asarray(half)))
    t = np.linspace(0.0, 1.0, 20001)[None, :, None]
    pts = a[:, None] + t * (b - a)[:, None]
    d = point_aabb_distance(pts, center, half).min(axis=1)
    step = np.linalg.norm(b - a, axis=1) / 20000
    clear = m > 1e-9
    hit = d == 0.0
    assert not np.any(clear & hit)
    assert not np.any((m < -1e-9) & (d > step))  # "meets" is never a sampling near-miss beyond one step
    assert np.all(m[clear] <= d[clear] + 1e-12)  # a lower bound on the distance
    assert clear.sum() >= 20 and hit.sum() >= 20, (clear.sum(), hit.sum())


def test_table_box_matches_design(model, mm, layout):
    center, half = (np.asarray(x) for x in ref.table_box(layout, mm))
    c_ref, h_ref = table_aabb(model)
    np.testing.assert_allclose(center, c_ref, atol=1e-15)
    np.testing.assert_allclose(half, h_ref, atol=1e-15)


def test_hand_boxes_match_gripper_states(model, mm):
    for i in (0, 1):
        w = float(model.grasps.widths[i])
        T, h = (np.asarray(x) for x in ref.hand_boxes(mm, jnp.asarray(w), jnp.float64))
        expected = hand_states(model, w, mm.retreat)
        np.testing.assert_allclose(T, np.stack([r[0] for r in expected]), atol=1e-15)
        np.testing.assert_allclose(h, np.stack([r[1] for r in expected]), atol=1e-15)


def test_rejected_by_names_contract():
    assert mtypes.REJECTED_BY_NAMES[:6] == (
        "feasible",
        "hand-object",
        "contact-area",
        "hand-table",
        "ik",
        "arm-table",
    )
    assert (mtypes.HAND_OBJECT, mtypes.CONTACT_AREA, mtypes.HAND_TABLE, mtypes.IK, mtypes.ARM_TABLE) == (
        1,
        2,
        3,
        4,
        5,
    )


def test_map_model_rejects_a_model_without_robot(model):
    with pytest.raises(ValueError, match="robot"):
        mtypes.map_model(dataclasses.replace(model, robot=None))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([np.float32, np.float64]))
def test_segment_against_an_axis_aligned_box_equals_its_cross_product_form_bit_for_bit(seed, dtype) -> None:
    """`maps.reference.segment_aabb_separation` writes h × e_k out; the value equals the form with
    ``jnp.cross(h, I)`` exactly, for random and for axis-parallel segments (masked cross axes)."""

    def with_cross(a, b, center, half):
        m, h = 0.5 * (a + b) - center, 0.5 * (b - a)
        face_gap = jnp.abs(m) - jnp.abs(h) - half
        cross = jnp.cross(h[None, :], jnp.eye(3, dtype=a.dtype))
        sq = jnp.sum(cross * cross, axis=1)
        ok = sq > PARALLEL_EDGE_EPS**2 * jnp.maximum(jnp.sum(h * h), 1e-30)
        n = cross / jnp.sqrt(jnp.where(ok, sq, 1.0))[:, None]
        cross_gap = jnp.abs(n @ m) - jnp.abs(n) @ half
        return jnp.maximum(jnp.max(face_gap), jnp.max(jnp.where(ok, cross_gap, -jnp.inf)))

    rng = np.random.default_rng(seed)
    a, b = rng.normal(scale=0.5, size=(2, 128, 3))
    b[::5, 1:] = a[::5, 1:]  # parallel to x
    b[1::5, :2] = a[1::5, :2]  # parallel to z
    center, half = rng.normal(scale=0.2, size=3), rng.uniform(0.05, 0.5, 3)
    args = (
        jnp.asarray(a, dtype),
        jnp.asarray(b, dtype),
        jnp.asarray(center, dtype),
        jnp.asarray(half, dtype),
    )
    got = jax.vmap(ref.segment_aabb_separation, in_axes=(0, 0, None, None))(*args)
    want = jax.vmap(with_cross, in_axes=(0, 0, None, None))(*args)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
