"""The animation of a ``regrasp-plan/2``: the arm, hand and part moving along the motions, step names on the frames.

Drawn with matplotlib (3D, off-screen) and written as a GIF by Pillow: the arm as its link capsules'
axes (thick lines), the hand boxes and the table and obstacle boxes as wire frames, the part as its
triangles, rigidly with the flange while held (``T_world_object = FK(q) · inv(T_object_flange)``) and
where it was released otherwise. Frames are taken every ``FRAME_DT`` seconds of the trajectory, so the
animation plays at the robot's own speed times ``SPEEDUP``.

The view never moves, so the axes, the table and the obstacles are drawn once; each frame restores
that background and draws only what moves over it (``blit``), in the order a full draw uses
(``computed_zorder`` off, the moving artists above), so a frame equals the figure drawn whole
(`tests/test_animate.py`). That makes a frame about ten times cheaper to draw.
"""

from __future__ import annotations

import io
import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from PIL import Image

from regrasp_jax.files import atomic_write_bytes
from regrasp_jax.model import Model

FRAME_DT = 0.5  # s of trajectory per frame (the demo writes its animation: few frames)
SPEEDUP = 3.0  # the GIF plays this many times faster than the robot moves
MOVING_ZORDER = 3  # above the static boxes' lines (2) in a full draw too
FRAME_DPI = 72  # the GIF's resolution: 460 x 388 pixels
_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if bin(a ^ b).count("1") == 1]
_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _box_segments(T: np.ndarray, half: np.ndarray) -> list[np.ndarray]:
    """The 12 edges (2, 3) of the box of half extents ``half`` at pose ``T`` (4, 4)."""
    corners = (_SIGNS * half) @ T[:3, :3].T + T[:3, 3]
    return [corners[[a, b]] for a, b in _EDGES]


def frame_samples(data: dict[str, Any]) -> list[tuple[int, np.ndarray]]:
    """(motion index, q) of each frame: every FRAME_DT s, and each motion's last sample."""
    out = []
    for k, m in enumerate(data["motions"]):
        t, q = np.asarray(m["t"]), np.asarray(m["q"])
        times = np.arange(t[0], t[-1], FRAME_DT)
        for tt in times:
            out.append((k, np.array([np.interp(tt, t, q[:, j]) for j in range(q.shape[1])])))
        out.append((k, q[-1]))
    return out


def motion_labels(data: dict[str, Any]) -> list[str]:
    """The name of every motion: the plan's own (``info.motion_labels``), else its kind and hold."""
    labels = (data.get("info") or {}).get("motion_labels")
    if labels and len(labels) == len(data["motions"]):
        return [str(x) for x in labels]
    return [
        f"{m['kind']}" + (f" holding grasp {m['holding']}" if m.get("holding") is not None else "")
        for m in data["motions"]
    ]


def write_animation(data: dict[str, Any], model: Model, path: Path) -> tuple[Path, Path]:
    """Write the GIF of a plan/2 (dict) at ``path`` and one frame beside it (PNG); the two paths."""
    frames, fig, draw = animation_frames(data, model)
    pictures = [Image.fromarray(frame).convert("RGB") for frame in frames]
    buffer = io.BytesIO()
    fps = max(1, round(SPEEDUP / FRAME_DT))
    pictures[0].save(
        buffer, format="GIF", save_all=True, append_images=pictures[1:], duration=int(1000 / fps), loop=0
    )
    path = Path(path)
    atomic_write_bytes(path, buffer.getvalue())
    # one frame with the part in the hand, for the README and a quick look
    draw(_transfer_frame(data))
    frame = path.with_name(path.stem + "_frame.png")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    atomic_write_bytes(frame, buffer.getvalue())
    plt.close(fig)
    return path, frame


def _transfer_frame(data: dict[str, Any]) -> int:
    """The frame in the middle of the first transfer motion (the part in the hand)."""
    frames = frame_samples(data)
    pick = next((i for i, (k, _) in enumerate(frames) if data["motions"][k]["kind"] == "transfer"), 0)
    return pick + sum(1 for k, _ in frames if k == frames[pick][0]) // 2


def animation_frames(
    data: dict[str, Any], model: Model, *, blit: bool = True
) -> tuple[list[np.ndarray], Any, Callable[[int], list]]:
    """The RGBA frames (H, W, 4) of a plan/2's animation at ``FRAME_DPI``, the figure and its ``draw(i)``.

    ``blit=False`` draws every frame whole (the reference the blitted frames are tested against).
    """
    robot = model.robot
    assert robot is not None
    T_world_root = np.asarray(model.task.T_world_root, dtype=np.float64)
    task = data["task"]
    H = np.asarray(task["table"]["point"], dtype=float)
    size, center = (
        np.asarray(task["table"]["size"], dtype=float),
        np.asarray(task["table"]["center"], dtype=float),
    )
    boxes = [(np.eye(4), np.array([0.5 * size[0], 0.5 * size[1], 0.5 * H[2]]), "#8a7350")]
    boxes[0][0][:3, 3] = [center[0], center[1], 0.5 * H[2]]
    for key, sub in (("start", "pick"), ("goal", "place")):
        for o in task[key].get(sub, {}).get("obstacles", []):
            boxes.append((np.asarray(o["box"]["T_world_box"]), 0.5 * np.asarray(o["box"]["size"]), "#8c2d2f"))
    verts, faces = np.asarray(model.geometry.mesh.vertices), np.asarray(model.geometry.mesh.faces)
    grasps = data["grasps"]
    labels = motion_labels(data)
    frames = frame_samples(data)
    # the part's pose per motion: held (None) or resting (4, 4), followed from the events
    rest: list[np.ndarray | None] = []
    pose = np.asarray(task["start"]["pick"]["T_world_object"]) if "pick" in task["start"] else None
    for m in data["motions"]:
        rest.append(None if m.get("holding") is not None else pose)
        if m.get("event_after") == "release":
            q_last = np.asarray(m["q"][-1])
            T_wf = T_world_root @ np.asarray(robot.fk(q_last))
            pose = T_wf @ np.linalg.inv(np.asarray(grasps[m["holding"]]["T_object_flange"]))
    g = data["gripper"]
    hand_k = np.asarray(g["hand_k"])

    fig = plt.figure(figsize=(6.4, 5.4), dpi=FRAME_DPI)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.view_init(elev=24, azim=-58)
    lo = np.array([-0.1, -0.7, 0.0])
    hi = np.array([1.0, 0.7, 1.2])
    artists: list = []

    # every frame's arm at once: one batched FK instead of one eager call per frame
    Q = np.stack([q for _, q in frames])
    a_root, b_root = (np.asarray(x) for x in robot.link_capsules(Q))
    R_wr, p_wr = T_world_root[:3, :3], T_world_root[:3, 3]
    capsules_world = np.stack([a_root @ R_wr.T + p_wr, b_root @ R_wr.T + p_wr], axis=-2)  # (frame, c, 2, 3)
    T_world_flange = T_world_root @ np.asarray(robot.fk(Q))
    widths = 2.0 + 60.0 * np.asarray(robot.capsule_radii, dtype=float)

    def draw(i: int) -> list:
        for a in artists:
            a.remove()
        artists.clear()
        k, _ = frames[i]
        m = data["motions"][k]
        arm = Line3DCollection(capsules_world[i], colors="#c77a2a", linewidths=widths, capstyle="round")
        artists.append(ax.add_collection3d(arm))
        T_wf = T_world_flange[i]
        hand = []
        for b in g["boxes"]:
            T = np.asarray(b["T_flange_box"], dtype=float).copy()
            T[:3, 3] += {"finger+": 0.5, "finger-": -0.5}.get(b["name"], 0.0) * float(m["opening"]) * hand_k
            hand.extend(_box_segments(T_wf @ T, np.asarray(b["half_extents"])))
        artists.append(ax.add_collection3d(Line3DCollection(hand, colors="#1c1c1c", linewidths=1.0)))
        held = m.get("holding")
        T_wo = (
            T_wf @ np.linalg.inv(np.asarray(grasps[held]["T_object_flange"])) if held is not None else rest[k]
        )
        if T_wo is not None:
            pv = verts @ T_wo[:3, :3].T + T_wo[:3, 3]
            artists.append(
                ax.add_collection3d(
                    Poly3DCollection(pv[faces], facecolor="#9b4f96", edgecolor="#3d1a38", lw=0.2)
                )
            )
        for a in artists:  # over the boxes that never move, as the blitted frames draw them
            a.set_zorder(MOVING_ZORDER)
        title = f"{k + 1}/{len(data['motions'])} {labels[k]}"
        artists.append(ax.text2D(0.02, 0.96, title, transform=ax.transAxes, fontsize=8))
        artists.append(
            ax.text2D(
                0.02,
                0.91,
                f"cycle time {float(data['cycle_time']):.1f} s",
                transform=ax.transAxes,
                fontsize=7,
            )
        )
        return artists

    for T, h, colour in boxes:
        ax.add_collection3d(Line3DCollection(_box_segments(T, h), colors=colour, linewidths=0.7))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.tick_params(labelsize=6)
    canvas = FigureCanvasAgg(fig)  # draws off-screen whatever the backend
    out = []
    if blit:
        canvas.draw()  # the axes and the boxes that never move, with the view's projection
        background = canvas.copy_from_bbox(fig.bbox)
    for i in range(len(frames)):
        moving = draw(i)
        if blit:
            canvas.restore_region(background)
            for artist in moving:
                if hasattr(artist, "do_3d_projection"):
                    artist.do_3d_projection()  # what a full draw does for a 3D collection
                ax.draw_artist(artist)
        else:
            canvas.draw()
        out.append(np.asarray(canvas.buffer_rgba()).copy())
    return out, fig, draw
