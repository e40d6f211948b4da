"""The README has exactly two set-up commands, and .ci/run runs exactly them.

The first (set up and run the demo) installs the package with no extra: only what it runs on, so a new
user waits for no test tool. The second (the tests) installs the ``test`` extra itself. So that the
first stays enough for the demo, every third-party module the package imports must come with its
main dependencies, never only with an extra.
"""

from __future__ import annotations

import ast
import importlib.metadata as md
import re
import sys
from pathlib import Path

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "regrasp_jax"
# modules the package imports that its main dependencies need not provide, each with its reason
OPTIONAL_IMPORTS = {
    "IPython": "only in Explorer.show(), which draws into a notebook: the notebook's kernel has it",
    # regrasp sweep's own extra; without it the command says `pip install "regrasp_jax[sweep]"` (exit 2)
    "dask": "the sweep extra (regrasp_jax/apps/sweep.py)",
    "distributed": "the sweep extra (regrasp_jax/apps/sweep.py)",
    "pyarrow": "the sweep extra (regrasp_jax/apps/sweep.py)",
}


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    setup = text.split("## Command line")[0]
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", setup, flags=re.S)]


def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_readme_has_two_setup_commands() -> None:
    commands = _readme_commands()
    assert len(commands) == 2
    assert "pip install" in commands[0] and commands[0].endswith("regrasp demo")
    assert "pytest" in commands[1]


def test_ci_runs_the_readme_commands() -> None:
    ci = [
        line.strip()
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line.strip() and not line.startswith(("#", "set ", "cd ", "command -v "))
    ]
    assert ci == _readme_commands()


def test_first_command_installs_no_extra_and_second_the_test_extra() -> None:
    first, second = _readme_commands()
    assert "[" not in first, f"the demo's set-up installs an extra: {first}"
    assert re.search(r'pip install (\S+ )*(-e )?"\.\[test\]"', second), second
    assert second.index("pip install") < second.index("pytest")
    extras = _project()["optional-dependencies"]
    test_tools = {Requirement(r).name for r in extras["test"]}
    assert {"pytest", "hypothesis", "jsonschema", "build", "nbclient", "ipykernel"} <= test_tools


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _main_closure() -> set[str]:
    """Every distribution the main dependencies pull in (installed metadata, markers evaluated, no extra)."""
    env = default_environment()
    seen: set[str] = set()
    todo = [Requirement(r) for r in _project()["dependencies"]]
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate({**env, "extra": ""}):
            continue
        name = _normal(req.name)
        if name in seen:
            continue
        seen.add(name)
        try:
            todo += [Requirement(r) for r in md.requires(req.name) or []]
        except md.PackageNotFoundError:
            pass  # not installed here: the import check below names what is missing
    return seen


def _imported_modules() -> dict[str, str]:
    """Top-level modules imported anywhere in the package (absolute imports), each with one file."""
    found: dict[str, str] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], str(path.relative_to(ROOT)))
    return found


def test_the_package_imports_only_its_main_dependencies() -> None:
    main = _main_closure()
    providers = md.packages_distributions()
    wrong = []
    for module, where in sorted(_imported_modules().items()):
        if module in sys.stdlib_module_names or module in ("regrasp_jax", "__future__"):
            continue
        if module in OPTIONAL_IMPORTS:
            continue
        dists = {_normal(d) for d in providers.get(module, [])}
        if not dists & main:
            wrong.append(f"{module} ({where}): from {sorted(dists) or 'nothing installed'}")
    assert not wrong, "imported by the package but not in its main dependencies: " + "; ".join(wrong)
