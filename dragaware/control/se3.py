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

Htilt is the Hopf-fibration tilt of :mod:`dragaware.geometry`. :class:`SE3` and :class:`SE3Drag`
implement the :class:`~dragaware.control.base.Controller` interface.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..dynamics import ETA, Q, V, W, P, norm_with_zero_derivative_at_zero
from ..errors import InputError, finite_real
from ..geometry import hopf_tilt, hopf_yaw, quat_to_rotmat, rotz, vee
from ..vehicle import Vehicle


@dataclass(frozen=True)
class SE3Gains:
    """Gains of the paper's SE(3) controller (Lee et al.), as RotorPy's defaults with kp_att 544.

    kp_pos (1/s^2) and kd_pos (1/s) per world axis; kp_att (1/s^2) and kd_att (1/s) on the attitude.
    """

    kp_pos: tuple[float, float, float] = (6.5, 6.5, 15.0)
    kd_pos: tuple[float, float, float] = (4.0, 4.0, 9.0)
    kp_att: float = 544.0
    kd_att: float = 46.64

    def __post_init__(self):
        """Every gain a finite positive real number (a NaN gain would fly a non-finite loop)."""
        for name in ("kp_pos", "kd_pos"):
            given = getattr(self, name)
            try:
                values = [] if isinstance(given, (str, bytes)) else list(given)
            except TypeError:  # not a sequence (a number, a 0-d array)
                values = []
            if len(values) != 3:
                raise InputError(f"{name} needs 3 gains (x, y, z)")
            object.__setattr__(self, name, tuple(finite_real(v, f"{name} gain", positive=True) for v in values))
        for name in ("kp_att", "kd_att"):
            object.__setattr__(self, name, finite_real(getattr(self, name), name, positive=True))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


PAPER_GAINS = SE3Gains()


@dataclass(frozen=True)
class SE3:
    """The paper's SE(3) controller (module doc) with the given gains; ``model``: the vehicle its law
    assumes (mass, inertia, allocation, drag) where that differs from the vehicle flown."""

    gains: SE3Gains = field(default_factory=SE3Gains)
    model: Vehicle | None = None  # the vehicle the law believes it flies (mass, inertia, drag); None: the real one
    name = "se3"
    drag_compensation = False

    def __post_init__(self):
        if not isinstance(self.gains, SE3Gains):
            raise InputError(f"gains must be an SE3Gains, got {type(self.gains).__name__}")
        if self.model is not None and not isinstance(self.model, Vehicle):
            raise InputError(f"model must be a Vehicle or None, got {type(self.model).__name__}")

    def parameters(self) -> dict:
        # the model only where one is given, so every closed loop recorded before it keeps its digest
        return {"gains": self.gains.to_dict(), **({"model": self.model.to_dict()} if self.model is not None else {})}

    def command(self, vehicle: Vehicle, x, ref) -> dict:
        return se3_command(vehicle if self.model is None else self.model, x, ref, self.gains, self.drag_compensation)


@dataclass(frozen=True)
class SE3Drag(SE3):
    """The drag-compensated variant (the paper's "minsnap+drag" baseline): b3_des also cancels the
    vehicle's rotor and parasitic drag at the current velocity; thrust unchanged."""

    name = "se3-drag"
    drag_compensation = True


def se3_command(vehicle: Vehicle, x, ref, gains: SE3Gains = PAPER_GAINS, drag_compensation: bool = False):
    """Rotor commands and diagnostics of the controller at state x (17) and reference ref (11).

    Returns a dict of CasADi expressions: ``eta_cmd`` (4, rad/s, before the motors clip it),
    ``thrust`` (u1, N), ``moment`` (u2, 3, N m), ``R_des`` (3x3), ``yaw_cmd`` (Hopf yaw of R_des, rad).
    """
    p, v, q, w, eta = x[P], x[V], x[Q], x[W], x[ETA]
    p_ref, v_ref, a_ref, yaw_ref, yaw_rate_ref = ref[0:3], ref[3:6], ref[6:9], ref[9], ref[10]
    m, g = vehicle.mass_kg, vehicle.gravity
    R = quat_to_rotmat(q)

    force = m * (-ca.DM(gains.kp_pos) * (p - p_ref) - ca.DM(gains.kd_pos) * (v - v_ref) + a_ref + ca.vertcat(0, 0, g))
    thrust = ca.dot(force, R[:, 2])
    tilt_target = force
    if drag_compensation:
        tilt_target = force + vehicle.k_d * ca.sum1(eta) * v + norm_with_zero_derivative_at_zero(v) * (ca.DM(vehicle.parasitic_drag) * v)
    b3_des = tilt_target / ca.fmax(ca.norm_2(tilt_target), 1e-12)
    R_des = hopf_tilt(b3_des) @ rotz(yaw_ref)

    e_R = 0.5 * vee(R_des.T @ R - R.T @ R_des)
    e_w = w - ca.vertcat(0, 0, yaw_rate_ref)
    J = ca.DM(vehicle.inertia_kgm2)
    moment = J * (-gains.kp_att * e_R - gains.kd_att * e_w)

    rotor_forces = ca.DM(np.linalg.inv(vehicle.allocation)) @ ca.vertcat(thrust, moment)
    eta_cmd = ca.sign(rotor_forces) * ca.sqrt(ca.fabs(rotor_forces) / vehicle.k_eta)
    return {"eta_cmd": eta_cmd, "thrust": thrust, "moment": moment, "R_des": R_des, "yaw_cmd": hopf_yaw(R_des)}
