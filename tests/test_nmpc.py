"""The NMPC controller: its prediction against the simulator, its flight against RotorPy's loop, its
tracking on a slow reference, and its place in the interfaces (a predictive controller flies; it
has no law to inline)."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import dragaware as da
from dragaware import dynamics, spline
from dragaware.control.nmpc import NMPC, NMPCWeights
from dragaware.errors import InputError
from dragaware.rotorpy_oracle import RotorPyNMPC, fly_rotorpy
from dragaware.sim.closed_loop import ClosedLoop, closed_loop_from_dict
from dragaware.sim.predictive import PredictiveFlyer
from dragaware.sim.rollout import MotorNoise, rollout
from dragaware.vehicle import CRAZYFLIE_PAPER

SHORT = json.loads((Path(__file__).parent.parent / "examples" / "short_keyframes.json").read_text())


def refused(call) -> str:
    """The one-line InputError message of call()."""
    with pytest.raises(InputError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and message
    return message


@pytest.fixture(scope="module")
def short_plan():
    return da.plan(np.array(SHORT["points"]), SHORT.get("yaw"))


def test_prediction_equals_the_simulators_flight_of_its_commands(short_plan):
    """Prediction model = the simulator's (drag, 10 ms intervals, 2 RK4 sub-steps), solved to
    convergence, no noise: the predicted states are the simulator's open-loop flight of the
    predicted commands, to 1e-6 m, from the start and from a state 0.3 s into the flight."""
    nmpc = NMPC("drag", horizon=20, interval_s=0.01, substeps=2, solver="sqp")
    loop = ClosedLoop(controller=nmpc)
    C, d = short_plan.coefficients[None], short_plan.durations[None]
    fly = PredictiveFlyer(loop, 7)
    schedule = loop.schedule(d)
    x = loop.start_state(C)[0]
    fly.begin(C.reshape(1, C.shape[1], -1), schedule, x[None])
    run = fly._runs[0]
    step = dynamics.step_function(CRAZYFLIE_PAPER, 0.01, 2)
    checked = 0
    for k in range(31):
        u = run.command(x, fly._previews[0][k])
        if k in (0, 30):
            X, U = run.predicted()
            assert (U >= CRAZYFLIE_PAPER.rotor_speed_min).all() and (U <= CRAZYFLIE_PAPER.rotor_speed_max).all()
            flown = [x]
            for i in range(len(U)):
                flown.append(np.array(step(flown[-1], U[i])).ravel())
            assert np.abs(np.array(flown)[:, 0:3] - X[:, 0:3]).max() < 1e-6
            checked += 1
        x = np.array(step(x, u)).ravel()
        run.shift(0.01)
    assert checked == 2


def test_nmpc_flown_in_rotorpy_agrees_with_our_flight(short_plan):
    nmpc = NMPC("drag")
    C, d = short_plan.coefficients, short_plan.durations
    ours = rollout(C, d, ClosedLoop(controller=nmpc))
    n = int(ours.n_total[0])
    x0 = ClosedLoop().start_state(C)
    X, _ = fly_rotorpy(CRAZYFLIE_PAPER, C, spline.knot_times(d), n, x0=x0,
                       controller=RotorPyNMPC(nmpc, CRAZYFLIE_PAPER, C, spline.knot_times(d), x0))
    assert len(X) == n and not ours.crashed[0]
    assert np.abs(X[:, 0:3] - ours.states[0, :n, 0:3]).max() < 1e-3


def test_both_nmpcs_track_a_slow_reference_within_the_se3_loops_error():
    plan = da.plan(np.array(SHORT["points"]), SHORT.get("yaw"), v_avg=0.5)
    se3 = da.simulate(plan, "se3", motor_noise=0)
    for name in ("nmpc", "nmpc-drag"):
        run = da.simulate(plan, name, motor_noise=0)
        assert not run.crashed and run.position_error <= se3.position_error, (name, run.position_error, se3.position_error)
        compute = run.compute_per_step
        assert compute["steps"] == len(run.t) and 0 < compute["median_s"] <= compute["p99_s"]


def test_an_nmpc_loop_round_trips_and_has_its_own_digest():
    nmpc = NMPC("nominal", horizon=12, weights=NMPCWeights(position=20.0))
    loop = ClosedLoop(controller=nmpc)
    assert closed_loop_from_dict(loop.to_dict()) == loop
    assert loop.digest() != ClosedLoop(controller=NMPC("nominal")).digest() != ClosedLoop().digest()
    assert loop.to_dict()["controller"]["name"] == "nmpc"


def test_an_nmpc_flight_with_noise_is_reproducible_and_reports_its_compute(short_plan):
    loop = ClosedLoop(controller=NMPC("drag"))
    a, b = (rollout(short_plan.coefficients, short_plan.durations, loop, MotorNoise(100.0, 7)) for _ in range(2))
    assert np.array_equal(a.states, b.states, equal_nan=True)
    compute = a.step_compute()
    assert compute["steps"] == int(a.n_flown[0]) and compute["qp_failures"] == 0


@pytest.mark.parametrize("bad", [dict(prediction="exact"), dict(horizon=0), dict(horizon=2.5), dict(interval_s=-0.01),
                                 dict(interval_s=float("nan")), dict(solver="fatrop-ish"), dict(weights={"position": 1})])
def test_bad_nmpc_settings_are_refused(bad):
    refused(lambda: NMPC(**bad))


def test_a_predictive_controller_is_refused_where_a_law_must_be_inlined(short_plan):
    loop = ClosedLoop(controller="nmpc-drag")
    message = refused(lambda: loop.step_function())
    assert "predicts" in message
    refused(lambda: da.plan(np.array(SHORT["points"]), SHORT.get("yaw"), planner="exact", controller="nmpc"))
    with pytest.raises(NotImplementedError):
        NMPC().command(CRAZYFLIE_PAPER, None, None)
    assert dataclasses.replace(NMPC(), prediction="nominal").name == "nmpc"


def test_a_controller_that_believes_another_vehicle_records_it_and_flies_on_it(short_plan):
    """The mismatch experiments: the law (or the prediction) assumes the nominal vehicle while the
    loop flies another; the record keeps both, and a law told the vehicle it flies is the plain law."""
    heavy = dataclasses.replace(CRAZYFLIE_PAPER, name="heavier", mass_kg=CRAZYFLIE_PAPER.mass_kg * 1.1)
    for controller in (da.SE3(model=CRAZYFLIE_PAPER), da.SE3Drag(model=CRAZYFLIE_PAPER), NMPC("drag", model=CRAZYFLIE_PAPER)):
        loop = ClosedLoop(heavy, controller)
        assert closed_loop_from_dict(loop.to_dict()) == loop
        assert loop.to_dict()["controller"]["parameters"]["model"]["mass_kg"] == CRAZYFLIE_PAPER.mass_kg
    C, d = short_plan.coefficients, short_plan.durations
    told = rollout(C, d, ClosedLoop(CRAZYFLIE_PAPER, da.SE3(model=CRAZYFLIE_PAPER)))
    plain = rollout(C, d, ClosedLoop(CRAZYFLIE_PAPER, da.SE3()))
    assert np.array_equal(told.states, plain.states, equal_nan=True)
    believing = rollout(C, d, ClosedLoop(heavy, da.SE3(model=CRAZYFLIE_PAPER)))
    knowing = rollout(C, d, ClosedLoop(heavy, da.SE3()))
    assert believing.position_error[0] != knowing.position_error[0]
    assert ClosedLoop().to_dict()["controller"]["parameters"] == {"gains": da.SE3Gains().to_dict()}


def test_the_three_solvers_fly_the_same_problem(short_plan):
    """RTI, SQP and fatrop solve the same NMPC problem: on a short flight their tracking agrees to
    within 5% (the RTI is one iteration of the others' converged solve), and fatrop reports its steps."""
    C, d = short_plan.coefficients[:1], short_plan.durations[:1]
    errors = {}
    for solver in ("rti", "sqp", "fatrop"):
        batch = rollout(C, d, ClosedLoop(controller=NMPC("drag", horizon=8, solver=solver)))
        assert not batch.crashed[0] and batch.step_compute()["steps"] == int(batch.n_flown[0])
        errors[solver] = float(batch.position_error[0])
    assert errors["sqp"] == pytest.approx(errors["fatrop"], rel=0.05)
    assert errors["rti"] == pytest.approx(errors["sqp"], rel=0.05)
