"""The learned penalty: torch training, safe model files, the exact CasADi graph."""

import io
import json
import pickle
import zipfile

import casadi as ca
import numpy as np
import pytest
import torch

import dragaware as da
from dragaware.cli import main
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.model import TrackingCostModel
from dragaware.learned.training import TrainConfig, train


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    return collect(CollectConfig(n=600, seed=4, shard_size=300), tmp_path_factory.mktemp("ds") / "d", progress=False)


@pytest.fixture(scope="module", params=["relu", "softplus"])
def small_model(request, small_dataset, tmp_path_factory):
    model = train(small_dataset, 0.1, TrainConfig(epochs=4, activation=request.param), progress=False)
    folder = tmp_path_factory.mktemp("model") / "m"
    model.save(folder)
    return TrackingCostModel.load(folder), folder


def _torch_cost(model, C, smoothing=None):
    """The model rebuilt as a torch network from its stored weights: the oracle for the CasADi graph
    (smoothing: ReLU replaced by torch's softplus with that beta)."""
    act = {"relu": torch.nn.ReLU() if smoothing is None else torch.nn.Softplus(beta=smoothing),
           "softplus": torch.nn.Softplus(), "tanh": torch.nn.Tanh()}[model.activation]
    z = (torch.from_numpy(C) - torch.from_numpy(model.input_mean)) / torch.from_numpy(model.input_std)
    for k, (W, b) in enumerate(model.weights):
        z = torch.nn.functional.linear(z, torch.from_numpy(W), torch.from_numpy(b))
        if k < len(model.weights) - 1:
            z = act(z)
    return torch.exp(z[:, 0] * model.output_std + model.output_mean).numpy()


def test_casadi_graph_equals_torch(small_model, small_dataset):
    model, _ = small_model
    rng = np.random.default_rng(0)
    random_inputs = model.input_mean + model.input_std * rng.normal(size=(1000, model.n_inputs))
    for C in (random_inputs, small_dataset.vectors[:1000]):
        expect = _torch_cost(model, C)
        for kind in ("mx", "sx"):
            got = np.array(model.to_casadi(kind).map(len(C))(C.T)).ravel()
            np.testing.assert_allclose(got, expect, rtol=1e-12)
        np.testing.assert_allclose(model.predict(C), expect, rtol=1e-12)


@pytest.mark.parametrize("beta", [20.0, 100.0])
def test_smoothed_relu_graph_equals_torch_softplus(small_model, small_dataset, beta):
    model, _ = small_model
    if model.activation != "relu":
        with pytest.raises(ValueError, match="smoothing"):
            model.to_casadi(smoothing=-1.0)
        return
    C = small_dataset.vectors[:500]
    got = np.array(model.to_casadi(smoothing=beta).map(len(C))(C.T)).ravel()
    np.testing.assert_allclose(got, _torch_cost(model, C, smoothing=beta), rtol=1e-9)
    # and it approaches the network as trained as beta grows
    gap = np.abs(np.log(got) - np.log(model.predict(C))).max()
    gap_sharper = np.abs(np.log(np.array(model.to_casadi(smoothing=10 * beta).map(len(C))(C.T)).ravel())
                         - np.log(model.predict(C))).max()
    assert gap_sharper < gap


def test_gradient_matches_finite_differences_and_hessian_is_finite(small_model, small_dataset):
    model, _ = small_model
    f = model.to_casadi("mx")
    c = ca.MX.sym("c", model.n_inputs)
    grad = ca.Function("g", [c], [ca.gradient(f(c), c)])
    hess = ca.Function("h", [c], [ca.hessian(f(c), c)[0]])
    worst = 0.0
    for x in small_dataset.vectors[:20]:
        g = np.array(grad(x)).ravel()
        h = 1e-6 * model.input_std
        fd = np.array([(float(f(x + h[i] * e)) - float(f(x - h[i] * e))) / (2 * h[i]) for i, e in enumerate(np.eye(len(x)))])
        worst = max(worst, np.abs(g - fd).max() / np.abs(g).max())
        H = np.array(hess(x))
        assert H.shape == (len(x), len(x)) and np.isfinite(H).all()
    assert worst <= 1e-6, worst


def test_model_files_are_not_pickles_and_tampering_is_refused(small_model, tmp_path):
    model, folder = small_model
    for p in folder.iterdir():
        data = p.read_bytes()
        assert not data.startswith(b"\x80"), p  # pickle protocol header
        if zipfile.is_zipfile(io.BytesIO(data)):
            names = zipfile.ZipFile(io.BytesIO(data)).namelist()
            assert all(n.endswith(".npy") for n in names) and not any("data.pkl" in n for n in names)
            with pytest.raises((pickle.UnpicklingError, ValueError, Exception)):
                torch.load(p, weights_only=True)
    meta = json.loads((folder / "model.json").read_text())
    for key in ("input_layout", "normalisation", "output_transform", "rho_bar", "closed_loop", "closed_loop_digest", "segments",
                "degree", "time_allocation", "dataset", "training", "metrics", "weights_sha256", "format"):
        assert key in meta, key
    assert len(meta["metrics"]["history"]["validation_loss"]) == 4
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.json").write_text((folder / "model.json").read_text())
    data = bytearray((folder / "weights.npz").read_bytes())
    data[-200] ^= 0xFF
    (bad / "weights.npz").write_bytes(bytes(data))
    with pytest.raises(da.InputError, match="sha256"):
        TrackingCostModel.load(bad)
    with pytest.raises(da.InputError, match="segments"):
        model.check_fits(segments=4, degree=7)
    model.check_fits(segments=3, degree=7)
    model.check_closed_loop(da.ClosedLoop("crazyflie-paper", "se3"))
    with pytest.raises(da.InputError, match="controller"):
        model.check_closed_loop(da.ClosedLoop(controller="se3-drag"))
    assert meta["closed_loop"]["controller"]["parameters"]["gains"]["kp_att"] == 544.0
    with pytest.raises(da.InputError, match="length 96"):
        model.predict(np.zeros((2, 128)))


def test_training_is_deterministic(small_dataset, tmp_path):
    a = train(small_dataset, 0.0, TrainConfig(epochs=2, seed=3), progress=False)
    b = train(small_dataset, 0.0, TrainConfig(epochs=2, seed=3), progress=False)
    a.save(tmp_path / "a")
    b.save(tmp_path / "b")
    assert (tmp_path / "a" / "weights.npz").read_bytes() == (tmp_path / "b" / "weights.npz").read_bytes()
    c = train(small_dataset, 0.0, TrainConfig(epochs=2, seed=4), progress=False)
    assert not np.array_equal(a.weights[0][0], c.weights[0][0])


def test_train_cli(small_dataset, tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["train", str(small_dataset.path), "--rho-bar", "0.5", "--epochs", "2", "--out", str(out), "--quiet"]) == 0
    assert {"model.json", "weights.npz", "loss.png"} <= {p.name for p in out.iterdir()}
    assert da.TrackingCostModel.load(out).rho_bar == 0.5
    capsys.readouterr()
    assert main(["train", str(small_dataset.path), "--rho-bar", "0.3", "--epochs", "2", "--out", str(tmp_path / "n"), "--quiet"]) == 2
    assert main(["train", str(tmp_path), "--rho-bar", "0", "--out", str(tmp_path / "n"), "--quiet"]) == 2
    assert main(["train", str(small_dataset.path), "--rho-bar", "0", "--out", str(out), "--quiet"]) == 2  # not empty
    errs = capsys.readouterr().err.strip().splitlines()
    assert len(errs) == 3 and all(e.startswith("error: ") for e in errs)
    assert not (tmp_path / "n").exists()
    nested = tmp_path / "models" / "rho_0.5"  # the folders a model goes in are made as needed
    assert main(["train", str(small_dataset.path), "--rho-bar", "0.5", "--epochs", "1", "--out", str(nested), "--quiet"]) == 0
    assert (nested / "model.json").is_file()
    assert main(["train", str(tmp_path), "--rho-bar", "0", "--out", str(tmp_path / "more" / "m"), "--quiet"]) == 2
    assert not (tmp_path / "more").exists()  # not for a command that fails on its inputs


def test_model_quality_experiment_runs(small_model, tmp_path):
    from dragaware.experiments.model_quality import model_quality

    model, folder = small_model
    res = model_quality(n=60, seed=77, out=tmp_path / "mq", models={0.1: folder}, workers=1)
    q = res["per_rho_bar"]["0.1"]
    assert res["test_flights"] == 60 and -1 <= q["spearman"] <= 1 and np.isfinite(q["r2_log_cost"])
    assert (tmp_path / "mq" / "scatter.png").exists()
@pytest.mark.parametrize("recipe", ["planner-aware", "paper"])
def test_bundled_models_load_and_fit_the_paper_problem(recipe):
    for r in (0, 0.1, 0.5, 1):
        model = da.TrackingCostModel.load(da.bundled_model(r, recipe))
        model.check_fits(segments=3, degree=7)
        model.check_closed_loop(da.ClosedLoop("crazyflie-paper", "se3"))
        assert model.closed_loop() == da.ClosedLoop()
        sizes = [96, 256, 256, 64, 1] if recipe == "planner-aware" else [96, 100, 100, 20, 1]  # ours; the paper's
        assert model.rho_bar == r and model.layer_sizes == sizes
        if recipe == "planner-aware":  # its default weight was chosen when it was built, from the candidates
            from dragaware.learned.bundle import WEIGHTS

            assert model.meta["default_weight"]["weight"] in WEIGHTS
            assert model.meta["training"]["gradient_weight"] == 1.0
    with pytest.raises(da.InputError):
        da.bundled_model(0.3, recipe)
    with pytest.raises(da.InputError, match="recipe"):
        da.bundled_model(0.0, "magic")


