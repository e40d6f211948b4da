"""regrasp_jax: minimum-regrasp planning on dense JAX feasibility maps (re-exports only)."""

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.geometry.mesh import Facet, ObjectGeometry, load_object, object_from_mesh
from regrasp_jax.geometry.parts import BUILTIN_PARTS, builtin_part
from regrasp_jax.geometry.placements import PlacementClasses, T_world_object, placement_classes
from regrasp_jax.kinematics.robot import Robot, load_robot
from regrasp_jax.layout.optimise import layout_figures, layout_report
from regrasp_jax.planning.intervals import IntervalSet, RowIntervals, grid_to_intervals
from regrasp_jax.planning.search import Endpoint, GraspRows, SearchResult
from regrasp_jax.task import (
    Task,
    load_task,
    parse_resolution,
    parse_table_point,
    task_from_dict,
    task_from_resolved,
)

__all__ = [
    "BUILTIN_PARTS",
    "Endpoint",
    "Facet",
    "GraspRows",
    "IntervalSet",
    "ObjectGeometry",
    "PlacementClasses",
    "RegraspInputError",
    "Robot",
    "RowIntervals",
    "SearchResult",
    "T_world_object",
    "Task",
    "builtin_part",
    "grid_to_intervals",
    "layout_figures",
    "layout_report",
    "load_object",
    "load_robot",
    "load_task",
    "object_from_mesh",
    "parse_resolution",
    "parse_table_point",
    "placement_classes",
    "task_from_dict",
    "task_from_resolved",
]
