"""The OCP's symbolic pieces as C, compiled once per machine together with their derivatives.

IPOPT's exact Hessian and the constraint Jacobian of the multiple-shooting problem are made of the
first and second derivatives of two small functions repeated along the grid: the interval map
F(x, eta_cmd, h) and the map from a grid state to its acceleration and yaw (the lifted objective
variables). Evaluated in CasADi's virtual machine they took most of an iteration's time. Here each
function, its reverse and forward derivative, its Jacobian and the Jacobian of its reverse
derivative are generated as C in one file, compiled with gcc and cached like the simulator
(:func:`dragaware.sim.backends.compiled_path`), and loaded as a CasADi ``external``, which finds
those derivatives by their names (``adj1_``, ``fwd1_``, ``jac_``, ``jac_adj1_``). Same values and
derivatives as the SX functions to rounding (tested). The OCP's grid maps call the lane forms of
the same functions instead (:func:`map_parts`, .lanemap: four columns per pass), where they
compile; these externals serve one column at a time.
"""

from __future__ import annotations

import functools
import warnings

import casadi as ca

from .. import dynamics
from ..sim.backends import compiled_path, generated_source
from ..vehicle import Vehicle
from .lanemap import chunk_functions
from .objective import acceleration_function, yaw_function

# -O1: the derivative code of F is about 6 MB of straight-line C; -O1 compiles it in about half a
# minute (once per machine), -O3 takes several times longer
CFLAGS = ["-O1", "-march=native", "-fPIC", "-shared", "-fno-math-errno"]
COMPILED = ("auto", True, False)


def with_derivatives(f: ca.Function, compiled="auto") -> ca.Function:
    """``f`` as a compiled external with the derivatives above. compiled: ``True`` (compile or raise),
    ``False`` (``f`` itself, CasADi's evaluator) or ``"auto"`` (compile; ``f``, with a warning, when
    there is no working compiler)."""
    def build():
        adj = f.reverse(1)
        path = compiled_path(generated_source(f, adj, f.forward(1), f.jacobian(), adj.jacobian()), f.name(), CFLAGS)
        return ca.external(f.name(), str(path))

    return _compiled_or(compiled, build, f, f"{f.name()} not compiled ({{err}}); using CasADi's evaluator, several times slower")


def column_functions(f: ca.Function) -> dict:
    """What the OCP's grid maps take of a column function ``f`` (.blockmap): ``f``, its Jacobian
    ``jac``, its reverse derivative ``adj`` and that one's Jacobian ``jac_adj``."""
    adj = f.reverse(1)
    return {"f": f, "jac": f.jacobian(), "adj": adj, "jac_adj": adj.jacobian()}


def map_parts(f: ca.Function, compiled="auto") -> tuple[dict, dict | None]:
    """(columns, lane forms) of the SX function ``f`` for the OCP's grid maps: its
    :func:`column_functions` and their lane forms (.lanemap) by the same keys; for
    ``compiled=False``, or, with a warning, where ``"auto"`` finds no working compiler, the column
    functions of :func:`with_derivatives` and no lane forms."""
    def build():
        columns = column_functions(f)
        # f determines its derivatives: its serialisation keys the library
        chunks = chunk_functions(list(columns.values()), f.name() + "_lanes", CFLAGS, key=f.serialize())
        return columns, dict(zip(columns, chunks))

    parts = _compiled_or(compiled, build, None,
                         f"{f.name()}'s lane forms not compiled ({{err}}); the OCP's maps call it a column at a time")
    return parts if parts is not None else (column_functions(with_derivatives(f, compiled)), None)


def _compiled_or(compiled, build, fallback, warning: str):
    """``build()`` for ``compiled`` True or ``"auto"``; ``fallback`` for False, and for ``"auto"`` with
    ``warning`` (its ``{err}`` the reason) where ``build`` finds no working compiler (RuntimeError)."""
    if compiled not in COMPILED:
        raise ValueError(f"compiled must be one of {COMPILED}")
    if compiled is False:
        return fallback
    try:
        return build()
    except RuntimeError as err:
        if compiled is True:
            raise
        warnings.warn(warning.format(err=err), RuntimeWarning, stacklevel=3)
        return fallback


def step_with_length(vehicle: Vehicle, substeps: int) -> ca.Function:
    """``ocp_step(x[17], eta_cmd[4], h) -> x_next[17]``: the simulator's integrator
    (:func:`dragaware.dynamics.integrate_held_command`, clipping left out) over an interval of h s."""
    x, u, h = ca.SX.sym("x", dynamics.N_STATE), ca.SX.sym("eta_cmd", 4), ca.SX.sym("h")
    x_next = dynamics.integrate_held_command(vehicle, x, u, h, substeps, clip=False)
    return ca.Function("ocp_step", [x, u, h], [x_next], ["x", "eta_cmd", "h"], ["x_next"])


def point_function(vehicle: Vehicle) -> ca.Function:
    """``ocp_point(x[17]) -> (a[3], yaw)``: acceleration (m/s^2) and Hopf yaw (rad) at a grid state."""
    x = ca.SX.sym("x", dynamics.N_STATE)
    return ca.Function("ocp_point", [x], [acceleration_function(vehicle)(x), yaw_function()(x)], ["x"], ["a", "yaw"])


@functools.lru_cache(maxsize=8)
def interval_step(vehicle: Vehicle, substeps: int, compiled="auto") -> ca.Function:
    """F for ``vehicle`` with ``substeps`` RK4 sub-steps, compiled (see :func:`with_derivatives`)."""
    return with_derivatives(step_with_length(vehicle, substeps), compiled)


@functools.lru_cache(maxsize=8)
def interval_parts(vehicle: Vehicle, substeps: int, compiled="auto") -> tuple[dict, dict | None]:
    """:func:`map_parts` of F for ``vehicle`` with ``substeps`` RK4 sub-steps (kept, so that every
    solve's maps reuse the same column functions)."""
    return map_parts(step_with_length(vehicle, substeps), compiled)


@functools.lru_cache(maxsize=8)
def point_parts(vehicle: Vehicle, compiled="auto") -> tuple[dict, dict | None]:
    """:func:`map_parts` of :func:`point_function` for ``vehicle``."""
    return map_parts(point_function(vehicle), compiled)


@functools.lru_cache(maxsize=8)
def grid_point(vehicle: Vehicle, compiled="auto") -> ca.Function:
    """:func:`point_function` for ``vehicle``, compiled (see :func:`with_derivatives`)."""
    return with_derivatives(point_function(vehicle), compiled)
