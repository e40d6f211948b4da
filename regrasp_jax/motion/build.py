"""A plan's whole motion sequence (docs/outputs.md, "Plan JSON, version 2"), or the segment that blocks it.

Order: home → transit → approach → grasp → retreat → transfer → approach (putting down) → release →
retreat → … → home. Approaches and retreats are straight lines of the flange (`segments`): with the
hand open along the hand's approach axis ``hand_i`` (the fingers slide straight onto or off the part),
holding the part along world z (it is lifted straight off its support and lowered straight onto it,
which is what a fixture with close walls needs). Their length is the first of ``LINE_DISTANCES``
(hand open) or ``LIFT_DISTANCES`` (holding) that is clear: 5 cm takes the fingers, opened by
``RETREAT`` per side (the map's own "opened" hand, so the first centimetre is already proven clear of
the table), off the part's features; 10 cm lifts a part 2 cm over the 8 cm neighbours of the example
pick, so the transfer starts in free space; shorter lines are tried where those are blocked. Transits and
transfers are joint-space paths (`ompl_planner`); every segment is time-parameterised (`timing`) and
its final samples are checked again, densely, by the batched checker (`checker`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.kinematics.robot import Robot
from regrasp_jax.maps.driver import Job, in_background
from regrasp_jax.model import Model
from regrasp_jax.motion.checker import FREE, SegmentContext, StateChecker, cell_scene, context
from regrasp_jax.motion.ompl_planner import SEED, plan_joint_path
from regrasp_jax.motion.segments import cartesian_line
from regrasp_jax.motion.timing import (
    GRIPPER_SECONDS,
    Limits,
    joint_limits,
    time_parameterise,
    time_piecewise,
)
from regrasp_jax.planning.plan import Motion, Plan
from regrasp_jax.resources import builtin_robot
from regrasp_jax.tolerances import RETREAT

# m: approach/retreat lengths, in the order they are tried, holding the part and with the hand open
LIFT_DISTANCES = (0.10, 0.06, 0.03, 0.015)
LINE_DISTANCES = (0.05, 0.03, 0.015)
NEAR_REST = 0.01  # m: within this of the grasp end, contacts with the part and its support are allowed
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class MotionResult:
    """Motions of a plan (None when a segment is blocked, then ``diagnosis`` names it) and facts."""

    motions: tuple[Motion, ...] | None
    diagnosis: str = ""
    q_home: np.ndarray | None = None
    limits: Limits | None = None
    labels: tuple[str, ...] = ()
    seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def cycle_time(self) -> float | None:
        """Seconds from the first sample to the last (None without motions)."""
        if self.motions is None:
            return None
        return float(self.motions[-1].t[-1]) if self.motions else 0.0


@dataclass
class _Seg:
    """A segment being built: its kind, hold, opening, event, context, and joint path or line."""

    kind: str
    label: str
    holding: int | None
    opening: float
    event_after: str | None
    ctx: SegmentContext
    waypoints: np.ndarray | None = None  # free segments: filled by the planner
    ends: tuple[np.ndarray, np.ndarray] | None = None  # free segments: (q_a, q_b) once known
    rest_flange: np.ndarray | None = None  # lines: the grasp-end flange position (3,), world


# A built-in URDF's documented neutral pose (rad), where its joint zero is not one (robots/README.md
# gives the source): the Panda's zero has joint 4 outside its range, stretched straight up.
DOCUMENTED_HOMES: dict[str, tuple[float, ...]] = {
    "panda": (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
}


def documented_home(robot: Robot) -> np.ndarray | None:
    """The documented neutral pose (n_joints,) rad of a built-in robot's URDF (`DOCUMENTED_HOMES`), else None."""
    for name, q in DOCUMENTED_HOMES.items():
        path = builtin_robot(name)
        if path is not None and Path(robot.source).resolve() == path and len(q) == robot.n_joints:
            return np.asarray(q, dtype=np.float64)
    return None


def home_configuration(model: Model) -> np.ndarray:
    """The task's ``home`` (rad), else the robot's documented neutral pose (`documented_home`: the
    Panda's ready pose), else the URDF's joint zero clipped into the limits (the PUMA 560's and the
    IRB 120's documented zero pose: Corke's ``qz``, ABB's calibration position); (n_joints,) rad."""
    robot = model.robot
    assert robot is not None
    label = str(model.task.file) if model.task.file is not None else "the task"
    home = getattr(model.task, "home", None)
    if home is None:
        documented = documented_home(robot)
        if documented is not None:
            return documented
        return np.clip(np.zeros(len(robot.lower)), robot.lower, robot.upper)
    q = np.asarray(home, dtype=np.float64)
    if q.shape != robot.lower.shape:
        raise RegraspInputError(
            f"home: {q.size} joint values for an arm of {robot.lower.size} joints",
            file=label,
            fix="give one per joint (rad)",
        )
    outside = np.flatnonzero((q < robot.lower) | (q > robot.upper))
    if outside.size:
        j = int(outside[0])
        raise RegraspInputError(
            f"home: joint {j + 1} at {q[j]:.4f} rad is outside its limits [{robot.lower[j]:.4f}, {robot.upper[j]:.4f}]",
            file=label,
            fix="give a home configuration within the URDF's joint limits (rad)",
        )
    return q


def task_limits(model: Model) -> Limits:
    """The plan's joint velocity and acceleration limits (`timing.joint_limits`)."""
    label = str(model.task.file) if model.task.file is not None else "the task"
    robot = model.robot
    assert robot is not None
    return joint_limits(
        robot.velocity,
        getattr(model.task, "velocity_limits", None),
        getattr(model.task, "acceleration_limits", None),
        label,
        robot.n_joints,
    )


def _deg(x: float) -> str:
    return f"{math.degrees(float(x)) % 360:.0f}°"


class MotionPlanner:
    """Plans the motions of plans of one task (one scene, one compiled checker)."""

    def __init__(self, model: Model, *, seed: int | None = None, checker: StateChecker | None = None):
        self.model = model
        self.checker = StateChecker(cell_scene(model)) if checker is None else checker
        self.q_home = home_configuration(model)
        self.limits = task_limits(model)
        self.seed = seed
        robot = model.robot
        assert robot is not None
        self.robot = robot
        self.T_world_root = np.asarray(model.task.T_world_root, dtype=np.float64)
        self.hand_i = np.asarray(model.gripper.hand_i, dtype=np.float64)
        self.max_opening = float(model.gripper.max_opening)

    # -- lines -------------------------------------------------------------------------------------
    def _line(
        self, label: str, q_end: np.ndarray, T_world_flange: np.ndarray, holding: bool, ctx: SegmentContext
    ) -> tuple[np.ndarray | None, str]:
        """The first clear line of `LINE_DISTANCES` out of a grasp end: joint vectors from q_end, or why not."""
        direction = _Z if holding else -(T_world_flange[:3, :3] @ self.hand_i)
        reason = ""
        for distance in LIFT_DISTANCES if holding else LINE_DISTANCES:
            line = cartesian_line(self.robot, self.T_world_root, T_world_flange, q_end, direction, distance)
            if line.q is None:
                reason = line.reason
                continue
            d = np.linspace(0.0, distance, len(line.q))
            codes, boxes = self.checker.verdicts(line.q, ctx, holding, d <= NEAR_REST + 1e-12)
            if np.all(codes == FREE):
                return line.q, ""
            k = int(np.argmax(codes != FREE))
            reason = f"{self.checker.reason(codes[k], boxes[k])}, {100 * d[k]:.1f} cm out"
        return None, f"{label} blocked by {reason}"

    # -- the sequence ------------------------------------------------------------------------------
    def plan(self, plan: Plan, *, progress: bool = False) -> MotionResult:
        """The motions of a solved plan, time-parameterised, every final sample checked."""
        t0 = time.perf_counter()
        try:
            segs = self._segments(plan)
        except _Blocked as blocked:
            return MotionResult(
                None, str(blocked), self.q_home, self.limits, seconds=time.perf_counter() - t0
            )
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(segs), desc="motions", unit="segment", leave=False)
        planners: dict[str, int] = {}
        motions: list[Motion] = []
        t_now = 0.0
        try:
            for k, seg in enumerate(segs):
                if seg.waypoints is None:
                    assert seg.ends is not None
                    holding = seg.holding is not None
                    q_a, q_b = seg.ends
                    path = plan_joint_path(
                        self.checker,
                        seg.ctx,
                        holding,
                        q_a,
                        q_b,
                        seed=SEED if self.seed is None else self.seed,
                    )
                    if path.waypoints is None:
                        return MotionResult(
                            None, f"{seg.label} blocked: {path.reason}", self.q_home, self.limits,
                            seconds=time.perf_counter() - t0,
                        )  # fmt: skip
                    planners[path.planner] = planners.get(path.planner, 0) + 1
                    seg.waypoints = path.waypoints
                t, q = self._timed(seg)
                if motions and motions[-1].event_after is not None:
                    t_now += GRIPPER_SECONDS
                motions.append(Motion(seg.kind, seg.holding, seg.opening, seg.event_after, t + t_now, q))
                t_now = float(motions[-1].t[-1])
                if bar is not None:
                    bar.update(1)
                del k
        except _Blocked as blocked:
            return MotionResult(
                None, str(blocked), self.q_home, self.limits, seconds=time.perf_counter() - t0
            )
        finally:
            if bar is not None:
                bar.close()
        return MotionResult(
            tuple(motions),
            "",
            self.q_home,
            self.limits,
            labels=tuple(s.label for s in segs),
            seconds=time.perf_counter() - t0,
            info={"planners": planners, "checker_calls": self.checker.calls},
        )

    def _timed(self, seg: _Seg) -> tuple[np.ndarray, np.ndarray]:
        """Times and samples of a segment, re-checked densely; straight pieces one by one if needed."""
        assert seg.waypoints is not None
        t, q = time_parameterise(seg.waypoints, self.limits)
        if self._samples_clear(seg, q):
            return t, q
        # the spline cut a corner of the joint path: time every straight piece alone (exactly straight)
        t, q = time_piecewise(seg.waypoints, self.limits)
        if not self._samples_clear(seg, q):
            raise _Blocked(f"{seg.label} blocked: its timed samples leave the checked path")
        return t, q

    def _samples_clear(self, seg: _Seg, q: np.ndarray) -> bool:
        near = None
        if seg.rest_flange is not None:
            p = (self.T_world_root @ np.asarray(self.robot.fk(q)))[:, :3, 3]
            near = np.linalg.norm(p - seg.rest_flange[None], axis=1) <= NEAR_REST + 1e-9
        return self.checker.valid(q, seg.ctx, seg.holding is not None, near)

    def _segments(self, plan: Plan) -> list[_Seg]:
        """Every segment of the plan in order: lines solved now, free segments' ends fixed."""
        if plan.status != "solved":
            raise _Blocked("the plan is infeasible: no motions")
        task = self.model.task
        grasps, places = plan.grasps, plan.placements
        T_of = [np.asarray(g.T_object_flange, dtype=np.float64) for g in grasps]

        def opened(s: int) -> float:
            return min(float(grasps[s].width) + 2.0 * RETREAT, self.max_opening)

        def g_name(s: int) -> str:
            return f"G{grasps[s].cls}"

        segs: list[_Seg] = []
        current = self.q_home
        hold_now: int | None = None

        def free(
            kind: str, label: str, holding: int | None, opening: float, ctx: SegmentContext, q_to
        ) -> None:
            nonlocal current
            segs.append(_Seg(kind, label, holding, opening, None, ctx, ends=(current, q_to)))
            current = q_to

        def line_pair(
            where: str,
            T_world_object: np.ndarray,
            q_put: np.ndarray | None,
            s_put: int | None,
            q_get: np.ndarray | None,
            s_get: int | None,
            first_transit: str,
        ) -> None:
            """Put grasp s_put's part down at T_world_object (if any), then pick it up in grasp s_get (if any)."""
            nonlocal current, hold_now
            if q_put is not None and s_put is not None:
                T_wf = T_world_object @ T_of[s_put]
                held = context(float(grasps[s_put].width), T_of[s_put])
                q_down, why = self._line(f"approach onto {where}", q_put, T_wf, True, held)
                if q_down is None:
                    raise _Blocked(why)
                free(
                    "transfer",
                    f"transfer to {where} holding {g_name(s_put)}",
                    s_put,
                    float(grasps[s_put].width),
                    held,
                    q_down[-1],
                )
                segs.append(
                    _Seg(
                        "approach",
                        f"approach onto {where} holding {g_name(s_put)}",
                        s_put,
                        float(grasps[s_put].width),
                        "release",
                        held,
                        waypoints=q_down[::-1],
                        rest_flange=T_wf[:3, 3],
                    )
                )
                rest = context(opened(s_put), None, T_world_object)
                q_back, why = self._line(f"retreat from {where}", q_put, T_wf, False, rest)
                if q_back is None:
                    raise _Blocked(why)
                segs.append(
                    _Seg(
                        "retreat",
                        f"retreat from {where}",
                        None,
                        opened(s_put),
                        None,
                        rest,
                        waypoints=q_back,
                        rest_flange=T_wf[:3, 3],
                    )
                )
                current, hold_now = q_back[-1], None
            if q_get is not None and s_get is not None:
                T_wf = T_world_object @ T_of[s_get]
                rest = context(opened(s_get), None, T_world_object)
                q_pre, why = self._line(f"approach to {g_name(s_get)} at {where}", q_get, T_wf, False, rest)
                if q_pre is None:
                    raise _Blocked(why)
                free(
                    "transit",
                    f"{first_transit} to {g_name(s_get)} at {where}",
                    None,
                    opened(s_get),
                    rest,
                    q_pre[-1],
                )
                segs.append(
                    _Seg(
                        "approach",
                        f"approach to {g_name(s_get)} at {where}",
                        None,
                        opened(s_get),
                        "grasp",
                        rest,
                        waypoints=q_pre[::-1],
                        rest_flange=T_wf[:3, 3],
                    )
                )
                held = context(float(grasps[s_get].width), T_of[s_get])
                q_up, why = self._line(
                    f"retreat from {where} holding {g_name(s_get)}", q_get, T_wf, True, held
                )
                if q_up is None:
                    raise _Blocked(why)
                segs.append(
                    _Seg(
                        "retreat",
                        f"retreat from {where} holding {g_name(s_get)}",
                        s_get,
                        float(grasps[s_get].width),
                        None,
                        held,
                        waypoints=q_up,
                        rest_flange=T_wf[:3, 3],
                    )
                )
                current, hold_now = q_up[-1], s_get

        if task.start.pick is not None:
            assert plan.q_start is not None
            T_pick = np.asarray(task.start.pick.T_world_object, dtype=np.float64)
            line_pair("the pick", T_pick, None, None, np.asarray(plan.q_start), 0, "transit from home")
        else:
            hold_now = 0
            self._check_home_holding(T_of[0], float(grasps[0].width))
        for s, p in enumerate(places):
            where = f"P{p.cls} at φ = {_deg(p.phi)}"
            line_pair(
                where,
                np.asarray(p.T_world_object, dtype=np.float64),
                np.asarray(p.q_place),
                s,
                np.asarray(p.q_pick),
                s + 1,
                "transit",
            )
        if task.goal.place is not None:
            assert plan.q_goal is not None
            T_dest = np.asarray(task.goal.place.T_world_object, dtype=np.float64)
            last = len(grasps) - 1
            line_pair("the destination", T_dest, np.asarray(plan.q_goal), last, None, None, "")
            free(
                "transit",
                "transit home",
                None,
                opened(last),
                context(opened(last), None, T_dest),
                self.q_home,
            )
        del hold_now
        return segs  # fmt: skip

    def _check_home_holding(self, T_object_flange: np.ndarray, width: float) -> None:
        held = context(width, T_object_flange)
        codes, boxes = self.checker.verdicts(self.q_home[None], held, True)
        if codes[0] != FREE:
            raise _Blocked(f"home holding the part blocked by {self.checker.reason(codes[0], boxes[0])}")


class _Blocked(RuntimeError):
    """A segment that cannot be planned; the message names it and what blocks it."""


def with_motions(plan: Plan, result: MotionResult) -> Plan:
    """The plan/2 of a plan: its motions, ``q_home``, limits and the segment names (in ``info``)."""
    import dataclasses

    assert result.motions is not None and result.limits is not None and result.q_home is not None
    info = {
        **plan.info,
        "motion_labels": list(result.labels),
        "motion_limits_source": result.limits.source,
        "motion_seconds": round(result.seconds, 3),
        **{f"motion_{k}": v for k, v in result.info.items()},
    }
    return dataclasses.replace(
        plan,
        motions=result.motions,
        q_home=result.q_home,
        limits={
            "velocity": result.limits.velocity.tolist(),
            "acceleration": result.limits.acceleration.tolist(),
        },
        info=info,
    )


def compile_checker_ahead(model: Model) -> Job:
    """Build ``model``'s `StateChecker` and compile its kernels in the driver's compile thread (a `Job`
    of the checker, for `solve_motions`): `pipeline.prepare`'s ``ahead`` hook, so that they compile
    while the map is computed."""
    return in_background(lambda: StateChecker(cell_scene(model)).compile())


def solve_motions(
    solution: Any,
    *,
    alternatives: int = 2,
    progress: bool = False,
    seed: int | None = None,
    checker: StateChecker | None = None,
) -> tuple[Plan, list, str]:
    """The verified plan/2 of a solved `Solution` (or its plan/1 with a diagnosis), its checks, a message.

    Among up to ``alternatives`` plans with the fewest regrasps (`pipeline.candidate_plans`), the one
    with the shortest cycle time is kept; ``info.cycle_times`` lists every candidate's (None: blocked).
    Nothing unverified is returned as a plan/2. ``checker``: the model's `StateChecker`, when it was
    built (and compiled) ahead, e.g. while the map was computed (`compile_checker_ahead`).
    """
    import dataclasses

    from regrasp_jax.planning.pipeline import candidate_plans, grasp_rows
    from regrasp_jax.planning.plan import verify_plan

    plan, checks = solution.plan, solution.checks
    if plan.status != "solved":
        return plan, checks, "infeasible: no motions"
    candidates = [(plan, checks)]
    if alternatives > 1 and solution.search is not None:
        more = candidate_plans(
            solution.prepared, grasp_rows(solution.prepared), solution.search, alternatives
        )
        candidates += more[1:]
    planner = MotionPlanner(solution.model, seed=seed, checker=checker)
    results = [planner.plan(p, progress=progress) for p, _ in candidates]
    times = [r.cycle_time for r in results]
    ok = [k for k, r in enumerate(results) if r.motions is not None]
    if not ok:
        diagnosis = "motions: " + results[0].diagnosis
        return dataclasses.replace(plan, diagnosis=diagnosis), checks, diagnosis
    failures = []
    # the shortest cycle first; one the verifier rejects gives way to the next (its failures reported)
    for best in sorted(ok, key=lambda k: float(times[k] or 0.0)):
        plan2 = with_motions(candidates[best][0], results[best])
        plan2 = dataclasses.replace(
            plan2,
            info={
                **plan2.info,
                "cycle_times": [None if x is None else round(float(x), 3) for x in times],
                "cycle_time_first": None if times[0] is None else round(float(times[0]), 3),
            },
        )
        checks2 = verify_plan(plan2, solution.model)
        failed = [c for c in checks2 if not c.ok]
        if not failed:
            break
        failures.append("; ".join(f"{c.name} ({c.detail})" for c in failed[:3]))
    else:
        diagnosis = "motions failed verification: " + " | ".join(failures)
        return dataclasses.replace(plan, diagnosis=diagnosis), checks, diagnosis
    first = times[0]
    msg = f"verified, cycle time {float(times[best] or 0):.2f} s"
    if len(candidates) > 1:
        shown = "blocked" if first is None else f"{first:.2f} s"
        msg += f" (best of {len(candidates)} plans with {plan.regrasps} regrasp(s); the first: {shown})"
    return plan2, checks2, msg
