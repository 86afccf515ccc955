"""The tracking-cost network as a pure CasADi graph (no callbacks, no l4casadi).

Standardisation, affine layers, activations and the output transform are written as CasADi
expressions from the stored weights, so IPOPT gets exact first and second derivatives by CasADi's
AD. ``kind="mx"`` keeps each affine layer one matrix node (small graph, quick to build);
``kind="sx"`` expands to scalar operations (faster to evaluate, larger).

``smoothing`` (beta > 0, per unit of pre-activation) replaces ReLU by softplus_beta(a) =
log(1 + exp(beta a)) / beta, written as max(a, 0) + log1p(exp(-beta |a|)) / beta (no overflow). It
differs from ReLU by at most log(2) / beta, at a = 0, and gives IPOPT the continuous second
derivatives its convergence theory assumes; the ReLU network's Hessian is zero almost everywhere.
"""

from __future__ import annotations

import casadi as ca

from .model import SOFTPLUS_THRESHOLD, TrackingCostModel


def activation_casadi(name: str, z, smoothing: float | None = None):
    if name == "relu":
        if smoothing is not None:
            return ca.fmax(z, 0) + ca.log1p(ca.exp(-smoothing * ca.fabs(z))) / smoothing
        return ca.fmax(z, 0)
    if name == "softplus":
        return ca.if_else(z > SOFTPLUS_THRESHOLD, z, ca.log1p(ca.exp(ca.fmin(z, SOFTPLUS_THRESHOLD))))
    if name == "tanh":
        return ca.tanh(z)
    raise ValueError(f"unknown activation {name!r}")


def log_cost_expression(model: TrackingCostModel, c, smoothing: float | None = None):
    """Predicted log cost as a CasADi expression of the decision vector c (n_inputs, 1)."""
    z = (c - ca.DM(model.input_mean)) / ca.DM(model.input_std)
    for W, b in model.weights[:-1]:
        z = activation_casadi(model.activation, ca.mtimes(ca.DM(W), z) + ca.DM(b), smoothing)
    W, b = model.weights[-1]
    return (ca.mtimes(ca.DM(W), z) + ca.DM(b)) * model.output_std + model.output_mean


def model_function(model: TrackingCostModel, kind: str = "mx", smoothing: float | None = None) -> ca.Function:
    """``g(c) -> predicted cost`` as a casadi.Function; c is (n_inputs, 1), the result (1, 1).

    smoothing: None for the network as trained, or beta > 0 to smooth ReLU (module doc).
    """
    if kind not in ("mx", "sx"):
        raise ValueError("kind must be 'mx' or 'sx'")
    if smoothing is not None and not smoothing > 0:
        raise ValueError(f"smoothing must be a positive number or None, got {smoothing!r}")
    sym = ca.MX if kind == "mx" else ca.SX
    c = sym.sym("c", model.n_inputs)
    return ca.Function("tracking_cost", [c], [ca.exp(log_cost_expression(model, c, smoothing))], ["c"], ["cost"])
