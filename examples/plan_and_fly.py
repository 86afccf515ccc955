"""Plan the example keyframes with min-snap and with the drag-aware planner, fly both, compare.

    .venv/bin/python examples/plan_and_fly.py            (from the repository's root)

position error: the sum over the 100 Hz samples of |p - p_ref|^2 (m^2), the paper's metric. A flight
with motor noise can track a little better than the noiseless one: the noise is one random stream,
and where the rotors saturate it can as well push the vehicle toward its reference as away from it.
"""

from pathlib import Path

import dragaware as da
from dragaware import io

keyframes = io.read_keyframes(Path(__file__).with_name("keyframes.json"))  # points (m), yaw (rad), v_avg (m/s)
plans = {"min-snap": da.plan(keyframes.points, keyframes.yaw, v_avg=keyframes.v_avg),
         "drag-aware (PGD)": da.plan(keyframes.points, keyframes.yaw, planner="pgd", v_avg=keyframes.v_avg)}
for name, plan in plans.items():
    nominal = da.simulate(plan, motor_noise=0)  # noiseless
    noisy = da.simulate(plan)  # the preset's 100 rad/s motor noise, seed 0
    print(f"{name:17s} position error {nominal.position_error:7.3f} m^2 noiseless, {noisy.position_error:7.3f} m^2 with noise; "
          f"rotors saturated {nominal.saturated_fraction:.0%} of the flight")
plans["drag-aware (PGD)"].save("out/plan.json", crazyflie_csv="out/plan.csv")  # out/ is made where missing
print("wrote out/plan.json and out/plan.csv (the Crazyflie's piecewise-polynomial format)")
