# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 6. Relaxations: the full OCP, its exact relaxation, the paper's planning form, and the planners
#
# The paper starts from an optimal control problem on the quadrotor itself (its eq.
# (11)): choose the rotor commands so that the flown position passes the keyframes,
# minimising the snap of the flown path, the yaw rate and the effort. Solving it is the ground truth.
# Its eq. (3) relaxes it: a reference r takes over the keyframes and the trajectory cost,
# and the gap between r and the flight is penalised with weight rho. The layered architecture
# (planner + fixed tracking controller) is the limit in which the inner problem is solved by the
# controller and its cost learned as g(c).
#
# `dragaware.ocp.layered` states all of them with **one trajectory cost and one feasible set**, on
# grid trajectories y = (p, v, a, yaw) (position, velocity, acceleration, yaw at every grid point):
#
# $$C_h(y) = \sum_t m_t \lVert s_t(a) \rVert^2 + \sum_k h_k \dot\psi_k^2, \qquad
#   \mathcal{R}_h = \{\, p(t_{K_j}) = w_j,\; v = a = 0 \text{ at both ends} \,\}$$
#
# ($s_t$ the snap from second differences of $a$, $m_t$ and $h_k$ the grid's weights), and
#
# $$V_F = \min_{x,u}\; C_h(y(x)) + E(u) \;\; \text{s.t.}\;\; y(x) \in \mathcal{R}_h \qquad \text{(the paper's eq. 11)}$$
#
# $$V_G(\rho) = \min_{x,u,r}\; C_h(r) + E(u) + \rho\, G(r, y(x)) \;\; \text{s.t.}\;\; r \in \mathcal{R}_h \qquad \text{(its eq. 3)}$$
#
# and $V_S(\rho)$ the same with $r = M c$, $A c = b$ (a spline through the keyframes). Here y(x) is the state's own trajectory (the model's acceleration, the attitude's yaw), E the effort
# and G the gap, each grid point weighted by its share of the time and measured in mm, mm/s,
# mm/s^2 and mrad. Three properties follow, and this tutorial measures them:
#
# 1. $V_G(\rho) \le V_F$: $r = y(x^*)$ of the full optimum is feasible with no gap;
# 2. $V_G$ grows with $\rho$ towards $V_F$, the quadratic penalty's error shrinking like 1/rho; with the l1
#    gap it is **exact**: $V = V_F$ once $\rho$ exceeds the full OCP's largest multiplier of $r = y(x)$;
# 3. $V_S(\rho) \ge V_G(\rho)$: a spline is one grid trajectory among many (the parameterisation gap).

# %%
import time

import matplotlib.pyplot as plt
import numpy as np

import dragaware as da
from dragaware import plotstyle
from dragaware.ocp.guess import fly_on_grid
from dragaware.ocp.objective import paper_objective

points = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.3], [1.5, 0.8, 1.3], [2.3, 1.0, 1.0]])  # three short, brisk segments
yaw = np.zeros(4)
SUBSTEPS = 2  # RK4 sub-steps per interval: the simulator's, to keep this page quick (the OCPs' default, 3, is closer to RotorPy)

t0 = time.perf_counter()
full = da.solve_full(points, yaw, substeps=SUBSTEPS)
V_F = full.objective["value"]
rho_star = max(full.extra["multipliers"]["tie_max"].values())
print(f"full OCP: {full.status['message']} in {full.status['iterations']} iterations, {time.perf_counter() - t0:.1f} s; "
      f"V_F = {V_F:.6g} on {full.grid.N} intervals of {full.grid.h.mean() * 1e3:.1f} ms; keyframe miss {full.keyframe_miss():.1e} m")
print("largest multipliers of r = y(x) per unit l1 weight:",
      {k: f"{v:.3g}" for k, v in full.extra["multipliers"]["tie_max"].items()}, f"-> rho* = {rho_star:.3g}")

# %% [markdown]
# The exact relaxation over rho, from large to small, each solve started from the last (the first
# from the full optimum with r = y(x)).

# %%
rhos = (1e6, 1e5, 1e4)
grid, last = {}, full
for rho in rhos:
    grid[rho] = last = da.solve_relaxed(points, yaw, rho, reference="grid", warm_start=last, substeps=SUBSTEPS)
for rho in sorted(grid):
    s = grid[rho]
    print(f"rho {rho:7.0e}: V_G / V_F = {s.objective['value'] / V_F:.6f}   (V_F - V_G) / V_F = {1 - s.objective['value'] / V_F:.2e}   "
          f"gap {s.objective['parts']['gap']:.3g}   {s.status['message']}")

# %% [markdown]
# V_G stays below V_F and climbs to it, its error falling about tenfold per decade of rho: the
# 1/rho rate of a quadratic penalty. The l1 gap needs no limit: below rho* it is still a
# relaxation, above it the full OCP's solution itself. (Each l1 solve starts at the full optimum,
# and `solve_relaxed` starts IPOPT on its barrier path there, since with IPOPT's defaults it leaves
# that start and can settle in a neighbouring local optimum.)

# %%
l1 = {f: da.solve_relaxed(points, yaw, f * rho_star, reference="grid", penalty="l1", warm_start=full, substeps=SUBSTEPS)
      for f in (0.5, 2.0)}
for f, s in l1.items():
    print(f"l1, rho = {f:3.1f} rho*: V / V_F = {s.objective['value'] / V_F:.9f}   {s.status['message']}")

# %% [markdown]
# The paper's planning form: the reference is a spline through the keyframes (min-snap's
# constraints A c = b, its time allocation), scored by the same C_h and gap, at rho = 1e4 from the
# default guess (the SE(3) loop flying the exact planner's spline), then at 1e6 from that solution.
# (From the grid solution at 1e4 IPOPT took 385 iterations, against 123 from the guess, and
# stopped in a poorer local optimum, V_S / V_F = 2,635 against 2,553; from the full optimum it
# reached 8,876: a spline cannot follow a grid trajectory.)

# %%
spline_form = {1e4: da.solve_relaxed(points, yaw, 1e4, reference="spline", substeps=SUBSTEPS)}
spline_form[1e6] = da.solve_relaxed(points, yaw, 1e6, reference="spline", warm_start=spline_form[1e4], substeps=SUBSTEPS)
v = da.CRAZYFLIE_PAPER
for rho, s in spline_form.items():
    at_limit = np.mean((s.U <= v.rotor_speed_min + 1e-3) | (s.U >= v.rotor_speed_max - 1e-3))
    print(f"rho {rho:5.0e}: V_S / V_G = {s.objective['value'] / grid[rho].objective['value']:.1f}, V_S / V_F = {s.objective['value'] / V_F:.3g}, "
          f"gap {s.objective['parts']['gap']:.3g}, commands at a rotor limit {at_limit:.0%} of the time")

# %% [markdown]
# Here V_S grows in proportion to rho: no flight within the rotors' range follows a spline through
# these keyframes at min-snap's pace exactly, so its gap cannot close, and the planning form pays
# rho times that residue. The layered planners live inside that form; flown by the SE(3) loop and
# scored by the paper's objective of the flight on the same grid (a learned plan that does not fly
# better than min-snap is handed out as min-snap, and the exact planner, which tracks best, pays for
# it in flown snap):

# %%
layered = {}
for name, kwargs in {"minsnap": {}, "pgd": {"planner": "pgd"}, "exact": {"planner": "exact"}}.items():
    plan = da.plan(points, yaw, **kwargs)
    X, U, saturated = fly_on_grid(v, full.grid, plan.coefficients, "se3")
    layered[name] = paper_objective(v, full.grid, X, U)["objective"]
    print(f"{name:8s} flown: paper objective {layered[name]:10.5g} = {layered[name] / V_F:.3f} V_F; rotors saturated {saturated.mean():.0%} of the time")

# %%
plotstyle.apply()
fig, (near, wide) = plt.subplots(2, 1, figsize=(plotstyle.NOTEBOOK_WIDTH_IN, 8.5), sharex=True)
G = sorted(grid)
for ax in (near, wide):
    ax.plot(G, [grid[r].objective["value"] / V_F for r in G], "o-", color=plotstyle.colour("ocp-grid"),
            label="grid reference, quadratic gap: V_G")
    ax.plot([f * rho_star for f in l1], [s.objective["value"] / V_F for s in l1.values()], "^", ms=10, mfc="none",
            color=plotstyle.colour("ocp-grid-l1"), label="grid reference, l1 gap")
    ax.axvline(rho_star, color=plotstyle.REFERENCE_LINE, ls=":", lw=1, label="rho*: the full OCP's largest multiplier")
    ax.axhline(1.0, color=plotstyle.INK, lw=1.5, label="full OCP: V_F")
    ax.set_xscale("log")
wide.set_xlabel("rho (gap weight)")
near.set(ylabel="optimal value / V_F", ylim=(0.8, 1.02), title="near the full OCP: V_G below V_F, l1 exact above rho*")
wide.plot(sorted(spline_form), [spline_form[r].objective["value"] / V_F for r in sorted(spline_form)], "s--",
          color=plotstyle.colour("ocp-spline"), label="spline reference: V_S")
for name, value in layered.items():
    wide.axhline(value / V_F, ls="-.", lw=1.2, color=plotstyle.colour(name), label=f"{name}, flown by SE(3)")
wide.set(yscale="log", ylabel="objective / V_F", title="all of them: the spline form and the layered planners above")
near.legend(loc="lower right")
wide.legend(loc="upper left", bbox_to_anchor=(0, -0.2), ncol=2, frameon=False)
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# `experiments/relaxation_limit.py` runs the same sweep in steps of sqrt(10) from 1e6 down to 1 on
# the bundled example keyframes and the OCP comparison's sets, with every property checked per set.
