"""The result of an OCP solve and its OCP.json form (see docs/interfaces.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import dynamics, io
from ..errors import InputError, real_array
from .grid import DT, KeyframeGrid

MAX_GRID_POINTS = 1_000_000  # of an OCP.json read back (a 10 ms grid: about 2.8 hours of flight)
_STATE_ROWS = (("x", dynamics.P), ("v", dynamics.V), ("q", dynamics.Q), ("w", dynamics.W), ("eta", dynamics.ETA))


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
            "state": {name: X[sl].T.tolist() for name, sl in _STATE_ROWS},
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

    @classmethod
    def from_dict(cls, obj: dict, source: str = "OCP solution") -> "OCPSolution":
        """An OCPSolution from its OCP.json form (:meth:`to_dict`), for a warm start: the states,
        commands, grid, keyframes, reference (and a spline reference's coefficients) and the
        recorded objective and status. One InputError for a file that is not one."""
        if obj.get("format") != io.OCP_FORMAT:
            raise InputError(f"{source} is not a {io.OCP_FORMAT} file (format: {obj.get('format')!r})")
        kind = obj.get("kind")
        if kind not in ("full", "relaxed"):
            raise InputError(f"{source} is malformed: 'kind' must be 'full' or 'relaxed'")
        n = MAX_GRID_POINTS
        try:
            t = real_array(obj["t"], f"{source}: t", n)
            state = obj["state"]
            if not isinstance(state, dict):
                raise InputError(f"{source} is malformed: 'state' must be an object")
            rows = {name: real_array(state[name], f"{source}: state.{name}", 4 * n) for name, _ in _STATE_ROWS}
            U = real_array(obj["control"]["eta_cmd"], f"{source}: control.eta_cmd", 4 * n)
            points = real_array(obj["waypoints"], f"{source}: waypoints", 3 * n)
            yaw = real_array(obj["yaw"], f"{source}: yaw", n)
            intervals = real_array(obj["segment_intervals"], f"{source}: segment_intervals", n)
        except (KeyError, TypeError) as exc:
            raise InputError(f"{source} is malformed: {exc} is missing") from None
        N = len(t) - 1
        m = len(intervals)
        if (t.ndim != 1 or N < 1 or points.shape != (m + 1, 3) or yaw.shape != (m + 1,) or m < 1
                or not (intervals >= 1).all() or not (intervals == np.round(intervals)).all() or intervals.sum() != N):
            raise InputError(f"{source} is malformed: its grid, keyframes and segment intervals do not fit together")
        for name, sl in _STATE_ROWS:
            if rows[name].shape != (N + 1, len(range(dynamics.N_STATE)[sl])):
                raise InputError(f"{source} is malformed: state.{name} must have {N + 1} rows")
        if U.shape != (N, 4):
            raise InputError(f"{source} is malformed: control.eta_cmd must have {N} rows of 4")
        X = np.zeros((dynamics.N_STATE, N + 1))
        for name, sl in _STATE_ROWS:
            X[sl] = rows[name].T
        intervals = intervals.astype(int)
        knots = t[np.concatenate([[0], np.cumsum(intervals)])]
        grid = KeyframeGrid(np.diff(knots), intervals)
        extra, coefficients = {}, None
        ref = obj.get("reference")
        if isinstance(ref, dict):
            try:
                R = np.vstack([real_array(ref[k], f"{source}: reference.{k}", 3 * (N + 1)).reshape(N + 1, -1).T
                               for k in ("p", "v", "a", "yaw")])
                extra["omega"] = real_array(ref["omega"], f"{source}: reference.omega", N + 1)
            except (KeyError, ValueError):
                raise InputError(f"{source} is malformed: its reference must hold p, v, a, yaw and omega on the grid") from None
            if R.shape != (10, N + 1):
                raise InputError(f"{source} is malformed: its reference must hold p, v, a, yaw and omega on the grid")
            extra["reference"] = R
        mult = obj.get("multipliers")
        if isinstance(mult, dict):
            try:
                got = {k: real_array(mult[k], f"{source}: multipliers.{k}", 3 * n) for k in ("keyframes", "rest")}
                if "tie_max" in mult:
                    got["tie_max"] = {k: float(real_array(mult["tie_max"][k], f"{source}: multipliers.tie_max", 1))
                                      for k in ("p", "v", "a", "yaw")}
                if "tie" in mult:
                    got["tie"] = np.vstack([real_array(mult["tie"][k], f"{source}: multipliers.tie.{k}",
                                                       3 * (N + 1)).reshape(N + 1, -1).T for k in ("p", "v", "a", "yaw")])
            except (KeyError, TypeError, ValueError):
                raise InputError(f"{source} is malformed: its multipliers must hold keyframes, rest and the tie's") from None
            extra["multipliers"] = got
        segs = obj.get("segments")
        if segs is not None:
            try:
                coefficients = real_array([[g[v] for v in ("x", "y", "z", "yaw")] for g in segs], f"{source}: segments", 4 * n)
            except (KeyError, TypeError):
                raise InputError(f"{source} is malformed: 'segments' must hold x, y, z, yaw coefficient lists") from None
            if coefficients.ndim != 3 or coefficients.shape[:2] != (m, 4):
                raise InputError(f"{source} is malformed: 'segments' must hold one set of coefficients per segment")
        rho = obj.get("rho")
        for name in ("objective", "status"):
            if not isinstance(obj.get(name), dict):
                raise InputError(f"{source} is malformed: {name!r} must be an object")
        return cls(kind, None if rho is None else float(rho), grid, points, yaw, X, U.T, obj["objective"], obj["status"],
                   coefficients, extra)

    @classmethod
    def load(cls, path) -> "OCPSolution":
        """:meth:`from_dict` of the OCP.json at ``path``."""
        return cls.from_dict(io.read_json(path, "OCP solution"), f"OCP solution file {str(path)!r}")

    def check_fits(self, points, yaw, grid: KeyframeGrid, what: str = "the warm start") -> None:
        """Refuse (InputError, one line) a solution of other keyframes or another grid."""
        if self.points.shape != np.shape(points) or not np.allclose(self.points, points, rtol=0, atol=1e-9):
            raise InputError(f"{what} was solved through other keyframes")
        if not np.allclose(self.yaw, yaw, rtol=0, atol=1e-9):
            raise InputError(f"{what} was solved for other yaw keyframes")
        if (not np.array_equal(self.grid.intervals, grid.intervals)
                or not np.allclose(self.grid.durations, grid.durations, rtol=1e-12, atol=1e-12)):
            raise InputError(f"{what} is on another grid ({self.grid.N} intervals over {self.grid.durations.sum():.4g} s; "
                             f"this problem has {grid.N} over {grid.durations.sum():.4g} s: another v_avg?)")
