"""The paper's quadrotor OCP (eq. quad-master-problem), solved by multiple shooting and IPOPT.

    minimise   sum_t h_t |snap_t|^2 + sum_t h_t yaw_rate_t^2 + sum_t |u_t|^2      (see .objective)
    subject to X_{k+1} = F_h(X_k, U_k)              k = 0..N-1   (see .transcription)
               X_0 = hover at the first keyframe (its yaw, rotors at hover speed)
               p(X_{K_j}) = keyframe j              j = 1..m     (K_j the keyframe grid indices)
               v(X_N) = 0, w(X_N) = 0, a_N = 0                    (at rest at the end)
               rotor_speed_min <= U_k <= rotor_speed_max

on the keyframe-aligned grid (.grid) with segment durations from the usual time allocation
(distance / v_avg). The yaw keyframes after the first are not constraints: the paper's R holds the
positions (its C only penalises the yaw rate).
"""

from __future__ import annotations

import numpy as np

from .. import dynamics, spline
from ..keyframes import validate_keyframes
from ..planners.minsnap import minsnap_coefficients
from ..vehicle import Vehicle, get_vehicle
from .grid import keyframe_grid
from .guess import initial_guess
from .objective import objective_terms, paper_objective
from .solution import OCPSolution
from .transcription import SUBSTEPS, lifted_objective_variables, multiple_shooting, set_lifted_initial, solve_with_ipopt


def constrain_start_and_end(tr, points, yaw, accel_at) -> None:
    """Start hovering at the first keyframe (so v = 0, a = 0 there); end at rest: v = 0, w = 0, a = 0.

    accel_at(k): the acceleration expression at grid point k (m/s^2). Unlike the spline, the jerk
    at the ends is left free: with commands held over each interval a zero jerk can only be had by
    holding the vehicle at hover for a whole interval.
    """
    opti, X, vehicle = tr.opti, tr.X, tr.vehicle
    x0 = dynamics.hover_state(vehicle, points[0], yaw[0])
    opti.subject_to((X[:, 0] - x0) / tr.x_scale == 0)
    opti.subject_to(X[dynamics.V, -1] == 0)
    opti.subject_to(X[dynamics.W, -1] == 0)
    opti.subject_to(accel_at(tr.grid.N) == 0)


def solve_full(points, yaw=None, vehicle: Vehicle | str = "crazyflie-paper", v_avg: float = 2.0,
               guess: str = "closed-loop", controller="se3", substeps: int = SUBSTEPS,
               max_iter: int = 3000, verbose: bool = False) -> OCPSolution:
    """Solve the full OCP through keyframes ``points`` (n, 3) m, ``yaw`` (n,) rad.

    guess: ``closed-loop`` (``controller``, a Controller or ``se3`` / ``se3-drag``, flying min-snap) or ``plain`` (see .guess).
    Non-convergence is reported in ``status`` (success false, IPOPT's message), never raised.
    """
    vehicle = get_vehicle(vehicle)
    kf = validate_keyframes(points, yaw, v_avg)
    d = spline.time_allocation(kf.points, kf.v_avg)
    grid = keyframe_grid(d)
    tr = multiple_shooting(vehicle, grid, substeps)
    A, yaw_lifted = lifted_objective_variables(tr)
    constrain_start_and_end(tr, kf.points, kf.yaw, lambda k: A[:, k])
    for j, k in enumerate(grid.keyframe_index[1:], start=1):
        tr.opti.subject_to(tr.X[dynamics.P, int(k)] == kf.points[j])
    terms = objective_terms(vehicle, grid, tr.X, tr.U, A, yaw_lifted)
    J = terms["snap"] + terms["yaw_rate"] + terms["effort"]

    C0 = minsnap_coefficients(kf.points[None], kf.yaw[None], d[None])[0]
    X0, U0 = initial_guess(guess, vehicle, grid, kf.points, kf.yaw, C0, controller, substeps)
    tr.set_initial(X0, U0)
    set_lifted_initial(tr, A, yaw_lifted, X0)
    scale = max(paper_objective(vehicle, grid, X0, U0)["objective"], 1.0)
    sol, status = solve_with_ipopt(tr, J, scale, max_iter, verbose)
    X, U = tr.values(sol)
    status["guess"] = guess
    solution = OCPSolution("full", None, grid, kf.points, kf.yaw, X, U, paper_objective(vehicle, grid, X, U), status)
    status["keyframe_miss_m"] = solution.keyframe_miss()
    return solution
