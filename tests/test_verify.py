"""The plan verifier trusts nothing of the planner: it imports none of it, and it measures the grasp on the part.

* its imports (module- and function-level, read with ``ast``) reach no planner module;
* on hand-built grasps of a box: a good grasp passes; pads 2 mm off the faces, a wrong width, a pad
  over too small an area, a finger or the palm pushed into the part each fail the check that names it;
* the box–triangle and box-depth geometry against brute force;
* a bug injected into ``geometry/grasps.py`` (the class widths 4 mm too wide: each pad 2 mm off its
  face, which the planner's own tests cannot see) makes ``solve`` fail verification, naming the pads.
"""

from __future__ import annotations

import ast
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from regrasp_jax.geometry.mesh import mesh_stl_bytes
from regrasp_jax.gripper import load_gripper
from regrasp_jax.verify.checks import VerificationError, penetration_depth, triangles_overlap_box
from regrasp_jax.verify.plan_checks import PlanChecker
from regrasp_jax.verify.scene import hand_from_dict, part_from_bytes

REPO = Path(__file__).resolve().parent.parent
VERIFY = REPO / "regrasp_jax" / "verify"
TASKS = REPO / "regrasp_jax" / "data" / "tasks"

# --------------------------------------------------------------------------------------------------
# Independence: what the verifier's source imports


ALLOWED_PACKAGE_MODULES = {"regrasp_jax.tolerances", "regrasp_jax.errors", "regrasp_jax.frames"}
ALLOWED_THIRD_PARTY = {"numpy", "trimesh", "shapely", "defusedxml", "yaml", "fcl"}


def imported_modules(path: Path, package: str) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in a file, at any depth (functions, branches, TYPE_CHECKING).

    ``from a import b`` counts as ``a`` and as ``a.b`` (b may be a module); relative imports are resolved
    against ``package``; ``importlib.import_module(...)`` and ``__import__(...)`` count as ``<dynamic>``.
    """
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{alias.name}") for alias in node.names if alias.name != "*"]
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__"):
                out.append((node.lineno, "<dynamic>"))
    return out


def forbidden_imports(folder: Path, package: str) -> list[str]:
    """``file:line: module`` for every import of ``folder``'s files outside the verifier's allowed set."""
    bad = []
    for path in sorted(folder.rglob("*.py")):
        for line, mod in sorted(imported_modules(path, package)):
            top = mod.split(".")[0]
            if mod == "<dynamic>":
                ok = False
            elif top == "regrasp_jax":
                ok = (
                    mod == "regrasp_jax"
                    or mod.startswith(package + ".")
                    or mod == package
                    or any(mod == m or mod.startswith(m + ".") for m in ALLOWED_PACKAGE_MODULES)
                )
            else:
                ok = top in ALLOWED_THIRD_PARTY or top in sys.stdlib_module_names or top == "__future__"
            if not ok:
                bad.append(f"{path.name}:{line}: {mod}")
    return bad


def test_the_verifier_imports_nothing_of_the_planner() -> None:
    assert sorted(p.name for p in VERIFY.glob("*.py")) >= ["__init__.py", "checks.py"]
    assert forbidden_imports(VERIFY, "regrasp_jax.verify") == []


def test_the_import_walk_catches_every_way_in(tmp_path) -> None:
    folder = tmp_path / "verify"
    folder.mkdir()
    (folder / "a.py").write_text(
        "import numpy\n"
        "from regrasp_jax.tolerances import CONTACT_TOL\n"
        "from . import b\n"
        "def f():\n"
        "    from regrasp_jax.geometry.grasps import T_object_flange\n"
        "    from ..planning import plan\n"
        "    from regrasp_jax import maps\n"
        "    import regrasp_jax.kinematics.robot\n"
        "    import importlib; importlib.import_module('regrasp_jax.geometry.placements')\n"
        "    import jax\n"
    )
    (folder / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..maps import grid\n"
    )
    bad = forbidden_imports(folder, "regrasp_jax.verify")
    assert bad == [
        "a.py:5: regrasp_jax.geometry.grasps",
        "a.py:5: regrasp_jax.geometry.grasps.T_object_flange",
        "a.py:6: regrasp_jax.planning",
        "a.py:6: regrasp_jax.planning.plan",
        "a.py:7: regrasp_jax.maps",
        "a.py:8: regrasp_jax.kinematics.robot",
        "a.py:9: <dynamic>",
        "a.py:10: jax",
        "b.py:3: regrasp_jax.maps",
        "b.py:3: regrasp_jax.maps.grid",
    ]


# --------------------------------------------------------------------------------------------------
# Hand-built grasps of boxes (no planner: the verifier's grasp checks alone)


HAND = hand_from_dict(load_gripper("builtin:parallel_jaw").to_dict())
K = np.array([0.0, 1.0, 0.0])  # closing axis: across the box's y faces
I = np.array([0.0, 0.0, -1.0])  # the fingers point down, the palm is above the part
THETA = np.pi / 2  # u = x, v = k × u = −z: i = −z is ϑ = 90° (docs/outputs.md, grasp classes)


def box_part(extents):
    return part_from_bytes(mesh_stl_bytes(trimesh.creation.box(extents=extents)), "stl", 1.0)


def grasp(C, width, kind="face-face") -> dict:
    T_object_hand = np.eye(4)
    T_object_hand[:3, 0], T_object_hand[:3, 1], T_object_hand[:3, 2] = I, np.cross(K, I), K
    T_object_hand[:3, 3] = C
    T = T_object_hand @ np.linalg.inv(HAND.T_flange_hand)
    return {"class": 0, "kind": kind, "theta": THETA, "width": width, "T_object_flange": T.tolist()}


def failed(part, g) -> dict[str, str]:
    checks = PlanChecker(part, HAND, None, np.eye(4), None).grasp_checks("g", g)
    return {c.name.removeprefix("g: "): c.detail for c in checks if not c.ok}


CUBE = [0.04, 0.04, 0.04]
GOOD = (
    np.array([0.0, 0.0, 0.005]),
    0.04,
)  # grasp point 5 mm above the centre; the pads cover 25 mm of height


def test_a_grasp_on_two_faces_passes_every_check() -> None:
    checks = PlanChecker(box_part(CUBE), HAND, None, np.eye(4), None).grasp_checks("g", grasp(*GOOD))
    assert [c.name for c in checks] == [
        "g: class pose",
        "g: finger+ touches the part",
        "g: finger- touches the part",
        "g: width",
        "g: closing axis",
        "g: pad area",
        "g: hand vs part",
    ]
    assert all(c.ok for c in checks), [c for c in checks if not c.ok]
    area = next(c for c in checks if c.name == "g: pad area").detail
    assert "finger+ 5.250 cm², finger- 5.250 cm²" in area  # 25 mm of height × the 21 mm pad


def test_pads_2mm_off_the_faces_do_not_touch() -> None:
    C, w = GOOD
    bad = failed(box_part(CUBE), grasp(C + 0.002 * K, w))  # finger+ 2 mm off its face, finger- 2 mm in
    assert "2.000 mm in front of the pad face" in bad["finger+ touches the part"]
    assert bad["finger+ touches the part"].startswith("the finger+ pad does not touch the part")
    assert "2.000 mm behind the pad face" in bad["finger- touches the part"]
    assert bad["hand vs part"].startswith("finger- sits 2.000 mm deep in the part")
    both_off = failed(box_part(CUBE), grasp(C, w + 0.004))  # the jaw 4 mm too wide: both pads 2 mm off
    assert {"finger+ touches the part", "finger- touches the part", "width"} <= set(both_off)
    assert "hand vs part" not in both_off


def test_a_wrong_width_fails_the_width_check_alone() -> None:
    C, w = GOOD
    bad = failed(box_part(CUBE), grasp(C, w + 0.0008))  # each pad 0.4 mm off: touching, but not 40 mm apart
    assert list(bad) == ["width"]
    assert "width 40.800 mm, the part between the contacts 40.000 mm" in bad["width"]


def test_a_pad_over_too_small_an_area_fails_the_area_check_alone() -> None:
    C, w = GOOD
    bad = failed(box_part([0.003, 0.04, 0.04]), grasp(C, w))  # a 3 mm thin plate: 3 mm × 25 mm under each pad
    assert list(bad) == ["pad area"]
    assert "finger+ 0.750 cm², finger- 0.750 cm²" in bad["pad area"]


def test_a_finger_or_the_palm_pushed_into_the_part_fails_the_penetration_check() -> None:
    C, w = GOOD
    squeezed = failed(box_part(CUBE), grasp(C, w - 0.004))  # both fingers 2 mm into their faces
    assert squeezed["hand vs part"].endswith("sits 2.000 mm deep in the part (allowed 0.50 mm)")
    pushed = failed(box_part(CUBE), grasp(C + 0.032 * I, w))  # the palm comes down 2 mm into the top face
    assert pushed["hand vs part"].startswith("palm sits 2.000 mm deep")
    grazing = failed(box_part(CUBE), grasp(C + 0.0304 * I, w))  # 0.4 mm in: within the contact tolerance
    assert "hand vs part" not in grazing


def test_a_pose_that_is_not_the_class_frame_at_theta_fails() -> None:
    g = grasp(*GOOD)
    g["theta"] = THETA + 0.01
    assert list(failed(box_part(CUBE), g)) == ["class pose"]
    skew = grasp(*GOOD)
    skew["T_object_flange"][0][0] *= 1.01  # not a rotation
    assert failed(box_part(CUBE), skew)["class pose"].startswith("T_object_flange is not a rigid transform")


# --------------------------------------------------------------------------------------------------
# Geometry against brute force


def test_box_triangle_overlap_agrees_with_dense_samples() -> None:
    rng = np.random.default_rng(3)
    T = np.eye(4)
    T[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0] * np.array([1.0, 1.0, 1.0])
    if np.linalg.det(T[:3, :3]) < 0:
        T[:3, 0] *= -1
    half = np.array([0.3, 0.5, 0.8])
    tri = rng.uniform(-1.5, 1.5, size=(4000, 3, 3))
    sat = triangles_overlap_box(tri, T, half)
    a, b = np.meshgrid(np.linspace(0, 1, 41), np.linspace(0, 1, 41))
    keep = (a + b) <= 1
    w = np.stack([1 - a[keep] - b[keep], a[keep], b[keep]], axis=1)  # barycentric samples
    pts = np.einsum("sk,mkj->msj", w, tri)
    local = (pts - T[:3, 3]) @ T[:3, :3]
    sampled = np.all(np.abs(local) < half, axis=2).any(axis=1)
    assert np.all(sat[sampled])  # a sample inside the box: the test must see the overlap
    assert 0.2 < sat.mean() < 0.9
    # the sample-free cases: a triangle through the box with every vertex outside, and one just apart
    through = np.array([[[-5.0, -5.0, 0.1], [5.0, -5.0, 0.1], [0.0, 5.0, 0.1]]])
    assert triangles_overlap_box(through, np.eye(4), half)[0]
    apart = through + np.array([0.0, 0.0, 0.8 - 0.1 + 1e-6])
    assert not triangles_overlap_box(apart, np.eye(4), half)[0]


def test_penetration_depth_of_boxes_in_a_cube() -> None:
    cube = box_part(CUBE)
    half = np.full(3, 0.005)

    def depth(center) -> float:
        T = np.eye(4)
        T[:3, 3] = center
        return penetration_depth(cube.triangles, cube.contains, T, half, 5e-4)

    assert depth([0.0, 0.0, 0.022]) == pytest.approx(0.003, abs=1e-9)  # 3 mm through the top face
    assert depth([0.0, 0.0, 0.0]) == pytest.approx(0.005)  # wholly inside: its largest half extent
    assert depth([0.0, 0.0, 0.0247]) == 0.0  # 0.3 mm in: within the allowance
    assert depth([0.0, 0.0, 0.03]) == 0.0  # outside


# --------------------------------------------------------------------------------------------------
# A bug in grasps.py, through the whole pipeline


def test_pads_off_the_faces_from_a_bug_in_grasps_py_fail_verification(monkeypatch) -> None:
    """The classes' jaw widths 4 mm too wide: each pad 2 mm off its face, every grasp of every plan.

    The planner's own tests cannot see it (the fingers clear the part, the pad area is computed in the
    class's plane), and a verifier that took the width or the pose from ``grasps.py`` would pass it.
    """
    import regrasp_jax.model as model_module
    from regrasp_jax.geometry import grasps
    from regrasp_jax.planning.pipeline import solve
    from regrasp_jax.task import load_task

    true_classes = grasps.grasp_classes

    def too_wide(*args, **kwargs):
        gc = true_classes(*args, **kwargs)
        return dataclasses.replace(gc, widths=gc.widths + 0.004)

    for module in (grasps, model_module):  # the model module holds its own name for the function
        if hasattr(module, "grasp_classes"):
            monkeypatch.setattr(module, "grasp_classes", too_wide)
    task = load_task(TASKS / "l_bracket_grasp.yaml").with_overrides(resolution=(24, 24))
    with pytest.raises(VerificationError, match="no candidate plan verified") as caught:
        solve(task, progress=False)
    message = str(caught.value)
    assert "grasp 0: finger+ touches the part: the finger+ pad does not touch the part" in message
    assert "2.000 mm in front of the pad face" in message
    assert "grasp 0: width" in message


# --------------------------------------------------------------------------------------------------
# The verifier's box gap against fcl


SAT_TOL = 1e-9  # m: a gap this close to 0 is a touching pair, whose verdict is round-off


def _random_pose(rng: np.random.Generator, spread: float) -> np.ndarray:
    q = rng.normal(size=4)
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
    T[:3, 3] = rng.uniform(-spread, spread, size=3)
    return T


def test_box_separation_is_positive_exactly_where_fcl_finds_no_contact():
    """Random box pairs (half extents 1–30 cm, centres within 40 cm): the gap's sign is fcl's verdict,
    and a positive gap never exceeds fcl's distance (a separating axis bounds the distance from below)."""
    import fcl

    from regrasp_jax.verify.checks import box_separation

    rng = np.random.default_rng(7)
    signs = []
    for _ in range(300):
        T_a, T_b = _random_pose(rng, 0.2), _random_pose(rng, 0.2)
        half_a, half_b = rng.uniform(0.01, 0.3, size=3), rng.uniform(0.01, 0.3, size=3)
        if rng.uniform() < 0.2:  # axis-aligned pairs: the parallel-edge axes are dropped
            T_b[:3, :3] = T_a[:3, :3]
        gap = box_separation(T_a, half_a, T_b, half_b)
        objs = [
            fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform(T[:3, :3], T[:3, 3]))
            for T, h in ((T_a, half_a), (T_b, half_b))
        ]
        result = fcl.DistanceResult()
        distance = fcl.distance(objs[0], objs[1], fcl.DistanceRequest(), result)
        contact = fcl.collide(objs[0], objs[1], fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        if abs(gap) > SAT_TOL:
            assert (gap > 0) == (not contact), (gap, distance)
        if gap > 0:
            assert gap <= distance + 1e-9
        signs.append(gap > 0)
    assert 0.2 < np.mean(signs) < 0.8  # both verdicts are exercised
