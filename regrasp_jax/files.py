"""On-disk cache and atomic file writes (npz without pickles, keyed by a content hash).

The folder is ``$REGRASP_CACHE_DIR``, else ``~/.cache/regrasp_jax``. Every entry stores the hash it was
computed for; an entry that is truncated, tampered with or written by another version is detected on
load and recomputed, never trusted. ``enable_compilation_cache`` puts JAX's persistent compilation cache
in its ``xla`` subfolder (``REGRASP_NO_CACHE=1`` turns both off).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

CACHE_VERSION = 1
# Compiles shorter than this are not written to the persistent compilation cache (eager one-op kernels
# take ~5 ms to compile; reading an entry back costs about as much).
XLA_CACHE_MIN_COMPILE_S = 0.1


def cache_dir() -> Path:
    """The cache folder (created on first use)."""
    root = os.environ.get("REGRASP_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "regrasp_jax"
    path.mkdir(parents=True, exist_ok=True)
    return path


def enable_compilation_cache() -> Path | None:
    """Point JAX's persistent compilation cache at ``cache_dir() / "xla"``; its folder, or None when off.

    Called where a command or pipeline starts (never at import: a library must not change JAX's global
    configuration behind its user's back). Off under ``REGRASP_NO_CACHE=1``; a cache folder the user
    gave JAX itself (``JAX_COMPILATION_CACHE_DIR``) is left alone. Follows ``REGRASP_CACHE_DIR`` when it
    changes between calls. A second process then loads the map kernels instead of compiling them (the
    key covers the program, the compiler options, the JAX version and the device).
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    want = None if os.environ.get("REGRASP_NO_CACHE") == "1" else str(cache_dir() / "xla")
    if getattr(jax.config, "jax_compilation_cache_dir", None) != want:
        jax.config.update("jax_compilation_cache_dir", want)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", XLA_CACHE_MIN_COMPILE_S)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        compilation_cache.reset_cache()  # the next compile opens the folder now configured
    return Path(want) if want else None


def content_hash(*parts: Any) -> str:
    """SHA-256 of JSON-able parts and numpy arrays, in order (a cache key)."""
    h = hashlib.sha256(f"regrasp-cache/{CACHE_VERSION}".encode())
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(str((part.dtype.str, part.shape)).encode())
            h.update(np.ascontiguousarray(part).tobytes())
        elif isinstance(part, bytes):
            h.update(part)
        else:
            h.update(json.dumps(part, sort_keys=True, default=_json_default).encode())
        h.update(b"\x00")
    return h.hexdigest()


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot hash {type(value).__name__}")


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` so that readers see the old file or the whole new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    """``atomic_write_bytes`` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_save_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> Path:
    """Write arrays as a compressed npz (no object arrays, so it loads with allow_pickle=False), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".npz", dir=path.parent)
    os.close(fd)
    try:
        payload: dict[str, Any] = {name: np.asarray(a) for name, a in arrays.items()}
        np.savez_compressed(tmp, **payload)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save_npz(path: Path, arrays: Mapping[str, np.ndarray], *, key: str) -> Path:
    """Write arrays as a compressed npz with its cache key and a checksum of the payload, atomically."""
    payload = {name: np.asarray(a) for name, a in arrays.items()}
    checksum = content_hash(*[payload[k] for k in sorted(payload)], sorted(payload))
    return atomic_save_npz(path, {**payload, "__key__": np.array(key), "__checksum__": np.array(checksum)})


def load_npz(path: Path, *, key: str) -> dict[str, np.ndarray] | None:
    """Arrays of a cache entry written by ``save_npz`` for ``key``; None when missing, stale or corrupt."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception:  # any damage (zlib, npy header, zip directory, truncation) means: recompute
        return None
    stored_key = arrays.pop("__key__", None)
    stored_sum = arrays.pop("__checksum__", None)
    if stored_key is None or stored_sum is None or str(stored_key) != key:
        return None
    if content_hash(*[arrays[k] for k in sorted(arrays)], sorted(arrays)) != str(stored_sum):
        return None
    return arrays
