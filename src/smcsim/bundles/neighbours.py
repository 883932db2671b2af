"""Contact candidates of bundle segments: Verlet lists over a cell list (thesis 5.4).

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
other bundle numbers trigger a new build. The build's kernels: :mod:`smcsim.bundles.cell_list`
(grid, counting sort by cell) and :mod:`smcsim.bundles.midpoint_list` (half-shell search).

Segment-distance list (:meth:`SegmentNeighbours.segment_pairs`): the pairs whose axis
segments (closest points, Ericson clamping: the kernel of :mod:`smcsim.bundles.contacts`)
are at most ``reach`` apart, built by the kernels of :mod:`smcsim.bundles.segment_list`.
Midpoints within the contact cutoff are a much coarser test: for 2.5 mm segments 0.2 mm
thick at 10 % fibers about one midpoint candidate in 17 interacts.

The distance of two segments changes by at most the sum of the largest end point
displacements of the two: each point of a segment is a convex combination of its end
points, so it moves by at most the larger of their moves, for every pair of parameters
(s, t) and so for the minimum. While every end point stays within ``skin / 2`` of its
position at the build, a pair now within ``reach`` was within ``reach + skin`` at the
build, so filtering the stored list by the current exact distance is exact; a larger
move, another segment count, other bundle numbers or another reach trigger a new build.
The rounding margin of a build covers the distance kernel's error (about 1.5e-8 times the
length for segments it treats as parallel, round-off elsewhere).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from smcsim._parallel import batch_threads
from smcsim.bundles.cell_list import _EPS, _emit_pairs, _grid, _moved, _sort_by_cell
from smcsim.bundles.midpoint_list import _REACH, _filter_pairs, _shell_pass
from smcsim.bundles.segment_list import (
    _SEGMENT_REACH,
    _compact_rows,
    _filter_segment_pairs,
    _segment_bounds,
    _segment_shell_pass,
    _segment_tables,
)
from smcsim.core import validate

__all__ = ["SegmentNeighbours"]

_MAX_SEGMENTS = np.iinfo(np.int32).max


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
    """The bundle of each of ``count`` segments as a C-contiguous int64 array (count,)."""
    return validate.integer_array("segment_bundle", segment_bundle, (count,))


def _end_points(name: str, points: ArrayLike, shape: tuple[int, int] | None):
    """``points`` as a finite float64 array (S, 3) (of ``shape`` if given), S at most
    ``_MAX_SEGMENTS``."""
    points = validate.finite_array(name, points, ("S", 3) if shape is None else shape, "m")
    if len(points) > _MAX_SEGMENTS:
        raise validate.error(
            f"len({name})", len(points), "too many segments", f"<= {_MAX_SEGMENTS}"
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
        cutoff = validate.positive("SegmentNeighbours.cutoff", cutoff, "m")
        skin = validate.non_negative("SegmentNeighbours.skin", skin, "m")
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
        reach = validate.non_negative("SegmentNeighbours.reach", reach, "m")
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
        midpoints = _end_points("midpoints", midpoints, None)
        count = len(midpoints)
        bundle = _segment_bundle(segment_bundle, count)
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
