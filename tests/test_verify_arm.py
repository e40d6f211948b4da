"""The verifier measures the arm's own collision geometry: the URDF's meshes and primitives, with fcl.

* a verified plan (tests/data/plan_fig1_36.json: ``regrasp plan`` on the demo task at 36 × 36) passes on
  the vendor-style PUMA 560 (meshes through ``package://``, a millimetre mesh, a link of two meshes);
  with the shoulder turned down so that the forearm goes through the table it fails "arm-table",
  naming the forearm;
* a tall part standing on the table where the wrist is fails "arm-part", naming the wrist;
* a missing mesh is a `SceneError` naming the link and every path looked in; package directories,
  ``file://`` URIs and relative paths are found;
* the mesh distances are those of the primitives the meshes enclose; a box wholly inside a closed
  non-convex mesh is found (its surface alone does not show it), and one inside where two closed shells of
  one mesh overlap (a ray's parity there says outside): a mesh of a few closed shells is a solid per shell;
* a few thousand ``arm_clear_of`` calls take seconds (fcl objects are kept per arm).
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from regrasp_jax.geometry.mesh import mesh_stl_bytes
from regrasp_jax.resources import grippers_dir, parts_dir, robots_dir
from regrasp_jax.verify.plan_checks import PlanChecker, check_plan
from regrasp_jax.verify.scene import (
    Obstacle,
    SceneError,
    arm_from_bytes,
    box_solid,
    closed_bodies,
    hand_from_dict,
    load_arm,
    load_part,
    mesh_solid,
    part_from_bytes,
    pose,
    solid_distance,
    table_box,
)

DATA = Path(__file__).resolve().parent / "data"
VENDOR_PUMA = robots_dir() / "puma560_description" / "urdf" / "puma560.urdf"


@pytest.fixture(scope="module")
def plan() -> dict:
    """The stored demo plan, its files pointed at the package's copies and its arm at the vendor PUMA."""
    data = json.loads((DATA / "plan_fig1_36.json").read_text())
    data["task"]["object_file"] = str(parts_dir() / "l_bracket.stl")
    data["task"]["gripper_file"] = str(grippers_dir() / "parallel_jaw.yaml")
    data["task"]["robot_file"] = str(VENDOR_PUMA)
    return data


def _checker(plan: dict) -> PlanChecker:
    task = plan["task"]
    part, _ = load_part(task)
    return PlanChecker(
        part, hand_from_dict(plan["gripper"]), load_arm(task), np.asarray(task["robot_base"]), table_box(task)
    )


def _by_name(plan: dict) -> dict[str, tuple[bool, str]]:
    return {c.name: (c.ok, c.detail) for c in check_plan(plan)}


def test_the_plan_verifies_on_the_vendor_meshes_and_fails_with_the_forearm_through_the_table(plan) -> None:
    checks = _by_name(plan)
    assert all(ok for ok, _ in checks.values()), [n for n, (ok, _) in checks.items() if not ok]
    assert "placement 0 place: arm vs part" in checks and "placement 0 pick: arm vs part" in checks
    bad = copy.deepcopy(plan)
    bad["placements"][0]["q_place"][1] += 0.6  # the shoulder turned down: the forearm goes into the table
    ok, detail = _by_name(bad)["placement 0 place: arm vs table"]
    assert not ok
    assert "(arm-table)" in detail and "link_3" in detail and "into the table" in detail


def test_a_tall_part_where_the_wrist_is_fails_arm_part(plan) -> None:
    pc = _checker(plan)
    q = np.asarray(plan["placements"][0]["q_place"])
    assert pc.arm_clear_of_part(q, np.asarray(plan["placements"][0]["T_world_object"]))[0]
    wrist = pc.arm.link_poses(q, pc.T_world_root)["link_5"][:3, 3]
    H = np.asarray(plan["task"]["table"]["point"])
    tall = trimesh.creation.box(extents=[0.03, 0.03, 0.4])
    pc.part = part_from_bytes(mesh_stl_bytes(tall), "stl", 1.0)
    ok, detail = pc.arm_clear_of_part(q, pose([wrist[0], wrist[1], H[2] + 0.2]))
    assert not ok
    assert "(arm-part)" in detail and "link_5" in detail
    ok, detail = pc.arm_clear_of_part(q, pose([wrist[0], wrist[1] + 0.6, H[2] + 0.2]))
    assert ok, detail


def test_a_missing_mesh_names_the_link_and_the_paths(tmp_path) -> None:
    data = VENDOR_PUMA.read_bytes()
    (tmp_path / "urdf").mkdir()
    with pytest.raises(SceneError) as info:
        arm_from_bytes(data, tmp_path / "urdf")
    message = str(info.value)
    assert (
        "link 'base_link'" in message
        and "package://puma560_description/meshes/collision/base_link.stl" in message
    )
    assert (
        str(tmp_path / "urdf" / "puma560_description" / "meshes" / "collision" / "base_link.stl") in message
    )
    # found once the folder holding the package is given
    arm = arm_from_bytes(data, tmp_path / "urdf", (robots_dir(),))
    assert {s.link for s in arm.shapes} == {"base_link", "link_1", "link_2", "link_3", "link_5", "link_6"}
    assert [s.link for s in arm.shapes].count("link_3") == 2


def test_file_uris_relative_paths_and_scale(tmp_path) -> None:
    meshes = robots_dir() / "puma560_description" / "meshes" / "collision"
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "link_2.stl").write_bytes((meshes / "link_2.stl").read_bytes())
    text = VENDOR_PUMA.read_text()
    text = text.replace(
        "package://puma560_description/meshes/collision/link_2.stl", "m/link_2.stl"
    )  # relative, in mm with its scale
    text = text.replace("package://puma560_description", (robots_dir() / "puma560_description").as_uri())
    arm = arm_from_bytes(text.encode(), tmp_path)
    sources = {s.link: s.source for s in arm.shapes}
    assert sources["link_2"] == str(tmp_path / "m" / "link_2.stl")
    reference = arm_from_bytes(VENDOR_PUMA.read_bytes(), VENDOR_PUMA.parent)
    q = np.array([0.3, 0.5, -0.4, 0.2, 0.6, 0.1])
    table = [Obstacle(pose([0.55, 0.0, 0.3]), np.array([0.3, 0.3, 0.3]))]
    mine = {d.link: d.distance for d in arm.distances_to_boxes(q, np.eye(4), table)}
    theirs = {d.link: d.distance for d in reference.distances_to_boxes(q, np.eye(4), table)}
    assert mine == pytest.approx(theirs, abs=1e-9)


def test_mesh_distances_are_those_of_the_primitives_they_enclose() -> None:
    primitive = arm_from_bytes((robots_dir() / "puma560.urdf").read_bytes())
    meshes = arm_from_bytes(VENDOR_PUMA.read_bytes(), VENDOR_PUMA.parent)
    rng = np.random.default_rng(0)
    box = [Obstacle(pose([0.5, 0.1, 0.2]), np.array([0.15, 0.2, 0.2]))]
    for _ in range(30):
        q = rng.uniform(primitive.lower, primitive.upper)
        cylinders = {d.link: d.distance for d in primitive.distances_to_boxes(q, np.eye(4), box)}
        capsules = {d.link: d.distance for d in meshes.distances_to_boxes(q, np.eye(4), box)}
        assert sorted(cylinders) == sorted(capsules)
        for link, d in cylinders.items():
            # the meshes are capsules around the cylinders, at most 1 % of a radius (1 mm) beyond them
            assert capsules[link] <= d + 1e-6, link
            if link == "link_5":  # the wrist ball is a sphere in both
                assert capsules[link] == pytest.approx(d, abs=1e-3)


def test_a_box_inside_a_closed_non_convex_mesh_is_found() -> None:
    block = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    notch = trimesh.creation.box(
        extents=[0.1, 0.3, 0.1], transform=trimesh.transformations.translation_matrix([0.06, 0, 0.06])
    )
    l_shape = trimesh.boolean.difference([block, notch], engine="manifold")
    solid = mesh_solid("L", np.asarray(l_shape.vertices), np.asarray(l_shape.faces))
    assert solid.mesh is not None and solid.hull is not None  # not convex: a surface, with its hull
    solid.place(np.eye(4))
    inside = box_solid("small", np.array([0.01, 0.01, 0.01]))
    inside.place(pose([-0.05, 0.0, -0.05]))
    assert solid_distance(solid, inside) == (0.0, True)
    in_the_notch = box_solid("small", np.array([0.01, 0.01, 0.01]))
    in_the_notch.place(pose([0.07, 0.0, 0.07]))
    d, exact = solid_distance(solid, in_the_notch)
    # the notch's walls are at x = 0.01 and z = 0.01, the small box's faces at 0.06: 50 mm, inside the hull
    assert exact and d == pytest.approx(0.05, abs=1e-6)


def test_a_box_where_two_shells_of_a_mesh_overlap_is_inside() -> None:
    """Two overlapping cubes in one mesh (an assembly's shells, as the UR5e package's upper arm has): a box
    in their overlap is inside, which ray parity over the whole mesh (two crossings) would call outside;
    the UR5e package's upper arm is two solids, one per shell."""
    a = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    b = trimesh.creation.box(
        extents=[0.2, 0.2, 0.2], transform=trimesh.transformations.translation_matrix([0.1, 0.0, 0.0])
    )
    both = trimesh.util.concatenate([a, b])
    centre = np.array([[0.05, 0.0, 0.0]])
    assert not both.contains(centre)[0]  # what one mesh of both says
    bodies = closed_bodies(np.asarray(both.vertices), np.asarray(both.faces))
    assert len(bodies) == 2
    small = box_solid("small", np.array([0.01, 0.01, 0.01]))
    small.place(pose(centre[0]))
    distances = []
    for vertices, faces in bodies:
        solid = mesh_solid("shell", vertices, faces)
        solid.place(np.eye(4))
        distances.append(solid_distance(solid, small)[0])
    # each cube's nearest face is 0.05 m from the small box's centre along x: 0.06 m to push it out
    assert distances == pytest.approx([-0.06, -0.06], abs=1e-6)
    urdf = robots_dir() / "ur5e_description" / "urdf" / "ur5e.urdf"
    arm = arm_from_bytes(urdf.read_bytes(), urdf.parent)
    assert [s.link for s in arm.shapes].count("upper_arm_link") == 2


def test_arm_clear_of_is_fast(plan) -> None:
    pc = _checker(plan)
    q0 = np.asarray(plan["placements"][0]["q_place"])
    qs = q0 + np.random.default_rng(0).normal(scale=0.05, size=(1000, 6))
    start = time.perf_counter()
    for q in qs:
        pc.arm_clear_of(q, [pc.table])
    per_call = (time.perf_counter() - start) / len(qs)
    assert per_call < 0.01, f"{per_call * 1e3:.2f} ms per call"


# The verifier's own URDF reading against pytorch-kinematics (the parser of record). pytorch-kinematics
# keeps joint origins in float32 after parsing, so poses agree to float32 round-off over a 1 m arm.
PK_POSE_TOL = 1e-5  # m and rad; float32 round-off (1e-7 relative) times a few joints, with margin


@pytest.mark.parametrize(
    "urdf",
    [
        robots_dir() / "puma560.urdf",
        robots_dir() / "irb120.urdf",
        robots_dir() / "ur5e.urdf",
        VENDOR_PUMA,
        DATA / "robot_ur5_like.urdf",
        DATA / "urdf_prismatic.urdf",
        DATA / "urdf_seven_joints.urdf",
    ],
    ids=lambda p: p.stem if p != VENDOR_PUMA else "vendor_puma560",
)
def test_the_verifiers_chain_is_pytorch_kinematics_chain(urdf: Path) -> None:
    import pytorch_kinematics as pk
    import torch

    data = urdf.read_bytes()
    arm = arm_from_bytes(data, urdf.parent)
    chain = pk.build_serial_chain_from_urdf(data, arm.flange_link).to(dtype=torch.float64)
    assert list(arm.link_names) == list(chain.get_link_names())
    lower, upper = (np.asarray(v, dtype=np.float64) for v in chain.get_joint_limits())
    np.testing.assert_array_equal(arm.lower, lower)
    np.testing.assert_array_equal(arm.upper, upper)
    rng = np.random.default_rng(7)
    T_world_root = pose([0.1, -0.2, 0.3])
    for _ in range(20):
        q = rng.uniform(np.maximum(lower, -np.pi), np.minimum(upper, np.pi))
        ours = arm.link_poses(q, T_world_root)
        theirs = chain.forward_kinematics(torch.tensor(q)[None], end_only=False)
        for name, tf in theirs.items():
            np.testing.assert_allclose(
                ours[name], T_world_root @ tf.get_matrix()[0].numpy(), atol=PK_POSE_TOL
            )


def test_an_unreadable_urdf_is_a_scene_error_that_says_what_is_wrong() -> None:
    with pytest.raises(SceneError, match="not well-formed XML"):
        arm_from_bytes(b"<robot name='x'><link name='a'></robot>")
    with pytest.raises(SceneError, match="2 root links"):
        arm_from_bytes(b"<robot name='x'><link name='a'/><link name='b'/></robot>")
    with pytest.raises(SceneError, match="joint 'j': xyz='1 2' is not 3"):
        arm_from_bytes(
            b"<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
            b"<parent link='a'/><child link='b'/><origin xyz='1 2'/></joint></robot>"
        )
