"""Every planner behind one shape: ``solve(problem, penalty, weight, options) -> (C, info)``.

``C`` (B, n_c) holds one decision vector per keyframe set of ``problem``
(:class:`~dragaware.planners.problem.PlanningProblem`) and ``info`` the per-set solver report
(success, iterations, solve_time_s, message); :func:`~dragaware.planners.verdict.finalize`
then applies the rule that no result worse than min-snap is handed out. A new planner is one
entry here: its solve function, its options dataclass, the penalty it plans against and its
default weight.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


from .exact import ExactOptions, solve_exact
from .ipopt import IpoptOptions, solve_ipopt
from .pgd import PGDOptions, solve_pgd
from .problem import PlanningProblem
from .verdict import new_info

# The default weights, chosen by the planner evaluations (experiments/planner_evaluation.py for the
# learned planners, experiments/learned_vs_exact.py for the exact one; figures in the results README).
LEARNED_DEFAULT_WEIGHT = 1000.0
EXACT_DEFAULT_WEIGHT = 1e4


@dataclass(frozen=True)
class MinsnapOptions:
    """Min-snap has no options."""


def solve_minsnap(problem: PlanningProblem, penalty=None, weight: float = 0.0, options: MinsnapOptions = MinsnapOptions()):
    """The min-snap solution c0 the problem already holds."""
    info = new_info(problem.B)
    info["success"][:] = True
    return problem.c0.copy(), info


@dataclass(frozen=True)
class PlannerSpec:
    """A planner: ``solve``, its ``options`` type, the ``penalty`` it plans against (``none``,
    ``learned`` or ``exact``) and its ``default_weight``."""

    name: str
    solve: Callable
    options: type
    penalty: str
    default_weight: float

    def make_options(self, **given) -> object:
        """The options dataclass from the given fields (the rest at their defaults), with a clear error."""
        fields = self.options.__dataclass_fields__
        unknown = sorted(k for k in given if k not in fields)
        if unknown:
            raise ValueError(f"the {self.name} planner takes no option {', '.join(unknown)}"
                             + (f" (its options: {', '.join(fields)})" if fields else ""))
        return self.options(**given)


PLANNERS = {
    "minsnap": PlannerSpec("minsnap", solve_minsnap, MinsnapOptions, "none", 0.0),
    "pgd": PlannerSpec("pgd", solve_pgd, PGDOptions, "learned", LEARNED_DEFAULT_WEIGHT),
    "ipopt": PlannerSpec("ipopt", solve_ipopt, IpoptOptions, "learned", LEARNED_DEFAULT_WEIGHT),
    "exact": PlannerSpec("exact", solve_exact, ExactOptions, "exact", EXACT_DEFAULT_WEIGHT),
}


def plan_problem(planner: str, problem: PlanningProblem, penalty, weight: float, options=None, verify: bool = False,
                 loop=None, rho_bar: float = 0.0):
    """The pipeline, for every set of ``problem`` at once: solve with ``planner`` against ``penalty``
    (the learned model, or the simulator for the exact planner), apply the safety rules (the result
    judged by the penalty: never worse than min-snap), and, with ``verify`` (learned planners only),
    the verification stage (:func:`~dragaware.planners.verdict.verify_stage`: flown in the closed
    loop ``loop`` with labels cost(``rho_bar``)). Returns (C (B, n_c), statuses (list of dicts, the
    plans' ``status``), info (the solver's report))."""
    from .verdict import finalize, verify_stage

    spec = get_planner(planner)
    options = spec.options() if options is None else options
    C, info = spec.solve(problem, penalty, weight, options)
    if spec.penalty == "none":  # min-snap is the reference the safety rules compare against
        snap = problem.snap(C)
        statuses = [{"success": True, "fallback": False, "iterations": 0, "solve_time_s": float(info["solve_time_s"][i]),
                     "message": "", "objective": float(snap[i]), "snap": float(snap[i]), "tracking_cost_predicted": None,
                     "minsnap_objective": float(snap[i])} for i in range(problem.B)]
        return C, statuses, info
    judged_by_flight = spec.penalty == "exact"
    C, statuses = finalize(problem, penalty, weight, C, info,
                           cost_key="tracking_cost_true" if judged_by_flight else "tracking_cost_predicted")
    if verify and judged_by_flight:  # the safety rules have already compared true (noiseless, nominal) objectives
        for status in statuses:
            status["verify"] = {"candidate_true_objective": status["objective"],
                                "minsnap_true_objective": status["minsnap_objective"],
                                "kept": "minsnap" if status["fallback"] else "candidate"}
    elif verify:
        if loop is None:
            raise ValueError("verification needs the closed loop the plans are flown in")
        path = info.get("path")
        iterates = path is not None and len(path) > 1
        candidates = path[1:] if iterates else C[None]
        C, statuses = verify_stage(problem, C, statuses, candidates, loop, rho_bar, weight, iterates)
    return C, statuses, info


def get_planner(name: str) -> PlannerSpec:
    try:
        return PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; available: {', '.join(PLANNERS)}") from None
