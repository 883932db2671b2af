"""Bundle-matrix interaction: drag of cylinder segments and the grid coupling (thesis 5.3).

Hydrodynamic force on segment ``j`` (5.18): ``f_j = 6 pi R eta [k_d dv_j + k_l |dv_j| q_j]``
with the angle ``phi_j`` between the relative velocity ``dv_j`` and the direction ``p_j``.
[smcsim choice] The thesis's fit of ``k_d, k_l`` (5.13, 5.14) is lost; smcsim writes the
law as an anisotropic resistance ``f_j = 6 pi R eta K_j . dv_j``,
``K_j = k_par p p + k_perp (I - p p)``, which is the same as
``k_d = k_par cos^2 phi + k_perp sin^2 phi``, ``k_l = (k_perp - k_par) sin phi cos phi``
with ``q`` pointing away from ``p`` (for ``k_perp > k_par`` the lift pushes the segment
sideways, away from its axis). ``k_par(rp), k_perp(rp)`` are pluggable
(:data:`RESISTANCE_LAWS`); the default is the cylinder translational friction of Tirado,
Martinez & Garcia de la Torre (1984). ``R`` is half the equivalent diameter,
``rp = l / (2 R)``; ``rp`` below 1 is taken as 1 (a segment shorter than thick is a
sphere-like body, ``k = 1``).

[smcsim choice] Each segment's resistance is lumped onto its two end nodes, half each, and
each node meets the fluid velocity sampled at its own position: the node drag is
``F_n = D_n (u_n - v_n)``, ``D_n = sum_{s at n} C_s / 2``, ``C_s = 6 pi R_s eta_n K_s``.
A segment's total force is then (5.18) with ``dv`` the mean of its nodes' relative
velocities; a rigid chain in a linear flow rotates affinely (Jeffery with ``re -> inf``),
and no unresisted zig-zag mode exists (drag lumped at segment centres has one).

Grid coupling (5.16, 5.17, 5.21): the fluid velocity at a point ``x_j`` is the Gaussian
average over the cells ``i`` with fill > 1/2 whose centres lie within ``l`` of it,
``u_j = sum_i w_ij v_i / W_j``, ``w_ij = exp(-9/2 |x_i - x_j|^2 / l^2)``,
``W_j = sum_i w_ij``. [smcsim choice] Along an axis whose cell size exceeds ``l`` the
kernel length is that cell size (``r^2 / l^2`` becomes ``sum_a (dx_a / l_a)^2`` with
``l_a = max(l, spacing_a)``), so a point inside an active cell always sees it, also on
grids one cell across; for cells smaller than ``l`` this is the thesis's kernel. A bundle
force ``F_j`` returns to the fluid as the body force
``f_hat_i = -(1/V_i) sum_j (w_ij / W_j) F_j`` (N/m^3), so that
``sum_i V_i f_hat_i = -sum_j F_j`` exactly. SI units throughout.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from smcsim._parallel import batch_threads
from smcsim._registry import Registry
from smcsim.core import validate

__all__ = [
    "RESISTANCE_LAWS",
    "ResistanceLaw",
    "drag_coefficients",
    "drag_products",
    "grid_sample",
    "grid_spread",
    "node_drag_matrices",
    "perpendicular_resistance",
    "resistance_law",
]


@dataclass(frozen=True)
class ResistanceLaw:
    """``k_par(rp)`` and ``k_perp(rp)``: dimensionless translational resistances of a
    cylinder of aspect ratio ``rp`` moving along and across its axis, relative to the
    Stokes drag ``6 pi R eta`` of a sphere of its radius."""

    name: str
    parallel: Callable[[np.ndarray], np.ndarray]
    perpendicular: Callable[[np.ndarray], np.ndarray]

    @classmethod
    def from_coefficients(
        cls,
        name: str,
        drag: Callable[[np.ndarray, np.ndarray], np.ndarray],
        lift: Callable[[np.ndarray, np.ndarray], np.ndarray],
        *,
        tolerance: float = 1e-3,
    ) -> ResistanceLaw:
        """A law given as ``k_d(rp, phi)`` and ``k_l(rp, phi)`` of (5.18), e.g. a fit to
        Stokes-flow simulations of cylinder segments: ``k_par = k_d(rp, 0)``,
        ``k_perp = k_d(rp, pi/2)``. The implicit chain solve needs a drag linear in the
        relative velocity, which holds for the anisotropic form only, so the law must
        match ``k_d = k_par cos^2 + k_perp sin^2``, ``k_l = (k_perp - k_par) sin cos`` to
        ``tolerance`` (relative to k_perp) at rp in [1, 50], phi in [0, pi/2]; otherwise
        ``ValueError`` says where it does not."""
        rp = np.geomspace(1.0, 50.0, 12)[:, None]
        phi = np.linspace(0.0, 0.5 * np.pi, 13)[None, :]
        k_par = np.asarray(drag(rp, np.zeros_like(phi)), dtype=float)
        k_perp = np.asarray(drag(rp, np.full_like(phi, 0.5 * np.pi)), dtype=float)
        c, s = np.cos(phi), np.sin(phi)
        scale = np.abs(k_perp)
        drag_error = np.abs(drag(rp, phi) - (k_par * c**2 + k_perp * s**2)) / scale
        lift_error = np.abs(lift(rp, phi) - (k_perp - k_par) * s * c) / scale
        worst = np.maximum(drag_error, lift_error)
        if not np.all(worst <= tolerance):
            i, j = np.unravel_index(np.argmax(worst), worst.shape)
            raise ValueError(
                f"resistance law {name!r} is not of the anisotropic form K = k_par pp + "
                f"k_perp (I - pp) (error {float(worst[i, j]):.3g} > tolerance {tolerance:g} at "
                f"rp = {float(rp[i, 0]):.3g}, phi = {float(np.degrees(phi[0, j])):.3g} deg); "
                "the implicit chain solve needs a drag linear in the relative velocity"
            )
        return cls(
            name,
            lambda p: np.asarray(drag(p, np.zeros_like(p)), dtype=float),
            lambda p: np.asarray(drag(p, np.full_like(p, 0.5 * np.pi)), dtype=float),
        )


RESISTANCE_LAWS: Registry[ResistanceLaw] = Registry("resistance law")


def _tirado_parallel(p):
    g = -0.207 + 0.980 / p - 0.133 / p**2
    return 2.0 * p / (3.0 * (np.log(p) + g))


def _tirado_perpendicular(p):
    g = 0.839 + 0.185 / p + 0.233 / p**2
    return 4.0 * p / (3.0 * (np.log(p) + g))


RESISTANCE_LAWS.add("tirado", ResistanceLaw("tirado", _tirado_parallel, _tirado_perpendicular))


def _slender_parallel(p):
    return 2.0 * p / (3.0 * (np.log(2.0 * p) - 0.5))


def _slender_perpendicular(p):
    return 4.0 * p / (3.0 * (np.log(2.0 * p) + 0.5))


RESISTANCE_LAWS.add(
    "slender_body", ResistanceLaw("slender_body", _slender_parallel, _slender_perpendicular)
)


def resistance_law(name: str) -> ResistanceLaw:
    """The registered law ``name``.

    ``tirado`` (the default): the translational friction of a cylinder of length l and
    radius R computed by Tirado, Martinez & Garcia de la Torre (J. Chem. Phys. 81 (1984)
    2047) for ``2 <= rp <= 30``, ``f_par = 2 pi eta l / (ln rp + g_par)``,
    ``f_perp = 4 pi eta l / (ln rp + g_perp)`` with ``g_par = -0.207 + 0.980/rp -
    0.133/rp^2``, ``g_perp = 0.839 + 0.185/rp + 0.233/rp^2``, so ``k = f / (6 pi eta R)``:
    ``k_par = 2 rp / (3 (ln rp + g_par))``, ``k_perp = 4 rp / (3 (ln rp + g_perp))``.

    ``slender_body``: the slender-body limit (Batchelor 1970) for a prolate spheroid of
    length l and equatorial radius R, ``k_par = 2 rp / (3 (ln 2 rp - 1/2))``,
    ``k_perp = 4 rp / (3 (ln 2 rp + 1/2))``, to which the exact spheroid resistance tends
    for ``rp >> 1``. A spheroid is thinner than the cylinder of the same l and R: at
    rp = 30 its k_par and k_perp are 10 % and 8 % below Tirado's."""
    return RESISTANCE_LAWS[name]


def _aspect(rp) -> np.ndarray:
    return np.maximum(np.asarray(rp, dtype=float), 1.0)


def drag_coefficients(law: ResistanceLaw, rp, phi) -> tuple[np.ndarray, np.ndarray]:
    """``k_d(rp, phi)`` and ``k_l(rp, phi)`` of (5.18) for the anisotropic resistance:
    ``k_d = k_par cos^2 phi + k_perp sin^2 phi``, ``k_l = (k_perp - k_par) sin phi cos phi``
    (``phi`` in rad between the relative velocity and the segment axis, in [0, pi/2]).
    With these, ``K . dv = k_d dv + k_l |dv| q`` where ``q`` is the unit normal to ``dv`` in
    the plane of ``p`` and ``dv`` pointing away from ``p``."""
    p = _aspect(rp)
    k_par, k_perp = law.parallel(p), law.perpendicular(p)
    c, s = np.cos(phi), np.sin(phi)
    return k_par * c**2 + k_perp * s**2, (k_perp - k_par) * s * c


@numba.njit(parallel=True, cache=True)
def _add_segment_drag(drag, segment_start, directions, radius, k_par, k_perp, viscosity, side):
    # the first (side 0) and the second (side 1) nodes of distinct segments are distinct,
    # so each pass writes every node at most once
    for s in numba.prange(segment_start.size):
        node = segment_start[s] + side
        p = directions[s]
        scale = 3.0 * np.pi * radius[s] * viscosity[node]
        for a in range(3):
            for b in range(3):
                pp = p[a] * p[b]
                identity = 1.0 if a == b else 0.0
                drag[node, a, b] += scale * (k_par[s] * pp + k_perp[s] * (identity - pp))


def _resistances(law: ResistanceLaw, lengths, radius) -> tuple[np.ndarray, np.ndarray]:
    """``k_par, k_perp`` (S,) of segments of ``lengths`` and ``radius`` (m)."""
    rp = _aspect(np.asarray(lengths, dtype=float) / (2.0 * np.asarray(radius, dtype=float)))
    return (
        np.ascontiguousarray(law.parallel(rp), dtype=float),
        np.ascontiguousarray(law.perpendicular(rp), dtype=float),
    )


def _bundle_resistances(law: ResistanceLaw, lengths, radius, bundle_length):
    """``k_par, k_perp`` (S,) of segments of ``lengths`` (m): of their own aspect ratio, or
    (``bundle_length`` (S,) m given) their share of their bundle's."""
    if bundle_length is None:
        return _resistances(law, lengths, radius)
    k_par, k_perp = _resistances(law, bundle_length, radius)
    share = np.asarray(lengths, dtype=float) / np.asarray(bundle_length, dtype=float)
    return k_par * share, k_perp * share


def perpendicular_resistance(
    law: ResistanceLaw, lengths, radius, bundle_length=None
) -> NDArray[np.float64]:
    """``6 pi R k_perp(rp)`` (m) per segment: its drag across its axis per unit viscosity
    and relative speed, ``rp = l / (2 R)`` (or its share of its bundle's,
    :func:`node_drag_matrices`)."""
    k_perp = _bundle_resistances(law, lengths, radius, bundle_length)[1]
    return 6.0 * np.pi * np.asarray(radius, dtype=float) * k_perp


def node_drag_matrices(
    segment_start: NDArray[np.int64],
    directions: NDArray[np.float64],
    lengths: NDArray[np.float64],
    radius: NDArray[np.float64],
    viscosity: NDArray[np.float64],
    node_count: int,
    law: ResistanceLaw,
    bundle_length: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Node drag matrices ``D_n = sum_{s at n} 3 pi R_s eta_n K_s`` (N s/m), (N, 3, 3), and
    the segment perpendicular resistance ``6 pi R_s k_perp`` (m) per unit viscosity, (S,).

    Args:
        segment_start: (S,) first node of each segment.
        directions: (S, 3) unit segment directions.
        lengths: (S,) segment lengths (m), for ``rp = l / (2 R)``.
        radius: (S,) segment radius ``R`` (m).
        viscosity: (N,) paste viscosity at the nodes (Pa s).
        node_count: N.
        law: the resistance law.
        bundle_length: (S,) length (m) of the bundle each segment belongs to, or None.
            [smcsim choice, ``drag_aspect = "bundle"``] With it a segment takes its share
            ``l / L`` of the resistance of the whole bundle, ``k(L / 2R) l / L``, instead of
            that of a cylinder of its own length, ``k(l / 2R)``: the resistance per length
            of a slender body falls with the logarithm of its whole aspect ratio (the
            segments of one bundle screen each other), so a chain of independent
            segments resists more than the bundle (Tirado: 1.93 times along the axis and
            1.68 times across it for 10 segments of rp 12.5).
    """
    k_par, k_perp = _bundle_resistances(law, lengths, radius, bundle_length)
    drag = np.zeros((node_count, 3, 3))
    args = (segment_start, directions, radius, k_par, k_perp, np.ascontiguousarray(viscosity))
    with batch_threads(len(segment_start)):
        _add_segment_drag(drag, *args, 0)
        _add_segment_drag(drag, *args, 1)
    return drag, 6.0 * np.pi * radius * k_perp


@numba.njit(cache=True)
def _index_range(x, radius, origin, spacing, count):
    low = int(np.ceil((x - radius - origin) / spacing - 0.5))
    high = int(np.floor((x + radius - origin) / spacing - 0.5))
    return max(low, 0), min(high, count - 1)


@numba.njit(cache=True, inline="always")
def _kernel_lengths(r, spacing):
    return max(r, spacing[0]), max(r, spacing[1]), max(r, spacing[2])


@numba.njit(parallel=True, cache=True)
def _grid_sample(points, radius, origin, spacing, active, values):
    n = points.shape[0]
    nx, ny, nz = active.shape
    components = values.shape[3]
    sampled = np.zeros((n, components))
    weight_sum = np.zeros(n)
    for j in numba.prange(n):
        lx, ly, lz = _kernel_lengths(radius[j], spacing)
        i0, i1 = _index_range(points[j, 0], lx, origin[0], spacing[0], nx)
        j0, j1 = _index_range(points[j, 1], ly, origin[1], spacing[1], ny)
        k0, k1 = _index_range(points[j, 2], lz, origin[2], spacing[2], nz)
        total = 0.0
        for i in range(i0, i1 + 1):
            dx = (origin[0] + (i + 0.5) * spacing[0] - points[j, 0]) / lx
            for jj in range(j0, j1 + 1):
                dy = (origin[1] + (jj + 0.5) * spacing[1] - points[j, 1]) / ly
                for k in range(k0, k1 + 1):
                    if not active[i, jj, k]:
                        continue
                    dz = (origin[2] + (k + 0.5) * spacing[2] - points[j, 2]) / lz
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 > 1.0:
                        continue
                    w = np.exp(-4.5 * d2)
                    total += w
                    for c in range(components):
                        sampled[j, c] += w * values[i, jj, k, c]
        weight_sum[j] = total
        if total > 0.0:
            for c in range(components):
                sampled[j, c] /= total
    return sampled, weight_sum


@numba.njit(cache=True)
def _grid_spread(points, radius, origin, spacing, active, forces, weight_sum, out):
    nx, ny, nz = active.shape
    volume = spacing[0] * spacing[1] * spacing[2]
    for j in range(points.shape[0]):
        if weight_sum[j] <= 0.0:
            continue
        lx, ly, lz = _kernel_lengths(radius[j], spacing)
        i0, i1 = _index_range(points[j, 0], lx, origin[0], spacing[0], nx)
        j0, j1 = _index_range(points[j, 1], ly, origin[1], spacing[1], ny)
        k0, k1 = _index_range(points[j, 2], lz, origin[2], spacing[2], nz)
        scale = -1.0 / (volume * weight_sum[j])
        for i in range(i0, i1 + 1):
            dx = (origin[0] + (i + 0.5) * spacing[0] - points[j, 0]) / lx
            for jj in range(j0, j1 + 1):
                dy = (origin[1] + (jj + 0.5) * spacing[1] - points[j, 1]) / ly
                for k in range(k0, k1 + 1):
                    if not active[i, jj, k]:
                        continue
                    dz = (origin[2] + (k + 0.5) * spacing[2] - points[j, 2]) / lz
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 > 1.0:
                        continue
                    w = scale * np.exp(-4.5 * d2)
                    for c in range(3):
                        out[i, jj, k, c] += w * forces[j, c]


def _grid_arguments(points, radius, origin, spacing, active):
    points = np.ascontiguousarray(validate.array_shape("points", points, ("n", 3)), dtype=float)
    radius = np.ascontiguousarray(np.broadcast_to(radius, (len(points),)), dtype=float)
    validate.in_range("radius", radius, lower=0.0, upper=np.inf, lower_closed=False, unit="m")
    active = validate.array_shape(
        "active", np.ascontiguousarray(active, dtype=np.bool_), ("nx", "ny", "nz")
    )
    return (
        points,
        radius,
        np.asarray(origin, dtype=float),
        np.asarray(spacing, dtype=float),
        active,
    )


def grid_sample(
    points: NDArray[np.float64],
    radius: NDArray[np.float64] | float,
    origin,
    spacing,
    active: NDArray[np.bool_],
    values: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gaussian neighbourhood average of cell values at points (5.16, 5.17).

    Args:
        points: (n, 3) sample points (m).
        radius: (n,) or scalar kernel length ``l`` (m): cells within ``l`` count, with
            weights ``exp(-9/2 r^2 / l^2)`` (per axis at least the cell size, see above).
        origin, spacing: the grid's lowest corner and cell size (m), 3 values each.
        active: (nx, ny, nz) cells that take part (fill > 1/2).
        values: (nx, ny, nz, c) cell-centred values (any unit).

    Returns:
        ``sampled`` (n, c) and the weight sums ``W`` (n,); a point with ``W = 0`` (no
        active cell within ``l``) samples 0.
    """
    points, radius, origin, spacing, active = _grid_arguments(
        points, radius, origin, spacing, active
    )
    values = validate.array_shape(
        "values", np.ascontiguousarray(values, dtype=float), (*active.shape, "c")
    )
    with batch_threads(len(points)):
        return _grid_sample(points, radius, origin, spacing, active, values)


def grid_spread(
    points: NDArray[np.float64],
    radius: NDArray[np.float64] | float,
    origin,
    spacing,
    active: NDArray[np.bool_],
    forces: NDArray[np.float64],
    weight_sum: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Body force on the cells from point forces on the bundles (5.21), N/m^3.

    ``f_hat_i = -(1/V_i) sum_j (w_ij / W_j) F_j`` with the weights of :func:`grid_sample`,
    so that ``sum_i V_i f_hat_i = -sum_j F_j`` for every point with ``W_j > 0``. Points
    with ``W_j = 0`` return nothing (their force is lost to the fluid; check ``W`` first).

    Args:
        points, radius, origin, spacing, active: as in :func:`grid_sample`.
        forces: (n, 3) forces of the fluid on the bundles at the points (N).
        weight_sum: (n,) the ``W`` of :func:`grid_sample` (computed when omitted).

    Returns:
        (nx, ny, nz, 3) body force density on the fluid (N/m^3).
    """
    points, radius, origin, spacing, active = _grid_arguments(
        points, radius, origin, spacing, active
    )
    forces = validate.array_shape("forces", np.ascontiguousarray(forces, dtype=float), points.shape)
    if weight_sum is None:
        ones = np.ones((*active.shape, 1))
        _, weight_sum = grid_sample(points, radius, origin, spacing, active, ones)
    out = np.zeros((*active.shape, 3))
    _grid_spread(points, radius, origin, spacing, active, forces, weight_sum, out)
    return out


@numba.njit(parallel=True, cache=True)
def _block_products(blocks, x):
    """``blocks[n] @ x[n]`` (N, 3) for (N, 3, 3) ``blocks`` and (N, 3) ``x``."""
    out = np.empty_like(x)
    for n in numba.prange(x.shape[0]):
        for a in range(3):
            out[n, a] = (
                blocks[n, a, 0] * x[n, 0] + blocks[n, a, 1] * x[n, 1] + blocks[n, a, 2] * x[n, 2]
            )
    return out


def drag_products(drag: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``D_n x_n`` (N, 3) N for node drag matrices ``drag`` (N, 3, 3) N s/m and node
    velocities ``x`` (N, 3) m/s: one kernel (a fixed summation order), so that the bundle
    stepper and the two-way coupled solve form the same products bit for bit."""
    x = np.ascontiguousarray(x, dtype=float)
    with batch_threads(len(x)):
        return _block_products(np.ascontiguousarray(drag, dtype=float), x)
