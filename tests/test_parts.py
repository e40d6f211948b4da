"""Built-in parts: closed, deterministic, sized for an 80 mm gripper, with the features they promise."""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.geometry.mesh import load_object
from regrasp_jax.geometry.parts import BUILTIN_PARTS, builtin_part

# The demo gripper opens to 80 mm; every part must be grippable across some pair of faces.
MAX_OPENING = 0.08

PAPER_PARTS = ["l_bracket", "t_part", "u_channel", "wedge", "hex_prism"]


def test_the_paper_parts_and_the_cube_are_there():
    assert set(PAPER_PARTS) | {"cube"} == set(BUILTIN_PARTS)


@pytest.mark.parametrize("name", sorted(BUILTIN_PARTS))
def test_part_is_a_closed_solid_in_metres(name):
    mesh = builtin_part(name)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0
    assert 0.02 <= mesh.extents.max() <= 0.1
    assert mesh.extents.min() < MAX_OPENING


@pytest.mark.parametrize("name", sorted(BUILTIN_PARTS))
def test_part_is_deterministic(name):
    a, b = builtin_part(name), builtin_part(name)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    assert load_object(f"builtin:{name}").sha256 == load_object(f"builtin:{name}").sha256


def test_builtin_returns_a_fresh_copy():
    a = builtin_part("cube")
    a.apply_translation([1.0, 0.0, 0.0])
    assert np.abs(builtin_part("cube").vertices).max() == pytest.approx(0.02)


def test_unknown_part_lists_the_names():
    with pytest.raises(RegraspInputError) as info:
        load_object("builtin:gear")
    message = str(info.value)
    assert "builtin:gear" in message
    for name in PAPER_PARTS:
        assert f"builtin:{name}" in message


def test_l_bracket_is_two_plates_at_right_angles():
    mesh = builtin_part("l_bracket")
    np.testing.assert_allclose(mesh.extents, [0.06, 0.04, 0.06], atol=1e-12)
    assert mesh.volume == pytest.approx((0.06 * 0.01 + 0.01 * 0.05) * 0.04, rel=1e-12)
    # the thickness (10 mm), the depth (40 mm) and the overall 60 mm all fit the jaw
    assert load_object("builtin:l_bracket").mesh.convex_hull.volume > 1.5 * mesh.volume


def test_u_channel_is_not_convex():
    geometry = load_object("builtin:u_channel")
    # 50 x 40 x 50 mm block with a 12 x 28 mm slot along its length
    assert geometry.hull.volume == pytest.approx(50 * 40 * 50 * 1e-9, rel=1e-9)
    assert geometry.volume == pytest.approx((50 * 40 - 12 * 28) * 50 * 1e-9, rel=1e-9)
    concave = len(geometry.sharp_edges()) - len(geometry.convex_edges())
    assert concave == 2  # the two inner corners of the channel floor


def test_wedge_has_a_ridge_parallel_to_its_base():
    geometry = load_object("builtin:wedge")
    base = next(f for f in geometry.facets if f.normal[2] < -0.999)
    edges = geometry.convex_edges()
    direction = edges[:, 1] - edges[:, 0]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    parallel = np.abs(direction @ base.normal) < 1e-9
    height = -base.signed_distance(edges[:, 0])
    ridge = parallel & (np.abs(height - 0.03) < 1e-12)
    assert ridge.sum() == 1  # the apex ridge, 30 mm above the base: within the jaw's opening


def test_hex_prism_is_30_mm_across_flats():
    geometry = load_object("builtin:hex_prism")
    assert len(geometry.facets) == 8
    sides = [f for f in geometry.facets if abs(f.normal[2]) < 1e-9]
    assert len(sides) == 6
    np.testing.assert_allclose([f.offset for f in sides], 0.015, atol=1e-12)


def test_the_shipped_part_files_are_what_the_code_builds() -> None:
    """regrasp_jax/data/parts/*.stl (written by scripts/make_parts.py) equal the built-in parts byte for byte."""
    from regrasp_jax.geometry.mesh import mesh_stl_bytes
    from regrasp_jax.geometry.parts import BUILTIN_PARTS, builtin_part
    from regrasp_jax.resources import parts_dir

    shipped = sorted(p.stem for p in parts_dir().glob("*.stl"))
    assert shipped == sorted(BUILTIN_PARTS), "run scripts/make_parts.py"
    for name in BUILTIN_PARTS:
        assert (parts_dir() / f"{name}.stl").read_bytes() == mesh_stl_bytes(builtin_part(name)), name
