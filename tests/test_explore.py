"""The explorer (``regrasp_jax/apps/explore.py``), driven through its Python API, and its page in a real browser.

One server on a free port serves every test of the module (the demo task at 36 × 36): the scene's arm
must be FK of the branch shown, the verdict the map's cell, and after H moves the regrasp count and the
map must be what an independent `solve` gives at that H. The browser test loads the page in headless
Chromium and checks that the screenshot's pixels show the arm and the table, not a blank canvas.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from browser import browser_screenshot, find_chromium, new_client_of

import regrasp_jax as rj
from regrasp_jax.apps.explore import (
    ARM_RGB,
    Explorer,
    pair_image,
    plan_timeline,
    table_image,
)
from regrasp_jax.resources import demo_task

RESOLUTION = (36, 36)
# float32 map kernels and FK against float32 FK of the same q: well under a micrometre apart
POSE_ATOL = 1e-5  # m / rotation entries
MOVED_H = (0.62, -0.1, 0.3)  # solved, 1 regrasp on the demo at 36²
UNREACHABLE_H = (0.4, 0.0, 0.35)  # too close to the base: the arm hits the table wherever it reaches


@pytest.fixture(scope="module")
def explorer():
    ex = Explorer(demo_task(), port=0, resolution=RESOLUTION, use_cache=False)
    yield ex
    ex.stop()


def _cells(fmap, code: int, n: int = 2) -> list[tuple[int, int, int, int]]:
    found = np.argwhere(fmap.rejected_by == code)
    return (
        [tuple(int(x) for x in found[k]) for k in np.linspace(0, len(found) - 1, n).astype(int)]
        if len(found)
        else []
    )


def test_binds_localhost_and_says_how_to_reach_it(explorer):
    assert explorer.host == "127.0.0.1"
    assert explorer.url == f"http://127.0.0.1:{explorer.port}"
    assert f"ssh -L {explorer.port}:localhost:{explorer.port}" in explorer.tunnel_hint()


def test_arm_pose_is_fk_of_the_branch_shown_and_verdict_is_the_map(explorer):
    fmap, robot = explorer.prep.fmap, explorer.robot
    T_world_root = np.asarray(explorer.prep.model.task.T_world_root, dtype=np.float64)
    cells = _cells(fmap, 0, 3) + _cells(fmap, rj.REJECTED_BY_NAMES.index("ik"), 1)
    cells += _cells(fmap, rj.REJECTED_BY_NAMES.index("hand-table"), 1)
    assert len(cells) >= 4
    checked_branches = 0
    for i, j, a, b in cells:
        explorer.set_branch(None)
        explorer.set_pair(i, j)
        cell = explorer.set_angles(fmap.theta[a] + 1e-4, fmap.phi[b] - 1e-4)  # snaps to the cell
        assert (cell.grasp, cell.place, cell.a, cell.b) == (i, j, a, b)
        assert cell.code == fmap.rejected_by[i, j, a, b]
        assert cell.verdict == rj.REJECTED_BY_NAMES[fmap.rejected_by[i, j, a, b]]
        assert explorer.cell == cell
        # the branches that reach this cell's flange pose, from the robot's own IK
        T_world_flange = fmap.T_world_object[j, b] @ fmap.T_object_flange[i, a]
        q_ik, valid = (np.asarray(x) for x in robot.ik(np.linalg.inv(T_world_root) @ T_world_flange))
        if cell.code == 0:
            assert cell.branch == fmap.branch[i, j, a, b] and valid[cell.branch]
            np.testing.assert_allclose(explorer.scene_T_world_flange(), T_world_flange, atol=1e-4)
        for k in np.flatnonzero(valid):
            shown = explorer.set_branch(int(k))
            assert shown.branch == k
            expected = T_world_root @ np.asarray(robot.fk(q_ik[k]), dtype=np.float64)
            np.testing.assert_allclose(explorer.scene_T_world_flange(), expected, atol=POSE_ATOL)
            frames = T_world_root @ np.asarray(robot.link_frames(shown.q), dtype=np.float64)
            for shape, T in zip(explorer.shapes, explorer.scene_link_poses().values(), strict=True):
                np.testing.assert_allclose(
                    T, frames[shape.frame] if shape.frame >= 0 else T_world_root, atol=POSE_ATOL
                )
            checked_branches += 1
    explorer.set_branch(None)
    assert checked_branches >= 3


def test_moving_the_table_point_matches_an_independent_solve(explorer):
    start = explorer.update
    assert start.status == "solved" and start.regrasps == 1
    update = explorer.set_table_point(MOVED_H)
    np.testing.assert_allclose(update.table_point, MOVED_H)
    task = rj.load_task(demo_task()).with_overrides(resolution=RESOLUTION, table_point=MOVED_H)
    reference = rj.solve(task, progress=False, cache_dir=None, use_cache=False)
    assert update.status == reference.plan.status == "solved"
    assert update.regrasps == reference.plan.regrasps
    np.testing.assert_array_equal(explorer.prep.fmap.rejected_by, reference.prepared.fmap.rejected_by)
    assert update.feasible_fraction == pytest.approx(reference.prepared.fmap.grid.mean())
    assert set(update.seconds) >= {"map", "search", "plan", "total"}
    # the scene follows: the table's top at the new height, the arm still FK of the branch shown
    center, size = explorer.scene_table_box()
    assert center[2] + 0.5 * size[2] == pytest.approx(MOVED_H[2])
    # an unreachable H: the plan is infeasible, and the map is the independent model's at that H
    blocked = explorer.set_table_point(UNREACHABLE_H)
    assert blocked.status == "infeasible" and blocked.regrasps is None
    moved = dataclasses.replace(reference.model, task=task.with_overrides(table_point=UNREACHABLE_H))
    fmap = rj.compute_map(reference.prepared.mm, rj.layout_of(moved), *RESOLUTION, progress=False)
    np.testing.assert_array_equal(explorer.prep.fmap.rejected_by, fmap.rejected_by)
    assert "infeasible" in explorer.summary
    explorer.set_table_point(start.table_point)
    assert explorer.update.regrasps == start.regrasps


def test_plan_plays_back_its_configurations_and_motions(explorer):
    robot, tl = explorer.robot, explorer.timeline
    assert tl is not None and not tl.from_motions
    plan = explorer.solution.plan.to_json()
    qs = (
        [plan["q_start"]]
        + [q for p in plan["placements"] for q in (p["q_place"], p["q_pick"])]
        + [plan["q_goal"]]
    )
    assert len(tl.t) == len(qs)
    T_world_root = explorer.T_world_root
    for k, q in enumerate(qs):
        assert explorer.set_plan_time(float(tl.t[k])) == k
        expected = T_world_root @ np.asarray(robot.fk(np.asarray(q)), dtype=np.float64)
        np.testing.assert_allclose(explorer.scene_T_world_flange(), expected, atol=POSE_ATOL)
    # a regrasp-plan/2 with motions: played along t, q interpolated, the held part moving with the hand
    t = np.linspace(0.0, 2.0, 21)
    q = np.linspace(qs[0], qs[1], len(t))
    motion_plan = dict(
        plan,
        schema="regrasp-plan/2",
        motions=[{"kind": "transfer", "holding": 0, "opening": 0.0, "t": t.tolist(), "q": q.tolist()}],
    )
    tl2 = explorer.load_plan(motion_plan)
    assert tl2 is not None and tl2.from_motions and tl2.duration == pytest.approx(2.0)
    explorer.set_plan_time(1.05)
    q_mid = 0.5 * (q[10] + q[11])
    np.testing.assert_allclose(tl2.q_at(1.05), q_mid, atol=1e-9)
    T_wf = T_world_root @ np.asarray(robot.fk(q_mid), dtype=np.float64)
    np.testing.assert_allclose(explorer.scene_T_world_flange(), T_wf, atol=POSE_ATOL)
    T_of = np.asarray(plan["grasps"][0]["T_object_flange"])
    np.testing.assert_allclose(explorer.scene_part_pose(), T_wf @ np.linalg.inv(T_of), atol=POSE_ATOL)
    assert plan_timeline({"status": "infeasible"}, explorer.world_flange) is None
    explorer.load_plan(plan)


def test_gui_pictures(explorer):
    fmap = explorer.prep.fmap
    img = pair_image(fmap.rejected_by[0, 0], (3, 4))
    assert img.dtype == np.uint8 and img.shape[2] == 3 and min(img.shape[:2]) >= 36
    tab = table_image(fmap.rejected_by, (1, 2))
    assert tab.shape[0] > tab.shape[1]  # 10 grasp classes (rows) by 5 placements


def test_the_page_renders_in_a_real_browser(explorer, tmp_path):
    if find_chromium() is None:
        pytest.fail(
            "no Chromium on this machine: install the Debian package (`apt-get install -y chromium`); "
            ".ci/run installs it when missing"
        )
    from PIL import Image

    # the picture is taken once the server has the page as a client and the page has stopped changing
    shot = browser_screenshot(
        explorer.url, tmp_path / "explorer.png", size=(1100, 700), ready=new_client_of(explorer.server)
    )
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    h, w, _ = img.shape
    scene = img[int(0.2 * h) :, : int(0.7 * w)]  # left of the control panel, below the notifications
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    arm = (np.abs(scene - np.array(ARM_RGB)).max(axis=-1) < 70) & (r - b > 90)  # the links, shaded
    table = (r > 140) & (r < 250) & (np.abs(r - g) < 45) & (r - b > 15) & (r - b < 90)
    arm_px, table_px, spread = int(arm.sum()), int(table.sum()), float(scene.std())
    links = {k: tuple(np.round(T[:3, 3], 3)) for k, T in explorer.scene_link_poses().items()}
    seen = f"{arm_px} arm, {table_px} table pixels; the scene's links at {links}: {shot}"
    assert spread > 10, f"a blank canvas: {seen}"
    assert arm_px > 2000, f"no arm in the screenshot: {seen}"
    assert table_px > 5000, f"no table in the screenshot: {seen}"


def test_cli_has_the_explore_command(capsys):
    from regrasp_jax.apps.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["explore", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "--host" in out and "127.0.0.1" in out and "--port" in out and "--table-point" in out
