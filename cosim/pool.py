"""Local process pools for spreading cases over cores (sweeps, the cosimulated grid), and the
process settings their workers and the command line run with."""
from __future__ import annotations

import concurrent.futures as cf
import ctypes
import ctypes.util
import multiprocessing
import os
from contextlib import contextmanager
from typing import Callable, Iterator

__all__ = ["process_pool", "single_threaded_children", "keep_freed_memory"]

#: One BLAS/OpenMP thread per worker process: the parallelism is across cases,
#: and a fixed thread count keeps floating-point reductions identical.
_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: glibc malloc: arrays up to 1 GiB from the heap, and freed memory kept (up to 1 GiB free at its
#: top, 256 MiB of padding) instead of returned to the kernel: a process keeps the memory of its
#: peak. Why: each FE Newton iteration allocates and frees some tens of MB (element stiffness,
#: sparse LU factors); returned and faulted in again every time, the zeroed pages cost as much
#: system time as a sixth of the solve's own CPU. (environment variable, mallopt parameter, value)
_ALLOCATOR = (("MALLOC_MMAP_THRESHOLD_", -3, 1 << 30), ("MALLOC_TRIM_THRESHOLD_", -1, 1 << 30),
              ("MALLOC_TOP_PAD_", -2, 1 << 28))
_MMAP_THRESHOLD_CAP = 1 << 25   # glibc before 2.35 refuses an mmap threshold above 32 MiB


def keep_freed_memory(mallopt: Callable[[int, int], int] | None = None) -> bool:
    """Set this process's malloc to keep freed memory for reuse (:data:`_ALLOCATOR`), each parameter
    on its own (an mmap threshold refused at 1 GiB is set at 32 MiB); True if all were set, False
    where some were refused or the C library has no ``mallopt`` (not glibc: nothing changes). The
    results do not depend on it. ``mallopt``: the C function, found in the C library by default."""
    if mallopt is None:
        name = ctypes.util.find_library("c")
        try:
            mallopt = ctypes.CDLL(name).mallopt if name else None
        except (OSError, AttributeError):
            mallopt = None
    if mallopt is None:
        return False
    ok = True
    for env, param, value in _ALLOCATOR:
        set_ = mallopt(param, value) == 1
        if not set_ and env == "MALLOC_MMAP_THRESHOLD_":
            set_ = mallopt(param, min(value, _MMAP_THRESHOLD_CAP)) == 1
        ok = ok and set_
    return ok


@contextmanager
def single_threaded_children() -> Iterator[None]:
    """Child processes started inside get one BLAS/OpenMP thread each, and glibc's malloc set
    to keep freed memory (:func:`keep_freed_memory`, read by glibc from the environment at start)."""
    names = _THREADS + tuple(env for env, _, _ in _ALLOCATOR)
    saved = {k: os.environ.get(k) for k in names}
    os.environ.update({k: "1" for k in _THREADS})
    os.environ.update({env: str(value) for env, _, value in _ALLOCATOR if saved[env] is None})  # a user's own wins
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextmanager
def process_pool(workers: int) -> Iterator[cf.ProcessPoolExecutor]:
    """A pool of ``workers`` fresh interpreters (spawned: no state shared with the parent), each
    with one BLAS thread and malloc keeping freed memory."""
    with single_threaded_children(), cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield pool
