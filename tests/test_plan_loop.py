"""A plan remembers the closed loop it was planned for: PLAN.json records it with its digest, and
simulate flies the plan in it unless told otherwise."""

import json

import casadi as ca
import pytest

import dragaware as da
from conftest import refused
from dragaware.cli import main

KF = [[0.0, 0.0, 1.0], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.5]]
STIFF = da.SE3(gains=da.SE3Gains(kp_pos=(12.0, 12.0, 25.0), kd_pos=(6.0, 6.0, 12.0)))


@pytest.fixture(scope="module")
def stiff_plan():
    return da.plan(KF, planner="exact", controller=STIFF)


def test_a_plan_saved_loaded_and_simulated_flies_with_its_own_gains(stiff_plan, here):
    own = da.simulate(stiff_plan, motor_noise=0)
    paper = da.simulate(stiff_plan, controller="se3", motor_noise=0)
    assert stiff_plan.closed_loop.controller == STIFF and own.closed_loop.controller == STIFF
    assert own.position_error < paper.position_error  # planned for the stiff loop, flown in it
    stiff_plan.save("p.json")
    loaded = da.Plan.load("p.json")
    assert loaded.closed_loop == stiff_plan.closed_loop
    assert da.simulate(loaded, motor_noise=0).position_error == own.position_error
    assert main(["simulate", "p.json", "--motor-noise", "0", "--out", "log.csv", "--summary", "s.json"]) == 0
    summary = json.loads((here / "s.json").read_text())
    assert summary["position_error"] == own.position_error
    assert summary["controller_parameters"] == json.loads(json.dumps(STIFF.parameters()))
    assert summary["closed_loop_digest"] == stiff_plan.closed_loop.digest()


def test_a_learned_model_refuses_a_loop_other_than_its_own():
    with pytest.raises(da.InputError, match="another closed loop"):
        da.plan(KF, planner="pgd", controller=STIFF)


def test_plans_without_a_loop_fly_the_papers_and_edited_loops_are_refused(stiff_plan, here, capsys):
    minsnap = da.plan(KF)
    assert minsnap.closed_loop is None and "closed_loop" not in minsnap.to_dict()
    assert da.simulate(minsnap).closed_loop == da.ClosedLoop()
    doc = stiff_plan.to_dict()
    doc["closed_loop"]["controller"]["parameters"]["gains"]["kp_att"] = 600.0
    (here / "edited.json").write_text(json.dumps(doc))
    assert "closed_loop_digest" in refused(capsys, ["simulate", "edited.json", "--out", "log.csv"])
    del doc["closed_loop_digest"]
    (here / "edited.json").write_text(json.dumps(doc))
    with pytest.raises(da.InputError, match="malformed"):
        da.Plan.load("edited.json")


class _Gentle:
    """A controller of the user's own: the SE(3) law with its rotor command scaled by 0.999."""

    name = "gentle"

    def parameters(self):
        return {"scale": 0.999}

    def command(self, vehicle, x, ref):
        out = da.SE3().command(vehicle, x, ref)
        out["eta_cmd"] = out["eta_cmd"] * ca.SX(0.999)
        return out


def test_a_plan_for_a_users_controller_keeps_its_record_and_asks_for_the_controller(here):
    plan = da.plan(KF, planner="exact", controller=_Gentle())
    plan.save("g.json")
    loaded = da.Plan.load("g.json")
    assert loaded.closed_loop is None and loaded.to_dict()["closed_loop_digest"] == plan.closed_loop.digest()
    with pytest.raises(da.InputError, match="'gentle', which is not built in"):
        da.simulate(loaded)
    assert da.simulate(loaded, controller=_Gentle(), motor_noise=0).position_error == \
        da.simulate(plan, motor_noise=0).position_error
