"""How well the learned penalty predicts the closed loop's tracking cost on fresh test flights.

A test set of the paper's evaluation distribution (yaw keyframes zero), seeded apart from the
training data, is collected; each model predicts cost(rho_bar) from the min-snap coefficients.
Reports Spearman's rank correlation and R^2 of log cost per rho_bar (one JSON line, results.json)
and a predicted-vs-true scatter plot (scatter.png).

    .venv/bin/python experiments/model_quality.py [--n 2000] [--seed 1000] [--out out/experiments/model_quality]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

import dragaware as da
from dragaware.io import save_figure, write_json
from dragaware.sim.rollout import RHO_BARS
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.sampling import SamplerConfig


def model_quality(n: int = 2000, seed: int = 1000, out: str | Path = "out/experiments/model_quality", models=None,
                  workers: int = 2) -> dict:
    """Evaluate models ({rho_bar: model folder}, default the bundled ones) on a fresh test set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    models = models or {r: da.bundled_model(r, "paper") for r in RHO_BARS}
    test = collect(CollectConfig(n=n, seed=seed, sampler=SamplerConfig.test_set()), out / "testset", workers=workers)
    results = {"test_flights": len(test), "test_seed": seed, "motor_noise": test.configuration["motor_noise"], "per_rho_bar": {}}
    from dragaware import plotstyle

    plotstyle.apply()
    rows = (len(models) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(plotstyle.WIDTH_IN, 3.4 * rows + 0.2), squeeze=False)
    for ax in axes.flat[len(models):]:
        ax.set_visible(False)
    for ax, (r, path) in zip(axes.flat, models.items()):
        model = da.TrackingCostModel.load(path)
        pred, true = model.predict(test.vectors), test.cost(r)
        lp, lt = np.log(pred), np.log(true)
        r2 = 1 - np.sum((lp - lt) ** 2) / np.sum((lt - lt.mean()) ** 2)
        results["per_rho_bar"][f"{r:g}"] = {"spearman": float(spearmanr(pred, true).statistic), "r2_log_cost": float(r2),
                                           "rmse_log_cost": float(np.sqrt(np.mean((lp - lt) ** 2))), "model": Path(path).name}
        ax.loglog(true, pred, ".", ms=2, alpha=0.5, color=plotstyle.series(0))
        lim = [min(true.min(), pred.min()), max(true.max(), pred.max())]
        ax.plot(lim, lim, "--", color=plotstyle.INK, lw=0.8, label="predicted = true")
        ax.set_xlabel(f"true cost(rho_bar = {r:g})")
        ax.set_ylabel("predicted")
        ax.set_title(f"Spearman {results['per_rho_bar'][f'{r:g}']['spearman']:.3f}, R^2(log) {r2:.3f}")
        ax.legend(loc="upper left")
    fig.tight_layout()
    save_figure(fig, out / "scatter.png", dpi=130)
    plt.close(fig)
    write_json(out / "results.json", results)
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/experiments/model_quality")
    args = ap.parse_args()
    print(json.dumps(model_quality(args.n, args.seed, args.out, workers=args.workers)))


if __name__ == "__main__":
    main()
