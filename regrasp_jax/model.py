"""``Model``: everything static a task implies — part, classes, gripper, robot — built once per task."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from regrasp_jax.cache import atomic_write_bytes, cache_dir
from regrasp_jax.geometry import ObjectGeometry, load_object, mesh_stl_bytes
from regrasp_jax.grasps import GraspClasses, grasp_classes
from regrasp_jax.gripper import Gripper, load_gripper
from regrasp_jax.parts import builtin_part
from regrasp_jax.placements import PlacementClasses, placement_classes
from regrasp_jax.robot import Robot, load_robot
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


def load_model(
    task: Task, *, with_robot: bool = True, check_classes: bool = True, object_dir: Path | None = None
) -> Model:
    """Load the part, gripper and robot of ``task`` and compute its grasp and placement classes.

    A built-in part is written as STL into ``object_dir`` (default: the cache folder) so that every
    output names a real mesh file. ``check_classes`` refuses start/goal class indices that do not
    exist (``inspect`` skips it: it is how a user finds the indices).
    """
    base_dir = task.file.parent if task.file is not None else None
    geometry = load_object(task.object_source, task.object_scale, base_dir=base_dir)
    if task.object_source.startswith("builtin:"):
        name = task.object_source.split(":", 1)[1]
        folder = object_dir if object_dir is not None else cache_dir() / "parts"
        object_file = (folder / f"{name}.stl").resolve()
        data = mesh_stl_bytes(builtin_part(name))
        if not object_file.is_file() or object_file.read_bytes() != data:
            atomic_write_bytes(object_file, data)
    else:
        object_file = Path(task.object_source).resolve()
    gripper = load_gripper(task.gripper_source, base_dir=base_dir)
    grasps = grasp_classes(geometry, gripper)
    if grasps.diagnosis:
        warnings.warn(grasps.diagnosis, stacklevel=2)
    if check_classes:
        task.check_classes(grasps.n_grasp)
    placements = placement_classes(geometry)
    robot = load_robot(task.robot_source) if with_robot else None
    return Model(task, geometry, gripper, grasps, placements, robot, object_file)
