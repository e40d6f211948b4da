"""KUKA's published kinematics of the LBR iiwa 14 R820, for the tests that hold our model to them."""

from __future__ import annotations

import math

import numpy as np

# KUKA's specification (LBR iiwa 7 R800, LBR iiwa 14 R820): base to shoulder, shoulder to elbow, elbow to
# wrist, wrist to flange (m), the names d_bs, d_se, d_ew, d_wf of the SRS literature
D_BS, D_SE, D_EW, D_WF = 0.36, 0.42, 0.40, 0.126
# the standard (distal) DH table (d, α) of joints 1-7, a = 0 throughout (m, rad): the axes' directions at
# the zero pose, the arm straight up
IIWA_DH = [
    (D_BS, -math.pi / 2),
    (0.0, math.pi / 2),
    (D_SE, math.pi / 2),
    (0.0, -math.pi / 2),
    (D_EW, -math.pi / 2),
    (0.0, math.pi / 2),
    (D_WF, 0.0),
]
# the same specification's ranges of motion (±deg) and speeds (deg/s), joints 1-7
IIWA_RANGE_DEG = [170, 120, 170, 120, 170, 120, 175]
IIWA_SPEED_DEG = [85, 85, 100, 75, 130, 135, 135]
IIWA_LIMITS = [(-math.radians(r), math.radians(r)) for r in IIWA_RANGE_DEG]


def _dh(d: float, alpha: float, theta: float) -> np.ndarray:
    """Rz(θ) Tz(d) Rx(α) (a = 0)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [[ct, -st * ca, st * sa, 0.0], [st, ct * ca, -ct * sa, 0.0], [0.0, sa, ca, d], [0, 0, 0, 1.0]]
    )


def dh_frames(q: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Root-frame poses of the DH frames 1..7 (frame k after joint k: frame 1 at the shoulder S, frame 3
    at the elbow E, frame 5 at the wrist point W, frame 7 the flange) and of tool0 (the flange itself)."""
    T = np.eye(4)
    frames = []
    for (d, alpha), qk in zip(IIWA_DH, q, strict=True):
        T = T @ _dh(d, alpha, float(qk))
        frames.append(T)
    return frames, T


def shoulder_elbow_wrist(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S, E, W (3,) m in the root frame at q (7,) rad, from the DH table."""
    frames, _ = dh_frames(q)
    return frames[0][:3, 3], frames[2][:3, 3], frames[4][:3, 3]


def arm_angle(S: np.ndarray, E: np.ndarray, W: np.ndarray, up: np.ndarray) -> float:
    """The arm angle ψ (rad) of the triangle S, E, W: the angle about S→W from the half-plane through S→W
    on the side of ``up`` (axis 1's direction) to the elbow, right-handed about S→W."""
    k = (W - S) / np.linalg.norm(W - S)
    v = (E - S) - ((E - S) @ k) * k
    r = up - (up @ k) * k
    r = r / np.linalg.norm(r)
    return math.atan2(float(k @ np.cross(r, v)), float(r @ v))


# The ROS description iiwa_stack (IFL-CAMP, iiwa_description/urdf/iiwa14.xacro): its joint origins
# (xyz m, rpy rad) from iiwa_link_0 to iiwa_link_7, then iiwa_link_ee, each joint about its z
IIWA_STACK_ORIGINS = [
    ((0.0, 0.0, 0.1575), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.2025), (math.pi / 2, 0.0, math.pi)),
    ((0.0, 0.2045, 0.0), (math.pi / 2, 0.0, math.pi)),
    ((0.0, 0.0, 0.2155), (math.pi / 2, 0.0, 0.0)),
    ((0.0, 0.1845, 0.0), (-math.pi / 2, math.pi, 0.0)),
    ((0.0, 0.0, 0.2155), (math.pi / 2, 0.0, 0.0)),
    ((0.0, 0.081, 0.0), (-math.pi / 2, math.pi, 0.0)),
]
IIWA_STACK_EE = ((0.0, 0.0, 0.045), (math.pi, math.pi, math.pi))


def _origin(xyz, rpy) -> np.ndarray:
    """A URDF origin: Tr(xyz) Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T = np.eye(4)
    T[:3, :3] = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    T[:3, 3] = xyz
    return T


def iiwa_stack_flange(q: np.ndarray) -> np.ndarray:
    """iiwa_stack's iiwa_link_ee (4, 4) in iiwa_link_0 at q (7,) rad."""
    T = np.eye(4)
    for (xyz, rpy), qk in zip(IIWA_STACK_ORIGINS, q, strict=True):
        c, s = math.cos(float(qk)), math.sin(float(qk))
        T = T @ _origin(xyz, rpy) @ np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    return T @ _origin(*IIWA_STACK_EE)
