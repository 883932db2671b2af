"""Quasi-static momentum balance of the SMC in the cavity on the MAC grid.

Creeping flow (thesis 4.1 - 4.9 without inertia; 5.4 - 5.7):

    div sigma + f = 0,   sigma = -p I + 2 eta D' (+ V_fiber : D'),   div u = g

(``D' = D - tr(D) / 3 I``, ``g``: a prescribed expansion, or the backward-Euler equation of
state of a compressible SMC)
in the fluid cells, zero traction on the free surface (fluid / air), the moving upper
mold (``w = -hdot``) and the lower mold (``w = 0``) as kinematic walls with a Navier
friction traction ``tau = lambda u_slip`` on every mold surface (the vertical stair faces of a
curved mold included, with the slip coefficient of the mold they belong to), and zero
normal velocity with the side walls' own slip coefficient on the side walls. The
discretisation is variational: the dissipation rate is the sum

    Phi(u) = sum_cells 2 eta V (D'_xx^2 + D'_yy^2 + D'_zz^2) + sum_edges eta V_e gamma_e^2

over the deviatoric normal strain rates of the fluid cells (so the paste has no bulk
viscosity: a uniform compaction ``D = tr(D) / 3 I`` dissipates nothing and carries no
viscous normal stress) and the engineering shear rates
``gamma`` of the grid edges whose four cells are fluid (so a free surface or a free-slip
wall carries no shear traction; a *loose* fluid cell, with air on both sides along an axis,
also keeps its re-entrant corner edges, see ``_shear_edges``), plus one *wall edge* per
wall face with ``gamma = -(u - u_wall) / (d + eta / lambda)`` and weight
``eta A (d + eta / lambda)``: this is exactly the half-cell Robin term
``beta (u - u_wall)^2 A``, ``beta = 1 / (1 / lambda + d / eta)``, of a wall moving at
``u_wall`` along the face's velocity component, at distance ``d`` with slip coefficient
``lambda`` (no-slip: ``lambda = inf``; free slip: ``lambda = 0``), and ``gamma`` is then the
wall shear rate ``tau / eta``. The wall velocity is an input of every wall row: the stair
faces of the upper mold move with it (``w_wall = -hdot``), every other wall is at rest. With
``E`` the strain-rate operator (rows: strain rates, columns: face velocities) and ``W`` the
weights, the velocity block is ``A = E^T W E`` (symmetric positive semidefinite; it does
not see the volumetric rate ``tr D`` of a cell), the constraint block ``B`` holds the face
areas (``B u`` = outflow of each fluid cell in m^3/s) and the saddle-point system is

    [A  B^T] [u]   [f]
    [B   -C] [q] = [g],     p = -q,

with ``C = 0`` for an incompressible SMC. On the divergence-free velocities (``B u = 0``)
``D' = D``, so ``A`` is the operator of ``2 eta D`` there: positive definite wherever that
one is, and the saddle-point system stays nonsingular, the incompressible one (``B u = g``
fixes ``tr D``) as the compressible one (``A + B^T C^-1 B`` is positive definite). Where
``B u = g`` is prescribed, the velocities are those of ``2 eta D`` and the pressure is
lower by ``2 eta tr D / 3``: the same stress.

Normal strain rates use the same face areas as ``B`` (``D_xx + D_yy + D_zz = B u / V``),
so plug flow between free-slip plates is reproduced exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from smcsim.core import validate
from smcsim.flow.layout import Layout, loose_cells
from smcsim.tensors import to_mandel4

__all__ = ["StokesSystem", "assemble", "fiber_viscosity_matrix"]

_DEVIATORIC = np.eye(6) - np.outer([1, 1, 1, 0, 0, 0], [1, 1, 1, 0, 0, 0]) / 3.0


def fiber_viscosity_matrix(V: np.ndarray, viscosity: np.ndarray) -> np.ndarray:
    """Mandel matrix (..., 6, 6) Pa s of ``V - 2 eta P_dev`` for :func:`assemble`.

    ``V`` (..., 3, 3, 3, 3) Pa s from :func:`smcsim.rheology.viscosity_tensor` (which acts
    on ``D'``), ``viscosity`` eta (...) Pa s the paste part ``2 eta D'`` that the staggered
    stencil carries. ``P_dev`` is the deviatoric projector, so the result is zero on
    volumetric strain rates and the total deviatoric stress is ``V : D'``. The fiber part
    may be slightly indefinite (closure approximations give small negative eigenvalues,
    e.g. -6e-4 of 2 eta for planar isotropic IBOF at f = 0.1), but the total on deviators
    must stay positive: an eigenvalue of the fiber part below ``-eta`` (half the paste part
    the staggered stencil adds) raises ``ValueError``."""
    M = to_mandel4(np.asarray(V, dtype=float))
    M = _DEVIATORIC @ M @ _DEVIATORIC
    eta = np.asarray(viscosity, dtype=float)[..., None, None]
    fiber = M - 2.0 * eta * _DEVIATORIC
    eigenvalues = np.linalg.eigvalsh(0.5 * (fiber + np.swapaxes(fiber, -1, -2)))
    if np.any(eigenvalues < -eta[..., 0]):
        raise validate.error(
            "smallest eigenvalue of the fiber part of V",
            float(eigenvalues.min()),
            "below -eta: V is not positive definite on deviatoric strain rates",
            ">= -eta Pa s, eta the paste viscosity",
            "Pa s",
        )
    return fiber


@dataclass
class StokesSystem:
    """Assembled operators of one momentum solve (SI units).

    ``A`` (n_u, n_u) N s/m velocity block, ``B`` (n_p, n_u) m^2 constraint block, ``f``
    (n_u,) N forces, ``g`` (n_p,) m^3/s prescribed outflows, ``E`` (n_rows, n_u) strain
    operator (1/s per m/s) with ``lift`` (n_rows,) 1/s the strain rates of the prescribed
    wall velocities and ``weights`` (n_rows,) the dissipation weights in Pa s m^3,
    ``kind`` (n_rows,) -1 deviatoric normal strain rate (rows ``D'_xx``, ``D'_yy``,
    ``D'_zz`` of the fluid cells, each block in pressure order), else the shear component
    of the row (0 xy, 1 xz, 2 yz; wall rows included); ``cells`` the sparse incidence
    (n_p, n_rows) of the rows of each fluid cell; ``vertical`` (n_u, n_u) the
    through-thickness (and wall) part of ``A`` and ``in_plane_diagonal`` (n_u,) the rest
    of its diagonal (for the thin-gap preconditioner); ``columns`` (n_u,) the id of each
    unknown's vertical column of faces (for the column-block preconditioner);
    ``compressibility`` (n_p,) m^3/Pa the pressure block ``-C`` of a compressible SMC.
    ``closing_lift`` (n_rows,) 1/s per m/s and ``closing_outflow`` (n_p,) m^2 are the
    derivatives of ``lift`` and ``g`` with respect to the closing speed ``hdot`` (the rows
    and cells that the upper mold's motion drives), from which :meth:`upper_mold_force`
    takes the force as the work conjugate of ``hdot``.
    """

    layout: Layout
    A: sp.csr_matrix
    B: sp.csr_matrix
    f: np.ndarray
    g: np.ndarray
    E: sp.csr_matrix
    lift: np.ndarray
    weights: np.ndarray
    kind: np.ndarray
    cells: sp.csr_matrix
    vertical: sp.csr_matrix
    in_plane_diagonal: np.ndarray
    columns: np.ndarray
    viscosity: np.ndarray
    wall_speed: float
    closing_lift: np.ndarray
    closing_outflow: np.ndarray
    collocated: tuple | None = None
    compressibility: np.ndarray | None = None
    gradient_parts: _GradientParts | None = None
    _gradient: tuple | None = None

    def cell_strain(self, u: np.ndarray) -> np.ndarray:
        """Cell-centred deviatoric strain rate per fluid cell in Mandel form (n_p, 6) 1/s:
        (D'_xx, D'_yy, D'_zz, sqrt2 D_yz, sqrt2 D_xz, sqrt2 D_xy)."""
        if self.collocated is None:
            average = _cell_average(self.kind, self.cells, self.layout.pressure_size)
            return (average @ self.strain_rates(u)).reshape(-1, 6)
        Ec, lift = self.collocated[:2]
        return (Ec @ u + lift).reshape(-1, 6)

    def velocity_gradient(self, u: np.ndarray) -> np.ndarray:
        """Cell-centred velocity gradient ``L_ij = d u_i / d x_j`` per fluid cell (n_p, 3, 3)
        1/s, vorticity included.

        The diagonal is the cell's normal rates (the flux form of ``B``: ``tr L = B u / V``
        with the upper mold's inflow), each off-diagonal component the mean, over the
        cell's edge rows of that shear plane (wall rows included: their rate is the wall's
        velocity derivative), of that row's part of the component (``du/dy`` of a
        ``gamma_xy`` row, and so on). So ``(L + L^T) / 2`` is the strain rate of
        :meth:`cell_strain` plus ``tr L / 3 I``, and a linear velocity field gives its
        gradient exactly in every cell whose edges are all inside the SMC."""
        if self._gradient is None:
            self._gradient = _gradient_operator(
                self.gradient_parts, self.kind, self.cells, self.layout.velocity_size
            )
        G, lift = self._gradient
        return (G @ u + lift).reshape(-1, 3, 3)

    def strain_rates(self, u: np.ndarray) -> np.ndarray:
        """Rows of ``E u + lift``: strain rates (normal) and engineering shear rates, 1/s."""
        return self.E @ u + self.lift

    def shear_rate(self, u: np.ndarray) -> np.ndarray:
        """Equivalent shear rate ``sqrt(2 D':D')`` per fluid cell (n_p,) in 1/s.

        Normal parts from the cell, each shear component as the mean square over the
        cell's edges (wall edges give the wall shear rate)."""
        rates = self.strain_rates(u) ** 2
        total = self.cells @ np.where(self.kind < 0, 2.0 * rates, 0.0)
        for component in range(3):
            mine = self.kind == component
            count = self.cells @ mine.astype(float)
            total += np.divide(self.cells @ np.where(mine, rates, 0.0), np.maximum(count, 1.0))
        return np.sqrt(total)

    def dissipation(self, u: np.ndarray) -> float:
        """Dissipation rate ``Phi`` in W (viscous plus wall friction)."""
        total = float(np.sum(self.weights * self.strain_rates(u) ** 2))
        if self.collocated is not None:
            Ec, lift, block = self.collocated[:3]
            e = Ec @ u + lift
            total += float(e @ (block @ e))
        return total

    def upper_mold_force(self, u: np.ndarray, p: np.ndarray) -> float:
        """Force of the SMC on the upper mold in N (positive: pushing it open): the work
        conjugate of the closing speed ``hdot``,

            F = closing_outflow . p + closing_lift . W (E u + lift)  (+ the fiber part),

        i.e. ``sum (p - 2 eta D'_zz) dx dy`` over the fluid cells under the upper mold plus
        the friction ``beta (w - w_wall) A`` of its stair faces. With it, the press power
        ``F hdot`` of an incompressible solve equals :meth:`dissipation`."""
        force = float(self.closing_outflow @ p)
        force += float(self.closing_lift @ (self.weights * self.strain_rates(u)))
        if self.collocated is not None:
            Ec, lift, block, _, average = self.collocated
            force += float((average @ self.closing_lift) @ (block @ (Ec @ u + lift)))
        return force


class _Rows:
    """Accumulates strain-rate rows in COO form with their weights, kinds and cells."""

    def __init__(self) -> None:
        self.count = 0
        self.entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.weights: list[np.ndarray] = []
        self.kinds: list[np.ndarray] = []
        self.lifts: list[np.ndarray] = []
        self.closing_lifts: list[np.ndarray] = []
        self.cells: list[tuple[np.ndarray, np.ndarray]] = []
        self.vertical: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.gradient: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []
        self.gradient_lifts: list[tuple[np.ndarray, np.ndarray, int]] = []

    def add(
        self, terms, weight, kind, cells, lift=None, vertical_terms=(), closing_lift=None,
        derivatives=None,
    ):  # fmt: skip
        """Add ``len(weight)`` rows; ``terms`` is a list of (unknown index, coefficient)
        pairs of arrays (index -1: no unknown), ``cells`` a list of pressure-index arrays
        (-1: none); ``vertical_terms`` the subset of ``terms`` that are through-thickness
        derivatives (or wall terms); ``lift`` (1/s) the rows' strain rates of the prescribed
        velocities and ``closing_lift`` its part per unit closing speed (1/s per m/s).
        ``derivatives`` (shear rows) names, per term, the velocity-gradient component
        ``3 i + j`` (``d u_i / d x_j``) the term belongs to, and the lift belongs to the
        first term's component (the wall rows' single derivative)."""
        n = len(weight)
        if n == 0:
            return
        rows = self.count + np.arange(n)
        for number, (index, coefficient) in enumerate(terms):
            keep = index >= 0
            values = np.broadcast_to(coefficient, n)[keep]
            self.entries.append((rows[keep], index[keep], values))
            if derivatives is not None:
                self.gradient.append((rows[keep], index[keep], values, derivatives[number]))
        if derivatives is not None and lift is not None:
            self.gradient_lifts.append((rows, np.asarray(lift, dtype=float), derivatives[0]))
        for index, coefficient in vertical_terms:
            keep = index >= 0
            self.vertical.append((rows[keep], index[keep], np.broadcast_to(coefficient, n)[keep]))
        self.weights.append(np.asarray(weight, dtype=float))
        self.kinds.append(np.full(n, kind, dtype=np.int8))
        self.lifts.append(np.zeros(n) if lift is None else np.asarray(lift, dtype=float))
        self.closing_lifts.append(
            np.zeros(n) if closing_lift is None else np.asarray(closing_lift, dtype=float)
        )
        for cell in cells:
            keep = cell >= 0
            self.cells.append((rows[keep], cell[keep]))
        self.count += n

    def matrix(self, parts, n_unknowns):
        if not parts:
            return sp.csr_matrix((self.count, n_unknowns))
        rows = np.concatenate([p[0] for p in parts])
        cols = np.concatenate([p[1] for p in parts])
        vals = np.concatenate([p[2] for p in parts])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.count, n_unknowns))


def _swap(array: np.ndarray, transpose: bool) -> np.ndarray:
    return array.transpose(1, 0, 2) if transpose else array


def _pad(array: np.ndarray, axis: int, value) -> np.ndarray:
    width = [(0, 0)] * array.ndim
    width[axis] = (1, 1)
    return np.pad(array, width, constant_values=value)


def assemble(
    layout: Layout,
    viscosity: np.ndarray,
    *,
    wall_speed: float,
    slip_top: np.ndarray | float = 0.0,
    slip_bottom: np.ndarray | float = 0.0,
    slip_side: float = 0.0,
    body_force: np.ndarray | None = None,
    outflow: np.ndarray | None = None,
    fiber_viscosity: np.ndarray | None = None,
    compressibility: np.ndarray | None = None,
    eos_pressure: np.ndarray | None = None,
) -> StokesSystem:
    """Assemble the creeping-flow system for one stroke.

    ``viscosity`` (nx, ny, nz) Pa s (read in fluid cells); ``wall_speed`` closing speed
    ``hdot`` >= 0 of the upper mold in m/s; ``slip_top``/``slip_bottom`` Navier slip
    coefficients ``lambda`` in N s/m^3 of the upper/lower mold per column, (nx, ny) or a
    scalar (0: free slip, ``inf``: no slip); ``slip_side`` the same for the side walls;
    ``body_force`` (nx, ny, nz, 3) N/m^3 (bundle forces later); ``outflow`` (nx, ny, nz)
    m^3/s extra outflow demanded of each fluid cell (compaction, overfilled cells);
    ``fiber_viscosity`` (nx, ny, nz, 6, 6) Pa s: the Mandel matrix of the fiber part
    ``V - 2 eta P_dev`` of the viscosity tensor per cell (:func:`fiber_viscosity_matrix`),
    so that ``sigma' = V : D'``. It acts on the
    cell-centred strain rate (normal rates of the cell, shear rates averaged over the
    cell's edges, wall edges included), while the isotropic paste part keeps the staggered
    stencil, which keeps the operator free of checkerboard modes. ``compressibility``
    (nx, ny, nz) m^3/Pa is ``C = V / (K_t dt)`` of a compressible SMC and
    ``eos_pressure`` (nx, ny, nz) Pa its pressure at the current density: the constraint
    rows become ``B u - C q = g + C p_eos`` (backward Euler of the linearised equation of
    state ``dp = K_t d ln rho``).
    """
    dx, dy, _dz = layout.spacing
    nx, ny, _nz = layout.shape
    fluid = layout.fluid
    pidx = layout.pressure_index
    eta = np.where(fluid, np.asarray(viscosity, dtype=float), 0.0)
    validate.positive("viscosity", np.where(fluid, eta, 1.0), "Pa s")  # fluid cells only
    slip_top = np.broadcast_to(np.asarray(slip_top, dtype=float), (nx, ny))
    slip_bottom = np.broadcast_to(np.asarray(slip_bottom, dtype=float), (nx, ny))
    n_u = layout.velocity_size
    n_p = layout.pressure_size
    volume = layout.volume
    height = layout.height
    rows = _Rows()

    ii, jj, kk = np.nonzero(fluid)
    cell = pidx[ii, jj, kk]
    v_cell = volume[ii, jj, kk]
    weight = 2.0 * eta[ii, jj, kk] * v_cell
    # normal strain rates, flux form: D_xx = (A_e u_e - A_w u_w) / V; the top face of a
    # column is the upper mold (w = -hdot, a lift of D_zz)
    normal = [
        [
            (layout.u_index[ii + 1, jj, kk], layout.u_area[ii + 1, jj, kk] / v_cell),
            (layout.u_index[ii, jj, kk], -layout.u_area[ii, jj, kk] / v_cell),
        ],
        [
            (layout.v_index[ii, jj + 1, kk], layout.v_area[ii, jj + 1, kk] / v_cell),
            (layout.v_index[ii, jj, kk], -layout.v_area[ii, jj, kk] / v_cell),
        ],
        [
            (layout.w_index[ii, jj, kk + 1], dx * dy / v_cell),
            (layout.w_index[ii, jj, kk], -dx * dy / v_cell),
        ],
    ]
    top_cell = kk == layout.last[ii, jj]
    closing_zz = np.where(top_cell, -dx * dy / v_cell, 0.0)
    # rows of the deviator D'_aa = D_aa - tr D / 3 (the matrix stress 2 eta D')
    for a in range(3):
        share = [float(a == b) - 1.0 / 3.0 for b in range(3)]
        terms = [(index, share[b] * c) for b in range(3) for index, c in normal[b]]
        closing = share[2] * closing_zz
        rows.add(terms, weight, -1, [cell], lift=wall_speed * closing, closing_lift=closing)

    centre = np.where(layout.is_open, 0.5 * (layout.top + layout.bottom), np.nan)
    loose = loose_cells(layout.fluid, layout.is_open)
    for transpose in (False, True):
        _lateral_rows(
            rows, layout, eta, centre, slip_top, slip_bottom, slip_side, transpose, loose,
            wall_speed,
        )  # fmt: skip
    _in_plane_shear_rows(rows, layout, eta, height, loose)

    E = rows.matrix(rows.entries, n_u)
    weights = np.concatenate(rows.weights)
    kind = np.concatenate(rows.kinds)
    lift = np.concatenate(rows.lifts)
    closing_lift = np.concatenate(rows.closing_lifts)
    if rows.cells:
        crow = np.concatenate([c[0] for c in rows.cells])
        ccol = np.concatenate([c[1] for c in rows.cells])
        cells = sp.csr_matrix((np.ones(crow.size), (ccol, crow)), shape=(n_p, rows.count))
    else:
        cells = sp.csr_matrix((n_p, rows.count))
    if fiber_viscosity is not None:  # the fiber shear-shear terms go onto the edge rows
        fiber = np.asarray(fiber_viscosity, dtype=float)[ii, jj, kk]
        edge_weights, fiber_cells = _staggered_fiber(fiber, v_cell, kind, cells)
        weights = weights + edge_weights
    WE = sp.diags(weights) @ E
    A = (E.T @ WE).tocsr()
    V = rows.matrix(rows.vertical, n_u)
    vertical = (V.T @ sp.diags(weights) @ V).tocsr()
    in_plane_diagonal = A.diagonal() - vertical.diagonal()

    # constraint rows B u = outflow of each fluid cell (m^3/s): V tr D without the lift,
    # from the areas of the normal strain rates (fluid cells are numbered in C order)
    B = _constraint(normal, v_cell, n_p, n_u)
    closing_outflow = np.zeros(n_p)
    closing_outflow[cell] = -closing_zz * v_cell
    g = wall_speed * closing_outflow
    if outflow is not None:
        g[cell] += np.asarray(outflow, dtype=float)[ii, jj, kk]
    C = None
    if compressibility is not None:
        C = np.asarray(compressibility, dtype=float)[ii, jj, kk]
        g[cell] += C * np.asarray(eos_pressure, dtype=float)[ii, jj, kk]
    f = -(E.T @ (weights * lift))
    collocated = None
    if fiber_viscosity is not None:
        average = _cell_average(kind, cells, n_p)
        Ec, lift_c = (average @ E).tocsr(), average @ lift
        block = sp.block_diag(list(fiber_cells * v_cell[:, None, None]), format="csr")
        A = (A + Ec.T @ block @ Ec).tocsr()
        f -= Ec.T @ (block @ lift_c)
        in_plane_diagonal = A.diagonal() - vertical.diagonal()
        collocated = (Ec, lift_c, block, fiber, average)
    if body_force is not None:
        f += _face_forces(layout, np.asarray(body_force, dtype=float))
    columns = _column_ids(layout)
    gradient = _GradientParts(
        normal=normal, normal_lift=wall_speed * closing_zz, terms=rows.gradient,
        lifts=rows.gradient_lifts,
    )  # fmt: skip
    return StokesSystem(
        layout=layout, A=A, B=B, f=f, g=g, E=E, lift=lift, weights=weights, kind=kind,
        cells=cells, vertical=vertical, in_plane_diagonal=in_plane_diagonal, columns=columns,
        viscosity=eta, wall_speed=float(wall_speed), closing_lift=closing_lift,
        closing_outflow=closing_outflow, collocated=collocated, compressibility=C,
        gradient_parts=gradient,
    )  # fmt: skip


_SHEAR_MANDEL = ((0, 5), (1, 4), (2, 3))
"""Shear row kinds (0 xy, 1 xz, 2 yz) and their Mandel indices (sqrt2 D_xy, D_xz, D_yz)."""


def _staggered_fiber(fiber: np.ndarray, volume: np.ndarray, kind: np.ndarray, cells):
    """Split the fiber viscosity of each fluid cell between the staggered edge rows and
    the cell-centred strain rate.

    ``fiber`` (n_p, 6, 6) Pa s Mandel matrices (:func:`fiber_viscosity_matrix`), ``volume``
    (n_p,) m^3, ``kind`` (n_rows,) and ``cells`` (n_p, n_rows) as in :class:`StokesSystem`.
    The dissipation of cell c is ``V_c d.M.d`` with ``d`` its cell-centred Mandel strain
    rate, whose shear components are the means of the cell's edge rows of that component,
    ``d_s = mean(gamma) / sqrt2``. Its same-component shear term ``M_ss d_s^2 = M_ss
    mean(gamma)^2 / 2`` is replaced by ``M_ss mean(gamma^2) / 2``: each of the cell's
    ``n_s`` edge rows of component s gains the weight ``V_c M_ss / (2 n_s)``. So the normal
    terms stay at the cell centres, the shear-shear terms act on every edge's own shear
    rate (an in-plane checkerboard, whose cell mean vanishes, is resisted as a smooth
    shear is), and only the mixed terms use cell means. Since ``mean(gamma^2) >=
    mean(gamma)^2``, the form is at least the cell-centred one: positive semidefinite
    where that one is. Only the positive part of ``M_ss`` moves to the edges (a closure may
    make it slightly negative). Returns the edge weights (n_rows,) Pa s m^3 and the
    matrices (n_p, 6, 6) Pa s left for the cell-centred strain rate."""
    edge_weights = np.zeros(kind.size)
    remaining = fiber.copy()
    for component, mandel in _SHEAR_MANDEL:
        moved = np.clip(fiber[:, mandel, mandel], 0.0, None)
        remaining[:, mandel, mandel] -= moved
        incidence = cells @ sp.diags((kind == component).astype(float))
        count = np.asarray(incidence.sum(axis=1)).ravel()
        share = np.divide(0.5 * moved * volume, count, out=np.zeros(count.size), where=count > 0)
        edge_weights += incidence.T @ share
    return edge_weights, remaining


@dataclass(frozen=True)
class _GradientParts:
    """What :meth:`StokesSystem.velocity_gradient` builds its operator from: ``normal``
    the (unknown, coefficient) pairs per component of the cells' normal rates ``D_aa``
    (cells in pressure order) and ``normal_lift`` (n_p,) 1/s the upper mold's part of
    ``D_zz``; ``terms`` the shear rows' terms tagged with their gradient component
    ``(rows, unknowns, coefficients, 3 i + j)`` and ``lifts`` the rows' lifts
    ``(rows, values, 3 i + j)``."""

    normal: list
    normal_lift: np.ndarray
    terms: list
    lifts: list


def _constraint(normal, volume, n_p, n_u) -> sp.csr_matrix:
    """Constraint block ``B`` (n_p, n_u) m^2: row c holds ``V_c`` times the coefficients
    of the normal strain rates ``D_xx + D_yy + D_zz`` of fluid cell c (``normal``: per
    component, (unknown index, coefficient) pairs over the cells in pressure order)."""
    cell = np.arange(n_p)
    rows, cols, vals = [], [], []
    for index, coefficient in (pair for component in normal for pair in component):
        keep = index >= 0
        rows.append(cell[keep])
        cols.append(index[keep])
        vals.append((coefficient * volume)[keep])
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_p, n_u)
    )


def _lateral_rows(
    rows, layout, eta, centre, slip_top, slip_bottom, slip_side, transpose, loose, wall_speed
):
    """Shear rows in the (lateral, z) plane for u (``transpose=False``) or v, and the
    wall rows of that lateral component (upper/lower mold, side walls) and of w. The walls
    are at rest along the lateral components; along z the stair faces of the upper mold
    move with it (``w_wall = -wall_speed``), all other walls are at rest."""
    dx, dy, _ = layout.spacing
    if transpose:
        dx, dy = dy, dx
    index = _swap(layout.u_index if not transpose else layout.v_index, transpose)
    area = _swap(layout.u_area if not transpose else layout.v_area, transpose)
    face_z = _swap(layout.u_z if not transpose else layout.v_z, transpose)
    w_index = _swap(layout.w_index, transpose)
    fluid = _swap(layout.fluid, transpose)
    is_open = _swap(layout.is_open, transpose)
    pidx = _swap(layout.pressure_index, transpose)
    e = _swap(eta, transpose)
    zc = _swap(centre, transpose)
    first = layout.first.T if transpose else layout.first
    last = layout.last.T if transpose else layout.last
    s_top = slip_top.T if transpose else slip_top
    s_bottom = slip_bottom.T if transpose else slip_bottom
    n0, _n1, _nz = fluid.shape
    plane = 2 if transpose else 1  # shear component code: xz for u, yz for v
    lateral, other = (1, 0) if transpose else (0, 1)  # the component and the other axis

    # interior edges (face i in 1..n0-1, z plane k in 1..nz-1): gamma = du/dz + dw/dx
    quad = (slice(None, -1), slice(1, None))
    corners = [(a, slice(None), c) for c in quad for a in quad]
    near = _swap(loose[1 if transpose else 0] | loose[2], transpose)
    i, j, k = np.nonzero(
        _shear_edges(*([array[c] for c in corners] for array in (fluid, is_open, near)))
    )
    i, k = i + 1, k + 1
    lower_u, upper_u = index[i, j, k - 1], index[i, j, k]
    ok = (lower_u >= 0) & (upper_u >= 0) & (w_index[i, j, k] >= 0) & (w_index[i - 1, j, k] >= 0)
    i, j, k, lower_u, upper_u = i[ok], j[ok], k[ok], lower_u[ok], upper_u[ok]
    dzc = face_z[i, j, k] - face_z[i, j, k - 1]
    eta_edge = 0.25 * (e[i - 1, j, k - 1] + e[i, j, k - 1] + e[i - 1, j, k] + e[i, j, k])
    cells = [pidx[i - 1, j, k - 1], pidx[i, j, k - 1], pidx[i - 1, j, k], pidx[i, j, k]]
    vertical = [(upper_u, 1.0 / dzc), (lower_u, -1.0 / dzc)]
    rows.add(
        [*vertical, (w_index[i, j, k], 1.0 / dx), (w_index[i - 1, j, k], -1.0 / dx)],
        eta_edge * dx * dy * dzc, plane, cells, vertical_terms=vertical,
        derivatives=(3 * lateral + 2,) * 2 + (6 + lateral,) * 2,
    )  # fmt: skip

    # mold walls on the lateral component: upper (level == last) and lower (== first)
    fluid_pad = _pad(fluid, 0, False)
    eta_pad = _pad(e, 0, 0.0)
    pidx_pad = _pad(pidx, 0, -1)
    i, j, k = np.nonzero(index >= 0)
    u = index[i, j, k]
    half = 0.5 * area[i, j, k] / dy
    for level, slip, sign in ((last, s_top, 1.0), (first, s_bottom, -1.0)):
        level_pad = _pad(level, 0, -2)
        slip_pad = _pad(slip, 0, 0.0)
        sides = []
        for side in (i, i + 1):  # the cells on both sides of face i in the padded arrays
            wall = fluid_pad[side, j, k] & (level_pad[side, j] == k)
            sides.append(wall)
        count = sides[0].astype(float) + sides[1]
        eta_wall = np.where(
            count > 0,
            (sides[0] * eta_pad[i, j, k] + sides[1] * eta_pad[i + 1, j, k]) / np.maximum(count, 1),
            0.0,
        )
        lam = np.maximum(
            np.where(sides[0], slip_pad[i, j], 0.0), np.where(sides[1], slip_pad[i + 1, j], 0.0)
        )
        wall_area = dx * dy * count / 2.0
        cells = [
            np.where(s, pidx_pad[side, j, k], -1) for s, side in zip(sides, (i, i + 1), strict=True)
        ]
        _wall_rows(rows, u, half, eta_wall, lam, wall_area, cells, plane, 3 * lateral + 2, sign)

    # side walls of the lateral component (neighbours across the other lateral axis); a
    # closed neighbour cell in an open column is a stair face of a mold surface and takes
    # that mold's slip coefficient (of the fluid cell's column), others the side walls'
    open_pad2 = _pad(_pad(is_open, 0, False), 1, False)
    fluid_pad2 = _pad(_pad(fluid, 0, False), 1, False)
    first_pad2, last_pad2 = (_pad(_pad(level, 0, -1), 1, -1) for level in (first, last))
    s_top_pad, s_bottom_pad = (_pad(slip, 0, 0.0) for slip in (s_top, s_bottom))
    for step in (-1, 1):
        edge = _outlet_mask(layout, transpose, j, step)
        for side in (i, i + 1):  # the cells on both sides of face i in the padded arrays
            wall = ~open_pad2[side, j + 1 + step, k] & fluid_pad2[side, j + 1, k] & ~edge
            slip, _upper = _stair_slip(
                first_pad2[side, j + 1 + step], last_pad2[side, j + 1 + step], k, k,
                s_bottom_pad[side, j], s_top_pad[side, j], slip_side,
            )  # fmt: skip
            wall_area = np.where(wall, 0.5 * dx * area[i, j, k] / dy, 0.0)
            _wall_rows(
                rows, u, np.full(u.size, 0.5 * dy), eta_pad[side, j, k], slip, wall_area, [], 0,
                3 * lateral + other, float(step),
            )  # fmt: skip

    # side walls of w: the column on the other side of the lateral axis is closed (a stair
    # face of a mold surface where that column is open, see above)
    iw, jw, kw = np.nonzero(w_index >= 0)
    ww = w_index[iw, jw, kw]
    for step in (-1, 1):
        neighbour = iw + step
        inside = (neighbour >= 0) & (neighbour < n0)
        nb = np.clip(neighbour, 0, n0 - 1)
        closed = ~inside | (~is_open[nb, jw, kw - 1] & ~is_open[nb, jw, kw])
        side_name = ("y" if transpose else "x") + ("-" if step < 0 else "+")
        if side_name in layout.open_sides:
            closed &= inside
        slip, upper = _stair_slip(
            np.where(inside, first[nb, jw], -1), last[nb, jw], kw - 1, kw,
            s_bottom[iw, jw], s_top[iw, jw], slip_side,
        )  # fmt: skip
        dzc = zc[iw, jw, kw] - zc[iw, jw, kw - 1]
        eta_wall = 0.5 * (e[iw, jw, kw - 1] + e[iw, jw, kw])
        wall_area = np.where(closed, dy * dzc, 0.0)
        cells = [pidx[iw, jw, kw - 1], pidx[iw, jw, kw]]
        closing = np.where(upper, -1.0, 0.0)  # the upper mold moves with w = -hdot
        _wall_rows(
            rows, ww, np.full(ww.size, 0.5 * dx), eta_wall, slip, wall_area, cells, plane,
            6 + lateral, float(step), wall_velocity=wall_speed * closing, closing=closing,
        )  # fmt: skip


def _stair_slip(first, last, k_low, k_high, slip_bottom, slip_top, slip_side):
    """Slip coefficient (N s/m^3) of a wall face against closed neighbour cells at levels
    ``k_low .. k_high`` of a neighbour column with open levels ``first .. last`` (-1: the
    column is closed or outside the grid): a stair face of the lower mold (the levels lie
    below ``first``) takes ``slip_bottom``, one of the upper mold (above ``last``)
    ``slip_top``, of the fluid cell's column; any other closed cell is a side wall
    (``slip_side``). Arrays broadcast. Returns ``(slip, upper)``: ``upper`` (bool) marks
    the stair faces of the upper mold (the wall that moves)."""
    open_column = np.asarray(first) >= 0
    lower = open_column & (np.asarray(k_high) < first)
    upper = open_column & (np.asarray(k_low) > last)
    side = np.broadcast_to(np.asarray(slip_side, dtype=float), np.shape(lower))
    return np.where(lower, slip_bottom, np.where(upper, slip_top, side)), upper


def _outlet_mask(layout: Layout, transpose: bool, j: np.ndarray, step: int) -> np.ndarray:
    """True where the neighbour across the other lateral axis is outside an open side."""
    n1 = layout.shape[0 if transpose else 1]
    name = ("x" if transpose else "y") + ("-" if step < 0 else "+")
    outside = (j + step < 0) | (j + step >= n1)
    return outside & (name in layout.open_sides)


def _wall_rows(
    rows, unknown, distance, eta_wall, slip, wall_area, cells, component, derivative, sign,
    wall_velocity=0.0, closing=0.0,
):  # fmt: skip
    """Wall rows ``gamma = -sign (u - u_wall) / reach``, ``reach = d + eta / lambda``, with
    weight ``eta A reach`` (the Robin term ``beta (u - u_wall)^2 A``) and the lift
    ``sign u_wall / reach``: ``gamma`` is the velocity derivative ``derivative``
    (``3 i + j``: ``d u_i / d x_j``) at the wall, ``sign`` +1 for a wall on the high side
    of the cell along ``x_j`` (``(u_wall - u) / reach``), -1 on its low side; the sign
    matters only where the rows are averaged over a cell (the cell strain rate and
    velocity gradient), not for the dissipation. Per row (arrays of ``unknown``'s shape,
    or scalars): ``distance``
    d (m) from the face to the wall, ``eta_wall`` (Pa s), ``slip`` lambda (N s/m^3),
    ``wall_area`` A (m^2), ``wall_velocity`` u_wall (m/s) the wall's velocity along the
    unknown's component and ``closing`` (m/s per m/s) its part per unit closing speed
    (-1 on the upper mold's faces along z: their traction enters the upper-mold force).
    Rows with zero area or zero slip coefficient add nothing and are skipped."""
    shape = unknown.shape
    slip = np.broadcast_to(np.asarray(slip, dtype=float), shape)
    wall_velocity = np.broadcast_to(np.asarray(wall_velocity, dtype=float), shape)
    closing = np.broadcast_to(np.asarray(closing, dtype=float), shape)
    keep = (wall_area > 0) & (slip > 0) & (eta_wall > 0)
    if not np.any(keep):
        return
    unknown, distance, eta_wall = unknown[keep], distance[keep], eta_wall[keep]
    slip, wall_area = slip[keep], wall_area[keep]
    wall_velocity, closing = wall_velocity[keep], closing[keep]
    cells = [c[keep] for c in cells]
    with np.errstate(divide="ignore"):
        reach = distance + np.where(np.isinf(slip), 0.0, eta_wall / slip)
    terms = [(unknown, -sign / reach)]
    rows.add(
        terms, eta_wall * wall_area * reach, component, cells, lift=sign * wall_velocity / reach,
        vertical_terms=terms, closing_lift=sign * closing / reach, derivatives=(derivative,),
    )  # fmt: skip


def _in_plane_shear_rows(rows, layout, eta, height, loose):
    """Edges (x face i, y face j, level k) whose four cells are fluid:
    ``gamma_xy = du/dy + dv/dx``."""
    dx, dy, _ = layout.spacing
    fluid = layout.fluid
    pidx = layout.pressure_index
    quad = (slice(None, -1), slice(1, None))
    corners = [(a, b) for b in quad for a in quad]
    near = loose[0] | loose[1]
    i, j, k = np.nonzero(
        _shear_edges(*([array[c] for c in corners] for array in (fluid, layout.is_open, near)))
    )
    i, j = i + 1, j + 1
    u_lo, u_hi = layout.u_index[i, j - 1, k], layout.u_index[i, j, k]
    v_lo, v_hi = layout.v_index[i - 1, j, k], layout.v_index[i, j, k]
    ok = (u_lo >= 0) & (u_hi >= 0) & (v_lo >= 0) & (v_hi >= 0)
    i, j, k = i[ok], j[ok], k[ok]
    u_lo, u_hi, v_lo, v_hi = u_lo[ok], u_hi[ok], v_lo[ok], v_hi[ok]
    corners = [(i - 1, j - 1), (i, j - 1), (i - 1, j), (i, j)]
    eta_edge = 0.25 * sum(eta[a, b, k] for a, b in corners)
    h_edge = 0.25 * sum(height[a, b, k] for a, b in corners)
    cells = [pidx[a, b, k] for a, b in corners]
    rows.add(
        [(u_hi, 1.0 / dy), (u_lo, -1.0 / dy), (v_hi, 1.0 / dx), (v_lo, -1.0 / dx)],
        eta_edge * dx * dy * h_edge, 0, cells, derivatives=(1, 1, 3, 3),
    )  # fmt: skip


def _shear_edges(fluid: list[np.ndarray], is_open: list[np.ndarray], loose: list[np.ndarray]):
    """Edges that carry a shear rate, from the flags of their four cells (lists of four
    arrays of one shape): ``fluid``, ``is_open`` and ``loose`` (a fluid cell with air on
    both sides along one of the edge plane's axes, :func:`_loose_cells`).

    An edge inside the SMC (four fluid cells) carries its shear rate with its whole control
    volume. An edge on a flat free surface (two fluid cells) carries none, the
    zero-traction condition of the surface, and neither does an edge where a mold closes a
    cell (the wall rows carry the friction there). An edge at a re-entrant corner of the
    free surface (three fluid cells and one open air cell) carries its shear rate only
    where one of its cells is loose, with the three quarters of its control volume that
    are fluid (the callers' weight ``eta_edge = sum(eta) / 4`` over the fluid cells): that
    ties the loose cell to the SMC and removes its zero-energy mode, and leaves the
    operator unchanged everywhere else (all corner edges, tried on the 3D press
    rheometer, raised the force spikes where front columns turn fluid from 2.7 % to
    3.9 %)."""
    count = sum(f.astype(np.int8) for f in fluid)
    corner = (count == 3) & np.logical_and.reduce(is_open) & np.logical_or.reduce(loose)
    return (count == 4) | corner


def _cell_average(kind, cells, n_p):
    """Sparse (6 n_p, n_rows) map from the rows (``E u + lift``) to the cell-centred
    Mandel strain rate, rows interleaved per cell: the cell's normal rows, then each shear
    component as the mean of its edge rows around the cell (engineering shear / sqrt2 =
    sqrt2 D_ij)."""
    n_rows = kind.size
    normal = sp.eye(n_p, n_rows, k=0, format="csr")
    blocks = [normal, sp.eye(n_p, n_rows, k=n_p, format="csr"), sp.eye(n_p, n_rows, k=2 * n_p)]
    for component in (2, 1, 0):  # yz, xz, xy
        incidence = cells @ sp.diags((kind == component).astype(float))
        count = np.asarray(incidence.sum(axis=1)).ravel()
        scale = sp.diags(np.divide(1.0, count, out=np.zeros(n_p), where=count > 0) / np.sqrt(2))
        blocks.append(scale @ incidence)
    stacked = sp.vstack(blocks, format="csr")  # component-major
    order = (np.arange(6)[None, :] * n_p + np.arange(n_p)[:, None]).ravel()
    return stacked[order]


_GRADIENT_PLANE = {1: 0, 3: 0, 2: 1, 6: 1, 5: 2, 7: 2}
"""Off-diagonal gradient components ``3 i + j`` and their shear row kinds (0 xy, 1 xz,
2 yz)."""


def _gradient_operator(parts: _GradientParts, kind: np.ndarray, cells, n_u: int):
    """Sparse operator (9 n_p, n_u) 1/s per m/s and lift (9 n_p,) 1/s of
    :meth:`StokesSystem.velocity_gradient`, rows interleaved per cell (``L_ij`` at
    ``9 c + 3 i + j``)."""
    n_p, n_rows = cells.shape
    cell = np.arange(n_p)
    blocks, lifts = [], []
    rows = np.concatenate([t[0] for t in parts.terms]) if parts.terms else np.zeros(0, int)
    cols = np.concatenate([t[1] for t in parts.terms]) if parts.terms else np.zeros(0, int)
    vals = np.concatenate([t[2] for t in parts.terms]) if parts.terms else np.zeros(0)
    tags = np.concatenate([np.full(t[0].size, t[3]) for t in parts.terms]) if parts.terms else (
        np.zeros(0, int)
    )  # fmt: skip
    lift_rows = np.concatenate([t[0] for t in parts.lifts]) if parts.lifts else np.zeros(0, int)
    lift_vals = np.concatenate([t[1] for t in parts.lifts]) if parts.lifts else np.zeros(0)
    lift_tags = (
        np.concatenate([np.full(t[0].size, t[2]) for t in parts.lifts])
        if parts.lifts
        else np.zeros(0, int)
    )
    averages = {}
    for component in range(3):
        incidence = cells @ sp.diags((kind == component).astype(float))
        count = np.asarray(incidence.sum(axis=1)).ravel()
        scale = np.divide(1.0, count, out=np.zeros(n_p), where=count > 0)
        averages[component] = (sp.diags(scale) @ incidence).tocsr()
    for tag in range(9):
        i, j = divmod(tag, 3)
        if i == j:
            pairs = parts.normal[i]
            keep = [index >= 0 for index, _ in pairs]
            block = sp.csr_matrix(
                (
                    np.concatenate([np.broadcast_to(c, k.shape)[k] for (_, c), k in zip(pairs,
                                    keep, strict=True)]),
                    (np.concatenate([cell[k] for k in keep]),
                     np.concatenate([index[k] for (index, _), k in zip(pairs, keep,
                                     strict=True)])),
                ),
                shape=(n_p, n_u),
            )  # fmt: skip
            blocks.append(block)
            lifts.append(parts.normal_lift if i == 2 else np.zeros(n_p))
            continue
        mine = tags == tag
        rates = sp.csr_matrix((vals[mine], (rows[mine], cols[mine])), shape=(n_rows, n_u))
        lift = np.bincount(lift_rows[lift_tags == tag], weights=lift_vals[lift_tags == tag],
                           minlength=n_rows)  # fmt: skip
        average = averages[_GRADIENT_PLANE[tag]]
        blocks.append(average @ rates)
        lifts.append(average @ lift)
    stacked = sp.vstack(blocks, format="csr")  # component-major
    order = (np.arange(9)[None, :] * n_p + np.arange(n_p)[:, None]).ravel()
    return stacked[order], np.concatenate(lifts)[order]


def _face_forces(layout: Layout, body_force: np.ndarray) -> np.ndarray:
    """Body force density (nx, ny, nz, 3) N/m^3 on the face unknowns in N: the mean of
    the two cells (fluid ones) times the face's control volume."""
    n_u = layout.velocity_size
    out = np.zeros(n_u)
    fluid = layout.fluid
    for component, (index, axis) in enumerate(
        ((layout.u_index, 0), (layout.v_index, 1), (layout.w_index, 2))
    ):
        density = np.where(fluid, body_force[..., component] * layout.volume, 0.0)
        padded = _pad(density, axis, 0.0)
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis] = slice(None, -1)
        hi[axis] = slice(1, None)
        share = 0.5 * (padded[tuple(lo)] + padded[tuple(hi)])
        on = index >= 0
        out[index[on]] = share[on]
    return out


def _column_ids(layout: Layout) -> np.ndarray:
    """Id of the vertical column of faces each unknown belongs to (u and v faces of the
    same lateral position share a column; every w unknown is its own column)."""
    ids = []
    offset = 0
    for index in (layout.u_index, layout.v_index):
        n0, n1, _nz = index.shape
        column = np.broadcast_to(
            (np.arange(n0)[:, None] * n1 + np.arange(n1)[None, :])[..., None], index.shape
        )
        on = index >= 0
        ids.append((index[on], offset + column[on]))
        offset += n0 * n1
    on = layout.w_index >= 0
    ids.append((layout.w_index[on], offset + np.arange(int(on.sum()))))
    result = np.empty(layout.velocity_size, dtype=np.int64)
    for index, column in ids:
        result[index] = column
    return result
