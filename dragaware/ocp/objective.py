"""The paper's objective (its OCP, eq. (11)) on a trajectory given on the grid.

    J = C + E,   C = sum_t h_t |snap_t|^2 + sum_t h_t yaw_rate_t^2,   E = sum_t |u_t|^2

* snap_t: second divided difference, on the grid, of the acceleration the vehicle model gives at
  the grid states (v' of :func:`dragaware.dynamics.rigid_body_derivative`, world frame, m/s^2), at
  the N - 1 interior points, with the non-uniform formula at segment joins (m/s^4);
* yaw_rate_t: forward difference of the Hopf yaw of the attitude, wrapped, on each interval (rad/s);
* u_t = (u1, u2): collective thrust (N) and body moments (N m) the commanded rotor speeds produce
  through the vehicle's allocation matrix, one per interval; the paper's D_t = I.

The paper writes C as a plain sum over a 0.01 s grid; in its drag-aware problem it becomes the
spline integral c'Hc. We weight C by the interval lengths (a quadrature of that integral), so C of a
flown min-snap reference approaches c'Hc and the relaxed OCP's objective can approach the full one.
E stays a plain sum, as in the paper's inner problem and the tracking-cost labels.
One CasADi function serves the OCPs (symbolic) and the flown trajectories of the other methods.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import dynamics
from ..geometry import hopf_yaw, wrap_angle
from ..vehicle import Vehicle
from .grid import KeyframeGrid


def acceleration_function(vehicle: Vehicle) -> ca.Function:
    """``accel(x[17]) -> a[3]``: world-frame acceleration at state x (rotor speeds from x), m/s^2."""
    x = ca.SX.sym("x", dynamics.N_STATE)
    return ca.Function("accel", [x], [dynamics.rigid_body_derivative(vehicle, x, x[dynamics.ETA])[3:6]])


def yaw_function() -> ca.Function:
    x = ca.SX.sym("x", dynamics.N_STATE)
    return ca.Function("yaw", [x], [hopf_yaw(dynamics.quat_to_rotmat(x[dynamics.Q]))])


def wrench_function(vehicle: Vehicle) -> ca.Function:
    """``u(eta_cmd[4]) -> (u1, u2)[4]``: thrust (N) and moments (N m) of commanded rotor speeds (rad/s)."""
    eta = ca.SX.sym("eta_cmd", 4)
    return ca.Function("wrench", [eta], [ca.mtimes(ca.DM(vehicle.allocation), vehicle.k_eta * eta**2)])


def grid_accelerations(vehicle: Vehicle, X):
    """Accelerations (3, N+1) at the grid states X (17, N+1), m/s^2."""
    return acceleration_function(vehicle).map(X.shape[1])(X)


def grid_yaw(X):
    """Hopf yaw (1, N+1) of the grid states, rad."""
    return yaw_function().map(X.shape[1])(X)


def trajectory_cost_terms(grid: KeyframeGrid, A, yaw) -> dict:
    """C's two parts, ``snap`` and ``yaw_rate``, of accelerations A (3, N+1) m/s^2 and yaws (1, N+1)
    rad on the grid (CasADi expressions, MX or DM)."""
    h = grid.h
    jerk = (A[:, 1:] - A[:, :-1]) * ca.repmat(ca.DM(1.0 / h).T, 3, 1)  # at interval midpoints
    mid = 0.5 * (h[1:] + h[:-1])
    snap = (jerk[:, 1:] - jerk[:, :-1]) * ca.repmat(ca.DM(1.0 / mid).T, 3, 1)  # (3, N-1) at interior points
    dyaw = yaw[1:] - yaw[:-1]
    yaw_rate = wrap_angle(dyaw) * ca.DM(1.0 / h).T
    return {"snap": ca.sum2(ca.sum1(snap**2) * ca.DM(mid).T), "yaw_rate": ca.sum2(yaw_rate**2 * ca.DM(h).T)}


def effort_term(vehicle: Vehicle, U):
    """E = sum_k |u_k|^2 of commanded rotor speeds U (4, N) rad/s, u the wrench (N, N m)."""
    return ca.sum1(ca.sum2(wrench_function(vehicle).map(U.shape[1])(U) ** 2))


def objective_terms(vehicle: Vehicle, grid: KeyframeGrid, X, U, A=None, yaw=None) -> dict:
    """C's two parts and E as CasADi expressions of X (17, N+1) and U (4, N) (MX or DM).

    A (3, N+1) and yaw (1, N+1) may be given as lifted variables equal to :func:`grid_accelerations`
    and :func:`grid_yaw` of X (so that the snap term is quadratic and the Hessian keeps the band
    structure of the grid); by default they are computed from X.
    """
    A = grid_accelerations(vehicle, X) if A is None else A
    yaw = grid_yaw(X) if yaw is None else yaw
    return {**trajectory_cost_terms(grid, A, yaw), "effort": effort_term(vehicle, U)}


def paper_objective(vehicle: Vehicle, grid: KeyframeGrid, X: np.ndarray, U: np.ndarray) -> dict:
    """Numbers for a trajectory: ``{"snap", "yaw_rate", "effort", "objective"}`` (see module doc)."""
    terms = objective_terms(vehicle, grid, ca.DM(np.asarray(X, float)), ca.DM(np.asarray(U, float)))
    out = {k: float(v) for k, v in terms.items()}
    out["objective"] = out["snap"] + out["yaw_rate"] + out["effort"]
    return out
