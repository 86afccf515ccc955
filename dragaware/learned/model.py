"""The learned tracking penalty g(c): an MLP on standardised spline coefficients that predicts log cost.

    z_0 = (c - mean) / std                         c: decision vector (4 m (n+1),), ordered as Plan.vector()
    z_k = act(W_k z_{k-1} + b_k), k < L            act: relu | softplus | tanh
    y   = W_L z_{L-1} + b_L                        standardised log cost
    g(c) = exp(y * out_std + out_mean)             predicted cost(rho_bar)

The paper's network is 96 -> 100 -> 100 -> 20 -> 1 with ReLU. A model folder holds ``weights.npz``
(plain arrays, read with ``allow_pickle=False``) and ``model.json`` (everything needed to use the
model safely, with the sha256 of the weights file and ``model_sha256``, one digest over model.json's
other fields and the weights, :func:`model_digest`). Loading verifies the format, both digests and
every field the network is built from (shapes, finite numbers, positive spreads); a model is used
only for the problem it was trained on (:meth:`TrackingCostModel.check_fits`).

The layers are written once (:meth:`TrackingCostModel.log_cost`) over two backends: float64 NumPy
for ``predict`` and CasADi for ``to_casadi`` (:mod:`dragaware.learned.to_casadi`); the activations
come from one table (:mod:`dragaware.learned.activations`) that training in torch uses too. A model
is a penalty of the planners (``value``, ``value_and_grad``, ``casadi_function``, and for IPOPT
``subspace_objective``, the objective compiled with its exact Hessian).
"""

from __future__ import annotations

import hashlib
import io as _io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, is_number, real_array
from ..io import parse_json, read_bytes, write_files
from .activations import ACTIVATIONS, get_activation

MODEL_FORMAT = "dragaware.model/1"
DIGEST = "model_sha256"
LOG_FLOAT_MAX = float(np.log(np.finfo(float).max))  # about 709.8
MAX_LOG_COST = 1e3  # |output_mean|: log cost labels lie far inside
WEIGHTS = "weights.npz"
MAX_PREDICT_ENTRIES = 2**28  # decision vectors' entries in one call (2 GiB of float64)
MAX_WEIGHTS_BYTES = 2**30  # a network of about 130 million float64 weights
META = "model.json"
DEFAULT_SMOOTHING = 100.0  # softplus beta for a ReLU network in second-order solvers (IPOPT)


@dataclass
class TrackingCostModel:
    """Weights (W_k (out, in), b_k (out,)), normalisation and the metadata of model.json."""

    weights: list[tuple[np.ndarray, np.ndarray]]
    input_mean: np.ndarray
    input_std: np.ndarray
    output_mean: float
    output_std: float
    activation: str = "relu"
    meta: dict = field(default_factory=dict)

    @property
    def n_inputs(self) -> int:
        return self.weights[0][0].shape[1]

    @property
    def layer_sizes(self) -> list[int]:
        return [self.n_inputs] + [W.shape[0] for W, _ in self.weights]

    @property
    def rho_bar(self) -> float:
        return float(self.meta.get("rho_bar", float("nan")))

    def log_cost(self, z, affine, act, const=np.asarray):
        """The network: log cost = layers((c - mean) / std) * out_std + out_mean.

        ``z`` is the decision vector(s) c, ``affine(W, b, z)`` one layer's W z + b, ``act(a)`` the
        activation and ``const`` the conversion of an array in the caller's backend (NumPy rows, or
        a CasADi column with ``casadi.DM``)."""
        z = (z - const(self.input_mean)) / const(self.input_std)
        for W, b in self.weights[:-1]:
            z = act(affine(W, b, z))
        W, b = self.weights[-1]
        return affine(W, b, z) * self.output_std + self.output_mean

    def predict_log(self, C) -> np.ndarray:
        """Predicted log cost (n,) for decision vectors C (n, n_inputs)."""
        act = get_activation(self.activation).numpy
        return self.log_cost(self._inputs(C), lambda W, b, z: z @ W.T + b, act)[:, 0]

    def predict(self, C) -> np.ndarray:
        """Predicted cost(rho_bar) (n,) for decision vectors C (n, 4 m (n+1)) ordered as Plan.vector().
        Far outside the training data the predicted log cost can pass float64's range (about 709):
        that is an InputError here (:meth:`predict_log` gives the finite log)."""
        log_cost = self.predict_log(C)
        if not np.all(log_cost < LOG_FLOAT_MAX):
            raise InputError(f"the predicted cost overflows float64 (log cost up to {np.max(log_cost):.4g}): "
                             "the decision vector lies far outside the model's training data")
        return np.exp(log_cost)

    # -- the planners' penalty interface (durations: the keyframe sets', unused by this model) -----

    def value(self, C, durations=None) -> np.ndarray:
        """:meth:`predict` for the planners: where the cost overflows it is inf, a trial point their
        line searches and safety rules reject."""
        with np.errstate(over="ignore"):
            return np.exp(self.predict_log(C))

    def value_and_grad(self, C, durations=None) -> tuple[np.ndarray, np.ndarray]:
        """Predicted cost (n,) and its gradient with respect to C (n, n_inputs), by backpropagation
        through the layers of :meth:`log_cost` (pre-activations kept on the way forward)."""
        cost, tape = self.value_and_tape(C, durations)
        return cost, self.grad_from_tape(tape)

    def value_and_tape(self, C, durations=None) -> tuple[np.ndarray, list[np.ndarray]]:
        """:meth:`value` and what :meth:`grad_from_tape` needs for the gradient at C: the cost (n,)
        and each layer's pre-activations (n, width), so that a planner that evaluates trial points
        pays for the backward pass alone at the one it accepts (rows of several tapes may be mixed)."""
        act = get_activation(self.activation).numpy
        pre = []

        def keep(a):
            pre.append(a)
            return act(a)

        with np.errstate(over="ignore", invalid="ignore"):  # an overflowing cost is inf (see predict)
            cost = np.exp(self.log_cost(self._inputs(C), lambda W, b, z: z @ W.T + b, keep)[:, 0])
        return cost, [cost] + pre

    def grad_from_tape(self, tape: list[np.ndarray]) -> np.ndarray:
        """The gradient (n, n_inputs) of the cost at the rows a :meth:`value_and_tape` tape holds."""
        derivative = get_activation(self.activation).derivative
        cost, pre = tape[0], tape[1:]
        with np.errstate(over="ignore", invalid="ignore"):
            W = self.weights[-1][0]
            delta = np.broadcast_to(W, (len(cost), W.shape[1])) * (cost * self.output_std)[:, None]
            for (W, _), a in zip(reversed(self.weights[:-1]), reversed(pre)):
                delta = (delta * derivative(a)) @ W
        return delta / self.input_std

    def casadi_function(self, durations=None, smoothing="default"):
        """:meth:`to_casadi` for the planners, built once per smoothing and kept with the model
        (``"default"``: beta = 100 for a ReLU network, none for smooth activations)."""
        if smoothing == "default":
            smoothing = DEFAULT_SMOOTHING if get_activation(self.activation).has_kink else None
        cache = self.__dict__.setdefault("_casadi_functions", {})
        if smoothing not in cache:
            cache[smoothing] = self.to_casadi(smoothing=smoothing)
        return cache[smoothing]

    def subspace_objective(self, K: int, smoothing="default"):
        """The compiled objective of IPOPT's planner on a K-dimensional subspace
        (:class:`~dragaware.learned.network_objective.SubspaceObjective`), with the smoothing of
        :meth:`casadi_function`; built once per (K, smoothing) and kept with the model."""
        from .network_objective import SubspaceObjective

        if smoothing == "default":
            smoothing = DEFAULT_SMOOTHING if get_activation(self.activation).has_kink else None
        cache = self.__dict__.setdefault("_subspace_objectives", {})
        if (K, smoothing) not in cache:
            cache[K, smoothing] = SubspaceObjective(self, smoothing, K)
        return cache[K, smoothing]

    def _inputs(self, C) -> np.ndarray:
        """C as a float64 (n, n_inputs) array: real, unmasked, finite (:func:`~dragaware.errors.real_array`)."""
        if (type(C) is np.ndarray and C.dtype == np.float64 and C.ndim == 2 and C.shape[1] == self.n_inputs
                and C.size <= MAX_PREDICT_ENTRIES and np.isfinite(C).all()):
            return C  # the planners' own arrays, checked without a copy
        C = np.atleast_2d(real_array(C, "decision vectors", MAX_PREDICT_ENTRIES))
        if C.ndim != 2 or C.shape[1] != self.n_inputs:
            raise InputError(f"the model takes decision vectors of length {self.n_inputs}, got shape {C.shape}")
        return C

    def to_casadi(self, kind: str = "mx", smoothing: float | None = None):
        """``casadi.Function``: decision vector (n_inputs, 1) -> predicted cost (1, 1); see to_casadi.py
        (``smoothing``: beta of the softplus that replaces ReLU, or None for the network as trained)."""
        from .to_casadi import model_function

        return model_function(self, kind, smoothing)

    def check_fits(self, segments: int, degree: int) -> None:
        """Refuse (InputError) a spline shape this model was not trained for."""
        m = self.meta
        problems = []
        if m.get("segments") != segments:
            problems.append(f"{m.get('segments')} segments, not {segments}")
        if m.get("degree") != degree:
            problems.append(f"degree {m.get('degree')}, not {degree}")
        if problems:
            raise InputError("the model does not fit this problem: it was trained for " + "; ".join(problems))

    def check_closed_loop(self, loop) -> None:
        """Refuse (InputError) a closed loop (:class:`~dragaware.sim.closed_loop.ClosedLoop`) other than
        the one this model's labels were flown in, naming what differs."""
        from ..sim.closed_loop import differences

        recorded = self.meta.get("closed_loop")
        if not isinstance(recorded, dict):
            raise InputError("the model does not record the closed loop it was trained on; retrain it")
        if self.meta.get("closed_loop_digest") == loop.digest():
            return
        diff = differences(recorded, json.loads(json.dumps(loop.to_dict())))
        raise InputError("the model was trained on another closed loop (differs in "
                         + ", ".join(diff or ["its digest"]) + f"; trained with controller {recorded['controller']['name']!r}"
                         + f" and vehicle {recorded['vehicle']['name']!r})")

    def closed_loop(self):
        """The closed loop this model was trained on (built-in controllers only)."""
        from ..sim.closed_loop import closed_loop_from_dict

        try:
            key = json.dumps(self.meta["closed_loop"], sort_keys=True)
            cached = self.__dict__.get("_closed_loop")
            if cached is None or cached[0] != key:  # built once per recorded loop (a ClosedLoop is immutable)
                cached = self.__dict__["_closed_loop"] = (key, closed_loop_from_dict(self.meta["closed_loop"]))
            return cached[1]
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"the model's closed loop cannot be rebuilt: {exc}") from None

    # -- files -------------------------------------------------------------------------------------

    def save(self, folder) -> Path:
        """Write weights.npz and model.json into folder, both or neither (:func:`~dragaware.io.write_files`)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {"input_mean": self.input_mean, "input_std": self.input_std}
        for k, (W, b) in enumerate(self.weights):
            arrays[f"W{k}"], arrays[f"b{k}"] = W, b
        data = _npz_bytes(arrays)
        meta = {k: v for k, v in self.meta.items() if k not in ("path", DIGEST)}
        meta.update({
            "format": MODEL_FORMAT,
            "weights_file": WEIGHTS,
            "weights_sha256": hashlib.sha256(data).hexdigest(),
            "layer_sizes": self.layer_sizes,
            "activation": self.activation,
            "input_layout": meta.get("input_layout", "decision vector c ordered (x, y, z, yaw) > segment > power, ascending powers of local time"),
            "normalisation": {"input": "(c - input_mean) / input_std, arrays in weights.npz",
                              "output_mean": self.output_mean, "output_std": self.output_std},
            "output_transform": "cost = exp(network * output_std + output_mean)",
        })
        meta[DIGEST] = model_digest(meta, data)
        write_files([(folder / WEIGHTS, data), (folder / META, json.dumps(meta, indent=2, allow_nan=False) + "\n")])
        self.meta = meta
        return folder

    @classmethod
    def load(cls, folder, allow_unstamped: bool = False) -> "TrackingCostModel":
        """Load a model folder, verifying its format, its digests and its fields (module doc).
        ``allow_unstamped``: accept a model.json without ``model_sha256`` (written before it existed;
        the weights' sha256 is still checked), so that it can be saved again with one."""
        folder = Path(folder)
        where = f"model folder {str(folder)!r}"
        if not os.path.lexists(folder / META):
            raise InputError(f"{str(folder)!r} is not a model folder ({META} not found)")
        meta = parse_json(read_bytes(folder / META, "model"), folder / META, "model")
        if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
            raise InputError(f"{folder / META} is not a {MODEL_FORMAT} file")
        if meta.get("weights_file", WEIGHTS) != WEIGHTS:
            raise InputError(f"{where}: weights_file must be {WEIGHTS!r} in the model's own folder")
        path = folder / WEIGHTS
        data = read_bytes(path, "model weights", MAX_WEIGHTS_BYTES)
        if hashlib.sha256(data).hexdigest() != meta.get("weights_sha256"):
            raise InputError(f"model weights {path} do not match the sha256 in {META} (modified or corrupt)")
        if DIGEST not in meta and not allow_unstamped:
            raise InputError(f"{where} has no {DIGEST} (written by an older dragaware): load and save it again "
                             "with TrackingCostModel.save after checking it, or retrain it")
        if DIGEST in meta and model_digest(meta, data) != meta[DIGEST]:
            raise InputError(f"{where}: {META} does not match its {DIGEST} (edited or corrupt)")
        try:
            with np.load(_io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            sizes = meta["layer_sizes"]
            n_layers = len(sizes) - 1
            weights = [(arrays[f"W{k}"].astype(np.float64), arrays[f"b{k}"].astype(np.float64)) for k in range(n_layers)]
            norm = meta["normalisation"]
            model = cls(weights, arrays["input_mean"].astype(np.float64), arrays["input_std"].astype(np.float64),
                        float(norm["output_mean"]), float(norm["output_std"]), meta["activation"], meta)
        except (KeyError, ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"{where} is malformed: {type(exc).__name__} {exc}") from None
        problem = model._schema_problem(sizes)
        if problem:
            raise InputError(f"{where} is malformed: {problem}")
        return model

    def _schema_problem(self, sizes) -> str:
        """What is wrong with the loaded fields, or an empty string."""
        if self.activation not in ACTIVATIONS:
            return f"unknown activation {self.activation!r}"
        if not (isinstance(sizes, list) and len(sizes) >= 2 and all(isinstance(n, int) and n >= 1 for n in sizes)
                and sizes[-1] == 1):
            return "layer_sizes must be positive integers ending in 1"
        for k, (W, b) in enumerate(self.weights):
            if W.shape != (sizes[k + 1], sizes[k]) or b.shape != (sizes[k + 1],):
                return f"layer {k} has shape {W.shape} / {b.shape}, not {(sizes[k + 1], sizes[k])} as layer_sizes says"
        if self.input_mean.shape != (sizes[0],) or self.input_std.shape != (sizes[0],):
            return f"input_mean and input_std must have {sizes[0]} entries"
        arrays = [self.input_mean, self.input_std, *(a for layer in self.weights for a in layer)]
        if not all(np.isfinite(a).all() for a in arrays):
            return "the weights or the input normalisation hold a non-finite number"
        if not (self.input_std > 0).all():
            return "input_std must be positive"
        if not (np.isfinite(self.output_std) and self.output_std > 0 and np.isfinite(self.output_mean)
                and abs(self.output_mean) <= MAX_LOG_COST):
            return f"output_std must be positive and output_mean within {MAX_LOG_COST:g} (a log cost)"
        rho = self.meta.get("rho_bar")
        if not is_number(rho) or not (np.isfinite(rho) and rho >= 0):  # a JSON value: int or float
            return "rho_bar must be a finite non-negative number"
        return ""


def model_digest(meta: dict, weights: bytes) -> str:
    """sha256 over model.json's fields (all but this digest and ``path``, canonical JSON) and the
    weights file's bytes: an edit to either is caught at load."""
    fields = {k: v for k, v in meta.items() if k not in (DIGEST, "path")}
    text = json.dumps(fields, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode() + b"\0" + weights).hexdigest()


def _npz_bytes(arrays: dict) -> bytes:
    """An uncompressed .npz with fixed entry timestamps, so equal weights give equal bytes."""
    buf = _io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            entry = _io.BytesIO()
            np.save(entry, np.ascontiguousarray(arrays[name], dtype=np.float64), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, entry.getvalue())
    return buf.getvalue()

