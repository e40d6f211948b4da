"""Motions of plans (``regrasp_jax.motion``) and their independent verification (``verify.motion_checks``).

One plan/2 of the demo task at a coarse resolution is computed once for the module; the tampering
tests check prefixes of it (a few hundred samples each) so that the verifier stays quick.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.resources
import json

import numpy as np
import pytest

import regrasp_jax as rj
from regrasp_jax.kinematics.robot import chain_joint_count
from regrasp_jax.motion.build import NEAR_REST, MotionPlanner, solve_motions
from regrasp_jax.motion.checker import CODES, FREE, StateChecker, cell_scene, context
from regrasp_jax.motion.ompl_planner import densify, plan_joint_path
from regrasp_jax.motion.timing import (
    MAX_STEP,
    finite_differences,
    time_parameterise,
    time_piecewise,
)
from regrasp_jax.planning.pipeline import solve
from regrasp_jax.planning.plan import Plan
from regrasp_jax.resources import tasks_dir
from regrasp_jax.task import load_task
from regrasp_jax.verify.motion_checks import check_motions

RESOLUTION = "36,36"  # coarse: the motions do not depend on the map's resolution beyond the chosen angles


@pytest.fixture(scope="module")
def demo():
    """(solution, plan/2, its checks) of the demo task."""
    task = load_task(rj.example_task("l_bracket_fig1"), resolution=RESOLUTION)
    solution = solve(task, cache_dir=None, progress=False)
    plan2, checks, note = solve_motions(solution, alternatives=1)
    return solution, plan2, checks, note


def _prefix(data: dict, n: int) -> dict:
    """The plan/2 cut after its first n motions (cycle time adjusted), for quick verifier runs."""
    out = copy.deepcopy(data)
    out["motions"] = out["motions"][:n]
    out["cycle_time"] = out["motions"][-1]["t"][-1]
    return out


def _failed(checks) -> list:
    return [c for c in checks if not c.ok]


def test_demo_gets_a_verified_plan2(demo):
    _solution, plan2, checks, note = demo
    assert plan2.motions is not None, note
    assert all(c.ok for c in checks)
    data = plan2.to_json()
    assert data["schema"] == "regrasp-plan/2" and data["cycle_time"] > 0
    kinds = [m["kind"] for m in data["motions"]]
    assert (
        kinds[:3] == ["transit", "approach", "retreat"] and kinds[-1] == "transit"
    )  # pick start, home at the end
    assert [m["event_after"] for m in data["motions"]].count("release") == plan2.regrasps + 1
    assert np.allclose(data["motions"][0]["q"][0], data["q_home"]) and np.allclose(
        data["motions"][-1]["q"][-1], data["q_home"]
    )
    schema = json.loads(
        importlib.resources.files("regrasp_jax").joinpath("data", "schemas", "plan2.schema.json").read_text()
    )
    import jsonschema

    jsonschema.Draft202012Validator(schema).validate(data)
    back = Plan.from_json(json.loads(plan2.dumps()))
    assert back.motions is not None and len(back.motions) == len(plan2.motions)
    assert back.to_json()["cycle_time"] == data["cycle_time"]


def test_prefix_verifies(demo):
    _, plan2, _, _ = demo
    assert not _failed(check_motions(_prefix(plan2.to_json(), 2)))


def test_joint_jump_fails(demo):
    data = _prefix(demo[1].to_json(), 1)
    q = np.asarray(data["motions"][0]["q"])
    q[len(q) // 2 :, 0] += 0.05
    q[-1, 0] -= 0.05  # so only the jump in the middle is new
    data["motions"][0]["q"] = q.tolist()
    names = [c.name for c in _failed(check_motions(data))]
    assert any("joint step" in n for n in names), names


def test_sample_inside_the_table_fails(demo):
    solution, plan2, _, _ = demo
    data = _prefix(plan2.to_json(), 1)
    scene = cell_scene(solution.model)
    checker = StateChecker(scene)
    q = np.asarray(data["motions"][0]["q"])
    # the configuration nearest sample k, on a grid of shoulder and elbow angles, whose arm meets the table
    k = len(q) // 2
    ctx = context(0.03, None, np.asarray(solution.model.task.start.pick.T_world_object))
    j2, j3 = np.meshgrid(
        np.linspace(scene.lower[1], scene.upper[1], 40), np.linspace(scene.lower[2], scene.upper[2], 40)
    )
    grid = np.repeat(q[k][None], j2.size, axis=0)
    grid[:, 1], grid[:, 2] = j2.ravel(), j3.ravel()
    codes = checker.verdicts(grid, ctx, False)[0]
    hits = np.flatnonzero(np.array([CODES[c] for c in codes]) == "arm-table")
    bad = grid[hits[np.argmin(np.abs(grid[hits] - q[k]).max(axis=1))]] if hits.size else None
    assert bad is not None
    q[k] = bad
    data["motions"][0]["q"] = q.tolist()
    collision = [c for c in _failed(check_motions(data)) if "collisions" in c.name]
    assert collision and "table" in collision[0].detail, collision


def test_velocity_over_the_limit_fails(demo):
    data = _prefix(demo[1].to_json(), 1)
    t = np.asarray(data["motions"][0]["t"])
    data["motions"][0]["t"] = (t[0] + 0.5 * (t - t[0])).tolist()
    data["cycle_time"] = data["motions"][0]["t"][-1]
    names = [c.name for c in _failed(check_motions(data))]
    assert any("velocity" in n for n in names), names


def test_ompl_goes_around_an_obstacle(demo):
    solution = demo[0]
    scene = cell_scene(solution.model)
    robot = solution.model.robot
    q_a = np.array([-1.2, 0.6, -0.9, 0.0, 0.4, 0.0])
    q_b = np.array([1.2, 0.6, -0.9, 0.0, 0.4, 0.0])
    mid = 0.5 * (q_a + q_b)
    _a, b = (np.asarray(x) for x in robot.link_capsules(mid))
    T_wr = scene.T_world_root
    elbow = T_wr[:3, :3] @ b[2] + T_wr[:3, 3]  # the upper arm's far end: the elbow at mid-swing
    T_box = np.eye(4)
    T_box[:3, 3] = elbow
    blocked = dataclasses.replace(
        scene,
        box_T=np.concatenate([scene.box_T, T_box[None]]),
        box_half=np.concatenate([scene.box_half, np.full((1, 3), 0.04)]),
        box_names=(*scene.box_names, "the test box"),
    )
    checker = StateChecker(blocked)
    ctx = context(0.03, None, np.asarray(solution.model.task.goal.place.T_world_object))
    assert checker.valid(q_a[None], ctx, False) and checker.valid(q_b[None], ctx, False)
    assert not checker.valid(densify(np.stack([q_a, q_b])), ctx, False)
    path = plan_joint_path(checker, ctx, False, q_a, q_b)
    assert path.planner == "rrt-connect" and path.waypoints is not None, path.reason
    assert checker.valid(densify(path.waypoints), ctx, False)
    assert np.allclose(path.waypoints[0], q_a) and np.allclose(path.waypoints[-1], q_b)


def test_held_part_through_a_fixture_is_rejected(demo):
    solution, plan2, _, _ = demo
    scene = cell_scene(solution.model)
    transfer = next(m for m in plan2.motions if m.kind == "transfer")
    grasp = plan2.grasps[transfer.holding]
    q_mid = transfer.q[len(transfer.q) // 2]
    ctx = context(grasp.width, grasp.T_object_flange)
    robot = solution.model.robot
    T_wf = scene.T_world_root @ np.asarray(robot.fk(q_mid))
    T_wo = T_wf @ np.linalg.inv(grasp.T_object_flange)
    verts = np.asarray(solution.model.geometry.mesh.vertices) @ T_wo[:3, :3].T + T_wo[:3, 3]
    far = verts[
        np.argmax(np.linalg.norm(verts - T_wf[:3, 3], axis=1))
    ]  # the part's corner farthest from the hand
    T_box = np.eye(4)
    T_box[:3, 3] = far
    fixture = dataclasses.replace(
        scene,
        box_T=np.concatenate([scene.box_T, T_box[None]]),
        box_half=np.concatenate([scene.box_half, np.full((1, 3), 0.004)]),
        box_names=(*scene.box_names, "the fixture"),
    )
    before = StateChecker(scene).verdicts(transfer.q, ctx, True)[0]
    assert np.all(before == FREE)
    codes, boxes = StateChecker(fixture).verdicts(transfer.q, ctx, True)
    hit = codes != FREE
    assert hit.any() and {CODES[c] for c in codes[hit]} == {"part-obstacle"}
    assert set(boxes[hit]) == {fixture.n_box - 1}
    path = plan_joint_path(StateChecker(fixture), ctx, True, transfer.q[0], transfer.q[-1], iterations=300)
    if path.waypoints is not None:  # a way around is fine; the swept straight line is not taken
        assert path.planner == "rrt-connect"


def test_transfer_across_a_branch_change(demo):
    """From q_place to the pick pose on another IK branch: a continuous, checked, timed path."""
    solution, plan2, _, _ = demo
    model = solution.model
    planner = MotionPlanner(model)
    p = plan2.placements[0]
    T_wf = np.asarray(p.T_world_object) @ plan2.grasps[1].T_object_flange
    q_all, valid = (np.asarray(x) for x in model.robot.ik(np.linalg.inv(model.task.T_world_root) @ T_wf))
    ctx = context(0.03, None, np.asarray(p.T_world_object))
    same = np.argmin(np.abs(q_all - p.q_pick).max(axis=1))
    others = [
        b for b in range(len(q_all))
        if valid[b] and b != same and planner.checker.valid(q_all[b][None], ctx, False)
    ]  # fmt: skip
    assert others, "no second clear branch at the pick pose"
    q_other = q_all[others[0]]
    assert np.abs(q_other - p.q_pick).max() > 0.5  # a real change of branch
    path = plan_joint_path(planner.checker, ctx, False, np.asarray(p.q_place), q_other)
    assert path.waypoints is not None, path.reason
    t, q = time_parameterise(path.waypoints, planner.limits)
    # both ends hold the hand around the resting part: within NEAR_REST of either end's flange, touching
    # it is allowed, as the motion builder allows it at the end of an approach
    T_world_root = np.asarray(model.task.T_world_root)
    ends = [(T_world_root @ np.asarray(model.robot.fk(x)))[:3, 3] for x in (np.asarray(p.q_place), q_other)]

    def near(qs):
        flange = (T_world_root @ np.asarray(model.robot.fk(qs)))[:, :3, 3]
        return np.min([np.linalg.norm(flange - e[None], axis=1) for e in ends], axis=0) <= NEAR_REST + 1e-9

    if not planner.checker.valid(q, ctx, False, near(q)):
        # the spline cut a corner of the joint path: as the motion builder does, time each straight
        # piece from rest to rest (exactly on the checked path)
        t, q = time_piecewise(path.waypoints, planner.limits)
    assert np.allclose(q[0], p.q_place) and np.allclose(q[-1], q_other)
    assert np.abs(np.diff(q, axis=0)).max() <= MAX_STEP + 1e-12 and np.all(np.diff(t) > 0)
    v, a = finite_differences(t, q)
    assert np.all(np.abs(v) <= planner.limits.velocity * 1.05) and np.all(
        np.abs(a) <= planner.limits.acceleration * 1.05
    )
    assert planner.checker.valid(q, ctx, False, near(q))


# the 7-joint examples plan at a coarser resolution, in tests/test_panda_plan.py and tests/test_iiwa_plan.py
EXAMPLES = sorted(
    p.stem for p in tasks_dir().glob("*.yaml") if chain_joint_count(load_task(p).robot_source) == 6
)


@pytest.mark.slow  # a map, a plan, a compiled checker and the verifier per task: 20-40 s each on 2 cores
@pytest.mark.parametrize("name", [n for n in EXAMPLES if n != "l_bracket_fig1"])  # the demo: see above
def test_every_example_gets_verified_motions_or_a_diagnosis(name):
    task = load_task(rj.example_task(name), resolution=RESOLUTION)
    solution = solve(task, cache_dir=None, progress=False)
    assert solution.plan.status == "solved", solution.plan.diagnosis  # tests/test_plan.py: all solve
    plan2, checks, note = solve_motions(solution, alternatives=1)
    if plan2.motions is None:
        assert " blocked" in note, note  # names the blocked segment
    else:
        # the checks include the independent motion verifier's (verify.motion_checks), sample by sample
        assert any(c.name.endswith(": collisions") for c in checks) and not _failed(checks)
        assert plan2.to_json()["cycle_time"] > 0
        steps = max(float(np.abs(np.diff(m.q, axis=0)).max()) for m in plan2.motions if len(m.q) > 1)
        assert steps <= MAX_STEP + 1e-12
