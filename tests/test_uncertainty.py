"""The uncertainty sets, the perturbed vehicles and the verification that must hold on their corners."""

import numpy as np
import pytest

import dragaware as da
from dragaware.errors import InputError
from dragaware.experiments.paper_setup import evaluation_sets
from dragaware.learned.sampling import SamplerConfig
from dragaware.sim.closed_loop import ClosedLoop
from dragaware.sim.rollout import SUMMARY_ONLY, rollout
from dragaware.uncertainty import CRAZYFLIE, CRAZYFLIE_JOINT, CRAZYFLIE_WIND, NOMINAL, Perturbation, UncertaintySet, get_uncertainty
from dragaware.vehicle import CRAZYFLIE_PAPER as V


def test_a_perturbation_scales_each_parameter_and_the_controller_keeps_the_model():
    p = Perturbation(drag=1.5, mass=1.1, inertia=0.8, motor_time_constant=3.0, thrust_coefficient=0.95, wind_m_s=(1, 2, 0))
    v = p.vehicle(V)
    assert v.mass_kg == pytest.approx(1.1 * V.mass_kg) and v.k_eta == pytest.approx(0.95 * V.k_eta)
    assert v.k_d == pytest.approx(1.5 * V.k_d) and v.k_z == pytest.approx(1.5 * V.k_z)
    assert v.parasitic_drag == pytest.approx(tuple(1.5 * c for c in V.parasitic_drag))
    assert v.inertia_kgm2 == pytest.approx(tuple(0.8 * i for i in V.inertia_kgm2)) and v.tau_m_s == pytest.approx(3 * V.tau_m_s)
    loop = p.loop(ClosedLoop())
    assert loop.vehicle == v and loop.wind == (1.0, 2.0, 0.0)
    assert loop.controller.model == V  # the law still believes the nominal vehicle
    assert Perturbation().loop(ClosedLoop()) is not None and Perturbation().loop(ClosedLoop()) == ClosedLoop()
    assert Perturbation().is_nominal and not p.is_nominal


def test_a_perturbed_flight_is_the_flight_of_the_perturbed_vehicle_under_the_nominal_law():
    plan = da.plan([[0, 0, 1], [1, 0, 1.2], [1.5, 1, 1]])
    p = Perturbation(drag=2.0, mass=1.1)
    run = da.simulate(plan, motor_noise=0, perturbation={"drag": 2.0, "mass": 1.1})
    by_hand = ClosedLoop(vehicle=p.vehicle(V), controller=da.SE3(model=V))
    b = rollout(plan.coefficients, plan.durations, by_hand, None, (0.0,), SUMMARY_ONLY)
    assert run.position_error == pytest.approx(float(b.position_error[0]), rel=1e-12)
    nominal = da.simulate(plan, motor_noise=0)
    assert abs(run.position_error - nominal.position_error) > 1e-6 * nominal.position_error
    with pytest.raises(InputError, match="has no"):
        da.simulate(plan, perturbation={"drag_factor": 2})


@pytest.mark.parametrize("bad", [{"drag": 0.0}, {"mass": -1.0}, {"inertia": float("nan")}, {"wind_m_s": (1, 2)}])
def test_bad_perturbations_are_refused(bad):
    with pytest.raises(InputError):
        Perturbation(**bad)


def test_uncertainty_sets_name_their_corners_and_draw_reproducibly():
    assert NOMINAL.is_nominal and NOMINAL.ensemble() == ()
    assert len(CRAZYFLIE.ensemble()) == 10 and len(CRAZYFLIE_JOINT.ensemble()) == 18 and len(CRAZYFLIE_WIND.ensemble()) == 26
    assert {p.label() for p in CRAZYFLIE.ensemble()} == {
        "drag x0.5", "drag x2", "mass x0.9", "mass x1.1", "inertia x0.8", "inertia x1.2", "motor time constant x0.5",
        "motor time constant x3", "thrust coefficient x0.95", "thrust coefficient x1.05"}
    assert set(CRAZYFLIE.ensemble()) < set(CRAZYFLIE_JOINT.ensemble())
    assert {p.label() for p in CRAZYFLIE_JOINT.ensemble()} >= {"drag x0.5, mass x0.9, thrust coefficient x1.05",
                                                                "inertia x1.2, motor time constant x3"}
    winds = sorted(round(float(np.hypot(*p.wind_m_s[:2])), 9) for p in CRAZYFLIE_WIND.ensemble()[10:])
    assert winds == [1.5] * 8 + [3.0] * 8
    assert len(set(CRAZYFLIE_WIND.ensemble())) == 26 and not any(p.is_nominal for p in CRAZYFLIE_WIND.ensemble())
    draws = [CRAZYFLIE_WIND.draw(7, i) for i in range(200)]
    assert draws[3] == CRAZYFLIE_WIND.draw(7, 3) and draws[3] != CRAZYFLIE_WIND.draw(8, 3)
    for name in ("drag", "mass", "inertia", "motor_time_constant", "thrust_coefficient"):
        lo, hi = getattr(CRAZYFLIE_WIND, name)
        values = np.array([getattr(d, name) for d in draws])
        assert values.min() >= lo and values.max() <= hi and values.std() > 0
    assert max(np.hypot(*d.wind_m_s[:2]) for d in draws) <= 3.0
    assert get_uncertainty("crazyflie") is CRAZYFLIE
    with pytest.raises(InputError, match="unknown uncertainty set"):
        get_uncertainty("windy")
    with pytest.raises(InputError, match="must hold 1"):
        UncertaintySet("bad", drag=(1.2, 2.0))


def test_a_verified_plan_tracks_no_worse_than_minsnap_on_every_corner():
    pts, yaw, _ = evaluation_sets(3, 3700, SamplerConfig.test_set())  # set 2: the nominal choice fails a corner
    rejected = 0
    for i in range(3):
        plan = da.plan(pts[i], yaw[i], planner="pgd")
        ms = da.plan(pts[i], yaw[i])
        record = plan.status["verify"]["uncertainty"]
        assert record["set"] == "crazyflie" and record["vehicles"] == 10
        rejected += record.get("nominal_choice_rejected", False)
        for p in CRAZYFLIE.ensemble():
            loop = p.loop(ClosedLoop())
            e = [float(rollout(x.coefficients, x.durations, loop, None, (0.0,), SUMMARY_ONLY).position_error[0]) for x in (plan, ms)]
            assert e[0] <= e[1], (i, p.label())
    assert rejected >= 1  # the sets hold a case where the rule had to step back towards min-snap


def test_nominal_uncertainty_gives_the_plan_verified_on_the_model_alone():
    pts, yaw, _ = evaluation_sets(3, 3700, SamplerConfig.test_set())
    robust, nominal = da.plan(pts[2], yaw[2], planner="pgd"), da.plan(pts[2], yaw[2], planner="pgd", uncertainty="nominal")
    assert "uncertainty" not in nominal.status["verify"]
    alpha = robust.status["verify"]["uncertainty"]["alpha"]
    if alpha is not None:  # a blend c0 + alpha (c - c0) of the nominal choice
        c0 = da.plan(pts[2], yaw[2]).vector()
        assert np.allclose(robust.vector(), c0 + alpha * (nominal.vector() - c0), rtol=1e-9, atol=1e-9)
    with pytest.raises(InputError, match="uncertainty"):
        da.plan(pts[0], yaw[0], uncertainty="crazyflie")
    with pytest.raises(InputError, match="uncertainty"):
        da.plan(pts[0], yaw[0], planner="pgd", verify=False, uncertainty="crazyflie")


def test_the_exact_planner_is_judged_on_the_corners_too():
    pts, yaw, _ = evaluation_sets(1, 3700, SamplerConfig.test_set())
    plan = da.plan(pts[0], yaw[0], planner="exact", iterations=40)
    record = plan.status["verify"]["uncertainty"]
    assert record["set"] == "crazyflie"
    if not plan.status["fallback"]:
        assert record["worst_ratio"] <= 1.0
    flown = da.simulate(plan, motor_noise=0)  # the status speaks of the plan handed out, blend or not
    assert plan.status["tracking_cost_true"] == pytest.approx(flown.cost(0.0), rel=1e-9)
