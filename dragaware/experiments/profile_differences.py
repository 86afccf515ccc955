"""The paper's text against its code, one difference at a time: what each changes, measured.

On n test sets of each profile's distribution (seed :data:`.paper_setup.SEED`), flown with SE(3)
and the preset's motor noise on paired streams:

* **the sampler**: per distribution, the keyframes' consecutive and closest spacing, how often
  min-snap saturates a rotor, min-snap's position error;
* **min-snap's speed bounds** (RotorPy's ``MinSnap``: v_max 3 m/s per axis, yaw rate 2 pi rad/s at
  segment midpoints): per distribution, the sets on which a bound is active, how far the bounded
  reference lies from min-snap's (largest distance over the flight, m), and the bounded plan's
  position error over min-snap's;
* **the labels** (start heading yaw 0, the yaw error unwrapped): on the code's distribution the
  label cost(0) of both closed loops for the same flights, how many differ and by how much (the
  code's yaw keyframes are 0, so the first keyframe's heading is yaw 0 too).

Writes profile_differences.json and profile_differences.md.

    .venv/bin/python experiments/profile_differences.py [--n 1000] [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..io import write_atomic, write_json
from ..planners.bounded_minsnap import V_MAX, YAW_RATE_MAX, bounded_minsnap_coefficients
from ..planners.minsnap import minsnap_coefficients
from ..sim.closed_loop import PAPER_CLOSED_LOOP, PAPER_CODE_CLOSED_LOOP, SAMPLE
from ..sim.rollout import MotorNoise, RolloutOptions, rollout
from .paper_setup import PROFILES, SEED, VEHICLE, evaluation_sets
from .toolkit import markdown_table


def _fly(C, d, loop, record=False):
    return rollout(C, d, loop, MotorNoise(VEHICLE.motor_noise_std, SEED, np.arange(len(d))), options=RolloutOptions(record=record))


def run(n: int = 1000, out="out/experiments/profile_differences") -> dict:
    out = Path(out)
    sampler_rows, bound_rows = [], []
    for name, profile in PROFILES.items():
        pts, yaw, d = evaluation_sets(n, sampler=profile.sampler)
        gaps = np.linalg.norm(np.diff(pts, axis=1), axis=2)
        pair = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=3)[:, ~np.eye(pts.shape[1], dtype=bool)]
        C = minsnap_coefficients(pts, yaw, d)
        ms = _fly(C, d, PAPER_CLOSED_LOOP, record=True)
        sampler_rows.append({"distribution": name, "sets": n, "consecutive_spacing_median_m": float(np.median(gaps)),
                             "closest_pair_median_m": float(np.median(pair.min(axis=1))),
                             "box_m": float(np.abs(pts).max()), "minsnap_saturates": float(np.mean(ms.saturated_fraction > 0)),
                             "minsnap_position_error_median_m2": float(np.median(ms.position_error))})
        Cb, active = bounded_minsnap_coefficients(pts, yaw, d, V_MAX, YAW_RATE_MAX)
        on = active.any(axis=(1, 2))
        bd = _fly(Cb, d, PAPER_CLOSED_LOOP, record=True)
        ref = SAMPLE["x_ref"], SAMPLE["z_ref"] + 1
        moved = np.linalg.norm(bd.samples[:, :, ref[0]:ref[1]] - ms.samples[:, :, ref[0]:ref[1]], axis=2)
        moved = np.nanmax(moved, axis=1)  # samples past a flight's end are NaN
        ratio = bd.position_error / ms.position_error
        bound_rows.append({"distribution": name, "sets": n, "bound_active": int(on.sum()),
                           "moved_median_m_where_active": float(np.median(moved[on])) if on.any() else None,
                           "moved_max_m": float(moved.max()),
                           "error_ratio_median_where_active": float(np.median(ratio[on])) if on.any() else None,
                           "error_ratio_all_median": float(np.median(ratio)),
                           "saturates_minsnap_where_active": float(np.mean(ms.saturated_fraction[on] > 0)) if on.any() else None,
                           "saturates_bounded_where_active": float(np.mean(bd.saturated_fraction[on] > 0)) if on.any() else None})
    pts, yaw, d = evaluation_sets(n, sampler=PROFILES["code"].sampler)
    Cb = bounded_minsnap_coefficients(pts, yaw, d, V_MAX, YAW_RATE_MAX)[0]
    ours, code = (_fly(Cb, d, loop).labels[:, 0] for loop in (PAPER_CLOSED_LOOP, PAPER_CODE_CLOSED_LOOP))
    rel = np.abs(code - ours) / ours
    label_row = {"sets": n, "labels_differing": int(np.sum(code != ours)), "largest_relative_difference": float(rel.max()),
                 "median_relative_difference": float(np.median(rel))}
    res = {"sets": n, "seed": SEED, "sampler": sampler_rows, "minsnap_bounds": bound_rows, "labels": label_row}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "profile_differences.json", res)
    write_atomic(out / "profile_differences.md", "\n".join([
        f"# The paper's text against its code ({n} test sets per distribution, seed {SEED})", "",
        "## The keyframe distributions (min-snap flown, SE(3), motor noise)", "", markdown_table(sampler_rows),
        "## RotorPy's speed bounds on min-snap", "", markdown_table(bound_rows),
        "## The labels: start heading yaw 0 and the yaw error unwrapped (the code's distribution, cost(0))", "",
        markdown_table([label_row])]))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--out", default="out/experiments/profile_differences")
    args = ap.parse_args(argv)
    res = run(args.n, args.out)
    print((Path(args.out) / "profile_differences.md").read_text())
    return res


if __name__ == "__main__":
    main()
