"""Training the tracking-cost network in PyTorch, as the paper trained it (in Flax), and our variant.

Defaults are the paper's: MLP 96 -> 100 -> 100 -> 20 -> 1 with ReLU, SGD with momentum 0.9,
learning rate 1e-3, batch 256, 1000 epochs, 80/20 train/validation split drawn from the seed. The
target is the standardised log cost (labels span orders of magnitude); the loss is mean squared
error. Everything runs in float64 on one CPU thread with torch's deterministic algorithms, so the
same dataset, seed and settings give the same weights.

:data:`PLANNER_AWARE_TRAINING` is ours (chosen by measurement, see the README): inputs relative to
the first keyframe (the tracking cost does not depend on where in space a flight happens), a wider
network (256, 256, 64), Adam with a cosine learning-rate decay, the weights of the epoch with the
lowest validation loss kept, and the labels' gradients fitted beside their values
(``gradient_weight``; a dataset collected with ``gradients``): the planners follow the network's
gradient along the null space of A c = b, which values alone leave to extrapolation. The gradient
term is the mean squared error of d(standardised log cost)/dz along the planning problem's
null-space basis N (c = c_flight + N z), over the mean square of the targets; the targets are
clipped at their 99th percentile per direction and crashed flights left out of it.

The input map and the standardisation are folded into the first layer when training ends, so the
model file, ``predict`` and ``to_casadi()`` are those of any model.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError
from .dataset import Dataset
from .activations import ACTIVATIONS, get_activation
from .model import TrackingCostModel

MAX_WIDTH, MAX_DEPTH, MAX_EPOCHS = 4096, 16, 100_000
MIN_STD = 1e-12  # inputs with a smaller spread (constant coefficients) are only centred


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (the paper's by default)."""

    hidden: tuple[int, ...] = (100, 100, 20)
    activation: str = "relu"
    epochs: int = 1000
    batch_size: int = 256
    learning_rate: float = 1e-3
    momentum: float = 0.9
    validation_fraction: float = 0.2
    seed: int = 0
    input_map: str = "coefficients"  # or "relative": positions relative to the first keyframe
    optimizer: str = "sgd"  # or "adam" (with a cosine decay of the learning rate to 0)
    keep_best: bool = False  # keep the weights of the epoch with the lowest validation loss
    gradient_weight: float = 0.0  # > 0: also fit the labels' null-space gradients (a dataset collected with them)

    def __post_init__(self):
        if self.activation not in ACTIVATIONS:
            raise InputError(f"unknown activation {self.activation!r}; use one of {', '.join(ACTIVATIONS)}")
        if self.input_map not in INPUT_MAPS:
            raise InputError(f"unknown input map {self.input_map!r}; use one of {', '.join(INPUT_MAPS)}")
        if self.optimizer not in ("sgd", "adam"):
            raise InputError(f"unknown optimizer {self.optimizer!r}; use sgd or adam")
        if self.epochs < 1 or self.batch_size < 1 or not self.hidden or min(self.hidden) < 1:
            raise InputError("epochs, batch size and hidden layer sizes must be positive")
        if max(self.hidden) > MAX_WIDTH or len(self.hidden) > MAX_DEPTH or self.epochs > MAX_EPOCHS:
            raise InputError(f"at most {MAX_DEPTH} hidden layers of at most {MAX_WIDTH} units and {MAX_EPOCHS} epochs are trained")
        if not 0 < self.validation_fraction < 1:
            raise InputError("the validation fraction must lie strictly between 0 and 1")
        if not (np.isfinite(self.gradient_weight) and self.gradient_weight >= 0):
            raise InputError("the gradient weight must be a finite non-negative number")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["optimizer"] = "SGD with momentum" if self.optimizer == "sgd" else "Adam, cosine learning-rate decay"
        d["loss"] = "mean squared error of standardised log cost"
        if self.gradient_weight > 0:
            d["loss"] += (" + gradient_weight * mean squared error of its derivatives along the null-space basis of "
                          "A c = b, over their mean square (derivatives clipped at their 99th percentile per direction)")
        else:
            del d["gradient_weight"]  # models trained without it keep the metadata they always had
        return d


INPUT_MAPS = ("coefficients", "relative")


def input_map_matrix(name: str, segments: int, degree: int) -> np.ndarray:
    """T (n_c, n_c) with network input T c: the identity, or (``relative``) the constant terms of x, y
    and z in every segment minus the first keyframe's (the first segment's own constant terms
    become 0)."""
    nc = degree + 1
    T = np.eye(4 * segments * nc)
    if name == "relative":
        for v in range(3):
            first = v * segments * nc  # (variable v, segment 0, power 0)
            for i in range(segments):
                T[first + i * nc, first] -= 1.0
    return T


PLANNER_AWARE_TRAINING = dict(input_map="relative", optimizer="adam", keep_best=True, epochs=100, hidden=(256, 256, 64),
                              gradient_weight=1.0)


def null_space_targets(dataset: Dataset, rho_bar: float, T: np.ndarray, std: np.ndarray, y_std: float, chunk: int = 5000):
    """(M, G): per flight, M (n, n_c, n_free) the derivative of the standardised network input along
    the planning problem's null-space basis N (x = (T c - mean) / std, c = c_flight + N z), and G
    (n, n_free) the standardised log label's derivative along it, (N' grad cost) / (cost y_std)."""
    from ..planners.problem import planning_problem

    kf, d = dataset.keyframes, dataset.durations
    grad = dataset.cost_gradient(rho_bar) / dataset.cost(rho_bar)[:, None] / y_std
    M, G = [], []
    for s in range(0, len(dataset), chunk):
        N = planning_problem(kf[s:s + chunk, :, :3], kf[s:s + chunk, :, 3], d[s:s + chunk]).N
        M.append(np.einsum("i,ij,bjk->bik", 1.0 / std, T, N))
        G.append(np.einsum("bi,bik->bk", grad[s:s + chunk], N))
    return np.concatenate(M), np.concatenate(G)


def _network(torch, sizes, activation):
    act = getattr(torch.nn, get_activation(activation).torch_module)
    layers = []
    for k in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[k], sizes[k + 1]))
        if k < len(sizes) - 2:
            layers.append(act())
    return torch.nn.Sequential(*layers).double()


def train(dataset: Dataset, rho_bar: float, config: TrainConfig = TrainConfig(), progress: bool = True,
          loss_plot: str | None = None) -> TrackingCostModel:
    """Fit log cost(rho_bar) of a dataset; returns the model with its metrics in ``meta``."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is in the 'learn' extra
        raise InputError("training needs torch: pip install 'dragaware[learn]' -c constraints.txt") from None

    labels = dataset.cost(rho_bar)
    if not (np.isfinite(labels).all() and (labels > 0).all()):
        bad = int((~(np.isfinite(labels) & (labels > 0))).sum())
        raise InputError(f"{bad} of the dataset's {len(labels)} labels for rho_bar {rho_bar:g} are not finite positive "
                         "numbers (their log is fitted); the dataset is corrupt or was not written by dragaware collect")
    y_all = np.log(labels)
    cfg = dataset.configuration
    T = input_map_matrix(config.input_map, cfg["segments"], cfg["degree"])
    C_all = dataset.vectors
    X_all = C_all if config.input_map == "coefficients" else C_all @ T.T
    n = len(y_all)
    if n < 10:
        raise InputError(f"the dataset has {n} flights; training needs at least 10")
    rng = np.random.default_rng(config.seed)
    perm = rng.permutation(n)
    n_val = max(1, int(round(config.validation_fraction * n)))
    val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
    mean = X_all[train_idx].mean(axis=0)
    std = X_all[train_idx].std(axis=0)
    std = np.where(std < MIN_STD, 1.0, std)
    y_mean, y_std = float(y_all[train_idx].mean()), float(y_all[train_idx].std()) or 1.0

    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(config.seed)
        sizes = [X_all.shape[1], *config.hidden, 1]
        net = _network(torch, sizes, config.activation)
        X = torch.from_numpy((X_all - mean) / std)
        Y = torch.from_numpy((y_all - y_mean) / y_std)[:, None]
        tr, va = torch.from_numpy(train_idx), torch.from_numpy(val_idx)
        lam = config.gradient_weight
        if lam > 0:
            M_all, G_all = null_space_targets(dataset, rho_bar, T, std, y_std)
            fit = ~dataset.crashed  # the crash rule's gradient says little about a flyable reference
            clip = np.quantile(np.abs(G_all[train_idx][fit[train_idx]]), 0.99, axis=0)
            G_all = np.clip(G_all, -clip, clip)
            g_scale = float(np.mean(G_all[train_idx][fit[train_idx]] ** 2)) or 1.0
            Mt, Gt, fit_t = torch.from_numpy(M_all), torch.from_numpy(G_all), torch.from_numpy(fit.astype(float))[:, None]

        def losses(idx, create_graph):
            """(value loss, gradient loss) on the flights idx."""
            x = X[idx].clone().requires_grad_(lam > 0)
            out = net(x)
            value_loss = torch.nn.functional.mse_loss(out, Y[idx])
            if lam == 0:
                return value_loss, torch.zeros(())
            gx = torch.autograd.grad(out.sum(), x, create_graph=create_graph)[0]
            dz = torch.einsum("bi,bik->bk", gx, Mt[idx])
            return value_loss, (((dz - Gt[idx]) ** 2) * fit_t[idx]).mean() / g_scale
        if config.optimizer == "sgd":
            opt = torch.optim.SGD(net.parameters(), lr=config.learning_rate, momentum=config.momentum)
            schedule = None
        else:
            opt = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
            schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, config.epochs)
        best_val, best_state, best_epoch = np.inf, None, -1
        gen = torch.Generator().manual_seed(config.seed)
        history = {"train_loss": [], "validation_loss": []}
        epochs = range(config.epochs)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = epochs = tqdm(epochs, desc=f"training rho_bar={rho_bar:g}", unit="epoch", dynamic_ncols=True)
        t0 = time.perf_counter()
        for _ in epochs:
            order = tr[torch.randperm(len(tr), generator=gen)]
            net.train()
            total = 0.0
            for s in range(0, len(order), config.batch_size):
                idx = order[s:s + config.batch_size]
                opt.zero_grad(set_to_none=True)
                value_loss, gradient_loss = losses(idx, True)
                loss = value_loss + lam * gradient_loss
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            if schedule is not None:
                schedule.step()
            value_loss, gradient_loss = losses(va, False)
            val = float(value_loss.detach()) + lam * float(gradient_loss.detach())
            if lam > 0:
                history.setdefault("validation_value_loss", []).append(float(value_loss.detach()))
                history.setdefault("validation_gradient_loss", []).append(float(gradient_loss.detach()))
            if not np.isfinite(total) or not np.isfinite(val):
                raise InputError("training diverged (non-finite loss); lower the learning rate")
            if config.keep_best and val < best_val:
                best_val, best_epoch = val, len(history["validation_loss"])
                best_state = {k: t.detach().clone() for k, t in net.state_dict().items()}
            history["train_loss"].append(total / len(order))
            history["validation_loss"].append(val)
            if bar is not None:
                bar.set_postfix(train=f"{history['train_loss'][-1]:.4f}", val=f"{val:.4f}")
        elapsed = time.perf_counter() - t0
        if best_state is not None:
            net.load_state_dict(best_state)
        linears = [m for m in net if isinstance(m, torch.nn.Linear)]
        weights = [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) for m in linears]
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)

    if config.input_map != "coefficients":  # fold T and the standardisation into the first layer
        W0, b0 = weights[0]
        weights[0] = ((W0 / std) @ T, b0 - (W0 / std) @ mean)
        mean, std = np.zeros(len(mean)), np.ones(len(std))
    model = TrackingCostModel(weights, mean, std, y_mean, y_std, config.activation)
    pred_val = model.predict_log(C_all[val_idx])
    resid = pred_val - y_all[val_idx]
    model.meta = {
        "rho_bar": float(rho_bar),
        "closed_loop": cfg["closed_loop"],
        "closed_loop_digest": cfg["closed_loop_digest"],
        "segments": cfg["segments"],
        "degree": cfg["degree"],
        "time_allocation": {"rule": "duration_i = |w_{i+1} - w_i| / v_avg", "v_avg": cfg["sampler"]["v_avg"]},
        "motor_noise": cfg["motor_noise"],
        "dataset": {"sha256": dataset.sha256, "flights": n, "seed": cfg["seed"], "sampler": cfg["sampler"],
                    **({"uncertainty": cfg["uncertainty"]["name"]} if "uncertainty" in cfg else {})},
        "training": config.to_dict() | {"train_flights": len(train_idx), "validation_flights": len(val_idx),
                                        "seconds": elapsed, "torch": torch.__version__},
        "input_map": {"coefficients": "the decision vector c",
                      "relative": "c with the positions relative to the first keyframe, folded into the first layer"}[config.input_map],
        "metrics": {
            "kept_epoch": best_epoch if config.keep_best else len(history["validation_loss"]) - 1,
            "final_train_loss": history["train_loss"][-1],
            "final_validation_loss": history["validation_loss"][-1],
            "validation_rmse_log_cost": float(np.sqrt(np.mean(resid**2))),
            "validation_r2_log_cost": float(1 - np.sum(resid**2) / np.sum((y_all[val_idx] - y_all[val_idx].mean()) ** 2)),
            "history": history,
        },
    }
    if loss_plot:
        plot_losses(history, loss_plot, f"rho_bar = {rho_bar:g}", best_epoch if config.keep_best else None)
    return model


def plot_losses(history: dict, path, title: str = "", kept_epoch: int | None = None) -> None:
    """The training and validation losses per epoch (and, where gradients were fitted, the
    validation loss's two terms), with the kept epoch marked."""
    # a Figure of its own, not pyplot's: a library call must not switch the caller's backend (in a
    # notebook that would hide every later figure)
    from matplotlib.figure import Figure

    from .. import plotstyle
    from ..io import save_figure

    with plotstyle.context():  # the caller's matplotlib settings stay as they were
        both = "validation_gradient_loss" in history
        fig = Figure(figsize=(plotstyle.WIDTH_IN, 4.2))
        ax = fig.subplots()
        ax.semilogy(history["train_loss"], color=plotstyle.series(0), label="train (total)")
        ax.semilogy(history["validation_loss"], color=plotstyle.series(1), label="validation (total)")
        if both:
            ax.semilogy(history["validation_value_loss"], ls=":", color=plotstyle.series(1), label="validation: values")
            ax.semilogy(history["validation_gradient_loss"], ls="--", color=plotstyle.series(1), label="validation: gradients")
        if kept_epoch is not None:
            ax.axvline(kept_epoch, color=plotstyle.REFERENCE_LINE, ls="--", lw=0.8, label=f"kept: epoch {kept_epoch}")
        ax.set_xlabel("epoch")
        ax.set_ylabel("value MSE + w x gradient MSE" if both else "MSE of standardised log cost")
        ax.set_title(title + ("\n(values: MSE of standardised log cost; gradients: relative MSE along null(A))" if both else ""))
        ax.legend()
        save_figure(fig, path, dpi=110, bbox_inches="tight")
