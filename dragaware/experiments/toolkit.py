"""What every experiment shares: flying plans, ratio summaries, tables in Markdown and CSV, and a
batched plan of many keyframe sets with one planner configuration.

Every experiment flies the paper's Crazyflie (:data:`VEHICLE`) with the SE(3) controller or its
drag-compensated variant; :func:`fly` is the one way they do it.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from .. import spline
from ..io import write_atomic
from ..planners import plan_problem
from ..sim.closed_loop import ClosedLoop
from ..sim.rollout import FlightBatch, MotorNoise, RolloutOptions, rollout
from ..vehicle import CRAZYFLIE_PAPER

VEHICLE = CRAZYFLIE_PAPER


def fly(C: np.ndarray, d: np.ndarray, controller: str = "se3", noise_std: float = 0.0, seed: int = 0, index=None,
        record: bool = False, **loop) -> FlightBatch:
    """Fly plans C (B, n_c) or (B, m, 4, n+1) on durations d (B, m) with the paper's vehicle; with
    noise, set i draws noise stream ``index[i]`` (default i) of ``seed``; ``loop``: further
    :class:`~dragaware.sim.closed_loop.ClosedLoop` fields (``start_yaw``, ``yaw_error``)."""
    C = np.asarray(C, float)
    if C.ndim == 2:
        C = spline.vector_to_coefficients(C, d.shape[1])
    index = np.arange(len(d)) if index is None else np.asarray(index)
    return rollout(C, d, ClosedLoop(VEHICLE, controller, **loop), MotorNoise(float(noise_std), seed, index),
                   options=RolloutOptions(record=record))


def solve_configuration(planner: str, model, problem, weight: float):
    """Plans of one learned-planner configuration on every set of ``problem`` through the
    registry's pipeline, its safety rules and default options, no verification: (C, statuses,
    info); PGD's time is the batch's, shared evenly."""
    return plan_problem(planner, problem, model, weight)


def ratio_summary(name: str, err, crashed, base_err, base_crashed=None, **extra) -> dict:
    """One row: quartiles of the position-error ratio to min-snap's, the fraction improved, crashes
    (and new ones, where the baseline's crashes are given), then ``extra`` columns as they are."""
    ratio = np.asarray(err) / np.asarray(base_err)
    q25, q50, q75 = np.quantile(ratio, [0.25, 0.5, 0.75])
    row = {"method": name, "median_ratio": float(q50), "q25_ratio": float(q25), "q75_ratio": float(q75),
           "fraction_improved": float(np.mean(ratio < 1)), "crashes": int(np.sum(crashed))}
    if base_crashed is not None:
        row["new_crashes"] = int((np.asarray(crashed) & ~np.asarray(base_crashed)).sum())
    row.update(extra)
    return row


def tail_ratios(ratio) -> dict:
    """Median, 90th percentile and worst of the ratios of a plan's position error to min-snap's on
    the same sets, and the fraction of sets made worse (ratio > 1)."""
    ratio = np.asarray(ratio, float)
    return {"median_ratio": float(np.median(ratio)), "p90_ratio": float(np.percentile(ratio, 90)),
            "worst_ratio": float(ratio.max()), "worse_fraction": float(np.mean(ratio > 1.0))}


def _cell(value) -> str:
    if value is None:
        return ""
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def markdown_table(rows: list[dict], columns=None) -> str:
    """A Markdown table of rows (dicts), floats to 4 significant digits."""
    columns = list(columns or rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def csv_table(rows: list[dict], columns=None) -> str:
    """The same rows as CSV (full precision)."""
    columns = list(columns or rows[0])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_tables(rows: list[dict], md_path, csv_path, columns=None) -> str:
    """Write both tables (each atomically); returns the Markdown."""
    md = markdown_table(rows, columns)
    write_atomic(md_path, md)
    write_atomic(csv_path, csv_table(rows, columns))
    return md
