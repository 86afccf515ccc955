"""Does drag-aware planning fly better? Every planner configuration on fresh test sets.

Test sets: the paper's evaluation distribution (4 keyframes, yaw zero), seeded apart from the
training data. Methods: min-snap (se3), min-snap flown by ``se3-drag`` ("minsnap+drag"), and PGD
and IPOPT for each bundled model (rho_bar) and each weight w. Every plan is flown in our simulator
with the preset's motor noise, each test set with the same noise stream for every method (paired
comparison). Per configuration: median and quartiles of position_error / min-snap's, the fraction
of sets improved, crashes (and crashes where min-snap did not crash), saturation, fallbacks, plan
time. Writes results.json, table.md, table.csv and boxplot.png; a sample of plans is also flown in
RotorPy 3.0.0 (noiseless, tight RK45) and compared with our noiseless flights.

    .venv/bin/python experiments/planner_evaluation.py [--n 1000] [--weights 1,10,100,1000] [--quick]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import dragaware as da
from dragaware import plotstyle, spline
from dragaware.api import load_model
from dragaware.cluster import scheduler_client
from dragaware.experiments.runner import each_set
from dragaware.errors import InputError
from dragaware.io import save_figure, write_json
from dragaware.planners import plan_problem, planning_problem
from dragaware.sim.closed_loop import ClosedLoop
from dragaware.sim.rollout import RHO_BARS
from dragaware.experiments.paper_setup import evaluation_sets
from dragaware.experiments.toolkit import VEHICLE, fly, ratio_summary, solve_configuration, write_tables


def _fly(C, d, controller, noise, seed):
    r = fly(C, d, controller, noise, seed)
    return r.position_error, r.crashed, r.saturated_fraction


def _setup(n, seed, out):
    """Output folder, motor noise, durations and the planning problem of the test sets."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pts, yaw, d = evaluation_sets(n, seed)
    return out, VEHICLE.motor_noise_std, d, planning_problem(pts, yaw, d)


def configuration_flights(n, seed, planner, model_path, weight):
    """Plans and flights of one configuration on the first n test sets (a pure function of its
    arguments, the work unit of a cluster run): (C, (err, crashed, sat), fallback, plan times)."""
    pts, yaw, d = evaluation_sets(n, seed)
    return _configuration(planning_problem(pts, yaw, d), d, seed, planner, model_path, weight)


def _configuration(problem, d, seed, planner, model_path, weight):
    C, status, info = solve_configuration(planner, load_model(model_path), problem, weight)
    flown = _fly(C, d, "se3", VEHICLE.motor_noise_std, seed)
    return C, flown, [s["fallback"] for s in status], info["solve_time_s"]


def _summary(name, err, crashed, sat, base_err, base_crashed, fallback=None, times=None):
    return ratio_summary(name, err, crashed, base_err, base_crashed, saturated_fraction=float(np.mean(sat)),
                         fallback_fraction=None if fallback is None else float(np.mean(fallback)),
                         median_plan_time_s=None if times is None else float(np.median(times)))


def planner_evaluation(n=1000, seed=2000, weights=(1.0, 10.0, 100.0, 1000.0), rho_bars=RHO_BARS,
                       planners=("pgd", "ipopt"), out="out/experiments/planner_evaluation", rotorpy_sample=50,
                       models=None, progress=True, scheduler=None):
    """``scheduler``: a Dask scheduler's address; each configuration (planner, model, w) then plans and
    flies on a worker (configuration_flights), the rest runs here."""
    import matplotlib.pyplot as plt

    with scheduler_client(scheduler) as client:  # before anything is written
        out, noise, d, problem = _setup(n, seed, out)
        base = _fly(problem.c0, d, "se3", noise, seed)
        drag = _fly(problem.c0, d, "se3-drag", noise, seed)
        rows = [_summary("minsnap", *base, base[0], base[1]), _summary("minsnap+drag", *drag, base[0], base[1])]
        ratios = {"minsnap+drag": drag[0] / base[0]}
        plans = {}
        models = models or {r: da.bundled_model(r, "paper") for r in rho_bars}
        configs = [(p, r, w) for p in planners for r in models for w in weights]
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(configs), desc="planner configurations", unit="config")
        args = [(n, seed, planner, models[r], w) for planner, r, w in configs]
        done = {}
        with each_set(configuration_flights, args, list(range(len(configs))), client) as work:
            for k, result in work:
                done[k] = result
                if bar is not None:
                    bar.update()
        if bar is not None:
            bar.close()
    for k, (planner, r, w) in enumerate(configs):  # in configuration order, wherever they ran
        C, flown, fallback, times = done[k]
        name = f"{planner} rho_bar={r:g} w={w:g}"
        rows.append(_summary(name, *flown, base[0], base[1], fallback, times))
        ratios[name] = flown[0] / base[0]
        plans[name] = C

    best = min((r for r in rows[2:] if r["new_crashes"] == 0), key=lambda r: r["median_ratio"], default=None)
    results = {"test_sets": n, "seed": seed, "motor_noise": noise, "rows": rows, "best": best}
    if best is not None and rotorpy_sample:
        results["rotorpy_check"] = _rotorpy_check(plans[best["method"]][:rotorpy_sample], d[:rotorpy_sample])
    write_json(out / "results.json", results)
    write_tables(rows, out / "table.md", out / "table.csv")
    plotstyle.apply()
    fig, ax = plt.subplots(figsize=(plotstyle.WIDTH_IN, 2 + 0.3 * len(ratios)))
    ax.boxplot(list(ratios.values())[::-1], showfliers=False, orientation="horizontal")
    ax.set_yticks(range(1, len(ratios) + 1), list(ratios)[::-1])
    ax.axvline(1.0, color=plotstyle.INK, lw=0.8, label="min-snap")
    ax.axvline(0.7, color=plotstyle.REFERENCE_LINE, ls=":", lw=0.8, label="0.7 of min-snap's")
    ax.set_xlabel("position error / min-snap's")
    ax.set_title(f"{n} test sets, motor noise {noise:g} rad/s")
    ax.legend()
    save_figure(fig, out / "boxplot.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return results


def where_it_helps(planner="pgd", rho_bar=0.1, weight=10000.0, n=1000, seed=2000, out="out/experiments/planner_evaluation"):
    """Ratio to min-snap against min-snap's own position error, for one configuration (a figure and
    the median ratio per quartile of min-snap's error): where does the method help, where not? Its
    ``with_verify`` numbers are those of the plans verification keeps, as ``da.plan`` verifies."""
    import matplotlib.pyplot as plt

    out, noise, d, problem = _setup(n, seed, out)
    base_err, base_crash, base_sat = _fly(problem.c0, d, "se3", noise, seed)
    model = load_model(da.bundled_model(rho_bar, "paper"))
    C, _, _ = solve_configuration(planner, model, problem, weight)
    err, _, _ = _fly(C, d, "se3", noise, seed)
    ratio = err / base_err
    # verify-before-commit as da.plan verifies: the pipeline's verification stage, every set in one call
    verified, statuses, _ = plan_problem(planner, problem, model, weight, verify=True, loop=model.closed_loop(),
                                         rho_bar=model.rho_bar)
    keep = np.array([s["verify"]["kept"] == "candidate" for s in statuses])
    v_ratio = _fly(verified, d, "se3", noise, seed)[0] / base_err
    edges = np.quantile(base_err, [0, 0.25, 0.5, 0.75, 1.0])
    quart = np.clip(np.searchsorted(edges, base_err, side="right") - 1, 0, 3)
    res = {"method": f"{planner} rho_bar={rho_bar:g} w={weight:g}",
           "minsnap_error_quartile_edges_m2": edges.tolist(),
           "median_ratio_by_minsnap_error_quartile": [float(np.median(ratio[quart == q])) for q in range(4)],
           "fraction_improved_by_quartile": [float(np.mean(ratio[quart == q] < 1)) for q in range(4)],
           "median_ratio_saturating_minsnap": float(np.median(ratio[base_sat > 0])) if (base_sat > 0).any() else None,
           "median_ratio_non_saturating_minsnap": float(np.median(ratio[base_sat == 0])) if (base_sat == 0).any() else None,
           "fraction_of_sets_where_minsnap_saturates": float(np.mean(base_sat > 0)),
           "fraction_ratio_above_2": float(np.mean(ratio > 2)), "max_ratio": float(ratio.max()),
           "with_verify": {"median_ratio": float(np.median(v_ratio)), "q25_ratio": float(np.quantile(v_ratio, 0.25)),
                           "q75_ratio": float(np.quantile(v_ratio, 0.75)), "fraction_improved": float(np.mean(v_ratio < 1)),
                           "fraction_ratio_above_2": float(np.mean(v_ratio > 2)), "max_ratio": float(v_ratio.max()),
                           "fraction_kept_candidate": float(np.mean(keep))}}
    plotstyle.apply()
    fig, ax = plt.subplots(figsize=(plotstyle.WIDTH_IN, 4.5))
    ax.loglog(base_err, ratio, ".", ms=3, alpha=0.6, color=plotstyle.series(0), label="planner")
    ax.loglog(base_err, v_ratio, ".", ms=3, alpha=0.6, color=plotstyle.series(1), label="planner + verify")
    ax.axhline(1.0, color=plotstyle.INK, lw=0.8, label="min-snap")
    ax.legend()
    ax.set_xlabel("min-snap position error (m^2 s)")
    ax.set_ylabel("ours / min-snap")
    ax.set_title(res["method"])
    save_figure(fig, out / "ratio_vs_minsnap_error.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    write_json(out / "where_it_helps.json", res)
    return res


def _rotorpy_check(C, d):
    """Our noiseless position error against RotorPy's (tight RK45) on the same plans (needs the test
    extra: rotorpy==3.0.0)."""
    try:
        from dragaware.rotorpy_oracle import fly_rotorpy
    except ImportError:
        raise InputError("the RotorPy check needs rotorpy==3.0.0 (the test extra), or --rotorpy-sample 0") from None

    ours = fly(C, d, record=True)
    loop = ClosedLoop(VEHICLE, "se3")
    rel = []
    for i in range(len(C)):
        Ci = spline.vector_to_coefficients(C[i], d.shape[1])
        tk = spline.knot_times(d[i])
        X, _ = fly_rotorpy(VEHICLE, Ci, tk, int(ours.n_total[i]), x0=loop.start_state(Ci))
        ref = spline.evaluate(Ci, tk, loop.sample_times(len(X)))[:, :3]
        theirs = float(np.sum((X[:, :3] - ref) ** 2))
        rel.append(abs(ours.position_error[i] - theirs) / theirs)
    return {"flights": len(C), "max_relative_difference_position_error": float(np.max(rel)),
            "median_relative_difference_position_error": float(np.median(rel))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--weights", default="1,10,100,1000")
    ap.add_argument("--planners", default="pgd,ipopt")
    ap.add_argument("--rotorpy-sample", type=int, default=50)
    ap.add_argument("--out", default="out/experiments/planner_evaluation")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler: one configuration per task")
    ap.add_argument("--where", default=None, metavar="PLANNER,RHO_BAR,W",
                    help="only the where-it-helps analysis of one configuration, e.g. pgd,0.1,10000")
    args = ap.parse_args()
    if args.where:
        planner, rho, w = args.where.split(",")
        print(json.dumps(where_it_helps(planner, float(rho), float(w), args.n, args.seed, args.out)))
        return
    try:
        res = planner_evaluation(args.n, args.seed, tuple(float(w) for w in args.weights.split(",")),
                                 planners=tuple(args.planners.split(",")), out=args.out, rotorpy_sample=args.rotorpy_sample,
                                 scheduler=args.scheduler)
    except InputError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(json.dumps({"best": res["best"], "rotorpy_check": res.get("rotorpy_check")}))


if __name__ == "__main__":
    main()
