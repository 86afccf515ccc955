"""The files of the public interface (docs/interfaces.md): KEYFRAMES.json, PLAN.json, the Crazyflie CSV, LOG.csv, SUMMARY.json.

Every write goes to a temporary name in the target folder and is renamed into place, so a failed
command never leaves a partial file. Reads validate and raise :class:`~dragaware.errors.InputError`.
"""

from __future__ import annotations

import io as _io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import InputError
from .keyframes import Keyframes, validate_keyframes

PLAN_FORMAT = "dragaware.plan/1"
OCP_FORMAT = "dragaware.ocp/1"
LOG_COLUMNS = (
    "t,x,y,z,vx,vy,vz,qx,qy,qz,qw,wx,wy,wz,eta1,eta2,eta3,eta4,x_ref,y_ref,z_ref,vx_ref,vy_ref,vz_ref,"
    "yaw_ref,yaw,yaw_cmd,thrust_cmd,mx_cmd,my_cmd,mz_cmd"
).split(",")


def write_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write text to path through a temporary file in the same folder and a rename."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"output folder {str(folder)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json(path, obj) -> Path:
    return write_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def read_json(path, what: str) -> dict:
    """A JSON object from path, or one clear InputError."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise InputError(f"{what} file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what} file {str(path)!r}: {exc}") from None
    try:
        obj = json.loads(text, parse_constant=lambda c: float("nan"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{what} file {str(path)!r} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(obj, dict):
        raise InputError(f"{what} file {str(path)!r} must hold a JSON object")
    return obj


def read_keyframes(path) -> Keyframes:
    """KEYFRAMES.json: ``{"points": [[x, y, z], ...], "yaw": [...], "v_avg": 2.0}`` (yaw, v_avg optional)."""
    obj = read_json(path, "keyframes")
    if "points" not in obj:
        raise InputError(f"keyframes file {str(path)!r} has no 'points'")
    unknown = set(obj) - {"points", "yaw", "v_avg"}
    if unknown:
        raise InputError(f"keyframes file {str(path)!r} has unknown keys: {', '.join(sorted(unknown))}")
    return validate_keyframes(obj["points"], obj.get("yaw"), obj.get("v_avg", 2.0))


def segments_json(durations, coefficients) -> list:
    """PLAN.json ``segments``: per segment its duration (s) and ascending-power coefficient lists."""
    return [
        {"duration": float(d), **{v: np.asarray(seg[i]).tolist() for i, v in enumerate(("x", "y", "z", "yaw"))}}
        for d, seg in zip(durations, coefficients)
    ]


def crazyflie_csv(durations: np.ndarray, coefficients: np.ndarray) -> str:
    """The Crazyflie's piecewise-polynomial CSV: Duration, then x^0..x^n, y^.., z^.., yaw^.. per segment."""
    n = coefficients.shape[-1]
    header = ["Duration"] + [f"{v}^{k}" for v in ("x", "y", "z", "yaw") for k in range(n)]
    buf = _io.StringIO()
    buf.write(",".join(header) + "\n")
    for d, seg in zip(durations, coefficients):
        buf.write(",".join(repr(float(v)) for v in [d, *seg.ravel()]) + "\n")
    return buf.getvalue()


def csv_text(columns, rows: np.ndarray) -> str:
    buf = _io.StringIO()
    buf.write(",".join(columns) + "\n")
    np.savetxt(buf, rows, delimiter=",", fmt="%.10g")
    return buf.getvalue()
