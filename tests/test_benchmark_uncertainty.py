"""benchmarks/uncertainty.py runs at its tiny size and prints its one JSON line (the figures are not asserted)."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "uncertainty.py"


def test_uncertainty_benchmark_quick_prints_its_figures():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(out["configs"]) == {"pgd nominal", "pgd crazyflie", "pgd crazyflie-wind", "pgd crazyflie, model robust:0"}
    assert out["one_flight_ms"] > 0 and all(c["median_ms"] > 0 for c in out["configs"].values())


def test_default_plan_time_quick_prints_its_median():
    script = SCRIPT.parent / "default_plan_time.py"
    proc = subprocess.run([sys.executable, str(script), "--quick"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("median over 3 plans") and float(proc.stdout.split()[0]) > 0
