"""Concentration regimes, orientation functions and fiber-fiber contact estimates.

Number density and regimes follow thesis eq. 2.3 - 2.7, contact estimates eq. 2.51 and 2.54
(after Toll 1993) with the orientation functions ``Phi1 = <|p x p'|>`` and
``Phi2 = <|p . p'|>``. A Monte Carlo placement of straight segments in a periodic box
verifies the estimates; the exact closest points of two segments it uses (Ericson,
Real-Time Collision Detection, 2005, section 5.1.9) serve the bundle contact code as well.
All lengths are in m, volumes in m^3, number densities in 1/m^3.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from smcsim._registry import Registry
from smcsim.core import validate
from smcsim.orientation.sampling import (
    _checked_weights,
    _unit_vectors,
    initial_state,
    sample_directions,
)

__all__ = [
    "CONTACT_CORRECTIONS",
    "NAMED_ORIENTATION_FUNCTIONS",
    "OrientationFunctions",
    "SegmentClosestPoints",
    "concentration_regime",
    "contacts_per_fiber",
    "contacts_per_volume",
    "monte_carlo_contacts",
    "number_density",
    "orientation_functions",
    "orientation_functions_named",
    "segment_closest_points",
    "spherocylinder_excluded_volume",
]

_CHUNK_ELEMENTS = 1 << 18
_EPS = np.finfo(float).eps


def _fraction(name: str, value: ArrayLike) -> np.ndarray:
    """A volume fraction in (0, 1) as a float array (0-d for a scalar)."""
    return np.asarray(
        validate.in_range(name, value, lower=0.0, upper=1.0, lower_closed=False, upper_closed=False)
    )


def _fiber_arguments(volume_fraction, length, diameter):
    return (
        _fraction("volume_fraction", volume_fraction),
        np.asarray(validate.positive("length", length, "m")),
        np.asarray(validate.positive("diameter", diameter, "m")),
    )


def number_density(volume_fraction: ArrayLike, length: ArrayLike, diameter: ArrayLike):
    """Fibers per unit volume ``n = 4 f / (pi d^2 L)`` in 1/m^3 (thesis eq. 2.3, 2.4).

    ``volume_fraction`` f in (0, 1), fiber ``length`` L and ``diameter`` d in m (> 0);
    arrays broadcast.
    """
    f, L, d = _fiber_arguments(volume_fraction, length, diameter)
    return 4.0 * f / (np.pi * d**2 * L)


def concentration_regime(volume_fraction: ArrayLike, length: ArrayLike, diameter: ArrayLike):
    """Concentration regime of a fiber suspension (thesis eq. 2.5 - 2.7).

    ``dilute`` for ``n < 1/L^3``, ``semi-dilute`` for ``1/L^3 <= n < 1/(d L^2)``,
    ``concentrated`` for ``n >= 1/(d L^2)``, with ``n`` from :func:`number_density`. In
    volume fractions the bounds are ``f = pi / (4 r^2)`` and ``f = pi / (4 r)``, r = L/d.

    Returns a ``str`` for scalar inputs, otherwise an array of strings of the broadcast
    shape.
    """
    n = number_density(volume_fraction, length, diameter)
    L, d = np.asarray(length, dtype=float), np.asarray(diameter, dtype=float)
    regime = np.where(
        n * L**3 < 1.0, "dilute", np.where(n * d * L**2 < 1.0, "semi-dilute", "concentrated")
    )
    return str(regime) if regime.ndim == 0 else regime


class OrientationFunctions(NamedTuple):
    """Pair averages ``phi1 = <|p x p'|>`` and ``phi2 = <|p . p'|>`` (dimensionless)."""

    phi1: float
    phi2: float


NAMED_ORIENTATION_FUNCTIONS: Registry[OrientationFunctions] = Registry("orientation state")
NAMED_ORIENTATION_FUNCTIONS.add("isotropic", OrientationFunctions(np.pi / 4.0, 0.5))
NAMED_ORIENTATION_FUNCTIONS.add("planar_isotropic", OrientationFunctions(2 / np.pi, 2 / np.pi))
for _name in ("unidirectional", "unidirectional_x", "unidirectional_y", "unidirectional_z"):
    NAMED_ORIENTATION_FUNCTIONS.add(_name, OrientationFunctions(0.0, 1.0))
del _name


def orientation_functions_named(state: str) -> OrientationFunctions:
    """Exact ``(Phi1, Phi2)`` of a named state (thesis table after eq. 2.54).

    ``unidirectional`` (also ``_x``, ``_y``, ``_z``): (0, 1); ``planar_isotropic``:
    (2/pi, 2/pi); ``isotropic``: (pi/4, 1/2).
    """
    return NAMED_ORIENTATION_FUNCTIONS[state]


def _pair_sums(a, b, ww):
    """Sums of ``ww``, ``ww |a x b|`` and ``ww |a . b|`` for broadcasting (..., 3) arrays."""
    ax, ay, az = np.moveaxis(a, -1, 0)
    bx, by, bz = np.moveaxis(b, -1, 0)
    cross = np.sqrt((ay * bz - az * by) ** 2 + (az * bx - ax * bz) ** 2 + (ax * by - ay * bx) ** 2)
    dot = np.abs(ax * bx + ay * by + az * bz)
    return np.array([ww.sum(), (ww * cross).sum(), (ww * dot).sum()])


def orientation_functions(
    directions: ArrayLike,
    weights: ArrayLike | None = None,
    *,
    max_pairs: int = 10_000_000,
    seed: int | None = 0,
) -> OrientationFunctions:
    """Orientation functions of discrete directions (thesis eq. 2.51 - 2.54, Toll 1993).

    ``Phi1 = sum w_i w_j |p_i x p_j| / sum w_i w_j`` and ``Phi2`` likewise with
    ``|p_i . p_j|``, over the pairs ``i != j`` of distinct directions. Exact (O(n^2), in
    chunks of about 2.6e5 pairs) while ``n (n - 1) / 2 <= max_pairs``; above, the ratio of the
    same sums over ``max_pairs`` pairs ``i != j`` drawn uniformly with replacement (seeded),
    whose standard error is about ``std(|p x p'|) / sqrt(max_pairs)`` (< 0.5 / sqrt(max_pairs)).

    Parameters
    ----------
    directions : (n, 3) directions, n >= 2, normalised to unit length here.
    weights : (n,) non-negative weights (e.g. segment lengths); equal weights if omitted.
    max_pairs : pair budget of the exact evaluation and size of the subsample.
    seed : seed of the pair subsample.
    """
    p = validate.array_shape("directions", _unit_vectors(directions), ("n", 3))
    if p.shape[0] < 2:
        raise validate.error("len(directions)", p.shape[0], "too few", ">= 2 directions")
    n = p.shape[0]
    w = _checked_weights(weights, (n,))
    max_pairs = validate.integer_in_range("max_pairs", max_pairs, lower=1)
    sums = np.zeros(3)
    if n * (n - 1) // 2 <= max_pairs:
        block = max(1, _CHUNK_ELEMENTS // n)
        for start in range(0, n, block):
            stop = min(start + block, n)
            upper = np.arange(start, n)[None, :] > np.arange(start, stop)[:, None]
            ww = np.where(upper, np.outer(w[start:stop], w[start:]), 0.0)
            sums += _pair_sums(p[start:stop, None, :], p[None, start:, :], ww)
    else:
        rng = np.random.default_rng(seed)
        for start in range(0, max_pairs, _CHUNK_ELEMENTS):
            size = min(_CHUNK_ELEMENTS, max_pairs - start)
            rows = rng.integers(0, n, size=size)
            cols = (rows + rng.integers(1, n, size=size)) % n
            sums += _pair_sums(p[rows], p[cols], w[rows] * w[cols])
    if not sums[0] > 0.0:
        raise validate.error(
            "sum of the pair weights",
            float(sums[0]),
            "zero: weights give no pair of distinct directions weight",
            "> 0, at least one pair of distinct directions with weight > 0",
        )
    return OrientationFunctions(float(sums[1] / sums[0]), float(sums[2] / sums[0]))


def spherocylinder_excluded_volume(length: ArrayLike, diameter: ArrayLike, phi1: ArrayLike):
    """Excluded volume of two spherocylinders, averaged over orientations, in m^3.

    Onsager (1949): ``V_ex = 2 d l^2 Phi1 + 2 pi d^2 l + 4 pi d^3 / 3`` for axis length l and
    diameter d (m), ``Phi1 = <|p x p'|>`` in [0, 1]. It is the volume of midpoint offsets at
    which the two axis segments come closer than d.
    """
    length = np.asarray(validate.positive("length", length, "m"))
    diameter = np.asarray(validate.positive("diameter", diameter, "m"))
    phi1 = np.asarray(validate.in_range("phi1", phi1, lower=0.0, upper=1.0))
    return (
        2.0 * diameter * length**2 * phi1
        + 2.0 * np.pi * diameter**2 * length
        + 4.0 * np.pi * diameter**3 / 3.0
    )


ContactCorrection = Callable[[NDArray, NDArray, NDArray, NDArray], NDArray]
CONTACT_CORRECTIONS: Registry[ContactCorrection] = Registry("contact correction")


@CONTACT_CORRECTIONS.register("none")
def _leading_term(f, length, diameter, phi1):
    return 8.0 * f * length * phi1 / (np.pi * diameter)


@CONTACT_CORRECTIONS.register("excluded_volume")
def _excluded_volume_count(f, length, diameter, phi1):
    return number_density(f, length, diameter) * spherocylinder_excluded_volume(
        length, diameter, phi1
    )


def contacts_per_fiber(
    volume_fraction: ArrayLike,
    length: ArrayLike,
    diameter: ArrayLike,
    phi1: ArrayLike,
    *,
    correction: str = "none",
):
    """Expected number of contacts of one fiber (or straight segment) of length l.

    ``correction="none"``: leading term ``nc = 8 f l Phi1 / (pi d)`` (thesis eq. 2.51,
    Toll 1993), exact for ``l/d -> infinity``. ``correction="excluded_volume"``:
    ``nc = n V_ex`` with ``n`` from eq. 2.4 and the spherocylinder excluded volume of
    :func:`spherocylinder_excluded_volume`, i.e. ``8 f l Phi1 / (pi d) + 8 f + 16 f d / (3 l)``:
    the mean count of uncorrelated straight segments whose axes come closer than d,
    which is what :func:`monte_carlo_contacts` measures.

    ``volume_fraction`` in (0, 1), ``length``, ``diameter`` in m (> 0), ``phi1`` in [0, 1];
    arrays broadcast. Dimensionless result.
    """
    f, length, diameter = _fiber_arguments(volume_fraction, length, diameter)
    phi1 = np.asarray(validate.in_range("phi1", phi1, lower=0.0, upper=1.0))
    return CONTACT_CORRECTIONS[correction](f, length, diameter, phi1)


def contacts_per_volume(volume_fraction: ArrayLike, diameter: ArrayLike, phi1: ArrayLike):
    """Contacts per unit volume ``Nc / V = 16 f^2 Phi1 / (pi^2 d^3)`` in 1/m^3 (eq. 2.54).

    Equal to ``n nc / 2`` with the leading-term ``nc`` of eq. 2.51 (each contact is shared
    by two fibers), independent of the fiber length.
    """
    f = _fraction("volume_fraction", volume_fraction)
    d = np.asarray(validate.positive("diameter", diameter, "m"))
    phi1 = np.asarray(validate.in_range("phi1", phi1, lower=0.0, upper=1.0))
    return 16.0 * f**2 * phi1 / (np.pi**2 * d**3)


class SegmentClosestPoints(NamedTuple):
    """Closest points ``c1 = p1 + s (q1 - p1)``, ``c2 = p2 + t (q2 - p2)`` and ``|c1 - c2|``."""

    s: NDArray[np.float64]
    t: NDArray[np.float64]
    c1: NDArray[np.float64]
    c2: NDArray[np.float64]
    dist: NDArray[np.float64]


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def segment_closest_points(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> SegmentClosestPoints:
    """Exact closest points of segment pairs [p1, q1] and [p2, q2] (Ericson 2005, 5.1.9).

    Minimises ``|p1 + s d1 - p2 - t d2|`` over ``s, t`` in [0, 1], ``d1 = q1 - p1``,
    ``d2 = q2 - p2``: the unconstrained line solution ``s`` is clamped, ``t`` follows from
    ``s`` and is clamped, ``s`` is recomputed from a clamped ``t``. Parallel segments
    (``|d1 x d2|^2 <= eps |d1|^2 |d2|^2``, angle below 1.5e-8 rad) start from ``s = 0``,
    which picks the pair at the start of segment 1's overlap among the equally close ones
    instead of one set by rounding noise; a segment shorter than machine precision relative
    to the coordinates is a point (``s = 0`` or ``t = 0``).

    Parameters
    ----------
    p1, q1, p2, q2 : (..., 3) end points in m; they broadcast against each other.

    Returns
    -------
    SegmentClosestPoints with ``s, t`` (...), ``c1, c2`` (..., 3) in m and ``dist`` (...) in m.
    """
    p1, q1, p2, q2 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (p1, q1, p2, q2)))
    validate.array_shape("segment end points", p1, (..., 3))
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    scale2 = a + e + _dot(r, r)
    point1 = a <= _EPS**2 * scale2
    point2 = e <= _EPS**2 * scale2
    a_safe = np.where(point1, 1.0, a)
    e_safe = np.where(point2, 1.0, e)
    denom = a * e - b * b
    parallel = denom <= _EPS * a * e
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0, 1))
    t = (b * s + f) / e_safe
    s = np.where(t < 0.0, np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    s = np.where(point2, np.clip(-c / a_safe, 0.0, 1.0), s)
    t = np.where(point2, 0.0, t)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    return SegmentClosestPoints(s, t, c1, c2, np.linalg.norm(c1 - c2, axis=-1))


def monte_carlo_contacts(
    volume_fraction: float,
    length: float,
    diameter: float,
    directions_or_A0: str | ArrayLike,
    *,
    n_segments: int,
    seed: int | None,
) -> dict[str, float | int]:
    """Count contacts of uncorrelated straight segments placed at random in a periodic box.

    ``n_segments`` segments of ``length`` l and ``diameter`` d (m) get midpoints uniform in a
    periodic cube of volume ``n_segments pi d^2 l / (4 f)`` (fiber volume fraction f, overlaps
    allowed). A pair is a contact when the distance between the two axis segments (exact,
    :func:`segment_closest_points`, minimum-image offset) is below d; candidates come from a
    periodic ``cKDTree`` on the midpoints with radius ``l + d``. The box edge must exceed
    ``2 (l + d)``, so every pair has one image within reach.

    ``directions_or_A0``: an (n_segments, 3) array of directions, or an initial state (a
    name of :func:`~smcsim.orientation.sampling.initial_state` or a (3, 3) orientation
    tensor, always read as a tensor) sampled with
    :func:`~smcsim.orientation.sampling.sample_directions`. Reproducible for a given seed.

    Returns a dict: ``contacts_per_segment`` (2 pairs / n_segments), ``contact_pairs``,
    ``candidate_pairs``, ``standard_error`` (Poisson, ``2 sqrt(pairs) / n_segments``),
    ``box_length`` (m), ``phi1`` and ``phi2`` of the sample (:func:`orientation_functions`),
    ``estimate_leading`` and ``estimate_excluded_volume`` (:func:`contacts_per_fiber` with the
    sample's ``phi1``). Given the directions, the expected ``contacts_per_segment`` is
    ``estimate_excluded_volume (n_segments - 1) / n_segments`` (a segment has n - 1 partners).
    """
    f, l, d = (float(x) for x in _fiber_arguments(volume_fraction, length, diameter))
    n_segments = validate.integer_in_range("n_segments", n_segments, lower=2)
    rng = np.random.default_rng(seed)
    if isinstance(directions_or_A0, str) or np.shape(directions_or_A0) == (3, 3):
        p = sample_directions(initial_state(directions_or_A0), n_segments, rng=rng)
    else:
        p = _unit_vectors(directions_or_A0, name="directions_or_A0")
        if p.shape != (n_segments, 3):
            raise validate.error(
                "directions_or_A0.shape",
                p.shape,
                "wrong shape",
                f"(3, 3) or (n_segments, 3) = ({n_segments}, 3)",
            )
    box = (n_segments * np.pi * d**2 * l / (4.0 * f)) ** (1.0 / 3.0)
    if box <= 2.0 * (l + d):
        raise validate.error(
            "n_segments",
            n_segments,
            f"too few: at volume_fraction = {f!r} the box edge is {box!r} m",
            f"more segments: the box edge must exceed 2 (length + diameter) = {2.0 * (l + d)!r} m",
        )
    midpoints = rng.random((n_segments, 3))
    half = 0.5 * l / box * p
    pairs = cKDTree(midpoints, boxsize=1.0).query_pairs(r=(l + d) / box, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    offset = midpoints[j] - midpoints[i]
    offset -= np.round(offset)
    dist = segment_closest_points(-half[i], half[i], offset - half[j], offset + half[j]).dist
    contact_pairs = int(np.count_nonzero(dist < d / box))
    phi1, phi2 = orientation_functions(p, seed=seed)
    return {
        "contacts_per_segment": 2.0 * contact_pairs / n_segments,
        "contact_pairs": contact_pairs,
        "candidate_pairs": len(pairs),
        "standard_error": 2.0 * float(np.sqrt(contact_pairs)) / n_segments,
        "box_length": float(box),
        "phi1": phi1,
        "phi2": phi2,
        "estimate_leading": float(contacts_per_fiber(f, l, d, phi1)),
        "estimate_excluded_volume": float(
            contacts_per_fiber(f, l, d, phi1, correction="excluded_volume")
        ),
    }
