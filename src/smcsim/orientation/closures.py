"""Closure approximations ``A4 = closure(A)`` for the fourth order orientation tensor.

Every closure maps second order orientation tensors ``A (..., 3, 3)`` (dimensionless)
to ``A4 (..., 3, 3, 3, 3)``. Get one by name with :func:`closure`; the registry holds
``linear, quadratic, hybrid, ibof, orf, orw, orw3``. The kernels are numba-compiled and
parallel over the flattened batch.

References
----------
* Advani & Tucker (1987), J. Rheol. 31:751 (linear, quadratic, hybrid; thesis 2.31, 2.32).
* Chung & Kwon (2002), J. Rheol. 46:169 (IBOF, the closure the thesis uses).
* Cintra & Tucker (1995), J. Rheol. 39:1095 (ORF); Chung & Kwon (2001),
  Polym. Compos. 22:636 (ORW, ORW3).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
from numba import njit, prange

from smcsim._parallel import batch_threads
from smcsim._registry import Registry
from smcsim.core import validate

__all__ = ["CLOSURES", "closure", "closure_names"]

ClosureFunction = Callable[[np.ndarray], np.ndarray]
CLOSURES: Registry[ClosureFunction] = Registry("closure")

# The 15 index multisets i <= j <= k <= l of a fully symmetric 4th order tensor and, for
# each of the 81 components, the multiset it belongs to.
_UNIQUE = np.array(
    sorted({tuple(sorted(c)) for c in itertools.product(range(3), repeat=4)}), dtype=np.int64
)
_SCATTER = np.array(
    [
        int(np.flatnonzero((_UNIQUE == np.array(sorted(c))).all(axis=1))[0])
        for c in itertools.product(range(3), repeat=4)
    ],
    dtype=np.int64,
)
# Flat position of each unique multiset (its sorted member) among the 81 components, and
# for each of the 81 components the position of its multiset's unique value: the
# closed-form kernels write the 15 unique values there and copy them to the rest.
_UNIQUE_FIRST = np.array(
    [int(np.ravel_multi_index(tuple(u), (3, 3, 3, 3))) for u in _UNIQUE], dtype=np.int64
)
_FIRST = _UNIQUE_FIRST[_SCATTER]

# IBOF coefficients of beta3, beta4, beta6 (Chung & Kwon 2002, Table I), monomials
# [1, II, II^2, III, III^2, II III, II^2 III, II III^2, II^3, III^3, II^3 III, II^2 III^2,
#  II III^3, II^4, III^4, II^4 III, II^3 III^2, II^2 III^3, II III^4, II^5, III^5].
_IBOF_C = np.array(
    [
        [
            0.24940908165786e2, -0.435101153160329e3, 0.372389335663877e4,
            0.703443657916476e4, 0.823995187366106e6, -0.133931929894245e6,
            0.880683515327916e6, -0.991630690741981e7, -0.159392396237307e5,
            0.800970026849796e7, -0.237010458689252e7, 0.379010599355267e8,
            -0.337010820273821e8, 0.322219416256417e5, -0.257258805870567e9,
            0.214419090344474e7, -0.449275591851490e8, -0.213133920223355e8,
            0.157076702372204e10, -0.232153488525298e5, -0.395769398304473e10,
        ],
        [
            -0.497217790110754e0, 0.234980797511405e2, -0.391044251397838e3,
            0.153965820593506e3, 0.152772950743819e6, -0.213755248785646e4,
            -0.400138947092812e4, -0.185949305922308e7, 0.296004865275814e4,
            0.247717810054366e7, 0.101013983339062e6, 0.732341494213578e7,
            -0.147919027644202e8, -0.104092072189767e5, -0.635149929624336e8,
            -0.247435106210237e6, -0.902980378929272e7, 0.724969796807399e7,
            0.487093452892595e9, 0.138088690964946e5, -0.160162178614234e10,
        ],
        [
            0.234146291570999e2, -0.412048043372534e3, 0.319553200392089e4,
            0.573259594331015e4, -0.485212803064813e5, -0.605006113515592e5,
            -0.477173740017567e5, 0.599066486689836e7, -0.110656935176569e5,
            -0.460543580680696e8, 0.203042960322874e7, -0.556606156734835e8,
            0.567424911007837e9, 0.128967058686204e5, -0.152752854956514e10,
            -0.499321746092534e7, 0.132124828143333e9, -0.162359994620983e10,
            0.792526849882218e10, 0.466767581292985e4, -0.128050778279459e11,
        ],
    ]
)  # fmt: skip

# Orthotropic fitted closures: principal values A1111, A2222, A3333 as polynomials of the
# two largest eigenvalues (l1, l2): basis [1, l1, l1^2, l2, l2^2, l1 l2] (ORF, ORW) and
# additionally [l1^2 l2, l1 l2^2, l1^3, l2^3] (ORW3).
_ORF_C = np.array(
    [
        [0.060964, 0.371243, 0.555301, -0.369160, 0.318266, 0.371218],
        [0.124711, -0.389402, 0.258844, 0.086169, 0.796080, 0.544992],
        [1.228982, -2.054116, 0.821548, -2.260574, 1.053907, 1.819756],
    ]
)
_ORW_C = np.array(
    [
        [0.070055, 0.339376, 0.590331, -0.396796, 0.333693, 0.411944],
        [0.115177, -0.368267, 0.252880, 0.094820, 0.800181, 0.535224],
        [1.249811, -2.148297, 0.898521, -2.290157, 1.044147, 1.934914],
    ]
)
_ORW3_C = np.array(
    [
        [
            -0.1480648093, 0.8084618453, 0.3722003446, 0.7765597096, -1.3431772379,
            -1.7366749542, 0.8895946393, 1.7367571741, -0.0324756095, 0.6631716575,
        ],
        [
            -0.2106349673, 0.9092350296, -1.2840654776, 1.1104441966, 0.1260059291,
            -2.5375632310, 1.9988098293, 1.4863151577, 0.5856304774, -0.0756740034,
        ],
        [
            0.4868019601, 0.5776328438, -2.2462007509, 0.4605743789, -1.9088154281,
            -4.8900459209, 4.0544348937, 3.8542602127, 1.1817992322, 0.9512305286,
        ],
    ]
)  # fmt: skip


@njit(cache=True, inline="always")
def _symmetric_point(a, b00, b01, b02, b11, b12, b22, row):
    """Write ``S[sum_(x,y) B_xy X (x) Y]`` over ``X, Y in (I, A, A.A)`` into ``row (81,)``.

    ``B`` is the symmetric 3x3 coefficient matrix of the basis ``w = (I, A, A.A)``, e.g.
    IBOF: ``B = [[b1, b2/2, b4/2], [b2/2, b3, b5/2], [b4/2, b5/2, b6]]``. For symmetric
    tensors ``S(X (x) Y)_ijkl`` is the mean over the three pairings ``(ij|kl), (ik|jl),
    (il|jk)`` of ``(X_p Y_q + X_q Y_p)/2``, so every unique component is the mean of three
    ``f_pq = w_p^T B w_q`` (Voigt indices p, q). This is the closed-form symmetrisation:
    the 15 unique components are computed, then copied to the other 66 positions.
    """
    a0, a1, a2, a3, a4, a5 = a[0, 0], a[1, 1], a[2, 2], a[1, 2], a[0, 2], a[0, 1]
    s0 = a0 * a0 + a5 * a5 + a4 * a4
    s1 = a5 * a5 + a1 * a1 + a3 * a3
    s2 = a4 * a4 + a3 * a3 + a2 * a2
    s3 = a5 * a4 + a1 * a3 + a3 * a2
    s4 = a0 * a4 + a5 * a3 + a4 * a2
    s5 = a0 * a5 + a5 * a1 + a4 * a3
    z0_0 = b00 + b01 * a0 + b02 * s0
    z1_0 = b01 + b11 * a0 + b12 * s0
    z2_0 = b02 + b12 * a0 + b22 * s0
    z0_1 = b00 + b01 * a1 + b02 * s1
    z1_1 = b01 + b11 * a1 + b12 * s1
    z2_1 = b02 + b12 * a1 + b22 * s1
    z0_2 = b00 + b01 * a2 + b02 * s2
    z1_2 = b01 + b11 * a2 + b12 * s2
    z2_2 = b02 + b12 * a2 + b22 * s2
    z0_3 = b01 * a3 + b02 * s3
    z1_3 = b11 * a3 + b12 * s3
    z2_3 = b12 * a3 + b22 * s3
    z0_4 = b01 * a4 + b02 * s4
    z1_4 = b11 * a4 + b12 * s4
    z2_4 = b12 * a4 + b22 * s4
    z0_5 = b01 * a5 + b02 * s5
    z1_5 = b11 * a5 + b12 * s5
    z2_5 = b12 * a5 + b22 * s5
    f00 = a0 * z1_0 + s0 * z2_0 + z0_0
    f01 = a0 * z1_1 + s0 * z2_1 + z0_1
    f02 = a0 * z1_2 + s0 * z2_2 + z0_2
    f03 = a0 * z1_3 + s0 * z2_3 + z0_3
    f04 = a0 * z1_4 + s0 * z2_4 + z0_4
    f05 = a0 * z1_5 + s0 * z2_5 + z0_5
    f11 = a1 * z1_1 + s1 * z2_1 + z0_1
    f12 = a1 * z1_2 + s1 * z2_2 + z0_2
    f13 = a1 * z1_3 + s1 * z2_3 + z0_3
    f14 = a1 * z1_4 + s1 * z2_4 + z0_4
    f15 = a1 * z1_5 + s1 * z2_5 + z0_5
    f22 = a2 * z1_2 + s2 * z2_2 + z0_2
    f23 = a2 * z1_3 + s2 * z2_3 + z0_3
    f24 = a2 * z1_4 + s2 * z2_4 + z0_4
    f25 = a2 * z1_5 + s2 * z2_5 + z0_5
    f33 = a3 * z1_3 + s3 * z2_3
    f34 = a3 * z1_4 + s3 * z2_4
    f35 = a3 * z1_5 + s3 * z2_5
    f44 = a4 * z1_4 + s4 * z2_4
    f45 = a4 * z1_5 + s4 * z2_5
    f55 = a5 * z1_5 + s5 * z2_5
    row[0] = (f00 + f00 + f00) / 3.0
    row[1] = (f05 + f05 + f05) / 3.0
    row[2] = (f04 + f04 + f04) / 3.0
    row[4] = (f01 + f55 + f55) / 3.0
    row[5] = (f03 + f45 + f45) / 3.0
    row[8] = (f02 + f44 + f44) / 3.0
    row[13] = (f15 + f15 + f15) / 3.0
    row[14] = (f35 + f35 + f14) / 3.0
    row[17] = (f25 + f34 + f34) / 3.0
    row[26] = (f24 + f24 + f24) / 3.0
    row[40] = (f11 + f11 + f11) / 3.0
    row[41] = (f13 + f13 + f13) / 3.0
    row[44] = (f12 + f33 + f33) / 3.0
    row[53] = (f23 + f23 + f23) / 3.0
    row[80] = (f22 + f22 + f22) / 3.0
    for c in range(81):
        row[c] = row[_FIRST[c]]


@njit(cache=True, inline="always")
def _det3(a):
    return (
        a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
        - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
        + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
    )


@njit(parallel=True, cache=True)
def _linear_kernel(A, out):
    """Linear closure (thesis 2.32): ``A4 = -3/35 S(I (x) I) + 6/7 S(I (x) A)``."""
    for n in prange(A.shape[0]):
        _symmetric_point(A[n], -3.0 / 35.0, 3.0 / 7.0, 0.0, 0.0, 0.0, 0.0, out[n])


@njit(parallel=True, cache=True)
def _quadratic_kernel(A, out):
    """Quadratic closure (thesis 2.31): ``A4_ijkl = A_ij A_kl`` (not symmetrised)."""
    for n in prange(A.shape[0]):
        a = A[n]
        c = 0
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    for l in range(3):
                        out[n, c] = a[i, j] * a[k, l]
                        c += 1


@njit(parallel=True, cache=True)
def _hybrid_kernel(A, out):
    """Hybrid closure: ``(1 - f) linear + f quadratic`` with ``f = 1 - 27 det A``."""
    for n in prange(A.shape[0]):
        a = A[n]
        f = 1.0 - 27.0 * _det3(a)
        row = out[n]
        _symmetric_point(a, -3.0 / 35.0, 3.0 / 7.0, 0.0, 0.0, 0.0, 0.0, row)
        c = 0
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    for l in range(3):
                        row[c] = (1.0 - f) * row[c] + f * a[i, j] * a[k, l]
                        c += 1


@njit(cache=True, inline="always")
def _ibof_betas(II, III, coeffs):
    """beta1..beta6 of the IBOF closure (Chung & Kwon 2002, eqs. 33, 39 - 41)."""
    II2 = II * II
    III2 = III * III
    mono = (
        1.0, II, II2, III, III2, II * III, II2 * III, II * III2, II2 * II, III2 * III,
        II2 * II * III, II2 * III2, II * III2 * III, II2 * II2, III2 * III2, II2 * II2 * III,
        II2 * II * III2, II2 * III2 * III, II * III2 * III2, II2 * II2 * II, III2 * III2 * III,
    )  # fmt: skip
    b3 = 0.0
    b4 = 0.0
    b6 = 0.0
    for q in range(21):
        b3 += coeffs[0, q] * mono[q]
        b4 += coeffs[1, q] * mono[q]
        b6 += coeffs[2, q] * mono[q]
    b1 = (
        3.0
        / 5.0
        * (
            -1.0 / 7.0
            + b3 / 5.0 * (1.0 / 7.0 + 4.0 / 7.0 * II + 8.0 / 3.0 * III)
            - b4 * (1.0 / 5.0 - 8.0 / 15.0 * II - 14.0 / 15.0 * III)
            - b6
            * (
                1.0 / 35.0
                - 24.0 / 105.0 * III
                - 4.0 / 35.0 * II
                + 16.0 / 15.0 * II * III
                + 8.0 / 35.0 * II * II
            )
        )
    )
    b2 = (
        6.0
        / 7.0
        * (
            1.0
            - b3 / 5.0 * (1.0 + 4.0 * II)
            + 7.0 / 5.0 * b4 * (1.0 / 6.0 - II)
            - b6 * (-1.0 / 5.0 + 2.0 / 3.0 * III + 4.0 / 5.0 * II - 8.0 / 5.0 * II * II)
        )
    )
    b5 = -4.0 / 5.0 * b3 - 7.0 / 5.0 * b4 - 6.0 / 5.0 * b6 * (1.0 - 4.0 / 3.0 * II)
    return b1, b2, b3, b4, b5, b6


@njit(parallel=True, cache=True)
def _ibof_kernel(A, out, coeffs):
    """IBOF: ``A4 = S[b1 II + b2 IA + b3 AA + b4 IA^2 + b5 AA^2 + b6 A^2A^2]``."""
    for n in prange(A.shape[0]):
        a = A[n]
        II = (
            a[0, 0] * a[1, 1]
            + a[1, 1] * a[2, 2]
            + a[0, 0] * a[2, 2]
            - a[0, 1] * a[1, 0]
            - a[1, 2] * a[2, 1]
            - a[0, 2] * a[2, 0]
        )
        b1, b2, b3, b4, b5, b6 = _ibof_betas(II, _det3(a), coeffs)
        _symmetric_point(a, b1, 0.5 * b2, 0.5 * b4, b3, 0.5 * b5, b6, out[n])


@njit(parallel=True, cache=True)
def _orthotropic_kernel(principal, R, out, unique, first):
    """Rotate an orthotropic principal-frame tensor back: ``A4 = R R R R : A4_hat``.

    ``principal (N, 6)``: A1111, A2222, A3333, A2233, A1133, A1122 in the principal frame,
    where the fully symmetric tensor has ``A_mmnn = A_mnmn = A_mnnm``; ``R (N, 3, 3)``
    holds the eigenvectors as columns.
    """
    offdiagonals = np.empty((principal.shape[0], 3, 3))
    for n in prange(principal.shape[0]):
        r = R[n]
        p = principal[n]
        offdiag = offdiagonals[n]
        offdiag[1, 2] = p[3]
        offdiag[2, 1] = p[3]
        offdiag[0, 2] = p[4]
        offdiag[2, 0] = p[4]
        offdiag[0, 1] = p[5]
        offdiag[1, 0] = p[5]
        row = out[n]
        for m in range(15):
            i, j, k, l = unique[m, 0], unique[m, 1], unique[m, 2], unique[m, 3]
            v = 0.0
            for a in range(3):
                v += p[a] * r[i, a] * r[j, a] * r[k, a] * r[l, a]
                for b in range(3):
                    if b != a:
                        v += offdiag[a, b] * (
                            r[i, a] * r[j, a] * r[k, b] * r[l, b]
                            + r[i, a] * r[j, b] * r[k, a] * r[l, b]
                            + r[i, a] * r[j, b] * r[k, b] * r[l, a]
                        )
            row[first[m]] = v
        for c in range(81):
            row[c] = row[_FIRST[c]]


def _flatten(A: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    A = validate.array_shape("A", np.asarray(A, dtype=float), (..., 3, 3))
    return np.ascontiguousarray(A.reshape(-1, 3, 3)), A.shape[:-2]


# numpy advises the kernel to back large arrays with transparent huge pages. When the
# parallel kernels then first-touch a new output from several threads, the page faults
# may wait on kernel memory compaction, which makes the first touch several times slower
# (docs/benchmarks.md, thread policy). New closure outputs are therefore allocated
# without the advice (numpy's switch is private; without it, the
# allocation is plain np.empty).
_SET_HUGEPAGE = getattr(
    getattr(getattr(np, "_core", None), "multiarray", None), "_set_madvise_hugepage", None
)


def _new_array(shape: tuple[int, ...]) -> np.ndarray:
    """``np.empty(shape)`` without numpy's huge-page advice (see above)."""
    if _SET_HUGEPAGE is None:
        return np.empty(shape)
    previous = _SET_HUGEPAGE(False)
    try:
        return np.empty(shape)
    finally:
        _SET_HUGEPAGE(previous)


def _output(out: np.ndarray | None, n: int, batch: tuple[int, ...]) -> np.ndarray:
    """A flat (n, 81) view of ``out`` (validated) or a new array."""
    if out is None:
        return _new_array((n, 81))
    shape = (*batch, 3, 3, 3, 3)
    validate.array_shape("out", out, shape)
    if out.dtype != np.float64:
        raise validate.error("out.dtype", str(out.dtype), "not float64", "float64")
    if not out.flags.c_contiguous:
        raise validate.error(
            "out.flags.c_contiguous", False, "not C-contiguous", "a C-contiguous array"
        )
    return out.reshape(n, 81)


def _apply(kernel, A: np.ndarray, out: np.ndarray | None, *args) -> np.ndarray:
    """Run ``kernel(A (N, 3, 3), out (N, 81), *args)`` on the flattened batch of A."""
    flat, batch = _flatten(A)
    flat_out = _output(out, flat.shape[0], batch)
    with batch_threads(flat.shape[0]):
        kernel(flat, flat_out, *args)
    return flat_out.reshape(*batch, 3, 3, 3, 3)


@CLOSURES.register("linear")
def linear(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Linear closure (Advani & Tucker 1987; thesis 2.32), exact for isotropic states.

    ``A4 = -3/35 S(I (x) I) + 6/7 S(I (x) A)``; ``A (..., 3, 3) -> (..., 3, 3, 3, 3)``.
    """
    return _apply(_linear_kernel, A, out)


@CLOSURES.register("quadratic")
def quadratic(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Quadratic closure (thesis 2.31) ``A4_ijkl = A_ij A_kl``, exact for one direction."""
    return _apply(_quadratic_kernel, A, out)


@CLOSURES.register("hybrid")
def hybrid(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Hybrid closure (Advani & Tucker 1990): ``(1 - f) linear + f quadratic``.

    ``f = 1 - 27 det A`` (0 for isotropic, 1 for unidirectional states).
    """
    return _apply(_hybrid_kernel, A, out)


@CLOSURES.register("ibof")
def ibof(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Invariant-based optimal fitting closure (Chung & Kwon 2002, J. Rheol. 46:169).

    ``A4 = S[b1 I(x)I + b2 I(x)A + b3 A(x)A + b4 I(x)A^2 + b5 A(x)A^2 + b6 A^2(x)A^2]`` with
    ``b3, b4, b6`` fifth order polynomials of ``II = ((tr A)^2 - tr A^2)/2`` and
    ``III = det A`` and ``b1, b2, b5`` from normalisation; S = full symmetrisation.
    """
    return _apply(_ibof_kernel, A, out, _IBOF_C)


def _orthotropic(A: np.ndarray, coeffs: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    """Orthotropic fitted closure: principal values fitted in the eigenvalues of A.

    The eigenvalues are sorted in descending order ``l1 >= l2 >= l3``; the fitted
    polynomials give A1111, A2222, A3333 in the principal frame, normalisation
    (``A4_ijkk = A_ij``) gives the three remaining principal values, and the tensor is
    rotated back with the eigenvectors.
    """
    flat, batch = _flatten(A)
    w, R = np.linalg.eigh(flat)
    w = w[..., ::-1]
    R = np.ascontiguousarray(R[..., ::-1])
    l1, l2, l3 = w[:, 0], w[:, 1], w[:, 2]
    basis = [np.ones_like(l1), l1, l1**2, l2, l2**2, l1 * l2]
    if coeffs.shape[1] == 10:
        basis += [l1 * l1 * l2, l1 * l2 * l2, l1**3, l2**3]
    fitted = np.stack(basis, axis=-1) @ coeffs.T
    principal = np.empty((flat.shape[0], 6))
    principal[:, :3] = fitted
    principal[:, 3] = 0.5 * (l3 - fitted[:, 2] - l1 + fitted[:, 0] + l2 - fitted[:, 1])
    principal[:, 4] = 0.5 * (-fitted[:, 0] + fitted[:, 1] - fitted[:, 2] + l1 - l2 + l3)
    principal[:, 5] = 0.5 * (-fitted[:, 0] - fitted[:, 1] + fitted[:, 2] + l1 + l2 - l3)
    flat_out = _output(out, flat.shape[0], batch)
    with batch_threads(flat.shape[0]):
        _orthotropic_kernel(principal, R, flat_out, _UNIQUE, _UNIQUE_FIRST)
    return flat_out.reshape(*batch, 3, 3, 3, 3)


@CLOSURES.register("orf")
def orf(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Orthotropic fitted closure ORF (Cintra & Tucker 1995, J. Rheol. 39:1095)."""
    return _orthotropic(A, _ORF_C, out)


@CLOSURES.register("orw")
def orw(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Orthotropic closure ORW, fitted for a wider range of flows (Chung & Kwon 2001)."""
    return _orthotropic(A, _ORW_C, out)


@CLOSURES.register("orw3")
def orw3(A: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Orthotropic closure ORW3 with cubic fitting polynomials (Chung & Kwon 2001)."""
    return _orthotropic(A, _ORW3_C, out)


def closure(name: str) -> ClosureFunction:
    """The closure registered as ``name``: a function ``A (..., 3, 3) -> A4 (..., 3, 3, 3, 3)``.

    Every registered closure also takes ``out=``, a C-contiguous float64 array of the
    result's shape to write into (saves the allocation in loops).

    Names: ``linear, quadratic, hybrid, ibof, orf, orw, orw3``. Unknown names raise
    ``ValueError`` listing the allowed ones.
    """
    return CLOSURES[name]


def closure_names() -> tuple[str, ...]:
    """Names of all registered closures."""
    return CLOSURES.names()
