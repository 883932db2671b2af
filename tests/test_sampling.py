"""Verification of direction sampling (thesis eq. 5.1, 5.2) and discrete tensors (eq. 5.46).

Statistical tolerances are 4 standard errors of the sample mean, ``4 sigma / sqrt(N)``, with
``sigma`` the exact standard deviation of the averaged quantity (or a bound on it); a
seeded sample therefore fails only for a real error.
"""

import numpy as np
import pytest
from scipy.integrate import quad

from smcsim.orientation.sampling import (
    INITIAL_STATES,
    discrete_orientation_tensor,
    discrete_orientation_tensor4,
    initial_state,
    isotropic,
    planar_isotropic,
    project_directions,
    random_directions,
    sample_directions,
    unidirectional,
)

N_LARGE = 200_000


def test_random_directions_reproducible_with_seed():
    """Same seed -> identical draws; ``seed=s`` equals ``rng=default_rng(s)``."""
    a = random_directions(1000, seed=7)
    np.testing.assert_array_equal(a, random_directions(1000, seed=7))
    np.testing.assert_array_equal(a, random_directions(1000, rng=np.random.default_rng(7)))
    assert not np.array_equal(a, random_directions(1000, seed=8))
    np.testing.assert_array_equal(
        sample_directions(planar_isotropic(), 500, seed=3),
        sample_directions(planar_isotropic(), 500, seed=3),
    )


def test_random_directions_rejects_seed_and_rng_together():
    with pytest.raises(ValueError, match=r"^seed = 1: given together with rng \(expected either"):
        random_directions(3, seed=1, rng=np.random.default_rng(1))


@pytest.mark.parametrize("n", [-1, 2.5, True])
def test_random_directions_rejects_bad_count(n):
    with pytest.raises(ValueError, match=r"^n = \S+: .* \(expected an integer >= 0\)$"):
        random_directions(n, seed=0)


def test_random_directions_have_unit_norm_and_shape():
    """|p| = 1 to rounding (4 machine epsilons) and shape (n, 3); n = 0 gives (0, 3)."""
    p = random_directions(10_000, seed=1)
    assert p.shape == (10_000, 3)
    np.testing.assert_allclose(
        np.linalg.norm(p, axis=-1), 1.0, rtol=0, atol=4 * np.finfo(float).eps
    )
    assert random_directions(0, seed=1).shape == (0, 3)


def test_random_directions_fill_spherical_cap_by_area():
    """Uniform on the sphere (eq. 5.1): a cap of half-angle 60 deg around the oblique axis
    (1, 2, 3)/sqrt(14) holds the area fraction (1 - cos 60 deg)/2 = 1/4 of the directions.

    Binomial standard error sqrt(1/4 * 3/4 / N); tolerance 4 of them (3.9e-3 at N = 2e5).
    """
    p = random_directions(N_LARGE, seed=11)
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    fraction = np.mean(p @ axis > np.cos(np.pi / 3))
    assert abs(fraction - 0.25) < 4 * np.sqrt(0.25 * 0.75 / N_LARGE)


@pytest.mark.parametrize("draw", ["random_directions", "sample_directions"])
def test_isotropic_sample_tensor_tends_to_third_identity(draw):
    """A = <p p> -> I/3. Var(p_i^2) = 1/5 - 1/9 = 4/45 and Var(p_i p_j) = 1/15 for uniform
    p, so every component is within 4 sqrt(4/45 / N) = 2.7e-3 (N = 2e5) of I/3."""
    if draw == "random_directions":
        p = random_directions(N_LARGE, seed=2)
    else:
        p = sample_directions(isotropic(), N_LARGE, seed=2)
    A = discrete_orientation_tensor(p)
    np.testing.assert_allclose(A, np.eye(3) / 3, rtol=0, atol=4 * np.sqrt(4 / 45 / N_LARGE))


def test_isotropic_projection_keeps_the_direction():
    """A0 = I/3 maps p_hat to p_hat / |p_hat| (eq. 5.2) up to rounding."""
    p_hat = np.random.default_rng(5).normal(size=(100, 3))
    p = project_directions(isotropic(), p_hat)
    expected = p_hat / np.linalg.norm(p_hat, axis=-1, keepdims=True)
    np.testing.assert_allclose(p, expected, rtol=0, atol=1e-15)


def test_planar_isotropic_projection_gives_half_half_zero():
    """A0 = diag(1/2, 1/2, 0) maps p_hat to (cos phi, sin phi, 0) with uniform phi, so
    A -> diag(1/2, 1/2, 0). p_z and the z row/column are exactly 0; Var(cos^2 phi) =
    Var(cos phi sin phi) = 1/8, tolerance 4 sqrt(1/8 / N) = 3.2e-3 (N = 2e5)."""
    p = sample_directions(planar_isotropic(), N_LARGE, seed=4)
    assert np.all(p[:, 2] == 0.0)
    A = discrete_orientation_tensor(p)
    assert np.all(A[2, :] == 0.0) and np.all(A[:, 2] == 0.0)
    np.testing.assert_allclose(
        A, np.diag([0.5, 0.5, 0.0]), rtol=0, atol=4 * np.sqrt(1 / 8 / N_LARGE)
    )


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_unidirectional_projection_gives_exact_axis(axis):
    """A0 = e (x) e maps every p_hat to +-e exactly, so A = e (x) e exactly."""
    A0 = initial_state(f"unidirectional_{'xyz'[axis]}")
    p = sample_directions(A0, 1000, seed=6)
    np.testing.assert_array_equal(np.abs(p), np.broadcast_to(np.eye(3)[axis], p.shape))
    np.testing.assert_array_equal(discrete_orientation_tensor(p), unidirectional(axis))


def _angular_central_gaussian_second_moments(eigenvalues):
    """<p_i^2> of p = A0 x / |A0 x| for uniform x, A0 = diag(a): with lambda = a^2,
    <p_i^2> = int_0^inf lambda_i / (1 + 2 t lambda_i) prod_j (1 + 2 t lambda_j)^(-1/2) dt
    (from 1/Q = int exp(-t Q) dt over a Gaussian x)."""
    lam = np.asarray(eigenvalues) ** 2
    return np.array(
        [
            quad(
                lambda t, i=i: lam[i] / (1 + 2 * t * lam[i]) / np.sqrt(np.prod(1 + 2 * t * lam)),
                0,
                np.inf,
                epsabs=1e-13,
                epsrel=1e-12,
            )[0]
            for i in range(3)
        ]
    )


def test_projection_of_general_state_follows_angular_central_gaussian():
    """eq. 5.2 with A0 = R diag(0.6, 0.3, 0.1) R^T (R a fixed rotation) gives
    <p p> = R diag(0.62916, 0.30349, 0.06735) R^T, not A0: the mapping reproduces only the
    isotropic, planar isotropic and unidirectional states.

    Every component of p p lies in [-1, 1] (variance <= 1), tolerance 4 / sqrt(N) = 8.9e-3
    (N = 2e5); in the eigenframe of A0, (R^T p)_i^2 lies in [0, 1] (variance <= 1/4),
    tolerance 4 sqrt(1/4 / N) = 4.5e-3, which resolves the deviation 0.029 of the largest
    eigenvalue from A0's 0.6 by more than 4 tolerances.
    """
    eigenvalues = np.array([0.6, 0.3, 0.1])
    moments = _angular_central_gaussian_second_moments(eigenvalues)
    np.testing.assert_allclose(moments, [0.6291553, 0.3034944, 0.0673503], atol=1e-7)
    assert abs(moments.sum() - 1.0) < 1e-10
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, np.cos(0.7), -np.sin(0.7)], [0.0, np.sin(0.7), np.cos(0.7)]]
    )
    A0 = R @ np.diag(eigenvalues) @ R.T
    A = discrete_orientation_tensor(sample_directions(A0, N_LARGE, seed=9))
    np.testing.assert_allclose(A, R @ np.diag(moments) @ R.T, rtol=0, atol=4 / np.sqrt(N_LARGE))
    eigenframe = np.diag(R.T @ A @ R)
    tolerance = 4 * np.sqrt(0.25 / N_LARGE)
    np.testing.assert_allclose(eigenframe, moments, rtol=0, atol=tolerance)
    assert eigenframe[0] - eigenvalues[0] > 4 * tolerance


def test_discrete_orientation_tensor_weighted_hand_example():
    """Directions e_x (weight 1) and (1, 1, 0) (length sqrt 2, weight 3, normalised to
    (1, 1, 0)/sqrt 2): A = (1 e_x e_x + 3 * [[1/2, 1/2, 0], [1/2, 1/2, 0], 0]) / 4 =
    [[0.625, 0.375, 0], [0.375, 0.375, 0], [0, 0, 0]] (eq. 5.46)."""
    directions = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    A = discrete_orientation_tensor(directions, weights=[1.0, 3.0])
    expected = np.array([[0.625, 0.375, 0.0], [0.375, 0.375, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(A, expected, rtol=0, atol=1e-15)
    A4 = discrete_orientation_tensor4(directions, weights=[1.0, 3.0])
    assert A4[0, 0, 0, 0] == pytest.approx((1 + 3 * 0.25) / 4, abs=1e-15)
    assert A4[0, 0, 1, 1] == pytest.approx(3 * 0.25 / 4, abs=1e-15)
    assert A4[0, 0, 0, 2] == 0.0


def test_discrete_orientation_tensor_batched_matches_single_sets():
    """Leading batch axes: (4, 7, 3) directions and (4, 7) weights give the four (3, 3)
    tensors of the single sets; each is symmetric with trace 1."""
    rng = np.random.default_rng(12)
    directions = rng.normal(size=(4, 7, 3))
    weights = rng.uniform(0.1, 2.0, size=(4, 7))
    A = discrete_orientation_tensor(directions, weights)
    assert A.shape == (4, 3, 3)
    for k in range(4):
        np.testing.assert_allclose(
            A[k], discrete_orientation_tensor(directions[k], weights[k]), atol=1e-15
        )
    np.testing.assert_allclose(np.trace(A, axis1=-2, axis2=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(A, np.swapaxes(A, -1, -2), atol=0)


def test_discrete_orientation_tensor4_is_symmetric_and_contracts_to_second_order():
    """A4_ijkk = A_ij and A4 is invariant under the transpositions (01), (12), (23), which
    generate all 24 index permutations."""
    rng = np.random.default_rng(13)
    directions = rng.normal(size=(2, 50, 3))
    weights = rng.uniform(0.0, 1.0, size=(2, 50))
    A4 = discrete_orientation_tensor4(directions, weights)
    A = discrete_orientation_tensor(directions, weights)
    assert A4.shape == (2, 3, 3, 3, 3)
    np.testing.assert_allclose(np.einsum("...ijkk->...ij", A4), A, atol=1e-15)
    for swap in [(0, 1), (1, 2), (2, 3)]:
        np.testing.assert_allclose(A4, np.swapaxes(A4, -4 + swap[0], -4 + swap[1]), atol=1e-16)


def test_discrete_orientation_tensor_rejects_zero_direction():
    with pytest.raises(
        ValueError,
        match=r"^\|directions\[1\]\| = 0\.0: zero \(expected > 0\)$",
    ):
        discrete_orientation_tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ([1.0, -1.0], r"^weights\[1\] = -1\.0: negative \(expected >= 0\)$"),
        ([0.0, 0.0], r"^sum\(weights\) = 0\.0: zero \(expected > 0 for every set"),
        ([1.0, 2.0, 3.0], r"^weights\.shape = \(3,\): wrong shape \(expected \(2,\)\)$"),
    ],
)
def test_discrete_orientation_tensor_rejects_bad_weights(weights, message):
    with pytest.raises(ValueError, match=message):
        discrete_orientation_tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], weights)


def test_named_initial_states():
    """isotropic I/3, planar isotropic diag(1/2, 1/2, 0), unidirectional e_x (x) e_x."""
    np.testing.assert_array_equal(initial_state("isotropic"), np.eye(3) / 3)
    np.testing.assert_array_equal(initial_state("planar_isotropic"), np.diag([0.5, 0.5, 0.0]))
    np.testing.assert_array_equal(initial_state("unidirectional"), np.diag([1.0, 0.0, 0.0]))
    np.testing.assert_array_equal(initial_state("unidirectional_z"), np.diag([0.0, 0.0, 1.0]))
    assert set(INITIAL_STATES) == {
        "isotropic",
        "planar_isotropic",
        "unidirectional",
        "unidirectional_x",
        "unidirectional_y",
        "unidirectional_z",
    }


def test_initial_state_accepts_a_valid_array_as_a_copy():
    A0 = np.diag([0.7, 0.2, 0.1])
    A = initial_state(A0)
    np.testing.assert_array_equal(A, A0)
    A[0, 0] = 0.0
    assert A0[0, 0] == 0.7


def test_initial_state_unknown_name_lists_allowed_names():
    with pytest.raises(
        ValueError,
        match=r"unknown initial orientation state 'random'; allowed: isotropic, "
        r"planar_isotropic, unidirectional, unidirectional_x",
    ):
        initial_state("random")


@pytest.mark.parametrize(
    ("A0", "message"),
    [
        (np.eye(2) / 2, r"A0\.shape = \(2, 2\): wrong shape \(expected \(3, 3\)\)"),
        (np.full((3, 3), np.nan), r"A0 = \[\[nan, .*\]\]: not finite \(expected finite entries\)"),
        (
            np.array([[0.5, 0.1, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]]),
            r"max \|A0 - A0\^T\| = 0\.1: not symmetric \(expected <= 1e-08\)",
        ),
        (np.diag([0.5, 0.3, 0.1]), r"trace of A0 = 0\.9: not 1 \(expected 1 within 1e-08\)"),
        (
            np.diag([1.2, -0.2, 0.0]),
            r"smallest eigenvalue of A0 = -0\.2: negative: not positive semi-definite "
            r"\(expected >= -1e-08\)",
        ),
    ],
)
def test_project_directions_rejects_invalid_orientation_tensor(A0, message):
    with pytest.raises(ValueError, match=message):
        project_directions(A0, random_directions(4, seed=0))


def test_project_directions_rejects_direction_in_null_space():
    """e_y lies in the null space of e_x (x) e_x: A0 . p_hat = 0 has no direction."""
    with pytest.raises(ValueError, match=r"^\|A0 \. p_hat\[1\]\| = 0\.0: zero \(expected > 0\)$"):
        project_directions(unidirectional(0), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.mark.parametrize("axis", [3, -1, True])
def test_unidirectional_rejects_bad_axis(axis):
    with pytest.raises(ValueError, match=r"^axis = \S+: not allowed \(expected one of 0, 1, 2\)$"):
        unidirectional(axis)
