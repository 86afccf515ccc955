"""The relaxation in the limit: the full OCP's optimum V_F against the relaxed OCPs over rho.

Per keyframe set (by default the OCP comparison's sets, :func:`.ocp_comparison.keyframe_sets`, and
the bundled example keyframes first), with one trajectory cost and one feasible set for all
(:mod:`dragaware.ocp.layered`):

* the full OCP, V_F, and its largest multiplier of r = y(x) per unit weight, rho*; V_F is polished:
  solved once more from its solution to IPOPT's tolerance 1e-9 (``L1_IPOPT_OPTIONS``), the accuracy
  of the l1 solves it is compared with;
* the exact relaxation, the reference free on the grid, quadratic gap: V_G(rho) for rho from 1e6
  down to 1 in steps of sqrt(10), the first solve started from the full optimum with r = y(x), each
  next one from the last;
* the same with the l1 gap at rho = rho*/10, rho*/2, 2 rho*, 10 rho* (each from the full optimum,
  IPOPT started on its barrier path there: ``L1_IPOPT_OPTIONS``);
* the paper's planning form, the reference a spline with A c = b: V_S(rho) at each whole decade of
  the sweep, upwards, the first started from the grid solution at that rho; a solve that stops
  unconverged (IPOPT's iteration limit) is solved once more from the grid solution at its rho, into
  its row's ``retry``, and V_S there is the retry's where that converged (the chain is not changed:
  the later solves started from the unconverged iterate). Kept sets without them get their retries
  when resumed.

Checked per set: V_G <= V_F (1 + 1e-6) (P1); V_G nondecreasing and the gap nonincreasing in rho,
to solver tolerance, (V_F - V_G) / V_F at rho = 1e6 and the log-log slope of V_F - V_G against rho
over the last decade (P2); |V_l1 - V_F| / V_F above rho* (exact penalty); V_S >= V_G (P4), the
parameterisation gap V_S / V_G per rho. Writes limit.json, table.md and limit.png; each finished
set goes to ``sets/set_NNNN.json`` and into limit.json at once, and ``--resume`` keeps those of the
same settings (``--resume-from``: those of another run's limit.json, e.g. a committed one).

    .venv/bin/python experiments/relaxation_limit.py [--n 10] [--seed 3000] [--no-example] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dragaware.errors import InputError
from dragaware.io import write_atomic
from dragaware.experiments.toolkit import markdown_table
from dragaware.ocp.transcription import FROM_OPTIMUM_OPTIONS, SUBSTEPS

RHOS = tuple(10.0 ** (k / 2) for k in range(12, -1, -1))  # 1e6 down to 1, steps of sqrt(10)
L1_FACTORS = (0.1, 0.5, 2.0, 10.0)
TOLERANCE = 1e-6  # relative, for the orderings that hold exactly at the optima
L1_IPOPT_OPTIONS = FROM_OPTIMUM_OPTIONS  # the l1 solves and V_F's polish (the options' reasons: ocp.transcription)


def limit_one(i: int, points, yaw, rhos=RHOS, max_iter: int = 3000) -> dict:
    """Every solve of one keyframe set (module doc); a pure function of its arguments."""
    from dragaware.ocp.relaxed import solve_relaxed

    first, full, solved = _grid_chain(points, yaw, rhos, max_iter)
    V_F = full.objective["value"]
    rho_star = float(max(full.extra["multipliers"]["tie_max"].values()))
    grid = [_row(rho, solved[rho]) for rho in sorted(rhos, reverse=True)]
    # the spline form from the smallest whole decade up, the first from the grid solution there, each
    # next from the last spline solution (from the grid solution at a large rho IPOPT settles in a
    # poorer local minimum: the spline cannot follow it)
    spl, last = [], None
    for rho in sorted(r for r in rhos if float(np.log10(r)).is_integer()):
        last = solve_relaxed(points, yaw, rho, reference="spline", warm_start=last or solved[rho], max_iter=max_iter)
        spl.append(_row(rho, last))
    l1 = [_row(f * rho_star, solve_relaxed(points, yaw, f * rho_star, reference="grid", penalty="l1", warm_start=full,
                                             max_iter=max_iter, ipopt_options=L1_IPOPT_OPTIONS)) for f in L1_FACTORS]
    _retry_splines(points, yaw, spl, solved, max_iter)
    polish = {"value_before": first.objective["value"], "iterations": int(full.status["iterations"]),
              "time_s": float(full.status["solve_time_s"])}
    full_row = {"value": V_F, **_status(first), "success": bool(first.status["success"] and full.status["success"]),
                "polish": polish}
    return {"set": i, "points": np.asarray(points).tolist(), "full": full_row, "rho_star": rho_star,
            "tie_max": full.extra["multipliers"]["tie_max"], "grid": grid[::-1], "spline": spl, "l1": l1}


def _grid_chain(points, yaw, rhos, max_iter: int, down_to: float = 0.0):
    """(first, full, {rho: solution}): the full OCP, polished (module doc), and the exact relaxation
    from the largest rho down to ``down_to``, the first started from the full optimum, each next from
    the last."""
    from dragaware.ocp.full import solve_full
    from dragaware.ocp.relaxed import solve_relaxed

    first = solve_full(points, yaw, max_iter=max_iter)
    full = solve_full(points, yaw, max_iter=max_iter, warm_start=first, ipopt_options=L1_IPOPT_OPTIONS)
    solved, last = {}, full
    for rho in sorted(rhos, reverse=True):
        if rho < down_to:
            break
        solved[rho] = last = solve_relaxed(points, yaw, rho, reference="grid", warm_start=last, max_iter=max_iter)
    return first, full, solved


def _retry_splines(points, yaw, spline_rows: list, grid_solutions: dict, max_iter: int) -> None:
    """Solve every spline row that stopped unconverged once more, from the grid solution at its rho
    (the other start the two forms have), into the row's ``retry``. The chain is left as it was: the
    later rows started from the unconverged iterate."""
    from dragaware.ocp.relaxed import solve_relaxed

    for row in _unretried(spline_rows):
        s = solve_relaxed(points, yaw, row["rho"], reference="spline", warm_start=grid_solutions[row["rho"]],
                          max_iter=max_iter)
        row["retry"] = {**_row(row["rho"], s), "start": "the grid solution at this rho"}


def _unretried(spline_rows: list) -> list:
    """The unconverged spline rows without their retry."""
    return [r for r in spline_rows if not r["success"] and "retry" not in r]


def needs_retry(result: dict) -> bool:
    """Whether a set's result has an unconverged spline row without its retry (e.g. a result of a
    version before the retries)."""
    return bool(_unretried(result["spline"]))


def retry_unconverged(i: int, points, yaw, result: dict, rhos=RHOS, max_iter: int = 3000) -> dict:
    """``result`` with the retries of :func:`_retry_splines` added; the grid solutions they start
    from are solved again (the same solves as :func:`limit_one`'s, down to the smallest such rho)."""
    import copy

    result = copy.deepcopy(result)
    failed = _unretried(result["spline"])
    if failed:
        _, _, solved = _grid_chain(points, yaw, rhos, max_iter, down_to=min(r["rho"] for r in failed))
        _retry_splines(points, yaw, result["spline"], solved, max_iter)
    return result


def spline_optima(result: dict) -> list:
    """The spline rows with an unconverged one replaced by its retry where the retry converged."""
    return [r["retry"] if not r["success"] and r.get("retry", {}).get("success") else r for r in result["spline"]]


def _status(s) -> dict:
    st = s.status
    return {"success": bool(st["success"]), "iterations": int(st["iterations"]), "time_s": float(st["solve_time_s"]),
            "message": st["message"]}


def _row(rho: float, s) -> dict:
    return {"rho": float(rho), "value": float(s.objective["value"]), "gap": float(s.objective["parts"]["gap"]),
            "paper_objective": float(s.objective["objective"]), **_status(s)}


def checks(result: dict) -> dict:
    """The properties of one set's solves (module doc)."""
    V_F = result["full"]["value"]
    g = result["grid"]  # increasing rho
    vals = np.array([r["value"] for r in g])
    gaps = np.array([r["gap"] for r in g])
    rhos = np.array([r["rho"] for r in g])
    rel = (V_F - vals) / V_F
    by_rho = {r["rho"]: r["value"] for r in g}
    last = rhos >= rhos.max() / 10
    slope = float(np.polyfit(np.log10(rhos[last]), np.log10(np.maximum(V_F - vals[last], 1e-300)), 1)[0]) if last.sum() > 1 else None
    above = [r for r in result["l1"] if r["rho"] > result["rho_star"]]
    spline = spline_optima(result)
    return {
        "set": result["set"], "V_F": V_F, "full_iterations": result["full"]["iterations"], "full_time_s": result["full"]["time_s"],
        "all_converged": bool(result["full"]["success"] and all(r["success"] for k in ("grid", "l1") for r in result[k])
                              and all(r["success"] for r in spline)),
        "P1_max_VG_over_VF": float((vals / V_F).max()),
        "P2_VG_nondecreasing": bool(np.all(np.diff(vals) >= -TOLERANCE * V_F)),
        "P2_gap_nonincreasing": bool(np.all(np.diff(gaps) <= TOLERANCE * np.maximum(gaps[:-1], 1e-12) + 1e-9)),
        "P2_rel_gap_at_max_rho": float(rel[-1]), "P2_slope_last_decade": slope,
        "rho_star": result["rho_star"],
        "l1_rel_error_above_rho_star": float(max(abs(r["value"] - V_F) / V_F for r in above)) if above else None,
        "P4_min_VS_over_VG": float(min(s["value"] / by_rho[s["rho"]] for s in spline)) if spline else None,
        "VS_over_VF_at_max_rho": float(spline[-1]["value"] / V_F) if spline else None,
        "spline_retries": sum("retry" in r for r in result["spline"]),
    }


def keyframe_sets(n: int, seed: int, example: bool = True):
    """The bundled example keyframes (when ``example``), then the OCP comparison's first sets."""
    import json
    from importlib import resources

    from dragaware.experiments.ocp_comparison import keyframe_sets as comparison_sets

    sets = []
    if example:
        kf = json.loads(resources.files("dragaware.data").joinpath("example_keyframes.json").read_text())
        sets.append((np.array(kf["points"], float), np.array(kf.get("yaw", [0.0] * len(kf["points"])), float)))
    return (sets + comparison_sets(n, seed))[:n]


def run(n: int = 10, seed: int = 3000, out="out/experiments/relaxation_limit", rhos=RHOS, max_iter: int = 3000,
        workers: int = 1, progress: bool = True, example: bool = True, resume: bool = False, resume_from=None):
    from tqdm.auto import tqdm

    from dragaware.experiments.runner import SetFiles, each_set
    from dragaware.io import read_json, write_json

    out = Path(out)
    settings = {"seed": seed, "example": example, "rhos": [float(r) for r in rhos], "max_iter": max_iter,
                "substeps": SUBSTEPS, "l1_ipopt_options": L1_IPOPT_OPTIONS, "full_polished": True}
    files = SetFiles(out / "sets", settings, "relaxation limit set")
    sets = keyframe_sets(n, seed, example)
    results = {}
    if resume_from is not None:
        earlier = read_json(resume_from, "relaxation limit")
        if earlier.get("settings") != settings:
            raise InputError(f"{resume_from} was run with other settings; nothing to resume from it")
        results = {r["set"]: r for r in earlier["sets"] if r["set"] < len(sets)}
    for i, r in files.start(len(sets), resume, valid=lambda i, r: isinstance(r, dict) and r.get("set") == i).items():
        results.setdefault(i, r)
    args = [(i, p, y, rhos, max_iter) for i, (p, y) in enumerate(sets) if i not in results]
    retries = [(i, p, y, results[i], rhos, max_iter) for i, (p, y) in enumerate(sets) if i in results and needs_retry(results[i])]

    def write_summary():
        done = [results[i] for i in sorted(results)]
        rows = [checks(r) for r in done]
        write_json(out / "limit.json", {"n": n, "finished_sets": len(done), "seed": seed, "example": example,
                                        "substeps": SUBSTEPS, "rhos": list(rhos), "l1_factors": list(L1_FACTORS),
                                        "l1_ipopt_options": L1_IPOPT_OPTIONS, "settings": settings,
                                        "checks": rows, "sets": done})
        return done, rows

    def keep(i, r, bar):
        results[i] = r
        files.save(i, r)
        write_summary()
        bar.update()

    # the kept sets' unconverged spline solves first (their retries, see _retry_splines), then the new sets
    for fn, jobs, desc, initial in ((retry_unconverged, retries, "spline retries", 0),
                                    (limit_one, args, "keyframe sets", len(results))):
        with tqdm(total=len(jobs) + initial, initial=initial, desc=desc, unit="set", disable=not progress or not jobs) as bar:
            with each_set(fn, jobs, [a[0] for a in jobs], workers=workers) as work:
                for i, r in work:
                    keep(i, r, bar)
    results, rows = write_summary()
    table = _table(rows)
    write_atomic(out / "table.md", table)
    _figure(results, out / "limit.png", example)
    return rows, table


def _table(rows) -> str:
    f = lambda v, fmt: "-" if v is None else format(v, fmt)  # noqa: E731
    return markdown_table([{
        "set": str(r["set"]), "V_F": f"{r['V_F']:.5g}", "full OCP iterations / s": f"{r['full_iterations']} / {r['full_time_s']:.1f}",
        "max V_G/V_F": f"{r['P1_max_VG_over_VF']:.7f}", "V_G nondecreasing": str(r["P2_VG_nondecreasing"]),
        "gap nonincreasing": str(r["P2_gap_nonincreasing"]), "(V_F - V_G)/V_F at rho 1e6": f"{r['P2_rel_gap_at_max_rho']:.2e}",
        "slope, last decade": f(r["P2_slope_last_decade"], ".2f"), "rho*": f"{r['rho_star']:.3g}",
        "l1 above rho*: rel. error": f(r["l1_rel_error_above_rho_star"], ".1e"), "min V_S/V_G": f(r["P4_min_VS_over_VG"], ".4f"),
        "V_S/V_F at 1e6": f(r["VS_over_VF_at_max_rho"], ".3g"), "converged": str(r["all_converged"])} for r in rows],
        TABLE_COLUMNS)


TABLE_COLUMNS = ["set", "V_F", "full OCP iterations / s", "max V_G/V_F", "V_G nondecreasing", "gap nonincreasing",
                 "(V_F - V_G)/V_F at rho 1e6", "slope, last decade", "rho*", "l1 above rho*: rel. error", "min V_S/V_G",
                 "V_S/V_F at 1e6", "converged"]


def _figure(results, path, example: bool = True) -> None:
    """Two panels stacked, drawn for the site's width (:mod:`dragaware.plotstyle`); a colour per
    keyframe set, a marker per form of the OCP. ``results``: the results file's ``sets``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dragaware import plotstyle
    from dragaware.io import save_figure

    plotstyle.apply()
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(plotstyle.WIDTH_IN, 9.5), sharex=True)
    any_failed = False
    for k, r in enumerate(results):
        col = plotstyle.series(k)
        V_F = r["full"]["value"]
        rho = [g["rho"] for g in r["grid"]]
        label = "example keyframes" if example and r["set"] == 0 else f"set {r['set']}"
        ax0.loglog(rho, [g["value"] / V_F for g in r["grid"]], "o-", color=col, ms=3, lw=1.2)
        spline = spline_optima(r)
        ax0.loglog([s["rho"] for s in spline], [s["value"] / V_F for s in spline], "s--", color=col, ms=3, lw=0.8)
        ax0.loglog([x["rho"] for x in r["l1"]], [x["value"] / V_F for x in r["l1"]], "^", color=col, ms=7, mfc="none")
        ax0.axvline(r["rho_star"], color=col, lw=0.6, ls=":")
        ax1.loglog(rho, [max(V_F - g["value"], 1e-12 * V_F) / V_F for g in r["grid"]], "o-", color=col, ms=3, lw=1.2, label=label)
        failed = [x for k in ("grid", "spline", "l1") for x in r[k] if not x["success"]]
        ax0.loglog([x["rho"] for x in failed], [x["value"] / V_F for x in failed], "x", color=plotstyle.INK, ms=9, mew=1.5)
        any_failed = any_failed or bool(failed)
    ink = plotstyle.INK
    ax0.axhline(1.0, color=ink, lw=1.5, label="full OCP, V_F")
    ax0.plot([], [], "o-", color=ink, ms=3, label="grid reference, quadratic gap: V_G")
    ax0.plot([], [], "s--", color=ink, ms=3, lw=0.8, label="spline reference (A c = b): V_S")
    ax0.plot([], [], "^", color=ink, ms=7, mfc="none", label="grid reference, l1 gap")
    ax0.plot([], [], ":", color=ink, lw=0.6, label="rho*: the full OCP's largest multiplier")
    if any_failed:
        ax0.plot([], [], "x", color=ink, ms=9, mew=1.5, label="not converged: IPOPT's last iterate\n(V_S: its retry where that converged)")
    ax0.set(ylabel="optimal value / V_F", title="relaxed optima against the full OCP's (colour: the keyframe set)")
    ax0.legend(loc="upper left")
    rr = np.array([1e4, 1e6])
    ax1.loglog(rr, 1e-2 * (rr / 1e4) ** -1.0, ":", color=ink, lw=1, label="slope -1")
    ax1.set(xlabel="rho (gap weight, per mm^2 s)", ylabel="(V_F - V_G(rho)) / V_F", title="the exact relaxation's gap to the full OCP")
    ax1.axhline(1e-3, color=plotstyle.REFERENCE_LINE, lw=0.8, ls="--", label="0.1% below V_F")
    ax1.legend(ncol=3, loc="lower left")
    fig.tight_layout()
    save_figure(fig, path, dpi=130)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10, help="keyframe sets, the example's first")
    ap.add_argument("--seed", type=int, default=3000, help="the OCP comparison's keyframe seed")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--out", default="out/experiments/relaxation_limit")
    ap.add_argument("--no-example", action="store_true", help="the OCP comparison's sets only, without the example")
    ap.add_argument("--resume", action="store_true", help="keep the sets a run with the same settings finished")
    ap.add_argument("--resume-from", metavar="LIMIT_JSON", help="keep the sets of another run's limit.json (same settings)")
    args = ap.parse_args()
    try:
        print(run(args.n, args.seed, args.out, max_iter=args.max_iter, workers=args.workers, example=not args.no_example,
                  resume=args.resume, resume_from=args.resume_from)[1])
    except InputError as exc:
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
