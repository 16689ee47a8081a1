"""The number tests behind the API's argument checks (one rule everywhere).

A bool is not a number here (``True`` is no length, no count), numpy scalars
are, and an integer too large for a float is not a finite real.

Examples
--------
>>> is_finite_real(2.5), is_finite_real(np.float32(1)), is_finite_real(True), is_finite_real(10**400)
(True, True, False, False)
>>> is_integer(3), is_integer(np.int64(3)), is_integer(3.0), is_integer(False)
(True, True, False, False)
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["is_finite_real", "is_integer"]


def is_finite_real(value: object) -> bool:
    """A finite real number: Python or numpy ints and floats (Fractions too), not a bool, not text."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond float range
        return False


def is_integer(value: object) -> bool:
    """An integer: Python or numpy, not a bool (and not a float, even ``3.0``)."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Integral)
