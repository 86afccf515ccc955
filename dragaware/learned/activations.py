"""The network's activations, each written once per backend in one place: NumPy (forward and
derivative, for prediction and backpropagation), CasADi (for the planners' exact graph) and torch
(for training).

``smoothing`` (beta > 0) replaces a kink by a smooth curve for second-order solvers; only ReLU
has a kink: softplus_beta(a) = log(1 + exp(beta a)) / beta, written as max(a, 0) +
log1p(exp(-beta |a|)) / beta (no overflow), which differs from ReLU by at most log(2) / beta at
a = 0. Smooth activations refuse a smoothing rather than ignore it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

SOFTPLUS_THRESHOLD = 20.0  # as torch.nn.Softplus: linear above it


@dataclass(frozen=True)
class Activation:
    name: str
    numpy: Callable  # z -> act(z)
    derivative: Callable  # z -> act'(z), with torch's and CasADi's convention at kinks (relu'(0) = 0)
    casadi: Callable  # (z, smoothing) -> act(z)
    torch_module: str  # the torch.nn class
    has_kink: bool

    def casadi_checked(self, z, smoothing):
        if smoothing is not None and not self.has_kink:
            raise ValueError(f"the {self.name} activation is smooth: smoothing {smoothing!r} does not apply (use None)")
        return self.casadi(z, smoothing)


def _relu_casadi(z, smoothing):
    if smoothing is not None:
        return ca.fmax(z, 0) + ca.log1p(ca.exp(-smoothing * ca.fabs(z))) / smoothing
    return ca.fmax(z, 0)


ACTIVATIONS = {
    "relu": Activation(
        "relu", lambda z: np.maximum(z, 0.0), lambda z: (z > 0).astype(np.float64), _relu_casadi, "ReLU", True),
    "softplus": Activation(
        "softplus",
        lambda z: np.where(z > SOFTPLUS_THRESHOLD, z, np.log1p(np.exp(np.minimum(z, SOFTPLUS_THRESHOLD)))),
        lambda z: np.where(z > SOFTPLUS_THRESHOLD, 1.0, 1.0 / (1.0 + np.exp(-np.minimum(z, SOFTPLUS_THRESHOLD)))),
        lambda z, s: ca.if_else(z > SOFTPLUS_THRESHOLD, z, ca.log1p(ca.exp(ca.fmin(z, SOFTPLUS_THRESHOLD)))),
        "Softplus", False),
    "tanh": Activation("tanh", np.tanh, lambda z: 1.0 - np.tanh(z) ** 2, lambda z, s: ca.tanh(z), "Tanh", False),
}


def get_activation(name: str) -> Activation:
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; use one of {', '.join(ACTIVATIONS)}") from None
