"""``make demo``: plan the bundled keyframes with min-snap and with both drag-aware planners, PGD (the
paper's) and IPOPT (ours), on the bundled rho_bar = 0 model; fly the three plans with ``se3`` (and
min-snap once more with ``se3-drag``, the controller-side fix), print a comparison table and write
figures and a report to the output folder.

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
from .sim.closed_loop import SAMPLE_PERIOD_S

EXAMPLE = "example_keyframes.json"
DRAG_AWARE = ("pgd", "ipopt")


def example_keyframes_path() -> Path:
    return Path(str(resources.files("dragaware").joinpath("data", EXAMPLE)))


def run_demo(out_dir: str | Path = "out/demo", seed: int = 0) -> dict:
    """Run the demo; returns the summaries by controller. Figures need matplotlib (a dependency)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {str(out)!r}: {exc}") from None
    t_start = time.perf_counter()
    kf = io.read_keyframes(example_keyframes_path())
    plans = {"minsnap": api.plan(kf.points, kf.yaw, v_avg=kf.v_avg)}
    for name in DRAG_AWARE:
        plans[name] = api.plan(kf.points, kf.yaw, planner=name, v_avg=kf.v_avg)
    for name, p in plans.items():
        p.save(out / f"plan_{name}.json", crazyflie_csv=out / f"plan_{name}_crazyflie.csv")
    plan = plans["minsnap"]
    runs = {f"min-snap + {c}": api.simulate(plan, controller=c, motor_noise=None, seed=seed) for c in ("se3", "se3-drag")}
    for name in DRAG_AWARE:
        runs[f"{name} (drag-aware) + se3"] = api.simulate(plans[name], controller="se3", motor_noise=None, seed=seed)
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

    ref = plan.evaluate(np.arange(0, plan.duration + 1e-9, SAMPLE_PERIOD_S))
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref[:, :3].T, "k:", label="reference (min-snap)")
    for name in DRAG_AWARE:
        ax.plot(*plans[name].evaluate(np.arange(0, plans[name].duration + 1e-9, SAMPLE_PERIOD_S))[:, :3].T, ":", label=f"reference ({name})")
    for c, r in runs.items():
        ax.plot(*r.states[:, :3].T, label=f"flown, {c}")
    ax.scatter(*kf.points.T, c="r", marker="o", label="keyframes")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend()
    io.save_figure(fig, out / "path_3d.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c, r in runs.items():
        ax.plot(r.t, r.sample("position_error"), label=c)
    for tk in plan.t_keyframes:
        ax.axvline(tk, color="0.8", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|p - p_ref|^2 (m^2)")
    ax.set_title("position error over time")
    ax.legend()
    io.save_figure(fig, out / "position_error.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(len(runs), 1, figsize=(7, 2.5 * len(runs)), sharex=True)
    for ax, (c, r) in zip(axes, runs.items()):
        ax.plot(r.t, r.states[:, 13:17], lw=0.8)
        ax.axhline(r.vehicle.rotor_speed_max, color="r", ls="--", label=f"limit {r.vehicle.rotor_speed_max:g} rad/s")
        ax.set_ylabel("rotor speed (rad/s)")
        ax.set_title(c)
        ax.legend(loc="lower right")
    axes[-1].set_xlabel("t (s)")
    io.save_figure(fig, out / "rotor_speeds.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    report = [
        "# dragaware demo", "",
        f"Min-snap, PGD and IPOPT (bundled rho_bar = 0 model, w = {weight:g}) through the bundled keyframes "
        f"({plan.duration:.2f} s), flown by the paper's Crazyflie with motor noise {runs['min-snap + se3'].motor_noise:g} rad/s "
        f"(seed {seed}); min-snap is also flown by the drag-compensated controller.", "",
        "| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0]),
        *["| " + " | ".join(r) + " |" for r in rows[1:]], "",
        "Plan times: " + ", ".join(f"{n} {p.status['solve_time_s'] * 1e3:.0f} ms" for n, p in plans.items()
                                   if "solve_time_s" in p.status) + ".", "",
        "![path](path_3d.png)", "", "![error](position_error.png)", "", "![rotors](rotor_speeds.png)", "",
        f"Demo wall time (planning, flights, figures; this machine): {time.perf_counter() - t_start:.1f} s.", "",
    ]
    io.write_atomic(out / "report.md", "\n".join(report))
    print(f"figures and report in {out}/ ({time.perf_counter() - t_start:.1f} s)")
    return summaries
