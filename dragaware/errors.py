"""The one exception type for bad input: the CLI prints it as a single ``error:`` line (exit 2); and
the two tests of a number given at the boundary that every check shares."""

import numpy as np


class InputError(ValueError):
    """Input that cannot be used: unreadable or malformed files, non-finite numbers, wrong shapes."""


def is_number(v) -> bool:
    """A real number (Python or NumPy int or float), not a bool, string or complex number."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def is_seed(v) -> bool:
    """A non-negative integer (Python or NumPy), not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) and v >= 0
