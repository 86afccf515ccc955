"""The quadrotor with aerodynamic wrench and motor lag, written once as CasADi expressions.

State ``x`` (17): position p (3, m, world), velocity v (3, m/s, world), attitude quaternion q
(4, scalar-last, body to world), body rates w (3, rad/s), rotor speeds eta (4, rad/s).
Input: commanded rotor speeds (4, rad/s), clipped to the vehicle's [min, max] before they act.

    p' = v
    v' = R (sum_i (T_i + H_i) + D) / m - g e3
    q' = q (x) (0, w) / 2
    w' = J^-1 (sum_i r_i x (T_i + H_i) + sum_i dir_i k_m eta_i^2 e3 - w x J w)
    eta' = (clip(eta_cmd) - eta) / tau_m

with body airspeed v_b = R'(v - v_wind) (v_wind the wind, world frame, m/s; none by default), hub airspeed v_i = v_b + w x r_i, thrust T_i = (k_eta eta_i^2 +
k_h |v_i,xy|^2) e3, rotor drag H_i = -eta_i diag(k_d, k_d, k_z) v_i at hub i, and parasitic drag
D = -|v_b| diag(c_D) v_b at the centre of mass. This is RotorPy's multirotor model without
flapping moments or ground contact (its wind as a given constant ``wind``). The simulator, its gradients and the OCP all use these
functions; nothing else in the package writes the equations of motion.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .geometry import quat_derivative, quat_to_rotmat, yaw_quaternion
from .vehicle import Vehicle

N_STATE = 17
P, V, Q, W, ETA = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)


def norm_with_zero_derivative_at_zero(v):
    """|v|, written so that automatic differentiation gives 0 rather than NaN at v = 0.

    The drag terms use |v| v, which is continuously differentiable with derivative 0 at v = 0
    (the hover state every flight starts in); CasADi's norm_2 would give 0 * inf = NaN there.
    """
    vv = ca.sumsqr(v)
    return ca.if_else(vv > 0, ca.sqrt(vv), 0)


def clip_rotor_command(vehicle: Vehicle, eta_cmd):
    """Commanded rotor speeds as the motors accept them, rad/s."""
    return ca.fmin(ca.fmax(eta_cmd, vehicle.rotor_speed_min), vehicle.rotor_speed_max)


def body_wrench(vehicle: Vehicle, R, v, w, eta, wind=None):
    """Force and moment on the body (body frame, N and N m) at rotor speeds eta (rad/s); ``wind``
    (3, m/s, world frame) or None for still air (the expressions then hold no wind term at all)."""
    v_body = R.T @ (v if wind is None else v - wind)
    drag_c = ca.vertcat(*vehicle.parasitic_drag)  # numbers, or symbols where a vehicle is being fitted (calibration)
    force = -norm_with_zero_derivative_at_zero(v_body) * (drag_c * v_body)
    moment = ca.DM.zeros(3)
    for i, (r_i, direction) in enumerate(zip(vehicle.rotor_positions_m, vehicle.rotor_directions)):
        r_i = ca.DM(r_i)
        v_hub = v_body + ca.cross(w, r_i)
        lift = vehicle.k_eta * eta[i] ** 2 + vehicle.k_h * (v_hub[0] ** 2 + v_hub[1] ** 2)
        rotor_drag = -eta[i] * ca.vertcat(vehicle.k_d * v_hub[0], vehicle.k_d * v_hub[1], vehicle.k_z * v_hub[2])
        f_i = rotor_drag + ca.vertcat(0, 0, lift)
        force = force + f_i
        moment = moment + ca.cross(r_i, f_i) + ca.vertcat(0, 0, direction * vehicle.k_m * eta[i] ** 2)
    return force, moment


def rigid_body_derivative(vehicle: Vehicle, x, eta, wind=None):
    """Derivative of (p, v, q, w), the first 13 states, at rotor speeds eta (rad/s) in ``wind``."""
    v, q, w = x[V], x[Q], x[W]
    R = quat_to_rotmat(q)
    force, moment = body_wrench(vehicle, R, v, w, eta, wind)
    J = ca.vertcat(*vehicle.inertia_kgm2)  # numbers, or symbols where a vehicle is being fitted
    v_dot = R @ force / vehicle.mass_kg - ca.vertcat(0, 0, vehicle.gravity)
    w_dot = (moment - ca.cross(w, J * w)) / J
    return ca.vertcat(v, v_dot, quat_derivative(q, w), w_dot)


def state_derivative(vehicle: Vehicle, x, eta_cmd, clip: bool = True, wind=None):
    """Full 17-state derivative with first-order motor lag towards the (clipped) command."""
    motor = ((clip_rotor_command(vehicle, eta_cmd) if clip else eta_cmd) - x[ETA]) / vehicle.tau_m_s
    return ca.vertcat(rigid_body_derivative(vehicle, x, x[ETA], wind), motor)


def ode_function(vehicle: Vehicle, wind=None) -> ca.Function:
    """``ode(x[17], eta_cmd[4]) -> x_dot[17]`` as a CasADi SX function (``wind``: a constant, m/s)."""
    x, u = ca.SX.sym("x", N_STATE), ca.SX.sym("eta_cmd", 4)
    return ca.Function("ode", [x, u], [state_derivative(vehicle, x, u, wind=_wind(wind))], ["x", "eta_cmd"], ["x_dot"])


def _wind(wind):
    """None for still air (None or all zeros), else the wind as a CasADi column (m/s, world frame)."""
    if wind is None:
        return None
    if isinstance(wind, (ca.SX, ca.MX)):
        return wind
    w = np.asarray(wind, dtype=float).ravel()
    return None if not w.any() else ca.DM(w)


def _rk4(f, x, h):
    k1 = f(x, 0.0)
    k2 = f(x + 0.5 * h * k1, 0.5 * h)
    k3 = f(x + 0.5 * h * k2, 0.5 * h)
    k4 = f(x + h * k3, h)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def integrate_held_command(vehicle: Vehicle, x, eta_cmd, dt: float, substeps: int = 2, method: str = "rk4-exact-motor",
                           clip: bool = True, wind=None):
    """State after ``dt`` seconds with the rotor command held, then the quaternion renormalised.

    ``clip=False`` leaves out the motors' clipping of the command, for callers (the OCP) that bound
    the command themselves and want derivatives without the kinks of min/max. ``wind``: a constant
    wind over the interval (3, m/s, world frame; None or zeros: still air, no wind term).

    Methods:
        ``rk4-exact-motor``: the motor lag is linear with a constant input, so the rotor speeds are
            integrated exactly, eta(t) = c + (eta0 - c) exp(-t / tau_m); the rigid body is
            integrated by classical RK4 over ``substeps`` equal sub-steps, with eta taken from the
            exact solution at each stage time. This removes the stiffness of the 5 ms lag.
        ``rk4``: classical RK4 on all 17 states.
    """
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    h = dt / substeps
    wind = _wind(wind)
    # dt may be symbolic (the OCP's interval length), and so may the motor time constant (calibration)
    exp = math.exp if isinstance(dt, (int, float)) and isinstance(vehicle.tau_m_s, (int, float)) else ca.exp
    if method == "rk4":
        for _ in range(substeps):
            x = _rk4(lambda s, _t: state_derivative(vehicle, s, eta_cmd, clip, wind), x, h)
    elif method == "rk4-exact-motor":
        target = clip_rotor_command(vehicle, eta_cmd) if clip else eta_cmd
        body, eta0 = x[0:13], x[ETA]
        for j in range(substeps):
            t0 = j * h

            def f(s, t, t0=t0):
                decay = exp(-(t0 + t) / vehicle.tau_m_s)
                return rigid_body_derivative(vehicle, s, target + (eta0 - target) * decay, wind)

            body = _rk4(f, body, h)
        eta_end = target + (eta0 - target) * exp(-dt / vehicle.tau_m_s)
        x = ca.vertcat(body, eta_end)
    else:
        raise ValueError(f"unknown integrator {method!r}; use 'rk4-exact-motor' or 'rk4'")
    q = x[Q] / ca.norm_2(x[Q])
    return ca.vertcat(x[0:6], q, x[10:17])


def step_function(vehicle: Vehicle, dt: float = 0.01, substeps: int = 2, method: str = "rk4-exact-motor",
                  clip: bool = True, wind=None) -> ca.Function:
    """``step(x[17], eta_cmd[4]) -> x_next[17]``: one held-command interval as a CasADi function."""
    x, u = ca.SX.sym("x", N_STATE), ca.SX.sym("eta_cmd", 4)
    x_next = integrate_held_command(vehicle, x, u, dt, substeps, method, clip, wind)
    return ca.Function("step", [x, u], [x_next], ["x", "eta_cmd"], ["x_next"])


def hover_state(vehicle: Vehicle, position=(0.0, 0.0, 0.0), yaw=0.0):
    """State (17,) hovering at ``position`` (m) with heading ``yaw`` (rad), rotors at hover speed.

    NumPy for numbers, broadcast over leading axes (positions (..., 3), yaws (...) -> (..., 17): a
    batch of flights' start states); a CasADi column for symbolic position or yaw (the exact
    planner's start)."""
    if isinstance(position, (ca.SX, ca.MX)) or isinstance(yaw, (ca.SX, ca.MX)):
        return ca.vertcat(position, ca.DM.zeros(3), *yaw_quaternion(yaw), ca.DM.zeros(3),
                          ca.DM.ones(4) * vehicle.hover_rotor_speed)
    position, yaw = np.asarray(position, float), np.asarray(yaw, float)
    x = np.zeros(np.broadcast_shapes(position.shape[:-1], yaw.shape) + (N_STATE,))
    x[..., P] = position
    x[..., Q] = np.stack(np.broadcast_arrays(*yaw_quaternion(yaw)), axis=-1)
    x[..., ETA] = vehicle.hover_rotor_speed
    return x
