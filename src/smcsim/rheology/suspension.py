"""Fiber suspension rheology: the fourth order viscosity tensor V with ``sigma' = V : D'``.

One builder, :func:`viscosity_tensor`, serves every solver (thesis 2.34 - 2.63, 4.8,
4.9; physics.md section 2)::

    V = 2 eta P2                                   matrix (2.35)
      + eta2 P2:A4:P2                              long-range fiber-matrix (2.39)
      + 2 ns eta P2:Q(A):P2                        shear-number term (4.8; Tucker's Ns)
      + 4 kD rp^2 eta f^2 / (3 pi^2) P2:B4:P2      short-range fiber-fiber (2.59, 4.9)

with ``Q(A) : D = A.D + D.A``. Acting on deviators, ``P2:(A4 - 1/3 I(x)A):D' =
P2:A4:D'`` (``I(x)A : D'`` is spherical), so the projected forms are the thesis's terms
and make V minor and major symmetric and positive definite on deviators (every term
but the first is positive semi-definite for admissible A). ``eta2`` comes from a
registered suspension model (:data:`SUSPENSION_MODELS`): Batchelor, Dinh-Armstrong,
Shaqfeh-Fredrickson, Pipes, Tucker. Units: viscosities in Pa s, V in Pa s.

The longitudinal shear viscosity of aligned fibers in the Pipes gap geometry,
:func:`strip_longitudinal_shear` (eta_12; an smcsim lubrication estimate, not the lost
published 2.48/2.49), is a standalone function; the transversely isotropic law (2.46)
does not enter V.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from smcsim._registry import Registry
from smcsim.core import validate
from smcsim.tensors import IDENTITY, P2, deviator

__all__ = [
    "SHAQFEH_FREDRICKSON_C_ALIGNED",
    "SHAQFEH_FREDRICKSON_C_ISOTROPIC",
    "SUSPENSION_MODELS",
    "deviatoric_projection",
    "deviatoric_stress",
    "eta2",
    "interaction_tensors",
    "shaqfeh_fredrickson_limit",
    "strip_longitudinal_shear",
    "trouton_ratio_aligned",
    "viscosity_tensor",
]

SUSPENSION_MODELS: Registry[Callable[..., np.ndarray]] = Registry("suspension model")

#: Shaqfeh & Fredrickson (1990) constant C for aligned and isotropic fibers.
SHAQFEH_FREDRICKSON_C_ALIGNED = 0.1585
SHAQFEH_FREDRICKSON_C_ISOTROPIC = -0.6634


def _positive_denominator(model: str, denominator: np.ndarray, f: np.ndarray) -> np.ndarray:
    if np.any(denominator <= 0.0):
        bad = float(np.asarray(f)[denominator <= 0.0].ravel()[0]) if np.ndim(f) else float(f)
        raise validate.error(
            "volume_fraction",
            bad,
            f"outside the model's range: the {model} denominator is <= 0",
            f"a volume fraction at which the {model} denominator is > 0",
        )
    return denominator


@SUSPENSION_MODELS.register("none")
def no_fibers(volume_fraction, aspect_ratio, viscosity):
    """No fiber-matrix term: ``eta2 = 0``."""
    return np.zeros(
        np.broadcast_shapes(*(np.shape(x) for x in (volume_fraction, aspect_ratio, viscosity)))
    )


@SUSPENSION_MODELS.register("batchelor")
def batchelor(volume_fraction, aspect_ratio, viscosity):
    """Batchelor (1971), aligned semi-dilute: ``eta2 = 4 f rp^2 eta / (3 ln(pi / f))``.
    Identical to :func:`dinh_armstrong` with the aligned spacing ``2h/d = sqrt(pi/f)``
    (``2 / ln sqrt(pi/f) = 4 / ln(pi/f)``)."""
    f = volume_fraction
    return 4.0 * f * aspect_ratio**2 * viscosity / (3.0 * np.log(np.pi / f))


@SUSPENSION_MODELS.register("dinh_armstrong")
def dinh_armstrong(volume_fraction, aspect_ratio, viscosity):
    """Dinh & Armstrong (1984), thesis 2.41: ``eta2 = 2 f rp^2 eta / (3 ln(2h/d))`` with the
    aligned fiber spacing ``2h/d = sqrt(pi / f)``. With this spacing the expression is
    identically Batchelor's (:func:`batchelor`; ``ln sqrt(pi/f) = ln(pi/f) / 2``), so the
    two curves of thesis Fig. 2.5 coincide."""
    f = volume_fraction
    return 2.0 * f * aspect_ratio**2 * viscosity / (3.0 * np.log(np.sqrt(np.pi / f)))


@lru_cache(maxsize=64)
def shaqfeh_fredrickson_limit(C: float) -> float:
    """The fiber fraction ``f*`` at which the Shaqfeh-Fredrickson denominator
    ``ln(1/f) + ln ln(1/f) + C`` of thesis 2.42 reaches 0 (eta2 diverges there and is
    negative beyond).

    With ``x = ln(1/f)`` the denominator ``x + ln x + C`` increases monotonically in x, so
    the root is unique for every real C: ``x* = W(exp(-C))`` (Lambert W), found here with
    ``brentq`` on ``u = ln x`` (``e^u + u + C = 0``, bracket ``[-|C| - 1, 1 + ln(1 + |C|)]``)
    to 1e-15 relative. ``f* = exp(-x*)``: 0.4322 for C = -0.6634 (isotropic), 0.5995
    for C = 0.1585 (aligned).
    """
    C = validate.finite("C", C)
    u = brentq(
        lambda u: np.exp(u) + u + C,
        -abs(C) - 1.0,
        1.0 + np.log1p(abs(C)),
        xtol=1e-15,
        rtol=4.0 * np.finfo(float).eps,
    )
    return float(np.exp(-np.exp(u)))


@SUSPENSION_MODELS.register("shaqfeh_fredrickson")
def shaqfeh_fredrickson(
    volume_fraction, aspect_ratio, viscosity, *, C=SHAQFEH_FREDRICKSON_C_ISOTROPIC
):
    """Shaqfeh & Fredrickson (1990), thesis 2.42:
    ``eta2 = 4 f rp^2 eta / (3 [ln(1/f) + ln ln(1/f) + C])``; C = 0.1585 for aligned
    fibers, -0.6634 for isotropic (3D random) orientation (the default; a case states its
    C in ``suspension_parameters``).

    The law is an expansion for semi-dilute suspensions in powers of ``1 / ln(1/f)``
    (``ln(1/f) >> 1``). Its denominator falls to 0 at ``f* = shaqfeh_fredrickson_limit(C)``
    (0.4322 isotropic, 0.5995 aligned): eta2 grows like ``1 / (f* - f)`` towards f* and is
    negative beyond. That pole is where the truncated expansion breaks down (the
    correction ``ln ln(1/f) + C`` cancels the leading term), not a packing limit, so
    values near f* are an extrapolation: with the isotropic C eta2 is twice the leading
    order ``4 f rp^2 eta / (3 ln(1/f))`` at f = 0.33 and 1.8 times the aligned value at
    f = 0.25. ``volume_fraction >= f*`` raises ``ValueError`` naming f, f* and C.
    """
    f = np.asarray(volume_fraction, dtype=float)
    limit = shaqfeh_fredrickson_limit(C)
    beyond = f >= limit
    if np.any(beyond):
        bad = float(f[beyond].ravel()[0])
        raise validate.error(
            "volume_fraction",
            bad,
            f"at or beyond the limit f* = {limit:.6g} of C = {float(C):.6g} of "
            "shaqfeh_fredrickson, where its denominator reaches 0: eta2 diverges there and "
            "is negative beyond",
            f"< {limit:.6g}, where ln(1/f) + ln ln(1/f) + C > 0; or another C or another "
            "suspension model",
        )
    log_inverse = np.log(1.0 / f)
    denominator = log_inverse + np.log(log_inverse) + C
    return 4.0 * f * aspect_ratio**2 * viscosity / (3.0 * denominator)


_PIPES_PACKING = {"square": np.sqrt(4.0 / np.pi), "hexagonal": np.sqrt(np.sqrt(12.0) / np.pi)}


@SUSPENSION_MODELS.register("pipes")
def pipes(volume_fraction, aspect_ratio, viscosity, *, packing="square"):
    """Pipes et al. (1991), thesis 2.47, aligned fibers at regular packing:
    ``eta_xx = eta f / 2 * a sqrt(f) / (1 - a sqrt(f)) * rp^2`` used as eta2, with
    ``a^2 = 4/pi`` (square) or ``sqrt(12)/pi`` (hexagonal), so ``a sqrt(f) = 1`` at the
    packing limit."""
    a = _PIPES_PACKING[validate.one_of("packing", packing, _PIPES_PACKING)]
    f = np.asarray(volume_fraction, dtype=float)
    spacing = a * np.sqrt(f)
    _positive_denominator("pipes", 1.0 - spacing, f)
    return viscosity * f / 2.0 * spacing / (1.0 - spacing) * aspect_ratio**2


def _pipes_gap_ratio(volume_fraction, packing: str) -> np.ndarray:
    """``xi = a sqrt(f) = d / s`` (fiber diameter over centre spacing) of the regular packing,
    checked: ``volume_fraction`` in ``[0, 1/a^2)`` (1/a^2 = pi/4 square, pi/sqrt(12)
    hexagonal)."""
    a = _PIPES_PACKING[validate.one_of("packing", packing, _PIPES_PACKING)]
    f = validate.in_range(
        "volume_fraction",
        volume_fraction,
        lower=0.0,
        upper=1.0 / a**2,
        upper_closed=False,
    )
    return a * np.sqrt(f)


def _strip_lubrication_factor(xi: np.ndarray) -> np.ndarray:
    """``eta_s / eta = 1 - xi - pi/2 + 2 arctan(sqrt((1 + xi)/(1 - xi))) / sqrt(1 - xi^2)``,
    the closed form of ``(1/s) int_{-s/2}^{s/2} s / (s - c(y)) dy`` with the fiber chord
    ``c(y) = 2 sqrt(R^2 - y^2)`` (|y| < R, else 0) and ``xi = 2R/s``."""
    return (
        1.0
        - xi
        - np.pi / 2.0
        + 2.0 * np.arctan(np.sqrt((1.0 + xi) / (1.0 - xi))) / np.sqrt(1.0 - xi**2)
    )


def strip_longitudinal_shear(volume_fraction, viscosity, *, packing: str = "square"):
    """Longitudinal (axial) shear viscosity ``eta_12`` (Pa s) of aligned fibers: shear along
    the fibers, ``sigma_12 = eta_12 * 2 D_12`` with fibers along 1.

    [smcsim choice] The published forms of thesis 2.48 / 2.49 (Pipes et al., J. Compos.
    Mater. 25 (1991) 1204; Pipes, Coffin, Shuler, Simacek, J. Compos. Mater. 28 (1994)
    343) are lost in the thesis extraction and could not be consulted, so this is not
    claimed to be their formula. It is a lubrication estimate of the same micro-mechanics
    as 2.47: rigid fibers of diameter d at centre spacing ``s = d / (a sqrt(f))`` (packing
    factor a of :func:`pipes`), the matrix in each lateral strip dy of a cell sheared in
    series with the rigid fiber chord ``c(y)``, strips in parallel::

        eta_12 / eta = (1/s) int s / (s - c(y)) dy
                     = 1 - xi - pi/2 + 2 arctan(sqrt((1 + xi)/(1 - xi))) / sqrt(1 - xi^2),

    ``xi = a sqrt(f)``. Limits: ``eta (1 + pi a^2 f / 4)`` as f -> 0 (``eta (1 + f)``
    square, ``eta (1 + sqrt(3)/2 f)`` hexagonal; the strip estimate is below the exact
    dilute ``eta (1 + 2 f)`` of the antiplane problem), and ``pi eta / sqrt(2 (1 - xi))``
    as xi -> 1 (the packing limit, where it diverges). The cell is exact for the square
    array with shear along a lattice axis; for hexagonal packing it keeps the
    nearest-neighbour gap ratio xi and the packing limit but not the staggered rows.

    ``volume_fraction`` f in ``[0, 1/a^2)`` (pi/4 square, pi/sqrt(12) hexagonal),
    ``viscosity`` eta (Pa s) > 0, any broadcastable shapes; ``packing`` "square" or
    "hexagonal". Returns the broadcast shape.
    """
    xi = _pipes_gap_ratio(volume_fraction, packing)
    eta = validate.positive("viscosity", viscosity, "Pa s")
    return eta * _strip_lubrication_factor(xi)


@SUSPENSION_MODELS.register("tucker")
def tucker(volume_fraction, aspect_ratio, viscosity, *, particle_number=0.0):
    """Tucker (1991), thesis 2.43: ``sigma = 2 eta [D + Np A4:D + Ns (A.D + D.A)]``, so
    ``eta2 = 2 eta Np`` (Ns enters :func:`viscosity_tensor` as ``shear_number``)."""
    validate.non_negative("particle_number", particle_number)
    shape = np.broadcast_shapes(np.shape(volume_fraction), np.shape(aspect_ratio))
    return np.broadcast_to(2.0 * np.asarray(viscosity) * particle_number, shape).copy()


def eta2(
    model: str,
    volume_fraction: np.ndarray,
    aspect_ratio: np.ndarray,
    viscosity: np.ndarray,
    **parameters,
) -> np.ndarray:
    """Fiber-matrix viscosity ``eta2`` (Pa s) of a registered suspension model.

    ``volume_fraction`` f in [0, 1) (eta2 = 0 at f = 0), ``aspect_ratio`` rp > 0,
    ``viscosity`` (paste, Pa s) > 0, broadcast together; unknown parameters raise
    ``TypeError``.
    """
    function = SUSPENSION_MODELS[model]
    f = np.asarray(volume_fraction, dtype=float)
    validate.in_range("volume_fraction", f, lower=0.0, upper=1.0, upper_closed=False)
    validate.positive("aspect_ratio", aspect_ratio)
    validate.positive("viscosity", viscosity, "Pa s")
    # every model vanishes as f -> 0; evaluate it where f > 0 only (1e-3 is a placeholder
    # inside every model's range)
    value = function(np.where(f > 0.0, f, 1e-3), aspect_ratio, viscosity, **parameters)
    return np.where(f > 0.0, value, 0.0).astype(float)


def interaction_tensors(A: np.ndarray, A4: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fiber-fiber interaction tensors from A (Ferec et al., J. Rheol. 53, 2009; thesis
    2.62, 2.63 as reconstructed in physics.md):
    ``B2 = 3 pi / 8 (A - A4 : A)`` and ``B4 = B2 (x) B2 / tr(B2)`` (0 where tr B2 = 0).

    ``tr B2 = pi/4 = Phi1`` for isotropic A, ``B2 = 0`` for aligned fibers. Shapes
    ``(..., 3, 3)`` and ``(..., 3, 3, 3, 3)``.
    """
    A = np.asarray(A, dtype=float)
    B2 = 3.0 * np.pi / 8.0 * (A - np.einsum("...ijkl,...kl->...ij", A4, A))
    trace = np.trace(B2, axis1=-2, axis2=-1)
    positive = trace > 1e-14
    scale = np.where(positive, 1.0 / np.where(positive, trace, 1.0), 0.0)
    B4 = np.einsum("...ij,...kl->...ijkl", B2, B2) * scale[..., None, None, None, None]
    return B2, B4


def deviatoric_projection(X: np.ndarray) -> np.ndarray:
    """``P2 : X : P2`` for ``X (..., 3, 3, 3, 3)`` with minor symmetries (closed form)."""
    X = np.asarray(X, dtype=float)
    X_I = np.einsum("...ijkk->...ij", X)
    I_X = np.einsum("...kkij->...ij", X)
    s = np.einsum("...iikk->...", X)
    I = IDENTITY
    return (
        X
        - np.einsum("ij,...kl->...ijkl", I, I_X) / 3.0
        - np.einsum("...ij,kl->...ijkl", X_I, I) / 3.0
        + s[..., None, None, None, None] * np.einsum("ij,kl->ijkl", I, I) / 9.0
    )


def _shear_number_tensor(A: np.ndarray) -> np.ndarray:
    """``Q(A)_ijkl = (A_ik d_jl + A_il d_jk + d_ik A_jl + d_il A_jk) / 2``, so that
    ``Q : D = A.D + D.A`` for symmetric D."""
    I = IDENTITY
    return 0.5 * (
        np.einsum("...ik,jl->...ijkl", A, I)
        + np.einsum("...il,jk->...ijkl", A, I)
        + np.einsum("ik,...jl->...ijkl", I, A)
        + np.einsum("il,...jk->...ijkl", I, A)
    )


def viscosity_tensor(
    A: np.ndarray,
    A4: np.ndarray,
    *,
    viscosity: np.ndarray,
    volume_fraction: np.ndarray = 0.0,
    aspect_ratio: np.ndarray = 1.0,
    suspension: str = "none",
    suspension_parameters: dict | None = None,
    shear_number: float = 0.0,
    interaction_coefficient: float = 0.0,
) -> np.ndarray:
    """Fourth order viscosity tensor V (Pa s), ``sigma' = V : D'`` (module docstring).

    Parameters
    ----------
    A, A4 : orientation tensors ``(..., 3, 3)`` and ``(..., 3, 3, 3, 3)`` (A4 from a closure).
    viscosity : paste viscosity eta (Pa s), scalar or broadcastable to the batch.
    volume_fraction, aspect_ratio : fiber volume fraction f and aspect ratio rp.
    suspension, suspension_parameters : eta2 model (:data:`SUSPENSION_MODELS`) and its
        parameters, e.g. ``{"C": 0.1585}`` for Shaqfeh-Fredrickson.
    shear_number : ns of thesis 4.8 (Tucker's Ns), >= 0.
    interaction_coefficient : kD of thesis 2.59 / 4.9 (5 in the thesis), >= 0.

    Returns
    -------
    V ``(..., 3, 3, 3, 3)`` with minor and major symmetry.
    """
    validate.non_negative("shear_number", shear_number)
    validate.non_negative("interaction_coefficient", interaction_coefficient)
    A = np.asarray(A, dtype=float)
    A4 = np.asarray(A4, dtype=float)
    eta = np.asarray(viscosity, dtype=float)
    batch = np.broadcast_shapes(A.shape[:-2], A4.shape[:-4], eta.shape)
    coefficient_eta2 = eta2(
        suspension, volume_fraction, aspect_ratio, eta, **(suspension_parameters or {})
    )
    expand = (..., None, None, None, None)
    V = np.broadcast_to(2.0 * eta[expand] * P2, (*batch, 3, 3, 3, 3)).copy()
    if np.any(coefficient_eta2 != 0.0):
        V += coefficient_eta2[expand] * deviatoric_projection(A4)
    if shear_number > 0.0:
        V += 2.0 * shear_number * eta[expand] * deviatoric_projection(_shear_number_tensor(A))
    if interaction_coefficient > 0.0:
        f = np.asarray(volume_fraction, dtype=float)
        rp = np.asarray(aspect_ratio, dtype=float)
        scale = 4.0 * interaction_coefficient * rp**2 * eta * f**2 / (3.0 * np.pi**2)
        V += np.asarray(scale)[expand] * deviatoric_projection(interaction_tensors(A, A4)[1])
    return V


def deviatoric_stress(V: np.ndarray, D: np.ndarray) -> np.ndarray:
    """``sigma' = V : D'`` (Pa) for V ``(..., 3, 3, 3, 3)`` and rate of deformation D (1/s)."""
    return np.einsum("...ijkl,...kl->...ij", V, deviator(D))


def trouton_ratio_aligned(
    volume_fraction: np.ndarray, aspect_ratio: float, model: str, **parameters
) -> np.ndarray:
    """Trouton ratio ``(sigma_xx - sigma_yy) / (eta eps_dot)`` of fibers aligned with x in
    uniaxial elongation along x (thesis Fig. 2.5), from :func:`viscosity_tensor`;
    equals ``3 + eta2 / eta``. ``volume_fraction`` any shape."""
    f = np.asarray(volume_fraction, dtype=float)
    A = np.zeros((*f.shape, 3, 3))
    A[..., 0, 0] = 1.0
    A4 = np.einsum("...ij,...kl->...ijkl", A, A)
    V = viscosity_tensor(
        A, A4, viscosity=1.0, volume_fraction=f, aspect_ratio=aspect_ratio, suspension=model,
        suspension_parameters=parameters,
    )  # fmt: skip
    stress = deviatoric_stress(V, np.diag([1.0, -0.5, -0.5]))
    return stress[..., 0, 0] - stress[..., 1, 1]
