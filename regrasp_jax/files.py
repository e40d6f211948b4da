"""Atomic file writes, staged outputs, and cache entries (npz without pickles, keyed by a content hash).

Every writer here writes a hidden temporary beside its destination (``.NAME.XXXX.tmp``) in full, then
renames it into place, so a reader sees the old file or the whole new one, never a part; a write that
fails (a full disk, a read-only folder, Ctrl-C) deletes its temporary and raises. A failed write is an
``OutputWriteError`` (an ``OSError``) naming the destination. Inside ``staged_writes()`` the renames
wait until the block ends, so that a command's outputs appear together or not at all.

Cache entries (``save_npz``, read by ``load_npz``) store the hash they were computed for and a checksum;
an entry that is truncated, tampered with or written by another version is detected on load and
recomputed, never trusted. Where the cache lives is the caller's choice (``maps/store.py``; the command
line uses ``$REGRASP_CACHE_DIR``, see docs/cli.md).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

CACHE_VERSION = 1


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


class OutputWriteError(OSError):
    """A file could not be written: its folder is full, read-only or not a folder, or not ours to write.

    ``filename`` is the destination (not the temporary); ``errno`` and ``strerror`` are the system's.
    """


# The renames held back by the innermost ``staged_writes`` block (None: rename at once).
_STAGED: contextvars.ContextVar[list[tuple[Path, Path]] | None] = contextvars.ContextVar(
    "regrasp_staged_writes", default=None
)


@contextlib.contextmanager
def staged_writes() -> Iterator[None]:
    """Hold back the renames of every atomic write inside the block; do them all when it ends.

    Each file is still written in full to its temporary when its writer is called (so a full disk is
    found there); only the rename into place waits. When the block raises (an error, Ctrl-C), every
    temporary is deleted: none of its files appear, and files of an earlier run stay as they were. The
    renames at the end are metadata only; should one fail, the files renamed before it stay (each
    whole) and the rest are deleted. ``save_npz`` (cache entries) is never held back.
    """
    staged: list[tuple[Path, Path]] = []
    token = _STAGED.set(staged)
    try:
        yield
    except BaseException:
        _discard(staged)
        raise
    finally:
        _STAGED.reset(token)
    for k, (tmp, path) in enumerate(staged):
        try:
            os.replace(tmp, path)
        except BaseException as error:
            _discard(staged[k:])
            if isinstance(error, OSError):
                raise _write_error(error, path) from error
            raise


def _discard(staged: list[tuple[Path, Path]]) -> None:
    for tmp, _ in staged:
        tmp.unlink(missing_ok=True)


def _write_error(error: OSError, path: Path) -> OutputWriteError:
    if isinstance(error, OutputWriteError):
        return error
    return OutputWriteError(error.errno, error.strerror or str(error), str(path))


def _publish(tmp: Path, path: Path, stage: bool) -> None:
    """Rename the written temporary into place, now or at the end of ``staged_writes``."""
    staged = _STAGED.get() if stage else None
    if staged is None:
        os.replace(tmp, path)
    else:
        staged.append((tmp, path))


@functools.cache
def _umask() -> int:
    """The process's umask, read without changing it (Linux), else by setting it back at once."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _write_atomically(path: Path, write: Callable[[Path], None], stage: bool) -> Path:
    """``write(temporary_path)`` then the rename; the temporary is deleted on any failure."""
    path = Path(path)
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        tmp = Path(name)
        try:
            os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a file written in place would not be
        finally:
            os.close(fd)
        write(tmp)
        _publish(tmp, path, stage)
    except BaseException as error:
        if tmp is not None:  # (a temporary already staged is no longer wanted either)
            tmp.unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise _write_error(error, path) from error
        raise
    return path


def atomic_write_bytes(path: Path, data: bytes, *, stage: bool = True) -> Path:
    """Write ``data`` so that readers see the old file or the whole new one, never a part.

    ``stage=False`` renames at once even inside ``staged_writes``.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return _write_atomically(path, write, stage)


def atomic_write_text(path: Path, text: str) -> Path:
    """``atomic_write_bytes`` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


NPZ_LEVEL = 1  # zlib level of the npz files written (np.load reads any)


def atomic_save_npz(path: Path, arrays: Mapping[str, np.ndarray], *, stage: bool = True) -> Path:
    """Write arrays as a compressed npz (no object arrays, so it loads with allow_pickle=False), atomically."""
    payload: dict[str, Any] = {name: np.asarray(a) for name, a in arrays.items()}

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            # np.savez_compressed's zlib level 6 took 0.13 s for a 360² demo map; level 1 takes 0.04 s
            # for a file 1.5x as large (0.26 MB), and a map command writes two (its map and the cache's).
            with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=NPZ_LEVEL) as zf:
                for name, a in payload.items():
                    with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                        np.lib.format.write_array(member, a, allow_pickle=False)
            f.flush()
            os.fsync(f.fileno())

    return _write_atomically(path, write, stage)


def save_npz(path: Path, arrays: Mapping[str, np.ndarray], *, key: str) -> Path:
    """Write a cache entry: arrays as a compressed npz with its key and a checksum, atomically, at once.

    Never held back by ``staged_writes``: a map computed by a run that later fails is still worth keeping.
    """
    payload = {name: np.asarray(a) for name, a in arrays.items()}
    checksum = content_hash(*[payload[k] for k in sorted(payload)], sorted(payload))
    entry = {**payload, "__key__": np.array(key), "__checksum__": np.array(checksum)}
    return atomic_save_npz(path, entry, stage=False)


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
