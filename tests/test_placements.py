"""PlacementClasses against analytic answers (cube), trimesh's stable poses, a tilt test, invariance."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from regrasp_jax.frames import rotation_between
from regrasp_jax.geometry.mesh import ObjectGeometry, load_object, object_from_mesh
from regrasp_jax.geometry.parts import BUILTIN_PARTS, builtin_part
from regrasp_jax.geometry.placements import T_world_object, placement_classes

# Pure float64 arithmetic on mm-sized numbers: poses agree to round-off.
POSE_TOL = 1e-12
# Rigid motions of the mesh frame move margins and distances by round-off of the transformed vertices.
RIGID_TOL = 1e-9
# Our support normal and trimesh's agree to this angle (same hull facet; both come from the same hull).
MATCH_TOL_RAD = 1e-6
# trimesh poses at or above this probability must be ours (the threshold).
MIN_PROBABILITY = 0.02
# The tilt test's small angle (rad): small enough to stay on the first-order side of the pivot.
TILT = 1e-3


def shaft() -> trimesh.Trimesh:
    """A tessellated 24 mm shaft, 40 mm long, with two ring grooves and a blind centre hole (~3000 faces)."""
    r, length, step = 12.0, 40.0, 2.5
    grooves = (12.5, 30.0)  # groove starts (mm), each 2 mm wide and 1 mm deep
    profile = [(0.0, 10.0), (3.0, 10.0), (3.0, 0.0), (r, 0.0)]
    z = step
    while z < length - 1e-9:
        if any(abs(z - g) < 1e-9 for g in grooves):
            profile += [(r, z), (r - 1.0, z), (r - 1.0, z + 2.0), (r, z + 2.0)]
        elif not any(g < z < g + 2.0 + 1e-9 for g in grooves):
            profile.append((r, z))
        z += step
    profile += [(r, length), (0.0, length)]
    return trimesh.creation.revolve(np.array(profile) * 1e-3, sections=64)


PARTS = {name: make for name, make in BUILTIN_PARTS.items()} | {"shaft": shaft}


def _geometry(name: str) -> ObjectGeometry:
    return object_from_mesh(PARTS[name](), source=name)


def test_cube_has_six_placements_at_half_edge():
    placements = placement_classes(load_object("builtin:cube"))
    assert placements.n_place == 6
    np.testing.assert_allclose(placements.stability_margin, 0.02, atol=POSE_TOL)
    np.testing.assert_allclose(placements.distances, 0.02, atol=POSE_TOL)
    np.testing.assert_allclose(np.abs(placements.normals).sum(axis=1), 1.0, atol=POSE_TOL)
    np.testing.assert_allclose(placements.H_object, 0.02 * placements.normals, atol=POSE_TOL)
    for n, R in zip(placements.normals, placements.R_rest, strict=True):
        np.testing.assert_allclose(R @ n, [0.0, 0.0, -1.0], atol=POSE_TOL)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=POSE_TOL)
    up = int(np.argmax(placements.normals[:, 2]))
    np.testing.assert_allclose(placements.R_rest[up], np.diag([1.0, -1.0, -1.0]), atol=POSE_TOL)


@pytest.mark.parametrize("name", sorted(PARTS))
def test_placements_agree_with_trimesh_stable_poses(name):
    geometry = _geometry(name)
    placements = placement_classes(geometry)
    transforms, probabilities = trimesh.poses.compute_stable_poses(geometry.mesh, n_samples=1, threshold=0.0)
    likely = [T for T, p in zip(transforms, probabilities, strict=True) if p >= MIN_PROBABILITY]
    assert likely, "the comparison would be vacuous"
    for T in likely:
        support_normal = T[:3, :3].T @ np.array([0.0, 0.0, -1.0])
        assert np.max(placements.normals @ support_normal) > np.cos(MATCH_TOL_RAD)


def test_shaft_has_tens_of_hull_facets_and_rests_on_its_ends():
    geometry = _geometry("shaft")
    assert len(geometry.mesh.faces) >= 3000
    assert len(geometry.hull_facets) < 100
    placements = placement_classes(geometry)
    assert placements.n_place == 2
    np.testing.assert_allclose(np.abs(placements.normals[:, 2]), 1.0, atol=POSE_TOL)


def _restored_by_gravity(C: np.ndarray, facet, R: np.ndarray) -> bool:
    """Whether tipping the part (resting on ``facet``, turned by R) over any edge raises its centre of mass."""
    support_world = (R @ facet.to_3d(np.array(facet.polygon.exterior.coords)).T).T
    C_world = R @ C
    # pivot about the support polygon's supporting line in each in-plane direction m
    for angle in np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False):
        m = np.array([np.cos(angle), np.sin(angle), 0.0])
        pivot = support_world[int(np.argmax(support_world @ m))]
        # +TILT about z × m tips the part over its m-side edge, lifting the rest of the facet
        tilt = Rotation.from_rotvec(TILT * np.cross([0.0, 0.0, 1.0], m)).as_matrix()
        if (pivot + tilt @ (C_world - pivot))[2] <= C_world[2]:
            return False
    return True


@pytest.mark.parametrize("name", sorted(PARTS))
def test_each_placement_is_restored_by_gravity_under_a_small_tilt(name):
    geometry = _geometry(name)
    placements = placement_classes(geometry)
    assert placements.n_place >= 2
    for j in range(placements.n_place):
        assert placements.stability_margin[j] >= 1e-3
        assert _restored_by_gravity(geometry.center_of_mass, placements.facets[j], placements.R_rest[j])


def test_tilt_test_catches_an_unstable_facet():
    # the L-bracket's upright top (10 mm wide, the centre of mass is 13.6 mm off to the side) tips over
    geometry = load_object("builtin:l_bracket")
    top = next(f for f in geometry.hull_facets if f.normal[2] > 0.999)
    assert not _restored_by_gravity(geometry.center_of_mass, top, rotation_between(top.normal, [0, 0, -1.0]))
    assert np.max(placement_classes(geometry).normals @ top.normal) < 0.999


@pytest.mark.parametrize("name", sorted(PARTS))
def test_margins_are_sorted_and_inside(name):
    placements = placement_classes(_geometry(name))
    assert np.all(np.diff(placements.stability_margin) <= 1e-12)
    for j, facet in enumerate(placements.facets):
        assert facet.signed_distance(placements.H_object[j][None, :])[0] == pytest.approx(0.0, abs=POSE_TOL)


def test_min_margin_drops_marginal_facets():
    geometry = load_object("builtin:t_part")
    all_of_them = placement_classes(geometry)
    fewer = placement_classes(geometry, min_margin=0.006)
    assert fewer.n_place == int(np.sum(all_of_them.stability_margin >= 0.006)) < all_of_them.n_place


def test_T_world_object_puts_the_facet_on_the_table():
    geometry = load_object("builtin:l_bracket")
    placements = placement_classes(geometry)
    H = jnp.array([0.55, 0.0, 0.35])
    for j in range(placements.n_place):
        for phi in (0.0, 1.0, -2.5):
            T = np.asarray(T_world_object(placements, j, phi, H))
            np.testing.assert_allclose(T[:3, :3] @ placements.H_object[j] + T[:3, 3], H, atol=POSE_TOL)
            np.testing.assert_allclose(T[:3, :3] @ placements.normals[j], [0.0, 0.0, -1.0], atol=POSE_TOL)
            hull_world = geometry.hull.vertices @ T[:3, :3].T + T[:3, 3]
            assert hull_world[:, 2].min() > H[2] - POSE_TOL
            np.testing.assert_allclose(T[3], [0.0, 0.0, 0.0, 1.0])


def test_T_world_object_jits_vmaps_and_differentiates():
    placements = placement_classes(load_object("builtin:wedge"))
    H = jnp.array([0.5, 0.1, 0.3])
    batched = jax.jit(jax.vmap(lambda j, phi, h: T_world_object(placements, j, phi, h)))
    js = jnp.arange(placements.n_place)
    phis = jnp.linspace(0.0, 3.0, placements.n_place)
    Hs = jnp.tile(H[None, :], (placements.n_place, 1))
    out = batched(js, phis, Hs)
    for k in range(placements.n_place):
        np.testing.assert_allclose(out[k], T_world_object(placements, k, phis[k], H), atol=POSE_TOL)
    d_dH = jax.jacfwd(lambda h: T_world_object(placements, 1, 0.4, h)[:3, 3])(H)
    np.testing.assert_allclose(d_dH, np.eye(3), atol=POSE_TOL)
    f = lambda phi: T_world_object(placements, 1, phi, H)  # noqa: E731
    d_dphi = jax.jacfwd(f)(0.4)
    eps = 1e-6
    np.testing.assert_allclose(d_dphi, (f(0.4 + eps) - f(0.4 - eps)) / (2 * eps), atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(
    part=st.sampled_from(["l_bracket", "u_channel", "wedge", "t_part", "hex_prism"]),
    quaternion=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
        lambda q: np.linalg.norm(q) > 0.1
    ),
    shift=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
)
def test_placements_are_invariant_under_rigid_motion(part, quaternion, shift):
    mesh = builtin_part(part)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    T[:3, 3] = shift
    moved = mesh.copy()
    moved.apply_transform(T)
    a, b = placement_classes(object_from_mesh(mesh)), placement_classes(object_from_mesh(moved))
    assert a.n_place == b.n_place
    np.testing.assert_allclose(np.sort(a.distances), np.sort(b.distances), atol=RIGID_TOL)
    np.testing.assert_allclose(np.sort(a.stability_margin), np.sort(b.stability_margin), atol=RIGID_TOL)
    # the normals turn with the frame
    turned = a.normals @ T[:3, :3].T
    assert np.all(np.max(turned @ b.normals.T, axis=1) > 1.0 - RIGID_TOL)
