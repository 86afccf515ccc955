"""Planners that expect the model to be wrong: labels flown on vehicles drawn from an uncertainty set,
and the exact planner's objective as the mean over the model and the set's corners."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import dragaware as da
from dragaware import planners as pl
from dragaware import spline
from dragaware.errors import InputError
from dragaware.experiments.paper_setup import evaluation_sets
from dragaware.learned.collect import CollectConfig, compute_shard, flight_vehicles
from dragaware.learned.references import ReferenceRecipe
from dragaware.learned.sampling import SamplerConfig
from dragaware.planners.verdict import fly_noiseless, uncertainty_loops
from dragaware.sim.closed_loop import ClosedLoop
from dragaware.sim.rollout import SUMMARY_ONLY, rollout
from dragaware.uncertainty import CRAZYFLIE, UncertaintySet

DRAG_ONLY = UncertaintySet("drag-only", drag=(1.0, 2.0))  # one corner, drag x2: one compile
RECIPE = ReferenceRecipe(perturbed=0.5)  # no exact solves: quick


def _robust_config(n=60, shard_size=60, uncertainty="crazyflie", gradients=False):
    return CollectConfig(n=n, seed=23, shard_size=shard_size, motor_noise=0.0, references=RECIPE, gradients=gradients,
                         uncertainty=uncertainty)


def test_each_flight_draws_its_vehicle_from_seed_and_index_alone():
    config = _robust_config(n=2000, shard_size=500)
    members = flight_vehicles(config, range(2000))
    assert config.vehicles()[0].is_nominal and config.vehicles()[1:] == CRAZYFLIE.ensemble()
    counts = np.bincount(members, minlength=11)
    assert counts.min() > 2000 / 11 * 0.7 and counts.max() < 2000 / 11 * 1.3  # uniform over 11 vehicles
    assert (flight_vehicles(config, range(700, 900)) == members[700:900]).all()  # any batch, the same draw
    assert (flight_vehicles(dataclasses.replace(config, seed=24), range(2000)) != members).any()
    assert "uncertainty" not in dataclasses.replace(config, uncertainty=None).to_dict()  # earlier manifests unchanged
    assert config.to_dict()["uncertainty"]["name"] == "crazyflie"
    with pytest.raises(ValueError, match="wind"):
        _robust_config(uncertainty="crazyflie-wind")


def test_a_robust_label_is_the_flight_of_its_drawn_vehicle():
    config = _robust_config()
    records = compute_shard(config, 0)
    nominal = compute_shard(dataclasses.replace(config, uncertainty=None), 0)
    assert (records["vector"] == nominal["vector"]).all()  # the references are the model's
    members = flight_vehicles(config, range(config.n))
    C = spline.vector_to_coefficients(records["vector"], config.n_segments)
    for m in (0, int(members.max())):
        rows = np.flatnonzero(members == m)
        loop = config.vehicles()[m].loop(config.closed_loop)
        b = rollout(C[rows], records["durations"][rows], loop, None, config.rho_bars, SUMMARY_ONLY)
        assert np.array_equal(records["labels"][rows], b.labels)
    off = members != 0
    assert (records["labels"][off] != nominal["labels"][off]).all() and (records["labels"][~off] == nominal["labels"][~off]).all()


def test_robust_gradients_are_those_of_the_drawn_vehicle():
    config = _robust_config(n=8, shard_size=8, uncertainty=DRAG_ONLY, gradients=True)
    records = compute_shard(config, 0)
    members = flight_vehicles(config, range(config.n))
    assert 0 < members.sum() < config.n  # both vehicles drawn
    from dragaware.sim.adjoint import flight_gradients

    problem = pl.planning_problem(records["keyframes"][..., :3], records["keyframes"][..., 3], records["durations"])
    for m, perturbation in enumerate(config.vehicles()):
        rows = np.flatnonzero(members == m)
        g = flight_gradients(perturbation.loop(config.closed_loop))(records["vector"][rows], records["durations"][rows], 0.0)
        projected = np.einsum("bij,bj->bi", problem.P[rows], g.gradient)
        assert np.allclose(records["gradients"][rows, 0], projected, rtol=1e-10, atol=1e-12)


def test_the_mean_penalty_averages_the_loops_flights_and_gradients():
    loop = ClosedLoop()
    ensemble = uncertainty_loops(loop, DRAG_ONLY)
    pts, yaw, _ = evaluation_sets(2, 3900, SamplerConfig.test_set())
    problem = pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    penalty = pl.ExactPenalty(loop, 0.0, ensemble=ensemble)
    alone, other = pl.ExactPenalty(loop, 0.0), pl.ExactPenalty(ensemble[0], 0.0)
    value, grad = penalty.value_and_grad(problem.c0, problem.durations)
    (v0, g0), (v1, g1) = alone.value_and_grad(problem.c0, problem.durations), other.value_and_grad(problem.c0, problem.durations)
    assert np.allclose(value, (v0 + v1) / 2, rtol=1e-14) and np.allclose(grad, (g0 + g1) / 2, rtol=1e-14)
    flown = [fly_noiseless(problem.c0, problem.durations, lp, 0.0).labels[:, 0] for lp in (loop, ensemble[0])]
    assert np.allclose(penalty.value(problem.c0, problem.durations), np.mean(flown, axis=0), rtol=1e-14)
    f = penalty.casadi_function(problem.durations[0])
    assert float(f(problem.c0[0])) == pytest.approx(value[0], rel=1e-9)


def test_an_ensemble_of_the_model_itself_plans_as_the_model_alone():
    """Mean of identical costs: every trial point, and so the plan, is the model's bit for bit."""
    loop = ClosedLoop()
    pts, yaw, _ = evaluation_sets(2, 3901, SamplerConfig.test_set())
    problem = pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    options = pl.ExactOptions(max_iter=30)
    C1, info1 = pl.solve_exact(problem, pl.ExactPenalty(loop, 0.0), 1e4, options)
    C2, info2 = pl.solve_exact(problem, pl.ExactPenalty(loop, 0.0, ensemble=(loop,)), 1e4, options)
    assert np.array_equal(C1, C2) and (info1["iterations"] == info2["iterations"]).all()


def test_robust_exact_plan_lowers_the_mean_cost_and_says_what_it_averaged():
    pts, yaw, _ = evaluation_sets(1, 3902, SamplerConfig.test_set())
    plan = da.plan(pts[0], yaw[0], planner="exact", robust=True, uncertainty=DRAG_ONLY, iterations=40)
    assert plan.model["mean_over"] == "drag-only" and plan.status["verify"]["uncertainty"]["set"] == "drag-only"
    loops = (ClosedLoop(),) + uncertainty_loops(ClosedLoop(), DRAG_ONLY)
    mean_cost = lambda C, d: np.mean([fly_noiseless(C, d, lp, 0.0).labels[0, 0] for lp in loops])  # noqa: E731
    assert plan.status["tracking_cost_true"] == pytest.approx(mean_cost(plan.vector()[None], plan.durations[None]), rel=1e-9)
    minsnap = da.plan(pts[0], yaw[0])
    assert plan.objective["snap"] + 1e4 * plan.status["tracking_cost_true"] <= (
        minsnap.objective["snap"] + 1e4 * mean_cost(minsnap.vector()[None], minsnap.durations[None]))


def test_robust_is_the_exact_planner_s_and_needs_corners():
    pts = [[0, 0, 1], [1, 0, 1.2], [1.5, 1, 1], [2, 1.5, 1.2]]
    with pytest.raises(InputError, match="exact planner"):
        da.plan(pts, planner="pgd", robust=True)
    with pytest.raises(InputError, match="nominal"):
        da.plan(pts, planner="exact", robust=True, uncertainty="nominal")
    with pytest.raises(InputError, match="True or False"):
        da.plan(pts, planner="exact", robust="yes")


def test_the_bundled_robust_model_was_trained_on_the_crazyflie_set_s_vehicles():
    model = da.TrackingCostModel.load(da.bundled_model(0.0, "robust"))
    assert model.meta["recipe"] == "robust" and model.rho_bar == 0.0
    build = json.loads((Path(da.bundled_model(0.0, "robust")).parent / "build.json").read_text())
    assert build["recipe"] == "robust" and model.meta["dataset"]["sha256"] == build["dataset_sha256"]
    plan = da.plan([[0, 0, 1], [1, 0, 1.2], [1.5, 1, 1], [2, 1.5, 1.2]], planner="pgd", model="robust:0")
    assert "robust" in plan.model["path"] and plan.status["verify"]["uncertainty"]["set"] == "crazyflie"
    with pytest.raises(InputError, match="bundled: 0"):
        da.bundled_model(0.1, "robust")
