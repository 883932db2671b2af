"""Verification of smcsim fit friction (issue 18, kind 4, thesis 7.1.4): data of the 1D press
rheometer model (the one smcsim runs) at 75 % coverage with lambda = 3 MN s/m^3 plus
Gaussian noise of a stated level are fitted back within 2 % and three standard errors with
force and sensor pressures, the standard errors shrink with the noise, and force alone
leaves lambda and the SMC's bulk modulus strongly correlated (the thesis's "force alone
cannot separate friction from the SMC's own behaviour"), the pressures much less."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smcsim.characterization.config import FrictionConfig
from smcsim.characterization.data import Column, Table
from smcsim.characterization.friction import RunData, fit_friction, run_model, run_setup

LENGTH, WIDTH = 0.8, 0.45
SENSORS = {
    f"P{k + 1}": x
    for k, x in enumerate((0.032, 0.146, 0.248, 0.35, 0.45, 0.552, 0.604, 0.654, 0.709, 0.764))
}
H0, FINAL, SPEED = 3.3333e-3, 2.6e-3, 1e-3
TRUE = {
    "coefficient": 3.0e6,
    "sticking_stress": 0.0,
    "exponent": 1.0,
    "transition_speed": 1e-3,
    "viscosity": 1e4,
    "bulk_modulus": 1.9e8,
}
MODEL = {"cells": 12, "time_step": 0.05}
NOISE = 0.01  # of the largest force and of the largest sensor pressure


def _run(**values) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(time, gap, force, pressures)`` of the 1D model at 75 % coverage, closing at 1 mm/s
    from 3.333 mm to 2.6 mm (before the mold fills), rows every 0.05 s."""
    time = np.arange(0.0, (H0 - FINAL) / SPEED + 1e-9, 0.05)
    gap = H0 - SPEED * time
    run = RunData(1, 0.75, H0, time, gap, np.zeros_like(time), np.zeros((time.size, 10)))
    setup = run_setup(
        run,
        TRUE | values,
        law="hydrodynamic",
        length=LENGTH,
        width=WIDTH,
        sensors=tuple(SENSORS.values()),
        **MODEL,
    )
    force, pressures = run_model(setup, time)
    return time, gap, force, pressures


def _table(time, gap, force, pressures, sensors=True) -> Table:
    table = Table(path="synthetic.csv", digest="sha256:-")
    columns = {"time": ("time", time), "gap": ("length", gap), "force": ("force", force)}
    if sensors:
        columns |= {n: ("pressure", pressures[:, k]) for k, n in enumerate(SENSORS)}
    for name, (quantity, values) in columns.items():
        table.columns[name] = Column(name, "SI", quantity, np.asarray(values, dtype=float))
    table.line_numbers = list(range(2, 2 + time.size))
    return table


def _config(weights, sensors=True, fit_bulk=True) -> FrictionConfig:
    return FrictionConfig.model_validate(
        {
            "kind": "friction",
            "law": "hydrodynamic",
            "mold": {"length": LENGTH, "width": WIDTH},
            "runs": [{"run": 1, "coverage": 0.75, "initial_gap": H0}],
            "sensors": SENSORS if sensors else {},
            "setup": MODEL,
            "weights": {"force": weights[0], "pressure": weights[1]},
            "parameters": {
                "coefficient": {"value": 2.0e6, "lower": 1e5, "upper": 1e8},
                "bulk_modulus": {"value": 1.5e8, "lower": 1e7, "upper": 1e10, "fit": fit_bulk},
            },
        }
    )


@pytest.fixture(scope="module")
def clean():
    return _run()


def _noisy(clean, level, seed=7):
    time, gap, force, pressures = clean
    rng = np.random.default_rng(seed)
    sigma_f, sigma_p = level * force.max(), level * pressures.max()
    return (
        (
            time,
            gap,
            force + sigma_f * rng.normal(size=force.shape),
            pressures + sigma_p * rng.normal(size=pressures.shape),
        ),
        (sigma_f, sigma_p),
    )


def test_friction_fit_recovers_lambda_at_75_percent_within_2_percent_and_3_standard_errors(clean):
    """Measured: lambda 3.0e6 -> 2.99e6 (error below 0.5 %) at 1 % noise, force and pressures."""
    data, weights = _noisy(clean, NOISE)
    result = fit_friction(_table(*data), _config(weights)).result
    assert result.converged
    for name in ("coefficient", "bulk_modulus"):
        value, error = result.values[name], result.standard_errors[name]
        assert abs(value - TRUE[name]) < 3.0 * error, (name, value, error)
    assert abs(result.values["coefficient"] / TRUE["coefficient"] - 1.0) < 0.02


def test_friction_standard_errors_shrink_with_the_noise(clean):
    errors = []
    for level in (0.02, 0.005):
        data, weights = _noisy(clean, level)
        result = fit_friction(_table(*data), _config(weights)).result
        value, error = result.values["coefficient"], result.standard_errors["coefficient"]
        assert abs(value - TRUE["coefficient"]) < 3.0 * error
        errors.append(error)
    assert errors[1] < 0.5 * errors[0]


def test_force_alone_correlates_friction_with_the_smc_compressibility(clean):
    """Measured: r(lambda, K) = -0.993 from force alone, -0.91 with the ten sensors."""
    data, weights = _noisy(clean, NOISE)
    force_only = fit_friction(_table(*data, sensors=False), _config(weights, sensors=False))
    both = fit_friction(_table(*data), _config(weights))
    r_force = force_only.result.correlation[0, 1]
    r_both = both.result.correlation[0, 1]
    assert abs(r_force) > 0.98
    assert abs(r_both) < 0.95
    # the force rows of the fit with pressures give the force-only correlation again
    assert both.force_only["correlation"][0][1] == pytest.approx(r_force, abs=0.01)
    assert (
        both.result.standard_errors["coefficient"]
        < 0.5 * force_only.result.standard_errors["coefficient"]
    )


def test_fit_friction_command_on_the_shipped_example(tmp_path):
    """The example (make_examples.py: lambda = 3 MN s/m^3, K = 190 MPa, 1 % noise) through
    the command's code path (load_config, read_table, fit_kind, write_outputs): recovered
    within three standard errors and 2 %, fit.json with the force-only correlation and the
    study, material.toml a [friction] table, the plots. Measured: lambda = 3.058e6 +- 5.5e4,
    r = -0.89 (-0.992 force only)."""
    import sys
    import tomllib
    from pathlib import Path

    from smcsim.characterization import fit_kind, load_config, read_table
    from smcsim.characterization.report import write_outputs
    from smcsim.io.schema.tables import MaterialConfig
    from smcsim.rheology.friction import HydrodynamicFriction

    examples = Path(__file__).resolve().parents[1] / "examples" / "characterization"
    sys.path.insert(0, str(examples))
    try:
        import make_examples
    finally:
        sys.path.remove(str(examples))
    templates = Path(__file__).resolve().parents[1] / "src/smcsim/characterization/templates"
    for name in ("fit-friction.toml", "friction.csv"):
        assert (templates / name).read_text() == (examples / name).read_text()
    config, data = examples / "fit-friction.toml", examples / "friction.csv"
    table = read_table(data)
    fitted = fit_kind("friction", table, load_config(config, "friction"))
    paths = write_outputs(fitted, table, tmp_path / "out", str(config))
    r = fitted.result
    assert r.converged and not r.warnings()
    for name in ("coefficient", "bulk_modulus"):
        true = make_examples.FRICTION_TRUE[name]
        assert abs(r.values[name] - true) < 3.0 * r.standard_errors[name], name
    assert abs(r.values["coefficient"] / 3.0e6 - 1.0) < 0.02
    report = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert report["kind"] == "friction"
    assert abs(report["force_only"]["correlation"][0][1]) > 0.98
    assert abs(report["correlation"]["matrix"][0][1]) < 0.95
    assert report["study"]["values"] == [1e6, 2e6, 3e6, 4e6]
    rms = report["study"]["rms_force_residual_N"]
    assert int(np.argmin(rms)) == 2  # the candidate nearest the truth fits best
    material = tomllib.loads((tmp_path / "out" / "material.toml").read_text())
    law = HydrodynamicFriction.model_validate(material["friction"])
    assert law.coefficient == r.values["coefficient"]
    MaterialConfig.model_validate(material["material"])
    assert {p.name for p in paths if p.suffix == ".png"} == {"friction.png", "friction_study.png"}


def test_the_weights_decide_which_data_the_fit_follows(clean):
    """Force data 5 % too high (a miscalibrated load cell), clean pressures: with the force
    weighted 1000 times looser than its scale (``weights.force`` = 1000 x the force's own
    size) the fit follows the pressures and lambda stays within 1 % of the truth; with the
    pressures weighted 1000 times looser it follows the biased force and lambda moves by
    more than 2 %. So each weight divides its own rows (measured: 3.5e-8 and +5.0 %; the
    force rows divided by the pressure weight fail it)."""
    time, gap, force, pressures = clean
    biased = (time, gap, 1.05 * force, pressures)
    scale_f, scale_p = 0.01 * force.max(), 0.01 * pressures.max()
    follows_pressures = fit_friction(_table(*biased), _config((1e3 * scale_f, scale_p))).result
    follows_force = fit_friction(_table(*biased), _config((scale_f, 1e3 * scale_p))).result
    lam = TRUE["coefficient"]
    assert abs(follows_pressures.values["coefficient"] / lam - 1.0) < 0.01
    assert abs(follows_force.values["coefficient"] / lam - 1.0) > 0.02
