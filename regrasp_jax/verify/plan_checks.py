"""Every check of a ``regrasp-plan/1`` plan (or ``/3``: an arm of n ≠ 6 joints), from the plan's JSON and
the files it names alone.

Nothing of the planner is used: not its grasp classes, placements, maps, kinematics nor its plan code.
The part comes from ``task.object_file`` (trimesh, SHA-256 checked), the hand from the plan's
``gripper`` object (compared with ``task.gripper_file``), the arm from ``task.robot_file``
(its own reader and forward kinematics). The meaning of each field and of the three tolerances is docs/outputs.md's.

Per grasp the hand is placed at ``T_object_flange`` with the jaw at ``width`` and measured against the
part's triangles: each pad touches the part, the part's thickness between the two contacts along
``hand_k`` is the width, the line of squeeze meets both contacts, the pads cover the gripper's minimum
area, and no box of the hand sits in the part deeper than the contact tolerance. Per put-down: the
part rests on a facet at the table point, its centre of mass over the support polygon, and the arm's
joint vectors reach the flange pose within their limits, hand and arm clear of the table, and the arm
clear of the part resting there; at a ``pick`` start or ``place`` goal, clear of its obstacles. The arm
is the URDF's own collision geometry, every element of every chain link (boxes, cylinders, spheres,
capsules and meshes), measured with python-fcl.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely

from regrasp_jax.tolerances import AREA_ROUNDOFF, CLEARANCE, CONTACT_TOL, POSE_TOL, RETREAT, ROUNDOFF
from regrasp_jax.verify.checks import Check, box_separation, penetration_depth
from regrasp_jax.verify.contact import finger_pad, pad_contact
from regrasp_jax.verify.scene import (
    FINGERS,
    Arm,
    Hand,
    LinkDistance,
    Obstacle,
    Part,
    SceneError,
    gripper_file_differences,
    hand_from_dict,
    load_arm,
    load_part,
    mesh_solid,
    rigid_error,
    situation_boxes,
    table_box,
)

KINDS = ("face-face", "face-edge", "face-vertex")  # docs/outputs.md, grasp classes
# docs/outputs.md: the plan schemas and their arms' joint count (None: n ≠ 6, the plan's own "n_joints")
PLAN_SCHEMAS: dict[str, int | None] = {
    "regrasp-plan/1": 6,
    "regrasp-plan/2": 6,
    "regrasp-plan/3": None,
    "regrasp-plan/4": None,
}
MIN_STABILITY_MARGIN = 1e-3  # m: placement classes keep the centre of mass this far inside (docs/outputs.md)
_TOUCHING_Z = (
    1e-6  # m: a vertex this close to the table top rests on it (float32 STL coordinates round to ~1e-8)
)
_DOWN = np.array([0.0, 0.0, -1.0])
EXACT_WITHIN = (
    0.05  # m beyond the clearance: farther, a non-convex mesh's distance may be its hull's (a bound)
)


# What an arm check says of a plan made with the arm's collision checks off: passed, and saying so.
NOT_CHECKED = "NOT CHECKED: the plan was made with arm_collision: false (--no-arm-collision)"


class PlanChecker:
    """The checks of one plan's steps, for its part, hand, arm and table."""

    def __init__(
        self,
        part: Part,
        hand: Hand,
        arm: Arm | None,
        T_world_root: np.ndarray,
        table: Obstacle | None,
        *,
        contact_tol: float = CONTACT_TOL,
        clearance: float = CLEARANCE,
        arm_collision: bool = True,
    ):
        self.part, self.hand, self.arm = part, hand, arm
        self.arm_collision = arm_collision  # False: the plan was made without arm collision checks
        self.T_world_root = np.asarray(T_world_root, dtype=np.float64)
        self.table = table
        self.contact_tol, self.clearance = contact_tol, clearance

    # -- one grasp -----------------------------------------------------------------------------------
    def grasp_checks(self, label: str, grasp: dict[str, Any]) -> list[Check]:
        """The checks of one ``grasps[s]`` entry: pose, pads, width, squeeze line, area, hand vs part."""
        tol = self.contact_tol
        T = np.asarray(grasp["T_object_flange"], dtype=np.float64)
        width = float(grasp["width"])
        out = [Check(f"{label}: class pose", *self._class_pose(T, float(grasp["theta"])))]
        if rigid_error(T) > POSE_TOL:
            return out  # nothing else can be measured on a pose that is no pose
        boxes = self.hand.boxes_at(width)
        contacts, pads = {}, {}
        for box in boxes:
            if box.name not in FINGERS:
                continue
            pad = finger_pad(box, T, self.hand.hand_k)
            if isinstance(pad, str):
                out.append(Check(f"{label}: {box.name} touches the part", False, pad))
                continue
            pads[box.name], contacts[box.name] = pad, pad_contact(self.part, pad, tol)
        for finger, c in contacts.items():
            if c.nearest is None:
                ok, detail = (
                    False,
                    f"the {finger} pad does not touch the part: nothing of the part is under it",
                )
            else:
                ok = abs(c.nearest) <= tol
                where = "behind" if c.nearest < -ROUNDOFF else "in front of"
                detail = (
                    f"the part's nearest point under the {finger} pad is {abs(c.nearest) * 1e3:.3f} mm {where} "
                    f"the pad face (touching: within {tol * 1e3:.2f} mm)"
                )
                if not ok:
                    detail = f"the {finger} pad does not touch the part: " + detail
            out.append(Check(f"{label}: {finger} touches the part", ok, detail))
        if len(contacts) == 2:
            out.append(Check(f"{label}: width", *self._width(width, pads, contacts)))
            C = T[:3, :3] @ self.hand.grasp_point + T[:3, 3]
            out.append(Check(f"{label}: closing axis", *self._closing_axis(C, pads, contacts)))
            out.append(Check(f"{label}: pad area", *self._area(str(grasp["kind"]), contacts)))
        out.append(Check(f"{label}: hand vs part", *self._hand_in_part(T, boxes)))
        return out

    def _class_pose(self, T: np.ndarray, theta: float) -> tuple[bool, str]:
        """A rigid flange pose whose hand axis i is the class frame's at ϑ (docs/outputs.md, "Grasp classes, exactly")."""
        err = rigid_error(T)
        if err > POSE_TOL:
            return False, f"T_object_flange is not a rigid transform (error {err:.2e})"
        T_object_hand = T @ self.hand.T_flange_hand
        i, k = T_object_hand[:3, 0], T_object_hand[:3, 2]
        ref = np.array([1.0, 0.0, 0.0]) if abs(k[0]) <= 0.9 else np.array([0.0, 1.0, 0.0])
        u = ref - (ref @ k) * k
        u /= np.linalg.norm(u)
        v = np.cross(k, u)
        dev = float(np.max(np.abs(i - (math.cos(theta) * u + math.sin(theta) * v))))
        return (
            dev <= POSE_TOL,
            f"hand axis i is ϑ = {math.degrees(theta):.3f}° from u about the closing axis to {dev:.1e}",
        )

    def _width(self, width: float, pads: dict, contacts: dict) -> tuple[bool, str]:
        """The opening is in the gripper's range and equals the part's thickness between the contacts along hand_k."""
        plus, minus = contacts["finger+"], contacts["finger-"]
        if plus.nearest is None or minus.nearest is None:
            return False, "a pad has no part under it: no thickness to measure"
        k = pads["finger-"].normal  # hand_k in the part's frame (finger- presses along +k)
        between_pads = float((pads["finger+"].center - pads["finger-"].center) @ k)
        measured = between_pads - plus.nearest - minus.nearest
        in_range = self.hand.min_opening - ROUNDOFF <= width <= self.hand.max_opening + ROUNDOFF
        ok = in_range and abs(measured - width) <= self.contact_tol
        return ok, (
            f"width {width * 1e3:.3f} mm, the part between the contacts {measured * 1e3:.3f} mm along hand_k "
            f"(to {self.contact_tol * 1e3:.2f} mm); opening range "
            f"[{self.hand.min_opening * 1e3:.1f}, {self.hand.max_opening * 1e3:.1f}] mm"
        )

    def _closing_axis(self, C: np.ndarray, pads: dict, contacts: dict) -> tuple[bool, str]:
        """The line through the grasp point along hand_k passes within the tolerance of both contacts."""
        gaps = {}
        for finger in FINGERS:
            xy = pads[finger].coords(C)[:2]
            geom = contacts[finger].contact
            gaps[finger] = math.inf if geom.is_empty else float(geom.distance(shapely.Point(*xy)))
        ok = all(g <= self.contact_tol for g in gaps.values())
        return ok, "squeeze line to the contacts: " + ", ".join(
            f"{f} {g * 1e3:.3f} mm" if math.isfinite(g) else f"{f} none" for f, g in gaps.items()
        )

    def _area(self, kind: str, contacts: dict) -> tuple[bool, str]:
        """Contact area under the pads ≥ the minimum: under both (face-face), under the face's pad (otherwise)."""
        need = self.hand.min_contact_area
        a_plus, a_minus = contacts["finger+"].area, contacts["finger-"].area
        if kind not in KINDS:
            return False, f"unknown grasp kind {kind!r}"
        got = min(a_plus, a_minus) if kind == "face-face" else max(a_plus, a_minus)
        which = "under each pad" if kind == "face-face" else "under the face's pad"
        return got >= need - AREA_ROUNDOFF, (
            f"{kind}: finger+ {a_plus * 1e4:.3f} cm², finger- {a_minus * 1e4:.3f} cm²; "
            f"{which} ≥ {need * 1e4:.3f} cm²"
        )

    def _hand_in_part(self, T: np.ndarray, boxes: list) -> tuple[bool, str]:
        """No box of the hand (jaw closed at the width) has points deeper in the part than the contact tolerance."""
        worst, name = 0.0, ""
        for b in boxes:
            depth = penetration_depth(
                self.part.triangles, self.part.contains, T @ b.T_flange_box, b.half, self.contact_tol
            )
            if depth > worst:
                worst, name = depth, b.name
        if worst > 0.0:
            return (
                False,
                f"{name} sits {worst * 1e3:.3f} mm deep in the part (allowed {self.contact_tol * 1e3:.2f} mm)",
            )
        return True, f"no box of the hand deeper than {self.contact_tol * 1e3:.2f} mm in the part"

    # -- arm and hand in the cell --------------------------------------------------------------------
    def pose_matches(self, q: Any, T_world_flange: np.ndarray) -> tuple[bool, str]:
        """FK(q) equals the planned flange pose entry by entry, and q is within the joint limits."""
        assert self.arm is not None
        q = np.asarray(q, dtype=np.float64)
        if q.shape != self.arm.lower.shape:
            return False, f"{q.size} joint values for a chain of {self.arm.lower.size} joints"
        fk = self.arm.link_poses(q, self.T_world_root)[self.arm.flange_link]
        err = float(np.max(np.abs(fk - T_world_flange)))
        inside = bool(np.all(q >= self.arm.lower - 1e-9) and np.all(q <= self.arm.upper + 1e-9))
        return (
            err <= POSE_TOL and inside,
            f"pose error {err:.2e}, joints {'within' if inside else 'OUTSIDE'} limits",
        )

    def hand_boxes_world(
        self, T_world_flange: np.ndarray, width: float
    ) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, T_world_box, half) of the hand closed at ``width``, opened, and opened and backed off."""
        opened = min(width + 2.0 * RETREAT, self.hand.max_opening)
        out = []
        for state, w, back in (("closed", width, 0.0), ("open", opened, 0.0), ("retreat", opened, RETREAT)):
            for b in self.hand.boxes_at(w):
                T = b.T_flange_box.copy()
                T[:3, 3] -= back * self.hand.hand_i
                out.append((f"{b.name}/{state}", T_world_flange @ T, b.half))
        return out

    def hand_clear_of(
        self, T_world_flange: np.ndarray, width: float, boxes: list[Obstacle]
    ) -> tuple[bool, str]:
        """The hand (three states) clear of the boxes by the clearance."""
        gap, name = np.inf, ""
        for label, T_h, h_h in self.hand_boxes_world(T_world_flange, width):
            for o in boxes:
                g = box_separation(T_h, h_h, o.T_world_box, o.half + self.clearance)
                if g < gap:
                    gap, name = g, label
        return bool(gap > 0), f"smallest gap {gap * 1e3:.2f} mm ({name})"

    def arm_clear_of(self, q: Any, boxes: list[Obstacle]) -> tuple[bool, str]:
        """Every chain link's collision geometry (the URDF's primitives and meshes, fcl) at q farther than
        the clearance from the boxes; a failure names the link, and ``arm-table`` or ``arm-obstacle``."""
        assert self.arm is not None
        if not self.arm_collision:
            return True, NOT_CHECKED
        found = self.arm.distances_to_boxes(
            np.asarray(q, dtype=np.float64),
            self.T_world_root,
            boxes,
            exact_within=self.clearance + EXACT_WITHIN,
        )
        names = ["the table" if o is self.table else f"obstacle {k}" for k, o in enumerate(boxes)]
        tags = ["arm-table" if o is self.table else "arm-obstacle" for o in boxes]
        return self._arm_verdict(found, names, tags)

    def arm_clear_of_part(self, q: Any, T_world_object: np.ndarray) -> tuple[bool, str]:
        """The chain links (the arm, not the hand) at q farther than the clearance from the part resting at
        T_world_object (4, 4), its mesh against theirs (fcl); a failure names the link and ``arm-part``."""
        assert self.arm is not None
        if not self.arm_collision:
            return True, NOT_CHECKED
        part = mesh_solid("the part", self.part.vertices, self.part.faces)
        part.place(np.asarray(T_world_object, dtype=np.float64))
        found = self.arm.distances(
            np.asarray(q, dtype=np.float64),
            self.T_world_root,
            [part],
            exact_within=self.clearance + EXACT_WITHIN,
        )
        return self._arm_verdict(found, ["the part"], ["arm-part"])

    def _arm_verdict(self, found: list[LinkDistance], names: list[str], tags: list[str]) -> tuple[bool, str]:
        """Passed when every link is farther than the clearance; the message names each link that is not."""
        assert self.arm is not None
        if not names:
            return True, "nothing to be clear of"
        if not found:
            return True, "the URDF gives the chain no collision geometry: nothing of the arm to measure"
        bad = sorted((d for d in found if d.distance <= self.clearance), key=lambda d: d.distance)
        if bad:
            return False, "; ".join(
                f"{d.link} {-d.distance * 1e3:.2f} mm into {names[d.other]} ({tags[d.other]})"
                if d.distance < 0.0
                else f"{d.link} within {d.distance * 1e3:.2f} mm of {names[d.other]}, under the "
                f"{self.clearance * 1e3:g} mm clearance ({tags[d.other]})"
                for d in bad
            )
        worst = min(found, key=lambda d: d.distance)
        at_least = "" if worst.exact else "at least "
        return (
            True,
            f"smallest gap {at_least}{worst.distance * 1e3:.2f} mm ({worst.link}, {names[worst.other]})",
        )

    # -- the part on the table -----------------------------------------------------------------------
    def stable_on_table(self, T_world_object: np.ndarray, H: np.ndarray) -> tuple[bool, str]:
        """The part rests on the table top on ≥ 3 points spanning an area, its centre of mass ≥ 1 mm inside them."""
        err = rigid_error(T_world_object)
        if err > POSE_TOL:
            return False, f"T_world_object is not a rigid transform (error {err:.2e})"
        R, t = T_world_object[:3, :3], T_world_object[:3, 3]
        v = self.part.vertices @ R.T + t
        lowest = float(v[:, 2].min())
        if abs(lowest - H[2]) > POSE_TOL:
            return False, f"the part's lowest point is {(lowest - H[2]) * 1e3:.4f} mm above the table top"
        support = shapely.MultiPoint(v[np.abs(v[:, 2] - H[2]) <= _TOUCHING_Z][:, :2]).convex_hull
        if support.area <= 0.0:
            return False, "the part touches the table on a point or a line only"
        com = R @ self.part.center_of_mass + t
        p = shapely.Point(com[:2])
        margin = float(support.exterior.distance(p)) if support.contains(p) else -float(support.distance(p))
        return margin >= MIN_STABILITY_MARGIN - ROUNDOFF, (
            f"centre of mass {margin * 1e3:.2f} mm inside the support polygon (at least {MIN_STABILITY_MARGIN * 1e3:g} mm)"
        )

    def placement_pose(self, T_world_object: np.ndarray, phi: float, H: np.ndarray) -> tuple[bool, str]:
        """``T_world_object = Trans(H) · Rz(φ) · R_j · Trans(−H_j)`` (docs/outputs.md, "Placements, exactly")."""
        if rigid_error(T_world_object) > POSE_TOL:
            return False, "T_world_object is not a rigid transform"
        R = T_world_object[:3, :3]
        n = R.T @ _DOWN  # the support facet's outward normal n_j, in the part's frame
        c = float(n @ _DOWN)
        if c < -1.0 + 1e-12:  # n_j = +z: π about x
            R_j = np.diag([1.0, -1.0, -1.0])
        else:
            w = np.cross(n, _DOWN)
            K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
            R_j = np.eye(3) + K + K @ K / (1.0 + c)
        cp, sp = math.cos(phi), math.sin(phi)
        Rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
        turn = float(np.max(np.abs(R - Rz @ R_j)))
        com = R @ self.part.center_of_mass + T_world_object[:3, 3]
        off = float(np.max(np.abs(com[:2] - H[:2])))
        return turn <= POSE_TOL and off <= POSE_TOL, (
            f"turned by φ = {math.degrees(phi):.3f}° to {turn:.1e}, centre of mass {off * 1e3:.4f} mm from over H"
        )


# --------------------------------------------------------------------------------------------------


def check_plan(data: dict[str, Any], *, part_bytes: bytes | None = None) -> list[Check]:
    """Every check of a ``regrasp-plan/1`` object (see the module doc); an infeasible plan has only its status.

    ``part_bytes``: the bytes of ``task.object_file`` when they are not written yet (a built-in part's
    STL, which the caller writes beside its outputs once the plan verified).
    """
    schema = data.get("schema")
    if schema not in PLAN_SCHEMAS:
        return [Check("schema", False, f"unknown plan schema {schema!r}; known: {', '.join(PLAN_SCHEMAS)}")]
    if data.get("status") != "solved":
        ok = data.get("status") == "infeasible" and bool(data.get("diagnosis"))
        return [Check("status", ok, "infeasible, with a diagnosis")]
    task = data["task"]
    checks: list[Check] = []

    def add(name: str, result: tuple[bool, str]) -> None:
        checks.append(Check(name, bool(result[0]), result[1]))

    recorded = data.get("tolerances", {})
    ours = {"pose": POSE_TOL, "contact": CONTACT_TOL, "clearance": CLEARANCE}
    add("tolerances", (recorded == ours, f"recorded {recorded}, checked with {ours}"))
    grasps, placements = data["grasps"], data["placements"]
    add(
        "counts",
        (
            len(grasps) == len(placements) + 1 and data.get("regrasps") == len(placements),
            f"{len(grasps)} grasps, {len(placements)} placements, {data.get('regrasps')} regrasps",
        ),
    )
    try:
        part, how = load_part(task, part_bytes)
    except SceneError as error:
        return [*checks, Check("part file", False, str(error))]
    add("part file", (True, f"read {how}, SHA-256 as recorded"))
    try:
        hand = hand_from_dict(data["gripper"])
    except SceneError as error:
        return [*checks, Check("gripper file", False, str(error))]
    diff = gripper_file_differences(hand, str(task.get("gripper_file", "")))
    add(
        "gripper file",
        (not diff, f"differs from {task.get('gripper_file')}: {diff}" if diff else "as in the file"),
    )
    try:
        arm = load_arm(task)
    except SceneError as error:
        return [*checks, Check("robot file", False, str(error))]
    add("joints", joint_count(data, arm))
    pc = PlanChecker(
        part,
        hand,
        arm,
        np.asarray(task["robot_base"], dtype=np.float64),
        table_box(task),
        arm_collision=task.get("arm_collision", True) is not False,
    )
    for s, g in enumerate(grasps):
        checks.extend(pc.grasp_checks(f"grasp {s}", g))
    assert pc.table is not None
    H = np.asarray(task["table"]["point"], dtype=np.float64)
    for s, p in enumerate(placements[: len(grasps) - 1]):
        T_wo = np.asarray(p["T_world_object"], dtype=np.float64)
        add(f"placement {s}: stable", pc.stable_on_table(T_wo, H))
        add(f"placement {s}: pose", pc.placement_pose(T_wo, float(p["phi"]), H))
        for label, q, g in (("place", p["q_place"], grasps[s]), ("pick", p["q_pick"], grasps[s + 1])):
            T_world_flange = T_wo @ np.asarray(g["T_object_flange"], dtype=np.float64)
            add(f"placement {s} {label}: FK and limits", pc.pose_matches(q, T_world_flange))
            add(
                f"placement {s} {label}: hand vs table",
                pc.hand_clear_of(T_world_flange, float(g["width"]), [pc.table]),
            )
            add(f"placement {s} {label}: arm vs table", pc.arm_clear_of(q, [pc.table]))
            add(f"placement {s} {label}: arm vs part", pc.arm_clear_of_part(q, T_wo))
    if grasps:
        checks.extend(_start(pc, task["start"], grasps[0], data.get("q_start")))
        checks.extend(_goal(pc, task["goal"], grasps[-1], data.get("q_goal")))
    return checks


def joint_count(data: dict[str, Any], arm: Arm) -> tuple[bool, str]:
    """The plan's schema fits the URDF's chain: 6 joints for ``regrasp-plan/1`` and ``/2``; for ``/3`` and
    ``/4``, ``n_joints`` (≠ 6) and ``joint_names`` are the chain's moving joints, root to flange."""
    names = [j.name for j in arm.joints if j.kind != "fixed"]
    schema = data.get("schema")
    want = PLAN_SCHEMAS.get(str(schema))
    if want is not None:
        return len(names) == want, f"{schema} for a chain of {len(names)} joints ({want} expected)"
    n, recorded = data.get("n_joints"), data.get("joint_names")
    ok = n == len(names) and n != 6 and recorded == names
    return ok, f"{schema}: n_joints {n}, joint_names {recorded}; the URDF's chain: {names}"


def _start(pc: PlanChecker, start: dict[str, Any], first: dict[str, Any], q: Any) -> list[Check]:
    if "pick" in start:
        return _situation(pc, "start", start["pick"], first, q)
    held = start["grasp"]
    ok = first["class"] == held["class"] and abs(first["theta"] - math.radians(held["theta_deg"])) < 1e-9
    return [
        Check(
            "start",
            ok,
            f"first grasp G{first['class']} at {math.degrees(first['theta']):.3f}° is the held grasp",
        )
    ]


def _goal(pc: PlanChecker, goal: dict[str, Any], last: dict[str, Any], q: Any) -> list[Check]:
    if "place" in goal:
        return _situation(pc, "goal", goal["place"], last, q)
    want = goal["grasp"]
    deg = want.get("theta_deg")
    if deg is None:
        lo, hi = 0.0, 2.0 * math.pi
    elif isinstance(deg, list):
        lo = math.radians(deg[0])
        hi = min(math.radians(deg[1]), lo + 2.0 * math.pi)
    else:
        lo = hi = math.radians(deg)
    d = (last["theta"] - lo) % (2.0 * math.pi)
    ok = last["class"] == want["class"] and (d <= (hi - lo) + 1e-9 or abs(d - 2.0 * math.pi) < 1e-9)
    return [
        Check(
            "goal", ok, f"last grasp G{last['class']} at {math.degrees(last['theta']):.3f}° in the goal range"
        )
    ]


def _situation(
    pc: PlanChecker, name: str, situation: dict[str, Any], grasp: dict[str, Any], q: Any
) -> list[Check]:
    if q is None:
        return [Check(f"{name}: joint vector", False, "the plan has no joint vector for the situation")]
    boxes = situation_boxes(situation)
    T_world_flange = np.asarray(situation["T_world_object"], dtype=np.float64) @ np.asarray(
        grasp["T_object_flange"], dtype=np.float64
    )
    return [
        Check(f"{name}: {label}", bool(r[0]), r[1])
        for label, r in (
            ("FK and limits", pc.pose_matches(q, T_world_flange)),
            ("hand vs obstacles", pc.hand_clear_of(T_world_flange, float(grasp["width"]), boxes)),
            ("arm vs obstacles", pc.arm_clear_of(q, boxes)),
            (
                "arm vs part",
                pc.arm_clear_of_part(q, np.asarray(situation["T_world_object"], dtype=np.float64)),
            ),
        )
    ]
