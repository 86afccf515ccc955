"""The controller interface: what the closed loop needs from a tracking controller.

A controller is an immutable object with a ``name``, its ``parameters()`` (a JSON-serialisable dict,
part of the closed loop's identity in dataset manifests and model files) and ``command(vehicle, x,
ref)``, which writes its control law as CasADi expressions of

* ``x`` (17): the vehicle state (see :mod:`dragaware.dynamics`), and
* ``ref`` (11): the reference (p (3) m, v (3) m/s, a (3) m/s^2, yaw rad, yaw_dot rad/s),

and returns a dict of expressions: ``eta_cmd`` (4 rotor speed commands, rad/s, before the motors
clip them), ``thrust`` (collective thrust u1, N), ``moment`` (body moment u2 (3), N m) and ``yaw_cmd``
(the heading the controller commands, rad; the yaw error of the labels is measured against it).

Because the law is symbolic, the simulator, the exact planner's gradients and the OCP's initial
guess all use the same expressions. A new controller is a new class with these three members.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as ca

from ..dynamics import N_STATE
from ..errors import InputError
from ..vehicle import Vehicle

N_REF = 11  # p (3), v (3), a (3), yaw, yaw_dot


@runtime_checkable
class Controller(Protocol):
    """A tracking controller (module doc)."""

    name: str

    def parameters(self) -> dict:
        """The controller's parameters, JSON-serialisable (in the closed loop's digest)."""
        ...

    def command(self, vehicle: Vehicle, x, ref) -> dict:
        """``eta_cmd``, ``thrust``, ``moment``, ``yaw_cmd`` as CasADi expressions of x (17) and ref (11)."""
        ...


def describe(controller: Controller) -> dict:
    """``{"name": ..., "parameters": {...}}``: how manifests and model files record a controller."""
    return {"name": controller.name, "parameters": controller.parameters()}


def controller_function(vehicle: Vehicle, controller: Controller) -> ca.Function:
    """``ctrl(x[17], ref[11]) -> (eta_cmd[4], thrust, moment[3], yaw_cmd)`` as a CasADi SX function."""
    x, ref = ca.SX.sym("x", N_STATE), ca.SX.sym("ref", N_REF)
    out = checked_command(controller, vehicle, x, ref)
    return ca.Function(
        controller.name.replace("-", "_"),
        [x, ref],
        [out["eta_cmd"], out["thrust"], out["moment"], out["yaw_cmd"]],
        ["x", "ref"],
        ["eta_cmd", "thrust", "moment", "yaw_cmd"],
    )


COMMAND_SIZES = {"eta_cmd": 4, "thrust": 1, "moment": 3, "yaw_cmd": 1}


def checked_command(controller: Controller, vehicle: Vehicle, x, ref) -> dict:
    """``controller.command(vehicle, x, ref)`` with its outputs as CasADi SX column vectors of the
    sizes the interface names (COMMAND_SIZES); one InputError for a controller that returns anything else."""
    name = getattr(controller, "name", type(controller).__name__)
    try:
        out = controller.command(vehicle, x, ref)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, RuntimeError, NotImplementedError) as exc:
        raise InputError(f"controller {name!r} failed to write its command: {type(exc).__name__} {exc}") from None
    if not isinstance(out, dict) or not set(COMMAND_SIZES) <= set(out):
        raise InputError(f"controller {name!r} must return a dict with {', '.join(COMMAND_SIZES)}")
    checked = dict(out)
    for key, size in COMMAND_SIZES.items():
        try:
            value = ca.SX(out[key]) if not isinstance(out[key], ca.SX) else out[key]
        except (NotImplementedError, TypeError, ValueError, RuntimeError):
            raise InputError(f"controller {name!r}: its {key} is not a CasADi expression or number") from None
        if value.numel() != size:
            raise InputError(f"controller {name!r}: its {key} must have {size} entries, got {value.numel()}")
        checked[key] = ca.reshape(value, size, 1)
    return checked
