"""ObjectGeometry: load and validate a part's mesh, its centre of mass, convex hull and planar facets.

Everything here is static model data (numpy, trimesh, shapely), computed once per part. Units are
metres after ``scale``; every point and normal is in the object frame (the mesh's own frame).

Intake works in the file's own units, with every tolerance relative to the part's size (its
bounding-box diagonal), and scales to metres last: a part exported in mm and the same part in m are
cleaned alike, and a fine CAD export's sliver triangles are kept (they are thin, not degenerate).
Defects whose fix is unambiguous are repaired, all in one warning line, lengths and areas in mm
(``<file>: repaired: 12 duplicate vertices merged (closer than 5e-05 mm), 3 holes filled (area 0.2
mm²)``): near-duplicate vertices merged, triangles with two corners at one vertex and repeated
triangles dropped, holes up to ``MAX_HOLE_REL`` of the size filled, inconsistent winding and inward
normals fixed. A larger hole, a non-manifold edge or a flat shell is refused with the reason; so is any
defect with ``strict_mesh=True`` (``--strict-mesh``). A file of several separate bodies (shells not
nested in each other; a shell inside another is a cavity of it) is refused naming them, or, with
``body="largest"``, reduced to the largest body by volume with a warning naming the others.
"""

from __future__ import annotations

import functools
import hashlib
import io
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import trimesh
from shapely.geometry import MultiPolygon, Polygon

from regrasp_jax.errors import RegraspInputError

SUPPORTED_FORMATS = ("stl", "obj", "ply", "off")

#: Adjacent triangles whose normals differ from the growing facet's normal by less than this are merged.
DEFAULT_ANGLE_TOL_DEG = 1.0
#: Facets smaller than this (m²) are left out: no pad can press on them and no placement can rest on
#: them (a 1 mm stability margin needs about π mm²), and a finely tessellated curved surface would
#: otherwise give one facet per triangle.
DEFAULT_MIN_FACET_AREA = 1e-6

#: Triangle limit. The planner works on a part's planar facets, which a few thousand triangles
#: describe; facet extraction is linear but runs in Python (about 4 s per 10⁵ triangles), so a
#: 10⁶-triangle scan would take minutes and is refused up front, naming this limit.
MAX_MESH_FACES = 250_000

#: Size limits (largest extent, m) outside which the unit is probably wrong; the warning then names the
#: unit of ``UNIT_SCALES`` that brings the part nearest ``_TYPICAL_SIZE``.
MAX_PLAUSIBLE_SIZE = 2.0
MIN_PLAUSIBLE_SIZE = 5e-3

#: Metres per file unit, by the task file's ``object_units`` names (an inch is 25.4 mm exactly).
UNIT_SCALES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}
#: What a file of several separate bodies gives: "one" refuses it, "largest" keeps the largest body.
BODY_CHOICES = ("one", "largest")

#: Vertices closer than this fraction of the part's bounding-box diagonal are one vertex (70 nm on a
#: 40 mm cube). It is far below any length the planner resolves (the contact tolerance is 0.5 mm) and
#: above the float32 round-off (6e-8, relative) of an STL exporter that writes a shared corner twice
#: with different round-off, for a part drawn within a few of its sizes of the origin.
MERGE_TOL_REL = 1e-6
#: Holes whose boundary spans at most this fraction of the diagonal are filled (3.5 mm on a 40 mm cube):
#: a few triangles an exporter dropped, whose flat fill moves the volume, the centre of mass and the
#: facets by far less than the stability and contact tolerances. A wider opening is likely a missing
#: face, whose shape only the designer knows: it is refused.
MAX_HOLE_REL = 0.05

# A part far from its file's origin has coarser float32 coordinates: vertices within this many float32
# ulps of the largest coordinate are merged too, whatever MERGE_TOL_REL gives.
_MERGE_ULPS = 4
# The size (m) the unit suggestion aims for: the geometric middle of the plausible range, 0.1 m.
_TYPICAL_SIZE = math.sqrt(MIN_PLAUSIBLE_SIZE * MAX_PLAUSIBLE_SIZE)
# Bodies named in the multi-body message; the rest are counted.
_BODIES_NAMED = 4
# Boundary vertices up to which a hole's diameter is computed exactly (8 M pairs, a few tens of ms).
_DIAMETER_EXACT = 4096
# Point-triangle pairs per chunk of the winding-number test (about 100 MB of float64 temporaries).
_WINDING_CHUNK = 1 << 20

# A volume below this fraction of the bounding box's volume counts as zero (a flat or degenerate
# solid); it is far below any real part's fill ratio and far above round-off.
_ZERO_VOLUME_FRACTION = 1e-9
# Triangles whose projected 2D area is below this fraction of the facet's area are slivers that only
# make shapely's union fragile; dropping them changes no polygon measurably.
_SLIVER_FRACTION = 1e-12


@dataclass(frozen=True)
class Facet:
    """A planar polygon of a mesh, in the object frame.

    ``polygon`` is in (e1, e2) coordinates about ``origin`` (m), holes kept; ``e1 × e2 = normal``.
    """

    normal: np.ndarray  # (3,) outward unit normal
    offset: float  # plane: normal · x = offset (m)
    face_indices: np.ndarray  # (k,) indices of the mesh triangles merged into this facet
    area: float  # m²
    origin: np.ndarray  # (3,) a point on the plane (the facet's area centroid, projected)
    e1: np.ndarray  # (3,) in-plane unit axis
    e2: np.ndarray  # (3,) in-plane unit axis, e1 × e2 = normal
    polygon: Polygon | MultiPolygon

    def to_3d(self, xy: np.ndarray) -> np.ndarray:
        """Plane coordinates (n, 2) (m) to object-frame points (n, 3)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self.origin[None, :] + xy[:, :1] * self.e1[None, :] + xy[:, 1:2] * self.e2[None, :]

    def to_2d(self, xyz: np.ndarray) -> np.ndarray:
        """Object-frame points (n, 3) to plane coordinates (n, 2) (orthogonal projection onto the plane)."""
        d = np.asarray(xyz, dtype=np.float64).reshape(-1, 3) - self.origin[None, :]
        return np.stack([d @ self.e1, d @ self.e2], axis=1)

    def signed_distance(self, xyz: np.ndarray) -> np.ndarray:
        """Signed distance (n,) (m) of object-frame points (n, 3) from the plane, positive outside."""
        return np.asarray(xyz, dtype=np.float64).reshape(-1, 3) @ self.normal - self.offset


@dataclass(frozen=True)
class ObjectGeometry:
    """A validated rigid part: mesh (m, object frame), mass properties, hull and planar facets."""

    source: str  # absolute path, or "builtin:<name>", or a caller's label
    scale: float  # multiplies the file's coordinates
    mesh: trimesh.Trimesh  # scaled, watertight, outward normals
    center_of_mass: np.ndarray  # (3,) m, uniform density
    volume: float  # m³
    extents: np.ndarray  # (3,) m, axis-aligned bounding box size
    facets: tuple[Facet, ...]  # planar facets of the mesh (area ≥ min_facet_area), largest first
    hull: trimesh.Trimesh
    hull_facets: tuple[Facet, ...]
    sha256: str  # of the source bytes (builtin or in-memory mesh: of `mesh_stl_bytes` of it, unscaled)
    repairs: tuple[str, ...] = ()  # what intake repaired, as in its warning (empty for a clean mesh)

    @functools.cached_property
    def facet_of_face(self) -> np.ndarray:
        """Index into ``facets`` of each mesh triangle (n_face,), −1 for triangles of dropped tiny facets."""
        out = np.full(len(self.mesh.faces), -1, dtype=np.int64)
        for k, facet in enumerate(self.facets):
            out[facet.face_indices] = k
        out.flags.writeable = False
        return out

    def sharp_edges(self, angle_tol_deg: float = DEFAULT_ANGLE_TOL_DEG) -> np.ndarray:
        """Mesh edges whose dihedral angle exceeds the tolerance: (n_edge, 2, 3) endpoints (m)."""
        return _sharp_edges(self.mesh, angle_tol_deg)

    def convex_edges(self, angle_tol_deg: float = DEFAULT_ANGLE_TOL_DEG) -> np.ndarray:
        """Sharp edges that are convex (a finger can press on them): (n_edge, 2, 3) endpoints (m)."""
        return _sharp_edges(self.mesh, angle_tol_deg, convex_only=True)

    def surface_samples(self, n: int, seed: int = 0) -> np.ndarray:
        """Deterministic surface points (n, 3) (m): vertices, points along sharp edges, then face samples.

        When ``n`` is smaller than the vertex count, an evenly strided subset of vertices is returned.
        Of what remains after the vertices, half goes to sharp edges (at least one point on each when
        there are enough, the rest spread by length) and the rest to area-weighted random points on the
        faces (``seed`` fixes them).
        """
        if n <= 0:
            return np.zeros((0, 3))
        vertices = np.asarray(self.mesh.vertices, dtype=np.float64)
        if n <= len(vertices):
            idx = np.linspace(0, len(vertices) - 1, n).round().astype(int)
            return vertices[idx]
        rng = np.random.default_rng(seed)
        remaining = n - len(vertices)
        edges = self.sharp_edges()
        edge_points = np.zeros((0, 3))
        if len(edges) and remaining > 1:
            budget = remaining // 2
            lengths = np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1)
            # interior points only: endpoints are vertices, already sampled
            # every sharp edge gets a point when the budget allows, the rest goes by length
            base = 1 if budget >= len(edges) else 0
            spare = budget - base * len(edges)
            counts = base + np.floor(spare * lengths / lengths.sum()).astype(int)
            short = budget - int(counts.sum())
            if short > 0:
                counts[np.argsort(-lengths, kind="stable")[:short]] += 1
            edge_ids = np.repeat(np.arange(len(edges)), counts)
            k = np.concatenate([np.arange(c) for c in counts]) if counts.sum() else np.zeros(0)
            t = ((k + 1.0) / (counts[edge_ids] + 1.0))[:, None]
            edge_points = edges[edge_ids, 0] * (1.0 - t) + edges[edge_ids, 1] * t
        n_face = remaining - len(edge_points)
        areas = np.asarray(self.mesh.area_faces, dtype=np.float64)
        face_ids = rng.choice(len(areas), size=n_face, p=areas / areas.sum())
        r = rng.random((n_face, 2))
        flip = r.sum(axis=1) > 1.0
        r[flip] = 1.0 - r[flip]
        tri = np.asarray(self.mesh.triangles, dtype=np.float64)[face_ids]
        face_points = tri[:, 0] + r[:, :1] * (tri[:, 1] - tri[:, 0]) + r[:, 1:] * (tri[:, 2] - tri[:, 0])
        return np.concatenate([vertices, edge_points, face_points], axis=0)


def mesh_stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary STL of a mesh, byte-for-byte deterministic (write these bytes to keep the sha256)."""
    buffer = io.BytesIO()
    mesh.export(buffer, file_type="stl")
    return buffer.getvalue()


def load_object(
    source: str | Path | trimesh.Trimesh,
    scale: float = 1.0,
    *,
    base_dir: Path | None = None,
    angle_tol_deg: float = DEFAULT_ANGLE_TOL_DEG,
    min_facet_area: float = DEFAULT_MIN_FACET_AREA,
    strict_mesh: bool = False,
    body: str = "one",
) -> ObjectGeometry:
    """Load a part: ``builtin:<name>``, a mesh file (stl, obj, ply, off; relative to ``base_dir``) or a mesh.

    ``scale`` multiplies the file's coordinates (0.001 for a mesh in mm; ``UNIT_SCALES`` by unit name).
    The mesh is checked and cleaned in the file's own units, with tolerances relative to its size:
    small defects are repaired with one warning (see the module docstring), or refused with
    ``strict_mesh=True``. ``body="largest"`` keeps the largest of several separate bodies (with a
    warning naming the others); ``"one"`` (default) refuses a file of several bodies. Bad input raises
    ``RegraspInputError`` naming the file, the problem and the fix.
    """
    if isinstance(source, trimesh.Trimesh):
        return object_from_mesh(
            source,
            scale=scale,
            angle_tol_deg=angle_tol_deg,
            min_facet_area=min_facet_area,
            strict_mesh=strict_mesh,
            body=body,
        )
    text = str(source)
    if text.startswith("builtin:"):
        from regrasp_jax.geometry.parts import builtin_part

        mesh = builtin_part(text.removeprefix("builtin:"))
        return _build(
            mesh,
            source=text,
            scale=scale,
            sha256=hashlib.sha256(mesh_stl_bytes(mesh)).hexdigest(),
            angle_tol_deg=angle_tol_deg,
            min_facet_area=min_facet_area,
            strict_mesh=strict_mesh,
            body=body,
        )
    path = Path(text).expanduser()
    if not path.is_absolute():
        path = (Path(base_dir) if base_dir is not None else Path.cwd()) / path
    path = path.resolve()
    if not path.is_file():
        raise RegraspInputError(
            "mesh file not found" if not path.exists() else "mesh path is not a file",
            file=path,
            fix="check the path (relative paths are taken from the task file's folder)",
        )
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in SUPPORTED_FORMATS:
        raise RegraspInputError(
            f"unknown mesh format {path.suffix or '(no extension)'!r}",
            file=path,
            fix=f"export the part as one of: {', '.join(SUPPORTED_FORMATS)}",
        )
    data = path.read_bytes()
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=suffix, force="mesh", process=False)
    except Exception as error:
        raise RegraspInputError(
            f"could not read the file as a {suffix} mesh ({type(error).__name__}: {error})",
            file=path,
            fix=f"re-export it as a valid {suffix} (or stl) triangle mesh",
        ) from error
    return _build(
        loaded,
        source=str(path),
        scale=scale,
        sha256=hashlib.sha256(data).hexdigest(),
        angle_tol_deg=angle_tol_deg,
        min_facet_area=min_facet_area,
        strict_mesh=strict_mesh,
        body=body,
    )


def object_from_mesh(
    mesh: trimesh.Trimesh,
    *,
    source: str = "<mesh>",
    scale: float = 1.0,
    angle_tol_deg: float = DEFAULT_ANGLE_TOL_DEG,
    min_facet_area: float = DEFAULT_MIN_FACET_AREA,
    strict_mesh: bool = False,
    body: str = "one",
) -> ObjectGeometry:
    """ObjectGeometry of an in-memory mesh (coordinates times ``scale`` in m); the input is not modified.

    ``strict_mesh`` and ``body`` as in `load_object`.
    """
    return _build(
        mesh,
        source=source,
        scale=scale,
        sha256=hashlib.sha256(mesh_stl_bytes(mesh)).hexdigest() if _looks_like_mesh(mesh) else "",
        angle_tol_deg=angle_tol_deg,
        min_facet_area=min_facet_area,
        strict_mesh=strict_mesh,
        body=body,
    )


def _looks_like_mesh(mesh: object) -> bool:
    return (
        isinstance(mesh, trimesh.Trimesh)
        and len(mesh.faces) > 0
        and bool(np.isfinite(np.asarray(mesh.vertices)).all())
    )


def _build(
    loaded: object,
    *,
    source: str,
    scale: float,
    sha256: str,
    angle_tol_deg: float,
    min_facet_area: float,
    strict_mesh: bool,
    body: str,
) -> ObjectGeometry:
    if body not in BODY_CHOICES:
        raise RegraspInputError(
            f"body: {body!r} is not one of {', '.join(BODY_CHOICES)}",
            file=source,
            fix="body: one (refuse a file of several bodies) or body: largest (keep the largest)",
        )
    intake = _Intake(source=source, scale=scale, strict=bool(strict_mesh))
    mesh = intake.run(loaded, body)
    if intake.repairs:
        warnings.warn(f"{source}: repaired: {', '.join(intake.repairs)}", stacklevel=3)
    if intake.dropped_bodies:
        warnings.warn(f"{source}: {intake.dropped_bodies}", stacklevel=3)
    extents = np.asarray(mesh.extents, dtype=np.float64)
    size_warning = _implausible_size(source, float(extents.max()), float(scale))
    if size_warning:
        warnings.warn(size_warning, stacklevel=3)
    hull = mesh.convex_hull
    return ObjectGeometry(
        source=source,
        scale=float(scale),
        mesh=mesh,
        center_of_mass=np.asarray(mesh.center_mass, dtype=np.float64).copy(),
        volume=float(mesh.volume),
        extents=extents,
        facets=planar_facets(mesh, angle_tol_deg=angle_tol_deg, min_area=min_facet_area),
        hull=hull,
        hull_facets=planar_facets(hull, angle_tol_deg=angle_tol_deg, min_area=min_facet_area),
        sha256=sha256,
        repairs=tuple(intake.repairs),
    )


def _implausible_size(source: str, size: float, scale: float) -> str | None:
    """The warning for a part whose size (largest extent, m) suggests a wrong unit, naming the likely one."""
    if MIN_PLAUSIBLE_SIZE <= size <= MAX_PLAUSIBLE_SIZE:
        return None
    if size > MAX_PLAUSIBLE_SIZE:
        what = f"{size:.4g} m across (over {MAX_PLAUSIBLE_SIZE:g} m)"
    else:
        what = f"{size:.4g} m across (under {MIN_PLAUSIBLE_SIZE * 1e3:g} mm)"
    in_file = size / scale
    likely = [
        unit
        for unit, factor in UNIT_SCALES.items()
        if MIN_PLAUSIBLE_SIZE <= in_file * factor <= MAX_PLAUSIBLE_SIZE
        and not math.isclose(factor, scale, rel_tol=1e-9)
    ]
    if not likely:
        return f"{source}: the part is {what} — is the unit wrong (object_units, object_scale)?"
    unit = min(likely, key=lambda u: abs(math.log(in_file * UNIT_SCALES[u] / _TYPICAL_SIZE)))
    return (
        f"{source}: the part is {what} — is it in {unit}? "
        f"set object_units: {unit} (or object_scale: {UNIT_SCALES[unit]:g})"
    )


class _Intake:
    """Checks and cleans a loaded mesh in the file's own units; collects what it repaired.

    Every tolerance is relative to ``size``, the bounding-box diagonal in file units, so that a part
    exported in mm and the same part in m are cleaned alike; coordinates are scaled to metres last.
    Areas and lengths in messages are in mm (file units times ``scale``, times 1000).
    """

    def __init__(self, *, source: str, scale: float, strict: bool):
        self.source = source
        self.scale = scale
        self.strict = strict
        self.repairs: list[str] = []  # what was repaired, each a phrase of the one warning line
        self.dropped_bodies = ""  # the warning naming the bodies left out (body="largest")
        self.size = 0.0  # bounding-box diagonal, file units
        self.inside = np.zeros((1, 1), dtype=bool)  # inside[i, j]: shell i lies inside shell j
        self.to_mm = 1e3 * scale if isinstance(scale, int | float) and math.isfinite(scale) else 1e3

    def error(self, problem: str, fix: str) -> RegraspInputError:
        return RegraspInputError(problem, file=self.source, fix=fix)

    def mm(self, length: float) -> str:
        return f"{length * self.to_mm:.3g} mm"

    def run(self, loaded: object, body: str) -> trimesh.Trimesh:
        vertices, faces = _referenced(*self._arrays(loaded))
        self.size = float(np.linalg.norm(np.ptp(vertices, axis=0)))
        vertices, faces = self._merged(vertices, faces)
        vertices, faces = _referenced(vertices, self._without_degenerate(faces))
        if len(vertices) < 4 or len(faces) < 4:
            raise self.error(
                f"too few vertices/triangles for a solid ({len(vertices)} vertices, "
                f"{len(faces)} non-degenerate triangles)",
                "export the part's solid body",
            )
        self._check_manifold(faces)
        self._refuse_if_strict()
        faces = self._holes_filled(vertices, faces)
        self._refuse_if_strict()
        faces, labels, volumes = self._oriented(vertices, faces)
        self._refuse_if_strict()
        keep = self._one_body(vertices, faces, labels, volumes, body)
        if keep is not None:
            vertices, faces = _referenced(vertices, faces[keep])
        return trimesh.Trimesh(vertices=vertices * float(self.scale), faces=faces, process=False)

    def _refuse_if_strict(self) -> None:
        if self.strict and self.repairs:
            raise self.error(
                f"strict mesh intake refuses a mesh with defects: {', '.join(self.repairs)}",
                "repair the mesh in CAD and re-export it, or let regrasp repair it "
                "(no --strict-mesh, strict_mesh: false)",
            )

    def _arrays(self, loaded: object) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(loaded, trimesh.Scene):
            geometries = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
            loaded = trimesh.util.concatenate(geometries) if geometries else None
        if not isinstance(loaded, trimesh.Trimesh):
            raise self.error(
                f"not a triangle mesh (got {type(loaded).__name__})",
                "export the part as a closed triangle mesh (stl, obj, ply or off)",
            )
        if len(loaded.faces) == 0 or len(loaded.vertices) == 0:
            raise self.error(
                "the mesh is empty (no triangles)", "export the part's solid body, not an empty file"
            )
        vertices = np.asarray(loaded.vertices, dtype=np.float64)
        faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
        if not np.isfinite(vertices).all():
            bad = int((~np.isfinite(vertices).all(axis=1)).sum())
            raise self.error(
                f"{bad} vertices have NaN or infinite coordinates", "repair or re-export the mesh"
            )
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise self.error("some triangles name vertices that do not exist", "repair or re-export the mesh")
        if len(faces) > MAX_MESH_FACES:
            raise self.error(
                f"the mesh has {len(faces)} triangles, over the limit of {MAX_MESH_FACES}",
                "simplify it (its planar faces need only a few thousand triangles), "
                "e.g. mesh.simplify_quadric_decimation(face_count=20000), and re-export",
            )
        scale = self.scale
        if isinstance(scale, bool) or not (
            isinstance(scale, int | float) and math.isfinite(scale) and scale > 0
        ):
            raise self.error(f"object_scale must be a positive number, got {scale!r}", "e.g. 0.001 for mm")
        return vertices, faces

    def _merged(self, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coincident vertices made one: exact copies silently, near copies (within tolerance) reported."""
        order = np.lexsort(vertices.T[::-1])  # rows sorted by x, y, z: far faster than np.unique(axis=0)
        ordered = vertices[order]
        first = np.ones(len(ordered), dtype=bool)
        first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
        inverse = np.empty(len(order), dtype=np.int64)
        inverse[order] = np.cumsum(first) - 1
        unique, faces = ordered[first], inverse[faces]
        magnitude = float(np.abs(unique).max()) if len(unique) else 0.0
        tol = max(MERGE_TOL_REL * self.size, _MERGE_ULPS * float(np.finfo(np.float32).eps) * magnitude)
        if tol <= 0.0 or len(unique) < 2:
            return unique, faces
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        pairs = cKDTree(unique).query_pairs(tol, output_type="ndarray")
        if len(pairs) == 0:
            return unique, faces
        n = len(unique)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        n_groups, labels = connected_components(graph, directed=False)
        first = np.full(n_groups, n, dtype=np.int64)
        np.minimum.at(first, labels, np.arange(n))  # each group keeps its first vertex's coordinates
        self.repairs.append(f"{n - n_groups} duplicate vertices merged (closer than {self.mm(tol)})")
        return unique[first], labels[faces]

    def _without_degenerate(self, faces: np.ndarray) -> np.ndarray:
        """Triangles with two corners at one vertex and repeated triangles dropped (neither opens the mesh)."""
        collapsed = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
        if collapsed.any():
            self.repairs.append(f"{int(collapsed.sum())} degenerate triangles dropped")
            faces = faces[~collapsed]
        corners = np.sort(faces, axis=1)
        n = int(faces.max()) + 1 if len(faces) else 1  # ≤ 3 · MAX_MESH_FACES: n³ fits in int64
        _, first = np.unique((corners[:, 0] * n + corners[:, 1]) * n + corners[:, 2], return_index=True)
        if len(first) < len(faces):
            self.repairs.append(f"{len(faces) - len(first)} duplicate triangles dropped")
            faces = faces[np.sort(first)]
        return faces

    def _check_manifold(self, faces: np.ndarray) -> None:
        counts = _edge_counts(faces)[1]
        n_multi = int((counts > 2).sum())
        if n_multi:
            raise self.error(
                f"the mesh is non-manifold: {n_multi} edge(s) shared by more than two triangles",
                "split touching bodies apart or merge them into one solid in CAD, and re-export",
            )

    def _holes_filled(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Holes up to ``MAX_HOLE_REL`` of the size filled (``trimesh.repair.fill_holes``); larger refused."""
        rows, counts = _edge_counts(faces)
        boundary = rows[counts == 1]
        if len(boundary) == 0:
            return faces
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = len(vertices)
        graph = coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n, n))
        _, labels = connected_components(graph, directed=False)
        hole_of_edge = labels[boundary[:, 0]]
        holes = np.unique(hole_of_edge)
        spans = np.array([_diameter(vertices[np.unique(boundary[hole_of_edge == h])]) for h in holes])
        limit = MAX_HOLE_REL * self.size
        widest = float(spans.max())
        if widest > limit:
            raise self.error(
                f"the mesh is open, not watertight: a hole {self.mm(widest)} across "
                f"({len(boundary)} boundary edges in {len(holes)} hole(s)), over the repair limit of "
                f"{self.mm(limit)} ({MAX_HOLE_REL:.0%} of the part's {self.mm(self.size)} diagonal)",
                "close the opening in CAD and re-export (only small holes are filled automatically, "
                "e.g. with trimesh.repair.fill_holes)",
            )
        if self.strict:
            self.repairs.append(f"{len(holes)} holes (the largest {self.mm(widest)} across)")
            return faces
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
        n_before = len(faces)
        closed = trimesh.repair.fill_holes(mesh, use_fan=True)
        filled = np.asarray(mesh.faces, dtype=np.int64)
        if not closed or not mesh.is_watertight:
            raise self.error(
                f"the mesh is open, not watertight: {len(holes)} hole(s) (the largest "
                f"{self.mm(widest)} across) that could not be filled",
                "close the holes in CAD and re-export",
            )
        area = float(trimesh.triangles.area(vertices[filled[n_before:]]).sum()) * self.to_mm**2
        self.repairs.append(f"{len(holes)} holes filled (area {area:.3g} mm²)")
        return filled

    def _oriented(self, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Consistent winding, every shell's normals outward (a cavity's inward); shell labels and volumes."""
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
        if not mesh.is_winding_consistent:
            trimesh.repair.fix_winding(mesh)
        wound = np.array(mesh.faces, dtype=np.int64)  # a copy: mesh.faces may share ``faces``
        labels = np.asarray(
            trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(wound)),
            dtype=np.int64,
        )
        n_shell = int(labels.max()) + 1
        tri = vertices[wound] - vertices.mean(axis=0)
        signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        volumes = np.bincount(labels, weights=signed, minlength=n_shell)
        lo = np.full((n_shell, 3), np.inf)
        hi = np.full((n_shell, 3), -np.inf)
        np.minimum.at(lo, labels, tri.min(axis=1))
        np.maximum.at(hi, labels, tri.max(axis=1))
        flat = np.abs(volumes) <= _ZERO_VOLUME_FRACTION * np.maximum(np.prod(hi - lo, axis=1), 1e-300)
        if flat.any():
            k = int(np.flatnonzero(flat)[0])
            which = "the mesh encloses" if n_shell == 1 else f"one of its {n_shell} shells encloses"
            raise self.error(
                f"{which} no volume ({volumes[k] * self.scale**3:.3g} m³)",
                "export the solid body, not a flat or degenerate surface",
            )
        self.inside = self._nesting(tri, labels, lo, hi, n_shell)
        expected = np.where(self.inside.sum(axis=1) % 2 == 0, 1.0, -1.0)  # a cavity's normals point in
        wrong = np.sign(volumes) != expected
        wound[wrong[labels]] = wound[wrong[labels]][:, ::-1]
        volumes = np.where(wrong, -volumes, volumes)
        # against the file's own winding: per shell, the minority of changed triangles was re-wound,
        # and a shell whose majority changed was inside out
        same = np.zeros(len(faces), dtype=bool)
        for shift in range(3):
            same |= np.all(np.roll(faces, shift, axis=1) == wound, axis=1)
        changed = np.bincount(labels, weights=~same, minlength=n_shell)
        total = np.bincount(labels, minlength=n_shell)
        rewound = int(np.minimum(changed, total - changed).sum())
        if rewound:
            self.repairs.append(f"{rewound} triangles re-wound (inconsistent winding)")
        inverted = changed > total / 2.0
        if inverted.any() and n_shell == 1:
            was = -float(volumes.sum()) * self.scale**3
            self.repairs.append(f"the normals point inward (volume {was:.3g} m³): flipped")
        elif inverted.any():
            self.repairs.append(f"{int(inverted.sum())} of {n_shell} shells were inside out: flipped")
        return wound, labels, volumes

    def _nesting(
        self, tri: np.ndarray, labels: np.ndarray, lo: np.ndarray, hi: np.ndarray, n_shell: int
    ) -> np.ndarray:
        """``inside[i, j]``: shell i lies inside shell j (a point of it has winding number ±1 about j)."""
        inside = np.zeros((n_shell, n_shell), dtype=bool)
        if n_shell == 1:
            return inside
        area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        order = np.lexsort((area, labels))  # by shell, then area: each shell's largest triangle last
        last = np.searchsorted(labels[order], np.arange(n_shell), side="right") - 1
        points = tri[order[last]].mean(axis=1)  # a point on each shell, the centroid of its largest triangle
        box_in = np.all(lo[:, None, :] >= lo[None, :, :], axis=2) & np.all(
            hi[:, None, :] <= hi[None, :, :], axis=2
        )
        np.fill_diagonal(box_in, False)
        for j in range(n_shell):
            candidates = np.flatnonzero(box_in[:, j])
            if len(candidates):
                inside[candidates, j] = np.abs(_winding_numbers(points[candidates], tri[labels == j])) > 0.5
        return inside

    def _one_body(
        self, vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, volumes: np.ndarray, body: str
    ) -> np.ndarray | None:
        """The faces to keep (a mask) when the file holds several bodies and ``body`` is largest; else None."""
        depth = self.inside.sum(axis=1)
        n_shell = len(volumes)
        owner = np.arange(n_shell)
        for i in np.flatnonzero(depth % 2 == 1):  # a cavity belongs to the innermost shell around it
            around = np.flatnonzero(self.inside[i])
            owner[i] = around[np.argmax(depth[around])]
        bodies = np.unique(owner)
        if len(bodies) == 1:
            return None
        body_volume = np.array([volumes[owner == b].sum() for b in bodies]) * self.to_mm**3
        extents = []
        for b in bodies:
            pts = vertices[faces[labels == b].reshape(-1)]
            extents.append("×".join(f"{e * self.to_mm:.3g}" for e in np.ptp(pts, axis=0)) + " mm")
        order = sorted(range(len(bodies)), key=lambda k: (-body_volume[k], extents[k]))
        described = [f"{body_volume[k]:.5g} mm³ ({extents[k]})" for k in order]
        shown = ", ".join(described[:_BODIES_NAMED]) + (
            f" and {len(described) - _BODIES_NAMED} more" if len(described) > _BODIES_NAMED else ""
        )
        if body != "largest":
            raise self.error(
                f"the file holds {len(bodies)} separate bodies, largest first: {shown}; "
                "the planner takes one rigid part",
                "export one body, join them into one solid in CAD, or keep the largest with "
                "--body largest (body: largest in the task file)",
            )
        kept = bodies[order[0]]
        others = ", ".join(described[1 : 1 + _BODIES_NAMED]) + (
            f" and {len(described) - 1 - _BODIES_NAMED} more" if len(described) > 1 + _BODIES_NAMED else ""
        )
        self.dropped_bodies = (
            f"the file holds {len(bodies)} separate bodies: kept the largest, {described[0]}; "
            f"left out {len(bodies) - 1}: {others}"
        )
        return owner[labels] == kept


def _edge_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's undirected edges (e, 2), lower index first, and how many triangles share each (e,)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    n = int(edges.max()) + 1 if len(edges) else 1
    keys, counts = np.unique(edges[:, 0] * n + edges[:, 1], return_counts=True)  # 1D: far faster than rows
    return np.stack([keys // n, keys % n], axis=1), counts


def _diameter(points: np.ndarray) -> float:
    """The largest distance between two of the points (a hole's size "across").

    Exact up to ``_DIAMETER_EXACT`` points; beyond, the bounding-box diagonal, an upper bound (such a
    hole is far over any repair limit anyway).
    """
    if len(points) > _DIAMETER_EXACT:
        return float(np.linalg.norm(np.ptp(points, axis=0)))
    from scipy.spatial.distance import pdist

    return float(pdist(points).max()) if len(points) > 1 else 0.0


def _referenced(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices the triangles use, in their order, and the triangles re-indexed to them."""
    used, inverse = np.unique(faces, return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3)


def _winding_numbers(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalised winding numbers (p,) of points (p, 3) about a closed triangle surface (f, 3, 3).

    The sum of the triangles' signed solid angles over 4π (Van Oosterom & Strackee's formula): ±1
    inside, 0 outside. Chunked so that no temporary exceeds a few million entries.
    """
    out = np.zeros(len(points))
    step = max(1, _WINDING_CHUNK // max(len(triangles), 1))
    for start in range(0, len(points), step):
        p = points[start : start + step, None, None, :]
        d = triangles[None, :, :, :] - p  # (c, f, 3, 3)
        a, b, c = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("...i,...i->...", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("...i,...i->...", a, b) * lc
            + np.einsum("...i,...i->...", b, c) * la
            + np.einsum("...i,...i->...", c, a) * lb
        )
        out[start : start + step] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4.0 * math.pi)
    return out


def _sharp_edges(mesh: trimesh.Trimesh, angle_tol_deg: float, convex_only: bool = False) -> np.ndarray:
    angles = np.asarray(mesh.face_adjacency_angles)
    keep = angles > math.radians(angle_tol_deg)
    if convex_only:
        keep &= np.asarray(mesh.face_adjacency_convex)
    edges = np.asarray(mesh.face_adjacency_edges)[keep]
    order = np.lexsort((edges[:, 1], edges[:, 0])) if len(edges) else np.zeros(0, dtype=int)
    return np.asarray(mesh.vertices, dtype=np.float64)[edges[order]]


def _plane_axes(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """In-plane unit axes (m, 3) each, e1 × e2 = normal; e1 from the world axis least along the normal.

    Computed for all facets at once: per-facet numpy calls dominated the cost of large meshes.
    """
    axes = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    e1 = axes - np.sum(axes * normals, axis=1, keepdims=True) * normals
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(normals, e1)


def _grow_regions(mesh: trimesh.Trimesh, cos_tol: float) -> np.ndarray:
    """Label faces (F,) by region growing over edge adjacency, largest seeds first.

    A neighbour joins when its normal is within the tolerance of the region's current area-weighted
    normal, not of the face it touches, so a fillet's gentle steps cannot chain into one facet.
    """
    n_face = len(mesh.faces)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    adjacency = np.asarray(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
    pairs = np.concatenate([adjacency, adjacency[:, ::-1]], axis=0)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    starts = np.searchsorted(pairs[:, 0], np.arange(n_face + 1)).tolist()
    neighbours = pairs[:, 1].tolist()
    nx, ny, nz = (normals[:, k].tolist() for k in range(3))
    area = areas.tolist()
    labels = [-1] * n_face
    n_label = 0
    for seed in np.argsort(-areas, kind="stable").tolist():
        if labels[seed] >= 0:
            continue
        labels[seed] = n_label
        sx, sy, sz = area[seed] * nx[seed], area[seed] * ny[seed], area[seed] * nz[seed]
        stack = [seed]
        while stack:
            f = stack.pop()
            for k in range(starts[f], starts[f + 1]):
                g = neighbours[k]
                if labels[g] >= 0:
                    continue
                norm = math.sqrt(sx * sx + sy * sy + sz * sz)
                if norm <= 0.0 or (nx[g] * sx + ny[g] * sy + nz[g] * sz) >= cos_tol * norm:
                    labels[g] = n_label
                    a = area[g]
                    sx, sy, sz = sx + a * nx[g], sy + a * ny[g], sz + a * nz[g]
                    stack.append(g)
        n_label += 1
    return np.asarray(labels, dtype=np.int64)


def planar_facets(
    mesh: trimesh.Trimesh,
    *,
    angle_tol_deg: float = DEFAULT_ANGLE_TOL_DEG,
    min_area: float = DEFAULT_MIN_FACET_AREA,
) -> tuple[Facet, ...]:
    """Planar facets of a mesh: adjacent triangles merged within ``angle_tol_deg``, holes kept.

    Facets of area below ``min_area`` (m²) are left out. Order: area descending, then normal.
    Cost is linear in the face count (plus shapely's union per facet).
    """
    labels = _grow_regions(mesh, math.cos(math.radians(angle_tol_deg)))
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    triangles = np.asarray(mesh.triangles, dtype=np.float64)
    centroids = triangles.mean(axis=1)
    n_label = int(labels.max()) + 1 if len(labels) else 0
    facet_area = np.bincount(labels, weights=areas, minlength=n_label)
    sums = np.stack(
        [np.bincount(labels, weights=areas * normals[:, k], minlength=n_label) for k in range(3)], axis=1
    )
    weighted_centroid = np.stack(
        [np.bincount(labels, weights=areas * centroids[:, k], minlength=n_label) for k in range(3)], axis=1
    )
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_label + 1))
    norms = np.linalg.norm(sums, axis=1)
    kept = np.flatnonzero((facet_area >= min_area) & (facet_area > 0.0) & (norms > 0.0))
    facet_normals = sums[kept] / norms[kept, None]
    centroids_kept = weighted_centroid[kept] / facet_area[kept, None]
    offsets = np.sum(centroids_kept * facet_normals, axis=1)
    e1s, e2s = _plane_axes(facet_normals)
    facets: list[Facet] = []
    for k, label in enumerate(kept.tolist()):
        area = float(facet_area[label])
        face_indices = np.sort(order[bounds[label] : bounds[label + 1]])
        polygon = _facet_polygon(triangles[face_indices] - centroids_kept[k], e1s[k], e2s[k], area)
        facets.append(
            Facet(
                normal=facet_normals[k],
                offset=float(offsets[k]),
                face_indices=face_indices,
                area=area,
                origin=centroids_kept[k],
                e1=e1s[k],
                e2=e2s[k],
                polygon=polygon,
            )
        )
    facets.sort(key=lambda f: (-round(f.area, 12), *np.round(f.normal, 9).tolist()))
    return tuple(facets)


def _facet_polygon(
    triangles_local: np.ndarray, e1: np.ndarray, e2: np.ndarray, area: float
) -> Polygon | MultiPolygon:
    """Union of a facet's triangles projected on (e1, e2): (k, 3, 3) offsets from the origin → polygon."""
    xy = np.stack([triangles_local @ e1, triangles_local @ e2], axis=-1)  # (k, 3, 2)
    a = xy[:, 1] - xy[:, 0]
    b = xy[:, 2] - xy[:, 0]
    signed = 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    xy = xy[np.abs(signed) > _SLIVER_FRACTION * area]
    if len(xy) == 1:
        return _orient(Polygon(xy[0]))
    pieces = shapely.polygons(xy)
    # coverage union is linear for triangles that share edges exactly (they do: same 3D vertices);
    # a facet that folds over itself in projection is not a clean coverage, so fall back then
    try:
        result = shapely.coverage_union_all(pieces)
        clean = result.is_valid and abs(result.area - float(np.abs(signed).sum())) <= 1e-6 * area
    except shapely.errors.GEOSException:
        clean = False
    if not clean:
        result = shapely.union_all(pieces)
    return _orient(_polygonal(result))


def _polygonal(geometry: object) -> Polygon | MultiPolygon:
    if isinstance(geometry, Polygon | MultiPolygon):
        return geometry
    parts = [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon) and g.area > 0]
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def _orient(polygon: Polygon | MultiPolygon) -> Polygon | MultiPolygon:
    """Counter-clockwise exteriors, clockwise holes (shapely's sign convention)."""
    if isinstance(polygon, Polygon):
        return shapely.geometry.polygon.orient(polygon, 1.0)
    return MultiPolygon([shapely.geometry.polygon.orient(p, 1.0) for p in polygon.geoms])
