"""Which reference each flight of a dataset flies: min-snap (the paper's recipe) or where the
planners look.

The paper labels min-snap splines only. For given durations min-snap is a fixed linear function of
the keyframes, so such data never varies the 16 null-space directions of A c = b in which the
planners move, and the network's gradient there is extrapolation. A :class:`ReferenceRecipe` mixes
in two more kinds of reference, each flight's kind and numbers drawn from
``numpy.random.default_rng([seed, index, REFERENCE_STREAM])`` (so a flight's reference depends on
(seed, index) and, for the second kind, on the exact planner alone):

* ``perturbed``: c = c_ms + N z, z in a uniformly random direction, scaled so that the snap grows
  by a uniform fraction in ``snap_increase`` of min-snap's (c_ms minimises c'Hc on A c = b, so the
  added snap is exactly z'N'HN z);
* ``toward-exact``: c = c_ms + t (c* - c_ms) + a perturbation adding a uniform fraction in
  [0, ``jitter``] of min-snap's snap, t uniform in ``path``, c* the exact planner's plan for that
  keyframe set (BFGS from the Gauss-Newton start, ``exact_max_iter`` trial points, weight drawn
  from ``exact_weights``, rho_bar = 0, the dataset's closed loop), so the data covers the way from
  where the planners start to where they should go.

The remaining flights fly min-snap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("minsnap", "perturbed", "toward-exact")
REFERENCE_STREAM = 3


@dataclass(frozen=True)
class ReferenceRecipe:
    """Fractions of the flights flying a perturbed / toward-exact reference (module doc); the rest
    fly min-snap. Defaults: the paper's recipe, min-snap only."""

    perturbed: float = 0.0
    toward_exact: float = 0.0
    snap_increase: tuple[float, float] = (0.0, 2.0)
    path: tuple[float, float] = (0.0, 1.3)
    jitter: float = 0.1
    exact_weights: tuple[float, ...] = (1e3, 1e4)
    exact_max_iter: int = 60

    def __post_init__(self):
        for name in ("snap_increase", "path", "exact_weights"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if not (0 <= self.perturbed and 0 <= self.toward_exact and self.perturbed + self.toward_exact <= 1):
            raise ValueError("the fractions of perturbed and toward-exact flights must be non-negative and sum to at most 1")
        lo, hi = self.snap_increase
        a, b = self.path
        if not (0 <= lo <= hi and a <= b and self.jitter >= 0 and self.exact_weights and min(self.exact_weights) > 0
                and self.exact_max_iter >= 1):
            raise ValueError("snap_increase and path need lo <= hi (snap fractions >= 0), jitter >= 0, positive weights")

    @property
    def is_paper(self) -> bool:
        return self.perturbed == 0 and self.toward_exact == 0

    def to_dict(self) -> dict:
        return {"perturbed": self.perturbed, "toward_exact": self.toward_exact, "snap_increase": list(self.snap_increase),
                "path": list(self.path), "jitter": self.jitter, "exact_weights": list(self.exact_weights),
                "exact_max_iter": self.exact_max_iter, "exact_rho_bar": 0.0}


PAPER_REFERENCES = ReferenceRecipe()


def references(recipe: ReferenceRecipe, problem, seed: int, indices, loop, threads: int | None = None):
    """Decision vectors (B, n_c) and kinds (B,) of the flights ``indices`` whose keyframe sets make
    up ``problem`` (:class:`~dragaware.planners.problem.PlanningProblem`, min-snap in ``c0``);
    ``threads``: the exact planner's (default: the compiled drivers' default)."""
    from ..planners.bfgs import solve_bfgs

    n_free = problem.N.shape[2]
    draws = [_draws(seed, i, n_free, len(recipe.exact_weights)) for i in indices]
    u = np.array([dr["kind"] for dr in draws])
    kind = np.where(u < recipe.perturbed, 1, np.where(u < recipe.perturbed + recipe.toward_exact, 2, 0))
    C = problem.c0.copy()
    direction = np.stack([dr["direction"] for dr in draws])

    def perturbation(rows, fractions):
        """N z adding ``fractions`` of min-snap's snap, along each row's drawn direction."""
        z = direction[rows]
        NHN = np.einsum("bci,bcd,bdj->bij", problem.N[rows], problem.H[rows], problem.N[rows])
        q = np.maximum(np.einsum("bi,bij,bj->b", z, NHN, z), 1e-300)
        snap = np.einsum("bi,bij,bj->b", problem.c0[rows], problem.H[rows], problem.c0[rows])
        return np.einsum("bcf,bf->bc", problem.N[rows], z * np.sqrt(fractions * snap / q)[:, None])

    rows = np.flatnonzero(kind == 1)
    if rows.size:
        lo, hi = recipe.snap_increase
        C[rows] += perturbation(rows, np.array([lo + (hi - lo) * draws[r]["size"] for r in rows]))
    rows = np.flatnonzero(kind == 2)
    if rows.size:
        which = np.array([draws[r]["weight"] for r in rows])
        target = np.empty((len(rows), C.shape[1]))
        for k, w in enumerate(recipe.exact_weights):
            sel = np.flatnonzero(which == k)
            if sel.size:
                target[sel], _ = solve_bfgs(problem.take(rows[sel]), loop, 0.0, w, max_iter=recipe.exact_max_iter,
                                            starts=("gauss-newton",), threads=threads)
        a, b = recipe.path
        t = np.array([a + (b - a) * draws[r]["path"] for r in rows])
        C[rows] += t[:, None] * (target - problem.c0[rows])
        C[rows] += perturbation(rows, recipe.jitter * np.array([draws[r]["size"] for r in rows]))
    return C, kind


def _draws(seed: int, index: int, n_free: int, n_weights: int) -> dict:
    """Every random number of one flight's reference, drawn in a fixed order whatever its kind."""
    rng = np.random.default_rng([int(seed), int(index), REFERENCE_STREAM])
    return {"kind": rng.uniform(), "direction": rng.normal(size=n_free), "size": rng.uniform(),
            "path": rng.uniform(), "weight": int(rng.integers(n_weights))}


# ours, chosen by measurement (results README): a third min-snap, 40% perturbed, a quarter on the way
# to the exact planner's plans
PLANNER_AWARE_REFERENCES = ReferenceRecipe(perturbed=0.4, toward_exact=0.25)
