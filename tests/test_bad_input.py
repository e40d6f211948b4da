"""Broken inputs through the CLI (in-process ``main``): one clear line, the right exit code, nothing half-written.

Every case builds its files in ``tmp_path`` (small fixtures come from ``tests/data/bad/``) and runs
``regrasp inspect|map|plan`` on a task that names them. An illegal input must give exit code 2 and
exactly one line ``regrasp <cmd>: error: <file>: <problem> — fix: <fix>`` on stderr (warnings may
precede it, each on a ``warning:`` line), no traceback, nothing on stdout, and no output file (no
``plan.json`` or ``map.npz``, no temporary file, no built-in part STL) in the ``--out`` folder: the
model names a built-in part's STL beside the outputs but the CLI writes it only once the run has
computed everything (``model.write_part_file``, inside the CLI's staged writes).

Legal but suspicious inputs exit 0 with one ``warning:`` line saying what was assumed or fixed:

- inverted normals: the winding is flipped, with a warning;
- a mesh with three tiny holes: filled, with one ``repaired: ...`` warning (refused with
  ``--strict-mesh`` or ``strict_mesh: true``); a hole over the repair limit is refused, naming its size
  and the limit;
- a file of two separate bodies is refused naming them; with ``--body largest`` (or ``body: largest``)
  the larger is kept, with a warning naming the other;
- a part in mm read as metres (40 m across) or in m read with ``object_scale: 0.001`` (0.04 mm):
  a warning that names the size and the unit it is likely in (``object_units: mm``, ``object_units: m``);
- an arm without a closed form (neither OPW nor UR): the numeric IK fallback, with a warning;
- a collision ``<mesh>`` in a URDF whose file does not exist: mesh files are never opened (collision
  models are primitives), so this is a warning naming the link and the missing file.

Decided limits: a mesh over ``geometry.MAX_MESH_FACES`` (250 000) triangles is refused naming the limit
(the 10⁶-face case; facet extraction would take minutes); a resolution outside
[``task.MIN_RESOLUTION``, ``task.MAX_RESOLUTION``] is refused naming the bounds.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from regrasp_jax.apps.cli import main
from regrasp_jax.geometry.mesh import MAX_MESH_FACES, mesh_stl_bytes

HERE = Path(__file__).resolve().parent
BAD = HERE / "data" / "bad"
DATA = HERE / "data"
REPO = HERE.parent
PUMA = REPO / "robots" / "puma560.urdf"
JAW = REPO / "robots" / "grippers" / "parallel_jaw.yaml"


# ------------------------------------------------------------------------------------------ builders


def _task_dict(**changes) -> dict:
    data = {
        "object": "builtin:l_bracket",
        "table": {"point": [0.55, 0.0, 0.35]},
        "resolution": {"theta": 8, "phi": 8},
        "start": {"grasp": {"class": 0, "theta_deg": 40}},
        "goal": {"grasp": {"class": 3, "theta_deg": [80, 100]}},
    }
    data.update(changes)
    return data


def _write_task(tmp: Path, data: dict, name: str = "task.yaml") -> Path:
    path = tmp / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _mesh_task(tmp: Path, mesh_name: str, writer: Callable[[Path], None], **changes) -> Path:
    path = tmp / mesh_name
    writer(path)
    return _write_task(tmp, _task_dict(object=mesh_name, **changes))  # relative: taken from the task folder


def _cube(size: float = 0.04) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=(size, size, size))


def _export(mesh: trimesh.Trimesh) -> Callable[[Path], None]:
    return lambda p: p.write_bytes(mesh_stl_bytes(mesh))


def _open_box(p: Path) -> None:
    box = _cube()
    box.update_faces(np.arange(len(box.faces)) > 1)  # one square side removed
    p.write_bytes(mesh_stl_bytes(box))


def _edge_touching_cubes(p: Path) -> None:
    a, b = _cube(), _cube()
    b.apply_translation((0.04, 0.04, 0.0))  # the two cubes share one edge: four triangles on it
    both = trimesh.util.concatenate([a, b])
    both.merge_vertices()
    p.write_bytes(mesh_stl_bytes(both))


def _tiny_holes(p: Path) -> None:
    """A 40 mm cube of 12 288 triangles (each at most 1.8 mm across) with 3 of them, far apart, deleted."""
    box = _cube()
    for _ in range(5):
        box = box.subdivide()
    centres = box.triangles_center
    picks = [
        int(np.argmin(np.linalg.norm(centres - c, axis=1)))
        for c in ([0.02, 0, 0], [0, 0.02, 0.01], [0, 0, -0.02])
    ]
    box.update_faces(np.setdiff1d(np.arange(len(box.faces)), picks))
    p.write_bytes(mesh_stl_bytes(box))


def _two_bodies(p: Path) -> None:
    """A 40 mm cube and, 100 mm away, a 20 mm cube, in one file."""
    small = _cube(0.02)
    small.apply_translation((0.1, 0.0, 0.0))
    p.write_bytes(mesh_stl_bytes(trimesh.util.concatenate([_cube(), small])))


def _inverted(p: Path) -> None:
    box = _cube()
    box.invert()
    p.write_bytes(mesh_stl_bytes(box))


def _binary_stl(triangles: np.ndarray) -> bytes:
    """Binary STL of float32 triangles (n, 3, 3), normals left zero (readers recompute them)."""
    record = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    data = np.zeros(len(triangles), dtype=record)
    data["v"] = triangles
    return b"\0" * 80 + struct.pack("<I", len(triangles)) + data.tobytes()


def _inf_vertex(p: Path) -> None:
    tri = np.asarray(_cube().triangles, dtype=np.float32).copy()
    tri[3, 1, 2] = np.inf
    p.write_bytes(_binary_stl(tri))


def _nan_obj(p: Path) -> None:
    p.write_text("v 0 0 0\nv 0.04 0 0\nv 0 nan 0\nv 0 0 0.04\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")


def _flat(p: Path) -> None:
    # a closed, consistently wound but flat "solid": a square triangulated along one diagonal on
    # top and along the other underneath (so no triangle is a duplicate that cleaning would drop)
    p.write_text("v 0 0 0\nv 0.04 0 0\nv 0 0.04 0\nv 0.04 0.04 0\nf 1 2 4\nf 1 4 3\nf 1 3 2\nf 2 3 4\n")


def _million_faces(p: Path) -> None:
    """A closed 40 mm cube tessellated into 12·289² = 1 002 252 triangles, as binary STL (~50 MB)."""
    n = 289
    u = np.linspace(-0.02, 0.02, n + 1)
    a, b = np.meshgrid(u[:-1], u[:-1], indexing="ij")
    da = db = u[1] - u[0]
    quads = np.stack(
        [
            np.stack([a, b], -1),
            np.stack([a + da, b], -1),
            np.stack([a + da, b + db], -1),
            np.stack([a, b + db], -1),
        ],
        axis=-2,
    ).reshape(-1, 4, 2)
    tris2 = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])  # (2n², 3, 2), counter-clockwise
    faces = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            uv = tris2 if sign > 0 else tris2[:, ::-1]
            pts = np.zeros((*uv.shape[:2], 3))
            i, j = (axis + 1) % 3, (axis + 2) % 3
            pts[..., i], pts[..., j], pts[..., axis] = uv[..., 0], uv[..., 1], sign * 0.02
            faces.append(pts)
    tri = np.concatenate(faces).astype(np.float32)
    assert len(tri) > 10**6
    p.write_bytes(_binary_stl(tri))


def _scaled_cube(size: float) -> Callable[[Path], None]:
    return _export(_cube(size))


def _urdf_variant(tmp: Path, name: str, edit: Callable[[str], str]) -> Path:
    path = tmp / name
    path.write_text(edit(PUMA.read_text()))
    return path


def _drop_limit(text: str) -> str:
    start = text.index("<limit", text.index('<joint name="joint_3"'))
    return text[:start] + text[text.index("/>", start) + 2 :]


def _five_joints(text: str) -> str:
    start = text.index('<joint name="joint_6"')
    joint = text[start : text.index("</joint>", start)]
    return text[:start] + joint.replace('type="revolute"', 'type="fixed"') + text[start + len(joint) :]


def _missing_collision_mesh(text: str) -> str:
    extra = (
        '<visual><geometry><mesh filename="meshes/visual/link_6.dae"/></geometry></visual>'
        '<collision><geometry><mesh filename="meshes/collision/link_6.stl"/></geometry></collision>'
    )
    start = text.index("<collision>")
    return text[:start] + extra + text[start:]


def _gripper(tmp: Path, edit: Callable[[dict], None]) -> Path:
    data = yaml.safe_load(JAW.read_text())
    edit(data)
    path = tmp / "gripper.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _negative_finger(d: dict) -> None:
    d["boxes"][1]["half_extents"] = [0.0105, -0.0065, 0.0275]


def _reversed_opening(d: dict) -> None:
    d["min_opening"], d["max_opening"] = 0.08, 0.0


# ---------------------------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One broken input: the command, the task builder, the exit code and what its one line must say."""

    command: str  # inspect | map | plan
    build: Callable[[Path], Path]  # tmp_path -> task file
    file: str  # the file name the line must name
    says: tuple[str, ...]  # substrings of the error (or warning) line
    code: int = 2
    fix: bool = True  # the line carries "— fix: ..."
    args: tuple[str, ...] = ()


def _copy_bad(name: str) -> Callable[[Path], None]:
    return lambda p: p.write_bytes((BAD / name).read_bytes())


CASES: dict[str, Case] = {
    # --- meshes
    "mesh open": Case(
        "plan",
        lambda t: _mesh_task(t, "open.stl", _open_box),
        "open.stl",
        ("open, not watertight", "mm across", "over the repair limit of 3.46 mm (5% of the part's 69.3 mm"),
    ),
    "mesh three tiny holes (repaired)": Case(
        "inspect",
        lambda t: _mesh_task(t, "holes.stl", _tiny_holes),
        "holes.stl",
        ("repaired: 3 holes filled (area ", " mm²)"),
        code=0,
    ),
    "mesh three tiny holes --strict-mesh": Case(
        "inspect",
        lambda t: _mesh_task(t, "holes.stl", _tiny_holes),
        "holes.stl",
        ("strict mesh intake refuses a mesh with defects: 3 holes (the largest ",),
        args=("--strict-mesh",),
    ),
    "mesh three tiny holes, strict_mesh: true": Case(
        "plan",
        lambda t: _mesh_task(t, "holes.stl", _tiny_holes, strict_mesh=True),
        "holes.stl",
        ("strict mesh intake refuses", "3 holes"),
    ),
    "mesh two bodies": Case(
        "plan",
        lambda t: _mesh_task(t, "two.stl", _two_bodies),
        "two.stl",
        ("2 separate bodies", "64000 mm³ (40×40×40 mm), 8000 mm³ (20×20×20 mm)", "--body largest"),
    ),
    "mesh two bodies --body largest (warning)": Case(
        "inspect",
        lambda t: _mesh_task(t, "two.stl", _two_bodies),
        "two.stl",
        ("kept the largest, 64000 mm³ (40×40×40 mm)", "left out 1: 8000 mm³ (20×20×20 mm)"),
        code=0,
        args=("--body", "largest"),
    ),
    "mesh two bodies, body: largest (warning)": Case(
        "inspect",
        lambda t: _mesh_task(t, "two.stl", _two_bodies, body="largest"),
        "two.stl",
        ("kept the largest", "left out 1: 8000 mm³"),
        code=0,
    ),
    "mesh non-manifold edge": Case(
        "plan",
        lambda t: _mesh_task(t, "touching.stl", _edge_touching_cubes),
        "touching.stl",
        ("non-manifold", "1 edge(s) shared by more than two triangles"),
    ),
    "mesh inverted normals (fixed)": Case(
        "inspect",
        lambda t: _mesh_task(t, "inverted.stl", _inverted),
        "inverted.stl",
        ("normals point inward", "flipped"),
        code=0,
    ),
    "mesh NaN vertex": Case(
        "plan", lambda t: _mesh_task(t, "nan.obj", _nan_obj), "nan.obj", ("NaN or infinite",)
    ),
    "mesh inf vertex": Case(
        "map", lambda t: _mesh_task(t, "inf.stl", _inf_vertex), "inf.stl", ("NaN or infinite",)
    ),
    "mesh zero volume": Case("plan", lambda t: _mesh_task(t, "flat.obj", _flat), "flat.obj", ("no volume",)),
    "mesh in mm read as m (warning)": Case(
        "inspect",
        lambda t: _mesh_task(t, "block_mm.stl", _scaled_cube(40.0)),
        "block_mm.stl",
        ("40 m across", "is it in mm? set object_units: mm", "object_scale: 0.001"),
        code=0,
    ),
    "mesh in m read as mm (warning)": Case(
        "inspect",
        lambda t: _mesh_task(t, "block_m.stl", _scaled_cube(0.04), object_scale=0.001),
        "block_m.stl",
        ("4e-05 m across", "is it in m? set object_units: m", "object_scale"),
        code=0,
    ),
    "mesh: a text file named .stl": Case(
        "plan",
        lambda t: _mesh_task(t, "readme.stl", _copy_bad("not_a_mesh.stl")),
        "readme.stl",
        ("stl",),
    ),
    "mesh: truncated ascii stl": Case(
        "plan", lambda t: _mesh_task(t, "cut.stl", _copy_bad("truncated.stl")), "cut.stl", ("stl",)
    ),
    "mesh: obj faces name missing vertices": Case(
        "plan", lambda t: _mesh_task(t, "garbage.obj", _copy_bad("garbage.obj")), "garbage.obj", ()
    ),
    "mesh: empty file": Case(
        "plan", lambda t: _mesh_task(t, "empty.stl", lambda p: p.write_bytes(b"")), "empty.stl", ()
    ),
    "mesh: 10^6 faces refused, limit named": Case(
        "inspect",
        lambda t: _mesh_task(t, "million.stl", _million_faces),
        "million.stl",
        ("1002252 triangles", f"limit of {MAX_MESH_FACES}"),
    ),
    "mesh: missing file": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(object="parts/nope.stl")),
        "nope.stl",
        ("not found",),
    ),
    # --- URDFs
    "urdf missing file": Case(
        "map", lambda t: _write_task(t, _task_dict(robot="arms/nope.urdf")), "nope.urdf", ("not found",)
    ),
    "urdf malformed XML": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(DATA / "urdf_malformed.urdf"))),
        "urdf_malformed.urdf",
        ("malformed XML",),
    ),
    "urdf missing limits": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(_urdf_variant(t, "nolimit.urdf", _drop_limit)))),
        "nolimit.urdf",
        ("joint_3", "no <limit"),
    ),
    "urdf seven joints": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(DATA / "urdf_seven_joints.urdf"))),
        "urdf_seven_joints.urdf",
        ("7 revolute joints", "only 6-joint"),
    ),
    "urdf five joints": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(robot=str(_urdf_variant(t, "five.urdf", _five_joints)))),
        "five.urdf",
        ("5 revolute joints", "only 6-joint"),
    ),
    "urdf prismatic joint on the chain": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(DATA / "urdf_prismatic.urdf"))),
        "urdf_prismatic.urdf",
        ("prismatic",),
    ),
    "urdf without a closed-form IK (warning)": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(DATA / "robot_skew_wrist.urdf"))),
        "robot_skew_wrist.urdf",
        ("spherical wrist", "numeric IK fallback"),
        code=0,
    ),
    "urdf collision mesh file missing": Case(
        "map",
        lambda t: _write_task(
            t, _task_dict(robot=str(_urdf_variant(t, "meshy.urdf", _missing_collision_mesh)))
        ),
        "meshy.urdf",
        ("link 'base_link'", "meshes/collision/link_6.stl", "not found (looked in", "--package-path"),
    ),
    "urdf entity bomb": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(DATA / "urdf_entity_bomb.urdf"))),
        "urdf_entity_bomb.urdf",
        ("XML entities",),
    ),
    "urdf external entity (XXE)": Case(
        "map",
        lambda t: _write_task(t, _task_dict(robot=str(BAD / "urdf_xxe.urdf"))),
        "urdf_xxe.urdf",
        ("XML entities",),
    ),
    # --- gripper files
    "gripper negative size": Case(
        "inspect",
        lambda t: _write_task(t, _task_dict(gripper=str(_gripper(t, _negative_finger)))),
        "gripper.yaml",
        ("half_extents must be > 0",),
    ),
    "gripper opening range reversed": Case(
        "inspect",
        lambda t: _write_task(t, _task_dict(gripper=str(_gripper(t, _reversed_opening)))),
        "gripper.yaml",
        ("min_opening < max_opening", "[0.08, 0.0]"),
    ),
    "gripper missing file": Case(
        "inspect",
        lambda t: _write_task(t, _task_dict(gripper="hands/nope.yaml")),
        "nope.yaml",
        ("not found",),
    ),
    # --- task files
    "task unknown key": Case(
        "plan",
        lambda t: _write_task(t, {**_task_dict(), "tabel": {"point": [0.5, 0, 0.3]}}),
        "task.yaml",
        ("tabel: unknown key",),
    ),
    "task both grasp and pick in start": Case(
        "plan",
        lambda t: _write_task(
            t,
            _task_dict(
                start={
                    "grasp": {"class": 0, "theta_deg": 40},
                    "pick": {"T_world_object": {"xyz": [0.5, 0, 0.3], "rpy_deg": [0, 0, 0]}},
                }
            ),
        ),
        "task.yaml",
        ("start: give either grasp or pick, not both",),
    ),
    "task class index out of range": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(goal={"grasp": {"class": 99, "theta_deg": [80, 100]}})),
        "task.yaml",
        ("goal.grasp.class: class 99 does not exist",),
    ),
    "task angle range reversed": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(goal={"grasp": {"class": 3, "theta_deg": [200, 100]}})),
        "task.yaml",
        ("goal.grasp.theta_deg", "reversed"),
    ),
    "task table point off the table": Case(
        "plan",
        lambda t: _write_task(
            t, _task_dict(table={"point": [0.55, 0.0, 0.35], "center": [0.0, 0.0], "size": [0.6, 0.6]})
        ),
        "task.yaml",
        ("lies off the table",),
    ),
    "task resolution 0": Case(
        "map",
        lambda t: _write_task(t, _task_dict(resolution={"theta": 0, "phi": 72})),
        "task.yaml",
        ("resolution.theta", "too coarse"),
    ),
    "task resolution absurd": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(resolution={"theta": 72, "phi": 10**6})),
        "task.yaml",
        ("resolution.phi", "too many"),
    ),
    "task --resolution override 0": Case(
        "map",
        lambda t: _write_task(t, _task_dict()),
        "--resolution",
        ("too coarse",),
        args=("--resolution", "0,8"),
    ),
    "task duplicate key": Case(
        "plan",
        lambda t: _write_text(t, "task.yaml", yaml.safe_dump(_task_dict()) + "object: builtin:wedge\n"),
        "task.yaml",
        ("duplicate key",),
    ),
    "task yaml python tag (not executed)": Case(
        "plan",
        lambda t: _write_text(t, "task.yaml", (BAD / "task_python_tag.yaml").read_text()),
        "task.yaml",
        ("not valid YAML", "python/object/apply"),
    ),
    "task theta_deg NaN": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(start={"grasp": {"class": 0, "theta_deg": float("nan")}})),
        "task.yaml",
        ("start.grasp.theta_deg", "finite"),
    ),
    "task negative object_scale": Case(
        "plan", lambda t: _write_task(t, _task_dict(object_scale=-1.0)), "task.yaml", ("object_scale",)
    ),
    "task object_units contradicts object_scale": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(object_units="mm", object_scale=0.01)),
        "task.yaml",
        ("object_scale: 0.01 contradicts object_units: mm (which means object_scale: 0.001)",),
    ),
    "task object_units unknown": Case(
        "plan",
        lambda t: _write_task(t, _task_dict(object_units="MM")),
        "task.yaml",
        ("object_units: unknown unit", "did you mean mm?"),
    ),
    "task strict_mesh not a bool": Case(
        "inspect",
        lambda t: _write_task(t, _task_dict(strict_mesh="yes please")),
        "task.yaml",
        ("strict_mesh: expected true or false",),
    ),
    "task body unknown": Case(
        "inspect",
        lambda t: _write_task(t, _task_dict(body="biggest")),
        "task.yaml",
        ("body: expected one of one, largest",),
    ),
    "task file missing": Case("plan", lambda t: t / "nope.yaml", "nope.yaml", ("task file not found",)),
}

#: The number of broken inputs this suite tries (each is one parametrized case below).
N_BAD_INPUTS = len(CASES)


def _write_text(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def _argv(case: Case, task: Path, out: Path) -> list[str]:
    if case.command == "plan":
        return ["plan", str(task), "--out", str(out / "plan.json"), "--json", *case.args]
    if case.command == "map":
        extra = case.args or ("--resolution", "8,8")
        return ["map", str(task), "--out", str(out), "--json", *extra]
    return ["inspect", str(task), "--json", *case.args]


def _leftovers(out: Path) -> list[str]:
    """Every file in the output folder (a failed run leaves none, not even the built-in part's STL)."""
    if not out.exists():
        return []
    return [p.name for p in sorted(out.rglob("*")) if not p.is_dir()]


def test_the_suite_covers_at_least_25_inputs() -> None:
    assert N_BAD_INPUTS >= 25


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input(name: str, tmp_path: Path, capsys, monkeypatch) -> None:
    case = CASES[name]
    monkeypatch.chdir(tmp_path)  # a yaml tag that ran would write pwned.txt here
    monkeypatch.setenv("REGRASP_CACHE_DIR", str(tmp_path / "cache"))
    task = case.build(tmp_path)
    out = tmp_path / "out"
    code = main(_argv(case, task, out))
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert "Traceback" not in captured.err + captured.out
    assert "internal error" not in captured.err, captured.err
    assert code == case.code, captured.err
    errors = [line for line in err if line.startswith(f"regrasp {case.command}: error: ")]
    others = [line for line in err if line not in errors and not line.startswith("warning: ")]
    assert not others, err
    if case.code == 2:
        assert len(errors) == 1, err
        line = errors[0]
        assert captured.out == ""
        assert not (out / "plan.json").exists() and not (out / "map.npz").exists()
        assert _leftovers(out) == []
    else:
        assert errors == [], err
        hits = [line for line in err if line.startswith("warning: ") and all(s in line for s in case.says)]
        assert len(hits) == 1, err
        line = hits[0]
    assert case.file in line, line
    for text in case.says:
        assert text in line, line
    if case.code == 2 and case.fix:
        assert " — fix: " in line, line
    assert not (tmp_path / "pwned.txt").exists()
