"""One catalogue part at every layout of a sweep: its rows (docs/cli.md, "Catalogue sweeps").

The part's model is loaded once and serves every layout (`planning.pipeline.prepare` with
``model=``): a layout costs its map, not the part's grasp classes again. Per layout the row holds the
map's feasible fraction, the layout command's exact metric (`layout.optimise.exact_metric_of_grid`:
ordered grasp-class pairs joined by at most one put-down) and the largest over ordered pairs of the
fewest put-downs between them (`planning.search.class_regrasps`), all on the map's grid. A part that
cannot be read is one error row per layout; a layout that fails is one error row. Nothing global is
touched (JAX's configuration, the environment, the compilation cache are the caller's).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Bool

from regrasp_jax.catalogue.spec import CataloguePart, layout_key
from regrasp_jax.errors import RegraspInputError

#: The columns of ``results.parquet``, in order.
COLUMNS = (
    "part",
    "layout",
    "status",
    "error",
    "n_grasp",
    "n_place",
    "feasible_fraction",
    "connectivity",
    "max_regrasps",
    "seconds",
)


@dataclass(frozen=True)
class GridMetrics:
    """A map's sweep metrics: feasible fraction and connectivity in [0, 1]; max_regrasps (None: a pair is not joined)."""

    feasible_fraction: float
    connectivity: float
    max_regrasps: int | None


def grid_metrics(grid: Bool[np.ndarray, "n_grasp n_place n_theta n_phi"]) -> GridMetrics:
    """The sweep's metrics of one boolean feasibility map.

    ``max_regrasps`` is None when some ordered pair of distinct classes is not joined at all, and when
    the part has fewer than two grasp classes (no pair to join).
    """
    from regrasp_jax.layout.optimise import exact_metric_of_grid
    from regrasp_jax.planning.search import GraspRows, class_regrasps

    grid = np.asarray(grid, dtype=bool)
    n_grasp = grid.shape[0]
    feasible = float(grid.mean()) if grid.size else 0.0
    connectivity = exact_metric_of_grid(grid) if n_grasp else 0.0
    max_regrasps: int | None = None
    if n_grasp >= 2 and grid.size:
        counts = class_regrasps(GraspRows(grid=grid))
        off = counts[~np.eye(n_grasp, dtype=bool)]
        max_regrasps = None if np.any(off < 0) else int(off.max())
    return GridMetrics(feasible, connectivity, max_regrasps)


def one_line(error: BaseException, part: str) -> str:
    """An error as the ``error`` column: one line that names the part's file."""
    text = " ".join(str(error).split())
    if not isinstance(error, RegraspInputError):
        text = f"{type(error).__name__}: {text}" if text else type(error).__name__
    return text if part in text else f"{part}: {text}"


def error_row(part: str, layout: str, error: str, seconds: float, **known: Any) -> dict[str, Any]:
    """A row of status "error" (the counts the part got before it failed in ``known``)."""
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update(part=part, layout=layout, status="error", error=error, seconds=float(seconds), **known)
    return row


def layout_task(model: Any, values: dict[str, float]) -> Any:
    """The model's task at a layout {name: value} (`layout.optimise.PARAMETER_NAMES`, as `regrasp layout` moves it)."""
    from regrasp_jax.layout.optimise import PARAMETER_NAMES, layout_params

    names = tuple(k for k in PARAMETER_NAMES if k in values)
    params = layout_params(model, names, margin=0.0)  # no search bounds here: only the task at a point
    return params.task_at(params.vector(values))


def evaluate_part(
    part: CataloguePart,
    layouts: Sequence[dict[str, float]],
    *,
    cache_dir: Path | None = None,
    use_cache: bool = True,
) -> list[dict[str, Any]]:
    """The rows (dicts of ``COLUMNS``) of one part at each of ``layouts``, in order.

    ``cache_dir``: where maps, grasp classes and parsed URDFs are kept (None: nowhere);
    ``use_cache=False`` recomputes them. ``seconds`` is each row's wall time; the first row's includes
    loading the part's model.
    """
    from regrasp_jax.model import load_model
    from regrasp_jax.planning.pipeline import prepare

    keys = [layout_key(v) for v in layouts]
    t0 = time.perf_counter()
    try:
        model = load_model(part.task, check_classes=False, cache_dir=cache_dir if use_cache else None)
    except Exception as error:  # a part that cannot be read or classified: an error row per layout
        line = one_line(error, part.name)
        spent = (time.perf_counter() - t0) / max(len(keys), 1)
        return [error_row(part.name, key, line, spent) for key in keys]
    load_seconds = time.perf_counter() - t0
    n_grasp, n_place = int(model.grasps.n_grasp), int(model.placements.n_place)
    counts = {"n_grasp": n_grasp, "n_place": n_place}
    rows = []
    for k, (values, key) in enumerate(zip(layouts, keys, strict=True)):
        t = time.perf_counter()
        try:
            task = layout_task(model, values)
            if n_grasp == 0 or n_place == 0:  # nothing to map: no class, or no stable pose
                grid = np.zeros((n_grasp, n_place, task.n_theta, task.n_phi), dtype=bool)
            else:
                prep = prepare(
                    task,
                    model=model,
                    cache_dir=cache_dir,
                    use_cache=use_cache,
                    progress=False,
                    refine_phi=False,
                )
                grid = prep.fmap.grid
            m = grid_metrics(grid)
        except Exception as error:
            seconds = time.perf_counter() - t + (load_seconds if k == 0 else 0.0)
            rows.append(error_row(part.name, key, one_line(error, part.name), seconds, **counts))
            continue
        rows.append(
            {
                "part": part.name,
                "layout": key,
                "status": "ok",
                "error": None,
                **counts,
                "feasible_fraction": m.feasible_fraction,
                "connectivity": m.connectivity,
                "max_regrasps": m.max_regrasps,
                "seconds": time.perf_counter() - t + (load_seconds if k == 0 else 0.0),
            }
        )
    return rows


__all__ = ["COLUMNS", "GridMetrics", "error_row", "evaluate_part", "grid_metrics", "layout_task", "one_line"]
