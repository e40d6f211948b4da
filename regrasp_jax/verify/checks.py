"""Independent re-check of a plan, from scratch: nothing here uses the map or its kernels.

Forward kinematics comes from pytorch-kinematics (float64), collisions from plain numpy geometry
(separating axes for boxes, dense sampling for capsules) and trimesh (points inside the part), pad
areas from shapely. A plan is only written when every check passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
import torch

from regrasp_jax.tolerances import CLEARANCE as CLEARANCE_TOL
from regrasp_jax.tolerances import CONTACT_TOL, POSE_TOL

_SEGMENT_SAMPLES = 64  # points per capsule axis; the distance error is at most length / (2·63)


@dataclass(frozen=True)
class Check:
    """One named check of a plan: passed, with a message saying what was measured."""

    name: str
    ok: bool
    detail: str


class VerificationError(RuntimeError):
    """A plan failed a check (the message lists the failed checks)."""


def box_separation(T_a: np.ndarray, half_a: np.ndarray, T_b: np.ndarray, half_b: np.ndarray) -> float:
    """Separating-axis gap (m) between two boxes: > 0 iff disjoint (numpy, 15 axes)."""
    A, B = T_a[:3, :3].T, T_b[:3, :3].T
    axes = [*A, *B]
    for a in A:
        for b in B:
            c = np.cross(a, b)
            n = np.linalg.norm(c)
            if n > 1e-9:
                axes.append(c / n)
    d = T_b[:3, 3] - T_a[:3, 3]
    best = -np.inf
    for n in axes:
        r_a = np.abs(T_a[:3, :3].T @ n) @ half_a
        r_b = np.abs(T_b[:3, :3].T @ n) @ half_b
        best = max(best, abs(n @ d) - r_a - r_b)
    return float(best)


def segment_box_distance(a: np.ndarray, b: np.ndarray, T_box: np.ndarray, half: np.ndarray) -> float:
    """Distance (m) from segment ab to a box (negative inside): dense samples, then golden section.

    The box's signed distance is convex along a line, so the search converges to the minimum.
    """

    def f(t: np.ndarray) -> np.ndarray:
        p = (a[None] + t[:, None] * (b - a)[None] - T_box[:3, 3]) @ T_box[:3, :3]
        q = np.abs(p) - half
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    t = np.linspace(0.0, 1.0, _SEGMENT_SAMPLES)
    k = int(np.argmin(f(t)))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, len(t) - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(np.array([m1, m2]))
        if f1 < f2:
            hi = m2
        else:
            lo = m1
    return float(min(f(np.array([lo, hi, t[k]]))))


class PlanChecker:
    """Re-checks poses, limits, collisions and stability for one model (part, gripper, robot, task)."""

    def __init__(self, model: Any, *, clearance: float = CLEARANCE_TOL, contact_tol: float = CONTACT_TOL):
        import pytorch_kinematics as pk

        self.model = model
        robot = model.robot
        assert robot is not None
        with open(robot.source, "rb") as f:
            urdf = f.read()
        self.chain = pk.build_serial_chain_from_urdf(urdf, robot.flange_link).to(dtype=torch.float64)
        self.clearance = clearance
        self.contact_tol = contact_tol
        self.samples = np.concatenate(
            [model.geometry.mesh.vertices, model.geometry.surface_samples(4000, seed=7)]
        )

    # -- kinematics -------------------------------------------------------------------------------
    def link_poses_world(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World poses (4, 4) of every link of the chain at q (6,) rad, pytorch-kinematics in float64."""
        out = self.chain.forward_kinematics(torch.tensor(np.array(q, dtype=np.float64))[None], end_only=False)
        T_world_root = self.model.task.T_world_root
        return {name: T_world_root @ tf.get_matrix()[0].numpy() for name, tf in out.items()}

    def fk_world(self, q: np.ndarray) -> np.ndarray:
        """T_world_flange (4, 4) at q (6,)."""
        return self.link_poses_world(q)[self.model.robot.flange_link]

    def capsules_world(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """The robot's collision capsules (a (3,), b (3,), radius) in the world at q."""
        robot = self.model.robot
        poses = self.link_poses_world(q)
        caps = []
        for c, link in enumerate(robot.capsule_links):
            T = poses.get(link, self.model.task.T_world_root)
            a = T[:3, :3] @ robot.capsule_a_local[c] + T[:3, 3]
            b = T[:3, :3] @ robot.capsule_b_local[c] + T[:3, 3]
            caps.append((a, b, float(robot.capsule_radii[c])))
        return caps

    # -- geometry ---------------------------------------------------------------------------------
    def hand_boxes_world(
        self, T_world_flange: np.ndarray, width: float
    ) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, T_world_box, half) of the hand with the jaw closed, opened, and opened and backed off."""
        g = self.model.gripper
        opened = min(width + 2.0 * 0.01, g.max_opening)
        out = []
        for state, w, back in (("closed", width, 0.0), ("open", opened, 0.0), ("retreat", opened, 0.01)):
            for b in g.boxes_at_opening(w):
                T = b.T_flange_box.copy()
                T[:3, 3] -= back * g.hand_i
                out.append((f"{b.name}/{state}", T_world_flange @ T, b.half_extents))
        return out

    def hand_object_clear(self, T_object_flange: np.ndarray, width: float) -> tuple[bool, str]:
        """No part point deeper than the contact tolerance inside a hand box (jaw closed at ``width``)."""
        g = self.model.gripper
        worst = np.inf
        for b in g.boxes_at_opening(width):
            T = T_object_flange @ b.T_flange_box
            local = (self.samples - T[:3, 3]) @ T[:3, :3]
            depth = np.min(np.max(np.abs(local) - b.half_extents, axis=1))  # < 0: inside by −depth
            worst = min(worst, float(depth))
            # a small part could sit wholly inside a big box between samples: test box points too
            grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 7)] * 3, indexing="ij"), -1).reshape(-1, 3)
            inner = grid * np.maximum(b.half_extents - self.contact_tol, 0.0)
            if np.any(self.model.geometry.mesh.contains(inner @ T[:3, :3].T + T[:3, 3])):
                return False, f"{b.name}: a point of the box interior lies inside the part"
        return (
            worst >= -self.contact_tol,
            f"deepest part point {max(-worst, 0.0) * 1000:.3f} mm inside the hand",
        )

    def table_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_table (4, 4), half (3,)) of the task's table box."""
        t = self.model.task.table
        T = np.eye(4)
        T[:3, 3] = [t.center[0], t.center[1], 0.5 * t.point[2]]
        return T, np.array([0.5 * t.size[0], 0.5 * t.size[1], 0.5 * t.point[2]])

    def hand_clear_of(self, T_world_flange, width, boxes) -> tuple[bool, str]:
        """Hand (three states) clear of boxes [(T, half)] by the clearance."""
        gap = (
            min(
                (box_separation(T_h, h_h, T_b, h_b + self.clearance), name)
                for name, T_h, h_h in self.hand_boxes_world(T_world_flange, width)
                for T_b, h_b in boxes
            )
            if boxes
            else (np.inf, "")
        )
        return gap[0] > 0, f"smallest gap {gap[0] * 1000:.2f} mm ({gap[1]})"

    def arm_clear_of(self, q, boxes) -> tuple[bool, str]:
        """Every link capsule at q farther than the clearance from boxes [(T, half)]."""
        worst = (np.inf, "")
        for c, (a, b, r) in enumerate(self.capsules_world(q)):
            for T_b, h_b in boxes:
                worst = min(
                    worst, (segment_box_distance(a, b, T_b, h_b) - r, self.model.robot.capsule_links[c])
                )
        return worst[0] > self.clearance, f"smallest gap {worst[0] * 1000:.2f} mm ({worst[1]})"

    def stable_on_table(self, j: int, T_world_object: np.ndarray) -> tuple[bool, str]:
        """The part rests on the table on facet j: facet down at the table height, COM over it."""
        pc = self.model.placements
        H = self.model.task.table.point
        n_world = T_world_object[:3, :3] @ pc.normals[j]
        v = self.model.geometry.mesh.vertices @ T_world_object[:3, :3].T + T_world_object[:3, 3]
        lowest = v[:, 2].min()
        touching = v[np.abs(v[:, 2] - H[2]) < 1e-6]
        com = T_world_object[:3, :3] @ self.model.geometry.center_of_mass + T_world_object[:3, 3]
        ok = bool(
            np.allclose(n_world, [0, 0, -1], atol=1e-9)
            and abs(lowest - H[2]) < POSE_TOL
            and len(touching) >= 3
        )
        margin = 0.0
        if ok:
            support = shapely.MultiPoint(touching[:, :2]).convex_hull
            margin = (
                float(support.exterior.distance(shapely.Point(com[:2])))
                if support.contains(shapely.Point(com[:2]))
                else -1.0
            )
            ok = margin > 0
        return ok, f"centre of mass {margin * 1000:.2f} mm inside the support polygon"

    def pose_matches(self, q, T_world_flange) -> tuple[bool, str]:
        """FK(q) equals the planned flange pose, and q is within the joint limits."""
        err = float(np.max(np.abs(self.fk_world(q) - T_world_flange)))
        q = np.asarray(q, dtype=np.float64)
        inside = bool(
            np.all(q >= self.model.robot.lower - 1e-9) and np.all(q <= self.model.robot.upper + 1e-9)
        )
        return (
            err <= POSE_TOL and inside,
            f"pose error {err:.2e}, joints {'within' if inside else 'OUTSIDE'} limits",
        )
