"""Ways to run a CasADi function fast: its generated C compiled with gcc, or CasADi's evaluator.

* :func:`compile_library`: C source (CasADi's generated code plus a driver) compiled once with
  ``gcc -O3 -fopenmp`` and cached under ``$DRAGAWARE_CACHE`` (default ``~/.cache/dragaware``), keyed
  by a hash of the source, the compiler flags, the CPU and CasADi's version. Compilation writes to
  a temporary name, then renames, so concurrent processes never load a half-written library.
* :class:`EvaluatorBatch`: ``f.map(B)`` in CasADi's own virtual machine; needs no compiler.
* :func:`single_threaded_blas`: the same bits from IPOPT in every process.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

BACKENDS = ("auto", "compiled", "casadi")
CFLAGS = ["-O3", "-march=native", "-fPIC", "-shared", "-fopenmp", "-fno-math-errno"]
# the simulator's drivers: no fused multiply-add, so that a step's lane form computes what its
# scalar form and CasADi's evaluator do, bit for bit (dragaware/sim/lanes.py), on CPUs with FMA and
# without. -ffp-contract=off alone is not enough: GCC 12.2's SLP vectoriser still fused products and
# sums in the adjoint step where the CPU has FMA, so on x86-64 the instructions are switched off too,
# and so is AVX-512, whose vectorised scalar code differed from the lanes in the last bits on a Xeon
# with it (the lanes are four doubles wide, AVX2's width).
_X86 = platform.machine().lower() in ("x86_64", "amd64")
DRIVER_CFLAGS = CFLAGS + ["-ffp-contract=off"] + (["-mno-fma", "-mno-avx512f"] if _X86 else [])
_DRIVER_VERSION = "1"
# C sources above this size take long enough to compile (the OCP's derivatives: about 6 MB, 100 s;
# a flight function's drivers: 15 s) that a line on stderr says what the wait is
ANNOUNCE_SOURCE_BYTES = 200_000


def cache_dir() -> Path:
    """Folder for compiled step functions (``$DRAGAWARE_CACHE`` or ``~/.cache/dragaware``)."""
    return Path(os.environ.get("DRAGAWARE_CACHE", Path.home() / ".cache" / "dragaware"))


MAX_THREADS = 1024


def default_threads() -> int:
    """Threads of the compiled drivers: ``$DRAGAWARE_THREADS``, else the CPUs this process may run on
    (its affinity mask, which taskset and container limits narrow), read at every call."""
    given = os.environ.get("DRAGAWARE_THREADS")
    if given is not None:
        if not (given.strip().isascii() and given.strip().isdigit() and 1 <= int(given) <= MAX_THREADS):
            from ..errors import InputError

            raise InputError(f"DRAGAWARE_THREADS must be an integer from 1 to {MAX_THREADS}, got {given!r}")
        return int(given)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity masks on this platform
        return max(1, os.cpu_count() or 1)


def driver_threads(requested: int | None, n_flights: int) -> int:
    """Threads for one driver call: the requested number (default :func:`default_threads`), never
    more than there are flights (an idle OpenMP thread spins on a core another process could use)."""
    return max(1, min(requested or default_threads(), n_flights))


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


def generated_source(*functions: ca.Function) -> str:
    """CasADi's C code for the functions (no header, double precision), in one file."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("gen.c", {"with_header": False, "casadi_real": "double"})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        return (Path(tmp) / "gen.c").read_text()


def compiled_path(source, stem: str, cflags: list[str] | None = None, key: str | None = None) -> Path:
    """Compile C source to a shared library in the cache (once per source, flags and CPU); its path.

    ``source``: the C text, or a function returning it, called only when there is something to
    compile; ``key``: a text that determines the source, hashed in its place (for a source that
    takes seconds to write, such as the OCP's lane forms).

    Beside each library its size and sha256 (``.so.sha256``), written after it: a library that does
    not match them (truncated, emptied, half-copied) is compiled again, never loaded (a truncated
    library kills the process with SIGBUS when loaded). A cache folder that cannot be written
    (read-only, or a file in its place) is replaced, with one warning, by a folder of this process's
    own, removed when it ends."""
    cflags = CFLAGS if cflags is None else cflags
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        raise RuntimeError("no C compiler found (set CC or install gcc)")
    if key is None:
        source = source() if callable(source) else source
        key = source
    digest = hashlib.sha256("\0".join([key, " ".join(cflags), _cpu_tag(), ca.__version__]).encode()).hexdigest()[:20]
    folder = _usable_cache()
    target = folder / f"{stem}_{digest}.so"
    if _intact(target):
        return target
    source = source() if callable(source) else source
    long_wait = len(source) > ANNOUNCE_SOURCE_BYTES
    if long_wait or not _ANNOUNCED:
        _ANNOUNCED.append(stem)
        wait = "a wait of up to a few minutes" if long_wait else "a second or two per vehicle and controller"
        _say(f"dragaware: compiling {stem} for this machine, once ({wait}; kept in {folder})")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src = Path(tmp) / f"{stem}.c"
        src.write_text(source)
        lib = Path(tmp) / f"{stem}.so"
        try:
            proc = subprocess.run([compiler, *cflags, str(src), "-o", str(lib), "-lm"], capture_output=True, text=True,
                                  errors="replace")
        except OSError as exc:
            raise RuntimeError(f"compiling {stem} failed: {exc.strerror or exc}") from None
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {stem} failed: {_first_error(proc.stderr)}")
        data = lib.read_bytes()
        stamp = Path(tmp) / "stamp"
        stamp.write_text(f"{len(data)} {hashlib.sha256(data).hexdigest()}\n")
        os.replace(lib, target)
        os.replace(stamp, _stamp(target))  # after the library: a stamp always describes a whole file
    if long_wait:
        _say(f"dragaware: compiled {stem} in {time.perf_counter() - t0:.0f} s")
    return target


_ANNOUNCED: list[str] = []  # what this process has said it compiles (the first compile, and every long one, say so)


def _say(line: str) -> None:
    """A progress line on stderr where a person watches it (a terminal, or ``DRAGAWARE_PROGRESS=1``);
    nothing where stderr is captured or cannot be written."""
    import sys

    try:
        if not (os.environ.get("DRAGAWARE_PROGRESS") == "1" or sys.stderr.isatty()):
            return
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    except (OSError, ValueError, AttributeError):
        pass


def _stamp(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _intact(library: Path) -> bool:
    """Whether ``library`` is a regular file of the size and sha256 its stamp records."""
    try:
        size, digest = _stamp(library).read_text().split()
        if not library.is_file() or library.stat().st_size != int(size):
            return False
        return hashlib.sha256(library.read_bytes()).hexdigest() == digest
    except (OSError, ValueError):
        return False


_PRIVATE_CACHE: list[Path] = []


def _usable_cache() -> Path:
    """:func:`cache_dir` if it is, or can be made as, a writable folder; else (with one warning) a
    temporary folder of this process's own."""
    import atexit
    import warnings

    folder = cache_dir()
    try:
        if os.path.lexists(folder) and not folder.is_dir():
            raise NotADirectoryError(0, "it is not a folder")
        folder.mkdir(parents=True, exist_ok=True)
        if folder.is_dir() and os.access(folder, os.W_OK | os.X_OK):
            return folder
        problem = "it is not writable"
    except OSError as exc:
        problem = exc.strerror or str(exc)
    if not _PRIVATE_CACHE:
        _PRIVATE_CACHE.append(Path(tempfile.mkdtemp(prefix="dragaware-cache-")))
        atexit.register(shutil.rmtree, _PRIVATE_CACHE[0], True)
        warnings.warn(f"the compile cache {str(folder)!r} cannot be used ({problem}); compiling into a temporary "
                      "folder for this process only (set DRAGAWARE_CACHE to a writable folder)", RuntimeWarning, stacklevel=3)
    return _PRIVATE_CACHE[0]


def _first_error(stderr: str) -> str:
    """The compiler's first line that says what went wrong (its full output can run to pages)."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    for line in lines:
        if "error" in line.lower() or "fatal" in line.lower():
            return line[:300]
    return (lines[0][:300] if lines else "no message")


def compile_library(source: str, stem: str) -> ctypes.CDLL:
    """:func:`compiled_path` with the drivers' flags (:data:`DRIVER_CFLAGS`), loaded with ctypes."""
    return ctypes.CDLL(str(compiled_path(source, stem, DRIVER_CFLAGS)))


def compile_driver(functions, driver: str, symbol: str, argtypes: list, defines: dict, lanes: tuple = ()):
    """A C driver of this package (``driver``, a file beside this module) over CasADi functions,
    compiled and cached: the functions' generated C, the ``defines`` and the work sizes SZ_ARG,
    SZ_RES, SZ_IW, SZ_W (the largest of the functions') as #defines, the shared crash rule
    (``crash_rule.c``), then the driver. ``lanes``: names for the lane forms of the first functions,
    in order (``("STEP_LANES",)``: the first function's as ``STEP_LANES(arg, res)``;
    :mod:`dragaware.sim.lanes`). Returns (library, its entry point ``symbol`` with ``argtypes`` and
    an int result); keep the library while the entry point is in use."""
    from .closed_loop import UNFLOWN_SAMPLE_COST
    from .lanes import lane_source

    sizes = {"UNFLOWN_SAMPLE_COST": repr(float(UNFLOWN_SAMPLE_COST)), "SZ_ARG": max(f.sz_arg() for f in functions), "SZ_RES": max(f.sz_res() for f in functions),
             "SZ_IW": max(f.sz_iw() for f in functions), "SZ_W": max(f.sz_w() for f in functions)}
    here = resources.files(__package__)
    generated = generated_source(*functions)
    if lanes:
        try:
            generated = "#include <string.h>\n" + generated + "".join(
                lane_source(generated, f"casadi_f{i}", name, prelude=i == 0) for i, name in enumerate(lanes))
        except ValueError as exc:  # as a compiler's failure: the callers fall back where they can
            raise RuntimeError(f"compiling {Path(driver).stem} failed: {exc}") from None
    source = (generated + "".join(f"#define {k} {v}\n" for k, v in {**defines, **sizes}.items())
              + here.joinpath("crash_rule.c").read_text() + here.joinpath(driver).read_text())
    library = compile_library(source, Path(driver).stem.removesuffix("_driver"))
    fn = getattr(library, symbol)
    fn.restype = ctypes.c_int
    fn.argtypes = argtypes
    return library, fn


@functools.cache
def single_threaded_blas() -> None:
    """Run CasADi's own OpenBLAS (under IPOPT's MUMPS) on one thread; called (once per process) by
    every IPOPT solve of the package, not on import. Its default is one thread per core, and a
    different thread count changes MUMPS's sums in the last bits (between a local run and a Dask
    worker, which sets one BLAS thread: benchmarks/README.md). One thread in every process gives every
    machine and worker the same bits; the KKT systems solved here are too small to gain from more."""
    lib = Path(ca.__file__).parent / "libcasadi-tp-openblas.so.0"
    if lib.exists():
        try:
            ctypes.CDLL(str(lib)).openblas_set_num_threads(1)
        except (OSError, AttributeError):  # another CasADi build: leave its BLAS as it is
            pass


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
