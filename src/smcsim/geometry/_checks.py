"""Argument checks of the geometry layer: finite, positive and closed-range values.

Every message names the field, the offending value and the allowed range, in the form of
:func:`smcsim._validate.in_open_range`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smcsim._validate import in_open_range

__all__ = ["at_least", "finite", "positive", "sample_count", "stroke_value", "triple"]


def positive(name: str, value: float) -> float:
    """``value`` as float if finite and > 0, else ``ValueError``."""
    return float(in_open_range(name, value, 0.0, np.inf))


def finite(name: str, value: float) -> float:
    """``value`` as float if finite, else ``ValueError``."""
    return float(in_open_range(name, value, -np.inf, np.inf))


def at_least(name: str, value: float, low: float, unit: str = "") -> float:
    """``value`` as float if finite and >= ``low``, else ``ValueError``."""
    value = float(value)
    if not (math.isfinite(value) and value >= low):
        suffix = f" {unit}" if unit else ""
        raise ValueError(f"{name} = {value!r} is outside the allowed range [{low:g}, inf){suffix}")
    return value


def triple(name: str, values: Sequence[float], *, strictly_positive: bool) -> tuple[float, ...]:
    """Three finite floats (each > 0 when ``strictly_positive``) as a tuple."""
    array = np.asarray(values, dtype=float)
    if array.shape != (3,):
        raise ValueError(f"{name} must hold three values (x, y, z), got shape {array.shape}")
    check = positive if strictly_positive else finite
    return tuple(check(f"{name}[{index}]", value) for index, value in enumerate(array))


def sample_count(name: str, value: int) -> int:
    """``value`` as int if it is an integer >= 1, else ``ValueError``."""
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"{name} = {value!r} is outside the allowed range [1, inf) (integers)")
    return int(value)


def stroke_value(stroke: float) -> float:
    """``stroke`` (m) as float if finite and >= 0, else ``ValueError``."""
    return at_least("stroke", stroke, 0.0, "m")
