"""``FeasibilityMap``: the dense (ϑ, φ) grids of every (grasp class, placement class) pair, and the
``SituationMap`` of every (class, ϑ) at the pick-up and destination poses (with their obstacle boxes)."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from regrasp_jax.frames import grid_angles
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps.driver import (
    MEMORY_BUDGET,
    bucket,
    compute_rows,
    grasp_verdicts,
    host,
    kernels_for,
    padded,
)
from regrasp_jax.maps.types import CONTACT_AREA, HAND_OBJECT, REJECTED_BY_NAMES, Layout, MapModel


@dataclass(frozen=True)
class FeasibilityMap:
    """Dense feasibility of every (i, j, ϑ_a, φ_b), why each cell fails, and the poses behind it."""

    theta: np.ndarray  # (n_theta,) rad, 2π·a/n_theta
    phi: np.ndarray  # (n_phi,) rad
    rejected_by: np.ndarray  # (n_grasp, n_place, n_theta, n_phi) uint8
    branch: np.ndarray  # (n_grasp, n_place, n_theta, n_phi) int8
    widths: np.ndarray  # (n_grasp,)
    T_object_flange: np.ndarray  # (n_grasp, n_theta, 4, 4)
    T_world_object: np.ndarray  # (n_place, n_phi, 4, 4)
    table_point: np.ndarray  # (3,)
    seconds: float = 0.0
    extra: dict[str, np.ndarray] = field(
        default_factory=dict
    )  # exact-angle rows, situations (see `compute_map`)

    @property
    def grid(self) -> np.ndarray:
        """(n_grasp, n_place, n_theta, n_phi) bool: the cell is feasible."""
        return self.rejected_by == 0

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(n_grasp, n_place, n_theta, n_phi)."""
        return self.rejected_by.shape

    def arrays(self) -> dict[str, np.ndarray]:
        """The ``map.npz`` contract's arrays (plus the extras)."""
        out = {
            "grid": self.grid,
            "theta": self.theta,
            "phi": self.phi,
            "rejected_by": self.rejected_by,
            "rejected_by_names": np.array(REJECTED_BY_NAMES),
            "branch": self.branch,
            "width": self.widths,
            "T_object_flange": self.T_object_flange,
            "T_world_object": self.T_world_object,
            "table_point": self.table_point,
        }
        out.update(self.extra)
        return out


def flange_poses(mm: MapModel, theta: np.ndarray) -> np.ndarray:
    """T_object_flange (n_grasp, n_theta, 4, 4) of every class at angles ``theta`` (rad), float64 numpy.

    The numbers of `maps.reference.T_object_flange_at` (``grasps.hand_frame``), for every (class, ϑ) at
    once and without eager JAX ops (each would compile a kernel of its own).
    """
    theta = np.asarray(theta, dtype=np.float64)
    T_og = mm.T_object_grasp[:, None]  # (n_grasp, 1, 4, 4)
    ct, st = np.cos(theta)[None, :, None], np.sin(theta)[None, :, None]
    u, v = T_og[..., :3, 0], T_og[..., :3, 1]
    T_oh = np.zeros((mm.n_grasp, len(theta), 4, 4))
    T_oh[..., :3, 0], T_oh[..., :3, 1] = ct * u + st * v, ct * v - st * u
    T_oh[..., :3, 2], T_oh[..., :3, 3] = T_og[..., :3, 2], T_og[..., :3, 3]
    T_oh[..., 3, 3] = 1.0
    return T_oh @ mm.T_hand_flange


def object_poses(mm: MapModel, table_point: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """T_world_object (n_place, n_phi, 4, 4) = Trans(H) Rz(φ) R_j Trans(−H_j), float64 numpy."""
    phi = np.asarray(phi, dtype=np.float64)
    c, s = np.cos(phi), np.sin(phi)
    Rz = np.zeros((len(phi), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R = np.einsum("bik,jkl->jbil", Rz, mm.R_rest)  # (n_place, n_phi, 3, 3)
    T_wo = np.zeros((mm.n_place, len(phi), 4, 4))
    T_wo[..., :3, :3] = R
    T_wo[..., :3, 3] = np.asarray(table_point, dtype=np.float64) - np.einsum("jbik,jk->jbi", R, mm.H_object)
    T_wo[..., 3, 3] = 1.0
    return T_wo


def compute_map(
    mm: MapModel,
    layout: Layout,
    n_theta: int,
    n_phi: int,
    *,
    budget: int = MEMORY_BUDGET,
    progress: bool = True,
    recheck: bool = True,
) -> FeasibilityMap:
    """The dense map of every (i, j, ϑ_a, φ_b) at this layout, in its precision (``recheck``: `compute_rows`)."""
    t0 = time.perf_counter()
    theta, phi = grid_angles(n_theta), grid_angles(n_phi)
    if mm.n_grasp == 0 or mm.n_place == 0:  # a part the gripper cannot hold, or that rests nowhere: no cells
        shape = (mm.n_grasp, mm.n_place, n_theta, n_phi)
        return FeasibilityMap(
            theta=theta,
            phi=phi,
            rejected_by=np.zeros(shape, dtype=np.uint8),
            branch=np.full(shape, -1, dtype=np.int8),
            widths=mm.widths.copy(),
            T_object_flange=np.zeros((mm.n_grasp, n_theta, 4, 4)),
            T_world_object=np.zeros((mm.n_place, n_phi, 4, 4)),
            table_point=np.asarray(layout.table_point, dtype=np.float64),
        )
    ii, jj, aa = np.meshgrid(np.arange(mm.n_grasp), np.arange(mm.n_place), np.arange(n_theta), indexing="ij")
    rows = compute_rows(
        mm,
        layout,
        ii.ravel(),
        jj.ravel(),
        theta[aa.ravel()],
        phi,
        budget=budget,
        progress=progress,
        recheck=recheck,
    )
    shape = (mm.n_grasp, mm.n_place, n_theta, n_phi)
    T_of = flange_poses(mm, theta)
    T_wo = object_poses(mm, np.asarray(layout.table_point, dtype=np.float64), phi)
    return FeasibilityMap(
        theta=theta,
        phi=phi,
        rejected_by=rows.codes.reshape(shape),
        branch=rows.branch.reshape(shape),
        widths=mm.widths.copy(),
        T_object_flange=np.asarray(T_of, dtype=np.float64).reshape(mm.n_grasp, n_theta, 4, 4),
        T_world_object=np.asarray(T_wo, dtype=np.float64).reshape(mm.n_place, n_phi, 4, 4),
        table_point=np.asarray(layout.table_point, dtype=np.float64),
        seconds=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class SituationMap:
    """Feasibility of every (i, ϑ_a) at one fixed object pose with its obstacle boxes."""

    codes: np.ndarray  # (n_grasp, n_theta) uint8
    branch: np.ndarray  # (n_grasp, n_theta) int8

    @property
    def ok(self) -> np.ndarray:
        """(n_grasp, n_theta) bool."""
        return self.codes == 0


def situation_map(
    mm: MapModel,
    layout: Layout,
    situation: Any,
    theta: np.ndarray,
    classes: np.ndarray | None = None,
    *,
    part_checks: bool = True,
) -> SituationMap:
    """Codes of (class, ϑ) pairs at a situation (``task.Situation``): for every class, or for ``classes``.

    ``part_checks=False`` leaves out the tests that depend on the part alone (hand-object, pad area),
    for pairs already known to pass them.
    """
    dtype = layout.table_point.dtype
    classes = np.arange(mm.n_grasp) if classes is None else np.asarray(classes)
    if classes.size == 0:
        empty = (0, len(theta))
        return SituationMap(np.zeros(empty, dtype=np.uint8), np.full(empty, -1, dtype=np.int8))
    ii, tt = np.meshgrid(classes, np.asarray(theta, dtype=np.float64), indexing="ij")
    i_flat, t_flat = ii.ravel().astype(np.int32), tt.ravel()
    T_obs, half_obs = ref.obstacle_arrays(situation.obstacles, dtype)
    T_wo = host(situation.T_world_object, dtype)
    T_root = np.asarray(layout.T_world_root)

    def compute() -> dict[str, np.ndarray]:
        # Obstacles are arguments, not constants: one compile serves every situation with as many boxes.
        fn = kernels_for(mm).jitted(
            f"situation_{len(situation.obstacles)}_{jnp.dtype(dtype).name}",
            lambda m, *args: jax.vmap(
                lambda a, t, T_root, T_o, T_ob, h_ob: ref.situation_codes(m, T_root, T_o, T_ob, h_ob, a, t),
                (0, 0, None, None, None, None),
            )(*args),
            quick=True,  # a few thousand pairs, once per situation
        )
        n = bucket(len(i_flat))  # padded: a task with other classes or angles reuses the compiled kernel
        codes, branch = (
            np.asarray(x)[: len(i_flat)]
            for x in fn(
                host(padded(i_flat, n), np.int32),
                host(padded(t_flat, n), dtype),
                layout.T_world_root,
                T_wo,
                T_obs,
                half_obs,
            )
        )
        if part_checks:
            hand_object, area_ok = grasp_verdicts(mm, i_flat, t_flat, dtype)
            codes = np.where(~hand_object, HAND_OBJECT, np.where(~area_ok, CONTACT_AREA, codes))
        codes = codes.astype(np.uint8)
        return {"codes": codes, "branch": np.where(codes == 0, branch, -1).astype(np.int8)}

    # A situation does not move with the table: its map is kept per model, pose, obstacles and robot base.
    key = hashlib.sha256(
        b"".join(
            np.ascontiguousarray(a).tobytes()
            for a in (i_flat, t_flat, T_root, T_wo, np.asarray(T_obs), np.asarray(half_obs))
        )
        + f"{jnp.dtype(dtype).name} {T_root.dtype} {part_checks}".encode()
    ).hexdigest()
    found = kernels_for(mm).result("situation", key, compute)
    codes, branch = found["codes"], found["branch"]
    return SituationMap(codes.reshape(ii.shape), branch.reshape(ii.shape))


def situation_margins(
    mm: MapModel, layout: Layout, situation: Any, i: int, theta: float
) -> dict[str, np.ndarray]:
    """`maps.reference.situation_margins` of ONE (class i, ϑ rad) at a situation, in ``layout``'s dtype:
    hand-obstacle (), per-candidate IK, arm-obstacle, arm-part (K,), q (K, n_joints)."""
    dtype = layout.table_point.dtype
    T_obs, half_obs = ref.obstacle_arrays(situation.obstacles, dtype)
    fn = kernels_for(mm).jitted(
        f"situation_margins_{len(situation.obstacles)}_{jnp.dtype(dtype).name}",
        lambda m, *args: ref.situation_margins(m, *args),
        quick=True,  # one pair per call
    )
    real = jnp.dtype(dtype).type
    out = fn(
        layout.T_world_root,
        host(situation.T_world_object, dtype),
        T_obs,
        half_obs,
        np.int32(i),
        real(theta),
    )
    return {k: np.asarray(v) for k, v in out.items()}
