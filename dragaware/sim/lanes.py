"""CasADi's generated C of an SX function, rewritten to evaluate several inputs at once with vector
instructions: the closed-loop step for ``LANES`` flights in one call.

CasADi writes an SX function as straight-line scalar code, one operation per statement
(``a012=(a010*a011);``). :func:`lane_source` rewrites each statement over GCC's vector extensions
(``lane_v``, ``LANES`` doubles; clang reads them too), so one vector instruction does the operation
for every lane. Each lane computes exactly what the scalar code computes for it (a NaN is a NaN
in both, its payload bits aside): addition,
subtraction, multiplication, division and square root are correctly rounded lane by lane, branches
become masks with the scalar code's values (a comparison gives 1.0 or 0.0, ``c ? x : 0`` keeps x
wherever c is non-zero, NaN included), and so do fabs (the sign bit cleared), sign, fmin and fmax
(on x86-64: x where x < y, or x > y, or y is NaN, else y, the C library's choice there, signed
zeros and NaNs included, which the tests check; elsewhere lane by lane); the functions without a vector form here (sin, cos, atan2)
are called lane by lane, and any other assignment (a user's controller may use tanh, or a NaN
constant) is the scalar statement itself, run once per lane. This holds when the compiler does not fuse
a multiplication and an addition into one rounding, which it may do differently in the two forms:
the drivers are compiled without fused multiply-adds (:data:`~dragaware.sim.backends.DRIVER_CFLAGS`),
and the tests check the lanes against the scalar function and CasADi's evaluator bit for bit.

Data layout: input i of the lane function is ``nnz_i * LANES`` doubles, entry j of lane l at
``j * LANES + l``; outputs alike.
"""

from __future__ import annotations

import re

LANES = 4  # doubles per AVX2 register: the width the machines this runs on have

_V = r"(a\d+)"
_NUMBER = r"(-?[0-9.]+(?:e[-+]?\d+)?)"
_PRELUDE = """typedef double lane_v __attribute__((vector_size({bytes})));
typedef long long lane_m __attribute__((vector_size({bytes})));
#define LANES {lanes}
static inline lane_v lane_splat(double c) {{ lane_v r; for (int l = 0; l < LANES; ++l) r[l] = c; return r; }}
static inline lane_v lane_bool(lane_m m) {{ return (lane_v)(m & (lane_m)lane_splat(1.0)); }}
#define LANE_MAP1(name, f) static inline lane_v name(lane_v x) {{ \\
  lane_v r; for (int l = 0; l < LANES; ++l) r[l] = f(x[l]); return r; }}
#define LANE_MAP2(name, f) static inline lane_v name(lane_v x, lane_v y) {{ \\
  lane_v r; for (int l = 0; l < LANES; ++l) r[l] = f(x[l], y[l]); return r; }}
LANE_MAP1(lane_sin, sin) LANE_MAP1(lane_cos, cos)
LANE_MAP2(lane_atan2, atan2)
/* a loop the compiler makes one vector square root (correctly rounded either way) */
static inline lane_v lane_sqrt(lane_v x) {{ lane_v r; for (int l = 0; l < LANES; ++l) r[l] = __builtin_sqrt(x[l]); return r; }}
static inline lane_v lane_fabs(lane_v x) {{ return (lane_v)((lane_m)x & ~(lane_m)lane_splat(-0.0)); }}
static inline lane_v lane_sign(lane_v x) {{ lane_m neg = x < 0, pos = x > 0;
  return (lane_v)((neg & (lane_m)lane_splat(-1.0)) | (pos & (lane_m)lane_splat(1.0)) | (~(neg | pos) & (lane_m)x)); }}
#if defined(__x86_64__)  /* the C library's fmin / fmax there: y where x and y are equal (signed zeros) */
static inline lane_v lane_pick(lane_m keep, lane_v x, lane_v y) {{ return (lane_v)((keep & (lane_m)x) | (~keep & (lane_m)y)); }}
static inline lane_v lane_fmax(lane_v x, lane_v y) {{ return lane_pick((x > y) | (y != y), x, y); }}
static inline lane_v lane_fmin(lane_v x, lane_v y) {{ return lane_pick((x < y) | (y != y), x, y); }}
#else
LANE_MAP2(lane_fmax, casadi_fmax) LANE_MAP2(lane_fmin, casadi_fmin)
#endif
"""
_CALL1 = {"sqrt": "lane_sqrt", "sin": "lane_sin", "cos": "lane_cos", "casadi_sign": "lane_sign", "casadi_fabs": "lane_fabs"}
_CALL2 = {"atan2": "lane_atan2", "casadi_fmax": "lane_fmax", "casadi_fmin": "lane_fmin"}
_RULES = [  # (statement of CasADi's scalar code, its lane form)
    (rf"{_V}=arg\[(\d+)\]\? arg\[\d+\]\[(\d+)\] : 0;", lambda m, L: f"memcpy(&{m[1]}, arg[{m[2]}] + {int(m[3]) * L}, sizeof {m[1]});"),
    (rf"if \(res\[(\d+)\]!=0\) res\[\d+\]\[(\d+)\]={_V};", lambda m, L: f"memcpy(res[{m[1]}] + {int(m[2]) * L}, &{m[3]}, sizeof {m[3]});"),
    (rf"{_V}=\({_V}([-+*/]){_V}\);", lambda m, L: f"{m[1]}=({m[2]}{m[3]}{m[4]});"),
    (rf"{_V}=\({_NUMBER}\*{_V}\);", lambda m, L: f"{m[1]}=({m[2]}*{m[3]});"),
    (rf"{_V}=\(-{_V}\);", lambda m, L: f"{m[1]}=(-{m[2]});"),
    (rf"{_V}=casadi_sq\({_V}\);", lambda m, L: f"{m[1]}=({m[2]}*{m[2]});"),
    (rf"{_V}=\({_V}\?{_V}:0\);", lambda m, L: f"{m[1]}=(lane_v)((lane_m)({m[2]}!=0) & (lane_m){m[3]});"),
    (rf"{_V}=\({_V}(<|<=|==|!=){_V}\);", lambda m, L: f"{m[1]}=lane_bool({m[2]}{m[3]}{m[4]});"),
    (rf"{_V}=\(!{_V}\);", lambda m, L: f"{m[1]}=lane_bool({m[2]}==0);"),
    (rf"{_V}=\({_V}\|\|{_V}\);", lambda m, L: f"{m[1]}=lane_bool(({m[2]}!=0) | ({m[3]}!=0));"),
    (rf"{_V}=\({_V}&&{_V}\);", lambda m, L: f"{m[1]}=lane_bool(({m[2]}!=0) & ({m[3]}!=0));"),
    (rf"{_V}={_NUMBER};", lambda m, L: f"{m[1]}=lane_splat({m[2]});"),
    (rf"{_V}=({'|'.join(_CALL1)})\({_V}\);", lambda m, L: f"{m[1]}={_CALL1[m[2]]}({m[3]});"),
    (rf"{_V}=({'|'.join(_CALL2)})\({_V},{_V}\);", lambda m, L: f"{m[1]}={_CALL2[m[2]]}({m[3]},{m[4]});"),
]


def lane_source(generated: str, function: str, name: str, lanes: int = LANES, prelude: bool = True) -> str:
    """C source of ``int name(const double* const* arg, double* const* res)``: the scalar function
    ``function`` (CasADi's internal name, such as ``casadi_f0``) of the ``generated`` code over
    ``lanes`` inputs at once (module doc). Append it to the generated code; ValueError for a
    statement that is not one assignment (a call of another function, which SX steps do not make).
    ``prelude``: with the lane type and helpers (once per file, before the first lane function)."""
    start = generated.find(f"static int {function}(")
    body_start = generated.find("{", start) + 1
    end = generated.find("\n  return 0;\n}", body_start)
    if start < 0 or body_start <= 0 or end < 0:
        raise ValueError(f"the generated code has no whole function {function} (written only in part?)")
    out = [_PRELUDE.format(bytes=8 * lanes, lanes=lanes)] if prelude else []
    out.append(f"static int {name}(const casadi_real* const* arg, casadi_real* const* res) {{")
    for line in generated[body_start:end].strip("\n").splitlines():
        s = line.strip()
        if s.startswith("casadi_real "):
            out.append("  lane_v " + s[len("casadi_real "):])
            continue
        for pattern, form in _RULES:
            m = re.fullmatch(pattern, s)
            if m:
                out.append("  " + form(m, lanes))
                break
        else:
            if not re.fullmatch(rf"{_V}=[^;{{}}]*;", s):
                raise ValueError(f"no lane form for the generated statement {s!r}")
            # any other assignment (tanh, casadi_nan, ...): the scalar statement itself, lane by lane
            per_lane = re.sub(r"\b(a\d+)\b", r"\1[l]", s)
            out.append("  for (int l = 0; l < LANES; ++l) " + per_lane)
    out.append("  return 0;\n}\n")
    return "\n".join(out)
