"""Executors: run tasks somewhere and yield their records as they finish.

An executor only moves work and results; :func:`cosim.sweep.worker.run_task`
does the computing, so every executor gives the same records. Completion
order does not matter: records are keyed by case id (FMPy sweep style).
"""
from __future__ import annotations

import concurrent.futures as cf
import difflib
import logging
import multiprocessing
import os
from contextlib import contextmanager
from typing import Callable, Iterator

from ..errors import ConfigError, ConfigProblem
from .cases import Case
from .worker import run_task

__all__ = ["EXECUTORS", "executor_for", "run_local", "run_dask"]

log = logging.getLogger(__name__)

#: One BLAS/OpenMP thread per worker process: the parallelism is across cases,
#: and a fixed thread count keeps floating-point reductions identical.
_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    saved = {k: os.environ.get(k) for k in _THREADS}
    os.environ.update({k: "1" for k in _THREADS})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_local(tasks: list[list[Case]], *, workers: int, warm_start: bool,
              scheduler: str | None = None) -> Iterator[list[dict]]:
    """A local process pool (fresh interpreters, so workers share no state with the parent)."""
    if scheduler:
        raise ConfigError(ConfigProblem("--scheduler", scheduler, "only the dask executor takes a scheduler",
                                        "--executor dask"))
    with _single_threaded_children(), cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_task, t, warm_start) for t in tasks]
        try:
            for fut in cf.as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()


def run_dask(tasks: list[list[Case]], *, workers: int, warm_start: bool,
             scheduler: str | None = None) -> Iterator[list[dict]]:
    """Dask distributed: an existing scheduler (``scheduler`` address) or a LocalCluster of ``workers``."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError(ConfigProblem("--executor", "dask", "dask.distributed is not installed",
                                        'pip install "finger-cosim[dask]"')) from None
    # distributed logs every connection at INFO; keep the sweep's own log readable unless debugging
    logging.getLogger("distributed").setLevel(
        logging.DEBUG if logging.getLogger().getEffectiveLevel() <= logging.DEBUG else logging.WARNING)
    with _single_threaded_children():
        cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1,
                                                      processes=True, dashboard_address=":0")
        client = Client(scheduler or cluster)
        try:
            futures = [client.submit(run_task, t, warm_start, pure=False) for t in tasks]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


EXECUTORS: dict[str, Callable[..., Iterator[list[dict]]]] = {"local": run_local, "dask": run_dask}


def executor_for(name: str) -> Callable[..., Iterator[list[dict]]]:
    if name not in EXECUTORS:
        close = difflib.get_close_matches(name, EXECUTORS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(ConfigProblem("--executor", name, "unknown executor" + hint, " | ".join(EXECUTORS)))
    return EXECUTORS[name]
