"""The vehicle as it really is: plans made on the model, flown on vehicles that differ from it.

Every plan is made on the nominal Crazyflie, then flown, noiselessly, on each **condition**: the
model itself; one parameter off (parasitic and rotor drag x0.5 to x2, mass +-10%, inertia +-20%,
motor time constant x0.5 to x3, thrust coefficient +-5%); a constant horizontal wind of 1.5 or 3 m/s
(towards one of 16 directions, by the set's index); and random combinations drawn from the uncertainty sets
``crazyflie`` and ``crazyflie-wind`` (64 draws of each, set i flying draw i mod 64). Every controller keeps believing the nominal
vehicle (:meth:`dragaware.uncertainty.Perturbation.loop`).

Methods (the plan, then the controller that flies it):

* min-snap + SE(3): what every SE(3) row divides by, per set and condition;
* the learned planner (PGD, the bundled model) as ``da.plan`` gives it (verified on the corners of
  the default uncertainty set), verified on the model alone, on ``crazyflie-joint``, on
  ``crazyflie-wind``, and unverified;
* the paper's recipe: accelerated PGD at w = 1 with the paper-recipe model, unverified (the paper's
  planner);
* the exact planner as ``da.plan`` gives it, and judged on the model alone;
* planners that expect the error: PGD with the model trained on labels flown on the ``crazyflie``
  set's vehicles (``robust:0``, verified as the default), and the exact planner minimising the mean
  cost over the model and that set's corners (``robust=True``);
* min-snap + SE(3)-drag (what the SE(3)-drag rows divide by) and the exact planner for the SE(3)-drag
  loop + SE(3)-drag.

Per (distribution, condition, method): median, 90th percentile and worst ratio of the position
error to the baseline's on the same vehicle, the fraction of sets made worse (ratio > 1) and more than
5% worse, crashes; and each method's median plan time (the worker's process, one core each). Writes
table.md, rows.csv, results.json, mismatch.png and one file per set in sets/ (``resume`` keeps them).

    .venv/bin/python experiments/model_mismatch.py [--n 500] [--seed 4200] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dragaware.experiments import EXACT_OPTIMIZER

DISTRIBUTIONS = {"paper 2 m/s": {}, "shifted 2 m/s": {"steps": "sphere", "spacing_m": (1.0, 3.0)}}
V_AVG = 2.0
SINGLE = (  # (condition, Perturbation keywords)
    ("drag x0.5", {"drag": 0.5}), ("drag x1.5", {"drag": 1.5}), ("drag x2", {"drag": 2.0}),
    ("mass x0.9", {"mass": 0.9}), ("mass x1.1", {"mass": 1.1}),
    ("inertia x0.8", {"inertia": 0.8}), ("inertia x1.2", {"inertia": 1.2}),
    ("motor lag x0.5", {"motor_time_constant": 0.5}), ("motor lag x2", {"motor_time_constant": 2.0}),
    ("motor lag x3", {"motor_time_constant": 3.0}),
    ("thrust coefficient x0.95", {"thrust_coefficient": 0.95}), ("thrust coefficient x1.05", {"thrust_coefficient": 1.05}),
)
WINDS = (("wind 1.5 m/s", 1.5), ("wind 3 m/s", 3.0))
RANDOM = (("random in crazyflie", "crazyflie"), ("random in crazyflie-wind", "crazyflie-wind"))
WIND_DIRECTIONS = 16  # set i's wind blows towards 2 pi (i mod 16) / 16 rad (each direction compiled once)
RANDOM_POOL = 64  # random vehicles drawn per set; set i flies draw i mod 64 (each vehicle is compiled once)
CONDITIONS = ("nominal", *(c for c, _ in SINGLE), *(c for c, _ in WINDS), *(c for c, _ in RANDOM))
PLANS = {  # name: da.plan keywords
    "minsnap": {},
    "learned": {"planner": "pgd"},
    "learned, model only": {"planner": "pgd", "uncertainty": "nominal"},
    "learned, joint corners": {"planner": "pgd", "uncertainty": "crazyflie-joint"},
    "learned, wind too": {"planner": "pgd", "uncertainty": "crazyflie-wind"},
    "learned, unverified": {"planner": "pgd", "verify": False},
    "paper recipe": {"planner": "accelerated-pgd", "model": "paper:0", "verify": False},
    "learned, robust labels": {"planner": "pgd", "model": "robust:0"},
    "exact": {"planner": "exact", "optimizer": EXACT_OPTIMIZER},
    "exact, model only": {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "uncertainty": "nominal"},
    "exact, mean over crazyflie": {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "robust": True},
    "exact for SE(3)-drag": {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "controller": "se3-drag"},
}
MEAN_EXACT = "exact, mean over crazyflie"  # 11 flights per trial point: its own, smaller run (--mean-exact N)
DEFAULT_PLANS = tuple(k for k in PLANS if k != MEAN_EXACT)
METHODS = (  # (row name, plan, controller, baseline row)
    ("min-snap + SE(3)", "minsnap", "se3", None),
    ("learned + SE(3) (default: verified on crazyflie)", "learned", "se3", "min-snap + SE(3)"),
    ("learned + SE(3), verified on the model only", "learned, model only", "se3", "min-snap + SE(3)"),
    ("learned + SE(3), verified on crazyflie-joint", "learned, joint corners", "se3", "min-snap + SE(3)"),
    ("learned + SE(3), verified on crazyflie-wind", "learned, wind too", "se3", "min-snap + SE(3)"),
    ("learned + SE(3), unverified", "learned, unverified", "se3", "min-snap + SE(3)"),
    ("paper recipe (accelerated PGD, w = 1) + SE(3)", "paper recipe", "se3", "min-snap + SE(3)"),
    ("exact + SE(3) (default: judged on crazyflie)", "exact", "se3", "min-snap + SE(3)"),
    ("exact + SE(3), judged on the model only", "exact, model only", "se3", "min-snap + SE(3)"),
    ("learned on robust labels + SE(3) (robust:0, verified on crazyflie)", "learned, robust labels", "se3", "min-snap + SE(3)"),
    ("exact on the mean over crazyflie + SE(3)", "exact, mean over crazyflie", "se3", "min-snap + SE(3)"),
    ("min-snap + SE(3)-drag", "minsnap", "se3-drag", None),
    ("exact for SE(3)-drag + SE(3)-drag", "exact for SE(3)-drag", "se3-drag", "min-snap + SE(3)-drag"),
)


def conditions(seed: int, index: int) -> dict:
    """Every condition's Perturbation for set ``index`` (module doc): the wind's direction from the
    index, the random combinations drawn from (seed, index mod RANDOM_POOL), the same in any run."""
    from dragaware.uncertainty import Perturbation, get_uncertainty

    angle = 2 * np.pi * (index % WIND_DIRECTIONS) / WIND_DIRECTIONS
    out = {"nominal": Perturbation(), **{c: Perturbation(**kw) for c, kw in SINGLE}}
    out.update({c: Perturbation(wind_m_s=(s * np.cos(angle), s * np.sin(angle), 0.0)) for c, s in WINDS})
    out.update({c: get_uncertainty(name).draw(seed, index % RANDOM_POOL) for c, name in RANDOM})
    return out


def set_job(points, yaw, index: int, seed: int, model: str | None = None, names=DEFAULT_PLANS) -> dict:
    """Every method of one set on every condition: a pure function of its arguments (``model``: the
    learned planner's model folder, None for the bundled default; ``names``: the PLANS flown)."""
    import dragaware as da
    from dragaware.errors import InputError
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout

    points, yaw = np.asarray(points, float), np.asarray(yaw, float)
    plans, seconds, failed = {}, {}, {}
    for name, kw in ((k, PLANS[k]) for k in names):
        if model is not None and kw.get("planner") == "pgd" and "model" not in kw:
            kw = {**kw, "model": model}
        t0 = time.perf_counter()
        try:
            plans[name], failed[name] = da.plan(points, yaw, v_avg=V_AVG, **kw), None
        except InputError as exc:  # recorded, and min-snap flown in its place
            plans[name], failed[name] = da.plan(points, yaw, v_avg=V_AVG), str(exc)
        seconds[name] = time.perf_counter() - t0
    flights, perturbations = {}, conditions(seed, index)
    for cname, perturbation in perturbations.items():
        for ctrl in ("se3", "se3-drag"):
            rows = [m for m in METHODS if m[2] == ctrl and m[1] in names]
            loop = perturbation.loop(ClosedLoop(controller=da.SE3() if ctrl == "se3" else da.SE3Drag()))
            C = np.stack([plans[m[1]].coefficients for m in rows])
            d = np.stack([plans[m[1]].durations for m in rows])
            b = rollout(C, d, loop, None, (0.0,), SUMMARY_ONLY)
            for j, m in enumerate(rows):
                flights[f"{cname}/{m[0]}"] = {"position_error": float(b.position_error[j]), "crashed": bool(b.crashed[j])}
    return {"plans": {k: {"seconds": seconds[k], "failed": failed[k], "status": _brief(plans[k].status)} for k in plans},
            "conditions": {c: p.to_dict() for c, p in perturbations.items()}, "flights": flights}


def _brief(status: dict) -> dict:
    """What a set file keeps of a plan's status: fallback and the uncertainty verdict."""
    verify = status.get("verify") or {}
    return {"fallback": bool(status.get("fallback")), "uncertainty": verify.get("uncertainty")}


def summarise(results: list[dict], dist: str) -> list[dict]:
    """The table's rows of one distribution (module doc)."""
    from dragaware.experiments.toolkit import tail_ratios

    rows = []
    for cname in CONDITIONS:
        for name, plan_key, _, base_name in METHODS:
            if base_name is None or plan_key not in results[0]["plans"]:
                continue
            err = np.array([r["flights"][f"{cname}/{name}"]["position_error"] for r in results])
            base = np.array([r["flights"][f"{cname}/{base_name}"]["position_error"] for r in results])
            ratio = err / base
            rows.append({"distribution": dist, "condition": cname, "method": name, **tail_ratios(ratio),
                         "worse_5pct_fraction": float(np.mean(ratio > 1.05)),
                         "crashes": int(sum(r["flights"][f"{cname}/{name}"]["crashed"] for r in results)),
                         "baseline_crashes": int(sum(r["flights"][f"{cname}/{base_name}"]["crashed"] for r in results)),
                         "plan_median_s": float(np.median([r["plans"][plan_key]["seconds"] for r in results])),
                         "plan_failures": int(sum(r["plans"][plan_key]["failed"] is not None for r in results))})
    return rows


def run(n: int = 500, seed: int = 4200, workers: int = 2, out="out/experiments/model_mismatch", resume: bool = False,
        progress: bool = True, distributions=None, model: str | None = None, plans=DEFAULT_PLANS) -> dict:
    """The experiment (module doc); ``distributions``: names of DISTRIBUTIONS (default both); ``model``:
    the learned planner's model folder (default the bundled one); ``plans``: the PLANS flown (default
    all but the exact planner on the mean, which ``--mean-exact`` runs on fewer sets)."""
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.experiments.runner import SetFiles
    from dragaware.experiments.toolkit import write_tables
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dists = list(distributions or DISTRIBUTIONS)
    jobs = []
    for k, dist in enumerate(dists):
        pts, yaw, _ = evaluation_sets(n, seed + k, SamplerConfig.test_set(**DISTRIBUTIONS[dist]))
        jobs += [(pts[i].tolist(), yaw[i].tolist(), i, seed + 100 + k, model, tuple(plans)) for i in range(n)]
    identity = {"n": n, "seed": seed, "distributions": dists, "model": model}
    if tuple(plans) != DEFAULT_PLANS:
        identity["plans"] = list(plans)
    files = SetFiles(out / "sets", identity, "model-mismatch set")
    t0 = time.perf_counter()
    done = files.complete(set_job, jobs, resume, workers, "model mismatch", progress)
    rows = []
    for k, dist in enumerate(dists):
        rows += summarise([done[k * n + i] for i in range(n)], dist)
    table = write_tables(rows, out / "table.md", out / "rows.csv")
    (out / "summary.md").write_text("\n\n".join(compact_table(rows, dist) for dist in dists) + "\n")
    from dragaware.uncertainty import UNCERTAINTY_SETS

    summary = {"n": n, "seed": seed, "workers": workers, "v_avg": V_AVG, "noise": "none",
               "distributions": {d: DISTRIBUTIONS[d] for d in dists}, "conditions": list(CONDITIONS),
               "uncertainty_sets": {k: u.to_dict() for k, u in UNCERTAINTY_SETS.items()},
               "seconds": round(time.perf_counter() - t0, 1), "rows": rows}
    write_json(out / "results.json", summary)
    if all(m[1] in plans for m in METHODS if m[0] in FIGURE_METHODS):
        figure(rows, dists, out / "mismatch.png")
    return {"rows": rows, "table": table, "summary": summary}


COMPACT = (("learned (default)", METHODS[1][0]), ("learned, model only", METHODS[2][0]), ("learned, joint", METHODS[3][0]),
           ("learned, wind too", METHODS[4][0]), ("learned, unverified", METHODS[5][0]), ("paper recipe", METHODS[6][0]),
           ("exact (default)", METHODS[7][0]), ("exact, model only", METHODS[8][0]), ("learned, robust labels", METHODS[9][0]),
           ("exact, mean", METHODS[10][0]), ("exact for SE(3)-drag", METHODS[12][0]))


def compact_table(rows: list[dict], dist: str) -> str:
    """One distribution as a markdown table: a row per condition, per method its median ratio / worst
    ratio / percentage of sets worse than min-snap."""
    present = {r["method"] for r in rows}
    columns = [(short, name) for short, name in COMPACT if name in present]
    head = f"| {dist}: median / worst / % worse | " + " | ".join(short for short, _ in columns) + " |"
    lines = [head, "|" + " --- |" * (len(columns) + 1)]
    for c in CONDITIONS:
        cells = []
        for _, name in columns:
            r = next(q for q in rows if q["distribution"] == dist and q["condition"] == c and q["method"] == name)
            cells.append(f"{r['median_ratio']:.3f} / {r['worst_ratio']:.3g} / {100 * r['worse_fraction']:.1f}")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


FIGURE_METHODS = (  # the unverified plans and the paper's recipe are in the table (their figures: the results README)
    "learned + SE(3) (default: verified on crazyflie)", "learned + SE(3), verified on the model only",
    "learned + SE(3), verified on crazyflie-joint", "learned + SE(3), verified on crazyflie-wind",
    "exact + SE(3) (default: judged on crazyflie)", "exact + SE(3), judged on the model only",
)
FIGURE_COLOURS = ("pgd", "pgd-model-only", "pgd-joint", "pgd-wind", "exact", "exact-model-only")  # plotstyle's


def figure(rows: list[dict], dists: list[str], path: Path) -> None:
    """Per condition (first distribution), drawn for the site's width (:mod:`dragaware.plotstyle`):
    (a) each method's median ratio to min-snap (bar) and its worst set (triangle); (b) the
    percentage of sets it makes worse than min-snap. ``rows``: the results file's ``rows``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dragaware import plotstyle
    from dragaware.io import save_figure

    plotstyle.apply()
    dist = dists[0]
    fig, axes = plt.subplots(2, 1, figsize=(plotstyle.WIDTH_IN, 10), sharex=True)
    width = 0.8 / len(FIGURE_METHODS)
    x = np.arange(len(CONDITIONS))
    for j, (name, method) in enumerate(zip(FIGURE_METHODS, FIGURE_COLOURS)):
        colour = plotstyle.colour(method)
        r = [next(q for q in rows if q["distribution"] == dist and q["condition"] == c and q["method"] == name) for c in CONDITIONS]
        xs = x + (j - (len(FIGURE_METHODS) - 1) / 2) * width
        axes[0].bar(xs, [q["median_ratio"] for q in r], width, color=colour, label=name)
        axes[0].scatter(xs, np.minimum([q["worst_ratio"] for q in r], 2.9), marker="^", s=18, color=colour,
                        edgecolor=plotstyle.INK, linewidth=0.4, zorder=3)
        axes[1].bar(xs, [100 * q["worse_fraction"] for q in r], width, color=colour)
    axes[0].axhline(1.0, color=plotstyle.INK, lw=1.0)
    axes[0].text(-0.45, 1.03, "min-snap", ha="left", va="bottom")
    axes[0].set_yscale("log")
    axes[0].set_ylim(0.3, 3.0)
    axes[0].set_yticks([0.3, 0.5, 0.7, 1, 1.5, 2, 3], ["0.3", "0.5", "0.7", "1", "1.5", "2", "3+"])
    axes[0].minorticks_off()
    axes[0].set_ylabel("position error / min-snap's\n(bar: median; triangle: the worst set)")
    axes[0].set_title(f"(a) plans made on the model, flown on another vehicle\n({dist}, no noise)")
    axes[0].legend(loc="lower center", bbox_to_anchor=(0.5, 1.16), ncol=1, frameon=False)
    axes[1].axhline(1.0, color=plotstyle.INK, lw=1.0, ls="--")
    axes[1].text(-0.45, 1.3, "1%", ha="left", va="bottom")
    axes[1].set_ylabel("sets made worse than min-snap, %")
    axes[1].set_title("(b) how often the plan tracks worse than min-snap on that vehicle")
    axes[1].set_xticks(x, CONDITIONS, rotation=60, ha="right")
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=130)
    plt.close(fig)


ROTORPY_CONDITIONS = ("nominal", "drag x2", "mass x1.1", "thrust coefficient x0.95", "wind 3 m/s", "random in crazyflie")
ROTORPY_PLANS = ("minsnap", "learned", "learned, model only", "exact")


def rotorpy_check(n: int = 20, seed: int = 4200, out="out/experiments/model_mismatch") -> dict:
    """The first ``n`` sets of the first distribution, planned as in the experiment and flown noiselessly
    in RotorPy 3.0.0 (its own integrator and vehicle, the wind in its state; the paper's SE(3) law
    written in the oracle, believing the nominal vehicle) on a few conditions, beside our simulator:
    each plan's median and worst ratio to min-snap and the fraction worse in each, and the largest
    relative difference of a flight's position error between them. Writes rotorpy_check.json."""
    import dragaware as da
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout

    dist = next(iter(DISTRIBUTIONS))
    pts, yaw, _ = evaluation_sets(n, seed, SamplerConfig.test_set(**DISTRIBUTIONS[dist]))
    err = {}
    for i in range(n):
        plans = {k: da.plan(pts[i], yaw[i], v_avg=V_AVG, **PLANS[k]) for k in ROTORPY_PLANS}
        perturbations = conditions(seed + 100, i)
        for cname in ROTORPY_CONDITIONS:
            p = perturbations[cname]
            loop = p.loop(ClosedLoop())
            for k, plan in plans.items():
                ours = rollout(plan.coefficients, plan.durations, loop, None, (0.0,), SUMMARY_ONLY)
                theirs = _rotorpy_error(plan, loop, int(ours.n_total[0]))
                err.setdefault((cname, k), []).append((float(ours.position_error[0]), theirs))
    rows = []
    for cname in ROTORPY_CONDITIONS:
        base = np.array(err[(cname, "minsnap")])
        for k in ROTORPY_PLANS[1:]:
            e = np.array(err[(cname, k)])
            ro, rr = e[:, 0] / base[:, 0], e[:, 1] / base[:, 1]
            rows.append({"condition": cname, "plan": k, "median_ratio_ours": float(np.median(ro)),
                         "median_ratio_rotorpy": float(np.median(rr)), "worst_ratio_ours": float(ro.max()),
                         "worst_ratio_rotorpy": float(rr.max()), "worse_fraction_rotorpy": float(np.mean(rr > 1.0)),
                         "max_relative_difference": float(np.max(np.abs(e[:, 0] - e[:, 1]) / e[:, 1]))})
    result = {"sets": n, "seed": seed, "distribution": dist, "noise": "none", "rows": rows}
    write_json(Path(out) / "rotorpy_check.json", result)
    return result


def _rotorpy_error(plan, loop, n_samples: int) -> float:
    """The plan's position error (m^2) flown noiselessly in RotorPy 3.0.0 on ``loop``'s vehicle and in
    its wind, the paper's law in the oracle believing the nominal vehicle, for ``n_samples`` samples."""
    from dragaware import spline
    from dragaware.rotorpy_oracle import PaperSE3, rotorpy_params, rotorpy_position_error
    from dragaware.vehicle import CRAZYFLIE_PAPER

    C = plan.coefficients
    return rotorpy_position_error(loop.vehicle, C, spline.knot_times(plan.durations), n_samples, loop.start_state(C),
                                  PaperSE3(rotorpy_params(CRAZYFLIE_PAPER)), wind=loop.wind, dt=loop.dt)


WINDS_KNOWN = (("wind 3 m/s towards +x", (3.0, 0.0, 0.0)),
               ("wind 1.5 m/s towards -x-y", (-1.5 / np.sqrt(2), -1.5 / np.sqrt(2), 0.0)))
WIND_PLANS = ("learned (default)", "exact (default)", "exact knowing the wind", "exact for the calibrated vehicle and wind")


def wind_known(n: int = 50, seed: int = 4200, out="out/experiments/model_mismatch", progress: bool = True,
               rotorpy: int = 0) -> dict:
    """Can a reference undo a steady wind, and how does a user get there? For each wind of
    WINDS_KNOWN, the first ``n`` sets of the first distribution flown noiselessly in that wind by
    min-snap, the default learned and exact plans (made for still air), the exact planner told the
    wind (``da.plan(..., wind=...)``: a perfect wind estimate) and the exact planner made for the
    vehicle and wind calibrated from ten logged min-snap flights in that wind
    (:func:`~dragaware.experiments.calibration_check.calibrate_on` with the wind fitted); every plan
    as ``da.plan`` gives it (judged on the ``crazyflie`` corners). Per wind and plan: median, 90th
    percentile and worst ratio to min-snap's position error in the wind, the fraction worse; the
    first ``rotorpy`` sets' plans also flown in RotorPy 3.0.0 in the same wind (the paper's law in
    the oracle): its median and worst ratios and the largest relative difference of a flight's error
    from ours. Writes wind_known.json."""
    import dragaware as da
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout
    from tqdm import tqdm

    from dragaware.uncertainty import Perturbation
    from dragaware.vehicle import CRAZYFLIE_PAPER, vehicle_from_dict

    from .calibration_check import LOGGED_FLIGHTS, calibrate_on
    from .toolkit import tail_ratios

    dist = next(iter(DISTRIBUTIONS))
    pts, yaw, _ = evaluation_sets(n, seed, SamplerConfig.test_set(**DISTRIBUTIONS[dist]))
    rows, calibrations = [], {}
    for k, (wname, wind) in enumerate(WINDS_KNOWN):
        truth = Perturbation(wind_m_s=wind)
        fit = calibrate_on(truth, seed + 7 + k, fit_wind=True)
        calibrations[wname] = {"wind_m_s": fit["wind_m_s"], "factors": fit["factors"], "logged_flights": LOGGED_FLIGHTS}
        fitted = vehicle_from_dict(fit["vehicle"])
        keywords = {"learned (default)": {"planner": "pgd"}, "exact (default)": {"planner": "exact", "optimizer": EXACT_OPTIMIZER},
                    "exact knowing the wind": {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "wind": wind},
                    "exact for the calibrated vehicle and wind": {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "vehicle": fitted, "wind": fit["wind_m_s"],
                                                                  "controller": da.SE3(model=CRAZYFLIE_PAPER)}}
        err, oracle = {name: [] for name in ("minsnap", *WIND_PLANS)}, {}
        seconds = {name: [] for name in WIND_PLANS}
        loop = truth.loop(ClosedLoop())
        for i in tqdm(range(n), desc=wname, unit="set", leave=False, disable=not progress):
            plans = {"minsnap": da.plan(pts[i], yaw[i], v_avg=V_AVG)}
            for name in WIND_PLANS:
                t0 = time.perf_counter()
                plans[name] = da.plan(pts[i], yaw[i], v_avg=V_AVG, **keywords[name])
                seconds[name].append(time.perf_counter() - t0)
            b = rollout(np.stack([p.coefficients for p in plans.values()]), np.stack([p.durations for p in plans.values()]),
                        loop, None, (0.0,), SUMMARY_ONLY)
            for j, name in enumerate(plans):
                err[name].append(float(b.position_error[j]))
                if i < rotorpy:
                    theirs = _rotorpy_error(plans[name], loop, int(b.n_total[j]))
                    oracle.setdefault(name, []).append((float(b.position_error[j]), theirs))
        for name in WIND_PLANS:
            ratio = np.array(err[name]) / np.array(err["minsnap"])
            row = {"wind": wname, "plan": name, **tail_ratios(ratio), "plan_median_s": float(np.median(seconds[name]))}
            if rotorpy:
                e, base = np.array(oracle[name]), np.array(oracle["minsnap"])
                rr = e[:, 1] / base[:, 1]
                both = np.concatenate([e, base])
                row.update(rotorpy_sets=len(e), rotorpy_median_ratio=float(np.median(rr)), rotorpy_worst_ratio=float(rr.max()),
                           rotorpy_max_relative_difference=float(np.max(np.abs(both[:, 0] - both[:, 1]) / both[:, 1])))
            rows.append(row)
    result = {"sets": n, "seed": seed, "distribution": dist, "winds": {w: list(v) for w, v in WINDS_KNOWN}, "noise": "none",
              "calibration": calibrations, "rows": rows}
    write_json(Path(out) / "wind_known.json", result)
    return result


REPRODUCE_SIZES = {"full": (500, None), "quick": (10, None), "tiny": (1, ("paper 2 m/s",))}


def reproduce_run(out="out/reproduce", size=None, models: dict | None = None, workers: int = 2, progress: bool = True) -> dict:
    """The experiment as ``dragaware reproduce`` runs it, into OUT/model_mismatch/: full 500 sets per
    distribution, quick 10, tiny 1 set of the paper's distribution."""
    from .paper_setup import FULL

    size = size or FULL
    n, dists = REPRODUCE_SIZES[size.name]
    model = None if not models else str(models[0.0])
    res = run(n, workers=workers, out=Path(out) / "model_mismatch", progress=progress, distributions=dists, model=model)
    res["files"] = [f"model_mismatch/{f}" for f in ("table.md", "rows.csv", "results.json", "mismatch.png")]
    return res


def headline(rows: list[dict]) -> str:
    """One line: the default learned planner's worst ratio and worse fraction over the conditions."""
    mine = [r for r in rows if r["method"] == METHODS[1][0]]
    worst = max(mine, key=lambda r: r["worst_ratio"])
    return (f"default learned plan on {len(CONDITIONS)} vehicles: median ratio {min(r['median_ratio'] for r in mine):.3g}-"
            f"{max(r['median_ratio'] for r in mine):.3g}, worst {worst['worst_ratio']:.3g} ({worst['condition']}), "
            f"at most {max(r['worse_fraction'] for r in mine):.1%} of sets worse")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=500, help="sets per distribution")
    ap.add_argument("--seed", type=int, default=4200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/experiments/model_mismatch")
    ap.add_argument("--resume", action="store_true", help="keep the sets an interrupted run into --out finished")
    ap.add_argument("--calibration", action="store_true",
                    help="only the calibration check (dragaware.experiments.calibration_check) into --out")
    ap.add_argument("--calibration-n", type=int, default=100, help="unseen sets the calibrated vehicles are planned on")
    ap.add_argument("--rotorpy", type=int, default=0, metavar="N",
                    help="only fly the first N sets of the first distribution in RotorPy beside our simulator")
    ap.add_argument("--mean-exact", type=int, default=0, metavar="N",
                    help="only min-snap and the exact planner (default, model only, on the mean over crazyflie) on N sets "
                         "per distribution, into OUT/mean_exact/")
    ap.add_argument("--wind-known", type=int, default=0, metavar="N",
                    help="only the exact planner made knowing a 3 m/s wind, on the first N sets, into OUT/wind_known.json")
    ap.add_argument("--wind-rotorpy", type=int, default=0, metavar="K",
                    help="with --wind-known: also fly the first K sets' plans in RotorPy")
    ap.add_argument("--calibration-rotorpy", action="store_true",
                    help="only the calibration on RotorPy flights, into OUT/calibration_rotorpy.json")
    args = ap.parse_args()
    if args.calibration_rotorpy:
        from dragaware.experiments.calibration_check import rotorpy_fit
        from dragaware.io import write_json

        result = rotorpy_fit()
        write_json(Path(args.out) / "calibration_rotorpy.json", result)
        print(", ".join(f"{q} {e:+.3g}" for q, e in result["relative_error"].items()))
        return
    if args.mean_exact:
        plans = ("minsnap", "exact", "exact, model only", MEAN_EXACT)
        print(run(args.mean_exact, args.seed, args.workers, Path(args.out) / "mean_exact", args.resume, plans=plans)["table"])
        return
    if args.wind_known:
        from dragaware.experiments.toolkit import markdown_table

        print(markdown_table(wind_known(args.wind_known, args.seed, args.out, rotorpy=args.wind_rotorpy)["rows"]))
        return
    if args.rotorpy:
        from dragaware.experiments.toolkit import markdown_table

        print(markdown_table(rotorpy_check(args.rotorpy, args.seed, args.out)["rows"]))
        return
    if args.calibration:
        from dragaware.experiments import calibration_check

        print(calibration_check.run(args.calibration_n, workers=args.workers, out=args.out)["table"])
        return
    print(run(args.n, args.seed, args.workers, args.out, args.resume)["table"])


if __name__ == "__main__":
    main()
