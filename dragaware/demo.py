"""``make demo``: plan the bundled keyframes (or your own) with min-snap and with both drag-aware planners, PGD (the
paper's) and IPOPT (ours), on the bundled rho_bar = 0 model, and with PGD verified on the model alone;
fly the plans with ``se3`` (and min-snap once more with ``se3-drag``, the controller-side fix), print
a comparison table and what verification decided, and write figures and a report to the output
folder.

The bundled keyframes (``data/example_keyframes.json``) climb and dive 2 m between keyframes 1.5
to 3 m apart at 2 m/s: the paper's Crazyflie saturates its rotors on the min-snap reference.
"""

from __future__ import annotations

import time
from importlib import resources
from pathlib import Path

import numpy as np

from . import api, io
from .errors import InputError
from .plotstyle import INK, LIMIT, REFERENCE_LINE, WIDTH_IN, colour
from .plotstyle import apply as apply_style
from .sim.closed_loop import SAMPLE_PERIOD_S

EXAMPLE = "example_keyframes.json"
DRAG_AWARE = ("pgd", "ipopt")


def example_keyframes_path() -> Path:
    return Path(str(resources.files("dragaware").joinpath("data", EXAMPLE)))


def run_demo(out_dir: str | Path = "out/demo", seed: int = 0, keyframes: str | Path | None = None) -> dict:
    """Run the demo on the bundled keyframes or on a KEYFRAMES.json of four keyframes (the learned
    penalty's three segments); returns the summaries by controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    apply_style()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {str(out)!r}: {exc}") from None
    t_start = time.perf_counter()
    kf = io.read_keyframes(example_keyframes_path() if keyframes is None else keyframes)
    if len(kf.points) != 4:
        raise InputError(f"the demo's learned planners need 4 keyframes (the bundled penalty's 3 segments), got {len(kf.points)}; "
                         "dragaware plan --planner minsnap or exact takes any number")
    which = "the bundled keyframes" if keyframes is None else f"the keyframes of {Path(keyframes).name}"
    plans = {"minsnap": api.plan(kf.points, kf.yaw, v_avg=kf.v_avg)}
    for name in DRAG_AWARE:
        plans[name] = api.plan(kf.points, kf.yaw, planner=name, v_avg=kf.v_avg)
    # verified on the model alone: what the default's uncertainty set gives up where it hands out min-snap
    plans["pgd-model-only"] = api.plan(kf.points, kf.yaw, planner="pgd", v_avg=kf.v_avg, uncertainty="nominal")
    for name, p in plans.items():
        p.save(out / f"plan_{name}.json", crazyflie_csv=out / f"plan_{name}_crazyflie.csv")
    plan = plans["minsnap"]
    runs = {f"min-snap + {c}": api.simulate(plan, controller=c, motor_noise=None, seed=seed) for c in ("se3", "se3-drag")}
    for name in DRAG_AWARE:
        runs[f"{name} (drag-aware) + se3"] = api.simulate(plans[name], controller="se3", motor_noise=None, seed=seed)
    runs["pgd verified on the model only + se3"] = api.simulate(plans["pgd-model-only"], controller="se3", motor_noise=None,
                                                                seed=seed)
    summaries = {c: r.summary() for c, r in runs.items()}
    for name, p in plans.items():
        summaries.setdefault("plans", {})[name] = {k: p.status.get(k) for k in ("objective", "minsnap_objective", "fallback",
                                                                                "solve_time_s", "iterations") if k in p.status}
    io.write_json(out / "summary.json", summaries)

    base = runs["min-snap + se3"].position_error
    rows = [("plan + controller", "position error (m^2)", "vs min-snap", "saturated", "crashed")]
    rows += [(c, f"{r.position_error:.3f}", f"{r.position_error / base:.2f}", f"{r.saturated_fraction:.1%}", str(r.crashed))
             for c, r in runs.items()]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    table = "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows)
    weight = plans["pgd"].objective["weight"]
    print(f"min-snap, PGD and IPOPT (bundled rho_bar = 0 model, w = {weight:g}) through {len(kf.points)} keyframes, "
          f"{plan.duration:.2f} s, vehicle crazyflie-paper, motor noise {runs['min-snap + se3'].motor_noise:g} rad/s, seed {seed}")
    print(table)
    verdicts = [f"{name}: {plans[name].status['message'] or 'its own plan kept'}" for name in DRAG_AWARE]
    print("verification (the default: the model and the corners of the uncertainty set crazyflie): " + "; ".join(verdicts))
    drag = runs["min-snap + se3-drag"]
    why_drag = ""
    if drag.position_error > base:
        why_drag = (f"The drag-compensated controller tracks min-snap worse than SE(3) alone here ({drag.position_error / base:.2f} "
                    f"of its error): compensating the drag asks the rotors for thrust they do not have where the reference "
                    f"already saturates them (rotors saturated {drag.saturated_fraction:.0%} of the flight), the paper's "
                    "figure 1b. Changing the plan is what keeps the reference inside the rotors' range.")
        print(why_drag)

    # path_3d.png: each plan's reference dotted and its flights solid in the plan's colour; min-snap's
    # two controllers in two shades; keyframes numbered in black; equal axes; the legend below
    colours = {"min-snap + se3": colour("minsnap"), "min-snap + se3-drag": colour("minsnap+drag"),
               "pgd verified on the model only + se3": colour("pgd-model-only")}
    colours.update({f"{name} (drag-aware) + se3": colour(name) for name in DRAG_AWARE})
    fig = plt.figure(figsize=(WIDTH_IN, 6.5))
    ax = fig.add_subplot(projection="3d")
    for name, p in plans.items():
        r = p.evaluate(np.arange(0, p.duration + 1e-9, SAMPLE_PERIOD_S))[:, :3]
        key = ("min-snap + se3" if name == "minsnap" else "pgd verified on the model only + se3" if name == "pgd-model-only"
               else f"{name} (drag-aware) + se3")
        ax.plot(*r.T, ":", color=colours[key], lw=1.6, label=f"reference: {'min-snap' if name == 'minsnap' else name}")
    for c, r in runs.items():
        ax.plot(*r.states[:, :3].T, color=colours[c], lw=1.2, label=f"flown: {c}")
    ax.scatter(*kf.points.T, color=INK, marker="o", s=30, depthshade=False, label="keyframes (in order)")
    for j, pt in enumerate(kf.points):
        ax.text(*pt, f"  {j}", color=INK, fontsize=10)
    every = np.concatenate([kf.points] + [r.states[:, :3] for r in runs.values()])
    ax.set_box_aspect(np.ptp(every, axis=0) + 1e-3)  # equal scale on the three axes
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.locator_params(nbins=5)
    ax.set_title(f"{which[0].upper() + which[1:]}: references and flights (motor noise {runs['min-snap + se3'].motor_noise:g} rad/s)")
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=9, frameon=False)
    fig.subplots_adjust(bottom=0.1, top=0.97)
    io.save_figure(fig, out / "path_3d.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(WIDTH_IN, 3.5))
    for c, r in runs.items():
        ax.plot(r.t, r.sample("position_error"), color=colours[c], label=c)
    for j, tk in enumerate(plan.t_keyframes):
        ax.axvline(tk, color=REFERENCE_LINE, lw=0.8, ls="--", label="keyframe times" if j == 0 else None)
        ax.annotate(f"{j}", (tk, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10), textcoords="offset points",
                    color=REFERENCE_LINE, fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|p - p_ref|^2 (m^2)")
    ax.set_title("position error over time")
    ax.legend()
    io.save_figure(fig, out / "position_error.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(len(runs), 1, figsize=(WIDTH_IN, 2.2 * len(runs)), sharex=True)
    v = next(iter(runs.values())).vehicle
    for ax, (c, r) in zip(axes, runs.items()):
        for j in range(4):
            ax.plot(r.t, r.states[:, 13 + j], lw=0.8, label=f"rotor {j + 1}")
        for bound, name in ((v.rotor_speed_max, "upper"), (v.rotor_speed_min, "lower")):
            ax.axhline(bound, color=LIMIT, ls="--", lw=0.9)
            ax.annotate(f"{name} limit {bound:g} rad/s", (1.0, bound), xycoords=("axes fraction", "data"), xytext=(4, 0),
                        textcoords="offset points", va="center", fontsize=9, color=LIMIT)
        ax.set_ylabel("rad/s")
        ax.set_title(c, fontsize=10)
    axes[0].legend(loc="lower left", bbox_to_anchor=(0, 1.25), ncol=4, fontsize=9, frameon=False)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Rotor speeds of every flight, with the rotors' range", y=1.02)
    io.save_figure(fig, out / "rotor_speeds.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    report = [
        "# dragaware demo", "",
        f"Min-snap, PGD and IPOPT (bundled rho_bar = 0 model, w = {weight:g}) through {which} "
        f"({plan.duration:.2f} s), flown by the paper's Crazyflie with motor noise {runs['min-snap + se3'].motor_noise:g} rad/s "
        f"(seed {seed}); min-snap is also flown by the drag-compensated controller.", "",
        "Keyframes (m): " + "; ".join(f"{j}: ({x:g}, {y:g}, {z:g})" for j, (x, y, z) in enumerate(kf.points))
        + f", yaw {', '.join(f'{a:g}' for a in kf.yaw)} rad, average speed {kf.v_avg:g} m/s.", "",
        "Position error: the sum over the 100 Hz samples of |p - p_ref|^2 (m^2); saturated: the share of "
        "samples with a rotor command clipped to the rotors' range.", "",
        "| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0]),
        *["| " + " | ".join(r) + " |" for r in rows[1:]], "",
        *([why_drag, ""] if why_drag else []),
        "Verification (the default: on the model and on the corners of the uncertainty set `crazyflie`, a plan "
        "must fly no worse than min-snap on each): " + "; ".join(verdicts) + ". The last row is PGD verified on "
        "the model alone (`uncertainty=\"nominal\"`).", "",
        "Plan times: " + ", ".join(f"{n} {p.status['solve_time_s'] * 1e3:.0f} ms" for n, p in plans.items()
                                   if "solve_time_s" in p.status) + ".", "",
        "![path](path_3d.png)", "", "![error](position_error.png)", "", "![rotors](rotor_speeds.png)", "",
        f"Demo wall time (planning, flights, figures; this machine): {time.perf_counter() - t_start:.1f} s.", "",
    ]
    io.write_atomic(out / "report.md", "\n".join(report))
    print(f"figures and report in {out}/ ({time.perf_counter() - t_start:.1f} s)")
    return summaries
