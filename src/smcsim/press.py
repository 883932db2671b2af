"""Press: closing profile, virtual force controller and press compliance (thesis 4.1.5, 8.3).

The press closes the upper mold along -z. Its state is the gap ``h`` in m and the closing
speed ``hdot = -dh/dt`` in m/s (``hdot > 0`` closes the mold). A solver that advances the
gap in time steps calls :meth:`Press.commanded_speed` once per step with the force it
measured and gets the speed for the next step together with a new, frozen
:class:`ControllerState` (so the controller can be checkpointed with the solver).

Profile (thesis 4.1.5, Fig. 4.2): M pairs ``(h_m, hdot_m)``; while the force is below
``F_max`` the speed is linearly interpolated in the gap and linearly extrapolated outside
the table, which gives a nonlinear speed over time.

Force control (thesis eqs. 4.14, 4.15): once the measured force reaches ``F_max`` at step
``n_s`` the press switches, once and for good, to

    dE_q      = s_q (F_max - F_q) / F_max                                        (4.15)
    hdot_n+1  = max(hdot_n + P_p dE_n + P_i dt (s_n / hdot_M) sum_{q=n_s..n} dE^M_q, 0)
                                                                                 (4.14)

with ``P_p = P_i = 0.5``, ``hdot_M`` the final profile speed, ``dE^M_q`` the error (4.15)
at the scale ``s_q = hdot_M`` and the error scale speed ``s_n`` chosen by
``ForceController.error_scale``:

* ``"final_speed"`` (default): ``s_n = hdot_M``, which gives the literal physics.md
  reconstruction ``hdot_n+1 = hdot_n + P_p dE_n + P_i dt sum dE_q``; on a stiffening
  viscous plant (squeeze flow) it is stable only while the holding speed stays at
  ``hdot >= hdot_M / 4``.
* ``"current_speed"``: ``s_n = max(hdot_n, 1e-3 hdot_M)``, the speed of the step that
  produced ``F_n``, so ``hdot_n+1 = hdot_n (1 + P_p e_n + P_i dt sum e_q)`` with the
  relative error ``e = (F_max - F) / F_max``: the update is multiplicative and, for a
  viscous plant ``F = K hdot``, its loop gain does not depend on the plant stiffness ``K``.
  Recommended when the force is dominated by viscous squeeze flow.

Damping [smcsim choice]: ``ForceController.damping`` ``P_d`` (default 0, the physics.md
form) adds ``P_d (dE_n - dE_n-1)`` to the increment (0 at the first controlled step),
a term proportional to the error in the speed itself. The physics.md update only
integrates the error into the speed, so against a force that follows the gap (a
compressible charge held by friction) the loop is an almost undamped oscillator. Runs
with a compressible charge (the 1D rheometer, compressible 3D runs) use ``P_d = 5``
(:data:`smcsim.simulation._common.COMPRESSIBLE_DAMPING`).
Measured (1D cases press_rheometer_25/50/75, dt = 10 ms, max ``|F / F_max - 1|`` from 0.5 s
after the switch to the end of the 10 s run): ``P_d = 0``: 2.96 %, 3.08 %, 2.29 %;
``P_d = 3``: 1.10 %, 1.23 %, 1.86 %; ``P_d = 5``: 0.54 %, 0.65 %, 1.48 %; ``P_d = 10``: 18 %
(75 %). A damped loop needs ``g P_d < 1`` for the instantaneous loop gain ``g`` (see
:meth:`ForceController.critical_sensitivity`), so it must stay 0 on purely viscous plants
such as squeeze flow (``g`` = 1 - 4).

The sum has no anti-windup while the speed is clipped at 0: on an elastic plant that
relaxes while the press stands still the wound-up sum is what brakes the restart
(conditional integration overshoots to +10.8 % and stops there, against +0.36 % with the
wound-up sum), and the bundled cases deviate the same either way.

The text of the thesis equations is garbled in the extraction (a stray ``2`` sits below
the sum of eq. 4.14, which may be a trapezoidal average or a factor 1/2); both forms are
smcsim reconstructions of eqs. 4.14/4.15, and a factor 1/2 on the sum would equal halving
``P_i``. The clip at 0 (the press never opens) and the floor ``1e-3 hdot_M`` on ``s_n``
are smcsim choices.

Press compliance (thesis 8.3): a press of stiffness ``k_press`` reads an apparent
displacement ``F / k_press`` under load, so the true gap is the commanded (measured) gap
plus ``F / k_press``. The profile and the controller act on the commanded gap. A solver
steps the true gap implicitly (:meth:`Press.compliant_step`): the gap at the end of a step
is ``h_c + F / k_press`` with the force ``F`` of that step, found by secant iterations on
the closing speed. (Taking the force of the step before, explicitly, is unstable once the
plant's time constant ``K / k_press``, ``K = dF/dhdot``, exceeds the step: a viscous
press rheometer with ``k_press = 2.2e10 N/m`` blew up at 1 s.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from smcsim.core import validate

__all__ = [
    "ERROR_SCALES",
    "ControllerState",
    "ForceController",
    "Press",
    "PressComplianceError",
    "PressProfile",
    "compliance_from",
]


def _table(name: str, values: Sequence[float] | np.ndarray, unit: str, check) -> np.ndarray:
    """``values`` as a one-dimensional float array, each entry passed through ``check``."""
    array = validate.array_shape(name, np.asarray(values, dtype=float), ("M",))
    return check(name, array, unit)


@dataclass(frozen=True, kw_only=True)
class PressProfile:
    """Closing profile: M >= 1 pairs of gap ``h_m`` in m and closing speed ``hdot_m`` in m/s.

    ``gaps`` (M,) must be finite, > 0 and strictly monotone (either order), ``speeds`` (M,)
    finite and >= 0. Both are stored as tuples sorted by increasing gap.
    """

    gaps: tuple[float, ...]
    speeds: tuple[float, ...]
    _gap_array: np.ndarray = field(init=False, repr=False, compare=False)
    _speed_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        gaps = _table("PressProfile.gaps", self.gaps, "m", validate.positive)
        speeds = _table("PressProfile.speeds", self.speeds, "m/s", validate.non_negative)
        if gaps.size == 0:
            raise validate.error(
                "len(PressProfile.gaps)", 0, "empty", "at least one (gap, speed) pair"
            )
        if speeds.size != gaps.size:
            raise validate.error(
                "len(PressProfile.speeds)",
                speeds.size,
                "not one entry per gap",
                f"{gaps.size}, one entry per gap",
            )
        steps = np.diff(gaps)
        if not (np.all(steps > 0.0) or np.all(steps < 0.0)):
            bad = int(np.argmax(np.sign(steps) != np.sign(steps[0]))) if steps[0] else 0
            raise validate.error(
                "PressProfile.gaps",
                tuple(gaps.tolist()),
                f"not strictly monotone: gaps[{bad}] = {float(gaps[bad])!r} m is followed by "
                f"gaps[{bad + 1}] = {float(gaps[bad + 1])!r} m",
                "strictly increasing or strictly decreasing gaps",
                "m",
            )
        order = np.argsort(gaps)
        gaps, speeds = gaps[order], speeds[order]
        gaps.flags.writeable = False
        speeds.flags.writeable = False
        object.__setattr__(self, "gaps", tuple(gaps.tolist()))
        object.__setattr__(self, "speeds", tuple(speeds.tolist()))
        object.__setattr__(self, "_gap_array", gaps)
        object.__setattr__(self, "_speed_array", speeds)

    @classmethod
    def from_pairs(cls, pairs: Sequence[Sequence[float]] | np.ndarray) -> PressProfile:
        """Profile from ``pairs (M, 2)`` of ``(gap m, closing speed m/s)``, as in case files."""
        array = validate.array_shape("PressProfile pairs", np.asarray(pairs, dtype=float), ("M", 2))
        return cls(gaps=array[:, 0], speeds=array[:, 1])

    @property
    def final_speed(self) -> float:
        """``hdot_M`` in m/s: the speed of the pair with the smallest gap."""
        return self.speeds[0]

    def _unclipped_speed(self, gap: np.ndarray) -> np.ndarray:
        gaps, speeds = self._gap_array, self._speed_array
        if gaps.size == 1:
            return np.full_like(gap, speeds[0])
        low_slope = (speeds[1] - speeds[0]) / (gaps[1] - gaps[0])
        high_slope = (speeds[-1] - speeds[-2]) / (gaps[-1] - gaps[-2])
        inside = np.interp(gap, gaps, speeds)
        below = speeds[0] + low_slope * (gap - gaps[0])
        above = speeds[-1] + high_slope * (gap - gaps[-1])
        return np.where(gap < gaps[0], below, np.where(gap > gaps[-1], above, inside))

    def speed(self, gap: float | np.ndarray) -> float | np.ndarray:
        """Closing speed in m/s at ``gap`` in m (any shape; a float for a scalar gap).

        Linear interpolation in the gap, linear extrapolation with the slope of the first
        or last table segment outside the table (constant for a single pair), clipped at 0.
        """
        gap = np.asarray(gap, dtype=float)
        speed = np.maximum(self._unclipped_speed(gap), 0.0)
        return float(speed) if speed.ndim == 0 else speed

    def time_to_close(self, start_gap: float, end_gap: float) -> float:
        """Time in s to close from ``start_gap`` to ``end_gap`` (m) following the profile.

        Integrates ``dh/dt = -speed(h)`` in closed form: on every linear piece
        ``hdot = a + b h`` between gaps ``h_1 < h_0`` the time is
        ``ln(hdot(h_0) / hdot(h_1)) / b`` (``(h_0 - h_1) / hdot`` for ``b = 0``). Raises
        ``ValueError`` when the speed reaches 0 on the way, i.e. the profile never
        reaches ``end_gap``.
        """
        start_gap = validate.positive("start_gap", start_gap, "m")
        end_gap = validate.non_negative("end_gap", end_gap, "m")
        if end_gap > start_gap:
            raise validate.error(
                "end_gap",
                end_gap,
                "above start_gap: the press only closes",
                f"in [0, start_gap = {start_gap!r}] m",
                "m",
            )
        table = self._gap_array
        points = np.concatenate(
            ([end_gap], table[(table > end_gap) & (table < start_gap)], [start_gap])
        )
        speeds = self._unclipped_speed(points)
        stopped = np.flatnonzero(speeds <= 0.0)
        if stopped.size:
            last = int(stopped[-1])
            if last == points.size - 1:
                stop_gap = start_gap
            else:
                fraction = -speeds[last] / (speeds[last + 1] - speeds[last])
                stop_gap = points[last] + fraction * (points[last + 1] - points[last])
            raise ValueError(
                f"the press profile never reaches the gap end_gap = {end_gap!r} m from "
                f"start_gap = {start_gap!r} m: the closing speed falls to 0 at gap "
                f"{float(stop_gap)!r} m"
            )
        width = np.diff(points)
        relative_change = np.diff(speeds) / speeds[:-1]
        small = np.abs(relative_change) < 1e-8
        safe = np.where(small, 1.0, relative_change)
        log_ratio = np.where(small, 1.0 - 0.5 * relative_change, np.log1p(safe) / safe)
        return float(np.sum(width / speeds[:-1] * log_ratio))


@dataclass(frozen=True, kw_only=True)
class ControllerState:
    """State of the press between two solver steps (frozen; restore it from a checkpoint).

    ``step``: number of steps taken (n); ``time``: time in s at which the next force is
    measured; ``speed``: the closing speed of the last step ``hdot_n`` in m/s (None before
    the first step); ``switch_step``/``switch_time``: step and time in s at which the force
    first reached ``F_max`` (None while following the profile); ``error_sum``:
    ``sum_{q=n_s..n} hdot_M (F_max - F_q) / F_max`` in m/s (the errors of eq. 4.15 at the
    scale ``hdot_M``, for either ``ForceController.error_scale``); ``last_error``: the
    error ``hdot_M (F_max - F_n) / F_max`` in m/s of the last controlled step (None before
    the first one), used by the damping term.
    """

    step: int = 0
    time: float = 0.0
    speed: float | None = None
    switch_step: int | None = None
    switch_time: float | None = None
    error_sum: float = 0.0
    last_error: float | None = None

    @property
    def force_controlled(self) -> bool:
        """Whether the press has switched to force control."""
        return self.switch_step is not None


def _advanced(state: ControllerState, speed: float, dt: float, **changes) -> ControllerState:
    return replace(state, step=state.step + 1, time=state.time + dt, speed=speed, **changes)


ERROR_SCALES = ("final_speed", "current_speed")
"""Allowed values of :attr:`ForceController.error_scale`; the first is the default.

``"final_speed"`` (default): the literal physics.md form, stable on a stiffening viscous
plant only while ``hdot >= hdot_M / 4``. ``"current_speed"``: recommended when the force is
dominated by viscous squeeze flow (0.09 % on a stiffening squeeze-flow plant).
"""


class PressComplianceError(RuntimeError):
    """The true gap of a compliant press did not settle in a step."""


COMPLIANCE_TOLERANCE = 1e-4
"""Tolerance on the compliance constraint of :meth:`Press.compliant_step`, relative to the
step's displacement ``|gap - commanded_gap|`` (at least 1e-9 of the gap). The constraint is
absolute in the gap, so a step's residual is taken up by the next step, never summed."""
COMPLIANCE_ITERATIONS = 12
"""Most solves of one step with press compliance."""


@dataclass(frozen=True, kw_only=True)
class ForceController:
    """Virtual press controller (thesis eqs. 4.14, 4.15; update law reconstructed by smcsim).

    ``max_force`` ``F_max`` in N (> 0) triggers the switch; ``final_speed`` ``hdot_M`` in
    m/s (> 0) is the final profile speed; ``proportional`` ``P_p`` (>= 0, dimensionless)
    and ``integral`` ``P_i`` (>= 0, 1/s) are the gains; ``error_scale`` picks the speed
    ``s_n`` in m/s that turns the relative force error ``e_n = (F_max - F_n) / F_max`` into
    the speed error ``dE_n = s_n e_n`` of the update (``n_s`` the switch step)

        hdot_n+1 = max(hdot_n + s_n (P_p e_n + P_i dt sum_{q=n_s..n} e_q), 0).

    Both forms are smcsim reconstructions of the garbled thesis eqs. 4.14/4.15:

    * ``"final_speed"`` (default): ``s_n = hdot_M``, the literal physics.md reconstruction
      ``hdot_n+1 = hdot_n + P_p dE_n + P_i dt sum dE_q``. Its loop gain
      ``g = K hdot_M / F_max`` grows with the plant stiffness; at the held force
      ``K = F_max / hdot``, so on a stiffening viscous plant the force oscillates step to
      step (growing) once the holding speed falls below about ``hdot_M / 4``: it is stable
      for ``hdot >= hdot_M / 4``.
    * ``"current_speed"``, recommended when the force is dominated by viscous squeeze flow:
      ``s_n = max(hdot_n, RESTART_FRACTION hdot_M)`` with ``hdot_n`` the speed of the step
      that produced ``F_n`` (the profile speed before any step). The update is
      multiplicative, ``hdot_n+1 = hdot_n (1 + P_p e_n + P_i dt sum e_q)``: for a viscous
      plant ``F = K hdot``, ``x = F / F_max``, it reads ``x_n+1 = x_n (1 + P_p (1 - x_n) +
      ...)`` and, linearised at the held force, its loop gain is 1 whatever ``K``; a
      stiffening plant (squeeze flow, ``K ~ 1 / h^3``) stays stable until the holding speed
      falls below ``RESTART_FRACTION hdot_M / 4``. The integral term is scaled with the
      current speed too (not a sum of errors each scaled with its own step's speed): such a
      sum would keep errors weighted with the high speeds of the past, drive the speed to
      the clip at 0 once the speed has fallen and leave the press stopped below ``F_max``
      (-2.7 % on a spring-damper plant).

    ``damping`` ``P_d`` (>= 0, dimensionless, default 0 = the physics.md form) adds
    ``s_n P_d (e_n - e_n-1)`` [smcsim choice, see the module docstring]: damping for a
    force that follows the gap; it must stay 0 on purely viscous plants (``g P_d < 1``).

    The floor ``RESTART_FRACTION hdot_M`` (1e-3 hdot_M) on ``s_n`` (``"current_speed"``)
    acts only when the speed is (nearly) 0. Without it a speed clipped to 0 could never
    leave 0 again, and a speed decaying towards 0 (elastic plant: to ~1e-56 m/s) would take
    seconds to grow back when the force relaxes below ``F_max`` (and then overshoot, the
    error sum having grown meanwhile). With it the press restarts and the speed grows from
    the floor by about a factor ``1 + P_p e`` per step, so a smaller floor costs only
    ``~ln(1/RESTART_FRACTION) / (P_p e)`` steps, while it widens the stable range
    (:meth:`critical_sensitivity`). While the press stands still with ``F > F_max`` the
    error sum keeps falling (no anti-windup, as for ``"final_speed"``), so a restart waits
    until it has recovered.

    Limits: see :meth:`critical_sensitivity`. A purely elastic plant (force set by the gap
    alone) overshoots and then stays above ``F_max``, because the press never opens. For
    such plants (also yield-stress friction with a compressible charge) ``"current_speed"``
    brakes less hard as the speed falls and overshoots more than ``"final_speed"``
    (elastic k = 1e10 N/m at 1 mm/s: 9.3 % against 6.7 %).
    """

    RESTART_FRACTION: ClassVar[float] = 1e-3
    """Floor of the ``"current_speed"`` error scale, as a fraction of ``hdot_M``."""

    max_force: float
    final_speed: float
    proportional: float = 0.5
    integral: float = 0.5
    error_scale: str = ERROR_SCALES[0]
    damping: float = 0.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        for attribute, unit, closed in (
            ("max_force", "N", False),
            ("final_speed", "m/s", False),
            ("proportional", "", True),
            ("integral", "1/s", True),
            ("damping", "", True),
        ):
            check = validate.non_negative if closed else validate.positive
            object.__setattr__(
                self, attribute, check(f"{name}.{attribute}", getattr(self, attribute), unit)
            )
        validate.one_of(f"{name}.error_scale", self.error_scale, ERROR_SCALES)

    @classmethod
    def for_profile(
        cls,
        profile: PressProfile,
        *,
        max_force: float,
        proportional: float = 0.5,
        integral: float = 0.5,
        error_scale: str = ERROR_SCALES[0],
        damping: float = 0.0,
    ) -> ForceController:
        """Controller whose ``final_speed`` is the profile's final speed ``hdot_M``.

        ``error_scale``: ``"final_speed"`` by default (physics.md form, stable on a
        stiffening viscous plant while ``hdot >= hdot_M / 4``); pass ``"current_speed"``
        when the force is dominated by viscous squeeze flow (see :class:`ForceController`).
        """
        return cls(
            max_force=max_force,
            final_speed=profile.final_speed,
            proportional=proportional,
            integral=integral,
            error_scale=error_scale,
            damping=damping,
        )

    def _scale(self, speed: float | None) -> float:
        if self.error_scale == "final_speed" or speed is None:
            return self.final_speed
        return max(float(speed), self.RESTART_FRACTION * self.final_speed)

    def error(self, force: float, speed: float | None = None) -> float:
        """Normalised force error ``dE = s (F_max - F) / F_max`` in m/s (eq. 4.15).

        ``speed``: ``hdot_n`` in m/s, the speed of the step that produced ``force``. The
        scale ``s`` is ``hdot_M`` for ``"final_speed"`` and ``max(speed,
        RESTART_FRACTION hdot_M)`` for ``"current_speed"`` (``hdot_M`` for ``speed=None``).
        """
        return self._scale(speed) * (self.max_force - force) / self.max_force

    def critical_sensitivity(self, dt: float) -> float:
        """Largest ``K = dF/dhdot`` in N s/m for which the force-controlled loop is stable.

        For a plant whose force responds at once to the speed (e.g. viscous squeeze flow),
        linearised at the held force ``F_max = K hdot*``: with ``x_n = hdot_n - hdot*`` and
        the loop gain ``g = K s* / F_max`` (``s*`` the error scale at ``hdot*``) the update
        ``x_n+1 = x_n - g (P_p x_n + P_i dt sum_q x_q + P_d (x_n - x_n-1))`` has the
        characteristic polynomial
        ``z^3 + (g (P_p + P_i dt + P_d) - 2) z^2 + (1 - g P_p - 2 g P_d) z + g P_d``.
        Without damping (``P_d = 0``) it is ``z`` times
        ``z^2 - (2 - g (P_p + P_i dt)) z + 1 - g P_p`` and the Jury criterion gives
        stability for ``0 < g < G = 4 / (2 P_p + P_i dt)``; with damping ``G`` is the
        smallest ``g`` at which a root leaves the unit circle, found by bisection
        (``g P_d < 1`` is necessary, so ``G < 1 / P_d``).

        ``"final_speed"``: ``g = K hdot_M / F_max``, so ``K_crit = G F_max / hdot_M``
        (about ``4 F_max / hdot_M`` for the default gains).
        ``"current_speed"``: ``g = max(1, K RESTART_FRACTION hdot_M / F_max)``, so
        ``K_crit = G F_max / (RESTART_FRACTION hdot_M)`` (the holding speed may fall to
        ``RESTART_FRACTION hdot_M / G``) if ``G > 1``, and 0 (unstable at any ``K``) if
        ``G <= 1``. Infinite without feedback (all gains 0).
        """
        dt = validate.positive("dt", dt, "s")
        gain = 2.0 * self.proportional + self.integral * dt
        if gain == 0.0 and self.damping == 0.0:
            return math.inf
        limit = 4.0 / gain if self.damping == 0.0 else self._damped_limit(dt)
        if self.error_scale == "final_speed":
            return limit * self.max_force / self.final_speed
        if limit <= 1.0:
            return 0.0
        return limit * self.max_force / (self.RESTART_FRACTION * self.final_speed)

    def _damped_limit(self, dt: float) -> float:
        """Loop gain ``G`` at which the cubic of :meth:`critical_sensitivity` turns unstable."""
        p, i, d = self.proportional, self.integral * dt, self.damping

        def stable(g: float) -> bool:
            roots = np.roots([1.0, g * (p + i + d) - 2.0, 1.0 - g * p - 2.0 * g * d, g * d])
            return bool(np.max(np.abs(roots)) < 1.0)

        low, high = 0.0, 1.0 / d
        if not stable(1e-9 * high):
            return 0.0
        low = 1e-9 * high
        for _ in range(200):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if stable(middle) else (low, middle)
        return low

    def step(
        self, state: ControllerState, force: float, dt: float, profile_speed: float
    ) -> tuple[float, ControllerState]:
        """Closing speed in m/s for the next step of ``dt`` s, and the new state.

        ``force``: force in N measured at ``state.time`` (after the step that used
        ``state.speed``); ``profile_speed``: profile speed in m/s at the current gap, used
        until the switch (and as ``hdot_n`` if the very first force already exceeds
        ``F_max``). The switch happens once, at the first ``force >= max_force``; the
        speed is clipped at 0. ``state.error_sum`` sums the errors at the scale
        ``hdot_M``; ``"current_speed"`` multiplies the whole increment by ``s_n / hdot_M``.
        """
        force = validate.finite("force", force, "N")
        dt = validate.positive("dt", dt, "s")
        profile_speed = validate.non_negative("profile_speed", profile_speed, "m/s")
        if not state.force_controlled:
            if force < self.max_force:
                return profile_speed, _advanced(state, profile_speed, dt)
            state = replace(state, switch_step=state.step, switch_time=state.time, error_sum=0.0)
        previous = profile_speed if state.speed is None else state.speed
        error = self.error(force)
        error_sum = state.error_sum + error
        change = 0.0 if state.last_error is None else error - state.last_error
        increment = (
            self.proportional * error + self.integral * dt * error_sum + self.damping * change
        )
        if self.error_scale == "current_speed":
            increment *= self._scale(previous) / self.final_speed
        speed = max(previous + increment, 0.0)
        return speed, _advanced(state, speed, dt, error_sum=error_sum, last_error=error)


@dataclass(frozen=True, kw_only=True)
class Press:
    """Profile, optional force controller and optional compliance of one press.

    ``compliance``: the press stiffness ``k_press`` in N/m (> 0) that describes its
    compliance (see :func:`compliance_from`); None for a rigid press.
    """

    profile: PressProfile
    controller: ForceController | None = None
    compliance: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.profile, PressProfile):
            raise TypeError(f"Press.profile must be a PressProfile, got {self.profile!r}")
        if self.controller is not None and not isinstance(self.controller, ForceController):
            raise TypeError(
                f"Press.controller must be a ForceController or None, got {self.controller!r}"
            )
        if self.compliance is not None:
            stiffness = validate.positive("Press.compliance", self.compliance, "N/m")
            object.__setattr__(self, "compliance", stiffness)

    def initial_state(self, time: float = 0.0) -> ControllerState:
        """State before the first step, starting at ``time`` in s."""
        return ControllerState(time=validate.finite("time", time, "s"))

    def commanded_speed(
        self, gap: float, force: float, dt: float, state: ControllerState
    ) -> tuple[float, ControllerState]:
        """Closing speed in m/s for the next step of ``dt`` s, and the new state.

        ``gap``: commanded (press-measured) gap in m at ``state.time``; ``force``: force in N
        measured there. Without a controller the press follows the profile at any force.
        """
        profile_speed = self.profile.speed(float(gap))
        if self.controller is None:
            dt = validate.positive("dt", dt, "s")
            return profile_speed, _advanced(state, profile_speed, dt)
        return self.controller.step(state, force, dt, profile_speed)

    def true_gap(
        self, commanded_gap: float | np.ndarray, force: float | np.ndarray
    ) -> float | np.ndarray:
        """True gap in m: ``commanded_gap + force / k_press`` (broadcast; rigid: unchanged)."""
        return self._shifted(commanded_gap, force, 1.0)

    def commanded_gap(
        self, true_gap: float | np.ndarray, force: float | np.ndarray
    ) -> float | np.ndarray:
        """Commanded gap in m that gives ``true_gap`` under ``force``:
        ``true_gap - force / k_press``, the inverse of :meth:`true_gap`."""
        return self._shifted(true_gap, force, -1.0)

    def compliant_step(
        self,
        step: Callable[[float], tuple[float, Any]],
        *,
        gap: float,
        commanded_gap: float,
        dt: float,
        guess: float,
    ) -> tuple[float, float, Any]:
        """The step of ``dt`` s at the true closing speed ``v`` (m/s) the press compliance
        sets, as ``(v, force, result)``.

        ``step(v)`` solves the step at closing speed ``v`` from the true ``gap`` (m) and
        returns ``(force N, result)``; ``commanded_gap`` m is the commanded gap at the end
        of the step. The true gap there must be ``commanded_gap + F(v) / k_press``
        (backward Euler of the compliance constraint):
        ``r(v) = gap - v dt - commanded_gap - F(v) / k_press = 0``, solved by secant
        iterations from ``guess`` (the first slope assumes a viscous plant ``F ~ v``) to
        ``|r| <= COMPLIANCE_TOLERANCE |gap - commanded_gap|``; a linear plant
        ``F = F0 + K v`` settles in the second solve (a third confirms it unless ``F0``
        is 0). A rigid press has no such constraint: ``ValueError``. Raises
        :class:`PressComplianceError` if the iterations do not converge in
        ``COMPLIANCE_ITERATIONS`` solves."""
        dt = validate.positive("dt", dt, "s")
        if self.compliance is None:
            raise ValueError("Press.compliant_step needs a compliant press (compliance k_press)")
        k = self.compliance
        tolerance = COMPLIANCE_TOLERANCE * max(abs(gap - commanded_gap), 1e-5 * gap)
        speed = float(guess)
        force, result = step(speed)
        residual = gap - speed * dt - self.true_gap(commanded_gap, force)
        slope = -dt - max(force, 0.0) / max(abs(speed), 1e-12) / k
        for _ in range(COMPLIANCE_ITERATIONS - 1):
            if abs(residual) <= tolerance:
                return speed, force, result
            trial = speed - residual / slope
            trial_force, trial_result = step(trial)
            trial_residual = gap - trial * dt - self.true_gap(commanded_gap, trial_force)
            if trial != speed and trial_residual != residual:
                slope = (trial_residual - residual) / (trial - speed)
            speed, force, result, residual = trial, trial_force, trial_result, trial_residual
        if abs(residual) <= tolerance:
            return speed, force, result
        raise PressComplianceError(
            f"press compliance: the true gap did not settle in {COMPLIANCE_ITERATIONS} "
            f"solves (residual {residual:.3g} m at the gap {gap:.6g} m)"
        )

    def _shifted(self, gap, force, sign: float) -> float | np.ndarray:
        gap = np.asarray(gap, dtype=float)
        force = np.asarray(force, dtype=float)
        stiffness = math.inf if self.compliance is None else self.compliance
        shifted = gap + sign * force / stiffness
        return float(shifted) if shifted.ndim == 0 else shifted


def compliance_from(displacement: float, force: float) -> float:
    """Press stiffness ``k_press = force / displacement`` in N/m from an empty press stroke.

    ``displacement``: apparent displacement in m (> 0) read under ``force`` in N (> 0).
    Thesis 8.3: 0.2 mm at 4400 kN gives ``k_press = 2.2e10 N/m``.
    """
    displacement = validate.positive("displacement", displacement, "m")
    force = validate.positive("force", force, "N")
    return force / displacement
