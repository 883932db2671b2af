"""Bundle-bundle contacts (thesis 5.23 - 5.44): the midpoint cell list against brute force and
scipy's cKDTree, the segment-distance list against brute force, exact segment closest points
against segment_closest_points and a direct minimisation, and the contact forces (penalty,
stability cap, Coulomb friction, lubrication, tangential cap, Newton's third law) in
configurations with known answers.
"""

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from smcsim.bundles.contacts import (
    ContactLaw,
    closest_points,
    contact_forces,
    lubrication_gap,
)
from smcsim.bundles.neighbours import SegmentNeighbours
from smcsim.orientation.contacts import segment_closest_points

MM = 1e-3


def chain_midpoints(bundles: int, step: float, box: float, seed: int):
    """Midpoints of random-walk chains of 1 .. 5 segments (``step`` apart) in a cube."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 6, size=bundles)
    bundle = np.repeat(np.arange(bundles), sizes)
    steps = rng.normal(size=(len(bundle), 3))
    steps *= step / np.linalg.norm(steps, axis=1, keepdims=True)
    first = np.r_[0, np.cumsum(sizes)[:-1]]
    steps[first] = rng.random((bundles, 3)) * box
    midpoints = np.cumsum(steps, axis=0)
    midpoints -= np.repeat(np.cumsum(steps, axis=0)[first] - steps[first], sizes, axis=0)
    return midpoints, bundle


def without_chain_neighbours(pairs, bundle):
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    chain = (bundle[pairs[:, 0]] == bundle[pairs[:, 1]]) & (np.abs(pairs[:, 0] - pairs[:, 1]) == 1)
    return pairs[~chain]


def brute_force_pairs(midpoints, bundle, cutoff):
    i, j = np.triu_indices(len(midpoints), k=1)
    d2 = ((midpoints[i] - midpoints[j]) ** 2).sum(axis=1)
    return without_chain_neighbours(np.stack([i, j], axis=1)[d2 <= cutoff**2], bundle)


def kdtree_pairs(midpoints, bundle, cutoff):
    found = cKDTree(midpoints).query_pairs(r=cutoff, output_type="ndarray")
    return without_chain_neighbours(found, bundle)


def assert_same_pairs(found, expected):
    assert found.dtype == np.int64 and found.ndim == 2 and found.shape[1] == 2
    assert np.all(found[:, 0] < found[:, 1])
    rows = np.unique(found, axis=0)
    assert len(rows) == len(found), "duplicate pairs"
    np.testing.assert_array_equal(rows, np.unique(expected, axis=0))


# --------------------------------------------------------------------------------------
# Cell list


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cell_list_equals_brute_force_with_chains(seed):
    """Small random chain sets: the pairs equal all pairs i < j within the cutoff, chain
    neighbours excluded and segments two apart in one bundle included."""
    midpoints, bundle = chain_midpoints(120, step=0.6, box=4.0, seed=seed)
    cutoff = 1.0 + 0.1 * seed
    found = SegmentNeighbours(cutoff, skin=0.0).pairs(midpoints, bundle)
    expected = brute_force_pairs(midpoints, bundle, cutoff)
    assert_same_pairs(found, expected)
    same = bundle[found[:, 0]] == bundle[found[:, 1]]
    assert np.any(same & (found[:, 1] - found[:, 0] >= 2)), "same-bundle pairs not exercised"


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_cell_list_equals_kdtree(seed):
    """Some thousand segments in a flat box (few cells in z): equal to cKDTree.query_pairs."""
    midpoints, bundle = chain_midpoints(1500, step=0.4, box=20.0, seed=seed)
    midpoints[:, 2] *= 0.1
    cutoff = 0.9
    found = SegmentNeighbours(cutoff, skin=0.2).pairs(midpoints, bundle)
    assert len(found) > 5000
    assert_same_pairs(found, kdtree_pairs(midpoints, bundle, cutoff))


def test_verlet_list_stays_exact_below_the_skin_and_rebuilds_above():
    """Moves below skin/2 reuse the stored list (no rebuild) and stay exact; one midpoint
    moved further, another segment count or other bundle numbers rebuild."""
    rng = np.random.default_rng(7)
    midpoints, bundle = chain_midpoints(800, step=0.4, box=12.0, seed=7)
    cutoff, skin = 0.8, 0.3
    neighbours = SegmentNeighbours(cutoff, skin)
    assert_same_pairs(neighbours.pairs(midpoints, bundle), kdtree_pairs(midpoints, bundle, 0.8))
    assert neighbours.rebuilds == 1
    for _ in range(3):
        move = rng.normal(size=midpoints.shape)
        move *= 0.49 * skin / 2 / np.linalg.norm(move, axis=1, keepdims=True)
        moved = midpoints + move
        found = neighbours.pairs(moved, bundle)
        assert neighbours.rebuilds == 1
        assert_same_pairs(found, kdtree_pairs(moved, bundle, cutoff))
    moved = moved.copy()
    moved[17] += [0.51 * skin, 0.0, 0.0]
    assert_same_pairs(neighbours.pairs(moved, bundle), kdtree_pairs(moved, bundle, cutoff))
    assert neighbours.rebuilds == 2
    fewer = moved[:-3]
    assert_same_pairs(
        neighbours.pairs(fewer, bundle[:-3]), kdtree_pairs(fewer, bundle[:-3], cutoff)
    )
    assert neighbours.rebuilds == 3
    singles = np.arange(len(fewer))
    assert_same_pairs(neighbours.pairs(fewer, singles), kdtree_pairs(fewer, singles, cutoff))
    assert neighbours.rebuilds == 4
    assert neighbours.stored_pairs >= len(kdtree_pairs(fewer, singles, cutoff))


def test_cell_list_degenerate_sets():
    """No segments, one segment, coincident midpoints (one cell) and a wide sparse set."""
    neighbours = SegmentNeighbours(1.0)
    assert neighbours.pairs(np.zeros((0, 3)), np.zeros(0, dtype=int)).shape == (0, 2)
    assert neighbours.pairs(np.zeros((1, 3)), np.zeros(1, dtype=int)).shape == (0, 2)
    same = neighbours.pairs(np.zeros((4, 3)), np.array([0, 0, 1, 1]))
    assert_same_pairs(same, np.array([[0, 2], [0, 3], [1, 2], [1, 3]]))
    sparse = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1e6, 0.0, 0.0], [1e6, 0.9, 0.0]])
    assert_same_pairs(neighbours.pairs(sparse, np.arange(4)), np.array([[0, 1], [2, 3]]))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ((0.0, 0.0), r"^SegmentNeighbours\.cutoff = 0\.0 m: zero \(expected > 0 m\)$"),
        ((np.nan, 0.0), r"^SegmentNeighbours\.cutoff = nan m: not a number"),
        ((1.0, -0.1), r"^SegmentNeighbours\.skin = -0\.1 m: negative \(expected >= 0 m\)$"),
    ],
)
def test_segment_neighbours_rejects_bad_parameters(arguments, message):
    with pytest.raises(ValueError, match=message):
        SegmentNeighbours(*arguments)


def test_segment_neighbours_rejects_bad_arrays():
    neighbours = SegmentNeighbours(1.0)
    with pytest.raises(
        ValueError, match=r"^midpoints\.shape = \(4, 2\): wrong shape \(expected \(S, 3\)\)$"
    ):
        neighbours.pairs(np.zeros((4, 2)), np.zeros(4, dtype=int))
    with pytest.raises(ValueError, match=r"^midpoints\[0, 0\] = nan m: not a number"):
        neighbours.pairs(np.full((2, 3), np.nan), np.zeros(2, dtype=int))
    with pytest.raises(ValueError, match=r"^segment_bundle\.dtype = 'float64': not integers"):
        neighbours.pairs(np.zeros((4, 3)), np.zeros(4))
    with pytest.raises(ValueError, match=r"^segment_bundle\.shape = \(3,\): .*\(expected \(4,\)\)"):
        neighbours.pairs(np.zeros((4, 3)), np.zeros(3, dtype=int))


# --------------------------------------------------------------------------------------
# Segment-distance list


def chain_segments(bundles: int, step: float, box: float, seed: int, flat: float = 1.0):
    """Nodes of random-walk chains of 1 .. 5 segments (``step`` long) in a cube (z scaled by
    ``flat``): end points (S, 3) twice, the first node of each segment and its bundle."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 6, size=bundles)
    counts = sizes + 1
    steps = rng.normal(size=(counts.sum(), 3))
    steps[:, 2] *= flat
    steps *= step / np.linalg.norm(steps, axis=1, keepdims=True)
    offsets = np.r_[0, np.cumsum(counts)]
    steps[offsets[:-1]] = rng.random((bundles, 3)) * box * [1.0, 1.0, flat]
    nodes = np.cumsum(steps, axis=0)
    nodes -= np.repeat(nodes[offsets[:-1]] - steps[offsets[:-1]], counts, axis=0)
    last = np.zeros(len(nodes), dtype=bool)
    last[offsets[1:] - 1] = True
    start = np.flatnonzero(~last)
    return nodes, start, np.repeat(np.arange(bundles), sizes)


def brute_force_segment_pairs(starts, ends, bundle, reach):
    """All pairs i < j whose segments are within ``reach`` (segment_closest_points), chain
    neighbours excluded."""
    i, j = np.triu_indices(len(starts), k=1)
    distance = segment_closest_points(starts[i], ends[i], starts[j], ends[j]).dist
    return without_chain_neighbours(np.stack([i, j], axis=1)[distance <= reach], bundle)


@pytest.mark.parametrize(("seed", "flat"), [(0, 1.0), (1, 1.0), (2, 0.05), (3, 0.0)])
def test_segment_pairs_equal_brute_force_with_chains(seed, flat):
    """Random chains (3D, nearly planar, planar): the pairs equal all pairs i < j whose
    segments are within the reach, chain neighbours excluded and segments two apart in one
    bundle included."""
    nodes, start, bundle = chain_segments(150, step=0.6, box=4.0, seed=seed, flat=flat)
    starts, ends = nodes[start], nodes[start + 1]
    reach = 0.2 + 0.1 * seed
    neighbours = SegmentNeighbours(1.0, skin=0.1)
    found = neighbours.segment_pairs(starts, ends, bundle, reach)
    expected = brute_force_segment_pairs(starts, ends, bundle, reach)
    assert len(expected) > 100
    assert_same_pairs(found, expected)
    same = bundle[found[:, 0]] == bundle[found[:, 1]]
    assert np.any(same & (found[:, 1] - found[:, 0] >= 2)), "same-bundle pairs not exercised"
    assert neighbours.rebuilds == 1
    assert neighbours.stored_segment_pairs >= len(found)
    assert neighbours.stored_pairs == 0


def test_segment_list_stays_exact_below_half_the_skin_and_rebuilds_above():
    """Node moves below skin/2 reuse the stored list (no rebuild) and stay exact; one node
    moved further, another reach, segment count or bundle numbering rebuild; builds of the
    midpoint list count too and leave the segment list stored."""
    rng = np.random.default_rng(8)
    nodes, start, bundle = chain_segments(200, step=0.5, box=5.0, seed=8)
    reach, skin = 0.3, 0.2
    neighbours = SegmentNeighbours(1.0, skin)

    def check(moved, reach=reach, bundle=bundle, start=start):
        found = neighbours.segment_pairs(moved[start], moved[start + 1], bundle, reach)
        expected = brute_force_segment_pairs(moved[start], moved[start + 1], bundle, reach)
        assert_same_pairs(found, expected)

    check(nodes)
    assert neighbours.rebuilds == 1
    stored = neighbours.stored_segment_pairs
    for _ in range(3):
        move = rng.normal(size=nodes.shape)
        move *= 0.49 * skin / 2 / np.linalg.norm(move, axis=1, keepdims=True)
        moved = nodes + move
        check(moved)
        assert neighbours.rebuilds == 1 and neighbours.stored_segment_pairs == stored
    neighbours.pairs((moved[start] + moved[start + 1]) / 2, bundle)
    assert neighbours.rebuilds == 2
    check(moved)
    assert neighbours.rebuilds == 2
    moved = moved.copy()
    moved[start[17] + 1] = nodes[start[17] + 1] + [0.0, 0.51 * skin, 0.0]
    check(moved)
    assert neighbours.rebuilds == 3
    check(moved, reach=0.25)
    assert neighbours.rebuilds == 4
    check(moved, reach=0.25, bundle=bundle[:-3], start=start[:-3])
    assert neighbours.rebuilds == 5
    singles = np.arange(len(start))
    check(moved, reach=0.25, bundle=singles)
    assert neighbours.rebuilds == 6


def test_segment_list_keeps_pairs_within_reach_plus_skin():
    """Parallel segments reach + 0.9 skin apart at the build, each moved 0.46 skin towards
    the other (end points below skin/2): now reach - 0.02 skin apart, returned without a
    rebuild; moved apart again they drop out."""
    reach, skin = 0.3, 0.1
    gap = reach + 0.9 * skin
    starts = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, gap]])
    ends = starts + np.array([1.0, 0.0, 0.0])
    bundle = np.array([0, 1])
    neighbours = SegmentNeighbours(1.0, skin)
    assert neighbours.segment_pairs(starts, ends, bundle, reach).shape == (0, 2)
    assert neighbours.stored_segment_pairs == 1
    shift = np.array([[0.0, 0.0, 0.46 * skin], [0.0, 0.0, -0.46 * skin]])
    found = neighbours.segment_pairs(starts + shift, ends + shift, bundle, reach)
    np.testing.assert_array_equal(found, [[0, 1]])
    assert neighbours.segment_pairs(starts, ends, bundle, reach).shape == (0, 2)
    assert neighbours.rebuilds == 1


def test_segment_pairs_degenerate_sets():
    """No segments, one segment, point segments, coincident segments, touching segments at
    reach 0, a straight chain (segments two apart are one segment length apart) and a wide
    sparse set."""
    neighbours = SegmentNeighbours(1.0)
    empty = np.zeros((0, 3))
    assert neighbours.segment_pairs(empty, empty, np.zeros(0, int), 0.1).shape == (0, 2)
    one = np.zeros((1, 3))
    assert neighbours.segment_pairs(one, one + 1.0, np.zeros(1, int), 0.1).shape == (0, 2)
    points = np.zeros((4, 3))
    found = neighbours.segment_pairs(points, points, np.array([0, 0, 1, 1]), 0.0)
    assert_same_pairs(found, np.array([[0, 2], [0, 3], [1, 2], [1, 3]]))
    starts = np.array([[-1.0, 0, 0], [0, -1, 0], [0, -1, 0.5], [5, 5, 5]])
    ends = np.array([[1.0, 0, 0], [0, 1, 0], [0, 1, 0.5], [5, 5, 5]])
    found = neighbours.segment_pairs(starts, ends, np.arange(4), 0.0)
    assert_same_pairs(found, np.array([[0, 1]]))
    chain = np.zeros((7, 3))
    chain[:, 0] = np.arange(7) * 0.1
    found = neighbours.segment_pairs(chain[:-1], chain[1:], np.zeros(6, int), 0.15)
    assert_same_pairs(found, np.array([[i, i + 2] for i in range(4)]))
    sparse = np.array([[0.0, 0, 0], [0.5, 0, 0], [1e6, 0, 0], [1e6, 0.9, 0]])
    found = neighbours.segment_pairs(sparse, sparse + np.array([0.0, 0.0, 1.0]), np.arange(4), 0.9)
    assert_same_pairs(found, np.array([[0, 1], [2, 3]]))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"starts": np.zeros((4, 2))}, r"^starts\.shape = \(4, 2\): .*\(expected \(S, 3\)\)$"),
        ({"ends": np.zeros((3, 3))}, r"^ends\.shape = \(3, 3\): .*\(expected \(4, 3\)\)$"),
        ({"starts": np.full((4, 3), np.nan)}, r"^starts\[0, 0\] = nan m: not a number"),
        ({"ends": np.full((4, 3), np.inf)}, r"^ends\[0, 0\] = inf m: not finite"),
        ({"segment_bundle": np.zeros(4)}, r"^segment_bundle\.dtype = 'float64': not integers"),
        ({"segment_bundle": np.zeros(3, int)}, r"^segment_bundle\.shape = .*\(expected \(4,\)\)"),
        ({"reach": -0.1}, r"^SegmentNeighbours\.reach = -0\.1 m: negative \(expected >= 0 m\)$"),
        ({"reach": np.nan}, r"^SegmentNeighbours\.reach = nan m: not a number"),
        ({"reach": np.inf}, r"^SegmentNeighbours\.reach = inf m: not finite"),
        ({"reach": "1"}, r"^SegmentNeighbours\.reach = '1': not a real number"),
        ({"reach": True}, r"^SegmentNeighbours\.reach = True: not a real number"),
    ],
)
def test_segment_pairs_reject_bad_input(change, message):
    arguments = {"starts": np.zeros((4, 3)), "ends": np.ones((4, 3)),
                 "segment_bundle": np.arange(4), "reach": 0.1} | change  # fmt: skip
    neighbours = SegmentNeighbours(1.0)
    with pytest.raises(ValueError, match=message):
        neighbours.segment_pairs(**arguments)
    assert neighbours.rebuilds == 0


# --------------------------------------------------------------------------------------
# Closest points


def special_segments():
    """(p1, q1, p2, q2): crossing, skew, parallel, collinear overlapping and disjoint,
    T-shaped, point segments."""
    return np.array(
        [
            [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]],
            [[-1, 0, 0], [1, 0, 0], [0.3, -1, 0.5], [0.3, 1, 0.5]],
            [[0, 0, 0], [2, 0, 0], [0.5, 1, 0], [3, 1, 0]],
            [[0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0]],
            [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]],
            [[0, 0, 0], [2, 0, 0], [1, 0.5, 0], [1, 2, 0]],
            [[0, 0, 0], [0, 0, 0], [1, -1, 1], [1, 1, 1]],
            [[0, 0, 0], [0, 0, 0], [1, 1, 1], [1, 1, 1]],
            [[0, 0, 0], [1, 1e-9, 0], [0, 1, 0], [1, 1, 1e-9]],
        ],
        dtype=float,
    )


def test_closest_points_equal_segment_closest_points():
    """Random and special pairs: s, t and the distance equal the NumPy reference (Ericson
    5.1.9) to round-off."""
    rng = np.random.default_rng(11)
    random = rng.normal(size=(2000, 4, 3))
    segments = np.concatenate([special_segments(), random])
    p1, q1, p2, q2 = np.moveaxis(segments, 1, 0)
    found = closest_points(p1, q1, p2, q2)
    reference = segment_closest_points(p1, q1, p2, q2)
    np.testing.assert_allclose(found.s, reference.s, atol=1e-12)
    np.testing.assert_allclose(found.t, reference.t, atol=1e-12)
    np.testing.assert_allclose(found.distance, reference.dist, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(found.distance[:6], [0, 0.5, 1, 0, 1, 0.5], atol=1e-15)


def test_closest_points_against_direct_minimisation():
    """|c1 - c2|^2 minimised over a 101 x 101 grid of (s, t) and refined with L-BFGS-B
    within [0, 1]^2 is never below the kernel's (up to the rounding of evaluating it: 4 ulp
    of |c1 - c2|^2 = 4 were seen at the same (s, t)), and matches it to 1e-10. (The last special
    pair, 1e-9 rad from parallel, is left out: below 1.5e-8 rad segments count as parallel,
    which is exact to about the angle times the length.)"""
    rng = np.random.default_rng(12)
    segments = np.concatenate([special_segments()[:-1], rng.normal(size=(40, 4, 3))])
    grid = np.linspace(0.0, 1.0, 101)
    s_grid, t_grid = np.meshgrid(grid, grid, indexing="ij")
    for p1, q1, p2, q2 in segments:
        found = closest_points(p1, q1, p2, q2)

        def distance2(x, p1=p1, q1=q1, p2=p2, q2=q2):
            w = p1 + x[0] * (q1 - p1) - p2 - x[1] * (q2 - p2)
            return float(w @ w)

        points = (
            p1 + s_grid[..., None] * (q1 - p1) - p2 - t_grid[..., None] * (q2 - p2)
        )  # fmt: skip
        best = np.unravel_index(np.argmin((points**2).sum(axis=-1)), s_grid.shape)
        start = [s_grid[best], t_grid[best]]
        result = minimize(distance2, start, bounds=[(0, 1), (0, 1)], method="L-BFGS-B",
                          options={"ftol": 1e-15, "gtol": 1e-12})  # fmt: skip
        direct2 = min(result.fun, distance2(start))
        assert found.distance**2 <= direct2 + 1e-15 * max(1.0, direct2)  # rounding only
        assert found.distance**2 == pytest.approx(direct2, abs=1e-10)
        assert distance2([found.s, found.t]) == pytest.approx(found.distance**2, abs=1e-14)


def test_closest_points_rejects_bad_shape():
    with pytest.raises(
        ValueError,
        match=r"segment end points\.shape = \(2,\): wrong shape \(expected \(\.\.\., 3\)\)",
    ):
        closest_points(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))


# --------------------------------------------------------------------------------------
# Forces on two segments


def two_segments(p1, q1, p2, q2, *, velocities=None, thickness=0.2 * MM, width=0.2 * MM,
                 viscosity=100.0, mobility=1e-3):  # fmt: skip
    """Arguments of contact_forces for segments [p1, q1] (bundle 0) and [p2, q2] (bundle 1)
    in mm, with all per-segment values equal."""
    nodes = np.array([p1, q1, p2, q2], dtype=float) * MM
    velocity = np.zeros((4, 3)) if velocities is None else np.asarray(velocities, dtype=float)
    return {
        "nodes": nodes,
        "velocities": velocity,
        "segment_start": np.array([0, 2]),
        "segment_bundle": np.array([0, 1]),
        "width": np.full(2, width),
        "thickness": np.full(2, thickness),
        "viscosity": np.full(2, viscosity),
        "mobility": np.full(2, mobility),
        "pairs": np.array([[0, 1]]),
    }


CROSSING = ((-1, 0, 0), (1, 0, 0), (0, -1, 0.15), (0, 1, 0.15))
"""Two 2 mm segments crossing at their middles, axes 0.15 mm apart: with 0.2 mm thickness
the surface gap is g = -0.05 mm."""

NO_LUBRICATION = ContactLaw(lubrication=False)


def test_penalty_force_of_crossing_segments_eq_5_23():
    """f_n = -K g n with g = -5e-5 m, n = (c1 - c2)/|c1 - c2| = -e_z, K = 1e4 N/m: 0.5 N
    pushing segment 1 down and segment 2 up, split evenly (s = t = 1/2)."""
    result = contact_forces(**two_segments(*CROSSING), law=NO_LUBRICATION, dt=1e-3)
    np.testing.assert_allclose(result.gap, [-0.05 * MM], rtol=1e-12)
    expected = np.array([[0, 0, -0.25], [0, 0, -0.25], [0, 0, 0.25], [0, 0, 0.25]])
    np.testing.assert_allclose(result.forces, expected, rtol=1e-12, atol=1e-15)
    assert result.pair_count == 1 and result.touching_pairs == 1
    np.testing.assert_array_equal(result.contacts_per_segment, [1, 1])
    apart = contact_forces(**two_segments(*CROSSING[:2], (0, -1, 0.25), (0, 1, 0.25)),
                           law=NO_LUBRICATION, dt=1e-3)  # fmt: skip
    np.testing.assert_allclose(apart.gap, [0.05 * MM], rtol=1e-12)
    assert apart.pair_count == 0 and not np.any(apart.forces)


def test_stability_cap_resolves_the_overlap_in_one_step():
    """K_eff = min(K_c, 1 / (dt (m1 + m2))) = 1 / (1e-3 * 2e-3) = 5e5 N/m for K_c = 1e9:
    |f| = 25 N, and one overdamped step (x += dt m F per segment) closes the gap to 0."""
    arguments = two_segments(*CROSSING)
    result = contact_forces(**arguments, law=ContactLaw(stiffness=1e9, lubrication=False),
                            dt=1e-3)  # fmt: skip
    np.testing.assert_allclose(result.forces[:2].sum(axis=0), [0, 0, -25.0], rtol=1e-12)
    segment_force = np.repeat(result.forces.reshape(2, 2, 3).sum(axis=1), 2, axis=0)
    moved = arguments | {"nodes": arguments["nodes"] + 1e-3 * 1e-3 * segment_force}
    after = contact_forces(**moved, law=NO_LUBRICATION, dt=1e-3)
    assert abs(after.gap[0]) < 1e-15


def test_stability_cap_counts_the_pairs_acting_on_a_segment():
    """One segment along x crossed by three segments along y, each overlapping it by
    0.05 mm: the cap uses M = n1 m1 + n2 m2 = 3 m + m (n counts the pairs acting on each
    segment), K_eff = 1 / (dt 4 m) = 2.5e5 N/m, so each push is 12.5 N and the long
    segment, pushed three times, moves by dt m 37.5 N = 0.0375 mm: no overshoot past the
    0.05 mm overlap (with the single-pair cap it would move 0.075 mm)."""
    nodes = np.array(
        [[-3, 0, 0], [3, 0, 0], [-2, -1, 0.15], [-2, 1, 0.15], [0, -1, 0.15], [0, 1, 0.15],
         [2, -1, 0.15], [2, 1, 0.15]], dtype=float,
    ) * MM  # fmt: skip
    arguments = {
        "nodes": nodes,
        "velocities": np.zeros_like(nodes),
        "segment_start": np.array([0, 2, 4, 6]),
        "segment_bundle": np.array([0, 1, 2, 3]),
        "width": np.full(4, 0.2 * MM),
        "thickness": np.full(4, 0.2 * MM),
        "viscosity": np.full(4, 100.0),
        "mobility": np.full(4, 1e-3),
        "pairs": np.array([[0, 1], [0, 2], [0, 3]]),
    }
    result = contact_forces(**arguments, law=ContactLaw(stiffness=1e9, lubrication=False),
                            dt=1e-3)  # fmt: skip
    np.testing.assert_allclose(result.forces[:2].sum(axis=0), [0, 0, -37.5], rtol=1e-12)
    for k in (1, 2, 3):
        pair = result.forces[2 * k : 2 * k + 2].sum(axis=0)
        np.testing.assert_allclose(pair, [0, 0, 12.5], rtol=1e-12)
    assert result.contacts_per_segment.tolist() == [3, 1, 1, 1]


@pytest.mark.parametrize(
    ("speed", "velocity_scale", "expected"),
    [(1e-3, 1e-6, -0.15), (1e-3, 1e-2, -0.015), (1e-5, 1e-6, -0.0025)],
)
def test_coulomb_friction_opposes_sliding_eq_5_24(speed, velocity_scale, expected):
    """Segment 1 slides along x at `speed` over the crossing: f_t = -mu |f_n| dv_t /
    max(|dv_t|, v_s) = -0.3 * 0.5 N e_x, a tenth of it below v_s = 1e-2 m/s, and at 1e-5 m/s
    the tangential cap |dv_t| / (2 (n1 m1 + n2 m2)) = 2.5e-3 N (one pair: n1 = n2 = 1)."""
    velocities = np.array([[speed, 0, 0], [speed, 0, 0], [0, 0, 0], [0, 0, 0]])
    law = ContactLaw(lubrication=False, velocity_scale=velocity_scale)
    result = contact_forces(**two_segments(*CROSSING, velocities=velocities), law=law, dt=1e-3)
    force1 = result.forces[:2].sum(axis=0)
    np.testing.assert_allclose(force1, [expected, 0.0, -0.5], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(result.forces[2:].sum(axis=0), -force1, rtol=1e-12)


def test_normal_velocity_gives_no_friction():
    """Approaching along the normal: dv_t = 0, only the penalty force acts."""
    velocities = np.array([[0, 0, -1e-3], [0, 0, -1e-3], [0, 0, 0], [0, 0, 0]])
    result = contact_forces(**two_segments(*CROSSING, velocities=velocities),
                            law=NO_LUBRICATION, dt=1e-3)  # fmt: skip
    np.testing.assert_allclose(result.forces[:2].sum(axis=0), [0, 0, -0.5], atol=1e-15)


def lubrication_force(gap_mm, angle_deg=90.0, viscosity=100.0, speed=1e-3):
    """x-force on segment 1 sliding along its axis e_x over segment 2 crossing at the angle."""
    angle = np.radians(angle_deg)
    direction = np.array([np.cos(angle), np.sin(angle), 0.0])
    center = np.array([0.0, 0.0, 0.2 + gap_mm])
    velocities = np.array([[speed, 0, 0], [speed, 0, 0], [0, 0, 0], [0, 0, 0]])
    arguments = two_segments(
        (-1, 0, 0), (1, 0, 0), tuple(center - direction), tuple(center + direction),
        velocities=velocities, viscosity=viscosity,
    )  # fmt: skip
    result = contact_forces(**arguments, law=ContactLaw(friction=0.0), dt=1e-3)
    return result, result.forces[:2].sum(axis=0)


def test_lubrication_force_is_inverse_to_the_effective_gap_eq_5_25():
    """f = -eta A_c dv_t / G, G = d_b G*(g / d_b), A_c = d_a^2 at 90 deg: for eta = 100 Pa s,
    d_a = d_b = 0.2 mm, |dv_t| = 1 mm/s the force times G is the same at every gap within
    h_s = d_b (G = d_b G0* for the overlap); beyond h_s it vanishes."""
    d_b = 0.2 * MM
    for gap in (-0.01, 0.01, 0.05, 0.15):
        result, force = lubrication_force(gap)
        sheared = d_b * lubrication_gap(gap * MM / d_b, 0.04)
        assert force[0] == pytest.approx(-100 * d_b**2 * 1e-3 / sheared, rel=1e-12)
        assert force[1] == pytest.approx(0.0, abs=1e-15)
        assert result.pair_count == 1
        assert result.touching_pairs == (1 if gap < 0.0 else 0)
    far, force = lubrication_force(0.21)
    assert far.pair_count == 0 and not np.any(force)


def test_lubrication_contact_area_grows_with_the_crossing_angle_and_is_capped():
    """A_c = d_a^2 / |sin psi| (twice d_a^2 at 30 deg), capped at d_a l = 10 d_a^2 for the
    2 mm segments, which near-parallel (1 deg) crossings reach."""
    reference = lubrication_force(0.05)[1][0]
    assert lubrication_force(0.05, 30.0)[1][0] == pytest.approx(2 * reference, rel=1e-12)
    assert lubrication_force(0.05, 1.0)[1][0] == pytest.approx(10 * reference, rel=1e-12)


def test_tangential_force_is_capped_so_a_step_cannot_reverse_sliding():
    """|f_t + f_t,l| <= |dv_t| / (2 (m1 + m2)) = 1e-3 / 4e-3 = 0.25 N for a viscous film."""
    _, force = lubrication_force(0.01, viscosity=1e9)
    np.testing.assert_allclose(force, [-0.25, 0, 0], rtol=1e-12)


def test_chain_nodes_count_once_and_straight_chains_never_touch():
    """A bundle crossing another at its node: only the segment starting at the node reports
    the contact (force 0.5 N on that node alone). A straight chain of 0.1 mm segments,
    0.2 mm thick, has segments within one thickness of each other but no contact."""
    nodes = np.array([[-1, 0, 0], [0, 0, 0], [1, 0, 0], [0, -1, 0.15], [0, 1, 0.15]]) * MM
    arguments = {
        "nodes": nodes,
        "velocities": np.zeros_like(nodes),
        "segment_start": np.array([0, 1, 3]),
        "segment_bundle": np.array([0, 0, 1]),
        "width": np.full(3, 0.2 * MM),
        "thickness": np.full(3, 0.2 * MM),
        "viscosity": np.full(3, 100.0),
        "mobility": np.full(3, 1e-3),
        "pairs": np.array([[0, 2], [1, 2]]),
    }
    result = contact_forces(**arguments, law=NO_LUBRICATION, dt=1e-3)
    assert np.isnan(result.gap[0]) and result.gap[1] == pytest.approx(-0.05 * MM, rel=1e-12)
    np.testing.assert_allclose(result.forces[1], [0, 0, -0.5], rtol=1e-12)
    np.testing.assert_allclose(result.forces[[0, 2]], 0.0, atol=1e-15)
    np.testing.assert_array_equal(result.contacts_per_segment, [0, 1, 1])

    segments = 5
    chain = np.zeros((segments + 1, 3))
    chain[:, 0] = np.arange(segments + 1) * 0.1 * MM
    midpoints = (chain[:-1] + chain[1:]) / 2
    pairs = SegmentNeighbours(0.5 * MM).pairs(midpoints, np.zeros(segments, int))
    assert len(pairs) == 6
    straight = contact_forces(
        chain, np.zeros_like(chain), np.arange(segments), np.zeros(segments, int),
        np.full(segments, 0.2 * MM), np.full(segments, 0.2 * MM), np.full(segments, 100.0),
        np.full(segments, 1e-3), pairs, ContactLaw(), 1e-3,
    )  # fmt: skip
    assert np.all(np.isnan(straight.gap)) and straight.pair_count == 0
    assert not np.any(straight.forces)


def test_parallel_overlapping_segments_push_at_the_middle_of_the_overlap():
    """Parallel segments overlapping in projection over [0.5, 2] mm of segment 1: the contact
    point is the overlap's middle, s = 0.625 and t = 0.375, so the node forces split 3:5."""
    result = contact_forces(**two_segments((0, 0, 0), (2, 0, 0), (0.5, 0, 0.15), (2.5, 0, 0.15)),
                            law=NO_LUBRICATION, dt=1e-3)  # fmt: skip
    fz = result.forces[:, 2]
    np.testing.assert_allclose(fz, [-0.5 * 0.375, -0.5 * 0.625, 0.5 * 0.625, 0.5 * 0.375],
                               rtol=1e-12)  # fmt: skip


def random_bundles(seed: int, bundles: int = 300, segments: int = 4, box: float = 6 * MM):
    """Straight-ish random chains of 1 mm segments, 0.2 mm thick, in a cube, with random
    node velocities."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, segments + 1, size=bundles)
    counts = sizes + 1
    direction = rng.normal(size=(bundles, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    steps = np.repeat(direction, counts, axis=0) + 0.2 * rng.normal(size=(counts.sum(), 3))
    steps *= 1 * MM / np.linalg.norm(steps, axis=1, keepdims=True)
    offsets = np.r_[0, np.cumsum(counts)]
    steps[offsets[:-1]] = rng.random((bundles, 3)) * box
    nodes = np.cumsum(steps, axis=0)
    nodes -= np.repeat(nodes[offsets[:-1]] - steps[offsets[:-1]], counts, axis=0)
    last = np.zeros(len(nodes), dtype=bool)
    last[offsets[1:] - 1] = True
    start = np.flatnonzero(~last)
    bundle = np.repeat(np.arange(bundles), sizes)
    s = len(start)
    return {
        "nodes": nodes,
        "velocities": rng.normal(scale=1e-3, size=nodes.shape),
        "segment_start": start,
        "segment_bundle": bundle,
        "width": rng.uniform(0.15, 0.3, s) * MM,
        "thickness": rng.uniform(0.15, 0.25, s) * MM,
        "viscosity": rng.uniform(50.0, 150.0, s),
        "mobility": rng.uniform(0.5e-3, 2e-3, s),
    }


@pytest.mark.parametrize("seed", [21, 22])
def test_random_bundles_conserve_momentum_and_count_contacts_symmetrically(seed):
    """Many random chains: the node forces sum to zero (Newton's third law) to round-off,
    each touching pair counts for both segments, and the cell-list candidates (cutoff
    l1/2 + l2/2 + d_b + h_s) hold every interacting pair of all S (S - 1) / 2 pairs."""
    arguments = random_bundles(seed)
    nodes, start = arguments["nodes"], arguments["segment_start"]
    midpoints = (nodes[start] + nodes[start + 1]) / 2
    law = ContactLaw()
    cutoff = 1 * MM + 2 * 0.25 * MM
    pairs = SegmentNeighbours(cutoff, 0.1 * MM).pairs(midpoints, arguments["segment_bundle"])
    result = contact_forces(**arguments, pairs=pairs, law=law, dt=1e-3)
    assert result.touching_pairs > 50 and result.pair_count > result.touching_pairs
    scale = np.abs(result.forces).max()
    np.testing.assert_allclose(result.forces.sum(axis=0), 0.0, atol=1e-12 * scale)
    touching = pairs[result.gap <= 0.0]
    expected = np.bincount(touching.ravel(), minlength=len(start))
    np.testing.assert_array_equal(result.contacts_per_segment, expected)
    assert result.contacts_per_segment.dtype == np.int32
    assert result.contacts_per_segment.sum() == 2 * result.touching_pairs

    every = without_chain_neighbours(np.stack(np.triu_indices(len(start), 1), axis=1),
                                     arguments["segment_bundle"])  # fmt: skip
    full = contact_forces(**arguments, pairs=every, law=law, dt=1e-3)
    interacting = every[full.gap < lubrication_range(every, arguments["thickness"], law)]
    found = pairs[result.gap < lubrication_range(pairs, arguments["thickness"], law)]
    assert_same_pairs(found, interacting)
    assert full.pair_count == result.pair_count == len(found)
    np.testing.assert_allclose(result.forces, full.forces, rtol=1e-9, atol=1e-12 * scale)


@pytest.mark.parametrize("seed", [23, 24])
def test_segment_pairs_give_the_forces_of_the_midpoint_candidates(seed):
    """Random chains of unequal thickness: the segment pairs within reach = max d_b (1 +
    interaction_range) hold every interacting pair, so the forces and counts equal those of
    the midpoint candidates (cutoff l + d_b + h_s), with far fewer pairs; also after moves
    below skin/2 that reuse the stored list."""
    arguments = random_bundles(seed)
    nodes, start, bundle = (arguments[k] for k in ("nodes", "segment_start", "segment_bundle"))
    law = ContactLaw()
    reach = float(arguments["thickness"].max()) * (1.0 + law.interaction_range)
    neighbours = SegmentNeighbours(1 * MM + 2 * 0.25 * MM, 0.1 * MM)
    rng = np.random.default_rng(seed)
    for step in range(2):
        if step:
            move = rng.normal(size=nodes.shape)
            nodes = nodes + 0.049 * MM * move / np.linalg.norm(move, axis=1, keepdims=True)
        arguments["nodes"] = nodes
        candidates = neighbours.pairs((nodes[start] + nodes[start + 1]) / 2, bundle)
        pairs = neighbours.segment_pairs(nodes[start], nodes[start + 1], bundle, reach)
        assert 3 * len(pairs) < len(candidates)
        reference = contact_forces(**arguments, pairs=candidates, law=law, dt=1e-3)
        result = contact_forces(**arguments, pairs=pairs, law=law, dt=1e-3)
        assert result.pair_count == reference.pair_count > 100
        assert result.touching_pairs == reference.touching_pairs
        np.testing.assert_array_equal(result.contacts_per_segment, reference.contacts_per_segment)
        scale = np.abs(reference.forces).max()
        np.testing.assert_allclose(result.forces, reference.forces, rtol=1e-9, atol=1e-12 * scale)
    assert neighbours.rebuilds == 2


def lubrication_range(pairs, thickness, law):
    """h_s = interaction_range max(d_b1, d_b2) of each pair."""
    return law.interaction_range * np.maximum(thickness[pairs[:, 0]], thickness[pairs[:, 1]])


# --------------------------------------------------------------------------------------
# Lubrication gap and parameters


def test_lubrication_gap_limits_continuity_and_monotonicity():
    """G*(0) = G0* (5.37), G* -> g* for g* >> G0* (5.38), G* = G0* for overlaps, continuous
    and non-decreasing."""
    g0 = 0.04
    assert lubrication_gap(0.0, g0) == pytest.approx(g0, rel=1e-15)
    assert lubrication_gap(-0.3, g0) == pytest.approx(g0, rel=1e-15)
    assert lubrication_gap(2.0, g0) == pytest.approx(2.0, rel=1e-12)
    g = np.linspace(-0.1, 0.5, 6001)
    values = lubrication_gap(g, g0)
    assert np.all(np.diff(values) >= 0.0)
    assert np.max(np.abs(np.diff(values))) < 1e-4
    assert np.all(values >= np.maximum(g, 0.0)) and np.all(values >= g0 * np.exp(-1) - 1e-15)
    with pytest.raises(ValueError, match=r"gap_star0 = 0\.0: zero \(expected > 0\)"):
        lubrication_gap(0.1, 0.0)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("stiffness", 0.0, r"ContactLaw\.stiffness = 0\.0 N/m: zero \(expected > 0 N/m\)"),
        ("friction", -0.1, r"ContactLaw\.friction = -0\.1: negative \(expected >= 0\)"),
        ("gap_star0", np.inf, r"ContactLaw\.gap_star0 = inf: not finite \(expected > 0\)"),
        (
            "interaction_range",
            -1.0,
            r"ContactLaw\.interaction_range = -1\.0: negative \(expected >= 0\)",
        ),
        (
            "velocity_scale",
            0.0,
            r"ContactLaw\.velocity_scale = 0\.0 m/s: zero \(expected > 0 m/s\)",
        ),
        (
            "lubrication",
            "yes",
            r"ContactLaw\.lubrication = 'yes': not a boolean \(expected True or False\)",
        ),
        (
            "stiffness",
            "1e4",
            r"ContactLaw\.stiffness = '1e4': not a real number \(expected > 0 N/m\)",
        ),
    ],
)
def test_contact_law_rejects_bad_values(field, value, message):
    with pytest.raises(ValueError, match=message):
        ContactLaw(**{field: value})


def test_contact_law_defaults_are_frozen():
    law = ContactLaw()
    assert (law.stiffness, law.friction, law.lubrication) == (1e4, 0.3, True)
    assert (law.gap_star0, law.interaction_range, law.velocity_scale) == (0.04, 1.0, 1e-6)
    with pytest.raises(AttributeError):
        law.friction = 0.5


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"pairs": np.array([[0, 2]])},
            r"pairs\[0\] = \[0, 2\]: not two different segments "
            r"\(expected two different integers in \[0, 1\]\)",
        ),
        ({"pairs": np.array([[1, 1]])}, r"pairs\[0\] = \[1, 1\]: not two different segments"),
        ({"pairs": np.array([0, 1])}, r"pairs\.shape = \(2,\): wrong shape \(expected \(P, 2\)\)"),
        ({"pairs": np.array([[0.0, 1.0]])}, r"pairs\.dtype = 'float64': not integers"),
        ({"width": np.array([0.2e-3, -1.0])}, r"width\[1\] = -1\.0 m: negative \(expected > 0 m\)"),
        (
            {"viscosity": np.array([1.0, np.nan])},
            r"viscosity\[1\] = nan Pa s: not a number \(expected >= 0 Pa s\)",
        ),
        (
            {"mobility": np.zeros(2)},
            r"mobility\[0\] = 0\.0 m/\(N s\): zero \(expected > 0 m/\(N s\)\)",
        ),
        ({"thickness": np.ones(3)}, r"thickness\.shape = \(3,\): wrong shape \(expected \(2,\)\)"),
        (
            {"velocities": np.zeros((3, 3))},
            r"velocities\.shape = \(3, 3\): wrong shape \(expected \(4, 3\)\)",
        ),
        (
            {"segment_start": np.array([0, 3])},
            r"segment_start\[1\] = 3: too large \(expected an integer in \[0, 2\]\)",
        ),
        ({"dt": 0.0}, r"contact_forces\.dt = 0\.0 s: zero \(expected > 0 s\)"),
    ],
)
def test_contact_forces_rejects_bad_input(change, message):
    arguments = two_segments(*CROSSING) | {"law": ContactLaw(), "dt": 1e-3} | change
    with pytest.raises(ValueError, match=message):
        contact_forces(**arguments)


def test_contact_forces_requires_a_contact_law():
    with pytest.raises(TypeError, match="law must be a ContactLaw"):
        contact_forces(**two_segments(*CROSSING), law={"stiffness": 1.0}, dt=1e-3)
