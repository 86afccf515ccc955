"""The relaxations from the command line, cold, as a user runs them: on fresh keyframe sets, the full
OCP (``dragaware ocp KF``) and the exact relaxation's sweeps (``dragaware ocp KF --relaxed
--reference grid --rho 1e2,1e4,1e6``, quadratic and l1), each command on its own from the
keyframes; then, per set, whether every solve converged, V_G <= V_F (1 + 1e-6) and nondecreasing in
rho, and the l1 form within 1e-6 of V_F above rho* (the full OCP's largest multiplier of r = y(x)).
Prints a table and, last, one JSON line; the files stay in --work.

    .venv/bin/python benchmarks/ocp_command_line.py [--n 10] [--seed 3900] [--workers 2]
    .venv/bin/python benchmarks/ocp_command_line.py --quick      # one short set, one rho each (the tests' size)
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

TOLERANCE = 1e-6
RHOS = "1e2,1e4,1e6"


def one_set(i: int, points, yaw, work: Path, rhos: str, max_iter: int) -> dict:
    """Every command on set i (module doc), and its checks."""
    folder = work / f"set{i}"
    folder.mkdir(parents=True, exist_ok=True)
    kf = folder / "keyframes.json"
    kf.write_text(json.dumps({"points": np.asarray(points).tolist(), "yaw": np.asarray(yaw).tolist()}))
    exe = str(Path(sys.executable).parent / "dragaware")
    times = {}

    def run(name, *args):
        t0 = time.perf_counter()
        proc = subprocess.run([exe, "ocp", str(kf), "--quiet", "--max-iter", str(max_iter), *args], capture_output=True,
                              text=True)
        times[name] = round(time.perf_counter() - t0, 1)
        if proc.returncode != 0:
            raise RuntimeError(f"set {i}, {name}: {proc.stderr.strip()[-500:]}")

    run("full", "--out", str(folder / "full.json"))
    for penalty in ("quadratic", "l1"):
        run(penalty, "--relaxed", "--reference", "grid", "--penalty", penalty, "--rho", rhos, "--out",
            str(folder / f"{penalty}.json"))
    full = json.loads((folder / "full.json").read_text())
    V_F = full["objective"]["value"]
    rho_star = max(full["multipliers"]["tie_max"].values())
    out = {"set": i, "V_F": V_F, "rho_star": rho_star, "full_converged": full["status"]["success"], "time_s": times}
    for penalty in ("quadratic", "l1"):
        rows = []
        for path in sorted(folder.glob(f"{penalty}_rho*.json")) or [folder / f"{penalty}.json"]:  # one rho: OUT itself
            s = json.loads(path.read_text())
            rows.append({"rho": s["rho"], "value": s["objective"]["value"], "converged": s["status"]["success"],
                         "iterations": s["status"]["iterations"], "time_s": s["status"]["solve_time_s"]})
        rows.sort(key=lambda r: r["rho"])
        values = [r["value"] for r in rows]
        above = [r for r in rows if r["rho"] > rho_star]
        out[penalty] = {
            "rows": rows,
            "all_converged": all(r["converged"] for r in rows),
            "max_value_over_V_F": max(values) / V_F,
            "nondecreasing": all(b >= a * (1 - TOLERANCE) for a, b in zip(values, values[1:])),
            "below_V_F": all(v <= V_F * (1 + TOLERANCE) for v in values),
        }
        if penalty == "l1":
            out[penalty]["above_rho_star_max_rel_diff"] = (max(abs(r["value"] - V_F) / V_F for r in above) if above else None)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="fresh keyframe sets (the OCP comparison's distribution)")
    ap.add_argument("--seed", type=int, default=3900, help="their seed (the project's experiments use 3000)")
    ap.add_argument("--workers", type=int, default=2, help="sets solved at once")
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--work", default=None,
                    help="folder for the keyframes and OCP.json files (default out/benchmarks/ocp_command_line; "
                         "with --quick a temporary folder)")
    ap.add_argument("--quick", action="store_true", help="one short set, rho 1e6 only, 5 iterations a solve")
    args = ap.parse_args()
    from dragaware.experiments.ocp_comparison import keyframe_sets

    if args.quick:
        sets, rhos, args.max_iter = [(np.array([[0.0, 0, 1], [0.6, 0.3, 1.1], [1.2, 0, 1]]), np.zeros(3))], "1e6", 5
    else:
        sets, rhos = keyframe_sets(args.n, args.seed), RHOS
    scratch = tempfile.TemporaryDirectory(prefix="ocp_command_line_") if args.quick and args.work is None else None
    work = Path(scratch.name if scratch else args.work or "out/benchmarks/ocp_command_line")
    with ThreadPoolExecutor(max(1, args.workers)) as pool:
        results = list(pool.map(lambda a: one_set(a[0], *a[1], work, rhos, args.max_iter), enumerate(sets)))
    print("| set | V_F | rho* | quadratic: converged, max V_G/V_F, nondecreasing | l1: converged, max V/V_F, above rho* | time (full, quadratic, l1) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in results:
        q, l1 = r["quadratic"], r["l1"]
        above = "-" if l1["above_rho_star_max_rel_diff"] is None else f"{l1['above_rho_star_max_rel_diff']:.1e}"
        print(f"| {r['set']} | {r['V_F']:.6g} | {r['rho_star']:.3g} | {q['all_converged']}, {q['max_value_over_V_F']:.7f}, "
              f"{q['nondecreasing']} | {l1['all_converged']}, {l1['max_value_over_V_F']:.7f}, {above} | "
              f"{r['time_s']['full']}, {r['time_s']['quadratic']}, {r['time_s']['l1']} s |")
    print(json.dumps({"machine": f"{platform.machine()}, {os.cpu_count()} cores", "seed": args.seed, "rhos": rhos,
                      "results": results}))
    if scratch:
        scratch.cleanup()


if __name__ == "__main__":
    main()
