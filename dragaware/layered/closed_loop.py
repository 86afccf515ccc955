"""One 10 ms sample of the closed loop (reference, SE(3) controller, vehicle) as one CasADi function.

``closed_loop_step(x[17], coef[4(n+1)], tau, noise[4]) -> (x_next[17], sample[N_SAMPLE])``

* ``coef`` holds the current segment's coefficients of (x, y, z, yaw), ascending powers, and
  ``tau`` the local time in it (s); the reference (p, v, a, yaw, yaw_dot) is evaluated from them.
* the controller runs at state x, its rotor command is held for ``dt`` while the vehicle is
  integrated (:func:`dragaware.dynamics.integrate_held_command`); then ``noise`` (rad/s) is added
  to the rotor speeds, which are clipped to the vehicle's range, as RotorPy 3.0 does.
* ``sample`` records what was computed at x: see :data:`SAMPLE_FIELDS`.

Per-sample cost pieces (DESIGN.md): ``tracking = |p - p_ref|^2 + |v - v_ref|^2 + wrap(yaw - yaw_cmd)^2``
with yaw read from the attitude by the Hopf decomposition and yaw_cmd that of R_des (the
difference is wrapped to (-pi, pi]); ``effort = u1^2 + |u2|^2``; cost(rho_bar) = sum over samples of
tracking + rho_bar * effort. ``saturated`` is 1 where a raw rotor command left [min, max].
"""

from __future__ import annotations

import casadi as ca

from .. import dynamics, spline
from ..dynamics import P, V
from ..vehicle import PAPER_GAINS, SE3Gains, Vehicle
from .se3 import hopf_yaw, se3_command

SAMPLE_FIELDS = (
    "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "yaw_ref",
    "yaw", "yaw_cmd", "thrust_cmd", "mx_cmd", "my_cmd", "mz_cmd",
    "eta_cmd1", "eta_cmd2", "eta_cmd3", "eta_cmd4",
    "tracking", "effort", "position_error", "saturated",
)
N_SAMPLE = len(SAMPLE_FIELDS)
SAMPLE = {name: i for i, name in enumerate(SAMPLE_FIELDS)}

DT = 0.01  # s, the controller period and the sample spacing


def reference_from_segment(coef, tau, degree: int):
    """(p, v, a, yaw, yaw_dot) = ref[11] from one segment's coefficients (4(n+1)) at local time tau."""
    nc = degree + 1
    rows = {r: ca.vertcat(*spline.basis(tau, r, degree)) for r in (0, 1, 2)}
    value = [ca.dot(coef[v * nc:(v + 1) * nc], rows[0]) for v in range(4)]
    rate = [ca.dot(coef[v * nc:(v + 1) * nc], rows[1]) for v in range(4)]
    accel = [ca.dot(coef[v * nc:(v + 1) * nc], rows[2]) for v in range(3)]
    return ca.vertcat(*value[0:3], *rate[0:3], *accel, value[3], rate[3])


def closed_loop_step(
    vehicle: Vehicle,
    controller: str = "se3",
    gains: SE3Gains = PAPER_GAINS,
    degree: int = 7,
    dt: float = DT,
    substeps: int = 2,
    integrator: str = "rk4-exact-motor",
) -> ca.Function:
    """The closed loop over one sample as a CasADi SX function (see module doc)."""
    x = ca.SX.sym("x", dynamics.N_STATE)
    coef = ca.SX.sym("coef", 4 * (degree + 1))
    tau = ca.SX.sym("tau")
    noise = ca.SX.sym("noise", 4)

    ref = reference_from_segment(coef, tau, degree)
    cmd = se3_command(vehicle, x, ref, controller, gains)
    x_next = dynamics.integrate_held_command(vehicle, x, cmd["eta_cmd"], dt, substeps, integrator)
    eta_next = ca.fmin(ca.fmax(x_next[13:17] + noise, vehicle.rotor_speed_min), vehicle.rotor_speed_max)
    x_next = ca.vertcat(x_next[0:13], eta_next)

    yaw = hopf_yaw(dynamics.quat_to_rotmat(x[6:10]))
    e_yaw = yaw - cmd["yaw_cmd"]
    e_yaw = ca.atan2(ca.sin(e_yaw), ca.cos(e_yaw))
    position_error = ca.sumsqr(x[P] - ref[0:3])
    tracking = position_error + ca.sumsqr(x[V] - ref[3:6]) + e_yaw**2
    effort = cmd["thrust"] ** 2 + ca.sumsqr(cmd["moment"])
    eta_cmd = cmd["eta_cmd"]
    saturated = ca.logic_or(ca.mmax(eta_cmd) > vehicle.rotor_speed_max, ca.mmin(eta_cmd) < vehicle.rotor_speed_min)
    sample = ca.vertcat(
        ref[0:6], ref[9], yaw, cmd["yaw_cmd"], cmd["thrust"], cmd["moment"], eta_cmd,
        tracking, effort, position_error, saturated,
    )
    return ca.Function(
        "closed_loop_step", [x, coef, tau, noise], [x_next, sample],
        ["x", "coef", "tau", "noise"], ["x_next", "sample"],
    )
