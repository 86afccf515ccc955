"""Figure 2b: ours / min-snap tracking cost over the test sets for each rho_bar in {0, 0.1, 0.5, 1}.

For each rho_bar, the profile's planner with that rho_bar's model plans every test set, and the
ratio to min-snap is taken in two ways:

* **ours** (left): both plans flown on the same motor-noise stream per set (a paired comparison),
  the ratio of the tracking cost cost(rho_bar), the label the model was trained on; whiskers at the
  extremes;
* **the paper's code's** (middle): the ratio of the summed squared position error, each method
  flown on noise of its own (min-snap on ``SEED``'s streams, the rho_bar model's plans on those of
  ``SEED + 1 + k``), the ratios outside [Q1 - 1.5 IQR, Q3 + 1.5 IQR] removed before the boxplot.

Right: the first ratio against min-snap's own cost, the paper's observation being large gains
where min-snap's cost is high and a ratio near 1 where it is low; ``by_minsnap_cost_half`` puts a
number on it (median ratio on the sets below and above the median min-snap cost). Writes
fig2b.png, fig2b.pdf, fig2b.json.

    .venv/bin/python experiments/fig2b.py [--size full|quick|tiny] [--profile text|code] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plotstyle
from ..io import write_json
from .cli_common import figure_main
from .paper_setup import FULL, RHO_BARS, SEED, TEXT, Profile, RunSize, fly, minsnap_baseline, ours, save_figure, use_agg

def _stats(ratio, base_cost):
    low = base_cost <= np.median(base_cost)
    q25, q50, q75 = np.quantile(ratio, [0.25, 0.5, 0.75])
    return {"median_ratio": float(q50), "q25_ratio": float(q25), "q75_ratio": float(q75),
            "fraction_improved": float(np.mean(ratio < 1)), "max_ratio": float(ratio.max()),
            "by_minsnap_cost_half": {"low": float(np.median(ratio[low])), "high": float(np.median(ratio[~low]))}}


def iqr_kept(x: np.ndarray) -> np.ndarray:
    """Which entries lie within [Q1 - 1.5 IQR, Q3 + 1.5 IQR] (the interquartile rule)."""
    q1, q3 = np.quantile(x, [0.25, 0.75])
    return (x >= q1 - 1.5 * (q3 - q1)) & (x <= q3 + 1.5 * (q3 - q1))


def _code_stats(ratio: np.ndarray) -> dict:
    kept = iqr_kept(ratio)
    q25, q50, q75 = np.quantile(ratio[kept], [0.25, 0.5, 0.75])
    return {"median_ratio": float(q50), "q25_ratio": float(q25), "q75_ratio": float(q75), "kept": int(kept.sum()),
            "removed": int((~kept).sum()), "fraction_improved_kept": float(np.mean(ratio[kept] < 1)),
            "median_ratio_all": float(np.median(ratio))}


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None, progress: bool = True,
        profile: Profile = TEXT) -> dict:
    use_agg()
    import matplotlib.pyplot as plt
    from tqdm.auto import tqdm

    out = Path(out)
    b = minsnap_baseline(size.test_sets, profile)
    d, base = b.durations, b.flights
    per, ratios, code_ratios = {}, {}, {}
    for k, r in enumerate(tqdm(RHO_BARS, desc="fig2b: rho_bar", unit="model", disable=not progress)):
        C, status, _ = ours(size.test_sets, models, profile, r)
        flown = fly(C, d, profile=profile)
        ratio = flown.cost(r) / base.cost(r)
        ratios[r] = (ratio, base.cost(r))
        own_noise = fly(C, d, profile=profile, seed=SEED + 1 + k)
        code_ratios[r] = own_noise.position_error / base.position_error
        per[f"{r:g}"] = dict(_stats(ratio, base.cost(r)),
                             position_error=_stats(flown.position_error / base.position_error, base.position_error),
                             paper_code_metric=_code_stats(code_ratios[r]),
                             crashes=int(flown.crashed.sum()), minsnap_crashes=int(base.crashed.sum()),
                             fallbacks=int(sum(s["fallback"] for s in status)))
    planner = {"pgd": "PGD (30 iterations)", "accelerated-pgd": "accelerated PGD (100 iterations)"}.get(profile.planner, profile.planner)
    plotstyle.apply()
    fig, (ax1, ax3, ax2) = plt.subplots(3, 1, figsize=(plotstyle.WIDTH_IN, 13.5), gridspec_kw={"height_ratios": (1, 1, 1.25)})
    ticks = [f"rho_bar = {r:g}" for r in RHO_BARS]
    shades = [plotstyle.series(k) for k in range(len(RHO_BARS))]  # a colour per rho_bar, as in (c)
    plotstyle.boxplot(ax1, [ratios[r][0] for r in RHO_BARS], shades, whis=(0, 100))  # whiskers at the extremes, as the paper
    ax1.set_xticks(range(1, len(RHO_BARS) + 1), ticks)
    ax1.axhline(1.0, color=plotstyle.INK, lw=0.8)
    ax1.set_yscale("log")
    ax1.set_ylabel("tracking cost cost(rho_bar),\nours / min-snap")
    ax1.set_title(f"(a) ours: cost(rho_bar), the same noise for both; {size.test_sets} test sets\n({profile.name} profile), "
                  f"{planner}, w = {profile.weight:g}; boxes: quartiles and median,\nwhiskers: min and max")
    plotstyle.boxplot(ax3, [code_ratios[r][iqr_kept(code_ratios[r])] for r in RHO_BARS], shades, whis=(0, 100))
    ax3.set_xticks(range(1, len(RHO_BARS) + 1), ticks)
    ax3.axhline(1.0, color=plotstyle.INK, lw=0.8)
    ax3.set_ylabel("summed squared position error,\nours / min-snap")
    removed = ", ".join(f"{per[f'{r:g}']['paper_code_metric']['removed']}" for r in RHO_BARS)
    ax3.set_title("(b) the paper's code's: position error, noise of its own for each;\n"
                  f"outliers removed by the 1.5 IQR rule ({removed} of {size.test_sets} per box);\n"
                  "whiskers: the extremes of what is left")
    for k, r in enumerate(RHO_BARS):
        ax2.loglog(ratios[r][1], ratios[r][0], ".", color=plotstyle.series(k), ms=4, alpha=0.7, label=f"rho_bar = {r:g}")
    ax2.axhline(1.0, color=plotstyle.INK, lw=0.8)
    ax2.set_xlabel("min-snap's tracking cost cost(rho_bar): the sum over the 100 Hz samples of\n"
                   "|p - p_ref|^2 (m^2) + |v - v_ref|^2 ((m/s)^2) + yaw error^2 (rad^2)\n+ rho_bar x effort (N^2)")
    ax2.set_ylabel("tracking cost, ours / min-snap")
    ax2.set_title("(c) each test set: where the gain is")
    ax2.legend(markerscale=3)
    ax2.xaxis.set_minor_formatter(plt.NullFormatter())  # the minor labels of a log axis crowd each other
    fig.tight_layout(h_pad=2)
    files = save_figure(fig, out, "fig2b")
    res = {"test_sets": size.test_sets, "profile": profile.name, "planner": profile.planner, "weight": profile.weight,
           "per_rho_bar": per, "files": files}
    write_json(out / "fig2b.json", res)
    return res


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
