"""Verification of regimes (thesis eq. 2.4 - 2.7), orientation functions and contact estimates
(eq. 2.51, 2.54), exact segment-segment closest points and the Monte Carlo contact count.

Statistical tolerances are 4 standard errors; the samples are seeded.
"""

import numpy as np
import pytest

from smcsim.orientation.contacts import (
    CONTACT_CORRECTIONS,
    concentration_regime,
    contacts_per_fiber,
    contacts_per_volume,
    monte_carlo_contacts,
    number_density,
    orientation_functions,
    orientation_functions_named,
    segment_closest_points,
    spherocylinder_excluded_volume,
)
from smcsim.orientation.sampling import initial_state, random_directions, sample_directions


def test_number_density_eq_2_4():
    """n = 4 f / (pi d^2 L): f = 0.25, L = 25 mm, d = 1 mm -> n = 1 / (pi 2.5e-8) m^-3."""
    assert number_density(0.25, 25e-3, 1e-3) == pytest.approx(1 / (np.pi * 2.5e-8), rel=1e-15)
    n = number_density(np.array([0.1, 0.2]), 25e-3, np.array([[1e-3], [2e-3]]))
    assert n.shape == (2, 2)
    np.testing.assert_allclose(
        n * np.pi * np.array([[1e-3], [2e-3]]) ** 2 * 25e-3 / 4, [[0.1, 0.2]] * 2
    )


@pytest.mark.parametrize(
    ("factor", "bound", "expected"),
    [
        (1 - 1e-9, "dilute", "dilute"),
        (1 + 1e-9, "dilute", "semi-dilute"),
        (1 - 1e-9, "semi", "semi-dilute"),
        (1 + 1e-9, "semi", "concentrated"),
    ],
)
def test_concentration_regime_at_boundaries(factor, bound, expected):
    """n = 1/L^3 at f = pi / (4 r^2) and n = 1/(d L^2) at f = pi / (4 r), r = L/d = 50
    (f = 3.14e-4 and 1.57e-2); a relative step of 1e-9 either side switches the regime."""
    length, diameter = 25e-3, 0.5e-3
    r = length / diameter
    f = np.pi / (4 * r**2) if bound == "dilute" else np.pi / (4 * r)
    assert concentration_regime(f * factor, length, diameter) == expected


def test_concentration_regime_of_smc_is_concentrated_and_vectorised():
    """SMC (f = 0.23, 25 mm bundles of equivalent diameter 0.47 mm) is concentrated; an array
    input returns an array of regimes."""
    assert concentration_regime(0.23, 25e-3, 0.47e-3) == "concentrated"
    regimes = concentration_regime(np.array([1e-5, 1e-3, 0.1]), 25e-3, 0.5e-3)
    assert regimes.tolist() == ["dilute", "semi-dilute", "concentrated"]


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ((0.0, 25e-3, 1e-3), r"volume_fraction = 0\.0: zero \(expected in \(0, 1\)\)"),
        ((1.0, 25e-3, 1e-3), r"volume_fraction = 1\.0: too large \(expected in \(0, 1\)\)"),
        ((-0.1, 25e-3, 1e-3), r"volume_fraction = -0\.1: negative \(expected in \(0, 1\)\)"),
        ((np.nan, 25e-3, 1e-3), r"volume_fraction = nan: not a number \(expected in \(0, 1\)\)"),
        ((0.2, 0.0, 1e-3), r"length = 0\.0 m: zero \(expected > 0 m\)"),
        ((0.2, 25e-3, -1e-3), r"diameter = -0\.001 m: negative \(expected > 0 m\)"),
        (
            (np.array([0.2, 1.5, 2.0]), 25e-3, 1e-3),
            r"volume_fraction\[1\] = 1\.5: too large \(expected in \(0, 1\)\)",
        ),
    ],
)
@pytest.mark.parametrize("function", [number_density, concentration_regime])
def test_regime_inputs_rejected_with_name_value_and_range(function, arguments, message):
    with pytest.raises(ValueError, match=message):
        function(*arguments)


def test_orientation_functions_named_table():
    """Table after eq. 2.54: UD (0, 1), planar isotropic (2/pi, 2/pi), isotropic (pi/4, 1/2)."""
    assert orientation_functions_named("unidirectional") == (0.0, 1.0)
    assert orientation_functions_named("unidirectional_z") == (0.0, 1.0)
    assert orientation_functions_named("planar_isotropic") == (2 / np.pi, 2 / np.pi)
    assert orientation_functions_named("isotropic") == (np.pi / 4, 0.5)
    with pytest.raises(ValueError, match="unknown orientation state 'nematic'; allowed: iso"):
        orientation_functions_named("nematic")


@pytest.mark.parametrize("state", ["isotropic", "planar_isotropic", "unidirectional"])
def test_orientation_functions_of_large_samples_match_table(state):
    """Exact pair averages of N = 3000 sampled directions reproduce the table.

    For these states E[|p x p'| | p] does not depend on p, so the pair average is a
    degenerate U-statistic with variance 2 sigma^2 / (N (N - 1)); sigma <= 1/2 (values in
    [0, 1]) gives a tolerance of 4 * 0.5 * sqrt(2 / (N (N - 1))) = 9.4e-4. UD is exact.
    """
    n = 3000
    phi = orientation_functions(sample_directions(initial_state(state), n, seed=21))
    tolerance = 4 * 0.5 * np.sqrt(2 / (n * (n - 1))) if state != "unidirectional" else 1e-15
    np.testing.assert_allclose(phi, orientation_functions_named(state), rtol=0, atol=tolerance)


@pytest.mark.parametrize("state", ["isotropic", "planar_isotropic"])
def test_orientation_functions_pair_subsample_matches_table_and_exact(state):
    """N = 20000 directions (2e8 pairs) with a subsample of m = 1e6 random pairs: standard
    error <= 0.5 / sqrt(m), tolerance 4 * 0.5 / sqrt(m) = 2e-3 against the table and against
    the exact average of the first 3000 directions (plus that average's own 9.4e-4)."""
    p = sample_directions(initial_state(state), 20_000, seed=22)
    sub = orientation_functions(p, max_pairs=1_000_000, seed=1)
    assert sub == orientation_functions(p, max_pairs=1_000_000, seed=1)
    tolerance = 4 * 0.5 / np.sqrt(1_000_000)
    np.testing.assert_allclose(sub, orientation_functions_named(state), rtol=0, atol=tolerance)
    exact = orientation_functions(p[:3000])
    np.testing.assert_allclose(sub, exact, rtol=0, atol=tolerance + 9.4e-4)


def test_orientation_functions_weighted_hand_example():
    """e_x (w = 1), e_y (w = 2), (1, 1, 0) unnormalised (w = 3): pair weights 2, 3, 6 with
    |p x p'| = 1, 1/sqrt 2, 1/sqrt 2 and |p . p'| = 0, 1/sqrt 2, 1/sqrt 2:
    Phi1 = (2 + 9/sqrt 2) / 11, Phi2 = (9/sqrt 2) / 11. A zero weight drops a direction;
    scaling all weights changes nothing."""
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    expected = ((2 + 9 / np.sqrt(2)) / 11, (9 / np.sqrt(2)) / 11)
    np.testing.assert_allclose(orientation_functions(directions, [1, 2, 3]), expected, atol=1e-15)
    np.testing.assert_allclose(orientation_functions(directions, [5, 10, 15]), expected, atol=1e-15)
    np.testing.assert_allclose(orientation_functions(directions, [1, 1, 0]), (1, 0), atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"directions": [[1.0, 0.0, 0.0]]},
            r"^len\(directions\) = 1: too few \(expected >= 2 directions\)$",
        ),
        (
            {"directions": np.eye(3), "weights": [1.0, -1.0, 0.0]},
            r"^weights\[1\] = -1\.0: negative \(expected >= 0\)$",
        ),
        (
            {"directions": np.eye(3), "weights": [1.0, 0.0, 0.0]},
            r"^sum of the pair weights = 0\.0: zero: .*at least one pair",
        ),
        (
            {"directions": np.eye(3), "max_pairs": 0},
            r"max_pairs = 0: too small \(expected an integer >= 1\)",
        ),
    ],
)
def test_orientation_functions_rejects_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        orientation_functions(**kwargs)


def test_contacts_per_fiber_eq_2_51_and_excluded_volume():
    """f = 0.25, l/d = 25, isotropic Phi1 = pi/4: leading nc = 8 f l Phi1 / (pi d) = 12.5;
    excluded volume nc = 12.5 + 8 f + 16 f d / (3 l) = 12.5 + 2 + 0.05333 = 14.553333."""
    phi1 = np.pi / 4
    assert contacts_per_fiber(0.25, 25e-3, 1e-3, phi1) == pytest.approx(12.5, rel=1e-14)
    assert contacts_per_fiber(
        0.25, 25e-3, 1e-3, phi1, correction="excluded_volume"
    ) == pytest.approx(14.5 + 4 / 75, rel=1e-14)
    assert set(CONTACT_CORRECTIONS) == {"none", "excluded_volume"}


def test_spherocylinder_excluded_volume_onsager():
    """V_ex = 2 d l^2 Phi1 + 2 pi d^2 l + 4 pi d^3 / 3; l = 1 m, d = 0.1 m, Phi1 = 1/2 ->
    0.1 + 0.02 pi + 0.004 pi / 3 m^3; Phi1 = 0 leaves the parallel (sphere + cylinder) part."""
    assert spherocylinder_excluded_volume(1.0, 0.1, 0.5) == pytest.approx(
        0.1 + 0.02 * np.pi + 0.004 * np.pi / 3, rel=1e-14
    )
    assert spherocylinder_excluded_volume(1.0, 0.1, 0.0) == pytest.approx(
        0.02 * np.pi + 0.004 * np.pi / 3, rel=1e-14
    )


def test_contacts_per_volume_eq_2_54_is_half_density_times_contacts_per_fiber():
    """Nc/V = 16 f^2 Phi1 / (pi^2 d^3) = n nc / 2 (each contact shared by two fibers) for
    any fiber length."""
    f, d, phi1 = 0.23, 0.47e-3, 2 / np.pi
    for length in [5e-3, 25e-3, 50e-3]:
        half = number_density(f, length, d) * contacts_per_fiber(f, length, d, phi1) / 2
        assert contacts_per_volume(f, d, phi1) == pytest.approx(half, rel=1e-14)
    assert contacts_per_volume(0.25, 1e-3, 1.0) == pytest.approx(1e9 / np.pi**2, rel=1e-14)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: contacts_per_fiber(0.2, 25e-3, 1e-3, 1.5),
            r"phi1 = 1\.5: too large \(expected in \[0, 1\]\)",
        ),
        (
            lambda: contacts_per_fiber(1.2, 25e-3, 1e-3, 0.5),
            r"volume_fraction = 1\.2: too large \(expected in \(0, 1\)\)",
        ),
        (lambda: contacts_per_volume(0.2, 0.0, 0.5), r"diameter = 0\.0 m: zero \(expected > 0 m\)"),
        (
            lambda: contacts_per_fiber(0.2, 25e-3, 1e-3, 0.5, correction="toll"),
            "unknown contact correction 'toll'; allowed: none, excluded_volume",
        ),
    ],
)
def test_contact_estimates_reject_bad_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize(
    ("segments", "s", "t", "dist"),
    [
        # skew perpendicular lines at height 0.7 crossing above the origin
        (([-1, 0, 0], [1, 0, 0], [0, -1, 0.7], [0, 1, 0.7]), 0.5, 0.5, 0.7),
        # crossing in a plane
        (([0, 0, 0], [2, 0, 0], [0.5, -1, 0], [0.5, 1, 0]), 0.25, 0.5, 0.0),
        # skew, closest point of the infinite lines outside: end point to end point
        (([0, 0, 0], [1, 0, 0], [2, 1, 1], [2, 3, 1]), 1.0, 0.0, np.sqrt(3)),
        # parallel, overlapping: s = 0 end projects inside segment 2
        (([0, 0, 0], [1, 0, 0], [-0.5, 1, 0], [2, 1, 0]), 0.0, 0.2, 1.0),
        # parallel, disjoint: end q1 to start p2
        (([0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 1, 0]), 1.0, 0.0, np.sqrt(2)),
        # anti-parallel, disjoint
        (([0, 0, 0], [1, 0, 0], [3, 1, 0], [2, 1, 0]), 1.0, 1.0, np.sqrt(2)),
        # collinear, disjoint
        (([0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]), 1.0, 0.0, 1.0),
        # point against segment interior
        (([0.3, 2, 0], [0.3, 2, 0], [0, 0, 0], [1, 0, 0]), 0.0, 0.3, 2.0),
        # segment against point beyond its end
        (([0, 0, 0], [1, 0, 0], [-3, 4, 0], [-3, 4, 0]), 0.0, 0.0, 5.0),
        # two points
        (([1, 2, 3], [1, 2, 3], [1, 2, 5], [1, 2, 5]), 0.0, 0.0, 2.0),
    ],
)
def test_segment_closest_points_exact_cases(segments, s, t, dist):
    """Hand-solved configurations (Ericson 5.1.9), including parallel and degenerate ones."""
    p1, q1, p2, q2 = (np.array(x, dtype=float) for x in segments)
    result = segment_closest_points(p1, q1, p2, q2)
    assert result.dist == pytest.approx(dist, abs=1e-15)
    assert result.s == pytest.approx(s, abs=1e-15)
    assert result.t == pytest.approx(t, abs=1e-15)
    np.testing.assert_allclose(result.c1, p1 + s * (q1 - p1), atol=1e-15)
    np.testing.assert_allclose(result.c2, p2 + t * (q2 - p2), atol=1e-15)


def _segment_batch(seed=31):
    """(B, 3) end points: 80 general, 40 parallel or anti-parallel, 40 collinear, 40
    crossing, 40 with one or both segments of zero length, 20 parallel within 1e-9 rad."""
    rng = np.random.default_rng(seed)

    def uniform(n):
        return rng.uniform(-1, 1, size=(n, 3))

    p1, q1 = uniform(260), uniform(260)
    p2, q2 = uniform(260), uniform(260)
    d1 = q1 - p1
    k = slice(80, 120)
    p2[k] = p1[k] + uniform(40)
    q2[k] = p2[k] + rng.uniform(-2, 2, size=(40, 1)) * d1[k]
    k = slice(120, 160)
    p2[k] = p1[k] + rng.uniform(-1.5, 1.5, size=(40, 1)) * d1[k]
    q2[k] = p1[k] + rng.uniform(-1.5, 1.5, size=(40, 1)) * d1[k]
    k = slice(160, 200)
    hit = p1[k] + rng.uniform(0, 1, size=(40, 1)) * d1[k]
    direction = uniform(40)
    p2[k] = hit - rng.uniform(0, 1, size=(40, 1)) * direction
    q2[k] = p2[k] + direction
    q1[200:220], q2[210:240] = p1[200:220], p2[210:240]
    k = slice(240, 260)
    p2[k] = p1[k] + uniform(20)
    q2[k] = p2[k] + d1[k] + 1e-9 * uniform(20)
    return p1, q1, p2, q2


def test_segment_closest_points_against_dense_sampling():
    """Against the minimum over K x K = 151 x 151 sampled point pairs of both segments:
    the exact distance is never above the sampled minimum (1e-12), and the sampled minimum
    exceeds it by at most the grid resolution (|d1| + |d2|) / (2 (K - 1))."""
    p1, q1, p2, q2 = _segment_batch()
    result = segment_closest_points(p1, q1, p2, q2)
    k = 151
    u = np.linspace(0.0, 1.0, k)
    a = p1[:, None, :] + u[None, :, None] * (q1 - p1)[:, None, :]
    b = p2[:, None, :] + u[None, :, None] * (q2 - p2)[:, None, :]
    squared = sum((a[:, :, None, i] - b[:, None, :, i]) ** 2 for i in range(3))
    sampled = np.sqrt(squared.min(axis=(1, 2)))
    lengths = np.linalg.norm(q1 - p1, axis=1) + np.linalg.norm(q2 - p2, axis=1)
    resolution = lengths / (2 * (k - 1))
    assert np.all(result.dist <= sampled + 1e-12)
    assert np.all(sampled - result.dist <= resolution + 1e-12)
    assert np.all(result.dist[160:200] < 1e-14)
    assert np.all((result.s >= 0) & (result.s <= 1) & (result.t >= 0) & (result.t <= 1))
    np.testing.assert_allclose(result.c1, p1 + result.s[:, None] * (q1 - p1), atol=1e-15)
    np.testing.assert_allclose(result.c2, p2 + result.t[:, None] * (q2 - p2), atol=1e-15)
    np.testing.assert_allclose(result.dist, np.linalg.norm(result.c1 - result.c2, axis=1))


def test_segment_closest_points_satisfy_optimality_conditions():
    """The squared distance is convex in (s, t), so the KKT conditions prove a global minimum:
    g_s = d1 . (c1 - c2) vanishes for 0 < s < 1, is >= 0 at s = 0 and <= 0 at s = 1; the
    same for g_t = -d2 . (c1 - c2). Checked to 1e-12; the 20 pairs parallel within 1e-9 rad
    take the parallel branch, whose g_s is then of order 1e-9 |c1 - c2|: checked to 1e-8."""
    p1, q1, p2, q2 = _segment_batch(seed=32)
    result = segment_closest_points(p1, q1, p2, q2)
    gap = result.c1 - result.c2
    tolerance = np.where(np.arange(len(p1)) >= 240, 1e-8, 1e-12)
    for value, gradient in [
        (result.s, np.einsum("bi,bi->b", q1 - p1, gap)),
        (result.t, -np.einsum("bi,bi->b", q2 - p2, gap)),
    ]:
        interior = (value > 0) & (value < 1)
        assert np.all(np.abs(gradient[interior]) <= tolerance[interior])
        assert np.all(gradient[value == 0] >= -tolerance[value == 0])
        assert np.all(gradient[value == 1] <= tolerance[value == 1])


def test_segment_closest_points_parallel_pick_start_of_overlap():
    """Parallel segments (exactly, or within 1e-10 rad) with oblique directions: among the
    equally close pairs the one at s = 0 is returned, t = 0.3, distance 0.5 (the offset)."""
    rng = np.random.default_rng(34)
    d1 = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0) * 0.37
    normal = np.cross(d1, [0.0, 0.0, 1.0])
    normal *= 0.5 / np.linalg.norm(normal)
    p1 = rng.uniform(-1, 1, size=(50, 3))
    p2 = p1 - 0.3 * d1 + normal
    tilt = np.where(np.arange(50)[:, None] < 25, 0.0, 1e-10 * rng.uniform(-1, 1, size=(50, 3)))
    result = segment_closest_points(p1, p1 + d1, p2, p2 + d1 + tilt)
    np.testing.assert_array_equal(result.s, 0.0)
    np.testing.assert_allclose(result.t, 0.3, atol=1e-8)
    np.testing.assert_allclose(result.dist, 0.5, atol=1e-10)


def test_segment_closest_points_broadcasts_and_is_symmetric():
    """(4, 5, 3) against (5, 3) end points give (4, 5) results; swapping the two segments
    swaps s and t and keeps the distance."""
    rng = np.random.default_rng(33)
    p1, q1 = rng.normal(size=(4, 5, 3)), rng.normal(size=(4, 5, 3))
    p2, q2 = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    forward = segment_closest_points(p1, q1, p2, q2)
    backward = segment_closest_points(p2, q2, p1, q1)
    assert forward.dist.shape == (4, 5) and forward.c1.shape == (4, 5, 3)
    np.testing.assert_allclose(forward.dist, backward.dist, atol=1e-14)
    np.testing.assert_allclose(forward.s, backward.t, atol=1e-12)
    np.testing.assert_allclose(forward.t, backward.s, atol=1e-12)
    single = segment_closest_points(p1[2, 3], q1[2, 3], p2[3], q2[3])
    assert single.dist == pytest.approx(forward.dist[2, 3], abs=1e-15)


MONTE_CARLO_CASES = [
    # state, aspect ratio l/d, volume fraction, segments
    ("isotropic", 30, 0.066, 3000),
    ("planar_isotropic", 20, 0.11, 3000),
    ("unidirectional", 10, 0.4, 3000),
]


@pytest.mark.parametrize(("state", "aspect_ratio", "volume_fraction", "n"), MONTE_CARLO_CASES)
def test_monte_carlo_contacts_match_excluded_volume_estimate(
    state, aspect_ratio, volume_fraction, n
):
    """Random segments (d = 0.1 mm) in a periodic box: about 3.4 - 4.5 contacts per segment.

    Given the directions, the expected count is (n - 1) V_ex / V_box with V_ex at the
    sample's own exact pair average Phi1, i.e. estimate_excluded_volume * (n - 1) / n.
    Pair indicators are pairwise independent (offsets of independent uniform midpoints on a
    torus), so Var(pairs) <= E(pairs) (Poisson bound) and the standard error of contacts per
    segment is <= sqrt(2 nc / n) (0.055 for nc = 4.5, n = 3000); tolerance 4 of them (~5 %).

    The leading term 8 f l Phi1 / (pi d) (eq. 2.51) lacks the end effects 8 f + 16 f d / (3 l):
    measured / leading = 1 + (1 + 2 d / (3 l)) pi d / (l Phi1) (1.136 isotropic at l/d = 30,
    1.255 planar isotropic at l/d = 20; the leading term is 0 for UD) within the same
    relative tolerance, and the leading term lies more than 4 standard errors below.
    """
    diameter = 1e-4
    length = aspect_ratio * diameter
    result = monte_carlo_contacts(volume_fraction, length, diameter, state, n_segments=n, seed=41)
    expected = result["estimate_excluded_volume"] * (n - 1) / n
    standard_error = np.sqrt(2 * expected / n)
    measured = result["contacts_per_segment"]
    assert 3.0 < measured < 6.0
    assert abs(measured - expected) < 4 * standard_error
    assert result["contacts_per_segment"] == 2 * result["contact_pairs"] / n
    assert result["standard_error"] == pytest.approx(standard_error, rel=0.1)
    phi1 = result["phi1"]
    np.testing.assert_allclose(phi1, orientation_functions_named(state).phi1, atol=1e-3)
    leading = result["estimate_leading"]
    assert leading == pytest.approx(8 * volume_fraction * aspect_ratio * phi1 / np.pi, rel=1e-13)
    if state == "unidirectional":
        assert leading == 0.0
    else:
        ratio = 1 + (1 + 2 / (3 * aspect_ratio)) * np.pi / (aspect_ratio * phi1)
        assert abs(measured / leading - ratio) < 4 * standard_error / leading
        assert measured - leading > 4 * standard_error


def test_monte_carlo_contacts_reproducible_and_accepts_directions():
    """Same seed -> same result; given directions are used as they are (Phi1 of the input)."""
    args = (0.1, 2e-3, 1e-4, "planar_isotropic")
    first = monte_carlo_contacts(*args, n_segments=500, seed=5)
    assert first == monte_carlo_contacts(*args, n_segments=500, seed=5)
    directions = random_directions(500, seed=6)
    given = monte_carlo_contacts(0.1, 2e-3, 1e-4, directions, n_segments=500, seed=5)
    assert given["phi1"] == orientation_functions(directions).phi1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"n_segments": 20},
            r"^n_segments = 20: too few: at volume_fraction = 0\.1 the box edge is .* m "
            r"\(expected more segments: the box edge must exceed 2 \(length \+ diameter\)",
        ),
        ({"n_segments": 1}, r"n_segments = 1: too small \(expected an integer >= 2\)"),
        (
            {"directions_or_A0": np.ones((10, 3))},
            r"^directions_or_A0\.shape = \(10, 3\): wrong shape "
            r"\(expected \(3, 3\) or \(n_segments, 3\) = \(500, 3\)\)$",
        ),
        ({"volume_fraction": 0.0}, r"volume_fraction = 0\.0: zero \(expected in \(0, 1\)\)"),
    ],
)
def test_monte_carlo_contacts_rejects_bad_input(kwargs, message):
    arguments = {
        "volume_fraction": 0.1,
        "length": 2e-3,
        "diameter": 1e-4,
        "directions_or_A0": "isotropic",
        "n_segments": 500,
        "seed": 0,
    } | kwargs
    with pytest.raises(ValueError, match=message):
        monte_carlo_contacts(**arguments)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_monte_carlo_contacts_thesis_bundle_geometry(seed):
    """Thesis-like bundles (l/d_e = 25 / 0.47 ~ 53, planar isotropic, f = 0.1), 30000
    segments: the measured count matches the excluded-volume estimate within 4 standard
    errors of the Poisson bound (about 1 % here)."""
    diameter = 4.7e-4
    length = 25e-3
    n = 30_000
    result = monte_carlo_contacts(
        0.1, length, diameter, "planar_isotropic", n_segments=n, seed=seed
    )
    expected = result["estimate_excluded_volume"] * (n - 1) / n
    assert abs(result["contacts_per_segment"] - expected) < 4 * np.sqrt(2 * expected / n)
