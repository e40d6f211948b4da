"""Plans: every example task gives a verified plan; tampering is caught; JSON round trip and schema."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import jsonschema
import numpy as np
import pytest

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
    import os

    os.environ["REGRASP_CACHE_DIR"] = str(cache)
    for path in sorted(TASKS.glob("*.yaml")):
        task = load_task(path).with_overrides(resolution=RESOLUTION)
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
