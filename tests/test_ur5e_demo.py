"""The UR5e example task (scripts/tasks/ur5e_demo.yaml): a 36 x 36 map and a verified plan through the CLI,
on the UR family's closed-form IK (kinematics.ur) through the general (non-OPW) map path."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from regrasp_jax.apps.cli import main
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task

TASK = Path(__file__).resolve().parent.parent / "scripts" / "tasks" / "ur5e_demo.yaml"


def test_the_ur5e_task_uses_the_ur_closed_form() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numeric-fallback warning
        model = load_model(load_task(TASK))
    assert model.robot is not None and model.robot.ik_params.family == "ur"


def test_a_36x36_map_and_a_verified_plan(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "plan.json"
    argv = ["plan", str(TASK), "--resolution", "36,36", "--out", str(out), "--json", "--no-cache"]
    assert main(argv) == 0
    plan = json.loads(out.read_text())
    assert plan["status"] == "solved" and plan["regrasps"] >= 1  # the pick grasp cannot place the part
    assert plan["task"]["resolution"] == {"theta": 36, "phi": 36}
    assert plan["task"]["robot_file"].endswith("ur5e.urdf")
    assert json.loads(capsys.readouterr().out) == plan  # written only once verified (regrasp plan)
