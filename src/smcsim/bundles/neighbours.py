"""Contact candidates of bundle segments: a cell list over segment midpoints (thesis 5.4).

Two segments can touch only if their midpoints are close: segments of lengths l1, l2 and
thicknesses d1, d2 within a surface gap h of each other have midpoints at most
``(l1 + l2) / 2 + (d1 + d2) / 2 + h`` apart, so that sum is the ``cutoff`` a caller passes.
:class:`SegmentNeighbours` returns the candidate pairs ``(i, j)``, ``i < j``, with
``|x_i - x_j| <= cutoff`` for the midpoints ``x`` (m). Two segments of one bundle whose
numbers differ by one share a node and are never candidates; segments of one bundle
further apart are (a bundle may fold onto itself).

Verlet list: a build collects the pairs within ``cutoff + skin`` of the midpoints ``x0``
at that time. While every midpoint stays within ``skin / 2`` of ``x0``, a pair now within
``cutoff`` was within ``cutoff + skin`` at the build (triangle inequality), so filtering the
stored list by the current distance is exact; a larger move, another segment count or
other bundle numbers trigger a new build.

A build sorts the segments by cell (counting sort over a grid of cells at least half the
radius ``cutoff + skin`` wide), so the coordinates of neighbouring cells lie contiguously
in memory, and visits each cell's half shell (the rest of the cell and 62 of the 124 cells
within two cells), so every pair is examined once; the half shell holds about 8 r^3 of
volume, against 13.5 r^3 with cells of the full radius. Kernels (numba, parallel over
blocks of cells): count the pairs of each segment, prefix sum, fill the stored rows, emit
the (P, 2) pairs; the loops are branch free (every candidate is written, the write position
advances only for kept ones), as whether a candidate is kept is unpredictable.

Segment-distance list (:meth:`SegmentNeighbours.segment_pairs`): the pairs whose axis
segments (closest points, Ericson clamping: the kernel of :mod:`smcsim.bundles.contacts`)
are at most ``reach`` apart. Midpoints within the contact cutoff are a much coarser test:
for 2.5 mm segments 0.2 mm thick at 10 % fibers about one midpoint candidate in 17
interacts. Let ``R = reach + skin`` (plus a rounding margin). A pair within R has midpoints
at most ``h1 + h2 + R`` apart (h the half lengths) and, along each axis, at most the half
extents ``|d1_x| / 2 + |d2_x| / 2 + R`` apart (d the directions): the box test, both
necessary. The cells are at least the largest extent ``max |d_x|`` plus R wide along each
axis (flat cells along z for planar segments), so a pair passing the box test lies within
one cell per axis; a build visits each cell's half shell (the rest of the cell, the next
cell in x and 4 of the 8 neighbouring x-rows), counts the pairs passing the box test
(branch free), then writes them (branch free), computes their exact distances and keeps
those within R in place, compacts the rows and emits the pairs within ``reach``.

The distance of two segments changes by at most the sum of the largest end point
displacements of the two: each point of a segment is a convex combination of its end
points, so it moves by at most the larger of their moves, for every pair of parameters
(s, t) and so for the minimum. While every end point stays within ``skin / 2`` of its
position at the build, a pair now within ``reach`` was within ``reach + skin`` at the
build, so filtering the stored list by the current exact distance (count, prefix sum, fill,
in parallel) is exact; a larger move, another segment count, other bundle numbers or
another reach trigger a new build. The rounding margin covers the kernel's error (about
1.5e-8 times the length for segments it treats as parallel, round-off elsewhere). numba's
cache does not see edits of the imported closest-point kernel: clear ``__pycache__`` after
changing it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from smcsim._parallel import batch_threads
from smcsim.bundles.contacts import _at, _closest, _dot, _minus

__all__ = ["SegmentNeighbours"]

_EPS = np.finfo(float).eps
_MAX_SEGMENTS = np.iinfo(np.int32).max
_CELLS_PER_SEGMENT = 2
"""The grid has at most this many cells per segment (coarser cells for sparse sets)."""
_REACH = 2
"""Cells are at least radius / _REACH wide, so a pair lies within _REACH cells per axis."""
_SEGMENT_REACH = 1
"""The same for the cells of :meth:`SegmentNeighbours.segment_pairs`."""
_CELLS_PER_BLOCK = 64
"""Cells per parallel work item of the search."""


def _grid(midpoints: NDArray[np.float64], size: float | NDArray[np.float64], bounds=None):
    """Lower corner (3,), inverse cell widths (3,) and cell counts (3,) of a grid covering
    the midpoints with cells no smaller than ``size`` (a scalar or one per axis (3,));
    ``bounds``: the midpoints' (low, high) corners where known."""
    low, high = (midpoints.min(axis=0), midpoints.max(axis=0)) if bounds is None else bounds
    extent = high - low
    scale = float(np.max(np.abs(np.concatenate([low, high]))))
    # a margin over the rounding of (x - low) * inverse keeps every pair within reach in
    # neighbouring cells
    width = size * (1.0 + 1e-9) + 16.0 * _EPS * scale
    limit = max(1, _CELLS_PER_SEGMENT * len(midpoints))
    while True:
        dims = np.maximum(1.0, np.floor(extent / width))
        if np.prod(dims) <= limit:
            break
        width *= (np.prod(dims) / limit) ** (1.0 / 3.0) * 1.01
    inverse = np.where(extent > 0.0, dims / np.where(extent > 0.0, extent, 1.0), 0.0)
    return low, inverse, dims.astype(np.int64)


@njit(cache=True)
def _sort_by_cell(midpoints, bundle, low, inverse, dims):
    """Counting sort of the segments by cell ``cx + nx (cy + ny cz)`` (serial: O(S),
    a few percent of the search).

    Returns ``order`` (S,) (segment at each sorted position), ``cell_start`` (cells + 1,),
    the sorted coordinates ``xs, ys, zs`` (S,) and ``before``, ``after`` (S,): the sorted
    positions of the previous and the next segment of the same bundle (-1 if none)."""
    n = midpoints.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    cells = nx * ny * nz
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(nx - 1, max(0, np.int64((midpoints[i, 0] - low[0]) * inverse[0])))
        cy = min(ny - 1, max(0, np.int64((midpoints[i, 1] - low[1]) * inverse[1])))
        cz = min(nz - 1, max(0, np.int64((midpoints[i, 2] - low[2]) * inverse[2])))
        cell_of[i] = cx + nx * (cy + ny * cz)
    cell_start = np.zeros(cells + 1, dtype=np.int64)
    for i in range(n):
        cell_start[cell_of[i] + 1] += 1
    for c in range(cells):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    rank = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        rank[i] = fill[c]
        fill[c] += 1
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    before = np.empty(n, dtype=np.int64)
    after = np.empty(n, dtype=np.int64)
    for k in range(n):
        i = order[k]
        xs[k] = midpoints[i, 0]
        ys[k] = midpoints[i, 1]
        zs[k] = midpoints[i, 2]
        before[k] = rank[i - 1] if i > 0 and bundle[i - 1] == bundle[i] else -1
        after[k] = rank[i + 1] if i + 1 < n and bundle[i + 1] == bundle[i] else -1
    return order, cell_start, xs, ys, zs, before, after


@njit(cache=True, inline="always")
def _visit(xs, ys, zs, k, first, stop, skips, radii2, fill, partners, slots):
    """Pairs of sorted position k with ``first .. stop - 1``: counts them (``fill = False``)
    or writes them (``fill = True``); returns the advanced ``slots``.

    ``skips``: the chain neighbours of k; ``radii2``: squared build radius and cutoff;
    ``slots = (r, r_end, c)``: next and end slot of k's row in ``partners`` (sorted
    positions k2 within the radius, stored as ``~k2 < 0`` beyond the cutoff) and the count
    within the cutoff. Every position is written and the slot advances only for kept ones
    (branch free); a write at the row's end goes to the spare last slot."""
    x, y, z = xs[k], ys[k], zs[k]
    radius2, cutoff2 = radii2
    r, r_end, c = slots
    spare = partners.shape[0] - 1
    for k2 in range(first, stop):
        dx = xs[k2] - x
        dy = ys[k2] - y
        dz = zs[k2] - z
        d2 = dx * dx + dy * dy + dz * dz
        keep = (d2 <= radius2) & (k2 != skips[0]) & (k2 != skips[1])
        inside = d2 <= cutoff2
        if fill:
            partners[r if r < r_end else spare] = k2 if inside else ~k2
        r += np.int64(keep)
        c += np.int64(keep & inside)
    return r, r_end, c


@njit(cache=True)
def _shell_block(grid, radii2, cells, fill, counts, partners):
    """Half shells of the sorted positions in the cells ``cells[0] .. cells[1] - 1``.

    The half shell of position k in cell (cx, cy, cz): the rest of its cell and the next
    _REACH cells in x, then the x-rows cx - _REACH .. cx + _REACH at dz = 0, dy = 1 ..
    _REACH and at dz = 1 .. _REACH, dy = -_REACH .. _REACH, so each pair is visited once.
    ``fill = False``: writes the counts within the radius and the cutoff to ``counts``
    (S, 2); ``fill = True``: writes the rows of ``partners``, which start at
    ``counts[k, 0]`` ((S + 1, 2) prefix sums then). Serial, so :func:`_visit` inlines."""
    xs, ys, zs, cell_start, dims, before, after = grid
    nx, ny, nz = dims[0], dims[1], dims[2]
    for c in range(cells[0], cells[1]):
        c0 = cell_start[c]
        c1 = cell_start[c + 1]
        if c0 == c1:
            continue
        cx = c % nx
        cy = (c // nx) % ny
        cz = c // (nx * ny)
        self_stop = cell_start[c + min(_REACH, nx - 1 - cx) + 1]
        x_low = max(cx - _REACH, 0)
        x_high = min(cx + _REACH, nx - 1)
        for k in range(c0, c1):
            skips = (before[k], after[k])
            slots = (counts[k, 0], counts[k + 1, 0], np.int64(0)) if fill else (0, 0, 0)
            slots = _visit(xs, ys, zs, k, k + 1, self_stop, skips, radii2, fill, partners,
                           slots)  # fmt: skip
            for dz in range(_REACH + 1):
                zc = cz + dz
                if zc >= nz:
                    break
                for dy in range(1 if dz == 0 else -_REACH, _REACH + 1):
                    yc = cy + dy
                    if yc < 0 or yc >= ny:
                        continue
                    base = nx * (yc + ny * zc)
                    first = cell_start[base + x_low]
                    stop = cell_start[base + x_high + 1]
                    slots = _visit(xs, ys, zs, k, first, stop, skips, radii2, fill, partners,
                                   slots)  # fmt: skip
            if not fill:
                counts[k, 0] = slots[0]
                counts[k, 1] = slots[2]


@njit(parallel=True, cache=True)
def _shell_pass(grid, radii2, fill, counts, partners):
    """:func:`_shell_block` over blocks of cells in parallel: the counts (``fill = False``,
    ``counts`` (S, 2)) or the stored rows (``fill = True``, ``counts`` (S + 1, 2) their
    prefix sums, ``partners`` one longer than the rows)."""
    dims = grid[4]
    cells = dims[0] * dims[1] * dims[2]
    blocks = (cells + _CELLS_PER_BLOCK - 1) // _CELLS_PER_BLOCK
    for block in prange(blocks):
        first = block * _CELLS_PER_BLOCK
        bounds = (first, min(cells, first + _CELLS_PER_BLOCK))
        _shell_block(grid, radii2, bounds, fill, counts, partners)


@njit(parallel=True, cache=True)
def _emit_pairs(order, stored_start, partners, out_start):
    """Pairs (P, 2), i < j, of the stored rows within the cutoff (entries >= 0); row k of
    the output starts at ``out_start[k]`` (branch free, as in :func:`_visit`)."""
    n = order.shape[0]
    total = out_start[n]
    pairs = np.empty((total + 1, 2), dtype=np.int64)
    for k in prange(n):
        i = order[k]
        c = out_start[k]
        end = out_start[k + 1]
        for r in range(stored_start[k], stored_start[k + 1]):
            k2 = partners[r]
            j = order[k2 if k2 >= 0 else ~k2]
            slot = c if c < end else total
            pairs[slot, 0] = min(i, j)
            pairs[slot, 1] = max(i, j)
            c += np.int64(k2 >= 0)
    return pairs[:total]


@njit(cache=True)
def _moved(midpoints, reference, limit2):
    """Whether a midpoint lies farther than ``sqrt(limit2)`` from its reference position."""
    for i in range(midpoints.shape[0]):
        dx = midpoints[i, 0] - reference[i, 0]
        dy = midpoints[i, 1] - reference[i, 1]
        dz = midpoints[i, 2] - reference[i, 2]
        if dx * dx + dy * dy + dz * dz > limit2:
            return True
    return False


@njit(parallel=True, cache=True)
def _filter_pairs(midpoints, order, stored_start, partners, cutoff2):
    """Pairs (P, 2), i < j, of the stored list within the cutoff at the current midpoints
    (copied to sorted order first): count per row, prefix sum, fill (branch free, as in
    :func:`_visit`)."""
    n = order.shape[0]
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    for k in prange(n):
        i = order[k]
        xs[k] = midpoints[i, 0]
        ys[k] = midpoints[i, 1]
        zs[k] = midpoints[i, 2]
    counts = np.zeros(n + 1, dtype=np.int64)
    for k in prange(n):
        x, y, z = xs[k], ys[k], zs[k]
        count = 0
        for r in range(stored_start[k], stored_start[k + 1]):
            k2 = partners[r]
            k2 = k2 if k2 >= 0 else ~k2
            dx = xs[k2] - x
            dy = ys[k2] - y
            dz = zs[k2] - z
            count += np.int64(dx * dx + dy * dy + dz * dz <= cutoff2)
        counts[k + 1] = count
    for k in range(n):
        counts[k + 1] += counts[k]
    total = counts[n]
    pairs = np.empty((total + 1, 2), dtype=np.int64)
    for k in prange(n):
        x, y, z = xs[k], ys[k], zs[k]
        i = order[k]
        c = counts[k]
        end = counts[k + 1]
        for r in range(stored_start[k], stored_start[k + 1]):
            k2 = partners[r]
            k2 = k2 if k2 >= 0 else ~k2
            dx = xs[k2] - x
            dy = ys[k2] - y
            dz = zs[k2] - z
            j = order[k2]
            slot = c if c < end else total
            pairs[slot, 0] = min(i, j)
            pairs[slot, 1] = max(i, j)
            c += np.int64(dx * dx + dy * dy + dz * dz <= cutoff2)
    return pairs[:total]


# --------------------------------------------------------------------------------------
# Segment-distance list


_BOUND_CHUNKS = 64
"""Work items of :func:`_segment_bounds`."""


@njit(parallel=True, cache=True)
def _segment_bounds(starts, ends):
    """Midpoints (S, 3) and ``bounds`` (4, 3): the midpoints' lower and upper corners, the
    largest ``|d_x|, |d_y|, |d_z|`` of the directions ``d = end - start`` and (in all three
    columns) the largest ``|d|^2``; and the largest coordinate magnitude. S > 0."""
    n = starts.shape[0]
    midpoints = np.empty((n, 3))
    chunks = min(n, _BOUND_CHUNKS)
    partial = np.empty((chunks, 4, 3))
    largest = np.zeros(chunks)
    for chunk in prange(chunks):
        first = chunk * n // chunks
        stop = (chunk + 1) * n // chunks
        low = np.full(3, np.inf)
        high = np.full(3, -np.inf)
        extent = np.zeros(3)
        length2 = 0.0
        scale = 0.0
        for i in range(first, stop):
            a = 0.0
            for c in range(3):
                p = starts[i, c]
                q = ends[i, c]
                m = p + 0.5 * (q - p)
                midpoints[i, c] = m
                low[c] = min(low[c], m)
                high[c] = max(high[c], m)
                extent[c] = max(extent[c], abs(q - p))
                a += (q - p) * (q - p)
                scale = max(scale, abs(p), abs(q))
            length2 = max(length2, a)
        for c in range(3):
            partial[chunk, 0, c] = low[c]
            partial[chunk, 1, c] = high[c]
            partial[chunk, 2, c] = extent[c]
            partial[chunk, 3, c] = length2
        largest[chunk] = scale
    bounds = partial[0].copy()
    for chunk in range(1, chunks):
        for c in range(3):
            bounds[0, c] = min(bounds[0, c], partial[chunk, 0, c])
            for row in range(1, 4):
                bounds[row, c] = max(bounds[row, c], partial[chunk, row, c])
    return midpoints, bounds, largest.max()


@njit(cache=True, inline="always")
def _geometry_row(starts, ends, i, geometry, box, k):
    """Row k of the geometry table (first end point p (3), direction d = second end point -
    p (3), ``1 / |d|^2`` (0 for a zero length), 0) and, where ``box`` has rows, of the box
    table (midpoint (3), half extents ``|d_x| / 2, |d_y| / 2, |d_z| / 2`` (3), half length,
    0) from segment i."""
    a = 0.0
    for c in range(3):
        p = starts[i, c]
        d = ends[i, c] - p
        geometry[k, c] = p
        geometry[k, 3 + c] = d
        a += d * d
    geometry[k, 6] = 1.0 / a if a > 0.0 else 0.0
    geometry[k, 7] = 0.0
    if box.shape[0]:
        for c in range(3):
            d = geometry[k, 3 + c]
            box[k, c] = geometry[k, c] + 0.5 * d
            box[k, 3 + c] = 0.5 * abs(d)
        box[k, 6] = 0.5 * math.sqrt(a)
        box[k, 7] = 0.0


@njit(parallel=True, cache=True)
def _segment_tables(starts, ends, order, geometry, box):
    """The (S, 8) geometry and box tables in sorted order (one 64-byte row per position k,
    see :func:`_geometry_row`), written in place; ``box`` with no rows: geometry only."""
    for k in prange(order.shape[0]):
        _geometry_row(starts, ends, order[k], geometry, box, k)


@njit(cache=True, inline="always")
def _distance2(geometry, k, k2):
    """Squared distance of the closest points of the segments at sorted positions k, k2."""
    p1 = (geometry[k, 0], geometry[k, 1], geometry[k, 2])
    d1 = (geometry[k, 3], geometry[k, 4], geometry[k, 5])
    p2 = (geometry[k2, 0], geometry[k2, 1], geometry[k2, 2])
    d2 = (geometry[k2, 3], geometry[k2, 4], geometry[k2, 5])
    s, t = _closest(p1, d1, geometry[k, 6], p2, d2, geometry[k2, 6], False)
    w = _minus(_at(p1, d1, s), _at(p2, d2, t))
    return _dot(w, w)


@njit(cache=True, inline="always")
def _box_test(box, k, k2, radius, skips):
    """Whether the segments at sorted positions k, k2 pass the box test: midpoints within
    ``h1 + h2 + R``, per axis within the half extents plus R, and no chain neighbours (both
    necessary for a distance <= R). Branch free."""
    dx = abs(box[k2, 0] - box[k, 0])
    dy = abs(box[k2, 1] - box[k, 1])
    dz = abs(box[k2, 2] - box[k, 2])
    limit = box[k, 6] + box[k2, 6] + radius
    return (
        (dx <= box[k, 3] + box[k2, 3] + radius)
        & (dy <= box[k, 4] + box[k2, 4] + radius)
        & (dz <= box[k, 5] + box[k2, 5] + radius)
        & (dx * dx + dy * dy + dz * dz <= limit * limit)
        & (k2 != skips[0])
        & (k2 != skips[1])
    )


@njit(cache=True, inline="always")
def _count_segments(box, k, first, stop, skips, radius, near):
    """``near`` plus the positions ``first .. stop - 1`` that pass :func:`_box_test` with k."""
    for k2 in range(first, stop):
        near += np.int64(_box_test(box, k, k2, radius, skips))
    return near


@njit(cache=True, inline="always")
def _collect_segments(box, k, first, stop, skips, radius, rows, slots):
    """The positions k2 in ``first .. stop - 1`` that pass :func:`_box_test` with k, written
    to k's row of ``rows``; ``slots = (r, r_end)``: its next and end slot. Branch free, as
    in :func:`_visit` (a write at the row's end goes to the spare last slot)."""
    r, r_end = slots
    spare = rows.shape[0] - 1
    for k2 in range(first, stop):
        close = _box_test(box, k, k2, radius, skips)
        rows[r if r < r_end else spare] = k2
        r += np.int64(close)
    return r, r_end


@njit(cache=True, inline="always")
def _keep_segments(geometry, k, rows, first, stop, radii):
    """The exact distances of k with the positions ``rows[first:stop]``; keeps those within
    R in place from ``first`` on (``k2`` within the reach, ``~k2 < 0`` beyond; branch
    free) and returns the counts within R and within the reach. ``radii = (R, R^2,
    reach^2)``."""
    _, radius2, reach2 = radii
    q = first
    inside = 0
    for e in range(first, stop):
        k2 = rows[e]
        d2 = _distance2(geometry, k, k2)
        within = d2 <= reach2
        rows[q] = k2 if within else ~k2
        keep = d2 <= radius2
        q += np.int64(keep)
        inside += np.int64(keep & within)
    return q - first, inside


@njit(cache=True)
def _segment_shell_block(grid, tables, radii, cells, fill, counts, rows):
    """Half shells of the sorted positions in the cells ``cells[0] .. cells[1] - 1``, as in
    :func:`_shell_block`. ``fill = False``: the counts passing the box test into
    ``counts[k, 0]``; ``fill = True``: the rows of ``rows`` from ``counts[k, 0]`` on (the
    prefix sums then), the counts within R and within the reach into ``counts[k, 1]``,
    ``counts[k, 2]`` (``counts`` (S + 1, 3) then). Serial, so the helpers inline."""
    cell_start, dims, before, after = grid
    nx, ny, nz = dims[0], dims[1], dims[2]
    for c in range(cells[0], cells[1]):
        c0 = cell_start[c]
        c1 = cell_start[c + 1]
        if c0 == c1:
            continue
        cx = c % nx
        cy = (c // nx) % ny
        cz = c // (nx * ny)
        self_stop = cell_start[c + min(_SEGMENT_REACH, nx - 1 - cx) + 1]
        x_low = max(cx - _SEGMENT_REACH, 0)
        x_high = min(cx + _SEGMENT_REACH, nx - 1)
        for k in range(c0, c1):
            skips = (before[k], after[k])
            near = np.int64(0)
            slots = (counts[k, 0], counts[k + 1, 0]) if fill else (0, 0)
            for row in range(-1, (_SEGMENT_REACH + 1) * 2 * _SEGMENT_REACH):
                # row -1: the rest of the cell and the next cells in x; then the x-rows
                # (dy, dz) of the half shell
                if row < 0:
                    first = k + 1
                    stop = self_stop
                else:
                    shifted = row + _SEGMENT_REACH + 1
                    dz = shifted // (2 * _SEGMENT_REACH + 1)
                    dy = shifted % (2 * _SEGMENT_REACH + 1) - _SEGMENT_REACH
                    yc = cy + dy
                    zc = cz + dz
                    if zc >= nz or yc < 0 or yc >= ny:
                        continue
                    base = nx * (yc + ny * zc)
                    first = cell_start[base + x_low]
                    stop = cell_start[base + x_high + 1]
                if fill:
                    slots = _collect_segments(tables[1], k, first, stop, skips, radii[0], rows,
                                              slots)  # fmt: skip
                else:
                    near = _count_segments(tables[1], k, first, stop, skips, radii[0], near)
            if fill:
                kept, inside = _keep_segments(tables[0], k, rows, counts[k, 0], slots[0], radii)
                counts[k, 1] = kept
                counts[k, 2] = inside
            else:
                counts[k, 0] = near


@njit(parallel=True, cache=True)
def _segment_shell_pass(grid, tables, radii, fill, counts, rows):
    """:func:`_segment_shell_block` over blocks of cells in parallel."""
    dims = grid[1]
    cells = dims[0] * dims[1] * dims[2]
    blocks = (cells + _CELLS_PER_BLOCK - 1) // _CELLS_PER_BLOCK
    for block in prange(blocks):
        first = block * _CELLS_PER_BLOCK
        bounds = (first, min(cells, first + _CELLS_PER_BLOCK))
        _segment_shell_block(grid, tables, radii, bounds, fill, counts, rows)


@njit(parallel=True, cache=True)
def _compact_rows(rows, row_start, kept, stored_start):
    """The first ``kept[k]`` entries of each row ``rows[row_start[k]:]``, contiguous from
    ``stored_start[k]`` on."""
    n = kept.shape[0]
    partners = np.empty(stored_start[n], dtype=np.int32)
    for k in prange(n):
        source = row_start[k]
        target = stored_start[k]
        for q in range(kept[k]):
            partners[target + q] = rows[source + q]
    return partners


@njit(parallel=True, cache=True)
def _filter_segment_pairs(geometry, order, stored_start, partners, reach2):
    """Pairs (P, 2), i < j, of the stored list whose segments are within the reach now
    (``geometry`` in sorted order, see :func:`_segment_tables`): per row the exact distances
    and their count, prefix sum, fill (branch free, as in :func:`_visit`)."""
    n = order.shape[0]
    within = np.empty(partners.shape[0], dtype=np.bool_)
    counts = np.zeros(n + 1, dtype=np.int64)
    for k in prange(n):
        count = 0
        for r in range(stored_start[k], stored_start[k + 1]):
            k2 = partners[r]
            k2 = k2 if k2 >= 0 else ~k2
            inside = _distance2(geometry, k, k2) <= reach2
            within[r] = inside
            count += np.int64(inside)
        counts[k + 1] = count
    for k in range(n):
        counts[k + 1] += counts[k]
    total = counts[n]
    pairs = np.empty((total + 1, 2), dtype=np.int64)
    for k in prange(n):
        i = order[k]
        c = counts[k]
        end = counts[k + 1]
        for r in range(stored_start[k], stored_start[k + 1]):
            k2 = partners[r]
            j = order[k2 if k2 >= 0 else ~k2]
            slot = c if c < end else total
            pairs[slot, 0] = min(i, j)
            pairs[slot, 1] = max(i, j)
            c += np.int64(within[r])
    return pairs[:total]


class _SegmentList(NamedTuple):
    """State of the segment-distance list at its last build."""

    starts: NDArray[np.float64]
    ends: NDArray[np.float64]
    bundle: NDArray[np.int64]
    reach: float
    order: NDArray[np.int64]
    stored_start: NDArray[np.int64]
    partners: NDArray[np.int32]
    geometry: NDArray[np.float64]
    box: NDArray[np.float64]


def _segment_bundle(segment_bundle: ArrayLike, count: int) -> NDArray[np.int64]:
    bundle = np.asarray(segment_bundle)
    if bundle.shape != (count,) or not np.issubdtype(bundle.dtype, np.integer):
        raise ValueError(
            f"segment_bundle must be an integer array of shape ({count},), got "
            f"{bundle.dtype} {bundle.shape}"
        )
    return np.ascontiguousarray(bundle, dtype=np.int64)


def _end_points(name: str, points: ArrayLike, shape: tuple[int, int] | None):
    points = np.ascontiguousarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or (shape is not None and points.shape != shape):
        want = "(S, 3)" if shape is None else f"{shape}"
        raise ValueError(f"{name} must have shape {want}, got {points.shape}")
    if not np.all(np.isfinite(points)):
        bad = points[~np.isfinite(points).all(axis=1)][0]
        raise ValueError(f"{name} must be finite, got {bad.tolist()}")
    if len(points) > _MAX_SEGMENTS:
        raise ValueError(
            f"{name} has {len(points)} segments; the allowed range is <= {_MAX_SEGMENTS}"
        )
    return points


class SegmentNeighbours:
    """Verlet lists of contact candidates: over segment midpoints (:meth:`pairs`) and over
    exact segment distances (:meth:`segment_pairs`); the two keep separate stored lists.

    Parameters
    ----------
    cutoff : midpoint distance (m, > 0) up to which a pair is a candidate of :meth:`pairs`
        (not used by :meth:`segment_pairs`).
    skin : extra build radius (m, >= 0) of both lists; :meth:`pairs` rebuilds once a
        midpoint, :meth:`segment_pairs` once a segment end point has moved more than
        ``skin / 2`` since the last build.

    Attributes
    ----------
    rebuilds : number of builds of either list so far.
    """

    def __init__(self, cutoff: float, skin: float = 0.0) -> None:
        cutoff = float(cutoff)
        skin = float(skin)
        if not (np.isfinite(cutoff) and cutoff > 0.0):
            raise ValueError(
                f"SegmentNeighbours.cutoff = {cutoff!r} is outside the allowed range (0, inf)"
            )
        if not (np.isfinite(skin) and skin >= 0.0):
            raise ValueError(
                f"SegmentNeighbours.skin = {skin!r} is outside the allowed range [0, inf)"
            )
        self._cutoff = cutoff
        self._skin = skin
        self.rebuilds = 0
        self._reference: NDArray[np.float64] | None = None
        self._bundle: NDArray[np.int64] | None = None
        self._order: NDArray[np.int64] | None = None
        self._stored_start: NDArray[np.int64] | None = None
        self._partners: NDArray[np.int32] | None = None
        self._segments: _SegmentList | None = None

    @property
    def cutoff(self) -> float:
        """Midpoint distance (m) up to which a pair is a candidate."""
        return self._cutoff

    @property
    def skin(self) -> float:
        """Extra build radius (m) of the stored list."""
        return self._skin

    @property
    def stored_pairs(self) -> int:
        """Pairs in the stored list (within ``cutoff + skin`` at the last build)."""
        return 0 if self._partners is None else len(self._partners)

    @property
    def stored_segment_pairs(self) -> int:
        """Pairs in the stored segment-distance list (within ``reach + skin`` at its last
        build)."""
        return 0 if self._segments is None else len(self._segments.partners)

    def segment_pairs(
        self, starts: ArrayLike, ends: ArrayLike, segment_bundle: ArrayLike, reach: float
    ) -> NDArray[np.int64]:
        """Pairs (P, 2) int64 of segment numbers ``i < j`` whose axis segments are at most
        ``reach`` apart (distance of the closest points, Ericson clamping, the kernel of
        :func:`smcsim.bundles.contacts.closest_points`), chain neighbours of one bundle
        (segment numbers differing by one) excluded.

        ``starts``, ``ends`` (S, 3): the end points of each segment (m); ``segment_bundle``
        (S,): the bundle of each segment; ``reach`` (m, >= 0), e.g. ``d_b (1 +
        interaction_range)`` for the contact law with equal thickness d_b (touching at a
        distance <= d_b, lubrication within d_b + h_s). Treat the result as candidates: it
        holds every pair within ``reach`` and may hold pairs whose distance exceeds it by a
        rounding error (the returned set is the pairs whose computed distance is within
        ``reach``; contact_forces computes the gaps itself). The pairs come grouped by cells,
        not sorted. The stored list (see the module docstring) is rebuilt when an end point
        moved more than ``skin / 2``, or the segment count, the bundles or ``reach`` changed.
        """
        starts = _end_points("starts", starts, None)
        count = len(starts)
        ends = _end_points("ends", ends, starts.shape)
        bundle = _segment_bundle(segment_bundle, count)
        if isinstance(reach, bool) or not isinstance(reach, int | float | np.number):
            raise ValueError(f"SegmentNeighbours.reach = {reach!r} must be a real number")
        reach = float(reach)
        if not (np.isfinite(reach) and reach >= 0.0):
            raise ValueError(
                f"SegmentNeighbours.reach = {reach!r} is outside the allowed range [0, inf)"
            )
        with batch_threads(count):
            stored = self._segments
            if self._segments_need_build(starts, ends, bundle, reach):
                return self._build_segments(starts, ends, bundle, reach)
            geometry = stored.geometry
            _segment_tables(starts, ends, stored.order, geometry, np.empty((0, 8)))
            return _filter_segment_pairs(
                geometry, stored.order, stored.stored_start, stored.partners, reach * reach
            )

    def _segments_need_build(self, starts, ends, bundle, reach) -> bool:
        stored = self._segments
        if stored is None or stored.starts.shape != starts.shape or stored.reach != reach:
            return True
        if not np.array_equal(bundle, stored.bundle):
            return True
        limit2 = (0.5 * self._skin) ** 2
        return _moved(starts, stored.starts, limit2) or _moved(ends, stored.ends, limit2)

    def _build_segments(self, starts, ends, bundle, reach) -> NDArray[np.int64]:
        """Store the pairs within ``reach + skin`` (plus the rounding margin); return those
        within ``reach``."""
        count = len(starts)
        if count == 0:
            order = np.zeros(0, dtype=np.int64)
            stored_start = np.zeros(1, dtype=np.int64)
            partners = np.zeros(0, dtype=np.int32)
            pairs = np.zeros((0, 2), dtype=np.int64)
            tables = self._tables(0)
        else:
            midpoints, bounds, scale = _segment_bounds(starts, ends)
            half_max = 0.5 * math.sqrt(bounds[3, 0])
            # the kernel's error: about 1.5e-8 x the length for near-parallel segments,
            # round-off of the coordinates elsewhere
            margin = 1e-12 * (reach + self._skin) + 1e-7 * half_max + 64.0 * _EPS * scale
            radius = reach + self._skin + margin
            # a pair within R has midpoints within the largest extent plus R along each
            # axis (cells flat along z for planar segments)
            size = np.maximum(bounds[2] + radius, np.finfo(float).tiny)
            low, inverse, dims = _grid(midpoints, size / _SEGMENT_REACH, (bounds[0], bounds[1]))
            order, cell_start, _, _, _, before, after = _sort_by_cell(
                midpoints, bundle, low, inverse, dims
            )
            tables = self._tables(count)
            _segment_tables(starts, ends, order, *tables)
            grid = (cell_start, dims, before, after)
            radii = (radius, radius * radius, reach * reach)
            counts = np.zeros((count, 3), dtype=np.int64)
            _segment_shell_pass(grid, tables, radii, False, counts, np.empty(1, np.int32))
            row_start = np.zeros(count + 1, dtype=np.int64)
            np.cumsum(counts[:, 0], out=row_start[1:])
            # one spare slot takes the writes past a row's end (see _collect_segments)
            rows = np.empty(row_start[-1] + 1, dtype=np.int32)
            counts = np.zeros((count + 1, 3), dtype=np.int64)
            counts[:, 0] = row_start
            _segment_shell_pass(grid, tables, radii, True, counts, rows)
            kept = np.ascontiguousarray(counts[:-1, 1])
            stored_start = np.zeros(count + 1, dtype=np.int64)
            np.cumsum(kept, out=stored_start[1:])
            partners = _compact_rows(rows, row_start, kept, stored_start)
            del rows
            out_start = np.zeros(count + 1, dtype=np.int64)
            np.cumsum(counts[:-1, 2], out=out_start[1:])
            pairs = _emit_pairs(order, stored_start, partners, out_start)
        self._segments = _SegmentList(
            starts=starts.copy(),
            ends=ends.copy(),
            bundle=bundle.copy(),
            reach=reach,
            order=order,
            stored_start=stored_start,
            partners=partners,
            geometry=tables[0],
            box=tables[1],
        )
        self.rebuilds += 1
        return pairs

    def _tables(self, count: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The (count, 8) geometry and box tables: the last build's where their size fits
        (new pages of large arrays cost about as much as filling them)."""
        stored = self._segments
        if stored is not None and len(stored.geometry) == count:
            return stored.geometry, stored.box
        return np.empty((count, 8)), np.empty((count, 8))

    def pairs(self, midpoints: ArrayLike, segment_bundle: ArrayLike) -> NDArray[np.int64]:
        """Candidate pairs (P, 2) int64 of segment numbers ``i < j`` whose midpoints are at
        most ``cutoff`` apart, chain neighbours of one bundle excluded.

        ``midpoints`` (S, 3) in m, ``segment_bundle`` (S,) the bundle of each segment. The
        pairs come grouped by cells, not sorted.
        """
        midpoints = np.ascontiguousarray(midpoints, dtype=float)
        if midpoints.ndim != 2 or midpoints.shape[1] != 3:
            raise ValueError(f"midpoints must have shape (S, 3), got {midpoints.shape}")
        if not np.all(np.isfinite(midpoints)):
            raise ValueError("midpoints must be finite")
        count = len(midpoints)
        if count > _MAX_SEGMENTS:
            raise ValueError(
                f"midpoints has {count} segments; the allowed range is <= {_MAX_SEGMENTS}"
            )
        bundle = np.asarray(segment_bundle)
        if bundle.shape != (count,) or not np.issubdtype(bundle.dtype, np.integer):
            raise ValueError(
                f"segment_bundle must be an integer array of shape ({count},), got "
                f"{bundle.dtype} {bundle.shape}"
            )
        bundle = np.ascontiguousarray(bundle, dtype=np.int64)
        cutoff2 = self._cutoff**2
        with batch_threads(count):
            if self._needs_build(midpoints, bundle):
                return self._build(midpoints, bundle, cutoff2)
            return _filter_pairs(
                midpoints, self._order, self._stored_start, self._partners, cutoff2
            )

    def _needs_build(self, midpoints: NDArray[np.float64], bundle: NDArray[np.int64]) -> bool:
        reference = self._reference
        if reference is None or reference.shape != midpoints.shape:
            return True
        if not np.array_equal(bundle, self._bundle):
            return True
        return _moved(midpoints, reference, (0.5 * self._skin) ** 2)

    def _build(self, midpoints, bundle, cutoff2) -> NDArray[np.int64]:
        """Store the list within ``cutoff + skin``; return the pairs within the cutoff."""
        radius = self._cutoff + self._skin
        if len(midpoints) == 0:
            order = np.zeros(0, dtype=np.int64)
            stored_start = np.zeros(1, dtype=np.int64)
            partners = np.zeros(0, dtype=np.int32)
            pairs = np.zeros((0, 2), dtype=np.int64)
        else:
            low, inverse, dims = _grid(midpoints, radius / _REACH)
            order, cell_start, xs, ys, zs, before, after = _sort_by_cell(
                midpoints, bundle, low, inverse, dims
            )
            grid = (xs, ys, zs, cell_start, dims, before, after)
            radii2 = (radius**2, cutoff2)
            counts = np.empty((len(xs), 2), dtype=np.int64)
            _shell_pass(grid, radii2, False, counts, np.empty(1, dtype=np.int32))
            starts = np.zeros((len(xs) + 1, 2), dtype=np.int64)
            np.cumsum(counts, axis=0, out=starts[1:])
            # one spare slot takes the writes past a row's end (see _visit)
            partners = np.empty(starts[-1, 0] + 1, dtype=np.int32)
            _shell_pass(grid, radii2, True, starts, partners)
            partners = partners[:-1]
            stored_start = np.ascontiguousarray(starts[:, 0])
            pairs = _emit_pairs(order, stored_start, partners, starts[:, 1].copy())
        self._reference = midpoints.copy()
        self._bundle = bundle.copy()
        self._order = order
        self._stored_start = stored_start
        self._partners = partners
        self.rebuilds += 1
        return pairs
