"""The Python API of CONTRACTS.md: ``plan``, ``simulate``, ``Plan``, ``Rollout``."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import io, spline
from .errors import InputError
from .keyframes import validate_keyframes
from .layered.closed_loop import SAMPLE
from .layered.minsnap import minsnap_coefficients
from .layered.rollout import FlightBatch, rho_index, rollout
from .layered.se3 import CONTROLLERS
from .vehicle import get_vehicle

PLANNERS = ("minsnap", "pgd", "ipopt", "exact")
# w chosen by experiments/planner_evaluation.py (1,000 test sets, experiments/results/): with the
# default bundled model (rho_bar = 0) the paper's w = 1 leaves the plan at min-snap (median ratio
# 1.000); w = 1000 is the largest weight that still improves at least 70% of the sets (PGD: median
# position-error ratio 0.920, 71.8% improved, no crash); w = 10000 lowers the median to 0.892 but
# improves only 65%.
DEFAULT_WEIGHT = 1000.0
_MODELS: dict = {}


@dataclass
class Plan:
    """A reference through keyframes: coefficients (m, 4, n+1) [segment, (x, y, z, yaw), power]."""

    planner: str
    waypoints: np.ndarray
    yaw: np.ndarray
    durations: np.ndarray
    coefficients: np.ndarray
    objective: dict = field(default_factory=dict)
    status: dict = field(default_factory=dict)
    model: dict | None = None

    @property
    def t_keyframes(self) -> np.ndarray:
        """Keyframe times, s, starting at 0."""
        return spline.knot_times(self.durations)

    @property
    def duration(self) -> float:
        return float(self.durations.sum())

    def vector(self) -> np.ndarray:
        """The decision vector c (4 m (n+1),), ordered (x, y, z, yaw) > segment > power."""
        return spline.coefficients_to_vector(self.coefficients)

    def evaluate(self, t, order: int = 0) -> np.ndarray:
        """(len(t), 4) values of the order-th derivative of (x, y, z, yaw) at times t, s."""
        return spline.evaluate(self.coefficients, self.t_keyframes, np.atleast_1d(t), order)

    def to_dict(self) -> dict:
        segs = io.segments_json(self.durations, self.coefficients)
        return {
            "format": io.PLAN_FORMAT,
            "planner": self.planner,
            "waypoints": self.waypoints.tolist(),
            "yaw": self.yaw.tolist(),
            "t_keyframes": self.t_keyframes.tolist(),
            "segments": segs,
            "objective": self.objective,
            "status": self.status,
            "model": self.model,
        }

    def save(self, path, crazyflie_csv=None) -> None:
        """Write PLAN.json (and optionally the Crazyflie CSV); both atomically."""
        text = io.crazyflie_csv(self.durations, self.coefficients) if crazyflie_csv else None
        io.write_json(path, self.to_dict())
        if text is not None:
            io.write_atomic(crazyflie_csv, text)

    @classmethod
    def from_dict(cls, obj: dict, source: str = "plan") -> "Plan":
        if obj.get("format") != io.PLAN_FORMAT:
            raise InputError(f"{source} is not a {io.PLAN_FORMAT} file (format: {obj.get('format')!r})")
        try:
            segs = obj["segments"]
            durations = np.array([s["duration"] for s in segs], dtype=float)
            C = np.array([[s[v] for v in ("x", "y", "z", "yaw")] for s in segs], dtype=float)
            waypoints = np.array(obj["waypoints"], dtype=float)
            yaw = np.array(obj["yaw"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{source} is malformed: {exc}") from None
        m = len(durations)
        if m < 1 or C.ndim != 3 or C.shape[:2] != (m, 4) or C.shape[2] < 2:
            raise InputError(f"{source} is malformed: segments must hold x, y, z, yaw coefficient lists of one length")
        if waypoints.shape != (m + 1, 3) or yaw.shape != (m + 1,):
            raise InputError(f"{source} is malformed: {m} segments need {m + 1} waypoints and yaw angles")
        if not (np.isfinite(C).all() and np.isfinite(durations).all() and np.isfinite(waypoints).all() and np.isfinite(yaw).all()):
            raise InputError(f"{source} contains a non-finite number")
        if (durations <= 0).any():
            raise InputError(f"{source} has a segment of non-positive duration")
        return cls(obj.get("planner", "unknown"), waypoints, yaw, durations, C,
                   obj.get("objective") or {}, obj.get("status") or {}, obj.get("model"))

    @classmethod
    def load(cls, path) -> "Plan":
        return cls.from_dict(io.read_json(path, "plan"), f"plan file {str(path)!r}")


def plan(points, yaw=None, planner: str = "minsnap", model=None, v_avg: float = 2.0, weight=None, verify: bool = False,
         iterations: int | None = None, form: str | None = None, hessian: str | None = None,
         start: str | None = None, smoothing="default") -> Plan:
    """Plan a reference through keyframes (points (n, 3) m, yaw (n,) rad) at average speed v_avg (m/s).

    planner: ``minsnap``; or ``pgd`` / ``ipopt``, which minimise c'Hc + weight * g(c) subject to
    A c = b with g the learned penalty ``model`` (a model folder, a TrackingCostModel, or None for
    the bundled rho_bar = 0 model); or ``exact``, which puts the simulated noiseless flight's own
    cost(rho_bar) in place of g (layered/exact.py; ``model`` then only picks rho_bar, vehicle and
    controller, default 0, crazyflie-paper, se3). ``verify`` flies the candidate and min-snap (nominal vehicle, no
    noise) and returns the one with the lower true objective c'Hc + weight * cost(rho_bar).
    ``iterations``: PGD iterations (default 30) or IPOPT's iteration limit (default 30); ``form``
    (``reduced`` | ``full``) and ``hessian`` (``exact`` | ``limited-memory``) choose IPOPT's variant,
    ``start`` its start (``pgd``, the default, or ``minsnap``) and ``smoothing`` the softplus beta that
    smooths the network's ReLU for IPOPT (None: as trained); the result is judged by the network as
    trained (layered/planner.py).
    """
    if planner not in PLANNERS:
        raise InputError(f"unknown planner {planner!r}; available: {', '.join(PLANNERS)}")
    kf = validate_keyframes(points, yaw, v_avg)
    d = spline.time_allocation(kf.points, kf.v_avg)
    if planner == "minsnap":
        if model is not None or weight is not None or verify:
            raise InputError("the min-snap planner takes no model, weight or verification")
        t0 = time.perf_counter()
        C = minsnap_coefficients(kf.points, kf.yaw, d)
        elapsed = time.perf_counter() - t0
        c = spline.coefficients_to_vector(C)
        snap = float(c @ spline.snap_cost_matrix(d) @ c)
        return Plan(
            planner, kf.points, kf.yaw, d, C,
            objective={"snap": snap, "tracking_cost_predicted": None, "weight": 0.0},  # min-snap: w = 0
            status={"success": True, "fallback": False, "iterations": 0, "solve_time_s": elapsed, "message": ""},
        )
    if planner == "exact":
        return _plan_exact(kf, d, model, weight, verify, iterations)
    return _plan_drag_aware(kf, d, planner, model, weight, verify, iterations, form, hessian, start, smoothing)


def load_model(model=None):
    """A TrackingCostModel from a folder, an instance, or None (the bundled rho_bar = 0 model); cached."""
    from . import bundled_model
    from .learned.model import TrackingCostModel

    if isinstance(model, TrackingCostModel):
        return model
    path = Path(bundled_model(0.0) if model is None else model).resolve()
    key = (str(path), (path / "weights.npz").stat().st_mtime_ns if (path / "weights.npz").exists() else None)
    if key not in _MODELS:
        _MODELS[key] = TrackingCostModel.load(path)
        _MODELS[key].meta.setdefault("path", str(path))
    return _MODELS[key]


# The exact planner's default weight, chosen by experiments/learned_vs_exact.py (200 test sets, noiseless):
# median position error / min-snap's 0.678 at w = 1000, 0.471 at w = 1e4, never above 1 at either.
EXACT_DEFAULT_WEIGHT = 1e4


def _weight(weight, default: float = DEFAULT_WEIGHT) -> float:
    w = default if weight is None else weight
    if isinstance(w, bool) or not isinstance(w, (int, float, np.floating, np.integer)) or not math.isfinite(w) or w < 0:
        raise InputError(f"the weight must be a finite non-negative number, got {weight!r}")
    return float(w)


def _plan_exact(kf, d, model, weight, verify, iterations) -> Plan:
    """The exact planner: the tracking cost of the simulated flight itself, differentiated (layered/exact.py).
    ``model``, if given, only chooses rho_bar, vehicle and controller (its network is not used)."""
    from .layered import planner as pl
    from .layered.exact import EXACT_MAX_ITER, TrueCost, solve_exact

    rho_bar, vehicle, controller = 0.0, get_vehicle("crazyflie-paper"), "se3"
    if model is not None:
        meta = load_model(model).meta
        rho_bar = float(meta["rho_bar"])
        vehicle = get_vehicle(meta.get("vehicle", {}).get("name", "crazyflie-paper"))
        controller = meta.get("controller", "se3")
    w = _weight(weight, EXACT_DEFAULT_WEIGHT)
    m = len(d)
    problem = pl.planning_problem(kf.points[None], kf.yaw[None], d[None])
    C, info = solve_exact(problem, w, vehicle, controller, rho_bar, iterations or EXACT_MAX_ITER)
    judge = TrueCost(vehicle, controller, rho_bar, problem.durations)
    C, statuses = pl.finalize(problem, judge, w, C, info)
    status = statuses[0]
    status["tracking_cost_true"] = status.pop("tracking_cost_predicted")
    if verify:  # the fallback rule has already compared true (noiseless, nominal) objectives
        status["verify"] = {"candidate_true_objective": status["objective"],
                            "minsnap_true_objective": status["minsnap_objective"],
                            "kept": "minsnap" if status["fallback"] else "candidate"}
    coefficients = spline.vector_to_coefficients(C[0], m)
    return Plan(
        "exact", kf.points, kf.yaw, d, coefficients,
        objective={"snap": status["snap"], "tracking_cost_predicted": None, "tracking_cost_true": status["tracking_cost_true"],
                   "weight": w},
        status=status,
        model={"path": None, "sha256": None, "rho_bar": rho_bar, "exact": True,
               "vehicle": vehicle.name, "controller": controller},
    )


def _plan_drag_aware(kf, d, planner, model, weight, verify, iterations, form, hessian, start, smoothing) -> Plan:
    from .layered import planner as pl

    model = load_model(model)
    m = len(d)
    model.check_fits(segments=m, degree=7)
    w = _weight(weight)
    if start is not None and start not in pl.IPOPT_STARTS:
        raise InputError(f"unknown IPOPT start {start!r}; available: {', '.join(pl.IPOPT_STARTS)}")
    problem = pl.planning_problem(kf.points[None], kf.yaw[None], d[None])
    if planner == "pgd":
        C, info = pl.solve_pgd(problem, model, w, iterations or pl.PGD_ITERATIONS)
    else:
        g = model_casadi(model, pl.IPOPT_SMOOTHING if smoothing == "default" else smoothing)
        solver = pl.ipopt_planner(g, m, 7, form or pl.IPOPT_FORM, hessian or pl.IPOPT_HESSIAN,
                                  iterations or pl.IPOPT_MAX_ITER)
        C, info = pl.solve_ipopt(problem, model, w, solver, start or pl.IPOPT_START)
    C, statuses = pl.finalize(problem, model, w, C, info)
    status = statuses[0]
    coefficients = spline.vector_to_coefficients(C[0], m)
    if verify:
        coefficients, status = _verify(model, problem, coefficients, status, w)
    chosen = spline.coefficients_to_vector(coefficients)
    snap = float(problem.snap(chosen[None])[0])
    predicted = float(model.predict(chosen[None])[0])
    meta = model.meta
    return Plan(
        planner, kf.points, kf.yaw, d, coefficients,
        objective={"snap": snap, "tracking_cost_predicted": predicted, "weight": w},
        status=status,
        model={"path": meta.get("path"), "sha256": meta.get("weights_sha256"), "rho_bar": model.rho_bar},
    )


def model_casadi(model, smoothing: float | None = None):
    """The model's CasADi function (optionally ReLU-smoothed), built once per model object and smoothing
    (so solvers built on it are reused)."""
    cache = model.__dict__.setdefault("_casadi_functions", {})
    if smoothing not in cache:
        cache[smoothing] = model.to_casadi(smoothing=smoothing)
    return cache[smoothing]


def _verify(model, problem, coefficients, status, weight):
    """Fly candidate and min-snap (nominal vehicle, no noise); keep the lower true objective."""
    meta = model.meta
    vehicle = get_vehicle(meta.get("vehicle", {}).get("name", "crazyflie-paper"))
    controller = meta.get("controller", "se3")
    C0 = spline.vector_to_coefficients(problem.c0[0], problem.m)
    both = np.stack([coefficients, C0])
    runs = rollout(both, np.repeat(problem.durations, 2, axis=0), vehicle, controller, 0.0, record=False,
                   rho_bars=(model.rho_bar,))
    vectors = spline.coefficients_to_vector(both)
    snaps = np.einsum("bi,ij,bj->b", vectors, problem.H[0], vectors)
    true = snaps + weight * runs.labels[:, 0]
    keep_candidate = bool(true[0] < true[1])
    status = dict(status)
    status["verify"] = {
        "candidate_true_cost": float(runs.labels[0, 0]), "minsnap_true_cost": float(runs.labels[1, 0]),
        "candidate_true_objective": float(true[0]), "minsnap_true_objective": float(true[1]),
        "candidate_position_error": float(runs.position_error[0]), "minsnap_position_error": float(runs.position_error[1]),
        "kept": "candidate" if keep_candidate else "minsnap",
        "vehicle": vehicle.name, "controller": controller, "rho_bar": model.rho_bar,
    }
    if not keep_candidate and not status["fallback"]:
        status["fallback"] = True
        status["message"] = "verification: min-snap flies with a lower true objective; returned min-snap"
    return (coefficients if keep_candidate else C0), status


class Rollout:
    """One closed-loop flight of a plan: states, samples, labels and the evaluation metrics."""

    def __init__(self, plan: Plan, batch: FlightBatch, controller: str, vehicle, motor_noise: float, seed: int):
        n = int(batch.n_flown[0])
        self.plan, self.controller, self.vehicle = plan, controller, vehicle
        self.motor_noise, self.seed = motor_noise, seed
        self.t = batch.t[:n]
        self.states = batch.states[0, :n]
        self.samples = batch.samples[0, :n]
        self.labels = batch.labels[0]
        self.rho_bars = batch.rho_bars
        self.position_error = float(batch.position_error[0])
        self.saturated_fraction = float(batch.saturated_fraction[0])
        self.crashed = bool(batch.crashed[0])

    def cost(self, rho_bar: float) -> float:
        """Tracking cost label cost(rho_bar) of DESIGN.md, rho_bar in (0, 0.1, 0.5, 1)."""
        try:
            return float(self.labels[rho_index(self.rho_bars, rho_bar)])
        except ValueError as exc:
            raise InputError(str(exc)) from None

    def sample(self, name: str) -> np.ndarray:
        return self.samples[:, SAMPLE[name]]

    @property
    def waypoint_error(self) -> list[float]:
        """Distance (m) between the vehicle and each keyframe at its keyframe time (NaN after a crash)."""
        out = []
        for tk, w in zip(self.plan.t_keyframes, self.plan.waypoints):
            k = int(round(tk / 0.01))
            out.append(float(np.linalg.norm(self.states[k, 0:3] - w)) if k < len(self.states) else float("nan"))
        return out

    def summary(self) -> dict:
        return {
            "cost": {f"{r:g}": float(v) for r, v in zip(self.rho_bars, self.labels)},
            "position_error": self.position_error,
            "waypoint_error": [None if math.isnan(e) else e for e in self.waypoint_error],
            "crashed": self.crashed,
            "saturated_fraction": self.saturated_fraction,
            "controller": self.controller,
            "vehicle": self.vehicle.name,
            "motor_noise": self.motor_noise,
            "seed": self.seed,
        }

    def log_rows(self) -> np.ndarray:
        """Rows of LOG.csv (see io.LOG_COLUMNS)."""
        s = self.samples
        cols = [self.t[:, None], self.states,
                s[:, SAMPLE["x_ref"]:SAMPLE["yaw_ref"] + 1], s[:, SAMPLE["yaw"]:SAMPLE["mz_cmd"] + 1]]
        return np.hstack(cols)

    def save_log(self, path) -> None:
        io.write_atomic(path, io.csv_text(io.LOG_COLUMNS, self.log_rows()))


def simulate(plan: Plan, controller: str = "se3", motor_noise: float | None = 0.0, seed: int = 0,
             vehicle="crazyflie-paper", backend: str = "auto") -> Rollout:
    """Fly a plan closed-loop at 100 Hz. ``motor_noise`` in rad/s (None: the vehicle preset's value)."""
    if controller not in CONTROLLERS:
        raise InputError(f"unknown controller {controller!r}; use one of {', '.join(CONTROLLERS)}")
    try:
        vehicle = get_vehicle(vehicle)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    noise = vehicle.motor_noise_std if motor_noise is None else float(motor_noise)
    if not math.isfinite(noise) or noise < 0:
        raise InputError(f"motor noise must be finite and non-negative, got {motor_noise}")
    batch = rollout(plan.coefficients, plan.durations, vehicle, controller, noise, seed, backend=backend)
    return Rollout(plan, batch, controller, vehicle, noise, seed)
