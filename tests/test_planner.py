"""Drag-aware planning: constraints, objective, fallbacks, verification, export."""

import csv
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dragaware as da
from conftest import examples, meets_constraints
from dragaware import spline
from dragaware.cli import main
from dragaware.errors import InputError
from dragaware import planners as pl
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.learned.training import TrainConfig, train

KF = [[4.0, 0.0, 1.5], [1.5, 0.0, 0.7], [0.1, 0.6, 2.5], [-0.2, 0.9, 0.2]]


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    data = collect(CollectConfig(n=800, seed=8, shard_size=400), tmp_path_factory.mktemp("ds") / "d", progress=False)
    model = train(data, 0.0, TrainConfig(epochs=8, activation="softplus"), progress=False)
    folder = tmp_path_factory.mktemp("model") / "m"
    model.save(folder)
    return folder


def _feasible(plan):
    return meets_constraints(plan.vector(), plan.waypoints, plan.yaw, plan.durations)[0]


@settings(max_examples=examples(15), deadline=None)
@given(seed=st.integers(0, 10_000), planner=st.sampled_from(["pgd", "ipopt"]), weight=st.sampled_from([1.0, 100.0, 1000.0]))
def test_every_drag_aware_plan_meets_the_constraints(model_dir, seed, planner, weight):
    pts, yaw = sample_keyframes(SamplerConfig(), seed, 0)
    plan = da.plan(pts, yaw, planner=planner, model=model_dir, weight=weight)
    assert _feasible(plan)
    assert plan.status["objective"] <= plan.status["minsnap_objective"] * (1 + 1e-12)


@pytest.mark.parametrize("weight", [100.0, 1000.0])
def test_ipopt_not_above_minsnap_and_close_to_pgd(model_dir, weight):
    worse = []
    for i in range(12):
        pts, yaw = sample_keyframes(SamplerConfig.test_set(), 21, i)
        a = da.plan(pts, yaw, planner="ipopt", model=model_dir, weight=weight)
        b = da.plan(pts, yaw, planner="pgd", model=model_dir, weight=weight)
        m = da.plan(pts, yaw)
        j_min = a.status["minsnap_objective"]
        assert a.status["objective"] <= j_min and b.status["objective"] <= j_min
        worse.append(a.status["objective"] / b.status["objective"])
        assert m.objective["snap"] <= a.objective["snap"] + 1e-9 * m.objective["snap"]
    assert max(worse) <= 1.01, worse


def test_failed_solves_fall_back_to_minsnap():
    pts, yaw = sample_keyframes(SamplerConfig(), 3, 0)
    d = spline.time_allocation(pts, 2.0)
    problem = pl.planning_problem(pts[None], yaw[None], d[None])

    class Broken(pl.ZeroPenalty):
        def value(self, C, durations=None):
            return np.full(len(C), np.nan)

        def value_and_grad(self, C, durations=None):
            return np.full(len(C), np.nan), np.full(C.shape, np.nan)

    class One(pl.ZeroPenalty):
        def value(self, C, durations=None):
            return np.ones(len(C))

    C, info = pl.solve_pgd(problem, Broken(), 1.0, pl.PGDOptions(iterations=3))
    C, status = pl.finalize(problem, One(), 1.0, C, info)
    assert status[0]["fallback"] and "min-snap" in status[0]["message"]
    np.testing.assert_array_equal(C[0], problem.c0[0])
    info = {"success": np.array([True]), "iterations": np.array([1]), "solve_time_s": np.array([0.0]), "message": np.array([""], dtype=object)}
    worse = problem.c0 + 0.01 * problem.N[:, :, 0]  # feasible but with more snap
    C, status = pl.finalize(problem, One(), 1.0, worse, info)
    assert status[0]["fallback"] and "did not lower" in status[0]["message"]


def test_verify_reports_both_true_costs(model_dir):
    plan = da.plan(KF, planner="pgd", model=model_dir, weight=100.0, verify=True)
    v = plan.status["verify"]
    assert v["candidates"] == 30 and 1 <= v["iterate"] <= 30  # every PGD iterate is a candidate
    assert v["minsnap_true_cost"] > 0 and v["candidate_true_cost"] > 0
    beats = v["candidate_true_objective"] < v["minsnap_true_objective"] and v["candidate_position_error"] <= v["minsnap_position_error"]
    if beats:  # then also judged under the vehicle's motor noise
        noisy = v["noisy_position_error"]
        assert noisy["streams"] in (8, 64) and v["noise_rejected"] == (noisy["candidate"] > noisy["minsnap"])
        beats = not v["noise_rejected"]
    assert v["kept"] == ("candidate" if beats else "minsnap")
    w = plan.objective["weight"]
    flown = da.simulate(plan, motor_noise=0.0)
    kept_cost = v["candidate_true_cost"] if beats else v["minsnap_true_cost"]
    assert flown.cost(0.0) == pytest.approx(kept_cost, rel=1e-9)  # the numbers are the plan's own flight's
    kept_objective = v["candidate_true_objective"] if beats else v["minsnap_true_objective"]
    assert kept_objective == pytest.approx(plan.status["snap"] + w * kept_cost, rel=1e-9)
    minsnap = da.simulate(da.plan(KF), motor_noise=0.0)
    assert v["minsnap_true_cost"] == pytest.approx(minsnap.cost(0.0), rel=1e-9)
    if v["kept"] == "minsnap":
        np.testing.assert_allclose(plan.coefficients, da.plan(KF).coefficients, rtol=1e-12)


def test_verified_choice_keeps_the_best_candidate_that_beats_minsnap():
    from dragaware.planners.verdict import true_objective, verified_choice
    from dragaware.sim.closed_loop import ClosedLoop

    pts = np.array([KF, KF + np.array([0.0, 0.5, 0.0])])
    problem = pl.planning_problem(pts, np.zeros((2, 4)), np.ones((2, 3)) * 1.2)
    rng = np.random.default_rng(3)
    steps = rng.normal(size=(5, 2, problem.N.shape[2])) * np.array([0.0, 0.02, 0.05, 0.2, 1.0])[:, None, None]
    cands = problem.c0[None] + np.einsum("bij,kbj->kbi", problem.N, steps)  # the first candidate is min-snap itself
    loop, w = ClosedLoop(), 50.0
    v = verified_choice(problem, cands, loop, 0.0, w, noise_streams=0)  # the noiseless rule alone
    for b in range(2):  # brute force: each candidate flown on its own
        J0, _, f0 = true_objective(problem.take([b]), problem.c0[[b]], loop, 0.0, w)
        J, _, f = true_objective(problem.take([b] * 5), cands[:, b], loop, 0.0, w)
        ok = (J < J0[0]) & (f.position_error <= f0.position_error[0])
        assert not ok[0]  # min-snap does not beat itself
        expect = int(np.argmin(np.where(ok, J, np.inf))) if ok.any() else -1
        assert v["kept"][b] == expect
        np.testing.assert_array_equal(v["C"][b], cands[expect, b] if expect >= 0 else problem.c0[b])
        np.testing.assert_allclose(v["true_objective"][:, b], np.append(J, J0), rtol=1e-12)
    # then the noise check, against flights flown here: 3 streams, or 5 where the candidate saturates,
    # doubled while inconclusive, up to 20
    noisy = verified_choice(problem, cands, loop, 0.0, w, noise_streams=3, noise_streams_at_limits=5, noise_streams_max=20)
    from dragaware.planners.verdict import NOISE_SEED, NOISE_Z, fly_noiseless
    from dragaware.sim.rollout import MotorNoise, rollout

    judged = np.flatnonzero(v["kept"] >= 0)
    assert judged.size
    saturates = fly_noiseless(v["C"][judged], problem.durations[judged], loop, 0.0).saturated_fraction > 0
    assert (noisy["noise_streams"][v["kept"] < 0] == 0).all()
    for b, first in zip(judged, np.where(saturates, 5, 3)):
        s = noisy["noise_streams"][b]
        plans = np.stack([v["C"][b]] * 20 + [problem.c0[b]] * 20)
        f = rollout(spline.vector_to_coefficients(plans, 3), np.repeat(problem.durations[[b]], 40, axis=0), loop,
                    MotorNoise(loop.vehicle.motor_noise_std, NOISE_SEED, np.tile(np.arange(20), 2)), (0.0,))
        e = f.position_error.reshape(2, 20)
        diff = e[0] - e[1]

        def conclusive(k):
            return abs(diff[:k].mean()) > NOISE_Z * diff[:k].std(ddof=1) / np.sqrt(k)

        ladder = [k for k in (first, 2 * first, 4 * first, 20) if k <= 20]
        stop = next(k for k in ladder if conclusive(k) or k == 20)
        assert s == stop
        np.testing.assert_allclose(noisy["noisy_position_error"][:, b], e[:, :s].mean(axis=1), rtol=1e-12)
        assert noisy["kept"][b] == (v["kept"][b] if diff[:s].mean() <= 0 else -1)


def test_sequential_noise_check_asks_for_more_streams_while_inconclusive():
    from dragaware.planners import verdict
    from dragaware.sim.closed_loop import ClosedLoop

    pts = np.array([KF, np.add(KF, [0.0, 0.5, 0.0])])
    problem = pl.planning_problem(pts, np.zeros((2, 4)), np.ones((2, 3)) * 1.1)
    C = problem.c0.copy()
    C[1] += 0.05 * problem.N[1, :, 0]
    means, n, rejected = verdict._sequential_noise_check(problem, C, ClosedLoop(), 100.0, np.array([4, 4]), 32)
    assert n[0] == 32 and not rejected[0]  # min-snap against itself: a difference of exactly 0 is never conclusive
    np.testing.assert_array_equal(means[0, 0], means[1, 0])
    assert 4 <= n[1] <= 32


def test_paired_noisy_errors_take_a_stream_range_per_set():
    from dragaware.planners.verdict import NOISE_SEED, _paired_noisy_errors
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import MotorNoise, rollout

    pts = np.array([KF, np.add(KF, [0.0, 0.5, 0.0]), np.multiply(KF, 1.5)])
    problem = pl.planning_problem(pts, np.zeros((3, 4)), np.ones((3, 3)) * 1.1)
    C = problem.c0 + 0.05 * problem.N[:, :, 0]
    loop, std = ClosedLoop(), 100.0
    start, count = np.array([0, 3, 7]), np.array([2, 6, 1])
    got, owner = _paired_noisy_errors(problem, C, loop, std, start, count)
    np.testing.assert_array_equal(owner, np.repeat(np.arange(3), count))
    for b in range(3):  # each set on its own: its streams start..start+count-1, the same for both plans
        for row, plan in enumerate((C[b], problem.c0[b])):
            f = rollout(spline.vector_to_coefficients(np.stack([plan] * count[b]), 3),
                        np.repeat(problem.durations[[b]], count[b], axis=0), loop,
                        MotorNoise(std, NOISE_SEED, start[b] + np.arange(count[b])), (0.0,))
            np.testing.assert_allclose(got[row, owner == b], f.position_error, rtol=1e-12)


@pytest.mark.parametrize("planner", ["minsnap", "pgd", "ipopt"])
def test_cli_plans_and_crazyflie_export(planner, model_dir, tmp_path):
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps({"points": KF}))
    extra = [] if planner == "minsnap" else ["--model", str(model_dir), "--weight", "100"]
    out, cf = tmp_path / "p.json", tmp_path / "p.csv"
    assert main(["plan", str(kf), "--planner", planner, *extra, "--out", str(out), "--crazyflie-csv", str(cf)]) == 0
    plan = da.Plan.load(out)
    rows = list(csv.reader(cf.open()))[1:]
    back = np.array([[float(v) for v in r] for r in rows])
    np.testing.assert_array_equal(back[:, 0], plan.durations)
    np.testing.assert_array_equal(back[:, 1:].reshape(3, 4, 8), plan.coefficients)
    if planner != "minsnap":
        assert plan.model["rho_bar"] == 0.0 and plan.objective["weight"] == 100.0


def test_models_that_do_not_fit_are_refused(model_dir, tmp_path, capsys):
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps({"points": KF + [[1.0, 1.0, 1.0]]}))
    code = main(["plan", str(kf), "--planner", "ipopt", "--model", str(model_dir), "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert code == 2 and "segments" in err and err.count("\n") == 1 and not (tmp_path / "p.json").exists()
    with pytest.raises(da.InputError):
        da.plan(KF, planner="pgd", model=model_dir, weight=-1.0)
    assert main(["plan", str(kf), "--weight", "3", "--out", str(tmp_path / "q.json")]) == 2


def test_planner_evaluation_experiment_runs(model_dir, tmp_path):
    from dragaware.experiments.planner_evaluation import planner_evaluation

    res = planner_evaluation(n=6, weights=(100.0,), models={0.0: model_dir}, out=tmp_path / "pe", rotorpy_sample=1,
                             progress=False)
    names = [r["method"] for r in res["rows"]]
    assert names == ["minsnap", "minsnap+drag", "pgd rho_bar=0 w=100", "ipopt rho_bar=0 w=100"]
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.experiments.toolkit import fly

    pts, yaw, d = evaluation_sets(6, 2000)
    c0 = pl.planning_problem(pts, yaw, d).c0
    base, drag = (fly(c0, d, c, 100.0, 2000).position_error for c in ("se3", "se3-drag"))
    assert res["rows"][1]["median_ratio"] == pytest.approx(float(np.median(drag / base)), rel=1e-12)
    assert res["rows"][1]["fraction_improved"] == pytest.approx(float(np.mean(drag < base)))
    assert res["rotorpy_check"]["max_relative_difference_position_error"] < 1e-3
    assert {"results.json", "table.md", "table.csv", "boxplot.png"} <= {p.name for p in (tmp_path / "pe").iterdir()}


def test_ipopt_from_minsnap_on_the_network_as_trained_is_available(model_dir):
    pts, yaw = sample_keyframes(SamplerConfig.test_set(), 21, 0)
    plan = da.plan(pts, yaw, planner="ipopt", model=model_dir, start="minsnap", smoothing=None,
                   hessian="limited-memory")
    assert _feasible(plan) and plan.status["objective"] <= plan.status["minsnap_objective"]
    with pytest.raises(InputError, match="start"):
        da.plan(pts, yaw, planner="ipopt", model=model_dir, start="somewhere")


def test_a_casadi_function_is_a_penalty_equal_to_the_model():
    model = da.TrackingCostModel.load(da.bundled_model(0.0))
    g = pl.as_penalty(model.to_casadi())
    C = np.stack([da.plan(KF).vector(), da.plan(KF, planner="pgd").vector()])
    np.testing.assert_allclose(g.value(C), model.value(C), rtol=1e-12)
    v, grad = g.value_and_grad(C)
    v_model, grad_model = model.value_and_grad(C)
    np.testing.assert_allclose(v, v_model, rtol=1e-12)
    np.testing.assert_allclose(grad, grad_model, rtol=1e-9, atol=1e-12 * np.abs(grad_model).max())
    with pytest.raises(TypeError):
        pl.as_penalty(lambda C: C)


def test_learned_plans_are_verified_by_default_and_can_skip_it(model_dir):
    plan = da.plan(KF, planner="pgd", model=model_dir, weight=100.0)
    assert plan.status["verify"]["kept"] in ("candidate", "minsnap")
    assert "verify" not in da.plan(KF, planner="pgd", model=model_dir, weight=100.0, verify=False).status
    assert "verify" not in da.plan(KF).status  # min-snap: nothing to verify


def test_pgd_path_starts_at_minsnap_ends_at_the_result_and_stays_feasible(model_dir):
    from dragaware.learned.model import TrackingCostModel

    model = TrackingCostModel.load(model_dir)
    pts = np.array([KF, np.array(KF) * 0.8])
    problem = pl.planning_problem(pts, np.zeros((2, 4)), spline.time_allocation(pts, 2.0))
    C, info = pl.solve_pgd(problem, model, 100.0, pl.PGDOptions(iterations=5))
    path = info["path"]
    assert path.shape == (6, 2, problem.c0.shape[1])
    np.testing.assert_allclose(path[0], problem.c0, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(path[-1], C)
    for k in range(6):
        for b in range(2):
            assert meets_constraints(path[k, b], pts[b], np.zeros(4), problem.durations[b])[0]


@pytest.mark.parametrize("planner", ["pgd", "ipopt"])
def test_the_batched_pipeline_verifies_as_plan_does_set_by_set(planner):
    """One call of the pipeline over several sets hands out the plans da.plan hands out one by one,
    with the same verdicts (verification is per set, its noise streams per set too); the solves
    themselves differ between batch sizes in the last bits (batched linear algebra), which IPOPT
    carries to its own tolerance (1e-6)."""
    kf = [sample_keyframes(SamplerConfig.test_set(), 7321, i) for i in range(6)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    model = da.TrackingCostModel.load(da.bundled_model(0.0))
    weight = float(model.meta["default_weight"]["weight"])
    problem = pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    C, statuses, _ = pl.plan_problem(planner, problem, model, weight, verify=True, loop=model.closed_loop(),
                                     rho_bar=model.rho_bar)
    for i in range(len(kf)):
        one = da.plan(pts[i], yaw[i], planner=planner)
        tol = 1e-9 if planner == "pgd" else 1e-5
        np.testing.assert_allclose(C[i], one.vector(), rtol=tol, atol=tol * np.abs(C[i]).max())
        assert statuses[i]["verify"]["kept"] == one.status["verify"]["kept"]
        assert statuses[i]["fallback"] == one.status["fallback"]


def test_the_paper_codes_planner_is_an_entry_verified_like_the_others():
    kf = sample_keyframes(SamplerConfig.test_set(), 7322, 0)
    unverified = da.plan(kf[0], kf[1], planner="accelerated-pgd", verify=False)
    verified = da.plan(kf[0], kf[1], planner="accelerated-pgd")
    assert unverified.status["picked"] >= 1 and "verify" not in unverified.status
    assert unverified.objective["weight"] == 1.0  # the paper code's weight, not the model's own
    assert verified.status["verify"]["candidates"] == 100  # every iterate judged, as for pgd
    if verified.status["verify"]["kept"] == "minsnap":
        np.testing.assert_array_equal(verified.vector(), da.plan(kf[0], kf[1]).vector())


def test_plan_batch_hands_out_the_plans_plan_does_in_order():
    """da.plan_batch: the plans and verdicts da.plan gives set by set (the solves up to the last bits),
    sets of different keyframe counts batched apart and returned in the order given."""
    kf = [sample_keyframes(SamplerConfig.test_set(), 7322, i) for i in range(4)]
    sets = [(p, y) for p, y in kf] + [np.asarray(KF)]
    batch = da.plan_batch(sets, planner="pgd", uncertainty="nominal")
    assert len(batch) == 5
    for item, got in zip(sets, batch):
        points, yaw = item if isinstance(item, tuple) else (item, None)
        one = da.plan(points, yaw, planner="pgd", uncertainty="nominal")
        np.testing.assert_array_equal(got.waypoints, one.waypoints)
        np.testing.assert_allclose(got.vector(), one.vector(), rtol=1e-9, atol=1e-9 * np.abs(one.vector()).max())
        assert got.status["verify"]["kept"] == one.status["verify"]["kept"]
        assert got.status["fallback"] == one.status["fallback"]
    five = np.vstack([KF, [[1.0, 1.0, 1.0]]])  # another keyframe count: its own batch
    points = [kf[0][0], five, kf[1][0]]
    minsnap = da.plan_batch(points, planner="minsnap")
    assert [len(p.waypoints) for p in minsnap] == [4, 5, 4]
    for p, got in zip(points, minsnap):
        np.testing.assert_array_equal(got.vector(), da.plan(p, planner="minsnap").vector())
    assert da.plan_batch([], planner="pgd") == []


def test_plan_batch_names_the_set_it_refuses():
    kf = [sample_keyframes(SamplerConfig.test_set(), 7323, i) for i in range(2)]
    with pytest.raises(InputError, match="keyframe set 1:"):
        da.plan_batch([kf[0], (np.full((4, 3), np.nan), None)], planner="minsnap")
    with pytest.raises(InputError, match="unknown: colour"):
        da.plan_batch([kf[0]], planner="minsnap", colour="red")
