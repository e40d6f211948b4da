"""Gripper files: the built-ins load and mean what their README says; broken files are refused clearly."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.gripper import builtin_grippers, gripper_from_dict, load_gripper

EXACT = 1e-12  # m: pure arithmetic on file values


@pytest.mark.parametrize("name", ["parallel_jaw", "stroke85"])
def test_builtin_grippers_load(name: str) -> None:
    g = load_gripper(f"builtin:{name}")
    assert name in builtin_grippers()
    T = g.T_flange_hand
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=EXACT)
    assert np.linalg.det(T[:3, :3]) > 0
    (i0, i1), (j0, j1) = g.pad_rectangle()
    assert i0 < 0 < i1 and j0 < 0 < j1, "the pad must cover the grasp point"
    assert g.pad_area > g.min_contact_area


def test_parallel_jaw_numbers() -> None:
    g = load_gripper("builtin:parallel_jaw")
    assert g.max_opening == pytest.approx(0.08)
    assert g.grasp_point[2] == pytest.approx(0.1034)
    # pad: 21 mm wide, from the finger base at 58.4 mm to the tip at 113.4 mm
    (i0, i1), (j0, j1) = g.pad_rectangle()
    assert (i1 - i0, j1 - j0) == (pytest.approx(0.055), pytest.approx(0.021))


def test_opening_moves_fingers_symmetrically() -> None:
    g = load_gripper("builtin:parallel_jaw")
    w = 0.03
    opened = {b.name: b for b in g.boxes_at_opening(w)}
    closed = {b.name: b for b in g.boxes}
    dp = opened["finger+"].T_flange_box[:3, 3] - closed["finger+"].T_flange_box[:3, 3]
    dm = opened["finger-"].T_flange_box[:3, 3] - closed["finger-"].T_flange_box[:3, 3]
    np.testing.assert_allclose(dp, 0.5 * w * g.hand_k, atol=EXACT)
    np.testing.assert_allclose(dm, -0.5 * w * g.hand_k, atol=EXACT)
    np.testing.assert_array_equal(opened["palm"].T_flange_box, closed["palm"].T_flange_box)


def _base() -> dict:
    return load_gripper("builtin:parallel_jaw").to_dict()


def test_round_trip_dict() -> None:
    g = gripper_from_dict(_base())
    assert g.to_dict() == _base()


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["boxes"][1].update(half_extents=[-0.01, 0.0065, 0.0275]), "half_extents must be > 0"),
        (lambda d: d.update(min_opening=0.09), "swap"),
        (lambda d: d.pop("hand_k"), "missing key 'hand_k'"),
        (lambda d: d.update(hand_i=[0, 0, 2.0]), "unit vector"),
        (lambda d: d.update(hand_i=[0, 1.0, 0]), "orthogonal"),
        (lambda d: d.update(colour="red"), "unknown key"),
        (lambda d: d["boxes"].pop(2), "finger-"),
        (lambda d: d["boxes"][1]["T_flange_box"][1].__setitem__(3, 0.02), "pad face must lie on the plane"),
        (lambda d: d.update(min_contact_area=-1.0), "min_contact_area"),
    ],
)
def test_bad_gripper_files(tmp_path, mutate, message: str) -> None:
    d = _base()
    mutate(d)
    path = tmp_path / "bad_gripper.yaml"
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(RegraspInputError, match=message) as info:
        load_gripper(path)
    assert str(path) in str(info.value)


def test_missing_and_unknown_gripper(tmp_path) -> None:
    with pytest.raises(RegraspInputError, match="not found"):
        load_gripper(tmp_path / "nope.yaml")
    with pytest.raises(RegraspInputError, match="unknown built-in gripper"):
        load_gripper("builtin:nope")
    bad = tmp_path / "broken.yaml"
    bad.write_text("boxes: [unclosed")
    with pytest.raises(RegraspInputError, match="not valid YAML"):
        load_gripper(bad)
