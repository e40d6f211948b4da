"""What a plan names, loaded again from scratch: the part's mesh, the hand's boxes, the arm's URDF.

Nothing here comes from the planner. The mesh is read with trimesh from the plan's ``task.object_file``
(its SHA-256 must be ``task.object_sha256``) and scaled by ``object_scale``; the hand is the plan's
``gripper`` object (docs/outputs.md), compared with the gripper file it names; the arm is the URDF of
``task.robot_file``, read here with defusedxml (its chain, joint limits and collision
elements; tests hold its forward kinematics to pytorch-kinematics').
Every collision element of every chain link is kept as the URDF gives it, as python-fcl geometry:
boxes, cylinders, spheres and capsules as fcl primitives, meshes read with trimesh (``package://NAME/…``
looked up in the folders named NAME above the URDF and in the package directories given,
``file://`` URIs and paths relative to the URDF, ``scale`` applied) as fcl convex polytopes when they
are closed and convex, else as triangle surfaces with their hull as a lower bound. Nothing is left
unchecked: a mesh that cannot be found or read is a `SceneError` naming the link and the paths tried.
Loaded parts and arms are kept by the SHA-256 of their bytes (arms with their folders), so the
candidates of one plan share one load, and an arm's fcl objects are built once.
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
_arms: dict[tuple[str, str, tuple[str, ...]], Arm] = {}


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
class Solid:
    """A posed fcl object and what its distances need: a solid primitive or convex mesh, or a mesh surface.

    ``hull``: for a mesh that is not convex, the fcl object of its convex hull (a lower bound on its
    distances), posed with it; ``mesh``: that mesh (trimesh, in the object's frame), to tell whether
    something lies wholly inside it, which its surface alone does not show; ``point``: (3,) a point
    inside it, in its own frame.
    """

    name: str
    collision_object: Any  # fcl.CollisionObject
    hull: Any  # fcl.CollisionObject | None
    mesh: Any  # trimesh.Trimesh | None
    point: np.ndarray

    def place(self, T_world_solid: np.ndarray) -> None:
        """Pose the fcl objects at T_world_solid (4, 4)."""
        import fcl

        transform = fcl.Transform(T_world_solid[:3, :3], T_world_solid[:3, 3])
        self.collision_object.setTransform(transform)
        if self.hull is not None:
            self.hull.setTransform(transform)


@dataclass(frozen=True, eq=False)
class LinkShape:
    """One collision element of a chain link, as the URDF gives it: ``kind`` box, cylinder, sphere, capsule or
    mesh, posed T_link_shape (4, 4) in the link frame; ``source`` is the mesh file read ("" otherwise)."""

    link: str
    kind: str
    T_link_shape: np.ndarray
    solid: Solid
    source: str


class LinkDistance(NamedTuple):
    """How far a link is from one of the objects it was measured against (m, negative: how deep they overlap).

    ``exact`` is False for a lower bound: a non-convex mesh's hull farther than the distance asked to be exact.
    """

    link: str
    other: int  # which of the objects measured against, by position
    distance: float
    exact: bool


_OVERLAP_CONTACTS = 64  # contacts fcl reports between overlapping meshes; the deepest gives the depth


def solid_distance(a: Solid, b: Solid, exact_within: float = math.inf) -> tuple[float, bool]:
    """(distance m, exact) of two posed solids: negative when they overlap (minus the penetration depth),
    0.0 when one lies wholly inside a closed mesh surface (depth not measured)."""
    import fcl

    if a.hull is not None or b.hull is not None:
        request = fcl.DistanceRequest(enable_signed_distance=True)
        outer_a = a.collision_object if a.hull is None else a.hull
        outer_b = b.collision_object if b.hull is None else b.hull
        lower = fcl.distance(outer_a, outer_b, request)
        if lower > exact_within:
            return float(lower), False
    if a.mesh is None and b.mesh is None:  # solids: fcl's signed distance is exact, negative inside
        d = fcl.distance(
            a.collision_object, b.collision_object, fcl.DistanceRequest(enable_signed_distance=True)
        )
        return float(d), True
    d = fcl.distance(a.collision_object, b.collision_object, fcl.DistanceRequest())
    if d > 0.0:
        # two surfaces apart may still be one inside the other: test a point of each in the other
        if _inside(a, b) or _inside(b, a):
            return 0.0, True
        return float(d), True
    result = fcl.CollisionResult()  # fcl's distance of overlapping meshes is −1: take the contacts' depth
    fcl.collide(
        a.collision_object,
        b.collision_object,
        fcl.CollisionRequest(num_max_contacts=_OVERLAP_CONTACTS, enable_contact=True),
        result,
    )
    return -max((float(c.penetration_depth) for c in result.contacts), default=0.0), True


def _inside(outer: Solid, inner: Solid) -> bool:
    """Whether ``inner``'s inside point lies in ``outer``'s closed mesh (False for a solid or an open mesh)."""
    if outer.mesh is None or not outer.mesh.is_watertight:
        return False
    T_world_outer = _pose_of(outer.collision_object)
    T_world_inner = _pose_of(inner.collision_object)
    p_world = T_world_inner[:3, :3] @ inner.point + T_world_inner[:3, 3]
    p_outer = T_world_outer[:3, :3].T @ (p_world - T_world_outer[:3, 3])
    lo, hi = outer.mesh.bounds
    if np.any(p_outer < lo) or np.any(p_outer > hi):
        return False
    return bool(outer.mesh.contains(p_outer[None])[0])


def _pose_of(obj: Any) -> np.ndarray:
    """(4, 4) world pose of an fcl.CollisionObject."""
    return pose(obj.getTranslation(), obj.getRotation())


# mesh digest -> fcl geometry, its hull, the trimesh (None when convex), a point inside
_solids: dict[tuple[str, str], tuple[Any, Any, Any, np.ndarray]] = {}


def mesh_solid(name: str, vertices: np.ndarray, faces: np.ndarray) -> Solid:
    """A mesh (vertices (n, 3) m, faces (m, 3)) as a `Solid`: fcl.Convex when it is a closed convex mesh
    (exact, fast), else a BVH of its triangles with its hull as a lower bound. Geometry is kept by digest."""
    import fcl
    import trimesh

    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    key = (hashlib.sha256(vertices.tobytes() + faces.tobytes()).hexdigest(), "mesh")
    if key not in _solids:
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
        if mesh.is_watertight and mesh.is_convex:
            flat = np.c_[np.full(len(mesh.faces), 3), mesh.faces].ravel().astype(np.int32)
            geometry = fcl.Convex(np.asarray(mesh.vertices, dtype=np.float64), len(mesh.faces), flat)
            _solids[key] = (geometry, None, None, vertices.mean(axis=0))
        else:
            bvh = fcl.BVHModel()
            bvh.beginModel(len(vertices), len(faces))
            bvh.addSubModel(vertices, faces)
            bvh.endModel()
            hull = mesh.convex_hull
            flat = np.c_[np.full(len(hull.faces), 3), hull.faces].ravel().astype(np.int32)
            hull_geometry = fcl.Convex(np.asarray(hull.vertices, dtype=np.float64), len(hull.faces), flat)
            _solids[key] = (bvh, hull_geometry, mesh, _a_point_inside(mesh))
        if len(_solids) > 64 * _CACHE_LIMIT:
            _solids.pop(next(iter(_solids)))
    geometry, hull_geometry, mesh, inner = _solids[key]
    hull = None if hull_geometry is None else fcl.CollisionObject(hull_geometry, fcl.Transform())
    return Solid(name, fcl.CollisionObject(geometry, fcl.Transform()), hull, mesh, inner.copy())


# A mesh of more closed bodies than this is kept as one solid: an fcl object per body costs a distance
# query per body, and assemblies with many small shells (screws) gain little from them.
MAX_BODIES = 16


def closed_bodies(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """A mesh (vertices (n, 3) m, faces (m, 3)) as its closed bodies, when it has 2 to `MAX_BODIES` and every
    one is closed (shells of an assembly, overlapping or apart: each is then a solid of its own, convex ones
    exact, and a point inside two overlapping shells counts as inside); else the mesh as it is."""
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
    if not mesh.is_watertight:
        return [(vertices, faces)]
    parts = mesh.split(only_watertight=False)
    if not 1 < len(parts) <= MAX_BODIES or not all(p.is_watertight for p in parts):
        return [(vertices, faces)]
    return [(np.asarray(p.vertices, dtype=np.float64), np.asarray(p.faces)) for p in parts]


def _a_point_inside(mesh: Any) -> np.ndarray:
    """(3,) a point just inside a mesh (behind its first face), or its first vertex if none is found."""
    n = mesh.face_normals[0]
    c = mesh.triangles_center[0]
    for step in np.array([1e-6, 1e-4, 1e-3]) * float(np.max(mesh.extents)):
        p = c - step * n
        if mesh.is_watertight and bool(mesh.contains(p[None])[0]):
            return p
    return np.asarray(mesh.vertices[0], dtype=np.float64)


def box_solid(name: str, half: np.ndarray) -> Solid:
    """A solid box of half extents (3,) m, centred on its frame."""
    import fcl

    box = fcl.Box(*(2.0 * np.asarray(half, dtype=np.float64)))
    return Solid(name, fcl.CollisionObject(box, fcl.Transform()), None, None, np.zeros(3))


@dataclass(frozen=True)
class ChainJoint:
    """One joint of the root-to-flange chain as the URDF states it: origin (4, 4), axis (3,), limits rad or m."""

    name: str
    kind: str  # "revolute", "continuous", "prismatic" or "fixed"
    child: str  # the link it moves
    T_parent_joint: np.ndarray  # (4, 4) the joint's <origin> in its parent link's frame
    axis: np.ndarray  # (3,) unit, joint frame
    lower: float
    upper: float

    def motion(self, q: float) -> np.ndarray:
        """(4, 4) the joint's own motion at q (rad for revolute joints, m for prismatic ones)."""
        T = np.eye(4)
        if self.kind in ("revolute", "continuous"):
            x, y, z = self.axis
            c, s = math.cos(q), math.sin(q)
            K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
            T[:3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)  # Rodrigues
        elif self.kind == "prismatic":
            T[:3, 3] = q * self.axis
        return T


@dataclass(frozen=True, eq=False)
class Arm:
    """The URDF's chain from its root to the flange link (read here, float64), its joint limits, and
    every chain link's collision geometry as the URDF gives it (``shapes``: fcl objects kept per arm and
    re-posed by each query, so one arm is measured from one thread at a time)."""

    root_link: str
    joints: tuple[ChainJoint, ...]  # root to flange, fixed joints included
    flange_link: str
    lower: np.ndarray  # (n_joint,) of the moving joints, rad
    upper: np.ndarray
    shapes: tuple[LinkShape, ...]
    capsules: tuple[Capsule, ...]  # the primitives bounded by capsules, a coarse outline (meshes have none)

    @property
    def link_names(self) -> tuple[str, ...]:
        """The chain's links, root first."""
        return (self.root_link, *(j.child for j in self.joints))

    def link_poses(self, q: np.ndarray, T_world_root: np.ndarray) -> dict[str, np.ndarray]:
        """World poses (4, 4) of every link of the chain at q (n_joint,) rad."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        T = np.asarray(T_world_root, dtype=np.float64)
        out = {self.root_link: T}
        k = 0
        for joint in self.joints:
            T = T @ joint.T_parent_joint
            if joint.kind != "fixed":
                T = T @ joint.motion(float(q[k]))
                k += 1
            out[joint.child] = T
        return out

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

    def distances(
        self,
        q: np.ndarray,
        T_world_root: np.ndarray,
        others: list[Solid],
        *,
        exact_within: float = math.inf,
    ) -> list[LinkDistance]:
        """Per link with collision geometry and per posed solid of ``others``, the smallest distance at q.

        q (n_joint,) rad, T_world_root (4, 4); a pair whose lower bound exceeds ``exact_within`` m is
        reported at that bound (``exact`` False), which saves the slow surface distance of a far mesh.
        """
        poses = self.link_poses(q, T_world_root)
        best: dict[tuple[str, int], tuple[float, bool]] = {}
        for shape in self.shapes:
            shape.solid.place(poses[shape.link] @ shape.T_link_shape)
            for k, other in enumerate(others):
                d = solid_distance(shape.solid, other, exact_within)
                if (shape.link, k) not in best or d[0] < best[shape.link, k][0]:
                    best[shape.link, k] = d
        return [LinkDistance(link, k, d, exact) for (link, k), (d, exact) in best.items()]

    def distances_to_boxes(
        self,
        q: np.ndarray,
        T_world_root: np.ndarray,
        boxes: list[Obstacle],
        *,
        exact_within: float = math.inf,
    ) -> list[LinkDistance]:
        """`distances` to boxes (``other`` is the box's position in ``boxes``)."""
        solids = []
        for k, o in enumerate(boxes):
            s = box_solid(f"box {k}", o.half)
            s.place(o.T_world_box)
            solids.append(s)
        return self.distances(q, T_world_root, solids, exact_within=exact_within)


def mesh_candidates(filename: str, base_dir: Path | None, package_dirs: tuple[Path, ...]) -> list[Path]:
    """Where a URDF mesh ``filename`` may be, in the order tried.

    ``package://NAME/rel``: ``DIR/rel`` for every folder DIR named NAME among the URDF's folder and those
    above it, then ``DIR/NAME/rel`` beside them, then the same in each of ``package_dirs``; ``file://``
    URIs and plain paths: as written, relative to the URDF's folder.
    """
    from urllib.parse import unquote

    if filename.startswith("package://"):
        name, _, rel = filename.removeprefix("package://").partition("/")
        roots = [*([base_dir, *base_dir.parents] if base_dir is not None else []), *package_dirs]
        out = []
        for root in roots:
            if root.name == name:
                out.append(root / rel)
            out.append(root / name / rel)
        return list(dict.fromkeys(out))
    path = Path(unquote(filename.removeprefix("file://")))
    if path.is_absolute():
        return [path]
    return [base_dir / path] if base_dir is not None else [path]


_meshes: dict[tuple[str, int, int], tuple[np.ndarray, np.ndarray]] = {}  # (path, mtime, size) -> mesh


def _read_mesh(link: str, filename: str, base_dir: Path | None, package_dirs: tuple[Path, ...]) -> tuple:
    """(vertices (n, 3), faces (m, 3), path) of a link's mesh file, in the file's units; `SceneError` if
    it cannot be found or read."""
    import trimesh

    looked = mesh_candidates(filename, base_dir, package_dirs)
    path = next((p for p in looked if p.is_file()), None)
    if path is None:
        where = ", ".join(str(p) for p in looked) or "nowhere (no URDF folder to resolve it from)"
        raise SceneError(
            f"link {link!r}: collision mesh {filename!r} not found; looked in {where} "
            "(give the folder that holds the package as a package directory)"
        )
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _meshes:
        try:
            loaded = trimesh.load(str(path), force="mesh", process=False)
        except Exception as error:  # trimesh's own errors, whatever their type
            raise SceneError(
                f"link {link!r}: trimesh cannot read collision mesh {path} ({type(error).__name__}: {error})"
            ) from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise SceneError(f"link {link!r}: collision mesh {path} has no triangles")
        if len(_meshes) >= 64 * _CACHE_LIMIT:
            _meshes.clear()
        _meshes[key] = (
            np.asarray(loaded.vertices, dtype=np.float64),
            np.asarray(loaded.faces, dtype=np.int64),
        )
    vertices, faces = _meshes[key]
    return vertices, faces, path


def _numbers(el: Any, attr: str, n: int, default: tuple[float, ...] | None, where: str) -> np.ndarray:
    """``n`` floats of an XML attribute (``default`` when absent; `SceneError` when unreadable)."""
    text = None if el is None else el.get(attr)
    if text is None:
        if default is None:
            raise SceneError(f"{where}: no {attr!r} attribute")
        return np.asarray(default, dtype=np.float64)
    try:
        values = np.array([float(x) for x in text.split()], dtype=np.float64)
    except ValueError:
        raise SceneError(f"{where}: {attr}={text!r} is not {n} numbers") from None
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise SceneError(f"{where}: {attr}={text!r} is not {n} finite numbers")
    return values


def _origin(el: Any, where: str) -> np.ndarray:
    """(4, 4) of an element's ``<origin xyz rpy>`` (identity when absent)."""
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    return pose(
        _numbers(o, "xyz", 3, (0.0, 0.0, 0.0), where),
        rpy_matrix(_numbers(o, "rpy", 3, (0.0, 0.0, 0.0), where)),
    )


def _chain_joint(el: Any) -> ChainJoint:
    """A ``<joint>`` of the chain (`SceneError` for a type an arm's chain cannot have)."""
    name, kind = str(el.get("name")), str(el.get("type"))
    where = f"joint {name!r}"
    if kind not in ("revolute", "continuous", "prismatic", "fixed"):
        raise SceneError(f"{where} on the arm's chain is of type {kind!r}")
    axis = _numbers(el.find("axis"), "xyz", 3, (1.0, 0.0, 0.0), where)
    if kind != "fixed" and np.linalg.norm(axis) < 1e-12:
        raise SceneError(f"{where} has a zero axis")
    lower, upper = -math.inf, math.inf
    limit = el.find("limit")
    if kind in ("revolute", "prismatic") and limit is not None:
        lower = float(_numbers(limit, "lower", 1, (0.0,), where)[0])
        upper = float(_numbers(limit, "upper", 1, (0.0,), where)[0])
    child = el.find("child")
    return ChainJoint(
        name,
        kind,
        "" if child is None else str(child.get("link")),
        _origin(el, where),
        axis / max(float(np.linalg.norm(axis)), 1e-300),
        lower,
        upper,
    )


def _flange_link(links: dict[str, Any], parent_joint: dict[str, Any]) -> str:
    """``tool0`` when the URDF has it, else the leaf with the most moving joints above it (docs/task-file.md)."""
    if "tool0" in links:
        return "tool0"
    parents = {link: str(j.find("parent").get("link")) for link, j in parent_joint.items()}

    def score(link: str) -> tuple[int, int]:
        moving = depth = 0
        seen = set()
        while link in parents and link not in seen:
            seen.add(link)
            moving += parent_joint[link].get("type") != "fixed"
            depth += 1
            link = parents[link]
        return moving, depth

    leaves = [name for name in links if name not in set(parents.values())]
    return max(sorted(leaves), key=score)


def _link_shapes(
    link: Any, base_dir: Path | None, package_dirs: tuple[Path, ...]
) -> tuple[list[LinkShape], list[Capsule]]:
    """A ``<link>``'s collision elements as fcl solids, and its primitives bounded by capsules."""
    import fcl

    name = str(link.get("name"))
    shapes, capsules = [], []
    for col in link.findall("collision"):
        where = f"link {name!r} collision"
        T = _origin(col, where)
        geometry = col.find("geometry")
        g: Any = None if geometry is None else next(iter(geometry), None)
        tag = "" if g is None else str(g.tag)
        if tag == "mesh":
            filename = g.get("filename")
            if not filename:
                raise SceneError(f"{where}: a <mesh> without a filename")
            vertices, faces, path = _read_mesh(name, str(filename), base_dir, package_dirs)
            scale = _numbers(g, "scale", 3, (1.0, 1.0, 1.0), where)
            for body_vertices, body_faces in closed_bodies(vertices * scale, faces):
                solid = mesh_solid(name, body_vertices, body_faces)
                shapes.append(LinkShape(name, "mesh", T, solid, str(path)))
            continue
        if tag in ("cylinder", "capsule"):
            r = float(_numbers(g, "radius", 1, None, where)[0])
            length = float(_numbers(g, "length", 1, None, where)[0])
            fcl_geometry = fcl.Cylinder(r, length) if tag == "cylinder" else fcl.Capsule(r, length)
            a, b = np.array([0.0, 0.0, -0.5 * length]), np.array([0.0, 0.0, 0.5 * length])
        elif tag == "sphere":
            r = float(_numbers(g, "radius", 1, None, where)[0])
            a, b = np.zeros(3), np.zeros(3)
            fcl_geometry = fcl.Sphere(r)
        elif tag == "box":
            size = _numbers(g, "size", 3, None, where)
            fcl_geometry = fcl.Box(*size)
            k = int(np.argmax(size))
            r = 0.5 * float(np.hypot(*np.delete(size, k)))  # reaches the corners of the cross-section
            a, b = np.zeros(3), np.zeros(3)
            a[k], b[k] = -0.5 * size[k], 0.5 * size[k]
        else:
            raise SceneError(
                f"link {name!r}: collision geometry {tag or 'missing'!r} is none of box, cylinder, "
                "sphere, capsule or mesh"
            )
        solid = Solid(name, fcl.CollisionObject(fcl_geometry, fcl.Transform()), None, None, np.zeros(3))
        shapes.append(LinkShape(name, tag, T, solid, ""))
        capsules.append(Capsule(name, T[:3, :3] @ a + T[:3, 3], T[:3, :3] @ b + T[:3, 3], r))
    return shapes, capsules


def arm_from_bytes(data: bytes, base_dir: Path | None = None, package_dirs: tuple[Path, ...] = ()) -> Arm:
    """The arm of URDF bytes, meshes resolved from ``base_dir`` (the URDF's folder) and ``package_dirs``.

    Read here with defusedxml (no entities), independently of the planner's loader.
    `SceneError` if it is not a readable URDF, declares entities, has no chain from its root to the
    flange, or a link's geometry cannot be found or read.
    """
    import defusedxml.ElementTree as DET
    from defusedxml import DefusedXmlException

    folders = tuple(Path(p) for p in package_dirs)
    key = (hashlib.sha256(data).hexdigest(), str(base_dir), tuple(str(p) for p in folders))
    if key in _arms:
        return _arms[key]
    if b"<!ENTITY" in data or b"<!DOCTYPE" in data:
        raise SceneError("the URDF declares a DTD or entities, which are not read")
    try:
        root = DET.fromstring(data)
    except DET.ParseError as error:
        raise SceneError(f"the URDF is not well-formed XML ({error})") from None
    except DefusedXmlException as error:
        raise SceneError(f"the URDF declares what is not read ({error})") from None
    if root.tag != "robot":
        raise SceneError(f"the URDF's top element is <{root.tag}>, not <robot>")
    links = {str(el.get("name")): el for el in root.findall("link")}
    parent_joint: dict[str, Any] = {}
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if (
            parent is None
            or child is None
            or parent.get("link") not in links
            or child.get("link") not in links
        ):
            raise SceneError(f"joint {j.get('name')!r} does not join two links of the URDF")
        parent_joint[str(child.get("link"))] = j
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise SceneError(
            f"the URDF has {len(roots)} root links ({', '.join(sorted(roots)) or 'none'}), not one"
        )
    flange = _flange_link(links, parent_joint)
    chain: list[Any] = []
    link = flange
    while link in parent_joint:
        if len(chain) > len(parent_joint):
            raise SceneError(f"the URDF's joints form a cycle above link {flange!r}")
        chain.append(parent_joint[link])
        link = str(parent_joint[link].find("parent").get("link"))
    joints = tuple(_chain_joint(j) for j in reversed(chain))
    moving = [j for j in joints if j.kind != "fixed"]
    lower = np.array([j.lower for j in moving], dtype=np.float64)
    upper = np.array([j.upper for j in moving], dtype=np.float64)
    shapes: list[LinkShape] = []
    capsules: list[Capsule] = []
    for name in (roots[0], *(j.child for j in joints)):
        link_shapes, link_capsules = _link_shapes(links[name], base_dir, folders)
        shapes += link_shapes
        capsules += link_capsules
    arm = Arm(roots[0], joints, flange, lower, upper, tuple(shapes), tuple(capsules))
    if len(_arms) >= _CACHE_LIMIT:
        _arms.clear()
    _arms[key] = arm
    return arm


def load_arm(task: dict[str, Any], package_dirs: tuple[Path, ...] = ()) -> Arm:
    """The arm of a plan's ``task.robot_file``; meshes found beside it, in ``task.package_path`` (a list of
    folders, when the plan has one) and in ``package_dirs``."""
    path = Path(str(task.get("robot_file", "")))
    if not path.is_file():
        raise SceneError(f"robot_file {str(path)!r} is not a file")
    recorded = task.get("package_path") or []
    folders = (
        *(Path(str(p)) for p in ([recorded] if isinstance(recorded, str) else recorded)),
        *package_dirs,
    )
    return arm_from_bytes(path.read_bytes(), path.resolve().parent, tuple(folders))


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
