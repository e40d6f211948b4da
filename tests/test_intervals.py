"""Circular interval sets against dense boolean references, grid round trips and known boundaries."""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.planning.intervals import (
    TAU,
    IntervalSet,
    bisect_boundaries,
    grid_angles,
    grid_to_intervals,
    refine_endpoints,
)

SETTINGS = settings(max_examples=100, deadline=None)
#: Refinement target (rad) and the slack for float64 rounding of angles near 2π.
REFINE_TOL = 1e-6
ROUND = 1e-12

rows = st.integers(1, 60).flatmap(lambda n: st.lists(st.booleans(), min_size=n, max_size=n)).map(np.array)
special_rows = st.sampled_from(
    [
        np.zeros(7, bool),
        np.ones(7, bool),
        np.ones(1, bool),
        np.zeros(1, bool),
        np.array([1, 0], bool),
        np.array([0, 1], bool),
        np.array([1, 1, 0, 0, 1, 0, 1, 1], bool),  # a run through the wrap
        np.array([1, 0, 1, 1, 1, 1, 1, 1], bool),  # one False sample
    ]
)


def random_set(draw_lo, draw_w) -> IntervalSet:
    return IntervalSet.from_arrays(np.asarray(draw_lo), np.asarray(draw_lo) + np.asarray(draw_w))


interval_sets = (
    st.integers(0, 5)
    .flatmap(
        lambda k: st.tuples(
            st.lists(st.floats(-10.0, 10.0), min_size=k, max_size=k),
            st.lists(st.floats(0.0, 3.0), min_size=k, max_size=k),
        )
    )
    .map(lambda t: random_set(*t))
)


# ---------------------------------------------------------------- grid round trip


@SETTINGS
@given(row=st.one_of(rows, special_rows))
def test_grid_row_round_trip(row):
    s = IntervalSet.from_grid_row(row)
    n = row.size
    np.testing.assert_array_equal(s.contains(grid_angles(n)), row)
    np.testing.assert_array_equal(grid_to_intervals(row).rasterise(), row)
    # Half-step convention: each run of r samples has measure r·step.
    assert s.measure() == pytest.approx(np.count_nonzero(row) * TAU / n, abs=1e-12)
    if row.all():
        assert s.is_full()
    if not row.any():
        assert s.is_empty()


def test_wrap_run_is_one_interval():
    row = np.array([1, 1, 0, 0, 1, 0, 1, 1], bool)
    s = IntervalSet.from_grid_row(row)
    step = TAU / 8
    np.testing.assert_allclose(s.lo, [3.5 * step, 5.5 * step])
    np.testing.assert_allclose(s.hi, [4.5 * step, 9.5 * step])


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 40), p=st.floats(0.0, 1.0))
def test_batched_equals_per_row(seed, n, p):
    rng = np.random.default_rng(seed)
    grid = rng.random((3, 4, n)) < p
    grid[0, 0] = True
    grid[0, 1] = False
    batched = grid_to_intervals(grid)
    np.testing.assert_array_equal(batched.rasterise(), grid)
    for idx in np.ndindex(3, 4):
        ref = IntervalSet.from_grid_row(grid[idx])
        got = batched.row(idx)
        np.testing.assert_array_equal(got.lo, ref.lo)
        np.testing.assert_array_equal(got.hi, ref.hi)
        assert batched.count[idx] == ref.count


# ---------------------------------------------------------------- algebra


FINE_N = 20000


def dense(s: IntervalSet, x: np.ndarray) -> np.ndarray:
    return s.contains(x)


@SETTINGS
@given(a=interval_sets, b=interval_sets, phase=st.floats(0.0, 1.0))
def test_algebra_matches_dense_reference(a, b, phase):
    x = (np.arange(FINE_N) + phase) * TAU / FINE_N
    da, db = dense(a, x), dense(b, x)
    u, i, c = a | b, a & b, ~a
    # At an endpoint closed and open sets differ (and ulps of the wrap shift matter): skip those samples.
    ends = np.concatenate([a.lo, a.hi, b.lo, b.hi])
    far = circular_distance(x[:, None], ends[None, :]).min(axis=1, initial=np.inf) > 1e-9
    np.testing.assert_array_equal(dense(u, x)[far], (da | db)[far])
    np.testing.assert_array_equal(dense(i, x)[far], (da & db)[far])
    np.testing.assert_array_equal(dense(c, x)[far], ~da[far])
    for s, d in ((a, da), (b, db), (u, da | db), (i, da & db), (c, ~da)):
        # Sampled measure is off by at most one fine step at each endpoint.
        assert abs(s.measure() - np.count_nonzero(d) * TAU / FINE_N) <= (s.count + 1) * TAU / FINE_N
    assert a.measure() + b.measure() == pytest.approx(u.measure() + i.measure(), abs=1e-9)
    assert a.measure() + c.measure() == pytest.approx(TAU, abs=1e-9)
    assert a.union(a) == a and a & a == a


def test_contains_at_wrap():
    eps = 1e-9
    s = IntervalSet.from_degrees(350, 370)
    assert s.count == 1 and s.hi[0] > TAU
    np.testing.assert_array_equal(s.contains(np.array([0.0, TAU, -eps, TAU + eps, 4 * TAU])), True)
    assert not s.contains(math.radians(180))
    full = IntervalSet.full()
    np.testing.assert_array_equal(full.contains(np.array([0.0, TAU, -eps, TAU + eps, -1e-300])), True)
    near0 = IntervalSet.from_degrees(0, 10)
    np.testing.assert_array_equal(near0.contains(np.array([0.0, TAU, TAU + eps, -1e-300])), True)
    assert not near0.contains(-1e-3)
    assert IntervalSet.from_degrees(340, 350).contains(-math.radians(15))


def test_from_degrees_rules():
    assert IntervalSet.from_degrees(0, 360).is_full()
    a, b = IntervalSet.from_degrees(-10, 10), IntervalSet.from_degrees(350, 370)
    np.testing.assert_allclose(np.concatenate([a.lo, a.hi]), np.concatenate([b.lo, b.hi]), rtol=1e-15)
    for lo, hi in [(200, 100), (10, 10), (0, 361), (float("nan"), 1)]:
        with pytest.raises(RegraspInputError):
            IntervalSet.from_degrees(lo, hi)


def test_canonical_form_is_enforced():
    with pytest.raises(RegraspInputError):
        IntervalSet(np.array([1.0, 0.5]), np.array([2.0, 3.0]))
    with pytest.raises(RegraspInputError):
        IntervalSet(np.array([7.0]), np.array([8.0]))
    with pytest.raises(RegraspInputError):
        IntervalSet(np.array([0.0, 2.0]), np.array([1.0, 7.0]))  # the wrap overlaps the first
    s = IntervalSet.from_arrays(np.array([1.0, 0.5, 6.0]), np.array([2.0, 1.5, 6.5]))
    np.testing.assert_allclose(s.lo, [0.5, 6.0])
    np.testing.assert_allclose(s.hi, [2.0, 6.5])


def test_queries_and_json():
    s = IntervalSet.from_degrees(30, 40) | IntervalSet.from_degrees(350, 380)
    assert s.midpoint_of_widest() == pytest.approx(math.radians(5.0))
    pts = s.sample_points(3)
    assert pts.shape == (6,) and np.all(s.contains(pts))
    doc = json.loads(json.dumps(s.to_json()))
    assert doc["unit"] == "rad" and len(doc["intervals"]) == 2
    with pytest.raises(RegraspInputError):
        IntervalSet.empty().midpoint_of_widest()


# ---------------------------------------------------------------- refinement


def cos_pred(c: float, t: float, k: int = 1):
    return lambda phi: np.cos(k * (np.asarray(phi) - c)) > t


def circular_distance(a, b):
    d = np.mod(np.asarray(a) - np.asarray(b), TAU)
    return np.minimum(d, TAU - d)


@SETTINGS
@given(c=st.floats(0.0, TAU), t=st.floats(-0.95, 0.95), n=st.integers(12, 360), k=st.integers(1, 3))
def test_refined_endpoints_bracket_true_boundary(c, t, n, k):
    pred = cos_pred(c, t, k)
    row = pred(grid_angles(n))
    coarse = IntervalSet.from_grid_row(row)
    refined = IntervalSet.from_grid_row(row, refine=pred)
    # Still the same grid row, and every refined endpoint is a point where the predicate holds.
    np.testing.assert_array_equal(refined.contains(grid_angles(n)), row)
    assert refined.count == coarse.count
    if refined.is_full() or refined.is_empty():
        return
    ends = np.concatenate([refined.lo, refined.hi])
    # (up to the rounding of an angle past 2π taken back mod 2π, for boundaries exactly on a sample)
    held = [pred(np.mod(ends, TAU) + d) for d in (-ROUND, 0.0, ROUND)]
    assert np.all(np.logical_or.reduce(held))
    # Exact boundaries: cos(k(φ − c)) = t at φ = c + (±acos t + 2πm)/k.
    base = np.concatenate([np.arccos(t) + TAU * np.arange(k), -np.arccos(t) + TAU * np.arange(k)])
    exact = c + base / k
    # The grid only resolves boundaries it brackets; every refined endpoint must sit within tol of one.
    err = np.min(circular_distance(ends[:, None], exact[None, :]), axis=1)
    assert np.all(err <= REFINE_TOL + ROUND)
    # A 100x finer sampling agrees: fine samples strictly inside are True, those just outside False.
    fine = grid_angles(100 * n)
    inside = refined.contains(fine)
    clear = circular_distance(fine[:, None], ends[None, :]).min(axis=1) > REFINE_TOL + ROUND
    np.testing.assert_array_equal(pred(fine)[clear], inside[clear])


def test_refine_with_jax_predicate_and_rows():
    n = 72
    cs = np.array([0.3, 3.0, 6.1])
    theta = grid_angles(n)
    grid = np.cos(theta[None, :] - cs[:, None]) > 0.4
    ri = grid_to_intervals(grid)

    def pred(rows, ang):
        return np.asarray(jnp.cos(jnp.asarray(ang) - jnp.asarray(cs)[rows]) > 0.4)

    refined, kept = ri.refine(pred)
    assert int(kept) == 0
    np.testing.assert_array_equal(refined.rasterise(), grid)
    for r, c in enumerate(cs):
        s = refined.row(r)
        assert s.count == 1
        assert circular_distance(s.lo[0], c - math.acos(0.4)) <= REFINE_TOL + ROUND
        assert circular_distance(s.hi[0], c + math.acos(0.4)) <= REFINE_TOL + ROUND


def test_refine_keeps_grid_value_when_predicate_disagrees():
    n = 36
    row = np.zeros(n, bool)
    row[5:10] = True
    s = IntervalSet.from_grid_row(row)
    same = refine_endpoints(s, lambda phi: np.zeros(np.shape(phi), bool), n)
    np.testing.assert_array_equal(same.lo, s.lo)
    np.testing.assert_array_equal(same.hi, s.hi)


def test_bisect_boundaries_true_side():
    pred = lambda x: np.asarray(x) < 1.0  # noqa: E731
    b = bisect_boundaries(pred, np.array([0.9, 0.5]), np.array([1.1, 1.5]), tol=1e-9)
    assert np.all(b < 1.0) and np.all(b > 1.0 - 1e-9)
