"""A 7-joint arm's plans and motions through the command line: the Panda task (scripts/tasks/panda_demo.yaml).

One map (24 × 24, the smallest that gives this task a one-regrasp plan), planned twice in one process:
``regrasp plan`` writes a ``regrasp-plan/3`` and ``regrasp plan --motions`` (reading the same map from
the cache) a ``regrasp-plan/4``. Each validates against its schema and not against the 6-joint one,
passes the independent verifiers (`verify.plan_checks`, `verify.motion_checks`), and its joint vectors
are held to an oracle that shares no code with the planner: Franka's published DH table and joint
limits (tests/franka.py), FK(q) reaching the plan's own flange target ``T_world_object ·
T_object_flange``. The joint vectors at the put-down are the IK candidate of the largest margin
(`maps.reference.candidate_margins`): the one that holds both grasps where there is one, else each
grasp's own.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from franka import FRANKA_LIMITS, dh_frames
from plans7 import joint_vectors, schema

from regrasp_jax.apps.cli import main
from regrasp_jax.errors import RegraspInputError
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import cell_margins
from regrasp_jax.model import load_model
from regrasp_jax.planning.plan import Plan
from regrasp_jax.task import load_task
from regrasp_jax.verify.motion_checks import check_motions
from regrasp_jax.verify.plan_checks import check_plan

TASK = Path(__file__).resolve().parent.parent / "scripts" / "tasks" / "panda_demo.yaml"
RESOLUTION = "24,24"
POSE_TOL = 1e-6  # m: the plan's pose tolerance (docs/outputs.md), FK of the plan's float64 joint vectors
LIMIT_TOL = 1e-9  # rad: joint vectors lie within the limits (round-off only)
# rad: the command line's model and this one compute the same candidates in different processes' orders
# of float32 set-up (≈ 4e-7 apart, checked as a pose above to 1e-6 m)
Q_TOL = 1e-5
MAX_STEP = 0.01  # rad: the contract's largest step between motion samples
NAMES = [f"panda_joint{k}" for k in range(1, 8)]
READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]  # Franka's ready pose


@pytest.fixture(scope="module")
def plans(tmp_path_factory) -> dict[str, dict]:
    """``regrasp plan`` and ``regrasp plan --motions`` on the Panda task, one map (cached between them)."""
    work = tmp_path_factory.mktemp("panda_plan")
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("REGRASP_CACHE_DIR", str(work / "cache"))
        for name, extra in (("plan3", []), ("plan4", ["--motions"])):
            path = work / f"{name}.json"
            assert main(["plan", str(TASK), "--resolution", RESOLUTION, "--out", str(path), *extra]) == 0
            out[name] = json.loads(path.read_text())
    return out


@pytest.mark.parametrize(
    ("name", "version", "six"), [("plan3", "plan3", "plan"), ("plan4", "plan4", "plan2")]
)
def test_the_panda_plans_match_their_schemas(plans, name, version, six):
    data = plans[name]
    assert data["schema"] == f"regrasp-plan/{version[-1]}" and data["status"] == "solved"
    assert data["regrasps"] >= 1 and data["n_joints"] == 7 and data["joint_names"] == NAMES
    errors = list(schema(version).iter_errors(data))
    assert not errors, [e.message[:200] for e in errors[:5]]
    assert not schema(six).is_valid(data)  # the 6-joint versions keep their 6-item joint vectors
    again = Plan.from_json(data).to_json()
    assert again["schema"] == data["schema"] and again["joint_names"] == NAMES


def test_the_panda_plans_pass_the_verifiers(plans):
    for data in plans.values():
        failed = [f"{c.name}: {c.detail}" for c in check_plan(data) if not c.ok]
        assert not failed, failed
    failed = [f"{c.name}: {c.detail}" for c in check_motions(plans["plan4"]) if not c.ok]
    assert not failed, failed


def test_the_joint_vectors_reach_their_flange_targets_by_frankas_table(plans):
    """FK from Franka's DH table (not the URDF) of every joint vector is the plan's flange target."""
    lo, hi = np.array(FRANKA_LIMITS).T
    for data in plans.values():
        T_world_root = np.asarray(data["task"]["robot_base"])
        vectors = joint_vectors(data)
        assert len(vectors) == 2 * data["regrasps"] + 2  # the pick and the destination too
        for label, q, T_world_flange in vectors:
            assert q.shape == (7,), label
            assert np.all(q >= lo - LIMIT_TOL) and np.all(q <= hi + LIMIT_TOL), (label, q)
            _frames, T_root_tool = dh_frames(q)
            err = np.abs(T_world_root @ T_root_tool - T_world_flange)[:3].max()
            assert err <= POSE_TOL, (label, err)


def test_each_put_down_holds_the_candidate_of_the_largest_margin(plans):
    data = plans["plan3"]
    task = load_task(TASK).with_overrides(resolution=RESOLUTION)
    model = load_model(task)
    mm = mtypes.map_model(model)
    with jax.enable_x64(True):
        layout = mtypes.layout_of(model, jnp.float64)
        for s, p in enumerate(data["placements"]):
            margins, qs = [], []
            for g in (data["grasps"][s], data["grasps"][s + 1]):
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


def test_the_panda_motions_are_7_d_from_its_ready_pose(plans):
    data = plans["plan4"]
    assert np.allclose(data["q_home"], READY)
    assert data["limits"]["velocity"] == [2.175] * 4 + [2.61] * 3  # the URDF's <limit velocity>
    lo, hi = np.array(FRANKA_LIMITS).T
    for m in data["motions"]:
        q = np.asarray(m["q"])
        assert q.shape[1] == 7
        assert np.all(q >= lo - LIMIT_TOL) and np.all(q <= hi + LIMIT_TOL)
        assert np.abs(np.diff(q, axis=0)).max(initial=0.0) <= MAX_STEP + 1e-12
    assert np.allclose(data["motions"][0]["q"][0], READY) and np.allclose(data["motions"][-1]["q"][-1], READY)


def test_readers_refuse_an_unknown_version_and_a_wrong_joint_count(plans, tmp_path, capsys):
    data = plans["plan3"]
    newer = {**data, "schema": "regrasp-plan/9"}
    with pytest.raises(RegraspInputError, match="unknown plan schema 'regrasp-plan/9'"):
        Plan.from_json(newer)
    assert [c.name for c in check_plan(newer) if not c.ok] == ["schema"]
    path = tmp_path / "newer.json"
    path.write_text(json.dumps(newer))
    assert main(["show", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and "regrasp-plan/9" in err
    # a 7-joint plan written as a 6-joint version fails the verifier's joint count, and the reverse
    as_six = {k: v for k, v in data.items() if k not in ("n_joints", "joint_names")}
    assert "joints" in [c.name for c in check_plan({**as_six, "schema": "regrasp-plan/1"}) if not c.ok]
    renamed = {**data, "joint_names": [*NAMES[:6], "elbow"]}
    assert "joints" in [c.name for c in check_plan(renamed) if not c.ok]
