"""jaxtyping aliases and the one axis vocabulary used on every public signature.

Axes: ``n_grasp n_place n_theta n_phi n_joints n_branch n_box n_point n_capsule`` and ``*batch``.
"""

from __future__ import annotations

from typing import TypeAlias

import jax
import numpy as np
from jaxtyping import Array, Bool, Float, Int, UInt8

Scalar: TypeAlias = Float[Array, ""] | float
ArrayLike: TypeAlias = jax.Array | np.ndarray

Vec3: TypeAlias = Float[Array, "3"]
Mat3: TypeAlias = Float[Array, "3 3"]
Transform: TypeAlias = Float[Array, "4 4"]
Transforms: TypeAlias = Float[Array, "*batch 4 4"]
Joints: TypeAlias = Float[Array, "*batch n_joints"]
Index: TypeAlias = Int[ArrayLike, ""]  # a class index (may be traced)
Angle: TypeAlias = Float[ArrayLike, ""]  # rad (may be traced)

__all__ = [
    "Angle",
    "Array",
    "ArrayLike",
    "Bool",
    "Float",
    "Index",
    "Int",
    "Joints",
    "Mat3",
    "Scalar",
    "Transform",
    "Transforms",
    "UInt8",
    "Vec3",
]
