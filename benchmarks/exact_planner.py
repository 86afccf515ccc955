"""The exact planner's two optimisers side by side in one run: BFGS on the compiled flight gradient
(the default) and IPOPT on the flight function in CasADi's virtual machine (the first path).

Reports, on fresh test sets (the paper's evaluation distribution, seed --seed):
* build: compiling the code from a cold cache (new, once per closed loop) / the flight function,
  its gradient and the IPOPT solver for one set's durations (old, again for every new set);
* value and gradient of one flight (median over sets, one core);
* plan time, one plan at a time on one core (the process pinned to one CPU), after warm-up:
  median and 90th percentile over the first --n sets, with trial points / iterations per plan;
* batched throughput on 2 cores: all --n sets in one BFGS call (2 threads) / the old path in 2
  worker processes;
* quality on --quality-n sets: exact / min-snap position-error ratio (noiseless flights in our
  simulator, the safety rule applied), and the share of sets where the new path's true objective
  is at least as low as the old path's.

Writes results.json, table.md and times.png into --out; prints the table.

    .venv/bin/python benchmarks/planner.py --exact [--n 50] [--quality-n 200] [--seed 5151]
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from dragaware import planners as pl
from dragaware import plotstyle
from dragaware.experiments.paper_setup import evaluation_sets
from dragaware.io import save_figure
from dragaware.planners import EXACT_DEFAULT_WEIGHT
from dragaware.planners.verdict import fly_noiseless
from dragaware.processes import process_pool
from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP

LOOP = PAPER_CLOSED_LOOP
WEIGHT = EXACT_DEFAULT_WEIGHT
OPTIONS = {"new (bfgs, compiled)": pl.ExactOptions("bfgs"), "old (ipopt, CasADi VM)": pl.ExactOptions("ipopt")}


def _plan(problem, optimizer: str):
    """(C (B, n_c), statuses, info) of the exact planner with the safety rule applied."""
    penalty = pl.ExactPenalty(LOOP, 0.0)
    C, info = pl.solve_exact(problem, penalty, WEIGHT, pl.ExactOptions(optimizer))
    C, statuses = pl.finalize(problem, penalty, WEIGHT, C, info)
    return C, statuses, info


def _old_plan_one(points, yaw, durations):
    """One set with the old path (a pure function, for the worker processes)."""
    problem = pl.planning_problem(points[None], yaw[None], durations[None])
    C, st, info = _plan(problem, "ipopt")
    return C[0], st[0]["objective"]


def _median_time(fn, repeat: int = 20) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _compile_times(problem) -> dict:
    from dragaware.sim.adjoint import FlightGradients
    from dragaware.sim.sensitivity import FlightSensitivities

    out = {}
    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("DRAGAWARE_CACHE")
        os.environ["DRAGAWARE_CACHE"] = cache
        try:
            t0 = time.perf_counter()
            FlightGradients(LOOP)
            FlightSensitivities(LOOP)
            out["new_compile_cold_cache_s"] = time.perf_counter() - t0
        finally:
            if old is None:
                del os.environ["DRAGAWARE_CACHE"]
            else:
                os.environ["DRAGAWARE_CACHE"] = old
    d = problem.durations[0] * 1.000001  # durations not seen yet: nothing cached
    t0 = time.perf_counter()
    f = pl.flight_function(LOOP, d)
    c = ca.MX.sym("c", problem.c0.shape[1])
    ca.Function("g", [c], [ca.gradient(f(c)[0][0], c)])  # built for its time, as the old path built it
    z = ca.MX.sym("z", problem.N.shape[2])
    ca.nlpsol("s", "ipopt", {"x": z, "f": f(ca.DM(problem.c0[0]) + ca.DM(problem.N[0]) @ z)[0][0]},
              {"ipopt": {"print_level": 0, "sb": "yes", "hessian_approximation": "limited-memory"}, "print_time": False})
    out["old_build_per_set_s"] = time.perf_counter() - t0
    return out


def _evaluation_times(problem, k: int = 10) -> dict:
    from dragaware.sim.adjoint import flight_gradients
    from dragaware.sim.sensitivity import flight_sensitivities

    grads, sens = flight_gradients(LOOP), flight_sensitivities(LOOP)
    rows = {"old value": [], "old gradient": [], "new value (simulator)": [], "new value and gradient (reverse mode)": [],
            "new Gauss-Newton matrix (16 forward directions)": []}
    for i in range(k):
        p = problem.take([i])
        f = pl.flight_function(LOOP, p.durations[0])
        c = ca.MX.sym("c", p.c0.shape[1])
        g = ca.Function("g", [c], [ca.gradient(f(c)[0][0], c)])
        rows["old value"].append(_median_time(lambda: f(p.c0[0]), 5))
        rows["old gradient"].append(_median_time(lambda: g(p.c0[0]), 5))
        rows["new value (simulator)"].append(_median_time(lambda: fly_noiseless(p.c0, p.durations, LOOP, 0.0)))
        rows["new value and gradient (reverse mode)"].append(_median_time(lambda: grads(p.c0, p.durations, 0.0, threads=1)))
        rows["new Gauss-Newton matrix (16 forward directions)"].append(
            _median_time(lambda: sens(p.c0, p.durations, p.N, 0.0, threads=1)))
    return {f"{k} ms": 1e3 * float(np.median(v)) for k, v in rows.items()}


def run(n: int = 50, quality_n: int = 200, seed: int = 5151, out="out/benchmarks/exact_planner") -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    N = max(n, quality_n)
    pts, yaw, d = evaluation_sets(N, seed)
    problem = pl.planning_problem(pts, yaw, d)
    res = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}", "seed": seed,
           "weight": WEIGHT, "n_timing": n, "n_quality": quality_n}
    res["compile"] = _compile_times(problem)
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})  # one core: the process cannot use another
    try:
        res["one flight, one core"] = _evaluation_times(problem, min(10, N))
        timing = {}
        for name, options in OPTIONS.items():
            _plan(problem.take([0]), options.optimizer)  # warm-up: code loaded, functions built
            times, its = [], []
            for i in range(n):
                t0 = time.perf_counter()
                _, st, info = _plan(problem.take([i]), options.optimizer)
                times.append(time.perf_counter() - t0)
                its.append(int(info["iterations"][0]))
            timing[name] = {"median_s": float(np.median(times)), "p90_s": float(np.quantile(times, 0.9)),
                            "max_s": float(np.max(times)), "median_iterations": float(np.median(its)),
                            "p90_iterations": float(np.quantile(its, 0.9)), "times": times}
    finally:
        os.sched_setaffinity(0, set(cpus))
    res["plan time, one plan at a time, one core"] = {k: {kk: vv for kk, vv in v.items() if kk != "times"}
                                                      for k, v in timing.items()}
    sets = problem.take(np.arange(n))
    t0 = time.perf_counter()
    _plan(sets, "bfgs")
    new_rate = n / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    with process_pool(2) as pool:
        old_all = list(pool.map(_old_plan_one, pts, yaw, d))
    old_rate = N / (time.perf_counter() - t0)  # includes starting the 2 workers
    res["batched, 2 cores, plans/s"] = {"new (one call, 2 threads)": new_rate, "old (2 worker processes)": old_rate}

    C_new, st_new, _ = _plan(problem.take(np.arange(quality_n)), "bfgs")
    C_old = np.stack([c for c, _ in old_all[:quality_n]])
    J_new = np.array([s["objective"] for s in st_new])
    J_old = np.array([j for _, j in old_all[:quality_n]])
    q = problem.take(np.arange(quality_n))
    base = fly_noiseless(q.c0, q.durations, LOOP, 0.0).position_error
    ratio = {"new (bfgs, compiled)": fly_noiseless(C_new, q.durations, LOOP, 0.0).position_error / base,
             "old (ipopt, CasADi VM)": fly_noiseless(C_old, q.durations, LOOP, 0.0).position_error / base}
    res["quality"] = {name: {"median_position_error_ratio": float(np.median(r)), "max_position_error_ratio": float(r.max()),
                             "fraction_improved": float(np.mean(r < 1 - 1e-9))} for name, r in ratio.items()}
    res["quality"]["share of sets with new true objective <= old"] = float(np.mean(J_new <= J_old))
    res["quality"]["new / old true objective: min, median, max"] = [float(x) for x in np.quantile(J_new / J_old, [0, 0.5, 1])]

    lines = ["| | new (bfgs, compiled) | old (ipopt, CasADi VM) | new faster by |", "|---|---|---|---|"]
    tn, to = timing["new (bfgs, compiled)"], timing["old (ipopt, CasADi VM)"]
    for key, label in (("median_s", "plan time median, one core (s)"), ("p90_s", "plan time 90th percentile (s)")):
        lines.append(f"| {label} | {tn[key]:.4g} | {to[key]:.4g} | {to[key] / tn[key]:.3g}x |")
    lines.append(f"| trial points / iterations per plan, median | {tn['median_iterations']:.0f} | {to['median_iterations']:.0f} | |")
    lines.append(f"| batched plans/s on 2 cores | {new_rate:.1f} | {old_rate:.2f} | {new_rate / old_rate:.3g}x |")
    lines.append(f"| build (s) | {res['compile']['new_compile_cold_cache_s']:.3g} once per closed loop (gcc, cached) | "
                 f"{res['compile']['old_build_per_set_s']:.3g} per set (flight function, gradient, solver) | |")
    ev = res["one flight, one core"]
    lines.append(f"| one flight's value (ms) | {ev['new value (simulator) ms']:.3g} | {ev['old value ms']:.3g} | "
                 f"{ev['old value ms'] / ev['new value (simulator) ms']:.3g}x |")
    lines.append(f"| its gradient (ms) | {ev['new value and gradient (reverse mode) ms']:.3g} (with the value) | "
                 f"{ev['old gradient ms']:.3g} | {ev['old gradient ms'] / ev['new value and gradient (reverse mode) ms']:.3g}x |")
    lines.append(f"| Gauss-Newton matrix, once per plan (ms) | {ev['new Gauss-Newton matrix (16 forward directions) ms']:.3g} | | |")
    for key in ("median_position_error_ratio", "max_position_error_ratio", "fraction_improved"):
        a, b = res["quality"]["new (bfgs, compiled)"][key], res["quality"]["old (ipopt, CasADi VM)"][key]
        lines.append(f"| {key.replace('_', ' ')} ({quality_n} sets) | {a:.4g} | {b:.4g} | |")
    table = "\n".join(lines) + (f"\n\nNew true objective at most the old one's on "
                                f"{res['quality']['share of sets with new true objective <= old']:.1%} of {quality_n} sets "
                                f"(new / old: min, median, max = "
                                + ", ".join(f"{x:.5g}" for x in res["quality"]["new / old true objective: min, median, max"]) + ").\n")
    (out / "table.md").write_text(f"Machine: {res['machine']}; seed {seed}; w = {WEIGHT:g}\n\n" + table)
    (out / "results.json").write_text(json.dumps(res, indent=1))

    plotstyle.apply()
    fig, axes = plt.subplots(2, 1, figsize=(plotstyle.WIDTH_IN, 7))
    bins = np.logspace(np.log10(min(min(v["times"]) for v in timing.values()) * 0.8),
                       np.log10(max(max(v["times"]) for v in timing.values()) * 1.2), 30)
    for k, (name, v) in enumerate(timing.items()):
        axes[0].hist(v["times"], bins=bins, alpha=0.7, label=name, color=plotstyle.series(k))
    axes[0].set_xscale("log")
    axes[0].set_xlabel("plan time, one core (s)")
    axes[0].set_ylabel("keyframe sets")
    axes[0].set_title(f"Exact planner: time per plan ({n} sets)")
    axes[0].legend()
    rel = np.sort(J_new / J_old)
    axes[1].plot(np.arange(1, quality_n + 1) / quality_n, rel, ".", ms=3, color=plotstyle.series(0), label="a set")
    axes[1].axhline(1.0, color=plotstyle.INK, lw=0.8, label="equal")
    axes[1].set_xlabel("fraction of sets")
    axes[1].set_ylabel("true objective, new / old")
    axes[1].set_title(f"Plan quality, sorted ({quality_n} sets)")
    axes[1].legend()
    fig.tight_layout()
    save_figure(fig, out / "times.png", dpi=130)
    plt.close(fig)
    print(table)
    return res
