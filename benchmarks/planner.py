"""Time per plan of the drag-aware planners, side by side in one run (after warm-up).

Learned planners (the default): prints one JSON line: median seconds per plan for IPOPT (each form
and Hessian option on the network as trained from min-snap; the reduced form on the ReLU-smoothed
network from min-snap and from PGD; one plan at a time) and for PGD at the paper's 30 and at 100
iterations, both one plan at a time (B = 1) and batched over all sets (time / B); the exact planner
(default optimiser) on the first --exact-n sets; plus the objective relative to min-snap.

    .venv/bin/python benchmarks/planner.py [--model DIR] [--n 50] [--weight W]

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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=None)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--weight", type=float, default=pl.LEARNED_DEFAULT_WEIGHT)
    ap.add_argument("--ipopt-iterations", type=int, default=pl.IpoptOptions().max_iter)
    ap.add_argument("--exact-n", type=int, default=10, help="sets for the exact planner's row")
    ap.add_argument("--exact", action="store_true", help="only the exact planner: its two optimisers side by side")
    ap.add_argument("--quality-n", type=int, default=200, help="--exact: sets for the quality comparison")
    ap.add_argument("--seed", type=int, default=5151, help="--exact: seed of the test sets")
    ap.add_argument("--out", default="out/benchmarks/exact_planner", help="--exact: folder for the table and figure")
    args = ap.parse_args()
    if args.exact:
        from exact_planner import run

        run(args.n, args.quality_n, args.seed, args.out)
        return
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
    for name, options in variants:
        pl.solve_ipopt(single[0], model, args.weight, options)  # warm-up
        Cs, infos = [], []
        for p in single:  # one plan at a time, PGD start included
            C, info = pl.solve_ipopt(p, model, args.weight, options)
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
