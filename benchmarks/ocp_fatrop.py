"""The full OCP by IPOPT, as the project solves it, and by fatrop on a stage-wise form of the same
problem, side by side.

fatrop is an interior-point method for problems that have optimal-control structure: variables in stage
order (x_0, u_0, x_1, u_1, ..., x_N), each stage's constraints and Hessian block on its own
(x_k, u_k), and the stages joined only by x_{k+1} = f_k(x_k, u_k). Its linear algebra is a Riccati
recursion, linear in N. The project's full OCP (:mod:`dragaware.ocp.layered`) does not have this
structure as written, because its snap term joins three grid points. The stage-wise form here
carries what joins them as stage states:

    x_k = (X_k, r_k, a_{k-1})     the vehicle's scaled state (17), the reference r_k (10), and the
                                  previous point's acceleration (3)
    u_k = (U_k, r_{k+1})          the scaled rotor commands (4), and the next point's reference (10)
    x_{k+1} = (F(X_k, U_k, h_k), r_{k+1}, a_k)

The stage cost at k then holds the snap at point k, the yaw rate and the effort of interval k. Stage
k's constraint is the tie r_k = y(X_k), with the same rows, wrap and weights as the project's lifted
full OCP. The start state, the keyframes and the rest conditions are bounds. It is the same problem:
the same objective, the same feasible set, and the same start as the project's solve (the exact
planner's plan flown).

Rows per set, in one process one after the other: the project's solve (IPOPT, its adaptive barrier),
the same with IPOPT's monotone barrier (fatrop's kind, which separates the barrier's effect from the
solver's), IPOPT on the stage-wise form (the formulation's effect), and fatrop on it. Each row gives
iterations, wall time (s), the objective relative to the project's, and the largest defects against
RotorPy. The solves are at ``--substeps`` RK4 sub-steps, cold, one stage: the coarse stage of the
project's coarse-to-fine solve, which takes most of its iterations. Run it on a quiet machine.

    .venv/bin/python benchmarks/ocp_fatrop.py [--sets example,0,1] [--substeps 2]
    .venv/bin/python benchmarks/ocp_fatrop.py --quick      # the short example keyframes, seconds
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np

from dragaware import dynamics, spline
from dragaware.experiments.toolkit import markdown_table
from dragaware.geometry import wrap_angle
from dragaware.keyframes import validate_keyframes
from dragaware.ocp.compiled import grid_point, interval_step
from dragaware.ocp.defects import rotorpy_defects
from dragaware.ocp.grid import keyframe_grid
from dragaware.ocp.layered import _start, solve_layered, tie_scale, wrapped_difference
from dragaware.ocp.objective import effort_term
from dragaware.ocp.transcription import IPOPT_OPTIONS, THREADS, state_bounds, state_scale
from dragaware.vehicle import CRAZYFLIE_PAPER

NX, NR, NA, NU = dynamics.N_STATE, 10, 3, 4  # vehicle state, reference, previous acceleration, commands
N_STATE, N_CONTROL = NX + NR + NA, NU + NR
SHORT = Path(__file__).resolve().parents[1] / "examples" / "short_keyframes.json"


def stagewise_full_ocp(vehicle, grid, points, yaw0, substeps: int) -> dict:
    """The full OCP in stage order (module doc): ``w``, ``f`` (the objective), ``g`` (= 0), bounds and
    fatrop's dimensions per stage."""
    N, h = grid.N, grid.h
    xs, us = state_scale(vehicle), float(vehicle.rotor_speed_max)
    x = [ca.MX.sym(f"x{k}", N_STATE) for k in range(N + 1)]
    u = [ca.MX.sym(f"u{k}", N_CONTROL) for k in range(N)]
    Xs = ca.horzcat(*[xk[:NX] for xk in x])
    R = ca.horzcat(*[xk[NX:NX + NR] for xk in x])
    A_prev = ca.horzcat(*[xk[NX + NR:] for xk in x])
    U = us * ca.horzcat(*[uk[:NU] for uk in u])
    R_next = ca.horzcat(*[uk[NU:] for uk in u])
    X = ca.repmat(ca.DM(xs), 1, N + 1) * Xs
    X_next = interval_step(vehicle, substeps).map(N, "thread", THREADS)(X[:, :N], U, ca.DM(h).T)
    a, yaw = grid_point(vehicle).map(N + 1, "thread", THREADS)(X)
    tie = ca.DM(tie_scale(N)) * wrapped_difference(R, ca.vertcat(X[dynamics.P, :], X[dynamics.V, :], a, yaw))

    g = []
    for k in range(N):
        g += [x[k + 1][:NX] - X_next[:, k] / ca.DM(xs), x[k + 1][NX:NX + NR] - R_next[:, k],
              x[k + 1][NX + NR:] - R[6:9, k]]
        g.append(tie[9, 0] if k == 0 else tie[:, k])  # at t_0 the start state fixes p, v and a
    g.append(tie[:, N])

    acc, k = R[6:9, :], np.arange(1, N)
    jerk_in = (acc[:, 1:N] - A_prev[:, 1:N]) * ca.repmat(ca.DM(1 / h[k - 1]).T, 3, 1)
    jerk_out = (R_next[6:9, 1:N] - acc[:, 1:N]) * ca.repmat(ca.DM(1 / h[k]).T, 3, 1)
    mid = 0.5 * (h[k] + h[k - 1])
    snap = (jerk_out - jerk_in) * ca.repmat(ca.DM(1 / mid).T, 3, 1)
    yaw_rate = wrap_angle(R_next[9, :] - R[9, :N]) * ca.DM(1 / h).T
    f = ca.sum2(ca.sum1(snap**2) * ca.DM(mid).T) + ca.sum2(yaw_rate**2 * ca.DM(h).T) + effort_term(vehicle, U)

    lo, hi = state_bounds(vehicle)
    keyframe_at = {int(i): j for j, i in enumerate(grid.keyframe_index)}
    x0 = dynamics.hover_state(vehicle, points[0], yaw0)
    lbw, ubw = [], []
    for k in range(N + 1):
        lx = np.concatenate([lo / xs, np.full(NR + NA, -np.inf)])
        ux = np.concatenate([hi / xs, np.full(NR + NA, np.inf)])
        if k == 0:
            lx[:NX] = ux[:NX] = x0 / xs
            lx[NX + NR:] = ux[NX + NR:] = 0.0  # no acceleration before the start
        if k in keyframe_at:
            lx[NX:NX + 3] = ux[NX:NX + 3] = points[keyframe_at[k]]
        if k in (0, N):
            lx[NX + 3:NX + 9] = ux[NX + 3:NX + 9] = 0.0  # v = a = 0 at both ends
        lbw.append(lx)
        ubw.append(ux)
        if k < N:
            lbw.append(np.concatenate([np.full(NU, vehicle.rotor_speed_min / us), np.full(NR, -np.inf)]))
            ubw.append(np.concatenate([np.full(NU, vehicle.rotor_speed_max / us), np.full(NR, np.inf)]))
    w = ca.vertcat(*[v for k in range(N) for v in (x[k], u[k])], x[N])
    return {"w": w, "f": f, "g": ca.vertcat(*g), "lbw": np.concatenate(lbw), "ubw": np.concatenate(ubw),
            "N": N, "nx": [N_STATE] * (N + 1), "nu": [N_CONTROL] * N + [0], "ng": [1] + [10] * N,
            "x_scale": xs, "u_scale": us}


def pack(problem: dict, X: np.ndarray, U: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The stage-ordered vector of states X (17, N+1), commands U (4, N) and reference R (10, N+1)."""
    N, xs, us = problem["N"], problem["x_scale"], problem["u_scale"]
    parts = []
    for k in range(N + 1):
        parts += [X[:, k] / xs, R[:, k], R[6:9, k - 1] if k else np.zeros(NA)]
        if k < N:
            parts += [U[:, k] / us, R[:, k + 1]]
    return np.concatenate(parts)


def unpack(problem: dict, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X (17, N+1), U (4, N)) in physical units from the stage-ordered vector."""
    N, stride = problem["N"], N_STATE + N_CONTROL
    X = np.stack([w[k * stride:k * stride + NX] for k in range(N + 1)], axis=1) * problem["x_scale"][:, None]
    U = np.stack([w[k * stride + N_STATE:k * stride + N_STATE + NU] for k in range(N)], axis=1) * problem["u_scale"]
    return X, U


def solve_stagewise(points, yaw, solver: str, substeps: int, max_iter: int = 3000) -> dict:
    """The stage-wise full OCP by ``ipopt`` (the project's options) or ``fatrop``, from the project's start."""
    vehicle = CRAZYFLIE_PAPER
    kf = validate_keyframes(points, yaw, 2.0)
    d = spline.time_allocation(kf.points, kf.v_avg)
    grid = keyframe_grid(d)
    problem = stagewise_full_ocp(vehicle, grid, kf.points, kf.yaw[0], substeps)
    X0, U0, R0, _ = _start(None, "exact", vehicle, grid, kf, d, "se3", substeps, False, True)
    w0 = pack(problem, X0, U0, R0)
    scale = max(float(ca.Function("f", [problem["w"]], [problem["f"]])(w0)), 1.0)
    nlp = {"x": problem["w"], "f": problem["f"] / scale, "g": problem["g"]}
    if solver == "fatrop":
        opts = {"structure_detection": "manual", "N": problem["N"], "nx": problem["nx"], "nu": problem["nu"],
                "ng": problem["ng"], "print_time": False, "fatrop": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6}}
    else:
        opts = {"print_time": False, "ipopt": dict(IPOPT_OPTIONS, max_iter=max_iter, print_level=0, sb="yes")}
    nlpsol = ca.nlpsol("stagewise", solver, nlp, opts)
    t0 = time.perf_counter()
    result = nlpsol(x0=w0, lbx=problem["lbw"], ubx=problem["ubw"], lbg=0, ubg=0)
    elapsed = time.perf_counter() - t0
    stats = nlpsol.stats()
    X, U = unpack(problem, np.asarray(result["x"]).ravel())
    return {"iterations": int(stats.get("iter_count", -1)), "solve_time_s": elapsed,
            "objective": float(result["f"]) * scale, "status": str(stats.get("return_status", "")),
            "success": bool(stats.get("success", False)), "X": X, "U": U, "grid": grid}


def solve_project(points, yaw, substeps: int, ipopt_options: dict | None = None) -> dict:
    s = solve_layered(points, yaw, "full", substeps=substeps, ipopt_options=ipopt_options)
    return {"iterations": s.status["iterations"], "solve_time_s": s.status["solve_time_s"],
            "objective": s.objective["value"], "status": s.status["message"], "success": s.status["success"],
            "X": s.X, "U": s.U, "grid": s.grid}


def sets(names: list[str]) -> dict:
    from dragaware.experiments.ground_truth import keyframe_sets

    if names == ["short"]:
        kf = json.loads(SHORT.read_text())
        return {"short": (np.asarray(kf["points"], float), np.asarray(kf["yaw"], float))}
    available = {name: (p, y) for name, p, y in keyframe_sets(10, 3000)}
    unknown = [n for n in names if n not in available]
    if unknown:
        raise SystemExit(f"unknown sets {unknown}; choose from {list(available)} or short")
    return {n: available[n] for n in names}


def main(names: list[str], substeps: int, defect_every: int) -> list[dict]:
    header = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
              "python": platform.python_version(), "casadi": ca.__version__, "substeps": substeps, "threads": THREADS}
    print(json.dumps(header), flush=True)
    rows, fatrop_ratio = [], []
    for name, (points, yaw) in sets(names).items():
        runs = {"project (IPOPT)": solve_project(points, yaw, substeps),
                "project, IPOPT monotone": solve_project(points, yaw, substeps, {"mu_strategy": "monotone"}),
                "stage-wise, IPOPT": solve_stagewise(points, yaw, "ipopt", substeps),
                "stage-wise, fatrop": solve_stagewise(points, yaw, "fatrop", substeps)}
        reference = runs["project (IPOPT)"]["objective"]
        fatrop_ratio.append(round(runs["stage-wise, fatrop"]["solve_time_s"] / runs["project (IPOPT)"]["solve_time_s"], 3))
        for label, r in runs.items():
            defects = rotorpy_defects(SimpleNamespace(X=r["X"], U=r["U"], grid=r["grid"]), every=defect_every)
            row = {"set": name, "solve": label, "success": r["success"], "status": r["status"],
                   "iterations": r["iterations"], "solve_time_s": round(r["solve_time_s"], 2),
                   "objective": r["objective"], "objective_vs_project": r["objective"] / reference - 1.0,
                   "defects": defects}
            print(json.dumps(row), flush=True)
            rows.append(row)
    print("\n" + markdown_table([
        {"set": r["set"], "solve": r["solve"] + ("" if r["success"] else f" ({r['status']})"), "iterations": r["iterations"],
         "time (s)": f"{r['solve_time_s']:.1f}", "objective vs the project's": f"{r['objective_vs_project']:+.2e}",
         "defect p (m)": f"{r['defects']['position_m']:.1e}", "defect v (m/s)": f"{r['defects']['velocity_m_s']:.1e}"}
        for r in rows]))
    print(json.dumps({"sets": len(fatrop_ratio), "fatrop_time_over_project": fatrop_ratio}))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", default="example,0,1", help="comma-separated: example, 0 .. 9 (the OCP comparison's), or short")
    ap.add_argument("--substeps", type=int, default=2, help="RK4 sub-steps per interval (2: the coarse stage)")
    ap.add_argument("--defect-every", type=int, default=1, help="check every n-th interval against RotorPy")
    ap.add_argument("--quick", action="store_true", help="the short example keyframes, every 10th interval checked")
    args = ap.parse_args()
    if args.quick:
        main(["short"], args.substeps, 10)
    else:
        main(args.sets.split(","), args.substeps, args.defect_every)
