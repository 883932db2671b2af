"""Fiber orientation evolution models: the material rate ``dA/dt`` of a material point.

Every model is a sum of named terms, the Jeffery term first (thesis 2.29)::

    jeffery(A, A4, D, W) = W.A - A.W + xi (D.A + A.D - 2 A4:D)

and reduces to Jeffery when its interaction parameters take their default values. Use
:func:`rate` with a registered name; :data:`MODELS` lists them with their parameters.
Shapes: ``A (N, 3, 3)``, ``A4 (N, 3, 3, 3, 3)``, ``L (N, 3, 3)`` in 1/s; rates in 1/s.
``gamma_dot = sqrt(2 D:D)`` as in the literature models (thesis 2.12 with D' = D for
incompressible flow; the models use D itself).

References
----------
Jeffery (1922); Folgar & Tucker (1984); Wang, O'Gara & Tucker (2008, RSC); Phelps &
Tucker (2009, ARD-RSC); Tseng, Chang & Hsu (2016, iARD; 2018, pARD); Bakharev et al.
(2018, MRD); Latz, Strautins & Niedziela (2010, Maier-Saupe).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numba import njit, prange

from smcsim._parallel import batch_threads
from smcsim._registry import Registry
from smcsim.core import validate
from smcsim.orientation.closures import closure as get_closure

__all__ = ["MODELS", "OrientationModel", "model_names", "rate"]


@dataclass(frozen=True)
class OrientationModel:
    """A registered orientation model: its parameters (defaults = Jeffery limit) and kernel.

    ``bounds`` maps a parameter name to its allowed closed interval ``(low, high)``.
    ``evaluate(A, A4, L, xi, **parameters)`` works on flattened batches.
    """

    name: str
    evaluate: Callable[..., np.ndarray]
    defaults: Mapping[str, float] = field(default_factory=dict)
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    reference: str = ""

    def resolve(self, parameters: Mapping[str, float]) -> dict[str, float]:
        """Defaults updated by ``parameters``; unknown names raise ``TypeError``, bad values
        ``ValueError`` naming the parameter, the value and the allowed range."""
        unknown = sorted(set(parameters) - set(self.defaults))
        if unknown:
            allowed = ", ".join(self.defaults) or "none"
            raise TypeError(
                f"orientation model {self.name!r} got unexpected parameter(s) "
                f"{', '.join(unknown)}; allowed: {allowed}"
            )
        values = {**self.defaults, **{k: float(v) for k, v in parameters.items()}}
        for key, value in values.items():
            low, high = self.bounds.get(key, (-np.inf, np.inf))
            if not (np.isfinite(value) and low <= value <= high):
                raise ValueError(
                    f"orientation model {self.name!r}: parameter {key} = {value!r} is outside "
                    f"the allowed range [{low}, {high}]"
                )
        return values


MODELS: Registry[OrientationModel] = Registry("orientation model")


def register_model(
    name: str,
    *,
    defaults: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    reference: str = "",
) -> Callable[[Callable[..., np.ndarray]], Callable[..., np.ndarray]]:
    """Decorator registering ``evaluate(A, A4, L, xi, **parameters)`` as model ``name``."""

    def decorator(evaluate: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
        MODELS.add(
            name,
            OrientationModel(
                name=name,
                evaluate=evaluate,
                defaults=MappingProxyType(dict(defaults or {})),
                bounds=MappingProxyType(dict(bounds or {})),
                reference=reference,
            ),
        )
        return evaluate

    return decorator


# --------------------------------------------------------------------------------------
# Point kernels (3x3 arrays, no allocation) shared by the batched model kernels.


@njit(cache=True, inline="always")
def _split(Lp, d, w):
    """D = (L + L^T)/2, W = (L - L^T)/2; returns gamma_dot = sqrt(2 D:D)."""
    dd = 0.0
    for i in range(3):
        for j in range(3):
            d[i, j] = 0.5 * (Lp[i, j] + Lp[j, i])
            w[i, j] = 0.5 * (Lp[i, j] - Lp[j, i])
            dd += d[i, j] * d[i, j]
    return np.sqrt(2.0 * dd)


@njit(cache=True, inline="always")
def _contract(a4, x, i, j):
    """``(A4 : X)_ij = A4_ijkl X_kl``."""
    s = 0.0
    for k in range(3):
        for l in range(3):
            s += a4[i, j, k, l] * x[k, l]
    return s


@njit(cache=True, inline="always")
def _jeffery_point(a, a4, d, w, xi, out):
    """out = W.A - A.W + xi (D.A + A.D - 2 A4:D)  (thesis 2.29)."""
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += w[i, k] * a[k, j] - a[i, k] * w[k, j]
                s += xi * (d[i, k] * a[k, j] + a[i, k] * d[k, j])
            out[i, j] = s - 2.0 * xi * _contract(a4, d, i, j)


@njit(cache=True, inline="always")
def _isotropic_diffusion_point(a, coefficient, out):
    """out += coefficient (I - 3A)  (Folgar-Tucker term with coefficient 2 Ci gamma_dot)."""
    for i in range(3):
        for j in range(3):
            out[i, j] += coefficient * ((1.0 if i == j else 0.0) - 3.0 * a[i, j])


@njit(cache=True, inline="always")
def _anisotropic_diffusion_point(a, a4, c, g, out):
    """out += g (2C - 2 tr(C) A - 5 (C.A + A.C) + 10 A4:C)  (ARD form, Phelps & Tucker 2009)."""
    trc = c[0, 0] + c[1, 1] + c[2, 2]
    for i in range(3):
        for j in range(3):
            s = 2.0 * c[i, j] - 2.0 * trc * a[i, j]
            for k in range(3):
                s -= 5.0 * (c[i, k] * a[k, j] + a[i, k] * c[k, j])
            s += 10.0 * _contract(a4, c, i, j)
            out[i, j] += g * s


@njit(cache=True, inline="always")
def _principal_tensor(R, diag, scale, c):
    """c = scale R diag(diag) R^T (eigenvectors as columns of R)."""
    for i in range(3):
        for j in range(3):
            s = 0.0
            for m in range(3):
                s += R[i, m] * diag[m] * R[j, m]
            c[i, j] = scale * s


@njit(cache=True, inline="always")
def _eigen_project(R, weights, x, out):
    """out = sum_m weights_m e_m e_m (e_m . X . e_m): ``L:X`` or ``M:X`` of the RSC model."""
    for i in range(3):
        for j in range(3):
            out[i, j] = 0.0
    for m in range(3):
        proj = 0.0
        for k in range(3):
            for l in range(3):
                proj += R[k, m] * x[k, l] * R[l, m]
        for i in range(3):
            for j in range(3):
                out[i, j] += weights[m] * proj * R[i, m] * R[j, m]


# --------------------------------------------------------------------------------------
# Batched kernels


@njit(parallel=True, cache=True)
def _jeffery_kernel(A, A4, L, xi, out):
    scratch = np.empty((A.shape[0], 2, 3, 3))
    for n in prange(A.shape[0]):
        d = scratch[n, 0]
        w = scratch[n, 1]
        _split(L[n], d, w)
        _jeffery_point(A[n], A4[n], d, w, xi, out[n])


@njit(parallel=True, cache=True)
def _folgar_tucker_kernel(A, A4, L, xi, ci, out):
    scratch = np.empty((A.shape[0], 2, 3, 3))
    for n in prange(A.shape[0]):
        d = scratch[n, 0]
        w = scratch[n, 1]
        g = _split(L[n], d, w)
        _jeffery_point(A[n], A4[n], d, w, xi, out[n])
        _isotropic_diffusion_point(A[n], 2.0 * ci * g, out[n])


@njit(parallel=True, cache=True)
def _maier_saupe_kernel(A, A4, L, xi, ci, u0, out):
    scratch = np.empty((A.shape[0], 2, 3, 3))
    for n in prange(A.shape[0]):
        d = scratch[n, 0]
        w = scratch[n, 1]
        g = _split(L[n], d, w)
        a = A[n]
        _jeffery_point(a, A4[n], d, w, xi, out[n])
        _isotropic_diffusion_point(a, 2.0 * ci * g, out[n])
        for i in range(3):
            for j in range(3):
                aa = a[i, 0] * a[0, j] + a[i, 1] * a[1, j] + a[i, 2] * a[2, j]
                out[n, i, j] += 2.0 * g * u0 * (aa - _contract(A4[n], a, i, j))


@njit(cache=True, inline="always")
def _matmul3(x, y, out):
    """out = X.Y for 3x3 arrays."""
    for i in range(3):
        for j in range(3):
            out[i, j] = x[i, 0] * y[0, j] + x[i, 1] * y[1, j] + x[i, 2] * y[2, j]


@njit(parallel=True, cache=True)
def _iard_kernel(A, A4, L, xi, ci, cm, out):
    scratch = np.empty((A.shape[0], 4, 3, 3))
    for n in prange(A.shape[0]):
        d, w, d2, c = scratch[n, 0], scratch[n, 1], scratch[n, 2], scratch[n, 3]
        g = _split(L[n], d, w)
        _jeffery_point(A[n], A4[n], d, w, xi, out[n])
        _matmul3(d, d, d2)
        norm = np.sqrt(0.5 * np.sum(d2 * d2))
        if norm > 0.0:
            for i in range(3):
                for j in range(3):
                    c[i, j] = ci * ((1.0 if i == j else 0.0) - cm * d2[i, j] / norm)
            _anisotropic_diffusion_point(A[n], A4[n], c, g, out[n])


@njit(parallel=True, cache=True)
def _principal_ard_kernel(A, A4, L, xi, R, diag, ci, out):
    """pARD / MRD: ARD term with C = Ci R diag R^T in the principal frame of A."""
    scratch = np.empty((A.shape[0], 3, 3, 3))
    for n in prange(A.shape[0]):
        d, w, c = scratch[n, 0], scratch[n, 1], scratch[n, 2]
        g = _split(L[n], d, w)
        _jeffery_point(A[n], A4[n], d, w, xi, out[n])
        _principal_tensor(R[n], diag, ci, c)
        _anisotropic_diffusion_point(A[n], A4[n], c, g, out[n])


_ONES = np.ones(3)


@njit(cache=True, inline="always")
def _reduced_contract(a4, R, w_eig, kappa, x, work, out):
    """out = tensor4 : X with tensor4 = A4 + (1 - kappa)(L - M:A4)  (RSC, Wang et al. 2008).

    ``work (3, 3, 3)`` holds temporaries.
    """
    a4x, lx, ma4x = work[0], work[1], work[2]
    for i in range(3):
        for j in range(3):
            a4x[i, j] = _contract(a4, x, i, j)
    _eigen_project(R, w_eig, x, lx)
    _eigen_project(R, _ONES, a4x, ma4x)
    for i in range(3):
        for j in range(3):
            out[i, j] = a4x[i, j] + (1.0 - kappa) * (lx[i, j] - ma4x[i, j])


@njit(parallel=True, cache=True)
def _rsc_kernel(A, A4, L, xi, R, w_eig, ci, kappa, out):
    scratch = np.empty((A.shape[0], 6, 3, 3))
    for n in prange(A.shape[0]):
        d, w, t4d = scratch[n, 0], scratch[n, 1], scratch[n, 2]
        g = _split(L[n], d, w)
        a = A[n]
        _reduced_contract(A4[n], R[n], w_eig[n], kappa, d, scratch[n, 3:6], t4d)
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += w[i, k] * a[k, j] - a[i, k] * w[k, j]
                    s += xi * (d[i, k] * a[k, j] + a[i, k] * d[k, j])
                out[n, i, j] = s - 2.0 * xi * t4d[i, j]
        _isotropic_diffusion_point(a, 2.0 * kappa * ci * g, out[n])


@njit(parallel=True, cache=True)
def _ard_rsc_kernel(A, A4, L, xi, R, w_eig, b, kappa, out):
    scratch = np.empty((A.shape[0], 11, 3, 3))
    for n in prange(A.shape[0]):
        d, w, c, a2, d2 = scratch[n, 0], scratch[n, 1], scratch[n, 2], scratch[n, 3], scratch[n, 4]
        t4d, t4c, mc, work = scratch[n, 5], scratch[n, 6], scratch[n, 7], scratch[n, 8:11]
        g = _split(L[n], d, w)
        a = A[n]
        if g > 0.0:
            _matmul3(a, a, a2)
            _matmul3(d, d, d2)
            for i in range(3):
                for j in range(3):
                    c[i, j] = (
                        b[0] * (1.0 if i == j else 0.0)
                        + b[1] * a[i, j]
                        + b[2] * a2[i, j]
                        + b[3] * d[i, j] / g
                        + b[4] * d2[i, j] / (g * g)
                    )
        else:
            c[:, :] = 0.0
        _reduced_contract(A4[n], R[n], w_eig[n], kappa, d, work, t4d)
        _reduced_contract(A4[n], R[n], w_eig[n], kappa, c, work, t4c)
        _eigen_project(R[n], _ONES, c, mc)
        trc = c[0, 0] + c[1, 1] + c[2, 2]
        for i in range(3):
            for j in range(3):
                s = 0.0
                diff = 2.0 * (c[i, j] - (1.0 - kappa) * mc[i, j]) - 2.0 * kappa * trc * a[i, j]
                for k in range(3):
                    s += w[i, k] * a[k, j] - a[i, k] * w[k, j]
                    s += xi * (d[i, k] * a[k, j] + a[i, k] * d[k, j])
                    diff -= 5.0 * (c[i, k] * a[k, j] + a[i, k] * c[k, j])
                diff += 10.0 * t4c[i, j]
                out[n, i, j] = s - 2.0 * xi * t4d[i, j] + g * diff


def _eig_descending(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (N, 3) in descending order and eigenvectors as columns (N, 3, 3)."""
    w, R = np.linalg.eigh(A)
    return np.ascontiguousarray(w[:, ::-1]), np.ascontiguousarray(R[:, :, ::-1])


# --------------------------------------------------------------------------------------
# Registered models


@register_model("jeffery", reference="Jeffery (1922); thesis 2.29")
def jeffery(A, A4, L, xi):
    """``dA/dt = W.A - A.W + xi (D.A + A.D - 2 A4:D)`` (thesis 2.29)."""
    out = np.empty_like(A)
    _jeffery_kernel(A, A4, L, xi, out)
    return out


@register_model(
    "folgar_tucker",
    defaults={"Ci": 0.0},
    bounds={"Ci": (0.0, 1.0)},
    reference="Folgar & Tucker (1984); thesis 2.30",
)
def folgar_tucker(A, A4, L, xi, *, Ci):
    """Jeffery ``+ 2 Ci gamma_dot (I - 3A)`` (thesis 2.30)."""
    out = np.empty_like(A)
    _folgar_tucker_kernel(A, A4, L, xi, Ci, out)
    return out


@register_model(
    "maier_saupe",
    defaults={"Ci": 0.0, "U0": 0.0},
    bounds={"Ci": (0.0, 1.0)},
    reference="Latz, Strautins & Niedziela (2010), JNNFM 165:764",
)
def maier_saupe(A, A4, L, xi, *, Ci, U0):
    """Folgar-Tucker ``+ 2 gamma_dot U0 (A.A - A4:A)`` (Maier-Saupe potential)."""
    out = np.empty_like(A)
    _maier_saupe_kernel(A, A4, L, xi, Ci, U0, out)
    return out


@register_model(
    "iard",
    defaults={"Ci": 0.0, "Cm": 0.0},
    bounds={"Ci": (0.0, 1.0), "Cm": (0.0, 1.0)},
    reference="Tseng, Chang & Hsu (2016), J. Rheol. 60:215",
)
def iard(A, A4, L, xi, *, Ci, Cm):
    """Jeffery + ARD term with ``Dr = Ci (I - Cm D.D / ||D.D||)``, ``||X|| = sqrt(X:X / 2)``.

    At rest (``D.D = 0``) the diffusion term is dropped (it carries a factor gamma_dot = 0)
    instead of dividing by zero.
    """
    out = np.empty_like(A)
    _iard_kernel(A, A4, L, xi, Ci, Cm, out)
    return out


@register_model(
    "pard",
    defaults={"Ci": 0.0, "Omega": 0.0},
    bounds={"Ci": (0.0, 1.0), "Omega": (0.0, 1.0)},
    reference="Tseng, Chang & Hsu (2018), J. Rheol. 62:313",
)
def pard(A, A4, L, xi, *, Ci, Omega):
    """Jeffery + ARD term with ``C = Ci R diag(1, Omega, 1 - Omega) R^T`` (principal frame of A)."""
    _, R = _eig_descending(A)
    out = np.empty_like(A)
    _principal_ard_kernel(A, A4, L, xi, R, np.array([1.0, Omega, 1.0 - Omega]), Ci, out)
    return out


@register_model(
    "mrd",
    defaults={"Ci": 0.0, "D1": 1.0, "D2": 0.8, "D3": 0.15},
    bounds={"Ci": (0.0, 1.0), "D1": (0.0, np.inf), "D2": (0.0, np.inf), "D3": (0.0, np.inf)},
    reference="Bakharev, Yu, Speight & Wang (2018), ANTEC",
)
def mrd(A, A4, L, xi, *, Ci, D1, D2, D3):
    """Jeffery + ARD term with ``C = Ci R diag(D1, D2, D3) R^T`` (principal frame of A)."""
    _, R = _eig_descending(A)
    out = np.empty_like(A)
    _principal_ard_kernel(A, A4, L, xi, R, np.array([D1, D2, D3]), Ci, out)
    return out


@register_model(
    "rsc",
    defaults={"Ci": 0.0, "kappa": 1.0},
    bounds={"Ci": (0.0, 1.0), "kappa": (0.0, 1.0)},
    reference="Wang, O'Gara & Tucker (2008), J. Rheol. 52:1179",
)
def rsc(A, A4, L, xi, *, Ci, kappa):
    """Reduced strain closure: Jeffery with ``A4 -> A4 + (1 - kappa)(L - M:A4)`` plus
    ``2 kappa Ci gamma_dot (I - 3A)``; ``L = sum l_m e_m^4``, ``M = sum e_m^4``."""
    w_eig, R = _eig_descending(A)
    out = np.empty_like(A)
    _rsc_kernel(A, A4, L, xi, R, w_eig, Ci, kappa, out)
    return out


@register_model(
    "ard_rsc",
    defaults={"b1": 0.0, "b2": 0.0, "b3": 0.0, "b4": 0.0, "b5": 0.0, "kappa": 1.0},
    bounds={"kappa": (0.0, 1.0)},
    reference="Phelps & Tucker (2009), JNNFM 156:165",
)
def ard_rsc(A, A4, L, xi, *, b1, b2, b3, b4, b5, kappa):
    """ARD-RSC: ``C = b1 I + b2 A + b3 A.A + b4 D/gamma_dot + b5 D.D/gamma_dot^2`` with the
    reduced-strain tensor ``A4 + (1 - kappa)(L - M:A4)`` in the Jeffery and diffusion terms."""
    w_eig, R = _eig_descending(A)
    out = np.empty_like(A)
    _ard_rsc_kernel(A, A4, L, xi, R, w_eig, np.array([b1, b2, b3, b4, b5]), kappa, out)
    return out


def model_names() -> tuple[str, ...]:
    """Names of all registered orientation models."""
    return MODELS.names()


def rate(
    model: str,
    A: np.ndarray,
    L: np.ndarray,
    *,
    xi: float,
    closure: str | Callable[[np.ndarray], np.ndarray] = "ibof",
    **params: float,
) -> np.ndarray:
    """Orientation rate ``dA/dt (..., 3, 3)`` in 1/s of a registered model.

    Parameters
    ----------
    model : registered name (``jeffery, folgar_tucker, rsc, iard, pard, mrd, ard_rsc,
        maier_saupe``).
    A : second order orientation tensors ``(..., 3, 3)``.
    L : velocity gradient ``L_ij = dv_i/dx_j`` in 1/s, ``(3, 3)`` or broadcastable to A.
    xi : shape factor ``(re^2 - 1)/(re^2 + 1)`` in [-1, 1].
    closure : closure name or a function ``A -> A4``.
    **params : the model's literature parameters (see ``MODELS[model].defaults``);
        unknown names raise ``TypeError``.
    """
    spec = MODELS[model]
    values = spec.resolve(params)
    validate.in_range("xi", xi, lower=-1.0, upper=1.0)
    A = validate.array_shape("A", np.asarray(A, dtype=float), (..., 3, 3))
    L = np.asarray(L, dtype=float)
    batch = np.broadcast_shapes(A.shape[:-2], L.shape[:-2])
    A_flat = np.ascontiguousarray(np.broadcast_to(A, (*batch, 3, 3)).reshape(-1, 3, 3))
    L_flat = np.ascontiguousarray(np.broadcast_to(L, (*batch, 3, 3)).reshape(-1, 3, 3))
    closure_function = get_closure(closure) if isinstance(closure, str) else closure
    with batch_threads(A_flat.shape[0]):
        A4 = np.ascontiguousarray(closure_function(A_flat))
        result = spec.evaluate(A_flat, A4, L_flat, float(xi), **values)
    return result.reshape(*batch, 3, 3)
