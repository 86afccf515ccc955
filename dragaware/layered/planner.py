"""Drag-aware planning: min_c  c'Hc + w g(c)  s.t.  A c = b, started at min-snap.

One problem definition (:class:`PlanningProblem`: H, A, b and min-snap c0 from the spline module,
g a CasADi function of the decision vector, the weight w) and two methods:

* :func:`solve_pgd`, projected gradient descent as the paper (jaxopt's ProjectedGradient): from c0,
  steps ``c <- c - t P grad J(c)`` with P the exact Euclidean projector onto the null space of A
  (precomputed per keyframe set from an SVD, in float64), and a final exact projection onto
  {A c = b} against rounding drift. Step-size rule: backtracking (Armijo, factor 0.5, at most 15
  halvings, sufficient decrease 1e-4 t |P grad|^2), each set's first trial step twice its last
  accepted one, starting from 1 / (2 lambda_max(P H P)). 30 iterations by default. Batched: all
  keyframe sets step together, each with its own step size.
* :class:`IpoptPlanner`, IPOPT through CasADi ``nlpsol``, built once per (g, segments, form,
  Hessian option) with the problem data as parameters and reused:
    - ``reduced``: 16 null-space variables z, c = c0 + N z, N an orthonormal null-space basis of A
      in each segment's normalised time (so z is well scaled);
    - ``full``: the 96 coefficients with the 80 equalities A c = b.
  The objective is divided by its min-snap value so IPOPT sees O(1) numbers.
  :func:`solve_ipopt` is the planner built on it: IPOPT on the same NLP with the network's ReLU
  smoothed (softplus, beta = ``IPOPT_SMOOTHING``; see ``learned/to_casadi.py``), started from the
  paper's PGD iterate (default) or from min-snap, and the true (unsmoothed) objective decides: a
  result that does not lower it below the start's returns the start.

Safety (:func:`finalize`): a solve that fails, returns non-finite numbers or does not lower the
objective below min-snap's returns min-snap with ``fallback`` true and a message.
This module never imports ``dragaware.learned``: g arrives as a ``casadi.Function``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import spline
from .minsnap import minsnap_coefficients

PGD_ITERATIONS = 30
IPOPT_FORMS = ("reduced", "full")
HESSIANS = ("exact", "limited-memory")
# Defaults chosen by measurement (benchmarks/planner.py, 50 test sets, bundled rho_bar = 0 model,
# w = 1000). On the ReLU network as trained IPOPT rarely meets its tolerance (its Hessian is zero almost
# everywhere) and ended up to 1.14x (limited-memory) or 1.78x (exact) above PGD's objective. With the
# ReLU smoothed (beta = 100) the exact Hessian converges in about 10 iterations; from min-snap it still
# lands in a worse local minimum than PGD on some sets (2 of 50 more than 1% above PGD), from PGD's
# iterate it never did (max 1.0006 on the true objective before the keep-the-better rule). The full
# form needs more than 30 iterations to become feasible and fell back to min-snap on every set.
IPOPT_FORM, IPOPT_HESSIAN, IPOPT_MAX_ITER = "reduced", "exact", 30
IPOPT_SMOOTHING = 100.0
IPOPT_STARTS = ("pgd", "minsnap")
IPOPT_START = "pgd"
USABLE_STOPS = ("Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small", "Solved_To_Acceptable_Level")


@dataclass
class PlanningProblem:
    """Data of B keyframe sets (leading axis B). Units: m, rad, s; c in ascending-power coefficients."""

    points: np.ndarray  # (B, m+1, 3)
    yaw: np.ndarray  # (B, m+1)
    durations: np.ndarray  # (B, m)
    degree: int
    H: np.ndarray  # (B, n_c, n_c) snap cost
    A: np.ndarray  # (B, n_eq, n_c)
    b: np.ndarray  # (B, n_eq)
    c0: np.ndarray  # (B, n_c) min-snap
    N: np.ndarray  # (B, n_c, n_free) null-space basis (orthonormal in normalised time)
    P: np.ndarray  # (B, n_c, n_c) Euclidean projector onto null(A)
    A_pinv: np.ndarray  # (B, n_c, n_eq) pseudo-inverse of A, for the exact projection onto A c = b

    @property
    def B(self) -> int:
        return self.c0.shape[0]

    @property
    def m(self) -> int:
        return self.durations.shape[1]

    def snap(self, c: np.ndarray) -> np.ndarray:
        return np.einsum("bi,bij,bj->b", c, self.H, c)


def planning_problem(points, yaw, durations, degree: int = 7) -> PlanningProblem:
    """Build the problem data for B keyframe sets (arrays with a leading batch axis)."""
    points, yaw, durations = (np.asarray(a, float) for a in (points, yaw, durations))
    C0 = minsnap_coefficients(points, yaw, durations, degree)
    c0 = spline.coefficients_to_vector(C0)
    A, b = spline.constraint_system(points, yaw, durations, degree)
    H = spline.snap_cost_matrix(durations, degree)
    # A is block-diagonal with one block per variable (shared durations): null spaces per block
    A_axis = spline.constraint_matrix_per_var(durations, degree)
    scale = spline.normalised_time_scale(durations, degree)
    n_eq = A_axis.shape[1]
    _, _, vt = np.linalg.svd(A_axis * scale[:, None, :])
    N_axis = scale[:, :, None] * np.swapaxes(vt[:, n_eq:], 1, 2)
    u, sv, vt = np.linalg.svd(A_axis)
    E_axis = np.swapaxes(vt[:, n_eq:], 1, 2)
    N = spline.block_diag_vars(N_axis)
    P = spline.block_diag_vars(E_axis @ np.swapaxes(E_axis, 1, 2))
    pinv_axis = np.swapaxes(vt[:, :n_eq], 1, 2) @ (np.swapaxes(u, 1, 2) / sv[:, :, None])
    A_pinv = spline.block_diag_vars(pinv_axis)
    return PlanningProblem(points, yaw, durations, degree, H, A, b, c0, N, P, A_pinv)


class _BatchedG:
    """g(c) and its gradient over a batch, through CasADi's evaluator (one mapped function per B)."""

    def __init__(self, g: ca.Function):
        c = ca.MX.sym("c", g.size1_in(0))
        value = g(c)
        self.f = ca.Function("g_and_grad", [c], [value, ca.gradient(value, c)])
        self.v = ca.Function("g_value", [c], [value])
        self._maps: dict = {}

    def _map(self, which: str, B: int):
        key = (which, B)
        if key not in self._maps:
            self._maps[key] = (self.f if which == "grad" else self.v).map(B)
        return self._maps[key]

    def value(self, C: np.ndarray) -> np.ndarray:
        return np.array(self._map("value", len(C))(C.T)).ravel()

    def value_and_grad(self, C: np.ndarray):
        v, g = self._map("grad", len(C))(C.T)
        return np.array(v).ravel(), np.array(g).T


class _CallableG:
    """g from a batched callable ``C (B, n) -> (values (B,), gradients (B, n))``."""

    def __init__(self, fn):
        self.fn = fn

    def value(self, C):
        return self.fn(C)[0]

    def value_and_grad(self, C):
        return self.fn(C)


def _is_batched_object(g) -> bool:
    return callable(getattr(g, "value", None)) and callable(getattr(g, "value_and_grad", None))


_G_CACHE: dict[int, tuple] = {}


def _batched(g) -> "_BatchedG | _CallableG":
    """A batched evaluator of g: a casadi.Function (mapped) or a batched value-and-gradient callable."""
    if not isinstance(g, ca.Function) and _is_batched_object(g):
        return g
    hit = _G_CACHE.get(id(g))
    if hit is None or hit[0] is not g:
        evaluator = _BatchedG(g) if isinstance(g, ca.Function) else (g if _is_batched_object(g) else _CallableG(g))
        hit = _G_CACHE[id(g)] = (g, evaluator)
    return hit[1]


def objective(problem: PlanningProblem, g, weight: float, C: np.ndarray):
    """(J, snap, g) for decision vectors C (B, n_c) of the B sets."""
    snap = problem.snap(C)
    gv = _batched(g).value(C)
    return snap + weight * gv, snap, gv


def solve_pgd(problem: PlanningProblem, g, weight: float = 1.0, iterations: int = PGD_ITERATIONS):
    """Projected gradient descent (see module doc). Returns (C (B, n_c), info dict of arrays).

    g: a casadi.Function of c; or (faster) an object with batched ``value(C) -> (B,)`` and
    ``value_and_grad(C) -> ((B,), (B, n))`` (a TrackingCostModel is one); or a callable returning both.
    """
    t0 = time.perf_counter()
    bg = _batched(g)
    C = problem.c0.copy()
    nc = problem.H.shape[1] // 4  # P and H are block-diagonal with 4 equal blocks
    Pa, Ha = problem.P[:, :nc, :nc], problem.H[:, :nc, :nc]
    lam = np.linalg.eigvalsh(Pa @ Ha @ Pa)[:, -1]
    step = 1.0 / (2.0 * np.maximum(lam, 1e-300))
    gv, gg = bg.value_and_grad(C)
    J = problem.snap(C) + weight * gv
    for _ in range(iterations):
        grad = 2.0 * np.einsum("bij,bj->bi", problem.H, C) + weight * gg
        d = -np.einsum("bij,bj->bi", problem.P, grad)
        dd = np.einsum("bi,bi->b", d, d)
        t = 2.0 * step
        accepted = np.zeros(problem.B, dtype=bool)
        C_new, J_new = C.copy(), J.copy()
        for _ls in range(15):
            trial = C + t[:, None] * d
            with np.errstate(over="ignore", invalid="ignore"):  # a trial step far out may overflow: rejected below
                Jt = problem.snap(trial) + weight * bg.value(trial)
            ok = ~accepted & np.isfinite(Jt) & (Jt <= J - 1e-4 * t * dd)
            C_new[ok], J_new[ok], step[ok] = trial[ok], Jt[ok], t[ok]
            accepted |= ok
            if accepted.all():
                break
            t = np.where(accepted, t, 0.5 * t)
        C, J = C_new, J_new
        gv, gg = bg.value_and_grad(C)
    C = C - np.einsum("bij,bj->bi", problem.A_pinv, np.einsum("bij,bj->bi", problem.A, C) - problem.b)
    elapsed = time.perf_counter() - t0
    return C, {"success": np.isfinite(C).all(axis=1), "iterations": np.full(problem.B, iterations),
               "solve_time_s": np.full(problem.B, elapsed / problem.B), "message": np.full(problem.B, "", dtype=object)}


class IpoptPlanner:
    """IPOPT on the drag-aware NLP, built once and reused for any keyframes of this segment count."""

    def __init__(self, g: ca.Function, m: int, degree: int = 7, form: str = IPOPT_FORM, hessian: str = IPOPT_HESSIAN,
                 max_iter: int = IPOPT_MAX_ITER, tol: float = 1e-6):
        if form not in IPOPT_FORMS:
            raise ValueError(f"form must be one of {IPOPT_FORMS}")
        if hessian not in HESSIANS:
            raise ValueError(f"hessian must be one of {HESSIANS}")
        nc_axis = m * (degree + 1)
        n_c = 4 * nc_axis
        n_eq = 4 * spline.n_constraints_per_var(m)
        self.form, self.m, self.degree = form, m, degree
        Hb = ca.MX.sym("H_axis", nc_axis, nc_axis)
        w = ca.MX.sym("w")
        J0 = ca.MX.sym("J0")
        if form == "reduced":
            c0 = ca.MX.sym("c0", n_c)
            N = ca.MX.sym("N", n_c, n_c - n_eq)
            z = ca.MX.sym("z", n_c - n_eq)
            c = c0 + ca.mtimes(N, z)
            x, params, g_con = z, [c0, ca.vec(N), ca.vec(Hb), w, J0], ca.MX(0, 1)
        else:
            A = ca.MX.sym("A", n_eq, n_c)
            b = ca.MX.sym("b", n_eq)
            c = ca.MX.sym("c", n_c)
            x, params, g_con = c, [ca.vec(A), b, ca.vec(Hb), w, J0], ca.mtimes(A, c) - b
        snap = sum(ca.bilin(Hb, c[v * nc_axis:(v + 1) * nc_axis], c[v * nc_axis:(v + 1) * nc_axis]) for v in range(4))
        f = (snap + w * g(c)) / J0
        opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": tol,
                          "acceptable_tol": 1e-4, "acceptable_iter": 3, "hessian_approximation": hessian},
                "print_time": False, "error_on_fail": False, "show_eval_warnings": False}
        self.solver = ca.nlpsol("drag_aware", "ipopt", {"x": x, "p": ca.vertcat(*params), "f": f, "g": g_con}, opts)
        self.c_of = ca.Function("c_of", [x, ca.vertcat(*params)], [c])

    def solve(self, problem: PlanningProblem, g, weight: float, C_start: np.ndarray | None = None):
        """Solve every set of the problem in turn from C_start (B, n_c; feasible; default min-snap).

        g (the model or its function) scales the objective by its min-snap value.
        Returns (C (B, n_c), info dict of arrays)."""
        B, nc_axis = problem.B, self.m * (self.degree + 1)
        C = np.empty_like(problem.c0)
        info = {"success": np.zeros(B, bool), "iterations": np.zeros(B, int), "solve_time_s": np.zeros(B),
                "message": np.empty(B, dtype=object)}
        J0 = objective(problem, g, weight, problem.c0)[0]
        for i in range(B):
            Hb = problem.H[i, :nc_axis, :nc_axis]
            if self.form == "reduced":
                p = np.concatenate([problem.c0[i], problem.N[i].ravel(order="F"), Hb.ravel(order="F"), [weight, J0[i]]])
                x0 = (np.zeros(problem.N.shape[2]) if C_start is None
                      else np.linalg.lstsq(problem.N[i], C_start[i] - problem.c0[i], rcond=None)[0])
                kw = {}
            else:
                p = np.concatenate([problem.A[i].ravel(order="F"), problem.b[i], Hb.ravel(order="F"), [weight, J0[i]]])
                x0 = problem.c0[i] if C_start is None else C_start[i]
                kw = {"lbg": 0, "ubg": 0}
            t0 = time.perf_counter()
            sol = self.solver(x0=x0, p=p, **kw)
            info["solve_time_s"][i] = time.perf_counter() - t0
            stats = self.solver.stats()
            C[i] = np.array(self.c_of(sol["x"], p)).ravel()
            # the reduced form has no constraints: every iterate is a feasible plan, so one stopped at the
            # iteration limit is usable when it lowers the objective (finalize checks that)
            usable = stats["success"] or (self.form == "reduced" and stats.get("return_status") in USABLE_STOPS)
            info["success"][i] = bool(usable)
            info["iterations"][i] = int(stats.get("iter_count", 0))
            info["message"][i] = str(stats.get("return_status", ""))
        return C, info


_IPOPT_CACHE: dict = {}


def ipopt_planner(g: ca.Function, m: int, degree: int = 7, form: str = IPOPT_FORM, hessian: str = IPOPT_HESSIAN,
                  max_iter: int = IPOPT_MAX_ITER) -> IpoptPlanner:
    """The IPOPT planner for (g, m, degree, form, hessian, max_iter), built on first use and then reused."""
    key = (id(g), m, degree, form, hessian, max_iter)
    hit = _IPOPT_CACHE.get(key)
    if hit is None or hit[0] is not g:
        hit = _IPOPT_CACHE[key] = (g, IpoptPlanner(g, m, degree, form, hessian, max_iter))
    return hit[1]


def solve_ipopt(problem: PlanningProblem, model, weight: float, solver: IpoptPlanner, start: str = IPOPT_START):
    """The IPOPT planner (module doc): ``solver`` built on the (smoothed) network, ``model`` the network
    as trained (batched value and gradient, e.g. a TrackingCostModel), which judges the result.

    start: ``pgd`` (the paper's 30 PGD iterations from min-snap, then IPOPT) or ``minsnap``.
    Returns (C (B, n_c), info dict of arrays); solve times include the PGD start.
    """
    if start not in IPOPT_STARTS:
        raise ValueError(f"start must be one of {IPOPT_STARTS}")
    if start == "pgd":
        C_start, info_start = solve_pgd(problem, model, weight)
        C_start = np.where(np.isfinite(C_start).all(axis=1)[:, None], C_start, problem.c0)
        t_start = info_start["solve_time_s"]
    else:
        C_start, t_start = problem.c0, np.zeros(problem.B)
    C, info = solver.solve(problem, model, weight, C_start)
    info["solve_time_s"] = info["solve_time_s"] + t_start
    if start == "pgd":
        J_start = objective(problem, model, weight, C_start)[0]
        finite = np.isfinite(C).all(axis=1)
        J = np.full(problem.B, np.inf)
        if finite.any():
            J[finite] = objective(problem, model, weight, C[finite])[0]
        keep = ~(info["success"] & (J < J_start))
        C[keep] = C_start[keep]
        info["success"] = info["success"] | keep
        info["message"] = np.where(keep, "IPOPT did not lower the objective below its PGD start; returned the start",
                                   info["message"]).astype(object)
    return C, info


def finalize(problem: PlanningProblem, g, weight: float, C: np.ndarray, info: dict):
    """Apply the safety rules; returns (C, status list of dicts) with min-snap where a solve did not help."""
    J0, snap0, g0 = objective(problem, g, weight, problem.c0)
    finite = np.isfinite(C).all(axis=1)
    Cs = np.where(finite[:, None], C, problem.c0)
    J, snap, gv = objective(problem, g, weight, Cs)
    residual = np.abs(np.einsum("bij,bj->bi", problem.A, Cs) - problem.b).max(axis=1)
    scale = np.abs(problem.b).max(axis=1) + 1.0
    out_C, statuses = Cs.copy(), []
    for i in range(problem.B):
        reason = ""
        if not finite[i]:
            reason = "the solver returned non-finite numbers"
        elif not info["success"][i]:
            reason = f"the solver failed ({info['message'][i] or 'no convergence'})"
        elif not np.isfinite(J[i]) or J[i] >= J0[i]:
            reason = "the solve did not lower the objective below min-snap's"
        elif residual[i] > 1e-7 * scale[i]:
            reason = "the solution left the constraint set A c = b"
        fallback = bool(reason)
        if fallback:
            out_C[i] = problem.c0[i]
        k = i if not fallback else None
        statuses.append({
            "success": not fallback, "fallback": fallback, "iterations": int(info["iterations"][i]),
            "solve_time_s": float(info["solve_time_s"][i]),
            "message": (reason + "; returned min-snap") if fallback else str(info["message"][i] or ""),
            "objective": float(J0[i] if fallback else J[k]), "snap": float(snap0[i] if fallback else snap[k]),
            "tracking_cost_predicted": float(g0[i] if fallback else gv[k]),
            "minsnap_objective": float(J0[i]),
        })
    return out_C, statuses
