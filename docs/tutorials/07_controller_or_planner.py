# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 7. Change your controller or your planner?
#
# The paper keeps the SE(3) controller and changes the planner: the reference is shaped so that the
# fixed loop can follow it. The other way is to keep min-snap and change the controller. The weakest
# such change is the drag-compensated SE(3) law (``se3-drag``); the cheapest is retuning the SE(3)
# gains; the strongest is **nonlinear model-predictive control** (NMPC) with the drag model in its
# prediction. This tutorial flies all of them through the same closed loop (vehicle, motor lag,
# rotor saturation, noise, crash rule, 100 Hz) and reads the head-to-head experiment that does the
# same on 1,600 flights per method (800 keyframe sets, two vehicles).
#
# **The NMPC** (``da.NMPC``) solves, at every 10 ms control step, from the measured state x,
#
# $$\min_{X, U}\; \sum_{i=0}^{N-1} \lVert r(X_i, U_i, \mathrm{ref}(t + i h)) \rVert^2 + \lVert r_N(X_N, \mathrm{ref}(t + N h)) \rVert^2$$
#
# $$\text{subject to} \quad X_0 = x,\quad X_{i+1} = F(X_i, U_i),\quad \eta_{\min} \le U_i \le \eta_{\max},$$
#
# with F one 20 ms interval of the project's own quadrotor model (``prediction="drag"``: the
# vehicle's parasitic and rotor drag and motor lag; ``"nominal"``: neither), U the four rotor-speed
# commands and r weighted errors in position, velocity, heading and body rate plus the rotor speeds'
# distance from the reference's hover feed-forward. It previews the reference over its horizon
# (N = 20 intervals, 0.4 s), which the SE(3) law never sees. One Gauss-Newton SQP iteration per step
# (the real-time iteration), warm-started from the previous step, its QP solved by HPIPM's Riccati
# recursion, the QP data compiled to C once per machine.

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

import dragaware as da
from dragaware import io, plotstyle
from dragaware.demo import example_keyframes_path

kf = io.read_keyframes(example_keyframes_path())
minsnap = da.plan(kf.points, kf.yaw)
learned = da.plan(kf.points, kf.yaw, planner="pgd")  # the default learned planner (verified)
retuned = da.SE3(gains=da.SE3Gains(kp_pos=(10, 10, 20), kd_pos=(6, 6, 10)))
combos = {  # (reference, controller)
    "min-snap + SE(3)": (minsnap, "se3"),
    "min-snap + SE(3)-drag": (minsnap, "se3-drag"),
    "min-snap + SE(3) retuned": (minsnap, retuned),
    "min-snap + NMPC nominal": (minsnap, "nmpc"),
    "min-snap + NMPC drag": (minsnap, "nmpc-drag"),
    "learned + SE(3)": (learned, "se3"),
    "learned + NMPC drag": (learned, "nmpc-drag"),
}
runs = {}
print(f"{'':25s} {'error m^2':>9s} {'saturated':>9s} {'ms/step':>7s} {'p99':>6s}")
for name, (plan, controller) in combos.items():
    runs[name] = run = da.simulate(plan, controller=controller, seed=1)  # the preset's motor noise, one stream
    c = run.compute_per_step
    print(f"{name:25s} {run.position_error:9.3f} {run.saturated_fraction:9.1%} {c['median_s'] * 1e3:7.3f} "
          f"{c['p99_s'] * 1e3:6.3f}")

# %% [markdown]
# On these keyframes the drag-model NMPC tracks the plain min-snap reference far better than any
# change of the reference does under SE(3); the drag-compensated law is *worse* than plain SE(3)
# here (the paper's figure 1b: tilting against the drag without more thrust costs altitude). The
# SE(3) laws' times are one evaluation of the law in CasADi's evaluator; inside the compiled
# simulator they cost a few hundred floating-point operations.

# %%
from dragaware.experiments.controller_vs_planner import METHODS

plotstyle.apply()
colours = {name: plotstyle.colour_of(plan, controller) for name, plan, controller in METHODS}
fig, ax = plt.subplots(figsize=(plotstyle.NOTEBOOK_WIDTH_IN, 5.5))
for name, run in runs.items():
    ax.semilogy(run.t, np.sqrt(run.sample("position_error")), color=colours[name], label=name, lw=1.4)
for j, tk in enumerate(minsnap.t_keyframes[1:-1]):
    ax.axvline(tk, color=plotstyle.REFERENCE_LINE, lw=0.8, ls=":", label="keyframe times" if j == 0 else None)
ax.set_ylim(1e-3, 1)
ax.set(xlabel="time, s", ylabel="distance to the reference, m", title="The example keyframes, one noise stream")
ax.legend(ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# **The vehicle you fly is not the one you modelled.** Every controller and planner above knew the
# vehicle exactly. Fly a vehicle with 1.5 times the drag and 10% more mass, and let every method keep
# its nominal knowledge (``model=`` tells a controller which vehicle it believes it flies; the
# planners plan on the nominal model, so the plans are the same):

# %%
V = da.CRAZYFLIE_PAPER
real = dataclasses.replace(V, name="heavier, draggier", mass_kg=V.mass_kg * 1.1, k_d=V.k_d * 1.5, k_z=V.k_z * 1.5,
                           parasitic_drag=tuple(1.5 * c for c in V.parasitic_drag))
believing = {"se3": da.SE3(model=V), "nmpc-drag": da.NMPC("drag", model=V)}
base = da.simulate(minsnap, controller=believing["se3"], vehicle=real, seed=1).position_error
print("on the heavier, draggier vehicle, error / min-snap + SE(3)'s there:")
for name, plan, controller in (("min-snap + NMPC drag", minsnap, "nmpc-drag"), ("learned + SE(3)", learned, "se3"),
                               ("learned + NMPC drag", learned, "nmpc-drag")):
    run = da.simulate(plan, controller=believing[controller], vehicle=real, seed=1)
    print(f"  {name:20s} {run.position_error / base:.3f}")

# %% [markdown]
# **What the full experiment finds** (`experiments/controller_vs_planner.py`; 200 keyframe sets per
# distribution that no other run draws, every method on the same noise streams; its table and
# figure are on the results page):
#
# | median position error / min-snap + SE(3)'s (90th percentile) | paper sets, 2 m/s | shifted sets, 2 m/s | paper sets, 2 m/s, vehicle mismatched |
# | --- | --- | --- | --- |
# | min-snap + SE(3)-drag | 1.19 (4.02) | 1.49 (6.36) | 0.98 (2.66) |
# | min-snap + SE(3), gains retuned on training sets | 0.065 (7.38) | 0.155 (24.2) | 1.32 (27.9) |
# | min-snap + NMPC, nominal model | 0.545 (0.879) | 0.513 (0.868) | 0.370 (0.627) |
# | min-snap + NMPC, drag model | 0.022 (0.088) | 0.032 (0.118) | 0.105 (0.300) |
# | learned planner + SE(3) | 0.519 (0.835) | 0.542 (0.862) | 0.571 (0.886) |
# | exact planner + SE(3) | 0.483 (0.753) | 0.455 (0.739) | 0.554 (0.857) |
# | exact planner for the retuned loop + it | 0.042 (0.093) | 0.054 (1.34) | 0.194 (14.1) |
# | learned planner + NMPC, drag model | 0.014 (0.042) | 0.019 (0.063) | 0.052 (0.147) |
#
# Read plainly:
#
# * **Where drag is the problem and the vehicle can fly the reference (2 m/s), change the
#   controller.** Flying min-snap, the drag-model NMPC leaves a median 2-3% of the SE(3) loop's
#   error; the best planner under SE(3) leaves about half. It holds when the vehicle differs from its
#   model: 10% against 49-57%.
# * **The planner still helps the NMPC**: its reference lowers the NMPC's error by a third to a half.
# * **Retuned gains are a gamble**: a median close to the NMPC's, a 90th percentile seven to
#   twenty-four times min-snap's, and worse than the paper's gains in median on the mismatched vehicle.
# * **Past what the rotors can do (4-6 m/s on these keyframes) nothing tracks**: every method
#   saturates in 80-100% of the samples; the nominal-model NMPC loses least (0.125 and 0.45), the
#   exact planner next among the planners (0.355 and 0.865), and the learned planner hands out
#   min-snap (its verification finds nothing better).
# * **The cost moves from the plan to every step**: the planners spend 0.05-0.8 s once per plan, off
#   the vehicle; the NMPC 1.5 ms of every 10 ms control period (median, one core; 3.2 ms at the
#   99th percentile at 2 m/s, 5.7 ms at 4 m/s), on the vehicle, with the reference previewed 0.4 s
#   ahead. Its horizon: 10 intervals track three times worse, 30 halve the error again at 1.4 times
#   the solve (`benchmarks/README.md`).
#
# All of it is in the project's simulator, which is also the judge. Ten of the sets flown again in
# RotorPy 3.0.0 without noise (min-snap and the learned plan, under SE(3) and the drag NMPC, both
# vehicles) give the same ratios to four digits. None of it is evidence about a real vehicle.
