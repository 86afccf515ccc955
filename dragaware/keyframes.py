"""Keyframes: validation at the boundary, and the documented limits.

Consecutive keyframes must be at least ``MIN_KEYFRAME_SPACING_M`` = 0.01 m apart: time allocation
gives each segment |w_{i+1} - w_i| / v_avg seconds, so coincident keyframes would give a segment of
zero duration. Keyframes are never dropped silently; a set that breaks a rule is refused.

Limits on the work one request may ask for, checked before anything is allocated: at most
``MAX_KEYFRAMES`` keyframes (the planners' dense systems grow with the square of their number),
coordinates within ``MAX_COORDINATE_M`` of the origin, yaw within ``MAX_YAW_RAD``, an average speed
in [``MIN_V_AVG``, ``MAX_V_AVG``] and a whole flight of at most ``MAX_FLIGHT_S`` (the simulator
keeps every 100 Hz sample). Coordinates are numbers: strings, booleans and complex numbers are
refused, not converted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError, finite_real, real_array

MIN_KEYFRAME_SPACING_M = 0.01
MAX_KEYFRAMES = 100
MAX_COORDINATE_M = 1e4
MAX_YAW_RAD = 1e3
MIN_V_AVG, MAX_V_AVG = 1e-2, 1e2  # m/s
MAX_FLIGHT_S = 3600.0


@dataclass(frozen=True)
class Keyframes:
    """Validated keyframes: points (n, 3) m, yaw (n,) rad, v_avg m/s."""

    points: np.ndarray
    yaw: np.ndarray
    v_avg: float


def _finite_array(value, name: str) -> np.ndarray:
    """value as a float array, or one InputError (:func:`~dragaware.errors.real_array`)."""
    arr = real_array(value, name, 4 * MAX_KEYFRAMES)
    if arr.ndim > 2:
        raise InputError(f"{name} must be a list of at most {MAX_KEYFRAMES} keyframes")
    return arr


def validate_keyframes(points, yaw=None, v_avg=2.0) -> Keyframes:
    """Check and convert keyframes; raise :class:`InputError` with one clear sentence otherwise."""
    if isinstance(points, (str, bytes)) or points is None:
        raise InputError("points must be a list of [x, y, z] keyframes")
    pts = _finite_array(points, "points")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"points must be a list of [x, y, z] keyframes, got shape {pts.shape}")
    if len(pts) < 2:
        raise InputError(f"at least 2 keyframes are needed, got {len(pts)}")
    if len(pts) > MAX_KEYFRAMES:
        raise InputError(f"at most {MAX_KEYFRAMES} keyframes are planned at once, got {len(pts)}")
    if np.abs(pts).max() > MAX_COORDINATE_M:
        raise InputError(f"keyframe coordinates must lie within {MAX_COORDINATE_M:g} m of the origin")
    if yaw is None:
        yaw_arr = np.zeros(len(pts))
    else:
        if isinstance(yaw, (str, bytes)):
            raise InputError("yaw must be a list of numbers")
        yaw_arr = _finite_array(yaw, "yaw")
        if yaw_arr.shape != (len(pts),):
            raise InputError(f"yaw must have one angle per keyframe ({len(pts)}), got shape {yaw_arr.shape}")
        if np.abs(yaw_arr).max() > MAX_YAW_RAD:
            raise InputError(f"yaw angles must lie within {MAX_YAW_RAD:g} rad")
    v = finite_real(v_avg, "v_avg")
    if not MIN_V_AVG <= v <= MAX_V_AVG:
        raise InputError(f"v_avg must lie in [{MIN_V_AVG:g}, {MAX_V_AVG:g}] m/s, got {v_avg:g}")
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    close = np.flatnonzero(gaps < MIN_KEYFRAME_SPACING_M * (1 - 1e-9))  # 0.01 m typed is 0.01 m, whatever the rounding
    if close.size:
        i = int(close[0])
        raise InputError(
            f"keyframes {i} and {i + 1} are {gaps[i]:.6g} m apart; consecutive keyframes must be at least "
            f"{MIN_KEYFRAME_SPACING_M} m apart (time is allocated by distance)"
        )
    if gaps.sum() / v > MAX_FLIGHT_S:
        raise InputError(f"the flight would last {gaps.sum() / v:.4g} s at {v:g} m/s; at most {MAX_FLIGHT_S:g} s is planned")
    return Keyframes(pts, yaw_arr, v)
