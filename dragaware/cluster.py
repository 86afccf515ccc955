"""Running the pure work units of a long job on a Dask distributed cluster.

A work unit is a pure function of its arguments (a dataset shard: configuration and shard index;
an OCP comparison set: its index and keyframes), so where it runs cannot change its result. The
client submits every unit, gathers the results as they finish and writes them itself, atomically,
so the output is byte-identical to a local run and an interrupted run resumes the same way. A worker
lost mid-task has its task run again elsewhere (Dask's own rescheduling, plus ``RETRIES`` for a
task that raised). Workers build or load their own compiled simulator from their cache; nothing
compiled travels by pickle. ``distributed`` is an optional extra (``pip install dragaware[dask]``),
imported only here.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path

from .errors import InputError

CONNECT_TIMEOUT_S = 10.0
RETRIES = 2


def connect(address: str):
    """A ``distributed.Client`` on the scheduler at ``address`` (e.g. ``tcp://127.0.0.1:8786``), or an
    InputError that says why not (extra missing, scheduler unreachable)."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask distributed: pip install 'dragaware[dask]' -c constraints.txt") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None


@contextlib.contextmanager
def scheduler_client(address: str | None):
    """A client connected to ``address`` (see :func:`connect`), closed however the block ends; None
    when there is no address (the work runs locally). Enter it before writing anything, so an
    unreachable scheduler leaves no output."""
    if not address:
        yield None
        return
    client = connect(address)
    try:
        yield client
    finally:
        client.close()


def results_as_completed(client, fn, args: list[tuple], keys: list):
    """Submit ``fn(*a)`` for every tuple in ``args``; yield (key, result) as each finishes."""
    from distributed import as_completed

    futures = {client.submit(fn, *a, pure=False, retries=RETRIES): k for a, k in zip(args, keys)}
    for fut in as_completed(futures):
        yield futures[fut], fut.result()


@contextlib.contextmanager
def local_processes(folder, workers: int = 2, threads: int = 1):
    """A scheduler on 127.0.0.1 and ``workers`` workers of ``threads`` threads, each a separate
    process (as ``dask scheduler`` / ``dask worker`` by hand), for tests and benchmarks; yields
    (address, worker processes) once every worker has joined, and kills them all on exit. The
    scheduler file goes into ``folder``."""
    sched_file = Path(folder) / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                               "0", "--no-dashboard", "--scheduler-file", str(sched_file)], **quiet)]
    try:
        address = _wait_for_address(sched_file, procs[0], timeout_s=60)
        started = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                     str(sched_file), "--nthreads", str(threads), "--no-dashboard"], **quiet)
                   for _ in range(workers)]
        procs += started
        with connect(address) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address, started
    finally:
        for p in reversed(procs):
            p.kill()
            p.wait(timeout=30)


def _wait_for_address(sched_file: Path, scheduler: subprocess.Popen, timeout_s: float) -> str:
    """The address in a scheduler file, once the scheduler has written all of it."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return json.loads(sched_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            pass  # not yet written, or caught half-written
        if time.monotonic() > deadline or scheduler.poll() is not None:
            raise RuntimeError("the Dask scheduler did not start")
        time.sleep(0.1)
