"""``make models``: the bundled models, rebuilt from scratch by our own pipeline, for two recipes.

* ``paper``: the paper's 200,000-flight training set (seed 0, the paper's distribution, min-snap
  references, the crazyflie-paper preset's motor noise) and the paper's training (SGD, 1000
  epochs), into ``dragaware/data/models/paper/rho_<r>/``;
* ``paper-code``: the same as ``paper`` where the paper's code differs from its text: its sampler
  (:meth:`~dragaware.learned.sampling.SamplerConfig.paper_code`), RotorPy's bounded min-snap
  references (v_max 3 m/s, yaw rate 2 pi rad/s) and its labels (start heading yaw 0, the yaw error
  unwrapped: :data:`~dragaware.sim.closed_loop.PAPER_CODE_CLOSED_LOOP`), into
  ``dragaware/data/models/paper-code/rho_<r>/``; ``dragaware reproduce --profile code`` uses them;
* ``planner-aware`` (ours, the default models): 120,000 noiseless flights (seed 1) of references
  where the planners look (:data:`~dragaware.learned.references.PLANNER_AWARE_REFERENCES`) with
  their labels' null-space gradients, inputs relative to the first keyframe, a 256-256-64 network
  fitting values and gradients by Adam, the best validation epoch kept
  (:data:`~dragaware.learned.training.PLANNER_AWARE_TRAINING`), and the default planning weight
  chosen on training-distribution sets (:func:`choose_weight`), into ``dragaware/data/models/rho_<r>/``;
* ``robust`` (ours): the planner-aware recipe with every label flown on a vehicle drawn from the
  ``crazyflie`` uncertainty set (the model or one of its ten corners, per (seed, index):
  :attr:`~dragaware.learned.collect.CollectConfig.uncertainty`), so the network learns the
  tracking cost's mean over the set; rho_bar = 0 only, into ``dragaware/data/models/robust/rho_0/``
  (``robust:0``).

One network per rho_bar in {0, 0.1, 0.5, 1} (``robust``: 0), two trained at a time; ``build.json`` beside the
models records the settings and the wall times.

    python -m dragaware.learned.bundle [--recipe all|both|paper|paper-code|planner-aware] [--workers 2] [--work out/models]
        [--n FLIGHTS] [--epochs EPOCHS] [--target DIR]   (robust: --recipe robust)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np

from ..io import write_json
from ..sim.rollout import RHO_BARS
from ..processes import process_pool
from .collect import CollectConfig, collect
from .dataset import Dataset
from .references import PLANNER_AWARE_REFERENCES
from .training import PLANNER_AWARE_TRAINING, TrainConfig, train

RECIPES = ("planner-aware", "paper", "paper-code", "robust")
CHOICES = {"all": RECIPES[:3], "both": ("planner-aware", "paper"), **{r: (r,) for r in RECIPES}}
ROBUST_UNCERTAINTY = "crazyflie"  # the set the robust recipe's labels are drawn from
WEIGHTS = (1e3, 3e3, 1e4, 3e4, 1e5)  # candidates for a planner-aware model's default weight
WEIGHT_SETS, WEIGHT_SEED = 200, 11  # training-distribution keyframe sets that choose it (not a test seed)


def bundled_dir(recipe: str = "planner-aware") -> Path:
    base = Path(str(resources.files("dragaware").joinpath("data", "models")))
    return base if recipe == "planner-aware" else base / recipe


def recipe_rho_bars(recipe: str) -> tuple[float, ...]:
    """The rho_bar values a recipe trains a model for."""
    return (0.0,) if recipe == "robust" else RHO_BARS


def model_dirname(rho_bar: float) -> str:
    return f"rho_{rho_bar:g}"


def collect_config(recipe: str, n: int | None = None) -> CollectConfig:
    if recipe == "paper":
        return CollectConfig(n=n or 200_000, seed=0)
    if recipe == "paper-code":
        from ..planners.bounded_minsnap import V_MAX, YAW_RATE_MAX
        from ..sim.closed_loop import PAPER_CODE_CLOSED_LOOP
        from .sampling import SamplerConfig

        return CollectConfig(n=n or 200_000, seed=0, closed_loop=PAPER_CODE_CLOSED_LOOP, sampler=SamplerConfig.paper_code(),
                             minsnap_bounds=(V_MAX, YAW_RATE_MAX))
    return CollectConfig(n=n or 120_000, seed=1, shard_size=2000, motor_noise=0.0, references=PLANNER_AWARE_REFERENCES,
                         gradients=True, uncertainty=ROBUST_UNCERTAINTY if recipe == "robust" else None)


def train_config(recipe: str, epochs: int | None = None) -> TrainConfig:
    given = {} if recipe in ("paper", "paper-code") else dict(PLANNER_AWARE_TRAINING)  # robust: as planner-aware
    if epochs is not None:
        given["epochs"] = epochs
    return TrainConfig(**given)


def choose_weight(model, n: int = WEIGHT_SETS, seed: int = WEIGHT_SEED) -> dict:
    """The weight in :data:`WEIGHTS` with the lowest median position error / min-snap's of PGD plans,
    verified as ``da.plan`` verifies them but noiselessly only (the iterate kept by
    :func:`~dragaware.planners.verdict.verified_choice` without its noise check, as when the
    bundled models chose theirs), on n keyframe sets of the training distribution; the medians per
    weight."""
    from .. import spline
    from ..planners import plan_problem, planning_problem
    from .sampling import SamplerConfig, sample_keyframes

    kf = [sample_keyframes(SamplerConfig(), seed, i) for i in range(n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    problem = planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    loop = model.closed_loop()
    medians = {}
    for w in WEIGHTS:  # the pipeline's verification, noiselessly (as the models were built)
        _, statuses, _ = plan_problem("pgd", problem, model, w, verify=True, loop=loop, rho_bar=model.rho_bar, noise_streams=0)
        kept_error = np.array([v["candidate_position_error"] if v["kept"] == "candidate" else v["minsnap_position_error"]
                               for v in (s["verify"] for s in statuses)])
        minsnap_error = np.array([s["verify"]["minsnap_position_error"] for s in statuses])
        medians[f"{w:g}"] = float(np.median(kept_error / minsnap_error))
    best = min(medians, key=medians.get)
    return {"weight": float(best), "median_ratio_per_weight": medians, "sets": n, "seed": seed,
            "distribution": "training (yaw keyframes too)", "planner": "pgd, 30 iterations, verified (best iterate)"}


def _train_one(dataset_dir: str, rho_bar: float, recipe: str, epochs: int | None, out: str) -> float:
    t0 = time.perf_counter()
    Path(out).mkdir(parents=True, exist_ok=True)
    model = train(Dataset(dataset_dir), rho_bar, train_config(recipe, epochs), progress=False,
                  loss_plot=str(Path(out) / "loss.png"))
    if recipe in ("planner-aware", "robust"):
        model.meta["default_weight"] = choose_weight(model)
    model.meta["recipe"] = recipe
    model.save(out)
    return time.perf_counter() - t0


def build_models(n: int | None, epochs: int | None, workers: int, work: Path, recipe: str = "paper"):
    """Collect the recipe's training flights into work/train and train one model per rho_bar into
    work/rho_<r>/; returns (dataset, collect seconds, {rho_bar: train seconds}, total train seconds)."""
    t0 = time.perf_counter()
    data = collect(collect_config(recipe, n), work / "train", workers=workers)
    t_collect = time.perf_counter() - t0
    print(f"collected {len(data)} flights in {t_collect:.0f} s")
    t1 = time.perf_counter()
    with process_pool(workers) as pool:
        futures = {r: pool.submit(_train_one, str(work / "train"), r, recipe, epochs, str(work / model_dirname(r)))
                   for r in recipe_rho_bars(recipe)}
        seconds = {f"{r:g}": f.result() for r, f in futures.items()}
    return data, t_collect, seconds, time.perf_counter() - t1


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", choices=tuple(CHOICES), default="all", help="both: planner-aware and paper")
    ap.add_argument("--n", type=int, default=None, help="flights (default: the recipe's)")
    ap.add_argument("--epochs", type=int, default=None, help="epochs (default: the recipe's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", default="out/models")
    ap.add_argument("--target", default=None,
                    help="install the models here (DIR/rho_<r>/ for planner-aware, DIR/paper/rho_<r>/) instead of "
                         "into the package's bundled folder")
    args = ap.parse_args(argv)
    for recipe in CHOICES[args.recipe]:
        work = Path(args.work) / recipe
        data, t_collect, seconds, t_train = build_models(args.n, args.epochs, args.workers, work, recipe)
        target = bundled_dir(recipe) if args.target is None else Path(args.target) / ("" if recipe == "planner-aware" else recipe)
        target.mkdir(parents=True, exist_ok=True)
        for r in recipe_rho_bars(recipe):
            dest = target / model_dirname(r)
            if os.path.lexists(dest) and (dest.is_symlink() or not (dest / "model.json").is_file()):
                raise SystemExit(f"error: {dest} exists and is not a model folder; it is left as it is")
            if dest.exists():  # an earlier model: replaced
                shutil.rmtree(dest)
            shutil.copytree(work / model_dirname(r), dest)
        write_json(target / "build.json", {
            "command": " ".join(["python -m dragaware.learned.bundle", *(sys.argv[1:] if argv is None else argv)]), "recipe": recipe, "flights": len(data), "epochs": train_config(recipe, args.epochs).epochs,
            "workers": args.workers, "dataset_sha256": data.sha256, "collect_seconds": t_collect,
            "train_seconds_total": t_train, "train_seconds_per_model": seconds,
        })
        print(f"{recipe}: trained {len(recipe_rho_bars(recipe))} models in {t_train:.0f} s -> {target}")
        print(json.dumps(seconds))


if __name__ == "__main__":
    main()
