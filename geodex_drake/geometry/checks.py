"""Argument checks of the geometry's public functions: every bad value is a ValueError
that names the argument, its value and what is supported.

The supported ranges keep every computation finite in float64 (the planner squares
the reading errors and the friction rows, so values near 1e154 would overflow) while
leaving room far beyond anything physical.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

# The largest supported magnitudes.
MAX_FORCE_N = 1e9            # readings, force bounds, sensor sigma [N]
MAX_FRICTION = 1e3           # a Coulomb coefficient
MAX_MASS_KG = 1e6
MAX_LENGTH_M = 1e3           # positions, COM
MAX_ACCELERATION = 1e4       # gravity [m/s^2]
MAX_EDGES = 1000             # sides of a friction pyramid


def real(name: str, value, *, low: float = -math.inf, high: float = math.inf,
         open_low: bool = False, open_high: bool = False) -> float:
    """value as a float in [low, high] (open at either end on request), else a ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating,
                                                                     np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and (x > low if open_low else x >= low)
            and (x < high if open_high else x <= high)):
        raise ValueError(f"{name} must be {_range(low, high, open_low, open_high)}, "
                         f"got {value!r}")
    return x


def integer(name: str, value, *, low: int, high: int) -> int:
    """value as an int in [low, high] (an integral float is accepted), else a ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating,
                                                                     np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not (math.isfinite(float(value)) and float(value).is_integer() and low <= value <= high):
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def real_array(name: str, value, *, low: float = -math.inf, high: float = math.inf,
               open_low: bool = False, finite: bool = True) -> np.ndarray:
    """value as a float array (any shape) with every entry in range, else a ValueError
    (for strings, ragged lists, NaN and out-of-range entries alike); with finite=False,
    +-inf are allowed where the range includes them."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # e.g. a ragged list
        array = None
    if array is None or array.dtype.kind not in "iuf":  # strings, None, bools, objects
        raise ValueError(f"{name} must be numbers (an array of them), got {value!r}")
    array = np.array(array, dtype=float)
    inside = ~np.isnan(array) & (array > low if open_low else array >= low) & (array <= high)
    if finite:
        inside &= np.isfinite(array)
    if not np.all(inside):
        bad = float(array[~inside].ravel()[0])
        raise ValueError(f"{name} must be {_range(low, high, open_low)} everywhere, got "
                         f"{bad!r} in {value!r}")
    return array


def _range(low, high, open_low, open_high=False) -> str:
    if math.isinf(low) and math.isinf(high):
        return "finite"
    if math.isinf(high):
        return f"finite and {'>' if open_low else '>='} {low:g}"
    return f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
