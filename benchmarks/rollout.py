"""Closed-loop steps per second: our compiled and evaluator paths at B = 1, 100, 10,000, and RotorPy
3.0.0's sequential simulator (its default RK45 settings, the paper's controller) in the same run.

Prints one JSON line. Run: .venv/bin/python benchmarks/rollout.py [--quick]
A "step" is one 10 ms closed-loop sample of one flight (controller + integration).
"""

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from dragaware.sim.closed_loop import ClosedLoop

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import random_keyframes  # noqa: E402

from dragaware import dynamics, spline  # noqa: E402
from dragaware.planners.minsnap import minsnap_coefficients  # noqa: E402
from dragaware.sim.rollout import MotorNoise, RolloutOptions, rollout  # noqa: E402
from dragaware.vehicle import CRAZYFLIE_PAPER  # noqa: E402


def _plans(n, seed=0):
    pts, yaw = random_keyframes(np.random.default_rng(seed), n)
    d = spline.time_allocation(pts, 2.0)
    return minsnap_coefficients(pts, yaw, d), d


def _rate(C, d, backend, motor_noise=0.0):
    rollout(C[:1], d[:1], options=RolloutOptions(record=False, backend=backend))  # build / load the compiled code first
    t0 = time.perf_counter()
    r = rollout(C, d, noise=MotorNoise(motor_noise), options=RolloutOptions(record=False, backend=backend))
    return float(r.n_flown.sum() / (time.perf_counter() - t0))


def _rotorpy_rate(C, d, n_flights):
    from dragaware.rotorpy_oracle import fly_rotorpy

    steps, t0 = 0, time.perf_counter()
    for i in range(n_flights):
        x0 = dynamics.hover_state(CRAZYFLIE_PAPER, C[i, 0, :3, 0], C[i, 0, 3, 0])
        n = ClosedLoop().n_samples(d[i].sum())
        X, _ = fly_rotorpy(CRAZYFLIE_PAPER, C[i], spline.knot_times(d[i]), n, integrator_kwargs={"method": "RK45"}, x0=x0)
        steps += len(X)
    return steps / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="evaluator at B <= 100 only")
    args = ap.parse_args()
    C, d = _plans(10_000)
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}", "steps_per_s": {}}
    for B in (1, 100, 10_000):
        out["steps_per_s"][f"compiled/B={B}"] = _rate(C[:B], d[:B], "compiled")
        if not (args.quick and B > 100):
            out["steps_per_s"][f"evaluator/B={B}"] = _rate(C[:B], d[:B], "casadi")
    out["steps_per_s"]["compiled/B=10000/noise=100"] = _rate(C, d, "compiled", motor_noise=100.0)
    out["steps_per_s"]["rotorpy-sequential"] = _rotorpy_rate(C, d, 5)
    rp = out["steps_per_s"]["rotorpy-sequential"]
    out["ratio_to_rotorpy"] = {k: v / rp for k, v in out["steps_per_s"].items() if k != "rotorpy-sequential"}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
