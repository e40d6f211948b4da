"""Every check of a ``regrasp-plan/2`` (or ``/4``) plan's motions, from the plan's JSON and the files it names alone.

Nothing of the planner or of ``regrasp_jax.motion`` is used. Per motion and per sample (docs/outputs.md,
"Plan JSON, version 2"): the schema of the fields; times strictly increasing; consecutive samples at
most ``MAX_STEP`` apart per joint; each motion starting at the last sample of the one before (the first
at ``q_home``); joint limits (the URDF's, read again); velocities and accelerations by finite
differences, each motion from rest to rest, within the plan's ``limits`` plus ``LIMIT_SLACK``; the
gripper events at the plan's own grasp configurations; and collisions: the arm's links (the verifier's
own collision geometry, `PlanChecker.arm_clear_of`) clear of the table and every situation obstacle,
the hand boxes at the motion's ``opening`` clear of those boxes and of the resting part, a held part
(posed ``FK(q) · inv(T_object_flange)``) clear of those boxes and of the arm. Where the part rests is
followed from the events alone: at the pick (or held at ``q_home``), then where each release leaves it.
Contacts with the part and its support are allowed within ``NEAR_REST`` of a grasp end: the last
centimetre of an approach, the first of a retreat.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from regrasp_jax.tolerances import CLEARANCE, POSE_TOL
from regrasp_jax.verify.checks import Check, box_separation, triangles_overlap_box
from regrasp_jax.verify.plan_checks import PlanChecker
from regrasp_jax.verify.scene import (
    SceneError,
    hand_from_dict,
    load_arm,
    load_part,
    situation_boxes,
    table_box,
)

MAX_STEP = 0.01  # rad: the contract's largest step between consecutive samples, per joint
LIMIT_SLACK = 0.05  # finite-difference velocities/accelerations may exceed the limits by 5 % (the contract's)
NEAR_REST = 0.01  # m: contacts allowed within this of a grasp end (the contract's 1 cm)
CONTINUITY = 1e-9  # rad: a motion starts where the one before ended (the same sample, written twice)
KINDS = ("transit", "approach", "retreat", "transfer")
EVENTS = (None, "grasp", "release")
MOTION_SCHEMAS = ("regrasp-plan/2", "regrasp-plan/4")  # with motions: a 6-joint arm's, any other's


def _fd(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference velocities (n−1, n_joints) and accelerations (n, n_joints), the arm at rest before and after."""
    h = np.diff(t)
    v = np.diff(q, axis=0) / h[:, None]
    z = np.zeros((1, q.shape[1]))
    vv = np.concatenate([z, v, z])
    hh = np.concatenate([h[:1], h, h[-1:]])
    return v, np.diff(vv, axis=0) / (0.5 * (hh[:-1] + hh[1:]))[:, None]


def _aabb(T: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounds (3,), (3,) of a box posed T (4, 4) with half extents (3,)."""
    r = np.abs(T[:3, :3]) @ half
    return T[:3, 3] - r, T[:3, 3] + r


def check_motions(data: dict[str, Any], *, part_bytes: bytes | None = None) -> list[Check]:
    """The motion checks of a ``regrasp-plan/2`` (or ``/4``: an arm of n ≠ 6 joints) object (see the module doc)."""
    checks: list[Check] = []

    def add(name: str, ok: bool, detail: str) -> None:
        checks.append(Check(name, bool(ok), detail))

    motions = data.get("motions")
    if data.get("schema") not in MOTION_SCHEMAS or not isinstance(motions, list):
        return [Check("motions", False, f"not a {' or '.join(MOTION_SCHEMAS)} object with a list of motions")]
    task = data["task"]
    try:
        part, _ = load_part(task, part_bytes)
        hand = hand_from_dict(data["gripper"])
        arm = load_arm(task)
    except SceneError as error:
        return [Check("motions: files", False, str(error))]
    T_world_root = np.asarray(task["robot_base"], dtype=np.float64)
    pc = PlanChecker(part, hand, arm, T_world_root, table_box(task))
    assert pc.table is not None
    boxes = [pc.table]
    for key, sub in (("start", "pick"), ("goal", "place")):
        if sub in task[key]:
            boxes += situation_boxes(task[key][sub])
    aabbs = [_aabb(o.T_world_box, o.half) for o in boxes]
    grasps = data["grasps"]
    n_joint = len(arm.lower)
    limits = data.get("limits") or {}
    v_max = np.asarray(limits.get("velocity", []), dtype=np.float64)
    a_max = np.asarray(limits.get("acceleration", []), dtype=np.float64)
    add(
        "motions: limits",
        bool(
            v_max.shape == (n_joint,)
            and a_max.shape == (n_joint,)
            and np.all(v_max > 0)
            and np.all(a_max > 0)
        ),
        f"velocity {v_max.round(3).tolist()} rad/s, acceleration {a_max.round(3).tolist()} rad/s²",
    )
    if not checks[-1].ok:
        return checks
    q_home = np.asarray(data.get("q_home") or [], dtype=np.float64)
    add("motions: q_home", q_home.shape == (n_joint,), f"{q_home.size} joint values for {n_joint} joints")
    if not checks[-1].ok:
        return checks

    # grasp configurations of the plan: where the gripper may act
    grasp_qs = [
        np.asarray(q, dtype=np.float64) for q in (data.get("q_start"), data.get("q_goal")) if q is not None
    ]
    for p in data["placements"]:
        grasp_qs += [np.asarray(p["q_place"], dtype=np.float64), np.asarray(p["q_pick"], dtype=np.float64)]

    held: int | None = None
    rest = None
    if "pick" in task["start"]:
        rest = np.asarray(task["start"]["pick"]["T_world_object"], dtype=np.float64)
    else:
        held = 0
    prev_q, prev_t, prev_event = q_home, None, None
    worst = {"step": 0.0, "v": 0.0, "a": 0.0}
    world_tris = part.triangles
    for k, m in enumerate(motions):
        name = f"motion {k} ({m.get('kind')})"
        try:
            t = np.asarray(m["t"], dtype=np.float64)
            q = np.asarray(m["q"], dtype=np.float64)
            opening = float(m["opening"])
        except (KeyError, TypeError, ValueError) as error:
            add(f"{name}: fields", False, f"malformed ({error})")
            return checks
        ok = (
            m.get("kind") in KINDS
            and m.get("event_after") in EVENTS
            and q.ndim == 2
            and q.shape[1:] == (n_joint,)
        )
        ok = (
            ok
            and t.shape == (len(q),)
            and len(q) >= 1
            and bool(np.all(np.isfinite(q)) and np.all(np.isfinite(t)))
        )
        add(f"{name}: fields", ok, f"{len(q)} samples of {q.shape[1:] if q.ndim == 2 else '?'} joints")
        if not ok:
            return checks
        expected_hold = held
        add(
            f"{name}: holding",
            m.get("holding") == expected_hold and (expected_hold is None or 0 <= expected_hold < len(grasps)),
            f"holds {m.get('holding')}, the events so far leave {expected_hold}",
        )
        jump0 = float(np.max(np.abs(q[0] - prev_q)))
        add(f"{name}: continuity", jump0 <= CONTINUITY, f"starts {jump0:.2e} rad from where the arm was")
        increasing = bool(np.all(np.diff(t) > 0)) and (prev_t is None or t[0] >= prev_t)
        add(f"{name}: time", increasing, "times strictly increasing, from the previous motion's end")
        steps = np.abs(np.diff(q, axis=0)).max(axis=1) if len(q) > 1 else np.zeros(0)
        big = float(steps.max()) if steps.size else 0.0
        worst["step"] = max(worst["step"], big)
        if big > MAX_STEP:
            s = int(np.argmax(steps))
            add(
                f"{name}: joint step",
                False,
                f"a joint jumps {big:.4f} rad between samples {s} and {s + 1} (at most {MAX_STEP})",
            )
        inside = (q >= arm.lower - 1e-9) & (q <= arm.upper + 1e-9)
        if not inside.all():
            s, j = np.argwhere(~inside)[0]
            add(
                f"{name}: joint limits",
                False,
                f"sample {s}: joint {j + 1} at {q[s, j]:.4f} rad, outside its limits",
            )
        if len(q) > 1:
            v, a = _fd(t, q)
            rv, ra = float(np.max(np.abs(v) / v_max)), float(np.max(np.abs(a) / a_max))
            worst["v"], worst["a"] = max(worst["v"], rv), max(worst["a"], ra)
            if rv > 1 + LIMIT_SLACK:
                s_v, j = (int(x) for x in np.unravel_index(int(np.argmax(np.abs(v) / v_max)), v.shape))
                add(
                    f"{name}: velocity",
                    False,
                    f"joint {j + 1} at {abs(v[s_v, j]):.3f} rad/s after sample {s_v}, over its limit {v_max[j]:.3f} (+5 %)",
                )
            if ra > 1 + LIMIT_SLACK:
                s_a, j = (int(x) for x in np.unravel_index(int(np.argmax(np.abs(a) / a_max)), a.shape))
                add(
                    f"{name}: acceleration",
                    False,
                    f"joint {j + 1} at {abs(a[s_a, j]):.3f} rad/s² at sample {s_a}, over its limit {a_max[j]:.3f} (+5 %)",
                )

        # collisions, sample by sample
        T_wf_all = np.stack([arm.link_poses(qs, T_world_root)[arm.flange_link] for qs in q])
        end = {"approach": -1, "retreat": 0}.get(str(m["kind"]))
        near = np.zeros(len(q), dtype=bool)
        if end is not None:
            near = np.linalg.norm(T_wf_all[:, :3, 3] - T_wf_all[end, :3, 3], axis=1) <= NEAR_REST + 1e-9
        T_of = np.asarray(grasps[held]["T_object_flange"], dtype=np.float64) if held is not None else None
        failure = ""
        for s in range(len(q)):
            ok_arm, why = pc.arm_clear_of(q[s], boxes)
            if not ok_arm:
                failure = f"sample {s}: the arm: {why}"
                break
            T_wf = T_wf_all[s]
            hand_boxes = [(b.name, T_wf @ b.T_flange_box, b.half) for b in hand.boxes_at(opening)]
            for label, T_b, h_b in hand_boxes:
                lo_b, hi_b = _aabb(T_b, h_b)
                for o_k, o in enumerate(boxes):
                    lo_o, hi_o = aabbs[o_k]
                    if np.any(lo_b - hi_o > CLEARANCE) or np.any(lo_o - hi_b > CLEARANCE):
                        continue  # their bounding boxes are apart by more than the clearance: so are they
                    gap = box_separation(T_b, h_b, o.T_world_box, o.half)
                    if gap < CLEARANCE - POSE_TOL:
                        where = "the table" if o_k == 0 else f"obstacle box {o_k}"
                        failure = f"sample {s}: the hand's {label} {gap * 1e3:.2f} mm from {where}"
                        break
                if failure:
                    break
                if held is None and rest is not None and not near[s]:
                    tris = world_tris @ rest[:3, :3].T + rest[:3, 3]
                    lo_p, hi_p = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
                    if np.any(lo_b - hi_p > CLEARANCE) or np.any(lo_p - hi_b > CLEARANCE):
                        continue
                    if np.any(triangles_overlap_box(tris, T_b, h_b + CLEARANCE - POSE_TOL)):
                        failure = f"sample {s}: the open hand's {label} within {CLEARANCE * 1e3:g} mm of the resting part"
                        break
            if failure:
                break
            if T_of is not None:
                T_wo = T_wf @ np.linalg.inv(T_of)
                tris = world_tris @ T_wo[:3, :3].T + T_wo[:3, 3]
                lo_p, hi_p = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
                if not near[s]:
                    for o_k, o in enumerate(boxes):
                        lo_o, hi_o = aabbs[o_k]
                        if np.any(lo_p - hi_o > CLEARANCE) or np.any(lo_o - hi_p > CLEARANCE):
                            continue
                        if np.any(triangles_overlap_box(tris, o.T_world_box, o.half + CLEARANCE - POSE_TOL)):
                            where = "the table" if o_k == 0 else f"obstacle box {o_k}"
                            failure = f"sample {s}: the held part within {CLEARANCE * 1e3:g} mm of {where}"
                            break
                if failure:
                    break
                ok_part, why = pc.arm_clear_of_part(q[s], T_wo)
                if not ok_part:
                    failure = f"sample {s}: the held part and the arm: {why}"
                    break
        add(f"{name}: collisions", not failure, failure or f"{len(q)} samples clear")

        event = m.get("event_after")
        if event is not None:
            d = min((float(np.max(np.abs(q[-1] - g))) for g in grasp_qs), default=math.inf)
            add(
                f"{name}: {event} configuration",
                d <= CONTINUITY,
                f"ends {d:.2e} rad from the plan's nearest grasp configuration",
            )
        if event == "grasp":
            if held is not None:
                add(f"{name}: grasp", False, "grasps while holding the part")
            n_grasped = sum(1 for mm in motions[: k + 1] if mm.get("event_after") == "grasp")
            held = n_grasped - 1 if "pick" in task["start"] else n_grasped
            rest = None
        elif event == "release":
            if held is None:
                add(f"{name}: release", False, "releases without holding the part")
            else:
                rest = T_wf_all[-1] @ np.linalg.inv(
                    np.asarray(grasps[held]["T_object_flange"], dtype=np.float64)
                )
            held = None
        prev_q, prev_t, prev_event = q[-1], t[-1], event
    del prev_event
    cycle = float(motions[-1]["t"][-1]) if motions else 0.0
    add(
        "motions: cycle time",
        abs(float(data.get("cycle_time", -1.0)) - cycle) <= 1e-9,
        f"{cycle:.3f} s, the last t",
    )
    add(
        "motions: samples",
        worst["step"] <= MAX_STEP and worst["v"] <= 1 + LIMIT_SLACK and worst["a"] <= 1 + LIMIT_SLACK,
        f"largest step {worst['step']:.4f} rad, velocity {100 * worst['v']:.0f} %, acceleration "
        f"{100 * worst['a']:.0f} % of the limits",
    )
    return checks
