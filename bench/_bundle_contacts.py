"""Benchmark part: contact search and contact forces of bundle segments.

What it measures
----------------
Random straight segments (each its own bundle): length 2.5 mm, width and thickness
0.2 mm (elliptical cross-section, area pi d_a d_b / 4), directions planar isotropic
(uniform in the x-y plane), midpoints uniform in a cube whose edge gives the requested
fiber volume fraction, numbered in spatial order (``spatial_order``, as
``generate_bundles`` numbers its bundles; random numbering makes the contact kernels about
1.7x slower at 1e6 segments). The cutoff is the largest midpoint distance at which two segments
can interact: ``l + d_b + h_s`` with the lubrication range ``h_s = d_b`` (the default
``ContactLaw``), 2.9 mm; the skin is 0.05 mm. Timed (median of ``repeats`` after an untimed
warm-up call that compiles or loads the numba kernels):

- ``build``: ``SegmentNeighbours(cutoff, skin).pairs`` on a new object (a full build),
- ``reuse``: the second call at the same positions (the stored list filtered, no build),
- ``forces``: ``contact_forces`` on the pairs (node velocities random, 1 mm/s),
- ``kdtree``: the reference, ``scipy.spatial.cKDTree`` build plus ``query_pairs(r=cutoff)``
  (ndarray output); its pair count must equal the build's.

The segment-distance list, ``SegmentNeighbours.segment_pairs`` with the reach
``d_b (1 + interaction_range)`` (equal thickness: touching at an axis distance <= d_b,
lubrication within d_b + h_s), 0.4 mm, and the same skin:

- ``segment_build``: a full build on a new object,
- ``segment_reuse``: the second call at the same positions (the stored list filtered by the
  exact distance),
- ``segment_forces``: ``contact_forces`` on its pairs; its interacting and touching pair
  counts must equal those on the midpoint candidates (``segment_pairs_match``),
- ``search_plus_forces_build`` / ``_reuse``: the search plus forces of a step that builds
  the list / reuses it.

Goal: search + forces for 1e6 segments within 1.5 s on 2 cores (``goal_met``: midpoint
build + forces; ``segment_goal_met`` / ``segment_reuse_goal_met``: the segment list's build
and reuse steps). Wall times from
``time.perf_counter``; the machine may be shared, so the 1-minute load average is stored.
Run ``python bench/_bundle_contacts.py`` from the repository root for a table.
"""

from __future__ import annotations

import os

# Spinning OpenBLAS workers take the cores numba's kernels run on (see bench/flow.py).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics
from collections.abc import Callable
from functools import partial

import numba
import numpy as np
from scipy.spatial import cKDTree

from _common import load_average, render, timed
from smcsim.bundles.contacts import ContactLaw, contact_forces
from smcsim.bundles.data import spatial_order
from smcsim.bundles.neighbours import SegmentNeighbours

LENGTH = 2.5e-3
WIDTH = 0.2e-3
THICKNESS = 0.2e-3
SKIN = 0.05e-3
VISCOSITY = 1.0e5
MOBILITY = 1.0e-3
DT = 1.0e-3
SPEED = 1.0e-3
GOAL_SEGMENTS = 1_000_000
GOAL_SECONDS = 1.5


def segments(count: int, volume_fraction: float, seed: int) -> dict[str, np.ndarray]:
    """``count`` planar-isotropic segments in a cube at ``volume_fraction``."""
    rng = np.random.default_rng(seed)
    volume = np.pi * WIDTH * THICKNESS / 4.0 * LENGTH
    edge = (count * volume / volume_fraction) ** (1.0 / 3.0)
    midpoints = rng.random((count, 3)) * edge
    midpoints = midpoints[spatial_order(midpoints, LENGTH)]  # numbered as generate_bundles does
    angle = rng.random(count) * 2.0 * np.pi
    half = 0.5 * LENGTH * np.stack([np.cos(angle), np.sin(angle), np.zeros(count)], axis=1)
    nodes = np.empty((2 * count, 3))
    nodes[0::2] = midpoints - half
    nodes[1::2] = midpoints + half
    return {
        "nodes": nodes,
        "velocities": rng.normal(scale=SPEED, size=nodes.shape),
        "segment_start": 2 * np.arange(count, dtype=np.int64),
        "segment_bundle": np.arange(count, dtype=np.int64),
        "midpoints": midpoints,
        "edge": np.array(edge),
    }


def median_time(function: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Median wall time of ``repeats`` calls after a warm-up call, and the last result."""
    function()
    times, result = [], None
    for _ in range(repeats):
        seconds, result = timed(function)
        times.append(seconds)
    return float(statistics.median(times)), result


def measure(count: int, volume_fraction: float, repeats: int) -> dict:
    """Counts and median seconds for ``count`` segments at ``volume_fraction``."""
    law = ContactLaw()
    cutoff = LENGTH + THICKNESS + law.interaction_range * THICKNESS
    data = segments(count, volume_fraction, seed=count)
    midpoints, bundle = data["midpoints"], data["segment_bundle"]
    load = load_average()

    def build():
        return SegmentNeighbours(cutoff, SKIN).pairs(midpoints, bundle)

    build_s, pairs = median_time(build, repeats)
    segment = measure_segments(data, law, repeats)
    neighbours = SegmentNeighbours(cutoff, SKIN)
    neighbours.pairs(midpoints, bundle)
    reuse_s, reused = median_time(partial(neighbours.pairs, midpoints, bundle), repeats)
    per_segment = np.ones(count)
    forces = partial(
        contact_forces, data["nodes"], data["velocities"], data["segment_start"], bundle,
        per_segment * WIDTH, per_segment * THICKNESS, per_segment * VISCOSITY,
        per_segment * MOBILITY, pairs, law, DT,
    )  # fmt: skip
    forces_s, result = median_time(forces, repeats)

    def reference():
        return cKDTree(midpoints).query_pairs(r=cutoff, output_type="ndarray")

    kdtree_s, reference_pairs = median_time(reference, repeats)
    goal = count == GOAL_SEGMENTS
    segment_result = segment.pop("result")
    segment_forces_s = segment["segment_forces_s"]
    return {
        "segments": count,
        "volume_fraction": volume_fraction,
        "box_edge_m": float(data["edge"]),
        "cutoff_m": cutoff,
        "skin_m": SKIN,
        "candidate_pairs": len(pairs),
        "stored_pairs": neighbours.stored_pairs,
        "kdtree_pairs": len(reference_pairs),
        "pairs_match_kdtree": len(pairs) == len(reference_pairs) == len(reused),
        "interacting_pairs": result.pair_count,
        "touching_pairs": result.touching_pairs,
        "contacts_per_segment": 2.0 * result.touching_pairs / count,
        "build_s": build_s,
        "reuse_s": reuse_s,
        "forces_s": forces_s,
        "build_plus_forces_s": build_s + forces_s,
        "kdtree_s": kdtree_s,
        "repeats": repeats,
        "numba_threads": numba.get_num_threads(),
        "load_average": load,
        "goal_met": build_s + forces_s <= GOAL_SECONDS if goal else None,
        **segment,
        "segment_interacting_pairs": segment_result.pair_count,
        "segment_pairs_match": (
            segment_result.pair_count == result.pair_count
            and segment_result.touching_pairs == result.touching_pairs
        ),
        "search_plus_forces_build_s": segment["segment_build_s"] + segment_forces_s,
        "search_plus_forces_reuse_s": segment["segment_reuse_s"] + segment_forces_s,
        "segment_goal_met": (
            segment["segment_build_s"] + segment_forces_s <= GOAL_SECONDS if goal else None
        ),
        "segment_reuse_goal_met": (
            segment["segment_reuse_s"] + segment_forces_s <= GOAL_SECONDS if goal else None
        ),
    }


def measure_segments(data: dict[str, np.ndarray], law: ContactLaw, repeats: int) -> dict:
    """Counts and median seconds of the segment-distance list and of the forces on its
    pairs (with the ContactResult under ``result``)."""
    nodes, bundle = data["nodes"], data["segment_bundle"]
    starts = np.ascontiguousarray(nodes[data["segment_start"]])
    ends = np.ascontiguousarray(nodes[data["segment_start"] + 1])
    reach = THICKNESS * (1.0 + law.interaction_range)
    count = len(bundle)

    def build():
        return SegmentNeighbours(LENGTH, SKIN).segment_pairs(starts, ends, bundle, reach)

    build_s, pairs = median_time(build, repeats)
    neighbours = SegmentNeighbours(LENGTH, SKIN)
    neighbours.segment_pairs(starts, ends, bundle, reach)
    reuse = partial(neighbours.segment_pairs, starts, ends, bundle, reach)
    reuse_s, reused = median_time(reuse, repeats)
    assert neighbours.rebuilds == 1 and len(reused) == len(pairs)
    per_segment = np.ones(count)
    forces = partial(
        contact_forces, nodes, data["velocities"], data["segment_start"], bundle,
        per_segment * WIDTH, per_segment * THICKNESS, per_segment * VISCOSITY,
        per_segment * MOBILITY, pairs, law, DT,
    )  # fmt: skip
    forces_s, result = median_time(forces, repeats)
    return {
        "segment_reach_m": reach,
        "segment_pairs": len(pairs),
        "segment_stored_pairs": neighbours.stored_segment_pairs,
        "segment_build_s": build_s,
        "segment_reuse_s": reuse_s,
        "segment_forces_s": forces_s,
        "result": result,
    }


def run(
    segment_counts: tuple[int, ...] = (100_000, 1_000_000),
    volume_fraction: float = 0.1,
    repeats: int = 3,
) -> list[dict]:
    """One row of :func:`measure` per segment count."""
    return [measure(count, volume_fraction, repeats) for count in segment_counts]


if __name__ == "__main__":
    columns = [
        "segments", "candidate_pairs", "touching_pairs", "build_s", "reuse_s", "forces_s",
        "build_plus_forces_s", "kdtree_s", "pairs_match_kdtree", "goal_met",
    ]  # fmt: skip
    segment_columns = [
        "segments", "segment_pairs", "segment_stored_pairs", "segment_build_s",
        "segment_reuse_s", "segment_forces_s", "search_plus_forces_build_s",
        "search_plus_forces_reuse_s", "segment_pairs_match", "segment_goal_met",
        "segment_reuse_goal_met",
    ]  # fmt: skip
    table = run()
    for title, names in (
        ("bundle contacts (midpoint candidates: search and forces)", columns),
        ("bundle contacts (segment-distance list: search and forces)", segment_columns),
    ):
        render(
            title,
            names,
            [[f"{row[c]:.3g}" if isinstance(row[c], float) else str(row[c]) for c in names]
             for row in table],
        )  # fmt: skip
