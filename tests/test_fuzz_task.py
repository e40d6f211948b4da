"""Fuzzing the task file: whatever a task file holds, ``load_task`` gives a Task or one clear error.

The property: ``load_task`` returns a ``Task`` or raises ``RegraspInputError`` whose message is one
line naming the file; no other exception, ever. The files are a valid task (regrasp_jax/task.py,
docs/task-file.md) mutated by hypothesis (1 to 3 edits: a value replaced by junk — wrong types, huge
numbers, NaN and inf, unicode and empty strings, nested lists and mappings —, a key deleted, or an
unknown key added), poses replaced by 4x4 matrices that are not rigid transforms or not finite, file
paths that are unicode, empty, too long or hold a NUL, and raw text or bytes that are not a task at
all; written as YAML or JSON under unicode file names. A few end-to-end runs of ``regrasp inspect``
check the command line's side: exit 2, one line on stderr, no traceback, nothing written.

Budget (sized for CI on 2 cores, reproducible: ``derandomize=True``, no example database,
``deadline=None``; the three properties take a few seconds together):

==============================================================  ========
property                                                        examples
==============================================================  ========
mutated task files (YAML or JSON): a Task or one error line           150
pose fields: a Task or one error line                                   60
raw text and bytes: a Task or one error line                            40
==============================================================  ========

The property also bounds the message's length (under 10 000 characters): a value is quoted cut short.
Found while writing these properties, each fixed (regrasp_jax/task.py, regrasp_jax/frames.py) and kept
as an ``@example``:

* integers beyond float range (``10**400``, which YAML and JSON read as Python ints) raised
  OverflowError from ``float()`` and numpy in every number, vector, pose and resolution field (the
  pose generator finds it unaided);
* mixed-type unknown keys in a pose mapping (``{1: 0, a: 0}``) raised TypeError from ``sorted``;
* a path too long for the file system raised OSError (ENAMETOOLONG) from ``Path.is_file``, and one
  holding a NUL raised ValueError from ``Path.resolve`` (in a task's paths and for the task file);
* PyYAML's constructors raised ValueError or AttributeError on values they cannot build
  (``2001-13-45``, ``!!float 1x``, ``!!timestamp x``, an integer of 5000 digits — JSON too), and
  both parsers RecursionError on deep nesting;
* YAML aliases nested 7 deep (a 0.4 kB file) stood for 4·10⁷ strings, and the error message quoted
  them all (3·10⁸ characters; a level more, 3·10⁹): a file now stands for at most 100 000 values.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.task import Task, load_task


def _settings(max_examples: int) -> settings:
    """CI's budget: reproducible (derandomized, no example database), no deadline."""
    return settings(
        max_examples=max_examples,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


BASE: dict[str, Any] = {
    "object": "builtin:l_bracket",
    "object_scale": 1.0,
    "robot": "builtin:puma560",
    "gripper": "builtin:parallel_jaw",
    "robot_base": {"xyz": [0.0, 0.0, 0.0], "rpy_deg": [0.0, 0.0, 0.0]},
    "table": {"point": [0.55, 0.0, 0.35], "size": [0.6, 0.6]},
    "resolution": {"theta": 72, "phi": 72},
    "start": {"grasp": {"class": 0, "theta_deg": 40}},
    "goal": {"grasp": {"class": 3, "theta_deg": [80, 100]}},
}
SITUATIONS: dict[str, Any] = {
    **BASE,
    "start": {
        "pick": {
            "T_world_object": {"xyz": [0.38, -0.45, 0.30], "rpy_deg": [0, -90, 0]},
            "obstacles": [{"box": {"size": [0.4, 0.12, 0.3], "xyz": [0.35, -0.45, 0.15]}}],
        }
    },
    "goal": {
        "place": {
            "T_world_object": [[1, 0, 0, 0.5], [0, 1, 0, 0.2], [0, 0, 1, 0.4], [0, 0, 0, 1]],
            "obstacles": [
                {
                    "box": {
                        "size": [0.1, 0.1, 0.1],
                        "T_world_box": [[1, 0, 0, 0.5], [0, 1, 0, 0.4], [0, 0, 1, 0.05], [0, 0, 0, 1]],
                    }
                }
            ],
        }
    },
}
# files beside the task, so that paths in it can name something that exists (of a wrong kind, too)
BESIDE = {"part.stl": b"solid x\nendsolid x\n", "part.txt": b"not a mesh\n", "robot.urdf": b"<robot/>"}


def _alias_bomb(levels: int) -> bytes:
    """A task whose table.point stands for 9**(levels + 1) strings through nested YAML aliases (~50 B a level)."""
    node = "[" + ", ".join(["lol"] * 9) + "]"
    for k in range(levels):
        node = f"[&a{k} {node}" + f", *a{k}" * 8 + "]"
    return (
        f"object: builtin:l_bracket\ntable: {{point: {node}}}\n"
        "start: {grasp: {class: 0, theta_deg: 0}}\ngoal: {grasp: {class: 0}}\n"
    ).encode()


# before the value budget, this file of 0.4 kB gave an error message of 3·10⁸ characters (8 levels: 3·10⁹)
ALIAS_BOMB = _alias_bomb(7)
HUGE = [10**400, -(10**400), 2**63, 2**64 + 1, 1e308, -1e308, 5e-324, 1e-320]
FUNNY_STRINGS = [
    "",
    " ",
    "builtin:",
    "builtin:l_bracket",
    "builtin:nope",
    "builtin:../../etc/passwd",
    "nan",
    "inf",
    "-1e999",
    "0x10",
    "part.stl",
    "part.txt",
    "robot.urdf",
    ".",
    "..",
    "/",
    "~/part.stl",
    "$HOME/part.stl",
    "pièce/ünïcødé.stl",
    "部品.stl",
    "a" * 300 + ".stl",
    ("x" * 200 + "/") * 30 + "p.stl",
    "nul\x00byte.stl",
    "new\nline.stl",
    "\u2028.stl",
]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.sampled_from(HUGE),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(FUNNY_STRINGS),
)
junk = st.recursive(
    scalars,
    lambda kids: st.one_of(
        st.lists(kids, max_size=5),
        st.dictionaries(st.one_of(st.text(max_size=8), st.integers()), kids, max_size=4),
    ),
    max_leaves=12,
)
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5), st.sampled_from(HUGE))
# 4x4 matrices: rigid transforms, then almost (scaled, reflected, sheared, a bad last row), non-finite
matrices = st.one_of(
    st.lists(st.lists(numbers, min_size=4, max_size=4), min_size=4, max_size=4),
    st.lists(st.lists(numbers, min_size=0, max_size=5), min_size=0, max_size=5),
    st.sampled_from(
        [
            [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]],
            [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            [[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
            [[1, 0, 0, math.nan], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            [[1, 0, 0, math.inf], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            [[1, 0, 0, 10**400], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            [[0] * 4] * 4,
        ]
    ),
)
poses = st.one_of(
    matrices,
    st.fixed_dictionaries(
        {},
        optional={
            "xyz": st.lists(numbers, min_size=0, max_size=4),
            "rpy_deg": st.lists(numbers, min_size=0, max_size=4),
            "T": junk,
        },
    ),
    junk,
)
POSE_FIELDS = [
    ("robot_base",),
    ("start", "pick", "T_world_object"),
    ("goal", "place", "T_world_object"),
    ("goal", "place", "obstacles", 0, "box", "T_world_box"),
    ("start", "pick", "obstacles", 0, "box", "xyz"),
    ("start", "pick", "obstacles", 0, "box", "rpy_deg"),
    ("start", "pick", "obstacles", 0, "box", "size"),
    ("table", "point"),
]
file_names = st.text(
    alphabet=st.characters(blacklist_categories=("Cs", "Cc", "Zl", "Zp"), blacklist_characters="/\\"),
    min_size=1,
    max_size=16,
).filter(lambda s: s not in (".", ".."))


def _paths(node: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every path to a value in a nested task (mapping keys and list indices)."""
    if isinstance(node, dict):
        items: Any = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        return
    for key, value in items:
        yield (*prefix, key)
        yield from _paths(value, (*prefix, key))


def _parent(data: Any, path: tuple) -> Any:
    for key in path[:-1]:
        data = data[key]
    return data


def _dump(data: Any, as_json: bool) -> bytes:
    if as_json:
        return json.dumps(data, allow_nan=True).encode()  # NaN, Infinity: Python's json reads them back
    return yaml.safe_dump(data, allow_unicode=True).encode()


@contextmanager
def _task_file(content: bytes, name: str, suffix: str) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder).resolve()
        for beside, data in BESIDE.items():
            (base / beside).write_bytes(data)
        (base / "dir.stl").mkdir()
        path = base / f"{name}{suffix}"
        path.write_bytes(content)
        yield path


def _check(path: Path) -> None:
    """The property: a Task, or a RegraspInputError whose message is one line naming the file."""
    try:
        task = load_task(path)
    except RegraspInputError as error:
        message = str(error)
        assert len(message.splitlines()) == 1, message
        assert len(message) < 10_000, message[:500]  # no value is spelt out whole, however large
        assert message.startswith(f"{path}: "), message
    else:
        assert isinstance(task, Task)


@st.composite
def mutated(draw: st.DrawFn) -> dict[str, Any]:
    data = copy.deepcopy(draw(st.sampled_from([BASE, SITUATIONS])))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(data))
        if not paths:
            break
        path = paths[draw(st.integers(0, len(paths) - 1))]  # (sampled_from favours the first few)
        parent = _parent(data, path)
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(junk)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.one_of(st.text(max_size=10), st.integers(), st.booleans()))] = draw(junk)
        else:
            parent.append(draw(junk))
    return data


@_settings(150)
@given(data=mutated(), as_json=st.booleans(), name=file_names)
@example(data={**BASE, "object_scale": 10**400}, as_json=False, name="huge scale")
@example(data={**BASE, "table": {"point": [0.55, 0.0, 10**400]}}, as_json=True, name="huge point")
@example(data={**BASE, "resolution": {"theta": 10**400, "phi": 72}}, as_json=False, name="huge grid")
@example(data={**BASE, "start": {"grasp": {"class": 10**400, "theta_deg": 0}}}, as_json=False, name="c")
@example(data={**BASE, "goal": {"grasp": {"class": 0, "theta_deg": [10**400, 1]}}}, as_json=False, name="g")
@example(data={**BASE, "object": "a" * 300 + ".stl"}, as_json=False, name="long path")
@example(data={**BASE, "robot": ("x" * 200 + "/") * 30 + "r.urdf"}, as_json=False, name="deep path")
@example(data={**BASE, "gripper": "nul\x00byte.yaml"}, as_json=True, name="nul")
@example(data={**BASE, "object": "pièce/ünïcødé.stl"}, as_json=False, name="ünïcødé")
@example(data={**BASE, "object": "new\nline.stl"}, as_json=False, name="newline")
@example(data={**BASE, 7: "int key"}, as_json=False, name="int key")
def test_mutated_task_files_give_a_task_or_one_error_line(data: dict, as_json: bool, name: str) -> None:
    content = _dump(data, as_json)
    with _task_file(content, name, ".json" if as_json else ".yaml") as path:
        _check(path)


@_settings(60)
@given(field=st.sampled_from(POSE_FIELDS), pose=poses, as_json=st.booleans())
@example(
    field=("robot_base",), pose=[[1, 0, 0, 10**400], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], as_json=False
)
@example(field=("robot_base",), pose={"xyz": [10**400, 0, 0]}, as_json=False)
@example(field=("start", "pick", "obstacles", 0, "box", "size"), pose=[10**400, 1, 1], as_json=False)
@example(field=("robot_base",), pose=[[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]], as_json=True)
@example(field=("robot_base",), pose={"xyz": [math.nan, 0, 0]}, as_json=True)
@example(field=("robot_base",), pose={1: 0, "a": 0}, as_json=False)
def test_pose_fields_give_a_task_or_one_error_line(field: tuple, pose: Any, as_json: bool) -> None:
    data = copy.deepcopy(SITUATIONS)
    _parent(data, field)[field[-1]] = pose
    with _task_file(_dump(data, as_json), "pose", ".json" if as_json else ".yaml") as path:
        _check(path)


@_settings(40)
@given(
    content=st.one_of(
        st.binary(max_size=200),
        st.text(max_size=200).map(str.encode),
        st.sampled_from(
            [
                b"",
                b"\xff\xfe\x00",
                b"[1, 2",
                b"{object: [",
                b"object: builtin:l_bracket\nobject: builtin:l_bracket\n",
                b"- 1\n- 2\n",
                b"!!python/object/apply:os.system ['true']",
                b"a: &x [*x]\n",
                b"table: {point: [0.55, 0, .nan]}\n",
                b"\xef\xbb\xbfobject: 1\n",
                b"object: " + b"[" * 5000 + b"]" * 5000 + b"\n",
            ]
        ),
    ),
    suffix=st.sampled_from([".yaml", ".json", ".yml", ""]),
)
@example(content=b"object: " + b"[" * 5000 + b"]" * 5000 + b"\n", suffix=".yaml")
@example(content=b"[" * 100000, suffix=".json")
@example(content=b"object_scale: 2001-13-45\n", suffix=".yaml")
@example(content=b"object_scale: !!float 1x\n", suffix=".yaml")
@example(content=b"object: !!timestamp x\n", suffix=".yaml")
@example(content=b"object_scale: 1" + b"0" * 5000 + b"\n", suffix=".yaml")
@example(content=b'{"object_scale": 1' + b"0" * 5000 + b"}", suffix=".json")
@example(content=ALIAS_BOMB, suffix=".yaml")
def test_raw_files_give_a_task_or_one_error_line(content: bytes, suffix: str) -> None:
    with _task_file(content, "raw", suffix) as path:
        _check(path)


@pytest.mark.parametrize("name", ["a" * 300 + ".yaml", "nul\x00byte.yaml", "missing.yaml"])
def test_an_unusable_task_path_is_one_error_line(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    with pytest.raises(RegraspInputError) as error:
        load_task(path)
    assert len(str(error.value).splitlines()) == 1
    assert str(error.value).startswith(f"{path}: ")


# ------------------------------------------------------------------------------- the command line

CLI_CASES = {
    "nan pose": {**BASE, "robot_base": [[1, 0, 0, math.nan], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
    "not a rotation": {**BASE, "robot_base": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
    "huge number": {**BASE, "object_scale": 10**400},
    "junk": "object: [1, {a: b}]\ntable: 3\n\x85\n",
}


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_regrasp_inspect_on_a_bad_task_file_is_one_line_and_exit_2(tmp_path: Path, case: str) -> None:
    content = CLI_CASES[case]
    folder = tmp_path / "tasks"
    folder.mkdir()
    task = folder / "bäd task.yaml"
    task.write_bytes(content.encode() if isinstance(content, str) else _dump(content, False))
    cache, pictures = tmp_path / "cache", tmp_path / "pictures"
    env = {**os.environ, "REGRASP_CACHE_DIR": str(cache)}
    env.pop("REGRASP_DEBUG", None)
    regrasp = Path(sys.executable).with_name("regrasp")
    run = subprocess.run(
        [str(regrasp), "inspect", str(task), "--pictures", str(pictures)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 2, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith(f"regrasp inspect: error: {task}: "), lines
    assert "Traceback" not in run.stderr and run.stdout == ""
    assert [p.name for p in folder.iterdir()] == [task.name]  # nothing beside the task
    assert not pictures.exists()
    assert not [p for p in cache.rglob("*") if not p.is_dir()]  # the cache holds no file
