"""The map driver: which kernels run on which rows, in fixed-size chunks, on which devices.

It owns everything with state: the jitted functions and device buffers of each model (a typed
`KernelCache`, looked up by `kernels_for`), XLA's compiler options, sharding over the local devices,
asynchronous dispatch, the background compile of the close-call path, and the close calls themselves.
Kernels live in `maps.fused` (fast) and `maps.reference` (one definition of each constraint).
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import functools
import hashlib
import math
import os
import threading
import weakref
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from regrasp_jax.files import load_npz, save_npz
from regrasp_jax.kinematics.ik import family_of, ik_kernel
from regrasp_jax.maps import fused, persist
from regrasp_jax.maps import reference as ref
from regrasp_jax.maps.fused import ROW_BLOCKED, ROW_UNDECIDED, FusedTables
from regrasp_jax.maps.types import CONTACT_AREA, HAND_OBJECT, HAND_TABLE, Layout, MapModel
from regrasp_jax.tolerances import close_call_band

MEMORY_BUDGET = 256 * 2**20  # bytes of per-cell temporaries a chunk may use (the peak is a few of these)


BYTES_PER_CELL = 6_000  # measured scale of the per-cell temporaries of `cells` (float32, 8 branches)


# Per IK candidate, what one cell of the reference predicate (`maps.reference.cell_codes`) holds in
# memory, XLA's buffers counted: sized on the Panda task (128 candidates, 13 capsules, float32, 2 threads)
# so that its 12 x 12 and 36 x 36 maps peak at 0.6 GB of RSS (1.8 GB at the fused kernels'
# BYTES_PER_CELL, no faster); an arm of more candidates than a 6R arm's 8 sizes its chunks by it
# (`reference_bytes_per_cell`).
REFERENCE_BYTES_PER_CANDIDATE = 6_000


# Cells per call of the Panda's fused kernel (`fused.cells_panda`): its compile is ~20 s, its cells
# ~10² times an OPW arm's; a chunk of this size is ~0.1-0.3 s of work
PANDA_CHUNK_CELLS = 4096


CLOSE_CALL_BATCH = 256  # cells per `cell_verdict` call, 8 IK candidates (fixed shape: one compile)


# (cell, IK candidate) pairs per `cell_verdict` call: an arm of more candidates than 8 gets fewer cells
# per call (`close_call_batch`). The reference's temporaries grow with the pairs, and past the cache
# its time per cell does too: the Panda's 128 candidates took 0.7 ms a cell in calls of 16 cells, 1.5-3.4
# ms in calls of 256 (its 302 close calls of the 36 x 36 demo map, warm, best of 3, float64).
CLOSE_CALL_PAIRS = CLOSE_CALL_BATCH * 8


IN_FLIGHT = 8  # map chunks dispatched ahead of the one being read back (JAX dispatch is asynchronous)


MAX_HOST_THREADS = 8  # kernel calls run at once on a CPU backend (at most; `host_threads`)


RESULTS_KEPT = 16  # results kept in memory per model (`KernelCache.result`): a map's verdicts, situations


MIN_BUCKET = 8  # smallest padded batch of `bucket` (a single query stays small)


HAND_OBJECT_CHUNK = 256  # (class, ϑ) pairs per call (fixed shape: one compile)


# Compiles shorter than this are not written to the persistent compilation cache (eager one-op kernels
# take ~5 ms to compile; reading an entry back costs about as much).
XLA_CACHE_MIN_COMPILE_S = 0.1


# XLA:CPU's YNNPACK library fusions (on by default in jaxlib 0.10) turn these kernels' broadcasts of
# per-row scalars into materialised (rows, samples) arrays: up to 5x slower and slower to compile here.
# Its MLIR fusion emitters (also the default) take about 1.5x as long as its loop emitters to compile
# these kernels' many small fusions, and run them no faster: on the demo map (360², one process per
# variant) the first map took 9.2-9.7 s against 5.9-6.3 s, the warm map 0.35 s against 0.31-0.33 s.
_CPU_COMPILER_OPTIONS: dict[str, Any] = {
    "xla_cpu_experimental_ynn_fusion_type": "",
    "xla_cpu_use_fusion_emitters": False,
}
# A kernel that runs on a few inputs per call (a plan's one-cell margins and IK, a situation's or the
# hand-object test's few thousand (class, ϑ) pairs, once per model) is waited for while it compiles,
# not while it runs. Without LLVM's optimisation passes it compiles 2-4x faster (one process:
# `cell_margins` 0.40 against 0.77 s, the situation kernel 0.61 against 1.64 s, the hand-object
# kernel 0.09 against 0.40 s) and runs up to 3x slower (the situation: 0.97 against 0.39 s for 4096
# pairs), which a first plan gains back. The map's kernels, the close-call kernel (4.4x slower to
# run) and the layout's derivatives (evaluated many times) keep them.
_QUICK_COMPILE_OPTIONS: dict[str, Any] = {"xla_backend_optimization_level": 0}


@functools.cache
def _known_cpu_options(quick: bool = False) -> tuple[tuple[str, Any], ...]:
    """The options of `_CPU_COMPILER_OPTIONS` (and ``quick``: `_QUICK_COMPILE_OPTIONS`) this jaxlib
    has (it refuses a compile with any other)."""
    known = []
    wanted = {**_CPU_COMPILER_OPTIONS, **(_QUICK_COMPILE_OPTIONS if quick else {})}
    for name, value in wanted.items():
        try:
            jax.jit(lambda x: x + 1, compiler_options={name: value}).lower(np.float32(1)).compile()
        except Exception:  # "No such compile option": an older or newer jaxlib
            continue
        known.append((name, value))
    return tuple(known)


def compiler_options(quick: bool = False) -> dict[str, Any] | None:
    """XLA options of every kernel of the package (the map's, the motions', the layout's); None off CPU.

    ``quick``: for a kernel that runs on a few inputs per call, compiled without LLVM's optimisation
    passes (see `_QUICK_COMPILE_OPTIONS`).
    """
    return dict(_known_cpu_options(quick)) if jax.default_backend() == "cpu" else None


class KernelCache:
    """The compiled kernels of a ``MapModel``'s content: fused tables, jitted functions, device buffers.

    Kept apart from the frozen model (which holds no cache): `kernels_for` returns the one of a model
    for as long as the model lives, and models of equal content (`model_digest`: the same task at
    another table point, loaded again) share one; the last ``KERNELS_KEPT`` contents' caches outlive
    their models. Nothing in it holds a model (only weak references,
    and kernels that take the model as their first argument when they are traced): a cache that held
    its key would keep every model of a process, and its compiled programs, alive for ever.
    """

    def __init__(self, mm: MapModel, digest: str | None):
        self._models: weakref.WeakSet[MapModel] = weakref.WeakSet([mm])
        self._tables: FusedTables | None = None
        self._jitted: dict[str, persist.StoredKernel] = {}
        self._device: dict[str, jax.Array] = {}
        self._compiles: dict[str, Job] = {}
        self._digest = digest
        self._results: dict[str, dict[str, np.ndarray]] = {}

    @property
    def digest(self) -> str | None:
        """The `model_digest` of the content it serves (None: not hashable, never shared)."""
        return self._digest

    def share_with(self, mm: MapModel) -> None:
        """Serve ``mm`` too (a model of the same digest)."""
        self._models.add(mm)

    @property
    def tables(self) -> FusedTables:
        """The model's `FusedTables` (built on first use)."""
        if self._tables is None:
            self._tables = fused.fused_tables(self.model)
        return self._tables

    @property
    def model(self) -> MapModel:
        """A live model this cache serves (they are equal in everything a kernel reads)."""
        for mm in self._models:
            return mm
        # the registry drops a cache with its last model: only a kept reference gets here
        raise RuntimeError("this KernelCache outlived its MapModel; call kernels_for(mm) again")

    def jitted(self, name: str, fn: Callable[..., Any], *, quick: bool = False) -> Any:
        """``jax.jit(lambda *args: fn(model, *args))`` once per name, named in compile logs.

        ``quick``: compiled with `compiler_options` ``(quick=True)``, for a kernel run on a few inputs.

        ``fn(mm, *args)`` gets the model when it is traced, so the compiled function does not keep it.
        With a kernel folder (`maps.persist`), the traced program is exported there and loaded by the
        next process; it is keyed by the model's content and by what ``fn`` closes over.
        """
        if name not in self._jitted:

            def named(*args):
                return fn(self.model, *args)

            named.__name__ = named.__qualname__ = name  # names it in JAX's compile logs and cache files
            options = compiler_options(quick)
            self._jitted[name] = persist.StoredKernel(name, named, self._digest_with(fn), options)
        return self._jitted[name]

    def names(self) -> list[str]:
        """The names of the kernels made so far."""
        return list(self._jitted)

    def kernel(self, name: str) -> persist.StoredKernel:
        """The kernel made by ``jitted(name, ...)`` (KeyError before)."""
        return self._jitted[name]

    def _digest_with(self, fn: Callable[..., Any]) -> str | None:
        """The model's digest and the fingerprint of ``fn``'s closure (None: something is not data)."""
        if self._digest is None:
            return None
        try:
            cells = [c.cell_contents for c in (fn.__closure__ or ())]
            return self._digest + persist.fingerprint(cells)
        except (TypeError, ValueError):  # a closure over a function or a mesh: traced in every process
            return None

    def result(
        self, kind: str, key: str, compute: Callable[[], dict[str, np.ndarray]]
    ) -> dict[str, np.ndarray]:
        """``compute()``'s arrays, kept per ``(kind, key)`` in memory and, with a kernel folder, on disk.

        For what depends on the model and on ``key`` alone (not on the table point): the part's verdicts
        of a map's (class, ϑ) pairs, a situation's map. The disk entry's name holds the model's digest.
        """
        name = f"{kind}-{key}"
        if name not in self._results:
            folder, digest = persist.folder(), self._digest
            path = (
                None if folder is None or digest is None else folder / f"{kind}-{digest[:24]}-{key[:24]}.npz"
            )
            arrays = None if path is None or digest is None else load_npz(path, key=digest + key)
            if arrays is None:
                arrays = compute()
                if path is not None and digest is not None:
                    try:
                        save_npz(path, arrays, key=digest + key)
                    except OSError:
                        pass  # an unwritable folder costs the next process this computation, not the answer
            if len(self._results) >= RESULTS_KEPT:
                self._results.pop(next(iter(self._results)))
            self._results[name] = arrays
        return self._results[name]

    def device_array(self, name: str, make: Callable[[], np.ndarray]) -> jax.Array:
        """A constant table on the device, transferred once per name."""
        if name not in self._device:
            self._device[name] = jax.device_put(make())
        return self._device[name]

    def compile_in_background(self, name: str, compile_: Callable[[], Any]) -> Job:
        """``compile_()`` in the driver's compile thread, once per name (a `Job`: its ``result()``)."""
        if name not in self._compiles:
            self._compiles[name] = Job(compile_)
        return self._compiles[name]

    def started(self, name: str) -> Job | None:
        """The `Job` of ``compile_in_background(name, ...)`` (None: not started)."""
        return self._compiles.get(name)


_KERNELS: weakref.WeakKeyDictionary[MapModel, KernelCache] = weakref.WeakKeyDictionary()
_BY_DIGEST: weakref.WeakValueDictionary[str, KernelCache] = weakref.WeakValueDictionary()
# The caches of the last few model contents stay alive after their models: a caller that solves task
# after task (a layout's family, a sweep, the API) builds a new map model each time, and would
# otherwise compile every kernel again. Bounded: each holds compiled programs (tens of MB).
KERNELS_KEPT = 6
_RECENT: collections.OrderedDict[str, KernelCache] = collections.OrderedDict()


def model_digest(mm: MapModel) -> str | None:
    """SHA-256 of everything the kernels and the part's verdicts read from ``mm`` (None: not hashable).

    Every array and number of the map model and of its robot, and what the grasp classes' contact
    regions are made from (the part's mesh, its scale, the gripper); the table point and the robot's
    base are the `Layout`'s, not the model's.
    """
    model = mm.model
    try:
        return persist.fingerprint(
            [
                persist.fingerprint(mm, skip=("model",)),
                persist.fingerprint(model.robot),
                model.geometry.sha256,
                float(model.task.object_scale),
                model.gripper.to_dict(),
            ]
        )
    except TypeError:
        return None


def kernels_for(mm: MapModel) -> KernelCache:
    """The `KernelCache` of ``mm``: one per model content, so equal models compile their kernels once."""
    with _KERNELS_LOCK:  # the compile thread asks for it too: both must get the same one
        return _kernels_for(mm)


_KERNELS_LOCK = threading.Lock()


def _kernels_for(mm: MapModel) -> KernelCache:
    cache = _KERNELS.get(mm)
    if cache is None:
        digest = model_digest(mm)
        cache = _BY_DIGEST.get(digest) if digest is not None else None
        if cache is None:
            cache = KernelCache(mm, digest)
            if digest is not None:
                _BY_DIGEST[digest] = cache
        else:
            cache.share_with(mm)
        _KERNELS[mm] = cache
    if cache.digest is not None:
        _RECENT[cache.digest] = cache
        _RECENT.move_to_end(cache.digest)
        while len(_RECENT) > KERNELS_KEPT:
            _RECENT.popitem(last=False)
    return cache


def forget_kernels() -> None:
    """Drop the kept caches of models no longer alive (as a new process starts: tests, memory)."""
    _RECENT.clear()


# The thread that compiles kernels while the map runs (XLA compiles without the GIL, so on the core the
# map's own compile leaves). One: a second compile thread on the 2-core machine slowed the map's compile
# more than it gained.
_submitted: weakref.WeakSet[concurrent.futures.Future] = weakref.WeakSet()


@functools.cache
def _compiler() -> concurrent.futures.ThreadPoolExecutor:
    return concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="regrasp-compile")


def wait_for_background() -> None:
    """Wait for everything submitted to the compile thread so far (errors are their callers')."""
    concurrent.futures.wait(list(_submitted))


class Job:
    """A call queued in the compile thread; whoever needs it first and finds it queued runs it.

    ``result`` runs a job still queued in the calling thread (a caller that needs a kernel queued
    behind others compiles it itself rather than wait, so the queue's order costs no waiting). A
    caller whose job is already running in the compile thread runs the jobs queued behind it
    meanwhile, on the core it would leave idle. An interrupt of a job run that way leaves it queued
    for the next caller; its other errors are its own caller's.
    """

    def __init__(self, fn: Callable[[], Any]):
        self._fn = fn
        self._lock = threading.Lock()
        self._state = "queued"  # then "running", then "done" ("queued" again after an interrupt)
        self._value: concurrent.futures.Future = concurrent.futures.Future()
        with _QUEUE_LOCK:
            _queue.append(weakref.ref(self))
        self._trigger = _compiler().submit(self._run_here)
        _submitted.add(self._trigger)

    def _run_here(self) -> bool:
        """Run ``fn`` in this thread if it is still queued; whether this thread ran it."""
        with self._lock:
            if self._state != "queued":
                return False
            self._state = "running"
        try:
            value = self._fn()
        except KeyboardInterrupt:
            with self._lock:
                self._state = "queued"
            raise
        except BaseException as e:  # the caller of `result` gets it, not the thread that ran it
            self._value.set_exception(e)
        else:
            self._value.set_result(value)
        with self._lock:
            self._state = "done"
        return True

    def result(self) -> Any:
        """``fn()``'s value (its exception raised again)."""
        self._run_here()
        while not self._value.done():
            other = _next_queued()
            if other is None:
                break
            other._run_here()
        return self._value.result()


_QUEUE_LOCK = threading.Lock()
_queue: collections.deque[weakref.ref[Job]] = collections.deque()


def _next_queued() -> Job | None:
    """The oldest job still queued (the finished and the forgotten leave the queue)."""
    with _QUEUE_LOCK:
        while _queue:
            job = _queue[0]()
            if job is not None and job._state == "queued":
                return job
            _queue.popleft()
    return None


def in_background(fn: Callable[[], Any]) -> Job:
    """``fn()`` in the driver's compile thread, in the order submitted (a `Job`: its ``result()``).

    For work that does not need the map and is mostly compiling (a situation's map, a kernel's first
    call): on a first run it then overlaps the map's own compile. ``fn`` runs in JAX's global
    configuration; it enters any context it needs (``jax.enable_x64``) itself.
    """
    return Job(fn)


def enable_compilation_cache(folder: Path | None) -> Path | None:
    """Keep JAX's compiled programs in ``folder`` (None: turn the persistent cache off); returns it.

    A command line or a user calls this explicitly (it changes JAX's global configuration); a second
    process then loads the map kernels instead of compiling them (the key covers the program, the
    compiler options, the JAX version and the device), and their traced programs from
    ``folder/traced`` instead of tracing them (`maps.persist`). A folder the user gave JAX itself
    (``JAX_COMPILATION_CACHE_DIR``) is left alone.
    """
    import os

    from jax.experimental.compilation_cache import compilation_cache

    persist.set_folder(None if folder is None else Path(folder) / "traced")
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    want = None if folder is None else str(folder)
    if getattr(jax.config, "jax_compilation_cache_dir", None) != want:
        # a compile thread may be writing a kernel into the old folder: let it finish first, since
        # switching the cache under a running write corrupts the entry
        wait_for_background()
        jax.config.update("jax_compilation_cache_dir", want)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", XLA_CACHE_MIN_COMPILE_S)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        compilation_cache.reset_cache()  # the next compile opens the folder now configured
    return folder


@dataclass(frozen=True)
class Rows:
    """Per-cell results of a list of rows (class i, placement j, angle ϑ) over all φ."""

    i: np.ndarray  # (n_row,) int
    j: np.ndarray  # (n_row,) int
    theta: np.ndarray  # (n_row,) rad
    codes: np.ndarray  # (n_row, n_phi) uint8, REJECTED_BY_NAMES
    branch: np.ndarray  # (n_row, n_phi) int8, the IK branch of a feasible cell, −1 elsewhere


def host(x, dtype) -> np.ndarray:
    """x as a numpy array of ``dtype`` (converted on the host: no one-op XLA kernel to compile)."""
    return np.ascontiguousarray(x, dtype=jnp.dtype(dtype))


def bucket(n: int) -> int:
    """The padded length of a batch of ``n``: the next power of two, at least ``MIN_BUCKET``.

    Kernels called on whole batches (all rows of a map, all pairs of a situation) then compile for a
    few shapes, not one per task (a task with another number of classes or another resolution).
    """
    return max(MIN_BUCKET, 1 << max(n - 1, 0).bit_length())


def padded(x: np.ndarray, n: int) -> np.ndarray:
    """``x`` (m, ...) padded to ``n`` rows by repeating its first one (outputs of the padding are dropped)."""
    x = np.asarray(x)
    if len(x) == n or len(x) == 0:
        return x
    return np.concatenate([x, np.repeat(x[:1], n - len(x), axis=0)])


def device_mesh() -> Mesh:
    return Mesh(np.array(jax.devices()), ("rows",))


def host_threads() -> int:
    """Kernel calls `run_chunks` runs at once: the cores of a one-device CPU backend, else 1.

    XLA:CPU runs each call of these kernels on one core (measured: CPU time = wall time), so on a CPU
    two calls from two threads take the time of one. A GPU, or several devices (a mesh), runs the
    parts of one call itself.
    """
    if jax.default_backend() != "cpu" or len(jax.devices()) > 1:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cores, MAX_HOST_THREADS))


@functools.cache
def _chunk_pool(threads: int) -> concurrent.futures.ThreadPoolExecutor:
    return concurrent.futures.ThreadPoolExecutor(max_workers=threads, thread_name_prefix="regrasp-chunks")


def run_chunks(call: Callable[[Any], Any], items: Sequence[Any], in_flight: int = IN_FLIGHT) -> Iterator[Any]:
    """``call(item)`` of each item as numpy, in order, at most ``in_flight`` calls ahead of the reader.

    With one `host_threads` the calls are dispatched here and run one after another (JAX dispatch is
    asynchronous); with more, they run in a pool of that many threads, each waiting for its own call.
    The first call is always made here: a kernel's first call traces or loads it, once.
    """
    if not items:
        return
    threads = host_threads()

    def on_host(out: Any) -> Any:
        return jax.tree.map(np.asarray, out)

    first = call(items[0])
    if threads == 1:
        queue = collections.deque([first])
        for item in items[1:]:
            queue.append(call(item))
            if len(queue) > in_flight:
                yield on_host(queue.popleft())
        while queue:
            yield on_host(queue.popleft())
        return
    pool = _chunk_pool(threads)
    x64 = bool(jax.config.read("jax_enable_x64"))  # a thread-local setting: the caller's, in each worker

    def in_worker(item: Any) -> Any:
        with jax.enable_x64(x64):
            return on_host(call(item))

    futures: collections.deque[concurrent.futures.Future] = collections.deque()
    rest = iter(items[1:])
    try:
        for item in rest:
            futures.append(pool.submit(in_worker, item))
            if len(futures) >= in_flight:
                break
        yield on_host(first)
        while futures:
            out = futures.popleft().result()
            for item in rest:  # one more in, for the one out
                futures.append(pool.submit(in_worker, item))
                break
            yield out
    finally:  # an interrupt, or a reader that stopped: nothing more starts
        for f in futures:
            f.cancel()


def rows_chunk(
    n_phi: int,
    n_devices: int | None = None,
    budget: int = MEMORY_BUDGET,
    bytes_per_cell: int = BYTES_PER_CELL,
) -> int:
    """Rows per chunk: the largest multiple of the device count whose temporaries fit the budget."""
    n_dev = n_devices or len(jax.devices())
    rows = max(1, budget // (bytes_per_cell * max(n_phi, 1)))
    return max(n_dev, (rows // n_dev) * n_dev)


def hand_object_ok(mm: MapModel, i: np.ndarray, theta: np.ndarray, dtype, fast: Any = None) -> np.ndarray:
    """(n,) bool: ``hand_object_margin(mm, i, ϑ) > 0`` in ``dtype``, close calls through that function itself.

    ``fast``: the precision of the fast test (default ``dtype``); its close calls are re-decided in ``dtype``.
    """
    n = len(i)
    chunk = HAND_OBJECT_CHUNK
    decide = jnp.dtype(dtype).name
    dtype = decide if fast is None else fast
    name = jnp.dtype(dtype).name
    kc = kernels_for(mm)
    tables = kc.tables
    fn = kc.jitted(
        f"hand_object_fast_{name}",
        lambda m, a, c, s, tab: fused.hand_object_verdicts(m, tables, a, c, s, tab, dtype),
        quick=True,  # once per model: 0.09 s to compile instead of 0.40, 0.15 s to run instead of 0.05
    )
    table = kc.device_array(f"hand_object_table_{name}", lambda: host(tables.hand_object_samples, dtype))
    i = np.asarray(i, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    n_pad = -n % chunk
    ip = np.concatenate([i, np.repeat(i[:1], n_pad)])
    cp = np.cos(np.concatenate([theta, np.repeat(theta[:1], n_pad)]))
    sp = np.sin(np.concatenate([theta, np.repeat(theta[:1], n_pad)]))
    outs = list(
        run_chunks(
            lambda start: fn(
                host(ip[start : start + chunk], np.int32),
                host(cp[start : start + chunk], dtype),
                host(sp[start : start + chunk], dtype),
                table,
            ),
            range(0, n, chunk),
        )
    )
    ok = np.concatenate([o for o, _ in outs])[:n] if outs else np.zeros(0, dtype=bool)
    close = np.concatenate([c for _, c in outs])[:n] if outs else np.zeros(0, dtype=bool)
    idx = np.flatnonzero(close)
    if len(idx):
        ho = kernels_for(mm).jitted(
            f"hand_object_{decide}",
            lambda m, a_, t_: jax.vmap(lambda a, t: ref.hand_object_margin(m, a, t, decide))(a_, t_),
        )
        ok[idx] = np.asarray(ho(host(i[idx], np.int32), host(theta[idx], decide))) > 0
    return ok


def unique_pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of (a, b) (int64 each, (n,)), sorted, (m, 2), and where each row went, (n,).

    ``np.unique(..., axis=0)`` on the same rows, by one lexicographic sort (several times faster).
    """
    order = np.lexsort((b, a))
    sa, sb = a[order], b[order]
    first = np.ones(len(a), dtype=bool)
    first[1:] = (sa[1:] != sa[:-1]) | (sb[1:] != sb[:-1])
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return np.stack([sa[first], sb[first]], axis=1), inverse


def grasp_verdicts(
    mm: MapModel, i: np.ndarray, theta: np.ndarray, dtype, fast: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """(1), (2) of (class, ϑ) pairs (n,): hand clear of the part, pad area reached (bool each).

    Computed once per distinct pair (a map's rows repeat each (i, ϑ) for every placement); ``fast``
    as `hand_object_ok`.
    """
    pairs, inverse = unique_pairs(
        np.asarray(i, dtype=np.int64), np.asarray(theta, dtype=np.float64).view(np.int64)
    )
    # a map and the situations of its task ask for the same pairs: the part's verdicts are kept per model

    def compute() -> dict[str, np.ndarray]:
        pi, pt = pairs[:, 0].astype(np.int32), np.ascontiguousarray(pairs[:, 1]).view(np.float64)
        area_ok = np.empty(len(pairs), dtype=bool)
        for cls in np.unique(pi):
            sel = pi == cls
            area_ok[sel] = mm.model.grasps.area_ok(int(cls), pt[sel])
        return {"hand_object": hand_object_ok(mm, pi, pt, dtype, fast), "area_ok": area_ok}

    # the verdicts are those of ``dtype`` whatever the fast precision: one entry serves both
    key = hashlib.sha256(pairs.tobytes() + jnp.dtype(dtype).name.encode()).hexdigest()
    found = kernels_for(mm).result("verdicts", key, compute)
    hand_object, area_ok = found["hand_object"], found["area_ok"]
    return hand_object[inverse], area_ok[inverse]


def row_stage(
    mm: MapModel, layout: Layout, i: np.ndarray, j: np.ndarray, theta: np.ndarray, decide: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """The tests of rows (i, j, ϑ) that do not depend on φ: row codes (n_row,) uint8 and hand-table status.

    Codes: hand-object and contact area on the distinct (i, ϑ), then the hand against the table top
    (``HAND_TABLE`` where the row test blocks every φ); 0 leaves the row to the cell stage. Status
    (n_row,) uint8: ``ROW_CLEAR``, ``ROW_BLOCKED`` or ``ROW_UNDECIDED`` (checked per cell). ``decide``:
    the precision of the verdicts when the layout's is only that of the fast tests (`fast_precision`).
    """
    dtype = layout.table_point.dtype
    i = np.asarray(i, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    codes = np.zeros(len(i), dtype=np.uint8)
    if len(i) == 0:
        return codes, codes.copy()
    if decide is None or jnp.dtype(decide) == jnp.dtype(dtype):
        hand_object, area_ok = grasp_verdicts(mm, i, theta, dtype)
    else:
        hand_object, area_ok = grasp_verdicts(mm, i, theta, decide, fast=dtype)
    codes[~hand_object] = HAND_OBJECT
    codes[hand_object & ~area_ok] = CONTACT_AREA
    kc = kernels_for(mm)
    tables = kc.tables
    band = close_call_band(dtype)
    rh = kc.jitted(
        f"row_hand_table_{jnp.dtype(dtype).name}",
        lambda m, *args: jax.vmap(
            lambda a, b, t, lay: fused.row_hand_table(m, tables, lay, a, b, t, band), (0, 0, 0, None)
        )(*args),
    )
    n = bucket(len(i))
    part = max(1, n // host_threads())  # a power of two again: one compile per bucket
    ip, jp, tp = padded(i, n), padded(np.asarray(j), n), padded(theta, n)
    status = np.concatenate(
        list(
            run_chunks(
                lambda s: rh(
                    host(ip[s : s + part], np.int32),
                    host(jp[s : s + part], np.int32),
                    host(tp[s : s + part], dtype),
                    layout,
                ),
                range(0, n, part),
            )
        )
    )[: len(i)]
    codes[(codes == 0) & (status == ROW_BLOCKED)] = HAND_TABLE
    return codes, status


def compute_rows(
    mm: MapModel,
    layout: Layout,
    i: np.ndarray,
    j: np.ndarray,
    theta: np.ndarray,
    phi: np.ndarray,
    *,
    budget: int = MEMORY_BUDGET,
    progress: bool = True,
    desc: str = "map",
    stage: tuple[np.ndarray, np.ndarray] | None = None,
    recheck: bool = True,
) -> Rows:
    """Per-cell codes for arbitrary rows (i, j, ϑ) over the φ samples, all constraints applied.

    The verdicts are those of the layout's precision. ``stage``: these rows' ``row_stage`` when the
    caller has it already (it does not depend on φ). ``recheck``: a float64 map of an arm with the fused
    kernel runs that kernel in float32 and re-decides in float64 the cells within float32's band of a
    threshold (`fast_precision`); False runs it in float64 throughout (the same verdicts, slower).
    """
    decide = layout.table_point.dtype
    dtype = fast_precision(mm, decide) if recheck else decide
    rechecked = jnp.dtype(dtype) != jnp.dtype(decide)
    fast_layout = layout_as(layout, dtype) if rechecked else layout
    n_row, n_phi = len(i), len(phi)
    i = np.asarray(i, dtype=np.int32)
    j = np.asarray(j, dtype=np.int32)
    theta = np.asarray(theta, dtype=np.float64)
    codes = np.zeros((n_row, n_phi), dtype=np.uint8)
    branch = np.full((n_row, n_phi), -1, dtype=np.int8)
    if n_row == 0:
        return Rows(i, j, theta, codes, branch)
    close_call_kernel(mm, layout)  # compiles in the background meanwhile
    n_dev = len(jax.devices())
    mesh = device_mesh()
    rows_sharding = NamedSharding(mesh, PartitionSpec("rows"))

    row_codes, status = row_stage(mm, fast_layout, i, j, theta, decide) if stage is None else stage
    codes[:] = row_codes[:, None]
    alive = row_codes == 0
    # IK and arm for every open row; the hand against the table per cell on the rows the row test left
    # undecided, by a kernel of its own (compiled only for a map that has such rows)
    todo = [
        (np.flatnonzero(alive), False),
        (np.flatnonzero(alive & (status == ROW_UNDECIDED)), True),
    ]
    chunk = rows_chunk(n_phi, n_dev, budget // host_threads())  # the calls at once share the budget
    kind = cells_kind(mm)
    if kind == "panda":
        # a Panda cell costs ~K / 8 times an OPW arm's (and its kernel walks sub-blocks, so its memory
        # does not grow with the chunk): chunks of about PANDA_CHUNK_CELLS, whatever the number of
        # rows, so that a map and its exact rows share one compiled shape and little is padding
        chunk = min(chunk, max(n_dev, (PANDA_CHUNK_CELLS // max(n_phi, 1)) // n_dev * n_dev))
    if kind == "reference":
        # the reference predicate per cell costs ~1e3 times a fused cell: pad the rows to a power of
        # two, not to the memory budget (a coarse map's budget chunk is thousands of rows); its
        # temporaries grow with the IK candidates (a Panda's 128 against 8), and its rows shrink with them
        budget_rows = rows_chunk(n_phi, n_dev, budget // host_threads(), reference_bytes_per_cell(mm))
        need = max((len(idx) for idx, _ in todo), default=1)
        chunk = min(chunk, budget_rows, -(-bucket(need) // n_dev) * n_dev)
    total = sum(math.ceil(len(idx) / chunk) for idx, _ in todo)
    bar = tqdm(total=total, desc=desc, unit="chunk", disable=not progress or total < 2, leave=False)
    close_rows: list[np.ndarray] = []
    close_phi: list[np.ndarray] = []

    def collect(sel, hand: bool, out) -> None:
        if hand:
            clear, cl = (x[: len(sel)] for x in out)
            codes[sel] = np.where(clear, codes[sel], np.uint8(HAND_TABLE))
            branch[sel] = np.where(codes[sel] == 0, branch[sel], np.int8(-1))
        else:
            c, br, cl = out
            codes[sel] = c[: len(sel)]
            branch[sel] = br[: len(sel)]
            cl = cl[: len(sel)]
        rr, bb = np.nonzero(cl)
        close_rows.append(sel[rr])
        close_phi.append(bb)
        bar.update(1)

    kc = kernels_for(mm)
    hand_fn = kc.jitted(
        "hand_table_cells",
        lambda m, a, b, t, lay, c, s: fused.hand_table_verdicts(m, lay, a, b, t, c, s),
    )
    cell_fn = cells_kernel(mm, decide if rechecked else None)
    # the Panda's kernel takes the map's precision and computes its candidates in the fast one
    # (`fused.cells_panda`); the others take the fast precision
    exact_inputs = rechecked and kind == "panda"
    for idx, hand in todo:  # the IK codes of the rows first: the hand-table cells amend them
        fn = hand_fn if hand else cell_fn
        real, lay = (decide, layout) if exact_inputs and not hand else (dtype, fast_layout)

        def run(sel, fn=fn, real=real, lay=lay):
            padded = np.concatenate([sel, np.repeat(sel[:1], chunk - len(sel))])  # fixed shape: one compile
            args = [
                jax.device_put(host(i[padded], np.int32), rows_sharding),
                jax.device_put(host(j[padded], np.int32), rows_sharding),
                jax.device_put(host(theta[padded], real), rows_sharding),
            ]
            return fn(*args, lay, host(np.cos(phi), real), host(np.sin(phi), real))

        chunks = [idx[start : start + chunk] for start in range(0, len(idx), chunk)]
        for sel, out in zip(chunks, run_chunks(run, chunks), strict=True):
            collect(sel, hand, out)
    bar.close()
    if close_rows:
        recompute_close_calls(
            mm,
            layout,
            i,
            j,
            theta,
            phi,
            np.concatenate(close_rows),
            np.concatenate(close_phi),
            codes,
            branch,
        )
    return Rows(i, j, theta, codes, branch)


def reference_bytes_per_cell(mm: MapModel) -> int:
    """Temporaries of one cell of the reference per-cell path: `BYTES_PER_CELL` for a 6R arm's 8 IK
    branches (as the fused kernels), `REFERENCE_BYTES_PER_CANDIDATE` per candidate beyond (a Panda's
    8·n_r)."""
    robot = mm.model.robot
    k = 8 if robot is None else robot.ik_candidates
    return BYTES_PER_CELL if k <= 8 else k * REFERENCE_BYTES_PER_CANDIDATE


def cells_kind(mm: MapModel) -> str:
    """Which per-cell stage `cells_kernel` gives: "opw", "ur" (the UR family's (cos, sin) closed form),
    "panda" (the Panda family's K = 8·n_r candidates, `fused.cells_panda`), "by_branch" (another closed
    form with an elementwise solver) or "reference" (the reference predicate per cell: the numeric
    fallback, the SRS family, and a Panda model polished on its URDF)."""
    tables = kernels_for(mm).tables
    if tables.opw is not None:
        return "opw"
    if tables.ur is not None:
        return "ur"
    robot = mm.model.robot
    if robot is not None and robot.ik_params.family == "panda" and not robot.ik_params.polish:
        return "panda"
    if robot is not None and family_of(robot.ik_params).branch_terms is not None:
        return "by_branch"
    return "reference"


def cells_kernel(mm: MapModel, decide: Any = None) -> Callable[..., Any]:
    """The jitted per-cell stage of rows over all φ: ``(i, j, ϑ, layout, cos φ, sin φ)`` → codes, branch, close.

    The fused kernel for an OPW arm, its (cos, sin) counterpart for a UR arm (`fused.cells_ur`); for the
    Panda family, its fused kernel over the q7 samples (`fused.cells_panda`); for another closed form with
    an elementwise solver, the fused kernel by branch; for any other arm, the reference predicate per cell (`maps.reference.cell_codes`,
    exact and slower), never a kernel that assumes a closed form it lacks.
    ``decide``: the precision whose verdicts the fused kernel's close calls protect (default: the
    layout's own); the Panda's kernel then takes its inputs in ``decide`` and computes its candidates'
    tests in `fast_precision` (`fused.cells_panda`), the others take them in `fast_precision`.
    """
    kc = kernels_for(mm)
    tables = kc.tables
    kind = cells_kind(mm)
    if kind == "opw":
        name = "cells" if decide is None else f"cells_for_{jnp.dtype(decide).name}"
        return kc.jitted(
            name, lambda m, a, b, t, lay, c, s: fused.cells(m, tables, lay, a, b, t, c, s, decide=decide)
        )
    if kind == "ur":  # its close calls protect a float64 map's verdicts as well as its own precision's
        name = "cells_ur" if decide is None else f"cells_ur_for_{jnp.dtype(decide).name}"
        return kc.jitted(name, lambda m, a, b, t, lay, c, s: fused.cells_ur(m, tables, lay, a, b, t, c, s))
    if kind == "panda":
        fast = None if decide is None else fast_precision(mm, decide)
        name = "cells_panda" if decide is None else f"cells_panda_for_{jnp.dtype(decide).name}"
        return kc.jitted(
            name,
            lambda m, a, b, t, lay, c, s: fused.cells_panda(m, tables, lay, a, b, t, c, s, fast=fast),
        )
    if kind == "by_branch":
        return kc.jitted(
            "cells_by_branch",
            lambda m, a, b, t, lay, c, s: fused.cells_by_branch(m, tables, lay, a, b, t, c, s),
        )

    def reference_rows(m, a, b, t, lay, c, s):
        phi = jnp.arctan2(s, c)
        one = lambda a_, b_, t_, p_: ref.cell_codes(m, lay, a_, b_, t_, p_)  # noqa: E731
        per_phi = jax.vmap(one, (None, None, None, 0))
        code, branch = jax.vmap(per_phi, (0, 0, 0, None))(a, b, t, phi)
        return code, branch, jnp.zeros(code.shape, dtype=bool)

    return kc.jitted("cells_reference", reference_rows)


def fast_precision(mm: MapModel, dtype: Any) -> Any:
    """The precision the fast tests of a ``dtype`` map run in: float32 for a float64 map of an OPW, a UR
    or a Panda arm (`cells_kind` "opw", "ur" or "panda").

    Every fast float32 test reports the cells it decides within ``CLOSE_CALL_F32`` of a float64
    threshold (and the wrist within float32's resolution of its singularity), and those cells are
    re-decided by the float64 reference: outside that band float32's round-off cannot turn a verdict, so
    the map equals the float64 map cell for cell (tests/test_fast_kernel.py) at about float32's speed.
    """
    if jnp.dtype(dtype) == jnp.float64 and cells_kind(mm) in ("opw", "ur", "panda"):
        return np.dtype(np.float32)
    return jnp.dtype(dtype)


def plan_precision(mm: MapModel) -> Any:
    """The precision a plan maps ``mm`` in (`planning.pipeline.prepare`'s default): float64 for an arm of
    more than 6 joints whose float64 map runs its fast tests in float32 (`fast_precision`: the Panda
    family's), float32 otherwise.

    Such an arm's close calls are then re-decided by the float64 reference, not the float32 one, at a
    float32 map's speed: its 128 candidates' margins in float32 err by ~1e-6 m, its plan's float64
    joint vectors are read from float64 margins.
    """
    robot = mm.model.robot
    wide = robot is not None and robot.n_joints > 6 and fast_precision(mm, jnp.float64) != jnp.float64
    return np.dtype(np.float64) if wide else np.dtype(np.float32)


def layout_as(layout: Layout, dtype: Any) -> Layout:
    """``layout`` with arrays of ``dtype``, converted on the host (no one-op kernels)."""
    # numpy leaves: a kernel takes them as it takes device arrays
    arrays: list[Any] = [
        host(x, dtype) for x in (layout.table_point, layout.table_center, layout.T_world_root)
    ]
    return Layout(*arrays)


def flange_ik(mm: MapModel, T_root_flange: np.ndarray, dtype: Any) -> tuple[np.ndarray, np.ndarray]:
    """Every IK candidate of ONE flange pose (4, 4) in the root frame: q (K, n_joints) rad, valid (K,).

    The robot's `ik_kernel` as a kernel of the model (kept between processes like the map's), not an
    eager call traced anew by every process.
    """
    _plan_kernels_ready(mm, dtype)
    return _flange_ik(mm, T_root_flange, dtype)


def _flange_ik(mm: MapModel, T_root_flange: np.ndarray, dtype: Any) -> tuple[np.ndarray, np.ndarray]:
    fn = kernels_for(mm).jitted(
        f"flange_ik_{jnp.dtype(dtype).name}",
        lambda m, T: ik_kernel(m.model.robot.ik_params, T[:3, :3], T[:3, 3])[:2],
        quick=True,
    )
    q, valid = fn(host(T_root_flange, dtype))
    return np.asarray(q, dtype=np.float64), np.asarray(valid, dtype=bool)


def cell_margins_kernel(mm: MapModel) -> Callable[..., Any]:
    """Jitted ``maps.reference.cell_margins`` of one cell: ``(layout, i, j, ϑ, φ)`` → its margins (m)."""
    return kernels_for(mm).jitted("cell_margins", ref.cell_margins, quick=True)


def cell_margins(
    mm: MapModel, layout: Layout, i: int, j: int, theta: float, phi: float
) -> dict[str, np.ndarray]:
    """``maps.reference.cell_margins`` of one cell (class i, placement j, ϑ, φ rad) in ``layout``'s dtype.

    The arguments reach the kernel with fixed dtypes (int32, the layout's reals), so every call, and
    the first call made ahead by `warm_plan_kernels`, is one compiled program.
    """
    _plan_kernels_ready(mm, layout.table_point.dtype)
    return _cell_margins(mm, layout, i, j, theta, phi)


def _cell_margins(
    mm: MapModel, layout: Layout, i: int, j: int, theta: float, phi: float
) -> dict[str, np.ndarray]:
    real = jnp.dtype(layout.table_point.dtype).type
    out = cell_margins_kernel(mm)(layout, np.int32(i), np.int32(j), real(theta), real(phi))
    return {k: np.asarray(v) for k, v in out.items()}


def _plan_kernels_name(dtype: Any) -> str:
    return f"plan_kernels_{jnp.dtype(dtype).name}"


def _plan_kernels_ready(mm: MapModel, dtype: Any) -> None:
    """Wait for `warm_plan_kernels`' first calls, if they were started (a kernel compiles once)."""
    started = kernels_for(mm).started(_plan_kernels_name(dtype))
    if started is not None:
        started.result()


def warm_plan_kernels(mm: MapModel, layout: Layout) -> Job:
    """First calls of the kernels a concrete plan runs (`cell_margins`, `flange_ik`) in ``layout``'s dtype,
    made in the compile thread (`in_background`), once per model and dtype; a `Job` of nothing.

    A solve starts this before its map, so that the plan's first kernels are compiled while the map
    is computed; their later calls find them compiled (JAX's jit cache is shared by threads).
    """
    dtype = layout.table_point.dtype
    x64 = jnp.dtype(dtype).itemsize == 8

    def first_calls() -> None:
        with jax.enable_x64(x64):
            _cell_margins(mm, layout, 0, 0, 0.0, 0.0)
            _flange_ik(mm, np.eye(4), dtype)

    return kernels_for(mm).compile_in_background(_plan_kernels_name(dtype), first_calls)


def close_call_batch(mm: MapModel) -> int:
    """Cells per call of `close_call_kernel`: `CLOSE_CALL_BATCH` for an arm of at most 8 IK candidates,
    `CLOSE_CALL_PAIRS` / K (at least `MIN_BUCKET`) for K more (a Panda's 128: 16)."""
    robot = mm.model.robot
    k = 8 if robot is None else robot.ik_candidates
    return CLOSE_CALL_BATCH if k <= 8 else max(MIN_BUCKET, CLOSE_CALL_PAIRS // k)


def close_call_kernel(mm: MapModel, layout: Layout) -> Job:
    """``maps.reference.cell_verdict`` over `close_call_batch` cells, compiled in a background thread
    (a `Job` of the executable: ``(i, j, ϑ, φ, layout)`` → code, branch, deciding margin).

    Whether a map has close calls is known only once its cells are computed; compiling the margin
    path for them meanwhile (XLA compiles without the GIL, so on another core) takes it off the
    critical path of a first map. Once per ``MapModel`` and dtype.
    """
    dtype = layout.table_point.dtype
    kc = kernels_for(mm)
    fn = kc.jitted(
        "cell_verdicts",
        lambda m, *args: jax.vmap(
            lambda a, b, t, p, lay: ref.cell_verdict(m, lay, a, b, t, p), (0, 0, 0, 0, None)
        )(*args),
    )
    n = close_call_batch(mm)
    ints = jax.ShapeDtypeStruct((n,), jnp.int32)
    reals = jax.ShapeDtypeStruct((n,), dtype)
    lay = jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), layout)
    return kc.compile_in_background(
        f"close_calls_{jnp.dtype(dtype).name}",
        lambda: aot_compile(fn, (ints, ints, reals, reals, lay), dtype),
    )


def aot_compile(fn: Any, args: Sequence[Any], dtype: Any) -> Any:
    """``fn.lower(*args).compile()``, with float64 on when ``dtype`` is 64-bit (else as the thread has it).

    x64 is a thread-local JAX setting, and the compile thread has the global one: a float64 signature
    lowered there without it becomes float32, and the float64 caller's calls are refused.
    """
    wide = jnp.dtype(dtype).itemsize == 8
    with jax.enable_x64(True) if wide else contextlib.nullcontext():
        return fn.lower(*args).compile()


def recompute_close_calls(mm, layout, i, j, theta, phi, rows, cols, codes, branch) -> None:
    """Codes of close-call cells through ``maps.reference.cell_verdict`` (the margin path), in place
    (`close_call_kernel`, `close_call_batch` cells a call)."""
    if len(rows) == 0:
        return
    dtype = layout.table_point.dtype
    fn = close_call_kernel(mm, layout).result()
    n = close_call_batch(mm)
    batches = [(rows[start : start + n], cols[start : start + n]) for start in range(0, len(rows), n)]

    def run(batch):
        r, c = batch
        rp, cp = (
            np.concatenate([r, np.repeat(r[:1], n - len(r))]),
            np.concatenate([c, np.repeat(c[:1], n - len(r))]),
        )
        return fn(
            host(i[rp], np.int32), host(j[rp], np.int32), host(theta[rp], dtype), host(phi[cp], dtype), layout
        )

    for (r, c), (code, br, _margin) in zip(batches, run_chunks(run, batches), strict=True):
        code, br = code[: len(r)], br[: len(r)]
        codes[r, c] = code
        branch[r, c] = np.where(code == 0, br, -1)
