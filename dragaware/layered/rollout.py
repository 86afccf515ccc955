"""The batched closed-loop simulator: many spline references flown at once at 100 Hz.

Each flight starts hovering at its first keyframe (rotors at hover speed, heading the first yaw
keyframe) and is sampled at t_k = 0.01 k for k = 0..K, K = ceil(T / 0.01), with T the spline's
duration; after T the reference holds its final value. At every sample the controller computes a
rotor command from the state, the command is held for 10 ms, and motor noise (if any) is added to
the rotor speeds afterwards. The step itself is one CasADi function
(:func:`dragaware.layered.closed_loop.closed_loop_step`) evaluated over the batch by a compiled or
an evaluator backend (:mod:`dragaware.layered.backends`); this module only walks the time axis.

Crashes: a flight whose state is non-finite, or that exceeds RotorPy's safety limits (any world
velocity component above ``SPEED_LIMIT`` = 20 m/s in magnitude, or any body-rate component above
``RATE_LIMIT`` = 100 rad/s), is stopped at that sample and flagged ``crashed``. The sample where
the limit is found is kept (as RotorPy keeps it) when it is finite. Its labels stay finite and
are never cheaper than flying on: the cost so far plus, for every remaining sample up to K, the
cost of the last finite sample. Its ``position_error`` is completed in the same way.

Motor noise: flight i of a batch draws its noise from ``numpy.random.default_rng([seed, index_i])``,
one (4,) draw per sample in order, so its stream depends on (seed, index) alone, not on the batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import dynamics, spline
from ..vehicle import PAPER_GAINS, SE3Gains, Vehicle, get_vehicle
from .flyers import DT, MAX_RHO, RATE_LIMIT, SPEED_LIMIT, flyer  # noqa: F401  (limits re-exported, see module doc)

RHO_BARS = (0.0, 0.1, 0.5, 1.0)
FLIGHT_CHUNK = 2048  # flights per driver call: bounds the noise buffer and paces the progress bar
DEFAULT_SUBSTEPS = 2
DEFAULT_INTEGRATOR = "rk4-exact-motor"


def n_samples(duration_s: float) -> int:
    """Number of samples K + 1 of a flight of a spline lasting duration_s seconds."""
    return int(math.ceil(duration_s / DT - 1e-9)) + 1


@dataclass
class FlightBatch:
    """Results of B flights. Arrays are indexed [flight, ...]; per-sample arrays [flight, sample, ...].

    ``states`` (B, K+1, 17) and ``samples`` (B, K+1, N_SAMPLE) exist when recorded; entries after a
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
    vehicle: Vehicle | str = "crazyflie-paper",
    controller: str = "se3",
    motor_noise: float = 0.0,
    seed: int = 0,
    flight_index: np.ndarray | None = None,
    record: bool = True,
    backend: str = "auto",
    gains: SE3Gains = PAPER_GAINS,
    substeps: int = DEFAULT_SUBSTEPS,
    integrator: str = DEFAULT_INTEGRATOR,
    threads: int | None = None,
    progress: bool = False,
    rho_bars: Sequence[float] = RHO_BARS,
) -> FlightBatch:
    """Fly B spline references closed-loop (see module doc).

    Args:
        coefficients: (B, m, 4, n+1) spline coefficients (see :mod:`dragaware.spline`); (m, 4, n+1) for one.
        durations: (B, m) segment durations, s.
        vehicle: a :class:`~dragaware.vehicle.Vehicle` or preset name.
        controller: ``se3`` or ``se3-drag``.
        motor_noise: std of rotor-speed noise, rad/s (0: noiseless).
        seed: the noise streams' seed.
        flight_index: (B,) each flight's noise stream (default 0..B-1); flight i's noise depends on
            (seed, flight_index[i]) alone, so a flight draws the same noise in any batch.
        record: keep the full state and sample histories (memory B x K x 38 doubles).
        backend: ``auto`` (compiled C where a compiler works), ``compiled`` or ``casadi``.
        threads: parallel threads of the compiled driver (default: all cores).
        progress: show a tqdm bar over flights.
        rho_bars: the effort weights to label, at most 16 (default 0, 0.1, 0.5, 1).
    """
    vehicle = get_vehicle(vehicle)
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
    knots = spline.knot_times(durations)
    n_total = np.array([n_samples(d) for d in knots[:, -1]], dtype=np.int64)
    K = int(n_total.max())
    fly = flyer(vehicle, controller, gains, nc - 1, substeps, integrator, backend, threads)
    flight_index = np.arange(B) if flight_index is None else np.asarray(flight_index)
    x0 = np.stack([dynamics.hover_state(vehicle, C[b, 0, 0:3, 0], C[b, 0, 3, 0]) for b in range(B)])
    coef = np.ascontiguousarray(C.reshape(B, m, 4 * nc))

    out = {
        "labels": np.zeros((B, rho.size)), "position_error": np.zeros(B), "saturated": np.zeros(B),
        "n_flown": np.zeros(B, dtype=np.int64), "crashed": np.zeros(B, dtype=np.uint8),
        "states": np.full((B, K, dynamics.N_STATE), np.nan) if record else None,
        "samples": np.full((B, K, fly.n_sample), np.nan) if record else None,
    }
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=B, desc="flying", unit="flight", leave=False)
    for s in range(0, B, FLIGHT_CHUNK):
        sl = slice(s, min(s + FLIGHT_CHUNK, B))
        noise = flight_noise(seed, flight_index[sl], motor_noise, K) if motor_noise > 0 else None
        fly(coef[sl], knots[sl], n_total[sl], x0[sl], noise, K, rho, {k: (v[sl] if v is not None else None) for k, v in out.items()})
        if bar is not None:
            bar.update(sl.stop - sl.start)
    if bar is not None:
        bar.close()
    return FlightBatch(
        t=np.arange(K) * DT,
        labels=out["labels"],
        position_error=out["position_error"],
        saturated_fraction=out["saturated"],
        crashed=out["crashed"].astype(bool),
        n_flown=out["n_flown"],
        n_total=n_total,
        states=out["states"],
        samples=out["samples"],
        rho_bars=tuple(float(r) for r in rho),
    )


def flight_noise(seed: int, flight_index: np.ndarray, std: float, k_max: int) -> np.ndarray:
    """Rotor-speed noise (len(flight_index), k_max, 4) in rad/s, one stream per (seed, flight index)."""
    return np.stack([np.random.default_rng([int(seed), int(i)]).normal(0.0, std, size=(k_max, 4)) for i in flight_index])
