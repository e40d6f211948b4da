"""The command line: exit codes, one-line errors naming the file, JSON contracts (in-process calls)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from regrasp_jax.cli import main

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
