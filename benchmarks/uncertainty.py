"""What verification on an uncertainty set costs per plan, through ``da.plan``, one plan at a time.

On unseen keyframe sets of the paper's test distribution (2 m/s), the default learned planner (PGD,
the bundled model) verified on each uncertainty set (``nominal``: the model alone; ``crazyflie``: the
default's ten corners; ``crazyflie-wind``: 26 with wind), and the exact planner on ``nominal`` and
``crazyflie``, PGD with the robust-label model and the exact planner minimising the mean over the
corners (``robust=True``): the median and 90th percentile plan time after a warm-up, the share of plans that kept
a blend nearer min-snap or min-snap itself, each time also as a multiple of one noiseless flight of
the plan timed in the same run (to compare across machines). Run it on one core for the figures the
README quotes (``DRAGAWARE_THREADS=1 taskset -c 0``). Prints one JSON line.

    .venv/bin/python benchmarks/uncertainty.py [--n 50] [--seed 4300] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

CONFIGS = (  # (name, da.plan keywords)
    ("pgd nominal", {"planner": "pgd", "uncertainty": "nominal"}),
    ("pgd crazyflie", {"planner": "pgd", "uncertainty": "crazyflie"}),
    ("pgd crazyflie-wind", {"planner": "pgd", "uncertainty": "crazyflie-wind"}),
    ("pgd crazyflie, model robust:0", {"planner": "pgd", "uncertainty": "crazyflie", "model": "robust:0"}),
    ("exact nominal", {"planner": "exact", "uncertainty": "nominal"}),
    ("exact crazyflie", {"planner": "exact", "uncertainty": "crazyflie"}),
    ("exact crazyflie, robust (mean over the corners)", {"planner": "exact", "uncertainty": "crazyflie", "robust": True}),
)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50, help="keyframe sets")
    ap.add_argument("--seed", type=int, default=4300)
    ap.add_argument("--quick", action="store_true", help="3 sets, the learned planner only (the test suite's size)")
    args = ap.parse_args()

    import dragaware as da
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout

    n = 3 if args.quick else args.n
    configs = [c for c in CONFIGS if c[1]["planner"] == "pgd"] if args.quick else CONFIGS
    pts, yaw, _ = evaluation_sets(n + 1, args.seed, SamplerConfig.test_set())
    out = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                       "threads": os.environ.get("DRAGAWARE_THREADS", "all")}, "sets": n, "seed": args.seed, "configs": {}}
    ms = [da.plan(pts[i], yaw[i]) for i in range(n + 1)]
    loop = da.ClosedLoop()
    rollout(ms[0].coefficients, ms[0].durations, loop, None, (0.0,), SUMMARY_ONLY)
    flight = []
    for p in ms[1:]:  # one noiseless flight, summaries only, as verification flies them
        t0 = time.perf_counter()
        rollout(p.coefficients, p.durations, loop, None, (0.0,), SUMMARY_ONLY)
        flight.append(time.perf_counter() - t0)
    flight_s = float(np.median(flight))
    out["one_flight_ms"] = flight_s * 1e3
    for name, keywords in configs:
        da.plan(pts[0], yaw[0], **keywords)  # warm: every corner's loop built and compiled
        times, stepped, fell = [], 0, 0
        for i in range(1, n + 1):
            t0 = time.perf_counter()
            plan = da.plan(pts[i], yaw[i], **keywords)
            times.append(time.perf_counter() - t0)
            record = plan.status.get("verify", {}).get("uncertainty") or {}
            stepped += bool(record.get("nominal_choice_rejected"))
            fell += bool(plan.status["fallback"])
        t = np.array(times)
        out["configs"][name] = {
            "median_ms": float(np.median(t) * 1e3), "p90_ms": float(np.percentile(t, 90) * 1e3),
            "median_flights": float(np.median(t) / flight_s), "nominal_choice_rejected": stepped, "fallback": fell}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
