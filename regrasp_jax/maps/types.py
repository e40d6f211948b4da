"""The map engine's data: the static ``MapModel`` (closed over by kernels) and the ``Layout`` query.

As MJX splits Model from Data: the model (part, classes, gripper, robot as numpy arrays) never changes
between maps; the layout (table point H, table centre, robot base) is a pytree, so maps can be
differentiated with respect to it. ``REJECTED_BY_NAMES`` is the vocabulary of ``rejected_by`` codes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import trimesh
from jaxtyping import Array, Float

from regrasp_jax.model import Model
from regrasp_jax.tolerances import CLEARANCE, CONTACT_TOL, RETREAT

REJECTED_BY_NAMES = (
    "feasible",
    "hand-object",
    "contact-area",
    "hand-table",
    "ik",
    "arm-table",
    "hand-obstacle",
    "arm-obstacle",
    "arm-part",
)


HAND_OBJECT, CONTACT_AREA, HAND_TABLE, IK, ARM_TABLE, HAND_OBSTACLE, ARM_OBSTACLE, ARM_PART = range(1, 9)


N_OBJECT_POINTS = 3000  # surface samples of the part for the hand-object test (vertices, edges, faces)


@dataclass(frozen=True)
class Layout:
    """The query: where the table point is, where the table and the robot stand (a pytree)."""

    table_point: Float[Array, "3"]  # H, m, on the table's top face
    table_center: Float[Array, "2"]  # m, footprint centre (x, y)
    T_world_root: Float[Array, "4 4"]  # the robot's URDF root in the cell


jax.tree_util.register_dataclass(
    Layout, data_fields=["table_point", "table_center", "T_world_root"], meta_fields=[]
)


def layout_of(model: Model, dtype: Any = jnp.float32) -> Layout:
    """The task's own layout, as arrays of ``dtype``."""
    t = model.task
    # put on the device from the host: jnp.asarray(x, dtype) compiles a one-op kernel per process
    host = lambda x: jax.device_put(np.asarray(x, dtype=jnp.dtype(dtype)))  # noqa: E731
    return Layout(host(t.table.point), host(t.table.center), host(t.T_world_root))


@dataclass(frozen=True, eq=False)
class MapModel:
    """Static arrays of a model, ready to be closed over by the kernels (numpy, float64)."""

    model: Model
    T_object_grasp: np.ndarray  # (n_grasp, 4, 4)
    T_hand_flange: np.ndarray  # (4, 4)
    widths: np.ndarray  # (n_grasp,)
    R_rest: np.ndarray  # (n_place, 3, 3)
    H_object: np.ndarray  # (n_place, 3)
    box_half: np.ndarray  # (n_box, 3) hand boxes
    T_flange_box: np.ndarray  # (n_box, 4, 4) jaw closed
    box_open_sign: np.ndarray  # (n_box,) +1 finger+, −1 finger−, 0 fixed parts
    hand_i: np.ndarray  # (3,) flange frame
    hand_k: np.ndarray  # (3,) flange frame
    max_opening: float
    table_size: np.ndarray  # (2,)
    object_points: np.ndarray  # (n_point, 3) object frame
    T_partbox_object: np.ndarray  # (4, 4) the part's oriented bounding box frame (centred) from the object's
    partbox_half: np.ndarray  # (3,) m, its half extents: what the arm must clear at rest
    contact_tol: float = CONTACT_TOL
    clearance: float = CLEARANCE
    retreat: float = RETREAT

    @property
    def n_grasp(self) -> int:
        """Number of grasp classes."""
        return len(self.widths)

    @property
    def n_place(self) -> int:
        """Number of placement classes."""
        return len(self.H_object)


def map_model(
    model: Model,
    *,
    contact_tol: float = CONTACT_TOL,
    clearance: float = CLEARANCE,
    retreat: float = RETREAT,
    n_object_points: int = N_OBJECT_POINTS,
) -> MapModel:
    """Collect the static arrays the kernels need from a loaded ``Model``."""
    if model.robot is None:
        raise ValueError("map_model needs a model loaded with its robot")
    g = model.gripper
    boxes = g.boxes
    T_partbox_object, extents = trimesh.bounds.oriented_bounds(np.asarray(model.geometry.hull.vertices))
    return MapModel(
        model=model,
        T_object_grasp=np.asarray(model.grasps.T_object_grasp, dtype=np.float64).reshape(-1, 4, 4),
        T_hand_flange=np.asarray(model.grasps.T_hand_flange, dtype=np.float64),
        widths=np.asarray(model.grasps.widths, dtype=np.float64),
        R_rest=np.asarray(model.placements.R_rest, dtype=np.float64).reshape(-1, 3, 3),
        H_object=np.asarray(model.placements.H_object, dtype=np.float64).reshape(-1, 3),
        box_half=np.array([b.half_extents for b in boxes], dtype=np.float64),
        T_flange_box=np.array([b.T_flange_box for b in boxes], dtype=np.float64),
        box_open_sign=np.array([{"finger+": 1.0, "finger-": -1.0}.get(b.name, 0.0) for b in boxes]),
        hand_i=np.asarray(g.hand_i, dtype=np.float64),
        hand_k=np.asarray(g.hand_k, dtype=np.float64),
        max_opening=float(g.max_opening),
        table_size=np.asarray(model.task.table.size, dtype=np.float64),
        object_points=np.asarray(model.geometry.surface_samples(n_object_points), dtype=np.float64),
        T_partbox_object=np.asarray(T_partbox_object, dtype=np.float64),
        partbox_half=0.5 * np.asarray(extents, dtype=np.float64),
        contact_tol=contact_tol,
        clearance=clearance,
        retreat=retreat,
    )
