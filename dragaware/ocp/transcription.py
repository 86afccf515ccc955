"""Multiple shooting of the vehicle model on a keyframe grid, as a CasADi ``Opti`` problem.

Decision variables: the state X_k (17: p, v, q, w, eta) at every grid point k = 0..N and the
commanded rotor speeds U_k (4, rad/s) on every interval, bounded to the vehicle's
[rotor_speed_min, rotor_speed_max]. Defects: X_{k+1} = F(X_k, U_k, h_k), where F is the
simulator's own integrator (:func:`dragaware.dynamics.integrate_held_command`: exact motor lag,
classical RK4 on the rigid body over ``substeps`` sub-steps, quaternion renormalised) with the
command held for the interval length h_k, compiled with its derivatives (.compiled); the
motors' clipping is left out because the bounds keep U inside it. The states are boxed by
:func:`state_bounds` (the simulator's crash limits). Rotor speeds are scaled by rotor_speed_max in
the decision vector (so every variable and defect is O(1) for IPOPT); ``X`` and ``U`` below are in
physical units.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import dynamics
from ..interrupts import deferred_interrupt, stop_if_interrupted
from ..vehicle import Vehicle
from ..sim.backends import single_threaded_blas
from ..sim.closed_loop import PAPER_CLOSED_LOOP
from .grid import KeyframeGrid
from .blockmap import block_map
from .compiled import interval_parts

# RK4 sub-steps per 10 ms interval. The simulator takes 2; the OCPs, the ground truth, take 3, whose
# velocity defect against RotorPy's tight RK45 is within the ground truth's bar where 2 is not
# (.layered solves them coarse to fine, from a 2-sub-step solution; figures in benchmarks/README.md).
# The defects are tested.
SUBSTEPS = 3
THREADS = max(1, min(os.cpu_count() or 1, 8))  # the interval maps evaluate in parallel threads


@dataclass
class Transcription:
    opti: ca.Opti
    vehicle: Vehicle
    grid: KeyframeGrid
    X: ca.MX  # (17, N+1), physical units
    U: ca.MX  # (4, N), rad/s
    Xs: ca.MX  # scaled decision variables
    Us: ca.MX
    x_scale: np.ndarray  # (17,)
    u_scale: float

    def set_initial(self, X: np.ndarray, U: np.ndarray) -> None:
        self.opti.set_initial(self.Xs, np.asarray(X, float) / self.x_scale[:, None])
        self.opti.set_initial(self.Us, np.asarray(U, float) / self.u_scale)

    def values(self, sol) -> tuple[np.ndarray, np.ndarray]:
        """(X, U) in physical units from a solution (or ``opti.debug``)."""
        X = np.asarray(sol.value(self.Xs)).reshape(dynamics.N_STATE, -1) * self.x_scale[:, None]
        U = np.asarray(sol.value(self.Us)).reshape(4, -1) * self.u_scale
        return X, U


def state_scale(vehicle: Vehicle) -> np.ndarray:
    s = np.ones(dynamics.N_STATE)
    s[dynamics.ETA] = vehicle.rotor_speed_max
    return s


def state_bounds(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """Box (17,) on the state: position free, |v_i| <= 20 m/s and |w_i| <= 100 rad/s (the simulator's
    crash limits), quaternion components in [-1, 1], rotor speeds in the rotors' range."""
    lo, hi = np.full(dynamics.N_STATE, -np.inf), np.full(dynamics.N_STATE, np.inf)
    lo[dynamics.V], hi[dynamics.V] = -PAPER_CLOSED_LOOP.speed_limit, PAPER_CLOSED_LOOP.speed_limit
    lo[dynamics.Q], hi[dynamics.Q] = -1.0, 1.0
    lo[dynamics.W], hi[dynamics.W] = -PAPER_CLOSED_LOOP.rate_limit, PAPER_CLOSED_LOOP.rate_limit
    lo[dynamics.ETA], hi[dynamics.ETA] = vehicle.rotor_speed_min, vehicle.rotor_speed_max
    return lo, hi


def multiple_shooting(vehicle: Vehicle, grid: KeyframeGrid, substeps: int = SUBSTEPS, compiled="auto") -> Transcription:
    """Variables, dynamics defects, command and state bounds on ``grid`` (module doc); ``compiled``: see
    :func:`.compiled.with_derivatives`."""
    opti = ca.Opti()
    N = grid.N
    x_scale, u_scale = state_scale(vehicle), float(vehicle.rotor_speed_max)
    Xs = opti.variable(dynamics.N_STATE, N + 1)
    Us = opti.variable(4, N)
    X = ca.repmat(ca.DM(x_scale), 1, N + 1) * Xs
    U = u_scale * Us
    columns, chunks = interval_parts(vehicle, substeps, compiled)
    step = block_map(columns, N, THREADS, "ocp_steps", chunks)
    defect = step(X[:, :N], U, ca.DM(grid.h).T) - X[:, 1:]
    opti.subject_to(ca.vec(defect * ca.repmat(ca.DM(1.0 / x_scale), 1, N)) == 0)
    opti.subject_to(opti.bounded(vehicle.rotor_speed_min / u_scale, Us, vehicle.rotor_speed_max / u_scale))
    # the states stay inside the simulator's safety limits (a flight beyond them counts as crashed), the
    # rotor speeds inside the range the bounded commands keep them in, the quaternion inside [-1, 1]
    lo, hi = state_bounds(vehicle)
    opti.subject_to(opti.bounded(ca.repmat(ca.DM(lo / x_scale), 1, N + 1), Xs, ca.repmat(ca.DM(hi / x_scale), 1, N + 1)))
    return Transcription(opti, vehicle, grid, X, U, Xs, Us, x_scale, u_scale)


# Converged: the scaled KKT error below 1e-6 with constraints (keyframes, m; defects, state units) met
# to 1e-9; or, the "acceptable" stop, for 10 iterations in a row constraints met to 1e-7 and the
# objective changing by less than 1e-6 relatively (the nonconvex problem otherwise crawls for hundreds
# of iterations at an objective that no longer moves).
# MUMPS's own row/column scaling is off and its pivot tolerance raised from 1e-6 to 1e-4: with
# MUMPS's defaults IPOPT needed an inertia correction nearly every iteration and crawled; without the
# scaling it converged in fewer iterations to lower objectives, and the stricter pivoting removes the
# Error_In_Step_Computation stops that came with it. A solve that still ends in a numerical error is
# run once more with MUMPS's defaults (MUMPS_DEFAULTS). MUMPS's workspace is its estimate plus 100%
# rather than IPOPT's 1000%: allocated afresh at every factorisation, a larger block is mmapped and
# its pages faulted in each time, while its size does not enter the arithmetic (the same iterates).
# MUMPS orders the KKT matrix by approximate minimum fill (AMF), the fastest of its orderings on the
# OCP comparison's sets (PORD and METIS, its automatic choices, give the same iterates as each other).
# The figures behind each choice: benchmarks/README.md.
IPOPT_OPTIONS = {"tol": 1e-6, "constr_viol_tol": 1e-9, "acceptable_tol": 1e-4, "acceptable_constr_viol_tol": 1e-7,
                 "acceptable_dual_inf_tol": 1e-2, "acceptable_obj_change_tol": 1e-6, "acceptable_iter": 10,
                 "mu_strategy": "adaptive", "bound_relax_factor": 0.0,  # commands never leave their bounds
                 "mumps_scaling": 0, "mumps_permuting_scaling": 0, "mumps_pivtol": 1e-4, "mumps_mem_percent": 100,
                 "mumps_pivot_order": 2}
MUMPS_DEFAULTS = {"mumps_scaling": 77, "mumps_permuting_scaling": 7, "mumps_pivtol": 1e-6}
# IPOPT's options for solving on from an optimum (the l1 relaxation above its exactness threshold,
# a polish of the full OCP to tol 1e-9). With IPOPT's defaults (an adaptive barrier from mu = 0.1,
# slacks pushed 1e-2 into the interior) the first iterations leave the optimum and IPOPT can settle
# in a neighbouring local optimum; started on the barrier path at mu = 1e-6 with the slacks where
# they are, it stays there. The full OCP's own solve stops at tol 1e-6, which resolves its optimum
# only to about that where the multipliers are large, hence tol 1e-9 here.
FROM_OPTIMUM_OPTIONS = {"mu_strategy": "monotone", "mu_init": 1e-6, "tol": 1e-9, "acceptable_iter": 0,
                        "bound_push": 1e-10, "bound_frac": 1e-10, "slack_bound_push": 1e-10, "slack_bound_frac": 1e-10}
NUMERICAL_ERRORS = ("Error_In_Step_Computation", "Restoration_Failed", "Invalid_Number_Detected")


def solve_with_ipopt(tr: Transcription, objective, scale: float, max_iter: int = 3000, verbose: bool = False,
                     ipopt_options: dict | None = None):
    """Minimise ``objective / scale`` (scale: a positive number of the objective's size, so IPOPT sees
    O(1)); returns (solution or ``opti.debug`` when IPOPT stopped early, status dict).

    ``status``: success (IPOPT's own verdict), iterations, solve_time_s (wall clock), message (IPOPT's
    return status), and ``retried`` when a numerical error made it solve again with MUMPS's defaults
    (iterations and time then count both attempts). A run that did not converge still returns its last
    iterate, marked unsuccessful.
    """
    single_threaded_blas()
    opti = tr.opti
    opti.minimize(objective / scale)
    opts = dict(IPOPT_OPTIONS, max_iter=max_iter, print_level=5 if verbose else 0, sb="yes")
    opts.update(ipopt_options or {})
    sol, status = _solve(opti, opts)
    if status["message"] in NUMERICAL_ERRORS:
        first = status
        sol, status = _solve(opti, dict(opts, **MUMPS_DEFAULTS))  # from the same initial point
        status["solve_time_s"] += first["solve_time_s"]
        status["iterations"] += first["iterations"]
        status["retried"] = f"first attempt ended in {first['message']}; solved again with MUMPS's defaults"
    return sol, status


def _solve(opti: ca.Opti, opts: dict):
    import time

    opti.solver("ipopt", {"print_time": False, "error_on_fail": False, "detect_simple_bounds": True}, opts)
    t0 = time.perf_counter()
    with deferred_interrupt() as interrupted:  # Ctrl-C: KeyboardInterrupt after the solve stops
        opti.callback(stop_if_interrupted(interrupted))  # ... at IPOPT's next iteration
        try:
            sol = opti.solve()
        except RuntimeError:  # the interrupt, or older CasADi that raise on failure despite error_on_fail=False
            sol = opti.debug
        finally:
            opti.callback()
    elapsed = time.perf_counter() - t0
    stats = opti.stats()
    return sol, {"success": bool(stats.get("success", False)), "iterations": int(stats.get("iter_count", -1)),
                 "solve_time_s": elapsed, "message": str(stats.get("return_status", ""))}
