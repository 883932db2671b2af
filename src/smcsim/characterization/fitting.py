"""Least-squares fits with bounds, an optional robust loss, standard errors and the
correlation matrix from the Jacobian at the optimum (``scipy.optimize.least_squares``).

Every parameter is scaled by its starting value (``x = p / |p_start|``, 1 if the start is
0) so that parameters of very different magnitude (a conductivity of 0.5 W/(m K) next to a
gap conductance of 1000 W/(m^2 K)) are equally resolved; the scaling is linear, so the
covariance transforms back exactly.

Standard errors: with the residual vector ``r (m,)`` of the fitted parameters ``p (n,)``
and its Jacobian ``J = dr/dp (m, n)`` at the optimum, the covariance is
``C = s^2 (J^T J)^-1`` with ``s^2 = sum rho(r_i^2) / (m - n)`` (the residual variance; for
the linear loss ``rho(z) = z`` the classical Gauss-Newton estimate); for a robust loss
scipy's ``jac`` is the loss-weighted Jacobian, so ``J^T J`` is the Gauss-Newton Hessian of
the robust cost. ``SE_k = sqrt(C_kk)``, ``corr_kl = C_kl / (SE_k SE_l)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

__all__ = ["LOSSES", "FitResult", "Parameter", "fit"]

#: Loss functions of ``least_squares``: ``linear`` is ordinary least squares, the others
#: are robust (outliers weigh less beyond ``f_scale``).
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")

#: A fitted value within this fraction of its own size (in the scaled variable ``x``, where
#: the start is 1; at least that absolute distance) of a bound counts as at the bound, as
#: does one that ``least_squares`` reports active.
BOUND_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Parameter:
    """One model parameter: ``name``, starting (or fixed) ``value``, bounds ``lower`` <
    ``upper`` (``-inf``/``inf`` for none), ``fit`` (False keeps ``value``) and its SI
    ``unit`` (text for messages and outputs)."""

    name: str
    value: float
    lower: float = -np.inf
    upper: float = np.inf
    fit: bool = True
    unit: str = ""


@dataclass
class FitResult:
    """The outcome of :func:`fit`.

    ``values``: every parameter (fitted and fixed) by name, SI; ``fitted``: names of the
    fitted ones in order; ``standard_errors`` by fitted name; ``correlation (n, n)`` in
    the order of ``fitted``; ``covariance (n, n)``; ``residuals (m,)`` at the optimum;
    ``residual_norm`` ``sqrt(sum r^2)``; ``points`` m; ``converged`` (scipy's status > 0),
    ``status`` and ``message``; ``at_bound`` by fitted name (``"lower"``, ``"upper"`` or
    None); ``evaluations`` of the residual; ``units`` by name; ``loss``."""

    values: dict[str, float]
    fitted: list[str]
    standard_errors: dict[str, float]
    correlation: np.ndarray
    covariance: np.ndarray
    residuals: np.ndarray
    residual_norm: float
    points: int
    converged: bool
    status: int
    message: str
    at_bound: dict[str, str | None]
    evaluations: int
    units: dict[str, str] = field(default_factory=dict)
    loss: str = "linear"

    def warnings(self) -> list[str]:
        """One line per problem: not converged, a parameter at a bound, an undetermined
        standard error."""
        lines = []
        if not self.converged:
            lines.append(f"the fit did not converge: {self.message}")
        for name, side in self.at_bound.items():
            if side is not None:
                unit = f" {self.units.get(name, '')}".rstrip()
                lines.append(
                    f"{name} = {self.values[name]:.6g}{unit} ends at its {side} bound: widen the "
                    "bound or check the data; its standard error is not meaningful"
                )
        for name, error in self.standard_errors.items():
            if not np.isfinite(error):
                lines.append(f"{name}: the data do not determine it (singular Jacobian)")
        return lines

    def parameters_json(self) -> dict:
        """Every parameter as ``{value, standard_error, unit, fitted, at_bound}``."""
        return {
            name: {
                "value": value,
                "standard_error": self.standard_errors.get(name),
                "unit": self.units.get(name, ""),
                "fitted": name in self.fitted,
                "at_bound": self.at_bound.get(name),
            }
            for name, value in self.values.items()
        }


def _covariance(jacobian: np.ndarray, variance: float) -> np.ndarray:
    n = jacobian.shape[1]
    if n == 0:
        return np.zeros((0, 0))
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    if singular.size == 0 or singular[-1] <= singular[0] * 1e-12:
        return np.full((n, n), np.nan)
    inverse = (vt.T / singular**2) @ vt
    return variance * inverse


def fit(
    residual: Callable[[dict[str, float]], np.ndarray],
    parameters: Sequence[Parameter],
    *,
    loss: str = "linear",
    f_scale: float = 1.0,
    max_evaluations: int | None = None,
    diff_step: float | None = None,
) -> FitResult:
    """Minimise ``sum loss(residual(p)^2)`` over the parameters with ``fit = True``.

    ``residual(values)`` takes every parameter by name (SI) and returns the residual
    vector ``(m,)`` (measured units, or normalized: the caller decides the weighting).
    ``loss`` one of :data:`LOSSES`, ``f_scale`` the residual size where a robust loss
    starts to weigh less. Returns a :class:`FitResult` (module docstring for the errors).
    """
    if loss not in LOSSES:
        raise ValueError(f"loss = {loss!r}: unknown loss (expected one of {', '.join(LOSSES)})")
    fitted = [p for p in parameters if p.fit]
    if not fitted:
        raise ValueError("no parameter to fit (expected at least one with fit = true)")
    for p in fitted:
        if not p.lower < p.upper or not p.lower <= p.value <= p.upper:
            raise ValueError(
                f"parameters.{p.name}: value {p.value!r} {p.unit} outside its bounds "
                f"[{p.lower!r}, {p.upper!r}] (expected lower <= value <= upper, lower < upper)"
            )
    fixed = {p.name: float(p.value) for p in parameters}
    scale = np.array([abs(p.value) if p.value != 0.0 else 1.0 for p in fitted])
    start = np.array([p.value for p in fitted]) / scale
    lower = np.array([p.lower for p in fitted]) / scale
    upper = np.array([p.upper for p in fitted]) / scale
    # least_squares wants the start strictly inside finite bounds
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    start = np.clip(start, lower + 1e-10 * span, upper - 1e-10 * span)

    def values_of(x: np.ndarray) -> dict[str, float]:
        return fixed | {p.name: float(v) for p, v in zip(fitted, x * scale, strict=True)}

    def scaled_residual(x: np.ndarray) -> np.ndarray:
        return np.asarray(residual(values_of(x)), dtype=float)

    solution = least_squares(
        scaled_residual,
        start,
        bounds=(lower, upper),
        loss=loss,
        f_scale=f_scale,
        x_scale="jac",
        max_nfev=max_evaluations,
        diff_step=diff_step,
    )
    values = values_of(solution.x)
    r = solution.fun
    m, n = r.size, len(fitted)
    variance = 2.0 * solution.cost / (m - n) if m > n else np.nan
    covariance = _covariance(solution.jac / scale, variance)
    errors = np.sqrt(np.abs(np.diag(covariance)))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / np.outer(errors, errors)
    at_bound: dict[str, str | None] = {}
    for p, x, lo, hi, active in zip(
        fitted, solution.x, lower, upper, solution.active_mask, strict=True
    ):
        tolerance = BOUND_TOLERANCE * max(abs(x), 1.0)
        if active < 0 or x - lo <= tolerance:
            at_bound[p.name] = "lower"
        elif active > 0 or hi - x <= tolerance:
            at_bound[p.name] = "upper"
        else:
            at_bound[p.name] = None
    return FitResult(
        values=values,
        fitted=[p.name for p in fitted],
        standard_errors={p.name: float(e) for p, e in zip(fitted, errors, strict=True)},
        correlation=correlation,
        covariance=covariance,
        residuals=r,
        residual_norm=float(np.sqrt(np.sum(r**2))),
        points=int(m),
        converged=bool(solution.status > 0),
        status=int(solution.status),
        message=str(solution.message),
        at_bound=at_bound,
        evaluations=int(solution.nfev),
        units={p.name: p.unit for p in parameters},
        loss=loss,
    )
