"""benchmarks/rollout.py runs at its quick size and prints its one JSON line (the rates are not asserted)."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "rollout.py"


def test_rollout_benchmark_quick_prints_its_rates():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"compiled/B=10000", "compiled/B=10000/noise=100", "rotorpy-sequential"} <= set(out["steps_per_s"])
    assert all(v > 0 for v in out["steps_per_s"].values())
