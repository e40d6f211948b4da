"""Grasp classes against analytic cases: cube, tetrahedron, octahedron, wedge, U-channel, a shaft."""

from __future__ import annotations

import dataclasses
from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from shapely.geometry import Polygon

from regrasp_jax.geometry import grasps as grasps_mod
from regrasp_jax.geometry.grasps import KINDS, T_object_flange, T_object_hand, grasp_classes
from regrasp_jax.geometry.mesh import load_object, object_from_mesh
from regrasp_jax.geometry.parts import _extrude_xz
from regrasp_jax.gripper import load_gripper

EXACT = 1e-9  # m: values computed from mesh coordinates that are exact in binary up to round-off
GRIPPER = load_gripper("builtin:parallel_jaw")


def _classes(mesh: trimesh.Trimesh):
    return grasp_classes(object_from_mesh(mesh), GRIPPER)


def _axis(n: np.ndarray) -> tuple[float, ...]:
    """The line through ±n, as a hashable key (sign fixed by the first non-zero component)."""
    n = np.round(n, 9)
    sign = np.sign(n[np.flatnonzero(n)[0]])
    return tuple(sign * n + 0.0)


def _tetrahedron(a: float = 0.03) -> trimesh.Trimesh:
    v = a * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    return trimesh.convex.convex_hull(v)


def test_cube_has_six_face_face_classes_of_its_edge_length() -> None:
    gc = grasp_classes(load_object("builtin:cube"), GRIPPER)
    assert gc.kinds == ("face-face",) * 6
    np.testing.assert_allclose(gc.widths, 0.04, atol=EXACT)
    # the three pairs of opposite faces, each with both hand flips
    axes = Counter(_axis(n) for n in gc.normals)
    assert sorted(axes.values()) == [2, 2, 2]
    # symmetric part: grasp points at the centre of mass, no eccentricity
    np.testing.assert_allclose(gc.grasp_points, 0.0, atol=EXACT)
    np.testing.assert_allclose(gc.eccentricity, 0.0, atol=EXACT)
    assert gc.diagnosis == ""


def test_class_frames_follow_the_design_convention() -> None:
    gc = grasp_classes(load_object("builtin:l_bracket"), GRIPPER)
    x, y = np.eye(3)[0], np.eye(3)[1]
    for T in gc.T_object_grasp:
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=EXACT)
        assert np.linalg.det(R) == pytest.approx(1.0)
        u, w = R[:, 0], R[:, 2]
        ref = x if abs(x @ w) <= 0.9 else y
        expected_u = ref - (ref @ w) * w
        np.testing.assert_allclose(u, expected_u / np.linalg.norm(expected_u), atol=EXACT)


def test_both_flips_are_classes_turned_by_pi_about_u() -> None:
    gc = grasp_classes(load_object("builtin:wedge"), GRIPPER)
    by_features = {f: k for k, f in enumerate(gc.features)}
    pairs = 0
    for k, (plus, minus) in enumerate(gc.features):
        m = by_features.get((minus, plus))
        if m is None:
            continue
        pairs += 1
        Rk, Rm = gc.T_object_grasp[k, :3, :3], gc.T_object_grasp[m, :3, :3]
        np.testing.assert_allclose(Rm, Rk @ np.diag([1.0, -1.0, -1.0]), atol=EXACT)
        assert gc.widths[k] == pytest.approx(gc.widths[m], abs=EXACT)
    assert pairs == gc.n_grasp, "every class has its flip"


def test_regular_tetrahedron_has_face_vertex_classes_only() -> None:
    a = 0.03
    gc = _classes(_tetrahedron(a))
    assert set(gc.kinds) == {"face-vertex"}
    assert gc.n_grasp == 8  # 4 faces x 2 flips
    edge = 2 * np.sqrt(2) * a
    np.testing.assert_allclose(gc.widths, edge * np.sqrt(2.0 / 3.0), atol=EXACT)


def test_octahedron_has_four_parallel_face_pairs() -> None:
    a = 0.03
    v = a * np.concatenate([np.eye(3), -np.eye(3)])
    gc = _classes(trimesh.convex.convex_hull(v))
    assert set(gc.kinds) == {"face-face"}
    assert gc.n_grasp == 8
    assert len({_axis(n) for n in gc.normals}) == 4
    np.testing.assert_allclose(gc.widths, 2 * a / np.sqrt(3.0), atol=EXACT)


def test_wedge_has_face_edge_classes_with_analytic_widths() -> None:
    gc = grasp_classes(load_object("builtin:wedge"), GRIPPER)
    kinds = Counter(gc.kinds)
    assert kinds["face-edge"] >= 2
    fe = [k for k in range(gc.n_grasp) if gc.kinds[k] == "face-edge"]
    widths = sorted(round(float(gc.widths[k]), 9) for k in fe)
    # base to the ridge 30 mm above it; each sloped face to the opposite base corner edge
    ridge = 0.03
    steep = 50 * 30 / np.hypot(30, 15) * 1e-3  # distance of (50, 0) from the line through (0,0), (15,30)
    gentle = 50 * 30 / np.hypot(30, 35) * 1e-3  # distance of (0, 0) from the line through (50,0), (15,30)
    assert widths == pytest.approx(sorted([ridge, ridge, steep, steep, gentle, gentle]), abs=EXACT)


def _inner_slot_faces(geometry, half_gap: float, floor: float) -> set[int]:
    inner = set()
    for k, f in enumerate(geometry.facets):
        centre = f.to_3d(np.array(f.polygon.representative_point().coords))[0]
        in_slot_x = abs(centre[0]) <= half_gap + 1e-9
        if (abs(abs(centre[0]) - half_gap) < 1e-9 and abs(f.normal[0]) > 0.99) or (
            in_slot_x and abs(centre[2] - floor) < 1e-9 and f.normal[2] > 0.99
        ):
            inner.add(k)
    return inner


def test_u_channel_no_finger_inside_the_slot() -> None:
    geometry = load_object("builtin:u_channel")
    inner = _inner_slot_faces(geometry, half_gap=0.006, floor=0.012)
    assert len(inner) == 3  # two slot walls and the slot floor
    gc = grasp_classes(geometry, GRIPPER)
    assert gc.n_grasp > 0
    for plus, minus in gc.features:
        assert plus[1] not in inner and minus[1] not in inner, (plus, minus)
    assert gc.rejected["fingers-blocked"] > 0, "the slot pinches are candidates, rejected for the fingers"


def test_wide_channel_allows_a_finger_inside() -> None:
    # The same shape with a 44 mm channel: a 13 mm finger fits, so pinching one wall is a real grasp.
    mesh = _extrude_xz([(-30, 0), (30, 0), (30, 40), (22, 40), (22, 10), (-22, 10), (-22, 40), (-30, 40)], 50)
    geometry = object_from_mesh(mesh)
    inner = _inner_slot_faces(geometry, half_gap=0.022, floor=0.010)
    gc = grasp_classes(geometry, GRIPPER)
    wall_pinches = [k for k, (p, m) in enumerate(gc.features) if p[1] in inner or m[1] in inner]
    assert wall_pinches
    assert {round(float(gc.widths[k]), 9) for k in wall_pinches} >= {0.008}


def test_object_wider_than_the_gripper_is_a_diagnosis() -> None:
    gc = _classes(trimesh.creation.box(extents=(0.3, 0.25, 0.21)))
    assert gc.n_grasp == 0
    assert gc.diagnosis == "no grasp class: smallest width 0.21 m > max opening 0.08 m"


def test_classes_whose_pad_can_never_cover_the_minimum_area_are_dropped() -> None:
    # 1.5 mm square bar: a 55 mm pad covers at most 1.5 x 55 = 82 mm² < 100 mm² of the long faces
    gc = _classes(trimesh.creation.box(extents=(0.0015, 0.0015, 0.06)))
    assert gc.n_grasp == 0
    assert gc.rejected["pad-area"] > 0
    assert "pad-area" in gc.diagnosis


def test_tessellated_shaft_gives_tens_of_classes_not_thousands() -> None:
    r = 0.015
    mesh = trimesh.creation.cylinder(radius=r, height=0.1, sections=750)
    assert len(mesh.faces) == 3000
    gc = _classes(mesh)
    assert 10 <= gc.n_grasp <= 60
    assert set(gc.kinds) == {"face-face"}
    # across the diameter: the pads touch within the contact tolerance of the tangent planes
    np.testing.assert_allclose(gc.widths, 2 * r, atol=1e-4)
    assert np.all(gc.max_contact_area >= GRIPPER.min_contact_area)


def test_contact_area_is_the_pad_clipped_to_the_face() -> None:
    gc = grasp_classes(load_object("builtin:cube"), GRIPPER)
    # pad: i in [-45, 10] mm, j in [-10.5, 10.5] mm about the centre of a 40 mm face
    areas = gc.contact_area(0, np.array([0.0, np.pi / 2, np.pi]))
    np.testing.assert_allclose(areas, 30e-3 * 21e-3, rtol=1e-9)


def test_class_order_is_deterministic_and_by_kind() -> None:
    a = grasp_classes(load_object("builtin:wedge"), GRIPPER)
    b = grasp_classes(load_object("builtin:wedge"), GRIPPER)
    assert a.features == b.features
    np.testing.assert_array_equal(a.T_object_grasp, b.T_object_grasp)
    assert [KINDS.index(k) for k in a.kinds] == sorted(KINDS.index(k) for k in a.kinds)


def test_T_object_flange_places_the_hand_as_designed() -> None:
    gc = grasp_classes(load_object("builtin:l_bracket"), GRIPPER)
    f = jax.jit(jax.vmap(lambda i, t: T_object_flange(gc, i, t)))
    idx = jnp.arange(gc.n_grasp)
    theta = jnp.linspace(0.1, 6.0, gc.n_grasp)
    T_of = np.asarray(f(idx, theta))
    T_oh = T_of @ GRIPPER.T_flange_hand
    for k in range(gc.n_grasp):
        u, v, w, C = gc.T_object_grasp[k, :3].T
        i_axis = np.cos(theta[k]) * u + np.sin(theta[k]) * v
        np.testing.assert_allclose(T_oh[k, :3, 0], i_axis, atol=EXACT)
        np.testing.assert_allclose(T_oh[k, :3, 2], w, atol=EXACT)
        np.testing.assert_allclose(T_oh[k, :3, 3], C, atol=EXACT)
        np.testing.assert_allclose(
            np.asarray(T_object_hand(gc.T_object_grasp[k], theta[k])), T_oh[k], atol=EXACT
        )


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rotvec=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    shift=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
)
def test_classes_are_invariant_to_the_mesh_frame(rotvec, shift) -> None:
    base = load_object("builtin:l_bracket")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = shift
    moved = object_from_mesh(base.mesh.copy().apply_transform(T))
    a, b = grasp_classes(base, GRIPPER), grasp_classes(moved, GRIPPER)
    assert Counter(a.kinds) == Counter(b.kinds)
    np.testing.assert_allclose(np.sort(a.widths), np.sort(b.widths), atol=1e-7)  # m: round-off of the move
    np.testing.assert_allclose(np.sort(np.abs(a.eccentricity)), np.sort(np.abs(b.eccentricity)), atol=1e-7)


def _l_prism() -> trimesh.Trimesh:
    """A 20 × 20 × 40 mm block with a 10 × 15 mm arm on one side, as tall (box-union prism of test_fuzz)."""
    outline = np.array([(0, 0), (20, 0), (20, 20), (10, 20), (10, 35), (0, 35)], dtype=float) * 1e-3
    return trimesh.creation.extrude_polygon(Polygon(outline), 0.04)


def test_a_narrow_theta_window_class_survives_a_turn_of_the_mesh_frame() -> None:
    # Issue #8, reduced from test_fuzz: pinching the 10 mm arm across x, the finger on the +x side must
    # stay clear of the block beside the arm, so only a grasp point near the arm's far end with the
    # fingers along the arm works, a few degrees of ϑ wide. The grasp points tried and the surveyed ϑ
    # were laid out from u (the object's x axis projected): turned 45° about x, the mesh lost the class
    # (8 → 6 classes). Both now come from the contact region's own frame, so they move with the part.
    mesh = _l_prism()
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("x", 45, degrees=True).as_matrix()
    T[:3, 3] = [0.1, -0.2, 0.3]
    a = _classes(mesh)
    b = _classes(mesh.copy().apply_transform(T))
    assert a.n_grasp == b.n_grasp == 8
    assert sorted(np.round(b.widths, 9)) == pytest.approx([0.01, 0.01, 0.02, 0.02, 0.035, 0.035, 0.04, 0.04])
    # the same grasps, moved rigidly: closing axes, grasp points, ϑ coverage and pad area
    R, t = T[:3, :3], T[:3, 3]
    for k in range(a.n_grasp):
        w, C = R @ a.normals[k], R @ a.grasp_points[k] + t
        m = int(np.argmin(np.linalg.norm(b.normals - w, axis=1) + np.linalg.norm(b.grasp_points - C, axis=1)))
        np.testing.assert_allclose(b.normals[m], w, atol=1e-9)
        np.testing.assert_allclose(b.grasp_points[m], C, atol=1e-9)  # m: round-off of the move
        assert b.theta_coverage[m] == a.theta_coverage[k]
        assert b.max_contact_area[m] == pytest.approx(a.max_contact_area[k], rel=1e-9)


def test_a_pad_overlap_of_exactly_the_minimum_area_counts_in_every_frame() -> None:
    # Issue #8, found by test_fuzz: the faces x = 15 mm (y 10–35) and x = 55 mm (y 30–45) of this 20 mm
    # tall prism overlap in exactly 5 × 20 mm = 1 cm², the parallel jaw's minimum pad area. Turned 30°
    # about y (the example hypothesis found), the overlap's area came out 1e-20 m² short and both 40 mm classes were lost (10 → 8).
    outline = (
        np.array([(30, 10), (30, 30), (55, 30), (55, 45), (30, 45), (30, 35), (15, 35), (15, 10)]) * 1e-3
    )
    mesh = trimesh.creation.extrude_polygon(Polygon(outline), 0.02)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(
        [-0.0007156637338749215, 0.2567062118845396, 0.0, 0.9664892180491772]
    ).as_matrix()
    T[:3, 3] = [0.0, -0.24549155438121745, 0.0]
    a = _classes(mesh)
    b = _classes(mesh.copy().apply_transform(T))
    assert a.n_grasp == b.n_grasp == 10
    assert sorted(np.round(a.widths, 9)) == sorted(np.round(b.widths, 9))
    assert np.round(a.widths, 9).tolist().count(0.04) == 2


def _same_classes(a, b) -> None:
    assert (a.kinds, a.features, a.pad_rectangle, a.diagnosis, a.rejected) == (
        b.kinds,
        b.features,
        b.pad_rectangle,
        b.diagnosis,
        b.rejected,
    )
    assert a.min_contact_area == b.min_contact_area
    for name in (
        "T_object_grasp",
        "widths",
        "eccentricity",
        "max_contact_area",
        "theta_coverage",
        "T_hand_flange",
    ):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for ra, rb in zip(a.contact_regions + a.force_regions, b.contact_regions + b.force_regions, strict=True):
        assert ra.equals_exact(rb, tolerance=0.0)


@pytest.mark.parametrize("part", ["l_bracket", "t_part", "hex_prism", "u_channel", "wedge"])
def test_grasp_classes_read_back_from_their_arrays_bit_for_bit(part) -> None:
    from regrasp_jax.geometry.grasps import GraspClasses

    classes = grasp_classes(load_object(f"builtin:{part}"), load_gripper("builtin:parallel_jaw"))
    _same_classes(GraspClasses.from_arrays(classes.to_arrays()), classes)


def test_load_model_keeps_the_grasp_classes_and_recomputes_for_another_gripper(tmp_path, monkeypatch) -> None:
    import dataclasses

    import regrasp_jax.model as model_module
    from regrasp_jax.task import load_task
    from tests.conftest import L_BRACKET_TASK

    calls = []
    real = model_module.grasp_classes
    monkeypatch.setattr(model_module, "grasp_classes", lambda *a, **k: calls.append(1) or real(*a, **k))
    task = load_task(L_BRACKET_TASK)
    first = model_module.load_model(task, with_robot=False, cache_dir=tmp_path)
    again = model_module.load_model(task, with_robot=False, cache_dir=tmp_path)
    assert len(calls) == 1 and len(list((tmp_path / "grasps").glob("*.npz"))) == 1
    _same_classes(again.grasps, first.grasps)
    wider = tmp_path / "wide.yaml"
    wider.write_text(
        yaml.safe_dump({**first.gripper.to_dict(), "max_opening": first.gripper.max_opening + 0.01})
    )
    model_module.load_model(
        dataclasses.replace(task, gripper_source=str(wider)), with_robot=False, cache_dir=tmp_path
    )
    assert len(calls) == 2


def _fingers_free_brute_force(T_object_grasp, T_hand_flange, gripper, width, samples, thetas):
    """The finger test read literally: every point, in the hand frame at every ϑ, inside no finger box."""
    free = np.ones(len(thetas), dtype=bool)
    for k, theta in enumerate(thetas):
        c, s = np.cos(theta), np.sin(theta)
        T_object_hand = T_object_grasp @ np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        points_hand = (samples - T_object_hand[:3, 3]) @ T_object_hand[:3, :3]
        for b in gripper.boxes_at_opening(width):
            if b.name in ("finger+", "finger-"):
                T_hand_box = T_hand_flange @ b.T_flange_box
                local = (points_hand - T_hand_box[:3, 3]) @ T_hand_box[:3, :3]
                free[k] &= not np.any(np.all(np.abs(local) < b.half_extents - grasps_mod.CONTACT_TOL, axis=1))
    return free


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(["aligned", "rotated"]),
    st.floats(0.0, 0.08),
)
def test_finger_clearance_skips_no_point_that_could_be_inside(seed, boxes, width):
    """The finger test (which leaves out points a bound keeps outside every finger box at every ϑ)
    equals the brute force over all points, for fingers along the hand axes and turned anyhow."""
    rng = np.random.default_rng(seed)
    gripper = load_gripper("builtin:parallel_jaw")
    if boxes == "rotated":
        turned = []
        for b in gripper.boxes:
            T = b.T_flange_box.copy()
            T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 0.6).as_matrix() @ T[:3, :3]
            turned.append(dataclasses.replace(b, T_flange_box=T))
        gripper = dataclasses.replace(gripper, boxes=tuple(turned))
    T_object_grasp = np.eye(4)
    T_object_grasp[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    T_object_grasp[:3, 3] = rng.normal(size=3) * 0.02
    # 60 points around the grasp (about 3 in 4 examples then block some ϑ and leave others free) and
    # 200 far beyond the fingers' reach, which the bound leaves out
    near = rng.uniform(-0.06, 0.06, size=(60, 3))
    far = rng.normal(size=(200, 3)) * 0.3
    samples = T_object_grasp[:3, 3] + np.concatenate([near, far])
    thetas = np.sort(rng.uniform(0, 2 * np.pi, 24))
    T_hand_flange = np.linalg.inv(gripper.T_flange_hand)
    got = grasps_mod._fingers_free(T_object_grasp, T_hand_flange, gripper, width, samples, thetas)
    expected = _fingers_free_brute_force(T_object_grasp, T_hand_flange, gripper, width, samples, thetas)
    np.testing.assert_array_equal(got, expected)
