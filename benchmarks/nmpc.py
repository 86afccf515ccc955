"""The NMPC's horizon and solver, side by side: tracking and compute per control step.

On keyframe sets of the shifted distribution (consecutive keyframes 1-3 m apart along uniformly
random directions, 2 m/s unless ``--v-avg``; sets the project's other runs do not draw), min-snap references flown
noiselessly with the drag-model NMPC at several horizons (intervals of 20 ms) and with three
solvers (one real-time iteration per step; SQP iterated to convergence; fatrop, CasADi's
structure-exploiting interior point method, to convergence), the SE(3) loop beside them. Per variant: median position error relative to SE(3)'s (per set), median and worst absolute
error (m^2, summed over samples), and the solve time per control step (median, 99th percentile,
on one core). Prints one JSON line.

    .venv/bin/python benchmarks/nmpc.py [--n 20] [--seed 3601] [--v-avg 2] [--only "rti N=20"] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import numpy as np


def variants(quick: bool):
    from dragaware.control.nmpc import NMPC

    if quick:
        return {"rti N=5": NMPC("drag", horizon=5), "sqp N=5": NMPC("drag", horizon=5, solver="sqp")}
    out = {f"rti N={n}": NMPC("drag", horizon=n) for n in (5, 10, 20, 30, 40)}
    out["sqp N=20"] = NMPC("drag", horizon=20, solver="sqp")
    out["fatrop N=20"] = NMPC("drag", horizon=20, solver="fatrop", max_iterations=50)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="keyframe sets")
    ap.add_argument("--seed", type=int, default=3601)
    ap.add_argument("--v-avg", type=float, default=2.0, help="average speed of the time allocation, m/s")
    ap.add_argument("--only", default=None, help="comma-separated variant names (default: all)")
    ap.add_argument("--quick", action="store_true", help="one set, two variants (seconds: the test suite runs it)")
    args = ap.parse_args()
    os.environ.setdefault("DRAGAWARE_THREADS", "1")

    from dragaware import spline
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.planners.minsnap import minsnap_coefficients
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout

    n = 1 if args.quick else args.n
    pts, yaw, _ = evaluation_sets(n, args.seed, SamplerConfig.test_set(steps="sphere", spacing_m=(1.0, 3.0)))
    d = spline.time_allocation(pts, args.v_avg)
    C = np.stack([minsnap_coefficients(p, y, dd) for p, y, dd in zip(pts, yaw, d)])
    if args.quick:
        C, d = C[:, :1], d[:, :1]  # one segment: a second or so of flight
    se3 = rollout(C, d, ClosedLoop(), options=SUMMARY_ONLY).position_error
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores", "sets": n, "seed": args.seed, "v_avg": args.v_avg,
           "se3_median_error_m2": float(np.median(se3)), "variants": {}}
    chosen = variants(args.quick)
    if args.only:
        chosen = {k: chosen[k] for k in args.only.split(",")}
    for name, nmpc in chosen.items():
        batch = rollout(C, d, ClosedLoop(controller=nmpc), options=SUMMARY_ONLY)
        step = batch.step_compute()
        out["variants"][name] = {
            "median_ratio_to_se3": float(np.median(batch.position_error / se3)),
            "median_error_m2": float(np.median(batch.position_error)), "max_error_m2": float(batch.position_error.max()),
            "crashed": int(batch.crashed.sum()), "step_median_ms": step["median_s"] * 1e3, "step_p99_ms": step["p99_s"] * 1e3,
            "qp_failures": step["qp_failures"]}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
