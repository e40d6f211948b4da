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

The map's fused kernel (`maps.fused.cells_panda`, float32 with its close calls re-decided in float64)
is held to the float64 reference predicate cell for cell, and its (cos, sin) solver
(`kinematics.panda.panda_trig_branches`) to the reference solver `panda_branches` in float64 and to its
own round-off bound (`panda_roundoff`) in float32, on random targets and on targets near the joint
limits and the singular configurations. The capsules no candidate moves are decided once per cell in
float64, finally: the reference's verdicts, and not close calls where they are tied at 0.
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
from regrasp_jax.frames import grid_angles as frames_grid
from regrasp_jax.kinematics import panda as PD
from regrasp_jax.kinematics.panda import panda_candidates
from regrasp_jax.maps import driver, fused, grid
from regrasp_jax.maps import reference as ref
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


# --- the fused kernel and its (cos, sin) solver ---------------------------------------------------------

N_POSES = 400  # targets per family of configurations (random, and near each limit or singularity)
STRETCHED = -0.4674  # rad: q4 of the stretched elbow (φ − π, `PandaTrig`), where q4's acos turns


def _near_special(robot, rng, n: int) -> np.ndarray:
    """Joint vectors (m, 7) rad: random inside the limits, then with one joint pinned near a limit or a
    singular value each (shoulder q2 ≈ 0, elbow stretched, wrist q6 ≈ 0 and ≈ π, every joint's limits)."""
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    base = rng.uniform(lo, hi, size=(n, 7))
    out = [base]
    pins = [(1, 0.0), (3, STRETCHED), (5, 0.0), (5, np.pi)] + [
        (k, v) for k in range(6) for v in (lo[k], hi[k])
    ]
    for k, v in pins:
        q = rng.uniform(lo, hi, size=(n, 7))
        q[:, k] = v + rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-7, -2, n)
        out.append(q)
    return np.concatenate(out)


def _trig_all(P, T: np.ndarray, dtype, raw: bool = False) -> list[dict]:
    """`panda_trig_branches` of every sample and variant, for targets T (n, 4, 4), in ``dtype``: per
    (sample, elbow, wrist) the solver's output and the sample's terms, as numpy float64 (``raw``: the
    float terms of both as they are)."""
    K = PD.PandaTrig.of(P)
    Rt = [[jnp.asarray(T[:, a, b], dtype) for b in range(3)] for a in range(3)]
    pt = [jnp.asarray(T[:, a, 3], dtype) for a in range(3)]
    out = []
    for s in range(P.n_r):
        x7, n7 = (tuple(float(v) for v in x[s]) for x in (K.x7, K.n7))
        pre = PD.panda_trig_sample(K, Rt, pt, float(K.c7[s]), float(K.s7[s]), x7, n7)
        for elbow in range(2):
            for wrist in range(2):
                br = PD.panda_trig_branches(K, pre, elbow, wrist)
                if raw:
                    out.append(dict(pre=pre, br=br))
                    continue
                f = lambda x: np.broadcast_to(np.asarray(x, np.float64), (len(T),))  # noqa: E731
                out.append(
                    dict(
                        s=s,
                        variant=2 * elbow + wrist,
                        trig=[[(f(c), f(si)) for c, si in sh] for sh in br["trig"]],
                        limits=[[f(g) for g in sh] for sh in br["limits"]],
                        wrist_g=f(br["wrist_g"]),
                        reach=f(pre["reach"]),
                        cond=f(br["cond"]),
                        sin_acos=f(pre["sin_acos"]),
                    )
                )
    return out


@pytest.fixture(scope="module")
def panda_targets():
    model = load_model(load_task(TASK))
    robot = model.robot
    q = _near_special(robot, np.random.default_rng(3), N_POSES // 4)
    T = np.asarray(robot.fk(jnp.asarray(q)), dtype=np.float64)
    return robot, T


def test_the_trig_solver_is_the_reference_solver_in_float64(panda_targets):
    """Every branch's (cos, sin) pairs are the reference angles' (1e-9), its tests decide as the
    reference's slacks do (a limit test's sign is the joint slack's, step 3's the wrist slack's), except
    within 1e-9 of a threshold or where a conditioning term is below 1e-6 (rad: round-off, not method)."""
    robot, T = panda_targets
    P = robot.ik_params
    qs = PD.q7_samples(P, P.n_r)
    br = jax.jit(jax.vmap(lambda t: jax.vmap(lambda q7: PD.panda_branches(P, t[:3, :3], t[:3, 3], q7))(qs)))(
        jnp.asarray(T)
    )
    q_ref, js, ws, rs = (np.asarray(br[k]) for k in ("q", "joint_slack", "wrist_slack", "reach_slack"))
    checked = 0
    for out in _trig_all(P, T, jnp.float64):
        s, v = out["s"], out["variant"]
        for sh in range(2):
            b = 2 * v + sh
            reach_ok, wrist_ok = rs[:, s, b] > 1e-9, ws[:, s, b] > 1e-9
            good = reach_ok & wrist_ok & (out["cond"] > 1e-6)
            np.testing.assert_array_equal(
                (out["reach"] > 0)[np.abs(rs[:, s, b]) > 1e-9], rs[:, s, b][np.abs(rs[:, s, b]) > 1e-9] > 0
            )
            near_w = np.abs(ws[:, s, b]) > 1e-9
            np.testing.assert_array_equal(
                (out["wrist_g"] > 0)[reach_ok & near_w], wrist_ok[reach_ok & near_w]
            )
            for k in range(6):
                c, si = out["trig"][sh][k]
                err = np.hypot(c - np.cos(q_ref[:, s, b, k]), si - np.sin(q_ref[:, s, b, k]))
                assert err[good].max(initial=0.0) < 1e-9, (s, b, k)
                decided = good & (np.abs(js[:, s, b, k]) > 1e-9)
                np.testing.assert_array_equal(out["limits"][sh][k][decided] > 0, js[:, s, b, k][decided] > 0)
            checked += int(good.sum())
    assert checked > 0.3 * len(T) * 8 * P.n_r  # most candidates are checked, not excused


def test_float32_round_off_is_within_the_kernels_bound(panda_targets):
    """The float32 solver's pairs and tests are within `panda_roundoff(float32)` / cond² (rad, cosine
    units) of the float64 solver's, and its reach and step-3 tests within their own bounds: the margins
    by which the fused kernel calls a test sure (`fused.panda_block`) hold float32's round-off, near the
    limits and the singular configurations as well as elsewhere."""
    robot, T = panda_targets
    P = robot.ik_params
    r32 = PD.panda_roundoff(jnp.float32)
    worst = 0.0
    for o32, o64 in zip(_trig_all(P, T, jnp.float32), _trig_all(P, T, jnp.float64), strict=True):
        reach_ok = o64["reach"] > 1e-5  # beyond the reach q4's acos is clipped: the reach test decides
        cond = np.maximum(o64["cond"], 1e-3)
        bound = r32 / cond**2
        sa = np.maximum(o64["sin_acos"], 1e-3)
        assert np.all(np.abs(o32["reach"] - o64["reach"]) < 1e-6)
        assert np.all((np.abs(o32["wrist_g"] - o64["wrist_g"]) < r32 / sa**2)[reach_ok])
        for sh in range(2):
            for k in range(6):
                err = np.hypot(*(o32["trig"][sh][k][m] - o64["trig"][sh][k][m] for m in range(2)))
                assert np.all((err < bound)[reach_ok]), (o32["s"], o32["variant"], sh, k)
                assert np.all((np.abs(o32["limits"][sh][k] - o64["limits"][sh][k]) < bound)[reach_ok])
                worst = max(worst, float((err * cond**2)[reach_ok].max(initial=0.0)))
    assert worst > 0.05 * r32  # the bound is not vacuous: float32 comes within 20x of it


def test_the_float32_solver_computes_in_float32(panda_targets):
    """Every term `panda_trig_sample` and `panda_trig_branches` return for float32 targets is float32:
    a float64 constant (a numpy scalar is not weakly typed) would run the fused kernel's candidates in
    float64, at half its speed, and its round-off bound would no longer be float32's."""
    robot, T = panda_targets
    out = _trig_all(robot.ik_params, T[:4], jnp.float32, raw=True)
    leaves = jax.tree.leaves(out)
    assert leaves and {jnp.result_type(x) for x in leaves} == {jnp.dtype(jnp.float32)}


def _round_off_decided(mm, layout, cells: np.ndarray) -> np.ndarray:
    """(n,) bool: some margin of the cell (i, j, a, b) that its code or branch reads is within
    `ZERO_MARGIN_TOL` of 0 in the float64 reference (its verdict there is the round-off's)."""
    theta, phi = frames_grid(N), frames_grid(N)

    def one(a, b, t, p):
        m = ref.cell_margins(mm, layout, a, b, t, p)
        parts = [m["hand_table"][None], m["ik"], m["arm_table"], m["arm_part"]]
        return jnp.min(jnp.abs(jnp.concatenate(parts)))

    fn = jax.jit(jax.vmap(one))
    i, j, a, b = (jnp.asarray(cells[:, k]) for k in range(4))
    near = np.asarray(fn(i, j, jnp.asarray(theta)[a], jnp.asarray(phi)[b]))
    return near < ZERO_MARGIN_TOL


REFERENCE_PER_CODE = 200  # sampled cells of each code past the part-only tests (all where fewer)


def test_the_fused_map_is_the_float64_reference_map(mapped):
    """The float64 map, its fused tests in float32 and its close calls re-decided in float64, equals the
    float64 reference predicate (`maps.reference.cell_codes`) cell for cell, code and candidate, on a
    sample of every code's cells (the reference costs ~10³ fused cells each), except where the
    reference itself is decided by round-off (a margin within `ZERO_MARGIN_TOL` of 0: the flange's
    capsule exactly the clearance above the table, in both computations); at the task's table point
    and at one near the edge of the reach (the elbow stretched, the limits binding)."""
    model, mm, fmap = mapped
    assert driver.cells_kind(mm) == "panda" and "cells_panda_for_float64" in driver.kernels_for(mm).names()
    layout = mtypes.layout_of(model, jnp.float64)
    codes = fmap.rejected_by
    rng = np.random.default_rng(1)
    picked = []
    for code in (0, HAND_TABLE, IK, ARM_TABLE, ARM_PART):
        where = np.argwhere(codes == code)
        picked.append(where[rng.choice(len(where), min(REFERENCE_PER_CODE, len(where)), replace=False)])
    cells = np.concatenate(picked)
    theta, phi = frames_grid(N), frames_grid(N)
    fn = jax.jit(jax.vmap(lambda a, b, t, p: ref.cell_codes(mm, layout, a, b, t, p)))
    want, want_branch = (
        np.asarray(x)
        for x in fn(
            jnp.asarray(cells[:, 0]),
            jnp.asarray(cells[:, 1]),
            jnp.asarray(theta[cells[:, 2]]),
            jnp.asarray(phi[cells[:, 3]]),
        )
    )
    got, got_branch = codes[tuple(cells.T)], fmap.branch[tuple(cells.T)]
    differ = cells[(got != want) | (got_branch != np.where(want == 0, want_branch, -1))]
    assert np.all(_round_off_decided(mm, layout, differ)), differ[:5]
    # the codes in at most 1 % of the cells; the first feasible candidate wherever round-off decides
    # which of candidates tied at 0 passes first (the kernel decides the flange's capsule once per cell)
    assert np.count_nonzero(got != want) <= 0.01 * len(cells)
    assert {0, IK} <= set(want.tolist()) and len(np.unique(want_branch[want == 0])) >= 2


def _capsule_margins(mm, layout, cells: np.ndarray) -> dict[str, np.ndarray]:
    """The float64 reference's margins of cells (i, j, a, b): hand-table (n,), IK (n, K), and per
    candidate and capsule the table's and the part's (n, K, n_capsule), each capsule placed by the
    candidate's FK (`maps.reference.cell_margins`' terms, per capsule)."""
    robot = mm.model.robot
    theta, phi = frames_grid(N), frames_grid(N)

    def one(a, b, t, p):
        m = ref.cell_margins(mm, layout, a, b, t, p)
        T_wo = ref.T_world_object_at(mm, b, p, layout.table_point)
        center, half = ref.table_box(layout, mm)
        a_r, b_r = robot.link_capsules(m["q"])
        R, pw = layout.T_world_root[:3, :3], layout.T_world_root[:3, 3]
        a_w, b_w = a_r @ R.T + pw[None, None], b_r @ R.T + pw[None, None]
        table = ref.capsule_box_gaps(mm, a_w, b_w, center, half) - mm.clearance
        a_b, b_b = ref.part_box_frame(mm, layout.T_world_root, T_wo, a_r, b_r)
        zero, part_half = jnp.zeros(3), jnp.asarray(mm.partbox_half)
        part = ref.capsule_box_gaps(mm, a_b, b_b, zero, part_half) - mm.clearance
        return {"hand": m["hand_table"], "ik": m["ik"], "table": table, "part": part}

    i, j, a, b = (jnp.asarray(cells[:, k]) for k in range(4))
    out = jax.jit(jax.vmap(one))(i, j, jnp.asarray(theta)[a], jnp.asarray(phi)[b])
    return {k: np.asarray(v) for k, v in out.items()}


def test_the_fixed_capsules_are_decided_once_per_cell_in_float64(monkeypatch):
    """The capsules no IK candidate moves (the base's, the flange's: `fused.capsule_plan`) are decided
    once per cell in float64 (`fused.fixed_scene`, `RowScene.fixed_status`), finally: their verdicts
    against the table and the part are the float64 reference's (by each valid candidate's FK) wherever
    its margin is farther than `ZERO_MARGIN_TOL` from 0, and the cells where they are tied at 0 (the
    flange's capsule exactly the clearance above the table) are not close calls unless another
    margin of theirs is within 1e-3 of 0 (m or rad)."""
    model = load_model(load_task(TASK).with_overrides(resolution=(N, N)))  # the map's kernels are warm
    mm = mtypes.map_model(model)
    layout = mtypes.layout_of(model, jnp.float64)
    plan = driver.kernels_for(mm).tables.capsules
    fixed = [c for c, e in enumerate(plan) if e[0] in ("root", "flange")]
    assert any(plan[c][0] == "flange" for c in fixed)
    # the close calls the map sends to the reference
    flagged: list[np.ndarray] = []
    own = driver.recompute_close_calls

    def spy(mm, lay, i, j, theta, phi, rows, cols, codes, branch):
        a = np.abs(theta[rows][:, None] - frames_grid(N)[None]).argmin(axis=1)
        b = np.abs(phi[cols][:, None] - frames_grid(N)[None]).argmin(axis=1)
        flagged.append(np.stack([i[rows], j[rows], a, b], axis=1))
        return own(mm, lay, i, j, theta, phi, rows, cols, codes, branch)

    monkeypatch.setattr(driver, "recompute_close_calls", spy)
    fmap = grid.compute_map(mm, layout, N, N, progress=False)
    close = {tuple(c) for c in np.concatenate(flagged)} if flagged else set()
    # the cells past the hand's tests, where the arm's verdicts matter
    cells = np.argwhere(np.isin(fmap.rejected_by, (0, IK, ARM_TABLE, ARM_PART)))
    rng = np.random.default_rng(2)
    cells = cells[rng.choice(len(cells), min(300, len(cells)), replace=False)]
    m = _capsule_margins(mm, layout, cells)
    theta, phi = frames_grid(N), frames_grid(N)
    i, j, a, b = (jnp.asarray(cells[:, k]) for k in range(4))
    st = jax.jit(
        jax.vmap(
            lambda i_, j_, t_, p_: fused.fixed_scene(
                mm, layout, i_[None], j_[None], t_[None], jnp.cos(p_)[None], jnp.sin(p_)[None]
            ).fixed_status(plan, None)
        )
    )(i, j, jnp.asarray(theta)[a], jnp.asarray(phi)[b])
    table_clear, table_fail, part_clear, part_fail = (np.asarray(x).reshape(-1) for x in st)
    assert np.all(table_clear != table_fail) and np.all(part_clear != part_fail)  # final: no close calls
    valid = m["ik"] > 0
    checked = ties = 0
    for name, verdict in (("table", table_clear), ("part", part_clear)):
        g = m[name][:, :, fixed].min(axis=2)  # (n, K): the fixed capsules' margin per candidate
        decided = valid & (np.abs(g) > ZERO_MARGIN_TOL)
        rows, ks = np.nonzero(decided)
        np.testing.assert_array_equal(verdict[rows], g[rows, ks] > 0)
        checked += len(rows)
        ties += int((valid & (np.abs(g) <= ZERO_MARGIN_TOL)).any(axis=1).sum())
    assert checked > 500 and ties >= 20, (checked, ties)
    # a cell whose fixed capsules are tied at 0 and whose other margins are far from 0 (or tied too)
    tied = (valid & (np.abs(m["table"][:, :, fixed]).min(axis=2) <= ZERO_MARGIN_TOL)).any(axis=1)
    per_cand = np.concatenate([m["table"], m["part"]], axis=2)
    far = lambda x: (np.abs(x) <= ZERO_MARGIN_TOL) | (np.abs(x) > 1e-3)  # noqa: E731
    clean = (
        far(m["hand"])
        & far(m["ik"]).all(axis=1)
        & np.where(valid[:, :, None], far(per_cand), True).all(axis=(1, 2))
    )
    # before, every such cell was a close call; now only where a candidate's own float32 tests are
    # within their round-off bound (its solver's conditioning: `fused.panda_block`)
    sent = np.array([tuple(c) in close for c in cells])
    n_tied = np.count_nonzero(tied & clean)
    assert n_tied >= 20 and np.count_nonzero(sent & tied & clean) <= 0.1 * n_tied, (n_tied, sent.sum())
