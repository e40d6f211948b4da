"""Plans: every example task gives a verified plan; tampering (joints, placements, grasp poses, widths, files)
is caught by the check that names it; the verifier loads no planner module; JSON round trip and schema."""

from __future__ import annotations

import copy
import json
from importlib.resources import files
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from regrasp_jax.kinematics.robot import chain_joint_count
from regrasp_jax.model import write_part_file
from regrasp_jax.planning.pipeline import solve
from regrasp_jax.planning.plan import Plan, verify_plan
from regrasp_jax.task import load_task

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"
SCHEMA = json.loads(files("regrasp_jax").joinpath("data/schemas/plan.schema.json").read_text())
RESOLUTION = (24, 24)  # coarse: enough for a plan on every example; fine maps are the demo's job


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> dict:
    out = {}
    cache = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:  # the cache folder of these solves only
        mp.setenv("REGRASP_CACHE_DIR", str(cache))
        for path in sorted(TASKS.glob("*.yaml")):
            task = load_task(path).with_overrides(resolution=RESOLUTION)
            if chain_joint_count(task.robot_source) != 6:
                continue  # the 7-joint examples: tests/test_panda_plan.py, tests/test_iiwa_plan.py, coarser
            solution = solve(task, progress=False, object_dir=cache)
            write_part_file(solution.model)  # the plan names its part's STL beside its outputs
            prep, result, plan, checks = solution.prepared, solution.search, solution.plan, solution.checks
            out[path.stem] = (prep, result, plan, checks)
    return out


def test_every_example_task_has_a_verified_plan(solved) -> None:
    assert len(solved) >= 6
    for name, (_prep, _result, plan, checks) in solved.items():
        assert plan.status == "solved", (name, plan.diagnosis)
        assert checks and all(c.ok for c in checks), (name, [c for c in checks if not c.ok])
        assert len(plan.grasps) == plan.regrasps + 1


def test_altered_joint_angle_fails_verification(solved) -> None:
    prep, _result, plan, _checks = solved["l_bracket_fig1"]
    assert plan.placements, "the Figure 1 scene needs a put-down"
    data = plan.to_json()
    data["placements"][0]["q_pick"][1] += 0.02  # rad: moves the flange by ~1 cm
    checks = verify_plan(Plan.from_json(data), prep.model)
    failed = [c.name for c in checks if not c.ok]
    assert failed == ["placement 0 pick: FK and limits"]


def test_joint_outside_its_limit_fails_verification(solved) -> None:
    prep, _result, plan, _checks = solved["l_bracket_fig1"]
    data = plan.to_json()
    data["placements"][0]["q_place"][4] = 3.0  # rad, beyond the PUMA's ±100° wrist
    assert any(not c.ok and "FK and limits" in c.name for c in verify_plan(Plan.from_json(data), prep.model))


def test_moved_placement_fails_stability(solved) -> None:
    prep, _result, plan, _checks = solved["l_bracket_fig1"]
    data = plan.to_json()
    data["placements"][0]["T_world_object"][2][3] += 0.005  # the part floats 5 mm above the table
    failed = [c.name for c in verify_plan(Plan.from_json(data), prep.model) if not c.ok]
    assert "placement 0: stable" in failed


def _data(plan: Plan) -> dict:
    """A plan's JSON object to tamper with (``to_json`` shares the plan's task and gripper dicts)."""
    return copy.deepcopy(plan.to_json())


def _object_frame(data: dict, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T_object_flange, hand_k, hand_i) of grasp s, the axes in the part's frame."""
    T = np.asarray(data["grasps"][s]["T_object_flange"])
    return T, T[:3, :3] @ data["gripper"]["hand_k"], T[:3, :3] @ data["gripper"]["hand_i"]


def _failed(data: dict, model=None) -> dict[str, str]:
    return {c.name: c.detail for c in verify_plan(Plan.from_json(data), model) if not c.ok}


def test_hand_moved_2mm_along_its_closing_axis_fails_contact_and_penetration(solved) -> None:
    """Every grasp of every example plan: the pads 2 mm off their faces (one in front, one inside)."""
    for name, (prep, _result, plan, _checks) in solved.items():
        for s in range(len(plan.grasps)):
            data = _data(plan)
            T, k, _ = _object_frame(data, s)
            T[:3, 3] += 0.002 * k
            data["grasps"][s]["T_object_flange"] = T.tolist()
            failed = _failed(data, prep.model)
            assert "2.000 mm in front of the pad face" in failed[f"grasp {s}: finger+ touches the part"], name
            assert f"grasp {s}: finger- touches the part" in failed, name
            assert "finger- sits 2.000 mm deep" in failed[f"grasp {s}: hand vs part"], name


def test_wrong_width_fails_the_width_check(solved) -> None:
    """The jaw 0.8 mm wider than the part: each pad 0.4 mm off (touching), the width is wrong."""
    for name, (prep, _result, plan, _checks) in solved.items():
        data = _data(plan)
        data["grasps"][0]["width"] += 0.0008
        grasp_failures = [n for n in _failed(data, prep.model) if n.startswith("grasp 0:")]
        assert grasp_failures == ["grasp 0: width"], name


def test_finger_pushed_into_the_part_fails_the_penetration_check(solved) -> None:
    for name, (prep, _result, plan, _checks) in solved.items():
        data = _data(plan)
        data["grasps"][0]["width"] -= 0.004  # both fingers 2 mm into their features
        failed = _failed(data, prep.model)
        assert "sits 2.000 mm deep in the part" in failed["grasp 0: hand vs part"], name


def test_pad_slid_off_its_face_fails_the_area_check(solved) -> None:
    """Slide the hand out along its fingers until the pads cover less than the minimum: the area check
    fails while both pads still touch the part and nothing of the hand is in it."""
    from regrasp_jax.verify.plan_checks import PlanChecker
    from regrasp_jax.verify.scene import hand_from_dict, load_part

    _prep, _result, plan, _checks = solved["l_bracket_grasp"]
    data = _data(plan)
    part, _ = load_part(data["task"])
    checker = PlanChecker(part, hand_from_dict(data["gripper"]), None, np.eye(4), None)
    T, _, i = _object_frame(data, 1)
    for mm in range(1, 80):
        T_moved = T.copy()
        T_moved[:3, 3] -= mm * 1e-3 * i
        moved = dict(data["grasps"][1], T_object_flange=T_moved.tolist())
        failed = [c.name for c in checker.grasp_checks("g", moved) if not c.ok]
        if "g: pad area" in failed:
            break
    else:
        raise AssertionError("sliding the hand off never reduced the pad area below the minimum")
    assert "g: finger+ touches the part" not in failed and "g: finger- touches the part" not in failed
    assert "g: hand vs part" not in failed


def test_files_tolerances_and_gripper_must_be_what_the_plan_records(solved, tmp_path) -> None:
    _prep, _result, plan, _checks = solved["l_bracket_fig1"]
    data = _data(plan)
    data["task"]["object_sha256"] = "0" * 64
    assert "part file" in _failed(data)
    data = _data(plan)
    data["task"]["object_file"] = str(tmp_path / "missing.stl")
    assert "is not a file" in _failed(data)["part file"]
    data = _data(plan)
    data["tolerances"]["contact"] = 0.01  # a plan file cannot loosen what "touching" means
    from regrasp_jax.verify.plan_checks import check_plan

    assert [c.name for c in check_plan(data) if not c.ok] == ["tolerances"]
    data = _data(plan)
    data["gripper"]["min_contact_area"] = 0.0  # a plan cannot claim a gripper other than its file's
    assert list(_failed(data)) == ["gripper file"]


def test_the_verifier_loads_no_planner_module(solved, tmp_path) -> None:
    """Verify a written plan in a fresh interpreter: no planner module is ever imported."""
    import subprocess
    import sys

    _prep, _result, plan, _checks = solved["l_bracket_fig1"]
    path = tmp_path / "plan.json"
    path.write_text(plan.dumps())
    code = (
        "import json, sys\n"
        "from regrasp_jax.verify.plan_checks import check_plan\n"
        f"checks = check_plan(json.load(open({str(path)!r})))\n"
        "assert checks and all(c.ok for c in checks), [c for c in checks if not c.ok]\n"
        "print('\\n'.join(sorted(m for m in sys.modules if m.startswith('regrasp_jax'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = out.split()
    assert "regrasp_jax.verify.plan_checks" in loaded
    planner = ("regrasp_jax.geometry", "regrasp_jax.maps", "regrasp_jax.kinematics", "regrasp_jax.planning")
    assert [m for m in loaded if m.startswith(planner)] == []


def test_json_round_trip_and_schema(solved, tmp_path) -> None:
    for _prep, _result, plan, _checks in solved.values():
        data = json.loads(plan.dumps())
        jsonschema.validate(data, SCHEMA)
        again = Plan.from_json(data)
        assert json.loads(again.dumps()) == data
        assert Path(data["task"]["object_file"]).is_file()
        for g in data["grasps"]:
            np.testing.assert_allclose(np.asarray(g["T_object_flange"])[3], [0, 0, 0, 1])


def test_schema_rejects_a_broken_plan(solved) -> None:
    _prep, _result, plan, _checks = solved["l_bracket_fig1"]
    data = plan.to_json()
    data["placements"][0]["q_place"] = data["placements"][0]["q_place"][:5]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, SCHEMA)
