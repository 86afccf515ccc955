"""One trajectory cost and one feasible set for the full OCP and its relaxations (the paper's eq.
(3) on the quadrotor grid), so that the relaxation is exact in the limit.

A **grid trajectory** y = (p, v, a, yaw) holds, at every grid point t_0..t_N (.grid), a position
(m), a velocity (m/s), an acceleration (m/s^2) and a yaw (rad): 10 rows, N + 1 columns. The same
two functions judge the state's trajectory y(x) (p and v of the state, a the vehicle model's
acceleration, yaw the Hopf yaw of the attitude) and a reference r:

    C_h(y) = sum_t mid_t |snap_t(a)|^2 + sum_k h_k yaw_rate_k(yaw)^2        (.objective)
    R_h    = {p(t_Kj) = w_j for every keyframe j,  v = a = 0 at t_0 and t_N}

(the yaw keyframes are in neither problem: the paper's R holds the positions). With E(u) the
effort of the commands (.objective) and the dynamics, bounds and start state of .transcription
and .full:

    full        min_x     C_h(y(x)) + E(u)                  y(x) in R_h
    relaxed     min_{x,r} C_h(r) + E(u) + rho G(r, y(x))    r in R_h; x only by dynamics and start

``reference="grid"``: r free on the grid (the exact relaxation: r = y(x*) of the full optimum x* is
feasible with G = 0, so V_G(rho) <= V_F, and V_G -> V_F as rho grows); ``reference="spline"``: r
the spline's samples r = M c with A c = b (min-snap's constraints; they put r in R_h), the
paper's planning form, whose extra restriction (C4 joins, v = a = j = 0 at the ends, yaw
keyframes) is the parameterisation gap V_S(rho) - V_G(rho) >= 0.

The tracking gap G weighs every grid point by its share of the time, omega_t (s, the trapezoid
rule: half the neighbouring intervals), so rho does not depend on the grid spacing, and measures
every component in milli-units (mm, mm/s, mm/s^2, mrad; ``GAP_WEIGHT`` = 1e6 per SI unit squared),
so that at rho = 1 a gap of 1 mm held for 1 s costs 1 unit of the objective:

    quadratic   G = sum_t omega_t GAP_WEIGHT |r_t - y_t(x)|^2
    l1          G = sum_t omega_t sqrt(GAP_WEIGHT) |r_t - y_t(x)|_1     (by slacks s >= +-(r - y))

the yaw difference wrapped to (-pi, pi]. (In SI units the keyframes' multipliers on the test sets
are of order 1e8 per unit weight: the quadratic penalty's relative error, about
sum lambda^2 / (4 rho omega W V_F), would then be far above 1e-3 at rho = 1e6; in milli-units it
is below it.) The full OCP is solved in the same lifted form, r a variable tied to y(x) by
r_t = y_t(x) (at t_0 only the yaw: the start state fixes the rest); its multipliers are reported per
unit of the l1 penalty's weight, lambda_t / (omega_t sqrt(GAP_WEIGHT)), so they are the exact
penalty's thresholds: the l1 relaxation has the full OCP's minimiser once rho exceeds the largest of
them in magnitude.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import dynamics, spline
from ..geometry import wrap_angle
from ..keyframes import validate_keyframes
from ..planners.minsnap import minsnap_coefficients
from ..vehicle import Vehicle, get_vehicle
from .blockmap import block_map
from .compiled import grid_point, point_parts
from .grid import KeyframeGrid, keyframe_grid
from .guess import guess_reference, initial_guess
from .objective import effort_term, paper_objective, trajectory_cost_terms
from .solution import OCPSolution
from .transcription import SUBSTEPS, THREADS, multiple_shooting, solve_with_ipopt

DEGREE = 7
# Asked for more RK4 sub-steps than the simulator's 2 and given no warm start, a solve first runs at
# 2 and starts from that solution, where the finer solve needs only a few iterations
# (FINE_STAGE_OPTIONS; figures in benchmarks/README.md).
COARSE_SUBSTEPS = 2
# The fine solve starts at the coarse optimum, so it starts IPOPT's barrier parameter at the end of
# its path (mu = 1e-10, the iterate on its bounds) instead of at the default mu = 0.1, which moves the
# iterate back into the interior and solves the problem again; a start at mu = 1e-6 stops above the
# optimum by the barrier's own bias.
FINE_STAGE_OPTIONS = {"mu_strategy": "monotone", "mu_init": 1e-10, "bound_push": 1e-10, "bound_frac": 1e-10,
                      "slack_bound_push": 1e-10, "slack_bound_frac": 1e-10}
COMPONENTS = {"p": slice(0, 3), "v": slice(3, 6), "a": slice(6, 9), "yaw": slice(9, 10)}
GAP_WEIGHT = 1e6  # per m^2, (m/s)^2, (m/s^2)^2, rad^2: the gap in milli-units
REFERENCES = ("grid", "spline")
PENALTIES = ("quadratic", "l1")
YAW_ROW = 9
# The tie r = y(x) of the lifted full OCP weighs its acceleration rows by 0.1: y's acceleration moves
# 27.4 m/s^2 per unit of the scaled rotor speeds, its position and velocity rows by O(1) per unit of
# their variables, and rows that much steeper stalled IPOPT (iteration counts in benchmarks/README.md).
# The constraint's zero set is the same; its multipliers are reported per unscaled row.
TIE_SCALE = {"a": 0.1}


def time_weights(grid: KeyframeGrid) -> np.ndarray:
    """omega_t (N + 1,): each grid point's share of the time, s (they sum to the flight time)."""
    h = grid.h
    return np.concatenate([[0.5 * h[0]], 0.5 * (h[1:] + h[:-1]), [0.5 * h[-1]]])


def state_trajectory(tr, compiled="auto"):
    """y(x) (10, N+1) of the transcription's states: p, v, the model's acceleration, the Hopf yaw."""
    columns, chunks = point_parts(tr.vehicle, compiled)
    a, yaw = block_map(columns, tr.grid.N + 1, THREADS, "ocp_points", chunks)(tr.X)
    return ca.vertcat(tr.X[dynamics.P, :], tr.X[dynamics.V, :], a, yaw)


def reference_cost(grid: KeyframeGrid, R) -> dict:
    """C_h's parts (``snap``, ``yaw_rate``) of a grid trajectory R (10, N+1)."""
    return trajectory_cost_terms(grid, R[COMPONENTS["a"], :], R[YAW_ROW, :])


def wrapped_difference(R, Y):
    """R - Y with the yaw row wrapped to (-pi, pi] (smooth near zero, blind to 2 pi)."""
    d = R - Y
    dyaw = d[YAW_ROW, :]
    return ca.vertcat(d[:YAW_ROW, :], wrap_angle(dyaw))


def constrain_to_feasible_set(opti, grid: KeyframeGrid, R, points) -> dict:
    """R in R_h (module doc); returns the constraints by name, for their multipliers."""
    K = [int(k) for k in grid.keyframe_index]
    N = grid.N
    cons = {
        "keyframes": ca.vertcat(*[R[COMPONENTS["p"], k].T for k in K]) == ca.DM(np.asarray(points, float)),
        "rest": ca.horzcat(R[3:9, 0], R[3:9, N]) == 0,  # v and a at the start and at the end
    }
    for g in cons.values():
        opti.subject_to(g)
    return cons


def tie_scale(N: int) -> np.ndarray:
    """The rows' weights (10, N+1) of the lifted full OCP's tie, ``TIE_SCALE`` per component."""
    scale = np.ones((10, N + 1))
    for name, weight in TIE_SCALE.items():
        scale[COMPONENTS[name]] = weight
    return scale


def tie_mask(N: int) -> np.ndarray:
    """Entries of r = y(x) that the lifted full OCP constrains (10, N+1): all but p, v, a at t_0."""
    mask = np.ones((10, N + 1), bool)
    mask[:YAW_ROW, 0] = False
    return mask


def solve_layered(points, yaw=None, kind: str = "full", rho: float | None = None, reference: str = "grid",
                  penalty: str = "quadratic", vehicle: Vehicle | str = "crazyflie-paper", v_avg: float = 2.0,
                  guess: str = "exact", controller="se3", substeps: int = SUBSTEPS, max_iter: int = 3000,
                  verbose: bool = False, warm_start: OCPSolution | None = None, compiled="auto",
                  ipopt_options: dict | None = None) -> OCPSolution:
    """Solve the full OCP (``kind="full"``) or a relaxed one (``kind="relaxed"``, rho > 0,
    ``reference`` grid | spline, ``penalty`` quadratic | l1) through keyframes ``points`` (n, 3) m,
    ``yaw`` (n,) rad (module doc).

    warm_start: a solution of the same keyframes and grid to start from (its states, commands and
    reference; a spline reference's coefficients are fitted to it where it has none; another
    solution is an InputError); else
    ``guess`` (.guess), its flown spline as the reference (with ``substeps`` above
    ``COARSE_SUBSTEPS``, through a first solve at ``COARSE_SUBSTEPS``, the second started at the end of
    IPOPT's barrier path, ``FINE_STAGE_OPTIONS``; ``status["coarse"]``, and
    ``iterations`` and ``solve_time_s`` count both). Non-convergence is reported in ``status``,
    never raised. ``ipopt_options`` override :data:`.transcription.IPOPT_OPTIONS` (e.g. a tighter
    ``tol``), in the coarse solve too. ``objective``: the paper's objective of the states (``objective``, with its parts),
    ``value`` (the problem's own objective at the solution) and ``parts`` of it; ``extra``:
    ``reference`` (10, N+1) and, for the full OCP, ``multipliers``.
    """
    if kind not in ("full", "relaxed"):
        raise ValueError(f"kind must be 'full' or 'relaxed', got {kind!r}")
    if kind == "relaxed":
        if rho is None or not (np.isfinite(rho) and rho > 0):
            raise ValueError(f"rho must be a positive number, got {rho!r}")
        if reference not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")
        if penalty not in PENALTIES:
            raise ValueError(f"penalty must be one of {PENALTIES}, got {penalty!r}")
    vehicle = get_vehicle(vehicle)
    kf = validate_keyframes(points, yaw, v_avg)
    coarse = None
    if warm_start is None and substeps > COARSE_SUBSTEPS:  # coarse to fine: see COARSE_SUBSTEPS
        coarse = solve_layered(kf.points, kf.yaw, kind, rho, reference, penalty, vehicle=vehicle, v_avg=kf.v_avg,
                               guess=guess, controller=controller, substeps=COARSE_SUBSTEPS, max_iter=max_iter,
                               verbose=verbose, compiled=compiled, ipopt_options=ipopt_options)
        warm_start = coarse
    d = spline.time_allocation(kf.points, kf.v_avg)
    grid = keyframe_grid(d)
    if warm_start is not None:
        warm_start.check_fits(kf.points, kf.yaw, grid)
    N, m = grid.N, grid.m
    omega = time_weights(grid)
    tr = multiple_shooting(vehicle, grid, substeps, compiled)
    opti = tr.opti
    x0 = dynamics.hover_state(vehicle, kf.points[0], kf.yaw[0])
    opti.subject_to((tr.X[:, 0] - x0) / tr.x_scale == 0)
    Y = state_trajectory(tr, compiled)
    R = opti.variable(10, N + 1)
    spline_form = kind == "relaxed" and reference == "spline"
    c = None
    if spline_form:
        A, b = spline.constraint_system(kf.points[None], kf.yaw[None], d[None], DEGREE)
        c = opti.variable(A.shape[2])
        opti.subject_to(ca.mtimes(ca.DM(A[0]), c) == ca.DM(b[0]))
        opti.subject_to(R == _spline_samples(grid, c, m))
        cons = {}
    else:
        cons = constrain_to_feasible_set(opti, grid, R, kf.points)

    cost = reference_cost(grid, R)
    effort = effort_term(vehicle, tr.U)
    D = wrapped_difference(R, Y)
    W = ca.DM(np.tile(omega, (10, 1)))
    S = None
    if kind == "full":
        cons["tie"] = ca.vec(ca.DM(tie_scale(N)) * D)[np.flatnonzero(tie_mask(N).ravel(order="F"))] == 0
        opti.subject_to(cons["tie"])
        J = cost["snap"] + cost["yaw_rate"] + effort
    elif penalty == "quadratic":
        J = cost["snap"] + cost["yaw_rate"] + effort + rho * GAP_WEIGHT * ca.sum1(ca.sum2(W * D**2))
    else:
        S = opti.variable(10, N + 1)
        opti.subject_to(ca.vec(S - D) >= 0)
        opti.subject_to(ca.vec(S + D) >= 0)
        J = cost["snap"] + cost["yaw_rate"] + effort + rho * np.sqrt(GAP_WEIGHT) * ca.sum1(ca.sum2(W * S))

    X0, U0, R0, c0 = _start(warm_start, guess, vehicle, grid, kf, d, controller, substeps, spline_form, kind == "full")
    tr.set_initial(X0, U0)
    opti.set_initial(R, R0)
    if c is not None:
        opti.set_initial(c, c0)
    if S is not None:
        D0 = np.asarray(ca.Function("d0", [tr.Xs, R], [D])(X0 / tr.x_scale[:, None], R0))
        # the slacks start on their bounds, |D|; IPOPT moves its own slacks of S -/+ D >= 0 into the
        # interior by slack_bound_push. (A start 1e-6 inside made the l1 solves from the full optimum,
        # started on the barrier path at mu = 1e-6, leave it: comparison set 5, 4.8e-6 above V_F.)
        opti.set_initial(S, np.abs(D0))
    scale = max(float(opti.value(J, opti.initial())), 1.0)
    options = ipopt_options if coarse is None else dict(FINE_STAGE_OPTIONS, **(ipopt_options or {}))
    sol, status = solve_with_ipopt(tr, J, scale, max_iter, verbose, options)
    X, U = tr.values(sol)
    R_opt = np.asarray(sol.value(R)).reshape(10, N + 1)
    D_opt = np.asarray(sol.value(D)).reshape(10, N + 1)
    parts = {"snap": float(sol.value(cost["snap"])), "yaw_rate": float(sol.value(cost["yaw_rate"])),
             "effort": float(sol.value(effort))}
    value = parts["snap"] + parts["yaw_rate"] + parts["effort"]
    objective = paper_objective(vehicle, grid, X, U)
    if kind == "relaxed":
        gap_parts = {name: float(np.sum(omega * _penalised(D_opt[sl], penalty))) for name, sl in COMPONENTS.items()}
        parts["gap"] = float(sum(gap_parts.values()))
        parts["gap_parts"] = gap_parts
        value += rho * parts["gap"]
        objective["relaxed"] = {"reference": reference, "penalty": penalty, "rho": float(rho), **parts,
                                "relaxed_objective": value, "position_gap": gap_parts["p"], "yaw_gap": gap_parts["yaw"]}
    objective["value"] = value
    objective["parts"] = parts
    extra = {"reference": R_opt, "omega": omega}
    if cons:
        extra["multipliers"] = _multipliers(opti, sol, cons, scale, omega)
    coefficients = None
    if c is not None:
        c_opt = np.asarray(sol.value(c)).ravel()
        coefficients = spline.vector_to_coefficients(c_opt, m, DEGREE)
        status["constraint_residual"] = float(np.abs(A[0] @ c_opt - b[0]).max())
    status["substeps"] = int(substeps)
    status["guess"] = "warm-start" if warm_start is not None else guess
    if coarse is not None:
        status["guess"] = f"{guess}, then the {COARSE_SUBSTEPS}-sub-step solution"
        status["coarse"] = {k: coarse.status[k] for k in ("success", "message", "iterations", "solve_time_s")}
        status["iterations"] += coarse.status["iterations"]
        status["solve_time_s"] += coarse.status["solve_time_s"]
    solution = OCPSolution(kind, None if kind == "full" else float(rho), grid, kf.points, kf.yaw, X, U, objective,
                           status, coefficients, extra)
    status["keyframe_miss_m"] = solution.keyframe_miss()
    status["reference_keyframe_miss_m"] = float(np.linalg.norm(R_opt[:3, grid.keyframe_index].T - kf.points, axis=1).max())
    return solution


def _penalised(D: np.ndarray, penalty: str) -> np.ndarray:
    """The gap's summand per grid point (N+1,) of differences D (k, N+1), milli-units."""
    return (GAP_WEIGHT * D**2 if penalty == "quadratic" else np.sqrt(GAP_WEIGHT) * np.abs(D)).sum(axis=0)


def _spline_samples(grid: KeyframeGrid, c, m: int):
    """r = M c (10, N+1): the spline's position, velocity, acceleration and yaw at the grid times."""
    per = m * (DEGREE + 1)
    E = [ca.DM(spline.evaluation_matrix(grid.durations, grid.t, order, DEGREE)) for order in range(3)]
    rows = [ca.mtimes(E[order], c[v * per:(v + 1) * per]).T for order in range(3) for v in range(3)]
    return ca.vertcat(*rows, ca.mtimes(E[0], c[3 * per:4 * per]).T)


def spline_samples(grid: KeyframeGrid, coefficients) -> np.ndarray:
    """:func:`_spline_samples` in numbers for coefficients (m, 4, n+1)."""
    c = spline.coefficients_to_vector(np.asarray(coefficients, float))
    return np.asarray(ca.evalf(_spline_samples(grid, ca.DM(c), grid.m)))


def trajectory_of_states(vehicle: Vehicle, X: np.ndarray) -> np.ndarray:
    """y(x) (10, N+1) in numbers for states X (17, N+1)."""
    a, yaw = grid_point(vehicle).map(X.shape[1])(ca.DM(X))
    return np.vstack([X[dynamics.P], X[dynamics.V], np.asarray(a), np.asarray(yaw)])


def _start(warm, guess, vehicle, grid, kf, d, controller, substeps, spline_form, full):
    """(X0, U0, R0, c0) from a warm start or the guess (module doc)."""
    if warm is not None:
        X0, U0 = warm.X, warm.U
        R0 = warm.extra.get("reference")
        if R0 is None:
            R0 = trajectory_of_states(vehicle, X0)
        if warm.coefficients is not None:
            c0 = spline.coefficients_to_vector(warm.coefficients)
        else:
            c0 = _fit_spline(grid, kf, d, R0)
        if spline_form:
            R0 = spline_samples(grid, spline.vector_to_coefficients(c0, grid.m, DEGREE))
        return X0, U0, R0, c0
    C_ms = minsnap_coefficients(kf.points[None], kf.yaw[None], d[None])[0]
    C_ref = guess_reference(guess, kf.points, kf.yaw, kf.v_avg, d, C_ms, controller)
    X0, U0 = initial_guess(guess, vehicle, grid, kf.points, kf.yaw, C_ref, controller, substeps)
    # the full OCP starts with r = y(x) met (only the keyframes and the end state to repair, as the
    # states alone would be); a relaxation with the flown spline's samples, which lie in R_h
    R0 = trajectory_of_states(vehicle, X0) if full else spline_samples(grid, C_ref)
    return X0, U0, R0, spline.coefficients_to_vector(C_ref)


def _fit_spline(grid, kf, d, R0) -> np.ndarray:
    """The spline with A c = b closest to R0 in position and yaw at the grid points (least squares)."""
    A, b = spline.constraint_system(kf.points[None], kf.yaw[None], d[None], DEGREE)
    A, b = A[0], b[0]
    E = spline.evaluation_matrix(grid.durations, grid.t, 0, DEGREE)
    M = spline.block_diag_vars(E)
    target = np.concatenate([R0[0], R0[1], R0[2], R0[YAW_ROW]])
    n_c = A.shape[1]
    K = np.block([[M.T @ M + 1e-9 * np.eye(n_c), A.T], [A, np.zeros((A.shape[0], A.shape[0]))]])
    sol = np.linalg.lstsq(K, np.concatenate([M.T @ target, b]), rcond=None)[0]
    return sol[:n_c]


def _multipliers(opti, sol, cons: dict, scale: float, omega: np.ndarray) -> dict:
    """IPOPT's multipliers in the objective's units (CasADi's sign: the Lagrangian f + lambda' g):
    ``keyframes`` (n, 3) of the keyframe positions (objective per m), ``rest`` (6, 2) of v and a at
    the start and the end and, for the lifted full OCP, ``tie`` (10, N+1) of r_t = y_t(x) per unit
    of the l1 penalty's weight, lambda_t / (omega_t sqrt(GAP_WEIGHT)) (0 where not constrained),
    with ``tie_max``, its largest magnitude per component: the l1 penalty is exact above it."""
    N = len(omega) - 1
    lam = {name: np.asarray(sol.value(opti.dual(g)), float).reshape(g.shape, order="F") * scale
           for name, g in cons.items()}
    out = {"keyframes": lam["keyframes"], "rest": lam["rest"]}
    if "tie" in lam:
        flat = np.zeros(10 * (N + 1))
        entries = np.flatnonzero(tie_mask(N).ravel(order="F"))
        flat[entries] = lam["tie"].ravel() * tie_scale(N).ravel(order="F")[entries]  # per unscaled row
        tie = flat.reshape((10, N + 1), order="F") / (omega[None, :] * np.sqrt(GAP_WEIGHT))
        out["tie"] = tie
        out["tie_max"] = {name: float(np.abs(tie[sl]).max()) for name, sl in COMPONENTS.items()}
    return out
