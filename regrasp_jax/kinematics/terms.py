"""Scalar algebra on "terms": a Python float (a trace-time constant) or a JAX array (a batched scalar).

Rotations and translations are written as nested tuples of terms, so that a kinematic chain's zeros and
ones fold away at trace time: on CPU, XLA is slow on many tiny matmuls, and scalar arithmetic on
(rows, samples) arrays fuses into one loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeAlias

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

# Constants this close to 0 or ±1 (cos(π/2) from an rpy, say) are snapped so that they fold away.
SNAP = 1e-15

Term: TypeAlias = Any
Rot: TypeAlias = tuple[tuple[Term, Term, Term], tuple[Term, Term, Term], tuple[Term, Term, Term]]
Vec: TypeAlias = tuple[Term, Term, Term]
IDENTITY: tuple[Rot, Vec] = (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 0.0))


def snap(x: float) -> float:
    x = float(x)
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < SNAP:
            return v
    return x


def mul(x: Term, y: Term) -> Term:
    if isinstance(x, float) and isinstance(y, float):
        return x * y
    if isinstance(x, float):
        x, y = y, x
    if isinstance(y, float):
        if y == 0.0:
            return 0.0
        if y == 1.0:
            return x
        if y == -1.0:
            return -x
    return x * y


def add(x: Term, y: Term) -> Term:
    if isinstance(x, float) and x == 0.0:
        return y
    if isinstance(y, float) and y == 0.0:
        return x
    return x + y


def dot3(a: Sequence[Term], b: Sequence[Term]) -> Term:
    return add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))


def rot_mul(A: Rot, B: Rot) -> Rot:
    cols = [(B[0][j], B[1][j], B[2][j]) for j in range(3)]
    return tuple(tuple(dot3(A[i], cols[j]) for j in range(3)) for i in range(3))  # type: ignore[return-value]


def rot_apply(A: Rot, v: Vec) -> Vec:
    return (dot3(A[0], v), dot3(A[1], v), dot3(A[2], v))


def vadd(a: Vec, b: Vec) -> Vec:
    return (add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2]))


def axis_rot(axis: tuple[float, float, float], c: Term, s: Term) -> Rot:
    """Rotation about a unit axis by the angle with cosine c and sine s (Rodrigues, exact for ±e_k)."""
    for k in range(3):
        if abs(abs(axis[k]) - 1.0) < SNAP:
            sk = s if axis[k] > 0 else -s
            i, j = (k + 1) % 3, (k + 2) % 3
            R: list[list[Term]] = [[0.0] * 3 for _ in range(3)]
            R[k][k] = 1.0
            R[i][i], R[j][j] = c, c
            R[i][j], R[j][i] = -sk, sk
            return tuple(tuple(r) for r in R)  # type: ignore[return-value]
    x, y, z = axis
    omc = 1.0 - c
    return (
        (add(c, mul(omc, x * x)), add(mul(omc, x * y), mul(s, -z)), add(mul(omc, x * z), mul(s, y))),
        (add(mul(omc, x * y), mul(s, z)), add(c, mul(omc, y * y)), add(mul(omc, y * z), mul(s, -x))),
        (add(mul(omc, x * z), mul(s, -y)), add(mul(omc, y * z), mul(s, x)), add(c, mul(omc, z * z))),
    )


def const_frame(T: np.ndarray) -> tuple[Rot, Vec]:
    R = tuple(tuple(snap(T[i, j]) for j in range(3)) for i in range(3))
    p = tuple(snap(T[i, 3]) for i in range(3))
    return R, p  # type: ignore[return-value]


def terms_to_matrix(R: Rot, p: Vec, shape: tuple[int, ...], dtype: Any) -> Float[Array, "*batch 4 4"]:
    """Stack scalar terms into (*shape, 4, 4) transforms."""
    full = lambda t: jnp.broadcast_to(jnp.asarray(t, dtype=dtype), shape)  # noqa: E731
    rows = [jnp.stack([full(R[i][0]), full(R[i][1]), full(R[i][2]), full(p[i])], axis=-1) for i in range(3)]
    rows.append(jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=dtype), (*shape, 4)))
    return jnp.stack(rows, axis=-2)
