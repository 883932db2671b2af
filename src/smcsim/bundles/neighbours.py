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
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from smcsim._parallel import batch_threads

__all__ = ["SegmentNeighbours"]

_EPS = np.finfo(float).eps
_MAX_SEGMENTS = np.iinfo(np.int32).max
_CELLS_PER_SEGMENT = 2
"""The grid has at most this many cells per segment (coarser cells for sparse sets)."""
_REACH = 2
"""Cells are at least radius / _REACH wide, so a pair lies within _REACH cells per axis."""
_CELLS_PER_BLOCK = 64
"""Cells per parallel work item of the search."""


def _grid(midpoints: NDArray[np.float64], size: float):
    """Lower corner (3,), inverse cell widths (3,) and cell counts (3,) of a grid covering
    the midpoints with cells no smaller than ``size`` in every direction."""
    low = midpoints.min(axis=0)
    high = midpoints.max(axis=0)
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


class SegmentNeighbours:
    """Verlet list of contact candidates over segment midpoints.

    Parameters
    ----------
    cutoff : midpoint distance (m, > 0) up to which a pair is a candidate.
    skin : extra build radius (m, >= 0); the list is rebuilt once a midpoint has moved
        more than ``skin / 2`` since the last build.

    Attributes
    ----------
    rebuilds : number of builds so far.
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
