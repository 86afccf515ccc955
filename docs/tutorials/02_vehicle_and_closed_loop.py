# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 2. The vehicle and the closed loop
#
# The paper's vehicle is RotorPy's Crazyflie with the hummingbird's parasitic drag and a 5 ms motor
# lag. Four things shape what it can track: the thrust limit (rotor speeds clip at 2500 rad/s), the
# parasitic drag (quadratic in airspeed, body axes), the rotor drag (linear in airspeed and in rotor
# speed) and the motor lag. The SE(3) controller is fixed: it does not know about drag. The
# aerodynamic force in the body frame (the paper's eq. 9), with the parasitic drag C, the rotor
# drag K and the summed rotor speed $\eta_s = \sum_i \eta_i$:
#
# $$f_a = -C \lVert v \rVert_2 R^\top v - K \eta_s R^\top v.$$

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

import dragaware as da
from dragaware import io, plotstyle
from dragaware.demo import example_keyframes_path
from dragaware.sim.rollout import SUMMARY_ONLY, MotorNoise, rollout

v = da.CRAZYFLIE_PAPER
weight = v.mass_kg * v.gravity
max_thrust = 4 * v.k_eta * v.rotor_speed_max**2
print(f"mass {v.mass_kg * 1e3:.0f} g, hover rotor speed {v.hover_rotor_speed:.0f} rad/s of {v.rotor_speed_max:.0f}, "
      f"thrust-to-weight {max_thrust / weight:.2f}, motor lag {v.tau_m_s * 1e3:.0f} ms")
for speed in (1.0, 2.0, 4.0, 6.0):
    parasitic = v.parasitic_drag[0] * speed**2
    rotor = v.k_d * 4 * v.hover_rotor_speed * speed
    print(f"  {speed:.0f} m/s: parasitic drag {parasitic * 1e3:5.1f} mN, rotor drag {rotor * 1e3:4.1f} mN "
          f"({(parasitic + rotor) / weight:5.1%} of the weight)")

# %% [markdown]
# The bundled example climbs and dives 2 m between keyframes 1.5 to 3 m apart at 2 m/s on average.
# Min-snap through it asks for peaks of speed and acceleration that, with drag, need more thrust
# than the rotors have: the controller's commands clip, and the vehicle falls behind the reference.

# %%
kf = io.read_keyframes(example_keyframes_path())
plan = da.plan(kf.points, kf.yaw, v_avg=kf.v_avg)
speed = np.linalg.norm(plan.evaluate(np.linspace(0, plan.duration, 500), order=1)[:, :3], axis=1)
print(f"min-snap: {plan.duration:.2f} s, peak speed {speed.max():.2f} m/s")

no_drag = dataclasses.replace(v, name="crazyflie-no-drag", parasitic_drag=(0.0, 0.0, 0.0), k_d=0.0, k_z=0.0)
runs = {}
for label, vehicle in (("with drag", v), ("drag removed", no_drag)):
    batch = rollout(plan.coefficients, plan.durations[None], da.ClosedLoop(vehicle, "se3"))
    runs[label] = batch
    print(f"{label:13s}: position error {batch.position_error[0]:7.3f} m^2, saturated {batch.saturated_fraction[0]:5.1%}")

# %%
plotstyle.apply()
fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(plotstyle.NOTEBOOK_WIDTH_IN, 5), sharex=True)
for k, (label, batch) in enumerate(runs.items()):
    n = int(batch.n_flown[0])
    ax1.plot(batch.t[:n], batch.states[0, :n, 13:17].max(axis=1), color=plotstyle.series(k), label=label)
    ax2.plot(batch.t[:n], np.linalg.norm(batch.states[0, :n, 0:3] - plan.evaluate(batch.t[:n])[:, :3], axis=1),
             color=plotstyle.series(k), label=label)
ax1.axhline(v.rotor_speed_max, color=plotstyle.LIMIT, ls="--", lw=0.8, label="rotor limit")
ax1.set(ylabel="fastest rotor (rad/s)")
ax2.set(xlabel="t (s)", ylabel="|p - p_ref| (m)")
ax1.legend()
ax2.legend()
fig.tight_layout()
plotstyle.show(fig)

# %% [markdown]
# Motor noise (100 rad/s on every rotor at every step, the preset's) makes each flight a draw;
# ``seed`` picks the stream. Planners are compared on the same streams.

# %%
noisy = rollout(np.repeat(plan.coefficients[None], 5, axis=0), np.repeat(plan.durations[None], 5, axis=0),
                da.ClosedLoop(v, "se3"), MotorNoise(v.motor_noise_std, seed=0), options=SUMMARY_ONLY)
print("position error over 5 noise streams:", noisy.position_error.round(3))
