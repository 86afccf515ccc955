"""The learned tracking penalty g(c): an MLP on standardised spline coefficients that predicts log cost.

    z_0 = (c - mean) / std                         c: decision vector (4 m (n+1),), ordered as Plan.vector()
    z_k = act(W_k z_{k-1} + b_k), k < L            act: relu | softplus | tanh
    y   = W_L z_{L-1} + b_L                        standardised log cost
    g(c) = exp(y * out_std + out_mean)             predicted cost(rho_bar)

The paper's network is 96 -> 100 -> 100 -> 20 -> 1 with ReLU. A model folder holds ``weights.npz``
(plain arrays, read with ``allow_pickle=False``) and ``model.json`` (everything needed to use the
model safely, with the sha256 of the weights file). Loading verifies format and hash; a model is
used only for the problem it was trained on (:meth:`TrackingCostModel.check_fits`).

This module needs only NumPy: ``predict`` runs the network in float64 NumPy, ``to_casadi`` builds
it as a CasADi graph (:mod:`dragaware.learned.to_casadi`); training uses torch
(:mod:`dragaware.learned.training`).
"""

from __future__ import annotations

import hashlib
import io as _io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import write_json

MODEL_FORMAT = "dragaware.model/1"
ACTIVATIONS = ("relu", "softplus", "tanh")
SOFTPLUS_THRESHOLD = 20.0  # as torch.nn.Softplus: linear above it
WEIGHTS = "weights.npz"
META = "model.json"


def activation_numpy(name: str, z: np.ndarray) -> np.ndarray:
    if name == "relu":
        return np.maximum(z, 0.0)
    if name == "softplus":
        return np.where(z > SOFTPLUS_THRESHOLD, z, np.log1p(np.exp(np.minimum(z, SOFTPLUS_THRESHOLD))))
    if name == "tanh":
        return np.tanh(z)
    raise ValueError(f"unknown activation {name!r}; use one of {', '.join(ACTIVATIONS)}")


def activation_derivative(name: str, z: np.ndarray) -> np.ndarray:
    """d act / dz, with the convention of torch and CasADi at the kinks (relu'(0) = 0)."""
    if name == "relu":
        return (z > 0).astype(np.float64)
    if name == "softplus":
        return np.where(z > SOFTPLUS_THRESHOLD, 1.0, 1.0 / (1.0 + np.exp(-np.minimum(z, SOFTPLUS_THRESHOLD))))
    if name == "tanh":
        return 1.0 - np.tanh(z) ** 2
    raise ValueError(f"unknown activation {name!r}")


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

    def predict_log(self, C) -> np.ndarray:
        """Predicted log cost (n,) for decision vectors C (n, n_inputs)."""
        C = self._inputs(C)
        z = (C - self.input_mean) / self.input_std
        for W, b in self.weights[:-1]:
            z = activation_numpy(self.activation, z @ W.T + b)
        W, b = self.weights[-1]
        return (z @ W.T + b)[:, 0] * self.output_std + self.output_mean

    def predict(self, C) -> np.ndarray:
        """Predicted cost(rho_bar) (n,) for decision vectors C (n, 4 m (n+1)) ordered as Plan.vector()."""
        return np.exp(self.predict_log(C))

    def value(self, C) -> np.ndarray:
        """Same as :meth:`predict` (the name the planners look for)."""
        return self.predict(C)

    def value_and_grad(self, C) -> tuple[np.ndarray, np.ndarray]:
        """Predicted cost (n,) and its gradient with respect to C (n, n_inputs), by backpropagation."""
        C = self._inputs(C)
        z = (C - self.input_mean) / self.input_std
        pre = []
        for W, b in self.weights[:-1]:
            a = z @ W.T + b
            pre.append(a)
            z = activation_numpy(self.activation, a)
        W, b = self.weights[-1]
        cost = np.exp((z @ W.T + b)[:, 0] * self.output_std + self.output_mean)
        delta = np.broadcast_to(W, (len(C), W.shape[1])) * (cost * self.output_std)[:, None]
        for (W, _), a in zip(reversed(self.weights[:-1]), reversed(pre)):
            delta = (delta * activation_derivative(self.activation, a)) @ W
        return cost, delta / self.input_std

    def _inputs(self, C) -> np.ndarray:
        C = np.atleast_2d(np.asarray(C, dtype=np.float64))
        if C.ndim != 2 or C.shape[1] != self.n_inputs:
            raise InputError(f"the model takes decision vectors of length {self.n_inputs}, got shape {C.shape}")
        if not np.isfinite(C).all():
            raise InputError("decision vectors contain a non-finite number")
        return C

    def to_casadi(self, kind: str = "mx", smoothing: float | None = None):
        """``casadi.Function``: decision vector (n_inputs, 1) -> predicted cost (1, 1); see to_casadi.py
        (``smoothing``: beta of the softplus that replaces ReLU, or None for the network as trained)."""
        from .to_casadi import model_function

        return model_function(self, kind, smoothing)

    def check_fits(self, segments: int, degree: int, vehicle: str | None = None, controller: str | None = None) -> None:
        """Refuse (InputError) a request this model was not trained for."""
        m = self.meta
        problems = []
        if m.get("segments") != segments:
            problems.append(f"{m.get('segments')} segments, not {segments}")
        if m.get("degree") != degree:
            problems.append(f"degree {m.get('degree')}, not {degree}")
        if vehicle is not None and m.get("vehicle", {}).get("name") != vehicle:
            problems.append(f"vehicle {m.get('vehicle', {}).get('name')!r}, not {vehicle!r}")
        if controller is not None and m.get("controller") != controller:
            problems.append(f"controller {m.get('controller')!r}, not {controller!r}")
        if problems:
            raise InputError("the model does not fit this problem: it was trained for " + "; ".join(problems))

    # -- files -------------------------------------------------------------------------------------

    def save(self, folder) -> Path:
        """Write weights.npz and model.json into folder (each atomically)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {"input_mean": self.input_mean, "input_std": self.input_std}
        for k, (W, b) in enumerate(self.weights):
            arrays[f"W{k}"], arrays[f"b{k}"] = W, b
        data = _npz_bytes(arrays)
        tmp = folder / f".{WEIGHTS}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, folder / WEIGHTS)
        meta = dict(self.meta)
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
        write_json(folder / META, meta)
        self.meta = meta
        return folder

    @classmethod
    def load(cls, folder) -> "TrackingCostModel":
        """Load a model folder, verifying its format and the sha256 of its weights."""
        folder = Path(folder)
        try:
            meta = json.loads((folder / META).read_text())
        except FileNotFoundError:
            raise InputError(f"{str(folder)!r} is not a model folder ({META} not found)") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"cannot read {folder / META}: {exc}") from None
        if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
            raise InputError(f"{folder / META} is not a {MODEL_FORMAT} file")
        path = folder / meta.get("weights_file", WEIGHTS)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(f"cannot read model weights {path}: {exc}") from None
        if hashlib.sha256(data).hexdigest() != meta.get("weights_sha256"):
            raise InputError(f"model weights {path} do not match the sha256 in {META} (modified or corrupt)")
        try:
            with np.load(_io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            n_layers = len(meta["layer_sizes"]) - 1
            weights = [(arrays[f"W{k}"].astype(np.float64), arrays[f"b{k}"].astype(np.float64)) for k in range(n_layers)]
            norm = meta["normalisation"]
            model = cls(weights, arrays["input_mean"], arrays["input_std"], float(norm["output_mean"]),
                        float(norm["output_std"]), meta["activation"], meta)
        except (KeyError, ValueError, TypeError) as exc:
            raise InputError(f"model folder {str(folder)!r} is malformed: {exc}") from None
        if model.activation not in ACTIVATIONS:
            raise InputError(f"model folder {str(folder)!r} uses an unknown activation {model.activation!r}")
        return model


def _npz_bytes(arrays: dict) -> bytes:
    """An uncompressed .npz with fixed entry timestamps, so equal weights give equal bytes."""
    import zipfile

    buf = _io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            entry = _io.BytesIO()
            np.save(entry, np.ascontiguousarray(arrays[name], dtype=np.float64), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, entry.getvalue())
    return buf.getvalue()

