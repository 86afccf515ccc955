"""What every reproduction of the paper's results shares: run sizes, test sets, flights, figure files.

Test sets: the paper's evaluation distribution (4 keyframes, consecutive ones 1 to 3 m apart, yaw
zero, time by distance / 2 m/s; :meth:`SamplerConfig.test_set`), seed ``SEED``, apart from the
training data (seed 0). The paper's own evaluation script flies 100 such sets (its seeds 0..99);
the full run does the same. Flights: the paper's Crazyflie with the SE(3) controller (or
``se3-drag``), the preset's motor noise (100 rad/s), one noise stream per test set shared by every
method (a paired comparison). "Ours" is the paper's method: PGD (30 iterations) on the learned
penalty, bundled rho_bar = 0 model unless given, default weight.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import dragaware as da
from .. import io, spline
from ..api import load_model
from ..errors import InputError
from ..learned.sampling import SamplerConfig, sample_keyframes
from ..planners import LEARNED_DEFAULT_WEIGHT, PlanningProblem, planning_problem
from ..sim.rollout import RHO_BARS, FlightBatch
from . import toolkit
from .toolkit import VEHICLE, solve_configuration

SEED = 2000
OURS = {"planner": "pgd", "rho_bar": 0.0, "weight": LEARNED_DEFAULT_WEIGHT}


@dataclass(frozen=True)
class RunSize:
    """How much a reproduction run computes."""

    name: str
    test_sets: int  # flown by every learned method and the baselines
    exact_sets: int  # the first ones, also planned by the exact planner (about 1-2 s each)
    ocp_sets: int  # OCP comparison sets (0: the OCP rows are left out)
    ocp_max_iter: int = 3000


FULL = RunSize("full", test_sets=100, exact_sets=100, ocp_sets=10)
QUICK = RunSize("quick", test_sets=20, exact_sets=5, ocp_sets=1)
TINY = RunSize("tiny", test_sets=3, exact_sets=1, ocp_sets=0)  # the tests' size
SIZES = {s.name: s for s in (FULL, QUICK, TINY)}


def models_or_bundled(models: dict | None = None) -> dict:
    """{rho_bar: model folder}: the given ones, else the bundled models."""
    models = dict(models) if models else {r: da.bundled_model(r, "paper") for r in RHO_BARS}
    missing = [r for r in RHO_BARS if r not in models]
    if missing:
        raise InputError(f"models for rho_bar {missing} missing")
    return models


def evaluation_sets(n: int, seed: int = SEED, sampler: SamplerConfig | None = None):
    """(points (n, 4, 3) m, yaw (n, 4) rad, durations (n, 3) s) of the first n test sets (``sampler``:
    another keyframe distribution; default the paper's test set)."""
    if n < 1:
        raise InputError("a run needs at least one test set")
    sampler = SamplerConfig.test_set() if sampler is None else sampler
    kf = [sample_keyframes(sampler, seed, i) for i in range(n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    return pts, yaw, spline.time_allocation(pts, 2.0)


@dataclass(frozen=True)
class Baseline:
    """The first n test sets, their planning problem (min-snap's c0 included) and min-snap's SE(3) flights."""

    points: np.ndarray  # (n, 4, 3) m
    yaw: np.ndarray  # (n, 4) rad
    durations: np.ndarray  # (n, 3) s
    problem: PlanningProblem
    flights: FlightBatch


@functools.lru_cache(maxsize=4)
def minsnap_baseline(n: int) -> Baseline:
    """:class:`Baseline` of the first n test sets, computed once per n and shared (read-only) by the
    experiments of a run."""
    pts, yaw, d = evaluation_sets(n)
    problem = planning_problem(pts, yaw, d)
    return Baseline(pts, yaw, d, problem, fly(problem.c0, d))


def fly(C: np.ndarray, d: np.ndarray, controller: str = "se3", index=None, record: bool = False) -> FlightBatch:
    """Fly plans C (B, 96) or (B, m, 4, 8) on durations d (B, m) with the preset's motor noise, test
    set i on noise stream i of ``SEED`` (every method shares the streams: a paired comparison)."""
    return toolkit.fly(C, d, controller, VEHICLE.motor_noise_std, SEED, index, record)


@functools.lru_cache(maxsize=16)
def learned_plans(n: int, planner: str, model: str, weight: float):
    """(C, statuses, info) of ``planner`` with the model in folder ``model`` on the first n test sets,
    after the safety rules; computed once per arguments and shared (read-only)."""
    return solve_configuration(planner, load_model(model), minsnap_baseline(n).problem, weight)


def save_figure(fig, out: Path, stem: str) -> list[str]:
    """Write ``stem``.png (150 dpi) and ``stem``.pdf into out; returns the file names."""
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    names = []
    for ext, kw in (("png", {"dpi": 150}), ("pdf", {})):
        io.save_figure(fig, out / f"{stem}.{ext}", bbox_inches="tight", **kw)
        names.append(f"{stem}.{ext}")
    plt.close(fig)
    return names


def use_agg() -> None:
    import matplotlib

    matplotlib.use("Agg")
