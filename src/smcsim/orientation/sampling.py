"""Random fiber directions, discrete orientation tensors and named initial states.

Initial bundle directions of the Direct Bundle Simulation are drawn uniformly on the unit
sphere (thesis eq. 5.1) and mapped with a prescribed second order orientation tensor
``A0`` (eq. 5.2). Orientation tensors of a set of directions follow eq. 5.46. Directions
are unit vectors, tensors carry their indices last: ``(..., 3)``, ``(..., 3, 3)``,
``(..., 3, 3, 3, 3)``.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from smcsim._registry import Registry
from smcsim.core import validate
from smcsim.tensors import check_orientation_tensor

__all__ = [
    "INITIAL_STATES",
    "discrete_orientation_tensor",
    "discrete_orientation_tensor4",
    "initial_state",
    "isotropic",
    "planar_isotropic",
    "project_directions",
    "random_directions",
    "sample_directions",
    "unidirectional",
]

_TENSOR_TOLERANCE = 1e-8

INITIAL_STATES: Registry[Callable[[], NDArray[np.float64]]] = Registry("initial orientation state")


def _resolve_rng(seed: int | None, rng: np.random.Generator | None) -> np.random.Generator:
    if seed is not None and rng is not None:
        raise validate.error("seed", seed, "given together with rng", "either seed or rng")
    return rng if rng is not None else np.random.default_rng(seed)


def _unit_vectors(directions: ArrayLike, name: str = "directions") -> NDArray[np.float64]:
    directions = validate.array_shape(name, np.asarray(directions, dtype=float), (..., 3))
    norms = np.linalg.norm(directions, axis=-1)
    bad = np.argwhere(~(np.isfinite(norms) & (norms > 0.0)))
    if len(bad):
        first = tuple(int(i) for i in bad[0])
        where = ", ".join(str(i) for i in first)
        label = f"|{name}[{where}]|" if first else f"|{name}|"
        validate.positive(label, float(norms[first]))
    return directions / norms[..., None]


def random_directions(
    n: int, *, seed: int | None = None, rng: np.random.Generator | None = None
) -> NDArray[np.float64]:
    """Unit vectors distributed uniformly on the sphere (thesis eq. 5.1).

    ``phi ~ U(0, 2 pi)`` and ``cos(theta) ~ U(-1, 1)``, ``p = (sin theta cos phi,
    sin theta sin phi, cos theta)``; uniform ``cos(theta)`` gives uniform area density
    (Archimedes' hat-box theorem).

    Parameters
    ----------
    n : number of directions (>= 0).
    seed : seed for ``numpy.random.default_rng``; the same seed gives the same directions.
    rng : a generator to draw from instead of ``seed`` (give one or neither).

    Returns
    -------
    (n, 3) array of unit vectors (dimensionless).
    """
    n = validate.integer_in_range("n", n, lower=0)
    generator = _resolve_rng(seed, rng)
    phi = generator.uniform(0.0, 2.0 * np.pi, size=n)
    cos_theta = generator.uniform(-1.0, 1.0, size=n)
    sin_theta = np.sqrt(1.0 - cos_theta**2)
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], axis=-1)


def project_directions(A0: ArrayLike, p_hat: ArrayLike) -> NDArray[np.float64]:
    """Map directions with a prescribed orientation tensor: ``p = (A0 . p_hat) / |A0 . p_hat|``.

    Thesis eq. 5.2. Applied to uniform ``p_hat`` (eq. 5.1), ``p`` follows the angular
    central Gaussian distribution with matrix ``A0^2``. Its discrete orientation tensor
    (eq. 5.46) tends to ``A0`` only for the isotropic ``I/3``, the planar isotropic
    ``diag(1/2, 1/2, 0)`` (and its rotations) and the unidirectional ``e (x) e`` states. In
    general it does not: ``A0 = diag(0.6, 0.3, 0.1)`` gives ``<p (x) p> =
    diag(0.6292, 0.3035, 0.0674)`` (the mapping sharpens the distribution along the largest
    eigenvector). Prescribe ``A0`` with that in mind.

    Parameters
    ----------
    A0 : (3, 3) orientation tensor: symmetric, trace 1, positive semi-definite (to 1e-8).
    p_hat : (..., 3) directions; only their direction matters.

    Returns
    -------
    (..., 3) unit vectors.

    Raises
    ------
    ValueError if ``A0`` is not an orientation tensor, or if ``A0 . p_hat`` vanishes (a
    ``p_hat`` in the null space of ``A0``, probability zero for random ``p_hat``).
    """
    A0 = check_orientation_tensor(A0, tol=_TENSOR_TOLERANCE, name="A0", shape=(3, 3))
    p_hat = validate.array_shape("p_hat", np.asarray(p_hat, dtype=float), (..., 3))
    return _unit_vectors(p_hat @ A0.T, name="A0 . p_hat")


def sample_directions(
    A0: ArrayLike,
    n: int,
    *,
    seed: int | None = None,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float64]:
    """Draw ``n`` uniform directions (eq. 5.1) and map them with ``A0`` (eq. 5.2).

    See :func:`project_directions` for which ``A0`` the sample's orientation tensor
    reproduces. Returns an (n, 3) array of unit vectors; reproducible for a given seed.
    """
    A0 = check_orientation_tensor(A0, tol=_TENSOR_TOLERANCE, name="A0", shape=(3, 3))
    return project_directions(A0, random_directions(n, seed=seed, rng=rng))


def _checked_weights(
    weights: ArrayLike | None, batch_shape: tuple[int, ...]
) -> NDArray[np.float64]:
    if weights is None:
        return np.ones(batch_shape)
    weights = validate.array_shape("weights", np.asarray(weights, dtype=float), batch_shape)
    validate.non_negative("weights", weights)
    sums = weights.sum(axis=-1)
    if np.any(sums <= 0.0):
        first = tuple(int(i) for i in np.argwhere(sums <= 0.0)[0])
        label = f"sum(weights[{', '.join(str(i) for i in first)}, :])" if first else "sum(weights)"
        raise validate.error(label, float(sums[first]), "zero", "> 0 for every set of directions")
    return weights


def _directions_and_weights(
    directions: ArrayLike, weights: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Unit directions (..., n, 3), weights (..., n) and their sums (...)."""
    p = _unit_vectors(directions)
    validate.array_shape("directions", p, (..., "n", 3))
    if p.shape[-2] == 0:
        raise validate.error("directions.shape", p.shape, "no directions", "(..., n, 3), n >= 1")
    w = _checked_weights(weights, p.shape[:-1])
    return p, w, w.sum(axis=-1)


def discrete_orientation_tensor(
    directions: ArrayLike, weights: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Second order orientation tensor of discrete directions (thesis eq. 5.46).

    ``A = sum_k w_k p_k (x) p_k / sum_k w_k``, with the weights ``w`` (e.g. segment lengths
    in m inside a cell; any unit, only ratios matter) and ``p_k`` the directions normalised
    to unit length.

    Parameters
    ----------
    directions : (..., n, 3) directions of any non-zero length.
    weights : (..., n) non-negative weights with positive sum; equal weights if omitted.

    Returns
    -------
    (..., 3, 3) symmetric tensor with trace 1.
    """
    p, w, total = _directions_and_weights(directions, weights)
    return np.einsum("...k,...ki,...kj->...ij", w, p, p) / total[..., None, None]


def discrete_orientation_tensor4(
    directions: ArrayLike, weights: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Fourth order orientation tensor ``A4 = sum_k w_k p_k p_k p_k p_k / sum_k w_k``.

    The fourth order counterpart of eq. 5.46. ``directions`` (..., n, 3), ``weights``
    (..., n) as in :func:`discrete_orientation_tensor`. Returns (..., 3, 3, 3, 3), fully
    symmetric, with ``A4_ijkk`` equal to the second order tensor.
    """
    p, w, total = _directions_and_weights(directions, weights)
    A4 = np.einsum("...q,...qi,...qj,...qk,...ql->...ijkl", w, p, p, p, p)
    return A4 / total[..., None, None, None, None]


@INITIAL_STATES.register("isotropic")
def isotropic() -> NDArray[np.float64]:
    """Isotropic orientation tensor ``A = I / 3``, shape (3, 3)."""
    return np.eye(3) / 3.0


@INITIAL_STATES.register("planar_isotropic")
def planar_isotropic() -> NDArray[np.float64]:
    """Planar isotropic (random in the x-y plane) orientation ``A = diag(1/2, 1/2, 0)``."""
    return np.diag([0.5, 0.5, 0.0])


def unidirectional(axis: int = 0) -> NDArray[np.float64]:
    """Unidirectional orientation ``A = e_axis (x) e_axis`` (axis 0, 1, 2 = x, y, z)."""
    validate.one_of("axis", axis, (0, 1, 2))
    A = np.zeros((3, 3))
    A[axis, axis] = 1.0
    return A


INITIAL_STATES.add("unidirectional", unidirectional)
INITIAL_STATES.add("unidirectional_x", partial(unidirectional, 0))
INITIAL_STATES.add("unidirectional_y", partial(unidirectional, 1))
INITIAL_STATES.add("unidirectional_z", partial(unidirectional, 2))


def initial_state(name_or_array: str | ArrayLike) -> NDArray[np.float64]:
    """Initial orientation tensor from a name or an array, validated, shape (3, 3).

    Names: ``isotropic`` (``I/3``), ``planar_isotropic`` (``diag(1/2, 1/2, 0)``),
    ``unidirectional`` and ``unidirectional_x`` (``e_x (x) e_x``), ``unidirectional_y``,
    ``unidirectional_z``. An array must be a (3, 3) orientation tensor (symmetric, trace
    1, positive semi-definite to 1e-8) and is returned as a float copy.
    """
    if isinstance(name_or_array, str):
        return INITIAL_STATES[name_or_array]()
    return check_orientation_tensor(
        name_or_array, tol=_TENSOR_TOLERANCE, name="initial orientation", shape=(3, 3)
    ).copy()
