"""The compiled flight derivatives against things written independently of them: the simulator's
labels and recorded histories, CasADi's own differentiation of the flight function, central
differences."""

import casadi as ca
import numpy as np
import pytest

from dragaware import planners as pl
from dragaware import spline
from dragaware.geometry import wrap_angle
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.planners.exact import flight_function
from dragaware.sim.adjoint import flight_gradients
from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP, SAMPLE, ClosedLoop
from dragaware.sim.rollout import SUMMARY_ONLY, RolloutOptions, rollout
from dragaware.sim.sensitivity import flight_sensitivities


def _problem(seed, n, config=SamplerConfig()):
    kf = [sample_keyframes(config, seed, i) for i in range(n)]
    pts, yaw = np.stack([k[0] for k in kf]), np.stack([k[1] for k in kf])
    return pl.planning_problem(pts, yaw, spline.time_allocation(pts, 2.0))


def _perturbed(prob, scale, seed=0):
    """Feasible decision vectors near min-snap, and one that also moves the start (first keyframe)."""
    rng = np.random.default_rng(seed)
    C = prob.c0 + np.einsum("bij,bj->bi", prob.N, scale * rng.standard_normal((prob.B, prob.N.shape[2])))
    C[-1, 0] += 0.05  # x of the first keyframe: the start state moves with it
    return C


def _casadi_value_and_gradient(loop, d, rho, c):
    f = flight_function(loop, d, (rho,))
    x = ca.MX.sym("c", len(c))
    cost = f(x)[0]
    v, g = ca.Function("vg", [x], [cost, ca.gradient(cost, x)])(c)
    return float(v), np.asarray(g).ravel()


@pytest.mark.parametrize("controller", ["se3", "se3-drag"])
@pytest.mark.parametrize("rho", [0.0, 0.5])
def test_adjoint_value_is_the_simulators_and_gradient_casadis(controller, rho):
    loop = ClosedLoop(controller=controller)
    prob = _problem(4100, 4)  # training distribution: yaw keyframes too
    C = _perturbed(prob, 0.05)
    out = flight_gradients(loop)(C, prob.durations, rho)
    sim = rollout(spline.vector_to_coefficients(C, prob.m), prob.durations, loop, None, (rho,), SUMMARY_ONLY)
    np.testing.assert_array_equal(out.value, sim.labels[:, 0])  # the same generated step: bit for bit
    np.testing.assert_array_equal(out.position_error, sim.position_error)
    assert sim.saturated_fraction.max() > 0  # the rotor clipping is exercised
    for i in range(prob.B):
        v, g = _casadi_value_and_gradient(loop, prob.durations[i], rho, C[i])
        assert out.value[i] == pytest.approx(v, rel=1e-12)
        np.testing.assert_allclose(out.gradient[i], g, rtol=0, atol=1e-9 * np.abs(g).max())


def test_sensitivity_gradient_equals_the_adjoint_and_its_value_the_simulators():
    prob = _problem(4101, 3)
    C = _perturbed(prob, 0.05)
    D = prob.N
    D[-1, 0, 0] = 1.0  # one direction that moves the start state too
    fwd = flight_sensitivities(PAPER_CLOSED_LOOP)(C, prob.durations, D, 0.1)
    adj = flight_gradients(PAPER_CLOSED_LOOP)(C, prob.durations, 0.1)
    np.testing.assert_allclose(fwd.value, adj.value, rtol=1e-12)
    want = np.einsum("bcf,bc->bf", D, adj.gradient)
    np.testing.assert_allclose(fwd.gradient, want, rtol=0, atol=1e-9 * np.abs(want).max())
    np.testing.assert_allclose(fwd.gauss_newton, np.swapaxes(fwd.gauss_newton, 1, 2), rtol=1e-12)
    assert np.linalg.eigvalsh(fwd.gauss_newton).min() > -1e-9 * np.abs(fwd.gauss_newton).max()


def _residuals(C, d, rho):
    """Every sample's residuals (p - p_ref, v - v_ref, wrapped yaw error, sqrt(rho) (thrust, moment))
    from the simulator's recorded histories."""
    fb = rollout(spline.vector_to_coefficients(C, d.shape[1]), d, options=RolloutOptions(record=True))
    x, s = fb.states, fb.samples
    e_yaw = np.asarray(wrap_angle(s[..., SAMPLE["yaw"]] - s[..., SAMPLE["yaw_cmd"]]))
    wrench = s[..., [SAMPLE[k] for k in ("thrust_cmd", "mx_cmd", "my_cmd", "mz_cmd")]]
    r = np.concatenate([x[..., 0:3] - s[..., 0:3], x[..., 3:6] - s[..., 3:6], e_yaw[..., None], np.sqrt(rho) * wrench], axis=-1)
    return np.nan_to_num(r).reshape(len(C), -1)


def test_gauss_newton_matrix_and_gradient_match_central_differences_on_a_calm_flight():
    pts = np.array([[0.0, 0.0, 0.0], [0.6, 0.3, 0.1], [1.0, 0.8, 0.2], [1.2, 1.4, 0.1]])
    d = spline.time_allocation(pts, 1.0)[None]
    prob = pl.planning_problem(pts[None], np.zeros((1, 4)), d)
    rho, h = 0.1, 1e-5
    fwd = flight_sensitivities(PAPER_CLOSED_LOOP)(prob.c0, d, prob.N, rho)
    assert not fwd.crashed[0]
    steps = h * np.swapaxes(prob.N[0], 0, 1)  # (16, n_c)
    plus, minus = prob.c0 + steps, prob.c0 - steps
    J = ((_residuals(plus, np.repeat(d, 16, 0), rho) - _residuals(minus, np.repeat(d, 16, 0), rho)) / (2 * h)).T
    r0 = _residuals(prob.c0, d, rho)[0]
    np.testing.assert_allclose(fwd.gauss_newton[0], 2 * J.T @ J, rtol=1e-5, atol=1e-7 * np.abs(2 * J.T @ J).max())
    np.testing.assert_allclose(fwd.gradient[0], 2 * J.T @ r0, rtol=1e-5, atol=1e-7 * np.abs(fwd.gradient[0]).max())
    cost = rollout(spline.vector_to_coefficients(np.concatenate([plus, minus]), 3), np.repeat(d, 32, 0), None, None,
                   (rho,), SUMMARY_ONLY).labels[:, 0]
    np.testing.assert_allclose(fwd.gradient[0], (cost[:16] - cost[16:]) / (2 * h), rtol=1e-5)


def test_a_crashed_flight_is_valued_by_the_crash_rule_and_differentiated_with_it():
    """A speed limit of 1.5 m/s (the same compiled code: the limits are run-time arguments) stops a
    2 m/s flight early; the crash rule's cost (the last counted sample repeated) is differentiable
    where the crash sample does not move, and central differences see the extrapolated terms."""
    loop = ClosedLoop(speed_limit=1.5)
    prob = _problem(4103, 1, SamplerConfig.test_set())
    d, h = prob.durations, 1e-6
    sim = rollout(spline.vector_to_coefficients(prob.c0, 3), d, loop, None, (0.0,), SUMMARY_ONLY)
    assert sim.crashed[0] and sim.n_flown[0] < sim.n_total[0] - 10
    adj = flight_gradients(loop)(prob.c0, d, 0.0)
    fwd = flight_sensitivities(loop)(prob.c0, d, prob.N, 0.0)
    assert adj.crashed[0] and fwd.crashed[0]
    assert adj.value[0] == sim.labels[0, 0]
    assert fwd.value[0] == pytest.approx(sim.labels[0, 0], rel=1e-12)
    np.testing.assert_allclose(fwd.gradient[0], prob.N[0].T @ adj.gradient[0], rtol=0, atol=1e-9 * np.abs(fwd.gradient).max())
    steps = h * np.swapaxes(prob.N[0], 0, 1)
    both = rollout(spline.vector_to_coefficients(np.concatenate([prob.c0 + steps, prob.c0 - steps]), 3), np.repeat(d, 32, 0),
                   loop, None, (0.0,), SUMMARY_ONLY)
    assert (both.n_flown == sim.n_flown[0]).all()  # the crash sample stays where it is
    fd = (both.labels[:16, 0] - both.labels[16:, 0]) / (2 * h)
    np.testing.assert_allclose(fwd.gradient[0], fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())


def test_flight_derivatives_refuse_mismatched_shapes():
    prob = _problem(4102, 2)
    with pytest.raises(ValueError, match="coefficients"):
        flight_gradients(PAPER_CLOSED_LOOP)(prob.c0[:, :-8], prob.durations)
    with pytest.raises(ValueError, match="directions"):
        flight_sensitivities(PAPER_CLOSED_LOOP)(prob.c0, prob.durations, np.zeros((2, 95, 17)))


def test_more_directions_than_one_pass_carries_give_the_same_derivatives():
    """Five keyframes: 24 free directions, more than one pass's 16. The passes' gradient equals the
    adjoint's projected onto them, and the Gauss-Newton matrix the one-pass blocks it is made of."""
    pts = np.array([[[0, 0, 1], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.5], [4.5, 1.5, 1.2]]], float)
    prob = pl.planning_problem(pts, np.zeros((1, 5)), spline.time_allocation(pts, 2.0))
    C, N = _perturbed(prob, 0.05)[:1], prob.N
    assert N.shape[2] == 24
    sens = flight_sensitivities(PAPER_CLOSED_LOOP)
    whole = sens(C, prob.durations, N, 0.1)
    adjoint = flight_gradients(PAPER_CLOSED_LOOP)(C, prob.durations, 0.1)
    np.testing.assert_allclose(whole.gradient[0], N[0].T @ adjoint.gradient[0], rtol=1e-9,
                               atol=1e-9 * np.abs(whole.gradient).max())
    assert whole.value[0] == pytest.approx(adjoint.value[0], rel=1e-13)
    for cols in (np.arange(16), np.arange(8, 24), np.r_[0:8, 16:24]):
        one = sens(C, prob.durations, N[:, :, cols], 0.1)
        np.testing.assert_allclose(whole.gauss_newton[0][np.ix_(cols, cols)], one.gauss_newton[0], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(whole.gauss_newton, np.swapaxes(whole.gauss_newton, 1, 2))
    assert np.linalg.eigvalsh(whole.gauss_newton[0]).min() > -1e-9 * np.abs(whole.gauss_newton).max()
