"""The OCP's column functions evaluated on four grid columns at once, with vector instructions.

The derivative code of the interval map is a few hundred thousand straight-line statements (the
Jacobian of its reverse derivative, the Lagrangian Hessian's blocks, is the largest): more machine
code than a core's caches hold, so a column at a time spends most of its time fetching the code
again, and a second thread hardly helps. Rewritten over GCC's vector types
(:func:`dragaware.sim.lanes.lane_source`), one pass over the code evaluates ``CHUNK`` columns. Each
function here becomes a CasADi external ``lanes_<name>`` with the inputs and outputs of
``f.map(CHUNK)``, and :func:`mapped_call` maps it over the grid's columns in chunks, the last one
padded with copies of the last column. The values are those of the column function, each lane
computing what the scalar code computes (to the compiler's contraction of multiply-adds).
"""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca

from ..sim import lanes
from ..sim.backends import compiled_path, generated_source
from ..sim.lanes import LANES, lane_source

CHUNK = LANES  # columns per call: one lane each
PART_STATEMENTS = 1000


def chunk_functions(functions: list[ca.Function], stem: str, cflags: list[str], key: str | None = None) -> list[ca.Function]:
    """Externals ``lanes_<name>`` evaluating each of the SX ``functions`` (dense or empty inputs and
    outputs of one column each) on ``CHUNK`` columns at once, compiled in one library ``stem`` with
    ``cflags``; RuntimeError where nothing compiles. ``key``: a text that determines the functions
    (by default their serialisation), which with this code determines the source, seconds to write."""
    key = "\0".join(f.serialize() for f in functions) if key is None else key
    key = "\0".join([key, Path(__file__).read_text(), Path(lanes.__file__).read_text()])
    path = compiled_path(lambda: chunk_source(functions), stem, cflags, key=key)
    return [ca.external("lanes_" + f.name(), str(path)) for f in functions]


def chunk_source(functions: list[ca.Function]) -> str:
    """C source of the externals of :func:`chunk_functions`: CasADi's preamble of the generated code,
    each function's lane form, and CasADi's external interface for it."""
    generated = generated_source(*functions)
    preamble = generated[:generated.find("static int casadi_f")]
    parts = [preamble, "#include <string.h>\n"]
    for i, f in enumerate(functions):
        entry = re.search(rf"int {re.escape(f.name())}\(const casadi_real\*\* arg, casadi_real\*\* res, "
                          r"casadi_int\* iw, casadi_real\* w, int mem\)\{\s*return (casadi_f\d+)\(", generated)
        if entry is None:
            raise ValueError(f"no entry point for {f.name()} in the generated code")
        parts.append(in_parts(lane_source(generated, entry[1], f"lanes_body{i}", prelude=i == 0), f"lanes_body{i}"))
        parts.append(_interface(f, f"lanes_body{i}"))
    return "\n".join(parts)


def in_parts(source: str, name: str, statements: int = PART_STATEMENTS) -> str:
    """The lane function ``name`` of ``source`` (:func:`~dragaware.sim.lanes.lane_source`'s output)
    with its variables in one array and its statements in functions of ``statements`` each, called
    in turn: the same operations in the same order. gcc's register allocation over one function of
    a few hundred thousand statements takes minutes; in parts, a fraction of that, and no slower to
    run (the code, not the data, is what the cores wait for)."""
    head = f"static int {name}(const casadi_real* const* arg, casadi_real* const* res) {{"
    start = source.find(head)
    end = source.find("\n  return 0;\n}", start)
    if start < 0 or end < 0:
        raise ValueError(f"no lane function {name} in the source")
    body = [re.sub(r"\ba(\d+)\b", lambda m: f"v_[{int(m[1])}]", line)
            for line in source[start + len(head):end].strip("\n").splitlines() if not line.startswith("  lane_v ")]
    count = 1 + max((int(i) for line in body for i in re.findall(r"v_\[(\d+)\]", line)), default=0)
    out = [source[:start]]
    calls = []
    for k in range(0, len(body), statements):
        part = f"{name}_part{k // statements}"
        out.append(f"static __attribute__((noinline)) void {part}(const casadi_real* const* arg, casadi_real* const* res, "
                   f"lane_v* restrict v_) {{")
        out.extend(body[k:k + statements])
        out.append("}")
        calls.append(f"  {part}(arg, res, v_);")
    out += [head, f"  lane_v v_[{count}];", *calls, "  return 0;", "}", ""]
    return "\n".join(out)


def _interface(f: ca.Function, body: str) -> str:
    """CasADi's external interface for ``lanes_<name>``: unpacks CHUNK columns into the lanes' layout
    (entry j of lane l at j * CHUNK + l), calls ``body``, packs its outputs back."""
    name = "lanes_" + f.name()
    for i in range(f.n_in()):
        if f.nnz_in(i) and not f.sparsity_in(i).is_dense():
            raise ValueError(f"{f.name()}: input {i} is neither dense nor empty")
    nnz_in = [f.nnz_in(i) for i in range(f.n_in())]
    nnz_out = [f.nnz_out(i) for i in range(f.n_out())]
    lines = []
    for kind, count, sparsity in (("in", f.n_in(), f.sparsity_in), ("out", f.n_out(), f.sparsity_out)):
        cases = []
        for i in range(count):
            compressed = ca.repmat(sparsity(i), 1, CHUNK).compress()
            lines.append(f"static const casadi_int {name}_sp_{kind}{i}[] = {{{', '.join(str(int(v)) for v in compressed)}}};")
            cases.append(f"case {i}: return {name}_sp_{kind}{i};")
        lines.append(f"CASADI_SYMBOL_EXPORT casadi_int {name}_n_{kind}(void) {{ return {count}; }}")
        lines.append(f"CASADI_SYMBOL_EXPORT const casadi_int* {name}_sparsity_{kind}(casadi_int i) {{\n"
                     f"  switch (i) {{ {' '.join(cases)} default: return 0; }}\n}}")
    # the Jacobian's sparsity (block k * n_in + i: output k by input i), which CasADi reads for
    # sparsity propagation: without it an external counts every output as depending on every input,
    # and the OCP's constraint Jacobian would couple the four columns of a call
    cases = []
    for k in range(f.n_out()):
        for i in range(f.n_in()):
            b = k * f.n_in() + i
            compressed = ca.diagcat(*[f.jac_sparsity(k, i)] * CHUNK).compress()
            lines.append(f"static const casadi_int {name}_sp_jac{b}[] = {{{', '.join(str(int(v)) for v in compressed)}}};")
            cases.append(f"case {b}: return {name}_sp_jac{b};")
    lines.append(f"CASADI_SYMBOL_EXPORT const casadi_int* jac_{name}_sparsity_out(casadi_int i) {{\n"
                 f"  switch (i) {{ {' '.join(cases)} default: return 0; }}\n}}")
    lines.append(f"CASADI_SYMBOL_EXPORT int {name}_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, "
                 f"casadi_int* sz_w) {{\n  *sz_arg = {f.n_in()}; *sz_res = {f.n_out()}; *sz_iw = 0; *sz_w = 0; return 0;\n}}")
    body_lines = [f"CASADI_SYMBOL_EXPORT int {name}(const casadi_real** arg, casadi_real** res, casadi_int* iw, "
                  "casadi_real* w, int mem) {"]
    for i, n in enumerate(nnz_in):
        body_lines.append(f"  casadi_real in{i}[{max(n, 1) * CHUNK}];")
        if n:
            body_lines.append(f"  for (int l = 0; l < {CHUNK}; ++l) for (int j = 0; j < {n}; ++j)\n"
                              f"    in{i}[j * {CHUNK} + l] = arg[{i}] ? arg[{i}][l * {n} + j] : 0;")
    for k, n in enumerate(nnz_out):
        body_lines.append(f"  casadi_real out{k}[{max(n, 1) * CHUNK}];")
    body_lines.append(f"  const casadi_real* a[{f.n_in()}] = {{{', '.join(f'in{i}' for i in range(f.n_in()))}}};")
    body_lines.append(f"  casadi_real* r[{f.n_out()}] = {{{', '.join(f'out{k}' for k in range(f.n_out()))}}};")
    body_lines.append(f"  {body}(a, r);")
    for k, n in enumerate(nnz_out):
        if n:
            body_lines.append(f"  if (res[{k}]) for (int l = 0; l < {CHUNK}; ++l) for (int j = 0; j < {n}; ++j)\n"
                              f"    res[{k}][l * {n} + j] = out{k}[j * {CHUNK} + l];")
    body_lines.append("  return 0;\n}")
    return "\n".join(lines + body_lines) + "\n"


def mapped_call(f: ca.Function, chunk: ca.Function | None, n: int, threads: int, inputs: list) -> list:
    """``f.map(n)`` called on ``inputs`` (each (rows, n) or empty), through its chunk external
    ``chunk`` over ceil(n / CHUNK) chunks on ``threads`` threads where there is one; the same outputs."""
    if chunk is None:
        return f.map(n, "thread", threads).call(inputs)
    calls = -(-n // CHUNK)
    pad = calls * CHUNK - n
    padded = []
    for i, x in enumerate(inputs):
        rows, cols = f.size1_in(i), f.size2_in(i)
        if f.nnz_in(i) == 0:
            padded.append(ca.MX(rows, cols * calls * CHUNK))
        else:
            padded.append(ca.horzcat(x, ca.repmat(x[:, -cols:], 1, pad)) if pad else x)
    outputs = chunk.map(calls, "thread", threads).call(padded)
    result = []
    for k, y in enumerate(outputs):
        pattern = ca.repmat(f.sparsity_out(k), 1, n)
        result.append(ca.sparsity_cast(y.nz[:pattern.nnz()], pattern) if pattern.nnz() else ca.MX(pattern))
    return result
