"""Every tolerance the planner and its checks share, named once, with the reason for its value.

Lengths in m, angles in rad. The three a plan records (``tolerances`` in the plan JSON) are
``POSE_TOL``, ``CONTACT_TOL`` and ``CLEARANCE``; the map, the plan builder and the verifier all read
them from here, so "touching" and "clear" mean the same thing everywhere.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# --- The contract: what "equal", "touching" and "clear" mean in a plan ---------------------------------
POSE_TOL = 1e-6  # m and rotation-entry units: FK(q) must equal the planned flange pose (float64)
CONTACT_TOL = 5e-4  # m: a pad "touches" what lies within this of its plane, and may sit this deep in it
CLEARANCE = 1e-3  # m: hand and arm keep this far from the table and the obstacles
RETREAT = 0.01  # m: the jaw opens by 2·RETREAT to let go, and the hand backs off RETREAT along −i

# --- Geometry round-off -----------------------------------------------------------------------------
ROUNDOFF = 1e-9  # m: lengths below this are float round-off (a rigid move of the mesh shifts ~1e-16 m)
# m²: a pad area this close to the gripper's minimum reaches it. Overlaps of exactly the minimum are
# common on parts built on a grid (5 mm × 20 mm = 1 cm²), and a rigid move changes them by ~1e-20 m².
AREA_ROUNDOFF = 1e-12
# Cross axes of a separating-axis test whose unnormalised length (the sine of the angle between the two
# edges, relative for a segment) is below this are parallel edges: they add no separating direction,
# so they are dropped (a face axis decides)
PARALLEL_EDGE_EPS = 1e-9

# --- Inverse kinematics: what "FK(q) = T" means for a branch ----------------------------------------
# float64: the closed form reaches ~1e-12 away from singular points, 1e-8 near them
IK_POS_TOL = 1e-6  # m
IK_ROT_TOL = 1e-6  # rotation-matrix entries
# float32: ~1e-7 relative rounding through ~50 operations, amplified near the wrist/elbow singularities
IK_POS_TOL_F32 = 2e-4
IK_ROT_TOL_F32 = 2e-4
# sin θ5 below this is the wrist singularity (θ4 and θ6 computed separately would lose ~eps/sin θ5)
WRIST_SING = 1e-8
WRIST_SING_F32 = 1e-3
# largest |URDF FK − analytic FK| entry at which the closed form is the URDF's arm exactly
FAMILY_VERIFY_TOL = 1e-9
# Vendor URDFs round their numbers (rpy 1.5708 for π/2 is 3.7e-6 rad off, which moves a 0.4 m link by
# 1.5 µm): axes within this (rad), offsets within this fraction of the reach, keep their family, its
# closed form then polished on the URDF's chain. Far above round-off, far below any real design offset
# (≥ 1 mm on arms of ~1 m reach).
FAMILY_DETECT_REL = 1e-5

# --- Close calls of the fused map kernel --------------------------------------------------------------
# A cell some fast test decides within this of its threshold (m, or cosine units for joint limits) is
# recomputed through the reference margins, so the map and the margins agree wherever the two
# computations' round-off could tell them apart: ~1e5 ulp of a metre-sized quantity in each precision.
CLOSE_CALL_F64 = 1e-9
CLOSE_CALL_F32 = 2e-5
# m: how far below 0 the float64 margin of a capsule that no IK candidate moves may be and still count
# as clear, where a kernel decides it once per cell (`maps.fused.cells_panda`). Margins that are 0 by
# construction (the Panda's flange capsule exactly the clearance above the table for every q7) are
# decided in the float64 reference by the round-off of each candidate's FK (~1e-15 m), and of K
# candidates some one then nearly always passes: ties go the same way. 1e-3 of the band within which
# tests take a float64 margin for round-off (1e-12), 100x that FK round-off.
FIXED_MARGIN_TIE = 1e-13


def is_f32(dtype: Any) -> bool:
    """Whether ``dtype`` is single precision (numpy or JAX dtype, or its name)."""
    return np.dtype(dtype) == np.float32


def close_call_band(dtype: Any) -> float:
    """The close-call band of a kernel computing in ``dtype``."""
    return CLOSE_CALL_F32 if is_f32(dtype) else CLOSE_CALL_F64


# A 7-joint arm's IK (the Panda family, `kinematics.panda`, He & Liu 2021; the SRS family, `kinematics.srs`,
# Shimizu et al. 2008) samples its free parameter (q7; the arm angle) at
# IK_SAMPLES values per pose, 8 branches each: K = 8·IK_SAMPLES candidates, and a cell is feasible iff
# one of them is. The task's ``ik_samples`` sets it; at most IK_SAMPLES_MAX, since the map's int8
# ``branch`` array holds the candidate's index (8·16 − 1 = 127).
IK_SAMPLES = 16


IK_SAMPLES_MAX = 16


def ik_tolerances(dtype: Any) -> tuple[float, float, float]:
    """(position m, rotation entries, wrist singularity) tolerances of IK in ``dtype``."""
    if is_f32(dtype):
        return IK_POS_TOL_F32, IK_ROT_TOL_F32, WRIST_SING_F32
    return IK_POS_TOL, IK_ROT_TOL, WRIST_SING


__all__ = [
    "AREA_ROUNDOFF",
    "CLEARANCE",
    "CLOSE_CALL_F32",
    "CLOSE_CALL_F64",
    "CONTACT_TOL",
    "FAMILY_DETECT_REL",
    "FAMILY_VERIFY_TOL",
    "IK_POS_TOL",
    "IK_POS_TOL_F32",
    "IK_ROT_TOL",
    "IK_ROT_TOL_F32",
    "IK_SAMPLES",
    "IK_SAMPLES_MAX",
    "PARALLEL_EDGE_EPS",
    "POSE_TOL",
    "RETREAT",
    "ROUNDOFF",
    "WRIST_SING",
    "WRIST_SING_F32",
    "close_call_band",
    "ik_tolerances",
    "is_f32",
]
