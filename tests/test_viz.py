"""Pictures: every figure draws on a real map and a hand-made plan, and writes a PNG (no pixel tests)."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Rectangle

from regrasp_jax.apps import map_picture, viz
from regrasp_jax.maps import types as mtypes
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def fmap(fmap36):
    return fmap36


def _q(model, T_world_flange: np.ndarray) -> list[float] | None:
    """The first valid IK branch for a world flange pose, or None."""
    q, ok = model.robot.ik(np.linalg.inv(model.task.T_world_root) @ T_world_flange)
    q, ok = np.asarray(q), np.asarray(ok)
    return q[int(np.argmax(ok))].tolist() if ok.any() else None


def _grasp(model, fmap, i: int, a: int) -> dict:
    return {
        "class": int(i),
        "kind": model.grasps.kinds[i],
        "theta": float(fmap.theta[a]),
        "width": float(fmap.widths[i]),
        "T_object_flange": fmap.T_object_flange[i, a].tolist(),
    }


def _one_put_down(fmap) -> tuple[int, ...]:
    """(i0, j, a0, b, i1, a1): grasps (i0, ϑ_a0) and (i1 ≠ i0, ϑ_a1) both feasible at (P_j, φ_b)."""
    for i0, j, a0, b in np.argwhere(fmap.grid):
        others = np.argwhere(fmap.grid[:, j, :, b])
        others = others[others[:, 0] != i0]
        if len(others):
            i1, a1 = others[len(others) // 2]
            return int(i0), int(j), int(a0), int(b), int(i1), int(a1)
    raise AssertionError("the L-bracket map has no regrasp through one placement")


@pytest.fixture(scope="module")
def plan(model, fmap):
    """A one-put-down plan dict (the plan-JSON contract) made from feasible cells of the map."""
    i0, j, a0, b, i1, a1 = _one_put_down(fmap)
    T = fmap.T_world_object[j, b]
    place = {
        "class": int(j),
        "phi": float(fmap.phi[b]),
        "T_world_object": T.tolist(),
        "q_place": _q(model, T @ fmap.T_object_flange[i0, a0]),
        "q_pick": _q(model, T @ fmap.T_object_flange[i1, a1]),
    }
    assert place["q_place"] is not None and place["q_pick"] is not None
    return {
        "schema": "regrasp-plan/1",
        "status": "solved",
        "regrasps": 1,
        "gripper": model.gripper.to_dict(),
        "grasps": [_grasp(model, fmap, i0, a0), _grasp(model, fmap, i1, a1)],
        "placements": [place],
        "q_start": None,
        "q_goal": None,
    }


def _saved(fig, tmp_path: Path, name: str) -> Path:
    path = viz.save(fig, tmp_path / name)
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 1000
    return path


def _n_axes(fig) -> int:
    return len(fig.axes)


def test_feasible_colour_differs_from_every_other_code():
    colours = viz.code_colours(len(mtypes.REJECTED_BY_NAMES))
    assert len(colours) == len(mtypes.REJECTED_BY_NAMES)
    for c in range(1, len(colours)):
        assert not np.allclose(colours[0], colours[c]), mtypes.REJECTED_BY_NAMES[c]
    # Codes this module does not know still get a colour (a newer map file must not crash the picture).
    assert viz.code_colours(12).shape == (12, 4)
    # matplotlib reads the hex colours as map_picture does
    np.testing.assert_allclose(colours, [mcolors.to_rgba(c) for c in viz.REJECTED_BY_COLOURS])


def test_map_table_figure_shows_the_map_picture(fmap, model, tmp_path):
    """The notebook figure is `map_picture.map_table_image`, pixel for pixel, at its own size."""
    fig = viz.map_table_figure(fmap, model.grasps, model.placements)
    assert _n_axes(fig) == 1
    image = np.asarray(map_picture.map_table_image(fmap, model.grasps, model.placements))
    np.testing.assert_allclose(fig.get_size_inches() * viz.SAVE_DPI, image.shape[1::-1])
    shown = fig.axes[0].images[0].get_array()
    np.testing.assert_array_equal(np.asarray(shown), image)
    _saved(fig, tmp_path, "table.png")


def test_pair_heatmap_figure(fmap, model, tmp_path):
    i, j = np.unravel_index(np.argmax(fmap.grid.mean(axis=(2, 3))), fmap.shape[:2])
    fig = viz.pair_heatmap_figure(fmap, int(i), int(j), model.grasps, model.placements)
    assert _n_axes(fig) == 1
    ax = fig.axes[0]
    assert ax.get_xlabel().startswith("ϑ (deg)") and ax.get_ylabel().startswith("φ (deg)")
    assert f"G{i} × P{j}" in ax.get_title()
    _saved(fig, tmp_path, "pair.png")


def test_map_summary_figure(fmap, tmp_path):
    fig = viz.map_summary_figure(fmap)
    assert _n_axes(fig) == 1
    _saved(fig, tmp_path, "summary.png")


def test_map_with_no_feasible_cell_still_draws(fmap, tmp_path):
    blocked = dataclasses.replace(fmap, rejected_by=np.full_like(fmap.rejected_by, mtypes.IK))
    assert not blocked.grid.any()
    _saved(viz.map_table_figure(blocked), tmp_path, "table_none.png")
    _saved(viz.pair_heatmap_figure(blocked, 0, 0), tmp_path, "pair_none.png")
    _saved(viz.map_summary_figure(blocked), tmp_path, "summary_none.png")


def test_plan_step_figure(plan, model, tmp_path):
    fig = viz.plan_step_figure(plan, model, 0)
    assert _n_axes(fig) == 4  # place and pick, each as close-up and whole cell
    titles = [ax.get_title() for ax in fig.axes]
    j = plan["placements"][0]["class"]
    assert sum(f"put down in P{j}" in t for t in titles) == 2
    assert sum(f"pick up from P{j}" in t for t in titles) == 2
    assert any(f"G{plan['grasps'][1]['class']}" in t for t in titles)
    assert all("off this grasp" not in t for t in titles)
    _saved(fig, tmp_path, "step0.png")
    # A joint vector that does not hold its grasp is flagged on the picture.
    wrong = dict(plan, placements=[dict(plan["placements"][0], q_pick=plan["placements"][0]["q_place"])])
    titles = [ax.get_title() for ax in viz.plan_step_figure(wrong, model, 0).axes]
    assert sum("off this grasp" in t for t in titles) == 2
    plt.close("all")
    with pytest.raises(IndexError):
        viz.plan_step_figure(plan, model, 1)


def test_plan_overview_figure(plan, model, tmp_path):
    fig = viz.plan_overview_figure(plan, model)
    assert _n_axes(fig) == 2  # one put-down, no start or goal situation in this task
    _saved(fig, tmp_path, "overview.png")


def test_plan_overview_zero_regrasps_and_infeasible(plan, model, tmp_path):
    zero = dict(plan, regrasps=0, placements=[], grasps=plan["grasps"][:1])
    fig = viz.plan_overview_figure(zero, model)
    assert _n_axes(fig) == 1 and "0 regrasps" in fig.axes[0].get_title()
    _saved(fig, tmp_path, "overview0.png")
    infeasible = {"status": "infeasible", "diagnosis": "H is out of reach", "grasps": [], "placements": []}
    _saved(viz.plan_overview_figure(infeasible, model), tmp_path, "infeasible.png")


def test_plan_overview_with_situations(fmap, model, tmp_path):
    """Start pick and goal place rows (close-up, whole cell) with their obstacles; a missing q is drawn without arm."""
    fig1 = load_model(load_task(TASKS / "l_bracket_fig1.yaml"))
    assert fig1.task.start.pick is not None and fig1.task.goal.place is not None
    T_pick = fig1.task.start.pick.T_world_object
    g = _grasp(fig1, fmap, 0, 0)  # same part and gripper, so the map's grasp frames apply
    plan = {
        "status": "solved",
        "regrasps": 0,
        "grasps": [g],
        "placements": [],
        "q_start": _q(fig1, T_pick @ np.asarray(g["T_object_flange"])),
        "q_goal": None,
    }
    fig = viz.plan_overview_figure(plan, fig1)
    assert _n_axes(fig) == 4
    titles = [ax.get_title() for ax in fig.axes]
    assert (
        sum(t.startswith("start:") for t in titles) == 2 and sum(t.startswith("goal:") for t in titles) == 2
    )
    _saved(fig, tmp_path, "overview_situations.png")


def test_object_figures_still_work(model, tmp_path):
    _saved(viz.grasp_classes_figure(model.geometry, model.grasps), tmp_path, "grasps.png")
    _saved(viz.placements_figure(model.geometry, model.placements), tmp_path, "placements.png")
    assert not plt.get_fignums()  # save closes what it writes


def _png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGBA")).astype(np.int16)


def _savefig_tight(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=viz.SAVE_DPI, bbox_inches="tight", format="png")
    return buffer.getvalue()


def test_png_bytes_is_savefigs_tight_crop(fmap):
    """One render, cropped: the picture savefig(bbox_inches="tight") draws, to a pixel of the crop."""
    fig = plt.figure(figsize=(5, 4))
    ax = fig.add_axes((0.15, 0.2, 0.7, 0.65))
    ax.imshow(viz.code_image(fmap.rejected_by[0, 2], viz.code_colours()), interpolation="nearest")
    ax.add_patch(Rectangle((3, 3), 20, 20, hatch="////", facecolor="none", edgecolor="#7a7a7a"))
    ax.set_title("a title over a map")
    fig.text(0.5, 0.05, "a caption under it", ha="center")
    ours, theirs = _png(viz.png_bytes(fig)), _png(_savefig_tight(fig))
    plt.close(fig)
    # each edge of the crop is rounded outwards to a whole pixel: at most one pixel per side
    assert all(abs(a - b) <= 2 for a, b in zip(ours.shape[:2], theirs.shape[:2], strict=True))
    # savefig's tight render shifts the figure by a fraction of a pixel, so images and hatching snap
    # up to 2 px apart: compare 8-pixel block means (a crop 20 px off differs by 19 levels here)
    h, w = (min(ours.shape[k], theirs.shape[k]) // 8 * 8 for k in (0, 1))

    def blocks(x):
        return x[:h, :w, :3].reshape(h // 8, 8, w // 8, 8, 3).mean(axis=(1, 3))

    assert np.abs(blocks(ours) - blocks(theirs)).mean() < 6.0


def test_png_bytes_keeps_content_beyond_the_figure():
    """A label reaching past the figure's edge is kept (savefig's larger canvas), not cut off."""
    fig = plt.figure(figsize=(2, 1))
    fig.text(0.5, 0.5, "a label far wider than its two-inch figure", ha="left")
    ours, theirs = _png(viz.png_bytes(fig)), _png(_savefig_tight(fig))
    plt.close(fig)
    assert ours.shape == theirs.shape and ours.shape[1] > 2 * viz.SAVE_DPI
    assert np.array_equal(ours, theirs)
