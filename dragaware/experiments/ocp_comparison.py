"""Every relaxation against the ground truth, and the gap from the full OCP down to min-snap taken apart.

Keyframe sets: 4 keyframes, consecutive ones 1 to 2 m apart (so the full OCP is feasible), yaw
zero, time by distance / 2 m/s. Every method is put on the same keyframe-aligned grid
(dragaware.ocp.grid) and measured by the same function, the full OCP's objective
V = C_h(y) + E(u) of the flown (or optimised) trajectory (dragaware.ocp.objective); the relaxed
OCPs also by their own optimal value (``value``):

  minsnap              min-snap flown by SE(3)          minsnap+drag        min-snap flown by se3-drag
  pgd, ipopt           the learned planners as a user gets them (bundled rho_bar = 0 model, its
                       weight, verified), flown by SE(3)
  pgd unverified       PGD's 30th iterate, unverified   learned converged   IPOPT on the same learned
                                                                            objective to convergence
  exact                the exact planner (the simulated loop's cost in place of the network)
  relaxed spline rho=R the relaxed OCP with a spline reference (A c = b), rho swept upwards
  full                 the full OCP
  relaxed grid rho=R   the exact relaxation (reference free on the grid), rho swept downwards
                       from the full OCP's solution

The ladder (:func:`ladder`, ladder.md): per set, each step's gap in V with its cause: relaxation
V_F - V_G(rho), parameterisation V_S(rho) - V_G(rho), fixed policy V(exact) - V_F, learning
V(learned converged) - V(exact), optimiser V(pgd unverified) - V(learned converged), verification
V(pgd) - V(pgd unverified), and min-snap V(minsnap) - V(pgd). The first two are bounds of the
theory (non-negative up to solver tolerance); the others compare flown trajectories, which miss
the keyframes and the rest conditions by their tracking error, so they are not bounded by V_F and
may take either sign: their objective is the planners' own (c'Hc + w cost), not V.

Flights are noiseless, one controller update per grid interval. Columns: paper objective V (and the
relaxed problem's own optimum for the relaxed OCPs), the learned planners' own objective
c'Hc + w g(c), keyframe miss (largest distance at the keyframe times), position error against
the method's own reference (sum over grid points of |p - r|^2, m^2; none for the full OCP, which
has no reference), saturated fraction (closed loop: intervals whose raw rotor command left
[min, max]; OCPs: intervals with a command at a bound), solve or plan time, IPOPT's verdict.
Writes rows.csv, table.md (per method: medians over the sets), objective_per_set.md, ladder.md,
checks.json (the acceptance figures per set) and objective_vs_rho.png, and each set's rows to
sets/set_NNNN.json as it finishes; ``--resume`` solves only the sets an interrupted run did not
finish. ``--from-rows DIR`` rebuilds the tables, checks and figure from an earlier run's rows.csv.

    .venv/bin/python experiments/ocp_comparison.py [--n 10] [--seed 3000] [--out DIR] [--resume]
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import time
from pathlib import Path

import numpy as np

import dragaware as da
from dragaware import dynamics, spline
from dragaware.cluster import scheduler_client
from dragaware.errors import InputError
from dragaware.io import save_figure, write_atomic, write_json
from dragaware.planners.minsnap import minsnap_coefficients
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.ocp.full import solve_full
from dragaware.ocp.grid import keyframe_grid
from dragaware.ocp.guess import fly_on_grid
from dragaware.ocp.objective import paper_objective
from dragaware.ocp.relaxed import rho_sweep
from dragaware.ocp.transcription import SUBSTEPS
from dragaware.vehicle import CRAZYFLIE_PAPER
from dragaware.experiments.runner import SetFiles, each_set
from dragaware.experiments.toolkit import csv_table, markdown_table
from dragaware.experiments import EXACT_OPTIMIZER

RHOS = (1.0, 10.0, 100.0, 1e3, 1e4)
SPACING_M = (1.0, 2.0)
COLUMNS = ("set", "method", "rho", "paper_objective", "value", "relaxed_objective", "gap", "planner_objective", "keyframe_miss_m",
           "position_error_m2", "saturated_fraction", "time_s", "success", "iterations", "message", "constraint_residual")
FLOWN = ("minsnap", "minsnap+drag", "pgd", "ipopt", "pgd unverified", "learned converged", "exact")
CONVERGED_ITERATIONS = 1000  # IPOPT's limit for the learned objective's converged solve


def keyframe_sets(n: int, seed: int):
    cfg = SamplerConfig.test_set(spacing_m=SPACING_M)
    return [sample_keyframes(cfg, seed, i) for i in range(n)]


def _flown_row(i, name, grid, pts, C, controller, plan_time, planner_objective="", iterations=""):
    X, U, sat = fly_on_grid(CRAZYFLIE_PAPER, grid, C, controller)
    ref = spline.evaluate(C, grid.t[grid.keyframe_index], grid.t)[:, :3]
    miss = np.linalg.norm(X[dynamics.P].T[grid.keyframe_index] - pts, axis=1).max()
    return {"set": i, "method": name, "rho": "", "paper_objective": paper_objective(CRAZYFLIE_PAPER, grid, X, U)["objective"],
            "value": "", "relaxed_objective": "", "gap": "", "planner_objective": planner_objective, "keyframe_miss_m": miss,
            "position_error_m2": float(np.sum((X[dynamics.P].T - ref) ** 2)), "saturated_fraction": float(sat.mean()),
            "time_s": plan_time, "success": True, "iterations": iterations, "message": "", "constraint_residual": ""}


def _at_bound_fraction(U):
    v = CRAZYFLIE_PAPER
    tol = 1e-6 * v.rotor_speed_max
    return float(((U <= v.rotor_speed_min + tol) | (U >= v.rotor_speed_max - tol)).any(axis=0).mean())


def _ocp_row(i, name, s):
    gap = s.objective.get("relaxed", {}).get("position_gap", "")
    return {"set": i, "method": name, "rho": "" if s.rho is None else s.rho, "paper_objective": s.objective["objective"],
            "value": s.objective["value"], "relaxed_objective": s.objective.get("relaxed", {}).get("relaxed_objective", ""),
            "gap": s.objective["parts"].get("gap", ""), "planner_objective": "",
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
    for name, kw in (("pgd", {"planner": "pgd"}), ("ipopt", {"planner": "ipopt"}),
                     ("pgd unverified", {"planner": "pgd", "verify": False}),
                     ("learned converged", {"planner": "ipopt", "verify": False, "iterations": CONVERGED_ITERATIONS})):
        plan = da.plan(pts, yaw, model=model, **kw)
        rows.append(_flown_row(i, name, grid, pts, plan.coefficients, "se3", plan.status["solve_time_s"],
                               plan.status["objective"], plan.status["iterations"]))
    plan = da.plan(pts, yaw, planner="exact", optimizer=EXACT_OPTIMIZER, model=model)
    rows.append(_flown_row(i, "exact", grid, pts, plan.coefficients, "se3", plan.status["solve_time_s"],
                           plan.status["objective"], plan.status["iterations"]))
    for s in rho_sweep(pts, yaw, rhos, max_iter=max_iter, reference="spline"):
        rows.append(_ocp_row(i, f"relaxed spline rho={s.rho:g}", s))
    full = solve_full(pts, yaw, max_iter=max_iter)
    rows.append(_ocp_row(i, "full", full))
    grid_rows = [_ocp_row(i, f"relaxed grid rho={s.rho:g}", s)
                 for s in rho_sweep(pts, yaw, sorted(rhos, reverse=True), max_iter=max_iter, reference="grid", warm_start=full)]
    return rows + grid_rows[::-1]


def _ok(row) -> bool:
    return str(row["success"]) == "True"  # rows from memory hold bools, rows read back from CSV strings


def _tables(rows):
    methods = list(dict.fromkeys(r["method"] for r in rows))
    sets = sorted({r["set"] for r in rows})

    def med(vals):
        vals = [float(v) for v in vals if v != ""]
        return f"{np.median(vals):.5g}" if vals else ""

    summary = []
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        summary.append({
            "method": m, "median paper objective V": med(r["paper_objective"] for r in rs),
            "median own optimum": med(r["value"] for r in rs), "median planner objective": med(r["planner_objective"] for r in rs),
            "max keyframe miss (m)": f"{max(float(r['keyframe_miss_m']) for r in rs):.2e}",
            "median position error (m^2)": med(r["position_error_m2"] for r in rs),
            "median saturated fraction": med(r["saturated_fraction"] for r in rs), "median time (s)": med(r["time_s"] for r in rs),
            "converged": f"{sum(_ok(r) for r in rs)}/{len(rs)}"})
    per_set = []
    for s in sets:
        by = {r["method"]: r for r in rows if r["set"] == s}
        full = by["full"]
        lowest = "yes" if float(full["paper_objective"]) < min(float(by[m]["paper_objective"]) for m in FLOWN) else "NO"
        if not _ok(full):
            lowest += f" (full OCP not converged: {full['message']})"
        per_set.append({"set": s, **{m: f"{float(by[m]['paper_objective']):.4g}" for m in methods}, "full lowest of the flown": lowest})
    return markdown_table(summary), markdown_table(per_set, ["set", *methods, "full lowest of the flown"])


def _by_set(rows) -> dict:
    """{set: {method: row}} in set order (rows from memory or read back from CSV alike)."""
    out = {}
    for r in sorted(rows, key=lambda r: int(r["set"])):
        out.setdefault(int(r["set"]), {})[r["method"]] = r
    return out


def _relaxed(by: dict, reference: str) -> dict:
    """{rho: row} of one set's relaxed solves with this reference."""
    prefix = f"relaxed {reference} rho="
    return {float(r["rho"]): r for m, r in by.items() if m.startswith(prefix)}


# (name, cause, upper rung, lower rung): each gap is V(upper) - V(lower); rungs name a method, or
# "grid" / "spline" for the relaxed OCPs' own optimum at the ladder's rho
LADDER = (
    ("relaxation", "r free, the gap to y(x) penalised instead of r = y(x)", "full", "grid"),
    ("parameterisation", "r a spline through the keyframes (A c = b) instead of free on the grid", "spline", "grid"),
    ("fixed policy", "the states flown by the fixed SE(3) loop from a spline reference, not optimised", "exact", "full"),
    ("learning", "the network's cost in place of the simulated loop's", "learned converged", "exact"),
    ("optimiser", "PGD's 30 iterations in place of a converged solve", "pgd unverified", "learned converged"),
    ("verification", "the flown iterate with the lowest true objective (or min-snap) in place of PGD's last", "pgd", "pgd unverified"),
    ("min-snap", "min-snap in place of the default learned plan", "minsnap", "pgd"),
)


def ladder(rows, rho: float | None = None) -> dict:
    """Per set, V at each rung and each step's gap (LADDER) at the relaxed OCPs' ``rho`` (default:
    the largest of the run), absolute and relative to V_F; with medians, minima and maxima."""
    out = {"rho": None, "steps": [{"name": n, "cause": c, "upper": u, "lower": lo} for n, c, u, lo in LADDER], "per_set": []}
    for s, by in _by_set(rows).items():
        grid, spl = _relaxed(by, "grid"), _relaxed(by, "spline")
        at = rho if rho is not None else max(set(grid) & set(spl))
        out["rho"] = at
        V = {m: float(by[m]["paper_objective"]) for m in FLOWN}
        V["full"] = float(by["full"]["value"])
        V["grid"], V["spline"] = float(grid[at]["value"]), float(spl[at]["value"])
        gaps = {n: V[u] - V[lo] for n, _, u, lo in LADDER}
        out["per_set"].append({"set": s, "V": V, "gap": gaps, "gap_over_full": {n: g / V["full"] for n, g in gaps.items()}})
    out["summary"] = {}
    for n, *_ in LADDER:
        rel = np.array([p["gap_over_full"][n] for p in out["per_set"]])
        out["summary"][n] = {"median_over_full": float(np.median(rel)), "min_over_full": float(rel.min()),
                             "max_over_full": float(rel.max()), "negative_sets": int((rel < 0).sum())}
    return out


def ladder_table(lad: dict) -> str:
    intro = (f"The gap from the full OCP down to min-snap, step by step, at rho = {lad['rho']:g} (gap / V_F over the "
             f"{len(lad['per_set'])} sets; V the full OCP's objective of each trajectory).\n\n")
    steps = []
    for step in lad["steps"]:
        sm = lad["summary"][step["name"]]
        steps.append({"step": step["name"], "V(upper) - V(lower)": f"V({step['upper']}) - V({step['lower']})",
                      "cause": step["cause"], "median": f"{sm['median_over_full']:.4g}", "min": f"{sm['min_over_full']:.4g}",
                      "max": f"{sm['max_over_full']:.4g}", "sets below 0": str(sm["negative_sets"])})
    names = list(lad["per_set"][0]["V"])
    per_set = [{"set": str(p["set"]), **{k: f"{v:.5g}" for k, v in p["V"].items()}} for p in lad["per_set"]]
    return intro + markdown_table(steps) + "\n" + markdown_table(per_set, ["set", *names])


def checks(rows) -> dict:
    """The acceptance figures from the rows: full-OCP convergence, time and keyframe miss; the exact
    relaxation below V_F (P1), monotone in rho with a falling gap (P2); the spline relaxation above
    the grid one (P4); the relaxed objectives over V_F per rho; the full OCP lowest of the flown."""
    per = _by_set(rows)
    out = {"sets": len(per), "per_set": []}
    for s, by in per.items():
        full = by["full"]
        VF = float(full["value"])
        grid, spl = _relaxed(by, "grid"), _relaxed(by, "spline")
        rg = sorted(grid)
        VG = [float(grid[r]["value"]) for r in rg]
        gap = [float(grid[r]["gap"]) for r in rg]
        flown = min(float(by[m]["paper_objective"]) for m in FLOWN)
        out["per_set"].append({
            "set": s, "full_converged": _ok(full), "full_time_s": float(full["time_s"]),
            "full_iterations": int(full["iterations"]), "full_keyframe_miss_m": float(full["keyframe_miss_m"]),
            "full_objective": VF, "best_flown_objective": flown, "full_lowest": float(full["paper_objective"]) < flown,
            "grid_converged": all(_ok(grid[r]) for r in rg), "spline_converged": all(_ok(r) for r in spl.values()),
            "P1_grid_below_full": all(v <= VF * (1 + 1e-6) for v in VG),
            "P2_grid_nondecreasing": all(b >= a * (1 - 1e-6) for a, b in zip(VG, VG[1:])),
            "P2_gap_nonincreasing": all(b <= a * (1 + 1e-6) + 1e-12 for a, b in zip(gap, gap[1:])),
            "P4_spline_above_grid": all(float(spl[r]["value"]) >= float(grid[r]["value"]) * (1 - 1e-6) for r in rg if r in spl),
            "relaxation_gap_over_full": {f"{r:g}": (VF - v) / VF for r, v in zip(rg, VG)},
            "spline_over_full": {f"{r:g}": float(spl[r]["value"]) / VF for r in sorted(spl)},
            "spline_paper_objective_over_full": {f"{r:g}": float(spl[r]["paper_objective"]) / VF for r in sorted(spl)},
        })
    ps = out["per_set"]
    out["full_converged"] = sum(p["full_converged"] for p in ps)
    out["full_max_time_s"] = max(p["full_time_s"] for p in ps)
    out["full_max_keyframe_miss_m"] = max(p["full_keyframe_miss_m"] for p in ps if p["full_converged"]) if out["full_converged"] else None
    out["full_lowest_where_converged"] = all(p["full_lowest"] for p in ps if p["full_converged"])
    for key in ("P1_grid_below_full", "P2_grid_nondecreasing", "P2_gap_nonincreasing", "P4_spline_above_grid"):
        out[key + "_on_every_set"] = all(p[key] for p in ps)
    return out


def _figure(rows, lad: dict, path):
    """Above: the relaxed optima over rho, each set's V_G / V_F and V_S / V_F; below: the ladder's
    (``lad``, :func:`ladder` of the rows) rungs, V / V_F per set (dots) and their median (bar);
    stacked, drawn for the site's width (:mod:`dragaware.plotstyle`), a colour per set."""
    from matplotlib.figure import Figure

    from dragaware import plotstyle

    plotstyle.apply()
    per = _by_set(rows)
    fig = Figure(figsize=(plotstyle.WIDTH_IN, 9.5))
    left, right = fig.subplots(2, 1)
    colours = [plotstyle.series(k) for k in range(len(per))]
    for by, colour in zip(per.values(), colours):
        VF = float(by["full"]["value"])
        for reference, style in (("grid", "o-"), ("spline", "s--")):
            rel = _relaxed(by, reference)
            rho = sorted(rel)
            left.loglog(rho, [float(rel[r]["value"]) / VF for r in rho], style, color=colour, lw=1, ms=4, alpha=0.8)
    ink = plotstyle.INK
    left.axhline(1.0, color=ink, lw=2.5, zorder=5)
    left.plot([], [], "o-", color=plotstyle.REFERENCE_LINE, label="grid reference (exact relaxation): V_G / V_F")
    left.plot([], [], "s--", color=plotstyle.REFERENCE_LINE, label="spline reference (A c = b): V_S / V_F")
    left.plot([], [], color=ink, lw=2.5, label="full OCP (V_F)")
    left.set_xlabel("rho (gap weight, per mm^2 s)")
    left.set_ylabel("optimal value / full OCP's")
    left.set_title(f"relaxed optima over rho ({len(per)} sets, one colour each)")
    left.legend(loc="upper left")
    rungs = ["grid", "full", "spline", "exact", "learned converged", "pgd unverified", "pgd", "minsnap"]
    labels = [f"grid\nrho={lad['rho']:.0e}", "full\nOCP", f"spline\nrho={lad['rho']:.0e}", "exact\nplanner",
              "learned,\nconverged", "PGD,\nunverified", "PGD\n(default)", "min-\nsnap"]
    for k, rung in enumerate(rungs):
        ratio = np.array([p["V"][rung] / p["V"]["full"] for p in lad["per_set"]])
        right.scatter(np.full(len(ratio), k) + np.linspace(-0.15, 0.15, len(ratio)), ratio, s=18, color=colours[:len(ratio)],
                      zorder=3)
        right.hlines(np.median(ratio), k - 0.3, k + 0.3, color=ink, lw=2, zorder=4)
    right.axhline(1.0, color=ink, lw=1, ls=":", zorder=1)
    right.set_yscale("log")
    right.set_xticks(range(len(rungs)), labels)
    right.set_ylabel("V / V_F (the full OCP's objective)")
    right.set_title("the ladder: each method under the full OCP's objective (bar: median)")
    for ax in (left, right):
        ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=130)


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
              "model": "bundled rho_bar = 0" if model is None else str(model), "weight": "the model's default",
              "substeps": SUBSTEPS}
    files = SetFiles(out / "sets", config, "OCP comparison set", settings_key="config", result_key="rows")
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(scheduler_client(scheduler))  # before anything is written
        per_set = files.start(n, resume, valid=_rows_of_set)
        sets = keyframe_sets(n, seed)
        todo = [i for i in range(n) if i not in per_set]
        args = [(i, *sets[i], rhos, max_iter, model) for i in todo]
        bar = stack.enter_context(tqdm(total=n, initial=n - len(todo), desc="keyframe sets", unit="set",
                                       disable=not progress))
        work = stack.enter_context(each_set(compare_one, args, todo, client, workers))
        for i, set_rows in work:
            per_set[i] = [_plain(r) for r in set_rows]
            files.save(i, per_set[i])
            rows = [r for k in sorted(per_set) for r in per_set[k]]
            write_atomic(out / "rows.csv", csv_table(rows, COLUMNS))
            bar.update()
    rows = [r for k in sorted(per_set) for r in per_set[k]]
    write_atomic(out / "rows.csv", csv_table(rows, COLUMNS))
    write_json(out / "config.json", {"n": n, **config})
    table, per_set_md = write_summaries(rows, out)
    return rows, table, per_set_md


def _plain(row: dict) -> dict:
    """A row with numpy scalars as Python numbers, so it survives JSON unchanged."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in row.items()}


def _rows_of_set(i: int, rows) -> bool:
    """Whether a kept set file's rows are set i's."""
    return isinstance(rows, list) and bool(rows) and all(isinstance(r, dict) and r.get("set") == i for r in rows)


def write_summaries(rows, out: Path):
    """table.md, objective_per_set.md, checks.json and the figure from the rows; returns the two tables."""
    table, per_set = _tables(rows)
    write_atomic(out / "table.md", table)
    write_atomic(out / "objective_per_set.md", per_set)
    lad = ladder(rows)
    write_json(out / "checks.json", {**checks(rows), "ladder": lad})
    write_atomic(out / "ladder.md", ladder_table(lad))
    _figure(rows, lad, out / "objective_vs_rho.png")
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
