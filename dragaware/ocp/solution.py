"""The result of an OCP solve and its OCP.json form (see docs/interfaces.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import dynamics, io
from .grid import DT, KeyframeGrid


@dataclass
class OCPSolution:
    """A solved (or stopped) OCP. Units: m, m/s, rad/s, rad/s (rotor speeds), s."""

    kind: str  # "full" | "relaxed"
    rho: float | None
    grid: KeyframeGrid
    points: np.ndarray  # (m+1, 3) keyframes
    yaw: np.ndarray  # (m+1,)
    X: np.ndarray  # (17, N+1)
    U: np.ndarray  # (4, N) commanded rotor speeds, each held over its interval
    objective: dict  # the paper's objective on (X, U) and, for relaxed, the relaxed objective's parts
    status: dict  # success, iterations, solve_time_s, message (+ return_status)
    coefficients: np.ndarray | None = None  # relaxed: the reference spline (m, 4, n+1)
    extra: dict = field(default_factory=dict)

    @property
    def positions(self) -> np.ndarray:
        return self.X[dynamics.P].T

    def keyframe_miss(self) -> float:
        """Largest distance between a keyframe and the state at its grid point, m."""
        return float(np.linalg.norm(self.positions[self.grid.keyframe_index] - self.points, axis=1).max())

    def to_dict(self) -> dict:
        X = self.X
        out = {
            "format": io.OCP_FORMAT,
            "kind": self.kind,
            "rho": self.rho,
            "dt": DT,
            "t": self.grid.t.tolist(),
            "state": {name: X[sl].T.tolist() for name, sl in
                      (("x", dynamics.P), ("v", dynamics.V), ("q", dynamics.Q), ("w", dynamics.W), ("eta", dynamics.ETA))},
            "control": {"eta_cmd": self.U.T.tolist()},
            "objective": self.objective,
            "status": self.status,
            "waypoints": self.points.tolist(),
            "yaw": self.yaw.tolist(),
            "segment_intervals": self.grid.intervals.tolist(),
        }
        if self.coefficients is not None:
            out["segments"] = io.segments_json(self.grid.durations, self.coefficients)
        R = self.extra.get("reference")
        if R is not None:  # r (full: y(x)) on the grid, and each grid point's weight omega_t (s)
            out["reference"] = {"p": R[0:3].T.tolist(), "v": R[3:6].T.tolist(), "a": R[6:9].T.tolist(),
                                "yaw": R[9].tolist(), "omega": np.asarray(self.extra["omega"]).tolist()}
            if self.coefficients is not None:  # a spline reference: also as PLAN.json's segments
                out["reference"]["segments"] = out["segments"]
        mult = self.extra.get("multipliers")
        if mult is not None:
            out["multipliers"] = {"keyframes": np.asarray(mult["keyframes"]).tolist(), "rest": np.asarray(mult["rest"]).tolist()}
            if "tie" in mult:
                tie = mult["tie"]
                out["multipliers"]["tie"] = {"p": tie[0:3].T.tolist(), "v": tie[3:6].T.tolist(), "a": tie[6:9].T.tolist(),
                                             "yaw": tie[9].tolist()}
                out["multipliers"]["tie_max"] = mult["tie_max"]
        return out

    def save(self, path, inputs=()) -> None:
        """Write OCP.json to ``path`` (refused where it is one of ``inputs``, see :func:`dragaware.io.check_output`)."""
        io.write_json(path, self.to_dict(), inputs)
