"""The exact planner's fast optimiser: BFGS with a weak Wolfe line search on the compiled flight gradient.

The objective of one keyframe set, on the null space c = c0 + N z of its constraints and scaled by
its min-snap value J0, is F(z) = (c'Hc + w cost(c)) / J0 with cost the noiseless flight's
cost(rho_bar) as the simulator labels it (crash rule included). Each trial point costs one
reverse-mode pass (:mod:`dragaware.sim.adjoint`: the simulator's value, bit for bit, and the exact
gradient). The rotor limits put kinks into F; BFGS with a weak Wolfe line search (bisection and
doubling, as Lewis and Overton use it on nonsmooth functions) steps across them where Gauss-Newton
stalls. The first Hessian approximation is the Gauss-Newton matrix at the start
(:mod:`dragaware.sim.sensitivity`, exact for the snap term), so the first steps are Gauss-Newton
steps. Every accepted point satisfies the Armijo condition, so F only decreases: the result is
never worse than the start. All sets iterate in lockstep, their flights batched in one call per
trial (parallel threads).

The landscape has several basins where min-snap flies badly, and the Gauss-Newton start does not
always find the deepest: by default every set is also solved from the identity scaled by the
Gauss-Newton matrix's mean eigenvalue, and the lower true objective is kept (how often each start
wins: benchmarks/README.md).
"""

from __future__ import annotations

import time

import numpy as np

from ..sim.adjoint import flight_gradients
from ..sim.sensitivity import flight_sensitivities
from .problem import PlanningProblem
from .verdict import new_info

C1, C2 = 1e-4, 0.9  # Armijo and weak-curvature constants
MAX_LINE_TRIALS = 20  # fewer end runs early on the flight cost's kinks (benchmarks/README.md)
STARTS = ("gauss-newton", "identity")
STOPS = {
    "converged": "relative decrease below ftol",
    "max_iter": "trial limit",
    "line_search": "line search found no decrease",
}


def solve_bfgs(problem: PlanningProblem, loop, rho_bar: float, weight: float, max_iter: int = 300, ftol: float = 1e-7,
               patience: int = 3, starts=STARTS, threads: int | None = None):
    """Minimise F (module doc) from z = 0 (min-snap) for every set of ``problem``, once per entry of
    ``starts`` (the first Hessian approximation: ``gauss-newton`` or ``identity``), keeping the lower
    objective; all runs share one lockstep batch. ``loop``: the closed loop, or a tuple of closed
    loops whose costs F averages (and their Gauss-Newton matrices the first): the exact planner for
    an uncertainty set (:class:`~dragaware.planners.exact.ExactPenalty`).

    ``max_iter`` bounds the trial points per set and start (each one flight and its gradient),
    ``ftol`` the relative decrease of F per accepted step that ends a run after ``patience`` such
    steps in a row. Returns (C (B, n_c), info) like the other planners; info's ``solve_time_s`` is
    the batch's wall time shared equally between its sets, ``iterations`` the trial points of all
    starts together.
    """
    # far outside the data the objective can overflow; such points are rejected (line search)
    # or handed to the safety rules, never printed as warnings
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _solve_bfgs(problem, loop, rho_bar, weight, max_iter, ftol, patience, starts, threads)


def _solve_bfgs(problem: PlanningProblem, loop, rho_bar: float, weight: float, max_iter: int = 300, ftol: float = 1e-7,
               patience: int = 3, starts=STARTS, threads: int | None = None):
    t0 = time.perf_counter()
    starts = tuple(starts)
    if not starts or any(s not in STARTS for s in starts):
        raise ValueError(f"starts must be a non-empty sequence of {', '.join(STARTS)}")
    B = problem.B
    rows = np.tile(np.arange(B), len(starts))
    gn_start = np.repeat([s == "gauss-newton" for s in starts], B)
    C, F, trials, message = _bfgs(problem.take(rows) if len(starts) > 1 else problem, loop, rho_bar, weight, max_iter,
                                  ftol, patience, gn_start, threads)
    best = np.argmin(F.reshape(len(starts), B), axis=0)
    pick = best * B + np.arange(B)
    info = new_info(B)
    info["success"][:] = True  # every accepted point is feasible and lowers the true objective
    info["iterations"][:] = trials.reshape(len(starts), B).sum(axis=0)
    info["solve_time_s"][:] = (time.perf_counter() - t0) / B
    info["message"][:] = [f"{starts[k]} start kept: {message[j]}" for k, j in zip(best, pick)]
    return C[pick], info


def _bfgs(problem: PlanningProblem, loop, rho_bar, weight, max_iter, ftol, patience, gn_start, threads):
    """One BFGS run per row of ``problem`` (``gn_start[row]``: from the Gauss-Newton matrix, else
    the identity). Returns (C, scaled objective F, trial points, stop message) per row."""
    loops = loop if isinstance(loop, tuple) else (loop,)
    grads = [flight_gradients(lp, problem.degree) for lp in loops]
    B, n_free = problem.B, problem.N.shape[2]
    N, H, c0, d = problem.N, problem.H, problem.c0, problem.durations
    eye = np.eye(n_free)

    def evaluate(z, sets):
        """Unscaled J and its z-gradient at z for the sets."""
        C = c0[sets] + np.einsum("bcf,bf->bc", N[sets], z)
        outs = [grad(C, d[sets], rho_bar, threads=threads) for grad in grads]
        value, gradient = (np.mean([getattr(o, f) for o in outs], axis=0) for f in ("value", "gradient"))
        HC = np.einsum("bcd,bd->bc", H[sets], C)
        J = np.einsum("bc,bc->b", C, HC) + weight * value
        g = np.einsum("bcf,bc->bf", N[sets], 2 * HC + weight * gradient)
        return J, g

    all_sets = np.arange(B)
    z = np.zeros((B, n_free))
    J0, g = evaluate(z, all_sets)
    scale = 1.0 / np.maximum(J0, 1e-12)
    F, g = J0 * scale, g * scale[:, None]
    gn = sum(flight_sensitivities(lp, problem.degree)(c0, d, N, rho_bar, gauss_newton=True, threads=threads).gauss_newton
             for lp in loops) / len(loops)
    M = (2 * np.einsum("bci,bcd,bdj->bij", N, H, N) + weight * gn) * scale[:, None, None]
    M = M + 1e-10 * np.einsum("bii->b", M)[:, None, None] * eye  # keep it positive definite
    # the identity start: the identity scaled by the Gauss-Newton matrix's mean eigenvalue
    Hk = np.where(gn_start[:, None, None], M, (np.einsum("bii->b", M) / n_free)[:, None, None] * eye)
    p = -np.linalg.solve(Hk, g[:, :, None])[:, :, 0]
    alpha, lo, hi = np.ones(B), np.zeros(B), np.full(B, np.inf)
    best_alpha, best_F, best_g = np.zeros(B), F.copy(), g.copy()  # best Armijo point of the current line search
    line_trials, trials, accepted, quiet = np.zeros(B, int), np.zeros(B, int), np.zeros(B, int), np.zeros(B, int)
    stop = np.full(B, "", dtype=object)
    active = np.ones(B, bool)
    while active.any():
        s = np.flatnonzero(active)
        z_try = z[s] + alpha[s, None] * p[s]
        J_try, g_try = evaluate(z_try, s)
        F_try, g_try = J_try * scale[s], g_try * scale[s, None]
        trials[s] += 1
        line_trials[s] += 1
        slope = np.einsum("bi,bi->b", g[s], p[s])
        armijo = np.isfinite(F_try) & (F_try <= F[s] + C1 * alpha[s] * slope)
        curvature = np.einsum("bi,bi->b", g_try, p[s]) >= C2 * slope
        better = armijo & (F_try < best_F[s])
        best_alpha[s[better]], best_F[s[better]], best_g[s[better]] = alpha[s[better]], F_try[better], g_try[better]
        wolfe = armijo & curvature
        give_up = ~wolfe & (line_trials[s] >= MAX_LINE_TRIALS)
        take = s[wolfe | (give_up & (best_alpha[s] > 0))]
        # bracket the step of the sets still searching
        search = ~wolfe & ~give_up
        hi[s[search & ~armijo]] = alpha[s[search & ~armijo]]
        lo[s[search & armijo]] = alpha[s[search & armijo]]
        grow = search & armijo & ~np.isfinite(hi[s])
        alpha[s[search]] = np.where(grow[search], 2 * alpha[s[search]], 0.5 * (lo[s[search]] + hi[s[search]]))
        if take.size:
            use_try = np.isin(take, s[wolfe])
            idx = np.searchsorted(s, take)
            a = np.where(use_try, alpha[take], best_alpha[take])
            F_new = np.where(use_try, F_try[idx], best_F[take])
            g_new = np.where(use_try[:, None], g_try[idx], best_g[take])
            step = a[:, None] * p[take]
            y = g_new - g[take]
            decrease = (F[take] - F_new) / np.maximum(F[take], 1e-300)
            z[take] += step
            F[take], g[take] = F_new, g_new
            accepted[take] += 1
            sy = np.einsum("bi,bi->b", step, y)
            ok = sy > 1e-12 * np.linalg.norm(step, axis=1) * np.linalg.norm(y, axis=1)
            for j, i in enumerate(take):  # BFGS update of the Hessian approximation
                if not ok[j]:
                    continue
                Hs = Hk[i] @ step[j]
                Hk[i] += np.outer(y[j], y[j]) / sy[j] - np.outer(Hs, Hs) / np.dot(step[j], Hs)
            p[take] = -np.linalg.solve(Hk[take], g[take][:, :, None])[:, :, 0]
            alpha[take], lo[take], hi[take] = 1.0, 0.0, np.inf
            best_alpha[take], best_F[take], best_g[take] = 0.0, F[take], g[take]
            line_trials[take] = 0
            quiet[take] = np.where(decrease < ftol, quiet[take] + 1, 0)
            stop[take[quiet[take] >= patience]] = "converged"
        failed = s[give_up & (best_alpha[s] == 0)]
        stop[failed] = "line_search"
        stop[s[(trials[s] >= max_iter) & (stop[s] == "")]] = "max_iter"
        active[s] = stop[s] == ""
    C = c0 + np.einsum("bcf,bf->bc", N, z)
    return C, F, trials, [f"{STOPS[s]} after {t} trials, {k} steps" for s, t, k in zip(stop, trials, accepted)]
