"""The relaxed layered OCP (the paper's eq. relaxed-problem on the quadrotor), solved by IPOPT.

    minimise   c'Hc + sum_t |u_t|^2 + rho sum_t (|r_t(c) - p_t|^2 + (yaw_ref_t(c) - yaw_t)^2)
    subject to A c = b                                   (the min-snap spline's constraints)
               the same dynamics, start and end conditions and command bounds as the full OCP
               (.full), without the keyframe constraints on the state

r_t(c), yaw_ref_t(c) the spline reference at the grid times (linear in c; lifted to variables
tied to c by linear equalities, so the Hessian keeps the grid's band structure); yaw_t the Hopf yaw
of the state; u_t the wrench of the commands as in .objective; the sums run over the grid points
(t = 0..N) for the reference gap and over the intervals for the effort. :func:`rho_sweep` solves it
for a list of rho, each solve warm-started from the last. Every solution also carries the paper's
objective of its state trajectory (.objective), so it can be set beside the full OCP's.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import dynamics, spline
from ..keyframes import validate_keyframes
from ..planners.minsnap import minsnap_coefficients
from ..vehicle import Vehicle, get_vehicle
from .full import constrain_start_and_end
from .grid import keyframe_grid
from .guess import initial_guess
from .compiled import grid_point
from .objective import acceleration_function, paper_objective, wrench_function
from .solution import OCPSolution
from .transcription import SUBSTEPS, THREADS, multiple_shooting, solve_with_ipopt

DEGREE = 7


def _relaxed_terms(vehicle, tr, R, yaw_ref):
    gap = ca.sumsqr(R - tr.X[dynamics.P, :])
    _, yaw = grid_point(vehicle).map(tr.grid.N + 1, "thread", THREADS)(tr.X)
    dyaw = yaw_ref - yaw
    yaw_gap = ca.sumsqr(ca.atan2(ca.sin(dyaw), ca.cos(dyaw)))
    u = wrench_function(vehicle).map(tr.grid.N)(tr.U)
    return {"effort": ca.sumsqr(u), "position_gap": gap, "yaw_gap": yaw_gap}


def solve_relaxed(points, yaw=None, rho: float = 100.0, vehicle: Vehicle | str = "crazyflie-paper", v_avg: float = 2.0,
                  guess: str = "closed-loop", controller="se3", substeps: int = SUBSTEPS, max_iter: int = 3000,
                  verbose: bool = False, warm_start: OCPSolution | None = None) -> OCPSolution:
    """Solve the relaxed OCP for one rho (> 0) through keyframes ``points`` (n, 3) m, ``yaw`` (n,) rad.

    warm_start: a solution of the same keyframes (e.g. another rho) to start from; else ``guess``.
    ``objective`` holds the relaxed objective and its parts, and the paper's objective of the states.
    """
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"rho must be a positive number, got {rho!r}")
    vehicle = get_vehicle(vehicle)
    kf = validate_keyframes(points, yaw, v_avg)
    d = spline.time_allocation(kf.points, kf.v_avg)
    grid = keyframe_grid(d)
    m = grid.m
    tr = multiple_shooting(vehicle, grid, substeps)
    opti = tr.opti
    accel = acceleration_function(vehicle)
    constrain_start_and_end(tr, kf.points, kf.yaw, lambda k: accel(tr.X[:, k]))

    A, b = spline.constraint_system(kf.points[None], kf.yaw[None], d[None], DEGREE)
    H = spline.snap_cost_matrix(d, DEGREE)
    n_c = H.shape[0]
    E = spline.evaluation_matrix(d, grid.t, 0, DEGREE)  # (N+1, m (n+1)) one variable
    c = opti.variable(n_c)
    opti.subject_to(ca.mtimes(ca.DM(A[0]), c) == ca.DM(b[0]))
    R = opti.variable(3, grid.N + 1)
    yaw_ref = opti.variable(1, grid.N + 1)
    per_var = m * (DEGREE + 1)
    for v in range(3):
        opti.subject_to(R[v, :].T == ca.mtimes(ca.DM(E), c[v * per_var:(v + 1) * per_var]))
    opti.subject_to(yaw_ref.T == ca.mtimes(ca.DM(E), c[3 * per_var:4 * per_var]))
    terms = _relaxed_terms(vehicle, tr, R, yaw_ref)
    c_ms = spline.coefficients_to_vector(minsnap_coefficients(kf.points[None], kf.yaw[None], d[None])[0])
    # On {A c = b}, c'Hc = c_ms'Hc_ms + (c - c_ms)'H(c - c_ms) exactly (c_ms is min-snap: H c_ms is in the
    # row space of A). IPOPT minimises the objective without that constant, which would otherwise dwarf
    # the trajectory's part and hide it below IPOPT's tolerances.
    snap_ms = float(c_ms @ H @ c_ms)
    J_var = (ca.bilin(ca.DM(H), c - c_ms, c - c_ms) + terms["effort"]
             + rho * (terms["position_gap"] + terms["yaw_gap"]))

    if warm_start is not None:
        X0, U0 = warm_start.X, warm_start.U
        c0 = spline.coefficients_to_vector(warm_start.coefficients)
    else:
        X0, U0 = initial_guess(guess, vehicle, grid, kf.points, kf.yaw, spline.vector_to_coefficients(c_ms, m, DEGREE),
                               controller, substeps)
        c0 = c_ms
    tr.set_initial(X0, U0)
    opti.set_initial(c, c0)
    ref0 = np.stack([E @ c0[v * per_var:(v + 1) * per_var] for v in range(4)])
    opti.set_initial(R, ref0[:3])
    opti.set_initial(yaw_ref, ref0[3:4])
    scale = max(float(opti.value(J_var, opti.initial())), 1.0)
    sol, status = solve_with_ipopt(tr, J_var, scale, max_iter, verbose)
    X, U = tr.values(sol)
    c_opt = np.asarray(sol.value(c)).ravel()
    values = {k: float(sol.value(v)) for k, v in terms.items()}
    values["reference_snap"] = float(c_opt @ H @ c_opt)
    values["minsnap_snap"] = snap_ms
    values["relaxed_objective"] = values["reference_snap"] + values["effort"] + rho * (values["position_gap"] + values["yaw_gap"])
    objective = dict(paper_objective(vehicle, grid, X, U), **{"relaxed": values})
    status["guess"] = "warm-start" if warm_start is not None else guess
    solution = OCPSolution("relaxed", float(rho), grid, kf.points, kf.yaw, X, U, objective, status,
                           spline.vector_to_coefficients(c_opt, m, DEGREE))
    status["keyframe_miss_m"] = solution.keyframe_miss()
    status["constraint_residual"] = float(np.abs(A[0] @ c_opt - b[0]).max())
    return solution


def rho_sweep(points, yaw=None, rhos=(1.0, 10.0, 100.0, 1e3, 1e4), progress: bool = False, **kw) -> list[OCPSolution]:
    """Relaxed solves for each rho in turn, each warm-started from the previous solution."""
    from tqdm.auto import tqdm

    out, last = [], None
    for rho in tqdm(list(rhos), desc="relaxed OCP over rho", unit="solve", disable=not progress):
        last = solve_relaxed(points, yaw, rho, warm_start=last, **kw)
        out.append(last)
    return out
