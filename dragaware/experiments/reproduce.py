"""``dragaware reproduce``: the paper's figures 1a, 1b, 2a, 2b and our comparison tables in one run.

Full run: the bundled models and the paper's evaluation size (100 test sets, as the paper's own
evaluation script), the exact planner on all of them and the OCP comparison on its 10 sets (the
long part: about 65 s per set for the relaxed sweep and the full OCP, sets solved in ``workers``
processes side by side). ``--quick``: 20 test sets, the exact planner on 5, the OCP comparison on 1
set; it says so in its output. ``--retrain``: first rebuild the training set and the four
networks from scratch (full: 200,000 flights and 1000 epochs, as ``make models``; quick: 4,000
flights and 100 epochs) into DIR/models and use them instead of the bundled ones.
``--profile code``: the paper as its code has it where the code differs from the text (see
:class:`.paper_setup.Profile`: its test sets, bounded min-snap, the paper-code models, accelerated
PGD at w = 1); its tables leave the OCPs out (they are ours, the same in both profiles), and it
leaves out the head-to-head of changed controllers and planners
(:mod:`.controller_vs_planner`, ours too: full 200 sets per distribution, quick 10, tiny 1) and the
plans flown on vehicles that differ from the model (:mod:`.model_mismatch`: full 500 sets per
distribution, quick 10, tiny 1).
Writes every figure as PNG and PDF, every table as markdown and CSV, and summary.json.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..cluster import scheduler_client
from ..errors import InputError
from ..io import read_json, write_json
from . import controller_vs_planner, fig1a, fig1b, fig2a, fig2b, model_mismatch, tables
from .paper_setup import FULL, PROFILES, QUICK, RHO_BARS, TEXT, Profile, RunSize

EXPERIMENTS = {"fig1a": fig1a.run, "fig1b": fig1b.run, "fig2a": fig2a.run, "fig2b": fig2b.run, "tables": tables.run,
               "controller_vs_planner": controller_vs_planner.reproduce_run, "model_mismatch": model_mismatch.reproduce_run}
OURS_ONLY = ("controller_vs_planner", "model_mismatch")  # beyond the paper: left out of the code profile, like the OCPs
RETRAIN = {"full": (200_000, 1000), "quick": (4_000, 100), "tiny": (200, 2)}  # (flights, epochs)


def _retrain(out: Path, size: RunSize, workers: int, profile: Profile = TEXT) -> dict:
    from ..learned.bundle import build_models, model_dirname

    n, epochs = RETRAIN[size.name]
    print(f"retraining ({profile.recipe} recipe): collecting {n} flights and training {len(RHO_BARS)} networks for "
          f"{epochs} epochs into {out / 'models'}")
    build_models(n, epochs, workers, out / "models", profile.recipe)
    return {r: out / "models" / model_dirname(r) for r in RHO_BARS}


def _headline(name: str, res: dict) -> str:
    if name in ("fig1a", "fig1b"):
        f = res["flights"]
        return (f"test set {res['test_set']} (median min-snap saturation of the {res['saturating_sets']} saturating sets "
                f"of {res['picked_from']}): position error "
                + ", ".join(f"{k} {v['position_error_m2']:.3g} m^2" for k, v in f.items()))
    if name == "fig2a":
        r = res["reduction_vs"]
        s = res["saturating_sets"]
        return (f"position error reduction by ours on the showcase: {r['minsnap']:.1%} vs min-snap, {r['minsnap+drag']:.1%} "
                f"vs minsnap+drag (paper: about 83%); on the {s['sets']} sets where min-snap saturates: median "
                f"{s['median']:.1%}, best {s['best']:.1%}")
    if name == "fig2b":
        return ("median ours/min-snap cost: " + ", ".join(f"rho_bar {k}: {v['median_ratio']:.3f}" for k, v in res["per_rho_bar"].items())
                + "; the paper code's metric (position error, own noise, IQR rule): "
                + ", ".join(f"{v['paper_code_metric']['median_ratio']:.3f}" for v in res["per_rho_bar"].values()))
    if name == "controller_vs_planner":
        return controller_vs_planner.headline(res["rows"])
    if name == "model_mismatch":
        return model_mismatch.headline(res["rows"])
    rows = res["rows"]
    return "median ratio to min-snap: " + ", ".join(f"{r['method']} {r['median_ratio_to_minsnap']:.3f}" for r in rows)


def reproduce(out="out/reproduce", quick: bool = False, retrain: bool = False, progress: bool = True,
              size: RunSize | None = None, workers: int = 2, only=None, scheduler: str | None = None,
              resume: bool = False, profile: Profile | str = TEXT) -> dict:
    """Run every experiment (or those named in ``only``) into ``out``; returns the summary, also written
    to summary.json (with ``only``, merged into the summary.json already there). ``resume``: keep the
    OCP comparison sets an interrupted run into ``out`` finished (everything else is recomputed).
    ``profile``: ``text`` or ``code`` (module doc)."""
    size = size or (QUICK if quick else FULL)
    if isinstance(profile, str):
        if profile not in PROFILES:
            raise InputError(f"unknown profile {profile!r}; choose from {', '.join(PROFILES)}")
        profile = PROFILES[profile]
    only = [n for n in EXPERIMENTS if profile is TEXT or n not in OURS_ONLY] if not only else list(only)
    unknown = [n for n in only if n not in EXPERIMENTS]
    if unknown:
        raise InputError(f"unknown experiment(s) {', '.join(unknown)}; choose from {', '.join(EXPERIMENTS)}")
    ocp_sets = size.ocp_sets if profile is TEXT else 0
    if scheduler and "tables" in only and ocp_sets:
        with scheduler_client(scheduler):  # reachable? asked before anything is written; the tables connect again
            pass
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {str(out)!r}: {exc}") from None
    ocps = f"OCP comparison on {ocp_sets} sets" if ocp_sets else "no OCPs"
    if size is FULL:
        print(f"dragaware reproduce: full run, {profile.name} profile, {size.test_sets} test sets (the paper's evaluation "
              f"size), exact planner on {size.exact_sets}, {ocps}")
    else:
        print(f"dragaware reproduce: {size.name} run, smaller than the paper's ({profile.name} profile): {size.test_sets} "
              f"test sets, exact planner on {size.exact_sets}, {ocps}; its numbers are indicative only")
    summary = {"size": size.name, "profile": profile.name, "test_sets": size.test_sets, "exact_sets": size.exact_sets,
               "ocp_sets": ocp_sets, "models": "retrained" if retrain else "bundled", "experiments": {}}
    if len(only) < len(EXPERIMENTS) and (out / "summary.json").exists():
        earlier = read_json(out / "summary.json", "summary")
        if not isinstance(earlier.get("experiments", {}), dict):
            raise InputError(f"{out}/summary.json is malformed ('experiments' is not an object); use another folder")
        keys = ("size", "models", "profile")
        # a summary from before profiles existed is the text profile's
        if tuple(earlier.get(k, "text" if k == "profile" else None) for k in keys) != tuple(summary[k] for k in keys):
            raise InputError(f"{out}/summary.json is from a {earlier.get('size')} run with {earlier.get('models')} models "
                             f"({earlier.get('profile', 'text')} profile); this one is {summary['size']} with "
                             f"{summary['models']} models ({profile.name} profile): use another folder")
        summary["experiments"] = earlier.get("experiments", {})
    t_start = time.perf_counter()
    models = _retrain(out, size, workers, profile) if retrain else None
    for name in only:
        run = EXPERIMENTS[name]
        t0 = time.perf_counter()
        kwargs = {"progress": progress, "profile": profile} if name in ("fig2b", "tables") else {"profile": profile}
        if name in OURS_ONLY:
            kwargs = {"progress": progress, "workers": workers}
        if name == "tables":
            kwargs.update(scheduler=scheduler, resume=resume, workers=workers)  # the OCP comparison's sets
        res = run(out=out, size=size, models=models, **kwargs)
        summary["experiments"][name] = {"seconds": round(time.perf_counter() - t0, 1), "headline": _headline(name, res),
                                        "files": res.get("files", [f"{name}.md", f"{name}.csv"])}
        print(f"[{name}] {summary['experiments'][name]['seconds']:.0f} s: {summary['experiments'][name]['headline']}")
    summary["seconds"] = round(sum(e["seconds"] for e in summary["experiments"].values()), 1)  # of the experiments
    write_json(out / "summary.json", summary)
    print(f"done in {time.perf_counter() - t_start:.0f} s; figures, tables and summary.json in {out}/")
    return summary
