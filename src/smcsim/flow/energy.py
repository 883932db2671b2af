"""Heat in the SMC: conduction with gap conductance to the molds, viscous heating.

Energy balance of the SMC (thesis 4.3, 4.10; 7.1, 7.2), ``rho c_p`` constant:

    rho c_p (dT/dt + u . grad T) = div(kappa grad T) + eta gamma_dot^2

with the heat flux ``q = k_T (T_mold - T)`` (gap conductance ``k_T``, W/(m^2 K)) through
the mold surfaces that the SMC touches. Advection is done by the flow solver (the energy
moves with the SMC volume, donor-cell, so it is conserved with it); here conduction,
operator-split: implicit through the thickness (per column, a tridiagonal solve, since
the gap is thin: dz^2 / alpha ~ 1 s), explicit in plane (dx^2 / alpha ~ 40 s at 2.5 mm,
far above any step). Only cells that hold SMC conduct; their heat capacity is that of
their SMC, ``rho c_p V_smc``; air is an insulator. The free surface and the side walls
are adiabatic.
"""

from __future__ import annotations

import numpy as np

from smcsim.flow.layout import Layout
from smcsim.flow.linear import tridiagonal_solve
from smcsim.rheology.thermal import ThermalProperties

__all__ = ["conduct", "viscous_heat"]


def _wall_conductance(properties: ThermalProperties, half_height: np.ndarray) -> np.ndarray:
    """Conductance per area W/(m^2 K) from the mold to a cell centre: the gap conductance
    in series with half the cell, ``1 / (1 / k_T + (h / 2) / kappa)``."""
    resistance = half_height / properties.conductivity
    if np.isfinite(properties.gap_conductance):
        resistance = resistance + 1.0 / properties.gap_conductance
    return 1.0 / resistance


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
    cells and their effective heights at the end of the step. Conserves the energy up
    to the heat exchanged with the molds (backward Euler through the thickness, forward
    Euler in plane)."""
    dx, dy, _ = layout.spacing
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
    wall = np.zeros(T.shape)
    wall += np.where(bottom, _wall_conductance(properties, 0.5 * height) * dx * dy, 0.0)
    wall += np.where(top, _wall_conductance(properties, 0.5 * height) * dx * dy, 0.0)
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
    the energy variable ``T V_smc`` of the flow solver), (nx, ny, nz)."""
    fields = solution.cell_fields()
    layout = solution.layout
    power = fields["viscosity"] * fields["shear_rate"] ** 2 * layout.volume  # W
    return np.where(layout.fluid, power, 0.0) / (properties.density * properties.heat_capacity)
