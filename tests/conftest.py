import os
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

sys.path.insert(0, str(Path(__file__).parent))

from dragaware import spline  # noqa: E402
from dragaware.planners.minsnap import minsnap_coefficients  # noqa: E402

# `make test` draws the same hypothesis examples on every run, so CI passes or fails on the code
# alone; HYPOTHESIS_PROFILE=explore draws fresh ones, 20 times as many, to hunt for new cases.
EXPLORE = os.environ.get("HYPOTHESIS_PROFILE") == "explore"
settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("explore" if EXPLORE else "default")

# Checks marked ``slow`` (minutes each) run only with DRAGAWARE_SLOW=1 (`make test-slow`), so that
# `make test` stays within its time budget; what they check is named where they are marked.
SLOW = os.environ.get("DRAGAWARE_SLOW") == "1"


def pytest_collection_modifyitems(config, items):
    if SLOW:
        return
    skip = pytest.mark.skip(reason="a long check: DRAGAWARE_SLOW=1 runs it (make test-slow)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# The OCP comparison on two sets at 3 IPOPT iterations, solved once a session in this process: the
# rows that the resumed, two-process and cluster runs of the same comparison must reproduce.
OCP_COMPARISON_KW = {"seed": 5, "rhos": (1.0,), "max_iter": 3, "progress": False}


@pytest.fixture(scope="session")
def ocp_comparison_two_sets(tmp_path_factory):
    """(rows, table, per_set, out) of ``ocp_comparison.run(n=2, **OCP_COMPARISON_KW)``."""
    from dragaware.experiments import ocp_comparison

    out = tmp_path_factory.mktemp("ocp_comparison_two_sets")
    rows, table, per_set = ocp_comparison.run(n=2, out=out, **OCP_COMPARISON_KW)
    return rows, table, per_set, out


def but_times(rows) -> list[dict]:
    """OCP comparison rows without their ``time_s``, the one field that differs from run to run."""
    return [{k: v for k, v in r.items() if k != "time_s"} for r in rows]


def copy_finished_sets(src: Path, dst: Path, sets) -> None:
    """Copy an OCP comparison's finished set files (sets/set_NNNN.json) of ``sets`` from folder src to
    dst: dst then holds what a run stopped after those sets left behind."""
    import shutil

    (dst / "sets").mkdir(parents=True, exist_ok=True)
    for i in sets:
        shutil.copy(src / "sets" / f"set_{i:04d}.json", dst / "sets")


def examples(n: int) -> int:
    """A property test's example count: n, or 20 n when exploring."""
    return 20 * n if EXPLORE else n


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


def meets_constraints(c, points, yaw, durations, rtol=1e-9):
    """A c = b to rtol, for a spline vector c, read in each segment's normalised time.

    Columns are scaled to normalised time (c_k = T^-k c^_k) and every row divided by its largest
    entry, so a k-th derivative row reads in the keyframes' units rather than theirs times T^-k: in
    seconds, a jerk row of a 15 ms segment that must be 0 holds 2.8e-8 (6 c_3 with c_3 = T^-3 c^_3,
    c^_3 = 1.7e-14 of rounding), which no floor in metres absorbs. Returns (ok, An, cn): the
    normalised matrix and vector, for checks that go on in the same units.
    """
    A, b = spline.constraint_system(points, yaw, durations)
    S = normalised_columns(durations)
    AS = A * S
    row = np.abs(AS).max(axis=1)
    An, bn, cn = AS / row[:, None], b / row, c / S
    scale = np.abs(An) @ np.abs(cn) + np.abs(bn) + max(1.0, np.abs(b).max())
    return bool((np.abs(An @ cn - bn) <= rtol * scale).all()), An, cn


def normalised_columns(durations, degree=7):
    """Per-column factor T_i^-k of a spline vector (variable > segment > power), c = factor * c^."""
    d = np.asarray(durations, float)
    return np.tile((d[:, None] ** -np.arange(degree + 1.0)).ravel(), spline.N_VARS)


@pytest.fixture(scope="session")
def flight_pool():
    """60 min-snap plans of the paper's distribution (seeded): points, yaw, durations, coefficients."""
    rng = np.random.default_rng(5)
    pts, yaw = random_keyframes(rng, 60)
    dur = spline.time_allocation(pts, 2.0)
    return pts, yaw, dur, minsnap_coefficients(pts, yaw, dur)


def refused(capsys, argv) -> str:
    """Run the command line on argv: exit 2 and exactly one ``error:`` line, no traceback; the line."""
    from dragaware.cli import main

    rc = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A fresh empty working folder."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """A collected dataset of 40 flights in 2 shards (read only: copy it to edit it)."""
    from dragaware.learned.collect import CollectConfig, collect

    folder = tmp_path_factory.mktemp("ds") / "d"
    collect(CollectConfig(n=40, seed=4, shard_size=20), folder, progress=False)
    return folder


def random_states(rng, n):
    """n random vehicle states (17, n) of the paper's Crazyflie about hover: positions, velocities,
    unit quaternions, body rates and rotor speeds spread out."""
    from dragaware import dynamics
    from dragaware.vehicle import CRAZYFLIE_PAPER

    X = np.tile(dynamics.hover_state(CRAZYFLIE_PAPER)[:, None], (1, n))
    X[dynamics.P] += rng.normal(0, 1, (3, n))
    X[dynamics.V] += rng.normal(0, 2, (3, n))
    q = rng.normal(0, 1, (4, n))
    X[dynamics.Q] = q / np.linalg.norm(q, axis=0)
    X[dynamics.W] += rng.normal(0, 3, (3, n))
    X[dynamics.ETA] *= rng.uniform(0.6, 1.3, (4, n))
    return X
