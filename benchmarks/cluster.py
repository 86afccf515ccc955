"""Overhead of the cluster path: `dragaware collect` locally against the same collection through a
Dask scheduler with two single-threaded worker processes on this machine.

Prints one JSON line. Run: .venv/bin/python benchmarks/cluster.py [--n 20000] [--shard-size 1000]
Both runs use the same configuration (seed 0) and the compiled simulator already in the cache; the
local run uses `--workers 2` (two processes, as the cluster); the cluster is a scheduler and two
`dask worker --nthreads 1` processes started here; both outputs are compared byte for byte.
"""

import argparse
import filecmp
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dragaware.cluster import local_processes

DRAGAWARE = os.path.join(os.path.dirname(sys.executable), "dragaware")


def _collect(args, out, extra):
    t0 = time.perf_counter()
    subprocess.run([DRAGAWARE, "collect", "--n", str(args.n), "--shard-size", str(args.shard_size), "--seed", "0",
                    "--quiet", "--out", str(out), *extra], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--shard-size", type=int, default=1000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _collect(argparse.Namespace(n=200, shard_size=100), tmp / "warm", [])  # compile (or load) once
        with local_processes(tmp, workers=2, threads=1) as (address, _):
            local = _collect(args, tmp / "local", ["--workers", "2"])
            cluster = _collect(args, tmp / "cluster", ["--scheduler", address])
        names = sorted(p.name for p in (tmp / "local").iterdir())
        _, mismatch, errors = filecmp.cmpfiles(tmp / "local", tmp / "cluster", names, shallow=False)
    print(json.dumps({
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "flights": args.n, "shard_size": args.shard_size,
        "local_workers2_s": round(local, 2), "cluster_2_workers_s": round(cluster, 2),
        "cluster_over_local": round(cluster / local, 3), "identical_files": not mismatch and not errors,
    }))


if __name__ == "__main__":
    main()
