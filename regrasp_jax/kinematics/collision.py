"""The arm's collision model: every link's URDF collision geometry as capsules (segment + radius) containing it.

Primitives are bounded in closed form (a cylinder by the capsule of its axis and radius, a box by the
capsule of its long axis reaching the corners of its cross-section, a sphere by itself). A mesh is bounded
by capsules fitted to its convex hull: the hull is cut into slabs along one axis and each slab's piece gets
the smallest capsule around that axis through all of the piece's vertices. A capsule is convex, so it holds
the whole convex piece; the pieces make up the hull, and the hull holds the mesh. The axis (principal
axes of the hull and of its oriented bounding box) and the number of slabs (1 to `MAX_PIECES`) are those
of the smallest total capsule volume, fewer pieces winning ties within `PIECE_GAIN`. A mesh of a few
closed bodies (shells; CAD exports of assemblies, overlapping or apart) is bounded body by body when
that is `PIECE_GAIN` tighter: every point inside the mesh is inside one of its closed shells, so inside
that body's hull.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from regrasp_jax.kinematics.chain import Chain

# At most this many capsules per mesh body: each costs one segment test per branch in every map cell.
MAX_PIECES = 4
# A further piece must shrink the total capsule volume by this fraction to be worth its kernel cost.
PIECE_GAIN = 0.10
# A mesh of more closed bodies than this is bounded as one (its hull): each body costs at least a capsule.
MAX_BODIES = 4
# Radii grow by this fraction of the body's size so that round-off never leaves a vertex outside.
RADIUS_PAD = 1e-9


@dataclass(frozen=True)
class Capsule:
    """A segment a–b (link frame, m) swept by a sphere of ``radius`` m, and where it comes from."""

    link: str
    a: Float[np.ndarray, "3"]
    b: Float[np.ndarray, "3"]
    radius: float
    source: str  # "cylinder", "box", "sphere", "capsule" or "mesh <file>"

    @property
    def volume(self) -> float:
        """m³."""
        return capsule_volume(float(np.linalg.norm(self.b - self.a)), self.radius)


@dataclass(frozen=True)
class LinkCollision:
    """One link's collision primitives and how tight they are: volume of the capsules / of the geometry."""

    link: str
    capsules: tuple[Capsule, ...]
    geometry_volume: float  # m³ of the URDF's own shapes (a mesh: its volume, or its hull's when open)

    @property
    def capsule_volume(self) -> float:
        """m³, the sum over capsules (an upper bound of their union's volume)."""
        return float(sum(c.volume for c in self.capsules))

    @property
    def volume_ratio(self) -> float:
        """Fitted / geometry volume (≥ 1 up to overlaps of the capsules); inf for flat geometry."""
        return self.capsule_volume / self.geometry_volume if self.geometry_volume > 0 else math.inf


def capsule_volume(length: float, radius: float) -> float:
    """m³ of a capsule with a segment of ``length`` m."""
    return math.pi * radius * radius * length + 4.0 / 3.0 * math.pi * radius**3


def primitive_capsule(
    kind: str, size: Float[np.ndarray, " k"]
) -> tuple[Float[np.ndarray, "3"], Float[np.ndarray, "3"], float, float]:
    """(a, b, radius, volume) of the capsule holding a URDF primitive in its own frame.

    ``kind``: cylinder / capsule (size = radius, length), sphere (radius), box (x, y, z), m.
    """
    zero = np.zeros(3)
    if kind in ("cylinder", "capsule"):
        r, length = float(size[0]), float(size[1])
        a, b = np.array([0.0, 0.0, -0.5 * length]), np.array([0.0, 0.0, 0.5 * length])
        vol = math.pi * r * r * length + (4.0 / 3.0 * math.pi * r**3 if kind == "capsule" else 0.0)
        return a, b, r, vol
    if kind == "sphere":
        r = float(size[0])
        return zero, zero.copy(), r, 4.0 / 3.0 * math.pi * r**3
    if kind == "box":
        s = np.asarray(size, dtype=np.float64)
        k = int(np.argmax(s))
        r = 0.5 * float(np.hypot(*np.delete(s, k)))  # reaches the corners of the cross-section
        a, b = np.zeros(3), np.zeros(3)
        a[k], b[k] = -0.5 * s[k], 0.5 * s[k]
        return a, b, r, float(np.prod(s))
    raise ValueError(f"not a URDF primitive: {kind}")


def fit_capsules(
    vertices: Float[np.ndarray, "n 3"],
) -> list[tuple[Float[np.ndarray, "3"], Float[np.ndarray, "3"], float]]:
    """Capsules (a, b, radius) whose union contains the convex hull of ``vertices`` (m, any frame)."""
    import trimesh

    pts = np.unique(np.asarray(vertices, dtype=np.float64).reshape(-1, 3), axis=0)
    scale = float(np.ptp(pts, axis=0).max()) if len(pts) > 1 else 0.0
    pad = RADIUS_PAD * max(scale, 1e-3)
    try:
        hull = trimesh.convex.convex_hull(pts)
        hull_pts, edges = np.asarray(hull.vertices), np.asarray(hull.edges_unique)
        if len(hull_pts) < 4:
            raise ValueError("flat")
    except Exception:  # flat or degenerate geometry: every point, with every pair as an edge
        hull_pts = pts
        edges = np.array([(i, j) for i in range(len(pts)) for j in range(i + 1, len(pts))]).reshape(-1, 2)

    def volume(caps: list[tuple[np.ndarray, np.ndarray, float]]) -> float:
        return sum(capsule_volume(float(np.linalg.norm(b - a)), r) for a, b, r in caps)

    try:
        hull_vol = float(trimesh.convex.convex_hull(pts).volume)
    except Exception:  # flat: no volume to compare with
        hull_vol = 0.0
    best: list[tuple[np.ndarray, np.ndarray, float]] = []
    best_vol = math.inf
    for axis in _candidate_axes(hull_pts):
        caps = _slab_capsules(hull_pts, edges, axis, 1, pad)
        vol = volume(caps)
        if vol <= (1.0 + PIECE_GAIN) * hull_vol:  # one capsule is as tight as more could be
            if vol < best_vol:
                best, best_vol = caps, vol
            continue
        for n in range(2, MAX_PIECES + 1):
            more = _slab_capsules(hull_pts, edges, axis, n, pad)
            if volume(more) < vol * (1.0 - PIECE_GAIN):
                caps, vol = more, volume(more)
        if vol < best_vol:
            best, best_vol = caps, vol
    return best


def fit_body_capsules(
    bodies: list[Float[np.ndarray, "n 3"]],
) -> list[tuple[Float[np.ndarray, "3"], Float[np.ndarray, "3"], float]]:
    """Capsules (a, b, radius) whose union contains the convex hull of each body's vertices (m, any frame):
    `fit_capsules` of each body, or of all of them at once where that is within `PIECE_GAIN` as tight."""
    whole = fit_capsules(np.concatenate(bodies, axis=0))
    if len(bodies) == 1 or len(bodies) > MAX_BODIES:
        return whole
    each = [c for body in bodies for c in fit_capsules(body)]

    def volume(caps: list[tuple[np.ndarray, np.ndarray, float]]) -> float:
        return sum(capsule_volume(float(np.linalg.norm(b - a)), r) for a, b, r in caps)

    return each if volume(each) < (1.0 - PIECE_GAIN) * volume(whole) else whole


def _candidate_axes(pts: np.ndarray) -> list[np.ndarray]:
    """The principal axes of the points and of their oriented bounding box (unit vectors)."""
    import trimesh

    centred = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    axes = [vt[k] for k in range(min(3, len(vt)))]
    try:
        T, _ = trimesh.bounds.oriented_bounds(pts)
        axes += [np.asarray(T[k, :3]) for k in range(3)]
    except Exception:  # oriented bounds need a 3-D hull; the principal axes suffice otherwise
        pass
    out: list[np.ndarray] = []
    for a in axes:
        n = float(np.linalg.norm(a))
        if n > 0 and all(abs(float(a @ b)) / n < 1.0 - 1e-9 for b in out):  # one of each direction
            out.append(a / n)
    return out


def _slab_capsules(
    pts: np.ndarray, edges: np.ndarray, axis: np.ndarray, n: int, pad: float
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """One capsule along ``axis`` per slab of the hull (n slabs of equal thickness)."""
    t = pts @ axis
    cuts = np.linspace(t.min(), t.max(), n + 1)
    out = []
    for k in range(n):
        lo, hi = cuts[k], cuts[k + 1]
        piece = [pts[(t >= lo) & (t <= hi)]]
        # the hull clipped to the slab has, besides the hull's vertices inside, the edges' crossings
        ta, tb = t[edges[:, 0]], t[edges[:, 1]]
        for plane in (lo, hi):
            cross = (ta - plane) * (tb - plane) < 0
            if np.any(cross):
                w = ((plane - ta[cross]) / (tb[cross] - ta[cross]))[:, None]
                piece.append(pts[edges[cross, 0]] + w * (pts[edges[cross, 1]] - pts[edges[cross, 0]]))
        P = np.concatenate(piece, axis=0)
        if len(P) == 0:
            continue
        out.append(_capsule_around(P, axis, pad))
    return out


def _capsule_around(P: np.ndarray, axis: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The capsule along ``axis`` through every point of P: a small enclosing circle across the axis, then
    the shortest segment along it that keeps each point within the radius."""
    from scipy.spatial import ConvexHull

    tp = P @ axis
    radial = P - tp[:, None] * axis[None, :]
    outline = radial
    try:  # the circle only depends on the outline of the projection
        e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        flat = np.stack([radial @ e1, radial @ np.cross(axis, e1)], axis=1)
        outline = radial[ConvexHull(flat).vertices]
    except Exception:  # collinear projections: use every point
        pass
    c = outline.mean(axis=0)
    for k in range(1, 200):  # Bădoiu–Clarkson: converges to the minimal enclosing circle's centre
        far = outline[np.argmax(np.einsum("ij,ij->i", outline - c, outline - c))]
        c = c + (far - c) / (k + 1)
    d = np.linalg.norm(radial - c, axis=1)
    r = float(d.max())
    h = np.sqrt(np.maximum(r * r - d * d, 0.0))
    s0, s1 = float(np.min(tp + h)), float(np.max(tp - h))
    if s0 > s1:  # short piece: one sphere at any axial position between the two bounds
        s0 = s1 = 0.5 * (s0 + s1)
    return c + s0 * axis, c + s1 * axis, r + pad  # the pad: points on the surface end up inside


def point_segment_distance(
    p: Float[np.ndarray, "n 3"], a: Float[np.ndarray, "3"], b: Float[np.ndarray, "3"]
) -> Float[np.ndarray, " n"]:
    """Distances (m) from points to the segment ab."""
    ab = b - a
    L2 = float(ab @ ab)
    s = np.clip(((p - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
    return np.linalg.norm(p - (a[None, :] + s[:, None] * ab[None, :]), axis=1)


# A wrist capsule is moved onto the wrist axes it nearly lies on when that costs at most this fraction of
# its radius: on the axes, no wrist joint moves it and the map kernel places it once per cell instead of
# once per branch; the radius grows by the move, so it still contains what it contained.
AXIS_SNAP = 0.02


def snap_to_axes(
    chain: Chain, k: int, a: Float[np.ndarray, "3"], b: Float[np.ndarray, "3"], radius: float
) -> tuple[Float[np.ndarray, "3"], Float[np.ndarray, "3"], float]:
    """A capsule in the frame after joint k (0-based), moved onto the axes of joints k+1..n−1 (every later
    joint of the n-joint chain) when it is within `AXIS_SNAP` of its radius of a point they all leave in
    place; else as it is."""
    if k < 0 or k >= len(chain.axes) - 1:
        return a, b, radius
    moved = []
    for p in (a, b):
        q = _on_later_axes(chain, k, np.asarray(p, dtype=np.float64))
        if q is None:
            return a, b, radius
        moved.append(q)
    shift = max(float(np.linalg.norm(moved[0] - a)), float(np.linalg.norm(moved[1] - b)))
    if shift > AXIS_SNAP * radius:
        return a, b, radius
    return moved[0], moved[1], radius + shift


def _on_later_axes(chain: Chain, k: int, p: np.ndarray) -> np.ndarray | None:
    """The point nearest p (frame after joint k) on every axis of joints k+1..n−1 in turn, by alternating
    projections; None when they have no common point."""
    frames = []  # (origin, direction) of axis m in frame k at zero angles of the joints between
    T = np.eye(4)
    for m in range(k + 1, len(chain.axes)):
        T = T @ np.asarray(chain.T_prev_joint[m])
        frames.append((T[:3, 3].copy(), T[:3, :3] @ np.asarray(chain.axes[m], dtype=np.float64)))
    x = p.copy()
    for _ in range(200):
        for o, u in frames:
            x = o + ((x - o) @ u) * u / (u @ u)
    off = max(float(np.linalg.norm(np.cross(x - o, u))) / float(np.linalg.norm(u)) for o, u in frames)
    return x if off < 1e-12 else None
