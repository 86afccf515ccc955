"""Monte Carlo collection of tracking-cost labels, shard by shard.

``compute_shard(config, index)`` is a pure function of the configuration and the shard index: it
samples the shard's flights (indices ``index * shard_size ...``), plans them with min-snap, flies
them closed-loop and returns one structured array. Every flight's randomness derives from
(seed, flight index) alone (:mod:`dragaware.learned.sampling`, :mod:`dragaware.sim.rollout`),
so a dataset does not depend on the shard size, the worker count or the order shards finish in.

``collect(config, folder)`` runs the shards (in this process or in ``workers`` processes) and
writes them with :mod:`dragaware.learned.dataset`; it resumes an interrupted run.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import spline
from ..sim.closed_loop import PAPER_CLOSED_LOOP, ClosedLoop
from ..sim.rollout import RHO_BARS, MotorNoise, RolloutOptions, rollout
from ..errors import InputError, is_seed
from ..cluster import results_as_completed, scheduler_client
from ..processes import pool_results_as_completed, process_pool
from . import dataset as ds
from .references import PAPER_REFERENCES, ReferenceRecipe, references
from .sampling import SamplerConfig, sample_plans

FORMAT = "dragaware.dataset/1"
MAX_FLIGHTS = 100_000_000
MAX_RHO_BAR = 1e6


@dataclass(frozen=True)
class CollectConfig:
    """Everything that determines a dataset's bytes.

    Attributes:
        n: number of flights.
        seed: the dataset's seed.
        shard_size: flights per shard (the last shard may be shorter).
        closed_loop: what flies (vehicle, controller with its gains, integrator, crash rule).
        rho_bars: effort weights labelled.
        motor_noise: rotor-speed noise std, rad/s (default: the vehicle preset's).
        sampler: the keyframe distribution.
        degree: polynomial degree of the min-snap references.
        references: which reference each flight flies (:mod:`dragaware.learned.references`;
            default the paper's, min-snap only).
        minsnap_bounds: (v_max m/s, yaw_rate_max rad/s): the min-snap references are RotorPy's
            bounded min-snap (:mod:`dragaware.planners.bounded_minsnap`), as the paper's code
            collects them; default None, equality-constrained min-snap.
        gradients: also record each label's gradient with respect to the decision vector,
            projected onto the null space of A c = b (the directions the planners move in), from
            the compiled adjoint of the noiseless flight (:mod:`dragaware.sim.adjoint`), so
            noiseless datasets only.
        uncertainty: where set, each flight's label is flown on a vehicle drawn from this
            :class:`~dragaware.uncertainty.UncertaintySet`: the model itself or one of the set's
            corners, uniformly, by ``default_rng([seed, index, VEHICLE_STREAM])``
            (:func:`flight_vehicles`), the controller still believing the model; the references
            are those of the model. A network fitted to such labels learns their mean over the set.
            Default None: every flight on the model.
    """

    n: int
    seed: int = 0
    shard_size: int = 5000
    closed_loop: ClosedLoop = PAPER_CLOSED_LOOP
    rho_bars: tuple[float, ...] = RHO_BARS
    motor_noise: float | None = None
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    degree: int = 7
    references: ReferenceRecipe = PAPER_REFERENCES
    gradients: bool = False
    minsnap_bounds: tuple[float, float] | None = None
    uncertainty: object = None

    def __post_init__(self):
        if self.n < 1 or self.shard_size < 1:
            raise ValueError("n and shard_size must be positive")
        if self.n > MAX_FLIGHTS:
            raise ValueError(f"at most {MAX_FLIGHTS:,} flights are collected into one dataset, got {self.n:,}")
        if not is_seed(self.seed):
            raise ValueError(f"the seed must be a non-negative integer, got {self.seed!r}")
        if not all(math.isfinite(r) and 0 <= r <= MAX_RHO_BAR for r in self.rho_bars):
            raise ValueError(f"rho_bar values must lie in [0, {MAX_RHO_BAR:g}]")
        if self.motor_noise is None:
            object.__setattr__(self, "motor_noise", float(self.closed_loop.vehicle.motor_noise_std))
        if not (math.isfinite(self.motor_noise) and self.motor_noise >= 0):
            raise ValueError("motor noise must be finite and non-negative")
        object.__setattr__(self, "rho_bars", tuple(float(r) for r in self.rho_bars))
        if self.minsnap_bounds is not None:
            bounds = tuple(float(v) for v in self.minsnap_bounds)
            if len(bounds) != 2 or not all(math.isfinite(v) and v > 0 for v in bounds):
                raise ValueError("minsnap_bounds must be (v_max, yaw_rate_max), both finite and positive")
            object.__setattr__(self, "minsnap_bounds", bounds)
        if self.gradients and self.motor_noise != 0:
            raise ValueError("gradients are those of the noiseless flight: collect them with motor noise 0")
        if self.uncertainty is not None:
            from ..uncertainty import get_uncertainty

            object.__setattr__(self, "uncertainty", get_uncertainty(self.uncertainty))
            if any(any(p.wind_m_s) for p in self.uncertainty.ensemble()):
                raise ValueError("flights are collected without wind: use an uncertainty set without it")

    @property
    def n_shards(self) -> int:
        return -(-self.n // self.shard_size)

    def shard_range(self, index: int) -> range:
        return range(index * self.shard_size, min((index + 1) * self.shard_size, self.n))

    @property
    def n_segments(self) -> int:
        return self.sampler.n_keyframes - 1

    def to_dict(self) -> dict:
        out = {
            "format": FORMAT, "n": self.n, "seed": self.seed, "shard_size": self.shard_size,
            "closed_loop": self.closed_loop.to_dict(), "closed_loop_digest": self.closed_loop.digest(),
            "rho_bars": list(self.rho_bars), "motor_noise": self.motor_noise, "sampler": self.sampler.to_dict(),
            "segments": self.n_segments, "degree": self.degree,
        }
        if not self.references.is_paper:  # the paper's datasets keep the manifest they always had
            out["references"] = self.references.to_dict()
        if self.gradients:  # datasets without them keep the manifest they always had
            out["gradients"] = GRADIENTS
        if self.minsnap_bounds is not None:  # likewise
            out["minsnap_bounds"] = {"v_max_m_s": self.minsnap_bounds[0], "yaw_rate_max_rad_s": self.minsnap_bounds[1]}
        if self.uncertainty is not None:  # likewise
            out["uncertainty"] = {**self.uncertainty.to_dict(), "vehicles": [p.to_dict() for p in self.vehicles()],
                                  "draw": VEHICLE_DRAW}
        return out

    def vehicles(self) -> tuple:
        """The perturbations flights are flown on: the model itself first, then the uncertainty
        set's corners (the model alone where no set is given)."""
        from ..uncertainty import Perturbation

        return (Perturbation(),) + (() if self.uncertainty is None else self.uncertainty.ensemble())


VEHICLE_STREAM = 5
VEHICLE_DRAW = "uniform over vehicles, numpy default_rng([seed, index, 5]).integers(len(vehicles))"


def flight_vehicles(config: CollectConfig, flights) -> np.ndarray:
    """(B,) index into ``config.vehicles()`` of the vehicle each flight is flown on; a pure function of
    (seed, flight index)."""
    n = len(config.vehicles())
    if n == 1:
        return np.zeros(len(flights), dtype=np.int64)
    return np.array([np.random.default_rng([config.seed, int(i), VEHICLE_STREAM]).integers(n) for i in flights], dtype=np.int64)


GRADIENTS = ("d label / d c per rho_bar (rows as labels), projected onto the null space of A c = b "
             "(the Euclidean projector), of the noiseless flight, by the compiled adjoint")


def shard_dtype(config: CollectConfig) -> np.dtype:
    """One record per flight (see :class:`dragaware.learned.dataset.Dataset`)."""
    return ds.record_dtype(config.to_dict())


def compute_shard(config: CollectConfig, index: int, threads: int | None = None) -> np.ndarray:
    """The records of shard ``index``: a pure function of (config, index)."""
    flights = config.shard_range(index)
    if len(flights) == 0:
        raise ValueError(f"shard {index} is out of range (n_shards = {config.n_shards})")
    points, yaw, durations, C = sample_plans(config.sampler, config.seed, flights, config.degree, config.minsnap_bounds)
    kind = problem = None
    if not config.references.is_paper or config.gradients:
        from ..planners.problem import planning_problem

        problem = planning_problem(points, yaw, durations, config.degree, config.minsnap_bounds)
    if not config.references.is_paper:
        vectors, kind = references(config.references, problem, config.seed, flights, config.closed_loop, threads)
        C = spline.vector_to_coefficients(vectors, config.n_segments, config.degree)
    out = np.zeros(len(flights), dtype=shard_dtype(config))
    vectors = spline.coefficients_to_vector(C)
    members = flight_vehicles(config, flights)
    for m, perturbation in enumerate(config.vehicles()):  # one batched flight per vehicle
        rows = np.flatnonzero(members == m)
        if rows.size == 0:
            continue
        loop = perturbation.loop(config.closed_loop)
        result = rollout(C[rows], durations[rows], loop, MotorNoise(config.motor_noise, config.seed, np.asarray(flights)[rows]),
                         config.rho_bars, RolloutOptions(record=False, threads=threads))
        out["labels"][rows] = result.labels
        out["position_error"][rows] = result.position_error
        out["saturated_fraction"][rows] = result.saturated_fraction
        out["crashed"][rows] = result.crashed
        if config.gradients:
            out["gradients"][rows] = _label_gradients(config, loop, problem.P[rows], vectors[rows], durations[rows],
                                                      result.labels, threads)
    out["index"] = np.asarray(flights)
    out["vector"] = vectors
    out["durations"] = durations
    out["keyframes"] = np.concatenate([points, yaw[..., None]], axis=-1)
    if kind is not None:
        out["reference"] = kind
    for name in ("vector", "labels", "position_error", "saturated_fraction", "durations", "keyframes") + (
            ("gradients",) if config.gradients else ()):
        if not np.isfinite(out[name]).all():
            raise RuntimeError(f"shard {index}: non-finite {name} (a bug: labels are finite by construction)")
    return out


def _label_gradients(config: CollectConfig, loop, P, vectors, durations, labels, threads) -> np.ndarray:
    """(B, n_rho, n_c): each label's gradient (flown by ``loop``) projected onto null(A) by the
    projectors ``P`` (B, n_c, n_c). The cost is affine in rho_bar, so two adjoint passes (rho_bar 0
    and 1) give every label's."""
    from ..sim.adjoint import flight_gradients

    fg = flight_gradients(loop, config.degree)
    g0, g1 = (fg(vectors, durations, r, threads) for r in (0.0, 1.0))
    for k, rho in enumerate(config.rho_bars):  # the adjoint flies the simulator's own step
        if not np.allclose(g0.value + rho * (g1.value - g0.value), labels[:, k], rtol=1e-10, atol=0):
            raise RuntimeError("the adjoint's flight differs from the simulator's (a bug)")
    grads = g0.gradient[:, None] + np.asarray(config.rho_bars)[None, :, None] * (g1.gradient - g0.gradient)[:, None]
    return np.einsum("bij,bkj->bki", P, grads)


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def collect(config: CollectConfig, folder, workers: int = 1, progress: bool = True,
            scheduler: str | None = None) -> "ds.Dataset":
    """Collect (or finish collecting) a dataset into ``folder``; returns it.

    A rerun into the same folder verifies the finished shards by sha256, recomputes corrupt or
    missing ones and skips the rest; a folder holding another configuration is refused.
    ``scheduler``: address of a Dask distributed scheduler; the shards are then computed on its
    workers and written here, byte-identical to a local run (see :mod:`dragaware.cluster`).
    """
    with scheduler_client(scheduler) as client:
        return _collect(config, folder, workers, progress, client)


def _collect(config: CollectConfig, folder, workers: int, progress: bool, client) -> "ds.Dataset":
    if not str(folder):
        raise InputError("the dataset folder name is empty")
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create dataset folder {str(folder)!r}: {exc}") from None
    with ds.exclusive(folder):
        return _collect_locked(config, folder, workers, progress, client)


def _collect_locked(config: CollectConfig, folder: Path, workers: int, progress: bool, client) -> "ds.Dataset":
    cfg = json.loads(json.dumps(config.to_dict()))
    existing = ds.read_manifest(folder)
    if existing is None and any(folder.glob("shard_*.npy")):
        raise InputError(f"{str(folder)!r} holds shards but no manifest; use an empty folder")
    if existing is not None and existing["configuration"] != cfg:
        diff = sorted(k for k in set(cfg) | set(existing["configuration"]) if cfg.get(k) != existing["configuration"].get(k))
        raise InputError(f"{str(folder)!r} holds a dataset of another configuration (differs in {', '.join(diff)}); use another folder")
    ds.remove_stale_temporaries(folder)
    done = ds.verified_shards(folder, existing) if existing else {}
    ds.write_manifest(folder, ds.manifest(cfg, done, config.n_shards))
    todo = [i for i in range(config.n_shards) if i not in done]

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.n, initial=sum(e["n"] for e in done.values()), unit="flight",
                   desc="collecting", smoothing=0.1, dynamic_ncols=True)

    def finish(index: int, records: np.ndarray) -> None:
        done[index] = {"file": ds.shard_name(index), "sha256": ds.write_shard(folder, index, records), "n": len(records)}
        ds.write_manifest(folder, ds.manifest(cfg, done, config.n_shards))
        if bar is not None:
            bar.update(len(records))

    try:
        if todo and client is not None:
            for i, records in results_as_completed(client, compute_shard, [(config, i) for i in todo], todo):
                finish(i, records)
        elif todo and workers <= 1:
            for i in todo:
                finish(i, compute_shard(config, i))
        elif todo:
            _warm_compile(config)
            threads = threads_per_worker(workers)
            with process_pool(workers) as pool:
                for i, records in pool_results_as_completed(pool, compute_shard, [(config, i, threads) for i in todo], todo):
                    finish(i, records)
    finally:
        if bar is not None:
            bar.close()
    result = ds.Dataset(folder)
    ds.write_report(result)
    return result


def _warm_compile(config: CollectConfig) -> None:
    """Build the compiled simulator once here, so worker processes only load it from the cache."""
    from ..sim.flyers import flyer

    for perturbation in config.vehicles():
        flyer(perturbation.loop(config.closed_loop), config.degree)
