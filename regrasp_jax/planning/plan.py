"""``Plan``: the concrete regrasp sequence — angles, poses, joint vectors — its JSON and ``verify``.

The JSON is the ``regrasp-plan/1`` format (``/2`` with motions) for a 6-joint arm, ``regrasp-plan/3``
(``/4``) for an arm of any other joint count: the same fields, joint vectors of ``n_joints`` items, and
the arm's ``n_joints`` and ``joint_names`` (docs/outputs.md, schemas in the package data). ``verify`` re-checks every step from scratch
from the JSON and the files it names (``verify.plan_checks``: pytorch-kinematics FK, the part's own
triangles through trimesh), independent of the grasp classes, the map and the kinematics that produced
the plan; nothing is written that does not verify.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from regrasp_jax.frames import grid_angles
from regrasp_jax.planning.intervals import IntervalSet
from regrasp_jax.tolerances import CLEARANCE, CONTACT_TOL, POSE_TOL
from regrasp_jax.verify.checks import Check, VerificationError

PLAN_SCHEMA = "regrasp-plan/1"
PLAN_SCHEMA_MOTIONS = "regrasp-plan/2"  # plan/1 plus the motions (``regrasp plan --motions``)
# plan/1 and plan/2 of an arm of n ≠ 6 joints: joint vectors of n items, "n_joints" and "joint_names"
PLAN_SCHEMA_N = "regrasp-plan/3"
PLAN_SCHEMA_N_MOTIONS = "regrasp-plan/4"
PLAN_SCHEMAS = (PLAN_SCHEMA, PLAN_SCHEMA_MOTIONS, PLAN_SCHEMA_N, PLAN_SCHEMA_N_MOTIONS)
SIX_JOINTS = 6  # the joint count of plan/1 and plan/2


@dataclass(frozen=True)
class GraspStep:
    """One grasp of the sequence: class, angle ϑ (rad), jaw width (m), ``T_object_flange`` (4, 4)."""

    cls: int
    kind: str
    theta: float
    width: float
    T_object_flange: np.ndarray


@dataclass(frozen=True)
class PlacementStep:
    """One put-down: class, φ (rad), ``T_world_object`` (4, 4), arm with grasp s and with grasp s+1 (n_joints,).

    phi_range: (lo, hi) rad, the stretch of φ around ``phi`` (phi or phi + 2π lies in it; 0 ≤ lo < 2π,
    lo < hi ≤ lo + 2π) where the map holds both grasps in this placement, its ends located to 1e-6 rad
    on the map's predicate (`planning.endpoints`); None when not known (a half-step grid map).
    """

    cls: int
    phi: float
    T_world_object: np.ndarray
    q_place: np.ndarray
    q_pick: np.ndarray
    phi_range: tuple[float, float] | None = None


@dataclass(frozen=True)
class Motion:
    """One segment of a plan/2 trajectory: kind, held grasp index (or None), jaw opening (m), the gripper
    event after it, times ``t`` (n,) s since the plan's start and samples ``q`` (n, n_joints) rad."""

    kind: str
    holding: int | None
    opening: float
    event_after: str | None
    t: np.ndarray
    q: np.ndarray


@dataclass(frozen=True)
class Plan:
    """A solved or infeasible answer to a task (see the plan-JSON contract)."""

    status: str
    regrasps: int | None
    task: dict[str, Any]
    gripper: dict[str, Any]
    grasps: tuple[GraspStep, ...] = ()
    placements: tuple[PlacementStep, ...] = ()
    q_start: np.ndarray | None = None
    q_goal: np.ndarray | None = None
    diagnosis: str = ""
    info: dict[str, Any] = field(default_factory=dict)  # extra facts (reachable classes, timings)
    motions: tuple[Motion, ...] | None = None  # plan/2: the executable trajectory (None: a plan/1)
    q_home: np.ndarray | None = None  # plan/2: where the motions start and end (rad)
    limits: dict[str, list[float]] | None = None  # plan/2: {"velocity": rad/s, "acceleration": rad/s²}
    # the URDF's joints, root to flange; () or 6 names: a plan/1 (plan/2), else a plan/3 (plan/4)
    joint_names: tuple[str, ...] = ()

    @property
    def schema(self) -> str:
        """The plan's schema name: ``regrasp-plan/1`` or ``/2`` (motions) for 6 joints, ``/3`` or ``/4`` else."""
        six = len(self.joint_names) in (0, SIX_JOINTS)
        if self.motions is None:
            return PLAN_SCHEMA if six else PLAN_SCHEMA_N
        return PLAN_SCHEMA_MOTIONS if six else PLAN_SCHEMA_N_MOTIONS

    def to_json(self) -> dict[str, Any]:
        """The plan's JSON object (`schema`; lists, floats; 4x4 matrices row-major)."""
        out: dict[str, Any] = {"schema": self.schema}
        if out["schema"] in (PLAN_SCHEMA_N, PLAN_SCHEMA_N_MOTIONS):
            out["n_joints"] = len(self.joint_names)
            out["joint_names"] = list(self.joint_names)
        out |= {
            "status": self.status,
            "regrasps": self.regrasps,
            "task": self.task,
            "tolerances": {"pose": POSE_TOL, "contact": CONTACT_TOL, "clearance": CLEARANCE},
            "gripper": self.gripper,
            "grasps": [
                {
                    "class": g.cls,
                    "kind": g.kind,
                    "theta": float(g.theta),
                    "width": float(g.width),
                    "T_object_flange": _mat(g.T_object_flange),
                }
                for g in self.grasps
            ],
            "placements": [_placement_json(p) for p in self.placements],
            "q_start": None if self.q_start is None else _vec(self.q_start),
            "q_goal": None if self.q_goal is None else _vec(self.q_goal),
        }
        if self.status != "solved" or self.diagnosis:
            out["diagnosis"] = self.diagnosis
        if self.info:
            out["info"] = self.info
        if self.motions is not None:
            out["q_home"] = None if self.q_home is None else _vec(self.q_home)
            out["limits"] = self.limits
            out["motions"] = [
                {
                    "kind": m.kind,
                    "holding": m.holding,
                    "opening": float(m.opening),
                    "event_after": m.event_after,
                    "t": _vec(m.t),
                    "q": _mat(m.q),
                }
                for m in self.motions
            ]
            out["cycle_time"] = float(self.motions[-1].t[-1]) if self.motions else 0.0
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Plan:
        """Read a ``regrasp-plan/1``, ``/2``, ``/3`` or ``/4`` object back (`RegraspInputError` for another)."""
        schema = data.get("schema")
        if schema not in PLAN_SCHEMAS:
            from regrasp_jax.errors import RegraspInputError

            raise RegraspInputError(
                f"unknown plan schema {schema!r}: this version of regrasp_jax reads {', '.join(PLAN_SCHEMAS)}",
                fix="pass a file written by `regrasp plan`, or update regrasp_jax to read a newer one",
            )
        motions = None
        if schema in (PLAN_SCHEMA_MOTIONS, PLAN_SCHEMA_N_MOTIONS):
            motions = tuple(
                Motion(
                    str(m["kind"]),
                    None if m["holding"] is None else int(m["holding"]),
                    float(m["opening"]),
                    m["event_after"],
                    np.asarray(m["t"], dtype=np.float64),
                    np.asarray(m["q"], dtype=np.float64),
                )
                for m in data["motions"]
            )
        return cls(
            status=data["status"],
            regrasps=data["regrasps"],
            task=data["task"],
            gripper=data["gripper"],
            grasps=tuple(
                GraspStep(g["class"], g["kind"], g["theta"], g["width"], np.asarray(g["T_object_flange"]))
                for g in data["grasps"]
            ),
            placements=tuple(
                PlacementStep(
                    p["class"],
                    p["phi"],
                    np.asarray(p["T_world_object"]),
                    np.asarray(p["q_place"]),
                    np.asarray(p["q_pick"]),
                    None
                    if p.get("phi_range") is None
                    else (float(p["phi_range"][0]), float(p["phi_range"][1])),
                )
                for p in data["placements"]
            ),
            q_start=None if data.get("q_start") is None else np.asarray(data["q_start"]),
            q_goal=None if data.get("q_goal") is None else np.asarray(data["q_goal"]),
            diagnosis=data.get("diagnosis", ""),
            info=data.get("info", {}),
            motions=motions,
            q_home=None if data.get("q_home") is None else np.asarray(data["q_home"]),
            limits=data.get("limits"),
            joint_names=tuple(str(n) for n in data.get("joint_names", ())),
        )

    def dumps(self) -> str:
        """JSON text of the plan."""
        return json.dumps(self.to_json(), indent=2) + "\n"

    def verify(self, model: Any = None) -> list[Check]:
        """Every check of the plan, recomputed from scratch from the files it names (`verify_plan`)."""
        return verify_plan(self, model)


def _placement_json(p: PlacementStep) -> dict[str, Any]:
    out: dict[str, Any] = {
        "class": p.cls,
        "phi": float(p.phi),
        "T_world_object": _mat(p.T_world_object),
        "q_place": _vec(p.q_place),
        "q_pick": _vec(p.q_pick),
    }
    if p.phi_range is not None:
        out["phi_range"] = [float(p.phi_range[0]), float(p.phi_range[1])]
    return out


def _mat(T: np.ndarray) -> list[list[float]]:
    return (np.asarray(T, dtype=np.float64) + 0.0).tolist()


def _vec(q: np.ndarray) -> list[float]:
    return (np.asarray(q, dtype=np.float64) + 0.0).tolist()


def verify_plan(plan: Plan, model: Any = None) -> list[Check]:
    """Re-check a plan from its JSON and the files it names (`regrasp_jax.verify.plan_checks`).

    The verifier uses nothing of the planner: the part is read again from ``task.object_file``, the arm
    from ``task.robot_file``, the hand is the plan's ``gripper`` object. ``model`` (the plan's `Model`,
    optional) only lends the bytes of a built-in part's STL that `write_part_file` has not written yet.
    An infeasible plan has nothing to check but its status.
    """
    from regrasp_jax.verify.plan_checks import check_plan

    data = plan.to_json()
    checks = check_plan(data, part_bytes=getattr(model, "part_stl", None))
    if plan.motions is not None:
        from regrasp_jax.verify.motion_checks import check_motions

        checks += check_motions(data, part_bytes=getattr(model, "part_stl", None))
    return checks


def require_verified(plan: Plan, model: Any) -> list[Check]:
    """``verify`` and raise ``VerificationError`` listing the failed checks, if any."""
    checks = plan.verify(model)
    failed = [c for c in checks if not c.ok]
    if failed:
        raise VerificationError(
            "plan failed verification: " + "; ".join(f"{c.name} ({c.detail})" for c in failed)
        )
    return checks


# --------------------------------------------------------------------------------------------------
# From a search path to concrete angles and joint vectors.


@dataclass(frozen=True)
class _Cand:
    """A grasp angle candidate: a grid row (index a) or an exact-angle row (index k of the extras)."""

    cls: int
    theta: float
    grid_index: int | None
    extra_index: int | None


def _centrality(mask: np.ndarray) -> np.ndarray:
    """Per sample, the circular distance (in samples) to the nearest False one (n if none is False)."""
    n = len(mask)
    if mask.all():
        return np.full(n, n)
    idx = np.flatnonzero(~mask)
    pos = np.arange(n)
    d = np.abs(pos[:, None] - idx[None, :])
    return np.where(mask, np.minimum(d, n - d).min(axis=1), 0)


def _ranked(mask: np.ndarray, limit: int) -> list[int]:
    """Indices of True samples, most central (middle of the widest run) first."""
    score = _centrality(mask)
    order = np.lexsort((np.arange(len(mask)), -score))
    return [int(k) for k in order if mask[k]][:limit]


@dataclass(frozen=True)
class PhiChoice:
    """The φ of one put-down: the angle (rad) and, with refined φ-rows, the stretch around it (lo, hi) rad
    where both neighbouring grasps hold the part (see `PlacementStep.phi_range`); None on a half-step map."""

    phi: float
    range: tuple[float, float] | None = None


def _pieces(s: Any) -> list[tuple[float, float]]:
    """The intervals (lo, hi) rad of an IntervalSet, widest first (rounding slivers left out)."""
    from regrasp_jax.planning.search import SLIVER

    order = np.argsort(-(s.hi - s.lo), kind="stable")
    return [(float(s.lo[k]), float(s.hi[k])) for k in order if s.hi[k] - s.lo[k] > SLIVER]


def _piece_at(s: Any, phi: float) -> tuple[float, float] | None:
    """The interval (lo, hi) rad of an IntervalSet that holds phi (or phi + 2π), or None."""
    for lo, hi in zip(s.lo, s.hi, strict=True):
        if lo <= phi <= hi or lo <= phi + 2.0 * np.pi <= hi:
            return float(lo), float(hi)
    return None


def _middle(lo: float, hi: float) -> float:
    """The middle of [lo, hi] (rad), in [0, 2π)."""
    return float(np.mod(0.5 * (lo + hi), 2.0 * np.pi))


def choose_angles(
    path: list[Any], grid: np.ndarray, extra: Any, theta: np.ndarray, *, breadth: int = 4
) -> list[tuple[list[_Cand], list[PhiChoice]]]:
    """Concrete (grasp candidates, φ of each put-down) along a search path, largest margins first.

    path: the search's steps (grasp, placement, ..., grasp); grid bool (n_grasp, n_place, n_theta,
    n_phi); extra: the search's ``GraspRows`` (exact-angle rows, refined φ-rows); theta (n_theta,) rad.
    Returns up to ``breadth`` alternatives, each a grasp candidate per grasp step and a `PhiChoice` per
    placement, such that consecutive grasps hold the part at that φ; exact rows come first, then grid
    angles in the middle of the widest feasible run. With refined φ-rows (``extra.refined_phi``) φ is
    the middle of the widest stretch both grasps share (between grid samples too), its ends certified;
    on a half-step map it is the grid sample in the middle of the widest run of samples both share.
    """
    grasps = path[0::2]
    places = path[1::2]
    n = len(places)
    refined = bool(getattr(extra, "row_intervals", None) is not None)
    sets: dict[tuple[int, int | None, int | None, int], Any] = {}

    def row(c: _Cand, j: int) -> np.ndarray:
        if c.grid_index is not None:
            return grid[c.cls, j, c.grid_index]
        return extra.extra[c.extra_index, j]

    def phi_set(c: _Cand, j: int) -> Any:
        key = (c.cls, c.grid_index, c.extra_index, j)
        if key not in sets:
            sets[key] = extra.phi_set(c.cls, j, grid_index=c.grid_index, extra_index=c.extra_index)
        return sets[key]

    def holds(c: _Cand, j: int, phi: PhiChoice, b: int | None) -> bool:
        return bool(phi_set(c, j).contains(phi.phi)) if b is None else bool(row(c, j)[b])

    def cands(s: int) -> list[_Cand]:
        step = grasps[s]
        out = [_Cand(step.cls, float(theta[a]), int(a), None) for a in step.samples]
        out += [_Cand(step.cls, float(extra.extra_theta[k]), None, int(k)) for k in step.exact_rows]
        return out

    all_cands = [cands(s) for s in range(n + 1)]
    solutions: list[tuple[list[_Cand], list[PhiChoice]]] = []

    def rank(cs: list[_Cand]) -> list[_Cand]:
        grid_cs = [c for c in cs if c.grid_index is not None]
        mask = np.zeros(len(theta), dtype=bool)
        mask[[int(c.grid_index) for c in grid_cs if c.grid_index is not None]] = True
        order = {a: r for r, a in enumerate(_ranked(mask, len(theta)))}
        exact = [c for c in cs if c.extra_index is not None]
        return exact + sorted(grid_cs, key=lambda c: order.get(int(c.grid_index or 0), 10**9))

    def options(s: int, c: _Cand) -> list[tuple[PhiChoice, int | None]]:
        """φ candidates of put-down s after grasp c: (choice, grid index or None)."""
        j = places[s].cls
        if refined:
            nxt = IntervalSet.empty()
            for c2 in all_cands[s + 1]:
                nxt = nxt | phi_set(c2, j)
            shared = phi_set(c, j) & nxt
            return [(PhiChoice(_middle(lo, hi)), None) for lo, hi in _pieces(shared)[:breadth]]
        allowed = np.zeros(grid.shape[3], dtype=bool)
        allowed[list(places[s].samples)] = True
        nxt_b = np.zeros_like(allowed)
        for c2 in all_cands[s + 1]:
            nxt_b |= row(c2, j)
        phi_grid = grid_angles(grid.shape[3])
        return [
            (PhiChoice(float(phi_grid[b])), int(b)) for b in _ranked(row(c, j) & allowed & nxt_b, breadth)
        ]

    def extend(
        s: int, prev: tuple[PhiChoice, int | None] | None, chosen: list[_Cand], phis: list[PhiChoice]
    ) -> None:
        if len(solutions) >= breadth:
            return
        cs = all_cands[s]
        if prev is not None:
            cs = [c for c in cs if holds(c, places[s - 1].cls, *prev)]
        for c in rank(cs)[:breadth]:
            done = list(phis)
            if prev is not None and refined:
                # φ of the put-down before: the middle of the stretch this grasp and the one before share
                j = places[s - 1].cls
                piece = _piece_at(phi_set(chosen[-1], j) & phi_set(c, j), prev[0].phi)
                if piece is not None:
                    done[-1] = PhiChoice(_middle(*piece), piece)
            if s == n:
                solutions.append(([*chosen, c], done))
                if len(solutions) >= breadth:
                    return
                continue
            for option in options(s, c):
                extend(s + 1, option, [*chosen, c], [*done, option[0]])
                if len(solutions) >= breadth:
                    return

    extend(0, None, [], [])
    return solutions
