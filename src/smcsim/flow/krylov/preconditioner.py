"""Block upper-triangular preconditioner of the saddle-point system (:mod:`smcsim.flow.krylov`)

    P = [A~  B^T]      A~^-1: one approximate inverse per velocity component block
        [0   -S~]      S~^-1 = Schur approximation + diag(1 / (V / eta + C))

The velocity part is :class:`~smcsim.flow.krylov.columns.ColumnTwoLevel` per component
(``velocity="columns"``), one AMG V-cycle per component (``velocity="amg"``,
:class:`~smcsim.flow.krylov.amg.Hierarchy`) or one smoothed-aggregation V-cycle on the
whole velocity block, the components coupled (``velocity="coupled"``,
:class:`~smcsim.flow.krylov.coupled.CoupledAMG`); the Schur approximation is one of
:data:`SCHURS`: those of :data:`~smcsim.flow.krylov.schur.SCHUR_APPROXIMATIONS`, plus the
local viscous and compressible term ``diag(1 / (V / eta + C))``, or the scaled BFBT
approximation ``"bfbt"`` (:func:`~smcsim.flow.krylov.coupled.bfbt_schur`, which holds its
local part itself).

Defaults: a system without fibers (``system.collocated is None``) gets ``"columns"`` for
both parts, a system with fibers ``velocity="coupled"`` and ``schur="bfbt"`` (the column
method assumes that the through-thickness coupling of each component dominates, which the
fiber viscosity breaks). A :class:`Preconditioner` holds the signature of its active set,
so a later solve on the same set reuses it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from smcsim.core import validate
from smcsim.flow.krylov.amg import amg_solver
from smcsim.flow.krylov.columns import column_velocity, velocity_columns
from smcsim.flow.krylov.coupled import bfbt_schur, coupled_velocity
from smcsim.flow.krylov.schur import SCHUR_APPROXIMATIONS, pressure_block
from smcsim.flow.stokes import StokesSystem

__all__ = [
    "SCHURS",
    "VELOCITY_PRECONDITIONERS",
    "Preconditioner",
    "active_set_signature",
    "build_preconditioner",
    "default_choice",
]

VELOCITY_PRECONDITIONERS = ("columns", "amg", "coupled")
SCHURS = (*SCHUR_APPROXIMATIONS, "bfbt")
"""Names of the Schur approximations of :func:`build_preconditioner`."""


@dataclass
class Preconditioner:
    """Block preconditioner for one active set (see the module docstring): ``velocity``
    the approximate inverses of the component blocks over ``velocity_slices`` of the
    velocity unknowns, ``pressure`` the Schur approximation, ``viscous`` (n_p,) the
    diagonal ``1 / (V / eta + C)``."""

    signature: tuple
    velocity: list = field(default_factory=list)
    velocity_slices: list = field(default_factory=list)
    pressure: object = None
    viscous: np.ndarray | None = None

    def apply(self, B: sp.csr_matrix, r: np.ndarray, BT: sp.csr_matrix | None = None) -> np.ndarray:
        """``P^-1 r`` for ``r`` (n_u + n_p,) of the unscaled system; ``B`` (n_p, n_u) and,
        where at hand, ``BT`` = ``B^T`` in CSR (a faster product than ``B.T``)."""
        n_u = B.shape[1]
        r_u, r_q = r[:n_u], r[n_u:]
        out = np.empty(r.size)
        q = out[n_u:]
        np.negative(self.pressure(r_q) + self.viscous * r_q, out=q)
        rhs = r_u - (B.T if BT is None else BT) @ q
        for block, part in zip(self.velocity, self.velocity_slices, strict=False):
            out[part] = block(rhs[part])
        return out


def active_set_signature(system: StokesSystem) -> tuple:
    """What identifies the active set of ``system``: the grid shape and the unknown numbers
    of the faces and cells (equal signatures: the same matrices' sparsity)."""
    layout = system.layout
    return (
        layout.shape,
        layout.u_index.tobytes(),
        layout.v_index.tobytes(),
        layout.w_index.tobytes(),
        layout.pressure_index.tobytes(),
    )


def default_choice(system: StokesSystem) -> tuple[str, str]:
    """``(schur, velocity)`` that :func:`build_preconditioner` takes by default:
    ``("columns", "columns")`` without fibers, ``("bfbt", "coupled")`` with them
    (``system.collocated is not None``)."""
    if system.collocated is None:
        return "columns", "columns"
    return "bfbt", "coupled"


def build_preconditioner(
    system: StokesSystem, schur: str | None = None, velocity: str | None = None
) -> Preconditioner:
    """Set up the block preconditioner: the velocity part ``"columns"``
    (:class:`~smcsim.flow.krylov.columns.ColumnTwoLevel` per component), ``"amg"`` (one
    V-cycle per component) or ``"coupled"``
    (:class:`~smcsim.flow.krylov.coupled.CoupledAMG` on the whole block) and the Schur
    approximation ``"columns"``, ``"full"`` or ``"bfbt"``; ``None`` takes
    :func:`default_choice` (columns for the paste, coupled and BFBT with fibers)."""
    default_schur, default_velocity = default_choice(system)
    schur = default_schur if schur is None else schur
    velocity = default_velocity if velocity is None else velocity
    validate.one_of("schur", schur, SCHURS)
    validate.one_of("velocity", velocity, VELOCITY_PRECONDITIONERS)
    layout = system.layout
    counts = layout.velocity_count
    edges = np.cumsum((0, *counts))
    if velocity == "coupled":
        slices = [slice(0, int(edges[-1]))]
        velocity = [coupled_velocity(system)]
    else:
        slices = [slice(int(edges[c]), int(edges[c + 1])) for c in range(3)]
        blocks = [system.A[part, part].tocsr() for part in slices]
        if velocity == "amg":
            velocity = [amg_solver(block) for block in blocks]
        else:
            columns = velocity_columns(system)
            velocity = [column_velocity(b, *c) for b, c in zip(blocks, columns, strict=True)]
    if schur == "bfbt":
        pressure = bfbt_schur(system)
        viscous = np.zeros(system.B.shape[0])
    else:
        fluid = layout.fluid
        viscous = 1.0 / (layout.volume[fluid] / system.viscosity[fluid] + pressure_block(system))
        pressure = SCHUR_APPROXIMATIONS[schur](system)
    return Preconditioner(
        signature=active_set_signature(system),
        velocity=velocity,
        velocity_slices=slices,
        pressure=pressure,
        viscous=viscous,
    )
