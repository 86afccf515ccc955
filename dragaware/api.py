"""The Python API (see the interfaces page of the docs): ``plan``, ``simulate``, ``Plan``, ``Rollout``.

This is where a model file is loaded and handed to a planner as its penalty; the planners
themselves (:mod:`dragaware.planners`) never import the learned models.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import io, spline
from .control import CONTROLLER_NAMES, get_controller
from .errors import InputError, finite_real, is_seed, real_array
from .keyframes import MAX_KEYFRAMES, validate_keyframes
from .planners import PLANNERS as _REGISTRY
from .planners import ExactPenalty, ZeroPenalty, get_planner, plan_problem, planning_problem
from .planners.bounded_minsnap import V_MAX, YAW_RATE_MAX, bounded_minsnap_coefficients
from .sim.closed_loop import SAMPLE, ClosedLoop
from .sim.rollout import FlightBatch, MotorNoise, RolloutOptions, rho_index, rollout
from .vehicle import get_vehicle

PLANNERS = tuple(_REGISTRY)  # the registry's: one list of planners
MAX_COEFFICIENTS = 32  # per segment and variable in a plan file (degree 31)
MAX_EVALUATION_TIMES = 10**8
WAYPOINT_TOLERANCE = 1e-6  # relative: a plan file's spline passes its waypoints and yaw angles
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
    closed_loop: ClosedLoop | None = None  # the loop it was planned for (None: min-snap, planned for none)
    closed_loop_record: dict | None = field(default=None, repr=False)  # as read, where it cannot be rebuilt

    def __repr__(self) -> str:
        """One line: the planner, the keyframes, the flight time and what the planner reported (the
        coefficients are ``plan.coefficients``)."""
        st = self.status or {}
        told = [f"{k}={st[k]!r}" for k in ("fallback", "iterations") if k in st]
        m = len(self.durations)
        return (f"Plan(planner={self.planner!r}, {m + 1} keyframes, {m} segment{'s' if m != 1 else ''}, "
                f"{self.duration:.3g} s{', ' if told else ''}{', '.join(told)})")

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
        if not (is_seed(order) and order < self.coefficients.shape[2]):
            raise InputError(f"order must be an integer from 0 to {self.coefficients.shape[2] - 1}, got {repr(order)[:40]}")
        times = np.atleast_1d(real_array(t, "times", MAX_EVALUATION_TIMES))
        if times.ndim != 1:
            raise InputError(f"times must be a number or a list of numbers, got shape {times.shape}")
        return spline.evaluate(self.coefficients, self.t_keyframes, times, order)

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
            **self._loop_json(),
        }

    def _loop_json(self) -> dict:
        """PLAN.json's ``closed_loop`` and ``closed_loop_digest`` (a plan planned for no loop has neither)."""
        if self.closed_loop is not None:
            return {"closed_loop": self.closed_loop.to_dict(), "closed_loop_digest": self.closed_loop.digest()}
        return dict(self.closed_loop_record or {})

    def save(self, path, crazyflie_csv=None, inputs=()) -> None:
        """Write PLAN.json (and optionally the Crazyflie CSV): both or neither (``inputs``: files that
        must not be overwritten, such as the keyframes the plan was made from)."""
        outputs = [(path, io.json_text(self.to_dict()))]
        if crazyflie_csv is not None:
            outputs.append((crazyflie_csv, io.crazyflie_csv(self.durations, self.coefficients)))
        io.write_files(outputs, inputs)

    @classmethod
    def from_dict(cls, obj: dict, source: str = "plan") -> "Plan":
        if obj.get("format") != io.PLAN_FORMAT:
            raise InputError(f"{source} is not a {io.PLAN_FORMAT} file (format: {obj.get('format')!r})")
        segs = obj.get("segments")
        if not (isinstance(segs, list) and 1 <= len(segs) <= MAX_KEYFRAMES and all(isinstance(g, dict) for g in segs)):
            raise InputError(f"{source} is malformed: 'segments' must be a list of 1 to {MAX_KEYFRAMES} segment objects")
        try:
            durations = real_array([g["duration"] for g in segs], f"{source}: durations", MAX_KEYFRAMES)
            C = real_array([[g[v] for v in ("x", "y", "z", "yaw")] for g in segs], f"{source}: coefficients",
                           MAX_KEYFRAMES * 4 * MAX_COEFFICIENTS)
            waypoints = real_array(obj["waypoints"], f"{source}: waypoints", 3 * (MAX_KEYFRAMES + 1))
            yaw = real_array(obj["yaw"], f"{source}: yaw", MAX_KEYFRAMES + 1)
        except KeyError as exc:
            raise InputError(f"{source} is malformed: {exc} is missing") from None
        m = len(durations)
        if C.ndim != 3 or C.shape[:2] != (m, 4) or not 2 <= C.shape[2] <= MAX_COEFFICIENTS:
            raise InputError(f"{source} is malformed: segments must hold x, y, z, yaw coefficient lists of one length "
                             f"(2 to {MAX_COEFFICIENTS})")
        if waypoints.shape != (m + 1, 3) or yaw.shape != (m + 1,):
            raise InputError(f"{source} is malformed: {m} segments need {m + 1} waypoints and yaw angles")
        if (durations <= 0).any():
            raise InputError(f"{source} has a segment of non-positive duration")
        for name in ("objective", "status"):
            if not isinstance(obj.get(name) or {}, dict):
                raise InputError(f"{source} is malformed: {name!r} must be an object")
        if not (isinstance(obj.get("planner", "unknown"), str) and isinstance(obj.get("model"), (dict, type(None)))):
            raise InputError(f"{source} is malformed: 'planner' must be a name and 'model' an object or null")
        loop, record = _loop_from_json(obj, source)
        plan = cls(obj.get("planner", "unknown"), waypoints, yaw, durations, C,
                   obj.get("objective") or {}, obj.get("status") or {}, obj.get("model"), loop, record)
        with np.errstate(all="ignore"):
            at_knots = plan.evaluate(plan.t_keyframes)
        miss = np.abs(at_knots - np.column_stack([waypoints, yaw]))
        if not (miss <= WAYPOINT_TOLERANCE * (1 + np.abs(at_knots))).all():
            k = int(np.argmax(miss.max(axis=1) / (1 + np.abs(at_knots).max(axis=1))))
            raise InputError(f"{source} is inconsistent: its spline passes keyframe {k} at "
                             f"{np.round(at_knots[k], 6).tolist()}, not at its waypoint and yaw "
                             f"{np.round(np.r_[waypoints[k], yaw[k]], 6).tolist()}")
        return plan

    @classmethod
    def load(cls, path) -> "Plan":
        return cls.from_dict(io.read_json(path, "plan"), f"plan file {str(path)!r}")


def _loop_from_json(obj: dict, source: str):
    """(ClosedLoop or None, the record kept where its controller is not built in) from PLAN.json's
    ``closed_loop`` and ``closed_loop_digest``; one InputError where they do not match."""
    from .sim.closed_loop import closed_loop_from_dict

    if "closed_loop" not in obj and "closed_loop_digest" not in obj:
        return None, None
    d, digest = obj.get("closed_loop"), obj.get("closed_loop_digest")
    if not isinstance(d, dict) or not isinstance(digest, str):
        raise InputError(f"{source} is malformed: 'closed_loop' must be an object and 'closed_loop_digest' its sha256")
    try:
        text = json.dumps(d, sort_keys=True, allow_nan=False)
    except (ValueError, TypeError, RecursionError):
        raise InputError(f"{source} is malformed: its closed loop holds a non-finite number") from None
    if hashlib.sha256(text.encode()).hexdigest() != digest:
        raise InputError(f"{source}: its closed loop does not match its closed_loop_digest (edited or corrupt)")
    controller = d.get("controller")
    if isinstance(controller, dict) and controller.get("name") not in CONTROLLER_NAMES:
        return None, {"closed_loop": d, "closed_loop_digest": digest}  # a controller of the user's own
    try:
        loop = closed_loop_from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{source} is malformed: its closed loop cannot be rebuilt ({type(exc).__name__} {exc})") from None
    if loop.digest() != digest:
        raise InputError(f"{source}: its closed loop is not one this version of dragaware builds (digest differs)")
    return loop, None


def plan(points, yaw=None, planner: str = "minsnap", model=None, v_avg: float = 2.0, weight=None, verify: bool | None = None,
         controller=None, iterations: int | None = None, form: str | None = None, hessian: str | None = None,
         start: str | None = None, smoothing="default", optimizer: str | None = None, v_max: float | None = None,
         yaw_rate_max: float | None = None, uncertainty=None, vehicle=None, robust: bool = False, wind=None) -> Plan:
    """Plan a reference through keyframes (points (n, 3) m, yaw (n,) rad) at average speed v_avg (m/s).

    planner: ``minsnap``; or ``pgd`` / ``ipopt``, which minimise c'Hc + weight * g(c) subject to
    A c = b with g the learned penalty ``model`` (a model folder, a TrackingCostModel, or None for
    the bundled planner-aware rho_bar = 0 model; ``weight`` None: the model's own default weight
    where it records one, else 1000); or ``accelerated-pgd``, the paper code's planner (100
    accelerated steps, the lowest-residual iterate, min-snap only where it is not finite; weight
    default 1, as the paper's code); or ``exact``, which puts the simulated noiseless flight's own
    cost(rho_bar) in place of g (``model`` then only picks rho_bar and the closed loop, default 0
    and the paper's). ``controller`` (a Controller or ``se3`` / ``se3-drag``; default: the model's,
    else SE(3)) is the closed loop's: a learned model refuses one it was not trained with.
    ``verify`` flies the candidates (PGD: each of its iterates; IPOPT: its result) and min-snap
    (nominal vehicle, no noise, one batch), takes the candidate with the lowest true objective
    c'Hc + weight * cost(rho_bar) among those below min-snap's with a position error no larger, and
    keeps it if, flown with 8 streams of the vehicle's motor noise (64 where its noiseless flight
    saturates a rotor; doubled while the mean paired difference is within 2 standard errors of 0,
    up to 1024) as min-snap is with the same streams, its mean position error is no larger
    (else min-snap;
    :func:`~dragaware.planners.verdict.verified_choice`); the default (None) verifies the learned
    planners' plans (PGD: 67 flights on the default uncertainty set; 179 where the candidate
    saturates a rotor), so no plan they
    hand out flies worse than min-snap in the simulator
    (``verify=False`` to skip); the exact planner's result is always judged by the simulator
    (noiselessly). ``iterations``: PGD iterations (default
    30) or IPOPT's iteration limit (30), or the exact planner's (300 trial points for BFGS, 50 IPOPT
    iterations); ``form`` (``reduced`` | ``full``) and ``hessian`` (``exact`` | ``limited-memory``)
    choose IPOPT's variant, ``start`` its start (``pgd``, the default, or ``minsnap``) and
    ``smoothing`` the softplus beta that smooths a ReLU network for IPOPT (None: as trained); the
    result is judged by the network as trained. ``optimizer``: the exact planner's, ``bfgs`` (the
    default: compiled flight gradients, Levenberg-Marquardt where BFGS wanders), ``bfgs-thorough``
    (BFGS alone from two starts, as the experiments plan: slower on hard sets, now and then a deeper
    optimum) or ``ipopt`` (CasADi's virtual machine, the first path, about ten times slower; plan
    times in the README). ``v_max`` (m/s) and ``yaw_rate_max`` (rad/s): min-snap with each
    axis's velocity and the yaw rate bounded from above at every segment's midpoint, as RotorPy
    3.0.0's ``MinSnap`` does (:mod:`dragaware.planners.bounded_minsnap`), is the plan (min-snap)
    or the start and the baseline the plan must beat (the drag-aware planners, as in the paper's
    code); either one given, the other takes RotorPy's default (3 m/s, 2 pi rad/s);
    ``status["bounds"]`` says which are active in that min-snap. ``uncertainty``: how far the vehicle
    flown may differ from the model, a named set of :mod:`dragaware.uncertainty` (None: the default,
    ``crazyflie``: drag x0.5 to x2, mass and thrust coefficient +-10% and +-5%, inertia +-20%, motor
    time constant x0.5 to x3, each at each end of its range; ``nominal``: the model alone;
    ``crazyflie-joint``: paired corners too; ``crazyflie-wind``: with wind up to 3 m/s); a verified plan and the exact planner's must also track no worse than min-snap,
    noiselessly, on every corner of the set, or the nearest plan between it and min-snap that does
    is returned (:func:`~dragaware.planners.verdict.ensemble_choice`; ``status["verify"]["uncertainty"]``).
    ``vehicle``: the vehicle the closed loop planned for flies (a preset name or a Vehicle, such as
    :func:`dragaware.calibration.calibrate` fits; default the paper's Crazyflie); the controller
    believes it unless it names a ``model=`` of its own. A learned model refuses a loop it was not
    trained on, so this is for the exact planner. ``robust``: the exact planner minimises the mean
    of the cost over the model and every corner of ``uncertainty`` (11 flights per trial point for
    ``crazyflie``) instead of the model's alone (``model["mean_over"]`` names the set); the learned
    planners' counterpart is a model trained on such labels (``model="robust:0"``). ``wind``: (3,)
    m/s, world frame: the exact planner plans for the closed loop flying in this constant wind (such
    as :func:`dragaware.calibration.calibrate` fits with ``fit_wind``); default still air.
    """
    return _plan_sets([(points, yaw)], planner, model, v_avg, weight, verify, controller, iterations, form, hessian, start,
                      smoothing, optimizer, v_max, yaw_rate_max, uncertainty, vehicle, robust, wind)[0]


def plan_batch(keyframe_sets, planner: str = "minsnap", **options) -> list[Plan]:
    """Plan many keyframe sets in one call: ``keyframe_sets`` a sequence of (points, yaw) pairs
    (yaw None for zeros; a 2-tuple is read as such a pair) or of points arrays; ``options`` those of
    :func:`plan`, shared by every set.
    Returns the plans in order, each the plan :func:`plan` returns for its set alone, with the same
    verdicts, up to the last bits of the solve (batched linear algebra sums in another order): the
    planners and verification step all sets of one keyframe count together, their flights in one
    call per judgement spread over the cores. A refusal :func:`plan` would give a set is raised for
    the first set that earns one, naming it. ``solve_time_s`` in a status is the batch's time
    shared equally between its sets."""
    unknown = set(options) - _PLAN_OPTIONS
    if unknown:
        raise InputError(f"plan_batch takes plan's options; unknown: {', '.join(sorted(unknown))}")
    try:
        sets = list(keyframe_sets)
    except TypeError:
        raise InputError("keyframe_sets must be a sequence of (points, yaw) pairs or of points arrays") from None
    pairs = [item if isinstance(item, tuple) and len(item) == 2 else (item, None) for item in sets]
    if not pairs:
        return []
    return _plan_sets(pairs, planner, **options)


def _plan_sets(pairs, planner, model=None, v_avg=2.0, weight=None, verify=None, controller=None, iterations=None, form=None,
               hessian=None, start=None, smoothing="default", optimizer=None, v_max=None, yaw_rate_max=None,
               uncertainty=None, vehicle=None, robust=False, wind=None) -> list[Plan]:
    """:func:`plan` for every (points, yaw) pair; sets of one keyframe count share one batch."""
    try:
        spec = get_planner(planner)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    kfs = []
    for i, (points, yaw) in enumerate(pairs):
        try:
            kfs.append(validate_keyframes(points, yaw, v_avg))
        except InputError as exc:
            raise (InputError(f"keyframe set {i}: {exc}") if len(pairs) > 1 else exc) from None
    if spec.penalty == "none" and (model is not None or weight is not None or verify):
        raise InputError("the min-snap planner takes no model, weight or verification")
    bounds = _bounds(v_max, yaw_rate_max)
    if verify is not None and not isinstance(verify, (bool, np.bool_)):
        raise InputError(f"verify must be True, False or None, got {verify!r}")
    if verify is None:
        verify = spec.penalty == "learned"
    if not isinstance(robust, (bool, np.bool_)):
        raise InputError(f"robust must be True or False, got {robust!r}")
    if uncertainty is not None and (spec.penalty == "none" or (spec.penalty == "learned" and not verify)):
        raise InputError("an uncertainty set is what a plan is verified on: min-snap and unverified plans take none")
    if spec.penalty != "none":
        from .uncertainty import DEFAULT_UNCERTAINTY, get_uncertainty

        uncertainty = get_uncertainty(DEFAULT_UNCERTAINTY if uncertainty is None else uncertainty)
    given = {name: value for name, value in (("iterations", iterations), ("form", form), ("hessian", hessian),
                                              ("start", start), ("optimizer", optimizer)) if value is not None}
    if smoothing != "default":
        given["smoothing"] = smoothing  # None here means the network as trained
    try:
        options = spec.options_from_api(**given)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    groups: dict[int, list[int]] = {}
    for i, kf in enumerate(kfs):
        groups.setdefault(len(kf.points), []).append(i)
    out: list = [None] * len(kfs)
    for rows in groups.values():
        t0 = time.perf_counter()
        pts = np.stack([kfs[i].points for i in rows])
        yaws = np.stack([kfs[i].yaw for i in rows])
        d = spline.time_allocation(pts, kfs[rows[0]].v_avg)
        problem = planning_problem(pts, yaws, d, bounds=None if bounds is None else (bounds["v_max"], bounds["yaw_rate_max"]))
        loop, penalty, model_info = _penalty(spec, model, controller, d.shape[1], vehicle)
        if wind is not None:
            loop, penalty = _windy(spec, loop, penalty, wind)
            model_info.update(wind_m_s=list(loop.wind), closed_loop_digest=loop.digest())
        if robust:
            penalty = _robust_penalty(spec, penalty, loop, uncertainty)
            model_info["mean_over"] = uncertainty.name
        default = spec.default_weight
        if spec.model_weight and isinstance(penalty.meta.get("default_weight"), dict):
            default = float(penalty.meta["default_weight"]["weight"])  # the model's own, chosen when it was built
        w = _weight(weight, default) if spec.penalty != "none" else 0.0
        try:
            C, statuses, _ = plan_problem(planner, problem, penalty, w, options, verify=bool(verify), loop=loop,
                                          rho_bar=getattr(penalty, "rho_bar", 0.0), uncertainty=uncertainty)
        except ValueError as exc:
            raise InputError(str(exc)) from None
        active_bounds = None
        if bounds is not None:
            active_bounds = bounded_minsnap_coefficients(pts, yaws, d, **bounds)[1]
        predicted = None
        if spec.penalty == "learned":
            predicted = penalty.predict(C)
            snaps = problem.snap(C)
        elapsed = time.perf_counter() - t0
        for j, i in enumerate(rows):
            status, chosen = statuses[j], C[j]
            if spec.penalty == "none":
                status = {k: status[k] for k in ("success", "fallback", "iterations", "solve_time_s", "message")}
                status["solve_time_s"] = elapsed / len(rows)
                objective = {"snap": float(problem.snap(chosen[None])[0]), "tracking_cost_predicted": None, "weight": 0.0}
            elif spec.penalty == "exact":
                objective = {"snap": status["snap"], "tracking_cost_predicted": None,
                             "tracking_cost_true": status["tracking_cost_true"], "weight": w}
            else:
                snap, pred = float(snaps[j]), float(predicted[j])
                status.update(snap=snap, tracking_cost_predicted=pred, objective=snap + w * pred)  # of the plan kept
                objective = {"snap": snap, "tracking_cost_predicted": pred, "weight": w}
            if active_bounds is not None:
                status["bounds"] = {**bounds, "active": {name: [int(k) for k in np.flatnonzero(active_bounds[j, v])]
                                                         for v, name in enumerate(("x", "y", "z", "yaw"))}}
            plan_loop = loop
            if plan_loop is None and controller is not None:  # min-snap for a controller: the plan says which
                plan_loop = _closed_loop(controller)
            result = Plan(planner, kfs[i].points, kfs[i].yaw, d[j], spline.vector_to_coefficients(chosen, d.shape[1]),
                          objective, status, None if model_info is None else dict(model_info), plan_loop)
            try:
                _check_plan_flyable(result, kfs[i].points)
            except InputError as exc:
                raise (InputError(f"keyframe set {i}: {exc}") if len(kfs) > 1 else exc) from None
            out[i] = result
    return out


_PLAN_OPTIONS = set(inspect.signature(_plan_sets).parameters) - {"pairs", "planner"}  # plan's, shared by plan_batch


def _check_plan_flyable(plan: Plan, points: np.ndarray) -> None:
    """Refuse a plan that :func:`simulate` would refuse, saying what in the keyframes makes it so
    (segment lengths that differ by orders of magnitude make min-snap's spline swing far out)."""
    try:
        check_flyable(plan)
    except InputError as exc:
        gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        hint = ""
        if len(gaps) > 1:
            ratio = np.maximum(gaps[1:] / gaps[:-1], gaps[:-1] / gaps[1:])
            i = int(np.argmax(ratio))
            hint = (f"; keyframes {i} to {i + 2} are {gaps[i]:.3g} m then {gaps[i + 1]:.3g} m apart (a factor "
                    f"{ratio[i]:.3g}): space them more evenly")
        raise InputError(f"{exc}{hint}") from None


def _penalty(spec, model, controller, segments: int, vehicle=None):
    """(closed loop, penalty, the plan's ``model`` entry) for a planner spec: the API is where models
    are loaded and handed to the planners."""
    if spec.penalty == "none":
        if vehicle is not None:
            raise InputError("min-snap plans for no vehicle: vehicle= is for the drag-aware planners")
        return None, ZeroPenalty(), None
    if spec.penalty == "exact":
        learned = None if model is None else load_model(model)
        rho_bar = 0.0 if learned is None else learned.rho_bar
        loop = (learned.closed_loop() if learned is not None and controller is None and vehicle is None
                else _closed_loop(controller, vehicle))
        return loop, ExactPenalty(loop, rho_bar), {
            "path": None, "sha256": None, "rho_bar": rho_bar, "exact": True, "vehicle": loop.vehicle.name,
            "controller": loop.controller.name, "closed_loop_digest": loop.digest()}
    learned = load_model(model)
    learned.check_fits(segments=segments, degree=7)
    loop = learned.closed_loop() if controller is None and vehicle is None else _closed_loop(controller, vehicle)
    learned.check_closed_loop(loop)
    meta = learned.meta
    return loop, learned, {"path": meta.get("path"), "sha256": meta.get("weights_sha256"), "rho_bar": learned.rho_bar}


def _windy(spec, loop, penalty, wind):
    """The exact planner's closed loop and penalty in a constant wind (m/s)."""
    from .uncertainty import Perturbation

    if spec.penalty != "exact":
        raise InputError("wind= is the exact planner's (a learned model plans for the still air it was trained in)")
    try:
        w = tuple(float(v) for v in np.asarray(wind, dtype=float).ravel())
    except (TypeError, ValueError):
        raise InputError(f"wind must be 3 numbers (m/s), got {wind!r}") from None
    windy = Perturbation(wind_m_s=w).loop(loop)
    return windy, ExactPenalty(windy, penalty.rho_bar)


def _robust_penalty(spec, penalty, loop, uncertainty) -> ExactPenalty:
    """The exact planner's penalty averaged over the model and the uncertainty set's corners."""
    from .planners.verdict import uncertainty_loops

    if spec.penalty != "exact":
        raise InputError("robust=True is the exact planner's (a learned planner plans for an uncertainty set through "
                         "its model, such as robust:0)")
    if uncertainty.is_nominal:
        raise InputError("robust=True averages over an uncertainty set's corners: the set 'nominal' has none")
    return ExactPenalty(loop, penalty.rho_bar, ensemble=uncertainty_loops(loop, uncertainty))


def _closed_loop(controller, vehicle=None) -> ClosedLoop:
    try:
        ctrl = get_controller("se3" if controller is None else controller)
        return ClosedLoop(controller=ctrl) if vehicle is None else ClosedLoop(vehicle=get_vehicle(vehicle), controller=ctrl)
    except ValueError as exc:
        raise InputError(str(exc)) from None


def load_model(model=None):
    """A TrackingCostModel from a folder, an instance, a bundled model's name (``bundled:RHO``, the
    default recipe, ``paper:RHO``, the paper's, or ``paper-code:RHO``, the paper's code's), or None (the bundled rho_bar = 0 model); cached."""
    from . import bundled_model
    from .learned.model import TrackingCostModel

    if isinstance(model, TrackingCostModel):
        return model
    if model is not None and not isinstance(model, (str, os.PathLike)):
        raise InputError(f"model must be a model folder, a bundled model's name or a TrackingCostModel, got {type(model).__name__}")
    try:
        path = Path(bundled_model(0.0) if model is None else _bundled_name(model) or model).resolve()
        key = (str(path), *(_stamp(path / name) for name in ("model.json", "weights.npz")))
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop (Python 3.11)
        raise InputError(f"cannot open model folder {str(model)!r}: {exc}") from None
    if key not in _MODELS:
        _MODELS[key] = TrackingCostModel.load(path)
        _MODELS[key].meta.setdefault("path", str(path))
    return _MODELS[key]


def _stamp(path: Path):
    """(mtime, size) of a file, or None: a cached model is reloaded once either file changes."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_mtime_ns, st.st_size


def _bundled_name(model):
    """The path named by ``bundled:RHO``, ``paper:RHO``, ``paper-code:RHO`` or ``robust:0``; None for anything else."""
    from . import bundled_model

    if not isinstance(model, str) or ":" not in model:
        return None
    prefix, _, rho = model.partition(":")
    recipes = {"bundled": "planner-aware", "paper": "paper", "paper-code": "paper-code", "robust": "robust"}
    if prefix not in recipes:
        return None
    try:
        rho_bar = float(rho)
    except ValueError:
        raise InputError(f"{model!r}: rho_bar must be a number, as in {prefix}:0.1") from None
    return bundled_model(rho_bar, recipes[prefix])


def _bounds(v_max, yaw_rate_max) -> dict | None:
    """RotorPy's midpoint bounds for min-snap (None: none), checked."""
    if v_max is None and yaw_rate_max is None:
        return None
    out = {"v_max": V_MAX if v_max is None else v_max, "yaw_rate_max": YAW_RATE_MAX if yaw_rate_max is None else yaw_rate_max}
    return {name: finite_real(value, name, positive=True) for name, value in out.items()}


MAX_WEIGHT = 1e12


def _weight(weight, default: float) -> float:
    w = finite_real(default if weight is None else weight, "the weight")
    if w < 0:
        raise InputError(f"the weight must be non-negative, got {w:g}")
    if w > MAX_WEIGHT:
        raise InputError(f"the weight must be at most {MAX_WEIGHT:g} (the penalty would swamp the snap cost in rounding), got {w:g}")
    return float(w)


class Rollout:
    """One closed-loop flight of a plan: states, samples, labels and the evaluation metrics."""

    def __init__(self, plan: Plan, batch: FlightBatch, loop: ClosedLoop, motor_noise: float, seed: int):
        n = int(batch.n_flown[0])
        self.plan, self.closed_loop = plan, loop
        self.controller, self.vehicle = loop.controller.name, loop.vehicle
        self.motor_noise, self.seed = motor_noise, seed
        self.t = batch.t[:n]
        self.states = batch.states[0, :n]
        self.samples = batch.samples[0, :n]
        self.labels = batch.labels[0]
        self.rho_bars = batch.rho_bars
        self.position_error = float(batch.position_error[0])
        self.saturated_fraction = float(batch.saturated_fraction[0])
        self.crashed = bool(batch.crashed[0])
        self.compute_per_step = batch.step_compute() or law_compute(loop, self.states, self.samples)

    def cost(self, rho_bar: float) -> float:
        """Tracking cost label cost(rho_bar) (the docs' interfaces page), rho_bar in (0, 0.1, 0.5, 1)."""
        try:
            return float(self.labels[rho_index(self.rho_bars, finite_real(rho_bar, "rho_bar"))])
        except ValueError as exc:
            raise InputError(str(exc)) from None

    def sample(self, name: str) -> np.ndarray:
        return self.samples[:, SAMPLE[name]]

    @property
    def waypoint_error(self) -> list[float]:
        """Distance (m) between the vehicle and each keyframe at its keyframe time (NaN after a crash)."""
        out = []
        for tk, w in zip(self.plan.t_keyframes, self.plan.waypoints):
            k = int(round(tk / self.closed_loop.dt))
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
            "controller_parameters": self.closed_loop.controller.parameters(),
            "compute_per_control_step": self.compute_per_step,
            "closed_loop_digest": self.closed_loop.digest(),
            "vehicle": self.vehicle.name,
            "motor_noise": self.motor_noise,
            "seed": self.seed,
        }

    def log_rows(self) -> np.ndarray:
        """Rows of LOG.csv (see io.LOG_COLUMNS)."""
        s = self.samples
        cols = [self.t[:, None], self.states,
                s[:, SAMPLE["x_ref"]:SAMPLE["yaw_ref"] + 1], s[:, SAMPLE["yaw"]:SAMPLE["mz_cmd"] + 1],
                s[:, SAMPLE["eta_cmd1"]:SAMPLE["eta_cmd4"] + 1]]
        return np.hstack(cols)

    def save_log(self, path, summary=None, inputs=()) -> None:
        """Write LOG.csv (and with ``summary`` SUMMARY.json there): both or neither."""
        outputs = [(path, io.csv_text(io.LOG_COLUMNS, self.log_rows()))]
        if summary is not None:
            outputs.append((summary, io.json_text(self.summary())))
        io.write_files(outputs, inputs)


def law_compute(loop: ClosedLoop, states: np.ndarray, samples: np.ndarray, calls: int = 200) -> dict | None:
    """Median and 99th percentile (s) of one evaluation of a symbolic law's command (CasADi's
    evaluator, one call per state, on up to ``calls`` of the flight's states): a predictive
    controller's solve times come from the flight itself."""
    import time

    from .control import controller_function

    if len(states) == 0:
        return None
    f = controller_function(loop.vehicle, loop.controller)
    refs = np.zeros((len(states), 11))
    refs[:, 0:6] = samples[:, SAMPLE["x_ref"]:SAMPLE["vz_ref"] + 1]
    refs[:, 9] = samples[:, SAMPLE["yaw_ref"]]
    seconds = []
    for k in np.linspace(0, len(states) - 1, min(calls, len(states))).astype(int):
        t0 = time.perf_counter()
        f(states[k], refs[k])
        seconds.append(time.perf_counter() - t0)
    return {"median_s": float(np.median(seconds)), "p99_s": float(np.percentile(seconds, 99)), "steps": len(seconds),
            "measured": "the law in CasADi's evaluator"}


def flight_loop(plan: Plan, controller=None, vehicle=None) -> ClosedLoop:
    """The closed loop :func:`simulate` flies ``plan`` in: its own (or the paper's where it has none),
    with ``controller`` and ``vehicle`` in place of the loop's where given."""
    if plan.closed_loop is None and plan.closed_loop_record is not None and controller is None:
        name = plan.closed_loop_record["closed_loop"].get("controller", {}).get("name")
        raise InputError(f"the plan was made for controller {name!r}, which is not built in; pass it as controller=")
    base = plan.closed_loop or ClosedLoop()
    changes = {}
    if controller is not None:
        changes["controller"] = get_controller(controller)
    if vehicle is not None:
        changes["vehicle"] = get_vehicle(vehicle)
    return dataclasses.replace(base, **changes) if changes else base


def check_flyable(plan: Plan, samples_per_segment: int = 64) -> None:
    """Refuse, before the simulator allocates, a plan longer than keyframes.MAX_FLIGHT_S or whose
    reference (position to snap, sampled in every segment) is non-finite or leaves
    keyframes.MAX_COORDINATE_M of the origin by more than a factor 10."""
    from .keyframes import MAX_COORDINATE_M, MAX_FLIGHT_S

    if not plan.duration <= MAX_FLIGHT_S:
        raise InputError(f"the plan lasts {plan.duration:.4g} s; at most {MAX_FLIGHT_S:g} s is flown")
    where = f"the {plan.planner} plan" if plan.planner in PLANNERS else "the plan"
    tau = np.linspace(0.0, 1.0, samples_per_segment)
    t = (plan.t_keyframes[:-1, None] + plan.durations[:, None] * tau).ravel()
    with np.errstate(all="ignore"):
        for order, values in enumerate(spline.evaluate_orders(plan.coefficients, plan.t_keyframes, t, range(5))):
            if not np.isfinite(values).all():
                raise InputError(f"{where}'s reference (derivative {order}) is not finite; it cannot be flown")
            if order == 0 and np.abs(values[:, :3]).max() > 10 * MAX_COORDINATE_M:
                raise InputError(f"{where}'s reference leaves {10 * MAX_COORDINATE_M:g} m of the origin; it cannot be flown")


def simulate(plan: Plan, controller=None, motor_noise: float | None = None, seed: int = 0,
             vehicle=None, backend: str = "auto", perturbation=None) -> Rollout:
    """Fly a plan closed-loop at 100 Hz, by default in the closed loop it was planned for
    (``plan.closed_loop``; the paper's SE(3) loop for a plan made for none, such as min-snap).
    ``controller``: a Controller (``da.SE3(gains=...)``) or ``se3`` / ``se3-drag`` in its place;
    ``vehicle``: a preset name or a Vehicle in place of the loop's; ``motor_noise`` in rad/s, by
    default (None) the vehicle's value (crazyflie-paper: 100 rad/s), as ``dragaware simulate`` and
    the demo; 0 flies noiselessly. ``seed`` chooses the noise stream, so every run is reproducible.
    ``perturbation``: a :class:`~dragaware.uncertainty.Perturbation` (or its keywords as a dict): the
    vehicle flown differs from the loop's by its factors and its wind adds to the loop's, while the controller
    still believes the loop's vehicle (the vehicle as it really is, against its model)."""
    if not isinstance(plan, Plan):
        raise InputError(f"simulate flies a Plan (from da.plan or da.Plan.load), got {type(plan).__name__}")
    loop = flight_loop(plan, controller, vehicle)
    if perturbation is not None:
        from .uncertainty import Perturbation

        if isinstance(perturbation, dict):
            unknown = sorted(set(perturbation) - set(Perturbation.__dataclass_fields__))
            if unknown:
                raise InputError(f"a perturbation has no {', '.join(unknown)} (it has {', '.join(Perturbation.__dataclass_fields__)})")
            perturbation = Perturbation(**perturbation)
        if not isinstance(perturbation, Perturbation):
            raise InputError(f"perturbation must be a Perturbation or a dict of its factors, got {type(perturbation).__name__}")
        loop = perturbation.loop(loop)
    noise = loop.vehicle.motor_noise_std if motor_noise is None else finite_real(motor_noise, "motor noise")
    if noise < 0:
        raise InputError(f"motor noise must be finite and non-negative, got {motor_noise}")
    if not is_seed(seed):
        raise InputError(f"the seed must be a non-negative integer, got {seed!r}")
    check_flyable(plan)
    batch = rollout(plan.coefficients, plan.durations, loop, MotorNoise(noise, seed), options=RolloutOptions(backend=backend))
    return Rollout(plan, batch, loop, noise, seed)
