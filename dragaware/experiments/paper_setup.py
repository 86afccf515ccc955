"""What every reproduction of the paper's results shares: run sizes, test sets, flights, figure files.

Test sets: the paper's evaluation distribution (4 keyframes, consecutive ones 1 to 3 m apart, yaw
zero, time by distance / 2 m/s; :meth:`SamplerConfig.test_set`), seed ``SEED``, apart from the
training data (seed 0). The paper's own evaluation script flies 100 such sets (its seeds 0..99);
the full run does the same. Flights: the paper's Crazyflie with the SE(3) controller (or
``se3-drag``), the preset's motor noise (100 rad/s), one noise stream per test set shared by every
method (a paired comparison). "Ours" is the paper's method: PGD (30 iterations) on the learned
penalty, bundled rho_bar = 0 model unless given, default weight.

A :class:`Profile` says which paper a run follows where the paper's text and its code differ:
``text`` (the default, everything above) or ``code`` (the test sets, the min-snap baseline and
start, the models, the planner and its weight as the paper's code has them; see the results
README for each difference and its effect).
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
from ..planners import LEARNED_DEFAULT_WEIGHT, PlanningProblem, plan_problem, planning_problem
from ..planners.bounded_minsnap import V_MAX, YAW_RATE_MAX
from ..sim.closed_loop import PAPER_CLOSED_LOOP, PAPER_CODE_CLOSED_LOOP, ClosedLoop
from ..sim.rollout import RHO_BARS, FlightBatch
from . import toolkit
from .toolkit import VEHICLE

SEED = 2000
OURS = {"planner": "pgd", "rho_bar": 0.0, "weight": LEARNED_DEFAULT_WEIGHT}


@dataclass(frozen=True)
class Profile:
    """Which paper a run reproduces where its text and its code differ (module doc)."""

    name: str
    sampler: SamplerConfig  # the test sets' keyframes
    minsnap_bounds: tuple[float, float] | None  # (v_max m/s, yaw_rate_max rad/s) of the baseline and the start
    recipe: str  # the bundled models (:func:`dragaware.bundled_model`)
    planner: str  # "pgd" (30 iterations) or "accelerated-pgd" (100, the lowest-residual iterate)
    weight: float  # w of c'Hc + w g(c)
    closed_loop: ClosedLoop  # what flies, and how its labels are defined (start yaw, yaw error)

    def minsnap_kwargs(self) -> dict:
        """``da.plan``'s arguments for this profile's min-snap."""
        if self.minsnap_bounds is None:
            return {}
        return {"v_max": self.minsnap_bounds[0], "yaw_rate_max": self.minsnap_bounds[1]}


TEXT = Profile("text", SamplerConfig.test_set(), None, "paper", OURS["planner"], OURS["weight"], PAPER_CLOSED_LOOP)
CODE = Profile("code", SamplerConfig.paper_code(), (V_MAX, YAW_RATE_MAX), "paper-code", "accelerated-pgd", 1.0,
               PAPER_CODE_CLOSED_LOOP)
PROFILES = {p.name: p for p in (TEXT, CODE)}


@dataclass(frozen=True)
class RunSize:
    """How much a reproduction run computes."""

    name: str
    test_sets: int  # flown by every learned method and the baselines
    exact_sets: int  # the first ones, also planned by the exact planner
    ocp_sets: int  # OCP comparison sets (0: the OCP rows are left out)
    ocp_max_iter: int = 3000


FULL = RunSize("full", test_sets=100, exact_sets=100, ocp_sets=10)
QUICK = RunSize("quick", test_sets=20, exact_sets=5, ocp_sets=1)
TINY = RunSize("tiny", test_sets=3, exact_sets=1, ocp_sets=0)  # the tests' size
SIZES = {s.name: s for s in (FULL, QUICK, TINY)}


def models_or_bundled(models: dict | None = None, profile: Profile = TEXT) -> dict:
    """{rho_bar: model folder}: the given ones, else the profile's bundled models."""
    models = dict(models) if models else {r: da.bundled_model(r, profile.recipe) for r in RHO_BARS}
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
def minsnap_baseline(n: int, profile: Profile = TEXT) -> Baseline:
    """:class:`Baseline` of the first n test sets of the profile, computed once per (n, profile) and
    shared (read-only) by the experiments of a run; min-snap with the profile's bounds."""
    pts, yaw, d = evaluation_sets(n, sampler=profile.sampler)
    problem = planning_problem(pts, yaw, d, bounds=profile.minsnap_bounds)
    return Baseline(pts, yaw, d, problem, fly(problem.c0, d, profile=profile))


def fly(C: np.ndarray, d: np.ndarray, controller: str = "se3", index=None, record: bool = False,
        profile: Profile = TEXT, seed: int = SEED) -> FlightBatch:
    """Fly plans C (B, 96) or (B, m, 4, 8) on durations d (B, m) with the preset's motor noise, test
    set i on noise stream i of ``seed`` (by default ``SEED``, which every method shares: a paired
    comparison), in the profile's closed loop."""
    loop = profile.closed_loop
    return toolkit.fly(C, d, controller, VEHICLE.motor_noise_std, seed, index, record,
                       start_yaw=loop.start_yaw, yaw_error=loop.yaw_error)


@functools.lru_cache(maxsize=16)
def learned_plans(n: int, planner: str, model: str, weight: float, profile: Profile = TEXT):
    """(C, statuses, info) of ``planner`` with the model in folder ``model`` on the first n test sets
    of the profile; computed once per arguments and shared (read-only). ``pgd`` and ``ipopt`` after
    the safety rules; ``accelerated-pgd`` as the paper's code hands it out (min-snap only where the
    iterates are not finite)."""
    return plan_problem(planner, minsnap_baseline(n, profile).problem, load_model(model), weight)


def ours(n: int, models: dict | None, profile: Profile = TEXT, rho_bar: float = 0.0):
    """(C, statuses, info) of the profile's planner with its rho_bar model on the first n test sets."""
    model = str(models_or_bundled(models, profile)[rho_bar])
    return learned_plans(n, profile.planner, model, profile.weight, profile)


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
