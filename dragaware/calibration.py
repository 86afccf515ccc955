"""Calibration from flight logs: the vehicle's drag, mass and motor lag fitted to what it did.

A LOG.csv of ``dragaware simulate`` (or of a real flight written in its columns) holds, every 10 ms,
the state x_k the controller saw and the rotor command u_k it sent. The rotor command is held for
one sample period, so the model predicts the next state as x_{k+1} = step(x_k, u_k; theta), the
simulator's own integrator (:func:`dragaware.dynamics.integrate_held_command`) with the fitted
parameters theta symbolic. :func:`calibrate` finds theta by Gauss-Newton with a Levenberg-Marquardt
damping on the residuals of every logged step:

    r_k = W (x_{k+1} - step(x_k, u_k; theta)),

W dividing each rigid-body state by a scale (:data:`RESIDUAL_SCALES`: 1 mm, 1 cm/s, 1e-3 of a unit
quaternion, 0.1 rad/s). The logged rotor speeds enter as each step's start; their next values are not
fitted, as the motor noise enters them after every step (fitted, that noise biases the motor time
constant and, through it, the weakly excited vertical drag; the rigid body's own motion within the
step tells the motor lag well enough). Each fitted parameter is a factor exp(theta_j) on its value in the starting vehicle, so
every iterate is positive and the steps are well scaled. Fitted by default
(:data:`FITTED`): parasitic drag in the body plane and along the body z axis, the in-plane and vertical
rotor drag coefficients, the mass, the inertia (one factor on its three moments) and the motor time
constant; the thrust and moment coefficients and the geometry are taken as known. A log tells forces
only relative to the thrust (rotor speeds are logged, thrusts are not): where the thrust coefficient
is off by a factor k, the fit returns the vehicle that flies alike, mass, drag and inertia each
divided by k. Steps where a rotor speed lies at its bound (where the motors' clip
meets the noise) and the last sample of a crashed flight are left out.
"""

from __future__ import annotations

import dataclasses
import io
import types
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import dynamics
from .errors import InputError
from .sim.backends import default_threads
from .vehicle import CRAZYFLIE_PAPER, Vehicle

FITTED = ("parasitic_drag_xy", "parasitic_drag_z", "k_d", "k_z", "mass_kg", "inertia", "tau_m_s")
RESIDUAL_SCALES = np.array([1e-3] * 3 + [1e-2] * 3 + [1e-3] * 4 + [1e-1] * 3)  # of the 13 rigid-body states
STATE_COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "qx", "qy", "qz", "qw", "wx", "wy", "wz", "eta1", "eta2", "eta3", "eta4")
COMMAND_COLUMNS = ("eta_cmd1", "eta_cmd2", "eta_cmd3", "eta_cmd4")


@dataclass
class Calibration:
    """The fitted vehicle and how well it fits: ``factors`` (fitted / starting value per parameter),
    ``residual_rms`` (weighted residual, before and after), ``steps`` used, ``iterations``;
    ``wind_m_s`` the wind the logs were flown in (world frame, m/s): fitted with ``fit_wind``, else
    the one given."""

    vehicle: Vehicle
    factors: dict
    residual_rms: tuple
    steps: int
    iterations: int
    logs: int
    wind_m_s: tuple = (0.0, 0.0, 0.0)
    wind_fitted: bool = False

    def to_dict(self) -> dict:
        return {"vehicle": self.vehicle.to_dict(), "factors": self.factors, "residual_rms": list(self.residual_rms),
                "steps": self.steps, "iterations": self.iterations, "logs": self.logs, "wind_m_s": list(self.wind_m_s),
                "wind_fitted": self.wind_fitted}


def read_log(path) -> tuple[np.ndarray, np.ndarray, float]:
    """(states (K, 17), rotor commands (K, 4) rad/s, sample period s) of a LOG.csv."""
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read flight log {str(path)!r}: {exc.strerror or exc}") from None
    header = text.partition("\n")[0].strip().split(",")
    missing = [c for c in ("t", *STATE_COLUMNS, *COMMAND_COLUMNS) if c not in header]
    if missing:
        raise InputError(f"{path}: not a flight log with rotor commands (LOG.csv of dragaware simulate); "
                         f"missing {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
    try:
        data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read flight log {str(path)!r}: {exc}") from None
    if data.shape[1] != len(header):
        raise InputError(f"{path}: rows of {data.shape[1]} values under a header of {len(header)} columns")
    col = {c: header.index(c) for c in header}
    if len(data) < 3 or not np.isfinite(data).all():
        raise InputError(f"{path}: a flight log needs at least 3 finite rows")
    t = data[:, col["t"]]
    dt = np.diff(t)
    step = float(np.median(dt))
    if not (step > 0 and np.allclose(dt[dt > 0], step, rtol=1e-6)):
        raise InputError(f"{path}: the samples must be equally spaced in t")
    return data[:, [col[c] for c in STATE_COLUMNS]], data[:, [col[c] for c in COMMAND_COLUMNS]], step


def _scaled(base: Vehicle, f: dict) -> dict:
    """The fitted fields of ``base`` times the factors ``f`` (one per :data:`FITTED` name; numbers or symbols)."""
    cx, cy, cz = base.parasitic_drag
    return {"parasitic_drag": (cx * f["parasitic_drag_xy"], cy * f["parasitic_drag_xy"], cz * f["parasitic_drag_z"]),
            "k_d": base.k_d * f["k_d"], "k_z": base.k_z * f["k_z"], "mass_kg": base.mass_kg * f["mass_kg"],
            "inertia_kgm2": tuple(i * f["inertia"] for i in base.inertia_kgm2), "tau_m_s": base.tau_m_s * f["tau_m_s"]}


def fitted_vehicle(base: Vehicle, factors: dict) -> Vehicle:
    """``base`` with each parameter of ``factors`` (names of :data:`FITTED`) multiplied by its factor."""
    f = {name: float(factors.get(name, 1.0)) for name in FITTED}
    return dataclasses.replace(base, name=f"{base.name} (calibrated)", **_scaled(base, f))


def _symbolic_vehicle(base: Vehicle, theta, fit):
    """A stand-in for ``base`` whose fitted parameters are base * exp(theta) (CasADi symbols)."""
    f = {name: 1.0 for name in FITTED}
    for j, name in enumerate(fit):
        f[name] = ca.exp(theta[j])
    return types.SimpleNamespace(**{**{k.name: getattr(base, k.name) for k in dataclasses.fields(base)}, **_scaled(base, f)})


def residual_function(base: Vehicle, fit, dt: float, substeps: int, integrator: str, wind=None,
                      fit_wind: bool = False) -> ca.Function:
    """``r(x[17], u[4], x_next[17], theta[len(fit) (+ 3)]) -> (W (x_next - step) of the 13 rigid-body
    states, its Jacobian in theta)``; with ``fit_wind`` the last three entries of theta are the wind
    (m/s, world frame), else ``wind`` is the given one."""
    x, u, xn = ca.SX.sym("x", 17), ca.SX.sym("u", 4), ca.SX.sym("x_next", 17)
    theta = ca.SX.sym("theta", len(fit) + (3 if fit_wind else 0))
    if fit_wind:
        wind = theta[len(fit):]
    pred = dynamics.integrate_held_command(_symbolic_vehicle(base, theta, fit), x, u, dt, substeps, integrator, wind=wind)
    r = (xn[0:13] - pred[0:13]) / ca.DM(RESIDUAL_SCALES)
    return ca.Function("calibration_residual", [x, u, xn, theta], [r, ca.jacobian(r, theta)])


def calibrate(logs, vehicle: Vehicle = CRAZYFLIE_PAPER, fit=FITTED, iterations: int = 50, substeps: int = 2,
              integrator: str = "rk4-exact-motor", wind=None, tolerance: float = 1e-10, fit_wind: bool = False) -> Calibration:
    """Fit ``fit`` (names of :data:`FITTED`) of ``vehicle`` to flight logs (paths of LOG.csv, or
    (states, commands, dt) tuples) by damped Gauss-Newton (module doc); ``wind`` (m/s) the air the
    logs were flown in, still by default; ``fit_wind``: fit a constant wind too (from ``wind`` or
    still air; the drag sees the airspeed, so the flights' own speeds tell the wind from the drag).
    Stops when the relative decrease of the sum of squares falls below ``tolerance`` or after
    ``iterations``."""
    fit = tuple(fit)
    unknown = [f for f in fit if f not in FITTED]
    if unknown or not fit:
        raise InputError(f"calibration fits some of {', '.join(FITTED)}; got {', '.join(unknown) or 'none'}")
    flights = [read_log(f) if isinstance(f, (str, Path)) else tuple(f) for f in logs]
    if not flights:
        raise InputError("calibration needs at least one flight log")
    dts = {round(f[2], 12) for f in flights}
    if len(dts) != 1:
        raise InputError("the flight logs differ in their sample period")
    dt = flights[0][2]
    X, U, Xn = [], [], []
    for states, commands, _ in flights:
        use = np.ones(len(states) - 1, bool)
        at_bound = ((states[1:, 13:] <= vehicle.rotor_speed_min + 1e-9) | (states[1:, 13:] >= vehicle.rotor_speed_max - 1e-9)).any(axis=1)
        use &= ~at_bound
        X.append(states[:-1][use]), U.append(commands[:-1][use]), Xn.append(states[1:][use])
    X, U, Xn = (np.concatenate(a) for a in (X, U, Xn))
    if len(X) < 2 * len(fit):
        raise InputError(f"the logs hold {len(X)} usable steps, fewer than twice the {len(fit)} parameters fitted")
    f = residual_function(vehicle, fit, dt, substeps, integrator, wind, fit_wind).map(len(X), "thread", default_threads())
    start_wind = np.zeros(3) if wind is None else np.asarray(wind, float).ravel()
    theta = np.concatenate([np.zeros(len(fit)), start_wind if fit_wind else []])
    P = len(theta)

    def evaluate(th):
        r, J = f(X.T, U.T, Xn.T, np.repeat(th[:, None], len(X), axis=1))
        r = np.asarray(r).T.ravel()  # (K * 13,)
        J = np.asarray(J).reshape(13, len(X), P).transpose(1, 0, 2).reshape(-1, P)
        return r, J

    r, J = evaluate(theta)
    start = cost = float(r @ r)
    damping, k = 1e-3, 0
    for k in range(1, iterations + 1):
        JtJ, g = J.T @ J, J.T @ r
        step = np.linalg.solve(JtJ + damping * np.diag(np.diag(JtJ) + 1e-12), -g)
        r_new, J_new = evaluate(theta + step)
        new = float(r_new @ r_new)
        if np.isfinite(new) and new < cost:
            done = (cost - new) <= tolerance * cost
            theta, r, J, cost = theta + step, r_new, J_new, new
            damping = max(damping / 3, 1e-9)
            if done:
                break
        else:
            damping *= 10
            if damping > 1e8:
                break
    factors = {name: float(np.exp(theta[j])) for j, name in enumerate(fit)}
    n = len(r)
    flown_in = tuple(float(w) for w in (theta[len(fit):] if fit_wind else start_wind))
    return Calibration(fitted_vehicle(vehicle, factors), factors, (float(np.sqrt(start / n)), float(np.sqrt(cost / n))),
                       len(X), k, len(flights), flown_in, fit_wind)


__all__ = ["Calibration", "calibrate", "read_log", "fitted_vehicle", "FITTED"]
