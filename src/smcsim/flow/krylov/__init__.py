"""Solvers for the saddle-point system of :mod:`smcsim.flow.stokes`.

``solve(system)`` (:mod:`~smcsim.flow.krylov.saddle_point`) with ``method="krylov"`` (the
default): right-preconditioned GMRES (:mod:`~smcsim.flow.krylov.gmres`) on the diagonally
scaled system with a block upper-triangular preconditioner
(:mod:`~smcsim.flow.krylov.preconditioner`)

    P = [A~  B^T]      A~^-1: a two-level column preconditioner per velocity component
        [0   -S~]      S~^-1 = R^T (R (B Cz^-1 B^T + C) R^T)^-1 R + diag(1 / (V / eta + C))

where ``Cz`` holds the vertical-column (tridiagonal) blocks of the through-thickness part
of ``A`` plus the wall terms plus 1 % of the in-plane diagonal, ``R`` sums the cells of
each grid column and ``C`` is the pressure block of a compressible SMC (a
Cahouet-Chabard-like Schur approximation: the first term is the thin-gap lubrication
(Reynolds-like) response of the column pressures, the second the local viscous and
compressible one; :mod:`~smcsim.flow.krylov.schur`). ``schur="full"`` uses AMG on the
whole ``B Cz^-1 B^T + C`` instead (the reference in the benchmark).

The velocity part (``velocity="columns"``, the default;
:class:`~smcsim.flow.krylov.columns.ColumnTwoLevel`) uses the thin-gap anisotropy: exact
solves of the vertical-column tridiagonal blocks plus a Galerkin coarse space of one
function per column. ``velocity="amg"``: one smoothed-aggregation AMG V-cycle per
component (:class:`~smcsim.flow.krylov.amg.Hierarchy`).

With fibers (``system.collocated is not None``) the default is ``velocity="coupled"``
(:class:`~smcsim.flow.krylov.coupled.CoupledAMG`: one smoothed-aggregation V-cycle on the
whole velocity block, u, v and w coupled, with the plate's rigid motions as near-null
space) and ``schur="bfbt"`` (:func:`~smcsim.flow.krylov.coupled.bfbt_schur`: the scaled
BFBT approximation ``L^-1 (B D^-1 A D^-1 B^T + C) L^-1``, ``L = B D^-1 B^T + C``,
``D = diag(A)``): the fiber viscosity couples the components and outweighs the
through-thickness coupling that the column method relies on. Systems without fibers keep
the column method. ``method="direct"``: sparse LU of the scaled system, for small grids
and as the reference in tests.

The preconditioners can be reused while the active set is unchanged (``Preconditioner``
objects are passed back in).
"""

from smcsim.flow.krylov.amg import PROLONGATION_OMEGA, Hierarchy, amg_solver, spectral_radius
from smcsim.flow.krylov.columns import (
    COARSE_LU_LIMIT,
    ColumnTwoLevel,
    column_structure,
    column_tridiagonal,
)
from smcsim.flow.krylov.coupled import CoupledAMG, bfbt_schur, near_null_space
from smcsim.flow.krylov.gmres import right_gmres
from smcsim.flow.krylov.preconditioner import (
    SCHURS,
    VELOCITY_PRECONDITIONERS,
    Preconditioner,
    build_preconditioner,
    default_choice,
)
from smcsim.flow.krylov.saddle_point import METHODS, FlowSolverError, SolveReport, solve
from smcsim.flow.krylov.schur import SCHUR_APPROXIMATIONS, VERTICAL_IN_PLANE_SHARE

__all__ = [
    "COARSE_LU_LIMIT",
    "METHODS",
    "PROLONGATION_OMEGA",
    "SCHURS",
    "SCHUR_APPROXIMATIONS",
    "VELOCITY_PRECONDITIONERS",
    "VERTICAL_IN_PLANE_SHARE",
    "ColumnTwoLevel",
    "CoupledAMG",
    "FlowSolverError",
    "Hierarchy",
    "Preconditioner",
    "SolveReport",
    "amg_solver",
    "bfbt_schur",
    "build_preconditioner",
    "column_structure",
    "column_tridiagonal",
    "default_choice",
    "near_null_space",
    "right_gmres",
    "solve",
    "spectral_radius",
]
