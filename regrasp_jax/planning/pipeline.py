"""The end-to-end job for one task: model → map (+ exact rows, situations) → search → verified plan."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from regrasp_jax.frames import grid_angles
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import (
    Rows,
    cell_margins,
    close_call_kernel,
    compute_rows,
    flange_ik,
    in_background,
    plan_precision,
    warm_plan_kernels,
)
from regrasp_jax.maps.grid import (
    FeasibilityMap,
    SituationMap,
    flange_poses,
    object_poses,
    situation_map,
    situation_margins,
)
from regrasp_jax.maps.store import cached_map, map_entry
from regrasp_jax.maps.types import Layout, MapModel
from regrasp_jax.model import Model, load_model, model_for
from regrasp_jax.planning import endpoints as mendpoints
from regrasp_jax.planning.endpoints import RefinedRows
from regrasp_jax.task import Task


@dataclass
class Prepared:
    """Everything computed for a task before the search."""

    model: Model
    mm: MapModel
    layout: Layout
    fmap: FeasibilityMap
    from_cache: bool
    extra: Rows  # exact-angle rows: the held start grasp, the goal range's end angles
    start_situation: SituationMap | None
    goal_situation: SituationMap | None
    seconds: dict[str, float] = field(default_factory=dict)
    # the map's and the exact rows' φ intervals with endpoints to 1e-6 rad (`refined_phi_rows`)
    phi_rows: RefinedRows | None = None
    refine_phi: bool = True  # False: the search runs on the half-step grid intervals

    def map_arrays(self) -> dict[str, np.ndarray]:
        """``map.npz`` arrays: the map, plus ``start_ok``/``goal_ok`` at the task's situations."""
        arrays = self.fmap.arrays()
        for name, sit in (("start", self.start_situation), ("goal", self.goal_situation)):
            if sit is not None:
                arrays[f"{name}_ok"] = sit.ok
                arrays[f"{name}_rejected_by"] = sit.codes
        arrays["extra_class"] = self.extra.i
        arrays["extra_theta"] = self.extra.theta
        arrays["extra_rejected_by"] = self.extra.codes.reshape(-1, self.mm.n_place, len(self.fmap.phi))
        return arrays


def exact_rows_wanted(task: Task) -> list[tuple[int, float]]:
    """(class, angle) of rows computed at exact angles: the held grasp, the goal range's ends."""
    out: list[tuple[int, float]] = []
    if task.start.grasp_class is not None and task.start.theta is not None:
        out.append((task.start.grasp_class, float(task.start.theta) % (2 * np.pi)))
    if task.goal.grasp_class is not None and task.goal.theta_range is not None:
        lo, hi = task.goal.theta_range
        for angle in {lo % (2 * np.pi), hi % (2 * np.pi)}:
            out.append((task.goal.grasp_class, float(angle)))
    return out


def x64_for(dtype: Any) -> contextlib.AbstractContextManager:
    """``jax.enable_x64`` for a float64 ``dtype`` (a thread-local setting), else nothing: a float64 map
    and plan run in float64 where the caller has not turned it on (the command line does not)."""
    return jax.enable_x64(True) if jnp.dtype(dtype) == jnp.float64 else contextlib.nullcontext()


def prepare(
    task: Task,
    *,
    cache_dir: Path | None = None,
    use_cache: bool = True,
    progress: bool = True,
    object_dir: Path | None = None,
    dtype: Any = None,
    model: Model | None = None,
    refine_phi: bool = True,
    plan_ahead: bool = False,
    ahead: Callable[[Model], Any] | None = None,
) -> Prepared:
    """Load the model and compute the map, the exact rows and the situation maps of ``task``.

    ``cache_dir``: where maps are cached (None: nowhere); ``use_cache=False`` recomputes and replaces
    the entry. ``object_dir``: where outputs will name a built-in part's STL (`model.write_part_file`).
    ``dtype``: the map's precision (None: `maps.driver.plan_precision`, float32 but for a Panda-family
    arm's float64 by recheck).
    ``model``: the model of an earlier task with the same part, gripper and robot (`model.model_for`):
    a new table point or base is then only the map, the situations and the search; the kernels of
    the model are reused. ``refine_phi``: the search locates the ends of the map's φ intervals to
    1e-6 rad (`refined_phi_rows`, when it first needs them); False: it runs on the grid's half-step
    intervals. ``plan_ahead``: start compiling the kernels of that refinement and of the plan now,
    in the background while the map is computed (`solve` does; a caller that only wants the map leaves
    it off). ``ahead``: called with the model as soon as it is loaded, before the map, to start work
    that follows the plan in the background (the command line compiles the motions' checker with it:
    `motion.build.compile_checker_ahead`).
    """
    t0 = time.perf_counter()
    if model is not None:
        model = model_for(model, task)
    else:
        model = load_model(task, object_dir=object_dir, cache_dir=cache_dir if use_cache else None)
    mm = mtypes.map_model(model)
    dtype = plan_precision(mm) if dtype is None else dtype
    with x64_for(dtype):  # float64 wherever the caller has not turned it on (the command line)
        layout = mtypes.layout_of(model, dtype)
        classes = mm.n_grasp > 0 and mm.n_place > 0
        wanted = exact_rows_wanted(task)
        cached = (
            use_cache
            and cache_dir is not None
            and map_entry(mm, layout, task.n_theta, task.n_phi, Path(cache_dir))[0].is_file()
        )
        if classes and (wanted or not cached or (refine_phi and plan_ahead)):
            # the map's and the exact rows' close calls, and the refinement's probes: compiled first
            close_call_kernel(mm, layout)
        # The situations do not need the map: on a first run their kernel compiles while the map's does.
        situations = in_background(lambda: situation_maps(model, mm, task))
        if plan_ahead and classes:
            with jax.enable_x64(True):
                warm_plan_kernels(mm, mtypes.layout_of(model, jnp.float64))
        if ahead is not None:
            ahead(model)
        t1 = time.perf_counter()
        fmap, from_cache = cached_map(
            mm, layout, task.n_theta, task.n_phi, cache_dir=cache_dir, use_cache=use_cache, progress=progress
        )
        t2 = time.perf_counter()
        n_place = mm.n_place
        ii = np.array([c for c, _ in wanted for _ in range(n_place)], dtype=np.int32)
        jj = np.array([j for _ in wanted for j in range(n_place)], dtype=np.int32)
        tt = np.array([a for _, a in wanted for _ in range(n_place)], dtype=np.float64)
        extra = compute_rows(mm, layout, ii, jj, tt, fmap.phi, progress=False)
        start_sit, goal_sit = situations.result()
        t3 = time.perf_counter()
        seconds = {"model": t1 - t0, "map": t2 - t1, "rows_and_situations": t3 - t2}
        return Prepared(
            model, mm, layout, fmap, from_cache, extra, start_sit, goal_sit, seconds, refine_phi=refine_phi
        )


def situation_maps(model: Model, mm: MapModel, task: Task) -> tuple[SituationMap | None, SituationMap | None]:
    """The start's pick-up and the goal's destination situation maps at the task's ϑ grid, in float64.

    A situation is a few thousand (class, ϑ) pairs, so it is decided in float64 whatever the map's
    dtype: the plan's float64 joint vectors at the pick-up and the destination (`build_plan`) are
    then read from the same verdicts the search used.
    """
    theta = grid_angles(task.n_theta)
    with jax.enable_x64(True):
        layout = mtypes.layout_of(model, jnp.float64)
        start = None if task.start.pick is None else situation_map(mm, layout, task.start.pick, theta)
        goal = None if task.goal.place is None else situation_map(mm, layout, task.goal.place, theta)
    return start, goal


def refined_phi_rows(prep: Prepared) -> RefinedRows:
    """The φ-row intervals of the map and of the exact rows, endpoints to 1e-6 rad (computed once).

    `planning.endpoints.refine_map_intervals` on the prepared map and exact rows (the layout's dtype);
    kept in ``prep.phi_rows``, its wall time in ``prep.seconds["endpoints"]``.
    """
    if prep.phi_rows is None:
        n_place = prep.mm.n_place
        n_wanted = len(prep.extra.i) // max(n_place, 1)
        prep.phi_rows = mendpoints.refine_map_intervals(
            prep.mm, prep.layout, prep.fmap, extra=prep.extra, extra_shape=(n_wanted, n_place)
        )
        prep.seconds["endpoints"] = prep.phi_rows.seconds
    return prep.phi_rows


def map_report(prep: Prepared, files: dict[str, str]) -> dict[str, Any]:
    """The ``regrasp-map/1`` JSON object."""
    grid = prep.fmap.grid
    n_grasp, n_place, n_theta, n_phi = grid.shape
    return {
        "schema": "regrasp-map/1",
        "task": prep.model.resolved_task(),
        "n_grasp": n_grasp,
        "n_place": n_place,
        "n_theta": n_theta,
        "n_phi": n_phi,
        "feasible_fraction": float(grid.mean()) if grid.size else 0.0,
        "pairs": [
            {"grasp": i, "place": j, "feasible_fraction": float(grid[i, j].mean())}
            for i in range(n_grasp)
            for j in range(n_place)
        ],
        "seconds": float(prep.fmap.seconds),
        "from_cache": prep.from_cache,
        "files": files,
    }


# --------------------------------------------------------------------------------------------------
# Search and plan.


def grasp_rows(prep: Prepared) -> Any:
    """The search's ``GraspRows``: the grid plus the exact-angle rows, their φ intervals refined.

    With ``prep.refine_phi`` the φ-rows the search unites and intersects are `refined_phi_rows` (ends
    to 1e-6 rad); otherwise the grid's half-step intervals.
    """
    from regrasp_jax.planning.search import GraspRows

    wanted = exact_rows_wanted(prep.model.task)
    n_phi = len(prep.fmap.phi)
    extra = (prep.extra.codes == 0).reshape(len(wanted), prep.mm.n_place, n_phi)
    refined = refined_phi_rows(prep) if prep.refine_phi else None
    return GraspRows(
        grid=prep.fmap.grid,
        extra_class=np.array([c for c, _ in wanted], dtype=np.int64),
        extra_theta=np.array([a for _, a in wanted], dtype=np.float64),
        extra=extra,
        row_intervals=None if refined is None else refined.intervals,
        extra_intervals=None if refined is None else refined.extra,
    )


def _info(prep: Prepared, result: Any) -> dict[str, Any]:
    """The plan's ``info``: reachable classes, seconds per stage, how the φ intervals were refined."""
    info: dict[str, Any] = {"reachable_from_start": result.reachable_from_start, "seconds": prep.seconds}
    r = prep.phi_rows
    if prep.refine_phi and r is not None:
        info["phi_endpoints"] = {"tol": r.tol, "refined": r.endpoints, "kept_on_grid": r.disagreements}
    return info


def endpoints(prep: Prepared, rows: Any) -> tuple[Any, Any]:
    """The task's start and goal as search ``Endpoint``s."""
    from regrasp_jax.planning.intervals import IntervalSet
    from regrasp_jax.planning.search import Endpoint

    task = prep.model.task
    if task.start.pick is not None:
        assert prep.start_situation is not None
        start = Endpoint.from_grid(prep.start_situation.ok)
    else:
        start = Endpoint.held(0, rows)
    if task.goal.place is not None:
        assert prep.goal_situation is not None
        goal = Endpoint.from_grid(prep.goal_situation.ok)
    else:
        g = task.goal.grasp_class
        assert g is not None and task.goal.theta_range is not None
        lo, hi = task.goal.theta_range
        first = 1 if task.start.pick is None else 0
        rows_g = list(range(first, rows.n_extra))
        if hi - lo >= 2 * np.pi - 1e-12:
            angles = IntervalSet.full()
        elif hi > lo:
            angles = IntervalSet.from_arrays(
                np.array([lo % (2 * np.pi)]), np.array([lo % (2 * np.pi) + (hi - lo)])
            )
        else:
            angles = IntervalSet.empty()
        goal = Endpoint({g: angles}, {g: rows_g})
    return start, goal


def map_diagnosis(prep: Prepared) -> str:
    """Which constraint blocks the regrasp place, the pick and the destination, in words."""
    names = mtypes.REJECTED_BY_NAMES
    H = np.round(prep.fmap.table_point, 3).tolist()
    parts = []
    if prep.model.grasps.n_grasp == 0:
        return prep.model.grasps.diagnosis
    codes = prep.fmap.rejected_by
    if not np.any(codes == 0):
        counts = np.bincount(codes.ravel(), minlength=len(names))
        # the regrasp map holds codes up to arm-table only (obstacle codes belong to situations)
        if counts[mtypes.IK] and not counts[mtypes.ARM_TABLE]:
            parts.append(f"H = {H} is out of reach for every grasp: IK fails for all φ")
        elif counts[mtypes.ARM_TABLE]:
            parts.append(f"at H = {H} the arm hits the table wherever IK reaches the part")
        elif counts[mtypes.HAND_TABLE]:
            parts.append(f"at H = {H} every grasp's hand hits the table")
        else:
            parts.append("no grasp class is clear of the part")
    for label, sit in (("pick", prep.start_situation), ("destination", prep.goal_situation)):
        if sit is not None and not sit.ok.any():
            blocking = names[int(np.argmax(np.bincount(sit.codes.ravel(), minlength=len(names))[1:]) + 1)]
            parts.append(f"no grasp is feasible at the {label} situation: {blocking} blocks every class")
    return "; ".join(parts)


def _pick_candidates(
    margin_a: np.ndarray, margin_b: np.ndarray, q_a: np.ndarray, q_b: np.ndarray, by_margin: bool
) -> tuple[int, int] | None:
    """IK candidates for q_place and q_pick of a put-down, or None when either grasp has none clear.

    margin_a, margin_b (K,): each candidate's margin (`maps.reference.candidate_margins`, > 0 iff it
    clears everything) with grasp s and s + 1; q_a, q_b (K, n_joints) rad. With ``by_margin``
    (`_by_margin`): the same candidate when both grasps allow one, the one whose smaller margin is the
    largest; else each grasp's of the largest margin. Otherwise the first that both allow in the IK
    family's order, else the closest pair in joint space.
    """
    ok_a, ok_b = margin_a > 0, margin_b > 0
    if not ok_a.any() or not ok_b.any():
        return None
    both = np.flatnonzero(ok_a & ok_b)
    if by_margin:
        if both.size:
            k = int(both[np.argmax(np.minimum(margin_a, margin_b)[both])])
            return k, k
        return int(np.argmax(margin_a)), int(np.argmax(margin_b))
    if both.size:
        return int(both[0]), int(both[0])
    ia, ib = np.flatnonzero(ok_a), np.flatnonzero(ok_b)
    d = np.abs(q_a[ia][:, None, :] - q_b[ib][None, :, :]).sum(axis=-1)
    k2 = np.unravel_index(int(np.argmin(d)), d.shape)
    return int(ia[k2[0]]), int(ib[k2[1]])


def _by_margin(mm: MapModel) -> bool:
    """Whether a plan picks its IK candidates by the largest margin: for an arm whose K candidates hold
    samples of a redundancy (K > 8: a 7R arm's 8 branches at each sample of q7 or the arm angle), where the first in order
    would sit at the lowest sample, next to a joint limit. A 6R arm's K = 8 branches keep the IK family's
    order (the first that clears), as its plans (``regrasp-plan/1``, ``/2``) always have."""
    robot = mm.model.robot
    assert robot is not None
    return robot.ik_candidates > 8


def build_plan(prep: Prepared, rows: Any, result: Any) -> tuple[Any, list]:
    """A verified ``Plan`` for a search result (or the infeasible answer), and its checks."""
    from regrasp_jax.planning.plan import Plan, choose_angles, verify_plan
    from regrasp_jax.verify.checks import VerificationError

    model = prep.model
    base = _plan_base(model)
    info = _info(prep, result)
    if result.status != "solved":
        diagnosis = "; ".join(p for p in (map_diagnosis(prep), result.diagnosis) if p)
        plan = Plan("infeasible", None, **base, diagnosis=diagnosis, info=info)
        return plan, verify_plan(plan, model)
    fmap = prep.fmap
    failures = []
    with jax.enable_x64(True):
        layout = mtypes.layout_of(model, jnp.float64)
        for cands, phis in choose_angles(result.path, fmap.grid, rows, fmap.theta):
            try:
                plan = _concrete_plan(prep, layout, result.path, cands, phis, base, info)
            except _NoBranch as e:
                failures.append(str(e))
                continue
            checks = verify_plan(plan, model)
            if all(c.ok for c in checks):
                return plan, checks
            failures.append("; ".join(f"{c.name}: {c.detail}" for c in checks if not c.ok))
    raise VerificationError("no candidate plan verified: " + " | ".join(failures[:3]))


def candidate_plans(prep: Prepared, rows: Any, result: Any, limit: int = 2) -> list[tuple[Any, list]]:
    """Up to ``limit`` verified plans of a solved search result, with their checks, in `build_plan`'s order.

    The alternatives have the same, fewest, regrasps (other angles and branches of the same search
    path); the first is the plan `build_plan` returns. Used to prefer the plan with the shorter cycle
    time once its motions are planned.
    """
    import jax

    from regrasp_jax.planning.plan import choose_angles, verify_plan

    if result.status != "solved":
        return []
    model = prep.model
    base = _plan_base(model)
    info = _info(prep, result)
    out: list[tuple[Any, list]] = []
    with jax.enable_x64(True):
        layout = mtypes.layout_of(model, jnp.float64)
        for cands, phis in choose_angles(result.path, prep.fmap.grid, rows, prep.fmap.theta):
            if len(out) >= limit:
                break
            try:
                plan = _concrete_plan(prep, layout, result.path, cands, phis, base, info)
            except _NoBranch:
                continue
            checks = verify_plan(plan, model)
            if all(c.ok for c in checks):
                out.append((plan, checks))
    return out


def _plan_base(model: Model) -> dict[str, Any]:
    """The fields every plan of a model has: the resolved task, the gripper, the arm's joint names."""
    robot = model.robot
    assert robot is not None
    return {
        "task": model.resolved_task(),
        "gripper": model.gripper.to_dict(),
        "joint_names": robot.joint_names,
    }


class _NoBranch(RuntimeError):
    pass


def _concrete_plan(prep, layout, path, cands, phis, base, info):
    """Poses and joint vectors for chosen angles (float64); _NoBranch when no clear IK branch exists."""
    from regrasp_jax.planning.plan import GraspStep, PlacementStep, Plan

    mm, model = prep.mm, prep.model
    gc = model.grasps
    grasps = []
    for c in cands:
        T_of = flange_poses(mm, np.array([c.theta]))[c.cls, 0]
        grasps.append(GraspStep(c.cls, gc.kinds[c.cls], float(c.theta), float(gc.widths[c.cls]), T_of))
    placements = []
    for s, choice in enumerate(phis):
        j = int(path[2 * s + 1].cls)
        phi = float(choice.phi)
        m_a = cell_margins(mm, layout, cands[s].cls, j, cands[s].theta, phi)
        m_b = cell_margins(mm, layout, cands[s + 1].cls, j, cands[s + 1].theta, phi)
        qa, qb = m_a["q"], m_b["q"]
        picked = _pick_candidates(_clear_margins(m_a), _clear_margins(m_b), qa, qb, _by_margin(mm))
        if picked is None:
            raise _NoBranch(f"placement {s}: no IK candidate clears the table in float64")
        ka, kb = picked
        T_wo = object_poses(mm, np.asarray(layout.table_point), np.array([phi]))[j, 0]
        placements.append(PlacementStep(j, phi, T_wo, qa[ka], qb[kb], phi_range=choice.range))
    task = model.task
    q_start = q_goal = None
    if task.start.pick is not None:
        q_start = _situation_q(prep, layout, task.start.pick, prep.start_situation, cands[0])
    if task.goal.place is not None:
        q_goal = _situation_q(prep, layout, task.goal.place, prep.goal_situation, cands[-1])
    return Plan(
        "solved",
        len(placements),
        **base,
        grasps=tuple(grasps),
        placements=tuple(placements),
        q_start=q_start,
        q_goal=q_goal,
        info=info,
    )


def _clear_margins(m: dict[str, np.ndarray], arm: str = "arm_table", hand: str = "hand_table") -> np.ndarray:
    """(K,) per IK candidate of margins ``m`` (a cell's `cell_margins`, or a situation's
    `maps.grid.situation_margins` with ``arm``/``hand`` "arm_obstacle"/"hand_obstacle"): its margin
    (`maps.reference.candidate_margins`), −inf for every candidate where the hand's test fails."""
    margin = np.asarray(ref.candidate_margins(m["ik"], m[arm], m["arm_part"]), dtype=np.float64)
    return margin if float(m[hand]) > 0 else np.full(margin.shape, -np.inf)


def _situation_q(
    prep: Prepared, layout: Layout, situation: Any, sit_map: SituationMap | None, cand: Any
) -> np.ndarray:
    """The joint vector (n_joints,) rad of the chosen grasp at a situation, which the situation's float64
    map (`situation_maps`) or, for an angle off the map's grid, the same kernel at that angle, found
    feasible: the map's branch, or with `_by_margin` the candidate of the largest margin."""
    mm = prep.mm
    if sit_map is not None and cand.grid_index is not None:
        code, branch = (
            int(sit_map.codes[cand.cls, cand.grid_index]),
            int(sit_map.branch[cand.cls, cand.grid_index]),
        )
    else:
        # the candidate's row passed the part-only tests (its grid row is feasible somewhere)
        one = (np.array([cand.theta]), np.array([cand.cls]))
        sit = situation_map(mm, layout, situation, *one, part_checks=False)
        code, branch = int(sit.codes[0, 0]), int(sit.branch[0, 0])
    if code != 0:
        raise _NoBranch(
            f"situation: class {cand.cls} at {np.degrees(cand.theta):.2f}° fails ({mtypes.REJECTED_BY_NAMES[code]})"
        )
    if not _by_margin(mm):
        T_world_flange = (
            np.asarray(situation.T_world_object, dtype=np.float64)
            @ flange_poses(mm, np.array([cand.theta]))[cand.cls, 0]
        )
        T_root_flange = np.linalg.inv(np.asarray(layout.T_world_root)) @ T_world_flange
        q, _ = flange_ik(mm, T_root_flange, layout.table_point.dtype)
        return q[branch]
    # the map's branch is the first candidate that passes; this takes the one with the largest margin
    m = situation_margins(mm, layout, situation, cand.cls, cand.theta)
    margin = _clear_margins(m, arm="arm_obstacle", hand="hand_obstacle")
    if not margin.max() > 0:
        raise _NoBranch(
            f"situation: class {cand.cls} at {np.degrees(cand.theta):.2f}° has no clear IK candidate in float64"
        )
    return np.asarray(m["q"], dtype=np.float64)[int(np.argmax(margin))]


@dataclass(frozen=True)
class Solution:
    """What `solve` answers: the prepared maps, the search result, the verified plan and its checks."""

    prepared: Prepared
    search: Any  # `planning.search.SearchResult`, None when the part has no class to search over
    plan: Any  # `planning.plan.Plan`, status "solved" or "infeasible"
    checks: list  # the verifier's `Check`s of the plan, all passed

    @property
    def model(self) -> Model:
        """The task's static model."""
        return self.prepared.model


def solve(task: Task | Prepared, **options: Any) -> Solution:
    """Map, search and plan a task; the plan is verified before it is returned.

    ``task``: a task (mapped by `prepare`, which takes ``options``) or what `prepare` returned.
    `RegraspInputError` for a 7-joint arm, before anything is computed (its plans are not supported yet).
    """
    prep = task if isinstance(task, Prepared) else prepare(task, **{"plan_ahead": True, **options})
    with x64_for(prep.layout.table_point.dtype):
        return _solve_prepared(prep)


def _solve_prepared(prep: Prepared) -> Solution:
    from regrasp_jax.planning.search import search

    t0 = time.perf_counter()
    if prep.model.grasps.n_grasp == 0 or prep.model.placements.n_place == 0:
        from regrasp_jax.planning.plan import Plan, verify_plan

        diagnosis = prep.model.grasps.diagnosis or "the part has no stable placement on a table"
        plan = Plan("infeasible", None, **_plan_base(prep.model), diagnosis=diagnosis)
        return Solution(prep, None, plan, verify_plan(plan, prep.model))
    if prep.refine_phi:
        refined_phi_rows(prep)  # timed on its own, as seconds["endpoints"]
    t0 = time.perf_counter()
    rows = grasp_rows(prep)
    start, goal = endpoints(prep, rows)
    result = search(rows, start, goal)
    prep.seconds["search"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    plan, checks = build_plan(prep, rows, result)
    prep.seconds["plan"] = time.perf_counter() - t1
    return Solution(prep, result, plan, checks)
