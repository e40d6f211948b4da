"""Time parameterisation of a joint path with toppra, under the arm's velocity and acceleration limits.

Each segment starts and ends at rest (the gripper acts, or the arm changes from carrying to reaching,
between segments). The path is a cubic spline through the segment's densified joint path (a straight
joint-space piece stays exactly straight: a spline through collinear points is that line); toppra finds
the time-optimal speed along it. The trajectory is then sampled so that consecutive samples differ by
at most ``MAX_STEP`` rad per joint, and the samples' finite-difference velocities and accelerations are
measured: if rounding between toppra's grid points lets them exceed ``LIMIT_USE`` of a limit, the
segment is slowed uniformly (time × k divides velocities by k and accelerations by k²).

Limits: velocity from the URDF's ``<limit velocity>`` (or the task's ``limits.velocity``); acceleration
from the task's ``limits.acceleration``, else ``ACCEL_PER_VELOCITY`` × the velocity limit (full speed
in half a second — URDFs carry no acceleration limits, and this is a conservative figure for arms of
the PUMA 560's and the IRB 120's class).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.motion.ompl_planner import densify

MAX_STEP = 0.0095  # rad: sample spacing per joint (the contract's 0.01, less round-off room)
ACCEL_PER_VELOCITY = 2.0  # 1/s: the default acceleration limit is this times the velocity limit
LIMIT_USE = 0.98  # the finite-difference velocities/accelerations stay under this fraction of a limit
GRIPPER_SECONDS = 0.5  # s: the jaw closing on or opening from the part between two segments
_EVAL_DT = 0.002  # s: the time grid the trajectory is evaluated on before the samples are chosen
_GRID_PER_RAD = 40  # toppra grid points per rad of path (at least 20 per segment)


@dataclass(frozen=True)
class Limits:
    """Joint velocity (rad/s) and acceleration (rad/s²) limits, (n_joints,) each, and where they come from."""

    velocity: np.ndarray
    acceleration: np.ndarray
    source: str


def joint_limits(
    velocity_urdf: np.ndarray | None, task_velocity, task_acceleration, label: str, n_joints: int = 6
) -> Limits:
    """The limits of a plan: the task's overrides, else the URDF's velocity and the documented acceleration.

    ``velocity_urdf`` (n_joints,) rad/s, nan where the URDF gives none; the overrides (n_joints,) too.
    """
    n = n_joints
    source = []
    if task_velocity is not None:
        v, s = np.asarray(task_velocity, dtype=np.float64), "task limits.velocity"
    else:
        v, s = (
            (np.full(n, np.nan) if velocity_urdf is None else np.asarray(velocity_urdf, np.float64)),
            "URDF",
        )
    if v.shape != (n,) or not np.all(np.isfinite(v) & (v > 0)):
        raise RegraspInputError(
            f"joint velocity limits {np.round(v, 4).tolist()} ({s}) are not {n} positive numbers",
            file=label,
            fix="give <limit velocity=...> on every joint of the URDF, or limits: {velocity: [..]} (rad/s) in the task",
        )
    source.append(f"velocity: {s}")
    if task_acceleration is not None:
        a, s = np.asarray(task_acceleration, dtype=np.float64), "task limits.acceleration"
    else:
        a, s = ACCEL_PER_VELOCITY * v, f"{ACCEL_PER_VELOCITY:g} × velocity"
    if a.shape != (n,) or not np.all(np.isfinite(a) & (a > 0)):
        raise RegraspInputError(
            f"joint acceleration limits {np.round(a, 4).tolist()} are not {n} positive numbers",
            file=label,
            fix=f"write limits: {{acceleration: [{n} numbers > 0]}} (rad/s²)",
        )
    source.append(f"acceleration: {s}")
    return Limits(v, a, "; ".join(source))


def finite_differences(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities (n−1, n_joints) between samples and accelerations (n, n_joints) at them, at rest before and after.

    With the arm at rest outside [t_0, t_end], each value is a weighted mean of the true derivative, so
    limits that hold along the trajectory hold for them too.
    """
    h = np.diff(t)
    v = np.diff(q, axis=0) / h[:, None]
    vv = np.concatenate([np.zeros((1, q.shape[1])), v, np.zeros((1, q.shape[1]))])
    hh = np.concatenate([h[:1], h, h[-1:]])
    a = np.diff(vv, axis=0) / (0.5 * (hh[:-1] + hh[1:]))[:, None]
    return v, a


def _choose_samples(q: np.ndarray, max_step: float) -> np.ndarray:
    """Indices of a dense sequence q (m, n_joints) such that kept neighbours differ by ≤ max_step per joint."""
    keep = [0]
    last = q[0]
    for k in range(1, len(q)):
        if np.max(np.abs(q[k] - last)) > max_step:
            if keep[-1] == k - 1:  # the dense grid itself is too coarse here: keep it anyway (checked later)
                keep.append(k)
            else:
                keep.append(k - 1)
            last = q[keep[-1]]
    if keep[-1] != len(q) - 1:
        keep.append(len(q) - 1)
    return np.asarray(keep)


def time_parameterise(
    waypoints: Float[np.ndarray, "m n_joints"], limits: Limits
) -> tuple[np.ndarray, np.ndarray]:
    """Times (n,) s from 0 and samples (n, n_joints) rad of a rest-to-rest trajectory along the waypoints."""
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    dense = densify(np.asarray(waypoints, dtype=np.float64), 0.02)
    step = np.max(np.abs(np.diff(dense, axis=0)), axis=1)
    keep = np.concatenate([[True], step > 1e-12])
    dense = dense[keep]
    if len(dense) < 2:
        return np.zeros(1), np.asarray(waypoints[:1], dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    path = toppra.SplineInterpolator(s, dense)
    v, a = limits.velocity * LIMIT_USE, limits.acceleration * LIMIT_USE
    n_grid = max(20, math.ceil(_GRID_PER_RAD * s[-1]))
    instance = algo.TOPPRA(
        [
            constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
            constraint.JointAccelerationConstraint(
                np.stack([-a, a], axis=1), discretization_scheme=constraint.DiscretizationType.Interpolation
            ),
        ],
        path,
        gridpoints=np.linspace(0.0, s[-1], n_grid + 1),
        parametrizer="ParametrizeConstAccel",
    )
    traj = instance.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError("toppra found no time parameterisation of a joint path")
    duration = float(traj.duration)
    tt = np.linspace(0.0, duration, max(3, math.ceil(duration / _EVAL_DT) + 1))
    qq = np.asarray(traj(tt))
    qq[0], qq[-1] = dense[0], dense[-1]
    idx = _choose_samples(qq, MAX_STEP)
    t, q = tt[idx], qq[idx]
    vel, acc = finite_differences(t, q)
    ratio = max(
        float(np.max(np.abs(vel) / limits.velocity)) / LIMIT_USE,
        math.sqrt(float(np.max(np.abs(acc) / limits.acceleration)) / LIMIT_USE),
        1.0,
    )
    return t * ratio, q


def time_piecewise(
    waypoints: Float[np.ndarray, "m n_joints"], limits: Limits
) -> tuple[np.ndarray, np.ndarray]:
    """`time_parameterise` of each straight piece alone, rest to rest: samples exactly on the joint path.

    For when the spline through all waypoints cuts a corner that the checked path went around.
    """
    ts, qs = [np.zeros(1)], [waypoints[:1]]
    for a, b in itertools.pairwise(waypoints):
        tp, qp = time_parameterise(np.stack([a, b]), limits)
        ts.append(tp[1:] + ts[-1][-1])
        qs.append(qp[1:])
    return np.concatenate(ts), np.concatenate(qs)
