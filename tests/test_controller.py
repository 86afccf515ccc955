import numpy as np
import pytest

from dragaware.rotorpy_oracle import PaperSE3, rotorpy_params, to_rotorpy_state
from dragaware.control import controller_function, get_controller
from dragaware.vehicle import CRAZYFLIE_PAPER, HUMMINGBIRD


@pytest.mark.parametrize("controller", ["se3", "se3-drag"])
@pytest.mark.parametrize("vehicle", [CRAZYFLIE_PAPER, HUMMINGBIRD], ids=lambda v: v.name)
def test_commands_equal_paper_variant_of_rotorpy(vehicle, controller):
    ours = controller_function(vehicle, get_controller(controller))
    theirs = PaperSE3(rotorpy_params(vehicle), drag_compensation=(controller == "se3-drag"))
    rng = np.random.default_rng(2)
    for _ in range(200):
        q = rng.normal(size=4)
        x = np.concatenate([rng.normal(0, 2, 3), rng.normal(0, 3, 3), q / np.linalg.norm(q) * np.sign(q[3]),
                            rng.normal(0, 2, 3), rng.uniform(500, vehicle.rotor_speed_max, 4)])
        x[6:10] = np.array([*(0.4 * x[6:9]), 1.0]) / np.linalg.norm([*(0.4 * x[6:9]), 1.0])
        ref = np.concatenate([x[0:3] + rng.normal(0, 0.5, 3), x[3:6] + rng.normal(0, 1, 3), rng.normal(0, 4, 3),
                              rng.uniform(-np.pi, np.pi, 1), rng.normal(0, 1, 1)])
        flat = {"x": ref[0:3], "x_dot": ref[3:6], "x_ddot": ref[6:9], "yaw": ref[9], "yaw_dot": ref[10]}
        expect = theirs.update(0.0, to_rotorpy_state(x), flat)
        eta, u1, u2, _ = (np.array(a).ravel() for a in ours(x, ref))
        np.testing.assert_allclose(eta, expect["cmd_motor_speeds"], rtol=1e-9)
        np.testing.assert_allclose(u1, expect["cmd_thrust"], rtol=1e-9)
        np.testing.assert_allclose(u2, expect["cmd_moment"], rtol=1e-9, atol=1e-9 * np.abs(expect["cmd_moment"]).max())


def test_hopf_guard_when_thrust_points_straight_down():
    """Reference acceleration of -2 g: b3_des = -e3; the guarded chart still gives a rotation."""
    import casadi as ca

    from dragaware.geometry import hopf_tilt, hopf_yaw, rotz

    b = ca.SX.sym("b", 3)
    tilt = ca.Function("t", [b], [hopf_tilt(b)])
    for v in ([0, 0, -1.0], [1e-9, 0, -1.0], [0.6, 0, 0.8], [0, 0, 1.0]):
        v = np.array(v) / np.linalg.norm(v)
        R = np.array(tilt(v))
        assert np.isfinite(R).all()
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(R[:, 2], v, atol=1e-12)
    yaw = ca.Function("y", [b], [hopf_yaw(hopf_tilt(b) @ rotz(0.7))])
    assert abs(float(yaw(np.array([0.3, 0.2, 0.9]) / np.linalg.norm([0.3, 0.2, 0.9]))) - 0.7) < 1e-12
    f = controller_function(CRAZYFLIE_PAPER, get_controller("se3"))
    x = np.zeros(17)
    x[9] = 1.0
    out = f(x, np.array([0, 0, 0, 0, 0, 0, 0, 0, -2 * 9.81, 0.3, 0]))
    assert all(np.isfinite(np.array(o)).all() for o in out)
