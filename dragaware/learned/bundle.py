"""``make models``: the bundled models, rebuilt from scratch by our own pipeline.

Collects the paper's 200,000-flight training set (seed 0, the paper's distribution and motor noise
of the crazyflie-paper preset), trains one network per rho_bar in {0, 0.1, 0.5, 1} with the paper's
settings (1000 epochs), two at a time, and writes them into ``dragaware/data/models/rho_<r>/``
with ``build.json`` recording the commands' settings and wall times.

    python -m dragaware.learned.bundle [--n 200000] [--epochs 1000] [--workers 2] [--work out/models]
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from importlib import resources
from pathlib import Path

from ..io import write_json
from ..sim.rollout import RHO_BARS
from ..processes import process_pool
from .collect import CollectConfig, collect
from .dataset import Dataset
from .training import TrainConfig, train


def bundled_dir() -> Path:
    return Path(str(resources.files("dragaware").joinpath("data", "models")))


def model_dirname(rho_bar: float) -> str:
    return f"rho_{rho_bar:g}"


def _train_one(dataset_dir: str, rho_bar: float, epochs: int, out: str) -> float:
    t0 = time.perf_counter()
    Path(out).mkdir(parents=True, exist_ok=True)
    model = train(Dataset(dataset_dir), rho_bar, TrainConfig(epochs=epochs), progress=False, loss_plot=str(Path(out) / "loss.png"))
    model.save(out)
    return time.perf_counter() - t0


def build_models(n: int, epochs: int, workers: int, work: Path):
    """Collect n training flights (seed 0) into work/train and train one model per rho_bar into
    work/rho_<r>/; returns (dataset, collect seconds, {rho_bar: train seconds}, total train seconds)."""
    t0 = time.perf_counter()
    data = collect(CollectConfig(n=n, seed=0), work / "train", workers=workers)
    t_collect = time.perf_counter() - t0
    print(f"collected {len(data)} flights in {t_collect:.0f} s")
    t1 = time.perf_counter()
    with process_pool(workers) as pool:
        futures = {r: pool.submit(_train_one, str(work / "train"), r, epochs, str(work / model_dirname(r))) for r in RHO_BARS}
        seconds = {f"{r:g}": f.result() for r, f in futures.items()}
    return data, t_collect, seconds, time.perf_counter() - t1


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--epochs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", default="out/models")
    args = ap.parse_args(argv)
    work = Path(args.work)
    data, t_collect, seconds, t_train = build_models(args.n, args.epochs, args.workers, work)
    target = bundled_dir()
    target.mkdir(parents=True, exist_ok=True)
    for r in RHO_BARS:
        dest = target / model_dirname(r)
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(work / model_dirname(r), dest)
    write_json(target / "build.json", {
        "command": "make models", "flights": args.n, "epochs": args.epochs, "workers": args.workers,
        "dataset_sha256": data.sha256, "collect_seconds": t_collect, "train_seconds_total": t_train,
        "train_seconds_per_model": seconds,
    })
    print(f"trained {len(RHO_BARS)} models in {t_train:.0f} s -> {target}")
    print(json.dumps(seconds))


if __name__ == "__main__":
    main()
