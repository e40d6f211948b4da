"""Family layouts (regrasp_jax/layout/family.py): the exact metric, the new parameters' derivatives, the CLI.

Maps here are 8 × 8 and families have two tasks so the module stays short (its time is the kernels'
compiles); scripts/bench_layout.py runs the shipped families at a real resolution.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import jsonschema
import numpy as np
import pytest

from regrasp_jax.apps.cli import main
from regrasp_jax.layout import family as F
from regrasp_jax.layout import optimise as L
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import compiler_options
from regrasp_jax.model import load_model
from regrasp_jax.planning.pipeline import solve
from regrasp_jax.task import load_task

ROOT = Path(__file__).resolve().parent.parent
FAMILY = ROOT / "scripts" / "tasks" / "families" / "puma_far_corner"
PAIR = [FAMILY / "l_bracket.yaml", FAMILY / "t_part.yaml"]
SITUATED = ROOT / "scripts" / "tasks" / "families" / "ur5e_conveyor" / "l_bracket.yaml"
SCHEMAS = ROOT / "regrasp_jax" / "data" / "schemas"
RES = (8, 8)
NEW = ("x", "y", "table_yaw", "base_x", "base_y", "base_yaw")
TAU = 0.05  # rad-like: the smooth objective's temperature for the derivative tests
FD_STEP = 1e-5  # m or rad: central differences in float64 (error ~ h² f''' + eps/h ≈ 1e-10)
FD_RTOL = 1e-4  # relative to the gradient's norm: truncation and round-off of the differences
FD_ATOL = 1e-8  # absolute floor: components where the score is flat
AD_TOL = 1e-10  # jacfwd vs jacrev: the same arithmetic in another order, float64 round-off only
# A one-off derivative program compiled without LLVM's optimisation passes (the same float64
# arithmetic): the reverse-mode program took 65 s to compile with them, 23 s without.
QUICK = compiler_options(quick=True)


@pytest.fixture(scope="module")
def situated():
    """The UR5e L-bracket task (a conveyor pick-up and a fixture) and its smooth surrogate over NEW."""
    task = load_task(SITUATED)
    model = load_model(task)
    obj = L.objective(mtypes.map_model(model), L.layout_params(model, NEW), RES)
    return task, model, F.task_surrogate(obj)


def _central(f, x, h):
    g = np.zeros_like(x)
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = h
        g[k] = (float(f(jnp.asarray(x + e))) - float(f(jnp.asarray(x - e)))) / (2 * h)
    return g


def test_gradients_of_each_new_parameter_match_central_differences(situated) -> None:
    """d(soft score)/d(each of NEW) by jacfwd equals central differences at smooth points (FD at h and
    2h agree); the score involves both situations, so base and table yaw reach them through the IK."""
    _, _, sur = situated
    p = sur.obj.params
    tau = jnp.asarray(TAU)
    f_jit = jax.jit(sur.soft_score)
    grad = jax.jit(jax.jacfwd(sur.soft_score), compiler_options=QUICK)  # the program of the test below
    f = lambda v: f_jit(v, tau)  # noqa: E731
    rng = np.random.default_rng(3)
    moved = np.zeros(p.n, dtype=bool)
    checked = 0
    near = p.initial() + np.array([-0.15, -0.2, 0.3, 0.02, -0.03, 0.1])
    for x in (near, p.project(p.denormalise(rng.uniform(0.3, 0.7, p.n)))):
        g = np.asarray(grad(jnp.asarray(x), tau))
        fd, fd2 = _central(f, x, FD_STEP), _central(f, x, 2 * FD_STEP)
        scale = max(float(np.linalg.norm(fd)), 1e-6)
        if np.linalg.norm(fd - fd2) > 0.25 * FD_RTOL * scale:  # a kink within 2h: not a smooth point
            continue
        assert np.all(np.isfinite(g))
        np.testing.assert_allclose(g, fd, rtol=0, atol=FD_RTOL * scale + FD_ATOL)
        moved |= np.abs(g) > FD_ATOL
        checked += 1
        if moved[:-1].all():
            break  # the second layout is there for when the first is at a kink or leaves one still
    assert checked >= 1, "no smooth layout"
    # every parameter moves the score, but base_yaw: the UR5e's joint 1 turns ±2π about the base's own
    # vertical, so turning the base there leaves every reach the same (derivative 0, as FD agrees)
    assert moved[:-1].all(), dict(zip(NEW, moved, strict=True))


def test_jacfwd_equals_jacrev_for_the_new_parameters(situated) -> None:
    _, _, sur = situated
    x = jnp.asarray(sur.obj.params.initial() + np.array([-0.15, -0.2, 0.3, 0.02, -0.03, 0.1]))
    tau = jnp.asarray(TAU)
    g_fwd = np.asarray(jax.jit(jax.jacfwd(sur.soft_score), compiler_options=QUICK)(x, tau))
    g_rev = np.asarray(jax.jit(jax.jacrev(sur.soft_score), compiler_options=QUICK)(x, tau))
    np.testing.assert_allclose(g_fwd, g_rev, rtol=0, atol=AD_TOL * max(1.0, float(np.linalg.norm(g_fwd))))


def test_parameters_give_the_layout_of_the_task_they_describe(situated) -> None:
    """The differentiable Layout equals the one layout_of builds from task_at, for every new parameter,
    and table_yaw turns base and situations rigidly about the vertical through H (distances kept)."""
    _, model, sur = situated
    p = sur.obj.params
    v = p.initial() + np.array([-0.1, 0.05, 0.7, 0.04, -0.02, -0.3])
    lay = p.layout(jnp.asarray(v))
    moved = p.task_at(v)
    ref = mtypes.layout_of(load_model(moved), jnp.float64)
    for a, b in zip(jax.tree_util.tree_leaves(lay), jax.tree_util.tree_leaves(ref), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-15)
    H = p.table_point(v)
    untwisted = L.layout_params(model, [k for k in NEW if k != "table_yaw"]).task_at(np.delete(v, 2))
    for before, after in (
        (untwisted.T_world_root, moved.T_world_root),
        (untwisted.start.pick.T_world_object, moved.start.pick.T_world_object),
        (untwisted.goal.place.obstacles[0].T_world_box, moved.goal.place.obstacles[0].T_world_box),
    ):
        assert np.linalg.norm(after[:2, 3] - H[:2]) == pytest.approx(np.linalg.norm(before[:2, 3] - H[:2]))
        assert after[2, 3] == pytest.approx(before[2, 3])


def test_family_metric_is_the_mean_of_single_task_plans() -> None:
    """FamilyObjective.exact equals the mean of 1/(1 + regrasps) of independent solves at that H."""
    tasks = [load_task(p) for p in PAIR]
    fo = F.family_objective(tasks, ("x", "y"), RES, refine_phi=True)
    x = fo.params.project(fo.params.initial() - np.array([0.3, 0.3]))
    got = fo.regrasps(x)
    alone = []
    for t in tasks:
        t_at = t.with_overrides(table_point=fo.params.table_point(x), resolution=RES)
        sol = solve(t_at, model=fo.models[tasks.index(t)], progress=False)
        alone.append(sol.search.regrasps if sol.plan.status == "solved" else None)
    assert got == alone
    assert fo.exact(x) == pytest.approx(F.score_of(alone))
    assert F.score_of([0, 1, None]) == pytest.approx((1 + 0.5 + 0) / 3)


def test_cli_family_run_reports_tasks_and_never_worsens(tmp_path, capsys) -> None:
    """The family's JSON (schema-valid), and the pictures it lists: heatmap, history, slice."""
    small = ["--resolution", "8,8", "--grid", "2", "--starts", "1", "--steps", "2", "--json"]
    code = main(["layout", *map(str, PAIR), "--parameters", "x,y", *small, "--pictures", str(tmp_path)])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    jsonschema.validate(report, json.loads((SCHEMAS / "layout.schema.json").read_text(encoding="utf-8")))
    assert set(report["files"]) == {"heatmap", "history", "slice"}
    for name, path in report["files"].items():
        assert Path(path) == tmp_path.resolve() / f"layout_{name}.png" and Path(path).stat().st_size > 0
    figs = L.layout_figures(report | {"grid": None})  # the JSON has no grid: the history alone
    assert set(figs) == {"history"}
    legend = figs["history"].axes[0].get_legend().get_texts()
    assert [t.get_text() for t in legend] == ["optimiser", "baseline: grid"]
    assert report["schema"] == "regrasp-layout/1" and report["parameters"] == ["x", "y"]
    assert [row["task"] for row in report["tasks"]] == [str(p) for p in PAIR]
    for row in report["tasks"]:
        assert set(row) == {"task", "initial", "optimised", "grid_search"}
        for key in ("initial", "optimised", "grid_search"):
            assert row[key] is None or (isinstance(row[key], int) and row[key] >= 0)
    for key in ("initial", "optimised", "grid_search"):
        rows = [row[key] for row in report["tasks"]]
        assert report[key]["metric"] == pytest.approx(F.score_of(rows))
    assert report["optimised"]["metric"] >= report["initial"]["metric"]
    assert report["optimised"]["evaluations"] == 1 + 1 * (2 + 1)
    hist = report["history"]["grid_search"]
    assert [e for e, _ in hist] == sorted(e for e, _ in hist) and hist[-1][1] == report["grid_search"][
        "metric"
    ]


def test_cli_refuses_a_family_with_another_robot(tmp_path, capsys) -> None:
    other = tmp_path / "other_robot.yaml"
    other.write_text(PAIR[1].read_text().replace("builtin:puma560", "builtin:irb120"))
    assert main(["layout", str(PAIR[0]), str(other), "--parameters", "x,y"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(other) in err[0] and "robot" in err[0]


def test_cli_refuses_unknown_parameters(capsys) -> None:
    assert main(["layout", *map(str, PAIR), "--parameters", "x,roll"]) == 2
    assert "--parameters" in capsys.readouterr().err


def test_halton_baseline_spends_its_budget_inside_the_bounds(situated) -> None:
    _, model, _ = situated
    p = L.layout_params(model, NEW)
    u = L.halton_points(16, p.n)
    assert u.shape == (16, p.n) and np.all((u > 0) & (u < 1)) and len(np.unique(u[:, 0])) == 16
    for v in (p.project(p.denormalise(w)) for w in u):
        assert p.contains(v, tol=1e-12)


def test_family_slice_ends_are_the_exact_metric_and_leave_a_report_alone() -> None:
    """family_slice at t = 0 and 1 is fo.exact at its ends; after family_report it leaves the report
    and the objective's counter and plans as they were (so a report after it is the same as without)."""
    tasks = [load_task(p) for p in PAIR]
    fo = F.family_objective(tasks, ("x", "y"), RES)
    report = F.family_report(tasks, ("x", "y"), RES, objective=fo, grid=2, n_starts=1, steps=1)
    before = json.dumps(report)
    counter, planned = dict(fo.counter), dict(fo.plans)
    p = fo.params
    a, b = p.vector(report["initial"]["values"]), p.vector(report["grid_search"]["values"])
    assert not np.allclose(a, b)  # the midpoint is a layout not planned yet
    rows = F.family_slice(fo, a, b, 3, taus=(0.05,))
    assert fo.counter == counter and fo.plans == planned and json.dumps(report) == before
    assert rows["t"] == [0.0, 0.5, 1.0] and set(rows["surrogate"]) == {"0.05"}
    assert rows["exact"][0] == fo.exact(a) and rows["exact"][-1] == fo.exact(b)
    assert rows["values"][0] == p.values(a) and rows["values"][-1] == p.values(b)
    assert all(0.0 <= v <= 1.0 for v in rows["surrogate"]["0.05"])
    json.dumps(rows)
    assert len(L.slice_figure(rows, "slice").axes[0].lines) == 2  # exact and one τ
