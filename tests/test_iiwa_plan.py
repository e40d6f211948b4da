"""An SRS arm's map and plan through the command line: the iiwa task (scripts/tasks/iiwa_demo.yaml).

One map (12 × 12), through the reference predicate per cell as the Panda's (the SRS family has no
fused kernel: `maps.driver.cells_kind` is "reference"), and one ``regrasp plan`` on it, a
``regrasp-plan/3``. It validates against its schema and not against the 6-joint one, passes the
independent verifier (`verify.plan_checks`), and its joint vectors are held to an oracle that shares no
code with the planner: KUKA's published DH table and ranges (tests/kuka.py), FK(q) reaching the plan's
own flange target ``T_world_object · T_object_flange``. The joint vectors at the put-down are the IK
candidate of the largest margin (`maps.reference.candidate_margins`): the one that holds both grasps
where there is one, else each grasp's own.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from kuka import IIWA_LIMITS, dh_frames
from plans7 import joint_vectors, schema

from regrasp_jax.apps.cli import main
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import cell_margins, cells_kind
from regrasp_jax.model import load_model
from regrasp_jax.planning.plan import Plan
from regrasp_jax.task import load_task
from regrasp_jax.verify.plan_checks import check_plan

TASK = Path(__file__).resolve().parent.parent / "scripts" / "tasks" / "iiwa_demo.yaml"
RESOLUTION = "12,12"  # the smallest map that plans this task (two regrasps; 24 × 24 gives one)
POSE_TOL = 1e-6  # m: the plan's pose tolerance (docs/outputs.md), FK of the plan's float64 joint vectors
LIMIT_TOL = 1e-9  # rad: joint vectors lie within the limits (round-off only)
# rad: the command line's model and this one compute the same candidates in different processes' orders
# of float32 set-up (≈ 4e-7 apart, checked as a pose above to 1e-6 m)
Q_TOL = 1e-5
NAMES = [f"iiwa_joint_{k}" for k in range(1, 8)]


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> dict:
    """``regrasp plan`` on the iiwa task."""
    work = tmp_path_factory.mktemp("iiwa_plan")
    path = work / "plan3.json"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("REGRASP_CACHE_DIR", str(work / "cache"))
        assert main(["plan", str(TASK), "--resolution", RESOLUTION, "--out", str(path)]) == 0
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def model():
    return load_model(load_task(TASK).with_overrides(resolution=RESOLUTION))


def test_the_iiwa_maps_through_the_reference_predicate_with_the_srs_family(model):
    robot = model.robot
    assert (robot.n_joints, robot.ik_family, robot.ik_candidates) == (7, "srs", 128)
    assert cells_kind(mtypes.map_model(model)) == "reference"


def test_the_iiwa_plan_matches_itsschema(plan):
    assert plan["schema"] == "regrasp-plan/3" and plan["status"] == "solved"
    assert plan["regrasps"] >= 1 and plan["n_joints"] == 7 and plan["joint_names"] == NAMES
    errors = list(schema("plan3").iter_errors(plan))
    assert not errors, [e.message[:200] for e in errors[:5]]
    assert not schema("plan").is_valid(plan)  # the 6-joint version keeps its 6-item joint vectors
    again = Plan.from_json(plan).to_json()
    assert again["schema"] == plan["schema"] and again["joint_names"] == NAMES


def test_the_iiwa_plan_passes_the_verifier(plan):
    failed = [f"{c.name}: {c.detail}" for c in check_plan(plan) if not c.ok]
    assert not failed, failed


def test_the_joint_vectors_reach_their_flange_targets_by_kukas_table(plan):
    """FK from KUKA's DH table (not the URDF) of every joint vector is the plan's flange target, inside
    KUKA's ranges."""
    lo, hi = np.array(IIWA_LIMITS).T
    T_world_root = np.asarray(plan["task"]["robot_base"])
    vectors = joint_vectors(plan)
    assert len(vectors) == 2 * plan["regrasps"] + 2  # the pick and the destination too
    for label, q, T_world_flange in vectors:
        assert q.shape == (7,), label
        assert np.all(q >= lo - LIMIT_TOL) and np.all(q <= hi + LIMIT_TOL), (label, q)
        _frames, T_root_tool = dh_frames(q)
        err = np.abs(T_world_root @ T_root_tool - T_world_flange)[:3].max()
        assert err <= POSE_TOL, (label, err)


def test_each_put_down_holds_the_candidate_of_the_largest_margin(plan, model):
    mm = mtypes.map_model(model)
    with jax.enable_x64(True):
        layout = mtypes.layout_of(model, jnp.float64)
        for s, p in enumerate(plan["placements"]):
            margins, qs = [], []
            for g in (plan["grasps"][s], plan["grasps"][s + 1]):
                m = cell_margins(mm, layout, g["class"], p["class"], g["theta"], p["phi"])
                margins.append(np.asarray(ref.candidate_margins(m["ik"], m["arm_table"], m["arm_part"])))
                qs.append(m["q"])
            both = np.minimum(*margins)
            # one candidate for both grasps where one holds both, else each grasp's own
            ka, kb = (
                (np.argmax(both),) * 2 if both.max() > 0 else (np.argmax(margins[0]), np.argmax(margins[1]))
            )
            assert min(margins[0][ka], margins[1][kb]) > 0
            np.testing.assert_allclose(p["q_place"], qs[0][ka], atol=Q_TOL)
            np.testing.assert_allclose(p["q_pick"], qs[1][kb], atol=Q_TOL)
