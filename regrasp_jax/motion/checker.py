"""The motions' state-validity check: one jitted, vmapped JAX kernel over a batch of joint vectors.

A state q of a segment is valid when (docs/outputs.md, "Plan JSON, version 2"):

- q is within the joint limits;
- every arm capsule (`Robot.link_capsules`, exact segment-vs-box separating axes) keeps ``clearance``
  from the table box and every obstacle box of the task's situations;
- every hand box, the jaw at the segment's ``opening``, keeps ``clearance`` from those boxes and, with
  the hand open, from the part where it rests (outside the grasp end's last centimetre);
- a held part, posed rigidly from the flange (``T_world_object = T_world_flange · T_flange_object``),
  keeps ``clearance`` from the boxes (outside the centimetre next to where it rests) and from the arm.

The part is its own triangles against boxes (separating axes, exact) grown by the clearance on every
side, as the verifier measures it (`_grown_box_gap`): the held part against the table and obstacles,
the resting part against each hand box; against the arm's capsules the held part is its
bounding box in its own frame (conservative: the mesh lies inside it). (A box wholly inside the part is
not looked for: along a motion it would have crossed the surface first.)
Tolerances: `regrasp_jax.tolerances`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from regrasp_jax.geometry.sdf import box_box_separation
from regrasp_jax.kinematics.chain import chain_fk
from regrasp_jax.maps.driver import compiler_options
from regrasp_jax.maps.reference import segment_aabb_separation
from regrasp_jax.model import Model
from regrasp_jax.tolerances import CLEARANCE, PARALLEL_EDGE_EPS, POSE_TOL, ROUNDOFF

# Verdicts of a state, in the order they are reported (the first that fails).
CODES = (
    "free",
    "joint-limits",
    "arm-table",
    "arm-obstacle",
    "hand-table",
    "hand-obstacle",
    "hand-part",
    "part-table",
    "part-obstacle",
    "part-arm",
)
FREE, LIMITS, ARM_BOX, _ARM_OBS, HAND_BOX, _HAND_OBS, HAND_PART, PART_BOX, _PART_OBS, PART_ARM = range(10)
CHUNK = 64  # states per jitted call (one compiled shape per hold kind): an RRT edge or a line


@dataclass(frozen=True, eq=False)
class CellScene:
    """Static geometry of a cell for the motion checks (numpy, float64, m).

    Boxes: ``box_T`` (n_box, 4, 4) world poses, ``box_half`` (n_box, 3); box 0 is the table. Hand:
    ``hand_T`` (n_hand, 4, 4) jaw closed in the flange frame, ``hand_half``, ``hand_sign`` (+1 finger+,
    −1 finger−, 0 fixed). Part: ``part_triangles`` (n, 3, 3) in the object frame, its
    bounding box ``part_center``/``part_half`` (3,) in the object frame.
    """

    model: Model
    T_world_root: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    box_T: np.ndarray
    box_half: np.ndarray
    box_names: tuple[str, ...]
    hand_T: np.ndarray
    hand_half: np.ndarray
    hand_sign: np.ndarray
    hand_k: np.ndarray
    part_triangles: np.ndarray
    part_center: np.ndarray
    part_half: np.ndarray
    clearance: float = CLEARANCE

    @property
    def n_joints(self) -> int:
        """Number of the arm's joints (the length of a state)."""
        return len(self.lower)

    @property
    def n_box(self) -> int:
        """Number of boxes (the table first)."""
        return len(self.box_half)


def cell_scene(model: Model, *, clearance: float = CLEARANCE) -> CellScene:
    """The motion checks' geometry of a task: table, situation obstacles, hand, part samples and box."""
    task = model.task
    H = np.asarray(task.table.point, dtype=np.float64)
    T_table = np.eye(4)
    T_table[:3, 3] = [task.table.center[0], task.table.center[1], 0.5 * H[2]]
    box_T = [T_table]
    box_half = [np.array([0.5 * task.table.size[0], 0.5 * task.table.size[1], 0.5 * H[2]])]
    names = ["the table"]
    for label, sit in (("pick", task.start.pick), ("destination", task.goal.place)):
        for k, b in enumerate(sit.obstacles if sit is not None else ()):
            box_T.append(np.asarray(b.T_world_box, dtype=np.float64))
            box_half.append(0.5 * np.asarray(b.size, dtype=np.float64))
            names.append(f"obstacle {k} of the {label}")
    g = model.gripper
    geo = model.geometry
    vertices = np.asarray(geo.mesh.vertices, dtype=np.float64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    robot = model.robot
    assert robot is not None
    return CellScene(
        model=model,
        T_world_root=np.asarray(task.T_world_root, dtype=np.float64),
        lower=np.asarray(robot.lower, dtype=np.float64),
        upper=np.asarray(robot.upper, dtype=np.float64),
        box_T=np.stack(box_T),
        box_half=np.stack(box_half),
        box_names=tuple(names),
        hand_T=np.array([b.T_flange_box for b in g.boxes], dtype=np.float64),
        hand_half=np.array([b.half_extents for b in g.boxes], dtype=np.float64),
        hand_sign=np.array([{"finger+": 1.0, "finger-": -1.0}.get(b.name, 0.0) for b in g.boxes]),
        hand_k=np.asarray(g.hand_k, dtype=np.float64),
        part_triangles=vertices[np.asarray(geo.mesh.faces)],
        part_center=0.5 * (lo + hi),
        part_half=0.5 * (hi - lo),
        clearance=clearance,
    )


@dataclass(frozen=True)
class SegmentContext:
    """What a segment holds (a pytree): jaw ``opening`` (m), the held part or the resting part's pose.

    ``T_flange_object`` (4, 4): the held part in the flange frame (inv(T_object_flange)); ``T_world_rest``
    (4, 4): where the part rests while the hand is open.
    """

    opening: Any
    T_flange_object: Any
    T_world_rest: Any


jax.tree_util.register_dataclass(
    SegmentContext, data_fields=["opening", "T_flange_object", "T_world_rest"], meta_fields=[]
)


def context(
    opening: float, T_object_flange: np.ndarray | None = None, T_world_rest: np.ndarray | None = None
) -> SegmentContext:
    """A segment's context: holding the part in ``T_object_flange`` (4, 4), or open with it resting."""
    eye = np.eye(4)
    T_fo = np.linalg.inv(T_object_flange) if T_object_flange is not None else eye
    T_rest = T_world_rest if T_world_rest is not None else eye
    return SegmentContext(np.float64(opening), np.asarray(T_fo, np.float64), np.asarray(T_rest, np.float64))


def triangle_aabb_separation(tri: Float[Array, "3 3"], half: Float[Array, "3"]) -> Float[Array, ""]:
    """Separating-axis margin (m) of ONE triangle (box frame) and the box ``|x| ≤ half``: > 0 iff disjoint.

    Axes: the box's 3, the triangle's normal and the 9 edge × box-axis products (unit length), so the
    verdict is exact and the value a lower bound on the distance.
    """
    edges = jnp.stack([tri[1] - tri[0], tri[2] - tri[1], tri[0] - tri[2]])
    cross = jnp.cross(edges[:, None, :], jnp.eye(3, dtype=tri.dtype)[None, :, :]).reshape(9, 3)
    axes = jnp.concatenate([jnp.eye(3, dtype=tri.dtype), jnp.cross(edges[0], edges[1])[None], cross])
    sq = jnp.sum(axes * axes, axis=1)
    ok = sq > PARALLEL_EDGE_EPS**2 * jnp.maximum(jnp.max(sq), 1e-30)
    n = axes / jnp.sqrt(jnp.where(ok, sq, 1.0))[:, None]
    p = tri @ n.T  # (3 vertices, 13 axes)
    r = jnp.abs(n) @ half
    gap = jnp.maximum(jnp.min(p, axis=0) - r, -jnp.max(p, axis=0) - r)
    return jnp.max(jnp.where(ok, gap, -jnp.inf))


def _grown_box_gap(tris: Float[Array, "n 3 3"], half: Float[Array, "3"], clear: float) -> Float[Array, ""]:
    """Margin (m) of triangles (box frame) from the box ``|x| ≤ half``, read against ``clear``: < clear iff
    a triangle meets the box grown by ``clear`` on each side (the verifier's test, `verify.checks`;
    stricter than the distance by up to (√3 − 1)·clear beside the box's edges and corners)."""
    return jnp.min(jax.vmap(triangle_aabb_separation, in_axes=(0, None))(tris, half + clear)) + clear


def _seg_box_gap(a: Array, b: Array, T_box: Array, half: Array) -> Array:
    """Separating margin (m) of segment ab (world) and a posed box."""
    R, p = T_box[:3, :3], T_box[:3, 3]
    return segment_aabb_separation((a - p) @ R, (b - p) @ R, jnp.zeros(3, dtype=a.dtype), half)


def state_verdict(
    scene: CellScene,
    holding: bool,
    ctx: SegmentContext,
    q: Float[Array, " n_joints"],
    near_rest: Bool[Array, ""],
) -> tuple[Int[Array, ""], Int[Array, ""], Float[Array, ""]]:
    """Verdict of ONE state: code (index into ``CODES``), the box it concerns (−1: none), margin (m).

    ``holding`` (static): the segment carries the part; ``near_rest``: the state lies within the
    centimetre next to where the part rests (part contacts allowed there).
    """
    robot = scene.model.robot
    assert robot is not None
    dtype = q.dtype
    # "keeps clearance": a gap of exactly the clearance passes, to the plan's pose tolerance (joint
    # vectors reproduce their flange poses to POSE_TOL, so a part lowered between walls 1 mm away can
    # measure 1 mm less a few nm)
    clear = scene.clearance - POSE_TOL
    T_wr = jnp.asarray(scene.T_world_root, dtype=dtype)
    R_wr, p_wr = T_wr[:3, :3], T_wr[:3, 3]
    box_T = jnp.asarray(scene.box_T, dtype=dtype)
    box_half = jnp.asarray(scene.box_half, dtype=dtype)
    limits_ok = jnp.all((q >= scene.lower - ROUNDOFF) & (q <= scene.upper + ROUNDOFF))

    a_root, b_root = robot.link_capsules(q)
    a_w, b_w = a_root @ R_wr.T + p_wr[None], b_root @ R_wr.T + p_wr[None]
    radii = jnp.asarray(robot.capsule_radii, dtype=dtype)
    per_cap = jax.vmap(lambda a, b: jax.vmap(_seg_box_gap, in_axes=(None, None, 0, 0))(a, b, box_T, box_half))
    arm_gap = jnp.min(per_cap(a_w, b_w) - radii[:, None], axis=0, initial=jnp.inf)  # (n_box,)

    T_world_flange = T_wr @ chain_fk(robot.chain, q)
    shift = (0.5 * ctx.opening * jnp.asarray(scene.hand_sign, dtype=dtype))[:, None] * jnp.asarray(
        scene.hand_k, dtype=dtype
    )[None, :]
    T_hand = T_world_flange[None] @ jnp.asarray(scene.hand_T, dtype=dtype).at[:, :3, 3].add(shift)
    hand_half = jnp.asarray(scene.hand_half, dtype=dtype)
    hand_gap = jnp.min(
        jax.vmap(
            lambda T, h: jax.vmap(box_box_separation, in_axes=(None, None, 0, 0))(T, h, box_T, box_half)
        )(T_hand, hand_half),
        axis=0,
    )  # (n_box,)

    inf = jnp.asarray(jnp.inf, dtype=dtype)
    if holding:
        T_world_object = T_world_flange @ ctx.T_flange_object
        T_pb = T_world_object.at[:3, 3].add(
            T_world_object[:3, :3] @ jnp.asarray(scene.part_center, dtype=dtype)
        )
        part_half = jnp.asarray(scene.part_half, dtype=dtype)
        tris = jnp.asarray(scene.part_triangles, dtype=dtype) @ T_world_object[:3, :3].T
        tris = tris + T_world_object[None, None, :3, 3]

        def part_to_box(T: Array, h: Array) -> Array:
            return _grown_box_gap((tris - T[None, None, :3, 3]) @ T[:3, :3], h, clear)

        part_gap = jax.vmap(part_to_box)(box_T, box_half)  # (n_box,): the part's own triangles, exact
        part_gap = jnp.where(near_rest, inf, part_gap)
        part_arm = jnp.min(
            jax.vmap(_seg_box_gap, in_axes=(0, 0, None, None))(a_w, b_w, T_pb, part_half) - radii,
            initial=jnp.inf,
        )
        hand_part = inf
    else:
        part_gap = jnp.full(scene.n_box, jnp.inf, dtype=dtype)
        part_arm = inf
        tris = jnp.asarray(scene.part_triangles, dtype=dtype) @ ctx.T_world_rest[:3, :3].T
        tris = tris + ctx.T_world_rest[None, None, :3, 3]  # (n_tri, 3, 3) world

        def box_to_part(T: Array, h: Array) -> Array:
            return _grown_box_gap((tris - T[None, None, :3, 3]) @ T[:3, :3], h, clear)

        hand_part = jnp.min(jax.vmap(box_to_part)(T_hand, hand_half))
        hand_part = jnp.where(near_rest, inf, hand_part)

    none = jnp.asarray(-1, dtype=jnp.int32)
    k_arm, k_hand, k_part = jnp.argmin(arm_gap), jnp.argmin(hand_gap), jnp.argmin(part_gap)

    def box_code(base: int, k: Array) -> Array:
        return jnp.where(k == 0, base, base + 1)  # box 0 is the table, the rest are obstacles

    ordered = [  # the reporting order of ``CODES``
        (box_code(ARM_BOX, k_arm), arm_gap[k_arm], k_arm),
        (box_code(HAND_BOX, k_hand), hand_gap[k_hand], k_hand),
        (jnp.asarray(HAND_PART), hand_part, none),
        (box_code(PART_BOX, k_part), part_gap[k_part], k_part),
        (jnp.asarray(PART_ARM), part_arm, none),
    ]
    code = jnp.asarray(FREE, dtype=jnp.int32)
    which = none
    margin = inf
    for c, gap, k in ordered[::-1]:  # walk backwards, so the first failure in the order wins
        bad = gap < clear
        code = jnp.where(bad, c.astype(jnp.int32), code)
        which = jnp.where(bad, k.astype(jnp.int32), which)
        margin = jnp.where(bad, gap - clear, margin)
    code = jnp.where(limits_ok, code, LIMITS)
    which = jnp.where(limits_ok, which, -1)
    return code, which, margin


class StateChecker:
    """Batched verdicts of states of a cell: ``jit(vmap(state_verdict))``, one compile per hold kind."""

    def __init__(self, scene: CellScene):
        self.scene = scene
        self.calls = 0  # jitted calls made (each checks ``CHUNK`` states)
        self._fns = {
            holding: jax.jit(
                jax.vmap(
                    lambda ctx, q, near, holding=holding: state_verdict(scene, holding, ctx, q, near),
                    in_axes=(None, 0, 0),
                ),
                compiler_options=compiler_options(),
            )
            for holding in (False, True)
        }

    def verdicts(
        self,
        q: Float[np.ndarray, "n n_joints"],
        ctx: SegmentContext,
        holding: bool,
        near_rest: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Codes (n,) int and boxes (n,) int of states q (n, n_joints) rad, in calls of ``CHUNK`` states."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.scene.n_joints)
        n = len(q)
        near = np.zeros(n, dtype=bool) if near_rest is None else np.asarray(near_rest, dtype=bool)
        codes = np.zeros(n, dtype=np.int32)
        boxes = np.full(n, -1, dtype=np.int32)
        fn = self._fns[bool(holding)]
        with jax.enable_x64(True):
            ctx = jax.tree.map(jnp.asarray, ctx)
            for s in range(0, n, CHUNK):
                m = min(CHUNK, n - s)
                qc = np.concatenate([q[s : s + m], np.repeat(q[s : s + 1], CHUNK - m, axis=0)])
                nc = np.concatenate([near[s : s + m], np.repeat(near[s : s + 1], CHUNK - m)])
                c, b, _ = fn(ctx, jnp.asarray(qc), jnp.asarray(nc))
                self.calls += 1
                codes[s : s + m], boxes[s : s + m] = np.asarray(c)[:m], np.asarray(b)[:m]
        return codes, boxes

    def compile(self) -> StateChecker:
        """Compile both hold kinds' kernels now (one call each on a placeholder state); returns self."""
        for holding in (False, True):
            self.verdicts(np.zeros((1, self.scene.n_joints)), context(0.0), holding)
        self.calls = 0
        return self

    def valid(
        self, q: np.ndarray, ctx: SegmentContext, holding: bool, near_rest: np.ndarray | None = None
    ) -> bool:
        """Whether every state of q (n, n_joints) is valid."""
        return bool(np.all(self.verdicts(q, ctx, holding, near_rest)[0] == FREE))

    def reason(self, code: int, box: int) -> str:
        """A verdict in words, what blocks and what hits it: "the table (the arm)", "a joint limit"."""
        name = CODES[int(code)]
        where = self.scene.box_names[box] if 0 <= box < self.scene.n_box else ""
        who = (
            {"arm": "the arm", "hand": "the hand", "part": "the held part"}[name.split("-")[0]]
            if "-" in name
            else ""
        )
        if name == "hand-part":
            return "the resting part (the open hand)"
        if name == "part-arm":
            return "the arm (the held part)"
        if name == "joint-limits":
            return "a joint limit"
        return f"{where} ({who})"
