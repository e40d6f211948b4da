"""Free-space segments: RRT-Connect in joint space (OMPL), path simplification, edges checked in batches.

The straight joint-space line is tried first (one batched check); only a blocked line goes to OMPL.
OMPL's motion validator is replaced by one that checks an edge as ONE batch of interpolated states
(every ``RESOLUTION`` rad of the largest joint change) through the jitted `checker.StateChecker`, so
the planner never loops over states in Python. OMPL's random generator is seeded and both the search and
the simplification stop after a number of iterations, never after a time, so a plan is reproducible: a
process plans the same motions for the same sequence of calls, however loaded the machine is.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from regrasp_jax.motion.checker import FREE, SegmentContext, StateChecker

RESOLUTION = 0.01  # rad: largest joint step between the checked states of an edge (the plan's sample step)
# RRT-Connect's budget per segment, in iterations (one sample, two tree extensions each). A time budget
# would make the answer depend on the machine's load; the example tasks' blocked segments take 1-90.
PLAN_ITERATIONS = 3000
# OMPL's simplifier stops once its termination condition has been asked this many times (its first round
# of shortcuts and vertex reduction runs regardless): the same path on any machine
SIMPLIFY_ROUNDS = 4
RANGE = 0.6  # rad: RRT-Connect's longest edge, so that an edge's states fit about one checker call
SEED = 20240  # OMPL's random seed (any fixed number: the same plan on every run)


@dataclass(frozen=True)
class JointPath:
    """Waypoints (m, n_joints) rad of a collision-free piecewise-linear joint path, or the reason there is none."""

    waypoints: np.ndarray | None
    reason: str = ""
    planner: str = ""  # "straight" or "rrt-connect"


def interpolate(a: np.ndarray, b: np.ndarray, resolution: float = RESOLUTION) -> np.ndarray:
    """States (n, n_joints) from a to b inclusive, consecutive ones at most ``resolution`` rad apart per joint."""
    n = max(1, math.ceil(float(np.max(np.abs(b - a))) / resolution))
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a[None] + s * (b - a)[None]


def densify(waypoints: np.ndarray, resolution: float = RESOLUTION) -> np.ndarray:
    """Every edge of a waypoint path (m, n_joints) interpolated (`interpolate`), shared points once."""
    parts = [waypoints[:1]]
    for a, b in itertools.pairwise(waypoints):
        parts.append(interpolate(a, b, resolution)[1:])
    return np.concatenate(parts)


def plan_joint_path(
    checker: StateChecker,
    ctx: SegmentContext,
    holding: bool,
    q_a: Float[np.ndarray, " n_joints"],
    q_b: Float[np.ndarray, " n_joints"],
    *,
    iterations: int = PLAN_ITERATIONS,
    seed: int = SEED,
) -> JointPath:
    """A collision-free joint path from q_a to q_b (n_joints,) rad: the straight line if clear, else RRT-Connect."""
    line = interpolate(q_a, q_b)
    codes, boxes = checker.verdicts(line, ctx, holding)
    if np.all(codes == FREE):
        return JointPath(np.stack([q_a, q_b]), planner="straight")
    for end, k in (("start", 0), ("end", -1)):
        if codes[k] != FREE:
            return JointPath(
                None, f"its {end} configuration is blocked: {checker.reason(codes[k], boxes[k])}"
            )
    path = _rrt_connect(checker, ctx, holding, q_a, q_b, iterations, seed)
    if path is None:
        first = int(np.argmax(codes != FREE))
        why = checker.reason(codes[first], boxes[first])
        return JointPath(
            None, f"RRT-Connect found no way around ({why} on the straight line) in {iterations} iterations"
        )
    dense = densify(path)
    if not checker.valid(dense, ctx, holding):  # the validator checked every edge: this is a safeguard
        return JointPath(None, "the simplified path failed its dense re-check")
    return JointPath(path, planner="rrt-connect")


_SEEDED: list[int] = []  # OMPL takes its global seed once per process, before its first random number


def _seed_once(ou, seed: int) -> None:
    """Seed OMPL's generators (only the first call in a process can: later planners draw from it)."""
    if not _SEEDED:
        ou.RNG.setSeed(seed)
        _SEEDED.append(seed)


def _countdown(n: int):
    """A termination condition for OMPL: false for its first n evaluations, then true."""
    left = [n]

    def done() -> bool:
        left[0] -= 1
        return left[0] < 0

    return done


def _rrt_connect(
    checker: StateChecker,
    ctx: SegmentContext,
    holding: bool,
    q_a: np.ndarray,
    q_b: np.ndarray,
    iterations: int,
    seed: int,
) -> np.ndarray | None:
    """RRT-Connect + simplification in OMPL; waypoints (m, n_joints) or None. All OMPL objects stay local."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    _seed_once(ou, seed)
    lower, upper = checker.scene.lower, checker.scene.upper
    n = len(lower)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for j in range(n):
        bounds.setLow(j, float(lower[j]))
        bounds.setHigh(j, float(upper[j]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    si = setup.getSpaceInformation()

    def as_array(state) -> np.ndarray:
        return np.array([state[j] for j in range(n)])

    def state_valid(state) -> bool:
        return checker.valid(as_array(state)[None], ctx, holding)

    class BatchedMotionValidator(ob.MotionValidator):
        """An edge is valid when all its interpolated states are: one batched call."""

        def checkMotion(self, s1, s2) -> bool:
            return checker.valid(interpolate(as_array(s1), as_array(s2)), ctx, holding)

    setup.setStateValidityChecker(state_valid)
    validator = BatchedMotionValidator(si)
    si.setMotionValidator(validator)
    start, goal = space.allocState(), space.allocState()
    for j in range(n):
        start[j], goal[j] = float(q_a[j]), float(q_b[j])
    setup.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(si)
    planner.setRange(RANGE)
    setup.setPlanner(planner)
    solved = setup.solve(ob.PlannerTerminationCondition(_countdown(iterations)))
    if not setup.haveExactSolutionPath() or not bool(solved):
        return None
    setup.simplifySolution(ob.PlannerTerminationCondition(_countdown(SIMPLIFY_ROUNDS)))
    path = setup.getSolutionPath()
    out = np.array([as_array(path.getState(k)) for k in range(path.getStateCount())])
    out[0], out[-1] = q_a, q_b  # exactly the segment's ends (OMPL copies them through doubles)
    return out
