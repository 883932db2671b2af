"""Paste (matrix) viscosity ``eta(T, shear_rate)`` in Pa s.

* :class:`NewtonianViscosity`: constant eta.
* :class:`CrossWLFViscosity` [smcsim choice, form of Cross-WLF; physics.md section 2,
  thesis Fig. 7.3]: ``eta = eta0(T) / (1 + (eta0 gamma_eff / tau_star)^(1 - n))`` with
  ``eta0(T) = D1 exp(-A1 (T - T_star) / (A2 + T - T_star))`` and the low shear-rate
  cut-off ``gamma_eff = max(gamma_dot, shear_rate_min)``. The thesis's fitted values are
  lost; the defaults are illustrative: about 100 kPa s at 20 C and 1 1/s, shear thinning
  over 0.1 ... 100 1/s and 0.8 ... 400 kPa s between 20 C and 80 C.
* :func:`fit_cross_wlf`: least-squares fit of the Cross-WLF parameters to measurements.

Temperatures in K, shear rates in 1/s, stresses in Pa.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import least_squares

from smcsim.core import validate

__all__ = [
    "CrossWLFViscosity",
    "NewtonianViscosity",
    "cross_wlf",
    "fit_cross_wlf",
    "zero_shear_viscosity",
]

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class _Parameters(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def zero_shear_viscosity(
    temperature: np.ndarray, D1: float, A1: float, A2: float, T_star: float
) -> np.ndarray:
    """WLF zero-shear viscosity ``eta0 = D1 exp(-A1 (T - T_star) / (A2 + T - T_star))``
    in Pa s; ``temperature`` in K must exceed ``T_star - A2``."""
    temperature = np.asarray(temperature, dtype=float)
    shifted = A2 + temperature - T_star
    if np.any(shifted <= 0.0):
        low = float(np.min(temperature))
        raise validate.error(
            "temperature",
            low,
            "outside the Cross-WLF range",
            f"> T_star - A2 = {T_star - A2:g} K",
            "K",
        )
    return D1 * np.exp(-A1 * (temperature - T_star) / shifted)


def cross_wlf(
    temperature: np.ndarray,
    shear_rate: np.ndarray,
    D1: float,
    A1: float,
    A2: float,
    T_star: float,
    n: float,
    tau_star: float,
    shear_rate_min: float,
) -> np.ndarray:
    """Cross-WLF viscosity kernel (Pa s), broadcast over ``temperature`` (K) and
    ``shear_rate`` (1/s); see the module docstring for the equation."""
    eta0 = zero_shear_viscosity(temperature, D1, A1, A2, T_star)
    shear_rate = np.abs(np.asarray(shear_rate, dtype=float))
    effective = np.maximum(shear_rate, shear_rate_min)
    return eta0 / (1.0 + (eta0 * effective / tau_star) ** (1.0 - n))


class NewtonianViscosity(_Parameters):
    """Constant viscosity ``viscosity`` in Pa s."""

    model: Literal["newtonian"] = "newtonian"
    viscosity: Positive = 1.0e5

    def __call__(self, temperature: np.ndarray, shear_rate: np.ndarray) -> np.ndarray:
        """Viscosity (Pa s) broadcast to the shape of ``temperature`` and ``shear_rate``."""
        shape = np.broadcast_shapes(np.shape(temperature), np.shape(shear_rate))
        return np.full(shape, self.viscosity)


class CrossWLFViscosity(_Parameters):
    """Cross-WLF-type paste viscosity with a low shear-rate cut-off (module docstring).

    Fields: ``D1`` (Pa s), ``A1`` (-), ``A2`` (K), ``T_star`` (K), ``n`` (power-law index
    in (0, 1]), ``tau_star`` (Pa), ``shear_rate_min`` (1/s, 0.1 in the thesis).
    """

    model: Literal["cross_wlf"] = "cross_wlf"
    D1: Positive = 2.0e6
    A1: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 10.0
    A2: Positive = 51.6
    T_star: Positive = 293.15
    n: Annotated[float, Field(gt=0.0, le=1.0)] = 0.3
    tau_star: Positive = 3.0e4
    shear_rate_min: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.1

    def zero_shear(self, temperature: np.ndarray) -> np.ndarray:
        """``eta0(T) = D1 exp(-A1 (T - T_star) / (A2 + T - T_star))`` in Pa s."""
        return zero_shear_viscosity(temperature, self.D1, self.A1, self.A2, self.T_star)

    def __call__(self, temperature: np.ndarray, shear_rate: np.ndarray) -> np.ndarray:
        """Viscosity (Pa s) at ``temperature`` (K) and ``shear_rate`` (1/s), broadcast."""
        return cross_wlf(
            temperature,
            shear_rate,
            self.D1,
            self.A1,
            self.A2,
            self.T_star,
            self.n,
            self.tau_star,
            self.shear_rate_min,
        )


def fit_cross_wlf(
    temperature: np.ndarray,
    shear_rate: np.ndarray,
    viscosity: np.ndarray,
    *,
    initial: CrossWLFViscosity | None = None,
    fit_A2: bool = False,
) -> CrossWLFViscosity:
    """Fit ``D1, A1, n, tau_star`` (and ``A2`` if ``fit_A2``) to measured viscosities.

    Minimises the squared differences of ``log(eta)`` (all measurements weigh the same
    on the log scale of a viscosity curve); ``T_star`` and ``shear_rate_min`` are kept
    from ``initial``. Arrays of equal shape: temperature (K), shear rate (1/s),
    viscosity (Pa s, > 0). Returns the fitted parameter object.
    """
    initial = initial or CrossWLFViscosity()
    temperature, shear_rate, viscosity = (
        np.asarray(x, dtype=float).ravel() for x in (temperature, shear_rate, viscosity)
    )
    for name, values in (("shear_rate", shear_rate), ("viscosity", viscosity)):
        if values.size != temperature.size:
            raise validate.error(
                f"{name}.size",
                values.size,
                "not one value per temperature",
                f"{temperature.size}, the size of temperature",
            )
    validate.positive("viscosity", viscosity, "Pa s")
    names = ["D1", "A1", "n", "tau_star"] + (["A2"] if fit_A2 else [])
    logs = {"D1", "tau_star", "A2"}
    start = [np.log(getattr(initial, k)) if k in logs else getattr(initial, k) for k in names]

    def unpack(x: np.ndarray) -> dict[str, float]:
        return {
            k: float(np.exp(v)) if k in logs else float(v) for k, v in zip(names, x, strict=True)
        }

    def residual(x: np.ndarray) -> np.ndarray:
        p = initial.model_dump() | unpack(x)
        model = cross_wlf(
            temperature, shear_rate, p["D1"], p["A1"], p["A2"], p["T_star"], p["n"],
            p["tau_star"], p["shear_rate_min"],
        )  # fmt: skip
        return np.log(model) - np.log(viscosity)

    lower = [-np.inf if k in logs else 0.0 for k in names]
    upper = [np.inf if k != "n" else 1.0 for k in names]
    solution = least_squares(residual, start, bounds=(lower, upper), x_scale="jac", xtol=1e-14)
    return CrossWLFViscosity(**(initial.model_dump() | unpack(solution.x)))
