"""``FeasibilityMap``: the dense (ϑ, φ) grids of every (grasp class, placement class) pair.

Constraints are evaluated on their own axes and broadcast: hand-object and pad area on (i, ϑ), the
hand against the table top on (i, j, ϑ) (φ turns the part about the vertical through H, which moves
nothing up or down), and only the rows that survive go through IK and the arm check per cell. Rows are
processed in fixed-size chunks (one XLA compile per shape) under a memory budget, with a progress bar,
sharded over all local devices, and the result is cached on disk.
"""

from __future__ import annotations

import concurrent.futures
import functools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from regrasp_jax.maps import reference as F
from regrasp_jax.files import cache_dir, content_hash, load_npz, save_npz
from regrasp_jax.maps.reference import Layout, MapModel

MEMORY_BUDGET = 256 * 2**20  # bytes of per-cell temporaries a chunk may use (the peak is a few of these)
_BYTES_PER_CELL = 6_000  # measured scale of the per-cell temporaries of `_cells` (float32, 8 branches)
ROW_UNDECIDED, ROW_CLEAR, ROW_BLOCKED = 0, 1, 2
# A cell some test of the fast kernel decides within this of its threshold (m, or cosine units for joint
# limits) is a close call: it is recomputed through `feasibility.cell_codes`, the margin path, so the map
# and the margins agree wherever the two computations' round-off could tell them apart.
CLOSE_CALL_F64 = 1e-9
CLOSE_CALL_F32 = 2e-5
CLOSE_CALL_BATCH = 256  # cells per `cell_codes` call (fixed shape: one compile)
_IN_FLIGHT = 8  # map chunks dispatched ahead of the one being read back (JAX dispatch is asynchronous)


@dataclass(frozen=True)
class Rows:
    """Per-cell results of a list of rows (class i, placement j, angle ϑ) over all φ."""

    i: np.ndarray  # (n_row,) int
    j: np.ndarray  # (n_row,) int
    theta: np.ndarray  # (n_row,) rad
    codes: np.ndarray  # (n_row, n_phi) uint8, F.REJECTED_BY_NAMES
    branch: np.ndarray  # (n_row, n_phi) int8, the IK branch of a feasible cell, −1 elsewhere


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
            "rejected_by_names": np.array(F.REJECTED_BY_NAMES),
            "branch": self.branch,
            "width": self.widths,
            "T_object_flange": self.T_object_flange,
            "T_world_object": self.T_world_object,
            "table_point": self.table_point,
        }
        out.update(self.extra)
        return out


# --------------------------------------------------------------------------------------------------
# Row-level stages.


def _row_frames(mm: MapModel, i, j, theta, dtype):
    """T_rest_flange (4, 4): the flange in the placement's rest frame (table top at z = 0, H at 0)."""
    R_j = jnp.asarray(mm.R_rest, dtype=dtype)[j]
    H_j = jnp.asarray(mm.H_object, dtype=dtype)[j]
    T_rest_object = jnp.concatenate(
        [jnp.concatenate([R_j, (-R_j @ H_j)[:, None]], axis=1), jnp.array([[0, 0, 0, 1]], dtype=dtype)],
        axis=0,
    )
    return T_rest_object @ F.T_object_flange_at(mm, i, theta, dtype)


def _row_hand_table(mm: MapModel, layout: Layout, i, j, theta):
    """Row status of the hand against the table: clear for every φ, blocked for every φ, or undecided.

    In the rest frame the table top is z = 0 and φ turns about the z axis, so the lowest hand corner and
    the widest horizontal reach of the hand around H do not depend on φ.
    """
    dtype = layout.table_point.dtype
    T_rest_flange = _row_frames(mm, i, j, theta, dtype)
    T_boxes, halves = F.hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[i], dtype)
    signs = jnp.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=dtype)

    def corners(T_fb, h):
        T = T_rest_flange @ T_fb
        return (signs * h[None, :]) @ T[:3, :3].T + T[None, :3, 3]

    pts = jax.vmap(corners)(T_boxes, halves).reshape(-1, 3)
    lowest = jnp.min(pts[:, 2])
    reach = jnp.sqrt(jnp.max(pts[:, 0] ** 2 + pts[:, 1] ** 2))
    H = layout.table_point
    half = 0.5 * jnp.asarray(mm.table_size, dtype=dtype) + mm.clearance
    inside = jnp.min(
        jnp.concatenate([H[:2] - (layout.table_center - half), (layout.table_center + half) - H[:2]])
    )
    clear = lowest >= mm.clearance
    blocked = (~clear) & (reach <= inside) & (lowest + H[2] >= -mm.clearance)
    return jnp.where(clear, ROW_CLEAR, jnp.where(blocked, ROW_BLOCKED, ROW_UNDECIDED)).astype(jnp.uint8)


_PRUNE_EPS = 1e-3  # m: a part sample this far outside a hand box's swept ring can never decide its test
_FAR = 1e3  # m: box-frame offset of padding samples (they never decide the test)


def _hand_object_tables(mm: MapModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    cached = mm._cache.get("hand_object_tables")
    if cached is not None:
        return cached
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
    mm._cache["hand_object_tables"] = out = (B_rot, table, np.asarray(mm.box_half, dtype=np.float64))
    return out


def _hand_object_verdicts(mm: MapModel, i, cos_t, sin_t, table, dtype):
    """(1) per (class, ϑ): hand clear of the part (bool) and close call (bool), no square roots.

    ``hand_object_margin`` > 0 iff every surface sample lies outside every hand box shrunk by
    ``contact_tol``: the box SDF + tol is > 0 outside the box, and equals max_k(|x_k| − h_k) + tol inside
    it, so the L∞ form decides the same sign (a close call: within the band of zero). Samples come from
    ``_hand_object_tables`` (``table`` (n_box, n_grasp, P, 5) in ``dtype``).
    """
    band = CLOSE_CALL_F32 if jnp.dtype(dtype) == jnp.float32 else CLOSE_CALL_F64
    B_rot, _, box_half = _hand_object_tables(mm)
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


_HAND_OBJECT_CHUNK = 256  # (class, ϑ) pairs per call (fixed shape: one compile)


def _hand_object_ok(mm: MapModel, i: np.ndarray, theta: np.ndarray, dtype) -> np.ndarray:
    """(n,) bool: ``hand_object_margin(mm, i, ϑ) > 0``, close calls through that function itself."""
    n = len(i)
    chunk = _HAND_OBJECT_CHUNK
    name = jnp.dtype(dtype).name
    fn = _jitted(
        mm,
        f"hand_object_fast_{name}",
        lambda a, c, s, tab: _hand_object_verdicts(mm, a, c, s, tab, dtype),
    )
    key = ("hand_object_table", name)
    if key not in mm._cache:
        mm._cache[key] = jax.device_put(_host(_hand_object_tables(mm)[1], dtype))
    table = mm._cache[key]
    i = np.asarray(i, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    n_pad = -n % chunk
    ip = np.concatenate([i, np.repeat(i[:1], n_pad)])
    cp = np.cos(np.concatenate([theta, np.repeat(theta[:1], n_pad)]))
    sp = np.sin(np.concatenate([theta, np.repeat(theta[:1], n_pad)]))
    pending = [
        fn(
            _host(ip[start : start + chunk], np.int32),
            _host(cp[start : start + chunk], dtype),
            _host(sp[start : start + chunk], dtype),
            table,
        )
        for start in range(0, n, chunk)
    ]  # dispatched asynchronously, read back below
    ok = np.concatenate([np.asarray(o) for o, _ in pending])[:n] if pending else np.zeros(0, dtype=bool)
    close = np.concatenate([np.asarray(c) for _, c in pending])[:n] if pending else np.zeros(0, dtype=bool)
    idx = np.flatnonzero(close)
    if len(idx):
        ho = _jitted(
            mm,
            f"hand_object_{name}",
            jax.vmap(lambda a, t: F.hand_object_margin(mm, a, t, dtype)),
        )
        ok[idx] = np.asarray(ho(_host(i[idx], np.int32), _host(theta[idx], dtype))) > 0
    return ok


def _host(x, dtype) -> np.ndarray:
    """x as a numpy array of ``dtype`` (converted on the host: no one-op XLA kernel to compile)."""
    return np.ascontiguousarray(x, dtype=jnp.dtype(dtype))


def _rigid_inv(R, p):
    """Inverse of a rigid transform given as (3, 3), (3,) arrays."""
    return R.T, -(R.T @ p)


def _capsule_plan(robot) -> list[tuple[str, Any, Any]]:
    """How each link capsule's end points move, decided at trace time (numpy).

    ``("root", a, b)``: fixed in the robot's root frame; ``("arm", k, (a, b))``: on the frame after joint
    k ≤ 2 (it moves with the shoulder and elbow only, 2 or 4 variants); ``("flange", a, b)``: points on
    the wrist axes that no wrist joint moves (in the flange frame, the same for every branch);
    ``("wrist", k, (a, b))``: anything else, per branch.
    """
    chain = robot.chain
    T_last = np.asarray(chain.T_last_flange)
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
        moved = []
        for point in ends:
            p: Any = point.copy()
            for m in range(k + 1, 6):  # into the frame after joint m, if joint m leaves it in place
                T = np.asarray(chain.T_prev_joint[m])
                u = T[:3, :3].T @ (p - T[:3, 3])
                if np.linalg.norm(np.cross(u, np.asarray(chain.axes[m]))) > 1e-12:
                    p = None
                    break
                p = u
            if p is None:
                break
            moved.append(T_last[:3, :3].T @ (p - T_last[:3, 3]))  # in the flange frame
        if len(moved) == 2:
            out.append(("flange", moved[0], moved[1]))
        else:
            out.append(("wrist", k, ends))
    return out


def _segment_clear(a, b, center, half, t, close=None):
    """Segment ab (3 arrays each) farther than t = (radius, clearance) from an axis-aligned box along some SAT axis (bool).

    The verdict of ``segment_aabb_separation(a, b, center, half) > t`` without square roots: a cross
    axis c = h × e_k separates by more than t iff |c·m| − |c|·half > 0 and its square exceeds t²|c|².
    A close call (``close``) is a verdict round-off could turn: some axis within the band of its
    threshold and none clear of it by more than the band (one such axis decides the verdict alone).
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
        g = ((jnp.abs(m[k]) - ah[k] - half[k]) - r) - clr
        clear = g > 0 if clear is None else clear | (g > 0)
        if band is not None:
            near, sure = near | (jnp.abs(g) < band), sure | (g > band)
    tt = r + clr
    hh = h[0] * h[0] + h[1] * h[1] + h[2] * h[2]
    floor = (F._AXIS_EPS**2) * jnp.maximum(hh, 1e-30)
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        # c = h × e_k has components c_i = h_j, c_j = −h_i (cyclic), 0 along k
        sq = h[i] * h[i] + h[j] * h[j]
        lhs = jnp.abs(h[j] * m[i] - h[i] * m[j]) - (ah[j] * half[i] + ah[i] * half[j])
        clear = clear | ((sq > floor) & (lhs > 0) & (lhs * lhs > (tt * tt) * sq))
        if band is not None:  # |lhs/|c| − tt| < band, squared
            lo, hi = max(tt - band, 0.0), tt + band
            used = (sq > floor) & (lhs > 0)
            near = near | (used & (lhs * lhs > (lo * lo) * sq) & (lhs * lhs < (hi * hi) * sq))
            # an axis this far above its threshold, well clear of the parallel-axis cut-off, decides
            sure = sure | ((sq > 4.0 * floor) & (lhs > 0) & (lhs * lhs >= (hi * hi) * sq))
    if band is not None:
        flag = near & ~sure
        close.flag = flag if close.flag is False else close.flag | flag
    return clear


def _point_clear(a, center, half, t, close=None):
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


def _cells(mm: MapModel, layout: Layout, i, j, theta, phi_cos, phi_sin, check_hand: bool):
    """Codes (n_row, n_phi) uint8 and branches int8 of rows over all φ: IK, arm-table, hand-table.

    Everything that does not depend on φ is computed once per row: the flange in the placement's rest
    frame M, and the OPW base-frame tool pose as cos φ·P_c + sin φ·P_s + P_0. IK limits are tested on
    (cos, sin) pairs (``ik.opw_trig``); link capsules that only the shoulder and elbow move are placed
    once per (shoulder, elbow) pair, wrist points that no wrist joint moves once per cell.
    """
    from regrasp_jax.kinematics import ik as IK
    from regrasp_jax.kinematics import robot as RB

    dtype = layout.table_point.dtype
    robot = mm.model.robot
    assert robot is not None
    K = mm._cache.get("opw_constants")
    if K is None:
        K = mm._cache["opw_constants"] = IK.OPWConstants.of(robot.ik_params)
    plan = mm._cache.get("capsule_plan")
    if plan is None:
        plan = mm._cache["capsule_plan"] = _capsule_plan(robot)
    H = layout.table_point
    center, half = F.table_box(layout, mm)
    R_wr, p_wr = layout.T_world_root[:3, :3], layout.T_world_root[:3, 3]
    M = jax.vmap(lambda a, b, t: _row_frames(mm, a, b, t, dtype))(i, j, theta)[:, :3, :]  # (R, 3, 4)
    cphi, sphi = phi_cos[None, :], phi_sin[None, :]  # (1, Φ)

    # the OPW base-frame tool pose: A' Rz(φ) N with A' = inv(T_world_root T_root_base) Trans(H), N = M inv(T_tf)
    Rb = jnp.asarray(K.R_root_base, dtype=dtype)
    pb = jnp.asarray(K.p_root_base, dtype=dtype)
    R_wb, p_wb = R_wr @ Rb, R_wr @ pb + p_wr
    R_A, p_A = _rigid_inv(R_wb, p_wb)
    p_A = p_A + R_A @ H
    R_tf_inv, p_tf_inv = _rigid_inv(
        jnp.asarray(K.R_tool_flange, dtype=dtype), jnp.asarray(K.p_tool_flange, dtype=dtype)
    )
    N_R = M[:, :, :3] @ R_tf_inv  # (R, 3, 3)
    N_p = M[:, :, :3] @ p_tf_inv + M[:, :, 3]
    N = jnp.concatenate([N_R, N_p[:, :, None]], axis=2)  # (R, 3, 4)
    Pc = R_A[None, :, 0:1] * N[:, None, 0, :] + R_A[None, :, 1:2] * N[:, None, 1, :]
    Ps = R_A[None, :, 1:2] * N[:, None, 0, :] - R_A[None, :, 0:1] * N[:, None, 1, :]
    P0 = (R_A[None, :, 2:3] * N[:, None, 2, :]).at[:, :, 3].add(p_A[None, :])
    T_bt = [
        [Pc[:, r, c, None] * cphi + Ps[:, r, c, None] * sphi + P0[:, r, c, None] for c in range(4)]
        for r in range(3)
    ]
    band = CLOSE_CALL_F32 if jnp.dtype(dtype) == jnp.float32 else CLOSE_CALL_F64
    R_terms, p_terms = [row[:3] for row in T_bt], [row[3] for row in T_bt]
    clr = mm.clearance
    radii = [float(r) for r in robot.capsule_radii]
    world_R: Any = tuple(tuple(R_wr[a, b] for b in range(3)) for a in range(3))
    world_p: Any = tuple(p_wr[a] for a in range(3))

    def place(frame, local):
        R, p = frame
        v: Any = tuple(float(x) for x in local)
        return RB._vadd(RB._rot_apply(R, v), p)

    def clear_of(a, b, t, point: bool, close):
        if point:
            return _point_clear(a, center, half, t, close)
        return _segment_clear(a, b, center, half, t, close)

    def variant(se):
        """IK and the arm's capsules for shoulder se >> 1, elbow se & 1: both wrist branches."""
        sigma = 1.0 - 2.0 * (se >> 1).astype(dtype)
        e = 1.0 - 2.0 * (se & 1).astype(dtype)
        res = IK.opw_trig_variant(K, R_terms, p_terms, dtype, sigma, e, band)
        close = IK._Close(band)
        close.flag = res["close"]
        valid, trig = res["valid"], res["trig"]
        arm_frames: list[Any] = []  # (R, p) in the world after joints 0, 1, 2 (no wrist flip moves them)
        wrist_frames: list[list[Any]] = [[], []]  # after joints 3, 4, 5, per wrist flip

        def step(prev, kk: int, wr: int):
            R, p = prev
            Rc, pc = RB._const_frame(np.asarray(robot.chain.T_prev_joint[kk]))
            p = RB._vadd(RB._rot_apply(R, pc), p)
            R = RB._rot_mul(R, Rc)
            cq, sq_ = IK.joint_trig(K, kk, *trig[wr][kk])
            return RB._rot_mul(R, RB._axis_rot(robot.chain.axes[kk], cq, sq_)), p

        def frame(wr: int, k: int):
            while len(arm_frames) <= min(k, 2):
                arm_frames.append(
                    step(arm_frames[-1] if arm_frames else (world_R, world_p), len(arm_frames), 0)
                )
            if k <= 2:
                return arm_frames[k]
            out = wrist_frames[wr]
            while len(out) <= k - 3:
                out.append(step(out[-1] if out else arm_frames[2], 3 + len(out), wr))
            return out[k - 3]

        ok_w = [jnp.broadcast_to(v, T_bt[0][0].shape) for v in valid]
        arm_w = list(ok_w)
        for c, entry in enumerate(plan):
            if entry[0] not in ("arm", "wrist"):
                continue
            t = (radii[c], clr)
            k_frame, (a_l, b_l) = entry[1], entry[2]
            point = bool(np.allclose(a_l, b_l))
            for wr in range(2) if entry[0] == "wrist" else (0,):
                fr = frame(wr, k_frame)
                ok = clear_of(place(fr, a_l), place(fr, b_l), t, point, close)
                targets = (wr,) if entry[0] == "wrist" else (0, 1)
                for w in targets:
                    arm_w[w] = arm_w[w] & ok
        # one uint8 per cell (stacking per-branch arrays would make XLA recompute their shared terms):
        # bit 0, 1: wrist flip 0, 1 feasible; bit 2: some IK branch; bit 3: a close call
        bits = (
            arm_w[0].astype(jnp.uint8)
            | (arm_w[1].astype(jnp.uint8) << 1)
            | ((ok_w[0] | ok_w[1]).astype(jnp.uint8) << 2)
        )
        if close.flag is not False:
            bits = bits | (jnp.broadcast_to(close.flag, bits.shape).astype(jnp.uint8) << 3)
        return bits

    # one traced copy of the IK and the moving capsules serves all four variants (a loop in the
    # program, not four unrolled copies: half the compile time at the same speed)
    per_variant = jax.lax.map(variant, jnp.arange(4, dtype=jnp.int32))  # (4, R, Φ), 2·shoulder + elbow

    # capsules that no branch moves: fixed in the root frame, or on the wrist axes (flange frame)
    close = IK._Close(band)
    fixed: Any = True
    for c, entry in enumerate(plan):
        t = (radii[c], clr)
        kind = entry[0]
        if kind == "root":
            a_l, b_l = entry[1], entry[2]
            a = [R_wr[r] @ jnp.asarray(a_l, dtype=dtype) + p_wr[r] for r in range(3)]
            b = [R_wr[r] @ jnp.asarray(b_l, dtype=dtype) + p_wr[r] for r in range(3)]
            fixed = fixed & clear_of(a, b, t, bool(np.allclose(a_l, b_l)), close)
        elif kind == "flange":
            ends = []
            for v in (entry[1], entry[2]):
                vv = jnp.asarray(v, dtype=dtype)
                m = M[:, :, :3] @ vv + M[:, :, 3]  # (R, 3) in the rest frame
                x0, x1, x2 = m[:, 0, None], m[:, 1, None], m[:, 2, None]
                ends.append([cphi * x0 - sphi * x1 + H[0], sphi * x0 + cphi * x1 + H[1], x2 + H[2]])
            fixed = fixed & clear_of(ends[0], ends[1], t, bool(np.allclose(entry[1], entry[2])), close)
    v = [per_variant[se] for se in range(4)]
    any_ik = functools.reduce(jnp.logical_or, [(x & 4) > 0 for x in v])
    flag = functools.reduce(jnp.logical_or, [(x & 8) > 0 for x in v])
    if close.flag is not False:
        flag = flag | close.flag
    branch = jnp.full(any_ik.shape, -1, dtype=jnp.int8)
    for b_idx in reversed(range(8)):  # the first feasible branch 4·wrist + 2·shoulder + elbow
        branch = jnp.where((v[b_idx & 3] & (1 << (b_idx >> 2))) > 0, jnp.int8(b_idx), branch)
    any_arm = (branch >= 0) & fixed
    code = jnp.where(~any_ik, jnp.uint8(F.IK), jnp.where(~any_arm, jnp.uint8(F.ARM_TABLE), jnp.uint8(0)))
    if check_hand:
        sep = _hand_table_cells(mm, layout, M, i, cphi, sphi, center, half)
        close.flag = flag
        code = jnp.where(close.slack(sep), code, jnp.uint8(F.HAND_TABLE))
        flag = close.flag
    flag = jnp.broadcast_to(flag, code.shape)
    return code, jnp.where(code == 0, branch, jnp.int8(-1)), flag


def _hand_table_verdicts(mm: MapModel, layout: Layout, i, j, theta, phi_cos, phi_sin):
    """(R, Φ) hand clear of the table (bool) and close call (bool), per cell, for undecided rows."""
    dtype = layout.table_point.dtype
    band = CLOSE_CALL_F32 if jnp.dtype(dtype) == jnp.float32 else CLOSE_CALL_F64
    center, half = F.table_box(layout, mm)
    M = jax.vmap(lambda a, b, t: _row_frames(mm, a, b, t, dtype))(i, j, theta)[:, :3, :]  # (R, 3, 4)
    sep = _hand_table_cells(mm, layout, M, i, phi_cos[None, :], phi_sin[None, :], center, half)
    return sep > 0, jnp.abs(sep) < band


def _hand_table_cells(mm: MapModel, layout: Layout, M, i, cphi, sphi, center, half):
    """(R, Φ) hand-table SAT margin, m, > 0 iff clear (rows the row test left open).

    ``sdf.box_box_separation`` of every hand box against the table inflated by the clearance, written
    out per cell on (R, Φ) arrays: each box's pose in the rest frame once per row, turned by φ per cell;
    the 15 SAT axes of a box and an axis-aligned box in closed form (no batched 4x4 products).
    """
    from regrasp_jax.geometry.sdf import PARALLEL_EDGE_EPS

    dtype = layout.table_point.dtype
    H = layout.table_point
    T_boxes, halves = jax.vmap(lambda a: F.hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[a], dtype))(i)
    R_fb, t_fb = T_boxes[:, :, :3, :3], T_boxes[:, :, :3, 3]  # (R, B, 3, 3), (R, B, 3)
    R_rest = jnp.einsum("rij,rbjk->rbik", M[:, :, :3], R_fb)  # box axes in the rest frame (columns)
    c_rest = jnp.einsum("rij,rbj->rbi", M[:, :, :3], t_fb) + M[:, None, :, 3]
    ht = [half[k] + mm.clearance for k in range(3)]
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
    return worst


def _mesh() -> Mesh:
    return Mesh(np.array(jax.devices()), ("rows",))


# XLA:CPU's YNNPACK library fusions (on by default in jaxlib 0.10) turn these kernels' broadcasts of
# per-row scalars into materialised (rows, samples) arrays: up to 5x slower and slower to compile here.
_CPU_COMPILER_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


def _compiler_options() -> dict[str, Any] | None:
    return dict(_CPU_COMPILER_OPTIONS) if jax.default_backend() == "cpu" else None


def _jitted(mm: MapModel, name: str, fn):
    """``jax.jit(fn)`` once per ``MapModel`` and name (with this module's XLA:CPU options)."""
    key = ("jit", name)
    if key not in mm._cache:

        def named(*args):
            return fn(*args)

        named.__name__ = named.__qualname__ = name  # names it in JAX's compile logs and cache files
        mm._cache[key] = jax.jit(named, compiler_options=_compiler_options())
    return mm._cache[key]


def rows_chunk(n_phi: int, n_devices: int | None = None, budget: int = MEMORY_BUDGET) -> int:
    """Rows per chunk: the largest multiple of the device count whose temporaries fit the budget."""
    n_dev = n_devices or len(jax.devices())
    rows = max(1, budget // (_BYTES_PER_CELL * max(n_phi, 1)))
    return max(n_dev, (rows // n_dev) * n_dev)


def _grasp_verdicts(mm: MapModel, i: np.ndarray, theta: np.ndarray, dtype) -> tuple[np.ndarray, np.ndarray]:
    """(1), (2) of (class, ϑ) pairs (n,): hand clear of the part, pad area reached (bool each).

    Computed once per distinct pair (a map's rows repeat each (i, ϑ) for every placement).
    """
    pairs, inverse = np.unique(np.stack([i, theta.view(np.int64)], axis=1), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    pi, pt = pairs[:, 0].astype(np.int32), np.ascontiguousarray(pairs[:, 1]).view(np.float64)
    hand_object = _hand_object_ok(mm, pi, pt, dtype)
    area_ok = np.empty(len(pairs), dtype=bool)
    for cls in np.unique(pi):
        sel = pi == cls
        area_ok[sel] = mm.model.grasps.area_ok(int(cls), pt[sel])
    return hand_object[inverse], area_ok[inverse]


def row_stage(
    mm: MapModel, layout: Layout, i: np.ndarray, j: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The tests of rows (i, j, ϑ) that do not depend on φ: row codes (n_row,) uint8 and hand-table status.

    Codes: hand-object and contact area on the distinct (i, ϑ), then the hand against the table top
    (``HAND_TABLE`` where the row test blocks every φ); 0 leaves the row to the cell stage. Status
    (n_row,) uint8: ``ROW_CLEAR``, ``ROW_BLOCKED`` or ``ROW_UNDECIDED`` (checked per cell).
    """
    dtype = layout.table_point.dtype
    i = np.asarray(i, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    codes = np.zeros(len(i), dtype=np.uint8)
    if len(i) == 0:
        return codes, codes.copy()
    hand_object, area_ok = _grasp_verdicts(mm, i, theta, dtype)
    codes[~hand_object] = F.HAND_OBJECT
    codes[hand_object & ~area_ok] = F.CONTACT_AREA
    rh = _jitted(
        mm,
        "row_hand_table",
        jax.vmap(lambda a, b, t, lay: _row_hand_table(mm, lay, a, b, t), (0, 0, 0, None)),
    )
    status = np.asarray(rh(_host(i, np.int32), _host(np.asarray(j), np.int32), _host(theta, dtype), layout))
    codes[(codes == 0) & (status == ROW_BLOCKED)] = F.HAND_TABLE
    return codes, status


def compute_rows(
    mm: MapModel,
    layout: Layout,
    i: np.ndarray,
    j: np.ndarray,
    theta: np.ndarray,
    phi: np.ndarray,
    *,
    budget: int = MEMORY_BUDGET,
    progress: bool = True,
    desc: str = "map",
    stage: tuple[np.ndarray, np.ndarray] | None = None,
) -> Rows:
    """Per-cell codes for arbitrary rows (i, j, ϑ) over the φ samples, all constraints applied.

    ``stage``: these rows' ``row_stage`` when the caller has it already (it does not depend on φ).
    """
    dtype = layout.table_point.dtype
    n_row, n_phi = len(i), len(phi)
    i = np.asarray(i, dtype=np.int32)
    j = np.asarray(j, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    codes = np.zeros((n_row, n_phi), dtype=np.uint8)
    branch = np.full((n_row, n_phi), -1, dtype=np.int8)
    if n_row == 0:
        return Rows(i, j, theta, codes, branch)
    close_fn = _close_call_kernel(mm, layout)  # compiles in the background meanwhile
    n_dev = len(jax.devices())
    mesh = _mesh()
    rows_sharding = NamedSharding(mesh, PartitionSpec("rows"))

    row_codes, status = row_stage(mm, layout, i, j, theta) if stage is None else stage
    codes[:] = row_codes[:, None]
    alive = row_codes == 0
    c_phi = _host(np.cos(phi), dtype)
    s_phi = _host(np.sin(phi), dtype)
    chunk = rows_chunk(n_phi, n_dev, budget)
    # IK and arm for every open row; the hand against the table per cell on the rows the row test left
    # undecided, by a kernel of its own (compiled only for a map that has such rows)
    todo = [
        (np.flatnonzero(alive), False),
        (np.flatnonzero(alive & (status == ROW_UNDECIDED)), True),
    ]
    total = sum(math.ceil(len(idx) / chunk) for idx, _ in todo)
    bar = tqdm(total=total, desc=desc, unit="chunk", disable=not progress or total < 2, leave=False)
    close_rows: list[np.ndarray] = []
    close_phi: list[np.ndarray] = []
    pending: list[tuple[np.ndarray, bool, Any]] = []

    def collect(sel, hand: bool, out) -> None:
        if hand:
            clear, cl = (np.asarray(x)[: len(sel)] for x in out)
            codes[sel] = np.where(clear, codes[sel], np.uint8(F.HAND_TABLE))
            branch[sel] = np.where(codes[sel] == 0, branch[sel], np.int8(-1))
        else:
            c, br, cl = out
            codes[sel] = np.asarray(c)[: len(sel)]
            branch[sel] = np.asarray(br)[: len(sel)]
            cl = np.asarray(cl)[: len(sel)]
        rr, bb = np.nonzero(cl)
        close_rows.append(sel[rr])
        close_phi.append(bb)
        bar.update(1)

    for idx, hand in todo:
        if hand:
            fn = _jitted(
                mm,
                "hand_table_cells",
                lambda a, b, t, lay, c, s: _hand_table_verdicts(mm, lay, a, b, t, c, s),
            )
            while pending:  # the IK codes of these rows first
                collect(*pending.pop(0))
        else:
            fn = _jitted(mm, "cells_False", lambda a, b, t, lay, c, s: _cells(mm, lay, a, b, t, c, s, False))
        for start in range(0, len(idx), chunk):
            sel = idx[start : start + chunk]
            pad = chunk - len(sel)
            padded = np.concatenate([sel, np.repeat(sel[:1], pad)])  # fixed shape: one compile
            args = [
                jax.device_put(_host(i[padded], np.int32), rows_sharding),
                jax.device_put(_host(j[padded], np.int32), rows_sharding),
                jax.device_put(_host(theta[padded], dtype), rows_sharding),
            ]
            pending.append((sel, hand, fn(*args, layout, c_phi, s_phi)))  # dispatched, not waited for
            if len(pending) > _IN_FLIGHT:
                collect(*pending.pop(0))
    for item in pending:
        collect(*item)
    bar.close()
    if close_rows:
        _recompute_close_calls(
            close_fn,
            layout,
            i,
            j,
            theta,
            phi,
            np.concatenate(close_rows),
            np.concatenate(close_phi),
            codes,
            branch,
        )
    return Rows(i, j, theta, codes, branch)


_COMPILER = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="regrasp-compile")


def _close_call_kernel(mm: MapModel, layout: Layout) -> concurrent.futures.Future:
    """``cell_codes`` over ``CLOSE_CALL_BATCH`` cells, compiled in a background thread (a Future).

    Whether a map has close calls is known only once its cells are computed; compiling the margin
    path for them meanwhile (XLA compiles without the GIL, so on another core) takes it off the
    critical path of a first map. Once per ``MapModel`` and dtype.
    """
    dtype = layout.table_point.dtype
    key = ("close_call_kernel", jnp.dtype(dtype).name)
    if key not in mm._cache:
        fn = _jitted(
            mm,
            "cell_codes",
            jax.vmap(lambda a, b, t, p, lay: F.cell_codes(mm, lay, a, b, t, p), (0, 0, 0, 0, None)),
        )
        n = CLOSE_CALL_BATCH
        ints = jax.ShapeDtypeStruct((n,), jnp.int32)
        reals = jax.ShapeDtypeStruct((n,), dtype)
        lay = jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), layout)
        mm._cache[key] = _COMPILER.submit(lambda: fn.lower(ints, ints, reals, reals, lay).compile())
    return mm._cache[key]


def _recompute_close_calls(close_fn, layout, i, j, theta, phi, rows, cols, codes, branch) -> None:
    """Codes of close-call cells through ``feasibility.cell_codes`` (the margin path), in place."""
    if len(rows) == 0:
        return
    dtype = layout.table_point.dtype
    fn = close_fn.result()
    n = CLOSE_CALL_BATCH
    pending = []
    for start in range(0, len(rows), n):
        r, c = rows[start : start + n], cols[start : start + n]
        pad = n - len(r)
        rp, cp = np.concatenate([r, np.repeat(r[:1], pad)]), np.concatenate([c, np.repeat(c[:1], pad)])
        out = fn(
            _host(i[rp], np.int32),
            _host(j[rp], np.int32),
            _host(theta[rp], dtype),
            _host(phi[cp], dtype),
            layout,
        )
        pending.append((r, c, out))  # every batch dispatched before the first is read back
    for r, c, (code, br) in pending:
        code, br = np.asarray(code)[: len(r)], np.asarray(br)[: len(r)]
        codes[r, c] = code
        branch[r, c] = np.where(code == 0, br, -1)


def grid_angles(n: int) -> np.ndarray:
    """2π·a/n, a = 0..n−1 (rad)."""
    return 2.0 * np.pi * np.arange(n) / n


def compute_map(
    mm: MapModel,
    layout: Layout,
    n_theta: int,
    n_phi: int,
    *,
    budget: int = MEMORY_BUDGET,
    progress: bool = True,
) -> FeasibilityMap:
    """The dense map of every (i, j, ϑ_a, φ_b) at this layout."""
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
        mm, layout, ii.ravel(), jj.ravel(), theta[aa.ravel()], phi, budget=budget, progress=progress
    )
    shape = (mm.n_grasp, mm.n_place, n_theta, n_phi)
    # the pose arrays in float64 numpy (no eager JAX ops: each would compile a kernel of its own);
    # T_object_hand as grasps._hand_frame builds it, for every (class, ϑ) at once (the same numbers)
    T_og = mm.T_object_grasp[:, None]  # (n_grasp, 1, 4, 4)
    ct, st = np.cos(theta)[None, :, None], np.sin(theta)[None, :, None]
    u, v = T_og[..., :3, 0], T_og[..., :3, 1]
    hand_i, hand_j = ct * u + st * v, ct * v - st * u
    T_oh = np.zeros((mm.n_grasp, n_theta, 4, 4))
    T_oh[..., :3, 0], T_oh[..., :3, 1] = hand_i, hand_j
    T_oh[..., :3, 2], T_oh[..., :3, 3] = T_og[..., :3, 2], T_og[..., :3, 3]
    T_oh[..., 3, 3] = 1.0
    T_of = T_oh @ mm.T_hand_flange
    H = np.asarray(layout.table_point, dtype=np.float64)
    c, s = np.cos(phi), np.sin(phi)
    Rz = np.zeros((n_phi, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    R = np.einsum("bik,jkl->jbil", Rz, mm.R_rest)  # (n_place, n_phi, 3, 3)
    T_wo = np.zeros((mm.n_place, n_phi, 4, 4))
    T_wo[..., :3, :3] = R
    T_wo[..., :3, 3] = H - np.einsum("jbik,jk->jbi", R, mm.H_object)
    T_wo[..., 3, 3] = 1.0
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


# --------------------------------------------------------------------------------------------------
# Cache.


def map_key(mm: MapModel, layout: Layout, n_theta: int, n_phi: int, dtype_name: str) -> str:
    """Hash of everything that changes a map: part, classes, gripper, robot, layout, resolution, code."""
    model = mm.model
    robot = model.robot
    assert robot is not None
    return content_hash(
        "map",
        _code_version(),
        model.geometry.sha256,
        float(model.task.object_scale),
        model.gripper.to_dict(),
        Path(robot.source).read_bytes(),
        mm.T_object_grasp,
        mm.R_rest,
        mm.H_object,
        mm.table_size,
        np.asarray(layout.table_point, dtype=np.float64),
        np.asarray(layout.table_center, dtype=np.float64),
        np.asarray(layout.T_world_root, dtype=np.float64),
        [n_theta, n_phi, dtype_name, mm.contact_tol, mm.clearance, mm.retreat, len(mm.object_points)],
    )


def _code_version() -> str:
    """A hash of the modules that compute maps, so an edited kernel never serves an old cache entry."""
    here = Path(__file__).resolve().parent
    names = ["maps.py", "feasibility.py", "ik.py", "robot.py", "sdf.py", "grasps.py", "placements.py"]
    return content_hash(*[(here / n).read_bytes() for n in names])


def cached_map(
    mm: MapModel,
    layout: Layout,
    n_theta: int,
    n_phi: int,
    *,
    use_cache: bool = True,
    progress: bool = True,
    budget: int = MEMORY_BUDGET,
) -> tuple[FeasibilityMap, bool]:
    """``compute_map`` through the on-disk cache; returns the map and whether it came from the cache."""
    use_cache = use_cache and os.environ.get("REGRASP_NO_CACHE") != "1"
    dtype_name = jnp.dtype(layout.table_point.dtype).name
    key = map_key(mm, layout, n_theta, n_phi, dtype_name)
    path = cache_dir() / "maps" / f"{key}.npz"
    if use_cache:
        arrays = load_npz(path, key=key)
        if arrays is not None:
            return _from_arrays(arrays), True
    fmap = compute_map(mm, layout, n_theta, n_phi, budget=budget, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_npz(path, {**fmap.arrays(), "seconds": np.array(fmap.seconds)}, key=key)
    return fmap, False


def _from_arrays(a: dict[str, Any]) -> FeasibilityMap:
    known = {
        "grid",
        "theta",
        "phi",
        "rejected_by",
        "rejected_by_names",
        "branch",
        "width",
        "T_object_flange",
        "T_world_object",
        "table_point",
        "seconds",
    }
    return FeasibilityMap(
        theta=a["theta"],
        phi=a["phi"],
        rejected_by=a["rejected_by"],
        branch=a["branch"],
        widths=a["width"],
        T_object_flange=a["T_object_flange"],
        T_world_object=a["T_world_object"],
        table_point=a["table_point"],
        seconds=float(a.get("seconds", 0.0)),
        extra={k: v for k, v in a.items() if k not in known},
    )


def load_map_npz(path: Path) -> FeasibilityMap:
    """Read a ``map.npz`` written by ``regrasp map`` (no pickles)."""
    with np.load(path, allow_pickle=False) as data:
        return _from_arrays({k: data[k] for k in data.files})


# --------------------------------------------------------------------------------------------------
# Situations: which (class, ϑ) the arm can hold at the pick pose and at the destination.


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
    mm: MapModel, layout: Layout, situation: Any, theta: np.ndarray, classes: np.ndarray | None = None
) -> SituationMap:
    """Codes of (class, ϑ) pairs at a situation (``task.Situation``): for every class, or for ``classes``."""
    dtype = layout.table_point.dtype
    classes = np.arange(mm.n_grasp) if classes is None else np.asarray(classes)
    if classes.size == 0:
        empty = (0, len(theta))
        return SituationMap(np.zeros(empty, dtype=np.uint8), np.full(empty, -1, dtype=np.int8))
    ii, tt = np.meshgrid(classes, np.asarray(theta, dtype=np.float64), indexing="ij")
    i_flat, t_flat = ii.ravel().astype(np.int32), tt.ravel()
    T_obs, half_obs = F.obstacle_arrays(situation.obstacles, dtype)
    T_wo = _host(situation.T_world_object, dtype)
    # Obstacles are arguments, not constants: one compile serves every situation with as many boxes.
    fn = _jitted(
        mm,
        f"situation_{len(situation.obstacles)}_{jnp.dtype(dtype).name}",
        jax.vmap(
            lambda a, t, T_root, T_o, T_ob, h_ob: F.situation_codes(mm, T_root, T_o, T_ob, h_ob, a, t),
            (0, 0, None, None, None, None),
        ),
    )
    hand_object, area_ok = _grasp_verdicts(mm, i_flat, t_flat, dtype)
    codes, branch = (
        np.asarray(x)
        for x in fn(_host(i_flat, np.int32), _host(t_flat, dtype), layout.T_world_root, T_wo, T_obs, half_obs)
    )
    codes = np.where(~hand_object, F.HAND_OBJECT, np.where(~area_ok, F.CONTACT_AREA, codes)).astype(np.uint8)
    branch = np.where(codes == 0, branch, -1).astype(np.int8)
    return SituationMap(codes.reshape(ii.shape), branch.reshape(ii.shape))
