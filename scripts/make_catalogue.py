"""Write the shipped catalogue ``scripts/catalogues/``: 24 generated parts and ``catalogue.yaml``.

Boxes, L-, T- and U-profiles, wedges and prisms of assorted sizes, each an extruded polygon (watertight,
a few dozen triangles), sized for the built-in 80 mm parallel jaw. They are written as real mesh files
in three flavours, as a part library would hold them: STL in metres (``parts/m/``), STL in millimetres
(``parts/mm/``, read with ``object_scale: 0.001``) and OFF in metres (``parts/off/``). Run
``python scripts/make_catalogue.py`` after changing a part; ``regrasp sweep
scripts/catalogues/catalogue.yaml --out DIR`` sweeps it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh
import yaml
from shapely.geometry import Polygon

FOLDER = Path(__file__).resolve().parent / "catalogues"
MM = 1e-3

LAYOUTS = [
    {"x": 0.50, "y": -0.10, "z": 0.35},
    {"x": 0.60, "y": -0.10, "z": 0.35},
    {"x": 0.50, "y": 0.10, "z": 0.35},
    {"x": 0.60, "y": 0.10, "z": 0.35},
]


def box(a: float, b: float) -> list[tuple[float, float]]:
    """A rectangle a × b (mm)."""
    return [(0, 0), (a, 0), (a, b), (0, b)]


def l_profile(a: float, b: float, t: float) -> list[tuple[float, float]]:
    """An L: legs a and b (mm), thickness t."""
    return [(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)]


def t_profile(w: float, h: float, t: float) -> list[tuple[float, float]]:
    """A T: bar w wide, stem h tall (mm), thickness t."""
    s = t / 2
    return [
        (-s, 0),
        (s, 0),
        (s, h - t),
        (w / 2, h - t),
        (w / 2, h),
        (-w / 2, h),
        (-w / 2, h - t),
        (-s, h - t),
    ]


def u_profile(w: float, h: float, t: float) -> list[tuple[float, float]]:
    """A U: w wide, h tall (mm), walls and floor t thick."""
    return [(0, 0), (w, 0), (w, h), (w - t, h), (w - t, t), (t, t), (t, h), (0, h)]


def wedge(base: float, h: float, apex: float) -> list[tuple[float, float]]:
    """A triangle: base (mm), height h, apex at ``apex`` along the base."""
    return [(0, 0), (base, 0), (apex, h)]


def regular(n: int, across: float) -> list[tuple[float, float]]:
    """A regular n-gon ``across`` mm between opposite flats (or vertex to flat, n odd)."""
    r = across / 2 / math.cos(math.pi / n)
    return [(r * math.cos(2 * math.pi * k / n), r * math.sin(2 * math.pi * k / n)) for k in range(n)]


# name: (profile in mm, extrusion depth in mm, flavour)
PARTS: dict[str, tuple[list[tuple[float, float]], float, str]] = {
    "box_20x30x40": (box(20, 30), 40, "m"),
    "box_40x40x15": (box(40, 40), 15, "mm"),
    "box_25x50x60": (box(25, 50), 60, "off"),
    "box_35x35x35": (box(35, 35), 35, "m"),
    "plate_60x50x8": (box(60, 50), 8, "mm"),
    "l_50x40x10": (l_profile(50, 40, 10), 30, "m"),
    "l_60x60x12": (l_profile(60, 60, 12), 40, "mm"),
    "l_35x50x8": (l_profile(35, 50, 8), 25, "off"),
    "l_70x30x15": (l_profile(70, 30, 15), 35, "m"),
    "t_60x50x10": (t_profile(60, 50, 10), 30, "m"),
    "t_50x40x12": (t_profile(50, 40, 12), 40, "mm"),
    "t_70x45x14": (t_profile(70, 45, 14), 25, "off"),
    "u_50x40x19": (u_profile(50, 40, 19), 50, "m"),
    "u_60x30x22": (u_profile(60, 30, 22), 40, "mm"),
    "u_45x45x16": (u_profile(45, 45, 16), 30, "off"),
    "wedge_50x30": (wedge(50, 30, 15), 40, "m"),
    "wedge_60x25": (wedge(60, 25, 30), 30, "mm"),
    "wedge_40x40": (wedge(40, 40, 0), 35, "off"),
    "prism_tri_40": (regular(3, 40), 45, "m"),
    "prism_hex_30": (regular(6, 30), 40, "mm"),
    "prism_hex_45": (regular(6, 45), 25, "off"),
    "prism_oct_40": (regular(8, 40), 30, "m"),
    "prism_pent_35": (regular(5, 35), 40, "mm"),
    "prism_sq_28": (regular(4, 28), 55, "off"),
}


def part_mesh(profile_mm: list[tuple[float, float]], depth_mm: float) -> trimesh.Trimesh:
    """The extruded profile, in metres, centred on its bounding box."""
    mesh = trimesh.creation.extrude_polygon(Polygon([(x * MM, y * MM) for x, y in profile_mm]), depth_mm * MM)
    mesh.merge_vertices()
    if mesh.volume < 0:
        mesh.invert()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    return mesh


def write_part(name: str, mesh: trimesh.Trimesh, flavour: str) -> Path:
    """The part's file: STL (m or mm) or OFF (m)."""
    folder = FOLDER / "parts" / flavour
    folder.mkdir(parents=True, exist_ok=True)
    if flavour == "off":
        path = folder / f"{name}.off"
        lines = ["OFF", f"{len(mesh.vertices)} {len(mesh.faces)} 0"]
        lines += [" ".join(f"{v:.6g}" for v in vertex) for vertex in np.asarray(mesh.vertices)]
        lines += ["3 " + " ".join(str(int(i)) for i in face) for face in np.asarray(mesh.faces)]
        path.write_text("\n".join(lines) + "\n")
        return path
    if flavour == "mm":
        mesh = mesh.copy()
        mesh.apply_scale(1.0 / MM)  # a CAD export in millimetres
    path = folder / f"{name}.stl"
    path.write_bytes(trimesh.exchange.stl.export_stl(mesh))
    return path


def catalogue() -> dict:
    """The catalogue file's mapping."""
    return {
        "robot": "builtin:puma560",
        "gripper": "builtin:parallel_jaw",
        "table": {"point": [0.55, 0.0, 0.35], "size": [0.6, 0.6]},
        "resolution": {"theta": 36, "phi": 36},
        "layouts": LAYOUTS,
        "parts": [
            {"object": "parts/m/*.stl"},
            {"object": "parts/mm/*.stl", "object_scale": 0.001},
            {"object": "parts/off/*.off"},
        ],
    }


def main() -> None:
    """Write every part and the catalogue file."""
    for name, (profile, depth, flavour) in PARTS.items():
        print(write_part(name, part_mesh(profile, depth), flavour))
    path = FOLDER / "catalogue.yaml"
    header = "# Written by scripts/make_catalogue.py: 24 parts, 4 layouts (regrasp sweep, docs/cli.md).\n"
    path.write_text(header + yaml.safe_dump(catalogue(), sort_keys=False, default_flow_style=None))
    print(path)


if __name__ == "__main__":
    main()
