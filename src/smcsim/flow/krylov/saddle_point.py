"""The saddle-point solve of the momentum balance (:mod:`smcsim.flow.krylov`).

:func:`solve` scales the system of :mod:`smcsim.flow.stokes` by its diagonal and solves
it with ``method="krylov"`` (right-preconditioned GMRES, :func:`right_gmres`, with the
block preconditioner of :mod:`smcsim.flow.krylov.preconditioner`) or ``"direct"`` (sparse
LU of the scaled system, for small grids and as the reference in tests).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from smcsim.core import validate
from smcsim.flow.kernels import saddle_point_matrix
from smcsim.flow.krylov.gmres import right_gmres
from smcsim.flow.krylov.preconditioner import (
    Preconditioner,
    active_set_signature,
    build_preconditioner,
)
from smcsim.flow.stokes import StokesSystem

__all__ = ["METHODS", "FlowSolverError", "SolveReport", "solve"]

METHODS = ("krylov", "direct")


class FlowSolverError(RuntimeError):
    """The linear solve did not reach its tolerance."""


@dataclass
class SolveReport:
    """Outcome of one linear solve: ``iterations`` (Krylov), ``residual`` (relative, of
    the scaled system), ``setup_s`` and ``solve_s`` wall times, ``reused`` whether the
    preconditioner came from an earlier solve."""

    method: str
    iterations: int
    residual: float
    setup_s: float = 0.0
    solve_s: float = 0.0
    reused: bool = False


def solve(
    system: StokesSystem,
    *,
    method: str = "krylov",
    rtol: float = 1e-9,
    maxiter: int = 500,
    initial: np.ndarray | None = None,
    preconditioner: Preconditioner | None = None,
    schur: str | None = None,
    velocity: str | None = None,
):
    """Solve the saddle-point system; returns ``(u, p, report, preconditioner)``.

    ``u`` (n_u,) face velocities in m/s, ``p`` (n_p,) cell pressures in Pa. ``rtol``
    relative residual of the diagonally scaled system; ``initial`` a guess
    ``concatenate([u, p])`` (warm start); ``preconditioner`` one returned by an earlier
    call, reused when the active set is the same; ``schur`` the pressure Schur
    approximation of a new preconditioner (``"columns"``, ``"full"`` or ``"bfbt"``),
    ``velocity`` its velocity part (``"columns"``, ``"amg"`` or ``"coupled"``); ``None``
    picks by the system (columns for the paste, coupled and BFBT with fibers, see
    :mod:`smcsim.flow.krylov.preconditioner`). Raises
    :class:`FlowSolverError` when the Krylov solve does not reach ``rtol`` in
    ``maxiter`` iterations.
    """
    validate.one_of("method", method, METHODS)
    A, B = sp.csr_matrix(system.A), sp.csr_matrix(system.B)
    n_u, _n_p = A.shape[0], B.shape[0]
    BT = B.T.tocsr()
    fluid = system.layout.fluid
    pressure_scale = np.sqrt(system.viscosity[fluid] / system.layout.volume[fluid])
    scale = np.concatenate([1.0 / np.sqrt(np.maximum(A.diagonal(), 1e-300)), pressure_scale])
    K_scaled = saddle_point_matrix(A, B, BT, system.compressibility, scale)
    rhs = scale * np.concatenate([system.f, system.g])
    x0 = None
    if initial is not None:
        guess = np.asarray(initial, dtype=float).copy()
        guess[n_u:] *= -1.0
        x0 = guess / scale
    start = time.perf_counter()
    if method == "direct":
        x = spla.splu(sp.csc_matrix(K_scaled)).solve(rhs)
        setup = time.perf_counter() - start
        iterations, reused = 0, False
    else:
        reused = preconditioner is not None and preconditioner.signature == active_set_signature(
            system
        )
        if not reused:
            preconditioner = build_preconditioner(system, schur, velocity)
        setup = time.perf_counter() - start

        inverse = 1.0 / scale

        def apply(r_scaled):
            return preconditioner.apply(B, r_scaled * inverse, BT) * inverse

        x, iterations = right_gmres(K_scaled, rhs, apply, x0=x0, rtol=rtol, maxiter=maxiter)
    solve_time = time.perf_counter() - start - setup
    norm = np.linalg.norm(rhs)
    residual = float(np.linalg.norm(rhs - K_scaled @ x) / norm) if norm > 0 else 0.0
    report = SolveReport(method, iterations, residual, setup, solve_time, reused)
    if method == "krylov" and not residual <= 10 * rtol:
        raise FlowSolverError(
            f"the momentum solve did not converge: relative residual {residual:.3g} after "
            f"{iterations} iterations (tolerance {rtol:g})"
        )
    x = x * scale
    u, q = x[:n_u], x[n_u:]
    return u, -q, report, preconditioner
