# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 1. Quickstart: plan, fly, compare
#
# Four keyframes, two planners, one controller. Min-snap is the classical reference: the smoothest
# polynomial through the keyframes. The drag-aware planner (the paper's idea) adds a learned penalty
# g(c) that predicts how badly the fixed SE(3) controller will track the reference c, and trades a
# little smoothness for a reference the controller can follow. Both plans are flown by the same
# simulated Crazyflie with aerodynamic drag, motor lag and rotor limits, and judged by the paper's
# metric, the position error summed over the 100 Hz samples k:
#
# $$e = \sum_k \lVert p_k - p^{\mathrm{ref}}_k \rVert_2^2 \quad (\mathrm{m}^2).$$

# %%
import matplotlib.pyplot as plt

import dragaware as da
from dragaware import plotstyle

points = [[0.0, 0.0, 0.0], [2.0, 1.0, 2.0], [3.5, -1.0, 0.0], [5.0, 1.0, 2.0]]  # m
yaw = [0.0, 0.0, 0.0, 0.0]  # rad

minsnap = da.plan(points, yaw)  # planner="minsnap" is the default
ours = da.plan(points, yaw, planner="ipopt")  # the bundled rho_bar = 0 network, default weight
print(f"duration {minsnap.duration:.2f} s (distance / 2 m/s), segments {minsnap.durations.round(3)}")
print(f"IPOPT: objective {ours.status['objective']:.4g} vs min-snap's {ours.status['minsnap_objective']:.4g}, "
      f"{ours.status['solve_time_s'] * 1e3:.0f} ms, fallback {ours.status['fallback']}")

# %% [markdown]
# Fly both with the SE(3) controller, noiselessly (``motor_noise=0``; by default ``da.simulate``, like
# ``dragaware simulate``, flies with the preset's 100 rad/s rotor noise, seeded). ``position_error`` is the paper's metric: the sum over the 100 Hz samples of
# |p - p_ref|^2.

# %%
flights = {"min-snap": da.simulate(minsnap, controller="se3", motor_noise=0),
           "drag-aware (IPOPT)": da.simulate(ours, controller="se3", motor_noise=0)}
for name, run in flights.items():
    print(f"{name:20s} position error {run.position_error:8.3f} m^2, saturated {run.saturated_fraction:5.1%}, "
          f"crashed {run.crashed}")

# %%
plotstyle.apply()
fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(plotstyle.NOTEBOOK_WIDTH_IN, 5), sharex=True)
for (name, run), method in zip(flights.items(), ("minsnap", "ipopt")):
    ax1.plot(run.t, run.sample("position_error"), color=plotstyle.colour(method), label=name)
    ax2.plot(run.t, run.states[:, 13:17].max(axis=1), color=plotstyle.colour(method), label=name)
ax2.axhline(da.CRAZYFLIE_PAPER.rotor_speed_max, color=plotstyle.LIMIT, ls="--", lw=0.8, label="rotor limit")
ax1.set(ylabel="|p - p_ref|^2 (m^2)", title="tracking error")
ax2.set(xlabel="t (s)", ylabel="fastest rotor (rad/s)", title="rotor speed")
ax1.legend()
ax2.legend(loc="lower right")
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# The plan is a file: ``plan.save`` writes the JSON of the public interface and, for a real
# Crazyflie, its piecewise-polynomial CSV (one row per segment: duration, then 8 coefficients each
# of x, y, z and yaw).

# %%
import tempfile
from pathlib import Path

folder = Path(tempfile.mkdtemp())
ours.save(folder / "plan.json", crazyflie_csv=folder / "plan.csv")
print((folder / "plan.csv").read_text().splitlines()[0][:120], "...")
assert da.Plan.load(folder / "plan.json").coefficients.shape == ours.coefficients.shape
