"""Task files: every example loads, round trips, overrides, and each bad input is refused clearly."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.task import (
    Task,
    load_task,
    parse_resolution,
    parse_table_point,
    task_from_dict,
    task_from_resolved,
)

TASKS_DIR = Path(__file__).resolve().parent.parent / "scripts" / "tasks"
EXAMPLES = sorted(TASKS_DIR.glob("*.yaml"))

# Degrees written back from radians pick up round-off of a few ulps; this is far below any angle that matters.
ANGLE_TOL = 1e-12

BASE: dict[str, Any] = {
    "object": "builtin:l_bracket",
    "robot": "builtin:puma560",
    "gripper": "builtin:parallel_jaw",
    "table": {"point": [0.55, 0.0, 0.35]},
    "resolution": {"theta": 72, "phi": 72},
    "start": {"grasp": {"class": 0, "theta_deg": 40}},
    "goal": {"grasp": {"class": 3, "theta_deg": [80, 100]}},
}

PICK = {
    "T_world_object": {"xyz": [0.38, -0.45, 0.30], "rpy_deg": [0, -90, 0]},
    "obstacles": [{"box": {"size": [0.4, 0.12, 0.3], "xyz": [0.35, -0.45, 0.15]}}],
}


def _with(*edits: tuple[str, Any]) -> dict[str, Any]:
    """BASE with ``("a.b.c", value)`` edits applied; value ``...`` deletes the key."""
    data = copy.deepcopy(BASE)
    for dotted, value in edits:
        *parents, last = dotted.split(".")
        node = data
        for key in parents:
            node = node.setdefault(key, {})
        if value is ...:
            node.pop(last, None)
        else:
            node[last] = value
    return data


def _write(tmp_path: Path, content: dict | str, name: str = "task.yaml") -> Path:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    return path


def _assert_same(a: Task, b: Task) -> None:
    assert a.object_source == b.object_source
    assert a.robot_source == b.robot_source and a.gripper_source == b.gripper_source
    assert a.object_scale == b.object_scale
    np.testing.assert_allclose(a.T_world_root, b.T_world_root, atol=1e-15)
    np.testing.assert_array_equal(a.table.point, b.table.point)
    np.testing.assert_array_equal(a.table.size, b.table.size)
    np.testing.assert_array_equal(a.table.center, b.table.center)
    assert (a.n_theta, a.n_phi) == (b.n_theta, b.n_phi)
    assert a.start.grasp_class == b.start.grasp_class and a.goal.grasp_class == b.goal.grasp_class
    if a.start.theta is not None:
        assert b.start.theta == pytest.approx(a.start.theta, abs=ANGLE_TOL)
    if a.goal.theta_range is not None:
        assert b.goal.theta_range == pytest.approx(a.goal.theta_range, abs=ANGLE_TOL)
    for sa, sb in ((a.start.pick, b.start.pick), (a.goal.place, b.goal.place)):
        assert (sa is None) == (sb is None)
        if sa is not None and sb is not None:
            np.testing.assert_allclose(sa.T_world_object, sb.T_world_object, atol=1e-15)
            assert len(sa.obstacles) == len(sb.obstacles)
            for ba, bb in zip(sa.obstacles, sb.obstacles, strict=True):
                np.testing.assert_array_equal(ba.size, bb.size)
                np.testing.assert_allclose(ba.T_world_box, bb.T_world_box, atol=1e-15)


# ------------------------------------------------------------------------------------------ examples


def test_examples_exist() -> None:
    names = {p.stem for p in EXAMPLES}
    assert {"l_bracket_grasp", "l_bracket_fig1", "t_part", "u_channel", "wedge", "hex_prism"} <= names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_loads_and_round_trips(path: Path) -> None:
    task = load_task(path)
    assert task.file == path.resolve()
    assert (task.n_theta, task.n_phi) == ((360, 360) if path.stem == "l_bracket_fig1" else (72, 72))
    again = task_from_dict(yaml.safe_load(yaml.safe_dump(task.to_dict())), file=task.file)
    _assert_same(task, again)
    resolved = json.loads(json.dumps(task.resolved()))
    assert set(resolved) >= {"object_file", "object_scale", "robot_file", "gripper_file", "robot_base"}
    assert set(resolved) >= {"table", "resolution", "start", "goal"}
    assert Path(resolved["robot_file"]).is_file() and Path(resolved["gripper_file"]).is_file()
    _assert_same(task, task_from_resolved(resolved, file=task.file))


def test_example_classes_exist() -> None:
    """The examples' class indices exist for the built-in gripper (computed, not assumed)."""
    from regrasp_jax.geometry.grasps import grasp_classes
    from regrasp_jax.geometry.mesh import load_object
    from regrasp_jax.gripper import load_gripper

    gripper = load_gripper("builtin:parallel_jaw")
    counts: dict[str, int] = {}
    for path in EXAMPLES:
        task = load_task(path)
        if task.object_source not in counts:
            grasps = grasp_classes(load_object(task.object_source, task.object_scale), gripper)
            counts[task.object_source] = grasps.n_grasp
        task.check_classes(counts[task.object_source])


def test_fig1_object_rests_on_its_boxes_without_intersecting() -> None:
    """The Figure 1 part touches its conveyor/fixture top and overlaps no obstacle (all axis-aligned here)."""
    from regrasp_jax.geometry.mesh import load_object

    touch = 1e-9  # m: "resting on" means touching to round-off
    task = load_task(TASKS_DIR / "l_bracket_fig1.yaml")
    vertices = np.asarray(load_object(task.object_source).mesh.vertices)
    for situation in (task.start.pick, task.goal.place):
        assert situation is not None
        T = situation.T_world_object
        world = vertices @ T[:3, :3].T + T[:3, 3]
        lo, hi = world.min(axis=0), world.max(axis=0)
        supported = False
        for box in situation.obstacles:
            np.testing.assert_allclose(box.T_world_box[:3, :3], np.eye(3), atol=1e-12)
            b_lo = box.T_world_box[:3, 3] - box.size / 2
            b_hi = box.T_world_box[:3, 3] + box.size / 2
            overlap = np.minimum(hi, b_hi) - np.maximum(lo, b_lo)
            assert np.any(overlap <= touch), f"obstacle {box} intersects the part"
            supported |= abs(b_hi[2] - lo[2]) < touch and bool(np.all(overlap[:2] > 0))
        assert supported, "the part must rest on an obstacle's top face"


# ------------------------------------------------------------------------------------------ semantics


def test_defaults(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, _with(("robot", ...), ("gripper", ...), ("resolution", ...))))
    assert task.robot_source == "builtin:puma560" and task.gripper_source == "builtin:parallel_jaw"
    assert (task.n_theta, task.n_phi) == (360, 360)
    assert task.object_scale == 1.0
    np.testing.assert_array_equal(task.T_world_root, np.eye(4))
    np.testing.assert_array_equal(task.table.size, [0.6, 0.6])
    np.testing.assert_array_equal(task.table.center, [0.55, 0.0])


def test_angles_are_exact_radians(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, _with(("goal.grasp.theta_deg", [350, 370]))))
    assert task.start.theta == math.radians(40)
    assert task.goal.theta_range == (math.radians(350), math.radians(370))  # not wrapped


def test_goal_single_angle_and_any_angle(tmp_path: Path) -> None:
    one = load_task(_write(tmp_path, _with(("goal.grasp.theta_deg", 90))))
    assert one.goal.theta_range == (math.radians(90), math.radians(90))
    assert one.resolved()["goal"]["grasp"]["theta_deg"] == pytest.approx(90)
    anything = load_task(_write(tmp_path, _with(("goal.grasp.theta_deg", ...))))
    assert anything.goal.theta_range == (0.0, 2 * math.pi)
    full = load_task(_write(tmp_path, _with(("goal.grasp.theta_deg", [10, 370]))))
    lo, hi = full.goal.theta_range or (0.0, 0.0)
    assert hi - lo <= 2 * math.pi


def test_situations(tmp_path: Path) -> None:
    data = _with(("start", {"pick": PICK}), ("goal", {"place": {"T_world_object": np.eye(4).tolist()}}))
    task = load_task(_write(tmp_path, data))
    assert task.start.pick is not None and task.start.grasp_class is None
    assert len(task.start.pick.obstacles) == 1
    np.testing.assert_allclose(task.start.pick.obstacles[0].T_world_box[:3, 3], [0.35, -0.45, 0.15])
    assert task.goal.place is not None and task.goal.place.obstacles == ()
    task.check_classes(0)  # situations name no class


def test_json_task(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, json.dumps(BASE), "task.json"))
    assert task.goal.grasp_class == 3


def test_paths_relative_to_task_file_not_cwd(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "parts").mkdir()
    mesh = tmp_path / "parts" / "block.stl"
    mesh.write_bytes((Path(__file__).parent / "data" / "mesh_block_mm.stl").read_bytes())
    gripper = tmp_path / "hand.yaml"
    gripper.write_text((TASKS_DIR.parent.parent / "robots" / "grippers" / "parallel_jaw.yaml").read_text())
    path = _write(
        tmp_path, _with(("object", "parts/block.stl"), ("object_scale", 0.001), ("gripper", "hand.yaml"))
    )
    monkeypatch.chdir(tmp_path.parent)
    task = load_task(path)
    assert task.object_source == str(mesh.resolve())
    assert task.gripper_source == str(gripper.resolve())
    assert task.resolved()["object_file"] == str(mesh.resolve())


def test_no_home_expansion(tmp_path: Path) -> None:
    path = _write(tmp_path, _with(("object", "~/block.stl")))
    with pytest.raises(RegraspInputError) as info:
        load_task(path)
    assert str(tmp_path / "~" / "block.stl") in str(info.value)


@pytest.mark.parametrize(("units", "scale"), [("mm", 0.001), ("cm", 0.01), ("m", 1.0), ("in", 0.0254)])
def test_object_units_set_the_scale_and_round_trip(tmp_path: Path, units: str, scale: float) -> None:
    task = load_task(_write(tmp_path, _with(("object_units", units))))
    assert (task.object_units, task.object_scale) == (units, scale)
    agreeing = load_task(_write(tmp_path, _with(("object_units", units), ("object_scale", scale))))
    assert agreeing.object_scale == scale  # both given and equal: fine
    resolved = json.loads(json.dumps(task.resolved()))
    assert (resolved["object_units"], resolved["object_scale"]) == (units, scale)
    again = task_from_resolved(resolved, file=task.file)
    assert (again.object_units, again.object_scale) == (units, scale)
    assert "object_units" not in load_task(_write(tmp_path, BASE)).resolved()  # echoed only when given


def test_mesh_options_from_the_file_and_the_command_line(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, BASE))
    assert (task.strict_mesh, task.body) == (False, "one")
    strict = load_task(_write(tmp_path, _with(("strict_mesh", True), ("body", "largest"))))
    assert (strict.strict_mesh, strict.body) == (True, "largest")
    resolved = json.loads(json.dumps(strict.resolved()))
    assert (resolved["strict_mesh"], resolved["body"]) == (True, "largest")
    again = task_from_resolved(resolved, file=strict.file)  # `regrasp show` reads the mesh the same way
    assert (again.strict_mesh, again.body) == (True, "largest")
    overridden = load_task(_write(tmp_path, BASE), strict_mesh=True, body="largest")
    assert (overridden.strict_mesh, overridden.body) == (True, "largest")
    kept = load_task(_write(tmp_path, _with(("body", "largest"))), strict_mesh=None, body=None)
    assert kept.body == "largest"  # None: the file's value stays
    with pytest.raises(RegraspInputError, match=r"body \(--body\): expected one of one, largest"):
        task.with_overrides(body="every")


# ------------------------------------------------------------------------------------------ overrides


def test_override_table_point_moves_only_h(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, BASE))
    moved = task.with_overrides(table_point=[0.5, 0.1, 0.3])
    np.testing.assert_array_equal(moved.table.point, [0.5, 0.1, 0.3])
    np.testing.assert_array_equal(moved.table.center, [0.5, 0.1])  # center was not given: it follows H
    assert (moved.n_theta, moved.n_phi) == (task.n_theta, task.n_phi)
    assert moved.start == task.start and moved.goal == task.goal
    assert moved.object_source == task.object_source
    np.testing.assert_array_equal(task.table.point, [0.55, 0.0, 0.35])  # the original is unchanged
    as_text = load_task(_write(tmp_path, BASE), table_point="0.5,0.1,0.3")
    np.testing.assert_array_equal(as_text.table.point, moved.table.point)


def test_override_resolution(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, BASE))
    finer = task.with_overrides(resolution=(180, 90))
    assert (finer.n_theta, finer.n_phi) == (180, 90)
    np.testing.assert_array_equal(finer.table.point, task.table.point)
    assert load_task(_write(tmp_path, BASE), resolution="36,48").n_phi == 48


def test_override_off_table_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, _with(("table.center", [0.55, 0.0])))
    task = load_task(path)
    with pytest.raises(RegraspInputError) as info:
        task.with_overrides(table_point=[1.5, 0.0, 0.35])
    message = str(info.value)
    assert str(path) in message and "table.point" in message and "--table-point" in message
    assert "off the table" in message


@pytest.mark.parametrize("resolution", [(0, 72), (72, 10**6), (72.5, 72), "72", "72,x", "0,72"])
def test_override_bad_resolution_refused(tmp_path: Path, resolution: Any) -> None:
    task = load_task(_write(tmp_path, BASE))
    with pytest.raises(RegraspInputError, match="resolution"):
        task.with_overrides(resolution=resolution)


@pytest.mark.parametrize("value", [0, 17, 2.5, "16", True, None])
def test_bad_ik_samples_refused(tmp_path: Path, value: Any) -> None:
    """``ik_samples`` (a 7-joint arm's q7 samples): an integer in 1..16, named with the fix."""
    with pytest.raises(RegraspInputError, match="ik_samples") as info:
        load_task(_write(tmp_path, _with(("ik_samples", value))))
    assert "1..16" in str(info.value) and info.value.fix


def test_ik_samples_round_trips(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, _with(("ik_samples", 4))))
    assert task.ik_samples == 4 and task.to_dict()["ik_samples"] == 4
    assert task_from_dict(yaml.safe_load(yaml.safe_dump(task.to_dict())), file=task.file).ik_samples == 4
    assert "ik_samples" not in load_task(_write(tmp_path, BASE)).to_dict()  # the default is not written


@pytest.mark.parametrize("text", ["1,2", "a,b,c", "0.5,0,nan", "", "0.5;0;0.3"])
def test_parse_table_point_refuses(text: str) -> None:
    with pytest.raises(RegraspInputError, match="--table-point") as info:
        parse_table_point(text)
    assert info.value.fix


def test_parse_cli_values() -> None:
    np.testing.assert_array_equal(parse_table_point("0.55,0,0.35"), [0.55, 0.0, 0.35])
    assert parse_resolution("72, 36") == (72, 36)
    with pytest.raises(RegraspInputError, match="--resolution"):
        parse_resolution("72,36,1")


# ------------------------------------------------------------------------------------------ bad input

# (id, file content (dict, or raw text), file name, field named in the message, fix fragment or None,
#  n_grasp for check_classes or None: then loading itself must fail)
BAD: list[tuple[str, dict | str, str, str, str | None, int | None]] = [
    (
        "unknown-top-key",
        _with(("tabel", {"point": [0, 0, 1]})),
        "t.yaml",
        "tabel",
        "did you mean 'table'",
        None,
    ),
    (
        "unknown-nested-key",
        _with(("start.grasp", {"class": 0, "theta": 40})),
        "t.yaml",
        "start.grasp.theta",
        "did you mean 'start.grasp.theta_deg'",
        None,
    ),
    ("unknown-table-key", _with(("table.heigth", 0.3)), "t.yaml", "table.heigth", "allowed here", None),
    (
        "start-grasp-and-pick",
        _with(("start.pick", PICK)),
        "t.yaml",
        "start",
        "delete start.grasp or start.pick",
        None,
    ),
    ("start-neither", _with(("start", {})), "t.yaml", "start", "add start.grasp", None),
    (
        "goal-grasp-and-place",
        _with(("goal.place", PICK)),
        "t.yaml",
        "goal",
        "delete goal.grasp or goal.place",
        None,
    ),
    ("missing-goal", _with(("goal", ...)), "t.yaml", "goal", "add `goal:`", None),
    (
        "missing-table-point",
        _with(("table", {"size": [1, 1]})),
        "t.yaml",
        "table.point",
        "add `point:`",
        None,
    ),
    (
        "class-negative",
        _with(("start.grasp.class", -1)),
        "t.yaml",
        "start.grasp.class",
        "regrasp inspect",
        None,
    ),
    ("class-not-int", _with(("start.grasp.class", 1.5)), "t.yaml", "start.grasp.class", "integer", None),
    (
        "class-out-of-range",
        _with(("goal.grasp.class", 12)),
        "t.yaml",
        "goal.grasp.class",
        "regrasp inspect",
        10,
    ),
    ("start-class-out-of-range", _with(("start.grasp.class", 10)), "t.yaml", "start.grasp.class", "0..9", 10),
    (
        "range-reversed",
        _with(("goal.grasp.theta_deg", [200, 100])),
        "t.yaml",
        "goal.grasp.theta_deg",
        "write [100, 200] or [200, 460]",
        None,
    ),
    (
        "range-empty",
        _with(("goal.grasp.theta_deg", [90, 90])),
        "t.yaml",
        "goal.grasp.theta_deg",
        "theta_deg: 90",
        None,
    ),
    (
        "range-over-360",
        _with(("goal.grasp.theta_deg", [0, 400])),
        "t.yaml",
        "goal.grasp.theta_deg",
        "360",
        None,
    ),
    (
        "range-three-values",
        _with(("goal.grasp.theta_deg", [0, 10, 20])),
        "t.yaml",
        "goal.grasp.theta_deg",
        "[lo, hi]",
        None,
    ),
    (
        "theta-nan",
        _with(("start.grasp.theta_deg", float("nan"))),
        "t.yaml",
        "start.grasp.theta_deg",
        "finite",
        None,
    ),
    (
        "theta-inf-in-range",
        _with(("goal.grasp.theta_deg", [0, float("inf")])),
        "t.yaml",
        "goal.grasp.theta_deg[1]",
        "finite",
        None,
    ),
    (
        "theta-string",
        _with(("start.grasp.theta_deg", "40deg")),
        "t.yaml",
        "start.grasp.theta_deg",
        "plain number",
        None,
    ),
    (
        "table-point-off-table",
        _with(("table.center", [0.0, 0.0])),
        "t.yaml",
        "table.point",
        "table.center",
        None,
    ),
    ("table-below-floor", _with(("table.point", [0.55, 0.0, -0.1])), "t.yaml", "table.point", "z > 0", None),
    ("table-size-zero", _with(("table.size", [0.0, 0.6])), "t.yaml", "table.size", "[0.6, 0.6]", None),
    (
        "table-point-two-values",
        _with(("table.point", [0.5, 0.0])),
        "t.yaml",
        "table.point",
        "[x, y, z]",
        None,
    ),
    (
        "resolution-zero",
        _with(("resolution.theta", 0)),
        "t.yaml",
        "resolution.theta",
        "integer in [8, 7200]",
        None,
    ),
    (
        "resolution-negative",
        _with(("resolution.phi", -72)),
        "t.yaml",
        "resolution.phi",
        "integer in [8, 7200]",
        None,
    ),
    (
        "resolution-absurd",
        _with(("resolution.phi", 10**6)),
        "t.yaml",
        "resolution.phi",
        "integer in [8, 7200]",
        None,
    ),
    ("resolution-float", _with(("resolution.theta", 72.5)), "t.yaml", "resolution.theta", "integer", None),
    ("resolution-bool", _with(("resolution.theta", True)), "t.yaml", "resolution.theta", "integer", None),
    ("object-scale-zero", _with(("object_scale", 0)), "t.yaml", "object_scale", "0.001", None),
    ("object-scale-nan", _with(("object_scale", float("nan"))), "t.yaml", "object_scale", "finite", None),
    (
        "object-units-and-scale-disagree",
        _with(("object_units", "mm"), ("object_scale", 1.0)),
        "t.yaml",
        "object_scale: 1 contradicts object_units: mm",
        "only one",
        None,
    ),
    (
        "object-units-unknown",
        _with(("object_units", "inch")),
        "t.yaml",
        "object_units",
        "did you mean in?",
        None,
    ),
    ("object-units-number", _with(("object_units", 0.001)), "t.yaml", "object_units", "mm, cm, m, in", None),
    ("strict-mesh-string", _with(("strict_mesh", "yes")), "t.yaml", "strict_mesh", "true", None),
    ("body-unknown", _with(("body", "all")), "t.yaml", "body", "largest", None),
    (
        "object-missing-file",
        _with(("object", "parts/missing.stl")),
        "t.yaml",
        "object",
        "task file's folder",
        None,
    ),
    ("object-bad-format", _with(("object", "t.yaml")), "t.yaml", "object", "stl", None),
    (
        "object-unknown-builtin",
        _with(("object", "builtin:l_braket")),
        "t.yaml",
        "object",
        "did you mean builtin:l_bracket",
        None,
    ),
    (
        "robot-missing-file",
        _with(("robot", "arms/missing.urdf")),
        "t.yaml",
        "robot",
        "task file's folder",
        None,
    ),
    (
        "robot-unknown-builtin",
        _with(("robot", "builtin:puma650")),
        "t.yaml",
        "robot",
        "did you mean builtin:puma560",
        None,
    ),
    (
        "robot-builtin-traversal",
        _with(("robot", "builtin:../robots/puma560")),
        "t.yaml",
        "robot",
        "builtin:puma560",
        None,
    ),
    (
        "gripper-missing-file",
        _with(("gripper", "missing.yaml")),
        "t.yaml",
        "gripper",
        "task file's folder",
        None,
    ),
    ("not-a-mapping", "- object\n- table\n", "t.yaml", "(top level)", "object: builtin:l_bracket", None),
    ("empty-file", "", "t.yaml", "(top level)", "object: builtin:l_bracket", None),
    (
        "malformed-yaml",
        "object: [builtin:l_bracket\ntable: {point: [0.5, 0, 0.3]}\n",
        "t.yaml",
        "line",
        "YAML syntax",
        None,
    ),
    ("malformed-json", '{"object": "builtin:l_bracket",}', "t.json", "line 1", "JSON syntax", None),
    (
        "duplicate-key",
        yaml.safe_dump(BASE) + "object: builtin:wedge\n",
        "t.yaml",
        "duplicate key 'object'",
        "keep only one",
        None,
    ),
    (
        "obstacle-negative-size",
        _with(
            (
                "start",
                {"pick": {**PICK, "obstacles": [{"box": {"size": [0.1, -0.1, 0.1], "xyz": [0, 0, 0]}}]}},
            )
        ),
        "t.yaml",
        "start.pick.obstacles[0].box.size",
        "full edge lengths",
        None,
    ),
    (
        "obstacle-no-pose",
        _with(("start", {"pick": {**PICK, "obstacles": [{"box": {"size": [0.1, 0.1, 0.1]}}]}})),
        "t.yaml",
        "start.pick.obstacles[0].box",
        "xyz",
        None,
    ),
    (
        "obstacle-unknown-key",
        _with(("goal", {"place": {**PICK, "obstacles": [{"cylinder": {"r": 1}}]}})),
        "t.yaml",
        "goal.place.obstacles[0].cylinder",
        "allowed here: box",
        None,
    ),
    (
        "pose-not-rigid",
        _with(("start", {"pick": {"T_world_object": (2 * np.eye(4)).tolist()}})),
        "t.yaml",
        "start.pick.T_world_object",
        "4x4 matrix",
        None,
    ),
    (
        "pose-wrong-shape",
        _with(("goal", {"place": {"T_world_object": np.eye(3).tolist()}})),
        "t.yaml",
        "goal.place.T_world_object",
        "4x4 matrix",
        None,
    ),
    (
        "robot-base-bad",
        _with(("robot_base", {"xyz": [0, 0], "rpy_deg": [0, 0, 0]})),
        "t.yaml",
        "robot_base.xyz",
        "rpy_deg",
        None,
    ),
]


@pytest.mark.parametrize(
    ("content", "name", "field", "fix", "n_grasp"), [c[1:] for c in BAD], ids=[c[0] for c in BAD]
)
def test_bad_input_refused(
    tmp_path: Path, content: dict | str, name: str, field: str, fix: str | None, n_grasp: int | None
) -> None:
    path = _write(tmp_path, content, name)
    with pytest.raises(RegraspInputError) as info:
        task = load_task(path)
        if n_grasp is None:
            pytest.fail("loading should have failed")
        task.check_classes(n_grasp)
    message = str(info.value)
    assert str(path.resolve()) in message, message
    assert field in message, message
    if fix is not None:
        assert info.value.fix and fix in info.value.fix, message
    assert "\n" not in message  # the CLI prints it as one line


def test_bad_input_count() -> None:
    assert len(BAD) >= 15


def test_missing_paths_name_the_resolved_path(tmp_path: Path) -> None:
    for key, rel in (
        ("object", "parts/missing.stl"),
        ("robot", "arms/missing.urdf"),
        ("gripper", "missing.yaml"),
    ):
        with pytest.raises(RegraspInputError) as info:
            load_task(_write(tmp_path, _with((key, rel))))
        assert str((tmp_path / rel).resolve()) in str(info.value)


def test_missing_task_file(tmp_path: Path) -> None:
    with pytest.raises(RegraspInputError, match="task file not found"):
        load_task(tmp_path / "nope.yaml")


def test_resolution_absurd_says_memory(tmp_path: Path) -> None:
    with pytest.raises(RegraspInputError, match="memory"):
        load_task(_write(tmp_path, _with(("resolution.theta", 10**6))))


def test_task_from_dict_without_file() -> None:
    with pytest.raises(RegraspInputError, match="<task>"):
        task_from_dict(_with(("goal", ...)))
    task = task_from_dict(BASE)
    assert task.file is None
    with pytest.raises(RegraspInputError, match="regrasp inspect TASK"):
        task.check_classes(2)
