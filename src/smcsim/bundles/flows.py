"""Prescribed matrix flows that drive bundles one way (the fluid does not feel them).

A flow answers :meth:`sample`: the paste velocity (m/s) and viscosity (Pa s) at points and
time ``t`` (s), and :meth:`walls`: the lower and upper mold surface heights (m) at
``(x, y)``, or ``None`` where no walls bound the flow. Analytic flows evaluate the exact
field at the nodes; :class:`GridVelocitySequence` averages cell values with the Gaussian
neighbourhood weights of thesis 5.16 and 5.17 (:func:`smcsim.bundles.drag.grid_sample`) and
interpolates linearly in time between frames.

Analytic fields (``x0, y0`` the centre, rates in 1/s); the homogeneous ones take their
velocity gradient ``L`` from :mod:`smcsim.orientation.flows`, the one definition of each,
and evaluate ``v = L (x - center)`` at the points:

- :class:`SimpleShear`: ``v = gamma_dot (y - y0) e_x``;
- :class:`PlanarElongation`: ``v = eps_dot ((x - x0) e_x - (y - y0) e_y)``;
- :class:`UniaxialElongation`: ``v = eps_dot ((x - x0) e_x - (y - y0)/2 e_y - z/2 e_z)``;
- :class:`SqueezeFlow` between a fixed plate at ``z = 0`` and one at ``h(t) = h0 - s t``:
  with free slip (plug flow, exact for a frictionless mold, lambda = 0) planar
  ``v = s/h ((x - x0) e_x - z e_z)``, radial ``v = s/h ((x - x0)/2 e_x + (y - y0)/2 e_y -
  z e_z)``; with no slip the lubrication profile ``v_x = 6 zeta (1 - zeta) (x - x0) s/h``,
  ``v_z = -s (3 zeta^2 - 2 zeta^3)``, ``zeta = z / h`` (planar; radial halves ``v_x`` and
  adds the same ``v_y``). All are divergence free.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from smcsim.bundles.drag import grid_sample
from smcsim.core import validate
from smcsim.geometry.mold import Mold
from smcsim.orientation.flows import (
    planar_elongation_gradient,
    simple_shear_gradient,
    uniaxial_elongation_gradient,
)

__all__ = [
    "Flow",
    "GridVelocitySequence",
    "MoldWalls",
    "PlanarElongation",
    "SimpleShear",
    "SqueezeFlow",
    "UniaxialElongation",
]


class Flow:
    """Base of the prescribed flows: a paste viscosity, no walls."""

    viscosity: float

    def velocity(self, points: NDArray[np.float64], time: float) -> NDArray[np.float64]:
        raise NotImplementedError

    def sample(
        self, points: NDArray[np.float64], radius: NDArray[np.float64], time: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Velocity (n, 3), viscosity (n,) and a mask of points inside the fluid (n,)."""
        points = np.asarray(points, dtype=float)
        return (
            self.velocity(points, time),
            np.full(len(points), self.viscosity),
            np.ones(len(points), dtype=bool),
        )

    def walls(self, x, y, time: float):
        """``(lower, upper)`` mold heights (m) at ``(x, y)``, or ``None`` (no walls)."""
        return None

    def velocity_gradient(self, time: float) -> NDArray[np.float64] | None:
        """The constant velocity gradient ``L_ij = dv_i/dx_j`` (1/s) of a homogeneous flow at
        ``time``, or ``None`` where the flow is not homogeneous."""
        return None


@dataclass(frozen=True, kw_only=True)
class SimpleShear(Flow):
    """``v = shear_rate (y - y0) e_x`` (1/s, m); paste ``viscosity`` (Pa s)."""

    shear_rate: float
    viscosity: float
    y0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "shear_rate", validate.finite("SimpleShear.shear_rate", self.shear_rate, "1/s")
        )
        object.__setattr__(
            self, "viscosity", validate.positive("SimpleShear.viscosity", self.viscosity, "Pa s")
        )

    def velocity(self, points, time):
        v = np.zeros_like(points)
        v[:, 0] = self.shear_rate * (points[:, 1] - self.y0)
        return v

    def velocity_gradient(self, time):
        return simple_shear_gradient(self.shear_rate)


@dataclass(frozen=True, kw_only=True)
class PlanarElongation(Flow):
    """``v = rate ((x - x0) e_x - (y - y0) e_y)``."""

    rate: float
    viscosity: float
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", validate.finite("PlanarElongation.rate", self.rate, "1/s"))
        object.__setattr__(
            self,
            "viscosity",
            validate.positive("PlanarElongation.viscosity", self.viscosity, "Pa s"),
        )

    def velocity_gradient(self, time):
        return planar_elongation_gradient(self.rate)

    def velocity(self, points, time):
        return (points - np.asarray(self.center)) @ self.velocity_gradient(time).T


@dataclass(frozen=True, kw_only=True)
class UniaxialElongation(Flow):
    """``v = rate ((x - x0) e_x - (y - y0)/2 e_y - (z - z0)/2 e_z)``."""

    rate: float
    viscosity: float
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "rate", validate.finite("UniaxialElongation.rate", self.rate, "1/s")
        )
        object.__setattr__(
            self,
            "viscosity",
            validate.positive("UniaxialElongation.viscosity", self.viscosity, "Pa s"),
        )

    def velocity_gradient(self, time):
        return uniaxial_elongation_gradient(self.rate)

    def velocity(self, points, time):
        return (points - np.asarray(self.center)) @ self.velocity_gradient(time).T


@dataclass(frozen=True, kw_only=True)
class SqueezeFlow(Flow):
    """Squeeze flow between a fixed plate at ``z = 0`` and a plate at ``h(t) = h0 - s t``.

    Attributes:
        initial_gap: ``h0`` (m, > 0).
        speed: closing speed ``s`` (m/s, > 0).
        viscosity: paste viscosity (Pa s, > 0).
        center: ``(x0, y0)`` of the flow's symmetry axis or plane (m).
        mode: ``planar`` (spreads along x) or ``radial`` (along x and y).
        slip: free slip (plug flow) or no slip (lubrication profile) at the plates.
    """

    initial_gap: float
    speed: float
    viscosity: float
    center: tuple[float, float] = (0.0, 0.0)
    mode: str = "planar"
    slip: bool = True

    def __post_init__(self) -> None:
        for name, unit in (("initial_gap", "m"), ("speed", "m/s"), ("viscosity", "Pa s")):
            value = validate.positive(f"SqueezeFlow.{name}", getattr(self, name), unit)
            object.__setattr__(self, name, value)
        validate.one_of("SqueezeFlow.mode", self.mode, ("planar", "radial"))

    def gap(self, time: float) -> float:
        gap = self.initial_gap - self.speed * time
        if gap <= 0.0:
            raise validate.error(
                "SqueezeFlow time",
                time,
                "closes the gap",
                f"in [0, {self.initial_gap / self.speed:g}) s",
                "s",
            )
        return gap

    def velocity_gradient(self, time):
        if not self.slip:
            return None
        rate = self.speed / self.gap(time)
        if self.mode == "planar":
            return np.diag([rate, 0.0, -rate])
        return np.diag([0.5 * rate, 0.5 * rate, -rate])

    def velocity(self, points, time):
        h = self.gap(time)
        rate = self.speed / h
        zeta = np.clip(points[:, 2] / h, 0.0, 1.0)
        if self.slip:
            profile = np.ones_like(zeta)
            vz = -rate * points[:, 2]
        else:
            profile = 6.0 * zeta * (1.0 - zeta)
            vz = -self.speed * (3.0 * zeta**2 - 2.0 * zeta**3)
        v = np.zeros_like(points)
        share = 1.0 if self.mode == "planar" else 0.5
        v[:, 0] = share * rate * profile * (points[:, 0] - self.center[0])
        if self.mode == "radial":
            v[:, 1] = share * rate * profile * (points[:, 1] - self.center[1])
        v[:, 2] = vz
        return v

    def walls(self, x, y, time):
        shape = np.shape(x)
        return np.zeros(shape), np.full(shape, self.gap(time))


@dataclass(frozen=True, kw_only=True, eq=False)
class GridVelocitySequence(Flow):
    """Cell-centred velocity fields on one Cartesian grid at a sequence of times.

    Attributes:
        origin, spacing: the grid's lowest corner and cell size (m).
        times: (T,) increasing frame times (s); outside them the nearest frame holds.
        velocity: (T, nx, ny, nz, 3) cell velocities (m/s).
        active: (T, nx, ny, nz) cells filled with paste (fill > 1/2).
        viscosity: (T, nx, ny, nz) paste viscosity (Pa s), or one value.
        lower, upper: optional (T,) flat mold heights (m) per frame (walls).
    """

    origin: tuple[float, float, float]
    spacing: tuple[float, float, float]
    times: NDArray[np.float64]
    velocity: NDArray[np.float64]
    active: NDArray[np.bool_]
    viscosity: NDArray[np.float64] | float
    lower: NDArray[np.float64] | None = None
    upper: NDArray[np.float64] | None = None
    _values: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        times = validate.increasing("GridVelocitySequence.times", self.times, "s")
        if times.size < 1:
            raise validate.error("len(GridVelocitySequence.times)", 0, "empty", "at least one time")
        velocity = validate.array_shape(
            "GridVelocitySequence.velocity",
            np.asarray(self.velocity, dtype=float),
            (times.size, "nx", "ny", "nz", 3),
        )
        active = validate.array_shape(
            "GridVelocitySequence.active", np.asarray(self.active, dtype=bool), velocity.shape[:4]
        )
        viscosity = np.broadcast_to(np.asarray(self.viscosity, dtype=float), active.shape)
        validate.in_range(
            "GridVelocitySequence.viscosity",
            np.where(active, viscosity, 1.0),
            lower=0.0,
            upper=np.inf,
            lower_closed=False,
            unit="Pa s",
        )
        for name in ("lower", "upper"):
            value = getattr(self, name)
            if value is not None:
                value = validate.array_shape(
                    f"GridVelocitySequence.{name}", np.asarray(value, dtype=float), times.shape
                )
                object.__setattr__(self, name, value)
        values = np.concatenate([velocity, viscosity[..., None]], axis=4)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "velocity", velocity)
        object.__setattr__(self, "active", active)
        object.__setattr__(self, "_values", values)
        for name in ("origin", "spacing"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))

    def _frames(self, time: float) -> tuple[int, int, float]:
        t = self.times
        if time <= t[0] or t.size == 1:
            return 0, 0, 0.0
        if time >= t[-1]:
            return t.size - 1, t.size - 1, 0.0
        k = int(np.searchsorted(t, time, side="right")) - 1
        return k, k + 1, (time - t[k]) / (t[k + 1] - t[k])

    def _sample_frame(self, k, points, radius):
        return grid_sample(
            points, radius, self.origin, self.spacing, self.active[k], self._values[k]
        )

    def sample(self, points, radius, time):
        points = np.asarray(points, dtype=float)
        k0, k1, share = self._frames(time)
        values, weight = self._sample_frame(k0, points, radius)
        if share > 0.0:
            later, later_weight = self._sample_frame(k1, points, radius)
            values = (1.0 - share) * values + share * later
            weight = np.minimum(weight, later_weight)
        covered = weight > 0.0
        viscosity = np.where(covered, values[:, 3], np.nan)
        return values[:, :3], viscosity, covered

    def walls(self, x, y, time):
        if self.lower is None or self.upper is None:
            return None
        shape = np.shape(x)
        k0, k1, share = self._frames(time)
        low = (1.0 - share) * self.lower[k0] + share * self.lower[k1]
        high = (1.0 - share) * self.upper[k0] + share * self.upper[k1]
        return np.full(shape, low), np.full(shape, high)


@dataclass(frozen=True, eq=False)
class MoldWalls(Flow):
    """A flow bounded by the height fields of a :class:`~smcsim.geometry.mold.Mold`: the
    lower surface ``z_l(x, y)`` and the upper one ``z_u(x, y) - stroke(t)`` (m). Velocity
    and viscosity come from ``flow``. [smcsim choice] The walls act along z only (nodes
    are projected between the surfaces at their own ``(x, y)``, heights clamped outside
    the raster); the outline's side walls are not enforced."""

    flow: Flow
    mold: Mold
    stroke: Callable[[float], float]

    @property
    def viscosity(self) -> float:  # type: ignore[override]
        return self.flow.viscosity

    def sample(self, points, radius, time):
        return self.flow.sample(points, radius, time)

    def velocity(self, points, time):
        return self.flow.velocity(points, time)

    def velocity_gradient(self, time):
        return self.flow.velocity_gradient(time)

    def walls(self, x, y, time):
        stroke = float(self.stroke(time))
        return self.mold.lower_at(x, y), self.mold.upper_at(x, y, stroke)
