"""The drag-aware planning problem of B keyframe sets: min_c c'Hc + w g(c) s.t. A c = b.

:func:`planning_problem` assembles the data every planner shares from the spline module: the snap
cost H, the constraints A c = b, the min-snap solution c0 (where every planner starts), an
orthonormal null-space basis N of A in each segment's normalised time (c = c0 + N z spans the
feasible set, with z well scaled), the Euclidean projector P onto null(A) and A's pseudo-inverse
(for the exact projection back onto A c = b).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import spline
from .minsnap import minsnap_coefficients

_SOLVER_FIELDS = ("A", "N", "P", "A_pinv")  # what only the solvers use (PlanningProblem.take's light copies leave them out)
MAX_ITERATIONS = 100_000  # of any planner's solver (PGD keeps every iterate: 1e5 of 96 floats a set)


def check_iterations(value, what: str, lowest: int) -> None:
    """Refuse (ValueError) an iteration limit that is not a Python integer from ``lowest`` (0 or 1) to
    MAX_ITERATIONS."""
    if not (isinstance(value, int) and not isinstance(value, bool) and lowest <= value <= MAX_ITERATIONS):
        kind = "a positive integer" if lowest == 1 else "a non-negative integer"
        raise ValueError(f"{what} must be {kind}, at most {MAX_ITERATIONS}")


@dataclass
class PlanningProblem:
    """Data of B keyframe sets (leading axis B). Units: m, rad, s; c in ascending-power coefficients."""

    points: np.ndarray  # (B, m+1, 3)
    yaw: np.ndarray  # (B, m+1)
    durations: np.ndarray  # (B, m)
    degree: int
    H: np.ndarray  # (B, n_c, n_c) snap cost
    A: np.ndarray  # (B, n_eq, n_c)
    b: np.ndarray  # (B, n_eq)
    c0: np.ndarray  # (B, n_c) min-snap
    N: np.ndarray  # (B, n_c, n_free) null-space basis (orthonormal in normalised time)
    P: np.ndarray  # (B, n_c, n_c) Euclidean projector onto null(A)
    A_pinv: np.ndarray  # (B, n_c, n_eq) pseudo-inverse of A, for the exact projection onto A c = b

    @property
    def B(self) -> int:
        return self.c0.shape[0]

    @property
    def m(self) -> int:
        return self.durations.shape[1]

    def take(self, sets, light: bool = False) -> "PlanningProblem":
        """The problem of the keyframe sets ``sets`` (indices into the batch, repeats allowed).
        ``light``: without A, N, P and A_pinv (None), for judging plans by snap and flight alone:
        verification takes a row per candidate, and copying the (n_c, n_c) matrices it does not use
        would cost more than the judging."""
        sets = np.asarray(sets)
        batched = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name != "degree":
                batched[f.name] = None if value is None or (light and f.name in _SOLVER_FIELDS) else value[sets]
        return PlanningProblem(degree=self.degree, **batched)

    def snap(self, c: np.ndarray) -> np.ndarray:
        return np.einsum("bi,bij,bj->b", c, self.H, c)


def planning_problem(points, yaw, durations, degree: int = 7, bounds: tuple[float, float] | None = None) -> PlanningProblem:
    """Build the problem data for B keyframe sets (arrays with a leading batch axis).

    ``bounds`` = (v_max m/s, yaw_rate_max rad/s): start from RotorPy's bounded min-snap
    (:mod:`.bounded_minsnap`) instead of min-snap; c0 is then the baseline every planner starts
    from and is compared against, though no longer the minimiser of c'Hc on A c = b.
    """
    points, yaw, durations = (np.asarray(a, float) for a in (points, yaw, durations))
    C0 = starting_coefficients(points, yaw, durations, degree, bounds)
    c0 = spline.coefficients_to_vector(C0)
    A, b = spline.constraint_system(points, yaw, durations, degree)
    H = spline.snap_cost_matrix(durations, degree)
    # A is block-diagonal with one block per variable (shared durations): null spaces per block
    A_axis = spline.constraint_matrix_per_var(durations, degree)
    scale = spline.normalised_time_scale(durations, degree)
    n_eq = A_axis.shape[1]
    _, _, vt = np.linalg.svd(A_axis * scale[:, None, :])
    N_axis = scale[:, :, None] * np.swapaxes(vt[:, n_eq:], 1, 2)
    u, sv, vt = np.linalg.svd(A_axis)
    E_axis = np.swapaxes(vt[:, n_eq:], 1, 2)
    N = spline.block_diag_vars(N_axis)
    P = spline.block_diag_vars(E_axis @ np.swapaxes(E_axis, 1, 2))
    pinv_axis = np.swapaxes(vt[:, :n_eq], 1, 2) @ (np.swapaxes(u, 1, 2) / sv[:, :, None])
    A_pinv = spline.block_diag_vars(pinv_axis)
    return PlanningProblem(points, yaw, durations, degree, H, A, b, c0, N, P, A_pinv)


def starting_coefficients(points, yaw, durations, degree: int = 7, bounds: tuple[float, float] | None = None):
    """(B, m, 4, n+1): min-snap's coefficients, or with ``bounds`` (v_max, yaw_rate_max) the bounded min-snap's."""
    if bounds is None:
        return minsnap_coefficients(points, yaw, durations, degree)
    from .bounded_minsnap import bounded_minsnap_coefficients

    v_max, yaw_rate_max = bounds
    return bounded_minsnap_coefficients(points, yaw, durations, v_max, yaw_rate_max, degree)[0]
