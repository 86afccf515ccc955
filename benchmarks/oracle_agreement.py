"""Agreement with RotorPy 3.0.0, as figures: min-snap, controller and whole closed-loop flights.

Prints one JSON line. Run: .venv/bin/python benchmarks/oracle_agreement.py [--n 20]
Flights: 20 of the paper's distribution (seeded), flown noiselessly by both controllers here and in
RotorPy (solve_ivp RK45, rtol 1e-9, atol 1e-11, the paper's controller written on its SE3Control).
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import random_keyframes  # noqa: E402
from dragaware.rotorpy_oracle import fly_rotorpy  # noqa: E402
from test_closed_loop import _hopf_yaw, _labels_from  # noqa: E402

from dragaware import dynamics, spline  # noqa: E402
from dragaware.planners.minsnap import minsnap_coefficients  # noqa: E402
from dragaware.sim.closed_loop import ClosedLoop  # noqa: E402
from dragaware.sim.rollout import rollout  # noqa: E402
from dragaware.vehicle import CRAZYFLIE_PAPER  # noqa: E402


def main(n_flights: int = 20):
    from rotorpy.trajectories.minsnap import MinSnap

    rng = np.random.default_rng(11)
    pts, yaw = random_keyframes(rng, n_flights)
    d = spline.time_allocation(pts, 2.0)
    C = minsnap_coefficients(pts, yaw, d)
    out = {"n_flights": n_flights}
    worst = 0.0
    for i in range(n_flights):
        ref = MinSnap(pts[i], yaw[i], v_max=1e4, yaw_rate_max=1e4, v_avg=2.0, verbose=False)
        tk = spline.knot_times(d[i])
        ts = np.linspace(0, tk[-1], 1000)
        ours = spline.evaluate(C[i], tk, ts)
        theirs = np.array([[*ref.update(t)["x"], ref.update(t)["yaw"]] for t in ts])
        worst = max(worst, float(np.abs(ours - theirs).max()))
    out["minsnap_max_abs_error"] = worst
    for controller in ("se3", "se3-drag"):
        r = rollout(C, d, ClosedLoop(controller=controller))
        stats = {"calm": [], "saturating": [], "label_rel": [], "crash_flags_agree": True}
        for i in range(n_flights):
            n = int(r.n_total[i])
            x0 = dynamics.hover_state(CRAZYFLIE_PAPER, C[i, 0, :3, 0], C[i, 0, 3, 0])
            X, controls = fly_rotorpy(CRAZYFLIE_PAPER, C[i], spline.knot_times(d[i]), n, controller == "se3-drag", x0=x0)
            err = float(np.abs(r.states[i, :len(X), :3] - X[:, :3]).max())
            stats["saturating" if r.saturated_fraction[i] > 0 else "calm"].append(err)
            stats["crash_flags_agree"] &= bool(r.crashed[i]) == (len(X) < n)
            ts = np.arange(len(X)) * 0.01
            tk = spline.knot_times(d[i])
            theirs = _labels_from(X, controls, zip(spline.evaluate(C[i], tk, ts)[:, :3], spline.evaluate(C[i], tk, ts, 1)[:, :3]), _hopf_yaw)
            stats["label_rel"].append(float(np.max(np.abs(r.labels[i] - theirs) / theirs)))
        out[controller] = {
            "n_calm": len(stats["calm"]), "n_saturating": len(stats["saturating"]),
            "max_position_error_calm_m": max(stats["calm"], default=None),
            "max_position_error_saturating_m": max(stats["saturating"], default=None),
            "max_label_relative_difference": max(stats["label_rel"]),
            "crash_flags_agree": stats["crash_flags_agree"],
        }
    print(json.dumps(out))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="flights of the paper's distribution (default 20)")
    main(ap.parse_args().n)
