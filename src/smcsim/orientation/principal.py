"""Principal values and directions of orientation tensors, for output (glyphs, ellipses).

A second order orientation tensor ``A = <p (x) p>`` (physics.md) is symmetric, so it has
three real eigenvalues (the fractions of fibers along three orthogonal directions, summing
to 1) and orthonormal eigenvectors. The 3D flow solver writes them per cell (VTU glyphs)
and the top-view plots draw the in-plane part as ellipses, as fiber orientation figures
of molding simulations commonly do (semi-axes: the in-plane eigenvalues). The plain
components ``(A11, A22, A33, A23, A13, A12)`` for VTU arrays are
:func:`smcsim.tensors.to_sym6`.

NaN marks a cell or column without SMC: a tensor with a NaN entry gives NaN eigenvalues,
directions, semi-axes and angle, so that a whole grid can be passed at once. Infinite
entries are an error.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from smcsim.core import validate

__all__ = ["SIGN_TIE_TOLERANCE", "orientation_ellipse", "principal_orientation"]

#: Components of a unit eigenvector whose magnitudes differ from the largest by at most
#: this count as equally large when the sign is fixed (see :func:`principal_orientation`).
SIGN_TIE_TOLERANCE = 1e-9


def _tensors(name: str, A: ArrayLike, shapes: tuple[tuple[int, int], ...]) -> NDArray:
    """``A`` as a float64 array of shape ``(..., n, n)`` with ``(n, n)`` in ``shapes``,
    real entries that are finite or NaN (no SMC), else ``ValueError`` naming ``name``."""
    values = np.asarray(A)
    if values.ndim < 2 or tuple(values.shape[-2:]) not in shapes:
        allowed = " or ".join(f"(..., {n}, {m})" for n, m in shapes)
        raise validate.error(f"{name}.shape", values.shape, "wrong shape", allowed)
    if values.dtype.kind not in "iuf":
        raise validate.error(f"{name}.dtype", str(values.dtype), "not real numbers", "floats")
    values = np.asarray(values, dtype=np.float64, order="C")
    infinite = np.isinf(values)
    if infinite.any():
        index = np.unravel_index(int(np.flatnonzero(infinite)[0]), values.shape)
        label = f"{name}[{', '.join(str(int(i)) for i in index)}]"
        raise validate.error(label, float(values[index]), "not finite", "finite, or NaN: no SMC")
    return values


def principal_orientation(A: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eigenvalues and unit eigenvectors of orientation tensors ``A (..., 3, 3)``.

    Only the symmetric part ``(A + A^T) / 2`` is decomposed (``np.linalg.eigh``, batched
    over the leading axes), so ``directions @ diag(eigenvalues) @ directions^T`` rebuilds
    it. Trace 1 and positive semi-definiteness are not required (thickness averages and
    integrated states may drift slightly); check them with
    :func:`smcsim.tensors.check_orientation_tensor` where they matter.

    Sign convention, so that glyphs do not flip between outputs: in each eigenvector the
    component of largest magnitude is positive. Components within
    :data:`SIGN_TIE_TOLERANCE` of the largest magnitude count as ties, and the first of
    them (x before y before z) is made positive; so a direction at exactly 45 degrees
    between x and y is ``(+0.707, +-0.707, 0)`` whatever the round-off. The three
    directions are fixed one by one, so ``det(directions)`` is +1 or -1. Where eigenvalues
    repeat (planar isotropic: 0.5, 0.5, 0) the directions within that eigenspace are
    whichever ``eigh`` returns; they carry no information there.

    Parameters
    ----------
    A : (..., 3, 3) orientation tensors (dimensionless); a tensor with a NaN entry (no
        SMC) gives NaN results.

    Returns
    -------
    eigenvalues : (..., 3) float64, descending (largest first).
    directions : (..., 3, 3) float64; ``directions[..., :, k]`` is the unit eigenvector of
        ``eigenvalues[..., k]``.

    Raises
    ------
    ValueError naming ``A`` if it is not (..., 3, 3), not real, or has an infinite entry.
    """
    values = _tensors("A", A, ((3, 3),))
    batch = values.shape[:-2]
    flat = values.reshape(-1, 3, 3)
    empty = np.isnan(flat).any(axis=(1, 2))
    # eigh of a NaN matrix fails; decompose the isotropic state there and blank it after.
    flat = np.where(empty[:, None, None], np.eye(3) / 3.0, flat)
    eigenvalues, vectors = np.linalg.eigh(0.5 * (flat + np.swapaxes(flat, 1, 2)))
    eigenvalues = eigenvalues[:, ::-1]  # eigh sorts ascending
    vectors = vectors[:, :, ::-1]
    # Sign: per column k, the first component (row) within the tolerance of the largest
    # magnitude is made positive.
    magnitude = np.abs(vectors)
    ties = magnitude >= magnitude.max(axis=1, keepdims=True) - SIGN_TIE_TOLERANCE
    leading = np.argmax(ties, axis=1)  # (n, 3): the first True row of each column
    pivot = np.take_along_axis(vectors, leading[:, None, :], axis=1)  # (n, 1, 3)
    vectors = vectors * np.where(pivot < 0.0, -1.0, 1.0)
    eigenvalues[empty] = np.nan
    vectors[empty] = np.nan
    return eigenvalues.reshape(*batch, 3), vectors.reshape(*batch, 3, 3)


def orientation_ellipse(A: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """In-plane orientation ellipse of ``A``: semi-axes and the angle of the major axis.

    Uses the in-plane part ``[[A_xx, A_xy], [A_xy, A_yy]]`` of ``A (..., 3, 3)`` (or of
    ``A (..., 2, 2)``; ``A_xy`` is the mean of both off-diagonal entries). Its eigenvalues
    in closed form, with ``m = (A_xx + A_yy) / 2`` and
    ``r = sqrt(((A_xx - A_yy) / 2)^2 + A_xy^2)``, are ``m + r`` and ``m - r``, and the
    major eigenvector makes the angle ``theta = atan2(2 A_xy, A_xx - A_yy) / 2`` with x.
    Drawn with these semi-axes, fibers aligned along x give a line of length 1 along x
    (axes (1, 0), angle 0), planar isotropic fibers a circle of radius 1/2 (angle 0), and
    fibers along z (no in-plane part) a point.

    Parameters
    ----------
    A : (..., 3, 3) or (..., 2, 2) orientation tensors (dimensionless); NaN entries (no
        SMC) give NaN results.

    Returns
    -------
    semi_axes : (..., 2) float64, the in-plane eigenvalues, descending (major first).
    angle : (...) float64 in rad, in (-pi/2, pi/2], of the major axis from x towards y
        (0 where the in-plane part is isotropic, as the circle has no major axis).

    Raises
    ------
    ValueError naming ``A`` if it is not (..., 3, 3) or (..., 2, 2), not real, or has an
    infinite entry.
    """
    values = _tensors("A", A, ((3, 3), (2, 2)))
    a_xx, a_yy = values[..., 0, 0], values[..., 1, 1]
    a_xy = 0.5 * (values[..., 0, 1] + values[..., 1, 0])
    mean = 0.5 * (a_xx + a_yy)
    half_difference = 0.5 * (a_xx - a_yy)
    radius = np.hypot(half_difference, a_xy)
    semi_axes = np.stack([mean + radius, mean - radius], axis=-1)
    angle = 0.5 * np.arctan2(2.0 * a_xy, 2.0 * half_difference)
    return semi_axes, angle
