"""Regrasp search against an independent brute-force BFS on the dense grid, hand-made maps, diagnoses."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.planning.intervals import TAU, IntervalSet, grid_angles
from regrasp_jax.planning.search import Endpoint, GraspRows, SearchResult, brute_force_bfs, search

SETTINGS = settings(max_examples=60, deadline=None)
#: Endpoint refinement reaches the exact boundary to this (rad): the search's bisection tolerance.
REFINE_TOL = 1e-6

maps = st.tuples(
    st.integers(1, 4),  # n_grasp
    st.integers(1, 3),  # n_place
    st.integers(1, 12),  # n_theta
    st.integers(1, 12),  # n_phi
    st.floats(0.05, 0.4),  # density
    st.integers(0, 2**31 - 1),  # seed
)


def random_case(n_grasp, n_place, n_theta, n_phi, density, seed):
    rng = np.random.default_rng(seed)
    grid = rng.random((n_grasp, n_place, n_theta, n_phi)) < density
    start = rng.random((n_grasp, n_theta)) < 0.15
    goal = rng.random((n_grasp, n_theta)) < 0.15
    return rng, grid, start, goal


def count(res: SearchResult) -> float:
    return math.inf if res.regrasps is None else res.regrasps


def grid_samples(s: IntervalSet, n: int) -> set[int]:
    return {int(k) for k in np.flatnonzero(s.contains(grid_angles(n)))}


def check_path(rows: GraspRows, res: SearchResult, start: Endpoint, goal: Endpoint) -> None:
    """Consecutive grasp and placement sets share feasible cells at the grid samples, both ways."""
    assert res.status == "solved" and res.path is not None
    grid, extra = rows.grid, rows.extra
    assert extra is not None
    _, _, n_theta, n_phi = grid.shape
    grasps, places = res.path[0::2], res.path[1::2]
    assert len(grasps) == res.regrasps + 1 and len(places) == res.regrasps
    assert all(g.kind == "grasp" for g in grasps) and all(p.kind == "placement" for p in places)
    for g in grasps:
        assert g.samples or g.exact_rows or not g.angles.is_empty()
        assert grid_samples(g.angles, n_theta) == set(g.samples)
        assert all(int(rows.extra_class[k]) == g.cls for k in g.exact_rows)
    for p in places:
        assert p.samples and grid_samples(p.angles, n_phi) == set(p.samples)

    def holds(g, j: int, b: int) -> bool:
        return any(grid[g.cls, j, a, b] for a in g.samples) or any(extra[k, j, b] for k in g.exact_rows)

    for s, p in enumerate(places):
        for g in (grasps[s], grasps[s + 1]):
            assert all(holds(g, p.cls, b) for b in p.samples)
            assert all(any(grid[g.cls, p.cls, a, b] for b in p.samples) for a in g.samples)
            assert all(any(extra[k, p.cls, b] for b in p.samples) for k in g.exact_rows)
    first, last = grasps[0], grasps[-1]
    s_set = start.sets.get(first.cls, IntervalSet.empty())
    g_set = goal.sets.get(last.cls, IntervalSet.empty())
    assert set(first.samples) <= grid_samples(s_set, n_theta)
    assert set(first.exact_rows) <= set(start.exact_rows.get(first.cls, [])) | {
        k for k in range(rows.n_extra) if s_set.contains(rows.extra_theta[k])
    }
    assert set(last.samples) <= grid_samples(g_set, n_theta)
    assert set(last.exact_rows) <= set(goal.exact_rows.get(last.cls, [])) | {
        k for k in range(rows.n_extra) if g_set.contains(rows.extra_theta[k])
    }


# ------------------------------------------------------------------------------------- the oracle


def test_bfs_chain_needs_two_regrasps():
    # (0, 0) -P0@0- (1, 0) -P1@1- (2, 0): two placements; nothing shorter.
    grid = np.zeros((3, 2, 1, 2), bool)
    grid[0, 0, 0, 0] = grid[1, 0, 0, 0] = True
    grid[1, 1, 0, 1] = grid[2, 1, 0, 1] = True
    assert brute_force_bfs(grid, [(0, 0)], [(2, 0)]) == 2
    assert brute_force_bfs(grid, [(2, 0)], [(0, 0)]) == 2
    assert brute_force_bfs(grid, [(0, 0)], [(1, 0)]) == 1
    assert brute_force_bfs(grid, [(0, 0), (2, 0)], [(2, 0)]) == 0


def test_bfs_disconnected_pair():
    grid = np.zeros((2, 1, 2, 2), bool)
    grid[0, 0, 0, 0] = grid[0, 0, 1, 0] = True  # class 0's two angles meet at φ_0
    grid[1, 0, 0, 1] = True  # class 1 only at φ_1, which nobody else uses
    assert brute_force_bfs(grid, [(0, 0)], [(0, 1)]) == 1
    assert brute_force_bfs(grid, [(0, 0)], [(1, 0)]) is None
    mask = np.array([[True, False], [False, False]])
    assert brute_force_bfs(grid, mask, [(1, 0)]) is None


# ------------------------------------------------------------------------------ random small maps


@SETTINGS
@given(maps)
def test_count_equals_brute_force(case):
    _, grid, start, goal = random_case(*case)
    rows = GraspRows(grid)
    s, g = Endpoint.from_grid(start), Endpoint.from_grid(goal)
    res = search(rows, s, g, max_regrasps=64)
    assert res.regrasps == brute_force_bfs(grid, start, goal)
    assert (res.status == "solved") == (res.regrasps is not None)
    if res.status == "solved":
        check_path(rows, res, s, g)
        assert len(res.levels) == res.regrasps + 1
    else:
        assert res.diagnosis and res.path is None


@SETTINGS
@given(maps)
def test_exact_rows_equal_brute_force_on_the_fine_grid(case):
    # The odd rows of a grid with 2·n_theta rows, given as exact rows beside the even (grid) rows, must
    # give exactly the fine grid's answer: nothing snapped, nothing lost.
    n_grasp, n_place, n_theta, n_phi, density, seed = case
    rng, fine, _, _ = random_case(n_grasp, n_place, 2 * n_theta, n_phi, density, seed)
    start = rng.random((n_grasp, 2 * n_theta)) < 0.15
    goal = rng.random((n_grasp, 2 * n_theta)) < 0.15
    ci, ca = np.meshgrid(np.arange(n_grasp), np.arange(n_theta), indexing="ij")
    rows = GraspRows(
        fine[:, :, 0::2],
        extra_class=ci.ravel(),
        extra_theta=TAU * (2 * ca.ravel() + 1) / (2 * n_theta),
        extra=fine[:, :, 1::2].transpose(0, 2, 1, 3).reshape(-1, n_place, n_phi),
    )
    s = Endpoint({i: IntervalSet.from_grid_row(start[i]) for i in range(n_grasp)})
    g = Endpoint({i: IntervalSet.from_grid_row(goal[i]) for i in range(n_grasp)})
    best = brute_force_bfs(fine, start, goal)
    # Refining on the map's own nearest-cell predicate moves the ends by less than half a step: the
    # same answer, reached through the interval unions instead of the boolean ones.
    for r in (rows, dataclasses.replace(rows, refine=hidden_predicate(fine))):
        res = search(r, s, g, max_regrasps=64)
        assert res.regrasps == best
        if res.status == "solved":
            check_path(r, res, s, g)


def hidden_predicate(hidden: np.ndarray):
    """The exact predicate of a map known on a finer hidden grid: the nearest hidden cell."""
    n_t, n_p = hidden.shape[2], hidden.shape[3]

    def pred(i, j, theta, phi):
        a = np.mod(np.rint(np.asarray(theta) * n_t / TAU).astype(np.int64), n_t)
        b = np.mod(np.rint(np.asarray(phi) * n_p / TAU).astype(np.int64), n_p)
        return hidden[np.asarray(i), np.asarray(j), a, b]

    return pred


@SETTINGS
@given(maps)
def test_refinement_never_needs_more(case):
    # Hidden map at twice the resolution in ϑ and φ; the search sees its even samples and, as exact
    # rows, some odd ϑ rows. Refining on the hidden predicate may find links between φ samples: never
    # more regrasps than without, never fewer than the hidden map itself allows.
    n_grasp, n_place, n_theta, n_phi, density, seed = case
    rng, hidden, _, _ = random_case(n_grasp, n_place, 2 * n_theta, 2 * n_phi, density, seed)
    start = rng.random((n_grasp, n_theta)) < 0.15
    goal = rng.random((n_grasp, n_theta)) < 0.15
    odd = np.argwhere(rng.random((n_grasp, n_theta)) < 0.5)
    kw = dict(
        extra_class=odd[:, 0],
        extra_theta=TAU * (2 * odd[:, 1] + 1) / (2 * n_theta),
        extra=hidden[odd[:, 0], :, 2 * odd[:, 1] + 1, 0::2].reshape(-1, n_place, n_phi),
    )
    grid = hidden[:, :, 0::2, 0::2]
    pred = hidden_predicate(hidden)
    th, ph = np.meshgrid(grid_angles(n_theta), grid_angles(n_phi), indexing="ij")
    ii, jj = np.arange(n_grasp)[:, None, None, None], np.arange(n_place)[None, :, None, None]
    assert np.array_equal(pred(ii, jj, th[None, None], ph[None, None]), grid)
    s, g = Endpoint.from_grid(start), Endpoint.from_grid(goal)
    plain = search(GraspRows(grid, **kw), s, g, max_regrasps=64)
    refined = search(GraspRows(grid, **kw, refine=pred), s, g, max_regrasps=64)
    assert count(refined) <= count(plain)
    # A grid set holds its half cells, whose ends are the odd rows: those count as start/goal nodes.
    fine_angles = grid_angles(2 * n_theta)
    fine_start = np.stack([s.sets[i].contains(fine_angles) for i in range(n_grasp)])
    fine_goal = np.stack([g.sets[i].contains(fine_angles) for i in range(n_grasp)])
    best = brute_force_bfs(hidden, fine_start, fine_goal)
    assert count(refined) >= (math.inf if best is None else best)
    if refined.status == "solved":
        assert refined.path is not None
        assert all(not st_.angles.is_empty() or st_.exact_rows for st_ in refined.path)


# ---------------------------------------------------------------------------------- hand-made maps


def test_zero_regrasps_when_start_satisfies_goal():
    grid = np.zeros((2, 1, 8, 4), bool)
    grid[0, 0, 2, 1] = True
    rows = GraspRows(
        grid, extra_class=[0], extra_theta=[math.radians(100.0)], extra=np.zeros((1, 1, 4), bool)
    )
    goal = Endpoint({0: IntervalSet.from_degrees(80, 110)})
    res = search(rows, Endpoint.held(0, rows), goal)
    assert res.status == "solved" and res.regrasps == 0
    assert res.path is not None and len(res.path) == 1 and res.path[0].exact_rows == (0,)
    # Sets: a non-empty intersection is enough, even with no grid sample in it.
    res = search(rows, Endpoint({0: IntervalSet.from_degrees(100, 104)}), goal)
    assert res.regrasps == 0 and res.path is not None
    assert res.path[0].angles == IntervalSet.from_degrees(100, 104)


def test_exact_start_row_is_used_exactly():
    # Class 0 held at 0.3 rad: its exact row reaches placement 0 at φ_0, where class 1 at ϑ_2 takes over.
    # The nearest grid row (ϑ_0 = 0) reaches no placement at all, so snapping would say infeasible.
    grid = np.zeros((2, 1, 4, 4), bool)
    grid[1, 0, 2, 0] = True
    extra = np.zeros((1, 1, 4), bool)
    extra[0, 0, 0] = True
    rows = GraspRows(grid, extra_class=[0], extra_theta=[0.3], extra=extra)
    goal = Endpoint({1: IntervalSet.from_degrees(170, 190)})
    res = search(rows, Endpoint.held(0, rows), goal)
    assert res.status == "solved" and res.regrasps == 1
    check_path(rows, res, Endpoint.held(0, rows), goal)
    assert res.path is not None
    assert res.path[0].exact_rows == (0,) and res.path[0].samples == ()
    assert res.path[1].cls == 0 and res.path[1].samples == (0,)
    assert res.path[2].cls == 1 and res.path[2].samples == (2,)
    assert brute_force_bfs(grid, [(0, 0)], [(1, 2)]) is None
    snapped = np.zeros((2, 4), bool)
    snapped[0, 0] = True
    assert search(GraspRows(grid), Endpoint.from_grid(snapped), goal).status == "infeasible"


def test_goal_range_between_samples_uses_its_endpoint_rows():
    # The goal range [40°, 50°] holds no grid ϑ sample (0°, 90°, ...): only its endpoint rows count.
    grid = np.zeros((2, 1, 4, 4), bool)
    grid[0, 0, 0, 3] = True
    extra = np.zeros((2, 1, 4), bool)
    extra[1, 0, 3] = True  # the 50° endpoint row of class 1 shares φ_3 with class 0 at ϑ_0
    rows = GraspRows(grid, extra_class=[1, 1], extra_theta=np.radians([40.0, 50.0]), extra=extra)
    goal = Endpoint({1: IntervalSet.from_degrees(40, 50)}, {1: [0, 1]})
    start = Endpoint({0: IntervalSet.from_degrees(-10, 10)})
    res = search(rows, start, goal)
    assert res.regrasps == 1 and res.path is not None
    assert res.path[-1].exact_rows == (1,)
    check_path(rows, res, start, goal)


def test_different_components_are_diagnosed():
    # Classes 0 and 1 meet at placement 0; classes 2 and 3 at placement 1; nothing joins the pairs.
    grid = np.zeros((4, 2, 4, 4), bool)
    grid[0, 0, :, 0] = grid[1, 0, :, 0] = True
    grid[2, 1, :, 2] = grid[3, 1, :, 2] = True
    start = Endpoint({0: IntervalSet.full()})
    goal = Endpoint({3: IntervalSet.from_degrees(80, 100)})
    res = search(GraspRows(grid), start, goal)
    assert res.status == "infeasible" and res.regrasps is None and res.path is None
    assert res.reachable_from_start == [0, 1]
    assert "different components" in res.diagnosis
    assert "[0, 1]" in res.diagnosis and "[3]" in res.diagnosis and "[2, 3]" in res.diagnosis


def test_start_and_goal_without_placements_are_diagnosed():
    grid = np.zeros((2, 1, 4, 4), bool)
    grid[1, 0, 1, 1] = True
    rows = GraspRows(grid, extra_class=[0], extra_theta=[0.5], extra=np.zeros((1, 1, 4), bool))
    res = search(rows, Endpoint.held(0, rows), Endpoint({1: IntervalSet.full()}))
    assert res.status == "infeasible"
    assert res.diagnosis.startswith("the start grasp is compatible with no placement")
    assert "class 0 at 28.6°" in res.diagnosis
    res = search(rows, Endpoint({1: IntervalSet.full()}), Endpoint({0: IntervalSet.from_degrees(10, 20)}))
    assert res.diagnosis.startswith("the goal class is reachable from no placement")
    assert "class 0 in [10.0°, 20.0°]" in res.diagnosis
    res = search(rows, Endpoint({1: IntervalSet.empty()}), Endpoint({1: IntervalSet.full()}))
    assert res.diagnosis.startswith("the start allows no grasp")


def test_regrasp_limit():
    grid = np.zeros((3, 2, 1, 2), bool)
    grid[0, 0, 0, 0] = grid[1, 0, 0, 0] = True
    grid[1, 1, 0, 1] = grid[2, 1, 0, 1] = True
    start, goal = Endpoint({0: IntervalSet.full()}), Endpoint({2: IntervalSet.full()})
    assert search(GraspRows(grid), start, goal).regrasps == 2
    res = search(GraspRows(grid), start, goal, max_regrasps=1)
    assert res.status == "infeasible" and "within 1 regrasps" in res.diagnosis
    assert res.reachable_from_start == [0, 1, 2]


def test_refinement_sharpens_the_sets():
    # One class, one placement: feasible iff φ ∈ [0.3, 2.0] rad, at any ϑ. Without refinement Φ has
    # half-step ends; with it, the exact ends. The count does not change.
    n = 16
    lo_b, hi_b = 0.3, 2.0

    def pred(i, j, theta, phi):
        return (np.asarray(phi) >= lo_b) & (np.asarray(phi) <= hi_b) & (np.asarray(theta) > -1.0)

    grid = np.broadcast_to(pred(0, 0, 0.0, grid_angles(n)), (1, 1, n, n)).copy()
    start = Endpoint({0: IntervalSet.from_degrees(0, 10)})
    goal = Endpoint({0: IntervalSet.from_degrees(180, 190)})
    plain = search(GraspRows(grid), start, goal)
    refined = search(GraspRows(grid, refine=pred), start, goal)
    assert plain.regrasps == refined.regrasps == 1
    phi_plain, phi_ref = plain.levels[0].phi[0], refined.levels[0].phi[0]
    step = TAU / n
    assert phi_plain.lo[0] == pytest.approx(step * 0.5) and phi_plain.hi[0] == pytest.approx(step * 5.5)
    assert abs(phi_ref.lo[0] - lo_b) <= REFINE_TOL and abs(phi_ref.hi[0] - hi_b) <= REFINE_TOL
    assert refined.path is not None and abs(refined.path[1].angles.lo[0] - lo_b) <= REFINE_TOL


def test_bad_endpoints_are_refused():
    rows = GraspRows(
        np.zeros((2, 1, 4, 4), bool), extra_class=[1], extra_theta=[0.1], extra=np.zeros((1, 1, 4))
    )
    with pytest.raises(RegraspInputError, match="class 5"):
        search(rows, Endpoint({5: IntervalSet.full()}), Endpoint({0: IntervalSet.full()}))
    with pytest.raises(RegraspInputError, match="exact row 0"):
        search(rows, Endpoint({0: IntervalSet.empty()}, {0: [0]}), Endpoint({0: IntervalSet.full()}))
    with pytest.raises(RegraspInputError, match="must match"):
        GraspRows(np.zeros((1, 1, 4, 4), bool), extra_class=[0], extra_theta=[0.1, 0.2])
