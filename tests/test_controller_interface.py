"""A controller written here, outside the package, flies, labels data, plans and seeds the OCP
through the public interfaces; models record the closed loop and refuse another."""

import json

import numpy as np
import pytest

import dragaware as da
from dragaware import spline
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.training import TrainConfig, train
from dragaware.ocp.grid import keyframe_grid
from dragaware.ocp.guess import initial_guess
from dragaware.sim.rollout import SUMMARY_ONLY, rollout

KF = [[0.0, 0.0, 0.0], [1.5, 1.0, 0.5], [3.0, 0.0, 1.0], [4.0, 1.5, 1.0]]
SOFT = da.SE3Gains(kp_pos=(4.0, 4.0, 10.0), kd_pos=(3.0, 3.0, 7.0))


class DampedSE3:
    """A new controller is a new class: SE(3) with its moment scaled down (name, parameters, command)."""

    name = "damped-se3"

    def __init__(self, scale: float = 0.8):
        self.scale = scale

    def parameters(self) -> dict:
        return {"moment_scale": self.scale}

    def command(self, vehicle, x, ref):
        from dragaware.control.se3 import se3_command

        gains = da.SE3Gains(kp_att=544.0 * self.scale, kd_att=46.64 * self.scale)
        return se3_command(vehicle, x, ref, gains)


def test_other_gains_fly_differently_and_are_recorded():
    plan = da.plan(KF)
    ctrl = da.SE3(gains=SOFT)
    ours, paper = da.simulate(plan, controller=ctrl, motor_noise=0), da.simulate(plan, controller="se3", motor_noise=0)
    assert ours.position_error != pytest.approx(paper.position_error, rel=1e-3)
    assert ours.summary()["controller"] == "se3"
    again = rollout(plan.coefficients, plan.durations, da.ClosedLoop(controller=ctrl), options=SUMMARY_ONLY)
    assert again.position_error[0] == ours.position_error
    loop = da.ClosedLoop(controller=ctrl)
    assert tuple(loop.to_dict()["controller"]["parameters"]["gains"]["kp_pos"]) == (4.0, 4.0, 10.0)
    assert loop.digest() != da.ClosedLoop().digest()
    custom = da.simulate(plan, controller=DampedSE3(), motor_noise=0)
    assert np.isfinite(custom.position_error) and custom.position_error != paper.position_error


def test_data_models_and_planners_carry_the_closed_loop(tmp_path):
    ctrl = da.SE3(gains=SOFT)
    loop = da.ClosedLoop(controller=ctrl)
    data = collect(CollectConfig(n=40, seed=3, shard_size=20, closed_loop=loop, motor_noise=0.0), tmp_path / "d",
                   progress=False)
    manifest = json.loads((tmp_path / "d" / "manifest.json").read_text())
    gains = manifest["configuration"]["closed_loop"]["controller"]["parameters"]["gains"]
    assert gains["kp_pos"] == [4.0, 4.0, 10.0] and gains["kd_pos"] == [3.0, 3.0, 7.0]
    assert manifest["configuration"]["closed_loop_digest"] == loop.digest()
    flown = rollout(spline.vector_to_coefficients(data.vectors, 3),
                    data.durations, loop, options=SUMMARY_ONLY)
    np.testing.assert_array_equal(flown.labels, data.labels)

    model = train(data, 0.0, TrainConfig(epochs=2), progress=False)
    model.save(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    assert meta["closed_loop"]["controller"]["parameters"]["gains"]["kd_pos"] == [3.0, 3.0, 7.0]
    plan = da.plan(KF, planner="pgd", model=tmp_path / "m", controller=ctrl, weight=10.0, verify=True)
    assert plan.status["verify"]["controller"] == "se3"
    with pytest.raises(da.InputError, match="gains"):
        da.plan(KF, planner="pgd", model=tmp_path / "m", controller="se3")
    with pytest.raises(da.InputError, match="gains"):
        da.plan(KF, planner="pgd", controller=ctrl)  # the bundled model was trained with the paper's gains
    with pytest.raises(da.InputError, match="controller.name"):
        da.plan(KF, planner="ipopt", controller=DampedSE3())


def test_exact_planner_and_ocp_guess_use_the_controller():
    ctrl = da.SE3(gains=SOFT)
    plan = da.plan(KF, planner="exact", controller=ctrl, iterations=8)
    assert plan.model["closed_loop_digest"] == da.ClosedLoop(controller=ctrl).digest()
    flown = da.simulate(plan, controller=ctrl, motor_noise=0)
    assert plan.status["tracking_cost_true"] == pytest.approx(flown.cost(0.0), rel=1e-12)
    custom = da.plan(KF, planner="exact", controller=DampedSE3(), iterations=3)
    assert custom.model["controller"] == "damped-se3"

    minsnap = da.plan(KF)
    grid = keyframe_grid(minsnap.durations)
    X_soft, _ = initial_guess("closed-loop", da.CRAZYFLIE_PAPER, grid, minsnap.waypoints, minsnap.yaw,
                              minsnap.coefficients, ctrl)
    X_paper, _ = initial_guess("closed-loop", da.CRAZYFLIE_PAPER, grid, minsnap.waypoints, minsnap.yaw,
                               minsnap.coefficients, "se3")
    assert np.abs(X_soft[0:3] - X_paper[0:3]).max() > 1e-3
    np.testing.assert_allclose(X_soft[:, 0], X_paper[:, 0])  # the same start: hover at the first keyframe
