"""The vehicle as it really is: how far it may differ from its model, and the vehicles that differ.

A :class:`Perturbation` is one vehicle that differs from the model: factors on the parasitic and
rotor drag (all of c_Dx, c_Dy, c_Dz, k_d, k_z alike), the mass, the inertia, the motor time constant
and the thrust coefficient, and a constant wind (m/s, world frame). :meth:`Perturbation.loop` flies
it: the closed loop's vehicle replaced by the perturbed one and the wind added to the loop's own
(still air unless the loop was planned for a wind), while the
controller keeps believing the loop's own (nominal) vehicle (``model=``), as a controller tuned on
a model would.

An :class:`UncertaintySet` says how far a vehicle may differ: a range per factor and the largest
wind speed. It names

* its **corners** (:meth:`UncertaintySet.ensemble`): the small ensemble a plan is verified on
  (:mod:`dragaware.planners.verdict`): each factor at each end of its range, the others as
  modelled; with ``corners="joint"`` also the thrust-to-weight ratio at each end (the lightest mass
  with the largest thrust coefficient, and the reverse), alone and with the drag at each end, and
  the attitude response at each end (the smallest inertia with the shortest motor lag, and the
  reverse); where the set has wind, its largest speed and half of it from eight horizontal
  directions;
* its **draws** (:meth:`UncertaintySet.draw`): random combinations, every factor log-uniform in its
  range and the wind uniform in the horizontal disc of its radius, one per (seed, index), the same in
  any batch.

:data:`UNCERTAINTY_SETS` holds the named sets: ``nominal`` (no uncertainty: verification on the
model alone); ``crazyflie`` (drag x0.5 to x2, mass +-10%, inertia +-20%, motor time constant x0.5
to x3, thrust coefficient +-5%; ten single-factor corners; the default of :func:`dragaware.plan`);
``crazyflie-joint`` (the same box, 18 corners with the paired ones); ``crazyflie-wind`` (the ten
corners and a horizontal wind up to 3 m/s, 26 corners). What each costs and covers: the results
README of the experiments.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .vehicle import Vehicle

FACTORS = ("drag", "mass", "inertia", "motor_time_constant", "thrust_coefficient")
WIND_ANGLES = tuple(k * math.pi / 4 for k in range(8))  # the corners' horizontal wind directions, rad


@dataclass(frozen=True)
class Perturbation:
    """One vehicle that differs from its model: a factor per :data:`FACTORS` entry (1: as modelled)
    and a constant wind (m/s, world frame)."""

    drag: float = 1.0
    mass: float = 1.0
    inertia: float = 1.0
    motor_time_constant: float = 1.0
    thrust_coefficient: float = 1.0
    wind_m_s: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in FACTORS:
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
                raise InputError(f"perturbation factor {name} must be a finite positive number, got {value!r}")
            object.__setattr__(self, name, float(value))
        wind = tuple(float(w) for w in self.wind_m_s)
        if len(wind) != 3 or not all(math.isfinite(w) for w in wind):
            raise InputError(f"wind must be 3 finite components (m/s), got {self.wind_m_s!r}")
        object.__setattr__(self, "wind_m_s", wind)

    @property
    def is_nominal(self) -> bool:
        return all(getattr(self, name) == 1.0 for name in FACTORS) and not any(self.wind_m_s)

    def label(self, wind: bool = True) -> str:
        """A short name: the factors that differ and (``wind``) the wind, e.g. ``drag x2, wind (3, 0, 0) m/s``."""
        parts = [f"{name.replace('_', ' ')} x{getattr(self, name):.3g}" for name in FACTORS if getattr(self, name) != 1.0]
        if wind and any(self.wind_m_s):
            parts.append("wind (" + ", ".join(f"{w:.3g}" for w in self.wind_m_s) + ") m/s")
        return ", ".join(parts) or "nominal"

    def vehicle(self, base: Vehicle) -> Vehicle:
        """``base`` with the factors applied (its name says how it differs)."""
        if all(getattr(self, name) == 1.0 for name in FACTORS):
            return base
        d = self.drag
        return dataclasses.replace(
            base, name=f"{base.name} ({self.label(wind=False)})",
            mass_kg=base.mass_kg * self.mass, inertia_kgm2=tuple(i * self.inertia for i in base.inertia_kgm2),
            parasitic_drag=tuple(c * d for c in base.parasitic_drag), k_d=base.k_d * d, k_z=base.k_z * d,
            tau_m_s=base.tau_m_s * self.motor_time_constant, k_eta=base.k_eta * self.thrust_coefficient)

    def loop(self, loop):
        """The closed loop ``loop`` flying this vehicle with this wind added to the loop's own, its
        controller still believing ``loop``'s vehicle (the loop itself where the perturbation is nominal)."""
        if self.is_nominal:
            return loop
        controller = loop.controller
        if getattr(controller, "model", "absent") is None:
            controller = dataclasses.replace(controller, model=loop.vehicle)
        wind = tuple(a + b for a, b in zip(loop.wind, self.wind_m_s))
        return dataclasses.replace(loop, vehicle=self.vehicle(loop.vehicle), controller=controller, wind=wind)

    def to_dict(self) -> dict:
        return {**{name: getattr(self, name) for name in FACTORS}, "wind_m_s": list(self.wind_m_s)}


@dataclass(frozen=True)
class UncertaintySet:
    """How far the vehicle may differ from its model: (low, high) per factor (multiples of the
    modelled value) and ``wind_m_s`` the largest horizontal wind speed, m/s (module doc)."""

    name: str
    drag: tuple = (1.0, 1.0)
    mass: tuple = (1.0, 1.0)
    inertia: tuple = (1.0, 1.0)
    motor_time_constant: tuple = (1.0, 1.0)
    thrust_coefficient: tuple = (1.0, 1.0)
    wind_m_s: float = 0.0
    corners: str = "single"  # or "joint": the paired corners too (module doc)

    def __post_init__(self):
        if self.corners not in ("single", "joint"):
            raise InputError(f"corners must be 'single' or 'joint', got {self.corners!r}")
        for name in FACTORS:
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= 1.0 <= hi):
                raise InputError(f"uncertainty range of {name} must hold 1 and be positive, got {getattr(self, name)!r}")
            object.__setattr__(self, name, (lo, hi))
        if not (math.isfinite(self.wind_m_s) and self.wind_m_s >= 0):
            raise InputError(f"the largest wind must be finite and non-negative, got {self.wind_m_s!r}")

    @property
    def is_nominal(self) -> bool:
        return not self.ensemble()

    def ensemble(self) -> tuple[Perturbation, ...]:
        """The corners (module doc), without repeats or the nominal vehicle; empty for the nominal set."""
        out = [Perturbation(**{name: end}) for name in FACTORS for end in getattr(self, name)]
        if self.corners == "joint":
            (d_lo, d_hi), (m_lo, m_hi), (k_lo, k_hi) = self.drag, self.mass, self.thrust_coefficient
            (i_lo, i_hi), (t_lo, t_hi) = self.inertia, self.motor_time_constant
            lift = ({"mass": m_lo, "thrust_coefficient": k_hi}, {"mass": m_hi, "thrust_coefficient": k_lo})  # thrust/weight ends
            out += [Perturbation(drag=d, **w) for d in (d_lo, d_hi) for w in lift] + [Perturbation(**w) for w in lift]
            out += [Perturbation(inertia=i_lo, motor_time_constant=t_lo), Perturbation(inertia=i_hi, motor_time_constant=t_hi)]
        if self.wind_m_s > 0:
            out += [Perturbation(wind_m_s=(s * math.cos(a), s * math.sin(a), 0.0))
                    for s in (self.wind_m_s, self.wind_m_s / 2) for a in WIND_ANGLES]
        unique = []
        for p in out:
            if not p.is_nominal and p not in unique:
                unique.append(p)
        return tuple(unique)

    def draw(self, seed: int, index: int) -> Perturbation:
        """The random combination of (seed, index) (module doc)."""
        rng = np.random.default_rng([int(seed), int(index)])
        factors = {name: float(np.exp(rng.uniform(*np.log(getattr(self, name))))) for name in FACTORS}
        r, angle = self.wind_m_s * math.sqrt(rng.uniform()), rng.uniform(0.0, 2 * math.pi)
        return Perturbation(**factors, wind_m_s=(r * math.cos(angle), r * math.sin(angle), 0.0))

    def to_dict(self) -> dict:
        return {"name": self.name, **{name: list(getattr(self, name)) for name in FACTORS}, "wind_m_s": self.wind_m_s,
                "corners": self.corners}


NOMINAL = UncertaintySet("nominal")
CRAZYFLIE = UncertaintySet("crazyflie", drag=(0.5, 2.0), mass=(0.9, 1.1), inertia=(0.8, 1.2), motor_time_constant=(0.5, 3.0),
                           thrust_coefficient=(0.95, 1.05))
CRAZYFLIE_JOINT = dataclasses.replace(CRAZYFLIE, name="crazyflie-joint", corners="joint")
CRAZYFLIE_WIND = dataclasses.replace(CRAZYFLIE, name="crazyflie-wind", wind_m_s=3.0)
UNCERTAINTY_SETS = {u.name: u for u in (NOMINAL, CRAZYFLIE, CRAZYFLIE_JOINT, CRAZYFLIE_WIND)}
DEFAULT_UNCERTAINTY = "crazyflie"  # what da.plan verifies on unless told (the results README: what each set costs)


def get_uncertainty(name) -> UncertaintySet:
    """A named uncertainty set (:data:`UNCERTAINTY_SETS`), or the set itself."""
    if isinstance(name, UncertaintySet):
        return name
    try:
        return UNCERTAINTY_SETS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown uncertainty set {name!r}; named sets: {', '.join(UNCERTAINTY_SETS)}") from None


__all__ = ["Perturbation", "UncertaintySet", "UNCERTAINTY_SETS", "NOMINAL", "CRAZYFLIE", "CRAZYFLIE_JOINT", "CRAZYFLIE_WIND", "DEFAULT_UNCERTAINTY",
           "get_uncertainty", "FACTORS"]
