"""The planner of the paper's code: accelerated projected gradient on c'Hc + w g(c) onto {c : A c = b}.

The paper's text runs projected gradient descent for 30 iterations (:mod:`.pgd`); its code runs
jaxopt's ``ProjectedGradient`` (accelerated, with a backtracking line search) for 100 iterations
and hands out the iterate whose fixed-point residual is lowest. This is that method, written from
its definition (FISTA, Beck and Teboulle 2009) and batched over keyframe sets:

    x_{k+1} = y_k - t_k P grad J(y_k)                         (P: the projector onto null(A))
    s_{k+1} = (1 + sqrt(1 + 4 s_k^2)) / 2,   y_{k+1} = x_{k+1} + (s_k - 1) / s_{k+1} (x_{k+1} - x_k)

from x_0 = y_0 = c0 (the start, feasible, so every y_k is), s_0 = 1. Step t_k: backtracking from
twice the last accepted step (the first trial 1 / lambda_max(P H P)), halved up to 15 times until
J(x_{k+1}) <= J(y_k) + grad J(y_k)'(x_{k+1} - y_k) + |x_{k+1} - y_k|^2 / (2 t_k). Residual of
iterate k+1: |x_{k+1} - y_k| / t_k, the norm of the projected gradient at y_k. ``pick``:
``lowest-residual`` (the paper's code: the iterate, of 1..iterations, with the lowest residual)
or ``last``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .problem import PlanningProblem, check_iterations
from .verdict import new_info

PICKS = ("lowest-residual", "last")
MAX_HALVINGS = 15


@dataclass(frozen=True)
class AcceleratedPGDOptions:
    """iterations: accelerated steps (the paper's code: 100); pick: which iterate is handed out."""

    iterations: int = 100
    pick: str = "lowest-residual"

    def __post_init__(self):
        check_iterations(self.iterations, "accelerated PGD's iterations", 1)
        if self.pick not in PICKS:
            raise ValueError(f"unknown pick {self.pick!r}; use one of {', '.join(PICKS)}")


def solve_accelerated_pgd(problem: PlanningProblem, penalty, weight: float = 1.0,
                          options: AcceleratedPGDOptions = AcceleratedPGDOptions()):
    """Accelerated projected gradient (module doc). Returns (C (B, n_c), info); ``info["path"]``
    (iterations + 1, B, n_c) holds c0 and every x_k, ``info["residual"]`` (iterations, B) their
    residuals (nan where the objective was not finite) and ``info["picked"]`` (B,) the iterate handed out;
    a set with no finite iterate gets c0 back, ``success`` false."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _solve(problem, penalty, weight, options)


def _objective(problem, penalty, weight, C):
    """J (B,), inf where C is not finite (the penalty sees the finite rows only)."""
    ok = np.isfinite(C).all(axis=1)
    g = np.full(len(C), np.inf)
    if ok.any():
        g[ok] = penalty.value(C[ok], problem.durations[ok])
    return np.where(ok, problem.snap(np.where(ok[:, None], C, 0.0)) + weight * g, np.inf)


def _gradient(problem, penalty, weight, C):
    """(J (B,), P grad J (B, n_c)); inf and nan where C is not finite."""
    ok = np.isfinite(C).all(axis=1)
    gv, gg = np.full(len(C), np.inf), np.full(C.shape, np.nan)
    if ok.any():
        gv[ok], gg[ok] = penalty.value_and_grad(C[ok], problem.durations[ok])
    J = np.where(ok, problem.snap(np.where(ok[:, None], C, 0.0)) + weight * gv, np.inf)
    grad = 2.0 * np.einsum("bij,bj->bi", problem.H, C) + weight * gg
    return J, np.einsum("bij,bj->bi", problem.P, grad)


def _solve(problem: PlanningProblem, penalty, weight: float, options: AcceleratedPGDOptions):
    t0 = time.perf_counter()
    B = problem.B
    nc = problem.H.shape[1] // 4  # P and H are block-diagonal with 4 equal blocks
    Pa, Ha = problem.P[:, :nc, :nc], problem.H[:, :nc, :nc]
    step = 0.5 / np.maximum(np.linalg.eigvalsh(Pa @ Ha @ Pa)[:, -1], 1e-300)  # so the first trial is 1 / lambda_max
    x = y = problem.c0.copy()
    s = np.ones(B)
    path, residuals = [x], []
    for _ in range(options.iterations):
        Jy, gy = _gradient(problem, penalty, weight, y)
        t = 2.0 * step
        accepted = np.zeros(B, dtype=bool)
        x_new = y.copy()
        for _ls in range(MAX_HALVINGS + 1):
            trial = y - t[:, None] * gy
            d = trial - y
            bound = Jy + np.einsum("bi,bi->b", gy, d) + np.einsum("bi,bi->b", d, d) / (2.0 * t)
            Jt = _objective(problem, penalty, weight, trial)
            ok = ~accepted & np.isfinite(Jt) & (Jt <= bound)
            x_new[ok], step[ok] = trial[ok], t[ok]
            accepted |= ok
            if accepted.all():
                break
            t = np.where(accepted, t, 0.5 * t)
        # a set whose search failed takes its smallest trial, as a line search that runs out does
        x_new[~accepted] = trial[~accepted]
        step[~accepted] = t[~accepted]
        residual = np.sqrt(np.einsum("bi,bi->b", x_new - y, x_new - y)) / step
        residual[~np.isfinite(Jy) | ~np.isfinite(x_new).all(axis=1)] = np.nan
        s_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * s**2))
        y = x_new + ((s - 1.0) / s_new)[:, None] * (x_new - x)
        x, s = x_new, s_new
        path.append(x)
        residuals.append(residual)
    path = np.stack(path)
    path = path - np.einsum("bij,kbj->kbi", problem.A_pinv, np.einsum("bij,kbj->kbi", problem.A, path) - problem.b)
    residuals = np.stack(residuals)
    if options.pick == "last":
        picked = np.full(B, options.iterations)
    else:
        ranked = np.where(np.isnan(residuals), np.inf, residuals)
        picked = 1 + np.argmin(ranked, axis=0)
    C = path[picked, np.arange(B)]
    success = np.isfinite(C).all(axis=1) & np.isfinite(residuals).any(axis=0)
    C[~success] = problem.c0[~success]  # no finite iterate: the start, as the paper's code returns it
    info = new_info(B)
    info["path"] = path
    info["residual"] = residuals
    info["picked"] = picked
    info["success"] = success
    info["iterations"][:] = options.iterations
    info["solve_time_s"][:] = (time.perf_counter() - t0) / B
    return C, info
