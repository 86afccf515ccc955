"""Nonlinear model-predictive control on the project's own quadrotor model, symbolic pieces.

A predictive controller does not write a control law as an expression of the current state: at
every control step it solves an optimal control problem over a horizon of N intervals of h seconds,

    min  sum_{i=0..N-1} |r(X_i, U_i, ref_i)|^2 + |r_N(X_N, ref_N)|^2
    s.t. X_0 = x (the measured state),  X_{i+1} = F(X_i, U_i),  eta_min <= U_i <= eta_max,

and applies U_0 (rotor speed commands, rad/s) until the next step. ``ref_i`` is the spline reference
previewed at t + i h. The residual r weighs position (m), velocity (m/s), heading (the sine of the
yaw error, through the body x axis), body rates (rad/s) and rotor speeds against the hover-thrust
feed-forward of the reference's acceleration (krad/s); see :class:`NMPCWeights`.

F is one interval of :func:`dragaware.dynamics.integrate_held_command` (the simulator's own
integrator, clipping left out: the bounds hold the command inside the motors' range) on the
**prediction model**:

* ``"drag"``: the vehicle itself (parasitic and rotor drag, translational lift, motor lag);
* ``"nominal"``: the vehicle with every aerodynamic coefficient zero and no motor lag (the rotor
  speeds follow the command at once), the textbook rigid-body model.

The states are scaled for the solver: rotor speeds in krad/s (:data:`ROTOR_SCALE`), all else SI.
The numeric solver lives in :mod:`dragaware.sim.nmpc_solver` and the flight in
:mod:`dragaware.sim.predictive`; this module only writes the problem.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import dynamics
from ..errors import InputError, finite_real, is_seed
from ..geometry import quat_to_rotmat
from ..vehicle import Vehicle

PREDICTION_MODELS = ("nominal", "drag")
SOLVERS = ("rti", "sqp", "fatrop")  # one Gauss-Newton SQP iteration per step, iterated, or fatrop's interior point
ROTOR_SCALE = 1000.0  # rad/s per solver unit of rotor speed
N_PREVIEW = 11  # per previewed point: p (3), v (3), yaw, feed-forward rotor speed (4, solver units)
MAX_HORIZON = 200


@dataclass(frozen=True)
class NMPCWeights:
    """Scales of the NMPC's residual (its squares are the cost): ``position`` per m, ``velocity`` per
    m/s, ``heading`` per unit sine of the yaw error, ``rate`` per rad/s of body rate, ``rotor`` per
    krad/s of rotor speed away from the hover feed-forward; ``terminal`` multiplies the last state's."""

    position: float = 10.0
    velocity: float = 3.0
    heading: float = 3.0
    rate: float = 0.5
    rotor: float = 1.0
    terminal: float = 2.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, finite_real(getattr(self, f.name), f"NMPC weight {f.name}", positive=True))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class NMPC:
    """A nonlinear model-predictive controller (module doc) with the Controller interface's name and
    parameters; ``predictive = True`` tells the closed loop to fly it through
    :mod:`dragaware.sim.predictive` rather than inline a law.

    Args:
        prediction: ``"drag"`` or ``"nominal"`` (module doc).
        horizon: intervals N of the prediction.
        interval_s: length h of each interval, s.
        substeps: RK4 sub-steps of the prediction per interval.
        weights: the residual's scales (:class:`NMPCWeights`).
        solver: ``"rti"`` (one Gauss-Newton SQP iteration per control step, warm-started from the last
            step's solution shifted by one control period), ``"sqp"`` (iterated until the step is
            below 1e-6 or ``max_iterations``) or ``"fatrop"`` (CasADi's structure-exploiting interior
            point method on the same problem with its exact Hessian, to convergence: the comparison).
        max_iterations: iterations per step for ``"sqp"`` and ``"fatrop"``.
        model: the vehicle the prediction assumes (its rotor limits included); None: the vehicle flown.
    """

    prediction: str = "drag"
    horizon: int = 20
    interval_s: float = 0.02
    substeps: int = 1
    weights: NMPCWeights = field(default_factory=NMPCWeights)
    solver: str = "rti"
    max_iterations: int = 20
    model: Vehicle | None = None
    predictive = True

    def __post_init__(self):
        if self.prediction not in PREDICTION_MODELS:
            raise InputError(f"unknown prediction model {self.prediction!r}; use one of {', '.join(PREDICTION_MODELS)}")
        if self.solver not in SOLVERS:
            raise InputError(f"unknown NMPC solver {self.solver!r}; use one of {', '.join(SOLVERS)}")
        for name, top in (("horizon", MAX_HORIZON), ("substeps", 64), ("max_iterations", 1000)):
            if not (is_seed(getattr(self, name)) and 1 <= getattr(self, name) <= top):
                raise InputError(f"NMPC {name} must be an integer from 1 to {top}")
        object.__setattr__(self, "interval_s", finite_real(self.interval_s, "NMPC interval_s", positive=True))
        if not isinstance(self.weights, NMPCWeights):
            raise InputError(f"weights must be an NMPCWeights, got {type(self.weights).__name__}")
        if self.model is not None and not isinstance(self.model, Vehicle):
            raise InputError(f"model must be a Vehicle or None, got {type(self.model).__name__}")

    @property
    def name(self) -> str:
        return "nmpc-drag" if self.prediction == "drag" else "nmpc"

    def parameters(self) -> dict:
        return {"prediction": self.prediction, "horizon": self.horizon, "interval_s": self.interval_s,
                "substeps": self.substeps, "weights": self.weights.to_dict(), "solver": self.solver,
                "max_iterations": self.max_iterations, **({"model": self.model.to_dict()} if self.model is not None else {})}

    def command(self, vehicle: Vehicle, x, ref) -> dict:
        raise NotImplementedError(f"{self.name} is predictive: it has no closed-form law of the current state")

    def believed_vehicle(self, vehicle: Vehicle) -> Vehicle:
        """The vehicle the controller assumes when it flies ``vehicle``: its model, else the vehicle."""
        return vehicle if self.model is None else self.model

    def prediction_vehicle(self, vehicle: Vehicle) -> Vehicle:
        """The vehicle the prediction integrates (module doc), given the one believed in."""
        if self.prediction == "drag":
            return vehicle
        return dataclasses.replace(vehicle, parasitic_drag=(0.0, 0.0, 0.0), k_d=0.0, k_z=0.0, k_h=0.0)


def nmpc_from_parameters(parameters: dict) -> NMPC:
    """The NMPC of :meth:`NMPC.parameters`."""
    from ..vehicle import vehicle_from_dict

    p = dict(parameters)
    p["weights"] = NMPCWeights(**p["weights"])
    if "model" in p:
        p["model"] = vehicle_from_dict(p["model"])
    return NMPC(**p)


def is_predictive(controller) -> bool:
    """Whether the controller solves a problem each step instead of writing a symbolic law."""
    return bool(getattr(controller, "predictive", False))


def _scale() -> ca.DM:
    return ca.DM([1.0] * 13 + [ROTOR_SCALE] * 4)


def prediction_step(nmpc: NMPC, vehicle: Vehicle) -> ca.Function:
    """``F(x[17], u[4]) -> x_next[17]`` over one interval, in solver units (module doc)."""
    model = nmpc.prediction_vehicle(vehicle)
    xs, us = ca.SX.sym("x", dynamics.N_STATE), ca.SX.sym("u", 4)
    x, u = _scale() * xs, ROTOR_SCALE * us
    if nmpc.prediction == "drag":
        x_next = dynamics.integrate_held_command(model, x, u, nmpc.interval_s, nmpc.substeps, clip=False)
    else:
        body, h = x[0:13], nmpc.interval_s / nmpc.substeps
        f = lambda s: dynamics.rigid_body_derivative(model, s, u)  # noqa: E731
        for _ in range(nmpc.substeps):
            k1 = f(body)
            k2 = f(body + 0.5 * h * k1)
            k3 = f(body + 0.5 * h * k2)
            k4 = f(body + h * k3)
            body = body + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        q = body[6:10] / ca.norm_2(body[6:10])
        x_next = ca.vertcat(body[0:6], q, body[10:13], u)
    return ca.Function("nmpc_step", [xs, us], [x_next / _scale()], ["x", "u"], ["x_next"])


def stage_residual(nmpc: NMPC, x, u, ref, terminal: bool = False):
    """The residual r (module doc) of state x (17, solver units), command u (4, solver units) and one
    previewed point ref (:data:`N_PREVIEW`)."""
    w = nmpc.weights
    bx = quat_to_rotmat(x[6:10])[:, 0]
    heading = bx[1] * ca.cos(ref[6]) - bx[0] * ca.sin(ref[6])
    k = w.terminal if terminal else 1.0
    r = [k * w.position * (x[0:3] - ref[0:3]), k * w.velocity * (x[3:6] - ref[3:6]), k * w.heading * heading,
         k * w.rate * x[10:13]]
    if not terminal:
        r.append(w.rotor * (u - ref[7:11]))
    return ca.vertcat(*r)


def multiple_shooting(nmpc: NMPC, vehicle: Vehicle):
    """The NLP in stage order as SX: (w, p, residual, defects) with w = (X_0, U_0, ..., X_N) in solver
    units, p = (x (17, solver units), the N+1 previewed points), the defects F(X_i, U_i) - X_{i+1}."""
    F = prediction_step(nmpc, vehicle)
    N, nx = nmpc.horizon, dynamics.N_STATE
    X = [ca.SX.sym(f"X{i}", nx) for i in range(N + 1)]
    U = [ca.SX.sym(f"U{i}", 4) for i in range(N)]
    p = ca.SX.sym("p", nx + (N + 1) * N_PREVIEW)
    refs = ca.reshape(p[nx:], N_PREVIEW, N + 1)
    w, residual, defects = [], [], []
    for i in range(N):
        w += [X[i], U[i]]
        residual.append(stage_residual(nmpc, X[i], U[i], refs[:, i]))
        defects.append(F(X[i], U[i]) - X[i + 1])
    w.append(X[N])
    residual.append(stage_residual(nmpc, X[N], None, refs[:, N], terminal=True))
    return ca.vertcat(*w), p, ca.vertcat(*residual), ca.vertcat(*defects)


def hover_feedforward(vehicle: Vehicle, accel) -> np.ndarray:
    """Rotor speed (solver units) that gives thrust m |a + g e3| split evenly: (K,) for accel (K, 3)."""
    a = np.asarray(accel, float) + np.array([0.0, 0.0, vehicle.gravity])
    thrust = vehicle.mass_kg * np.linalg.norm(a, axis=-1)
    return np.sqrt(thrust / (vehicle.n_rotors * vehicle.k_eta)) / ROTOR_SCALE


def horizon_times(nmpc: NMPC) -> np.ndarray:
    """Offsets i h, i = 0..N, of the previewed points from the current time, s."""
    return np.arange(nmpc.horizon + 1) * nmpc.interval_s


__all__ = ["NMPC", "NMPCWeights", "PREDICTION_MODELS", "SOLVERS", "is_predictive", "nmpc_from_parameters"]
