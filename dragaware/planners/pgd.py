"""The paper's planner: projected gradient descent on c'Hc + w g(c) onto {c : A c = b}.

As jaxopt's ProjectedGradient, from min-snap c0: steps ``c <- c - t P grad J(c)`` with P the exact
Euclidean projector onto the null space of A (precomputed per keyframe set from an SVD, float64),
and a final exact projection onto {A c = b} against rounding drift. Step-size rule: backtracking
(Armijo, factor 0.5, at most 15 halvings, sufficient decrease 1e-4 t |P grad|^2), each set's first
trial step twice its last accepted one, starting from 1 / (2 lambda_max(P H P)). Batched: all
keyframe sets step together, each with its own step size.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .problem import PlanningProblem, check_iterations
from .verdict import new_info


@dataclass(frozen=True)
class PGDOptions:
    """iterations: gradient steps (the paper's text: 30)."""

    iterations: int = 30

    def __post_init__(self):
        check_iterations(self.iterations, "PGD iterations", 0)


def solve_pgd(problem: PlanningProblem, penalty, weight: float = 1.0, options: PGDOptions = PGDOptions()):
    """Projected gradient descent (module doc). Returns (C (B, n_c), info dict of arrays); ``info["path"]``
    (iterations + 1, B, n_c) holds every iterate from min-snap on, each projected onto A c = b."""
    # far outside the data the objective can overflow; such points are rejected (line search)
    # or handed to the safety rules, never printed as warnings
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _solve_pgd(problem, penalty, weight, options)


def _solve_pgd(problem: PlanningProblem, penalty, weight: float = 1.0, options: PGDOptions = PGDOptions()):
    t0 = time.perf_counter()
    d = problem.durations
    C = problem.c0.copy()
    nc = problem.H.shape[1] // 4  # P and H are block-diagonal with 4 equal blocks
    Pa, Ha = problem.P[:, :nc, :nc], problem.H[:, :nc, :nc]
    lam = np.linalg.eigvalsh(Pa @ Ha @ Pa)[:, -1]
    step = 1.0 / (2.0 * np.maximum(lam, 1e-300))
    compiled = _compiled(penalty, problem)
    if compiled is not None:  # a learned model: the same loop in C (dragaware/learned/network_objective.c)
        path, J = compiled.pgd(C, problem.H, problem.P, step, weight, options.iterations)
        return _finish(problem, path, J, options, t0)
    taped = hasattr(penalty, "value_and_tape")  # a learned model: the accepted trial's forward pass is kept
    if taped:
        gv, tape = penalty.value_and_tape(C, d)
        gg = penalty.grad_from_tape(tape)
    else:
        gv, gg = penalty.value_and_grad(C, d)
    J = problem.snap(C) + weight * gv
    path = [C]
    for it in range(options.iterations):
        grad = 2.0 * np.einsum("bij,bj->bi", problem.H, C) + weight * gg
        direction = -np.einsum("bij,bj->bi", problem.P, grad)
        dd = np.einsum("bi,bi->b", direction, direction)
        t = 2.0 * step
        accepted = np.zeros(problem.B, dtype=bool)
        C_new, J_new = C.copy(), J.copy()
        for _ls in range(15):
            trial = C + t[:, None] * direction
            if taped:
                gt, trial_tape = penalty.value_and_tape(trial, d)
            else:
                gt = penalty.value(trial, d)
            Jt = problem.snap(trial) + weight * gt  # may overflow far out: rejected below
            ok = ~accepted & np.isfinite(Jt) & (Jt <= J - 1e-4 * t * dd)
            C_new[ok], J_new[ok], step[ok] = trial[ok], Jt[ok], t[ok]
            if taped:
                for kept, new in zip(tape, trial_tape):
                    kept[ok] = new[ok]
            accepted |= ok
            if accepted.all():
                break
            t = np.where(accepted, t, 0.5 * t)
        C, J = C_new, J_new
        path.append(C)
        if it + 1 == options.iterations:
            break  # the last iterate's gradient is not used
        if taped:
            # rows that accepted no trial keep their tape: the forward pass at their unchanged C
            gg = penalty.grad_from_tape(tape)
        else:
            gv, gg = penalty.value_and_grad(C, d)
    return _finish(problem, np.stack(path), J, options, t0)


def _compiled(penalty, problem: PlanningProblem):
    """The penalty's compiled objective on the whole decision vector (the network as trained), or
    None where it has none or nothing compiles here (then the NumPy loop, with a warning)."""
    make = getattr(penalty, "subspace_objective", None)
    if make is None:
        return None
    try:
        return make(problem.c0.shape[1], None)
    except (RuntimeError, OSError) as exc:
        import warnings

        warnings.warn(f"PGD runs in NumPy: {exc}", RuntimeWarning, stacklevel=4)
        return None


def _finish(problem: PlanningProblem, path: np.ndarray, J: np.ndarray, options: PGDOptions, t0: float):
    """The iterates projected onto A c = b, and the solver's report."""
    path = path - np.einsum("bij,kbj->kbi", problem.A_pinv, np.einsum("bij,kbj->kbi", problem.A, path) - problem.b)
    C = path[-1]
    info = new_info(problem.B)
    info["path"] = path
    # a penalty that is not finite at min-snap leaves every step rejected: C is then min-snap up to
    # the projection's rounding, which must not pass for a solve that lowered the objective
    finite_J = np.isfinite(J)
    info["success"] = np.isfinite(C).all(axis=1) & finite_J
    info["message"][~finite_J] = "the objective is not finite at min-snap"
    info["iterations"][:] = options.iterations
    info["solve_time_s"][:] = (time.perf_counter() - t0) / problem.B
    return C, info
