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
    preconditioner that finished the solve came from an earlier solve, ``rebuilds`` 1
    where a reused one did not reach the tolerance and a new one finished it."""

    method: str
    iterations: int
    residual: float
    setup_s: float = 0.0
    solve_s: float = 0.0
    reused: bool = False
    rebuilds: int = 0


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
    extra=None,
    preconditioning: StokesSystem | None = None,
):
    """Solve the saddle-point system; returns ``(u, p, report, preconditioner)``.

    ``u`` (n_u,) face velocities in m/s, ``p`` (n_p,) cell pressures in Pa. ``rtol``
    relative residual of the diagonally scaled system; ``initial`` a guess
    ``concatenate([u, p])`` (warm start); ``preconditioner`` one returned by an earlier
    call, reused when the active set is the same (and rebuilt for this system, GMRES
    going on from where it stopped, when it does not reach ``rtol`` in ``maxiter``
    iterations); ``schur`` the pressure Schur
    approximation of a new preconditioner (``"columns"``, ``"full"`` or ``"bfbt"``),
    ``velocity`` its velocity part (``"columns"``, ``"amg"`` or ``"coupled"``); ``None``
    picks by the system (columns for the paste, coupled and BFBT with fibers, see
    :mod:`smcsim.flow.krylov.preconditioner`). Raises
    :class:`FlowSolverError` when the Krylov solve does not reach ``rtol`` in
    ``maxiter`` iterations.

    ``extra`` (the two-way coupled bundles, :class:`smcsim.coupling.two_way.TwoWayOperator`):
    an object whose ``matvec(u)`` (n_u,) N adds a symmetric positive semi-definite operator
    to the velocity block, applied matrix-free in every Krylov product (the direct method
    assembles it column by column: small systems only). ``preconditioning``: a system of
    the same layout whose velocity block approximates ``A + extra`` (the macroscopic
    fiber viscosity of the bundles, say): the preconditioner and the diagonal scaling are
    built from it (default: ``system``).
    """
    validate.one_of("method", method, METHODS)
    A, B = sp.csr_matrix(system.A), sp.csr_matrix(system.B)
    n_u, _n_p = A.shape[0], B.shape[0]
    BT = B.T.tocsr()
    fluid = system.layout.fluid
    reference = system if preconditioning is None else preconditioning
    if reference.A.shape != A.shape or reference.B.shape != B.shape:
        raise ValueError(
            f"preconditioning: a system of the same layout is needed (velocity block "
            f"{reference.A.shape} against {A.shape})"
        )
    pressure_scale = np.sqrt(system.viscosity[fluid] / system.layout.volume[fluid])
    diagonal = sp.csr_matrix(reference.A).diagonal()
    scale = np.concatenate([1.0 / np.sqrt(np.maximum(diagonal, 1e-300)), pressure_scale])
    K_scaled = saddle_point_matrix(A, B, BT, system.compressibility, scale)
    if extra is not None:
        K_scaled = _with_extra(K_scaled, extra, scale[:n_u], method)
    rhs = scale * np.concatenate([system.f, system.g])
    x0 = None
    if initial is not None:
        guess = np.asarray(initial, dtype=float).copy()
        guess[n_u:] *= -1.0
        x0 = guess / scale
    start = time.perf_counter()
    rebuilds = 0
    if method == "direct":
        x = spla.splu(sp.csc_matrix(K_scaled)).solve(rhs)
        setup = time.perf_counter() - start
        iterations, reused = 0, False
    else:
        reused = preconditioner is not None and preconditioner.signature == active_set_signature(
            reference
        )
        if not reused:
            preconditioner = build_preconditioner(reference, schur, velocity)
        setup = time.perf_counter() - start

        inverse = 1.0 / scale

        def apply(r_scaled):
            return preconditioner.apply(B, r_scaled * inverse, BT) * inverse

        x, iterations = right_gmres(K_scaled, rhs, apply, x0=x0, rtol=rtol, maxiter=maxiter)
        if reused and not _relative(K_scaled, x, rhs) <= 10 * rtol:
            # A preconditioner built for an earlier matrix (same active set, other
            # viscosity or orientation) can go stale: build one for this matrix and go on
            # from where GMRES stopped, before giving up.
            rebuilt = time.perf_counter()
            preconditioner = build_preconditioner(reference, schur, velocity)
            setup += time.perf_counter() - rebuilt
            reused, rebuilds = False, 1
            x, more = right_gmres(K_scaled, rhs, apply, x0=x, rtol=rtol, maxiter=maxiter)
            iterations += more
    solve_time = time.perf_counter() - start - setup
    residual = _relative(K_scaled, x, rhs)
    report = SolveReport(method, iterations, residual, setup, solve_time, reused, rebuilds)
    if method == "krylov" and not residual <= 10 * rtol:
        raise FlowSolverError(
            f"the momentum solve did not converge: relative residual {residual:.3g} after "
            f"{iterations} iterations (tolerance {rtol:g})"
        )
    x = x * scale
    u, q = x[:n_u], x[n_u:]
    return u, -q, report, preconditioner


EXTRA_DIRECT_LIMIT = 20000
"""Most velocity unknowns for which the direct method assembles an ``extra`` operator."""


def _with_extra(K_scaled: sp.csr_matrix, extra, scale_u: np.ndarray, method: str):
    """The scaled system with ``diag(scale_u) extra diag(scale_u)`` added to its velocity
    block: a matrix-free operator for the Krylov method, an assembled one (column by
    column) for the direct method."""
    n_u, n = scale_u.size, K_scaled.shape[0]
    if method == "direct":
        if n_u > EXTRA_DIRECT_LIMIT:
            raise ValueError(
                f"method: 'direct' assembles the extra operator column by column, for at "
                f"most {EXTRA_DIRECT_LIMIT} velocity unknowns (got {n_u}): use 'krylov'"
            )
        columns = np.column_stack([extra.matvec(scale_u[k] * np.eye(1, n_u, k).ravel())
                                   for k in range(n_u)])  # fmt: skip
        block = sp.csr_matrix(scale_u[:, None] * columns)
        return sp.csr_matrix(K_scaled + sp.block_diag([block, sp.csr_matrix((n - n_u,) * 2)]))

    def matvec(x):
        out = K_scaled @ x
        out[:n_u] += scale_u * extra.matvec(scale_u * x[:n_u])
        return out

    return spla.LinearOperator(K_scaled.shape, matvec=matvec, dtype=float)


def _relative(K: sp.csr_matrix, x: np.ndarray, rhs: np.ndarray) -> float:
    """Relative residual ``||rhs - K x|| / ||rhs||`` (0 for a zero right-hand side)."""
    norm = np.linalg.norm(rhs)
    return float(np.linalg.norm(rhs - K @ x) / norm) if norm > 0 else 0.0
