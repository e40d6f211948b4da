"""URDF intake: the file validated as XML (defusedxml, no entity expansion, any declared encoding), the
serial chain read in float64 from our own parse and cross-checked with pytorch-kinematics (the parser of
record), and every link's collision geometry turned into capsules that contain it (`kinematics.collision`).

Mesh files are found as ROS tools find them: ``package://NAME/rel`` in a folder NAME above the URDF (or
beside one of those folders), then in the given package paths; ``file://`` URIs and paths relative to
the URDF as they are. A link whose collision geometry cannot be found or read is an error, never skipped.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import defusedxml
import defusedxml.ElementTree as DET
import numpy as np

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.files import content_hash, load_npz, save_npz
from regrasp_jax.frames import pose_matrix
from regrasp_jax.kinematics.chain import Chain
from regrasp_jax.kinematics.collision import MAX_BODIES, fit_body_capsules, primitive_capsule, snap_to_axes
from regrasp_jax.resources import robots_dir

# The joint counts `read_arm` accepts: 6R arms, and 7R arms (the Panda family, `kinematics.panda`; whether
# a 7-joint arm is of that family is `kinematics.ik`'s to decide).
ARM_JOINTS = (6, 7)

# Limits given to a `continuous` joint: one turn either way, as UR-style arms state theirs.
CONTINUOUS_LIMIT = 2.0 * math.pi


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


def _read_xml(path: Path) -> tuple[Any, bytes]:
    if not path.is_file():
        raise RegraspInputError(
            "URDF file not found", file=path, fix="give an existing .urdf path or builtin:NAME"
        )
    data = path.read_bytes()  # bytes: the XML declaration's encoding is honoured, whatever it is
    try:
        root = DET.fromstring(data)
    except defusedxml.DefusedXmlException as e:
        why = f"URDF refused: it declares XML entities or a DTD ({type(e).__name__})"
        fix = "remove the <!DOCTYPE>/<!ENTITY> declarations; URDFs need none"
        raise RegraspInputError(why, file=path, fix=fix) from None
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


def resolve_uri(uri: str, urdf: Path, package_paths: Sequence[Path] = ()) -> tuple[Path | None, list[Path]]:
    """The file a URDF's ``filename`` names, or None; and every place looked in (for the error message).

    ``package://NAME/rel``: ``A/rel`` for a folder A named NAME above the URDF or ``A/NAME/rel`` beside
    one, then the same in each of ``package_paths``; ``file://PATH``; otherwise a path (relative: to the
    URDF's folder).
    """
    looked: list[Path] = []
    if uri.startswith("package://"):
        name, _, rel = uri[len("package://") :].partition("/")
        for base in [*urdf.resolve().parents, *(Path(d).expanduser().resolve() for d in package_paths)]:
            for cand in ((base / rel) if base.name == name else None, base / name / rel):
                if cand is not None and cand not in looked:
                    looked.append(cand)
                    if cand.is_file():
                        return cand, looked
        return None, looked
    if uri.startswith("file://"):
        cand = Path(uri[len("file://") :])
    elif "://" in uri:
        return None, looked
    else:
        cand = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
    looked.append(cand)
    return (cand if cand.is_file() else None), looked


def mesh_files(root: Any, urdf: Path, package_paths: Sequence[Path] = ()) -> list[Path]:
    """The collision mesh files of a URDF that exist (its cache key hashes them)."""
    out = []
    for m in root.iter("mesh"):
        found, _ = resolve_uri(m.get("filename") or "", urdf, package_paths)
        if found is not None:
            out.append(found)
    return out


def _mesh_vertices(
    g: Any, name: str, file: Path, package_paths: Sequence[Path]
) -> tuple[list[np.ndarray], float, str]:
    """Vertices (n_k, 3) m in the mesh frame of each closed body of a ``<mesh>`` element (all of them as
    one body unless it has 2 to `MAX_BODIES`, each closed), its volume m³ (overlapping shells counted
    once each, as the capsules fitted to them are) and its file."""
    import trimesh

    uri = g.get("filename")
    if not uri:
        raise RegraspInputError(f"link {name!r}: a collision <mesh> has no filename", file=file)
    found, looked = resolve_uri(uri, file, package_paths)
    if found is None:
        where = ", ".join(str(x) for x in looked) if looked else "nowhere (an unsupported URI scheme)"
        fix = "give --package-path DIR (the folder that holds the package), or correct the filename"
        raise RegraspInputError(
            f"link {name!r}: collision mesh {uri!r} not found (looked in {where})", file=file, fix=fix
        )
    try:
        mesh: Any = trimesh.load(str(found), force="mesh")
        verts = np.asarray(mesh.vertices, dtype=np.float64)
    except Exception as e:  # trimesh's loaders raise what their formats raise
        raise RegraspInputError(
            f"link {name!r}: cannot read the collision mesh {str(found)!r} ({type(e).__name__}: {e})",
            file=file,
            fix="export it as STL, OBJ or PLY",
        ) from None
    if len(verts) == 0 or not np.all(np.isfinite(verts)):
        raise RegraspInputError(
            f"link {name!r}: the collision mesh {str(found)!r} has no (finite) vertices", file=file
        )
    scale = _floats(g.get("scale"), 3, (1, 1, 1), file, f"link {name!r} mesh scale")
    if np.any(scale <= 0):
        raise RegraspInputError(f"link {name!r}: mesh scale {scale.tolist()} must be positive", file=file)
    verts = verts * scale[None, :]
    try:
        vol = float(abs(mesh.volume)) * float(np.prod(scale)) if mesh.is_watertight else 0.0
        if vol <= 0:
            vol = float(trimesh.convex.convex_hull(verts).volume)
    except Exception:  # a flat mesh has no hull volume
        vol = 0.0
    bodies = [verts]
    if mesh.is_watertight:
        parts = mesh.split(only_watertight=False)
        if 1 < len(parts) <= MAX_BODIES and all(p.is_watertight for p in parts):
            bodies = [np.asarray(p.vertices, dtype=np.float64) * scale[None, :] for p in parts]
    return bodies, vol, str(found)


def _capsules_of(
    link_el: Any, file: Path, package_paths: Sequence[Path]
) -> tuple[list[tuple[np.ndarray, np.ndarray, float, str]], float]:
    """Every collision element of one link as capsules (a, b, r, source) in the link frame that contain
    it (`kinematics.collision`), and the volume (m³) of the geometry itself."""
    out: list[tuple[np.ndarray, np.ndarray, float, str]] = []
    volume = 0.0
    name = link_el.get("name")
    for col in link_el.findall("collision"):
        T = _origin(col, file, f"link {name!r} collision")
        geom = col.find("geometry")
        if geom is None or len(geom) == 0:
            raise RegraspInputError(
                f"link {name!r}: a <collision> has no <geometry>",
                file=file,
                fix="give its shape or remove it",
            )
        g = geom[0]
        if g.tag in ("cylinder", "capsule"):
            size = np.array(
                [
                    _floats(g.get("radius"), 1, (0,), file, f"link {name!r} {g.tag} radius")[0],
                    _floats(g.get("length"), 1, (0,), file, f"link {name!r} {g.tag} length")[0],
                ]
            )
        elif g.tag == "sphere":
            size = _floats(g.get("radius"), 1, (0,), file, f"link {name!r} sphere radius")
        elif g.tag == "box":
            size = _floats(g.get("size"), 3, (0, 0, 0), file, f"link {name!r} box size")
        elif g.tag == "mesh":
            bodies, vol, found = _mesh_vertices(g, name, file, package_paths)
            volume += vol
            for a, b, r in fit_body_capsules([v @ T[:3, :3].T + T[:3, 3] for v in bodies]):
                out.append((a, b, r, f"mesh {found}"))
            continue
        else:
            raise RegraspInputError(
                f"link {name!r} has <{g.tag}> collision geometry, which URDF does not define",
                file=file,
                fix="use box, cylinder, sphere or mesh",
            )
        if np.any(size <= 0):
            raise RegraspInputError(
                f"link {name!r} collision {g.tag} has a size {size.tolist()} that is not positive", file=file
            )
        a_loc, b_loc, r, vol = primitive_capsule(g.tag, size)
        volume += vol
        out.append((T[:3, :3] @ a_loc + T[:3, 3], T[:3, :3] @ b_loc + T[:3, 3], r, g.tag))
    return out, volume


@dataclass(frozen=True, eq=False)
class ArmDescription:
    """What a URDF says about a 6R or 7R arm: the chain, joint limits and collision capsules (numpy, SI units).

    ``lower``/``upper`` (n_joints,) rad. Capsules: ``capsule_a_local``/``capsule_b_local`` (n_capsule, 3) m
    in the frame after joint ``capsule_frame`` (−1 = root), radii ``capsule_radii`` (n_capsule,) m.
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
    capsule_sources: tuple[str, ...]  # per capsule: "cylinder", "box", "sphere", "capsule", "mesh FILE"
    capsule_link_a: np.ndarray  # (n_capsule, 3) m: the same endpoints in the frame of the capsule's link
    capsule_link_b: np.ndarray
    geometry_links: tuple[str, ...]  # the chain's links with collision geometry
    geometry_volumes: np.ndarray  # (n_geometry_link,) m³ of that geometry
    velocity: np.ndarray  # (n_joints,) rad/s from <limit velocity>; nan where the URDF gives none


def read_arm(
    path: Path, cache_dir: Path | None = None, package_paths: Sequence[Path] = (), *, use_shipped: bool = True
) -> ArmDescription:
    """Read and validate a URDF's root-to-flange chain (pytorch-kinematics checks the joints it reads).

    ``cache_dir``: a folder where the parsed chain and the capsules fitted to its meshes are kept, keyed by
    the bytes of the URDF and of its meshes and by this reader's code, so that a later call reads it back
    without importing torch or refitting (its warnings are kept and given again). A built-in URDF reads
    its parse from the package (``use_shipped``; ``scripts/make_robots.py`` writes it, keyed like a cache
    entry, so a stale one is parsed again). ``package_paths``:
    folders searched for ``package://`` meshes after those above the URDF. Raises `RegraspInputError` (naming the file) for a missing/malformed file, entity
    declarations, a non-tree link graph, joints other than 6 or 7 revolute ones on the root-to-flange
    chain (`ARM_JOINTS`), missing limits.
    """
    if not path.is_file():
        return _parse_arm(path, package_paths)
    data = path.read_bytes()
    try:
        meshes = mesh_files(DET.fromstring(data), path, package_paths)
    except Exception:  # a malformed file: the parse below says what is wrong
        return _parse_arm(path, package_paths)
    shipped = _shipped_key(path, data, meshes) if use_shipped else None
    if shipped is not None:
        arrays = load_npz(shipped[0], key=shipped[1])
        if arrays is not None:
            arm = _arm_from_arrays(_rebased(arrays, "$ROBOTS", str(robots_dir().resolve())))
            return dataclasses.replace(arm, source=str(path))
    if cache_dir is None:
        return _parse_arm(path, package_paths)
    key = content_hash(
        "arm",
        _reader_version(),
        str(path),
        data,
        *[str(m) for m in meshes],
        *[m.read_bytes() for m in meshes],
    )
    entry = Path(cache_dir) / "robots" / f"{key}.npz"
    arrays = load_npz(entry, key=key)
    if arrays is not None:
        for text in arrays["warnings"]:
            warnings.warn(str(text), stacklevel=2)
        return _arm_from_arrays(arrays)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        arm = _parse_arm(path, package_paths)
    texts = [str(w.message) for w in caught]
    for w in caught:
        warnings.warn(w.message, stacklevel=2)
    try:
        save_npz(entry, _arm_arrays(arm, texts), key=key)
    except OSError:  # a cache that cannot be written costs time, nothing else
        pass
    return arm


#: Where the parses of the built-in URDFs ship (``scripts/make_robots.py`` writes them). Keyed by this
#: reader's code (`_reader_version`): after a change to it, run the script again (tests/test_robot_files.py
#: fails until then; a stale entry only costs a parse).
SHIPPED_FOLDER = "parsed"


def _shipped_key(path: Path, data: bytes, meshes: list[Path]) -> tuple[Path, str] | None:
    """(entry, key) of a built-in URDF's shipped parse, keyed like a cache entry but by paths relative to
    the robots folder (None: not a file of that folder)."""
    root = robots_dir().resolve()
    try:
        rel = path.resolve().relative_to(root)
        rel_meshes = [m.resolve().relative_to(root).as_posix() for m in meshes]
    except ValueError:
        return None
    key = content_hash(
        "arm-shipped", _reader_version(), rel.as_posix(), data, *rel_meshes, *[m.read_bytes() for m in meshes]
    )
    return root / SHIPPED_FOLDER / (rel.as_posix().replace("/", "__") + ".npz"), key


def write_shipped_parse(path: Path) -> Path:
    """Parse a built-in URDF (`read_arm` without any cache) and write the entry `read_arm` then reads
    instead of importing torch; returns the entry. For ``scripts/make_robots.py``."""
    path = Path(path)
    data = path.read_bytes()
    found = _shipped_key(path, data, mesh_files(DET.fromstring(data), path))
    if found is None:
        raise ValueError(f"{path} is not a file of {robots_dir()}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        arm = _parse_arm(path)
    if caught:
        raise ValueError(f"{path}: a built-in URDF must read without warnings ({caught[0].message})")
    arrays = _rebased(_arm_arrays(arm, []), str(robots_dir().resolve()), "$ROBOTS")
    return save_npz(found[0], arrays, key=found[1])


def _rebased(arrays: dict[str, np.ndarray], old: str, new: str) -> dict[str, np.ndarray]:
    """``arrays`` with ``old`` replaced by ``new`` in every string (the paths of a shipped parse)."""
    out = dict(arrays)
    for name, a in arrays.items():
        if a.dtype.kind == "U" and a.size:
            out[name] = np.array([x.replace(old, new) for x in a.ravel().tolist()]).reshape(a.shape)
    return out


def _reader_version() -> str:
    """A hash of the modules that read a URDF into an `ArmDescription`."""
    here = Path(__file__).resolve().parent
    return content_hash(
        *[(here / name).read_bytes() for name in ("urdf.py", "chain.py", "terms.py", "collision.py")]
    )


def _arm_arrays(arm: ArmDescription, warning_texts: list[str]) -> dict[str, np.ndarray]:
    """An `ArmDescription` as plain arrays (strings as unicode arrays: no pickles)."""
    return {
        "names": np.array([arm.name, arm.source, arm.root_link, arm.flange_link]),
        "joint_names": np.array(arm.joint_names),
        "lower": arm.lower,
        "upper": arm.upper,
        "T_prev_joint": np.array(arm.chain.T_prev_joint, dtype=np.float64),
        "axes": np.array(arm.chain.axes, dtype=np.float64),
        "T_last_flange": np.array(arm.chain.T_last_flange, dtype=np.float64),
        "capsule_links": np.array(arm.capsule_links, dtype=str),
        "capsule_frame": arm.capsule_frame,
        "capsule_a_local": arm.capsule_a_local,
        "capsule_b_local": arm.capsule_b_local,
        "capsule_radii": arm.capsule_radii,
        "capsule_sources": np.array(arm.capsule_sources, dtype=str),
        "capsule_link_a": arm.capsule_link_a,
        "capsule_link_b": arm.capsule_link_b,
        "geometry_links": np.array(arm.geometry_links, dtype=str),
        "geometry_volumes": arm.geometry_volumes,
        "velocity": arm.velocity,
        "warnings": np.array(warning_texts, dtype=str),
    }


def _arm_from_arrays(a: dict[str, np.ndarray]) -> ArmDescription:
    name, source, root_link, flange_link = (str(x) for x in a["names"])
    return ArmDescription(
        name=name,
        source=source,
        root_link=root_link,
        flange_link=flange_link,
        joint_names=tuple(str(x) for x in a["joint_names"]),
        lower=a["lower"],
        upper=a["upper"],
        chain=Chain.from_arrays(list(a["T_prev_joint"]), list(a["axes"]), a["T_last_flange"]),
        capsule_links=tuple(str(x) for x in a["capsule_links"]),
        capsule_frame=a["capsule_frame"],
        capsule_a_local=a["capsule_a_local"],
        capsule_b_local=a["capsule_b_local"],
        capsule_radii=a["capsule_radii"],
        capsule_sources=tuple(str(x) for x in a["capsule_sources"]),
        capsule_link_a=a["capsule_link_a"].reshape(-1, 3),
        capsule_link_b=a["capsule_link_b"].reshape(-1, 3),
        geometry_links=tuple(str(x) for x in a["geometry_links"]),
        geometry_volumes=a["geometry_volumes"],
        velocity=a["velocity"],
    )


@dataclass(frozen=True, eq=False)
class SerialChain:
    """The root-to-flange chain of revolute joints a URDF describes (numpy, SI units), any number n of them.

    ``lower``/``upper``/``velocity`` (n,) rad and rad/s (velocity nan where the URDF gives none);
    ``link_frames``: every link on the chain as (name, the joint after which it moves (-1: the root),
    T from that joint's frame to the link (4, 4)).
    """

    root_link: str
    flange_link: str
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    chain: Chain
    link_frames: tuple[tuple[str, int, np.ndarray], ...]


def _serial_chain(
    xml_root: Any, path: Path, n_joints: tuple[int, ...] | None
) -> tuple[SerialChain, dict[str, Any]]:
    """The root-to-flange chain of a parsed URDF (with its links by name); ``n_joints``:
    the numbers of revolute joints accepted (None: any), checked before the joints' limits are read."""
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
    if n_joints is not None and len(moving) not in n_joints:
        raise RegraspInputError(
            f"the chain {root_link!r} → {flange!r} has {len(moving)} revolute joints; only 6-joint arms "
            "(and 7-joint arms of the Panda family) are supported",
            file=path,
            fix="give a 6-joint serial arm or a Panda-like 7-joint one (other redundant arms are not supported)",
        )
    lower, upper, axes, velocity = [], [], [], []
    for c in moving:
        el = joints[c]
        jname = el.get("name")
        lim_el = el.find("limit")
        v = None if lim_el is None else lim_el.get("velocity")
        vel = float(_floats(v, 1, (0,), path, f"joint {jname!r} velocity")[0]) if v is not None else math.nan
        velocity.append(vel if vel > 0 else math.nan)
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

    serial = SerialChain(
        root_link=root_link,
        flange_link=flange,
        joint_names=tuple(joints[c].get("name") for c in moving),
        lower=np.asarray(lower, dtype=np.float64),
        upper=np.asarray(upper, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        chain=chain,
        link_frames=tuple(link_frames),
    )
    return serial, links


def read_chain(path: Path) -> SerialChain:
    """The root-to-flange chain of a URDF with any number of revolute joints (our float64 parse only: no
    collision geometry, no pytorch-kinematics cross-check). `read_arm`, for the maps and plans, requires 6
    or 7 (`ARM_JOINTS`).

    Raises `RegraspInputError` (naming the file) as `read_arm` does, but for the joint count.
    """
    xml_root, _ = _read_xml(Path(path))
    return _serial_chain(xml_root, Path(path), None)[0]


def _parse_arm(path: Path, package_paths: Sequence[Path] = ()) -> ArmDescription:
    """`read_arm` without the cache: our own parse, cross-checked by pytorch-kinematics."""
    import pytorch_kinematics as pk

    xml_root, data = _read_xml(path)
    serial, links = _serial_chain(xml_root, path, ARM_JOINTS)
    root_link, flange, chain = serial.root_link, serial.flange_link, serial.chain
    lower, upper, velocity, link_frames = serial.lower, serial.upper, serial.velocity, serial.link_frames

    cap_links, cap_frame, cap_a, cap_b, cap_r, cap_src, link_a, link_b = [], [], [], [], [], [], [], []
    geo_links, geo_vol = [], []
    for lname, kk, T_frame_link in link_frames:
        caps, volume = _capsules_of(links[lname], path, package_paths)
        if caps:
            geo_links.append(lname)
            geo_vol.append(volume)
        for a_l, b_l, r, src in caps:
            a_k = T_frame_link[:3, :3] @ a_l + T_frame_link[:3, 3]
            b_k = T_frame_link[:3, :3] @ b_l + T_frame_link[:3, 3]
            a_k, b_k, r = snap_to_axes(chain, kk, a_k, b_k, r)
            cap_links.append(lname)
            cap_frame.append(kk)
            cap_a.append(a_k)
            cap_b.append(b_k)
            cap_r.append(r)
            cap_src.append(src)
            # the same ends in the link's own frame (for `collision_model`)
            link_a.append(T_frame_link[:3, :3].T @ (a_k - T_frame_link[:3, 3]))
            link_b.append(T_frame_link[:3, :3].T @ (b_k - T_frame_link[:3, 3]))

    # the parser of record reads the same chain (after our checks, whose messages name the link)
    try:
        pk_chain = pk.build_serial_chain_from_urdf(data, flange)
    except Exception as e:  # the parser's own errors are not ours to expose raw
        raise RegraspInputError(f"pytorch-kinematics could not read the chain ({e})", file=path) from None
    pk_names = list(pk_chain.get_joint_parameter_names())
    our_names = list(serial.joint_names)
    if pk_names != our_names:
        raise RegraspInputError(
            f"pytorch-kinematics reads the joints {pk_names}, this loader {our_names}", file=path
        )

    return ArmDescription(
        name=xml_root.get("name") or path.stem,
        source=str(path),
        root_link=root_link,
        flange_link=flange,
        joint_names=tuple(our_names),
        lower=np.asarray(lower),
        upper=np.asarray(upper),
        chain=chain,
        capsule_links=tuple(cap_links),
        capsule_frame=np.asarray(cap_frame, dtype=np.int64),
        capsule_a_local=np.asarray(cap_a, dtype=np.float64).reshape(-1, 3),
        capsule_b_local=np.asarray(cap_b, dtype=np.float64).reshape(-1, 3),
        capsule_radii=np.asarray(cap_r, dtype=np.float64),
        capsule_sources=tuple(cap_src),
        capsule_link_a=np.asarray(link_a, dtype=np.float64).reshape(-1, 3),
        capsule_link_b=np.asarray(link_b, dtype=np.float64).reshape(-1, 3),
        geometry_links=tuple(geo_links),
        geometry_volumes=np.asarray(geo_vol, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
    )
