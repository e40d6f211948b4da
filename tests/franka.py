"""Franka's published kinematics of the Panda, for the tests that hold our model to them."""

from __future__ import annotations

import math

import numpy as np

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
# the same page's joint-space limits q_min, q_max (rad), joints 1-7
FRANKA_LIMITS = [
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
]


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def dh_frames(q: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Root-frame poses of the frames after joints 1..7 and of tool0, from Franka's DH table."""
    T = np.eye(4)
    frames = []
    for (a, d, alpha), qk in zip(FRANKA_DH, q, strict=True):
        T = T @ _rx(alpha) @ _trans(a, 0, 0) @ _trans(0, 0, d) @ _rz(qk)
        frames.append(T)
    # tool0 (the gripper's mount) is the flange turned by −π/4 about its z
    return frames, T @ _trans(0, 0, FLANGE_D) @ _rz(-math.pi / 4)
