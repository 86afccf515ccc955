"""The closed loop against RotorPy 3.0.0 (solve_ivp RK45, rtol 1e-9, atol 1e-11), same plan, no noise."""

import numpy as np
import pytest

from dragaware.rotorpy_oracle import fly_rotorpy
from dragaware import dynamics, spline
from dragaware.sim.closed_loop import SAMPLE
from dragaware.sim.closed_loop import ClosedLoop, closed_loop_from_dict
from dragaware.sim.rollout import RHO_BARS, SUMMARY_ONLY, MotorNoise, RolloutOptions, rollout
from dragaware.vehicle import CRAZYFLIE_PAPER


def _picks(flight_pool):
    pts, yaw, dur, C = flight_pool
    r = rollout(C, dur, options=SUMMARY_ONLY)
    calm = [i for i in range(len(C)) if r.saturated_fraction[i] == 0][:2]
    saturating = [i for i in range(len(C)) if r.saturated_fraction[i] > 0.02][:2]
    assert len(calm) == 2 and len(saturating) == 2
    return calm, saturating


def _labels_from(states, controls, flat_samples, yaw_of):
    """Labels (docs/interfaces.md) computed from RotorPy's trajectory (our definition, their numbers)."""
    out = np.zeros(len(RHO_BARS))
    for x, c, (p_ref, v_ref) in zip(states, controls, flat_samples):
        e_yaw = yaw_of(x[6:10]) - yaw_of(c["R_des"])
        e_yaw = np.arctan2(np.sin(e_yaw), np.cos(e_yaw))
        track = np.sum((x[0:3] - p_ref) ** 2) + np.sum((x[3:6] - v_ref) ** 2) + e_yaw**2
        effort = c["cmd_thrust"] ** 2 + np.sum(c["cmd_moment"] ** 2)
        out += track + np.asarray(RHO_BARS) * effort
    return out


def _hopf_yaw(q_or_R):
    from scipy.spatial.transform import Rotation

    R = q_or_R if np.ndim(q_or_R) == 2 else Rotation.from_quat(q_or_R).as_matrix()
    b = R[:, 2]
    H = np.array([[1 - b[0] ** 2 / (1 + b[2]), -b[0] * b[1] / (1 + b[2]), b[0]],
                  [-b[0] * b[1] / (1 + b[2]), 1 - b[1] ** 2 / (1 + b[2]), b[1]], [-b[0], -b[1], b[2]]])
    M = H.T @ R
    return np.arctan2(M[1, 0], M[0, 0])


@pytest.mark.parametrize("controller", ["se3", "se3-drag"])
def test_closed_loop_matches_rotorpy(flight_pool, controller):
    pts, yaw, dur, C = flight_pool
    calm, saturating = _picks(flight_pool)
    for i in calm + saturating:
        tk = spline.knot_times(dur[i])
        ours = rollout(C[i], dur[i], ClosedLoop(controller=controller), options=RolloutOptions(backend="compiled"))
        n = int(ours.n_total[0])
        x0 = dynamics.hover_state(CRAZYFLIE_PAPER, C[i, 0, :3, 0], C[i, 0, 3, 0])
        X, controls = fly_rotorpy(CRAZYFLIE_PAPER, C[i], tk, n, controller == "se3-drag", x0=x0)
        assert len(X) == ours.n_flown[0] and bool(ours.crashed[0]) == (len(X) < n)
        err = np.abs(ours.states[0, :len(X), 0:3] - X[:, 0:3]).max()
        assert err <= (1e-4 if i in calm else 2e-3), (i, err)
        ts = np.arange(len(X)) * 0.01
        p_ref = spline.evaluate(C[i], tk, ts, 0)[:, :3]
        v_ref = spline.evaluate(C[i], tk, ts, 1)[:, :3]
        theirs = _labels_from(X, controls, zip(p_ref, v_ref), _hopf_yaw)
        np.testing.assert_allclose(ours.labels[0], theirs, rtol=0.01)
        np.testing.assert_allclose(ours.samples[0, :len(X), SAMPLE["x_ref"]:SAMPLE["z_ref"] + 1], p_ref, atol=1e-9)


def test_compiled_equals_evaluator_with_noise(flight_pool):
    pts, yaw, dur, C = flight_pool
    a = rollout(C[:12], dur[:12], noise=MotorNoise(100.0, 7), options=RolloutOptions(backend="compiled"))
    b = rollout(C[:12], dur[:12], noise=MotorNoise(100.0, 7), options=RolloutOptions(backend="casadi"))
    np.testing.assert_array_equal(a.n_flown, b.n_flown)
    np.testing.assert_allclose(a.labels, b.labels, rtol=1e-9)
    scale = np.nanmax(np.abs(b.states), axis=(0, 1))
    assert np.nanmax(np.abs(a.states - b.states) / scale) < 1e-9
    np.testing.assert_allclose(a.saturated_fraction, b.saturated_fraction, rtol=1e-12)


def test_noise_stream_does_not_depend_on_batch_layout(flight_pool):
    pts, yaw, dur, C = flight_pool
    whole = rollout(C[:10], dur[:10], noise=MotorNoise(100.0, 3), options=SUMMARY_ONLY)
    part = rollout(C[4:7], dur[4:7], noise=MotorNoise(100.0, 3, np.arange(4, 7)), options=SUMMARY_ONLY)
    np.testing.assert_array_equal(whole.labels[4:7], part.labels)
    again = rollout(C[:10], dur[:10], noise=MotorNoise(100.0, 3), options=RolloutOptions(record=False, threads=1))
    np.testing.assert_array_equal(whole.labels, again.labels)
    other = rollout(C[:10], dur[:10], noise=MotorNoise(100.0, 4), options=SUMMARY_ONLY)
    assert not np.array_equal(whole.labels, other.labels)


def test_crash_is_flagged_and_label_completed():
    """A reference that moves 30 m in 0.5 s, flown by a vehicle whose rotors may spin 40 times faster
    than the Crazyflie's (the real one saturates and lags instead): it passes 20 m/s and is stopped."""
    import dataclasses

    strong = dataclasses.replace(CRAZYFLIE_PAPER, rotor_speed_max=1e5)
    pts = np.array([[0, 0, 0], [30.0, 0, 0], [30, 0.5, 0], [30, 0.5, 0.6]])
    d = np.array([0.5, 0.5, 0.5])
    from dragaware.planners.minsnap import minsnap_coefficients

    C = minsnap_coefficients(pts, np.zeros(4), d)
    for backend in ("compiled", "casadi"):
        r = rollout(C, d, ClosedLoop(strong), options=RolloutOptions(backend=backend))
        assert r.crashed[0] and r.n_flown[0] < r.n_total[0]
        assert np.isfinite(r.labels).all() and np.isfinite(r.position_error).all()
        flown = r.samples[0, : r.n_flown[0]]
        last = flown[-1, SAMPLE["tracking"]]
        expect0 = flown[:, SAMPLE["tracking"]].sum() + last * (r.n_total[0] - r.n_flown[0])
        np.testing.assert_allclose(r.labels[0, 0], expect0, rtol=1e-12)
        assert r.labels[0, 0] >= flown[:, SAMPLE["tracking"]].sum()


def test_hummingbird_flies_as_in_rotorpy():
    """Nothing is wired to the Crazyflie: the 0.5 kg Hummingbird, with translational lift, agrees too."""
    from dragaware.planners.minsnap import minsnap_coefficients
    from dragaware.vehicle import HUMMINGBIRD

    pts = np.array([[0, 0, 1.0], [1.5, 0.5, 1.5], [2.5, 2.0, 1.0], [1.0, 3.0, 2.0]])
    yaw = np.array([0, 0.4, -0.3, 0.2])
    d = spline.time_allocation(pts, 1.5)
    C = minsnap_coefficients(pts, yaw, d)
    ours = rollout(C, d, ClosedLoop(HUMMINGBIRD))
    x0 = dynamics.hover_state(HUMMINGBIRD, pts[0], yaw[0])
    X, _ = fly_rotorpy(HUMMINGBIRD, C, spline.knot_times(d), int(ours.n_total[0]), x0=x0)
    assert len(X) == ours.n_flown[0] and not ours.crashed[0]
    assert np.abs(ours.states[0, :, 0:3] - X[:, 0:3]).max() <= 1e-4


def test_no_compiler_falls_back_to_the_evaluator(flight_pool, monkeypatch, tmp_path):
    from dragaware.sim import flyers

    pts, yaw, dur, C = flight_pool
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("DRAGAWARE_CACHE", str(tmp_path))
    flyers.flyer.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="falling back"):
            slow = rollout(C[:3], dur[:3], ClosedLoop(substeps=3), options=RolloutOptions(backend="auto"))
        with pytest.raises(RuntimeError, match="no C compiler"):
            rollout(C[:3], dur[:3], ClosedLoop(substeps=3), options=RolloutOptions(backend="compiled"))
    finally:
        flyers.flyer.cache_clear()
    monkeypatch.delenv("CC")
    fast = rollout(C[:3], dur[:3], ClosedLoop(substeps=3), options=RolloutOptions(backend="compiled"))
    np.testing.assert_allclose(slow.labels, fast.labels, rtol=1e-9)
    assert list(tmp_path.glob("rollout_*.so"))  # compiled into the cache folder, once CC works


def test_the_paper_code_s_start_yaw_and_unwrapped_yaw_error():
    """Yaw keyframes past pi: the commanded and the flown heading both lie in (-pi, pi], and while
    the vehicle lags behind a command that has wrapped, their plain difference is about 2 pi where
    the wrapped one is small. The labels differ by exactly that, the flights not at all; starting
    at yaw 0 changes the flight."""
    import json
    from importlib import resources

    from dragaware.planners.minsnap import minsnap_coefficients
    from dragaware.sim.closed_loop import PAPER_CLOSED_LOOP, closed_loop_from_dict

    pts = np.array([[0, 0, 0], [1.0, 0, 0], [1.5, 1.0, 0], [2.0, 1.0, 0.5]])
    yaw = np.array([0.5, 3.3, 3.3, 3.3])
    d = spline.time_allocation(pts, 2.0)
    C = minsnap_coefficients(pts, yaw, d)
    ours = rollout(C, d, ClosedLoop(), options=RolloutOptions(record=True))
    unwrapped = rollout(C, d, ClosedLoop(yaw_error="unwrapped"), options=RolloutOptions(record=True))
    np.testing.assert_array_equal(ours.states, unwrapped.states)
    np.testing.assert_array_equal(ours.position_error, unwrapped.position_error)
    e = ours.samples[0, :, SAMPLE["yaw"]] - ours.samples[0, :, SAMPLE["yaw_cmd"]]
    crossing = np.abs(e) > np.pi
    assert crossing.sum() >= 3
    extra = np.sum(e**2 - np.angle(np.exp(1j * e)) ** 2)
    assert unwrapped.labels[0, 0] - ours.labels[0, 0] == pytest.approx(extra, rel=1e-9)
    zero = ClosedLoop(start_yaw="zero")
    assert zero.start_state(C)[dynamics.Q] == pytest.approx(dynamics.hover_state(CRAZYFLIE_PAPER, pts[0], 0.0)[dynamics.Q])
    assert ClosedLoop().start_state(C)[dynamics.Q] == pytest.approx(dynamics.hover_state(CRAZYFLIE_PAPER, pts[0], 0.5)[dynamics.Q])
    assert not np.array_equal(rollout(C, d, zero).position_error, ours.position_error)
    # identities: ours is the one recorded before the options existed; the paper code's round-trips
    bundled = json.loads(resources.files("dragaware.data").joinpath("models/rho_0/model.json").read_text())
    assert bundled["closed_loop_digest"] == PAPER_CLOSED_LOOP.digest()
    code = ClosedLoop(start_yaw="zero", yaw_error="unwrapped")
    assert code.digest() != PAPER_CLOSED_LOOP.digest()
    assert closed_loop_from_dict(code.to_dict()) == code
    assert closed_loop_from_dict(PAPER_CLOSED_LOOP.to_dict()) == PAPER_CLOSED_LOOP
    with pytest.raises(ValueError, match="unwrapped"):
        ClosedLoop(yaw_error="modulo")


def test_a_loop_in_wind_flies_as_rotorpy_in_that_wind(flight_pool):
    """A constant 3 m/s wind (and one along two axes): our closed loop against RotorPy's flight with the
    wind in its state, the paper's law in both; still air records nothing and rebuilds the same loop."""
    pts, yaw, dur, C = flight_pool
    calm, _ = _picks(flight_pool)
    i = calm[0]
    tk = spline.knot_times(dur[i])
    for wind in ((3.0, 0.0, 0.0), (-1.0, 2.0, 0.0)):
        loop = ClosedLoop(wind=wind)
        ours = rollout(C[i], dur[i], loop, options=RolloutOptions(backend="compiled"))
        still = rollout(C[i], dur[i], ClosedLoop(), options=RolloutOptions(backend="compiled"))
        n = int(ours.n_total[0])
        X, _ = fly_rotorpy(CRAZYFLIE_PAPER, C[i], tk, n, x0=loop.start_state(C[i]), wind=wind)
        assert len(X) == n and not ours.crashed[0]
        assert np.abs(ours.states[0, :n, 0:3] - X[:, 0:3]).max() < 1e-3
        assert np.abs(ours.states[0, :n, 0:3] - still.states[0, :n, 0:3]).max() > 1e-2  # the wind is felt
        assert closed_loop_from_dict(loop.to_dict()) == loop and loop.digest() != ClosedLoop().digest()
    assert "wind_m_s" not in ClosedLoop(wind=(0, 0, 0)).to_dict() and ClosedLoop(wind=[0, 0, 0]) == ClosedLoop()


@pytest.mark.parametrize("wind", [(float("nan"), 0, 0), (1.0, 2.0), "abc", 3.0, (0, float("inf"), 0), (True, 0, 0)])
def test_a_bad_wind_is_refused(wind):
    from dragaware.errors import InputError

    with pytest.raises(InputError):
        ClosedLoop(wind=wind)


def test_kept_noise_streams_are_the_streams_drawn_afresh():
    """MotorNoise(reuse=True) slices a stream drawn once at a greater length: a Generator's normal
    draws come in sequence, so it must equal the stream drawn at each length afresh."""
    from dragaware.sim.rollout import MotorNoise

    for k in (700, 37, 512, 1300, 5):
        fresh = MotorNoise(100.0, 917_503, (3, 0, 3, 9)).draw(4, k)
        kept = MotorNoise(100.0, 917_503, (3, 0, 3, 9), reuse=True).draw(4, k)
        assert np.array_equal(fresh, kept)


def test_a_cached_schedule_is_the_schedule_and_read_only():
    from dragaware.sim.closed_loop import SCHEDULE_CACHE_VALUES, ClosedLoop, _schedule

    loop = ClosedLoop()
    d = np.array([[0.71, 0.93, 1.2], [0.5, 0.5, 2.0]])
    assert d.size <= SCHEDULE_CACHE_VALUES
    for got in (loop.schedule(d), loop.schedule(d.copy())):
        want = _schedule(loop.dt, d)
        assert all(np.array_equal(getattr(got, f), getattr(want, f)) for f in ("segment", "tau", "n_samples", "knots"))
        assert not got.tau.flags.writeable


@pytest.mark.parametrize("start_yaw", ["keyframe", "zero"])
def test_the_start_state_of_a_batch_is_each_flight_s_hover_state(start_yaw):
    loop = ClosedLoop(start_yaw=start_yaw)
    C = np.random.default_rng(3).normal(size=(2, 5, 3, 4, 8))
    x0 = loop.start_state(C)
    assert x0.shape == (2, 5, dynamics.N_STATE)
    for c, x in zip(C.reshape(-1, 3, 4, 8), x0.reshape(-1, dynamics.N_STATE)):
        yaw = 0.0 if start_yaw == "zero" else c[0, 3, 0]
        np.testing.assert_array_equal(x, dynamics.hover_state(loop.vehicle, c[0, 0:3, 0], yaw))
    np.testing.assert_array_equal(loop.start_state(C[0, 0]), x0[0, 0])
