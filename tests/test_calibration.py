"""Calibration from flight logs: the fitted vehicle is the vehicle that flew."""

import json

import numpy as np
import pytest

import dragaware as da
from dragaware.calibration import FITTED, calibrate, read_log
from dragaware.cli import main
from dragaware.errors import InputError
from dragaware.uncertainty import Perturbation

KEYFRAMES = ([[0, 0, 1], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.4]], [[0, 0, 1], [-1, 1, 1.5], [0, 2, 1], [1.5, 2.5, 1.2]])


def _logs(tmp_path, perturbation, noise=None):
    paths = []
    for i, points in enumerate(KEYFRAMES):
        run = da.simulate(da.plan(points, v_avg=2.5), perturbation=perturbation, seed=i, motor_noise=noise)
        paths.append(tmp_path / f"log{i}.csv")
        run.save_log(paths[-1])
    return paths


def test_calibration_recovers_the_vehicle_that_flew_under_motor_noise(tmp_path):
    truth = Perturbation(drag=1.6, mass=1.08, motor_time_constant=2.0)
    fit = calibrate(_logs(tmp_path, truth))
    assert set(fit.factors) == set(FITTED)
    for name in ("parasitic_drag_xy", "parasitic_drag_z", "k_d", "k_z"):
        assert fit.factors[name] == pytest.approx(1.6, rel=0.02), name
    assert fit.factors["mass_kg"] == pytest.approx(1.08, rel=0.002)
    assert fit.factors["tau_m_s"] == pytest.approx(2.0, rel=0.05)
    assert fit.vehicle.mass_kg == pytest.approx(1.08 * da.CRAZYFLIE_PAPER.mass_kg, rel=0.002)
    assert fit.residual_rms[1] < fit.residual_rms[0]


def test_calibration_on_the_model_itself_changes_nothing(tmp_path):
    fit = calibrate(_logs(tmp_path, None, noise=0.0))
    assert all(f == pytest.approx(1.0, abs=1e-6) for f in fit.factors.values()), fit.factors
    assert fit.residual_rms[1] < 1e-6  # noiseless logs of the model: the model predicts every step


def test_calibrate_and_plan_for_the_fitted_vehicle_from_the_command_line(tmp_path, capsys):
    logs = _logs(tmp_path, Perturbation(drag=1.5))
    out = tmp_path / "cal.json"
    assert main(["calibrate", *map(str, logs), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["factors"]["k_d"] == pytest.approx(1.5, rel=0.02) and doc["start_vehicle"] == "crazyflie-paper"
    assert "calibrated on" in capsys.readouterr().out
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps({"points": KEYFRAMES[0]}))
    assert main(["plan", str(kf), "--planner", "pgd", "--vehicle", str(out), "--out", str(tmp_path / "p.json")]) == 2
    assert "--vehicle needs --planner exact" in capsys.readouterr().err


def test_bad_logs_are_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n")
    with pytest.raises(InputError, match="not a flight log"):
        read_log(bad)
    with pytest.raises(InputError, match="cannot read"):
        read_log(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="at least one"):
        calibrate([])
    with pytest.raises(InputError, match="calibration fits"):
        calibrate([(np.zeros((5, 17)), np.zeros((5, 4)), 0.01)], fit=("thrust",))


def test_calibration_fits_the_wind_the_logs_were_flown_in(tmp_path, capsys):
    truth = Perturbation(drag=1.4, wind_m_s=(2.0, -1.0, 0.0))
    fit = calibrate(_logs(tmp_path, truth), fit_wind=True)
    assert fit.wind_fitted and fit.wind_m_s == pytest.approx((2.0, -1.0, 0.0), abs=0.05)
    assert fit.factors["parasitic_drag_xy"] == pytest.approx(1.4, rel=0.03)
    still = calibrate(_logs(tmp_path, truth))  # told still air, the fit must explain the wind otherwise
    assert not still.wind_fitted and still.wind_m_s == (0.0, 0.0, 0.0) and still.residual_rms[1] > 2 * fit.residual_rms[1]
    out = tmp_path / "cal.json"
    assert main(["calibrate", *map(str, _logs(tmp_path, truth)), "--fit-wind", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["wind_m_s"] == pytest.approx([2.0, -1.0, 0.0], abs=0.05)
    assert "wind (" in capsys.readouterr().out


def test_the_exact_planner_plans_for_a_given_wind(tmp_path, capsys):
    points = KEYFRAMES[0]
    windy = da.plan(points, planner="exact", wind=(3.0, 0.0, 0.0), iterations=40)
    assert windy.model["wind_m_s"] == [3.0, 0.0, 0.0] and windy.closed_loop.wind == (3.0, 0.0, 0.0)
    flown = da.simulate(windy, motor_noise=0)  # in the loop it was planned for: that wind
    assert windy.status["tracking_cost_true"] == pytest.approx(flown.cost(0.0), rel=1e-9)
    minsnap = da.simulate(da.plan(points), motor_noise=0, perturbation={"wind_m_s": (3, 0, 0)})
    assert windy.objective["snap"] + 1e4 * flown.cost(0.0) < da.plan(points).objective["snap"] + 1e4 * minsnap.cost(0.0)
    with pytest.raises(InputError, match="exact planner"):
        da.plan(points, planner="pgd", wind=(3, 0, 0))
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps({"points": points}))
    assert main(["plan", str(kf), "--planner", "minsnap", "--wind", "3,0,0", "--out", str(tmp_path / "p.json")]) == 2
    assert "--wind needs --planner exact" in capsys.readouterr().err
