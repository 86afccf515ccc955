"""Every planner behind one shape: ``solve(problem, penalty, weight, options) -> (C, info)``, and
the one pipeline that runs them (:func:`plan_problem`).

``C`` (B, n_c) holds one decision vector per keyframe set of ``problem``
(:class:`~dragaware.planners.problem.PlanningProblem`) and ``info`` the per-set solver report
(success, iterations, solve_time_s, message). The pipeline then applies the entry's fallback
policy (``never-worse``: :func:`~dragaware.planners.verdict.finalize`, no result worse than
min-snap by the penalty's own judgement; ``finite``: the paper code's, min-snap only where the
solver's iterates are not finite) and, where asked, verification. A new planner is one entry here:
its solve function, its options dataclass and the API's names for them, the penalty it plans
against, its default weight and its fallback policy; the API and the command line list the
entries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from .accelerated_pgd import AcceleratedPGDOptions, solve_accelerated_pgd
from .exact import ExactOptions, solve_exact
from .ipopt import IpoptOptions, solve_ipopt
from .pgd import PGDOptions, solve_pgd
from .problem import PlanningProblem
from .status import PlanStatus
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
    """A planner: ``solve``, its ``options`` type and ``api_options`` (the keyword of ``da.plan``
    for each option field it sets), the ``penalty`` it plans against (``none``, ``learned`` or
    ``exact``), its ``default_weight`` and its fallback ``policy`` (module doc)."""

    name: str
    solve: Callable
    options: type
    penalty: str
    default_weight: float
    policy: str = "never-worse"
    api_options: dict = field(default_factory=dict)
    model_weight: bool = False  # a learned model's own default weight (chosen for this planner) applies

    def make_options(self, **given) -> object:
        """The options dataclass from the given fields (the rest at their defaults), with a clear error."""
        fields = self.options.__dataclass_fields__
        unknown = sorted(k for k in given if k not in fields)
        if unknown:
            raise ValueError(f"the {self.name} planner takes no option {', '.join(unknown)}"
                             + (f" (its options: {', '.join(fields)})" if fields else ""))
        return self.options(**given)

    def options_from_api(self, **given) -> object:
        """The options from the ``da.plan`` keywords given (leave out those at their defaults), with
        a clear error for a keyword this planner does not take."""
        unknown = sorted(k for k in given if k not in self.api_options)
        if unknown:
            takes = f" (it takes {', '.join(self.api_options)})" if self.api_options else ""
            raise ValueError(f"the {self.name} planner takes no {', '.join(unknown)}{takes}")
        return self.make_options(**{self.api_options[k]: v for k, v in given.items()})


PLANNERS = {
    "minsnap": PlannerSpec("minsnap", solve_minsnap, MinsnapOptions, "none", 0.0, "reference"),
    "pgd": PlannerSpec("pgd", solve_pgd, PGDOptions, "learned", LEARNED_DEFAULT_WEIGHT,
                       api_options={"iterations": "iterations"}, model_weight=True),
    "ipopt": PlannerSpec("ipopt", solve_ipopt, IpoptOptions, "learned", LEARNED_DEFAULT_WEIGHT,
                         api_options={"iterations": "max_iter", "form": "form", "hessian": "hessian", "start": "start",
                                      "smoothing": "smoothing"}, model_weight=True),
    "exact": PlannerSpec("exact", solve_exact, ExactOptions, "exact", EXACT_DEFAULT_WEIGHT,
                         api_options={"iterations": "max_iter", "optimizer": "optimizer"}),
    # the paper's code: accelerated PGD at w = 1, the lowest-residual iterate handed out as it is
    "accelerated-pgd": PlannerSpec("accelerated-pgd", solve_accelerated_pgd, AcceleratedPGDOptions, "learned", 1.0,
                                   "finite", api_options={"iterations": "iterations"}),
}


def plan_problem(planner: str, problem: PlanningProblem, penalty, weight: float, options=None, verify: bool = False,
                 loop=None, rho_bar: float = 0.0, noise_streams: int | None = None, uncertainty=None):
    """The pipeline, for every set of ``problem`` at once: solve with ``planner`` against ``penalty``
    (the learned model, or the simulator for the exact planner), apply the safety rules (the result
    judged by the penalty: never worse than min-snap), and, with ``verify`` (learned planners only),
    the verification stage (:func:`~dragaware.planners.verdict.verify_stage`: flown in the closed
    loop ``loop`` with labels cost(``rho_bar``); ``noise_streams`` its first noise streams, None: the
    rule's own, 0: noiseless only; ``uncertainty``: an uncertainty set, or its name, whose corners the
    verified plans, and the exact planner's, must also pass, None or ``nominal``: the model alone;
    :mod:`dragaware.uncertainty`). Returns (C (B, n_c), statuses (list of dicts, the
    plans' ``status``), info (the solver's report))."""
    from ..uncertainty import get_uncertainty
    from .verdict import finalize, robust_exact_stage, verify_stage

    spec = get_planner(planner)
    uncertainty = None if uncertainty is None else get_uncertainty(uncertainty)
    if uncertainty is not None and uncertainty.is_nominal:
        uncertainty = None
    options = spec.options() if options is None else options
    C, info = spec.solve(problem, penalty, weight, options)
    if spec.policy == "reference":  # min-snap is the reference the safety rules compare against
        snap = problem.snap(C)
        statuses = [PlanStatus.of(True, False, 0, info["solve_time_s"][i], "", objective=float(snap[i]), snap=float(snap[i]),
                                  tracking_cost_predicted=None, minsnap_objective=float(snap[i])) for i in range(problem.B)]
        return C, statuses, info
    judged_by_flight = spec.penalty == "exact"
    if spec.policy == "finite":  # as the paper's code: its result as it is, min-snap where it is not finite
        fallback = ~info["success"]
        statuses = [PlanStatus.of(info["success"][i], fallback[i], info["iterations"][i], info["solve_time_s"][i],
                                  "non-finite: min-snap" if fallback[i] else "", picked=int(info["picked"][i]))
                    for i in range(problem.B)]
    else:
        C, statuses = finalize(problem, penalty, weight, C, info,
                               cost_key="tracking_cost_true" if judged_by_flight else "tracking_cost_predicted")
    if verify and judged_by_flight:  # the safety rules have already compared true (noiseless, nominal) objectives
        for status in statuses:
            status["verify"] = {"candidate_true_objective": status["objective"],
                                "minsnap_true_objective": status["minsnap_objective"],
                                "kept": "minsnap" if status["fallback"] else "candidate"}
    if judged_by_flight and uncertainty is not None:
        if loop is None:
            raise ValueError("the exact planner's judgement on an uncertainty set needs its closed loop")
        C, statuses = robust_exact_stage(problem, C, statuses, loop, rho_bar, weight, uncertainty,
                                         penalty if getattr(penalty, "ensemble", ()) else None)
    elif verify and not judged_by_flight:
        if loop is None:
            raise ValueError("verification needs the closed loop the plans are flown in")
        path = info.get("path")
        iterates = path is not None and len(path) > 1
        candidates = path[1:] if iterates else C[None]
        streams = {} if noise_streams is None else {"noise_streams": noise_streams}
        C, statuses = verify_stage(problem, C, statuses, candidates, loop, rho_bar, weight, iterates, **streams,
                                   uncertainty=uncertainty)
    return C, statuses, info


def get_planner(name: str) -> PlannerSpec:
    try:
        return PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; available: {', '.join(PLANNERS)}") from None
