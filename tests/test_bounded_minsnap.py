"""Min-snap with RotorPy's midpoint bounds against RotorPy 3.0.0's MinSnap (cvxopt), on the paper's
training distribution, where 8% of the sets have an active bound."""

import json

import numpy as np
import pytest
from rotorpy.trajectories.minsnap import MinSnap

import dragaware as da
from conftest import meets_constraints
from dragaware import spline
from dragaware.cli import main
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.planners.bounded_minsnap import V_MAX, bounded_minsnap_coefficients
from dragaware.planners.minsnap import minsnap_coefficients


def _sets(n: int, seed: int):
    kf = [sample_keyframes(SamplerConfig(), seed, i) for i in range(n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    return pts, yaw, spline.time_allocation(pts, 2.0)


def test_bounded_minsnap_equals_rotorpy_where_bounds_are_active_and_where_not():
    pts, yaw, d = _sets(400, 777)
    C, active = bounded_minsnap_coefficients(pts, yaw, d)
    bound = active.any(axis=(1, 2))
    picked = np.concatenate([np.flatnonzero(bound)[:25], np.flatnonzero(~bound)[:25]])
    assert bound[picked].sum() >= 10 and len(picked) == 50
    worst = {True: 0.0, False: 0.0}
    for b in picked:
        ref = MinSnap(pts[b], yaw[b], v_avg=2.0, verbose=False)  # its defaults: v_max 3 m/s, yaw_rate_max 2 pi
        t = np.linspace(0.0, ref.t_keyframes[-1], 400)
        ours = spline.evaluate(C[b], ref.t_keyframes, t)[:, :3]
        theirs = np.array([ref.update(x)["x"] for x in t])
        worst[bool(bound[b])] = max(worst[bool(bound[b])], float(np.abs(ours - theirs).max()))
    assert worst[False] <= 1e-6 and worst[True] <= 1e-4, worst


def test_bounded_minsnap_meets_its_bounds_and_is_min_snap_where_none_binds():
    pts, yaw, d = _sets(300, 778)
    C, active = bounded_minsnap_coefficients(pts, yaw, d)
    C0 = minsnap_coefficients(pts, yaw, d)
    for b in range(len(pts)):
        assert meets_constraints(spline.coefficients_to_vector(C[b]), pts[b], yaw[b], d[b])[0]
    mid = spline.knot_times(d)[:, :-1] + 0.5 * d
    v = np.stack([spline.evaluate(C[b], spline.knot_times(d[b]), mid[b], 1) for b in range(len(pts))])  # (B, m, 4)
    assert v[..., :3].max() <= V_MAX * (1 + 1e-9)
    np.testing.assert_allclose(v[..., :3][active[:, :3].transpose(0, 2, 1)], V_MAX, rtol=1e-8)  # active: on the bound
    free = ~active.any(axis=(1, 2))
    np.testing.assert_allclose(C[free], C0[free], rtol=1e-9, atol=1e-12)
    snap = lambda c, dd: float(spline.coefficients_to_vector(c) @ spline.snap_cost_matrix(dd) @ spline.coefficients_to_vector(c))
    for b in np.flatnonzero(~free):  # a bound that binds costs snap
        assert snap(C[b], d[b]) > snap(C0[b], d[b])


def test_plan_takes_the_bounds_as_min_snap_and_as_the_planners_start(tmp_path, capsys):
    pts, yaw, d = _sets(400, 777)
    C, active = bounded_minsnap_coefficients(pts, yaw, d)
    b = int(np.flatnonzero(active.any(axis=(1, 2)))[0])
    plan = da.plan(pts[b], yaw[b], v_max=3.0)
    np.testing.assert_allclose(plan.coefficients, C[b], rtol=1e-12, atol=1e-12)
    assert plan.status["bounds"]["yaw_rate_max"] == pytest.approx(2 * np.pi)
    assert any(plan.status["bounds"]["active"].values())
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps({"points": pts[b].tolist(), "yaw": yaw[b].tolist()}))
    assert main(["plan", str(kf), "--v-max", "3", "--yaw-rate-max", "6.2832", "--out", str(tmp_path / "p.json")]) == 0
    # a drag-aware planner starts from the bounded min-snap and is judged against it
    assert main(["plan", str(kf), "--planner", "pgd", "--v-max", "3", "--no-verify", "--out", str(tmp_path / "q.json")]) == 0
    pgd = json.loads((tmp_path / "q.json").read_text())
    assert pgd["status"]["bounds"]["active"] == plan.status["bounds"]["active"]
    unbounded = da.plan(pts[b], yaw[b], planner="pgd", verify=False)
    assert pgd["status"]["minsnap_objective"] != pytest.approx(unbounded.status["minsnap_objective"])
    from dragaware.planners import planning_problem

    start = planning_problem(pts[b:b + 1], yaw[b:b + 1], d[b:b + 1], bounds=(3.0, 2 * np.pi)).c0[0]
    np.testing.assert_allclose(start, spline.coefficients_to_vector(C[b]), rtol=1e-12, atol=1e-12)
    with pytest.raises(da.InputError, match="positive"):
        da.plan(pts[b], yaw[b], v_max=-1.0)
