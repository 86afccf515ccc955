"""The full and relaxed OCPs: dynamics defects against RotorPy, constraints, the rho sweep, OCP.json."""

import json

import numpy as np
import pytest

from dragaware import dynamics, spline
from dragaware.cli import main
from dragaware.errors import InputError
from dragaware.ocp.full import solve_full
from dragaware.ocp.grid import keyframe_grid
from dragaware.ocp.objective import paper_objective
from dragaware.ocp.relaxed import rho_sweep, solve_relaxed
from dragaware.vehicle import CRAZYFLIE_PAPER

POINTS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.3], [1.5, 0.8, 0.3]])  # 1 m apart: 100 intervals
YAW = np.zeros(3)


@pytest.fixture(scope="module")
def full():
    return solve_full(POINTS, YAW)


@pytest.fixture(scope="module")
def sweep():
    return rho_sweep(POINTS, YAW, (1.0, 100.0, 1e4))


def _worst_defects(solution, every=1):
    from dragaware.ocp.defects import rotorpy_defects as defects

    d = defects(solution, every)
    return d["position_m"], d["velocity_m_s"], d["rotor_speed_rad_s"]


def test_grid_puts_every_keyframe_on_a_grid_point():
    d = np.array([0.504, 0.75, 1.0])
    g = keyframe_grid(d)
    assert g.intervals.tolist() == [50, 75, 100]
    np.testing.assert_allclose(g.t[g.keyframe_index], spline.knot_times(d), atol=1e-12)
    np.testing.assert_allclose(np.diff(g.t), g.h, atol=1e-12)


def test_objective_of_hovering_is_the_effort_of_its_thrust():
    g = keyframe_grid([0.3, 0.2])
    x = dynamics.hover_state(CRAZYFLIE_PAPER, (1.0, 2.0, 3.0), 0.4)
    X = np.tile(x[:, None], (1, g.N + 1))
    U = np.full((4, g.N), CRAZYFLIE_PAPER.hover_rotor_speed)
    out = paper_objective(CRAZYFLIE_PAPER, g, X, U)
    thrust = CRAZYFLIE_PAPER.mass_kg * CRAZYFLIE_PAPER.gravity
    assert out["snap"] < 1e-12 and out["yaw_rate"] < 1e-20
    assert out["effort"] == pytest.approx(g.N * thrust**2, rel=1e-9)


def test_full_ocp_converges_meets_keyframes_and_bounds(full):
    assert full.status["success"], full.status
    assert full.keyframe_miss() <= 1e-6
    assert full.U.min() >= CRAZYFLIE_PAPER.rotor_speed_min - 1e-9
    assert full.U.max() <= CRAZYFLIE_PAPER.rotor_speed_max + 1e-9
    np.testing.assert_allclose(full.X[dynamics.V, -1], 0, atol=1e-8)
    np.testing.assert_allclose(full.X[:, 0], dynamics.hover_state(CRAZYFLIE_PAPER, POINTS[0], 0.0), atol=1e-8)


def test_full_ocp_states_follow_rotorpy(full):
    pos, vel, eta = _worst_defects(full)
    assert pos <= 1e-5 and vel <= 1e-4 and eta <= 1.0, (pos, vel, eta)


def test_relaxed_ocp_sweep(sweep, full):
    A, b = spline.constraint_system(POINTS[None], YAW[None], spline.time_allocation(POINTS, 2.0)[None])
    gaps = []
    for s in sweep:
        assert s.status["success"], s.status
        c = spline.coefficients_to_vector(s.coefficients)
        assert np.abs(A[0] @ c - b[0]).max() <= 1e-9 * (np.abs(b[0]).max() + 1)
        gaps.append(s.objective["relaxed"]["gap"])
    # the whole gap does not grow with rho (a single component, such as position's, may). From
    # rho = 100 to 1e4 the spline's gap barely moves (it is near the smallest a spline in A c = b
    # reaches), and at rho = 1e4 the objective is 1e4 gaps: IPOPT's relative tolerance leaves the
    # gap about 2e-4 relatively (3 sub-steps: 146,960 at rho = 100, 146,988 at 1e4)
    assert gaps[0] > gaps[1] and gaps[2] <= gaps[1] * (1 + 1e-3), gaps
    pos, vel, eta = _worst_defects(sweep[-1], every=3)
    assert pos <= 1e-5 and vel <= 1e-4 and eta <= 1.0, (pos, vel, eta)


@pytest.fixture(scope="module")
def grid_relaxations(full):
    """The exact relaxation at rho = 1e6, 1e4, 1e2, the first started from the full optimum with
    r = y(x), each next from the last (as experiments/relaxation_limit.py sweeps: 28.5 s on 2
    cores, against 39.7 s with each started from the full optimum, to the same values within 3.4e-5)."""
    out, last = {}, full
    for rho in (1e6, 1e4, 1e2):
        out[rho] = last = solve_relaxed(POINTS, YAW, rho, reference="grid", warm_start=last)
    return out


def test_grid_relaxation_is_below_the_full_ocp_and_tends_to_it(full, grid_relaxations):
    V_F = full.objective["value"]
    values, gaps = [], []
    for rho, s in sorted(grid_relaxations.items()):
        assert s.status["success"], s.status
        assert s.objective["value"] <= V_F * (1 + 1e-6), (rho, s.objective["value"], V_F)  # P1
        values.append(s.objective["value"])
        gaps.append(s.objective["parts"]["gap"])
        assert s.status["reference_keyframe_miss_m"] <= 1e-9  # r in R_h
    assert values == sorted(values) and gaps == sorted(gaps, reverse=True), (values, gaps)  # P2
    assert (V_F - values[-1]) / V_F <= 1e-3  # rho = 1e6
    assert values[0] < 0.5 * V_F  # and the relaxation is not trivially tight


def test_tie_multipliers_are_per_unscaled_row(full, monkeypatch):
    # the tie's acceleration rows are weighted (layered.TIE_SCALE); solved again from the optimum
    # with every row at weight 1, the reported multipliers must be the same numbers
    from dragaware.ocp.transcription import FROM_OPTIMUM_OPTIONS as POLISH  # from an optimum, to tol 1e-9
    from dragaware.ocp import layered

    assert layered.TIE_SCALE["a"] != 1
    scaled = solve_full(POINTS, YAW, warm_start=full, ipopt_options=POLISH)
    monkeypatch.setattr(layered, "TIE_SCALE", {})
    unscaled = solve_full(POINTS, YAW, warm_start=scaled, ipopt_options=POLISH)
    assert scaled.status["success"] and unscaled.status["success"], (scaled.status, unscaled.status)
    assert abs(unscaled.objective["value"] - scaled.objective["value"]) <= 1e-8 * scaled.objective["value"]
    for name, sl in layered.COMPONENTS.items():
        a, b = scaled.extra["multipliers"]["tie"][sl], unscaled.extra["multipliers"]["tie"][sl]
        assert np.abs(a - b).max() <= 1e-3 * np.abs(b).max(), name


def test_l1_relaxation_is_exact_above_the_largest_multiplier(full):
    rho_star = max(full.extra["multipliers"]["tie_max"].values())
    assert rho_star > 0
    V_F = full.objective["value"]
    above = solve_relaxed(POINTS, YAW, 2 * rho_star, reference="grid", penalty="l1", warm_start=full)
    assert above.status["success"] and abs(above.objective["value"] - V_F) <= 1e-6 * V_F
    # the same minimiser: p, v, a to 1e-6; the yaw, which its small cost pins down only loosely, to 1e-3 rad
    np.testing.assert_allclose(above.extra["reference"][:9], full.extra["reference"][:9], atol=1e-6)
    np.testing.assert_allclose(above.extra["reference"][9], full.extra["reference"][9], atol=1e-3)
    below = solve_relaxed(POINTS, YAW, 0.05 * rho_star, reference="grid", penalty="l1", warm_start=full)
    assert below.objective["value"] < (1 - 1e-3) * V_F  # below the threshold the penalty is not exact


def test_spline_relaxation_is_above_the_grid_one(grid_relaxations):
    # each started from the other's solution, at rho = 1e2: measured side by side from the grid
    # solutions started at the full optimum, the solve back to the grid took 332 iterations there
    # (31 s on 2 cores, loaded) and 815 at 1e4 (70 s)
    grid = grid_relaxations[1e2]
    spl = solve_relaxed(POINTS, YAW, 1e2, reference="spline", warm_start=grid)
    assert spl.status["success"], spl.status
    assert spl.objective["value"] >= grid.objective["value"] * (1 - 1e-6)  # P4
    back = solve_relaxed(POINTS, YAW, 1e2, reference="grid", warm_start=spl)
    assert back.objective["value"] <= spl.objective["value"] * (1 + 1e-6)


def test_full_ocp_reference_is_its_state_trajectory(full):
    from dragaware.ocp.layered import trajectory_of_states

    np.testing.assert_allclose(full.extra["reference"], trajectory_of_states(CRAZYFLIE_PAPER, full.X), atol=1e-7)
    assert full.objective["value"] == pytest.approx(full.objective["objective"], rel=1e-6)  # C_h(y(x)) + E


def test_ocp_cli_writes_the_contract_and_reports_non_convergence(tmp_path, capsys):
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps({"points": POINTS.tolist()}))
    out = tmp_path / "ocp.json"
    assert main(["ocp", str(kf), "--max-iter", "3", "--quiet", "--out", str(out)]) == 0
    assert "NOT converged" in capsys.readouterr().out
    obj = json.loads(out.read_text())
    assert obj["format"] == "dragaware.ocp/1" and obj["kind"] == "full"
    assert obj["status"]["success"] is False and obj["status"]["message"] == "Maximum_Iterations_Exceeded"
    assert len(obj["multipliers"]["keyframes"]) == len(POINTS) and set(obj["multipliers"]["tie_max"]) == {"p", "v", "a", "yaw"}
    N = len(obj["control"]["eta_cmd"])
    assert len(obj["t"]) == N + 1 and all(len(obj["state"][k]) == N + 1 for k in ("x", "v", "q", "w", "eta"))
    assert main(["ocp", str(kf), "--relaxed", "--rho", "10", "--max-iter", "2", "--quiet", "--out", str(out)]) == 0
    rel = json.loads(out.read_text())
    assert rel["kind"] == "relaxed" and rel["rho"] == 10 and len(rel["segments"]) == 2
    assert rel["reference"]["segments"] == rel["segments"] and rel["objective"]["relaxed"]["reference"] == "spline"
    assert main(["ocp", str(kf), "--relaxed", "--reference", "grid", "--penalty", "l1", "--rho", "10", "--max-iter", "2",
                 "--quiet", "--out", str(out)]) == 0
    rel = json.loads(out.read_text())
    assert rel["objective"]["relaxed"]["reference"] == "grid" and rel["objective"]["relaxed"]["penalty"] == "l1"
    first = rel["status"]["continuation"]  # the full OCP solved first (coarse and fine, 2 iterations each), then this
    assert first["iterations"] == 4 and rel["status"]["iterations"] == 4 + 2 and "full OCP" in rel["status"]["guess"]
    assert len(rel["reference"]["p"]) == N + 1 and "segments" not in rel and "segments" not in rel["reference"]
    assert main(["ocp", str(kf), "--rho", "10", "--out", str(out)]) == 2
    assert "error: --rho needs --relaxed" in capsys.readouterr().err
    assert main(["ocp", str(kf), "--reference", "grid", "--out", str(out)]) == 2
    assert "error: --reference needs --relaxed" in capsys.readouterr().err


def test_ocp_comparison_experiment_runs(ocp_comparison_two_sets):
    rows, table, per_set, out = ocp_comparison_two_sets
    first = [r for r in rows if r["set"] == 0]
    assert [r["method"] for r in first] == ["minsnap", "minsnap+drag", "pgd", "ipopt", "pgd unverified", "learned converged",
                                            "exact", "relaxed spline rho=1", "full", "relaxed grid rho=1"]
    assert len(rows) == 20 and all(np.isfinite(float(r["paper_objective"])) for r in rows)
    assert "not converged" in per_set  # 3 IPOPT iterations: reported, not hidden
    import csv

    with open(out / "rows.csv") as fh:  # every row written, in order
        written = list(csv.DictReader(fh))
    assert [(int(r["set"]), r["method"]) for r in written] == [(r["set"], r["method"]) for r in rows]
    table_rows = [line for line in table.splitlines()[2:] if line.startswith("| ")]
    assert [line.split(" | ")[0][2:] for line in table_rows] == list(dict.fromkeys(r["method"] for r in rows))
    assert (out / "table.md").read_text() == table and (out / "objective_per_set.md").read_text() == per_set
    assert (out / "objective_vs_rho.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "config.json").read_text())["n"] == 2
    by = {r["method"]: r for r in first}
    lad = json.loads((out / "checks.json").read_text())["ladder"]
    gaps = lad["per_set"][0]["gap"]  # each step's gap from the rows themselves
    assert gaps["relaxation"] == pytest.approx(float(by["full"]["value"]) - float(by["relaxed grid rho=1"]["value"]))
    assert gaps["parameterisation"] == pytest.approx(float(by["relaxed spline rho=1"]["value"]) - float(by["relaxed grid rho=1"]["value"]))
    assert gaps["min-snap"] == pytest.approx(by["minsnap"]["paper_objective"] - by["pgd"]["paper_objective"])


def test_ocp_comparison_resumes_only_the_unfinished_sets(tmp_path, monkeypatch, ocp_comparison_two_sets):
    from conftest import OCP_COMPARISON_KW, but_times, copy_finished_sets
    from dragaware.errors import InputError
    from dragaware.experiments import ocp_comparison as exp

    rows, _, _, done = ocp_comparison_two_sets
    kw = {**OCP_COMPARISON_KW, "out": tmp_path}
    copy_finished_sets(done, tmp_path, [0])  # a run stopped after set 0
    solved = []
    real = exp.compare_one
    monkeypatch.setattr(exp, "compare_one", lambda i, *a: solved.append(i) or real(i, *a))
    resumed, _, _ = exp.run(n=2, resume=True, **kw)
    assert solved == [1]
    assert resumed[:10] == rows[:10]  # set 0 read back as it was written, times included
    assert but_times(resumed) == but_times(rows)  # set 1 as in a run in one go
    again, _, _ = exp.run(n=1, **kw)  # without resume, the finished sets are solved again
    assert solved == [1, 0] and but_times(again) == but_times(rows[:10])
    with pytest.raises(InputError, match="run with other settings"):
        exp.run(n=2, resume=True, **{**kw, "max_iter": 4})


def test_ocp_comparison_in_two_processes_equals_one_but_for_times(tmp_path, ocp_comparison_two_sets):
    from conftest import OCP_COMPARISON_KW, but_times
    from dragaware.experiments import ocp_comparison as exp

    two, _, _ = exp.run(n=2, out=tmp_path / "two", workers=2, **OCP_COMPARISON_KW)
    assert but_times(two) == but_times(ocp_comparison_two_sets[0]) and len(two) == 20


def test_relaxation_limit_experiment_runs(tmp_path):
    from dragaware.experiments import relaxation_limit as exp

    rows, table = exp.run(n=1, seed=5, out=tmp_path, rhos=(1e6, 1e5), max_iter=3, progress=False, example=False)
    assert len(rows) == 1 and rows[0]["all_converged"] is False  # 3 iterations: reported, not hidden
    assert "| 0 |" in table
    assert (tmp_path / "table.md").read_text() == table and len(table.splitlines()) == 3  # header, rule, set 0
    assert (tmp_path / "limit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "limit.json").read_text())
    assert [g["rho"] for g in data["sets"][0]["grid"]] == [1e5, 1e6] and len(data["sets"][0]["l1"]) == 4
    assert [s["rho"] for s in data["sets"][0]["spline"]] == [1e5, 1e6]  # whole decades
    assert (tmp_path / "sets" / "set_0000.json").is_file()
    again, _ = exp.run(n=1, seed=5, out=tmp_path, rhos=(1e6, 1e5), max_iter=3, progress=False, example=False, resume=True)
    assert again == rows  # read back, not solved again
    assert data["finished_sets"] == 1 and data["sets"][0]["full"]["polish"]["iterations"] >= 0
    # another run's limit.json (a committed one, say) seeds a new folder; of other settings it is refused
    moved, _ = exp.run(n=1, seed=5, out=tmp_path / "moved", rhos=(1e6, 1e5), max_iter=3, progress=False, example=False,
                       resume_from=tmp_path / "limit.json")
    assert moved == rows and not (tmp_path / "moved" / "sets" / "set_0000.json").exists()
    with pytest.raises(InputError, match="other settings"):
        exp.run(n=1, seed=5, out=tmp_path / "other", rhos=(1e6,), max_iter=3, progress=False, example=False,
                resume_from=tmp_path / "limit.json")


def test_the_default_guess_flies_the_exact_planner_s_plan():
    import dragaware as da
    from dragaware.ocp.guess import fly_on_grid, guess_reference, initial_guess
    from dragaware.planners.minsnap import minsnap_coefficients

    d = spline.time_allocation(POINTS, 2.0)
    grid = keyframe_grid(d)
    C_ms = minsnap_coefficients(POINTS[None], YAW[None], d[None])[0]
    C = guess_reference("exact", POINTS, YAW, 2.0, d, C_ms)
    np.testing.assert_array_equal(C, da.plan(POINTS, YAW, planner="exact", optimizer="bfgs-thorough").coefficients)
    assert not np.allclose(C, C_ms)
    X, U = initial_guess("exact", CRAZYFLIE_PAPER, grid, POINTS, YAW, C)
    X_ref, U_ref, _ = fly_on_grid(CRAZYFLIE_PAPER, grid, C)
    np.testing.assert_array_equal(X, X_ref)
    np.testing.assert_array_equal(U, U_ref)
    assert guess_reference("closed-loop", POINTS, YAW, 2.0, d, C_ms) is C_ms


def test_the_default_sub_steps_start_from_the_simulator_s_and_meet_rotorpy_closer(full):
    from dragaware.ocp.layered import COARSE_SUBSTEPS
    from dragaware.ocp.transcription import SUBSTEPS

    assert SUBSTEPS > COARSE_SUBSTEPS == 2  # the simulator's
    coarse = solve_full(POINTS, YAW, substeps=COARSE_SUBSTEPS)
    assert "coarse" not in coarse.status
    assert full.status["success"] and full.status["coarse"]["success"], full.status
    assert full.status["iterations"] > full.status["coarse"]["iterations"]  # both passes counted
    assert "then the 2-sub-step solution" in full.status["guess"]
    assert full.objective["value"] == pytest.approx(coarse.objective["value"], rel=1e-2)
    assert _worst_defects(full)[1] < 0.5 * _worst_defects(coarse)[1]  # velocity: RK4's error falls as h^4


def test_an_ocp_json_read_back_is_the_solution_that_was_written(full, tmp_path):
    from dragaware.ocp.solution import OCPSolution

    full.save(tmp_path / "full.json")
    back = OCPSolution.load(tmp_path / "full.json")
    assert back.kind == "full" and back.rho is None
    for name in ("points", "yaw", "X", "U"):
        np.testing.assert_array_equal(getattr(back, name), getattr(full, name))
    np.testing.assert_array_equal(back.extra["reference"], full.extra["reference"])
    np.testing.assert_array_equal(back.grid.intervals, full.grid.intervals)
    np.testing.assert_allclose(back.grid.durations, full.grid.durations, rtol=1e-14)
    assert back.objective == json.loads(json.dumps(full.objective)) and back.status["success"] == full.status["success"]
    assert back.extra["multipliers"]["tie_max"] == full.extra["multipliers"]["tie_max"]
    np.testing.assert_array_equal(back.extra["multipliers"]["tie"], full.extra["multipliers"]["tie"])
    obj = json.loads((tmp_path / "full.json").read_text())
    for broken in ({**obj, "format": "dragaware.plan/1"}, {**obj, "t": obj["t"][:-1]}, {**obj, "kind": "other"},
                   {k: v for k, v in obj.items() if k != "state"}):
        with pytest.raises(InputError):
            OCPSolution.from_dict(broken)


def test_ocp_cli_warm_starts_sweeps_and_refuses_another_problem_s_solution(full, tmp_path, capsys):
    kf, other = tmp_path / "kf.json", tmp_path / "other.json"
    kf.write_text(json.dumps({"points": POINTS.tolist(), "yaw": YAW.tolist()}))
    other.write_text(json.dumps({"points": (POINTS + 0.1).tolist()}))
    full.save(tmp_path / "full.json")
    warm = ["--warm-start", str(tmp_path / "full.json")]
    assert main(["ocp", str(other), "--relaxed", *warm, "--out", str(tmp_path / "x.json")]) == 2
    assert "error: the warm start was solved through other keyframes" in capsys.readouterr().err
    assert main(["ocp", str(kf), "--v-avg", "1.5", *warm, "--out", str(tmp_path / "x.json")]) == 2
    assert "is on another grid" in capsys.readouterr().err
    assert main(["ocp", str(kf), "--relaxed", "--rho", "10,10", "--out", str(tmp_path / "x.json")]) == 2
    assert "a rho is given twice" in capsys.readouterr().err
    assert main(["ocp", str(kf), "--cold", "--out", str(tmp_path / "x.json")]) == 2
    assert "--cold needs --relaxed" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()
    # a sweep of the grid form, from the largest rho down, the first from the warm start
    assert main(["ocp", str(kf), "--relaxed", "--reference", "grid", "--rho", "10,1e3", "--max-iter", "2", "--quiet",
                 *warm, "--out", str(tmp_path / "sweep.json")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("[1/2] relaxed OCP rho=1000 ") and "started from the given warm start" in lines[0]
    assert lines[1].startswith("[2/2] relaxed OCP rho=10 ") and "started from the solution at rho=1000" in lines[1]
    for rho, name in ((10, "sweep_rho10.json"), (1000, "sweep_rho1000.json")):
        obj = json.loads((tmp_path / name).read_text())
        assert obj["rho"] == rho and obj["kind"] == "relaxed" and obj["status"]["iterations"] == 2


def test_an_l1_solve_above_the_threshold_that_ends_above_its_exact_start_returns_the_start(full):
    import copy

    from dragaware.ocp.relaxed import _keep_the_exact_start

    rho = 2 * max(full.extra["multipliers"]["tie_max"].values())
    V_F = full.objective["value"]
    drifted = copy.deepcopy(full)  # stands in for an IPOPT result 1e-5 above the start
    drifted.objective["value"] = V_F * (1 + 1e-5)
    kept = _keep_the_exact_start(POINTS, YAW, rho, full, drifted, None, {})
    assert kept.kind == "relaxed" and kept.status["success"] and "a minimiser of the l1 relaxation" in kept.status["message"]
    assert abs(kept.objective["value"] - V_F) <= 1e-6 * V_F and kept.status["ipopt"]["value"] == drifted.objective["value"]
    np.testing.assert_allclose(kept.X, full.X, atol=1e-6)
    lower = copy.deepcopy(drifted)
    lower.objective["value"] = V_F * (1 - 1e-9)
    assert _keep_the_exact_start(POINTS, YAW, rho, full, lower, None, {}) is lower
