"""Small SE(3) helpers and the angle grid: rotations, 4x4 transforms, for jnp and numpy inputs alike.

Convention (URDF): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``. Transforms are 4x4, row-major. The maps'
sample angles are ``grid_angles``: ϑ_a = 2π·a/n_theta, φ_b = 2π·b/n_phi.
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.errors import RegraspInputError

TAU = 2.0 * math.pi


def grid_angles(n: int) -> Float[np.ndarray, " n"]:
    """The n sample angles 2π·a/n (rad) of a grid row; the exact values membership is tested at."""
    return TAU * np.arange(n) / n


def rot_x(a: Float[Array, ""] | float) -> Float[Array, "3 3"]:
    """Rotation by ``a`` rad about x."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([o, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])


def rot_y(a: Float[Array, ""] | float) -> Float[Array, "3 3"]:
    """Rotation by ``a`` rad about y."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, z, s]), jnp.stack([z, o, z]), jnp.stack([-s, z, c])])


def rot_z(a: Float[Array, ""] | float) -> Float[Array, "3 3"]:
    """Rotation by ``a`` rad about z."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def pose_matrix(
    xyz: Float[ArrayLike, "3"] | Sequence[float],
    rpy: Float[ArrayLike, "3"] | Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """numpy 4x4 transform from xyz (m) and URDF rpy (rad); for static model data."""
    # numpy, not jnp: static data must stay float64 whatever jax_enable_x64 says.
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = np.asarray(xyz, dtype=np.float64)
    return T


def rotation_between(a: Float[ArrayLike, "3"], b: Float[ArrayLike, "3"]) -> np.ndarray:
    """Smallest rotation taking unit vector ``a`` to unit vector ``b`` (numpy, static data).

    For antiparallel vectors the rotation is π about x when ``a`` is normal to x (so n = +z → −z is
    π about x, as docs/outputs.md fixes), else π about y, else about z.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:
        for axis in np.eye(3):
            if abs(axis @ a) < 1e-9:
                break
        else:
            axis = np.cross(a, [1.0, 0.0, 0.0])
            if np.linalg.norm(axis) < 1e-6:
                axis = np.cross(a, [0.0, 1.0, 0.0])
            axis = axis / np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    v = np.cross(a, b)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def pose_from_spec(spec: object, *, file: str | None, field: str) -> np.ndarray:
    """Parse a pose from a file: a 4x4 nested list or ``{xyz: [..], rpy_deg: [r, p, y]}``; numpy (4, 4).

    Raises ``RegraspInputError`` naming ``file`` and ``field`` when the spec is malformed.
    """
    fix = "write a 4x4 matrix or {xyz: [x, y, z], rpy_deg: [roll, pitch, yaw]}"
    if isinstance(spec, dict):
        unknown = set(spec) - {"xyz", "rpy_deg"}
        if unknown:
            raise RegraspInputError(
                f"{field}: unknown key(s) {sorted(map(str, unknown))}", file=file, fix=fix
            )
        xyz = finite_vector(spec.get("xyz", [0.0, 0.0, 0.0]), 3, file=file, field=f"{field}.xyz")
        rpy = finite_vector(spec.get("rpy_deg", [0.0, 0.0, 0.0]), 3, file=file, field=f"{field}.rpy_deg")
        return pose_matrix(xyz, np.deg2rad(rpy))
    try:
        T = np.asarray(spec, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):  # (OverflowError: an integer such as 10**400)
        raise RegraspInputError(f"{field}: not a pose", file=file, fix=fix) from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise RegraspInputError(f"{field}: a pose matrix must be 4x4 and finite", file=file, fix=fix)
    R = T[:3, :3]
    if (
        not np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
        or not np.allclose(T[3], [0, 0, 0, 1])
    ):
        raise RegraspInputError(
            f"{field}: not a rigid transform (rotation not orthonormal, or last row not 0 0 0 1)",
            file=file,
            fix=fix,
        )
    return T


def finite_vector(value: object, n: int, *, file: str | None, field: str) -> np.ndarray:
    """Parse ``n`` finite numbers from a file field, or raise ``RegraspInputError`` naming it."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):  # (OverflowError: an integer such as 10**400)
        v = np.zeros(0)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        got = reprlib.repr(value)  # a few items, a few digits: one short line for any value
        raise RegraspInputError(f"{field}: expected {n} finite numbers, got {got}", file=file)
    return v
