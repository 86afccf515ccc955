"""The tracking-cost network as a pure CasADi graph (no callbacks, no l4casadi).

Standardisation, affine layers, activations and the output transform are written as CasADi
expressions from the stored weights, so IPOPT gets exact first and second derivatives by CasADi's
AD. ``kind="mx"`` keeps each affine layer one matrix node (small graph, quick to build);
``kind="sx"`` expands to scalar operations (faster to evaluate, larger).

``smoothing`` (beta > 0) replaces ReLU by softplus_beta (see :mod:`dragaware.learned.activations`),
which gives IPOPT the continuous second derivatives its convergence theory assumes; the ReLU
network's Hessian is zero almost everywhere. A smooth network refuses a smoothing.
"""

from __future__ import annotations

import casadi as ca

from .activations import get_activation


def log_cost_expression(model, c, smoothing: float | None = None):
    """Predicted log cost as a CasADi expression of the decision vector c (n_inputs, 1); ``model`` a
    :class:`~dragaware.learned.model.TrackingCostModel` (which calls this module, so it is not imported here)."""
    act = get_activation(model.activation)
    return model.log_cost(c, lambda W, b, z: ca.mtimes(ca.DM(W), z) + ca.DM(b), lambda a: act.casadi_checked(a, smoothing),
                          ca.DM)


def model_function(model, kind: str = "mx", smoothing: float | None = None) -> ca.Function:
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
