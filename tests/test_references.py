"""Datasets where the planners look: perturbed and toward-exact references, their bytes, and a
network trained on them with relative inputs folded into its first layer."""

import numpy as np
import pytest

from dragaware import planners as pl
from dragaware import spline
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.references import KINDS, ReferenceRecipe, references
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.learned.training import TrainConfig, input_map_matrix, train
from dragaware.planners.verdict import true_objective
from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP

RECIPE = ReferenceRecipe(perturbed=0.4, toward_exact=0.3, exact_max_iter=15)


def _problem(seed, n):
    kf = [sample_keyframes(SamplerConfig(), seed, i) for i in range(n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    return pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))


def test_references_keep_the_keyframes_and_add_the_snap_they_say():
    prob = _problem(7100, 30)
    recipe = ReferenceRecipe(perturbed=0.5, toward_exact=0.25, snap_increase=(0.5, 0.5), exact_max_iter=10)
    C, kind = references(recipe, prob, 7100, range(30), PAPER_CLOSED_LOOP)
    assert set(kind) == {0, 1, 2}
    assert np.abs(np.einsum("bij,bj->bi", prob.A, C) - prob.b).max() <= 1e-9 * (np.abs(prob.b).max() + 1)
    np.testing.assert_array_equal(C[kind == 0], prob.c0[kind == 0])
    snap0, snap = prob.snap(prob.c0), prob.snap(C)
    np.testing.assert_allclose(snap[kind == 1], 1.5 * snap0[kind == 1], rtol=1e-9)
    toward = kind == 2  # on the way to plans with a lower true objective than min-snap's
    J0 = true_objective(prob.take(np.flatnonzero(toward)), prob.c0[toward], PAPER_CLOSED_LOOP, 0.0, 1e4)[0]
    assert (np.linalg.norm(C[toward] - prob.c0[toward], axis=1) > 0).all() and np.isfinite(J0).all()
    again, _ = references(recipe, prob.take(np.arange(5, 30)), 7100, range(5, 30), PAPER_CLOSED_LOOP)
    np.testing.assert_allclose(again[kind[5:] != 2], C[5:][kind[5:] != 2], rtol=0, atol=0)  # per flight, not per batch


def test_a_planner_aware_dataset_is_resumable_bytes_and_records_its_recipe(tmp_path):
    cfg = CollectConfig(n=24, seed=3, shard_size=8, motor_noise=0.0, references=RECIPE)
    one = collect(cfg, tmp_path / "a", progress=False)
    collect(cfg, tmp_path / "b", workers=2, progress=False)
    assert [p.read_bytes() for p in sorted((tmp_path / "a").glob("shard_*.npy"))] == \
        [p.read_bytes() for p in sorted((tmp_path / "b").glob("shard_*.npy"))]
    assert one.configuration["references"] == RECIPE.to_dict()
    kinds = np.concatenate([np.load(p)["reference"] for p in sorted((tmp_path / "a").glob("shard_*.npy"))])
    assert set(kinds) <= set(range(len(KINDS))) and len(set(kinds)) == 3
    paper = CollectConfig(n=4, seed=3)
    assert "references" not in paper.to_dict()  # the paper's manifests are as they were


def test_relative_inputs_are_folded_into_an_ordinary_model(tmp_path):
    cfg = CollectConfig(n=60, seed=4, shard_size=30, motor_noise=0.0, references=ReferenceRecipe(perturbed=0.5))
    data = collect(cfg, tmp_path / "d", progress=False)
    model = train(data, 0.0, TrainConfig(epochs=5, input_map="relative", optimizer="adam", keep_best=True), progress=False)
    C = data.vectors
    shifted = C.copy()
    m, nc = 3, 8
    for v, delta in zip(range(3), (3.0, -2.0, 0.5)):  # the same flights elsewhere in space
        shifted[:, [v * m * nc + i * nc for i in range(m)]] += delta
    np.testing.assert_allclose(model.predict(shifted), model.predict(C), rtol=1e-9)
    f = model.to_casadi()
    np.testing.assert_allclose([float(f(c)) for c in C[:5]], model.predict(C[:5]), rtol=1e-12)
    assert np.all(model.input_mean == 0) and np.all(model.input_std == 1)
    assert 0 <= model.meta["metrics"]["kept_epoch"] < 5
    T = input_map_matrix("relative", 3, 7)
    assert np.allclose(T @ shifted[0], T @ C[0])
    with pytest.raises(Exception, match="input map"):
        TrainConfig(input_map="polar")


def test_sphere_steps_are_uniform_in_length_and_stay_in_the_box():
    cfg = SamplerConfig.test_set(steps="sphere")
    pts = np.stack([sample_keyframes(cfg, 5, i)[0] for i in range(500)])
    gaps = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    assert gaps.min() >= 1.0 and gaps.max() <= 3.0 and np.abs(pts).max() <= 10.0
    assert abs(np.mean(gaps) - 2.0) < 0.1  # uniform length in [1, 3]: mean 2
    steps = np.diff(pts, axis=1).reshape(-1, 3) / gaps.reshape(-1, 1)
    assert np.abs(steps.mean(axis=0)).max() < 0.1  # directions uniform on the sphere
    assert "steps" not in SamplerConfig().to_dict() and SamplerConfig.test_set(steps="sphere").to_dict()["steps"] == "sphere"
    with pytest.raises(ValueError, match="step rule"):
        SamplerConfig(steps="grid")


def test_distribution_shift_experiment_runs(tmp_path):
    from dragaware.experiments import distribution_shift as exp

    rows, table = exp.run(n=2, seed=9, noise_seeds=1, workers=1, out=tmp_path, progress=False)
    assert len(rows) == 3 * 6 and {r["distribution"] for r in rows} == {"paper", "sphere", "wide"}
    assert all(r["max_ratio"] <= 1.0 for r in rows if r["method"].split()[0] in ("pgd", "ipopt"))  # verified
    for name in ("table.md", "rows.csv", "results.json", "ratios.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_distribution_shift_rechecks_a_high_noisy_ratio_on_fresh_streams(monkeypatch):
    from dragaware import planners as pl
    from dragaware.experiments import distribution_shift as exp
    from dragaware.experiments.toolkit import VEHICLE, fly

    monkeypatch.setattr(exp, "RECHECK_STREAMS", 3)
    pts = np.array([[[0.0, 0, 0], [1.5, 0, 0.2], [2.5, 1.0, 0.2]]] * 2)
    d = np.full((2, 2), 0.8)
    problem = pl.planning_problem(pts, np.zeros((2, 3)), d)
    C = problem.c0 + 0.1 * problem.N[:, :, 0]
    out, checked = exp.recheck(C, problem.c0, d, np.array([2.0, 0.9]), seed=4, first_stream=50)
    streams = np.arange(50, 53)
    mean = [fly(np.repeat(X[:1], 3, 0), np.repeat(d[:1], 3, 0), "se3", VEHICLE.motor_noise_std, 4, streams).position_error.mean()
            for X in (C, problem.c0)]
    assert out[0] == pytest.approx(mean[0] / mean[1], rel=1e-12) and out[1] == 0.9  # only the high one is flown again
    assert checked == [{"set": 0, "ratio_first": 2.0, "ratio_rechecked": out[0]}]
