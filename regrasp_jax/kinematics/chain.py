"""``Chain``: the constant kinematics of a serial chain of revolute joints (6 or 7 for the maps, the 7R
arms of the Panda family; 6 for the plans), and its forward kinematics (JAX terms and numpy)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.kinematics.terms import (
    Rot,
    Vec,
    axis_rot,
    const_frame,
    rot_apply,
    rot_mul,
    snap,
    terms_to_matrix,
    vadd,
)


@dataclass(frozen=True)
class Chain:
    """Hashable kinematic constants of an nR chain (static data for jit; floats only), n = ``len(axes)``.

    ``T_prev_joint[k]``: from the frame after joint k-1's rotation (the root for k = 0) to joint k's
    frame, as a 4x4 nested tuple; ``axes[k]``: joint k's unit axis in its own frame;
    ``T_last_flange``: from the frame after the last joint (joint 5 of a 6R arm) to the flange.
    """

    T_prev_joint: tuple[tuple[tuple[float, ...], ...], ...]
    axes: tuple[tuple[float, float, float], ...]
    T_last_flange: tuple[tuple[float, ...], ...]

    @staticmethod
    def from_arrays(
        T_prev_joint: Sequence[np.ndarray], axes: Sequence[np.ndarray], T_last_flange: np.ndarray
    ):
        """Build from numpy 4x4 transforms and axes."""
        tup = lambda T: tuple(tuple(float(v) for v in row) for row in np.asarray(T, dtype=np.float64))  # noqa: E731
        ax = tuple(tuple(snap(v) for v in np.asarray(a, dtype=np.float64)) for a in axes)
        return Chain(tuple(tup(T) for T in T_prev_joint), ax, tup(T_last_flange))  # type: ignore[arg-type]


def chain_frames(chain: Chain, q: Float[ArrayLike, "*batch n"]) -> list[tuple[Rot, Vec]]:
    """Root-frame poses as scalar terms: [frame after joint 0, ..., after joint n-1, flange] (n + 1 entries)."""
    q = jnp.asarray(q)
    return chain_frames_of(chain, [(jnp.cos(q[..., k]), jnp.sin(q[..., k])) for k in range(len(chain.axes))])


def chain_frames_of(chain: Chain, trig: Sequence[tuple[Any, Any]]) -> list[tuple[Rot, Vec]]:
    """`chain_frames` from each joint's (cos q_k, sin q_k) terms (n pairs, any one shape)."""
    frames: list[tuple[Rot, Vec]] = []
    frame: tuple[Rot, Vec] = (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 0.0))
    for k in range(len(chain.axes)):
        frame = chain_step(chain, k, frame, *trig[k])
        frames.append(frame)
    frames.append(chain_flange(chain, frame))
    return frames


def chain_step(chain: Chain, k: int, frame: tuple[Rot, Vec], c: Any, s: Any) -> tuple[Rot, Vec]:
    """The frame after joint k from the frame after joint k − 1 (R, p terms), joint k's angle as (cos, sin).

    The one definition of a joint's step: the fast map kernels build their frames with it too, so that
    from the same (cos, sin) terms their frames are `chain_frames_of`'s to the bit.
    """
    R, p = frame
    Rc, pc = const_frame(np.asarray(chain.T_prev_joint[k]))
    return rot_mul(rot_mul(R, Rc), axis_rot(chain.axes[k], c, s)), vadd(rot_apply(R, pc), p)


def chain_flange(chain: Chain, frame: tuple[Rot, Vec]) -> tuple[Rot, Vec]:
    """The flange frame from the frame after the last joint (R, p terms)."""
    R, p = frame
    Rc, pc = const_frame(np.asarray(chain.T_last_flange))
    return rot_mul(R, Rc), vadd(rot_apply(R, pc), p)


def chain_fk(chain: Chain, q: Float[ArrayLike, "*batch n"]) -> Float[Array, "*batch 4 4"]:
    """T_root_flange (..., 4, 4) for q (..., n) rad, n = ``len(chain.axes)``."""
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.result_type(float))
    R, p = chain_frames(chain, q)[-1]
    return terms_to_matrix(R, p, q.shape[:-1], q.dtype)


def axis_angle(u, t):
    u = np.asarray(u, dtype=np.float64)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def chain_fk_numpy(chain: Chain, q: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """float64 numpy FK of one q (n,): (joint frames before each rotation [n x 4x4], T_root_flange)."""
    T = np.eye(4)
    joint_frames = []
    for k in range(len(chain.axes)):
        T = T @ np.asarray(chain.T_prev_joint[k])
        joint_frames.append(T.copy())
        Rk = np.eye(4)
        Rk[:3, :3] = axis_angle(chain.axes[k], q[k])
        T = T @ Rk
    return joint_frames, T @ np.asarray(chain.T_last_flange)
