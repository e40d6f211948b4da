"""A product family's layout: several tasks sharing robot, gripper and cell, optimised together.

**The exact metric** (``FAMILY_METRIC``): the mean over the tasks of 1/(1 + r), r the number of table
put-downs (regrasps, Tournassoud et al. 1987) of the plan the real planner finds at the layout
(``planning.pipeline.solve``, each task's loaded model reused), 0 for an infeasible task. The situations
count: a pick-up or destination the arm cannot reach from the layout's base makes its task infeasible.

**The smooth surrogate** follows the plan's structure with the soft logic of ``optimise``: per task,
s(i, ϑ) and g(i, ϑ) are the soft margins of holding the part in grasp (i, ϑ) at the start and at the
goal (the situation's IK, arm-obstacle and arm-part margins, smooth max over IK branches; hand-obstacle,
hand-object and pad area do not depend on the layout and are an exact mask), m(i, ϑ, j, φ) the map's
cell margins. Then P0 = ∃(i, ϑ) s ∧ g (no put-down), P1 = ∃(j, φ) [∃(a, ϑ) s ∧ m] ∧ [∃(b, ϑ) g ∧ m]
(one put-down), P2 = ∃c [c meets the start's put-downs] ∧ [c meets the goal's] (two, at class level), and
the task scores ½·σ(P0/τ) + ⅙·σ(P1'/τ) + ⅓·σ(P2'/τ) with P1' = smax(P0, P1), P2' = smax(P1', P2): 1, ½
and ⅓ for 0, 1 and 2 regrasps as τ → 0, the exact 1/(1 + r) up to r = 2 (3 or more read as 0).

**Parameters** are ``optimise.LayoutParams``' (``table_yaw`` is implemented in the table's frame, an
exact equivalence explained there). One evaluation = one layout scored: every task's plan (exact) or
every task's smooth map with its forward-mode derivatives (smooth).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.frames import grid_angles
from regrasp_jax.kinematics.ik import ik_kernel
from regrasp_jax.layout import optimise as lo
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.model import Model
from regrasp_jax.task import Situation, Task

FAMILY_METRIC = (
    "family regrasp score: the mean over the tasks of 1/(1 + regrasps) of the planner's plan at the "
    "layout (regrasps = table put-downs; 0 for an infeasible task, e.g. a pick-up or destination out of "
    "reach), on maps at the given resolution; higher is better"
)
HELD_MARGIN = 1.0  # rad-like: a start or goal given as a grasp holds it for sure (σ(1/τ) ≈ 1)


def score_of(regrasps: Sequence[int | None]) -> float:
    """The family metric of per-task regrasp counts (None = infeasible → 0)."""
    if not regrasps:
        return 0.0
    return float(np.mean([0.0 if r is None else 1.0 / (1.0 + r) for r in regrasps]))


def task_label(task: Task) -> str:
    """The task's file as given, or ``<task>`` for one built in memory."""
    return str(task.file) if task.file is not None else "<task>"


def _cell_key(task: Task) -> dict[str, Any]:
    t = task.table
    return {
        "robot": task.robot_source,
        "gripper": task.gripper_source,
        "robot_base": np.round(np.asarray(task.T_world_root, dtype=np.float64), 12).tolist(),
        "table": [np.asarray(t.point).tolist(), np.asarray(t.size).tolist(), np.asarray(t.center).tolist()],
        "arm_collision": task.arm_collision,
    }


def check_family(tasks: Sequence[Task]) -> None:
    """Refuse a family whose tasks do not share robot, gripper, robot base and table (names the file)."""
    if not tasks:
        raise RegraspInputError("a layout needs at least one task file")
    first = _cell_key(tasks[0])
    for task in tasks[1:]:
        key = _cell_key(task)
        for name in first:
            if key[name] != first[name]:
                raise RegraspInputError(
                    f"{name} differs from the first task's ({task_label(tasks[0])}): a family shares robot, "
                    "gripper, robot base and table",
                    file=task_label(task),
                    fix="give task files of one cell (only the part, start and goal may differ)",
                )


def situation_margin(
    mm: mtypes.MapModel,
    T_world_root: Float[Array, "4 4"],
    T_world_object: Float[Array, "4 4"],
    obstacle_T: Float[Array, "n_obs 4 4"],
    obstacle_half: Float[Array, "n_obs 3"],
    i: Any,
    theta: Any,
    t: Any,
) -> Array:
    """() rad-like smooth margin of grasp (i, ϑ) at a situation: its layout-dependent constraints.

    smax_b smin(ik_b, arm_obstacle_b / L, arm_part_b / L), L = ``optimise.LENGTH_SCALE``; the terms of
    ``maps.reference.situation_codes`` (hand-obstacle, which the layout cannot change, left out).
    """
    dtype = T_world_object.dtype
    L = lo.LENGTH_SCALE
    T_world_flange = T_world_object @ ref.T_object_flange_at(mm, i, theta, dtype)
    robot = mm.model.robot
    assert robot is not None
    R_wr, p_wr = T_world_root[:3, :3], T_world_root[:3, 3]
    q, _valid, ik_margin = ik_kernel(
        robot.ik_params, R_wr.T @ T_world_flange[:3, :3], R_wr.T @ (T_world_flange[:3, 3] - p_wr)
    )
    branch = lo.smooth_min(ik_margin, ref.arm_part_margin(mm, T_world_root, q, T_world_object) / L, t)
    if obstacle_T.shape[0]:
        a_root, b_root = robot.link_capsules(q)
        a_w, b_w = a_root @ R_wr.T + p_wr[None, None, :], b_root @ R_wr.T + p_wr[None, None, :]

        def gap_to(T_o, h_o):
            # the segments in the obstacle's frame, against its axis-aligned box (as situation_codes)
            a_l = (a_w - T_o[None, None, :3, 3]) @ T_o[:3, :3]
            b_l = (b_w - T_o[None, None, :3, 3]) @ T_o[:3, :3]
            gaps = ref.capsule_box_gaps(mm, a_l, b_l, jnp.zeros(3, dtype=dtype), h_o)
            return jnp.min(gaps, axis=1, initial=jnp.inf)

        arm_gap = jnp.min(jax.vmap(gap_to)(obstacle_T, obstacle_half), axis=0) - mm.clearance
        branch = lo.smooth_min(branch, arm_gap / L, t)
    return lo.smooth_max(branch, t, axis=0)


@dataclass(eq=False)
class TaskSurrogate:
    """One task's smooth regrasp score (module doc) over its ``optimise.Objective``'s cell margins."""

    obj: lo.Objective
    start_fixed: np.ndarray | None  # (n_grasp, n_theta) margins of a start given as a grasp, else None
    goal_fixed: np.ndarray | None
    hand_ok_start: np.ndarray | None  # (n_grasp, n_theta) rows alive at the pick-up (layout-free tests)
    hand_ok_goal: np.ndarray | None

    def _situation_rows(
        self, vec: Array, situation: Situation, alive: np.ndarray, t: Array
    ) -> Float[Array, "n_grasp n_theta"]:
        mm, p = self.obj.mm, self.obj.params
        dtype = vec.dtype
        T_tw = p.T_table_world(vec)
        T_wo = T_tw @ jnp.asarray(situation.T_world_object, dtype=dtype)
        obs_T, obs_half = ref.obstacle_arrays(situation.obstacles, dtype)
        obs_T = jnp.einsum("ij,njk->nik", T_tw, obs_T)
        T_wr = p.layout(vec).T_world_root
        ii, aa = np.nonzero(alive)
        theta = jnp.asarray(grid_angles(self.obj.n_theta), dtype=dtype)
        out = jnp.full(alive.shape, lo.DEAD_MARGIN, dtype=dtype)
        if len(ii) == 0:
            return out
        with jax.numpy_rank_promotion("allow"):  # the reference kernels broadcast by rank
            m = jax.vmap(lambda i, th: situation_margin(mm, T_wr, T_wo, obs_T, obs_half, i, th, t))(
                jnp.asarray(ii, dtype=jnp.int32), theta[aa]
            )
        return out.at[ii, aa].set(m)

    def ends(self, vec: Array, tau: Array) -> tuple[Array, Array]:
        """(n_grasp, n_theta) ×2: soft margins of holding each grasp at the start and at the goal."""
        t = lo.AGG_RATIO * tau
        task = self.obj.params.task
        if self.start_fixed is not None:
            s = jnp.asarray(self.start_fixed, dtype=vec.dtype)
        else:
            assert task.start.pick is not None and self.hand_ok_start is not None
            s = self._situation_rows(vec, task.start.pick, self.hand_ok_start, t)
        if self.goal_fixed is not None:
            g = jnp.asarray(self.goal_fixed, dtype=vec.dtype)
        else:
            assert task.goal.place is not None and self.hand_ok_goal is not None
            g = self._situation_rows(vec, task.goal.place, self.hand_ok_goal, t)
        return s, g

    def levels(self, vec: Float[Array, " n"], tau: Float[Array, ""]) -> Float[Array, "3"]:
        """Margins (rad-like) of "at most 0, 1, 2 regrasps" (P0, P1', P2' of the module doc)."""
        t = lo.AGG_RATIO * tau
        full = self.obj.cell_grid(vec, tau)  # (n_grasp, n_theta, n_place, n_phi)
        n_grasp = full.shape[0]
        s, g = self.ends(vec, tau)
        p0 = lo.smooth_max(lo.smooth_min(s, g, t).reshape(-1), t, axis=0)
        S = lo.smooth_max(lo.smooth_min(s[:, :, None, None], full, t).reshape(-1, full[0, 0].size), t, axis=0)
        G = lo.smooth_max(lo.smooth_min(g[:, :, None, None], full, t).reshape(-1, full[0, 0].size), t, axis=0)
        p1 = lo.smooth_max(lo.smooth_min(S, G, t), t, axis=0)
        holds = lo.smooth_max(full, t, axis=1).reshape(n_grasp, -1)  # ∃ϑ per (c, j, φ)
        A = lo.smooth_max(lo.smooth_min(S[None, :], holds, t), t, axis=1)
        B = lo.smooth_max(lo.smooth_min(G[None, :], holds, t), t, axis=1)
        p2 = lo.smooth_max(lo.smooth_min(A, B, t), t, axis=0)
        p1 = lo.smooth_max(jnp.stack([p0, p1]), t, axis=0)
        p2 = lo.smooth_max(jnp.stack([p1, p2]), t, axis=0)
        return jnp.stack([p0, p1, p2])

    def soft_score(self, vec: Float[Array, " n"], tau: Float[Array, ""]) -> Array:
        """() the task's smooth 1/(1 + regrasps), in [0, 1]."""
        sig = jax.nn.sigmoid(self.levels(vec, tau) / tau)
        return 0.5 * sig[0] + sig[1] / 6.0 + sig[2] / 3.0


def _fixed_rows(n_grasp: int, n_theta: int, cls: int, thetas: np.ndarray, alive: np.ndarray) -> np.ndarray:
    out = np.full((n_grasp, n_theta), lo.DEAD_MARGIN)
    grid = grid_angles(n_theta)
    for th in np.atleast_1d(thetas):
        d = np.abs((grid - th + np.pi) % (2 * np.pi) - np.pi)
        out[cls, int(np.argmin(d))] = HELD_MARGIN
    return np.where(alive, out, lo.DEAD_MARGIN)


def task_surrogate(obj: lo.Objective) -> TaskSurrogate:
    """The ``TaskSurrogate`` of a task's objective (its start and goal rows prepared)."""
    mm, task = obj.mm, obj.params.task
    n_grasp, n_theta = mm.n_grasp, obj.n_theta
    alive = np.zeros((n_grasp, n_theta), dtype=bool)
    alive[obj.rows_i, obj.rows_a] = True
    theta = grid_angles(n_theta)

    def hand_ok(situation: Situation) -> np.ndarray:
        ii, aa = np.nonzero(alive)
        ok = alive.copy()
        if len(ii):
            with lo.in_precision(jnp.float64), jax.numpy_rank_promotion("allow"):
                layout0 = mtypes.layout_of(mm.model, jnp.float64)
                T_wo = jnp.asarray(situation.T_world_object, dtype=jnp.float64)
                obs_T, obs_half = ref.obstacle_arrays(situation.obstacles, jnp.float64)
                codes, _ = jax.jit(
                    jax.vmap(
                        lambda i, th: ref.situation_codes(
                            mm, layout0.T_world_root, T_wo, obs_T, obs_half, i, th
                        )
                    )
                )(jnp.asarray(ii, dtype=jnp.int32), jnp.asarray(theta[aa]))
            ok[ii, aa] = np.asarray(codes) != mtypes.HAND_OBSTACLE
        return ok

    start_fixed = goal_fixed = hs = hg = None
    if task.start.pick is None:
        assert task.start.grasp_class is not None and task.start.theta is not None
        start_fixed = _fixed_rows(
            n_grasp, n_theta, task.start.grasp_class, np.array([task.start.theta]), alive
        )
    else:
        hs = hand_ok(task.start.pick)
    if task.goal.place is None:
        assert task.goal.grasp_class is not None and task.goal.theta_range is not None
        lo_, hi_ = task.goal.theta_range
        inside = theta[((theta - lo_) % (2 * np.pi)) <= ((hi_ - lo_) % (2 * np.pi))]
        goal_fixed = _fixed_rows(
            n_grasp,
            n_theta,
            task.goal.grasp_class,
            inside if len(inside) else np.array([0.5 * (lo_ + hi_)]),
            alive,
        )
    else:
        hg = hand_ok(task.goal.place)
    return TaskSurrogate(obj, start_fixed, goal_fixed, hs, hg)


@dataclass(eq=False)
class FamilyObjective:
    """The family's smooth and exact metrics at one resolution, with an evaluation counter.

    Not frozen: an evaluator with state (counter, compiled derivative, a cache of exact plans by layout).
    """

    tasks: list[Task]
    models: list[Model]
    surrogates: list[TaskSurrogate]
    resolution: tuple[int, int]
    refine_phi: bool = True
    dtype: Any = jnp.float64
    counter: dict = field(default_factory=lambda: {"smooth": 0, "exact": 0})
    plans: dict = field(default_factory=dict)  # layout vector (rounded) → regrasps per task
    compiled_value_and_grad: Any = field(default=None, init=False, repr=False)

    @property
    def params(self) -> lo.LayoutParams:
        """The first task's parameters (the family shares the cell, so the bounds are everyone's)."""
        return self.surrogates[0].obj.params

    @property
    def evaluations(self) -> int:
        """Layouts scored so far (smooth with derivatives, and exact)."""
        return int(self.counter["smooth"] + self.counter["exact"])

    def soft_metric(self, vec: Float[Array, " n"], tau: Float[Array, ""]) -> Array:
        """() the smooth family metric: the mean of the tasks' ``soft_score``."""
        return jnp.mean(jnp.stack([s.soft_score(vec, tau) for s in self.surrogates]))

    def value_and_grad(self, vec: Any, tau: float) -> tuple[float, np.ndarray]:
        """Smooth metric and its gradient (n,) by forward mode; counts one evaluation."""
        if self.compiled_value_and_grad is None:
            self.compiled_value_and_grad = lo.forward_value_and_grad(self.soft_metric)
        self.counter["smooth"] += 1
        with lo.in_precision(self.dtype):
            val, g = self.compiled_value_and_grad(
                jnp.asarray(vec, dtype=self.dtype), jnp.asarray(tau, dtype=self.dtype)
            )
        return float(val), np.asarray(g, dtype=np.float64)

    def task_at(self, k: int, vec: Any) -> Task:
        """Task ``k`` at layout ``vec`` (table's frame, ``LayoutParams.task_at``) at the resolution."""
        return self.surrogates[k].obj.params.task_at(vec).with_overrides(resolution=self.resolution)

    def regrasps(self, vec: Any) -> list[int | None]:
        """Per task the planner's regrasps at ``vec`` (None: infeasible); one evaluation if not planned yet.

        A task whose search succeeds but whose plan the verifier refuses (a coarse map's cell that the
        float64 check rejects) has no plan there, and scores as infeasible.
        """
        from regrasp_jax.planning.pipeline import solve
        from regrasp_jax.verify.checks import VerificationError

        key = tuple(np.round(np.asarray(vec, dtype=np.float64), 12).tolist())
        if key not in self.plans:  # a layout already planned costs nothing and is not counted
            self.counter["exact"] += 1
            out: list[int | None] = []
            for k, model in enumerate(self.models):
                try:
                    sol = solve(self.task_at(k, vec), model=model, progress=False, refine_phi=self.refine_phi)
                except VerificationError:  # the search found a path no candidate plan verifies: no plan
                    out.append(None)
                    continue
                ok = sol.plan.status == "solved" and sol.search is not None
                out.append(int(sol.search.regrasps) if ok else None)
            self.plans[key] = out
        return list(self.plans[key])

    def exact(self, vec: Any) -> float:
        """The exact family metric at ``vec``; counts one evaluation."""
        return score_of(self.regrasps(vec))


def family_objective(
    tasks: Sequence[Task],
    names: Sequence[str] = ("x", "y", "z"),
    resolution: tuple[int, int] = (36, 36),
    *,
    models: Sequence[Model] | None = None,
    margin: float = lo.TABLE_MARGIN,
    refine_phi: bool = True,
    batch_size: int = 64,
) -> FamilyObjective:
    """The ``FamilyObjective`` of ``tasks`` (checked to share their cell) over parameters ``names``."""
    from regrasp_jax.model import load_model

    tasks = list(tasks)
    check_family(tasks)
    loaded = [load_model(t) for t in tasks] if models is None else list(models)
    loaded = [m if m.task is t else replace(m, task=t) for m, t in zip(loaded, tasks, strict=True)]
    surrogates = []
    for model in loaded:
        mm = mtypes.map_model(model)
        params = lo.layout_params(model, tuple(names), margin=margin)
        surrogates.append(task_surrogate(lo.objective(mm, params, resolution, batch_size=batch_size)))
    res = (int(resolution[0]), int(resolution[1]))
    return FamilyObjective(tasks, loaded, surrogates, res, refine_phi=refine_phi)


def _entry(fo: FamilyObjective, vec: Any, evaluations: int | None = None) -> dict[str, Any]:
    p = fo.params
    d: dict[str, Any] = {
        "values": p.values(vec),
        "table_point": [float(v) + 0.0 for v in p.table_point(vec)],
        "metric": fo.exact(vec),
    }
    if evaluations is not None:
        d["evaluations"] = int(evaluations)
    return d


def family_report(
    tasks: Sequence[Task],
    names: Sequence[str] = ("x", "y", "z"),
    resolution: tuple[int, int] = (36, 36),
    *,
    models: Sequence[Model] | None = None,
    files: Sequence[str] | None = None,
    grid: int | tuple[int, ...] = 5,
    n_starts: int = 3,
    steps: int = 5,
    learning_rate: float = 0.12,
    tau: tuple[float, float] = (lo.TAU_START, lo.TAU_END),
    margin: float = lo.TABLE_MARGIN,
    with_grid: bool = True,
    refine_phi: bool = True,
    objective: FamilyObjective | None = None,
) -> dict[str, Any]:
    """The ``regrasp-layout/1`` object of a family, with ``tasks`` and ``history`` (see docs/outputs.md).

    Baseline: the grid search (``grid`` samples per parameter) for up to 3 parameters, else a Halton
    design of the same budget (``grid``^n evaluations). ``history``: per method the best exact metric
    against the evaluations spent. ``objective``: an evaluator of these tasks to reuse (its compiled
    surrogate and its plans), else one is built.
    """
    fo = objective or family_objective(
        tasks, names, resolution, models=models, margin=margin, refine_phi=refine_phi
    )
    p = fo.params
    x0 = p.project(p.initial())
    m0 = fo.exact(x0)
    res = lo.optimise(
        fo, n_starts=n_starts, steps=steps, learning_rate=learning_rate, tau=tau, initial_metric=m0
    )
    labels = list(files) if files is not None else [task_label(t) for t in fo.tasks]
    report: dict[str, Any] = {
        "schema": lo.SCHEMA,
        "metric": FAMILY_METRIC,
        "parameters": list(p.names),
        "initial": _entry(fo, x0),
        "optimised": _entry(fo, res.values, res.evaluations + 1),
        "grid_search": None,
        "baseline": None,
        "resolution": list(fo.resolution),
        "path": [[p.values(v) for v in path] for path in res.paths],
        "history": {"optimised": [[int(e), float(m)] for e, m in res.history]},
    }
    regrasps = {"initial": fo.regrasps(x0), "optimised": fo.regrasps(res.values)}
    if with_grid:
        if p.n <= 3:
            g = lo.grid_search(fo, grid)
            report["baseline"] = "grid"
            report["grid"] = {
                "axes": {k: [float(v) for v in xs] for k, xs in zip(p.names, g.xs, strict=True)},
                "metric": [None if np.isnan(v) else float(v) for v in g.metric.ravel()],
                "shape": list(g.metric.shape),
            }
        else:
            budget = int(np.prod((grid,) * p.n if isinstance(grid, int) else grid))
            g = lo.halton_search(fo, budget)
            report["baseline"] = "halton"
        report["grid_search"] = _entry(fo, g.values, g.evaluations)
        report["history"]["grid_search"] = [[int(e), float(m)] for e, m in g.history]
        regrasps["grid_search"] = fo.regrasps(g.values)
    report["tasks"] = [
        {
            "task": label,
            "initial": regrasps["initial"][k],
            "optimised": regrasps["optimised"][k],
            "grid_search": regrasps["grid_search"][k] if "grid_search" in regrasps else None,
        }
        for k, label in enumerate(labels)
    ]
    json.dumps(report)  # the report is JSON as it stands (no numpy scalars)
    return report


SLICE_TAUS = (lo.TAU_START, lo.TAU_END)  # rad-like: the optimiser's first and last temperatures


def family_slice(
    fo: FamilyObjective,
    a: Float[Array, " n"] | np.ndarray,
    b: Float[Array, " n"] | np.ndarray,
    n: int = 5,
    *,
    taus: Sequence[float] = SLICE_TAUS,
) -> dict[str, Any]:
    """Exact family metric and the surrogate at each τ at ``n`` points of the segment from ``a`` to ``b``.

    a, b: (n_params,) layout vectors; each point (1 − t)·a + t·b, t in [0, 1], is projected into the bounds
    (``LayoutParams.project``). Returns ``{"t": [n], "values": [n × {name: value}], "exact": [n],
    "surrogate": {str(τ): [n]}}`` (JSON as it stands). ``fo`` is left as it was: its counter and its
    cache of plans (layouts already planned are reused, new ones forgotten), so a report computed
    before or after is the same as without the slice.
    """
    p = fo.params
    a_, b_ = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    counter, planned = dict(fo.counter), set(fo.plans)
    ts = np.linspace(0.0, 1.0, int(n))
    out: dict[str, Any] = {"t": ts.tolist(), "values": [], "exact": [], "surrogate": {}}
    surrogate: dict[str, list[float]] = {str(tau): [] for tau in taus}
    try:
        for t in ts:
            v = p.project((1.0 - t) * a_ + t * b_)  # exactly a at t = 0 and b at t = 1
            out["values"].append(p.values(v))
            out["exact"].append(fo.exact(v))
            for tau in taus:
                # the optimiser's compiled value-and-gradient: no second compile of the surrogate
                surrogate[str(tau)].append(fo.value_and_grad(v, float(tau))[0])
    finally:
        fo.counter.clear()
        fo.counter.update(counter)
        for key in set(fo.plans) - planned:
            del fo.plans[key]
    out["surrogate"] = surrogate
    return out


__all__ = [
    "FAMILY_METRIC",
    "SLICE_TAUS",
    "FamilyObjective",
    "TaskSurrogate",
    "check_family",
    "family_objective",
    "family_report",
    "family_slice",
    "score_of",
    "situation_margin",
    "task_label",
    "task_surrogate",
]
