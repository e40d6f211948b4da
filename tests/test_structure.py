"""The package's structure, read from the source with ``ast`` (no package import except where stated).

* no import cycle among the modules (lazy, function-level imports count as edges);
* no ``module._private`` reach-in across modules (in the package, scripts/ and notebooks/);
* the tests import nothing from scripts/;
* no frozen dataclass hides a private (mutable-cache) field;
* the docs cite only the project (no sibling folders, design notes or tracker issues);
* ``import regrasp_jax`` and ``regrasp --help`` / ``--version`` stay light (fresh subprocesses).

Each check is a plain function of a source tree, so the self-tests at the bottom run it on a small
synthetic tree that breaks the rule and assert that it is caught.
"""

from __future__ import annotations

import ast
import importlib.metadata
import itertools
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PKG_NAME = "regrasp_jax"

# --------------------------------------------------------------------------------------------------
# Source-tree model: which modules exist, and what each file imports.


def _by_location(hits: list[str]) -> list[str]:
    """``file:line: ...`` lines in file, then line order (stable within a line)."""

    def key(h: str):
        f, _, n = h.split(": ")[0].rpartition(":")
        return f, int(n)

    return sorted(hits, key=key)


def _python_files(folder: Path, recursive: bool = True) -> list[Path]:
    if not folder.is_dir():
        return []
    files = folder.rglob("*.py") if recursive else folder.glob("*.py")
    return sorted(p for p in files if "__pycache__" not in p.parts and p.is_file())


def module_table(root: Path, pkg: str = PKG_NAME) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the package (``pkg/a/__init__.py`` -> ``pkg.a``)."""
    table: dict[str, Path] = {}
    for path in _python_files(root / pkg):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        table[".".join(parts)] = path
    return table


def _is_package(module: str, modules: dict[str, Path]) -> bool:
    return modules[module].name == "__init__.py"


def _is_type_checking(test: ast.expr) -> bool:
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    if isinstance(test, ast.Attribute):
        return test.attr == "TYPE_CHECKING"
    return False


def _walk_runtime(tree: ast.AST):
    """``ast.walk`` that skips the bodies of ``if TYPE_CHECKING:`` (their ``else:`` branches still count)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(reversed(node.orelse))
            stack.append(node.test)
            continue
        stack.extend(reversed(list(ast.iter_child_nodes(node))))


@dataclass(frozen=True)
class ImportRecord:
    """One imported name: where it comes from, the package module it loads, the local name it binds."""

    line: int
    source: str  # the module after ``from``, or the module of ``import X``
    name: str | None  # the imported name of ``from X import name``; None for ``import X``
    target: str | None  # the package module this import loads (None when no such module file)
    bound: str | None  # the local name the import binds
    bound_module: str | None  # the package module that local name denotes (None: a plain object)


def _absolute_source(node: ast.ImportFrom, current: str | None, modules: dict[str, Path]) -> str | None:
    if node.level == 0:
        return node.module
    if current is None:  # a relative import outside the package: nothing of ours
        return None
    base = current if _is_package(current, modules) else current.rpartition(".")[0]
    for _ in range(node.level - 1):
        base = base.rpartition(".")[0]
    if not base:
        return None
    return f"{base}.{node.module}" if node.module else base


def _in_pkg(name: str | None, pkg: str) -> bool:
    return name is not None and (name == pkg or name.startswith(pkg + "."))


def file_imports(
    path: Path, modules: dict[str, Path], current: str | None, pkg: str = PKG_NAME
) -> list[ImportRecord]:
    """Every runtime import (module level and function level) of ``pkg`` modules in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: list[ImportRecord] = []
    for node in _walk_runtime(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not _in_pkg(alias.name, pkg):
                    continue
                target = alias.name if alias.name in modules else None
                if alias.asname:  # ``import a.b.c as x`` binds x to a.b.c
                    out.append(ImportRecord(node.lineno, alias.name, None, target, alias.asname, target))
                else:  # ``import a.b.c`` binds a (the top package; attribute chains resolve from there)
                    out.append(ImportRecord(node.lineno, alias.name, None, target, pkg, pkg))
        elif isinstance(node, ast.ImportFrom):
            source = _absolute_source(node, current, modules)
            if not _in_pkg(source, pkg):
                continue
            assert source is not None
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                local = alias.asname or alias.name
                if alias.name != "*" and sub in modules:
                    out.append(ImportRecord(node.lineno, source, alias.name, sub, local, sub))
                else:
                    target = source if source in modules else None
                    out.append(ImportRecord(node.lineno, source, alias.name, target, local, None))
    return out


def module_bindings(records: list[ImportRecord]) -> dict[str, str]:
    """Local name -> package module, for the names an import binds to a module (scope-insensitive)."""
    return {r.bound: r.bound_module for r in records if r.bound and r.bound_module}


# --------------------------------------------------------------------------------------------------
# 1. No import cycle.


def import_graph(root: Path, pkg: str = PKG_NAME) -> dict[tuple[str, str], list[int]]:
    """Edges (importer, imported) -> the importer's line numbers; the top-level facade is no target."""
    modules = module_table(root, pkg)
    edges: dict[tuple[str, str], list[int]] = {}
    for mod, path in modules.items():
        for r in file_imports(path, modules, mod, pkg):
            if r.target is None or r.target == pkg:
                continue
            edges.setdefault((mod, r.target), []).append(r.line)
    return edges


def _strongly_connected(nodes: set[str], succ: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    comps: list[list[str]] = []
    counter = 0
    for start in sorted(nodes):
        if start in index:
            continue
        work = [(start, iter(sorted(succ.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(succ.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    comps.append(sorted(comp))
    return comps


def _simple_cycles(comp: list[str], succ: dict[str, set[str]], limit: int = 200) -> list[list[str]]:
    """The elementary cycles inside one strongly connected component (each listed once, capped)."""
    members = set(comp)
    cycles: list[list[str]] = []
    for i, start in enumerate(comp):  # cycles whose smallest node is ``start``
        allowed = set(comp[i:])
        path = [start]
        iters = [iter(sorted(succ.get(start, set()) & members))]
        while iters:
            for w in iters[-1]:
                if w == start:
                    cycles.append([*path, start])
                    if len(cycles) >= limit:
                        return cycles
                elif w in allowed and w not in path:
                    path.append(w)
                    iters.append(iter(sorted(succ.get(w, set()) & members)))
                    break
            else:
                iters.pop()
                path.pop()
    return cycles


def find_cycles(root: Path, pkg: str = PKG_NAME) -> list[str]:
    """One line per elementary import cycle: ``a (a.py:12) -> b (b.py:3) -> a``."""
    edges = import_graph(root, pkg)
    modules = module_table(root, pkg)
    succ: dict[str, set[str]] = {}
    for a, b in edges:
        succ.setdefault(a, set()).add(b)
    lines = []
    for comp in _strongly_connected(set(modules), succ):
        if len(comp) == 1 and comp[0] not in succ.get(comp[0], set()):
            continue
        for cyc in _simple_cycles(comp, succ):
            hops = []
            for a, b in itertools.pairwise(cyc):
                where = ",".join(str(n) for n in sorted(set(edges[(a, b)])))
                hops.append(f"{a} ({modules[a].relative_to(root)}:{where})")
            lines.append(" -> ".join([*hops, cyc[-1]]))
    return lines


def test_no_import_cycle():
    cycles = find_cycles(REPO)
    assert not cycles, f"{len(cycles)} import cycle(s) (lazy imports count):\n  " + "\n  ".join(cycles)


# --------------------------------------------------------------------------------------------------
# 2. No ``module._private`` across modules.


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _resolve_module_expr(expr: ast.expr, bindings: dict[str, str], modules: dict[str, Path]) -> str | None:
    """The package module an expression such as ``alias`` or ``regrasp_jax.maps.fused`` denotes."""
    if isinstance(expr, ast.Name):
        return bindings.get(expr.id)
    if isinstance(expr, ast.Attribute):
        base = _resolve_module_expr(expr.value, bindings, modules)
        if base is not None and f"{base}.{expr.attr}" in modules:
            return f"{base}.{expr.attr}"
    return None


def private_reach_ins(
    path: Path, root: Path, modules: dict[str, Path], current: str | None, pkg: str = PKG_NAME
) -> list[str]:
    """``file:line: text`` for every private name of another package module that ``path`` uses."""
    rel = path.relative_to(root)
    src = path.read_text(encoding="utf-8")
    src_lines = src.splitlines()
    records = file_imports(path, modules, current, pkg)
    out = []

    def hit(line: int, what: str) -> None:
        out.append(f"{rel}:{line}: {what}    | {src_lines[line - 1].strip()}")

    for r in records:  # (a) from regrasp_jax.x import _name
        if r.name is not None and _private(r.name) and r.bound_module is None and r.source != current:
            hit(r.line, f"imports private {r.name} from {r.source}")
    bindings = module_bindings(records)
    tree = ast.parse(src, filename=str(path))
    for node in _walk_runtime(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):  # (b) alias._name
            mod = _resolve_module_expr(node.value, bindings, modules)
            if mod is not None and mod != current and f"{mod}.{node.attr}" not in modules:
                hit(node.lineno, f"uses private {mod}.{node.attr}")
        elif (  # getattr(alias, "_name") is the same reach-in
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in ("getattr", "setattr", "hasattr", "delattr")
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
            and _private(node.args[1].value)
        ):
            mod = _resolve_module_expr(node.args[0], bindings, modules)
            if mod is not None and mod != current:
                hit(node.lineno, f"{node.func.id} of private {mod}.{node.args[1].value}")
    return out


def all_private_reach_ins(root: Path, pkg: str = PKG_NAME) -> list[str]:
    modules = module_table(root, pkg)
    by_file = {path: mod for mod, path in modules.items()}
    files = [
        *_python_files(root / pkg),
        *_python_files(root / "scripts", False),
        *_python_files(root / "notebooks", False),
    ]
    out = []
    for path in files:
        out += private_reach_ins(path, root, modules, by_file.get(path), pkg)
    return _by_location(out)


def test_no_private_use_across_modules():
    hits = all_private_reach_ins(REPO)
    assert not hits, f"{len(hits)} use(s) of another module's private names:\n  " + "\n  ".join(hits)


# --------------------------------------------------------------------------------------------------
# 3. Tests import nothing from scripts/.

SCRIPT_MODULES = {"_naive_kernel", "_numpy_ik", "_pk_ik", "scripts"}


def _is_sys_path(expr: ast.expr) -> bool:
    return (
        isinstance(expr, ast.Attribute)
        and expr.attr == "path"
        and isinstance(expr.value, ast.Name)
        and expr.value.id == "sys"
    )


def scripts_imports_in_tests(root: Path) -> list[str]:
    """``file:line: what`` for each sys.path change or import of a scripts/ module under tests/."""
    out = []
    for path in _python_files(root / "tests"):
        rel = path.relative_to(root)
        src = path.read_text(encoding="utf-8")
        lines = src.splitlines()
        for node in ast.walk(ast.parse(src, filename=str(path))):
            what = None
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.partition(".")[0] in SCRIPT_MODULES]
                what = f"imports {', '.join(names)}" if names else None
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                if node.module.partition(".")[0] in SCRIPT_MODULES:
                    what = f"imports from {node.module}"
            elif isinstance(node, ast.Call):
                f = node.func
                if isinstance(f, ast.Attribute) and _is_sys_path(f.value):
                    what = f"sys.path.{f.attr}(...)"
                elif isinstance(f, ast.Attribute) and f.attr == "syspath_prepend":
                    what = "monkeypatch.syspath_prepend(...)"
                elif (
                    (isinstance(f, ast.Attribute) and f.attr == "import_module")
                    or (isinstance(f, ast.Name) and f.id in ("import_module", "__import__"))
                ) and node.args:
                    arg = node.args[0]
                    if isinstance(arg, ast.Constant) and str(arg.value).partition(".")[0] in SCRIPT_MODULES:
                        what = f"imports {arg.value} dynamically"
            elif isinstance(node, (ast.Assign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:
                    if _is_sys_path(t) or (isinstance(t, ast.Subscript) and _is_sys_path(t.value)):
                        what = "assigns sys.path"
            if what:
                out.append(f"{rel}:{node.lineno}: {what}    | {lines[node.lineno - 1].strip()}")
    return _by_location(out)


def test_tests_import_nothing_from_scripts():
    hits = scripts_imports_in_tests(REPO)
    assert not hits, (
        "tests reach into scripts/ (move what they need into the package or tests/):\n  " + "\n  ".join(hits)
    )


# --------------------------------------------------------------------------------------------------
# 4. No private field in a frozen dataclass.


def _frozen_dataclass(cls: ast.ClassDef) -> bool:
    for dec in cls.decorator_list:
        if not isinstance(dec, ast.Call):
            continue
        f = dec.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
        if name != "dataclass":
            continue
        for kw in dec.keywords:
            if kw.arg == "frozen" and isinstance(kw.value, ast.Constant) and kw.value.value is True:
                return True
    return False


def _classvar(annotation: ast.expr) -> bool:
    node = annotation.value if isinstance(annotation, ast.Subscript) else annotation
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value.startswith(("ClassVar", "typing.ClassVar"))
    return (isinstance(node, ast.Name) and node.id == "ClassVar") or (
        isinstance(node, ast.Attribute) and node.attr == "ClassVar"
    )


def frozen_private_fields(root: Path, pkg: str = PKG_NAME) -> list[str]:
    """``file:line: Class._field`` for each private field (or private ``object.__setattr__``) of a frozen dataclass."""
    out = []
    for path in _python_files(root / pkg):
        rel = path.relative_to(root)
        for cls in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if not (isinstance(cls, ast.ClassDef) and _frozen_dataclass(cls)):
                continue
            for stmt in cls.body:
                if (
                    isinstance(stmt, ast.AnnAssign)
                    and isinstance(stmt.target, ast.Name)
                    and _private(stmt.target.id)
                    and not _classvar(stmt.annotation)
                ):
                    out.append(f"{rel}:{stmt.lineno}: field {cls.name}.{stmt.target.id}")
            for node in ast.walk(cls):  # a field in all but name: object.__setattr__(self, "_x", ...)
                if (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "__setattr__"
                    and len(node.args) >= 2
                    and isinstance(node.args[1], ast.Constant)
                    and isinstance(node.args[1].value, str)
                    and _private(node.args[1].value)
                ):
                    out.append(f"{rel}:{node.lineno}: {cls.name} sets hidden attribute {node.args[1].value}")
    return _by_location(out)


def test_no_private_field_in_frozen_dataclass():
    hits = frozen_private_fields(REPO)
    assert not hits, "frozen dataclasses with a hidden (cache) attribute:\n  " + "\n  ".join(hits)


# --------------------------------------------------------------------------------------------------
# 5. The docs cite only the project.

FORBIDDEN_CITATIONS = [
    re.compile(r"\.\./shared", re.IGNORECASE),
    re.compile(r"DESIGN\.md", re.IGNORECASE),
    re.compile(r"PAPER\.md", re.IGNORECASE),
    re.compile(r"\bissue\s*#?\d+", re.IGNORECASE),
    re.compile(r"\(#\d+\)"),
]
SKIP_DIRS = {"__pycache__", ".ipynb_checkpoints", ".pytest_cache", ".mypy_cache", ".ruff_cache"}


def _text_files(root: Path, folders: list[str], files: list[str]) -> list[Path]:
    out: dict[Path, Path] = {}
    for name in files:
        if (root / name).is_file():
            out[(root / name).resolve()] = root / name
    for name in folders:
        for dirpath, dirnames, filenames in os.walk(root / name):  # symlinked folders are not followed
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.endswith(".egg-info"))
            for fn in sorted(filenames):
                p = Path(dirpath) / fn
                if p.is_file():
                    out.setdefault(p.resolve(), p)
    return list(out.values())


def forbidden_citations(root: Path) -> list[str]:
    out = []
    for path in _text_files(root, [PKG_NAME, "docs", "scripts", "notebooks"], ["README.md"]):
        data = path.read_bytes()
        if b"\0" in data:
            continue  # binary (pictures, arrays)
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            for pat in FORBIDDEN_CITATIONS:
                m = pat.search(line)
                if m:
                    out.append(f"{path.relative_to(root)}:{n}: {m.group(0)!r}    | {line.strip()[:160]}")
    return _by_location(out)


def test_docs_cite_only_the_project():
    hits = forbidden_citations(REPO)
    assert not hits, "references outside the project (sibling folders, design notes, tracker issues):\n  " + (
        "\n  ".join(hits)
    )


# --------------------------------------------------------------------------------------------------
# 6. Light imports (fresh interpreters: the test process itself has everything loaded).


def _fresh_python(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    env["MPLBACKEND"] = "Agg"
    env["REGRASP_CACHE_DIR"] = str(tmp_path / "cache")
    return subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )


def _loaded(modules: list[str], roots: tuple[str, ...]) -> list[str]:
    return sorted({m.partition(".")[0] for m in modules if m.partition(".")[0] in roots})


IMPORT_PKG = "import json, sys\nimport regrasp_jax\nprint(json.dumps(sorted(sys.modules)))\n"


def _modules_after_import(tmp_path: Path) -> list[str]:
    proc = _fresh_python(IMPORT_PKG, tmp_path)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_import_is_light(tmp_path):
    heavy = _loaded(_modules_after_import(tmp_path), ("torch", "matplotlib"))
    assert not heavy, f"`import regrasp_jax` loads {heavy}"


def test_import_is_light_trimesh_optax(tmp_path):
    heavy = _loaded(_modules_after_import(tmp_path), ("trimesh", "optax"))
    assert not heavy, f"`import regrasp_jax` loads {heavy}"


CLI = """
import contextlib, io, json, sys
from regrasp_jax.apps.cli import main
buf = io.StringIO()
code = None
with contextlib.redirect_stdout(buf):
    try:
        code = main([{flag!r}])
    except SystemExit as e:
        code = e.code
print(json.dumps({{"code": code, "stdout": buf.getvalue(), "modules": sorted(sys.modules)}}))
"""


def _run_cli_flag(flag: str, tmp_path: Path) -> dict:
    proc = _fresh_python(CLI.format(flag=flag), tmp_path)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("flag", ["--help", "--version"])
def test_cli_help_and_version_are_light(flag, tmp_path):
    res = _run_cli_flag(flag, tmp_path)
    assert res["code"] in (0, None), f"regrasp {flag} exited {res['code']}"
    heavy = _loaded(res["modules"], ("jax", "torch", "matplotlib", "trimesh"))
    assert not heavy, f"`regrasp {flag}` loads {heavy}"


def test_cli_version_prints_the_distribution_version(tmp_path):
    res = _run_cli_flag("--version", tmp_path)
    assert res["code"] in (0, None), f"regrasp --version exited {res['code']}"
    assert res["stdout"].strip() == f"regrasp_jax {importlib.metadata.version('regrasp_jax')}"


# --------------------------------------------------------------------------------------------------
# Self-tests: every checker above catches a synthetic offender (so a green run means something).


def _where(hits: list[str]) -> list[str]:
    """The ``file:line`` of each hit."""
    return [h.split(": ")[0] for h in hits]


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def test_selftest_cycles_are_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "regrasp_jax/__init__.py": "from regrasp_jax.a import x\nfrom regrasp_jax.pkg import m\n",
            "regrasp_jax/a.py": "import regrasp_jax\nfrom regrasp_jax import b\nx = 1\n",
            "regrasp_jax/b.py": "def f():\n    from regrasp_jax.c import y\n",  # lazy edge
            "regrasp_jax/c.py": "from . import a\ny = 2\n",  # relative edge closes a -> b -> c -> a
            "regrasp_jax/pkg/__init__.py": "",
            "regrasp_jax/pkg/m.py": "import regrasp_jax.pkg as p\nfrom typing import TYPE_CHECKING\n"
            "if TYPE_CHECKING:\n    from regrasp_jax.d import z\n",
            "regrasp_jax/pkg/n.py": "from ..pkg import m\n",
            "regrasp_jax/d.py": "from regrasp_jax.pkg.m import p\n",  # only a TYPE_CHECKING edge back
            "regrasp_jax/e.py": "from regrasp_jax.pkg import n\n",
            "regrasp_jax/pkg/o.py": "import regrasp_jax.e\n",  # o -> e -> pkg.n -> pkg.m -> pkg: no cycle
        },
    )
    edges = import_graph(root)
    assert ("regrasp_jax.pkg.m", "regrasp_jax.pkg") in edges  # a package is its __init__
    assert ("regrasp_jax.pkg.n", "regrasp_jax.pkg.m") in edges  # ``from ..pkg import m`` is the module
    assert ("regrasp_jax.pkg.m", "regrasp_jax.d") not in edges  # TYPE_CHECKING
    assert not any(b == "regrasp_jax" for _, b in edges)  # the facade is no target
    cycles = find_cycles(root)
    assert len(cycles) == 1 and cycles[0].startswith("regrasp_jax.a (regrasp_jax/a.py:2) -> regrasp_jax.b"), (
        cycles
    )
    # pkg -> o -> e -> n -> m -> pkg closes a second cycle
    _tree(root, {"regrasp_jax/pkg/__init__.py": "from regrasp_jax.pkg.o import *\n"})
    assert len(find_cycles(root)) == 2


def test_selftest_private_reach_ins_are_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "regrasp_jax/__init__.py": "__version__ = '0'\n",
            "regrasp_jax/_typing.py": "A = int\n",
            "regrasp_jax/pkg/__init__.py": "",
            "regrasp_jax/pkg/mod.py": "_secret = 1\nprint(_secret)\n",
            "regrasp_jax/ok.py": "from regrasp_jax import _typing\nfrom regrasp_jax._typing import A\n"
            "import regrasp_jax\nprint(regrasp_jax.__version__, _typing.A)\n"
            "from regrasp_jax.pkg import mod\nprint(mod.__name__)\n",
            "regrasp_jax/bad.py": "from regrasp_jax.pkg.mod import _secret\n"  # (a)
            "import regrasp_jax.pkg.mod as alias\nprint(alias._secret)\n"  # (b) import ... as
            "def f():\n    from regrasp_jax.pkg import mod as M\n    return M._secret\n"  # (b) lazy from-import
            "import regrasp_jax.pkg.mod\nprint(regrasp_jax.pkg.mod._secret)\n"  # (b) dotted chain
            "from regrasp_jax import pkg\nprint(getattr(pkg.mod, '_secret'))\n",  # getattr
            "scripts/s.py": "from .x import _y\nfrom regrasp_jax.pkg import mod as _m\nprint(_m._secret)\n",
            "notebooks/n.py": "from regrasp_jax.pkg.mod import _secret as s\n",
            "tests/test_x.py": "from regrasp_jax.pkg.mod import _secret\n",  # tests may test private helpers
        },
    )
    hits = all_private_reach_ins(root)
    where = _where(hits)
    assert where == [
        "notebooks/n.py:1",
        "regrasp_jax/bad.py:1",
        "regrasp_jax/bad.py:3",
        "regrasp_jax/bad.py:6",
        "regrasp_jax/bad.py:8",
        "regrasp_jax/bad.py:10",
        "scripts/s.py:3",
    ], hits


def test_selftest_scripts_imports_are_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "tests/test_a.py": "import sys\nsys.path.insert(0, 'scripts')\nimport _naive_kernel as NK\n",
            "tests/test_b.py": "from _pk_ik import f\nimport importlib\nimportlib.import_module('_numpy_ik')\n",
            "tests/test_c.py": "import sys\nsys.path[:0] = ['x']\nsys.path += ['y']\n",
            "tests/test_ok.py": "from pathlib import Path\nTASK = Path('scripts') / 'tasks' / 'x.yaml'\n"
            "NAMES = ['_naive_kernel']\n",
        },
    )
    where = _where(scripts_imports_in_tests(root))
    assert where == [
        "tests/test_a.py:2",
        "tests/test_a.py:3",
        "tests/test_b.py:1",
        "tests/test_b.py:3",
        "tests/test_c.py:2",
        "tests/test_c.py:3",
    ]


def test_selftest_frozen_private_fields_are_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "regrasp_jax/__init__.py": "",
            "regrasp_jax/m.py": "import dataclasses\nfrom dataclasses import dataclass, field\nfrom typing import ClassVar\n"
            "@dataclass(frozen=True, eq=False)\nclass A:\n    x: int\n    _cache: dict = field(default_factory=dict)\n"
            "    _K: ClassVar[int] = 3\n"
            "@dataclasses.dataclass(frozen=True)\nclass B:\n    y: int\n"
            "    def __post_init__(self):\n        object.__setattr__(self, '_memo', {})\n"
            "        object.__setattr__(self, 'y', int(self.y))\n"
            "@dataclass\nclass C:\n    _ok: int = 0\n",
        },
    )
    where = _where(frozen_private_fields(root))
    assert where == ["regrasp_jax/m.py:7", "regrasp_jax/m.py:13"]


def test_selftest_forbidden_citations_are_found(tmp_path):
    root = _tree(
        tmp_path,
        {
            "README.md": "See DESIGN.md.\nFixed in (#12).\nok: tissue 3, issues\n",
            "regrasp_jax/a.py": "# per Issue #7\n# see ../shared/x\n",
            "docs/x.md": "paper.md says\n",
            "scripts/s.py": "# issue 9 of the tracker\n",
            "notebooks/n.py": "x = 1\n",
            "tests/t.py": "# issue 5 (tests are not docs)\n",
        },
    )
    (root / "docs" / "p.png").write_bytes(b"\x89PNG\0issue 4")
    where = _where(forbidden_citations(root))
    assert where == [
        "README.md:1",
        "README.md:2",
        "docs/x.md:1",
        "regrasp_jax/a.py:1",
        "regrasp_jax/a.py:2",
        "scripts/s.py:1",
    ]
