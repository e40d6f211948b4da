"""Catalogue files: one cell (robot, gripper, table, resolution), the layouts to sweep and the parts.

The format is the "Catalogue sweeps" section of docs/cli.md. Every failure is one `RegraspInputError`
naming the catalogue file and the field (``parts[1].object``), as for task files: each part becomes a
task (`task.task_from_dict`) validated on the client, so a worker never meets a bad cell, a glob
that matches nothing or a bad layout; only the part's mesh itself is read on the worker (a bad mesh
is an error row there, not a failed sweep).
"""

from __future__ import annotations

import glob
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.layout.optimise import PARAMETER_NAMES
from regrasp_jax.task import MAX_TASK_FILE_BYTES, Task, parse_document, task_from_dict

#: Layout parameters: those of `regrasp layout` (`layout.optimise.PARAMETER_NAMES`; x, y, z: the
#: table point H, m; angles in rad), in the order the ``layout`` column writes them.
LAYOUT_NAMES = PARAMETER_NAMES
CELL_KEYS = ("robot", "gripper", "robot_base", "package_path", "arm_collision", "table", "resolution")
TOP_KEYS = (*CELL_KEYS, "layouts", "parts")
PART_KEYS = ("object", "object_scale", "object_units", "strict_mesh", "body")
# The sweep measures the part in the cell, not a plan: start and goal are only what a task must have.
_NOMINAL_ENDS = {"start": {"grasp": {"class": 0, "theta_deg": 0.0}}, "goal": {"grasp": {"class": 0}}}


@dataclass(frozen=True)
class CataloguePart:
    """One part of a catalogue: ``name`` (the row's ``part``: the mesh's absolute path) and its task.

    ``task`` carries the catalogue's cell at the catalogue's own table point; layouts are applied to it.
    """

    name: str
    task: Task


@dataclass(frozen=True)
class Catalogue:
    """A read catalogue: its file, the parts (in file order, globs sorted) and the layouts.

    ``layouts``: one dict per layout, {name: value} with names among ``LAYOUT_NAMES`` (m, rad).
    """

    file: Path
    parts: tuple[CataloguePart, ...]
    layouts: tuple[dict[str, float], ...]

    def layout_keys(self) -> list[str]:
        """The ``layout`` column's text of each layout, in order."""
        return [layout_key(v) for v in self.layouts]


def layout_key(values: Mapping[str, float]) -> str:
    """The ``layout`` column: the values as JSON text, names in ``LAYOUT_NAMES`` order."""
    return json.dumps({k: float(values[k]) for k in LAYOUT_NAMES if k in values})


def load_catalogue(path: str | Path) -> Catalogue:
    """Read and validate a catalogue file (yaml); relative part paths and globs are the file's folder's."""
    file = Path(path).absolute()
    label = str(file)
    if not file.is_file():
        raise RegraspInputError(
            "catalogue file not found" if not file.exists() else "catalogue path is not a file",
            file=label,
            fix="check the path",
        )
    if file.stat().st_size > MAX_TASK_FILE_BYTES:
        raise RegraspInputError(
            "far too large for a catalogue file", file=label, fix="give the catalogue yaml, not a mesh"
        )
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise RegraspInputError(
            f"cannot read the file as UTF-8 text ({error})", file=label, fix="save it as UTF-8 yaml"
        ) from None
    data = parse_document(text, label, is_json=file.suffix.lower() == ".json")
    return catalogue_from_dict(data, file=file.resolve())


def catalogue_from_dict(data: Any, *, file: Path) -> Catalogue:
    """Validate a catalogue mapping read from ``file`` (paths and globs are relative to its folder)."""
    label = str(file)
    if not isinstance(data, Mapping):
        raise RegraspInputError(
            f"(top level): a catalogue must be a mapping of keys ({', '.join(TOP_KEYS)}), got {_kind(data)}",
            file=label,
            fix="see scripts/catalogues/catalogue.yaml",
        )
    _check_keys(data, TOP_KEYS, ("table", "parts"), label, "")
    cell = {k: data[k] for k in CELL_KEYS if data.get(k) is not None}
    base_dir = file.parent
    entries = data["parts"]
    if not isinstance(entries, list) or not entries:
        raise RegraspInputError(
            f"parts: expected a non-empty list of parts, got {_kind(entries)}",
            file=label,
            fix='write parts: [{object: "parts/*.stl"}]',
        )
    parts: list[CataloguePart] = []
    seen: dict[str, str] = {}
    for n, entry in enumerate(entries):
        where = f"parts[{n}]"
        if isinstance(entry, str):  # a bare path or glob
            entry = {"object": entry}
        if not isinstance(entry, Mapping):
            raise RegraspInputError(
                f"{where}: expected a mapping (object, object_scale, ...), got {_kind(entry)}",
                file=label,
                fix='write {object: "parts/*.stl", object_scale: 0.001}',
            )
        _check_keys(entry, PART_KEYS, ("object",), label, where)
        for source in _sources(entry["object"], base_dir, label, f"{where}.object"):
            if source in seen:
                raise RegraspInputError(
                    f"{where}.object: {source} is listed twice (also by {seen[source]})",
                    file=label,
                    fix="list each part once: a row is one (part, layout)",
                )
            seen[source] = f"{where}.object"
            task_data = {**cell, **entry, "object": source, **_NOMINAL_ENDS}
            try:
                task = task_from_dict(task_data, file=file, base_dir=base_dir)
            except RegraspInputError as error:  # name the entry, not the task fields it became
                field = error.problem.split(":")[0].split(".")[0]
                problem = f"{where}.{error.problem}" if field in PART_KEYS else error.problem
                raise RegraspInputError(problem, file=label, fix=error.fix) from None
            parts.append(CataloguePart(source, task))
    layouts = _layouts(data.get("layouts"), parts[0].task, label)
    return Catalogue(file, tuple(parts), layouts)


def _sources(value: Any, base_dir: Path, label: str, field: str) -> list[str]:
    """The part files an ``object`` names: a built-in, a path, or a glob (sorted); absolute paths."""
    if not isinstance(value, str) or not value.strip():
        raise RegraspInputError(
            f"{field}: expected a path or glob, got {_kind(value)}", file=label, fix='e.g. "parts/*.stl"'
        )
    if value.startswith("builtin:"):
        return [value]
    pattern = Path(value).expanduser()
    pattern = pattern if pattern.is_absolute() else base_dir / pattern
    if glob.has_magic(str(pattern)):
        found = sorted(p for p in glob.glob(str(pattern), recursive=True) if Path(p).is_file())
        if not found:
            raise RegraspInputError(
                f"{field}: {value!r} matches no file (in {base_dir})",
                file=label,
                fix="check the pattern; paths are relative to the catalogue's folder",
            )
        return [str(Path(p).resolve()) for p in found]
    if not pattern.is_file():
        raise RegraspInputError(
            f"{field}: {value}: part file not found (looked for {pattern})",
            file=label,
            fix="check the path; paths are relative to the catalogue's folder",
        )
    return [str(pattern.resolve())]


def _layouts(value: Any, task: Task, label: str) -> tuple[dict[str, float], ...]:
    """The layouts (``layouts:``, else the table point itself), each checked on the cell's task."""
    H = [float(v) for v in task.table.point]
    if value is None:
        return ({"x": H[0], "y": H[1], "z": H[2]},)
    if not isinstance(value, list) or not value:
        raise RegraspInputError(
            f"layouts: expected a non-empty list of layouts, got {_kind(value)}",
            file=label,
            fix="write layouts: [{x: 0.55, y: 0.0, z: 0.35}] (or leave it out: the table point alone)",
        )
    out: list[dict[str, float]] = []
    keys: dict[str, int] = {}
    for n, entry in enumerate(value):
        where = f"layouts[{n}]"
        if not isinstance(entry, Mapping) or not entry:
            raise RegraspInputError(
                f"{where}: expected a mapping of layout parameters, got {_kind(entry)}",
                file=label,
                fix=f"give some of {', '.join(LAYOUT_NAMES)}, e.g. {{x: 0.55, y: 0.0}}",
            )
        _check_keys(entry, LAYOUT_NAMES, (), label, where)
        if {"yaw", "base_yaw"} <= set(entry):
            raise RegraspInputError(
                f"{where}: yaw and base_yaw are the same parameter", file=label, fix="give one of them"
            )
        values: dict[str, float] = {}
        for k in LAYOUT_NAMES:
            if k not in entry:
                continue
            v = entry[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise RegraspInputError(
                    f"{where}.{k}: expected a finite number, got {_kind(v)}",
                    file=label,
                    fix="write a plain number (metres; angles in radians)",
                )
            values[k] = float(v)
        point = [values.get(k, H[a]) for a, k in enumerate("xyz")]
        try:
            task.with_overrides(table_point=point)  # H must be a valid table point of the cell
        except RegraspInputError as error:
            raise RegraspInputError(f"{where}: {error.problem}", file=label, fix=error.fix) from None
        key = layout_key(values)
        if key in keys:
            raise RegraspInputError(
                f"{where}: the same layout as layouts[{keys[key]}]", file=label, fix="list each layout once"
            )
        keys[key] = n
        out.append(values)
    return tuple(out)


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


def _check_keys(
    data: Mapping, allowed: tuple[str, ...], required: tuple[str, ...], label: str, prefix: str
) -> None:
    import difflib

    def name(key: str) -> str:
        return f"{prefix}.{key}" if prefix else key

    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            hint = f"did you mean {name(close[0])!r}? " if close else ""
            raise RegraspInputError(
                f"{name(str(key))}: unknown key", file=label, fix=f"{hint}allowed here: {', '.join(allowed)}"
            )
    for key in required:
        if data.get(key) is None:
            raise RegraspInputError(f"{name(key)}: required key missing", file=label, fix=f"add `{key}:`")


__all__ = [
    "LAYOUT_NAMES",
    "Catalogue",
    "CataloguePart",
    "catalogue_from_dict",
    "layout_key",
    "load_catalogue",
]
