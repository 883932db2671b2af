"""Homogeneous flows: constant velocity gradients ``L_ij = dv_i/dx_j`` (1/s).

The ``*_gradient`` functions are the one definition of each gradient (any finite rate,
also zero or negative); the prescribed bundle flows of :mod:`smcsim.bundles.flows` take
theirs from them. Each :class:`HomogeneousFlow` carries its characteristic rate (> 0), so
that a strain (shear strain or Hencky strain) converts to time as ``t = strain / rate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smcsim.core import validate

__all__ = [
    "FLOWS",
    "HomogeneousFlow",
    "make_flow",
    "planar_elongation",
    "planar_elongation_gradient",
    "shear_elongation",
    "shear_elongation_gradient",
    "simple_shear",
    "simple_shear_gradient",
    "uniaxial_elongation",
    "uniaxial_elongation_gradient",
]


@dataclass(frozen=True)
class HomogeneousFlow:
    """A constant velocity gradient ``velocity_gradient (3, 3)`` in 1/s and its rate in 1/s."""

    name: str
    velocity_gradient: np.ndarray
    rate: float
    description: str

    def time_for_strain(self, strain: float | np.ndarray) -> np.ndarray:
        """Time in s to reach ``strain`` (shear or Hencky strain, dimensionless)."""
        return np.asarray(strain, dtype=float) / self.rate


def simple_shear_gradient(shear_rate: float) -> np.ndarray:
    """``L`` (3, 3) in 1/s of simple shear ``v = shear_rate y e_x``: ``L_xy = shear_rate``,
    every other entry 0."""
    L = np.zeros((3, 3))
    L[0, 1] = shear_rate
    return L


def planar_elongation_gradient(elongation_rate: float) -> np.ndarray:
    """``L`` (3, 3) in 1/s of planar elongation ``v = (e x, -e y, 0)``: ``diag(e, -e, 0)``."""
    e = elongation_rate
    return np.diag([e, -e, 0.0])


def uniaxial_elongation_gradient(elongation_rate: float) -> np.ndarray:
    """``L`` (3, 3) in 1/s of uniaxial elongation along x, ``v = (e x, -e y/2, -e z/2)``:
    ``diag(e, -e/2, -e/2)``."""
    e = elongation_rate
    return np.diag([e, -0.5 * e, -0.5 * e])


def shear_elongation_gradient(shear_rate: float, elongation_rate: float) -> np.ndarray:
    """``L`` (3, 3) in 1/s of simple shear combined with planar elongation (Cintra & Tucker
    1995), ``v = (-e x + g y, e y, 0)``: ``[[-e, g, 0], [0, e, 0], [0, 0, 0]]``."""
    g, e = shear_rate, elongation_rate
    return np.array([[-e, g, 0.0], [0.0, e, 0.0], [0.0, 0.0, 0.0]])


def simple_shear(shear_rate: float = 1.0) -> HomogeneousFlow:
    """Simple shear ``v = shear_rate y e_x`` (:func:`simple_shear_gradient`), rate > 0."""
    g = validate.positive("shear_rate", shear_rate, "1/s")
    return HomogeneousFlow("shear", simple_shear_gradient(g), g, f"simple shear v = {g:g} y e_x")


def planar_elongation(elongation_rate: float = 1.0) -> HomogeneousFlow:
    """Planar elongation ``v = (e x, -e y, 0)`` (:func:`planar_elongation_gradient`), e > 0."""
    e = validate.positive("elongation_rate", elongation_rate, "1/s")
    return HomogeneousFlow(
        "planar_elongation", planar_elongation_gradient(e), e, f"planar elongation, rate {e:g}"
    )


def uniaxial_elongation(elongation_rate: float = 1.0) -> HomogeneousFlow:
    """Uniaxial elongation along x (:func:`uniaxial_elongation_gradient`), e > 0."""
    e = validate.positive("elongation_rate", elongation_rate, "1/s")
    return HomogeneousFlow(
        "uniaxial_elongation",
        uniaxial_elongation_gradient(e),
        e,
        f"uniaxial elongation, rate {e:g}",
    )


def shear_elongation(shear_rate: float = 1.0, elongation_rate: float = 0.1) -> HomogeneousFlow:
    """Simple shear combined with planar elongation (:func:`shear_elongation_gradient`);
    both rates > 0, the flow's rate is the shear rate g."""
    g = validate.positive("shear_rate", shear_rate, "1/s")
    e = validate.positive("elongation_rate", elongation_rate, "1/s")
    return HomogeneousFlow(
        "shear_elongation",
        shear_elongation_gradient(g, e),
        g,
        f"shear {g:g} with planar elongation {e:g}",
    )


FLOWS = {
    "shear": simple_shear,
    "planar_elongation": planar_elongation,
    "uniaxial_elongation": uniaxial_elongation,
    "shear_elongation": shear_elongation,
}


def make_flow(kind: str, rate: float = 1.0, elongation_rate: float = 0.1) -> HomogeneousFlow:
    """Build a named flow: ``shear`` and ``shear_elongation`` take ``rate`` as shear rate,
    the elongations take it as elongation rate; ``elongation_rate`` is used by
    ``shear_elongation`` only."""
    validate.one_of("kind", kind, tuple(FLOWS))
    if kind == "shear_elongation":
        return shear_elongation(rate, elongation_rate)
    return FLOWS[kind](rate)
