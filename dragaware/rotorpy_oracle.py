"""RotorPy 3.0.0 configured as the paper configured it: the test oracle. Needs the test extra
(rotorpy==3.0.0); the package imports it only where a RotorPy cross-check is asked for."""

from __future__ import annotations

import copy

import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.vehicles.multirotor import Multirotor

from dragaware.vehicle import Vehicle

TIGHT = {"method": "RK45", "rtol": 1e-9, "atol": 1e-11}


def rotorpy_params(vehicle: Vehicle) -> dict:
    """RotorPy's quad_params dict for our vehicle."""
    r = vehicle.rotor_positions_m
    return {
        "mass": vehicle.mass_kg, "Ixx": vehicle.inertia_kgm2[0], "Iyy": vehicle.inertia_kgm2[1],
        "Izz": vehicle.inertia_kgm2[2], "Ixy": 0.0, "Iyz": 0.0, "Ixz": 0.0, "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": np.array(r[i]) for i in range(4)},
        "rotor_directions": np.array(vehicle.rotor_directions), "rI": np.zeros(3),
        "c_Dx": vehicle.parasitic_drag[0], "c_Dy": vehicle.parasitic_drag[1], "c_Dz": vehicle.parasitic_drag[2],
        "k_eta": vehicle.k_eta, "k_m": vehicle.k_m, "k_d": vehicle.k_d, "k_z": vehicle.k_z, "k_h": vehicle.k_h,
        "k_flap": 0.0, "tau_m": vehicle.tau_m_s, "rotor_speed_min": vehicle.rotor_speed_min,
        "rotor_speed_max": vehicle.rotor_speed_max, "motor_noise_std": 0.0,
        "kp_att": 544.0, "kd_att": 46.64,
    }


def multirotor(vehicle: Vehicle, integrator_kwargs=None) -> Multirotor:
    return Multirotor(rotorpy_params(vehicle), aero=True, integrator_kwargs=integrator_kwargs or TIGHT)


def to_rotorpy_state(x: np.ndarray, wind=(0.0, 0.0, 0.0)) -> dict:
    return {"x": x[0:3].copy(), "v": x[3:6].copy(), "q": x[6:10].copy(), "w": x[10:13].copy(),
            "wind": np.array(wind, dtype=float), "rotor_speeds": x[13:17].copy()}


def from_rotorpy_state(s: dict) -> np.ndarray:
    return np.concatenate([s["x"], s["v"], s["q"], s["w"], s["rotor_speeds"]])


class PaperSE3(SE3Control):
    """The paper's SE(3) variant on top of RotorPy's SE3Control: Hopf-fibration attitude from the
    reference yaw, no w x Jw term, kp_att 544, kd_att 46.64, optional drag-compensated tilt."""

    def __init__(self, quad_params, drag_compensation=False):
        super().__init__(quad_params)
        self.kp_att, self.kd_att = 544.0, 46.64
        self.drag_compensation = drag_compensation
        self.k_d = quad_params["k_d"]
        self.drag_matrix = np.diag([quad_params["c_Dx"], quad_params["c_Dy"], quad_params["c_Dz"]])

    def update(self, t, state, flat_output):
        from scipy.spatial.transform import Rotation

        e_p = state["x"] - flat_output["x"]
        e_v = state["v"] - flat_output["x_dot"]
        F = self.mass * (-self.kp_pos * e_p - self.kd_pos * e_v + flat_output["x_ddot"] + np.array([0, 0, self.g]))
        R = Rotation.from_quat(state["q"]).as_matrix()
        u1 = F @ R[:, 2]
        target = F
        if self.drag_compensation:
            v = state["v"]
            target = F + self.k_d * np.sum(state["rotor_speeds"]) * v + np.linalg.norm(v) * self.drag_matrix @ v
        b = target / np.linalg.norm(target)
        tilt = np.array([[1 - b[0] ** 2 / (1 + b[2]), -b[0] * b[1] / (1 + b[2]), b[0]],
                         [-b[0] * b[1] / (1 + b[2]), 1 - b[1] ** 2 / (1 + b[2]), b[1]],
                         [-b[0], -b[1], b[2]]])
        psi = flat_output["yaw"]
        R_des = tilt @ np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
        S = 0.5 * (R_des.T @ R - R.T @ R_des)
        e_R = np.array([-S[1, 2], S[0, 2], -S[0, 1]])
        e_w = state["w"] - np.array([0, 0, flat_output["yaw_dot"]])
        u2 = self.inertia @ (-self.kp_att * e_R - self.kd_att * e_w)
        f = self.TM_to_f @ np.concatenate([[u1], u2])
        eta = np.sign(f) * np.sqrt(np.abs(f) / self.k_eta)
        return {"cmd_motor_speeds": eta, "cmd_thrust": u1, "cmd_moment": u2, "R_des": R_des}


class SplineTrajectory:
    """A RotorPy trajectory object (update(t) -> flat outputs) for our coefficients."""

    def __init__(self, coefficients: np.ndarray, t_knots: np.ndarray):
        self.C, self.t_knots = np.asarray(coefficients), np.asarray(t_knots)

    def update(self, t):
        from dragaware import spline

        vals = [v[0] for v in spline.evaluate_orders(self.C, self.t_knots, [t], range(5))]
        return {"x": vals[0][:3], "x_dot": vals[1][:3], "x_ddot": vals[2][:3], "x_dddot": vals[3][:3],
                "x_ddddot": vals[4][:3], "yaw": vals[0][3], "yaw_dot": vals[1][3], "yaw_ddot": vals[2][3]}


class RotorPyNMPC:
    """The project's NMPC (its compiled solver) behind RotorPy's controller interface
    (``update(t, state, flat_output)``), previewing our spline over its horizon as our loop does."""

    def __init__(self, nmpc, vehicle: Vehicle, coefficients, t_knots, x0, dt: float = 0.01):
        from dragaware.sim.nmpc_solver import nmpc_problem

        self.problem = nmpc_problem(nmpc, nmpc.believed_vehicle(vehicle))
        self.C, self.t_knots, self.dt = np.asarray(coefficients), np.asarray(t_knots), dt
        self.run = self.problem.start(np.asarray(x0), self.preview(0.0))

    def preview(self, t):
        return self.problem.spline_preview(self.C, self.t_knots, [t])[0][0]

    def update(self, t, state, flat_output):
        u = self.run.command(from_rotorpy_state(state), self.preview(t))
        self.run.shift(self.dt)
        return {"cmd_motor_speeds": u}


def fly_rotorpy(vehicle: Vehicle, coefficients, t_knots, n_samples: int, drag_compensation=False,
                integrator_kwargs=None, x0=None, controller=None, wind=(0.0, 0.0, 0.0)):
    """RotorPy's closed loop, sample by sample as its simulate() does; stops at its safety exit.
    ``controller``: any object with RotorPy's ``update(t, state, flat_output)`` in place of the
    paper's SE(3) law; ``wind``: a constant wind (m/s, world), kept in RotorPy's state.

    Returns (states (n, 17), commands list) up to and including the first unsafe sample.
    """
    quad = multirotor(vehicle, integrator_kwargs)
    ctrl = PaperSE3(rotorpy_params(vehicle), drag_compensation) if controller is None else controller
    traj = SplineTrajectory(coefficients, t_knots)
    state = to_rotorpy_state(x0, wind)
    states, controls = [], []
    for k in range(n_samples):
        flat = traj.update(k * 0.01)
        control = ctrl.update(k * 0.01, state, flat)
        states.append(from_rotorpy_state(state))
        controls.append(copy.deepcopy(control))
        if np.any(np.abs(state["v"]) > 20) or np.any(np.abs(state["w"]) > 100):
            break
        state = quad.step(state, control, 0.01)
    return np.array(states), controls


def rotorpy_position_error(vehicle: Vehicle, coefficients, t_knots, n_samples: int, x0, controller,
                           wind=(0.0, 0.0, 0.0), dt: float = 0.01) -> float:
    """Our position error metric (m^2: the sum over the samples of |p - p_ref|^2, the reference held
    at its end after the last knot) of the spline flown in RotorPy by :func:`fly_rotorpy`."""
    from dragaware import spline

    X, _ = fly_rotorpy(vehicle, coefficients, t_knots, n_samples, x0=x0, controller=controller, wind=wind)
    t = np.minimum(np.arange(len(X)) * dt, t_knots[-1])
    return float(np.sum((X[:, 0:3] - spline.evaluate(coefficients, t_knots, t)[:, 0:3]) ** 2))

