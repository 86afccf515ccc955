"""The full OCP's solve time as a user meets it (``da.solve_full``, coarse to fine, cold), per keyframe
set, against another checkout in the same run.

Each solve runs in a process of its own (the compile cache warm, the start-up counted in the wall
time), and with ``--before CHECKOUT`` each set is solved by that checkout and then by this one, set
after set, so that both meet the same machine. One JSON line per solve (iterations, those of the
coarse stage, IPOPT's solve time and the process's wall time, s, V_F), then one of the summary:
median, worst and total solve time, time per iteration, and with a checkout the ratios per set.

    .venv/bin/python benchmarks/ocp_solve_time.py [--sets example,0,1] [--before ../old-checkout]
    .venv/bin/python benchmarks/ocp_solve_time.py --quick      # the short example keyframes, seconds
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
REPO = HERE.parents[1]
SETS = ["example"] + [str(i) for i in range(10)]


def solve_one(name: str) -> dict:
    """One set's full OCP in this process (the checkout on ``sys.path``): its figures."""
    sys.path.insert(0, str(HERE.parent))
    from ocp_fatrop import sets

    from dragaware.ocp.full import solve_full

    points, yaw = sets([name])[name]
    s = solve_full(points, yaw)
    return {"set": name, "iterations": s.status["iterations"], "coarse_iterations": s.status.get("coarse", {}).get("iterations"),
            "solve_time_s": round(s.status["solve_time_s"], 2), "V_F": s.objective["value"], "success": s.status["success"]}


def run(name: str, checkout: Path) -> dict:
    """``solve_one(name)`` in a fresh process importing ``checkout``'s dragaware."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(HERE), "--one", name], capture_output=True, text=True, env=env, cwd=checkout)
    if proc.returncode != 0:
        raise SystemExit(f"set {name} in {checkout} failed:\n{proc.stderr[-2000:]}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return row


def summary(rows: list[dict]) -> dict:
    t = [r["solve_time_s"] for r in rows]
    iterations = sum(r["iterations"] for r in rows)
    return {"median_s": statistics.median(t), "worst_s": max(t), "total_s": round(sum(t), 1),
            "median_wall_s": statistics.median(r["wall_s"] for r in rows),
            "ms_per_iteration": round(1000 * sum(t) / iterations, 1), "converged": sum(r["success"] for r in rows)}


def main(names: list[str], before: Path | None) -> dict:
    header = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version(),
              "before": str(before) if before else None}
    print(json.dumps(header), flush=True)
    rows = {"before": [], "now": []}
    for name in names:
        for label, checkout in (("before", before), ("now", REPO)):
            if checkout is None:
                continue
            row = dict(run(name, checkout), checkout=label)
            rows[label].append(row)
            print(json.dumps(row), flush=True)
    out = {"now": summary(rows["now"])}
    if before:
        out["before"] = summary(rows["before"])
        pairs = list(zip(rows["before"], rows["now"]))
        out["time_ratio"] = [round(n["solve_time_s"] / b["solve_time_s"], 3) for b, n in pairs]
        out["time_per_iteration_ratio"] = [round((n["solve_time_s"] / n["iterations"]) / (b["solve_time_s"] / b["iterations"]), 3)
                                           for b, n in pairs]
        out["V_F_now_over_before_minus_1"] = [float(f"{n['V_F'] / b['V_F'] - 1:.2e}") for b, n in pairs]
    print(json.dumps(out), flush=True)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(SETS), help="example, 0-9 (the OCP comparison's sets) or short")
    ap.add_argument("--before", type=Path, default=None, metavar="CHECKOUT", help="another checkout, solved alternately")
    ap.add_argument("--quick", action="store_true", help="the short example keyframes only")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(solve_one(args.one)))
    else:
        main(["short"] if args.quick else args.sets.split(","), args.before.resolve() if args.before else None)
