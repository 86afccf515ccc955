"""Every tutorial under docs/tutorials runs clean as a script (non-interactive matplotlib), in its time."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

TUTORIALS = sorted((Path(__file__).resolve().parents[1] / "docs" / "tutorials").glob("*.py"))
LIMIT_S = 120  # each tutorial's budget on the project's machine, asserted
TIMEOUT_S = 1.5 * LIMIT_S  # the hard stop, past which the run is killed rather than waited for


def test_there_are_seven_tutorials_in_order():
    assert [p.name[:3] for p in TUTORIALS] == ["01_", "02_", "03_", "04_", "05_", "06_", "07_"]


# Tutorial 6 solves the full OCP and a dozen relaxations (about 2 minutes on 2 cores): it runs with
# DRAGAWARE_SLOW=1 (`make test-slow`) and in every `make docs`, which executes all the tutorials; the
# properties it shows are tested on a smaller problem in test_ocp.py.
SLOW = {"06_relaxations"}


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW else p for p in TUTORIALS],
                         ids=[p.stem for p in TUTORIALS])
def test_tutorial_runs(path, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(path)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert elapsed <= LIMIT_S, f"{path.name} took {elapsed:.1f} s, over its budget of {LIMIT_S} s"
