"""Verification of smcsim fit (issue 18, kinds heat, viscosity, compaction): data from the
forward model with known parameters plus Gaussian noise of a stated level are recovered
within three standard errors, and the standard errors shrink with the noise; the heat fit
recovers an independent analytical solution to 1 %; a fitted compaction table fed through
the 1D model reproduces the force-gap curve it came from within 1 %."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from smcsim.characterization.compaction import compaction_force, fit_compaction
from smcsim.characterization.config import CompactionConfig, HeatConfig, ViscosityConfig
from smcsim.characterization.data import Column, Table
from smcsim.characterization.fitting import Parameter, fit
from smcsim.characterization.heat import fit_heat, sensor_temperatures
from smcsim.characterization.viscosity import fit_viscosity
from smcsim.press import Press, PressProfile
from smcsim.rheology.eos import TabulatedEOS
from smcsim.rheology.paste import CrossWLFViscosity, NewtonianViscosity, cross_wlf
from smcsim.rheology.thermal import ThermalProperties
from smcsim.rheometer.model import RheometerSetup, simulate


def _table(**columns: tuple[str, np.ndarray]) -> Table:
    """An in-memory data table: name -> (quantity, SI values)."""
    table = Table(path="synthetic.csv", digest="sha256:-")
    for name, (quantity, values) in columns.items():
        table.columns[name] = Column(name, "SI", quantity, np.asarray(values, dtype=float))
    table.line_numbers = list(range(2, 2 + len(next(iter(columns.values()))[1])))
    return table


# -- heat (thesis 7.1.1) -----------------------------------------------------------------------

THICKNESS = 11e-3
RHO, CP = 1900.0, 1530.0
PLATE, START = 418.15, 296.15
POSITIONS = np.arange(8) * 1.1e-3
TIMES = np.arange(0.0, 60.0 + 1e-9, 1.0)
HEAT_TRUE = {"conductivity": 0.45, "gap_conductance": 600.0}


def _heat_config(**start) -> HeatConfig:
    return HeatConfig.model_validate(
        {
            "kind": "heat",
            "setup": {
                "thickness": THICKNESS,
                "density": RHO,
                "heat_capacity": CP,
                "plate_temperature": PLATE,
                "initial_temperature": START,
                "cells": 64,
            },
            "sensors": {f"T{k + 1}": float(z) for k, z in enumerate(POSITIONS)},
            "parameters": {
                k: {"value": v, "lower": v / 100, "upper": v * 100}
                for k, v in (start or {"conductivity": 0.3, "gap_conductance": 2000.0}).items()
            },
        }
    )


def _heat_table(temperatures: np.ndarray) -> Table:
    return _table(
        time=("time", TIMES),
        **{f"T{k + 1}": ("temperature", temperatures[:, k]) for k in range(POSITIONS.size)},
    )


def robin_slab(
    t, z, *, thickness, conductivity, capacity, gap_conductance, plate, start, terms=300
):
    """Slab 0 < z < L, ``-kappa dT/dz = k_T (T_M - T)`` at z = 0, insulated at z = L,
    uniform start: the eigenfunction series ``(T - T_M) / (T0 - T_M) = sum C_n cos(l_n (1 -
    z/L)) exp(-l_n^2 a t / L^2)`` with ``l_n tan l_n = Bi = k_T L / kappa`` and ``C_n = 4 sin
    l_n / (2 l_n + sin 2 l_n)`` (Carslaw & Jaeger 3.11; independent of the finite volumes)."""
    biot = gap_conductance * thickness / conductivity
    roots = np.array(
        [
            brentq(lambda x: x * np.tan(x) - biot, n * np.pi + 1e-12, n * np.pi + np.pi / 2 - 1e-12)
            for n in range(terms)
        ]
    )
    weights = 4.0 * np.sin(roots) / (2.0 * roots + np.sin(2.0 * roots))
    decay = np.exp(-np.multiply.outer(t, conductivity / capacity * (roots / thickness) ** 2))
    shape = np.cos(np.multiply.outer(1.0 - np.asarray(z) / thickness, roots))
    return plate + (start - plate) * np.einsum("n,tn,zn->tz", weights, decay, shape)


def test_heat_fit_recovers_the_analytical_robin_slab_to_one_percent():
    data = robin_slab(
        TIMES,
        POSITIONS,
        thickness=THICKNESS,
        capacity=RHO * CP,
        plate=PLATE,
        start=START,
        **HEAT_TRUE,
    )
    result = fit_heat(_heat_table(data), _heat_config()).result
    assert result.converged
    for name, true in HEAT_TRUE.items():
        assert abs(result.values[name] / true - 1.0) < 0.01, (name, result.values[name])


def _heat_forward(rng, noise):
    properties = ThermalProperties(density=RHO, heat_capacity=CP, **HEAT_TRUE)
    clean = sensor_temperatures(
        TIMES,
        POSITIONS,
        thickness=THICKNESS,
        properties=properties,
        plate_temperature=PLATE,
        initial_temperature=START,
        cells=64,
    )
    return clean + rng.normal(0.0, noise, clean.shape)


def _check_recovery(fits, truth, noises):
    """Within 3 standard errors at every noise level; errors proportional to the noise
    (within 20 %)."""
    for result in fits:
        assert result.converged
        assert not any(result.at_bound.values())
        for name, true in truth.items():
            error = result.standard_errors[name]
            assert abs(result.values[name] - true) < 3.0 * error, (name, result.values[name], error)
    for name in truth:
        ratio = fits[0].standard_errors[name] / fits[1].standard_errors[name]
        assert ratio == pytest.approx(noises[0] / noises[1], rel=0.2), (name, ratio)


def test_heat_fit_recovers_noisy_forward_data_within_three_standard_errors():
    noises = (0.5, 0.05)  # K
    rng = np.random.default_rng(11)
    fits = [fit_heat(_heat_table(_heat_forward(rng, s)), _heat_config()).result for s in noises]
    _check_recovery(fits, HEAT_TRUE, noises)


def test_heat_fit_ignores_excluded_sensors():
    rng = np.random.default_rng(12)
    data = _heat_forward(rng, 0.05)
    data[:, -1] += 30.0  # a broken sensor
    config = _heat_config().model_copy(update={"exclude": ["T8"]})
    result = fit_heat(_heat_table(data), config).result
    assert result.points == TIMES.size * (POSITIONS.size - 1)
    for name, true in HEAT_TRUE.items():
        assert abs(result.values[name] - true) < 3.0 * result.standard_errors[name]


# -- paste viscosity (thesis 7.1.2) ------------------------------------------------------------

VISCOSITY_TRUE = CrossWLFViscosity()
FITTED = ("D1", "A1", "A2", "n", "tau_star")


def _viscosity_data(rng, noise):
    """20, 40, 80 C, three specimens, 13 rates; Gaussian noise of ``noise`` times the RMS
    viscosity of each temperature (the normalized error weighs every temperature by it)."""
    T, rate, eta = [], [], []
    rates = np.geomspace(0.1, 100.0, 13)
    for celsius in (20.0, 40.0, 80.0):
        clean = cross_wlf(celsius + 273.15, rates, **VISCOSITY_TRUE.model_dump(exclude={"model"}))
        for _ in range(3):
            T.append(np.full(rates.size, celsius + 273.15))
            rate.append(rates)
            eta.append(clean + noise * np.sqrt(np.mean(clean**2)) * rng.normal(size=rates.size))
    return _table(
        temperature=("temperature", np.concatenate(T)),
        shear_rate=("rate", np.concatenate(rate)),
        viscosity=("viscosity", np.concatenate(eta)),
    )


def _viscosity_config() -> ViscosityConfig:
    start = {"D1": 1e6, "A1": 5.0, "A2": 80.0, "n": 0.5, "tau_star": 1e4}
    return ViscosityConfig.model_validate(
        {
            "kind": "viscosity",
            "columns": {"specimen": None},
            "parameters": {
                k: {
                    "value": v,
                    "lower": v / 1e3 if k != "n" else 1e-3,
                    "upper": v * 1e3 if k != "n" else 1.0,
                }
                for k, v in start.items()
            },
        }
    )


def test_viscosity_fit_recovers_noisy_forward_data_within_three_standard_errors():
    noises = (0.005, 0.0005)
    rng = np.random.default_rng(21)
    fits = [fit_viscosity(_viscosity_data(rng, s), _viscosity_config()).result for s in noises]
    truth = {k: getattr(VISCOSITY_TRUE, k) for k in FITTED}
    _check_recovery(fits, truth, noises)


def test_viscosity_fit_normalizes_the_error_per_temperature():
    rng = np.random.default_rng(22)
    fitted = fit_viscosity(_viscosity_data(rng, 0.01), _viscosity_config())
    r = fitted.result
    # the objective is sum_g E_g with E_g the normalized error of temperature g
    per_temperature = fitted.summary()["normalized_error_per_temperature"]
    assert len(per_temperature) == 3
    assert np.sum(r.residuals**2) == pytest.approx(sum(per_temperature.values()), rel=1e-9)


# -- compaction (thesis 7.1.3) -----------------------------------------------------------------

LENGTH, WIDTH, H0 = 0.8, 0.45, 3.6e-3
STRAINS = np.linspace(-0.3, 0.0, 7)
TRUE_EOS = TabulatedEOS(
    strains=STRAINS.tolist(), pressures=(0.5e6 * np.expm1(-STRAINS / 0.1)).tolist()
)


def _compaction_config(**setup) -> CompactionConfig:
    return CompactionConfig.model_validate(
        {
            "kind": "compaction",
            "setup": {"length": LENGTH, "width": WIDTH, "initial_gap": H0} | setup,
        }
    )


def _compaction_table(time, gap, force) -> Table:
    return _table(time=("time", time), gap=("length", gap), force=("force", force))


def test_compaction_fit_recovers_noisy_table_within_three_standard_errors():
    time = np.linspace(0.0, 0.95, 120)
    gap = H0 - 1e-3 * time
    force = compaction_force(TRUE_EOS, gap, -1e-3 / gap, area=LENGTH * WIDTH, initial_gap=H0)
    noises = (0.005, 0.0005)  # of the maximum force
    rng = np.random.default_rng(31)
    config = _compaction_config(strains=STRAINS.tolist())
    fits = []
    for s in noises:
        noisy = force + s * force.max() * rng.normal(size=force.size)
        fits.append(fit_compaction(_compaction_table(time, gap, noisy), config).result)
    truth = {f"p_{k + 1}": p for k, p in enumerate(TRUE_EOS.pressures[:-1])}
    _check_recovery(fits, truth, noises)


def test_standard_errors_equal_the_closed_form_of_a_linear_model():
    """For a model linear in its parameters the Jacobian errors are the textbook
    ``s^2 (X^T X)^-1``, ``s^2 = |r|^2 / (m - n)``."""
    rng = np.random.default_rng(41)
    x = np.linspace(0.0, 2.0, 40)
    X = np.column_stack([np.ones_like(x), x, x**2])
    y = X @ np.array([1.0, -2.0, 0.5]) + 0.1 * rng.normal(size=x.size)
    names = ("a", "b", "c")
    result = fit(
        lambda v: X @ np.array([v[k] for k in names]) - y, [Parameter(k, 1.0) for k in names]
    )
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = X @ beta - y
    covariance = r @ r / (x.size - 3) * np.linalg.inv(X.T @ X)
    for k, name in enumerate(names):
        assert result.values[name] == pytest.approx(beta[k], rel=1e-8)
        assert result.standard_errors[name] == pytest.approx(np.sqrt(covariance[k, k]), rel=1e-6)
    expected = covariance / np.sqrt(np.outer(np.diag(covariance), np.diag(covariance)))
    np.testing.assert_allclose(result.correlation, expected, atol=1e-6)


def _press_1d(eos: TabulatedEOS, viscosity: float):
    """The full-coverage stack (as long as the mold: the 1D model starts it filled) in the
    1D model closing at 1 mm/s to the strain -0.3."""
    setup = RheometerSetup(
        mold_length=LENGTH,
        width=WIDTH,
        stack_length=LENGTH,
        initial_gap=H0,
        press=Press(profile=PressProfile(gaps=(1e-4, H0), speeds=(1e-3, 1e-3))),
        viscosity=NewtonianViscosity(viscosity=viscosity),
        eos=eos,
        orientation_model=None,
        cells=4,
        time_step=0.01,
        final_gap=H0 * np.exp(-0.3),
    )
    history = simulate(setup)
    return history.column("time_s"), history.column("gap_m"), history.column("force_N")


SMOOTH_STRAINS = np.linspace(-0.3, 0.0, 301)
SMOOTH_EOS = TabulatedEOS(
    strains=SMOOTH_STRAINS.tolist(), pressures=(0.5e6 * np.expm1(-SMOOTH_STRAINS / 0.1)).tolist()
)
"""The exponential EOS of TRUE_EOS, tabulated finely (301 points): a curve that a table of
13 points can only approximate."""


@pytest.mark.parametrize(("eos", "limit"), [(TRUE_EOS, 1e-4), (SMOOTH_EOS, 0.01)])
def test_compaction_table_fed_through_the_1d_model_reproduces_its_force_gap_curve(eos, limit):
    """The 1D model's force-gap curve of a full-coverage run, fitted with a 13-point table,
    the table read back by the EOS interpolation and run again: the force again within 1 %
    of the maximum. From the 7-point TRUE_EOS (whose points the 13 include: reproduced to
    1e-6 of F_max) and from the finely tabulated exponential (the piecewise linear table
    between 13 points: measured 0.32 %)."""
    viscosity = 1e4
    time, gap, force = _press_1d(eos, viscosity)
    fitted = fit_compaction(
        _compaction_table(time, gap, force), _compaction_config(paste_viscosity=viscosity, knots=13)
    )
    assert fitted.result.converged
    _, gap_again, force_again = _press_1d(fitted.eos, viscosity)
    again = np.interp(gap[1:], gap_again[::-1], force_again[::-1])
    error = np.max(np.abs(again - force[1:])) / force.max()
    assert error < limit, error
