"""The learned penalty where the keyframes move: both bundled recipes against the exact planner on
three keyframe distributions.

Distributions (1,000 sets each by default, 4 keyframes, yaw zero, 2 m/s):
(a) ``paper``: the paper's test set (each keyframe 1-3 m from its predecessor, box rejection);
(b) ``sphere``: each keyframe a step of uniform length in [1, 3] m along a uniformly random direction;
(c) ``wide``: as (a) with 0.5-4 m.
Planners, each with its defaults as a user meets them (learned plans verified): min-snap; PGD and
IPOPT with the paper-recipe model and with the planner-aware model (rho_bar = 0; the paper model at
w = 1000, the planner-aware one at the weight it records); the exact planner (w = 1e4). Every plan is
flown in our simulator noiselessly and with the preset's motor noise (``noise_seeds`` streams per
set, the same streams for every planner). Per planner: position error / min-snap's (median, fraction
improved, worst), the same with noise (per set, the mean over the streams / min-snap's), the share
of the exact planner's median improvement, (1 - median) / (1 - exact's median), and the median plan
time (one plan at a time, one core per worker, verification included). A ratio with noise above
``RECHECK_ABOVE`` is measured again on ``RECHECK_STREAMS`` further streams (the plan and min-snap
on the same ones, none of them among the first): near rotor saturation the loop loses its
reference on about one flight in a thousand, min-snap's included, and one such flight (an error a
hundred times the usual) moves a mean over ten streams, and even over a thousand by 10-20%;
``max_ratio_noisy_rechecked`` is the worst after that. Writes table.md,
rows.csv, results.json (with the rechecked sets) and ratios.png.

    .venv/bin/python experiments/distribution_shift.py [--n 1000] [--seed 6000] [--noise-seeds 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dragaware.experiments import EXACT_OPTIMIZER

DISTRIBUTIONS = {"paper": {}, "sphere": {"steps": "sphere"}, "wide": {"spacing_m": (0.5, 4.0)}}
RECHECK_ABOVE, RECHECK_STREAMS = 1.05, 10_000
METHOD_COLOURS = {"minsnap": "minsnap", "pgd paper": "paper", "ipopt paper": "paper-ipopt", "pgd planner-aware": "pgd",
                  "ipopt planner-aware": "ipopt", "exact": "exact"}  # each planner's plotstyle colour


def planners():
    """(name, keyword arguments of da.plan)."""
    from dragaware import bundled_model

    out = [("minsnap", {"planner": "minsnap"})]
    for recipe in ("paper", "planner-aware"):
        for planner in ("pgd", "ipopt"):
            out.append((f"{planner} {recipe}", {"planner": planner, "model": bundled_model(0.0, recipe)}))
    out.append(("exact", {"planner": "exact", "optimizer": EXACT_OPTIMIZER}))
    return out


def plan_set(pts, yaw):
    """{name: (decision vector, plan time s)} of one set (a pure function of the set; in a worker of
    :func:`~dragaware.processes.process_pool` it plans on that worker's share of the cores)."""
    import dragaware as da

    res = {}
    for name, kw in planners():
        t0 = time.perf_counter()
        plan = da.plan(pts, yaw, **kw)
        res[name] = (plan.vector(), time.perf_counter() - t0)
    return res


def run(n: int = 1000, seed: int = 6000, noise_seeds: int = 10, workers: int = 2, out="out/experiments/distribution_shift",
        progress: bool = True):
    import matplotlib

    matplotlib.use("Agg")
    from tqdm.auto import tqdm

    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.experiments.runner import results_in_order
    from dragaware.experiments.toolkit import VEHICLE, fly, write_tables

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = [p[0] for p in planners()]
    rows, ratios, rechecked = [], {}, []
    for k, dist in enumerate(DISTRIBUTIONS):
        pts, yaw, d = evaluation_sets(n, seed + k, SamplerConfig.test_set(**DISTRIBUTIONS[dist]))
        with tqdm(total=n, desc=f"planning ({dist})", unit="set", disable=not progress) as bar:
            plans = results_in_order(plan_set, list(zip(pts, yaw)), workers=workers, bar=bar)
        idx = np.arange(n)
        err, noisy = {}, {}
        for name in names:
            C = np.stack([p[name][0] for p in plans])
            err[name] = fly(C, d).position_error
            noisy[name] = np.mean([fly(C, d, "se3", VEHICLE.motor_noise_std, seed + k, idx + n * (s + 1)).position_error
                                   for s in range(noise_seeds)], axis=0)
        exact_gain = 1 - np.median(err["exact"] / err["minsnap"])
        plans_of = {name: np.stack([p[name][0] for p in plans]) for name in names}
        for name in names:
            r, rn = err[name] / err["minsnap"], noisy[name] / noisy["minsnap"]
            ratios[(dist, name)] = r
            rn_checked, checked = recheck(plans_of[name], plans_of["minsnap"], d, rn, seed + k, n * (noise_seeds + 1))
            rechecked.extend({"distribution": dist, "method": name, **c} for c in checked)
            rows.append({"distribution": dist, "method": name, "median_ratio": float(np.median(r)),
                         "fraction_improved": float(np.mean(r < 1 - 1e-9)), "max_ratio": float(r.max()),
                         "median_ratio_noisy": float(np.median(rn)), "max_ratio_noisy": float(rn.max()),
                         "max_ratio_noisy_rechecked": float(rn_checked.max()),
                         "share_of_exact_improvement": float((1 - np.median(r)) / exact_gain),
                         "median_plan_time_s": float(np.median([p[name][1] for p in plans]))})
    table = write_tables(rows, out / "table.md", out / "rows.csv")
    per_set = {dist: {name: ratios[(dist, name)].tolist() for name in names[1:]} for dist in DISTRIBUTIONS}
    write_json(out / "results.json", {"n": n, "seed": seed, "noise_seeds": noise_seeds, "workers": workers,
                                      "motor_noise": VEHICLE.motor_noise_std, "recheck_above": RECHECK_ABOVE,
                                      "recheck_streams": RECHECK_STREAMS, "rows": rows, "rechecked": rechecked,
                                      "ratios": per_set})
    write_ratios_figure(per_set, n, out / "ratios.png")
    return rows, table


def write_ratios_figure(per_set: dict, n: int, path) -> None:
    """:func:`draw_ratios` saved as a PNG at ``path`` (the run writes it; so does
    :mod:`dragaware.experiments.redraw` from a run's results file)."""
    import matplotlib.pyplot as plt

    from dragaware.io import save_figure

    fig = draw_ratios(per_set, n)
    save_figure(fig, path, dpi=130)
    plt.close(fig)


def draw_ratios(per_set: dict, n: int):
    """The ratios' boxplots, one panel per distribution, stacked, drawn for the site's width
    (:mod:`dragaware.plotstyle`); ``per_set[distribution][method]``: each set's ratio (the results
    file's ``ratios``), so the figure can be drawn again from a run's file."""
    import matplotlib.pyplot as plt

    from dragaware import plotstyle

    plotstyle.apply()
    fig, axes = plt.subplots(len(per_set), 1, figsize=(plotstyle.WIDTH_IN, 2.6 * len(per_set)), sharex=True)
    for k, (ax, (dist, by_method)) in enumerate(zip(np.atleast_1d(axes), per_set.items())):
        names = list(by_method)
        plotstyle.boxplot(ax, [by_method[m] for m in names], [plotstyle.colour(METHOD_COLOURS[m]) for m in names],
                          whis=(5, 95), showfliers=False, orientation="horizontal", widths=0.6)
        ax.set_yticks(range(1, len(names) + 1), names)
        ax.invert_yaxis()
        ax.axvline(1.0, color=plotstyle.REFERENCE_LINE, lw=0.9, ls="--")
        ax.annotate("min-snap", (1.0, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -11), textcoords="offset points",
                    color=plotstyle.REFERENCE_LINE, fontsize=9)
        ax.set_title(f"({'abc'[k]}) {dist} keyframes, {n} sets", loc="left")
    np.atleast_1d(axes)[-1].set_xlabel("position error / min-snap's, flown noiselessly\n"
                                       "(boxes: quartiles; whiskers: 5th to 95th percentile)")
    fig.tight_layout()
    return fig


def recheck(C, C_minsnap, d, ratio, seed: int, first_stream: int):
    """``ratio`` (B,) with each entry above RECHECK_ABOVE replaced by the ratio of mean position
    errors over RECHECK_STREAMS streams of ``seed`` from ``first_stream`` on (plan and min-snap on
    the same streams); returns (ratios, list of {set, ratio_first, ratio_rechecked})."""
    from dragaware.experiments.toolkit import VEHICLE, fly

    out, checked = np.array(ratio, float), []
    for b in np.flatnonzero(out > RECHECK_ABOVE):
        streams = first_stream + np.arange(RECHECK_STREAMS)
        rows = np.concatenate([np.repeat(C[b:b + 1], RECHECK_STREAMS, 0), np.repeat(C_minsnap[b:b + 1], RECHECK_STREAMS, 0)])
        e = fly(rows, np.repeat(d[b:b + 1], 2 * RECHECK_STREAMS, 0), "se3", VEHICLE.motor_noise_std, seed,
                np.tile(streams, 2)).position_error.reshape(2, RECHECK_STREAMS)
        checked.append({"set": int(b), "ratio_first": float(out[b]), "ratio_rechecked": float(e[0].mean() / e[1].mean())})
        out[b] = checked[-1]["ratio_rechecked"]
    return out, checked


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=6000)
    ap.add_argument("--noise-seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/experiments/distribution_shift")
    args = ap.parse_args()
    print(run(args.n, args.seed, args.noise_seeds, args.workers, args.out)[1])


if __name__ == "__main__":
    main()
