"""The UR5e's and the Panda's description packages through the map: 12 x 12 maps of their demo tasks
(scripts/tasks/ur5e_demo.yaml, panda_demo.yaml) on the package (its URDF's path, ``package://`` meshes
found above it) against the same map on the primitive file.

The package's capsules are fitted to meshes that enclose the primitive file's cylinders (read as
capsules), so each contains one of them and reaches at most ``reach`` beyond it (measured here: the
capsules' endpoints against the cylinders' axes, read from the primitive URDF with ElementTree, plus
the growth of the radius). An arm-table or arm-part gap of the package is then at least the primitive's
minus ``reach``, and its kinematics are the primitive's to the 5 decimals it is rounded to. So the maps
may differ only at cells the primitive map accepts (or rejects for the part only) and the package
rejects for the arm, and there the primitive's arm margins (`maps.reference.cell_margins`) of every
valid IK candidate are at most ``reach``: the faceted meshes' margin, 1.5 mm at most.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import trimesh
import yaml

from regrasp_jax.kinematics.collision import point_segment_distance
from regrasp_jax.maps.driver import cell_margins
from regrasp_jax.maps.grid import compute_map
from regrasp_jax.maps.types import ARM_PART, ARM_TABLE, layout_of, map_model
from regrasp_jax.model import load_model
from regrasp_jax.resources import BUILTIN_ROBOTS, robots_dir, tasks_dir
from regrasp_jax.task import task_from_dict

N = 12  # map resolution (ϑ and φ)
# m: the most a package capsule may reach beyond its cylinder: 32 facets around, circumscribed
# (robots/README.md: no vertex more than 1 % of the radius out), on radii up to 0.09 m, and the fit's
# segment through the facets' vertices rather than on the cylinder's axis (measured 1.23 mm for the
# UR5e, 1.46 mm for the Panda)
REACH_BOUND = 2e-3
PANDA_IK_SAMPLES = 2  # q7 samples per pose: K = 16 candidates, a small map (the demo task has 16)
# fraction of the cells that may differ (measured 84 of 7200 for the UR5e, 59 of 7200 for the Panda; the
# primitive map's arm margins there, in float32, at most 2e-7 m: a capsule exactly the clearance from the
# table, e.g. the flange's housing with the part grasped low)
DIFFER_AT_MOST = 0.02


def _primitive_capsules(name: str) -> dict[str, list[tuple[np.ndarray, np.ndarray, float]]]:
    """Each link's cylinders as capsules (a, b, r) in the link frame, read from the primitive URDF."""
    out: dict[str, list[tuple[np.ndarray, np.ndarray, float]]] = {}
    for link in ET.parse(robots_dir() / f"{name}.urdf").getroot().iter("link"):
        for col in link.findall("collision"):
            c = col.find("geometry/cylinder")
            assert c is not None  # the primitive files have cylinders only
            o = col.find("origin")
            T = trimesh.transformations.euler_matrix(*[float(v) for v in o.get("rpy").split()], axes="sxyz")
            T[:3, 3] = [float(v) for v in o.get("xyz").split()]
            half = 0.5 * float(c.get("length"))
            a, b = (T[:3, :3] @ np.array([0.0, 0.0, s * half]) + T[:3, 3] for s in (-1.0, 1.0))
            out.setdefault(str(link.get("name")), []).append((a, b, float(c.get("radius"))))
    return out


def reach(robot, name: str) -> float:
    """m: how far the robot's capsules reach beyond the primitive URDF's cylinders, at most: per capsule,
    its endpoints' distance from the nearest cylinder axis of its link plus its radius over the
    cylinder's (a capsule whose segment is within e of a segment lies within e of it everywhere)."""
    cylinders = _primitive_capsules(name)
    worst = 0.0
    for link, a, b, r in zip(
        robot.capsule_links, robot.capsule_link_a, robot.capsule_link_b, robot.capsule_radii, strict=True
    ):
        ends = np.stack([a, b])
        worst = max(
            worst,
            min(
                float(point_segment_distance(ends, pa, pb).max()) + float(r) - pr
                for pa, pb, pr in cylinders[link]
            ),
        )
    return worst


@pytest.fixture(scope="module", params=["ur5e", "panda"])
def maps(request, tmp_path_factory):
    """(name, primitive (model, map model, layout, map), package (the same)) of one demo task at N x N."""
    cache = tmp_path_factory.mktemp("cache")
    out = []
    # the package by its URDF's path, as a user gives it (package:// found above it)
    package = robots_dir() / BUILTIN_ROBOTS[f"{request.param}_mesh"]
    for robot in (f"builtin:{request.param}", str(package)):
        data = yaml.safe_load((tasks_dir() / f"{request.param}_demo.yaml").read_text())
        data["robot"] = robot
        data["ik_samples"] = PANDA_IK_SAMPLES  # ignored for the 6-joint UR5e
        task = task_from_dict(data, base_dir=tasks_dir()).with_overrides(resolution=(N, N))
        model = load_model(task, cache_dir=cache)
        mm, layout = map_model(model), layout_of(model)
        out.append((model, mm, layout, compute_map(mm, layout, N, N, progress=False)))
    return request.param, out[0], out[1]


def test_the_package_map_differs_only_where_the_meshes_margin_says(maps) -> None:
    name, (p_model, p_mm, p_layout, p_map), (m_model, _m_mm, _m_layout, m_map) = maps
    delta = reach(m_model.robot, name)
    assert 0.0 < delta <= REACH_BOUND, delta
    # the primitive's own capsules are its cylinders exactly: the reference measures itself at 0
    assert reach(p_model.robot, name) == pytest.approx(0.0, abs=1e-12)
    a, b = np.asarray(p_map.rejected_by), np.asarray(m_map.rejected_by)
    assert (a == 0).any() and (b == 0).any()
    differ = np.argwhere(a != b)
    print(f"{name}: {len(differ)} of {a.size} cells differ, the meshes reach {delta * 1e3:.2f} mm further")
    assert len(differ) <= DIFFER_AT_MOST * a.size
    worst = 0.0
    for cell in differ:
        i, j, t, f = (int(x) for x in cell)
        was, now = int(a[i, j, t, f]), int(b[i, j, t, f])
        # the package rejects for the arm where the primitive accepts, or rejects for the part what the
        # primitive's arm cleared the table for
        assert (was, now) in ((0, ARM_TABLE), (0, ARM_PART), (ARM_PART, ARM_TABLE)), (cell, was, now)
        m = cell_margins(p_mm, p_layout, i, j, float(p_map.theta[t]), float(p_map.phi[f]))
        valid = np.asarray(m["ik"]) > 0
        table, part = np.asarray(m["arm_table"])[valid], np.asarray(m["arm_part"])[valid]
        # every valid candidate's margin that the package fails is at most delta on the primitive
        margin = table if now == ARM_TABLE else np.minimum(table, part)
        assert 0.0 < margin.max() <= delta, (cell, was, now, margin.max())
        worst = max(worst, float(margin.max()))
    print(f"{name}: the primitive's largest arm margin at a differing cell: {worst:.3g} m")
