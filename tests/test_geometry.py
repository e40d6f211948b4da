"""ObjectGeometry: loading, validation, mass properties, planar facets, samples, identity."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from shapely.geometry import Polygon

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.geometry.grasps import grasp_classes
from regrasp_jax.geometry.mesh import (
    MAX_HOLE_REL,
    MERGE_TOL_REL,
    UNIT_SCALES,
    load_object,
    mesh_stl_bytes,
    object_from_mesh,
    planar_facets,
)
from regrasp_jax.geometry.parts import builtin_part
from regrasp_jax.geometry.placements import placement_classes
from regrasp_jax.gripper import load_gripper

# Analytic mass properties are exact up to float64 round-off on mm-sized numbers.
MASS_TOL = 1e-12
# Rigid motions move vertices by round-off only; facet areas and offsets follow to this (m², m).
RIGID_TOL = 1e-9

# STL stores float32 coordinates: relative round-off about 6e-8, so volumes agree to this.
STL_TOL = 1e-6

# The same part through two intakes (an STL in mm, float32, and float64 metres): grasp widths, support
# distances and stability margins agree to this (m); STL round-off is about 6e-8 of 60 mm = 4e-9 m.
INTAKE_TOL = 1e-7
# Unit normals of the same facet from the two intakes agree to this (float32 coordinates of axis-aligned
# faces give exact normals; the kinked sides tilt by 5e-7 rad in both).
NORMAL_TOL = 1e-9

# trimesh's absolute merge and degeneracy tolerance (tol.merge, m) that the old intake applied after
# scaling to metres: triangles thinner than this were dropped.
OLD_ABSOLUTE_HEIGHT = 1e-8

DATA = Path(__file__).parent / "data"
GRIPPER = load_gripper("builtin:parallel_jaw")


def _box(extents, T=None) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=T)


def test_box_center_of_mass_volume_extents():
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.02, 0.3]
    geometry = object_from_mesh(_box((0.03, 0.04, 0.05), T))
    np.testing.assert_allclose(geometry.center_of_mass, [0.1, -0.02, 0.3], atol=MASS_TOL)
    assert geometry.volume == pytest.approx(0.03 * 0.04 * 0.05, rel=1e-12)
    np.testing.assert_allclose(geometry.extents, [0.03, 0.04, 0.05], atol=MASS_TOL)
    assert len(geometry.facets) == 6 and len(geometry.hull_facets) == 6


def test_l_bracket_center_of_mass_is_analytic():
    # base 60x10 (centroid x=30, z=5) plus upright 10x50 above it (x=5, z=35), depth 40 centred on y=0
    a_base, a_up = 60.0 * 10.0, 10.0 * 50.0
    x = (a_base * 30.0 + a_up * 5.0) / (a_base + a_up)
    z = (a_base * 5.0 + a_up * 35.0) / (a_base + a_up)
    geometry = load_object("builtin:l_bracket")
    np.testing.assert_allclose(geometry.center_of_mass, np.array([x, 0.0, z]) * 1e-3, atol=MASS_TOL)
    assert geometry.volume == pytest.approx((a_base + a_up) * 40.0 * 1e-9, rel=1e-12)


def test_cube_facets_are_squares_and_frames_are_orthonormal():
    geometry = load_object("builtin:cube")
    assert len(geometry.facets) == 6
    for facet in geometry.facets:
        assert facet.area == pytest.approx(0.04**2, rel=1e-12)
        assert facet.polygon.area == pytest.approx(0.04**2, rel=1e-12)
        assert facet.offset == pytest.approx(0.02, abs=1e-15)
        np.testing.assert_allclose(np.cross(facet.e1, facet.e2), facet.normal, atol=1e-15)
        assert len(facet.face_indices) == 2
        xyz = facet.to_3d(np.array(facet.polygon.exterior.coords))
        np.testing.assert_allclose(xyz @ facet.normal, facet.offset, atol=1e-15)
        np.testing.assert_allclose(facet.to_2d(xyz), np.array(facet.polygon.exterior.coords), atol=1e-15)
    normals = np.array([f.normal for f in geometry.facets])
    np.testing.assert_allclose(np.sort(normals.sum(axis=0)), 0.0, atol=1e-15)


def test_subdivided_faces_merge_into_one_facet_each():
    mesh = _box((0.04, 0.04, 0.04)).subdivide().subdivide().subdivide()
    geometry = object_from_mesh(mesh)
    assert len(mesh.faces) == 12 * 4**3
    assert len(geometry.facets) == 6
    assert all(len(f.face_indices) == 2 * 4**3 for f in geometry.facets)
    assert sorted(np.bincount(geometry.facet_of_face).tolist()) == [2 * 4**3] * 6


def test_holes_are_kept():
    plate = Polygon(
        [(0, 0), (0.06, 0), (0.06, 0.04), (0, 0.04)],
        holes=[[(0.02, 0.01), (0.04, 0.01), (0.04, 0.03), (0.02, 0.03)]],
    )
    geometry = object_from_mesh(trimesh.creation.extrude_polygon(plate, 0.01))
    # top, bottom, 4 outer sides, 4 hole walls
    assert len(geometry.facets) == 10
    caps = [f for f in geometry.facets if abs(f.normal[2]) > 0.99]
    assert len(caps) == 2
    for cap in caps:
        assert isinstance(cap.polygon, Polygon)
        assert len(cap.polygon.interiors) == 1
        assert cap.polygon.area == pytest.approx(0.06 * 0.04 - 0.02 * 0.02, rel=1e-9)


def _filleted_block(n_segments: int) -> trimesh.Trimesh:
    """A 40 mm block whose top-right edge is a 10 mm fillet tessellated in ``n_segments`` steps."""
    arc = [
        (0.03 + 0.01 * np.sin(a), 0.03 + 0.01 * np.cos(a))
        for a in np.linspace(0.0, np.pi / 2.0, n_segments + 1)
    ]
    profile = Polygon([(0.0, 0.0), (0.04, 0.0), *reversed(arc), (0.0, 0.04)])
    return trimesh.creation.extrude_polygon(profile, 0.04)


def test_fillet_does_not_chain_into_its_neighbours():
    # 0.5° steps: each step is within the 1° tolerance of its neighbour, the whole arc is 90°
    geometry = object_from_mesh(_filleted_block(180))
    assert sum(f.normal[2] > 1.0 - 1e-9 for f in geometry.facets) == 1
    side_x = next(f for f in geometry.facets if f.normal[0] > 0.9999)
    side_y = next(f for f in geometry.facets if f.normal[1] > 0.9999)
    # the flat faces keep their own extent: the arc adds at most a couple of 0.5° steps to them
    assert side_x.area == pytest.approx(0.03 * 0.04, rel=0.03)
    assert side_y.area == pytest.approx(0.03 * 0.04, rel=0.03)
    fillet = [f for f in geometry.facets if f.normal[0] > 1e-3 and f.normal[1] > 1e-3]
    assert 10 <= len(fillet) <= 90
    for facet in fillet:
        # every merged facet is nearly planar: its triangles lie within 2° of its normal
        face_normals = geometry.mesh.face_normals[facet.face_indices]
        assert np.min(face_normals @ facet.normal) > np.cos(np.radians(2.0))


def test_angle_tolerance_merges_a_slightly_bent_plate():
    mesh = _box((0.06, 0.04, 0.01)).subdivide().subdivide()
    # bend by 0.3°: lift the vertices at x > 0 by x·tan(0.3°)
    v = mesh.vertices.copy()
    v[:, 2] += np.where(v[:, 0] > 0, v[:, 0] * np.tan(np.radians(0.3)), 0.0)
    bent = trimesh.Trimesh(v, mesh.faces.copy())
    assert len(object_from_mesh(bent).facets) == 6
    assert len(planar_facets(object_from_mesh(bent).mesh, angle_tol_deg=0.01, min_area=0.0)) > 6


def test_min_facet_area_drops_tiny_facets():
    geometry = object_from_mesh(trimesh.creation.icosphere(subdivisions=4, radius=0.005))
    assert len(geometry.facets) == 0
    assert len(planar_facets(geometry.mesh, min_area=0.0)) > 100


def test_surface_samples_are_deterministic_and_on_the_surface():
    geometry = load_object("builtin:u_channel")
    a = geometry.surface_samples(500, seed=3)
    b = geometry.surface_samples(500, seed=3)
    assert a.shape == (500, 3)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[: len(geometry.mesh.vertices)], geometry.mesh.vertices)
    distance = np.abs(trimesh.proximity.signed_distance(geometry.mesh, a))
    assert distance.max() < 1e-9
    # every sharp edge carries a sample point strictly between its ends
    edges = geometry.sharp_edges()
    samples = geometry.surface_samples(len(geometry.mesh.vertices) + 2 * len(edges) + 10)
    for p, q in edges:
        d = q - p
        t = (samples - p) @ d / (d @ d)
        off_line = np.linalg.norm(samples - p - t[:, None] * d, axis=1)
        assert np.any((off_line < 1e-12) & (t > 1e-6) & (t < 1 - 1e-6))
    few = geometry.surface_samples(5)
    assert few.shape == (5, 3)
    assert not np.array_equal(geometry.surface_samples(500, seed=4), a)


def test_sharp_edges_of_a_cube():
    geometry = load_object("builtin:cube")
    edges = geometry.sharp_edges()
    assert edges.shape == (12, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1), 0.04, atol=1e-15)
    assert geometry.convex_edges().shape == (12, 2, 3)
    assert (
        load_object("builtin:u_channel").convex_edges().shape[0]
        < load_object("builtin:u_channel").sharp_edges().shape[0]
    )


def test_sha256_is_of_the_file_bytes_and_builtins_round_trip(tmp_path):
    builtin = load_object("builtin:wedge")
    path = tmp_path / "wedge.stl"
    path.write_bytes(mesh_stl_bytes(builtin_part("wedge")))
    from_file = load_object(path)
    assert from_file.sha256 == hashlib.sha256(path.read_bytes()).hexdigest() == builtin.sha256
    assert from_file.source == str(path.resolve())
    assert builtin.source == "builtin:wedge"
    np.testing.assert_allclose(from_file.center_of_mass, builtin.center_of_mass, atol=STL_TOL * 0.1)
    assert load_object("builtin:cube").sha256 != builtin.sha256


def test_relative_path_uses_base_dir_and_scale_applies(tmp_path):
    (tmp_path / "parts").mkdir()
    mm = _box((40.0, 30.0, 20.0))
    (tmp_path / "parts" / "block.ply").write_bytes(mm.export(file_type="ply"))
    geometry = load_object("parts/block.ply", scale=0.001, base_dir=tmp_path)
    np.testing.assert_allclose(geometry.extents, [0.04, 0.03, 0.02], atol=1e-12)
    assert geometry.scale == 0.001
    with pytest.warns(UserWarning, match=r"object_scale: 0\.001"):
        load_object("parts/block.ply", base_dir=tmp_path)
    with pytest.warns(UserWarning, match="under 5 mm"):
        load_object("parts/block.ply", scale=1e-5, base_dir=tmp_path)


def test_off_and_obj_scene_with_several_bodies(tmp_path):
    T = np.eye(4)
    T[0, 3] = 0.1
    two = trimesh.Scene([_box((0.03, 0.03, 0.03)), _box((0.02, 0.02, 0.02), T)])
    path = tmp_path / "two.obj"
    path.write_text(two.export(file_type="obj"))
    error = _refused(path, "2 separate bodies", "27000 mm³ (30×30×30 mm)", "8000 mm³ (20×20×20 mm)")
    assert error.fix is not None and "--body largest" in error.fix
    with pytest.warns(UserWarning) as caught:
        geometry = load_object(path, body="largest")
    assert [str(w.message) for w in caught] == [
        f"{path.resolve()}: the file holds 2 separate bodies: kept the largest, 27000 mm³ "
        "(30×30×30 mm); left out 1: 8000 mm³ (20×20×20 mm)"
    ]
    assert geometry.volume == pytest.approx(0.03**3, rel=1e-9)
    np.testing.assert_allclose(geometry.extents, 0.03, atol=1e-12)
    assert geometry.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    off = tmp_path / "cube.off"
    off.write_text(_box((0.02, 0.02, 0.02)).export(file_type="off"))
    assert load_object(off).volume == pytest.approx(0.02**3, rel=1e-9)


def test_inverted_mesh_is_fixed_with_a_warning(tmp_path):
    mesh = _box((0.03, 0.03, 0.03))
    mesh.invert()
    path = tmp_path / "inverted.stl"
    path.write_bytes(mesh.export(file_type="stl"))
    with pytest.warns(UserWarning, match="inward"):
        geometry = load_object(path)
    assert geometry.volume == pytest.approx(0.03**3, rel=STL_TOL)
    assert all(f.offset > 0 for f in geometry.facets)


# --- bad input: each fixture file is written into tmp_path and the message must name it -----------


def _refused(path: Path, *words: str) -> RegraspInputError:
    with pytest.raises(RegraspInputError) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_object(path)
    message = str(info.value)
    assert str(path.resolve()) in message
    assert "\n" not in message
    for word in words:
        assert word in message.lower()
    return info.value


def test_missing_file(tmp_path):
    error = _refused(tmp_path / "nope.stl", "not found")
    assert error.fix


def test_unknown_format(tmp_path):
    path = tmp_path / "part.step"
    path.write_text("ISO-10303-21;")
    error = _refused(path, "unknown mesh format", "stl", "obj", "ply", "off")
    assert error.fix


def test_empty_mesh(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# nothing here\n")
    _refused(path, "empty")


def test_nan_vertices(tmp_path):
    path = tmp_path / "nan.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in _box((0.02, 0.02, 0.02)).vertices]
    lines[0] = "v nan 0.0 0.0"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in _box((0.02, 0.02, 0.02)).faces]
    path.write_text("\n".join(lines) + "\n")
    _refused(path, "nan")


def test_open_mesh(tmp_path):
    box = _box((0.02, 0.02, 0.02))
    path = tmp_path / "open.stl"
    path.write_bytes(trimesh.Trimesh(box.vertices, box.faces[:-2]).export(file_type="stl"))
    # one 20 mm square side missing: 28.3 mm across, against 5 % of the 34.6 mm diagonal
    error = _refused(
        path,
        "not watertight",
        "a hole 28.3 mm across",
        "over the repair limit of 1.73 mm (5% of the part's 34.6 mm diagonal)",
    )
    assert error.fix is not None and "fill_holes" in error.fix


def test_zero_volume_mesh(tmp_path):
    # a closed "tetrahedron" whose four vertices are coplanar: watertight, non-degenerate, flat
    path = tmp_path / "flat.off"
    vertices = "0 0 0\n0.02 0 0\n0 0.02 0\n0.02 0.02 0\n"
    path.write_text("OFF\n4 4 0\n" + vertices + "3 0 1 2\n3 0 3 1\n3 0 2 3\n3 1 3 2\n")
    _refused(path, "no volume")


def test_too_few_vertices(tmp_path):
    path = tmp_path / "triangle.obj"
    path.write_text("v 0 0 0\nv 0.02 0 0\nv 0 0.02 0\nf 1 2 3\n")
    _refused(path, "too few")


def test_unreadable_file(tmp_path):
    path = tmp_path / "garbage.ply"
    path.write_bytes(b"ply\nformat nonsense\n\x00\x01")
    _refused(path)


def test_fixture_files_in_data_folder():
    geometry = load_object(DATA / "mesh_block_mm.stl", scale=0.001)
    np.testing.assert_allclose(geometry.extents, [0.05, 0.03, 0.02], atol=1e-9)


# --- scale: a 10⁵-face part (the cost is linear, no timing asserted here) ---------------------------


def test_hundred_thousand_faces_load():
    profile = [(0.0, 0.0), *((0.012, z) for z in np.linspace(0.0, 0.06, 84)), (0.0, 0.06)]
    mesh = trimesh.creation.revolve(np.array(profile), sections=600)
    assert len(mesh.faces) >= 100_000
    geometry = object_from_mesh(mesh)
    assert len(geometry.hull_facets) <= 700
    assert sum(f.normal[2] > 0.999 for f in geometry.facets) == 1


# --- invariance under rigid motions of the mesh frame ------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    part=st.sampled_from(["l_bracket", "u_channel", "wedge", "t_part"]),
    quaternion=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
        lambda q: np.linalg.norm(q) > 0.1
    ),
    shift=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
)
def test_facets_are_invariant_under_rigid_motion(part, quaternion, shift):
    mesh = builtin_part(part)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    T[:3, 3] = shift
    moved = mesh.copy()
    moved.apply_transform(T)
    a, b = object_from_mesh(mesh), object_from_mesh(moved)
    assert len(a.facets) == len(b.facets)
    assert len(a.hull_facets) == len(b.hull_facets)
    np.testing.assert_allclose(
        sorted(f.area for f in a.facets), sorted(f.area for f in b.facets), atol=RIGID_TOL**2
    )
    np.testing.assert_allclose(b.center_of_mass, T[:3, :3] @ a.center_of_mass + T[:3, 3], atol=RIGID_TOL)
    np.testing.assert_allclose(
        sorted(f.polygon.area for f in a.facets), sorted(f.polygon.area for f in b.facets), atol=RIGID_TOL**2
    )


# --- real CAD inputs: units-safe intake, repairs (one warning line), several bodies --------------------


def _kinked_l_profile(unit: float, kink: float) -> Polygon:
    """The L-bracket's profile (60×60 mm, 10 mm thick, in ``unit`` per mm) with near-collinear vertices.

    Every other vertex along the two outer sides sits ``kink`` (in the same units) off the straight
    side, as a CAD export leaves where a side was split into edges: the triangulated caps then hold
    sliver triangles ``kink`` thin (vertex, kinked vertex, vertex), whose normals are exact (the caps are
    planes of constant z).
    """
    bottom = [(10.0 * k * unit, -kink if k % 2 else 0.0) for k in range(1, 6)]
    left = [
        (kink, 50.0 * unit),
        (0.0, 40.0 * unit),
        (kink, 30.0 * unit),
        (0.0, 20.0 * unit),
        (kink, 15.0 * unit),
    ]
    outline = [(0.0, 0.0), *bottom, (60 * unit, 0.0), (60 * unit, 10 * unit), (10 * unit, 10 * unit)]
    return Polygon([*outline, (10 * unit, 60 * unit), (0.0, 60 * unit), *left])


def _old_intake_is_watertight(path: Path, scale: float) -> bool:
    """The intake before this one: scale to m first, then trimesh's absolute merge and degeneracy tests."""
    loaded = trimesh.load(path, force="mesh", process=False)
    mesh = trimesh.Trimesh(np.asarray(loaded.vertices) * scale, loaded.faces, process=False)
    mesh.process(validate=False)
    mesh.update_faces(mesh.unique_faces() & mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    return bool(mesh.is_watertight)


def _assert_same_classes(a, b) -> None:
    """Same grasp classes (kinds, features, widths, closing normals) and placement classes."""
    ga, gb = grasp_classes(a, GRIPPER), grasp_classes(b, GRIPPER)
    assert ga.n_grasp == gb.n_grasp > 0
    assert ga.kinds == gb.kinds and ga.features == gb.features
    np.testing.assert_allclose(ga.widths, gb.widths, atol=INTAKE_TOL)
    np.testing.assert_allclose(ga.normals, gb.normals, atol=NORMAL_TOL)
    pa, pb = placement_classes(a), placement_classes(b)
    assert pa.n_place == pb.n_place > 0
    np.testing.assert_allclose(pa.normals, pb.normals, atol=NORMAL_TOL)
    np.testing.assert_allclose(pa.distances, pb.distances, atol=INTAKE_TOL)
    np.testing.assert_allclose(pa.stability_margin, pb.stability_margin, atol=INTAKE_TOL)


def test_mm_cad_export_with_slivers_gives_the_classes_of_the_part_in_metres(tmp_path):
    from regrasp_jax.model import load_model
    from regrasp_jax.task import load_task

    kink_mm = 5e-6  # 5 nm: thinner than trimesh's 1e-8 m once in metres
    mm_part = trimesh.creation.extrude_polygon(_kinked_l_profile(1.0, kink_mm), 40.0)
    path = tmp_path / "bracket_mm.stl"
    path.write_bytes(mesh_stl_bytes(mm_part))
    metres = object_from_mesh(trimesh.creation.extrude_polygon(_kinked_l_profile(1e-3, kink_mm * 1e-3), 0.04))

    # the file really has sub-threshold slivers, and the old intake (scale first, absolute
    # tolerances) dropped them and refused the part as open
    stored = trimesh.load(path, force="mesh", process=False)
    heights = trimesh.triangles.extents(np.asarray(stored.triangles) * 1e-3).min(axis=1)
    assert int((heights < OLD_ABSOLUTE_HEIGHT).sum()) >= 6
    assert not _old_intake_is_watertight(path, 1e-3)

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean part: no repair, no unit warning
        by_scale = load_object(path, scale=0.001)
        task = tmp_path / "task.yaml"
        task.write_text(
            "object: bracket_mm.stl\nobject_units: mm\ntable: {point: [0.55, 0, 0.35]}\n"
            "start: {grasp: {class: 0, theta_deg: 0}}\ngoal: {grasp: {class: 1}}\n"
        )
        by_units = load_model(load_task(task), with_robot=False, check_classes=False).geometry
    assert by_scale.repairs == by_units.repairs == ()
    assert len(by_scale.mesh.faces) == len(stored.faces)  # no sliver dropped
    assert by_units.sha256 == by_scale.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    for geometry in (by_scale, by_units):
        assert geometry.volume == pytest.approx(metres.volume, rel=STL_TOL)
        _assert_same_classes(geometry, metres)


def _fine_box() -> trimesh.Trimesh:
    """A closed 40×30×20 mm box (in mm) of 12 288 small triangles, at most 1.6 mm across."""
    box = _box((40.0, 30.0, 20.0))
    for _ in range(5):
        box = box.subdivide()
    return box


def _with_tiny_holes(box: trimesh.Trimesh) -> tuple[trimesh.Trimesh, float]:
    """The box with 3 triangles far apart deleted (on three different sides); the area deleted (mm²)."""
    centres = box.triangles_center
    picks = [
        int(np.argmin(np.linalg.norm(centres - p, axis=1))) for p in ([20, 0, 0], [0, 15, 5], [-5, 0, 10])
    ]
    holey = box.copy()
    holey.update_faces(np.setdiff1d(np.arange(len(box.faces)), picks))
    return holey, float(box.area_faces[picks].sum())


def test_three_tiny_holes_are_filled_with_one_warning_and_give_the_closed_classes(tmp_path):
    closed_mesh = _fine_box()
    holey, area = _with_tiny_holes(closed_mesh)
    assert not holey.is_watertight
    path = tmp_path / "holes.stl"
    path.write_bytes(mesh_stl_bytes(holey))
    with pytest.warns(UserWarning) as caught:
        repaired = load_object(path, scale=0.001)
    assert [str(w.message) for w in caught] == [
        f"{path.resolve()}: repaired: 3 holes filled (area {area:.3g} mm²)"
    ]
    assert repaired.repairs == (f"3 holes filled (area {area:.3g} mm²)",)
    assert repaired.mesh.is_watertight and len(repaired.mesh.faces) == len(closed_mesh.faces)
    closed = object_from_mesh(closed_mesh, scale=0.001)
    assert repaired.volume == pytest.approx(closed.volume, rel=STL_TOL)
    np.testing.assert_allclose(repaired.center_of_mass, closed.center_of_mass, atol=INTAKE_TOL)
    _assert_same_classes(repaired, closed)


def test_strict_mesh_refuses_the_tiny_holes(tmp_path):
    holey, _ = _with_tiny_holes(_fine_box())
    path = tmp_path / "holes.stl"
    path.write_bytes(mesh_stl_bytes(holey))
    with pytest.raises(RegraspInputError) as info:
        load_object(path, scale=0.001, strict_mesh=True)
    message = str(info.value)
    assert str(path.resolve()) in message and "\n" not in message
    assert "strict mesh intake refuses" in message and "3 holes (the largest 1.56 mm across)" in message
    assert "--strict-mesh" in message


def test_a_large_hole_is_refused_naming_its_size_and_the_limit(tmp_path):
    box = _fine_box()
    # a 10 mm disc of triangles cut out of the 40×30 top: far over 5 % of the 53.9 mm diagonal
    centres = box.triangles_center
    cut = (centres[:, 2] > 9.99) & (np.linalg.norm(centres[:, :2], axis=1) < 5.0)
    box.update_faces(~cut)
    path = tmp_path / "cut.stl"
    path.write_bytes(mesh_stl_bytes(box))
    limit = MAX_HOLE_REL * np.sqrt(40.0**2 + 30.0**2 + 20.0**2)
    with pytest.raises(RegraspInputError) as info:
        load_object(path, scale=0.001)
    message = str(info.value)
    assert str(path.resolve()) in message and "\n" not in message
    assert "not watertight" in message
    assert f"over the repair limit of {limit:.3g} mm (5% of the part's 53.9 mm diagonal)" in message
    span = float(message.split("a hole ")[1].split(" mm across")[0])
    # the cut: triangles centred within 5 mm of the axis, each at most 1.6 mm across, so its boundary's
    # diameter lies between 10 mm and 10 + 2 × 1.6 mm
    assert 10.0 <= span <= 13.2


def test_near_duplicate_vertices_are_merged_with_the_warning_and_strict_refuses(tmp_path):
    box = _box((40.0, 30.0, 20.0)).subdivide()
    vertices, faces = np.asarray(box.vertices), np.asarray(box.faces).copy()
    # 12 corners written a second time with a round-off of 1e-7 of the diagonal (below MERGE_TOL_REL)
    size = float(np.linalg.norm(box.extents))
    jitter = np.random.default_rng(0).uniform(-1.0, 1.0, (12, 3)) * 1e-7 * size / np.sqrt(3.0)
    assert 1e-7 < MERGE_TOL_REL
    copies = vertices[faces[:12, 0]] + jitter
    faces[:12, 0] = len(vertices) + np.arange(12)
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.vstack([vertices, copies]).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
    path = tmp_path / "dup.obj"
    path.write_text("\n".join(lines) + "\n")
    assert not trimesh.load(path, force="mesh", process=False).is_watertight  # open until merged
    with pytest.warns(UserWarning) as caught:
        geometry = load_object(path, scale=0.001)
    (message,) = [str(w.message) for w in caught]
    assert message.startswith(f"{path.resolve()}: repaired: 12 duplicate vertices merged (closer than ")
    assert geometry.mesh.is_watertight and len(geometry.mesh.vertices) == len(vertices)
    assert geometry.volume == pytest.approx(40 * 30 * 20 * 1e-9, rel=1e-9)
    with pytest.raises(RegraspInputError, match=r"strict mesh intake refuses.*12 duplicate vertices"):
        load_object(path, scale=0.001, strict_mesh=True)


def test_inconsistent_winding_and_inward_normals_are_one_repair_line():
    box = _box((0.04, 0.03, 0.02)).subdivide()
    box.invert()
    faces = np.asarray(box.faces).copy()
    faces[[3, 17]] = faces[[3, 17], ::-1]
    with pytest.warns(UserWarning) as caught:
        geometry = object_from_mesh(trimesh.Trimesh(box.vertices, faces, process=False))
    (message,) = [str(w.message) for w in caught]
    assert message == (
        "<mesh>: repaired: 2 triangles re-wound (inconsistent winding), "
        f"the normals point inward (volume {-0.04 * 0.03 * 0.02:.3g} m³): flipped"
    )
    assert geometry.volume == pytest.approx(0.04 * 0.03 * 0.02, rel=1e-12)
    assert all(f.offset > 0 for f in geometry.facets)


def test_a_hollow_part_is_one_body_with_its_cavity():
    outer, cavity = _box((0.04, 0.04, 0.04)), _box((0.02, 0.02, 0.02))
    cavity.invert()  # a cavity's normals point into it, away from the material
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        geometry = object_from_mesh(trimesh.util.concatenate([outer, cavity]))
    assert geometry.volume == pytest.approx(0.04**3 - 0.02**3, rel=1e-12)
    cavity.invert()  # written with outward normals: one shell inside out, repaired
    with pytest.warns(UserWarning, match="repaired: 1 of 2 shells were inside out: flipped"):
        again = object_from_mesh(trimesh.util.concatenate([outer, cavity]))
    assert again.volume == pytest.approx(geometry.volume, rel=1e-12)


def test_unknown_body_choice_is_refused():
    with pytest.raises(RegraspInputError, match="body: 'biggest' is not one of one, largest"):
        load_object("builtin:cube", body="biggest")


@pytest.mark.parametrize(
    ("edge", "scale", "says"),
    [
        (
            40.0,
            1.0,
            "the part is 40 m across (over 2 m) — is it in mm? set object_units: mm (or object_scale: 0.001)",
        ),
        (
            0.04,
            0.001,
            "the part is 4e-05 m across (under 5 mm) — is it in m? set object_units: m (or object_scale: 1)",
        ),
        (300.0, 0.01, "the part is 3 m across (over 2 m) — is it in mm? set object_units: mm"),
    ],
)
def test_implausible_size_names_the_likely_unit(edge, scale, says):
    with pytest.warns(UserWarning) as caught:
        object_from_mesh(_box((edge, edge, edge)), scale=scale)
    (message,) = [str(w.message) for w in caught]
    assert message.startswith(f"<mesh>: {says}")


def test_unit_scales_are_the_task_files_units():
    from regrasp_jax.geometry.mesh import BODY_CHOICES
    from regrasp_jax.task import BODY_CHOICES as TASK_BODY_CHOICES
    from regrasp_jax.task import OBJECT_UNITS

    assert OBJECT_UNITS == UNIT_SCALES and TASK_BODY_CHOICES == BODY_CHOICES
    assert UNIT_SCALES["in"] == 25.4 * UNIT_SCALES["mm"]
