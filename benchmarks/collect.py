"""Data collection at the paper's scale: wall time of `dragaware collect` and RotorPy per flight.

Prints one JSON line. Run: .venv/bin/python benchmarks/collect.py [--n 200000 20000]
Each size runs `dragaware collect --n N --workers 2` into a fresh temporary folder (compiled code
already cached); RotorPy 3.0.0 flies 5 flights of the same distribution sequentially (its default
RK45 settings, the paper's controller) in the same run, and the ratio is per-flight time.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dragaware.sim.closed_loop import ClosedLoop

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from dragaware.rotorpy_oracle import fly_rotorpy  # noqa: E402

from dragaware import dynamics, spline  # noqa: E402
from dragaware.learned.sampling import SamplerConfig, sample_plans  # noqa: E402
from dragaware.vehicle import CRAZYFLIE_PAPER  # noqa: E402

DRAGAWARE = os.path.join(os.path.dirname(sys.executable), "dragaware")


def rotorpy_seconds_per_flight(n_flights=5):
    pts, yaw, d, C = sample_plans(SamplerConfig(), 0, range(n_flights))
    t0 = time.perf_counter()
    for i in range(n_flights):
        x0 = dynamics.hover_state(CRAZYFLIE_PAPER, pts[i, 0], yaw[i, 0])
        n = ClosedLoop().n_samples(d[i].sum())
        fly_rotorpy(CRAZYFLIE_PAPER, C[i], spline.knot_times(d[i]), n, integrator_kwargs={"method": "RK45"}, x0=x0)
    return (time.perf_counter() - t0) / n_flights


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[200_000, 20_000])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}", "workers": args.workers}
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([DRAGAWARE, "collect", "--n", "10", "--out", f"{tmp}/warm", "--quiet"], check=True, stdout=subprocess.DEVNULL)
        for n in args.n:
            t0 = time.perf_counter()
            subprocess.run([DRAGAWARE, "collect", "--n", str(n), "--workers", str(args.workers), "--out", f"{tmp}/n{n}", "--quiet"],
                           check=True, stdout=subprocess.DEVNULL)
            out[f"collect_n{n}_s"] = time.perf_counter() - t0
            out[f"collect_n{n}_flights_per_s"] = n / out[f"collect_n{n}_s"]
    out["rotorpy_s_per_flight"] = rotorpy_seconds_per_flight()
    best = max(v for k, v in out.items() if k.endswith("_flights_per_s"))
    out["speedup_vs_rotorpy_one_core"] = best * out["rotorpy_s_per_flight"]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
