"""Draw the experiments' figures again from their results files, without running anything: after a
change of the figure style (:mod:`dragaware.plotstyle`), or to draw a run's figure elsewhere.

Each figure's drawing function takes what its experiment writes into its results file; a results
file from before the figure's data was saved (``ratios`` for the distribution shift and the
learned-vs-exact boxplot) is reported and skipped.

    .venv/bin/python -m dragaware.experiments.redraw [--results experiments/results] [--out DIR] [NAME ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _controller_vs_planner(res: dict, png: Path) -> None:
    from .controller_vs_planner import figure

    figure(res["rows"], list(res["distributions"]), png)


def _model_mismatch(res: dict, png: Path) -> None:
    from .model_mismatch import figure

    figure(res["rows"], list(res["distributions"]), png)


def _relaxation_limit(res: dict, png: Path) -> None:
    from .relaxation_limit import _figure

    _figure(res["sets"], png, res["example"])


def _distribution_shift(res: dict, png: Path) -> None:
    from .distribution_shift import write_ratios_figure

    write_ratios_figure(res["ratios"], res["n"], png)


def _learned_vs_exact(res: dict, png: Path) -> None:
    from .learned_vs_exact import write_boxplot

    write_boxplot(res["ratios"], res["noise_seeds"], png)


# name: (results file, figure file, what the drawing needs in the results, drawing function)
FIGURES = {
    "controller_vs_planner": ("controller_vs_planner_results.json", "controller_vs_planner_ratios.png", "rows",
                              _controller_vs_planner),
    "model_mismatch": ("model_mismatch_results.json", "model_mismatch.png", "rows", _model_mismatch),
    "relaxation_limit": ("relaxation_limit_limit.json", "relaxation_limit_limit.png", "sets", _relaxation_limit),
    "learned_vs_exact": ("learned_vs_exact_results.json", "learned_vs_exact_boxplot.png", "ratios", _learned_vs_exact),
}
for _seed in (6000, 7100, 8200, 8300, 8400, 8500):
    _stem = "distribution_shift" if _seed == 6000 else f"distribution_shift_seed{_seed}"
    FIGURES[_stem] = (f"{_stem}_results.json", f"{_stem}_ratios.png", "ratios", _distribution_shift)


def redraw(names=None, results: str | Path = "experiments/results", out: str | Path | None = None) -> dict:
    """Draw the named figures (default: all of :data:`FIGURES`) from the results files in
    ``results`` into ``out`` (default: beside them); returns {name: the figure's path, or why not}."""
    import matplotlib

    matplotlib.use("Agg")
    results = Path(results)
    out = Path(out) if out is not None else results
    out.mkdir(parents=True, exist_ok=True)
    unknown = sorted(set(names or ()) - set(FIGURES))
    if unknown:
        raise ValueError(f"no figure called {', '.join(unknown)}; the figures: {', '.join(FIGURES)}")
    done = {}
    for name in names or FIGURES:
        source, png, needs, draw = FIGURES[name]
        path = results / source
        if not path.exists():
            done[name] = f"skipped: no {path}"
            continue
        res = json.loads(path.read_text())
        if needs not in res:
            done[name] = f"skipped: {source} has no {needs!r} (written before the figure's data was saved; run it again)"
            continue
        draw(res, out / png)
        done[name] = str(out / png)
    return done


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"figures to draw (default all): {', '.join(FIGURES)}")
    ap.add_argument("--results", default="experiments/results", help="the folder of results files")
    ap.add_argument("--out", default=None, help="where the figures go (default: the results folder)")
    args = ap.parse_args(argv)
    try:
        done = redraw(args.names or None, args.results, args.out)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    for name, what in done.items():
        print(f"{name}: {what}")


if __name__ == "__main__":
    main()
