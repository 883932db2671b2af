"""Tensor algebra: closed forms against slow references, round trips, projectors."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim import tensors as T


def test_symmetrize4_matches_permutation_mean():
    """Closed-form symmetrisation over the 15 multisets == mean over the 24 permutations."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(4, 2, 3, 3, 3, 3))
    assert np.allclose(T.symmetrize4(X), T.symmetrize4_reference(X), atol=1e-14, rtol=0)


def test_symmetrize4_is_a_projection():
    """S(S(X)) = S(X), and S(X) is invariant under every index permutation."""
    rng = np.random.default_rng(1)
    S = T.symmetrize4(rng.normal(size=(3, 3, 3, 3)))
    assert np.allclose(T.symmetrize4(S), S, atol=1e-15)
    for axes in [(1, 0, 2, 3), (2, 1, 0, 3), (3, 2, 1, 0), (0, 2, 3, 1)]:
        assert np.allclose(np.transpose(S, axes), S, atol=1e-15)


def test_sym_outer_closed_form_matches_reference():
    """S(A (x) B) with six pairings == permutation mean of A_ij B_kl for symmetric A, B."""
    rng = np.random.default_rng(2)
    A = rng.normal(size=(5, 3, 3))
    B = rng.normal(size=(5, 3, 3))
    A = A + np.swapaxes(A, 1, 2)
    B = B + np.swapaxes(B, 1, 2)
    assert np.allclose(
        T.sym_outer(A, B), T.symmetrize4_reference(T.outer(A, B)), atol=1e-13, rtol=0
    )


def test_dyad_and_outer():
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([0.0, 1.0, -1.0])
    assert np.array_equal(T.dyad(a, b), np.outer(a, b))
    assert np.array_equal(T.dyad(a), np.outer(a, a))
    A, B = np.outer(a, a), np.outer(b, b)
    assert np.array_equal(T.outer(A, B), np.einsum("ij,kl->ijkl", A, B))


def test_projectors_are_complementary_and_idempotent():
    """P1 + P2 = I^S, P1:P1 = P1, P2:P2 = P2, P1:P2 = 0; P2:X is the deviator of sym X."""
    ddot = lambda X, Y: np.einsum("ijmn,mnkl->ijkl", X, Y)  # noqa: E731
    assert np.allclose(T.P1 + T.P2, T.identity4_sym())
    assert np.allclose(ddot(T.P1, T.P1), T.P1)
    assert np.allclose(ddot(T.P2, T.P2), T.P2)
    assert np.allclose(ddot(T.P1, T.P2), 0.0)
    X = np.random.default_rng(3).normal(size=(3, 3))
    X = X + X.T
    assert np.allclose(np.einsum("ijkl,kl->ij", T.P2, X), T.deviator(X))
    assert np.allclose(np.einsum("ijkl,kl->ij", T.P1, X), np.trace(X) / 3 * np.eye(3))


def test_mandel_round_trip_and_inner_product():
    """to_mandel(A) . to_mandel(B) = A : B; from_mandel inverts to_mandel."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(7, 3, 3))
    B = rng.normal(size=(7, 3, 3))
    A, B = A + np.swapaxes(A, 1, 2), B + np.swapaxes(B, 1, 2)
    assert np.allclose(T.from_mandel(T.to_mandel(A)), A)
    assert np.allclose(
        np.einsum("ni,ni->n", T.to_mandel(A), T.to_mandel(B)), np.einsum("nij,nij->n", A, B)
    )
    assert np.allclose(T.from_sym6(T.to_sym6(A)), A)
    assert np.allclose(T.from_voigt(T.to_voigt(A, "strain"), "strain"), A)
    assert np.allclose(
        np.einsum("ni,ni->n", T.to_voigt(A), T.to_voigt(B, "strain")),
        np.einsum("nij,nij->n", A, B),
    )


def test_mandel4_maps_contraction_to_matrix_product():
    """to_mandel(C : X) = to_mandel4(C) @ to_mandel(X) for C with minor symmetries."""
    rng = np.random.default_rng(5)
    C = T.symmetrize4(rng.normal(size=(3, 3, 3, 3, 3)))
    X = rng.normal(size=(3, 3, 3))
    X = X + np.swapaxes(X, 1, 2)
    lhs = T.to_mandel(np.einsum("nijkl,nkl->nij", C, X))
    rhs = np.einsum("nIJ,nJ->nI", T.to_mandel4(C), T.to_mandel(X))
    assert np.allclose(lhs, rhs)
    assert np.allclose(T.from_mandel4(T.to_mandel4(C)), C)


def test_kinematics_simple_shear():
    """v = g y e_x: D_xy = W_xy = g/2 and gamma_dot = g (thesis 2.9 - 2.12)."""
    L = np.zeros((3, 3))
    L[0, 1] = 2.5
    D, W = T.strain_rate_and_spin(L)
    assert D[0, 1] == D[1, 0] == 1.25
    assert W[0, 1] == -W[1, 0] == 1.25
    assert np.isclose(T.shear_rate(D), 2.5)


@pytest.mark.parametrize(
    ("A", "message"),
    [
        (np.eye(3), r"trace of A = 3\.0: not 1 \(expected 1 within 1e-08\)"),
        (
            np.array([[0.5, 0.1, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]]),
            r"max \|A - A\^T\| = 0\.1: not symmetric \(expected <= 1e-08\)",
        ),
        (
            np.diag([1.2, -0.2, 0.0]),
            r"smallest eigenvalue of A = -0\.2: negative: not positive semi-definite "
            r"\(expected >= -1e-08\)",
        ),
        (np.full((3, 3), np.nan), r"A = \[\[nan, .*\]\]: not finite \(expected finite entries\)"),
        (np.eye(2) / 2, r"A\.shape = \(2, 2\): wrong shape \(expected \(\.\.\., 3, 3\)\)"),
    ],
)
def test_check_orientation_tensor_names_the_problem(A, message):
    with pytest.raises(ValueError, match=message):
        T.check_orientation_tensor(A)


def test_check_orientation_tensor_accepts_batches():
    A = np.broadcast_to(np.eye(3) / 3, (2, 4, 3, 3))
    assert T.check_orientation_tensor(A).shape == (2, 4, 3, 3)
    bad = np.array(A)
    bad[1, 2] = np.diag([1.0, 0.5, -0.5])
    with pytest.raises(
        ValueError,
        match=r"smallest eigenvalue of A\[1, 2\] = -0\.5: negative: not positive semi-definite",
    ):
        T.check_orientation_tensor(bad)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: T.from_sym6(np.zeros(5)),
            r"^v\.shape = \(5,\): wrong shape \(expected \(\.\.\., 6\)\)$",
        ),
        (
            lambda: T.from_mandel4(np.zeros((6, 5))),
            r"^M\.shape = \(6, 5\): wrong shape \(expected \(\.\.\., 6, 6\)\)$",
        ),
        (
            lambda: T.to_voigt(np.eye(3), kind="shear"),
            r"^kind = 'shear': unknown \(expected one of stress, strain\)$",
        ),
        (
            lambda: T.from_voigt(np.zeros(6), kind="Strain"),
            r"^kind = 'Strain': unknown \(expected one of stress, strain\)$",
        ),
    ],
)
def test_conversions_refuse_bad_input_with_name_value_and_expected(call, message):
    with pytest.raises(ValueError, match=message):
        call()
