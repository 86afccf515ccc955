# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 4. Data and the learned penalty
#
# The paper's tracking penalty g(c) is the closed loop's tracking cost of reference c, learned from
# simulations. Data: Monte Carlo flights of min-snap references through random keyframes (the
# paper's distribution), each labelled with
#
# $$\mathrm{cost}(\bar\rho) = \sum_t \lVert p_t - p^{\mathrm{ref}}_t \rVert^2 + \lVert v_t - v^{\mathrm{ref}}_t \rVert^2
#   + (\psi_t - \psi^{\mathrm{cmd}}_t)^2 + \bar\rho \left(u_{1,t}^2 + \lVert u_{2,t} \rVert^2\right),$$
#
# the closed loop's version of the paper's tracking penalty (its eq. 12).
#
# The network (96 -> 100 -> 100 -> 20 -> 1, ReLU) fits log cost from the 96 coefficients. Here a
# small dataset and a short training, so the lesson runs in a minute; the bundled paper-recipe models come from
# 200,000 flights and 1000 epochs, the default planner-aware ones from 120,000 flights of references where the
# planners look (``make models``; README, "The learned tracking penalty").

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

from dragaware import plotstyle
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.dataset import Dataset
from dragaware.learned.training import TrainConfig, train

work = Path(tempfile.mkdtemp())
train_set = collect(CollectConfig(n=4000, seed=0, shard_size=2000), work / "train", progress=False)
test_set = collect(CollectConfig(n=500, seed=1), work / "test", progress=False)
print(f"{len(train_set)} training flights, {len(test_set)} test flights; inputs {train_set.vectors.shape[1]}")
print("labels cost(0): median", np.median(train_set.cost(0.0)).round(2), " max", train_set.cost(0.0).max().round(1))

# %% [markdown]
# A dataset is a folder of shards plus a manifest; the same configuration always gives the same
# bytes (``Dataset(folder).sha256``), and an interrupted collection resumes where it stopped.

# %%
print("sha256", Dataset(work / "train").sha256[:16], "...")

# %%
model = train(train_set, rho_bar=0.0, config=TrainConfig(epochs=40), progress=False)
pred, true = model.predict(test_set.vectors), test_set.cost(0.0)
log_err = np.log(pred) - np.log(true)
print(f"test flights: median |log error| {np.median(np.abs(log_err)):.3f}, "
      f"Spearman rank correlation {np.corrcoef(np.argsort(np.argsort(pred)), np.argsort(np.argsort(true)))[0, 1]:.3f}")

plotstyle.apply()
fig, ax = plt.subplots(figsize=(4.5, 4.5))
ax.loglog(true, pred, ".", ms=3, alpha=0.6, color=plotstyle.series(0), label="a test flight")
lims = [min(true.min(), pred.min()), max(true.max(), pred.max())]
ax.loglog(lims, lims, color=plotstyle.INK, lw=0.8, label="predicted = true")
ax.set(xlabel="true cost(0) (simulated)", ylabel="predicted", title="40 epochs, 4000 flights")
ax.legend()
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# The planners need g as a CasADi graph (exact derivatives, no Python callbacks). ``to_casadi``
# re-expresses the stored weights as pure CasADi operations. Check it against an independent
# implementation: torch, rebuilt from the same weights.

# %%
g = model.to_casadi()  # a casadi.Function of the 96 coefficients
C = test_set.vectors[:200]


def torch_cost(model, C):
    z = (torch.from_numpy(C) - torch.from_numpy(model.input_mean)) / torch.from_numpy(model.input_std)
    for k, (W, b) in enumerate(model.weights):
        z = torch.nn.functional.linear(z, torch.from_numpy(W), torch.from_numpy(b))
        if k < len(model.weights) - 1:
            z = torch.relu(z)
    return torch.exp(z[:, 0] * model.output_std + model.output_mean).numpy()


casadi_values = np.array([float(g(c)) for c in C])
rel = np.abs(casadi_values - torch_cost(model, C)) / torch_cost(model, C)
print(f"CasADi graph vs torch on 200 references: max relative difference {rel.max():.1e}")
assert rel.max() < 1e-9
