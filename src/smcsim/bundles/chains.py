"""Overdamped bundle chains: implicit truss axis and the length constraint (physics.md 5.5).

Without inertia every node is in force balance at every step,
``D_n (u_n - v_n) + F_truss,n + F_n = 0`` (drag of :mod:`smcsim.bundles.drag`, truss force,
contact and wall forces ``F_n``). A truss element ``s`` between nodes ``a, b`` (direction
``p_s`` from ``a`` to ``b``, length ``|x_b - x_a|``, rest length ``l0_s``) carries the axial
force ``T_s = E A / l0_s (|x_b - x_a| - l0_s)``, pulling ``a`` by ``+T_s p_s`` and ``b`` by
``-T_s p_s``. [smcsim choice] It is taken at the end of the step, linearised about the
current positions (backward Euler, unconditionally stable, ``x_new = x + dt v``):
``T_s(x_new) ~ T_s + k_s p_s . (v_b - v_a)``, ``k_s = dt E A / l0_s``. Each chain is one
block-tridiagonal system with 3 x 3 blocks,

    (D_a + sum k_s p_s p_s) v_a - k_s p_s p_s v_b = D_a u_a + F_a + sum (+-T_s p_s),

symmetric positive definite (the drag ``D_n`` is), solved by block elimination per chain,
chains in parallel. The step is limited by the flow, not by the truss stiffness.

:func:`enforce_lengths` optionally restores every segment to its rest length afterwards
(inextensible bundles): Gauss-Seidel sweeps along each chain, alternately forwards and
backwards, move both nodes of a segment along its axis by half its length error, until the
largest relative error is below a tolerance. Lengths in m, forces in N, velocities in m/s.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from smcsim._parallel import batch_threads
from smcsim.core import validate

__all__ = ["ChainFactors", "bending_forces", "enforce_lengths", "solve_chains"]


@numba.njit(cache=True, inline="always")
def _inverse3_into(m, out):
    """``out = m^-1`` for a (3, 3) ``m`` (cofactors)."""
    a, b, c = m[0, 0], m[0, 1], m[0, 2]
    d, e, f = m[1, 0], m[1, 1], m[1, 2]
    g, h, i = m[2, 0], m[2, 1], m[2, 2]
    co00 = e * i - f * h
    co01 = f * g - d * i
    co02 = d * h - e * g
    det = a * co00 + b * co01 + c * co02
    out[0, 0] = co00 / det
    out[1, 0] = co01 / det
    out[2, 0] = co02 / det
    out[0, 1] = (c * h - b * i) / det
    out[1, 1] = (a * i - c * g) / det
    out[2, 1] = (b * g - a * h) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 2] = (c * d - a * f) / det
    out[2, 2] = (a * e - b * d) / det


@numba.njit(cache=True, inline="always")
def _solve3_into(inverse, m, out, row):
    """``out[row] = inverse @ m`` for a (3, 3) ``inverse`` and a (3,) ``m``."""
    for a in range(3):
        out[row, a] = inverse[a, 0] * m[0] + inverse[a, 1] * m[1] + inverse[a, 2] * m[2]


@numba.njit(parallel=True, cache=True)
def _solve_chains(offsets, nodes, drag, rhs, rest_length, axial, dt, with_tension):
    count_all = nodes.shape[0]
    velocities = np.zeros_like(nodes)
    diag = drag.copy()
    right = rhs.copy()
    coupling = np.zeros(count_all)  # k_s of the segment from node n to n + 1
    direction = np.zeros((count_all, 3))
    factors = np.zeros((count_all, 3, 3))
    z = np.zeros((count_all, 3))
    bundles = offsets.size - 1
    for bundle in numba.prange(bundles):
        first = offsets[bundle]
        last = offsets[bundle + 1] - 1
        for n in range(first, last):
            segment = n - bundle
            e0 = nodes[n + 1, 0] - nodes[n, 0]
            e1 = nodes[n + 1, 1] - nodes[n, 1]
            e2 = nodes[n + 1, 2] - nodes[n, 2]
            length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            p = (e0 / length, e1 / length, e2 / length)
            modulus = axial[bundle] / rest_length[segment]
            tension = modulus * (length - rest_length[segment]) if with_tension else 0.0
            k = dt * modulus
            coupling[n] = k
            for a in range(3):
                direction[n, a] = p[a]
                right[n, a] += tension * p[a]
                right[n + 1, a] -= tension * p[a]
                for b in range(3):
                    kpp = k * p[a] * p[b]
                    diag[n, a, b] += kpp
                    diag[n + 1, a, b] += kpp
        # block elimination with U_n = -k_n p_n p_n (symmetric):
        # B'_n = B_n - U_{n-1} X_{n-1}, X_n = B'_n^-1 U_n, z_n = B'_n^-1 (r_n - U_{n-1} z_{n-1})
        block = np.empty((3, 3))
        inverse = np.empty((3, 3))
        r = np.empty(3)
        for n in range(first, last + 1):
            for a in range(3):
                r[a] = right[n, a]
                for b in range(3):
                    block[a, b] = diag[n, a, b]
            if n > first:
                k = coupling[n - 1]
                p = direction[n - 1]
                # U X = -k p (p^T X); U z = -k p (p . z)
                pz = p[0] * z[n - 1, 0] + p[1] * z[n - 1, 1] + p[2] * z[n - 1, 2]
                for b in range(3):
                    px = p[0] * factors[n - 1, 0, b] + p[1] * factors[n - 1, 1, b]
                    px += p[2] * factors[n - 1, 2, b]
                    for a in range(3):
                        block[a, b] += k * p[a] * px
                for a in range(3):
                    r[a] += k * p[a] * pz
            _inverse3_into(block, inverse)
            _solve3_into(inverse, r, z, n)
            if n < last:
                k = coupling[n]
                p = direction[n]
                # X_n = inverse @ (-k p p^T)
                for a in range(3):
                    ip = inverse[a, 0] * p[0] + inverse[a, 1] * p[1] + inverse[a, 2] * p[2]
                    for b in range(3):
                        factors[n, a, b] = -k * ip * p[b]
        for a in range(3):
            velocities[last, a] = z[last, a]
        for n in range(last - 1, first - 1, -1):
            for a in range(3):
                value = z[n, a]
                for b in range(3):
                    value -= factors[n, a, b] * velocities[n + 1, b]
                velocities[n, a] = value
    return velocities


def solve_chains(
    offsets: NDArray[np.int64],
    nodes: NDArray[np.float64],
    drag: NDArray[np.float64],
    rhs: NDArray[np.float64],
    rest_length: NDArray[np.float64],
    axial_stiffness: NDArray[np.float64],
    dt: float,
    *,
    tension: bool = True,
) -> NDArray[np.float64]:
    """Node velocities (N, 3) (m/s) of the force balance with the implicit truss.

    ``(D + K) v = rhs + T``: ``K`` the truss stiffness ``dt E A / l0 p p`` of the step,
    ``T`` the truss forces at the current lengths; ``tension=False`` leaves ``T`` out
    (the linear map ``rhs -> (D + K)^-1 rhs`` of the two-way coupling,
    :mod:`smcsim.coupling.two_way`).

    Args:
        offsets: (B + 1,) bundle node offsets.
        nodes: (N, 3) positions at the start of the step (m).
        drag: (N, 3, 3) node drag matrices ``D_n`` (N s/m), symmetric positive definite.
        rhs: (N, 3) ``D_n u_n + F_n``: drag towards the fluid velocity plus the other
            node forces (N).
        rest_length: (S,) segment rest lengths (m).
        axial_stiffness: (B,) ``E A`` of each bundle (N).
        dt: step (s, > 0).
    """
    validate.positive("dt", dt, "s")
    with batch_threads(len(nodes)):
        return _solve_chains(
            np.ascontiguousarray(offsets, dtype=np.int64),
            np.ascontiguousarray(nodes, dtype=float),
            np.ascontiguousarray(drag, dtype=float),
            np.ascontiguousarray(rhs, dtype=float),
            np.ascontiguousarray(rest_length, dtype=float),
            np.ascontiguousarray(axial_stiffness, dtype=float),
            float(dt),
            bool(tension),
        )


@numba.njit(parallel=True, cache=True)
def _factor_chains(offsets, nodes, drag, rest_length, axial, dt):
    """The block elimination of :func:`_solve_chains` without a right-hand side: per node
    the inverse of its reduced diagonal block, the factor ``X_n``, and the truss
    coupling ``k_n`` and direction ``p_n`` of the segment to the next node."""
    count_all = nodes.shape[0]
    diag = drag.copy()
    coupling = np.zeros(count_all)
    direction = np.zeros((count_all, 3))
    factors = np.zeros((count_all, 3, 3))
    inverses = np.zeros((count_all, 3, 3))
    bundles = offsets.size - 1
    for bundle in numba.prange(bundles):
        first = offsets[bundle]
        last = offsets[bundle + 1] - 1
        for n in range(first, last):
            segment = n - bundle
            e0 = nodes[n + 1, 0] - nodes[n, 0]
            e1 = nodes[n + 1, 1] - nodes[n, 1]
            e2 = nodes[n + 1, 2] - nodes[n, 2]
            length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            p = (e0 / length, e1 / length, e2 / length)
            modulus = axial[bundle] / rest_length[segment]
            k = dt * modulus
            coupling[n] = k
            for a in range(3):
                direction[n, a] = p[a]
                for b in range(3):
                    kpp = k * p[a] * p[b]
                    diag[n, a, b] += kpp
                    diag[n + 1, a, b] += kpp
        block = np.empty((3, 3))
        inverse = np.empty((3, 3))
        for n in range(first, last + 1):
            for a in range(3):
                for b in range(3):
                    block[a, b] = diag[n, a, b]
            if n > first:
                k = coupling[n - 1]
                p = direction[n - 1]
                for b in range(3):
                    px = p[0] * factors[n - 1, 0, b] + p[1] * factors[n - 1, 1, b]
                    px += p[2] * factors[n - 1, 2, b]
                    for a in range(3):
                        block[a, b] += k * p[a] * px
            _inverse3_into(block, inverse)
            for a in range(3):
                for b in range(3):
                    inverses[n, a, b] = inverse[a, b]
            if n < last:
                k = coupling[n]
                p = direction[n]
                for a in range(3):
                    ip = inverse[a, 0] * p[0] + inverse[a, 1] * p[1] + inverse[a, 2] * p[2]
                    for b in range(3):
                        factors[n, a, b] = -k * ip * p[b]
    return inverses, factors, coupling, direction


@numba.njit(parallel=True, cache=True)
def _solve_factored(offsets, inverses, factors, coupling, direction, rhs):
    """Forward and back substitution of :func:`_factor_chains`' elimination for ``rhs``."""
    velocities = np.zeros_like(rhs)
    z = np.zeros_like(rhs)
    bundles = offsets.size - 1
    for bundle in numba.prange(bundles):
        first = offsets[bundle]
        last = offsets[bundle + 1] - 1
        r = np.empty(3)
        for n in range(first, last + 1):
            for a in range(3):
                r[a] = rhs[n, a]
            if n > first:
                k = coupling[n - 1]
                p = direction[n - 1]
                pz = p[0] * z[n - 1, 0] + p[1] * z[n - 1, 1] + p[2] * z[n - 1, 2]
                for a in range(3):
                    r[a] += k * p[a] * pz
            _solve3_into(inverses[n], r, z, n)
        for a in range(3):
            velocities[last, a] = z[last, a]
        for n in range(last - 1, first - 1, -1):
            for a in range(3):
                value = z[n, a]
                for b in range(3):
                    value -= factors[n, a, b] * velocities[n + 1, b]
                velocities[n, a] = value
    return velocities


class ChainFactors:
    """The block elimination of the chains' linear system ``(D + K) v = rhs`` of one step
    (:func:`solve_chains` with ``tension=False``), done once and applied to many
    right-hand sides (the two-way coupling applies it in every Krylov product).

    Args: as :func:`solve_chains` (``offsets``, ``nodes``, ``drag``, ``rest_length``,
    ``axial_stiffness``, ``dt``)."""

    def __init__(self, offsets, nodes, drag, rest_length, axial_stiffness, dt: float) -> None:
        validate.positive("dt", dt, "s")
        self.offsets = np.ascontiguousarray(offsets, dtype=np.int64)
        with batch_threads(len(nodes)):
            self._parts = _factor_chains(
                self.offsets, np.ascontiguousarray(nodes, dtype=float),
                np.ascontiguousarray(drag, dtype=float),
                np.ascontiguousarray(rest_length, dtype=float),
                np.ascontiguousarray(axial_stiffness, dtype=float), float(dt),
            )  # fmt: skip

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(D + K)^-1 rhs`` (N, 3) m/s for ``rhs`` (N, 3) N."""
        rhs = np.ascontiguousarray(rhs, dtype=float)
        with batch_threads(len(rhs)):
            return _solve_factored(self.offsets, *self._parts, rhs)


@numba.njit(parallel=True, cache=True)
def _enforce_lengths(offsets, nodes, rest_length, tolerance, sweeps):
    bundles = offsets.size - 1
    worst = np.zeros(bundles)
    for bundle in numba.prange(bundles):
        first = offsets[bundle]
        count = offsets[bundle + 1] - first
        for sweep in range(sweeps):
            largest = 0.0
            for step in range(count - 1):
                m = step if sweep % 2 == 0 else count - 2 - step
                segment = first + m - bundle
                e = nodes[first + m + 1] - nodes[first + m]
                length = np.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
                error = (length - rest_length[segment]) / rest_length[segment]
                largest = max(largest, abs(error))
                shift = 0.5 * (length - rest_length[segment]) / length
                for a in range(3):
                    nodes[first + m, a] += shift * e[a]
                    nodes[first + m + 1, a] -= shift * e[a]
            worst[bundle] = largest
            if largest <= tolerance:
                break
    return worst


def enforce_lengths(
    offsets: NDArray[np.int64],
    nodes: NDArray[np.float64],
    rest_length: NDArray[np.float64],
    *,
    tolerance: float = 1e-9,
    sweeps: int = 400,
) -> float:
    """Move nodes in place so that every segment has its rest length (to ``tolerance``,
    relative); returns the largest relative length error found in the last sweep."""
    with batch_threads(len(nodes)):
        worst = _enforce_lengths(
            np.ascontiguousarray(offsets, dtype=np.int64),
            nodes,
            np.ascontiguousarray(rest_length, dtype=float),
            float(tolerance),
            int(sweeps),
        )
    return float(worst.max()) if worst.size else 0.0


@numba.njit(parallel=True, cache=True)
def _bending_forces(offsets, nodes, stiffness, rest_length):
    forces = np.zeros_like(nodes)
    energy = np.zeros(offsets.size - 1)
    for bundle in numba.prange(offsets.size - 1):
        first = offsets[bundle]
        last = offsets[bundle + 1] - 1
        total = 0.0
        for b in range(first + 1, last):
            a, c = b - 1, b + 1
            e1 = nodes[b] - nodes[a]
            e2 = nodes[c] - nodes[b]
            n1 = np.sqrt(e1[0] ** 2 + e1[1] ** 2 + e1[2] ** 2)
            n2 = np.sqrt(e2[0] ** 2 + e2[1] ** 2 + e2[2] ** 2)
            p1 = e1 / n1
            p2 = e2 / n2
            cos = p1[0] * p2[0] + p1[1] * p2[1] + p1[2] * p2[2]
            # k = E I / (2 l_mean): E_b = 2 k (1 - cos) -> E I theta^2 / (2 l_mean)
            segment = b - bundle  # the segment that starts at node b
            k = stiffness[bundle] / (rest_length[segment - 1] + rest_length[segment])
            total += 2.0 * k * (1.0 - cos)
            for d in range(3):
                g1 = (p2[d] - cos * p1[d]) / n1
                g2 = (p1[d] - cos * p2[d]) / n2
                forces[a, d] -= 2.0 * k * g1
                forces[b, d] += 2.0 * k * (g1 - g2)
                forces[c, d] += 2.0 * k * g2
        energy[bundle] = total
    return forces, energy


def bending_forces(
    offsets: NDArray[np.int64],
    nodes: NDArray[np.float64],
    bending_stiffness: NDArray[np.float64],
    rest_length: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Node forces (N, 3) (N) and energy per bundle (B,) (J) of the optional bending
    stiffness [smcsim choice; the thesis's bundles are threads without it].

    At every interior node between segments with directions ``p1, p2`` and rest lengths
    ``l1, l2`` the energy is ``E_b = 2 k (1 - p1 . p2)``, ``k = E I / (l1 + l2)``, which is
    ``E I theta^2 / (2 l_mean)`` for small angles theta: the discrete form of
    ``int E I kappa^2 / 2 ds`` with the curvature of 5.42. Forces ``-dE_b/dx`` are exact;
    the sum over a chain's nodes is zero (no net force or torque). ``bending_stiffness``
    (B,) is ``E I`` (N m^2). Explicit: stable while ``dt < l^2 / (6 k m)`` for node mobility
    m (see :meth:`~smcsim.bundles.stepping.BundleStepper.stable_step`).
    """
    with batch_threads(len(nodes)):
        return _bending_forces(
            np.ascontiguousarray(offsets, dtype=np.int64),
            np.ascontiguousarray(nodes, dtype=float),
            np.ascontiguousarray(bending_stiffness, dtype=float),
            np.ascontiguousarray(rest_length, dtype=float),
        )
