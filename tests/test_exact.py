"""The exact planner: the simulated flight as a CasADi function, its gradient, and the plans."""

import casadi as ca
import numpy as np
import pytest

import dragaware as da
from dragaware import spline
from dragaware import planners as pl
from dragaware.planners.exact import flight_function
from dragaware.sim.closed_loop import ClosedLoop
from dragaware.sim.rollout import SUMMARY_ONLY, rollout
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.vehicle import CRAZYFLIE_PAPER


def _problem(seed, index, config=SamplerConfig.test_set()):
    pts, yaw = sample_keyframes(config, seed, index)
    d = spline.time_allocation(pts, 2.0)
    return pl.planning_problem(pts[None], yaw[None], d[None])


@pytest.mark.parametrize("controller", ["se3", "se3-drag"])
def test_flight_function_equals_the_simulator(controller):
    saturating = 0
    for i in range(6):
        prob = _problem(2000, i, SamplerConfig())  # training distribution: yaw too
        C = spline.vector_to_coefficients(prob.c0, 3)
        sim = rollout(C, prob.durations, ClosedLoop(CRAZYFLIE_PAPER, controller), None, (0.0, 0.5), SUMMARY_ONLY)
        if sim.crashed[0]:
            continue
        saturating += sim.saturated_fraction[0] > 0
        labels, pos = flight_function(ClosedLoop(CRAZYFLIE_PAPER, controller), prob.durations[0], (0.0, 0.5))(prob.c0[0])
        np.testing.assert_allclose(np.asarray(labels).ravel(), sim.labels[0], rtol=1e-9)
        assert float(pos) == pytest.approx(sim.position_error[0], rel=1e-9)
    assert saturating >= 1  # the clipping is exercised too


def test_gradient_matches_central_differences_on_a_calm_flight():
    pts = np.array([[0.0, 0.0, 0.0], [0.6, 0.3, 0.1], [1.0, 0.8, 0.2], [1.2, 1.4, 0.1]])
    d = spline.time_allocation(pts, 1.0)
    prob = pl.planning_problem(pts[None], np.zeros((1, 4)), d[None])
    sim = rollout(spline.vector_to_coefficients(prob.c0, 3), d[None], options=SUMMARY_ONLY)
    assert sim.saturated_fraction[0] == 0
    f = flight_function(ClosedLoop(CRAZYFLIE_PAPER, "se3"), d, (0.1,))
    c = ca.MX.sym("c", prob.c0.shape[1])
    grad = ca.Function("grad", [c], [ca.gradient(f(c)[0][0], c)])
    g = np.asarray(grad(prob.c0[0])).ravel()
    rng = np.random.default_rng(0)
    for _ in range(4):
        v = prob.N[0] @ rng.normal(size=prob.N.shape[2])  # feasible directions, normalised-time scaled
        v /= np.abs(v).max()
        h = 1e-5
        fd = (float(f(prob.c0[0] + h * v)[0][0]) - float(f(prob.c0[0] - h * v)[0][0])) / (2 * h)
        assert g @ v == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_exact_plans_meet_the_constraints_and_lower_the_true_objective():
    pts, yaw = sample_keyframes(SamplerConfig.test_set(), 2000, 3)
    plan = da.plan(pts, yaw, planner="exact", iterations=15, verify=True)
    A, b = spline.constraint_system(pts[None], yaw[None], plan.durations[None])
    assert np.abs(A[0] @ plan.vector() - b[0]).max() <= 1e-9 * (np.abs(b[0]).max() + 1)
    st = plan.status
    assert st["objective"] < st["minsnap_objective"] and not st["fallback"]
    assert st["verify"]["kept"] == "candidate" and plan.model["exact"] is True
    true = rollout(plan.coefficients, plan.durations[None], options=SUMMARY_ONLY).cost(0.0)[0]
    assert st["tracking_cost_true"] == pytest.approx(true, rel=1e-12)


def test_learned_vs_exact_experiment_runs(tmp_path):
    from dragaware.experiments import learned_vs_exact as exp
    rows, table = exp.run(n=1, seed=9, out=tmp_path, noise_seeds=1, progress=False)
    names = [r["method"] for r in rows]
    assert names[0] == "minsnap" and "exact rho_bar=0" in names and len(names) == 13
    assert all(np.isfinite(r["median_ratio"]) for r in rows)
    for name in ("rows.csv", "table.md", "results.json", "boxplot.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_bfgs_never_ends_above_its_start_and_a_batch_plans_as_its_sets_do():
    from dragaware.planners.bfgs import solve_bfgs
    from dragaware.planners.verdict import true_objective
    from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP

    kf = [sample_keyframes(SamplerConfig.test_set(), 2001, i) for i in range(4)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    prob = pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    C, info = solve_bfgs(prob, PAPER_CLOSED_LOOP, 0.0, 1e4, max_iter=40, second_start_after=0)
    J0 = true_objective(prob, prob.c0, PAPER_CLOSED_LOOP, 0.0, 1e4)[0]
    J = true_objective(prob, C, PAPER_CLOSED_LOOP, 0.0, 1e4)[0]
    assert (J < J0).all() and (info["iterations"] <= 2 * 40).all()  # 40 trial points per start
    for start in ("gauss-newton", "identity"):  # the better of the two starts is kept
        Cs, _ = solve_bfgs(prob, PAPER_CLOSED_LOOP, 0.0, 1e4, max_iter=40, starts=(start,))
        assert (J <= true_objective(prob, Cs, PAPER_CLOSED_LOOP, 0.0, 1e4)[0]).all()
    assert np.abs(np.einsum("bij,bj->bi", prob.A, C) - prob.b).max() <= 1e-9 * (np.abs(prob.b).max() + 1)
    for i in (0, 3):
        Ci, _ = solve_bfgs(prob.take([i]), PAPER_CLOSED_LOOP, 0.0, 1e4, max_iter=40, second_start_after=0)
        np.testing.assert_allclose(Ci[0], C[i], rtol=1e-9, atol=1e-12)


def test_the_second_start_runs_only_on_the_sets_where_the_first_run_wanders():
    from dragaware.planners.bfgs import solve_bfgs
    from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP

    kf = [sample_keyframes(SamplerConfig.test_set(), 2002, i) for i in range(6)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    prob = pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    kw = dict(rho_bar=0.0, weight=1e4, max_iter=60)
    both, _ = solve_bfgs(prob, PAPER_CLOSED_LOOP, second_start_after=0, **kw)
    first, first_info = solve_bfgs(prob, PAPER_CLOSED_LOOP, starts=("gauss-newton",), **kw)
    K = int(np.median(first_info["iterations"]))
    staged, info = solve_bfgs(prob, PAPER_CLOSED_LOOP, second_start_after=K, **kw)
    wandered = first_info["iterations"] > K
    assert wandered.any() and not wandered.all()
    np.testing.assert_allclose(staged[wandered], both[wandered], rtol=1e-9, atol=1e-12)  # as in lockstep
    np.testing.assert_allclose(staged[~wandered], first[~wandered], rtol=1e-9, atol=1e-12)  # the first run alone
    assert (info["iterations"][~wandered] == first_info["iterations"][~wandered]).all()
    assert (info["iterations"][wandered] > first_info["iterations"][wandered]).all()


def test_a_wandering_bfgs_run_continues_by_levenberg_marquardt_and_never_ends_above_its_switch():
    from dragaware.planners.bfgs import solve_bfgs
    from dragaware.planners.verdict import true_objective
    from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP

    kf = [sample_keyframes(SamplerConfig.test_set(), 2003, i) for i in (0, 1)]  # set 1's BFGS run wanders
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    prob = pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))
    kw = dict(rho_bar=0.0, weight=1e4, starts=("gauss-newton",))
    C, info = solve_bfgs(prob, PAPER_CLOSED_LOOP, max_iter=60, switch_after=20, **kw)
    bfgs, bfgs_info = solve_bfgs(prob, PAPER_CLOSED_LOOP, max_iter=60, **kw)
    at_switch, _ = solve_bfgs(prob, PAPER_CLOSED_LOOP, max_iter=20, **kw)  # BFGS's point when it hands over
    assert bfgs_info["iterations"][0] < 20 < bfgs_info["iterations"][1]
    np.testing.assert_array_equal(C[0], bfgs[0])  # a run that ends before the switch is BFGS's alone
    assert "Levenberg-Marquardt" in info["message"][1] and "Levenberg-Marquardt" not in info["message"][0]
    assert 20 < info["iterations"][1] <= 60
    J = lambda c: true_objective(prob.take([1]), c[None], PAPER_CLOSED_LOOP, 0.0, 1e4)[0][0]  # noqa: E731
    assert J(C[1]) < J(at_switch[1])  # accepted steps only lower the true objective
    assert np.abs(np.einsum("bij,bj->bi", prob.A, C) - prob.b).max() <= 1e-9 * (np.abs(prob.b).max() + 1)
    alone, _ = solve_bfgs(prob.take([1]), PAPER_CLOSED_LOOP, max_iter=60, switch_after=20, **kw)
    np.testing.assert_allclose(alone[0], C[1], rtol=1e-9, atol=1e-12)  # a batch plans as its sets do


def test_the_first_optimizer_stays_selectable_and_options_are_checked():
    pts, yaw = sample_keyframes(SamplerConfig.test_set(), 2000, 3)
    plan = da.plan(pts, yaw, planner="exact", optimizer="ipopt", iterations=5)
    assert plan.status["iterations"] <= 5 and "trial" not in plan.status["message"]
    fast = da.plan(pts, yaw, planner="exact", iterations=30)
    assert "trials" in fast.status["message"] and fast.status["objective"] < fast.status["minsnap_objective"]
    with pytest.raises(ValueError, match="optimizer"):
        pl.ExactOptions("newton")
    with pytest.raises(ValueError, match="second_start_after must be a non-negative integer"):
        pl.ExactOptions(second_start_after=-1)
    with pytest.raises(ValueError, match="switch_after must be a non-negative integer"):
        pl.ExactOptions(switch_after=-1)
    with pytest.raises(da.InputError, match="optimizer"):
        da.plan(pts, yaw, planner="pgd", optimizer="bfgs")
    with pytest.raises(TypeError, match="ExactPenalty"):
        pl.solve_exact(_problem(2000, 3), pl.ZeroPenalty(), 1.0)


def test_without_a_compiler_the_exact_planner_warns_and_uses_ipopt(monkeypatch):
    from dragaware.planners import exact

    def no_compiler(*args, **kwargs):
        raise RuntimeError("no C compiler found (set CC or install gcc)")

    monkeypatch.setattr(exact, "solve_bfgs", no_compiler)
    pts, yaw = sample_keyframes(SamplerConfig.test_set(), 2000, 3)
    with pytest.warns(RuntimeWarning, match="optimizer='ipopt'"):
        plan = da.plan(pts, yaw, planner="exact", iterations=3)
    assert plan.status["iterations"] <= 50 and "trial" not in plan.status["message"]
