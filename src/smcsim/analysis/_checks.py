"""Argument checks of the analysis layer.

Every message names the argument, the offending value (or shape) and the allowed range,
in the form of :func:`smcsim._validate.in_open_range`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["chain_offsets", "indices", "nonnegative", "point_array", "positive_array"]


def point_array(name: str, value: ArrayLike, count: int | None = None) -> NDArray[np.float64]:
    """``value`` as a C-contiguous float array of shape (n, 3) (n = ``count`` if given) with
    finite entries, else ``ValueError``."""
    points = np.ascontiguousarray(value, dtype=float)
    expected = "(n, 3)" if count is None else f"({count}, 3)"
    if points.ndim != 2 or points.shape[1] != 3 or (count is not None and len(points) != count):
        raise ValueError(f"{name} must have shape {expected}, got {points.shape}")
    if not np.all(np.isfinite(points)):
        row = int(np.flatnonzero(~np.all(np.isfinite(points), axis=1))[0])
        raise ValueError(
            f"{name}[{row}] = {points[row].tolist()!r} is outside the allowed range "
            "(-inf, inf) (finite values)"
        )
    return points


def _first_bad(name: str, values: NDArray[np.float64], bad: NDArray[np.bool_], interval: str):
    if np.any(bad):
        index = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(
            f"{name}[{index}] = {float(values.ravel()[index])!r} is outside the allowed "
            f"range {interval}"
        )


def positive_array(name: str, value: ArrayLike, count: int) -> NDArray[np.float64]:
    """``value`` broadcast to (count,) floats, each finite and > 0, else ``ValueError``."""
    values = np.asarray(value, dtype=float)
    if values.ndim > 1 or (values.ndim == 1 and values.shape != (count,)):
        raise ValueError(f"{name} must be a scalar or have shape ({count},), got {values.shape}")
    values = np.ascontiguousarray(np.broadcast_to(values, (count,)))
    _first_bad(name, values, ~(np.isfinite(values) & (values > 0.0)), "(0, inf)")
    return values


def nonnegative(name: str, value: ArrayLike, count: int) -> NDArray[np.float64]:
    """``value`` as (count,) floats, each finite and >= 0, else ``ValueError``."""
    values = np.ascontiguousarray(value, dtype=float)
    if values.shape != (count,):
        raise ValueError(f"{name} must have shape ({count},), got {values.shape}")
    _first_bad(name, values, ~(np.isfinite(values) & (values >= 0.0)), "[0, inf)")
    return values


def indices(name: str, value: ArrayLike, count: int, upper: int) -> NDArray[np.int64]:
    """``value`` as (count,) int64 indices in ``[0, upper)``, else ``ValueError``."""
    array = np.asarray(value)
    if array.shape != (count,) or (array.size and array.dtype.kind not in "iu"):
        raise ValueError(
            f"{name} must be integers of shape ({count},), got {array.dtype} of shape {array.shape}"
        )
    array = np.ascontiguousarray(array, dtype=np.int64)
    bad = (array < 0) | (array >= upper)
    if np.any(bad):
        index = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name}[{index}] = {int(array[index])} is outside the allowed range [0, {upper})"
        )
    return array


def chain_offsets(value: ArrayLike, node_count: int) -> NDArray[np.int64]:
    """Bundle offsets (B + 1,) int64 running from 0 to ``node_count`` with at least two
    nodes per bundle (the rule of :class:`smcsim.bundles.data.Bundles`), else ``ValueError``."""
    offsets = np.asarray(value)
    if offsets.ndim != 1 or offsets.size < 1 or (offsets.dtype.kind not in "iu"):
        raise ValueError(
            f"offsets must be a 1D integer array, got {offsets.dtype} of shape {offsets.shape}"
        )
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    if offsets[0] != 0 or offsets[-1] != node_count:
        raise ValueError(
            f"offsets must run from 0 to the node count {node_count}, got "
            f"{int(offsets[0])} .. {int(offsets[-1])}"
        )
    counts = np.diff(offsets)
    if np.any(counts < 2):
        first = int(np.flatnonzero(counts < 2)[0])
        raise ValueError(
            f"offsets gives bundle {first} {int(counts[first])} nodes; the allowed range is >= 2"
        )
    return offsets
