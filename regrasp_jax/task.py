"""Task files: the object, robot, gripper, table, resolution, and the start and goal situations.

The file format is docs/task-file.md (yaml or json). Everything is validated at load time
and every failure is one ``RegraspInputError`` naming the file, the field (``start.grasp.theta_deg``),
the problem and, where there is one, the fix. Inside, lengths are metres and angles radians; only file
fields named ``*_deg`` hold degrees.

Two choices the contract leaves open, fixed here:

- a goal ``theta_deg`` that is one number means that exact angle: ``theta_range = (x, x)``; an absent
  goal ``theta_deg`` means any angle, ``(0, 2π)``;
- ``table.center`` omitted means "centred at H", and it keeps following H when ``--table-point``
  overrides H; a center written in the file stays where it is, so an override may fall off the table.

Robots are not loaded here (that needs pytorch-kinematics); only their source is resolved and checked.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import reprlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.frames import finite_vector, pose_from_spec
from regrasp_jax.resources import BUILTIN_ROBOTS, builtin_robot, grippers_dir, robots_dir
from regrasp_jax.tolerances import IK_SAMPLES as DEFAULT_IK_SAMPLES
from regrasp_jax.tolerances import IK_SAMPLES_MAX as MAX_IK_SAMPLES

ROBOTS_DIR = robots_dir()  # built-in URDFs (package data)
GRIPPERS_DIR = grippers_dir()
MESH_FORMATS = ("stl", "obj", "ply", "off")  # as geometry.SUPPORTED_FORMATS; not imported to stay light
#: ``object_units``: metres per file unit (as geometry.UNIT_SCALES; not imported to stay light).
OBJECT_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}
#: ``body``: "one" refuses a mesh file of several bodies, "largest" keeps the largest (geometry.BODY_CHOICES).
BODY_CHOICES = ("one", "largest")

DEFAULT_ROBOT = "builtin:puma560"
DEFAULT_GRIPPER = "builtin:parallel_jaw"
DEFAULT_RESOLUTION = (360, 360)
DEFAULT_TABLE_SIZE = (0.6, 0.6)  # m

#: Resolution limits per angle axis. Below 8 a grid cell is wider than 45° and misses whole intervals;
#: above 7200 (0.05°) one grasp-placement pair alone holds 5·10⁷ cells, and a map has tens of pairs.
MIN_RESOLUTION = 8
MAX_RESOLUTION = 7200

#: A task file is a few hundred bytes; refusing large files keeps a stray mesh or log from being parsed.
MAX_TASK_FILE_BYTES = 1 << 20
#: ... and values in it, counting each YAML alias as often as it is used, and levels of nesting.
MAX_TASK_VALUES = 100_000
MAX_TASK_DEPTH = 32

# object_scale and object_units agree when equal to this relative tolerance (a scale written back
# from a file, e.g. 0.0254, may carry decimal round-off; any real disagreement is far larger).
_UNIT_SCALE_REL = 1e-9
# Degrees: slack on "hi − lo ≤ 360" so a range written back from radians (360.00000000000006) still loads.
_RANGE_SLACK_DEG = 1e-9
_BUILTIN_NAME = re.compile(r"[A-Za-z0-9_\-]+")
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Box:
    """A box obstacle: ``size`` (3,) full edge lengths, m; ``T_world_box`` (4, 4), its centre's pose."""

    size: np.ndarray
    T_world_box: np.ndarray


@dataclass(frozen=True)
class Situation:
    """The object at a pose among obstacles: ``T_world_object`` (4, 4); ``obstacles`` boxes."""

    T_world_object: np.ndarray
    obstacles: tuple[Box, ...] = ()


@dataclass(frozen=True)
class Table:
    """The table: ``point`` H (3,) m on the top face (at z = point[2]); footprint ``size`` (2,) m at ``center`` (2,) m.

    ``center_follows_point`` records that the file left ``center`` out, so a new H moves the table with it.
    """

    point: np.ndarray
    size: np.ndarray
    center: np.ndarray
    center_follows_point: bool = field(default=False, compare=False)


@dataclass(frozen=True)
class Start:
    """Where the object starts: a held grasp (``grasp_class``, ``theta`` rad, exact) or a ``pick`` situation."""

    grasp_class: int | None = None
    theta: float | None = None
    pick: Situation | None = None


@dataclass(frozen=True)
class Goal:
    """Where it must end: a class with ``theta_range`` (lo, hi) rad, or a ``place`` situation.

    lo ≤ hi ≤ lo + 2π, not wrapped into [0, 2π); lo == hi is one exact angle.
    """

    grasp_class: int | None = None
    theta_range: tuple[float, float] | None = None
    place: Situation | None = None


@dataclass(frozen=True)
class Task:
    """A validated task; sources are ``builtin:<name>`` or absolute paths."""

    file: Path | None
    object_source: str
    object_scale: float
    robot_source: str
    gripper_source: str
    T_world_root: np.ndarray
    table: Table
    n_theta: int
    n_phi: int
    start: Start
    goal: Goal
    object_units: str | None = None  # the file's object_units, when given (object_scale is its factor)
    strict_mesh: bool = False  # refuse any mesh defect instead of repairing it
    body: str = "one"  # "one" or "largest": what a mesh file of several separate bodies gives
    package_paths: tuple[str, ...] = ()  # absolute folders searched for the URDF's package:// meshes
    arm_collision: bool = True  # False: the arm's links are checked against nothing (outputs say so)
    ik_samples: int = DEFAULT_IK_SAMPLES  # n_r: samples per pose of a 7R arm's free parameter (q7, arm angle)
    home: np.ndarray | None = None  # (n_joints,) rad: where motions start and end (None: the robot's zero)
    velocity_limits: np.ndarray | None = None  # (n_joints,) rad/s, replacing the URDF's <limit velocity>
    acceleration_limits: np.ndarray | None = None  # (n_joints,) rad/s², replacing the documented default

    @property
    def _label(self) -> str:
        return _file_label(self.file)

    def with_overrides(
        self,
        *,
        table_point: str | Iterable[float] | np.ndarray | None = None,
        resolution: str | tuple[int, int] | None = None,
        strict_mesh: bool | None = None,
        body: str | None = None,
        package_paths: Iterable[str | Path] | None = None,
        arm_collision: bool | None = None,
    ) -> Task:
        """This task with the CLI's ``--table-point X,Y,Z`` (m), ``--resolution NT,NP``, ``--strict-mesh``,
        ``--body one|largest``, ``--package-path DIR`` (added before the file's) and ``--no-arm-collision``
        applied, re-validated (None: the file's value stays)."""
        task = self
        if package_paths is not None:
            extra = _package_paths(list(package_paths), Path.cwd(), self._label, "--package-path")
            task = replace(task, package_paths=(*extra, *(p for p in task.package_paths if p not in extra)))
        if arm_collision is not None:
            task = replace(task, arm_collision=_flag(arm_collision, self._label, "arm_collision"))
        if strict_mesh is not None:
            task = replace(task, strict_mesh=_flag(strict_mesh, self._label, "strict_mesh (--strict-mesh)"))
        if body is not None:
            task = replace(task, body=_body(body, self._label, "body (--body)"))
        if table_point is not None:
            if isinstance(table_point, str):
                point = parse_table_point(table_point)
            else:
                point = _vector(list(table_point), 3, self._label, "--table-point", "give X,Y,Z in metres")
            old = self.table
            center = point[:2].copy() if old.center_follows_point else old.center
            table = _checked_table(
                point, old.size, center, old.center_follows_point, self._label, "table.point (--table-point)"
            )
            task = replace(task, table=table)
        if resolution is not None:
            if isinstance(resolution, str):
                n_theta, n_phi = parse_resolution(resolution)
            else:
                pair = tuple(resolution)
                if len(pair) != 2:
                    raise RegraspInputError(
                        f"--resolution: expected two integers NTHETA,NPHI, got {resolution!r}",
                        file=self._label,
                        fix="e.g. --resolution 72,72",
                    )
                n_theta = _checked_resolution(pair[0], self._label, "resolution.theta (--resolution)")
                n_phi = _checked_resolution(pair[1], self._label, "resolution.phi (--resolution)")
            task = replace(task, n_theta=n_theta, n_phi=n_phi)
        return task

    def check_classes(self, n_grasp: int) -> None:
        """Refuse start/goal grasp classes outside 0..n_grasp−1 (known only once the grasps are computed)."""
        for name, cls in (
            ("start.grasp.class", self.start.grasp_class),
            ("goal.grasp.class", self.goal.grasp_class),
        ):
            if cls is None or 0 <= cls < n_grasp:
                continue
            listing = f"`regrasp inspect {self.file if self.file is not None else 'TASK'}` lists them"
            if n_grasp == 0:
                raise RegraspInputError(
                    f"{name}: class {cls} does not exist: the gripper fits no grasp class on this object",
                    file=self._label,
                    fix="use a gripper whose opening fits the part, or a pick/place situation",
                )
            raise RegraspInputError(
                f"{name}: class {cls} does not exist: there are {n_grasp} grasp classes (0..{n_grasp - 1})",
                file=self._label,
                fix=f"choose a class in 0..{n_grasp - 1}; {listing}",
            )

    def to_dict(self) -> dict[str, Any]:
        """The task as a task-file mapping (absolute paths, 4x4 poses); ``task_from_dict`` reads it back."""
        out: dict[str, Any] = {
            "object": self.object_source,
            "object_scale": float(self.object_scale),
            **({"object_units": self.object_units} if self.object_units is not None else {}),
            "strict_mesh": bool(self.strict_mesh),
            "body": self.body,
            "robot": self.robot_source,
            **({"package_path": list(self.package_paths)} if self.package_paths else {}),
            **({"arm_collision": False} if not self.arm_collision else {}),
            **({"ik_samples": int(self.ik_samples)} if self.ik_samples != DEFAULT_IK_SAMPLES else {}),
            **({"home": _floats(self.home)} if self.home is not None else {}),
            **({"limits": _limits_dict(self)} if _limits_dict(self) else {}),
            "gripper": self.gripper_source,
            "robot_base": _matrix(self.T_world_root),
            "table": {
                "point": _floats(self.table.point),
                "size": _floats(self.table.size),
                "center": _floats(self.table.center),
            },
            "resolution": {"theta": int(self.n_theta), "phi": int(self.n_phi)},
        }
        if self.start.pick is not None:
            out["start"] = {"pick": _situation_dict(self.start.pick)}
        else:
            assert self.start.grasp_class is not None and self.start.theta is not None
            out["start"] = {
                "grasp": {"class": int(self.start.grasp_class), "theta_deg": math.degrees(self.start.theta)}
            }
        if self.goal.place is not None:
            out["goal"] = {"place": _situation_dict(self.goal.place)}
        else:
            assert self.goal.grasp_class is not None and self.goal.theta_range is not None
            lo, hi = self.goal.theta_range
            theta_deg: float | list[float] = (
                math.degrees(lo) if lo == hi else [math.degrees(lo), math.degrees(hi)]
            )
            out["goal"] = {"grasp": {"class": int(self.goal.grasp_class), "theta_deg": theta_deg}}
        return out

    def resolved(self) -> dict[str, Any]:
        """The JSON-ready ``task`` object of plans, maps and inspect (angles in degrees, *_deg names).

        ``object_file`` is the mesh's absolute path, or ``builtin:<name>`` until the CLI writes the STL;
        ``object_scale`` is the factor in use (``object_units``, when the file gave it, is echoed too),
        and ``strict_mesh`` and ``body`` are echoed so that the same mesh reads back the same way.
        """
        d = self.to_dict()
        return {
            "object_file": d.pop("object"),
            "object_scale": d.pop("object_scale"),
            "robot_file": _robot_file(self.robot_source),
            "gripper_file": _gripper_file(self.gripper_source),
            **{k: v for k, v in d.items() if k not in ("robot", "gripper")},
        }


def load_task(
    path: str | Path,
    *,
    table_point: str | Iterable[float] | np.ndarray | None = None,
    resolution: str | tuple[int, int] | None = None,
    strict_mesh: bool | None = None,
    body: str | None = None,
    package_paths: Iterable[str | Path] | None = None,
    arm_collision: bool | None = None,
) -> Task:
    """Read and validate a task file (yaml, or json by extension or content), then apply CLI overrides.

    ``strict_mesh``, ``body``, ``arm_collision`` (``--strict-mesh``, ``--body``, ``--no-arm-collision``)
    replace the file's values when not None; ``package_paths`` (``--package-path``) come before the file's.
    """
    file = Path(path).absolute()
    label = str(file)
    try:
        size = file.stat().st_size if file.is_file() else None
    except OSError as error:  # a name too long for the file system, a folder we may not enter
        raise RegraspInputError(
            f"cannot read the task file ({(error.strerror or str(error)).lower()})",
            file=label,
            fix="check the path",
        ) from None
    if size is None:
        raise RegraspInputError(
            "task file not found" if not file.exists() else "task path is not a file",
            file=label,
            fix="check the path",
        )
    if size > MAX_TASK_FILE_BYTES:
        raise RegraspInputError(
            f"{size} bytes is far too large for a task file (limit {MAX_TASK_FILE_BYTES})",
            file=label,
            fix="give the task yaml, not a mesh or log file",
        )
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise RegraspInputError(
            f"cannot read the file as UTF-8 text ({error})", file=label, fix="save it as UTF-8 yaml"
        ) from None
    data = _parse(text, file.suffix.lower() == ".json", label)
    _check_size(data, label)
    task = task_from_dict(data, file=file.resolve(), base_dir=file.resolve().parent)
    return task.with_overrides(
        table_point=table_point,
        resolution=resolution,
        strict_mesh=strict_mesh,
        body=body,
        package_paths=package_paths,
        arm_collision=arm_collision,
    )


def task_from_dict(data: Any, *, file: Path | None = None, base_dir: Path | None = None) -> Task:
    """Validate a task-file mapping; relative paths are taken from ``base_dir`` (default: the file's folder)."""
    label = _file_label(file)
    if base_dir is None:
        base_dir = file.parent if file is not None else Path.cwd()
    if not isinstance(data, Mapping):
        raise RegraspInputError(
            f"(top level): a task must be a mapping of keys (object, table, start, goal, ...), got {_kind(data)}",
            file=label,
            fix="start the file with `object: builtin:l_bracket` and the other keys; see scripts/tasks/",
        )
    _check_keys(
        data,
        (
            "object",
            "object_scale",
            "object_units",
            "strict_mesh",
            "body",
            "robot",
            "package_path",
            "arm_collision",
            "ik_samples",
            "home",
            "limits",
            "gripper",
            "robot_base",
            "table",
            "resolution",
            "start",
            "goal",
        ),
        ("object", "table", "start", "goal"),
        label,
        "",
    )
    object_source = _object_source(data["object"], base_dir, label)
    units, scale = _object_scale(data.get("object_units"), data.get("object_scale"), label)
    robot_source = _file_source(
        data.get("robot", DEFAULT_ROBOT), "robot", ROBOTS_DIR, ".urdf", base_dir, label, "URDF"
    )
    gripper_source = _file_source(
        data.get("gripper", DEFAULT_GRIPPER),
        "gripper",
        GRIPPERS_DIR,
        ".yaml",
        base_dir,
        label,
        "gripper yaml",
    )
    T_world_root = (
        _pose(data["robot_base"], file=label, field="robot_base")
        if data.get("robot_base") is not None
        else np.eye(4)
    )
    table = _table(data["table"], label)
    n_theta, n_phi = _resolution(data.get("resolution"), label)
    return Task(
        file=file,
        object_source=object_source,
        object_scale=scale,
        robot_source=robot_source,
        gripper_source=gripper_source,
        T_world_root=T_world_root,
        table=table,
        n_theta=n_theta,
        n_phi=n_phi,
        start=_start(data["start"], label),
        goal=_goal(data["goal"], label),
        object_units=units,
        strict_mesh=_flag(data.get("strict_mesh", False), label, "strict_mesh"),
        body=_body(data.get("body", "one"), label, "body"),
        package_paths=tuple(_package_paths(data.get("package_path", []), base_dir, label, "package_path")),
        arm_collision=_flag(data.get("arm_collision", True), label, "arm_collision"),
        ik_samples=_ik_samples(data.get("ik_samples", DEFAULT_IK_SAMPLES), label),
        home=_joint_values(data.get("home"), label, "home", "rad", positive=False),
        **_limits(data.get("limits"), label),
    )


def _joint_values(value: Any, label: str, field_name: str, unit: str, *, positive: bool) -> np.ndarray | None:
    """A per-joint list of finite numbers (``unit``), each > 0 when ``positive``; None when absent."""
    if value is None:
        return None
    fix = f"write {field_name}: [one number per joint of the arm, in {unit}]"
    if not isinstance(value, list) or not value:
        raise RegraspInputError(
            f"{field_name}: expected a list of numbers, got {_kind(value)}", file=label, fix=fix
        )
    out = np.array([_number(v, label, f"{field_name}[{k}]") for k, v in enumerate(value)], dtype=np.float64)
    if positive and np.any(out <= 0):
        raise RegraspInputError(
            f"{field_name}: every limit must be > 0, got {_brief(value)}", file=label, fix=fix
        )
    return out


def _limits(value: Any, label: str) -> dict[str, np.ndarray | None]:
    """The task's ``limits: {velocity: [..] rad/s, acceleration: [..] rad/s²}`` (either may be left out)."""
    if value is None:
        return {}
    data = _mapping(value, label, "limits", "write limits: {velocity: [..], acceleration: [..]}")
    _check_keys(data, ("velocity", "acceleration"), (), label, "limits")
    return {
        "velocity_limits": _joint_values(
            data.get("velocity"), label, "limits.velocity", "rad/s", positive=True
        ),
        "acceleration_limits": _joint_values(
            data.get("acceleration"), label, "limits.acceleration", "rad/s²", positive=True
        ),
    }


def _limits_dict(task: Task) -> dict[str, list[float]]:
    """The task's ``limits`` mapping as written in a task file (empty when it gives none)."""
    out = {}
    if task.velocity_limits is not None:
        out["velocity"] = _floats(task.velocity_limits)
    if task.acceleration_limits is not None:
        out["acceleration"] = _floats(task.acceleration_limits)
    return out


def task_from_resolved(data: Any, *, file: Path | None = None) -> Task:
    """Rebuild a task from a plan's or map's resolved ``task`` object (the inverse of ``Task.resolved``)."""
    label = _file_label(file)
    if not isinstance(data, Mapping):
        raise RegraspInputError(f"task: expected a mapping, got {_kind(data)}", file=label)
    renamed = {"object_file": "object", "robot_file": "robot", "gripper_file": "gripper"}
    # object_sha256 is the CLI's addition to the resolved task; the mesh is checked against it elsewhere.
    d = {renamed.get(str(k), str(k)): v for k, v in data.items() if k != "object_sha256"}
    for key in ("robot", "gripper"):
        if isinstance(d.get(key), str) and Path(d[key]).is_absolute():
            d[key] = _builtin_if_shipped(Path(d[key]), key)
    return task_from_dict(d, file=file, base_dir=file.parent if file is not None else None)


def _package_paths(value: Any, base_dir: Path, label: str | None, field: str) -> list[str]:
    """Folders for ``package://`` meshes: one path or a list, relative to ``base_dir``; each must exist."""
    items = [value] if isinstance(value, str | Path) else value
    if not isinstance(items, list) or not all(isinstance(v, str | Path) for v in items):
        raise RegraspInputError(
            f"{field}: expected a folder or a list of folders, got {_kind(value)}",
            file=label,
            fix="e.g. package_path: [../ros_ws/src]",
        )
    out = []
    for v in items:
        d = Path(v).expanduser()
        d = (d if d.is_absolute() else base_dir / d).resolve()
        if not d.is_dir():
            raise RegraspInputError(
                f"{field}: {str(v)!r} is not a folder ({d})",
                file=label,
                fix="name the folder that holds the URDF's packages (the one with NAME/ for package://NAME/...)",
            )
        out.append(str(d))
    return out


def parse_table_point(text: str) -> np.ndarray:
    """The CLI's ``--table-point X,Y,Z`` (m) as a (3,) array."""
    fix = "write three numbers in metres separated by commas, e.g. --table-point 0.55,0,0.35"
    parts = str(text).split(",")
    try:
        point = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise RegraspInputError(f"--table-point: {text!r} is not three numbers X,Y,Z", fix=fix) from None
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise RegraspInputError(f"--table-point: {text!r} is not three finite numbers X,Y,Z", fix=fix)
    return point


def parse_resolution(text: str) -> tuple[int, int]:
    """The CLI's ``--resolution NTHETA,NPHI`` as two checked integers."""
    fix = f"write two integers in [{MIN_RESOLUTION}, {MAX_RESOLUTION}], e.g. --resolution 72,72"
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 2 or not all(re.fullmatch(r"[+-]?\d+", p) for p in parts):
        raise RegraspInputError(f"--resolution: {text!r} is not two integers NTHETA,NPHI", fix=fix)
    return (
        _checked_resolution(int(parts[0]), None, "--resolution (theta)"),
        _checked_resolution(int(parts[1]), None, "--resolution (phi)"),
    )


# ---------------------------------------------------------------------------------------------- parsing


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (PyYAML would silently keep the last one)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            continue  # unhashable keys are refused by SafeLoader itself below
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _parse(text: str, is_json: bool, label: str) -> Any:
    if is_json or text.lstrip().startswith(("{", "[")):
        try:
            return json.loads(text)
        except json.JSONDecodeError as error:
            if is_json:
                raise RegraspInputError(
                    f"not valid JSON: {error.msg} at line {error.lineno}, column {error.colno}",
                    file=label,
                    fix="fix the JSON syntax there (or write the task as yaml)",
                ) from None
            # yaml's flow style also starts with "{": let the yaml parser have it.
        except (ValueError, RecursionError) as error:  # an integer of thousands of digits; deep nesting
            if is_json:
                raise RegraspInputError(
                    f"not valid JSON: {_unreadable(error)}", file=label, fix="write plain numbers and lists"
                ) from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass: no arbitrary objects
    except (ValueError, TypeError, AttributeError, OverflowError, RecursionError) as error:
        # PyYAML's constructors fail this way on values it cannot build (2001-13-45, !!float 1x, an
        # integer of thousands of digits, !!timestamp x), and its composer on deep nesting
        raise RegraspInputError(
            f"not valid YAML: {_unreadable(error)}",
            file=label,
            fix="write plain numbers, strings, lists and mappings (no tags)",
        ) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = getattr(error, "problem", None) or str(error).splitlines()[0]
        fix = (
            "keep only one of the two (yaml would silently use the last)"
            if "duplicate key" in str(what)
            else "fix the YAML syntax there (indent nested keys by two spaces, `key: value`)"
        )
        raise RegraspInputError(f"not valid YAML: {what}{where}", file=label, fix=fix) from None


def parse_document(text: str, label: str, *, is_json: bool = False) -> Any:
    """The data of a yaml (or json) document, read as task files are read.

    Duplicate keys are refused and YAML aliases bounded (``MAX_TASK_VALUES``); every failure is one
    `RegraspInputError` naming ``label``. Other files in the task-file style (catalogues) use it.
    """
    data = _parse(text, is_json, label)
    _check_size(data, label)
    return data


def _check_size(data: Any, label: str) -> None:
    """Refuse a parsed file of more than ``MAX_TASK_VALUES`` values or ``MAX_TASK_DEPTH`` levels.

    YAML aliases let a file of a few hundred bytes stand for 10⁹ values (``&a [..]``, ``[*a, *a, ..]``,
    nested); the walk counts every value as often as it is referenced and stops at the limit.
    """
    stack: list[tuple[Any, int]] = [(data, 0)]
    count = 0
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > MAX_TASK_VALUES or depth > MAX_TASK_DEPTH:
            what = (
                f"more than {MAX_TASK_VALUES} values"
                if count > MAX_TASK_VALUES
                else "lists nested too deeply"
            )
            raise RegraspInputError(
                f"the file stands for {what} (a task holds a few hundred)",
                file=label,
                fix="write the task without YAML aliases (&name / *name) repeating large lists",
            )
        if isinstance(node, Mapping):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, (list, tuple)):
            stack.extend((v, depth + 1) for v in node)


def _unreadable(error: BaseException) -> str:
    """What a parser could not build, in one line."""
    if isinstance(error, RecursionError):
        return "lists or mappings nested far too deeply"
    if not isinstance(error, ValueError):  # PyYAML's own failure on a tag it cannot apply
        return "a tagged value (such as !!timestamp) that cannot be built"
    text = " ".join(str(error).split())
    return f"a value cannot be read ({text if len(text) <= 120 else text[:117] + '...'})"


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxset = 3, 6, 6, 4, 4
_REPR.maxstring, _REPR.maxlong, _REPR.maxother = 80, 40, 80


def _brief(value: Any) -> str:
    """``repr(value)`` for a message, cut short (a few items, a few digits: bounded work for any value)."""
    return _REPR.repr(value)


# ------------------------------------------------------------------------------------------- validation


def _file_label(file: Path | None) -> str:
    return str(file) if file is not None else "<task>"


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    return (
        f"{type(value).__name__} {_brief(value)}"
        if not isinstance(value, (Mapping, list))
        else type(value).__name__
    )


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _check_keys(
    data: Mapping, allowed: Iterable[str], required: Iterable[str], label: str, prefix: str
) -> None:
    allowed = tuple(allowed)
    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            hint = f"did you mean {_join(prefix, close[0])!r}?" if close else None
            raise RegraspInputError(
                f"{_join(prefix, str(key))}: unknown key",
                file=label,
                fix=" ".join(filter(None, [hint, f"allowed here: {', '.join(allowed)}"])),
            )
    for key in required:
        if data.get(key) is None:
            raise RegraspInputError(
                f"{_join(prefix, key)}: required key missing", file=label, fix=f"add `{key}:`"
            )


def _mapping(value: Any, label: str, field_name: str, fix: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise RegraspInputError(f"{field_name}: expected a mapping, got {_kind(value)}", file=label, fix=fix)
    return value


def _number(value: Any, label: str, field_name: str) -> float:
    # bool is an int in Python, and yaml reads `yes` as True: neither is a number a user meant.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RegraspInputError(
            f"{field_name}: expected a number, got {_kind(value)}",
            file=label,
            fix="write a plain number (no quotes, no units)",
        )
    try:
        x = float(value)
    except OverflowError:  # an integer beyond float range, 10**400
        x = math.inf if value > 0 else -math.inf
    if not math.isfinite(x):
        raise RegraspInputError(
            f"{field_name}: must be finite, got {_brief(value)}", file=label, fix="write a finite number"
        )
    return x


def _vector(value: Any, n: int, label: str, field_name: str, fix: str) -> np.ndarray:
    if isinstance(value, (str, bytes)) or (
        isinstance(value, (list, tuple)) and any(isinstance(v, (bool, str)) for v in value)
    ):
        raise RegraspInputError(
            f"{field_name}: expected {n} numbers, got {_brief(value)}", file=label, fix=fix
        )
    try:
        return finite_vector(value, n, file=label, field=field_name)
    except RegraspInputError as error:
        raise RegraspInputError(error.problem, file=label, fix=fix) from None


def _pose(spec: Any, *, file: str, field: str) -> np.ndarray:
    try:
        return pose_from_spec(spec, file=file, field=field)
    except RegraspInputError as error:
        if error.fix:
            raise
        raise RegraspInputError(
            error.problem,
            file=file,
            fix="write {xyz: [x, y, z], rpy_deg: [roll, pitch, yaw]} or a 4x4 matrix",
        ) from None


def _builtin_name(text: str, kind: str, names: list[str], label: str, field_name: str) -> str:
    name = text.removeprefix("builtin:").strip()
    if _BUILTIN_NAME.fullmatch(name) and name in names:
        return f"builtin:{name}"
    hint = _did_you_mean(name, names, "builtin:")
    raise RegraspInputError(
        f"{field_name}: unknown built-in {kind} {_brief(text)}",
        file=label,
        fix=f"{hint}use one of {', '.join('builtin:' + n for n in names)}, or a file path",
    )


def _did_you_mean(text: str, names: list[str], prefix: str = "") -> str:
    """ "did you mean PREFIX+NAME? " for the closest of ``names``, or "" when none is close."""
    close = difflib.get_close_matches(text, names, n=1, cutoff=0.5)
    return f"did you mean {prefix}{close[0]}? " if close else ""


def _resolve_path(text: str, base_dir: Path) -> Path:
    # No expanduser / expandvars: a task file's paths mean exactly what they say.
    path = Path(text)
    return (path if path.is_absolute() else base_dir / path).resolve()


def _object_source(value: Any, base_dir: Path, label: str) -> str:
    from regrasp_jax.geometry.parts import BUILTIN_PARTS

    fix = "write builtin:<name> or a mesh path (stl, obj, ply, off) relative to the task file"
    if not isinstance(value, str) or not value.strip():
        raise RegraspInputError(f"object: expected a string, got {_kind(value)}", file=label, fix=fix)
    if value.startswith("builtin:"):
        return _builtin_name(value, "part", sorted(BUILTIN_PARTS), label, "object")
    path = _existing_file(value, base_dir, "object", "mesh", label)
    if path.suffix.lower().lstrip(".") not in MESH_FORMATS:
        raise RegraspInputError(
            f"object: unknown mesh format {path.suffix or '(no extension)'!r} of {str(path)!r}",
            file=label,
            fix=f"export the part as one of: {', '.join(MESH_FORMATS)}",
        )
    return str(path)


def _existing_file(value: str, base_dir: Path, key: str, what: str, label: str) -> Path:
    """The file a task key names (relative to the task file's folder), or the error naming it."""
    try:
        path = _resolve_path(value, base_dir)
        is_file = path.is_file()
    except (OSError, ValueError) as error:  # a NUL in the path, a name too long for the file system
        reason = error.strerror if isinstance(error, OSError) and error.strerror else str(error)
        raise RegraspInputError(
            f"{key}: {_brief(value)} is not a usable path ({reason.lower()})",
            file=label,
            fix="check the path (relative paths are taken from the task file's folder)",
        ) from None
    if not is_file:
        raise RegraspInputError(
            f"{key}: {what} file {str(path)!r} {'is not a file' if path.exists() else 'not found'}",
            file=label,
            fix="check the path (relative paths are taken from the task file's folder)",
        )
    return path


def _file_source(
    value: Any, key: str, folder: Path, suffix: str, base_dir: Path, label: str, what: str
) -> str:
    fix = f"write builtin:<name> or a {what} path relative to the task file"
    if not isinstance(value, str) or not value.strip():
        raise RegraspInputError(f"{key}: expected a string, got {_kind(value)}", file=label, fix=fix)
    if value.startswith("builtin:"):
        names = (
            sorted(BUILTIN_ROBOTS) if key == "robot" else sorted(p.stem for p in folder.glob(f"*{suffix}"))
        )
        return _builtin_name(value, key, names, label, key)
    path = _existing_file(value, base_dir, key, what, label)
    return str(path)


def _object_scale(units: Any, scale_value: Any, label: str) -> tuple[str | None, float]:
    """``object_units`` (None when absent) and the scale in use; both given, they must agree."""
    scale = None if scale_value is None else _number(scale_value, label, "object_scale")
    if scale is not None and not scale > 0:
        raise RegraspInputError(
            f"object_scale: must be > 0, got {scale}",
            file=label,
            fix="1.0 for a mesh in metres, 0.001 for one in millimetres (or object_units: mm)",
        )
    if units is None:
        return None, 1.0 if scale is None else scale
    names = list(OBJECT_UNITS)
    if not isinstance(units, str) or units not in OBJECT_UNITS:
        hint = _did_you_mean(units.strip().lower() if isinstance(units, str) else "", names)
        raise RegraspInputError(
            f"object_units: unknown unit {_kind(units)}",
            file=label,
            fix=f"{hint}write one of {', '.join(names)} (the unit the mesh file is drawn in)",
        )
    factor = OBJECT_UNITS[units]
    if scale is not None and not math.isclose(scale, factor, rel_tol=_UNIT_SCALE_REL):
        raise RegraspInputError(
            f"object_scale: {scale:g} contradicts object_units: {units} (which means object_scale: {factor:g})",
            file=label,
            fix="give only one of object_units and object_scale",
        )
    return units, factor


def _flag(value: Any, label: str | None, field_name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise RegraspInputError(
            f"{field_name}: expected true or false, got {_kind(value)}",
            file=label,
            fix=f"write {field_name.split(' ')[0]}: true (or false)",
        )
    return bool(value)


def _body(value: Any, label: str | None, field_name: str) -> str:
    if not isinstance(value, str) or value not in BODY_CHOICES:
        raise RegraspInputError(
            f"{field_name}: expected one of {', '.join(BODY_CHOICES)}, got {_kind(value)}",
            file=label,
            fix="one: a mesh file of several separate bodies is refused; largest: the largest body is kept",
        )
    return value


def _robot_file(source: str) -> str:
    path = builtin_robot(source.removeprefix("builtin:")) if source.startswith("builtin:") else None
    return str(path) if path is not None else source


def _gripper_file(source: str) -> str:
    if source.startswith("builtin:"):
        return str((GRIPPERS_DIR / f"{source.removeprefix('builtin:')}.yaml").resolve())
    return source


def _builtin_if_shipped(path: Path, key: str) -> str:
    if key == "robot":
        shipped = {builtin_robot(name): name for name in BUILTIN_ROBOTS}
        name = shipped.get(path.resolve())
        return f"builtin:{name}" if name is not None else str(path)
    return f"builtin:{path.stem}" if path.resolve().parent == GRIPPERS_DIR.resolve() else str(path)


def _table(value: Any, label: str) -> Table:
    data = _mapping(value, label, "table", "write table: {point: [x, y, z]} (m)")
    _check_keys(data, ("point", "size", "center"), ("point",), label, "table")
    point = _vector(data["point"], 3, label, "table.point", "write table.point: [x, y, z] in metres")
    size = _vector(
        data.get("size", DEFAULT_TABLE_SIZE), 2, label, "table.size", "write table.size: [sx, sy] in metres"
    )
    follows = data.get("center") is None
    center = (
        point[:2].copy()
        if follows
        else _vector(data["center"], 2, label, "table.center", "write table.center: [x, y] in metres")
    )
    return _checked_table(point, size, center, follows, label, "table.point")


def _checked_table(
    point: np.ndarray, size: np.ndarray, center: np.ndarray, follows: bool, label: str, point_field: str
) -> Table:
    if not np.all(size > 0):
        raise RegraspInputError(
            f"table.size: both edge lengths must be > 0, got {_floats(size)}",
            file=label,
            fix="write table.size: [sx, sy] in metres, e.g. [0.6, 0.6]",
        )
    if not point[2] > 0:
        raise RegraspInputError(
            f"{point_field}: H's height z = {point[2]:g} m puts the table top at or below the floor (z = 0)",
            file=label,
            fix="give z > 0, the table top's height in metres",
        )
    lo, hi = center - size / 2, center + size / 2
    if np.any(point[:2] < lo) or np.any(point[:2] > hi):
        raise RegraspInputError(
            f"{point_field}: H = ({point[0]:g}, {point[1]:g}) lies off the table, whose top spans "
            f"x in [{lo[0]:g}, {hi[0]:g}], y in [{lo[1]:g}, {hi[1]:g}] (table.center ± table.size/2)",
            file=label,
            fix="move H onto the table, change table.center or table.size, or drop table.center to centre it at H",
        )
    return Table(point=point, size=size, center=center, center_follows_point=follows)


def _resolution(value: Any, label: str) -> tuple[int, int]:
    if value is None:
        return DEFAULT_RESOLUTION
    data = _mapping(value, label, "resolution", "write resolution: {theta: 72, phi: 72}")
    _check_keys(data, ("theta", "phi"), ("theta", "phi"), label, "resolution")
    return (
        _checked_resolution(data["theta"], label, "resolution.theta"),
        _checked_resolution(data["phi"], label, "resolution.phi"),
    )


def _ik_samples(value: Any, label: str | None) -> int:
    """The task's ``ik_samples``: an integer in 1..`MAX_IK_SAMPLES`."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or not 1 <= int(value) <= MAX_IK_SAMPLES
    ):
        raise RegraspInputError(
            f"ik_samples: {_brief(value) if isinstance(value, (int, np.integer)) else _kind(value)} is not an "
            f"integer in 1..{MAX_IK_SAMPLES} (a 7-joint arm's samples per pose of q7 or the arm angle: 8 IK candidates each, and "
            "the map's int8 branch array holds a candidate's index)",
            file=label,
            fix=f"give ik_samples between 1 and {MAX_IK_SAMPLES} (default {DEFAULT_IK_SAMPLES})",
        )
    return int(value)


def _checked_resolution(value: Any, label: str | None, field_name: str) -> int:
    fix = f"use an integer in [{MIN_RESOLUTION}, {MAX_RESOLUTION}]; 72 (5°) for a first look, 360 (1°) for a plan"
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise RegraspInputError(
            f"{field_name}: grid sizes are whole numbers of samples, got {_kind(value)}", file=label, fix=fix
        )
    n = int(value)
    if n < MIN_RESOLUTION:
        raise RegraspInputError(
            f"{field_name}: {_brief(n)} samples per turn is too coarse (at least {MIN_RESOLUTION}; "
            "coarser grids miss whole feasible intervals)",
            file=label,
            fix=fix,
        )
    if n > MAX_RESOLUTION:
        cells = float(min(n, 10**150)) ** 2  # (no OverflowError for n = 10**400)
        raise RegraspInputError(
            f"{field_name}: {_brief(n)} samples per turn is too many: the map stores n_grasp·n_place·n_theta·n_phi "
            f"cells (≥ 2 bytes each), about {cells:.1e} per grasp-placement pair, far beyond memory",
            file=label,
            fix=fix,
        )
    return n


def _class_index(value: Any, label: str, field_name: str) -> int:
    fix = f"write the grasp class's index, an integer ≥ 0; `regrasp inspect {label}` lists the classes"
    if isinstance(value, bool) or not isinstance(value, int):
        raise RegraspInputError(f"{field_name}: expected an integer, got {_kind(value)}", file=label, fix=fix)
    if value < 0:
        raise RegraspInputError(f"{field_name}: class indices start at 0, got {value}", file=label, fix=fix)
    return value


def _one_of(data: Mapping, keys: tuple[str, str], label: str, field_name: str, meaning: str) -> str:
    present = [k for k in keys if data.get(k) is not None]
    a, b = keys
    if len(present) == 2:
        raise RegraspInputError(
            f"{field_name}: give either {a} or {b}, not both ({meaning})",
            file=label,
            fix=f"delete {field_name}.{a} or {field_name}.{b}",
        )
    if not present:
        raise RegraspInputError(
            f"{field_name}: needs {a} or {b} ({meaning})",
            file=label,
            fix=f"add {field_name}.{a}: {{class: 0, theta_deg: ...}} or {field_name}.{b}: {{T_world_object: ...}}",
        )
    return present[0]


def _start(value: Any, label: str) -> Start:
    data = _mapping(
        value, label, "start", "write start: {grasp: {class: 0, theta_deg: 0}} or start: {pick: ...}"
    )
    _check_keys(data, ("grasp", "pick"), (), label, "start")
    which = _one_of(data, ("grasp", "pick"), label, "start", "the held grasp, or the situation picked from")
    if which == "pick":
        return Start(pick=_situation(data["pick"], label, "start.pick"))
    grasp = _mapping(data["grasp"], label, "start.grasp", "write start.grasp: {class: 0, theta_deg: 40}")
    _check_keys(grasp, ("class", "theta_deg"), ("class", "theta_deg"), label, "start.grasp")
    cls = _class_index(grasp["class"], label, "start.grasp.class")
    theta = math.radians(_number(grasp["theta_deg"], label, "start.grasp.theta_deg"))
    return Start(grasp_class=cls, theta=theta)


def _goal(value: Any, label: str) -> Goal:
    data = _mapping(
        value, label, "goal", "write goal: {grasp: {class: 0, theta_deg: [80, 100]}} or goal: {place: ...}"
    )
    _check_keys(data, ("grasp", "place"), (), label, "goal")
    which = _one_of(
        data, ("grasp", "place"), label, "goal", "a grasp class and angle range, or the destination"
    )
    if which == "place":
        return Goal(place=_situation(data["place"], label, "goal.place"))
    grasp = _mapping(data["grasp"], label, "goal.grasp", "write goal.grasp: {class: 0, theta_deg: [80, 100]}")
    _check_keys(grasp, ("class", "theta_deg"), ("class",), label, "goal.grasp")
    cls = _class_index(grasp["class"], label, "goal.grasp.class")
    return Goal(grasp_class=cls, theta_range=_theta_range(grasp.get("theta_deg"), label))


def _theta_range(value: Any, label: str) -> tuple[float, float]:
    field_name = "goal.grasp.theta_deg"
    if value is None:
        return (0.0, _TWO_PI)
    if not isinstance(value, (list, tuple)):
        x = math.radians(_number(value, label, field_name))
        return (x, x)
    if len(value) != 2:
        raise RegraspInputError(
            f"{field_name}: a range is two angles [lo, hi], got {_brief(value)}",
            file=label,
            fix="write theta_deg: [lo, hi] (degrees), or one number for an exact angle",
        )
    lo = _number(value[0], label, f"{field_name}[0]")
    hi = _number(value[1], label, f"{field_name}[1]")
    width = hi - lo
    if not width > 0:
        raise RegraspInputError(
            f"{field_name}: [{lo:g}, {hi:g}] is empty or reversed (ranges run counter-clockwise from lo to hi)",
            file=label,
            fix=_reversed_fix(lo, hi) if width < 0 else f"write theta_deg: {lo:g} for that exact angle",
        )
    if width > 360 + _RANGE_SLACK_DEG:
        raise RegraspInputError(
            f"{field_name}: [{lo:g}, {hi:g}] spans {width:g}°, more than a full turn",
            file=label,
            fix="write a range at most 360° wide (or leave theta_deg out for any angle)",
        )
    lo_rad = math.radians(lo)
    return (lo_rad, min(math.radians(hi), lo_rad + _TWO_PI))


def _reversed_fix(lo: float, hi: float) -> str:
    swapped = f"[{hi:g}, {lo:g}]" if lo - hi <= 360 else "[lo, hi] with lo < hi"
    wrapped = hi + 360 * math.ceil((lo - hi) / 360 + 1e-12)
    return f"write {swapped} or [{lo:g}, {wrapped:g}]" if wrapped - lo <= 360 else f"write {swapped}"


def _situation(value: Any, label: str, prefix: str) -> Situation:
    data = _mapping(
        value,
        label,
        prefix,
        f"write {prefix}: {{T_world_object: {{xyz: [..], rpy_deg: [..]}}, obstacles: [...]}}",
    )
    _check_keys(data, ("T_world_object", "obstacles"), ("T_world_object",), label, prefix)
    T = _pose(data["T_world_object"], file=label, field=f"{prefix}.T_world_object")
    raw = data.get("obstacles") or []
    if not isinstance(raw, list):
        raise RegraspInputError(
            f"{prefix}.obstacles: expected a list, got {_kind(raw)}",
            file=label,
            fix="write obstacles: [{box: {size: [..], xyz: [..], rpy_deg: [..]}}, ...]",
        )
    return Situation(T, tuple(_box(item, label, f"{prefix}.obstacles[{k}]") for k, item in enumerate(raw)))


def _box(value: Any, label: str, prefix: str) -> Box:
    fix = "write {box: {size: [sx, sy, sz], xyz: [x, y, z], rpy_deg: [r, p, y]}} (m, full edge lengths)"
    item = _mapping(value, label, prefix, fix)
    _check_keys(item, ("box",), ("box",), label, prefix)
    data = _mapping(item["box"], label, f"{prefix}.box", fix)
    _check_keys(data, ("size", "xyz", "rpy_deg", "T_world_box"), ("size",), label, f"{prefix}.box")
    size = _vector(data["size"], 3, label, f"{prefix}.box.size", fix)
    if not np.all(size > 0):
        raise RegraspInputError(
            f"{prefix}.box.size: edge lengths must be > 0, got {_floats(size)}", file=label, fix=fix
        )
    if data.get("T_world_box") is not None:
        if any(data.get(k) is not None for k in ("xyz", "rpy_deg")):
            raise RegraspInputError(
                f"{prefix}.box: give T_world_box or xyz/rpy_deg, not both", file=label, fix=fix
            )
        T = _pose(data["T_world_box"], file=label, field=f"{prefix}.box.T_world_box")
    else:
        if data.get("xyz") is None:
            raise RegraspInputError(
                f"{prefix}.box: needs xyz (its centre, m) or T_world_box", file=label, fix=fix
            )
        spec = {k: data[k] for k in ("xyz", "rpy_deg") if data.get(k) is not None}
        T = _pose(spec, file=label, field=f"{prefix}.box")
    return Box(size=size, T_world_box=T)


# ------------------------------------------------------------------------------------------- writing


def _floats(a: np.ndarray) -> list[float]:
    return [float(v) + 0.0 for v in np.asarray(a).reshape(-1)]  # + 0.0: no "-0.0" in files


def _matrix(T: np.ndarray) -> list[list[float]]:
    return [[float(v) + 0.0 for v in row] for row in np.asarray(T)]


def _situation_dict(s: Situation) -> dict[str, Any]:
    return {
        "T_world_object": _matrix(s.T_world_object),
        "obstacles": [
            {"box": {"size": _floats(b.size), "T_world_box": _matrix(b.T_world_box)}} for b in s.obstacles
        ],
    }
