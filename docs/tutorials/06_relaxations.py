# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 6. Relaxations: the full OCP, the relaxed layered OCP, and the planners between them
#
# The paper starts from an optimal control problem on the quadrotor itself (its eq.
# quad-master-problem): choose the rotor commands so that the flown position passes the keyframes,
# minimising the snap of the flown path, the yaw rate and the effort. Solving it is the ground truth.
# Relaxing it (eq. relaxed-problem) introduces a reference spline c with A c = b, drops the keyframe
# constraints on the state and penalises the gap between the reference and the flight with weight
# rho; the layered architecture (planner + fixed tracking controller) is the limit in which the inner
# problem is solved by the controller and its cost learned as g(c).
#
# Here one keyframe set (consecutive keyframes 1 to 2 m apart, where the full OCP is feasible), every
# method measured by the same function: the paper's objective of the flown (or optimised)
# trajectory on one 10 ms grid.

# %%
import time

import matplotlib.pyplot as plt

import dragaware as da
from dragaware import spline
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.ocp.full import solve_full
from dragaware.ocp.grid import keyframe_grid
from dragaware.ocp.guess import fly_on_grid
from dragaware.ocp.objective import paper_objective
from dragaware.ocp.relaxed import rho_sweep

points, yaw = sample_keyframes(SamplerConfig.test_set(spacing_m=(1.0, 2.0)), 3000, 0)  # the OCP comparison's first set
grid = keyframe_grid(spline.time_allocation(points, 2.0))
print(f"{len(points)} keyframes, {grid.N} intervals of about {grid.h.mean() * 1e3:.1f} ms")

t0 = time.perf_counter()
full = solve_full(points, yaw)
print(f"full OCP: {full.status['message']} in {full.status['iterations']} iterations, {time.perf_counter() - t0:.1f} s; "
      f"objective {full.objective['objective']:.5g}, keyframe miss {full.keyframe_miss():.1e} m")

# %% [markdown]
# The layered methods: a reference planned, then flown by the SE(3) controller (no noise). The exact
# planner puts the simulated flight's own tracking cost in place of the network: the best a perfect
# g could do within the layered architecture.

# %%
layered = {}
for name, kwargs in {"minsnap": {}, "pgd": {"planner": "pgd"}, "ipopt": {"planner": "ipopt"},
                     "exact": {"planner": "exact"}}.items():
    plan = da.plan(points, yaw, **kwargs)
    X, U, saturated = fly_on_grid(da.CRAZYFLIE_PAPER, grid, plan.coefficients, "se3")
    layered[name] = paper_objective(da.CRAZYFLIE_PAPER, grid, X, U)["objective"]
    print(f"{name:8s} paper objective of the flight {layered[name]:10.5g}  ({layered[name] / full.objective['objective']:.3f} x full)")

# %% [markdown]
# The relaxed OCP over rho, each solve warm-started from the last. Its own objective
# (c'Hc + effort + rho * gaps) and the paper's objective of its optimised states are both shown; the
# gap sum |r - p|^2 shrinks as rho grows.

# %%
rhos = (1.0, 100.0, 1e4)
t0 = time.perf_counter()
relaxed = rho_sweep(points, yaw, rhos)
print(f"relaxed sweep: {time.perf_counter() - t0:.1f} s")
for s in relaxed:
    r = s.objective["relaxed"]
    print(f"rho {s.rho:7g}: relaxed objective {r['relaxed_objective']:10.5g}, paper objective of its states "
          f"{s.objective['objective']:10.5g}, gap {r['position_gap']:.2e} m^2, {s.status['message']}")

# %%
fig, ax = plt.subplots(figsize=(6.5, 4))
ax.semilogx(rhos, [s.objective["relaxed"]["relaxed_objective"] for s in relaxed], "o-", label="relaxed OCP (its objective)")
ax.semilogx(rhos, [s.objective["objective"] for s in relaxed], "s--", label="relaxed OCP (paper objective of its states)")
ax.axhline(full.objective["objective"], color="k", lw=1.2, label="full OCP")
for name, value in layered.items():
    ax.axhline(value, ls=":", lw=1, label=f"{name} flown", color={"minsnap": "r", "pgd": "b", "ipopt": "g", "exact": "m"}[name])
ax.set(xlabel="rho", ylabel="objective", yscale="log")
ax.legend(fontsize=7)
plt.show()

# %% [markdown]
# Reading the numbers: the full OCP is the lowest of the methods that meet the keyframes, since it
# optimises the rotor commands against exactly this objective. The layered planners optimise
# something else, c'Hc + w x (tracking cost of the controller), so on the paper's objective they can
# sit above min-snap: the exact planner, which tracks best of all (tutorial 5 and
# ``results/tables.md``), pays for it in flown snap on this set. The relaxed OCP's own objective
# scores the reference's snap (c'Hc), not the flight's, so it is a different number from the full
# objective even at large rho; the paper's objective of its states falls towards the full one on a
# calm set like this one, and grows with rho where the rotors saturate (``results/README.md`` has the
# 10-set comparison).
