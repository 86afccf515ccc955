"""Planners: min-snap, the paper's PGD, IPOPT and the exact planner, behind one registry.

    problem = planning_problem(points, yaw, durations)          # B keyframe sets
    spec = get_planner("pgd")
    C, info = spec.solve(problem, penalty, weight, spec.make_options(iterations=30))
    C, statuses = finalize(problem, penalty, weight, C, info)   # never worse than min-snap

The planners never import the learned models: a penalty (:mod:`.penalty`) is handed to them.
"""

from .exact import ExactOptions, ExactPenalty, flight_function, solve_exact
from .ipopt import IpoptOptions, IpoptPlanner, ipopt_planner, solve_ipopt
from .penalty import FunctionPenalty, Penalty, ZeroPenalty, as_penalty
from .pgd import PGDOptions, solve_pgd
from .problem import PlanningProblem, planning_problem
from .registry import EXACT_DEFAULT_WEIGHT, LEARNED_DEFAULT_WEIGHT, PLANNERS, MinsnapOptions, PlannerSpec, get_planner, plan_problem, solve_minsnap
from .verdict import USABLE_STOPS, finalize, objective, true_objective

__all__ = ["ExactOptions", "ExactPenalty", "flight_function", "solve_exact", "IpoptOptions", "IpoptPlanner",
           "ipopt_planner", "solve_ipopt", "FunctionPenalty", "Penalty", "ZeroPenalty", "as_penalty", "PGDOptions",
           "solve_pgd", "PlanningProblem", "planning_problem", "EXACT_DEFAULT_WEIGHT", "LEARNED_DEFAULT_WEIGHT",
           "PLANNERS", "MinsnapOptions", "PlannerSpec", "get_planner", "plan_problem", "solve_minsnap", "USABLE_STOPS", "finalize",
           "objective", "true_objective"]
