"""The tracking penalty g(c) of the drag-aware problem, as the planners see it.

A penalty has three members, each for decision vectors c (``plan.vector()`` order) of keyframe
sets with segment durations ``durations`` (B, m) s:

* ``value(C, durations) -> (B,)``, the predicted (or true) tracking cost of each row of C;
* ``value_and_grad(C, durations) -> ((B,), (B, n_c))``;
* ``casadi_function(durations, smoothing=None) -> casadi.Function`` of c (n_c, 1) -> (1, 1), for
  IPOPT; ``smoothing`` asks for a twice-differentiable version where the penalty has kinks (a
  penalty that cannot smooth refuses a number rather than ignoring it).

Three kinds implement it: a learned model (:class:`dragaware.learned.model.TrackingCostModel`),
the exact closed loop (:class:`dragaware.planners.exact.ExactPenalty`), and :class:`ZeroPenalty`
(min-snap); :class:`FunctionPenalty` wraps any CasADi function of c. The planners never import
the learned models: the API hands them a penalty.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np


@runtime_checkable
class Penalty(Protocol):
    def value(self, C: np.ndarray, durations: np.ndarray | None = None) -> np.ndarray: ...

    def value_and_grad(self, C: np.ndarray, durations: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]: ...

    def casadi_function(self, durations=None, smoothing: float | None = None) -> ca.Function: ...


def refuse_smoothing(kind: str, smoothing) -> None:
    """Raise ValueError where a penalty without kinks is asked to smooth them."""
    if smoothing is not None:
        raise ValueError(f"{kind} has no kinks to smooth (smoothing={smoothing!r}); pass smoothing=None")


class ZeroPenalty:
    """g = 0: the drag-aware problem reduces to min-snap."""

    def value(self, C, durations=None):
        return np.zeros(len(C))

    def value_and_grad(self, C, durations=None):
        return np.zeros(len(C)), np.zeros_like(np.asarray(C, float))

    def casadi_function(self, durations=None, smoothing=None):
        refuse_smoothing("the zero penalty", smoothing)
        raise ValueError("the zero penalty has no CasADi function; plan with min-snap instead")


class FunctionPenalty:
    """g from a ``casadi.Function`` c (n_c, 1) -> (1, 1): batched value and gradient by CasADi's
    evaluator (one mapped function per batch size, kept with this object)."""

    def __init__(self, g: ca.Function):
        self.g = g
        c = ca.MX.sym("c", g.size1_in(0))
        value = g(c)
        self._value = ca.Function("g_value", [c], [value])
        self._grad = ca.Function("g_and_grad", [c], [value, ca.gradient(value, c)])
        self._maps: dict = {}

    def _map(self, f: ca.Function, B: int) -> ca.Function:
        key = (f.name(), B)
        if key not in self._maps:
            self._maps[key] = f.map(B)
        return self._maps[key]

    def value(self, C, durations=None):
        return np.array(self._map(self._value, len(C))(np.asarray(C, float).T)).ravel()

    def value_and_grad(self, C, durations=None):
        v, g = self._map(self._grad, len(C))(np.asarray(C, float).T)
        return np.array(v).ravel(), np.array(g).T

    def casadi_function(self, durations=None, smoothing=None):
        refuse_smoothing("a CasADi function penalty", smoothing)
        return self.g


def as_penalty(g) -> Penalty:
    """A penalty from a Penalty, a ``casadi.Function`` of c, or None (zero)."""
    if g is None:
        return ZeroPenalty()
    if isinstance(g, ca.Function):
        return FunctionPenalty(g)
    if isinstance(g, Penalty):
        return g
    raise TypeError(f"{type(g).__name__} is not a penalty (it needs value, value_and_grad and casadi_function)")
