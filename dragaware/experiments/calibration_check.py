"""The model-based answer to model error: calibrate the vehicle from a few logged flights, then plan on it.

For each **true vehicle** (one parameter off, or a random combination from the ``crazyflie``
uncertainty set), ten min-snap flights of training-distribution keyframe sets are flown on it with
the preset's motor noise (100 rad/s) and logged as ``dragaware simulate`` logs them; the drag
coefficients, mass and motor time constant are fitted to the logs
(:func:`dragaware.calibration.calibrate`), once from the logs as written and once with measurement
noise added to them (1 mm on position, 1 cm/s on velocity, per sample); and once on flights of
RotorPy 3.0.0 (:func:`rotorpy_fit`). A log tells forces only
relative to the thrust, so the truth it is compared with is the vehicle that flies alike (mass, drag
and inertia over the thrust coefficient's factor). Then ``n`` unseen sets of the
paper's test distribution at 2 m/s are planned:

* min-snap (the baseline);
* the exact planner on the nominal model, judged on the model only, and as ``da.plan`` gives it
  (judged on the corners of the ``crazyflie`` set);
* the exact planner on the calibrated vehicle (``da.plan(..., vehicle=fitted)``, the controller
  still believing the nominal vehicle);
* the default learned planner (its network trained on the nominal loop);

and flown, noiselessly, on the true vehicle with the SE(3) controller believing the nominal one.
Per (true vehicle, method): median, 90th percentile and worst ratio to min-snap's position error, the
fraction of sets worse than min-snap; and per true vehicle the fitted factors against the truth.
Writes calibration.md, calibration_rows.csv, calibration.json.

    .venv/bin/python experiments/model_mismatch.py --calibration [--calibration-n 100]
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from dragaware.experiments import EXACT_OPTIMIZER

TRUE_VEHICLES = (  # (name, Perturbation keywords; None: a random combination from crazyflie)
    ("drag x0.5", {"drag": 0.5}), ("drag x2", {"drag": 2.0}), ("mass x0.9", {"mass": 0.9}), ("mass x1.1", {"mass": 1.1}),
    ("motor lag x3", {"motor_time_constant": 3.0}), ("random in crazyflie", None),
)
LOGGED_FLIGHTS = 10
MEASUREMENT_NOISE = (1e-3, 1e-2)  # m, m/s: the noise added to the logged positions and velocities
METHODS = ("min-snap", "exact, model only", "exact (default)", "exact on the calibrated vehicle", "learned (default)")


def true_vehicles(seed: int) -> dict:
    from dragaware.uncertainty import CRAZYFLIE, Perturbation

    return {name: Perturbation(**kw) if kw is not None else CRAZYFLIE.draw(seed, 0) for name, kw in TRUE_VEHICLES}


def calibrate_on(perturbation, seed: int, measurement_noise=None, fit_wind: bool = False) -> dict:
    """Fly LOGGED_FLIGHTS min-snap flights on the perturbed vehicle (motor noise 100 rad/s), write
    them as LOG.csv, fit (``fit_wind``: the wind too); ``measurement_noise`` (m, m/s) added to the
    logged positions and velocities."""
    import tempfile

    import dragaware as da
    from dragaware.calibration import calibrate, read_log
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig

    pts, yaw, _ = evaluation_sets(LOGGED_FLIGHTS, seed, SamplerConfig())
    rng = np.random.default_rng([seed, 7])
    flights = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(LOGGED_FLIGHTS):
            run = da.simulate(da.plan(pts[i], yaw[i]), perturbation=perturbation, seed=i)
            path = Path(tmp) / f"log{i}.csv"
            run.save_log(path)
            X, U, dt = read_log(path)
            if measurement_noise is not None:
                X = X.copy()
                X[:, 0:3] += measurement_noise[0] * rng.standard_normal((len(X), 3))
                X[:, 3:6] += measurement_noise[1] * rng.standard_normal((len(X), 3))
            flights.append((X, U, dt))
    t0 = time.perf_counter()
    fit = calibrate(flights, fit_wind=fit_wind)
    return {"factors": fit.factors, "vehicle": fit.vehicle.to_dict(), "steps": fit.steps, "seconds": time.perf_counter() - t0,
            "residual_rms": list(fit.residual_rms), "wind_m_s": list(fit.wind_m_s)}


def factor_errors(perturbation, factors: dict) -> dict:
    """Relative error of each fitted factor against the truth as a log can tell it: forces relative
    to the thrust, so mass, drag and inertia each divided by the thrust coefficient's factor (module
    doc of :mod:`dragaware.calibration`)."""
    k = perturbation.thrust_coefficient
    drag = perturbation.drag / k
    truth = {"parasitic_drag_xy": drag, "parasitic_drag_z": drag, "k_d": drag, "k_z": drag, "mass_kg": perturbation.mass / k,
             "inertia": perturbation.inertia / k, "tau_m_s": perturbation.motor_time_constant}
    return {k: float(factors[k] / truth[k] - 1.0) for k in factors}


ROTORPY_TRUTH = {"drag": 1.6, "mass": 1.08, "motor_time_constant": 2.0}


def rotorpy_fit(seed: int = 3950, flights: int = LOGGED_FLIGHTS) -> dict:
    """The fit on flights of RotorPy 3.0.0 (its own integrator; the paper's law in the oracle,
    believing the nominal vehicle; noiseless) of a vehicle with ROTORPY_TRUTH's factors: its
    factors' relative errors against the truth."""
    import dragaware as da
    from dragaware import spline
    from dragaware.calibration import calibrate
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.rotorpy_oracle import PaperSE3, fly_rotorpy, rotorpy_params
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.uncertainty import Perturbation

    truth = Perturbation(**ROTORPY_TRUTH)
    vehicle = truth.vehicle(da.CRAZYFLIE_PAPER)
    pts, yaw, _ = evaluation_sets(flights, seed, SamplerConfig())
    logs = []
    for i in range(flights):
        plan = da.plan(pts[i], yaw[i])
        knots = spline.knot_times(plan.durations)
        x0 = ClosedLoop().start_state(plan.coefficients[None])[0]
        X, commands = fly_rotorpy(vehicle, plan.coefficients, knots, int(round(knots[-1] / 0.01)) + 1, x0=x0,
                                  controller=PaperSE3(rotorpy_params(da.CRAZYFLIE_PAPER)))
        logs.append((X, np.array([c["cmd_motor_speeds"] for c in commands]), 0.01))
    fit = calibrate(logs)
    return {"truth": truth.to_dict(), "factors": fit.factors, "relative_error": factor_errors(truth, fit.factors),
            "steps": fit.steps, "residual_rms": list(fit.residual_rms)}


def set_job(points, yaw, fitted: dict) -> dict:
    """Every method of one set flown on every true vehicle (``fitted``: name -> (Perturbation, fitted Vehicle))."""
    import dragaware as da
    from dragaware.sim.closed_loop import ClosedLoop
    from dragaware.sim.rollout import SUMMARY_ONLY, rollout

    points, yaw = np.asarray(points, float), np.asarray(yaw, float)
    exact = {"planner": "exact", "optimizer": EXACT_OPTIMIZER}
    shared = {"min-snap": da.plan(points, yaw), "exact, model only": da.plan(points, yaw, **exact, uncertainty="nominal"),
              "exact (default)": da.plan(points, yaw, **exact), "learned (default)": da.plan(points, yaw, planner="pgd")}
    out = {}
    for name, (perturbation, vehicle) in fitted.items():
        plans = {**shared, "exact on the calibrated vehicle": da.plan(points, yaw, **exact, vehicle=vehicle,
                                                                      controller=da.SE3(model=da.CRAZYFLIE_PAPER))}
        loop = perturbation.loop(ClosedLoop())
        C = np.stack([plans[m].coefficients for m in METHODS])
        d = np.stack([plans[m].durations for m in METHODS])
        b = rollout(C, d, loop, None, (0.0,), SUMMARY_ONLY)
        out[name] = {m: float(b.position_error[j]) for j, m in enumerate(METHODS)}
    return out


def run(n: int = 100, seed: int = 3900, workers: int = 2, out="out/experiments/model_mismatch", progress: bool = True) -> dict:
    """The check (module doc), into OUT/calibration.{md,csv,json}."""
    from tqdm.auto import tqdm

    import dragaware as da
    from dragaware.experiments.paper_setup import evaluation_sets
    from dragaware.experiments.runner import each_set
    from dragaware.experiments.toolkit import tail_ratios, write_tables
    from dragaware.io import write_json
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.vehicle import vehicle_from_dict

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    truths = true_vehicles(seed)
    fits, fitted = {}, {}
    for k, (name, p) in enumerate(truths.items()):
        clean = calibrate_on(p, seed + 10 + k)
        noisy = calibrate_on(p, seed + 10 + k, MEASUREMENT_NOISE)
        fits[name] = {"truth": p.to_dict(), "logs": clean, "logs_with_measurement_noise": noisy,
                      "relative_error": factor_errors(p, clean["factors"]),
                      "relative_error_with_measurement_noise": factor_errors(p, noisy["factors"])}
        fitted[name] = (p, vehicle_from_dict(clean["vehicle"]))
        if progress:
            print(f"calibrated {name}: " + ", ".join(f"{q} {e:+.2%}" for q, e in fits[name]["relative_error"].items())
                  + " (with measurement noise: " + ", ".join(f"{e:+.2%}" for e in fits[name]["relative_error_with_measurement_noise"].values()) + ")")
    rotorpy = rotorpy_fit()
    if progress:
        print("calibrated on RotorPy flights: " + ", ".join(f"{q} {e:+.3%}" for q, e in rotorpy["relative_error"].items()))
    pts, yaw, _ = evaluation_sets(n, seed, SamplerConfig.test_set())
    for name, (_, vehicle) in fitted.items():  # compile each fitted vehicle's exact planner once, before the workers
        da.plan(pts[0], yaw[0], planner="exact", optimizer=EXACT_OPTIMIZER, vehicle=vehicle,
                controller=da.SE3(model=da.CRAZYFLIE_PAPER), iterations=2)
    results = {}
    with tqdm(total=n, desc="calibrated planning", unit="set", disable=not progress) as bar:
        with each_set(set_job, [(pts[i].tolist(), yaw[i].tolist(), fitted) for i in range(n)], list(range(n)), workers=workers) as work:
            for i, r in work:
                results[i] = r
                bar.update()
    rows = []
    for name in truths:
        base = np.array([results[i][name]["min-snap"] for i in range(n)])
        for m in METHODS[1:]:
            ratio = np.array([results[i][name][m] for i in range(n)]) / base
            rows.append({"true vehicle": name, "method": m, **tail_ratios(ratio)})
    table = write_tables(rows, out / "calibration.md", out / "calibration_rows.csv")
    write_json(out / "calibration.json", {"n": n, "seed": seed, "logged_flights": LOGGED_FLIGHTS,
                                          "measurement_noise_m_ms": list(MEASUREMENT_NOISE), "fits": fits,
                                          "rotorpy_fit": rotorpy, "rows": rows})
    return {"rows": rows, "table": table, "fits": fits}
