"""SMC transport of one flow step and the fill rules of the grid cells.

The SMC volume is stored per grid cell (m^3), with the extensive quantities that move with
it (mass kg, energy K kg, the mass from each stack). :func:`donor_cell_step` moves SMC
volume through the faces, donor-cell upwind (a fluid donor gives SMC only, an air donor its
fill fraction), which conserves the SMC volume exactly whatever the solver tolerance.
:func:`settle_cells` then hands the volume of cells the mold has closed (or merged) to the
open cell of the column that now contains them, passes overflows on
(:func:`_pass_on_overflow`) and applies the fill rules: a front cell becomes fluid once it
is full (to :data:`FILL_TOLERANCE`) and supported (:func:`_supported`); an incompressible
fluid cell that drained by more than :data:`DRAIN_TOLERANCE` is a front cell again. SMC
above a cell's volume that finds no front cell to go to stays and is demanded as extra
outflow in the next solve (as is a deficit, as inflow: :func:`demanded_outflow`), so fluid
cells stay full.
"""

from __future__ import annotations

import numpy as np

from smcsim.flow.layout import Layout, column_cells, loose_cells, owner_cells

__all__ = [
    "DRAIN_TOLERANCE",
    "FILL_TOLERANCE",
    "OVERFLOW_PASSES",
    "ROUNDING",
    "demanded_outflow",
    "donor_cell_step",
    "settle_cells",
]


FILL_TOLERANCE = 1e-6
"""A cell whose SMC volume reaches (1 - FILL_TOLERANCE) of its open volume is fluid. (A
lower threshold, with partly filled cells in the solve, smears the front: the fluid
region then runs ahead of the SMC; waiting for full cells costs an O(dx / X) force
error instead, which falls with the grid.)"""
DRAIN_TOLERANCE = 0.05
"""An incompressible fluid cell that has lost more than this fraction of its SMC (it
drains through a free surface) leaves the fluid; otherwise its correction
``excess / last_step`` would grow as the step shrinks and run away."""
OVERFLOW_PASSES = 32
"""Passes of :func:`_pass_on_overflow` (an overflow moves at most this many cells)."""
ROUNDING = 1e-12
"""An overflow below this fraction of a cell's volume is rounding: it stays in the cell (the
solve does not demand it either) instead of being chased through every pass."""


def demanded_outflow(layout: Layout, smc_volume: np.ndarray, last_step: float) -> np.ndarray:
    """Extra outflow (nx, ny, nz) m^3/s that the next incompressible solve demands of each
    fluid cell: its SMC volume above (or, negative, below) its open volume, emptied over
    ``last_step`` s; excesses within ROUNDING of the cell's volume are no demand."""
    excess = np.where(layout.fluid, smc_volume - layout.volume, 0.0)
    excess[np.abs(excess) <= ROUNDING * layout.volume] = 0.0  # rounding is no demand
    return excess / last_step


def donor_cell_step(
    layout: Layout,
    smc_volume: np.ndarray,
    extras: np.ndarray,
    u: np.ndarray,
    dt: float,
    cell_area: float,
):
    """Move SMC with the face velocities ``u`` (n_u,) m/s of ``layout`` for ``dt`` s.

    ``smc_volume`` (nx, ny, nz) m^3 and ``extras`` (n, nx, ny, nz) the extensive quantities
    per cell (kg, K kg, kg per stack; updated in place), which move at the donor's values
    per m^3 of SMC; ``cell_area`` m^2 the area of a horizontal face. Returns the new
    volume, ``extras``, what left the grid through open sides (3,) (volume m^3, mass kg,
    energy K kg) and the inflows per axis ``[(low, high), ...]``: the SMC volumes (nx, ny,
    nz) m^3 that entered each cell through its low and its high face."""
    volume = smc_volume.copy()
    specific = np.divide(
        extras, volume, out=np.zeros(extras.shape), where=volume > 0
    )  # per m^3 of SMC: density, density * temperature
    fill = np.divide(smc_volume, layout.volume, out=np.zeros(layout.shape), where=layout.volume > 0)
    fill = np.where(layout.fluid, 1.0, np.clip(fill, 0.0, 1.0))
    lost = np.zeros(3)
    inflows = []
    for axis, (index, area) in enumerate(
        (
            (layout.u_index, layout.u_area),
            (layout.v_index, layout.v_area),
            (layout.w_index, np.full(layout.w_index.shape, cell_area)),
        )
    ):
        gone, low, high = _transport(volume, extras, fill, specific, index, area, u, dt, axis)
        lost += gone
        inflows.append((low, high))
    return volume, extras, lost, inflows


def settle_cells(
    volume: np.ndarray,
    extras: np.ndarray,
    fluid: np.ndarray,
    z_lower: np.ndarray,
    z_upper: np.ndarray,
    spacing: tuple[float, float, float],
    z_edges: np.ndarray,
    inflows,
    compressible: bool,
    capacity: np.ndarray | None = None,
):
    """Hand the SMC of cells the mold has closed or merged to the open cell of their
    column, pass overflows on, and mark full cells fluid (fluid stays fluid).

    ``volume`` (nx, ny, nz) m^3, ``extras`` (n, nx, ny, nz) and ``fluid`` (nx, ny, nz) bool
    before the hand-over; ``z_lower``, ``z_upper`` (nx, ny) m the cavity bounds now,
    ``spacing`` (dx, dy, dz) m and ``z_edges`` (nz + 1,) m of the grid; ``inflows`` of
    :func:`donor_cell_step` (None: no overflow passes, for an initial state). Returns the
    volume, the extras, the fluid cells and the layout of the cavity (its geometry; its
    fluid cells are those before this fill). A ``compressible`` SMC fills its fluid cells
    whatever its density: their SMC volume is set to the open volume (the mass is what is
    conserved). ``capacity`` (nx, ny, nz) m^3, the open volumes of the layout the SMC was
    transported on (None for an initial state): a compressible fluid cell into which the
    mold merged front cells whose air (capacity minus SMC volume) exceeds
    :data:`DRAIN_TOLERANCE` of the merged volume is a front cell again (kept fluid, it would
    fill that air at once by lowering its density: a tension of that order of the bulk
    modulus, which at high fiber content held SMC at tens of m/s and tore a run's steps
    down to 1e-5 s)."""
    is_open, _, _, first, last = column_cells(z_edges, z_lower, z_upper, 1e-3 * spacing[2])
    owner = owner_cells(first, last, volume.shape[2])
    held = volume.sum(axis=2) > 0
    if np.any(held & (first < 0)):
        raise ValueError("the mold closed a column that still holds SMC")
    ii, jj, kk = np.nonzero(owner >= 0)
    target = (ii, jj, owner[ii, jj, kk])
    moved = np.zeros_like(volume)
    np.add.at(moved, target, volume[ii, jj, kk])
    carried = np.zeros_like(extras)
    for q in range(extras.shape[0]):
        np.add.at(carried[q], target, extras[q][ii, jj, kk])
    owned = np.zeros(volume.shape, dtype=bool)
    np.logical_or.at(owned, target, fluid[ii, jj, kk])
    layout = Layout.build(spacing, z_edges, z_lower, z_upper, owned)
    if inflows is not None:
        moved, carried = _pass_on_overflow(moved, carried, layout, inflows)
    full = moved >= (1.0 - FILL_TOLERANCE) * layout.volume
    kept = owned
    if not compressible:  # a fluid cell that drained (free surface) is a front cell again
        kept = owned & (moved >= (1.0 - DRAIN_TOLERANCE) * layout.volume)
    elif capacity is not None:  # ... and one that took in the air of a partly filled cell
        air = np.zeros_like(volume)
        front = ~fluid[ii, jj, kk]
        np.add.at(
            air,
            tuple(t[front] for t in target),
            np.clip(capacity[ii, jj, kk][front] - volume[ii, jj, kk][front], 0.0, None),
        )
        kept = owned & (air <= DRAIN_TOLERANCE * layout.volume)
    fluid = _supported(kept & is_open, full & (moved > 0) & is_open, is_open)
    if compressible:
        moved = np.where(fluid, layout.volume, moved)
    return moved, carried, fluid, layout


def _supported(kept: np.ndarray, candidates: np.ndarray, is_open: np.ndarray) -> np.ndarray:
    """Fluid cells after a fill: ``kept`` (nx, ny, nz) bool the cells that stay fluid,
    ``candidates`` the full front cells and ``is_open`` the open cells. A candidate that
    would be loose (air on both sides along an axis, :func:`smcsim.flow.layout.loose_cells`)
    waits until a neighbour fills: it would otherwise add a zero-energy mode to the momentum solve.
    Dropping one candidate can loosen another, so this repeats until nothing changes."""
    candidates = candidates & ~kept
    waiting = np.zeros_like(candidates)
    while True:
        fluid = kept | (candidates & ~waiting)
        loose = np.logical_or.reduce(loose_cells(fluid, is_open))
        newly = loose & candidates & ~waiting
        if not np.any(newly):
            return fluid
        waiting |= newly


def _transport(volume, extras, fill, specific, index, area, u, dt, axis):
    """Donor-cell SMC transport through the faces of one axis, in place on ``volume``
    (nx, ny, nz) m^3 and ``extras`` (n, nx, ny, nz) (mass kg, energy K kg), which move
    at the donor's ``specific`` values per m^3 of SMC. Returns what left the grid through
    open sides (volume m^3, then the extras) and the SMC volumes that entered each cell
    through its low and its high face (nx, ny, nz) m^3."""
    on = index >= 0
    flux = np.zeros(index.shape)
    flux[on] = u[index[on]] * area[on] * dt
    n = volume.shape[axis]
    width = [(1, 1) if a == axis else (0, 0) for a in range(3)]
    lo = [slice(None)] * 3
    hi = [slice(None)] * 3
    lo[axis] = slice(None, -1)
    hi[axis] = slice(1, None)
    lo, hi = tuple(lo), tuple(hi)
    forward = flux > 0
    padded_fill = np.pad(fill, width)
    smc = flux * np.where(forward, padded_fill[lo], padded_fill[hi])
    # face i + 1 is the high face of cell i, face i its low face
    volume -= smc[hi]
    volume += smc[lo]
    first = [slice(None)] * 3
    last = [slice(None)] * 3
    first[axis] = 0
    last[axis] = n
    first, last = tuple(first), tuple(last)
    lost = [float(np.sum(smc[last]) - np.sum(smc[first]))]
    for quantity, value in zip(extras, specific, strict=True):
        padded = np.pad(value, width)
        carried = smc * np.where(forward, padded[lo], padded[hi])
        quantity -= carried[hi]
        quantity += carried[lo]
        lost.append(float(np.sum(carried[last]) - np.sum(carried[first])))
    inflow_low = np.clip(smc[lo], 0.0, None)  # entering cell i through face i
    inflow_high = np.clip(-smc[hi], 0.0, None)  # entering through face i + 1
    return np.array(lost[:3]), inflow_low, inflow_high


def _pass_on_overflow(volume: np.ndarray, extras: np.ndarray, layout: Layout, inflows):
    """Move the SMC above the open volume of front cells (not fluid) on to their open,
    non-fluid neighbours: in the directions the SMC came in (weights: the inflow through
    each face, continued through the opposite face), or, where that way is blocked (a
    wall, a fluid cell), equally to every open non-fluid neighbour; later passes continue
    in the direction of the previous transfer. What finds no such neighbour stays (the
    next solve demands it as extra outflow). The ``extras`` (mass, energy) move with the
    volume at the giving cell's values per volume. Conservative: returns new arrays.

    An overflow moves one cell per pass, so each pass works on the box around the cells
    that hold an excess, widened by one cell, instead of the whole grid."""
    volume, extras = volume.copy(), extras.copy()
    shape = volume.shape
    whole = tuple((0, n) for n in shape)
    receiver = layout.is_open & ~layout.fluid
    # reachable[d]: the neighbour in direction d = (axis, step) can receive
    directions = [(axis, step) for axis in range(3) for step in (1, -1)]
    reachable = [_shifted(receiver, axis, -step) for axis, step in directions]
    # an excess with no receiving neighbour never moves (the receivers do not change in
    # the passes): leaving it out changes no transfer and ends the passes early
    mobile = receiver & np.logical_or.reduce(reachable)
    rounding = ROUNDING * layout.volume  # an excess this small is rounding: it stays
    excess = np.where(mobile, np.clip(volume - layout.volume, 0.0, None), 0.0)
    excess[excess <= rounding] = 0.0
    excess_box = whole
    if not np.any(excess > 0):
        return volume, extras
    weights = [w for low, high in inflows for w in (low, high)]
    weights_box = whole
    for _ in range(OVERFLOW_PASSES):
        inner = _bounds(excess > 0, excess_box)
        if inner is None:
            break
        box = tuple((max(lo - 1, 0), min(hi + 1, n)) for (lo, hi), n in zip(inner, shape,
              strict=True))  # fmt: skip
        region = tuple(slice(lo, hi) for lo, hi in box)
        excess = _take(excess, excess_box, box)
        masked = [np.where(ok[region], _take(w, weights_box, box), 0.0) for w, ok in zip(weights,
                  reachable, strict=True)]  # fmt: skip
        total = sum(masked)
        blocked = total <= 0
        masked = [np.where(blocked, ok[region].astype(float), w) for w, ok in zip(masked,
                  reachable, strict=True)]  # fmt: skip
        total = sum(masked)
        share = np.divide(excess, total, out=np.zeros_like(excess), where=total > 0)
        held = volume[region]  # views: updated in place
        carried = extras[(slice(None), *region)]
        specific = np.divide(carried, held, out=np.zeros_like(carried), where=held > 0)
        next_weights = []
        for (axis, step), w in zip(directions, masked, strict=True):
            given = share * w
            arrived = _shifted(given, axis, step)
            held += arrived - given
            for quantity, value in zip(carried, specific, strict=True):
                quantity += _shifted(given * value, axis, step) - given * value
            next_weights.append(arrived)
        weights, weights_box = next_weights, box
        excess = np.where(mobile[region], np.clip(held - layout.volume[region], 0.0, None),
                          0.0)  # fmt: skip
        excess[excess <= rounding[region]] = 0.0
        excess_box = box
    return volume, extras


def _bounds(mask: np.ndarray, box: tuple[tuple[int, int], ...]):
    """Grid index bounds ``((lo, hi), ...)`` (hi exclusive) of the True cells of ``mask``,
    the part ``box`` of the grid; None when there is none."""
    hits = np.nonzero(mask)
    if hits[0].size == 0:
        return None
    return tuple((int(h.min()) + lo, int(h.max()) + 1 + lo) for h, (lo, _) in zip(hits, box,
                 strict=True))  # fmt: skip


def _take(array: np.ndarray, array_box, box) -> np.ndarray:
    """The part ``box`` of a field given on the part ``array_box`` of the grid (zero where
    ``array_box`` does not reach)."""
    if array_box == box:
        return array
    out = np.zeros(tuple(hi - lo for lo, hi in box))
    overlap = [(max(a, b), min(c, d)) for (a, c), (b, d) in zip(array_box, box, strict=True)]
    if any(lo >= hi for lo, hi in overlap):
        return out
    target = tuple(slice(lo - b, hi - b) for (lo, hi), (b, _) in zip(overlap, box, strict=True))
    source = tuple(
        slice(lo - a, hi - a) for (lo, hi), (a, _) in zip(overlap, array_box, strict=True)
    )
    out[target] = array[source]
    return out


def _shifted(array: np.ndarray, axis: int, step: int) -> np.ndarray:
    """``array`` moved by ``step`` cells along ``axis``, zero-filled (no wrap-around)."""
    out = np.zeros_like(array)
    source = [slice(None)] * 3
    target = [slice(None)] * 3
    if step > 0:
        source[axis], target[axis] = slice(None, -step), slice(step, None)
    else:
        source[axis], target[axis] = slice(-step, None), slice(None, step)
    out[tuple(target)] = array[tuple(source)]
    return out
