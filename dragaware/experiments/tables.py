"""The comparison tables: every method on the test sets, and the OCPs on the OCP comparison's sets.

Test-set table (rows minsnap, minsnap+drag, pgd, ipopt on all test sets; exact on the first
``exact_sets``): position error (m^2; median and quartiles), its ratio to min-snap's on the same
sets (median), the fraction of sets improved, crashes, the mean saturated fraction and the median
plan time per set. The learned planners use the bundled rho_bar = 0 model and the default weight;
the exact planner its own default weight (the true simulated cost in place of the network).
Flights: SE(3) (se3-drag for minsnap+drag), motor noise, paired streams.

OCP table (when the run size has OCP sets): the relaxed and the full OCP do not fit the test sets
(the full OCP is only feasible when keyframes are closer, 1 to 2 m), so they are compared on their
own sets by :mod:`.ocp_comparison` (paper objective, keyframe miss, position error against the
method's reference, saturation, time, IPOPT's verdict); its table is written beside this one.
Writes tables.md and tables.csv (and ocp_comparison/ when it runs).

    .venv/bin/python experiments/tables.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import dragaware as da
from ..io import write_atomic, write_json
from .cli_common import figure_main
from .toolkit import csv_table, markdown_table
from .paper_setup import FULL, OURS, TEXT, Profile, RunSize, fly, learned_plans, minsnap_baseline, models_or_bundled
from . import EXACT_OPTIMIZER

COLUMNS = ("method", "sets", "position_error_median_m2", "position_error_q25_m2", "position_error_q75_m2",
           "median_ratio_to_minsnap", "fraction_improved", "crashes", "saturated_fraction", "median_plan_time_s")


def _row(name, flown, base_err, times):
    err = flown.position_error
    q25, q50, q75 = np.quantile(err, [0.25, 0.5, 0.75])
    ratio = err / base_err
    return {"method": name, "sets": len(err), "position_error_median_m2": float(q50), "position_error_q25_m2": float(q25),
            "position_error_q75_m2": float(q75), "median_ratio_to_minsnap": float(np.median(ratio)),
            "fraction_improved": float(np.mean(ratio < 1)), "crashes": int(flown.crashed.sum()),
            "saturated_fraction": float(np.mean(flown.saturated_fraction)), "median_plan_time_s": float(np.median(times))}


def test_set_rows(size: RunSize, models: dict | None = None, progress: bool = True, profile: Profile = TEXT) -> list[dict]:
    from tqdm.auto import tqdm

    from ..planners.problem import starting_coefficients

    model = str(models_or_bundled(models, profile)[OURS["rho_bar"]])
    b = minsnap_baseline(size.test_sets, profile)
    pts, yaw, d, problem, base = b.points, b.yaw, b.durations, b.problem, b.flights
    t0 = time.perf_counter()
    # timed here: the baseline's plans are shared with the other experiments
    starting_coefficients(pts, yaw, d, bounds=profile.minsnap_bounds)
    t_minsnap = np.full(len(d), (time.perf_counter() - t0) / len(d))
    rows = [_row("minsnap", base, base.position_error, t_minsnap),
            _row("minsnap+drag", fly(problem.c0, d, "se3-drag", profile=profile), base.position_error, t_minsnap)]
    for planner in (("pgd", "ipopt") if profile is TEXT else (profile.planner,)):
        C, _, info = learned_plans(size.test_sets, planner, model, profile.weight, profile)
        rows.append(_row(planner, fly(C, d, profile=profile), base.position_error, info["solve_time_s"]))
    n = min(size.exact_sets, len(d))
    C, times = [], []
    for i in tqdm(range(n), desc="tables: exact planner", unit="set", disable=not progress):
        t0 = time.perf_counter()
        C.append(da.plan(pts[i], yaw[i], planner="exact", optimizer=EXACT_OPTIMIZER).vector())
        times.append(time.perf_counter() - t0)
    rows.append(_row("exact", fly(np.stack(C), d[:n], index=np.arange(n), profile=profile), base.position_error[:n], times))
    return rows


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None, progress: bool = True,
        scheduler: str | None = None, resume: bool = False, workers: int = 1, profile: Profile = TEXT) -> dict:
    """The tables into ``out``; ``scheduler``: a Dask scheduler on whose workers the OCP sets are solved;
    ``resume``: keep the OCP sets an interrupted run finished, ``workers``: local processes solving
    them (see :func:`.ocp_comparison.run`). The OCP comparison's learned planners use the default
    bundled rho_bar = 0 model (planner-aware) at its own weight, as ``da.plan`` does (the test-set
    rows: the paper recipe's, w as the paper's planner); with ``--retrain``, the retrained one."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = test_set_rows(size, models, progress, profile)
    exact_note = "" if size.exact_sets >= size.test_sets else (
        f" The exact row covers the first {min(size.exact_sets, size.test_sets)} test sets (its ratio is to min-snap on those).")
    if profile is TEXT:
        setting = (f"## Test sets ({size.test_sets}, the paper's evaluation distribution; motor noise, paired streams)",
                   f"Learned planners: bundled rho_bar = 0 model, w = {OURS['weight']:g}; exact planner: its default weight.")
    else:
        setting = (f"## Test sets ({size.test_sets}, the paper's code's distribution; motor noise, paired streams)",
                   "Min-snap with RotorPy's speed bounds (the baseline and the start); accelerated PGD, 100 iterations, "
                   f"the lowest-residual iterate, bundled paper-code rho_bar = 0 model, w = {profile.weight:g}; "
                   "exact planner: its default weight, from min-snap without bounds.")
    md = [f"# Comparison tables ({size.name} run, {profile.name} profile)", "", setting[0], "", setting[1] + exact_note, "",
          markdown_table(rows, COLUMNS)]
    res = {"size": size.name, "profile": profile.name, "rows": rows}
    if size.ocp_sets and profile is TEXT:
        from . import ocp_comparison

        ocp_model = None if models is None else models_or_bundled(models)[OURS["rho_bar"]]  # --retrain: the new one
        ocp_rows, table, per_set = ocp_comparison.run(n=size.ocp_sets, out=out / "ocp_comparison", max_iter=size.ocp_max_iter,
                                               progress=progress, scheduler=scheduler, resume=resume, model=ocp_model,
                                               workers=workers)
        md += [f"## OCP comparison sets ({size.ocp_sets}, keyframes 1 to 2 m apart; see ocp_comparison/)", "", table, "",
               per_set, ""] + ([ocp_comparison.ladder_table(ocp_comparison.ladder(ocp_rows))] if ocp_rows else [])
        res["ocp_checks"] = "ocp_comparison/checks.json"
    elif profile is not TEXT:
        md += ["## OCP comparison", "", "Not part of the code profile: the OCPs are ours, the same in both profiles "
               "(the text profile's run solves them).", ""]
    else:
        md += ["## OCP comparison", "", f"Not part of the {size.name} run (the full run solves the OCPs on 10 sets).", ""]
    write_atomic(out / "tables.md", "\n".join(md))
    write_atomic(out / "tables.csv", csv_table(rows, COLUMNS))
    write_json(out / "tables.json", res)
    return res


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
