"""Change your controller or your planner? Both, head to head, on the same sets and noise streams.

Methods (reference planner + controller), each flown on every set with the same motor-noise stream
(the preset's 100 rad/s, stream = the set's index):

* min-snap + SE(3) (the baseline every ratio divides by); min-snap + SE(3)-drag; min-snap + SE(3)
  with its gains retuned for tracking (:func:`retune`: tried as a new user would, from kp_pos (10,
  10, 20), kd_pos (6, 6, 10), on training sets only, the same crash rule); min-snap + NMPC with the
  nominal model; min-snap + NMPC with the drag model (changed controllers);
* the default learned planner (PGD, bundled model, verified) + SE(3); the exact planner + SE(3); the
  exact planner planning for the retuned loop + that loop (changed planners);
* the learned planner's reference + NMPC drag (both layers changed).

Distributions (``n`` sets each, 4 keyframes, yaw zero, sets no other run draws): the paper's test
set at 2, 4 and 6 m/s average speed in the time allocation, and the shifted one (each keyframe 1-3 m
from its predecessor along a uniformly random direction) at 2 m/s.

Vehicles: the nominal Crazyflie, and one that differs from every model (parasitic and rotor drag
x1.5, mass +10%). On the mismatched vehicle both sides know the same: the planners plan on the
nominal model (the same plans), the SE(3) laws compensate with the nominal mass and drag and the
NMPCs predict with the nominal vehicle (``model=``).

Per (vehicle, distribution, method): median and 90th percentile of the position error relative to
min-snap + SE(3) on the same vehicle (per set), the median RMSE (m), crashes, the mean
rotor-saturated fraction, the compute per control step (median and 99th percentile over every
step's solve, pooled from each flight's percentiles; for the SE(3) laws a few microseconds, not
measured per flight) and per plan (median, s, one core per worker). Writes table.md, rows.csv,
results.json, ratios.png, one file per set in sets/ (``resume`` keeps them).

    .venv/bin/python experiments/controller_vs_planner.py [--n 200] [--seed 3600] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from dragaware.experiments import EXACT_OPTIMIZER

DISTRIBUTIONS = {  # name: (sampler keywords of SamplerConfig.test_set, average speed m/s)
    "paper 2 m/s": ({}, 2.0),
    "shifted 2 m/s": ({"steps": "sphere", "spacing_m": (1.0, 3.0)}, 2.0),
    "paper 4 m/s": ({}, 4.0),
    "paper 6 m/s": ({}, 6.0),
}
METHODS = (  # (row name, plan, controller)
    ("min-snap + SE(3)", "minsnap", "se3"),
    ("min-snap + SE(3)-drag", "minsnap", "se3-drag"),
    ("min-snap + SE(3) retuned", "minsnap", "se3-retuned"),
    ("min-snap + NMPC nominal", "minsnap", "nmpc"),
    ("min-snap + NMPC drag", "minsnap", "nmpc-drag"),
    ("learned + SE(3)", "learned", "se3"),
    ("exact + SE(3)", "exact", "se3"),
    ("exact for retuned + SE(3) retuned", "exact-retuned", "se3-retuned"),
    ("learned + NMPC drag", "learned", "nmpc-drag"),
)
BASELINE = METHODS[0][0]
USER_GAINS = {"kp_pos": (10.0, 10.0, 20.0), "kd_pos": (6.0, 6.0, 10.0)}
RETUNE_SCALES = {"kp": (0.65, 1.0, 1.5, 2.0, 3.0, 4.0), "kd": (0.67, 1.0, 1.5, 2.0)}  # times USER_GAINS (0.65, 0.67: near the paper's)
RETUNE_SPEEDS = (2.0, 4.0, 6.0)
QUANTILES = np.linspace(0, 100, 101)


def mismatched_vehicle():
    """The paper's Crazyflie with parasitic and rotor drag x1.5 and mass +10%."""
    from dragaware.vehicle import CRAZYFLIE_PAPER as V

    return dataclasses.replace(V, name="crazyflie-paper drag x1.5 mass +10%", mass_kg=V.mass_kg * 1.1,
                               parasitic_drag=tuple(1.5 * c for c in V.parasitic_drag), k_d=1.5 * V.k_d, k_z=1.5 * V.k_z)


def vehicles() -> dict:
    from dragaware.vehicle import CRAZYFLIE_PAPER

    return {"nominal": CRAZYFLIE_PAPER, "mismatched": mismatched_vehicle()}


def controller(key: str, gains: dict, believed=None):
    """The controller of a method key; ``believed``: the vehicle its law or prediction assumes."""
    import dragaware as da

    if key == "se3":
        return da.SE3(model=believed)
    if key == "se3-drag":
        return da.SE3Drag(model=believed)
    if key == "se3-retuned":
        return da.SE3(gains=da.SE3Gains(**gains), model=believed)
    return da.NMPC("drag" if key == "nmpc-drag" else "nominal", model=believed)


def retune(n: int = 100, seed: int = 3650, speeds=RETUNE_SPEEDS, noise_seed: int = 3651, progress: bool = False):
    """The retuned SE(3) gains: USER_GAINS scaled by every pair of RETUNE_SCALES, flown on ``n``
    training sets (the training distribution, yaw keyframes included) at each speed with the preset's
    motor noise; the pair with the lowest geometric mean over the speeds of the median position error
    (each speed counts alike, though the errors grow by orders of magnitude with speed) among those with
    no crash. Returns (gains dict, rows of every candidate)."""
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.planners.minsnap import minsnap_coefficients
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, MotorNoise, rollout
    from dragaware import SE3, SE3Gains, spline
    from dragaware.vehicle import CRAZYFLIE_PAPER

    flights = []
    for k, v in enumerate(speeds):
        pts, yaw, _ = evaluation_sets(n, seed + k, SamplerConfig())
        d = spline.time_allocation(pts, v)
        flights.append((minsnap_coefficients(pts, yaw, d), d))
    rows = []
    for kp in RETUNE_SCALES["kp"]:
        for kd in RETUNE_SCALES["kd"]:
            gains = {"kp_pos": tuple(kp * g for g in USER_GAINS["kp_pos"]), "kd_pos": tuple(kd * g for g in USER_GAINS["kd_pos"])}
            loop = ClosedLoop(controller=SE3(gains=SE3Gains(**gains)))
            medians, crashed = [], 0
            for i, (C, d) in enumerate(flights):
                b = rollout(C, d, loop, MotorNoise(CRAZYFLIE_PAPER.motor_noise_std, noise_seed + i),
                            options=dataclasses.replace(SUMMARY_ONLY, backend="casadi"))
                medians.append(float(np.median(b.position_error)))
                crashed += int(b.crashed.sum())
            rows.append({"kp_scale": kp, "kd_scale": kd, **gains, "median_error_m2_per_speed": medians,
                         "geometric_mean_m2": float(np.exp(np.mean(np.log(medians)))), "crashed": crashed})
            if progress:
                print(f"retune kp x{kp} kd x{kd}: median error per speed "
                      + ", ".join(f"{m:.4g}" for m in medians) + f" m^2, {crashed} crashed")
    safe = [r for r in rows if r["crashed"] == 0] or rows
    best = min(safe, key=lambda r: r["geometric_mean_m2"])
    return {"kp_pos": list(best["kp_pos"]), "kd_pos": list(best["kd_pos"])}, rows


def _plan(points, yaw, v_avg, **kw):
    import dragaware as da
    from dragaware.errors import InputError

    t0 = time.perf_counter()
    try:
        plan = da.plan(points, yaw, v_avg=v_avg, **kw)
        failed = None
    except InputError as exc:  # recorded, and min-snap flown in its place
        plan, failed = da.plan(points, yaw, v_avg=v_avg), str(exc)
    return plan, time.perf_counter() - t0, failed


def set_job(points, yaw, v_avg: float, index: int, noise_seed: int, gains: dict, model: str | None = None) -> dict:
    """Every method of one set (module doc): a pure function of its arguments (``model``: the learned
    planner's model folder, None for the bundled default)."""
    import dragaware as da
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, MotorNoise, rollout
    from dragaware.vehicle import CRAZYFLIE_PAPER

    points, yaw = np.asarray(points, float), np.asarray(yaw, float)
    plans = {"minsnap": _plan(points, yaw, v_avg), "learned": _plan(points, yaw, v_avg, planner="pgd", model=model),
             "exact": _plan(points, yaw, v_avg, planner="exact", optimizer=EXACT_OPTIMIZER),
             "exact-retuned": _plan(points, yaw, v_avg, planner="exact", optimizer=EXACT_OPTIMIZER,
                                    controller=da.SE3(gains=da.SE3Gains(**gains)))}
    out = {"plans": {k: {"seconds": t, "failed": f} for k, (_, t, f) in plans.items()}, "flights": {}}
    noise = MotorNoise(CRAZYFLIE_PAPER.motor_noise_std, noise_seed, (index,))
    for vname, vehicle in vehicles().items():
        believed = None if vname == "nominal" else CRAZYFLIE_PAPER
        for name, plan_key, ctrl_key in METHODS:
            plan = plans[plan_key][0]
            b = rollout(plan.coefficients, plan.durations, ClosedLoop(vehicle, controller(ctrl_key, gains, believed)), noise,
                        options=SUMMARY_ONLY)
            step = b.compute["step_seconds"] if b.compute is not None else None
            out["flights"][f"{vname}/{name}"] = {
                "position_error": float(b.position_error[0]), "samples": int(b.n_total[0]), "crashed": bool(b.crashed[0]),
                "saturated": float(b.saturated_fraction[0]),
                "step_quantiles_s": None if step is None else np.percentile(step, QUANTILES).tolist()}
    return out


def summarise(results: list[dict], dist: str, vname: str) -> list[dict]:
    """The table's rows of one distribution and vehicle (module doc)."""
    base = np.array([r["flights"][f"{vname}/{BASELINE}"]["position_error"] for r in results])
    rows = []
    for name, plan_key, _ in METHODS:
        f = [r["flights"][f"{vname}/{name}"] for r in results]
        err = np.array([x["position_error"] for x in f])
        ratio = err / base
        rmse = np.sqrt(err / np.array([x["samples"] for x in f]))
        q = [x["step_quantiles_s"] for x in f if x["step_quantiles_s"] is not None]
        pooled = np.concatenate(q) if q else None
        plan_s = np.median([r["plans"][plan_key]["seconds"] for r in results])
        rows.append({"vehicle": vname, "distribution": dist, "method": name, "median_ratio": float(np.median(ratio)),
                     "p90_ratio": float(np.percentile(ratio, 90)), "median_rmse_m": float(np.median(rmse)),
                     "crashes": int(sum(x["crashed"] for x in f)), "saturated_fraction": float(np.mean([x["saturated"] for x in f])),
                     "step_median_ms": None if pooled is None else float(np.median(pooled) * 1e3),
                     "step_p99_ms": None if pooled is None else float(np.percentile(pooled, 99) * 1e3),
                     "plan_median_s": float(plan_s),
                     "plan_failures": int(sum(r["plans"][plan_key]["failed"] is not None for r in results))})
    return rows


def run(n: int = 200, seed: int = 3600, workers: int = 2, out="out/experiments/controller_vs_planner", resume: bool = False,
        progress: bool = True, retune_sets: int = 100, distributions=None, model: str | None = None) -> dict:
    """The experiment (module doc); ``distributions``: names of DISTRIBUTIONS (default all); ``model``:
    the learned planner's model folder (default the bundled one). Returns rows, table and summary."""
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.experiments.runner import SetFiles
    from dragaware.experiments.toolkit import write_tables
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dists = list(distributions or DISTRIBUTIONS)
    t0 = time.perf_counter()
    gains, candidates = retune(retune_sets, progress=progress)
    retune_s = time.perf_counter() - t0
    jobs, keys = [], []
    for k, dist in enumerate(dists):
        kw, v = DISTRIBUTIONS[dist]
        pts, yaw, _ = evaluation_sets(n, seed + k, SamplerConfig.test_set(**kw))
        for i in range(n):
            jobs.append((pts[i].tolist(), yaw[i].tolist(), v, i, seed + 100 + k, gains, model))
            keys.append(len(keys))
    files = SetFiles(out / "sets", {"n": n, "seed": seed, "distributions": dists, "gains": gains, "model": model},
                     "controller-vs-planner set")
    done = files.complete(set_job, jobs, resume, workers, "controller vs planner", progress)
    rows = []
    for vname in vehicles():
        for k, dist in enumerate(dists):
            rows += summarise([done[k * n + i] for i in range(n)], dist, vname)
    table = write_tables(rows, out / "table.md", out / "rows.csv")
    summary = {"n": n, "seed": seed, "workers": workers, "distributions": {d: {"sampler": DISTRIBUTIONS[d][0], "v_avg": DISTRIBUTIONS[d][1]}
                                                                            for d in dists},
               "vehicles": {k: v.to_dict() for k, v in vehicles().items()}, "retuned_gains": gains,
               "retune_candidates": candidates, "retune_seconds": round(retune_s, 1), "rows": rows}
    write_json(out / "results.json", summary)
    figure(rows, dists, out / "ratios.png")
    return {"rows": rows, "table": table, "summary": summary}


def figure(rows: list[dict], dists: list[str], path: Path) -> None:
    """Three panels stacked, drawn for the site's width (:mod:`dragaware.plotstyle`): the median
    ratio to min-snap + SE(3) per method and distribution on the nominal (a) and the mismatched
    vehicle (b), lines to the 90th percentile; (c) each method's compute per plan and per control
    step (nominal vehicle, all distributions). ``rows``: the results file's ``rows``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dragaware import plotstyle
    from dragaware.io import save_figure

    plotstyle.apply()
    names = [m[0] for m in METHODS]
    colours = [plotstyle.colour_of(plan, controller) for _, plan, controller in METHODS]
    fig = plt.figure(figsize=(plotstyle.WIDTH_IN, 12))
    # placed by hand: panel (c)'s method names need a left margin that (a) and (b) do not
    axes = [fig.add_axes((0.12, 0.66, 0.85, 0.19)), fig.add_axes((0.12, 0.41, 0.85, 0.19)),
            fig.add_axes((0.45, 0.08, 0.52, 0.25))]
    width = 0.8 / len(names)
    for ax, vname, title in zip(axes[:2], ("nominal", "mismatched"),
                                ("(a) the vehicle as modelled", "(b) drag x1.5, mass +10%; every model nominal")):
        for j, name in enumerate(names):
            r = [next(x for x in rows if x["vehicle"] == vname and x["distribution"] == d and x["method"] == name) for d in dists]
            med = np.array([x["median_ratio"] for x in r])
            p90 = np.array([x["p90_ratio"] for x in r])
            xs = np.arange(len(dists)) + (j - (len(names) - 1) / 2) * width
            ax.bar(xs, med, width, color=colours[j], label=name)
            ax.errorbar(xs, med, yerr=[np.zeros_like(med), p90 - med], fmt="none", ecolor=plotstyle.INK, elinewidth=0.8,
                        capsize=1.5)
        ax.axhline(1.0, color=plotstyle.INK, lw=0.8)
        ax.set_yscale("log")
        ax.set_xticks(range(len(dists)), dists)
        ax.set_title(title)
        ax.set_ylabel("error / min-snap + SE(3)'s")
        ax.grid(True, axis="y", which="major", alpha=0.3)
    axes[0].legend(ncol=2, loc="lower center", bbox_to_anchor=(0.45, 1.1), frameon=False)
    ax = axes[2]
    nominal = [x for x in rows if x["vehicle"] == "nominal"]
    for j, name in enumerate(names):
        rs = [x for x in nominal if x["method"] == name]
        y = len(names) - 1 - j
        ax.scatter(float(np.median([x["plan_median_s"] for x in rs])) * 1e3, y, color=colours[j], marker="s", s=60, zorder=3)
        step = [x["step_median_ms"] for x in rs if x["step_median_ms"] is not None]
        if step:
            ax.scatter(np.median(step), y, color=colours[j], s=60, zorder=3)
            ax.plot([np.median(step), max(x["step_p99_ms"] for x in rs)], [y, y], color=colours[j], lw=2)
    ax.set_yticks(range(len(names)), names[::-1])
    ax.set_xscale("log")
    ax.set_xlabel("ms, one core; dot: median solve per step,\nline to the largest p99 "
                  "(SE(3) laws: microseconds\nper step, not drawn)")
    ax.set_title("(c) what each change costs")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.scatter([], [], color=plotstyle.REFERENCE_LINE, marker="s", s=60, label="median plan time")
    ax.scatter([], [], color=plotstyle.REFERENCE_LINE, s=60, label="solve per control step")
    ax.legend(loc="upper right")
    fig.suptitle("Change your controller or your planner?\nThe same sets, the same noise streams (100 rad/s)", y=0.985)
    save_figure(fig, path, dpi=130)
    plt.close(fig)


ROTORPY_METHODS = (("min-snap + SE(3)", "minsnap", "se3"), ("min-snap + NMPC drag", "minsnap", "nmpc-drag"),
                   ("learned + SE(3)", "learned", "se3"), ("learned + NMPC drag", "learned", "nmpc-drag"))


def rotorpy_check(n: int = 10, seed: int = 3600, out="out/experiments/controller_vs_planner") -> dict:
    """The first ``n`` sets of the first distribution flown noiselessly in RotorPy 3.0.0 (its own
    integrator and vehicle; the paper's SE(3) law written in the oracle, our NMPC's compiled solver
    behind RotorPy's controller interface) and in our simulator, on both vehicles with the nominal
    knowledge: each method's median ratio to min-snap + SE(3) in each simulator, and the largest
    relative difference of a flight's position error between them. Writes rotorpy_check.json."""
    import dragaware as da
    from dragaware import spline
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.rotorpy_oracle import PaperSE3, RotorPyNMPC, rotorpy_params, rotorpy_position_error
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout
    from dragaware.vehicle import CRAZYFLIE_PAPER

    dist = next(iter(DISTRIBUTIONS))
    kw, v = DISTRIBUTIONS[dist]
    pts, yaw, _ = evaluation_sets(n, seed, SamplerConfig.test_set(**kw))
    err = {}
    for i in range(n):
        plans = {"minsnap": da.plan(pts[i], yaw[i], v_avg=v), "learned": da.plan(pts[i], yaw[i], v_avg=v, planner="pgd")}
        for vname, vehicle in vehicles().items():
            believed = None if vname == "nominal" else CRAZYFLIE_PAPER
            for name, plan_key, ctrl_key in ROTORPY_METHODS:
                plan = plans[plan_key]
                C, knots = plan.coefficients, spline.knot_times(plan.durations)
                loop = ClosedLoop(vehicle, controller(ctrl_key, {}, believed))
                ours = rollout(C, plan.durations, loop, options=SUMMARY_ONLY)
                x0 = loop.start_state(C)
                ctrl = (PaperSE3(rotorpy_params(CRAZYFLIE_PAPER)) if ctrl_key == "se3" else
                        RotorPyNMPC(loop.controller, vehicle, C, knots, x0))
                theirs = rotorpy_position_error(vehicle, C, knots, int(ours.n_total[0]), x0, ctrl, dt=loop.dt)
                err.setdefault((vname, name), []).append((float(ours.position_error[0]), theirs))
    rows = []
    for vname in vehicles():
        base = np.array(err[(vname, BASELINE)])
        for name, _, _ in ROTORPY_METHODS:
            e = np.array(err[(vname, name)])
            rows.append({"vehicle": vname, "method": name, "median_ratio_ours": float(np.median(e[:, 0] / base[:, 0])),
                         "median_ratio_rotorpy": float(np.median(e[:, 1] / base[:, 1])),
                         "max_relative_difference": float(np.max(np.abs(e[:, 0] - e[:, 1]) / e[:, 1]))})
    result = {"sets": n, "seed": seed, "distribution": dist, "noise": "none", "rows": rows}
    write_json(Path(out) / "rotorpy_check.json", result)
    return result


REPRODUCE_SIZES = {"full": (200, 100, None), "quick": (10, 10, None), "tiny": (1, 1, ("paper 2 m/s", "paper 6 m/s"))}


def reproduce_run(out="out/reproduce", size=None, models: dict | None = None, workers: int = 2, progress: bool = True) -> dict:
    """The experiment as ``dragaware reproduce`` runs it, into OUT/controller_vs_planner/: full 200
    sets per distribution (100 training sets per speed for the retuned gains), quick 10 (10), tiny 1
    set of two distributions (1)."""
    from .paper_setup import FULL

    size = size or FULL
    n, retune_sets, dists = REPRODUCE_SIZES[size.name]
    model = None if not models else str(models[0.0])
    res = run(n, workers=workers, out=Path(out) / "controller_vs_planner", progress=progress, retune_sets=retune_sets,
              distributions=dists, model=model)
    res["files"] = [f"controller_vs_planner/{f}" for f in ("table.md", "rows.csv", "results.json", "ratios.png")]
    return res


def headline(rows: list[dict]) -> str:
    """One line: each method's median ratio on the nominal vehicle, first distribution."""
    first = rows[0]["distribution"]
    return (f"{first}, median position error / min-snap + SE(3)'s: "
            + ", ".join(f"{r['method']} {r['median_ratio']:.3g}" for r in rows
                        if r["vehicle"] == "nominal" and r["distribution"] == first and r["method"] != BASELINE))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200, help="sets per distribution")
    ap.add_argument("--seed", type=int, default=3600)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--retune-sets", type=int, default=100, help="training sets per speed for the retuned gains")
    ap.add_argument("--out", default="out/experiments/controller_vs_planner")
    ap.add_argument("--resume", action="store_true", help="keep the sets an interrupted run into --out finished")
    ap.add_argument("--rotorpy", type=int, default=0, metavar="N",
                    help="only fly the first N sets of the first distribution in RotorPy beside our simulator")
    args = ap.parse_args()
    if args.rotorpy:
        from dragaware.experiments.toolkit import markdown_table

        print(markdown_table(rotorpy_check(args.rotorpy, args.seed, args.out)["rows"]))
        return
    print(run(args.n, args.seed, args.workers, args.out, args.resume, retune_sets=args.retune_sets)["table"])


if __name__ == "__main__":
    main()
