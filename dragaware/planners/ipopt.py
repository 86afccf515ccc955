"""IPOPT on the drag-aware NLP, through CasADi ``nlpsol``.

:class:`IpoptPlanner` is built once per (penalty, segments, form, Hessian option, iteration limit)
and reused for every keyframe set:

* ``reduced``: 16 null-space variables z, c = c0 + N z, N an orthonormal null-space basis of A in
  each segment's normalised time (so z is well scaled);
* ``full``: the 96 coefficients with the 80 equalities A c = b.

The objective is divided by its min-snap value so IPOPT sees O(1) numbers. A learned penalty hands
IPOPT its objective compiled, with the exact Hessian
(:mod:`dragaware.learned.network_objective`); any other penalty, its CasADi function of c inside
CasADi's graph. :func:`solve_ipopt` is the planner built on it: IPOPT on the penalty with its
kinks smoothed (for a ReLU network: softplus, beta = ``smoothing``), started from the paper's PGD iterate (default) or from
min-snap; the penalty as trained decides: a result that does not lower the objective below the
start's returns the start. The defaults were chosen by measurement (``benchmarks/planner.py``; the
figures are in the results README).
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import spline
from ..interrupts import deferred_interrupt
from ..sim.backends import single_threaded_blas
from .pgd import PGDOptions, solve_pgd
from .problem import PlanningProblem, check_iterations
from .verdict import USABLE_STOPS, new_info, objective

IPOPT_FORMS = ("reduced", "full")
HESSIANS = ("exact", "limited-memory")
IPOPT_STARTS = ("pgd", "minsnap")
SMOOTHING = "default"  # the penalty's own choice: beta = 100 for a ReLU network, none for smooth ones


@dataclass(frozen=True)
class IpoptOptions:
    """form ``reduced`` | ``full``; hessian ``exact`` | ``limited-memory``; max_iter; start ``pgd`` |
    ``minsnap``; smoothing: ``"default"``, None (the penalty as it is) or a softplus beta > 0."""

    form: str = "reduced"
    hessian: str = "exact"
    max_iter: int = 30
    start: str = "pgd"
    smoothing: float | str | None = SMOOTHING

    def __post_init__(self):
        if self.form not in IPOPT_FORMS:
            raise ValueError(f"unknown IPOPT form {self.form!r}; available: {', '.join(IPOPT_FORMS)}")
        if self.hessian not in HESSIANS:
            raise ValueError(f"unknown Hessian option {self.hessian!r}; available: {', '.join(HESSIANS)}")
        if self.start not in IPOPT_STARTS:
            raise ValueError(f"unknown IPOPT start {self.start!r}; available: {', '.join(IPOPT_STARTS)}")
        check_iterations(self.max_iter, "IPOPT's iteration limit", 1)
        sm = self.smoothing
        if not (sm is None or sm == "default" or (isinstance(sm, (int, float)) and not isinstance(sm, bool) and sm > 0
                                                  and sm != float("inf"))):
            raise ValueError(f"smoothing must be \"default\", None or a positive softplus beta, got {sm!r}")


class IpoptPlanner:
    """IPOPT on the drag-aware NLP, built once and reused for any keyframes of this segment count.

    The objective is either ``objective``, the penalty's compiled objective with its exact Hessian
    (:meth:`~dragaware.learned.model.TrackingCostModel.subspace_objective`, on the form's variables:
    z in the reduced form, c in the full one), or, for a penalty without one, CasADi's graph of
    (snap + w g(c)) / J0 over ``g``, the penalty's CasADi function of c."""

    def __init__(self, g: ca.Function | None, m: int, degree: int = 7, form: str = "reduced", hessian: str = "exact",
                 max_iter: int = 30, tol: float = 1e-6, objective=None):
        IpoptOptions(form, hessian, max_iter)  # validates the choices
        nc_axis = m * (degree + 1)
        n_c = 4 * nc_axis
        n_eq = 4 * spline.n_constraints_per_var(m)
        self.form, self.m, self.degree, self.objective = form, m, degree, objective
        n_x = n_c - n_eq if form == "reduced" else n_c
        if objective is not None and objective.K != n_x:
            raise ValueError(f"the compiled objective has {objective.K} variables; the {form} form has {n_x}")
        Hb = ca.MX.sym("H_axis", nc_axis, nc_axis)
        w = ca.MX.sym("w")
        J0 = ca.MX.sym("J0")
        x = ca.MX.sym("x", n_x)
        if form == "reduced":
            c0 = ca.MX.sym("c0", n_c)
            N = ca.MX.sym("N", n_c, n_x)
            c = c0 + ca.mtimes(N, x)
            params, g_con = [c0, ca.vec(N)], ca.MX(0, 1)
        else:
            A = ca.MX.sym("A", n_eq, n_c)
            b = ca.MX.sym("b", n_eq)
            c = x
            params, g_con = [ca.vec(A), b], ca.mtimes(A, c) - b
        if objective is None:
            params += [ca.vec(Hb), w, J0]
            snap = sum(ca.bilin(Hb, c[v * nc_axis:(v + 1) * nc_axis], c[v * nc_axis:(v + 1) * nc_axis]) for v in range(4))
            f = (snap + w * g(c)) / J0
        else:
            if form == "reduced":
                params = []  # c0 and N are the objective's (bound per set), and c = c0 + N z is formed in NumPy
            f = objective.function(x)
        opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": tol,
                          "acceptable_tol": 1e-4, "acceptable_iter": 3, "hessian_approximation": hessian},
                "print_time": False, "error_on_fail": False, "show_eval_warnings": False}
        single_threaded_blas()
        p = ca.vertcat(*params) if params else ca.MX(0, 1)
        self.solver = ca.nlpsol("drag_aware", "ipopt", {"x": x, "p": p, "f": f, "g": g_con}, opts)
        self.c_of = None if objective is not None and form == "reduced" else ca.Function("c_of", [x, p], [c])

    def _set_data(self, problem: PlanningProblem, i: int, weight: float, J0: float, nc_axis: int) -> np.ndarray:
        """Set i's parameter vector (and, with a compiled objective, point it at set i's data)."""
        if self.objective is not None:
            if self.form == "reduced":
                self.objective.bind(problem.c0[i], problem.N[i], problem.H[i], weight, J0)
                return np.zeros(0)
            self.objective.bind(np.zeros(problem.c0.shape[1]), np.eye(problem.c0.shape[1]), problem.H[i], weight, J0)
            return np.concatenate([problem.A[i].ravel(order="F"), problem.b[i]])
        Hb = problem.H[i, :nc_axis, :nc_axis].ravel(order="F")
        if self.form == "reduced":
            return np.concatenate([problem.c0[i], problem.N[i].ravel(order="F"), Hb, [weight, J0]])
        return np.concatenate([problem.A[i].ravel(order="F"), problem.b[i], Hb, [weight, J0]])

    def solve(self, problem: PlanningProblem, penalty, weight: float, C_start: np.ndarray | None = None):
        """Solve every set of the problem in turn from C_start (B, n_c; feasible; default min-snap).

        ``penalty`` (as trained) scales the objective by its min-snap value.
        Returns (C (B, n_c), info dict of arrays)."""
        B, nc_axis = problem.B, self.m * (self.degree + 1)
        C = np.empty_like(problem.c0)
        info = new_info(B)
        J0 = objective(problem, penalty, weight, problem.c0)[0]
        for i in range(B):
            p = self._set_data(problem, i, weight, J0[i], nc_axis)
            if self.form == "reduced":
                x0 = (np.zeros(problem.N.shape[2]) if C_start is None
                      else np.linalg.lstsq(problem.N[i], C_start[i] - problem.c0[i], rcond=None)[0])
                kw = {}
            else:
                x0 = problem.c0[i] if C_start is None else C_start[i]
                kw = {"lbg": 0, "ubg": 0}
            t0 = time.perf_counter()
            with deferred_interrupt():  # Ctrl-C: KeyboardInterrupt once this set's solve returns
                sol = self.solver(x0=x0, p=p, **kw)
            info["solve_time_s"][i] = time.perf_counter() - t0
            stats = self.solver.stats()
            x = np.array(sol["x"]).ravel()
            C[i] = problem.c0[i] + problem.N[i] @ x if self.c_of is None else np.array(self.c_of(x, p)).ravel()
            # the reduced form has no constraints: every iterate is a feasible plan, so one stopped at the
            # iteration limit is usable when it lowers the objective (finalize checks that)
            usable = stats["success"] or (self.form == "reduced" and stats.get("return_status") in USABLE_STOPS)
            info["success"][i] = bool(usable)
            info["iterations"][i] = int(stats.get("iter_count", 0))
            info["message"][i] = str(stats.get("return_status", ""))
        return C, info


@functools.lru_cache(maxsize=8)
def ipopt_planner(g: ca.Function | None, m: int, degree: int = 7, form: str = "reduced", hessian: str = "exact",
                  max_iter: int = 30, objective=None) -> IpoptPlanner:
    """The IPOPT planner for (g or a compiled objective, m, degree, form, hessian, max_iter), built on
    first use and reused (the last few configurations are kept)."""
    return IpoptPlanner(g, m, degree, form, hessian, max_iter, objective=objective)


def _compiled_objective(penalty, problem: PlanningProblem, form: str, smoothing):
    """The penalty's compiled objective on the form's variables, or None where it has none or it
    cannot be compiled here (no C compiler: IPOPT then works on CasADi's graph, with a warning)."""
    make = getattr(penalty, "subspace_objective", None)
    if make is None:
        return None
    try:
        return make(problem.N.shape[2] if form == "reduced" else problem.c0.shape[1], smoothing)
    except (RuntimeError, OSError) as exc:
        warnings.warn(f"IPOPT falls back to CasADi's graph of the penalty: {exc}", RuntimeWarning, stacklevel=3)
        return None


def solve_ipopt(problem: PlanningProblem, penalty, weight: float, options: IpoptOptions = IpoptOptions()):
    """The IPOPT planner (module doc). Returns (C (B, n_c), info dict of arrays); solve times include
    the PGD start."""
    compiled = _compiled_objective(penalty, problem, options.form, options.smoothing)
    g = None if compiled is not None else penalty.casadi_function(problem.durations, options.smoothing)
    solver = ipopt_planner(g, problem.m, problem.degree, options.form, options.hessian, options.max_iter, compiled)
    if options.start == "pgd":
        C_start, info_start = solve_pgd(problem, penalty, weight, PGDOptions())
        C_start = np.where(np.isfinite(C_start).all(axis=1)[:, None], C_start, problem.c0)
        t_start = info_start["solve_time_s"]
    else:
        C_start, t_start = problem.c0, np.zeros(problem.B)
    C, info = solver.solve(problem, penalty, weight, C_start)
    info["solve_time_s"] = info["solve_time_s"] + t_start
    if options.start == "pgd":
        J_start = objective(problem, penalty, weight, C_start)[0]
        finite = np.isfinite(C).all(axis=1)
        J = np.where(finite, objective(problem, penalty, weight, np.where(finite[:, None], C, C_start))[0], np.inf)
        keep = ~(info["success"] & (J < J_start))
        C[keep] = C_start[keep]
        info["success"] = info["success"] | keep
        info["message"] = np.where(keep, "IPOPT did not lower the objective below its PGD start; returned the start",
                                   info["message"]).astype(object)
    return C, info
