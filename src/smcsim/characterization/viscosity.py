"""Paste viscosity fit (thesis 7.1.2): Cross-WLF to plate-plate data at several
temperatures and specimens.

Model: :func:`smcsim.rheology.paste.cross_wlf` (physics.md section 2, the model every
solver runs): ``eta = eta0(T) / (1 + (eta0 gamma_eff / tau_star)^(1 - n))``,
``eta0 = D1 exp(-A1 (T - T_star) / (A2 + T - T_star))``, ``gamma_eff = max(gamma_dot,
shear_rate_min)``.

Error (``error = "normalized"``, the thesis's): the measurements are grouped by temperature
(within ``temperature_tolerance``); for each group ``g`` the normalized least-squares error
``E_g = sum_{i in g} (eta(T_i, gamma_i) - eta_i)^2 / sum_{i in g} eta_i^2``, all specimens of
the temperature together, and the fit minimises ``sum_g E_g``: the residuals are
``r_i = (eta_model_i - eta_i) / sqrt(sum_{j in g} eta_j^2)``. Each temperature weighs the
same although the viscosities differ by decades between 20 C and 80 C. ``error = "log"``
minimises ``sum (ln eta_model - ln eta)^2`` instead (the objective of
:func:`smcsim.rheology.paste.fit_cross_wlf`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smcsim.characterization.config import ViscosityConfig
from smcsim.characterization.data import DataError, Table
from smcsim.characterization.fitting import FitResult, fit
from smcsim.rheology.paste import cross_wlf

__all__ = ["ViscosityFit", "fit_viscosity", "temperature_groups"]

UNITS = {
    "D1": "Pa s",
    "A1": "-",
    "A2": "K",
    "T_star": "K",
    "n": "-",
    "tau_star": "Pa",
    "shear_rate_min": "1/s",
}


def temperature_groups(temperature: np.ndarray, tolerance: float) -> np.ndarray:
    """Group index ``(m,)`` of every measurement: sorted temperatures (K) that follow each
    other within ``tolerance`` (K) form one group, numbered from the coldest."""
    order = np.argsort(temperature, kind="stable")
    sorted_t = temperature[order]
    starts = np.concatenate([[True], np.diff(sorted_t) > tolerance])
    groups = np.empty(temperature.size, dtype=int)
    groups[order] = np.cumsum(starts) - 1
    return groups


def _model(values: dict[str, float], temperature: np.ndarray, rate: np.ndarray) -> np.ndarray:
    return cross_wlf(
        temperature,
        rate,
        values["D1"],
        values["A1"],
        values["A2"],
        values["T_star"],
        values["n"],
        values["tau_star"],
        values["shear_rate_min"],
    )


@dataclass
class ViscosityFit:
    """The viscosity fit: ``result``; measured ``temperature`` K, ``shear_rate`` 1/s,
    ``viscosity`` Pa s ``(m,)``, ``specimen`` (m,) or None, ``groups`` (m,) and the
    ``group_temperatures`` K; ``fitted`` viscosities Pa s ``(m,)``; ``config``."""

    result: FitResult
    temperature: np.ndarray
    shear_rate: np.ndarray
    viscosity: np.ndarray
    specimen: np.ndarray | None
    groups: np.ndarray
    group_temperatures: np.ndarray
    fitted: np.ndarray
    config: ViscosityConfig
    kind: str = "viscosity"

    def model(self, temperature: np.ndarray, shear_rate: np.ndarray) -> np.ndarray:
        """The fitted Cross-WLF viscosity (Pa s), broadcast."""
        return _model(self.result.values, temperature, shear_rate)

    def material(self) -> dict:
        """The ``[material]`` table for a case: ``viscosity`` (Cross-WLF)."""
        return {"viscosity": {"model": "cross_wlf", **self.result.values}}

    def summary(self) -> dict:
        """Kind-specific entries of ``fit.json``: the error and the error per temperature."""
        errors = {}
        for g, T in enumerate(self.group_temperatures):
            mine = self.groups == g
            errors[f"{T:.2f} K"] = float(
                np.sum((self.fitted[mine] - self.viscosity[mine]) ** 2)
                / np.sum(self.viscosity[mine] ** 2)
            )
        return {
            "error": self.config.error,
            "residual_unit": "-",
            "normalized_error_per_temperature": errors,
            "temperatures_K": self.group_temperatures.tolist(),
        }

    def plot(self, folder: Path) -> list[Path]:
        from smcsim.characterization.report import plot_viscosity

        return [plot_viscosity(self, folder / "viscosity.png")]


def fit_viscosity(table: Table, config: ViscosityConfig) -> ViscosityFit:
    """Fit the Cross-WLF parameters of ``config.parameters`` with ``fit = true`` (module
    docstring) to the temperature, shear rate and viscosity columns of ``table``."""
    c = config.columns
    known = [c.temperature, c.shear_rate, c.viscosity] + ([c.specimen] if c.specimen else [])
    table.check_known(known)
    temperature = table.column(c.temperature, "temperature")
    rate = table.column(c.shear_rate, "rate")
    viscosity = table.column(c.viscosity, "viscosity")
    for name, values in ((c.shear_rate, rate), (c.viscosity, viscosity)):
        if np.any(values <= 0.0):
            k = int(np.argmax(values <= 0.0))
            raise DataError(
                f"{table.path}: column {name!r}, row {table.line(k)}: {float(values[k])!r} is not "
                "positive (expected > 0)"
            )
    specimen = (
        table.column(c.specimen, "dimensionless")
        if c.specimen and c.specimen in table.columns
        else None
    )
    groups = temperature_groups(temperature, config.temperature_tolerance)
    count = int(groups.max()) + 1
    group_t = np.array([temperature[groups == g].mean() for g in range(count)])
    norms = np.sqrt(np.bincount(groups, weights=viscosity**2))[groups]
    parameters = [getattr(config.parameters, k).parameter(k, UNITS[k]) for k in UNITS]
    lowest = float(temperature.min())

    def residual(values: dict[str, float]) -> np.ndarray:
        if values["A2"] + lowest - values["T_star"] <= 0.0:
            # outside the WLF range: a large, finite residual steers the solver back
            return np.full(temperature.size, 1e3)
        model = _model(values, temperature, rate)
        if config.error == "log":
            return np.log(model) - np.log(viscosity)
        return (model - viscosity) / norms

    options = config.fit
    result = fit(
        residual,
        parameters,
        loss=options.loss,
        f_scale=options.f_scale,
        max_evaluations=options.max_evaluations,
    )
    fitted = _model(result.values, temperature, rate)
    return ViscosityFit(
        result, temperature, rate, viscosity, specimen, groups, group_t, fitted, config
    )
