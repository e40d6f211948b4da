"""The end-to-end job for one task: model → map (+ exact rows, situations) → search → verified plan."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from regrasp_jax import feasibility as F
from regrasp_jax.feasibility import Layout, MapModel
from regrasp_jax.maps import FeasibilityMap, Rows, SituationMap, cached_map, compute_rows, situation_map
from regrasp_jax.model import Model, load_model
from regrasp_jax.task import Task


@dataclass
class Prepared:
    """Everything computed for a task before the search."""

    model: Model
    mm: MapModel
    layout: Layout
    fmap: FeasibilityMap
    from_cache: bool
    extra: Rows  # exact-angle rows: the held start grasp, the goal range's end angles
    start_situation: SituationMap | None
    goal_situation: SituationMap | None
    seconds: dict[str, float] = field(default_factory=dict)

    def map_arrays(self) -> dict[str, np.ndarray]:
        """``map.npz`` arrays: the map, plus ``start_ok``/``goal_ok`` at the task's situations."""
        arrays = self.fmap.arrays()
        for name, sit in (("start", self.start_situation), ("goal", self.goal_situation)):
            if sit is not None:
                arrays[f"{name}_ok"] = sit.ok
                arrays[f"{name}_rejected_by"] = sit.codes
        arrays["extra_class"] = self.extra.i
        arrays["extra_theta"] = self.extra.theta
        arrays["extra_rejected_by"] = self.extra.codes.reshape(-1, self.mm.n_place, len(self.fmap.phi))
        return arrays


def exact_rows_wanted(task: Task) -> list[tuple[int, float]]:
    """(class, angle) of rows computed at exact angles: the held grasp, the goal range's ends."""
    out: list[tuple[int, float]] = []
    if task.start.grasp_class is not None and task.start.theta is not None:
        out.append((task.start.grasp_class, float(task.start.theta) % (2 * np.pi)))
    if task.goal.grasp_class is not None and task.goal.theta_range is not None:
        lo, hi = task.goal.theta_range
        for angle in {lo % (2 * np.pi), hi % (2 * np.pi)}:
            out.append((task.goal.grasp_class, float(angle)))
    return out


def prepare(
    task: Task,
    *,
    use_cache: bool = True,
    progress: bool = True,
    object_dir: Path | None = None,
    dtype: Any = jnp.float32,
) -> Prepared:
    """Load the model and compute the map, the exact rows and the situation maps of ``task``."""
    t0 = time.perf_counter()
    model = load_model(task, object_dir=object_dir)
    mm = F.map_model(model)
    layout = F.layout_of(model, dtype)
    t1 = time.perf_counter()
    fmap, from_cache = cached_map(
        mm, layout, task.n_theta, task.n_phi, use_cache=use_cache, progress=progress
    )
    t2 = time.perf_counter()
    wanted = exact_rows_wanted(task)
    n_place = mm.n_place
    ii = np.array([c for c, _ in wanted for _ in range(n_place)], dtype=np.int32)
    jj = np.array([j for _ in wanted for j in range(n_place)], dtype=np.int32)
    tt = np.array([a for _, a in wanted for _ in range(n_place)], dtype=np.float64)
    extra = compute_rows(mm, layout, ii, jj, tt, fmap.phi, progress=False)
    start_sit = goal_sit = None
    if task.start.pick is not None:
        start_sit = situation_map(mm, layout, task.start.pick, fmap.theta)
    if task.goal.place is not None:
        goal_sit = situation_map(mm, layout, task.goal.place, fmap.theta)
    t3 = time.perf_counter()
    seconds = {"model": t1 - t0, "map": t2 - t1, "rows_and_situations": t3 - t2}
    return Prepared(model, mm, layout, fmap, from_cache, extra, start_sit, goal_sit, seconds)


def map_report(prep: Prepared, files: dict[str, str]) -> dict[str, Any]:
    """The ``regrasp-map/1`` JSON object."""
    grid = prep.fmap.grid
    n_grasp, n_place, n_theta, n_phi = grid.shape
    return {
        "schema": "regrasp-map/1",
        "task": prep.model.resolved_task(),
        "n_grasp": n_grasp,
        "n_place": n_place,
        "n_theta": n_theta,
        "n_phi": n_phi,
        "feasible_fraction": float(grid.mean()) if grid.size else 0.0,
        "pairs": [
            {"grasp": i, "place": j, "feasible_fraction": float(grid[i, j].mean())}
            for i in range(n_grasp)
            for j in range(n_place)
        ],
        "seconds": float(prep.fmap.seconds),
        "from_cache": prep.from_cache,
        "files": files,
    }
