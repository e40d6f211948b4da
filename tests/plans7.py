"""What the 7-joint plan tests share (tests/test_panda_plan.py, tests/test_iiwa_plan.py): schemas, joint vectors."""

from __future__ import annotations

import json

import jsonschema
import numpy as np

from regrasp_jax.resources import schema_path


def schema(name: str) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(json.loads(schema_path(name).read_text(encoding="utf-8")))


def joint_vectors(data: dict) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(label, q, T_world_flange the plan asks of it) of every joint vector of a plan."""
    grasps, task = data["grasps"], data["task"]
    out = []
    for s, p in enumerate(data["placements"]):
        T_wo = np.asarray(p["T_world_object"])
        for label, key, g in (("place", "q_place", grasps[s]), ("pick", "q_pick", grasps[s + 1])):
            out.append((f"{label} {s}", np.asarray(p[key]), T_wo @ np.asarray(g["T_object_flange"])))
    for key, situation, g in (("q_start", "start", grasps[0]), ("q_goal", "goal", grasps[-1])):
        sit = task[situation].get("pick" if situation == "start" else "place")
        if data[key] is not None:
            T_wo = np.asarray(sit["T_world_object"])
            out.append((key, np.asarray(data[key]), T_wo @ np.asarray(g["T_object_flange"])))
    return out
