"""Rotations as CasADi expressions: quaternions, the Hopf-fibration tilt and yaw, and the vee map.

Quaternions are scalar-last (qx, qy, qz, qw) and rotate body to world. The Hopf decomposition
writes a rotation as R = Htilt(R e3) Rz(yaw): a tilt that moves e3 onto the body z axis with no
twist about it, then a heading. Both the controller (its desired attitude) and the cost labels
(the yaw read off the attitude) use it.

    Htilt(b) = [[1 - bx^2/(1+bz), -bx by/(1+bz), bx], [-bx by/(1+bz), 1 - by^2/(1+bz), by], [-bx, -by, bz]]

is singular at b = -e3 (pointing straight down); there the chart of the opposite pole is used,
diag(1, -1, -1) Htilt(diag(1, -1, -1) b), which is a rotation with the same third column.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

HOPF_POLE_MARGIN = 1e-6  # use the other chart when 1 + b3_z falls below this
_FLIP = ca.DM(np.diag([1.0, -1.0, -1.0]))


def quat_to_rotmat(q):
    """Rotation matrix (body to world) of a unit quaternion (qx, qy, qz, qw)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def quat_derivative(q, w):
    """Time derivative of a scalar-last quaternion under body rates w (rad/s)."""
    qv, qw = q[0:3], q[3]
    return ca.vertcat(0.5 * (qw * w + ca.cross(qv, w)), -0.5 * ca.dot(qv, w))


def yaw_quaternion(yaw):
    """The level attitude heading ``yaw`` (rad) as a scalar-last quaternion (a float or a CasADi symbol)."""
    lib = ca if isinstance(yaw, (ca.SX, ca.MX)) else np
    return (0.0, 0.0, lib.sin(yaw / 2), lib.cos(yaw / 2))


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
    """Rotation about the world z axis by yaw (rad)."""
    c, s = ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def hopf_yaw(R):
    """Yaw of R in its Hopf decomposition R = Htilt(R e3) Rz(yaw), rad in (-pi, pi]."""
    M = hopf_tilt(R[:, 2]).T @ R
    return ca.atan2(M[1, 0], M[0, 0])


def vee(S):
    """The vector of a skew-symmetric 3x3 matrix."""
    return ca.vertcat(-S[1, 2], S[0, 2], -S[0, 1])


def wrap_angle(a):
    """a wrapped to (-pi, pi], rad."""
    return ca.atan2(ca.sin(a), ca.cos(a))
