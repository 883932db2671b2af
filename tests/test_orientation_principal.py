"""Principal values and directions of orientation tensors, and the in-plane ellipse."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.orientation import orientation_ellipse, principal_orientation

from .conftest import SPECIAL_STATES, random_orientation_tensors


def _in_plane(angle_deg: float, along: float = 1.0) -> np.ndarray:
    """``along p (x) p + (1 - along) q (x) q``: a fraction ``along`` of the fibers at
    ``angle_deg`` from x in the x-y plane, the rest perpendicular to it in that plane."""
    t = np.radians(angle_deg)
    p = np.array([np.cos(t), np.sin(t), 0.0])
    q = np.array([-np.sin(t), np.cos(t), 0.0])
    return along * np.outer(p, p) + (1.0 - along) * np.outer(q, q)


def test_decomposition_rebuilds_a_and_is_orthonormal(orientation_batch):
    values, directions = principal_orientation(orientation_batch)
    assert values.shape == (len(orientation_batch), 3)
    assert directions.shape == (len(orientation_batch), 3, 3)
    rebuilt = np.einsum("nik,nk,njk->nij", directions, values, directions)
    assert np.abs(rebuilt - orientation_batch).max() < 1e-12
    gram = np.einsum("nki,nkj->nij", directions, directions)
    assert np.abs(gram - np.eye(3)).max() < 1e-12
    # each column is an eigenvector of its own eigenvalue
    residual = orientation_batch @ directions - directions * values[:, None, :]
    assert np.abs(residual).max() < 1e-12


def test_eigenvalues_descend_and_sum_to_the_trace(orientation_batch):
    values, _ = principal_orientation(orientation_batch)
    assert np.all(np.diff(values, axis=-1) <= 0.0)
    assert np.abs(values.sum(axis=-1) - 1.0).max() < 1e-12
    assert np.allclose(principal_orientation(np.diag([0.2, 0.7, 0.1]))[0], [0.7, 0.2, 0.1])


def test_sign_convention_largest_component_positive(orientation_batch):
    _, directions = principal_orientation(orientation_batch)
    largest = np.take_along_axis(
        directions, np.argmax(np.abs(directions), axis=1)[:, None, :], axis=1
    )
    assert np.all(largest > 0.0)
    # the choice depends on each tensor only: alone or in a reversed batch, the same
    _, alone = principal_orientation(orientation_batch[5])
    _, reversed_batch = principal_orientation(orientation_batch[::-1])
    assert np.allclose(alone, directions[5], atol=1e-12)
    assert np.allclose(reversed_batch[::-1], directions, atol=1e-12)


def test_sign_ties_pick_the_first_component_whatever_the_round_off():
    """At 45 degrees x and y are equally large; x is positive for both directions, also
    with round-off of either sign in A."""
    for noise in (0.0, 1e-15, -1e-15):
        A = _in_plane(45.0, along=0.8)
        A[0, 1] += noise
        A[1, 0] += noise
        _, directions = principal_orientation(A)
        s = np.sqrt(0.5)
        assert np.allclose(directions[:, 0], [s, s, 0.0], atol=1e-12)
        assert np.allclose(directions[:, 1], [s, -s, 0.0], atol=1e-12)
        assert np.allclose(np.abs(directions[:, 2]), [0.0, 0.0, 1.0], atol=1e-12)
        assert directions[2, 2] > 0.0


def test_principal_directions_of_the_special_states():
    values, directions = principal_orientation(SPECIAL_STATES["unidirectional"])
    assert np.allclose(values, [1.0, 0.0, 0.0])
    assert np.allclose(directions[:, 0], [1.0, 0.0, 0.0])
    values, directions = principal_orientation(_in_plane(30.0))
    assert np.allclose(values, [1.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(directions[:, 0], [np.cos(np.radians(30)), 0.5, 0.0])
    values, _ = principal_orientation(SPECIAL_STATES["planar_isotropic"])
    assert np.allclose(values, [0.5, 0.5, 0.0])


def test_batched_shapes_and_nan_for_cells_without_smc():
    grid = random_orientation_tensors(4 * 3 * 2, seed=3).reshape(4, 3, 2, 3, 3)
    grid[1, 2, 0] = np.nan  # a cell without SMC
    values, directions = principal_orientation(grid)
    assert values.shape == (4, 3, 2, 3)
    assert directions.shape == (4, 3, 2, 3, 3)
    assert np.isnan(values[1, 2, 0]).all() and np.isnan(directions[1, 2, 0]).all()
    filled = np.isfinite(values).all(axis=-1)
    assert filled.sum() == 4 * 3 * 2 - 1
    single_values, single_directions = principal_orientation(grid[3, 1, 1])
    assert np.array_equal(single_values, values[3, 1, 1])
    assert np.array_equal(single_directions, directions[3, 1, 1])
    empty_values, empty_directions = principal_orientation(np.zeros((0, 3, 3)))
    assert empty_values.shape == (0, 3) and empty_directions.shape == (0, 3, 3)


def test_only_the_symmetric_part_counts():
    A = _in_plane(30.0, along=0.7)
    skewed = A + np.array([[0.0, 0.1, 0.0], [-0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    for left, right in zip(principal_orientation(A), principal_orientation(skewed), strict=True):
        assert np.allclose(left, right, atol=1e-12)


def test_ellipse_of_the_planar_states():
    axes, angle = orientation_ellipse(SPECIAL_STATES["planar_isotropic"])
    assert np.allclose(axes, [0.5, 0.5]) and angle == 0.0  # a circle
    axes, angle = orientation_ellipse(SPECIAL_STATES["unidirectional"])
    assert np.allclose(axes, [1.0, 0.0]) and angle == 0.0
    axes, angle = orientation_ellipse(_in_plane(90.0))
    assert np.allclose(axes, [1.0, 0.0]) and np.isclose(abs(angle), np.pi / 2)
    axes, angle = orientation_ellipse(_in_plane(30.0, along=0.8))
    assert np.allclose(axes, [0.8, 0.2])
    assert np.isclose(angle, np.radians(30.0))
    axes, angle = orientation_ellipse(_in_plane(-60.0, along=0.9))
    assert np.allclose(axes, [0.9, 0.1]) and np.isclose(angle, np.radians(-60.0))
    axes, _ = orientation_ellipse(np.diag([0.0, 0.0, 1.0]))  # along z: a point
    assert np.allclose(axes, 0.0)


def test_ellipse_agrees_with_eigh_of_the_in_plane_part(orientation_batch):
    axes, angle = orientation_ellipse(orientation_batch)
    assert axes.shape == (len(orientation_batch), 2) and angle.shape == (len(orientation_batch),)
    values, vectors = np.linalg.eigh(orientation_batch[:, :2, :2])
    assert np.allclose(axes, values[:, ::-1], atol=1e-12)
    major = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    aligned = np.abs(np.einsum("ni,ni->n", major, vectors[:, :, 1]))
    distinct = values[:, 1] - values[:, 0] > 1e-6
    assert np.allclose(aligned[distinct], 1.0, atol=1e-9)
    assert np.all((angle > -np.pi / 2) & (angle <= np.pi / 2))
    two_by_two, two_angle = orientation_ellipse(orientation_batch[:, :2, :2])
    assert np.array_equal(two_by_two, axes) and np.array_equal(two_angle, angle)


def test_ellipse_batched_with_nan():
    A = np.broadcast_to(_in_plane(30.0, along=0.6), (5, 4, 3, 3)).copy()
    A[0, 0] = np.nan
    axes, angle = orientation_ellipse(A)
    assert axes.shape == (5, 4, 2) and angle.shape == (5, 4)
    assert np.isnan(axes[0, 0]).all() and np.isnan(angle[0, 0])
    assert np.allclose(axes[1:], [0.6, 0.4]) and np.allclose(angle[1:], np.radians(30.0))


@pytest.mark.parametrize("function", [principal_orientation, orientation_ellipse])
@pytest.mark.parametrize(
    "bad, words",
    [
        (np.zeros(3), "A.shape = (3,): wrong shape"),
        (np.zeros((4, 3, 2)), "A.shape = (4, 3, 2): wrong shape"),
        (np.zeros((2, 3, 4)), "A.shape = (2, 3, 4): wrong shape"),
        (np.full((3, 3), "a"), "A.dtype"),
        (np.diag([np.inf, 0.0, 0.0]), "A[0, 0] = inf: not finite"),
    ],
)
def test_bad_input_names_the_argument(function, bad, words):
    with pytest.raises(ValueError) as raised:
        function(bad)
    assert words in str(raised.value)


def test_two_by_two_is_only_for_the_ellipse():
    with pytest.raises(ValueError, match=r"A.shape = \(2, 2\): wrong shape"):
        principal_orientation(np.eye(2) / 2)
