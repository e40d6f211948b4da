"""The pytorch-kinematics reference solver both benchmarks compare our IK with (one set of settings)."""

from __future__ import annotations

from typing import Any

import numpy as np


def pk_chain_and_solver(robot: Any) -> tuple[Any, Any]:
    """(serial chain, batched ``PseudoInverseIK``) of a loaded robot, float64, within its joint limits."""
    import pytorch_kinematics as pk
    import torch

    with open(robot.source) as f:
        chain = pk.build_serial_chain_from_urdf(f.read(), robot.flange_link).to(dtype=torch.float64)
    limits = torch.tensor(np.stack([robot.lower, robot.upper], axis=1))
    solver = pk.PseudoInverseIK(
        chain,
        max_iterations=100,
        num_retries=8,
        joint_limits=limits,
        early_stopping_any_converged=True,
        pos_tolerance=1e-4,
        rot_tolerance=1e-3,
        lr=0.5,
    )
    return chain, solver
