"""Heat fit (thesis 7.1.1): transverse conductivity and gap conductance of a stack on a
heated plate.

Model: the 1D conduction problem (7.1) ``rho c_p dT/dt = kappa d2T/dz2`` on
``0 < z < D_s`` with the boundary conditions (7.2): heat exchange with the plate at
``T_M`` through the gap conductance, ``kappa dT/dz = -k_T (T_M - T)`` at ``z = 0``, and an
insulated top, ``dT/dz = 0`` at ``z = D_s``: :func:`smcsim.rheology.thermal.conduction_1d`
with ``lower_gap_conductance = k_T`` and ``upper_gap_conductance = 0``, the uniform initial
temperature ``T_0``. ``rho`` and ``c_p`` are given (the temperatures depend on
``kappa / (rho c_p)`` and ``k_T / (rho c_p)``); ``kappa`` and ``k_T`` are fitted to the
sensor temperatures, residual ``T_model(t_i, z_s) - T_measured`` in K for every row and
used sensor.

Sensor readings: the finite volume cell values interpolated linearly in ``z`` between the
cell centres and the two faces; the plate face temperature follows from the face heat flux
``q`` into the charge, ``T(0) = T_1 + q dz / (2 kappa)`` (the half-cell conductance of the
scheme), the insulated face takes its cell's value.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smcsim.characterization.config import HeatConfig
from smcsim.characterization.data import DataError, Table
from smcsim.characterization.fitting import FitResult, fit
from smcsim.rheology.thermal import ThermalProperties, conduction_1d

__all__ = ["HeatFit", "fit_heat", "sensor_temperatures"]

UNITS = {"conductivity": "W/(m K)", "gap_conductance": "W/(m^2 K)"}


def sensor_temperatures(
    times: np.ndarray,
    positions: np.ndarray,
    *,
    thickness: float,
    properties: ThermalProperties,
    plate_temperature: float,
    initial_temperature: float,
    cells: int = 64,
) -> np.ndarray:
    """Temperatures (K) ``(n_times, n_sensors)`` at the heights ``positions (n_sensors,)``
    (m above the plate, in [0, thickness]) and ``times (n_times,)`` (s, from the contact
    with the plate) of the stack of ``thickness`` D_s on a plate at ``plate_temperature``
    with an insulated top, thesis (7.1), (7.2), from
    :func:`smcsim.rheology.thermal.conduction_1d` (gap conductance
    ``properties.gap_conductance`` to the plate, 0 to the top). The time step is at most
    the smallest interval of ``times``, the solver's own default and the cell's diffusion
    time ``dz^2 rho c_p / kappa``, which resolves the steep early profile near the plate
    (with 64 cells and 0.5 s samples the first sample is then within 0.3 K of the
    eigenfunction series, against 1.8 K with the sample interval as the step). At
    ``t = 0`` every sensor reads ``initial_temperature``."""
    times = np.asarray(times, dtype=float)
    steps = np.diff(np.concatenate([[0.0], times]))
    smallest = float(np.min(steps[steps > 0.0])) if np.any(steps > 0.0) else None
    diffusivity = properties.diffusivity
    dz = thickness / cells
    default = min(thickness**2 / (np.pi * diffusivity * cells), dz**2 / diffusivity)
    solution = conduction_1d(
        times,
        thickness=thickness,
        properties=properties,
        initial_temperature=initial_temperature,
        lower_mold_temperature=plate_temperature,
        lower_gap_conductance=properties.gap_conductance,
        upper_gap_conductance=0.0,
        cells=cells,
        max_time_step=min(default, smallest) if smallest else default,
    )
    plate_face = solution.temperatures[:, 0] + solution.lower_heat_flux * dz / (
        2.0 * properties.conductivity
    )
    top_face = solution.temperatures[:, -1]
    z = np.concatenate([[0.0], solution.normalized_cell_centres * thickness, [thickness]])
    profile = np.column_stack([plate_face, solution.temperatures, top_face])
    # linear interpolation in z of every time's profile at the sensor heights
    index = np.clip(np.searchsorted(z, positions) - 1, 0, z.size - 2)
    weight = (np.asarray(positions) - z[index]) / (z[index + 1] - z[index])
    sensors = profile[:, index] * (1.0 - weight) + profile[:, index + 1] * weight
    # at t = 0 the initial condition itself (the face reconstruction from the flux would
    # show the discrete start's jump at the plate)
    sensors[times == 0.0] = initial_temperature
    return sensors


@dataclass
class HeatFit:
    """The heat fit: ``result``; ``times (n,)`` s; ``sensors`` names and ``positions`` m
    of all sensors, ``used`` flags; ``measured``, ``fitted (n, n_sensors)`` K; the
    ``initial_temperature`` K used; ``config``."""

    result: FitResult
    times: np.ndarray
    sensors: list[str]
    positions: np.ndarray
    used: np.ndarray
    measured: np.ndarray
    fitted: np.ndarray
    initial_temperature: float
    config: HeatConfig
    kind: str = "heat"

    def material(self) -> dict:
        """The ``[material]`` table for a case: density and ``thermal``."""
        s, v = self.config.setup, self.result.values
        return {
            "density": s.density,
            "thermal": {
                "conductivity": v["conductivity"],
                "heat_capacity": s.heat_capacity,
                "gap_conductance": v["gap_conductance"],
            },
        }

    def summary(self) -> dict:
        """Kind-specific entries of ``fit.json``."""
        return {
            "sensors": {
                name: {"position_m": float(z), "used": bool(u)}
                for name, z, u in zip(self.sensors, self.positions, self.used, strict=True)
            },
            "initial_temperature_K": self.initial_temperature,
            "residual_unit": "K",
            "rms_residual_K": float(np.sqrt(np.mean(self.result.residuals**2))),
        }

    def plot(self, folder: Path) -> list[Path]:
        from smcsim.characterization.report import plot_heat

        return [plot_heat(self, folder / "heat.png")]


def fit_heat(table: Table, config: HeatConfig) -> HeatFit:
    """Fit ``conductivity`` and ``gap_conductance`` (module docstring) to ``table``: a
    time column (``config.setup.time_column``) and one temperature column per sensor of
    ``config.sensors`` (every sensor must be in the data; no other column may be)."""
    s = config.setup
    names = list(config.sensors)
    table.check_known([s.time_column, *names])
    times = table.time(s.time_column)
    if times[0] < 0.0:
        raise DataError(
            f"{table.path}: column '{s.time_column}', row {table.line(0)}: time "
            f"{float(times[0])!r} s is before the contact with the plate (expected >= 0 s)"
        )
    measured = np.column_stack([table.column(name, "temperature") for name in names])
    positions = np.array([config.sensors[name] for name in names])
    used = np.array([name not in config.exclude for name in names])
    initial = (
        s.initial_temperature
        if s.initial_temperature is not None
        else float(np.mean(measured[0, used]))
    )

    def model(values: dict[str, float], which: np.ndarray) -> np.ndarray:
        properties = ThermalProperties(
            density=s.density,
            heat_capacity=s.heat_capacity,
            conductivity=values["conductivity"],
            gap_conductance=values["gap_conductance"],
        )
        return sensor_temperatures(
            times,
            positions[which],
            thickness=s.thickness,
            properties=properties,
            plate_temperature=s.plate_temperature,
            initial_temperature=initial,
            cells=s.cells,
        )

    def residual(values: dict[str, float]) -> np.ndarray:
        return (model(values, used) - measured[:, used]).ravel()

    parameters = [getattr(config.parameters, k).parameter(k, UNITS[k]) for k in UNITS]
    options = config.fit
    result = fit(
        residual,
        parameters,
        loss=options.loss,
        f_scale=options.f_scale,
        max_evaluations=options.max_evaluations,
    )
    fitted = model(result.values, np.ones(len(names), dtype=bool))
    return HeatFit(result, times, names, positions, used, measured, fitted, initial, config)
