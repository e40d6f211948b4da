"""Where a finger pad meets the part, measured on the part's own triangles (numpy and shapely).

A pad is the face of a finger box that faces the other finger: the box face normal to ``hand_k`` on the
side of the grasp (docs/outputs.md: the pads lie on the plane through the grasp point normal to
``hand_k``, and ``finger+`` moves by +w/2 along it at opening w). The region *under the pad* is the
prism over the pad's rectangle, from the finger's back face on through the part. Every triangle of the
part is clipped to that prism; from the clipped pieces come

* the part's nearest point to the pad (signed: < 0 behind the pad face, inside the finger), which says
  whether the pad touches and, with the other pad's, the distance between the contacts along ``hand_k``;
* the contact: what of the part lies within the contact tolerance of the pad plane, under the pad;
* the contact area: the triangles that lie within the contact tolerance of the pad plane and face
  the pad, projected onto it and clipped by the pad rectangle (Tournassoud, Lozano-Pérez & Mazer 1987,
  "Grasp classes": the fingers' contact regions on the part's features).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from regrasp_jax.verify.scene import HandBox, Part

#: A triangle under a pad faces it when its outward normal is within 45° of the pad's (pointing back
#: at the pad): a steeper one is a side wall, whose strip within the tolerance is no contact area.
FACING = math.cos(math.radians(45.0))
#: One box axis of a finger is parallel to ``hand_k`` when their cosine is this close to ±1 (the
#: gripper file's own check of flat pads).
PARALLEL = 1.0 - 1e-6


@dataclass(frozen=True)
class Pad:
    """A finger's pad face in the part's frame: a rectangle pressing along ``normal``."""

    finger: str
    center: np.ndarray  # (3,) the middle of the pad face, m
    normal: np.ndarray  # (3,) unit, from the pad face towards the part (the pressing direction)
    e1: np.ndarray  # (3,) unit, the rectangle's first side
    e2: np.ndarray  # (3,) unit, its second side
    half: np.ndarray  # (2,) half lengths along e1, e2, m
    depth: float  # the finger's thickness behind the face along the normal, m

    def coords(self, x: np.ndarray) -> np.ndarray:
        """(..., 3) pad coordinates (along e1, along e2, s) of points x (..., 3): s > 0 in front of the pad."""
        d = np.asarray(x, dtype=np.float64) - self.center
        return np.stack([d @ self.e1, d @ self.e2, d @ self.normal], axis=-1)

    def rectangle(self) -> BaseGeometry:
        """The pad as a shapely rectangle in (e1, e2)."""
        return shapely.box(-self.half[0], -self.half[1], self.half[0], self.half[1])


def finger_pad(box: HandBox, T_object_flange: np.ndarray, hand_k: np.ndarray) -> Pad | str:
    """The pad of finger box ``box`` (flange frame, jaw at its opening) in the part's frame, or why it has none."""
    side = {"finger+": 1.0, "finger-": -1.0}[box.name]
    T = T_object_flange @ box.T_flange_box
    R, c = T[:3, :3], T[:3, 3]
    k = T_object_flange[:3, :3] @ hand_k
    towards = -side * k  # from finger+ the part lies along −k, from finger- along +k
    cos = R.T @ towards
    a = int(np.argmax(np.abs(cos)))
    if abs(cos[a]) < PARALLEL:
        return f"{box.name}: no box axis is parallel to hand_k (no flat pad)"
    normal = np.sign(cos[a]) * R[:, a]
    others = [b for b in range(3) if b != a]
    return Pad(
        box.name,
        c + box.half[a] * normal,
        normal,
        R[:, others[0]],
        R[:, others[1]],
        box.half[others],
        2.0 * float(box.half[a]),
    )


def _clip(poly: np.ndarray, axis: int, sign: float, bound: float) -> np.ndarray:
    """The part of a convex polygon (k, 3) where ``sign · coordinate[axis] ≤ bound`` (Sutherland–Hodgman)."""
    d = sign * poly[:, axis] - bound
    keep = d <= 0.0
    if keep.all() or not keep.any():
        return poly if keep.all() else poly[:0]
    out = []
    for a in range(len(poly)):
        b = (a + 1) % len(poly)
        if keep[a]:
            out.append(poly[a])
        if keep[a] != keep[b]:
            out.append(poly[a] + d[a] / (d[a] - d[b]) * (poly[b] - poly[a]))
    return np.array(out)


@dataclass(frozen=True)
class PadContact:
    """What lies under one pad (distances in m, area in m², geometry in the pad's (e1, e2))."""

    nearest: (
        float | None
    )  # signed distance from the pad face to the part's nearest point under it; None: nothing under it
    contact: BaseGeometry  # the part within the tolerance of the pad plane, under the pad
    area: float  # of the triangles within the tolerance of the pad plane that face the pad, under it


def pad_contact(part: Part, pad: Pad, tol: float) -> PadContact:
    """Clip the part's triangles to the prism under ``pad`` and measure the contact (see the module doc)."""
    local = pad.coords(part.vertices)[part.faces]  # (m, 3 vertices, 3)
    h1, h2 = pad.half
    under = (
        (local[..., 0].min(axis=1) <= h1)
        & (local[..., 0].max(axis=1) >= -h1)
        & (local[..., 1].min(axis=1) <= h2)
        & (local[..., 1].max(axis=1) >= -h2)
        & (local[..., 2].max(axis=1) >= -pad.depth)
    )
    nearest: float | None = None
    pieces = []
    for t in np.flatnonzero(under):
        poly = local[t]
        for axis, sign, bound in (
            (0, 1.0, h1),
            (0, -1.0, h1),
            (1, 1.0, h2),
            (1, -1.0, h2),
            (2, -1.0, pad.depth),
        ):
            poly = _clip(poly, axis, sign, bound)
            if len(poly) == 0:
                break
        if len(poly) == 0:
            continue
        lo = float(poly[:, 2].min())
        nearest = lo if nearest is None else min(nearest, lo)
        band = _clip(_clip(poly, 2, 1.0, tol), 2, -1.0, tol)
        if len(band):
            pieces.append(shapely.MultiPoint(band[:, :2]).convex_hull)
    contact = shapely.union_all(pieces) if pieces else shapely.GeometryCollection()
    flat = under & np.all(np.abs(local[..., 2]) <= tol, axis=1) & (part.normals @ -pad.normal >= FACING)
    area = 0.0
    if flat.any():
        xy = local[flat][..., :2]
        polys = shapely.polygons(np.concatenate([xy, xy[:, :1]], axis=1))
        area = float(shapely.union_all(polys[shapely.area(polys) > 0]).intersection(pad.rectangle()).area)
    return PadContact(nearest, contact, area)
