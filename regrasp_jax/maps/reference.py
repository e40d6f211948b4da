"""Feasibility of (grasp class, ϑ) × (placement class, φ): ONE definition of every constraint, one sample each.

The model (``MapModel``: part, classes, gripper, robot) is static and closed over; the query
(``Layout``: table point H, table centre, robot base) is a pytree, so maps can be differentiated with
respect to it. Kernels are written for ONE (ϑ, φ) and batched with ``jax.vmap``.

Constraints, in the order ``rejected_by`` reports the first that fails:
1 ``hand-object``  the hand (jaw at the class width) sinks into the part beyond ``contact_tol``;
2 ``contact-area`` the pad covers less than the gripper's minimum contact area;
3 ``hand-table``   a hand box within ``clearance`` of the table box, with the jaw closed, opened to
                   min(width + 2·retreat, max opening), or opened and backed off ``retreat`` along −i;
4 ``ik``           no IK candidate within the joint limits reaches the flange pose;
5 ``arm-table``    every candidate that reaches it has a link capsule within ``clearance`` of the table;
8 ``arm-part``     every candidate that clears the table has a link capsule within ``clearance`` of the part
                   resting there (its oriented bounding box: conservative for a concave part);
and at the pick / destination situations 6 ``hand-obstacle``, 7 ``arm-obstacle`` (obstacle boxes), then
``arm-part`` (the part at its pick / destination pose).

The IK candidates of a pose are the arm's family's K (`kinematics.ik`): the 8 branches of a 6R arm, or
the 8 branches at each of a 7R arm's n_r samples of its free parameter (K = 8·n_r: the Panda family's
q7, He & Liu 2021; the SRS family's arm angle, Shimizu et al. 2008); the shapes
below hold for any K and any number of joints, and ``branch`` is the index of the first candidate that
passes (int8: K ≤ 128).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from regrasp_jax._typing import Angle, ArrayLike, Index
from regrasp_jax.frames import grid_angles
from regrasp_jax.geometry.grasps import T_object_hand
from regrasp_jax.geometry.sdf import box_aabb_separation, box_box_separation, sdf_box
from regrasp_jax.kinematics.ik import ik_kernel
from regrasp_jax.maps.types import (
    ARM_OBSTACLE,
    ARM_PART,
    ARM_TABLE,
    CONTACT_AREA,
    HAND_OBJECT,
    HAND_OBSTACLE,
    HAND_TABLE,
    IK,
    Layout,
    MapModel,
)
from regrasp_jax.task import Box
from regrasp_jax.tolerances import PARALLEL_EDGE_EPS


def T_object_flange_at(mm: MapModel, i: Int[ArrayLike, ""], theta: Float[ArrayLike, ""], dtype) -> Array:
    """(4, 4) flange pose in the object frame for class ``i`` (traced) at ϑ (rad)."""
    T_object_grasp = jnp.asarray(mm.T_object_grasp, dtype=dtype)[i]
    return T_object_hand(T_object_grasp, theta) @ jnp.asarray(mm.T_hand_flange, dtype=dtype)


def T_world_object_at(mm: MapModel, j: Int[ArrayLike, ""], phi: Float[ArrayLike, ""], H: Array) -> Array:
    """(4, 4) ``Trans(H) · Rz(φ) · R_j · Trans(−H_j)`` for placement ``j`` (traced) and φ (rad)."""
    dtype = H.dtype
    R_j = jnp.asarray(mm.R_rest, dtype=dtype)[j]
    H_j = jnp.asarray(mm.H_object, dtype=dtype)[j]
    c, s = jnp.cos(phi), jnp.sin(phi)
    Rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=dtype)
    R = Rz @ R_j
    top = jnp.concatenate([R, (H - R @ H_j)[:, None]], axis=1)
    return jnp.concatenate([top, jnp.array([[0.0, 0.0, 0.0, 1.0]], dtype=dtype)], axis=0)


def hand_boxes(mm: MapModel, width: Array, dtype) -> tuple[Array, Array]:
    """Hand boxes in the flange frame for the three hand states, (3·n_box, 4, 4) poses and half extents.

    States: jaw closed on the part (``width``), opened to min(width + 2·retreat, max opening), and
    opened and backed off ``retreat`` along −hand_i.
    """
    T = jnp.asarray(mm.T_flange_box, dtype=dtype)
    sign = jnp.asarray(mm.box_open_sign, dtype=dtype)
    k = jnp.asarray(mm.hand_k, dtype=dtype)
    i = jnp.asarray(mm.hand_i, dtype=dtype)
    opened = jnp.minimum(width + 2.0 * mm.retreat, mm.max_opening)
    poses = []
    for w, back in ((width, 0.0), (opened, 0.0), (opened, mm.retreat)):
        shift = (0.5 * w * sign)[:, None] * k[None, :] - back * i[None, :]
        poses.append(T.at[:, :3, 3].add(shift))
    half = jnp.asarray(mm.box_half, dtype=dtype)
    return jnp.concatenate(poses, axis=0), jnp.concatenate([half, half, half], axis=0)


def segment_aabb_separation(a: Array, b: Array, center: Array, half: Array) -> Array:
    """Separating-axis margin (m) of segment ab and an axis-aligned box: > 0 iff they are disjoint.

    Axes: the 3 box axes and the 3 cross products of the segment with them (a segment is a box with two
    zero half extents), so the verdict is exact; the value is continuous in a, b and the box.
    """
    m = 0.5 * (a + b) - center
    h = 0.5 * (b - a)
    face_gap = jnp.abs(m) - jnp.abs(h) - half  # (3,)
    zero = jnp.zeros_like(h[0])
    # (3, 3), rows h × e_k written out: jnp.cross(h, I)'s values without its products by 0 and 1
    cross = jnp.stack(
        [jnp.stack([zero, h[2], -h[1]]), jnp.stack([-h[2], zero, h[0]]), jnp.stack([h[1], -h[0], zero])]
    )
    sq = jnp.sum(cross * cross, axis=1)
    ok = sq > PARALLEL_EDGE_EPS**2 * jnp.maximum(jnp.sum(h * h), 1e-30)
    n = cross / jnp.sqrt(jnp.where(ok, sq, 1.0))[:, None]
    cross_gap = jnp.abs(n @ m) - jnp.abs(n) @ half
    return jnp.maximum(jnp.max(face_gap), jnp.max(jnp.where(ok, cross_gap, -jnp.inf)))


def table_box(layout: Layout, mm: MapModel) -> tuple[Array, Array]:
    """The table as an axis-aligned box (centre (3,), half extents (3,)): top at H.z, down to the floor."""
    H = layout.table_point
    dtype = H.dtype
    half_xy = 0.5 * jnp.asarray(mm.table_size, dtype=dtype)
    center = jnp.concatenate([layout.table_center, 0.5 * H[2:3]])
    half = jnp.concatenate([half_xy, 0.5 * H[2:3]])
    return center, half


def hand_object_margin(mm: MapModel, i: Int[ArrayLike, ""], theta: Float[ArrayLike, ""], dtype) -> Array:
    """(1) m: min over part surface samples and hand boxes of (box SDF + contact_tol); > 0 iff clear."""
    T_of = T_object_flange_at(mm, i, theta, dtype)
    width = jnp.asarray(mm.widths, dtype=dtype)[i]
    T = jnp.asarray(mm.T_flange_box, dtype=dtype)
    sign = jnp.asarray(mm.box_open_sign, dtype=dtype)
    k = jnp.asarray(mm.hand_k, dtype=dtype)
    T_closed = T.at[:, :3, 3].add((0.5 * width * sign)[:, None] * k[None, :])
    T_object_box = T_of[None] @ T_closed  # (n_box, 4, 4)
    pts = jnp.asarray(mm.object_points, dtype=dtype)
    half = jnp.asarray(mm.box_half, dtype=dtype)

    def per_box(T_ob, h):
        local = (pts - T_ob[None, :3, 3]) @ T_ob[:3, :3]
        return jnp.min(jax.vmap(sdf_box, in_axes=(0, None))(local, h))

    return jnp.min(jax.vmap(per_box)(T_object_box, half)) + mm.contact_tol


def contact_area_margin(mm: MapModel, theta: np.ndarray) -> np.ndarray:
    """(2) (n_grasp, n_theta) m²: pad area on the contact region minus the minimum (numpy, exact)."""
    gc = mm.model.grasps
    out = np.empty((mm.n_grasp, len(theta)))
    for i in range(mm.n_grasp):
        out[i] = gc.contact_area(i, theta) - gc.min_contact_area
    return out


def cell_margins(
    mm: MapModel, layout: Layout, i: Index, j: Index, theta: Angle, phi: Angle
) -> dict[str, Array]:
    """Margins of ONE cell at the regrasp place: hand-table (m), per-branch IK (rad), arm-table and
    arm-part (m).

    Returns ``hand_table`` (), ``ik`` (K,), ``arm_table`` (K,), ``arm_part`` (K,), ``q`` (K, n_joints);
    each > 0 iff satisfied (K: the IK candidates per pose).
    """
    dtype = layout.table_point.dtype
    T_world_object = T_world_object_at(mm, j, phi, layout.table_point)
    T_world_flange = T_world_object @ T_object_flange_at(mm, i, theta, dtype)
    center, half = table_box(layout, mm)
    # (3) hand vs table: every hand box and state against the table box, SAT gap minus the clearance
    T_boxes, halves = hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[i], dtype)
    sep = jax.vmap(lambda T_fb, h: box_aabb_separation(T_world_flange @ T_fb, h, center, half))(
        T_boxes, halves
    )
    hand_table = jnp.min(sep) - mm.clearance
    q, valid, ik_margin, arm_table = arm(mm, layout.T_world_root, T_world_flange, center, half)
    del valid
    arm_part = arm_part_margin(mm, layout.T_world_root, q, T_world_object)
    return {"hand_table": hand_table, "ik": ik_margin, "arm_table": arm_table, "arm_part": arm_part, "q": q}


def arm(mm: MapModel, T_world_root: Array, T_world_flange: Array, center: Array, half: Array):
    """IK at the flange pose and, per candidate (K,), the arm's clearance from one axis-aligned box."""
    robot = mm.model.robot
    assert robot is not None
    R_wr, p_wr = T_world_root[:3, :3], T_world_root[:3, 3]
    R_rf = R_wr.T @ T_world_flange[:3, :3]
    p_rf = R_wr.T @ (T_world_flange[:3, 3] - p_wr)
    q, valid, ik_margin = ik_kernel(robot.ik_params, R_rf, p_rf)
    a_root, b_root = robot.link_capsules(q)  # (K, n_capsule, 3)
    a_world = a_root @ R_wr.T + p_wr[None, None, :]
    b_world = b_root @ R_wr.T + p_wr[None, None, :]
    gaps = capsule_box_gaps(mm, a_world, b_world, center, half)  # (K, n_capsule)
    # an arm without collision capsules has nothing to clear (the fused kernel reads it the same way)
    arm_margin = jnp.min(gaps, axis=1, initial=jnp.inf) - mm.clearance
    return q, valid, ik_margin, arm_margin


def arm_part_margin(mm: MapModel, T_world_root: Array, q: Array, T_world_object: Array) -> Array:
    """(K,) m per candidate: the arm capsules' clearance from the part's oriented bounding box, minus
    ``clearance``; > 0 iff clear (inf for an arm without collision geometry)."""
    robot = mm.model.robot
    assert robot is not None
    a_root, b_root = robot.link_capsules(q)  # (K, n_capsule, 3)
    a_box, b_box = part_box_frame(mm, T_world_root, T_world_object, a_root, b_root)
    dtype = T_world_object.dtype
    gaps = capsule_box_gaps(
        mm, a_box, b_box, jnp.zeros(3, dtype=dtype), jnp.asarray(mm.partbox_half, dtype=dtype)
    )
    return jnp.min(gaps, axis=1, initial=jnp.inf) - mm.clearance


def part_box_frame(
    mm: MapModel, T_world_root: Array, T_world_object: Array, *points_root: Array
) -> tuple[Array, ...]:
    """Points (..., 3) of the robot's root frame in the frame of the part's bounding box (centred)."""
    R_ow, p_ow = rigid_inv(T_world_object[:3, :3], T_world_object[:3, 3])
    T_bo = jnp.asarray(mm.T_partbox_object, dtype=T_world_object.dtype)
    R = T_bo[:3, :3] @ R_ow @ T_world_root[:3, :3]
    p = T_bo[:3, :3] @ (R_ow @ T_world_root[:3, 3] + p_ow) + T_bo[:3, 3]
    return tuple(x @ R.T + p.reshape((1,) * (x.ndim - 1) + (3,)) for x in points_root)


def capsule_box_gaps(mm: MapModel, a: Array, b: Array, center: Array, half: Array) -> Array:
    """(n_branch, n_capsule) m: the separating-axis gap of each link capsule (ends a, b (n_branch,
    n_capsule, 3) in the box's frame) from an axis-aligned box, minus its radius; > 0 iff clear."""
    robot = mm.model.robot
    assert robot is not None
    radii = jnp.asarray(robot.capsule_radii, dtype=a.dtype)
    seg = jax.vmap(jax.vmap(segment_aabb_separation, in_axes=(0, 0, None, None)), in_axes=(0, 0, None, None))
    return seg(a, b, center, half) - radii[None, :]


def rigid_inv(R: Array, p: Array) -> tuple[Array, Array]:
    """Inverse of a rigid transform given as (3, 3), (3,) arrays."""
    return R.T, -(R.T @ p)


def cell_codes(mm: MapModel, layout: Layout, i, j, theta, phi) -> tuple[Array, Array]:
    """Verdict of ONE cell (hand-object and contact area excluded): code uint8 and the branch used (int8)."""
    return codes_of_margins(cell_margins(mm, layout, i, j, theta, phi))


def cell_verdict(mm: MapModel, layout: Layout, i, j, theta, phi) -> tuple[Array, Array, Array]:
    """`cell_codes` of ONE cell and its deciding margin g (m or rad; `deciding_margin`), from one
    evaluation of its margins."""
    m = cell_margins(mm, layout, i, j, theta, phi)
    code, branch = codes_of_margins(m)
    return code, branch, deciding_margin(m)


def deciding_margin(m: dict[str, Array]) -> Array:
    """g = min(hand-table, max over branches of min(IK, arm-table, arm-part)) of `cell_margins`' output:
    > 0 exactly where `codes_of_margins` gives 0."""
    return jnp.minimum(m["hand_table"], jnp.max(candidate_margins(m["ik"], m["arm_table"], m["arm_part"])))


def candidate_margins(
    ik: Float[ArrayLike, " K"], arm: Float[ArrayLike, " K"], arm_part: Float[ArrayLike, " K"]
) -> Float[Array, " K"]:
    """(K,) per IK candidate: min(IK slack (rad), arm clearance, arm-part clearance (m)); > 0 iff the
    candidate passes all three (the candidate's share of `deciding_margin`)."""
    return jnp.minimum(jnp.minimum(ik, arm), arm_part)


def codes_of_margins(m: dict[str, Array]) -> tuple[Array, Array]:
    """The code (uint8) and the branch used (int8, −1: none) of `cell_margins`' output."""
    ik_ok = m["ik"] > 0
    arm_ok = ik_ok & (m["arm_table"] > 0)
    part_ok = arm_ok & (m["arm_part"] > 0)
    return first_failure(~(m["hand_table"] <= 0), ik_ok, arm_ok, part_ok, HAND_TABLE, ARM_TABLE)


def first_failure(hand_ok, ik_ok, arm_ok, part_ok, hand_code: int, arm_code: int) -> tuple[Array, Array]:
    """The code of the first test that fails, in the order hand, IK, arm (``arm_code``), arm-part (0: none),
    and the first candidate that passes them all (int8, −1: none). ``*_ok`` per candidate (K,),
    ``hand_ok`` ()."""
    branch = jnp.where(jnp.any(part_ok), jnp.argmax(part_ok), -1).astype(jnp.int8)
    code = jnp.where(
        ~hand_ok,
        hand_code,
        jnp.where(
            ~jnp.any(ik_ok),
            IK,
            jnp.where(~jnp.any(arm_ok), arm_code, jnp.where(~jnp.any(part_ok), ARM_PART, 0)),
        ),
    ).astype(jnp.uint8)
    return code, branch


def situation_codes(
    mm: MapModel,
    T_world_root: Array,
    T_world_object: Array,
    obstacle_T: Array,
    obstacle_half: Array,
    i: Int[ArrayLike, ""],
    theta: Float[ArrayLike, ""],
) -> tuple[Array, Array]:
    """Verdict of ONE (class, ϑ) at a situation (hand-object/contact excluded): code, branch."""
    m = situation_margins(mm, T_world_root, T_world_object, obstacle_T, obstacle_half, i, theta)
    ik_ok = m["ik"] > 0
    arm_ok = ik_ok & (m["arm_obstacle"] > 0)
    part_ok = arm_ok & (m["arm_part"] > 0)
    return first_failure(m["hand_obstacle"] > 0, ik_ok, arm_ok, part_ok, HAND_OBSTACLE, ARM_OBSTACLE)


def situation_margins(
    mm: MapModel,
    T_world_root: Array,
    T_world_object: Array,
    obstacle_T: Array,
    obstacle_half: Array,
    i: Int[ArrayLike, ""],
    theta: Float[ArrayLike, ""],
) -> dict[str, Array]:
    """Margins of ONE (class, ϑ) at a situation, as `cell_margins` at the regrasp place: hand-obstacle (),
    per-candidate IK (K,) rad, arm-obstacle and arm-part (K,) m, ``q`` (K, n_joints); each > 0 iff
    satisfied (inf with no obstacle)."""
    dtype = T_world_object.dtype
    T_world_flange = T_world_object @ T_object_flange_at(mm, i, theta, dtype)
    T_boxes, halves = hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[i], dtype)
    n_obs = obstacle_T.shape[0]
    inf = jnp.asarray(jnp.inf, dtype=dtype)
    if n_obs:
        sep = jax.vmap(
            lambda T_o, h_o: jax.vmap(lambda T_fb, h: box_box_separation(T_world_flange @ T_fb, h, T_o, h_o))(
                T_boxes, halves
            )
        )(obstacle_T, obstacle_half)
        hand_obstacle = jnp.min(sep) - mm.clearance
    else:
        hand_obstacle = inf
    robot = mm.model.robot
    assert robot is not None
    R_wr, p_wr = T_world_root[:3, :3], T_world_root[:3, 3]
    q, _valid, ik_margin = ik_kernel(
        robot.ik_params, R_wr.T @ T_world_flange[:3, :3], R_wr.T @ (T_world_flange[:3, 3] - p_wr)
    )
    if n_obs:
        a_root, b_root = robot.link_capsules(q)
        a_w, b_w = a_root @ R_wr.T + p_wr[None, None, :], b_root @ R_wr.T + p_wr[None, None, :]

        def gap_to(T_o, h_o):
            # the segment in the obstacle's frame, against its axis-aligned box
            a_l = (a_w - T_o[None, None, :3, 3]) @ T_o[:3, :3]
            b_l = (b_w - T_o[None, None, :3, 3]) @ T_o[:3, :3]
            gaps = capsule_box_gaps(mm, a_l, b_l, jnp.zeros(3, dtype=dtype), h_o)
            return jnp.min(gaps, axis=1, initial=jnp.inf)

        arm_obstacle = jnp.min(jax.vmap(gap_to)(obstacle_T, obstacle_half), axis=0) - mm.clearance  # (K,)
    else:
        arm_obstacle = jnp.full(ik_margin.shape, inf)
    arm_part = arm_part_margin(mm, T_world_root, q, T_world_object)
    return {
        "hand_obstacle": hand_obstacle,
        "ik": ik_margin,
        "arm_obstacle": arm_obstacle,
        "arm_part": arm_part,
        "q": q,
    }


def obstacle_arrays(obstacles: tuple[Box, ...], dtype) -> tuple[Array, Array]:
    """(n_obs, 4, 4) poses and (n_obs, 3) half extents of situation boxes."""
    T = np.array([b.T_world_box for b in obstacles], dtype=np.float64).reshape(-1, 4, 4)
    half = np.array([0.5 * np.asarray(b.size) for b in obstacles], dtype=np.float64).reshape(-1, 3)
    # put on the device from the host: jnp.asarray(x, dtype) compiles a one-op kernel per process
    return jax.device_put(T.astype(jnp.dtype(dtype))), jax.device_put(half.astype(jnp.dtype(dtype)))


# --------------------------------------------------------------------------------------------------
# The reference evaluated everywhere: the oracle of the fused kernel and the benchmark's baseline.

REFERENCE_CELLS_PER_CALL = 4096  # fixed shape: one compile


def part_codes(mm: MapModel, theta: np.ndarray, dtype) -> np.ndarray:
    """(n_grasp, n_theta) uint8: hand-object / contact-area codes of every (class, ϑ) (0 = passes)."""
    ii, tt = np.meshgrid(np.arange(mm.n_grasp), theta, indexing="ij")
    ho = jax.jit(jax.vmap(lambda a, t: hand_object_margin(mm, a, t, dtype)))
    hand = np.asarray(ho(jnp.asarray(ii.ravel()), jnp.asarray(tt.ravel(), dtype=dtype))).reshape(ii.shape) > 0
    area = contact_area_margin(mm, np.asarray(theta, dtype=np.float64)) >= 0
    return np.where(~hand, HAND_OBJECT, np.where(~area, CONTACT_AREA, 0)).astype(np.uint8)


class ReferenceCells:
    """``jit(vmap(cell_codes))`` over flat cells (i, j, ϑ, φ), in calls of ``REFERENCE_CELLS_PER_CALL``."""

    def __init__(self, mm: MapModel, layout: Layout):
        self.mm, self.layout = mm, layout
        self.fn = jax.jit(
            jax.vmap(lambda a, b, t, p, lay: cell_codes(mm, lay, a, b, t, p), (0, 0, 0, 0, None))
        )

    def __call__(self, i, j, theta, phi) -> tuple[np.ndarray, np.ndarray]:
        """Codes (n,) uint8 and branches (n,) int8 of flat cells (hand-object and contact area not applied)."""
        dtype = self.layout.table_point.dtype
        n, size = len(i), REFERENCE_CELLS_PER_CALL
        codes = np.zeros(n, dtype=np.uint8)
        branch = np.full(n, -1, dtype=np.int8)
        for s in range(0, n, size):
            sl = slice(s, min(s + size, n))
            m = sl.stop - sl.start

            def pad(x, sl=sl, m=m):
                return np.concatenate([x[sl], np.repeat(x[sl][:1], size - m)])

            c, b = self.fn(
                jnp.asarray(pad(i), dtype=jnp.int32),
                jnp.asarray(pad(j), dtype=jnp.int32),
                jnp.asarray(pad(theta), dtype=dtype),
                jnp.asarray(pad(phi), dtype=dtype),
                self.layout,
            )
            codes[sl], branch[sl] = np.asarray(c)[:m], np.asarray(b)[:m]
        return codes, np.where(codes == 0, branch, -1).astype(np.int8)


def reference_map(mm: MapModel, layout: Layout, n_theta: int, n_phi: int) -> tuple[np.ndarray, np.ndarray]:
    """Every cell of the map through the reference: rejected_by (uint8) and branch (int8), (n_grasp, n_place, n_θ, n_φ)."""
    theta, phi = grid_angles(n_theta), grid_angles(n_phi)
    shape = (mm.n_grasp, mm.n_place, n_theta, n_phi)
    ii, jj, aa, bb = (x.ravel() for x in np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"))
    codes, branch = ReferenceCells(mm, layout)(ii, jj, theta[aa], phi[bb])
    part = part_codes(mm, theta, layout.table_point.dtype)[ii, aa]
    codes = np.where(part != 0, part, codes).astype(np.uint8)
    branch = np.where(codes == 0, branch, -1).astype(np.int8)
    return codes.reshape(shape), branch.reshape(shape)
