"""PlacementClasses P_j: the stable resting facets of a part's convex hull, and ``T_world_object``.

A placement puts hull facet j on the table with H_j (the projection of the centre of mass on the
facet) at the table point H; only the rotation φ about the vertical remains (docs/outputs.md):
``T_world_object(j, φ) = Trans(H) · Rz(φ) · R_j · Trans(−H_j)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int
from shapely.geometry import Point

from regrasp_jax._typing import ArrayLike, Scalar
from regrasp_jax.frames import rot_z, rotation_between
from regrasp_jax.geometry.mesh import Facet, ObjectGeometry

_DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class PlacementClasses:
    """Static placement data (numpy, object frame), ordered by stability margin, then normal.

    Not a pytree: close over it in jitted code (it is constant model data).
    """

    normals: np.ndarray  # (n_place, 3) outward unit normals n_j of the support facets
    distances: np.ndarray  # (n_place,) m, centre of mass to the facet plane
    H_object: np.ndarray  # (n_place, 3) m, H_j: the centre of mass projected on facet j
    R_rest: np.ndarray  # (n_place, 3, 3) R_j: smallest rotation taking n_j to −z
    stability_margin: np.ndarray  # (n_place,) m, from H_j to the support polygon's boundary
    facets: tuple[Facet, ...]  # the hull facet of each class

    @property
    def n_place(self) -> int:
        """Number of placement classes."""
        return len(self.facets)


def placement_classes(geometry: ObjectGeometry, min_margin: float = 1e-3) -> PlacementClasses:
    """Stable placements of a part: hull facets on which the centre of mass projects ≥ ``min_margin`` inside.

    ``min_margin`` in m. Result arrays have a leading ``n_place`` axis.
    """
    C = np.asarray(geometry.center_of_mass, dtype=np.float64)
    rows: list[tuple[float, tuple[float, ...], Facet, float, np.ndarray]] = []
    for facet in geometry.hull_facets:
        distance = float(facet.offset - facet.normal @ C)
        H_object = C + distance * facet.normal
        h = Point(facet.to_2d(H_object[None, :])[0])
        if not facet.polygon.contains(h):
            continue
        margin = float(facet.polygon.boundary.distance(h))
        if margin < min_margin:
            continue
        rows.append((margin, tuple(np.round(facet.normal, 9).tolist()), facet, distance, H_object))
    # rounding the margin keeps the order stable under rigid motions of the mesh (round-off only)
    rows.sort(key=lambda r: (-round(r[0], 9), *r[1]))
    facets = tuple(r[2] for r in rows)
    normals = np.array([f.normal for f in facets]).reshape(-1, 3)
    return PlacementClasses(
        normals=normals,
        distances=np.array([r[3] for r in rows], dtype=np.float64),
        H_object=np.array([r[4] for r in rows], dtype=np.float64).reshape(-1, 3),
        R_rest=np.array([rotation_between(n, _DOWN) for n in normals]).reshape(-1, 3, 3),
        stability_margin=np.array([r[0] for r in rows], dtype=np.float64),
        facets=facets,
    )


def T_world_object(
    placements: PlacementClasses,
    j: Int[Array, ""] | int,
    phi: Scalar,
    table_point: Float[ArrayLike, "3"],
) -> Float[Array, "4 4"]:
    """Object pose on the table: ``Trans(H) · Rz(φ) · R_j · Trans(−H_j)`` (4, 4).

    ``j`` placement index (may be traced), ``phi`` rad about the vertical, ``table_point`` H (3,) m.
    Differentiable in ``phi`` and ``table_point``; vmap over any of the three.
    """
    R_rest = jnp.asarray(placements.R_rest)[j]
    H_object = jnp.asarray(placements.H_object)[j]
    H_world = jnp.asarray(table_point)
    R_world_object = rot_z(jnp.asarray(phi, dtype=R_rest.dtype)) @ R_rest
    p_world_object = H_world - R_world_object @ H_object
    top = jnp.concatenate([R_world_object, p_world_object[:, None]], axis=1)
    bottom = jnp.array([[0.0, 0.0, 0.0, 1.0]], dtype=top.dtype)
    return jnp.concatenate([top, bottom], axis=0)
