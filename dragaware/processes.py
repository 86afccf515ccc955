"""Local worker processes for pure work units (dataset shards, model trainings, OCP comparison sets).

Workers are spawned, not forked, so none inherits CasADi, OpenBLAS or tqdm state from the parent,
and each ends itself when its parent dies, even by ``kill -9``. Compiled code is not sent to them:
each loads the simulator and the OCP externals from the on-disk cache, which is written by atomic
rename, so workers compiling at once never load a half-written library.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed


def exit_with_parent(threads: int | None = None) -> None:
    """Worker initializer: end this worker when the process that started it dies; ``threads``: the
    compiled drivers' thread count in the worker (``DRAGAWARE_THREADS``, unless already set), so that
    workers side by side do not run more threads than there are cores (an OpenMP thread that waits
    spins on its core)."""
    if threads is not None:
        os.environ.setdefault("DRAGAWARE_THREADS", str(threads))
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes that end with this one; use it as a context manager."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=exit_with_parent, initargs=(max(1, cores // max(1, workers)),))


def pool_results_as_completed(pool: ProcessPoolExecutor, fn, args: list[tuple], keys: list):
    """Submit ``fn(*a)`` to the pool for every tuple in ``args``; yield (key, result) as each finishes."""
    futures = {pool.submit(fn, *a): k for a, k in zip(args, keys)}
    for fut in as_completed(futures):
        yield futures[fut], fut.result()
