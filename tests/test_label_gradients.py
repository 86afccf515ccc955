"""Datasets with the labels' null-space gradients, and training that fits them: the recorded
gradients against central differences of the simulator's own labels, their invariances, and the
fit against a network trained on values alone."""

import numpy as np
import pytest

from dragaware import planners as pl
from dragaware import spline
from dragaware.cli import main
from dragaware.errors import InputError
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.references import ReferenceRecipe
from dragaware.learned.training import TrainConfig, train
from dragaware.sim.rollout import SUMMARY_ONLY, rollout

RECIPE = ReferenceRecipe(perturbed=0.5)  # no exact solves: quick


def _config(n, shard_size, seed=21):
    return CollectConfig(n=n, seed=seed, shard_size=shard_size, motor_noise=0.0, references=RECIPE, gradients=True)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return collect(_config(240, 120), tmp_path_factory.mktemp("grad") / "d", progress=False)


def test_recorded_gradients_are_central_differences_of_the_labels(dataset):
    ds, h = dataset, 1e-6
    calm = np.flatnonzero((ds.saturated_fraction == 0) & ~ds.crashed)[:4]  # away from the rotor-clipping kinks
    assert len(calm) == 4
    problem = pl.planning_problem(ds.keyframes[calm, :, :3], ds.keyframes[calm, :, 3], ds.durations[calm])
    rng = np.random.default_rng(0)
    z = rng.standard_normal((len(calm), problem.N.shape[2]))
    v = np.einsum("bij,bj->bi", problem.N, z)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    C = np.concatenate([ds.vectors[calm] + h * v, ds.vectors[calm] - h * v])
    d = np.concatenate([ds.durations[calm]] * 2)
    labels = rollout(spline.vector_to_coefficients(C, d.shape[1]), d, None, None, ds.rho_bars, SUMMARY_ONLY).labels
    fd = (labels[:len(calm)] - labels[len(calm):]) / (2 * h)  # (flights, rho_bars)
    recorded = np.einsum("bki,bi->bk", ds.gradients[calm], v)
    np.testing.assert_allclose(recorded, fd, rtol=2e-4, atol=1e-7 * np.abs(fd).max())


def test_recorded_gradients_lie_in_the_null_space_and_are_affine_in_rho_bar(dataset):
    ds = dataset
    A, _ = spline.constraint_system(ds.keyframes[:, :, :3], ds.keyframes[:, :, 3], ds.durations, 7)
    g = ds.gradients
    moved = np.abs(np.einsum("bij,bkj->bki", A, g)).max()
    assert moved <= 1e-9 * np.abs(g).max()  # projected: no component that would leave A c = b
    r = np.asarray(ds.rho_bars)
    slope = (g[:, -1] - g[:, 0]) / (r[-1] - r[0])
    np.testing.assert_allclose(g, g[:, :1] + (r - r[0])[None, :, None] * slope[:, None], rtol=0, atol=1e-9 * np.abs(g).max())
    np.testing.assert_array_equal(ds.cost_gradient(0.5), g[:, list(ds.rho_bars).index(0.5)])


def test_gradients_do_not_depend_on_the_shard_size(dataset, tmp_path):
    other = collect(_config(240, 80), tmp_path / "d", progress=False)
    np.testing.assert_array_equal(other.gradients, dataset.gradients)
    assert "gradients" in other.manifest["configuration"]
    assert "gradients" not in CollectConfig(n=10).to_dict()  # datasets without them keep their manifest


def test_gradients_of_noisy_flights_are_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="noiseless"):
        CollectConfig(n=10, gradients=True)  # the preset's motor noise
    assert main(["collect", "--n", "10", "--gradients", "--out", str(tmp_path / "d")]) == 2
    assert "motor noise 0" in capsys.readouterr().err
    assert main(["collect", "--n", "4", "--gradients", "--motor-noise", "0", "--out", str(tmp_path / "e"), "--quiet"]) == 0


def _gradient_agreement(model, ds, rho_bar):
    """Median over flights of the cosine between the model's and the truth's d log cost / dz, z along
    the null-space basis."""
    problem = pl.planning_problem(ds.keyframes[:, :, :3], ds.keyframes[:, :, 3], ds.durations)
    value, grad = model.value_and_grad(ds.vectors)
    net = np.einsum("bi,bik->bk", grad / value[:, None], problem.N)
    true = np.einsum("bi,bik->bk", ds.cost_gradient(rho_bar) / ds.cost(rho_bar)[:, None], problem.N)
    cos = np.sum(net * true, axis=1) / np.linalg.norm(net, axis=1) / np.linalg.norm(true, axis=1)
    return float(np.median(cos))


def test_fitting_gradients_lowers_the_gradient_error(dataset):
    common = dict(hidden=(64, 64), epochs=40, batch_size=32, optimizer="adam", input_map="relative")
    values_only = train(dataset, 0.1, TrainConfig(**common), progress=False)
    both = train(dataset, 0.1, TrainConfig(**common, gradient_weight=1.0), progress=False)
    history = both.meta["metrics"]["history"]
    assert len(history["validation_gradient_loss"]) == 40 and "validation_gradient_loss" not in values_only.meta["metrics"]["history"]
    assert both.meta["training"]["gradient_weight"] == 1.0 and "gradient_weight" not in values_only.meta["training"]
    a_values, a_both = _gradient_agreement(values_only, dataset, 0.1), _gradient_agreement(both, dataset, 0.1)
    assert a_both > a_values + 0.15, (a_both, a_values)  # measured here: 0.69 against 0.38


def test_gradient_weight_needs_a_dataset_with_gradients(tmp_path):
    plain = collect(CollectConfig(n=30, seed=3, shard_size=30, motor_noise=0.0), tmp_path / "d", progress=False)
    assert plain.gradients is None
    with pytest.raises(InputError, match="no gradients"):
        train(plain, 0.0, TrainConfig(epochs=1, gradient_weight=1.0), progress=False)
    with pytest.raises(InputError, match="gradient weight"):
        TrainConfig(gradient_weight=-1.0)
