"""The JSON reports of the CLI (formats in docs/outputs.md), built from a ``Model``."""

from __future__ import annotations

from typing import Any

import numpy as np

from regrasp_jax.model import Model

INSPECT_SCHEMA = "regrasp-inspect/1"


def _floats(a: np.ndarray) -> list:
    return (np.asarray(a, dtype=np.float64) + 0.0).tolist()  # + 0.0: no "-0.0" in the JSON


def inspect_report(model: Model) -> dict[str, Any]:
    """The ``regrasp-inspect/1`` object: part, gripper, task, grasp and placement classes."""
    geo, gc, pc = model.geometry, model.grasps, model.placements
    return {
        "schema": INSPECT_SCHEMA,
        "object": {
            "volume": float(geo.volume),
            "center_of_mass": _floats(geo.center_of_mass),
            "extents": _floats(geo.extents),
            "watertight": bool(geo.mesh.is_watertight),
        },
        "gripper": model.gripper.to_dict(),
        "task": model.resolved_task(),
        "grasps": [
            {
                "class": k,
                "kind": gc.kinds[k],
                "normal": _floats(gc.normals[k]),
                "width": float(gc.widths[k]),
                "grasp_point": _floats(gc.grasp_points[k]),
                "contact_area": float(gc.max_contact_area[k]),
                "T_object_grasp": _floats(gc.T_object_grasp[k]),
            }
            for k in range(gc.n_grasp)
        ],
        "placements": [
            {
                "class": j,
                "normal": _floats(pc.normals[j]),
                "distance": float(pc.distances[j]),
                "stability_margin": float(pc.stability_margin[j]),
            }
            for j in range(pc.n_place)
        ],
    }
