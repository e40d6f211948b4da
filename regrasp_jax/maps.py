"""``FeasibilityMap``: the dense (ϑ, φ) grids of every (grasp class, placement class) pair.

Constraints are evaluated on their own axes and broadcast: hand-object and pad area on (i, ϑ), the
hand against the table top on (i, j, ϑ) (φ turns the part about the vertical through H, which moves
nothing up or down), and only the rows that survive go through IK and the arm check per cell. Rows are
processed in fixed-size chunks (one XLA compile per shape) under a memory budget, with a progress bar,
sharded over all local devices, and the result is cached on disk.
"""

from __future__ import annotations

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

from regrasp_jax import feasibility as F
from regrasp_jax.cache import cache_dir, content_hash, load_npz, save_npz
from regrasp_jax.feasibility import Layout, MapModel
from regrasp_jax.sdf import box_box_separation

MEMORY_BUDGET = 256 * 2**20  # bytes of per-cell temporaries a chunk may use (the peak is a few of these)
_BYTES_PER_CELL = 6_000  # measured scale of the per-cell temporaries of `_cells` (float32, 8 branches)
ROW_UNDECIDED, ROW_CLEAR, ROW_BLOCKED = 0, 1, 2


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
        return self.rejected_by.shape  # type: ignore[return-value]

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


def _cells(mm: MapModel, layout: Layout, i, j, theta, phi_cos, phi_sin, check_hand: bool):
    """Codes and branches of one row over all φ: IK, arm-table (and hand-table when undecided)."""
    dtype = layout.table_point.dtype
    M = _row_frames(mm, i, j, theta, dtype)
    H = layout.table_point
    center, half = F.table_box(layout, mm)
    T_boxes, halves = F.hand_boxes(mm, jnp.asarray(mm.widths, dtype=dtype)[i], dtype)
    T_table = jnp.eye(4, dtype=dtype).at[:3, 3].set(center)

    def one(c, s):
        # T_world_flange = Trans(H) Rz(φ) M, written out: Rz(φ) only mixes the first two rows
        R = jnp.stack([c * M[0, :3] - s * M[1, :3], s * M[0, :3] + c * M[1, :3], M[2, :3]])
        p = H + jnp.stack([c * M[0, 3] - s * M[1, 3], s * M[0, 3] + c * M[1, 3], M[2, 3]])
        T_world_flange = jnp.concatenate(
            [jnp.concatenate([R, p[:, None]], axis=1), jnp.array([[0, 0, 0, 1]], dtype=dtype)], axis=0
        )
        if check_hand:
            sep = jax.vmap(
                lambda T_fb, h: box_box_separation(T_world_flange @ T_fb, h, T_table, half + mm.clearance)
            )(T_boxes, halves)
            hand_ok = jnp.min(sep) > 0
        else:
            hand_ok = jnp.array(True)
        _q, _valid, ik_margin, arm_margin = F._arm(mm, layout.T_world_root, T_world_flange, center, half)
        ik_ok = ik_margin > 0
        arm_ok = ik_ok & (arm_margin > 0)
        branch = jnp.where(jnp.any(arm_ok), jnp.argmax(arm_ok), -1).astype(jnp.int8)
        code = jnp.where(
            ~hand_ok,
            F.HAND_TABLE,
            jnp.where(~jnp.any(ik_ok), F.IK, jnp.where(~jnp.any(arm_ok), F.ARM_TABLE, 0)),
        ).astype(jnp.uint8)
        return code, jnp.where(code == 0, branch, -1).astype(jnp.int8)

    return jax.vmap(one)(phi_cos, phi_sin)


def _mesh() -> Mesh:
    return Mesh(np.array(jax.devices()), ("rows",))


def _jitted(mm: MapModel, name: str, fn):
    key = ("jit", name)
    if key not in mm._cache:
        mm._cache[key] = jax.jit(fn)
    return mm._cache[key]


def rows_chunk(n_phi: int, n_devices: int | None = None, budget: int = MEMORY_BUDGET) -> int:
    """Rows per chunk: the largest multiple of the device count whose temporaries fit the budget."""
    n_dev = n_devices or len(jax.devices())
    rows = max(1, budget // (_BYTES_PER_CELL * max(n_phi, 1)))
    return max(n_dev, (rows // n_dev) * n_dev)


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
) -> Rows:
    """Per-cell codes for arbitrary rows (i, j, ϑ) over the φ samples, all constraints applied."""
    dtype = layout.table_point.dtype
    n_row, n_phi = len(i), len(phi)
    i = np.asarray(i, dtype=np.int32)
    j = np.asarray(j, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    codes = np.zeros((n_row, n_phi), dtype=np.uint8)
    branch = np.full((n_row, n_phi), -1, dtype=np.int8)
    if n_row == 0:
        return Rows(i, j, theta, codes, branch)
    n_dev = len(jax.devices())
    mesh = _mesh()
    rows_sharding = NamedSharding(mesh, PartitionSpec("rows"))

    # (1), (2) on (i, ϑ): hand vs part, pad area; computed for the distinct (i, ϑ) of these rows
    pairs, inverse = np.unique(np.stack([i, theta.view(np.int64)], axis=1), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    pi, pt = pairs[:, 0].astype(np.int32), np.ascontiguousarray(pairs[:, 1]).view(np.float64)
    ho = _jitted(
        mm,
        f"hand_object_{jnp.dtype(dtype).name}",
        jax.vmap(lambda a, t: F.hand_object_margin(mm, a, t, dtype)),
    )
    hand_object = np.asarray(ho(jnp.asarray(pi), jnp.asarray(pt, dtype=dtype)))[inverse] > 0
    area = np.empty(len(pairs))
    for cls in np.unique(pi):
        sel = pi == cls
        area[sel] = mm.model.grasps.contact_area(int(cls), pt[sel]) - mm.model.grasps.min_contact_area
    area_ok = area[inverse] >= 0
    codes[~hand_object] = F.HAND_OBJECT
    codes[hand_object & ~area_ok] = F.CONTACT_AREA

    # (3) hand vs table top on (i, j, ϑ)
    rh = _jitted(
        mm,
        "row_hand_table",
        jax.vmap(lambda a, b, t, lay: _row_hand_table(mm, lay, a, b, t), (0, 0, 0, None)),
    )
    status = np.asarray(rh(jnp.asarray(i), jnp.asarray(j), jnp.asarray(theta, dtype=dtype), layout))
    alive = hand_object & area_ok
    codes[alive & (status == ROW_BLOCKED)] = F.HAND_TABLE
    c_phi = jnp.asarray(np.cos(phi), dtype=dtype)
    s_phi = jnp.asarray(np.sin(phi), dtype=dtype)
    chunk = rows_chunk(n_phi, n_dev, budget)
    todo = [
        (np.flatnonzero(alive & (status == ROW_CLEAR)), False),
        (np.flatnonzero(alive & (status == ROW_UNDECIDED)), True),
    ]
    total = sum(math.ceil(len(idx) / chunk) for idx, _ in todo)
    bar = tqdm(total=total, desc=desc, unit="chunk", disable=not progress or total < 2, leave=False)
    for idx, check_hand in todo:
        fn = _jitted(
            mm,
            f"cells_{check_hand}",
            jax.vmap(
                lambda a, b, t, lay, c, s, ch=check_hand: _cells(mm, lay, a, b, t, c, s, ch),
                (0, 0, 0, None, None, None),
            ),
        )
        for start in range(0, len(idx), chunk):
            sel = idx[start : start + chunk]
            pad = chunk - len(sel)
            padded = np.concatenate([sel, np.repeat(sel[:1], pad)])  # fixed shape: one compile
            args = [
                jax.device_put(jnp.asarray(i[padded]), rows_sharding),
                jax.device_put(jnp.asarray(j[padded]), rows_sharding),
                jax.device_put(jnp.asarray(theta[padded], dtype=dtype), rows_sharding),
            ]
            c, br = fn(*args, layout, c_phi, s_phi)
            codes[sel] = np.asarray(c)[: len(sel)]
            branch[sel] = np.asarray(br)[: len(sel)]
            bar.update(1)
    bar.close()
    return Rows(i, j, theta, codes, branch)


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
    dtype = layout.table_point.dtype
    T_of = jax.vmap(jax.vmap(lambda a, t: F.T_object_flange_at(mm, a, t, dtype), (None, 0)), (0, None))(
        jnp.arange(mm.n_grasp), jnp.asarray(theta, dtype=dtype)
    )
    T_wo = jax.vmap(
        jax.vmap(lambda b, p: F.T_world_object_at(mm, b, p, layout.table_point), (None, 0)), (0, None)
    )(jnp.arange(mm.n_place), jnp.asarray(phi, dtype=dtype))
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
    T_wo = jnp.asarray(situation.T_world_object, dtype=dtype)
    # Obstacles are arguments, not constants: one compile serves every situation with as many boxes.
    fn = _jitted(
        mm,
        f"situation_{len(situation.obstacles)}_{jnp.dtype(dtype).name}",
        jax.vmap(
            lambda a, t, T_root, T_o, T_ob, h_ob: F.situation_codes(mm, T_root, T_o, T_ob, h_ob, a, t),
            (0, 0, None, None, None, None),
        ),
    )
    ho = _jitted(
        mm,
        f"hand_object_{jnp.dtype(dtype).name}",
        jax.vmap(lambda a, t: F.hand_object_margin(mm, a, t, dtype)),
    )
    hand_object = np.asarray(ho(jnp.asarray(i_flat), jnp.asarray(t_flat, dtype=dtype))) > 0
    area_ok = np.empty(len(i_flat), dtype=bool)
    for cls in np.unique(i_flat):
        sel = i_flat == cls
        gc = mm.model.grasps
        area_ok[sel] = gc.contact_area(int(cls), t_flat[sel]) >= gc.min_contact_area
    codes, branch = (
        np.asarray(x)
        for x in fn(
            jnp.asarray(i_flat), jnp.asarray(t_flat, dtype=dtype), layout.T_world_root, T_wo, T_obs, half_obs
        )
    )
    codes = np.where(~hand_object, F.HAND_OBJECT, np.where(~area_ok, F.CONTACT_AREA, codes)).astype(np.uint8)
    branch = np.where(codes == 0, branch, -1).astype(np.int8)
    return SituationMap(codes.reshape(ii.shape), branch.reshape(ii.shape))
