"""Levenberg-Marquardt on the exact planner's objective, for the runs where BFGS wanders.

The flight's cost is a sum of squared residuals, so the Gauss-Newton matrix M (the snap term's
Hessian plus w 2 sum_k R_k' R_k, :mod:`dragaware.sim.sensitivity`) is a model of F's curvature
that costs one forward-sensitivity pass. From z, a step p solves (M + lambda diag(M)) p = -g; it is
flown (one noiseless flight: the simulator's value) and accepted where F falls by at least 1e-4 of
the decrease the quadratic model predicts. Accepted steps take a new Gauss-Newton matrix at the new
point and shrink lambda (Nielsen's rule); a rejected one multiplies lambda by a factor that
doubles with each rejection in a row. The damping
makes this a trust-region method: where the rotor limits put kinks, and the crash rule cliffs,
into F, rejected steps shrink until the model holds, where BFGS's line search spends hundreds of
flights (benchmarks/README.md). Every accepted point lowers F, so a run never ends above its start.

A run stops when the model predicts a relative decrease below ``ftol``, after ``patience`` accepted
steps in a row each lowering F by less than that fraction, when lambda grows past any use, or when
it has used its Gauss-Newton matrices or trial points. :class:`LMRuns` keeps every run of a batch in
lockstep: one batched flight of the trial points per :meth:`~LMRuns.step`, then one batched
sensitivity pass at the points accepted.
"""

from __future__ import annotations

import numpy as np

from ..sim.sensitivity import flight_sensitivities
from .problem import PlanningProblem
from .verdict import fly_noiseless

ACCEPT = 1e-4  # the fraction of the predicted decrease a step must achieve
MAX_MATRICES = 15  # Gauss-Newton matrices per run, its start's included (benchmarks/README.md)
FTOL = 1e-6  # relative decrease, predicted or achieved, that ends a run (module doc)
LAMBDA_START, LAMBDA_LIMIT = 1e-3, 1e10  # damping relative to the mean of diag(M)
STOPS = {
    "converged": "relative decrease below ftol",
    "predicted": "predicted decrease below ftol",
    "damping": "damping limit",
    "max_iter": "trial limit",
    "matrices": "Gauss-Newton matrix limit",
}


class LMRuns:
    """Levenberg-Marquardt runs in lockstep (module doc); row r of every array is run r.

    ``problem`` the sets, ``loops`` the closed loops whose costs F averages, ``weight`` w and
    ``rho_bar`` the label's effort weight; ``max_trials`` bounds each run's flights (trial points),
    ``max_matrices`` its Gauss-Newton matrices."""

    def __init__(self, problem: PlanningProblem, loops: tuple, rho_bar: float, weight: float, max_trials: int,
                 threads: int | None = None, max_matrices: int | None = None, ftol: float = FTOL, patience: int = 3):
        self.problem, self.loops, self.rho_bar, self.weight, self.threads = problem, loops, rho_bar, weight, threads
        self.max_matrices = MAX_MATRICES if max_matrices is None else max_matrices
        self.max_trials, self.ftol, self.patience = max_trials, ftol, patience
        self.sens = [flight_sensitivities(lp, problem.degree) for lp in loops]
        n = problem.N.shape[2]
        self.sets = np.zeros(0, int)
        self.z, self.g = np.zeros((0, n)), np.zeros((0, n))
        self.M = np.zeros((0, n, n))
        self.F, self.scale, self.lam, self.nu = (np.zeros(0) for _ in range(4))
        self.trials, self.matrices, self.accepted, self.quiet = (np.zeros(0, int) for _ in range(4))
        self.stop = np.zeros(0, dtype=object)
        self.active = np.zeros(0, bool)

    def _coefficients(self, z, sets):
        pr = self.problem
        return pr.c0[sets] + np.einsum("bcf,bf->bc", pr.N[sets], z)

    def _value(self, z, sets):
        """Unscaled J at z for the sets: the simulator's noiseless cost (crash rule included)."""
        pr = self.problem
        C = self._coefficients(z, sets)
        cost = np.mean([fly_noiseless(C, pr.durations[sets], lp, self.rho_bar).labels[:, 0] for lp in self.loops], axis=0)
        return np.einsum("bc,bcd,bd->b", C, pr.H[sets], C) + self.weight * cost

    def _model(self, z, sets, scale):
        """(g, M) at z for the sets, scaled: the gradient and the Gauss-Newton matrix of F."""
        pr = self.problem
        C, N = self._coefficients(z, sets), pr.N[sets]
        outs = [s(C, pr.durations[sets], N, self.rho_bar, gauss_newton=True, threads=self.threads) for s in self.sens]
        grad = np.mean([o.gradient for o in outs], axis=0)
        gn = np.mean([o.gauss_newton for o in outs], axis=0)
        HN = np.einsum("bcd,bdf->bcf", pr.H[sets], N)
        g = (2 * np.einsum("bcf,bc->bf", HN, C) + self.weight * grad) * scale[:, None]
        M = (2 * np.einsum("bcf,bcg->bfg", N, HN) + self.weight * gn) * scale[:, None, None]
        M = M + 1e-10 * np.einsum("bii->b", M)[:, None, None] * np.eye(M.shape[1])  # keep it positive definite
        return g, M

    def add(self, sets, z, F, scale, trials) -> np.ndarray:
        """Start a run on each of the sets at z (n, n_free) with its scaled F, the scale 1 / J0 and the
        trial points already spent (they count against ``max_trials``); returns the runs' rows."""
        sets, z = np.asarray(sets, int), np.asarray(z, float)
        scale = np.asarray(scale, float)
        g, M = self._model(z, sets, scale)
        k = sets.size
        rows = np.arange(self.sets.size, self.sets.size + k)

        def grow(name, value):
            setattr(self, name, np.concatenate([getattr(self, name), value]))

        grow("sets", sets)
        grow("z", z.copy())
        grow("g", g)
        grow("M", M)
        grow("F", np.asarray(F, float))
        grow("scale", scale)
        grow("lam", LAMBDA_START * np.einsum("bii->b", M) / M.shape[1])
        grow("nu", np.full(k, 2.0))
        grow("trials", np.asarray(trials, int))
        grow("matrices", np.ones(k, int))
        grow("accepted", np.zeros(k, int))
        grow("quiet", np.zeros(k, int))
        grow("stop", np.full(k, "", dtype=object))
        grow("active", np.ones(k, bool))
        self._check_limits(rows)
        return rows

    def step(self) -> None:
        """One trial point of every active run, flown in one batch; a new model where accepted."""
        s = np.flatnonzero(self.active)
        if not s.size:
            return
        M, g = self.M[s], self.g[s]
        damped = M + self.lam[s, None, None] * (np.eye(M.shape[1]) * np.einsum("bii->bi", M)[:, :, None])
        p = -np.linalg.solve(damped, g[:, :, None])[:, :, 0]
        predicted = -(np.einsum("bi,bi->b", g, p) + 0.5 * np.einsum("bi,bij,bj->b", p, M, p))
        small = ~(predicted >= self.ftol * self.F[s])  # NaN included
        self.stop[s[small]] = "predicted"
        self.active[s[small]] = False
        s, p, predicted = s[~small], p[~small], predicted[~small]
        if not s.size:
            return
        z_try = self.z[s] + p
        F_try = self._value(z_try, self.sets[s]) * self.scale[s]
        self.trials[s] += 1
        ratio = (self.F[s] - F_try) / predicted
        ok = np.isfinite(F_try) & (ratio >= ACCEPT)
        acc, rej = s[ok], s[~ok]
        self.lam[rej] *= self.nu[rej]
        self.nu[rej] *= 2.0
        if acc.size:
            decrease = (self.F[acc] - F_try[ok]) / np.maximum(self.F[acc], 1e-300)
            self.z[acc], self.F[acc] = z_try[ok], F_try[ok]
            self.g[acc], self.M[acc] = self._model(self.z[acc], self.sets[acc], self.scale[acc])
            self.matrices[acc] += 1
            self.accepted[acc] += 1
            self.lam[acc] *= np.maximum(1.0 / 3.0, 1.0 - (2.0 * ratio[ok] - 1.0) ** 3)
            self.nu[acc] = 2.0
            self.quiet[acc] = np.where(decrease < self.ftol, self.quiet[acc] + 1, 0)
            self.stop[acc[self.quiet[acc] >= self.patience]] = "converged"
        self.stop[rej[self.lam[rej] > LAMBDA_LIMIT * np.einsum("bii->b", self.M[rej]) / self.M.shape[1]]] = "damping"
        self._check_limits(s)

    def _check_limits(self, rows) -> None:
        open_ = rows[self.stop[rows] == ""]
        self.stop[open_[self.trials[open_] >= self.max_trials]] = "max_iter"
        open_ = rows[self.stop[rows] == ""]
        self.stop[open_[self.matrices[open_] >= self.max_matrices]] = "matrices"
        self.active[rows] = self.stop[rows] == ""

    def coefficients(self, rows) -> np.ndarray:
        """The decision vectors c = c0 + N z of the runs ``rows``."""
        return self._coefficients(self.z[rows], self.sets[rows])

    def message(self, row: int) -> str:
        return (f"{STOPS[self.stop[row]]} after {self.accepted[row]} Levenberg-Marquardt steps, "
                f"{self.matrices[row]} Gauss-Newton matrices")
