"""One step of the 3D creeping flow in a closing mold: layout, momentum solve, fill update.

The SMC volume is stored per grid cell (``smc_volume``, m^3). Each step

1. builds the :class:`~smcsim.flow.layout.Layout` of the cavity at the current stroke
   (partial cells merged) with the fluid cells (full of SMC; the others hold air and
   perhaps some SMC at the flow front, and carry zero pressure);
2. solves the quasi-static momentum balance (:mod:`smcsim.flow.momentum`: Picard
   iterations on the shear-rate dependent viscosity and on the secant slip coefficient
   ``tau(|v_s|) / |v_s|`` of a nonlinear friction law, both lagged within a step);
3. moves SMC volume through the faces, donor-cell upwind, then moves the upper mold and
   hands the volume of cells the mold has closed (or merged) to the open cell of the
   column that now contains them, and marks full cells fluid
   (:mod:`smcsim.flow.transport`: the transport and the fill rules); heat is conducted
   (:mod:`smcsim.flow.energy`) where thermal properties are given.

:class:`FlowSolver` holds the parameters and calls those modules; :class:`FlowState` is
the state between steps, :class:`FlowSolution` one momentum solve.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from smcsim.core import validate
from smcsim.flow.energy import conduct, viscous_heat
from smcsim.flow.fibers import FiberSuspension, orientation_of, orientation_rows
from smcsim.flow.krylov import SolveReport
from smcsim.flow.layout import Layout
from smcsim.flow.momentum import (
    WarmStart,
    compressibility_terms,
    is_linear,
    picard_solve,
    secant_slip,
)
from smcsim.flow.orientation_transport import limited_orientation
from smcsim.flow.stokes import StokesSystem
from smcsim.flow.transport import (
    FILL_TOLERANCE,
    demanded_outflow,
    donor_cell_step,
    settle_cells,
)
from smcsim.rheology.eos import LinearEOS, TabulatedEOS
from smcsim.rheology.friction import FreeSlip, FrictionLaw, solver_law
from smcsim.rheology.thermal import ThermalProperties

__all__ = ["FILL_TOLERANCE", "ORIENTATION_TRANSPORTS", "FlowSolution", "FlowSolver", "FlowState"]

ORIENTATION_TRANSPORTS = ("first_order", "second_order")
"""How the orientation rows are carried: donor cell, or limited second-order face values."""


@dataclass(frozen=True)
class FlowState:
    """State between steps: ``time`` s, ``stroke`` m (upper mold travel), per cell
    (nx, ny, nz) the SMC volume ``smc_volume`` m^3 and ``mass`` kg, ``fluid`` bool and
    ``temperature`` K; ``last_step`` the previous step in s (sets the rate at which an
    overfilled cell is emptied), ``outflow_volume`` m^3 and ``outflow_mass`` kg that left
    through open sides; ``charge`` (n_stacks, nx, ny, nz) kg, optional, the SMC mass that
    came from each stack (a tracer moved with the mass: it sums to ``mass``; knit lines
    lie where the stacks' material meets); ``orientation`` (6, nx, ny, nz) kg, optional,
    the fiber orientation tensor times the mass, ``m A`` in
    :func:`smcsim.tensors.to_sym6` order (:mod:`smcsim.flow.fibers`)."""

    time: float
    stroke: float
    smc_volume: np.ndarray
    mass: np.ndarray
    fluid: np.ndarray
    temperature: np.ndarray
    last_step: float
    outflow_volume: float = 0.0
    outflow_mass: float = 0.0
    charge: np.ndarray | None = None
    orientation: np.ndarray | None = None

    def extensive(self) -> np.ndarray:
        """The transported extensive quantities per cell (n, nx, ny, nz): mass kg, energy
        K kg (mass times temperature), then the ``charge`` masses kg and the
        ``orientation`` rows kg."""
        rows = [self.mass, self.mass * self.temperature]
        if self.charge is not None:
            rows.extend(self.charge)
        if self.orientation is not None:
            rows.extend(self.orientation)
        return np.stack(rows)

    def with_extensive(self, extras: np.ndarray, **changes) -> FlowState:
        """This state with the mass, charge and orientation rows of ``extras`` (the
        layout of :meth:`extensive`) and the other ``changes``."""
        stacks = 0 if self.charge is None else len(self.charge)
        return replace(
            self, mass=extras[0], charge=None if self.charge is None else extras[2 : 2 + stacks],
            orientation=None if self.orientation is None else extras[2 + stacks : 2 + stacks + 6],
            **changes,
        )  # fmt: skip

    def orientation_tensor(self) -> np.ndarray | None:
        """The orientation tensor A (nx, ny, nz, 3, 3) of each cell (0 where there is no
        SMC), or ``None`` without fibers."""
        if self.orientation is None:
            return None
        return orientation_of(self.orientation, self.mass)

    def charge_fractions(self) -> np.ndarray | None:
        """Fraction (n_stacks, nx, ny, nz) of each cell's SMC that came from each stack
        (0 where there is no SMC), or ``None`` without a ``charge`` tracer."""
        if self.charge is None:
            return None
        return np.divide(
            self.charge, self.mass, out=np.zeros(self.charge.shape), where=self.mass > 0
        )

    def density(self) -> np.ndarray:
        """Density of the SMC in each cell (nx, ny, nz) kg/m^3 (0 where there is none)."""
        return np.divide(
            self.mass, self.smc_volume, out=np.zeros(self.mass.shape), where=self.smc_volume > 0
        )


@dataclass
class FlowSolution:
    """Result of one momentum solve: face velocities ``u`` (m/s), pressures ``p`` (Pa),
    ``force`` on the upper mold (N), the system, the solver ``reports`` of all Picard
    iterations, the viscosity (nx, ny, nz) Pa s used, the number of Picard iterations and
    whether they converged (``False``: stopped at the cap ``picard_iterations`` before the
    viscosity and the slip settled); ``extra`` the two-way coupled bundles' operator of the
    solve (:class:`smcsim.coupling.two_way.TwoWayOperator`, None without), whose share of
    the force on the upper mold ``force`` includes."""

    layout: Layout
    system: StokesSystem
    u: np.ndarray
    p: np.ndarray
    force: float
    reports: list[SolveReport]
    viscosity: np.ndarray
    picard_iterations: int
    picard_converged: bool = True
    extra: object | None = None

    @property
    def krylov_iterations(self) -> int:
        return sum(report.iterations for report in self.reports)

    def cell_fields(self) -> dict[str, np.ndarray]:
        """Cell-centred fields (nx, ny, nz): pressure Pa, velocity (..., 3) m/s, shear rate
        1/s, viscosity Pa s (0 outside the fluid)."""
        layout = self.layout
        nx, ny, nz = layout.shape
        pressure = np.zeros((nx, ny, nz))
        pressure[layout.fluid] = self.p
        velocity = np.zeros((nx, ny, nz, 3))
        for component, index in enumerate((layout.u_index, layout.v_index, layout.w_index)):
            face = np.zeros(index.shape)
            on = index >= 0
            face[on] = self.u[index[on]]
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[component] = slice(None, -1)
            hi[component] = slice(1, None)
            velocity[..., component] = 0.5 * (face[tuple(lo)] + face[tuple(hi)])
        top = np.zeros((nx, ny, nz), dtype=bool)
        ii, jj = np.nonzero(layout.last >= 0)
        top[ii, jj, layout.last[ii, jj]] = True
        wall = -self.system.wall_speed
        velocity[..., 2] += np.where(top & layout.fluid, 0.5 * wall, 0.0)
        velocity[~layout.fluid] = 0.0
        rate = np.zeros((nx, ny, nz))
        rate[layout.fluid] = self.system.shear_rate(self.u)
        return {
            "pressure": pressure,
            "velocity": velocity,
            "shear_rate": rate,
            "viscosity": np.where(layout.fluid, self.viscosity, 0.0),
        }


class FlowSolver:
    """Creeping flow of the SMC in a mold (see the module docstring): the paste, plus a
    fiber viscosity tensor and body forces per step where a coupling passes them.

    ``spacing`` (dx, dy, dz) m and ``z_edges`` (nz + 1,) m of the grid; ``bounds(stroke)``
    returns the cavity bounds ``(z_lower, z_upper)`` (nx, ny) m at the column centres;
    ``viscosity(temperature, shear_rate)`` Pa s (a :mod:`smcsim.rheology.paste` model)
    at the SMC temperature of each cell; ``thermal`` the properties for heat conduction
    and the gap conductance to the molds at ``mold_temperature`` K (None: the SMC keeps
    the temperature it is carried with, adiabatic and without conduction),
    ``viscous_heating`` adds ``eta gamma_dot^2``; ``eos`` the equation of state of a
    compressible SMC with the stress-free ``reference_density`` kg/m^3 (None:
    incompressible); ``friction`` the law on the mold surfaces, ``side_friction`` on the
    side walls (a velocity-weakening law is replaced by its convex relaxation unless it says
    ``relaxed = False``, :func:`smcsim.rheology.friction.solver_law`, as in the 1D model);
    ``open_sides`` outlet sides of the grid; ``fibers`` the fiber suspension whose
    orientation the state carries (:mod:`smcsim.flow.fibers`: its viscosity tensor enters
    every solve and its orientation evolves every step) and ``orientation_transport`` how it
    is carried (``"first_order"``: donor cell, as the mass; ``"second_order"``: limited
    face values, :mod:`smcsim.flow.orientation_transport`); ``rtol``/``method`` of the linear
    solve; the Picard iterations (at most ``picard_iterations``) end once the viscosity
    at the new shear rates is within ``10 picard_tolerance`` of the one used and, for a
    nonlinear friction law, the velocities changed by less than ``picard_tolerance``
    (relative to their maximum).
    """

    def __init__(
        self,
        *,
        spacing: tuple[float, float, float],
        z_edges: np.ndarray,
        bounds: Callable[[float], tuple[np.ndarray, np.ndarray]],
        viscosity: Callable[[np.ndarray, np.ndarray], np.ndarray],
        friction: FrictionLaw,
        thermal: ThermalProperties | None = None,
        mold_temperature: float = 418.15,
        viscous_heating: bool = False,
        eos: LinearEOS | TabulatedEOS | None = None,
        reference_density: float = 1900.0,
        side_friction: FrictionLaw | None = None,
        open_sides: frozenset[str] = frozenset(),
        rtol: float = 1e-9,
        method: str = "krylov",
        picard_tolerance: float = 1e-4,
        picard_iterations: int = 40,
        body_force: np.ndarray | None = None,
        fibers: FiberSuspension | None = None,
        orientation_transport: str = "first_order",
    ) -> None:
        self.spacing = tuple(float(s) for s in spacing)
        self.z_edges = np.asarray(z_edges, dtype=float)
        self.bounds = bounds
        self.viscosity = viscosity
        self.thermal = thermal
        self.mold_temperature = float(mold_temperature)
        self.viscous_heating = bool(viscous_heating)
        self.eos = eos
        self.reference_density = float(reference_density)
        self.friction = solver_law(friction)
        self.side_friction = FreeSlip() if side_friction is None else side_friction
        if not is_linear(self.side_friction):
            raise validate.error(
                "side_friction",
                self.side_friction.model,
                "not a linear law",
                "hydrodynamic, free_slip or no_slip",
            )
        self.open_sides = frozenset(open_sides)
        self.rtol = rtol
        self.method = method
        self.picard_tolerance = picard_tolerance
        self.picard_iterations = picard_iterations
        self.body_force = body_force
        self.fibers = fibers
        validate.one_of("orientation_transport", orientation_transport, ORIENTATION_TRANSPORTS)
        self.orientation_transport = orientation_transport
        self._warm = WarmStart()  # the last solve's preconditioner and fields
        self._relative: tuple | None = None  # (orientation rows, their fiber viscosity)
        self.coupling: Callable | None = None
        """Two-way coupled bundles of the next solves: ``coupling(layout, eta, speed, dt)``
        returns the operator :func:`smcsim.flow.momentum.picard_solve` adds (set and
        cleared by the coupled model, :mod:`smcsim.simulation.coupled`)."""

    @property
    def cell_area(self) -> float:
        return self.spacing[0] * self.spacing[1]

    def layout(self, state: FlowState) -> Layout:
        z_lower, z_upper = self.bounds(state.stroke)
        return Layout.build(
            self.spacing, self.z_edges, z_lower, z_upper, state.fluid, self.open_sides
        )

    def solve(
        self,
        state: FlowState,
        speed: float,
        dt: float | None = None,
        *,
        body_force: np.ndarray | None = None,
        fiber_viscosity: np.ndarray | None = None,
    ) -> FlowSolution:
        """Momentum solve at ``state`` with the upper mold closing at ``speed`` m/s.

        ``dt`` s is the step the solution will be advanced with; a compressible SMC needs
        it (backward Euler of the equation of state: ``B u - (V / (K dt)) q = ...``), an
        incompressible one ignores it. The coupling hooks for this step:
        ``body_force`` (nx, ny, nz, 3) N/m^3 (default: the solver's ``body_force``; the
        bundles' reaction forces of the two-way coupled DBS) and ``fiber_viscosity``
        (nx, ny, nz, 6, 6) Pa s, the Mandel matrix of the fiber part of the viscosity
        tensor per cell (:func:`smcsim.flow.stokes.fiber_viscosity_matrix`; the
        macroscopic orientation model's anisotropic viscosity)."""
        body_force = self.body_force if body_force is None else body_force
        layout = self.layout(state)
        compressibility = eos_pressure = outflow = None
        if self.eos is None:
            outflow = demanded_outflow(layout, state.smc_volume, state.last_step)
        else:
            if dt is None:
                raise validate.error("dt", None, "a compressible solve needs the step", "> 0 s")
            validate.positive("dt", dt, "s")
            compressibility, eos_pressure = compressibility_terms(
                self.eos, self.reference_density, state.mass, layout, dt
            )
        coupling = None
        if self.coupling is not None:
            step = self.coupling

            def coupling(layout, eta, speed):
                return step(layout, eta, speed, dt)

        picard = picard_solve(
            layout, speed, state.temperature, viscosity=self.viscosity,
            friction=self.friction, side_friction=self.side_friction, body_force=body_force,
            fiber_viscosity=fiber_viscosity, outflow=outflow, compressibility=compressibility,
            eos_pressure=eos_pressure, rtol=self.rtol, method=self.method,
            tolerance=self.picard_tolerance, iterations=self.picard_iterations, warm=self._warm,
            fiber_relative=self._fiber_relative(state), coupling=coupling,
        )  # fmt: skip
        force = picard.system.upper_mold_force(picard.u, picard.p)
        if picard.extra is not None:
            force += picard.extra.mold_force(picard.u)
        return FlowSolution(
            layout, picard.system, picard.u, picard.p, force, picard.reports, picard.viscosity,
            picard.iterations, picard.converged, picard.extra,
        )  # fmt: skip

    def _fiber_relative(self, state: FlowState) -> np.ndarray | None:
        """The fiber part of the viscosity tensor per unit paste viscosity in every cell
        holding SMC (nx, ny, nz, 6, 6), or None without fibers (kept for the same state)."""
        if self.fibers is None or state.orientation is None:
            return None
        if self._relative is not None and self._relative[0] is state.orientation:
            return self._relative[1]
        held = state.mass > 0
        relative = np.zeros((*state.mass.shape, 6, 6))
        relative[held] = self.fibers.relative_viscosity(state.orientation_tensor()[held])
        self._relative = (state.orientation, relative)
        return relative

    def _orientation_source(self, state: FlowState, solution: FlowSolution, dt: float):
        """The orientation rows (6, nx, ny, nz) kg after ``dt`` s of the orientation
        source (:meth:`smcsim.flow.fibers.FiberSuspension.advance`) in every cell holding
        SMC: a fluid cell with its own velocity gradient, a front cell (SMC, not fluid) with
        the mean gradient of its fluid face neighbours (none: no source)."""
        layout = solution.layout
        L = np.zeros((*layout.shape, 3, 3))
        L[layout.fluid] = solution.system.velocity_gradient(solution.u)
        fluid = layout.fluid.astype(float)
        total = np.zeros(L.shape)
        count = np.zeros(layout.shape)
        for axis in range(3):
            for step in (-1, 1):
                total += np.roll(L, step, axis=axis) * _inside(fluid, axis, step)[..., None, None]
                count += _inside(fluid, axis, step)
        front = (state.mass > 0) & ~layout.fluid & (count > 0)
        L[front] = total[front] / count[front][:, None, None]
        moving = layout.fluid | front
        A = state.orientation_tensor()
        A[moving] = self.fibers.advance(A[moving], L[moving], dt)
        return orientation_rows(state.mass, A)

    def _secant_slip(self, system: StokesSystem, u: np.ndarray) -> tuple[np.ndarray, ...]:
        """The secant slip coefficients of this solver's friction law at the velocities
        ``u`` (:func:`smcsim.flow.momentum.secant_slip`)."""
        return secant_slip(self.friction, system, u)

    def stable_step(self, solution: FlowSolution, speed: float, fraction: float) -> float:
        """Largest step in s for which no face velocity carries SMC further than
        ``fraction`` of a cell and the upper mold moves at most ``fraction`` dz."""
        layout = solution.layout
        limits = [np.inf]
        for index, length in zip(
            (layout.u_index, layout.v_index, layout.w_index), self.spacing, strict=True
        ):
            on = index >= 0
            if np.any(on):
                fastest = float(np.max(np.abs(solution.u[index[on]])))
                if fastest > 0:
                    limits.append(fraction * length / fastest)
        if speed > 0:
            limits.append(fraction * self.spacing[2] / speed)
        return min(limits)

    def advance(
        self, state: FlowState, solution: FlowSolution, dt: float, speed: float
    ) -> FlowState:
        """Move SMC with the solved velocities for ``dt`` s, then the mold by ``speed dt``."""
        if self.fibers is not None and state.orientation is not None:
            state = replace(state, orientation=self._orientation_source(state, solution, dt))
        volume, extras, lost, inflows = donor_cell_step(
            solution.layout, state.smc_volume, state.extensive(), solution.u, dt, self.cell_area
        )
        if state.orientation is not None and self.orientation_transport == "second_order":
            extras[-6:] = limited_orientation(
                extras[-6:], extras[0], state.orientation, state.mass, state.smc_volume, inflows
            )
        if self.viscous_heating and self.thermal is not None:
            extras[1] += dt * self.reference_density * viscous_heat(solution, self.thermal)
        stroke = state.stroke + speed * dt
        volume, extras, fluid, geometry = self._settled(
            volume, extras, state.fluid, stroke, inflows, solution.layout.volume
        )
        mass, heat = extras[:2]
        temperature = np.divide(
            heat, mass, out=np.full(mass.shape, self.mold_temperature), where=mass > 0
        )
        if self.thermal is not None:
            temperature = conduct(
                temperature, mass / self.reference_density, geometry, dt, self.thermal,
                self.mold_temperature,
            )  # fmt: skip
        return state.with_extensive(
            extras,
            time=state.time + dt,
            stroke=stroke,
            smc_volume=volume,
            fluid=fluid,
            temperature=temperature,
            last_step=dt,
            outflow_volume=state.outflow_volume + lost[0],
            outflow_mass=state.outflow_mass + lost[1],
        )

    def settle(self, state: FlowState) -> FlowState:
        """``state`` with its SMC moved into the open cells of the cavity at its stroke and
        every full cell marked fluid (for an initial state from stacks)."""
        extras = state.extensive()
        volume, extras, fluid, _ = self._settled(
            state.smc_volume, extras, state.fluid, state.stroke, None
        )
        temperature = np.divide(
            extras[1], extras[0], out=np.full(volume.shape, self.mold_temperature),
            where=extras[0] > 0,
        )  # fmt: skip
        return state.with_extensive(extras, smc_volume=volume, fluid=fluid, temperature=temperature)

    def _settled(self, volume, extras, fluid, stroke, inflows, capacity=None):
        """:func:`smcsim.flow.transport.settle_cells` in the cavity at ``stroke``: the
        volume, the extras, the fluid cells and the layout after the hand-over and fill
        (``capacity`` the open volumes the SMC was transported on)."""
        z_lower, z_upper = self.bounds(stroke)
        return settle_cells(
            volume, extras, fluid, z_lower, z_upper, self.spacing, self.z_edges, inflows,
            compressible=self.eos is not None, capacity=capacity,
        )  # fmt: skip


def _inside(field: np.ndarray, axis: int, step: int) -> np.ndarray:
    """``np.roll(field, step, axis)`` with the wrapped-around layer zeroed: each cell's
    value of its neighbour at ``-step`` along ``axis`` (0 beyond the grid)."""
    out = np.roll(field, step, axis=axis)
    edge = [slice(None)] * field.ndim
    edge[axis] = 0 if step > 0 else -1
    out[tuple(edge)] = 0.0
    return out
