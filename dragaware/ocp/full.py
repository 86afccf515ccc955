"""The paper's quadrotor OCP (eq. (11)), solved by multiple shooting and IPOPT.

    minimise   C_h(y(x)) + E(u)          C_h: snap and yaw rate, E: effort (.objective)
    subject to X_{k+1} = F_h(X_k, U_k)   k = 0..N-1   (.transcription)
               X_0 = hover at the first keyframe (its yaw, rotors at hover speed)
               y(x) in R_h: p = keyframe j at its grid point, v = a = 0 at the end
               rotor_speed_min <= U_k <= rotor_speed_max

on the keyframe-aligned grid (.grid) with segment durations from the usual time allocation
(distance / v_avg). y(x) = (p, v, a, yaw) is the state's grid trajectory; C_h and R_h are the ones
its relaxations apply to their reference (.layered), so they are exact in the limit. The yaw
keyframes after the first are not constraints (the paper's R holds the positions), and neither
the end's jerk nor its body rates are: with commands held over each interval a zero jerk could
only be had by hovering for a whole interval.
"""

from __future__ import annotations

from ..vehicle import Vehicle
from .layered import solve_layered
from .solution import OCPSolution
from .transcription import SUBSTEPS


def solve_full(points, yaw=None, vehicle: Vehicle | str = "crazyflie-paper", v_avg: float = 2.0,
               guess: str = "exact", controller="se3", substeps: int = SUBSTEPS,
               max_iter: int = 3000, verbose: bool = False, warm_start: OCPSolution | None = None,
               ipopt_options: dict | None = None) -> OCPSolution:
    """Solve the full OCP through keyframes ``points`` (n, 3) m, ``yaw`` (n,) rad.

    guess: ``exact`` (``controller``, a Controller or ``se3`` / ``se3-drag``, flying the exact
    planner's plan), ``closed-loop`` (the same loop flying min-snap) or ``plain`` (see .guess); warm_start: a solution of the same keyframes to start from. In the lifted
    form of .layered, so ``extra["multipliers"]`` holds IPOPT's multipliers of the keyframes and of
    r = y(x). Non-convergence is reported in ``status`` (success false, IPOPT's message), never raised.
    """
    return solve_layered(points, yaw, "full", vehicle=vehicle, v_avg=v_avg, guess=guess, controller=controller,
                         substeps=substeps, max_iter=max_iter, verbose=verbose, warm_start=warm_start,
                         ipopt_options=ipopt_options)
