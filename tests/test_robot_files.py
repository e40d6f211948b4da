"""The vendor-style built-in robots (``regrasp_jax/data/robots/*_description``), read as a user's files.

* the shipped files are what scripts/make_robots.py writes, byte for byte;
* the URDF has a vendor's form (encoding declaration, ``package://`` meshes, a millimetre mesh with
  ``scale``, a link with two collision elements, velocity and effort on every joint) and the kinematics
  of the primitive URDF it comes from, to the 5 decimals it is rounded to;
* every mesh is a closed solid, and the meshes of each link contain the link's primitives (sample
  points on their surfaces, cylinders read as capsules as robots/README.md says); a link of several
  primitives (the UR5e's and the Panda's) has one closed convex shell per primitive in its mesh, each
  body tested on its own (ray parity over the whole mesh calls a point inside two overlapping shells
  outside);
* the parses shipped with every built-in URDF (``parsed/``) are current and equal a fresh parse, and a
  built-in robot then loads without importing torch.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from defusedxml import ElementTree

from regrasp_jax.kinematics.chain import Chain
from regrasp_jax.kinematics.urdf import read_arm
from regrasp_jax.resources import BUILTIN_ROBOTS, builtin_robot, robots_dir

REPO = Path(__file__).resolve().parent.parent
ROBOTS = ("puma560", "irb120", "ur5e", "panda")
ROUNDED = 5e-6  # the vendor files round every number to 5 decimals


def _tree(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def test_the_shipped_robot_files_are_what_the_script_writes(tmp_path) -> None:
    subprocess.run(
        [sys.executable, str(REPO / "scripts" / "make_robots.py"), "--out", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    for name in ROBOTS:
        package = f"{name}_description"
        written, shipped = _tree(tmp_path / package), _tree(robots_dir() / package)
        assert sorted(shipped) == sorted(written), "run scripts/make_robots.py"
        for rel, data in written.items():
            assert shipped[rel] == data, f"{package}/{rel} differs: run scripts/make_robots.py"


def _origin(element) -> np.ndarray:
    T = np.eye(4)
    o = element.find("origin")
    if o is not None:
        rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
        T = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
        T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
    return T


def _vendor_meshes(name: str) -> dict[str, list[trimesh.Trimesh]]:
    """Each link's collision meshes, read as a user's loader would (package://, scale, origin), in metres."""
    urdf = robots_dir() / f"{name}_description" / "urdf" / f"{name}.urdf"
    out: dict[str, list[trimesh.Trimesh]] = {}
    for link in ElementTree.parse(urdf).getroot().findall("link"):
        for col in link.findall("collision"):
            mesh_el = col.find("geometry/mesh")
            uri = mesh_el.get("filename")
            package, _, rel = uri.removeprefix("package://").partition("/")
            mesh = trimesh.load(robots_dir() / package / rel, force="mesh")
            scale = [float(v) for v in mesh_el.get("scale", "1 1 1").split()]
            mesh.apply_scale(scale)
            mesh.apply_transform(_origin(col))
            out.setdefault(str(link.get("name")), []).append(mesh)
    return out


def _primitive_samples(name: str, count: int = 400) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Per link: points (k, 3) on its primitives' surfaces in the link frame (cylinders as capsules), the
    primitives' exact bounds (2, 3) and their largest radius (m)."""
    rng = np.random.default_rng(0)
    out = {}
    for link in ElementTree.parse(robots_dir() / f"{name}.urdf").getroot().findall("link"):
        points, bounds, radius = [], [], 0.0
        for col in link.findall("collision"):
            g = col.find("geometry")
            T = _origin(col)
            u = rng.normal(size=(count, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            if (c := g.find("cylinder")) is not None:
                r, length = float(c.get("radius")), float(c.get("length"))
                t = rng.uniform(-0.5 * length, 0.5 * length, count)
                side = np.c_[r * u[:, :2] / np.linalg.norm(u[:, :2], axis=1, keepdims=True), t]
                cap = r * u + np.c_[np.zeros((count, 2)), np.sign(u[:, 2]) * 0.5 * length]
                p = np.where(rng.uniform(size=(count, 1)) < 0.5, side, cap)
                reach = np.abs(T[:3, 2]) * 0.5 * length + r
            elif (s := g.find("sphere")) is not None:
                r = float(s.get("radius"))
                p, reach = r * u, np.full(3, r)
            else:
                size = np.array([float(v) for v in g.find("box").get("size").split()])
                p = rng.uniform(-0.5, 0.5, (count, 3)) * size
                k = rng.integers(0, 3, count)
                p[np.arange(count), k] = np.sign(u[np.arange(count), k]) * 0.5 * size[k]
                r, reach = 0.5 * float(size.min()), np.abs(T[:3, :3]) @ (0.5 * size)
            points.append(p @ T[:3, :3].T + T[:3, 3])
            bounds.append(np.stack([T[:3, 3] - reach, T[:3, 3] + reach]))
            radius = max(radius, r)
        if points:
            b = np.stack(bounds)
            out[str(link.get("name"))] = (
                np.concatenate(points),
                np.stack([b[:, 0].min(0), b[:, 1].max(0)]),
                radius,
            )
    return out


@pytest.mark.parametrize("name", ROBOTS)
def test_every_mesh_is_closed_and_the_link_meshes_contain_the_primitives(name) -> None:
    meshes = _vendor_meshes(name)
    samples = _primitive_samples(name)
    assert sorted(meshes) == sorted(samples)
    primitives = {
        str(link.get("name")): len(link.findall("collision"))
        for link in ElementTree.parse(robots_dir() / f"{name}.urdf").getroot().findall("link")
    }
    for link, (points, exact, radius) in samples.items():
        # one body per primitive; a single capsule cut in two is two
        bodies = sum(len(mesh.split(only_watertight=False)) for mesh in meshes[link])
        assert bodies == max(primitives[link], len(meshes[link])), link
        inside = np.zeros(len(points), dtype=bool)
        for mesh in meshes[link]:
            assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, link
            for body in mesh.split(only_watertight=False):
                # each body is a faceted capsule, sphere or box: convex, so inside is behind every face
                assert body.is_watertight and body.is_convex and body.volume > 0, link
                behind = np.einsum(
                    "fj,pfj->pf", body.face_normals, points[:, None] - body.triangles[None, :, 0]
                )
                inside |= np.all(behind <= 0.0, axis=1)
        assert inside.all(), f"{link}: {np.count_nonzero(~inside)} primitive points outside its meshes"
        # tight, too: 32 facets around (robots/README.md) reach at most 1 % of the radius beyond the primitives
        lo = np.min([m.bounds[0] for m in meshes[link]], axis=0)
        hi = np.max([m.bounds[1] for m in meshes[link]], axis=0)
        slack = 0.01 * radius + 1e-5
        assert np.all(lo <= exact[0]) and np.all(hi >= exact[1]), link
        assert np.all(lo >= exact[0] - slack) and np.all(hi <= exact[1] + slack), link


@pytest.mark.parametrize("name", ROBOTS)
def test_the_vendor_urdf_has_the_vendor_form_and_the_same_kinematics(name) -> None:
    import pytorch_kinematics as pk

    vendor = (robots_dir() / f"{name}_description" / "urdf" / f"{name}.urdf").read_bytes()
    assert vendor.startswith(b'<?xml version="1.0" encoding="utf-8"?>\n')
    root = ElementTree.fromstring(vendor)
    assert all(
        m.get("filename").startswith(f"package://{name}_description/meshes/collision/")
        for m in root.iter("mesh")
    )
    assert [m.get("scale") for m in root.iter("mesh") if m.get("scale")] == ["0.001 0.001 0.001"] * 2
    counts = [len(link.findall("collision")) for link in root.findall("link")]
    assert max(counts) == 2 and counts.count(2) == 1
    for joint in root.findall("joint"):
        if joint.get("type") != "fixed":
            limit = joint.find("limit")
            assert float(limit.get("velocity")) > 0 and limit.get("effort") is not None
    primitive = (robots_dir() / f"{name}.urdf").read_bytes()
    chains = [
        pk.build_serial_chain_from_urdf(data, "tool0").to(dtype=torch.float64) for data in (vendor, primitive)
    ]
    lows, highs = zip(*(c.get_joint_limits() for c in chains), strict=True)
    np.testing.assert_allclose(lows[0], lows[1], atol=ROUNDED)
    np.testing.assert_allclose(highs[0], highs[1], atol=ROUNDED)
    q = torch.tensor(np.random.default_rng(1).uniform(-np.pi, np.pi, (64, len(lows[0]))))
    T_vendor, T_primitive = (c.forward_kinematics(q).get_matrix().numpy() for c in chains)
    np.testing.assert_allclose(T_vendor, T_primitive, atol=10 * ROUNDED)


@pytest.mark.parametrize("name", sorted(BUILTIN_ROBOTS))
def test_the_shipped_parse_equals_a_fresh_parse(name) -> None:
    """`read_arm` of a built-in URDF (its shipped parse) equals parsing it now, pytorch-kinematics
    cross-checking, field by field and exactly: the shipped entry is the same float64 parse."""
    path = builtin_robot(name)
    assert path is not None
    fresh = read_arm(path, use_shipped=False)
    shipped = read_arm(path)
    for f in dataclasses.fields(fresh):
        a, b = getattr(fresh, f.name), getattr(shipped, f.name)
        if isinstance(a, Chain):
            for g in ("T_prev_joint", "axes", "T_last_flange"):
                np.testing.assert_array_equal(
                    np.asarray(getattr(a, g)),
                    np.asarray(getattr(b, g)),
                    err_msg=f"{name}: chain.{g}: run scripts/make_robots.py",
                )
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f"{name}: {f.name}: run scripts/make_robots.py")
        else:
            assert a == b, f"{name}: {f.name} differs ({a!r} against {b!r}): run scripts/make_robots.py"


def test_the_shipped_parses_are_current_so_built_in_robots_load_without_torch(tmp_path) -> None:
    """Every built-in URDF, and the demo task's model with an empty cache folder, read in a process of
    its own: torch is never imported (a stale shipped parse would be parsed again, importing it)."""
    code = (
        "import sys, json; import regrasp_jax as rj; from regrasp_jax.model import load_model; "
        "from regrasp_jax.kinematics.urdf import read_arm; from regrasp_jax.resources import BUILTIN_ROBOTS, "
        "builtin_robot; arms = [read_arm(builtin_robot(n)) for n in sorted(BUILTIN_ROBOTS)]; "
        "m = load_model(rj.load_task(rj.example_task('l_bracket_fig1')), cache_dir=sys.argv[1]); "
        "print(json.dumps({'torch': 'torch' in sys.modules, 'capsules': len(m.robot.capsule_radii)}))"
    )
    env = {**os.environ, "REGRASP_CACHE_DIR": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env, check=True
    )
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert not found["torch"], "a shipped parse is stale: run scripts/make_robots.py"
    assert found["capsules"] > 0, out.stdout + out.stderr
