"""The fast traced kernels of the map: each constraint of `maps.reference`, hoisted and fused.

Constraints are evaluated on their own axes and broadcast: hand-object on (i, ϑ) with the part samples
that can matter, the hand against the table top per row (φ turns the part about the vertical through H,
which moves nothing up or down), and per cell only IK and the arm, with everything that does not depend
on φ computed once per row. IK limits are tested on (cos, sin) pairs (no atan2). Every verdict also
reports whether round-off could have turned it (a close call): the driver re-decides those cells through
`maps.reference`, so the fused map equals the reference cell for cell (tests/test_fast_kernel.py).
Kernels are pure functions of arrays; their static tables (`FusedTables`) are built once per model.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from regrasp_jax.kinematics.chain import chain_flange, chain_frames_of, chain_step
from regrasp_jax.kinematics.family import wrap_to_limits
from regrasp_jax.kinematics.ik import family_of
from regrasp_jax.kinematics.opw import (
    CloseCalls,
    OPWConstants,
    and_,
    chain_reach,
    joint_trig,
    opw_trig_variant,
)
from regrasp_jax.kinematics.panda import PandaTrig, panda_roundoff, panda_trig_branches, panda_trig_sample
from regrasp_jax.kinematics.terms import axis_rot, const_frame, rot_apply, rot_mul, vadd
from regrasp_jax.kinematics.ur import (
    Slacks,
    URConstants,
    ur_joint_trig,
    ur_limit_slack,
    ur_trig_shoulder,
    ur_trig_variant,
)
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps.types import ARM_PART, ARM_TABLE, IK, Layout, MapModel
from regrasp_jax.tolerances import FIXED_MARGIN_TIE, PARALLEL_EDGE_EPS, close_call_band, ik_tolerances

ROW_UNDECIDED, ROW_CLEAR, ROW_BLOCKED = 0, 1, 2


def row_frames(mm: MapModel, i, j, theta, dtype):
    """T_rest_flange (4, 4): the flange in the placement's rest frame (table top at z = 0, H at 0)."""
    R_j = jnp.asarray(mm.R_rest, dtype=dtype)[j]
    H_j = jnp.asarray(mm.H_object, dtype=dtype)[j]
    T_rest_object = jnp.concatenate(
        [jnp.concatenate([R_j, (-R_j @ H_j)[:, None]], axis=1), jnp.array([[0, 0, 0, 1]], dtype=dtype)],
        axis=0,
    )
    return T_rest_object @ ref.T_object_flange_at(mm, i, theta, dtype)


def hand_corner_table(mm: MapModel) -> np.ndarray:
    """Every hand box corner of every class, in the terms of the object frame at ϑ (float64 numpy).

    The three hand states of `maps.reference.hand_boxes` per class (closed on the part, opened, opened
    and backed off), their 8 corners each; in the hand frame of class i at ϑ ([c·u + s·v, c·v − s·u, w |
    C], ``grasps.hand_frame``) a corner at hand coordinates (x, y, z) is at P0 + cos ϑ·Pc + sin ϑ·Ps with
    P0 = C + z·w, Pc = x·u + y·v, Ps = x·v − y·u. Returns (n_grasp, 3, 3, K): P0, Pc, Ps, then the
    coordinate, of K corners.
    """
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    T_fb = np.asarray(mm.T_flange_box, dtype=np.float64)
    half = np.asarray(mm.box_half, dtype=np.float64)
    sign = np.asarray(mm.box_open_sign, dtype=np.float64)
    k, i_axis = np.asarray(mm.hand_k, dtype=np.float64), np.asarray(mm.hand_i, dtype=np.float64)
    T_hf = np.asarray(mm.T_hand_flange, dtype=np.float64)
    T_og = np.asarray(mm.T_object_grasp, dtype=np.float64)
    out = np.empty((mm.n_grasp, 3, 3, 3 * len(half) * 8))
    for g in range(mm.n_grasp):
        width = float(mm.widths[g])
        opened = min(width + 2.0 * mm.retreat, mm.max_opening)
        corners = []
        for w, back in ((width, 0.0), (opened, 0.0), (opened, mm.retreat)):
            for b in range(len(half)):
                T = T_fb[b].copy()
                T[:3, 3] += 0.5 * w * sign[b] * k - back * i_axis
                local = signs * half[b][None, :]
                corners.append(local @ T[:3, :3].T + T[:3, 3])  # flange frame
        c_flange = np.concatenate(corners)
        x, y, z = (c_flange @ T_hf[:3, :3].T + T_hf[:3, 3]).T  # hand frame
        u, v, w_, C = T_og[g, :3, 0], T_og[g, :3, 1], T_og[g, :3, 2], T_og[g, :3, 3]
        out[g, 0] = C[:, None] + w_[:, None] * z[None, :]
        out[g, 1] = u[:, None] * x[None, :] + v[:, None] * y[None, :]
        out[g, 2] = v[:, None] * x[None, :] - u[:, None] * y[None, :]
    return out


def row_hand_table(mm: MapModel, tables: FusedTables, layout: Layout, i, j, theta, band: float = 0.0):
    """Row status of the hand against the table: clear for every φ, blocked for every φ, or undecided.

    In the rest frame the table top is z = 0 and φ turns about the z axis, so the lowest hand corner and
    the widest horizontal reach of the hand around H do not depend on φ. A row whose tests come within
    ``band`` (m) of their thresholds is undecided: its cells are tested one by one, with close calls.
    """
    dtype = layout.table_point.dtype
    corners = jnp.asarray(tables.hand_corners, dtype=dtype)[i]  # (3, 3, K): P0, Pc, Ps by coordinate
    c, s = jnp.cos(theta), jnp.sin(theta)
    R_j = jnp.asarray(mm.R_rest, dtype=dtype)[j]
    H_j = jnp.asarray(mm.H_object, dtype=dtype)[j]
    # from H, in the object frame, per coordinate (K,)
    d = [corners[0, m] + c * corners[1, m] + s * corners[2, m] - H_j[m] for m in range(3)]
    x, y, z = (R_j[k, 0] * d[0] + R_j[k, 1] * d[1] + R_j[k, 2] * d[2] for k in range(3))  # rest frame
    lowest = jnp.min(z)
    reach = jnp.sqrt(jnp.max(x * x + y * y))
    H = layout.table_point
    # blocked: the lowest corner over the table top itself (not its clearance margin), at most the
    # clearance above it or below its bottom, so one axis alone puts it within the clearance (the
    # reference's SAT gap never exceeds that corner's distance to the box)
    half = 0.5 * jnp.asarray(mm.table_size, dtype=dtype)
    inside = jnp.min(
        jnp.concatenate([H[:2] - (layout.table_center - half), (layout.table_center + half) - H[:2]])
    )
    clear = lowest >= mm.clearance + band
    blocked = (
        (lowest < mm.clearance - band) & (reach <= inside - band) & (lowest + H[2] >= -mm.clearance + band)
    )
    return jnp.where(clear, ROW_CLEAR, jnp.where(blocked, ROW_BLOCKED, ROW_UNDECIDED)).astype(jnp.uint8)


_PRUNE_EPS = 1e-3  # m: a part sample this far outside a hand box's swept ring can never decide its test


_FAR = 1e3  # m: box-frame offset of padding samples (they never decide the test)


def hand_object_tables(mm: MapModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per (box, class) the part samples that can come near the closed hand box, in its own terms.

    In the grasp frame [u v w | C] of class i the hand at ϑ is Rz(ϑ)·B_b (B_b: box b in the hand frame,
    its rotation the same for every class), so a sample (x, y, z) has box coordinates
    ``loc_k = α_k(ϑ)·x + β_k(ϑ)·y + e_k`` with α_k = B_k0 cos ϑ − B_k1 sin ϑ, β_k = B_k0 sin ϑ + B_k1 cos ϑ
    (B = B_b's rotation transposed) and e_k = B_k2·z − (B·t_b)_k. Over all ϑ box b sweeps a solid of
    revolution about w inside the ring r ∈ [r_min, r_max], z ∈ [z_min, z_max] of its corners; a sample
    ``_PRUNE_EPS`` outside that ring is that far from the box at every ϑ, so its L∞ excess plus
    contact_tol exceeds the close-call band: it can decide neither the sign nor a close call, and is
    dropped (the ring's r_min: the distance from w to the box's convex footprint, via shapely).
    Returns B (n_box, 3, 3) and, per box, samples (n_box, n_grasp, P, 5) = (x, y, e_0, e_1, e_2) padded
    with far points, as float64 numpy; P is the largest count over classes and boxes.
    """
    from shapely.geometry import MultiPoint, Point

    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    pts = np.asarray(mm.object_points, dtype=np.float64)
    n_box, n_grasp = len(mm.box_half), mm.n_grasp
    rows: list[list[np.ndarray]] = [[] for _ in range(n_box)]
    B_rot = np.empty((n_box, 3, 3))
    for b in range(n_box):
        for i in range(n_grasp):
            T_fb = np.array(mm.T_flange_box[b], dtype=np.float64)
            T_fb[:3, 3] += 0.5 * mm.widths[i] * mm.box_open_sign[b] * np.asarray(mm.hand_k)
            B = np.asarray(mm.T_hand_flange, dtype=np.float64) @ T_fb  # box b in the hand frame
            B_rot[b] = B[:3, :3].T
            Tg = mm.T_object_grasp[i]
            pg = (pts - Tg[:3, 3]) @ Tg[:3, :3]  # samples in the grasp frame
            corners = (signs * mm.box_half[b]) @ B[:3, :3].T + B[:3, 3]
            r = np.hypot(pg[:, 0], pg[:, 1])
            r_max = np.hypot(corners[:, 0], corners[:, 1]).max()
            r_min = MultiPoint([tuple(c) for c in corners[:, :2]]).convex_hull.distance(Point(0.0, 0.0))
            keep = (
                (r <= r_max + _PRUNE_EPS)
                & (r >= r_min - _PRUNE_EPS)
                & (pg[:, 2] >= corners[:, 2].min() - _PRUNE_EPS)
                & (pg[:, 2] <= corners[:, 2].max() + _PRUNE_EPS)
            )
            q = pg[keep]
            d = B_rot[b] @ B[:3, 3]
            e = q[:, 2:3] * B_rot[b][None, :, 2] - d[None, :]
            rows[b].append(np.concatenate([q[:, :2], e], axis=1))
    P = max(1, max(len(x) for per_box in rows for x in per_box))
    table = np.zeros((n_box, n_grasp, P, 5))
    table[..., 2:] = _FAR
    for b in range(n_box):
        for i, x in enumerate(rows[b]):
            table[b, i, : len(x)] = x
    return B_rot, table, np.asarray(mm.box_half, dtype=np.float64)


def hand_object_verdicts(mm: MapModel, tables: FusedTables, i, cos_t, sin_t, table, dtype):
    """(1) per (class, ϑ): hand clear of the part (bool) and close call (bool), no square roots.

    ``hand_object_margin`` > 0 iff every surface sample lies outside every hand box shrunk by
    ``contact_tol``: the box SDF + tol is > 0 outside the box, and equals max_k(|x_k| − h_k) + tol inside
    it, so the L∞ form decides the same sign (a close call: within the band of zero). Samples come from
    ``hand_object_tables`` (``table`` (n_box, n_grasp, P, 5) in ``dtype``).
    """
    band = close_call_band(dtype)
    B_rot, box_half = tables.hand_object_rot, tables.box_half
    c, s = cos_t[:, None], sin_t[:, None]
    worst: Any = None
    for b in range(len(box_half)):
        tab = table[b][i]  # (n, P, 5)
        x, y = tab[..., 0], tab[..., 1]
        q: Any = None
        for kk in range(3):
            b0, b1 = float(B_rot[b, kk, 0]), float(B_rot[b, kk, 1])
            alpha = b0 * c - b1 * s
            beta = b0 * s + b1 * c
            qk = jnp.abs(alpha * x + beta * y + tab[..., 2 + kk]) - float(box_half[b, kk])
            q = qk if q is None else jnp.maximum(q, qk)
        m = jnp.min(q, axis=1)
        worst = m if worst is None else jnp.minimum(worst, m)
    margin = worst + mm.contact_tol
    return margin > 0, jnp.abs(margin) < band


def capsule_plan(robot) -> list[tuple[str, Any, Any]]:
    """How each link capsule's end points move, decided at trace time (numpy).

    ``("root", a, b)``: fixed in the robot's root frame; ``("arm", k, (a, b))``: on the frame after joint
    k ≤ 2 (it moves with the shoulder and elbow only, 2 or 4 variants); ``("flange", a, b)``: points on
    the wrist axes that no wrist joint moves (in the flange frame, the same for every branch);
    ``("wrist", k, (a, b))``: anything else, per branch.
    """
    out: list[tuple[str, Any, Any]] = []
    for c in range(robot.n_capsule):
        k = int(robot.capsule_frame[c])
        ends = (np.asarray(robot.capsule_a_local[c], float), np.asarray(robot.capsule_b_local[c], float))
        if k < 0:
            out.append(("root", ends[0], ends[1]))
            continue
        if k <= 2:
            out.append(("arm", k, ends))
            continue
        moved = [_in_flange(robot.chain, k, point) for point in ends]
        if moved[0] is not None and moved[1] is not None:
            out.append(("flange", moved[0], moved[1]))
        else:
            out.append(("wrist", k, ends))
    return out


def _in_flange(chain, k: int, point: np.ndarray) -> np.ndarray | None:
    """A point of the frame after joint k in the flange frame, if the joints after k leave it in place
    (it lies on each of their axes), else None."""
    p: Any = point.copy()
    for m in range(k + 1, len(chain.axes)):  # into the frame after joint m, if it leaves it in place
        T = np.asarray(chain.T_prev_joint[m])
        u = T[:3, :3].T @ (p - T[:3, 3])
        if np.linalg.norm(np.cross(u, np.asarray(chain.axes[m]))) > 1e-12:
            return None
        p = u
    T_last = np.asarray(chain.T_last_flange)
    return T_last[:3, :3].T @ (p - T_last[:3, 3])


def capsule_anchors(robot, plan) -> tuple[tuple[int, np.ndarray] | None, ...]:
    """Per capsule, the end of a ``"wrist"`` capsule that no wrist joint moves: (0 for a, 1 for b, its
    point in the flange frame), or None (the first such end; none for the other kinds).

    Such an end's place is the same for every candidate (T_world_flange times a constant), e.g. the
    Panda's link-6 capsule's end on the q7 axis, shared with the flange's capsule.
    """
    out: list[tuple[int, np.ndarray] | None] = []
    for entry in plan:
        anchor = None
        if entry[0] == "wrist" and not np.allclose(*entry[2]):
            for e, point in enumerate(entry[2]):
                moved = _in_flange(robot.chain, entry[1], point)
                if moved is not None:
                    anchor = (e, moved)
                    break
        out.append(anchor)
    return tuple(out)


def segment_clear(a, b, center, half, t, close=None, anchor=None):
    """Segment ab (3 arrays each) farther than t = (radius, clearance) from an axis-aligned box along some SAT axis (bool).

    The verdict of ``segment_aabb_separation(a, b, center, half) > t`` without square roots: a cross
    axis c = h × e_k separates by more than t iff |c·m| − |c|·half > 0 and its square exceeds t²|c|².
    A close call (``close``) is a verdict round-off could turn: some axis within the band of its
    threshold and none clear of it by more than the band (one such axis decides the verdict alone).
    ``anchor``: b's own face-axis verdicts, decided elsewhere (`anchor_faces`: per axis k, b beyond t
    from the box, b on its positive side; bool arrays); a face axis then separates iff a and b are on
    one side and each is beyond t (|m_k| − |h_k| is the nearer end's distance), and only a's test
    can be a close call.
    """
    band = None if close is None else close.band
    m = [0.5 * (a[k] + b[k]) - center[k] for k in range(3)]
    h = [0.5 * (b[k] - a[k]) for k in range(3)]
    ah = [jnp.abs(x) for x in h]
    clear: Any = None
    near: Any = False
    sure: Any = False
    r, clr = t
    for k in range(3):  # the same operations, in the same order, as the margin path (round-off ties)
        by_b: Any = None
        if anchor is None:
            g = ((jnp.abs(m[k]) - ah[k] - half[k]) - r) - clr
            ok = g > 0
        else:
            da = a[k] - center[k]
            g = ((jnp.abs(da) - half[k]) - r) - clr
            by_b = anchor[k] & ((da > 0) == anchor[3 + k])  # b beyond t, a on its side
            ok = by_b & (g > 0)
        clear = ok if clear is None else clear | ok
        if band is not None:
            g_near, g_sure = jnp.abs(g) < band, g > band
            if by_b is not None:  # b's part decided: a's alone can be a close call
                g_near, g_sure = by_b & g_near, by_b & g_sure
            near, sure = near | g_near, sure | g_sure
    tt = r + clr
    hh = h[0] * h[0] + h[1] * h[1] + h[2] * h[2]
    floor = (PARALLEL_EDGE_EPS**2) * jnp.maximum(hh, 1e-30)
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        # c = h × e_k has components c_i = h_j, c_j = −h_i (cyclic), 0 along k
        sq = h[i] * h[i] + h[j] * h[j]
        lhs = jnp.abs(h[j] * m[i] - h[i] * m[j]) - (ah[j] * half[i] + ah[i] * half[j])
        clear = clear | ((sq > floor) & (lhs > 0) & (lhs * lhs > (tt * tt) * sq))
        if band is not None:  # |lhs/|c| − tt| < band, squared (band: a float, or per cell)
            lo, hi = jnp.maximum(tt - band, 0.0), tt + band
            used = (sq > floor) & (lhs > 0)
            near = near | (used & (lhs * lhs > (lo * lo) * sq) & (lhs * lhs < (hi * hi) * sq))
            # an axis this far above its threshold, well clear of the parallel-axis cut-off, decides
            sure = sure | ((sq > 4.0 * floor) & (lhs > 0) & (lhs * lhs >= (hi * hi) * sq))
    if band is not None:
        flag = near & ~sure
        close.flag = flag if close.flag is False else close.flag | flag
    return clear


def point_clear(a, center, half, t, close=None):
    """A point farther than t from an axis-aligned box along one of its axes (a segment of length 0)."""
    band = None if close is None else close.band
    r, clr = t
    clear: Any = None
    near: Any = False
    sure: Any = False
    for k in range(3):
        g = ((jnp.abs(0.5 * (a[k] + a[k]) - center[k]) - half[k]) - r) - clr
        clear = g > 0 if clear is None else clear | (g > 0)
        if band is not None:
            near, sure = near | (jnp.abs(g) < band), sure | (g > band)
    if band is not None:
        flag = near & ~sure
        close.flag = flag if close.flag is False else close.flag | flag
    return clear


class RowScene:
    """What the per-cell kernels share for a block of rows (i, j, ϑ) over all φ, on (R, Φ) arrays.

    The flange in each placement's rest frame (``M``), the table box, the part's box frame, and the
    clearance tests of capsule segments against both (no square roots, with close calls).
    """

    def __init__(self, mm: MapModel, layout: Layout, i, j, theta, phi_cos, phi_sin):
        robot = mm.model.robot
        assert robot is not None
        dtype = layout.table_point.dtype
        self.mm, self.robot, self.dtype = mm, robot, dtype
        self.H = layout.table_point
        self.center, self.half = ref.table_box(layout, mm)
        self.R_wr, self.p_wr = layout.T_world_root[:3, :3], layout.T_world_root[:3, 3]
        self.M = jax.vmap(lambda a, b, t: row_frames(mm, a, b, t, dtype))(i, j, theta)[:, :3, :]  # (R, 3, 4)
        self.cphi, self.sphi = phi_cos[None, :], phi_sin[None, :]  # (1, Φ)
        # the part's box frame from the rest frame (relative to H): local = Q_j u + k_j, per row
        R_bo = jnp.asarray(mm.T_partbox_object[:3, :3], dtype=dtype)
        t_bo = jnp.asarray(mm.T_partbox_object[:3, 3], dtype=dtype)
        R_j = jnp.asarray(mm.R_rest, dtype=dtype)[j]  # (R, 3, 3)
        self.Q = jnp.einsum("km,rnm->rkn", R_bo, R_j)  # R_bo R_jᵀ
        self.kq = jnp.asarray(mm.H_object, dtype=dtype)[j] @ R_bo.T + t_bo[None, :]  # (R, 3)
        self.part_half = [float(x) for x in mm.partbox_half]
        self.clr = mm.clearance
        self.radii = [float(r) for r in robot.capsule_radii]
        R_wr, p_wr = self.R_wr, self.p_wr
        self.world: Any = (
            tuple(tuple(R_wr[a, b] for b in range(3)) for a in range(3)),
            tuple(p_wr[a] for a in range(3)),
        )
        # per capsule with an end fixed in the flange frame: that end's `anchor_faces` (set by a kernel
        # that decides them apart from the candidates)
        self.anchors: dict[int, Any] = {}

    def at_cells(self, rows, cols) -> RowScene:
        """The scene of cells (row ``rows[m]``, φ ``cols[m]``) as (m, 1) arrays: what `part_clear` and
        `table_clear` read, for a packed subset of the block's cells."""
        out = copy.copy(self)
        out.Q, out.kq = self.Q[rows], self.kq[rows]
        out.cphi, out.sphi = self.cphi[0, cols][:, None], self.sphi[0, cols][:, None]
        out.anchors = {c: x[rows, cols][:, None] for c, x in self.anchors.items()}
        return out

    def anchor_faces(self, v, t):
        """Per cell, the face-axis tests of a point fixed in the flange frame (``v``, m), as `segment_clear`
        reads an anchored end: (R, Φ, 12) bool, per axis against the table beyond t = (radius,
        clearance), per axis on the table's positive side, then the same two against the part's box."""
        M, H, cphi, sphi = self.M, self.H, self.cphi, self.sphi
        m = M[:, :, :3] @ jnp.asarray(v, dtype=self.dtype) + M[:, :, 3]  # (R, 3) in the rest frame
        x0, x1, x2 = m[:, 0, None], m[:, 1, None], m[:, 2, None]
        world = [cphi * x0 - sphi * x1 + H[0], sphi * x0 + cphi * x1 + H[1], x2 + H[2]]
        r, clr = t
        out = []
        for p, center, half in (
            (world, self.center, self.half),
            (self.rest_to_box([x0, x1, x2]), (0.0, 0.0, 0.0), self.part_half),
        ):
            d = [p[k] - center[k] for k in range(3)]
            out += [((jnp.abs(d[k]) - half[k]) - r) - clr > 0 for k in range(3)]
            out += [d[k] > 0 for k in range(3)]
        shape = (M.shape[0], cphi.shape[1])
        return jnp.stack([jnp.broadcast_to(x, shape) for x in out], axis=-1)

    def moving_capsules(self, plan):
        """(kind, frame k, end a, end b, (radius, clearance), is a point) of the capsules joints move."""
        for c, entry in enumerate(plan):
            if entry[0] in ("arm", "wrist"):
                a_l, b_l = entry[2]
                yield entry[0], entry[1], a_l, b_l, (self.radii[c], self.clr), bool(np.allclose(a_l, b_l))

    def rest_to_box(self, u):
        Q, kq = self.Q, self.kq
        return [sum(Q[:, k, m, None] * u[m] for m in range(3)) + kq[:, k, None] for k in range(3)]

    def world_to_box(self, w):
        H, cphi, sphi = self.H, self.cphi, self.sphi
        d0, d1, d2 = w[0] - H[0], w[1] - H[1], w[2] - H[2]
        return self.rest_to_box([cphi * d0 + sphi * d1, cphi * d1 - sphi * d0, d2])

    def part_clear(self, a, b, t, point: bool, close, frame: str, anchor=None):
        """Segment ab (world or rest frame terms) clear of the part's box by t = (radius, clearance);
        ``anchor``: b's `anchor_faces` (its last 6), as `segment_clear` reads them."""
        to_box = self.world_to_box if frame == "world" else self.rest_to_box
        la, lb = to_box(a), to_box(b)
        if point:
            return point_clear(la, (0.0, 0.0, 0.0), self.part_half, t, close)
        return segment_clear(la, lb, (0.0, 0.0, 0.0), self.part_half, t, close, anchor)

    def table_clear(self, a, b, t, point: bool, close, anchor=None):
        """Segment ab (world terms) clear of the table box by t = (radius, clearance); ``anchor``: b's
        `anchor_faces` (its first 6)."""
        if point:
            return point_clear(a, self.center, self.half, t, close)
        return segment_clear(a, b, self.center, self.half, t, close, anchor)

    def base_tool(self, R_root_base, p_root_base, R_tool_flange, p_tool_flange):
        """The IK base-frame tool pose per cell, (R, p) terms of (R, Φ) arrays: cos φ·P_c + sin φ·P_s + P_0.

        A' Rz(φ) N with A' = inv(T_world_root T_root_base) Trans(H) and N = M inv(T_tool_flange).
        """
        dtype, M, H = self.dtype, self.M, self.H
        Rb, pb = jnp.asarray(R_root_base, dtype=dtype), jnp.asarray(p_root_base, dtype=dtype)
        R_wb, p_wb = self.R_wr @ Rb, self.R_wr @ pb + self.p_wr
        R_A, p_A = ref.rigid_inv(R_wb, p_wb)
        p_A = p_A + R_A @ H
        R_tf_inv, p_tf_inv = ref.rigid_inv(
            jnp.asarray(R_tool_flange, dtype=dtype), jnp.asarray(p_tool_flange, dtype=dtype)
        )
        N_R = M[:, :, :3] @ R_tf_inv  # (R, 3, 3)
        N_p = M[:, :, :3] @ p_tf_inv + M[:, :, 3]
        N = jnp.concatenate([N_R, N_p[:, :, None]], axis=2)  # (R, 3, 4)
        Pc = R_A[None, :, 0:1] * N[:, None, 0, :] + R_A[None, :, 1:2] * N[:, None, 1, :]
        Ps = R_A[None, :, 1:2] * N[:, None, 0, :] - R_A[None, :, 0:1] * N[:, None, 1, :]
        P0 = (R_A[None, :, 2:3] * N[:, None, 2, :]).at[:, :, 3].add(p_A[None, :])
        T_bt = [
            [
                Pc[:, r, c, None] * self.cphi + Ps[:, r, c, None] * self.sphi + P0[:, r, c, None]
                for c in range(4)
            ]
            for r in range(3)
        ]
        return [row[:3] for row in T_bt], [row[3] for row in T_bt]

    def fixed_capsules(self, plan, band: float):
        """Capsules no branch moves (root-fixed, or on the wrist axes): clear of the table, of the part, close."""
        close = CloseCalls(band)
        fixed, fixed_part = self.fixed_tests(plan, close, close)
        return fixed, fixed_part, close.flag

    def fixed_status(self, plan, band: float | None):
        """The IK-independent capsules' (table sure, table fail, part sure, part fail) per cell (bool).

        ``band``: their close calls' (neither sure nor fail); None: none, each verdict final (in a
        float64 scene its round-off, ~1e-15 m, is the float64 reference's own).
        """
        table, part = CloseCalls(band), CloseCalls(band)
        clear_table, clear_part = (jnp.asarray(x) for x in self.fixed_tests(plan, table, part))
        shape = (self.M.shape[0], self.cphi.shape[1])
        return tuple(
            jnp.broadcast_to(x, shape) for x in (*_status(clear_table, table), *_status(clear_part, part))
        )

    def fixed_tests(self, plan, close_table: CloseCalls, close_part: CloseCalls):
        """The verdicts (table, part) of the capsules no branch moves, their close calls collected."""
        dtype, M, H, cphi, sphi = self.dtype, self.M, self.H, self.cphi, self.sphi
        R_wr, p_wr = self.R_wr, self.p_wr
        fixed: Any = True
        fixed_part: Any = True
        for c, entry in enumerate(plan):
            t = (self.radii[c], self.clr)
            kind = entry[0]
            if kind == "root":
                a_l, b_l = entry[1], entry[2]
                point = bool(np.allclose(a_l, b_l))
                a = [R_wr[r] @ jnp.asarray(a_l, dtype=dtype) + p_wr[r] for r in range(3)]
                b = [R_wr[r] @ jnp.asarray(b_l, dtype=dtype) + p_wr[r] for r in range(3)]
                fixed = fixed & self.table_clear(a, b, t, point, close_table)
                a_c = [jnp.broadcast_to(x, (1, 1)) for x in a]
                b_c = [jnp.broadcast_to(x, (1, 1)) for x in b]
                fixed_part = fixed_part & self.part_clear(a_c, b_c, t, point, close_part, "world")
            elif kind == "flange":
                ends, rest = [], []
                for v in (entry[1], entry[2]):
                    vv = jnp.asarray(v, dtype=dtype)
                    m = M[:, :, :3] @ vv + M[:, :, 3]  # (R, 3) in the rest frame
                    x0, x1, x2 = m[:, 0, None], m[:, 1, None], m[:, 2, None]
                    ends.append([cphi * x0 - sphi * x1 + H[0], sphi * x0 + cphi * x1 + H[1], x2 + H[2]])
                    rest.append([x0, x1, x2])
                point = bool(np.allclose(entry[1], entry[2]))
                fixed = fixed & self.table_clear(ends[0], ends[1], t, point, close_table)
                fixed_part = fixed_part & self.part_clear(rest[0], rest[1], t, point, close_part, "rest")
        return fixed, fixed_part


def fixed_scene(mm: MapModel, layout: Layout, i, j, theta, phi_cos, phi_sin) -> RowScene:
    """The scene in which `panda_block` decides the capsules no candidate moves, once per cell: the
    layout's precision, a margin within `FIXED_MARGIN_TIE` below 0 counted as clear (a tie, broken as
    the reference's K candidates break it)."""
    scene = RowScene(mm, layout, i, j, theta, phi_cos, phi_sin)
    scene.clr = mm.clearance - FIXED_MARGIN_TIE
    return scene


def place(frame, local):
    """A point given in a frame (R, p) of terms, in that frame's parent."""
    R, p = frame
    v: Any = tuple(float(x) for x in local)
    return vadd(rot_apply(R, v), p)


def cell_codes_of(branch_bits, n_branch: int, table_mask: int, per_variant, fixed, fixed_part, close_flag):
    """Codes (R, Φ) uint8, first feasible branch int8 and close calls from per-variant bit fields.

    ``per_variant`` (V, R, Φ) uint8: bit 2 some IK branch, bit 3 a close call, ``table_mask`` the bits of
    branches clear of the table; ``branch_bits(b)`` → (variant, bit) holding branch b's feasibility.
    """
    v = [per_variant[k] for k in range(per_variant.shape[0])]
    any_ik = functools.reduce(jnp.logical_or, [(x & 4) > 0 for x in v])
    any_table = functools.reduce(jnp.logical_or, [(x & table_mask) > 0 for x in v]) & fixed
    flag = functools.reduce(jnp.logical_or, [(x & 8) > 0 for x in v])
    if close_flag is not False:
        flag = flag | close_flag
    branch = jnp.full(any_ik.shape, -1, dtype=jnp.int8)
    for b_idx in reversed(range(n_branch)):  # the first feasible branch in the IK kernel's order
        var, bit = branch_bits(b_idx)
        branch = jnp.where((v[var] & bit) > 0, jnp.int8(b_idx), branch)
    any_arm = (branch >= 0) & fixed & fixed_part
    code = jnp.where(
        ~any_ik,
        jnp.uint8(IK),
        jnp.where(~any_table, jnp.uint8(ARM_TABLE), jnp.where(~any_arm, jnp.uint8(ARM_PART), jnp.uint8(0))),
    )
    flag = jnp.broadcast_to(flag, code.shape)
    return code, jnp.where(code == 0, branch, jnp.int8(-1)), flag


def cells(mm: MapModel, tables: FusedTables, layout: Layout, i, j, theta, phi_cos, phi_sin, decide=None):
    """Codes (n_row, n_phi) uint8, branches int8 and close calls (bool) of rows over all φ: IK, arm-table, arm-part.

    Everything that does not depend on φ is computed once per row: the flange in the placement's rest
    frame M, and the OPW base-frame tool pose as cos φ·P_c + sin φ·P_s + P_0. IK limits are tested on
    (cos, sin) pairs (``kinematics.opw.opw_trig``); link capsules that only the shoulder and elbow move are placed
    once per (shoulder, elbow) pair, wrist points that no wrist joint moves once per cell. ``decide``: the
    precision whose verdicts these are (default: the layout's); computing in a coarser one, the
    thresholds are ``decide``'s and the close calls its band's (`maps.driver.fast_precision`).
    """
    dtype = layout.table_point.dtype
    decide = dtype if decide is None else decide
    # a wrist within the computing precision's resolution of its singularity cannot be told from one
    sing_eps, resolve = ik_tolerances(decide)[2], ik_tolerances(dtype)[2]
    sc = RowScene(mm, layout, i, j, theta, phi_cos, phi_sin)
    robot = sc.robot
    K = tables.opw
    assert K is not None, "the fused kernel is for OPW arms; the driver sends others to the reference"
    plan = tables.capsules
    R_terms, p_terms = sc.base_tool(K.R_root_base, K.p_root_base, K.R_tool_flange, K.p_tool_flange)
    # An arm whose URDF misses its closed form by round-off: verdicts within that (×10, for the
    # angles it turns into) of a threshold go to the reference, which polishes on the URDF's chain.
    band = max(close_call_band(dtype), 10.0 * robot.ik_params.model_error)

    def variant(se):
        """IK and the arm's capsules for shoulder se >> 1, elbow se & 1: both wrist branches."""
        sigma = 1.0 - 2.0 * (se >> 1).astype(dtype)
        e = 1.0 - 2.0 * (se & 1).astype(dtype)
        res = opw_trig_variant(K, R_terms, p_terms, dtype, sigma, e, band, sing_eps, resolve)
        close = CloseCalls(band)
        close.flag = res["close"]
        valid, trig = res["valid"], res["trig"]
        arm_frames: list[Any] = []  # (R, p) in the world after joints 0, 1, 2 (no wrist flip moves them)
        wrist_frames: list[list[Any]] = [[], []]  # after joints 3, 4, 5, per wrist flip

        def step(prev, kk: int, wr: int):
            R, p = prev
            Rc, pc = const_frame(np.asarray(robot.chain.T_prev_joint[kk]))
            p = vadd(rot_apply(R, pc), p)
            R = rot_mul(R, Rc)
            cq, sq_ = joint_trig(K, kk, *trig[wr][kk])
            return rot_mul(R, axis_rot(robot.chain.axes[kk], cq, sq_)), p

        def frame(wr: int, k: int):
            while len(arm_frames) <= min(k, 2):
                arm_frames.append(step(arm_frames[-1] if arm_frames else sc.world, len(arm_frames), 0))
            if k <= 2:
                return arm_frames[k]
            out = wrist_frames[wr]
            while len(out) <= k - 3:
                out.append(step(out[-1] if out else arm_frames[2], 3 + len(out), wr))
            return out[k - 3]

        ok_w = [jnp.broadcast_to(v, R_terms[0][0].shape) for v in valid]
        arm_w = list(ok_w)
        part_w: list[Any] = [True, True]
        for kind, k_frame, a_l, b_l, t, point in sc.moving_capsules(plan):
            for wr in range(2) if kind == "wrist" else (0,):
                fr = frame(wr, k_frame)
                a_w, b_w = place(fr, a_l), place(fr, b_l)
                ok = sc.table_clear(a_w, b_w, t, point, close)
                ok_part = sc.part_clear(a_w, b_w, t, point, close, "world")
                targets = (wr,) if kind == "wrist" else (0, 1)
                for w in targets:
                    arm_w[w] = arm_w[w] & ok
                    part_w[w] = part_w[w] & ok_part
        both = [arm_w[w] & part_w[w] for w in range(2)]
        # one uint8 per cell (stacking per-branch arrays would make XLA recompute their shared terms):
        # bit 0, 1: wrist flip 0, 1 feasible; bit 2: some IK branch; bit 3: a close call;
        # bit 4, 5: wrist flip 0, 1 clear of the table (the part aside)
        bits = (
            both[0].astype(jnp.uint8)
            | (both[1].astype(jnp.uint8) << 1)
            | ((ok_w[0] | ok_w[1]).astype(jnp.uint8) << 2)
            | (arm_w[0].astype(jnp.uint8) << 4)
            | (arm_w[1].astype(jnp.uint8) << 5)
        )
        if close.flag is not False:
            bits = bits | (jnp.broadcast_to(close.flag, bits.shape).astype(jnp.uint8) << 3)
        return bits

    # one traced copy of the IK and the moving capsules serves all four variants (a loop in the
    # program, not four unrolled copies: half the compile time at the same speed)
    per_variant = jax.lax.map(variant, jnp.arange(4, dtype=jnp.int32))  # (4, R, Φ), 2·shoulder + elbow
    fixed, fixed_part, flag = sc.fixed_capsules(plan, band)
    # branch 4·wrist + 2·shoulder + elbow: variant 2·shoulder + elbow, bit of its wrist flip
    return cell_codes_of(lambda b: (b & 3, 1 << (b >> 2)), 8, 48, per_variant, fixed, fixed_part, flag)


# A wrist this near its singularity turns round-off into larger angle errors (the closed form's
# angles about it divide by sin θ5): such a cell is a close call, left to the reference.
WRIST_RESOLVE_F64 = 1e-6


def cells_by_branch(mm: MapModel, tables: FusedTables, layout: Layout, i, j, theta, phi_cos, phi_sin):
    """`cells` for a closed-form family with an elementwise solver (``IKFamily.branch_terms``, e.g. UR).

    Per branch, over the whole block of cells: the closed form's angles, the URDF joints wrapped into
    their limits, the validity rule of ``kinematics.family.finish`` (reach and joint slack > 0, FK(q) =
    T within the IK tolerances, the FK on the chain's terms), and the moving capsules from the same
    frames. Every slack within the close-call band of its threshold, and a wrist within
    ``WRIST_RESOLVE_F64`` of its singularity, is a close call for the reference.
    """
    dtype = layout.table_point.dtype
    sc = RowScene(mm, layout, i, j, theta, phi_cos, phi_sin)
    robot = sc.robot
    P = robot.ik_params
    solve = family_of(P).branch_terms
    assert solve is not None and tables.opw is None
    chain, plan = robot.chain, tables.capsules
    R_bt, p_bt = sc.base_tool(P.R_root_base, P.p_root_base, P.R_tool_flange, P.p_tool_flange)
    pos_tol, rot_tol, _ = ik_tolerances(dtype)
    band = max(close_call_band(dtype), 10.0 * P.model_error)
    lo, hi = np.asarray(P.lower, dtype=np.float64), np.asarray(P.upper, dtype=np.float64)
    signs = np.asarray(P.signs, dtype=np.float64)
    # the target in the root frame: T_root_base T_base_tool T_tool_flange, as terms
    Rb, pb = const_frame(np.concatenate([np.asarray(P.R_root_base), np.asarray(P.p_root_base)[:, None]], 1))
    Rt, pt = const_frame(
        np.concatenate([np.asarray(P.R_tool_flange), np.asarray(P.p_tool_flange)[:, None]], 1)
    )
    R_bt_t: Any = tuple(tuple(x) for x in R_bt)
    R_rf = rot_mul(rot_mul(Rb, R_bt_t), Rt)
    p_rf = vadd(rot_apply(Rb, vadd(rot_apply(R_bt_t, pt), tuple(p_bt))), pb)

    def variant(b):
        """Branch b's IK verdict, its capsules' clearance of the table and the part, close calls."""
        br = solve(P, R_bt, p_bt, b, dtype)
        close = CloseCalls(band)
        q = [wrap_to_limits(signs[k] * br["theta"][k], lo[k], hi[k]) for k in range(6)]
        joint = [jnp.minimum(q[k] - lo[k], hi[k] - q[k]) for k in range(6)]
        margin = functools.reduce(jnp.minimum, joint, br["reach"] / P.reach_scale)
        finite = functools.reduce(jnp.logical_and, [jnp.isfinite(x) for x in q]) & jnp.isfinite(margin)
        frames = chain_frames_of(chain, [(jnp.cos(x), jnp.sin(x)) for x in q])  # root frame, then flange
        ok = close.slack(margin) & finite
        if not P.polish:  # a polished arm's FK(q) = T holds by the reference's polish, not here
            R_f, p_f = frames[6]
            ep = functools.reduce(jnp.maximum, [jnp.abs(p_f[a] - p_rf[a]) for a in range(3)])
            er = functools.reduce(
                jnp.maximum, [jnp.abs(R_f[a][c] - R_rf[a][c]) for a in range(3) for c in range(3)]
            )
            ok = ok & close.slack(pos_tol - ep) & close.slack(rot_tol - er)
        near_sing = br["sin_wrist"] < WRIST_RESOLVE_F64
        close.flag = close.flag | near_sing
        arm = ok
        part: Any = True
        to_world = lambda x: vadd(rot_apply(sc.world[0], x), sc.world[1])  # noqa: E731
        for _, k_frame, a_l, b_l, t, point in sc.moving_capsules(plan):
            a_w, b_w = to_world(place(frames[k_frame], a_l)), to_world(place(frames[k_frame], b_l))
            arm = arm & sc.table_clear(a_w, b_w, t, point, close)
            part = part & sc.part_clear(a_w, b_w, t, point, close, "world")
        # bit 0: feasible; bit 2: IK; bit 3: a close call; bit 4: clear of the table (the part aside)
        bits = (
            (arm & part).astype(jnp.uint8)
            | (ok.astype(jnp.uint8) << 2)
            | (jnp.broadcast_to(close.flag, ok.shape).astype(jnp.uint8) << 3)
            | (arm.astype(jnp.uint8) << 4)
        )
        return jnp.broadcast_to(bits, R_bt[0][0].shape)

    n_branch = family_of(P).n_branch
    per_variant = jax.lax.map(variant, jnp.arange(n_branch, dtype=jnp.int32))  # (n_branch, R, Φ)
    fixed, fixed_part, flag = sc.fixed_capsules(plan, band)
    return cell_codes_of(lambda b: (b, 1), n_branch, 16, per_variant, fixed, fixed_part, flag)


def _status(ok, close: CloseCalls):
    """(sure pass, sure fail) of a test's verdict and its close call (neither: a close call)."""
    if close.flag is False:
        return ok, ~ok
    return ok & ~close.flag, ~ok & ~close.flag


# Cells a Panda sub-block holds: its candidates' IK work is skipped where none needs it, its arm work
# runs on the cells that need it (`PANDA_ARM_PACK`). 72 x 72 demo map, warm, one process each, same
# load: 512 and 1024 cells 1.27 and 1.36 s (close calls included); 128 cells, no packing, 2.4 s.
PANDA_BLOCK_CELLS = 512


# Cells of a Panda sub-block whose arm (FK and capsules) runs at once: only those still open that may
# pass a (sample, variant)'s IK, packed. On the 36 x 36 demo map those are ~6 % of a block's cells, 17 %
# of the cells a whole one-row block's arm ran on; 16 and 64 were no faster than 32.
PANDA_ARM_PACK = 32


def cells_panda(mm: MapModel, tables: FusedTables, layout: Layout, i, j, theta, phi_cos, phi_sin, fast=None):
    """`cells` for the Panda family (`kinematics.panda`): K = 8 n_r candidates per cell, first feasible first.

    The rows go in sub-blocks of about `PANDA_BLOCK_CELLS` cells (a loop: `panda_block`), each over all
    φ; codes (n_row, n_phi) uint8, branches int8 (the candidate's index 8 sample + branch), close calls.
    ``fast``: the precision the candidates' tests compute in (default: the layout's), their close calls
    those of its band and round-off; the capsules no candidate moves (`capsule_plan`'s root and flange
    kinds) are decided once per cell in the layout's own precision, finally where it is float64.
    """
    n_row, n_phi = i.shape[0], phi_cos.shape[0]
    rows = max(1, min(n_row, PANDA_BLOCK_CELLS // max(n_phi, 1)))
    n_grp = -(-n_row // rows)
    pad = n_grp * rows - n_row

    def grouped(x):
        x = jnp.concatenate([x, jnp.broadcast_to(x[:1], (pad,))]) if pad else x
        return x.reshape(n_grp, rows)

    def one(args):
        a, b, t = args
        return panda_block(mm, tables, layout, a, b, t, phi_cos, phi_sin, fast)

    code, branch, flag = jax.lax.map(one, (grouped(i), grouped(j), grouped(theta)))
    return tuple(x.reshape(n_grp * rows, n_phi)[:n_row] for x in (code, branch, flag))


def panda_block(mm: MapModel, tables: FusedTables, layout: Layout, i, j, theta, phi_cos, phi_sin, fast=None):
    """`cells_panda` on one sub-block of rows over all φ (``fast``: as there).

    Per q7 sample (a scan over the n_r samples, so that no (cells x K) array is made): `panda_trig_sample`
    once, then per elbow and wrist branch `panda_trig_branches` (both shoulders: q4-q6, and the link
    frames from joint 3 on, are theirs in common) and its limit, reach and wrist tests in their (cos,
    sin) form; only on the cells of the block that may pass them and have no sure candidate yet,
    packed `PANDA_ARM_PACK` at a time, FK on the chain's terms and the moving capsules. An elbow
    branch whose acos argument is outside its `PandaTrig.elbow_args` in every cell is skipped; one
    outside them for every target is not traced.
    Each test of a candidate is a sure pass, a sure fail or a close call (within the band plus the
    solver's round-off `panda_roundoff` / cond² of its threshold); the cell is a close call only where
    one could change its code or its first feasible candidate. The capsules no candidate moves are
    tested first, once per cell: a cell they keep off the table needs only some candidate's IK.
    """
    own = layout.table_point.dtype
    dtype = jnp.dtype(own if fast is None else fast)
    plan = tables.capsules
    if dtype != jnp.dtype(own):
        # their poses are T_world_flange times constants: in float64 their round-off is ~1e-15 m, the
        # float64 reference's own (which places them by each candidate's FK), so their verdicts are
        # final, not close calls; the candidates' tests run in the fast precision
        exact = fixed_scene(mm, layout, i, j, theta, phi_cos, phi_sin)
        fixed_st = exact.fixed_status(plan, None)
        # so are the face-axis tests of a moving capsule's end that no wrist joint moves: the link-6
        # capsule's end on the q7 axis (the flange capsule's end) is as near the table as it
        anchored = {
            c: (anchor[0], exact.anchor_faces(anchor[1], (exact.radii[c], exact.clr)))
            for c, anchor in enumerate(capsule_anchors(exact.robot, plan))
            if anchor is not None
        }
        layout = Layout(
            layout.table_point.astype(dtype),
            layout.table_center.astype(dtype),
            layout.T_world_root.astype(dtype),
        )
        theta, phi_cos, phi_sin = (x.astype(dtype) for x in (theta, phi_cos, phi_sin))
    sc = RowScene(mm, layout, i, j, theta, phi_cos, phi_sin)
    if dtype == jnp.dtype(own):
        fixed_st = sc.fixed_status(plan, close_call_band(dtype))
        anchored = {}
    flip = {c: e == 0 for c, (e, _) in anchored.items()}  # the anchored end goes second (b)
    sc.anchors = {c: x for c, (_, x) in anchored.items()}
    robot = sc.robot
    P = robot.ik_params
    chain = robot.chain
    # cells whose fixed capsules surely fail the table need no candidate's arm (only whether some
    # candidate passes IK); those they surely keep clear of it but not of the part, only the table's
    no_arm = fixed_st[1]
    no_part = fixed_st[0] & fixed_st[3]
    K = PandaTrig.of(P)
    assert not P.polish, "a polished Panda model maps through the reference (`maps.driver.cells_kind`)"
    eye, zero = np.eye(3), np.zeros(3)
    R_t, p_t = sc.base_tool(eye, zero, eye, zero)  # the Panda's IK frame is its root, its tool the flange
    shape = R_t[0][0].shape
    band = close_call_band(dtype)
    roundoff = panda_roundoff(dtype)
    # a capsule end moves by at most its distance to each of joints 1-6 times that joint's error
    lever = 6.0 * chain_reach(chain)
    samples = jnp.asarray(np.concatenate([K.c7[:, None], K.s7[:, None], K.x7, K.n7], axis=1), dtype=dtype)
    # the moving capsules, with their index (an anchored one's fixed end second)
    moving = [c for c, entry in enumerate(plan) if entry[0] in ("arm", "wrist")]
    caps = [
        (c, k, *((b, a) if flip.get(c) else (a, b)), t, point)
        for c, (_, k, a, b, t, point) in zip(moving, sc.moving_capsules(plan), strict=True)
    ]
    zeros8 = jnp.zeros(shape, dtype=jnp.uint8)
    # the target in the world, for FK on world frames (once per cell, not per candidate)
    R_wt, p_wt = rot_mul(sc.world[0], R_t), vadd(rot_apply(sc.world[0], p_t), sc.world[1])

    def world_frames(trig, n: int):
        """`chain_frames_of`'s frames after the first n joints (and the flange, for n = 7), in the world:
        the capsules' ends are then placed without a move out of the root frame each."""
        frame, out = sc.world, []
        for k in range(n):
            frame = chain_step(chain, k, frame, *trig[k])
            out.append(frame)
        if n == len(chain.axes):
            out.append(chain_flange(chain, frame))
        return out

    def capsule_status(scene, frame, c, a_l, b_l, t, point, tol):
        a_w, b_w = place(frame, a_l), place(frame, b_l)
        table, part = CloseCalls(tol), CloseCalls(tol)
        bits = scene.anchors.get(c)
        at_table, at_part = (
            (None, None) if bits is None else ([bits[..., k] for k in ks] for ks in (range(6), range(6, 12)))
        )
        return (
            _status(scene.table_clear(a_w, b_w, t, point, table, at_table), table),
            _status(scene.part_clear(a_w, b_w, t, point, part, "world", at_part), part),
        )

    def arm_status(scene, cells, trig, tol_m, c7, s7, R_wt, p_wt):
        """Per shoulder: FK beyond round-off (bool), table (sure, fail), part (sure, fail), on the
        ``cells``-shaped arrays of ``scene`` (the block's, or a packed subset's)."""
        frames = world_frames([*trig[0], (c7, s7)], len(chain.axes))
        own = [frames[:2], world_frames(trig[1], 2)]
        # FK(q) = T holds by construction; a pose error beyond the round-off is a degenerate target (a
        # set of measure zero) that the reference decides
        R_f, p_f = frames[7]
        ep = functools.reduce(jnp.maximum, [jnp.abs(p_f[a] - p_wt[a]) for a in range(3)])
        er = functools.reduce(
            jnp.maximum, [jnp.abs(R_f[a][c] - R_wt[a][c]) for a in range(3) for c in range(3)]
        )
        fk_odd = ~(jnp.maximum(ep, er) <= 10.0 * tol_m)
        sure, fail = jnp.ones(cells, bool), jnp.zeros(cells, bool)
        per_sh: list[list[Any]] = [[sure, fail, sure, fail] for _ in range(2)]  # table (sure, fail), part
        for c, k_frame, a_l, b_l, t, point in caps:
            # frames from joint 3 on are both shoulders' (Rot1 Rot2 Rot3 = Q either way)
            shared = (
                capsule_status(scene, frames[k_frame], c, a_l, b_l, t, point, tol_m) if k_frame >= 2 else None
            )
            for sh in range(2):
                ((ty, tn), (py, pn)) = shared or capsule_status(
                    scene, own[sh][k_frame], c, a_l, b_l, t, point, tol_m
                )
                ty0, tn0, py0, pn0 = per_sh[sh]
                per_sh[sh] = [ty0 & ty, tn0 | tn, py0 & py, pn0 | pn]
        return tuple(
            jnp.broadcast_to(x, cells) for x in (fk_odd, *(x for sh in range(2) for x in per_sh[sh]))
        )

    n_cell = shape[0] * shape[1]
    pack = min(n_cell, PANDA_ARM_PACK)
    skipped = (jnp.zeros(shape, bool),) + (jnp.zeros(shape, bool), jnp.ones(shape, bool)) * 4

    def arm_where(may, trig, tol_m, c7, s7):
        """`arm_status` of the cells ``may`` holds, ``pack`` at a time (a loop: one traced copy); the
        others get no arm (a sure fail): their verdicts are decided already, or they fail IK for sure."""

        def pick(at, x):
            return jnp.broadcast_to(x, shape).reshape(-1)[at].reshape(pack, 1)

        def body(state):
            left, acc = state
            idx = jnp.nonzero(left, size=pack, fill_value=n_cell)[0]
            at = jnp.minimum(idx, n_cell - 1)  # the fill's lanes compute some cell; their writes drop
            scene = sc.at_cells(at // shape[1], at % shape[1])
            sub = jax.tree.map(functools.partial(pick, at), (trig, tol_m, R_wt, p_wt))
            out = arm_status(scene, (pack, 1), sub[0], sub[1], c7, s7, sub[2], sub[3])
            acc = tuple(
                base.at[idx].set(x.reshape(-1), mode="drop") for base, x in zip(acc, out, strict=True)
            )
            return left.at[idx].set(False, mode="drop"), acc

        init = (may.reshape(-1), tuple(x.reshape(-1) for x in skipped))
        _, acc = jax.lax.while_loop(lambda st: jnp.any(st[0]), body, init)
        return tuple(x.reshape(shape) for x in acc)

    def variant_bits(pre, v, c7, s7, open_):
        """Six uint8 bit fields of variant v = 2 elbow + wrist (bit 2 v + shoulder): IK, IK and table,
        feasible; each sure, then close. ``open_``: the cells whose verdict is still open."""
        elbow, wrist = v >> 1, v & 1
        br = panda_trig_branches(K, pre, elbow, wrist)
        cond = jnp.maximum(br["cond"], 1e-3)
        err = roundoff / (cond * cond)
        tol, tol_m = band + err, band + lever * err
        sa = jnp.maximum(pre["sin_acos"], 1e-3)
        tol_w = band + roundoff / (sa * sa)
        ik = []
        for sh in range(2):
            # each test within its own round-off: the reach reads |W_t − S| only, step 3's test q4 and
            # the target's axes, the limits every angle (a test alone fails a candidate for sure)
            g: list[tuple[Any, Any]] = [(x, tol) for x in br["limits"][sh]]
            g += [(br["wrist_g"], tol_w), (pre["reach"], band)]
            ik.append(
                (
                    functools.reduce(jnp.logical_and, [x > t for x, t in g]),
                    functools.reduce(jnp.logical_or, [x < -t for x, t in g]),
                )
            )
        # the arm only where a cell still open may pass IK (elsewhere its candidates fail, or do not
        # matter): a block mostly decided, or out of this branch's reach, skips it
        may = open_ & ~no_arm & ~(ik[0][1] & ik[1][1])
        arm = arm_where(may, br["trig"], tol_m, c7, s7)
        fk_odd = arm[0]
        acc = [zeros8] * 6
        for sh in range(2):
            ty, tn, py, pn = arm[1 + 4 * sh : 5 + 4 * sh]
            ik_y, ik_n = ik[sh][0] & ~fk_odd, ik[sh][1]
            a_y, a_n = ik_y & ty, ik_n | tn
            f_y, f_n = a_y & py, a_n | pn
            bit = (2 * v + sh).astype(jnp.uint8)
            fields = (ik_y, ~ik_y & ~ik_n, a_y, ~a_y & ~a_n, f_y, ~f_y & ~f_n)
            acc = [
                x | (jnp.broadcast_to(f, shape).astype(jnp.uint8) << bit)
                for x, f in zip(acc, fields, strict=True)
            ]
        return tuple(acc)

    # per elbow: the acos arguments that can put its q4 inside the limits (none: never traced)
    spans = [(-2.0, 2.0) if sp is None else sp for sp in K.elbow_args]
    variants = jnp.asarray([v for v in range(4) if K.elbow_args[v >> 1] is not None], dtype=jnp.int32)

    def sample_bits(s, open_):
        row = samples[s]
        c7, s7 = row[0], row[1]
        pre = panda_trig_sample(
            K, R_t, p_t, c7, s7, [row[2 + m] for m in range(3)], [row[5 + m] for m in range(3)]
        )
        # outside an elbow's span by more than the argument's round-off, its q4 is surely outside the
        # limits: a block where no open cell is inside it skips that elbow's work (a decided cell's
        # later candidates change nothing, `step`)
        pad = 1e-3
        need = jnp.stack(
            [jnp.any(open_ & (pre["arg"] >= lo - pad) & (pre["arg"] <= hi + pad)) for lo, hi in spans]
        )

        def one(v):
            return jax.lax.cond(
                need[v >> 1], lambda: variant_bits(pre, v, c7, s7, open_), lambda: (zeros8,) * 6
            )

        # one traced copy of the branch's work serves the variants (a loop, not unrolled copies)
        per = jax.lax.map(one, variants)  # 6 x (V, R, Φ)
        return [functools.reduce(jnp.bitwise_or, [f[m] for m in range(variants.shape[0])]) for f in per]

    def step(carry, s):
        found, best, m_before, ik_y, ik_m, a_y, a_m = carry
        # a cell is decided once it has a sure candidate, or a close one before any sure one; the
        # others need every candidate's IK and arm verdicts (which test fails first)
        open_ = ~found & ~m_before & ~(no_arm & ik_y) & ~(no_part & a_y)
        bik_y, bik_m, ba_y, ba_m, bf_y, bf_m = jax.lax.cond(
            jnp.any(open_), lambda: tuple(sample_bits(s, open_)), lambda: (zeros8,) * 6
        )
        low = bf_y & (~bf_y + jnp.uint8(1))  # the lowest sure-feasible candidate's bit (0: none)
        below = low - jnp.uint8(1)  # the bits under it (all of them where there is none)
        new = ~found & (bf_y != 0)
        index = (8 * s).astype(jnp.int8) + jax.lax.population_count(below).astype(jnp.int8)
        best = jnp.where(new, index, best)
        m_before = m_before | (~found & ((bf_m & below) != 0))
        carry = (
            found | (bf_y != 0),
            best,
            m_before,
            ik_y | (bik_y != 0),
            ik_m | (bik_m != 0),
            a_y | (ba_y != 0),
            a_m | (ba_m != 0),
        )
        return carry, None

    no = jnp.zeros(shape, bool)
    init = (no, jnp.full(shape, -1, jnp.int8), no, no, no, no, no)
    (found, best, m_before, ik_y, ik_m, a_y, a_m), _ = jax.lax.scan(step, init, jnp.arange(K.c7.shape[0]))
    ty_f, py_f = fixed_st[0], fixed_st[2]
    ik_close, table_close = ~ik_y & ik_m, ~a_y & a_m
    # close: where the fixed capsules fail the table surely, only whether some candidate passes IK;
    # where they clear it and fail the part surely, that and whether some candidate clears the table;
    # elsewhere a candidate before the first sure one might pass, or none passes for sure and which
    # test fails first is not sure, or a fixed capsule's own verdict is
    flag = jnp.where(
        no_arm,
        ik_close,
        jnp.where(
            no_part,
            ik_close | table_close,
            m_before | (~found & (ik_close | table_close)) | ~(ty_f & py_f),
        ),
    )
    branch = jnp.where(found, best, jnp.int8(-1))
    fixed, fixed_part = ~no_arm, ~fixed_st[3]  # the sure fails (a close call's code is the reference's)
    any_table = a_y & fixed
    any_arm = found & fixed & fixed_part
    code = jnp.where(
        ~ik_y,
        jnp.uint8(IK),
        jnp.where(~any_table, jnp.uint8(ARM_TABLE), jnp.where(~any_arm, jnp.uint8(ARM_PART), jnp.uint8(0))),
    )
    return code, jnp.where(code == 0, branch, jnp.int8(-1)), jnp.broadcast_to(flag, code.shape)


def hand_table_verdicts(mm: MapModel, layout: Layout, i, j, theta, phi_cos, phi_sin):
    """(R, Φ) hand clear of the table (bool) and close call (bool), per cell, for undecided rows."""
    dtype = layout.table_point.dtype
    band = close_call_band(dtype)
    center, half = ref.table_box(layout, mm)
    M = jax.vmap(lambda a, b, t: row_frames(mm, a, b, t, dtype))(i, j, theta)[:, :3, :]  # (R, 3, 4)
    sep = hand_table_cells(mm, layout, M, i, phi_cos[None, :], phi_sin[None, :], center, half)
    return sep > 0, jnp.abs(sep) < band


def hand_table_cells(mm: MapModel, layout: Layout, M, i, cphi, sphi, center, half):
    """(R, Φ) hand-table SAT margin, m, > 0 iff clear (rows the row test left open).

    ``sdf.box_box_separation`` of every hand box against the table, minus the clearance (as
    `maps.reference.cell_margins`; inflating the table instead would add the clearance times Σ|n_k| on
    a tilted axis n), written out per cell on (R, Φ) arrays: each box's pose in the rest frame once per
    row, turned by φ per cell; the 15 SAT axes of a box and an axis-aligned box in closed form (no
    batched 4x4 products).
    """
    dtype = layout.table_point.dtype
    H = layout.table_point
    T_boxes, halves = jax.vmap(lambda a: ref.hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[a], dtype))(i)
    R_fb, t_fb = T_boxes[:, :, :3, :3], T_boxes[:, :, :3, 3]  # (R, B, 3, 3), (R, B, 3)
    R_rest = jnp.einsum("rij,rbjk->rbik", M[:, :, :3], R_fb)  # box axes in the rest frame (columns)
    c_rest = jnp.einsum("rij,rbj->rbi", M[:, :, :3], t_fb) + M[:, None, :, 3]
    ht = [half[k] for k in range(3)]
    worst: Any = None
    for bx in range(T_boxes.shape[1]):
        h = [halves[:, bx, k, None] for k in range(3)]  # (R, 1)

        def turn(x, y, z):  # Rz(φ) of a rest-frame vector given per row: (R, Φ) components
            return [
                cphi * x - sphi * y,
                sphi * x + cphi * y,
                jnp.broadcast_to(z, (x.shape[0], cphi.shape[1])),
            ]

        u = [turn(*(R_rest[:, bx, r, m, None] for r in range(3))) for m in range(3)]  # u[m][k]
        cb = turn(*(c_rest[:, bx, r, None] for r in range(3)))
        d = [center[k] - (cb[k] + H[k]) for k in range(3)]
        gaps = []
        for m in range(3):  # box axes
            n = u[m]
            norm = jnp.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
            nd = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / norm
            r_a = sum(jnp.abs(n[0] * u[l_][0] + n[1] * u[l_][1] + n[2] * u[l_][2]) * h[l_] for l_ in range(3))
            r_b = sum(jnp.abs(n[k]) * ht[k] for k in range(3))
            gaps.append(jnp.abs(nd) - r_a / norm - r_b / norm)
        for k in range(3):  # table axes
            r_a = sum(jnp.abs(u[l_][k]) * h[l_] for l_ in range(3))
            gaps.append(jnp.abs(d[k]) - r_a - ht[k])
        for m in range(3):  # cross axes u_m × e_k: components (u_m[k+1], −u_m[k+2]) cyclic, 0 along k
            for k in range(3):
                p, q = (k + 1) % 3, (k + 2) % 3
                n = [None, None, None]
                n[k], n[p], n[q] = 0.0, u[m][q], -u[m][p]
                sq = u[m][q] * u[m][q] + u[m][p] * u[m][p]
                ok = sq > PARALLEL_EDGE_EPS**2
                norm = jnp.sqrt(jnp.where(ok, sq, 1.0))
                nd = n[p] * d[p] + n[q] * d[q]
                r_a = sum(jnp.abs(n[p] * u[l_][p] + n[q] * u[l_][q]) * h[l_] for l_ in range(3))
                r_b = jnp.abs(n[p]) * ht[p] + jnp.abs(n[q]) * ht[q]
                gaps.append(jnp.where(ok, (jnp.abs(nd) - r_a - r_b) / norm, -jnp.inf))
        sep = functools.reduce(jnp.maximum, gaps)
        worst = sep if worst is None else jnp.minimum(worst, sep)
    return worst - mm.clearance


@dataclass(frozen=True, eq=False)
class FusedTables:
    """Static tables of the fused kernels for one model, built once (numpy and Python floats).

    ``opw``: the arm's OPW constants (None for another IK family: its maps use the reference kernel);
    ``capsules``: how each link capsule moves (`capsule_plan`); ``hand_object``: `hand_object_tables`;
    ``hand_corners``: `hand_corner_table`; ``ur``: a UR arm's constants (`cells_ur`).
    """

    opw: OPWConstants | None
    capsules: tuple[tuple[str, Any, Any], ...]
    hand_object_rot: np.ndarray  # (n_box, 3, 3)
    hand_object_samples: np.ndarray  # (n_box, n_grasp, P, 5)
    box_half: np.ndarray  # (n_box, 3)
    hand_corners: np.ndarray  # (n_grasp, 3, 3, K): `hand_corner_table`
    ur: URConstants | None = None  # a UR arm's constants (`cells_ur`); None for another family


def fused_tables(mm: MapModel) -> FusedTables:
    """The fused kernels' tables of ``mm``."""
    robot = mm.model.robot
    assert robot is not None
    rot, samples, half = hand_object_tables(mm)
    opw = OPWConstants.of(robot.ik_params) if robot.is_opw else None
    ur = URConstants.of(robot.ik_params) if robot.ik_params.family == "ur" else None
    return FusedTables(opw, tuple(capsule_plan(robot)), rot, samples, half, hand_corner_table(mm), ur)


# The UR kernel's round-off over the gain of its angles (`ur.ur_trig_variant`), by the precision it computes
# in: (its (cos, sin) pairs' error, its links' position error per m of the arm's lever). float32: the
# kernel's values against the same kernel's in float64, measured by scripts/ur_roundoff.py (3000 random
# UR5e poses, a third of them on the wrist's and the elbow's singularities; the demo and two conveyor
# maps at 48²): at most 7.0e-7 (pairs; their joint-limit slacks, the tests that read them, 3.5e-7) and
# 1.2e-7 (links); the constants are 2x the pairs' (4x their slacks') and 3x the links'. float64: the same
# in its ulps (the float64 reference and the kernel differ by 4e-15 where their angles divide it by a
# sine). Soundness: a test whose slack is farther than band + constant × gain from its threshold has the
# float64 slack's sign, in float32 as well as in float64; the others are close calls.
UR_ROUNDOFF = {8: (4e-15, 4e-15), 4: (1.5e-6, 4e-7)}


def ur_roundoff(K: URConstants, dtype) -> tuple[float, float]:
    """(pairs' round-off, links' round-off in m) per unit of gain of the UR kernel in ``dtype``."""
    pairs, links = UR_ROUNDOFF[jnp.dtype(dtype).itemsize]
    return pairs, links * K.lever


def ur_link_frame(chain, K: URConstants, prev, kk: int, c, s):
    """The frame (R, p terms) after joint kk of a UR chain from the one after joint kk − 1, joint kk's
    model angle as (cos c, sin s)."""
    return chain_step(chain, kk, prev, *ur_joint_trig(K, kk, c, s))


def ur_moving_ends(plan) -> list[tuple[int, Any, Any]]:
    """(frame k, end a, end b) of the capsules joints move, from `capsule_plan`'s entries."""
    return [(e[1], e[2][0], e[2][1]) for e in plan if e[0] in ("arm", "wrist")]


def ur_branch_values(K: URConstants, chain, ends, world, R_bt, p_bt) -> list[tuple[Any, ...]]:
    """What `UR_ROUNDOFF` bounds, per branch of `ur.ur_trig` (to measure it against another precision).

    ``ends``: `ur_moving_ends`; ``world``: the chain's root frame (R, p terms). Per branch: the (cos, sin)
    pairs (6, 2, ...), the joint-limit slacks (6, ...) and their gains (6, ...), the capsules' ends in
    world terms (n, 3, ...) and their gains (n, ...).
    """
    out = []
    for sigma in (1.0, -1.0):
        cl = Slacks(None)
        S = ur_trig_shoulder(K, R_bt, p_bt, sigma, cl)
        for w in (1.0, -1.0):
            r = ur_trig_variant(K, p_bt, S, w, cl)
            g1 = S["gain"]
            for el in range(2):
                trig = r["trig"][el]
                shape = jnp.broadcast_shapes(*(jnp.shape(x) for p in trig for x in p), jnp.shape(r["gain"]))
                bc = functools.partial(_broadcast, shape=shape)
                pairs = jnp.stack([jnp.stack([bc(c), bc(s)]) for c, s in trig])
                slack = jnp.stack([bc(ur_limit_slack(K, k, c, s)) for k, (c, s) in enumerate(trig)])
                ge = bc(r["gain"])
                gain = jnp.stack([bc(g) for g in r["joint_gains"]])
                pts, gains = [], []
                fr = world
                for kk in range(1 + max((e[0] for e in ends), default=0)):
                    fr = ur_link_frame(chain, K, fr, kk, *trig[kk])
                    for kf, a_l, b_l in ends:
                        if kf == kk:
                            for x in (a_l, b_l):
                                pts.append(jnp.stack([bc(v) for v in place(fr, x)]))
                                gains.append(bc(g1) if kk == 0 else ge)
                out.append((pairs, slack, gain, jnp.stack(pts), jnp.stack(gains)))
    return out


def _broadcast(x, shape):
    return jnp.broadcast_to(jnp.asarray(x), shape)


def _barrier(tree):
    """``tree``'s array leaves through one `lax.optimization_barrier` (its float constants as they are)."""
    leaves, treedef = jax.tree.flatten(tree)
    arrays = [i for i, x in enumerate(leaves) if not isinstance(x, float)]
    out = jax.lax.optimization_barrier([leaves[i] for i in arrays])
    for i, x in zip(arrays, out, strict=True):
        leaves[i] = x
    return jax.tree.unflatten(treedef, leaves)


# Cells per block of `cells_ur`'s second pass: a block's temporaries (a few hundred arrays of it) stay
# in the core's cache, and a block of cells all done skips its later branches; smaller blocks pay more
# per block for the kernels XLA:CPU launches (measured: 360 cells per block 1.2x the time of 720).
UR_BLOCK_CELLS = 1024


def cells_ur(mm: MapModel, tables: FusedTables, layout: Layout, i, j, theta, phi_cos, phi_sin):
    """`cells` for a UR arm, in two passes of `ur_cells_block`.

    First branch 0 over all rows at once (on the demo map it is the first feasible branch of 87% of
    the cells); then, from the state it leaves, branches 1 to 7 of the rows where some cell is left
    open (neither feasible at it for sure nor a close call), over blocks of ``UR_BLOCK_CELLS`` cells,
    the open rows gathered first so that the loop runs over their blocks only. Codes (n_row, n_phi)
    uint8, first feasible branch int8 and close calls (bool), as `cells`.
    """
    n_row, n_phi = i.shape[0], phi_cos.shape[0]
    sc = RowScene(mm, layout, i, j, theta, phi_cos, phi_sin)
    state = ur_cells_block(mm, tables, layout, sc, branches=(0, 1))
    found, _, close_ = state[:3]
    row_open = jnp.any(~found & ~close_, axis=1)
    B = max(1, min(n_row, UR_BLOCK_CELLS // max(n_phi, 1)))
    nb = -(-n_row // B)
    pad = nb * B - n_row
    order = jnp.argsort(~row_open, stable=True)  # the open rows first
    ext = lambda x: jnp.concatenate([x, jnp.repeat(x[:1], pad, axis=0)]) if pad else x  # noqa: E731
    ib, jb, tb = (ext(x[order]) for x in (i, j, theta))
    n_blocks = (jnp.sum(row_open, dtype=jnp.int32) + (B - 1)) // B

    def block(k, acc):
        a, b, t, *seed = (jax.lax.dynamic_slice_in_dim(x, k * B, B) for x in (ib, jb, tb, *acc))
        out = ur_cells_block(
            mm,
            tables,
            layout,
            RowScene(mm, layout, a, b, t, phi_cos, phi_sin),
            branches=(1, 8),
            seed=tuple(seed),
        )
        return tuple(
            jax.lax.dynamic_update_slice_in_dim(x, y, k * B, axis=0) for x, y in zip(acc, out, strict=True)
        )

    gathered = jax.lax.fori_loop(0, n_blocks, block, tuple(ext(x[order]) for x in state))
    where = jnp.argsort(order)  # row r's place among the gathered rows
    state = tuple(jnp.where(row_open[:, None], x[where], x0) for x, x0 in zip(gathered, state, strict=True))
    return ur_codes(*state)


def ur_codes(found, best, close, any_ik, any_table, fixed, fixed_part):
    """Codes uint8, first feasible branch int8 and close calls (bool) of `ur_cells_block`'s state."""
    code = jnp.where(
        ~any_ik,
        jnp.uint8(IK),
        jnp.where(
            ~(any_table & fixed),
            jnp.uint8(ARM_TABLE),
            jnp.where(~(found & fixed & fixed_part), jnp.uint8(ARM_PART), jnp.uint8(0)),
        ),
    )
    return code, jnp.where(code == 0, best, jnp.int8(-1)), close


def ur_cells_block(
    mm: MapModel,
    tables: FusedTables,
    layout: Layout,
    sc: RowScene,
    *,
    branches: tuple[int, int] = (0, 8),
    seed: tuple[Any, ...] | None = None,
):
    """The state of the UR arm's branches ``branches`` = [lo, hi) of a block of rows: the closed form in
    (cos, sin) pairs (``kinematics.ur.ur_trig_variant``), in the layout's precision.

    The block: the rows of ``sc`` over all φ. ``seed``: the state its branches before ``lo`` left (None:
    there are none, ``lo`` = 0). The state, per cell (`ur_codes` reads it): feasible at a branch for
    sure, the first such branch (int8), a close call, IK at some branch, that and clear of the table,
    the fixed capsules clear of the table, of the part.

    Over the block, a loop over the (wrist, shoulder) variants in the branch order (θ1 and the
    capsules on joint 1's link, θ5, θ6, θ234), each with elbow 0 then elbow 1 (θ2, θ3, θ4 and their
    links' capsules). A cell is done at its first branch that is feasible for sure (not a close call),
    or at a close call: no later branch can change its code or its first feasible branch, so only
    the branches up to it flag it, and a block whose cells are all done skips the rest. Its close calls
    are those of a float64 reference as well as of one in the layout's own precision: in float32 the
    driver re-decides them in float64 (`maps.driver.fast_precision`).

    Why the close calls make the map equal the reference's (tests/test_fast_kernel.py):

    - IK: the same closed form as `kinematics.ur.ur_branch_terms` (θ1, θ5 as there; θ6, θ234, θ2,
      θ3 the same angles as (cos, sin) pairs), every slack tested with close calls within the band of
      the precision (`close_call_band`: m for the shoulder and reach, cosine units for the limits).
      The angles are the exact ones within the pose's round-off (`UR_ROUNDOFF`) times their gain (over
      the sines of the singularities they divide by), the links within that times their lever: each
      test's close band is the band plus that bound, per cell (a close call unless some test fails
      the branch surely).
    - The FK check of `family.finish` is not repeated: the closed form is exact for its model, which
      the loader accepts as the URDF's arm only within `FAMILY_VERIFY_TOL` (≪ `IK_POS_TOL`); an arm
      whose URDF misses it by rounded numbers (``model_error``, polished by the reference) widens
      every band to 10·model_error.
    - Capsules: the frames of the chain from those (cos, sin) pairs and the scene's terms, the tests of
      `cells` (`segment_clear`) with their close calls within the band plus the links' bound; a branch whose IK fails surely has none (its
      capsules' verdicts are not read).
    """
    dtype = jnp.dtype(layout.table_point.dtype)
    K = tables.ur
    assert K is not None, "cells_ur is for the UR family's arms"
    lo, hi = branches
    assert (lo == 0) == (seed is None), "the state of the branches before lo seeds a later range"
    chain, plan = sc.robot.chain, tables.capsules
    R_bt, p_bt = sc.base_tool(K.R_root_base, K.p_root_base, K.R_tool_flange, K.p_tool_flange)
    band = max(close_call_band(dtype), 10.0 * K.model_error)
    roundoff, roundoff_m = ur_roundoff(K, dtype)
    caps = list(sc.moving_capsules(plan))
    last = max((c[1] for c in caps), default=0)
    shape = R_bt[0][0].shape

    def step(prev, kk: int, c, s):
        return ur_link_frame(chain, K, prev, kk, c, s)

    def clear(fr, k_frame: int, close: CloseCalls):
        """The capsules on the frame after joint k_frame: clear of the table, clear of the part."""
        arm: Any = True
        part: Any = True
        for _, kf, a_l, b_l, t, point in caps:
            if kf == k_frame:
                a_w, b_w = place(fr, a_l), place(fr, b_l)
                arm = and_(arm, sc.table_clear(a_w, b_w, t, point, close))
                part = and_(part, sc.part_clear(a_w, b_w, t, point, close, "world"))
        return arm, part

    if seed is None:
        fixed, fixed_part, fixed_flag = sc.fixed_capsules(plan, band)
    else:  # the cells' own, from the first range (their close calls are in its state)
        fixed, fixed_part, fixed_flag = seed[5], seed[6], False

    def merge(carry, b, bits):
        """Branch b's verdicts (``bits``: bit 0 IK, 1 and clear of the table, 2 feasible, 3 a close
        call) into the cells still open (no sure feasible branch yet, no close call)."""
        found, best, close_, any_ik, any_table = carry
        open_ = ~found & ~close_
        flag = (bits & 8) > 0
        close_ = close_ | (open_ & flag)
        sure = open_ & ((bits & 12) == 4)
        best = jnp.where(sure, b.astype(jnp.int8), best)
        return found | sure, best, close_, any_ik | ((bits & 1) > 0), any_table | ((bits & 2) > 0)

    def in_range(b) -> bool:
        """Whether branch b may be in the range (a traced b: its variant's elbows are tested per call)."""
        return not isinstance(b, int) or lo <= b < hi

    def variant(v, carry):
        """Branches 4·wrist + 2·shoulder + elbow of variant v = 2·wrist + shoulder, elbow 0 then 1."""
        sh, wr = v & 1, v >> 1
        sigma = 1.0 - 2.0 * jnp.asarray(sh).astype(dtype)
        w = 1.0 - 2.0 * jnp.asarray(wr).astype(dtype)
        cl = Slacks(band)
        S = ur_trig_shoulder(K, R_bt, p_bt, sigma, cl, roundoff)
        # each capsule test's tolerance: the band plus its links' round-off bound (m), per cell
        close0 = CloseCalls(band + roundoff_m * S["gain"])
        f0 = _barrier(step(sc.world, 0, S["c1"], S["s1"]))
        arm0, part0 = clear(f0, 0, close0)
        res = ur_trig_variant(K, p_bt, S, w, cl, roundoff, roundoff_m)
        # the angles once: without the barrier XLA copies the IK into every fusion of the capsule tests
        # that reads an angle; only the elbows in the range (the barrier keeps whatever it holds)
        ang = _barrier({el: list(res["trig"][el][1:]) for el in range(2) if in_range(2 * v + el)})

        def elbow_bits(el: int):
            trig = [None, *ang[el]]
            close = CloseCalls(band + roundoff_m * res["gain"])
            close.flag = close0.flag
            fr, arm, part = f0, arm0, part0
            for kk in range(1, last + 1):
                fr = step(fr, kk, *trig[kk])
                fr = _barrier(fr)  # each frame once: its terms feed the next frame and the capsules
                a, p_ = clear(fr, kk, close)
                arm, part = and_(arm, a), and_(part, p_)
            ok = jnp.broadcast_to(res["valid"][el], shape)
            arm_ok = and_(ok, arm)
            flag = res["undecided"][el]
            if close.flag is not False:  # the capsules' close calls matter where IK passes
                flag = close.flag & ok if flag is False else flag | (close.flag & ok)
            bits = (
                ok.astype(jnp.uint8)
                | (jnp.broadcast_to(arm_ok, shape).astype(jnp.uint8) << 1)
                | (jnp.broadcast_to(and_(arm_ok, part), shape).astype(jnp.uint8) << 2)
            )
            if flag is not False:
                bits = bits | (jnp.broadcast_to(flag, shape).astype(jnp.uint8) << 3)
            return bits

        def elbow(el: int, carry):
            b = 2 * v + el  # = 4 wrist + 2 shoulder + elbow
            if not in_range(b):
                return carry
            run = jnp.any(still_open(carry))
            if not isinstance(b, int) and (lo % 2 if el == 0 else hi % 2):
                run = run & (lo <= b) & (b < hi)  # the range's first or last variant, halved
            # one uint8 per cell out of a conditional (its result is a buffer): fused into the merge,
            # each of the merge's outputs would recompute the branch's tests in a fusion of its own
            bits = jax.lax.cond(run, lambda: elbow_bits(el), lambda: jnp.zeros(shape, jnp.uint8))
            return merge(carry, jnp.asarray(b), bits)

        return elbow(1, elbow(0, carry))

    def still_open(carry):
        found, _, close_, _, _ = carry
        return ~found & ~close_

    def body(carry, v):
        # a block whose cells all have a sure feasible branch or a close call skips the branches after
        return jax.lax.cond(jnp.any(still_open(carry)), lambda c: variant(v, c), lambda c: c, carry), None

    no = jnp.zeros(shape, bool)
    flag0 = no if fixed_flag is False else jnp.broadcast_to(fixed_flag, shape)
    init = (no, jnp.full(shape, -1, jnp.int8), flag0, no, no) if seed is None else tuple(seed[:5])
    v_lo, v_hi = lo // 2, (hi + 1) // 2
    if v_hi - v_lo == 1:  # one variant: its elbows in the range known when traced
        carry = variant(v_lo, init)
    else:  # variants in the branch order (wrist major): the first feasible branch ends a cell's work
        carry, _ = jax.lax.scan(body, init, jnp.arange(v_lo, v_hi, dtype=jnp.int32))
    return (*carry, *(jnp.broadcast_to(x, shape) for x in (fixed, fixed_part)))
