"""Every relaxation against the ground truth: the layered planners, the relaxed OCP over rho, the full OCP.

Keyframe sets: 4 keyframes, consecutive ones 1 to 2 m apart (so the full OCP is feasible), yaw
zero, time by distance / 2 m/s. Every method is put on the same keyframe-aligned grid
(dragaware.ocp.grid) and measured by the same function, the paper's objective of the flown (or
optimised) trajectory (dragaware.ocp.objective):

  (a) minsnap         min-snap flown by SE(3)            (b) minsnap+drag  min-snap flown by se3-drag
  (c) pgd             PGD plan (bundled rho_bar = 0 model, default w) flown by SE(3)
  (d) ipopt           IPOPT plan (same model and w) flown by SE(3)
  (e) relaxed rho=R   the relaxed layered OCP, rho swept (each warm-started from the last)
  (f) full            the full OCP

Flights are noiseless, one controller update per grid interval. Columns: paper objective (and the
relaxed objective for (e)), keyframe miss (largest distance at the keyframe times), position error
against the method's own reference (sum over grid points of |p - r|^2, m^2; none for the full OCP,
which has no reference), saturated fraction (closed loop: intervals whose raw rotor command left
[min, max]; OCPs: intervals with a command at a bound), solve or plan time, IPOPT's verdict.
Writes rows.csv, table.md (per method: medians over the sets), objective_per_set.md,
checks.json (the acceptance figures per set) and objective_vs_rho.png, and each set's rows to
sets/set_NNNN.json as it finishes; ``--resume`` solves only the sets an interrupted run did not
finish. ``--from-rows DIR`` rebuilds the tables, checks and figure from an earlier run's rows.csv.

    .venv/bin/python experiments/ocp_comparison.py [--n 10] [--seed 3000] [--out DIR] [--resume]
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import time
from pathlib import Path

import numpy as np

import dragaware as da
from dragaware import dynamics, spline
from dragaware.cluster import results_as_completed, scheduler_client
from dragaware.errors import InputError
from dragaware.io import read_json, save_figure, write_atomic, write_json
from dragaware.planners.minsnap import minsnap_coefficients
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.ocp.full import solve_full
from dragaware.ocp.grid import keyframe_grid
from dragaware.ocp.guess import fly_on_grid
from dragaware.ocp.objective import paper_objective
from dragaware.ocp.relaxed import rho_sweep
from dragaware.processes import pool_results_as_completed, process_pool
from dragaware.vehicle import CRAZYFLIE_PAPER
from dragaware.experiments.toolkit import csv_table
from dragaware.planners import LEARNED_DEFAULT_WEIGHT

RHOS = (1.0, 10.0, 100.0, 1e3, 1e4)
SPACING_M = (1.0, 2.0)
COLUMNS = ("set", "method", "rho", "paper_objective", "relaxed_objective", "keyframe_miss_m", "position_error_m2",
           "saturated_fraction", "time_s", "success", "iterations", "message", "constraint_residual")


def keyframe_sets(n: int, seed: int):
    cfg = SamplerConfig.test_set(spacing_m=SPACING_M)
    return [sample_keyframes(cfg, seed, i) for i in range(n)]


def _flown_row(i, name, grid, pts, C, controller, plan_time):
    X, U, sat = fly_on_grid(CRAZYFLIE_PAPER, grid, C, controller)
    ref = spline.evaluate(C, grid.t[grid.keyframe_index], grid.t)[:, :3]
    miss = np.linalg.norm(X[dynamics.P].T[grid.keyframe_index] - pts, axis=1).max()
    return {"set": i, "method": name, "rho": "", "paper_objective": paper_objective(CRAZYFLIE_PAPER, grid, X, U)["objective"],
            "relaxed_objective": "", "keyframe_miss_m": miss, "position_error_m2": float(np.sum((X[dynamics.P].T - ref) ** 2)),
            "saturated_fraction": float(sat.mean()), "time_s": plan_time, "success": True, "iterations": "", "message": "",
            "constraint_residual": ""}


def _at_bound_fraction(U):
    v = CRAZYFLIE_PAPER
    tol = 1e-6 * v.rotor_speed_max
    return float(((U <= v.rotor_speed_min + tol) | (U >= v.rotor_speed_max - tol)).any(axis=0).mean())


def _ocp_row(i, name, s):
    gap = s.objective.get("relaxed", {}).get("position_gap", "")
    return {"set": i, "method": name, "rho": "" if s.rho is None else s.rho, "paper_objective": s.objective["objective"],
            "relaxed_objective": s.objective.get("relaxed", {}).get("relaxed_objective", ""),
            "keyframe_miss_m": s.keyframe_miss(), "position_error_m2": gap, "saturated_fraction": _at_bound_fraction(s.U),
            "time_s": s.status["solve_time_s"], "success": s.status["success"], "iterations": s.status["iterations"],
            "message": s.status["message"], "constraint_residual": s.status.get("constraint_residual", "")}


def compare_one(i, pts, yaw, rhos=RHOS, max_iter=3000, model=None):
    """All rows of one keyframe set (a pure function of the set, for local or remote runs); ``model``:
    the learned planners' model folder (default: the bundled rho_bar = 0 model)."""
    d = spline.time_allocation(pts, 2.0)
    grid = keyframe_grid(d)
    t0 = time.perf_counter()
    C0 = minsnap_coefficients(pts[None], yaw[None], d[None])[0]
    t_ms = time.perf_counter() - t0
    rows = [_flown_row(i, "minsnap", grid, pts, C0, "se3", t_ms), _flown_row(i, "minsnap+drag", grid, pts, C0, "se3-drag", t_ms)]
    for planner in ("pgd", "ipopt"):
        plan = da.plan(pts, yaw, planner=planner, model=model)
        rows.append(_flown_row(i, planner, grid, pts, plan.coefficients, "se3", plan.status["solve_time_s"]))
    for s in rho_sweep(pts, yaw, rhos, max_iter=max_iter):
        rows.append(_ocp_row(i, f"relaxed rho={s.rho:g}", s))
    rows.append(_ocp_row(i, "full", solve_full(pts, yaw, max_iter=max_iter)))
    return rows


def _ok(row) -> bool:
    return str(row["success"]) == "True"  # rows from memory hold bools, rows read back from CSV strings


def _tables(rows):
    methods = list(dict.fromkeys(r["method"] for r in rows))
    sets = sorted({r["set"] for r in rows})
    lines = ["| method | median paper objective | median relaxed objective | max keyframe miss (m) | median position error (m^2) "
             "| median saturated fraction | median time (s) | converged |", "|---|---|---|---|---|---|---|---|"]

    def med(vals):
        vals = [float(v) for v in vals if v != ""]
        return f"{np.median(vals):.5g}" if vals else ""

    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        lines.append(f"| {m} | {med(r['paper_objective'] for r in rs)} | {med(r['relaxed_objective'] for r in rs)} | "
                     f"{max(float(r['keyframe_miss_m']) for r in rs):.2e} | {med(r['position_error_m2'] for r in rs)} | "
                     f"{med(r['saturated_fraction'] for r in rs)} | {med(r['time_s'] for r in rs)} | "
                     f"{sum(_ok(r) for r in rs)}/{len(rs)} |")
    per_set = ["| set | " + " | ".join(methods) + " | full lowest of (a)-(d), (f) |", "|---" * (len(methods) + 2) + "|"]
    for s in sets:
        by = {r["method"]: r for r in rows if r["set"] == s}
        layered = [float(by[m]["paper_objective"]) for m in ("minsnap", "minsnap+drag", "pgd", "ipopt")]
        full = by["full"]
        lowest = "yes" if float(full["paper_objective"]) < min(layered) else "NO"
        if not _ok(full):
            lowest += f" (full OCP not converged: {full['message']})"
        per_set.append(f"| {s} | " + " | ".join(f"{float(by[m]['paper_objective']):.4g}" for m in methods) + f" | {lowest} |")
    return "\n".join(lines) + "\n", "\n".join(per_set) + "\n"


def checks(rows) -> dict:
    """The issue's acceptance figures from the rows: full-OCP convergence, time and keyframe miss; the
    relaxed reference gap along rho; relaxed objective / full objective per rho; full lowest of (a)-(d)."""
    sets = sorted({int(r["set"]) for r in rows})
    out = {"sets": len(sets), "per_set": []}
    for s in sets:
        by = {r["method"]: r for r in rows if int(r["set"]) == s}
        full = by["full"]
        rel = sorted((float(r["rho"]), r) for m, r in by.items() if m.startswith("relaxed"))
        gaps = {rho: float(r["position_error_m2"]) for rho, r in rel}
        chain = [gaps[r] for r in (1.0, 100.0, 1e4) if r in gaps]
        layered = min(float(by[m]["paper_objective"]) for m in ("minsnap", "minsnap+drag", "pgd", "ipopt"))
        out["per_set"].append({
            "set": s, "full_converged": _ok(full), "full_time_s": float(full["time_s"]),
            "full_iterations": int(full["iterations"]), "full_keyframe_miss_m": float(full["keyframe_miss_m"]),
            "full_objective": float(full["paper_objective"]), "best_layered_objective": layered,
            "full_lowest": float(full["paper_objective"]) < layered,
            "gap_strictly_decreasing_1_1e2_1e4": all(a > b for a, b in zip(chain, chain[1:])),
            "relaxed_over_full_objective": {f"{rho:g}": float(r["relaxed_objective"]) / float(full["paper_objective"]) for rho, r in rel},
            "relaxed_paper_objective_over_full": {f"{rho:g}": float(r["paper_objective"]) / float(full["paper_objective"]) for rho, r in rel},
        })
    ps = out["per_set"]
    out["full_converged"] = sum(p["full_converged"] for p in ps)
    out["full_max_time_s"] = max(p["full_time_s"] for p in ps)
    out["full_max_keyframe_miss_m"] = max(p["full_keyframe_miss_m"] for p in ps if p["full_converged"]) if out["full_converged"] else None
    out["full_lowest_where_converged"] = all(p["full_lowest"] for p in ps if p["full_converged"])
    out["gap_decreasing_on_every_set"] = all(p["gap_strictly_decreasing_1_1e2_1e4"] for p in ps)
    return out


def _figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = sorted({r["set"] for r in rows})
    cols = min(5, len(sets))
    nrow = int(np.ceil(len(sets) / cols))
    fig, axes = plt.subplots(nrow, cols, figsize=(3.2 * cols, 2.8 * nrow), squeeze=False)
    styles = {"minsnap": ("tab:red", "--"), "minsnap+drag": ("tab:orange", "--"), "pgd": ("tab:green", ":"),
              "ipopt": ("tab:blue", ":"), "full": ("black", "-")}
    for ax, s in zip(axes.ravel(), sets):
        by = [r for r in rows if r["set"] == s]
        rel = [r for r in by if r["method"].startswith("relaxed")]
        rho = [float(r["rho"]) for r in rel]
        ax.loglog(rho, [float(r["paper_objective"]) for r in rel], "o-", color="tab:purple", label="relaxed: paper objective")
        ax.loglog(rho, [float(r["relaxed_objective"]) for r in rel], "s-", color="tab:gray", label="relaxed: its objective")
        for r in by:
            if r["method"] in styles:
                c, ls = styles[r["method"]]
                ax.axhline(float(r["paper_objective"]), color=c, ls=ls, lw=1.2, label=r["method"])
        ax.set_title(f"set {s}", fontsize=9)
        ax.set_xlabel("rho")
    for ax in axes.ravel()[len(sets):]:
        ax.axis("off")
    axes[0, 0].set_ylabel("objective")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    save_figure(fig, path, dpi=130)
    plt.close(fig)


def run(n: int = 10, seed: int = 3000, out="out/experiments/ocp_comparison", rhos=RHOS, max_iter: int = 3000,
        progress: bool = True, scheduler: str | None = None, resume: bool = False, model=None, workers: int = 1):
    """Compare every method on n sets; ``scheduler``: a Dask scheduler's address, to solve the sets on
    its workers (compare_one is a pure function of its set; the rows are written here in set order).

    Each finished set's rows go to ``sets/set_NNNN.json`` at once; ``resume`` keeps the sets an earlier
    run of the same comparison (seed, rhos, max_iter, model) finished there and solves only the others,
    locally or on a cluster alike. Without it, earlier set files are removed first. ``model``: the
    learned planners' model folder (default: the bundled rho_bar = 0 model); on a cluster it must be
    a path the workers can read. ``workers`` > 1: solve the sets in that many local processes (rows
    identical to one process's but for times; CasADi's BLAS runs on one thread in each).
    """
    from tqdm.auto import tqdm

    out = Path(out)
    config = {"seed": seed, "rhos": [float(r) for r in rhos], "spacing_m": list(SPACING_M), "max_iter": max_iter,
              "model": "bundled rho_bar = 0" if model is None else str(model), "weight": LEARNED_DEFAULT_WEIGHT}
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(scheduler_client(scheduler))  # before anything is written
        per_set = _finished_sets(out / "sets", config, n) if resume else _clear_sets(out / "sets")
        (out / "sets").mkdir(parents=True, exist_ok=True)
        sets = keyframe_sets(n, seed)
        todo = [i for i in range(n) if i not in per_set]
        args = [(i, *sets[i], rhos, max_iter, model) for i in todo]
        bar = stack.enter_context(tqdm(total=n, initial=n - len(todo), desc="keyframe sets", unit="set",
                                       disable=not progress))
        if client is not None:
            work = results_as_completed(client, compare_one, args, todo)
        elif workers > 1 and len(todo) > 1:
            pool = process_pool(min(workers, len(todo)))
            stack.callback(pool.shutdown, cancel_futures=True)  # an interrupted run does not wait for the queue
            work = pool_results_as_completed(pool, compare_one, args, todo)
        else:
            work = zip(todo, (compare_one(*a) for a in args))
        for i, set_rows in work:
            per_set[i] = [_plain(r) for r in set_rows]
            # NaN allowed: a failed solve's figures are kept as they came (read_json reads them back)
            write_atomic(_set_path(out / "sets", i), json.dumps({"config": config, "rows": per_set[i]}, indent=1) + "\n")
            rows = [r for k in sorted(per_set) for r in per_set[k]]
            write_atomic(out / "rows.csv", csv_table(rows, COLUMNS))
            bar.update()
    rows = [r for k in sorted(per_set) for r in per_set[k]]
    write_atomic(out / "rows.csv", csv_table(rows, COLUMNS))
    write_json(out / "config.json", {"n": n, **config})
    table, per_set_md = write_summaries(rows, out)
    return rows, table, per_set_md


def _set_path(folder: Path, i: int) -> Path:
    return folder / f"set_{i:04d}.json"


def _plain(row: dict) -> dict:
    """A row with numpy scalars as Python numbers, so it survives JSON unchanged."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in row.items()}


def _clear_sets(folder: Path) -> dict:
    for f in folder.glob("set_*.json"):
        f.unlink()
    return {}


def _finished_sets(folder: Path, config: dict, n: int) -> dict:
    """{set index: rows} of the finished sets below n in folder; InputError if they belong to another comparison."""
    done = {}
    for i in range(n):
        path = _set_path(folder, i)
        if not path.exists():
            continue
        saved = read_json(path, "OCP comparison set")
        if saved.get("config") != config:
            raise InputError(f"{str(folder)!r} holds sets of a different comparison ({saved.get('config')}); "
                             "use another --out, or run without --resume to start afresh")
        rows = saved.get("rows")
        if not (isinstance(rows, list) and rows and all(isinstance(r, dict) and r.get("set") == i for r in rows)):
            raise InputError(f"OCP comparison set file {str(path)!r} does not hold the rows of set {i}")
        done[i] = rows
    return done


def write_summaries(rows, out: Path):
    """table.md, objective_per_set.md, checks.json and the figure from the rows; returns the two tables."""
    table, per_set = _tables(rows)
    write_atomic(out / "table.md", table)
    write_atomic(out / "objective_per_set.md", per_set)
    write_json(out / "checks.json", checks(rows))
    _figure(rows, out / "objective_vs_rho.png")
    return table, per_set


def main():
    try:
        _main()
    except InputError as exc:
        raise SystemExit(f"error: {exc}") from None


def _main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--seed", type=int, default=3000)
    ap.add_argument("--rhos", default=",".join(f"{r:g}" for r in RHOS))
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--out", default="out/experiments/ocp_comparison")
    ap.add_argument("--from-rows", default=None, help="rebuild tables, checks and figure from this run folder")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler: solve the sets on its workers")
    ap.add_argument("--resume", action="store_true", help="keep the sets an interrupted run of the same comparison finished in --out")
    ap.add_argument("--model", default=None, metavar="DIR", help="the learned planners' model (default: bundled rho_bar = 0)")
    ap.add_argument("--workers", type=int, default=1, help="local processes solving sets side by side")
    args = ap.parse_args()
    if args.from_rows:
        with open(Path(args.from_rows) / "rows.csv") as fh:
            rows = list(csv.DictReader(fh))
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        table, per_set = write_summaries(rows, out)
        print(table)
        print(per_set)
        return
    _, table, per_set = run(args.n, args.seed, args.out, tuple(float(r) for r in args.rhos.split(",")), args.max_iter,
                            scheduler=args.scheduler, resume=args.resume, model=args.model, workers=args.workers)
    print(table)
    print(per_set)


if __name__ == "__main__":
    main()
