"""
Where the chunks of a sweep run: :class:`LocalBackend`, a process pool over this machine's cores.

A backend maps a picklable top-level function over chunks of (index, point) pairs and yields
each chunk's result as it finishes (``imap_unordered``), keeping at most ``2 x workers`` chunks
in flight (backpressure: a sweep of a million points holds a few chunks in memory, not a million
futures). ``quad_bg_sim.sweep.ray_backend.RayBackend`` has the same interface.

The pool starts its workers with ``forkserver``: each worker is forked from a small server
process that was itself started fresh (not forked from this process), so no worker inherits
this process's threads (tqdm's monitor, a BLAS pool) or their locks, which ``fork`` would copy
in whatever state they were in; and, unlike ``spawn``, the server imports the worker module
(numpy, scipy, sympy, the engine) once and every worker forks from it without importing them
again.
"""

from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
import math
import multiprocessing
import os
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

T = TypeVar('T')
# Chunks per worker the default chunk size aims at (a few, so the last ones balance the load).
CHUNKS_PER_WORKER = 4
# The largest default chunk: a progress update and a CSV flush at least every this many runs.
MAX_CHUNK = 16
# Chunks in flight per worker (backpressure).
IN_FLIGHT_PER_WORKER = 2


def default_workers() -> int:
    """Return the number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_chunk_size(n_points: int, workers: int) -> int:
    """
    Return the chunk size for ``n_points`` over ``workers``.

    About four chunks per worker, at most :data:`MAX_CHUNK` runs each, at least one.
    """
    if n_points <= 0:
        return 1
    return max(1, min(MAX_CHUNK, math.ceil(n_points / (CHUNKS_PER_WORKER * max(1, workers)))))


def chunked(indexed_points: Sequence[T] | Iterable[T], size: int) -> list[list[T]]:
    """Split (index, point) pairs into consecutive chunks of ``size`` (the last shorter)."""
    if size < 1:
        raise ValueError(f'chunk size must be at least 1, got {size}')
    items = list(indexed_points)
    return [items[i:i + size] for i in range(0, len(items), size)]


class LocalBackend:
    """
    A process pool over this machine's cores (``forkserver`` workers; module docstring).

    :param workers: processes (default: every core this process may use).
    """

    name = 'local'

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
            raise ValueError(f'--workers: expected at least 1, got {workers}')
        self.workers = int(workers) if workers is not None else default_workers()
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            method = 'forkserver' if 'forkserver' in multiprocessing.get_all_start_methods() \
                else 'spawn'
            context = multiprocessing.get_context(method)
            if method == 'forkserver':
                context.set_forkserver_preload(['quad_bg_sim.sweep.worker'])
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context)
        return self._pool

    def imap_unordered(self, fn: Callable[[Any], Any], chunks: Iterable[Any]) -> Iterator[Any]:
        """
        Yield ``fn(chunk)`` for every chunk, in the order they finish.

        ``fn`` must pickle: a top-level function, or ``functools.partial(run_chunk, study)``.

        At most ``2 x workers`` chunks are submitted at a time. An exception of ``fn`` (a bug:
        the worker records a point's failure in its row) propagates.
        """
        pool = self._executor()
        limit = IN_FLIGHT_PER_WORKER * self.workers
        pending: set[Future] = set()
        source = iter(chunks)
        exhausted = False
        try:
            while True:
                while not exhausted and len(pending) < limit:
                    try:
                        chunk = next(source)
                    except StopIteration:
                        exhausted = True
                        break
                    pending.add(pool.submit(fn, chunk))
                if not pending:
                    return
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        """Stop the workers (running chunks finish first; queued ones are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> 'LocalBackend':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
