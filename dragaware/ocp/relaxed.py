"""The relaxed layered OCP (the paper's eq. (3) on the quadrotor), solved by IPOPT.

    minimise   C_h(r) + E(u) + rho G(r, y(x))
    subject to r in R_h (grid) or r = M c with A c = b (spline)
               the full OCP's dynamics, start state and command bounds (.full)

with the full OCP's trajectory cost C_h and feasible set R_h applied to the reference r, and the
tracking gap G between r and the state's grid trajectory y(x) = (p, v, a, yaw), quadratic or l1,
weighted by each grid point's share of the time (.layered, where the weights are given).
``reference="grid"``: r free on the grid, the exact relaxation (V_G(rho) <= V_F, -> V_F as rho
grows; the l1 form equals V_F once rho exceeds the full OCP's largest multiplier of r = y(x));
``reference="spline"``: r the samples of a spline through the keyframes (min-snap's constraints),
the paper's planning form, V_S(rho) >= V_G(rho). Every solution also carries the paper's objective
of its state trajectory (.objective), so it can be set beside the full OCP's.

Where the solves start. Without a warm start, the grid form starts from the full OCP's solution,
solved first (**continuation**, the default): from the guess, IPOPT can stop with a numerical
error at a large quadratic rho, and the l1 form can land above V_F where it should equal it. The l1
solve then starts on IPOPT's barrier path at that optimum (``FROM_OPTIMUM_OPTIONS``); above the full
OCP's largest multiplier of r = y(x) that optimum is a minimiser of the l1 form, and it is kept
where IPOPT, started there, ends higher. The spline
form starts from the guess. :func:`rho_sweep` solves a list of rho, each from its neighbour's
solution: the grid form from the largest rho down (the first from the full OCP), the spline form
from the smallest up (from the grid solution at a large rho IPOPT settles in a poorer local
minimum, which the spline cannot follow).
"""

from __future__ import annotations

from ..vehicle import Vehicle
from .layered import solve_layered
from .solution import OCPSolution
from .transcription import FROM_OPTIMUM_OPTIONS, SUBSTEPS


def solve_relaxed(points, yaw=None, rho: float = 100.0, vehicle: Vehicle | str = "crazyflie-paper", v_avg: float = 2.0,
                  guess: str = "exact", controller="se3", substeps: int = SUBSTEPS, max_iter: int = 3000,
                  verbose: bool = False, warm_start: OCPSolution | None = None, reference: str = "spline",
                  penalty: str = "quadratic", ipopt_options: dict | None = None, continuation: bool = True) -> OCPSolution:
    """Solve the relaxed OCP for one rho (> 0) through keyframes ``points`` (n, 3) m, ``yaw`` (n,) rad.

    warm_start: a solution of the same keyframes and grid (another rho, the other reference, or the
    full OCP) to start from. Without one, the grid form first solves the full OCP and starts there
    (``continuation``, module doc; its solve is in ``status["continuation"]`` and counted in
    ``iterations`` and ``solve_time_s``), and the spline form starts from ``guess`` (.guess) with
    the spline it flies as the reference. ``objective["relaxed"]`` holds the relaxed objective and
    its parts, ``objective`` the paper's objective of the states.
    """
    kw = dict(vehicle=vehicle, v_avg=v_avg, guess=guess, controller=controller, substeps=substeps, max_iter=max_iter,
              verbose=verbose)
    full = None
    if warm_start is None and continuation and reference == "grid":
        from .full import solve_full

        full = warm_start = solve_full(points, yaw, **kw)
    if penalty == "l1" and warm_start is not None and _is_optimum(warm_start):
        ipopt_options = {**FROM_OPTIMUM_OPTIONS, **(ipopt_options or {})}
    solution = solve_layered(points, yaw, "relaxed", rho, reference, penalty, warm_start=warm_start,
                             ipopt_options=ipopt_options, **kw)
    if penalty == "l1" and reference == "grid" and _exact_above_threshold(warm_start, rho):
        solution = _keep_the_exact_start(points, yaw, rho, warm_start, solution, ipopt_options, kw)
    if full is not None:
        st = solution.status
        st["continuation"] = {k: full.status[k] for k in ("success", "message", "iterations", "solve_time_s")}
        st["guess"] = f"{guess}, then the full OCP's solution"
        st["iterations"] += full.status["iterations"]
        st["solve_time_s"] += full.status["solve_time_s"]
    return solution


def _exact_above_threshold(start: OCPSolution | None, rho: float) -> bool:
    """Whether ``start`` is a converged full OCP solution whose largest multiplier of r = y(x) lies
    below rho: then it is a local minimiser of the grid form's l1 relaxation (the exact penalty)."""
    if start is None or start.kind != "full" or not start.status.get("success", False):
        return False
    tie_max = start.extra.get("multipliers", {}).get("tie_max")
    return bool(tie_max) and rho > max(tie_max.values())


def _keep_the_exact_start(points, yaw, rho, full: OCPSolution, solution: OCPSolution, ipopt_options, kw) -> OCPSolution:
    """The l1 solve from the full OCP's solution above the exactness threshold: IPOPT's result where
    it is no higher than the start's objective (V_F, the gap being zero there), else the start
    itself, as the relaxed problem's solution with IPOPT's result in ``status["ipopt"]``. (IPOPT,
    started there, has left that minimiser for a higher point on a few sets at rho far above the
    threshold: benchmarks/README.md.)"""
    V_F = full.objective["value"]
    if solution.objective["value"] <= V_F * (1 + 1e-12):
        return solution
    ran = {k: solution.status[k] for k in ("success", "message", "iterations", "solve_time_s")}
    ran["value"] = solution.objective["value"]
    options = {**FROM_OPTIMUM_OPTIONS, **(ipopt_options or {})}  # the slacks left on their bounds, not pushed in
    kept = solve_layered(points, yaw, "relaxed", rho, "grid", "l1", warm_start=full, ipopt_options=options,
                         **dict(kw, max_iter=0))  # the start, evaluated in the relaxed problem
    rho_star = max(full.extra["multipliers"]["tie_max"].values())
    st = kept.status
    st.update(success=True, iterations=ran["iterations"] + st["iterations"], ipopt=ran,
              solve_time_s=ran["solve_time_s"] + st["solve_time_s"],
              message=(f"the full OCP's solution, a minimiser of the l1 relaxation above rho* = {rho_star:.4g}; IPOPT, "
                       f"started there, ended {ran['value'] / V_F - 1:.1e} above it"))
    return kept


def _is_optimum(solution: OCPSolution) -> bool:
    """Whether a warm start is a converged solve (the l1 form starts on the barrier path there)."""
    return bool(solution.status.get("success", False))


def rho_sweep(points, yaw=None, rhos=(1.0, 10.0, 100.0, 1e3, 1e4), progress: bool = False,
              warm_start: OCPSolution | None = None, reference: str = "spline", on_solve=None, **kw) -> list[OCPSolution]:
    """Relaxed solves for each rho of ``rhos``, returned in their order, each started from its
    neighbour's solution (module doc: the grid form from the largest rho down, the spline form from
    the smallest up); the first from ``warm_start`` when given, else as :func:`solve_relaxed` starts.
    ``on_solve(rho, solution, k, n)`` is called after each solve (k-th of n, from 1), e.g. to print a
    line or save the file; ``progress``: a progress bar."""
    from tqdm.auto import tqdm

    rhos = [float(r) for r in rhos]
    if not rhos or len(set(rhos)) != len(rhos):
        raise ValueError("rhos must be a non-empty list of distinct values")
    order = sorted(rhos, reverse=reference == "grid")
    solved, last, started = {}, warm_start, "the given warm start"
    for k, rho in enumerate(tqdm(order, desc="relaxed OCP over rho", unit="solve", disable=not progress), start=1):
        last = solved[rho] = solve_relaxed(points, yaw, rho, warm_start=last, reference=reference, **kw)
        if last.status["guess"] == "warm-start":
            last.status["warm_start"] = started
        started = f"the solution at rho={rho:g}"
        if on_solve is not None:
            on_solve(rho, last, k, len(order))
    return [solved[r] for r in rhos]
