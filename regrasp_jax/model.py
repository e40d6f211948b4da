"""``Model``: everything static a task implies — part, classes, gripper, robot — built once per task."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from regrasp_jax.files import atomic_write_bytes, content_hash, load_npz, save_npz
from regrasp_jax.geometry.grasps import GraspClasses, grasp_classes
from regrasp_jax.geometry.mesh import ObjectGeometry, load_object, mesh_stl_bytes
from regrasp_jax.geometry.parts import builtin_part
from regrasp_jax.geometry.placements import PlacementClasses, placement_classes
from regrasp_jax.gripper import Gripper, load_gripper
from regrasp_jax.kinematics.robot import Robot, load_robot
from regrasp_jax.resources import parts_dir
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
    object_file: Path  # the mesh file outputs name (a built-in part: its packaged STL, or a copy to write)
    part_stl: bytes | None = (
        None  # the STL to write at ``object_file`` (`write_part_file`), if not on disk yet
    )

    def resolved_task(self) -> dict[str, Any]:
        """The task as resolved for JSON outputs, with the object file and its sha256."""
        d = self.task.resolved()
        d["object_file"] = str(self.object_file)
        d["object_sha256"] = self.geometry.sha256
        return d


def write_part_file(model: Model) -> Path | None:
    """Write a built-in part's STL where ``model.object_file`` names it (atomically; only if it differs).

    ``load_model`` only names the file; writing it is the caller's choice (the command line writes it
    beside its outputs once everything is computed, so a failed run leaves no STL behind). Returns the
    path written, or None for a part that is already on disk (a user's mesh, a packaged built-in).
    """
    if model.part_stl is None:
        return None
    path = model.object_file
    if not path.is_file() or path.read_bytes() != model.part_stl:
        atomic_write_bytes(path, model.part_stl)
    return path


def _grasp_classes(geometry: ObjectGeometry, gripper: Gripper, cache_dir: Path | None) -> GraspClasses:
    """`grasp_classes`, kept in ``cache_dir/grasps`` by the part's triangles, the gripper and the code."""
    if cache_dir is None:
        return grasp_classes(geometry, gripper)
    package = Path(__file__).resolve().parent
    code = [
        (package / rel).read_bytes()
        for rel in ("geometry/grasps.py", "geometry/mesh.py", "gripper.py", "tolerances.py")
    ]
    key = content_hash(
        "grasps",
        *code,
        np.asarray(geometry.mesh.vertices, dtype=np.float64),
        np.asarray(geometry.mesh.faces, dtype=np.int64),
        np.asarray(geometry.center_of_mass, dtype=np.float64),
        gripper.to_dict(),
    )
    path = Path(cache_dir) / "grasps" / f"{key}.npz"
    arrays = load_npz(path, key=key)
    if arrays is not None:
        return GraspClasses.from_arrays(arrays)
    grasps = grasp_classes(geometry, gripper)
    try:
        save_npz(path, grasps.to_arrays(), key=key)
    except OSError:
        pass  # a cache that cannot be written costs the next run this computation, never the answer
    return grasps


def load_model(
    task: Task,
    *,
    with_robot: bool = True,
    check_classes: bool = True,
    object_dir: Path | None = None,
    cache_dir: Path | None = None,
) -> Model:
    """Load the part, gripper and robot of ``task`` and compute its grasp and placement classes.

    Nothing is written. A built-in part's ``object_file`` is its STL in the package data, or, with
    ``object_dir``, ``object_dir/NAME.stl``, which `write_part_file` writes when the caller wants it
    (outputs then name a mesh beside them). ``check_classes`` refuses start/goal class indices that do
    not exist (``inspect`` skips it: it is how a user finds the indices). ``cache_dir``: where the
    parsed URDF (see `load_robot`) and the grasp classes (keyed by the part's triangles and the gripper)
    are kept.
    """
    base_dir = task.file.parent if task.file is not None else None
    geometry = load_object(
        task.object_source,
        task.object_scale,
        base_dir=base_dir,
        strict_mesh=task.strict_mesh,
        body=task.body,
    )
    gripper = load_gripper(task.gripper_source, base_dir=base_dir)
    grasps = _grasp_classes(geometry, gripper, cache_dir)
    if grasps.diagnosis:
        warnings.warn(grasps.diagnosis, stacklevel=2)
    if check_classes:
        task.check_classes(grasps.n_grasp)
    placements = placement_classes(geometry)
    robot = (
        load_robot(
            task.robot_source,
            cache_dir=cache_dir,
            package_paths=[Path(d) for d in task.package_paths],
            arm_collision=task.arm_collision,
            ik_samples=task.ik_samples,
        )
        if with_robot
        else None
    )
    part_stl = None
    if task.object_source.startswith("builtin:"):
        name = task.object_source.split(":", 1)[1]
        object_file = (parts_dir() / f"{name}.stl").resolve()
        if object_dir is not None:
            object_file = (Path(object_dir) / f"{name}.stl").resolve()
            part_stl = mesh_stl_bytes(builtin_part(name))
    else:
        object_file = Path(task.object_source).resolve()
    return Model(task, geometry, gripper, grasps, placements, robot, object_file, part_stl)


#: The task fields a `Model` is built from; the others (table point, robot base, start, goal,
#: resolution, motion settings) are queries of the same model.
MODEL_FIELDS = (
    "object_source",
    "object_scale",
    "object_units",
    "strict_mesh",
    "body",
    "gripper_source",
    "robot_source",
    "ik_samples",
    "package_paths",
    "arm_collision",
)


def model_for(model: Model, task: Task) -> Model:
    """``model`` serving ``task``, a task that differs from ``model.task`` only in its queries.

    Nothing is loaded or computed again. `ValueError` naming the field when ``task`` needs another
    model (another part, gripper or robot: load it with `load_model`).
    """
    for name in MODEL_FIELDS:
        if getattr(task, name) != getattr(model.task, name):
            raise ValueError(
                f"the task's {name} ({getattr(task, name)!r}) is not the model's "
                f"({getattr(model.task, name)!r}): this task needs a model of its own (load_model)"
            )
    task.check_classes(model.grasps.n_grasp)
    return replace(model, task=task)
