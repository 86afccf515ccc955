"""Min-snap splines by one KKT solve, batched over many keyframe sets.

    min_c  c' H c   s.t.  A c = b

The four variables share H and A (they share the durations), so each keyframe set needs one
(m(n+1) + 6m+2)-square KKT system with four right-hand sides:

    [2 H_v  A_v'] [c_v]   [0  ]
    [A_v    0   ] [lam] = [b_v]      v in (x, y, z, yaw)

A stack of such systems is solved by one batched LAPACK call (numpy.linalg.solve).
"""

from __future__ import annotations

import numpy as np

from .. import spline

CHUNK = 4096  # keyframe sets per batched solve; bounds memory at about 90 MB for m = 3


def minsnap_coefficients(points, yaw, durations, degree: int = 7) -> np.ndarray:
    """Min-snap coefficients, shape (..., m, 4, n+1), ascending powers (see :mod:`dragaware.spline`).

    points (..., m+1, 3) m; yaw (..., m+1) rad; durations (..., m) s, all positive.
    """
    points = np.asarray(points, float)
    yaw = np.asarray(yaw, float)
    durations = np.asarray(durations, float)
    batch = durations.shape[:-1]
    m = durations.shape[-1]
    flat_d = durations.reshape(-1, m)
    values = np.concatenate([points, yaw[..., None]], axis=-1).reshape(-1, m + 1, spline.N_VARS)
    out = np.empty((flat_d.shape[0], spline.N_VARS, m * (degree + 1)))
    for s in range(0, flat_d.shape[0], CHUNK):
        d = flat_d[s:s + CHUNK]
        kkt, rhs, scale = _kkt_systems(d, values[s:s + CHUNK], degree)
        solution = np.linalg.solve(kkt, rhs)[:, : m * (degree + 1), :]
        out[s:s + CHUNK] = (solution * scale[:, :, None]).transpose(0, 2, 1)
    C = out.reshape(-1, spline.N_VARS, m, degree + 1).transpose(0, 2, 1, 3)
    return C.reshape(batch + (m, spline.N_VARS, degree + 1))


def _kkt_systems(durations: np.ndarray, values: np.ndarray, degree: int):
    """Stacked, scaled KKT matrices (B, n, n), right-hand sides (B, n, 4) and the column scaling (B, n_c).

    Coefficients are solved for in each segment's normalised time (c_k = T_i^-k c^_k) and every
    constraint row is divided by its largest entry, so short or long segments stay well conditioned.
    """
    B, m = durations.shape
    nc = m * (degree + 1)
    H = spline.snap_cost_matrix_per_var(durations, degree)
    A = spline.constraint_matrix_per_var(durations, degree)
    scale = spline.normalised_time_scale(durations, degree)
    H = H * scale[:, :, None] * scale[:, None, :]
    A = A * scale[:, None, :]
    row = np.abs(A).max(axis=2)
    A = A / row[:, :, None]
    H = H / np.abs(H).max(axis=(1, 2))[:, None, None]
    ne = A.shape[1]
    kkt = np.zeros((B, nc + ne, nc + ne))
    kkt[:, :nc, :nc] = 2 * H
    kkt[:, :nc, nc:] = A.transpose(0, 2, 1)
    kkt[:, nc:, :nc] = A
    rhs = np.zeros((B, nc + ne, spline.N_VARS))
    for v in range(spline.N_VARS):
        rhs[:, nc:, v] = spline.constraint_rhs_per_var(values[:, :, v]) / row
    return kkt, rhs, scale
