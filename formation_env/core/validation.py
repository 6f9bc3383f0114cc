"""Checks of user-given values, shared by the config, the reward table and the episode options.

Every check raises ``ValueError`` naming the field (``owner.name``), what was
given and the valid range. numpy scalars count as numbers; ``bool`` never does
(``True`` is not a speed), and only a real ``bool`` is a flag (``"False"`` is not).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

# Documented physical ranges: finite values beyond these make the arithmetic overflow
# (squares of distances, weighted sums) long before they mean anything for a robot.
MAX_LENGTH = 1e9  # [m] coordinates, distances, ranges
MAX_SPEED = 1e3  # [m/s] and [rad/s]
MAX_WEIGHT = 1e6  # reward weights and controller gains


def is_number(value) -> bool:
    """A real number (Python or numpy), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_number(owner: str, name: str, value, *, positive=False, nonneg=False,
                 upper: float | None = None) -> float:
    """``value`` as a float, if it is a finite number in range; else ``ValueError``."""
    if not is_number(value):
        raise ValueError(f"{owner}.{name} must be a number, got {value!r} ({type(value).__name__}).")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}.")
    if positive and not v > 0:
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}.")
    if nonneg and v < 0:
        raise ValueError(f"{owner}.{name} must be >= 0, got {value!r}; gains and weights are non-negative.")
    if upper is not None and abs(v) > upper:
        raise ValueError(f"{owner}.{name} must be at most {upper:g} in magnitude, got {value!r}.")
    return v


def check_int(owner: str, name: str, value, *, low: int | None = None,
              high: int | None = None) -> int:
    """``value`` as an int (Python or numpy integer, not bool) in ``low``..``high``."""
    lo = "" if low is None else f">= {low}"
    hi = "" if high is None else f"<= {high}"
    what = f"an integer {' and '.join(s for s in (lo, hi) if s)}".rstrip()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{owner}.{name} must be {what}, got {value!r} ({type(value).__name__}).")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        raise ValueError(f"{owner}.{name} must be {what}, got {value!r}.")
    return v


def check_bool(owner: str, name: str, value) -> bool:
    """A real ``bool`` (or numpy bool); strings such as ``"False"`` are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{owner}.{name} must be True or False, got {value!r} ({type(value).__name__}).")
    return bool(value)


def check_pair(owner: str, name: str, value, *, ordered=False, low: float | None = None,
               high: float | None = None, positive=False, upper: float | None = MAX_LENGTH
               ) -> tuple[float, float]:
    """A pair of finite numbers ``(a, b)`` (a tuple, list or (2,) array); ``ordered``: a <= b."""
    if isinstance(value, (str, bytes)) or is_number(value):
        raise ValueError(f"{owner}.{name} must be a pair (a, b) of numbers, got {value!r}.")
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"{owner}.{name} must be a pair (a, b) of numbers, got {value!r}.") from None
    if len(items) != 2:
        raise ValueError(f"{owner}.{name} must be a pair (a, b) of 2 numbers, got {len(items)}: {value!r}.")
    a, b = (check_number(owner, f"{name}[{k}]", x, upper=upper, positive=positive)
            for k, x in enumerate(items))
    for k, x in enumerate((a, b)):
        if (low is not None and x < low) or (high is not None and x > high):
            raise ValueError(f"{owner}.{name}[{k}] must be in [{low}, {high}], got {x}.")
    if ordered and a > b:
        raise ValueError(f"{owner}.{name} must be (lo, hi) with lo <= hi, got {value!r}.")
    return a, b


def check_seed(seed, name: str = "seed") -> int | None:
    """``seed`` as an int, or None: a non-negative integer (numpy integers too), not a bool,
    a float or a negative number (numpy's generators take any integer >= 0)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{name} must be None or an integer >= 0 (e.g. reset(seed=0)), got {seed!r}.")
    return int(seed)
