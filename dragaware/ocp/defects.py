"""An OCP solution's dynamics defects against RotorPy 3.0.0 (the test-only oracle, in the test extra).

For each grid interval, the largest difference between the OCP's next state and RotorPy's
``Multirotor.step`` from the OCP's state with the OCP's command held over the interval (RotorPy's
aerodynamics on, ``solve_ivp`` RK45 at rtol 1e-9, atol 1e-11): position (m), velocity (m/s) and rotor
speed (rad/s). The ground-truth experiment and the OCP tests both judge the transcription by it.
"""

from __future__ import annotations

import numpy as np

from .. import dynamics
from ..vehicle import CRAZYFLIE_PAPER


def rotorpy_defects(solution, every: int = 1) -> dict:
    """The largest defects of the solution's grid intervals (every ``every``-th) against RotorPy (module doc)."""
    from ..rotorpy_oracle import from_rotorpy_state, multirotor, to_rotorpy_state

    quad = multirotor(CRAZYFLIE_PAPER)
    X, U, h = solution.X, solution.U, solution.grid.h
    worst = np.zeros(3)
    for k in range(0, solution.grid.N, every):
        nxt = from_rotorpy_state(quad.step(to_rotorpy_state(X[:, k]), {"cmd_motor_speeds": U[:, k]}, h[k]))
        err = np.abs(nxt - X[:, k + 1])
        worst = np.maximum(worst, [err[dynamics.P].max(), err[dynamics.V].max(), err[dynamics.ETA].max()])
    return {"position_m": float(worst[0]), "velocity_m_s": float(worst[1]), "rotor_speed_rad_s": float(worst[2])}
