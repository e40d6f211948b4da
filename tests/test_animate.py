"""The plan/2 animation (``regrasp_jax.apps.animate``): blitted frames equal frames drawn whole.

The animation draws the axes and the boxes that never move once and only the moving artists over
them; the reference is matplotlib's own full draw of the same figure at each frame. A short plan/2 is
made here from the demo's plan/1 (tests/data/plan_fig1_36.json): a transit to the first grasp's
configuration, a transfer holding it (the part moves with the hand), a release.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from regrasp_jax.apps import animate
from regrasp_jax.model import load_model
from regrasp_jax.resources import builtin_robot, grippers_dir, parts_dir
from regrasp_jax.task import task_from_resolved

matplotlib.use("Agg")

PLAN1 = Path(__file__).resolve().parent / "data" / "plan_fig1_36.json"


@pytest.fixture(scope="module")
def plan2_and_model():
    data = json.loads(PLAN1.read_text())
    # the stored plan names the files of the machine that wrote it: point them at this package's copies
    data["task"]["object_file"] = str(parts_dir() / "l_bracket.stl")
    data["task"]["gripper_file"] = str(grippers_dir() / "parallel_jaw.yaml")
    data["task"]["robot_file"] = str(builtin_robot("puma560"))
    model = load_model(task_from_resolved(data["task"], file=PLAN1))
    q0, q1 = np.asarray(data["q_start"], float), np.asarray(data["q_goal"], float)
    t = np.linspace(0.0, 1.2, 7)
    path = q0 + (q1 - q0) * (t / t[-1])[:, None]
    plan2 = copy.deepcopy(data)
    plan2["schema"], plan2["cycle_time"] = "regrasp-plan/2", 2.4
    plan2["motions"] = [
        {
            "kind": "transit",
            "holding": None,
            "opening": 0.05,
            "event_after": "grasp",
            "t": t.tolist(),
            "q": [q0.tolist()] * 7,
        },
        {
            "kind": "transfer",
            "holding": 0,
            "opening": 0.01,
            "event_after": "release",
            "t": (t + 1.2).tolist(),
            "q": path.tolist(),
        },
    ]
    return plan2, model


def test_blitted_frames_equal_full_draws(plan2_and_model):
    plan2, model = plan2_and_model
    fast, fig_a, _ = animate.animation_frames(plan2, model)
    full, fig_b, _ = animate.animation_frames(plan2, model, blit=False)
    plt.close(fig_a)
    plt.close(fig_b)
    assert len(fast) == len(full) == len(animate.frame_samples(plan2)) > 4
    moved = 0
    for k, (a, b) in enumerate(zip(fast, full, strict=True)):
        assert a.shape == b.shape and a.shape[2] == 4
        assert np.array_equal(a, b), f"frame {k}: {(a != b).any(-1).mean():.2%} of the pixels differ"
        moved += int(k > 0 and not np.array_equal(a, fast[k - 1]))
    assert moved >= len(fast) // 2  # the arm and the part do move from frame to frame


def test_write_animation_writes_a_gif_and_a_frame(plan2_and_model, tmp_path: Path):
    plan2, model = plan2_and_model
    gif, frame = animate.write_animation(plan2, model, tmp_path / "plan_animation.gif")
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 2
        stored = im.n_frames
        played_ms = 0
        for k in range(im.n_frames):  # Pillow merges equal consecutive frames, adding their times
            im.seek(k)
            played_ms += im.info["duration"]
    fps = max(1, round(animate.SPEEDUP / animate.FRAME_DT))
    # a GIF keeps each frame's time in 10 ms steps
    assert abs(played_ms - len(animate.frame_samples(plan2)) * 1000 / fps) <= 10 * stored
    with Image.open(frame) as im:
        assert im.format == "PNG" and im.size[0] > 300
