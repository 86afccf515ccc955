"""The full OCP's solve with IPOPT's MUMPS workspace at its default size and at ours, side by side.

IPOPT asks MUMPS for its estimated workspace plus ``mumps_mem_percent`` per cent (IPOPT's default
1000, so eleven times the estimate) and MUMPS allocates it afresh for every factorisation; glibc
serves blocks that large by mmap, so each factorisation pays its page faults again. The project's
setting (:data:`dragaware.ocp.transcription.IPOPT_OPTIONS`) asks for twice the estimate. The
workspace's size does not enter the arithmetic: both settings must give the same iterations and the
same optimum to the last digit, which this script checks and prints beside the times.

Per set (the ground truth's sets, :func:`dragaware.experiments.ground_truth.keyframe_sets`: ``example``
then comparison sets ``0`` to ``9``) and setting, in one process one after the other: IPOPT
iterations, solve time (s, IPOPT's wall clock over the coarse and fine solves), CPU time in the
kernel (s), the objective. Prints one JSON line per solve and a table; run it on a quiet machine.

    .venv/bin/python benchmarks/ocp_memory.py [--sets example,4] [--substeps 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform

from dragaware.experiments.ground_truth import keyframe_sets
from dragaware.ocp.full import solve_full
from dragaware.ocp.transcription import IPOPT_OPTIONS, SUBSTEPS

SETTINGS = {"IPOPT default (1000)": {"mumps_mem_percent": 1000},
            f"ours ({IPOPT_OPTIONS['mumps_mem_percent']})": {}}


def solve_timed(points, yaw, substeps: int, options: dict) -> dict:
    """One full OCP: iterations, solve time (s), kernel CPU time (s), objective."""
    t0 = os.times()
    s = solve_full(points, yaw, substeps=substeps, ipopt_options=options or None)
    t1 = os.times()
    return {"iterations": int(s.status["iterations"]), "solve_time_s": round(float(s.status["solve_time_s"]), 2),
            "system_cpu_s": round(t1.system - t0.system, 2), "objective": float(s.objective["value"]),
            "success": bool(s.status["success"])}


def main(names: list[str], substeps: int) -> list[dict]:
    sets = {name: (p, y) for name, p, y in keyframe_sets(10, 3000)}
    unknown = [n for n in names if n not in sets]
    if unknown:
        raise SystemExit(f"unknown sets {unknown}; choose from {list(sets)}")
    print(json.dumps({"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                      "python": platform.python_version(), "substeps": substeps}))
    rows = []
    for name in names:
        for label, options in SETTINGS.items():
            row = {"set": name, "setting": label, **solve_timed(*sets[name], substeps, options)}
            print(json.dumps(row), flush=True)
            rows.append(row)
    print("\n| set | setting | iterations | solve time (s) | kernel CPU (s) | objective |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['set']} | {r['setting']} | {r['iterations']} | {r['solve_time_s']:.1f} | {r['system_cpu_s']:.1f} "
              f"| {r['objective']!r} |")
    for name in names:
        a, b = (r for r in rows if r["set"] == name)
        same = a["iterations"] == b["iterations"] and a["objective"] == b["objective"]
        print(f"set {name}: same iterations and objective: {same}; time ratio {b['solve_time_s'] / a['solve_time_s']:.3f}")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", default="example,4", help="comma-separated set names: example, 0 .. 9")
    ap.add_argument("--substeps", type=int, default=SUBSTEPS)
    args = ap.parse_args()
    main(args.sets.split(","), args.substeps)
