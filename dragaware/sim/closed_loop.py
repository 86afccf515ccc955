"""What flies: the closed loop of a spline reference, a tracking controller and the vehicle.

:class:`ClosedLoop` is one frozen, serialisable specification: the vehicle, the controller, the
integrator (scheme and sub-steps per sample), the sample period and the crash rule. Everything
that flies a spline or reasons about its flight takes its facts from here:

* the **schedule** (:meth:`ClosedLoop.schedule`): sample k flies at t_k = min(k dt, T),
  k = 0..K-1 with K = ceil(T / dt) + 1, T the spline's duration (after T the reference holds its
  final value); sample k lies in segment seg_k (the last one whose start is <= t_k) at local time
  tau_k = t_k - t_seg_k;
* the **air**: still by default; ``wind`` (m/s, world frame), a constant wind that every drag
  term sees as airspeed R'(v - wind) (:mod:`dragaware.dynamics`, as RotorPy);
* the **start state** (:meth:`ClosedLoop.start_state`): hovering at the first keyframe, heading
  its yaw (``start_yaw="zero"``: yaw 0, as the paper's code), rotors at hover speed;
* the **step** (:meth:`ClosedLoop.step_function`): one sample as one CasADi function
  ``step(x[17], coef[4(n+1)], tau, noise[4]) -> (x_next[17], sample[N_SAMPLE])``. ``coef`` holds
  the current segment's coefficients of (x, y, z, yaw), ascending powers, and ``tau`` the local
  time in it (s). The controller runs at x, its rotor command is held for dt while the vehicle is
  integrated (:func:`dragaware.dynamics.integrate_held_command`); then ``noise`` (rad/s) is added
  to the rotor speeds, which are clipped to the vehicle's range, as RotorPy 3.0 does. ``sample``
  records what was computed at x: see :data:`SAMPLE_FIELDS`;
* the **crash rule**: a flight whose state or sample is non-finite, or whose world velocity exceeds
  ``speed_limit`` (m/s) or body rate ``rate_limit`` (rad/s) in any component (RotorPy's
  OVER_SPEED and OVER_SPIN), is stopped there and flagged crashed (see :mod:`dragaware.sim.rollout`);
  its remaining samples are charged the last counted sample's cost, or :data:`UNFLOWN_SAMPLE_COST`
  each where none was counted (a controller whose first command is not finite);
* the **identity** (:meth:`ClosedLoop.to_dict`, :meth:`ClosedLoop.digest`): datasets and models
  record it, and a model refuses a closed loop other than the one it was trained on;
* a **predictive** controller (``controller.predictive``, the NMPC) has no law to inline in the
  step: it flies through :func:`held_command_function`, the same sample with the rotor command an
  input (:mod:`dragaware.sim.predictive`), and the step functions refuse it.

Per-sample cost pieces (the labels of the project's interfaces page): ``tracking = |p - p_ref|^2 +
|v - v_ref|^2 + wrap(yaw - yaw_cmd)^2`` with yaw read from the attitude by the Hopf decomposition
and yaw_cmd the controller's (the difference wrapped to (-pi, pi]; ``yaw_error="unwrapped"``: as it
is, as the paper's code); ``effort = u1^2 + |u2|^2``;
cost(rho_bar) = sum over samples of tracking + rho_bar * effort. ``saturated`` is 1 where a raw
rotor command left [min, max].
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import dynamics, spline
from ..control import SE3, SHORTHANDS, Controller, SE3Gains, describe, get_controller
from ..control.base import checked_command
from ..control.nmpc import is_predictive, nmpc_from_parameters
from ..dynamics import P, V
from ..errors import InputError, finite_real, is_seed
from ..geometry import hopf_yaw, quat_to_rotmat, wrap_angle
from ..vehicle import CRAZYFLIE_PAPER, Vehicle, get_vehicle, vehicle_from_dict

SAMPLE_FIELDS = (
    "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "yaw_ref",
    "yaw", "yaw_cmd", "thrust_cmd", "mx_cmd", "my_cmd", "mz_cmd",
    "eta_cmd1", "eta_cmd2", "eta_cmd3", "eta_cmd4",
    "tracking", "effort", "position_error", "saturated",
)
N_SAMPLE = len(SAMPLE_FIELDS)
SAMPLE = {name: i for i, name in enumerate(SAMPLE_FIELDS)}
# tracking = sum of the squares of the first seven, effort = of the last four (m, m/s, rad, N, N m)
UNFLOWN_SAMPLE_COST = 1e6  # per sample (m^2; every label and the position error) of a flight crashed at once
HELD_SATURATION_MARGIN = 1e-3  # rad/s: a bounded command this close to a bound counts as saturated
MAX_SUBSTEPS = 64  # RK4 sub-steps per 10 ms sample
RESIDUAL_FIELDS = ("ex", "ey", "ez", "evx", "evy", "evz", "eyaw", "thrust", "mx", "my", "mz")
N_RESIDUAL = len(RESIDUAL_FIELDS)
N_TRACKING_RESIDUAL = 7

SAMPLE_PERIOD_S = 0.01  # the controller period and the sample spacing (100 Hz, as the paper)
INTEGRATORS = ("rk4-exact-motor", "rk4")
START_RULE = "hover at the first keyframe, heading its yaw"
# The paper's code starts every flight heading yaw 0 and squares the yaw error as it is, unwrapped
# (a whole turn of heading error counts 4 pi^2); ours heads the first yaw keyframe and wraps the
# error to (-pi, pi]. Both are ClosedLoop options; the defaults are ours.
START_YAWS = {"keyframe": START_RULE, "zero": "hover at the first keyframe, heading yaw 0"}
YAW_ERRORS = ("wrapped", "unwrapped")


@dataclass(frozen=True)
class Schedule:
    """Where every sample of B flights lies: ``segment`` (B, K) int, ``tau`` (B, K) local time (s),
    ``n_samples`` (B,) each flight's own count (entries past it repeat its last sample), ``knots``
    (B, m+1) the splines' knot times (s)."""

    segment: np.ndarray
    tau: np.ndarray
    n_samples: np.ndarray
    knots: np.ndarray | None = None  # (B, m+1) segment start times and the end, s (a predictive controller previews)

    def rows(self, flights: slice) -> "Schedule":
        """The schedule of the flights in ``flights`` (same sample count K)."""
        return Schedule(self.segment[flights], self.tau[flights], self.n_samples[flights],
                        None if self.knots is None else self.knots[flights])

    def driver_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(segment int32, tau float64, n_samples int64), C-contiguous: what the compiled drivers take."""
        return (np.ascontiguousarray(self.segment, dtype=np.int32), np.ascontiguousarray(self.tau, dtype=np.float64),
                np.ascontiguousarray(self.n_samples, dtype=np.int64))


SCHEDULE_CACHE_VALUES = 64  # durations arrays up to this size are scheduled through the cache


def _sample_counts(dt: float, duration_s) -> np.ndarray:
    return np.ceil(np.asarray(duration_s, float) / dt - 1e-9).astype(np.int64) + 1


def _schedule(dt: float, d: np.ndarray) -> Schedule:
    d2 = d.reshape(-1, d.shape[-1])
    if d.ndim > 1 and len(d2) > 1:
        unique, inverse = np.unique(d2, axis=0, return_inverse=True)
        if len(unique) < len(d2):  # verification flies many plans on one set's durations: each row once
            s = _schedule(dt, unique)
            inverse = inverse.ravel()
            return Schedule(s.segment[inverse], s.tau[inverse], s.n_samples[inverse], s.knots[inverse])
    knots = spline.knot_times(d2)
    n = _sample_counts(dt, knots[:, -1])
    K = int(n.max())
    t = np.minimum(np.arange(K)[None, :] * dt, knots[:, -1:])
    seg = (t[:, :, None] >= knots[:, None, 1:-1]).sum(axis=2)
    tau = t - np.take_along_axis(knots, seg, axis=1)
    if d.ndim == 1:
        return Schedule(seg[0], tau[0], n[:1], knots[:1])
    return Schedule(seg, tau, n, knots)


@functools.lru_cache(maxsize=256)
def _cached_schedule(dt: float, shape: tuple, data: bytes) -> Schedule:
    out = _schedule(dt, np.frombuffer(data, dtype=np.float64).reshape(shape))
    for a in (out.segment, out.tau, out.n_samples, out.knots):
        a.setflags(write=False)
    return out


@dataclass(frozen=True)
class ClosedLoop:
    """The closed loop that flies a reference (module doc). Units: s, m/s, rad/s."""

    vehicle: Vehicle = CRAZYFLIE_PAPER
    controller: Controller = field(default_factory=SE3)
    integrator: str = "rk4-exact-motor"
    substeps: int = 2
    dt: float = SAMPLE_PERIOD_S
    speed_limit: float = 20.0  # m/s per world axis (RotorPy's OVER_SPEED)
    rate_limit: float = 100.0  # rad/s per body axis (RotorPy's OVER_SPIN)
    start_yaw: str = "keyframe"  # or "zero", the paper's code (START_YAWS)
    yaw_error: str = "wrapped"  # or "unwrapped", the paper's code (YAW_ERRORS)
    wind: tuple = (0.0, 0.0, 0.0)  # constant wind, m/s, world frame (the drag terms see the airspeed)

    def __post_init__(self):
        object.__setattr__(self, "vehicle", get_vehicle(self.vehicle))
        object.__setattr__(self, "controller", get_controller(self.controller))
        if self.integrator not in INTEGRATORS:
            raise InputError(f"unknown integrator {self.integrator!r}; use one of {', '.join(INTEGRATORS)}")
        if not (is_seed(self.substeps) and 1 <= self.substeps <= MAX_SUBSTEPS):
            raise InputError(f"substeps must be an integer from 1 to {MAX_SUBSTEPS}")
        if self.start_yaw not in START_YAWS:
            raise InputError(f"unknown start_yaw {self.start_yaw!r}; use one of {', '.join(START_YAWS)}")
        if self.yaw_error not in YAW_ERRORS:
            raise InputError(f"unknown yaw_error {self.yaw_error!r}; use one of {', '.join(YAW_ERRORS)}")
        for name in ("dt", "speed_limit", "rate_limit"):
            finite_real(getattr(self, name), name, positive=True)
        try:
            wind = [] if isinstance(self.wind, (str, bytes)) else list(self.wind)
        except TypeError:
            wind = []
        if len(wind) != 3:
            raise InputError("wind needs 3 components (x, y, z), m/s")
        object.__setattr__(self, "wind", tuple(finite_real(w, "wind component") for w in wind))

    # -- time ------------------------------------------------------------------------------------

    def n_samples(self, duration_s) -> np.ndarray | int:
        """Samples K of a flight of a spline lasting duration_s seconds (array in, array out)."""
        K = _sample_counts(self.dt, duration_s)
        return int(K) if K.ndim == 0 else K

    def schedule(self, durations) -> Schedule:
        """The schedule (module doc) of flights of splines with segment durations (B, m) or (m,), s.
        Small batches (verification's few flights, asked for again and again) come from a cache,
        read-only."""
        d = np.asarray(durations, float)
        if d.size <= SCHEDULE_CACHE_VALUES:
            return _cached_schedule(self.dt, d.shape, d.tobytes())
        return _schedule(self.dt, d)

    def sample_times(self, n: int) -> np.ndarray:
        """t_k = k dt, k = 0..n-1, s."""
        return np.arange(n) * self.dt

    # -- state -----------------------------------------------------------------------------------

    def start_state(self, coefficients):
        """Start state(s) of flights of splines (..., m, 4, n+1): hovering at the first keyframe,
        heading its yaw (NumPy (..., 17)). For a CasADi vector of the decision vector c
        (``plan.vector()`` order, m segments) use :meth:`start_state_of_vector`."""
        C = np.asarray(coefficients, float)
        yaw = 0.0 if self.start_yaw == "zero" else C[..., 0, 3, 0]
        return dynamics.hover_state(self.vehicle, C[..., 0, 0:3, 0], yaw)

    def start_state_of_vector(self, c, m: int, degree: int = 7):
        """The start state as a CasADi expression of the decision vector c (4 m (n+1))."""
        nc = m * (degree + 1)
        return dynamics.hover_state(self.vehicle, ca.vertcat(c[0], c[nc], c[2 * nc]),
                                    0.0 if self.start_yaw == "zero" else c[3 * nc])

    # -- the step --------------------------------------------------------------------------------

    def step_function(self, degree: int = 7, dt: float | None = None) -> ca.Function:
        """One sample of the closed loop as a CasADi SX function (module doc); ``dt`` overrides the
        sample period (the OCP's guess flies its own grid)."""
        return _step_function(self, degree, self.dt if dt is None else float(dt))

    def core_function(self, dt: float | None = None) -> ca.Function:
        """The step with the reference as its input: ``core(x[17], ref[11], noise[4]) -> (x_next,
        sample, residual[N_RESIDUAL])``, ``ref`` = (p, v, a, yaw, yaw_dot) of
        :func:`reference_from_segment`; ``residual`` (:data:`RESIDUAL_FIELDS`) holds the errors whose
        squares sum to the sample's tracking (the first seven) and effort (the last four) terms."""
        return _core_function(self, self.dt if dt is None else float(dt))

    # -- identity --------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Everything that determines a flight, JSON-serialisable."""
        return {
            "vehicle": self.vehicle.to_dict(),
            "controller": describe(self.controller),
            "integrator": self.integrator,
            "substeps": self.substeps,
            "dt": self.dt,
            "crash": {"speed_limit_m_s": self.speed_limit, "rate_limit_rad_s": self.rate_limit},
            "start": START_YAWS[self.start_yaw],
            # only where it is not ours, so the identities recorded before the option stay valid
            **({"yaw_error": self.yaw_error} if self.yaw_error != "wrapped" else {}),
            **({"wind_m_s": list(self.wind)} if any(self.wind) else {}),  # likewise: still air records nothing
        }

    def digest(self) -> str:
        """sha256 of :meth:`to_dict` (computed once: a closed loop is immutable)."""
        digest = self.__dict__.get("_digest")
        if digest is None:
            digest = hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()
            object.__setattr__(self, "_digest", digest)
        return digest


PAPER_CLOSED_LOOP = ClosedLoop()
PAPER_CODE_CLOSED_LOOP = ClosedLoop(start_yaw="zero", yaw_error="unwrapped")  # its labels as the paper's code defines them


def closed_loop_from_dict(d: dict) -> ClosedLoop:
    """The :class:`ClosedLoop` of :meth:`ClosedLoop.to_dict` (built-in controllers only: a controller
    class of the user's is not known by name here; pass the object instead)."""
    name, params = d["controller"]["name"], d["controller"]["parameters"]
    if name not in SHORTHANDS:
        raise ValueError(f"controller {name!r} is not built in")
    if name in ("nmpc", "nmpc-drag"):
        controller = nmpc_from_parameters(params)
    else:
        model = vehicle_from_dict(params["model"]) if "model" in params else None
        controller = SHORTHANDS[name](gains=SE3Gains(**params["gains"]), model=model)
    start_yaw = {rule: name for name, rule in START_YAWS.items()}.get(d.get("start"), "keyframe")
    loop = ClosedLoop(vehicle_from_dict(d["vehicle"]), controller, d["integrator"], int(d["substeps"]), float(d["dt"]),
                      float(d["crash"]["speed_limit_m_s"]), float(d["crash"]["rate_limit_rad_s"]), start_yaw,
                      d.get("yaw_error", "wrapped"), tuple(d.get("wind_m_s", (0.0, 0.0, 0.0))))
    if json.loads(json.dumps(loop.to_dict())) != json.loads(json.dumps(d)):
        raise ValueError("the recorded closed loop does not round-trip")
    return loop


def differences(recorded: dict, wanted: dict, prefix: str = "") -> list[str]:
    """Dotted names of the entries in which two closed-loop dicts differ (for error messages)."""
    out = []
    for key in sorted(set(recorded) | set(wanted)):
        a, b = recorded.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}")
    return out


def reference_from_segment(coef, tau, degree: int):
    """(p, v, a, yaw, yaw_dot) = ref[11] from one segment's coefficients (4(n+1)) at local time tau."""
    nc = degree + 1
    rows = {r: ca.vertcat(*spline.basis(tau, r, degree)) for r in (0, 1, 2)}
    value = [ca.dot(coef[v * nc:(v + 1) * nc], rows[0]) for v in range(4)]
    rate = [ca.dot(coef[v * nc:(v + 1) * nc], rows[1]) for v in range(4)]
    accel = [ca.dot(coef[v * nc:(v + 1) * nc], rows[2]) for v in range(3)]
    return ca.vertcat(*value[0:3], *rate[0:3], *accel, value[3], rate[3])


def core_expressions(loop: ClosedLoop, x, ref, noise, dt: float):
    """(x_next, sample, residual) of one sample as CasADi expressions of x, ref and noise (see
    :meth:`ClosedLoop.core_function`)."""
    return expressions_of_command(loop, x, ref, checked_command(loop.controller, loop.vehicle, x, ref), noise, dt)


def expressions_of_command(loop: ClosedLoop, x, ref, cmd: dict, noise, dt: float):
    """(x_next, sample, residual) of one sample whose command ``cmd`` (the controller interface's dict)
    is given: the vehicle, the noise and the sample record of :func:`core_expressions`."""
    vehicle = loop.vehicle
    x_next = dynamics.integrate_held_command(vehicle, x, cmd["eta_cmd"], dt, loop.substeps, loop.integrator, wind=loop.wind)
    eta_next = dynamics.clip_rotor_command(vehicle, x_next[13:17] + noise)
    x_next = ca.vertcat(x_next[0:13], eta_next)

    yaw = hopf_yaw(quat_to_rotmat(x[6:10]))
    e_pos, e_vel = x[P] - ref[0:3], x[V] - ref[3:6]
    e_yaw = yaw - cmd["yaw_cmd"] if loop.yaw_error == "unwrapped" else wrap_angle(yaw - cmd["yaw_cmd"])
    position_error = ca.sumsqr(e_pos)
    tracking = position_error + ca.sumsqr(e_vel) + e_yaw**2
    effort = cmd["thrust"] ** 2 + ca.sumsqr(cmd["moment"])
    eta_cmd = cmd["eta_cmd"]
    saturated = ca.logic_or(ca.mmax(eta_cmd) > vehicle.rotor_speed_max, ca.mmin(eta_cmd) < vehicle.rotor_speed_min)
    sample = ca.vertcat(
        ref[0:6], ref[9], yaw, cmd["yaw_cmd"], cmd["thrust"], cmd["moment"], eta_cmd,
        tracking, effort, position_error, saturated,
    )
    residual = ca.vertcat(e_pos, e_vel, e_yaw, cmd["thrust"], cmd["moment"])
    return x_next, sample, residual


def rotor_command_expressions(vehicle: Vehicle, eta_cmd, yaw_cmd) -> dict:
    """The controller interface's dict for a controller that commands rotor speeds eta_cmd (4, rad/s)
    directly (a predictive one): thrust and moment are those the commanded speeds would give."""
    wrench = ca.DM(vehicle.allocation) @ (vehicle.k_eta * ca.sign(eta_cmd) * eta_cmd**2)
    return {"eta_cmd": eta_cmd, "thrust": wrench[0], "moment": wrench[1:4], "yaw_cmd": yaw_cmd}


@functools.lru_cache(maxsize=32)
def held_command_function(loop: ClosedLoop, dt: float | None = None) -> ca.Function:
    """``held(x[17], ref[11], eta_cmd[4], noise[4]) -> (x_next, sample)``: one sample of the closed
    loop with the rotor command given (a predictive controller's), the reference's yaw commanded;
    ``saturated`` is 1 where a command is within HELD_SATURATION_MARGIN (rad/s) of a bound."""
    x, ref = ca.SX.sym("x", dynamics.N_STATE), ca.SX.sym("ref", 11)
    eta_cmd, noise = ca.SX.sym("eta_cmd", 4), ca.SX.sym("noise", 4)
    cmd = rotor_command_expressions(loop.vehicle, eta_cmd, ref[9])
    x_next, sample, _ = expressions_of_command(loop, x, ref, cmd, noise, loop.dt if dt is None else float(dt))
    # its commands are bounded by construction: saturated where one sits at a bound
    v, at = loop.vehicle, HELD_SATURATION_MARGIN
    sample[SAMPLE["saturated"]] = ca.logic_or(ca.mmax(eta_cmd) >= v.rotor_speed_max - at, ca.mmin(eta_cmd) <= v.rotor_speed_min + at)
    return ca.Function("closed_loop_held", [x, ref, eta_cmd, noise], [x_next, sample],
                       ["x", "ref", "eta_cmd", "noise"], ["x_next", "sample"])


def _symbolic_law(loop: ClosedLoop) -> None:
    if is_predictive(loop.controller):
        raise InputError(f"the {loop.controller.name} controller predicts: it has no symbolic law to inline here "
                         "(fly it with simulate; planners and labels need a law such as se3)")


@functools.lru_cache(maxsize=32)
def _core_function(loop: ClosedLoop, dt: float) -> ca.Function:
    _symbolic_law(loop)
    x = ca.SX.sym("x", dynamics.N_STATE)
    ref = ca.SX.sym("ref", 11)
    noise = ca.SX.sym("noise", 4)
    return ca.Function(
        "closed_loop_core", [x, ref, noise], list(core_expressions(loop, x, ref, noise, dt)),
        ["x", "ref", "noise"], ["x_next", "sample", "residual"],
    )


@functools.lru_cache(maxsize=32)
def _step_function(loop: ClosedLoop, degree: int, dt: float) -> ca.Function:
    _symbolic_law(loop)
    x = ca.SX.sym("x", dynamics.N_STATE)
    coef = ca.SX.sym("coef", 4 * (degree + 1))
    tau = ca.SX.sym("tau")
    noise = ca.SX.sym("noise", 4)
    x_next, sample, _ = _core_function(loop, dt)(x, reference_from_segment(coef, tau, degree), noise)
    return ca.Function(
        "closed_loop_step", [x, coef, tau, noise], [x_next, sample],
        ["x", "coef", "tau", "noise"], ["x_next", "sample"],
    )
