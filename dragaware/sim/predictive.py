"""Flying a predictive controller (NMPC) in the closed loop.

The same vehicle, integrator, motor noise, crash rule and 100 Hz schedule as every other flight
(:class:`~dragaware.sim.flyers.PythonFlyer`'s bookkeeping, inherited): only the command differs. At
each sample the controller's solver (:mod:`dragaware.sim.nmpc_solver`) takes the state and the
reference previewed over its horizon (the spline at t + i h, held after its end like the reference
itself) and returns the rotor commands, which the closed loop's held-command step
(:func:`~dragaware.sim.closed_loop.held_command_function`) flies, all flights of the batch in one
evaluation. The solve is timed: :meth:`PredictiveFlyer.take_compute` hands the per-step times (s,
one core: the solver is single-threaded) to the flight batch. Each flight's previews are computed
when the batch starts, K (N+1) 11 doubles per flight (about 1 MB for a 6 s flight at N = 20).
"""

from __future__ import annotations

import time

import numpy as np

from .backends import EvaluatorBatch
from .closed_loop import ClosedLoop, Schedule, held_command_function
from .flyers import PythonFlyer
from .nmpc_solver import nmpc_problem

_COMPILED = {"auto": "auto", "compiled": True, "casadi": False}


class PredictiveFlyer(PythonFlyer):
    """A batch of flights with a predictive controller (module doc)."""

    def __init__(self, loop: ClosedLoop, degree: int, backend: str = "auto"):
        self.loop, self.degree = loop, degree
        self.step = EvaluatorBatch(held_command_function(loop))
        self.speed_limit, self.rate_limit = loop.speed_limit, loop.rate_limit
        self.problem = nmpc_problem(loop.controller, loop.controller.believed_vehicle(loop.vehicle), _COMPILED[backend])
        self._seconds: list[float] = []
        self._runs: list = []

    def begin(self, coef, schedule: Schedule, x0) -> None:
        B, m, n_coef = coef.shape
        C = coef.reshape(B, m, 4, n_coef // 4)
        K = schedule.tau.shape[1]
        t = np.arange(K) * self.loop.dt
        self._refs, self._previews, self._runs = [], [], []
        for b in range(B):
            preview, (value, rate, accel) = self.problem.spline_preview(C[b], schedule.knots[b], t)
            self._previews.append(preview)  # (K, N+1, N_PREVIEW)
            now = (value[:, 0], rate[:, 0], accel[:, 0])  # the reference at each sample (offset 0)
            self._refs.append(np.concatenate([now[0][:, :3], now[1][:, :3], now[2][:, :3], now[0][:, 3:], now[1][:, 3:]], axis=1))
            self._runs.append(self.problem.start(x0[b], preview[0]))

    def advance(self, k, x, coef, tau, noise, live):
        B = x.shape[0]
        commands = np.full((B, 4), np.nan)
        refs = np.stack([r[k] for r in self._refs])
        for b in np.flatnonzero(live):
            if not np.isfinite(x[b]).all():
                continue  # the crash rule stops this flight at this sample
            t0 = time.perf_counter()
            commands[b] = self._runs[b].command(x[b], self._previews[b][k])
            self._runs[b].shift(self.loop.dt)
            self._seconds.append(time.perf_counter() - t0)
        return self.step(x, refs, commands, noise)

    def take_compute(self) -> dict:
        """Per-step solve times (s) and the solver's counts since the last call."""
        out = {"step_seconds": np.asarray(self._seconds), "qp_failures": sum(r.qp_failures for r in self._runs),
               "iterations": sum(r.iterations for r in self._runs)}
        self._seconds = []
        for r in self._runs:
            r.qp_failures = r.iterations = 0
        return out
