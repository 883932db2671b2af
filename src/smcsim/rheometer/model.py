"""The 1D press rheometer model (thesis 4.2, 4.3; physics.md 4.1), Lagrangian cells.

A plaque of width B is pressed in a gap h(t); the charge lies between the closed end
x = 0 and the flow front X(t). Plug flow, fibers in plane, no flow across the width
(D_yy = 0), ``D_zz = hdot / h``. The charge is cut into N cells whose nodes move with
the material (a Lagrangian form of the thesis's normalised coordinate x* = x/X):

* mass (4.33): each cell keeps its mass m_i, so ``rho_i = m_i / (B h l_i)`` and mass is
  conserved exactly;
* momentum (4.34), quasi-static (rho v_dot dropped): ``d sigma_xx / dx = 2 tau(|v|) sgn(v) / h``
  with ``sigma_xx = -p(rho) + V_xxxx D_xx + V_xxzz D_zz`` and the friction law tau on
  both mold faces; ``v = 0`` at x = 0 and ``sigma_xx = 0`` at the front while filling;
  the step in which the front reaches the mold end is shortened so that it ends there
  (:func:`_fill_step`), after which the front stops (``v = 0``) and the pressure builds (4.41);
  a velocity-weakening law (the ``"blend"`` transition) is replaced by its monotone
  relaxation :func:`smcsim.rheology.friction.relaxed_friction` [smcsim choice]: with the
  weakening law itself the quasi-static balance is ill-posed (non-unique solutions,
  cell-scale stick-slip; an earlier explicit-in-time friction magnitude moved the
  press_rheometer_50 front between 643 and 712 mm under bitwise-equivalent codings and
  let the force jump between 0.85 and 1.11 F_max under force control); with the
  relaxation a 1e-12 relative change of the charge thickness moves the final front by
  ~1e-10 mm;
* orientation (4.35 - 4.37): any registered model and closure with
  ``L = diag(D_xx, 0, D_zz)`` per cell (Jeffery with xi = 1 gives the thesis's equations);
* V from :func:`smcsim.rheology.suspension.viscosity_tensor` (no second hand-derived copy);
* force (4.44): ``F = -B sum_i l_i sigma_zz,i``; sensors read the mold normal stress
  ``-sigma_zz`` at their position once the front has passed it;
* temperature: the mean-temperature series (4.26) of the closing slab feeds
  ``eta(T_bar, gamma_dot)``, at the Fourier number ``Fo = int_0^t kappa / (rho c_p h^2) dt``
  accumulated step by step (exact for the gap, which is linear in time over a step:
  ``dFo = kappa dt / (rho c_p h_start h_end)``); at constant closing speed it is the thesis's
  ``kappa t / (rho c_p h0 h)``.

Time stepping [smcsim choice]: backward Euler for positions and densities with a Newton
solve of the momentum balance for the node velocities (tridiagonal), classical RK4 for
the orientation with the step's velocity gradient, the press speed from the profile or
the force controller of :mod:`smcsim.press` between steps. A step whose Newton solve
fails is retried with half the step. One step is :meth:`RheometerStepper.step` (a
:class:`RheometerState` to the next); :func:`simulate` loops over it, and so does the
:class:`~smcsim.simulation.loop.Simulation` loop of :mod:`smcsim.simulation.rheometer`.
SI units throughout.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from smcsim.core import validate
from smcsim.core.tridiagonal import tridiagonal_solve
from smcsim.orientation import closure as get_closure
from smcsim.orientation import rate
from smcsim.press import ControllerState, Press, PressComplianceError
from smcsim.rheology.eos import LinearEOS, TabulatedEOS
from smcsim.rheology.friction import FreeSlip, FrictionLaw, solver_law
from smcsim.rheology.paste import NewtonianViscosity
from smcsim.rheology.suspension import viscosity_tensor
from smcsim.rheology.thermal import (
    ThermalProperties,
    fourier_number_increment,
    mean_temperature_at_fourier_number,
)
from smcsim.tensors import check_orientation_tensor

__all__ = [
    "HISTORY_COLUMNS",
    "ChargeState",
    "RheometerError",
    "RheometerHistory",
    "RheometerSetup",
    "RheometerState",
    "RheometerStepper",
    "simulate",
]

HISTORY_COLUMNS: tuple[str, ...] = (
    "time_s",
    "gap_m",
    "speed_m_s",
    "force_N",
    "front_m",
    "mean_temperature_K",
    "A_xx",
    "A_yy",
    "A_xy",
)


class RheometerError(RuntimeError):
    """The solver could not continue; ``history`` holds the steps computed so far
    (:func:`simulate` fills it in; None from :meth:`RheometerStepper.step`)."""

    def __init__(self, message: str, history: RheometerHistory | None = None) -> None:
        super().__init__(message)
        self.history = history


@dataclass(frozen=True, kw_only=True)
class RheometerSetup:
    """Everything the 1D model needs (SI units). Validated at construction.

    Geometry: ``mold_length`` L and ``width`` B of the plaque, ``stack_length`` X0 and
    ``initial_gap`` h0 (the charge thickness) in m. Material: ``density`` rho0 in kg/m^3,
    ``viscosity`` a callable ``eta(T, gamma_dot)`` in Pa s, ``eos`` p(de), ``friction``
    law. Fibers: ``volume_fraction``, ``aspect_ratio``, ``suspension`` eta2 model and
    its ``suspension_parameters``, ``shear_number``, ``interaction_coefficient`` (kD).
    Orientation: ``initial_orientation`` (3, 3), ``orientation_model`` (None keeps the
    orientation constant), ``closure``, ``orientation_parameters``, ``shape_factor`` xi.
    Temperature: ``thermal`` properties (None: isothermal at ``initial_temperature``),
    ``mold_temperature``, ``initial_temperature`` in K. Press, ``sensors`` (positions in
    m), ``cells``, ``time_step`` in s, and the end: ``final_gap`` (m) and/or ``end_time``
    (s), whichever comes first.
    """

    mold_length: float
    width: float
    stack_length: float
    initial_gap: float
    press: Press
    density: float = 1900.0
    viscosity: Callable[[np.ndarray, np.ndarray], np.ndarray] = field(
        default_factory=NewtonianViscosity
    )
    eos: LinearEOS | TabulatedEOS = field(default_factory=LinearEOS)
    friction: FrictionLaw = field(default_factory=FreeSlip)
    volume_fraction: float = 0.0
    aspect_ratio: float = 1.0
    suspension: str = "none"
    suspension_parameters: Mapping[str, float | str] = field(default_factory=dict)
    shear_number: float = 0.0
    interaction_coefficient: float = 0.0
    initial_orientation: np.ndarray = field(default_factory=lambda: np.diag([0.5, 0.5, 0.0]))
    orientation_model: str | None = "jeffery"
    closure: str = "ibof"
    orientation_parameters: Mapping[str, float] = field(default_factory=dict)
    shape_factor: float = 1.0
    thermal: ThermalProperties | None = None
    mold_temperature: float = 418.15
    initial_temperature: float = 298.15
    sensors: tuple[float, ...] = ()
    cells: int = 50
    time_step: float = 0.01
    final_gap: float | None = None
    end_time: float | None = None

    def __post_init__(self) -> None:
        for name in ("mold_length", "width", "stack_length", "initial_gap", "density", "time_step"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} = {value!r} is outside the allowed range (0, inf)")
        if self.stack_length > self.mold_length:
            raise ValueError(
                f"stack_length = {self.stack_length!r} m is outside the allowed range "
                f"(0, mold_length = {self.mold_length!r}] m"
            )
        if not (isinstance(self.cells, int) and 2 <= self.cells <= 100_000):
            raise ValueError(f"cells = {self.cells!r} is outside the allowed range [2, 100000]")
        if self.final_gap is None and self.end_time is None:
            raise validate.error(
                "end_time",
                None,
                "no end: neither final_gap nor end_time is given",
                "final_gap or end_time, or both",
            )
        if self.final_gap is not None and not 0.0 < self.final_gap < self.initial_gap:
            raise ValueError(
                f"final_gap = {self.final_gap!r} m is outside the allowed range "
                f"(0, initial_gap = {self.initial_gap!r}) m"
            )
        if self.end_time is not None:
            validate.in_range(
                "end_time", self.end_time, lower=0.0, lower_closed=False, upper=np.inf, unit="s"
            )
        for position in self.sensors:
            if not 0.0 <= position <= self.mold_length:
                raise ValueError(
                    f"sensor position {position!r} m is outside the mold "
                    f"[0, {self.mold_length!r}] m"
                )
        check_orientation_tensor(self.initial_orientation, name="initial_orientation")
        if self.friction.no_slip:
            raise ValueError(
                "friction: no_slip is not available in the 1D plug-flow model (the plug "
                "would not move); use a hydrodynamic law with a large coefficient"
            )
        if self.final_gap is not None and self.press.controller is None:
            self.press.profile.time_to_close(self.initial_gap, self.final_gap)


@dataclass
class RheometerHistory:
    """Results per time step: ``columns`` names, ``values (steps, columns)``; sensor
    readings ``sensor_values (steps, n_sensors)`` in Pa under ``sensor_columns``; events
    in ``summary``; the cell fields
    of the last step in ``cells`` (centre_m, length_m, density_kg_m3, pressure_Pa,
    sigma_zz_Pa, velocity_m_s at the nodes, orientation (N, 3, 3))."""

    columns: tuple[str, ...]
    sensor_columns: tuple[str, ...] = ()
    values: list[list[float]] = field(default_factory=list)
    sensor_values: list[list[float]] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    cells: dict = field(default_factory=dict)

    def array(self) -> np.ndarray:
        return np.array(self.values, dtype=float).reshape(-1, len(self.columns))

    def sensors(self) -> np.ndarray:
        return np.array(self.sensor_values, dtype=float).reshape(
            len(self.sensor_values), len(self.sensor_columns)
        )

    def append(self, row: list[float]) -> None:
        """Add one row of :attr:`RheometerStepper.columns` (history, then sensors)."""
        self.values.append(list(row[: len(self.columns)]))
        self.sensor_values.append(list(row[len(self.columns) :]))

    def table(self) -> tuple[tuple[str, ...], np.ndarray]:
        """All columns (history then sensors) and their values, for a CSV file."""
        return self.columns + self.sensor_columns, np.hstack([self.array(), self.sensors()])

    def column(self, name: str) -> np.ndarray:
        return self.array()[:, self.columns.index(name)]


@dataclass
class ChargeState:
    """The charge at one time: ``time`` s, the press's ``commanded_gap`` and the true
    ``gap`` m (equal for a rigid press), the commanded closing ``speed`` m/s of the coming
    step, the cell ``nodes`` and node ``velocity`` of the step into this state, the cells'
    ``orientation``, the mold ``force`` N, whether the front has reached the mold end
    (``filled``) and the Fourier number of the closing slab."""

    time: float
    commanded_gap: float
    gap: float
    speed: float
    nodes: np.ndarray  # (N + 1,) positions, node 0 at x = 0
    velocity: np.ndarray  # (N + 1,)
    orientation: np.ndarray  # (N, 3, 3)
    force: float
    filled: bool
    fourier_number: float  # Fo = int_0^t kappa / (rho c_p h^2) dt of the charge (0 if isothermal)


@dataclass
class RheometerState:
    """The 1D model between two steps: everything :meth:`RheometerStepper.step` needs and
    a restart must restore. ``charge``; the force controller's ``press`` state; the mold's
    ``true_speed`` m/s over the last step (the commanded speed for a rigid press); the
    cells' ``sigma_zz`` Pa, ``lengths`` m and ``pressure`` Pa (N,) of the step into this
    state (zeros at t = 0); ``steps`` taken; ``switch_time`` s and ``fill_time`` s once
    reached; the solver's step ``attempts`` and momentum-residual evaluations so far."""

    charge: ChargeState
    press: ControllerState
    true_speed: float
    sigma_zz: np.ndarray
    lengths: np.ndarray
    pressure: np.ndarray
    steps: int = 0
    switch_time: float | None = None
    fill_time: float | None = None
    attempts: int = 0
    residual_evaluations: int = 0


def _fourier_number(setup: RheometerSetup, state: ChargeState, dt: float, gap: float) -> float:
    """``Fo`` at the end of a step of ``dt`` s from ``state`` to the true ``gap`` (m)."""
    if setup.thermal is None:
        return 0.0
    increment = fourier_number_increment(
        dt, start_thickness=state.gap, end_thickness=gap, properties=setup.thermal
    )
    return state.fourier_number + float(increment)


def _temperature(setup: RheometerSetup, fourier_number: float) -> float:
    """Mean charge temperature T_bar (K) at the Fourier number ``Fo`` (thesis 4.26)."""
    if setup.thermal is None:
        return setup.initial_temperature
    return float(
        mean_temperature_at_fourier_number(
            fourier_number,
            mold_temperature=setup.mold_temperature,
            initial_temperature=setup.initial_temperature,
        )
    )


class _Cells:
    """Stresses of the cells for given node velocities (one backward-Euler step)."""

    def __init__(self, setup: RheometerSetup, masses: np.ndarray, lengths: np.ndarray) -> None:
        self.setup = setup
        self.masses = masses
        self.old_lengths = lengths
        self.reference = setup.density * setup.width
        self.evaluations = 0
        self.friction = solver_law(setup.friction)

    def unit_viscosity_components(self, A: np.ndarray) -> np.ndarray:
        """(V_xxxx, V_xxzz, V_zzxx, V_zzzz) per cell for eta = 1 Pa s (V is linear in eta)."""
        s = self.setup
        V = viscosity_tensor(
            A,
            get_closure(s.closure)(A),
            viscosity=1.0,
            volume_fraction=s.volume_fraction,
            aspect_ratio=s.aspect_ratio,
            suspension=s.suspension,
            suspension_parameters=dict(s.suspension_parameters),
            shear_number=s.shear_number,
            interaction_coefficient=s.interaction_coefficient,
        )
        return np.stack([V[:, 0, 0, 0, 0], V[:, 0, 0, 2, 2], V[:, 2, 2, 0, 0], V[:, 2, 2, 2, 2]])

    def evaluate(self, v: np.ndarray, dt: float, gap: float, Dzz: float, temperature: float, unit):
        """Lengths, strain rates, viscosities, pressures and stress ``sigma_xx`` per cell."""
        self.evaluations += 1
        lengths = self.old_lengths + dt * np.diff(v)
        # a trial with a cell length <= 0 gives NaN here and is rejected by the caller
        with np.errstate(invalid="ignore", divide="ignore"):
            Dxx = np.log(lengths / self.old_lengths) / dt  # logarithmic rate over the step
            strain = np.log(self.reference * gap * lengths / self.masses)
        trace = (Dxx + Dzz) / 3.0
        shear_rate = np.sqrt(2.0 * ((Dxx - trace) ** 2 + trace**2 + (Dzz - trace) ** 2))
        eta = np.asarray(self.setup.viscosity(temperature, np.nan_to_num(shear_rate)), dtype=float)
        pressure = self.setup.eos.pressure(strain)
        viscous = unit[0] * Dxx + unit[1] * Dzz
        sigma_xx = -pressure + eta * viscous
        # d sigma_xx / d Dxx including the shear thinning d eta / d gamma_dot (Newton slope)
        step = 1e-6 * np.maximum(shear_rate, 1e-9)
        eta_slope = (self.setup.viscosity(temperature, shear_rate + step) - eta) / step
        with np.errstate(invalid="ignore", divide="ignore"):
            rate_slope = np.where(shear_rate > 0.0, 2.0 * (Dxx - trace) / shear_rate, 0.0)
        tangent = eta * unit[0] + viscous * eta_slope * rate_slope
        return lengths, Dxx, eta, strain, pressure, sigma_xx, tangent


#: sgn(v) of the friction direction is smoothed below this slip speed (m/s), a sticking
#: zone of 0.1 mm/s that keeps a Coulomb-like law (finite stress at vanishing slip) usable
#: for Newton; 1e-5 m/s let press_rheometer_50 stall once a sticking zone formed.
SLIP_REGULARISATION = 1e-4


def _friction_force(law, v: np.ndarray, gap: float, spans: np.ndarray):
    """Friction on the dual cells, ``2 tau(|v|) sgn(v) / h * span``, and its derivative.

    ``law`` is :func:`~smcsim.rheology.friction.solver_law` of the case's law: a
    velocity-weakening law is relaxed, so the force is non-decreasing in ``v`` and the
    momentum balance has one solution, unless the case keeps it (``relaxed = false``;
    Newton may then fail).
    """
    speed = np.abs(v)
    delta = 1e-7 * np.maximum(speed, 1e-6)
    low = np.maximum(speed - delta, 0.0)
    magnitude = law.magnitude(speed)
    slope = (law.magnitude(speed + delta) - law.magnitude(low)) / (speed + delta - low)
    root = np.sqrt(v**2 + SLIP_REGULARISATION**2)
    direction = v / root
    direction_slope = SLIP_REGULARISATION**2 / root**3
    force = 2.0 / gap * magnitude * direction * spans
    return force, 2.0 / gap * (slope * np.abs(direction) + magnitude * direction_slope) * spans


def _momentum_residual(cells: _Cells, v, dt, gap, Dzz, temperature, unit):
    """Residual of the node momentum balances (nodes 1..N), its tridiagonal Jacobian
    (diagonal, off-diagonal) and the cell quantities; None if a cell length turns <= 0."""
    lengths, Dxx, eta, strain, pressure, sigma, tangent = cells.evaluate(
        v, dt, gap, Dzz, temperature, unit
    )
    if np.any(lengths <= 0.0) or not np.all(np.isfinite(sigma)):
        return None
    spans = 0.5 * lengths  # dual-cell lengths of nodes 1..N
    spans[:-1] += 0.5 * lengths[1:]
    friction, friction_slope = _friction_force(cells.friction, v[1:], gap, spans)
    residual = -friction
    residual[:-1] += sigma[1:] - sigma[:-1]
    residual[-1] -= sigma[-1]
    g = (dt * cells.setup.eos.stiffness(strain) + tangent) / lengths
    diagonal = -g - friction_slope
    diagonal[:-1] -= g[1:]
    scale = max(np.max(np.abs(sigma)), np.max(np.abs(pressure)), np.max(np.abs(friction)), 1.0)
    return residual, diagonal, g, float(scale), (lengths, Dxx, eta, pressure, sigma)


def _solve_velocities(cells: _Cells, v0: np.ndarray, dt, gap, Dzz, temperature, unit, filled):
    """Damped Newton iteration for the node velocities (backtracking on the residual).

    Unknowns are nodes 1..N while filling and 1..N-1 once the front has stopped. Returns
    ``(v, lengths, Dxx, eta, pressure, sigma_xx)`` or None when it does not converge.
    """
    n = v0.size - 1
    size = n - 1 if filled else n
    v = v0.copy()
    v[0] = 0.0
    if filled:
        v[n] = 0.0
    current = _momentum_residual(cells, v, dt, gap, Dzz, temperature, unit)
    if current is None:
        return None
    for _ in range(80):
        residual, diagonal, g, scale, fields = current
        norm = float(np.max(np.abs(residual[:size])))
        if norm <= 1e-9 * scale:
            return (v, *fields)
        # tridiagonal, symmetric Jacobian: d R_j / d v_(j+1) = d R_(j+1) / d v_j = g_j
        lower = np.zeros(size)
        upper = np.zeros(size)
        lower[1:] = upper[:-1] = g[1:size]
        step = tridiagonal_solve(lower, diagonal[:size], upper, -residual[:size])
        if not np.all(np.isfinite(step)):
            return None
        damping = 1.0
        energy = float(np.sum(residual[:size] ** 2))
        for _ in range(30):
            trial = v.copy()
            trial[1 : size + 1] += damping * step
            candidate = _momentum_residual(cells, trial, dt, gap, Dzz, temperature, unit)
            if candidate is not None and np.sum(candidate[0][:size] ** 2) < energy:
                break
            damping *= 0.5
        else:
            # no further decrease: accept a residual at the rounding level of the stresses
            return (v, *fields) if norm <= 1e-6 * scale else None
        v, current = trial, candidate
        if np.max(np.abs(damping * step)) <= 1e-14 * max(float(np.max(np.abs(v))), 1e-12):
            return (v, *current[4])
    return None


def _orientation_step(setup: RheometerSetup, A: np.ndarray, Dxx: np.ndarray, Dzz: float, dt: float):
    """Classical RK4 of dA/dt = rate(model, A, diag(Dxx, 0, Dzz)) over dt."""
    if setup.orientation_model is None:
        return A
    L = np.zeros((Dxx.size, 3, 3))
    L[:, 0, 0] = Dxx
    L[:, 2, 2] = Dzz

    def f(state):
        return rate(
            setup.orientation_model,
            state,
            L,
            xi=setup.shape_factor,
            closure=setup.closure,
            **setup.orientation_parameters,
        )

    k1 = f(A)
    k2 = f(A + 0.5 * dt * k1)
    k3 = f(A + 0.5 * dt * k2)
    k4 = f(A + dt * k3)
    return A + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class RheometerStepper:
    """The time step of the 1D model (module docstring) for any driver: :func:`simulate`
    and the :class:`~smcsim.simulation.loop.Simulation` loop step through this one class.

    ``initial_state()`` is the charge at t = 0; ``step(state, dt_max)`` the state after one
    step: ``dt = min(time_step, dt_max, end_time - t, (h - final_gap) / closing speed)``,
    halved up to 10 times while the Newton solve fails, the step that fills the mold
    shortened to end there (:func:`_fill_step`), then the press controller's speed for the
    next step; ``row(state)`` the history row (``columns``: :data:`HISTORY_COLUMNS` then
    one ``sensor_<k>_Pa`` per sensor). ``masses`` (N,) kg are the cells' masses.
    """

    def __init__(self, setup: RheometerSetup) -> None:
        self.setup = setup
        n = setup.cells
        self.initial_nodes = np.linspace(0.0, setup.stack_length, n + 1)
        self.masses = setup.density * setup.width * setup.initial_gap * np.diff(self.initial_nodes)
        self.sensor_columns = tuple(f"sensor_{i + 1}_Pa" for i in range(len(setup.sensors)))
        self.columns = HISTORY_COLUMNS + self.sensor_columns

    def initial_state(self) -> RheometerState:
        """The charge at rest at t = 0 and the press speed of the first step. A stack that
        covers the whole mold (a compaction run) starts filled: its end node stays at the
        mold end from the first step on."""
        s, n = self.setup, self.setup.cells
        covered = s.stack_length >= s.mold_length * (1.0 - 1e-12)
        orientation = np.asarray(s.initial_orientation, dtype=float)
        speed, press = s.press.commanded_speed(
            s.initial_gap, 0.0, s.time_step, s.press.initial_state()
        )
        charge = ChargeState(
            time=0.0,
            commanded_gap=s.initial_gap,
            gap=s.initial_gap,
            speed=speed,
            nodes=self.initial_nodes.copy(),
            velocity=np.zeros(n + 1),
            orientation=np.broadcast_to(orientation, (n, 3, 3)).copy(),
            force=0.0,
            filled=covered,
            fourier_number=0.0,
        )
        return RheometerState(
            charge=charge, press=press, true_speed=speed, sigma_zz=np.zeros(n),
            lengths=np.zeros(n), pressure=np.zeros(n), fill_time=0.0 if covered else None,
        )  # fmt: skip

    def finished(self, state: RheometerState) -> bool:
        """Whether the run has reached ``final_gap`` or ``end_time``."""
        s, charge = self.setup, state.charge
        if s.final_gap is not None and charge.gap <= s.final_gap * (1.0 + 1e-12):
            return True
        return s.end_time is not None and charge.time >= s.end_time * (1.0 - 1e-12)

    def step(self, state: RheometerState, dt_max: float = np.inf) -> RheometerState:
        """The state one step after ``state`` (of at most ``dt_max`` s; class docstring).

        Raises :class:`RheometerError` (without a history) when the momentum balance does
        not converge even at 1/1024 of the step. ``state`` is not changed."""
        s, masses = self.setup, self.masses
        old = state.charge
        counts = {"residual_evaluations": 0, "attempts": 0}
        dt = min(s.time_step, dt_max)
        if s.end_time is not None:
            dt = min(dt, s.end_time - old.time)
        closing = state.true_speed if s.press.compliance is not None else old.speed
        if s.final_gap is not None and closing > 0.0:
            dt = min(dt, (old.gap - s.final_gap) / closing)
        result = None
        for _ in range(11):
            result = _advance(s, old, masses, dt, counts)
            counts["attempts"] += 1
            if result is not None:
                break
            dt *= 0.5
        if result is not None and result[0].filled and not old.filled:
            result, dt = _fill_step(s, old, masses, dt, counts, result)
        if result is None:
            raise RheometerError(
                f"the momentum balance did not converge at t = {old.time:.6g} s, gap "
                f"{old.gap:.6g} m, even with a step of {dt:.3g} s"
            )
        charge, sigma_zz, lengths, pressure = result
        true_speed = (old.gap - charge.gap) / dt  # differs from the commanded if compliant
        speed, press = s.press.commanded_speed(charge.commanded_gap, charge.force, dt, state.press)
        charge = replace(charge, speed=speed)
        switch_time = state.switch_time
        if switch_time is None and press.switch_time is not None:
            switch_time = press.switch_time
        fill_time = state.fill_time
        if fill_time is None and charge.filled:
            fill_time = charge.time
        return RheometerState(
            charge=charge, press=press, true_speed=true_speed, sigma_zz=sigma_zz,
            lengths=lengths, pressure=pressure, steps=state.steps + 1,
            switch_time=switch_time, fill_time=fill_time,
            attempts=state.attempts + counts["attempts"],
            residual_evaluations=state.residual_evaluations + counts["residual_evaluations"],
        )  # fmt: skip

    def row(self, state: RheometerState) -> list[float]:
        """The history row of ``state``: :data:`HISTORY_COLUMNS` (the orientation is the
        mass-weighted mean of the cells), then the sensor readings in Pa (``-sigma_zz`` of
        the last step interpolated between cell centres, 0 before the front reaches the
        sensor and at t = 0)."""
        s, charge = self.setup, state.charge
        weights = self.masses / self.masses.sum()
        mean_A = np.einsum("n,nij->ij", weights, charge.orientation)
        values = [
            charge.time,
            charge.gap,
            charge.speed,
            charge.force,
            float(charge.nodes[-1]),
            _temperature(s, charge.fourier_number),
            float(mean_A[0, 0]),
            float(mean_A[1, 1]),
            float(mean_A[0, 1]),
        ]
        centres = 0.5 * (charge.nodes[:-1] + charge.nodes[1:])
        front = charge.nodes[-1]
        for position in s.sensors:
            if position > front or not np.any(state.lengths):
                values.append(0.0)
            else:
                values.append(float(np.interp(position, centres, -state.sigma_zz)))
        return values

    def cell_fields(self, state: RheometerState) -> dict:
        """The cell fields of the step into ``state`` ({} at t = 0, before any step): see
        :class:`RheometerHistory`."""
        if state.steps == 0:
            return {}
        charge = state.charge
        return {
            "centre_m": 0.5 * (charge.nodes[:-1] + charge.nodes[1:]),
            "length_m": state.lengths,
            "density_kg_m3": self.masses / (self.setup.width * charge.gap * state.lengths),
            "pressure_Pa": state.pressure,
            "sigma_zz_Pa": state.sigma_zz,
            "velocity_m_s": charge.velocity,
            "orientation": charge.orientation,
        }

    def summary(self, state: RheometerState, maximum_force: float | None) -> dict:
        """The run's numbers at ``state``: switch and fill time (s, None if not reached),
        ``maximum_force_N`` (the largest force of the history, given by the caller), final
        gap, time and front, the steps, the charge mass and the solver's step attempts and
        momentum-residual evaluations."""
        charge = state.charge
        return {
            "switch_time_s": state.switch_time,
            "fill_time_s": state.fill_time,
            "maximum_force_N": maximum_force,
            "final_gap_m": float(charge.gap),
            "final_time_s": float(charge.time),
            "final_front_m": float(charge.nodes[-1]),
            "steps": state.steps,
            "mass_kg": float(self.masses.sum()),
            "step_attempts": state.attempts,
            "residual_evaluations": state.residual_evaluations,
        }


def simulate(setup: RheometerSetup, *, progress: Callable[[float, float], None] | None = None):
    """Run the 1D press rheometer with :class:`RheometerStepper` from t = 0 to its end;
    returns a :class:`RheometerHistory` (one row at t = 0 and one per step).

    ``progress(time, gap)`` is called after every step. Raises :class:`RheometerError`
    (with the history so far) when a step cannot be solved even at a 1/1024 of the step.
    """
    stepper = RheometerStepper(setup)
    state = stepper.initial_state()
    history = RheometerHistory(columns=HISTORY_COLUMNS, sensor_columns=stepper.sensor_columns)
    history.append(stepper.row(state))
    while not stepper.finished(state):
        try:
            state = stepper.step(state)
        except RheometerError as error:
            history.cells = stepper.cell_fields(state)
            history.summary = stepper.summary(state, float(history.column("force_N").max()))
            error.history = history
            raise
        history.append(stepper.row(state))
        if progress is not None:
            progress(state.charge.time, state.charge.gap)
    history.cells = stepper.cell_fields(state)
    history.summary = stepper.summary(state, float(history.column("force_N").max()))
    return history


class _StepFailed(Exception):
    """A trial step of the press compliance iterations failed (Newton or a closed gap)."""


def _advance(s: RheometerSetup, state: ChargeState, masses: np.ndarray, dt: float, counts: dict):
    """One step of length dt from ``state``; None if the Newton solve fails. Adds the
    number of momentum-residual evaluations to ``counts["residual_evaluations"]``.

    A rigid press closes to the commanded gap; a compliant one to the true gap
    ``h_c + F / k_press`` with the step's own force (:meth:`smcsim.press.Press.compliant_step`,
    backward Euler of the compliance)."""
    commanded = state.commanded_gap - dt * state.speed
    if s.press.compliance is None:
        return _advance_to(s, state, masses, dt, counts, commanded, commanded)

    def step(speed: float):
        result = _advance_to(s, state, masses, dt, counts, commanded, state.gap - speed * dt)
        if result is None:
            raise _StepFailed
        return result[0].force, result

    try:
        _, _, result = s.press.compliant_step(
            step, gap=state.gap, commanded_gap=commanded, dt=dt, guess=state.speed
        )
    except (_StepFailed, PressComplianceError):
        return None
    return result


def _advance_to(
    s, state: ChargeState, masses, dt: float, counts: dict, commanded: float, gap: float
):
    """The step of :func:`_advance` to the true ``gap`` m (commanded gap ``commanded`` m)."""
    if gap <= 0.0:
        return None
    Dzz = np.log(gap / state.gap) / dt  # logarithmic rate, consistent with the cells
    time = state.time + dt
    fourier_number = _fourier_number(s, state, dt, gap)
    temperature = _temperature(s, fourier_number)
    cells = _Cells(s, masses, np.diff(state.nodes))
    unit = cells.unit_viscosity_components(state.orientation)
    solved = _solve_velocities(cells, state.velocity, dt, gap, Dzz, temperature, unit, state.filled)
    counts["residual_evaluations"] += cells.evaluations
    if solved is None:
        return None
    v, lengths, Dxx, eta, pressure, _ = solved
    nodes = np.concatenate([[0.0], np.cumsum(lengths)])
    filled = state.filled
    if not filled and nodes[-1] >= s.mold_length:
        filled = True
    A = _orientation_step(s, state.orientation, Dxx, Dzz, dt)
    sigma_zz = -pressure + eta * (unit[2] * Dxx + unit[3] * Dzz)
    force = float(-s.width * np.sum(lengths * sigma_zz))
    new_state = ChargeState(
        time=time,
        commanded_gap=commanded,
        gap=gap,
        speed=state.speed,
        nodes=nodes,
        velocity=v,
        orientation=A,
        force=force,
        filled=filled,
        fourier_number=fourier_number,
    )
    return new_state, sigma_zz, lengths, pressure


#: The step that fills the mold ends with the flow front within this fraction of the mold
#: length (about the accuracy of the front from the Newton tolerance of the velocities).
FILL_TOLERANCE = 1e-12


def _fill_step(
    s: RheometerSetup, state: ChargeState, masses: np.ndarray, dt: float, counts, overshoot
):
    """The step from ``state`` (front ``X_n < L``) that ends when the front reaches the mold
    end ``L``: returns ``(result, dt_fill)``, or ``(None, dt_fill)`` if a step fails.

    ``overshoot`` is the solved step of ``dt`` whose front passes L. The step is shortened to
    the root ``dt_fill`` of ``g(tau) = X(tau) - L`` (the time at which the front boundary
    condition changes from zero traction to ``v = 0``, thesis 4.41), by the Illinois
    regula falsi on the bracket ``g(0) = X_n - L < 0 <= g(dt)``, each trial a full step,
    until ``|g| <= FILL_TOLERANCE L``. The front node is then placed at ``L`` exactly: this
    changes the last cell's length by at most that tolerance, and mass is conserved exactly
    as every cell keeps its mass (``rho_i = m_i / (B h l_i)``). Clamping the overshooting
    step's front instead would compact the charge by ``v_front dt / L`` with no force
    balance behind it.
    """
    length = s.mold_length
    low, low_excess = 0.0, float(state.nodes[-1]) - length
    high, high_excess = dt, float(overshoot[0].nodes[-1]) - length
    result, tau, excess, side = overshoot, dt, high_excess, 0
    for _ in range(60):
        if abs(excess) <= FILL_TOLERANCE * length or high - low <= 1e-15 * dt:
            break
        tau = (low * high_excess - high * low_excess) / (high_excess - low_excess)
        result = _advance(s, state, masses, tau, counts)
        counts["attempts"] += 1
        if result is None:
            return None, tau
        excess = float(result[0].nodes[-1]) - length
        if excess >= 0.0:
            high, high_excess = tau, excess
            low_excess *= 0.5 if side == 1 else 1.0
            side = 1
        else:
            low, low_excess = tau, excess
            high_excess *= 0.5 if side == -1 else 1.0
            side = -1
    new_state, sigma_zz, _, pressure = result
    nodes = new_state.nodes.copy()
    nodes[-1] = length
    return (replace(new_state, nodes=nodes, filled=True), sigma_zz, np.diff(nodes), pressure), tau
