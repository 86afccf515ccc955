"""``make demo``: plan the bundled keyframes with min-snap and with the drag-aware planner (bundled
model), fly min-snap with ``se3`` and ``se3-drag`` and the drag-aware plan with ``se3``, print a
comparison table and write figures and a report to the output folder.

The bundled keyframes (``data/example_keyframes.json``) climb and dive 2 m between keyframes 1.5
to 3 m apart at 2 m/s: the paper's Crazyflie saturates its rotors on the min-snap reference.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from . import api, io
from .errors import InputError

EXAMPLE = "example_keyframes.json"
DEMO_PLANNER = "pgd"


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
    kf = io.read_keyframes(example_keyframes_path())
    plan = api.plan(kf.points, kf.yaw, v_avg=kf.v_avg)
    plan.save(out / "plan_minsnap.json", crazyflie_csv=out / "plan_minsnap_crazyflie.csv")
    ours = api.plan(kf.points, kf.yaw, planner=DEMO_PLANNER, v_avg=kf.v_avg)
    ours.save(out / f"plan_{DEMO_PLANNER}.json", crazyflie_csv=out / f"plan_{DEMO_PLANNER}_crazyflie.csv")
    runs = {f"min-snap + {c}": api.simulate(plan, controller=c, motor_noise=None, seed=seed) for c in ("se3", "se3-drag")}
    runs[f"{DEMO_PLANNER} (drag-aware) + se3"] = api.simulate(ours, controller="se3", motor_noise=None, seed=seed)
    summaries = {c: r.summary() for c, r in runs.items()}
    io.write_json(out / "summary.json", summaries)

    rows = [("plan + controller", "position error (m^2)", "saturated", "crashed")]
    rows += [(c, f"{r.position_error:.3f}", f"{r.saturated_fraction:.1%}", str(r.crashed)) for c, r in runs.items()]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    table = "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows)
    print(f"min-snap and {DEMO_PLANNER} (bundled rho_bar = 0 model, w = {ours.objective['weight']:g}) through {len(kf.points)} keyframes, {plan.duration:.2f} s, vehicle crazyflie-paper, "
          f"motor noise {runs['min-snap + se3'].motor_noise:g} rad/s, seed {seed}")
    print(table)

    ref = plan.evaluate(np.arange(0, plan.duration + 1e-9, 0.01))
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref[:, :3].T, "k:", label="reference (min-snap)")
    ax.plot(*ours.evaluate(np.arange(0, ours.duration + 1e-9, 0.01))[:, :3].T, "g:", label=f"reference ({DEMO_PLANNER})")
    for c, r in runs.items():
        ax.plot(*r.states[:, :3].T, label=f"flown, {c}")
    ax.scatter(*kf.points.T, c="r", marker="o", label="keyframes")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend()
    fig.savefig(out / "path_3d.png", dpi=120, bbox_inches="tight")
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
    fig.savefig(out / "position_error.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(len(runs), 1, figsize=(7, 2.5 * len(runs)), sharex=True)
    for ax, (c, r) in zip(axes, runs.items()):
        ax.plot(r.t, r.states[:, 13:17], lw=0.8)
        ax.axhline(r.vehicle.rotor_speed_max, color="r", ls="--", label=f"limit {r.vehicle.rotor_speed_max:g} rad/s")
        ax.set_ylabel("rotor speed (rad/s)")
        ax.set_title(c)
        ax.legend(loc="lower right")
    axes[-1].set_xlabel("t (s)")
    fig.savefig(out / "rotor_speeds.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    report = [
        "# dragaware demo", "",
        f"Min-snap and {DEMO_PLANNER} (bundled model, w = {ours.objective['weight']:g}) through the bundled keyframes ({plan.duration:.2f} s), flown by the paper's Crazyflie "
        f"with motor noise {runs['min-snap + se3'].motor_noise:g} rad/s (seed {seed}).", "",
        "| " + " | ".join(rows[0]) + " |", "|" + "---|" * 4,
        *["| " + " | ".join(r) + " |" for r in rows[1:]], "",
        "![path](path_3d.png)", "", "![error](position_error.png)", "", "![rotors](rotor_speeds.png)", "",
    ]
    io.write_atomic(out / "report.md", "\n".join(report))
    print(f"figures and report in {out}/")
    return summaries
