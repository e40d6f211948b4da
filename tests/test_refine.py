"""Certified coarse-to-fine maps: the Lipschitz bounds hold, and the refined grid is the dense grid.

The bounds are checked against finite differences of the margins along densely sampled rows (a bound
L on |m'| over a span means |m(x) − m(y)| ≤ L·|x − y| for every two samples in it); the refined map
against ``grid.compute_map`` cell by cell, on the task's layout and at random table points.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from regrasp_jax.maps import grid, refine
from regrasp_jax.maps import types as mtypes

N_THETA, N_PHI = 12, 144  # small maps; steps (12, 4, 1) divide N_PHI, three levels
STEPS = (12, 4, 1)
N_FINE = 33  # samples per span in the bound checks
# float64 round-off of margins of order 1 m or 1 rad, differenced over 1/32 of a span
ROUND_OFF = 1e-9


@pytest.fixture(scope="module")
def dense(mm, layout):
    return grid.compute_map(mm, layout, N_THETA, N_PHI, progress=False)


def _samples(mm, layout, rows, phis):
    """sample_margins of (n_row,) rows at (n_row, n_phi) angles: dict of (n_row, n_phi, ...) arrays."""
    one = lambda a, b, t, p: refine.sample_margins(mm, layout, a, b, t, p)  # noqa: E731
    fn = jax.jit(jax.vmap(jax.vmap(one, (None, None, None, 0))))
    i, j, th = rows
    out = fn(jnp.asarray(i), jnp.asarray(j), jnp.asarray(th), jnp.asarray(phis))
    return {k: np.asarray(v) for k, v in out.items()}


def test_lipschitz_bounds_hold_along_rows(mm, layout):
    """Every margin the certificate uses changes by at most L·Δφ between samples of a span."""
    rng = np.random.default_rng(7)
    n = 24
    rows = (
        rng.integers(0, mm.n_grasp, n).astype(np.int32),
        rng.integers(0, mm.n_place, n).astype(np.int32),
        rng.uniform(0.0, 2.0 * np.pi, n),
    )
    h = np.deg2rad(8.0)
    starts = rng.uniform(0.0, 2.0 * np.pi, n)
    C = refine._constants(mm, jnp.float64)
    checked = {"hand": 0, "reach": 0, "slack": 0, "capsule": 0}
    every = _samples(mm, layout, rows, starts[:, None] + np.linspace(0.0, h, N_FINE)[None, :])
    for r in range(n):
        S = {k: v[r] for k, v in every.items()}
        A = {k: jnp.asarray(v[0]) for k, v in S.items()}
        B = {k: jnp.asarray(v[-1]) for k, v in S.items()}
        L = {k: np.asarray(v) for k, v in refine.lipschitz_bounds(C, A, B, jnp.asarray(h)).items()}
        step = h / (N_FINE - 1)
        pairs = {
            "hand": [("hand_lo", L["hand"]), ("hand_up", L["hand"])],
            "reach": [("reach", L["reach"])],
            "slack": [("slack", L["slack"])],
            "capsule": [("cap_lo", L["capsule"]), ("cap_up", L["capsule"])],
        }
        for group, items in pairs.items():
            for key, bound in items:
                change = np.max(np.abs(np.diff(S[key], axis=0)), axis=0)
                bound = np.broadcast_to(bound, change.shape)
                finite = np.isfinite(bound)
                assert np.all(change[finite] <= bound[finite] * step + ROUND_OFF), (key, r)
                checked[group] += int(finite.sum())
    # the bounds exist for most of what the certificate uses (the test is not vacuous)
    assert all(v > 0 for v in checked.values()), checked


def test_rate_bounds_vanish_at_the_wrist_singularity(mm, layout):
    """θ5 = 0 at an end: no bound for θ4 and θ6 (those spans are sampled densely), θ5's stays."""
    row = (np.array([0], np.int32), np.array([0], np.int32), np.array([0.3]))
    S = _samples(mm, layout, row, np.zeros((1, 1)))
    A = {k: jnp.asarray(v[0, 0]) for k, v in S.items()}
    A["t5"] = jnp.zeros(8)
    C = refine._constants(mm, jnp.float64)
    L = np.asarray(refine.lipschitz_bounds(C, A, A, jnp.asarray(0.01))["slack"])
    finite = np.isfinite(L[:, :3]).all(axis=1)
    assert finite.any()
    assert np.all(np.isinf(L[finite][:, [3, 5]]))
    assert np.all(np.isfinite(L[finite][:, 4]))


def _check(refined, fmap):
    differ = refined.grid != fmap.grid
    assert not differ.any(), np.argwhere(differ)[:5]
    assert refined.contradicted == 0
    assert np.all(refined.grid[refined.evaluated] == fmap.grid[refined.evaluated])
    assert 0 < refined.cells_evaluated < refined.cells_dense


def test_refined_map_is_the_dense_map(mm, layout, dense):
    refined = refine.refined_map(mm, layout, N_THETA, N_PHI, STEPS, progress=False)
    _check(refined, dense)
    assert refined.spans[0, 0] > 0 and refined.spans[1].sum() > 0  # both levels certify something
    print(f"\nsaving {refined.saving:.2f}x, spans per level {refined.spans.tolist()}")


@pytest.mark.parametrize("seed", [1, 2])
def test_refined_map_is_the_dense_map_at_random_table_points(mm, layout, seed):
    rng = np.random.default_rng(seed)
    H = np.asarray(layout.table_point).copy()
    half = 0.5 * np.asarray(mm.table_size) - 0.05
    H[:2] = np.asarray(layout.table_center) + rng.uniform(-half, half)
    H[2] = rng.uniform(0.2, 0.5)
    moved = mtypes.Layout(jnp.asarray(H), layout.table_center, layout.T_world_root)
    fmap = grid.compute_map(mm, moved, N_THETA, N_PHI, progress=False)
    _check(refine.refined_map(mm, moved, N_THETA, N_PHI, STEPS, progress=False), fmap)


@pytest.mark.parametrize("steps", [(5, 1), (12, 5, 1), (12, 4), (), (4, 4, 1)])
def test_steps_that_do_not_nest_are_refused(mm, layout, steps):
    with pytest.raises(ValueError, match="steps"):
        refine.refined_map(mm, layout, N_THETA, N_PHI, steps, progress=False)
