"""Figure 2a: cumulative position error over time on the showcase, min-snap, minsnap+drag and ours.

The cumulative error at time t is the sum of |p - p_ref|^2 over the samples up to t (m^2), so its
last value is the evaluation metric ``position_error``. The reduction printed is
1 - ours / baseline on that metric (the paper reports about 83% on its showcase). One showcase is
one draw, so ``saturating_sets`` gives the same reduction over every test set on which min-snap
saturates (median, quartiles, best, worst) and on the set where it saturates most. Writes fig2a.png, fig2a.pdf, fig2a.json.

    .venv/bin/python experiments/fig2a.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plotstyle
from ..io import write_json
from .cli_common import figure_main
from .paper_setup import FULL, TEXT, Profile, RunSize, fly, minsnap_baseline, ours, save_figure, use_agg
from .showcase import METHOD, pick_extreme, showcase, summary


def _saturating_sets(size: RunSize, models, profile: Profile = TEXT) -> dict:
    """1 - ours / min-snap position error over the test sets on which min-snap saturates."""
    b = minsnap_baseline(size.test_sets, profile)
    d, base = b.durations, b.flights
    C, _, _ = ours(size.test_sets, models, profile)
    sat = base.saturated_fraction > 0
    if not sat.any():
        return {"sets": 0, "median": float("nan"), "q25": float("nan"), "q75": float("nan"), "best": float("nan"),
                "worst": float("nan")}
    flown = fly(C, d, profile=profile)
    red_all = 1.0 - flown.position_error / base.position_error
    red = red_all[sat]
    q25, q50, q75 = np.quantile(red, [0.25, 0.5, 0.75])
    j = pick_extreme(base.saturated_fraction)
    return {"sets": int(sat.sum()), "of": len(d), "median": float(q50), "q25": float(q25), "q75": float(q75),
            "best": float(red.max()), "worst": float(red.min()),
            "largest_saturation_set": {"test_set": j, "minsnap_saturated_fraction": float(base.saturated_fraction[j]),
                                       "reduction_vs_minsnap": float(red_all[j]),
                                       "crashed": {"minsnap": bool(base.crashed[j]), "ours": bool(flown.crashed[j])}}}


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None, verbose: bool = True,
        profile: Profile = TEXT) -> dict:
    use_agg()
    import matplotlib.pyplot as plt

    out = Path(out)
    sc = showcase(size, models, profile)
    err = sc.flights["ours"].position_error
    reduction = {b: 1.0 - err / sc.flights[b].position_error for b in ("minsnap", "minsnap+drag")}
    spread = _saturating_sets(size, models, profile)
    # above: all three on a log axis (minsnap+drag can be orders of magnitude off); below: min-snap
    # and ours on a linear axis, where the difference the figure is about can be read
    plotstyle.apply()
    fig, (ax, lin) = plt.subplots(2, 1, figsize=(plotstyle.WIDTH_IN, 7.5), sharex=True)
    for name, f in sc.flights.items():
        cum = np.cumsum(f.position_error_per_sample)
        colour = plotstyle.colour(METHOD[name])
        ax.plot(f.t, cum, color=colour, label=f"{name}: {cum[-1]:.3g} m^2")
        if name != "minsnap+drag":
            lin.plot(f.t, cum, color=colour, label=f"{name}: {cum[-1]:.3g} m^2")
    for a in (ax, lin):
        for j, tk in enumerate(sc.t_keyframes):
            a.axvline(tk, color=plotstyle.REFERENCE_LINE, lw=0.8, ls=":", zorder=0, label="keyframe times" if j == 0 else None)
        a.legend(loc="upper left")
    lin.set_xlabel("t (s)")
    ax.set_ylabel("cumulative position error (m^2)")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-4)
    ax.set_title("all three flights (log scale)")
    lin.set_ylabel("cumulative position error (m^2)")
    lin.set_title(f"min-snap and ours (linear): ours {reduction['minsnap']:.0%} below min-snap")
    fig.suptitle(f"Figure 2a: test set {sc.index}, flown with the SE(3) controller;\n"
                 f"ours {reduction['minsnap+drag']:.0%} below minsnap+drag")
    fig.tight_layout()
    files = save_figure(fig, out, "fig2a")
    res = dict(summary(sc), reduction_vs=reduction, saturating_sets=spread, files=files)
    write_json(out / "fig2a.json", res)
    if verbose:
        print(f"fig2a: test set {sc.index}, reduction of the position error by ours: {reduction['minsnap']:.1%} vs min-snap, "
              f"{reduction['minsnap+drag']:.1%} vs minsnap+drag (paper: about 83%); over the "
              f"{spread['sets']} test sets where min-snap saturates: median {spread['median']:.1%}, "
              f"best {spread['best']:.1%}, worst {spread['worst']:.1%}")
    return res


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
