"""Benchmarks the README lists run at a tiny size and print their JSON line (the figures are not asserted)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
TINY = {  # script (and a label where it runs twice): its smallest arguments
    "bounded_minsnap.py": ["--n", "20", "--rotorpy-n", "2"],
    "cluster.py": ["--n", "200", "--shard-size", "100"],
    "collect.py": ["--n", "200", "--workers", "1"],
    "integrator_accuracy.py": ["--n", "4"],
    "ocp_command_line.py": ["--quick"],
    "ocp_fatrop.py": ["--quick"],
    "ocp_solve_time.py": ["--quick"],
    "oracle_agreement.py": ["--n", "2"],
    "planner.py": ["--quick"],
    "planner.py --solvers": ["--solvers", "--n", "2", "--exact-n", "1"],
}


@pytest.mark.parametrize("script", sorted(TINY))
def test_benchmark_runs_at_a_tiny_size(script):
    proc = subprocess.run([sys.executable, str(BENCHMARKS / script.split()[0]), *TINY[script]], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert isinstance(json.loads(proc.stdout.strip().splitlines()[-1]), dict)
