"""Min-snap with RotorPy's speed bounds, batched over many keyframe sets.

    min_c  c' H c   s.t.  A c = b,   v_i(T_i / 2) <= v_max  (x, y, z),   yaw'_i(T_i / 2) <= yaw_rate_max

RotorPy 3.0.0's ``MinSnap`` (the paper's pipeline) adds these inequalities to min-snap's
equalities: per variable and segment i, the velocity at the segment's midpoint bounded from above
(one-sided, as RotorPy writes them; its defaults v_max = 3 m/s per axis and yaw_rate_max = 2 pi
rad/s). RotorPy solves each variable's QP with cvxopt's interior point. Here each variable's QP
is solved by a primal active-set method, all sets and variables at once: the KKT system of
:mod:`.minsnap` (normalised time, rows scaled) grows by one row per segment, which either holds its
bound as an equality (active) or fixes its multiplier at 0 (inactive). Each round solves every
system in one batched LAPACK call, then, per system, drops the active bound with the most negative
multiplier or else adds the most violated inactive one; a system whose bounds all hold with
non-negative multipliers is optimal (the QP is convex) and stays as it is. Min-snap's own solve
comes first, so only the systems it leaves out of bounds take the rounds.
"""

from __future__ import annotations

import math

import numpy as np

from .. import spline
from .minsnap import _kkt_systems

V_MAX, YAW_RATE_MAX = 3.0, 2 * math.pi  # RotorPy 3.0.0's MinSnap defaults: m/s per axis, rad/s
TOL = 1e-10  # in the scaled rows (each row's largest entry is 1): bound violation and multiplier sign


def bounded_minsnap_coefficients(points, yaw, durations, v_max: float = V_MAX, yaw_rate_max: float = YAW_RATE_MAX,
                                 degree: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """(C (B, m, 4, n+1), active (B, 4, m) bool): the bounded min-snap coefficients (ascending
    powers, see :mod:`dragaware.spline`) and which midpoint bounds hold with equality.

    points (B, m+1, 3) m; yaw (B, m+1) rad; durations (B, m) s; v_max (m/s) bounds each axis's
    velocity, yaw_rate_max (rad/s) the yaw rate, at every segment's midpoint, from above.
    """
    points, yaw, durations = (np.asarray(a, float) for a in (points, yaw, durations))
    if not (v_max > 0 and yaw_rate_max > 0):
        raise ValueError(f"the bounds must be positive, got v_max={v_max!r}, yaw_rate_max={yaw_rate_max!r}")
    B, m = durations.shape
    nc = m * (degree + 1)
    values = np.concatenate([points, yaw[..., None]], axis=-1)
    kkt, rhs, scale = _kkt_systems(durations, values, degree)  # (B, n0, n0), (B, n0, 4), (B, nc)
    n0 = kkt.shape[1]
    G, h = _midpoint_rows(durations, scale, degree, np.array([v_max] * 3 + [yaw_rate_max]))  # (B, m, nc), (B, m, 4)
    active = np.zeros((B, spline.N_VARS, m), bool)
    hv = h.transpose(0, 2, 1)  # (B, 4, m)
    # min-snap itself first (one solve, four right-hand sides): only the systems it leaves
    # violating a bound go on to the active-set rounds
    x = np.zeros((B, spline.N_VARS, n0 + m))
    x[:, :, :n0] = np.linalg.solve(kkt, rhs).transpose(0, 2, 1)
    todo = (np.einsum("bmc,bvc->bvm", G, x[:, :, :nc]) - hv > TOL).any(axis=2)
    for _ in range(4 * m + 4):  # each bound enters or leaves a few times at most
        if not todo.any():
            break
        idx = np.nonzero(todo)  # one system per (set, variable): the equality KKT, one row per bound
        K = np.zeros((len(idx[0]), n0 + m, n0 + m))
        K[:, :n0, :n0] = kkt[idx[0]]
        r = np.zeros((len(idx[0]), n0 + m))
        r[:, :n0] = rhs[idx[0], :, idx[1]]
        act = active[idx]
        rows = np.arange(m)
        K[:, n0 + rows, :nc] = np.where(act[:, :, None], G[idx[0]], 0.0)
        K[:, :nc, n0 + rows] = np.where(act[:, None, :], G[idx[0]].transpose(0, 2, 1), 0.0)
        K[:, n0 + rows, n0 + rows] = np.where(act, 0.0, 1.0)  # inactive: its multiplier is 0
        r[:, n0 + rows] = np.where(act, hv[idx], 0.0)
        sol = np.linalg.solve(K, r[..., None])[..., 0]
        x[idx] = sol
        mu = sol[:, n0:]
        violation = np.einsum("kmc,kc->km", G[idx[0]], sol[:, :nc]) - hv[idx]
        drop = act & (mu < -TOL)
        add = ~act & (violation > TOL)
        change_drop = drop.any(axis=1)
        change_add = ~change_drop & add.any(axis=1)
        new = act.copy()
        k = np.flatnonzero(change_drop)
        new[k, np.where(drop, mu, np.inf)[k].argmin(axis=1)] = False
        k = np.flatnonzero(change_add)
        new[k, np.where(add, violation, -np.inf)[k].argmax(axis=1)] = True
        active[idx] = new
        todo[idx] = change_drop | change_add
    if todo.any():
        raise RuntimeError("the active-set iterations did not settle; a bound set may be degenerate")
    c = x[:, :, :nc] * scale[:, None, :]  # (B, 4, nc), per variable: segment > power
    C = c.reshape(B, spline.N_VARS, m, degree + 1).transpose(0, 2, 1, 3)
    return C, active


def _midpoint_rows(durations: np.ndarray, scale: np.ndarray, degree: int, bounds: np.ndarray):
    """The bound rows in the KKT systems' normalised coefficients, each scaled to a largest entry of
    1: G (B, m, nc) (the first derivative at each segment's midpoint) and h (B, m, 4) per variable."""
    B, m = durations.shape
    nc = m * (degree + 1)
    G = np.zeros((B, m, nc))
    for i in range(m):
        G[:, i, i * (degree + 1):(i + 1) * (degree + 1)] = spline.basis_matrix(0.5 * durations[:, i], 1, degree)
    G = G * scale[:, None, :]
    row = np.abs(G).max(axis=2)
    return G / row[:, :, None], bounds[None, None, :] / row[:, :, None]
