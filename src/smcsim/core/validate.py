"""Input checks of every layer, with one message style.

Each check returns the checked value (as ``float``, ``int`` or a NumPy array) or raises
``ValueError`` with the message

    ``name = value unit: what is wrong (expected what is allowed unit)``

for example ``PressProfile.speeds[1] = -0.001 m/s: negative (expected >= 0 m/s)``. The
name is the field as the caller knows it (``Owner.field``, ``argument[index]``), the value
is the offending one (the first offending entry of an array, with its index), and the
expected part states the allowed range in interval or inequality form (``> 0``,
``in [0, 1)``), the allowed shape or the allowed choices. Checks that do not fit one of
the functions below build their message with :func:`error`.

Units are SI; ``unit`` is only text appended to the value and to the bounds (``"m/s"``).
This module imports only NumPy, so every layer of smcsim may use it.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "array_shape",
    "boolean",
    "error",
    "finite",
    "finite_array",
    "in_range",
    "increasing",
    "integer_array",
    "integer_in_range",
    "non_negative",
    "one_of",
    "positive",
    "show",
]

T = TypeVar("T")


# -- message text -----------------------------------------------------------------------------


def show(value: Any, unit: str = "") -> str:
    """``value`` as it appears in a message: floats by ``repr`` (``-0.001``, ``nan``), NumPy
    scalars and arrays as Python numbers and lists, followed by ``unit`` for numbers and
    sequences of numbers (``(0.0, 0.1) m``)."""
    if isinstance(value, bool | np.bool_):
        return repr(bool(value))
    if isinstance(value, numbers.Integral):
        text = str(int(value))
    elif isinstance(value, numbers.Real):
        text = repr(float(value))
    elif isinstance(value, np.ndarray):
        text = repr(value.tolist())
        if value.dtype.kind not in "iuf":
            return text
    elif isinstance(value, tuple | list):
        items = ", ".join(show(item) for item in value)
        if isinstance(value, list):
            text = f"[{items}]"
        else:
            text = f"({items},)" if len(value) == 1 else f"({items})"
        numeric = all(
            isinstance(item, numbers.Real) and not isinstance(item, bool) for item in value
        )
        if not numeric:
            return text
    else:
        return repr(value)
    return f"{text} {unit}" if unit else text


def _bound(value: float) -> str:
    """A bound in the expected part: ``%g`` (``0.785398``, ``inf``, ``1e+06``)."""
    if isinstance(value, numbers.Integral):
        return str(int(value))
    return f"{float(value):g}"


def _with_unit(text: str, unit: str) -> str:
    return f"{text} {unit}" if unit else text


def error(name: str, value: Any, problem: str, expected: str, unit: str = "") -> ValueError:
    """The ``ValueError`` ``name = value unit: problem (expected expected)``.

    For checks that the other functions do not cover; ``raise validate.error(...)``.
    ``expected`` is written as given (include its unit).
    """
    return ValueError(f"{name} = {show(value, unit)}: {problem} (expected {expected})")


def _interval(
    lower: float | None, upper: float | None, lower_closed: bool, upper_closed: bool, unit: str
) -> str:
    if lower is None and upper is None:
        return "a finite number"
    if upper is None:
        text = f"{'>=' if lower_closed else '>'} {_bound(lower)}"
    elif lower is None:
        text = f"{'<=' if upper_closed else '<'} {_bound(upper)}"
    else:
        opening, closing = "[" if lower_closed else "(", "]" if upper_closed else ")"
        text = f"in {opening}{_bound(lower)}, {_bound(upper)}{closing}"
    return _with_unit(text, unit)


def _index_label(name: str, shape: tuple[int, ...], flat_index: int) -> str:
    if not shape:
        return name
    where = ", ".join(str(int(i)) for i in np.unravel_index(flat_index, shape))
    return f"{name}[{where}]"


# -- real numbers -----------------------------------------------------------------------------


def _inside(
    values: NDArray[np.float64],
    lower: float | None,
    upper: float | None,
    lower_closed: bool,
    upper_closed: bool,
) -> NDArray[np.bool_]:
    """Mask of the entries in the interval; a missing bound is an open infinite one."""
    with np.errstate(invalid="ignore"):
        if lower is None:
            above = values > -np.inf
        else:
            above = values >= lower if lower_closed else values > lower
        if upper is None:
            below = values < np.inf
        else:
            below = values <= upper if upper_closed else values < upper
    return above & below


def _problem(value: float, lower: float | None, upper: float | None) -> str:
    """What is wrong with ``value``, a number outside the interval."""
    if np.isnan(value):
        return "not a number"
    if lower is not None and value <= lower:
        if np.isinf(value):
            return "not finite"
        if lower == 0.0:
            return "negative" if value < 0.0 else "zero"
        return "too small"
    if upper is not None and value >= upper:
        return "not finite" if np.isinf(value) else "too large"
    return "not finite"


def _real(name: str, value: Any, expected: str, unit: str) -> float:
    """``value`` as a Python float, or the error that it is not a real number."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise error(name, value, "not a real number", expected)
    return float(value)


def _real_array(name: str, value: Any, expected: str) -> NDArray[np.float64]:
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise error(f"{name}.dtype", str(array.dtype), "not real numbers", expected)
    return np.asarray(array, dtype=np.float64, order="C")


def in_range(
    name: str,
    value: ArrayLike,
    *,
    lower: float | None = None,
    upper: float | None = None,
    lower_closed: bool = True,
    upper_closed: bool = True,
    unit: str = "",
) -> Any:
    """``value`` checked to lie in the interval between ``lower`` and ``upper``.

    A missing bound is an open infinite one, so without bounds the check is that the value
    is finite; an infinite bound that is closed admits that infinity (``upper=np.inf``
    with ``upper_closed=True`` is ``(..., inf]``). NaN is always rejected.

    Parameters
    ----------
    name : the field as the caller knows it, e.g. ``"ContactLaw.stiffness"``.
    value : a real number, or an array of any shape (each entry is checked).
    lower, upper : bounds in the unit of ``value``.
    lower_closed, upper_closed : whether the bound itself is allowed.
    unit : SI unit text of the value and the bounds, e.g. ``"m/s"``.

    Returns
    -------
    ``float`` for a scalar, else a C-contiguous float64 array of the same shape.

    Raises
    ------
    ValueError naming the first offending entry (``name[i, j]`` for arrays), e.g.
    ``kappa = 1.5: too large (expected in [0, 1])``.
    """
    expected = _interval(lower, upper, lower_closed, upper_closed, unit)
    if np.ndim(value) == 0 and not isinstance(value, list | tuple):
        number = _real(name, value, expected, unit)
        if not _inside(np.array(number), lower, upper, lower_closed, upper_closed):
            raise error(name, number, _problem(number, lower, upper), expected, unit)
        return number
    values = _real_array(name, value, expected)
    _first_outside(name, values, lower, upper, lower_closed, upper_closed, expected, unit)
    return values


def _first_outside(
    name: str,
    values: NDArray[np.float64],
    lower: float | None,
    upper: float | None,
    lower_closed: bool,
    upper_closed: bool,
    expected: str,
    unit: str,
) -> None:
    """Raise the error of the first entry of ``values`` outside the interval, if any."""
    bad = ~_inside(values, lower, upper, lower_closed, upper_closed)
    if np.any(bad):
        index = int(np.flatnonzero(bad.ravel())[0])
        number = values.ravel()[index].item()
        label = _index_label(name, values.shape, index)
        raise error(label, number, _problem(float(number), lower, upper), expected, unit)


def finite(name: str, value: ArrayLike, unit: str = "") -> Any:
    """``value`` (a number, or an array: each entry) checked to be finite, in ``unit``.

    ``float`` for a scalar, else a float64 array; ``ValueError`` such as
    ``time = nan s: not a number (expected a finite number)``.
    """
    return in_range(name, value, unit=unit)


def positive(name: str, value: ArrayLike, unit: str = "") -> Any:
    """``value`` checked to be finite and > 0 (``float``, or a float64 array for arrays).

    ``ValueError`` such as ``dt = 0.0 s: zero (expected > 0 s)``.
    """
    return in_range(name, value, lower=0.0, lower_closed=False, unit=unit)


def non_negative(name: str, value: ArrayLike, unit: str = "") -> Any:
    """``value`` checked to be finite and >= 0 (``float``, or a float64 array for arrays).

    ``ValueError`` such as ``PressProfile.speeds[1] = -0.001 m/s: negative (expected >= 0
    m/s)``.
    """
    return in_range(name, value, lower=0.0, unit=unit)


def increasing(name: str, values: ArrayLike, unit: str = "", *, strict: bool = True) -> Any:
    """``values`` (n,) as a float64 array, checked to be finite and increasing: each step
    ``values[i + 1] - values[i]`` > 0 (``strict``) or >= 0 (``strict=False``).

    The message names the first offending step, e.g. ``times[2] - times[1] = 0.0 s: not
    increasing (expected > 0 s)``, or with ``strict=False`` ``t[1] - t[0] = -0.1 s:
    decreasing (expected >= 0 s)``.
    """
    array = finite_array(name, array_shape(name, values, ("n",)), unit=unit)
    steps = np.diff(array)
    bad = ~(steps > 0.0) if strict else ~(steps >= 0.0)
    if np.any(bad):
        index = int(np.flatnonzero(bad)[0])
        raise error(
            f"{name}[{index + 1}] - {name}[{index}]",
            float(steps[index]),
            "not increasing" if strict else "decreasing",
            _with_unit("> 0" if strict else ">= 0", unit),
            unit,
        )
    return array


# -- integers, flags and choices --------------------------------------------------------------


def _integer_interval(lower: int | None, upper: int | None, upper_closed: bool) -> str:
    if lower is None and upper is None:
        return "an integer"
    return f"an integer {_interval(lower, upper, True, upper_closed, '')}"


def integer_in_range(
    name: str,
    value: Any,
    *,
    lower: int | None = None,
    upper: int | None = None,
    upper_closed: bool = True,
) -> int:
    """``value`` as ``int``, checked to be an integer in ``[lower, upper]``.

    Integral floats (``3.0``) are accepted; ``bool`` is not. ``upper_closed=False``
    excludes ``upper`` (the form of an index bound, ``[0, n)``). ``ValueError`` such as
    ``n = 2.5: not an integer (expected an integer >= 0)``.
    """
    expected = _integer_interval(lower, upper, upper_closed)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    integral = isinstance(value, numbers.Integral) or (
        isinstance(value, numbers.Real) and np.isfinite(float(value)) and float(value).is_integer()
    )
    if isinstance(value, bool | np.bool_) or not integral:
        raise error(name, value, "not an integer", expected)
    number = int(value)
    if not _inside(np.array(float(number)), lower, upper, True, upper_closed):
        raise error(name, number, _problem(float(number), lower, upper), expected)
    return number


def boolean(name: str, value: Any) -> bool:
    """``value`` as ``bool`` if it is ``True`` or ``False`` (NumPy booleans included).

    ``ValueError`` such as ``ContactLaw.lubrication = 1: not a boolean (expected True or
    False)``.
    """
    if not isinstance(value, bool | np.bool_):
        raise error(name, value, "not a boolean", "True or False")
    return bool(value)


def one_of(name: str, value: T, choices: Iterable[T]) -> T:
    """``value`` if it equals one of ``choices``.

    ``ValueError`` such as ``packing = 'cubic': unknown (expected one of square,
    hexagonal)``.
    """
    choices = tuple(choices)
    try:
        allowed = bool(value in choices)
    except (TypeError, ValueError):
        allowed = False
    if isinstance(value, bool) and not all(isinstance(c, bool) for c in choices):
        allowed = False
    if not allowed:
        listed = ", ".join(str(choice) for choice in choices)
        problem = "unknown" if isinstance(value, str) else "not allowed"
        raise error(name, value, problem, f"one of {listed}")
    return value


# -- arrays -----------------------------------------------------------------------------------


def _shape_text(shape: Sequence[int | str | None]) -> str:
    parts = ["..." if part is Ellipsis else str(part) for part in shape]
    return f"({parts[0]},)" if len(parts) == 1 else f"({', '.join(parts)})"


def _matches(actual: tuple[int, ...], shape: Sequence[int | str | None]) -> bool:
    shape = tuple(shape)
    if shape and shape[0] is Ellipsis:
        tail = shape[1:]
        if len(actual) < len(tail):
            return False
        actual = actual[len(actual) - len(tail) :]
        shape = tail
    if len(actual) != len(shape):
        return False
    pairs = zip(actual, shape, strict=True)
    return all(not isinstance(want, int) or got == want for got, want in pairs)


def array_shape(name: str, array: ArrayLike, shape: Sequence[int | str | None]) -> np.ndarray:
    """``np.asarray(array)`` checked to have ``shape``.

    ``shape`` holds an ``int`` for a fixed length, a symbol (``"n"``) or ``None`` for any
    length, and may start with ``...`` for any leading axes: ``("n", 3)``, ``(..., 3, 3)``.
    ``ValueError`` such as ``points.shape = (4, 2): wrong shape (expected (n, 3))``.
    """
    values = np.asarray(array)
    if not _matches(values.shape, shape):
        raise error(f"{name}.shape", values.shape, "wrong shape", _shape_text(shape))
    return values


def finite_array(
    name: str, array: ArrayLike, shape: Sequence[int | str | None] | None = None, unit: str = ""
) -> NDArray[np.float64]:
    """``array`` as a C-contiguous float64 array with finite entries (and ``shape``, if
    given, as in :func:`array_shape`).

    ``ValueError`` such as ``nodes[1, 2] = nan m: not a number (expected a finite
    number)``.
    """
    if shape is not None:
        array = array_shape(name, array, shape)
    expected = _interval(None, None, True, True, unit)
    values = _real_array(name, array, expected)
    _first_outside(name, values, None, None, True, True, expected, unit)
    return values


def integer_array(
    name: str,
    array: ArrayLike,
    shape: Sequence[int | str | None] | None = None,
    *,
    lower: int | None = None,
    upper: int | None = None,
    upper_closed: bool = True,
) -> NDArray[np.int64]:
    """``array`` as a C-contiguous int64 array of integers in ``[lower, upper]`` (``upper``
    excluded when ``upper_closed=False``), of ``shape`` if given.

    The array must have an integer dtype (an empty array may have any). ``ValueError`` such
    as ``pairs[3, 1] = 7: too large (expected an integer in [0, 4))``.
    """
    values = np.asarray(array) if shape is None else array_shape(name, array, shape)
    expected = _integer_interval(lower, upper, upper_closed)
    if values.size and values.dtype.kind not in "iu":
        raise error(f"{name}.dtype", str(values.dtype), "not integers", expected)
    values = np.asarray(values, dtype=np.int64, order="C")
    _first_outside(name, values, lower, upper, True, upper_closed, expected, "")
    return values
