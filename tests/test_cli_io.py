"""Files, the command line and bad input (see docs/interfaces.md): exit 2, one error line, no output file."""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import dragaware as da
from dragaware import io
from dragaware.cli import main

GOOD = {"points": [[0, 0, 0], [1, 2, 0.5], [2, 0, 1], [3, 1, 1]], "yaw": [0, 0.3, 0, -0.2], "v_avg": 2.0}


def _write(tmp_path, name, content):
    p = tmp_path / name
    p.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(p)


def _run_cli(args, capsys):
    code = main(args)
    err = capsys.readouterr().err
    return code, err


def test_plan_and_simulate_roundtrip(tmp_path, capsys):
    kf = _write(tmp_path, "kf.json", GOOD)
    plan_path, csv_path = tmp_path / "plan.json", tmp_path / "cf.csv"
    assert main(["plan", kf, "--out", str(plan_path), "--crazyflie-csv", str(csv_path)]) == 0
    plan = da.Plan.load(plan_path)
    obj = json.loads(plan_path.read_text())
    assert obj["format"] == "dragaware.plan/1" and len(obj["segments"]) == 3 and len(obj["segments"][0]["x"]) == 8
    np.testing.assert_allclose(plan.t_keyframes, obj["t_keyframes"])
    direct = da.plan(GOOD["points"], GOOD["yaw"])
    np.testing.assert_array_equal(plan.vector(), direct.vector())
    assert plan.coefficients.shape == (3, 4, 8) and plan.vector().shape == (96,)
    rows = list(csv.reader(csv_path.open()))
    assert rows[0][:3] == ["Duration", "x^0", "x^1"] and rows[0][-1] == "yaw^7" and len(rows) == 4
    np.testing.assert_allclose([float(v) for v in rows[1][1:9]], plan.coefficients[0, 0])

    log, summ = tmp_path / "log.csv", tmp_path / "summary.json"
    assert main(["simulate", str(plan_path), "--out", str(log), "--summary", str(summ), "--motor-noise", "0"]) == 0
    header = log.read_text().splitlines()[0].split(",")
    assert header == io.LOG_COLUMNS
    data = np.loadtxt(log, delimiter=",", skiprows=1)
    run = da.simulate(plan, motor_noise=0.0)
    assert data.shape == (len(run.t), len(io.LOG_COLUMNS)) and len(io.LOG_COLUMNS) == 35 and data[0, 0] == 0.0
    s = json.loads(summ.read_text())
    assert set(s["cost"]) == {"0", "0.1", "0.5", "1"} and not s["crashed"]
    assert s["position_error"] == pytest.approx(run.position_error, rel=1e-12)
    assert s["cost"]["0.1"] == pytest.approx(run.cost(0.1), rel=1e-12)
    # the position error column agrees with the log
    assert run.position_error == pytest.approx(np.sum((data[:, 1:4] - data[:, 18:21]) ** 2), rel=1e-6)
    np.testing.assert_allclose(data[:, 31:35], np.stack([run.sample(f"eta_cmd{i}") for i in range(1, 5)], axis=1), rtol=1e-9)


def test_default_noise_is_the_presets_and_seeded(tmp_path):
    plan = da.plan(GOOD["points"])
    a = da.simulate(plan, motor_noise=None, seed=1)
    b = da.simulate(plan, motor_noise=None, seed=1)
    c = da.simulate(plan, motor_noise=0.0)
    assert a.motor_noise == 100.0 and a.position_error == b.position_error != c.position_error


BAD_KEYFRAMES = {
    "nonfinite": '{"points": [[0, 0, 0], [1, NaN, 0]]}',
    "infinite": '{"points": [[0, 0, 0], [1, 1e999, 0]]}',
    "one_keyframe": {"points": [[0, 0, 0]]},
    "coincident": {"points": [[0, 0, 0], [0, 0, 0.001], [1, 1, 1]]},
    "yaw_length": {"points": [[0, 0, 0], [1, 1, 1]], "yaw": [0]},
    "v_avg_zero": {"points": [[0, 0, 0], [1, 1, 1]], "v_avg": 0},
    "v_avg_negative": {"points": [[0, 0, 0], [1, 1, 1]], "v_avg": -1},
    "v_avg_string": {"points": [[0, 0, 0], [1, 1, 1]], "v_avg": "fast"},
    "wrong_shape": {"points": [[0, 0], [1, 1]]},
    "wrong_type": {"points": "here"},
    "ragged": {"points": [[0, 0, 0], [1, 1]]},
    "not_object": "[1, 2, 3]",
    "truncated": '{"points": [[0, 0, 0], [1, 1',
    "no_points": {"yaw": [0, 0]},
    "unknown_key": {"points": [[0, 0, 0], [1, 1, 1]], "speed": 3},
}


@pytest.mark.parametrize("case", sorted(BAD_KEYFRAMES))
def test_bad_keyframes_exit_2_without_output(case, tmp_path, capsys):
    kf = _write(tmp_path, "kf.json", BAD_KEYFRAMES[case])
    out = tmp_path / "plan.json"
    code, err = _run_cli(["plan", kf, "--out", str(out)], capsys)
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert not out.exists() and os.listdir(tmp_path) == ["kf.json"]


def test_plan_flags_verify_and_optimizer(tmp_path, capsys):
    kf = _write(tmp_path, "kf.json", GOOD)
    for flags, verified in (([], True), (["--no-verify"], False)):
        out = tmp_path / f"p{len(flags)}.json"
        assert main(["plan", kf, "--planner", "pgd", *flags, "--out", str(out)]) == 0
        assert ("verify" in json.loads(out.read_text())["status"]) is verified
    for name, recipe in (("bundled:0.1", "planner-aware"), ("paper:0", "paper")):  # shipped models by name
        out = tmp_path / f"{recipe}.json"
        assert main(["plan", kf, "--planner", "pgd", "--model", name, "--out", str(out)]) == 0
        rho = float(name.split(":")[1])
        assert json.loads(out.read_text())["model"]["path"] == str(da.bundled_model(rho, recipe).resolve())
    for bad in ("bundled:0.3", "paper:x"):
        code, err = _run_cli(["plan", kf, "--planner", "pgd", "--model", bad, "--out", str(tmp_path / "bad.json")], capsys)
        assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and not (tmp_path / "bad.json").exists()
    out = tmp_path / "exact.json"
    assert main(["plan", kf, "--planner", "exact", "--optimizer", "ipopt", "--out", str(out)]) == 0
    assert "trials" not in json.loads(out.read_text())["status"]["message"]


def test_bad_plans_and_arguments(tmp_path, capsys):
    good_plan = tmp_path / "plan.json"
    assert main(["plan", _write(tmp_path, "kf.json", GOOD), "--out", str(good_plan)]) == 0
    obj = json.loads(good_plan.read_text())
    cases = {
        "missing": ["simulate", str(tmp_path / "nope.json"), "--out", str(tmp_path / "l.csv")],
        "other_format": ["simulate", _write(tmp_path, "o.json", {**obj, "format": "other/1"}), "--out", str(tmp_path / "l.csv")],
        "truncated": ["simulate", _write(tmp_path, "t.json", good_plan.read_text()[:200]), "--out", str(tmp_path / "l.csv")],
        "bad_segments": ["simulate", _write(tmp_path, "b.json", {**obj, "segments": [{"duration": 1}]}), "--out", str(tmp_path / "l.csv")],
        "nonfinite_noise": ["simulate", str(good_plan), "--motor-noise", "nan", "--out", str(tmp_path / "l.csv")],
        "negative_noise": ["simulate", str(good_plan), "--motor-noise", "-1", "--out", str(tmp_path / "l.csv")],
        "unknown_controller": ["simulate", str(good_plan), "--controller", "pid", "--out", str(tmp_path / "l.csv")],
        "unknown_planner": ["plan", _write(tmp_path, "k2.json", GOOD), "--planner", "magic", "--out", str(tmp_path / "p2.json")],
        "missing_out": ["plan", _write(tmp_path, "k3.json", GOOD)],
        "bad_v_avg": ["plan", _write(tmp_path, "k4.json", GOOD), "--v-avg", "inf", "--out", str(tmp_path / "p3.json")],
        "folder_is_a_file": ["plan", _write(tmp_path, "k5.json", GOOD), "--out", str(tmp_path / "k5.json" / "p.json")],
        "no_verify_minsnap": ["plan", _write(tmp_path, "k6.json", GOOD), "--no-verify", "--out", str(tmp_path / "p4.json")],
        "optimizer_pgd": ["plan", _write(tmp_path, "k7.json", GOOD), "--planner", "pgd", "--optimizer", "bfgs",
                          "--out", str(tmp_path / "p5.json")],
    }
    for name, args in cases.items():
        before = set(os.listdir(tmp_path))
        code, err = _run_cli(args, capsys)
        assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, (name, err)
        assert set(os.listdir(tmp_path)) == before, name


def test_console_script_prints_no_traceback(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "dragaware")
    proc = subprocess.run([exe, "plan", str(tmp_path / "missing.json"), "--out", str(tmp_path / "p.json")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr
    assert subprocess.run([exe, "--help"], capture_output=True).returncode == 0


def test_api_validates_like_the_cli():
    with pytest.raises(da.InputError):
        da.plan([[0, 0, 0]])
    with pytest.raises(da.InputError):
        da.simulate(da.plan(GOOD["points"]), controller="nope")
    with pytest.raises(da.InputError):
        da.simulate(da.plan(GOOD["points"])).cost(0.3)


def test_demo_writes_report(tmp_path, capsys):
    from dragaware.demo import run_demo

    s = run_demo(tmp_path / "demo")
    names = set(os.listdir(tmp_path / "demo"))
    assert {"path_3d.png", "position_error.png", "rotor_speeds.png", "report.md", "summary.json"} <= names
    assert s["min-snap + se3"]["saturated_fraction"] > 0.05  # the bundled keyframes saturate the rotors
    out = capsys.readouterr().out
    assert "se3-drag" in out and "ipopt (drag-aware) + se3" in out
    assert set(s["plans"]) == {"minsnap", "pgd", "ipopt", "pgd-model-only"} and len(s) == 6
    for name in ("minsnap", "pgd", "ipopt", "pgd-model-only"):
        assert (tmp_path / "demo" / f"plan_{name}.json").exists()
    report = (tmp_path / "demo" / "report.md").read_text()
    assert "| ipopt (drag-aware) + se3 |" in report and "| pgd verified on the model only + se3 |" in report
    assert "uncertainty set `crazyflie`" in report and "verification (the default" in out


def test_api_and_cli_fly_with_the_same_default_motor_noise(tmp_path):
    plan = da.plan(GOOD["points"])
    default = da.simulate(plan)
    assert default.motor_noise == da.CRAZYFLIE_PAPER.motor_noise_std > 0  # the preset's, seeded 0
    assert default.position_error == da.simulate(plan, motor_noise=None, seed=0).position_error
    assert default.position_error != da.simulate(plan, motor_noise=0).position_error
    path, log, summary = tmp_path / "p.json", tmp_path / "log.csv", tmp_path / "s.json"
    plan.save(path)
    assert main(["simulate", str(path), "--out", str(log), "--summary", str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["motor_noise"] == default.motor_noise and s["seed"] == 0
    assert s["position_error"] == pytest.approx(default.position_error, rel=1e-12)
