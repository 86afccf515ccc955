"""Initial guesses for the OCPs, on the keyframe grid.

* ``exact`` (default): as ``closed-loop``, flying the exact planner's plan
  (:mod:`dragaware.planners.exact`, its defaults: the paper's Crazyflie and the closed loop's own
  cost) in place of min-snap. That flight tracks its reference far better than min-snap's where
  the rotors saturate, so it starts IPOPT much nearer the optimum: on the example keyframes 257
  iterations in place of 597, at a lower optimum (12,405.3 against 12,454.7; ``plain``: 512
  iterations, 12,398.7).
* ``closed-loop``: the SE(3) controller flying the min-snap reference (noiseless, the
  OCP's integrator, one controller update per interval): the flown states, and the rotor commands
  as the motors accept them (clipped to their range). Dynamically consistent, so IPOPT starts with
  only the keyframe and end-state constraints to repair.
* ``plain``: positions interpolated linearly between the keyframes, at hover everywhere else
  (zero velocity and body rates, level attitude with the yaw interpolated, rotors and commands at
  hover speed). Not dynamically consistent; for studying the OCP without the closed loop's help.
"""

from __future__ import annotations

import numpy as np

from .. import dynamics, spline
from ..sim.closed_loop import SAMPLE, ClosedLoop
from ..vehicle import Vehicle
from .grid import KeyframeGrid
from .transcription import SUBSTEPS

GUESSES = ("exact", "closed-loop", "plain")


def fly_on_grid(vehicle: Vehicle, grid: KeyframeGrid, coefficients: np.ndarray, controller="se3",
                substeps: int = SUBSTEPS):
    """Fly spline ``coefficients`` (m, 4, n+1) closed loop on the grid from the closed loop's start
    (hover at the first keyframe); ``controller`` a Controller or ``se3`` / ``se3-drag``.

    Returns (X (17, N+1), U (4, N) commanded rotor speeds after the motors' clip, saturated (N,) bool).
    """
    C = np.asarray(coefficients, float)
    degree = C.shape[2] - 1
    loop = ClosedLoop(vehicle, controller, substeps=substeps)
    x = loop.start_state(C)
    X = np.empty((dynamics.N_STATE, grid.N + 1))
    U = np.empty((4, grid.N))
    saturated = np.zeros(grid.N, bool)
    X[:, 0] = x
    tau = grid.local_time()
    eta_cmd = [SAMPLE[f"eta_cmd{j}"] for j in range(1, 5)]
    k = 0
    for i, (n_i, h_i) in enumerate(zip(grid.intervals, grid.segment_step)):
        step = loop.step_function(degree, dt=float(h_i))
        coef = C[i].ravel()
        for _ in range(int(n_i)):
            x_next, sample = step(x, coef, tau[k], np.zeros(4))
            sample = np.asarray(sample).ravel()
            raw = sample[eta_cmd]
            U[:, k] = np.clip(raw, vehicle.rotor_speed_min, vehicle.rotor_speed_max)
            saturated[k] = bool(sample[SAMPLE["saturated"]])
            x = np.asarray(x_next).ravel()
            X[:, k + 1] = x
            k += 1
    return X, U, saturated


def plain_guess(vehicle: Vehicle, grid: KeyframeGrid, points: np.ndarray, yaw: np.ndarray):
    """The ``plain`` guess (module doc): (X, U)."""
    t_kf = spline.knot_times(grid.durations)
    t = grid.t
    X = np.tile(dynamics.hover_state(vehicle)[:, None], (1, grid.N + 1))
    for a in range(3):
        X[a] = np.interp(t, t_kf, points[:, a])
    psi = np.interp(t, t_kf, yaw)
    X[dynamics.Q] = np.stack([np.zeros_like(psi), np.zeros_like(psi), np.sin(psi / 2), np.cos(psi / 2)])
    U = np.full((4, grid.N), vehicle.hover_rotor_speed)
    return X, U


def guess_reference(kind: str, points, yaw, v_avg: float, durations, minsnap_coefficients, controller="se3") -> np.ndarray:
    """The spline (m, 4, n+1) the guess ``kind`` flies: the exact planner's plan at average speed
    ``v_avg`` (m/s) for ``exact``, else min-snap's (``minsnap_coefficients``; also the ``plain``
    guess's reference). ``durations`` (m,) s: the OCP's, which the plan must share. ``controller``
    ``se3`` or ``se3-drag`` is the one the exact planner plans for; a Controller object: SE(3). The
    plan is the thorough optimiser's (``bfgs-thorough``): its longer search is small beside an OCP
    solve, and the OCPs' solutions were found from its plans."""
    if kind != "exact":
        return minsnap_coefficients
    from ..planners import EXACT_DEFAULT_WEIGHT, ExactOptions, ExactPenalty, plan_problem, planning_problem

    pts, psi = np.asarray(points, float)[None], np.asarray(yaw, float)[None]
    d = spline.time_allocation(pts[0], v_avg)[None]
    if d.shape[1:] != np.shape(durations) or not np.allclose(d[0], durations):
        raise ValueError("the exact planner's plan does not share the OCP's segment durations")
    loop = ClosedLoop(controller=controller if isinstance(controller, str) else "se3")
    C, _, _ = plan_problem("exact", planning_problem(pts, psi, d), ExactPenalty(loop, 0.0), EXACT_DEFAULT_WEIGHT,
                           ExactOptions("bfgs-thorough"))
    return spline.vector_to_coefficients(C[0], d.shape[1])


def initial_guess(kind: str, vehicle: Vehicle, grid: KeyframeGrid, points, yaw, reference_coefficients,
                  controller: str = "se3", substeps: int = SUBSTEPS):
    """(X, U) of the guess ``kind`` (module doc), ``reference_coefficients`` the spline it flies
    (:func:`guess_reference`)."""
    if kind in ("exact", "closed-loop"):
        X, U, _ = fly_on_grid(vehicle, grid, reference_coefficients, controller, substeps)
        return X, U
    if kind == "plain":
        return plain_guess(vehicle, grid, np.asarray(points, float), np.asarray(yaw, float))
    raise ValueError(f"unknown initial guess {kind!r}; use one of {GUESSES}")
