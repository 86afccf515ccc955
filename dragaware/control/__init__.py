"""Tracking controllers: the :class:`Controller` interface, the paper's SE(3) controller and its
drag-compensated variant, and the predictive :class:`NMPC`. The strings ``"se3"`` and ``"se3-drag"``
are shorthands for ``SE3()`` and ``SE3Drag()`` with the paper's gains, ``"nmpc"`` and ``"nmpc-drag"``
for ``NMPC("nominal")`` and ``NMPC("drag")``."""

from __future__ import annotations

from ..errors import InputError
from .base import N_REF, Controller, controller_function, describe
from .nmpc import NMPC, NMPCWeights, is_predictive
from .se3 import PAPER_GAINS, SE3, SE3Drag, SE3Gains

SHORTHANDS = {"se3": SE3, "se3-drag": SE3Drag, "nmpc": lambda: NMPC("nominal"), "nmpc-drag": lambda: NMPC("drag")}
CONTROLLER_NAMES = tuple(SHORTHANDS)
LAW_NAMES = tuple(name for name in SHORTHANDS if not name.startswith("nmpc"))  # those with a symbolic law


def get_controller(controller: "Controller | str") -> Controller:
    """A controller object from a shorthand (``se3``, ``se3-drag``, ``nmpc``, ``nmpc-drag``) or the object itself."""
    if isinstance(controller, str):
        try:
            return SHORTHANDS[controller]()
        except KeyError:
            raise InputError(f"unknown controller {controller!r}; use one of {', '.join(SHORTHANDS)} "
                             "or a Controller object") from None
    if not isinstance(controller, Controller):
        raise InputError(f"{type(controller).__name__} object is not a controller (it needs name, parameters() and command())")
    return controller


__all__ = ["Controller", "SE3", "SE3Drag", "SE3Gains", "NMPC", "NMPCWeights", "is_predictive", "PAPER_GAINS", "N_REF",
           "CONTROLLER_NAMES", "LAW_NAMES", "controller_function", "describe", "get_controller"]
