import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from dragaware import spline  # noqa: E402
from dragaware.layered.minsnap import minsnap_coefficients  # noqa: E402


def random_keyframes(rng, n_sets, n_points=4, spacing=(1.0, 3.0), box=10.0, yaw_range=np.pi / 2):
    """The paper's sampler, for tests: first point uniform in the box, consecutive points spacing apart."""
    pts = np.zeros((n_sets, n_points, 3))
    pts[:, 0] = rng.uniform(-box, box, (n_sets, 3))
    for i in range(1, n_points):
        d = rng.normal(size=(n_sets, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        pts[:, i] = pts[:, i - 1] + d * rng.uniform(*spacing, (n_sets, 1))
    yaw = rng.uniform(-yaw_range, yaw_range, (n_sets, n_points))
    return pts, yaw


@pytest.fixture(scope="session")
def flight_pool():
    """60 min-snap plans of the paper's distribution (seeded): points, yaw, durations, coefficients."""
    rng = np.random.default_rng(5)
    pts, yaw = random_keyframes(rng, 60)
    dur = spline.time_allocation(pts, 2.0)
    return pts, yaw, dur, minsnap_coefficients(pts, yaw, dur)
