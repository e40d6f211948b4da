"""Traced kernels kept on disk (``jax.export``): a new process loads a model's kernels instead of tracing them.

Tracing and lowering the map kernels costs seconds in every process, even when XLA's persistent
compilation cache already holds the compiled programs. A kernel of a `MapModel` closes over the
model's arrays as constants, so its exported StableHLO is a pure function of

- the model's content: every array, number and string of the ``MapModel`` and of its robot (what a
  kernel can read when it is traced; `fingerprint` refuses an object it does not know, so nothing is
  left out of the key silently),
- the kernel's name, its arguments' tree, shapes and dtypes, JAX's 64-bit mode,
- the package's source, JAX's version and the backend,

and is stored under the hash of all of these. Loading one costs a file read; the program it lowers to is
then found in the compilation cache like any other. Kernels on more than one device are not stored
(their export would fix the device count); they trace as before.

The folder is set by `set_folder` (the CLI's cache, or `maps.driver.enable_compilation_cache`): a library
call writes nothing unless its caller asked for a cache.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from regrasp_jax.resources import package_source_hash

_folder: Path | None = None
SUFFIX = ".jaxexport"


def set_folder(folder: Path | None) -> None:
    """Keep exported kernels in ``folder`` (None: trace in every process)."""
    global _folder
    _folder = None if folder is None else Path(folder)


def folder() -> Path | None:
    """Where exported kernels are kept now (None: nowhere)."""
    return _folder


def _feed(h: Any, obj: Any, skip: frozenset[str]) -> None:
    if obj is None or isinstance(obj, bool | int | float | str | bytes):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif isinstance(obj, np.ndarray | jax.Array | np.generic):
        a = np.asarray(obj)
        h.update(f"array:{a.dtype.str}:{a.shape};".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    elif isinstance(obj, np.dtype) or (isinstance(obj, type) and issubclass(obj, np.generic)):
        h.update(f"dtype:{np.dtype(obj).str};".encode())
    elif isinstance(obj, type) and hasattr(obj, "dtype"):  # jnp.float32 and the like
        h.update(f"dtype:{np.dtype(obj.dtype).str};".encode())
    elif isinstance(obj, Path):
        h.update(f"path:{obj.as_posix()};".encode())
    elif isinstance(obj, tuple | list):
        h.update(f"seq:{len(obj)}[".encode())
        for x in obj:
            _feed(h, x, frozenset())
        h.update(b"]")
    elif isinstance(obj, dict):
        h.update(f"dict:{len(obj)}{{".encode())
        for k in sorted(obj, key=repr):
            _feed(h, k, frozenset())
            _feed(h, obj[k], frozenset())
        h.update(b"}")
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(f"dc:{type(obj).__module__}.{type(obj).__qualname__}(".encode())
        for f in dataclasses.fields(obj):
            if f.name not in skip:
                h.update(f.name.encode())
                _feed(h, getattr(obj, f.name), frozenset())
        h.update(b")")
    else:
        raise TypeError(f"cannot fingerprint a {type(obj).__qualname__}")


def fingerprint(obj: Any, skip: tuple[str, ...] = ()) -> str:
    """SHA-256 of a tree of dataclasses, arrays, numbers and strings (``skip``: top-level fields left out).

    `TypeError` for anything else (a callable, a mesh object): the caller then does not store.
    """
    h = hashlib.sha256()
    _feed(h, obj, frozenset(skip))
    return h.hexdigest()


def _abstract(leaf: Any) -> jax.ShapeDtypeStruct:
    aval = jax.typeof(leaf)
    return jax.ShapeDtypeStruct(aval.shape, aval.dtype, weak_type=aval.weak_type)


class StoredKernel:
    """``jax.jit(fn)`` whose traced program is exported to, and loaded from, the folder (`set_folder`).

    ``fn`` takes the kernel's arguments (any pytree of arrays); ``model_digest`` is the `fingerprint` of
    everything ``fn`` closes over (None: never stored). Called like the jitted function, and ``lower``
    gives an object whose ``compile()`` is called with the same arguments.
    """

    def __init__(
        self,
        name: str,
        fn: Callable[..., Any],
        model_digest: str | None,
        compiler_options: dict[str, Any] | None,
    ):
        self.name = name
        self._fn = fn
        self._digest = model_digest
        self._options = compiler_options
        self._plain = jax.jit(fn, compiler_options=compiler_options)
        self._by_signature: dict[Any, Callable[..., Any]] = {}
        self.loaded = 0  # exports read from the folder (for tests and benchmarks)
        self.exported = 0  # exports written

    def _flat(self, args: tuple) -> tuple[Callable[..., Any] | None, list[Any]]:
        leaves, treedef = jax.tree.flatten(args)
        store = _folder
        if store is None or self._digest is None or jax.device_count() != 1:
            return None, leaves
        avals = tuple(_abstract(x) for x in leaves)
        signature = (store, str(treedef), tuple((a.shape, a.dtype.str, a.weak_type) for a in avals))
        fn = self._by_signature.get(signature)
        if fn is None:
            fn = self._by_signature[signature] = self._load_or_export(store, treedef, avals)
        return fn, leaves

    def _load_or_export(self, store: Path, treedef: Any, avals: tuple) -> Callable[..., Any]:
        from jax import export

        key = hashlib.sha256(
            repr(
                (
                    "kernel",
                    self.name,
                    self._digest,
                    str(treedef),
                    [(a.shape, a.dtype.str, a.weak_type) for a in avals],
                    bool(jax.config.read("jax_enable_x64")),
                    jax.__version__,
                    jax.default_backend(),
                    package_source_hash(),
                )
            ).encode()
        ).hexdigest()
        path = store / f"{self.name}-{key[:32]}{SUFFIX}"
        exp = None
        try:
            exp = export.deserialize(bytearray(path.read_bytes()))
            self.loaded += 1
        except FileNotFoundError:
            pass
        except Exception:  # a truncated or foreign file: export again over it
            exp = None
        if exp is None:
            fn = self._fn
            exp = export.export(
                jax.jit(lambda *leaves: fn(*jax.tree.unflatten(treedef, leaves))),
                platforms=[jax.default_backend()],
            )(*avals)
            _write_atomic(path, bytes(exp.serialize()))
            self.exported += 1
        return jax.jit(exp.call, compiler_options=self._options)

    def __call__(self, *args: Any) -> Any:
        fn, leaves = self._flat(args)
        return self._plain(*args) if fn is None else fn(*leaves)

    def lower(self, *args: Any) -> Any:
        fn, leaves = self._flat(args)
        if fn is None:
            return self._plain.lower(*args)
        return _FlatLowered(fn.lower(*leaves))  # type: ignore[attr-defined]


class _FlatLowered:
    """A lowered exported kernel whose compiled form takes the kernel's own (unflattened) arguments."""

    def __init__(self, lowered: Any):
        self._lowered = lowered

    def compile(self) -> Callable[..., Any]:
        compiled = self._lowered.compile()
        return lambda *args: compiled(*jax.tree.leaves(args))


def _write_atomic(path: Path, data: bytes) -> None:
    """``data`` into ``path`` through a temporary file (a reader never sees half an export)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        pass  # an unwritable folder costs the next process a trace, never this answer
