"""A plan's status, built in one place: :class:`PlanStatus` is PLAN.json's ``status`` object as it
is written (a dict, so that it serialises as it is and reads as the file does).

Every status has the five fields of the interfaces page: ``success``, ``fallback`` (min-snap was
handed out instead of the planner's result), ``iterations``, ``solve_time_s`` and ``message``.
Beside them, a planner's pipeline adds what it judged by: ``objective`` (c'Hc + w g), ``snap``,
``minsnap_objective`` and the penalty's value, ``tracking_cost_predicted`` (a learned model) or
``tracking_cost_true`` (the simulated flight, the exact planner); ``picked`` (accelerated PGD: the
iterate handed out); ``verify`` (the verification stage's verdict); ``bounds`` (min-snap's speed
bounds, where given).
"""

from __future__ import annotations

CORE_FIELDS = ("success", "fallback", "iterations", "solve_time_s", "message")


class PlanStatus(dict):
    """A plan's status (module doc)."""

    @classmethod
    def of(cls, success: bool, fallback: bool, iterations: int, solve_time_s: float, message: str = "",
           **fields) -> "PlanStatus":
        """The status with its five core fields as JSON types, then ``fields`` in the order given."""
        return cls(success=bool(success), fallback=bool(fallback), iterations=int(iterations),
                   solve_time_s=float(solve_time_s), message=str(message or ""), **fields)

    def core(self) -> "PlanStatus":
        """The five core fields only (min-snap's status in PLAN.json)."""
        return PlanStatus({k: self[k] for k in CORE_FIELDS})
