"""The noiseless flight's cost and its gradient with respect to the spline, compiled, by reverse mode.

:class:`FlightGradients` flies each spline through the closed loop's schedule (noiseless, the
simulator's crash rule, the simulator's generated step), keeps the states, then walks back through
the samples with the adjoint of one sample (:func:`adjoint_step`):

    lambda_k = d/dx_k [lambda_{k+1}' x_{k+1} + w_k |r_k|^2],   dcost/dcoef_seg += d/dcoef [same]

(w_k = 1 for a counted sample; the last counted sample of a crashed flight also carries the samples
the crash rule fills with its cost). The gradient with respect to the decision vector c (all its
4 m (n+1) entries) costs about four flights, whatever the number of directions; the forward
sensitivities of :mod:`dragaware.sim.sensitivity` cost about one flight per direction but also give
the Gauss-Newton matrix.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import dynamics, spline
from .backends import compile_driver, driver_threads
from .closed_loop import N_SAMPLE, N_TRACKING_RESIDUAL, SAMPLE, ClosedLoop, core_expressions, reference_from_segment

_P = ctypes.c_void_p


@dataclass
class FlightGradient:
    """Per flight (leading axis B): ``value`` cost(rho_bar), ``position_error`` (m^2, summed over
    samples), ``crashed`` and ``gradient`` (B, n_c) d value/d c."""

    value: np.ndarray
    position_error: np.ndarray
    crashed: np.ndarray
    gradient: np.ndarray


@functools.lru_cache(maxsize=8)
def adjoint_step(loop: ClosedLoop, degree: int = 7) -> ca.Function:
    """``(x, coef, tau, sqrt_rho, lambda, weight) -> (adj_x, adj_coef)``: the gradients with respect to
    x and the segment's coefficients of lambda' x_next + weight |r|^2 for one noiseless sample."""
    x = ca.SX.sym("x", dynamics.N_STATE)
    coef = ca.SX.sym("coef", 4 * (degree + 1))
    tau, sqrt_rho, weight = ca.SX.sym("tau"), ca.SX.sym("sqrt_rho"), ca.SX.sym("weight")
    lam = ca.SX.sym("lambda", dynamics.N_STATE)
    x_next, _, residual = core_expressions(loop, x, reference_from_segment(coef, tau, degree), ca.DM.zeros(4), loop.dt)
    r = ca.vertcat(residual[:N_TRACKING_RESIDUAL], sqrt_rho * residual[N_TRACKING_RESIDUAL:])
    scalar = ca.dot(lam, x_next) + weight * ca.sumsqr(r)
    return ca.Function("flight_adjoint_step", [x, coef, tau, sqrt_rho, lam, weight],
                       [ca.gradient(scalar, x), ca.gradient(scalar, coef)],
                       ["x", "coef", "tau", "sqrt_rho", "lambda", "weight"], ["adj_x", "adj_coef"])


@functools.lru_cache(maxsize=8)
def _start_vjp_function(loop: ClosedLoop, m: int, degree: int) -> ca.Function:
    c, lam = ca.SX.sym("c", 4 * m * (degree + 1)), ca.SX.sym("lambda", dynamics.N_STATE)
    return ca.Function("start_vjp", [c, lam], [ca.gradient(ca.dot(lam, loop.start_state_of_vector(c, m, degree)), c)])


def start_vjp(loop: ClosedLoop, degree: int, C: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """J' lambda (B, n_c), J = d x0/d c the start state's Jacobian at the decision vectors C (B, n_c),
    lambda (B, 17): one evaluation (CasADi maps a function over horizontally stacked inputs)."""
    m = C.shape[1] // (4 * (degree + 1))
    return np.asarray(_start_vjp_function(loop, m, degree)(C.T, np.asarray(lam, float).T)).T


@dataclass(frozen=True)
class FlightInputs:
    """What a compiled derivative pass takes for B splines (module doc): C (B, n_c), the segment count
    m, coef (B, m, 4(n+1)) per segment, the start states x0 (B, 17) and the schedule's driver arrays."""

    C: np.ndarray
    m: int
    coef: np.ndarray
    x0: np.ndarray
    schedule: tuple


def flight_inputs(loop: ClosedLoop, C, durations, degree: int) -> FlightInputs:
    """Check decision vectors C (B, n_c) against durations (B, m) s and prepare them for a driver."""
    C = np.ascontiguousarray(C, dtype=np.float64)
    d = np.asarray(durations, float)
    B, n_c = C.shape
    m = d.shape[1]
    if d.shape[0] != B:
        raise ValueError(f"{B} decision vectors but {d.shape[0]} rows of durations")
    if n_c != 4 * m * (degree + 1):
        raise ValueError(f"a degree-{degree} spline of {m} segments has {4 * m * (degree + 1)} coefficients, not {n_c}")
    coefficients = spline.vector_to_coefficients(C, m, degree)
    return FlightInputs(C, m, np.ascontiguousarray(coefficients.reshape(B, m, -1)),
                        np.ascontiguousarray(loop.start_state(coefficients)), loop.schedule(d).driver_arrays())


@functools.lru_cache(maxsize=8)
def flight_gradients(loop: ClosedLoop, degree: int = 7, threads: int | None = None) -> "FlightGradients":
    """The compiled reverse-mode gradients of this closed loop and degree, built once per process."""
    return FlightGradients(loop, degree, threads)


class FlightGradients:
    """Compiled cost and reverse-mode gradient of noiseless flights (module doc)."""

    def __init__(self, loop: ClosedLoop, degree: int = 7, threads: int | None = None):
        self.loop, self.degree = loop, degree
        self.threads = threads  # None: default_threads() at every call
        step, adj = loop.step_function(degree), adjoint_step(loop, degree)
        defines = {
            "STEP_FN": step.name(), "ADJ_FN": adj.name(), "N_STATE": dynamics.N_STATE, "N_SAMPLE": N_SAMPLE,
            "MAX_COEF": step.nnz_in(1),
            "IDX_TRACKING": SAMPLE["tracking"], "IDX_EFFORT": SAMPLE["effort"],
            "IDX_POSITION_ERROR": SAMPLE["position_error"],
        }
        self._lib, self._fn = compile_driver(
            [step, adj], "adjoint_driver.c", "dragaware_adjoint",
            [ctypes.c_longlong, ctypes.c_int, ctypes.c_int, ctypes.c_int, _P, _P, _P, _P, ctypes.c_longlong, _P,
             ctypes.c_double, ctypes.c_double, ctypes.c_double, _P, _P, _P, _P, _P], defines,
            lanes=("STEP_LANES", "ADJ_LANES"))

    def __call__(self, C, durations, rho_bar: float = 0.0, threads: int | None = None) -> FlightGradient:
        """Cost and gradient of the flights of decision vectors C (B, n_c) on durations (B, m) s."""
        f = flight_inputs(self.loop, C, durations, self.degree)
        B, m, n_coef = f.coef.shape
        segment, tau, n_total = f.schedule
        value, pos = np.empty(B), np.empty(B)
        crashed = np.zeros(B, np.uint8)
        grad_coef, grad_x0 = np.empty((B, m, n_coef)), np.empty((B, dynamics.N_STATE))
        status = self._fn(B, driver_threads(threads or self.threads, B), m, n_coef, f.coef.ctypes.data, segment.ctypes.data,
                          tau.ctypes.data, n_total.ctypes.data, tau.shape[1], f.x0.ctypes.data, self.loop.speed_limit,
                          self.loop.rate_limit, float(rho_bar), value.ctypes.data, pos.ctypes.data, crashed.ctypes.data,
                          grad_coef.ctypes.data, grad_x0.ctypes.data)
        if status:
            raise RuntimeError(f"the compiled flight gradient failed (code {status}: out of memory, or coefficients "
                               "beyond the step's)")
        # back from (segment, variable, power) to the decision vector's order; the start state's share
        gradient = spline.coefficients_to_vector(grad_coef.reshape(B, m, 4, self.degree + 1))
        gradient += start_vjp(self.loop, self.degree, f.C, grad_x0)
        return FlightGradient(value, pos, crashed.astype(bool), gradient)
