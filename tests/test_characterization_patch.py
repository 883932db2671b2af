"""Verification of smcsim fit patch (kind 5, thesis 7.2): bias-extension curves of the UD
patch model (the one smcsim runs, the built-in ``patch_bias_extension`` case) with known
matrix shear modulus and viscosity plus Gaussian force noise of a stated level are fitted
back within three standard errors, and the standard errors shrink with the noise.

Reduction (so that one forward run takes about 0.15 s): 12.3 x 13.3 mm elements (78 quads
instead of the case's 4 mm, 800 quads; the matrix fracture energy raised to 3 kJ/m^2 so
that the coarse mesh passes the snap-back check), 8 steps per run, each curve ended at
0.6 mm, before the matrix damage starts. Two curves, 500 and 50 mm/min, 12 rows each."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.characterization import fit_kind
from smcsim.characterization.config import PatchConfig
from smcsim.characterization.data import Column, DataError, Table
from smcsim.characterization.patch import case_data, run_case, run_curve

TRUE = {"shear_modulus": 2.5e8, "viscosity": 3.0e6}
SPEEDS = (500.0 / 6e4, 50.0 / 6e4)  # m/s
DISPLACEMENT = np.linspace(0.05e-3, 0.6e-3, 12)
SETUP = {"element_size": 0.0125, "steps": 8}
MATERIAL = {"matrix": {"fracture_energy": 3.0e3}}


def _curves(values) -> list[np.ndarray]:
    data = case_data(None)
    return [
        run_curve(
            run_case(
                data, values, displacement=DISPLACEMENT[-1], speed=v, material=MATERIAL, **SETUP
            ),
            DISPLACEMENT,
        )[0]
        for v in SPEEDS
    ]


def _table(forces, displacement=DISPLACEMENT) -> Table:
    table = Table(path="synthetic.csv", digest="sha256:-")
    n = displacement.size
    columns = {
        "run": ("dimensionless", np.repeat(np.arange(1, len(forces) + 1), n)),
        "displacement": ("length", np.tile(displacement, len(forces))),
        "force": ("force", np.concatenate(forces)),
    }
    for name, (quantity, values) in columns.items():
        table.columns[name] = Column(name, "SI", quantity, np.asarray(values, dtype=float))
    table.line_numbers = list(range(2, 2 + n * len(forces)))
    return table


def _config(weight: float, **extra) -> PatchConfig:
    return PatchConfig.model_validate(
        {
            "kind": "patch",
            "runs": [{"run": k + 1, "speed": v} for k, v in enumerate(SPEEDS)],
            "setup": SETUP,
            "material": MATERIAL,
            "weights": {"force": weight},
            "parameters": {
                "shear_modulus": {"value": 1.5e8, "lower": 1e6, "upper": 1e10},
                "viscosity": {"value": 1.0e6, "lower": 0.0, "upper": 1e9},
            },
        }
        | extra
    )


@pytest.fixture(scope="module")
def clean():
    return _curves(TRUE)


def test_the_fit_recovers_the_shear_modulus_and_viscosity_and_the_errors_shrink(clean):
    """Noise 2 N and 0.5 N, seed 7 (the same draw, scaled), from a start of 0.15 GPa and
    1e6 Pa s. Measured: 2 N gives G_M = 0.2443 GPa (SE 2.45 MPa, 2.3 SE from the truth)
    and eta_M = 3.157e6 Pa s (SE 1.47e5, 1.1 SE); 0.5 N gives 0.2486 GPa (SE 0.61 MPa)
    and 3.039e6 Pa s (SE 3.7e4), the same distances in SE; the standard errors shrink
    4.0 times with the noise. Breaking the fit's forward call (G_M x 1.05, or eta_M x 1.2,
    inside the model) fails the three-SE check."""
    base = np.random.default_rng(7).normal(0.0, 1.0, (len(SPEEDS), DISPLACEMENT.size))
    errors = {}
    for noise in (2.0, 0.5):
        forces = [f + noise * e for f, e in zip(clean, base, strict=True)]
        fitted = fit_kind("patch", _table(forces), _config(noise))
        r = fitted.result
        assert r.converged and not any(r.at_bound.values())
        for name, true in TRUE.items():
            se = r.standard_errors[name]
            assert abs(r.values[name] - true) < 3.0 * se, (noise, name, r.values[name], se)
        assert fitted.max_matrix_damage == 0.0
        errors[noise] = r.standard_errors
    for name in TRUE:
        assert errors[0.5][name] < 0.5 * errors[2.0][name]


def test_the_case_must_be_at_a_temperature_of_the_material_data(tmp_path, clean):
    assert case_data(None)["temperature"] == 293.15
    path = tmp_path / "case.toml"
    source = (
        "\n".join(
            line if not line.startswith("temperature") else "temperature = 313.15"
            for line in _builtin_text().splitlines()
        )
        + "\n"
    )
    path.write_text(source)
    config = _config(1.0, setup=SETUP | {"case": str(path)})
    with pytest.raises(DataError, match=r"matrix properties are given at 293\.15 K"):
        fit_kind("patch", _table(clean), config)


def test_displacements_must_increase_within_a_run(clean):
    backwards = DISPLACEMENT.copy()
    backwards[5] = backwards[3]
    with pytest.raises(DataError, match=r"column 'displacement', row 7: .* does not increase"):
        fit_kind("patch", _table(clean, backwards), _config(1.0))


def _builtin_text() -> str:
    from pathlib import Path

    import smcsim.cases

    return (Path(smcsim.cases.__file__).parent / "patch_bias_extension.toml").read_text()
