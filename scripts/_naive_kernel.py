"""A first, naive JAX version of the full per-cell feasibility predicate: the benchmark's baseline.

Everything per cell, nothing hoisted: T_world_flange = T_world_object(j, φ) @ T_object_flange(i, ϑ) as
4x4 matmuls, ``jnp.linalg.inv`` of the robot base, the generic 15-axis box-box SAT of every hand box
against the table (hand-table), the OPW IK of all 8 branches with its FK check, the link capsules of
all 8 branches and their segment-box separating axes (arm-table); ``jit(vmap(cell))`` over flat cells.

The part-only constraints (hand-object: 3000 surface samples against each hand box; pad area: a
polygon clip in shapely) are computed on their own (i, ϑ) axis here too and gathered per cell:
evaluating 9000 box SDFs per cell would make this baseline ~100x slower still, and the ratio would
measure that rather than the kernel. So the baseline is conservative (it is faster than "naive").
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from regrasp_jax.geometry.sdf import box_box_separation
from regrasp_jax.kinematics.ik import ik_kernel
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes

CELLS_PER_CALL = 4096  # fixed shape: one compile


def naive_cell(mm: mtypes.MapModel, layout: mtypes.Layout, i, j, theta, phi):
    """Code (uint8, the map's codes but hand-object/contact-area) and branch (int8) of ONE cell."""
    dtype = layout.table_point.dtype
    robot = mm.model.robot
    assert robot is not None
    T_world_flange = ref.T_world_object_at(mm, j, phi, layout.table_point) @ ref.T_object_flange_at(
        mm, i, theta, dtype
    )
    center, half = ref.table_box(layout, mm)
    T_table = jnp.eye(4, dtype=dtype).at[:3, 3].set(center)
    T_boxes, halves = ref.hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[i], dtype)
    sep = jax.vmap(lambda T_fb, h: box_box_separation(T_world_flange @ T_fb, h, T_table, half))(
        T_boxes, halves
    )
    hand_ok = jnp.min(sep) - mm.clearance > 0
    T_root_flange = jnp.linalg.inv(layout.T_world_root) @ T_world_flange
    q, _valid, ik_margin = ik_kernel(robot.ik_params, T_root_flange[:3, :3], T_root_flange[:3, 3])
    a_root, b_root = robot.link_capsules(q)  # (8, n_capsule, 3)
    ones = jnp.ones((*a_root.shape[:-1], 1), dtype=dtype)
    a_world = (jnp.concatenate([a_root, ones], -1) @ layout.T_world_root.T)[..., :3]
    b_world = (jnp.concatenate([b_root, ones], -1) @ layout.T_world_root.T)[..., :3]
    seg = jax.vmap(jax.vmap(ref.segment_aabb_separation, (0, 0, None, None)), (0, 0, None, None))
    radii = jnp.asarray(robot.capsule_radii, dtype=dtype)
    arm_margin = jnp.min(seg(a_world, b_world, center, half) - radii[None, :], axis=1) - mm.clearance
    ik_ok = ik_margin > 0
    arm_ok = ik_ok & (arm_margin > 0)
    branch = jnp.where(jnp.any(arm_ok), jnp.argmax(arm_ok), -1).astype(jnp.int8)
    code = jnp.where(
        ~hand_ok, mtypes.HAND_TABLE, jnp.where(~jnp.any(ik_ok), mtypes.IK, jnp.where(~jnp.any(arm_ok), mtypes.ARM_TABLE, 0))
    ).astype(jnp.uint8)
    return code, jnp.where(code == 0, branch, -1).astype(jnp.int8)


def part_codes(mm: mtypes.MapModel, theta: np.ndarray, dtype) -> np.ndarray:
    """(n_grasp, n_theta) uint8: hand-object / contact-area codes on their own axis (0 = passes)."""
    ii, tt = np.meshgrid(np.arange(mm.n_grasp), theta, indexing="ij")
    ho = jax.jit(jax.vmap(lambda a, t: ref.hand_object_margin(mm, a, t, dtype)))
    hand = np.asarray(ho(jnp.asarray(ii.ravel()), jnp.asarray(tt.ravel(), dtype=dtype))).reshape(ii.shape) > 0
    area = ref.contact_area_margin(mm, np.asarray(theta, dtype=np.float64)) >= 0
    return np.where(~hand, mtypes.HAND_OBJECT, np.where(~area, mtypes.CONTACT_AREA, 0)).astype(np.uint8)


class NaiveKernel:
    """``jit(vmap(naive_cell))`` over flat cells (i, j, a, b), in calls of ``CELLS_PER_CALL``."""

    def __init__(self, mm: mtypes.MapModel, layout: mtypes.Layout):
        self.mm, self.layout = mm, layout
        self.fn = jax.jit(
            jax.vmap(lambda a, b, t, p, lay: naive_cell(mm, lay, a, b, t, p), (0, 0, 0, 0, None))
        )

    def cells(self, i, j, theta, phi) -> tuple[np.ndarray, np.ndarray]:
        """Codes and branches of flat cells (hand-object and contact area not applied)."""
        dtype = self.layout.table_point.dtype
        n = len(i)
        codes = np.zeros(n, dtype=np.uint8)
        branch = np.full(n, -1, dtype=np.int8)
        for s in range(0, n, CELLS_PER_CALL):
            sl = slice(s, min(s + CELLS_PER_CALL, n))
            m = sl.stop - sl.start

            def pad(x, sl=sl, m=m):
                return np.concatenate([x[sl], np.repeat(x[sl][:1], CELLS_PER_CALL - m)])

            c, b = self.fn(
                jnp.asarray(pad(i), dtype=jnp.int32),
                jnp.asarray(pad(j), dtype=jnp.int32),
                jnp.asarray(pad(theta), dtype=dtype),
                jnp.asarray(pad(phi), dtype=dtype),
                self.layout,
            )
            codes[sl], branch[sl] = np.asarray(c)[:m], np.asarray(b)[:m]
        return codes, branch


def naive_map(mm: mtypes.MapModel, layout: mtypes.Layout, n_theta: int, n_phi: int) -> tuple[np.ndarray, np.ndarray]:
    """The full map, every cell through the naive kernel: rejected_by and branch (n_grasp, n_place, n_θ, n_φ)."""
    theta = 2.0 * np.pi * np.arange(n_theta) / n_theta
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    shape = (mm.n_grasp, mm.n_place, n_theta, n_phi)
    ii, jj, aa, bb = (x.ravel() for x in np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"))
    codes, branch = NaiveKernel(mm, layout).cells(ii, jj, theta[aa], phi[bb])
    part = part_codes(mm, theta, layout.table_point.dtype)[ii, aa]
    codes = np.where(part != 0, part, codes).astype(np.uint8)
    branch = np.where(codes == 0, branch, -1).astype(np.int8)
    return codes.reshape(shape), branch.reshape(shape)
