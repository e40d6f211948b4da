"""Franka's published kinematics of the Panda, for the tests that hold our model to them."""

from __future__ import annotations

import math

# Franka Control Interface docs: the modified (Craig) DH table (a, d, α) of joints 1-7 (m, rad)
FRANKA_DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
]
FLANGE_D = 0.107  # m: the flange along joint 7's z
