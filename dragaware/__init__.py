"""dragaware: drag-aware quadrotor trajectory planning (Zhang, Srikanthan, Folk, Kumar, Matni, L4DC 2024).

    import dragaware as da
    plan = da.plan([[0, 0, 0], [1, 2, 0.5], [2, 0, 1]], planner="minsnap")
    run = da.simulate(plan, controller="se3")
    run.position_error, run.cost(0.1), run.crashed
"""

from .api import Plan, Rollout, plan, plan_batch, simulate
from .control import NMPC, SE3, Controller, NMPCWeights, SE3Drag, SE3Gains
from .errors import InputError
from .sim.closed_loop import ClosedLoop
from .uncertainty import UNCERTAINTY_SETS, Perturbation, UncertaintySet
from .vehicle import CRAZYFLIE_PAPER, HUMMINGBIRD, Vehicle, get_vehicle

__version__ = "0.1.0"
__all__ = ["Dataset", "TrackingCostModel", "bundled_model", "Plan", "Rollout", "plan", "plan_batch", "simulate", "InputError", "Vehicle",
           "get_vehicle", "CRAZYFLIE_PAPER", "HUMMINGBIRD", "ClosedLoop", "Controller", "SE3", "SE3Drag", "SE3Gains",
           "NMPC", "NMPCWeights", "Perturbation", "UncertaintySet", "UNCERTAINTY_SETS", "solve_full", "solve_relaxed",
           "rho_sweep", "OCPSolution"]
_OCP = {"solve_full": "full", "solve_relaxed": "relaxed", "rho_sweep": "relaxed", "OCPSolution": "solution"}


def __getattr__(name):  # the learning parts load only when asked for
    if name == "Dataset":
        from .learned.dataset import Dataset

        return Dataset
    if name == "TrackingCostModel":
        from .learned.model import TrackingCostModel

        return TrackingCostModel
    if name in _OCP:  # the OCPs (dragaware.ocp): the full one, its relaxations, a sweep over rho, a solution
        import importlib

        return getattr(importlib.import_module(f".ocp.{_OCP[name]}", __name__), name)
    raise AttributeError(f"module 'dragaware' has no attribute {name!r}")


def bundled_model(rho_bar: float = 0.0, recipe: str = "planner-aware"):
    """Path of a model shipped with the package for rho_bar in (0, 0.1, 0.5, 1), trained by ``make
    models``: ``recipe`` ``planner-aware`` (ours, the default), ``paper`` (the paper's recipe) or
    ``paper-code`` (the paper's recipe as its code has it: ``reproduce --profile code``); or
    ``robust`` (rho_bar 0 only: labels flown on the ``crazyflie`` uncertainty set's vehicles); see
    :mod:`dragaware.learned.bundle`."""
    from .learned.bundle import RECIPES, bundled_dir, model_dirname

    if recipe not in RECIPES:
        raise InputError(f"unknown model recipe {recipe!r}; use one of {', '.join(RECIPES)}")
    from .errors import finite_real

    rho_bar = finite_real(rho_bar, "rho_bar (bundled: 0, 0.1, 0.5, 1)")
    path = bundled_dir(recipe) / model_dirname(rho_bar)
    if not (path / "model.json").exists():
        if recipe == "robust":
            raise InputError(f"no bundled robust model for rho_bar = {rho_bar:g} (bundled: 0; rebuild with "
                             "python -m dragaware.learned.bundle --recipe robust)")
        if rho_bar in (0.0, 0.1, 0.5, 1.0):
            raise InputError(f"the bundled {recipe} model for rho_bar = {rho_bar:g} is missing (make models rebuilds it)")
        raise InputError(f"no bundled {recipe} model for rho_bar = {rho_bar:g}: the bundled ones are for 0, 0.1, 0.5 and 1 "
                         f"(for another, train one: dragaware train DATASET --rho-bar {rho_bar:g} --out DIR)")
    return path
