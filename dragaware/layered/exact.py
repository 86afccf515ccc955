"""Planning against the exact closed loop: the noiseless flight of a spline as one CasADi function.

:func:`flight_function` chains the simulator's own 10 ms step (:func:`closed_loop.closed_loop_step`:
reference, SE(3) controller, drag, motor lag, rotor clipping) over the flight's samples with
``mapaccum`` (one node per flight, not an unrolled graph), and returns the labels of DESIGN.md as a
function of the decision vector c: cost(rho_bar) = sum over the samples of tracking + rho_bar effort,
and the position error. Samples and segments are laid out exactly as :mod:`rollout` lays them out
(t_k = min(0.01 k, T), k = 0..K-1), so for a flight that does not crash the numbers equal the
simulator's; the simulator's crash rule (stop and extrapolate) is not part of the function, which
is why every result is judged again by the simulator itself. The rotor clipping is kept as it is
(a kink, not smoothed): reverse mode gives its one-sided derivative.

:func:`solve_exact` is the planner: IPOPT on the reduced (null-space) form of
min_c c'Hc + w cost_rho_bar(flight(c)), limited-memory Hessian, warm start at min-snap.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .. import dynamics, spline
from ..vehicle import PAPER_GAINS, Vehicle
from .closed_loop import DT, SAMPLE, closed_loop_step
from .planner import USABLE_STOPS
from .rollout import n_samples

EXACT_MAX_ITER = 50


def sample_layout(durations) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and local time (s) of every sample of a flight, as the simulator walks it."""
    durations = np.asarray(durations, float)
    knots = spline.knot_times(durations)
    T = knots[-1]
    K = n_samples(T)
    t = np.minimum(np.arange(K) * DT, T)
    seg = (t[:, None] >= knots[1:-1][None, :]).sum(axis=1)
    return seg, t - knots[seg]


def flight_function(vehicle: Vehicle, durations, controller: str = "se3", rho_bars=(0.0,), degree: int = 7,
                    gains=PAPER_GAINS) -> ca.Function:
    """``flight(c) -> (labels (len(rho_bars),), position_error)`` for splines of these durations (s)."""
    durations = np.asarray(durations, float)
    m, nc = len(durations), degree + 1
    seg, tau = sample_layout(durations)
    step = closed_loop_step(vehicle, controller, gains, degree)
    x, coef, t = ca.SX.sym("x", dynamics.N_STATE), ca.SX.sym("coef", 4 * nc), ca.SX.sym("tau")
    x_next, smp = step(x, coef, t, ca.DM.zeros(4))
    rho = ca.DM(list(rho_bars))
    per_sample = ca.vertcat(smp[SAMPLE["tracking"]] + rho * smp[SAMPLE["effort"]], smp[SAMPLE["position_error"]])
    stepper = ca.Function("flight_step", [x, coef, t], [x_next, per_sample])
    walk = stepper.mapaccum("flight", len(seg))

    c = ca.MX.sym("c", 4 * m * nc)
    C = ca.reshape(c, nc, 4 * m)  # column v*m + i: variable v, segment i
    seg_coef = [ca.vec(C[:, [v * m + i for v in range(4)]]) for i in range(m)]
    counts = np.bincount(seg, minlength=m)
    coefs = ca.horzcat(*[ca.repmat(seg_coef[i], 1, int(counts[i])) for i in range(m) if counts[i]])
    yaw0 = C[0, 3 * m]
    x0 = ca.vertcat(C[0, 0], C[0, m], C[0, 2 * m], 0, 0, 0, 0, 0, ca.sin(yaw0 / 2), ca.cos(yaw0 / 2), 0, 0, 0,
                    *([vehicle.hover_rotor_speed] * 4))
    _, Y = walk(x0, coefs, ca.DM(tau).T)
    totals = ca.sum2(Y)
    return ca.Function("exact_flight", [c], [totals[:-1], totals[-1]], ["c"], ["labels", "position_error"])


def solve_exact(problem, weight: float, vehicle: Vehicle, controller: str = "se3", rho_bar: float = 0.0,
                max_iter: int = EXACT_MAX_ITER):
    """IPOPT on min_z (c'Hc + w cost_rho_bar(flight(c))) / J0, c = c0 + N z, for each set of ``problem``.

    Returns (C (B, n_c), info dict of arrays) like the other planners; judge the result with the
    simulator (:class:`TrueCost` and ``planner.finalize``).
    """
    B, n_free = problem.B, problem.N.shape[2]
    C = np.empty_like(problem.c0)
    info = {"success": np.zeros(B, bool), "iterations": np.zeros(B, int), "solve_time_s": np.zeros(B),
            "message": np.empty(B, dtype=object)}
    for i in range(B):
        t0 = time.perf_counter()
        flight = flight_function(vehicle, problem.durations[i], controller, (rho_bar,), problem.degree)
        z = ca.MX.sym("z", n_free)
        c = ca.DM(problem.c0[i]) + ca.mtimes(ca.DM(problem.N[i]), z)
        labels, _ = flight(c)
        J = ca.bilin(ca.DM(problem.H[i]), c, c) + weight * labels[0]
        J0 = float(problem.c0[i] @ problem.H[i] @ problem.c0[i]) + weight * float(flight(problem.c0[i])[0][0])
        opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-6, "acceptable_tol": 1e-4,
                          "acceptable_iter": 3, "hessian_approximation": "limited-memory"},
                "print_time": False, "error_on_fail": False, "show_eval_warnings": False}
        solver = ca.nlpsol("exact_planner", "ipopt", {"x": z, "f": J / max(J0, 1e-12)}, opts)
        sol = solver(x0=np.zeros(n_free))
        stats = solver.stats()
        C[i] = problem.c0[i] + problem.N[i] @ np.asarray(sol["x"]).ravel()
        info["solve_time_s"][i] = time.perf_counter() - t0
        info["iterations"][i] = int(stats.get("iter_count", 0))
        status = str(stats.get("return_status", ""))
        info["message"][i] = status
        info["success"][i] = bool(stats["success"]) or status in USABLE_STOPS  # every iterate is feasible
    return C, info


class TrueCost:
    """cost_rho_bar of decision vectors by the simulator (noiseless, nominal vehicle): the judge of
    every exact plan (``value(C) -> (B,)``), crash rule included."""

    def __init__(self, vehicle: Vehicle, controller: str, rho_bar: float, durations: np.ndarray):
        self.vehicle, self.controller, self.rho_bar, self.durations = vehicle, controller, float(rho_bar), durations

    def value(self, C: np.ndarray) -> np.ndarray:
        from .rollout import rollout

        m = self.durations.shape[1]
        d = self.durations if len(self.durations) == len(C) else np.repeat(self.durations, len(C), axis=0)
        runs = rollout(spline.vector_to_coefficients(C, m), d, self.vehicle, self.controller, 0.0, record=False,
                       rho_bars=(self.rho_bar,))
        return runs.labels[:, 0]

    def value_and_grad(self, C):
        raise NotImplementedError("the simulator gives values only; gradients come from flight_function")
