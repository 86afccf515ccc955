"""Piecewise polynomials: basis, derivatives, the snap cost H, the constraints A c = b, time allocation.

A spline of m segments and degree n for the four flat outputs (x, y, z, yaw) is stored as
coefficients ``C[segment, variable, power]`` (shape (m, 4, n+1)), ascending powers of the local time
tau in [0, duration_i]: ``x(t_i + tau) = sum_k C[i, 0, k] tau^k``. The planner's decision vector c
orders them (variable > segment > power): ``c = C.transpose(1, 0, 2).ravel()``.

Equalities A c = b, per variable (and block-diagonal over the four):

- value at both ends of every segment equals the keyframes (2m rows);
- derivatives 1..4 continuous at each interior keyframe (4(m-1) rows);
- derivatives 1..3 (velocity, acceleration, jerk) zero at both ends (6 rows).

For m = 3, n = 7: 20 rows and 24 coefficients per variable, 80 x 96 in all, 16 degrees of freedom.
H is the integral of the squared 4th derivative (snap), block-diagonal over variables and segments,
so that c'Hc is the min-snap cost (m^2/s^7 for position, rad^2/s^7 for yaw).
"""

from __future__ import annotations

import math

import numpy as np

N_VARS = 4  # x, y, z, yaw
CONTINUITY_ORDERS = (1, 2, 3, 4)
END_ZERO_ORDERS = (1, 2, 3)
SNAP = 4


def derivative_factors(order: int, degree: int) -> np.ndarray:
    """``k! / (k - order)!`` for k = 0..degree (0 where k < order): d^r/dt^r tau^k = f_k tau^(k-r)."""
    return np.array([math.perm(k, order) if k >= order else 0 for k in range(degree + 1)], dtype=float)


def basis(tau, order: int, degree: int) -> list:
    """Row [d^r/dtau^r tau^k for k = 0..degree] at tau; tau may be a float, an array or a CasADi symbol."""
    f = derivative_factors(order, degree)
    return [f[k] * tau ** (k - order) if k > order else (f[k] if k == order else 0.0 * tau) for k in range(degree + 1)]


def basis_matrix(tau: np.ndarray, order: int, degree: int) -> np.ndarray:
    """Basis rows for an array of tau, shape tau.shape + (degree + 1,)."""
    tau = np.asarray(tau, dtype=float)
    f = derivative_factors(order, degree)
    k = np.arange(degree + 1)
    powers = np.maximum(k - order, 0)
    return np.where(k >= order, f * tau[..., None] ** powers, 0.0)


def snap_cost_block(duration, degree: int = 7) -> np.ndarray:
    """(degree+1)^2 matrix of one segment and one variable: integral_0^T (d^4 p/dt^4)^2 = c' H c.

    ``duration`` may be an array; the result then has shape duration.shape + (n+1, n+1).
    """
    T = np.asarray(duration, dtype=float)[..., None, None]
    f = derivative_factors(SNAP, degree)
    j = np.arange(degree + 1)
    e = j[:, None] + j[None, :] - 2 * SNAP + 1  # exponent after integration
    ok = (j[:, None] >= SNAP) & (j[None, :] >= SNAP)
    return np.where(ok, np.outer(f, f) * T ** np.where(ok, e, 1) / np.where(ok, e, 1), 0.0)


def snap_cost_matrix_per_var(durations, degree: int = 7) -> np.ndarray:
    """H of one variable (m (n+1) square), block-diagonal over segments; the four variables share it."""
    durations = np.asarray(durations, dtype=float)
    m, nc = durations.shape[-1], degree + 1
    blocks = snap_cost_block(durations, degree)  # (..., m, nc, nc)
    per_var = np.zeros(durations.shape[:-1] + (m * nc, m * nc))
    for i in range(m):
        per_var[..., i * nc:(i + 1) * nc, i * nc:(i + 1) * nc] = blocks[..., i, :, :]
    return per_var


def snap_cost_matrix(durations, degree: int = 7) -> np.ndarray:
    """H for the full decision vector (4 m (n+1) square), block-diagonal over variables and segments."""
    return block_diag_vars(snap_cost_matrix_per_var(durations, degree))


def normalised_time_scale(durations, degree: int = 7) -> np.ndarray:
    """Column scaling T_i^-k (..., m (n+1)) of one variable: c_k = T_i^-k c^_k, with c^ the
    coefficients in segment i's normalised time tau / T_i (well scaled for any duration)."""
    d = np.asarray(durations, dtype=float)
    return (d[..., :, None] ** -np.arange(degree + 1.0)).reshape(d.shape[:-1] + (-1,))


def block_diag_vars(per_var: np.ndarray) -> np.ndarray:
    """Block-diagonal matrix with one copy of per_var (..., r, c) per variable (x, y, z, yaw)."""
    r, c = per_var.shape[-2:]
    out = np.zeros(per_var.shape[:-2] + (N_VARS * r, N_VARS * c))
    for v in range(N_VARS):
        out[..., v * r:(v + 1) * r, v * c:(v + 1) * c] = per_var
    return out


def n_constraints_per_var(m: int) -> int:
    return 2 * m + len(CONTINUITY_ORDERS) * (m - 1) + 2 * len(END_ZERO_ORDERS)


def constraint_matrix_per_var(durations, degree: int = 7) -> np.ndarray:
    """A for one variable, shape (..., 6m+2, m(n+1)) for the paper's constraint set; see module doc."""
    durations = np.asarray(durations, dtype=float)
    batch, m, nc = durations.shape[:-1], durations.shape[-1], degree + 1
    if degree < 2 * max(CONTINUITY_ORDERS) - 1:
        raise ValueError(f"degree {degree} is too low for snap continuity; use 7 or more")
    A = np.zeros(batch + (n_constraints_per_var(m), m * nc))
    row = 0
    at0 = {r: basis_matrix(np.zeros(batch), r, degree) for r in range(SNAP + 1)}
    for i in range(m):
        A[..., row, i * nc:(i + 1) * nc] = at0[0]
        A[..., row + 1, i * nc:(i + 1) * nc] = basis_matrix(durations[..., i], 0, degree)
        row += 2
    for i in range(m - 1):
        for r in CONTINUITY_ORDERS:
            A[..., row, i * nc:(i + 1) * nc] = basis_matrix(durations[..., i], r, degree)
            A[..., row, (i + 1) * nc:(i + 2) * nc] = -at0[r]
            row += 1
    for r in END_ZERO_ORDERS:
        A[..., row, 0:nc] = at0[r]
        A[..., row + 1, (m - 1) * nc:m * nc] = basis_matrix(durations[..., m - 1], r, degree)
        row += 2
    return A


def constraint_rhs_per_var(values) -> np.ndarray:
    """b for one variable from its keyframe values (..., m+1): the ends of each segment, then zeros."""
    values = np.asarray(values, dtype=float)
    m = values.shape[-1] - 1
    b = np.zeros(values.shape[:-1] + (n_constraints_per_var(m),))
    b[..., 0:2 * m:2] = values[..., :-1]
    b[..., 1:2 * m:2] = values[..., 1:]
    return b


def constraint_system(points, yaw, durations, degree: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) for the full decision vector: A block-diagonal over (x, y, z, yaw).

    points (..., m+1, 3) in m, yaw (..., m+1) in rad, durations (..., m) in s.
    """
    A = block_diag_vars(constraint_matrix_per_var(durations, degree))
    values = np.concatenate([np.asarray(points, float), np.asarray(yaw, float)[..., None]], axis=-1)
    b = np.concatenate([constraint_rhs_per_var(values[..., v]) for v in range(N_VARS)], axis=-1)
    return A, b


def time_allocation(points, v_avg: float = 2.0) -> np.ndarray:
    """Segment durations |w_{i+1} - w_i| / v_avg, s, for points (..., m+1, 3) in m and v_avg in m/s."""
    return np.linalg.norm(np.diff(np.asarray(points, float), axis=-2), axis=-1) / v_avg


def knot_times(durations) -> np.ndarray:
    """Keyframe times (..., m+1), starting at 0, s."""
    d = np.asarray(durations, float)
    return np.concatenate([np.zeros(d.shape[:-1] + (1,)), np.cumsum(d, axis=-1)], axis=-1)


def coefficients_to_vector(C) -> np.ndarray:
    """(..., m, 4, n+1) coefficients to the decision vector (..., 4 m (n+1)), ordered variable > segment > power."""
    C = np.asarray(C)
    return np.swapaxes(C, -3, -2).reshape(C.shape[:-3] + (-1,))


def vector_to_coefficients(c, m: int, degree: int = 7) -> np.ndarray:
    """Inverse of :func:`coefficients_to_vector`."""
    c = np.asarray(c)
    return np.swapaxes(c.reshape(c.shape[:-1] + (N_VARS, m, degree + 1)), -3, -2)


def locate(t, t_knots):
    """Segment index and local time for times t in a spline with knots t_knots (m+1,).

    Times are clamped to [0, T]: before the start the spline holds its first value, after the end
    its last (the reference hovers at the final keyframe).
    """
    t_knots = np.asarray(t_knots, float)
    t = np.clip(np.asarray(t, float), t_knots[0], t_knots[-1])
    m = len(t_knots) - 1
    seg = np.clip(np.searchsorted(t_knots, t, side="right") - 1, 0, m - 1)
    return seg, t - t_knots[seg]


def evaluate(C, t_knots, t, order: int = 0) -> np.ndarray:
    """Values (len(t), 4) of the order-th derivative of (x, y, z, yaw) at times t (s)."""
    return next(evaluate_orders(C, t_knots, t, (order,)))


def evaluate_orders(C, t_knots, t, orders):
    """:func:`evaluate` for each of ``orders`` in turn (a generator of (len(t), 4) arrays), the times
    located once."""
    C = np.asarray(C, float)
    seg, tau = locate(t, t_knots)
    C_seg = C[seg]
    for order in orders:
        yield np.einsum("kvn,kn->kv", C_seg, basis_matrix(tau, order, C.shape[-1] - 1))


def evaluation_matrix(durations, t, order: int = 0, degree: int = 7) -> np.ndarray:
    """E (len(t), m (n+1)) of one variable with E @ c_var = the order-th derivative at times t (s);
    block-diagonal over the variables like H, so ``block_diag_vars(E) @ c`` evaluates all four."""
    durations = np.asarray(durations, float)
    m, nc = len(durations), degree + 1
    seg, tau = locate(t, knot_times(durations))
    E = np.zeros((len(seg), m * nc))
    rows = basis_matrix(tau, order, degree)
    for k, i in enumerate(seg):
        E[k, i * nc:(i + 1) * nc] = rows[k]
    return E
