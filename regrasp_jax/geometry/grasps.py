"""``GraspClasses``: the stable parallel-jaw grasps of a polyhedron (Tournassoud, Lozano-Pérez & Mazer 1987, "Grasp classes").

Three kinds, in this order: two parallel faces (``face-face``), a face and a parallel edge
(``face-edge``), a face and a vertex (``face-vertex``). Each class is a grasp plane with frame
``T_object_grasp`` = [u v w | C]: w points from the ``finger-`` feature to the ``finger+`` feature
(= the closing axis k of the hand), C is the grasp point, midway between the contact planes. One angle
ϑ (from u about w) then fixes the hand: ``T_object_flange(grasps, i, theta)``.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np
import shapely
import shapely.affinity
import shapely.ops
from jaxtyping import Array, Float, Int
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry

from regrasp_jax._typing import ArrayLike
from regrasp_jax.geometry.mesh import Facet, ObjectGeometry
from regrasp_jax.gripper import Gripper
from regrasp_jax.tolerances import AREA_ROUNDOFF, CONTACT_TOL, ROUNDOFF

KINDS = ("face-face", "face-edge", "face-vertex")
PAIR_ANGLE = math.radians(5.0)  # rad: opposite faces tilted by less may still both touch within CONTACT_TOL
PARALLEL_EDGE_TOL = math.radians(
    0.5
)  # rad: an edge this close to parallel to a face is parallel (CAD round-off)
SHARP_EDGE_ANGLE = math.radians(
    20.0
)  # rad: a smaller dihedral is tessellation of a smooth surface, not an edge
PATCH_FACING = math.cos(math.radians(45.0))  # a facet tilted more from the pad than this is not under it
EDGE_CONE_MARGIN = math.radians(1.0)  # rad: a closing axis this close to a face normal is a face contact
GRASP_POINT_INSET = 3e-3  # m: keep the closing axis this far inside the contact region's rim
N_THETA_SURVEY = 36  # ϑ samples used to choose grasp points and to prune classes (10° steps; a multiple of 4)
CENTRE_TOL = 1e-4  # m: points this close to the deepest depth of a region count as its centre
N_SURFACE_SAMPLES = 3000  # object surface points for the finger clearance test
# m: a surface point is left out of the finger test only when a bound keeps it this far outside the
# finger box (far above float64 round-off on part-sized lengths, far below any contact tolerance).
_CULL_SLACK = 1e-9


@dataclass(frozen=True)
class GraspClasses:
    """The grasp classes of one object for one gripper (static model data, numpy, object frame)."""

    kinds: tuple[str, ...]  # (n_grasp,) one of KINDS
    features: tuple[tuple[tuple[str, int], tuple[str, int]], ...]  # ((kind, index) under finger+, finger-)
    T_object_grasp: np.ndarray  # (n_grasp, 4, 4) [u v w | C]
    widths: np.ndarray  # (n_grasp,) m, distance between the contact planes = jaw opening
    eccentricity: np.ndarray  # (n_grasp,) m, (C − centre of mass) · w
    contact_regions: tuple[BaseGeometry, ...]  # (n_grasp,) pad-side contact region, (u, v) about C, m
    force_regions: tuple[BaseGeometry, ...]  # (n_grasp,) where the closing axis may pass, (u, v) about C
    max_contact_area: np.ndarray  # (n_grasp,) m², best pad coverage over the surveyed ϑ
    theta_coverage: np.ndarray  # (n_grasp,) fraction of surveyed ϑ with enough pad area and free fingers
    T_hand_flange: np.ndarray  # (4, 4) inv(T_flange_hand) of the gripper the classes were built for
    pad_rectangle: tuple[tuple[float, float], tuple[float, float]]  # ((i_lo, i_hi), (j_lo, j_hi)) m
    min_contact_area: float
    diagnosis: str = ""  # why there are no (or few) classes, with the numbers
    rejected: dict[str, int] = field(default_factory=dict)  # candidate count dropped by each reason

    @property
    def n_grasp(self) -> int:
        """Number of classes."""
        return len(self.kinds)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The classes as plain arrays (regions as WKB bytes, the rest as JSON): `from_arrays` reads them."""
        n = self.n_grasp
        meta = {
            "kinds": list(self.kinds),
            "features": [[list(f) for f in pair] for pair in self.features],
            "pad_rectangle": [list(r) for r in self.pad_rectangle],
            "min_contact_area": self.min_contact_area,
            "diagnosis": self.diagnosis,
            "rejected": self.rejected,
        }
        out = {
            "meta": np.array(json.dumps(meta)),
            "T_object_grasp": self.T_object_grasp.reshape(n, 4, 4),
            "widths": self.widths,
            "eccentricity": self.eccentricity,
            "max_contact_area": self.max_contact_area,
            "theta_coverage": self.theta_coverage,
            "T_hand_flange": self.T_hand_flange,
        }
        for name, regions in (("contact", self.contact_regions), ("force", self.force_regions)):
            blobs = [shapely.to_wkb(g) for g in regions]
            out[f"{name}_wkb"] = np.frombuffer(b"".join(blobs), dtype=np.uint8).copy()
            out[f"{name}_lengths"] = np.array([len(b) for b in blobs], dtype=np.int64)
        return out

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> GraspClasses:
        """The classes `to_arrays` wrote (coordinates bit for bit)."""
        meta = json.loads(str(a["meta"]))
        pad = meta["pad_rectangle"]

        def regions(name: str) -> tuple[BaseGeometry, ...]:
            data = a[f"{name}_wkb"].tobytes()
            ends = np.cumsum(a[f"{name}_lengths"])
            return tuple(
                shapely.from_wkb(data[e - n : e]) for e, n in zip(ends, a[f"{name}_lengths"], strict=True)
            )

        return cls(
            kinds=tuple(meta["kinds"]),
            features=tuple(
                ((str(p[0][0]), int(p[0][1])), (str(p[1][0]), int(p[1][1]))) for p in meta["features"]
            ),
            T_object_grasp=np.asarray(a["T_object_grasp"], dtype=np.float64),
            widths=np.asarray(a["widths"], dtype=np.float64),
            eccentricity=np.asarray(a["eccentricity"], dtype=np.float64),
            contact_regions=regions("contact"),
            force_regions=regions("force"),
            max_contact_area=np.asarray(a["max_contact_area"], dtype=np.float64),
            theta_coverage=np.asarray(a["theta_coverage"], dtype=np.float64),
            T_hand_flange=np.asarray(a["T_hand_flange"], dtype=np.float64),
            pad_rectangle=(
                (float(pad[0][0]), float(pad[0][1])),
                (float(pad[1][0]), float(pad[1][1])),
            ),
            min_contact_area=float(meta["min_contact_area"]),
            diagnosis=str(meta["diagnosis"]),
            rejected={str(k): int(v) for k, v in meta["rejected"].items()},
        )

    @property
    def normals(self) -> np.ndarray:
        """(n_grasp, 3) w_i = n_i, the closing axis in the object frame."""
        return self.T_object_grasp[:, :3, 2]

    @property
    def grasp_points(self) -> np.ndarray:
        """(n_grasp, 3) C_i in the object frame (m)."""
        return self.T_object_grasp[:, :3, 3]

    def area_ok(self, i: int, theta: Float[ArrayLike, " n_theta"]) -> np.ndarray:
        """(n_theta,) bool: the pad covers at least the gripper's minimum area of class ``i``'s region."""
        return reaches_min_area(self.contact_area(i, theta), self.min_contact_area)

    def contact_area(self, i: int, theta: Float[ArrayLike, " n_theta"]) -> np.ndarray:
        """(n_theta,) m², the pad area on the contact region of class ``i`` at hand angles ``theta``."""
        rects = _pad_polygons(self.pad_rectangle, np.zeros(2), np.asarray(theta, dtype=np.float64))
        return np.asarray(shapely.area(shapely.intersection(rects, self.contact_regions[i])))


# --------------------------------------------------------------------------------------------------
# The JAX side: hand and flange poses for one (class, ϑ); batched by vmap in the feasibility map.


def T_object_hand(
    T_object_grasp: Float[ArrayLike, "4 4"], theta: Float[ArrayLike, ""] | float
) -> Float[Array, "4 4"]:
    """Hand frame [i, k×i, k | C] for one class frame and angle ϑ (rad)."""
    return hand_frame(jnp, jnp.asarray(T_object_grasp), theta)


def hand_frame(xp, T, theta):
    """Hand frame (4, 4) of class frame ``T`` at ϑ (rad), in ``xp`` (jnp for kernels, np for float64 code)."""
    c, s = xp.cos(theta), xp.sin(theta)
    u, v, w, C = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
    i = c * u + s * v
    j = c * v - s * u  # k × i with k = w, v = w × u
    top = xp.stack([i, j, w, C], axis=1)
    return xp.concatenate([top, xp.array([[0.0, 0.0, 0.0, 1.0]], dtype=top.dtype)], axis=0)


def T_object_flange(
    grasps: GraspClasses, i: Int[ArrayLike, ""] | int, theta: Float[ArrayLike, ""] | float
) -> Float[Array, "4 4"]:
    """``T_object_hand · inv(T_flange_hand)`` for class ``i`` (may be traced) at angle ϑ (rad)."""
    T_object_grasp = jnp.asarray(grasps.T_object_grasp)[i]
    return T_object_hand(T_object_grasp, theta) @ jnp.asarray(
        grasps.T_hand_flange, dtype=T_object_grasp.dtype
    )


# --------------------------------------------------------------------------------------------------
# Construction (numpy + shapely, once per object and gripper).


@dataclass(frozen=True)
class _Feature:
    kind: str  # "face" | "edge" | "vertex"
    index: int
    support: float  # w · x of the contact plane for the closing axis w used


@dataclass
class _Candidate:
    kind: str
    plus: _Feature
    minus: _Feature
    w: np.ndarray
    region: BaseGeometry  # force region in the (e1, e2) plane coordinates of the pad-side face
    area_region: BaseGeometry
    face: Facet  # the face the (u, v) coordinates are built from (the pad-side face)


def grasp_classes(
    geometry: ObjectGeometry,
    gripper: Gripper,
    *,
    n_surface_samples: int = N_SURFACE_SAMPLES,
) -> GraspClasses:
    """All grasp classes of ``geometry`` that ``gripper`` can hold, in the deterministic order of docs/outputs.md (kind, then features)."""
    facets = geometry.facets
    rejected: dict[str, int] = {"width": 0, "no-overlap": 0, "pad-area": 0, "fingers-blocked": 0}
    widths_seen: list[float] = []
    candidates: list[_Candidate] = []
    normals = np.array([f.normal for f in facets]).reshape(-1, 3)
    patches = _PatchFinder(geometry)

    def width_ok(width: float) -> bool:
        widths_seen.append(width)
        if gripper.min_opening <= width <= gripper.max_opening:
            return True
        rejected["width"] += 1
        return False

    # (i) face-face: opposite patches, finger+ outside A, finger- outside B, projections overlapping.
    # Seed a fixes the closing axis w = n_a; B's contact plane is normal to it (B may be tilted by up
    # to PAIR_ANGLE, e.g. the opposite strip of a tessellated shaft, and touches where within tolerance).
    accepted_ff: list[tuple[frozenset[int], frozenset[int]]] = []
    for a in range(len(facets)):
        cos_ab = normals @ normals[a]
        for b in np.argsort(cos_ab, kind="stable"):
            if cos_ab[b] > -math.cos(PAIR_ANGLE):
                break
            if any((a in pa and b in pb) or (a in pb and b in pa) for pa, pb in accepted_ff):
                continue
            n = normals[a]
            pa = patches.patch(a, n, facets[a])
            pb = patches.patch(int(b), -n, facets[a])
            if pa is None or pb is None:
                continue  # not a local extreme: something else touches the pad first
            width = pa.offset + pb.offset  # n·x on A minus n·x on B
            if width <= CONTACT_TOL:
                continue  # fingers would have to push outwards (inner walls facing each other)
            if not width_ok(width):
                continue
            overlap = pa.region.intersection(pb.region)
            if overlap.area <= ROUNDOFF * overlap.length:  # empty, or patches that only share a rim line
                rejected["no-overlap"] += 1
                continue
            accepted_ff.append((pa.members, pb.members))
            candidates.append(
                _Candidate(
                    "face-face",
                    _Feature("face", a, pa.offset),
                    _Feature("face", int(b), -pb.offset),
                    n,
                    overlap,
                    overlap,
                    facets[a],
                )
            )

    # (ii) face-edge and (iii) face-vertex: a sharp feature on the far side of the face's plane.
    edges = _feature_edges(geometry)
    vertices = np.asarray(geometry.mesh.vertices)
    mesh_edges = np.asarray(geometry.mesh.edges_unique)
    accepted_fe: list[tuple[frozenset[int], tuple[str, int]]] = []
    for a, fa in enumerate(facets):
        n = fa.normal
        pa = None
        for e, (p0, p1, m1, m2) in enumerate(edges):
            d = p1 - p0
            if abs(d @ n) > math.sin(PARALLEL_EDGE_TOL) * np.linalg.norm(d) or not _in_open_cone(-n, m1, m2):
                continue
            if any(a in members and feat == ("edge", e) for members, feat in accepted_fe):
                continue
            pa = pa or patches.patch(a, n, fa)
            if pa is None:
                break
            width = pa.offset - float(n @ (0.5 * (p0 + p1)))
            if width <= CONTACT_TOL or not width_ok(width):
                continue
            # the rim counts (an edge over the patch's boundary touches it), whatever the round-off
            region = LineString(fa.to_2d(np.stack([p0, p1]))).intersection(pa.region.buffer(ROUNDOFF))
            if region.length <= ROUNDOFF:
                rejected["no-overlap"] += 1
                continue
            accepted_fe.append((pa.members, ("edge", e)))
            feat_edge = _Feature("edge", e, pa.offset - width)
            candidates.append(
                _Candidate("face-edge", _Feature("face", a, pa.offset), feat_edge, n, region, pa.region, fa)
            )
        supports = vertices @ n
        # A strict extreme point along −n (every neighbour higher by more than the contact tolerance),
        # else an edge or a face touches the pad too and the grasp is of another kind.
        rise = supports[mesh_edges[:, 1]] - supports[mesh_edges[:, 0]]
        min_rise = np.full(len(vertices), np.inf)
        np.minimum.at(min_rise, mesh_edges[:, 0], rise)
        np.minimum.at(min_rise, mesh_edges[:, 1], -rise)
        for vtx in np.flatnonzero((supports < fa.offset - CONTACT_TOL) & (min_rise > CONTACT_TOL)):
            if any(a in members and feat == ("vertex", int(vtx)) for members, feat in accepted_fe):
                continue
            pa = pa or patches.patch(a, n, fa)
            if pa is None:
                break
            width = pa.offset - float(supports[vtx])
            if not width_ok(width):
                continue
            pt = Point(fa.to_2d(vertices[vtx][None])[0])
            if not (pa.region.contains(pt) and pa.region.boundary.distance(pt) > ROUNDOFF):  # not on the rim
                rejected["no-overlap"] += 1
                continue
            accepted_fe.append((pa.members, ("vertex", int(vtx))))
            feat_vertex = _Feature("vertex", int(vtx), pa.offset - width)
            candidates.append(
                _Candidate("face-vertex", _Feature("face", a, pa.offset), feat_vertex, n, pt, pa.region, fa)
            )

    # The flip of each class (the other finger on each feature) is a class too. Face-face pairs
    # already come in both orders; for the others the hand turns over: w → −w, pad on the far feature.
    candidates = candidates + [_flip(c) for c in candidates]
    candidates.sort(key=lambda c: (KINDS.index(c.kind), c.plus.kind != "face", c.plus.index, c.minus.index))

    samples = geometry.surface_samples(n_surface_samples)
    com = geometry.center_of_mass
    T_hand_flange = np.linalg.inv(gripper.T_flange_hand)
    pad = gripper.pad_rectangle()

    out: dict[str, list] = {
        k: [] for k in ("kinds", "features", "T", "w", "ecc", "area_r", "force_r", "amax", "cov")
    }
    for cand in candidates:
        frame = _class_frame(cand.w)
        # (u, v) coordinates of the pad-side face's 2D frame, so regions can be re-expressed about C.
        face = cand.face
        to_uv = np.array([[face.e1 @ frame[0], face.e2 @ frame[0]], [face.e1 @ frame[1], face.e2 @ frame[1]]])
        origin_uv = np.array([face.origin @ frame[0], face.origin @ frame[1]])
        force_uv = _affine(cand.region, to_uv, origin_uv)
        area_uv = _affine(cand.area_region, to_uv, origin_uv)
        plane_mid = 0.5 * (cand.plus.support + cand.minus.support)
        width = cand.plus.support - cand.minus.support
        com_uv = np.array([com @ frame[0], com @ frame[1]])
        thetas = _survey_angles(area_uv)

        grasp_frame = functools.partial(_grasp_frame, frame, plane_mid)
        free_at = functools.partial(_free_at, grasp_frame, T_hand_flange, gripper, width, samples, thetas)
        chosen = _grasp_points(force_uv, area_uv, pad, com_uv, thetas, gripper.min_contact_area, free_at)
        for c_uv, areas, free in chosen:
            reached = reaches_min_area(areas, gripper.min_contact_area)
            ok = free & reached
            if not reached.any():
                rejected["pad-area"] += 1
                continue
            if not np.any(ok):
                rejected["fingers-blocked"] += 1
                continue
            T_object_grasp = grasp_frame(c_uv)
            C = T_object_grasp[:3, 3]
            out["kinds"].append(cand.kind)
            out["features"].append(((cand.plus.kind, cand.plus.index), (cand.minus.kind, cand.minus.index)))
            out["T"].append(T_object_grasp)
            out["w"].append(width)
            out["ecc"].append(float((C - com) @ frame[2]))
            out["area_r"].append(shapely.affinity.translate(area_uv, -c_uv[0], -c_uv[1]))
            out["force_r"].append(shapely.affinity.translate(force_uv, -c_uv[0], -c_uv[1]))
            out["amax"].append(float(areas.max()))
            out["cov"].append(float(ok.mean()))

    diagnosis = ""
    if not out["kinds"]:
        if widths_seen and min(widths_seen) > gripper.max_opening:
            diagnosis = (
                f"no grasp class: smallest width {min(widths_seen):.3g} m > max opening "
                f"{gripper.max_opening:.3g} m"
            )
        else:
            reasons = ", ".join(f"{k}: {v}" for k, v in rejected.items() if v)
            diagnosis = f"no grasp class: every candidate was rejected ({reasons or 'no parallel features'})"
    return GraspClasses(
        kinds=tuple(out["kinds"]),
        features=tuple(out["features"]),
        T_object_grasp=np.array(out["T"]).reshape(-1, 4, 4),
        widths=np.array(out["w"], dtype=np.float64),
        eccentricity=np.array(out["ecc"], dtype=np.float64),
        contact_regions=tuple(out["area_r"]),
        force_regions=tuple(out["force_r"]),
        max_contact_area=np.array(out["amax"], dtype=np.float64),
        theta_coverage=np.array(out["cov"], dtype=np.float64),
        T_hand_flange=T_hand_flange,
        pad_rectangle=pad,
        min_contact_area=gripper.min_contact_area,
        diagnosis=diagnosis,
        rejected=rejected,
    )


@dataclass(frozen=True)
class _Patch:
    members: frozenset[int]  # facet indices touched by the pad
    offset: float  # n · x of the pad plane (the feature's extreme point along n)
    region: BaseGeometry  # where the pad touches, in the reference facet's 2D coordinates


class _PatchFinder:
    """Where a flat pad pressed along −n onto a facet touches the part (within CONTACT_TOL).

    For a flat CAD face that is the face itself; for a tessellated curved surface it is the strip of
    facets within the tolerance of the tangent plane, so a shaft gives a few wide contacts instead of
    hundreds of slivers.
    """

    def __init__(self, geometry: ObjectGeometry):
        mesh = geometry.mesh
        self.facets = geometry.facets
        self.vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self.faces = np.asarray(mesh.faces)
        facet_of_face = np.full(len(self.faces), -1)
        for k, f in enumerate(self.facets):
            facet_of_face[f.face_indices] = k
        pairs = facet_of_face[np.asarray(mesh.face_adjacency)]
        pairs = pairs[(pairs[:, 0] != pairs[:, 1]) & np.all(pairs >= 0, axis=1)]
        self.adjacent: list[set[int]] = [set() for _ in self.facets]
        for ka, kb in pairs:
            self.adjacent[ka].add(int(kb))
            self.adjacent[kb].add(int(ka))
        self.cache: dict[tuple, _Patch | None] = {}

    def patch(self, seed: int, n: np.ndarray, frame: Facet) -> _Patch | None:
        """The pad's contact with facet ``seed`` and its neighbours; None when a neighbour sticks out."""
        key = (seed, *np.round(n, 12), id(frame))
        if key not in self.cache:
            self.cache[key] = self._grow(seed, n, frame)
        return self.cache[key]

    def _grow(self, seed: int, n: np.ndarray, frame: Facet) -> _Patch | None:
        tri = self.vertices[self.faces[self.facets[seed].face_indices]]  # (k, 3, 3)
        offset = float(np.max(tri @ n))
        members, frontier, triangles = {seed}, [seed], []
        while frontier:
            k = frontier.pop()
            tri = self.vertices[self.faces[self.facets[k].face_indices]]
            height = tri @ n - offset  # (k, 3) ≤ 0 below the pad plane
            if np.max(height) > CONTACT_TOL:
                return None  # this neighbour reaches past the pad plane: the seed is not an extreme
            within = np.all(height >= -CONTACT_TOL, axis=1)
            triangles.append(tri[within])
            if not np.any(within) and k != seed:
                continue
            for nb in sorted(self.adjacent[k] - members):
                if self.facets[nb].normal @ n >= PATCH_FACING:
                    members.add(nb)
                    frontier.append(nb)
        touched = np.concatenate(triangles)
        if len(touched) == 0:
            return None
        xy = frame.to_2d(touched.reshape(-1, 3)).reshape(-1, 3, 2)
        polys = shapely.polygons(np.concatenate([xy, xy[:, :1]], axis=1))
        region = shapely.union_all(polys[shapely.area(polys) > 0]).buffer(0)
        return _Patch(frozenset(members), offset, region)


def _grasp_frame(frame: np.ndarray, plane_mid: float, c_uv: np.ndarray) -> np.ndarray:
    """(4, 4) T_object_grasp for class axes ``frame`` (rows u, v, w) and a grasp point (u, v)."""
    T = np.eye(4)
    T[:3, :3] = frame.T
    T[:3, 3] = c_uv[0] * frame[0] + c_uv[1] * frame[1] + plane_mid * frame[2]
    return T


def _free_at(grasp_frame, T_hand_flange, gripper, width, samples, thetas, c_uv: np.ndarray) -> np.ndarray:
    return _fingers_free(grasp_frame(c_uv), T_hand_flange, gripper, width, samples, thetas)


def _class_frame(w: np.ndarray) -> np.ndarray:
    """(3, 3) rows u, v, w: u = object x projected on the grasp plane (y when |x·w| > 0.9)."""
    ref = np.array([1.0, 0.0, 0.0]) if abs(w[0]) <= 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - (ref @ w) * w
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(w, u), w])


def _flip(c: _Candidate) -> _Candidate:
    """The same contacts with the fingers swapped: closing axis −w, the face now under ``finger-``."""
    minus_face = _Feature(c.plus.kind, c.plus.index, -c.plus.support)
    plus_feat = _Feature(c.minus.kind, c.minus.index, -c.minus.support)
    return _Candidate(c.kind, plus_feat, minus_face, -c.w, c.region, c.area_region, c.face)


def _affine(geom: BaseGeometry, A: np.ndarray, b: np.ndarray) -> BaseGeometry:
    """x ↦ A x + b applied to a shapely geometry (2D)."""
    return shapely.affinity.affine_transform(geom, [A[0, 0], A[0, 1], A[1, 0], A[1, 1], b[0], b[1]])


def _in_open_cone(d: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> bool:
    """Is ``d`` strictly between the two face normals of a convex edge (not along either)?"""
    if d @ m1 > math.cos(EDGE_CONE_MARGIN) or d @ m2 > math.cos(EDGE_CONE_MARGIN):
        return False
    # d = a m1 + b m2 with a, b > 0 (d is normal to the edge, as are m1 and m2)
    G = np.array([[m1 @ m1, m1 @ m2], [m1 @ m2, m2 @ m2]])
    rhs = np.array([d @ m1, d @ m2])
    if abs(np.linalg.det(G)) < 1e-12:
        return False
    a, b = np.linalg.solve(G, rhs)
    residual = d - a * m1 - b * m2
    return bool(a > 0 and b > 0 and np.linalg.norm(residual) < 1e-6)


def _feature_edges(geometry: ObjectGeometry) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Sharp convex edges between two facets, collinear mesh edges merged: (p0, p1, n_left, n_right)."""
    mesh = geometry.mesh
    facet_of_face = np.full(len(mesh.faces), -1)
    for k, f in enumerate(geometry.facets):
        facet_of_face[f.face_indices] = k
    pairs = mesh.face_adjacency
    fa, fb = facet_of_face[pairs[:, 0]], facet_of_face[pairs[:, 1]]
    keep = (
        (fa != fb)
        & (fa >= 0)
        & (fb >= 0)
        & mesh.face_adjacency_convex
        & (mesh.face_adjacency_angles >= SHARP_EDGE_ANGLE)
    )
    groups: dict[tuple[int, int], list[np.ndarray]] = {}
    for (ka, kb), edge in zip(
        np.stack([fa[keep], fb[keep]], axis=1), mesh.face_adjacency_edges[keep], strict=True
    ):
        key = (int(min(ka, kb)), int(max(ka, kb)))
        groups.setdefault(key, []).append(mesh.vertices[edge])
    out = []
    for (ka, kb), segs in sorted(groups.items()):
        m1, m2 = geometry.facets[ka].normal, geometry.facets[kb].normal
        direction = np.cross(m1, m2)
        if np.linalg.norm(direction) < 1e-9:
            continue
        direction /= np.linalg.norm(direction)
        # Collinear runs of mesh edges become one segment; separate runs stay separate edges.
        pts = np.concatenate(segs)
        base = pts[0]
        off = pts - base
        perp = off - np.outer(off @ direction, direction)
        for line_pts, line_segs in _split_lines(segs, base, direction, perp):
            t = np.concatenate([(s - base) @ direction for s in line_segs])
            intervals = sorted((min(a, b), max(a, b)) for a, b in t.reshape(-1, 2))
            lo, hi = intervals[0]
            for a, b in intervals[1:]:
                if a <= hi + 1e-9:
                    hi = max(hi, b)
                else:
                    out.append((line_pts + lo * direction, line_pts + hi * direction, m1, m2))
                    lo, hi = a, b
            out.append((line_pts + lo * direction, line_pts + hi * direction, m1, m2))
    return out


def _split_lines(segs, base, direction, perp):
    """Group segments by the parallel line they lie on (two facets can meet along several lines)."""
    lines: list[tuple[np.ndarray, list[np.ndarray]]] = []
    for s in segs:
        p = s[0] - base
        p_perp = p - (p @ direction) * direction
        for anchor, members in lines:
            if np.linalg.norm(p_perp - (anchor - base)) < 1e-7:
                members.append(s)
                break
        else:
            lines.append((base + p_perp, [s]))
    return lines


def _pad_polygons(
    pad: tuple[tuple[float, float], tuple[float, float]], c_uv: np.ndarray, thetas: np.ndarray
) -> np.ndarray:
    """Shapely polygons (n_theta,) of the pad rectangle in (u, v) for a grasp point and angles."""
    (i0, i1), (j0, j1) = pad
    corners = np.array([[i0, j0], [i1, j0], [i1, j1], [i0, j1], [i0, j0]])
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    # i = (c, s), j = (−s, c) in (u, v)
    u = c_uv[0] + corners[None, :, 0] * c - corners[None, :, 1] * s
    v = c_uv[1] + corners[None, :, 0] * s + corners[None, :, 1] * c
    return shapely.polygons(np.stack([u, v], axis=-1))


def reaches_min_area(areas: Float[ArrayLike, "*batch"], min_area: float) -> np.ndarray:
    """areas (m²) ≥ min_area up to ``AREA_ROUNDOFF``: the one pad-area test of classes, maps and plans."""
    return np.asarray(areas) >= min_area - AREA_ROUNDOFF


def _grasp_points(
    force_uv: BaseGeometry,
    area_uv: BaseGeometry,
    pad: tuple[tuple[float, float], tuple[float, float]],
    com_uv: np.ndarray,
    thetas: np.ndarray,
    min_area: float,
    free_at: Callable[[np.ndarray], np.ndarray],
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Grasp points in the force region: widest ϑ range with enough pad area and free fingers.

    Ties go toward the centre of mass's projection (less torque in the jaws). An elongated region
    (longer than two pad lengths) gets one point per pad length along it. Returns, per point,
    (c_uv (2,), pad areas (n_theta,), fingers free (n_theta,)).
    """
    pad_len = max(pad[0][1] - pad[0][0], pad[1][1] - pad[1][0])
    points = []
    for part in _split_elongated(_inset(force_uv), pad_len):
        best, best_key = None, None
        for c in _candidate_points(part, com_uv):
            areas = np.asarray(shapely.area(shapely.intersection(_pad_polygons(pad, c, thetas), area_uv)))
            reached = reaches_min_area(areas, min_area)
            free = free_at(c) if np.any(reached) else np.zeros(len(thetas), dtype=bool)
            # the distance in whole ROUNDOFFs: a tie by symmetry stays a tie in every frame
            key = (
                int(np.sum(reached & free)),
                -round(float(np.linalg.norm(c - com_uv)) / ROUNDOFF),
            )
            if best_key is None or key > best_key:
                best, best_key = (c, areas, free), key
        if best is not None:
            points.append(best)
    return points


def _inset(region: BaseGeometry) -> BaseGeometry:
    """The region shrunk by GRASP_POINT_INSET (less where it is thinner), so C never sits on its rim."""
    if region.area <= 0.0:
        return region
    thickness = 2.0 * region.area / max(region.length, 1e-12)  # ~ the narrowest width of a strip
    inner = region.buffer(-min(GRASP_POINT_INSET, 0.25 * thickness))
    return inner if not inner.is_empty else region


def _split_elongated(region: BaseGeometry, pad_len: float) -> list[BaseGeometry]:
    """Cut a long region across its principal axis into pieces about one pad length long."""
    if region.is_empty:
        return []
    coords = _geometry_points(region)
    if len(coords) < 2:
        return [region]
    centre, axes = _region_axes(region)
    axis = axes[:, 0]
    t = (coords - centre) @ axis
    length = float(t.max() - t.min())
    n = int(length // pad_len)
    if n < 2:
        return [region]
    n = min(n, 4)
    normal = np.array([-axis[1], axis[0]])
    big = 10.0 * (length + 1.0)
    pieces = []
    for k in range(n):
        lo = t.min() + k * length / n
        hi = t.min() + (k + 1) * length / n
        box = Polygon(
            [
                centre + lo * axis - big * normal,
                centre + hi * axis - big * normal,
                centre + hi * axis + big * normal,
                centre + lo * axis + big * normal,
            ]
        )
        piece = region.intersection(box)
        if not piece.is_empty:
            pieces.append(piece)
    return pieces


def _geometry_points(geom: BaseGeometry) -> np.ndarray:
    if isinstance(geom, Point):
        return np.array([[geom.x, geom.y]])
    return np.asarray(shapely.get_coordinates(geom))


def _region_axes(region: BaseGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The region's own 2D frame: origin (2,) and axes (2, 2) (columns) of its minimum-area rectangle.

    The first axis runs along the rectangle's longer side. Built from the region alone, the frame moves
    with the part: it does not depend on u (the object's x axis). Where the rectangle is a square or
    the region a point, the frame is fixed only up to a quarter turn, or is the identity; the grid of
    ``_candidate_points`` and the ϑ survey (N_THETA_SURVEY a multiple of 4) are the same in each choice.
    """
    envelope = shapely.oriented_envelope(region)
    if not isinstance(envelope, Polygon):
        coords = _geometry_points(envelope) if not envelope.is_empty else np.zeros((1, 2))
        if len(coords) >= 2 and np.linalg.norm(coords[-1] - coords[0]) > ROUNDOFF:  # a segment
            d = (coords[-1] - coords[0]) / np.linalg.norm(coords[-1] - coords[0])
            return 0.5 * (coords[0] + coords[-1]), np.array([[d[0], -d[1]], [d[1], d[0]]])
        return coords.mean(axis=0), np.eye(2)
    c = np.asarray(envelope.exterior.coords)[:4]
    side_a, side_b = c[1] - c[0], c[2] - c[1]
    d = side_a if np.linalg.norm(side_a) >= np.linalg.norm(side_b) else side_b
    d = d / np.linalg.norm(d)
    return c.mean(axis=0), np.array([[d[0], -d[1]], [d[1], d[0]]])


def _survey_angles(area_uv: BaseGeometry) -> np.ndarray:
    """(N_THETA_SURVEY,) ϑ samples in 10° steps, one of them along the contact region's own long axis.

    The phase comes from the region, not from u, so the same hand poses relative to the part are
    surveyed in every mesh frame (a class usable over a narrow ϑ window is found in all or in none).
    """
    step = 2.0 * np.pi / N_THETA_SURVEY
    phase = 0.0
    if not area_uv.is_empty:
        d = _region_axes(area_uv)[1][:, 0]
        phase = math.atan2(d[1], d[0]) % step
        if step - phase < 1e-12:  # round-off below a grid angle
            phase = 0.0
    return phase + step * np.arange(N_THETA_SURVEY)


def _centre(region: BaseGeometry) -> np.ndarray:
    """(2,) the region's centre: its centroid when inside, else the deepest point nearest the centroid.

    "Deepest" is within CENTRE_TOL of the largest inscribed circle's radius. A rectangle's deepest
    points form a segment, so the pole of inaccessibility alone is no single point; nearest the centroid
    makes it one, the same in every frame.
    """
    centroid = region.centroid
    if region.contains(centroid) and region.boundary.distance(centroid) > ROUNDOFF:  # not on the rim
        return np.array([centroid.x, centroid.y])
    poly = region if isinstance(region, Polygon) else max(region.geoms, key=lambda g: g.area)
    radius = shapely.maximum_inscribed_circle(poly, CENTRE_TOL).length
    core = poly.buffer(-(radius - CENTRE_TOL))
    if core.is_empty:
        label = shapely.ops.polylabel(poly, CENTRE_TOL)
        return np.array([label.x, label.y])
    nearest = shapely.ops.nearest_points(core, centroid)[0]
    return np.array([nearest.x, nearest.y])


def _candidate_points(region: BaseGeometry, com_uv: np.ndarray) -> list[np.ndarray]:
    """A few points inside ``region``: the COM's projection (or its nearest point), the centre, a grid.

    The centre and the 3 × 3 grid are taken in the region's own frame (``_region_axes``), so the
    points move with the part whatever the mesh frame.
    """
    if isinstance(region, Point):
        return [np.array([region.x, region.y])]
    nearest = shapely.ops.nearest_points(region, Point(com_uv))[0]
    cands = [np.array([nearest.x, nearest.y])]
    if region.area > 0:
        cands.append(_centre(region))
        origin, axes = _region_axes(region)
        # local = axesᵀ (p − origin), p = axes local + origin
        local = _affine(region, axes.T, -axes.T @ origin)
        x0, y0, x1, y1 = local.bounds
        for fx in (0.25, 0.5, 0.75):
            for fy in (0.25, 0.5, 0.75):
                q = np.array([x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)])
                if shapely.dwithin(local, Point(q), ROUNDOFF):  # on the rim counts, whatever the round-off
                    cands.append(origin + axes @ q)
    else:
        # zero area: a line, several, or only points (a MultiPoint, a collection): interpolate along
        # the longest line when there is one, else take the points themselves
        parts = list(getattr(region, "geoms", [region]))
        lines = [g for g in parts if isinstance(g, LineString) and g.length > 0]
        if lines:
            line = max(lines, key=lambda g: g.length)
            for f in (0.0, 0.25, 0.5, 0.75, 1.0):
                p = line.interpolate(f, normalized=True)
                cands.append(np.array([p.x, p.y]))
        else:
            cands.extend(np.asarray(_geometry_points(region), dtype=np.float64)[:5])
    return cands


def _fingers_free(
    T_object_grasp: np.ndarray,
    T_hand_flange: np.ndarray,
    gripper: Gripper,
    width: float,
    samples: np.ndarray,
    thetas: np.ndarray,
) -> np.ndarray:
    """(n_theta,) bool: neither finger, opened to ``width``, sinks into the object beyond CONTACT_TOL."""
    q = (samples - T_object_grasp[:3, 3]) @ T_object_grasp[:3, :3]  # (n_point, 3) in the grasp frame
    radius = np.hypot(q[:, 0], q[:, 1])  # distance from w, which turning by ϑ keeps
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    free = np.ones(len(thetas), dtype=bool)
    for b in gripper.boxes_at_opening(width):
        if b.name not in ("finger+", "finger-"):
            continue
        T_hand_box = T_hand_flange @ b.T_flange_box
        R, t = T_hand_box[:3, :3], T_hand_box[:3, 3]
        shrunk = b.half_extents - CONTACT_TOL
        if np.any(shrunk <= 0):
            continue  # nothing is strictly inside a box thinner than the contact tolerance
        # Turning by ϑ about w moves a point's (u, v) part on a circle of its radius, so its
        # coordinate along box axis k stays within radius·|(R[0, k], R[1, k])| of the part that does
        # not turn: a point that this bound keeps out of the box at every ϑ is never inside (most of
        # the part, far from the fingers). CULL_SLACK covers the round-off of the bound itself.
        fixed = (q[:, 2:3] - t[2]) * R[2] - (t[0] * R[0] + t[1] * R[1])  # (n_point, 3)
        swing = radius[:, None] * np.hypot(R[0], R[1])
        near = np.all(np.abs(fixed) - swing < shrunk + _CULL_SLACK, axis=1)
        p = q[near]
        # The hand frame is the grasp frame turned by ϑ about w: rotate the points by −ϑ instead.
        hand = (
            c * p[:, 0] + s * p[:, 1],
            -s * p[:, 0] + c * p[:, 1],
            np.broadcast_to(p[:, 2], (len(thetas), len(p))),
        )
        inside = np.ones((len(thetas), len(p)), dtype=bool)
        for axis in range(3):
            local = (
                (hand[0] - t[0]) * R[0, axis] + (hand[1] - t[1]) * R[1, axis] + (hand[2] - t[2]) * R[2, axis]
            )
            inside &= np.abs(local) < shrunk[axis]
        free &= ~np.any(inside, axis=1)
    return free
