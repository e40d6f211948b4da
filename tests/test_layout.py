"""Layout objective and optimiser: derivatives, finiteness, exact reproducibility, bounds, report.

Maps here are coarse (12 × 12) so the module stays fast; the benchmark (scripts/bench_layout.py) runs
the real resolution.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from regrasp_jax.layout import optimise as L
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import compiler_options
from regrasp_jax.maps.grid import compute_map
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task

TASK = Path(__file__).resolve().parent.parent / "scripts" / "tasks" / "l_bracket_grasp.yaml"
RES = (12, 12)
TAU = 0.05  # rad-like: the smooth objective's temperature for the derivative tests (smooth max at 5e-3)
FD_STEP = 1e-5  # m for x, y, z and rad for yaw: central differences in float64 (error ~ h² f''' + eps/h)
FD_RTOL = 1e-4  # relative to the gradient's norm: central-difference truncation and round-off
FD_ATOL = 1e-8  # absolute floor: components that are ~0 (the metric is flat there)
AD_TOL = 1e-10  # jacfwd vs jacrev: the same arithmetic in another order, float64 round-off only
# A one-off derivative program compiled without LLVM's optimisation passes (the same float64
# arithmetic): the reverse-mode program took 65 s to compile with them, 23 s without.
QUICK = compiler_options(quick=True)


@pytest.fixture(scope="module")
def task():
    return load_task(TASK)


@pytest.fixture(scope="module")
def model(task):
    return load_model(task)


@pytest.fixture(scope="module")
def mm(model):
    return mtypes.map_model(model)


@pytest.fixture(scope="module")
def obj4(model, mm):
    """Objective over all four parameters."""
    return L.objective(mm, L.layout_params(model, ("x", "y", "z", "yaw")), RES)


@pytest.fixture(scope="module")
def metric_fn(obj4):
    return jax.jit(obj4.soft_metric)


@pytest.fixture(scope="module")
def grad_fwd(obj4):
    return jax.jit(jax.jacfwd(obj4.soft_metric))


@pytest.fixture(scope="module")
def report(task, model):
    return L.layout_report(task, ("x", "y"), RES, model=model, grid=3, n_starts=2, steps=3)


def _central(f, x, h):
    g = np.zeros_like(x)
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = h
        g[k] = (float(f(jnp.asarray(x + e))) - float(f(jnp.asarray(x - e)))) / (2 * h)
    return g


def test_gradients_match_central_differences_at_random_layouts(obj4, metric_fn, grad_fwd) -> None:
    """Away from kinks (FD at h and 2h agree), jacfwd equals central differences with step FD_STEP."""
    rng = np.random.default_rng(0)
    p = obj4.params
    tau = jnp.asarray(TAU)
    f = lambda v: metric_fn(v, tau)  # noqa: E731
    checked = 0
    for _ in range(4):
        x = p.project(p.denormalise(rng.uniform(0.1, 0.9, p.n)))
        g = np.asarray(grad_fwd(jnp.asarray(x), tau))
        fd = _central(f, x, FD_STEP)
        fd2 = _central(f, x, 2 * FD_STEP)
        scale = max(float(np.linalg.norm(fd)), 1e-6)
        if np.linalg.norm(fd - fd2) > 0.25 * FD_RTOL * scale:  # a kink within 2h: not a smooth point
            continue
        assert np.all(np.isfinite(g))
        np.testing.assert_allclose(g, fd, rtol=0, atol=FD_RTOL * scale + FD_ATOL)
        checked += 1
        if checked == 3:
            break  # the fourth layout is a spare, for when one of the first three is at a kink
    assert checked >= 3, "too few smooth random layouts"


def test_jacfwd_equals_jacrev(obj4, grad_fwd) -> None:
    x = jnp.asarray(obj4.params.initial() + np.array([-0.05, 0.03, 0.02, 0.2]))
    tau = jnp.asarray(TAU)
    g_fwd = np.asarray(grad_fwd(x, tau))
    g_rev = np.asarray(jax.jit(jax.jacrev(obj4.soft_metric), compiler_options=QUICK)(x, tau))
    assert np.all(np.isfinite(g_fwd)) and np.linalg.norm(g_fwd) > 0
    np.testing.assert_allclose(g_fwd, g_rev, rtol=0, atol=AD_TOL * max(1.0, float(np.linalg.norm(g_fwd))))


def test_finite_where_a_margin_crosses_zero_and_out_of_the_workspace(obj4, mm, metric_fn, grad_fwd) -> None:
    """Finite values and gradients where a cell's best IK margin is exactly 0 (H moved out along x until
    the arm stops reaching it), with H far outside the reach, under the robot, and above the shoulder."""
    p = obj4.params
    x0 = p.initial()

    @jax.jit
    def best_ik(x, i, theta):
        v = jnp.asarray(x0).at[0].set(x)
        with jax.numpy_rank_promotion("allow"):
            return jnp.max(ref.cell_margins(mm, p.layout(v), i, 0, theta, 0.0)["ik"])

    for i, theta in zip(obj4.rows_i, obj4.rows_theta, strict=True):
        if best_ik(x0[0], i, theta) > 0:
            break
    lo, hi = float(x0[0]), 3.0
    assert best_ik(lo, i, theta) > 0 > best_ik(hi, i, theta)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if best_ik(mid, i, theta) > 0 else (lo, mid)
    x_zero = 0.5 * (lo + hi)
    assert abs(float(best_ik(x_zero, i, theta))) < 1e-9
    points = [np.array([x_zero, x0[1], x0[2], 0.0])]
    points += [
        np.array([3.0, 2.0, 0.35, 0.0]),
        np.array([0.0, 0.0, 0.35, 0.0]),
        np.array([0.5, 0.0, 5.0, 3.0]),
    ]
    for tau in (TAU, 1e-3):
        for v in points:
            val = float(metric_fn(jnp.asarray(v), jnp.asarray(tau)))
            g = np.asarray(grad_fwd(jnp.asarray(v), jnp.asarray(tau)))
            assert np.isfinite(val) and 0.0 <= val <= 1.0
            assert np.all(np.isfinite(g)), (v, tau, g)
    # far out of reach nothing is feasible: the metric is ~0
    assert float(metric_fn(jnp.asarray(points[1]), jnp.asarray(1e-3))) < 1e-6


def test_exact_metric_of_grid_counts_ordered_pairs() -> None:
    grid = np.zeros((3, 2, 2, 4), dtype=bool)
    grid[0, 0, 1, 2] = grid[1, 0, 0, 2] = True  # classes 0 and 1 share (j=0, φ_2)
    grid[2, 1, 0, 0] = True  # class 2 alone on placement 1
    assert L.exact_metric_of_grid(grid) == pytest.approx(2 / 6)
    grid[1, 1, 1, 0] = True  # now 1 and 2 share (j=1, φ_0)
    assert L.exact_metric_of_grid(grid) == pytest.approx(4 / 6)


def test_soft_metric_tends_to_the_exact_one(model, mm) -> None:
    obj = L.objective(mm, L.layout_params(model, ("x", "y")), RES)
    x = obj.params.initial()
    exact = obj.exact(x)
    soft = float(jax.jit(obj.soft_metric)(jnp.asarray(x), jnp.asarray(1e-3)))
    n = mm.n_grasp
    assert abs(soft - exact) <= 2.0 / (n * (n - 1)) + 1e-9  # at most ~2 ordered pairs on the threshold


def test_report_follows_the_contract(report, model) -> None:
    assert report["schema"] == "regrasp-layout/1"
    assert report["parameters"] == ["x", "y"]
    assert isinstance(report["metric"], str) and "higher is better" in report["metric"]
    for key in ("initial", "optimised", "grid_search"):
        e = report[key]
        assert set(e["values"]) == {"x", "y"}
        assert len(e["table_point"]) == 3 and 0.0 <= e["metric"] <= 1.0
        assert e["table_point"][:2] == [e["values"]["x"], e["values"]["y"]]
        assert e["table_point"][2] == pytest.approx(float(model.task.table.point[2]))
    # optimised: 1 initial map + 2 starts × (3 smooth steps + 1 exact end point)
    assert report["optimised"]["evaluations"] == 1 + 2 * (3 + 1)
    assert report["grid_search"]["evaluations"] <= 9


def test_reported_metrics_are_reproducible_with_a_fresh_map(report, task) -> None:
    """The exact metric at each reported H equals a fresh compute_map at task.with_overrides(H)."""
    for key in ("initial", "optimised", "grid_search"):
        e = report[key]
        t = task.with_overrides(table_point=e["table_point"])
        m = load_model(t)
        with jax.numpy_rank_promotion("allow"):
            fmap = compute_map(mtypes.map_model(m), mtypes.layout_of(m, jnp.float64), *RES, progress=False)
        assert L.exact_metric_of_grid(fmap.grid) == e["metric"], key


def test_optimiser_stays_in_bounds_and_never_worsens(report, model) -> None:
    lp = L.layout_params(model, ("x", "y"))
    for path in report["path"]:
        assert len(path) == 3 + 1
        for values in path:
            assert lp.contains(lp.vector(values), tol=1e-12), values
    assert lp.contains(lp.vector(report["optimised"]["values"]), tol=1e-12)
    assert report["optimised"]["metric"] >= report["initial"]["metric"]


def test_projection_lands_in_bounds(model) -> None:
    lp = L.layout_params(model, ("x", "y", "z", "yaw"))
    rng = np.random.default_rng(1)
    for _ in range(200):
        v = lp.project(rng.uniform(-3.0, 3.0, 4) * np.array([1.0, 1.0, 1.0, 2.0]))
        assert lp.contains(v, tol=1e-12), v
    assert lp.contains(lp.project(lp.initial()))
    np.testing.assert_allclose(lp.project(lp.initial()), lp.initial())


def test_layout_of_parameters_matches_task_overrides(model) -> None:
    """The differentiable Layout equals the one layout_of builds from the overridden task (yaw too)."""
    lp = L.layout_params(model, ("x", "y", "z", "yaw"))
    v = np.array([0.5, -0.1, 0.3, 0.4])
    lay = lp.layout(jnp.asarray(v))
    ref = mtypes.layout_of(load_model(lp.task_at(v)), jnp.float64)
    for a, b in zip(jax.tree_util.tree_leaves(lay), jax.tree_util.tree_leaves(ref), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-15)


def test_bad_parameter_names_are_refused(model) -> None:
    with pytest.raises(ValueError, match="layout parameters"):
        L.layout_params(model, ("x", "roll"))
    with pytest.raises(ValueError, match="layout parameters"):
        L.layout_params(model, ("x", "x"))


def test_figures_draw_the_heatmap_and_paths(report) -> None:
    figs = L.layout_figures(report)
    assert set(figs) == {"heatmap"}
    ax = figs["heatmap"].axes[0]
    assert len(ax.lines) >= len(report["path"])
    import matplotlib.pyplot as plt

    for fig in figs.values():
        plt.close(fig)


def test_the_objective_is_float64_where_the_caller_left_jax_in_float32(model, mm, obj4):
    """The command line does not enable float64: the objective enables it itself (a thread-local
    setting), and JAX truncates nothing (it would say so in a warning)."""
    import warnings

    x = obj4.params.initial()
    want_val, want_grad = obj4.value_and_grad(x, TAU)  # the tests run with float64 on everywhere
    want_metric = obj4.exact(x)
    with jax.enable_x64(False), warnings.catch_warnings():
        warnings.simplefilter("error")
        obj = L.objective(mm, L.layout_params(model, ("x", "y", "z", "yaw")), RES)
        val, grad = obj.value_and_grad(x, TAU)
        metric = obj.exact(x)
    assert obj.compiled_value_and_grad is not None
    # the same float64 program on the same inputs: equal up to the order of XLA's reductions
    assert val == pytest.approx(want_val, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(grad, want_grad, rtol=1e-9, atol=1e-13)
    assert metric == want_metric
