"""Open cells, merged partial cells and velocity unknowns of the MAC grid at one stroke.

The cavity of a compression mold is, per grid column (i, j), one interval
``[z_lower(i, j), z_upper(i, j)]`` (both mold halves are height fields). A grid cell whose
open fraction ``theta`` is at least 1/2 is a *primary* cell; a partial cell with
``theta < 1/2`` at the bottom or top of a column is merged into its neighbour, so the
lowest primary cell of a column reaches down to ``z_lower`` and the highest up to
``z_upper``. Every open cell thus has an effective height between ``dz / 2`` and
``3 dz / 2``, volumes sum exactly to the open cavity volume, and no tiny cells arise while
the upper mold sweeps through the fixed grid (the FAVOR idea of fractional cells, with
the mold entering as a known rate of change of open volume).

Staggered (MAC) unknowns: ``u`` on x faces ``(nx + 1, ny, nz)``, ``v`` on y faces
``(nx, ny + 1, nz)``, ``w`` on z faces ``(nx, ny, nz + 1)``; pressure in fluid cells.
A face is an unknown when both its cells are open and at least one is fluid (faces
between fluid and air carry the free surface); faces next to a closed cell are walls
(zero normal velocity); the top of each column is the moving upper mold (``w`` given).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smcsim.core import validate

__all__ = ["Layout", "column_cells", "loose_cells", "owner_cells"]

SIDES = ("x-", "x+", "y-", "y+")


def column_cells(z_edges: np.ndarray, z_lower: np.ndarray, z_upper: np.ndarray, min_gap: float):
    """Open cells of every column and their effective vertical extents.

    ``z_edges`` (nz + 1,) grid plane heights in m; ``z_lower``, ``z_upper`` (nx, ny) the
    cavity bounds at the column centres in m; columns with a gap below ``min_gap`` (m)
    are closed. Returns ``(is_open, bottom, top, first, last)``: ``is_open`` (nx, ny, nz)
    bool, ``bottom``/``top`` (nx, ny, nz) effective extents in m (NaN where closed),
    ``first``/``last`` (nx, ny) the lowest and highest open level (-1 for closed columns).
    """
    zb, zt = z_edges[:-1], z_edges[1:]
    lo = np.maximum(z_lower[..., None], zb)
    hi = np.minimum(z_upper[..., None], zt)
    theta = np.clip(hi - lo, 0.0, None) / (zt - zb)
    is_open = theta >= 0.5
    gap = z_upper - z_lower
    lone = ~is_open.any(axis=-1) & (gap > min_gap)
    if np.any(lone):
        ii, jj = np.nonzero(lone)
        is_open[ii, jj, theta[ii, jj].argmax(axis=-1)] = True
    is_open &= (gap > min_gap)[..., None]
    nz = z_edges.size - 1
    has = is_open.any(axis=-1)
    first = np.where(has, is_open.argmax(axis=-1), -1)
    last = np.where(has, nz - 1 - is_open[..., ::-1].argmax(axis=-1), -1)
    bottom = np.where(is_open, zb, np.nan)
    top = np.where(is_open, zt, np.nan)
    ii, jj = np.nonzero(has)
    bottom[ii, jj, first[ii, jj]] = z_lower[ii, jj]
    top[ii, jj, last[ii, jj]] = z_upper[ii, jj]
    return is_open, bottom, top, first, last


def owner_cells(first: np.ndarray, last: np.ndarray, nz: int) -> np.ndarray:
    """Level of the open cell that owns each raw grid cell, (nx, ny, nz) int.

    A merged or closed cell at the bottom (top) of a column belongs to the lowest
    (highest) open cell; -1 in closed columns. Used to move the SMC volume of cells the
    mold has closed into the cell that now holds it, so no volume is ever lost.
    """
    k = np.arange(nz)
    owner = np.clip(k, first[..., None], last[..., None])
    return np.where(first[..., None] >= 0, owner, -1)


def loose_cells(fluid: np.ndarray, is_open: np.ndarray) -> tuple[np.ndarray, ...]:
    """Fluid cells with air on both sides along x, y and z: three (nx, ny, nz) bool masks.

    ``fluid``, ``is_open`` (nx, ny, nz) bool; air is an open cell that is not fluid (a
    closed cell or the grid's end is no air). Such a cell (a front cell that filled
    before the cells above and below it, say) shares no edge of four fluid cells with the
    SMC in the planes containing that axis, so its two face velocities along the axis
    could move together at no dissipation: a zero-energy mode of the velocity block.
    The solver does not let a front cell turn fluid while it would be loose, and the
    operator ties a loose cell to the SMC through its corner edges
    (:mod:`smcsim.flow.stokes`)."""
    fluid = np.asarray(fluid, dtype=bool)
    air = np.asarray(is_open, dtype=bool) & ~fluid
    masks = []
    for axis in range(3):
        width = [(0, 0)] * 3
        width[axis] = (1, 1)
        padded = np.pad(air, width, constant_values=False)
        lower = [slice(None)] * 3
        upper = [slice(None)] * 3
        lower[axis] = slice(None, -2)
        upper[axis] = slice(2, None)
        masks.append(fluid & padded[tuple(lower)] & padded[tuple(upper)])
    return tuple(masks)


@dataclass(frozen=True)
class Layout:
    """Open and fluid cells and the unknowns of one momentum solve (arrays in SI units).

    Attributes (shapes for a grid of nx x ny x nz cells, spacing dx, dy, dz in m):
    ``is_open``/``fluid`` (nx, ny, nz) bool; ``bottom``/``top`` (nx, ny, nz) effective
    cell extents in m; ``first``/``last`` (nx, ny) lowest/highest open level;
    ``volume`` (nx, ny, nz) open cell volume in m^3 (0 where closed);
    ``u_index``/``v_index``/``w_index`` index of each face unknown (-1: none), shapes
    (nx + 1, ny, nz), (nx, ny + 1, nz), (nx, ny, nz + 1); ``u_area``/``v_area`` face
    areas in m^2 and ``u_z``/``v_z`` face-centre heights in m; ``pressure_index``
    (nx, ny, nz) index of each fluid cell's pressure (-1: none).
    """

    spacing: tuple[float, float, float]
    is_open: np.ndarray
    fluid: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    first: np.ndarray
    last: np.ndarray
    volume: np.ndarray
    u_index: np.ndarray
    v_index: np.ndarray
    w_index: np.ndarray
    u_area: np.ndarray
    v_area: np.ndarray
    u_z: np.ndarray
    v_z: np.ndarray
    pressure_index: np.ndarray
    open_sides: frozenset[str] = frozenset()

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.is_open.shape

    @property
    def velocity_count(self) -> tuple[int, int, int]:
        """Numbers of u, v and w unknowns."""
        return (
            int((self.u_index >= 0).sum()),
            int((self.v_index >= 0).sum()),
            int((self.w_index >= 0).sum()),
        )

    @property
    def velocity_size(self) -> int:
        return sum(self.velocity_count)

    @property
    def pressure_size(self) -> int:
        return int(self.fluid.sum())

    @property
    def height(self) -> np.ndarray:
        """Effective cell heights (nx, ny, nz) in m, 0 where closed."""
        return np.where(self.is_open, self.top - self.bottom, 0.0)

    @classmethod
    def build(
        cls,
        spacing: tuple[float, float, float],
        z_edges: np.ndarray,
        z_lower: np.ndarray,
        z_upper: np.ndarray,
        fluid: np.ndarray,
        open_sides: frozenset[str] = frozenset(),
    ) -> Layout:
        """Layout for the cavity bounds (nx, ny) and the fluid cells (nx, ny, nz) bool.

        ``fluid`` cells that are not open are ignored; ``open_sides`` names the sides of
        the grid ({"x-", "x+", "y-", "y+"}) that are outlets instead of walls.
        """
        unknown = set(open_sides) - set(SIDES)
        if unknown:
            validate.one_of("open_sides", sorted(unknown)[0], SIDES)
        dx, dy, dz = spacing
        is_open, bottom, top, first, last = column_cells(z_edges, z_lower, z_upper, 1e-3 * dz)
        fluid = np.asarray(fluid, dtype=bool) & is_open
        height = np.where(is_open, top - bottom, 0.0)
        volume = height * dx * dy

        u_area, u_z, u_on = _lateral_faces(is_open, fluid, bottom, top, 0, open_sides)
        v_area, v_z, v_on = _lateral_faces(is_open, fluid, bottom, top, 1, open_sides)
        u_area *= dy
        v_area *= dx
        nx, ny, nz = is_open.shape
        w_on = np.zeros((nx, ny, nz + 1), dtype=bool)
        w_on[:, :, 1:-1] = (
            is_open[:, :, :-1] & is_open[:, :, 1:] & (fluid[:, :, :-1] | fluid[:, :, 1:])
        )

        counter = 0
        indices = []
        for on in (u_on, v_on, w_on):
            index = np.full(on.shape, -1, dtype=np.int64)
            index[on] = counter + np.arange(int(on.sum()))
            counter += int(on.sum())
            indices.append(index)
        pressure_index = np.full(fluid.shape, -1, dtype=np.int64)
        pressure_index[fluid] = np.arange(int(fluid.sum()))
        return cls(
            spacing=tuple(float(s) for s in spacing),
            is_open=is_open,
            fluid=fluid,
            bottom=bottom,
            top=top,
            first=first,
            last=last,
            volume=volume,
            u_index=indices[0],
            v_index=indices[1],
            w_index=indices[2],
            u_area=u_area,
            v_area=v_area,
            u_z=u_z,
            v_z=v_z,
            pressure_index=pressure_index,
            open_sides=frozenset(open_sides),
        )


def _lateral_faces(is_open, fluid, bottom, top, axis: int, open_sides):
    """Open heights (m), centre heights (m) and unknown flags of the x (axis 0) or y
    (axis 1) faces, shapes with n + 1 faces along ``axis``."""
    shape = list(is_open.shape)
    shape[axis] += 1
    height = np.zeros(shape)
    centre = np.full(shape, np.nan)
    on = np.zeros(shape, dtype=bool)
    inner = [slice(None)] * 3
    inner[axis] = slice(1, -1)
    inner = tuple(inner)
    low_side = [slice(None)] * 3
    high_side = [slice(None)] * 3
    low_side[axis] = slice(None, -1)
    high_side[axis] = slice(1, None)
    low_side, high_side = tuple(low_side), tuple(high_side)
    both = is_open[low_side] & is_open[high_side]
    lo = np.fmax(bottom[low_side], bottom[high_side])
    hi = np.fmin(top[low_side], top[high_side])
    overlap = np.where(both, np.clip(hi - lo, 0.0, None), 0.0)
    height[inner] = overlap
    centre[inner] = np.where(overlap > 0, 0.5 * (lo + hi), np.nan)
    on[inner] = (overlap > 0) & (fluid[low_side] | fluid[high_side])
    names = ("x-", "x+") if axis == 0 else ("y-", "y+")
    for name, face, cell in ((names[0], 0, 0), (names[1], -1, -1)):
        if name not in open_sides:
            continue
        face_slice = [slice(None)] * 3
        cell_slice = [slice(None)] * 3
        face_slice[axis] = face
        cell_slice[axis] = cell
        face_slice, cell_slice = tuple(face_slice), tuple(cell_slice)
        h = np.where(is_open[cell_slice], top[cell_slice] - bottom[cell_slice], 0.0)
        height[face_slice] = h
        centre[face_slice] = np.where(h > 0, 0.5 * (top[cell_slice] + bottom[cell_slice]), np.nan)
        on[face_slice] = fluid[cell_slice]
    return height, centre, on
