"""Cell layout: where should the table point H be (and the table height, the robot's yaw)?

**The metric a cell designer wants** (``METRIC``): *one-regrasp connectivity*, the fraction of ordered
pairs (start class a, goal class b), a ≠ b, of grasp classes joined by at most one put-down on the table:
∃ placement j, φ, ϑ_a, ϑ_b with (ϑ_a, φ) ∈ q_aj and (ϑ_b, φ) ∈ q_bj (Tournassoud et al. 1987, "Transitions"). A layout
scoring 1 turns every grasp into every other with a single regrasp, whatever grasp the part arrives in and
whatever grasp the assembly needs. The exact metric is this definition on the boolean map of
``grid.compute_map`` (no smoothing), on a coarse grid of (ϑ, φ); higher is better.

**The smooth objective** follows the same formula with soft logic. Per cell a margin in rad-like units
(metres divided by ``LENGTH_SCALE``, as the IK margin divides reach slack by the arm's link length) gives
a soft truth σ(margin / τ); constraints combine by product (soft AND), IK branches, ϑ samples and
(j, φ) by noisy-OR 1 − ∏(1 − p) (soft OR, summed in log space). Hand-object and pad area do not depend
on the layout: they are an exact (i, ϑ) mask. As τ → 0 the objective tends to the exact metric.

**Derivatives by forward mode** (``jax.jacfwd``): there are 1 to 4 parameters and tens of thousands of
cells; forward mode pushes that many tangents through the cells alongside the values and keeps nothing,
whereas reverse mode would store every cell's intermediates (IK, capsules, box separations) for the
backward pass — the whole map's worth of memory — to save a factor that is at most the parameter count.

**Parameters** (a user-chosen subset, ``LayoutParams``): ``x``, ``y`` (H on the table's top face),
``z`` (the table height, H.z), ``base_yaw`` (alias ``yaw``: the robot base turned about the vertical
through its origin, composed onto the task's ``robot_base``), ``base_x``, ``base_y`` (the base's
position) and ``table_yaw`` (the table turned about the vertical through H; exact via the table's frame,
see ``LayoutParams``). Bounds: x, y within the task's table footprint shrunk by a margin (the region
searched; when the table is fixed H must stay on it, when the table follows H it is the designer's
region of interest) and within the arm's reach annulus; z in [0.1, 1.0] m; angles in ±π; the base
within ±``BASE_RANGE`` of the task's. A product family (several tasks of one cell) is ``family``'s.

**Optimiser** (``optimise``): Adam (optax) on the bound-normalised parameters, projected back into the
bounds after each step, from a few starts (the task's layout and Halton points in the bounds), with τ
annealed geometrically so the smooth optimum lands on a good exact one; every start's end point is scored
exactly and the best exact layout (never worse than the initial one) is returned. ``grid_search`` is the
baseline (``halton_search``, the same budget, beyond 3 parameters). One evaluation = one map computed (smooth with its derivatives, or exact).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Bool, Float

from regrasp_jax.frames import grid_angles
from regrasp_jax.kinematics.robot import require_six_joint_arm
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import compiler_options
from regrasp_jax.maps.grid import compute_map
from regrasp_jax.maps.types import Layout, MapModel
from regrasp_jax.model import Model
from regrasp_jax.task import Situation, Task
from regrasp_jax.tolerances import AREA_ROUNDOFF

SCHEMA = "regrasp-layout/1"
METRIC = (
    "one-regrasp connectivity: the fraction of ordered pairs (start grasp class a, goal grasp class b), "
    "a != b, joined by at most one put-down on the table (some placement j and angle phi that both a "
    "and b can hold at some theta), on the exact map at the given resolution; higher is better"
)
PARAMETER_NAMES = ("x", "y", "z", "yaw", "table_yaw", "base_x", "base_y", "base_yaw")
BASE_RANGE = 0.3  # m: the base may move this far from the task's along x and y
LENGTH_SCALE = 0.5  # m per rad-like unit: a metre of clearance reads as 2 rad (cf. the IK reach scale)
TABLE_MARGIN = 0.05  # m: H stays this far inside the table footprint
Z_BOUNDS = (0.1, 1.0)  # m, table height
YAW_BOUNDS = (-math.pi, math.pi)  # rad
REACH_SLACK = 0.15  # m beyond the wrist's reach: flange, gripper and part below the wrist
TAU_START, TAU_END = 0.05, 0.005  # rad-like: the sigmoid temperature, annealed geometrically
AGG_RATIO = 0.1  # the smooth max/min temperature, as a fraction of τ: their bias stays below ~τ
DEAD_MARGIN = -10.0  # rad-like margin of a row that fails hand-object or pad area (layout-independent)


# --------------------------------------------------------------------------------------------------
# Parameters.


def _rz(yaw: Any) -> Array:
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    z = jnp.zeros_like(c)
    o = jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


@dataclass(frozen=True, eq=False)
class LayoutParams:
    """The chosen layout parameters: names ↔ a vector (n,) ↔ ``Layout``, with bounds and projection.

    ``lower``/``upper`` (n,) are box bounds (x, y, z, base_x, base_y: m; yaw, base_yaw, table_yaw: rad);
    H's x, y (or the base's, when only the base moves) are also kept in the reach annulus
    r_min ≤ |H_xy − base_xy| ≤ r_max(z) around the robot base.

    ``table_yaw`` ψ turns the table about the vertical through H. The kernels hold the table as an
    axis-aligned box (``maps.reference.table_box``), so it is implemented in the table's frame: the
    robot base and both situations (poses and obstacles) turn by −ψ about that vertical. Gravity is
    along that axis, so the two cells differ by a rigid motion of the whole cell and every map, search
    and plan is the same: the equivalence is exact, not an approximation.
    """

    names: tuple[str, ...]
    task: Task
    lower: np.ndarray
    upper: np.ndarray
    base_xy: np.ndarray  # (2,) the task's robot base position in the world
    shoulder_z: float  # m, the shoulder height in the world
    reach: float  # m, radius of the reachable sphere about the shoulder for H
    r_min: float  # m, inner radius of the annulus

    @property
    def n(self) -> int:
        """Number of parameters."""
        return len(self.names)

    def initial(self) -> np.ndarray:
        """(n,) the task's own values."""
        H = np.asarray(self.task.table.point, dtype=np.float64)
        full = {"x": H[0], "y": H[1], "z": H[2], "base_x": self.base_xy[0], "base_y": self.base_xy[1]}
        return np.array([full.get(k, 0.0) for k in self.names], dtype=np.float64)

    def values(self, vec: Any) -> dict[str, float]:
        """{name: float} of a vector (n,)."""
        v = np.asarray(vec, dtype=np.float64).reshape(-1)
        return {k: float(x) for k, x in zip(self.names, v, strict=True)}

    def vector(self, values: dict[str, float]) -> np.ndarray:
        """(n,) from {name: value}; missing names take the task's values."""
        init = self.initial()
        return np.array([values.get(k, init[a]) for a, k in enumerate(self.names)], dtype=np.float64)

    def _get(self, vec: Any, name: str, default: Any) -> Any:
        return vec[self.names.index(name)] if name in self.names else default

    def table_point(self, vec: Any) -> np.ndarray:
        """(3,) H, m, of a vector (numpy)."""
        H = np.asarray(self.task.table.point, dtype=np.float64).copy()
        v = np.asarray(vec, dtype=np.float64)
        for a, k in enumerate("xyz"):
            if k in self.names:
                H[a] = v[self.names.index(k)]
        return H

    def yaw(self, vec: Any) -> float:
        """The base yaw (rad) of a vector (``yaw`` or ``base_yaw``; 0 when neither is a parameter)."""
        v = np.asarray(vec, dtype=np.float64)
        return float(self._get(v, "base_yaw", self._get(v, "yaw", 0.0)))

    def T_table_world(self, vec: Any) -> Any:
        """(4, 4) the rigid turn by −table_yaw about the vertical through H (identity without it).

        Maps the cell's world frame to the table's, in which the kernels' table is axis-aligned; numpy
        for a numpy ``vec``, jax (differentiable) otherwise.
        """
        xp: Any = np if isinstance(vec, np.ndarray) else jnp
        v = xp.asarray(vec)
        dtype = v.dtype if xp is jnp else np.float64
        psi = self._get(v, "table_yaw", None)
        if psi is None:
            return xp.eye(4, dtype=dtype)
        H0 = xp.asarray(self.task.table.point, dtype=dtype)
        H = xp.stack([self._get(v, k, H0[a]) for a, k in enumerate("xyz")])
        c, s = xp.cos(-psi), xp.sin(-psi)
        z, o = xp.zeros_like(c), xp.ones_like(c)
        R = xp.stack([xp.stack([c, -s, z]), xp.stack([s, c, z]), xp.stack([z, z, o])])
        p = H - R @ H
        top = xp.concatenate([R, p[:, None]], axis=1)
        return xp.concatenate([top, xp.asarray([[0.0, 0.0, 0.0, 1.0]], dtype=dtype)], axis=0)

    def T_world_root(self, vec: Any) -> Any:
        """(4, 4) the robot root in the table's frame: base_x, base_y, then the base yaw about the
        root's vertical, then ``T_table_world`` (numpy or jax as ``vec``)."""
        xp: Any = np if isinstance(vec, np.ndarray) else jnp
        v = xp.asarray(vec)
        dtype = v.dtype if xp is jnp else np.float64
        T = xp.asarray(self.task.T_world_root, dtype=dtype)
        p = xp.stack([self._get(v, "base_x", T[0, 3]), self._get(v, "base_y", T[1, 3]), T[2, 3]])
        R = T[:3, :3]
        yaw = self._get(v, "base_yaw", self._get(v, "yaw", None))
        if yaw is not None:
            R = (_rz(yaw) if xp is jnp else np.asarray(_rz(float(yaw)), dtype=np.float64)) @ R
        top = xp.concatenate([R, p[:, None]], axis=1)
        T = xp.concatenate([top, xp.asarray([[0.0, 0.0, 0.0, 1.0]], dtype=dtype)], axis=0)
        return self.T_table_world(v) @ T

    def base_xy_of(self, vec: Any) -> np.ndarray:
        """(2,) the robot base position in the table's frame, m (numpy)."""
        return np.asarray(self.T_world_root(np.asarray(vec, dtype=np.float64)), dtype=np.float64)[
            :2, 3
        ].copy()

    def layout(self, vec: Float[Array, " n"]) -> Layout:
        """The ``Layout`` of a vector (differentiable; dtype of ``vec``)."""
        dtype = vec.dtype
        H0 = jnp.asarray(self.task.table.point, dtype=dtype)
        H = jnp.stack([self._get(vec, k, H0[a]) for a, k in enumerate("xyz")])
        center = H[:2] if self.task.table.center_follows_point else jnp.asarray(self.task.table.center, dtype)
        return Layout(H, center, self.T_world_root(vec))

    def task_at(self, vec: Any) -> Task:
        """The task of a vector, in the table's frame: H (``with_overrides``), the base pose, and both
        situations turned by ``T_table_world`` (the ``table_yaw`` equivalence of the class doc)."""
        v = np.asarray(vec, dtype=np.float64)
        task = self.task.with_overrides(table_point=self.table_point(v))
        task = replace(task, T_world_root=np.asarray(self.T_world_root(v), dtype=np.float64))
        if "table_yaw" in self.names:
            T = np.asarray(self.T_table_world(v), dtype=np.float64)
            if task.start.pick is not None:
                task = replace(task, start=replace(task.start, pick=turn_situation(task.start.pick, T)))
            if task.goal.place is not None:
                task = replace(task, goal=replace(task.goal, place=turn_situation(task.goal.place, T)))
        return task

    def r_max(self, z: float) -> float:
        """Outer radius (m) of the reach annulus at table height ``z``."""
        dz = z - self.shoulder_z
        return math.sqrt(max(self.reach**2 - dz**2, 0.0))

    @property
    def moves_h(self) -> bool:
        """Whether H's x or y is a parameter."""
        return "x" in self.names or "y" in self.names

    @property
    def moves_base(self) -> bool:
        """Whether the base's x or y is a parameter."""
        return "base_x" in self.names or "base_y" in self.names

    def project(self, vec: Any) -> np.ndarray:
        """The nearest point (approximately: box, then radial) of the bounds."""
        v = np.clip(np.asarray(vec, dtype=np.float64), self.lower, self.upper)
        if self.moves_h or self.moves_base:
            H = self.table_point(v)
            base = self.base_xy_of(v)
            d = H[:2] - base
            r = float(np.hypot(*d))
            lo, hi = self.r_min, max(self.r_max(float(H[2])), self.r_min)
            if r < lo or r > hi:
                d_new = d * (np.clip(r, lo, hi) / max(r, 1e-12)) if r > 1e-12 else np.array([lo, 0.0])
                if self.moves_h:  # H moves radially about the base
                    for a, k in enumerate("xy"):
                        if k in self.names:
                            v[self.names.index(k)] = base[a] + d_new[a]
                else:  # the base moves radially about H (in the task's frame: table_yaw keeps |d|)
                    T0 = np.asarray(self.T_table_world(v), dtype=np.float64)
                    shift = T0[:2, :2].T @ (d - d_new)
                    for a, k in enumerate(("base_x", "base_y")):
                        if k in self.names:
                            v[self.names.index(k)] += shift[a]
            v = np.clip(v, self.lower, self.upper)
        return v

    def contains(self, vec: Any, tol: float = 1e-9) -> bool:
        """Whether ``vec`` lies in the box and the reach annulus (within ``tol``)."""
        v = np.asarray(vec, dtype=np.float64)
        if np.any(v < self.lower - tol) or np.any(v > self.upper + tol):
            return False
        if self.moves_h or self.moves_base:
            H = self.table_point(v)
            r = float(np.hypot(*(H[:2] - self.base_xy_of(v))))
            return self.r_min - tol <= r <= self.r_max(float(H[2])) + tol
        return True

    def normalise(self, vec: Any) -> np.ndarray:
        """(n,) in [0, 1] per box bound."""
        return (np.asarray(vec, dtype=np.float64) - self.lower) / (self.upper - self.lower)

    def denormalise(self, u: Any) -> np.ndarray:
        """Inverse of ``normalise``."""
        return self.lower + np.asarray(u, dtype=np.float64) * (self.upper - self.lower)


def turn_situation(situation: Situation, T: np.ndarray) -> Situation:
    """``situation`` moved rigidly by ``T`` (4, 4): the object's pose and every obstacle's."""
    return Situation(
        T @ np.asarray(situation.T_world_object, dtype=np.float64),
        tuple(
            replace(b, T_world_box=T @ np.asarray(b.T_world_box, dtype=np.float64))
            for b in situation.obstacles
        ),
    )


def layout_params(
    model: Model, names: tuple[str, ...] | list[str] = ("x", "y"), *, margin: float = TABLE_MARGIN
):
    """``LayoutParams`` for ``names`` ⊆ ``PARAMETER_NAMES`` of the model's task (bounds: module doc).

    ``yaw`` is the older name of ``base_yaw`` (the same turn of the base about its own vertical); a set
    naming both is refused.
    """
    names = tuple(names)
    if (
        not names
        or len(set(names)) != len(names)
        or any(k not in PARAMETER_NAMES for k in names)
        or {"yaw", "base_yaw"} <= set(names)
    ):
        raise ValueError(
            f"layout parameters must be distinct names among {PARAMETER_NAMES} (yaw is base_yaw), got {names!r}"
        )
    task = model.task
    center = np.asarray(task.table.center, dtype=np.float64)
    half = 0.5 * np.asarray(task.table.size, dtype=np.float64) - margin
    if np.any(half < 0):
        raise ValueError(f"table footprint {task.table.size} is smaller than twice the margin {margin} m")
    T = np.asarray(task.T_world_root, dtype=np.float64)
    box = {
        "x": (center[0] - half[0], center[0] + half[0]),
        "y": (center[1] - half[1], center[1] + half[1]),
        "z": Z_BOUNDS,
        "yaw": YAW_BOUNDS,
        "base_yaw": YAW_BOUNDS,
        "table_yaw": YAW_BOUNDS,
        "base_x": (T[0, 3] - BASE_RANGE, T[0, 3] + BASE_RANGE),
        "base_y": (T[1, 3] - BASE_RANGE, T[1, 3] + BASE_RANGE),
    }
    robot = model.robot
    assert robot is not None
    p = robot.ik_params
    if robot.is_opw:
        p_shoulder = np.asarray(p.p_root_base, dtype=np.float64) + np.array([0.0, 0.0, float(p.c1)])
        wrist = float(p.c2) + math.hypot(float(p.a2), float(p.c3))
        reach = wrist + float(p.c4) + REACH_SLACK
        r_min = abs(float(p.b)) + 0.05
    else:  # a rough sphere about the root for other arms
        p_shoulder = np.zeros(3)
        reach = 2.0 * float(robot.ik_params.reach_scale) + REACH_SLACK
        r_min = 0.1
    shoulder_world = T[:3, :3] @ p_shoulder + T[:3, 3]
    lower = np.array([box[k][0] for k in names], dtype=np.float64)
    upper = np.array([box[k][1] for k in names], dtype=np.float64)
    return LayoutParams(
        names=names,
        task=task,
        lower=lower,
        upper=upper,
        base_xy=T[:2, 3].copy(),
        shoulder_z=float(shoulder_world[2]),
        reach=reach,
        r_min=r_min,
    )


# --------------------------------------------------------------------------------------------------
# The metric, exact and smooth.


def pair_connectivity(grid: Bool[np.ndarray, "n_grasp n_place n_theta n_phi"]) -> np.ndarray:
    """(n_grasp, n_grasp) bool: classes a, b share some (j, φ) that each holds at some ϑ (diagonal False)."""
    holds = np.any(grid, axis=2).reshape(grid.shape[0], -1)  # (n_grasp, n_place·n_phi)
    both = (holds[:, None, :] & holds[None, :, :]).any(axis=2)
    np.fill_diagonal(both, False)
    return both


def exact_metric_of_grid(grid: Bool[np.ndarray, "n_grasp n_place n_theta n_phi"]) -> float:
    """The metric (``METRIC``) of a boolean map: connected ordered pairs a ≠ b / n_grasp·(n_grasp − 1)."""
    n = grid.shape[0]
    if n < 2:
        return 0.0
    return float(pair_connectivity(grid).sum() / (n * (n - 1)))


@dataclass(eq=False)
class Objective:
    """Smooth metric and exact metric of one model at one resolution, with an evaluation counter.

    Not frozen: an evaluator with state (its counter and its compiled value-and-gradient function),
    built per optimisation, not a static model.
    """

    mm: MapModel
    params: LayoutParams
    n_theta: int
    n_phi: int
    rows_i: np.ndarray  # (n_row,) class of each alive (i, ϑ) row
    rows_theta: np.ndarray  # (n_row,) rad
    rows_a: np.ndarray  # (n_row,) index of ϑ in the grid
    batch_size: int = 64
    dtype: Any = jnp.float64
    counter: dict = field(default_factory=lambda: {"smooth": 0, "exact": 0})
    compiled_value_and_grad: Any = field(default=None, init=False, repr=False)

    @property
    def evaluations(self) -> int:
        """Maps computed so far (smooth ones with derivatives, and exact ones)."""
        return int(self.counter["smooth"] + self.counter["exact"])

    def pair_margins(self, vec: Float[Array, " n"], tau: Float[Array, ""]) -> Array:
        """(n_grasp, n_grasp) smooth margin (rad-like) of "a and b are joined by one regrasp".

        M_ab = smax_(j,φ) smin(smax_ϑ m(a, j, ϑ, φ), smax_ϑ m(b, j, ϑ, φ)), smooth max/min at
        temperature ``AGG_RATIO·tau``; rows failing hand-object or pad area count as ``DEAD_MARGIN``.
        """
        n_grasp, n_place, n_phi = self.mm.n_grasp, self.mm.n_place, self.n_phi
        t_agg = AGG_RATIO * tau
        full = self.cell_grid(vec, tau)
        holds = smooth_max(full, t_agg, axis=1).reshape(n_grasp, n_place * n_phi)  # ∃ϑ per (i, j, φ)
        both = smooth_min(holds[:, None, :], holds[None, :, :], t_agg)
        return smooth_max(both, t_agg, axis=2)

    def cell_grid(
        self, vec: Float[Array, " n"], tau: Float[Array, ""]
    ) -> Float[Array, "n_grasp n_theta n_place n_phi"]:
        """Every cell's smooth margin (rad-like) at ``vec``; ``DEAD_MARGIN`` where the row is dead."""
        mm = self.mm
        full = jnp.full((mm.n_grasp, self.n_theta, mm.n_place, self.n_phi), DEAD_MARGIN, dtype=vec.dtype)
        if len(self.rows_i):
            with jax.numpy_rank_promotion("allow"):  # the reference kernels broadcast by rank
                full = self._cells(vec, AGG_RATIO * tau, full)
        return full

    def _cells(self, vec: Array, t_agg: Array, full: Array) -> Array:
        """``full`` (n_grasp, n_theta, n_place, n_phi) with the alive rows' cell margins written in."""
        mm = self.mm
        n_place, n_phi, n_row = mm.n_place, self.n_phi, len(self.rows_i)
        dtype = vec.dtype
        layout = self.params.layout(vec)
        phi = jnp.asarray(grid_angles(n_phi), dtype=dtype)
        ri = np.repeat(self.rows_i, n_place).astype(np.int32)
        rj = np.tile(np.arange(n_place), n_row).astype(np.int32)
        rt = np.repeat(self.rows_theta, n_place)
        n = len(ri)
        sel = np.concatenate([np.arange(n), np.zeros((-n) % self.batch_size, dtype=np.int64)])

        def row(args):
            i, j, t = args
            return jax.vmap(lambda ph: cell_margin(mm, layout, i, j, t, ph, t_agg))(phi)

        xs = (jnp.asarray(ri[sel]), jnp.asarray(rj[sel]), jnp.asarray(rt[sel], dtype=dtype))
        m = jax.lax.map(row, xs, batch_size=self.batch_size)[:n]  # (n, n_phi)
        a = np.repeat(self.rows_a, n_place)
        return full.at[ri, a, rj].set(m)

    def soft_pairs(self, vec: Float[Array, " n"], tau: Float[Array, ""]) -> Array:
        """(n_grasp, n_grasp) soft truth σ(M_ab / τ) that a, b are joined by one regrasp (diagonal 0)."""
        n = self.mm.n_grasp
        return jax.nn.sigmoid(self.pair_margins(vec, tau) / tau) * (1.0 - jnp.eye(n, dtype=vec.dtype))

    def soft_metric(self, vec: Float[Array, " n"], tau: Float[Array, ""]) -> Array:
        """() the smooth metric at ``vec`` and temperature ``tau`` (rad-like)."""
        n = self.mm.n_grasp
        if n < 2:
            return jnp.zeros((), dtype=vec.dtype)
        return jnp.sum(self.soft_pairs(vec, tau)) / (n * (n - 1))

    def value_and_grad(self, vec: Any, tau: float) -> tuple[float, np.ndarray]:
        """Smooth metric and its gradient (n,) by forward mode; counts one evaluation."""
        if self.compiled_value_and_grad is None:
            self.compiled_value_and_grad = forward_value_and_grad(self.soft_metric)
        self.counter["smooth"] += 1
        with in_precision(self.dtype):
            val, g = self.compiled_value_and_grad(
                jnp.asarray(vec, dtype=self.dtype), jnp.asarray(tau, dtype=self.dtype)
            )
        return float(val), np.asarray(g, dtype=np.float64)

    def exact_map(self, vec: Any):
        """The exact ``FeasibilityMap`` at ``vec``: the model's task with H and yaw overridden."""
        task = self.params.task_at(vec)
        model = replace(self.mm.model, task=task)
        self.counter["exact"] += 1
        with in_precision(self.dtype), jax.numpy_rank_promotion("allow"):
            layout = mtypes.layout_of(model, self.dtype)
            return compute_map(self.mm, layout, self.n_theta, self.n_phi, progress=False)

    def exact(self, vec: Any) -> float:
        """The exact metric at ``vec``; counts one evaluation."""
        return exact_metric_of_grid(self.exact_map(vec).grid)


def forward_value_and_grad(metric: Any) -> Any:
    """jit of (vec (n,), τ) → (metric(vec, τ), its gradient (n,)): forward mode, one pass for both."""

    def vg(v, t):
        def f(v):
            val = metric(v, t)
            return val, val

        g, val = jax.jacfwd(f, has_aux=True)(v)
        return val, g

    return jax.jit(vg, compiler_options=compiler_options())


def smooth_max(x: Array, t: Any, axis: int) -> Array:
    """t·logsumexp(x / t) along ``axis``: ≥ max, within t·log(n) of it."""
    return t * jax.nn.logsumexp(x / t, axis=axis)


def smooth_min(a: Array, b: Array, t: Any) -> Array:
    """−t·log(e^(−a/t) + e^(−b/t)): ≤ min(a, b), within t·log 2 of it (broadcasts)."""
    return -t * jnp.logaddexp(-a / t, -b / t)


def cell_margin(mm: MapModel, layout: Layout, i, j, theta, phi, t) -> Array:
    """() rad-like margin of ONE cell's layout-dependent constraints, > 0 ≈ feasible (smooth at ``t``).

    smin(hand_table / L, smax_b smin(ik_b, arm_table_b / L, arm_part_b / L)) with L = ``LENGTH_SCALE``.
    """
    m = ref.cell_margins(mm, layout, i, j, theta, phi)
    branch = smooth_min(
        smooth_min(m["ik"], m["arm_table"] / LENGTH_SCALE, t), m["arm_part"] / LENGTH_SCALE, t
    )
    return smooth_min(m["hand_table"] / LENGTH_SCALE, smooth_max(branch, t, axis=0), t)


def in_precision(dtype: Any) -> contextlib.AbstractContextManager:
    """The JAX setting a ``dtype`` computation needs: float64 on (a thread-local setting), else as it is.

    Without it a float64 objective would run in float32 wherever the caller has not enabled float64
    (the command line does not): JAX truncates the arrays and says so only in a warning.
    """
    return jax.enable_x64(True) if jnp.dtype(dtype) == jnp.float64 else contextlib.nullcontext()


def alive_rows(mm: MapModel, n_theta: int, dtype: Any = jnp.float64) -> tuple[np.ndarray, np.ndarray]:
    """(class, ϑ index) of the rows that pass hand-object and pad area (they do not depend on the layout)."""
    theta = grid_angles(n_theta)
    ii, tt = np.meshgrid(np.arange(mm.n_grasp), theta, indexing="ij")
    ho = jax.jit(jax.vmap(lambda a, t: ref.hand_object_margin(mm, a, t, dtype)))
    with in_precision(dtype), jax.numpy_rank_promotion("allow"):
        hand_ok = np.asarray(
            ho(jnp.asarray(ii.ravel(), dtype=jnp.int32), jnp.asarray(tt.ravel(), dtype=dtype))
        )
    ok = (hand_ok.reshape(ii.shape) > 0) & (ref.contact_area_margin(mm, theta) >= -AREA_ROUNDOFF)
    aa = np.broadcast_to(np.arange(n_theta), ii.shape)
    return ii[ok].astype(np.int32), aa[ok].astype(np.int32)


def objective(
    mm: MapModel,
    params: LayoutParams,
    resolution: tuple[int, int] = (36, 36),
    *,
    dtype: Any = jnp.float64,
    batch_size: int = 64,
) -> Objective:
    """The ``Objective`` of a map model and parameter set at ``resolution`` = (n_theta, n_phi)."""
    n_theta, n_phi = (int(r) for r in resolution)
    ri, ra = alive_rows(mm, n_theta, dtype)
    theta = grid_angles(n_theta)
    return Objective(mm, params, n_theta, n_phi, ri, theta[ra], ra, batch_size=batch_size, dtype=dtype)


# --------------------------------------------------------------------------------------------------
# Search.


def _halton(k: int, n: int) -> np.ndarray:
    """The k-th point (k ≥ 1) of the Halton sequence in [0, 1]^n (bases 2, 3, 5, …, 19)."""
    out = []
    for base in (2, 3, 5, 7, 11, 13, 17, 19)[:n]:
        f, r, i = 1.0, 0.0, k
        while i > 0:
            f /= base
            r += f * (i % base)
            i //= base
        out.append(r)
    return np.array(out)


def starts(params: LayoutParams, n_starts: int = 3) -> list[np.ndarray]:
    """The task's own values, then Halton points of the bounds (projected into them)."""
    out = [params.project(params.initial())]
    k = 1
    while len(out) < n_starts:
        out.append(params.project(params.denormalise(0.15 + 0.7 * _halton(k, params.n))))
        k += 1
    return out


class Evaluator(Protocol):
    """What ``optimise`` and the baselines need: bounds, a smooth value with its gradient, an exact score.

    ``Objective`` (one task's connectivity) and ``family.FamilyObjective`` (a family's regrasp score).
    """

    @property
    def params(self) -> LayoutParams: ...

    @property
    def evaluations(self) -> int: ...

    def value_and_grad(self, vec: Any, tau: float) -> tuple[float, np.ndarray]: ...

    def exact(self, vec: Any) -> float: ...


@dataclass
class OptimiseResult:
    """What ``optimise`` found: best vector, its exact metric, the paths, and the evaluation count."""

    values: np.ndarray
    metric: float
    initial_metric: float
    evaluations: int
    paths: list[list[np.ndarray]]
    soft: list[list[float]]
    end_metrics: list[float]
    history: list[tuple[int, float]] = field(default_factory=list)  # (evaluations so far, best exact)


def optimise(
    obj: Evaluator,
    *,
    n_starts: int = 3,
    steps: int = 5,
    learning_rate: float = 0.12,
    tau: tuple[float, float] = (TAU_START, TAU_END),
    initial_metric: float | None = None,
) -> OptimiseResult:
    """Projected Adam on the normalised parameters from ``n_starts`` starts, τ annealed geometrically.

    Each step takes one smooth evaluation (value and forward-mode gradient); each start's end point is
    scored exactly; the best exact point, or the initial one when none beats it, is returned.
    """
    p = obj.params
    before = obj.evaluations
    x0 = p.project(p.initial())
    m0 = obj.exact(x0) if initial_metric is None else initial_metric
    best_x, best_m = x0, m0
    history = [(obj.evaluations - before + (initial_metric is not None), m0)]
    taus = np.geomspace(tau[0], tau[1], max(steps, 1))
    paths, softs, ends = [], [], []
    for x_start in starts(p, n_starts):
        opt = optax.adam(learning_rate)
        u = jnp.asarray(p.normalise(x_start))
        state = opt.init(u)
        path, soft = [p.denormalise(u)], []
        for k in range(steps):
            x = p.denormalise(u)
            val, g = obj.value_and_grad(x, float(taus[k]))
            soft.append(val)
            g_u = jnp.asarray(-g * (p.upper - p.lower))  # maximise: descend on −metric
            updates, state = opt.update(g_u, state, u)
            u = jnp.asarray(p.normalise(p.project(p.denormalise(optax.apply_updates(u, updates)))))
            path.append(p.denormalise(u))
        x_end = path[-1]
        m_end = obj.exact(x_end)
        paths.append(path)
        softs.append(soft)
        ends.append(m_end)
        if m_end > best_m:
            best_x, best_m = x_end, m_end
        history.append((obj.evaluations - before + (initial_metric is not None), best_m))
    return OptimiseResult(best_x, best_m, m0, obj.evaluations - before, paths, softs, ends, history)


@dataclass
class GridResult:
    """The grid search: axes, exact metric per point (NaN outside the bounds), the best, its count."""

    xs: list[np.ndarray]
    metric: np.ndarray
    values: np.ndarray
    best: float
    evaluations: int
    history: list[tuple[int, float]] = field(default_factory=list)  # (evaluations so far, best exact)
    points: list[np.ndarray] = field(default_factory=list)  # the design's points (Halton), in order


def grid_search(obj: Evaluator, n: int | tuple[int, ...] = 15) -> GridResult:
    """Exact metric on an n × n (× …) grid of the box bounds; points outside the reach are skipped."""
    p = obj.params
    counts = (n,) * p.n if isinstance(n, int) else tuple(n)
    xs = [np.linspace(lo, hi, c) for lo, hi, c in zip(p.lower, p.upper, counts, strict=True)]
    metric = np.full(counts, np.nan)
    before = obj.evaluations
    best_v, best_m = None, -np.inf
    history: list[tuple[int, float]] = []
    for idx in np.ndindex(*counts):
        v = np.array([xs[a][idx[a]] for a in range(p.n)])
        if not p.contains(v):
            continue
        metric[idx] = obj.exact(v)
        if metric[idx] > best_m:
            best_v, best_m = v, float(metric[idx])
        history.append((obj.evaluations - before, best_m))
    if best_v is None:
        raise ValueError("no grid point lies inside the layout bounds")
    return GridResult(xs, metric, best_v, best_m, obj.evaluations - before, history)


def halton_search(obj: Evaluator, n_evaluations: int) -> GridResult:
    """Exact metric at the first ``n_evaluations`` points of a scrambled-free Halton design of the bounds.

    The baseline for more than 3 parameters, where a grid of the same budget has 2 or 3 samples per
    axis; points outside the reach are projected into it (so every evaluation counts). ``xs`` and
    ``metric`` hold the design (one axis per parameter is meaningless here: ``metric`` is (n,)).
    """
    p = obj.params
    before = obj.evaluations
    pts = [p.project(p.denormalise(u)) for u in halton_points(n_evaluations, p.n)]
    metric = np.full(len(pts), np.nan)
    best_v, best_m = pts[0], -np.inf
    history: list[tuple[int, float]] = []
    for k, v in enumerate(pts):
        metric[k] = obj.exact(v)
        if metric[k] > best_m:
            best_v, best_m = v, float(metric[k])
        history.append((obj.evaluations - before, best_m))
    return GridResult([], metric, best_v, best_m, obj.evaluations - before, history, pts)


def halton_points(n_points: int, dim: int) -> np.ndarray:
    """(n_points, dim) the Halton sequence from its first point (scipy.stats.qmc, unscrambled)."""
    from scipy.stats import qmc

    return qmc.Halton(d=dim, scramble=False).random(n_points + 1)[1:]  # point 0 is the corner 0


# --------------------------------------------------------------------------------------------------
# Report and pictures.


def _entry(params: LayoutParams, vec: Any, metric: float, evaluations: int | None = None) -> dict[str, Any]:
    d: dict[str, Any] = {
        "values": params.values(vec),
        "table_point": [float(v) + 0.0 for v in params.table_point(vec)],
        "metric": float(metric),
    }
    if evaluations is not None:
        d["evaluations"] = int(evaluations)
    return d


def layout_report(
    task: Task,
    params: tuple[str, ...] | list[str] = ("x", "y"),
    resolution: tuple[int, int] = (36, 36),
    *,
    model: Model | None = None,
    grid: int | tuple[int, ...] = 15,
    n_starts: int = 3,
    steps: int = 5,
    learning_rate: float = 0.12,
    tau: tuple[float, float] = (TAU_START, TAU_END),
    margin: float = TABLE_MARGIN,
    with_grid: bool = True,
) -> dict[str, Any]:
    """The ``regrasp-layout/1`` object for ``task`` (plus ``path``, ``resolution`` and ``grid`` for pictures).

    ``path``: one list of parameter dicts per start, the optimiser's iterates; ``grid``: the axes and
    exact metric of the grid search (NaN → null outside the bounds). ``with_grid=False`` skips the
    baseline (``grid_search`` is then null); beyond 3 parameters the baseline is ``halton_search``
    with the grid's budget (and there is no ``grid``).
    """
    from regrasp_jax.model import load_model

    # its metric reads the map and the plans' joints of a 6R arm: a 7-joint arm stops here
    require_six_joint_arm(task.robot_source, "layouts")
    model = model if model is not None else load_model(task)
    if model.task is not task:
        model = replace(model, task=task)
    mm = mtypes.map_model(model)
    lp = layout_params(model, tuple(params), margin=margin)
    obj = objective(mm, lp, resolution)
    x0 = lp.project(lp.initial())
    m0 = obj.exact(x0)
    res = optimise(
        obj, n_starts=n_starts, steps=steps, learning_rate=learning_rate, tau=tau, initial_metric=m0
    )
    report: dict[str, Any] = {
        "schema": SCHEMA,
        "metric": METRIC,
        "parameters": list(lp.names),
        "initial": _entry(lp, x0, m0),
        "optimised": _entry(lp, res.values, res.metric, res.evaluations + 1),  # + the initial map
        "grid_search": None,
        "resolution": [obj.n_theta, obj.n_phi],
        "path": [[lp.values(v) for v in path] for path in res.paths],
    }
    if with_grid and lp.n > 3:  # a grid of the same budget would have 2 or 3 samples per axis
        h = halton_search(obj, int(np.prod((grid,) * lp.n if isinstance(grid, int) else grid)))
        report["grid_search"] = _entry(lp, h.values, h.best, h.evaluations)
    elif with_grid:
        g = grid_search(obj, grid)
        report["grid_search"] = _entry(lp, g.values, g.best, g.evaluations)
        report["grid"] = {
            "axes": {k: [float(v) for v in xs] for k, xs in zip(lp.names, g.xs, strict=True)},
            "metric": [None if np.isnan(v) else float(v) for v in g.metric.ravel()],
            "shape": list(g.metric.shape),
        }
    return report


def layout_figures(report: dict[str, Any], *, title: str | None = None) -> dict[str, Any]:
    """Matplotlib figures of a report: ``heatmap`` and ``history``, each where the report has its data.

    ``heatmap``: the exact metric over the table's x, y with the paths on it (needs the report's ``grid``
    with x and y among the parameters; other parameters are not drawn). ``history``: the best exact
    metric against evaluations, one step line per method of the report's ``history``.
    """
    import matplotlib.pyplot as plt

    figs: dict[str, Any] = {}
    if report.get("history"):
        figs["history"] = history_figure(report)
    grid = report.get("grid")
    if not grid or not {"x", "y"} <= set(grid["axes"]):
        return figs
    names = list(report["parameters"])
    metric = np.array([np.nan if v is None else v for v in grid["metric"]], dtype=float).reshape(
        grid["shape"]
    )
    ix, iy = names.index("x"), names.index("y")
    other = [a for a in range(len(names)) if a not in (ix, iy)]
    if other:  # a slice through the grid's best point on the other axes
        best = np.unravel_index(np.nanargmax(metric), metric.shape)
        metric = metric[tuple(slice(None) if a in (ix, iy) else best[a] for a in range(len(names)))]
    if ix > iy:
        metric = metric.T
    xs, ys = np.asarray(grid["axes"]["x"]), np.asarray(grid["axes"]["y"])
    fig, ax = plt.subplots(figsize=(6, 5))
    dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.01
    dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.01
    im = ax.imshow(
        metric.T,
        origin="lower",
        extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy),
        cmap="viridis",
        vmin=0.0,
        vmax=1.0,
        aspect="equal",
    )
    fig.colorbar(im, ax=ax, label=_metric_label(report))
    for k, path in enumerate(report.get("path", [])):
        px = [p["x"] for p in path]
        py = [p["y"] for p in path]
        ax.plot(px, py, "-o", ms=3, color="w" if k == 0 else f"C{k}", label=f"start {k}")
    for key, marker, color in (("initial", "s", "w"), ("optimised", "*", "r"), ("grid_search", "x", "k")):
        e = report.get(key)
        if e:
            ax.plot(e["values"]["x"], e["values"]["y"], marker, ms=12, color=color, mec="k", label=key)
    ax.set_xlabel("H.x (m)")
    ax.set_ylabel("H.y (m)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "exact metric over the table, optimiser paths")
    figs["heatmap"] = fig
    return figs


def _metric_label(report: dict[str, Any]) -> str:
    """The report's metric in a few words (its name, before the colon of ``report["metric"]``)."""
    return str(report.get("metric", METRIC)).split(":")[0]


def history_figure(report: dict[str, Any], *, title: str | None = None) -> Any:
    """The best exact metric against evaluations spent: one step line per method of ``report["history"]``."""
    import matplotlib.pyplot as plt

    names = {"optimised": "optimiser", "grid_search": f"baseline: {report.get('baseline') or 'grid'}"}
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for key, hist in report["history"].items():
        ev, best = zip(*hist, strict=True)
        ax.step(ev, best, where="post", marker="o", ms=3, label=names.get(key, key))
    ax.set_xscale("log")  # the baseline spends 10 to 100 times the optimiser's evaluations
    ax.set_xlabel("evaluations")
    ax.set_ylabel(f"best {_metric_label(report)}")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title or "best exact metric against evaluations", fontsize=9)
    fig.tight_layout()
    return fig


def slice_figure(rows: dict[str, Any], title: str | None = None) -> Any:
    """The exact metric (steps) and the surrogate at each τ along a slice (``layout.family.family_slice``).

    rows: ``{"t": [n], "exact": [n], "surrogate": {τ: [n]}}``; t from 0 (the segment's start) to 1.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.step(rows["t"], rows["exact"], where="mid", color="k", label="exact: mean 1/(1 + regrasps)")
    for tau, vals in rows["surrogate"].items():
        ax.plot(rows["t"], vals, "-o", ms=3, label=f"surrogate, τ = {tau}")
    ax.set_xlabel("t: initial layout (0) to the other end (1)")
    ax.set_ylabel("family metric")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "exact metric and surrogate along a segment", fontsize=9)
    fig.tight_layout()
    return fig


__all__ = [
    "AGG_RATIO",
    "BASE_RANGE",
    "DEAD_MARGIN",
    "LENGTH_SCALE",
    "METRIC",
    "PARAMETER_NAMES",
    "SCHEMA",
    "Evaluator",
    "GridResult",
    "LayoutParams",
    "Objective",
    "OptimiseResult",
    "alive_rows",
    "cell_margin",
    "exact_metric_of_grid",
    "forward_value_and_grad",
    "grid_search",
    "halton_points",
    "halton_search",
    "history_figure",
    "layout_figures",
    "layout_params",
    "layout_report",
    "objective",
    "optimise",
    "pair_connectivity",
    "slice_figure",
    "smooth_max",
    "smooth_min",
    "starts",
    "turn_situation",
]
