"""Bundle-bundle contact forces: penalty, Coulomb friction and lubrication (thesis 5.23 - 5.41).

Closest points (5.44). Segment 1 runs from node ``a1`` to ``b1``, segment 2 from ``a2`` to
``b2``; the closest points ``c1 = a1 + s (b1 - a1)``, ``c2 = a2 + t (b2 - a2)``, s, t in
[0, 1], minimise ``|c1 - c2|`` (Ericson, Real-Time Collision Detection, 2005, 5.1.9:
the line solution is clamped, t follows from s, s from a clamped t; parallel segments
start from s = 0). 5.44 writes the same solution as ``x1 - x2 = [p1, n, -p2] [u1, u2, u3]^T``
with n normal to both directions. For parallel segments that overlap in projection the
contact point is moved to the middle of the overlap (the distance is the same), so the
force does not act on one end.

Which pairs can touch [smcsim choice]: 5.44 accepts interior closest points only,
``|u1| < l/2``, ``|u3| < l/2``, within ``|u2| < d`` (here: the gap g below). smcsim keeps
the clamped points, so the end of a bundle
touching another bundle counts (it would otherwise pass through). A segment's second node
is interior to its bundle when the next segment of the same bundle starts there: a pair
whose closest point lies on that node reports a NaN gap and no force, because the next
segment's pair finds the same point (at s = 0) or a closer one, so each contact counts once
and the segments of a straight chain never touch each other.

Forces on segment 1 at c1 (the opposite ones act on segment 2 at c2); ``n = (c1 - c2) /
|c1 - c2|`` (the normalised ``p1 x p2`` where the distance is 0, any normal for parallel
segments), surface gap ``g = |c1 - c2| - (d_b1 + d_b2) / 2`` [smcsim choice: flat bundles
lie flat on each other, so the thickness d_b is the contact size]:

- normal penalty (5.23), g <= 0: ``f_n = -K g n`` with ``K = min(K_c, 1 / (dt M))``,
  ``M = n1 m1 + n2 m2`` [smcsim choice]: the overdamped explicit step with segment
  mobilities m1, m2 (m/(N s)) is stable only for ``dt K M < 1``, where n1, n2 count the
  pairs acting on each segment (a segment pressed by several neighbours at once moves by
  the sum of their pushes); for a single contact one step at the cap removes the overlap.
- Coulomb friction (5.24), g <= 0: ``f_t = -mu |f_n| dv_t / max(|dv_t|, v_s)``, dv_t the
  tangential part of ``dv = v(c1) - v(c2)`` (node velocities interpolated along each
  segment), regularised below the velocity scale v_s [smcsim choice].
- lubrication (5.25 - 5.41), ``g < h_s = interaction_range max(d_b1, d_b2)``:
  ``f_t,l = -eta A_c dv_t / G`` with the mean viscosity eta (Pa s), the contact area
  ``A_c = d_a^2 / |sin psi|`` capped by ``d_a l`` (psi the crossing angle, d_a the smaller
  width, l the shorter segment length) and ``G = d_b G*(g / d_b)`` (d_b the mean thickness,
  :func:`lubrication_gap`).
- tangential cap [smcsim choice]: ``|f_t + f_t,l| <= |dv_t| / (2 M)``. The tangential
  forces use the velocities of the previous step, a delayed feedback: with the cap the sum
  of all of a segment's tangential feedbacks stays below one half, so the relative sliding
  decays step by step instead of flipping sign with growing amplitude (measured: without the
  counts, lubrication at 1 % fibers stretched segments by 137 % within 0.6 s).

Each force is split onto the segment's two nodes with weights ``(1 - s, s)`` (``(1 - t, t)``
on segment 2), so the node forces sum to zero. All lengths in m, velocities in m/s, forces
in N.

Kernels (numba): per-segment tables with one 64-byte row per segment (geometry, motion);
the gaps and closest points of all pairs in parallel over chunks of pairs, each chunk
listing its pairs that exert a force; the pairs acting on each segment; their forces in
parallel, from the stored closest points; a serial scatter onto the nodes (race free and
the same for any thread count). The closest-point selection is branch free, as the
clamping cases of neighbouring segments are unpredictable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from smcsim._parallel import batch_threads
from smcsim.core import validate

__all__ = [
    "ClosestPoints",
    "ContactCoupling",
    "ContactLaw",
    "ContactResult",
    "closest_points",
    "contact_couplings",
    "contact_forces",
    "lubrication_gap",
]

_EPS = float(np.finfo(float).eps)
_CHUNK = 1 << 14
"""Pairs per parallel work item."""


@dataclass(frozen=True, kw_only=True)
class ContactLaw:
    """Parameters of the bundle-bundle contact forces.

    Attributes:
        stiffness: penalty stiffness K_c (N/m, > 0). Default 1e4 [smcsim choice; the
            thesis's value is lost]: a 2.5 mm segment dragged through 1e5 Pa s paste at
            1 mm/s feels about 0.1 N, which this stiffness balances at an overlap of 1e-5 m
            (5 % of a 0.2 mm thickness). The stability cap lowers it where dt is large.
        friction: Coulomb coefficient mu (>= 0). Default 0.3 [smcsim choice].
        lubrication: whether the tangential lubrication force acts.
        gap_star0: dimensionless effective gap at contact G0* (> 0), thesis 5.37: 0.04.
        interaction_range: lubrication range h_s as a multiple of the larger thickness
            (>= 0). Default 1 (h_s = d_b) [smcsim choice].
        velocity_scale: sliding speed (m/s, > 0) below which Coulomb friction grows
            linearly from zero. Default 1e-6 [smcsim choice].
    """

    stiffness: float = 1.0e4
    friction: float = 0.3
    lubrication: bool = True
    gap_star0: float = 0.04
    interaction_range: float = 1.0
    velocity_scale: float = 1.0e-6

    def __post_init__(self) -> None:
        lubrication = validate.boolean("ContactLaw.lubrication", self.lubrication)
        for name, check, unit in (
            ("stiffness", validate.positive, "N/m"),
            ("friction", validate.non_negative, ""),
            ("gap_star0", validate.positive, ""),
            ("interaction_range", validate.non_negative, ""),
            ("velocity_scale", validate.positive, "m/s"),
        ):
            value = getattr(self, name)
            if np.ndim(value):
                raise validate.error(f"ContactLaw.{name}", value, "not a real number", "a scalar")
            object.__setattr__(self, name, check(f"ContactLaw.{name}", value, unit))
        object.__setattr__(self, "lubrication", lubrication)


class ContactResult(NamedTuple):
    """Output of :func:`contact_forces`.

    Attributes:
        forces: (N, 3) contact forces on the nodes (N).
        pair_count: pairs that exert a force (touching, or within the lubrication range).
        contacts_per_segment: (S,) int32 touching partners (g <= 0) of each segment.
        touching_pairs: pairs with g <= 0.
        gap: (P,) surface gap g (m) of every candidate pair, NaN where the pair's closest
            point is a node owned by the neighbouring segment (no contact possible).
    """

    forces: NDArray[np.float64]
    pair_count: int
    contacts_per_segment: NDArray[np.int32]
    touching_pairs: int
    gap: NDArray[np.float64]


class ClosestPoints(NamedTuple):
    """Closest points ``c1 = p1 + s (q1 - p1)``, ``c2 = p2 + t (q2 - p2)`` and their distance."""

    s: NDArray[np.float64]
    t: NDArray[np.float64]
    distance: NDArray[np.float64]


def lubrication_gap(g_star: ArrayLike, gap_star0: float) -> NDArray[np.float64]:
    """Dimensionless effective sheared gap ``G*(g*) = max(g*, 0) + G0* exp(-max(g*, 0) / G0*)``.

    [smcsim choice; the thesis's fit 5.36 is lost] It satisfies ``G*(0) = G0*`` (5.37) and
    ``G* -> g*`` for ``g* >> G0*`` (5.38), is continuous and non-decreasing, and stays at G0*
    for overlapping bundles (g* < 0). ``g_star = g / d_b`` any shape, ``gap_star0 > 0``.
    """
    gap_star0 = validate.positive("gap_star0", gap_star0)
    g = np.maximum(np.asarray(g_star, dtype=float), 0.0)
    return g + gap_star0 * np.exp(-g / gap_star0)


@njit(cache=True, inline="always")
def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True, inline="always")
def _clamp(x):
    return min(max(x, 0.0), 1.0)


@njit(cache=True, inline="always")
def _minus(u, v):
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])


@njit(cache=True, inline="always")
def _closest(p1, d1, inv_a, p2, d2, inv_e, middle):
    """Closest points ``(s, t)`` of the segments ``p1 + s d1`` and ``p2 + t d2`` (3-tuples;
    ``inv_a = 1 / |d1|^2``, ``inv_e = 1 / |d2|^2``, any value for a zero length).

    Ericson 5.1.9 in the steps of ``smcsim.orientation.contacts.segment_closest_points``:
    parallel segments (``|d1 x d2|^2 <= eps |d1|^2 |d2|^2``) start from s = 0, a segment
    shorter than machine precision relative to the coordinates is a point. ``middle``:
    parallel segments that overlap in projection take the middle of the overlap instead."""
    r = _minus(p1, p2)
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    b = _dot(d1, d2)
    c = _dot(d1, r)
    f = _dot(d2, r)
    scale2 = a + e + _dot(r, r)
    point1 = a <= _EPS * _EPS * scale2
    point2 = e <= _EPS * _EPS * scale2
    ia = 1.0 if point1 else inv_a
    ie = 1.0 if point2 else inv_e
    denom = a * e - b * b
    parallel = denom <= _EPS * a * e
    # candidates first, then selections (branch free)
    s = _clamp((b * f - c * e) / (1.0 if parallel else denom))
    s = 0.0 if parallel else s
    t = (b * s + f) * ie
    s_low = _clamp(-c * ia)
    s_high = _clamp((b - c) * ia)
    s = s_low if t < 0.0 else s
    s = s_high if t > 1.0 else s
    t = _clamp(t)
    s = s_low if point2 else s
    t = 0.0 if point2 else t
    if middle and parallel and not (point1 or point2):
        low = max(0.0, min(-c * ia, (b - c) * ia))
        high = min(1.0, max(-c * ia, (b - c) * ia))
        if low <= high:
            s = 0.5 * (low + high)
            t = _clamp((b * s + f) * ie)
    return s, t


@njit(cache=True, inline="always")
def _at(p, d, s):
    return (p[0] + s * d[0], p[1] + s * d[1], p[2] + s * d[2])


@njit(cache=True)
def _segment_tables(nodes, velocities, start, bundle, width, thickness, mobility):
    """Per segment one 64-byte row for the pair loops in each of two (S, 8) tables.

    Geometry: first node p (3), direction d = second node - p (3), ``1 / |d|^2`` (0 for a
    zero length) and half the thickness, negative where the bundle continues past the
    second node. Motion: first node velocity (3), second minus first node velocity (3),
    mobility and width."""
    n = start.shape[0]
    geometry = np.empty((n, 8))
    motion = np.empty((n, 8))
    for i in range(n):
        first = start[i]
        a = 0.0
        for k in range(3):
            geometry[i, k] = nodes[first, k]
            d = nodes[first + 1, k] - nodes[first, k]
            geometry[i, 3 + k] = d
            a += d * d
            motion[i, k] = velocities[first, k]
            motion[i, 3 + k] = velocities[first + 1, k] - velocities[first, k]
        geometry[i, 6] = 1.0 / a if a > 0.0 else 0.0
        continues = i + 1 < n and bundle[i + 1] == bundle[i]
        geometry[i, 7] = -0.5 * thickness[i] if continues else 0.5 * thickness[i]
        motion[i, 6] = mobility[i]
        motion[i, 7] = width[i]
    return geometry, motion


@njit(cache=True, inline="always")
def _pair_geometry(table, i, j):
    """``(s, t, w = c1 - c2, owned, d1, d2)`` of segments i, j; ``owned`` is False where a
    closest point is the second node of a segment whose bundle continues there."""
    p1 = (table[i, 0], table[i, 1], table[i, 2])
    d1 = (table[i, 3], table[i, 4], table[i, 5])
    p2 = (table[j, 0], table[j, 1], table[j, 2])
    d2 = (table[j, 3], table[j, 4], table[j, 5])
    s, t = _closest(p1, d1, table[i, 6], p2, d2, table[j, 6], True)
    w = _minus(_at(p1, d1, s), _at(p2, d2, t))
    owned = not (((s == 1.0) & (table[i, 7] < 0.0)) | ((t == 1.0) & (table[j, 7] < 0.0)))
    return s, t, w, owned, d1, d2


@njit(cache=True, inline="always")
def _lubricated(g, table, i, j, lubrication, interaction_range):
    """Whether the gap g lies in the lubrication range ``h_s = range max(d_b1, d_b2)``."""
    reach = 2.0 * interaction_range * max(abs(table[i, 7]), abs(table[j, 7]))
    return lubrication & (g < reach)


@njit(cache=True)
def _gaps_chunk(table, pairs, gap, st, acting, first, stop, lubrication, interaction_range):
    """Gaps of the pairs ``first .. stop - 1`` into ``gap``; the pairs among them that
    exert a force go to ``acting[first:]`` (as offsets from ``first``). Returns the numbers
    of pairs that exert a force, of touching pairs and of invalid pairs (indices out of
    range or i == j). Serial, so the helpers inline (the parallel loop is over chunks)."""
    segments = table.shape[0]
    n_active = 0
    n_touching = 0
    n_invalid = 0
    for p in range(first, stop):
        i = pairs[p, 0]
        j = pairs[p, 1]
        if (i < 0) | (j < 0) | (i >= segments) | (j >= segments) | (i == j):
            n_invalid += 1
            gap[p] = np.nan
            continue
        s, t, w, owned, _, _ = _pair_geometry(table, i, j)
        st[p, 0] = s
        st[p, 1] = t
        g = math.sqrt(_dot(w, w)) - abs(table[i, 7]) - abs(table[j, 7])
        g = g if owned else np.nan
        gap[p] = g
        acts = (g <= 0.0) | _lubricated(g, table, i, j, lubrication, interaction_range)
        acting[first + n_active] = p - first
        n_touching += np.int64(g <= 0.0)
        n_active += np.int64(acts)
    return n_active, n_touching, n_invalid


@njit(parallel=True, cache=True)
def _gaps(table, pairs, lubrication, interaction_range):
    """Gap (P,) of every pair, the pairs that exert a force (P,) int32, each chunk's at the
    start of its range (see :func:`_gaps_chunk`), and per chunk the counts of
    :func:`_gaps_chunk`."""
    count = pairs.shape[0]
    chunks = (count + _CHUNK - 1) // _CHUNK
    gap = np.empty(count)
    st = np.empty((count, 2))
    acting = np.empty(count, dtype=np.int32)
    active = np.zeros(chunks, dtype=np.int64)
    touching = np.zeros(chunks, dtype=np.int64)
    invalid = np.zeros(chunks, dtype=np.int64)
    for chunk in prange(chunks):
        first = chunk * _CHUNK
        stop = min(count, first + _CHUNK)
        n_active, n_touching, n_invalid = _gaps_chunk(
            table, pairs, gap, st, acting, first, stop, lubrication, interaction_range
        )
        active[chunk] = n_active
        touching[chunk] = n_touching
        invalid[chunk] = n_invalid
    return gap, st, acting, active, touching, invalid


@njit(cache=True, inline="always")
def _normal(w, d1, d2):
    """Unit vector along w, else along d1 x d2, else any unit normal of d1."""
    norm = math.sqrt(_dot(w, w))
    if norm > 0.0:
        return (w[0] / norm, w[1] / norm, w[2] / norm)
    v = _cross(d1, d2)
    norm = math.sqrt(_dot(v, v))
    if norm <= _EPS * math.sqrt(_dot(d1, d1) * _dot(d2, d2)):
        ax, ay, az = abs(d1[0]), abs(d1[1]), abs(d1[2])
        if ax <= ay and ax <= az:
            v = (0.0, -d1[2], d1[1])
        elif ay <= az:
            v = (d1[2], 0.0, -d1[0])
        else:
            v = (-d1[1], d1[0], 0.0)
        norm = math.sqrt(_dot(v, v))
    if norm == 0.0:
        return (0.0, 0.0, 1.0)
    return (v[0] / norm, v[1] / norm, v[2] / norm)


@njit(cache=True, inline="always")
def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


@njit(cache=True, inline="always")
def _velocity(motion, i, s):
    """Velocity (3-tuple) of segment i at parameter s, linear between its nodes."""
    return (
        motion[i, 0] + s * motion[i, 3],
        motion[i, 1] + s * motion[i, 4],
        motion[i, 2] + s * motion[i, 5],
    )


@njit(cache=True)
def _acting_counts(pairs, gap, acting, chunk_start, segments):
    """Pairs that exert a force on each segment (S,), from the chunk lists of :func:`_gaps`."""
    counts = np.zeros(segments)
    for chunk in range(chunk_start.shape[0] - 1):
        first = chunk * _CHUNK
        for q in range(first, first + chunk_start[chunk + 1] - chunk_start[chunk]):
            p = first + acting[q]
            counts[pairs[p, 0]] += 1.0
            counts[pairs[p, 1]] += 1.0
    return counts


@njit(cache=True, inline="always")
def _lubrication_coefficient(table, motion, viscosity, i, j, g, gap_star0, d1, d2):
    """``eta A_c / G`` (N s/m) of the pair i, j at the gap g (5.25 - 5.41, module docstring)."""
    cross = _cross(d1, d2)
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    length = math.sqrt(min(a, e))
    sin_psi = math.sqrt(_dot(cross, cross) / (a * e))
    d_a = min(motion[i, 7], motion[j, 7])
    area = d_a * length if sin_psi * length <= d_a else d_a * d_a / sin_psi
    d_b = abs(table[i, 7]) + abs(table[j, 7])
    g_star = max(g / d_b, 0.0)
    sheared_gap = d_b * (g_star + gap_star0 * math.exp(-g_star / gap_star0))
    return 0.5 * (viscosity[i] + viscosity[j]) * area / sheared_gap


@njit(cache=True, inline="always")
def _pair_force(table, motion, viscosity, counts, st, p, i, j, g, law, dt):
    """``(s, t, f)``: closest-point parameters and the force (3-tuple, N) on segment i."""
    stiffness, friction, lubrication, gap_star0, interaction_range, velocity_scale = law
    s, t = st[p, 0], st[p, 1]  # closest points found by the gap pass
    p1 = (table[i, 0], table[i, 1], table[i, 2])
    d1 = (table[i, 3], table[i, 4], table[i, 5])
    p2 = (table[j, 0], table[j, 1], table[j, 2])
    d2 = (table[j, 3], table[j, 4], table[j, 5])
    w = _minus(_at(p1, d1, s), _at(p2, d2, t))
    n = _normal(w, d1, d2)
    dv = _minus(_velocity(motion, i, s), _velocity(motion, j, t))
    dvn = _dot(dv, n)
    dvt = (dv[0] - dvn * n[0], dv[1] - dvn * n[1], dv[2] - dvn * n[2])
    sliding = math.sqrt(_dot(dvt, dvt))
    mobility_sum = counts[i] * motion[i, 6] + counts[j] * motion[j, 6]
    normal = 0.0
    tangential = 0.0
    if g <= 0.0:
        normal = -min(stiffness, 1.0 / (dt * mobility_sum)) * g
        tangential = friction * normal / max(sliding, velocity_scale)
    if _lubricated(g, table, i, j, lubrication, interaction_range):
        tangential += _lubrication_coefficient(table, motion, viscosity, i, j, g, gap_star0, d1, d2)
    tangential = min(tangential, 0.5 / mobility_sum)
    f = (
        normal * n[0] - tangential * dvt[0],
        normal * n[1] - tangential * dvt[1],
        normal * n[2] - tangential * dvt[2],
    )
    return s, t, f


@njit(cache=True)
def _forces_chunk(
    table, motion, viscosity, counts, pairs, gap, st, acting, law, dt, first, acting_count,
    pair_force,
):  # fmt: skip
    """Forces on segment i (N, 3-vectors into ``pair_force[p]``) of the ``acting_count``
    pairs ``p = first + acting[first:]`` that exert one. Serial, so the helpers inline."""
    for q in range(first, first + acting_count):
        p = first + acting[q]
        i, j = pairs[p, 0], pairs[p, 1]
        _, _, f = _pair_force(table, motion, viscosity, counts, st, p, i, j, gap[p], law, dt)
        pair_force[p, 0] = f[0]
        pair_force[p, 1] = f[1]
        pair_force[p, 2] = f[2]


@njit(parallel=True, cache=True)
def _active_forces(table, motion, viscosity, counts, pairs, gap, st, acting, chunk_start, law, dt):
    """(P, 3) force on the first segment of every pair (zero for pairs without force),
    :func:`_forces_chunk` in parallel over the chunks of :func:`_gaps`."""
    pair_force = np.zeros((pairs.shape[0], 3))
    for chunk in prange(chunk_start.shape[0] - 1):
        first = chunk * _CHUNK
        _forces_chunk(
            table, motion, viscosity, counts, pairs, gap, st, acting, law, dt, first,
            chunk_start[chunk + 1] - chunk_start[chunk], pair_force,
        )  # fmt: skip
    return pair_force


@njit(cache=True)
def _scatter(node_count, segments, start, pairs, gap, st, pair_force):
    """Node forces (N, 3) and touching partners per segment (S,) from the pair forces,
    split with the closest-point parameters; serial, so race free and independent of the
    thread count."""
    out = np.zeros((node_count, 3))
    contacts = np.zeros(segments, dtype=np.int32)
    for p in range(pairs.shape[0]):
        touching = gap[p] <= 0.0  # False for NaN gaps
        idle = (pair_force[p, 0] == 0.0) & (pair_force[p, 1] == 0.0) & (pair_force[p, 2] == 0.0)
        if idle and not touching:
            continue
        i, j = pairs[p, 0], pairs[p, 1]
        a, b = start[i], start[j]
        s, t = st[p, 0], st[p, 1]
        for k in range(3):
            f = pair_force[p, k]
            out[a, k] += (1.0 - s) * f
            out[a + 1, k] += s * f
            out[b, k] -= (1.0 - t) * f
            out[b + 1, k] -= t * f
        if touching:
            contacts[i] += 1
            contacts[j] += 1
    return out, contacts


@njit(cache=True)
def _closest_batch(p1, q1, p2, q2):
    count = p1.shape[0]
    s = np.empty(count)
    t = np.empty(count)
    distance = np.empty(count)
    for k in range(count):
        a1 = (p1[k, 0], p1[k, 1], p1[k, 2])
        a2 = (p2[k, 0], p2[k, 1], p2[k, 2])
        d1 = _minus((q1[k, 0], q1[k, 1], q1[k, 2]), a1)
        d2 = _minus((q2[k, 0], q2[k, 1], q2[k, 2]), a2)
        a = _dot(d1, d1)
        e = _dot(d2, d2)
        inv_a = 1.0 / a if a > 0.0 else 0.0
        inv_e = 1.0 / e if e > 0.0 else 0.0
        s[k], t[k] = _closest(a1, d1, inv_a, a2, d2, inv_e, False)
        w = _minus(_at(a1, d1, s[k]), _at(a2, d2, t[k]))
        distance[k] = math.sqrt(_dot(w, w))
    return s, t, distance


def closest_points(p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike) -> ClosestPoints:
    """Closest points of the segment pairs [p1, q1], [p2, q2] (5.44; Ericson 2005, 5.1.9).

    ``p1, q1, p2, q2`` (..., 3) end points in m, broadcast against each other. Returns
    ``s, t`` (...) in [0, 1] and the distance (...) in m; for parallel segments ``s`` is
    the start of the overlap (the kernel the contact forces use then takes its middle).
    """
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (p1, q1, p2, q2)))
    shape = validate.array_shape("segment end points", arrays[0], (..., 3)).shape
    flat = [np.ascontiguousarray(x.reshape(-1, 3)) for x in arrays]
    s, t, distance = _closest_batch(*flat)
    return ClosestPoints(s.reshape(shape[:-1]), t.reshape(shape[:-1]), distance.reshape(shape[:-1]))


class _PairPass(NamedTuple):
    """The validated inputs and the gap pass of :func:`contact_forces` and
    :func:`contact_couplings`."""

    nodes: NDArray[np.float64]
    start: NDArray[np.int64]
    pairs: NDArray[np.int64]
    viscosity: NDArray[np.float64]
    table: NDArray[np.float64]
    motion: NDArray[np.float64]
    gap: NDArray[np.float64]
    st: NDArray[np.float64]
    acting: NDArray[np.int32]
    chunk_start: NDArray[np.int64]
    touching: NDArray[np.int64]
    parameters: tuple
    dt: float


def _pair_pass(
    nodes, velocities, segment_start, segment_bundle, width, thickness, viscosity, mobility,
    pairs, law, dt,
) -> _PairPass:  # fmt: skip
    """Validate the inputs of :func:`contact_forces` and find the gaps and closest points
    of all pairs and the pairs that act."""
    nodes = validate.finite_array("nodes", nodes, ("N", 3), "m")
    velocities = validate.finite_array("velocities", velocities, nodes.shape, "m/s")
    start = validate.integer_array(
        "segment_start", segment_start, ("S",), lower=0, upper=len(nodes) - 2
    )
    segments = len(start)
    bundle = validate.integer_array("segment_bundle", segment_bundle, (segments,))
    per_segment = {}
    for name, value, check, unit in (
        ("width", width, validate.positive, "m"),
        ("thickness", thickness, validate.positive, "m"),
        ("viscosity", viscosity, validate.non_negative, "Pa s"),
        ("mobility", mobility, validate.positive, "m/(N s)"),
    ):
        per_segment[name] = check(name, validate.array_shape(name, value, (segments,)), unit)
    width, thickness = per_segment["width"], per_segment["thickness"]
    viscosity, mobility = per_segment["viscosity"], per_segment["mobility"]
    pairs = validate.integer_array("pairs", pairs, ("P", 2))
    if not isinstance(law, ContactLaw):
        raise TypeError(f"law must be a ContactLaw, got {type(law).__name__}")
    dt = validate.positive("contact_forces.dt", dt, "s")
    parameters = (
        law.stiffness,
        law.friction,
        law.lubrication,
        law.gap_star0,
        law.interaction_range,
        law.velocity_scale,
    )
    with batch_threads(len(pairs)):
        table, motion = _segment_tables(
            nodes, velocities, start, bundle, width, thickness, mobility
        )
        gap, st, acting, active, touching, invalid = _gaps(
            table, pairs, law.lubrication, law.interaction_range
        )
        if invalid.sum():
            wrong = (pairs.min(axis=1) < 0) | (pairs.max(axis=1) >= segments)
            row = int(np.flatnonzero(wrong | (pairs[:, 0] == pairs[:, 1]))[0])
            raise validate.error(
                f"pairs[{row}]",
                pairs[row],
                "not two different segments",
                f"two different integers in [0, {segments - 1}]",
            )
        chunk_start = np.zeros(len(active) + 1, dtype=np.int64)
        np.cumsum(active, out=chunk_start[1:])
    return _PairPass(
        nodes, start, pairs, viscosity, table, motion, gap, st, acting, chunk_start, touching,
        parameters, float(dt),
    )  # fmt: skip


def contact_forces(
    nodes: ArrayLike,
    velocities: ArrayLike,
    segment_start: ArrayLike,
    segment_bundle: ArrayLike,
    width: ArrayLike,
    thickness: ArrayLike,
    viscosity: ArrayLike,
    mobility: ArrayLike,
    pairs: ArrayLike,
    law: ContactLaw,
    dt: float,
) -> ContactResult:
    """Contact forces of the candidate pairs (thesis 5.23 - 5.41, see the module docstring).

    Parameters
    ----------
    nodes, velocities : (N, 3) node positions (m) and velocities (m/s).
    segment_start : (S,) first node of each segment (its second node is the next one).
    segment_bundle : (S,) bundle of each segment (segments of a bundle are consecutive).
    width, thickness : (S,) cross-section width d_a and thickness d_b (m, > 0).
    viscosity : (S,) paste viscosity at each segment (Pa s, >= 0).
    mobility : (S,) segment mobility (m/(N s), > 0): velocity per force of the overdamped
        step, used by the stability caps.
    pairs : (P, 2) candidate segment pairs, e.g. from
        :class:`~smcsim.bundles.neighbours.SegmentNeighbours`.
    law : the contact parameters.
    dt : time step (s, > 0).

    Returns
    -------
    ContactResult with the node forces (N, 3), the counts and the gap (P,) of every pair.
    """
    pass_ = _pair_pass(
        nodes, velocities, segment_start, segment_bundle, width, thickness, viscosity,
        mobility, pairs, law, dt,
    )  # fmt: skip
    with batch_threads(len(pass_.pairs)):
        counts = _acting_counts(
            pass_.pairs, pass_.gap, pass_.acting, pass_.chunk_start, len(pass_.start)
        )
        pair_force = _active_forces(
            pass_.table, pass_.motion, pass_.viscosity, counts, pass_.pairs, pass_.gap,
            pass_.st, pass_.acting, pass_.chunk_start, pass_.parameters, pass_.dt,
        )  # fmt: skip
    nodes, start, pairs, gap, st = pass_.nodes, pass_.start, pass_.pairs, pass_.gap, pass_.st
    segments, chunk_start, touching = len(start), pass_.chunk_start, pass_.touching
    forces, contacts = _scatter(len(nodes), segments, start, pairs, gap, st, pair_force)
    return ContactResult(
        forces=forces,
        pair_count=int(chunk_start[-1]),
        contacts_per_segment=contacts,
        touching_pairs=int(touching.sum()),
        gap=gap,
    )


@njit(cache=True, inline="always")
def _pair_terms(table, motion, viscosity, st, p, i, j, g, law, dt):
    """``(n, c_t, c_n, f_n)`` of pair p for the implicit scheme (:func:`contact_couplings`):
    unit normal (3-tuple), tangential coefficient (N s/m: lubrication plus the linearised
    Coulomb friction), normal coefficient ``K_c dt`` (N s/m) and the normal force at the
    step's start ``-K_c g`` (N) on segment i, all without the explicit scheme's caps."""
    stiffness, friction, lubrication, gap_star0, interaction_range, velocity_scale = law
    s, t = st[p, 0], st[p, 1]
    p1 = (table[i, 0], table[i, 1], table[i, 2])
    d1 = (table[i, 3], table[i, 4], table[i, 5])
    p2 = (table[j, 0], table[j, 1], table[j, 2])
    d2 = (table[j, 3], table[j, 4], table[j, 5])
    n = _normal(_minus(_at(p1, d1, s), _at(p2, d2, t)), d1, d2)
    dv = _minus(_velocity(motion, i, s), _velocity(motion, j, t))
    dvn = _dot(dv, n)
    dvt = (dv[0] - dvn * n[0], dv[1] - dvn * n[1], dv[2] - dvn * n[2])
    sliding = math.sqrt(_dot(dvt, dvt))
    normal = 0.0
    c_n = 0.0
    c_t = 0.0
    if g <= 0.0:
        normal = -stiffness * g
        c_n = stiffness * dt
        c_t = friction * normal / max(sliding, velocity_scale)
    if _lubricated(g, table, i, j, lubrication, interaction_range):
        c_t += _lubrication_coefficient(table, motion, viscosity, i, j, g, gap_star0, d1, d2)
    return n, c_t, c_n, normal


@njit(parallel=True, cache=True)
def _coupling_terms(table, motion, viscosity, start, pairs, gap, st, acting, chunk_start, law, dt):
    """Per acting pair (in the order of the chunk lists of :func:`_gaps`): its four nodes
    (Q, 4), their weights (Q, 4), the unit normal (Q, 3), the tangential and normal
    coefficients (Q,) and the normal force at the step's start (Q,)."""
    total = chunk_start[-1]
    nodes4 = np.empty((total, 4), dtype=np.int64)
    weights = np.empty((total, 4))
    normal = np.empty((total, 3))
    c_t = np.empty(total)
    c_n = np.empty(total)
    f_n = np.empty(total)
    for chunk in prange(chunk_start.shape[0] - 1):
        first = chunk * _CHUNK
        for q in range(chunk_start[chunk + 1] - chunk_start[chunk]):
            p = first + acting[first + q]
            out = chunk_start[chunk] + q
            i, j = pairs[p, 0], pairs[p, 1]
            n, ct, cn, fn = _pair_terms(table, motion, viscosity, st, p, i, j, gap[p], law, dt)
            s, t = st[p, 0], st[p, 1]
            nodes4[out, 0] = start[i]
            nodes4[out, 1] = start[i] + 1
            nodes4[out, 2] = start[j]
            nodes4[out, 3] = start[j] + 1
            weights[out, 0] = 1.0 - s
            weights[out, 1] = s
            weights[out, 2] = -(1.0 - t)
            weights[out, 3] = -t
            for k in range(3):
                normal[out, k] = n[k]
            c_t[out] = ct
            c_n[out] = cn
            f_n[out] = fn
    return nodes4, weights, normal, c_t, c_n, f_n


@njit(cache=True)
def _coupling_apply(nodes4, weights, normal, c_t, c_n, x, scale_explicit, f_n):
    """``L x`` (N, 3): per pair ``w_k B dv`` on its node k, ``dv = sum_l w_l x_l``,
    ``B = c_t (I - n n) + c_n n n``; plus ``scale_explicit`` times the explicit normal forces
    ``w_k f_n n``. Serial (race free, the same for any thread count)."""
    out = np.zeros_like(x)
    for q in range(nodes4.shape[0]):
        dv0 = 0.0
        dv1 = 0.0
        dv2 = 0.0
        for l in range(4):
            w = weights[q, l]
            m = nodes4[q, l]
            dv0 += w * x[m, 0]
            dv1 += w * x[m, 1]
            dv2 += w * x[m, 2]
        n0, n1, n2 = normal[q, 0], normal[q, 1], normal[q, 2]
        dvn = dv0 * n0 + dv1 * n1 + dv2 * n2
        ct = c_t[q]
        along = (c_n[q] - ct) * dvn - scale_explicit * f_n[q]
        b0 = ct * dv0 + along * n0
        b1 = ct * dv1 + along * n1
        b2 = ct * dv2 + along * n2
        for k in range(4):
            w = weights[q, k]
            m = nodes4[q, k]
            out[m, 0] += w * b0
            out[m, 1] += w * b1
            out[m, 2] += w * b2
    return out


@njit(cache=True)
def _coupling_blocks(nodes4, weights, normal, c_t, c_n, node_count):
    """The node-diagonal 3 x 3 blocks (N, 3, 3) of ``L``."""
    out = np.zeros((node_count, 3, 3))
    for q in range(nodes4.shape[0]):
        for k in range(4):
            for l in range(4):
                if nodes4[q, k] != nodes4[q, l]:
                    continue
                ww = weights[q, k] * weights[q, l]
                m = nodes4[q, k]
                for a in range(3):
                    for b in range(3):
                        nn = normal[q, a] * normal[q, b]
                        value = c_n[q] * nn - c_t[q] * nn + (c_t[q] if a == b else 0.0)
                        out[m, a, b] += ww * value
    return out


@dataclass(frozen=True)
class ContactCoupling:
    """The contacts of one step in the implicit scheme (:func:`contact_couplings`): the
    contact forces on the nodes are ``forces - L v`` for the node velocities v of the step.

    ``L = sum_q (w_q w_q^T) (x) B_q`` (3N x 3N, symmetric positive semi-definite), per
    acting pair q its four nodes ``nodes`` (Q, 4) with weights ``w = (1 - s, s, -(1 - t),
    -t)`` (Q, 4) and ``B_q = c_t (I - n n) + c_n n n`` (``normal`` n (Q, 3), ``tangential``
    c_t, ``normal_coefficient`` c_n (Q,) N s/m); ``forces`` (N, 3) N are the normal penalty
    forces at the step's start. The counts are those of :class:`ContactResult`."""

    nodes: NDArray[np.int64]
    weights: NDArray[np.float64]
    normal: NDArray[np.float64]
    tangential: NDArray[np.float64]
    normal_coefficient: NDArray[np.float64]
    normal_force: NDArray[np.float64]
    forces: NDArray[np.float64]
    node_count: int
    pair_count: int
    contacts_per_segment: NDArray[np.int32]
    touching_pairs: int
    gap: NDArray[np.float64]

    def _apply(self, x, scale_explicit: float) -> NDArray[np.float64]:
        x = np.ascontiguousarray(x, dtype=float)
        if x.shape != (self.node_count, 3):
            raise ValueError(f"x must have shape ({self.node_count}, 3), got {x.shape}")
        return _coupling_apply(
            self.nodes, self.weights, self.normal, self.tangential, self.normal_coefficient,
            x, scale_explicit, self.normal_force,
        )  # fmt: skip

    def apply(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``L x`` (N, 3) N for node velocities ``x`` (N, 3) m/s."""
        return self._apply(x, 0.0)

    def contact_forces(self, velocities: NDArray[np.float64]) -> NDArray[np.float64]:
        """The contact forces (N, 3) N on the nodes at the step's node ``velocities`` (N, 3)
        m/s: ``forces - L v``."""
        return -self._apply(velocities, 1.0)

    def node_blocks(self) -> NDArray[np.float64]:
        """The node-diagonal 3 x 3 blocks (N, 3, 3) N s/m of ``L``."""
        return _coupling_blocks(
            self.nodes, self.weights, self.normal, self.tangential, self.normal_coefficient,
            self.node_count,
        )  # fmt: skip

    def matrix(self):
        """``L`` as a scipy CSR matrix (3N, 3N), unknowns ordered node by node (x, y, z)."""
        from scipy import sparse

        w = self.weights
        n = self.normal
        eye = np.eye(3)
        nn = n[:, :, None] * n[:, None, :]
        block = (self.tangential[:, None, None] * (eye - nn)
                 + self.normal_coefficient[:, None, None] * nn)  # fmt: skip
        # (Q, 4, 4, 3, 3) entries w_k w_l B
        values = w[:, :, None, None, None] * w[:, None, :, None, None] * block[:, None, None]
        rows = 3 * self.nodes[:, :, None, None, None] + np.arange(3)[:, None]
        cols = 3 * self.nodes[:, None, :, None, None] + np.arange(3)[None, :]
        rows, cols = np.broadcast_arrays(rows, cols)
        size = 3 * self.node_count
        return sparse.csr_matrix((values.ravel(), (rows.ravel(), cols.ravel())), shape=(size, size))

    def dissipation(self, velocities: NDArray[np.float64]) -> float:
        """``v . L v`` (W): the power the implicit contact forces take from the bundles."""
        v = np.asarray(velocities, dtype=float)
        return float(np.sum(v * self.apply(v)))


def contact_couplings(
    nodes: ArrayLike,
    velocities: ArrayLike,
    segment_start: ArrayLike,
    segment_bundle: ArrayLike,
    width: ArrayLike,
    thickness: ArrayLike,
    viscosity: ArrayLike,
    pairs: ArrayLike,
    law: ContactLaw,
    dt: float,
) -> ContactCoupling:
    """The contacts of the candidate pairs in the implicit scheme [smcsim choice]: the
    tangential forces (lubrication 5.25 - 5.41 and Coulomb friction 5.24) and the normal
    penalty (5.23) act on the node velocities of the step itself, so the bundles' system
    becomes ``(D + K + L) v = D u + F`` (:mod:`smcsim.bundles.system`) and needs no cap.

    - lubrication: ``-eta A_c dv_t / G`` with the step's sliding ``dv_t`` (no cap);
    - Coulomb friction linearised about the last step's sliding speed ``|dv_t^0|``:
      ``-mu f_n dv_t / max(|dv_t^0|, v_s)`` (at a steady sliding speed exactly 5.24, and a
      sticking pair stays stuck instead of flipping its sign every step);
    - normal penalty at the end of the step, linearised (backward Euler):
      ``f_n = -K_c (g + dt n . dv) n`` with ``K_c`` the law's stiffness (no cap).

    Arguments as :func:`contact_forces` without the mobility (the caps are gone);
    ``velocities`` (N, 3) m/s are the last step's. Returns the
    :class:`ContactCoupling`."""
    ones = np.ones(np.shape(segment_start)[0] if np.ndim(segment_start) else 0)
    pass_ = _pair_pass(
        nodes, velocities, segment_start, segment_bundle, width, thickness, viscosity, ones,
        pairs, law, dt,
    )  # fmt: skip
    with batch_threads(len(pass_.pairs)):
        nodes4, weights, normal, c_t, c_n, f_n = _coupling_terms(
            pass_.table, pass_.motion, pass_.viscosity, pass_.start, pass_.pairs, pass_.gap,
            pass_.st, pass_.acting, pass_.chunk_start, pass_.parameters, pass_.dt,
        )  # fmt: skip
    node_count = len(pass_.nodes)
    coupling = ContactCoupling(
        nodes4, weights, normal, c_t, c_n, f_n, np.zeros((node_count, 3)), node_count,
        int(pass_.chunk_start[-1]), np.zeros(len(pass_.start), dtype=np.int32),
        int(pass_.touching.sum()), pass_.gap,
    )  # fmt: skip
    forces = -_coupling_apply(nodes4, weights, normal, c_t, c_n,
                              np.zeros((node_count, 3)), 1.0, f_n)  # fmt: skip
    touching = pass_.gap <= 0.0
    contacts = np.zeros(len(pass_.start), dtype=np.int32)
    np.add.at(contacts, pass_.pairs[touching, 0], 1)
    np.add.at(contacts, pass_.pairs[touching, 1], 1)
    return replace(coupling, forces=forces, contacts_per_segment=contacts)
