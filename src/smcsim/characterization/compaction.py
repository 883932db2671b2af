"""Compaction fit (thesis 7.1.3): the equation of state ``p(de)`` as a table from the force
and gap of a full-coverage compaction run.

With the stack covering the whole mold (length x width = area ``A_m``) nothing flows in
plane (``D_xx = D_yy = 0``), so the volumetric Hencky strain is ``de = ln(rho0 / rho) =
ln(h / h0)`` (h0: the gap at first contact) and the 1D press model
(:mod:`smcsim.rheometer.model`, force 4.44) gives the force
``F = A_m [p(de) - eta V_zzzz D_zz]``, ``D_zz = hdot / h``, with ``V_zzzz`` of the pure
paste from :func:`smcsim.rheology.suspension.viscosity_tensor` (``4/3`` for unit
viscosity) and the paste viscosity ``eta`` of the config (0: no viscous part).

``p(de)`` is a :class:`smcsim.rheology.eos.TabulatedEOS` (the table the models interpolate:
linear between the points) with points at ``config.setup.strains`` (or ``knots`` equally
spaced strains from the largest compaction of the loading branch to 0) and ``p = 0`` at
``de = 0`` (first contact). The fitted parameters are the pressure rises between
neighbouring points, bounded below by 0, so the table is monotone by construction; the
reported parameters are the pressures ``p_k`` at the points, with the covariance mapped
linearly (``p = L dp``, ``C_p = L C_dp L^T``). Residual: ``F_model - F`` in N over the
loading branch, from the first row up to the maximum force.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from smcsim.characterization.config import CompactionConfig
from smcsim.characterization.data import DataError, Table
from smcsim.characterization.fitting import FitResult, Parameter, fit
from smcsim.orientation import closure
from smcsim.rheology.eos import TabulatedEOS
from smcsim.rheology.suspension import viscosity_tensor

__all__ = ["CompactionFit", "compaction_force", "fit_compaction", "paste_normal_viscosity"]


def paste_normal_viscosity(viscosity: float) -> float:
    """``V_zzzz`` (Pa s) of the pure paste of viscosity ``viscosity`` (Pa s), from the
    viscosity tensor every solver uses (planar isotropic orientation, no fibers)."""
    A = np.diag([0.5, 0.5, 0.0])
    V = viscosity_tensor(A, closure("ibof")(A), viscosity=viscosity)
    return float(V[2, 2, 2, 2])


def compaction_force(
    eos: TabulatedEOS,
    gap: np.ndarray,
    rate: np.ndarray,
    *,
    area: float,
    initial_gap: float,
    normal_viscosity: float = 0.0,
) -> np.ndarray:
    """Force (N) ``(n,)`` of the full-coverage stack (module docstring) at the gaps ``gap``
    (m) with the rates ``rate = hdot / h`` (1/s, negative while closing): ``A_m [p(ln(h /
    h0)) - V_zzzz D_zz]``, ``normal_viscosity`` = ``V_zzzz`` in Pa s."""
    strain = np.log(np.asarray(gap) / initial_gap)
    return area * (eos.pressure(strain) - normal_viscosity * np.asarray(rate))


@dataclass
class CompactionFit:
    """The compaction fit: ``result`` (the table pressures ``p_1 ... p_{K-1}`` in Pa);
    ``eos`` the fitted table; the loading branch ``time``, ``gap``, ``force``, ``rate``
    ``(n,)`` (s, m, N, 1/s) and its ``strain``; the ``fitted`` force (N); ``area`` m^2,
    ``initial_gap`` m, ``normal_viscosity`` Pa s; the whole record ``all_gap``,
    ``all_force``; ``config``."""

    result: FitResult
    eos: TabulatedEOS
    time: np.ndarray
    gap: np.ndarray
    force: np.ndarray
    rate: np.ndarray
    strain: np.ndarray
    fitted: np.ndarray
    area: float
    initial_gap: float
    normal_viscosity: float
    all_gap: np.ndarray
    all_force: np.ndarray
    config: CompactionConfig
    kind: str = "compaction"

    def material(self) -> dict:
        """The ``[material]`` table for a case: ``eos`` (the table)."""
        return {
            "eos": {
                "model": "table",
                "strains": list(self.eos.strains),
                "pressures": list(self.eos.pressures),
            }
        }

    def summary(self) -> dict:
        """Kind-specific entries of ``fit.json``: the table, the geometry, the branch."""
        return {
            "strains": list(self.eos.strains),
            "pressures_Pa": list(self.eos.pressures),
            "area_m2": self.area,
            "initial_gap_m": self.initial_gap,
            "paste_normal_viscosity_Pa_s": self.normal_viscosity,
            "loading_branch_rows": int(self.time.size),
            "maximum_force_N": float(self.force.max()),
            "residual_unit": "N",
            "rms_residual_N": float(np.sqrt(np.mean(self.result.residuals**2))),
        }

    def plot(self, folder: Path) -> list[Path]:
        from smcsim.characterization.report import plot_compaction

        return [plot_compaction(self, folder / "compaction.png")]


def _pressures(result: FitResult, names: list[str], increments: list[str]) -> FitResult:
    """The result in terms of the table pressures ``p_k = sum_{j >= k} dp_j``."""
    K = len(increments)
    L = np.triu(np.ones((K, K)))
    dp = np.array([result.values[k] for k in increments])
    p = L @ dp
    covariance = L @ result.covariance @ L.T
    errors = np.sqrt(np.abs(np.diag(covariance)))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / np.outer(errors, errors)
    return replace(
        result,
        values={n: float(v) for n, v in zip(names, p, strict=True)},
        fitted=list(names),
        standard_errors={n: float(e) for n, e in zip(names, errors, strict=True)},
        covariance=covariance,
        correlation=correlation,
        at_bound={
            n: ("monotone (equal to the next point's)" if result.at_bound[d] else None)
            for n, d in zip(names, increments, strict=True)
        },
        units=dict.fromkeys(names, "Pa"),
    )


def fit_compaction(table: Table, config: CompactionConfig) -> CompactionFit:
    """Fit the table ``p(de)`` (module docstring) to the time, gap and force columns."""
    c, s = config.columns, config.setup
    table.check_known([c.time, c.gap, c.force])
    time = table.time(c.time)
    gap = table.column(c.gap, "length")
    force = table.column(c.force, "force")
    if np.any(gap <= 0.0):
        k = int(np.argmax(gap <= 0.0))
        raise DataError(
            f"{table.path}: column {c.gap!r}, row {table.line(k)}: gap "
            f"{float(gap[k])!r} m is not positive (expected > 0)"
        )
    peak = int(np.argmax(force))
    h0 = s.initial_gap if s.initial_gap is not None else float(gap[0])
    branch = np.arange(peak + 1)
    branch = branch[gap[branch] <= h0]
    if branch.size < 3:
        raise DataError(
            f"{table.path}: column {c.force!r}: the loading branch up to the maximum force "
            f"(row {table.line(peak)}) has {branch.size} rows at gaps <= initial_gap (expected "
            "at least 3)"
        )
    closing = np.diff(gap[branch])
    if np.any(closing >= 0.0):
        k = branch[int(np.argmax(closing >= 0.0)) + 1]
        raise DataError(
            f"{table.path}: column {c.gap!r}, row {table.line(k)}: gap {float(gap[k])!r} m "
            "does not decrease on the loading branch (expected a closing mold up to the "
            "maximum force)"
        )
    t, h, F = time[branch], gap[branch], force[branch]
    rate = np.gradient(np.log(h), t)
    area = s.length * s.width
    normal = paste_normal_viscosity(s.paste_viscosity) if s.paste_viscosity > 0.0 else 0.0
    strain = np.log(h / h0)
    if s.strains is not None:
        knots = np.asarray(s.strains, dtype=float)
    else:
        knots = np.linspace(float(strain.min()), 0.0, s.knots)
    measured_p = F / area + normal * rate
    order = np.argsort(strain)
    start_p = np.interp(knots, strain[order], measured_p[order])
    start_p[-1] = 0.0
    rises = np.maximum(-np.diff(start_p), 1e-3 * max(float(np.max(start_p)), 1.0))
    K = knots.size - 1
    increments = [f"dp_{k + 1}" for k in range(K)]
    names = [f"p_{k + 1}" for k in range(K)]
    parameters = [
        Parameter(n, float(v), 0.0, np.inf, True, "Pa")
        for n, v in zip(increments, rises, strict=True)
    ]

    def table_of(values: dict[str, float]) -> TabulatedEOS:
        dp = np.array([values[k] for k in increments])
        p = np.concatenate([np.cumsum(dp[::-1])[::-1], [0.0]])
        return TabulatedEOS.model_construct(strains=knots.tolist(), pressures=p.tolist())

    def residual(values: dict[str, float]) -> np.ndarray:
        model = compaction_force(
            table_of(values), h, rate, area=area, initial_gap=h0, normal_viscosity=normal
        )
        return model - F

    options = config.fit
    raw = fit(
        residual,
        parameters,
        loss=options.loss,
        f_scale=options.f_scale,
        max_evaluations=options.max_evaluations,
    )
    eos = TabulatedEOS(**table_of(raw.values).model_dump(exclude={"model"}))
    fitted = compaction_force(eos, h, rate, area=area, initial_gap=h0, normal_viscosity=normal)
    return CompactionFit(
        _pressures(raw, names, increments),
        eos,
        t,
        h,
        F,
        rate,
        strain,
        fitted,
        area,
        h0,
        normal,
        gap,
        force,
        config,
    )
