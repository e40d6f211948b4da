"""Built-in demo parts, sized for an 80 mm parallel-jaw gripper on a PUMA 560 (metres).

Each part is a prism: a shapely profile extruded with ``trimesh.creation.extrude_polygon`` (no
booleans, so the result is watertight and the same on every run). Addressed as ``builtin:<name>``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh
from shapely.geometry import Polygon

from regrasp_jax.errors import RegraspInputError

MM = 1e-3

# Rotation taking the extrusion axis (+z of the profile) to −y, with profile x → x and profile y → z:
# profiles are then drawn in the part's xz plane, as a side view, and extruded along y.
_PROFILE_XZ_TO_Y = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def _extrude_xz(
    profile_mm: list[tuple[float, float]], depth_mm: float, center_y: bool = True
) -> trimesh.Trimesh:
    """Extrude an xz side-view profile (mm) along y by ``depth_mm``; y centred on 0 when asked."""
    polygon = Polygon([(x * MM, z * MM) for x, z in profile_mm])
    mesh = trimesh.creation.extrude_polygon(polygon, depth_mm * MM)
    mesh.apply_transform(_PROFILE_XZ_TO_Y)
    if center_y:
        mesh.apply_translation([0.0, depth_mm * MM / 2.0, 0.0])
    return _finish(mesh)


def _finish(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh.merge_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def l_bracket() -> trimesh.Trimesh:
    """The L-bracket of the paper's Figure 1: a 60×40×10 mm base and a 10×40×60 mm upright.

    Object frame at the outer corner of the bend: base along +x, upright along +z, y centred.
    """
    return _extrude_xz([(0, 0), (60, 0), (60, 10), (10, 10), (10, 60), (0, 60)], 40)


def t_part() -> trimesh.Trimesh:
    """A T: a 60×30×10 mm bar on a 10 mm thick, 50 mm tall stem (side view in xz), frame at the stem's foot."""
    return _extrude_xz([(-5, 0), (5, 0), (5, 50), (30, 50), (30, 60), (-30, 60), (-30, 50), (-5, 50)], 30)


def u_channel() -> trimesh.Trimesh:
    """A U-channel: 50 mm wide, 40 mm tall, 50 mm long, a 12 mm slot between 19 mm walls (non-convex).

    The slot is narrower than a 13 mm finger, so no grasp may put a finger inside it: the part tests
    that grasp classes respect the object's concavities. Object frame at the centre of the bottom face.
    """
    return _extrude_xz([(-25, 0), (25, 0), (25, 40), (6, 40), (6, 12), (-6, 12), (-6, 40), (-25, 40)], 50)


def wedge() -> trimesh.Trimesh:
    """A triangular prism: base 50 mm, apex 30 mm above it, 40 mm long.

    The apex ridge is parallel to the base face, so the part has face+edge grasps 30 mm wide.
    Object frame at the base's corner below the steep face.
    """
    return _extrude_xz([(0, 0), (50, 0), (15, 30)], 40)


def hex_prism() -> trimesh.Trimesh:
    """A hexagonal prism 30 mm across flats, 40 mm tall (axis z), frame at the centre of its base."""
    r = 15.0 / np.cos(np.pi / 6.0)
    angles = np.pi / 6.0 + np.arange(6) * np.pi / 3.0
    polygon = Polygon(np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1) * MM)
    return _finish(trimesh.creation.extrude_polygon(polygon, 40 * MM))


def cube() -> trimesh.Trimesh:
    """A 40 mm cube centred on the origin (a reference for tests)."""
    return _finish(trimesh.creation.box(extents=(40 * MM, 40 * MM, 40 * MM)))


BUILTIN_PARTS: dict[str, Callable[[], trimesh.Trimesh]] = {
    "l_bracket": l_bracket,
    "t_part": t_part,
    "u_channel": u_channel,
    "wedge": wedge,
    "hex_prism": hex_prism,
    "cube": cube,
}


def builtin_part(name: str) -> trimesh.Trimesh:
    """A fresh copy of the built-in part ``name`` (m, object frame); unknown names are refused."""
    try:
        make = BUILTIN_PARTS[name]
    except KeyError:
        raise RegraspInputError(
            f"unknown built-in part {name!r}",
            file=f"builtin:{name}",
            fix=f"use one of: {', '.join('builtin:' + n for n in BUILTIN_PARTS)}",
        ) from None
    return make()
