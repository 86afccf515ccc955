"""What every experiment over keyframe sets shares: where each set is computed, and the files that
let a run be resumed.

* :func:`each_set`: ``fn(*args)`` for every job, yielded as ``(key, result)`` as each finishes: on
  a Dask cluster (a client from :func:`dragaware.cluster.scheduler_client`), in local worker
  processes (:func:`dragaware.processes.process_pool`, cancelled when the run is interrupted), or
  here, one after the other. ``fn`` must be a pure function of its arguments, so the three give the
  same results; :func:`results_in_order` collects them in the jobs' order.
* :class:`SetFiles`: one JSON file per finished set, ``set_NNNN.json``, holding the run's settings
  and the set's result, written as the set finishes (all or none); a resumed run keeps those of the
  same settings and refuses a folder that holds another run's.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from ..errors import InputError
from ..io import read_json, write_atomic


@contextlib.contextmanager
def each_set(fn, args: list[tuple], keys: list, client=None, workers: int = 1):
    """A context whose value iterates over ``(key, fn(*a))`` for the jobs ``args`` (module doc)."""
    from ..cluster import results_as_completed
    from ..processes import pool_results_as_completed, process_pool

    if client is not None:
        yield results_as_completed(client, fn, args, keys)
    elif workers > 1 and len(args) > 1:
        pool = process_pool(min(workers, len(args)))
        try:
            yield pool_results_as_completed(pool, fn, args, keys)
        finally:
            pool.shutdown(cancel_futures=True)  # an interrupted run does not wait for the queue
    else:
        yield zip(keys, (fn(*a) for a in args))


def results_in_order(fn, args: list[tuple], client=None, workers: int = 1, bar=None) -> list:
    """``[fn(*a) for a in args]``, computed by :func:`each_set` wherever it computes them, in the
    order of ``args``; ``bar``: a tqdm bar advanced as each finishes."""
    got = {}
    with each_set(fn, args, list(range(len(args))), client, workers) as work:
        for i, result in work:
            got[i] = result
            if bar is not None:
                bar.update()
    return [got[i] for i in range(len(args))]


class SetFiles:
    """The finished sets of a run in ``folder`` (module doc): ``{settings_key: settings, result_key:
    result}`` per file."""

    def __init__(self, folder, settings: dict, what: str, settings_key: str = "settings", result_key: str = "result"):
        self.folder, self.settings, self.what = Path(folder), settings, what
        self.settings_key, self.result_key = settings_key, result_key

    def path(self, i: int) -> Path:
        return self.folder / f"set_{i:04d}.json"

    def start(self, n: int, resume: bool, valid=None) -> dict:
        """{set index: result} of the sets below n a resumed run keeps (``valid(i, result)`` says
        whether a kept result is whole); without ``resume`` every earlier set file is removed. One
        InputError where a kept file belongs to a run of other settings."""
        self.folder.mkdir(parents=True, exist_ok=True)
        if not resume:
            for f in self.folder.glob("set_*.json"):
                f.unlink()
            return {}
        done = {}
        for i in range(n):
            path = self.path(i)
            if not path.exists():
                continue
            saved = read_json(path, self.what)
            if saved.get(self.settings_key) != self.settings:
                raise InputError(f"{str(self.folder)!r} holds sets of a run with other settings "
                                 f"({saved.get(self.settings_key)}); use another --out, or run without --resume")
            result = saved.get(self.result_key)
            if valid is not None and not valid(i, result):
                raise InputError(f"{self.what} file {str(path)!r} does not hold the result of set {i}")
            done[i] = result
        return done

    def complete(self, fn, jobs: list[tuple], resume: bool, workers: int = 1, desc: str = "sets",
                 progress: bool = True) -> dict:
        """{set index: result} of every job: those a resumed run keeps (:meth:`start`), the rest
        computed by :func:`each_set` as ``fn(*job)`` in ``workers`` processes, each saved as it
        finishes, under a tqdm bar named ``desc``."""
        from tqdm.auto import tqdm

        done = self.start(len(jobs), resume)
        todo = [i for i in range(len(jobs)) if i not in done]
        with tqdm(total=len(jobs), initial=len(done), desc=desc, unit="set", disable=not progress) as bar:
            with each_set(fn, [jobs[i] for i in todo], todo, workers=workers) as work:
                for i, result in work:
                    self.save(i, result)
                    done[i] = result
                    bar.update()
        return done

    def save(self, i: int, result) -> None:
        """Write set i's file (NaN allowed: a failed solve's figures are kept as they came)."""
        write_atomic(self.path(i), json.dumps({self.settings_key: self.settings, self.result_key: result}, indent=1) + "\n")
