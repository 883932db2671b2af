"""Batched tensor algebra for orientation and stress tensors.

All functions take arrays with the tensor indices last and arbitrary leading batch
dimensions: second order tensors are ``(..., 3, 3)``, fourth order ``(..., 3, 3, 3, 3)``.

Conventions
-----------
* Voigt / Mandel index order is ``11, 22, 33, 23, 13, 12``.
* The symmetric 6-component form (:func:`to_sym6`) stores the plain components in that
  order; Mandel form scales the shear components by ``sqrt(2)`` so that the Euclidean
  inner product of two Mandel vectors equals the double contraction ``A : B``.
"""

from __future__ import annotations

import itertools

import numpy as np

from smcsim.core import validate

__all__ = [
    "IDENTITY",
    "P1",
    "P2",
    "VOIGT_PAIRS",
    "check_orientation_tensor",
    "deviator",
    "dyad",
    "from_mandel",
    "from_mandel4",
    "from_sym6",
    "from_voigt",
    "identity4_sym",
    "outer",
    "shear_rate",
    "strain_rate_and_spin",
    "sym_outer",
    "symmetrize4",
    "symmetrize4_reference",
    "to_mandel",
    "to_mandel4",
    "to_sym6",
    "to_voigt",
]

IDENTITY = np.eye(3)
VOIGT_PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
_VI = np.array([p[0] for p in VOIGT_PAIRS])
_VJ = np.array([p[1] for p in VOIGT_PAIRS])
#: Position in the 6-component form of each of the 9 components, row by row.
_SYM6_GATHER = np.array([0, 5, 4, 5, 1, 3, 4, 3, 2])
_MANDEL_WEIGHT = np.array([1.0, 1.0, 1.0, np.sqrt(2.0), np.sqrt(2.0), np.sqrt(2.0)])


def dyad(a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """Dyadic product of vectors ``a (..., 3)`` and ``b (..., 3)``: ``(a (x) b)_ij = a_i b_j``.

    With ``b`` omitted returns ``a (x) a``. Shape ``(..., 3, 3)``.
    """
    a = np.asarray(a, dtype=float)
    b = a if b is None else np.asarray(b, dtype=float)
    return a[..., :, None] * b[..., None, :]


def outer(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Outer product ``(A (x) B)_ijkl = A_ij B_kl`` of second order tensors (..., 3, 3, 3, 3)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    return A[..., :, :, None, None] * B[..., None, None, :, :]


def sym_outer(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Full symmetrisation of ``A (x) B`` for symmetric ``A, B (..., 3, 3)`` in closed form.

    ``S(A (x) B)_ijkl = (A_ij B_kl + A_ik B_jl + A_il B_jk
    + A_kl B_ij + A_jl B_ik + A_jk B_il) / 6``,
    which equals the mean over all 24 index permutations when A and B are symmetric.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    ij_kl = A[..., :, :, None, None] * B[..., None, None, :, :]
    ik_jl = A[..., :, None, :, None] * B[..., None, :, None, :]
    il_jk = A[..., :, None, None, :] * B[..., None, :, :, None]
    return (
        ij_kl
        + ik_jl
        + il_jk
        + np.swapaxes(np.swapaxes(ij_kl, -4, -2), -3, -1)
        + np.swapaxes(np.swapaxes(ik_jl, -4, -3), -2, -1)
        + np.swapaxes(np.swapaxes(il_jk, -4, -3), -2, -1)
    ) / 6.0


def _build_symmetrisation_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index tables of the closed-form full symmetrisation.

    A fully symmetric fourth order tensor in 3D has 15 independent components, one per
    multiset ``{i, j, k, l}``. The symmetric part of T at a multiset is the mean of T over
    the distinct orderings of that multiset (1, 4, 6 or 12 of them). Returns the flat
    source indices padded to 12 per multiset, the count of distinct orderings per multiset,
    and for each of the 81 components the multiset it belongs to.
    """
    multisets = sorted({tuple(sorted(c)) for c in itertools.product(range(3), repeat=4)})
    sources = np.zeros((len(multisets), 12), dtype=np.intp)
    counts = np.zeros(len(multisets))
    position = {}
    for m, ms in enumerate(multisets):
        orderings = sorted(set(itertools.permutations(ms)))
        flat = [np.ravel_multi_index(o, (3, 3, 3, 3)) for o in orderings]
        sources[m, : len(flat)] = flat
        sources[m, len(flat) :] = flat[0]
        counts[m] = len(flat)
        position[ms] = m
    scatter = np.array(
        [position[tuple(sorted(c))] for c in itertools.product(range(3), repeat=4)], dtype=np.intp
    )
    return sources, counts, scatter


_SYM_SOURCES, _SYM_COUNTS, _SYM_SCATTER = _build_symmetrisation_tables()
_SYM_MASK = np.arange(12)[None, :] < _SYM_COUNTS[:, None]


def symmetrize4(T: np.ndarray) -> np.ndarray:
    """Full symmetrisation ``S(T)_ijkl = 1/24 sum_perm T_perm(ijkl)`` of ``T (..., 3, 3, 3, 3)``.

    Closed form over the 15 independent components (no loop over the 24 permutations):
    the value at a multiset of indices is the mean of T over that multiset's distinct
    orderings, which equals the permutation mean because every distinct ordering appears
    equally often among the 24 permutations.
    """
    T = np.asarray(T, dtype=float)
    flat = T.reshape(*T.shape[:-4], 81)
    gathered = flat[..., _SYM_SOURCES] * _SYM_MASK
    unique = gathered.sum(axis=-1) / _SYM_COUNTS
    return unique[..., _SYM_SCATTER].reshape(T.shape)


def symmetrize4_reference(T: np.ndarray) -> np.ndarray:
    """Slow reference: mean of T over all 24 permutations of its four indices (tests only)."""
    T = np.asarray(T, dtype=float)
    n = T.ndim
    axes = list(range(n - 4))
    total = np.zeros_like(T)
    for perm in itertools.permutations(range(n - 4, n)):
        total += np.transpose(T, axes + list(perm))
    return total / 24.0


def identity4_sym() -> np.ndarray:
    """Symmetric fourth order identity ``I^S_ijkl = (d_ik d_jl + d_il d_jk) / 2`` (3, 3, 3, 3)."""
    d = IDENTITY
    return 0.5 * (np.einsum("ik,jl->ijkl", d, d) + np.einsum("il,jk->ijkl", d, d))


#: Spherical projector ``P1 = I (x) I / 3``: ``P1 : X = tr(X)/3 I``.
P1 = np.einsum("ij,kl->ijkl", IDENTITY, IDENTITY) / 3.0
#: Deviatoric projector on symmetric tensors ``P2 = I^S - P1``: ``P2 : X = X' (sym)``.
P2 = identity4_sym() - P1
P1.setflags(write=False)
P2.setflags(write=False)


def deviator(X: np.ndarray) -> np.ndarray:
    """Deviatoric part ``X - tr(X)/3 I`` of ``X (..., 3, 3)``."""
    X = np.asarray(X, dtype=float)
    return X - np.trace(X, axis1=-2, axis2=-1)[..., None, None] * IDENTITY / 3.0


def strain_rate_and_spin(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rate of deformation ``D = (L + L^T)/2`` and spin ``W = (L - L^T)/2`` (thesis 2.9, 2.10).

    ``L (..., 3, 3)`` is the velocity gradient ``L_ij = dv_i/dx_j`` in 1/s.
    """
    L = np.asarray(L, dtype=float)
    Lt = np.swapaxes(L, -1, -2)
    return 0.5 * (L + Lt), 0.5 * (L - Lt)


def shear_rate(D: np.ndarray) -> np.ndarray:
    """Scalar shear rate ``gamma_dot = sqrt(2 D' : D')`` in 1/s (thesis 2.12), shape ``(...)``."""
    Dd = deviator(D)
    return np.sqrt(2.0 * np.einsum("...ij,...ij->...", Dd, Dd))


def to_sym6(A: np.ndarray) -> np.ndarray:
    """Plain components ``(A11, A22, A33, A23, A13, A12)`` of symmetric ``A (..., 3, 3)``."""
    A = np.asarray(A, dtype=float)
    return A[..., _VI, _VJ]


def from_sym6(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_sym6`: ``(..., 6) -> (..., 3, 3)`` symmetric."""
    v = validate.array_shape("v", np.asarray(v, dtype=float), (..., 6))
    return v[..., _SYM6_GATHER].reshape(*v.shape[:-1], 3, 3)


def to_voigt(A: np.ndarray, kind: str = "stress") -> np.ndarray:
    """Voigt vector of symmetric ``A (..., 3, 3)``.

    ``kind="stress"``: plain components; ``kind="strain"``: shear components doubled
    (engineering shear strains), so that ``stress_voigt . strain_voigt = sigma : eps``.
    """
    validate.one_of("kind", kind, ("stress", "strain"))
    v = to_sym6(A)
    if kind == "stress":
        return v
    return v * np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])


def from_voigt(v: np.ndarray, kind: str = "stress") -> np.ndarray:
    """Inverse of :func:`to_voigt`."""
    validate.one_of("kind", kind, ("stress", "strain"))
    v = np.asarray(v, dtype=float)
    if kind == "strain":
        v = v / np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    return from_sym6(v)


def to_mandel(A: np.ndarray) -> np.ndarray:
    """Mandel vector ``(A11, A22, A33, sqrt2 A23, sqrt2 A13, sqrt2 A12)``, ``(..., 6)``."""
    return to_sym6(A) * _MANDEL_WEIGHT


def from_mandel(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_mandel`."""
    return from_sym6(np.asarray(v, dtype=float) / _MANDEL_WEIGHT)


def to_mandel4(C: np.ndarray) -> np.ndarray:
    """Mandel matrix ``(..., 6, 6)`` of a fourth order tensor with minor symmetries.

    ``M_IJ = w_I w_J C_(ij)(kl)`` with ``w = (1, 1, 1, sqrt2, sqrt2, sqrt2)``, so that
    ``to_mandel(C : X) = to_mandel4(C) @ to_mandel(X)`` for symmetric X.
    """
    C = np.asarray(C, dtype=float)
    M = C[..., _VI[:, None], _VJ[:, None], _VI[None, :], _VJ[None, :]]
    return M * np.outer(_MANDEL_WEIGHT, _MANDEL_WEIGHT)


def from_mandel4(M: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_mandel4`: a fourth order tensor with both minor symmetries."""
    M = validate.array_shape("M", np.asarray(M, dtype=float), (..., 6, 6))
    plain = M / np.outer(_MANDEL_WEIGHT, _MANDEL_WEIGHT)
    C = np.empty((*M.shape[:-2], 3, 3, 3, 3))
    for I, (i, j) in enumerate(VOIGT_PAIRS):
        for J, (k, l) in enumerate(VOIGT_PAIRS):
            value = plain[..., I, J]
            C[..., i, j, k, l] = value
            C[..., j, i, k, l] = value
            C[..., i, j, l, k] = value
            C[..., j, i, l, k] = value
    return C


def check_orientation_tensor(
    A: np.ndarray, *, tol: float = 1e-8, name: str = "A", shape: tuple = (..., 3, 3)
) -> np.ndarray:
    """Validate second order orientation tensors ``A (..., 3, 3)`` and return them as float.

    Checks the shape (``shape``, as in :func:`smcsim.core.validate.array_shape`; ``(3, 3)``
    for a single tensor), finiteness, symmetry ``|A - A^T| <= tol``, trace
    ``|tr A - 1| <= tol`` and positive semi-definiteness (smallest eigenvalue ``>= -tol``).
    Raises ``ValueError`` naming the first failing tensor (``name[index]`` in a batch),
    its value and the allowed range, in the style of :mod:`smcsim.core.validate`.
    """
    A = validate.array_shape(name, np.asarray(A, dtype=float), shape)
    if A.ndim < 2 or A.shape[-2:] != (3, 3):
        raise validate.error(f"{name}.shape", A.shape, "wrong shape", "(..., 3, 3)")
    flat = A.reshape(-1, 3, 3)

    def label(index: int) -> str:
        where = ", ".join(str(int(i)) for i in np.unravel_index(index, A.shape[:-2]))
        return name if A.ndim == 2 else f"{name}[{where}]"

    finite = np.isfinite(flat).all(axis=(1, 2))
    if not finite.all():
        bad = int(np.argmin(finite))
        raise validate.error(label(bad), flat[bad], "not finite", "finite entries")
    asymmetry = np.abs(flat - np.swapaxes(flat, 1, 2)).max(axis=(1, 2))
    if np.any(asymmetry > tol):
        bad = int(np.argmax(asymmetry))
        raise validate.error(
            f"max |{label(bad)} - {label(bad)}^T|",
            float(asymmetry[bad]),
            "not symmetric",
            f"<= {tol:g}",
        )
    trace = np.trace(flat, axis1=1, axis2=2)
    if np.any(np.abs(trace - 1.0) > tol):
        bad = int(np.argmax(np.abs(trace - 1.0)))
        raise validate.error(
            f"trace of {label(bad)}", float(trace[bad]), "not 1", f"1 within {tol:g}"
        )
    smallest = np.linalg.eigvalsh(0.5 * (flat + np.swapaxes(flat, 1, 2)))[:, 0]
    if np.any(smallest < -tol):
        bad = int(np.argmin(smallest))
        raise validate.error(
            f"smallest eigenvalue of {label(bad)}",
            float(smallest[bad]),
            "negative: not positive semi-definite",
            f">= {-tol:g}",
        )
    return A
