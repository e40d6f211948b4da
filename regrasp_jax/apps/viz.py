"""Pictures: the part with its grasp classes and placements, feasibility heatmaps, plan steps.

Only the CLI and notebooks import this module (matplotlib stays out of the computing path).
"""

from __future__ import annotations

import io
import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import PIL.Image
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d import Axes3D
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from shapely.geometry import LineString, MultiPolygon, Point, Polygon
from shapely.geometry.base import BaseGeometry

from regrasp_jax.apps.map_picture import (
    DPI,
    REJECTED_BY_COLOURS,
    code_colours,
    code_image,
    code_name,
    grasp_label,
    legend_entries,
    map_colours,
    map_table_image,
    percent,
    place_label,
)
from regrasp_jax.files import atomic_write_bytes
from regrasp_jax.geometry.grasps import GraspClasses
from regrasp_jax.geometry.mesh import ObjectGeometry
from regrasp_jax.geometry.placements import PlacementClasses
from regrasp_jax.maps.grid import FeasibilityMap
from regrasp_jax.model import Model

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


# --------------------------------------------------------------------------------------------------
# Feasibility maps: one fixed colour per `rejected_by` code, so every picture reads the same way.


def _legend_handles(rejected_by: np.ndarray, colours: np.ndarray) -> list[Patch]:
    """One legend entry per code, labelled with its share of ``rejected_by``; every known code is listed."""
    return [
        Patch(facecolor=colours[c], edgecolor="#333333", linewidth=0.5, label=label)
        for c, label in legend_entries(rejected_by, len(colours))
    ]


def map_table_figure(
    fmap: FeasibilityMap,
    grasps: GraspClasses | None = None,
    placements: PlacementClasses | None = None,
    max_rows: int = 30,
    max_cols: int = 12,
) -> Figure:
    """`apps.map_picture.map_table_image` (the paper's Figure 5) as a figure, at its own pixel size.

    The table is drawn by `apps.map_picture` (what `regrasp map` writes); here it is shown in one
    axis-free matplotlib figure, for notebooks.
    """
    image = map_table_image(fmap, grasps, placements, max_rows, max_cols)
    fig = plt.figure(figsize=(image.width / DPI, image.height / DPI), dpi=DPI)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.imshow(np.asarray(image), interpolation="nearest")
    return fig


def pair_heatmap_figure(
    fmap: FeasibilityMap,
    i: int,
    j: int,
    grasps: GraspClasses | None = None,
    placements: PlacementClasses | None = None,
) -> Figure:
    """One large (ϑ, φ) heatmap of the pair (G_i, P_j) in degrees, coloured by ``rejected_by``.

    ``fmap.rejected_by[i, j]`` is (n_theta, n_phi); ``grasps``/``placements`` only add labels.
    """
    codes = fmap.rejected_by[i, j]  # (n_theta, n_phi)
    colours = map_colours(fmap)
    theta, phi = np.degrees(fmap.theta), np.degrees(fmap.phi)
    dt = 360.0 / max(len(theta), 1)
    dp = 360.0 / max(len(phi), 1)
    # Sample a is the angle 360·a/n; its pixel is centred there.
    extent = (
        (theta[0] - dt / 2, theta[-1] + dt / 2, phi[0] - dp / 2, phi[-1] + dp / 2) if codes.size else None
    )
    fig, ax = plt.subplots(figsize=(8.8, 6.2))
    if codes.size:
        ax.imshow(
            code_image(codes, colours), extent=extent, origin="lower", interpolation="nearest", aspect="auto"
        )
    ax.set_xlabel("ϑ (deg), grasp angle about w_i")
    ax.set_ylabel("φ (deg), rotation about the vertical")
    ticks = np.arange(0, 361, 45)
    ax.set_xticks(ticks)
    ax.set_yticks(ticks)
    ax.set_xlim(0 - dt / 2, 360 - dt / 2)
    ax.set_ylim(0 - dp / 2, 360 - dp / 2)
    ax.set_aspect("equal")
    frac = float((codes == 0).mean()) if codes.size else 0.0
    g_label = grasp_label(fmap, grasps, i).replace("\n", ", ")
    p_label = place_label(placements, j).replace("\n", ", ")
    ax.set_title(
        f"G{i} × P{j}: {percent(frac)} of (ϑ, φ) feasible  ({codes.shape[0]} × {codes.shape[1]} samples)\n"
        f"{g_label};  {p_label}",
        fontsize=11,
    )
    ax.legend(
        handles=_legend_handles(codes, colours),
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize=9,
        title="first failing constraint\n(share of this pair)",
        title_fontsize=9,
        frameon=False,
    )
    return fig


def map_summary_figure(fmap: FeasibilityMap) -> Figure:
    """Bar chart: the share of all map cells (n_grasp·n_place·n_theta·n_phi) per ``rejected_by`` code."""
    colours = map_colours(fmap)
    total = max(fmap.rejected_by.size, 1)
    counts = np.bincount(fmap.rejected_by.ravel().astype(np.int64), minlength=len(colours))
    shares = counts / total
    names = [code_name(c) for c in range(len(colours))]
    fig, ax = plt.subplots(figsize=(7.5, 0.42 * len(names) + 1.2))
    y = np.arange(len(names))
    ax.barh(y, 100 * shares, color=colours, edgecolor="#333333", linewidth=0.5)
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlim(0, 105)
    ax.set_xlabel("share of all (G_i, P_j, ϑ, φ) cells (%)")
    for k, s in enumerate(shares):
        ax.text(100 * s + 1, k, f"{percent(float(s))}  ({counts[k]:,})", va="center", fontsize=8)
    g, p, t, f = fmap.shape
    ax.set_title(f"Why cells fail: {g} grasps × {p} placements × {t} ϑ × {f} φ", fontsize=10)
    ax.spines[["top", "right"]].set_visible(False)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------------
# Plans in 3D: table, part, hand and arm at each put-down and pick-up.

ARM_COLOUR = "#f28e2b"
PALM_COLOUR = "#4e5a65"
FINGER_COLOUR = "#2b6fb3"
TABLE_COLOUR = "#d9c4a0"
OBSTACLE_COLOUR = "#e15759"
PLAN_PART_COLOUR = "#a05195"
VIEW_ELEV, VIEW_AZIM = 25.0, -65.0  # from the robot's right (−y) side: arm, table and hand all in sight
CLOSE_ELEV = 12.0  # close-ups look in from low, so the hand above does not hide the part
CLOSE_HALF = 0.13  # m: half side of the close-up cube around the part
MISMATCH_WARN = 1e-3  # m: flange from FK(q) this far from the grasp's flange is flagged in the title
CLOSE_LIFT = 0.05  # m: the cube's centre sits this far above the part's, where the hand is
_CYL_SIDES = 12
_BOX_QUADS = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
_BOX_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


class _Scene:
    """Polygons of one 3D picture with their colours, drawn as ONE collection.

    One collection lets matplotlib depth-sort every face against every other (separate collections
    are sorted as wholes, which puts the hand behind the table or the part inside the arm).
    """

    def __init__(self) -> None:
        self.polys: list[np.ndarray] = []
        self.faces: list[tuple[float, float, float, float]] = []
        self.edges: list[tuple[float, float, float, float]] = []
        self.points: list[np.ndarray] = []  # what the close-up and whole views must contain
        self.clip: tuple[np.ndarray, np.ndarray] | None = None
        self.note = ""  # appended to the panel title

    def add(
        self, polys: Sequence[np.ndarray], colour: str, alpha: float, edge: str | None = None, lw_alpha=0.6
    ):
        fc = matplotlib.colors.to_rgba(colour, alpha)
        ec = matplotlib.colors.to_rgba(edge if edge is not None else colour, lw_alpha)
        for p in polys:
            if self.clip is not None:
                lo, hi = self.clip
                c = p.mean(axis=0)
                if np.any(c < lo) or np.any(c > hi):
                    continue
            self.polys.append(p)
            self.faces.append(fc)
            self.edges.append(ec)
            self.points.append(p)

    def box(self, half: np.ndarray, T: np.ndarray, colour: str, alpha: float, edge: str = "#333333") -> None:
        half = np.asarray(half, dtype=float)
        if self.clip is not None and _axis_aligned(T):
            # Cut world-aligned boxes (table, fixtures) to the view so a close-up shows their near part.
            lo, hi = self.clip
            c = T[:3, 3]
            a, b = np.maximum(c - half, lo), np.minimum(c + half, hi)
            if np.any(b <= a):
                return
            T = np.eye(4)
            T[:3, 3] = 0.5 * (a + b)
            half = 0.5 * (b - a)
            clip, self.clip = self.clip, None
            self.box(half, T, colour, alpha, edge)
            self.clip = clip
            return
        corners = _transform(T, _BOX_SIGNS * half)
        self.add([corners[list(q)] for q in _BOX_QUADS], colour, alpha, edge)

    def capsule(self, a: np.ndarray, b: np.ndarray, r: float, colour: str, alpha: float = 0.95) -> None:
        """A link capsule: a cylinder from a to b (m) of radius r with a sphere at each end."""
        d = b - a
        length = float(np.linalg.norm(d))
        axis = d / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
        e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        ring = np.linspace(0, 2 * np.pi, _CYL_SIDES, endpoint=False)
        circle = np.cos(ring)[:, None] * e1 + np.sin(ring)[:, None] * e2  # (sides, 3) unit
        polys = []
        if length > 1e-9:
            # Short pieces along the axis, so a close-up drops only the part of a link outside its view.
            n_seg = max(1, min(12, math.ceil(length / max(r, 1e-3))))
            for t0, t1 in itertools.pairwise(np.linspace(0.0, 1.0, n_seg + 1)):
                p0, p1 = a + t0 * d, a + t1 * d
                for k in range(_CYL_SIDES):
                    k1 = (k + 1) % _CYL_SIDES
                    polys.append(
                        np.array(
                            [p0 + r * circle[k], p0 + r * circle[k1], p1 + r * circle[k1], p1 + r * circle[k]]
                        )
                    )
        # Hemispheres on the ends (latitude bands); a zero-length capsule is a sphere.
        lats = np.linspace(0.0, 0.5 * np.pi, 4)
        for end, sgn in ((a, -1.0), (b, 1.0)):
            for l0, l1 in itertools.pairwise(lats):
                c0, c1 = end + sgn * r * np.sin(l0) * axis, end + sgn * r * np.sin(l1) * axis
                r0, r1 = r * np.cos(l0), r * np.cos(l1)
                for k in range(_CYL_SIDES):
                    k1 = (k + 1) % _CYL_SIDES
                    polys.append(
                        np.array(
                            [
                                c0 + r0 * circle[k],
                                c0 + r0 * circle[k1],
                                c1 + r1 * circle[k1],
                                c1 + r1 * circle[k],
                            ]
                        )
                    )
        self.add(polys, colour, alpha, edge="#7a4a1a", lw_alpha=0.12)

    def draw(self, ax: Axes3D) -> None:
        if self.polys:
            ax.add_collection3d(
                Poly3DCollection(self.polys, facecolors=self.faces, edgecolors=self.edges, linewidths=0.3)
            )


def _axes3d(fig: Figure, rows: int, cols: int, k: int) -> Axes3D:
    return cast(Axes3D, fig.add_subplot(rows, cols, k, projection="3d"))


def _axis_aligned(T: np.ndarray) -> bool:
    return bool(np.allclose(np.abs(T[:3, :3]), np.eye(3), atol=1e-9))


def _np(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _plan_table(plan: Mapping[str, Any], model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Table point H (3,), footprint size (2,) and centre (2,) m: the plan's own, else the task's."""
    t = dict(plan.get("task", {}) or {}).get("table") or {}
    tab = model.task.table
    point = _np(t.get("point", tab.point))
    size = _np(t.get("size", tab.size))
    center = _np(t.get("center", tab.center))
    return point, size, center


def _hand_boxes(
    plan: Mapping[str, Any], model: Model, width: float
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, half extents (3,), T_flange_box (4, 4)) with the jaw open to ``width`` m."""
    g = plan.get("gripper") or {}
    boxes = g.get("boxes")
    hand_k = _np(g.get("hand_k", model.gripper.hand_k))
    if not boxes:
        boxes = model.gripper.to_dict()["boxes"]
    out = []
    for b in boxes:
        T = _np(b["T_flange_box"]).copy()
        sign = {"finger+": 1.0, "finger-": -1.0}.get(b["name"], 0.0)
        T[:3, 3] += sign * 0.5 * width * hand_k
        out.append((str(b["name"]), _np(b["half_extents"]), T))
    return out


def _add_arm_and_hand(
    scene: _Scene,
    plan: Mapping[str, Any],
    model: Model,
    q: Sequence[float] | None,
    width: float,
    T_world_flange,
) -> None:
    """Arm capsules at q (when there is an arm and a q) and the hand at FK(q) (else at ``T_world_flange``)."""
    T_world_root = _np(model.task.T_world_root)
    robot = model.robot
    if q is not None and robot is not None:
        qa = _np(q)
        a, b = (_transform(T_world_root, _np(x)) for x in robot.link_capsules(qa))
        for c in range(len(a)):
            # In a close-up the arm is context, not subject: let the hand and part show through it.
            alpha = 0.4 if scene.clip is not None else 0.95
            scene.capsule(a[c], b[c], float(robot.capsule_radii[c]), ARM_COLOUR, alpha)
        T_fk = T_world_root @ _np(robot.fk(qa))
        if T_world_flange is not None:
            # A joint vector that does not hold the grasp is a bug upstream; say so on the picture.
            off = float(np.linalg.norm(T_fk[:3, 3] - _np(T_world_flange)[:3, 3]))
            if off > MISMATCH_WARN:
                scene.note = f"  [FK(q) is {1000 * off:.0f} mm off this grasp]"
        T_world_flange = T_fk
    if T_world_flange is None:
        return
    for name, half, T_fb in _hand_boxes(plan, model, width):
        # See-through hand: the part it holds is what the picture is about.
        finger = name.startswith("finger")
        colour = FINGER_COLOUR if finger else PALM_COLOUR
        scene.box(half, T_world_flange @ T_fb, colour, 0.75 if finger else 0.35, edge="#1c1c1c")


def _situation_scene(
    plan: Mapping[str, Any],
    model: Model,
    T_world_object: np.ndarray,
    grasp: Mapping[str, Any] | None,
    q: Sequence[float] | None,
    obstacles: Sequence[Any] = (),
    with_table: bool = True,
    close: bool = False,
) -> _Scene:
    """Table (optional), obstacle boxes, the part at ``T_world_object`` and the arm/hand holding it."""
    scene = _Scene()
    if close:
        c = _transform(T_world_object, _np(model.geometry.mesh.vertices)).mean(axis=0)
        c = c + np.array([0.0, 0.0, CLOSE_LIFT])
        scene.clip = (c - CLOSE_HALF, c + CLOSE_HALF)
    if with_table:
        H, size, center = _plan_table(plan, model)
        T = np.eye(4)
        T[:3, 3] = [center[0], center[1], 0.5 * H[2]]
        scene.box(np.array([0.5 * size[0], 0.5 * size[1], 0.5 * H[2]]), T, TABLE_COLOUR, 0.35, edge="#8a7350")
    for box in obstacles:
        scene.box(0.5 * _np(box.size), _np(box.T_world_box), OBSTACLE_COLOUR, 0.3, edge="#8c2d2f")
    v, f = _np(model.geometry.mesh.vertices), np.asarray(model.geometry.mesh.faces)
    part = _transform(T_world_object, v)
    clip, scene.clip = scene.clip, None  # the part is the subject: never cut it
    scene.add(list(part[f]), PLAN_PART_COLOUR, 1.0, edge="#3d1a38", lw_alpha=0.5)
    scene.clip = clip
    if grasp is not None:
        T_world_flange = T_world_object @ _np(grasp["T_object_flange"])
        _add_arm_and_hand(scene, plan, model, q, float(grasp.get("width", 0.0)), T_world_flange)
    return scene


def _finish_axes(ax: Axes3D, scene: _Scene, title: str) -> None:
    scene.draw(ax)
    if scene.clip is not None:
        lo, hi = scene.clip
        pts = np.stack([lo, hi])
    elif scene.points:
        pts = np.concatenate(scene.points)
    else:
        pts = np.zeros((1, 3))
    pts = np.concatenate([pts, np.zeros((1, 3))]) if scene.clip is None else pts  # the floor under the base
    set_equal_3d(ax, pts, pad=0.02)
    ax.view_init(elev=VIEW_ELEV if scene.clip is None else CLOSE_ELEV, azim=VIEW_AZIM)
    ax.set_title(title + scene.note, fontsize=9, color="#b00000" if scene.note else "black")
    ax.set_xlabel("x (m)", fontsize=7, labelpad=-8)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=-8)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=-8)
    ax.tick_params(labelsize=6, pad=-3)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        cast(Any, axis).set_pane_color((0.97, 0.97, 0.97, 1.0))


def _deg(x: float) -> str:
    return f"{math.degrees(float(x)) % 360:.0f}°"


def _grasp_text(grasp: Mapping[str, Any]) -> str:
    return f"grasp G{grasp['class']} at ϑ = {_deg(grasp['theta'])}"


def _step_panels(plan: Mapping[str, Any], model: Model, s: int, close: bool) -> list[tuple[_Scene, str]]:
    """The put-down (grasp s) and pick-up (grasp s+1) scenes of placement s, with their titles."""
    p = plan["placements"][s]
    T = _np(p["T_world_object"])
    g0, g1 = plan["grasps"][s], plan["grasps"][s + 1]
    where = f"P{p['class']} at φ = {_deg(p['phi'])}"
    put = _situation_scene(plan, model, T, g0, p.get("q_place"), close=close)
    pick = _situation_scene(plan, model, T, g1, p.get("q_pick"), close=close)
    return [
        (put, f"step {s}: put down in {where},\n{_grasp_text(g0)}"),
        (pick, f"step {s}: pick up from {where},\n{_grasp_text(g1)}"),
    ]


def plan_step_figure(plan: Mapping[str, Any], model: Model, step: int) -> Figure:
    """Put-down ``step`` of a plan (its ``placements[step]``) in 3D: a row for place, one for pick.

    Each row has a close-up of part and hand (left) and the whole cell (right). ``plan`` is the
    plan-JSON contract's dict; poses in m, angles in rad.
    """
    n = len(plan.get("placements", []))
    if not 0 <= step < n:
        raise IndexError(f"step {step} out of range: the plan has {n} put-down(s)")
    fig = plt.figure(figsize=(11.0, 10.5))
    close = _step_panels(plan, model, step, close=True)
    whole = _step_panels(plan, model, step, close=False)
    for r in range(2):
        for c, (scene, title) in enumerate((close[r], whole[r])):
            ax = _axes3d(fig, 2, 2, 2 * r + c + 1)
            _finish_axes(ax, scene, title + ("  (close-up)" if c == 0 else "  (whole cell)"))
    fig.suptitle(_legend_line(plan), fontsize=10, y=0.995, va="top")
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.91, wspace=0.05, hspace=0.15)
    return fig


def _legend_line(plan: Mapping[str, Any]) -> str:
    k = plan.get("regrasps", len(plan.get("placements", [])))
    return (
        f"Plan with {k} regrasp(s)\n"
        "purple: part; orange: arm links; dark grey: palm; blue: fingers; tan: table; red: obstacles"
    )


def _situation_rows(plan: Mapping[str, Any], model: Model) -> tuple[list, list]:
    """(title, T_world_object, grasp, q, obstacles) for the start pick and goal place, where the task has them."""
    start, goal = [], []
    grasps = plan.get("grasps", [])
    pick, place = model.task.start.pick, model.task.goal.place
    if pick is not None:
        g = grasps[0] if grasps else None
        txt = f"start: pick at the start situation, {_grasp_text(g)}" if g else "start: the pick situation"
        start.append((txt, _np(pick.T_world_object), g, plan.get("q_start"), pick.obstacles))
    if place is not None:
        g = grasps[-1] if grasps else None
        txt = f"goal: place at the destination, {_grasp_text(g)}" if g else "goal: the destination"
        goal.append((txt, _np(place.T_world_object), g, plan.get("q_goal"), place.obstacles))
    return start, goal


def plan_overview_figure(plan: Mapping[str, Any], model: Model) -> Figure:
    """Every step of a plan on one page: a row per put-down (place with grasp s, pick with grasp s+1).

    Rows for the task's start pick and goal place situations (close-up and whole cell, with their
    obstacles) come first and last when the task has them.
    """
    start, goal = _situation_rows(plan, model)
    n_steps = len(plan.get("placements", []))
    rows: list[list[tuple[_Scene, str]]] = []
    for title, T, g, q, obstacles in start:
        rows.append(_situation_pair(plan, model, title, T, g, q, obstacles))
    for s in range(n_steps):
        rows.append(_step_panels(plan, model, s, close=True))
    for title, T, g, q, obstacles in goal:
        rows.append(_situation_pair(plan, model, title, T, g, q, obstacles))
    if not rows or plan.get("status", "solved") != "solved":
        return _no_step_figure(plan, model)
    fig = plt.figure(figsize=(10.5, 5.0 * len(rows) + 0.5))
    for r, row in enumerate(rows):
        for c, (scene, title) in enumerate(row):
            ax = _axes3d(fig, len(rows), 2, 2 * r + c + 1)
            _finish_axes(ax, scene, title)
    h = fig.get_figheight()
    fig.suptitle(_legend_line(plan), fontsize=9, y=1 - 0.08 / h, va="top")
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.01, top=1 - 0.95 / h, wspace=0.05, hspace=0.2)
    return fig


def _situation_pair(
    plan: Mapping[str, Any], model: Model, title: str, T: np.ndarray, grasp, q, obstacles
) -> list[tuple[_Scene, str]]:
    close = _situation_scene(plan, model, T, grasp, q, obstacles, with_table=False, close=True)
    whole = _situation_scene(plan, model, T, grasp, q, obstacles, with_table=True)
    note = "" if grasp is None or q is not None else "  (no joint vector in the plan)"
    return [(close, f"{title}{note}\n(close-up)"), (whole, f"{title}\n(whole cell)")]


def _no_step_figure(plan: Mapping[str, Any], model: Model) -> Figure:
    """A plan without put-downs or situations: the held grasp on the part, or the diagnosis."""
    fig = plt.figure(figsize=(6.5, 6.0))
    grasps = plan.get("grasps") or []
    if plan.get("status", "solved") != "solved" or not grasps:
        ax = fig.add_subplot(1, 1, 1)
        ax.set_axis_off()
        text = str(plan.get("diagnosis") or plan.get("status", "no steps"))
        ax.text(0.5, 0.5, f"status: {plan.get('status', '?')}\n\n{text}", ha="center", va="center", wrap=True)
        return fig
    ax = _axes3d(fig, 1, 1, 1)
    # The arm's pose is not known without a situation: show the hand on the part in the object frame.
    scene = _situation_scene(plan, model, np.eye(4), grasps[0], None, with_table=False, close=True)
    _finish_axes(ax, scene, f"0 regrasps: the start {_grasp_text(grasps[0])}\nalready satisfies the goal")
    ax.set_xlabel("object x (m)", fontsize=7, labelpad=-8)
    ax.set_ylabel("object y (m)", fontsize=7, labelpad=-8)
    ax.set_zlabel("object z (m)", fontsize=7, labelpad=-8)
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write a figure as PNG (atomically: a reader never sees half a file) and close it.

    Rendered in memory, then written by `files.atomic_write_bytes` (so a full disk leaves no partial
    file, and the write joins a `files.staged_writes` block).
    """
    try:
        png = png_bytes(fig)
    finally:
        plt.close(fig)
    return atomic_write_bytes(Path(path), png)


SAVE_DPI = DPI  # every saved picture at the map table's scale
PAD_INCHES = 0.1  # around the drawn content, as savefig(bbox_inches="tight")'s default


def png_bytes(fig: Figure) -> bytes:
    """PNG of a figure cropped to what it draws, as ``savefig(bbox_inches="tight")`` but rendered once.

    savefig's tight crop draws the figure twice (once to measure it); here it is drawn once and the
    pixels are cropped. That was 0.1 s of the 0.35 s a large figure took to save, and zlib level 1 (PNG
    is lossless at any level) another 0.05 s. Content reaching beyond the figure's edges, which only
    a canvas larger than the figure could hold, goes through savefig as before.
    """
    canvas = fig.canvas
    box = None
    if isinstance(canvas, FigureCanvasAgg):  # another backend's figure (a notebook's) goes through savefig
        fig.set_dpi(SAVE_DPI)
        canvas.draw()
        box = fig.get_tightbbox(canvas.get_renderer())  # inches, y upwards
    width, height = fig.get_size_inches()
    if box is None or box.x0 < 0 or box.y0 < 0 or box.x1 > width or box.y1 > height:
        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=SAVE_DPI, bbox_inches="tight", format="png")
        return buffer.getvalue()
    assert isinstance(canvas, FigureCanvasAgg)
    pixels = np.asarray(canvas.buffer_rgba())
    n_rows, n_cols = pixels.shape[:2]
    col0 = max(0, math.floor((box.x0 - PAD_INCHES) * SAVE_DPI))
    col1 = min(n_cols, math.ceil((box.x1 + PAD_INCHES) * SAVE_DPI))
    row0 = max(0, n_rows - math.ceil((box.y1 + PAD_INCHES) * SAVE_DPI))
    row1 = min(n_rows, n_rows - math.floor((box.y0 - PAD_INCHES) * SAVE_DPI))
    buffer = io.BytesIO()
    PIL.Image.fromarray(pixels[row0:row1, col0:col1]).save(buffer, format="png", compress_level=1)
    return buffer.getvalue()


__all__ = [
    "REJECTED_BY_COLOURS",
    "code_colours",
    "draw_box",
    "draw_mesh",
    "grasp_classes_figure",
    "map_summary_figure",
    "map_table_figure",
    "pair_heatmap_figure",
    "placements_figure",
    "plan_overview_figure",
    "plan_step_figure",
    "png_bytes",
    "save",
    "set_equal_3d",
]
