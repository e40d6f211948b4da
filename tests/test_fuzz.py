"""Property tests (hypothesis) over random parts, rigid motions and table points.

Random parts are built without 3D booleans: extruded random rectilinear polygons (the 2D union of a few
axis-aligned rectangles on a 5 mm grid, so non-convex L, T, U and stair shapes), convex hulls of random
points, and plain boxes. Sizes keep clear of the gripper's thresholds: a 10 mm square face has exactly
the parallel jaw's ``min_contact_area`` (1 cm²), and whether it counts then depends on the last bit of a
rotation matrix (``Rotation.from_quat([0, 0, 1, 1])`` scales by 1 − 2·10⁻¹⁶ and a 10 mm cube loses
all six classes), so faces here are at least 12 or 15 mm wide.

Budgets (examples per property, sized for CI on 2 cores; ``deadline=None`` everywhere, because the
first example of a pipeline property pays the JIT compilation):

==============================================================  ========
property                                                        examples
==============================================================  ========
random meshes load to classes or one RegraspInputError (no crash)      40
grasp- and placement-class counts invariant under the mesh's frame    25
pipeline on random parts: a result or RegraspInputError; plans verify   2
minimum regrasp count invariant under a rigid move of the whole cell    2
random table points: a result or RegraspInputError; plans verify        2
==============================================================  ========

The rigid-move property also solves the unmoved task once (its reference count). Found by the
class-count property: a zero-area contact region that is only points (a MultiPoint) crashed
``grasps._candidate_points`` with shapely's TypeError (fixed; regression in test_edge_cases.py); and
box-union prisms lost or gained classes under a turn of the mesh (8 vs 10, 8 vs 6), because the grasp
points tried and the surveyed ϑ were laid out from the object's x axis, so a class usable over a few
degrees of ϑ was seen in one frame only (fixed: both come from the contact region's own frame;
regression with the reduced L-shaped prism in test_grasps.py).

The rigid move of the cell is a yaw about z by a multiple of 90° and a translation with dz ≥ 0: the
task format gives the table no yaw (its footprint is axis-aligned, ``table.size`` in world x and y),
so only quarter turns move it rigidly (its size swaps at 90° and 270°); and the table reaches down to the
floor z = 0, so lowering the cell would shorten it. The yaw is also a whole number of phi grid steps
(the map samples phi at 2πb/n_phi in the world frame), so both maps sample the same relative poses.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import shapely
import trimesh
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from regrasp_jax.errors import RegraspInputError
from regrasp_jax.geometry.grasps import grasp_classes
from regrasp_jax.geometry.mesh import mesh_stl_bytes, object_from_mesh
from regrasp_jax.geometry.placements import placement_classes
from regrasp_jax.gripper import load_gripper
from regrasp_jax.planning.plan import verify_plan
from regrasp_jax.task import load_task, task_from_dict

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"
RES = 12  # n_theta = n_phi of pipeline-level properties: 30° steps, a quarter turn is 3 steps
GEOMETRY_SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
PIPELINE_SETTINGS = settings(
    deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], derandomize=True
)

# ------------------------------------------------------------------------------------ random parts

GRID = 0.005  # m


@st.composite
def rectilinear_prisms(draw) -> trimesh.Trimesh:
    """An extruded union of 1–4 axis-aligned rectangles (connected), 15–60 mm, height 15–40 mm."""
    n = draw(st.integers(1, 4))
    rects = []
    for _ in range(n):
        x0, y0 = draw(st.integers(0, 8)), draw(st.integers(0, 8))
        w, h = draw(st.integers(3, 6)), draw(st.integers(3, 6))
        rects.append(shapely.box(x0 * GRID, y0 * GRID, (x0 + w) * GRID, (y0 + h) * GRID))
    poly = shapely.union_all(rects)
    assume(isinstance(poly, shapely.Polygon))  # connected (a MultiPolygon is two parts)
    height = draw(st.integers(3, 8)) * GRID
    return trimesh.creation.extrude_polygon(poly, height)


@st.composite
def random_hulls(draw) -> trimesh.Trimesh:
    """The convex hull of 5–16 random points in a 20–60 mm box."""
    n = draw(st.integers(5, 16))
    size = np.array(draw(st.lists(st.floats(0.02, 0.06), min_size=3, max_size=3)))
    unit = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=3 * n, max_size=3 * n))).reshape(n, 3)
    return trimesh.convex.convex_hull(unit * size)


@st.composite
def boxes(draw) -> trimesh.Trimesh:
    """An axis-aligned box with edges 12–70 mm."""
    return trimesh.creation.box(extents=draw(st.lists(st.floats(0.012, 0.07), min_size=3, max_size=3)))


meshes = st.one_of(rectilinear_prisms(), random_hulls(), boxes())


@st.composite
def rigid_transforms(draw) -> np.ndarray:
    q = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)))
    assume(np.linalg.norm(q) > 0.1)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q).as_matrix()
    T[:3, 3] = draw(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
    return T


_GRIPPER = load_gripper("builtin:parallel_jaw")


def _classes(mesh: trimesh.Trimesh) -> tuple[int, int]:
    geometry = object_from_mesh(mesh)
    return grasp_classes(geometry, _GRIPPER).n_grasp, placement_classes(geometry).n_place


# ------------------------------------------------------------------------------- geometry level


@settings(GEOMETRY_SETTINGS, max_examples=40)
@given(mesh=meshes)
def test_random_meshes_give_classes_or_one_input_error(mesh) -> None:
    try:
        n_grasp, n_place = _classes(mesh)
    except RegraspInputError as error:
        assert error.problem and "\n" not in str(error)
        return
    assert n_grasp >= 0 and n_place >= 1  # a closed solid rests on at least one hull facet


@settings(GEOMETRY_SETTINGS, max_examples=25)
@given(mesh=meshes, T=rigid_transforms())
def test_class_counts_are_invariant_under_the_mesh_frame(mesh, T) -> None:
    """Grasp- and placement-class counts, from one pair of class computations per example."""
    try:
        counts = _classes(mesh)
    except RegraspInputError:
        return
    moved = mesh.copy()
    moved.apply_transform(T)
    assert _classes(moved) == counts  # (n_grasp, n_place)


# ------------------------------------------------------------------------------- pipeline level


def _solve(task):
    from regrasp_jax.planning.pipeline import solve

    sol = solve(task, progress=False)
    return sol.prepared, sol.search, sol.plan, sol.checks


def _assert_verified(prep, plan) -> None:
    checks = verify_plan(plan, prep.model)
    assert checks and all(c.ok for c in checks), [c for c in checks if not c.ok]
    if plan.status == "solved":
        assert plan.regrasps == len(plan.placements) == len(plan.grasps) - 1


@settings(PIPELINE_SETTINGS, max_examples=2)
@given(mesh=rectilinear_prisms())
def test_pipeline_on_random_parts_gives_a_verified_result_or_an_input_error(mesh) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "part.stl"
        path.write_bytes(mesh_stl_bytes(mesh))
        data = {
            "object": str(path),
            "table": {"point": [0.55, 0.0, 0.35]},
            "resolution": {"theta": RES, "phi": RES},
            "start": {"grasp": {"class": 0, "theta_deg": 0}},
            "goal": {"grasp": {"class": 1, "theta_deg": [0, 180]}},
        }
        try:
            prep, _result, plan, _checks = _solve(task_from_dict(data, file=Path(folder) / "task.yaml"))
        except RegraspInputError as error:  # e.g. fewer than two grasp classes fit the gripper
            assert "grasp.class" in error.problem
            return
        _assert_verified(prep, plan)


def _moved_pose(spec, M: np.ndarray) -> list[list[float]]:
    from regrasp_jax.frames import pose_from_spec

    return (M @ pose_from_spec(spec, file="<test>", field="pose")).tolist()


def moved_task_dict(data: dict, yaw_deg: int, shift: np.ndarray) -> dict:
    """The task dict with every pose in the cell moved by Trans(shift)·Rz(yaw) (yaw a multiple of 90°)."""
    assert yaw_deg % 90 == 0
    M = np.eye(4)
    M[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    M[:3, 3] = shift
    out = yaml.safe_load(yaml.safe_dump(data))  # a deep copy
    out["robot_base"] = _moved_pose(data.get("robot_base") or np.eye(4).tolist(), M)
    table = out["table"]
    point = np.asarray(table["point"], dtype=float)
    table["point"] = (M[:3, :3] @ point + shift).tolist()
    center = np.asarray(table.get("center", point[:2]), dtype=float)
    table["center"] = (M[:2, :2] @ center + shift[:2]).tolist()
    size = list(table.get("size", [0.6, 0.6]))
    table["size"] = size[::-1] if (yaw_deg // 90) % 2 else size
    for side, key in (("start", "pick"), ("goal", "place")):
        situation = out[side].get(key)
        if situation is None:
            continue
        situation["T_world_object"] = _moved_pose(situation["T_world_object"], M)
        for item in situation.get("obstacles") or []:
            box = item["box"]
            spec = box.pop("T_world_box", None) or {k: box.pop(k) for k in ("xyz", "rpy_deg") if k in box}
            box["T_world_box"] = _moved_pose(spec, M)
    return out


def _base_task_dict() -> dict:
    data = yaml.safe_load((TASKS / "l_bracket_grasp.yaml").read_text())
    data["resolution"] = {"theta": RES, "phi": RES}
    data["table"]["center"] = [0.5, 0.05]  # off-centre, so a wrongly moved center would show
    return data


_BASE: dict = {}


def _base_regrasps() -> int:
    if "regrasps" not in _BASE:
        prep, _r, plan, _c = _solve(task_from_dict(_base_task_dict(), file=TASKS / "l_bracket_grasp.yaml"))
        _assert_verified(prep, plan)
        _BASE["regrasps"] = plan.regrasps if plan.status == "solved" else None
    return _BASE["regrasps"]


def test_moved_task_dict_moves_every_pose() -> None:
    data = {
        "robot_base": {"xyz": [0.1, 0, 0], "rpy_deg": [0, 0, 0]},
        "table": {"point": [0.5, 0.0, 0.3], "size": [0.4, 0.6]},
        "start": {
            "pick": {
                "T_world_object": {"xyz": [0.5, 0.2, 0.3], "rpy_deg": [0, 0, 0]},
                "obstacles": [{"box": {"size": [0.1, 0.1, 0.1], "xyz": [0.5, 0.2, 0.25]}}],
            }
        },
        "goal": {"grasp": {"class": 0}},
    }
    moved = moved_task_dict(data, 90, np.array([1.0, 2.0, 0.5]))
    np.testing.assert_allclose(np.array(moved["robot_base"])[:3, 3], [1.0, 2.1, 0.5], atol=1e-12)
    np.testing.assert_allclose(moved["table"]["point"], [1.0, 2.5, 0.8], atol=1e-12)
    np.testing.assert_allclose(moved["table"]["center"], [1.0, 2.5], atol=1e-12)
    assert moved["table"]["size"] == [0.6, 0.4]
    pick = moved["start"]["pick"]
    np.testing.assert_allclose(np.array(pick["T_world_object"])[:3, 3], [0.8, 2.5, 0.8], atol=1e-12)
    np.testing.assert_allclose(np.array(pick["obstacles"][0]["box"]["T_world_box"])[:3, 3], [0.8, 2.5, 0.75])


@settings(PIPELINE_SETTINGS, max_examples=2)
@given(
    quarter_turns=st.integers(1, 3),
    dx=st.floats(-2.0, 2.0),
    dy=st.floats(-2.0, 2.0),
    dz=st.floats(0.0, 0.3),
)
def test_min_regrasps_invariant_under_a_rigid_move_of_the_cell(quarter_turns, dx, dy, dz) -> None:
    expected = _base_regrasps()
    data = moved_task_dict(_base_task_dict(), 90 * quarter_turns, np.array([dx, dy, dz]))
    prep, _r, plan, _c = _solve(task_from_dict(data, file=TASKS / "l_bracket_grasp.yaml"))
    _assert_verified(prep, plan)
    assert (plan.regrasps if plan.status == "solved" else None) == expected


@settings(PIPELINE_SETTINGS, max_examples=2)
@given(x=st.floats(0.2, 0.8), y=st.floats(-0.5, 0.5), z=st.floats(0.05, 0.9))
def test_random_table_points_give_a_verified_result_or_an_input_error(x, y, z) -> None:
    task = load_task(TASKS / "l_bracket_grasp.yaml", resolution=(RES, RES))
    try:
        prep, _r, plan, _c = _solve(task.with_overrides(table_point=[x, y, z]))
    except RegraspInputError as error:
        pytest.fail(f"a table point on the table is legal input: {error}")
    _assert_verified(prep, plan)
    if plan.status != "solved":
        assert plan.diagnosis
    assert math.isfinite(prep.fmap.grid.mean())
