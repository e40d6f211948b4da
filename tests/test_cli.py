"""The command line: exit codes, one-line errors naming the file, JSON contracts (in-process calls)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from regrasp_jax.apps.cli import main

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"


def _task(tmp_path: Path, object_path: str, **extra) -> Path:
    data = {
        "object": object_path,
        "table": {"point": [0.55, 0.0, 0.35]},
        "start": {"grasp": {"class": 0, "theta_deg": 0}},
        "goal": {"grasp": {"class": 0, "theta_deg": [0, 90]}},
        **extra,
    }
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _write_broken(tmp_path: Path, kind: str) -> Path:
    if kind == "missing":
        return tmp_path / "nope.stl"
    if kind == "unknown format":
        p = tmp_path / "part.xyz"
        p.write_text("1 2 3\n")
        return p
    if kind == "empty":
        p = tmp_path / "empty.stl"
        p.write_bytes(b"")
        return p
    if kind == "nan vertices":
        p = tmp_path / "nan.obj"
        p.write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
        return p
    if kind == "open":
        box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
        box.update_faces(np.arange(len(box.faces)) > 1)  # drop one square side
        p = tmp_path / "open.stl"
        box.export(p)
        return p
    if kind == "zero volume":
        p = tmp_path / "flat.obj"
        p.write_text("v 0 0 0\nv 0.04 0 0\nv 0 0.04 0\nv 0.04 0.04 0\nf 1 2 3\nf 2 4 3\nf 1 3 2\nf 2 3 4\n")
        return p
    raise ValueError(kind)


@pytest.mark.parametrize(
    "kind", ["missing", "unknown format", "empty", "nan vertices", "open", "zero volume"]
)
def test_bad_mesh_is_exit_2_with_one_line_naming_the_file(tmp_path, capsys, kind: str) -> None:
    mesh_path = _write_broken(tmp_path, kind)
    task = _task(tmp_path, str(mesh_path))
    code = main(["inspect", str(task), "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    errors = [line for line in err if "error" in line]
    assert len(errors) == 1, err
    assert mesh_path.name in errors[0]
    assert "Traceback" not in "\n".join(err)


def test_inspect_json_follows_the_contract(capsys) -> None:
    assert main(["inspect", str(TASKS / "l_bracket_grasp.yaml"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["schema"] == "regrasp-inspect/1"
    assert set(report["object"]) == {"volume", "center_of_mass", "extents", "watertight"}
    assert report["object"]["watertight"] is True
    assert Path(report["task"]["object_file"]).is_file()
    assert len(report["task"]["object_sha256"]) == 64
    g = report["grasps"][0]
    assert set(g) == {"class", "kind", "normal", "width", "grasp_point", "contact_area", "T_object_grasp"}
    T = np.array(g["T_object_grasp"])
    np.testing.assert_allclose(T[:3, 2], g["normal"], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], g["grasp_point"], atol=1e-12)
    p = report["placements"][0]
    assert set(p) == {"class", "normal", "distance", "stability_margin"}
    assert {b["name"] for b in report["gripper"]["boxes"]} >= {"palm", "finger+", "finger-"}


def test_inspect_writes_pictures(tmp_path, capsys) -> None:
    out = tmp_path / "pics"
    assert main(["inspect", str(TASKS / "wedge.yaml"), "--pictures", str(out)]) == 0
    assert (out / "grasps.png").stat().st_size > 10_000
    assert (out / "placements.png").stat().st_size > 10_000
    assert "face-edge" in capsys.readouterr().out


def test_part_wider_than_the_gripper_is_a_fact_not_an_error(tmp_path, capsys) -> None:
    big = tmp_path / "big.stl"
    trimesh.creation.box(extents=(0.3, 0.25, 0.21)).export(big)
    task = _task(tmp_path, str(big))
    assert main(["inspect", str(task), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["grasps"] == []
    assert "smallest width 0.21 m > max opening 0.08 m" in captured.err


def test_bad_override_is_exit_2(capsys) -> None:
    code = main(["inspect", str(TASKS / "l_bracket_grasp.yaml"), "--table-point", "0.5,0,-0.1"])
    assert code == 2
    assert "table" in capsys.readouterr().err


# ------------------------------------------------------------------- nothing half-way in --out


def _argv_into(command: str, out: Path) -> list[str]:
    task = str(TASKS / "l_bracket_grasp.yaml")
    argv = {
        "demo": ["demo", "--out", str(out)],
        "plan": ["plan", task, "--out", str(out / "plan.json"), "--json"],
        "map": ["map", task, "--out", str(out), "--json"],
    }[command]
    return [*argv, "--resolution", "8,8", "--no-cache"]


def _files(out: Path) -> list[str]:
    return sorted(p.name for p in out.rglob("*")) if out.exists() else []


@pytest.mark.parametrize("command", ["demo", "plan", "map"])
def test_a_run_failing_after_the_part_is_loaded_leaves_out_empty(
    tmp_path, monkeypatch, capsys, command
) -> None:
    """The built-in part's STL is named beside the outputs, but written with them, not before a failure."""
    import regrasp_jax.planning.pipeline as pipeline
    from regrasp_jax.errors import RegraspInputError

    def no_map(*_args, **_kwargs):
        raise RegraspInputError("stopped by the test after the model loaded")

    monkeypatch.setattr(pipeline, "cached_map", no_map)
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "out"
    assert main(_argv_into(command, out)) == 2
    assert "stopped by the test" in capsys.readouterr().err
    assert _files(out) == []  # demo creates the folder first: it stays empty


def test_map_writes_the_part_stl_with_its_outputs_and_nothing_on_a_bad_pair(
    tmp_path, monkeypatch, capsys
) -> None:
    from regrasp_jax.geometry.mesh import mesh_stl_bytes
    from regrasp_jax.geometry.parts import builtin_part

    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    bad = tmp_path / "bad"
    assert main([*_argv_into("map", bad), "--pair", "99,0"]) == 2  # known bad only once the map is computed
    assert "--pair 99,0" in capsys.readouterr().err
    assert _files(bad) == []
    good = tmp_path / "good"
    assert main([*_argv_into("map", good), "--pair", "0,0"]) == 0
    report = json.loads(capsys.readouterr().out)
    stl = Path(report["task"]["object_file"])
    assert stl == good.resolve() / "l_bracket.stl"
    assert stl.read_bytes() == mesh_stl_bytes(builtin_part("l_bracket"))
    assert _files(good) == ["l_bracket.stl", "map.npz", "map_table.png", "pair_G0_P0.png"]
    bare = tmp_path / "bare"
    assert main([*_argv_into("map", bare), "--no-pictures"]) == 0
    assert json.loads(capsys.readouterr().out)["files"] == {"map": str(bare.resolve() / "map.npz")}
    assert _files(bare) == ["l_bracket.stl", "map.npz"]
    assert main([*_argv_into("map", tmp_path / "both"), "--no-pictures", "--pair", "0,0"]) == 2
    assert "--no-pictures draws nothing" in capsys.readouterr().err


def test_a_reader_that_stops_reading_ends_the_command_quietly() -> None:
    # `regrasp inspect TASK | head -2`: as a Unix tool, exit 128 + SIGPIPE and nothing on stderr. The
    # reading end is closed before the command writes anything (it is still importing), so every write
    # meets a closed pipe
    import subprocess
    import sys

    from regrasp_jax.apps.cli import EXIT_BROKEN_PIPE

    task = Path(__file__).resolve().parent.parent / "regrasp_jax" / "data" / "tasks" / "l_bracket_grasp.yaml"
    regrasp = Path(sys.executable).with_name("regrasp")
    proc = subprocess.Popen(
        [str(regrasp), "inspect", str(task)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    proc.stdout.close()
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == EXIT_BROKEN_PIPE, err
    assert err == ""
