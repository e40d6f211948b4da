"""regrasp sweep: catalogues on dask.distributed (regrasp_jax/catalogue/, regrasp_jax/apps/sweep.py).

One local cluster (2 worker processes, 1 thread each) serves the module. Its workers share the test
session's persistent compilation cache (the folder tests/conftest.py configures), so the kernels the
serial reference run compiles are loaded, not compiled again, by the workers.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from dask.distributed import Client, LocalCluster

from regrasp_jax.apps.cli import main
from regrasp_jax.apps.sweep import RESULTS, ROWS, read_rows, run_sweep
from regrasp_jax.catalogue.evaluate import COLUMNS, evaluate_part, layout_task
from regrasp_jax.catalogue.spec import LAYOUT_NAMES, load_catalogue
from regrasp_jax.errors import RegraspInputError
from regrasp_jax.layout.optimise import PARAMETER_NAMES
from regrasp_jax.model import load_model
from regrasp_jax.planning.pipeline import prepare
from regrasp_jax.planning.search import Endpoint, GraspRows, brute_force_bfs, search
from regrasp_jax.resources import parts_dir

PARTS = ("cube", "l_bracket")  # 6 and 10 grasp classes; max_regrasps 1 and 2 at 24 x 24
LAYOUTS = [{"x": 0.55, "y": 0.0, "z": 0.35}, {"x": 0.6, "y": 0.1, "z": 0.3}]


def _catalogue(folder: Path, parts: list[dict], layouts: list[dict] | None = LAYOUTS, **extra) -> Path:
    data = {
        "robot": "builtin:puma560",
        "gripper": "builtin:parallel_jaw",
        "table": {"point": [0.55, 0.0, 0.35], "size": [0.6, 0.6]},
        "resolution": {"theta": 24, "phi": 24},
        **({"layouts": layouts} if layouts is not None else {}),
        "parts": parts,
        **extra,
    }
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "catalogue.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def catalogue_file(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("catalogue")
    (folder / "parts").mkdir()
    for name in PARTS:
        shutil.copy(parts_dir() / f"{name}.stl", folder / "parts" / f"{name}.stl")
    return _catalogue(folder, [{"object": "parts/*.stl"}])


@pytest.fixture(scope="module")
def catalogue(catalogue_file):
    return load_catalogue(catalogue_file)


@pytest.fixture(scope="module")
def xla_dir() -> Path:
    """The test session's compilation cache folder (tests/conftest.py), shared with the workers."""
    folder = jax.config.jax_compilation_cache_dir
    assert folder, "tests/conftest.py turns the session's compilation cache on"
    return Path(folder)


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with Client(cluster) as c:
        yield c
    cluster.close()


def _plain(rows) -> list[dict]:
    """Rows without their wall times, in (part, layout) order."""
    return sorted(
        ({k: r[k] for k in COLUMNS if k != "seconds"} for r in rows), key=lambda r: (r["part"], r["layout"])
    )


@pytest.fixture(scope="module")
def serial_rows(catalogue):
    """The same sweep in this process, one part after the other, as the workers run it (x64 off)."""
    with jax.enable_x64(False):
        return [row for part in catalogue.parts for row in evaluate_part(part, catalogue.layouts)]


@pytest.fixture(scope="module")
def swept(catalogue, client, serial_rows, xla_dir, tmp_path_factory):
    """A first sweep of the catalogue on the cluster: (out folder, summary)."""
    out = tmp_path_factory.mktemp("sweep") / "out"
    cache = out.parent / "cache"
    summary = run_sweep(
        catalogue, out, client, cache_dir=cache, xla_dir=xla_dir, progress=False, pictures=True
    )
    return out, cache, summary


def test_layout_names_are_the_layout_commands():
    assert LAYOUT_NAMES == PARAMETER_NAMES
    assert LAYOUT_NAMES[:3] == ("x", "y", "z")  # the layout column's text of existing rows keeps its order


def test_distributed_rows_equal_the_serial_ones(swept, serial_rows, catalogue):
    out, _, summary = swept
    rows = read_rows(out / RESULTS)
    assert list(rows[0]) == list(COLUMNS)
    assert len(rows) == len(catalogue.parts) * len(catalogue.layouts) == summary.rows == summary.computed
    assert summary.tasks == len(catalogue.parts) and summary.present == 0 and summary.errors == 0
    assert _plain(rows) == _plain(serial_rows)
    # catalogue order: parts (globs sorted), then layouts
    assert [(Path(r["part"]).stem, json.loads(r["layout"])) for r in rows] == [
        (p, v) for p in sorted(PARTS) for v in LAYOUTS
    ]
    assert all(r["status"] == "ok" and r["error"] is None and r["seconds"] > 0 for r in rows)
    assert len(list((out / ROWS).glob("*.parquet"))) == len(catalogue.parts)
    for name in ("regrasps", "feasible"):
        assert Path(summary.files[name]).stat().st_size > 1000


def test_a_second_run_computes_nothing(swept, catalogue, client, xla_dir):
    out, cache, first = swept
    before = {p.name: p.stat().st_mtime_ns for p in (out / ROWS).iterdir()}
    again = run_sweep(
        catalogue, out, client, cache_dir=cache, xla_dir=xla_dir, progress=False, pictures=False
    )
    assert (again.tasks, again.computed) == (0, 0)
    assert again.present == again.rows == first.rows
    assert {p.name: p.stat().st_mtime_ns for p in (out / ROWS).iterdir()} == before
    assert _plain(read_rows(out / RESULTS)) == _plain(read_rows(Path(first.results)))


def test_a_run_stopped_halfway_resumes(swept, catalogue, client, xla_dir, tmp_path):
    """As a run killed after its first part: one part's row file, no results.parquet; the rest is computed."""
    out, cache, first = swept
    partial = tmp_path / "out"
    (partial / ROWS).mkdir(parents=True)
    kept = sorted((out / ROWS).glob("*.parquet"))[0]
    shutil.copy(kept, partial / ROWS / kept.name)
    summary = run_sweep(
        catalogue, partial, client, cache_dir=cache, xla_dir=xla_dir, progress=False, pictures=False
    )
    assert (summary.tasks, summary.present, summary.computed) == (1, 2, 2)
    assert _plain(read_rows(partial / RESULTS)) == _plain(read_rows(Path(first.results)))


def test_a_killed_worker_loses_no_row(catalogue, client, serial_rows, xla_dir, tmp_path):
    out = tmp_path / "out"
    killed: list[int] = []
    first_file: list[tuple[Path, int]] = []

    def kill_a_busy_worker(part: str, c: Client) -> None:
        if killed:
            return
        (path,) = list((out / ROWS).glob("*.parquet"))  # the part just finished is on disk already
        first_file.append((path, path.stat().st_mtime_ns))
        busy = [addr for addr, keys in c.processing().items() if keys] or list(c.scheduler_info()["workers"])
        pid = c.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)  # the nanny starts a new worker; the scheduler reruns its task
        killed.append(pid)

    # no map cache: each part maps again, so the other task is still running when the first ends
    summary = run_sweep(
        catalogue,
        out,
        client,
        xla_dir=xla_dir,
        progress=False,
        pictures=False,
        on_part_done=kill_a_busy_worker,
    )
    assert killed
    rows = read_rows(out / RESULTS)
    assert summary.errors == 0 and _plain(rows) == _plain(serial_rows)
    (path, mtime) = first_file[0]
    assert path.stat().st_mtime_ns == mtime  # the row written before the kill was kept, not redone
    client.wait_for_workers(2, timeout=120)
    assert killed[0] not in client.run(os.getpid).values()


def test_a_corrupt_part_is_one_error_row(client, xla_dir, tmp_path, swept):
    _, cache, _ = swept  # the cube's map is cached there
    folder = tmp_path / "cat"
    (folder / "parts").mkdir(parents=True)
    shutil.copy(parts_dir() / "cube.stl", folder / "parts" / "cube.stl")
    (folder / "parts" / "broken.stl").write_bytes(b"this is not an STL file\n" * 10)
    catalogue = load_catalogue(_catalogue(folder, [{"object": "parts/*.stl"}], LAYOUTS[:1]))
    summary = run_sweep(
        catalogue, tmp_path / "out", client, cache_dir=cache, xla_dir=xla_dir, progress=False, pictures=True
    )
    rows = {Path(r["part"]).name: r for r in read_rows(Path(summary.results))}
    assert summary.errors == 1 and rows["cube.stl"]["status"] == "ok"
    bad = rows["broken.stl"]
    assert bad["status"] == "error" and bad["n_grasp"] is None and bad["max_regrasps"] is None
    assert "\n" not in bad["error"] and str(folder / "parts" / "broken.stl") in bad["error"]
    assert "empty" in bad["error"]


def test_metrics_against_the_search_and_its_oracle(catalogue, serial_rows):
    """connectivity and max_regrasps of the L-bracket, from `search` and `brute_force_bfs` pair by pair."""
    part = next(p for p in catalogue.parts if p.name.endswith("l_bracket.stl"))
    with jax.enable_x64(False):  # as the serial rows were computed (the model's arrays too)
        model = load_model(part.task, check_classes=False)
        prep = prepare(layout_task(model, LAYOUTS[1]), model=model, progress=False, refine_phi=False)
    grid = prep.fmap.grid
    n = grid.shape[0]
    rows = GraspRows(grid=grid)
    all_theta = np.ones(grid.shape[2], dtype=bool)
    found, oracle = {}, {}
    for a in range(n):
        for b in range(n):
            if a == b:
                continue
            start = Endpoint.from_grid(np.eye(n, dtype=bool)[a][:, None] & all_theta)
            goal = Endpoint.from_grid(np.eye(n, dtype=bool)[b][:, None] & all_theta)
            found[a, b] = search(rows, start, goal, max_regrasps=50).regrasps
            oracle[a, b] = brute_force_bfs(
                grid, [(a, t) for t in range(grid.shape[2])], [(b, t) for t in range(grid.shape[2])]
            )
    assert found == oracle
    (row,) = [r for r in serial_rows if r["part"] == part.name and json.loads(r["layout"]) == LAYOUTS[1]]
    joined_once = sum(d is not None and d <= 1 for d in oracle.values())
    assert row["connectivity"] == pytest.approx(joined_once / (n * (n - 1)))
    expected = None if any(d is None for d in oracle.values()) else max(oracle.values())
    assert row["max_regrasps"] == expected
    assert expected is not None and expected >= 2  # the bracket needs two put-downs for some pair here
    assert row["feasible_fraction"] == pytest.approx(float(grid.mean()))


def test_catalogue_errors_name_the_file_and_the_field(tmp_path):
    (tmp_path / "parts").mkdir()
    shutil.copy(parts_dir() / "cube.stl", tmp_path / "parts" / "cube.stl")
    cases = [
        ({"parts": [{"object": "nothing/*.stl"}]}, "parts[0].object: 'nothing/*.stl' matches no file"),
        ({"parts": [{"object": "missing.off"}]}, "parts[0].object: missing.off: part file not found"),
        ({"parts": [{"object": "parts/cube.stl", "scale": 2}]}, "parts[0].scale: unknown key"),
        ({"parts": [{"object": "parts/cube.stl", "object_scale": -1}]}, "parts[0].object_scale"),
        ({"parts": []}, "parts: expected a non-empty list"),
        ({"parts": ["parts/cube.stl", "parts/*.stl"]}, "is listed twice"),
        ({"parts": ["parts/cube.stl"], "layouts": [{"x": 0.5, "q": 1}]}, "layouts[0].q: unknown key"),
        ({"parts": ["parts/cube.stl"], "layouts": [{"x": "near"}]}, "layouts[0].x: expected a finite number"),
        ({"parts": ["parts/cube.stl"], "layouts": [{"x": 0.5}, {"x": 0.5}]}, "the same layout as layouts[0]"),
        ({"parts": ["parts/cube.stl"], "tabel": {}}, "tabel: unknown key"),
        ({"parts": ["parts/cube.stl"], "layouts": [{"yaw": 0.1, "base_yaw": 0.1}]}, "the same parameter"),
    ]
    for extra, message in cases:
        path = _catalogue(tmp_path, **{"layouts": None, **extra})
        with pytest.raises(RegraspInputError) as info:
            load_catalogue(path)
        assert str(path) in str(info.value) and message in str(info.value), (extra, str(info.value))
    path = tmp_path / "catalogue.yaml"
    path.write_text("parts: [a\n")
    with pytest.raises(RegraspInputError, match="not valid YAML"):
        load_catalogue(path)
    path.write_text(yaml.safe_dump({"parts": ["parts/cube.stl"]}))
    with pytest.raises(RegraspInputError, match="table: required key missing"):
        load_catalogue(path)
    # no layouts: the table point alone
    catalogue = load_catalogue(_catalogue(tmp_path, ["parts/cube.stl"], None))
    assert catalogue.layouts == ({"x": 0.55, "y": 0.0, "z": 0.35},)


def test_cli_exit_codes(client, catalogue_file, swept, tmp_path, monkeypatch, capsys):
    out, _, first = swept
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    # over a folder that holds every row: the command's whole path, nothing left to compute
    again = tmp_path / "out"
    shutil.copytree(out, again)
    code = main(["sweep", str(catalogue_file), "--out", str(again), "--scheduler", client.scheduler.address])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert (
        "dask dashboard:" in captured.out and "4 rows already in out/, 0 computed in 0 tasks" in captured.out
    )
    assert _plain(read_rows(again / RESULTS)) == _plain(read_rows(Path(first.results)))
    assert (again / "sweep_feasible.png").is_file() and (again / "sweep_regrasps.png").is_file()

    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"table": {"point": [0.55, 0.0, 0.35]}, "parts": ["nothing/*.stl"]}))
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o2"), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"regrasp sweep: error: {bad}: parts[0].object"), err
    assert not (tmp_path / "o2").exists()

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if the sweep extra were not installed
    assert main(["sweep", str(catalogue_file), "--out", str(tmp_path / "o3")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install "regrasp_jax[sweep]"' in err[0], err


def test_the_shipped_catalogue_loads():
    """scripts/catalogues/ (scripts/make_catalogue.py): at least 20 real mesh files, some in millimetres."""
    catalogue = load_catalogue(
        Path(__file__).resolve().parent.parent / "scripts" / "catalogues" / "catalogue.yaml"
    )
    assert len(catalogue.parts) >= 20 and len(catalogue.layouts) >= 2
    suffixes = {Path(p.name).suffix for p in catalogue.parts}
    assert suffixes == {".stl", ".off"}
    assert any(p.task.object_scale == 0.001 for p in catalogue.parts)
    assert all(Path(p.name).stat().st_size < 20_000 for p in catalogue.parts)


def test_class_regrasps_equal_the_brute_force_oracle():
    """`class_regrasps` (all ordered pairs at once) against `brute_force_bfs` pair by pair, random grids."""
    from regrasp_jax.planning.search import class_regrasps

    rng = np.random.default_rng(7)
    for density in (0.02, 0.05, 0.15):
        grid = rng.random((5, 3, 8, 8)) < density
        counts = class_regrasps(GraspRows(grid=grid))
        for a in range(5):
            for b in range(5):
                want = (
                    0
                    if a == b
                    else brute_force_bfs(grid, [(a, t) for t in range(8)], [(b, t) for t in range(8)])
                )
                assert counts[a, b] == (-1 if want is None else want), (density, a, b)
