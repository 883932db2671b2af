"""Two-way bundle-flow coupling on the solver's own cells (physics.md 5.5, issue: two-way
coupled DBS): the sampling operator, its exact adjoint, and the bundles' implicit
response in the momentum solve.

**One cell basis.** :class:`CellBasis` samples the face velocities ``u`` (n_u,) of a
:class:`~smcsim.flow.layout.Layout` at the bundle nodes as ``S u + s0`` (N, 3): the
cell-centred velocity of every fluid cell (the mean of its two faces per component, a
wall face at the wall's velocity; :meth:`smcsim.flow.solver.FlowSolution.cell_fields`),
averaged over the fluid cells near the node with the Gaussian weights of thesis
5.16, 5.17 (``exp(-9/2 r^2 / l^2)`` within the kernel length ``l``, per axis at least the
cell size, :mod:`smcsim.bundles.drag`). [smcsim choice] The cells are the layout's
effective cells: merged partial cells with their own centre (the middle of their open
extent) and their open volume ``V_c``, which weights them (``w_jc = V_c exp(...)``; on a
uniform grid the thesis's weights). The node forces ``F`` (N, 3) that the fluid exerts on
the bundles return to the fluid as the face forces ``-S^T F`` (n_u,) N, the exact
adjoint, so that ``u . (S^T F) = (S u) . F`` to rounding: the bundles and the fluid
exchange momentum and power exactly. What a cell passes to a wall face (half of its
force per component, as the solver's body-force hook does) is the wall's reaction
(:meth:`CellBasis.wall_forces`).

**Implicit response.** In the overdamped chain balance of :mod:`smcsim.bundles.chains`,
``(D + K) v = D (S u + s0) + g + T`` (drag ``D`` (N, 3, 3), the step's truss stiffness
``K``, the other node forces ``g``, the truss forces ``T``), the drag on the bundles is
``F = C (S u + s0) - D (D + K)^-1 (g + T)``, ``C = D - D (D + K)^-1 D``, symmetric
positive semi-definite: zero for rigid motion with the fluid, about ``D`` for stretching
along the bundles. Eliminating ``v`` per chain gives the fluid the extra operator
``S^T C S`` (:class:`TwoWayOperator`, applied matrix-free: one chain solve per product) and
the force ``-S^T F(u = 0)``. A lagged coupling (``F`` from the previous iterate) is a fixed
point map with contraction factor about ``eta_fiber / eta`` (1e2 - 1e3 at 25 %): it
diverges where this does not (``../shared/notes/fiber-coupling.md``).

Shapes: N nodes, n_u face unknowns, n_p fluid cells. SI units: m, m/s, N, N s/m.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from smcsim._parallel import batch_threads
from smcsim.analysis.mapping import map_to_grid
from smcsim.bundles.contacts import ContactCoupling
from smcsim.bundles.data import Bundles
from smcsim.bundles.drag import ResistanceLaw, drag_products, node_drag_matrices, resistance_law
from smcsim.bundles.flows import Flow
from smcsim.bundles.system import BundleSystem, WallCoupling
from smcsim.core import validate
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import fiber_viscosity_matrix
from smcsim.geometry.grid import CartesianGrid
from smcsim.orientation import closure as get_closure
from smcsim.rheology.suspension import viscosity_tensor

__all__ = [
    "FRACTION_CAP",
    "CellBasis",
    "ChainResponse",
    "CoupledSample",
    "TwoWayOperator",
    "cell_average_matrix",
    "kernel_lengths",
    "macroscopic_viscosity",
]

FRACTION_CAP = 0.4
"""Largest cell fiber volume fraction of :func:`macroscopic_viscosity` (bundles overlap in
cells; Shaqfeh-Fredrickson's eta2 diverges at f = 0.432 with its default constant)."""


def kernel_lengths(bundles: Bundles) -> NDArray[np.float64]:
    """Gaussian kernel length ``l`` (N,) m per node: the longest adjacent rest length (as
    :class:`smcsim.bundles.stepping.BundleStepper` samples)."""
    length = np.zeros(bundles.node_count)
    np.maximum.at(length, bundles.segment_start, bundles.rest_length)
    np.maximum.at(length, bundles.segment_start + 1, bundles.rest_length)
    return length


def cell_average_matrix(layout: Layout) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
    """The cell-centred velocities of the fluid cells as ``M u + m0``: ``M`` (3 n_p, n_u)
    sparse with 1/2 for each of a cell's two faces along a component that is an unknown
    (row ``3 c + a``, ``c`` the cell's pressure index), ``m0`` (3 n_p,) the walls' part per
    unit closing speed (``-1/2`` in the z row of the cells under the upper mold, which
    moves at ``-hdot``); other walls are at rest. The same cell velocity as
    :meth:`smcsim.flow.solver.FlowSolution.cell_fields`."""
    fluid = layout.fluid
    cell = layout.pressure_index
    rows, cols = [], []
    for component, index in enumerate((layout.u_index, layout.v_index, layout.w_index)):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[component] = slice(None, -1)
        hi[component] = slice(1, None)
        for side in (tuple(lo), tuple(hi)):
            face = index[side]
            on = fluid & (face >= 0)
            rows.append(3 * cell[on] + component)
            cols.append(face[on])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    n_p = int(fluid.sum())
    matrix = sp.csr_matrix(
        (np.full(rows.size, 0.5), (rows, cols)), shape=(3 * n_p, layout.velocity_size)
    )
    top = np.zeros(fluid.shape, dtype=bool)
    ii, jj = np.nonzero(layout.last >= 0)
    top[ii, jj, layout.last[ii, jj]] = True
    wall = np.zeros(3 * n_p)
    wall[3 * cell[top & fluid] + 2] = -0.5
    return matrix, wall


@numba.njit(cache=True, inline="always")
def _scan(x, length, origin, spacing, count):
    """Raster indices whose centres may lie within ``length`` of ``x``, one cell wider on
    each side: the effective centre of a partial or merged cell at a mold lies off its
    raster centre."""
    low = int(np.ceil((x - length - origin) / spacing - 0.5)) - 1
    high = int(np.floor((x + length - origin) / spacing - 0.5)) + 1
    return max(low, 0), min(high, count - 1)


@numba.njit(cache=True)
def _weights_of(j, points, radius, origin, spacing, cell, centre_z, volume, cols, vals, fill):
    """The weights of node ``j``: their count, and with ``fill`` written from 0 on."""
    nx, ny, nz = cell.shape
    lx = max(radius[j], spacing[0])
    ly = max(radius[j], spacing[1])
    lz = max(radius[j], spacing[2])
    i0, i1 = _scan(points[j, 0], lx, origin[0], spacing[0], nx)
    j0, j1 = _scan(points[j, 1], ly, origin[1], spacing[1], ny)
    k0, k1 = _scan(points[j, 2], lz, origin[2], spacing[2], nz)
    count = 0
    for i in range(i0, i1 + 1):
        dx = (origin[0] + (i + 0.5) * spacing[0] - points[j, 0]) / lx
        for jj in range(j0, j1 + 1):
            dy = (origin[1] + (jj + 0.5) * spacing[1] - points[j, 1]) / ly
            for k in range(k0, k1 + 1):
                c = cell[i, jj, k]
                if c < 0:
                    continue
                dz = (centre_z[i, jj, k] - points[j, 2]) / lz
                d2 = dx * dx + dy * dy + dz * dz
                if d2 > 1.0:
                    continue
                if fill:
                    cols[count] = c
                    vals[count] = volume[i, jj, k] * np.exp(-4.5 * d2)
                count += 1
    return count


@numba.njit(parallel=True, cache=True)
def _basis_weights(points, radius, origin, spacing, cell, centre_z, volume):
    n = points.shape[0]
    counts = np.zeros(n + 1, dtype=np.int64)
    empty_i = np.zeros(0, dtype=np.int64)
    empty_f = np.zeros(0)
    for j in numba.prange(n):
        counts[j + 1] = _weights_of(
            j, points, radius, origin, spacing, cell, centre_z, volume, empty_i, empty_f, False
        )
    offsets = np.cumsum(counts)
    cols = np.empty(offsets[-1], dtype=np.int64)
    vals = np.empty(offsets[-1])
    for j in numba.prange(n):
        a, b = offsets[j], offsets[j + 1]
        _weights_of(
            j, points, radius, origin, spacing, cell, centre_z, volume, cols[a:b], vals[a:b], True
        )
    return offsets, cols, vals


@dataclass(frozen=True)
class CellBasis:
    """Sampling of a layout's face velocities at N points and its adjoint (module
    docstring). ``weights`` (N, n_p) sparse, the normalised kernel weights of the fluid
    cells (rows sum to 1 where ``weight_sum > 0``); ``weight_sum`` (N,) m^3 the unnormalised
    ``sum_c w_jc`` (0: the point sees no fluid cell and samples 0); ``average`` (3 n_p, n_u)
    and ``wall`` (3 n_p,) of :func:`cell_average_matrix`; ``matrix`` ``S`` (3 N, n_u), row
    ``3 j + a`` component ``a`` at point ``j``; ``offset`` ``s0`` (N, 3) m/s, the walls'
    part at the closing speed ``wall_speed`` m/s."""

    layout: Layout
    weights: sp.csr_matrix
    weight_sum: NDArray[np.float64]
    average: sp.csr_matrix
    wall: NDArray[np.float64]
    matrix: sp.csr_matrix
    offset: NDArray[np.float64]
    wall_speed: float

    @classmethod
    def build(
        cls,
        layout: Layout,
        origin,
        points: NDArray[np.float64],
        radius: NDArray[np.float64] | float,
        wall_speed: float = 0.0,
    ) -> CellBasis:
        """The basis of ``layout`` (its grid's lowest corner ``origin`` (3,) m) at
        ``points`` (N, 3) m with kernel lengths ``radius`` (N,) or scalar m > 0 and the
        upper mold closing at ``wall_speed`` m/s >= 0."""
        points = np.ascontiguousarray(validate.array_shape("points", points, ("n", 3)), float)
        radius = np.ascontiguousarray(np.broadcast_to(radius, (len(points),)), dtype=float)
        validate.in_range("radius", radius, lower=0.0, upper=np.inf, lower_closed=False, unit="m")
        validate.in_range("wall_speed", wall_speed, lower=0.0, upper=np.inf, unit="m/s")
        cell = np.ascontiguousarray(np.where(layout.fluid, layout.pressure_index, -1))
        centre = np.where(layout.is_open, 0.5 * (layout.top + layout.bottom), 0.0)
        with batch_threads(len(points)):
            offsets, cols, vals = _basis_weights(
                points, radius, np.asarray(origin, dtype=float),
                np.asarray(layout.spacing, dtype=float), cell, np.ascontiguousarray(centre),
                np.ascontiguousarray(layout.volume, dtype=float),
            )  # fmt: skip
        n, n_p = len(points), int(layout.fluid.sum())
        raw = sp.csr_matrix((vals, cols, offsets), shape=(n, n_p))
        weight_sum = np.asarray(raw.sum(axis=1)).ravel()
        inverse = np.divide(1.0, weight_sum, out=np.zeros(n), where=weight_sum > 0)
        weights = sp.csr_matrix(sp.diags(inverse) @ raw)
        average, wall = cell_average_matrix(layout)
        per_component = sp.kron(weights, sp.identity(3), format="csr")
        matrix = sp.csr_matrix(per_component @ average)
        offset = (per_component @ (wall * float(wall_speed))).reshape(n, 3)
        return cls(layout, weights, weight_sum, average, wall, matrix, offset, float(wall_speed))

    @property
    def size(self) -> int:
        """N, the number of points."""
        return self.weights.shape[0]

    def sample(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """``S u + s0`` (N, 3) m/s: the fluid velocity at the points, ``u`` (n_u,) m/s."""
        return self.linear(u) + self.offset

    def linear(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """``S u`` (N, 3) m/s for ``u`` (n_u,): the cell velocities ``M u`` averaged with the
        weights (``matrix`` holds the product; applied in two factors it reads each weight
        once for the three components)."""
        return self.weights @ (self.average @ u).reshape(-1, 3)

    def adjoint(self, forces: NDArray[np.float64]) -> NDArray[np.float64]:
        """``S^T F`` (n_u,) for node vectors ``forces`` (N, 3)."""
        return self.average.T @ (self.weights.T @ forces).ravel()

    def sample_cells(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Kernel average at the points of fluid-cell values (n_p,) or (n_p, c): (N,) or
        (N, c) (the paste viscosity at the nodes, say)."""
        return self.weights @ values

    def node_viscosity(self, viscosity: NDArray[np.float64]) -> NDArray[np.float64]:
        """Paste viscosity (N,) Pa s at the points from that of the fluid cells (n_p,):
        the kernel average, and at points that see no fluid the median of the others (as
        the bundle stepper does; 1 Pa s if none sees fluid)."""
        sampled = self.sample_cells(np.asarray(viscosity, dtype=float))
        covered = self.weight_sum > 0
        fallback = float(np.median(sampled[covered])) if np.any(covered) else 1.0
        return np.where(covered, sampled, fallback)

    def cell_forces(self, forces: NDArray[np.float64]) -> NDArray[np.float64]:
        """Force (n_p, 3) N on the fluid cells of the node forces ``forces`` (N, 3) N that
        the fluid exerts on the bundles (their reaction, spread with the weights)."""
        forces = validate.array_shape("forces", forces, (self.size, 3))
        return -(self.weights.T @ forces)

    def spread(self, forces: NDArray[np.float64]) -> NDArray[np.float64]:
        """Face forces ``-S^T F`` (n_u,) N on the fluid of the node forces ``F`` (N, 3) N
        that the fluid exerts on the bundles: the exact adjoint of :meth:`sample`."""
        forces = validate.array_shape("forces", forces, (self.size, 3))
        return -self.adjoint(forces)

    def wall_forces(self, forces: NDArray[np.float64]) -> NDArray[np.float64]:
        """The part (3,) N of the bundles' reaction that the cells pass to wall faces (the
        molds and the side walls) instead of face unknowns: with :meth:`spread`,
        ``sum(spread) per component + wall_forces = -sum_j F_j`` over the points that see
        fluid."""
        cells = self.cell_forces(forces).ravel()
        on_faces = np.asarray(self.average.sum(axis=1)).ravel()  # 0, 1/2 or 1 per row
        return (cells * (1.0 - on_faces)).reshape(-1, 3).sum(axis=0)

    def upper_mold_force(self, forces: NDArray[np.float64]) -> float:
        """The force (N, positive upwards, the sign of the press force) that the
        bundles' reaction passes to the upper mold: half the z force of each cell under
        it."""
        return float(-(self.wall * self.cell_forces(forces).ravel()).sum())


@dataclass(frozen=True)
class ChainResponse:
    """The bundles' linear response in one step (module docstring): chains ``offsets``
    (B + 1,), ``nodes`` (N, 3) m, node drag ``drag`` (N, 3, 3) N s/m, segment
    ``rest_length`` (S,) m, bundle ``axial_stiffness`` (B,) N and the step ``dt`` s of the
    implicit truss ``K``; ``viscosity`` (N,) Pa s the paste viscosity at the nodes the
    drag was computed with (if known)."""

    offsets: NDArray[np.int64]
    nodes: NDArray[np.float64]
    drag: NDArray[np.float64]
    rest_length: NDArray[np.float64]
    axial_stiffness: NDArray[np.float64]
    dt: float
    viscosity: NDArray[np.float64] | None = None
    contacts: ContactCoupling | None = None
    """The step's implicit contacts (:func:`smcsim.bundles.contacts.contact_couplings`):
    they add ``L`` to the chains' matrix and their normal forces to the node forces."""
    walls: WallCoupling | None = None
    """The step's wall penalty (:class:`smcsim.bundles.system.WallCoupling`): ``K dt`` on
    the z diagonal of the touching nodes and its explicit part in the node forces; its
    reaction on the upper mold is part of :meth:`TwoWayOperator.mold_force`."""

    @classmethod
    def from_bundles(
        cls,
        bundles: Bundles,
        nodes: NDArray[np.float64],
        viscosity: NDArray[np.float64],
        dt: float,
        law: str | ResistanceLaw = "tirado",
        bundle_length: NDArray[np.float64] | None = None,
        contacts: ContactCoupling | None = None,
        walls: WallCoupling | None = None,
    ) -> ChainResponse:
        """The response of ``bundles`` at ``nodes`` (N, 3) m in paste of ``viscosity``
        (N,) Pa s at the nodes over a step ``dt`` s: the node drag of
        :func:`smcsim.bundles.drag.node_drag_matrices` with the resistance ``law`` (the
        bundles' equivalent radius; ``bundle_length`` (S,) m: each segment's share of its
        bundle's resistance) and ``K`` of their ``E A``, as the bundle stepper;
        ``contacts`` the step's implicit contacts and ``walls`` its wall penalty (None:
        none)."""
        law = resistance_law(law) if isinstance(law, str) else law
        vectors = bundles.segment_vectors(nodes)
        lengths = np.linalg.norm(vectors, axis=1)
        radius = 0.5 * bundles.equivalent_diameter[bundles.segment_bundle]
        drag, _ = node_drag_matrices(
            bundles.segment_start, vectors / lengths[:, None], lengths, radius,
            np.asarray(viscosity, dtype=float), bundles.node_count, law, bundle_length,
        )  # fmt: skip
        return cls(bundles.offsets, np.asarray(nodes, dtype=float), drag, bundles.rest_length,
                   bundles.youngs_modulus * bundles.area, float(dt),
                   np.asarray(viscosity, dtype=float), contacts, walls)  # fmt: skip

    @cached_property
    def system(self) -> BundleSystem:
        """The bundles' system ``D + W + K + L`` with the walls and contacts, factorised
        once (:mod:`smcsim.bundles.system`)."""
        return BundleSystem(self.offsets, self.nodes, self.drag, self.rest_length,
                            self.axial_stiffness, self.dt, self.contacts,
                            walls=self.walls)  # fmt: skip

    def velocities(self, rhs: NDArray[np.float64], tension: bool = True) -> NDArray[np.float64]:
        """``(D + W + K + L)^-1 (rhs + T)`` (N, 3) m/s (``T`` only with ``tension``; without
        contacts and walls the chains' elimination, stored once for all products, the
        same numbers as :func:`solve_chains`)."""
        return self.system.velocities(rhs, tension)

    def dragged(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``D x`` (N, 3) N for node vectors ``x`` (N, 3) m/s."""
        return drag_products(self.drag, x)

    def apply(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``C x = D x - D (D + K + L)^-1 D x`` (N, 3) N: the drag on the bundles when the
        fluid moves at ``x`` (N, 3) m/s at the nodes and the chains answer without other
        forces."""
        dx = self.dragged(x)
        return dx - self.dragged(self.velocities(dx, tension=False))

    def drag_forces(
        self, fluid: NDArray[np.float64], forces: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Node velocities ``v`` (N, 3) m/s and drag ``F = D (u - v)`` (N, 3) N on the
        bundles for the fluid velocity ``fluid`` (N, 3) m/s at the nodes and the other node
        forces ``forces`` (N, 3) N (walls), truss forces and the contacts' normal forces
        included."""
        if self.contacts is not None:
            forces = forces + self.contacts.forces
        if self.walls is not None:
            forces = forces + self.walls.forces
        v = self.velocities(self.dragged(fluid) + forces)
        return v, self.dragged(fluid - v)


@dataclass(frozen=True)
class TwoWayOperator:
    """The bundles in the momentum solve of one step: ``basis`` the sampling of the
    layout at the nodes, ``chains`` their response. :meth:`matvec` is ``S^T C S`` (n_u,)
    N s/m per m/s, symmetric positive semi-definite; :meth:`force` the face forces of the
    bundles at ``u = 0``."""

    basis: CellBasis
    chains: ChainResponse

    def matvec(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """``S^T C S u`` (n_u,) N for face velocities ``u`` (n_u,) m/s."""
        return self.basis.adjoint(self.chains.apply(self.basis.linear(u)))

    def drag(self, u: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Node velocities (N, 3) m/s and drag on the bundles (N, 3) N for the face
        velocities ``u`` (n_u,) m/s (truss forces included, no other node forces)."""
        return self.chains.drag_forces(self.basis.sample(u), np.zeros_like(self.basis.offset))

    def mold_force(self, u: NDArray[np.float64]) -> float:
        """The bundles' share (N) of the force on the upper mold for ``u`` (n_u,) m/s: what
        their reaction passes to it through the cells under it
        (:meth:`CellBasis.upper_mold_force`) plus the nodes' push on it (wall penalty);
        with the paste's
        (:meth:`smcsim.flow.stokes.StokesSystem.upper_mold_force`) the press power equals
        the dissipation of paste and bundles."""
        velocities, drag = self.drag(u)
        force = self.basis.upper_mold_force(drag)
        if self.chains.walls is not None:
            force += self.chains.walls.upper_reaction(velocities)
        return force

    def force(self, forces: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """``-S^T F(u = 0)`` (n_u,) N: the reaction on the fluid of the drag on the
        bundles with the face unknowns at rest (the walls moving), ``forces`` (N, 3) N the
        other node forces (default none)."""
        other = np.zeros_like(self.basis.offset) if forces is None else forces
        _, drag = self.chains.drag_forces(self.basis.offset, other)
        return self.basis.spread(drag)


def macroscopic_viscosity(
    layout: Layout,
    grid: CartesianGrid,
    bundles: Bundles,
    nodes: NDArray[np.float64],
    viscosity: NDArray[np.float64],
    *,
    suspension: str = "shaqfeh_fredrickson",
    closure: str = "ibof",
) -> NDArray[np.float64]:
    """The fiber part of the macroscopic viscosity tensor of the bundles per fluid cell,
    (nx, ny, nz, 6, 6) Pa s (:func:`smcsim.flow.stokes.fiber_viscosity_matrix`, the
    ``fiber_viscosity`` of :func:`smcsim.flow.stokes.assemble`): the bundles at ``nodes``
    (N, 3) m mapped on the raster cells of ``grid`` (fiber volume fraction 5.45 and A 5.46,
    :func:`smcsim.analysis.mapping.map_to_grid`), ``V(A, A4)`` of the ``suspension`` model
    with the ``closure``'s A4, the bundles' length-weighted aspect ratio ``L / d_e`` and the
    paste ``viscosity`` (nx, ny, nz) Pa s. The preconditioner of the coupled solve: the
    operator the bundles add, ``S^T C S``, behaves like it on scales above the bundle
    length. [smcsim choice] Fiber in raster cells the mold merged into a cell below or above
    is left out (it changes the preconditioner, not the solution); cells without fiber get
    none; the fraction is capped at :data:`FRACTION_CAP`."""
    mapped = map_to_grid(bundles, grid, nodes)
    fraction = np.minimum(mapped.fiber_volume_fraction.reshape(grid.shape), FRACTION_CAP)
    A = mapped.orientation.reshape(*grid.shape, 3, 3)
    held = layout.fluid & (fraction > 0)
    out = np.zeros((*grid.shape, 6, 6))
    if not np.any(held):
        return out
    first_segment = bundles.offsets[:-1] - np.arange(bundles.bundle_count)
    length = np.add.reduceat(bundles.rest_length, first_segment)
    aspect = float(np.sum(length * length / bundles.equivalent_diameter) / np.sum(length))
    cell_A = A[held] / np.trace(A[held], axis1=1, axis2=2)[:, None, None]
    eta = np.asarray(viscosity, dtype=float)[held]
    V = viscosity_tensor(
        cell_A, get_closure(closure)(cell_A), viscosity=eta, volume_fraction=fraction[held],
        aspect_ratio=aspect,
        suspension=suspension,
    )  # fmt: skip
    out[held] = fiber_viscosity_matrix(V, eta)
    return out


@dataclass(frozen=True, eq=False)
class CoupledSample(Flow):
    """The fluid of a two-way coupled solve as the bundle stepper's flow
    (:class:`smcsim.bundles.flows.Flow`): at the nodes the operator was built at, the
    velocity ``S u + s0`` of the solve's face velocities ``u`` and the paste viscosity
    ``node_viscosity`` (N,) Pa s of its chains, so that the stepper's chain solve gives the
    bundle velocities the momentum solve eliminated. ``viscosity`` is their median."""

    viscosity: float
    operator: TwoWayOperator
    u: NDArray[np.float64]
    node_viscosity: NDArray[np.float64]

    @classmethod
    def of(cls, operator: TwoWayOperator, u: NDArray[np.float64], node_viscosity):
        node_viscosity = np.asarray(node_viscosity, dtype=float)
        return cls(float(np.median(node_viscosity)), operator, np.asarray(u, float),
                   node_viscosity)  # fmt: skip

    def sample(self, points, radius, time):
        points = np.asarray(points, dtype=float)
        if points.shape != self.operator.chains.nodes.shape or not np.array_equal(
            points, self.operator.chains.nodes
        ):
            raise ValueError(
                "points: a two-way coupled flow is sampled at the nodes its operator was "
                "built at (the bundles moved without a new momentum solve)"
            )
        basis = self.operator.basis
        return basis.sample(self.u), self.node_viscosity, basis.weight_sum > 0
