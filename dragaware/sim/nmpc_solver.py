"""The NMPC's numeric solver: Gauss-Newton SQP on the multiple-shooting problem, QPs by HPIPM.

The problem is written in :mod:`dragaware.control.nmpc`. Its cost is a sum of squared residuals, so
the Gauss-Newton Hessian J'J needs first derivatives only, and it is block diagonal in stage order
(X_0, U_0, X_1, ..., X_N) like the dynamics' Jacobian: exactly the structure HPIPM's Riccati
recursion solves (CasADi's ``hpipm`` conic, in the wheel). One function, generated as C and
compiled once per machine (:func:`dragaware.sim.backends.compiled_path`), evaluates every stage's
interval map, its Jacobian and its Hessian and gradient blocks (one stage function mapped over the
horizon) and assembles the QP; CasADi's evaluator runs the same function where there is no compiler.

A control step (:meth:`NMPCRun.command`): the QP in the step dw from the current iterate w, with
X_0 fixed to the measured state and the rotor commands boxed to the motors' range, solved once
(``rti``: the real-time iteration) or until the step is below 1e-6 (``sqp``); U_0 is the command.
``fatrop`` instead solves the problem to convergence with fatrop (the comparison of
``benchmarks/nmpc.py``).
Between steps the iterate is shifted by one control period along the horizon (linear interpolation
of the stage values, the last stage held), the usual warm start.
"""

from __future__ import annotations

import functools
import warnings

import casadi as ca
import numpy as np

from ..control.nmpc import (N_PREVIEW, NMPC, ROTOR_SCALE, hover_feedforward, horizon_times, prediction_step,
                            stage_residual)
from .. import spline
from ..dynamics import N_STATE
from ..vehicle import Vehicle
from .backends import compiled_path, generated_source

NU = 4
CFLAGS = ["-O2", "-march=native", "-fPIC", "-shared", "-fno-math-errno"]
SQP_TOLERANCE = 1e-6  # solver units (m, m/s, krad/s)
# "speed_abs": HPIPM's fastest mode (it skips the residuals' stopping test); the same flights as "speed"
# to four digits, in benchmarks/README.md
HPIPM_OPTIONS = {"iter_max": 50, "mode": "speed_abs", "warm_start": False}


def qp_data_function(nmpc: NMPC, vehicle: Vehicle) -> ca.Function:
    """``nmpc_qp(w, p) -> (H, g, A, b)``: the Gauss-Newton QP at iterate w (module doc); b = X_{i+1} -
    F(X_i, U_i), so A dw = b linearises the dynamics."""
    N, nx = nmpc.horizon, N_STATE
    nz = nx + NU
    F = prediction_step(nmpc, vehicle)
    x, u, ref = ca.SX.sym("x", nx), ca.SX.sym("u", NU), ca.SX.sym("ref", N_PREVIEW)
    z = ca.vertcat(x, u)
    x_next = F(x, u)
    r = stage_residual(nmpc, x, u, ref)
    Jr = ca.jacobian(r, z)
    stage = ca.Function("nmpc_stage", [x, u, ref],
                        [x_next, ca.densify(ca.jacobian(x_next, z)), ca.densify(Jr.T @ Jr), Jr.T @ r])
    rN = stage_residual(nmpc, x, None, ref, terminal=True)
    JN = ca.jacobian(rN, x)
    terminal = ca.Function("nmpc_terminal", [x, ref], [ca.densify(JN.T @ JN), JN.T @ rN])

    nw = N * nz + nx
    w, p = ca.MX.sym("w", nw), ca.MX.sym("p", nx + (N + 1) * N_PREVIEW)
    Z = ca.reshape(w[:N * nz], nz, N)
    X, U, XN = Z[:nx, :], Z[nx:, :], w[N * nz:]
    refs = ca.reshape(p[nx:], N_PREVIEW, N + 1)
    Xn, dF, Hs, gs = stage.map(N)(X, U, refs[:, :N])
    HN, gN = terminal(XN, refs[:, N])
    H = ca.diagcat(*ca.horzsplit(Hs, nz), HN)
    g = ca.vertcat(ca.vec(gs), gN)
    A_blocks = ca.diagcat(*ca.horzsplit(dF, nz))  # (N nx, N nz)
    shift = np.zeros((N * nx, nw))
    for i in range(N):
        shift[i * nx:(i + 1) * nx, (i + 1) * nz:(i + 1) * nz + nx] = -np.eye(nx)
    A = ca.horzcat(A_blocks, ca.MX(N * nx, nx)) + ca.DM(ca.sparsify(ca.DM(shift)))
    next_states = ca.vertcat(*[w[(i + 1) * nz:(i + 1) * nz + nx] for i in range(N)])
    b = next_states - ca.vec(Xn)
    return ca.Function("nmpc_qp", [w, p], [H, g, A, b], ["w", "p"], ["H", "g", "A", "b"])


def fatrop_solver(nmpc: NMPC, vehicle: Vehicle) -> ca.Function:
    """fatrop on the NMPC's problem (module doc) with the exact Hessian: X_0 = x and the gap-closing
    constraints X_{i+1} - F(X_i, U_i) = 0 in stage order, as its structure detection reads them."""
    from ..control.nmpc import multiple_shooting

    w, p, residual, defects = multiple_shooting(nmpc, vehicle)
    nx = N_STATE
    g = [w[0:nx] - p[0:nx]] + [-defects[i * nx:(i + 1) * nx] for i in range(nmpc.horizon)]
    g = ca.vertcat(*g)
    return ca.nlpsol("nmpc_fatrop", "fatrop", {"x": w, "p": p, "f": 0.5 * ca.sumsqr(residual), "g": g},
                     {"structure_detection": "auto", "expand": True, "equality": [True] * g.numel(), "print_time": False,
                      "fatrop": {"print_level": 0, "max_iter": nmpc.max_iterations, "tol": 1e-6, "mu_init": 1e-2}})


@functools.lru_cache(maxsize=8)
def nmpc_problem(nmpc: NMPC, vehicle: Vehicle, compiled: bool | str = "auto") -> "NMPCProblem":
    """The solver pieces for this NMPC and vehicle, built (and compiled) once per process."""
    return NMPCProblem(nmpc, vehicle, compiled)


class NMPCProblem:
    """The QP function (compiled where possible) and the HPIPM solver of one NMPC on one vehicle."""

    def __init__(self, nmpc: NMPC, vehicle: Vehicle, compiled: bool | str = "auto"):
        self.nmpc, self.vehicle = nmpc, vehicle
        N, nx = nmpc.horizon, N_STATE
        self.nz, self.nw = nx + NU, N * (nx + NU) + nx
        f = qp_data_function(nmpc, vehicle)
        self.compiled = False
        if compiled is not False:
            try:
                path = compiled_path(generated_source(f), "nmpc_qp", CFLAGS)
                f = ca.external("nmpc_qp", str(path))
                self.compiled = True
            except RuntimeError as err:
                if compiled is True:
                    raise
                warnings.warn(f"the NMPC is not compiled ({err}); using CasADi's evaluator, several times slower",
                              RuntimeWarning, stacklevel=3)
        self.qp_data = f
        self.qp = ca.conic("nmpc_hpipm", "hpipm", {"h": f.sparsity_out(0), "a": f.sparsity_out(2)},
                           {"N": N, "nx": [nx] * (N + 1), "nu": [NU] * N + [0], "ng": [0] * (N + 1),
                            "hpipm": dict(HPIPM_OPTIONS), "error_on_fail": False, "print_problem": False,
                            "print_time": False})
        self.lower = np.full(self.nw, -np.inf)
        self.upper = np.full(self.nw, np.inf)
        for i in range(N):
            sl = slice(i * self.nz + nx, (i + 1) * self.nz)
            self.lower[sl] = vehicle.rotor_speed_min / ROTOR_SCALE
            self.upper[sl] = vehicle.rotor_speed_max / ROTOR_SCALE
        self.offsets = horizon_times(nmpc)
        self._shifts: dict[float, np.ndarray] = {}
        self.nlp = fatrop_solver(nmpc, vehicle) if nmpc.solver == "fatrop" else None

    def shift_matrix(self, dt: float) -> np.ndarray:
        """M (N+1, N+1): the stage values at t_i + dt (held after the last) by linear interpolation, M @ X."""
        M = self._shifts.get(dt)
        if M is None:
            t = self.offsets
            M = np.zeros((len(t), len(t)))
            for i, tq in enumerate(np.minimum(t + dt, t[-1])):
                j = min(int(np.searchsorted(t, tq, side="right")) - 1, len(t) - 2)
                a = (tq - t[j]) / (t[j + 1] - t[j])
                M[i, j], M[i, j + 1] = 1.0 - a, a
            M = self._shifts[dt] = M
        return M

    def preview(self, p_ref, v_ref, a_ref, yaw_ref) -> np.ndarray:
        """Previewed points (..., N+1, N_PREVIEW) from the reference at the horizon's times."""
        ff = hover_feedforward(self.vehicle, a_ref)
        return np.concatenate([p_ref, v_ref, yaw_ref[..., None], np.repeat(ff[..., None], NU, axis=-1)], axis=-1)

    def spline_preview(self, C: np.ndarray, knots: np.ndarray, t) -> tuple[np.ndarray, list[np.ndarray]]:
        """The previews (K, N+1, N_PREVIEW) of a spline (coefficients C (m, 4, n+1), knot times (m+1,)
        s) at control times t (K,) s, each held after the spline's end like the reference, and the
        spline's values, rates and accelerations at those points ((K, N+1, 4) each)."""
        times = np.minimum(np.asarray(t, float), knots[-1])[:, None] + self.offsets[None, :]
        values = [v.reshape(times.shape + (4,)) for v in spline.evaluate_orders(C, knots, times.ravel(), (0, 1, 2))]
        p, v, a = (x[..., :3] for x in values)
        return self.preview(p, v, a, values[0][..., 3]), values

    def start(self, x0: np.ndarray, preview: np.ndarray) -> "NMPCRun":
        """A run from state x0 (17, SI) with the first preview (N+1, N_PREVIEW)."""
        return NMPCRun(self, x0, preview)


class NMPCRun:
    """One flight's solver state: the iterate w, warm-started from step to step (module doc)."""

    def __init__(self, problem: NMPCProblem, x0: np.ndarray, preview: np.ndarray):
        self.problem = problem
        nmpc, nx, nz = problem.nmpc, N_STATE, problem.nz
        xs = to_solver_units(x0)
        w = np.empty(problem.nw)
        for i in range(nmpc.horizon + 1):
            w[i * nz:i * nz + nx] = xs
        for i in range(nmpc.horizon):
            w[i * nz + nx:(i + 1) * nz] = np.clip(preview[i, 7:11], problem.lower[nx], problem.upper[nx])
        self.w = w
        self.qp_failures = 0
        self.iterations = 0

    def command(self, x: np.ndarray, preview: np.ndarray) -> np.ndarray:
        """Rotor speed command (4, rad/s) at state x (17, SI) with the reference previewed at the
        horizon's times (N+1, N_PREVIEW)."""
        pb = self.problem
        nx = N_STATE
        xs = to_solver_units(x)
        p = np.concatenate([xs, preview.ravel()])
        lower, upper = pb.lower - self.w, pb.upper - self.w
        if pb.nlp is not None:
            sol = pb.nlp(x0=self.w, p=p, lbx=pb.lower, ubx=pb.upper, lbg=0, ubg=0)
            stats = pb.nlp.stats()
            self.iterations += int(stats.get("iter_count", 0))
            self.qp_failures += 0 if stats.get("success") else 1
            w = np.asarray(sol["x"]).ravel()
            if np.isfinite(w).all():
                self.w = w
            return self.w[nx:nx + NU] * ROTOR_SCALE
        iterations = 1 if pb.nmpc.solver == "rti" else pb.nmpc.max_iterations
        for _ in range(iterations):
            lower[:nx] = upper[:nx] = xs - self.w[:nx]
            H, g, A, b = pb.qp_data(self.w, p)
            sol = pb.qp(h=H, g=g, a=A, lba=b, uba=b, lbx=lower, ubx=upper)
            dw = np.asarray(sol["x"]).ravel()
            self.iterations += 1
            if not pb.qp.stats()["success"]:
                self.qp_failures += 1
            if not np.isfinite(dw).all():
                break
            self.w += dw
            lower -= dw
            upper -= dw
            if np.abs(dw).max() < SQP_TOLERANCE:
                break
        return self.w[nx:nx + NU] * ROTOR_SCALE

    def predicted(self) -> tuple[np.ndarray, np.ndarray]:
        """The current iterate as (states (N+1, 17) SI, commands (N, 4) rad/s)."""
        nmpc, nx, nz = self.problem.nmpc, N_STATE, self.problem.nz
        N = nmpc.horizon
        Z = self.w[:N * nz].reshape(N, nz)
        X = np.vstack([Z[:, :nx], self.w[N * nz:]])
        return from_solver_units(X), Z[:, nx:] * ROTOR_SCALE

    def shift(self, dt: float) -> None:
        """Move the iterate dt seconds along the horizon (module doc)."""
        pb = self.problem
        N, nz = pb.nmpc.horizon, pb.nz
        stages = np.vstack([self.w[:N * nz].reshape(N, nz), np.concatenate([self.w[N * nz:], self.w[N * nz - NU:N * nz]])])
        moved = pb.shift_matrix(dt) @ stages  # (N+1, nz): the last stage's command held
        moved[:, 6:10] /= np.linalg.norm(moved[:, 6:10], axis=1, keepdims=True)
        self.w = np.concatenate([moved[:N].ravel(), moved[N, :N_STATE]])


def to_solver_units(x: np.ndarray) -> np.ndarray:
    xs = np.array(x, dtype=np.float64)
    xs[..., 13:17] /= ROTOR_SCALE
    return xs


def from_solver_units(xs: np.ndarray) -> np.ndarray:
    x = np.array(xs, dtype=np.float64)
    x[..., 13:17] *= ROTOR_SCALE
    return x

