"""The package's own data (built-in robots, grippers, example tasks, JSON Schemas), found through
``importlib.resources`` so that an installed wheel works exactly like a checkout.

Layout of ``regrasp_jax/data/``: ``robots/*.urdf`` (with their ``README.md`` of sources),
``robots/grippers/*.yaml``, ``parts/*.stl``, ``tasks/*.yaml`` (the demo and the examples), ``schemas/*.schema.json``.
"""

from __future__ import annotations

import hashlib
import importlib.resources
from functools import cache
from pathlib import Path


def data_dir(*parts: str) -> Path:
    """A folder or file under ``regrasp_jax/data`` as a real path on disk."""
    root = importlib.resources.files("regrasp_jax").joinpath("data", *parts)
    path = Path(str(root))
    if not isinstance(root, Path) and not path.exists():  # pragma: no cover - zipped installs only
        raise RuntimeError(f"regrasp_jax's data is not on disk ({root}); install the package unzipped")
    return path


def robots_dir() -> Path:
    """The built-in URDFs."""
    return data_dir("robots")


# builtin:NAME → its URDF under `robots_dir`
BUILTIN_ROBOTS = {
    "puma560": "puma560.urdf",
    "irb120": "irb120.urdf",
    "ur5e": "ur5e.urdf",  # UR family closed form (kinematics.ur)
    "panda": "panda.urdf",  # 7R, the Panda family (kinematics.panda)
    "iiwa14": "iiwa14.urdf",  # 7R, the SRS family (kinematics.srs)
    # the same arms as vendors ship them: ROS packages, package:// collision meshes, rounded numbers
    "puma560_mesh": "puma560_description/urdf/puma560.urdf",
    "irb120_mesh": "irb120_description/urdf/irb120.urdf",
    "ur5e_mesh": "ur5e_description/urdf/ur5e.urdf",
    "panda_mesh": "panda_description/urdf/panda.urdf",
}


def builtin_robot(name: str) -> Path | None:
    """The URDF of ``builtin:NAME`` (None for an unknown name)."""
    return (robots_dir() / BUILTIN_ROBOTS[name]).resolve() if name in BUILTIN_ROBOTS else None


def grippers_dir() -> Path:
    """The built-in gripper files."""
    return data_dir("robots", "grippers")


def parts_dir() -> Path:
    """The built-in parts as STL files (written by scripts/make_parts.py from `geometry.parts`)."""
    return data_dir("parts")


def tasks_dir() -> Path:
    """The demo and example task files."""
    return data_dir("tasks")


def schema_path(name: str) -> Path:
    """The JSON Schema of one output, e.g. ``schema_path("plan")`` for ``regrasp-plan/1``."""
    return data_dir("schemas", f"{name}.schema.json")


def example_task(name: str) -> Path:
    """A shipped example task by name, e.g. ``example_task("l_bracket_fig1")`` (``tasks/NAME.yaml``)."""
    path = tasks_dir() / f"{name}.yaml"
    if not path.is_file():
        names = sorted(f.stem for f in tasks_dir().glob("*.yaml"))
        raise FileNotFoundError(f"no example task {name!r}; the examples are {names}")
    return path


def demo_task() -> Path:
    """The task ``regrasp demo`` runs: the paper's Figure 1 scene."""
    return tasks_dir() / "l_bracket_fig1.yaml"


@cache
def package_source_hash() -> str:
    """SHA-256 of every module of the package: an edited kernel never loads an old export, and a client
    never runs in a `regrasp serve` of other code."""
    package = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(package.rglob("*.py")):
        h.update(f.relative_to(package).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()
