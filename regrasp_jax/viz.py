"""Pictures: the part with its grasp classes and placements, feasibility heatmaps, plan steps.

Only the CLI and notebooks import this module (matplotlib stays out of the computing path).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from shapely.geometry import LineString, MultiPolygon, Point, Polygon
from shapely.geometry.base import BaseGeometry

from regrasp_jax.geometry import ObjectGeometry
from regrasp_jax.grasps import GraspClasses
from regrasp_jax.placements import PlacementClasses

PART_COLOUR = "#b8c4d6"
CONTACT_COLOUR = "#e4572e"
FORCE_COLOUR = "#17becf"


def _transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def draw_mesh(ax, vertices: np.ndarray, faces: np.ndarray, T: np.ndarray | None = None, **style) -> None:
    """Draw a triangle mesh (m) on a 3D axis, optionally moved by a 4x4 transform."""
    v = vertices if T is None else _transform(T, vertices)
    kw = {"facecolor": PART_COLOUR, "edgecolor": "#556070", "linewidth": 0.2, "alpha": 0.55}
    kw.update(style)
    ax.add_collection3d(Poly3DCollection(v[faces], **kw))


def draw_box(ax, half_extents: np.ndarray, T_world_box: np.ndarray, **style) -> None:
    """Draw a box given by half extents (3,) m and pose (4, 4)."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    corners = _transform(T_world_box, signs * half_extents)
    quads = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    kw = {"facecolor": "#888888", "edgecolor": "#333333", "linewidth": 0.3, "alpha": 0.35}
    kw.update(style)
    ax.add_collection3d(Poly3DCollection([corners[q] for q in quads], **kw))


def set_equal_3d(ax, points: np.ndarray, pad: float = 0.05) -> None:
    """Equal aspect for a 3D axis around ``points`` (n, 3)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * (1 + pad) + 1e-9
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _region_rings(region: BaseGeometry) -> list[np.ndarray]:
    """2D coordinate rings/lines of a shapely region (polygons, lines or a point)."""
    if region.is_empty:
        return []
    if isinstance(region, Point):
        return [np.array([[region.x, region.y]])]
    if isinstance(region, Polygon):
        return [np.asarray(region.exterior.coords)]
    if isinstance(region, MultiPolygon):
        return [np.asarray(p.exterior.coords) for p in region.geoms]
    if isinstance(region, LineString):
        return [np.asarray(region.coords)]
    return [np.asarray(g.coords) for g in getattr(region, "geoms", []) if hasattr(g, "coords")]


def grasp_classes_figure(geometry: ObjectGeometry, grasps: GraspClasses, max_panels: int = 30) -> Figure:
    """One small 3D panel per grasp class: contact region (red), closing axis w (arrow), grasp point."""
    n = min(grasps.n_grasp, max_panels)
    cols = min(6, max(n, 1))
    rows = max(1, math.ceil(n / cols))
    fig = plt.figure(figsize=(2.6 * cols, 2.8 * rows + 0.4))
    v, f = np.asarray(geometry.mesh.vertices), np.asarray(geometry.mesh.faces)
    extent = float(np.max(geometry.extents))
    if n == 0:
        ax = fig.add_subplot(1, 1, 1, projection="3d")
        draw_mesh(ax, v, f)
        set_equal_3d(ax, v)
        ax.set_title(grasps.diagnosis or "no grasp class", fontsize=9)
        return fig
    for k in range(n):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        draw_mesh(ax, v, f, alpha=0.35)
        T = grasps.T_object_grasp[k]
        u, vv, w, C = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
        half = 0.5 * grasps.widths[k]
        for ring in _region_rings(grasps.contact_regions[k]):
            pts = C + ring[:, :1] * u + ring[:, 1:2] * vv + half * w  # on the finger+ contact plane
            if len(pts) > 2:
                ax.add_collection3d(Poly3DCollection([pts], facecolor=CONTACT_COLOUR, alpha=0.8))
        for ring in _region_rings(grasps.force_regions[k]):
            pts = C + ring[:, :1] * u + ring[:, 1:2] * vv - half * w
            ax.add_collection3d(Line3DCollection([pts], colors=FORCE_COLOUR, linewidths=2.0))
        ax.quiver(*(C + half * w), *(0.6 * extent * w), color="k", linewidth=1.2, arrow_length_ratio=0.25)
        ax.scatter(*C, color="k", s=8)
        set_equal_3d(ax, v)
        ax.set_axis_off()
        ax.set_title(f"G{k} {grasps.kinds[k]}\nw={1000 * grasps.widths[k]:.1f} mm", fontsize=8)
    fig.suptitle(
        f"{grasps.n_grasp} grasp classes (red: finger+ contact, cyan: finger- feature, arrow: w = closing axis)",
        fontsize=10,
    )
    return fig


def placements_figure(geometry: ObjectGeometry, placements: PlacementClasses) -> Figure:
    """One 3D panel per placement class: the part resting on its facet, the support polygon in red."""
    n = placements.n_place
    cols = min(6, max(n, 1))
    rows = max(1, math.ceil(n / cols))
    fig = plt.figure(figsize=(2.6 * cols, 2.8 * rows + 0.4))
    v, f = np.asarray(geometry.mesh.vertices), np.asarray(geometry.mesh.faces)
    for j in range(n):
        ax = fig.add_subplot(rows, cols, j + 1, projection="3d")
        T = np.eye(4)
        T[:3, :3] = placements.R_rest[j]
        T[:3, 3] = -placements.R_rest[j] @ placements.H_object[j]
        draw_mesh(ax, v, f, T)
        facet = placements.facets[j]
        for ring in _region_rings(facet.polygon):
            pts = _transform(T, facet.to_3d(ring))
            ax.add_collection3d(Poly3DCollection([pts], facecolor=CONTACT_COLOUR, alpha=0.6))
        moved = _transform(T, v)
        ax.scatter(0, 0, 0, color="k", s=10)
        set_equal_3d(ax, np.concatenate([moved, np.zeros((1, 3))]))
        ax.set_axis_off()
        ax.set_title(f"P{j}: margin {1000 * placements.stability_margin[j]:.1f} mm", fontsize=8)
    fig.suptitle(f"{n} stable placements (red: support facet; dot: H_j on the table point)", fontsize=10)
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write a figure as PNG (atomically: a reader never sees half a file) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    tmp.replace(path)
    return path


__all__ = ["draw_box", "draw_mesh", "grasp_classes_figure", "placements_figure", "save", "set_equal_3d"]
