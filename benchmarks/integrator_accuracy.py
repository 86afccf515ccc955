"""One 10 ms held-command step of our integrators against RotorPy's tight solve_ivp (rtol 1e-12).

Prints one JSON line: max position / rotor-speed / full-state error per (method, substeps) over
random states of the paper's vehicle. Run: .venv/bin/python benchmarks/integrator_accuracy.py [--n 40]
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from dragaware.rotorpy_oracle import from_rotorpy_state, multirotor, to_rotorpy_state  # noqa: E402

from dragaware import dynamics  # noqa: E402
from dragaware.vehicle import CRAZYFLIE_PAPER  # noqa: E402


def main(n: int = 40, seed: int = 0):
    rng = np.random.default_rng(seed)
    quad = multirotor(CRAZYFLIE_PAPER, {"method": "RK45", "rtol": 1e-12, "atol": 1e-14})
    cases = []
    for _ in range(n):
        q = rng.normal(size=4)
        q = np.array([*(0.3 * q[:3]), 1.0])
        x = np.concatenate([rng.uniform(-5, 5, 3), rng.normal(0, 3, 3), q / np.linalg.norm(q),
                            rng.normal(0, 3, 3), rng.uniform(800, 2500, 4)])
        cmd = rng.uniform(0, 2700, 4)
        ref = from_rotorpy_state(quad.step(to_rotorpy_state(x), {"cmd_motor_speeds": cmd}, 0.01))
        cases.append((x, cmd, ref))
    result = {"machine": "this machine", "n_states": n}
    for method in ("rk4", "rk4-exact-motor"):
        for sub in (1, 2, 4):
            f = dynamics.step_function(CRAZYFLIE_PAPER, 0.01, sub, method)
            errs = np.array([np.abs(np.array(f(x, c)).ravel() - r) for x, c, r in cases])
            result[f"{method}/{sub}"] = {"position_m": float(errs[:, 0:3].max()), "velocity_mps": float(errs[:, 3:6].max()),
                                         "rotor_radps": float(errs[:, 13:17].max())}
    print(json.dumps(result))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="random states (default 40)")
    main(ap.parse_args().n)
