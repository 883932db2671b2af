"""Mold friction: wall shear stress against the slip velocity (thesis 4.11 - 4.13, Fig. 4.1,
Table 7.5).

Each law gives the magnitude ``tau(|v_s|)`` in Pa of a wall traction that opposes the
slip velocity ``v_s`` (m/s): ``t = -tau(|v_s|) v_s / |v_s|`` (zero at ``v_s = 0``).

* ``hydrodynamic``: ``tau = lambda |v_s|`` (lambda 1 ... 4 MN s/m^3; 3 MN s/m^3 fits the
  press rheometer).
* ``constant``: ``tau = tau0`` for any slip (30 ... 200 kPa).
* ``threshold`` [smcsim choice]: ``tau = tau0 + lambda |v_s|^m``, a convex law (never
  decreasing with the slip speed) that keeps the static stress tau0 as a sticking
  threshold: the wall sticks until its shear stress reaches tau0 and the traction rises
  hydrodynamically above it. It offers what the relaxed blend gives up (see below), for
  studies of the initial force hump of thesis Figs. 7.9 and 8.24.
* ``transition`` [smcsim choice for the thesis's sticking-to-hydrodynamic law], with
  ``psi = 1 - exp(-|v_s| / v_t)``, in two forms:
  ``form = "blend"`` (physics.md, default): ``tau = (1 - psi) tau0 + psi lambda |v_s|^m``;
  ``form = "monotone"``: ``tau = tau0 + psi max(0, lambda |v_s|^m - tau0)``.
  Both give tau -> tau0 as the slip vanishes (sticking) and the power law at large
  slip. The blend drops below tau0 once the charge slides (velocity weakening: with the
  defaults tau falls from 150 kPa to about 30 kPa between 0 and 1 cm/s), which is what the
  thesis needs to fit the press rheometer (7.1.4: without that reduction "the pressure
  spread is vastly overestimated"). The monotone form never decreases with the slip speed.
* :func:`relaxed_friction` [smcsim choice]: the monotone law a quasi-static solver uses in
  place of a velocity-weakening one (the lower convex envelope of the dissipation
  potential, see there). Every law has ``relaxed = true`` by default; :func:`solver_law`
  gives the law a solver applies (the relaxation where the case asks for it and the law
  weakens, else the law itself). ``relaxed = false`` keeps a weakening law as it is:
  the quasi-static problem is then ill-posed (see :func:`relaxed_friction`) and a solver
  may fail to converge.
* ``free_slip``: tau = 0 (the limit lambda = 0).
* ``no_slip``: the limit lambda -> infinity; a solver imposes v_s = 0 instead of a
  traction (:attr:`FrictionLaw.no_slip` is True and ``magnitude`` is infinite for slip).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.integrate import quad
from scipy.optimize import brentq

from smcsim._registry import Registry
from smcsim.core import validate

__all__ = [
    "FRICTION_LAWS",
    "ConstantFriction",
    "FreeSlip",
    "HydrodynamicFriction",
    "NoSlip",
    "RelaxedFriction",
    "ThresholdFriction",
    "TransitionFriction",
    "friction_law",
    "relaxed_friction",
    "solver_law",
    "weakens",
]

NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]

FRICTION_LAWS: Registry[type] = Registry("friction law")


class FrictionLaw(BaseModel):
    """Base of the friction laws: ``magnitude(speed)`` and ``traction(slip_velocity)``.

    ``relaxed``: whether a solver replaces the law by its convex relaxation where it
    weakens with the slip speed (:func:`solver_law`; no effect on a law that does not
    weaken)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    #: True for the no-slip limit, which a solver imposes as v_s = 0 instead of a traction.
    no_slip: ClassVar[bool] = False
    relaxed: bool = True

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        """Wall shear stress magnitude (Pa) at slip speed ``speed = |v_s|`` (m/s)."""
        raise NotImplementedError

    def traction(self, slip_velocity: np.ndarray) -> np.ndarray:
        """Wall traction ``-tau(|v_s|) v_s / |v_s|`` (Pa) for ``slip_velocity (..., d)``."""
        v = np.asarray(slip_velocity, dtype=float)
        speed = np.linalg.norm(v, axis=-1)
        safe = np.where(speed > 0.0, speed, 1.0)
        scale = np.where(speed > 0.0, self.magnitude(speed) / safe, 0.0)
        return -scale[..., None] * v


@FRICTION_LAWS.register("hydrodynamic")
class HydrodynamicFriction(FrictionLaw):
    """``tau = coefficient |v_s|``; coefficient lambda in Pa s/m (3e6 fits the rheometer)."""

    model: Literal["hydrodynamic"] = "hydrodynamic"
    coefficient: NonNegative = 3.0e6

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        return self.coefficient * np.abs(np.asarray(speed, dtype=float))


@FRICTION_LAWS.register("constant")
class ConstantFriction(FrictionLaw):
    """``tau = stress`` (Pa) whenever the wall slips (Coulomb-like, 30 ... 200 kPa)."""

    model: Literal["constant"] = "constant"
    stress: NonNegative = 1.5e5

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        return np.full(np.shape(speed), self.stress)


@FRICTION_LAWS.register("threshold")
class ThresholdFriction(FrictionLaw):
    """``tau = sticking_stress + coefficient |v_s|^exponent`` [smcsim choice]: a static
    threshold tau0 in Pa (the wall sticks below it) followed by a hydrodynamic rise
    (``coefficient`` lambda in Pa (s/m)^m, ``exponent`` m > 0). Convex dissipation
    potential ``phi(s) = tau0 s + lambda s^(m+1) / (m + 1)``, so it needs no relaxation."""

    model: Literal["threshold"] = "threshold"
    sticking_stress: NonNegative = 1.5e5
    coefficient: NonNegative = 3.0e6
    exponent: Positive = 1.0

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        speed = np.abs(np.asarray(speed, dtype=float))
        return self.sticking_stress + self.coefficient * speed**self.exponent


@FRICTION_LAWS.register("transition")
class TransitionFriction(FrictionLaw):
    """Sticking-to-hydrodynamic transition with ``psi = 1 - exp(-|v| / transition_speed)``
    [smcsim choice]: ``form = "blend"`` ``(1 - psi) tau0 + psi lambda |v|^m`` (default) or
    ``form = "monotone"`` ``tau0 + psi max(0, lambda |v|^m - tau0)`` (module docstring).

    ``sticking_stress`` tau0 in Pa, ``coefficient`` lambda in Pa (s/m)^m, ``exponent`` m,
    ``transition_speed`` v_t in m/s.
    """

    model: Literal["transition"] = "transition"
    sticking_stress: NonNegative = 1.5e5
    coefficient: NonNegative = 3.0e6
    exponent: Positive = 1.0
    transition_speed: Positive = 1.0e-3
    form: Literal["blend", "monotone"] = "blend"

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        speed = np.abs(np.asarray(speed, dtype=float))
        psi = -np.expm1(-speed / self.transition_speed)
        hydrodynamic = self.coefficient * speed**self.exponent
        if self.form == "blend":
            return (1.0 - psi) * self.sticking_stress + psi * hydrodynamic
        return self.sticking_stress + psi * np.maximum(hydrodynamic - self.sticking_stress, 0.0)


@FRICTION_LAWS.register("free_slip")
class FreeSlip(FrictionLaw):
    """No wall shear stress (the limit lambda = 0)."""

    model: Literal["free_slip"] = "free_slip"

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(speed))


@FRICTION_LAWS.register("no_slip")
class NoSlip(FrictionLaw):
    """The wall does not slip (the limit lambda -> infinity): solvers impose v_s = 0."""

    model: Literal["no_slip"] = "no_slip"
    no_slip: ClassVar[bool] = True

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        speed = np.abs(np.asarray(speed, dtype=float))
        return np.where(speed > 0.0, np.inf, 0.0)


def friction_law(name: str, **parameters: float) -> FrictionLaw:
    """The friction law registered as ``name`` with its parameters (validated)."""
    return FRICTION_LAWS[name](**parameters)


#: Slip speeds (m/s) on which :func:`weakens` and :func:`relaxed_friction` sample a law.
SAMPLED_SPEEDS = np.logspace(-9, 1, 2001)


def weakens(law: FrictionLaw) -> bool:
    """Whether ``law.magnitude`` decreases anywhere with the slip speed (sampled on
    1e-9 ... 10 m/s), as the ``"blend"`` transition law does."""
    if law.no_slip:
        return False
    magnitude = law.magnitude(SAMPLED_SPEEDS)
    return bool(np.any(np.diff(magnitude) < -1e-12 * np.max(np.abs(magnitude))))


@dataclass(frozen=True)
class RelaxedFriction:
    """Monotone friction law: ``tau = plateau_stress`` for ``|v_s| < plateau_speed`` and
    ``tau = law.magnitude(|v_s|)`` above (Pa; speeds in m/s). Built by
    :func:`relaxed_friction`; not a case-file law (it is derived from one)."""

    law: FrictionLaw
    plateau_stress: float
    plateau_speed: float
    no_slip: ClassVar[bool] = False

    def magnitude(self, speed: np.ndarray) -> np.ndarray:
        """Wall shear stress magnitude (Pa) at slip speed ``speed = |v_s|`` (m/s, any shape)."""
        speed = np.abs(np.asarray(speed, dtype=float))
        return np.where(speed < self.plateau_speed, self.plateau_stress, self.law.magnitude(speed))


def solver_law(law: FrictionLaw) -> FrictionLaw | RelaxedFriction:
    """The law a quasi-static solver applies for the case's ``law``: its convex relaxation
    (:func:`relaxed_friction`) if ``law.relaxed`` (the default), else ``law`` itself."""
    return relaxed_friction(law) if law.relaxed else law


def relaxed_friction(law: FrictionLaw) -> FrictionLaw | RelaxedFriction:
    """The monotone (non-decreasing) relaxation of a velocity-weakening friction law
    [smcsim choice]; a law that does not weaken is returned unchanged.

    Why: with a law whose magnitude falls with the slip speed (``"blend"`` transition:
    ``d tau / d|v| = lambda - tau0 / v_t = -1.47e8 Pa s/m`` at rest for the defaults) the
    quasi-static plug-flow balance ``d sigma_xx / dx = 2 tau sgn(v) / h`` is ill-posed:
    perturbations of wavelength above ``2 pi sqrt(h G / (2 |tau'|))`` (``G`` the stiffness
    of ``sigma_xx`` in ``dv/dx``; about 0.1 m in the press rheometer) grow without a
    bounded rate, so solutions are not unique, stick-slip patterns appear on the cell
    scale and the path depends on rounding.

    What: the wall dissipation potential ``phi(s) = int_0^s tau(u) du`` (s = |v_s|) is
    replaced by its lower convex envelope, the standard relaxation of a non-convex
    incremental potential (its minimisers are the limits of the fine stick-slip patterns
    of the original one). For a law that weakens and then stiffens (concave then convex
    ``phi``) the envelope is the chord from 0 to the tangent point ``s*``:
    ``tau_r(s) = tau_c = phi(s*) / s*`` for ``s < s*`` and ``tau_r(s) = tau(s)`` above,
    where ``s*`` solves ``tau(s*) s* = phi(s*)`` on the rising branch; ``tau_r`` is
    continuous and non-decreasing, and ``tau_c`` is the mean stress of a wall that
    alternates between sticking and sliding at ``s*``. Defaults (tau0 = 150 kPa,
    lambda = 3 MN s/m^3, m = 1, v_t = 1 mm/s): ``s* = 9.897 mm/s``, ``tau_c = 29.70 kPa``.
    The static stress tau0 is not kept as a sticking threshold: the relaxed wall yields at
    ``tau_c``. ``phi`` is integrated with ``scipy.integrate.quad`` and ``s*`` found with
    ``brentq`` to 1e-14 relative. Raises ``ValueError`` if the law weakens again above
    ``s*`` (not a concave-convex potential).
    """
    if not weakens(law):
        return law
    magnitude = law.magnitude(SAMPLED_SPEEDS)
    lowest = float(SAMPLED_SPEEDS[int(np.argmin(magnitude))])

    def potential(speed: float) -> float:
        return quad(lambda u: float(law.magnitude(u)), 0.0, speed, limit=200, epsabs=0.0)[0]

    def excess(speed: float) -> float:
        return float(law.magnitude(speed)) * speed - potential(speed)

    upper = 2.0 * lowest
    while excess(upper) <= 0.0:
        upper *= 2.0
        if upper > SAMPLED_SPEEDS[-1]:
            raise validate.error(
                "law",
                law,
                "no convex envelope below 10 m/s",
                "a law that weakens, then stiffens below 10 m/s",
            )
    tangent = brentq(excess, lowest, upper, xtol=1e-15, rtol=1e-14)
    above = SAMPLED_SPEEDS[SAMPLED_SPEEDS >= tangent]
    rising = law.magnitude(above)
    if np.any(np.diff(rising) < -1e-12 * np.max(np.abs(rising))):
        raise validate.error(
            "law",
            law,
            f"weakens again above the tangent speed {tangent!r} m/s",
            "a law that weakens, then stiffens: only those can be relaxed",
        )
    return RelaxedFriction(law, potential(tangent) / tangent, tangent)
