"""Solvers for the saddle-point system of :mod:`smcsim.flow.stokes`.

``"krylov"`` (default): right-preconditioned GMRES on the diagonally scaled system with a
block upper-triangular preconditioner

    P = [A~  B^T]      A~^-1: a two-level column preconditioner per velocity component
        [0   -S~]      S~^-1 = R^T (R (B Cz^-1 B^T + C) R^T)^-1 R + diag(1 / (V / eta + C))

where ``Cz`` holds the vertical-column (tridiagonal) blocks of the through-thickness
part of ``A`` plus the wall terms plus 1 % of the in-plane diagonal, ``R`` sums the cells
of each grid column and ``C`` is the pressure block of a compressible SMC (a
Cahouet-Chabard-like Schur approximation: the first term is the thin-gap lubrication
(Reynolds-like) response of the column pressures, the second the local viscous and
compressible one; see :func:`_column_schur`). ``schur="full"`` uses AMG on the whole
``B Cz^-1 B^T + C`` instead (the prototype's choice; the reference in the benchmark).

The velocity part (``velocity="columns"``, the default; :class:`ColumnTwoLevel`) uses the
thin-gap anisotropy: each component block ``A_cc`` is dominated by its through-thickness
coupling (1 / dz^2, 25 times the in-plane one at dz = dx / 5), so exact solves of its
vertical-column tridiagonal blocks smooth everything but the error that is smooth along
the columns, which a Galerkin coarse space of one function per column (the column's
lubrication profile) removes exactly: a 2D problem as small as the number of columns
(sparse LU). ``velocity="amg"``: one smoothed-aggregation AMG V-cycle per component
(strength threshold 0, symmetric Gauss-Seidel smoothing; :class:`Hierarchy`: pyamg's
smoothed aggregation, set up in CSR with a cheaper spectral radius), the earlier choice.
``"direct"``: sparse LU of the scaled system, for small grids and as the reference in
tests.

The preconditioners can be reused while the active set is unchanged (``Preconditioner``
objects are passed back in).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyamg
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from pyamg import amg_core

from smcsim._parallel import batch_threads
from smcsim.flow.kernels import (
    GRAM_SCHMIDT_THREADS,
    project,
    saddle_point_matrix,
    subtract,
    tridiagonal_factor,
    tridiagonal_gather_solve,
)
from smcsim.flow.stokes import StokesSystem

__all__ = ["ColumnTwoLevel", "FlowSolverError", "Preconditioner", "SolveReport", "solve"]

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


def _signature(system: StokesSystem) -> tuple:
    layout = system.layout
    return (
        layout.shape,
        layout.u_index.tobytes(),
        layout.v_index.tobytes(),
        layout.w_index.tobytes(),
        layout.pressure_index.tobytes(),
    )


def _amg(matrix: sp.csr_matrix):
    if matrix.shape[0] == 0:
        return lambda r: r
    if matrix.shape[0] < 50:
        try:
            return spla.splu(sp.csc_matrix(matrix)).solve
        except RuntimeError:  # singular: e.g. the rigid vertical motion of a lone fluid cell
            inverse = np.linalg.pinv(matrix.toarray())
            return lambda r: inverse @ r
    return Hierarchy(matrix)


AMG_MAX_COARSE = 30
"""Largest coarsest level (pyamg's dense coarse pseudo-inverse is slow with threaded BLAS)."""
AMG_MAX_LEVELS = 10
PROLONGATION_OMEGA = 4.0 / 3.0
"""Damping of the Jacobi prolongation smoother, ``omega / rho(D^-1 A)`` (pyamg's default)."""
CANDIDATE_SWEEPS = 4
"""Symmetric Gauss-Seidel iterations on ``A b = 0`` that improve the constant candidate on
the finest level (pyamg's default)."""
LANCZOS_STEPS = 20
"""Lanczos steps of the spectral radius estimate of ``D^-1 A`` (:func:`spectral_radius`)."""


def spectral_radius(A: sp.csr_matrix, steps: int = LANCZOS_STEPS) -> float:
    """Largest eigenvalue of ``D^-1 A`` for a symmetric positive (semi)definite ``A`` (n, n)
    with a positive diagonal ``D``: the largest Ritz value of ``steps`` Lanczos steps on the
    similar ``D^-1/2 A D^-1/2`` from a fixed pseudo-random start (deterministic).

    pyamg estimates it with up to six restarted Arnoldi runs of 15 steps in Python (half of
    the preconditioner setup); the extreme eigenvalue converges in a few Lanczos steps.
    Like pyamg's estimate this is a Ritz value, a lower bound (measured on the 192 000-cell
    velocity blocks: 0.5 % below ARPACK's value, pyamg's 0.2 %)."""
    n = A.shape[0]
    diagonal = A.diagonal()
    d = np.divide(1.0, np.sqrt(np.abs(diagonal)), out=np.zeros(n), where=diagonal != 0)
    M = sp.csr_matrix((A.data * d[A.indices], A.indices, A.indptr), shape=A.shape)
    v = np.random.default_rng(0).random(n) * d  # M x = d * (A (d * x)) below
    v /= np.linalg.norm(v)
    previous = np.zeros(n)
    alpha, beta = [], []
    b = 0.0
    for _ in range(min(steps, n)):
        w = d * (M @ v)
        a = float(w @ v)
        w -= a * v + b * previous
        alpha.append(a)
        b = float(np.linalg.norm(w))
        if not b > 1e-12 * abs(a):
            break
        beta.append(b)
        previous, v = v, w / b
    k = len(alpha)
    T = np.diag(alpha) + np.diag(beta[: k - 1], 1) + np.diag(beta[: k - 1], -1)
    return float(np.abs(np.linalg.eigvalsh(T)).max())


def _gauss_seidel(A: sp.csr_matrix, x: np.ndarray, b: np.ndarray) -> None:
    """One symmetric Gauss-Seidel sweep (forward, then backward) on ``A x = b``, in place."""
    n = x.size
    amg_core.gauss_seidel(A.indptr, A.indices, A.data, x, b, 0, n, 1)
    amg_core.gauss_seidel(A.indptr, A.indices, A.data, x, b, n - 1, -1, -1)


class Hierarchy:
    """Smoothed-aggregation AMG hierarchy of a symmetric positive (semi)definite ``A``
    (n, n), applied as one V-cycle from a zero guess (``hierarchy(b)`` approximates
    ``A^-1 b``, (n,) in and out).

    The construction of pyamg's ``smoothed_aggregation_solver`` with this module's options
    (symmetric strength of connection with theta 0, standard aggregation, the constant
    candidate improved by CANDIDATE_SWEEPS symmetric Gauss-Seidel iterations, Jacobi
    prolongation smoothing ``P = (I - omega / rho D^-1 A) T``, Galerkin coarse operators,
    a dense pseudo-inverse on the coarsest level, one symmetric Gauss-Seidel sweep before
    and after the coarse correction), built from pyamg's kernels but in CSR throughout
    and with :func:`spectral_radius` for ``rho``."""

    def __init__(self, A: sp.csr_matrix) -> None:
        A = sp.csr_matrix(A, dtype=np.float64)
        A.sort_indices()
        self.A, self.P, self.R = [A], [], []
        candidate = np.ones(A.shape[0])
        zeros = np.zeros(A.shape[0])
        for _ in range(CANDIDATE_SWEEPS):
            _gauss_seidel(A, candidate, zeros)
        candidate = candidate.reshape(-1, 1)
        while len(self.A) < AMG_MAX_LEVELS and A.shape[0] > AMG_MAX_COARSE:
            strength = pyamg.strength.symmetric_strength_of_connection(A, 0.0)
            aggregates, _ = pyamg.aggregation.standard_aggregation(strength)
            T, candidate = pyamg.aggregation.fit_candidates(aggregates, candidate)
            T = sp.csr_matrix(T)
            diagonal = A.diagonal()
            inverse = np.divide(1.0, diagonal, out=np.zeros_like(diagonal), where=diagonal != 0)
            weight = PROLONGATION_OMEGA / spectral_radius(A)
            rows = np.repeat(inverse * weight, np.diff(A.indptr))
            DA = sp.csr_matrix((A.data * rows, A.indices, A.indptr), shape=A.shape)
            P = (T - DA @ T).tocsr()
            R = P.T.tocsr()
            A = (R @ (A @ P)).tocsr()
            A.sort_indices()
            self.P.append(P)
            self.R.append(R)
            self.A.append(A)
        self.coarse = scipy.linalg.pinv(A.toarray())

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._cycle(0, b)

    def _cycle(self, level: int, b: np.ndarray) -> np.ndarray:
        if level == len(self.P):
            return self.coarse @ b
        A = self.A[level]
        x = np.zeros_like(b)
        _gauss_seidel(A, x, b)
        x += self.P[level] @ self._cycle(level + 1, self.R[level] @ (b - A @ x))
        _gauss_seidel(A, x, b)
        return x


def column_structure(column: np.ndarray, level: np.ndarray):
    """Group unknowns into vertical columns.

    ``column`` (n,) the column id of each unknown, ``level`` (n,) its vertical position
    (any increasing numbering, e.g. the grid index k). Returns ``(members, block,
    local)``: ``members`` (n_blocks, m) int64 the unknowns of each column bottom to top,
    then -1 (padding); ``block`` and ``local`` (n,) the column and row of each unknown."""
    n = column.size
    if n == 0:
        return np.full((0, 0), -1, dtype=np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.lexsort((level, column))
    starts = np.flatnonzero(np.r_[True, np.diff(column[order]) != 0])
    sizes = np.diff(np.r_[starts, n])
    position = np.arange(n) - np.repeat(starts, sizes)
    block_of = np.repeat(np.arange(starts.size), sizes)
    block = np.empty(n, dtype=np.int64)
    block[order] = block_of
    local = np.empty(n, dtype=np.int64)
    local[order] = position
    members = np.full((starts.size, int(sizes.max())), -1, dtype=np.int64)
    members[block_of, position] = order
    return members, block, local


def column_tridiagonal(A: sp.spmatrix, block: np.ndarray, local: np.ndarray, shape: tuple):
    """The tridiagonal part of the column blocks of ``A`` (n, n): the entries of ``A``
    between unknowns of one column (:func:`column_structure`) at neighbouring rows (entries
    further apart in a column are dropped). Returns ``(lower, diagonal, upper)``, each
    ``shape`` = (n_blocks, m), as :func:`tridiagonal_solve` takes them, padded with the
    identity."""
    diagonal = np.ones(shape)
    lower = np.zeros(shape)
    upper = np.zeros(shape)
    coo = A.tocoo()
    same = block[coo.row] == block[coo.col]
    b, r, c, v = block[coo.row[same]], local[coo.row[same]], local[coo.col[same]], coo.data[same]
    on = r == c
    diagonal[b[on], r[on]] = v[on]
    on = c == r - 1
    lower[b[on], r[on]] = v[on]
    on = c == r + 1
    upper[b[on], r[on]] = v[on]
    return lower, diagonal, upper


class ColumnTwoLevel:
    """Two-level column preconditioner of a symmetric positive definite ``A`` (n, n) whose
    unknowns lie in vertical columns with strong coupling along them (a velocity
    component block of the thin-gap Stokes system); ``M(b)`` approximates ``A^-1 b``,
    (n,) in and out.

    ``T``: the tridiagonal column blocks of ``A`` (:func:`column_tridiagonal`: the full
    diagonal, in-plane terms included, and the vertical neighbours), solved exactly
    (batched Thomas algorithm, numba). Coarse space ``P`` (n, n_columns): one function
    per column, the column's part of ``T^-1 1`` (the lubrication-like velocity profile
    of a uniform load: a parabola between no-slip walls, nearly flat between slip walls),
    with the Galerkin operator ``P^T A P`` (the 2D, depth-integrated problem; sparse LU,
    AMG above COARSE_LU_LIMIT columns). One symmetric multiplicative cycle from a zero
    guess::

        x = T^-1 b;  x += P (P^T A P)^-1 P^T (b - A x);  x += T^-1 (b - A x)

    ``column``, ``level`` (n,): as :func:`column_structure` takes them. Raises
    ``ValueError`` when a column block or the coarse operator is singular."""

    def __init__(self, A: sp.csr_matrix, column: np.ndarray, level: np.ndarray) -> None:
        self.A = sp.csr_matrix(A, dtype=np.float64)
        self.members, block, local = column_structure(column, level)
        lower, diagonal, upper = column_tridiagonal(self.A, block, local, self.members.shape)
        self.lower = lower
        self.c, self.inverse = tridiagonal_factor(lower, diagonal, upper)
        if not np.all(np.isfinite(self.inverse[self.members >= 0])):
            raise ValueError("singular column block")
        n = self.A.shape[0]
        profile = self.smooth(np.ones(n))
        self.P = sp.csr_matrix((profile, (np.arange(n), block)), shape=(n, self.members.shape[0]))
        self.PT = self.P.T.tocsr()
        coarse = (self.PT @ self.A @ self.P).tocsc()
        if coarse.shape[0] < COARSE_LU_LIMIT:
            try:
                self.coarse = spla.splu(coarse).solve
            except RuntimeError as error:
                raise ValueError("singular coarse operator") from error
        else:
            self.coarse = Hierarchy(coarse.tocsr())

    def smooth(self, r: np.ndarray) -> np.ndarray:
        """``T^-1 r`` (n,)."""
        return tridiagonal_gather_solve(self.lower, self.c, self.inverse, self.members, r)

    def __call__(self, b: np.ndarray) -> np.ndarray:
        A = self.A
        x = self.smooth(b)
        x += self.P @ self.coarse(self.PT @ (b - A @ x))
        x += self.smooth(b - A @ x)
        return x


COARSE_LU_LIMIT = 200_000
"""Largest coarse (column) problem of :class:`ColumnTwoLevel` solved by sparse LU."""


def _velocity_columns(system: StokesSystem) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(column, level)`` (n_c,) of each velocity component's unknowns: the id of the
    grid column (i, j) of its faces and the vertical index k."""
    layout = system.layout
    edges = np.cumsum((0, *layout.velocity_count))
    out = []
    for c, index in enumerate((layout.u_index, layout.v_index, layout.w_index)):
        ii, jj, kk = np.nonzero(index >= 0)
        unknown = index[ii, jj, kk] - edges[c]
        column = np.empty(unknown.size, dtype=np.int64)
        level = np.empty(unknown.size, dtype=np.int64)
        column[unknown] = ii * index.shape[1] + jj
        level[unknown] = kk
        out.append((column, level))
    return out


def _column_velocity(matrix: sp.csr_matrix, column: np.ndarray, level: np.ndarray):
    """:class:`ColumnTwoLevel` of one velocity block; small blocks go to :func:`_amg`
    (LU) and singular ones (an isolated fluid region's rigid motion) to AMG."""
    if matrix.shape[0] < 50:
        return _amg(matrix)
    try:
        return ColumnTwoLevel(matrix, column, level)
    except ValueError:
        return Hierarchy(matrix)


def _column_blocks(system: StokesSystem):
    """The tridiagonal vertical-column blocks of ``Cz`` over the u and v face columns
    (see the module docstring) and its diagonal on the w unknowns.

    Returns ``(lower, diagonal, upper, members, block, local, w_unknowns, w_diagonal)``:
    ``diagonal`` (n_blocks, m) and the off-diagonals ``lower[:, k]`` (row k, column
    k - 1) and ``upper[:, k]`` (row k, column k + 1), padded with the identity;
    ``members`` (n_blocks, m) the unknown of each block row (-1: padding); ``block`` and
    ``local`` (n_lateral,) the block and row of each u and v unknown; the w unknowns'
    indices and their diagonal of ``Cz``."""
    layout = system.layout
    n_u = system.A.shape[0]
    Cz = (system.vertical + sp.diags(VERTICAL_IN_PLANE_SHARE * system.in_plane_diagonal)).tocsr()
    n_w = layout.velocity_count[2]
    lateral = n_u - n_w
    columns = system.columns[:lateral]
    order = np.argsort(columns, kind="stable")
    sorted_columns = columns[order]
    starts = np.flatnonzero(np.r_[True, np.diff(sorted_columns) != 0])[: max(lateral, 0)]
    sizes = np.diff(np.r_[starts, lateral])
    position = np.arange(lateral) - np.repeat(starts, sizes)
    m = int(sizes.max()) if lateral else 0
    block_of = np.repeat(np.arange(starts.size), sizes)
    local = np.empty(lateral, dtype=np.int64)
    local[order] = position
    block = np.empty(lateral, dtype=np.int64)
    block[order] = block_of
    diagonal = np.ones((starts.size, m))
    lower = np.zeros((starts.size, m))
    upper = np.zeros((starts.size, m))
    coo = Cz[:lateral, :lateral].tocoo()
    same = block[coo.row] == block[coo.col]
    b, r, c, v = block[coo.row[same]], local[coo.row[same]], local[coo.col[same]], coo.data[same]
    if np.any(np.abs(r - c) > 1):
        raise AssertionError("the vertical column blocks of Cz must be tridiagonal")
    diagonal[b[r == c], r[r == c]] = v[r == c]
    lower[b[c == r - 1], r[c == r - 1]] = v[c == r - 1]
    upper[b[c == r + 1], r[c == r + 1]] = v[c == r + 1]
    members = np.full((starts.size, m), -1, dtype=np.int64)
    members[block_of, position] = order
    w_unknowns = np.arange(lateral, n_u)
    return lower, diagonal, upper, members, block, local, w_unknowns, Cz.diagonal()[lateral:]


def tridiagonal_solve(lower, diagonal, upper, rhs):
    """Solve a batch of tridiagonal systems (Thomas algorithm, vectorised over the batch).

    ``lower``, ``diagonal``, ``upper`` (n, m) with ``lower[:, 0]`` and ``upper[:, -1]``
    unused; ``rhs`` (n, m) or (n, m, r). Returns the solution with the shape of ``rhs``.
    The blocks here are symmetric positive definite, so no pivoting is needed."""
    n, m = diagonal.shape
    extra = rhs.shape[2:]
    c = np.zeros((n, m))
    d = np.zeros(rhs.shape)
    expand = (slice(None),) + (None,) * len(extra)
    c[:, 0] = upper[:, 0] / diagonal[:, 0]
    d[:, 0] = rhs[:, 0] / diagonal[:, 0][expand]
    for k in range(1, m):
        denominator = diagonal[:, k] - lower[:, k] * c[:, k - 1]
        c[:, k] = upper[:, k] / denominator
        d[:, k] = (rhs[:, k] - lower[:, k][expand] * d[:, k - 1]) / denominator[expand]
    x = np.empty(rhs.shape)
    x[:, m - 1] = d[:, m - 1]
    for k in range(m - 2, -1, -1):
        x[:, k] = d[:, k] - c[:, k][expand] * x[:, k + 1]
    return x


def _full_schur(system: StokesSystem):
    """``AMG(B Cz^-1 B^T)^-1`` (the prototype's "cc" Schur approximation; the reference
    for :func:`_column_schur`)."""
    lower, diagonal, upper, members, _, _, w_unknowns, w_diagonal = _column_blocks(system)
    nb, m = diagonal.shape
    identity = np.broadcast_to(np.eye(m), (nb, m, m))
    inverse = tridiagonal_solve(lower, diagonal, upper, identity)
    rows = np.broadcast_to(members[:, :, None], inverse.shape)
    cols = np.broadcast_to(members[:, None, :], inverse.shape)
    keep = (rows >= 0) & (cols >= 0)
    n_u = system.A.shape[0]
    rows = np.concatenate([rows[keep], w_unknowns])
    cols = np.concatenate([cols[keep], w_unknowns])
    values = np.concatenate([inverse[keep], 1.0 / w_diagonal])
    Cinv = sp.csr_matrix((values, (rows, cols)), shape=(n_u, n_u))
    S = system.B @ Cinv @ system.B.T + sp.diags(_compressibility(system))
    return _amg(S.tocsr())


def _column_schur(system: StokesSystem):
    """Column-collapsed Schur approximation ``R^T (R B Cz^-1 B^T R^T)^-1 R``.

    ``R`` sums the cells of each grid column: in a thin gap the lubrication pressure is
    nearly uniform through the thickness, so the dominant part of the Schur complement is
    the 2D (Reynolds-like) operator between columns, ``S_2D = (R B) Cz^-1 (R B)^T``. Each
    vertical u or v face column couples at most two pressure columns, so ``S_2D`` needs
    only batched tridiagonal solves ``Cz_c x = b`` with two right-hand sides per face
    column (the column "transmissibilities"); a w unknown couples one column with
    itself. ``S_2D`` is as small as the number of columns (sparse LU). Much cheaper to
    set up and apply than AMG on the full ``B Cz^-1 B^T``, for the same iterations."""
    layout = system.layout
    _, ny, _ = layout.shape
    ii, jj, _ = np.nonzero(layout.fluid)
    used, compact = np.unique(ii * ny + jj, return_inverse=True)
    n_p = compact.size
    R = sp.csr_matrix((np.ones(n_p), (compact, np.arange(n_p))), shape=(used.size, n_p))
    lower, diagonal, upper, _, block, local, _w_unknowns, w_diagonal = _column_blocks(system)
    RBT = (R @ system.B).T.tocoo()
    lateral = RBT.row < block.size
    row, col, data = RBT.row[lateral], RBT.col[lateral], RBT.data[lateral]
    nb, m = diagonal.shape
    b = block[row]
    first = np.full(nb, np.iinfo(np.int64).max)
    np.minimum.at(first, b, col)
    slot = (col != first[b]).astype(np.int64)
    rhs = np.zeros((nb, m, 2))
    rhs[b, local[row], slot] = data
    pcol = np.full((nb, 2), -1, dtype=np.int64)
    pcol[b, slot] = col
    x = tridiagonal_solve(lower, diagonal, upper, rhs)
    t = np.einsum("bma,bmc->bac", rhs, x)
    a_index = np.broadcast_to(pcol[:, :, None], t.shape)
    c_index = np.broadcast_to(pcol[:, None, :], t.shape)
    keep = (a_index >= 0) & (c_index >= 0)
    w_row = ~lateral
    w_local = RBT.row[w_row] - block.size
    values = np.concatenate([t[keep], RBT.data[w_row] ** 2 / w_diagonal[w_local]])
    rows = np.concatenate([a_index[keep], RBT.col[w_row]])
    cols = np.concatenate([c_index[keep], RBT.col[w_row]])
    S2 = sp.csc_matrix((values, (rows, cols)), shape=(used.size, used.size))
    S2 = S2 + sp.diags(R @ _compressibility(system))
    inner = spla.splu(S2).solve if used.size < 200_000 else _amg(S2.tocsr())
    RT = R.T.tocsr()
    return lambda r: RT @ inner(R @ r)


def _compressibility(system: StokesSystem) -> np.ndarray:
    """The pressure block ``C`` (n_p,) m^3/Pa (zeros when incompressible)."""
    if system.compressibility is None:
        return np.zeros(system.B.shape[0])
    return system.compressibility


SCHUR_APPROXIMATIONS = {"columns": _column_schur, "full": _full_schur}
VELOCITY_PRECONDITIONERS = ("columns", "amg")


def build_preconditioner(
    system: StokesSystem, schur: str = "columns", velocity: str = "columns"
) -> Preconditioner:
    """Set up the block preconditioner: the velocity part ``"columns"`` (the default,
    :class:`ColumnTwoLevel`) or ``"amg"`` (one V-cycle per component) and the Schur
    approximation ``"columns"`` (the default) or ``"full"``."""
    if schur not in SCHUR_APPROXIMATIONS:
        raise ValueError(f"schur = {schur!r} is not one of {tuple(SCHUR_APPROXIMATIONS)}")
    if velocity not in VELOCITY_PRECONDITIONERS:
        raise ValueError(f"velocity = {velocity!r} is not one of {VELOCITY_PRECONDITIONERS}")
    layout = system.layout
    counts = layout.velocity_count
    edges = np.cumsum((0, *counts))
    slices = [slice(int(edges[c]), int(edges[c + 1])) for c in range(3)]
    blocks = [system.A[part, part].tocsr() for part in slices]
    if velocity == "amg":
        velocity = [_amg(block) for block in blocks]
    else:
        columns = _velocity_columns(system)
        velocity = [_column_velocity(b, *c) for b, c in zip(blocks, columns, strict=True)]
    fluid = layout.fluid
    viscous = 1.0 / (layout.volume[fluid] / system.viscosity[fluid] + _compressibility(system))
    return Preconditioner(
        signature=_signature(system),
        velocity=velocity,
        velocity_slices=slices,
        pressure=SCHUR_APPROXIMATIONS[schur](system),
        viscous=viscous,
    )


def right_gmres(
    A: sp.csr_matrix,
    b: np.ndarray,
    preconditioner,
    *,
    x0: np.ndarray | None = None,
    rtol: float = 1e-9,
    restart: int = 60,
    maxiter: int = 500,
    threads: int = GRAM_SCHMIDT_THREADS,
) -> tuple[np.ndarray, int]:
    """Right-preconditioned restarted GMRES (classical Gram-Schmidt with a selective
    reorthogonalisation, Givens rotations).

    Minimises the true residual ``||b - A x||``; stops when it is below ``rtol ||b||``
    or after ``maxiter`` iterations. ``preconditioner(r)`` approximates ``A^-1 r``.
    Each new Krylov vector gets one classical Gram-Schmidt pass against the basis (two
    BLAS-2 products over the preallocated basis block, :mod:`smcsim.flow.kernels`) and a
    second one only where the first removed most of it (the Daniel-Gragg-Kaufman-Stewart
    test ``||w_new|| < ||w|| / sqrt(2)``), which keeps the basis orthogonal to working
    precision as two passes always do. ``threads``: numba threads of those kernels (see
    :data:`smcsim.flow.kernels.GRAM_SCHMIDT_THREADS`; inside an outer ``batch_threads``
    block the outer choice holds). Returns ``(x, iterations)``."""
    with batch_threads(b.size, threads):
        return _right_gmres(A, b, preconditioner, x0, rtol, restart, maxiter)


def _right_gmres(A, b, preconditioner, x0, rtol, restart, maxiter):
    n = b.size
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    target = rtol * np.linalg.norm(b)
    iterations = 0
    m = min(restart, n)
    V = np.empty((m + 1, n))
    while True:
        r = b - A @ x
        beta = np.linalg.norm(r)
        if beta <= target or iterations >= maxiter:
            return x, iterations
        H = np.zeros((m + 1, m))
        cs, sn = np.zeros(m), np.zeros(m)
        g = np.zeros(m + 1)
        g[0] = beta
        V[0] = r / beta
        k = 0
        while k < m and iterations < maxiter:
            w = A @ preconditioner(V[k])
            h, before = project(V, k + 1, w)
            after = subtract(V, h, w)
            if after < 0.5 * before:  # cancellation: orthogonalise once more
                correction, _ = project(V, k + 1, w)
                after = subtract(V, correction, w)
                h += correction
            H[: k + 1, k] = h
            H[k + 1, k] = np.sqrt(after)
            breakdown = not H[k + 1, k] > 0
            if not breakdown:
                np.multiply(w, 1.0 / H[k + 1, k], out=V[k + 1])
            for i in range(k):
                H[i, k], H[i + 1, k] = (
                    cs[i] * H[i, k] + sn[i] * H[i + 1, k],
                    -sn[i] * H[i, k] + cs[i] * H[i + 1, k],
                )
            radius = np.hypot(H[k, k], H[k + 1, k])
            cs[k], sn[k] = (H[k, k] / radius, H[k + 1, k] / radius) if radius > 0 else (1.0, 0.0)
            H[k, k], H[k + 1, k] = radius, 0.0
            g[k], g[k + 1] = cs[k] * g[k], -sn[k] * g[k]
            k += 1
            iterations += 1
            if abs(g[k]) <= target or breakdown:
                break
        y = np.linalg.solve(np.triu(H[:k, :k]), g[:k])
        x += preconditioner(y @ V[:k])  # right preconditioning: x = x0 + M^-1 V y


def solve(
    system: StokesSystem,
    *,
    method: str = "krylov",
    rtol: float = 1e-9,
    maxiter: int = 500,
    initial: np.ndarray | None = None,
    preconditioner: Preconditioner | None = None,
    schur: str = "columns",
    velocity: str = "columns",
):
    """Solve the saddle-point system; returns ``(u, p, report, preconditioner)``.

    ``u`` (n_u,) face velocities in m/s, ``p`` (n_p,) cell pressures in Pa. ``rtol``
    relative residual of the diagonally scaled system; ``initial`` a guess
    ``concatenate([u, p])`` (warm start); ``preconditioner`` one returned by an earlier
    call, reused when the active set is the same; ``schur`` the pressure Schur
    approximation of a new preconditioner (``"columns"`` or ``"full"``), ``velocity``
    its velocity part (``"columns"`` or ``"amg"``, see the module docstring). Raises
    :class:`FlowSolverError` when the Krylov solve does not reach ``rtol`` in
    ``maxiter`` iterations.
    """
    import time

    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not one of {METHODS}")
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
        reused = preconditioner is not None and preconditioner.signature == _signature(system)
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
