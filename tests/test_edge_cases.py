"""Numerical edge cases with defined behaviour, and a scan of the package for unsafe parsing.

Defined here: a held start at theta_deg 360 is the angle 0 (its exact row is computed at 0); IK at the
PUMA's wrist singularity (q5 = 0) and at its fully stretched shoulder/elbow returns finite joint
vectors, and every branch it calls valid reproduces the target by FK; a target beyond the reach gives
no valid branch (and no NaN marked valid); a zero-area contact region that is only points gives
candidate points, not a crash.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import GeometryCollection, MultiPoint, Point

from regrasp_jax import load_robot
from regrasp_jax.geometry.grasps import _candidate_points
from regrasp_jax.planning.pipeline import exact_rows_wanted
from regrasp_jax.task import load_task

PKG = Path(__file__).resolve().parent.parent / "regrasp_jax"
TASKS = PKG.parent / "scripts" / "tasks"
POSE_TOL = 1e-6  # m / rad: float64 FK of an IK solution, far below any clearance


@pytest.fixture(scope="module")
def puma():
    return load_robot("builtin:puma560")


def _check_ik(robot, q_target):
    T = np.asarray(robot.fk(np.asarray(q_target, dtype=np.float64)))
    q, valid = (np.asarray(a) for a in robot.ik(T))
    assert q.shape == (8, 6) and valid.shape == (8,)
    for k in np.flatnonzero(valid):
        assert np.all(np.isfinite(q[k]))
        np.testing.assert_allclose(np.asarray(robot.fk(q[k])), T, atol=POSE_TOL)
    return valid


def test_wrist_singularity_gives_valid_finite_solutions(puma) -> None:
    assert _check_ik(puma, [0.3, 0.8, -1.2, 0.4, 0.0, 0.2]).any()


def test_shoulder_and_elbow_singular_poses_are_finite(puma) -> None:
    for q in ([0.0, 1.5707963, -1.5707963, 0.0, 0.5, 0.0], [0.2, 0.9, 0.0, 0.0, 0.7, 0.0]):
        _check_ik(puma, q)


def test_beyond_reach_has_no_valid_branch(puma) -> None:
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.5]
    _q, valid = (np.asarray(a) for a in puma.ik(T))
    assert not valid.any()


def test_start_theta_360_is_0(tmp_path) -> None:
    text = (TASKS / "l_bracket_grasp.yaml").read_text().replace("theta_deg: 40", "theta_deg: 360")
    path = tmp_path / "t.yaml"
    path.write_text(text)
    rows = exact_rows_wanted(load_task(path))
    assert rows[0][0] == 0
    assert math.isclose(rows[0][1], 0.0, abs_tol=1e-12)  # wrapped to [0, 2π): 360° is the row at 0


@pytest.mark.parametrize(
    "region", [MultiPoint([(0, 0), (0.02, 0)]), GeometryCollection([Point(0, 0), Point(0.01, 0)])]
)
def test_zero_area_point_regions_give_candidates(region) -> None:
    cands = _candidate_points(region, np.zeros(2))
    assert cands and all(np.all(np.isfinite(c)) for c in cands)


# ------------------------------------------------------------------------------------ safe parsing


def _sources() -> dict[str, str]:
    """Every module of the package (subpackages included), by its path inside the package."""
    return {p.relative_to(PKG).as_posix(): p.read_text() for p in sorted(PKG.rglob("*.py"))}


def test_yaml_only_through_safe_loaders() -> None:
    for name, text in _sources().items():
        for m in re.finditer(r"yaml\.(load|unsafe_load|full_load)\(([^)]*)\)", text):
            assert m.group(1) == "load" and "Loader=_StrictLoader" in m.group(2), (name, m.group(0))
    assert "class _StrictLoader(yaml.SafeLoader)" in _sources()["task.py"]


def test_no_pickle_anywhere() -> None:
    for name, text in _sources().items():
        assert not re.search(r"^\s*(import|from)\s+(c?pickle|dill|joblib)\b", text, re.M), name
        for m in re.finditer(r"np\.load\(([^)]*)\)", text):
            assert "allow_pickle=False" in m.group(1), (name, m.group(0))


def test_xml_only_through_defusedxml() -> None:
    for name, text in _sources().items():
        assert not re.search(r"^\s*(import|from)\s+(xml\.|lxml)", text, re.M), name
    assert "DET.fromstring" in _sources()["kinematics/urdf.py"]


def test_task_paths_are_never_executed_or_expanded() -> None:
    for name, text in _sources().items():
        assert not re.search(r"\b(os\.system|subprocess|eval\(|exec\()", text), name
    task = _sources()["task.py"]
    body = task[task.index("def _resolve_path") :][:400]
    assert "expandvars(" not in body and "expanduser(" not in body and "base_dir / path" in body


def test_hand_frame_at_0_and_2pi_is_the_same() -> None:
    import jax.numpy as jnp

    from regrasp_jax.geometry.grasps import T_object_flange, grasp_classes
    from regrasp_jax.geometry.mesh import load_object
    from regrasp_jax.gripper import load_gripper

    gc = grasp_classes(load_object("builtin:wedge"), load_gripper("builtin:parallel_jaw"))
    for i in range(gc.n_grasp):
        a = np.asarray(T_object_flange(gc, i, jnp.float64(0.0)))
        b = np.asarray(T_object_flange(gc, i, jnp.float64(2 * math.pi)))
        np.testing.assert_allclose(a, b, atol=1e-12)  # rad → m: only the round-off of sin(2π)


def test_parallel_faces_whose_projections_only_touch_give_no_class() -> None:
    """A Z profile: the outer left face (z in [0, 10] mm) and the outer right face (z in [10, 20] mm)
    are parallel but their projections share only the line z = 10: a zero-area overlap, not a grasp."""
    from regrasp_jax.geometry.grasps import grasp_classes
    from regrasp_jax.geometry.mesh import object_from_mesh
    from regrasp_jax.geometry.parts import _extrude_xz
    from regrasp_jax.gripper import load_gripper

    mesh = _extrude_xz([(0, 0), (30, 0), (30, 10), (50, 10), (50, 20), (20, 20), (20, 10), (0, 10)], 30)
    geometry = object_from_mesh(mesh)
    gc = grasp_classes(geometry, load_gripper("builtin:parallel_jaw"))
    left = next(k for k, f in enumerate(geometry.facets) if f.normal[0] < -0.99 and f.offset < 1e-9)
    right = next(
        k for k, f in enumerate(geometry.facets) if f.normal[0] > 0.99 and abs(f.offset - 0.05) < 1e-9
    )
    pairs = {(p[1], m[1]) for p, m in gc.features}
    assert (left, right) not in pairs and (right, left) not in pairs
    assert gc.rejected["no-overlap"] >= 2  # that pair, in both orders
    assert gc.n_grasp > 0  # the part still has its real grasps


def test_placements_need_a_positive_margin() -> None:
    """Margin 0 (the centre of mass over a facet's rim) is never a placement: every kept facet has a
    positive margin even at min_margin = 0, and a facet whose margin is below min_margin is dropped."""
    import trimesh

    from regrasp_jax.geometry.mesh import object_from_mesh
    from regrasp_jax.geometry.placements import placement_classes

    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    placements = placement_classes(object_from_mesh(box), min_margin=0.0)
    assert placements.n_place == 6
    np.testing.assert_allclose(placements.stability_margin, 0.02, atol=1e-12)
    # right-angled tetrahedron: the centre of mass (a/4, a/4, a/4) projects strictly inside each face
    tet = trimesh.convex.convex_hull(
        0.04 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    )
    tp = placement_classes(object_from_mesh(tet), min_margin=0.0)
    assert tp.n_place == 4 and np.all(tp.stability_margin > 0)
    smallest = float(tp.stability_margin.min())
    assert placement_classes(object_from_mesh(tet), min_margin=smallest + 1e-9).n_place < 4
