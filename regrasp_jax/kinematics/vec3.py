"""3-vectors and 3 x 3 rotations as lists of scalar terms, for the elementwise closed forms of 7R arms.

A vector is 3 terms and a matrix 3 nested lists of 3 (Python floats, or arrays of one shape), so that a
closed form written with them runs on one pose or, elementwise, on a block of poses, and XLA fuses each
formula into one loop on a CPU (`kinematics.panda`, `kinematics.srs`).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from regrasp_jax.kinematics.family import TINY, safe_atan2, safe_sqrt


def unit(v: np.ndarray) -> np.ndarray:
    """v / |v| (numpy)."""
    return v / np.linalg.norm(v)


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def mv(R, v):
    """R v."""
    return [dot(R[i], v) for i in range(3)]


def mtv(R, v):
    """Rᵀ v."""
    return [R[0][j] * v[0] + R[1][j] * v[1] + R[2][j] * v[2] for j in range(3)]


def mm(A, B):
    """A B."""
    return [[A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3)] for i in range(3)]


def mtm(A, B):
    """Aᵀ B."""
    return [[A[0][i] * B[0][j] + A[1][i] * B[1][j] + A[2][i] * B[2][j] for j in range(3)] for i in range(3)]


def mmt(A, B):
    """A Bᵀ."""
    return [[dot(A[i], B[j]) for j in range(3)] for i in range(3)]


def vec(x) -> list[Any]:
    """The 3 terms of an indexable x."""
    return [x[i] for i in range(3)]


def scaled(v, s):
    return [x * s for x in v]


def basis(v):
    """Two unit vectors completing the unit v to a right-handed frame (Duff et al. 2017, branchless: no
    direction is degenerate, unlike a cross product with a fixed helper)."""
    sign = jnp.where(v[2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + v[2])
    b = v[0] * v[1] * a
    return [1.0 + sign * v[0] * v[0] * a, sign * b, -sign * v[0]], [b, sign + v[1] * v[1] * a, -v[1]]


def normalised(v):
    """(v / |v|, |v|); a zero vector reads as z (its frame is then arbitrary, and the branch unreachable
    or singular)."""
    n = safe_sqrt(dot(v, v))
    ok = n > TINY
    return [jnp.where(ok, v[0] / n, 0.0), jnp.where(ok, v[1] / n, 0.0), jnp.where(ok, v[2] / n, 1.0)], n


def rot(u, c, s):
    """Rotation about the unit axis u (3 terms) by the angle of cosine c and sine s (Rodrigues), nested lists."""
    ux, uy, uz = u
    v = 1.0 - c
    return [
        [c + ux * ux * v, ux * uy * v - uz * s, ux * uz * v + uy * s],
        [uy * ux * v + uz * s, c + uy * uy * v, uy * uz * v - ux * s],
        [uz * ux * v - uy * s, uz * uy * v + ux * s, c + uz * uz * v],
    ]


def angle_about(R, u):
    """The angle (rad) of a rotation R about the unit axis u (exact when R is such a rotation, the nearest
    otherwise: sin from the skew part along u, cos from the trace)."""
    vee = [R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]]
    return safe_atan2(dot(vee, u), R[0][0] + R[1][1] + R[2][2] - 1.0, 0.0)
