"""The built wheel works on its own: built from a copy of the checkout, installed into a fresh venv,
run from an empty folder (so nothing of the repository can stand in for what the wheel lacks).

Nothing is downloaded: ``python -m build`` builds the wheel with the running venv's setuptools (no
build isolation), the fresh venv has no pip of its own (the running pip installs into it with
``--python``) and reaches the
dependencies (jax, numpy, torch, ...) through a ``.pth`` file that lists the running venv's
site-packages. A directory a ``.pth`` line adds gets no ``.pth`` processing of its own, so the running
venv's editable install of this repository is not active in the fresh one.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent
DATA_FILES = [
    "regrasp_jax/data/robots/puma560.urdf",
    "regrasp_jax/data/robots/README.md",
    "regrasp_jax/data/robots/grippers/parallel_jaw.yaml",
    "regrasp_jax/data/tasks/l_bracket_fig1.yaml",
    "regrasp_jax/data/schemas/plan.schema.json",
]
COPY_IGNORE = shutil.ignore_patterns(
    ".git", ".venv", "venv", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache", ".mypy_cache",
    ".ruff_cache", ".hypothesis", ".ipynb_checkpoints", "regrasp_demo", "regrasp_out",
)  # fmt: skip


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    kw.setdefault("timeout", 900)
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, (
        f"{' '.join(map(str, cmd))} exited {proc.returncode}\n--- stdout\n{proc.stdout[-4000:]}"
        f"\n--- stderr\n{proc.stderr[-4000:]}"
    )
    return proc


def _pip_version() -> tuple[int, ...]:
    from importlib.metadata import version

    return tuple(int(p) for p in version("pip").split(".")[:2] if p.isdigit())


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the checkout (the build writes build/ and *.egg-info beside its source)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(REPO, src, symlinks=True, ignore=COPY_IGNORE)
    dist = tmp / "dist"
    # `python -m build` with the venv's setuptools (the test extra installs both): nothing is downloaded
    _run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", dist, src])
    wheels = sorted(dist.glob("regrasp_jax-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> dict[str, Path]:
    """A fresh venv with the wheel installed and the running venv's packages visible (no repository)."""
    root = tmp_path_factory.mktemp("venv") / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", root])
    py = root / "bin" / "python"
    purelib = Path(
        _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip()
    )
    outer = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (purelib / "outer_site_packages.pth").write_text("".join(f"{p}\n" for p in outer))
    if _pip_version() >= (22, 3):  # pip --python: the real install, console script included
        _run([
            sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index",
            "--ignore-installed", "--no-warn-script-location", wheel,
        ])  # fmt: skip
        regrasp = [root / "bin" / "regrasp"]
    else:  # an older pip: a wheel is a zip of site-packages
        with zipfile.ZipFile(wheel) as zf:
            zf.extractall(purelib)
        regrasp = [py, "-c", "import sys; from regrasp_jax.apps.cli import main; sys.exit(main())"]
    return {"root": root, "python": py, "purelib": purelib, "regrasp": regrasp}


@pytest.fixture
def outside(tmp_path) -> dict:
    """An empty working folder and an environment with a fresh cache and nothing pointing at the repo."""
    cwd = tmp_path / "empty"
    cwd.mkdir()
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV")
    }
    env.update(
        MPLBACKEND="Agg", REGRASP_CACHE_DIR=str(tmp_path / "cache"), JAX_PLATFORMS="cpu", PYTHONNOUSERSITE="1"
    )
    return {"cwd": cwd, "env": env, "tmp": tmp_path}


def _py(venv, outside, code: str) -> str:
    return _run([venv["python"], "-c", code], cwd=outside["cwd"], env=outside["env"]).stdout


def test_wheel_holds_the_data_files(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [f for f in DATA_FILES if f not in names]
    assert not missing, f"{wheel.name} lacks {missing}"
    source = REPO / "regrasp_jax" / "data"
    every = [
        p.relative_to(REPO).as_posix()
        for p in source.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    ]
    assert not [f for f in every if f not in names], "data files of the checkout missing from the wheel"
    assert not [n for n in names if n.startswith(("tests/", "scripts/", "notebooks/"))], (
        "stray top-level folders"
    )


def test_installed_package_is_the_wheel(venv, outside):
    out = json.loads(
        _py(
            venv,
            outside,
            "import json, regrasp_jax, importlib.metadata as md; "
            "print(json.dumps([regrasp_jax.__file__, md.version('regrasp_jax')]))",
        )
        .strip()
        .splitlines()[-1]
    )
    where = Path(out[0]).resolve()
    assert where.is_relative_to(venv["root"].resolve()), (
        f"regrasp_jax imported from {where}, not the fresh venv"
    )
    assert not where.is_relative_to(REPO), where
    assert out[1] == venv_wheel_version(venv)


def venv_wheel_version(venv) -> str:
    dist_infos = sorted(venv["purelib"].glob("regrasp_jax-*.dist-info"))
    assert len(dist_infos) == 1, dist_infos
    return dist_infos[0].name.removeprefix("regrasp_jax-").removesuffix(".dist-info")


LOAD_ROBOT = """
import json, {module} as M
robot = M.load_robot("builtin:puma560")
print(json.dumps([type(robot).__name__, M.__file__]))
"""


@pytest.mark.parametrize("module", ["regrasp_jax.kinematics.robot", "regrasp_jax"])
def test_builtin_robot_loads_from_the_wheel(venv, outside, module):
    name, where = json.loads(_py(venv, outside, LOAD_ROBOT.format(module=module)).strip().splitlines()[-1])
    assert name == "Robot"
    assert Path(where).resolve().is_relative_to(venv["root"].resolve())


def test_demo_runs_from_the_wheel(venv, outside):
    out = outside["tmp"] / "demo"
    proc = _run(
        [*venv["regrasp"], "demo", "--resolution", "24,24", "--out", out],
        cwd=outside["cwd"],
        env=outside["env"],
    )
    plan = json.loads((out / "plan.json").read_text())
    assert str(plan["schema"]).startswith("regrasp-plan/"), plan.get("schema")
    pictures = sorted(out.glob("*.png"))
    assert pictures, f"no pictures in {sorted(p.name for p in out.iterdir())}\n{proc.stdout}"
    for p in pictures:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
    assert not any(outside["cwd"].iterdir()), "the demo wrote into the working folder"
