"""End to end answers: the Figure 1 scene, zero regrasps, and infeasible tasks with their diagnosis."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
import yaml

from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.grid import situation_map
from regrasp_jax.planning.pipeline import solve
from regrasp_jax.task import load_task

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))


def test_figure_1_scene_needs_exactly_one_regrasp(tmp_path) -> None:
    task = load_task(TASKS / "l_bracket_fig1.yaml").with_overrides(resolution=(36, 36))
    solution = solve(task, progress=False, object_dir=tmp_path)
    prep, _result, plan, checks = solution.prepared, solution.search, solution.plan, solution.checks
    assert plan.status == "solved" and plan.regrasps == 1
    assert all(c.ok for c in checks)
    # why one: the grasps the pick allows are not the ones the destination allows
    start_classes = set(np.flatnonzero(prep.start_situation.ok.any(axis=1)))
    goal_classes = set(np.flatnonzero(prep.goal_situation.ok.any(axis=1)))
    assert start_classes and goal_classes and not (start_classes & goal_classes)
    # the situations are the float64 verdicts of a float32 solve, computed in the compile thread
    assert prep.layout.table_point.dtype == np.float32
    with jax.enable_x64(True):
        layout64 = mtypes.layout_of(prep.model, jnp.float64)
        for situation, found in (
            (task.start.pick, prep.start_situation),
            (task.goal.place, prep.goal_situation),
        ):
            direct = situation_map(prep.mm, layout64, situation, prep.fmap.theta)
            np.testing.assert_array_equal(found.codes, direct.codes)
            np.testing.assert_array_equal(found.branch, direct.branch)
    # the plan's joint vectors at the pick-up and the destination are read from those verdicts
    assert plan.q_start is not None and plan.q_goal is not None


def test_a_new_table_point_on_the_same_model_answers_as_a_model_loaded_anew(tmp_path) -> None:
    task = load_task(TASKS / "l_bracket_fig1.yaml").with_overrides(resolution=(36, 36))
    first = solve(task, progress=False, object_dir=tmp_path)
    moved = task.with_overrides(table_point=(0.58, 0.04, 0.35))
    reused = solve(moved, model=first.model, progress=False)
    fresh = solve(moved, progress=False, object_dir=tmp_path)
    assert reused.model.task is moved and reused.model.grasps is first.model.grasps  # nothing loaded again
    np.testing.assert_array_equal(reused.prepared.fmap.rejected_by, fresh.prepared.fmap.rejected_by)
    np.testing.assert_array_equal(reused.prepared.start_situation.codes, fresh.prepared.start_situation.codes)
    a, b = reused.plan.to_json(), fresh.plan.to_json()
    for key in ("status", "regrasps", "grasps", "placements", "q_start", "q_goal"):
        assert a[key] == b[key], key
    assert all(c.ok for c in reused.checks)
    # another part is another model: refused, with the field named
    with pytest.raises(ValueError, match="object_source"):
        solve(load_task(TASKS / "t_part.yaml"), model=first.model, progress=False)


def _task_file(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load((TASKS / "l_bracket_grasp.yaml").read_text())
    data.update(changes)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_start_that_satisfies_the_goal_needs_no_regrasp(tmp_path) -> None:
    path = _task_file(
        tmp_path,
        start={"grasp": {"class": 3, "theta_deg": 90.0}},
        goal={"grasp": {"class": 3, "theta_deg": [80, 100]}},
    )
    plan = solve(
        load_task(path).with_overrides(resolution=(24, 24)), progress=False, object_dir=tmp_path
    ).plan
    assert plan.status == "solved" and plan.regrasps == 0
    assert len(plan.grasps) == 1 and plan.grasps[0].cls == 3
    assert plan.grasps[0].theta == pytest.approx(np.pi / 2, abs=1e-12)  # the held angle, exactly


def test_table_point_out_of_reach_is_infeasible_with_that_diagnosis(tmp_path) -> None:
    path = _task_file(tmp_path, table={"point": [1.6, 0.0, 0.35]})
    plan = solve(
        load_task(path).with_overrides(resolution=(24, 24)), progress=False, object_dir=tmp_path
    ).plan
    assert plan.status == "infeasible" and plan.regrasps is None
    assert "out of reach for every grasp: IK fails for all φ" in plan.diagnosis


def test_part_no_grasp_class_fits_is_infeasible_with_that_diagnosis(tmp_path) -> None:
    big = tmp_path / "crate.stl"
    trimesh.creation.box(extents=(0.3, 0.25, 0.21)).export(big)
    path = _task_file(
        tmp_path,
        object=str(big),
        start={"pick": {"T_world_object": {"xyz": [0.4, -0.4, 0.105]}, "obstacles": []}},
        goal={"place": {"T_world_object": {"xyz": [0.4, 0.4, 0.105]}, "obstacles": []}},
    )
    with pytest.warns(UserWarning, match="no grasp class: smallest width 0.21 m > max opening 0.08 m"):
        plan = solve(
            load_task(path).with_overrides(resolution=(24, 24)), progress=False, object_dir=tmp_path
        ).plan
    assert plan.status == "infeasible"
    assert "smallest width 0.21 m > max opening 0.08 m" in plan.diagnosis
