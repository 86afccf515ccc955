"""The OCP's lane forms (dragaware/ocp/lanemap.py) compute what the column functions compute, with the
same sparsity, and the maps built on them give IPOPT the same derivatives."""

import casadi as ca
import numpy as np
import pytest
from conftest import random_states

from dragaware.ocp.blockmap import block_map
from dragaware.ocp.compiled import interval_parts, point_parts
from dragaware.ocp.lanemap import CHUNK, in_parts, mapped_call
from dragaware.vehicle import CRAZYFLIE_PAPER


def _inputs(f, n, rng):
    """Numeric inputs for ``f.map(n)``: states, rotor speeds and interval lengths where ``f`` takes
    them, random weights elsewhere."""
    args = []
    for i in range(f.n_in()):
        shape = (f.size1_in(i), f.size2_in(i) * n)
        name = f.name_in(i)
        if name == "x":
            args.append(random_states(rng, n))
        elif name == "eta_cmd":
            args.append(CRAZYFLIE_PAPER.hover_rotor_speed * rng.uniform(0.7, 1.3, shape))
        elif name == "h":
            args.append(np.full(shape, 0.0098))
        else:
            args.append(rng.normal(size=shape))
    return args


@pytest.fixture(scope="module", params=["point", "step"])
def parts(request):
    return point_parts(CRAZYFLIE_PAPER, True) if request.param == "point" else interval_parts(CRAZYFLIE_PAPER, 2, True)


@pytest.mark.parametrize("n", [CHUNK, 7])
def test_lane_maps_equal_the_column_maps_with_their_sparsity(parts, n):
    columns, forms = parts
    rng = np.random.default_rng(11)
    for key, g in columns.items():
        chunk = forms[key]
        assert all(chunk.jac_sparsity(k, i) == g.map(CHUNK).jac_sparsity(k, i)
                   for k in range(g.n_out()) for i in range(g.n_in()))
        syms = [ca.MX.sym(g.name_in(i), g.size1_in(i), g.size2_in(i) * n) for i in range(g.n_in())]
        reference = ca.Function("reference", syms, g.map(n).call(syms))
        laned = ca.Function("laned", syms, mapped_call(g, chunk, n, 2, syms))
        args = _inputs(g, n, rng)
        for want, got in zip(reference.call(args), laned.call(args)):
            assert got.sparsity() == want.sparsity()
            w, v = np.array(want), np.array(got)
            assert np.allclose(v, w, rtol=1e-13, atol=1e-13 * max(1.0, np.abs(w).max())), key


def test_a_map_on_lanes_gives_the_same_jacobian_and_hessian(parts):
    columns, forms = parts
    f, n = columns["f"], 6
    rng = np.random.default_rng(12)
    args = _inputs(f, n, rng)
    syms = [ca.MX.sym(f.name_in(i), f.size1_in(i), f.size2_in(i) * n) for i in range(f.n_in())]
    w = ca.vertcat(*[ca.vec(s) for s in syms])
    results = []
    for chunks in (None, forms):
        out = ca.vertcat(*[ca.vec(y) for y in block_map(columns, n, 2, "test_map", chunks).call(syms)])
        lam = ca.DM(np.random.default_rng(13).normal(size=out.shape))
        g = ca.Function("g", syms, [out, ca.jacobian(out, w), ca.hessian(ca.dot(lam, out), w)[0]])
        results.append(g.call(args))
    for plain, laned in zip(*results):
        assert laned.sparsity() == plain.sparsity()
        p = np.array(plain)
        assert np.allclose(np.array(laned), p, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(p).max()))


def test_in_parts_keeps_every_statement_in_order():
    source = ("static int body(const casadi_real* const* arg, casadi_real* const* res) {\n"
              "  lane_v a00, a01;\n  lane_v a2;\n" + "".join(f"  a01=(a00+a{k % 3:02d});\n" for k in range(7))
              + "  return 0;\n}\n")
    split = in_parts(source, "body", statements=3)
    assert split.count("static __attribute__((noinline)) void body_part") == 3
    assert "lane_v v_[3];" in split and " a0" not in split
    assert [line for line in split.splitlines() if "=(v_" in line] == [
        f"  v_[1]=(v_[0]+v_[{k % 3}]);" for k in range(7)]
