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
always find the deepest: a set is also solved from the identity scaled by the Gauss-Newton matrix's
mean eigenvalue, and the lower true objective is kept. The second start runs only on the sets whose
first run took more than ``second_start_after`` trial points: the sets where it finds a deeper basin
are those where the first run wanders (on an easy set the Gauss-Newton run ends in about ten trials),
and it is most of the time on the others (how often each start wins, and what the rule costs:
benchmarks/README.md). ``second_start_after=0`` runs every start on every set, in lockstep.

With ``switch_after`` > 0 a run still going after that many trial points hands over to
Levenberg-Marquardt from its point (:mod:`dragaware.planners.levenberg`), in the same lockstep: how
the exact planner runs by default (:class:`~dragaware.planners.exact.ExactOptions`).
"""

from __future__ import annotations

import time

import numpy as np

from ..sim.adjoint import flight_gradients
from ..sim.sensitivity import flight_sensitivities
from .levenberg import LMRuns
from .problem import PlanningProblem
from .verdict import new_info

C1, C2 = 1e-4, 0.9  # Armijo and weak-curvature constants
MAX_LINE_TRIALS = 20  # fewer end runs early on the flight cost's kinks (benchmarks/README.md)
STARTS = ("gauss-newton", "identity")
SECOND_START_AFTER = 40  # trial points of the first run past which the later starts run too (module doc)
STOPS = {
    "converged": "relative decrease below ftol",
    "max_iter": "trial limit",
    "line_search": "line search found no decrease",
}


def solve_bfgs(problem: PlanningProblem, loop, rho_bar: float, weight: float, max_iter: int = 300, ftol: float = 1e-7,
               patience: int = 3, starts=STARTS, threads: int | None = None, second_start_after: int = SECOND_START_AFTER,
               switch_after: int = 0):
    """Minimise F (module doc) from z = 0 (min-snap) for every set of ``problem``, once per entry of
    ``starts`` (the first Hessian approximation: ``gauss-newton`` or ``identity``), keeping the lower
    objective: the first start on every set, the others on the sets whose first run took more than
    ``second_start_after`` trial points (0: every start on every set); the runs of one stage share one
    lockstep batch. ``loop``: the closed loop, or a tuple of closed
    loops whose costs F averages (and their Gauss-Newton matrices the first): the exact planner for
    an uncertainty set (:class:`~dragaware.planners.exact.ExactPenalty`).

    ``max_iter`` bounds the trial points per set and start (each one flight and its gradient),
    ``ftol`` the relative decrease of F per accepted step that ends a run after ``patience`` such
    steps in a row. ``switch_after`` > 0: a run still going after that many trial points continues
    from its point by Levenberg-Marquardt (:mod:`dragaware.planners.levenberg`), in the same
    lockstep, its trial points counted against the same ``max_iter``; 0: BFGS to the end. Returns
    (C (B, n_c), info) like the other planners; info's ``solve_time_s`` is the batch's wall time
    shared equally between its sets, ``iterations`` the trial points of all starts together.
    """
    # far outside the data the objective can overflow; such points are rejected (line search)
    # or handed to the safety rules, never printed as warnings
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _solve_bfgs(problem, loop, rho_bar, weight, max_iter, ftol, patience, starts, threads, second_start_after,
                           switch_after)


def _solve_bfgs(problem: PlanningProblem, loop, rho_bar: float, weight: float, max_iter: int = 300, ftol: float = 1e-7,
                patience: int = 3, starts=STARTS, threads: int | None = None, second_start_after: int = SECOND_START_AFTER,
                switch_after: int = 0):
    t0 = time.perf_counter()
    starts = tuple(starts)
    if not starts or any(s not in STARTS for s in starts):
        raise ValueError(f"starts must be a non-empty sequence of {', '.join(STARTS)}")
    B, S = problem.B, len(starts)
    runs = _Runs(problem, loop, rho_bar, weight, max_iter, ftol, patience, threads)
    lm = LMRuns(problem, runs.loops, rho_bar, weight, max_iter, threads) if switch_after > 0 else None
    switched_to = {}  # BFGS run -> the Levenberg-Marquardt run that continues it
    staged = second_start_after > 0 and S > 1
    row_of = np.full((S, B), -1)  # the run of start k on set b, -1 where it did not run
    for k in range(1 if staged else S):
        row_of[k] = runs.add(np.arange(B), starts[k] == "gauss-newton")
    while runs.active.any() or (lm is not None and lm.active.any()):
        if runs.active.any():
            runs.step()
        if lm is not None:
            lm.step()
            switch = np.flatnonzero(runs.active & (runs.trials >= switch_after))
            if switch.size:  # these runs wander: Levenberg-Marquardt from their points, in the same lockstep
                runs.active[switch], runs.stop[switch] = False, "switched"
                switched_to.update(zip(switch, lm.add(runs.sets[switch], runs.z[switch], runs.F[switch],
                                                      runs.scale[switch], runs.trials[switch])))
        if staged:  # the later starts join, in the same lockstep, the sets whose first run passes the mark
            late = np.flatnonzero((row_of[1] < 0) & (runs.trials[row_of[0]] > second_start_after))
            if late.size:
                for k in range(1, S):
                    row_of[k, late] = runs.add(late, starts[k] == "gauss-newton")
    lm_of = np.full(runs.sets.size, -1)  # per BFGS run, its Levenberg-Marquardt run (-1: none)
    lm_of[list(switched_to)] = list(switched_to.values())
    switched = lm_of >= 0
    final_F, trials = runs.F.copy(), runs.trials.copy()
    if switched.any():
        final_F[switched], trials[switched] = lm.F[lm_of[switched]], lm.trials[lm_of[switched]]
    F = np.where(row_of >= 0, final_F[row_of], np.inf)
    best = np.argmin(F, axis=0)
    kept = row_of[best, np.arange(B)]
    info = new_info(B)
    info["success"][:] = True  # every accepted point is feasible and lowers the true objective
    info["iterations"][:] = np.where(row_of >= 0, trials[row_of], 0).sum(axis=0)
    info["solve_time_s"][:] = (time.perf_counter() - t0) / B
    info["message"][:] = [f"{starts[k]} start kept: " + (f"BFGS for {runs.trials[r]} trials, then {lm.message(lm_of[r])}, "
                                                         f"{lm.trials[lm_of[r]]} trials in all" if switched[r] else runs.message(r))
                          for k, r in zip(best, kept)]
    C = runs.coefficients(kept)
    if switched[kept].any():
        C[switched[kept]] = lm.coefficients(lm_of[kept[switched[kept]]])
    return C, info


class _Runs:
    """BFGS runs in lockstep: one trial point of every active run per :meth:`step`, their flights in
    one batched call; a run can join at any step (:meth:`add`). Row r of every array is run r."""

    def __init__(self, problem: PlanningProblem, loop, rho_bar, weight, max_iter, ftol, patience, threads):
        loops = loop if isinstance(loop, tuple) else (loop,)
        self.problem, self.loops, self.rho_bar, self.weight, self.threads = problem, loops, rho_bar, weight, threads
        self.max_iter, self.ftol, self.patience = max_iter, ftol, patience
        self.grads = [flight_gradients(lp, problem.degree) for lp in loops]
        self.n_free = problem.N.shape[2]
        self._start = {}  # set -> (scale, F, g, M) at z = 0, shared by the set's runs
        n = self.n_free
        self.sets = np.zeros(0, int)
        self.z, self.p, self.g, self.best_g = (np.zeros((0, n)) for _ in range(4))
        self.Hk = np.zeros((0, n, n))
        self.F, self.scale, self.alpha, self.lo, self.hi, self.best_alpha, self.best_F = (np.zeros(0) for _ in range(7))
        self.line_trials, self.trials, self.accepted, self.quiet = (np.zeros(0, int) for _ in range(4))
        self.stop = np.zeros(0, dtype=object)
        self.active = np.zeros(0, bool)

    def _evaluate(self, z, sets):
        """Unscaled J and its z-gradient at z for the sets."""
        pr = self.problem
        C = pr.c0[sets] + np.einsum("bcf,bf->bc", pr.N[sets], z)
        outs = [grad(C, pr.durations[sets], self.rho_bar, threads=self.threads) for grad in self.grads]
        value, gradient = (np.mean([getattr(o, f) for o in outs], axis=0) for f in ("value", "gradient"))
        HC = np.einsum("bcd,bd->bc", pr.H[sets], C)
        J = np.einsum("bc,bc->b", C, HC) + self.weight * value
        g = np.einsum("bcf,bc->bf", pr.N[sets], 2 * HC + self.weight * gradient)
        return J, g

    def _starts(self, sets):
        """(scale, F, g, M) at z = 0 of the sets: evaluated once per set, the Gauss-Newton matrix M scaled."""
        new = np.array([b for b in sets if b not in self._start], int)
        if new.size:
            pr = self.problem
            J0, g = self._evaluate(np.zeros((new.size, self.n_free)), new)
            scale = 1.0 / np.maximum(J0, 1e-12)
            gn = sum(flight_sensitivities(lp, pr.degree)(pr.c0[new], pr.durations[new], pr.N[new], self.rho_bar,
                                                         gauss_newton=True, threads=self.threads).gauss_newton
                     for lp in self.loops) / len(self.loops)
            N, H = pr.N[new], pr.H[new]
            M = (2 * np.einsum("bci,bcd,bdj->bij", N, H, N) + self.weight * gn) * scale[:, None, None]
            M = M + 1e-10 * np.einsum("bii->b", M)[:, None, None] * np.eye(self.n_free)  # keep it positive definite
            for j, b in enumerate(new):
                self._start[b] = (scale[j], J0[j] * scale[j], g[j] * scale[j], M[j])
        return [self._start[b] for b in sets]

    def add(self, sets, gauss_newton: bool) -> np.ndarray:
        """Start a run on each of the sets from z = 0 (min-snap), its first Hessian approximation the
        Gauss-Newton matrix or the identity scaled by its mean eigenvalue; returns the runs' rows."""
        sets = np.asarray(sets, int)
        scale, F, g, M = (np.array(x) for x in zip(*self._starts(sets)))
        Hk = M if gauss_newton else (np.einsum("bii->b", M) / self.n_free)[:, None, None] * np.eye(self.n_free)
        k, n = sets.size, self.n_free
        rows = np.arange(self.sets.size, self.sets.size + k)

        def grow(name, value):
            setattr(self, name, np.concatenate([getattr(self, name), value]))

        grow("sets", sets)
        grow("z", np.zeros((k, n)))
        grow("scale", scale)
        grow("F", F)
        grow("g", g)
        grow("Hk", Hk)
        grow("p", -np.linalg.solve(Hk, g[:, :, None])[:, :, 0])
        grow("alpha", np.ones(k))
        grow("lo", np.zeros(k))
        grow("hi", np.full(k, np.inf))
        grow("best_alpha", np.zeros(k))  # best Armijo point of the current line search
        grow("best_F", F.copy())
        grow("best_g", g.copy())
        for name in ("line_trials", "trials", "accepted", "quiet"):
            grow(name, np.zeros(k, int))
        grow("stop", np.full(k, "", dtype=object))
        grow("active", np.ones(k, bool))
        return rows

    def step(self) -> None:
        """One trial point of every active run: the line search's next step, or a BFGS step."""
        s = np.flatnonzero(self.active)
        z_try = self.z[s] + self.alpha[s, None] * self.p[s]
        J_try, g_try = self._evaluate(z_try, self.sets[s])
        F_try, g_try = J_try * self.scale[s], g_try * self.scale[s, None]
        self.trials[s] += 1
        self.line_trials[s] += 1
        slope = np.einsum("bi,bi->b", self.g[s], self.p[s])
        armijo = np.isfinite(F_try) & (F_try <= self.F[s] + C1 * self.alpha[s] * slope)
        curvature = np.einsum("bi,bi->b", g_try, self.p[s]) >= C2 * slope
        better = armijo & (F_try < self.best_F[s])
        self.best_alpha[s[better]], self.best_F[s[better]], self.best_g[s[better]] = self.alpha[s[better]], F_try[better], g_try[better]
        wolfe = armijo & curvature
        give_up = ~wolfe & (self.line_trials[s] >= MAX_LINE_TRIALS)
        take = s[wolfe | (give_up & (self.best_alpha[s] > 0))]
        # bracket the step of the runs still searching
        search = ~wolfe & ~give_up
        self.hi[s[search & ~armijo]] = self.alpha[s[search & ~armijo]]
        self.lo[s[search & armijo]] = self.alpha[s[search & armijo]]
        grow = search & armijo & ~np.isfinite(self.hi[s])
        self.alpha[s[search]] = np.where(grow[search], 2 * self.alpha[s[search]], 0.5 * (self.lo[s[search]] + self.hi[s[search]]))
        if take.size:
            self._accept(take, s, wolfe, F_try, g_try)
        failed = s[give_up & (self.best_alpha[s] == 0)]
        self.stop[failed] = "line_search"
        self.stop[s[(self.trials[s] >= self.max_iter) & (self.stop[s] == "")]] = "max_iter"
        self.active[s] = self.stop[s] == ""

    def _accept(self, take, s, wolfe, F_try, g_try) -> None:
        """Move the runs ``take`` to their accepted points, update their Hessian approximations (BFGS)
        and set their next directions."""
        use_try = np.isin(take, s[wolfe])
        idx = np.searchsorted(s, take)
        a = np.where(use_try, self.alpha[take], self.best_alpha[take])
        F_new = np.where(use_try, F_try[idx], self.best_F[take])
        g_new = np.where(use_try[:, None], g_try[idx], self.best_g[take])
        step = a[:, None] * self.p[take]
        y = g_new - self.g[take]
        decrease = (self.F[take] - F_new) / np.maximum(self.F[take], 1e-300)
        self.z[take] += step
        self.F[take], self.g[take] = F_new, g_new
        self.accepted[take] += 1
        sy = np.einsum("bi,bi->b", step, y)
        ok = sy > 1e-12 * np.linalg.norm(step, axis=1) * np.linalg.norm(y, axis=1)
        for j, i in enumerate(take):
            if not ok[j]:
                continue
            Hs = self.Hk[i] @ step[j]
            self.Hk[i] += np.outer(y[j], y[j]) / sy[j] - np.outer(Hs, Hs) / np.dot(step[j], Hs)
        self.p[take] = -np.linalg.solve(self.Hk[take], self.g[take][:, :, None])[:, :, 0]
        self.alpha[take], self.lo[take], self.hi[take] = 1.0, 0.0, np.inf
        self.best_alpha[take], self.best_F[take], self.best_g[take] = 0.0, self.F[take], self.g[take]
        self.line_trials[take] = 0
        self.quiet[take] = np.where(decrease < self.ftol, self.quiet[take] + 1, 0)
        self.stop[take[self.quiet[take] >= self.patience]] = "converged"

    def coefficients(self, rows) -> np.ndarray:
        """The decision vectors c = c0 + N z of the runs ``rows``."""
        pr, sets = self.problem, self.sets[rows]
        return pr.c0[sets] + np.einsum("bcf,bf->bc", pr.N[sets], self.z[rows])

    def message(self, row: int) -> str:
        return f"{STOPS[self.stop[row]]} after {self.trials[row]} trials, {self.accepted[row]} steps"
