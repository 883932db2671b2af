"""Heat in the SMC: conduction with gap conductance to the molds, viscous heating.

Energy balance of the SMC (thesis 4.3, 4.10; 7.1, 7.2), ``rho c_p`` constant:

    rho c_p (dT/dt + u . grad T) = div(kappa grad T) + eta gamma_dot^2

with the heat flux ``q = k_T (T_mold - T)`` (gap conductance ``k_T``, W/(m^2 K)) through
every mold surface that the SMC touches: the lower and upper mold under and over each
column, and the vertical mold faces (:func:`mold_face_areas`): the grid's side walls
(unless that side is an open outlet), the faces of closed neighbour columns (outline,
rib walls) and the stair faces where a neighbour column's cavity ends above or below
the cell (rib and dome flanks, steps). Advection is done by the flow solver (the energy
moves with the SMC volume, donor-cell, so it is conserved with it); here conduction,
operator-split: implicit through the thickness (per column, a tridiagonal solve, since
the gap is thin: dz^2 / alpha ~ 1 s) with the exchange with all molds on its diagonal,
explicit in plane between SMC cells (dx^2 / alpha ~ 40 s at 2.5 mm, far above any
step). Only cells that hold SMC conduct; their heat capacity is that of their SMC,
``rho c_p V_smc``; air is an insulator, and the free surface is adiabatic.
"""

from __future__ import annotations

import numpy as np

from smcsim.core.tridiagonal import tridiagonal_solve
from smcsim.flow.layout import SIDES, Layout
from smcsim.rheology.thermal import ThermalProperties

__all__ = ["conduct", "mold_face_areas", "viscous_heat"]


def _wall_conductance(properties: ThermalProperties, half_width) -> np.ndarray:
    """Conductance per area W/(m^2 K) from the mold to a cell centre at the distance
    ``half_width`` m (array or scalar): the gap conductance in series with the half cell,
    ``1 / (1 / k_T + half_width / kappa)``."""
    resistance = half_width / properties.conductivity
    if np.isfinite(properties.gap_conductance):
        resistance = resistance + 1.0 / properties.gap_conductance
    return 1.0 / resistance


def mold_face_areas(layout: Layout) -> np.ndarray:
    """Areas of the lateral cell faces that are mold, (4, nx, ny, nz) m^2, in the order
    of the sides ``("x-", "x+", "y-", "y+")``; 0 at closed cells.

    The x face of an open cell with the effective extent ``[b, t]`` (``layout.bottom``,
    ``layout.top``) is mold over the part of ``[b, t]`` that lies outside the cavity
    ``[z_lower, z_upper]`` of the neighbour column (its lowest cell's bottom to its highest
    cell's top, the merged partial cells included), times ``dy``; for y faces times
    ``dx``. A closed neighbour column (mold outline, the wall of a rib or of a flat box)
    makes the whole face mold, a neighbour column whose cavity ends inside ``[b, t]`` (a
    step of either mold: rib and dome flanks) the exposed part of it. Beyond the grid the
    side is a mold wall, unless it is an open outlet (``layout.open_sides``): then no face
    of it is mold. Where the neighbour's cavity is open the face is SMC, air or outlet,
    never mold, whatever level of the neighbour column holds that part.
    """
    dx, dy, _ = layout.spacing
    is_open = layout.is_open
    bottom = np.where(is_open, layout.bottom, 0.0)
    top = np.where(is_open, layout.top, 0.0)
    height = top - bottom
    has = layout.first >= 0
    level = np.maximum(layout.first, 0)[..., None]
    lowest = np.take_along_axis(layout.bottom, level, axis=-1)[..., 0]
    level = np.maximum(layout.last, 0)[..., None]
    highest = np.take_along_axis(layout.top, level, axis=-1)[..., 0]
    # closed column: an empty cavity (inf, -inf); open outlet: one without end (-inf, inf)
    cavity = np.stack([np.where(has, lowest, np.inf), np.where(has, highest, -np.inf)])
    areas = np.zeros((4, *is_open.shape))
    for side, name in enumerate(SIDES):
        axis, step = divmod(side, 2)
        outside = (-np.inf, np.inf) if name in layout.open_sides else (np.inf, -np.inf)
        edge = [(0, 0), (0, 0)]
        edge[axis] = (1, 0) if step == 0 else (0, 1)  # the column beyond the grid
        window = [slice(None), slice(None)]
        window[axis] = slice(None, -1) if step == 0 else slice(1, None)  # the neighbour
        low, high = (
            np.pad(cavity[n], edge, constant_values=outside[n])[tuple(window)][..., None]
            for n in range(2)
        )
        shared = np.clip(np.minimum(top, high) - np.maximum(bottom, low), 0.0, None)
        width = dy if axis == 0 else dx
        areas[side] = np.where(is_open, (height - np.minimum(shared, height)) * width, 0.0)
    return areas


def conduct(
    temperature: np.ndarray,
    smc_volume: np.ndarray,
    layout: Layout,
    dt: float,
    properties: ThermalProperties,
    mold_temperature: float,
) -> np.ndarray:
    """Temperature (nx, ny, nz) K after ``dt`` s of conduction (module docstring).

    ``temperature`` K and ``smc_volume`` m^3 per cell (nx, ny, nz); ``layout`` the open
    cells and their effective heights at the end of the step. Every mold face of a cell
    holding SMC passes ``G (T_mold - T)`` W, ``G = A / (1 / k_T + (d / 2) / kappa)`` with
    ``d`` the cell's size across the face (its effective height at the lower and upper
    mold, ``dx`` or ``dy`` at a lateral face) and ``A`` the face's mold area: ``dx dy``
    at the lower and upper mold, :func:`mold_face_areas` times the cell's fill
    ``min(V_smc / V, 1)`` (1 in fluid cells) at the lateral faces. Conserves the energy
    up to the heat exchanged with the molds (backward Euler through the thickness and
    with the molds, forward Euler in plane)."""
    dx, dy, dz = layout.spacing
    kappa = properties.conductivity
    capacity = properties.density * properties.heat_capacity * smc_volume  # J/K
    has = (smc_volume > 0) & layout.is_open
    T = np.where(has, temperature, mold_temperature)
    height = layout.height
    centre = np.where(layout.is_open, 0.5 * (layout.top + layout.bottom), 0.0)

    # explicit in-plane conduction between neighbours holding SMC
    heat = np.zeros(T.shape)
    for axis, (area, length) in enumerate(((layout.u_area, dx), (layout.v_area, dy))):
        inner = [slice(None)] * 3
        inner[axis] = slice(1, -1)
        low = [slice(None)] * 3
        high = [slice(None)] * 3
        low[axis] = slice(None, -1)
        high[axis] = slice(1, None)
        low, high = tuple(low), tuple(high)
        both = has[low] & has[high]
        flow = np.where(both, kappa * area[tuple(inner)] / length * (T[high] - T[low]), 0.0)
        heat[low] += flow
        heat[high] -= flow

    # implicit through the thickness, with the molds where the SMC touches them
    nx, ny, nz = T.shape
    vertical = np.zeros((nx, ny, nz + 1))  # conductance W/K between level k - 1 and k
    both = has[:, :, :-1] & has[:, :, 1:]
    distance = np.where(both, centre[:, :, 1:] - centre[:, :, :-1], 1.0)
    vertical[:, :, 1:-1] = np.where(both, kappa * dx * dy / distance, 0.0)
    k = np.arange(nz)
    bottom = has & (k == layout.first[..., None])
    top = has & (k == layout.last[..., None])
    lid = _wall_conductance(properties, 0.5 * np.where(has, height, dz)) * dx * dy
    wall = np.where(bottom, lid, 0.0) + np.where(top, lid, 0.0)
    sides = mold_face_areas(layout)
    fill = np.divide(smc_volume, layout.volume, out=np.zeros(T.shape), where=layout.volume > 0)
    fill = np.where(layout.fluid, 1.0, np.clip(fill, 0.0, 1.0))
    lateral = _wall_conductance(properties, 0.5 * dx) * (sides[0] + sides[1])
    lateral = lateral + _wall_conductance(properties, 0.5 * dy) * (sides[2] + sides[3])
    wall += np.where(has, lateral * fill, 0.0)
    inertia = np.where(has, capacity / dt, 1.0)
    diagonal = inertia + vertical[:, :, :-1] + vertical[:, :, 1:] + wall
    lower = -vertical[:, :, :-1]
    upper = -vertical[:, :, 1:]
    rhs = np.where(has, inertia * T + heat + wall * mold_temperature, T)
    solved = tridiagonal_solve(
        lower.reshape(-1, nz), diagonal.reshape(-1, nz), upper.reshape(-1, nz),
        rhs.reshape(-1, nz),
    ).reshape(T.shape)  # fmt: skip
    return np.where(has, solved, temperature)


def viscous_heat(solution, properties: ThermalProperties) -> np.ndarray:
    """Viscous heating ``eta gamma_dot^2 V / (rho c_p)`` per cell in K m^3/s (the rate of
    the energy variable ``T V_smc`` of the flow solver), (nx, ny, nz); with fibers, plus
    their dissipation ``d.M.d V`` at the cell-centred Mandel strain rate d (M the fiber
    part of the viscosity tensor, :func:`smcsim.flow.stokes.fiber_viscosity_matrix`)."""
    fields = solution.cell_fields()
    layout = solution.layout
    power = fields["viscosity"] * fields["shear_rate"] ** 2 * layout.volume  # W
    system = solution.system
    if system.collocated is not None:  # the fibers' part d':M:d' V at the cell strain rate
        d = system.cell_strain(solution.u)
        fiber = np.einsum("ci,cij,cj->c", d, system.collocated[3], d)
        power[layout.fluid] += fiber * layout.volume[layout.fluid]
    return np.where(layout.fluid, power, 0.0) / (properties.density * properties.heat_capacity)
