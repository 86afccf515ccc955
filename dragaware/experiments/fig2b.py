"""Figure 2b: ours / min-snap tracking cost over the test sets for each rho_bar in {0, 0.1, 0.5, 1}.

For each rho_bar, the paper's planner (PGD, default weight) with that rho_bar's model plans every
test set; both plans are flown (SE(3), motor noise, paired streams) and the ratio of the tracking
cost cost(rho_bar) (the label the model was trained on) is taken. Left: the ratios as boxplots.
Right: the ratio against min-snap's own cost, the paper's observation being large gains where
min-snap's cost is high and a ratio near 1 where it is low; ``by_minsnap_cost_half`` puts a number
on it (median ratio on the sets below and above the median min-snap cost). Writes fig2b.png,
fig2b.pdf, fig2b.json.

    .venv/bin/python experiments/fig2b.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import write_json
from .cli_common import figure_main
from .paper_setup import (FULL, OURS, RHO_BARS, RunSize, fly, learned_plans, minsnap_baseline, models_or_bundled,
                          save_figure, use_agg)

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def _stats(ratio, base_cost):
    low = base_cost <= np.median(base_cost)
    q25, q50, q75 = np.quantile(ratio, [0.25, 0.5, 0.75])
    return {"median_ratio": float(q50), "q25_ratio": float(q25), "q75_ratio": float(q75),
            "fraction_improved": float(np.mean(ratio < 1)), "max_ratio": float(ratio.max()),
            "by_minsnap_cost_half": {"low": float(np.median(ratio[low])), "high": float(np.median(ratio[~low]))}}


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None, progress: bool = True) -> dict:
    use_agg()
    import matplotlib.pyplot as plt
    from tqdm.auto import tqdm

    out = Path(out)
    models = models_or_bundled(models)
    b = minsnap_baseline(size.test_sets)
    d, base = b.durations, b.flights
    per, ratios = {}, {}
    for r in tqdm(RHO_BARS, desc="fig2b: rho_bar", unit="model", disable=not progress):
        C, status, _ = learned_plans(size.test_sets, OURS["planner"], str(models[r]), OURS["weight"])
        flown = fly(C, d)
        ratio = flown.cost(r) / base.cost(r)
        ratios[r] = (ratio, base.cost(r))
        per[f"{r:g}"] = dict(_stats(ratio, base.cost(r)),
                             position_error=_stats(flown.position_error / base.position_error, base.position_error),
                             crashes=int(flown.crashed.sum()), minsnap_crashes=int(base.crashed.sum()),
                             fallbacks=int(sum(s["fallback"] for s in status)))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.8))
    ax1.boxplot([ratios[r][0] for r in RHO_BARS], whis=(0, 100))  # whiskers at the extremes, as the paper
    ax1.set_xticks(range(1, len(RHO_BARS) + 1), [f"rho_bar = {r:g}" for r in RHO_BARS])
    ax1.axhline(1.0, color="k", lw=0.8)
    ax1.set_yscale("log")
    ax1.set_ylabel("tracking cost cost(rho_bar), ours / min-snap")
    ax1.set_title(f"{size.test_sets} test sets, PGD, w = {OURS['weight']:g}\n(boxes: quartiles and median; whiskers: min and max)",
                  fontsize=10)
    for r, colour in zip(RHO_BARS, COLOURS):
        ax2.loglog(ratios[r][1], ratios[r][0], ".", color=colour, ms=4, alpha=0.7, label=f"rho_bar = {r:g}")
    ax2.axhline(1.0, color="k", lw=0.8)
    ax2.set_xlabel("min-snap's tracking cost cost(rho_bar): the sum over the 100 Hz samples of\n"
                   "|p - p_ref|^2 (m^2) + |v - v_ref|^2 ((m/s)^2) + yaw error^2 (rad^2) + rho_bar x effort (N^2)")
    ax2.set_ylabel("tracking cost, ours / min-snap")
    ax2.set_title("each test set: where the gain is", fontsize=10)
    ax2.legend(fontsize=10, markerscale=3)
    ax2.xaxis.set_minor_formatter(plt.NullFormatter())  # the minor labels of a log axis crowd each other
    fig.tight_layout(w_pad=3)
    files = save_figure(fig, out, "fig2b")
    res = {"test_sets": size.test_sets, "planner": OURS["planner"], "weight": OURS["weight"], "per_rho_bar": per,
           "files": files}
    write_json(out / "fig2b.json", res)
    return res


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
