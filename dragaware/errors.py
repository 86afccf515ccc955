"""The one exception type for bad input: the CLI prints it as a single ``error:`` line (exit 2); and
the tests of a number given at the boundary that every check shares."""

import numpy as np


class InputError(ValueError):
    """Input that cannot be used: unreadable or malformed files, non-finite numbers, wrong shapes."""


def is_number(v) -> bool:
    """A real number (Python or NumPy int or float), not a bool, string or complex number."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def is_seed(v) -> bool:
    """A non-negative integer (Python or NumPy), not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) and v >= 0


def finite_real(v, what: str, positive: bool = False) -> float:
    """``v`` as a float if it is a real number (:func:`is_number`) that is finite in float64 (and
    positive where asked); else one InputError naming ``what``."""
    if not is_number(v):
        raise InputError(f"{what} must be a real number, got {type(v).__name__}")
    try:
        f = float(v)
    except OverflowError:  # a Python int beyond float64's range
        raise InputError(f"{what} is too large for float64") from None
    if not np.isfinite(f):
        raise InputError(f"{what} must be finite, got {f}")
    if positive and not f > 0:
        raise InputError(f"{what} must be positive, got {f:g}")
    return f
