"""The on-disk map cache: content-hash keys, and ``map.npz`` read back into a ``FeasibilityMap``."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from regrasp_jax.files import content_hash, load_npz, save_npz
from regrasp_jax.maps.driver import MEMORY_BUDGET
from regrasp_jax.maps.grid import FeasibilityMap, compute_map
from regrasp_jax.maps.types import Layout, MapModel


def map_key(mm: MapModel, layout: Layout, n_theta: int, n_phi: int, dtype_name: str) -> str:
    """Hash of everything that changes a map: part, classes, gripper, robot, layout, resolution, code."""
    model = mm.model
    robot = model.robot
    assert robot is not None
    return content_hash(
        "map",
        code_version(),
        model.geometry.sha256,
        float(model.task.object_scale),
        model.gripper.to_dict(),
        Path(robot.source).read_bytes(),
        # the collision model as loaded: it also follows the mesh files and --no-arm-collision
        robot.capsule_a_local,
        robot.capsule_b_local,
        robot.capsule_radii,
        robot.capsule_frame,
        robot.ik_candidates,  # a 7-joint arm's K = 8·ik_samples: more samples, more feasible cells
        mm.T_object_grasp,
        mm.R_rest,
        mm.H_object,
        mm.table_size,
        np.asarray(layout.table_point, dtype=np.float64),
        np.asarray(layout.table_center, dtype=np.float64),
        np.asarray(layout.T_world_root, dtype=np.float64),
        [n_theta, n_phi, dtype_name, mm.contact_tol, mm.clearance, mm.retreat, len(mm.object_points)],
    )


def code_version() -> str:
    """A hash of the modules that compute maps, so an edited kernel never serves an old cache entry."""
    package = Path(__file__).resolve().parent.parent
    files = sorted(f for sub in ("maps", "kinematics", "geometry") for f in (package / sub).glob("*.py"))
    return content_hash(*[f.relative_to(package).as_posix() for f in files], *[f.read_bytes() for f in files])


def map_entry(mm: MapModel, layout: Layout, n_theta: int, n_phi: int, cache_dir: Path) -> tuple[Path, str]:
    """The file in ``cache_dir`` where `cached_map` keeps this map, and its key."""
    key = map_key(mm, layout, n_theta, n_phi, jnp.dtype(layout.table_point.dtype).name)
    return Path(cache_dir) / "maps" / f"{key}.npz", key


def cached_map(
    mm: MapModel,
    layout: Layout,
    n_theta: int,
    n_phi: int,
    *,
    cache_dir: Path | None = None,
    use_cache: bool = True,
    progress: bool = True,
    budget: int = MEMORY_BUDGET,
) -> tuple[FeasibilityMap, bool]:
    """``compute_map`` through the cache in ``cache_dir`` (None: no cache); the map and whether it was cached.

    ``use_cache=False`` recomputes the map and replaces the entry. A cache that cannot be written (a
    read-only or full disk) costs the entry, not the map: a warning names the folder and the computed
    map is returned.
    """
    if cache_dir is None:
        return compute_map(mm, layout, n_theta, n_phi, budget=budget, progress=progress), False
    path, key = map_entry(mm, layout, n_theta, n_phi, cache_dir)
    if use_cache:
        arrays = load_npz(path, key=key)
        if arrays is not None:
            return map_from_arrays(arrays), True
    fmap = compute_map(mm, layout, n_theta, n_phi, budget=budget, progress=progress)
    try:
        save_npz(path, {**fmap.arrays(), "seconds": np.array(fmap.seconds)}, key=key)
    except OSError as error:  # the entry is lost, not the map (save_npz leaves no temporary behind)
        reason = (error.strerror or str(error)).lower()
        warnings.warn(
            f"cannot write the map cache in {path.parent} ({reason}): this map is not cached", stacklevel=2
        )
    return fmap, False


def map_from_arrays(a: dict[str, Any]) -> FeasibilityMap:
    known = {
        "grid",
        "theta",
        "phi",
        "rejected_by",
        "rejected_by_names",
        "branch",
        "width",
        "T_object_flange",
        "T_world_object",
        "table_point",
        "seconds",
    }
    return FeasibilityMap(
        theta=a["theta"],
        phi=a["phi"],
        rejected_by=a["rejected_by"],
        branch=a["branch"],
        widths=a["width"],
        T_object_flange=a["T_object_flange"],
        T_world_object=a["T_world_object"],
        table_point=a["table_point"],
        seconds=float(a.get("seconds", 0.0)),
        extra={k: v for k, v in a.items() if k not in known},
    )


def load_map_npz(path: Path) -> FeasibilityMap:
    """Read a ``map.npz`` written by ``regrasp map`` (no pickles)."""
    with np.load(path, allow_pickle=False) as data:
        return map_from_arrays({k: data[k] for k in data.files})
