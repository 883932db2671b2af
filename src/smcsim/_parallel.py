"""Thread policy of the numba kernels.

Every batched kernel call is a parallel region. On a loaded machine a region waits for
its slowest thread, so a small batch runs much faster, and far more predictably, on
fewer threads: a batch gets one thread per :data:`POINTS_PER_THREAD` points, at most
numba's current thread count (timings: docs/benchmarks.md, thread policy).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numba

from smcsim.core import validate

__all__ = ["POINTS_PER_THREAD", "batch_threads", "threads_for"]

POINTS_PER_THREAD = 4096


def threads_for(points: int) -> int:
    """Threads for a batch of ``points``: one per POINTS_PER_THREAD, between 1 and the
    current numba thread count."""
    return max(1, min(numba.get_num_threads(), points // POINTS_PER_THREAD))


_state = threading.local()


@contextmanager
def batch_threads(points: int, threads: int | None = None) -> Iterator[int]:
    """Run the block with ``threads`` numba threads (default :func:`threads_for`) and
    restore the previous count afterwards. Inside another ``batch_threads`` block (e.g.
    a closure called by ``evolve``) the outer choice stays in force."""
    if getattr(_state, "depth", 0):
        yield numba.get_num_threads()
        return
    if threads is None:
        threads = threads_for(points)
    else:
        threads = validate.integer_in_range(
            "threads", threads, lower=1, upper=numba.config.NUMBA_NUM_THREADS
        )
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    _state.depth = 1
    try:
        yield threads
    finally:
        _state.depth = 0
        numba.set_num_threads(previous)
