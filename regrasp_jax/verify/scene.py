"""What a plan names, loaded again from scratch: the part's mesh, the hand's boxes, the arm's URDF.

Nothing here comes from the planner. The mesh is read with trimesh from the plan's ``task.object_file``
(its SHA-256 must be ``task.object_sha256``) and scaled by ``object_scale``; the hand is the plan's
``gripper`` object (docs/outputs.md), compared with the gripper file it names; the arm is the URDF of
``task.robot_file``, read by pytorch-kinematics (its chain, joint limits and collision elements), with
the collision primitives bounded by capsules as docs/task-file.md describes. Loaded parts and arms are
kept by the SHA-256 of their bytes, so the candidates of one plan share one load.
"""

from __future__ import annotations

import hashlib
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from regrasp_jax.tolerances import ROUNDOFF

FINGERS = ("finger+", "finger-")
_CACHE_LIMIT = 16  # parts and arms kept in memory (a test session solves a few dozen tasks)
_parts: dict[tuple[str, str, float], Part] = {}
_arms: dict[str, Arm] = {}


class SceneError(ValueError):
    """A file the plan names is missing, differs from what the plan recorded, or cannot be read."""


# --------------------------------------------------------------------------------------------------
# Poses


def rpy_matrix(rpy: Any) -> np.ndarray:
    """(3, 3) URDF rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` of (roll, pitch, yaw) rad, float64."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def pose(xyz: Any = (0.0, 0.0, 0.0), R: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) transform of a translation (3,) m and a rotation (3, 3)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = np.asarray(xyz, dtype=np.float64)
    return T


def rigid_error(T: np.ndarray) -> float:
    """How far a (4, 4) matrix is from a rigid transform: max |RᵀR − I|, |det R − 1|, |last row − 0 0 0 1|."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return math.inf
    R = T[:3, :3]
    return float(
        max(
            np.max(np.abs(R.T @ R - np.eye(3))),
            abs(np.linalg.det(R) - 1.0),
            np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])),
        )
    )


# --------------------------------------------------------------------------------------------------
# The part


@dataclass(frozen=True, eq=False)
class Part:
    """The part in its own frame (m): a closed trimesh with outward normals, its triangles and centroid."""

    mesh: Any  # trimesh.Trimesh
    vertices: np.ndarray  # (n, 3)
    faces: np.ndarray  # (m, 3)
    normals: np.ndarray  # (m, 3) outward unit normals
    triangles: np.ndarray  # (m, 3, 3)
    center_of_mass: np.ndarray  # (3,) uniform density

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(k,) bool: which points (k, 3) lie inside the part."""
        return np.asarray(self.mesh.contains(np.asarray(points, dtype=np.float64).reshape(-1, 3)))


def part_from_bytes(data: bytes, suffix: str, scale: float) -> Part:
    """Read mesh bytes (stl, obj, ply, off) as a closed part scaled by ``scale``; `SceneError` if it is not one."""
    key = (hashlib.sha256(data).hexdigest(), suffix, float(scale))
    if key in _parts:
        return _parts[key]
    import trimesh

    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=suffix, force="mesh", process=False)
    except Exception as error:
        raise SceneError(f"trimesh cannot read it as {suffix} ({type(error).__name__}: {error})") from None
    if isinstance(loaded, trimesh.Scene):
        loaded = trimesh.util.concatenate([g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)])
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise SceneError("no triangles in it")
    if not (math.isfinite(scale) and scale > 0):
        raise SceneError(f"object_scale {scale!r} is not a positive number")
    mesh = trimesh.Trimesh(
        vertices=np.asarray(loaded.vertices, dtype=np.float64) * float(scale),
        faces=np.asarray(loaded.faces, dtype=np.int64),
        process=True,
    )
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if not mesh.is_watertight:
        raise SceneError("the mesh is not closed (watertight), so its inside is undefined")
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    if mesh.volume < 0:
        mesh.invert()
    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = vertices[faces]
    n = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    part = Part(mesh, vertices, faces, normals, triangles, np.asarray(mesh.center_mass, dtype=np.float64))
    if len(_parts) >= _CACHE_LIMIT:
        _parts.clear()
    _parts[key] = part
    return part


def load_part(task: dict[str, Any], part_bytes: bytes | None = None) -> tuple[Part, str]:
    """The part named by a plan's ``task`` (``object_file``, ``object_sha256``, ``object_scale``), and how it was read.

    ``part_bytes``: the bytes that are to be written at ``object_file`` (a built-in part's STL, before
    the caller writes it beside its outputs); they must have the recorded SHA-256 as the file would.
    """
    name = str(task.get("object_file", ""))
    path = Path(name)
    if part_bytes is not None:
        data, how = part_bytes, "the bytes to be written there"
    elif path.is_file():
        data, how = path.read_bytes(), "the file"
    else:
        raise SceneError(f"object_file {name!r} is not a file")
    digest = hashlib.sha256(data).hexdigest()
    if digest != task.get("object_sha256"):
        raise SceneError(
            f"SHA-256 of {how} at {name} is {digest}, the plan records {task.get('object_sha256')}"
        )
    scale = float(task.get("object_scale", 1.0))
    return part_from_bytes(data, path.suffix.lower().lstrip(".") or "stl", scale), f"{how} at {name}"


# --------------------------------------------------------------------------------------------------
# The hand


class HandBox(NamedTuple):
    """A box of the hand: name, half extents (3,) m, pose in the flange frame (4, 4) with the jaw closed."""

    name: str
    half: np.ndarray
    T_flange_box: np.ndarray


@dataclass(frozen=True)
class Hand:
    """The plan's ``gripper`` object (docs/outputs.md), in the flange frame."""

    boxes: tuple[HandBox, ...]
    min_contact_area: float  # m²
    hand_i: np.ndarray  # (3,) along the fingers, out of the hand
    min_opening: float  # m
    hand_k: np.ndarray  # (3,) the closing axis, from finger- to finger+
    max_opening: float  # m
    grasp_point: np.ndarray  # (3,) m, on the pads' plane

    @property
    def T_flange_hand(self) -> np.ndarray:
        """(4, 4) the hand frame [i, k × i, k | grasp point] in the flange frame."""
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = self.hand_i, np.cross(self.hand_k, self.hand_i), self.hand_k
        T[:3, 3] = self.grasp_point
        return T

    def boxes_at(self, width: float) -> list[HandBox]:
        """The boxes with the jaw open to ``width`` m: ``finger+`` moved by +width/2 along ``hand_k``, ``finger-`` by −width/2."""
        out = []
        for b in self.boxes:
            sign = {"finger+": 1.0, "finger-": -1.0}.get(b.name, 0.0)
            T = b.T_flange_box.copy()
            T[:3, 3] += sign * 0.5 * width * self.hand_k
            out.append(HandBox(b.name, b.half, T))
        return out


def hand_from_dict(g: dict[str, Any]) -> Hand:
    """The plan's ``gripper`` object as a `Hand`; `SceneError` if a field is missing or malformed."""
    try:
        boxes = tuple(
            HandBox(
                str(b["name"]),
                np.asarray(b["half_extents"], dtype=np.float64).reshape(3),
                np.asarray(b["T_flange_box"], dtype=np.float64).reshape(4, 4),
            )
            for b in g["boxes"]
        )
        vec = {k: np.asarray(g[k], dtype=np.float64).reshape(3) for k in ("hand_i", "hand_k", "grasp_point")}
        hand = Hand(
            boxes=boxes,
            min_contact_area=float(g["min_contact_area"]),
            min_opening=float(g["min_opening"]),
            max_opening=float(g["max_opening"]),
            **vec,
        )
    except (KeyError, TypeError, ValueError) as error:
        raise SceneError(
            f"the plan's gripper object is malformed ({type(error).__name__}: {error})"
        ) from None
    names = [b.name for b in boxes]
    for required in ("palm", *FINGERS):
        if names.count(required) != 1:
            raise SceneError(
                f"the gripper needs exactly one box named {required!r}, it has {names.count(required)}"
            )
    if abs(np.linalg.norm(hand.hand_i) - 1) > 1e-9 or abs(np.linalg.norm(hand.hand_k) - 1) > 1e-9:
        raise SceneError("hand_i and hand_k must be unit vectors")
    if abs(hand.hand_i @ hand.hand_k) > 1e-9:
        raise SceneError("hand_i and hand_k must be orthogonal")
    for b in boxes:
        if rigid_error(b.T_flange_box) > 1e-9 or np.any(b.half <= 0):
            raise SceneError(f"box {b.name!r}: not a rigid pose with positive half extents")
    return hand


def gripper_file_differences(hand: Hand, path: str) -> list[str]:
    """What differs between the plan's gripper and the gripper file at ``path`` (docs/gripper-file.md)."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        boxes = {str(b["name"]): b for b in data["boxes"]}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as error:
        return [f"cannot read {path} ({type(error).__name__})"]
    out = []

    def differs(a: Any, b: Any) -> bool:
        try:
            return not np.allclose(
                np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), atol=ROUNDOFF
            )
        except (TypeError, ValueError):
            return True

    for key in ("hand_i", "hand_k", "grasp_point", "min_opening", "max_opening", "min_contact_area"):
        ours = getattr(hand, key)
        if key not in data or differs(data[key], ours):
            out.append(key)
    if sorted(boxes) != sorted(b.name for b in hand.boxes):
        out.append("box names")
        return out
    for b in hand.boxes:
        spec = boxes[b.name]
        T = spec.get("T_flange_box")
        if isinstance(T, dict):
            T = pose(T.get("xyz", (0.0, 0.0, 0.0)), rpy_matrix(np.radians(T.get("rpy_deg", (0.0, 0.0, 0.0)))))
        if differs(spec.get("half_extents"), b.half) or differs(T, b.T_flange_box):
            out.append(f"box {b.name!r}")
    return out


# --------------------------------------------------------------------------------------------------
# The arm


@dataclass(frozen=True)
class Capsule:
    """A segment a–b with a radius, in the frame of ``link`` (m)."""

    link: str
    a: np.ndarray
    b: np.ndarray
    radius: float


@dataclass(frozen=True, eq=False)
class Arm:
    """The URDF's chain from its root to the flange link (pytorch-kinematics, float64), limits and capsules."""

    chain: Any  # pytorch_kinematics.SerialChain
    flange_link: str
    lower: np.ndarray  # (n_joint,) rad
    upper: np.ndarray
    capsules: tuple[Capsule, ...]
    unchecked: tuple[str, ...]  # links whose collision geometry is no primitive (not checked, as in the map)

    def link_poses(self, q: np.ndarray, T_world_root: np.ndarray) -> dict[str, np.ndarray]:
        """World poses (4, 4) of every link of the chain at q (n_joint,) rad."""
        import torch

        th = torch.tensor(np.asarray(q, dtype=np.float64))[None]
        out = self.chain.forward_kinematics(th, end_only=False)
        return {name: T_world_root @ tf.get_matrix()[0].numpy() for name, tf in out.items()}

    def capsules_world(
        self, q: np.ndarray, T_world_root: np.ndarray
    ) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
        """(link, a (3,), b (3,), radius) of every capsule in the world at q."""
        poses = self.link_poses(q, T_world_root)
        out = []
        for c in self.capsules:
            T = poses[c.link]
            out.append((c.link, T[:3, :3] @ c.a + T[:3, 3], T[:3, :3] @ c.b + T[:3, 3], c.radius))
        return out


def _flange_link(robot: Any) -> str:
    """``tool0`` when the URDF has it, else the leaf with the most moving joints above it (docs/task-file.md)."""
    if "tool0" in robot.link_map:
        return "tool0"
    parents = {j.child: j for j in robot.joints}
    children = {j.parent for j in robot.joints}

    def score(link: str) -> tuple[int, int]:
        moving = depth = 0
        while link in parents:
            moving += parents[link].type != "fixed"
            depth += 1
            link = parents[link].parent
        return moving, depth

    leaves = [name for name in robot.link_map if name not in children]
    return max(sorted(leaves), key=score)


def _capsules(link: Any) -> tuple[list[Capsule], bool]:
    """A link's collision primitives as capsules that contain them; and whether some geometry was not one."""
    from pytorch_kinematics.urdf_parser_py import urdf as up

    out, other = [], False
    for col in link.collisions:
        g = col.geometry
        origin = col.origin
        T = pose(origin.xyz, rpy_matrix(origin.rpy)) if origin is not None else np.eye(4)
        if isinstance(g, up.Cylinder | up.Capsule):
            r, half_len = float(g.radius), 0.5 * float(g.length)
            a, b = np.array([0.0, 0.0, -half_len]), np.array([0.0, 0.0, half_len])
        elif isinstance(g, up.Sphere):
            r, a, b = float(g.radius), np.zeros(3), np.zeros(3)
        elif isinstance(g, up.Box):
            size = np.asarray(g.size, dtype=np.float64)
            k = int(np.argmax(size))
            r = 0.5 * float(np.hypot(*np.delete(size, k)))  # reaches the corners of the cross-section
            a, b = np.zeros(3), np.zeros(3)
            a[k], b[k] = -0.5 * size[k], 0.5 * size[k]
        else:
            other = True
            continue
        out.append(Capsule(link.name, T[:3, :3] @ a + T[:3, 3], T[:3, :3] @ b + T[:3, 3], r))
    return out, other


def arm_from_bytes(data: bytes) -> Arm:
    """The arm of URDF bytes; `SceneError` if pytorch-kinematics cannot read it or it declares entities."""
    key = hashlib.sha256(data).hexdigest()
    if key in _arms:
        return _arms[key]
    if b"<!ENTITY" in data or b"<!DOCTYPE" in data:
        raise SceneError("the URDF declares a DTD or entities, which are not read")
    import pytorch_kinematics as pk
    import torch
    from pytorch_kinematics.urdf_parser_py.urdf import URDF

    try:
        robot = URDF.from_xml_string(data)
        flange = _flange_link(robot)
        chain = pk.build_serial_chain_from_urdf(data, flange).to(dtype=torch.float64)
    except Exception as error:  # the parser's own errors, whatever their type
        raise SceneError(
            f"pytorch-kinematics cannot read the URDF ({type(error).__name__}: {error})"
        ) from None
    lower, upper = (np.asarray(v, dtype=np.float64) for v in chain.get_joint_limits())
    capsules: list[Capsule] = []
    unchecked = []
    for name in chain.get_link_names():
        caps, other = _capsules(robot.link_map[name])
        capsules += caps
        if other:
            unchecked.append(name)
    arm = Arm(chain, flange, lower, upper, tuple(capsules), tuple(unchecked))
    if len(_arms) >= _CACHE_LIMIT:
        _arms.clear()
    _arms[key] = arm
    return arm


def load_arm(task: dict[str, Any]) -> Arm:
    """The arm of a plan's ``task.robot_file``."""
    path = Path(str(task.get("robot_file", "")))
    if not path.is_file():
        raise SceneError(f"robot_file {str(path)!r} is not a file")
    return arm_from_bytes(path.read_bytes())


# --------------------------------------------------------------------------------------------------
# The cell


@dataclass(frozen=True)
class Obstacle:
    """A box in the world: pose (4, 4) and half extents (3,) m."""

    T_world_box: np.ndarray
    half: np.ndarray


def table_box(task: dict[str, Any]) -> Obstacle:
    """The table as a box from the floor to the table point's height (docs/outputs.md, ``task.table``)."""
    t = task["table"]
    H = np.asarray(t["point"], dtype=np.float64)
    size, center = np.asarray(t["size"], dtype=np.float64), np.asarray(t["center"], dtype=np.float64)
    return Obstacle(
        pose([center[0], center[1], 0.5 * H[2]]), np.array([0.5 * size[0], 0.5 * size[1], 0.5 * H[2]])
    )


def situation_boxes(situation: dict[str, Any]) -> list[Obstacle]:
    """The obstacle boxes of a ``pick`` or ``place`` situation."""
    return [
        Obstacle(
            np.asarray(o["box"]["T_world_box"], dtype=np.float64),
            0.5 * np.asarray(o["box"]["size"], dtype=np.float64),
        )
        for o in situation.get("obstacles", [])
    ]
