"""The paper's SE(3) tracking controller (Lee et al.) and its drag-compensated variant, symbolic.

Given the state and the reference (p, v, a, yaw, yaw_dot) at one sample:

    F = m (-kp e_p - kd e_v + a_ref + g e3)                    desired force, N (world)
    u1 = F . R e3                                              collective thrust, N
    b3_des = F / |F|          (se3)
    b3_des = (F + k_d (sum eta) v + |v| C v) / |...|           (se3-drag: the "minsnap+drag" baseline)
    R_des = Htilt(b3_des) Rz(yaw_ref)                          Hopf-fibration attitude
    e_R = vee(R_des'R - R'R_des) / 2,  e_w = w - (0, 0, yaw_dot_ref)
    u2 = J (-kp_att e_R - kd_att e_w)                          body moment, N m (no w x Jw term)
    eta_cmd = sign(f) sqrt(|f| / k_eta),  f = A^-1 (u1, u2)    rotor speed commands, rad/s

Htilt(b) = [[1 - bx^2/(1+bz), -bx by/(1+bz), bx], [-bx by/(1+bz), 1 - by^2/(1+bz), by], [-bx, -by, bz]]
is singular at b = -e3 (pointing straight down); there the chart of the opposite pole is used,
diag(1, -1, -1) Htilt(diag(1, -1, -1) b), which is a rotation with the same third column.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics import ETA, Q, V, W, P, norm_with_zero_derivative_at_zero, quat_to_rotmat
from ..vehicle import PAPER_GAINS, SE3Gains, Vehicle

CONTROLLERS = ("se3", "se3-drag")
N_REF = 11  # p (3), v (3), a (3), yaw, yaw_dot
HOPF_POLE_MARGIN = 1e-6  # use the other chart when 1 + b3_z falls below this
_FLIP = ca.DM(np.diag([1.0, -1.0, -1.0]))


def _tilt_regular(b, denom):
    bx, by, bz = b[0], b[1], b[2]
    return ca.vertcat(
        ca.horzcat(1 - bx * bx / denom, -bx * by / denom, bx),
        ca.horzcat(-bx * by / denom, 1 - by * by / denom, by),
        ca.horzcat(-bx, -by, bz),
    )


def hopf_tilt(b):
    """Rotation whose third column is the unit vector b, with no twist about it (Hopf chart)."""
    regular = 1 + b[2] > HOPF_POLE_MARGIN
    denom = ca.if_else(regular, 1 + b[2], 1.0)
    bf = _FLIP @ b
    denom_f = ca.if_else(regular, 1.0, 1 + bf[2])
    return ca.if_else(regular, _tilt_regular(b, denom), _FLIP @ _tilt_regular(bf, denom_f))


def rotz(yaw):
    c, s = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def hopf_yaw(R):
    """Yaw of R in its Hopf decomposition R = Htilt(R e3) Rz(yaw), rad in (-pi, pi]."""
    M = hopf_tilt(R[:, 2]).T @ R
    return ca.atan2(M[1, 0], M[0, 0])


def _vee(S):
    return ca.vertcat(-S[1, 2], S[0, 2], -S[0, 1])


def se3_command(vehicle: Vehicle, x, ref, controller: str = "se3", gains: SE3Gains = PAPER_GAINS):
    """Rotor commands and diagnostics of the controller at state x (17) and reference ref (11).

    Returns a dict of CasADi expressions: ``eta_cmd`` (4, rad/s, before the motors clip it),
    ``thrust`` (u1, N), ``moment`` (u2, 3, N m), ``R_des`` (3x3), ``yaw_cmd`` (Hopf yaw of R_des, rad).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; use one of {', '.join(CONTROLLERS)}")
    p, v, q, w, eta = x[P], x[V], x[Q], x[W], x[ETA]
    p_ref, v_ref, a_ref, yaw_ref, yaw_rate_ref = ref[0:3], ref[3:6], ref[6:9], ref[9], ref[10]
    m, g = vehicle.mass_kg, vehicle.gravity
    R = quat_to_rotmat(q)

    force = m * (-ca.DM(gains.kp_pos) * (p - p_ref) - ca.DM(gains.kd_pos) * (v - v_ref) + a_ref + ca.vertcat(0, 0, g))
    thrust = ca.dot(force, R[:, 2])
    tilt_target = force
    if controller == "se3-drag":
        tilt_target = force + vehicle.k_d * ca.sum1(eta) * v + norm_with_zero_derivative_at_zero(v) * (ca.DM(vehicle.parasitic_drag) * v)
    b3_des = tilt_target / ca.fmax(ca.norm_2(tilt_target), 1e-12)
    R_des = hopf_tilt(b3_des) @ rotz(yaw_ref)

    e_R = 0.5 * _vee(R_des.T @ R - R.T @ R_des)
    e_w = w - ca.vertcat(0, 0, yaw_rate_ref)
    J = ca.DM(vehicle.inertia_kgm2)
    moment = J * (-gains.kp_att * e_R - gains.kd_att * e_w)

    rotor_forces = ca.DM(np.linalg.inv(vehicle.allocation)) @ ca.vertcat(thrust, moment)
    eta_cmd = ca.sign(rotor_forces) * ca.sqrt(ca.fabs(rotor_forces) / vehicle.k_eta)
    return {"eta_cmd": eta_cmd, "thrust": thrust, "moment": moment, "R_des": R_des, "yaw_cmd": hopf_yaw(R_des)}


def controller_function(vehicle: Vehicle, controller: str = "se3", gains: SE3Gains = PAPER_GAINS) -> ca.Function:
    """``se3(x[17], ref[11]) -> (eta_cmd[4], thrust, moment[3], yaw_cmd)`` as a CasADi SX function."""
    x, ref = ca.SX.sym("x", 17), ca.SX.sym("ref", N_REF)
    out = se3_command(vehicle, x, ref, controller, gains)
    return ca.Function(
        controller.replace("-", "_"),
        [x, ref],
        [out["eta_cmd"], out["thrust"], out["moment"], out["yaw_cmd"]],
        ["x", "ref"],
        ["eta_cmd", "thrust", "moment", "yaw_cmd"],
    )
