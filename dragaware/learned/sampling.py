"""The paper's keyframe distribution, with one random stream per (seed, flight index).

Keyframes: the first uniform in the box [-box, box]^3 m; each next one uniform in the box
conditioned on lying ``spacing_m[0]`` to ``spacing_m[1]`` from its predecessor (rejection sampling
from the box around the predecessor, clipped to the world box, candidates drawn 8 at a time); or,
with ``steps="sphere"``, the predecessor plus a step in a uniformly random direction whose length
is uniform in ``spacing_m`` (steps leaving the world box are drawn again); or, with
``steps="every"`` (the paper's code), drawn as for ``box`` but kept only when it lies
``spacing_m`` from *every* earlier keyframe. Yaw keyframes uniform in [-yaw_range, yaw_range] rad
(training: pi/2; the test set: 0). Time by distance / v_avg; the reference is the min-snap spline
through them (batched KKT solve).

The paper's text (Sec. V) draws keyframes in [-10, 10]^3 m, consecutive ones 1 to 3 m apart, yaw
in [-pi/2, pi/2]: the default. Its code (the data collection and the evaluation script alike)
draws them in a 10 m world less a 2 m buffer, [-3, 3]^3 m, each 1 to 4 m from every earlier one,
yaw 0: :meth:`SamplerConfig.paper_code`.

Flight i of seed s draws from ``numpy.random.default_rng([s, i, KEYFRAME_STREAM])``, so its keyframes
depend on (s, i) alone, never on batch, shard or worker layout. (Motor noise uses the separate
stream ``[s, i]``; see :mod:`dragaware.sim.rollout`.)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .. import spline
from ..planners.problem import starting_coefficients

KEYFRAME_STREAM = 1
MAX_REJECTIONS = 10_000
CANDIDATES = 8  # drawn at once; the first that fits is taken (same distribution as one at a time)
STEP_RULES = ("box", "sphere", "every")


@dataclass(frozen=True)
class SamplerConfig:
    """Distribution of keyframe sets; SI units (m, rad, m/s)."""

    n_keyframes: int = 4
    box_m: float = 10.0
    spacing_m: tuple[float, float] = (1.0, 3.0)
    yaw_range_rad: float = math.pi / 2
    v_avg: float = 2.0
    steps: str = "box"  # "box" (the paper's), "sphere" or "every" (the paper's code; module doc)

    def __post_init__(self):
        lo, hi = self.spacing_m
        if self.n_keyframes < 2 or not (0 < lo <= hi) or self.box_m <= 0 or self.v_avg <= 0 or self.yaw_range_rad < 0:
            raise ValueError("sampler needs >= 2 keyframes, 0 < min spacing <= max spacing, positive box and v_avg")
        if lo > 2 * math.sqrt(3) * self.box_m:
            raise ValueError("the minimum spacing does not fit in the box")
        if self.steps not in STEP_RULES:
            raise ValueError(f"unknown step rule {self.steps!r}; use one of {', '.join(STEP_RULES)}")

    @classmethod
    def test_set(cls, **kw) -> "SamplerConfig":
        """The paper's evaluation distribution: yaw keyframes zero."""
        return cls(yaw_range_rad=0.0, **kw)

    @classmethod
    def paper_code(cls, **kw) -> "SamplerConfig":
        """The paper's code's distribution, for training and test sets alike (module doc)."""
        return cls(**dict(dict(box_m=3.0, spacing_m=(1.0, 4.0), yaw_range_rad=0.0, steps="every"), **kw))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["spacing_m"] = list(self.spacing_m)
        if self.steps == "box":  # the paper's rule: dataset manifests keep the keys they always had
            del d["steps"]
        return d


def sample_keyframes(config: SamplerConfig, seed: int, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Keyframes of flight ``index``: points (n, 3) m and yaw (n,) rad."""
    rng = np.random.default_rng([int(seed), int(index), KEYFRAME_STREAM])
    lo, hi = config.spacing_m
    b = config.box_m
    points = np.empty((config.n_keyframes, 3))
    points[0] = rng.uniform(-b, b, 3)
    for k in range(1, config.n_keyframes):
        if config.steps == "sphere":
            points[k] = _sphere_step(rng, points[k - 1], lo, hi, b, index, k)
            continue
        low, high = np.maximum(points[k - 1] - hi, -b), np.minimum(points[k - 1] + hi, b)
        earlier = points[:k] if config.steps == "every" else points[k - 1:k]
        for _ in range(MAX_REJECTIONS // CANDIDATES):
            candidates = rng.uniform(low, high, size=(CANDIDATES, 3))
            dist = np.sqrt(((candidates[:, None, :] - earlier[None]) ** 2).sum(axis=2))  # (CANDIDATES, earlier)
            ok = np.flatnonzero(np.all((dist >= lo) & (dist <= hi), axis=1))
            if ok.size:
                break
        else:  # pragma: no cover - only for spacings that barely fit the box
            raise RuntimeError(f"could not place keyframe {k} of flight {index} after {MAX_REJECTIONS} draws")
        points[k] = candidates[ok[0]]
    yaw = rng.uniform(-config.yaw_range_rad, config.yaw_range_rad, config.n_keyframes)
    return points, yaw


def _sphere_step(rng, previous, lo, hi, box, index, k):
    for _ in range(MAX_REJECTIONS):
        u = rng.normal(size=3)
        candidate = previous + rng.uniform(lo, hi) * u / np.linalg.norm(u)
        if np.all(np.abs(candidate) <= box):
            return candidate
    raise RuntimeError(f"could not place keyframe {k} of flight {index} after {MAX_REJECTIONS} draws")  # pragma: no cover


def sample_plans(config: SamplerConfig, seed: int, indices, degree: int = 7, bounds: tuple[float, float] | None = None):
    """Keyframes and min-snap references of the flights ``indices`` (``bounds`` = (v_max m/s,
    yaw_rate_max rad/s): RotorPy's bounded min-snap, as the paper's code).

    Returns points (B, n, 3), yaw (B, n), durations (B, n-1) and coefficients (B, n-1, 4, degree+1).
    """
    drawn = [sample_keyframes(config, seed, i) for i in indices]
    points = np.stack([p for p, _ in drawn])
    yaw = np.stack([y for _, y in drawn])
    durations = spline.time_allocation(points, config.v_avg)
    return points, yaw, durations, starting_coefficients(points, yaw, durations, degree, bounds)
