"""Vehicle parameters and presets.

Every number is in SI units: kg, m, s, rad/s, N. Presets are frozen dataclasses; derive variants
with :func:`dataclasses.replace`. Rotor speeds are in rad/s; thrust of rotor i is
``k_eta * eta_i**2`` along the body z axis.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError

GRAVITY = 9.81  # m/s^2, as RotorPy and the paper use


def _x_layout(arm_m: float) -> tuple[tuple[float, float, float], ...]:
    """Rotor hub positions of an X quadrotor, order (+,+), (+,-), (-,-), (-,+), in metres."""
    s = 0.70710678118  # the value RotorPy types in, so hub positions agree to the last bit
    return tuple((arm_m * a * s, arm_m * b * s, 0.0) for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1)))


@dataclass(frozen=True)
class Vehicle:
    """A quadrotor with thrust, yaw moment, rotor and parasitic drag, and first-order motor lag.

    Attributes:
        name: preset name.
        mass_kg: total mass, kg.
        inertia_kgm2: principal moments of inertia (Ixx, Iyy, Izz), kg m^2.
        rotor_positions_m: hub position of each rotor in the body frame, m.
        rotor_directions: +1 / -1 spin direction of each rotor (sign of its yaw moment).
        k_eta: thrust coefficient, N/(rad/s)^2.
        k_m: yaw-moment coefficient, N m/(rad/s)^2.
        k_d: in-plane rotor drag coefficient, N/((rad/s)(m/s)).
        k_z: induced-inflow (vertical) rotor drag coefficient, N/((rad/s)(m/s)).
        k_h: translational lift coefficient, N/(m/s)^2 (zero on the paper's Crazyflie).
        parasitic_drag: body-axis parasitic drag (c_Dx, c_Dy, c_Dz), N/(m/s)^2.
        tau_m_s: motor time constant, s.
        rotor_speed_min: lower clip of commanded rotor speed, rad/s.
        rotor_speed_max: upper clip of commanded rotor speed, rad/s.
        motor_noise_std: std of Gaussian noise added to the rotor speeds after each step, rad/s.
        gravity: m/s^2.
    """

    name: str
    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    rotor_positions_m: tuple[tuple[float, float, float], ...]
    rotor_directions: tuple[int, ...]
    k_eta: float
    k_m: float
    k_d: float
    k_z: float
    k_h: float
    parasitic_drag: tuple[float, float, float]
    tau_m_s: float
    rotor_speed_min: float
    rotor_speed_max: float
    motor_noise_std: float = 0.0
    gravity: float = GRAVITY

    def __post_init__(self):
        n = len(self.rotor_positions_m)
        if n != 4 or len(self.rotor_directions) != 4:
            raise ValueError("this model is a quadrotor: exactly 4 rotor positions and directions")
        values = [self.mass_kg, *self.inertia_kgm2, self.k_eta, self.k_m, self.tau_m_s, self.rotor_speed_max]
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError("mass, inertia, k_eta, k_m, tau_m and rotor_speed_max must be finite and positive")

    @property
    def n_rotors(self) -> int:
        return len(self.rotor_positions_m)

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which the four thrusts balance gravity, rad/s (derived, not typed in)."""
        return math.sqrt(self.mass_kg * self.gravity / (self.n_rotors * self.k_eta))

    @property
    def inertia_matrix(self) -> np.ndarray:
        return np.diag(self.inertia_kgm2)

    @property
    def allocation(self) -> np.ndarray:
        """4x4 matrix from rotor thrusts (N) to (collective thrust N, body moments N m).

        Rows: sum of thrusts; x and y moments of thrusts at the hubs (r_i x f e3); yaw moment
        k_m/k_eta * direction_i * f_i.
        """
        r = np.asarray(self.rotor_positions_m)
        d = np.asarray(self.rotor_directions, dtype=float)
        return np.vstack([np.ones(4), r[:, 1], -r[:, 0], (self.k_m / self.k_eta) * d])

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """sha256 of the parameters, for cache keys and model files."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


CRAZYFLIE_PAPER = Vehicle(
    name="crazyflie-paper",
    mass_kg=0.030,
    inertia_kgm2=(1.43e-5, 1.43e-5, 2.89e-5),
    rotor_positions_m=_x_layout(0.043),
    rotor_directions=(1, -1, 1, -1),
    k_eta=2.3e-8,
    k_m=7.8e-10,
    k_d=10.2506e-7,
    k_z=7.553e-7,
    k_h=0.0,
    parasitic_drag=(0.5e-2, 0.5e-2, 1e-2),
    tau_m_s=0.005,
    rotor_speed_min=0.0,
    rotor_speed_max=2500.0,
    motor_noise_std=100.0,
)
"""The Crazyflie as the paper configured RotorPy: crazyflie parameters with the hummingbird's
parasitic drag and 5 ms motor lag, motor noise 100 rad/s."""

HUMMINGBIRD = Vehicle(
    name="hummingbird",
    mass_kg=0.500,
    inertia_kgm2=(3.65e-3, 3.68e-3, 7.03e-3),
    rotor_positions_m=_x_layout(0.17),
    rotor_directions=(1, -1, 1, -1),
    k_eta=5.57e-6,
    k_m=1.36e-7,
    k_d=1.19e-4,
    k_z=2.32e-4,
    k_h=3.39e-3,
    parasitic_drag=(0.5e-2, 0.5e-2, 1e-2),
    tau_m_s=0.005,
    rotor_speed_min=0.0,
    rotor_speed_max=1500.0,
    motor_noise_std=0.0,
)
"""RotorPy's AscTec Hummingbird parameters."""

PRESETS: dict[str, Vehicle] = {v.name: v for v in (CRAZYFLIE_PAPER, HUMMINGBIRD)}


def vehicle_from_dict(d: dict) -> Vehicle:
    """The Vehicle of :meth:`Vehicle.to_dict` (JSON's lists back to tuples)."""
    v = dict(d)
    for key in ("inertia_kgm2", "rotor_directions", "parasitic_drag"):
        v[key] = tuple(v[key])
    v["rotor_positions_m"] = tuple(tuple(p) for p in v["rotor_positions_m"])
    return Vehicle(**v)


def get_vehicle(name: str | Vehicle) -> Vehicle:
    """A preset by name (``crazyflie-paper``, ``hummingbird``), or the vehicle itself."""
    if isinstance(name, Vehicle):
        return name
    if not isinstance(name, str):
        raise InputError(f"vehicle must be a preset name or a Vehicle, got {type(name).__name__}")
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(f"unknown vehicle {name!r}; presets: {', '.join(PRESETS)}") from None


__all__ = ["Vehicle", "CRAZYFLIE_PAPER", "HUMMINGBIRD", "PRESETS", "get_vehicle", "GRAVITY"]
