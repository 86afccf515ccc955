"""dragaware: drag-aware quadrotor trajectory planning (Zhang, Srikanthan, Folk, Kumar, Matni, L4DC 2024).

    import dragaware as da
    plan = da.plan([[0, 0, 0], [1, 2, 0.5], [2, 0, 1]], planner="minsnap")
    run = da.simulate(plan, controller="se3")
    run.position_error, run.cost(0.1), run.crashed
"""

from .api import Plan, Rollout, plan, simulate
from .errors import InputError
from .vehicle import CRAZYFLIE_PAPER, HUMMINGBIRD, Vehicle, get_vehicle

__version__ = "0.1.0"
__all__ = ["Dataset", "Plan", "Rollout", "plan", "simulate", "InputError", "Vehicle", "get_vehicle", "CRAZYFLIE_PAPER", "HUMMINGBIRD"]


def __getattr__(name):  # Dataset lives in learned/, imported only when asked for
    if name == "Dataset":
        from .learned.dataset import Dataset

        return Dataset
    raise AttributeError(f"module 'dragaware' has no attribute {name!r}")
