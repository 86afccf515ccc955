"""The one exception type for bad input: the CLI prints it as a single ``error:`` line (exit 2); and
the tests of a number given at the boundary that every check shares."""

import numpy as np


class InputError(ValueError):
    """Input that cannot be used: unreadable or malformed files, non-finite numbers, wrong shapes."""


def is_number(v) -> bool:
    """A real number (Python or NumPy int or float), not a bool, string or complex number."""
    return (isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, (bool, np.bool_, np.timedelta64)))  # NumPy's timedelta64 is an integer type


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


def real_array(value, name: str, max_size: int) -> np.ndarray:
    """``value`` (an array or nested lists of real numbers, :func:`is_number`) as a float64 array, or
    one InputError: no masked arrays (their mask would be dropped), no strings, booleans, complex
    numbers or objects, at most ``max_size`` entries (checked before converting), finite in float64."""
    if isinstance(value, np.ma.MaskedArray):
        raise InputError(f"{name} is a masked array; fill or drop the masked entries first (np.ma.filled)")
    if isinstance(value, np.ndarray):
        if value.size > max_size:
            raise InputError(f"{name} has {value.size} entries, more than the {max_size} it may have")
        if value.dtype.kind not in "iuf":  # (timedelta64 is kind "m")
            raise InputError(f"{name} must be real numbers, got an array of {value.dtype}")
        arr = value.astype(np.float64)
    else:
        if isinstance(value, (str, bytes)):
            raise InputError(f"{name} must be numbers, got {type(value).__name__}")
        try:
            obj = np.asarray(value, dtype=object)
        except (ValueError, TypeError, RecursionError):
            raise InputError(f"{name} must be a list of numbers of one shape") from None
        if obj.size > max_size:
            raise InputError(f"{name} has {obj.size} entries, more than the {max_size} it may have")
        if not all(is_number(v) for v in obj.ravel()):
            raise InputError(f"{name} must be real numbers (no strings, booleans, lists of another length or complex numbers)")
        try:
            arr = obj.astype(np.float64)
        except OverflowError:  # a Python int beyond float64's range
            raise InputError(f"{name} holds a number too large for float64") from None
    if not np.isfinite(arr).all():
        raise InputError(f"{name} contains a non-finite number")
    return arr
