"""Validation and sampling helpers shared by the task modules (private).

Every check raises :class:`ValueError` naming the parameter (``owner.name``)
and the allowed range, the package's rule for bad input.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np


def is_real(value) -> bool:
    """A real number (int or float, numpy scalars included), not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool)


def check_number(owner: str, name: str, value, low: float, high: float, unit: str = "",
                 low_open: bool = False) -> float:
    """``value`` as a float in ``[low, high]`` (``(low, high]`` if ``low_open``), else ValueError."""
    ok = is_real(value) and math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        unit_text = f" {unit}" if unit else ""
        raise ValueError(f"{owner}.{name} must be a finite number in {bracket}{low:g}, {high:g}]{unit_text}, "
                         f"got {value!r}")
    return float(value)


def check_integer(owner: str, name: str, value, low: int, high: int) -> int:
    """``value`` as an int in ``[low, high]``, else ValueError."""
    if not (isinstance(value, Integral) and not isinstance(value, bool) and low <= value <= high):
        raise ValueError(f"{owner}.{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def check_probability(owner: str, name: str, value) -> float:
    """A probability in [0, 1]."""
    return check_number(owner, name, value, 0.0, 1.0)


def check_range(owner: str, name: str, value, low: float, high: float, unit: str = "",
                low_open: bool = False) -> tuple[float, float]:
    """A ``(lo, hi)`` pair with ``low <= lo <= hi <= high`` (``low < lo`` if ``low_open``), as floats."""
    bracket = "(" if low_open else "["
    unit_text = f" {unit}" if unit else ""
    message = (f"{owner}.{name} must be a pair (low, high) of finite numbers with low <= high, both in "
               f"{bracket}{low:g}, {high:g}]{unit_text}, got {value!r}")
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(message) from None
    for x in (lo, hi):
        if not (is_real(x) and math.isfinite(x) and (x > low if low_open else x >= low) and x <= high):
            raise ValueError(message)
    if lo > hi:
        raise ValueError(message)
    return float(lo), float(hi)


def check_weights(owner: str, name: str, value, labels: tuple[str, ...]) -> tuple[float, ...]:
    """Non-negative weights, one per label, not all zero."""
    message = (f"{owner}.{name} must be {len(labels)} finite weights >= 0 for {labels}, not all zero, "
               f"got {value!r}")
    try:
        w = tuple(value)
    except TypeError:
        raise ValueError(message) from None
    if len(w) != len(labels) or not all(is_real(x) and math.isfinite(x) and x >= 0 for x in w) or sum(w) <= 0:
        raise ValueError(message)
    return tuple(float(x) for x in w)


def uniform(rng: np.random.Generator, bounds: tuple[float, float], decimals: int) -> float:
    """One uniform draw from ``bounds``, rounded to ``decimals`` and kept inside the bounds.

    Exactly one draw is consumed even when ``low == high``, so that fixing one
    range does not shift the random stream of the parameters drawn after it.
    Rounding makes every sampled value a short decimal, written exactly to
    JSON and read back bit for bit.
    """
    lo, hi = bounds
    x = lo + (hi - lo) * float(rng.random())
    return min(max(round(x, decimals), lo), hi)


def log_uniform(rng: np.random.Generator, bounds: tuple[float, float], decimals: int) -> float:
    """One draw uniform in log between ``bounds`` (both > 0), rounded like :func:`uniform`."""
    lo, hi = bounds
    x = math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * float(rng.random()))
    return min(max(round(x, decimals), lo), hi)


def choice(rng: np.random.Generator, weights: tuple[float, ...]) -> int:
    """Index drawn with probabilities proportional to ``weights`` (one draw)."""
    u = float(rng.random()) * sum(weights)
    acc = 0.0
    for i, w in enumerate(weights):
        acc += w
        if u < acc:
            return i
    return max(i for i, w in enumerate(weights) if w > 0)
