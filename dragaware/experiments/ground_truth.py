"""The ground truth's accuracy and speed: the full OCP on the example keyframes and on the OCP
comparison's sets, each solution's dynamics defects against RotorPy 3.0.0.

Per set: IPOPT's verdict, iterations and wall time of the full OCP (default guess and settings),
its optimum V_F, and the largest defect over the grid intervals between the OCP's next state and
RotorPy's ``Multirotor.step`` from the OCP's state with the OCP's command held over the interval
(RotorPy's aerodynamics on, ``solve_ivp`` RK45 at rtol 1e-9, atol 1e-11): position (m), velocity
(m/s) and rotor speed (rad/s). Writes ``results.json`` and ``table.md``. Needs the test extra
(RotorPy).

    .venv/bin/python experiments/ground_truth.py [--n 10] [--seed 3000] [--workers 2] [--substeps 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


from dragaware.ocp.defects import rotorpy_defects as defects
from dragaware.ocp.transcription import SUBSTEPS

DEFECT_BARS = {"position_m": 1e-5, "velocity_m_s": 1e-4}
TIME_BAR_S = 60.0


def solve_one(name: str, points, yaw, substeps: int = SUBSTEPS) -> dict:
    """The full OCP on one keyframe set with ``substeps`` RK4 sub-steps per interval, timed, with its
    defects (a pure function of the set)."""
    from dragaware.ocp.full import solve_full

    t0 = time.perf_counter()
    s = solve_full(points, yaw, substeps=substeps)
    wall = time.perf_counter() - t0
    return {"set": name, "success": bool(s.status["success"]), "message": s.status["message"],
            "iterations": int(s.status["iterations"]), "solve_time_s": float(s.status["solve_time_s"]),
            "wall_time_s": wall, "intervals": int(s.grid.N), "objective": float(s.objective["value"]),
            "keyframe_miss_m": float(s.keyframe_miss()), "substeps": substeps, "guess": s.status["guess"],
            "defects": defects(s)}


def keyframe_sets(n: int, seed: int):
    """[(name, points, yaw)]: the example keyframes, then the OCP comparison's first n sets (the
    relaxation limit's sets, :func:`.relaxation_limit.keyframe_sets`)."""
    from dragaware.experiments.relaxation_limit import keyframe_sets as example_then_comparison

    sets = example_then_comparison(n + 1, seed, example=True)
    return [("example", *sets[0])] + [(str(i), p, y) for i, (p, y) in enumerate(sets[1:])]


def run(n: int = 10, seed: int = 3000, workers: int = 2, out="out/experiments/ground_truth", progress: bool = True,
        substeps: int = SUBSTEPS):
    from tqdm.auto import tqdm

    from dragaware.experiments.runner import results_in_order
    from dragaware.experiments.toolkit import markdown_table
    from dragaware.io import write_atomic, write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sets = [(*s, substeps) for s in keyframe_sets(n, seed)]
    with tqdm(total=len(sets), desc="full OCPs", unit="set", disable=not progress) as bar:
        rows = results_in_order(solve_one, sets, workers=workers, bar=bar)
    summary = {
        "sets": len(rows), "converged": sum(r["success"] for r in rows),
        "max_solve_time_s": max(r["solve_time_s"] for r in rows),
        "max_defect": {k: max(r["defects"][k] for r in rows) for k in rows[0]["defects"]},
        "within_bars": all(r["defects"][k] <= b for r in rows for k, b in DEFECT_BARS.items()),
        "within_time": all(r["solve_time_s"] <= TIME_BAR_S for r in rows),
    }
    write_json(out / "results.json", {"n": n, "seed": seed, "workers": workers, "substeps": substeps,
                                      "bars": {**DEFECT_BARS, "time_s": TIME_BAR_S},
                                      "summary": summary, "sets": rows})
    table = f"{substeps} RK4 sub-steps per grid interval; solve times on {workers} worker(s).\n\n" + markdown_table([{
        "set": str(r["set"]), "converged": f"{r['success']} ({r['message']})", "iterations": str(r["iterations"]),
        "solve time (s)": f"{r['solve_time_s']:.1f}", "V_F": f"{r['objective']:.6g}", "keyframe miss (m)": f"{r['keyframe_miss_m']:.1e}",
        "defect p (m)": f"{r['defects']['position_m']:.2e}", "defect v (m/s)": f"{r['defects']['velocity_m_s']:.2e}",
        "defect rotor speed (rad/s)": f"{r['defects']['rotor_speed_rad_s']:.2e}"} for r in rows])
    write_atomic(out / "table.md", table)
    return rows, summary, table


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10, help="OCP comparison sets besides the example keyframes")
    ap.add_argument("--seed", type=int, default=3000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/experiments/ground_truth")
    ap.add_argument("--substeps", type=int, default=SUBSTEPS, help="RK4 sub-steps per grid interval (the OCPs' default: %(default)s)")
    args = ap.parse_args(argv)
    _, summary, table = run(args.n, args.seed, args.workers, args.out, substeps=args.substeps)
    print(table)
    print(summary)


if __name__ == "__main__":
    main()
