# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 5. Drag-aware planning: PGD and IPOPT, the weight, the safety rules
#
# The drag-aware planning problem (the paper's relaxation of its OCP, its eq. 13):
#
# $$\min_{c}\; c^\top H c + w\, g(c) \quad \text{subject to} \quad A c = b,$$
#
# with g the learned tracking penalty of the fixed SE(3) controller. Two solvers, both started at
# min-snap:
#
# * **PGD** (the paper's): projected gradient steps on the null space of A, backtracking, 30 iterations;
# * **IPOPT** (ours): Newton steps on the 16 null-space coordinates with the exact Hessian of the
#   network (its ReLU smoothed to softplus with beta = 100 for IPOPT, the result judged by the network
#   as trained), started from PGD's iterate.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import dragaware as da
from dragaware import io, plotstyle
from dragaware.demo import example_keyframes_path

kf = io.read_keyframes(example_keyframes_path())
plans = {"minsnap": da.plan(kf.points, kf.yaw)}
for planner in ("pgd", "ipopt"):
    plans[planner] = da.plan(kf.points, kf.yaw, planner=planner)
for name, p in plans.items():
    run = da.simulate(p, controller="se3", motor_noise=0)  # the nominal, noiseless flight
    obj = p.objective
    g = obj["tracking_cost_predicted"]  # None for min-snap: no network was asked
    print(f"{name:8s} snap c'Hc {obj['snap']:9.4g}  predicted g {'-' if g is None else f'{g:.4g}':>8s}  "
          f"flown position error {run.position_error:6.3f} m^2  plan {p.status['solve_time_s'] * 1e3:5.1f} ms")

# %% [markdown]
# **The weight w** trades smoothness (c'Hc, here of order 1e4 to 1e5) for predicted trackability.
# The paper's w = 1 leaves the plan at min-snap on these scales. Without ``weight``, a bundled
# planner-aware model's own weight is used, chosen when it was built on training-distribution sets
# (``model.json``: ``default_weight``; 3e4 for rho_bar = 0); other models get 1000, the choice of the
# planner evaluation (``experiments/planner_evaluation.py``) for the paper's recipe.

# %%
weights = [1, 10, 100, 1000, 1e4, 3e4, 1e5]
errors = []
for w in weights:
    p = da.plan(kf.points, kf.yaw, planner="pgd", weight=w)
    errors.append(da.simulate(p, controller="se3", motor_noise=0).position_error)
base = da.simulate(plans["minsnap"], controller="se3", motor_noise=0).position_error
plotstyle.apply()
fig, ax = plt.subplots(figsize=(5, 3.2))
ax.semilogx(weights, np.array(errors) / base, "o-", color=plotstyle.colour("pgd"), label="PGD, verified")
ax.axhline(1.0, color=plotstyle.INK, lw=0.8, label="min-snap")
ax.set(xlabel="weight w", ylabel="position error / min-snap's", title="PGD on the bundled example")
ax.legend()
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# **Safety rules.** A solve that fails, returns non-finite numbers or does not lower the objective
# below min-snap's returns min-snap, with ``fallback`` true and a message. Verification (on by
# default for the learned planners; ``verify=False`` skips it) goes further before committing: it
# flies the candidates (every PGD iterate; IPOPT's result) and min-snap, nominal vehicle, no noise,
# takes the candidate with the lowest *true* objective c'Hc + w cost(rho_bar) among those that beat
# min-snap's without drifting further from the reference, and keeps it only if, on 8 streams of the
# vehicle's motor noise (64 where it saturates a rotor noiselessly; more, up to 1024, while the
# difference is within 2 standard errors of 0), it also drifts no further on average than min-snap
# on the same streams.
# So a plan on which the network is wrong is never returned.

# %%
for planner in ("pgd", "ipopt"):
    v = plans[planner].status["verify"]
    noisy = v.get("noisy_position_error")
    print(f"{planner}: kept {v['kept']} of {v['candidates']} candidate(s); true objective "
          f"{v['candidate_true_objective']:.5g} (candidate) vs {v['minsnap_true_objective']:.5g} (min-snap)"
          + (f"; under noise {noisy['candidate']:.3g} vs {noisy['minsnap']:.3g} m^2" if noisy else ""))
checked = plans["ipopt"]

# %% [markdown]
# **What the guarantee covers, and what it does not.** Verification flies the plans in the
# project's simulator, so "never worse than min-snap" holds there, noiselessly, and for the vehicles
# it is judged on. By default (``uncertainty="crazyflie"``) those are the model and ten *corners* of
# an uncertainty set, each factor at each end of its range: drag x0.5 and x2, mass +-10%, inertia
# +-20%, motor lag x0.5 and x3, thrust coefficient +-5%. The plan must track no worse than min-snap
# on every corner, or the nearest plan between it and min-snap that does is returned (a blend
# c0 + alpha (c - c0), recorded as ``alpha``), or min-snap. On 500 unseen sets per condition and
# distribution this held on every single-parameter vehicle of that range to within a few percent
# in the worst set, at almost no cost on the model (the results page). It does **not** cover wind:
# a constant 3 m/s wind makes about one plan in ten track worse than min-snap; ``crazyflie-wind``
# adds wind corners, at a real cost on the model (the wind cell below shows what does work). Nor is
# any simulator run evidence about a real vehicle. ``uncertainty="nominal"`` verifies on the model
# alone.

# %%
minsnap, robust = plans["minsnap"], plans["pgd"]
model_only = da.plan(kf.points, kf.yaw, planner="pgd", uncertainty="nominal")
u = robust.status["verify"]["uncertainty"]
worst = "-" if u["worst_ratio"] is None else f"{u['worst_ratio']:.3f}"
print(f"verified on {u['set']} ({u['vehicles']} corners): alpha {u['alpha']}, worst corner ratio {worst}")
header = "error / min-snap's, flown on"
print(f"{header:36s} {'verified on the corners':>27s} {'model only':>12s}")
for vehicle in (da.Perturbation(), da.Perturbation(drag=2.0), da.Perturbation(mass=1.1, thrust_coefficient=0.95),
                da.Perturbation(wind_m_s=(3.0, 0.0, 0.0))):
    error = [da.simulate(p, motor_noise=0, perturbation=vehicle).position_error for p in (minsnap, robust, model_only)]
    print(f"{vehicle.label():36s} {error[1] / error[0]:27.3f} {error[2] / error[0]:12.3f}")

# %% [markdown]
# **When the wind is known.** A reference can undo much of a steady wind, but only a planner that
# knows it: the exact planner told the wind (``wind=``) flies 0.61 of min-snap's error in 3 m/s
# where every planner made for still air sits near 0.82 (500 unseen sets, the results page). The
# wind comes from the logs: ``calibrate(..., fit_wind=True)`` fits it with the vehicle (on the
# command line ``dragaware calibrate LOG.csv ... --fit-wind``, then ``dragaware plan ... --planner
# exact --wind X,Y,Z``). Here three logged min-snap flights in a 3 m/s wind, then the plan for it.
# The plan for the wind is still judged on the corners of ``crazyflie`` (each flown in that wind):
# on these keyframes one corner flies it worse than min-snap, so the default hands out min-snap,
# while judged on the model alone it keeps the plan (the last line). On the 500 sets of the results
# page the corners left the median at 0.61.

# %%
from dragaware.calibration import calibrate

wind = da.Perturbation(wind_m_s=(3.0, 0.0, 0.0))
log_folder = Path(tempfile.mkdtemp())
logs = []
for k in range(3):  # three flights of min-snap plans in the wind, logged as `dragaware simulate` logs them
    logs.append(log_folder / f"log{k}.csv")
    da.simulate(da.plan(kf.points + [0.0, 0.5 * k, 0.0], kf.yaw), perturbation=wind, seed=k).save_log(logs[-1])
fit = calibrate(logs, fit_wind=True)
print("fitted wind (m/s):", np.round(fit.wind_m_s, 3))
still_air = da.plan(kf.points, kf.yaw, planner="exact")
base = da.simulate(minsnap, motor_noise=0, perturbation=wind).position_error
print(f"in 3 m/s wind, error / min-snap's: exact for still air "
      f"{da.simulate(still_air, motor_noise=0, perturbation=wind).position_error / base:.3f}")
for unc in ("crazyflie", "nominal"):
    for_wind = da.plan(kf.points, kf.yaw, planner="exact", wind=fit.wind_m_s, uncertainty=unc)
    ratio = da.simulate(for_wind, motor_noise=0).position_error / base  # flown in the wind it was planned for
    print(f"exact for the fitted wind, judged on {unc}: {ratio:.3f}" + ("  (fallback: min-snap)" if for_wind.status["fallback"] else ""))

# %% [markdown]
# **Export.** Every plan writes the public JSON and the Crazyflie's polynomial CSV (``dragaware plan
# ... --crazyflie-csv plan.csv`` on the command line): one row per segment, its duration and 8
# ascending-power coefficients each for x, y, z and yaw, which the Crazyflie's high-level commander
# uploads as a piecewise-polynomial trajectory.

# %%
folder = Path(tempfile.mkdtemp())
checked.save(folder / "plan.json", crazyflie_csv=folder / "plan.csv")
rows = (folder / "plan.csv").read_text().strip().splitlines()
print(rows[0][:100], "...")
print(f"{len(rows) - 1} segments; A c = b holds to "
      f"{np.abs(np.concatenate([checked.evaluate(t)[0, :3] - p for t, p in zip(checked.t_keyframes, checked.waypoints)])).max():.1e} m at the keyframes")
