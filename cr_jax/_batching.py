"""Running a batched (vmapped, compiled) function over a large batch in equal chunks, with a
text progress bar on stderr. Shared by the statics sweeps, the derivative kernel and the
batched dynamics.

On one CPU device the chunks run several at a time, one per core, from a pool of threads:
XLA:CPU runs a small batched program of this package mostly on one core (its kernels are
too small to split), so one chunk after another leaves the other cores idle. Two programs in
flight must not both wait on XLA's thread pool, which is why the batched factorizations of
the model run member by member (`_model/_linalg.py`)."""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._validation import check_positive_int


def _optional_flag(value):
    return bool(value) if isinstance(value, np.bool_) else value


class Batching(eqx.Module):
    """How a batch is run, shared by every batched entry point (`sweep_statics`, `simulate`
    over a batch, `tip_jacobians`, `parameter_jacobians`, ...).

    **Arguments:**
    - `chunk_size`: members per compiled `vmap` call (memory ~ chunk_size; one compilation
      serves any batch size); None: the entry point's default (256 equilibria in tension
      statics, 16 in displacement statics, 32 runs in the dynamics). With several local
      devices each chunk is split evenly across
      them (rounded up to a multiple of the device count).
    - `workers`: chunks run at once on a single CPU device, one per core (None: the cores this
      process may use; 1 on GPUs and with several devices). The results do not depend on it:
      every member's arithmetic is its own.
    - `progress`: a progress bar on stderr (None: for large batches only; a single simulation
      then shows none).
    """

    chunk_size: int | None = eqx.field(static=True, default=None)
    workers: int | None = eqx.field(static=True, default=None)
    progress: bool | None = eqx.field(static=True, default=None, converter=_optional_flag)

    def __check_init__(self):
        for name in ("chunk_size", "workers"):
            if getattr(self, name) is not None:
                check_positive_int(f"Batching: {name}", getattr(self, name))
        if self.progress is not None and not isinstance(self.progress, bool):
            raise ValueError(f"Batching: progress must be True, False or None, "
                             f"got {self.progress!r}")

    def chunk(self, default: int) -> int:
        """The chunk size, `default` where none was given."""
        return default if self.chunk_size is None else self.chunk_size


def as_batching(batching) -> Batching:
    """`batching` (None: `Batching()`), checked to be a `Batching`."""
    if batching is None:
        return Batching()
    if not isinstance(batching, Batching):
        raise ValueError(f"batching must be a cr_jax.Batching, got {type(batching).__name__}")
    return batching

# Above this many items (or when asked) a batch prints a progress bar on stderr.
PROGRESS_THRESHOLD = 20_000


class Progress:
    """A minimal text progress bar on stderr (no dependency); updates at most every 0.2 s."""

    def __init__(self, total: int, label: str = "sweep", enabled: bool = True, stream=None):
        self.total, self.label, self.enabled = int(total), label, bool(enabled)
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()
        self.last = -1.0
        self.done = 0

    def update(self, done: int) -> None:
        self.done = done
        if not self.enabled:
            return
        now = time.perf_counter()
        if done < self.total and now - self.last < 0.2:
            return
        self.last = now
        frac = done / max(self.total, 1)
        bar = "#" * int(30 * frac)
        elapsed = now - self.start
        rate = done / elapsed if elapsed > 0 else 0.0
        self.stream.write(f"\r{self.label}: [{bar:<30}] {done}/{self.total} "
                          f"({100 * frac:3.0f}%) {elapsed:6.1f} s, {rate:,.0f}/s")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def progress_enabled(progress, total: int, threshold: float = PROGRESS_THRESHOLD) -> bool:
    """`progress` if given, else whether `total` reaches `threshold`."""
    if progress is None:
        return total >= threshold
    return bool(progress)


def concatenate(parts: list, n: int):
    """Concatenate a list of pytrees of numpy arrays along axis 0 and keep the first n rows."""
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *parts)


def batch_sharding():
    """A sharding of a batch's leading axis across all local devices (a 1-D mesh "batch"), or
    None on a single device. A compiled, vmapped function given a chunk placed this way runs
    on every device, each on its share of the chunk (XLA's SPMD partitioner splits the
    computation as its input is split)."""
    devices = jax.local_devices()
    if len(devices) < 2:
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def default_workers() -> int:
    """How many chunks run at once: the cores this process may use when JAX computes on a
    single CPU device, else 1 (several devices share each chunk instead: `batch_sharding`)."""
    if jax.default_backend() != "cpu" or len(jax.local_devices()) > 1:
        return 1
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def map_chunks(fn, pieces: list, workers: int | None = None, done=None) -> list:
    """`[fn(piece) for piece in pieces]` with every result's arrays as numpy, up to `workers`
    (default `default_workers()`) at once in threads; `done(k)` is called in order as piece
    k's result is ready (a progress bar). A compiled `fn` is compiled once even when the
    first pieces start together: the threads share JAX's compilation cache."""
    workers = default_workers() if workers is None else check_positive_int("workers", workers)

    def run(piece):
        return jax.tree_util.tree_map(np.asarray, fn(piece))

    results = []
    if workers == 1 or len(pieces) == 1:
        for k, piece in enumerate(pieces):
            results.append(run(piece))
            if done is not None:
                done(k)
        return results
    with ThreadPoolExecutor(min(workers, len(pieces))) as pool:
        futures = [pool.submit(run, piece) for piece in pieces]
        try:
            for k, future in enumerate(futures):
                results.append(future.result())
                if done is not None:
                    done(k)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return results


def chunked_map(fn, batch: np.ndarray, chunk_size: int, progress=None, label: str = "sweep",
                workers: int | None = None):
    """Apply a batched function `fn(chunk (chunk_size, ...)) -> pytree` over `batch` (B, ...),
    an array or a pytree of arrays with the same leading axis, in equal chunks (the last one
    padded by repeating the last row), then concatenate and trim.

    Equal chunk shapes mean one compilation for any B; results come back as numpy arrays. With
    several local devices each chunk is split across them (`batch_sharding`; `chunk_size` is
    rounded up to a multiple of the device count); on one CPU device up to `workers` chunks
    run at once (`map_chunks`).
    """
    chunk_size = check_positive_int("chunk_size", chunk_size)
    sharding = batch_sharding()
    if sharding is not None:
        devices = sharding.mesh.size
        chunk_size = -(-chunk_size // devices) * devices
    n = jax.tree_util.tree_leaves(batch)[0].shape[0]
    n_chunks = -(-n // chunk_size)
    bar = Progress(n, label, progress_enabled(progress, n))

    def cut(rows, k):
        piece = rows[k * chunk_size:(k + 1) * chunk_size]
        if piece.shape[0] < chunk_size:
            pad = np.repeat(piece[-1:], chunk_size - piece.shape[0], axis=0)
            piece = np.concatenate([piece, pad])
        return piece

    pieces = [jax.tree_util.tree_map(lambda rows: cut(rows, k), batch) for k in range(n_chunks)]

    def run(piece):
        place = jnp.asarray if sharding is None else lambda a: jax.device_put(a, sharding)
        return fn(jax.tree_util.tree_map(place, piece))

    parts = map_chunks(run, pieces, workers, lambda k: bar.update(min((k + 1) * chunk_size, n)))
    return concatenate(parts, n)
