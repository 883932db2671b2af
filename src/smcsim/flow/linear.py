"""Solvers for the saddle-point system of :mod:`smcsim.flow.stokes`.

``"krylov"`` (default): flexible GMRES (pyamg) on the diagonally scaled system with a
block upper-triangular preconditioner

    P = [A~  B^T]      A~^-1: one smoothed-aggregation AMG V-cycle per velocity component
        [0   -S~]      S~^-1 = AMG(B Cz^-1 B^T)^-1 + diag(eta / V)

where ``Cz`` holds the exact inverses of the vertical-column blocks of the
through-thickness part of ``A`` plus the wall terms plus 1 % of the in-plane diagonal (a
Cahouet-Chabard-like Schur approximation: the first term is the thin-gap lubrication
response of the pressure, the second the ordinary viscous one). AMG strength threshold
0, symmetric Gauss-Seidel smoothing. ``"direct"``: sparse LU of the scaled system, for
small grids and as the reference in tests.

The hierarchies can be reused while the active set is unchanged (``Preconditioner``
objects are passed back in).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyamg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from smcsim.flow.stokes import StokesSystem

__all__ = ["FlowSolverError", "Preconditioner", "SolveReport", "solve"]

METHODS = ("krylov", "direct")
VERTICAL_IN_PLANE_SHARE = 0.01
"""Share of the in-plane diagonal of ``A`` kept in the column blocks ``Cz``."""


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


@dataclass
class Preconditioner:
    """Block preconditioner for one active set (see the module docstring)."""

    signature: tuple
    velocity: list = field(default_factory=list)
    velocity_slices: list = field(default_factory=list)
    pressure: object = None
    viscous: np.ndarray | None = None

    def apply(self, B: sp.csr_matrix, r: np.ndarray) -> np.ndarray:
        n_u = B.shape[1]
        r_u, r_q = r[:n_u], r[n_u:]
        q = -(self.pressure(r_q) + self.viscous * r_q)
        rhs = r_u - B.T @ q
        u = np.empty(n_u)
        for block, part in zip(self.velocity, self.velocity_slices, strict=False):
            u[part] = block(rhs[part])
        return np.concatenate([u, q])


def _signature(system: StokesSystem) -> tuple:
    layout = system.layout
    return (
        layout.shape,
        layout.u_index.tobytes(),
        layout.v_index.tobytes(),
        layout.w_index.tobytes(),
    )


def _amg(matrix: sp.csr_matrix):
    if matrix.shape[0] == 0:
        return lambda r: r
    if matrix.shape[0] < 50:
        lu = spla.splu(sp.csc_matrix(matrix))
        return lu.solve
    ml = pyamg.smoothed_aggregation_solver(
        sp.csr_matrix(matrix),
        strength=("symmetric", {"theta": 0.0}),
        presmoother=("gauss_seidel", {"sweep": "symmetric"}),
        postsmoother=("gauss_seidel", {"sweep": "symmetric"}),
        max_coarse=200,
    )
    operator = ml.aspreconditioner(cycle="V")
    return operator.matvec


def _column_inverse(system: StokesSystem) -> sp.csr_matrix:
    """``Cz^-1`` as a sparse block-diagonal matrix over the vertical face columns."""
    n_u = system.A.shape[0]
    Cz = (system.vertical + sp.diags(VERTICAL_IN_PLANE_SHARE * system.in_plane_diagonal)).tocsr()
    columns = system.columns
    order = np.argsort(columns, kind="stable")
    sorted_columns = columns[order]
    starts = np.flatnonzero(np.r_[True, np.diff(sorted_columns) != 0])
    sizes = np.diff(np.r_[starts, n_u])
    position = np.arange(n_u) - np.repeat(starts, sizes)
    m = int(sizes.max()) if n_u else 0
    block_of = np.repeat(np.arange(starts.size), sizes)
    local = np.empty(n_u, dtype=np.int64)
    local[order] = position
    block = np.empty(n_u, dtype=np.int64)
    block[order] = block_of
    coo = Cz.tocoo()
    same = block[coo.row] == block[coo.col]
    dense = np.zeros((starts.size, m, m))
    np.add.at(
        dense, (block[coo.row[same]], local[coo.row[same]], local[coo.col[same]]), coo.data[same]
    )
    pad = np.arange(m)[None, :] >= sizes[:, None]
    dense[:, np.arange(m), np.arange(m)] += pad  # identity on the padding
    inverse = np.linalg.inv(dense)
    members = np.full((starts.size, m), -1, dtype=np.int64)
    members[block_of, position] = order
    rows = np.broadcast_to(members[:, :, None], inverse.shape)
    cols = np.broadcast_to(members[:, None, :], inverse.shape)
    keep = (rows >= 0) & (cols >= 0)
    return sp.csr_matrix((inverse[keep], (rows[keep], cols[keep])), shape=(n_u, n_u))


def build_preconditioner(system: StokesSystem) -> Preconditioner:
    """Set up the block preconditioner (AMG hierarchies and the column blocks)."""
    layout = system.layout
    counts = layout.velocity_count
    edges = np.cumsum((0, *counts))
    slices = [slice(int(edges[c]), int(edges[c + 1])) for c in range(3)]
    velocity = [_amg(system.A[part, part]) for part in slices]
    inverse = _column_inverse(system)
    lubrication = (system.B @ inverse @ system.B.T).tocsr()
    fluid = layout.fluid
    viscous = system.viscosity[fluid] / layout.volume[fluid]
    return Preconditioner(
        signature=_signature(system),
        velocity=velocity,
        velocity_slices=slices,
        pressure=_amg(lubrication),
        viscous=viscous,
    )


def solve(
    system: StokesSystem,
    *,
    method: str = "krylov",
    rtol: float = 1e-9,
    maxiter: int = 500,
    initial: np.ndarray | None = None,
    preconditioner: Preconditioner | None = None,
):
    """Solve the saddle-point system; returns ``(u, p, report, preconditioner)``.

    ``u`` (n_u,) face velocities in m/s, ``p`` (n_p,) cell pressures in Pa. ``rtol``
    relative residual of the diagonally scaled system; ``initial`` a guess
    ``concatenate([u, p])`` (warm start); ``preconditioner`` one returned by an earlier
    call, reused when the active set is the same. Raises :class:`FlowSolverError` when
    the Krylov solve does not reach ``rtol`` in ``maxiter`` iterations.
    """
    import time

    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not one of {METHODS}")
    A, B = system.A, system.B
    n_u, _n_p = A.shape[0], B.shape[0]
    K = sp.bmat([[A, B.T], [B, None]], format="csr")
    fluid = system.layout.fluid
    pressure_scale = np.sqrt(system.viscosity[fluid] / system.layout.volume[fluid])
    scale = np.concatenate([1.0 / np.sqrt(np.maximum(A.diagonal(), 1e-300)), pressure_scale])
    S = sp.diags(scale)
    K_scaled = (S @ K @ S).tocsr()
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
        reused = preconditioner is not None and preconditioner.signature == _signature(system)
        if not reused:
            preconditioner = build_preconditioner(system)
        setup = time.perf_counter() - start

        def apply(r_scaled):
            return preconditioner.apply(B, r_scaled / scale) / scale

        M = spla.LinearOperator(K_scaled.shape, matvec=apply)
        residuals: list[float] = []
        x, _info = pyamg.krylov.fgmres(
            K_scaled,
            rhs,
            x0=x0,
            tol=rtol,
            restart=min(60, rhs.size),
            maxiter=maxiter,
            M=M,
            residuals=residuals,
        )
        iterations = max(len(residuals) - 1, 0)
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
