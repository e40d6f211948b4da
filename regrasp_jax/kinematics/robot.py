"""`Robot`: a 6R serial arm read from a URDF at load time, then constant arrays; `fk` and link capsules.

The URDF is validated here (defusedxml, no entity expansion), its serial chain is read through
pytorch-kinematics, and its numbers become Python-float constants so that `fk` is written as scalar
rotation/translation arithmetic with zeros and ones folded away at trace time (on CPU, XLA is slow on many
tiny matmuls). Collision primitives on the chain's links become capsules (segment + radius).
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeAlias

import defusedxml
import defusedxml.ElementTree as DET
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from regrasp_jax._typing import ArrayLike
from regrasp_jax.errors import RegraspInputError
from regrasp_jax.frames import pose_matrix

from regrasp_jax.resources import robots_dir

ROBOTS_DIR = robots_dir()  # built-in URDFs (package data)
BUILTIN_ROBOTS = {"puma560": "puma560.urdf", "irb120": "irb120.urdf"}

# Limits given to a `continuous` joint: one turn either way, as UR-style arms state theirs.
CONTINUOUS_LIMIT = 2.0 * math.pi
# Constants this close to 0 or ±1 (cos(π/2) from an rpy, say) are snapped so that they fold away.
_SNAP = 1e-15

# --------------------------------------------------------------------------------------------------
# Scalar algebra on "terms": a Python float (a trace-time constant) or a jax array (batched scalar).

Term: TypeAlias = Any
Rot: TypeAlias = tuple[tuple[Term, Term, Term], tuple[Term, Term, Term], tuple[Term, Term, Term]]
Vec: TypeAlias = tuple[Term, Term, Term]


def _snap(x: float) -> float:
    x = float(x)
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < _SNAP:
            return v
    return x


def _mul(x: Term, y: Term) -> Term:
    if isinstance(x, float) and isinstance(y, float):
        return x * y
    if isinstance(x, float):
        x, y = y, x
    if isinstance(y, float):
        if y == 0.0:
            return 0.0
        if y == 1.0:
            return x
        if y == -1.0:
            return -x
    return x * y


def _add(x: Term, y: Term) -> Term:
    if isinstance(x, float) and x == 0.0:
        return y
    if isinstance(y, float) and y == 0.0:
        return x
    return x + y


def _dot3(a: Sequence[Term], b: Sequence[Term]) -> Term:
    return _add(_add(_mul(a[0], b[0]), _mul(a[1], b[1])), _mul(a[2], b[2]))


def _rot_mul(A: Rot, B: Rot) -> Rot:
    cols = [(B[0][j], B[1][j], B[2][j]) for j in range(3)]
    return tuple(tuple(_dot3(A[i], cols[j]) for j in range(3)) for i in range(3))  # type: ignore[return-value]


def _rot_apply(A: Rot, v: Vec) -> Vec:
    return (_dot3(A[0], v), _dot3(A[1], v), _dot3(A[2], v))


def _vadd(a: Vec, b: Vec) -> Vec:
    return (_add(a[0], b[0]), _add(a[1], b[1]), _add(a[2], b[2]))


def _axis_rot(axis: tuple[float, float, float], c: Term, s: Term) -> Rot:
    """Rotation about a unit axis by the angle with cosine c and sine s (Rodrigues, exact for ±e_k)."""
    for k in range(3):
        if abs(abs(axis[k]) - 1.0) < _SNAP:
            sk = s if axis[k] > 0 else -s
            i, j = (k + 1) % 3, (k + 2) % 3
            R: list[list[Term]] = [[0.0] * 3 for _ in range(3)]
            R[k][k] = 1.0
            R[i][i], R[j][j] = c, c
            R[i][j], R[j][i] = -sk, sk
            return tuple(tuple(r) for r in R)  # type: ignore[return-value]
    x, y, z = axis
    omc = 1.0 - c
    return (
        (_add(c, _mul(omc, x * x)), _add(_mul(omc, x * y), _mul(s, -z)), _add(_mul(omc, x * z), _mul(s, y))),
        (_add(_mul(omc, x * y), _mul(s, z)), _add(c, _mul(omc, y * y)), _add(_mul(omc, y * z), _mul(s, -x))),
        (_add(_mul(omc, x * z), _mul(s, -y)), _add(_mul(omc, y * z), _mul(s, x)), _add(c, _mul(omc, z * z))),
    )


def _const_frame(T: np.ndarray) -> tuple[Rot, Vec]:
    R = tuple(tuple(_snap(T[i, j]) for j in range(3)) for i in range(3))
    p = tuple(_snap(T[i, 3]) for i in range(3))
    return R, p  # type: ignore[return-value]


# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Chain:
    """Hashable kinematic constants of a 6R chain (static data for jit; floats only).

    ``T_prev_joint[k]``: from the frame after joint k-1's rotation (the root for k = 0) to joint k's
    frame, as a 4x4 nested tuple; ``axes[k]``: joint k's unit axis in its own frame;
    ``T_last_flange``: from the frame after joint 5 to the flange.
    """

    T_prev_joint: tuple[tuple[tuple[float, ...], ...], ...]
    axes: tuple[tuple[float, float, float], ...]
    T_last_flange: tuple[tuple[float, ...], ...]

    @staticmethod
    def from_arrays(
        T_prev_joint: Sequence[np.ndarray], axes: Sequence[np.ndarray], T_last_flange: np.ndarray
    ):
        """Build from numpy 4x4 transforms and axes."""
        tup = lambda T: tuple(tuple(float(v) for v in row) for row in np.asarray(T, dtype=np.float64))  # noqa: E731
        ax = tuple(tuple(_snap(v) for v in np.asarray(a, dtype=np.float64)) for a in axes)
        return Chain(tuple(tup(T) for T in T_prev_joint), ax, tup(T_last_flange))  # type: ignore[arg-type]


def chain_frames(chain: Chain, q: Float[ArrayLike, "*batch 6"]) -> list[tuple[Rot, Vec]]:
    """Root-frame poses as scalar terms: [frame after joint 0, ..., after joint 5, flange] (7 entries)."""
    q = jnp.asarray(q)
    frames: list[tuple[Rot, Vec]] = []
    R: Rot = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    p: Vec = (0.0, 0.0, 0.0)
    for k in range(6):
        Rc, pc = _const_frame(np.asarray(chain.T_prev_joint[k]))
        p = _vadd(_rot_apply(R, pc), p)
        R = _rot_mul(R, Rc)
        R = _rot_mul(R, _axis_rot(chain.axes[k], jnp.cos(q[..., k]), jnp.sin(q[..., k])))
        frames.append((R, p))
    Rc, pc = _const_frame(np.asarray(chain.T_last_flange))
    frames.append((_rot_mul(R, Rc), _vadd(_rot_apply(R, pc), p)))
    return frames


def terms_to_matrix(R: Rot, p: Vec, shape: tuple[int, ...], dtype: Any) -> Float[Array, "*batch 4 4"]:
    """Stack scalar terms into (*shape, 4, 4) transforms."""
    full = lambda t: jnp.broadcast_to(jnp.asarray(t, dtype=dtype), shape)  # noqa: E731
    rows = [jnp.stack([full(R[i][0]), full(R[i][1]), full(R[i][2]), full(p[i])], axis=-1) for i in range(3)]
    rows.append(jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], dtype=dtype), (*shape, 4)))
    return jnp.stack(rows, axis=-2)


def chain_fk(chain: Chain, q: Float[ArrayLike, "*batch 6"]) -> Float[Array, "*batch 4 4"]:
    """T_root_flange (..., 4, 4) for q (..., 6) rad."""
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.result_type(float))
    R, p = chain_frames(chain, q)[-1]
    return terms_to_matrix(R, p, q.shape[:-1], q.dtype)


# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Robot:
    """A 6R serial arm: static model data (numpy) plus jitted kinematics.

    ``lower``/``upper`` (6,) rad; capsules: ``capsule_a_local``/``capsule_b_local`` (n_capsule, 3) m in
    the frame after joint ``capsule_frame`` (-1 = root), radii ``capsule_radii`` (n_capsule,) m.
    """

    name: str
    source: str
    root_link: str
    flange_link: str
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    chain: Chain
    capsule_links: tuple[str, ...]
    capsule_frame: np.ndarray
    capsule_a_local: np.ndarray
    capsule_b_local: np.ndarray
    capsule_radii: np.ndarray
    is_opw: bool
    ik_params: Any
    opw_reason: str = ""
    _jit: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_capsule(self) -> int:
        """Number of link capsules."""
        return len(self.capsule_radii)

    def fk(self, q: Float[ArrayLike, "*batch 6"]) -> Float[Array, "*batch 4 4"]:
        """T_root_flange (..., 4, 4) for q (..., 6) rad; jitted, differentiable."""
        if "fk" not in self._jit:
            self._jit["fk"] = jax.jit(functools.partial(chain_fk, self.chain))
        return self._jit["fk"](jnp.asarray(q))

    def link_frames(self, q: Float[ArrayLike, "*batch 6"]) -> Float[Array, "*batch 7 4 4"]:
        """Root-frame poses of the frames after joints 0..5 and the flange, (..., 7, 4, 4)."""
        q = jnp.asarray(q)
        mats = [terms_to_matrix(R, p, q.shape[:-1], q.dtype) for R, p in chain_frames(self.chain, q)]
        return jnp.stack(mats, axis=-3)

    def link_capsules(
        self, q: Float[ArrayLike, "*batch 6"]
    ) -> tuple[Float[Array, "*batch n_capsule 3"], Float[Array, "*batch n_capsule 3"]]:
        """Capsule segment endpoints (a, b) in the ROOT frame, m; radii in ``capsule_radii``."""
        q = jnp.asarray(q)
        frames = chain_frames(self.chain, q)
        shape, dtype = q.shape[:-1], q.dtype
        ident: tuple[Rot, Vec] = (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 0.0))
        ends = []
        for local in (self.capsule_a_local, self.capsule_b_local):
            pts = []
            for c in range(self.n_capsule):
                k = int(self.capsule_frame[c])
                R, p = ident if k < 0 else frames[k]
                v = tuple(float(x) for x in local[c])
                w = _vadd(_rot_apply(R, v), p)  # type: ignore[arg-type]
                pts.append(jnp.stack([jnp.broadcast_to(jnp.asarray(t, dtype=dtype), shape) for t in w], -1))
            ends.append(jnp.stack(pts, axis=-2) if pts else jnp.zeros((*shape, 0, 3), dtype=dtype))
        return ends[0], ends[1]

    def ik(
        self, T_root_flange: Float[ArrayLike, "*batch 4 4"]
    ) -> tuple[Float[Array, "*batch 8 6"], Bool[Array, "*batch 8"]]:
        """Every IK branch: q (..., 8, 6) rad and valid (..., 8) (limits and FK(q) = T)."""
        q, valid, _ = self._ik_full(T_root_flange)
        return q, valid

    def ik_margins(self, T_root_flange: Float[ArrayLike, "*batch 4 4"]) -> Float[Array, "*batch 8"]:
        """Smooth IK slack per branch (..., 8), rad: > 0 exactly where the branch is valid."""
        return self._ik_full(T_root_flange)[2]

    def _ik_full(self, T: Float[ArrayLike, "*batch 4 4"]):
        from regrasp_jax.kinematics import ik as _ik

        if "ik" not in self._jit:
            self._jit["ik"] = jax.jit(functools.partial(_ik.ik_batched, self.ik_params))
        return self._jit["ik"](jnp.asarray(T))


# --------------------------------------------------------------------------------------------------
# Loading and validation.


def _floats(text: str | None, n: int, default: Sequence[float], file: Path, what: str) -> np.ndarray:
    if text is None:
        return np.asarray(default, dtype=np.float64)
    try:
        vals = np.asarray([float(v) for v in text.split()], dtype=np.float64)
    except ValueError:
        raise RegraspInputError(
            f"{what}: {text!r} is not {n} numbers", file=file, fix="write plain numbers"
        ) from None
    if vals.shape != (n,) or not np.all(np.isfinite(vals)):
        raise RegraspInputError(f"{what}: {text!r} is not {n} finite numbers", file=file)
    return vals


def _origin(el: Any, file: Path, what: str) -> np.ndarray:
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz"), 3, (0, 0, 0), file, f"{what} origin xyz")
    rpy = _floats(o.get("rpy"), 3, (0, 0, 0), file, f"{what} origin rpy")
    return pose_matrix(xyz, rpy)


def _read_xml(path: Path) -> tuple[Any, str]:
    if not path.is_file():
        raise RegraspInputError(
            "URDF file not found", file=path, fix="give an existing .urdf path or builtin:NAME"
        )
    data = path.read_text(encoding="utf-8", errors="replace")
    try:
        root = DET.fromstring(data)
    except defusedxml.DefusedXmlException as e:
        raise RegraspInputError(
            f"URDF refused: it declares XML entities or a DTD ({type(e).__name__})",
            file=path,
            fix="remove the <!DOCTYPE>/<!ENTITY> declarations; URDFs need none",
        ) from None
    except DET.ParseError as e:
        raise RegraspInputError(f"malformed XML ({e})", file=path, fix="fix the XML syntax") from None
    if root.tag != "robot":
        raise RegraspInputError(f"root element is <{root.tag}>, not <robot>", file=path)
    return root, data


def _parse_tree(root: Any, path: Path):
    links: dict[str, Any] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise RegraspInputError("a <link> has no name", file=path)
        if name in links:
            raise RegraspInputError(f"link {name!r} is defined twice", file=path)
        links[name] = el
    joints: dict[str, Any] = {}
    parent_of: dict[str, str] = {}
    children: dict[str, list[str]] = {n: [] for n in links}
    for el in root.findall("joint"):
        name = el.get("name") or "?"
        p_el, c_el = el.find("parent"), el.find("child")
        parent = None if p_el is None else p_el.get("link")
        child = None if c_el is None else c_el.get("link")
        if parent not in links or child not in links:
            raise RegraspInputError(
                f"joint {name!r} names a parent {parent!r} or child {child!r} that is not a <link>", file=path
            )
        if child in parent_of:
            raise RegraspInputError(
                f"link {child!r} is the child of two joints ({joints[parent_of[child]].get('name')!r} and "
                f"{name!r}): the links form a cycle or a merge, not a tree",
                file=path,
            )
        joints[child] = el
        parent_of[child] = parent
        children[parent].append(child)
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        what = "no root link (the joints form a cycle)" if not roots else f"{len(roots)} root links {roots}"
        raise RegraspInputError(f"the URDF has {what}; a serial arm has exactly one", file=path)
    seen, stack = set(), [roots[0]]
    while stack:
        n = stack.pop()
        seen.add(n)
        stack.extend(children[n])
    if len(seen) != len(links):
        missing = sorted(set(links) - seen)
        raise RegraspInputError(
            f"links {missing} are not reachable from the root: the joints form a cycle", file=path
        )
    return links, joints, parent_of, children, roots[0]


def _path_to(link: str, parent_of: dict[str, str]) -> list[str]:
    out = [link]
    while out[-1] in parent_of:
        out.append(parent_of[out[-1]])
    return out[::-1]


def _moving(el: Any) -> bool:
    return el.get("type") != "fixed"


def _choose_flange(links, joints, parent_of, children) -> str:
    if "tool0" in links:
        return "tool0"
    leaves = [n for n in links if not children[n]]

    def score(n: str) -> tuple[int, int]:
        path = _path_to(n, parent_of)
        return sum(_moving(joints[c]) for c in path[1:]), len(path)

    return max(leaves, key=score)


def _capsules_of(link_el: Any, file: Path) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Collision primitives of one link as capsules (a, b, r) in the link frame (conservative bounds)."""
    out = []
    for col in link_el.findall("collision"):
        T = _origin(col, file, f"link {link_el.get('name')!r} collision")
        geom = col.find("geometry")
        if geom is None or len(geom) == 0:
            continue
        g = geom[0]
        name = link_el.get("name")
        if g.tag in ("cylinder", "capsule"):
            r = float(_floats(g.get("radius"), 1, (0,), file, f"link {name!r} {g.tag} radius")[0])
            L = float(_floats(g.get("length"), 1, (0,), file, f"link {name!r} {g.tag} length")[0])
            a_loc, b_loc = np.array([0, 0, -L / 2]), np.array([0, 0, L / 2])
        elif g.tag == "sphere":
            r = float(_floats(g.get("radius"), 1, (0,), file, f"link {name!r} sphere radius")[0])
            a_loc = b_loc = np.zeros(3)
        elif g.tag == "box":
            size = _floats(g.get("size"), 3, (0, 0, 0), file, f"link {name!r} box size")
            k = int(np.argmax(size))
            others = np.delete(size, k)
            # the capsule around the box's long axis whose radius reaches the cross-section's corners
            r = 0.5 * float(np.hypot(*others))
            a_loc, b_loc = np.zeros(3), np.zeros(3)
            a_loc[k], b_loc[k] = -size[k] / 2, size[k] / 2
        else:
            # Mesh files are never opened (collisions are primitives); a missing one is only reported.
            filename = g.get("filename") if g.tag == "mesh" else None
            missing = ""
            if filename and "://" not in filename:
                mesh_path = Path(filename) if Path(filename).is_absolute() else file.parent / filename
                if not mesh_path.is_file():
                    missing = f"; its file {filename!r} does not exist either"
            warnings.warn(
                f"{file}: link {name!r} has <{g.tag}> collision geometry, which is not turned into a capsule "
                f"(use cylinder, sphere or box){missing}",
                stacklevel=3,
            )
            continue
        if r <= 0:
            raise RegraspInputError(f"link {name!r} collision {g.tag} has radius {r} <= 0", file=file)
        out.append(((T[:3, :3] @ a_loc + T[:3, 3]), (T[:3, :3] @ b_loc + T[:3, 3]), r))
    return out


def _resolve(path_or_builtin: str | Path) -> Path:
    s = str(path_or_builtin)
    if s.startswith("builtin:"):
        key = s.split(":", 1)[1]
        if key not in BUILTIN_ROBOTS:
            raise RegraspInputError(
                f"unknown built-in robot {key!r}",
                file=s,
                fix=f"use one of {sorted(BUILTIN_ROBOTS)} or a URDF path",
            )
        return (ROBOTS_DIR / BUILTIN_ROBOTS[key]).resolve()
    return Path(s).expanduser().resolve()


def load_robot(path_or_builtin: str | Path) -> Robot:
    """Load a 6R arm from ``builtin:puma560`` / ``builtin:irb120`` or a URDF path.

    Raises `RegraspInputError` (naming the file) for a missing/malformed file, entity declarations, a
    non-tree link graph, joints other than 6 revolute ones on the root-to-flange chain, missing limits.
    """
    import pytorch_kinematics as pk

    from regrasp_jax.kinematics import ik as _ik

    path = _resolve(path_or_builtin)
    xml_root, data = _read_xml(path)
    links, joints, parent_of, children, root_link = _parse_tree(xml_root, path)
    flange = _choose_flange(links, joints, parent_of, children)
    path_links = _path_to(flange, parent_of)
    moving = [c for c in path_links[1:] if _moving(joints[c])]
    for c in moving:
        el = joints[c]
        jtype = el.get("type")
        if jtype not in ("revolute", "continuous"):
            raise RegraspInputError(
                f"joint {el.get('name')!r} on the arm's chain is {jtype!r}; only revolute joints are supported",
                file=path,
                fix="model a 6R arm (a linear track or gripper joint belongs off the root-to-flange chain)",
            )
    if len(moving) != 6:
        raise RegraspInputError(
            f"the chain {root_link!r} → {flange!r} has {len(moving)} revolute joints; only 6-joint arms are "
            "supported",
            file=path,
            fix="give a 6-joint serial arm (redundant arms are not supported yet)",
        )
    lower, upper, axes = [], [], []
    for c in moving:
        el = joints[c]
        jname = el.get("name")
        ax_el = el.find("axis")
        if ax_el is None or ax_el.get("xyz") is None:
            raise RegraspInputError(
                f"joint {jname!r} has no <axis xyz>",
                file=path,
                fix="state the axis (tools disagree on the default)",
            )
        ax = _floats(ax_el.get("xyz"), 3, (1, 0, 0), file=path, what=f"joint {jname!r} axis")
        if np.linalg.norm(ax) < 1e-9:
            raise RegraspInputError(f"joint {jname!r} has a zero axis", file=path)
        axes.append(ax / np.linalg.norm(ax))
        if el.get("type") == "continuous":
            lower.append(-CONTINUOUS_LIMIT)
            upper.append(CONTINUOUS_LIMIT)
            continue
        lim = el.find("limit")
        if lim is None or lim.get("lower") is None or lim.get("upper") is None:
            raise RegraspInputError(
                f"revolute joint {jname!r} has no <limit lower=... upper=...>",
                file=path,
                fix="add the joint's range in rad, or declare it continuous",
            )
        lo = float(_floats(lim.get("lower"), 1, (0,), path, f"joint {jname!r} lower")[0])
        hi = float(_floats(lim.get("upper"), 1, (0,), path, f"joint {jname!r} upper")[0])
        if not lo < hi:
            raise RegraspInputError(f"joint {jname!r} has lower {lo} >= upper {hi}", file=path)
        lower.append(lo)
        upper.append(hi)

    try:
        pk_chain = pk.build_serial_chain_from_urdf(data, flange)
    except Exception as e:  # the parser's own errors are not ours to expose raw
        raise RegraspInputError(f"pytorch-kinematics could not read the chain ({e})", file=path) from None
    pk_names = list(pk_chain.get_joint_parameter_names())
    our_names = [joints[c].get("name") for c in moving]
    if pk_names != our_names:
        raise RegraspInputError(
            f"pytorch-kinematics reads the joints {pk_names}, this loader {our_names}", file=path
        )

    # Walk the chain in float64 from our own parse (pytorch-kinematics rounds origins through float32).
    T_prev_joint: list[np.ndarray] = []
    T_acc = np.eye(4)
    k = -1
    link_frames: list[tuple[str, int, np.ndarray]] = [(root_link, -1, np.eye(4))]
    for c in path_links[1:]:
        T_o = _origin(joints[c], path, f"joint {joints[c].get('name')!r}")
        if _moving(joints[c]):
            T_prev_joint.append(T_acc @ T_o)
            T_acc = np.eye(4)
            k += 1
        else:
            T_acc = T_acc @ T_o
        link_frames.append((c, k, T_acc.copy()))
    chain = Chain.from_arrays(T_prev_joint, axes, T_acc)

    cap_links, cap_frame, cap_a, cap_b, cap_r = [], [], [], [], []
    for lname, kk, T_frame_link in link_frames:
        for a_l, b_l, r in _capsules_of(links[lname], path):
            cap_links.append(lname)
            cap_frame.append(kk)
            cap_a.append(T_frame_link[:3, :3] @ a_l + T_frame_link[:3, 3])
            cap_b.append(T_frame_link[:3, :3] @ b_l + T_frame_link[:3, 3])
            cap_r.append(r)

    lower_a, upper_a = np.asarray(lower), np.asarray(upper)
    params, reason = _ik.build_ik_params(chain, lower_a, upper_a)
    if not params.is_opw:
        warnings.warn(
            f"{path}: not an ortho-parallel arm with a spherical wrist ({reason}); using the numeric IK "
            "fallback (damped least squares from 8 seeds: slower, and may miss solutions)",
            stacklevel=2,
        )
    return Robot(
        name=xml_root.get("name") or path.stem,
        source=str(path),
        root_link=root_link,
        flange_link=flange,
        joint_names=tuple(our_names),
        lower=lower_a,
        upper=upper_a,
        chain=chain,
        capsule_links=tuple(cap_links),
        capsule_frame=np.asarray(cap_frame, dtype=np.int64),
        capsule_a_local=np.asarray(cap_a, dtype=np.float64).reshape(-1, 3),
        capsule_b_local=np.asarray(cap_b, dtype=np.float64).reshape(-1, 3),
        capsule_radii=np.asarray(cap_r, dtype=np.float64),
        is_opw=bool(params.is_opw),
        ik_params=params,
        opw_reason=reason,
    )
