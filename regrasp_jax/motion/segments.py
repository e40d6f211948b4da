"""Straight Cartesian lines of the flange (approach and retreat), solved by IK on one branch.

A line starts at a grasp-end configuration ``q_end`` (where the hand holds or releases the part) and
moves the flange by ``distance`` along a world direction with its orientation fixed. Every pose of the
line is solved by the arm's IK (`Robot.ik`, all branches at once, float64) and the branch of ``q_end``
is followed: each joint is taken to the 2π-equivalent nearest the previous sample within the limits,
and consecutive samples may differ by at most ``MAX_JUMP`` per ``STEP`` of travel (a larger jump is a
singularity or the branch leaving its domain, reported as such).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from regrasp_jax.kinematics.robot import Robot

STEP = 0.002  # m between IK samples along a line (finer than any joint step the plan needs near a grasp)
MAX_JUMP = 0.05  # rad: the most a joint may turn over one STEP (2 mm at ≥ 4 cm from an axis is ≤ 0.05)
IK_BATCH = 64  # poses per IK call (lines up to 12.6 cm)
BRANCH_MATCH = 1e-6  # rad: the IK branch that reproduces q_end to this is the line's branch


@dataclass(frozen=True)
class Line:
    """A solved line: joint vectors (n, n_joints) rad from ``q_end`` outwards, or the reason it failed."""

    q: np.ndarray | None
    reason: str = ""


def _wrap_near(q: np.ndarray, ref: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """q (n_joints,) with each joint moved by a multiple of 2π to the value nearest ``ref`` within the limits."""
    out = q.copy()
    for j in range(len(q)):
        k = np.round((ref[j] - q[j]) / (2 * math.pi))
        for cand in (q[j] + 2 * math.pi * k, q[j] + 2 * math.pi * (k - 1), q[j] + 2 * math.pi * (k + 1)):
            if lower[j] - 1e-9 <= cand <= upper[j] + 1e-9 and abs(cand - ref[j]) < abs(out[j] - ref[j]):
                out[j] = cand
    return out


def cartesian_line(
    robot: Robot,
    T_world_root: Float[np.ndarray, "4 4"],
    T_world_flange_end: Float[np.ndarray, "4 4"],
    q_end: Float[np.ndarray, " n_joints"],
    direction_world: Float[np.ndarray, "3"],
    distance: float,
) -> Line:
    """The flange moved from ``T_world_flange_end`` by ``distance`` m along ``direction_world`` (unit).

    Returns the joint vectors (n, n_joints) of the samples every `STEP`, the first one ``q_end`` itself.
    """
    n = max(2, math.ceil(distance / STEP) + 1)
    d = np.linspace(0.0, distance, n)
    T = np.repeat(T_world_flange_end[None], n, axis=0)
    T[:, :3, 3] += d[:, None] * np.asarray(direction_world)[None]
    T_root = np.linalg.inv(T_world_root)[None] @ T
    padded = max(IK_BATCH, n)  # one compiled IK shape for every line
    T_root = np.concatenate([T_root, np.repeat(T_root[-1:], padded - n, axis=0)])
    with jax.enable_x64(True):
        q_jax, valid_jax = robot.ik(jnp.asarray(T_root))
        q_all, valid = np.asarray(q_jax)[:n], np.asarray(valid_jax)[:n]
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    dist0 = [
        np.max(np.abs(_wrap_near(q_all[0, b], q_end, lower, upper) - q_end)) for b in range(q_all.shape[1])
    ]
    branch = int(np.argmin(dist0))
    if dist0[branch] > BRANCH_MATCH:
        return Line(
            None, f"no IK branch reproduces the grasp-end configuration (off by {dist0[branch]:.1e} rad)"
        )
    out = [np.asarray(q_end, dtype=np.float64)]
    for k in range(1, n):
        if not valid[k, branch]:
            return Line(
                None, f"IK branch {branch} leaves the joint limits or the workspace {100 * d[k]:.1f} cm out"
            )
        q = _wrap_near(q_all[k, branch], out[-1], lower, upper)
        jump = np.abs(q - out[-1])
        if np.max(jump) > MAX_JUMP * (d[k] - d[k - 1]) / STEP:
            j = int(np.argmax(jump))
            return Line(
                None,
                f"IK branch {branch} jumps {jump[j]:.2f} rad in joint {j + 1} {100 * d[k]:.1f} cm out (a singularity)",
            )
        out.append(q)
    return Line(np.stack(out))
