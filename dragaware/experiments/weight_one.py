"""Why w = 1 moves the paper's plans and not ours: the network fed as trained and as the paper's code feeds it.

The paper's code trains its network on RotorPy's polynomial arrays as the data collection saves
them, segment > axis (x, y, z) > power from the highest down, then yaw segment > power from the
highest down; at planning time it feeds the network its decision vector, axis (x, y, z, yaw) >
segment > power from the constant up. Those are different orders: at planning time the network
reads each coefficient as another one. Here a network trained in our order (the same as the
code's planning order) is fed both ways, ``as trained`` and ``paper code's order`` (each vector
re-read as the code's training order would read it, :func:`code_order_matrix`), on the first n
test sets of a profile, with PGD (30 iterations) and the code's accelerated PGD (100, the
lowest-residual iterate), at w = 0 (from a bounded min-snap start the snap term alone moves the
plan: the planners keep A c = b, not the bounds), at w = 1 and at our weight; no safety rules
(min-snap only where a plan is not finite). The scale: the median snap c0'Hc0 and penalty g(c0)
at the start.

Per configuration: how far the plan moved from min-snap (the largest distance between the two
references over the flight, m; median and 90th percentile), the predicted penalty g(c) / g(c0)
(median), and the flown position error / min-snap's (paired noise; median, sets improved).
Writes weight_one.json and weight_one.md.

    .venv/bin/python experiments/weight_one.py [--n 100] [--profile text|code] [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .. import spline
from ..api import load_model
from ..io import write_atomic, write_json
from ..planners import PGDOptions, solve_pgd
from ..planners.accelerated_pgd import solve_accelerated_pgd
from ..sim.closed_loop import SAMPLE
from .paper_setup import LEARNED_DEFAULT_WEIGHT, PROFILES, TEXT, Profile, fly, minsnap_baseline, models_or_bundled
from .toolkit import markdown_table

WEIGHTS = (0.0, 1.0, LEARNED_DEFAULT_WEIGHT)  # w = 0: what the snap term alone does from the start


def code_order_matrix(m: int, degree: int = 7) -> np.ndarray:
    """M (n_c, n_c) with u = M c: the vector in our order that a network trained on the code's
    training order reads when handed c in the planning order (module doc)."""
    nc = degree + 1
    n = 4 * m * nc
    M = np.zeros((n, n))
    for j in range(n):  # position j of c, read as the code's training order would read it
        if j < 3 * m * nc:
            seg, rest = divmod(j, 3 * nc)
            var, k = divmod(rest, nc)
        else:
            seg, k = divmod(j - 3 * m * nc, nc)
            var = 3
        C = np.zeros((m, 4, nc))
        C[seg, var, degree - k] = 1.0  # the code's training arrays run from the highest power down
        M[:, j] = spline.coefficients_to_vector(C)
    return M


class Reordered:
    """A penalty fed M c instead of c: g(M c), gradient M' grad g(M c)."""

    def __init__(self, penalty, M: np.ndarray):
        self.penalty, self.M = penalty, M

    def value(self, C, durations=None):
        return self.value_and_grad(C, durations)[0]

    def value_and_grad(self, C, durations=None):
        """inf (gradient nan) for non-finite rows, which the network refuses; where its cost
        overflows the network itself gives inf."""
        U = np.asarray(C, float) @ self.M.T
        v, g = np.full(len(U), np.inf), np.full(U.shape, np.nan)
        ok = np.isfinite(U).all(axis=1)
        if ok.any():
            v[ok], g[ok] = self.penalty.value_and_grad(U[ok], None if durations is None else np.asarray(durations)[ok])
        return v, g @ self.M


def _finite_value(penalty, C, d):
    with np.errstate(over="ignore", invalid="ignore"):
        return np.asarray(penalty.value(C, d), float)


def run(n: int = 100, profile: Profile = TEXT, out="out/experiments/weight_one", models: dict | None = None) -> list[dict]:
    out = Path(out)
    b = minsnap_baseline(n, profile)
    problem, d, base = b.problem, b.durations, b.flights
    model = load_model(str(models_or_bundled(models, profile)[0.0]))
    M = code_order_matrix(d.shape[1], problem.degree)
    ref0 = fly(problem.c0, d, record=True, profile=profile).samples[:, :, SAMPLE["x_ref"]:SAMPLE["z_ref"] + 1]
    rows = []
    for order, penalty in (("as trained", model), ("paper code's order", Reordered(model, M))):
        g0 = _finite_value(penalty, problem.c0, d)
        for planner in ("pgd", "accelerated-pgd"):
            for w in WEIGHTS if order == "as trained" else WEIGHTS[1:]:
                with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                    if planner == "pgd":
                        C, _ = solve_pgd(problem, penalty, w, PGDOptions())
                    else:
                        C, _ = solve_accelerated_pgd(problem, penalty, w)
                bad = ~np.isfinite(C).all(axis=1)
                C[bad] = problem.c0[bad]
                flown = fly(C, d, record=True, profile=profile)
                ref = flown.samples[:, :, SAMPLE["x_ref"]:SAMPLE["z_ref"] + 1]
                moved = np.nanmax(np.linalg.norm(ref - ref0, axis=2), axis=1)  # samples past a flight's end are NaN
                g = _finite_value(penalty, C, d)
                ratio = flown.position_error / base.position_error
                rows.append({"order": order, "planner": planner, "w": w, "sets": n,
                             "moved_median_m": float(np.median(moved)), "moved_p90_m": float(np.quantile(moved, 0.9)),
                             "g_over_g0_median": float(np.median(g / g0)), "position_error_ratio_median": float(np.median(ratio)),
                             "fraction_improved": float(np.mean(ratio < 1)), "non_finite_plans": int(bad.sum())})
    scale = {"snap_c0_median": float(np.median(problem.snap(problem.c0))),
             "g_c0_median": float(np.median(_finite_value(model, problem.c0, d)))}
    named = f"{profile.recipe}:0 (bundled)" if models is None else str(models[0.0])
    res = {"profile": profile.name, "sets": n, "model": named, "scale": scale, "rows": rows}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "weight_one.json", res)
    write_atomic(out / "weight_one.md", f"# w = 1 and the coefficient order ({profile.name} profile, {n} test sets)\n\n"
                 f"At the start: median c0'Hc0 {scale['snap_c0_median']:.4g}, median g(c0) {scale['g_c0_median']:.4g}.\n\n"
                 + markdown_table(rows))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--profile", choices=list(PROFILES), default="text")
    ap.add_argument("--out", default="out/experiments/weight_one")
    args = ap.parse_args(argv)
    print(markdown_table(run(args.n, PROFILES[args.profile], args.out)))


if __name__ == "__main__":
    main()
