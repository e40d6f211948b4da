"""The CLI's JSON outputs against their JSON Schemas (``regrasp_jax/data/schemas``, docs/outputs.md).

One ``regrasp`` run per output, in a subprocess, with a private cache folder and coarse maps; each output
must validate, and a copy with a required key removed must not (so the schemas really constrain).
"""

from __future__ import annotations

import copy
import importlib.resources
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

SCHEMA_NAMES = ("inspect", "map", "plan", "layout")
DRAFT_2020_12 = "https://json-schema.org/draft/2020-12/schema"
RUN_TIMEOUT_S = 900  # one coarse CLI run takes seconds to tens of seconds; this only stops a hang
MAP_RESOLUTION = "24,24"  # coarse: the schemas do not depend on the resolution
LAYOUT_ARGS = ("--resolution", "8,8", "--grid", "3")

_REGRASP = Path(sys.executable).parent / "regrasp"  # the console script installed with the package


def _data(*parts: str):
    return importlib.resources.files("regrasp_jax").joinpath("data", *parts)


def _task(name: str) -> str:
    return str(_data("tasks", name))


def _schema(name: str) -> dict[str, Any]:
    return json.loads(_data("schemas", f"{name}.schema.json").read_text(encoding="utf-8"))


def _validator(name: str) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(_schema(name))


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    """Run ``regrasp ARGS`` in a scratch folder with a private cache; returns (parsed stdout JSON, folder)."""
    work = tmp_path_factory.mktemp("schemas")
    env = {
        **os.environ,
        "REGRASP_CACHE_DIR": str(work / "cache"),
        "MPLBACKEND": "Agg",
    }
    env.pop("REGRASP_NO_CACHE", None)
    command = (
        [str(_REGRASP)]
        if _REGRASP.is_file()
        else [sys.executable, "-c", "import sys; from regrasp_jax.apps.cli import main; sys.exit(main())"]
    )

    def run(*args: str) -> dict[str, Any]:
        proc = subprocess.run(
            [*command, *args],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=RUN_TIMEOUT_S,
            check=False,
        )
        assert proc.returncode == 0, f"regrasp {' '.join(args)} exited {proc.returncode}: {proc.stderr}"
        return json.loads(proc.stdout)

    return run, work


@pytest.fixture(scope="module")
def inspect_json(cli):
    run, _ = cli
    return run("inspect", _task("l_bracket_grasp.yaml"), "--json")


@pytest.fixture(scope="module")
def map_json(cli):
    run, work = cli
    out = work / "map"
    return run(
        "map", _task("l_bracket_grasp.yaml"), "--out", str(out), "--json", "--resolution", MAP_RESOLUTION
    )


@pytest.fixture(scope="module")
def plan_json(cli, map_json):  # after map_json: the plan reads the same map from the cache
    run, work = cli
    out = work / "plan" / "plan.json"
    printed = run(
        "plan", _task("l_bracket_grasp.yaml"), "--out", str(out), "--json", "--resolution", MAP_RESOLUTION
    )
    return printed, json.loads(out.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def plan_fig1_json(cli):
    run, _ = cli
    return run("plan", _task("l_bracket_fig1.yaml"), "--json", "--resolution", MAP_RESOLUTION)


@pytest.fixture(scope="module")
def layout_json(cli):
    run, _ = cli
    return run("layout", _task("l_bracket_grasp.yaml"), "--json", *LAYOUT_ARGS)


@pytest.fixture
def outputs(request):
    """name → the output of that name (fixtures resolved on demand, so each test runs only what it needs)."""

    def get(name: str) -> dict[str, Any]:
        if name == "plan":
            return request.getfixturevalue("plan_json")[1]  # the file, as written by --out
        return request.getfixturevalue(f"{name}_json")

    return get


# (schema, output) pairs: every output validates against its schema.
CASES = [
    ("inspect", "inspect"),
    ("map", "map"),
    ("plan", "plan"),
    ("plan", "plan_fig1"),
    ("layout", "layout"),
]

# One nested required key per output, removed in the negative checks (path of keys / list indices).
NESTED_REQUIRED = {
    "inspect": ("grasps", 0, "T_object_grasp"),
    "map": ("pairs", 0, "feasible_fraction"),
    "plan": ("grasps", 0, "T_object_flange"),
    "plan_fig1": ("placements", 0, "q_place"),
    "layout": ("optimised", "evaluations"),
}


@pytest.mark.parametrize("name", SCHEMA_NAMES)
def test_schema_is_a_valid_draft_2020_12_schema(name):
    schema = _schema(name)
    assert schema["$schema"] == DRAFT_2020_12
    assert schema["$id"] == f"regrasp-{name}/1"
    assert schema["properties"]["schema"] == {"const": f"regrasp-{name}/1"}
    jsonschema.Draft202012Validator.check_schema(schema)


@pytest.mark.parametrize(("schema", "output"), CASES)
def test_output_matches_its_schema(schema, output, outputs):
    data = outputs(output)
    errors = sorted(_validator(schema).iter_errors(data), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{list(e.absolute_path)}: {e.message[:200]}" for e in errors[:10])


@pytest.mark.parametrize(("schema", "output"), CASES)
def test_output_missing_a_required_key_is_invalid(schema, output, outputs):
    data = outputs(output)
    validator = _validator(schema)
    for key in _schema(schema)["required"]:
        broken = copy.deepcopy(data)
        del broken[key]
        assert not validator.is_valid(broken), f"{schema} schema accepts an output without {key!r}"
    *parents, last = NESTED_REQUIRED[output]
    broken = copy.deepcopy(data)
    node = broken
    for step in parents:
        node = node[step]
    del node[last]
    assert not validator.is_valid(broken), (
        f"{schema} schema accepts an output without {NESTED_REQUIRED[output]}"
    )


def test_plan_file_is_the_printed_plan(plan_json):
    printed, written = plan_json
    assert written == printed


def test_situation_plan_has_joint_vectors(plan_fig1_json):
    """The Figure 1 task starts and ends at situations: the plan holds q_start and q_goal."""
    plan = plan_fig1_json
    assert plan["status"] == "solved"
    assert set(plan["task"]["start"]) == {"pick"} and set(plan["task"]["goal"]) == {"place"}
    assert len(plan["q_start"]) == len(plan["q_goal"]) == 6


def test_map_npz_holds_the_contract_arrays(map_json):
    """map.npz (no pickles): the arrays of docs/outputs.md, with the shapes the JSON reports."""
    n_g, n_p, n_t, n_f = (map_json[k] for k in ("n_grasp", "n_place", "n_theta", "n_phi"))
    with np.load(map_json["files"]["map"], allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    cells = (n_g, n_p, n_t, n_f)
    assert a["grid"].dtype == bool and a["grid"].shape == cells
    assert a["rejected_by"].dtype == np.uint8 and a["rejected_by"].shape == cells
    assert list(a["rejected_by_names"][:6]) == [
        "feasible",
        "hand-object",
        "contact-area",
        "hand-table",
        "ik",
        "arm-table",
    ]
    np.testing.assert_array_equal(a["grid"], a["rejected_by"] == 0)
    np.testing.assert_allclose(a["theta"], 2 * np.pi * np.arange(n_t) / n_t)
    np.testing.assert_allclose(a["phi"], 2 * np.pi * np.arange(n_f) / n_f)
    assert a["T_object_flange"].shape == (n_g, n_t, 4, 4)
    assert a["T_world_object"].shape == (n_p, n_f, 4, 4)
    assert a["width"].shape == (n_g,)
    assert a["grid"].mean() == pytest.approx(map_json["feasible_fraction"])


@pytest.mark.parametrize(("name", "base"), [("plan3", "plan"), ("plan4", "plan2")])
def test_the_n_joint_plan_schemas_are_their_6_joint_ones_with_n_items(name, base):
    """``regrasp-plan/3`` (``/4``) is ``regrasp-plan/1`` (``/2``) but for its name, ``n_joints`` and
    ``joint_names``, and joint vectors of any length (the verifier holds them to ``n_joints``)."""
    schema, six = _schema(name), _schema(base)
    version = name[-1]
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$id"] == schema["properties"]["schema"]["const"] == f"regrasp-plan/{version}"
    props = schema["properties"]
    assert props["n_joints"]["type"] == "integer" and props["n_joints"]["not"] == {"const": 6}
    assert props["joint_names"]["items"] == {"type": "string"}
    assert schema["$defs"]["joints"]["minItems"] == 1 and "maxItems" not in schema["$defs"]["joints"]
    assert six["$defs"]["joints"]["minItems"] == six["$defs"]["joints"]["maxItems"] == 6
    # undo the differences: what is left is the 6-joint schema itself
    back = copy.deepcopy(schema)
    back["$id"], back["title"] = six["$id"], six["title"]
    back["required"] = [k for k in back["required"] if k not in ("n_joints", "joint_names")]
    back["properties"] = {k: v for k, v in props.items() if k not in ("n_joints", "joint_names")}
    back["properties"]["schema"] = six["properties"]["schema"]
    back["$defs"]["joints"] = six["$defs"]["joints"]
    if version == "4":
        p = back["properties"]
        p["q_home"] = six["properties"]["q_home"]
        for k in ("velocity", "acceleration"):
            del p["limits"]["properties"][k]["description"]
        p["motions"]["items"]["properties"]["q"]["items"] = six["properties"]["motions"]["items"][
            "properties"
        ]["q"]["items"]
    assert back == six
