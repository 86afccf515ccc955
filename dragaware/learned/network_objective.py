"""The drag-aware objective of IPOPT's planner, compiled: a quadratic plus a weighted learned penalty on
an affine subspace of decision vectors, with its exact gradient and Hessian.

    f(z) = (c'Hc + weight * g(c)) / J0,   c = c0 + N z

``network_objective.c`` (beside this module) evaluates f, its gradient and its Hessian in one pass
of the network each, as CasADi external functions that IPOPT calls without Python in between; the
Hessian of the MLP comes from its tangents and adjoints (the affine layers carry no curvature), so
it costs about as much as K forward passes done as one matrix product per layer. CasADi's evaluator
on the network's MX graph took about 7 ms a Hessian; this takes a fraction of a millisecond
(benchmarks/README.md). The functions are the same mathematics as the CasADi graph of
:mod:`dragaware.learned.to_casadi` (the tests compare them with CasADi's AD on it).

The library is compiled once per subspace dimension K and kept in the compile cache
(:mod:`dragaware.sim.backends`). Its functions read the network and the keyframe set's data from
pointers :meth:`SubspaceObjective.bind` sets before each solve: one solve at a time per process,
which is how the planner calls IPOPT.
"""

from __future__ import annotations

import ctypes
import functools
from importlib import resources

import casadi as ca
import numpy as np

from .activations import SOFTPLUS_THRESHOLD, get_activation

_ACTIVATION_CODES = {("relu", False): 0, ("relu", True): 1, ("softplus", False): 2, ("tanh", False): 3}
_P = ctypes.c_void_p
MAX_LAYERS = 16  # as network_objective.c
MAX_HIDDEN = 8192


@functools.lru_cache(maxsize=None)
def _library(K: int):
    """(ctypes library, CasADi external f) for subspace dimension K, compiled once per K."""
    from ..sim.backends import CFLAGS, compiled_path

    name = f"dragaware_net{K}"
    source = f"#define K {K}\n#define NAME {name}\n" + resources.files(__package__).joinpath("network_objective.c").read_text()
    path = compiled_path(source, f"network_objective{K}", CFLAGS)
    lib = ctypes.CDLL(str(path))
    setter = getattr(lib, f"{name}_set")
    setter.restype = ctypes.c_int
    setter.argtypes = [ctypes.c_int, _P, _P, _P, _P, _P, _P, _P, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                       ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double, ctypes.c_double, _P]
    pgd = getattr(lib, f"{name}_pgd")
    pgd.restype = ctypes.c_int
    pgd.argtypes = [ctypes.c_int, ctypes.c_int, _P, _P, _P, _P, ctypes.c_double, _P, _P, ctypes.c_int]
    return lib, setter, pgd, ca.external(name, str(path))


class SubspaceObjective:
    """f(z) (module doc) for a model, a smoothing (softplus beta for a ReLU network, or None) and a
    subspace dimension K: ``function`` is the CasADi function of z (K, 1) -> f (1, 1), with its
    Jacobian and Hessian; :meth:`bind` points it at one keyframe set's data."""

    def __init__(self, model, smoothing: float | None, K: int):
        act = get_activation(model.activation)
        act.casadi_checked(0.0, smoothing)  # a smooth activation refuses a smoothing
        key = (model.activation, smoothing is not None)
        if key not in _ACTIVATION_CODES:
            raise ValueError(f"no compiled objective for the {model.activation} activation with smoothing {smoothing!r}")
        sizes = model.layer_sizes
        if len(sizes) - 2 > MAX_LAYERS or sum(sizes[1:-1]) > MAX_HIDDEN or sizes[-1] != 1:
            raise ValueError(f"no compiled objective for a network of layers {sizes}")
        self.model, self.K, self.code = model, K, _ACTIVATION_CODES[key]
        self.beta = float(smoothing) if smoothing is not None else 0.0
        self._lib, self._set, self._pgd, self.function = _library(K)
        W = [np.ascontiguousarray(W, float) for W, _ in model.weights[1:]]
        b = [np.ascontiguousarray(b, float) for _, b in model.weights[1:]]
        self._W, self._b = W, b
        self._Wp = (_P * len(W))(*[w.ctypes.data for w in W])
        self._bp = (_P * len(b))(*[v.ctypes.data for v in b])
        self._width = np.array(sizes[1:], dtype=np.intc)
        hidden = sizes[1:-1]
        padded = -(-K // 4) * 4  # the library's tangent rows are padded to whole vectors of four
        self._work = np.empty(max(sum(hidden) + max(hidden), 2 * max(hidden) * padded))
        self._bound = None
        self._identity = None  # the arrays of c = z (PGD's binding), built once

    def bind(self, c0: np.ndarray, N: np.ndarray, H: np.ndarray, weight: float, J0: float) -> None:
        """Point the functions at one set: c = c0 + N z (c0 (n_c,), N (n_c, K)), snap c'Hc (H (n_c, n_c)),
        the penalty's weight and the scale J0 > 0 (the min-snap objective)."""
        m = self.model
        W1, b1 = m.weights[0]
        M = N / m.input_std[:, None]
        x0 = (c0 - m.input_mean) / m.input_std
        HN = H @ N
        arrays = {"a1_0": np.ascontiguousarray(W1 @ x0 + b1), "A1": np.ascontiguousarray(W1 @ M),
                  "Hs": np.ascontiguousarray(2.0 * N.T @ HN), "gs": np.ascontiguousarray(2.0 * HN.T @ c0)}
        self._point(arrays, float(c0 @ H @ c0), weight, J0)
        self._bound = arrays  # kept alive while the library points at them

    def _point(self, arrays: dict, s0: float, weight: float, J0: float) -> None:
        m = self.model
        status = self._set(len(self._W), self._width.ctypes.data, self._Wp, self._bp, arrays["a1_0"].ctypes.data,
                           arrays["A1"].ctypes.data, arrays["Hs"].ctypes.data, arrays["gs"].ctypes.data, s0,
                           float(weight), float(J0), float(m.output_std), float(m.output_mean), self.code, self.beta,
                           SOFTPLUS_THRESHOLD, self._work.ctypes.data)
        if status != 0:
            raise RuntimeError("the compiled objective refused the network's shape")

    def pgd(self, c0: np.ndarray, H: np.ndarray, P: np.ndarray, step: np.ndarray, weight: float, iterations: int,
            threads: int | None = None):
        """The paper's PGD (:mod:`dragaware.planners.pgd`, the same rule as its NumPy loop) on this
        network as trained, compiled, for B sets at once: c0 (B, K) the starts, H and P (B, K, K)
        the snap matrices and null-space projectors, step (B,) the first steps (updated in place).
        Needs K = n_c. ``threads``: how many threads share the sets (default
        :func:`~dragaware.sim.backends.default_threads`); each set's result is the same whatever the
        number. Returns (path (iterations + 1, B, K), J (B,)), the iterates before the final
        projection onto A c = b."""
        from ..sim.backends import driver_threads

        K = self.K
        if K != self.model.n_inputs:
            raise ValueError(f"PGD runs on the decision vector itself: K must be {self.model.n_inputs}, not {K}")
        if self._identity is None:
            self.bind(np.zeros(K), np.eye(K), np.zeros((K, K)), 1.0, 1.0)
            self._identity = self._bound
        else:  # the same arrays as the first binding: only the pointers are set again
            self._bound = self._identity
            self._point(self._identity, 0.0, 1.0, 1.0)
        c0, H, P = (np.ascontiguousarray(a, float) for a in (c0, H, P))
        B = len(c0)
        path = np.empty((iterations + 1, B, K))
        J = np.empty(B)
        if self._pgd(B, iterations, c0.ctypes.data, H.ctypes.data, P.ctypes.data, step.ctypes.data, float(weight),
                     path.ctypes.data, J.ctypes.data, driver_threads(threads, B)) != 0:
            raise RuntimeError("the compiled PGD refused the network's shape")
        return path, J
