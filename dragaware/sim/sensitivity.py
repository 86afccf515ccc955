"""The noiseless flight and its derivatives, compiled: value, gradient and Gauss-Newton matrix.

For decision vectors c (the spline's coefficients, ``plan.vector()`` order) and directions D
(n_c x n_d), :class:`FlightSensitivities` flies each spline through the closed loop's schedule
(noiseless, the simulator's crash rule) and carries the state's derivative S_k = dx_k/dz along
c + D z by forward sensitivities:

    S_{k+1} = (d x_next/d x) S_k + (d x_next/d ref) (d ref/d z),   R_k = (d r/d x) S_k + (d r/d ref) (d ref/d z)

with r_k the residuals of sample k (:data:`~dragaware.sim.closed_loop.RESIDUAL_FIELDS`, effort
residuals scaled by sqrt(rho_bar)), so that the cost is sum_k |r_k|^2 and its gradient
2 sum_k R_k' r_k; 2 sum_k R_k' R_k is the Gauss-Newton matrix. The value equals the simulator's
noiseless label cost(rho_bar) to rounding (the same step, the same bookkeeping); the derivative is
that of the flight as the simulator flies it (rotor clipping one-sided, as CasADi differentiates
fmin/fmax; past a crash the last counted sample's terms are extrapolated, as its cost is).

The per-sample function (:func:`sensitivity_step`) is CasADi SX with ``ND`` = 16 directions, its
C generated once and compiled with ``sensitivity_driver.c`` (cached like the simulator's code,
:func:`~dragaware.sim.backends.compile_driver`); flights of different lengths share one build (the
driver walks each flight's own schedule); B flights run on parallel threads. Fewer directions are
padded with zeros; more (a spline through 5 or more keyframes has 24 or more free coefficients) are
taken in passes of ND: the gradient by passes of ND directions, the Gauss-Newton matrix by a pass
for each pair of blocks of ND/2 directions, which holds the pair's diagonal and cross blocks. A pass costs about one flight per direction (the reverse-mode gradient of
:mod:`dragaware.sim.adjoint` about four flights for all of c); the exact planner uses it once per
plan, for the Gauss-Newton matrix it starts BFGS from.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import dynamics, spline
from .adjoint import flight_inputs
from .backends import compile_driver, driver_threads
from .closed_loop import (N_RESIDUAL, N_SAMPLE, N_TRACKING_RESIDUAL, SAMPLE, ClosedLoop, core_expressions,
                           reference_from_segment)

ND = 16  # directions carried in one pass (the exact planner's null space of 4 keyframes has 16)
_P = ctypes.c_void_p


@dataclass
class FlightDerivatives:
    """Per flight (leading axis B): ``value`` cost(rho_bar), ``position_error`` (m^2, summed over
    samples), ``crashed``, ``gradient`` (B, n_d) d value/d z and ``gauss_newton`` (B, n_d, n_d) or None."""

    value: np.ndarray
    position_error: np.ndarray
    crashed: np.ndarray
    gradient: np.ndarray
    gauss_newton: np.ndarray | None


@functools.lru_cache(maxsize=8)
def sensitivity_step(loop: ClosedLoop, degree: int = 7) -> ca.Function:
    """``(x, S, coef, G, tau, sqrt_rho) -> (x_next, sample, r, S_next, R)`` for one noiseless sample
    (module doc); S (17 x ND), G (4(n+1) x ND) = d coef/d z, R (N_RESIDUAL x ND)."""
    x = ca.SX.sym("x", dynamics.N_STATE)
    S = ca.SX.sym("S", dynamics.N_STATE, ND)
    coef = ca.SX.sym("coef", 4 * (degree + 1))
    G = ca.SX.sym("G", 4 * (degree + 1), ND)
    tau, sqrt_rho = ca.SX.sym("tau"), ca.SX.sym("sqrt_rho")
    ref = ca.SX.sym("ref", 11)
    x_next, sample, residual = core_expressions(loop, x, ref, ca.DM.zeros(4), loop.dt)
    r = ca.vertcat(residual[:N_TRACKING_RESIDUAL], sqrt_rho * residual[N_TRACKING_RESIDUAL:])
    dref = ca.horzcat(*[reference_from_segment(G[:, j], tau, degree) for j in range(ND)])  # ref is linear in coef
    # forward mode with ND directions (fewer operations than the Jacobian times S)
    D = ca.jtimes(ca.vertcat(x_next, r), ca.vertcat(x, ref), ca.vertcat(S, dref))
    body = ca.Function("sens_body", [x, S, ref, G, tau, sqrt_rho],
                       [x_next, sample, r, D[:dynamics.N_STATE, :], D[dynamics.N_STATE:, :]])
    res = body(x, S, reference_from_segment(coef, tau, degree), G, tau, sqrt_rho)
    return ca.Function("flight_sensitivity_step", [x, S, coef, G, tau, sqrt_rho], list(res),
                       ["x", "S", "coef", "G", "tau", "sqrt_rho"], ["x_next", "sample", "r", "S_next", "R"])


@functools.lru_cache(maxsize=8)
def _start_jvp_function(loop: ClosedLoop, m: int, degree: int) -> ca.Function:
    c = ca.SX.sym("c", 4 * m * (degree + 1))
    D = ca.SX.sym("D", c.numel(), ND)
    return ca.Function("start_jvp", [c, D], [ca.jtimes(loop.start_state_of_vector(c, m, degree), c, D)])


def start_jvp(loop: ClosedLoop, degree: int, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """J D (B, 17, ND), J = d x0/d c the start state's Jacobian at the decision vectors C (B, n_c),
    directions D (B, n_c, ND): one evaluation (CasADi maps over horizontally stacked inputs)."""
    m, B = C.shape[1] // (4 * (degree + 1)), len(C)
    out = _start_jvp_function(loop, m, degree)(C.T, np.hstack(list(np.asarray(D, float))))
    return np.asarray(out).reshape(dynamics.N_STATE, B, ND).transpose(1, 0, 2)


@functools.lru_cache(maxsize=8)
def flight_sensitivities(loop: ClosedLoop, degree: int = 7, threads: int | None = None) -> "FlightSensitivities":
    """The compiled sensitivities of this closed loop and degree, built once per process."""
    return FlightSensitivities(loop, degree, threads)


class FlightSensitivities:
    """Compiled value, gradient and Gauss-Newton matrix of noiseless flights (module doc)."""

    def __init__(self, loop: ClosedLoop, degree: int = 7, threads: int | None = None):
        self.loop, self.degree = loop, degree
        self.threads = threads  # None: default_threads() at every call
        f = sensitivity_step(loop, degree)
        defines = {
            "SENS_FN": f.name(), "N_STATE": dynamics.N_STATE, "N_SAMPLE": N_SAMPLE, "N_RESIDUAL": N_RESIDUAL, "ND": ND,
            "IDX_TRACKING": SAMPLE["tracking"], "IDX_EFFORT": SAMPLE["effort"],
            "IDX_POSITION_ERROR": SAMPLE["position_error"],
        }
        self._lib, self._fn = compile_driver(
            [f], "sensitivity_driver.c", "dragaware_sensitivities",
            [ctypes.c_longlong, ctypes.c_int, ctypes.c_int, ctypes.c_int, _P, _P, _P, _P, _P, ctypes.c_longlong,
             _P, _P, ctypes.c_double, ctypes.c_double, ctypes.c_double, _P, _P, _P, _P, _P], defines)

    def __call__(self, C, durations, directions, rho_bar: float = 0.0, gauss_newton: bool = True,
                 threads: int | None = None) -> FlightDerivatives:
        """Derivatives of the flights of decision vectors C (B, n_c) on durations (B, m) s, along
        ``directions`` (B, n_c, n_d): one pass for n_d <= ND, several for more (module doc)."""
        f = flight_inputs(self.loop, C, durations, self.degree)
        D = np.asarray(directions, float)
        (B, n_c), n_d = f.C.shape, D.shape[2]
        if D.ndim != 3 or D.shape[:2] != (B, n_c):
            raise ValueError(f"{B} decision vectors of {n_c} need ({B}, {n_c}, n_d) directions, got {D.shape}")
        if n_d <= ND:
            return self._pass(f, D, rho_bar, gauss_newton, threads)
        grad = np.empty((B, n_d))
        if not gauss_newton:
            for start in range(0, n_d, ND):
                cols = np.arange(start, min(start + ND, n_d))
                out = self._pass(f, D[:, :, cols], rho_bar, False, threads)
                grad[:, cols] = out.gradient
            return FlightDerivatives(out.value, out.position_error, out.crashed, grad, None)
        gn = np.empty((B, n_d, n_d))
        blocks = [np.arange(a, min(a + ND // 2, n_d)) for a in range(0, n_d, ND // 2)]
        for i in range(len(blocks)):
            for j in range(i + 1, len(blocks)):
                cols = np.concatenate([blocks[i], blocks[j]])
                out = self._pass(f, D[:, :, cols], rho_bar, True, threads)
                grad[:, cols] = out.gradient
                gn[:, cols[:, None], cols[None, :]] = out.gauss_newton
        return FlightDerivatives(out.value, out.position_error, out.crashed, grad, gn)

    def _pass(self, f, D, rho_bar, gauss_newton, threads) -> FlightDerivatives:
        """One pass of the compiled driver over the flights ``f`` along D (B, n_c, n_d <= ND)."""
        (B, n_c), n_d = f.C.shape, D.shape[2]
        Dc = np.zeros((B, n_c, ND))
        Dc[:, :, :n_d] = D
        S0 = np.ascontiguousarray(np.swapaxes(start_jvp(self.loop, self.degree, f.C, Dc), 1, 2))  # column-major 17 x ND
        # d coef_seg / d z per segment, column-major (n_coef x ND): the coefficients of D's columns
        G = spline.vector_to_coefficients(np.swapaxes(Dc, 1, 2), f.m, self.degree)  # (B, ND, m, 4, n+1)
        G = np.ascontiguousarray(np.moveaxis(G, 1, 2).reshape(B, f.m, ND, -1))
        value, pos = np.empty(B), np.empty(B)
        crashed = np.zeros(B, np.uint8)
        grad = np.empty((B, ND))
        gn = np.empty((B, ND, ND)) if gauss_newton else None
        segment, tau, n_total = f.schedule
        status = self._fn(B, driver_threads(threads or self.threads, B), f.m, f.coef.shape[2], f.coef.ctypes.data,
                          G.ctypes.data, segment.ctypes.data, tau.ctypes.data, n_total.ctypes.data, tau.shape[1],
                          f.x0.ctypes.data, S0.ctypes.data, self.loop.speed_limit, self.loop.rate_limit, float(rho_bar),
                          value.ctypes.data, pos.ctypes.data, crashed.ctypes.data, grad.ctypes.data,
                          None if gn is None else gn.ctypes.data)
        if status:
            raise RuntimeError("the compiled flight sensitivities failed")
        return FlightDerivatives(value, pos, crashed.astype(bool), grad[:, :n_d], None if gn is None else gn[:, :n_d, :n_d])
