"""benchmarks/nmpc.py runs at its tiny size and prints its one JSON line (the figures are not asserted)."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "nmpc.py"


def test_nmpc_benchmark_quick_prints_its_figures():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(out["variants"]) == {"rti N=5", "sqp N=5"}
    for v in out["variants"].values():
        assert v["step_median_ms"] > 0 and v["crashed"] == 0 and v["median_error_m2"] > 0
