"""Write the built-in robots as ROS-style description packages, meshes exported from their primitives.

From ``regrasp_jax/data/robots/{puma560,irb120,ur5e,panda}.urdf`` (cylinders, spheres and boxes) this
writes ``regrasp_jax/data/robots/<name>_description/`` as a robot vendor ships it: ``package.xml``,
``urdf/<name>.urdf`` (an encoding declaration, numbers rounded to 5 decimals, every collision element a
``package://`` mesh named as the vendor names it, visuals on the same meshes, velocity and effort on
every joint) and ``meshes/collision/*.stl`` (binary STL). Each mesh is the union of a link's primitives,
a cylinder read as the capsule the planner reads it as (robots/README.md), circumscribed so that it
encloses the primitive by ``MARGIN``; a link of several primitives gets one closed shell per primitive in
its file (a mesh of several bodies, as CAD exports of assemblies are), since the capsules fitted to the
hull of one fused body would be 2 to 5 times its volume. To exercise the vendor cases one link per
robot is written in millimetres (``scale="0.001 0.001 0.001"``) and one link has two collision elements
(a single capsule cut in two, or several primitives split into the first and the rest; the second mesh
in its own frame with an ``<origin>``).

Into the package data it also writes ``parsed/*.npz``: every built-in URDF as `kinematics.urdf.read_arm`
parses it (cross-checked by pytorch-kinematics), which ``read_arm`` then reads instead of importing torch.

Run after changing a primitive URDF or the URDF reader: ``python scripts/make_robots.py`` (``--out DIR``
writes the description packages elsewhere); tests/test_robot_files.py checks that the shipped files equal
what this writes, byte for byte, and that the shipped parses are current and equal a fresh parse.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from defusedxml import ElementTree

from regrasp_jax.geometry.mesh import mesh_stl_bytes
from regrasp_jax.kinematics.urdf import write_shipped_parse
from regrasp_jax.resources import BUILTIN_ROBOTS, robots_dir

MARGIN = 1e-5  # m: each mesh encloses its primitive by this much, far above float32 STL round-off (~1e-8 m)
DECIMALS = 5  # digits after the point in the vendor files, as ROS-Industrial descriptions write them
_SEGMENTS = 32  # facets around a capsule; with the circumscription the mesh is at most 0.5 % outside it
_ICOSPHERE_LEVEL = 3  # 1280 faces per sphere


@dataclass(frozen=True)
class Vendor:
    """How one robot is written: joint velocity/effort, mesh names, the millimetre link, the link in two."""

    name: str
    velocity: tuple[float, ...]  # rad/s per moving joint (sources: robots/README.md)
    effort: tuple[float, ...]  # N·m per moving joint
    mm_link: str  # its mesh is written in millimetres, with scale 0.001
    split_link: (
        str  # two collision elements: its capsule cut at the middle, or its first primitive and the rest
    )
    split_names: tuple[str, str] = field(default=("", ""))  # mesh names of the two parts
    mesh_names: tuple[
        tuple[str, str], ...
    ] = ()  # (link, mesh) as the vendor names them; else the link's name

    def mesh_name(self, link: str) -> str:
        """The file name (no suffix) of a link's mesh."""
        return dict(self.mesh_names).get(link, link)


# PUMA 560: no joint speeds are published in the sources of robots/README.md; each is the datasheet's
# 0.5 m/s tool speed over the joint's longest lever to the parallel-jaw gripper's grasp point, rounded
# down (README).
# IRB 120: ABB's product specification, 250/250/250/320/320/420 °/s.
# UR5e, Panda: the primitive files' own (ur_description's joint_limits.yaml; Franka's published limits).
VENDORS = {
    "puma560": Vendor(
        "puma560",
        velocity=(0.4834, 0.4884, 0.8448, 3.1308, 3.1308, 3.1308),
        effort=(97.6, 186.4, 89.4, 24.2, 20.1, 21.3),
        mm_link="link_2",
        split_link="link_3",
        split_names=("link_3_elbow", "link_3_wrist"),
    ),
    "irb120": Vendor(
        "irb120",
        velocity=(4.36332, 4.36332, 4.36332, 5.58505, 5.58505, 7.33038),
        effort=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        mm_link="link_2",
        split_link="link_4",
        split_names=("link_4_elbow", "link_4_wrist"),
    ),
    # ur_description's mesh names (meshes/ur5e/collision/*.stl)
    "ur5e": Vendor(
        "ur5e",
        velocity=(math.pi,) * 6,
        effort=(150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
        mm_link="upper_arm_link",
        split_link="forearm_link",
        split_names=("forearm_elbow", "forearm_tube"),
        mesh_names=(
            ("base_link", "base"),
            ("shoulder_link", "shoulder"),
            ("upper_arm_link", "upperarm"),
            ("forearm_link", "forearm"),
            ("wrist_1_link", "wrist1"),
            ("wrist_2_link", "wrist2"),
            ("wrist_3_link", "wrist3"),
        ),
    ),
    # franka_description's mesh names (meshes/collision/link0.stl ... link7.stl)
    "panda": Vendor(
        "panda",
        velocity=(2.175,) * 4 + (2.61,) * 3,
        effort=(87.0,) * 4 + (12.0,) * 3,
        mm_link="panda_link4",
        split_link="panda_link5",
        split_names=("link5_elbow", "link5_wrist"),
        mesh_names=tuple((f"panda_link{k}", f"link{k}") for k in range(8)),
    ),
}


def num(x: float) -> str:
    """A number as a vendor file writes it: at most ``DECIMALS`` decimals, no trailing zeros, no ``-0``."""
    s = f"{x:.{DECIMALS}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def nums(values: Any) -> str:
    """Space-separated `num` of each value."""
    return " ".join(num(float(v)) for v in values)


def rpy_matrix(rpy: Any) -> np.ndarray:
    """(3, 3) URDF rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    return trimesh.transformations.euler_matrix(*(float(a) for a in rpy), axes="sxyz")[:3, :3]


def origin_matrix(element: Any) -> np.ndarray:
    """(4, 4) pose of an element's ``<origin>`` in its link frame (identity when absent)."""
    T = np.eye(4)
    o = element.find("origin")
    if o is not None:
        T[:3, :3] = rpy_matrix(o.get("rpy", "0 0 0").split())
        T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
    return T


@dataclass(frozen=True)
class Primitive:
    """One collision primitive of a primitive URDF, in its link frame."""

    kind: str  # "capsule" (a URDF cylinder, read as a capsule), "sphere" or "box"
    T_link_shape: np.ndarray  # (4, 4); the capsule's axis and the box's frame are this frame's
    size: tuple[float, ...]  # capsule (radius, length); sphere (radius,); box (x, y, z) m


def primitives(urdf: Path) -> dict[str, list[Primitive]]:
    """Every link's collision primitives, in file order (links without collision map to [])."""
    root = ElementTree.parse(urdf).getroot()
    out: dict[str, list[Primitive]] = {}
    for link in root.findall("link"):
        shapes = []
        for col in link.findall("collision"):
            g = col.find("geometry")
            T = origin_matrix(col)
            if (c := g.find("cylinder")) is not None:
                shapes.append(Primitive("capsule", T, (float(c.get("radius")), float(c.get("length")))))
            elif (s := g.find("sphere")) is not None:
                shapes.append(Primitive("sphere", T, (float(s.get("radius")),)))
            elif (b := g.find("box")) is not None:
                shapes.append(Primitive("box", T, tuple(float(v) for v in b.get("size").split())))
            else:
                raise ValueError(f"{urdf}: link {link.get('name')!r} has a collision that is no primitive")
        out[str(link.get("name"))] = shapes
    return out


def cut(p: Primitive) -> tuple[Primitive, Primitive]:
    """A capsule cut at its middle: two capsules of half the length whose union is the capsule."""
    if p.kind != "capsule":
        raise ValueError(f"only a capsule is cut in two, not a {p.kind}")
    r, length = p.size
    halves = []
    for sign in (-1.0, 1.0):
        T = p.T_link_shape.copy()
        T[:3, 3] += sign * 0.25 * length * p.T_link_shape[:3, 2]
        halves.append(Primitive("capsule", T, (r, 0.5 * length)))
    return halves[0], halves[1]


def _circumscribed(make: Any, radius: float, core: np.ndarray) -> trimesh.Trimesh:
    """A convex mesh from ``make(rho)`` whose faces are all ≥ radius + MARGIN from the core points (k, 3).

    Every face's distance from a convex core scales with rho (the meshes are core ⊕ rho·polytope), so
    one measurement sets it; the assert keeps that promise.
    """
    target = radius + MARGIN

    def clearance(mesh: trimesh.Trimesh) -> float:
        offsets = np.einsum("fj,fj->f", mesh.face_normals, mesh.triangles[:, 0])  # (f,) plane offsets
        return float(np.min(offsets[:, None] - mesh.face_normals @ core.T))

    mesh = make(target)
    mesh = make(target * target / clearance(mesh))
    assert clearance(mesh) >= target * (1.0 - 1e-12), "the mesh does not enclose its primitive"
    return mesh


def primitive_mesh(p: Primitive) -> trimesh.Trimesh:
    """A closed mesh that encloses the primitive by ``MARGIN``, in the link frame."""
    if p.kind == "capsule":
        r, length = p.size
        core = np.array([[0.0, 0.0, -0.5 * length], [0.0, 0.0, 0.5 * length]])
        mesh = _circumscribed(
            lambda rho: trimesh.creation.capsule(height=length, radius=rho, count=[_SEGMENTS, _SEGMENTS]),
            r,
            core,
        )
    elif p.kind == "sphere":
        mesh = _circumscribed(
            lambda rho: trimesh.creation.icosphere(subdivisions=_ICOSPHERE_LEVEL, radius=rho),
            p.size[0],
            np.zeros((1, 3)),
        )
    else:
        mesh = trimesh.creation.box(extents=np.asarray(p.size) + 2.0 * MARGIN)
    mesh.apply_transform(p.T_link_shape)
    return mesh


def shells(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh of several closed shells (their union as solids, each a body of its own)."""
    if len(meshes) == 1:
        return meshes[0]
    return trimesh.util.concatenate(meshes)


def split(shapes: list[Primitive]) -> tuple[list[Primitive], list[Primitive]]:
    """A link's collision cut into two parts whose union is the link's: one capsule at its middle, several
    primitives into the first and the rest."""
    if len(shapes) == 1:
        first, second = cut(shapes[0])
        return [first], [second]
    return shapes[:1], shapes[1:]


@dataclass(frozen=True)
class Element:
    """A collision element of the vendor URDF: its mesh (in the mesh's own units) and how it is placed."""

    link: str
    mesh_name: str
    mesh: trimesh.Trimesh  # in the mesh frame, in the file's units
    T_link_mesh: np.ndarray  # (4, 4), translation only
    scale: float  # 1.0 (m) or 0.001 (a file in mm)


def elements(name: str) -> list[Element]:
    """The collision elements of robot ``name``'s vendor URDF, link by link in file order."""
    vendor = VENDORS[name]
    out = []
    for link, shapes in primitives(robots_dir() / f"{name}.urdf").items():
        if not shapes:
            continue
        if link == vendor.split_link:
            first, second = split(shapes)
            out.append(
                Element(
                    link, vendor.split_names[0], shells([primitive_mesh(p) for p in first]), np.eye(4), 1.0
                )
            )
            # the second part in its own frame (at its first primitive), placed by <origin>: the vendor
            # case of a mesh not in the link frame
            T_link_mesh = np.eye(4)
            T_link_mesh[:3, 3] = np.round(second[0].T_link_shape[:3, 3], DECIMALS)
            centred = shells([primitive_mesh(p) for p in second])
            centred.apply_translation(-T_link_mesh[:3, 3])
            out.append(Element(link, vendor.split_names[1], centred, T_link_mesh, 1.0))
        else:
            mesh = shells([primitive_mesh(p) for p in shapes])
            scale = 0.001 if link == vendor.mm_link else 1.0
            if scale != 1.0:
                mesh = mesh.copy()
                mesh.apply_scale(1.0 / scale)
            out.append(Element(link, vendor.mesh_name(link), mesh, np.eye(4), scale))
    for e in out:
        if not (e.mesh.is_watertight and e.mesh.is_winding_consistent and e.mesh.volume > 0):
            raise AssertionError(f"{name}: the mesh of {e.mesh_name} is not a closed solid")
    return out


def _geometry(package: str, e: Element, indent: str) -> str:
    scale = f' scale="{nums([e.scale] * 3)}"' if e.scale != 1.0 else ""
    xyz = nums(e.T_link_mesh[:3, 3])
    return (
        f'{indent}<origin xyz="{xyz}" rpy="0 0 0"/>\n'
        f"{indent}<geometry>\n"
        f'{indent}  <mesh filename="package://{package}/meshes/collision/{e.mesh_name}.stl"{scale}/>\n'
        f"{indent}</geometry>\n"
    )


def vendor_urdf(name: str, elems: list[Element]) -> str:
    """The vendor-style URDF text of robot ``name`` (its joints as in the primitive file, rounded)."""
    vendor = VENDORS[name]
    package = f"{name}_description"
    root = ElementTree.parse(robots_dir() / f"{name}.urdf").getroot()
    lines = [
        '<?xml version="1.0" encoding="utf-8"?>',
        f"<!-- {name}, written by scripts/make_robots.py from regrasp_jax/data/robots/{name}.urdf in the",
        "     style of a vendor description package; sources of every number: regrasp_jax/data/robots/README.md -->",
        f'<robot name="{root.get("name")}">',
        f'  <material name="{name}_grey">',
        '    <color rgba="0.75 0.75 0.75 1"/>',
        "  </material>",
    ]
    for link in root.findall("link"):
        link_name = str(link.get("name"))
        mine = [e for e in elems if e.link == link_name]
        if not mine:
            lines.append(f'  <link name="{link_name}"/>')
            continue
        lines.append(f'  <link name="{link_name}">')
        for e in mine:
            lines += ["    <visual>", _geometry(package, e, "      ").rstrip("\n")]
            lines += [f'      <material name="{name}_grey"/>', "    </visual>"]
        for e in mine:
            lines += ["    <collision>", _geometry(package, e, "      ").rstrip("\n"), "    </collision>"]
        lines.append("  </link>")
    moving = 0
    for joint in root.findall("joint"):
        kind = joint.get("type")
        lines.append(f'  <joint name="{joint.get("name")}" type="{kind}">')
        o = joint.find("origin")
        xyz = o.get("xyz", "0 0 0").split() if o is not None else ["0"] * 3
        rpy = o.get("rpy", "0 0 0").split() if o is not None else ["0"] * 3
        lines.append(f'    <origin xyz="{nums(xyz)}" rpy="{nums(rpy)}"/>')
        lines.append(f'    <parent link="{joint.find("parent").get("link")}"/>')
        lines.append(f'    <child link="{joint.find("child").get("link")}"/>')
        if kind != "fixed":
            axis = joint.find("axis").get("xyz").split()
            limit = joint.find("limit")
            lines.append(f'    <axis xyz="{nums(axis)}"/>')
            lines.append(
                f'    <limit lower="{num(float(limit.get("lower")))}" upper="{num(float(limit.get("upper")))}"'
                f' effort="{num(vendor.effort[moving])}" velocity="{num(vendor.velocity[moving])}"/>'
            )
            moving += 1
        lines.append("  </joint>")
    if moving != len(vendor.velocity):
        raise ValueError(f"{name}: {moving} moving joints, {len(vendor.velocity)} velocities")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def package_xml(name: str) -> str:
    """A ROS package manifest (format 2) for the description package."""
    return (
        '<?xml version="1.0"?>\n'
        '<package format="2">\n'
        f"  <name>{name}_description</name>\n"
        "  <version>0.1.0</version>\n"
        f"  <description>The {name} of regrasp_jax as a description package: URDF and collision meshes,\n"
        f"    written by scripts/make_robots.py from regrasp_jax/data/robots/{name}.urdf.</description>\n"
        '  <maintainer email="regrasp_jax@example.org">regrasp_jax</maintainer>\n'
        "  <license>MIT</license>\n"
        "  <buildtool_depend>catkin</buildtool_depend>\n"
        "  <export/>\n"
        "</package>\n"
    )


def files(name: str) -> dict[str, bytes]:
    """Every file of ``<name>_description`` by its path relative to the robots folder."""
    package = f"{name}_description"
    elems = elements(name)
    out = {
        f"{package}/package.xml": package_xml(name).encode(),
        f"{package}/urdf/{name}.urdf": vendor_urdf(name, elems).encode(),
    }
    for e in elems:
        out[f"{package}/meshes/collision/{e.mesh_name}.stl"] = mesh_stl_bytes(e.mesh)
    return out


def main(argv: list[str] | None = None) -> None:
    """Write both description packages into the package data (or into ``--out DIR``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=None, help="folder to write into (default: the package's robots/)"
    )
    given = parser.parse_args(argv).out
    out = given or robots_dir()
    for name in VENDORS:
        for rel, data in files(name).items():
            path = out / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            print(path)
    if given is None:
        # the parses `read_arm` ships, so that a built-in robot loads without importing torch
        for name in BUILTIN_ROBOTS:
            print(write_shipped_parse(robots_dir() / BUILTIN_ROBOTS[name]))


if __name__ == "__main__":
    main()
