"""``regrasp sweep CATALOGUE --out DIR``: every part of a catalogue at every layout, on dask.distributed.

One dask task per part (`run_part`: the part's model is loaded once for all its layouts,
`catalogue.evaluate.evaluate_part`). The client writes each finished part's rows at once, as
``DIR/rows/<key>.parquet`` (atomically, never held back by `files.staged_writes`), so a run that is
killed keeps every row it received and a second run computes only the (part, layout) rows not yet in
DIR; ``DIR/results.parquet`` is the merge, in catalogue order. Workers turn on the same persistent
compilation cache as the command line (`maps.driver.enable_compilation_cache`, its folder passed in
each job), so a kernel compiled by one worker is loaded by the others and by later runs.

dask.distributed and pyarrow are the ``sweep`` extra (``pip install "regrasp_jax[sweep]"``);
without them the command is one line and exit code 2 (`require_sweep_dependencies`).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from regrasp_jax.catalogue.evaluate import COLUMNS, error_row, evaluate_part, one_line
from regrasp_jax.catalogue.spec import LAYOUT_NAMES, Catalogue, CataloguePart, layout_key, load_catalogue
from regrasp_jax.errors import RegraspInputError
from regrasp_jax.files import atomic_write_bytes, content_hash

INSTALL = 'pip install "regrasp_jax[sweep]"'
RESULTS = "results.parquet"
ROWS = "rows"  # one file per finished part (and run), merged into RESULTS
MAX_LOCAL_WORKERS = 4  # the default --workers: each worker is a process holding JAX and the part's kernels


def require_sweep_dependencies() -> None:
    """Refuse to sweep without dask.distributed and pyarrow: one `RegraspInputError` naming the extra."""
    try:
        import distributed  # noqa: F401
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError as error:
        missing = error.name or "dask.distributed or pyarrow"
        raise RegraspInputError(
            f"regrasp sweep needs dask.distributed and pyarrow ({missing} is not installed)", fix=INSTALL
        ) from None


# --------------------------------------------------------------------------------------------------
# Rows on disk.


def _schema() -> Any:
    import pyarrow as pa

    types = {
        "part": pa.string(),
        "layout": pa.string(),
        "status": pa.string(),
        "error": pa.string(),
        "n_grasp": pa.int64(),
        "n_place": pa.int64(),
        "feasible_fraction": pa.float64(),
        "connectivity": pa.float64(),
        "max_regrasps": pa.int64(),
        "seconds": pa.float64(),
    }
    return pa.schema([(name, types[name]) for name in COLUMNS])


def parquet_bytes(rows: Sequence[dict[str, Any]]) -> bytes:
    """Rows (dicts of ``COLUMNS``) as one parquet file's bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{k: r.get(k) for k in COLUMNS} for r in rows], schema=_schema())
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of one parquet file written by a sweep."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def write_part_rows(out: Path, part: str, rows: Sequence[dict[str, Any]]) -> Path:
    """One finished part's rows as ``out/rows/<key>.parquet``, at once (not held back by a staged block)."""
    key = content_hash(part, [r["layout"] for r in rows])[:24]
    return atomic_write_bytes(out / ROWS / f"{key}.parquet", parquet_bytes(rows), stage=False)


def present_rows(out: Path) -> dict[tuple[str, str], dict[str, Any]]:
    """(part, layout) → row, of every row already in ``out`` (``results.parquet`` and ``rows/``).

    A file that cannot be read is passed over with a warning: its rows are computed again.
    """
    found: dict[tuple[str, str], dict[str, Any]] = {}
    files = [out / RESULTS] if (out / RESULTS).is_file() else []
    files += sorted((out / ROWS).glob("*.parquet")) if (out / ROWS).is_dir() else []
    for path in files:
        try:
            rows = read_rows(path)
        except Exception as error:  # pyarrow's errors are of several kinds; the file is only a cache of rows
            warnings.warn(
                f"{path}: not readable as sweep rows ({one_line(error, str(path))}); recomputing them",
                stacklevel=2,
            )
            continue
        for row in rows:
            found.setdefault((row["part"], row["layout"]), row)
    return found


# --------------------------------------------------------------------------------------------------
# The work of one task.


@dataclass(frozen=True)
class PartJob:
    """What one dask task gets: a part, the layouts it still lacks, where the caches are (folders as text)."""

    part: CataloguePart
    layouts: tuple[dict[str, float], ...]
    cache_dir: str | None = None
    use_cache: bool = True
    xla_dir: str | None = None


def start_worker_cache(xla_dir: str | None) -> Path | None:
    """On a worker: JAX's persistent compilation cache in ``xla_dir``, when that folder can be written there."""
    from regrasp_jax.maps.driver import enable_compilation_cache

    if xla_dir is None:
        return None
    folder = Path(xla_dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:  # a cache saves time, it is never a reason to fail (as on the command line)
        return enable_compilation_cache(None)
    return enable_compilation_cache(folder)


def run_part(job: PartJob) -> list[dict[str, Any]]:
    """The rows of one part at its layouts (a dask task; any failure becomes error rows)."""
    t0 = time.perf_counter()
    try:
        start_worker_cache(job.xla_dir)
        cache = Path(job.cache_dir) if job.cache_dir is not None else None
        return evaluate_part(job.part, job.layouts, cache_dir=cache, use_cache=job.use_cache)
    except Exception as error:
        spent = (time.perf_counter() - t0) / max(len(job.layouts), 1)
        line = one_line(error, job.part.name)
        return [error_row(job.part.name, layout_key(v), line, spent) for v in job.layouts]


# --------------------------------------------------------------------------------------------------
# The sweep.


@dataclass
class SweepSummary:
    """What a sweep did: rows in all, rows found already in DIR, rows and dask tasks computed, error rows."""

    results: Path
    rows: int
    present: int
    computed: int
    tasks: int
    errors: int
    seconds: float
    files: dict[str, str] = field(default_factory=dict)


def run_sweep(
    catalogue: Catalogue,
    out: Path,
    client: Any,
    *,
    cache_dir: Path | None = None,
    use_cache: bool = True,
    xla_dir: Path | None = None,
    progress: bool = True,
    pictures: bool = True,
    on_part_done: Callable[[str, Any], None] | None = None,
) -> SweepSummary:
    """Sweep ``catalogue`` on the dask ``client`` into ``out``: the rows not yet there, then the merge.

    ``cache_dir``: the workers' cache of maps, grasp classes and URDFs; ``xla_dir``: their persistent
    compilation cache (None: none); both must be the same folders on every worker (a shared file
    system for a cluster of machines). ``on_part_done(part, client)`` is called after each part's
    rows are written (tests stop a worker there).
    """
    from dask.distributed import as_completed
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    out = Path(out).resolve()
    (out / ROWS).mkdir(parents=True, exist_ok=True)
    present = present_rows(out)
    keys = catalogue.layout_keys()
    n_present = sum((p.name, k) in present for p in catalogue.parts for k in keys)
    jobs = []
    for part in catalogue.parts:
        missing = tuple(
            v for v, k in zip(catalogue.layouts, keys, strict=True) if (part.name, k) not in present
        )
        if missing:
            jobs.append(
                PartJob(
                    part,
                    missing,
                    None if cache_dir is None else str(cache_dir),
                    use_cache,
                    None if xla_dir is None else str(xla_dir),
                )
            )
    run = uuid.uuid4().hex[:8]  # a cluster that outlives this run never hands back another run's rows
    futures = {
        client.submit(run_part, job, key=f"regrasp-part-{run}-{n}", pure=False): job
        for n, job in enumerate(jobs)
    }
    computed = 0
    bar = tqdm(
        total=sum(len(j.layouts) for j in jobs), desc="sweep", unit="row", disable=not progress or not jobs
    )
    try:
        for future in as_completed(futures):
            job = futures.pop(future)
            try:
                rows = future.result()
            except Exception as error:  # the task itself is lost (its workers died too often): error rows
                line = one_line(error, job.part.name)
                rows = [
                    error_row(job.part.name, layout_key(v), f"{line} (the worker was lost)", 0.0)
                    for v in job.layouts
                ]
            write_part_rows(out, job.part.name, rows)
            for row in rows:
                present[(row["part"], row["layout"])] = row
            computed += len(rows)
            bar.update(len(rows))
            if on_part_done is not None:
                on_part_done(job.part.name, client)
    finally:
        bar.close()
        for future in futures:  # interrupted: nothing more is wanted from the cluster
            future.cancel()
    merged = [present[(p.name, k)] for p in catalogue.parts for k in keys]
    results = atomic_write_bytes(out / RESULTS, parquet_bytes(merged))
    summary = SweepSummary(
        results,
        len(merged),
        n_present,
        computed,
        len(jobs),
        sum(r["status"] != "ok" for r in merged),
        time.perf_counter() - t0,
        {"results": str(results)},
    )
    if pictures:
        from regrasp_jax.apps.viz import save

        figures = {
            "regrasps": regrasps_figure(merged, catalogue),
            "feasible": feasible_figure(merged, catalogue),
        }
        for name, fig in figures.items():
            summary.files[name] = str(save(fig, out / f"sweep_{name}.png"))
    return summary


# --------------------------------------------------------------------------------------------------
# Pictures.


def _short(name: str) -> str:
    return Path(name).name if not name.startswith("builtin:") else name


def regrasps_figure(rows: Sequence[dict[str, Any]], catalogue: Catalogue) -> Any:
    """Parts × layouts: each cell ``max_regrasps``, the fewest regrasps between the part's worst pair.

    "—": some pair is not joined at all (or the part has one class); "err": an error row.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm

    parts = [p.name for p in catalogue.parts]
    keys = catalogue.layout_keys()
    by = {(r["part"], r["layout"]): r for r in rows}
    value = np.full((len(parts), len(keys)), np.nan)
    for a, p in enumerate(parts):
        for b, k in enumerate(keys):
            r = by.get((p, k))
            if r is not None and r["status"] == "ok" and r["max_regrasps"] is not None:
                value[a, b] = r["max_regrasps"]
    top = int(max(3.0, np.nanmax(value))) if np.isfinite(value).any() else 3
    cmap = plt.get_cmap("viridis_r", top).with_extremes(bad="0.9")
    fig, ax = plt.subplots(figsize=(3.0 + 0.8 * len(keys), 1.2 + 0.3 * len(parts)))
    im = ax.imshow(value, cmap=cmap, norm=BoundaryNorm(np.arange(0.5, top + 1.0), top), aspect="auto")
    for a, p in enumerate(parts):
        for b, k in enumerate(keys):
            r = by.get((p, k))
            bad = r is None or r["status"] != "ok"
            text = "err" if bad else ("—" if np.isnan(value[a, b]) else str(int(value[a, b])))
            colour = "k" if np.isnan(value[a, b]) or value[a, b] <= top / 2 else "w"
            ax.text(b, a, text, ha="center", va="center", fontsize=7, color=colour)
    labels = [_layout_label(v) for v in catalogue.layouts]
    ax.set_xticks(range(len(keys)), labels, rotation=30, ha="right", fontsize=7)
    ax.set_yticks(range(len(parts)), [_short(p) for p in parts], fontsize=7)
    ax.set_xlabel("layout")
    fig.colorbar(im, ax=ax, ticks=range(1, top + 1), label="max regrasps")
    ax.set_title(
        "fewest regrasps between the worst pair of grasp classes\n(—: a pair is never joined)", fontsize=8
    )
    return fig


def _layout_label(values: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in values.items())


def _layout_axes(layouts: Sequence[dict[str, float]]) -> list[str]:
    """The (at most two) layout parameters that vary most over the layouts (x, y first on ties)."""
    names = [k for k in LAYOUT_NAMES if len({v.get(k) for v in layouts}) > 1]
    names.sort(key=lambda k: -len({v.get(k) for v in layouts}))
    return names[:2]


def feasible_figure(rows: Sequence[dict[str, Any]], catalogue: Catalogue) -> Any:
    """Small multiples: per part (and their mean, first) the feasible fraction over the layout grid.

    The axes are the two layout parameters that vary most; layouts that share them are averaged.
    Blank: no layout there, or an error row.
    """
    import matplotlib.pyplot as plt

    layouts = list(catalogue.layouts)
    axes_names = _layout_axes(layouts)
    H = [float(v) for v in catalogue.parts[0].task.table.point]
    default = {"x": H[0], "y": H[1], "z": H[2]}  # the angles' default is no turn
    coords = [tuple(v.get(k, default.get(k, 0.0)) for k in axes_names) for v in layouts]
    xs = sorted({c[0] for c in coords}) if axes_names else [0.0]
    ys = sorted({c[1] for c in coords}) if len(axes_names) > 1 else [0.0]
    by = {(r["part"], r["layout"]): r for r in rows}
    keys = catalogue.layout_keys()
    names = [p.name for p in catalogue.parts]
    panels = [("mean over parts", names)] + [(_short(n), [n]) for n in names]
    values = []
    for _, members in panels:
        total = np.zeros((len(ys), len(xs)))
        count = np.zeros((len(ys), len(xs)))
        for c, k in zip(coords, keys, strict=True):
            a = xs.index(c[0]) if axes_names else 0
            b = ys.index(c[1]) if len(axes_names) > 1 else 0
            for name in members:
                r = by.get((name, k))
                if r is not None and r["status"] == "ok":
                    total[b, a] += r["feasible_fraction"]
                    count[b, a] += 1
        values.append(np.where(count > 0, total / np.maximum(count, 1), np.nan))
    finite = [float(np.nanmax(v)) for v in values if np.isfinite(v).any()]
    top = max([0.05, *finite])
    n_col = min(6, len(panels))
    n_row = -(-len(panels) // n_col)
    fig, grid = plt.subplots(n_row, n_col, figsize=(2.0 * n_col + 1.0, 1.9 * n_row + 0.6), squeeze=False)
    image = None
    for (title, _), value, ax in zip(panels, values, grid.ravel(), strict=False):
        image = ax.imshow(value, origin="lower", cmap="magma", vmin=0.0, vmax=top, aspect="auto")
        ax.set_title(title, fontsize=7)
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=6)
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize=6)
        if axes_names:
            ax.set_xlabel(axes_names[0], fontsize=7, labelpad=1)
        if len(axes_names) > 1:
            ax.set_ylabel(axes_names[1], fontsize=7, labelpad=1)
    for ax in grid.ravel()[len(panels) :]:
        ax.axis("off")
    fig.suptitle(
        "feasible fraction of the map over the layouts (blank: no layout there, or an error)", fontsize=9
    )
    fig.tight_layout(rect=(0.0, 0.0, 0.9, 0.95))
    if image is not None:
        fig.colorbar(image, cax=fig.add_axes((0.92, 0.15, 0.015, 0.7)), label="feasible fraction")
    return fig


# --------------------------------------------------------------------------------------------------
# The command.


def _client(args: argparse.Namespace) -> tuple[Any, Any]:
    """The dask client (and the local cluster it owns, None for ``--scheduler``)."""
    from dask.distributed import Client, LocalCluster

    if args.scheduler:
        try:
            return Client(args.scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as error:
            raise RegraspInputError(
                f"--scheduler {args.scheduler}: cannot reach the dask scheduler ({one_line(error, args.scheduler)})",
                fix="start one with `dask scheduler` and workers with `dask worker ADDRESS`, or leave --scheduler out",
            ) from None
    n = args.workers if args.workers is not None else min(MAX_LOCAL_WORKERS, os.cpu_count() or 1)
    if n < 1:
        raise RegraspInputError(f"--workers {n}: at least one worker is needed", fix="e.g. --workers 2")
    # one thread per worker: a worker evaluates one part at a time, its kernels use the cores
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True)
    return Client(cluster), cluster


def _dashboard_note() -> str:
    import importlib.util

    # distributed serves its dashboard only with bokeh; the link of a local cluster is dead without it
    return (
        "" if importlib.util.find_spec("bokeh") else " (served only with bokeh installed: pip install bokeh)"
    )


def sweep_command(args: argparse.Namespace, *, cache_dir: Path | None, use_cache: bool) -> int:
    """``regrasp sweep CATALOGUE --out DIR [--workers N | --scheduler ADDRESS] [--no-pictures]``."""
    require_sweep_dependencies()
    catalogue = load_catalogue(args.catalogue)
    if not args.no_pictures:
        import matplotlib

        matplotlib.use("Agg")  # the command's pictures are files: no window
    out = Path(args.out).resolve()
    n_rows = len(catalogue.parts) * len(catalogue.layouts)
    print(
        f"regrasp sweep: {len(catalogue.parts)} parts x {len(catalogue.layouts)} layouts = {n_rows} rows -> {out}",
        flush=True,
    )
    client, cluster = _client(args)
    try:
        print(f"  dask dashboard: {client.dashboard_link}{_dashboard_note()}", flush=True)
        summary = run_sweep(
            catalogue,
            out,
            client,
            cache_dir=cache_dir if use_cache else None,
            use_cache=use_cache,
            xla_dir=cache_dir / "xla" if (use_cache and cache_dir is not None) else None,
            progress=True,
            pictures=not args.no_pictures,
        )
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print(
        f"  {summary.present} rows already in {out.name}/, {summary.computed} computed in {summary.tasks} "
        f"tasks; {summary.errors} error rows; {summary.seconds:.1f} s"
    )
    for name, path in summary.files.items():
        print(f"  {name}: {path}")
    sys.stdout.flush()
    return 0


__all__ = [
    "INSTALL",
    "RESULTS",
    "ROWS",
    "PartJob",
    "SweepSummary",
    "feasible_figure",
    "parquet_bytes",
    "present_rows",
    "read_rows",
    "regrasps_figure",
    "require_sweep_dependencies",
    "run_part",
    "run_sweep",
    "start_worker_cache",
    "sweep_command",
    "write_part_rows",
]
