"""Quasi-static momentum balance of one flow step: Picard iterations around the linear solve.

Each iteration assembles the Stokes system of :mod:`smcsim.flow.stokes` with the viscosity
at the current shear rates and the current slip coefficients, and solves it
(:func:`smcsim.flow.krylov.solve`, warm-started from the last solution and reusing its
preconditioner while the active set is unchanged). Both nonlinearities are lagged within a
step: the shear-rate dependent viscosity ``eta(T, gamma_dot)`` and, for a nonlinear
friction law, the secant slip coefficient ``tau(|v_s|) / max(|v_s|, v_reg)`` of each mold
(:func:`secant_slip`). The iterations end once the viscosity at the new shear rates is
within ``10 tolerance`` of the one used and, for a nonlinear friction law, the velocities
changed by less than ``tolerance`` (relative to their maximum), or at the iteration cap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from smcsim.flow.krylov import Preconditioner, SolveReport, solve
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import StokesSystem, assemble
from smcsim.rheology.eos import LinearEOS, TabulatedEOS
from smcsim.rheology.friction import FreeSlip, FrictionLaw, HydrodynamicFriction, NoSlip

__all__ = [
    "SLIP_REGULARISATION",
    "PicardResult",
    "WarmStart",
    "compressibility_terms",
    "is_linear",
    "linear_slip",
    "picard_solve",
    "secant_slip",
    "wall_slip_speed",
]

SLIP_REGULARISATION = 1e-4
"""Slip speed in m/s below which a nonlinear friction law's secant coefficient is capped
(``tau(|v_s|) / max(|v_s|, v_reg)``), as in the 1D model."""


@dataclass
class WarmStart:
    """What one momentum solve hands to the next: the block ``preconditioner`` of the last
    linear solve (reused while the active set is unchanged) and ``fields``, the face
    velocity fields (u, v, w faces) and the cell pressure field of the last solution
    (:func:`scatter`), the initial guess of the next solve (:func:`gather`)."""

    preconditioner: Preconditioner | None = None
    fields: tuple[np.ndarray, ...] | None = None


@dataclass
class PicardResult:
    """Outcome of :func:`picard_solve`: the last ``system``, face velocities ``u`` (n_u,)
    m/s and pressures ``p`` (n_p,) Pa, the linear solves' ``reports``, the ``viscosity``
    (nx, ny, nz) Pa s of the last assembly, the number of ``iterations`` and whether they
    ``converged`` (``False``: stopped at the cap)."""

    system: StokesSystem
    u: np.ndarray
    p: np.ndarray
    reports: list[SolveReport]
    viscosity: np.ndarray
    iterations: int
    converged: bool
    extra: object | None = None


def picard_solve(
    layout: Layout,
    speed: float,
    temperature: np.ndarray,
    *,
    viscosity: Callable[[np.ndarray, np.ndarray], np.ndarray],
    friction: FrictionLaw,
    side_friction: FrictionLaw,
    body_force: np.ndarray | None,
    fiber_viscosity: np.ndarray | None,
    outflow: np.ndarray | None,
    compressibility: np.ndarray | None,
    eos_pressure: np.ndarray | None,
    rtol: float,
    method: str,
    tolerance: float,
    iterations: int,
    warm: WarmStart,
    fiber_relative: np.ndarray | None = None,
    coupling: Callable | None = None,
) -> PicardResult:
    """Picard iterations of the momentum balance on ``layout`` with the upper mold closing
    at ``speed`` m/s (see the module docstring).

    ``temperature`` (nx, ny, nz) K at which ``viscosity(temperature, shear_rate)`` Pa s is
    evaluated; ``friction`` the law on the mold surfaces (a linear one gives a constant
    slip coefficient and no slip iterations), ``side_friction`` a linear law on the side
    walls; ``body_force``, ``fiber_viscosity``, ``outflow``, ``compressibility`` and
    ``eos_pressure`` as :func:`smcsim.flow.stokes.assemble` takes them; ``rtol`` and
    ``method`` of the linear solve; at most ``iterations`` iterations to ``tolerance``.
    ``warm`` is read for the initial guess and the preconditioner and updated after each
    linear solve (preconditioner) and at the end (fields). ``fiber_relative``
    (nx, ny, nz, 6, 6) is the fiber part of the viscosity tensor per unit paste viscosity
    (:meth:`smcsim.flow.fibers.FiberSuspension.relative_viscosity`): each iteration adds
    it times the iteration's ``eta`` to ``fiber_viscosity``. ``coupling(layout, eta,
    speed)`` (the two-way coupled bundles, :mod:`smcsim.coupling.two_way`) returns an
    operator with ``matvec(u)`` and ``force()`` (n_u,) N, built for each iteration's
    ``eta``: its force joins the right-hand side and its operator the velocity block
    (applied matrix-free); the result keeps the last one as ``extra``."""
    nx, ny, _ = layout.shape
    shear_rate = np.zeros(layout.shape)
    slip_top = slip_bottom = np.zeros((nx, ny))
    linear_friction = is_linear(friction)
    if linear_friction:
        slip_top = slip_bottom = np.full((nx, ny), linear_slip(friction))
    side = linear_slip(side_friction)
    reports: list[SolveReport] = []
    u = None
    guess = None
    if warm.fields is not None and warm.fields[0].shape == layout.u_index.shape:
        guess = gather(layout, warm.fields)
    count = 0
    converged = False
    for count in range(1, iterations + 1):  # noqa: B007
        eta = np.asarray(viscosity(temperature, shear_rate), dtype=float)
        eta = np.broadcast_to(eta, layout.shape)
        fiber = fiber_viscosity
        if fiber_relative is not None:
            scaled = eta[..., None, None] * fiber_relative
            fiber = scaled if fiber is None else fiber + scaled
        system = assemble(
            layout, eta, wall_speed=speed, slip_top=slip_top, slip_bottom=slip_bottom,
            slip_side=side, body_force=body_force, outflow=outflow,
            compressibility=compressibility, eos_pressure=eos_pressure,
            fiber_viscosity=fiber,
        )  # fmt: skip
        extra = None
        if coupling is not None:
            extra = coupling(layout, eta, speed)
            system = replace(system, f=system.f + extra.force())
        u_new, p, report, warm.preconditioner = solve(
            system, method=method, rtol=rtol, initial=guess,
            preconditioner=warm.preconditioner, extra=extra,
        )  # fmt: skip
        reports.append(report)
        guess = np.concatenate([u_new, p])
        change = np.inf if u is None else _relative_change(u_new, u)
        u = u_new
        shear_rate = np.zeros(layout.shape)
        shear_rate[layout.fluid] = system.shear_rate(u)
        settled = not _shear_thinning(viscosity, temperature, shear_rate, eta, tolerance)
        if settled and (linear_friction or change <= tolerance):
            converged = True
            break
        if not linear_friction:
            slip_top, slip_bottom = secant_slip(friction, system, u)
    warm.fields = scatter(layout, u, p)
    return PicardResult(system, u, p, reports, np.array(eta), count, converged, extra)


def compressibility_terms(
    eos: LinearEOS | TabulatedEOS,
    reference_density: float,
    mass: np.ndarray,
    layout: Layout,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``V / (K_t dt)`` (m^3/Pa) and the pressure ``p(rho)`` (Pa) of the fluid cells
    (nx, ny, nz), with ``rho = mass / V`` (``mass`` (nx, ny, nz) kg), the tangent bulk
    modulus ``K_t`` (at least 1 Pa) of the equation of state ``eos`` and the stress-free
    ``reference_density`` kg/m^3 (backward Euler of the equation of state over ``dt`` s:
    ``B u - (V / (K dt)) q = ...``)."""
    volume = layout.volume
    density = np.divide(
        mass, volume, out=np.full(volume.shape, reference_density),
        where=layout.fluid & (volume > 0),
    )  # fmt: skip
    strain = np.log(reference_density / density)
    stiffness = np.maximum(eos.stiffness(strain), 1.0)
    compressibility = np.where(layout.fluid, volume / (stiffness * dt), 0.0)
    return compressibility, np.where(layout.fluid, eos.pressure(strain), 0.0)


def _shear_thinning(viscosity, temperature, shear_rate, eta, tolerance) -> bool:
    """Whether the viscosity at the new shear rates differs from the one just used by
    more than ``10 tolerance`` (relative): the Picard iterations must go on."""
    updated = np.asarray(viscosity(temperature, shear_rate), dtype=float)
    return not np.allclose(updated, eta, rtol=10 * tolerance, atol=0.0)


def secant_slip(
    friction: FrictionLaw, system: StokesSystem, u: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Secant slip coefficients ``tau(|v_s|) / max(|v_s|, v_reg)`` (nx, ny) N s/m^3 of
    the upper and of the lower mold, each from the slip speed of its own wall cell per
    column (top level ``last``, bottom level ``first``): the lateral velocity there,
    the mean of the cell's two faces per component (both molds move only along z)."""
    layout = system.layout
    return tuple(
        friction.magnitude(speed) / np.maximum(speed, SLIP_REGULARISATION)
        for speed in (wall_slip_speed(layout, u, layout.last),
                      wall_slip_speed(layout, u, layout.first))
    )  # fmt: skip


def wall_slip_speed(layout: Layout, u: np.ndarray, level: np.ndarray) -> np.ndarray:
    """Lateral speed (nx, ny) m/s of the cell at ``level`` (nx, ny) of each column (-1:
    closed column, speed 0): ``sqrt(u^2 + v^2)`` with each component the mean of the cell's
    two faces (closed faces count as 0). ``u`` (n_u,) face velocities of ``layout``."""
    nx, ny, _ = layout.shape
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    k = np.clip(level, 0, None)
    squares = np.zeros((nx, ny))
    for index, step in ((layout.u_index, (1, 0)), (layout.v_index, (0, 1))):
        face = np.zeros(index.shape)
        on = index >= 0
        face[on] = u[index[on]]
        mean = 0.5 * (face[ii, jj, k] + face[ii + step[0], jj + step[1], k])
        squares += mean**2
    return np.where(level >= 0, np.sqrt(squares), 0.0)


def scatter(layout: Layout, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, ...]:
    """Face velocity fields (u, v, w faces) and the cell pressure field of a solution."""
    fields = []
    for index in (layout.u_index, layout.v_index, layout.w_index):
        face = np.zeros(index.shape)
        on = index >= 0
        face[on] = u[index[on]]
        fields.append(face)
    pressure = np.zeros(layout.shape)
    pressure[layout.fluid] = p
    return (*fields, pressure)


def gather(layout: Layout, fields: tuple[np.ndarray, ...]) -> np.ndarray:
    """Warm start for a new layout from the fields of the previous solution, face by face
    (unknowns that are new start at 0): ``concatenate([u, p])``."""
    u = np.zeros(layout.velocity_size)
    for index, face in zip((layout.u_index, layout.v_index, layout.w_index), fields, strict=False):
        on = index >= 0
        u[index[on]] = face[on]
    return np.concatenate([u, fields[3][layout.fluid]])


def is_linear(law: FrictionLaw) -> bool:
    """Whether ``law`` has a constant slip coefficient (hydrodynamic, free slip, no slip)."""
    return isinstance(law, (HydrodynamicFriction, FreeSlip, NoSlip))


def linear_slip(law: FrictionLaw) -> float:
    """Slip coefficient N s/m^3 of a linear law: inf for no slip, 0 for free slip."""
    if isinstance(law, NoSlip):
        return np.inf
    if isinstance(law, FreeSlip):
        return 0.0
    return float(law.coefficient)


def _relative_change(new: np.ndarray, old: np.ndarray) -> float:
    scale = np.max(np.abs(new))
    return float(np.max(np.abs(new - old)) / scale) if scale > 0 else 0.0
