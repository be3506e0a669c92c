"""The thread pool the compiled kernels and the numpy stages of a world build share out work on.

Many points, segments or raster rows are shared among threads running code that releases the
GIL (numba kernels compiled ``nogil``, large numpy operations): both cores at no extra
compilation (numba's parallel loops would compile every kernel a second time). The pieces are
independent, so the answers do not depend on the number of threads.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

__all__ = ["kernel_threads", "thread_map", "blas_single_thread"]

_POOL = None
_PREFIX = "acoplan-kernel"
_BLAS_LOCK = threading.Lock()
_BLAS_USERS = 0
_BLAS_LIMIT = None  # threadpoolctl's limiter while some caller holds blas_single_thread


def kernel_threads() -> int:
    """Threads the work is shared out on (numba.get_num_threads(), at most 8)."""
    import numba

    return min(int(numba.get_num_threads()), 8)


def thread_map(fn, items) -> list:
    """[fn(x) for x in items], on the kernels' thread pool (fn runs code that releases the GIL)."""
    global _POOL
    threads = kernel_threads()
    items = list(items)
    # (a call from inside the pool runs in its caller's thread: waiting for the pool's other workers from one
    # of them could wait for ever)
    if threads <= 1 or len(items) <= 1 or threading.current_thread().name.startswith(_PREFIX):
        return [fn(x) for x in items]
    if _POOL is None or _POOL._max_workers < threads:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=_PREFIX)
    return list(_POOL.map(fn, items))


@contextmanager
def blas_single_thread():
    """BLAS limited to one thread inside the block (threadpoolctl), for matrix products that the
    caller shares out on :func:`thread_map` itself.

    A threaded BLAS (OpenBLAS) on products as small as a slope raster's rows (inner dimension =
    the number of peaks) spends more time waking and spinning its threads than computing, and
    next to other busy processes (a sweep's workers, a test run) a product took 10x longer than
    on one thread (docs/performance.md). Nested and concurrent callers share one limit: the
    first one in sets it, the last one out restores BLAS's own setting."""
    global _BLAS_USERS, _BLAS_LIMIT
    with _BLAS_LOCK:
        if _BLAS_USERS == 0:
            from threadpoolctl import threadpool_limits

            _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
        _BLAS_USERS += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_USERS -= 1
            if _BLAS_USERS == 0:
                _BLAS_LIMIT.restore_original_limits()
                _BLAS_LIMIT = None
