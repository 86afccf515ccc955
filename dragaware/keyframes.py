"""Keyframes: validation at the boundary, and the documented minimum spacing.

Consecutive keyframes must be at least ``MIN_KEYFRAME_SPACING_M`` = 0.01 m apart: time allocation
gives each segment |w_{i+1} - w_i| / v_avg seconds, so coincident keyframes would give a segment of
zero duration. Keyframes are never dropped silently; a set that breaks a rule is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

MIN_KEYFRAME_SPACING_M = 0.01


@dataclass(frozen=True)
class Keyframes:
    """Validated keyframes: points (n, 3) m, yaw (n,) rad, v_avg m/s."""

    points: np.ndarray
    yaw: np.ndarray
    v_avg: float


def _finite_array(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numbers") from None
    if not np.isfinite(arr).all():
        raise InputError(f"{name} contains a non-finite number")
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
    if yaw is None:
        yaw_arr = np.zeros(len(pts))
    else:
        if isinstance(yaw, (str, bytes)):
            raise InputError("yaw must be a list of numbers")
        yaw_arr = _finite_array(yaw, "yaw")
        if yaw_arr.shape != (len(pts),):
            raise InputError(f"yaw must have one angle per keyframe ({len(pts)}), got shape {yaw_arr.shape}")
    if isinstance(v_avg, bool) or not isinstance(v_avg, (int, float, np.floating, np.integer)):
        raise InputError("v_avg must be a number")
    v = float(v_avg)
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"v_avg must be finite and positive, got {v_avg}")
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    close = np.flatnonzero(gaps < MIN_KEYFRAME_SPACING_M)
    if close.size:
        i = int(close[0])
        raise InputError(
            f"keyframes {i} and {i + 1} are {gaps[i]:.3g} m apart; consecutive keyframes must be at least "
            f"{MIN_KEYFRAME_SPACING_M} m apart (time is allocated by distance)"
        )
    return Keyframes(pts, yaw_arr, v)
