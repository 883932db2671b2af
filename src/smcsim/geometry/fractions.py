"""Open volume and face-area fractions of grid cells at stroke s (the FAVOR idea).

Each cell footprint is sub-sampled with ``samples x samples`` columns at the centres of a
regular sub-raster. Per column (x, y) the cavity is the interval ``[z_l, z_u]`` with
``z_u = z_u0 - s`` clipped to ``>= z_l`` (equal outside the outline), and its open length
in a cell ``[z_bot, z_top]`` of height dz is

    l = clip(min(z_u, z_top) - max(z_l, z_bot), 0, dz).

* volume fraction ``V = mean_columns(l) / dz`` (nx, ny, nz);
* x and y face fractions: the same, sampled with ``samples`` columns along the face;
* z face fraction: the share of ``samples^2`` columns with ``z_l <= z_face <= z_u`` and
  ``z_u > z_l``;
* rate ``dV/ds = mean_columns(dl/ds) / dz`` with ``dl/ds = -1`` where
  ``z_bot < z_u <= z_top`` and ``z_u > z_l``, else 0 — the exact derivative of the sampled
  ``V`` (at a cell edge the one for increasing stroke, as the mold closes), so the moving
  mold conserves mass exactly. ``dV/ds <= 0``.

Surface heights within ``1e-9 dz`` of a z cell edge are moved onto the edge, so that
rounding in the interpolation or in the grid spacing cannot open or close a face or move
the rate into the cell next to it. For flat plates every column is the same, so all
fractions are exact. Inserts (disjoint
boxes) close their volume: per column the open length of ``[max(z_l, b), min(z_u, t)]``
(insert from b to t, where the column lies in its closed footprint) is subtracted, and a
face lying on an insert's surface is closed. The column bounds the flow solver sees
(:func:`column_bounds`) take inserts that rest on the lower mold
(:func:`~smcsim.geometry.charges.check_charges`) as a raised lower surface,
``z_l = max(z_l, t)`` in the footprint, with the same footprint test. All lengths in m,
stroke in m.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from smcsim.core import validate
from smcsim.geometry.charges import Charge, Insert, check_inserts_disjoint
from smcsim.geometry.grid import CartesianGrid
from smcsim.geometry.mold import Mold

__all__ = [
    "cell_open_fraction_rates",
    "cell_open_fractions",
    "column_bounds",
    "face_open_fractions",
    "stack_fractions",
]

_SNAP = 1e-9
"""Relative distance (of dz) within which a surface height is moved onto a z cell edge."""


def _sub_centres(grid: CartesianGrid, axis: int, samples: int) -> list[np.ndarray]:
    """For each sub-sample index, the coordinates (n,) of that sub-column in every cell."""
    edges = grid.face_coordinates(axis)[:-1]
    step = grid.spacing[axis]
    return [edges + step * (index + 0.5) / samples for index in range(samples)]


def _columns(mold: Mold, grid: CartesianGrid, stroke: float, x, y):
    """``(z_lower, z_upper)`` of the cavity at broadcast ``x``, ``y``, snapped to the z cell
    edges within ``1e-9 dz``."""
    origin, spacing = grid.origin[2], grid.spacing[2]
    snapped = []
    for height in mold.cavity_bounds(x, y, stroke):
        edge = origin + spacing * np.rint((height - origin) / spacing)
        snapped.append(np.where(np.abs(height - edge) <= _SNAP * spacing, edge, height))
    return tuple(snapped)


def _open_length(lower, upper, bottom, top) -> np.ndarray:
    """Length (..., nz) of ``[lower, upper]`` (...) inside the cells ``[bottom, top]`` (nz,)."""
    length = np.minimum(upper[..., None], top) - np.maximum(lower[..., None], bottom)
    return np.maximum(length, 0.0)


def _in_footprint(box: Insert | Charge, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mask of the columns at ``x``, ``y`` in the closed footprint of ``box`` (a box's
    rectangle, a :class:`PolygonStack`'s polygon)."""
    return box.contains(x, y)


def _column_open_length(mold, grid, stroke, x, y, inserts) -> np.ndarray:
    """Open length (nxc, nyc, nz) of the columns at ``x (nxc, 1)``, ``y (1, nyc)``."""
    z_edges = grid.face_coordinates(2)
    bottom, top = z_edges[:-1], z_edges[1:]
    lower, upper = _columns(mold, grid, stroke, x, y)
    length = _open_length(lower, upper, bottom, top)
    for insert in inserts:
        covered = _in_footprint(insert, x, y)
        blocked_low = np.maximum(lower, insert.origin[2])
        blocked_high = np.where(covered, np.minimum(upper, insert.top_corner[2]), blocked_low)
        length -= _open_length(blocked_low, blocked_high, bottom, top)
    return length


def _checked(mold: Mold, stroke: float, samples: int, inserts: Sequence[Insert]):
    check_inserts_disjoint(mold, inserts)
    return validate.non_negative("stroke", stroke, "m"), validate.integer_in_range(
        "samples", samples, lower=1
    )


def cell_open_fractions(
    mold: Mold,
    grid: CartesianGrid,
    stroke: float = 0.0,
    samples: int = 4,
    inserts: Sequence[Insert] = (),
) -> np.ndarray:
    """Open volume fraction (nx, ny, nz) in [0, 1] of every cell at ``stroke`` (m)."""
    stroke, samples = _checked(mold, stroke, samples, inserts)
    total = np.zeros(grid.shape)
    for x in _sub_centres(grid, 0, samples):
        for y in _sub_centres(grid, 1, samples):
            total += _column_open_length(mold, grid, stroke, x[:, None], y[None, :], inserts)
    return np.clip(total / (samples**2 * grid.spacing[2]), 0.0, 1.0)


def face_open_fractions(
    mold: Mold,
    grid: CartesianGrid,
    stroke: float = 0.0,
    samples: int = 4,
    inserts: Sequence[Insert] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open area fractions in [0, 1] of the x faces (nx + 1, ny, nz), y faces
    (nx, ny + 1, nz) and z faces (nx, ny, nz + 1) at ``stroke`` (m)."""
    stroke, samples = _checked(mold, stroke, samples, inserts)
    dz = grid.spacing[2]
    x_faces, y_faces = grid.face_coordinates(0), grid.face_coordinates(1)
    area_x = np.zeros((grid.shape[0] + 1, grid.shape[1], grid.shape[2]))
    area_y = np.zeros((grid.shape[0], grid.shape[1] + 1, grid.shape[2]))
    for y in _sub_centres(grid, 1, samples):
        area_x += _column_open_length(mold, grid, stroke, x_faces[:, None], y[None, :], inserts)
    for x in _sub_centres(grid, 0, samples):
        area_y += _column_open_length(mold, grid, stroke, x[:, None], y_faces[None, :], inserts)
    z_faces = grid.face_coordinates(2)
    area_z = np.zeros((grid.shape[0], grid.shape[1], grid.shape[2] + 1))
    for x in _sub_centres(grid, 0, samples):
        for y in _sub_centres(grid, 1, samples):
            lower, upper = _columns(mold, grid, stroke, x[:, None], y[None, :])
            crossed = (lower[..., None] <= z_faces) & (z_faces <= upper[..., None])
            crossed &= (upper > lower)[..., None]
            for insert in inserts:
                covered = _in_footprint(insert, x[:, None], y[None, :])[..., None]
                crossed &= ~(
                    covered & (insert.origin[2] <= z_faces) & (z_faces <= insert.top_corner[2])
                )
            area_z += crossed
    return (
        np.clip(area_x / (samples * dz), 0.0, 1.0),
        np.clip(area_y / (samples * dz), 0.0, 1.0),
        area_z / samples**2,
    )


def cell_open_fraction_rates(
    mold: Mold,
    grid: CartesianGrid,
    stroke: float = 0.0,
    samples: int = 4,
    inserts: Sequence[Insert] = (),
) -> np.ndarray:
    """d(open volume fraction)/d(stroke) (nx, ny, nz) in 1/m (<= 0) at ``stroke`` (m), the
    exact (right) derivative of :func:`cell_open_fractions` with the same ``samples``."""
    stroke, samples = _checked(mold, stroke, samples, inserts)
    z_edges = grid.face_coordinates(2)
    bottom, top = z_edges[:-1], z_edges[1:]
    moving = np.zeros(grid.shape)
    for x in _sub_centres(grid, 0, samples):
        for y in _sub_centres(grid, 1, samples):
            lower, upper = _columns(mold, grid, stroke, x[:, None], y[None, :])
            in_cell = (bottom < upper[..., None]) & (upper[..., None] <= top)
            open_column = (upper > lower)[..., None]
            moving += in_cell & open_column
            for insert in inserts:
                covered = _in_footprint(insert, x[:, None], y[None, :])
                inside = covered & (upper > np.maximum(lower, insert.origin[2]))
                inside &= upper <= insert.top_corner[2]
                moving -= in_cell & inside[..., None]
    return -moving / (samples**2 * grid.spacing[2])


_COLUMN_POSITIONS = {
    "cells": (CartesianGrid.cell_centers, CartesianGrid.cell_centers),
    "x_faces": (CartesianGrid.face_coordinates, CartesianGrid.cell_centers),
    "y_faces": (CartesianGrid.cell_centers, CartesianGrid.face_coordinates),
}


def _on_inserts(lower, upper, x, y, inserts: Sequence[Insert]):
    """The bounds ``(z_lower, z_upper)`` (m) of the columns at broadcast ``x``, ``y`` with
    the lower bound raised onto the top of each insert whose closed footprint holds the
    column, ``z_lower = max(z_lower, top)``, clipped to ``<= z_upper`` (a column closed by
    an insert that reaches the upper mold has no gap)."""
    for insert in inserts:
        covered = _in_footprint(insert, x, y)
        raised = np.minimum(np.maximum(lower, insert.top_corner[2]), upper)
        lower = np.where(covered, raised, lower)
    return lower, upper


def column_bounds(
    mold: Mold,
    grid: CartesianGrid,
    stroke: float = 0.0,
    where: str = "cells",
    inserts: Sequence[Insert] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """``(z_lower, z_upper)`` (m) of the cavity at the column centres (``"cells"``,
    (nx, ny)), the x face centres (``"x_faces"``, (nx + 1, ny)) or the y face centres
    (``"y_faces"``, (nx, ny + 1)); ``z_upper >= z_lower``, equal outside the outline.

    ``inserts`` rest on the lower mold (as :func:`~smcsim.geometry.charges.check_charges`
    requires; a floating one would hide the cavity below it): at the positions in an
    insert's closed footprint (the test of the open fractions, so cell and face bounds
    agree) ``z_lower = max(z_lower, insert top)``, at most ``z_upper``. The solver then
    meets the insert's sides as steps of the lower surface between columns, fixed walls."""
    positions = _COLUMN_POSITIONS[validate.one_of("where", where, tuple(_COLUMN_POSITIONS))]
    stroke = validate.non_negative("stroke", stroke, "m")
    check_inserts_disjoint(mold, inserts)
    x, y = positions[0](grid, 0)[:, None], positions[1](grid, 1)[None, :]
    lower, upper = mold.cavity_bounds(x, y, stroke)
    return _on_inserts(lower, upper, x, y, inserts)


def stack_fractions(
    mold: Mold,
    grid: CartesianGrid,
    stacks: Sequence[Charge],
    stroke: float = 0.0,
    samples: int = 4,
    inserts: Sequence[Insert] = (),
) -> np.ndarray:
    """Volume fraction (len(stacks), nx, ny, nz) of every cell filled by each stack placed at
    ``stroke`` (m): per column the length of ``[max(z_l, z_0), min(z_u, z_0 + l_z)]`` in the
    cell, where the column lies in the stack's footprint (``z_0 = z_l + origin[2]`` for a
    draped stack, with ``z_l``, ``z_u`` of the cell's centre: the cavity the flow solver
    sees, :func:`column_bounds` with the resting ``inserts``, so a draped stack that spans
    the gap fills its open cells exactly). A
    :class:`~smcsim.geometry.charges.PolygonStack` fills the columns in its polygon."""
    stroke, samples = (
        validate.non_negative("stroke", stroke, "m"),
        validate.integer_in_range("samples", samples, lower=1),
    )
    check_inserts_disjoint(mold, inserts)
    z_edges = grid.face_coordinates(2)
    bottom, top = z_edges[:-1], z_edges[1:]
    filled = np.zeros((len(stacks), *grid.shape))
    x_centres, y_centres = grid.cell_centers(0)[:, None], grid.cell_centers(1)[None, :]
    centres = _on_inserts(
        *_columns(mold, grid, stroke, x_centres, y_centres), x_centres, y_centres, inserts
    )
    for x in _sub_centres(grid, 0, samples):
        for y in _sub_centres(grid, 1, samples):
            sampled = _columns(mold, grid, stroke, x[:, None], y[None, :])
            for index, stack in enumerate(stacks):
                # a draped stack follows the cavity the flow solver sees (the column
                # bounds at the cell centres), so it fills whole open cells where it
                # spans the gap; a box is cut by the sub-sampled surfaces
                lower, upper = centres if stack.draped else sampled
                covered = _in_footprint(stack, x[:, None], y[None, :])
                stack_bottom, stack_top = stack.z_range(lower)
                low = np.maximum(lower, stack_bottom)
                high = np.where(covered, np.minimum(upper, stack_top), low)
                filled[index] += _open_length(low, high, bottom, top)
    return np.clip(filled / (samples**2 * grid.spacing[2]), 0.0, 1.0)
