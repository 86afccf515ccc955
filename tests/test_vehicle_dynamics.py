import numpy as np
import pytest

from dragaware.rotorpy_oracle import from_rotorpy_state, multirotor, to_rotorpy_state
from dragaware import dynamics
from dragaware.vehicle import CRAZYFLIE_PAPER, HUMMINGBIRD, PRESETS, get_vehicle


def _random_state(rng, vehicle):
    q = rng.normal(size=4)
    return np.concatenate([rng.uniform(-5, 5, 3), rng.normal(0, 3, 3), q / np.linalg.norm(q),
                           rng.normal(0, 3, 3), rng.uniform(0, vehicle.rotor_speed_max, 4)])


def test_paper_preset_numbers():
    v = get_vehicle("crazyflie-paper")
    assert v.mass_kg == 0.030 and v.inertia_kgm2 == (1.43e-5, 1.43e-5, 2.89e-5)
    assert v.parasitic_drag == (0.5e-2, 0.5e-2, 1e-2) and v.tau_m_s == 0.005
    assert (v.k_eta, v.k_m, v.k_d, v.k_z) == (2.3e-8, 7.8e-10, 10.2506e-7, 7.553e-7)
    assert v.rotor_speed_max == 2500 and v.motor_noise_std == 100
    assert abs(v.hover_rotor_speed - 1788.55) < 0.01  # derived: sqrt(m g / (4 k_eta))
    assert np.allclose(v.rotor_positions_m[1], (0.043 * 0.70710678118, -0.043 * 0.70710678118, 0))
    with pytest.raises(ValueError):
        get_vehicle("nope")


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_ode_equals_rotorpy(name):
    vehicle = PRESETS[name]
    quad = multirotor(vehicle)
    f = dynamics.ode_function(vehicle)
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = _random_state(rng, vehicle)
        cmd = rng.uniform(-100, vehicle.rotor_speed_max * 1.1, 4)
        s = np.concatenate([x[:13], np.zeros(3), x[13:]])
        ref = quad._s_dot_fn(0.0, s, np.clip(cmd, vehicle.rotor_speed_min, vehicle.rotor_speed_max))
        ref = np.concatenate([ref[:13], ref[16:]])
        ours = np.array(f(x, cmd)).ravel()
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("vehicle", [CRAZYFLIE_PAPER, HUMMINGBIRD], ids=lambda v: v.name)
def test_one_step_against_tight_solve(vehicle):
    """Default integrator (exact motor lag + RK4, 2 sub-steps) vs solve_ivp at rtol 1e-12."""
    quad = multirotor(vehicle, {"method": "RK45", "rtol": 1e-12, "atol": 1e-14})
    f = dynamics.step_function(vehicle, 0.01, 2, "rk4-exact-motor")
    rng = np.random.default_rng(1)
    for _ in range(10):
        x = _random_state(rng, vehicle)
        x[10:13] *= 0.3
        cmd = rng.uniform(0, vehicle.rotor_speed_max, 4)
        ref = from_rotorpy_state(quad.step(to_rotorpy_state(x), {"cmd_motor_speeds": cmd}, 0.01))
        ours = np.array(f(x, cmd)).ravel()
        assert np.abs(ours[0:3] - ref[0:3]).max() < 1e-5  # m, from states far harsher than flight
        assert np.abs(ours[13:] - ref[13:]).max() < 1e-6  # motor lag integrated exactly


def test_hover_is_an_equilibrium():
    for vehicle in PRESETS.values():
        x = dynamics.hover_state(vehicle, (1, 2, 3), 0.4)
        xdot = np.array(dynamics.ode_function(vehicle)(x, x[13:])).ravel()
        assert np.abs(xdot).max() < 1e-12


def test_jacobians_are_finite_at_hover():
    """|v| v is C1 at v = 0 with derivative 0; the model's AD must not give NaN there (OCP and exact planner start at hover)."""
    import casadi as ca

    from dragaware.control import controller_function, get_controller

    for vehicle in PRESETS.values():
        x, u = ca.SX.sym("x", 17), ca.SX.sym("u", 4)
        jac = ca.Function("J", [x, u], [ca.jacobian(dynamics.state_derivative(vehicle, x, u), x)])
        x0 = dynamics.hover_state(vehicle)
        J = np.array(jac(x0, x0[13:]))
        assert np.isfinite(J).all()
        h = 1e-6
        fd = np.array([(np.array(dynamics.ode_function(vehicle)(x0 + h * e, x0[13:])).ravel()
                        - np.array(dynamics.ode_function(vehicle)(x0 - h * e, x0[13:])).ravel()) / (2 * h) for e in np.eye(17)]).T
        np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
        ref = ca.SX.sym("r", 11)
        f = controller_function(vehicle, get_controller("se3-drag"))
        Jc = ca.Function("Jc", [x, ref], [ca.jacobian(f(x, ref)[0], x)])
        assert np.isfinite(np.array(Jc(x0, np.zeros(11)))).all()


def test_wind_enters_as_rotorpy_s_airspeed():
    """With a constant wind the derivative equals RotorPy's with that wind in its state (its drag,
    rotor drag and lift all see the airspeed R'(v - wind)); zero wind writes no wind term at all."""
    vehicle = CRAZYFLIE_PAPER
    quad = multirotor(vehicle)
    rng = np.random.default_rng(3)
    for wind in ((3.0, 0.0, 0.0), (-1.5, 2.0, 0.5)):
        f = dynamics.ode_function(vehicle, wind)
        for _ in range(20):
            x = _random_state(rng, vehicle)
            cmd = rng.uniform(0, vehicle.rotor_speed_max, 4)
            ref = quad._s_dot_fn(0.0, np.concatenate([x[:13], wind, x[13:]]), cmd)
            ref = np.concatenate([ref[:13], ref[16:]])
            np.testing.assert_allclose(np.array(f(x, cmd)).ravel(), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    still = dynamics.step_function(vehicle, wind=(0.0, 0.0, 0.0))
    assert str(still) == str(dynamics.step_function(vehicle)) and still.n_instructions() == dynamics.step_function(vehicle).n_instructions()
    x = _random_state(rng, vehicle)
    windy = np.array(dynamics.step_function(vehicle, wind=(2.0, 0, 0))(x, np.full(4, 1800.0))).ravel()
    assert not np.allclose(windy, np.array(dynamics.step_function(vehicle)(x, np.full(4, 1800.0))).ravel())
