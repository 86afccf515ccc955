# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 3. Min-snap as a quadratic program: H, A, b and the KKT solve
#
# A reference is a piecewise polynomial: m = 3 segments (4 keyframes) of degree 7 for each of the
# four flat outputs x, y, z and yaw, so 4 x 3 x 8 = 96 coefficients c. Min-snap is
#
# $$\min_{c}\; c^\top H c \quad \text{subject to} \quad A c = b,$$
#
# with c'Hc the integral of the squared snap (4th derivative) and A c = b the keyframe values at both
# ends of every segment, continuity of derivatives 1..4 at the interior keyframes, and velocity,
# acceleration and jerk zero at both ends: 80 equalities, 16 degrees of freedom left. Time is
# allocated before the QP: each segment takes distance / v_avg with v_avg = 2 m/s.

# %%
import matplotlib.pyplot as plt
import numpy as np

from dragaware import plotstyle, spline
from dragaware.planners.minsnap import minsnap_coefficients

points = np.array([[0.0, 0.0, 1.0], [1.5, 1.0, 2.0], [3.0, -0.5, 1.5], [4.0, 0.5, 1.0]])
yaw = np.zeros(4)
d = spline.time_allocation(points, v_avg=2.0)
H = spline.snap_cost_matrix(d)
A, b = spline.constraint_system(points, yaw, d)
print("durations", d.round(3), "s;  H", H.shape, " A", A.shape, " rank A", np.linalg.matrix_rank(A))

# %% [markdown]
# The optimality conditions of an equality-constrained QP are one linear system, the KKT system:
#
# $$\begin{bmatrix} 2H & A^\top \\ A & 0 \end{bmatrix} \begin{bmatrix} c \\ \lambda \end{bmatrix}
#   = \begin{bmatrix} 0 \\ b \end{bmatrix}.$$
#
# Solved directly here in float64. (The library solves the same system per variable, in each
# segment's normalised time so the powers of tau stay well scaled, and batched over keyframe sets.)

# %%
n = H.shape[0]
kkt = np.block([[2 * H, A.T], [A, np.zeros((A.shape[0], A.shape[0]))]])
c_kkt = np.linalg.solve(kkt, np.concatenate([np.zeros(n), b]))[:n]
c_lib = spline.coefficients_to_vector(minsnap_coefficients(points[None], yaw[None], d[None])[0])
print(f"|A c - b| = {np.abs(A @ c_lib - b).max():.2e},  snap cost c'Hc = {c_lib @ H @ c_lib:.5g}")
print(f"library vs direct KKT: max coefficient difference {np.abs(c_lib - c_kkt).max():.2e}, "
      f"cost ratio {(c_kkt @ H @ c_kkt) / (c_lib @ H @ c_lib):.12f}")
assert np.abs(A @ c_lib - b).max() < 1e-9 * max(1.0, np.abs(b).max())

# %% [markdown]
# Any feasible c is c_minsnap + N z with N a basis of the null space of A (16 columns): the
# drag-aware planners search exactly this space. Moving along it keeps every keyframe and costs
# snap; c_minsnap is the point where the snap cost is lowest.

# %%
_, s, Vt = np.linalg.svd(A)
N = Vt[np.sum(s > 1e-10 * s[0]):].T
rng = np.random.default_rng(0)
for scale in (0.0, 5.0, 50.0):
    c = c_lib + N @ rng.normal(0, scale, N.shape[1])
    print(f"step {scale:4.1f}: |A c - b| = {np.abs(A @ c - b).max():.1e}, c'Hc / min-snap = {(c @ H @ c) / (c_lib @ H @ c_lib):.3f}")

# %%
C = spline.vector_to_coefficients(c_lib, 3)
tk = spline.knot_times(d)
t = np.linspace(0, tk[-1], 400)
plotstyle.apply()
fig, axes = plt.subplots(3, 1, figsize=(plotstyle.NOTEBOOK_WIDTH_IN, 6.5), sharex=True)
for order, ax, label in zip((0, 1, 4), axes, ("position (m)", "velocity (m/s)", "snap (m/s^4)")):
    for k, axis in enumerate("xyz"):
        ax.plot(t, spline.evaluate(C, tk, t, order)[:, k], color=plotstyle.series(k), label=axis)
    for j, x in enumerate(tk):
        ax.axvline(x, color=plotstyle.REFERENCE_LINE, lw=0.8, ls=":", label="knot times" if j == 0 else None)
    ax.set(ylabel=label)
axes[-1].set(xlabel="t (s)")
axes[0].legend(ncol=4, loc="upper left", bbox_to_anchor=(0, 1.3), frameon=False)
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# Time allocation matters: the same keyframes flown faster cost far more snap (c'Hc scales as
# 1/T^7 for a uniform speed-up).

# %%
for v_avg in (1.0, 2.0, 3.0):
    dv = spline.time_allocation(points, v_avg)
    cv = spline.coefficients_to_vector(minsnap_coefficients(points[None], yaw[None], dv[None])[0])
    print(f"v_avg {v_avg} m/s: duration {dv.sum():.2f} s, c'Hc = {cv @ spline.snap_cost_matrix(dv) @ cv:.4g}")
