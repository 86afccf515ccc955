"""How much of the possible improvement does the learned penalty recover? Learned planners against the exact one.

Fresh test sets (the paper's evaluation distribution: 4 keyframes, yaw zero). Planners: min-snap;
PGD and IPOPT with each bundled paper-recipe model (rho_bar in 0, 0.1, 0.5, 1; default weight w = 1000) and
with the rho_bar = 0 model at w = 1e4; the exact planner (planners/exact.py: the simulated flight's
own cost(0) in place of g) at w = 1000 and 1e4. The share of the exact improvement is taken
against the exact planner at w = 1000 (the learned planners' default). Every
plan is flown in our simulator (nominal vehicle) noiselessly, and with the preset's motor noise for
``noise_seeds`` seeds per set (planned noiseless, flown noisy: the robustness users see).
Per planner: position_error / min-snap's (median, quartiles, max, fraction improved); the share of
the exact planner's median improvement it recovers, (1 - median ratio) / (1 - exact's median ratio);
the same ratio under noise (per set, mean error over the seeds / min-snap's mean on the same seeds);
plan time. Writes rows.csv, table.md, results.json and boxplot.png.

    .venv/bin/python experiments/learned_vs_exact.py [--n 200] [--seed 4000] [--noise-seeds 20] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import dragaware as da
from dragaware import bundled_model
from dragaware.cluster import scheduler_client
from dragaware.experiments.runner import results_in_order
from dragaware.errors import InputError
from dragaware.io import save_figure, write_json
from dragaware.planners import LEARNED_DEFAULT_WEIGHT
from dragaware.sim.rollout import RHO_BARS
from dragaware.experiments.paper_setup import evaluation_sets
from dragaware.experiments.toolkit import VEHICLE, fly, write_tables
from dragaware.experiments import EXACT_OPTIMIZER


def planners():
    """(name, keyword arguments of da.plan) for every planner compared."""
    out = [("minsnap", {"planner": "minsnap"})]
    for planner in ("pgd", "ipopt"):
        for r in RHO_BARS:
            out.append((f"{planner} rho_bar={r:g}", {"planner": planner, "model": bundled_model(r, "paper")}))
    for planner in ("pgd", "ipopt"):  # the learned planners at the exact planner's second weight too
        out.append((f"{planner} rho_bar=0 w=1e4", {"planner": planner, "model": bundled_model(0.0, "paper"), "weight": 1e4}))
    out.append(("exact rho_bar=0", {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "weight": 1000.0}))  # the learned planners' default w
    out.append(("exact rho_bar=0 w=1e4", {"planner": "exact", "optimizer": EXACT_OPTIMIZER, "weight": 1e4}))
    return out


def plan_set(pts, yaw):
    """Plans of one set: {name: (coefficients, plan time s, fallback)} (a pure function of the set)."""
    res = {}
    for name, kw in planners():
        t0 = time.perf_counter()
        plan = da.plan(pts, yaw, **kw)
        res[name] = (plan.coefficients, time.perf_counter() - t0, bool(plan.status.get("fallback", False)))
    return res


def _fly(C, d, noise, seed, index):
    r = fly(C, d, "se3", noise, seed, index)
    return r.position_error, r.crashed


def run(n: int = 200, seed: int = 4000, out="out/experiments/learned_vs_exact", noise_seeds: int = 20, progress: bool = True,
        workers: int = 1, scheduler: str | None = None):
    """``workers``: local planning processes; ``scheduler``: a Dask scheduler's address, to plan the
    sets on its workers instead (plan_set is pure; everything else runs here)."""
    import matplotlib

    matplotlib.use("Agg")
    from tqdm.auto import tqdm

    with scheduler_client(scheduler) as client:  # before anything is written
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        names = [p[0] for p in planners()]
        pts, yaw, d = evaluation_sets(n, seed)
        sets = list(zip(pts, yaw))
        # plan_set is a pure function of the set: on the cluster, in worker processes or here alike
        with tqdm(total=n, desc="planning", unit="set", disable=not progress) as bar:
            plans = results_in_order(plan_set, sets, client, workers, bar)
    C = {k: np.stack([p[k][0] for p in plans]) for k in names}
    times = {k: np.array([p[k][1] for p in plans]) for k in names}
    fallback = {k: np.array([p[k][2] for p in plans]) for k in names}
    idx = np.arange(n)
    noiseless = {k: _fly(C[k], d, 0.0, 0, idx) for k in names}
    err = {k: v[0] for k, v in noiseless.items()}
    crashed = {k: v[1] for k, v in noiseless.items()}
    noisy = {}
    for k in names:  # the same noise streams for every planner: flight index (set, seed) -> n * s + set
        e = np.stack([_fly(C[k], d, VEHICLE.motor_noise_std, seed, idx + n * (s + 1))[0] for s in range(noise_seeds)])
        noisy[k] = e.mean(axis=0)
    ratio = {k: err[k] / err["minsnap"] for k in names}
    ratio_noisy = {k: noisy[k] / noisy["minsnap"] for k in names}
    exact_gain = 1 - np.median(ratio["exact rho_bar=0"])  # at the shared default weight
    rows = []
    for k in names:
        q25, q50, q75 = np.quantile(ratio[k], [0.25, 0.5, 0.75])
        rows.append({"method": k, "median_ratio": q50, "q25_ratio": q25, "q75_ratio": q75, "max_ratio": ratio[k].max(),
                     "fraction_improved": float(np.mean(ratio[k] < 1 - 1e-9)),
                     "share_of_exact_improvement": (1 - q50) / exact_gain if exact_gain > 0 else float("nan"),
                     "median_ratio_noisy": float(np.median(ratio_noisy[k])), "max_ratio_noisy": float(ratio_noisy[k].max()),
                     "crashes": int(crashed[k].sum()), "fallback_fraction": float(fallback[k].mean()),
                     "median_plan_time_s": float(np.median(times[k]))})
    table = write_tables(rows, out / "table.md", out / "rows.csv")
    per_set = {"noiseless": {k: ratio[k].tolist() for k in names[1:]},
               "noisy": {k: ratio_noisy[k].tolist() for k in names[1:]}}
    write_json(out / "results.json", {"n": n, "seed": seed, "noise_seeds": noise_seeds, "weight": LEARNED_DEFAULT_WEIGHT,
                                      "motor_noise": VEHICLE.motor_noise_std, "rows": rows, "ratios": per_set})
    write_boxplot(per_set, noise_seeds, out / "boxplot.png")
    return rows, table


def write_boxplot(per_set: dict, noise_seeds: int, path) -> None:
    """:func:`draw_boxplot` saved as a PNG at ``path`` (the run writes it; so does
    :mod:`dragaware.experiments.redraw` from a run's results file)."""
    import matplotlib.pyplot as plt

    fig = draw_boxplot(per_set, noise_seeds)
    save_figure(fig, path, dpi=130)
    plt.close(fig)


def draw_boxplot(per_set: dict, noise_seeds: int):
    """Each method's ratios to min-snap, noiseless above and with motor noise below, drawn for the
    site's width (:mod:`dragaware.plotstyle`); ``per_set``: the results file's ``ratios``."""
    import matplotlib.pyplot as plt

    from dragaware import plotstyle

    plotstyle.apply()
    names = list(per_set["noiseless"])
    fig, axes = plt.subplots(2, 1, figsize=(plotstyle.WIDTH_IN, 2.2 + 0.5 * len(names)), sharex=True)
    colours = [plotstyle.colour("exact" if k.startswith("exact") else "paper" if k.startswith("pgd") else "paper-ipopt")
               for k in names[::-1]]  # the paper's recipe for g, with PGD or IPOPT; the exact planner
    for ax, key, title in ((axes[0], "noiseless", "noiseless"), (axes[1], "noisy", f"motor noise, mean of {noise_seeds} seeds")):
        plotstyle.boxplot(ax, [per_set[key][k] for k in names[::-1]], colours, showfliers=False, orientation="horizontal",
                          widths=0.6)
        ax.set_yticks(range(1, len(names) + 1), names[::-1])
        ax.axvline(1.0, color=plotstyle.INK, lw=0.8)
        ax.annotate("min-snap", (1.0, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -11), textcoords="offset points")
        ax.set_title(title)
        ax.grid(True, axis="x", alpha=0.3)
    axes[1].set_xlabel("position error / min-snap's\n(boxes: quartiles and median; whiskers: 1.5 IQR; outliers not drawn)")
    fig.tight_layout()
    return fig


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=4000)
    ap.add_argument("--noise-seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1, help="processes that plan the sets (plan times then overlap)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler: plan the sets on its workers")
    ap.add_argument("--out", default="out/experiments/learned_vs_exact")
    args = ap.parse_args()
    try:
        print(run(args.n, args.seed, args.out, args.noise_seeds, workers=args.workers, scheduler=args.scheduler)[1])
    except InputError as exc:
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
