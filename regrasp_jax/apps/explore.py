"""The explorer: a task's cell, its feasibility maps and its plan in the browser, live (viser).

Tournassoud, Lozano-Pérez & Mazer (1987) read the grasp–placement table (their Figure 5) to see why a
part must be regrasped. Here each pair's (ϑ, φ) map is one choice away; a cell of it poses the arm there
(any IK branch) with the verdict of the map and the first constraint that rejects it; moving the table
point H recomputes every map with the warm kernels of `maps.driver` and re-solves the plan
(`planning.pipeline.solve`); a solved plan plays back along its motions, or step by step through its
configurations. `Explorer` is the Python API that ``regrasp explore``, the tests and the notebooks drive.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import viser
import viser.transforms as vtf
from jaxtyping import Float, Int

from regrasp_jax.apps.map_picture import code_colours, code_name
from regrasp_jax.errors import RegraspInputError
from regrasp_jax.frames import pose_matrix
from regrasp_jax.kinematics.robot import Robot, require_six_joint_arm
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.driver import cell_margins, compute_rows
from regrasp_jax.maps.grid import compute_map
from regrasp_jax.planning.pipeline import Prepared, Solution, exact_rows_wanted, prepare, solve
from regrasp_jax.planning.plan import PLAN_SCHEMAS, SIX_JOINTS
from regrasp_jax.task import Task, load_task

ARM_RGB = (242, 142, 43)
CAPSULE_RGB = (90, 160, 230)
PALM_RGB = (78, 90, 101)
FINGER_RGB = (43, 111, 179)
TABLE_RGB = (217, 196, 160)
OBSTACLE_RGB = (225, 87, 89)
PART_RGB = (160, 81, 149)
GHOST_PART_RGB = (200, 170, 200)  # the part at pick-up and destination, where it is not being held
OFFENDING_RGB = (230, 20, 20)  # the geometry that rejects the cell
H_RGB = (20, 20, 20)

H_SLIDER_HALF_RANGE = 0.5  # m either side of the task's H: beyond it arms of this size do not reach
H_SLIDER_STEP = 0.005  # m
STEP_SECONDS = 1.0  # playback time per configuration of a plan without motions
PLAYBACK_FPS = 30.0
HEATMAP_MIN_PIXELS = 240  # coarse maps are enlarged (nearest) so that a cell is big enough to see
THUMB_PIXELS = 28  # one pair of the grasp–placement table


# --------------------------------------------------------------------------------------------------
# What the scene draws and reports.


@dataclass(frozen=True)
class LinkShape:
    """One link as drawn: a triangle mesh in the frame after joint ``frame`` (−1: the URDF root)."""

    link: str
    frame: int
    vertices: Float[np.ndarray, "n_vertex 3"]
    faces: Int[np.ndarray, "n_face 3"]
    source: str  # "mesh FILE", or the primitives' tags


@dataclass(frozen=True)
class CellView:
    """The cell the arm is posed at: pair, grid indices, the map's verdict and the branch shown.

    ``q`` (6,) rad, ``T_world_flange`` (4, 4); ``code`` is the map's ``rejected_by`` of the cell,
    ``branch_code`` the same tests for the branch shown alone.
    """

    grasp: int
    place: int
    a: int
    b: int
    theta: float
    phi: float
    code: int
    branch: int
    branch_code: int
    q: np.ndarray
    T_world_flange: np.ndarray

    @property
    def verdict(self) -> str:
        """The map's verdict: ``feasible`` or the first rejecting constraint (`maps.types.REJECTED_BY_NAMES`)."""
        return code_name(self.code)

    @property
    def branch_verdict(self) -> str:
        """The verdict of the branch shown."""
        return code_name(self.branch_code)


@dataclass(frozen=True)
class Update:
    """What one table point gave: the plan's status and regrasps, the map's feasible fraction, timings (s)."""

    table_point: np.ndarray
    status: str
    regrasps: int | None
    feasible_fraction: float
    seconds: dict[str, float]


# --------------------------------------------------------------------------------------------------
# Geometry for drawing.


def _floats(text: str | None, default: Sequence[float]) -> np.ndarray:
    return np.asarray([float(v) for v in text.split()] if text else default, dtype=np.float64)


def _element_pose(el: Any) -> np.ndarray:
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    return pose_matrix(_floats(o.get("xyz"), (0, 0, 0)), _floats(o.get("rpy"), (0, 0, 0)))


def _geometry_mesh(g: Any, urdf: Path, package_paths: Sequence[Path]) -> tuple[Any, str] | None:
    """A trimesh of one URDF ``<geometry>`` child, or None when it cannot be drawn."""
    import trimesh

    tag = g.tag
    if tag == "box":
        return trimesh.creation.box(extents=_floats(g.get("size"), (0, 0, 0))), tag
    if tag == "cylinder":
        r, L = float(g.get("radius", 0)), float(g.get("length", 0))
        return trimesh.creation.cylinder(radius=r, height=L, sections=24), tag
    if tag == "capsule":
        r, L = float(g.get("radius", 0)), float(g.get("length", 0))
        return trimesh.creation.capsule(height=L, radius=r, count=(12, 12)), tag
    if tag == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=float(g.get("radius", 0))), tag
    if tag == "mesh":
        from regrasp_jax.kinematics.urdf import resolve_uri

        found, _ = resolve_uri(g.get("filename") or "", urdf, package_paths)
        if found is None:
            return None
        mesh = trimesh.load(str(found), force="mesh")
        mesh.apply_scale(_floats(g.get("scale"), (1, 1, 1)))
        return mesh, f"mesh {found}"
    return None


def link_shapes(robot: Robot, package_paths: Sequence[Path] = ()) -> tuple[LinkShape, ...]:
    """The chain's links as drawn: their URDF collision geometry (meshes as they are), else their visuals.

    Each shape sits in the frame of `Robot.link_frames` that moves it. A link whose geometry cannot be
    read is left out (its collision capsules are still drawn).
    """
    import defusedxml.ElementTree as DET
    import trimesh

    urdf = Path(robot.source)
    root = DET.parse(str(urdf)).getroot()
    links = {el.get("name"): el for el in root.findall("link")}
    joint_of = {}
    for el in root.findall("joint"):
        child = el.find("child")
        if child is not None:
            joint_of[child.get("link")] = el
    path = [robot.flange_link]
    while path[-1] in joint_of:
        path.append(joint_of[path[-1]].find("parent").get("link"))
    path.reverse()
    out = []
    k, T_frame_link = -1, np.eye(4)
    for name in path:
        if name in joint_of:
            joint = joint_of[name]
            if joint.get("type") != "fixed":  # a moving joint starts the next frame of `link_frames`
                k, T_frame_link = k + 1, np.eye(4)
            else:
                T_frame_link = T_frame_link @ _element_pose(joint)
        el = links.get(name)
        if el is None:
            continue
        elements = el.findall("collision") or el.findall("visual")
        pieces, sources = [], []
        for item in elements:
            geom = item.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            try:
                made = _geometry_mesh(geom[0], urdf, package_paths)
            except (ValueError, OSError):  # a shape we cannot read is only not drawn
                made = None
            if made is None:
                continue
            mesh, source = made
            mesh.apply_transform(T_frame_link @ _element_pose(item))
            pieces.append(mesh)
            sources.append(source)
        if pieces:
            merged: Any = trimesh.util.concatenate(pieces)
            out.append(
                LinkShape(
                    name,
                    k,
                    np.asarray(merged.vertices, dtype=np.float64),
                    np.asarray(merged.faces, dtype=np.int64),
                    ", ".join(sorted(set(sources))),
                )
            )
    return tuple(out)


def capsule_mesh(
    a: Float[np.ndarray, "3"], b: Float[np.ndarray, "3"], radius: float
) -> tuple[Float[np.ndarray, "n_vertex 3"], Int[np.ndarray, "n_face 3"]]:
    """A capsule's triangles (vertices m, faces) around the segment a–b."""
    import trimesh

    axis = np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    else:
        mesh = trimesh.creation.capsule(height=length, radius=radius, count=(16, 16))
        z = axis / length
        mesh.apply_transform(trimesh.geometry.align_vectors([0.0, 0.0, 1.0], z))
    mesh.apply_translation(0.5 * (np.asarray(a) + np.asarray(b)))
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


@functools.partial(jax.jit, static_argnums=(0, 4))
def _capsule_gaps(mm: mtypes.MapModel, layout: mtypes.Layout, q, T_world_object, part: bool):
    """The map's gaps (`maps.reference.capsule_box_gaps`) of the capsules at q from the table or the part."""
    robot = mm.model.robot
    assert robot is not None
    a_root, b_root = robot.link_capsules(q[None])
    T_world_root = layout.T_world_root
    if part:
        a, b = ref.part_box_frame(mm, T_world_root, T_world_object, a_root, b_root)
        center, half = jnp.zeros(3, dtype=q.dtype), jnp.asarray(mm.partbox_half, dtype=q.dtype)
    else:
        R, p = T_world_root[:3, :3], T_world_root[:3, 3]
        a, b = a_root @ R.T + p[None, None, :], b_root @ R.T + p[None, None, :]
        center, half = ref.table_box(layout, mm)
    return ref.capsule_box_gaps(mm, a, b, center, half)[0]


# --------------------------------------------------------------------------------------------------
# Pictures of the maps (GUI images).


def code_rgb() -> Int[np.ndarray, "n_code 3"]:
    """uint8 RGB of every `rejected_by` code, the colours of the map pictures (`apps.map_picture.code_colours`)."""

    return np.round(255 * code_colours(len(mtypes.REJECTED_BY_NAMES))[:, :3]).astype(np.uint8)


def _reduce(codes: np.ndarray, size: int) -> np.ndarray:
    """(size, size) of a (n_theta, n_phi) code grid: a block shows its smallest code (feasible wins)."""
    out = codes
    for axis in (0, 1):
        n = out.shape[axis]
        idx = (np.arange(size) * n) // size
        out = np.minimum.reduceat(out, idx, axis=axis) if n >= size else np.take(out, idx, axis=axis)
    return out


def pair_image(
    codes: Int[np.ndarray, "n_theta n_phi"], cell: tuple[int, int] | None = None
) -> Int[np.ndarray, "h w 3"]:
    """One pair's map as an RGB image: ϑ to the right, φ upwards, the current cell boxed."""
    colours = code_rgb()
    n_theta, n_phi = codes.shape
    f = max(1, math.ceil(HEATMAP_MIN_PIXELS / max(n_theta, n_phi)))
    img = colours[np.minimum(codes, len(colours) - 1).T[::-1]]  # rows: φ from the top down
    img = np.repeat(np.repeat(img, f, axis=0), f, axis=1)
    if cell is not None:
        a, b = cell
        x0, y0 = a * f, (n_phi - 1 - b) * f
        img[y0 : y0 + f, :] = (img[y0 : y0 + f, :] * 0.6 + 255 * 0.4).astype(np.uint8)  # the row of φ
        img[:, x0 : x0 + f] = (img[:, x0 : x0 + f] * 0.6 + 255 * 0.4).astype(np.uint8)  # the column of ϑ
        r = max(f, 4)
        lo_x, hi_x = max(x0 - r, 0), min(x0 + f + r, img.shape[1])
        lo_y, hi_y = max(y0 - r, 0), min(y0 + f + r, img.shape[0])
        img[lo_y:hi_y, lo_x : lo_x + 2] = img[lo_y:hi_y, hi_x - 2 : hi_x] = 0
        img[lo_y : lo_y + 2, lo_x:hi_x] = img[hi_y - 2 : hi_y, lo_x:hi_x] = 0
    return img


def table_image(
    rejected_by: Int[np.ndarray, "n_grasp n_place n_theta n_phi"], selected: tuple[int, int] | None = None
) -> Int[np.ndarray, "h w 3"]:
    """The grasp–placement table as one RGB image: a thumbnail per pair (rows G_i, columns P_j)."""
    colours = code_rgb()
    n_grasp, n_place = rejected_by.shape[:2]
    t, gap = THUMB_PIXELS, 3
    img = np.full((n_grasp * (t + gap) + gap, n_place * (t + gap) + gap, 3), 255, dtype=np.uint8)
    for i in range(n_grasp):
        for j in range(n_place):
            y, x = gap + i * (t + gap), gap + j * (t + gap)
            thumb = colours[np.minimum(_reduce(rejected_by[i, j], t), len(colours) - 1).T[::-1]]
            img[y : y + t, x : x + t] = thumb
            if selected == (i, j):
                img[y - gap : y, x - gap : x + t + gap] = img[y + t : y + t + gap, x - gap : x + t + gap] = 0
                img[y - gap : y + t + gap, x - gap : x] = img[y - gap : y + t + gap, x + t : x + t + gap] = 0
    return img


def legend_html() -> str:
    """The colour of each `rejected_by` code, as HTML."""
    rgb = code_rgb()
    items = [
        f'<span style="display:inline-block;width:10px;height:10px;background:rgb({r},{g},{b});'
        f'border:1px solid #555;margin-right:3px"></span>{name}'
        for (r, g, b), name in zip(rgb.tolist(), mtypes.REJECTED_BY_NAMES, strict=True)
    ]
    return '<div style="font-size:0.75em;line-height:1.5">' + " &nbsp; ".join(items) + "</div>"


# --------------------------------------------------------------------------------------------------
# Maps and plan at a new table point, on the prepared model.


def prepare_at(prep: Prepared, table_point: Float[np.ndarray, "3"]) -> Prepared:
    """``prep`` with the table point H moved: the same model, map model and warm kernels (nothing cached).

    The pick-up and destination situations do not involve the table (the task file's contract), so
    their maps are kept; the regrasp map and the exact-angle rows are recomputed.
    """
    t0 = time.perf_counter()
    task = prep.model.task.with_overrides(table_point=np.asarray(table_point, dtype=np.float64))
    model = dataclasses.replace(prep.model, task=task)
    layout = mtypes.layout_of(model, prep.layout.table_point.dtype)
    fmap = compute_map(prep.mm, layout, task.n_theta, task.n_phi, progress=False)
    t1 = time.perf_counter()
    wanted = exact_rows_wanted(task)
    n_place = prep.mm.n_place
    ii = np.array([c for c, _ in wanted for _ in range(n_place)], dtype=np.int32)
    jj = np.array([j for _ in wanted for j in range(n_place)], dtype=np.int32)
    tt = np.array([a for _, a in wanted for _ in range(n_place)], dtype=np.float64)
    extra = compute_rows(prep.mm, layout, ii, jj, tt, fmap.phi, progress=False)
    seconds = {"map": t1 - t0, "rows": time.perf_counter() - t1}
    return Prepared(
        model, prep.mm, layout, fmap, False, extra, prep.start_situation, prep.goal_situation, seconds
    )


# --------------------------------------------------------------------------------------------------
# Plan playback.


@dataclass(frozen=True)
class Timeline:
    """A plan as poses over time: its motions (``regrasp-plan/2``) when it has them, else its configurations.

    ``t`` (n,) s; ``q`` (n, 6) rad; ``holding`` (n,) the grasp held (−1: none); ``opening`` (n,) m;
    ``T_world_object`` (n, 4, 4) the part where it rests (NaN: in the hand, or nowhere yet);
    ``T_object_flange`` (n_grasps, 4, 4) of the plan's grasps.
    """

    t: np.ndarray
    q: np.ndarray
    holding: np.ndarray
    opening: np.ndarray
    T_world_object: np.ndarray
    T_object_flange: np.ndarray
    labels: tuple[str, ...]
    from_motions: bool

    @property
    def duration(self) -> float:
        """s, the last time."""
        return float(self.t[-1])

    def index(self, t: float) -> int:
        """The sample at or just before time ``t``."""
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))

    def q_at(self, t: float) -> np.ndarray:
        """(6,) rad at time ``t``: interpolated along a motion, the configuration itself between steps."""
        k = self.index(t)
        if not self.from_motions or k + 1 >= len(self.t):
            return self.q[k]
        w = float(np.clip((t - self.t[k]) / max(self.t[k + 1] - self.t[k], 1e-12), 0.0, 1.0))
        return (1.0 - w) * self.q[k] + w * self.q[k + 1]


def plan_timeline(
    plan: Mapping[str, Any],
    world_flange: Callable[[np.ndarray], np.ndarray],
    T_world_pick: np.ndarray | None = None,
    T_world_destination: np.ndarray | None = None,
) -> Timeline | None:
    """The timeline of a solved plan JSON (``regrasp-plan/1`` to ``/4``); None for an unsolved one.

    ``world_flange(q)``: T_world_flange (4, 4) of q (6,), where a released part comes to rest.
    """
    if plan.get("status") != "solved":
        return None
    grasps = plan.get("grasps") or []
    T_of = np.array([np.asarray(g["T_object_flange"], dtype=np.float64) for g in grasps]).reshape(-1, 4, 4)
    widths = [float(g.get("width", 0.0)) for g in grasps]
    nan = np.full((4, 4), np.nan)
    rows: list[tuple[float, np.ndarray, int, float, np.ndarray, str]] = []
    motions = plan.get("motions")
    if motions:
        rest = T_world_pick if T_world_pick is not None else nan
        for m in motions:
            held = -1 if m.get("holding") is None else int(m["holding"])
            qs = np.asarray(m["q"], dtype=np.float64)
            opening = float(m.get("opening", widths[held] if held >= 0 else 0.0))
            for t, q in zip(m["t"], qs, strict=True):
                rows.append((float(t), q, held, opening, nan if held >= 0 else rest, str(m.get("kind", ""))))
            if held >= 0 and len(qs):  # released where the segment leaves it
                rest = world_flange(qs[-1]) @ np.linalg.inv(T_of[held])
    else:
        steps: list[tuple[np.ndarray, int, np.ndarray, str]] = []
        if plan.get("q_start") is not None and T_world_pick is not None:
            steps.append((np.asarray(plan["q_start"]), 0, T_world_pick, "pick-up"))
        for s, p in enumerate(plan.get("placements") or []):
            T_wo = np.asarray(p["T_world_object"], dtype=np.float64)
            steps.append(
                (np.asarray(p["q_place"]), s, T_wo, f"put down in P{p['class']} (G{grasps[s]['class']})")
            )
            steps.append(
                (np.asarray(p["q_pick"]), s + 1, T_wo, f"pick up again in G{grasps[s + 1]['class']}")
            )
        if plan.get("q_goal") is not None and T_world_destination is not None:
            steps.append((np.asarray(plan["q_goal"]), len(grasps) - 1, T_world_destination, "destination"))
        for n, (q, s, T_wo, label) in enumerate(steps):
            rows.append((n * STEP_SECONDS, q, s, widths[s] if s < len(widths) else 0.0, T_wo, label))
    if not rows:
        return None
    return Timeline(
        t=np.array([r[0] for r in rows]),
        q=np.array([r[1] for r in rows], dtype=np.float64),
        holding=np.array([r[2] for r in rows], dtype=np.int64),
        opening=np.array([r[3] for r in rows]),
        T_world_object=np.array([r[4] for r in rows]),
        T_object_flange=T_of,
        labels=tuple(r[5] for r in rows),
        from_motions=bool(motions),
    )


# --------------------------------------------------------------------------------------------------
# The server.


def _T(position: Any, wxyz: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = vtf.SO3(np.asarray(wxyz, dtype=np.float64)).as_matrix()
    T[:3, 3] = np.asarray(position, dtype=np.float64)
    return T


def _place(handle: Any, T: np.ndarray) -> None:
    handle.wxyz = vtf.SO3.from_matrix(T[:3, :3]).wxyz
    handle.position = T[:3, 3]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on at ``host`` now (the OS's choice)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def _set_value(handle: Any, value: Any) -> None:
    """Set a GUI input's value (its on_update callbacks see ``client is None``)."""
    handle.value = value


def _restyle(handle: Any, rgb: tuple[int, int, int], opacity: float | None = None) -> None:
    """Set a scene node's colour (and opacity) only when they change: a new page replays every message."""
    if tuple(handle.color) != rgb:
        handle.color = rgb
    if opacity is not None and handle.opacity != opacity:
        handle.opacity = opacity


def _load(task: Task | Prepared | str | Path, resolution: Any, **options: Any) -> Prepared:
    what = "explorer sessions (its plans follow H live)"
    if isinstance(task, Prepared):
        assert task.model.robot is not None
        task.model.robot.require_six_joints(what)
        return task
    if not isinstance(task, Task):
        task = load_task(task)
    require_six_joint_arm(task.robot_source, what)
    if resolution is not None:
        task = task.with_overrides(resolution=resolution)
    return prepare(task, **options)


class Explorer:
    """A viser server showing one task: the cell in 3D, the grasp–placement table, the table point, the plan.

    ``task``: a task, a task file, or what `planning.pipeline.prepare` returned; ``resolution``
    (n_theta, n_phi) overrides the task's; ``cache_dir``/``use_cache``/``progress`` go to `prepare`.
    Every control of the page is a method here (``set_pair``, ``set_angles``, ``set_branch``,
    ``set_table_point``, ``set_plan_time``, ``play``); ``cell``, ``update``, ``solution`` and
    ``scene_T_world_flange`` read back what the page shows. Binds ``host`` (localhost by default);
    ``port=0`` takes a free port.
    """

    def __init__(
        self,
        task: Task | Prepared | str | Path,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        resolution: tuple[int, int] | str | None = None,
        cache_dir: Path | None = None,
        use_cache: bool = True,
        progress: bool = False,
    ) -> None:
        t0 = time.perf_counter()
        prep = _load(task, resolution, cache_dir=cache_dir, use_cache=use_cache, progress=progress)
        robot = prep.model.robot
        if robot is None:
            raise RegraspInputError("the explorer needs a model loaded with its robot")
        self.robot: Robot = robot
        self.prep = prep
        self.T_world_root = np.asarray(prep.model.task.T_world_root, dtype=np.float64)
        self._lock = threading.RLock()
        self._frames = jax.jit(robot.link_frames)
        self.solution: Solution = solve(prep)
        self.update = self._update_of(self.solution, {"total": time.perf_counter() - t0})
        if prep.from_cache:  # the map came from the disk: compile its kernels now, not at the first move
            prepare_at(prep, prep.fmap.table_point)
        self.timeline: Timeline | None = None
        self.plan_time = 0.0
        self.showing = "cell"  # or "plan": what the arm is posed at
        self._branch_choice: int | None = None
        self._pending: np.ndarray | None = None
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._playing = threading.Event()
        self.last_error = ""

        if port == 0:
            port = free_port(host)
        # viser prints its address box whatever `verbose` says; the command line prints its own
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.shapes = link_shapes(robot, [Path(p) for p in prep.model.task.package_paths])
        i, j, a, b = self._best_cell()
        self.cell = self._cell_view(i, j, a, b)
        self._build_scene()
        self._build_gui()
        self.set_pair(i, j, cell=(a, b))
        self._reset_plan()
        self._worker = threading.Thread(target=self._table_point_worker, name="regrasp-explore", daemon=True)
        self._worker.start()
        self._player = threading.Thread(target=self._playback_worker, name="regrasp-playback", daemon=True)
        self._player.start()

    # ---- addresses ---------------------------------------------------------------------------

    @property
    def host(self) -> str:
        """The address the server binds."""
        return self.server.get_host()

    @property
    def port(self) -> int:
        """The port it serves (viser takes the next free one when the one asked for is taken)."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """http://HOST:PORT of the page."""
        return f"http://{self.host}:{self.port}"

    def tunnel_hint(self) -> str:
        """How to reach a localhost server from another machine: an SSH tunnel."""
        import socket

        p = self.port
        return (
            f"from another machine: ssh -L {p}:localhost:{p} {socket.gethostname()}, "
            f"then open http://localhost:{p}"
        )

    def show(self, height: int = 560) -> Any:
        """The live page in a notebook cell (an IFrame on ``url``); returns the IFrame."""
        from IPython.display import IFrame, display

        frame = IFrame(self.url, width="100%", height=height)
        display(frame)
        return frame

    def stop(self) -> None:
        """Stop playback, the recompute worker and the server."""
        self._closing.set()
        self._playing.clear()
        self._wake.set()
        with contextlib.redirect_stdout(io.StringIO()):  # viser says "Server stopped" on stdout
            self.server.stop()

    def __enter__(self) -> Explorer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- scene -------------------------------------------------------------------------------

    def _build_scene(self) -> None:
        scene, task, model = self.server.scene, self.prep.model.task, self.prep.model
        part_mesh: Any = model.geometry.mesh  # a trimesh.Trimesh
        H = np.asarray(task.table.point, dtype=np.float64)
        base = self.T_world_root[:3, 3]
        mid = 0.5 * (base + H)
        self.server.initial_camera.position = (mid[0] + 0.85, mid[1] - 1.3, 1.0)
        self.server.initial_camera.look_at = (mid[0], mid[1], 0.32)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        scene.add_grid(
            "/floor", width=3.0, height=3.0, cell_size=0.1, section_size=0.5, position=(*base[:2], 0.0)
        )
        scene.add_frame("/world", axes_length=0.15, axes_radius=0.004)
        self._draw_table()
        self._gizmo = scene.add_transform_controls(
            "/table_point", scale=0.18, disable_rotations=True, position=H, depth_test=False
        )
        self._gizmo.on_update(self._on_gizmo)
        for label, situation in (("pick", task.start.pick), ("destination", task.goal.place)):
            if situation is None:
                continue
            for k, box in enumerate(situation.obstacles):
                T = np.asarray(box.T_world_box, dtype=np.float64)
                obstacle = scene.add_box(
                    f"/situations/{label}/obstacle_{k}",
                    color=OBSTACLE_RGB,
                    dimensions=tuple(box.size),
                    opacity=0.45,
                )
                _place(obstacle, T)
            ghost = scene.add_mesh_simple(
                f"/situations/{label}/part",
                part_mesh.vertices,
                part_mesh.faces,
                color=GHOST_PART_RGB,
                opacity=0.6,
            )
            _place(ghost, np.asarray(situation.T_world_object, dtype=np.float64))
            scene.add_label(
                f"/situations/{label}/label",
                label,
                position=np.asarray(situation.T_world_object)[:3, 3] + [0, 0, 0.1],
            )
        verts, faces = part_mesh.vertices, part_mesh.faces
        self._part = scene.add_mesh_simple("/part", verts, faces, color=PART_RGB)
        self._links = [
            scene.add_mesh_simple(
                f"/arm/links/{s.link}", s.vertices, s.faces, color=ARM_RGB, flat_shading=False
            )
            for s in self.shapes
        ]
        r = self.robot
        self._capsule_nodes = []
        for c in range(r.n_capsule):
            v, f = capsule_mesh(r.capsule_a_local[c], r.capsule_b_local[c], float(r.capsule_radii[c]))
            self._capsule_nodes.append(
                scene.add_mesh_simple(
                    f"/arm/capsules/{c}_{r.capsule_links[c]}",
                    v,
                    f,
                    color=CAPSULE_RGB,
                    opacity=0.35,
                    visible=False,
                )
            )
        self._hand = []
        for gbox in model.gripper.boxes:
            rgb = FINGER_RGB if gbox.name.startswith("finger") else PALM_RGB
            dims = tuple(2.0 * np.asarray(gbox.half_extents, dtype=np.float64))
            self._hand.append((gbox, scene.add_box(f"/hand/{gbox.name}", color=rgb, dimensions=dims)))
        self._flange = scene.add_frame("/flange", axes_length=0.06, axes_radius=0.003)

    def _draw_table(self) -> None:
        table = self.prep.model.task.table
        H = np.asarray(table.point, dtype=np.float64)
        size = np.asarray(table.size, dtype=np.float64)
        center = np.asarray(table.center, dtype=np.float64)
        self._table = self.server.scene.add_box(
            "/table",
            color=TABLE_RGB,
            dimensions=(size[0], size[1], H[2]),
            opacity=0.9,
            position=(center[0], center[1], 0.5 * H[2]),
        )
        self.server.scene.add_icosphere("/table_point_marker", radius=0.008, color=H_RGB, position=H)

    def _pose_scene(
        self,
        q: np.ndarray,
        T_world_object: np.ndarray | None,
        opening: float,
        offending: set[str] | None = None,
    ) -> None:
        """The arm at q, the hand at FK(q) open to ``opening`` m, the part at ``T_world_object`` (None: hidden)."""
        frames = self.T_world_root @ np.asarray(
            self._frames(np.asarray(q, dtype=np.float32)), dtype=np.float64
        )
        T_world_flange = frames[-1]
        offending = offending or set()
        with self.server.atomic():
            for shape, node in zip(self.shapes, self._links, strict=True):
                _place(node, self.T_world_root if shape.frame < 0 else frames[shape.frame])
                hit = "ik" in offending or f"link:{shape.link}" in offending
                _restyle(node, OFFENDING_RGB if hit else ARM_RGB, 0.55 if "ik" in offending else 1.0)
            for c, node in enumerate(self._capsule_nodes):
                k = int(self.robot.capsule_frame[c])
                _place(node, self.T_world_root if k < 0 else frames[k])
                _restyle(node, OFFENDING_RGB if f"capsule:{c}" in offending else CAPSULE_RGB)
            hand_k = np.asarray(self.prep.model.gripper.hand_k, dtype=np.float64)
            for gbox, hand_node in self._hand:
                T_fb = np.asarray(gbox.T_flange_box, dtype=np.float64).copy()
                T_fb[:3, 3] += {"finger+": 0.5, "finger-": -0.5}.get(gbox.name, 0.0) * opening * hand_k
                _place(hand_node, T_world_flange @ T_fb)
                rgb = FINGER_RGB if gbox.name.startswith("finger") else PALM_RGB
                _restyle(hand_node, OFFENDING_RGB if "hand" in offending else rgb)
            _place(self._flange, T_world_flange)
            if T_world_object is None or not np.all(np.isfinite(T_world_object)):
                self._part.visible = False
            else:
                self._part.visible = True
                _place(self._part, T_world_object)

    def scene_T_world_flange(self) -> Float[np.ndarray, "4 4"]:
        """The flange pose the scene shows now (read back from its scene node)."""
        return _T(self._flange.position, self._flange.wxyz)

    def scene_part_pose(self) -> Float[np.ndarray, "4 4"] | None:
        """The pose of the part the scene shows in the hand or on the table (None: hidden)."""
        return _T(self._part.position, self._part.wxyz) if self._part.visible else None

    def scene_table_box(self) -> tuple[Float[np.ndarray, "3"], Float[np.ndarray, "3"]]:
        """The table the scene shows: its centre and full edge lengths, m."""
        return np.asarray(self._table.position, dtype=np.float64), np.asarray(
            self._table.dimensions, dtype=np.float64
        )

    @property
    def summary(self) -> str:
        """The page's headline: H, the plan's status and regrasps, the feasible fraction."""
        return str(self._summary.content)

    def scene_link_poses(self) -> dict[str, Float[np.ndarray, "4 4"]]:
        """World pose of every drawn link's frame, read back from the scene."""
        return {s.link: _T(n.position, n.wxyz) for s, n in zip(self.shapes, self._links, strict=True)}

    # ---- GUI ---------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui, fmap, model = self.server.gui, self.prep.fmap, self.prep.model
        n_grasp, n_place, n_theta, n_phi = fmap.shape
        task = model.task
        name = task.file.name if task.file is not None else "task"
        gui.configure_theme(control_width="large")
        self._summary = gui.add_markdown(f"**{name}**")
        self._status = gui.add_markdown("")
        with gui.add_folder("Grasp–placement table"):
            self._table_img = gui.add_image(table_image(fmap.rejected_by), label="G_i (rows) × P_j (columns)")
            self._grasp_dd = gui.add_dropdown(
                "grasp", [f"G{i} {model.grasps.kinds[i]}" for i in range(n_grasp)] or ["(none)"]
            )
            self._place_dd = gui.add_dropdown("placement", [f"P{j}" for j in range(n_place)] or ["(none)"])
            self._pair_img = gui.add_image(
                pair_image(np.zeros((n_theta, n_phi), np.uint8)), label="ϑ → , φ ↑"
            )
            gui.add_html(legend_html())
            self._theta_sl = gui.add_slider("ϑ (deg)", 0.0, 360.0 - 360.0 / n_theta, 360.0 / n_theta, 0.0)
            self._phi_sl = gui.add_slider("φ (deg)", 0.0, 360.0 - 360.0 / n_phi, 360.0 / n_phi, 0.0)
            self._branch_dd = gui.add_dropdown("IK branch", ["map's", *[str(k) for k in range(8)]])
            self._best_btn = gui.add_button("widest feasible cell of this pair")
            self._verdict = gui.add_markdown("")
        with gui.add_folder("Table point H"):
            H = np.asarray(task.table.point, dtype=np.float64)
            lo = H - H_SLIDER_HALF_RANGE
            self._h_sl = [
                gui.add_slider(
                    axis,
                    float(lo[k]) if k < 2 else 0.02,
                    float(H[k] + H_SLIDER_HALF_RANGE),
                    H_SLIDER_STEP,
                    float(H[k]),
                )
                for k, axis in enumerate(("x (m)", "y (m)", "z (m)"))
            ]
            self._timing = gui.add_markdown("")
        with gui.add_folder("Plan"):
            self._plan_md = gui.add_markdown("")
            self._time_sl = gui.add_slider("time (s)", 0.0, 1.0, 0.01, 0.0)
            self._play_btn = gui.add_button("play / pause")
            self._step_md = gui.add_markdown("")
        with gui.add_folder("View"):
            self._capsules_cb = gui.add_checkbox("collision capsules", False)
            self._links_cb = gui.add_checkbox("robot links", True)
            self._situations_cb = gui.add_checkbox("pick-up and destination", True)

        def guarded(fn: Callable[[Any], object]) -> Callable[[Any], None]:
            def cb(event: Any) -> None:
                if event.client is None:  # set from Python: the API call already did the work
                    return
                try:
                    fn(event.target.value)
                    self._say("")
                except RegraspInputError as e:
                    self._say(f"⚠ {e}")

            return cb

        self._grasp_dd.on_update(guarded(lambda v: self.set_pair(int(v.split()[0][1:]), self.cell.place)))
        self._place_dd.on_update(guarded(lambda v: self.set_pair(self.cell.grasp, int(v[1:]))))
        self._theta_sl.on_update(guarded(lambda v: self.set_cell(round(v / (360.0 / n_theta)), self.cell.b)))
        self._phi_sl.on_update(guarded(lambda v: self.set_cell(self.cell.a, round(v / (360.0 / n_phi)))))
        self._branch_dd.on_update(guarded(lambda v: self.set_branch(None if v == "map's" else int(v))))
        self._time_sl.on_update(guarded(lambda v: self.set_plan_time(float(v))))
        for sl in self._h_sl:
            sl.on_update(
                guarded(lambda v: self._request(np.array([s.value for s in self._h_sl], dtype=float)))
            )

        @self._best_btn.on_click
        def _(event: Any) -> None:
            i, j = self.cell.grasp, self.cell.place
            a, b = self._widest_cell(i, j)
            self.set_cell(a, b)

        @self._play_btn.on_click
        def _(event: Any) -> None:
            self.pause() if self._playing.is_set() else self.play()

        @self._capsules_cb.on_update
        def _(event: Any) -> None:
            for node in self._capsule_nodes:
                node.visible = bool(self._capsules_cb.value)

        @self._links_cb.on_update
        def _(event: Any) -> None:
            for node in self._links:
                node.visible = bool(self._links_cb.value)

        @self._situations_cb.on_update
        def _(event: Any) -> None:
            task = self.prep.model.task
            for label, sit in (("pick", task.start.pick), ("destination", task.goal.place)):
                if sit is None:
                    continue
                for k in range(len(sit.obstacles)):
                    self._set_visible(f"/situations/{label}/obstacle_{k}")
                for leaf in ("part", "label"):
                    self._set_visible(f"/situations/{label}/{leaf}")

        self._show_update()

    def set_capsules(self, visible: bool) -> None:
        """Show or hide the arm's collision capsules (the model the maps check)."""
        _set_value(self._capsules_cb, bool(visible))
        for node in self._capsule_nodes:
            node.visible = bool(visible)

    def _set_visible(self, name: str) -> None:
        handle = self.server.scene.get_handle_by_name(name)
        if handle is not None:
            handle.visible = bool(self._situations_cb.value)

    def _say(self, text: str) -> None:
        self.last_error = text
        self._status.content = text

    def _show_update(self) -> None:
        u, plan = self.update, self.solution.plan
        H = ", ".join(f"{v:.3f}" for v in u.table_point)
        if u.status == "solved":
            head = f"**{u.regrasps} regrasp{'s' if u.regrasps != 1 else ''}** (solved)"
        else:
            head = f"**infeasible**: {plan.diagnosis}"
        self._summary.content = f"H = ({H}) m · {head} · {100 * u.feasible_fraction:.1f} % of cells feasible"
        self._timing.content = " · ".join(f"{k} {v:.3f} s" for k, v in u.seconds.items())
        for sl, v in zip(self._h_sl, u.table_point, strict=True):
            _set_value(sl, float(v))
        self._gizmo.position = u.table_point
        self._table_img.image = table_image(self.prep.fmap.rejected_by, (self.cell.grasp, self.cell.place))

    # ---- the cell ----------------------------------------------------------------------------

    def _best_cell(self) -> tuple[int, int, int, int]:
        grid = self.prep.fmap.grid
        if grid.size == 0:
            return 0, 0, 0, 0
        i, j = np.unravel_index(int(np.argmax(grid.mean(axis=(2, 3)))), grid.shape[:2])
        a, b = self._widest_cell(int(i), int(j))
        return int(i), int(j), a, b

    def _widest_cell(self, i: int, j: int) -> tuple[int, int]:
        """The middle of the longest circular run of feasible φ, in the ϑ row with the most feasible cells."""
        grid = self.prep.fmap.grid[i, j]
        a = int(np.argmax(grid.sum(axis=1)))
        row = grid[a]
        if not row.any():
            return self.cell.a if hasattr(self, "cell") else 0, self.cell.b if hasattr(self, "cell") else 0
        if row.all():
            return a, 0
        start = int(np.argmin(row))  # a rejected cell: runs do not wrap across it
        rolled = np.roll(row, -start)
        best, best_len, run_start = 0, 0, 0
        for k, ok in enumerate([*rolled, False]):
            if not ok:
                if k - run_start > best_len:
                    best, best_len = run_start, k - run_start
                run_start = k + 1
        return a, int((start + best + best_len // 2) % len(row))

    def _cell_view(self, i: int, j: int, a: int, b: int) -> CellView:
        fmap, mm = self.prep.fmap, self.prep.mm
        theta, phi = float(fmap.theta[a]), float(fmap.phi[b])
        code = int(fmap.rejected_by[i, j, a, b])
        m = cell_margins(mm, self.prep.layout, i, j, theta, phi)
        ik, arm_table, arm_part = m["ik"], m["arm_table"], m["arm_part"]
        q_all = np.asarray(m["q"], dtype=np.float64)
        if self._branch_choice is not None:
            k = int(self._branch_choice)
        elif code == 0 and fmap.branch[i, j, a, b] >= 0:
            k = int(fmap.branch[i, j, a, b])
        else:
            k = int(np.argmax(ik > 0)) if np.any(ik > 0) else 0
        if code in (mtypes.HAND_OBJECT, mtypes.CONTACT_AREA):
            branch_code = code
        elif float(m["hand_table"]) <= 0:
            branch_code = mtypes.HAND_TABLE
        elif ik[k] <= 0:
            branch_code = mtypes.IK
        elif arm_table[k] <= 0:
            branch_code = mtypes.ARM_TABLE
        elif arm_part[k] <= 0:
            branch_code = mtypes.ARM_PART
        else:
            branch_code = 0
        T_world_flange = fmap.T_world_object[j, b] @ fmap.T_object_flange[i, a]
        return CellView(i, j, a, b, theta, phi, code, k, branch_code, q_all[k], T_world_flange)

    def _offending(self, cell: CellView) -> set[str]:
        """What to colour red: the hand, the arm's links in the table, or the whole arm (no IK)."""
        code = cell.branch_code if cell.code == 0 or self._branch_choice is not None else cell.code
        if code in (mtypes.HAND_OBJECT, mtypes.CONTACT_AREA, mtypes.HAND_TABLE, mtypes.HAND_OBSTACLE):
            return {"hand"}
        if code == mtypes.IK:
            return {"ik"}
        if code in (mtypes.ARM_TABLE, mtypes.ARM_PART) and self.robot.n_capsule:
            gaps = np.asarray(self._capsule_gaps(cell, code == mtypes.ARM_PART))
            hit = np.flatnonzero(gaps <= self.prep.mm.clearance)
            out = {f"capsule:{c}" for c in hit} | {f"link:{self.robot.capsule_links[c]}" for c in hit}
            return out or {"arm"}
        return set()

    def _capsule_gaps(self, cell: CellView, part: bool) -> np.ndarray:
        """(n_capsule,) m: the map's own gap of each capsule at the cell's q from the table or the part."""
        dtype = self.prep.layout.table_point.dtype
        T_wo = np.asarray(self.prep.fmap.T_world_object[cell.place, cell.b], dtype=dtype)
        return np.asarray(
            _capsule_gaps(self.prep.mm, self.prep.layout, np.asarray(cell.q, dtype=dtype), T_wo, part)
        )

    def _pose_cell(self) -> None:
        cell = self.cell
        fmap = self.prep.fmap
        self.showing = "cell"
        if np.all(np.isfinite(cell.q)):
            T_wo = fmap.T_world_object[cell.place, cell.b]
            self._pose_scene(cell.q, T_wo, float(fmap.widths[cell.grasp]), self._offending(cell))
        self._pair_img.image = pair_image(fmap.rejected_by[cell.grasp, cell.place], (cell.a, cell.b))
        verdict = "**feasible**" if cell.code == 0 else f"rejected by **{cell.verdict}**"
        branch = f"branch {cell.branch}: {cell.branch_verdict}"
        self._verdict.content = (
            f"G{cell.grasp} × P{cell.place}, ϑ = {math.degrees(cell.theta):.1f}°, "
            f"φ = {math.degrees(cell.phi):.1f}°: {verdict} · {branch}"
        )
        _set_value(self._theta_sl, math.degrees(cell.theta))
        _set_value(self._phi_sl, math.degrees(cell.phi))

    def set_pair(self, grasp: int, place: int, *, cell: tuple[int, int] | None = None) -> CellView:
        """Show pair (G_grasp, P_place): its heatmap, and the arm at its cell (a, b) (default: the current)."""
        n_grasp, n_place, n_theta, n_phi = self.prep.fmap.shape
        if not (0 <= grasp < n_grasp and 0 <= place < n_place):
            raise RegraspInputError(
                f"pair ({grasp}, {place}): there are {n_grasp} grasp and {n_place} placement classes"
            )
        with self._lock:
            a, b = cell if cell is not None else (self.cell.a, self.cell.b)
            self.cell = self._cell_view(grasp, place, a % n_theta, b % n_phi)
            _set_value(self._grasp_dd, self._grasp_dd.options[grasp])
            _set_value(self._place_dd, self._place_dd.options[place])
            self._table_img.image = table_image(self.prep.fmap.rejected_by, (grasp, place))
            self._pose_cell()
            return self.cell

    def set_cell(self, a: int, b: int) -> CellView:
        """Pose the arm at grid cell (ϑ_a, φ_b) of the current pair (indices wrap)."""
        _, _, n_theta, n_phi = self.prep.fmap.shape
        with self._lock:
            self.cell = self._cell_view(self.cell.grasp, self.cell.place, int(a) % n_theta, int(b) % n_phi)
            self._pose_cell()
            return self.cell

    def set_angles(self, theta: float, phi: float) -> CellView:
        """Pose the arm at the grid cell nearest (ϑ, φ) rad."""
        _, _, n_theta, n_phi = self.prep.fmap.shape
        a = round(float(theta) / (2 * math.pi) * n_theta)
        b = round(float(phi) / (2 * math.pi) * n_phi)
        return self.set_cell(a, b)

    def set_branch(self, branch: int | None) -> CellView:
        """Show IK branch ``branch`` (0..7), or None: the map's branch (the first valid one elsewhere)."""
        if branch is not None and not 0 <= int(branch) < 8:
            raise RegraspInputError(f"IK branch {branch}: branches are 0..7")
        with self._lock:
            self._branch_choice = None if branch is None else int(branch)
            _set_value(self._branch_dd, "map's" if branch is None else str(int(branch)))
            return self.set_cell(self.cell.a, self.cell.b)

    # ---- the table point ---------------------------------------------------------------------

    def _update_of(self, solution: Solution, seconds: dict[str, float]) -> Update:
        plan, fmap = solution.plan, solution.prepared.fmap
        return Update(
            table_point=np.asarray(solution.prepared.model.task.table.point, dtype=np.float64),
            status=str(plan.status),
            regrasps=plan.regrasps,
            feasible_fraction=float(fmap.grid.mean()) if fmap.grid.size else 0.0,
            seconds=seconds,
        )

    def set_table_point(self, table_point: Float[np.ndarray, "3"] | Sequence[float]) -> Update:
        """Move H (m): recompute the maps (warm kernels), re-solve and verify the plan, redraw; the timings."""
        t0 = time.perf_counter()
        H = np.asarray(table_point, dtype=np.float64).reshape(3)
        with self._lock:
            self.pause()
            prep = prepare_at(self.prep, H)
            solution = solve(prep)
            self.prep, self.solution = prep, solution
            t1 = time.perf_counter()
            self._draw_table()
            self.cell = self._cell_view(self.cell.grasp, self.cell.place, self.cell.a, self.cell.b)
            self._pose_cell()
            self._reset_plan()
            seconds = {
                "map": prep.seconds["map"],
                "rows": prep.seconds["rows"],
                "search": prep.seconds.get("search", 0.0),
                "plan": prep.seconds.get("plan", 0.0),
                "scene": time.perf_counter() - t1,
            }
            seconds["total"] = time.perf_counter() - t0
            self.update = self._update_of(solution, seconds)
            self._show_update()
            return self.update

    def _request(self, H: np.ndarray) -> None:
        """Ask the worker for H (a drag sends many: only the latest is computed)."""
        self._pending = H
        self._wake.set()

    def _on_gizmo(self, event: Any) -> None:
        if event.client is None:
            return
        H = np.asarray(event.target.position, dtype=np.float64)
        self.server.scene.add_icosphere("/table_point_marker", radius=0.008, color=H_RGB, position=H)
        if getattr(event, "phase", "end") == "end":
            self._request(H)

    def _table_point_worker(self) -> None:
        while not self._closing.is_set():
            self._wake.wait()
            self._wake.clear()
            H, self._pending = self._pending, None
            if H is None or self._closing.is_set():
                continue
            try:
                self.set_table_point(H)
                self._say("")
            except RegraspInputError as e:
                self._say(f"⚠ {e}")
                self._show_update()

    # ---- the plan ----------------------------------------------------------------------------

    def world_flange(self, q: Float[np.ndarray, "6"]) -> Float[np.ndarray, "4 4"]:
        """T_world_flange (4, 4) of joint vector q (6,) rad."""
        return self.T_world_root @ np.asarray(
            self.robot.fk(np.asarray(q, dtype=np.float32)), dtype=np.float64
        )

    def _reset_plan(self) -> None:
        task = self.prep.model.task
        pick = (
            None if task.start.pick is None else np.asarray(task.start.pick.T_world_object, dtype=np.float64)
        )
        dest = (
            None if task.goal.place is None else np.asarray(task.goal.place.T_world_object, dtype=np.float64)
        )
        self.timeline = plan_timeline(self.solution.plan.to_json(), self.world_flange, pick, dest)
        self.plan_time = 0.0
        tl = self.timeline
        if tl is None:
            self._plan_md.content = "no plan at this table point"
            self._time_sl.disabled = True
            return
        kind = "motions" if tl.from_motions else f"{len(tl.t)} configurations"
        self._plan_md.content = f"{self.update.regrasps} regrasp(s); playback of its {kind}"
        self._time_sl.disabled = False
        self._time_sl.max = max(tl.duration, 1e-3)
        self._time_sl.step = 0.01 if tl.from_motions else STEP_SECONDS
        _set_value(self._time_sl, 0.0)

    def load_plan(self, plan: Mapping[str, Any]) -> Timeline | None:
        """Play back another plan JSON of this task (e.g. one written by ``regrasp plan --motions``).

        `RegraspInputError` for a schema this version does not read or a plan of another joint count.
        """
        schema = plan.get("schema")
        if schema not in PLAN_SCHEMAS:
            raise RegraspInputError(
                f"the plan file's schema {schema!r} is not one this version reads ({', '.join(PLAN_SCHEMAS)})",
                fix="pass a plan written by `regrasp plan` for this task",
            )
        robot = self.prep.model.robot
        assert robot is not None
        n = int(plan.get("n_joints", SIX_JOINTS))
        if n != robot.n_joints:
            raise RegraspInputError(
                f"the plan file is a {schema} of a {n}-joint arm; this task's arm has {robot.n_joints} joints",
                fix="pass a plan written by `regrasp plan` for this task",
            )
        task = self.prep.model.task
        pick = (
            None if task.start.pick is None else np.asarray(task.start.pick.T_world_object, dtype=np.float64)
        )
        dest = (
            None if task.goal.place is None else np.asarray(task.goal.place.T_world_object, dtype=np.float64)
        )
        with self._lock:
            self.timeline = plan_timeline(plan, self.world_flange, pick, dest)
            if self.timeline is not None:
                self._time_sl.max = max(self.timeline.duration, 1e-3)
                self._time_sl.step = 0.01 if self.timeline.from_motions else STEP_SECONDS
            self.set_plan_time(0.0)
            return self.timeline

    def set_plan_time(self, t: float) -> int | None:
        """Pose the scene at time ``t`` s of the plan's timeline; the sample index (None: no plan)."""
        with self._lock:
            tl = self.timeline
            if tl is None:
                return None
            self.plan_time = float(np.clip(t, 0.0, tl.duration))
            k = tl.index(self.plan_time)
            q = tl.q_at(self.plan_time)
            held = int(tl.holding[k])
            T_wo = (
                self.world_flange(q) @ np.linalg.inv(tl.T_object_flange[held])
                if held >= 0 and not np.all(np.isfinite(tl.T_world_object[k]))
                else tl.T_world_object[k]
            )
            self.showing = "plan"
            self._pose_scene(q, T_wo, float(tl.opening[k]))
            _set_value(self._time_sl, self.plan_time)
            self._step_md.content = f"t = {self.plan_time:.2f} s: {tl.labels[k]}"
            return k

    def play(self) -> None:
        """Play the plan from where it is (from the start when at its end)."""
        if self.timeline is None:
            return
        if self.plan_time >= self.timeline.duration:
            self.set_plan_time(0.0)
        self._playing.set()

    def pause(self) -> None:
        """Stop the playback where it is."""
        self._playing.clear()

    @property
    def playing(self) -> bool:
        """Whether the plan is playing."""
        return self._playing.is_set()

    def _playback_worker(self) -> None:
        dt = 1.0 / PLAYBACK_FPS
        while not self._closing.is_set():
            if not self._playing.wait(timeout=0.2):
                continue
            tl = self.timeline
            if tl is None:
                self._playing.clear()
                continue
            # configurations hold for STEP_SECONDS each; motions play in their own time
            self.set_plan_time(self.plan_time + dt)
            if self.plan_time >= tl.duration:
                self._playing.clear()
            time.sleep(dt)
