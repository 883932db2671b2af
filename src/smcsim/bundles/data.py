"""Fiber bundles in structure-of-arrays form (thesis 5.1).

Every bundle is a chain of straight segments (truss elements). All bundles share one node
array: bundle ``b`` owns the nodes ``nodes[offsets[b]:offsets[b + 1]]`` (at least two), so
its segments are the consecutive node pairs. Segment ``s`` joins node ``segment_start[s]``
and ``segment_start[s] + 1``; the segments of one bundle are numbered consecutively, so
two segments of one bundle are neighbours in the chain exactly when their numbers differ
by one. All lengths in m, areas in m^2, moduli in Pa.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from smcsim.core import validate

__all__ = [
    "Bundles",
    "checked_offsets",
    "concatenate",
    "equivalent_diameter",
    "reordered",
    "spatial_order",
    "straight_bundle",
]


def equivalent_diameter(area: ArrayLike) -> NDArray[np.float64]:
    """Equivalent diameter ``d_e = sqrt(4 A_b / pi)`` (m) of a cross-section area (m^2)."""
    return np.sqrt(4.0 * np.asarray(area, dtype=float) / np.pi)


_UNITS = {
    "rest_length": "m",
    "width": "m",
    "thickness": "m",
    "area": "m^2",
    "youngs_modulus": "Pa",
}


def _per_bundle(name: str, value: ArrayLike, count: int) -> NDArray[np.float64]:
    values = np.broadcast_to(np.asarray(value, dtype=float), (count,)).copy()
    return validate.positive(f"Bundles.{name}", values, _UNITS[name])


def checked_offsets(name: str, value: ArrayLike, node_count: int) -> NDArray[np.int64]:
    """Bundle offsets ``(B + 1,)`` as int64, checked: integers running from 0 to
    ``node_count`` with at least two nodes per bundle (``offsets[b + 1] - offsets[b] >=
    2``), else ``ValueError`` naming ``name``."""
    offsets = validate.integer_array(name, value, ("B + 1",))
    if offsets.size < 1 or offsets[0] != 0 or offsets[-1] != node_count:
        ends = (int(offsets[0]), int(offsets[-1])) if offsets.size else ()
        raise validate.error(
            f"({name}[0], {name}[-1])", ends, "not the node range", f"(0, {node_count})"
        )
    counts = np.diff(offsets)
    if np.any(counts < 2):
        first = int(np.flatnonzero(counts < 2)[0])
        raise validate.error(
            f"{name}[{first + 1}] - {name}[{first}]",
            int(counts[first]),
            f"bundle {first} has fewer than two nodes",
            ">= 2",
        )
    return offsets


@dataclass(frozen=True, kw_only=True, eq=False)
class Bundles:
    """All bundles of a simulation.

    Attributes:
        nodes: (N, 3) node positions (m).
        offsets: (B + 1,) int64, bundle ``b`` owns nodes ``offsets[b] .. offsets[b + 1] - 1``.
        rest_length: (S,) unstretched segment lengths (m), ``S = N - B``.
        width: (B,) cross-section width ``d_a`` (m).
        thickness: (B,) cross-section thickness ``d_b`` (m); ``pi d_a d_b / 4 = area``.
        area: (B,) cross-section area ``A_b`` (m^2).
        youngs_modulus: (B,) axial Young's modulus ``E`` (Pa).
    """

    nodes: NDArray[np.float64]
    offsets: NDArray[np.int64]
    rest_length: NDArray[np.float64]
    width: NDArray[np.float64]
    thickness: NDArray[np.float64]
    area: NDArray[np.float64]
    youngs_modulus: NDArray[np.float64]

    def __post_init__(self) -> None:
        nodes = validate.finite_array("Bundles.nodes", self.nodes, ("N", 3), "m")
        offsets = checked_offsets("Bundles.offsets", self.offsets, len(nodes))
        count = offsets.size - 1
        segments = len(nodes) - count
        rest = np.ascontiguousarray(self.rest_length, dtype=float)
        validate.array_shape("Bundles.rest_length", rest, (segments,))
        if segments:
            _per_bundle("rest_length", rest, segments)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "rest_length", rest)
        for name in ("width", "thickness", "area", "youngs_modulus"):
            object.__setattr__(self, name, _per_bundle(name, getattr(self, name), count))

    @property
    def bundle_count(self) -> int:
        return self.offsets.size - 1

    @property
    def node_count(self) -> int:
        return len(self.nodes)

    @property
    def segment_count(self) -> int:
        return len(self.nodes) - self.bundle_count

    @property
    def segment_start(self) -> NDArray[np.int64]:
        """(S,) first node of each segment; its second node is the next one."""
        last = np.zeros(self.node_count, dtype=bool)
        last[self.offsets[1:] - 1] = True
        return np.flatnonzero(~last).astype(np.int64)

    @property
    def segment_bundle(self) -> NDArray[np.int64]:
        """(S,) bundle of each segment."""
        return np.repeat(np.arange(self.bundle_count, dtype=np.int64), np.diff(self.offsets) - 1)

    @property
    def node_bundle(self) -> NDArray[np.int64]:
        """(N,) bundle of each node."""
        return np.repeat(np.arange(self.bundle_count, dtype=np.int64), np.diff(self.offsets))

    @property
    def equivalent_diameter(self) -> NDArray[np.float64]:
        """(B,) ``d_e = sqrt(4 A_b / pi)`` (m)."""
        return equivalent_diameter(self.area)

    def segment_vectors(self, nodes: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(S, 3) vectors from the first to the second node of each segment (m)."""
        nodes = self.nodes if nodes is None else nodes
        start = self.segment_start
        return nodes[start + 1] - nodes[start]

    def segment_lengths(self, nodes: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(S,) current segment lengths (m)."""
        return np.linalg.norm(self.segment_vectors(nodes), axis=1)

    def bundle_lengths(self, nodes: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(B,) current bundle lengths (m), the sums of their segment lengths."""
        return np.bincount(
            self.segment_bundle, self.segment_lengths(nodes), minlength=self.bundle_count
        )

    def volume(self) -> float:
        """Total fiber volume ``sum A_b l_s`` (m^3) at the rest lengths."""
        return float(np.sum(self.area[self.segment_bundle] * self.rest_length))

    def with_nodes(self, nodes: ArrayLike) -> Bundles:
        """The same bundles with other node positions."""
        return Bundles(
            nodes=np.asarray(nodes, dtype=float),
            offsets=self.offsets,
            rest_length=self.rest_length,
            width=self.width,
            thickness=self.thickness,
            area=self.area,
            youngs_modulus=self.youngs_modulus,
        )


def concatenate(parts: list[Bundles]) -> Bundles:
    """One :class:`Bundles` holding the bundles of ``parts`` in order."""
    if not parts:
        raise validate.error("len(parts)", 0, "no Bundles", ">= 1")
    node_counts = np.concatenate([np.diff(part.offsets) for part in parts])
    offsets = np.zeros(node_counts.size + 1, dtype=np.int64)
    np.cumsum(node_counts, out=offsets[1:])
    return Bundles(
        nodes=np.concatenate([part.nodes for part in parts]),
        offsets=offsets,
        rest_length=np.concatenate([part.rest_length for part in parts]),
        width=np.concatenate([part.width for part in parts]),
        thickness=np.concatenate([part.thickness for part in parts]),
        area=np.concatenate([part.area for part in parts]),
        youngs_modulus=np.concatenate([part.youngs_modulus for part in parts]),
    )


def straight_bundle(
    center: ArrayLike,
    direction: ArrayLike,
    *,
    length: float,
    elements: int,
    area: float,
    width: float | None = None,
    youngs_modulus: float = 72.0e9,
) -> Bundles:
    """One straight bundle of ``elements`` equal segments, centred at ``center`` (m) along
    ``direction``; ``width`` defaults to the equivalent diameter (a round bundle)."""
    direction = validate.finite_array("direction", direction, (3,))
    norm = float(np.linalg.norm(direction))
    if not norm > 0.0:
        raise validate.error("direction", direction, "zero", "a non-zero 3-vector")
    elements = validate.integer_in_range("elements", elements, lower=1)
    length = validate.positive("length", length, "m")
    area = validate.positive("area", area, "m^2")
    width = float(equivalent_diameter(area)) if width is None else float(width)
    steps = np.linspace(-0.5 * length, 0.5 * length, int(elements) + 1)
    nodes = np.asarray(center, dtype=float) + steps[:, None] * (direction / norm)
    return Bundles(
        nodes=nodes,
        offsets=np.array([0, len(nodes)]),
        rest_length=np.full(int(elements), length / int(elements)),
        width=[width],
        thickness=[4.0 * area / (np.pi * width)],
        area=[area],
        youngs_modulus=[youngs_modulus],
    )


def spatial_order(points: ArrayLike, cell_size: float) -> NDArray[np.int64]:
    """A permutation (n,) that sorts ``points`` (n, 3) (m) by the cell of a grid of
    ``cell_size`` (m) they fall in, x-major then y then z: neighbours in space become
    neighbours in memory, which the contact kernels (random access per pair) need: at 1e6
    segments, sorted segments cut the contact search and forces from 2.1 s to 1.2 s."""
    points = np.asarray(points, dtype=float)
    validate.positive("cell_size", cell_size, "m")
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    cell = np.floor((points - points.min(axis=0)) / cell_size).astype(np.int64)
    return np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0])).astype(np.int64)


def reordered(bundles: Bundles, order: ArrayLike) -> Bundles:
    """The bundles in the order ``order`` (a permutation of the bundle numbers)."""
    order = validate.array_shape(
        "order", np.asarray(order, dtype=np.int64), (bundles.bundle_count,)
    )
    missing = np.sort(order) != np.arange(bundles.bundle_count)
    if np.any(missing):
        first = int(np.argmax(missing))
        raise validate.error(
            f"sorted(order)[{first}]",
            int(np.sort(order)[first]),
            "not a permutation of the bundle numbers",
            f"{first}: each bundle number 0 .. {bundles.bundle_count - 1} once",
        )
    counts = np.diff(bundles.offsets)
    node_index = _ranges(bundles.offsets[order], counts[order])
    segment_offsets = bundles.offsets - np.arange(bundles.bundle_count + 1)
    segment_index = _ranges(segment_offsets[order], counts[order] - 1)
    offsets = np.zeros(bundles.bundle_count + 1, dtype=np.int64)
    np.cumsum(counts[order], out=offsets[1:])
    return Bundles(
        nodes=bundles.nodes[node_index],
        offsets=offsets,
        rest_length=bundles.rest_length[segment_index],
        width=bundles.width[order],
        thickness=bundles.thickness[order],
        area=bundles.area[order],
        youngs_modulus=bundles.youngs_modulus[order],
    )


def _ranges(starts: NDArray[np.int64], counts: NDArray[np.int64]) -> NDArray[np.int64]:
    """``concatenate([arange(s, s + c) for s, c in zip(starts, counts)])``, vectorised."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(starts, counts) + np.arange(total) - offsets
