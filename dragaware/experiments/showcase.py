"""The paper's showcase (its figures 1 and 2a): one test set on which min-snap saturates the rotors.

Which set: of the run's test sets on which the min-snap flight (SE(3), motor noise) saturates the
rotors, the one with the median saturated fraction (the lower middle one for an even count; lowest
index on ties): a typical saturating set. The rule looks at the baseline only, never at our result,
so the showcase is not chosen for how well we do on it. (The first rule, the largest saturated
fraction, picked keyframes that neither plan can fly: both lose the vehicle. ``pick_extreme`` keeps
it for comparison.) Figure 2a also reports every saturating set; the tables and figure 2b all sets.
Three flights of it: min-snap with ``se3`` ("minsnap"), min-snap with ``se3-drag`` ("minsnap+drag")
and ours with ``se3``, on the set's own noise stream.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import dragaware as da
from ..sim.closed_loop import SAMPLE
from ..io import write_json
from .. import spline
from .paper_setup import (OURS, TEXT, Profile, RunSize, fly, learned_plans, minsnap_baseline, models_or_bundled, save_figure,
                          use_agg)

METHOD = {"minsnap": "minsnap", "minsnap+drag": "minsnap+drag", "ours": "paper"}  # the flights' plotstyle colours


@dataclass
class Flight:
    t: np.ndarray  # (K,) s
    position: np.ndarray  # (K, 3) m
    yaw: np.ndarray  # (K,) rad, Hopf yaw of the attitude
    reference: np.ndarray  # (K, 3) m
    yaw_reference: np.ndarray  # (K,) rad
    position_error_per_sample: np.ndarray  # (K,) m^2
    position_error: float  # m^2, the sum
    saturated_fraction: float
    crashed: bool


@dataclass
class Showcase:
    index: int  # test set index
    points: np.ndarray  # (4, 3) m
    t_keyframes: np.ndarray  # (4,) s
    candidates: int  # test sets it was picked from
    saturated_fraction_minsnap: float
    flights: dict  # name -> Flight
    saturating_sets: int  # of the candidates, those on which min-snap saturates


def _flight(batch) -> Flight:
    n = int(batch.n_flown[0])
    s = batch.samples[0, :n]
    return Flight(batch.t[:n], batch.states[0, :n, 0:3], s[:, SAMPLE["yaw"]], s[:, SAMPLE["x_ref"]:SAMPLE["z_ref"] + 1],
                  s[:, SAMPLE["yaw_ref"]], s[:, SAMPLE["position_error"]], float(batch.position_error[0]),
                  float(batch.saturated_fraction[0]), bool(batch.crashed[0]))


def pick_typical(saturated_fraction: np.ndarray) -> int:
    """Index of the set with the median saturated fraction among the saturating ones (module doc)."""
    sat = np.flatnonzero(saturated_fraction > 0)
    if len(sat) == 0:  # nothing saturates: the set closest to saturating
        return int(np.argmax(saturated_fraction))
    order = sat[np.argsort(saturated_fraction[sat], kind="stable")]
    return int(order[(len(order) - 1) // 2])


def pick_extreme(saturated_fraction: np.ndarray) -> int:
    """Index of the set with the largest saturated fraction (the first rule)."""
    return int(np.argmax(saturated_fraction))


@functools.lru_cache(maxsize=4)
def _showcase(size: RunSize, model, profile: Profile = TEXT) -> Showcase:
    b = minsnap_baseline(size.test_sets, profile)
    pts, yaw, base = b.points, b.yaw, b.flights
    i = pick_typical(base.saturated_fraction)
    minsnap = da.plan(pts[i], yaw[i], **profile.minsnap_kwargs())
    plans = {"minsnap": minsnap.coefficients}
    if profile is TEXT:  # the paper's planner as fig2a's and fig2b's sets fly it: no verification (ours, not the paper's)
        plans["ours"] = da.plan(pts[i], yaw[i], planner=OURS["planner"], model=model, weight=OURS["weight"],
                                verify=False).coefficients
    else:  # the set's plan from the batch figures 2a and 2b fly
        C = learned_plans(size.test_sets, profile.planner, model, profile.weight, profile)[0]
        plans["ours"] = spline.vector_to_coefficients(C[i], b.durations.shape[1])
    flights = {}
    for name, key, controller in (("minsnap", "minsnap", "se3"), ("minsnap+drag", "minsnap", "se3-drag"), ("ours", "ours", "se3")):
        flights[name] = _flight(fly(plans[key][None], minsnap.durations[None], controller, index=[i], record=True,
                                    profile=profile))
    return Showcase(i, pts[i], minsnap.t_keyframes, size.test_sets, float(base.saturated_fraction[i]), flights,
                    int((base.saturated_fraction > 0).sum()))


def showcase(size: RunSize, models: dict | None = None, profile: Profile = TEXT) -> Showcase:
    """The showcase set planned and flown (cached per size, model and profile: figures 1a, 1b and 2a share it)."""
    return _showcase(size, str(models_or_bundled(models, profile)[OURS["rho_bar"]]), profile)


def path_figure(sc: Showcase, baseline: str, title: str):
    """3D paths (reference dotted, flown solid) of ``baseline`` and ours above, and x, y, z, yaw
    against time below with the keyframes marked; drawn for the site's width (:mod:`dragaware.plotstyle`)."""
    import matplotlib.pyplot as plt

    from dragaware import plotstyle

    plotstyle.apply()
    fig = plt.figure(figsize=(plotstyle.WIDTH_IN, 10))
    top, bottom = fig.subfigures(2, 1, height_ratios=(0.75, 1.45))
    ax3 = top.add_subplot(1, 2, 1, projection="3d")
    key = top.add_subplot(1, 2, 2)
    key.axis("off")
    axes = bottom.subplots(4, 1, sharex=True)
    for name in (baseline, "ours"):
        f = sc.flights[name]
        c = plotstyle.colour(METHOD[name])
        ax3.plot(*f.reference.T, ":", color=c, lw=2, alpha=0.6, label=f"{name} reference")
        ax3.plot(*f.position.T, "-", color=c, lw=1.2,
                 label=f"{name} flown: error {f.position_error:.3g} m^2,\nrotors saturated {f.saturated_fraction:.0%}"
                 + (" (crashed)" if f.crashed else ""))
        for k in range(3):
            axes[k].plot(f.t, f.reference[:, k], ":", color=c, lw=2, alpha=0.6)
            axes[k].plot(f.t, f.position[:, k], "-", color=c, lw=1.1)
        axes[3].plot(f.t, f.yaw_reference, ":", color=c, lw=2, alpha=0.6)
        axes[3].plot(f.t, f.yaw, "-", color=c, lw=1.1)
    ax3.scatter(*sc.points.T, color=plotstyle.INK, marker="o", s=25, label="keyframes")
    every = np.concatenate([f.position for f in sc.flights.values()] + [f.reference for f in sc.flights.values()])
    ax3.set_box_aspect(np.maximum(np.ptp(every, axis=0), 0.2))  # metres look like metres on every axis
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.locator_params(nbins=4)  # fewer ticks: at print size the 3D axes' labels ran together
    key.legend(*ax3.get_legend_handles_labels(), loc="center left", frameon=False)
    for k, label in enumerate(("x (m)", "y (m)", "z (m)", "yaw (rad)")):
        keys = sc.points[:, k] if k < 3 else np.zeros(len(sc.points))
        axes[k].scatter(sc.t_keyframes, keys, color=plotstyle.INK, s=15, zorder=3, label="keyframes" if k == 0 else None)
        axes[k].set_ylabel(label)
    axes[3].set_xlabel("t (s); dotted: references, solid: flown")
    fig.suptitle(title)
    return fig


def write_path_figure(stem: str, baseline: str, title_of, out, size: RunSize, models: dict | None,
                      profile: Profile = TEXT) -> dict:
    """:func:`path_figure` of ``baseline`` against ours, titled ``title_of(showcase)``, into
    out/stem.png, .pdf and .json; returns the JSON's content."""
    use_agg()
    out = Path(out)
    sc = showcase(size, models, profile)
    files = save_figure(path_figure(sc, baseline, title_of(sc)), out, stem)
    res = dict(summary(sc), files=files)
    write_json(out / f"{stem}.json", res)
    return res


def summary(sc: Showcase) -> dict:
    return {"test_set": sc.index, "picked_from": sc.candidates, "saturating_sets": sc.saturating_sets,
            "rule": "median min-snap saturated fraction among the saturating test sets",
            "minsnap_saturated_fraction": sc.saturated_fraction_minsnap,
            "flights": {n: {"position_error_m2": f.position_error, "saturated_fraction": f.saturated_fraction,
                            "crashed": f.crashed} for n, f in sc.flights.items()}}
