"""Plans per second of min-snap with RotorPy's midpoint bounds (ours, batched), of equality-only
min-snap (batched) and of RotorPy 3.0.0's MinSnap (cvxopt, one plan at a time), in one run, on the
paper's training distribution.

Prints one JSON line. Run: .venv/bin/python benchmarks/bounded_minsnap.py [--n 4000]
"""

import argparse
import json
import os
import platform
import time

import numpy as np

from dragaware import spline
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.planners.bounded_minsnap import bounded_minsnap_coefficients
from dragaware.planners.minsnap import minsnap_coefficients


def _best_rate(fn, n, repeats=3):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return n / min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--rotorpy-n", type=int, default=100)
    args = ap.parse_args()
    kf = [sample_keyframes(SamplerConfig(), 4242, i) for i in range(args.n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    d = spline.time_allocation(pts, 2.0)
    _, active = bounded_minsnap_coefficients(pts, yaw, d)
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}", "plans": args.n,
           "sets_with_an_active_bound": int(active.any(axis=(1, 2)).sum()), "plans_per_s": {}}
    out["plans_per_s"]["bounded, batched"] = _best_rate(lambda: bounded_minsnap_coefficients(pts, yaw, d), args.n)
    out["plans_per_s"]["equality-only, batched"] = _best_rate(lambda: minsnap_coefficients(pts, yaw, d), args.n)
    from rotorpy.trajectories.minsnap import MinSnap

    k = min(args.rotorpy_n, args.n)
    out["plans_per_s"]["rotorpy MinSnap, one at a time"] = _best_rate(
        lambda: [MinSnap(pts[i], yaw[i], v_avg=2.0, verbose=False) for i in range(k)], k, repeats=1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
