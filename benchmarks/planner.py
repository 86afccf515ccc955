"""Time per plan through the public API (``da.plan`` one set at a time, ``da.plan_batch`` many), the
figures the README quotes; and, with ``--solvers``, the solvers themselves side by side.

Default: on unseen sets of the paper's test distribution and of the shifted one (2 m/s), each
planner configuration below plans every set one at a time through ``da.plan`` after a warm-up plan
(median and 90th percentile), then all sets in one ``da.plan_batch`` call (plans per second); each
figure also as a multiple of one noiseless flight of the plan (summaries only, as verification flies
them) timed in the same run, to compare across machines; and the median ratio of the plan's noiseless
position error to min-snap's, flown in the model's closed loop (the plan's quality). For the
one-at-a-time figures run it on one core (``DRAGAWARE_THREADS=1 taskset -c 0``); the batched ones
use every core the process may run on. Prints a table and, last, one JSON line.

    DRAGAWARE_THREADS=1 taskset -c 0 .venv/bin/python benchmarks/planner.py --skip-batch [--n 30] [--only pgd,exact]
    .venv/bin/python benchmarks/planner.py --batch-only [--n 30]        # batched, every core
    .venv/bin/python benchmarks/planner.py --quick

The solvers alone (IPOPT's forms and Hessian options, and the default on CasADi's graph of the
network instead of the compiled objective; PGD at 30 and 100 iterations, one plan at a time and
batched; the exact planner's default optimiser on the first --exact-n sets):

    .venv/bin/python benchmarks/planner.py --solvers [--model DIR] [--n 50] [--weight W]

The exact planner's two optimisers (``--exact``, see benchmarks/exact_planner.py):

    .venv/bin/python benchmarks/planner.py --exact [--n 50] [--quality-n 200] [--seed S]
"""

import argparse
import json
import os
import platform
import time

import numpy as np

from dragaware import planners as pl
from dragaware import spline
from dragaware.api import load_model
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.planners.ipopt import HESSIANS, IPOPT_FORMS, IPOPT_STARTS
from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP

API_CONFIGS = {  # name: da.plan keywords
    "minsnap": {"planner": "minsnap"},
    "pgd paper-recipe": {"planner": "pgd", "model": "paper:0"},  # the paper's recipe for the learned penalty
    "pgd": {"planner": "pgd"},  # the default: verified on the crazyflie set's corners
    "pgd unverified": {"planner": "pgd", "verify": False},
    "ipopt": {"planner": "ipopt"},
    "ipopt from-minsnap": {"planner": "ipopt", "start": "minsnap"},
    "exact": {"planner": "exact"},
    "exact thorough": {"planner": "exact", "optimizer": "bfgs-thorough"},  # BFGS alone from two starts, as before
}
DISTRIBUTIONS = {"paper": ({}, 6161), "shifted": ({"steps": "sphere", "spacing_m": (1.0, 3.0)}, 6262)}


def api_timings(n: int, only: list[str], single: bool = True, batch: bool = True) -> dict:
    """The through-the-API figures (module doc) for the configurations ``only``: ``single`` one plan
    at a time, ``batch`` all sets in one call (skipped where the code timed has no ``da.plan_batch``,
    an earlier checkout)."""
    import dragaware as da
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout

    out = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                       "threads": os.environ.get("DRAGAWARE_THREADS", "all")}, "sets": n, "configs": {}}
    loop = load_model(None).closed_loop()
    for dist, (kw, seed) in DISTRIBUTIONS.items():
        pts, yaw, _ = evaluation_sets(n + 1, seed, SamplerConfig.test_set(**kw))
        sets = [(pts[i], yaw[i]) for i in range(1, n + 1)]
        minsnap = [da.plan(p, y) for p, y in sets]
        fly = lambda plan: rollout(plan.coefficients, plan.durations, loop, None, (0.0,), SUMMARY_ONLY)  # noqa: E731
        fly(minsnap[0])
        base, flight = [], []
        for plan in minsnap:
            t0 = time.perf_counter()
            base.append(float(fly(plan).position_error[0]))
            flight.append(time.perf_counter() - t0)
        one_flight = float(np.median(flight))
        out[f"one_flight_ms/{dist}"] = round(one_flight * 1e3, 3)
        for name in only:
            kwargs = API_CONFIGS[name]
            da.plan(pts[0], yaw[0], **kwargs)  # warm-up: compiled code loaded, caches filled
            row = out["configs"][f"{name}/{dist}"] = {}
            if single:
                times, ratios = [], []
                for (p, y), b in zip(sets, base):
                    t0 = time.perf_counter()
                    plan = da.plan(p, y, **kwargs)
                    times.append(time.perf_counter() - t0)
                    ratios.append(float(fly(plan).position_error[0]) / b)
                med, p90 = float(np.median(times)), float(np.percentile(times, 90))
                row.update(median_ms=round(med * 1e3, 2), p90_ms=round(p90 * 1e3, 2), median_flights=round(med / one_flight, 1),
                           p90_flights=round(p90 / one_flight, 1), median_error_over_minsnap=round(float(np.median(ratios)), 4))
            if batch and hasattr(da, "plan_batch"):
                da.plan_batch(sets[:2], **kwargs)
                t0 = time.perf_counter()
                da.plan_batch(sets, **kwargs)
                row["batched_plans_per_s"] = round(n / (time.perf_counter() - t0), 1)
    return out


class GraphOnly:
    """The model as a penalty without its compiled objective: IPOPT then works on CasADi's graph."""

    def __init__(self, model):
        self.value, self.value_and_grad, self.casadi_function = model.value, model.value_and_grad, model.casadi_function


def print_table(out: dict) -> None:
    print("| planner / sets | median | p90 | median in flights | batched | median error / min-snap's |")
    print("| --- | --- | --- | --- | --- | --- |")
    for key, r in out["configs"].items():
        print(f"| {key} | {r.get('median_ms', '-')} ms | {r.get('p90_ms', '-')} ms | {r.get('median_flights', '-')} "
              f"| {r.get('batched_plans_per_s', '-')} plans/s | {r.get('median_error_over_minsnap', '-')} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=None)
    ap.add_argument("--n", type=int, default=None, help="keyframe sets (default 30 a distribution; --solvers 50)")
    ap.add_argument("--weight", type=float, default=pl.LEARNED_DEFAULT_WEIGHT)
    ap.add_argument("--ipopt-iterations", type=int, default=pl.IpoptOptions().max_iter)
    ap.add_argument("--exact-n", type=int, default=10, help="sets for the exact planner's row")
    ap.add_argument("--exact", action="store_true", help="only the exact planner: its two optimisers side by side")
    ap.add_argument("--quality-n", type=int, default=200, help="--exact: sets for the quality comparison")
    ap.add_argument("--seed", type=int, default=5151, help="--exact: seed of the test sets")
    ap.add_argument("--out", default="out/benchmarks/exact_planner", help="--exact: folder for the table and figure")
    ap.add_argument("--solvers", action="store_true", help="the solvers themselves, not the API")
    ap.add_argument("--only", default=",".join(API_CONFIGS), help=f"API configurations, of {', '.join(API_CONFIGS)}")
    ap.add_argument("--quick", action="store_true", help="2 sets a distribution (the test suite's size)")
    ap.add_argument("--skip-batch", action="store_true", help="one plan at a time only (for a run pinned to one core)")
    ap.add_argument("--batch-only", action="store_true", help="da.plan_batch only (for a run on every core)")
    args = ap.parse_args()
    if not args.solvers and not args.exact:
        only = [c.strip() for c in args.only.split(",") if c.strip()]
        unknown = [c for c in only if c not in API_CONFIGS]
        if unknown:
            ap.error(f"unknown configuration(s) {', '.join(unknown)}; use {', '.join(API_CONFIGS)}")
        out = api_timings(2 if args.quick else (30 if args.n is None else args.n), only, single=not args.batch_only,
                          batch=not args.skip_batch)
        print_table(out)
        print(json.dumps(out))
        return
    if args.exact:
        from exact_planner import run

        run(50 if args.n is None else args.n, args.quality_n, args.seed, args.out)
        return
    args.n = 50 if args.n is None else args.n
    model = load_model(args.model)
    kf = [sample_keyframes(SamplerConfig.test_set(), 4242, i) for i in range(args.n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    d = spline.time_allocation(pts, 2.0)
    problem = pl.planning_problem(pts, yaw, d)
    single = [pl.planning_problem(pts[i:i + 1], yaw[i:i + 1], d[i:i + 1]) for i in range(args.n)]
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores", "n_sets": args.n, "weight": args.weight,
           "model": ("bundled rho_bar = 0 model" if args.model is None else os.path.basename(os.path.normpath(args.model))), "median_s_per_plan": {}, "median_objective_over_minsnap": {},
           "fallback_fraction": {}}

    def record(name, times, C, info, prob=problem, judge=model):
        C, st = pl.finalize(prob, judge, args.weight, C, info)
        out["median_s_per_plan"][name] = float(np.median(times))
        out["median_objective_over_minsnap"][name] = float(np.median([s["objective"] / s["minsnap_objective"] for s in st]))
        out["fallback_fraction"][name] = float(np.mean([s["fallback"] for s in st]))
        return np.array([s["objective"] for s in st])

    objs = {}
    beta = 100.0
    variants = [(f"ipopt/{form}/{hess}/relu/from-minsnap", pl.IpoptOptions(form, hess, args.ipopt_iterations, "minsnap", None))
                for form in IPOPT_FORMS for hess in HESSIANS]
    variants += [(f"ipopt/reduced/{hess}/softplus{beta:g}/from-{start}",
                  pl.IpoptOptions("reduced", hess, args.ipopt_iterations, start, beta))
                 for start in IPOPT_STARTS for hess in HESSIANS]
    variants = [(name, options, model) for name, options in variants]
    # the default on CasADi's graph of the network (what IPOPT used before the compiled objective), side by side
    variants += [(f"ipopt/reduced/exact/softplus{beta:g}/from-{start}/casadi-graph",
                  pl.IpoptOptions("reduced", "exact", args.ipopt_iterations, start, beta), GraphOnly(model))
                 for start in IPOPT_STARTS]
    for name, options, penalty in variants:
        pl.solve_ipopt(single[0], penalty, args.weight, options)  # warm-up
        Cs, infos = [], []
        for p in single:  # one plan at a time, PGD start included
            C, info = pl.solve_ipopt(p, penalty, args.weight, options)
            Cs.append(C[0])
            infos.append(info)
        info = {k: np.concatenate([i[k] for i in infos]) for k in infos[0]}
        objs[name] = record(name, info["solve_time_s"], np.array(Cs), info)
    for iters in (30, 100):
        options = pl.PGDOptions(iters)
        pl.solve_pgd(single[0], model, args.weight, options)  # warm-up
        times, Cs = [], []
        for p in single:
            t0 = time.perf_counter()
            C, info = pl.solve_pgd(p, model, args.weight, options)
            times.append(time.perf_counter() - t0)
            Cs.append(C[0])
        info = {"success": np.ones(args.n, bool), "iterations": np.full(args.n, iters), "solve_time_s": np.array(times),
                "message": np.full(args.n, "", dtype=object)}
        objs[f"pgd{iters}/B=1"] = record(f"pgd{iters}/B=1", times, np.array(Cs), info)
        t0 = time.perf_counter()
        C, info = pl.solve_pgd(problem, model, args.weight, options)
        record(f"pgd{iters}/batched", [(time.perf_counter() - t0) / args.n], C, info)

    times, ratios = [], []
    exact = pl.ExactPenalty(PAPER_CLOSED_LOOP, 0.0)
    for p in single[:args.exact_n]:  # the exact planner: the simulated flight differentiated, judged by the simulator
        C, info = pl.solve_exact(p, exact, args.weight)
        _, st = pl.finalize(p, exact, args.weight, C, info)
        times.append(info["solve_time_s"][0])
        ratios.append(st[0]["objective"] / st[0]["minsnap_objective"])
    out["median_s_per_plan"]["exact"] = float(np.median(times))
    out["median_objective_over_minsnap"]["exact (true objective)"] = float(np.median(ratios))
    out["exact_n_sets"] = min(args.exact_n, args.n)
    ref = objs["pgd30/B=1"]
    default = pl.IpoptOptions()
    out["default_ipopt"] = f"ipopt/{default.form}/{default.hessian}/softplus{beta:g}/from-{default.start}"
    out["max_objective_over_pgd30"] = {k: float(np.max(v / ref)) for k, v in objs.items() if k.startswith("ipopt")}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
