"""The OCP's time grid, aligned with the keyframes.

Segment i (duration d_i, s) gets N_i = max(1, round(d_i / dt)) intervals of equal length
h_i = d_i / N_i, so every keyframe time is a grid point; the rotor command is held over each
interval, as on the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim.closed_loop import SAMPLE_PERIOD_S as DT  # s, the nominal interval (the controller period)


@dataclass(frozen=True)
class KeyframeGrid:
    durations: np.ndarray  # (m,) s
    intervals: np.ndarray  # (m,) N_i

    @property
    def m(self) -> int:
        return len(self.durations)

    @property
    def N(self) -> int:
        """Number of intervals (the grid has N + 1 points)."""
        return int(self.intervals.sum())

    @property
    def segment_step(self) -> np.ndarray:
        """h_i (m,), s."""
        return self.durations / self.intervals

    @property
    def h(self) -> np.ndarray:
        """Length of every interval (N,), s."""
        return np.repeat(self.segment_step, self.intervals)

    @property
    def segment_of_interval(self) -> np.ndarray:
        return np.repeat(np.arange(self.m), self.intervals)

    @property
    def t(self) -> np.ndarray:
        """Grid times (N + 1,), s; exact at the keyframes."""
        knots = np.concatenate([[0.0], np.cumsum(self.durations)])
        parts = [knots[i] + self.segment_step[i] * np.arange(self.intervals[i]) for i in range(self.m)]
        return np.concatenate(parts + [knots[-1:]])

    @property
    def keyframe_index(self) -> np.ndarray:
        """Grid index of every keyframe (m + 1,)."""
        return np.concatenate([[0], np.cumsum(self.intervals)])

    def local_time(self) -> np.ndarray:
        """Time since the start of its segment for the start of every interval (N,), s."""
        return np.concatenate([self.segment_step[i] * np.arange(self.intervals[i]) for i in range(self.m)])


def keyframe_grid(durations, dt: float = DT) -> KeyframeGrid:
    durations = np.asarray(durations, float)
    if durations.ndim != 1 or len(durations) == 0 or not (durations > 0).all():
        raise ValueError("durations must be a non-empty list of positive numbers")
    if not dt > 0:
        raise ValueError("dt must be positive")
    return KeyframeGrid(durations, np.maximum(1, np.rint(durations / dt)).astype(int))
