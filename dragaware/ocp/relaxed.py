"""The relaxed layered OCP (the paper's eq. relaxed-problem on the quadrotor), solved by IPOPT.

    minimise   C_h(r) + E(u) + rho G(r, y(x))
    subject to r in R_h (grid) or r = M c with A c = b (spline)
               the full OCP's dynamics, start state and command bounds (.full)

with the full OCP's trajectory cost C_h and feasible set R_h applied to the reference r, and the
tracking gap G between r and the state's grid trajectory y(x) = (p, v, a, yaw), quadratic or l1,
weighted by each grid point's share of the time (.layered, where the weights are given).
``reference="grid"``: r free on the grid, the exact relaxation (V_G(rho) <= V_F, -> V_F as rho
grows; the l1 form equals V_F once rho exceeds the full OCP's largest multiplier of r = y(x));
``reference="spline"``: r the samples of a spline through the keyframes (min-snap's constraints),
the paper's planning form, V_S(rho) >= V_G(rho). :func:`rho_sweep` solves it for a list of rho,
each solve warm-started from the last. Every solution also carries the paper's objective of its
state trajectory (.objective), so it can be set beside the full OCP's.
"""

from __future__ import annotations

from ..vehicle import Vehicle
from .layered import solve_layered
from .solution import OCPSolution
from .transcription import SUBSTEPS


def solve_relaxed(points, yaw=None, rho: float = 100.0, vehicle: Vehicle | str = "crazyflie-paper", v_avg: float = 2.0,
                  guess: str = "exact", controller="se3", substeps: int = SUBSTEPS, max_iter: int = 3000,
                  verbose: bool = False, warm_start: OCPSolution | None = None, reference: str = "spline",
                  penalty: str = "quadratic", ipopt_options: dict | None = None) -> OCPSolution:
    """Solve the relaxed OCP for one rho (> 0) through keyframes ``points`` (n, 3) m, ``yaw`` (n,) rad.

    warm_start: a solution of the same keyframes (another rho, the other reference, or the full
    OCP) to start from; else ``guess`` (.guess) with the spline it flies as the reference. ``objective["relaxed"]``
    holds the relaxed objective and its parts, ``objective`` the paper's objective of the states.
    """
    return solve_layered(points, yaw, "relaxed", rho, reference, penalty, vehicle=vehicle, v_avg=v_avg, guess=guess,
                         controller=controller, substeps=substeps, max_iter=max_iter, verbose=verbose,
                         warm_start=warm_start, ipopt_options=ipopt_options)


def rho_sweep(points, yaw=None, rhos=(1.0, 10.0, 100.0, 1e3, 1e4), progress: bool = False,
              warm_start: OCPSolution | None = None, **kw) -> list[OCPSolution]:
    """Relaxed solves for each rho in turn, each warm-started from the previous solution (the first
    from ``warm_start``, e.g. the full OCP's solution, when given)."""
    from tqdm.auto import tqdm

    out, last = [], warm_start
    for rho in tqdm(list(rhos), desc="relaxed OCP over rho", unit="solve", disable=not progress):
        last = solve_relaxed(points, yaw, rho, warm_start=last, **kw)
        out.append(last)
    return out
