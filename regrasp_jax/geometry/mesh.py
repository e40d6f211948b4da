"""ObjectGeometry: load and validate a part's mesh, its centre of mass, convex hull and planar facets.

Everything here is static model data (numpy, trimesh, shapely), computed once per part. Units are
metres after ``scale``; every point and normal is in the object frame (the mesh's own frame).

Inverted meshes (watertight, consistently wound, negative enclosed volume) are fixed, not refused:
the winding is flipped and a warning says so, because CAD exporters produce them often and the fix is
unambiguous. Open meshes are refused: closing holes is a modelling decision the user must make.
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

#: Size limits (largest extent, m) outside which the unit is probably wrong.
MAX_PLAUSIBLE_SIZE = 2.0
MIN_PLAUSIBLE_SIZE = 5e-3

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
) -> ObjectGeometry:
    """Load a part: ``builtin:<name>``, a mesh file (stl, obj, ply, off; relative to ``base_dir``) or a mesh.

    ``scale`` multiplies the file's coordinates (0.001 for a mesh in mm). Bad input raises
    ``RegraspInputError`` naming the file, the problem and the fix.
    """
    if isinstance(source, trimesh.Trimesh):
        return object_from_mesh(
            source, scale=scale, angle_tol_deg=angle_tol_deg, min_facet_area=min_facet_area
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
    )


def object_from_mesh(
    mesh: trimesh.Trimesh,
    *,
    source: str = "<mesh>",
    scale: float = 1.0,
    angle_tol_deg: float = DEFAULT_ANGLE_TOL_DEG,
    min_facet_area: float = DEFAULT_MIN_FACET_AREA,
) -> ObjectGeometry:
    """ObjectGeometry of an in-memory mesh (coordinates times ``scale`` in m); the input is not modified."""
    return _build(
        mesh,
        source=source,
        scale=scale,
        sha256=hashlib.sha256(mesh_stl_bytes(mesh)).hexdigest() if _looks_like_mesh(mesh) else "",
        angle_tol_deg=angle_tol_deg,
        min_facet_area=min_facet_area,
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
) -> ObjectGeometry:
    mesh = _validated_mesh(loaded, source=source, scale=scale)
    extents = np.asarray(mesh.extents, dtype=np.float64)
    size = float(extents.max())
    if size > MAX_PLAUSIBLE_SIZE:
        warnings.warn(
            f"{source}: the part is {size:.4g} m across (over {MAX_PLAUSIBLE_SIZE:g} m) — "
            f"is the mesh in mm? did you mean object_scale: 0.001?",
            stacklevel=3,
        )
    elif size < MIN_PLAUSIBLE_SIZE:
        warnings.warn(
            f"{source}: the part is {size:.4g} m across (under {MIN_PLAUSIBLE_SIZE * 1e3:g} mm) — "
            f"is the unit wrong (object_scale)?",
            stacklevel=3,
        )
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
    )


def _validated_mesh(loaded: object, *, source: str, scale: float) -> trimesh.Trimesh:
    """Check a loaded object and return a processed, scaled copy with outward normals."""
    if isinstance(loaded, trimesh.Scene):
        geometries = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geometries) if geometries else None
    if not isinstance(loaded, trimesh.Trimesh):
        raise RegraspInputError(
            f"not a triangle mesh (got {type(loaded).__name__})",
            file=source,
            fix="export the part as a closed triangle mesh (stl, obj, ply or off)",
        )
    if len(loaded.faces) == 0 or len(loaded.vertices) == 0:
        raise RegraspInputError(
            "the mesh is empty (no triangles)",
            file=source,
            fix="export the part's solid body, not an empty file",
        )
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices).all(axis=1)).sum())
        raise RegraspInputError(
            f"{bad} vertices have NaN or infinite coordinates",
            file=source,
            fix="repair or re-export the mesh",
        )
    if len(loaded.faces) > MAX_MESH_FACES:
        raise RegraspInputError(
            f"the mesh has {len(loaded.faces)} triangles, over the limit of {MAX_MESH_FACES}",
            file=source,
            fix="simplify it (its planar faces need only a few thousand triangles), "
            "e.g. mesh.simplify_quadric_decimation(face_count=20000), and re-export",
        )
    if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise RegraspInputError(
            f"object_scale must be a positive number, got {scale!r}", file=source, fix="e.g. 0.001 for mm"
        )
    mesh = trimesh.Trimesh(
        vertices=vertices * float(scale), faces=np.asarray(loaded.faces, dtype=np.int64), process=False
    )
    mesh.process(validate=False)
    mesh.update_faces(mesh.unique_faces() & mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.vertices) < 4 or len(mesh.faces) < 4:
        raise RegraspInputError(
            f"too few vertices/triangles for a solid ({len(mesh.vertices)} vertices, "
            f"{len(mesh.faces)} non-degenerate triangles)",
            file=source,
            fix="export the part's solid body",
        )
    if not mesh.is_watertight:
        edge_counts = np.unique(mesh.edges_sorted, axis=0, return_counts=True)[1]
        n_multi = int((edge_counts > 2).sum())
        if n_multi:
            raise RegraspInputError(
                f"the mesh is non-manifold: {n_multi} edge(s) shared by more than two triangles",
                file=source,
                fix="split touching bodies apart or merge them into one solid in CAD, and re-export",
            )
        n_open = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        raise RegraspInputError(
            f"the mesh is open, not watertight ({n_open} boundary edges)",
            file=source,
            fix="close the holes in CAD, or repair it, e.g. trimesh.repair.fill_holes(mesh), and re-export",
        )
    if not mesh.is_winding_consistent:
        warnings.warn(f"{source}: inconsistent triangle winding, fixed", stacklevel=4)
        trimesh.repair.fix_winding(mesh)
    volume = float(mesh.volume)
    bbox_volume = float(np.prod(mesh.extents))
    if not abs(volume) > _ZERO_VOLUME_FRACTION * max(bbox_volume, 1e-300) or bbox_volume <= 0:
        raise RegraspInputError(
            f"the mesh encloses no volume ({volume:.3g} m³)",
            file=source,
            fix="export the solid body, not a flat or degenerate surface",
        )
    if volume < 0:
        warnings.warn(
            f"{source}: the mesh's normals point inward (volume {volume:.3g} m³); flipped them",
            stacklevel=4,
        )
        mesh.invert()
    return mesh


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
