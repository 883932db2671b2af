"""Equation of state of the SMC (thesis 7.1.3): pressure from the volumetric Hencky strain.

``de = ln(rho0 / rho)`` (negative in compression), ``p = p(de)`` in Pa.

* :class:`LinearEOS` [smcsim choice, Tables A.3 - A.5]: ``p = -K0 de`` with
  ``K0 = 190 MPa``.
* :class:`TabulatedEOS`: a measured compaction curve ``(de_i, p_i)``, linear
  interpolation inside the table and linear extrapolation with the end segments outside.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from smcsim.core import validate

__all__ = ["LinearEOS", "TabulatedEOS", "volumetric_strain"]


def volumetric_strain(density: np.ndarray, reference_density: float) -> np.ndarray:
    """Volumetric Hencky strain ``de = ln(rho0 / rho)`` (dimensionless), density in kg/m^3."""
    density = np.asarray(density, dtype=float)
    if reference_density <= 0.0:
        raise validate.error(
            "reference_density", reference_density, "not positive", "> 0 kg/m^3", "kg/m^3"
        )
    if np.any(density <= 0.0):
        first = np.argwhere(density <= 0.0)[0] if density.ndim else ()
        name = f"density[{', '.join(str(int(i)) for i in first)}]" if density.ndim else "density"
        raise validate.error(
            name, float(density[tuple(first)]), "not positive", "> 0 kg/m^3", "kg/m^3"
        )
    return np.log(reference_density / density)


class _EOS(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    def pressure_from_density(self, density: np.ndarray, reference_density: float) -> np.ndarray:
        """Pressure (Pa) at ``density`` for the stress-free ``reference_density`` (kg/m^3)."""
        return self.pressure(volumetric_strain(density, reference_density))


class LinearEOS(_EOS):
    """``p = -bulk_modulus de`` (Pa); bulk modulus in Pa (190 MPa in the thesis tables)."""

    model: Literal["linear"] = "linear"
    bulk_modulus: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1.9e8

    def pressure(self, strain: np.ndarray) -> np.ndarray:
        """Pressure (Pa) at volumetric Hencky strain ``strain`` (any shape)."""
        return -self.bulk_modulus * np.asarray(strain, dtype=float)

    def stiffness(self, strain: np.ndarray) -> np.ndarray:
        """``-dp/d(de)`` (Pa), the tangent bulk modulus."""
        return np.full(np.shape(strain), self.bulk_modulus)


class TabulatedEOS(_EOS):
    """Tabulated ``p(de)``: ``strains`` strictly increasing, ``pressures`` non-increasing
    (compression, de < 0, gives higher pressure), at least two points."""

    model: Literal["table"] = "table"
    strains: list[float] = Field(min_length=2)
    pressures: list[float] = Field(min_length=2)

    @model_validator(mode="after")
    def _monotone(self) -> TabulatedEOS:
        de = np.asarray(self.strains)
        p = np.asarray(self.pressures)
        if de.shape != p.shape:
            raise validate.error(
                "len(pressures)",
                p.size,
                "not one pressure per strain",
                f"{de.size}, the same length as strains",
            )
        validate.increasing("strains", de)
        validate.finite_array("pressures", p, unit="Pa")
        rises = np.diff(p)
        if np.any(rises > 0.0):
            bad = int(np.argmax(rises > 0.0))
            raise validate.error(
                f"pressures[{bad + 1}] - pressures[{bad}]",
                float(rises[bad]),
                "the pressure increases with the strain",
                "<= 0 Pa",
                "Pa",
            )
        return self

    def _segments(self, strain: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        de = np.asarray(self.strains)
        p = np.asarray(self.pressures)
        strain = np.asarray(strain, dtype=float)
        index = np.clip(np.searchsorted(de, strain) - 1, 0, de.size - 2)
        slope = (p[index + 1] - p[index]) / (de[index + 1] - de[index])
        return strain, index, slope

    def pressure(self, strain: np.ndarray) -> np.ndarray:
        """Pressure (Pa), linear in each table segment, end segments extended outside."""
        strain, index, slope = self._segments(strain)
        return np.asarray(self.pressures)[index] + slope * (
            strain - np.asarray(self.strains)[index]
        )

    def stiffness(self, strain: np.ndarray) -> np.ndarray:
        """``-dp/d(de)`` (Pa) of the segment containing ``strain``."""
        return -self._segments(strain)[2]
