"""``Model``: everything static a task implies — part, classes, gripper, robot — built once per task."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from regrasp_jax.files import atomic_write_bytes, cache_dir
from regrasp_jax.geometry.grasps import GraspClasses, grasp_classes
from regrasp_jax.geometry.mesh import ObjectGeometry, load_object, mesh_stl_bytes
from regrasp_jax.geometry.parts import builtin_part
from regrasp_jax.geometry.placements import PlacementClasses, placement_classes
from regrasp_jax.gripper import Gripper, load_gripper
from regrasp_jax.kinematics.robot import Robot, load_robot
from regrasp_jax.task import Task


@dataclass(frozen=True)
class Model:
    """The static model of a task (MJX's Model): no table point, no angles."""

    task: Task
    geometry: ObjectGeometry
    gripper: Gripper
    grasps: GraspClasses
    placements: PlacementClasses
    robot: Robot | None
    object_file: Path  # the mesh on disk (a built-in part is written out as STL)

    def resolved_task(self) -> dict[str, Any]:
        """The task as resolved for JSON outputs, with the object file and its sha256."""
        d = self.task.resolved()
        d["object_file"] = str(self.object_file)
        d["object_sha256"] = self.geometry.sha256
        return d


# Built-in part STLs that load_model named in an output folder but has not written yet (path -> bytes);
# None outside ``part_files_deferred``.
_DEFERRED: ContextVar[dict[Path, bytes] | None] = ContextVar("regrasp_deferred_part_files", default=None)


@contextmanager
def part_files_deferred() -> Iterator[None]:
    """Within the block, ``load_model`` names a built-in part's STL in ``object_dir`` but writes it later.

    ``write_part_files()`` writes what is pending (a command calls it once it has computed everything,
    before its own outputs); leaving the block normally writes whatever is still pending, leaving it by
    an exception writes nothing. So a run that fails leaves no STL in its output folder. The cache
    folder (no ``object_dir``) is not an output: it is written at once.
    """
    token = _DEFERRED.set({})
    try:
        yield
        write_part_files()
    finally:
        _DEFERRED.reset(token)


def write_part_files() -> list[Path]:
    """Write the STL files deferred by ``part_files_deferred`` (atomically); returns their paths."""
    pending = _DEFERRED.get()
    if not pending:
        return []
    written = []
    while pending:
        path, data = pending.popitem()
        _write_if_changed(path, data)
        written.append(path)
    return written


def _write_if_changed(path: Path, data: bytes) -> None:
    if not path.is_file() or path.read_bytes() != data:
        atomic_write_bytes(path, data)


def load_model(
    task: Task, *, with_robot: bool = True, check_classes: bool = True, object_dir: Path | None = None
) -> Model:
    """Load the part, gripper and robot of ``task`` and compute its grasp and placement classes.

    A built-in part is written as STL into ``object_dir`` (default: the cache folder) so that every
    output names a real mesh file. It is written last, once everything has loaded and passed its
    checks; inside ``part_files_deferred`` (the CLI) a file in ``object_dir`` waits for
    ``write_part_files()``. ``check_classes`` refuses start/goal class indices that do not exist
    (``inspect`` skips it: it is how a user finds the indices).
    """
    base_dir = task.file.parent if task.file is not None else None
    geometry = load_object(task.object_source, task.object_scale, base_dir=base_dir)
    gripper = load_gripper(task.gripper_source, base_dir=base_dir)
    grasps = grasp_classes(geometry, gripper)
    if grasps.diagnosis:
        warnings.warn(grasps.diagnosis, stacklevel=2)
    if check_classes:
        task.check_classes(grasps.n_grasp)
    placements = placement_classes(geometry)
    robot = load_robot(task.robot_source) if with_robot else None
    if task.object_source.startswith("builtin:"):
        name = task.object_source.split(":", 1)[1]
        folder = object_dir if object_dir is not None else cache_dir() / "parts"
        object_file = (folder / f"{name}.stl").resolve()
        data = mesh_stl_bytes(builtin_part(name))
        pending = _DEFERRED.get()
        if object_dir is not None and pending is not None:
            pending[object_file] = data
        else:
            _write_if_changed(object_file, data)
    else:
        object_file = Path(task.object_source).resolve()
    return Model(task, geometry, gripper, grasps, placements, robot, object_file)
