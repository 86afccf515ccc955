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


def results_as_completed(client, fn, args: list[tuple], keys: list):
    """Submit ``fn(*a)`` for every tuple in ``args``; yield (key, result) as each finishes."""
    from distributed import as_completed

    futures = {client.submit(fn, *a, pure=False, retries=RETRIES): k for a, k in zip(args, keys)}
    for fut in as_completed(futures):
        yield futures[fut], fut.result()
