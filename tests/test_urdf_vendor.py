"""Vendor URDFs as users bring them: XML declarations, package:// meshes, rounded numbers, mesh collision
geometry fitted by capsules that enclose it (a mesh of several closed shells body by body), and clear
errors when a mesh is missing."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.kinematics.collision import (
    MAX_BODIES,
    MAX_PIECES,
    capsule_volume,
    fit_body_capsules,
    fit_capsules,
    point_segment_distance,
)
from regrasp_jax.kinematics.robot import load_robot
from regrasp_jax.maps.driver import cell_margins_kernel
from regrasp_jax.maps.types import ARM_PART, ARM_TABLE, layout_of, map_model
from regrasp_jax.model import load_model
from regrasp_jax.resources import BUILTIN_ROBOTS, robots_dir, tasks_dir
from regrasp_jax.task import load_task
from regrasp_jax.tolerances import CLEARANCE, IK_POS_TOL, IK_ROT_TOL
from regrasp_jax.verify.scene import arm_from_bytes, table_box

MESH_ROBOTS = ("puma560_mesh", "irb120_mesh")  # OPW arms
# the UR5e's and the Panda's packages: links of several primitives, each a closed shell of the link's mesh
FAMILY_MESH_ROBOTS = {"ur5e_mesh": ("ur5e", "ur"), "panda_mesh": ("panda", "panda")}
PUMA_DH = dict(
    a=[0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0],
    d=[0.6718, 0.0, 0.15005, 0.4318, 0.0, 0.0563],
    alpha=[math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0],
    lower=np.radians([-160, -225, -45, -110, -100, -266]),
    upper=np.radians([160, 45, 225, 170, 100, 266]),
)
# A branch "equals" the configuration it came from to this (rad): the closed form polished on the chain
# reaches ~1e-12; 1e-6 leaves room for the conditioning of configurations near (not at) singularities.
SAME_Q = 1e-6
# m: how far the fitted capsules may reach beyond the shipped capsule-shaped link meshes (faceted within
# 1 % of a radius of at most 0.1 m; tests/test_robot_files.py)
FIT_SLACK = 0.002


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """One parse (and capsule fit) per URDF for the whole module."""
    return tmp_path_factory.mktemp("robots")


def dh_urdf(decimals: int, wrist_miss: float = 0.0, encoding: str = "utf-8", comment: str = "") -> str:
    """The PUMA 560 in the DH style of vendor files: every joint frame rotated by its α, numbers rounded
    to ``decimals`` (rpy 1.5708 for π/2 at 4), the wrist's axis 5 moved ``wrist_miss`` m off axis 4."""
    f = lambda x: repr(round(float(x), decimals))  # noqa: E731
    p = PUMA_DH
    out = [f'<?xml version="1.0" encoding="{encoding}"?>\n<!-- {comment} -->\n<robot name="dh_puma">\n']
    out.append('  <link name="base_link"/>\n')
    prev = "base_link"
    for i in range(6):
        a, d, al = (0.0, 0.0, 0.0) if i == 0 else (p["a"][i - 1], p["d"][i - 1], p["alpha"][i - 1])
        y = wrist_miss if i == 4 else 0.0
        out.append(
            f'  <link name="link_{i + 1}"/>\n  <joint name="joint_{i + 1}" type="revolute">\n'
            f'    <parent link="{prev}"/><child link="link_{i + 1}"/>\n'
            f'    <origin xyz="{f(a)} {f(y)} {f(d)}" rpy="{f(al)} 0 0"/>\n    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{f(p["lower"][i])}" upper="{f(p["upper"][i])}" effort="10" velocity="2"/>\n'
            "  </joint>\n"
        )
        prev = f"link_{i + 1}"
    out.append(
        f'  <link name="tool0"/>\n  <joint name="flange" type="fixed"><parent link="{prev}"/>'
        f'<child link="tool0"/><origin xyz="{f(p["a"][5])} 0 {f(p["d"][5])}" rpy="0 0 0"/></joint>\n</robot>\n'
    )
    return "".join(out)


def round_trip(robot, n: int, seed: int) -> tuple[float, float, float]:
    """FK(IK(FK(q))) over n random q inside the limits: worst FK error of a valid branch (m / rotation
    entries), fraction of q that some valid branch equals within SAME_Q, mean valid branches."""
    rng = np.random.default_rng(seed)
    span = robot.upper - robot.lower
    q = rng.uniform(robot.lower + 0.02 * span, robot.upper - 0.02 * span, (n, 6))
    T = np.asarray(robot.fk(q))
    qs, valid = (np.asarray(x) for x in robot.ik(T))
    err = np.abs(np.asarray(robot.fk(qs)) - T[:, None]).max(axis=(-1, -2))
    dq = np.abs((qs - q[:, None] + math.pi) % (2 * math.pi) - math.pi).max(axis=-1)
    found = np.where(valid, dq, np.inf).min(axis=1) < SAME_Q
    return float(np.where(valid, err, 0.0).max()), float(found.mean()), float(valid.sum(axis=1).mean())


@pytest.mark.parametrize("name", MESH_ROBOTS)
def test_vendor_style_builtin_loads_with_analytic_ik_and_mesh_capsules(name, cache) -> None:
    path = robots_dir() / BUILTIN_ROBOTS[name]
    assert path.read_bytes().startswith(b'<?xml version="1.0" encoding="utf-8"?>')
    assert b"package://" in path.read_bytes()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback, no skipped link
        robot = load_robot(f"builtin:{name}", cache_dir=cache)
    assert robot.is_opw
    links = {
        el.get("name") for el in ET.parse(path).getroot().iter("link") if el.find("collision") is not None
    }
    model = {lc.link: lc for lc in robot.collision_model()}
    assert set(model) == links & set(robot.capsule_links)
    assert all(c.source.startswith("mesh ") for lc in model.values() for c in lc.capsules)
    for lc in model.values():  # capsules fitted to capsule-shaped meshes: a few per cent over their volume
        assert 1.0 <= lc.volume_ratio < 1.1, (lc.link, lc.volume_ratio)
    worst, complete, _ = round_trip(robot, 200, seed=0)
    assert worst <= max(IK_POS_TOL, IK_ROT_TOL)
    assert complete == 1.0


def test_rounded_dh_urdf_keeps_its_closed_form_polished_on_its_own_chain(tmp_path, cache) -> None:
    path = tmp_path / "dh_puma.urdf"
    path.write_text(dh_urdf(decimals=4, wrist_miss=3.3e-6), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = load_robot(path, cache_dir=cache)
    assert robot.is_opw and robot.ik_params.polish > 0
    assert 0.0 < robot.ik_params.model_error < 1e-4  # m / rotation entries: rounding, not design
    worst, complete, n_valid = round_trip(robot, 300, seed=1)
    assert worst <= max(IK_POS_TOL, IK_ROT_TOL)
    # measured 0.99: the configurations missed are within ~0.02 rad of the elbow or wrist singularity,
    # where the polish from the ideal arm's branch needs more steps than it takes
    assert complete >= 0.97, complete
    assert n_valid > 2


def test_exact_dh_urdf_is_the_ideal_arm(tmp_path, cache) -> None:
    path = tmp_path / "dh_exact.urdf"
    path.write_text(dh_urdf(decimals=17), encoding="utf-8")
    robot = load_robot(path, cache_dir=cache)
    assert robot.is_opw and robot.ik_params.polish == 0
    worst, complete, _ = round_trip(robot, 200, seed=2)
    assert worst <= 1e-9 and complete == 1.0


def test_a_real_design_offset_falls_back_and_says_why_in_numbers(tmp_path) -> None:
    path = tmp_path / "offset_wrist.urdf"
    path.write_text(dh_urdf(decimals=4, wrist_miss=5e-4), encoding="utf-8")
    with pytest.warns(
        UserWarning, match=r"do not meet at one point \(off by 0\.00025 m, more than 1e-05 of the reach"
    ):
        robot = load_robot(path)
    assert not robot.is_opw


def test_other_encodings_are_read(tmp_path) -> None:
    path = tmp_path / "latin1.urdf"
    path.write_bytes(
        dh_urdf(4, encoding="iso-8859-1", comment="Gelenkwinkel in Grad: ±160°").encode("latin-1")
    )
    assert load_robot(path).is_opw


def link_mesh_vertices(urdf: Path, link: str) -> np.ndarray:
    """Every vertex of a link's collision meshes in the link frame, read here with ElementTree and trimesh."""
    out = []
    for el in ET.parse(urdf).getroot().iter("link"):
        if el.get("name") != link:
            continue
        for col in el.findall("collision"):
            mesh_el = col.find("geometry/mesh")
            assert mesh_el is not None
            uri = mesh_el.get("filename")
            name, rel = uri[len("package://") :].split("/", 1)
            pkg = next(p for p in urdf.parents if p.name == name)
            verts = trimesh.load(pkg / rel, force="mesh").vertices * np.array(
                [float(x) for x in (mesh_el.get("scale") or "1 1 1").split()]
            )
            o = col.find("origin")
            xyz = [float(x) for x in (o.get("xyz") if o is not None else "0 0 0").split()]
            rpy = [float(x) for x in (o.get("rpy") if o is not None else "0 0 0").split()]
            T = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
            T[:3, 3] = xyz
            out.append(verts @ T[:3, :3].T + T[:3, 3])
    return np.concatenate(out)


@pytest.mark.parametrize("name", sorted(FAMILY_MESH_ROBOTS))
def test_ur5e_and_panda_packages_load_from_their_path_with_their_family_and_a_capsule_per_shell(
    name, cache
) -> None:
    """The package's URDF loaded from its path, as a user would: its family is the primitive file's, and
    each link has as many capsules as the primitive file has cylinders (one per closed shell; two for
    the capsule cut in two), within 1.1 of their volume."""
    primitive_name, family = FAMILY_MESH_ROBOTS[name]
    urdf = robots_dir() / BUILTIN_ROBOTS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback, no skipped link
        robot = load_robot(urdf, cache_dir=cache)
    primitive = load_robot(f"builtin:{primitive_name}", cache_dir=cache)
    assert robot.ik_params.family == primitive.ik_params.family == family
    assert robot.ik_params.polish > 0  # rounded numbers: the closed form polished on the file's chain
    model = {lc.link: lc for lc in robot.collision_model()}
    assert sorted(model) == sorted(lc.link for lc in primitive.collision_model())
    elements = {el.get("name"): len(el.findall("collision")) for el in ET.parse(urdf).getroot().iter("link")}
    for lc in primitive.collision_model():
        assert len(model[lc.link].capsules) == max(len(lc.capsules), elements[lc.link]), lc.link
        assert all(c.source.startswith("mesh ") for c in model[lc.link].capsules)
        assert 1.0 <= model[lc.link].volume_ratio < 1.1, (lc.link, model[lc.link].volume_ratio)


def test_the_ur5e_package_moved_out_loads_through_its_package_path(tmp_path, cache) -> None:
    """Its URDF elsewhere, the package in a workspace given as a package path: the same capsules (the
    millimetre mesh of two shells included) as from the package itself."""
    urdf = robots_dir() / BUILTIN_ROBOTS["ur5e_mesh"]
    ws = tmp_path / "ws" / "src"
    shutil.copytree(urdf.parent.parent, ws / "ur5e_description")
    elsewhere = tmp_path / "cell" / "robot.urdf"
    elsewhere.parent.mkdir(parents=True)
    shutil.copy(urdf, elsewhere)
    with pytest.raises(RegraspInputError, match=r"link 'base_link': collision mesh .* not found \(looked in"):
        load_robot(elsewhere)
    moved = load_robot(elsewhere, package_paths=[ws])
    robot = load_robot("builtin:ur5e_mesh", cache_dir=cache)
    np.testing.assert_array_equal(moved.capsule_radii, robot.capsule_radii)
    np.testing.assert_array_equal(moved.capsule_a_local, robot.capsule_a_local)
    np.testing.assert_array_equal(moved.capsule_b_local, robot.capsule_b_local)


def _capsule_mesh(radius: float, length: float, T: np.ndarray) -> trimesh.Trimesh:
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=[16, 16])
    mesh.apply_transform(T)
    return mesh


def test_a_mesh_of_several_shells_is_bounded_body_by_body() -> None:
    """An L of two overlapping capsule shells (a UR-like upper arm: housing along z, tube along x): body by
    body, two capsules within 1.1 of the shells' volume enclose each shell, where the hull of both needs
    over 2.5 times that; two halves of one capsule, end to end, are fitted as one capsule (as tight within
    PIECE_GAIN, and fewer); more bodies than MAX_BODIES are fitted as one hull."""
    housing = _capsule_mesh(0.06, 0.14, trimesh.transformations.translation_matrix([0, 0, 0.07]))
    T_tube = trimesh.transformations.euler_matrix(0, np.pi / 2, 0)
    T_tube[:3, 3] = [-0.2, 0, 0.14]
    tube = _capsule_mesh(0.05, 0.4, T_tube)
    bodies = [np.asarray(housing.vertices), np.asarray(tube.vertices)]
    caps = fit_body_capsules(bodies)
    volume = sum(capsule_volume(float(np.linalg.norm(b - a)), r) for a, b, r in caps)
    shells = housing.volume + tube.volume
    assert len(caps) == 2 and shells <= volume < 1.1 * shells
    for body in bodies:  # each shell inside one capsule (of its own)
        gap = np.min([point_segment_distance(body, a, b) - r for a, b, r in caps], axis=0)
        assert gap.max() <= 0.0
    whole = fit_capsules(np.concatenate(bodies))
    whole_volume = sum(capsule_volume(float(np.linalg.norm(b - a)), r) for a, b, r in whole)
    assert whole_volume > 2.5 * volume
    # two halves of one capsule, end to end: one capsule is as tight (within PIECE_GAIN) and fewer
    lower = _capsule_mesh(0.05, 0.2, trimesh.transformations.translation_matrix([0, 0, -0.1]))
    upper = _capsule_mesh(0.05, 0.2, trimesh.transformations.translation_matrix([0, 0, 0.1]))
    halves = fit_body_capsules([np.asarray(lower.vertices), np.asarray(upper.vertices)])
    assert len(halves) == 1
    # more bodies than MAX_BODIES: the hull of all, however loose
    many = [
        np.asarray(
            _capsule_mesh(0.01, 0.02, trimesh.transformations.translation_matrix([0.1 * k, 0, 0])).vertices
        )
        for k in range(MAX_BODIES + 1)
    ]
    assert len(fit_body_capsules(many)) <= MAX_PIECES


@pytest.mark.parametrize("name", [*MESH_ROBOTS, *sorted(FAMILY_MESH_ROBOTS)])
def test_fitted_capsules_enclose_every_mesh_vertex_of_every_link(name, cache) -> None:
    robot = load_robot(f"builtin:{name}", cache_dir=cache)
    urdf = robots_dir() / BUILTIN_ROBOTS[name]
    for lc in robot.collision_model():
        verts = link_mesh_vertices(urdf, lc.link)
        gap = np.min([point_segment_distance(verts, c.a, c.b) - c.radius for c in lc.capsules], axis=0)
        assert gap.max() <= 0.0, (lc.link, gap.max())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(4, 60), stretch=st.floats(0.2, 5.0))
def test_fit_encloses_random_convex_bodies(seed, n, stretch) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * np.array([stretch, 1.0, 0.3]) * 0.05
    caps = fit_capsules(pts)
    assert 1 <= len(caps)
    gap = np.min([point_segment_distance(pts, a, b) - r for a, b, r in caps], axis=0)
    assert gap.max() <= 0.0
    hull = trimesh.convex.convex_hull(pts)  # the hull's surface too, not only the given points
    surface = hull.sample(200, seed=seed) if hull.area > 0 else pts
    gap = np.min([point_segment_distance(surface, a, b) - r for a, b, r in caps], axis=0)
    assert gap.max() <= 1e-12  # m: round-off of the sampled points


def moved_package(tmp_path: Path) -> tuple[Path, Path]:
    """The PUMA's description package under ws/src and its URDF copied elsewhere: (urdf, package path)."""
    src = robots_dir() / "puma560_description"
    ws = tmp_path / "ws" / "src"
    shutil.copytree(src, ws / "puma560_description")
    elsewhere = tmp_path / "cell" / "robot.urdf"
    elsewhere.parent.mkdir(parents=True)
    shutil.copy(src / "urdf" / "puma560.urdf", elsewhere)
    return elsewhere, ws


def test_package_uris_resolve_through_package_paths(tmp_path) -> None:
    urdf, ws = moved_package(tmp_path)
    with pytest.raises(RegraspInputError, match=r"link 'base_link': collision mesh .* not found \(looked in"):
        load_robot(urdf)
    robot = load_robot(urdf, package_paths=[ws])
    assert robot.n_capsule > 0


def test_file_uris_and_relative_paths_load_the_same_capsules(tmp_path, cache) -> None:
    base = load_robot("builtin:puma560_mesh", cache_dir=cache)
    pkg = robots_dir() / "puma560_description"
    text = (pkg / "urdf" / "puma560.urdf").read_text(encoding="utf-8")
    (tmp_path / "file_uri.urdf").write_text(
        text.replace("package://puma560_description/", f"file://{pkg}/"), encoding="utf-8"
    )
    shutil.copytree(pkg / "meshes", tmp_path / "meshes")
    (tmp_path / "relative.urdf").write_text(
        text.replace("package://puma560_description/", ""), encoding="utf-8"
    )
    for name in ("file_uri.urdf", "relative.urdf"):
        robot = load_robot(tmp_path / name)
        assert np.allclose(robot.capsule_radii, base.capsule_radii, atol=0.0)
        assert np.allclose(robot.capsule_a_local, base.capsule_a_local, atol=0.0)


def test_unknown_collision_geometry_is_an_error_not_a_skip(tmp_path) -> None:
    text = (robots_dir() / "puma560.urdf").read_text()
    bad = text.replace(
        '<geometry><sphere radius="0.045"/></geometry>', '<geometry><cone radius="0.045"/></geometry>'
    )
    assert bad != text
    (tmp_path / "cone.urdf").write_text(bad)
    with pytest.raises(RegraspInputError, match=r"link 'link_5' has <cone> collision geometry"):
        load_robot(tmp_path / "cone.urdf")


def test_missing_mesh_is_one_clear_line_with_exit_2(tmp_path) -> None:
    urdf, _ws = moved_package(tmp_path)
    task = tmp_path / "task.yaml"
    text = (tasks_dir() / "l_bracket_fig1.yaml").read_text()
    task.write_text(text.replace("robot: builtin:puma560", f"robot: {urdf}"))
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "regrasp_jax.apps.cli",
            "map",
            str(task),
            "--resolution",
            "12,12",
            "--out",
            str(tmp_path / "m"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert run.returncode == 2, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if ln.strip() and not ln.startswith("note:")]
    assert len(lines) == 1, run.stderr
    assert "link 'base_link'" in lines[0] and str(urdf) in lines[0] and "looked in" in lines[0]
    assert "--package-path" in lines[0]


def test_map_with_mesh_geometry_rejects_every_cell_the_meshes_reject(cache) -> None:
    """Soundness of the fitted model against the URDF's own meshes (fcl, through the verifier's scene)."""
    task = load_task(tasks_dir() / "l_bracket_fig1_vendor_urdf.yaml").with_overrides(resolution=(36, 36))
    model = load_model(task, cache_dir=cache)
    mm = map_model(model)
    from regrasp_jax.maps.grid import compute_map

    fmap = compute_map(mm, layout_of(model), 36, 36, progress=False)
    robot = model.robot
    assert robot is not None
    urdf = Path(robot.source)
    arm = arm_from_bytes(urdf.read_bytes(), base_dir=urdf.parent)
    table = table_box(task.to_dict())
    T_root = np.asarray(task.T_world_root)
    part = trimesh.Trimesh(model.geometry.mesh.vertices, model.geometry.mesh.faces)
    from regrasp_jax.verify.scene import mesh_solid

    def mesh_clear(q: np.ndarray, T_world_object: np.ndarray) -> bool:
        solid = mesh_solid("part", part.vertices, part.faces)
        solid.place(T_world_object)
        d = arm.distances_to_boxes(q, T_root, [table]) + arm.distances(q, T_root, [solid])
        return min(x.distance for x in d) > CLEARANCE

    rng = np.random.default_rng(0)
    codes = fmap.rejected_by
    feasible = np.argwhere(codes == 0)
    arm_rejected = np.argwhere((codes == ARM_TABLE) | (codes == ARM_PART))
    assert len(feasible) > 100 and len(arm_rejected) > 20
    for i, j, a, b in feasible[rng.choice(len(feasible), 150, replace=False)]:
        T_wo = fmap.T_world_object[j, b]
        T_root_flange = np.linalg.inv(T_root) @ T_wo @ fmap.T_object_flange[i, a]
        qs, _valid = robot.ik(T_root_flange)
        q = np.asarray(qs)[fmap.branch[i, j, a, b]]
        assert mesh_clear(q, T_wo), (i, j, a, b)
    misses = 0
    by_code = {ARM_TABLE: 0, ARM_PART: 0}
    picks = arm_rejected[rng.choice(len(arm_rejected), min(100, len(arm_rejected)), replace=False)]
    for i, j, a, b in picks:
        T_wo = fmap.T_world_object[j, b]
        qs, valid = (
            np.asarray(x) for x in robot.ik(np.linalg.inv(T_root) @ T_wo @ fmap.T_object_flange[i, a])
        )
        miss = any(mesh_clear(qs[k], T_wo) for k in np.flatnonzero(valid))
        misses += miss
        by_code[int(codes[i, j, a, b])] += miss
    # conservative misses: cells the capsules (and the part's bounding box) reject that the meshes clear
    print(
        f"conservative misses: {misses} of {len(picks)} arm-rejected cells sampled "
        f"({by_code[ARM_TABLE]} arm-table, {by_code[ARM_PART]} arm-part)"
    )
    assert misses < len(picks) // 2


def test_a_tall_part_that_the_arm_would_hit_is_rejected_as_arm_part(tmp_path, cache) -> None:
    """A 40 x 40 x 300 mm post standing on the table: grasped low, the forearm or wrist comes down on it.
    The map rejects such cells as arm-part, and the meshes confirm most of them (the post is its own
    bounding box; the misses are counted)."""
    trimesh.creation.box((0.04, 0.04, 0.30)).export(tmp_path / "post.stl")
    (tmp_path / "task.yaml").write_text(
        "object: post.stl\nrobot: builtin:puma560_mesh\ntable: {point: [0.5, 0.0, 0.2], size: [0.6, 0.6]}\n"
        "resolution: {theta: 16, phi: 16}\nstart: {grasp: {class: 0, theta_deg: 0}}\n"
        "goal: {grasp: {class: 0, theta_deg: 0}}\n"
    )
    model = load_model(load_task(tmp_path / "task.yaml"), cache_dir=cache)
    mm = map_model(model)
    from regrasp_jax.maps.grid import compute_map
    from regrasp_jax.verify.scene import mesh_solid

    fmap = compute_map(mm, layout_of(model), 16, 16, progress=False)
    part_cells = np.argwhere(fmap.rejected_by == ARM_PART)
    assert len(part_cells) > 0
    robot = model.robot
    assert robot is not None
    urdf = Path(robot.source)
    arm = arm_from_bytes(urdf.read_bytes(), base_dir=urdf.parent)
    T_root = np.asarray(model.task.T_world_root)
    rng = np.random.default_rng(3)
    confirmed = 0
    picks = part_cells[rng.choice(len(part_cells), min(30, len(part_cells)), replace=False)]
    layout = layout_of(model)
    for i, j, a, b in picks:
        T_wo = fmap.T_world_object[j, b]
        solid = mesh_solid("post", model.geometry.mesh.vertices, model.geometry.mesh.faces)
        solid.place(T_wo)
        m = cell_margins_kernel(mm)(layout, int(i), int(j), float(fmap.theta[a]), float(fmap.phi[b]))
        kept = np.flatnonzero((np.asarray(m["ik"]) > 0) & (np.asarray(m["arm_table"]) > 0))
        assert kept.size  # arm-part comes after arm-table: some valid branch clears the table
        q = np.asarray(m["q"], dtype=np.float64)
        # each of those branches has a link mesh within the clearance (+ the fit's slack) of the post
        confirmed += all(
            min(d.distance for d in arm.distances(q[k], T_root, [solid])) <= CLEARANCE + FIT_SLACK
            for k in kept
        )
    # the rest are conservative misses: the map's separating-axis gap is a lower bound of the capsule's
    # distance to the box (tight along faces, up to √3 apart at its edges and corners); measured 19 of 30
    print(f"arm-part cells confirmed by the meshes: {confirmed} of {len(picks)}")
    assert confirmed >= 0.5 * len(picks)
