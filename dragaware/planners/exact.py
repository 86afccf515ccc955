"""Planning against the exact closed loop: the noiseless flight of a spline as one CasADi function.

:func:`flight_function` chains the closed loop's own step (reference, controller, drag, motor lag,
rotor clipping) over the samples of the closed loop's schedule with ``mapaccum`` (one node per
flight, not an unrolled graph), from its start state, and returns the labels as a function of
the decision vector c: cost(rho_bar) = sum over the samples of tracking + rho_bar effort, and the
position error. For a flight that does not crash the numbers equal the simulator's; the crash
rule (stop and extrapolate) is not part of the function, which is why every result is judged
again by the simulator itself. The rotor clipping is kept as it is (a kink, not smoothed):
reverse mode gives its one-sided derivative.

:class:`ExactPenalty` is that flight as a penalty: its value is the simulator's noiseless
cost(rho_bar) (crash rule included), its gradient the compiled reverse-mode pass
(:mod:`dragaware.sim.adjoint`) and its CasADi function :func:`flight_function`.

:func:`solve_exact` is the exact planner, min_c c'Hc + w cost_rho_bar(flight(c)) on the null space
of the constraints from min-snap, with one of three optimisers (:class:`ExactOptions`):

* ``bfgs`` (default): BFGS with a weak Wolfe line search on the compiled flight and gradient, from
  the Gauss-Newton matrix (:mod:`dragaware.planners.bfgs`); where it wanders (still going after
  ``switch_after`` trial points), Levenberg-Marquardt from its point on the Gauss-Newton matrices
  of the compiled forward sensitivities (:mod:`dragaware.planners.levenberg`); all sets batched;
* ``bfgs-thorough``: BFGS alone to the end, from the Gauss-Newton matrix and, on the sets where
  that run wanders, from a scaled identity, the better kept: slower on those sets, and now and then
  a deeper basin (the planner before Levenberg-Marquardt, which the experiments use as the bound);
* ``ipopt``: IPOPT with a limited-memory Hessian on :func:`flight_function` in CasADi's virtual
  machine, one set at a time (the first path, kept for comparison; 13 times slower at the median,
  ``benchmarks/planner.py --exact``).
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import dynamics
from ..interrupts import deferred_interrupt
from ..sim.adjoint import flight_gradients
from ..sim.backends import single_threaded_blas
from ..sim.closed_loop import SAMPLE, ClosedLoop
from .bfgs import SECOND_START_AFTER, STARTS, solve_bfgs
from .penalty import refuse_smoothing
from .problem import PlanningProblem, check_iterations
from .verdict import USABLE_STOPS, fly_noiseless, new_info


OPTIMIZERS = ("bfgs", "bfgs-thorough", "ipopt")
DEFAULT_STARTS = ("gauss-newton",)
SWITCH_AFTER = 30  # BFGS trial points past which a run continues by Levenberg-Marquardt (benchmarks/README.md)
DEFAULT_MAX_ITER = {"bfgs": 300, "bfgs-thorough": 300, "ipopt": 50}


@dataclass(frozen=True)
class ExactOptions:
    """``optimizer``: ``bfgs``, ``bfgs-thorough`` or ``ipopt`` (module doc); ``max_iter``: BFGS's limit of trial points
    (flights) per set and start, or IPOPT's iteration limit (default 300 and 50); ``ftol``: BFGS stops
    a run after three steps in a row that lower its objective by less than this fraction;
    ``starts``: BFGS's first Hessian approximations, the better result kept; ``second_start_after``:
    the trial points of the first start's run past which the others run too (0: every start on every
    set; :func:`~dragaware.planners.bfgs.solve_bfgs`); ``switch_after``: the trial points past which
    a BFGS run still going continues by Levenberg-Marquardt (:mod:`dragaware.planners.levenberg`;
    0: BFGS to the end). The defaults run the Gauss-Newton start alone and switch it after 30 trial
    points. ``bfgs-thorough`` sets ``starts=STARTS, switch_after=0``: both starts, the second after
    40 trial points, BFGS to the end (the planner before Levenberg-Marquardt; how the two compare:
    benchmarks/README.md)."""

    optimizer: str = "bfgs"
    max_iter: int | None = None
    ftol: float = 1e-7
    starts: tuple = DEFAULT_STARTS
    second_start_after: int = SECOND_START_AFTER
    switch_after: int = SWITCH_AFTER

    def __post_init__(self):
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r} for the exact planner; use one of {', '.join(OPTIMIZERS)}")
        if self.max_iter is None:
            object.__setattr__(self, "max_iter", DEFAULT_MAX_ITER[self.optimizer])
        if self.optimizer == "bfgs-thorough":
            object.__setattr__(self, "starts", STARTS)
            object.__setattr__(self, "switch_after", 0)
        check_iterations(self.max_iter, "the exact planner's iteration limit", 1)
        if not (np.isfinite(self.ftol) and self.ftol >= 0):
            raise ValueError("ftol must be finite and non-negative")
        object.__setattr__(self, "starts", tuple(self.starts))
        if not self.starts or any(s not in STARTS for s in self.starts):
            raise ValueError(f"starts must be a non-empty sequence of {', '.join(STARTS)}")
        check_iterations(self.second_start_after, "second_start_after", 0)
        check_iterations(self.switch_after, "switch_after", 0)


def flight_function(loop: ClosedLoop, durations, rho_bars=(0.0,), degree: int = 7) -> ca.Function:
    """``flight(c) -> (labels (len(rho_bars),), position_error)`` for splines of these durations (s)."""
    return _flight_function(loop, tuple(float(d) for d in np.asarray(durations, float)),
                            tuple(float(r) for r in rho_bars), degree)


@functools.lru_cache(maxsize=64)
def _flight_function(loop: ClosedLoop, durations: tuple, rho_bars: tuple, degree: int) -> ca.Function:
    m, nc = len(durations), degree + 1
    schedule = loop.schedule(np.array(durations))
    seg, tau = schedule.segment, schedule.tau
    step = loop.step_function(degree)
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
    _, Y = walk(loop.start_state_of_vector(c, m, degree), coefs, ca.DM(tau).T)
    totals = ca.sum2(Y)
    return ca.Function("exact_flight", [c], [totals[:-1], totals[-1]], ["c"], ["labels", "position_error"])


class ExactPenalty:
    """cost_rho_bar of the noiseless flight in ``loop`` as a penalty (module doc). Its value is the
    simulator's, the judge of every plan.

    ``ensemble``: closed loops of vehicles that differ from ``loop``'s (an uncertainty set's corners,
    :func:`~dragaware.planners.verdict.uncertainty_loops`); where given, the penalty is the mean of
    the cost over ``loop`` and every loop of the ensemble (:attr:`loops`): the exact planner then
    plans for the set rather than the model alone."""

    def __init__(self, loop: ClosedLoop, rho_bar: float = 0.0, degree: int = 7, ensemble=()):
        self.loop, self.rho_bar, self.degree = loop, float(rho_bar), degree
        self.ensemble = tuple(ensemble)

    @property
    def loops(self) -> tuple:
        """The closed loops whose costs the penalty averages: ``loop`` first."""
        return (self.loop,) + self.ensemble

    def value(self, C: np.ndarray, durations: np.ndarray) -> np.ndarray:
        return np.mean([fly_noiseless(C, durations, loop, self.rho_bar).labels[:, 0] for loop in self.loops], axis=0)

    def value_and_grad(self, C: np.ndarray, durations: np.ndarray):
        """The simulator's values and their gradients, by the compiled reverse-mode pass (batched)."""
        C = np.asarray(C, float)
        d = np.asarray(durations, float)
        d = d if len(d) == len(C) else np.repeat(d, len(C), axis=0)
        outs = [flight_gradients(loop, self.degree)(C, d, self.rho_bar) for loop in self.loops]
        return np.mean([o.value for o in outs], axis=0), np.mean([o.gradient for o in outs], axis=0)

    def casadi_function(self, durations, smoothing=None) -> ca.Function:
        refuse_smoothing("the exact closed loop's penalty (its kinks are the rotor limits, kept as they are)", smoothing)
        d = tuple(float(x) for x in np.asarray(durations, float).reshape(-1))
        parts = [_cost_function(loop, d, self.rho_bar, self.degree) for loop in self.loops]
        if len(parts) == 1:
            return parts[0]
        c = ca.MX.sym("c", parts[0].size1_in(0))
        return ca.Function("exact_mean_cost", [c], [sum(f(c) for f in parts) / len(parts)])


@functools.lru_cache(maxsize=64)
def _cost_function(loop: ClosedLoop, durations: tuple, rho_bar: float, degree: int) -> ca.Function:
    """cost(c) of one set's durations in CasADi's virtual machine, built once per durations."""
    f = _flight_function(loop, durations, (rho_bar,), degree)
    c = ca.MX.sym("c", f.size1_in(0))
    return ca.Function("exact_cost", [c], [f(c)[0]])


def solve_exact(problem: PlanningProblem, penalty, weight: float, options: ExactOptions = ExactOptions()):
    """min_z c'Hc + w g(c), c = c0 + N z, for every set of ``problem`` with the options' optimiser
    (module doc). ``bfgs`` needs an :class:`ExactPenalty` (it differentiates the closed loop itself)
    and a C compiler (without one it warns and uses ``ipopt``); ``ipopt`` takes any penalty with a
    CasADi function.

    Returns (C (B, n_c), info dict of arrays) like the other planners; judge the result with the
    simulator (:func:`~dragaware.planners.verdict.finalize` with an :class:`ExactPenalty`).
    """
    if options.optimizer in ("bfgs", "bfgs-thorough"):
        if not isinstance(penalty, ExactPenalty):
            raise TypeError("the exact planner's bfgs optimiser plans against the closed loop itself (an ExactPenalty); "
                            "use optimizer='ipopt' for another penalty")
        try:
            return solve_bfgs(problem, penalty.loops, penalty.rho_bar, weight, options.max_iter, options.ftol,
                              starts=options.starts, second_start_after=options.second_start_after,
                              switch_after=options.switch_after)
        except (RuntimeError, OSError) as exc:  # no working compiler: the evaluator path still plans
            warnings.warn(f"the compiled exact planner is unavailable ({exc}); using optimizer='ipopt'",
                          RuntimeWarning, stacklevel=2)
            options = ExactOptions("ipopt")
    return _solve_ipopt_vm(problem, penalty, weight, options)


def _solve_ipopt_vm(problem: PlanningProblem, penalty, weight: float, options: ExactOptions):
    """IPOPT on min_z (c'Hc + w g(c)) / J0 with g the penalty's CasADi function, one set at a time."""
    single_threaded_blas()
    B, n_free = problem.B, problem.N.shape[2]
    C = np.empty_like(problem.c0)
    info = new_info(B)
    for i in range(B):
        t0 = time.perf_counter()
        g = penalty.casadi_function(problem.durations[i])
        z = ca.MX.sym("z", n_free)
        c = ca.DM(problem.c0[i]) + ca.mtimes(ca.DM(problem.N[i]), z)
        J = ca.bilin(ca.DM(problem.H[i]), c, c) + weight * g(c)
        J0 = float(problem.c0[i] @ problem.H[i] @ problem.c0[i]) + weight * float(g(problem.c0[i]))
        opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": options.max_iter, "tol": 1e-6, "acceptable_tol": 1e-4,
                          "acceptable_iter": 3, "hessian_approximation": "limited-memory"},
                "print_time": False, "error_on_fail": False, "show_eval_warnings": False}
        solver = ca.nlpsol("exact_planner", "ipopt", {"x": z, "f": J / max(J0, 1e-12)}, opts)
        with deferred_interrupt():  # Ctrl-C: KeyboardInterrupt once the solve returns
            sol = solver(x0=np.zeros(n_free))
        stats = solver.stats()
        C[i] = problem.c0[i] + problem.N[i] @ np.asarray(sol["x"]).ravel()
        info["solve_time_s"][i] = time.perf_counter() - t0
        info["iterations"][i] = int(stats.get("iter_count", 0))
        status = str(stats.get("return_status", ""))
        info["message"][i] = status
        info["success"][i] = bool(stats["success"]) or status in USABLE_STOPS  # every iterate is feasible
    return C, info
