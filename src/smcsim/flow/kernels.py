"""Kernels of the Krylov solve: the parallel Gram-Schmidt products (numba, threads over
blocks) and the assembly of the scaled saddle-point matrix (the batched tridiagonal solves
of the column preconditioner are :mod:`smcsim.core.tridiagonal`).

A single-threaded BLAS uses one core for the products of the Krylov basis ``V`` (m, n),
row-major, with a vector. These kernels split the n entries into blocks that the threads
share; within a block four basis vectors pass over the block of ``w`` at a time (which
stays in cache), so each pass reads the basis once, as a BLAS-2 product does. The sums
are reordered (``fastmath``): results agree with numpy to rounding, not bit for bit.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit, prange

__all__ = [
    "GRAM_SCHMIDT_THREADS",
    "project",
    "saddle_point_matrix",
    "subtract",
]

BLOCK = 2048
"""Entries per thread block (16 kB of doubles)."""
GRAM_SCHMIDT_THREADS = 1
"""Numba threads of the Gram-Schmidt kernels in a GMRES solve (``right_gmres`` sets it for
the solve with :func:`smcsim._parallel.batch_threads`; results do not depend on it: the
block sums are added in the same order). One, for predictability on a shared machine: a
parallel region waits for a descheduled thread (timings: docs/benchmarks.md, thread
policy)."""


@njit(parallel=True, cache=True, fastmath=True)
def _project(V, count, w, partial):
    n = w.size
    for b in prange(partial.shape[0]):
        start = b * BLOCK
        stop = min(start + BLOCK, n)
        m = stop - start
        x = w[start:stop]
        j = 0
        while j + 4 <= count:
            r0, r1 = V[j, start:stop], V[j + 1, start:stop]
            r2, r3 = V[j + 2, start:stop], V[j + 3, start:stop]
            t0 = t1 = t2 = t3 = 0.0
            for i in range(m):
                t0 += r0[i] * x[i]
                t1 += r1[i] * x[i]
                t2 += r2[i] * x[i]
                t3 += r3[i] * x[i]
            partial[b, j], partial[b, j + 1] = t0, t1
            partial[b, j + 2], partial[b, j + 3] = t2, t3
            j += 4
        while j < count:
            r0 = V[j, start:stop]
            t0 = 0.0
            for i in range(m):
                t0 += r0[i] * x[i]
            partial[b, j] = t0
            j += 1
        t0 = 0.0
        for i in range(m):
            t0 += x[i] * x[i]
        partial[b, count] = t0


def project(V: np.ndarray, count: int, w: np.ndarray) -> tuple[np.ndarray, float]:
    """``(V[:count] @ w, w @ w)`` for a row-major basis ``V`` (m, n) and ``w`` (n,)."""
    partial = np.empty((-(-w.size // BLOCK), count + 1))
    _project(V, count, w, partial)
    sums = partial.sum(axis=0)
    return sums[:count], float(sums[count])


@njit(parallel=True, cache=True, fastmath=True)
def _subtract(V, h, w, partial):
    n = w.size
    count = h.size
    for b in prange(partial.size):
        start = b * BLOCK
        stop = min(start + BLOCK, n)
        m = stop - start
        x = w[start:stop]
        j = 0
        while j + 4 <= count:
            c0, c1, c2, c3 = h[j], h[j + 1], h[j + 2], h[j + 3]
            r0, r1 = V[j, start:stop], V[j + 1, start:stop]
            r2, r3 = V[j + 2, start:stop], V[j + 3, start:stop]
            for i in range(m):
                x[i] -= c0 * r0[i] + c1 * r1[i] + c2 * r2[i] + c3 * r3[i]
            j += 4
        while j < count:
            c0 = h[j]
            r0 = V[j, start:stop]
            for i in range(m):
                x[i] -= c0 * r0[i]
            j += 1
        t0 = 0.0
        for i in range(m):
            t0 += x[i] * x[i]
        partial[b] = t0


def subtract(V: np.ndarray, h: np.ndarray, w: np.ndarray) -> float:
    """``w -= h @ V[:h.size]`` in place; returns the new ``w @ w``."""
    partial = np.empty(-(-w.size // BLOCK))
    _subtract(V, np.ascontiguousarray(h, dtype=np.float64), w, partial)
    return float(partial.sum())


@njit(cache=True)
def _saddle_point(a, bt, b, c, scale, indptr, indices, data):
    a_ptr, a_idx, a_val = a
    bt_ptr, bt_idx, bt_val = bt
    b_ptr, b_idx, b_val = b
    n_u = a_ptr.size - 1
    pos = 0
    indptr[0] = 0
    for i in range(n_u):
        s = scale[i]
        for k in range(a_ptr[i], a_ptr[i + 1]):
            j = a_idx[k]
            indices[pos] = j
            data[pos] = (s * a_val[k]) * scale[j]
            pos += 1
        for k in range(bt_ptr[i], bt_ptr[i + 1]):
            j = n_u + bt_idx[k]
            indices[pos] = j
            data[pos] = (s * bt_val[k]) * scale[j]
            pos += 1
        indptr[i + 1] = pos
    for r in range(b_ptr.size - 1):
        i = n_u + r
        s = scale[i]
        for k in range(b_ptr[r], b_ptr[r + 1]):
            j = b_idx[k]
            indices[pos] = j
            data[pos] = (s * b_val[k]) * scale[j]
            pos += 1
        if c.size:
            indices[pos] = i
            data[pos] = (s * -c[r]) * s
            pos += 1
        indptr[i + 1] = pos


def saddle_point_matrix(A, B, BT, compressibility, scale):
    """The scaled saddle-point matrix ``S [[A, B^T], [B, -diag(c)]] S`` in CSR, in one
    pass over the blocks (what ``diags(scale) @ bmat(...) @ diags(scale)`` gives, entry
    for entry, without the COO round trip and the two sparse products).

    ``A`` (n_u, n_u), ``B`` (n_p, n_u) and ``BT`` = ``B^T`` (n_u, n_p) CSR matrices;
    ``compressibility`` ``c`` (n_p,) or None (incompressible: no pressure block);
    ``scale`` (n_u + n_p,) the diagonal of ``S``. Rows keep the column order of the
    blocks (sorted when theirs are)."""
    n_u, n_p = A.shape[0], B.shape[0]
    c = np.zeros(0) if compressibility is None else np.asarray(compressibility, dtype=float)
    nnz = A.nnz + BT.nnz + B.nnz + c.size
    index = np.int32 if max(nnz, n_u + n_p) < np.iinfo(np.int32).max else np.int64
    indptr = np.empty(n_u + n_p + 1, dtype=index)
    indices = np.empty(nnz, dtype=index)
    data = np.empty(nnz)
    blocks = [(m.indptr, m.indices, np.asarray(m.data, dtype=float)) for m in (A, BT, B)]
    _saddle_point(*blocks, c, np.asarray(scale, dtype=float), indptr, indices, data)
    return sp.csr_matrix((data, indices, indptr), shape=(n_u + n_p, n_u + n_p))
