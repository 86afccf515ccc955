"""The ``dragaware`` command (see docs/interfaces.md). Bad input: exit 2 with one ``error: ...`` line, no traceback."""

from __future__ import annotations

import argparse
import errno
import math
import os
import sys

import numpy as np

from .errors import InputError

MAX_WORKERS = 256  # local worker processes of collect and reproduce


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: one line, exit 2
        _say(f"error: {message}")
        sys.exit(2)


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def _rho_list(text: str) -> list[float]:
    """``--rho``: one weight or a comma-separated list of them (a sweep), each positive and finite."""
    values = [_finite_float(part.strip()) for part in text.split(",")]
    if any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"every rho must be positive: {text!r}")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"a rho is given twice: {text!r}")
    return values


MAX_SEED = 2**63 - 1


def _integer_in(lo: int, hi: int, shown_hi: str | None = None):
    """An argparse type: an integer from lo to hi (``shown_hi``: how the message writes hi)."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= n <= hi:
            raise argparse.ArgumentTypeError(f"must be from {lo} to {shown_hi or hi}, got {n}")
        return n
    return parse


_seed = _integer_in(0, MAX_SEED, "2**63 - 1")  # --seed
_workers = _integer_in(1, MAX_WORKERS)  # --workers: local worker processes


def _build_parser() -> argparse.ArgumentParser:
    from .api import PLANNERS
    from .ocp.guess import GUESSES
    from .ocp.layered import PENALTIES, REFERENCES
    from .control import CONTROLLER_NAMES as CONTROLLERS
    from .control import LAW_NAMES
    from .uncertainty import UNCERTAINTY_SETS as UNCERTAINTY_NAMES
    from .vehicle import PRESETS

    p = _Parser(prog="dragaware", description="Drag-aware quadrotor trajectory planning.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    pl = sub.add_parser("plan", help="plan a reference through keyframes")
    pl.add_argument("keyframes", help="KEYFRAMES.json")
    pl.add_argument("--planner", choices=PLANNERS, default="minsnap")
    pl.add_argument("--model", default=None,
                    help="model folder of the learned penalty, or bundled:RHO / paper:RHO / robust:0 for a shipped model "
                         "(default: bundled:0; robust:0 is trained on labels flown on the crazyflie set's vehicles)")
    pl.add_argument("--weight", type=_finite_float, default=None, help="weight w of the learned penalty")
    pl.add_argument("--verify", action="store_true", default=None,
                    help="fly candidate and min-snap; keep the better (the default for pgd and ipopt)")
    pl.add_argument("--no-verify", dest="verify", action="store_false", help="skip the verification of pgd and ipopt plans")
    pl.add_argument("--uncertainty", choices=tuple(UNCERTAINTY_NAMES), default=None,
                    help="how far the vehicle may differ from the model: the plan must also fly no worse than min-snap "
                         "on the set's corners (default crazyflie; nominal: the model alone; crazyflie-wind: with wind)")
    pl.add_argument("--vehicle", default=None, metavar="PRESET|CALIBRATION.json",
                    help="the exact planner plans for this vehicle, the controller keeping its nominal model: a preset "
                         "or the fitted vehicle of dragaware calibrate")
    pl.add_argument("--wind", default=None, metavar="X,Y,Z",
                    help="the exact planner plans for this constant wind, m/s, world frame (e.g. a calibrated one)")
    pl.add_argument("--robust", action="store_true",
                    help="the exact planner minimises the mean tracking cost over the model and the uncertainty set's "
                         "corners (the learned planners: --model robust:0)")
    pl.add_argument("--optimizer", choices=("bfgs", "bfgs-thorough", "ipopt"), default=None,
                    help="the exact planner's optimiser: bfgs (compiled, default; Levenberg-Marquardt where BFGS wanders), "
                         "bfgs-thorough (BFGS alone from two starts: slower on hard sets, now and then a deeper optimum) "
                         "or ipopt (CasADi's virtual machine, slower)")
    pl.add_argument("--v-avg", type=_finite_float, default=None, help="average speed for time allocation, m/s (default: the file's, else 2.0)")
    pl.add_argument("--v-max", type=_finite_float, default=None,
                    help="min-snap with each axis's velocity bounded at every segment's midpoint, m/s (RotorPy's MinSnap: 3): "
                         "the plan, or the drag-aware planners' start and baseline")
    pl.add_argument("--yaw-rate-max", type=_finite_float, default=None,
                    help="the same for the yaw rate, rad/s (RotorPy's MinSnap: 6.2832)")
    pl.add_argument("--out", required=True, help="PLAN.json to write")
    pl.add_argument("--crazyflie-csv", default=None, help="also write the Crazyflie polynomial CSV")

    si = sub.add_parser("simulate", help="fly a plan closed-loop at 100 Hz")
    si.add_argument("plan", help="PLAN.json")
    si.add_argument("--controller", choices=CONTROLLERS, default=None,
                    help="fly with this controller (default: the one the plan was made for, else se3)")
    si.add_argument("--vehicle", choices=sorted(PRESETS), default=None,
                    help="fly this vehicle (default: the plan's, else crazyflie-paper)")
    si.add_argument("--motor-noise", type=_finite_float, default=None, help="rotor-speed noise std, rad/s (default: the preset's)")
    si.add_argument("--seed", type=_seed, default=0)
    si.add_argument("--perturb", default=None, metavar="FACTOR=X,...",
                    help="fly a vehicle that differs from the controller's model, e.g. drag=1.5,mass=1.1 (factors: "
                         "drag, mass, inertia, motor_time_constant, thrust_coefficient)")
    si.add_argument("--wind", default=None, metavar="X,Y,Z", help="a constant wind, m/s, world frame (e.g. 3,0,0)")
    si.add_argument("--out", required=True, help="LOG.csv to write")
    si.add_argument("--summary", default=None, help="SUMMARY.json to write")

    co = sub.add_parser("collect", help="Monte Carlo dataset of (coefficients, tracking-cost labels); resumable")
    co.add_argument("--n", type=int, required=True, help="number of flights")
    co.add_argument("--seed", type=_seed, default=0)
    co.add_argument("--out", required=True, help="dataset folder")
    co.add_argument("--rho-bar", default="0,0.1,0.5,1", help="comma-separated effort weights to label")
    co.add_argument("--motor-noise", type=_finite_float, default=None, help="rotor-speed noise std, rad/s (default: the preset's)")
    co.add_argument("--test-set", action="store_true", help="the paper's evaluation distribution (yaw keyframes zero)")
    co.add_argument("--workers", type=_workers, default=1, help="worker processes")
    co.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask distributed scheduler (e.g. tcp://127.0.0.1:8786): compute the shards on its workers")
    co.add_argument("--shard-size", type=int, default=5000, help="flights per shard")
    co.add_argument("--vehicle", choices=sorted(PRESETS), default="crazyflie-paper")
    co.add_argument("--controller", choices=LAW_NAMES, default="se3", help="the loop whose labels are collected (a law)")
    co.add_argument("--references", choices=("paper", "planner-aware"), default="paper",
                    help="min-snap references only (the paper's) or also where the planners look (ours)")
    co.add_argument("--gradients", action="store_true",
                    help="also record each label's null-space gradient (noiseless flights only: --motor-noise 0)")
    co.add_argument("--quiet", action="store_true", help="no progress bar")

    tr = sub.add_parser("train", help="fit the tracking-cost network to a dataset")
    tr.add_argument("dataset", help="dataset folder (from dragaware collect)")
    tr.add_argument("--rho-bar", type=_finite_float, required=True, help="which label to fit")
    tr.add_argument("--epochs", type=int, default=None, help="default: 1000 (paper), 100 (planner-aware)")
    tr.add_argument("--seed", type=_seed, default=0)
    tr.add_argument("--hidden", default=None, help="hidden layer sizes, comma-separated (default: 100,100,20 (paper), 256,256,64 (planner-aware))")
    tr.add_argument("--gradient-weight", type=_finite_float, default=None,
                    help="weight of the null-space gradient fit (default: 0 (paper), 1 (planner-aware); needs a dataset collected with --gradients)")
    tr.add_argument("--activation", default="relu", help="relu, softplus or tanh")
    tr.add_argument("--recipe", choices=("paper", "planner-aware"), default="paper",
                    help="the paper's training (SGD) or ours (relative inputs, Adam, best validation epoch, gradients fitted; 100 epochs unless --epochs)")
    tr.add_argument("--out", required=True, help="model folder to write")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")

    oc = sub.add_parser("ocp", help="solve the full (or relaxed layered) nonlinear OCP through keyframes with IPOPT")
    oc.add_argument("keyframes", help="KEYFRAMES.json")
    oc.add_argument("--relaxed", action="store_true", help="the relaxed layered OCP (a reference r, the gap to the states penalised)")
    oc.add_argument("--rho", type=_rho_list, default=None,
                    help="weight of the reference gap (relaxed only; default 100); a comma-separated list solves a sweep, "
                         "each rho started from its neighbour's solution and written to its own file (OUT with _rho<R> added)")
    oc.add_argument("--reference", choices=REFERENCES, default=None,
                    help="relaxed only: r free on the grid (exact in the limit) or a spline through the keyframes, "
                         "A c = b (the paper's planning form; the default)")
    oc.add_argument("--penalty", choices=PENALTIES, default=None,
                    help="relaxed only: the gap's penalty (default quadratic; l1 is exact above the full OCP's multipliers)")
    oc.add_argument("--guess", choices=GUESSES, default="exact",
                    help="initial guess: the SE(3) loop flying the exact planner's plan (the default) or min-snap, "
                         "or hover along straight lines")
    oc.add_argument("--warm-start", default=None, metavar="OCP.json",
                    help="start from an earlier solution of the same keyframes and grid (any kind, any rho)")
    oc.add_argument("--cold", action="store_true",
                    help="relaxed, grid reference: start from the guess rather than from the full OCP's solution, solved first")
    oc.add_argument("--max-iter", type=int, default=3000, help="IPOPT iteration limit")
    oc.add_argument("--v-avg", type=_finite_float, default=None, help="average speed for time allocation, m/s")
    oc.add_argument("--vehicle", choices=sorted(PRESETS), default="crazyflie-paper")
    oc.add_argument("--quiet", action="store_true", help="no IPOPT iteration log")
    oc.add_argument("--out", required=True, help="OCP.json to write")

    ca_ = sub.add_parser("calibrate", help="fit the vehicle's drag, mass and motor lag to flight logs (LOG.csv)")
    ca_.add_argument("logs", nargs="+", help="LOG.csv files of flights of one vehicle")
    ca_.add_argument("--vehicle", choices=sorted(PRESETS), default="crazyflie-paper", help="the model to start from")
    ca_.add_argument("--wind", default=None, metavar="X,Y,Z",
                     help="the constant wind the logs were flown in, m/s (with --fit-wind: where the fit starts)")
    ca_.add_argument("--fit-wind", action="store_true",
                     help="fit a constant wind too (recorded as wind_m_s; plan --planner exact --wind takes it)")
    ca_.add_argument("--out", required=True, help="CALIBRATION.json to write (the fitted vehicle; plan --vehicle reads it)")

    de = sub.add_parser("demo", help="plan the bundled keyframes (or your own) with min-snap, PGD and IPOPT, fly them, "
                                     "write figures and a report")
    de.add_argument("keyframes", nargs="?", default=None, help="KEYFRAMES.json of 4 keyframes (default: the bundled example)")
    de.add_argument("--out", default="out/demo", help="folder for the plans, figures and report.md")

    rp = sub.add_parser("reproduce", help="regenerate the paper's figures 1a, 1b, 2a, 2b and the comparison tables")
    rp.add_argument("--quick", action="store_true",
                    help="smaller sets (20 test sets, the exact planner on 5, the OCPs on 1 set), a few minutes (--size quick)")
    rp.add_argument("--size", choices=("tiny", "quick", "full"), default=None,
                    help="tiny: 3 test sets, the exact planner on 1, no OCPs, a check of an install in about a "
                         "minute; quick: as --quick; full: the paper's size (the default)")
    rp.add_argument("--profile", choices=("text", "code"), default="text",
                    help="text: the paper's text (the default); code: the paper's code where it differs (its test sets, "
                         "min-snap with RotorPy's speed bounds, the paper-code models, accelerated PGD at w = 1; no OCPs)")
    rp.add_argument("--retrain", action="store_true", help="rebuild the dataset and the four networks from scratch first")
    rp.add_argument("--workers", type=_workers, default=2, help="local processes for --retrain and the OCP comparison's sets")
    rp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="a Dask distributed scheduler: the OCP comparison's sets are solved on its workers")
    rp.add_argument("--resume", action="store_true",
                    help="keep the OCP comparison sets an interrupted run into --out finished (the rest is recomputed)")
    rp.add_argument("--only", default=None, help="comma-separated experiments to (re)run, e.g. fig1a,fig2a; "
                    "merged into the folder's summary.json")
    rp.add_argument("--out", required=True, help="folder for figures, tables and summary.json")
    return p


def _plan(args) -> None:
    from . import api, io

    for target in (args.out, args.crazyflie_csv):  # refuse a bad target before the work
        if target is not None:
            io.check_output(target, [args.keyframes])
    kf = io.read_keyframes(args.keyframes)
    v_avg = args.v_avg if args.v_avg is not None else kf.v_avg
    extra = {"v_max": args.v_max, "yaw_rate_max": args.yaw_rate_max}
    if args.planner != "minsnap":
        extra.update(model=args.model, weight=args.weight, verify=args.verify, uncertainty=args.uncertainty)
    elif args.model or args.weight is not None or args.verify is not None or args.uncertainty is not None:
        raise InputError("--model, --weight, --verify and --uncertainty need a drag-aware planner (pgd, ipopt or exact)")
    if args.optimizer is not None:
        if args.planner != "exact":
            raise InputError("--optimizer needs --planner exact")
        extra["optimizer"] = args.optimizer
    if args.wind is not None:
        if args.planner != "exact":
            raise InputError("--wind needs --planner exact (a learned model plans for the still air it was trained in)")
        extra["wind"] = _perturbation(None, args.wind).wind_m_s
    if args.robust:
        if args.planner != "exact":
            raise InputError("--robust needs --planner exact (the learned planners: --model robust:0)")
        extra["robust"] = True
    if args.vehicle is not None:
        if args.planner != "exact":
            raise InputError("--vehicle needs --planner exact (a learned model plans for the loop it was trained on)")
        from .control import SE3

        extra["vehicle"], believed = _vehicle_argument(args.vehicle)
        extra["controller"] = SE3(model=believed)
    result = api.plan(kf.points, kf.yaw, planner=args.planner, v_avg=v_avg, **extra)
    result.save(args.out, crazyflie_csv=args.crazyflie_csv, inputs=[args.keyframes])
    note = " (fallback: min-snap)" if result.status.get("fallback") else ""
    print(f"{result.planner}{note}: {len(result.durations)} segments, {result.duration:.3f} s, "
          f"snap {result.objective['snap']:.4g} -> {args.out}")


def _simulate(args) -> None:
    from . import api, io

    for target in (args.out, args.summary):  # refuse a bad target before the work
        if target is not None:
            io.check_output(target, [args.plan])
    plan = api.Plan.load(args.plan)
    perturbation = _perturbation(args.perturb, args.wind)
    run = api.simulate(plan, controller=args.controller, motor_noise=args.motor_noise, seed=args.seed, vehicle=args.vehicle,
                       perturbation=perturbation)
    run.save_log(args.out, summary=args.summary, inputs=[args.plan])
    compute = run.compute_per_step
    per_step = f", {compute['median_s'] * 1e3:.2f} ms per control step (p99 {compute['p99_s'] * 1e3:.2f})" if compute else ""
    print(f"{run.controller}: position_error {run.position_error:.4g} m^2, saturated {run.saturated_fraction:.1%}, crashed {run.crashed}{per_step} -> {args.out}")


def _vehicle_argument(text: str):
    """(vehicle, the controller's model): a preset and itself, or a CALIBRATION.json's fitted vehicle
    and the preset it was fitted from."""
    from . import io
    from .vehicle import PRESETS, get_vehicle, vehicle_from_dict

    if text in PRESETS:
        return PRESETS[text], PRESETS[text]
    doc = io.read_json(text, "calibration")
    try:
        return vehicle_from_dict(doc["vehicle"]), get_vehicle(doc["start_vehicle"])
    except (KeyError, TypeError, ValueError, InputError) as exc:
        raise InputError(f"{text}: not a CALIBRATION.json of dragaware calibrate ({type(exc).__name__}: {exc})") from None


def _calibrate(args) -> None:
    from . import io
    from .calibration import calibrate
    from .vehicle import get_vehicle

    io.check_output(args.out, args.logs)
    wind = _perturbation(None, args.wind).wind_m_s if args.wind is not None else None
    result = calibrate(args.logs, get_vehicle(args.vehicle), wind=wind, fit_wind=args.fit_wind)
    io.write_json(args.out, {**result.to_dict(), "start_vehicle": args.vehicle, "logs_read": list(args.logs)}, inputs=args.logs)
    fitted_wind = (", wind (" + ", ".join(f"{w:.3g}" for w in result.wind_m_s) + ") m/s") if result.wind_fitted else ""
    print(f"calibrated on {result.steps} steps of {result.logs} logs: "
          + ", ".join(f"{k} x{v:.4g}" for k, v in result.factors.items()) + fitted_wind
          + f"; weighted residual rms {result.residual_rms[0]:.3g} -> {result.residual_rms[1]:.3g} -> {args.out}")


def _perturbation(perturb: str | None, wind: str | None):
    """The Perturbation of ``--perturb drag=1.5,mass=1.1`` and ``--wind 3,0,0`` (None for neither)."""
    from .uncertainty import FACTORS, Perturbation

    if perturb is None and wind is None:
        return None
    factors = {}
    for item in (perturb or "").split(","):
        if not item.strip():
            continue
        name, eq, value = item.partition("=")
        name = name.strip().replace("-", "_")
        if not eq or name not in FACTORS:
            raise InputError(f"--perturb takes FACTOR=X items, factors {', '.join(FACTORS)}; got {item.strip()!r}")
        factors[name] = _option_number(value, "--perturb")
    if wind is not None:
        parts = wind.split(",")
        if len(parts) != 3:
            raise InputError(f"--wind takes three components X,Y,Z in m/s, got {wind!r}")
        factors["wind_m_s"] = tuple(_option_number(p, "--wind") for p in parts)
    return Perturbation(**factors)


def _option_number(text: str, option: str) -> float:
    try:
        return _finite_float(text.strip())
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"{option}: {exc}") from None


def _collect(args) -> None:
    from .learned.collect import CollectConfig, collect
    from .learned.references import PAPER_REFERENCES, PLANNER_AWARE_REFERENCES
    from .learned.sampling import SamplerConfig
    from .sim.closed_loop import ClosedLoop
    from .vehicle import get_vehicle

    try:
        rho = tuple(_finite_float(r) for r in args.rho_bar.split(","))
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"--rho-bar: {exc}") from None
    if not 1 <= len(rho) <= 16 or min(rho) < 0:
        raise InputError("--rho-bar takes 1 to 16 non-negative numbers")
    try:
        config = CollectConfig(
            n=args.n, seed=args.seed, shard_size=args.shard_size,
            closed_loop=ClosedLoop(get_vehicle(args.vehicle), args.controller), rho_bars=rho, motor_noise=args.motor_noise,
            sampler=SamplerConfig.test_set() if args.test_set else SamplerConfig(),
            references=PLANNER_AWARE_REFERENCES if args.references == "planner-aware" else PAPER_REFERENCES,
            gradients=args.gradients,
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None
    data = collect(config, args.out, workers=args.workers, progress=not args.quiet, scheduler=args.scheduler)
    print(f"{len(data)} flights in {args.out}: {data.crashed.mean():.2%} crashed, "
          f"{(data.saturated_fraction > 0).mean():.1%} saturating, median cost(0) {np.median(data.cost(rho[0])):.4g}")


def _train(args) -> None:
    from . import io
    from .learned.dataset import Dataset
    from .learned.training import PLANNER_AWARE_TRAINING, TrainConfig, train

    recipe = dict(PLANNER_AWARE_TRAINING) if args.recipe == "planner-aware" else {}
    if args.hidden is not None:
        try:
            recipe["hidden"] = tuple(int(h) for h in args.hidden.split(","))
        except ValueError:
            raise InputError(f"--hidden takes comma-separated integers, got {args.hidden!r}") from None
    for name in ("epochs", "gradient_weight"):
        if getattr(args, name) is not None:
            recipe[name] = getattr(args, name)
    config = TrainConfig(activation=args.activation, seed=args.seed, **recipe)
    out = io.check_output_folder(args.out)
    data = Dataset(args.dataset)
    with io.writing_folder(out) as tmp:  # the inputs are good: the folders the model goes in may be made
        model = train(data, args.rho_bar, config, progress=not args.quiet, loss_plot=str(tmp / "loss.png"))
        model.save(tmp)
    m = model.meta["metrics"]
    print(f"rho_bar {args.rho_bar:g}: validation R^2 of log cost {m['validation_r2_log_cost']:.3f}, "
          f"RMSE {m['validation_rmse_log_cost']:.3f}, {model.meta['training']['seconds']:.0f} s -> {out}")


def _ocp(args) -> None:
    from . import io
    from .ocp.solution import OCPSolution

    rhos = [100.0] if args.rho is None else args.rho
    outputs = [args.out] if len(rhos) == 1 else [_sweep_path(args.out, rho) for rho in rhos]
    inputs = [args.keyframes] + ([args.warm_start] if args.warm_start else [])
    for out in outputs:
        io.check_output(out, inputs)  # refuse a bad target before the solve
    kf = io.read_keyframes(args.keyframes)
    v_avg = args.v_avg if args.v_avg is not None else kf.v_avg
    if args.max_iter < 1:
        raise InputError("--max-iter must be at least 1")
    warm = OCPSolution.load(args.warm_start) if args.warm_start else None
    common = {"vehicle": args.vehicle, "v_avg": v_avg, "guess": args.guess, "max_iter": args.max_iter,
              "verbose": not args.quiet}
    if args.relaxed:
        from .ocp.relaxed import rho_sweep

        reference, penalty = args.reference or "spline", args.penalty or "quadratic"
        written = dict(zip(rhos, outputs))

        def save(rho, solution, k, n):
            solution.save(written[rho], inputs=inputs)
            _report(solution, written[rho], f"[{k}/{n}] " if n > 1 else "")

        rho_sweep(kf.points, kf.yaw, rhos, warm_start=warm, reference=reference, penalty=penalty,
                  continuation=not args.cold, on_solve=save, **common)
    else:
        for name in ("rho", "reference", "penalty"):
            if getattr(args, name) is not None:
                raise InputError(f"--{name} needs --relaxed")
        if args.cold:
            raise InputError("--cold needs --relaxed")
        from .ocp.full import solve_full

        solution = solve_full(kf.points, kf.yaw, warm_start=warm, **common)
        solution.save(args.out, inputs=inputs)
        _report(solution, args.out, "")
    print("  objective: the paper's snap, yaw-rate and effort terms of the flown states (docs/interfaces.md); "
          "IPOPT's log shows it divided by its value at the initial guess")


def _sweep_path(out: str, rho: float) -> str:
    """A sweep's file for one rho: OUT with ``_rho<R>`` before its suffix (``sweep.json`` -> ``sweep_rho1e6.json``)."""
    from pathlib import Path

    p = Path(out)
    tag = f"{rho:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")
    return str(p.with_name(f"{p.stem}_rho{tag}{p.suffix or '.json'}"))


def _report(solution, out: str, prefix: str) -> None:
    st = solution.status
    verdict = "converged" if st["success"] else f"NOT converged ({st['message']})"
    obj = solution.objective
    own = "" if solution.kind == "full" else f" (its own objective, gap included: {obj['value']:.6g})"
    rho = "" if solution.kind == "full" else f" rho={solution.rho:g}"
    start = f", started from {st.get('warm_start') or 'guess ' + st['guess']}" if solution.kind == "relaxed" else ""
    print(f"{prefix}{solution.kind} OCP{rho} {verdict} in {st['iterations']} iterations, {st['solve_time_s']:.1f} s{start}: "
          f"objective {obj['objective']:.6g}{own}, keyframe miss {st['keyframe_miss_m']:.2e} m -> {out}", flush=True)


def _say(line: str) -> None:
    """One line on stderr; where stderr itself cannot be written, nothing (the exit code still tells)."""
    try:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    except (OSError, ValueError, AttributeError):  # AttributeError: stderr closed, sys.stderr None
        pass


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    _say(f"warning: {message}")


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's flush at exit does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def main(argv=None) -> int:
    import warnings

    with warnings.catch_warnings():  # restored on return, for callers of main() in the same process
        warnings.showwarning = _warning_line  # a library warning is one line here, as an error is
        return _main(argv)


def _main(argv) -> int:
    try:
        args = _build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error already printed (2)
        return int(exc.code or 0)
    try:
        _run(args)
        if sys.stdout is not None:  # None: started with stdout closed (print then writes nothing)
            sys.stdout.flush()
    except InputError as exc:
        _say(f"error: {exc}")
        return 2
    except KeyboardInterrupt:
        _say("error: interrupted")
        return 130
    except OSError as exc:
        # the files are written through dragaware.io, whose faults are InputErrors: an OSError of this
        # kind with no file name is standard output's (a closed pipe, a full device)
        if exc.errno not in (errno.EPIPE, errno.ENOSPC, errno.EIO, errno.EDQUOT) or exc.filename is not None:
            raise
        _silence_stdout()
        _say(f"error: cannot write to standard output ({exc.strerror or exc}); the output files are written")
        return 2
    return 0


def _run(args) -> None:
    if args.command == "plan":
        _plan(args)
    elif args.command == "simulate":
        _simulate(args)
    elif args.command == "collect":
        _collect(args)
    elif args.command == "train":
        _train(args)
    elif args.command == "ocp":
        _ocp(args)
    elif args.command == "calibrate":
        _calibrate(args)
    elif args.command == "demo":
        from .demo import run_demo

        run_demo(args.out, keyframes=args.keyframes)
    elif args.command == "reproduce":
        from .experiments.paper_setup import SIZES
        from .experiments.reproduce import reproduce

        only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
        if args.quick and args.size not in (None, "quick"):
            raise InputError(f"--quick and --size {args.size} contradict each other")
        size = SIZES[args.size or ("quick" if args.quick else "full")]
        reproduce(args.out, retrain=args.retrain, size=size, workers=args.workers, only=only,
                  scheduler=args.scheduler, resume=args.resume, profile=args.profile)


if __name__ == "__main__":
    sys.exit(main())
