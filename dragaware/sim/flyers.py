"""The two implementations that walk flights through their schedules with the closed-loop step.

* :class:`CompiledFlyer`: the generated C of the closed loop's step
  (:meth:`~dragaware.sim.closed_loop.ClosedLoop.step_function`) in its lane form
  (:mod:`dragaware.sim.lanes`: four flights per vector instruction) plus ``rollout_driver.c``,
  compiled and cached (:func:`~dragaware.sim.backends.compile_driver`); groups of four flights
  run in parallel threads, each through all its samples.
* :class:`PythonFlyer`: the same bookkeeping in NumPy, one batched evaluation of the step per time
  step through CasADi's evaluator. It needs no compiler and is the reference the C driver is
  tested against.
* :class:`~dragaware.sim.predictive.PredictiveFlyer`: the PythonFlyer's bookkeeping with the
  command of a predictive controller (NMPC) solved per flight and step.

Both take the flights' schedule (:class:`~dragaware.sim.closed_loop.Schedule`) from the closed
loop and fill the same output arrays (see :func:`dragaware.sim.rollout.rollout`).
"""

from __future__ import annotations

import ctypes
import functools
import warnings

import numpy as np

from ..control.nmpc import is_predictive
from ..dynamics import N_STATE
from .backends import BACKENDS, EvaluatorBatch, compile_driver, driver_threads
from .closed_loop import N_SAMPLE, SAMPLE, UNFLOWN_SAMPLE_COST, ClosedLoop, Schedule

_P = ctypes.c_void_p
MAX_RHO = 16  # rho_bar values labelled in one flight


@functools.lru_cache(maxsize=512)  # an uncertainty set's corners and the conditions of an experiment: dozens of loops
def flyer(loop: ClosedLoop, degree: int, backend: str = "auto", threads: int | None = None):
    """The flyer for this closed loop and spline degree, built (and compiled) once per process."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    if is_predictive(loop.controller):
        from .predictive import PredictiveFlyer

        return PredictiveFlyer(loop, degree, backend)
    f = loop.step_function(degree)
    if backend == "casadi":
        return PythonFlyer(f, loop)
    try:
        return CompiledFlyer(f, loop, threads)
    except (RuntimeError, OSError) as exc:
        if backend == "compiled":
            raise
        warnings.warn(f"falling back to CasADi's evaluator: {exc}", RuntimeWarning, stacklevel=2)
        return PythonFlyer(f, loop)


class CompiledFlyer:
    """Generated step function + C rollout driver; see module doc."""

    n_sample = N_SAMPLE

    def __init__(self, f, loop: ClosedLoop, threads: int | None = None):
        self.threads = threads  # None: default_threads() at every call
        self.limits = (loop.speed_limit, loop.rate_limit)
        defines = {
            "STEP_FN": f.name(), "N_STATE": N_STATE, "N_SAMPLE": N_SAMPLE, "MAX_RHO": MAX_RHO,
            "IDX_TRACKING": SAMPLE["tracking"], "IDX_EFFORT": SAMPLE["effort"],
            "IDX_POSITION_ERROR": SAMPLE["position_error"], "IDX_SATURATED": SAMPLE["saturated"],
            "MAX_COEF": f.nnz_in(1),
        }
        self._lib, self._fn = compile_driver(  # RuntimeError where it cannot: flyer() falls back to the evaluator
            [f], "rollout_driver.c", "dragaware_rollout",
            [ctypes.c_longlong, ctypes.c_int, ctypes.c_int, ctypes.c_int, _P, _P, _P, _P, _P, _P, ctypes.c_longlong,
             ctypes.c_double, ctypes.c_double, ctypes.c_int, _P, _P, _P, _P, _P, _P, _P, _P], defines, lanes=("STEP_LANES",))

    def __call__(self, coef, schedule: Schedule, x0, noise, rho, out):
        B, m, n_coef = coef.shape
        ptr = lambda a: None if a is None else a.ctypes.data  # noqa: E731
        segment, tau, n_samples = schedule.driver_arrays()
        coef, x0 = np.ascontiguousarray(coef), np.ascontiguousarray(x0)
        noise = None if noise is None else np.ascontiguousarray(noise)
        rho = np.ascontiguousarray(rho, dtype=np.float64)
        status = self._fn(B, driver_threads(self.threads, B), m, n_coef, ptr(coef), ptr(segment), ptr(tau), ptr(n_samples),
                          ptr(x0), ptr(noise), schedule.tau.shape[1], *self.limits, len(rho), ptr(rho),
                          ptr(out["labels"]), ptr(out["position_error"]), ptr(out["saturated"]), ptr(out["n_flown"]),
                          ptr(out["crashed"]), ptr(out["states"]), ptr(out["samples"]))
        if status:
            raise RuntimeError(f"the compiled rollout refused its arguments (code {status}: more than {MAX_RHO} "
                               "rho_bar values, or coefficients beyond the step's)")


class PythonFlyer:
    """The rollout bookkeeping in NumPy over CasADi's evaluator; mirrors ``rollout_driver.c``."""

    n_sample = N_SAMPLE

    def __init__(self, f, loop: ClosedLoop):
        self.step = EvaluatorBatch(f)
        self.speed_limit, self.rate_limit = loop.speed_limit, loop.rate_limit

    def begin(self, coef, schedule: Schedule, x0) -> None:
        """Called before the first sample of a batch (the predictive flyer sets its runs up here)."""

    def advance(self, k, x, coef, tau, noise, live):
        """(x_next, sample) of every flight at sample k (``live``: those still flying)."""
        return self.step(x, coef, tau, noise)

    def __call__(self, coef, schedule: Schedule, x0, noise, rho, out):
        self.begin(coef, schedule, x0)
        B = coef.shape[0]
        rows = np.arange(B)
        n_total = schedule.n_samples
        x = x0.copy()
        labels, pos_err, sat, n_flown = out["labels"], out["position_error"], out["saturated"], out["n_flown"]
        labels[:] = 0.0
        pos_err[:] = 0.0
        sat[:] = 0.0
        n_flown[:] = 0
        crashed = np.zeros(B, dtype=bool)
        last_cost = np.full((B, len(rho)), UNFLOWN_SAMPLE_COST)  # charged where nothing was counted
        last_pos = np.full(B, UNFLOWN_SAMPLE_COST)
        zero = np.zeros((B, 4))
        for k in range(schedule.tau.shape[1]):
            live = ~crashed & (k < n_total)
            if not live.any():
                break
            seg = schedule.segment[:, k]
            x_next, smp = self.advance(k, x, coef[rows, seg], schedule.tau[:, k], zero if noise is None else noise[:, k], live)

            counted = live & np.isfinite(x).all(axis=1) & np.isfinite(smp).all(axis=1)
            unsafe = (~counted | (np.abs(x[:, 3:6]) > self.speed_limit).any(axis=1)
                      | (np.abs(x[:, 10:13]) > self.rate_limit).any(axis=1))
            cost_k = smp[:, SAMPLE["tracking"], None] + rho * smp[:, SAMPLE["effort"], None]
            labels[counted] += cost_k[counted]
            last_cost[counted] = cost_k[counted]
            last_pos[counted] = smp[counted, SAMPLE["position_error"]]
            pos_err[counted] += last_pos[counted]
            sat[counted] += smp[counted, SAMPLE["saturated"]]
            if out["states"] is not None:
                out["states"][counted, k] = x[counted]
                out["samples"][counted, k] = smp[counted]
            n_flown[counted] += 1

            stop = live & unsafe
            if stop.any():
                remaining = (n_total - n_flown)[stop]
                labels[stop] += last_cost[stop] * remaining[:, None].astype(float)
                pos_err[stop] += last_pos[stop] * remaining
                crashed |= stop
            advance = live & ~stop
            x[advance] = x_next[advance]
        sat /= np.maximum(n_flown, 1)
        out["crashed"][:] = crashed
