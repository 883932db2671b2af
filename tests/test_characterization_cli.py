"""smcsim fit: units, one-line errors for bad data and configs, the outputs of the
command on the shipped examples, the fit-KIND templates and the one-line warnings."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from smcsim.characterization import ConfigError, DataError, load_config, read_table, run_fit
from smcsim.characterization.data import parse_unit
from smcsim.cli import app, commands
from smcsim.io.schema.tables import MaterialConfig

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "characterization"

runner = CliRunner()


@pytest.mark.parametrize(
    ("unit", "quantity", "value_si"),
    [
        ("s", "time", 2.0),
        ("min", "time", 120.0),
        ("h", "time", 7200.0),
        ("K", "temperature", 2.0),
        ("C", "temperature", 275.15),
        ("degC", "temperature", 275.15),
        ("°C", "temperature", 275.15),
        ("m", "length", 2.0),
        ("mm", "length", 2e-3),
        ("um", "length", 2e-6),
        ("Pa", "pressure", 2.0),
        ("kPa", "pressure", 2e3),
        ("MPa", "pressure", 2e6),
        ("GPa", "pressure", 2e9),
        ("N", "force", 2.0),
        ("kN", "force", 2e3),
        ("Pa s", "viscosity", 2.0),
        ("mPa s", "viscosity", 2e-3),
        ("Pa*s", "viscosity", 2.0),
        ("kPa s", "viscosity", 2e3),
        ("1/s", "rate", 2.0),
        ("W/(m K)", "conductivity", 2.0),
        ("W/(m^2 K)", "gap_conductance", 2.0),
    ],
)
def test_units_convert_to_si(unit, quantity, value_si):
    kind, scale, offset = parse_unit(unit)
    assert kind == quantity
    assert 2.0 * scale + offset == pytest.approx(value_si, rel=1e-15)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "data.csv"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("time [s],T1 [F]\n0,1\n", "column 'T1 [F]': unit 'F' does not parse"),
        ("time,T1 [C]\n0,1\n", "column 1 header 'time' has no unit"),
        ("time [s],T1 [C]\n0,1\n1,nan\n", "column 'T1 [C]', row 3: 'nan'"),
        ("time [s],T1 [C]\n0,1\n1,abc\n", "column 'T1 [C]', row 3: 'abc' is not a number"),
        ("time [s],T1 [C]\n0,1\n1\n", "row 3: 1 cells (expected 2"),
    ],
)
def test_bad_data_is_one_line_naming_column_and_row(tmp_path, text, expected):
    with pytest.raises(DataError) as error:
        read_table(_write(tmp_path, text))
    assert expected in str(error.value)
    assert "\n" not in str(error.value)


def _heat_config(tmp_path: Path, sensors: str = "T1 = 0.0\nT2 = 1e-3") -> Path:
    path = tmp_path / "fit.toml"
    path.write_text(
        'kind = "heat"\n[setup]\nthickness = 2e-3\nplate_temperature = 400.0\n'
        f"[sensors]\n{sensors}\n"
    )
    return path


@pytest.mark.parametrize(
    ("text", "sensors", "expected"),
    [
        (
            "time [s],T1 [C],T2 [C]\n0,20,20\n2,30,21\n1,31,22\n",
            "T1 = 0.0\nT2 = 1e-3",
            "column 'time [s]', row 4: time 1.0 s is not after the previous row's 2.0 s",
        ),
        ("time [s],T1 [C]\n0,20\n1,30\n", "T1 = 0.0\nT2 = 1e-3", "column 'T2' is missing"),
        (
            "time [s],T1 [C],T2 [C],T3 [C]\n0,20,20,20\n1,30,21,20\n",
            "T1 = 0.0\nT2 = 1e-3",
            "column 'T3 [C]': unknown column",
        ),
        (
            "time [s],T1 [C],T2 [mm]\n0,20,20\n1,30,21\n",
            "T1 = 0.0\nT2 = 1e-3",
            "column 'T2 [mm]': unit 'mm' is a length, expected a temperature unit",
        ),
    ],
)
def test_data_that_does_not_match_the_config_is_one_line(tmp_path, text, sensors, expected):
    config = _heat_config(tmp_path, sensors)
    with pytest.raises(DataError) as error:
        run_fit("heat", _write(tmp_path, text), config, tmp_path / "out")
    assert expected in str(error.value)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("[setup.extra]\nx = 1\n", "setup.extra: unknown key"),
        ("exclude = ['T7']\n", "exclude names 'T7', which is not a sensor"),
        ("[parameters.conductivity]\nvalue = 5.0\nupper = 1.0\n", "parameters.conductivity"),
    ],
)
def test_bad_configs_are_one_line_naming_the_key(tmp_path, extra, expected):
    text = (
        'kind = "heat"\n'
        + (extra if not extra.startswith("[") else "")
        + "[setup]\nthickness = 2e-3\nplate_temperature = 400.0\n[sensors]\nT1 = 0.0\n"
        + (extra if extra.startswith("[") else "")
    )
    path = tmp_path / "fit.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        load_config(path, "heat")
    assert expected in str(error.value)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("kind", ["heat", "viscosity", "compaction"])  # friction: its own test
def test_fit_command_on_the_shipped_examples(tmp_path, kind):
    out = tmp_path / kind
    result = runner.invoke(
        app,
        [
            "fit",
            kind,
            str(EXAMPLES / f"{kind}.csv"),
            "--config",
            str(EXAMPLES / f"fit-{kind}.toml"),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output
    report = json.loads((out / "fit.json").read_text())
    assert report["converged"] is True
    assert report["data"]["digest"].startswith("sha256:")
    fitted = [k for k, v in report["parameters"].items() if v["fitted"]]
    assert len(report["correlation"]["matrix"]) == len(fitted)
    assert all(report["parameters"][k]["standard_error"] > 0.0 for k in fitted)
    material = MaterialConfig.model_validate(
        tomllib.loads((out / "material.toml").read_text())["material"]
    )
    if kind == "compaction":
        assert material.eos.model == "table"
        assert list(material.eos.pressures) == report["pressures_Pa"]
    if kind == "heat":
        assert material.thermal.conductivity == report["parameters"]["conductivity"]["value"]
    assert list((out / "plots").glob("*.png"))


def _warnings(tmp_path: Path, config: str) -> list[str]:
    path = tmp_path / "fit-heat.toml"
    path.write_text(config)
    result = runner.invoke(
        app,
        [
            "fit",
            "heat",
            str(EXAMPLES / "heat.csv"),
            "--config",
            str(path),
            "--out",
            str(tmp_path / "out"),
        ],
    )
    assert result.exit_code == 0, result.output
    return [line for line in result.output.splitlines() if line.startswith("warning:")]


def test_a_parameter_at_its_bound_and_no_convergence_warn_in_one_line(tmp_path):
    config = (EXAMPLES / "fit-heat.toml").read_text()
    at_bound = config.replace("value = 0.5\n", "value = 0.25\n").replace(
        "upper = 100.0", "upper = 0.3"
    )  # the true value is 0.45
    lines = _warnings(tmp_path, at_bound)
    assert any("conductivity = 0.3 W/(m K) ends at its upper bound" in x for x in lines), lines
    lines = _warnings(tmp_path, config.replace("[fit]\n", "[fit]\nmax_evaluations = 1\n"))
    assert any("the fit did not converge" in line for line in lines), lines
    assert not _warnings(tmp_path, config)


def test_fit_command_errors_are_one_line_with_exit_code_2(tmp_path):
    data = _write(tmp_path, "time [s],T1 [C]\n0,20\n1,nan\n")
    result = runner.invoke(
        app,
        [
            "fit",
            "heat",
            str(data),
            "--config",
            str(_heat_config(tmp_path, "T1 = 0.0")),
            "--out",
            str(tmp_path / "out"),
        ],
    )
    assert result.exit_code == 2
    assert "column 'T1 [C]', row 3" in result.output
    result = runner.invoke(app, ["fit", "stiffness", str(data), "--config", "x.toml"])
    assert result.exit_code == 2
    assert "unknown kind" in result.output


def test_smcsim_new_fit_and_fit_run_from_the_command_line(tmp_path):
    """`smcsim new fit-heat --out DIR` writes the template and its data; `smcsim fit heat`
    on them writes fit.json, material.toml and the plot; `--help` lists `fit`."""
    result = runner.invoke(app, ["new", "fit-heat", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "fit-heat.toml").exists() and (tmp_path / "heat.csv").exists()
    out = tmp_path / "res"
    result = runner.invoke(app, ["fit", "heat", str(tmp_path / "heat.csv"), "--config",
                                 str(tmp_path / "fit-heat.toml"), "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert json.loads((out / "fit.json").read_text())["kind"] == "heat"
    assert (out / "material.toml").exists() and (out / "plots" / "heat.png").stat().st_size > 0
    assert "fit" in runner.invoke(app, ["--help"]).output


@pytest.mark.parametrize("kind", ["heat", "viscosity", "compaction", "friction", "patch"])
def test_new_fit_templates_match_the_examples_and_run(tmp_path, kind, capsys):
    commands.new_fit(f"fit-{kind}", tmp_path)
    for name in (f"fit-{kind}.toml", f"{kind}.csv"):
        assert (tmp_path / name).read_text() == (EXAMPLES / name).read_text()
    with pytest.raises(typer.Exit) as again:
        commands.new_fit(f"fit-{kind}", tmp_path)
    assert again.value.exit_code == 2
    assert "exists" in capsys.readouterr().err
    fitted, _ = run_fit(
        kind, tmp_path / f"{kind}.csv", tmp_path / f"fit-{kind}.toml", tmp_path / "out"
    )
    assert fitted.result.converged


def test_examples_recover_their_generating_parameters(tmp_path):
    """The shipped data were made by make_examples.py with known values: a fit finds them
    within three standard errors (heat, viscosity)."""
    import sys

    sys.path.insert(0, str(EXAMPLES))
    try:
        import make_examples
    finally:
        sys.path.remove(str(EXAMPLES))
    cases = {
        "heat": make_examples.HEAT_TRUE,
        "viscosity": {
            k: getattr(make_examples.VISCOSITY_TRUE, k) for k in ("D1", "A1", "A2", "n", "tau_star")
        },
    }
    for kind, truth in cases.items():
        result = run_fit(
            kind, EXAMPLES / f"{kind}.csv", EXAMPLES / f"fit-{kind}.toml", tmp_path / kind
        )[0]
        for name, true in truth.items():
            value, error = result.result.values[name], result.result.standard_errors[name]
            assert abs(value - true) < 3.0 * error, (kind, name, value, true, error)
    assert np.isfinite(make_examples.compaction_true_eos().pressures).all()
