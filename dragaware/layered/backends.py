"""Batched evaluation of a CasADi step function: generated C compiled with gcc, or CasADi's evaluator.

A backend evaluates ``f(in_0[b], ..., in_k[b]) -> (out_0[b], ...)`` for every row b of row-major
(B, n_i) float64 arrays. Two implementations of the same function:

* ``CompiledBatch``: CasADi generates C for one flight; a small C driver loops over the batch
  (OpenMP over the machine's cores) and the library is compiled once with ``gcc -O3`` and cached
  under ``$DRAGAWARE_CACHE`` (default ``~/.cache/dragaware``), keyed by a hash of the generated
  source, the compiler flags and the CPU. Compilation writes to a temporary name, then renames.
* ``EvaluatorBatch``: ``f.map(B)`` in CasADi's own virtual machine; needs no compiler.

``batch_backend(f, "auto")`` takes the compiled path where a compiler works and falls back to the
evaluator with a warning. The tests check both give the same numbers.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

BACKENDS = ("auto", "compiled", "casadi")
CFLAGS = ["-O3", "-march=native", "-fPIC", "-shared", "-fopenmp", "-fno-math-errno"]
_DRIVER_VERSION = "1"


def cache_dir() -> Path:
    """Folder for compiled step functions (``$DRAGAWARE_CACHE`` or ``~/.cache/dragaware``)."""
    return Path(os.environ.get("DRAGAWARE_CACHE", Path.home() / ".cache" / "dragaware"))


def default_threads() -> int:
    return max(1, int(os.environ.get("DRAGAWARE_THREADS", os.cpu_count() or 1)))


def _cpu_tag() -> str:
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = line
                break
    except OSError:
        pass
    return platform.machine() + hashlib.sha256(flags.encode()).hexdigest()[:12]


def _driver_source(f: ca.Function) -> str:
    n_in, n_out = f.n_in(), f.n_out()
    sizes_in = [f.nnz_in(i) for i in range(n_in)]
    sizes_out = [f.nnz_out(i) for i in range(n_out)]
    name = f.name()
    ins = ", ".join(f"const double* in{i}" for i in range(n_in))
    outs = ", ".join(f"double* out{i}" for i in range(n_out))
    set_args = "\n".join(f"      arg[{i}] = in{i} + b * {s};" for i, s in enumerate(sizes_in))
    set_res = "\n".join(f"      res[{i}] = out{i} + b * {s};" for i, s in enumerate(sizes_out))
    return f"""
/* dragaware batch driver {_DRIVER_VERSION}: evaluate {name} on every row of row-major arrays. */
int dragaware_batch(long long n, int threads, {ins}, {outs}) {{
  int failed = 0;
  #pragma omp parallel num_threads(threads) reduction(|:failed)
  {{
    const casadi_real* arg[{max(f.sz_arg(), 1)}];
    casadi_real* res[{max(f.sz_res(), 1)}];
    casadi_int iw[{max(f.sz_iw(), 1)}];
    casadi_real w[{max(f.sz_w(), 1)}];
    long long b;
    #pragma omp for schedule(static)
    for (b = 0; b < n; ++b) {{
{set_args}
{set_res}
      if ({name}(arg, res, iw, w, 0)) failed = 1;
    }}
  }}
  return failed;
}}
"""


def generated_source(f: ca.Function) -> str:
    """CasADi's C code for f (no header, double precision)."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("gen.c", {"with_header": False, "casadi_real": "double"})
        gen.add(f)
        gen.generate(tmp + os.sep)
        return (Path(tmp) / "gen.c").read_text()


def compile_library(source: str, stem: str) -> ctypes.CDLL:
    """Compile C source to a shared library in the cache (once per source, flags and CPU) and load it."""
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        raise RuntimeError("no C compiler found (set CC or install gcc)")
    key = hashlib.sha256("\0".join([source, " ".join(CFLAGS), _cpu_tag(), ca.__version__]).encode()).hexdigest()[:20]
    target = cache_dir() / f"{stem}_{key}.so"
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            src = Path(tmp) / f"{stem}.c"
            src.write_text(source)
            lib = Path(tmp) / f"{stem}.so"
            proc = subprocess.run([compiler, *CFLAGS, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"compiling {stem} failed: {proc.stderr.strip()[:2000]}")
            os.replace(lib, target)
    return ctypes.CDLL(str(target))


class CompiledBatch:
    """``f`` as generated C with a batch driver, compiled once and cached; see module doc."""

    def __init__(self, f: ca.Function, threads: int | None = None):
        self.f = f
        self.threads = threads or default_threads()
        self.sizes_in = [f.nnz_in(i) for i in range(f.n_in())]
        self.sizes_out = [f.nnz_out(i) for i in range(f.n_out())]
        lib = compile_library(generated_source(f) + _driver_source(f), f.name() + "_batch")
        fn = lib.dragaware_batch
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_longlong, ctypes.c_int] + [ctypes.c_void_p] * (len(self.sizes_in) + len(self.sizes_out))
        self._lib, self._fn = lib, fn

    def __call__(self, *inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        n = inputs[0].shape[0]
        args = [np.ascontiguousarray(a, dtype=np.float64).reshape(n, s) for a, s in zip(inputs, self.sizes_in)]
        outs = [np.empty((n, s)) for s in self.sizes_out]
        status = self._fn(n, self.threads, *[a.ctypes.data for a in args], *[o.ctypes.data for o in outs])
        if status:
            raise RuntimeError(f"{self.f.name()} failed in compiled code")
        return tuple(outs)


class EvaluatorBatch:
    """``f`` mapped over the batch in CasADi's evaluator (no compiler needed)."""

    def __init__(self, f: ca.Function):
        self.f = f
        self.sizes_in = [f.nnz_in(i) for i in range(f.n_in())]
        self._maps: dict[int, ca.Function] = {}

    def __call__(self, *inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        n = inputs[0].shape[0]
        fmap = self._maps.get(n)
        if fmap is None:
            fmap = self._maps[n] = self.f.map(n)
        args = [np.asarray(a, dtype=np.float64).reshape(n, s).T for a, s in zip(inputs, self.sizes_in)]
        res = fmap(*args)
        res = res if isinstance(res, (tuple, list)) else (res,)
        return tuple(np.array(r).T.copy() for r in res)


def batch_backend(f: ca.Function, backend: str = "auto", threads: int | None = None):
    """A batched evaluator of f: ``compiled``, ``casadi`` or ``auto`` (compiled, else the evaluator)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    if backend == "casadi":
        return EvaluatorBatch(f)
    try:
        return CompiledBatch(f, threads)
    except (RuntimeError, OSError) as exc:
        if backend == "compiled":
            raise
        warnings.warn(f"falling back to CasADi's evaluator: {exc}", RuntimeWarning, stacklevel=2)
        return EvaluatorBatch(f)
