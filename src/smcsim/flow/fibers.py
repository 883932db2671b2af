"""Fibers carried by the 3D flow: the orientation tensor of every cell and the anisotropic
viscosity it gives (the macroscopic process model, thesis 4.4 - 4.9).

The orientation is stored mass-weighted with the other extensive quantities of the SMC
(:class:`smcsim.flow.solver.FlowState`): six rows ``m A_ij`` (kg) in the order of
:func:`smcsim.tensors.to_sym6`, ``(A11, A22, A33, A23, A13, A12)``. The donor-cell transport,
the hand-over of closing cells and the overflow passes move them at the donor's values per
unit SMC, so every cell's A stays a mass-weighted mean of the A's it received: the sum of
``m A`` is conserved, and trace 1 and positive semi-definiteness are kept (a convex
combination of such tensors is one).

Per step, the orientation source ``dA/dt = rate(model, A, L)`` (4.4 with any model of
:mod:`smcsim.orientation`) is integrated in every cell holding SMC with the cell's velocity
gradient L, frozen over the step (:meth:`FiberSuspension.advance`: one batched
:func:`smcsim.orientation.evolve` call, adaptive, for all cells). The viscosity tensor
``V(A)`` (2.44, 4.5 - 4.9) is evaluated per unit paste viscosity
(:meth:`FiberSuspension.relative_viscosity`: ``V`` is linear in eta), so the momentum solve
scales it by ``eta(T, gamma_dot)`` in every Picard iteration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from smcsim.flow.stokes import fiber_viscosity_matrix
from smcsim.orientation import IntegrationStats, evolve
from smcsim.orientation import closure as get_closure
from smcsim.rheology.suspension import viscosity_tensor
from smcsim.tensors import from_sym6, to_sym6

__all__ = ["ORIENTATION_TOLERANCE", "FiberSuspension", "orientation_of", "orientation_rows"]

ORIENTATION_TOLERANCE = 1e-3
"""How far below 0 an eigenvalue of a cell's A may lie before the source integration
refuses it: closures drive A slightly indefinite (IBOF: A_zz about -8e-5 in planar
elongation to strain 1.2), and the transport keeps what the source gives."""


def orientation_rows(mass: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Extensive orientation rows ``m A`` (6, *shape) kg from the mass (*shape) kg and A
    (*shape, 3, 3)."""
    return np.moveaxis(to_sym6(A) * np.asarray(mass)[..., None], -1, 0)


def orientation_of(rows: np.ndarray, mass: np.ndarray, empty: np.ndarray | None = None):
    """A (*shape, 3, 3) from the rows ``m A`` (6, *shape) kg and the mass (*shape) kg;
    where there is no mass, ``empty`` (3, 3) (default: zero)."""
    mass = np.asarray(mass)
    values = np.moveaxis(rows, 0, -1)
    specific = np.divide(
        values, mass[..., None], out=np.zeros(values.shape), where=mass[..., None] > 0
    )
    A = from_sym6(specific)
    if empty is not None:
        A[mass <= 0] = empty
    return A


@dataclass
class FiberSuspension:
    """The fibers of a flow case: ``volume_fraction`` f, ``aspect_ratio`` rp (of the
    viscosity), ``xi`` the shape factor of the orientation model, the eta2 ``suspension``
    model with its ``suspension_parameters``, ``shear_number`` ns and
    ``interaction_coefficient`` kD (:func:`smcsim.rheology.suspension.viscosity_tensor`),
    the orientation ``model`` (``"none"``: A stays as carried) with its ``parameters`` and
    the ``closure``. ``stats`` counts the source integrations; the step size of the last one
    starts the next (not part of a checkpoint: a restart takes other steps, within the
    integration tolerance ``rtol``)."""

    volume_fraction: float
    aspect_ratio: float
    xi: float
    suspension: str = "shaqfeh_fredrickson"
    suspension_parameters: dict = field(default_factory=dict)
    shear_number: float = 0.0
    interaction_coefficient: float = 0.0
    model: str = "jeffery"
    parameters: dict = field(default_factory=dict)
    closure: str = "ibof"
    rtol: float = 1e-8
    stats: IntegrationStats = field(default_factory=IntegrationStats)
    _next_step: float | None = None

    def relative_viscosity(self, A: np.ndarray) -> np.ndarray:
        """Mandel matrices (n, 6, 6) of the fiber part of V per unit paste viscosity (1) for
        A (n, 3, 3): :func:`smcsim.flow.stokes.fiber_viscosity_matrix` of
        ``viscosity_tensor(A, closure(A), viscosity=1)``."""
        A = np.asarray(A, dtype=float)
        if A.shape[0] == 0:
            return np.zeros((0, 6, 6))
        V = viscosity_tensor(
            A, get_closure(self.closure)(A), viscosity=1.0,
            volume_fraction=self.volume_fraction, aspect_ratio=self.aspect_ratio,
            suspension=self.suspension, suspension_parameters=self.suspension_parameters,
            shear_number=self.shear_number, interaction_coefficient=self.interaction_coefficient,
        )  # fmt: skip
        return fiber_viscosity_matrix(V, np.ones(A.shape[0]))

    def advance(self, A: np.ndarray, L: np.ndarray, dt: float) -> np.ndarray:
        """A (n, 3, 3) after ``dt`` s of the orientation source with the velocity
        gradients L (n, 3, 3) 1/s held constant (one :func:`smcsim.orientation.evolve`
        call for the batch; its first step is the last call's next step)."""
        A = np.asarray(A, dtype=float)
        if self.model == "none" or A.shape[0] == 0 or dt <= 0.0:
            return A.copy()
        first = None if self._next_step is None else min(self._next_step, dt)
        stats = IntegrationStats()
        out = evolve(
            A, L, np.array([0.0, dt]), model=self.model, xi=self.xi, closure=self.closure,
            rtol=self.rtol, atol=1e-2 * self.rtol, stats=stats, first_step=first,
            orientation_tolerance=ORIENTATION_TOLERANCE, **self.parameters,
        )[-1]  # fmt: skip
        self._next_step = stats.next_step if np.isfinite(stats.next_step) else None
        self.stats.accepted_steps += stats.accepted_steps
        self.stats.rejected_steps += stats.rejected_steps
        self.stats.rate_evaluations += stats.rate_evaluations
        return out
