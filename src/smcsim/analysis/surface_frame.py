"""Orientation tensors in the local frame of a curved part (a dome, a bead): the two
tangent directions of the mold surface and its normal, per grid column.

In a shaped part ``A_xx`` and ``A_yy`` mix the in-plane and the out-of-plane orientation
where the surface is inclined; a knit line or a flow along the surface is read in the
surface's own frame instead:

    t1 = (1, 0, dz/dx) / |.|,   t2 = (0, 1, dz/dy) made orthogonal to t1, normalised,
    n = t1 x t2,

with ``z(x, y)`` the height of the surface (m) and its slopes by central differences
(one-sided at the grid's edges). ``A_t1 = t1 . A . t1``, ``A_t2``, ``A_n`` are the
fractions of fibers along the surface in x, along it in y and across it; they sum to
tr A = 1.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["column_mean", "frame_components", "lower_surface", "surface_frame"]


def surface_frame(height: ArrayLike, spacing: tuple[float, float]) -> NDArray[np.float64]:
    """Orthonormal frames (nx, ny, 3, 3) of the surface ``height`` (nx, ny) in m on a grid
    of ``spacing = (dx, dy)`` m: row 0 the tangent t1 in the x-z plane, row 1 the tangent
    t2 (the y tangent made orthogonal to t1), row 2 the unit normal (pointing up). Raises
    ``ValueError`` for a grid with fewer than two columns along an axis or a non-finite
    height."""
    z = np.asarray(height, dtype=float)
    if z.ndim != 2 or min(z.shape) < 2:
        raise ValueError(f"height must be (nx, ny) with nx, ny >= 2, got shape {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError("height must be finite in every column")
    dzdx, dzdy = np.gradient(z, *spacing)
    t1 = np.stack([np.ones_like(z), np.zeros_like(z), dzdx], axis=-1)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    ty = np.stack([np.zeros_like(z), np.ones_like(z), dzdy], axis=-1)
    t2 = ty - np.sum(ty * t1, axis=-1, keepdims=True) * t1
    t2 /= np.linalg.norm(t2, axis=-1, keepdims=True)
    n = np.cross(t1, t2)
    return np.stack([t1, t2, n], axis=-2)


def frame_components(A: ArrayLike, frame: ArrayLike) -> NDArray[np.float64]:
    """``(t1.A.t1, t2.A.t2, n.A.n)`` per cell, (nx, ny, nz, 3), of orientation tensors
    ``A`` (nx, ny, nz, 3, 3) in the column frames ``frame`` (nx, ny, 3, 3) of
    :func:`surface_frame`; the three sum to tr A."""
    A = np.asarray(A, dtype=float)
    frame = np.asarray(frame, dtype=float)
    return np.einsum("ijra,ijkab,ijrb->ijkr", frame, A, frame)


def column_mean(values: ArrayLike, weight: ArrayLike) -> NDArray[np.float64]:
    """Weighted means over each column (axis 2) of ``values`` (nx, ny, nz, ...) with
    ``weight`` (nx, ny, nz) (e.g. the SMC mass, kg); NaN where a column has no weight."""
    values = np.asarray(values, dtype=float)
    weight = np.asarray(weight, dtype=float)
    w = weight.reshape(weight.shape + (1,) * (values.ndim - 3))
    total = w.sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, (values * w).sum(axis=2) / total, np.nan)


def lower_surface(is_open: ArrayLike, bottom: ArrayLike) -> NDArray[np.float64]:
    """Height (nx, ny) in m of the lower mold surface of a flow layout: the bottom of the
    lowest open cell of each column (``is_open`` (nx, ny, nz) bool, ``bottom`` (nx, ny,
    nz) the cells' lower extents in m, as :class:`smcsim.flow.layout.Layout` holds them).
    Raises ``ValueError`` where a column has no open cell."""
    is_open = np.asarray(is_open, dtype=bool)
    if not is_open.any(axis=2).all():
        raise ValueError("every column needs an open cell to define the lower surface")
    return np.nanmin(np.where(is_open, np.asarray(bottom, dtype=float), np.nan), axis=2)
