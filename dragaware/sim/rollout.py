"""The batched closed-loop simulator: many spline references flown at once at 100 Hz.

Every flight follows its closed loop (:class:`~dragaware.sim.closed_loop.ClosedLoop`): it starts
in the closed loop's start state and is sampled on its schedule; at every sample the controller
computes a rotor command from the state, the command is held for one sample period, and motor
noise (if any) is added to the rotor speeds afterwards. The step itself is one CasADi function
evaluated over the batch by a compiled or an evaluator backend (:mod:`dragaware.sim.flyers`);
this module only sets the batch up.

Crashes (the closed loop's crash rule): a flight whose state or sample is non-finite, or whose
state is beyond the speed or body-rate limit, is stopped at that sample and flagged ``crashed``. The
sample where the limit is found is kept (as RotorPy keeps it) when it is finite. Its labels stay
finite and are never cheaper than flying on: the cost so far plus, for every remaining sample, the
cost of the last finite sample (``UNFLOWN_SAMPLE_COST`` of :mod:`~dragaware.sim.closed_loop` where
the very first sample is not finite). Its ``position_error`` is completed in the same way.

Motor noise (:class:`MotorNoise`): flight i of a batch draws its noise from
``numpy.random.default_rng([seed, index_i])``, one (4,) draw per sample in order, so its stream
depends on (seed, index) alone, not on the batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import dynamics
from .closed_loop import PAPER_CLOSED_LOOP, ClosedLoop
from .flyers import MAX_RHO, flyer

RHO_BARS = (0.0, 0.1, 0.5, 1.0)
FLIGHT_CHUNK = 2048  # flights per driver call: bounds the noise buffer and paces the progress bar


@dataclass(frozen=True)
class MotorNoise:
    """Gaussian rotor-speed noise: ``std`` rad/s, streams from ``seed`` and each flight's index
    (``flight_index`` (B,), default 0..B-1), so a flight draws the same noise in any batch.
    ``reuse``: keep the streams drawn in memory for later calls (the same numbers): for the few
    streams that verification flies for every plan, not for a dataset's many."""

    std: float
    seed: int = 0
    flight_index: tuple | None = None
    reuse: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.std) and self.std >= 0):
            raise ValueError(f"motor noise must be finite and non-negative, got {self.std}")
        if self.flight_index is not None:
            object.__setattr__(self, "flight_index", tuple(int(i) for i in np.asarray(self.flight_index).ravel()))

    def draw(self, n_flights: int, k_max: int, rows: slice = slice(None)) -> np.ndarray | None:
        """Noise (flights in ``rows``, k_max, 4) in rad/s, or None when noiseless."""
        if self.std == 0:
            return None
        index = np.arange(n_flights) if self.flight_index is None else np.asarray(self.flight_index)
        if len(index) != n_flights:
            raise ValueError(f"flight_index has {len(index)} entries for {n_flights} flights")
        if self.reuse:
            return np.stack([_kept_stream(int(self.seed), int(i), float(self.std), k_max) for i in index[rows]])
        return flight_noise(self.seed, index[rows], self.std, k_max)


@dataclass(frozen=True)
class RolloutOptions:
    """How to fly (not what): ``record`` the full state and sample histories (B x K x 38 doubles);
    ``backend`` ``auto`` (compiled C where a compiler works), ``compiled`` or ``casadi``;
    ``threads`` of the compiled driver (default: all cores; a predictive controller's flights run one
    after the other on one core); ``progress``: a tqdm bar over flights."""

    record: bool = True
    backend: str = "auto"
    threads: int | None = None
    progress: bool = False


SUMMARY_ONLY = RolloutOptions(record=False)


@dataclass
class FlightBatch:
    """Results of B flights. Arrays are indexed [flight, ...]; per-sample arrays [flight, sample, ...].

    ``states`` (B, K, 17) and ``samples`` (B, K, N_SAMPLE) exist when recorded; entries after a
    flight's last sample (``n_flown``) are NaN. ``labels`` (B, len(rho_bars)): cost(rho_bar).
    """

    t: np.ndarray
    labels: np.ndarray
    position_error: np.ndarray
    saturated_fraction: np.ndarray
    crashed: np.ndarray
    n_flown: np.ndarray
    n_total: np.ndarray
    states: np.ndarray | None = None
    samples: np.ndarray | None = None
    rho_bars: tuple = RHO_BARS
    compute: dict | None = None  # a predictive controller's: step_seconds (all steps, s), qp_failures, iterations

    def step_compute(self) -> dict | None:
        """Median and 99th percentile of a predictive controller's solve per control step (s), None
        for a symbolic law (its command is a few hundred flops inside the compiled step)."""
        if self.compute is None or len(self.compute["step_seconds"]) == 0:
            return None
        s = self.compute["step_seconds"]
        return {"median_s": float(np.median(s)), "p99_s": float(np.percentile(s, 99)), "steps": int(len(s)),
                "qp_failures": int(self.compute["qp_failures"])}

    def cost(self, rho_bar: float) -> np.ndarray:
        return self.labels[:, rho_index(self.rho_bars, rho_bar)]


def rho_index(rho_bars, rho_bar: float) -> int:
    """Position of rho_bar among the labelled values, or ValueError."""
    for i, r in enumerate(rho_bars):
        if abs(r - float(rho_bar)) < 1e-12:
            return i
    raise ValueError(f"rho_bar {rho_bar} is not one of the labelled values {tuple(rho_bars)}")


def rollout(
    coefficients: np.ndarray,
    durations: np.ndarray,
    loop: ClosedLoop | None = None,
    noise: MotorNoise | None = None,
    rho_bars: Sequence[float] = RHO_BARS,
    options: RolloutOptions = RolloutOptions(),
) -> FlightBatch:
    """Fly B spline references closed-loop (see module doc).

    Args:
        coefficients: (B, m, 4, n+1) spline coefficients (see :mod:`dragaware.spline`); (m, 4, n+1) for one.
        durations: (B, m) segment durations, s.
        loop: what flies (default: the paper's vehicle and SE(3) controller).
        noise: rotor-speed noise (default: none).
        rho_bars: the effort weights to label, at most 16 (default 0, 0.1, 0.5, 1).
        options: recording, backend, threads and progress bar.
    """
    loop = PAPER_CLOSED_LOOP if loop is None else loop
    rho = np.asarray(rho_bars, dtype=np.float64).ravel()
    if not (1 <= rho.size <= MAX_RHO and np.isfinite(rho).all() and (rho >= 0).all()):
        raise ValueError(f"rho_bars must be 1 to {MAX_RHO} finite non-negative numbers")
    C = np.asarray(coefficients, dtype=np.float64)
    durations = np.asarray(durations, dtype=np.float64)
    if C.ndim == 3:
        C, durations = C[None], durations[None]
    B, m, _, nc = C.shape
    durations = durations.reshape(B, m)
    if not (np.isfinite(C).all() and np.isfinite(durations).all() and (durations > 0).all()):
        raise ValueError("coefficients and durations must be finite, durations positive")
    schedule = loop.schedule(durations)
    K = schedule.tau.shape[1]
    fly = flyer(loop, nc - 1, options.backend, options.threads)
    x0 = loop.start_state(C)
    coef = np.ascontiguousarray(C.reshape(B, m, 4 * nc))
    noise = noise or MotorNoise(0.0)

    out = {
        "labels": np.zeros((B, rho.size)), "position_error": np.zeros(B), "saturated": np.zeros(B),
        "n_flown": np.zeros(B, dtype=np.int64), "crashed": np.zeros(B, dtype=np.uint8),
        "states": np.full((B, K, dynamics.N_STATE), np.nan) if options.record else None,
        "samples": np.full((B, K, fly.n_sample), np.nan) if options.record else None,
    }
    bar = None
    if options.progress:
        from tqdm import tqdm

        bar = tqdm(total=B, desc="flying", unit="flight", leave=False)
    computes = []
    for s in range(0, B, FLIGHT_CHUNK):
        sl = slice(s, min(s + FLIGHT_CHUNK, B))
        fly(coef[sl], schedule.rows(sl), x0[sl], noise.draw(B, K, sl), rho, {k: (v[sl] if v is not None else None) for k, v in out.items()})
        if hasattr(fly, "take_compute"):
            computes.append(fly.take_compute())
        if bar is not None:
            bar.update(sl.stop - sl.start)
    if bar is not None:
        bar.close()
    return FlightBatch(
        t=loop.sample_times(K),
        labels=out["labels"],
        position_error=out["position_error"],
        saturated_fraction=out["saturated"],
        crashed=out["crashed"].astype(bool),
        n_flown=out["n_flown"],
        n_total=schedule.n_samples,
        states=out["states"],
        samples=out["samples"],
        rho_bars=tuple(float(r) for r in rho),
        compute=None if not computes else {
            "step_seconds": np.concatenate([c["step_seconds"] for c in computes]),
            "qp_failures": sum(c["qp_failures"] for c in computes), "iterations": sum(c["iterations"] for c in computes)},
    )


def flight_noise(seed: int, flight_index: np.ndarray, std: float, k_max: int) -> np.ndarray:
    """Rotor-speed noise (len(flight_index), k_max, 4) in rad/s, one stream per (seed, flight index)."""
    return np.stack([np.random.default_rng([int(seed), int(i)]).normal(0.0, std, size=(k_max, 4)) for i in flight_index])


_KEPT_STREAMS: dict = {}
KEPT_STREAMS_MAX = 4096  # streams MotorNoise(reuse=True) keeps (about 16 KB each at 500 samples)


def _kept_stream(seed: int, index: int, std: float, k_max: int) -> np.ndarray:
    """Stream (seed, index) of :func:`flight_noise`, its first k_max rows, drawn once at a length of
    at least k_max and then sliced (a Generator's normal draws come in sequence, so a longer draw
    begins with the shorter one: tests/test_closed_loop.py checks it). Read-only."""
    key = (seed, index, std)
    kept = _KEPT_STREAMS.get(key)
    if kept is None or len(kept) < k_max:
        if len(_KEPT_STREAMS) >= KEPT_STREAMS_MAX:
            _KEPT_STREAMS.clear()
        kept = flight_noise(seed, [index], std, max(k_max, 512))[0]
        kept.setflags(write=False)
        _KEPT_STREAMS[key] = kept
    return kept[:k_max]
