"""A map of a small function over the grid's columns whose derivatives are made of its own per-column
Jacobians.

The OCP evaluates two small functions at every grid column (the interval map and the grid point's
acceleration and yaw, .compiled) as a CasADi ``map``. IPOPT's constraint Jacobian and Lagrangian
Hessian are then derived by CasADi's graph AD, which pushes every colour of the sparse Jacobian
through the map as one forward direction, and one call of the column function's ``fwd1_`` per
direction and column: many times the cost of its Jacobian (figures in benchmarks/README.md). Here
the map's Jacobian is a block-diagonal matrix whose nonzeros are, in the same order, the per-column
Jacobian blocks side by side, so it is one call of the column Jacobian's map, its nonzeros cast to
the block-diagonal pattern; forward directions multiply it (``enable_forward`` off sends CasADi
that way). The reverse derivative is the map of the column function's own ``adj1_``, and its
Jacobian (the Hessian's blocks) is the cast map of ``jac_adj1_`` in the same way. The values are
the same derivatives, summed in another order. CasADi asks for reverse derivatives one direction at
a time (``max_num_dir``), each the cached ``adj1_``: a reverse sweep of several directions would
otherwise differentiate the map's own graph, which a lane form (.lanemap) cannot be.
"""

from __future__ import annotations

import casadi as ca

from .lanemap import mapped_call

# CasADi derives forward directions from the Jacobian instead of by its own sweeps, and reverse ones
# from adj1_, one at a time (module doc)
_FROM_JACOBIAN = {"enable_forward": False, "enable_fd": False, "max_num_dir": 1}


def block_map(columns: dict, n: int, threads: int, name: str, chunks: dict | None = None) -> ca.Function:
    """A column function mapped over ``n`` columns on ``threads`` threads, named ``name``, with the
    derivatives of the module doc. ``columns``: the function and the derivatives the map takes
    (:func:`.compiled.column_functions`); every input is mapped (none is shared by the columns).
    ``chunks``: their lane forms by the same keys (:func:`.compiled.map_parts`), which evaluate the
    columns four at a time; else the functions' own maps."""
    chunks = chunks or {}
    jac_adj = _block_jacobian(columns["jac_adj"], chunks.get("jac_adj"), n, threads, "adj1_" + name)
    reverse = _mapped(columns["adj"], chunks.get("adj"), n, threads, "adj1_" + name,
                      dict(_FROM_JACOBIAN, enable_reverse=False, custom_jacobian=jac_adj))
    jac = _block_jacobian(columns["jac"], chunks.get("jac"), n, threads, name)
    return _mapped(columns["f"], chunks.get("f"), n, threads, name, dict(_FROM_JACOBIAN, custom_jacobian=jac,
                                                                         cache={"adj1_" + name: reverse}))


def _mapped(f: ca.Function, chunk, n: int, threads: int, name: str, options: dict) -> ca.Function:
    """An MX function ``name`` calling ``f.map(n)`` (through its lane form ``chunk`` where there is
    one), with its inputs' and outputs' names."""
    inputs = [ca.MX.sym(f.name_in(i), f.size1_in(i), f.size2_in(i) * n) for i in range(f.n_in())]
    outputs = mapped_call(f, chunk, n, threads, inputs)
    return ca.Function(name, inputs, outputs, f.name_in(), f.name_out(), options)


def _block_jacobian(jac: ca.Function, chunk, n: int, threads: int, name: str) -> ca.Function:
    """``jac_<name>``: the map's Jacobian blocks, each the column blocks' nonzeros on a block diagonal;
    ``jac`` is the column function's Jacobian, ``chunk`` its lane form or None."""
    inputs = [ca.MX.sym(jac.name_in(i), jac.size1_in(i), jac.size2_in(i) * n) for i in range(jac.n_in())]
    blocks = mapped_call(jac, chunk, n, threads, inputs)
    outputs = []
    for k, block in enumerate(blocks):
        pattern = ca.diagcat(*[jac.sparsity_out(k)] * n)
        outputs.append(ca.sparsity_cast(block, pattern) if pattern.nnz() else ca.MX(pattern))
    return ca.Function("jac_" + name, inputs, outputs, jac.name_in(), jac.name_out())
