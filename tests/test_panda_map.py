"""A 7-joint arm through the map: the Panda task (scripts/tasks/panda_demo.yaml) at 12 x 12, float64.

The map's verdicts are checked against an oracle that shares no code with the map but the IK solver
(`kinematics.panda.panda_candidates`, checked on its own in tests/test_ik_panda.py): forward kinematics
from Franka's published DH table (not the URDF parse), capsules placed by it, separating-axis tests of a
capsule's segment against a box and of a hand box against the table written here in numpy, and the hand
boxes built from the gripper's file as docs/gripper-file.md defines the three hand states. For every
sampled cell the map decides past the part-only tests (hand-object, contact area), the oracle's code
(hand-table, IK, arm-table, arm-part, feasible) and first passing candidate equal the map's; every
feasible cell's ``branch`` is a valid candidate whose FK is the cell's flange target (1e-9 m). Through
the command line, ``regrasp map`` writes the map and its picture, and ``regrasp layout`` and ``regrasp
explore`` stop at once with one line (exit 2); plans are tests/test_panda_plan.py's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from franka import dh_frames

from regrasp_jax.apps.cli import main
from regrasp_jax.kinematics.panda import panda_candidates
from regrasp_jax.maps import grid
from regrasp_jax.maps import types as mtypes
from regrasp_jax.maps.store import map_key
from regrasp_jax.maps.types import ARM_PART, ARM_TABLE, CONTACT_AREA, HAND_OBJECT, HAND_TABLE, IK
from regrasp_jax.model import load_model
from regrasp_jax.task import load_task

TASK = Path(__file__).resolve().parent.parent / "scripts" / "tasks" / "panda_demo.yaml"
N = 12  # map resolution (ϑ and φ)
N_R = 16  # the task's ik_samples: 8 branches at 16 q7 samples
PER_CODE = 60  # sampled cells of each code the map gives (all of them where there are fewer)
# tool0 (the gripper's mount) is turned by −π/4 about the flange (tests/franka.py: Franka's DH table)
FK_TOL = 1e-9  # m and rotation entries: float64 closed form, exact for this URDF
# m: a margin this close to 0 is decided by round-off (two code paths; some are 0 by construction, e.g.
# the flange's capsule exactly the clearance above the table for every q7): such cells are not compared
ZERO_MARGIN_TOL = 1e-12
PARALLEL = 1e-9  # a cross-product axis shorter than this is two parallel edges: its face axes decide


def segment_box_gap(a, b, center, half) -> float:
    """Separating-axis gap (m) of segment ab and an axis-aligned box: the box's 3 axes and the segment's
    direction crossed with them; > 0 iff disjoint."""
    m, h = 0.5 * (a + b) - center, 0.5 * (b - a)
    gaps = [abs(m[k]) - abs(h[k]) - half[k] for k in range(3)]
    for k in range(3):
        n = np.cross(h, np.eye(3)[k])
        norm = np.linalg.norm(n)
        if norm > PARALLEL * max(np.linalg.norm(h), 1e-30):
            n = n / norm
            gaps.append(abs(n @ m) - np.abs(n) @ half)  # the segment's extent along n is 0
    return max(gaps)


def box_box_gap(T_box, half_box, center, half) -> float:
    """Separating-axis gap (m) of an oriented box and an axis-aligned one: 15 axes; > 0 iff disjoint."""
    A, d = T_box[:3, :3].T, center - T_box[:3, 3]
    axes = [*A, *np.eye(3), *(np.cross(u, e) for u in A for e in np.eye(3))]
    gaps = []
    for n in axes:
        norm = np.linalg.norm(n)
        if norm > PARALLEL:
            n = n / norm
            gaps.append(abs(n @ d) - np.abs(n @ T_box[:3, :3]) @ half_box - np.abs(n) @ half)
    return max(gaps)


def hand_boxes(gripper, width: float, retreat: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The hand's boxes (T_flange_box, half extents) closed at ``width``, opened to min(width + 2 retreat,
    max opening), and opened and backed off ``retreat`` along −i (docs/gripper-file.md)."""
    k, i = np.asarray(gripper.hand_k, float), np.asarray(gripper.hand_i, float)
    opened = min(width + 2 * retreat, gripper.max_opening)
    out = []
    for w, back in ((width, 0.0), (opened, 0.0), (opened, retreat)):
        for box in gripper.boxes:
            sign = {"finger+": 1.0, "finger-": -1.0}.get(box.name, 0.0)
            T = np.array(box.T_flange_box, dtype=float)
            T[:3, 3] += 0.5 * w * sign * k - back * i
            out.append((T, np.asarray(box.half_extents, float)))
    return out


# the task's table point, and one near the edge of the Panda's reach (IK and arm failures, not only the hand's)
TABLE_POINTS = [None, (0.62, 0.25, 0.3)]


@pytest.fixture(scope="module", params=TABLE_POINTS, ids=["task", "far"])
def mapped(request):
    task = load_task(TASK).with_overrides(resolution=(N, N), table_point=request.param)
    model = load_model(task)
    assert model.robot is not None and model.robot.ik_candidates == 8 * N_R
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, jnp.float64)
    fmap = grid.compute_map(mm, layout, N, N, progress=False)
    return model, mm, fmap


def _targets(model, fmap, cells: np.ndarray) -> np.ndarray:
    """(n, 4, 4) flange targets in the robot's root frame of cells (i, j, a, b), numpy float64."""
    T_wr = np.asarray(model.task.T_world_root, dtype=np.float64)
    T_wf = np.einsum(
        "nij,njk->nik",
        fmap.T_world_object[cells[:, 1], cells[:, 3]],
        fmap.T_object_flange[cells[:, 0], cells[:, 2]],
    )
    return np.einsum("ij,njk->nik", np.linalg.inv(T_wr), T_wf)


def _candidates(model, T_root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    P = model.robot.ik_params
    fn = jax.jit(jax.vmap(lambda T: panda_candidates(P, T[:3, :3], T[:3, 3], N_R)[:2]))
    q, valid = fn(jnp.asarray(T_root, dtype=jnp.float64))
    return np.asarray(q, dtype=np.float64), np.asarray(valid)


def _oracle(model, mm, fmap, cell, T_root, q, valid) -> tuple[int, int] | None:
    """(code, first passing candidate or −1) of one cell, past the part-only tests; None where a margin
    that decides it is within `ZERO_MARGIN_TOL` of 0."""
    robot, task = model.robot, model.task
    i, j, _a, b = (int(x) for x in cell)
    T_wr = np.asarray(task.T_world_root, dtype=np.float64)
    H = np.asarray(task.table.point, dtype=np.float64)
    center = np.array([*task.table.center, 0.5 * H[2]])
    half = np.array([*(0.5 * np.asarray(task.table.size, dtype=np.float64)), 0.5 * H[2]])
    T_wf = T_wr @ T_root
    boxes = hand_boxes(model.gripper, float(model.grasps.widths[i]), mm.retreat)
    hand = min(box_box_gap(T_wf @ T, h, center, half) for T, h in boxes) - mm.clearance
    if abs(hand) < ZERO_MARGIN_TOL:
        return None
    if hand <= 0:
        return HAND_TABLE, -1
    # the part's bounding box frame from the world: what the arm must clear at rest
    T_box_world = mm.T_partbox_object @ np.linalg.inv(fmap.T_world_object[j, b])
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    ok_ik, ok_table, ok_part = [], [], []
    for k in range(len(q)):
        frames, T_tool = dh_frames(q[k])
        reached = max(np.abs(T_tool - T_root)[:3].max(), 0.0) <= FK_TOL
        inside = bool(np.all(q[k] > lo) and np.all(q[k] < hi))
        # the solver's own verdict agrees with FK and limits computed here
        assert bool(valid[k]) == (reached and inside), (cell, k)
        ok_ik.append(bool(valid[k]))
        if not ok_ik[-1]:
            ok_table.append(False)
            ok_part.append(False)
            continue
        ends = []
        for c in range(robot.n_capsule):
            f = int(robot.capsule_frame[c])
            T = T_wr @ (np.eye(4) if f < 0 else frames[f])
            ends.append(
                tuple(T[:3, :3] @ p + T[:3, 3] for p in (robot.capsule_a_local[c], robot.capsule_b_local[c]))
            )
        r = np.asarray(robot.capsule_radii)
        to_box = lambda p: T_box_world[:3, :3] @ p + T_box_world[:3, 3]  # noqa: E731
        table_gap = min(segment_box_gap(ea, eb, center, half) - r[c] for c, (ea, eb) in enumerate(ends))
        part_gap = min(
            segment_box_gap(to_box(ea), to_box(eb), np.zeros(3), mm.partbox_half) - r[c]
            for c, (ea, eb) in enumerate(ends)
        )
        if min(abs(table_gap - mm.clearance), abs(part_gap - mm.clearance)) < ZERO_MARGIN_TOL:
            return None
        ok_table.append(table_gap - mm.clearance > 0)
        ok_part.append(ok_table[-1] and part_gap - mm.clearance > 0)
    if not any(ok_ik):
        return IK, -1
    if not any(ok_table):
        return ARM_TABLE, -1
    if not any(ok_part):
        return ARM_PART, -1
    return 0, ok_part.index(True)


def test_codes_equal_an_independent_oracle(mapped):
    model, mm, fmap = mapped
    codes = fmap.rejected_by
    assert codes.shape == (mm.n_grasp, mm.n_place, N, N) and fmap.branch.dtype == np.int8
    rng = np.random.default_rng(0)
    picked = []
    for code in (0, HAND_TABLE, IK, ARM_TABLE, ARM_PART):
        where = np.argwhere(codes == code)
        if len(where):
            picked.append(where[rng.choice(len(where), min(PER_CODE, len(where)), replace=False)])
    cells = np.concatenate(picked)
    assert {0, IK} <= set(codes[tuple(cells.T)].tolist())  # the sample has feasible cells and IK failures
    T_root = _targets(model, fmap, cells)
    q, valid = _candidates(model, T_root)
    assert q.shape == (len(cells), 8 * N_R, 7)
    got = [
        _oracle(model, mm, fmap, c, T, qc, vc) for c, T, qc, vc in zip(cells, T_root, q, valid, strict=True)
    ]
    undecided = sum(g is None for g in got)
    assert undecided <= 0.4 * len(cells) and len(cells) - undecided >= 60, (undecided, len(cells))
    for cell, verdict in zip(cells, got, strict=True):
        c = tuple(cell)
        assert int(codes[c]) not in (HAND_OBJECT, CONTACT_AREA)
        if verdict is not None:
            assert (int(codes[c]), int(fmap.branch[c])) == verdict, cell


def test_the_branch_of_every_feasible_cell_reaches_its_target(mapped):
    model, _mm, fmap = mapped
    cells = np.argwhere(fmap.grid)
    assert len(cells) > 0
    assert np.all(fmap.branch[~fmap.grid] == -1)
    br = fmap.branch[tuple(cells.T)].astype(np.int64)
    assert np.all((br >= 0) & (br < 8 * N_R))
    T_root = _targets(model, fmap, cells)
    q, valid = _candidates(model, T_root)
    rows = np.arange(len(cells))
    assert np.all(valid[rows, br])
    for T, qk in zip(T_root, q[rows, br], strict=True):
        _frames, T_tool = dh_frames(qk)
        assert np.abs(T_tool - T)[:3].max() <= FK_TOL


def test_the_command_line_maps_the_panda_task(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "out"
    argv = ["map", str(TASK), "--resolution", f"{N},{N}", "--out", str(out), "--no-cache"]
    assert main(argv) == 0
    arrays = np.load(out / "map.npz")
    assert arrays["rejected_by"].shape[2:] == (N, N) and arrays["grid"].any()
    assert (out / "map_table.png").stat().st_size > 0
    assert "map.npz" in capsys.readouterr().out


def test_the_command_line_refuses_a_7_joint_layout_and_explorer(tmp_path, monkeypatch, capsys):
    """``layout`` and ``explore`` take 6-joint arms only: each stops before any map, with one line and
    exit 2 (``plan`` takes the Panda: tests/test_panda_plan.py)."""
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    commands = {
        "7-joint layouts are not supported yet; `regrasp map` and `regrasp plan` work": [
            ["layout", str(TASK)]
        ],
        "are not supported yet; `regrasp map` and `regrasp plan` work": [
            ["explore", str(TASK), "--port", "0"]
        ],
    }
    for line, runs in commands.items():
        for argv in runs:
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and line in err, (argv, err)


def test_the_q7_samples_are_part_of_the_maps_cache_key(mapped):
    model, mm, _fmap = mapped
    fewer = load_model(dataclasses.replace(model.task, ik_samples=4))
    assert fewer.robot is not None and fewer.robot.ik_candidates == 32
    layout = mtypes.layout_of(model, jnp.float64)
    assert map_key(mm, layout, N, N, "float64") != map_key(mtypes.map_model(fewer), layout, N, N, "float64")
