"""The project's one validation module: every bad value is a ValueError that names the
argument (or the field, e.g. "AdmittanceParams.stiffness"), its value and what is
supported. The geometry's public functions and every Params dataclass's check() use it.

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
    if array.size:  # NaN fails every comparison, and so does a NaN min or max
        smallest, largest = array.min(), array.max()
        if ((smallest > low if open_low else smallest >= low) and largest <= high
                and (not finite or (-math.inf < smallest and largest < math.inf))):
            return array
    else:
        return array
    inside = ~np.isnan(array) & (array > low if open_low else array >= low) & (array <= high)
    if finite:
        inside &= np.isfinite(array)
    if not np.all(inside):
        bad = float(array[~inside].ravel()[0])
        raise ValueError(f"{name} must be {_range(low, high, open_low)} everywhere, got "
                         f"{bad!r} in {value!r}")
    return array


def positive(name: str, value) -> float:
    """value as a float, finite and > 0, else a ValueError."""
    return real(name, value, low=0.0, open_low=True)


def boolean(name: str, value) -> bool:
    """value if it is True or False (not 0 or 1, not a string), else a ValueError."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def choice(name: str, value, options) -> str:
    """value if it is one of options, else a ValueError listing them."""
    if isinstance(value, (list, dict, set)) or value not in tuple(options):
        raise ValueError(f"{name} must be one of {tuple(options)}, got {value!r}")
    return value


def vector(name: str, value, size: int = 3, *, nonzero: bool = False) -> np.ndarray:
    """value as `size` finite numbers (not all zero if nonzero), else a ValueError."""
    ok = (isinstance(value, (list, tuple, np.ndarray)) and len(value) == size
          and all(not isinstance(v, (bool, np.bool_)) and isinstance(v, (numbers.Real,
                                                                          np.floating))
                  and math.isfinite(v) for v in value)
          and (not nonzero or any(v != 0 for v in value)))
    if not ok:
        raise ValueError(f"{name} must be {size} finite numbers"
                         f"{' not all zero' if nonzero else ''}, got {value!r}")
    return np.asarray(value, dtype=float)


def interval(name: str, value, *, low: float = 0.0, unit: str = "") -> tuple[float, float]:
    """value as [a, b] with low <= a <= b, both finite, else a ValueError."""
    ok = (isinstance(value, (list, tuple)) and len(value) == 2
          and all(not isinstance(v, (bool, np.bool_)) and isinstance(v, (numbers.Real,
                                                                          np.floating))
                  and math.isfinite(v) for v in value)
          and low <= value[0] <= value[1])
    if not ok:
        raise ValueError(f"{name} must be [low, high] with {low:g} <= low <= high"
                         f"{f' [{unit}]' if unit else ''}, got {value!r}")
    return float(value[0]), float(value[1])


def _range(low, high, open_low, open_high=False) -> str:
    if math.isinf(low) and math.isinf(high):
        return "finite"
    if math.isinf(high):
        return f"finite and {'>' if open_low else '>='} {low:g}"
    return f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
