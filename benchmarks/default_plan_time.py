"""The default plan's time through ``da.plan``, alone: for comparing two versions of the code.

Plans the first n + 1 unseen sets of the paper's test distribution (seed 4300) with the default
learned planner (PGD, verified on the corners of ``crazyflie``), the first as a warm-up, the rest
``--repeat`` times, and prints the median plan time in ms. Point ``PYTHONPATH`` at another checkout
to time that one, alternating, on one core (``DRAGAWARE_THREADS=1 taskset -c 0``), as
``benchmarks/README.md`` does.

    .venv/bin/python benchmarks/default_plan_time.py [--n 50] [--repeat 2] [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50, help="keyframe sets")
    ap.add_argument("--repeat", type=int, default=2, help="times each set is planned")
    ap.add_argument("--quick", action="store_true", help="3 sets once (the test suite's size)")
    args = ap.parse_args()

    import dragaware as da
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig

    n, repeat = (3, 1) if args.quick else (args.n, args.repeat)
    pts, yaw, _ = evaluation_sets(n + 1, 4300, SamplerConfig.test_set())
    da.plan(pts[0], yaw[0], planner="pgd")
    times = []
    for _ in range(repeat):
        for i in range(1, n + 1):
            t0 = time.perf_counter()
            da.plan(pts[i], yaw[i], planner="pgd")
            times.append(time.perf_counter() - t0)
    print(f"{np.median(times) * 1e3:.1f} ms median over {len(times)} plans")


if __name__ == "__main__":
    main()
