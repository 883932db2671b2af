"""Initial bundle architecture of a charge (thesis 5.1.2, eqs. 5.1 - 5.3, Fig. 5.1).

Each bundle is drawn, projected and placed:

1. a direction ``p_hat`` uniform on the sphere (5.1), mapped with the prescribed initial
   orientation tensor, ``p = A0 . p_hat / |A0 . p_hat|`` (5.2);
2. a straight chain of nominal length ``L`` in ``n`` equal elements starting at a random
   shift ``dx ~ U(dx_min, dx_max)`` per axis (5.3), where ``dx_min, dx_max`` are the
   smallest and largest shifts for which some node can lie inside the stack box;
3. the elements outside the stack are deleted. [smcsim choice] An element is outside when
   its midpoint is, so every kept element keeps its full length (no tiny stiff pieces);
   only the longest run of consecutive kept elements stays one bundle (for a box it is the
   only run). A placement that keeps no element is discarded.

Placements repeat until the fiber volume ``sum A_b l`` reaches the target fraction of the
stack volume; the last bundle is kept whole, so the achieved fraction exceeds the target by
at most one bundle's volume. Deterministic for a given seed. Initial overlaps are allowed;
the contact law resolves them in the first steps.

The mean length of the kept bundles and the mean kept length per placement (discarded
placements count as zero, the thesis's eq. 5.47 average, 7/12 L for its 50 mm stack and
25 mm bundles; continuous clipping of planar isotropic bundles gives 0.585 L there) are
reported. [smcsim choice] The bundles are numbered in the spatial order of their
centroids (grid cells of one element length, :func:`~smcsim.bundles.data.spatial_order`),
so that bundles close in space are close in memory. Lengths in m, areas in m^2, moduli
in Pa.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smcsim.bundles.data import Bundles, reordered, spatial_order
from smcsim.core import validate
from smcsim.geometry.charges import Stack
from smcsim.orientation.sampling import initial_state, sample_directions

__all__ = ["BundleSpec", "GenerationReport", "generate_bundles"]

_BATCH = 4096
_MAX_PLACEMENTS = 50_000_000


@dataclass(frozen=True, kw_only=True)
class BundleSpec:
    """What the bundles of a stack look like.

    Attributes:
        length: nominal bundle length ``L`` (m, > 0).
        elements: truss elements per bundle (>= 1).
        volume_fraction: target fiber volume fraction of the stack, in (0, 1).
        area: cross-section area ``A_b`` (m^2, > 0); thesis: 560 fibers of 20 um, 1.768e-7.
        width: cross-section width ``d_a`` (m); default: the equivalent diameter.
        youngs_modulus: axial modulus ``E`` (Pa, > 0); glass 72 GPa.
        initial_orientation: ``A0``, a state name (``planar_isotropic``, ``isotropic``,
            ``unidirectional``) or a (3, 3) orientation tensor.
        cut: delete the elements outside the stack (thesis 5.1.2); ``False`` keeps only
            bundles that lie wholly inside (then a bundle longer than the stack's diagonal
            is an error).
    """

    length: float
    elements: int
    volume_fraction: float
    area: float
    width: float | None = None
    youngs_modulus: float = 72.0e9
    initial_orientation: str | tuple = "planar_isotropic"
    cut: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", validate.positive("BundleSpec.length", self.length, "m"))
        elements = validate.integer_in_range("BundleSpec.elements", self.elements, lower=1)
        object.__setattr__(self, "elements", elements)
        fraction = validate.in_range(
            "BundleSpec.volume_fraction",
            self.volume_fraction,
            lower=0.0,
            upper=1.0,
            lower_closed=False,
            upper_closed=False,
        )
        object.__setattr__(self, "volume_fraction", fraction)
        object.__setattr__(self, "area", validate.positive("BundleSpec.area", self.area, "m^2"))
        diameter = float(np.sqrt(4.0 * self.area / np.pi))
        width = (
            diameter
            if self.width is None
            else validate.positive("BundleSpec.width", self.width, "m")
        )
        object.__setattr__(self, "width", width)
        modulus = validate.positive("BundleSpec.youngs_modulus", self.youngs_modulus, "Pa")
        object.__setattr__(self, "youngs_modulus", modulus)
        state = self.initial_orientation
        initial_state(state if isinstance(state, str) else np.asarray(state, dtype=float))

    @property
    def thickness(self) -> float:
        """``d_b = 4 A_b / (pi d_a)`` (m), so that ``pi d_a d_b / 4 = A_b``."""
        return 4.0 * self.area / (np.pi * self.width)

    @property
    def orientation_tensor(self) -> np.ndarray:
        state = self.initial_orientation
        return initial_state(state if isinstance(state, str) else np.asarray(state, dtype=float))


@dataclass(frozen=True)
class GenerationReport:
    """What a generation achieved, per stack and in total."""

    bundle_count: int
    segment_count: int
    placements: int
    target_volume_fraction: tuple[float, ...]
    achieved_volume_fraction: tuple[float, ...]
    mean_length: float
    mean_length_per_placement: float

    def as_dict(self) -> dict:
        return {
            "bundle_count": self.bundle_count,
            "segment_count": self.segment_count,
            "placements": self.placements,
            "target_volume_fraction": list(self.target_volume_fraction),
            "achieved_volume_fraction": list(self.achieved_volume_fraction),
            "mean_length_m": self.mean_length,
            "mean_length_per_placement_m": self.mean_length_per_placement,
        }


def _longest_run(keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First element and length of the longest run of True per row of ``keep`` (n, m)."""
    n, m = keep.shape
    padded = np.zeros((n, m + 2), dtype=np.int8)
    padded[:, 1:-1] = keep
    step = np.diff(padded, axis=1)
    rows_start, cols_start = np.nonzero(step == 1)
    _, cols_end = np.nonzero(step == -1)
    lengths = cols_end - cols_start
    best_length = np.zeros(n, dtype=np.int64)
    best_start = np.zeros(n, dtype=np.int64)
    order = np.lexsort((-lengths, rows_start))
    first = np.ones(order.size, dtype=bool)
    first[1:] = rows_start[order][1:] != rows_start[order][:-1]
    chosen = order[first]
    best_length[rows_start[chosen]] = lengths[chosen]
    best_start[rows_start[chosen]] = cols_start[chosen]
    return best_start, best_length


def _place(spec: BundleSpec, low: np.ndarray, high: np.ndarray, rng, count: int):
    """``count`` placements: node arrays (count, n + 1, 3), kept run start and length."""
    n = spec.elements
    directions = sample_directions(spec.orientation_tensor, count, rng=rng)
    steps = np.linspace(0.0, spec.length, n + 1)
    relative = steps[None, :, None] * directions[:, None, :]
    rel_low, rel_high = relative.min(axis=1), relative.max(axis=1)
    shift_low, shift_high = low - rel_high, high - rel_low
    shift = shift_low + rng.random((count, 3)) * (shift_high - shift_low)
    nodes = relative + shift[:, None, :]
    midpoints = 0.5 * (nodes[:, 1:] + nodes[:, :-1])
    keep = np.all((midpoints >= low) & (midpoints <= high), axis=2)
    if not spec.cut:
        inside = np.all((nodes >= low) & (nodes <= high), axis=(1, 2))
        keep &= inside[:, None]
    start, kept = _longest_run(keep)
    return nodes, start, kept


def generate_bundles(
    stacks: Sequence[Stack],
    specs: BundleSpec | Sequence[BundleSpec],
    *,
    seed: int,
) -> tuple[Bundles, GenerationReport]:
    """Bundles filling each stack box to its spec's fiber volume fraction (thesis 5.1.2).

    Args:
        stacks: the stack boxes (``Stack.origin``, ``Stack.size`` in m).
        specs: one :class:`BundleSpec` for all stacks or one per stack.
        seed: seed of ``numpy.random.default_rng``; the same seed gives the same bundles.

    Returns:
        The :class:`~smcsim.bundles.data.Bundles` (nodes numbered stack after stack) and a
        :class:`GenerationReport`.

    Raises:
        ValueError: no stack, a spec count that does not match, or a target that cannot be
            reached (a bundle volume above the target volume, or no element fits inside).
    """
    stacks = list(stacks)
    if not stacks:
        raise validate.error("len(stacks)", 0, "no stack", "at least one stack")
    spec_list = [specs] * len(stacks) if isinstance(specs, BundleSpec) else list(specs)
    if len(spec_list) != len(stacks):
        raise validate.error(
            "len(specs)", len(spec_list), "not one per stack", f"1 or {len(stacks)}, one per stack"
        )
    rng = np.random.default_rng(seed)
    node_parts, counts, rest_parts, props = [], [], [], []
    achieved, placements_total, kept_total = [], 0, 0.0
    for number, (stack, spec) in enumerate(zip(stacks, spec_list, strict=True)):
        low = np.asarray(stack.origin, dtype=float)
        high = np.asarray(stack.top_corner, dtype=float)
        stack_volume = float(np.prod(high - low))
        target = spec.volume_fraction * stack_volume
        element = spec.length / spec.elements
        diagonal = float(np.linalg.norm(high - low))
        if not spec.cut and spec.length > diagonal:
            raise validate.error(
                "BundleSpec.length",
                spec.length,
                f"exceeds the diagonal of stack {number} and cut = False",
                f"in (0, {diagonal:.6g}] m, or cut = True",
                "m",
            )
        if spec.area * element > target:
            raise validate.error(
                "BundleSpec.volume_fraction",
                spec.volume_fraction,
                f"stack {number} ({stack_volume:.6g} m^3) holds less than one element "
                f"({spec.area * element:.6g} m^3)",
                f"in [{spec.area * element / stack_volume:.6g}, 1)",
            )
        volume, placements = 0.0, 0
        while volume < target:
            if placements >= _MAX_PLACEMENTS:
                raise ValueError(
                    f"stack {number}: {placements} placements reached only a fiber volume "
                    f"fraction {volume / stack_volume:.4g} of the target "
                    f"{spec.volume_fraction!r}; the elements ({element:.6g} m) do not fit "
                    "the stack box"
                )
            nodes, start, kept = _place(spec, low, high, rng, _BATCH)
            cumulative = volume + np.cumsum(kept * element * spec.area)
            last = int(np.searchsorted(cumulative, target, side="left"))
            used = min(last + 1, _BATCH)
            placements += used
            nodes, start, kept = nodes[:used], start[:used], kept[:used]
            volume = float(cumulative[used - 1])
            alive = kept > 0
            column = np.arange(spec.elements + 1)[None, :]
            in_run = (column >= start[:, None]) & (column <= (start + kept)[:, None])
            node_parts.append(nodes[in_run & alive[:, None]])
            counts.append(kept[alive] + 1)
            rest_parts.append(np.full(int(kept[alive].sum()), element))
            row = [spec.width, spec.thickness, spec.area, spec.youngs_modulus]
            props.append(np.repeat([row], int(alive.sum()), axis=0))
            kept_total += float(kept.sum()) * element
        placements_total += placements
        achieved.append(volume / stack_volume)
    node_counts = np.concatenate(counts)
    offsets = np.zeros(node_counts.size + 1, dtype=np.int64)
    np.cumsum(node_counts, out=offsets[1:])
    properties = np.concatenate(props)
    bundles = Bundles(
        nodes=np.concatenate(node_parts),
        offsets=offsets,
        rest_length=np.concatenate(rest_parts),
        width=properties[:, 0],
        thickness=properties[:, 1],
        area=properties[:, 2],
        youngs_modulus=properties[:, 3],
    )
    element = min(spec.length / spec.elements for spec in spec_list)
    centroids = np.add.reduceat(bundles.nodes, bundles.offsets[:-1], axis=0)
    centroids /= np.diff(bundles.offsets)[:, None]
    bundles = reordered(bundles, spatial_order(centroids, element))
    lengths = bundles.bundle_lengths()
    report = GenerationReport(
        bundle_count=bundles.bundle_count,
        segment_count=bundles.segment_count,
        placements=placements_total,
        target_volume_fraction=tuple(spec.volume_fraction for spec in spec_list),
        achieved_volume_fraction=tuple(achieved),
        mean_length=float(lengths.mean()),
        mean_length_per_placement=kept_total / placements_total,
    )
    return bundles, report
