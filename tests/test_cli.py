"""Command line and case files: outputs, error messages, built-in cases."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from fiberoripy import orientation as reference
from fiberoripy.closures import IBOF_closure
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from smcsim import __version__
from smcsim.cli import app
from smcsim.io.schema import CaseError, builtin_case_names, load_case, parse_case
from smcsim.orientation import jeffery_angle, jeffery_period
from smcsim.simulation import run_orientation_case

runner = CliRunner()


def test_version_and_help():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for command in ("orientation", "demo", "cases"):
        assert command in result.output


def read_history(path):
    with open(path, newline="") as stream:
        rows = list(csv.reader(stream))
    return rows[0], np.array(rows[1:], dtype=float)


def test_orientation_command_writes_results(tmp_path):
    """The issue's example command: history.csv columns, summary.json, plots."""
    out = tmp_path / "run"
    result = runner.invoke(
        app,
        [
            "orientation", "--flow", "shear", "--model", "folgar_tucker", "--ci", "0.01",
            "--closure", "ibof", "--strain", "50", "--outputs", "11", "--out", str(out),
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    header, rows = read_history(out / "history.csv")
    assert header == ["strain", "time_s"] + [f"A{i}{j}" for i in "123" for j in "123"]
    assert rows.shape == (11, 11)
    assert np.allclose(rows[:, 2:].sum(axis=1) - rows[:, 3:].sum(axis=1), rows[:, 2])
    assert np.allclose(rows[:, 2] + rows[:, 6] + rows[:, 10], 1.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"][0]["model"] == "folgar_tucker"
    assert summary["case"]["orientation"]["parameters"] == {"Ci": 0.01}
    assert summary["case"]["flow"]["kind"] == "simple_shear"  # --flow shear: simple shear
    assert (out / "plots" / "orientation.png").stat().st_size > 10_000


def test_orientation_flow_option_takes_both_names_of_simple_shear(tmp_path):
    """--flow shear is the short name of the case files' simple_shear: the same run."""
    histories = []
    for flow in ("shear", "simple_shear"):
        out = tmp_path / flow
        result = runner.invoke(
            app, ["orientation", "--flow", flow, "--strain", "5", "--outputs", "6", "--out",
                  str(out)],
        )  # fmt: skip
        assert result.exit_code == 0, result.output
        histories.append((out / "history.csv").read_text())
    assert histories[0] == histories[1]
    result = runner.invoke(app, ["orientation", "--flow", "sheer", "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert "flow.kind = 'sheer': Input should be 'simple_shear'" in " ".join(result.output.split())


def test_compare_overlays_closures(tmp_path):
    out = tmp_path / "compare"
    result = runner.invoke(
        app,
        [
            "orientation",
            "--strain",
            "5",
            "--outputs",
            "6",
            "--compare",
            "ibof,orw3,hybrid",
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    assert (out / "plots" / "compare.png").is_file()
    assert (out / "history_folgar_tucker_orw3.csv").is_file()
    assert (out / "history_folgar_tucker_hybrid.csv").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert [run["closure"] for run in summary["runs"]] == ["ibof", "orw3", "hybrid"]


def test_compare_models_pass_only_accepted_parameters(tmp_path):
    case = load_case(
        None, {"orientation.parameters.Ci": 0.02, "run.strain": 2.0, "output.count": 3}
    )
    result = run_orientation_case(case, ["jeffery", "rsc"])
    assert [run.parameters for run in result.runs] == [{"Ci": 0.02}, {}, {"Ci": 0.02, "kappa": 1.0}]


@pytest.mark.parametrize("model", ["folgar_tucker", "rsc"])
def test_compare_model_without_interaction_is_refused(tmp_path, model):
    """A --compare model of a Jeffery case receives no Ci, so it would run as Jeffery's
    model under its own name: refused like a case file with that model and no Ci, before
    anything is computed or written."""
    out = tmp_path / "x"
    result = runner.invoke(
        app, ["orientation", "jeffery_orbit", "--compare", f"ibof,{model}", "--out", str(out)]
    )
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert f"--compare {model}" in text
    assert f"model {model!r} with Ci = 0.0" in text and "runs as Jeffery's model" in text
    assert not out.exists()


def test_compare_models_of_a_folgar_tucker_case_run(tmp_path):
    """The same check passes the variants that differ from Jeffery: jeffery itself and rsc
    with the case's Ci."""
    out = tmp_path / "x"
    result = runner.invoke(
        app, ["orientation", "--strain", "2", "--outputs", "3", "--compare", "jeffery,rsc",
              "--out", str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert [run["model"] for run in summary["runs"]] == ["folgar_tucker", "jeffery", "rsc"]


def test_bad_command_line_value_fails_before_computing(tmp_path):
    result = runner.invoke(app, ["orientation", "--strain", "-1", "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert "run.strain = -1.0" in result.output
    assert "greater than 0" in result.output
    assert not (tmp_path / "x").exists()


def test_bad_compare_item_is_reported(tmp_path):
    result = runner.invoke(app, ["orientation", "--compare", "ibofff", "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "neither a closure" in result.output


def test_unknown_key_names_key_and_allowed_keys(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\n[flow]\nkind = "simple_shear"\nrat = 1.0\n')
    with pytest.raises(CaseError, match=r"flow.rat = 1.0: unknown key; allowed keys: kind, rate"):
        load_case(path)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"flow": {"kind": "sheer"}},
            "flow.kind = 'sheer': Input should be 'simple_shear', 'planar_elongation'",
        ),
        ({"flow": {"kind": "shear"}}, "flow.kind = 'shear': renamed: write 'simple_shear'"),
        (
            {"fibers": {"aspect_ratio": 0.5}},
            "fibers.aspect_ratio = 0.5: Input should be greater than 1",
        ),
        ({"orientation": {"model": "rsc", "parameters": {"kappa": 3.0}}}, "kappa = 3.0 is outside"),
        ({"orientation": {"model": "jeffery", "parameters": {"Ci": 0.1}}}, "unexpected parameter"),
        ({"orientation": {"closure": "IBOF"}}, "unknown closure 'IBOF'; allowed: linear"),
        ({"fibers": {"initial_orientation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}, "trace"),
        ({"output": {"count": 1}}, "output.count = 1: Input should be greater than or equal to 2"),
        ({"run": {"outputs": 5}}, "run.outputs = 5: moved to output.count"),
        (
            {"solver": "fit"},
            "solver = 'fit': allowed: orientation, rheometer, flow, bundles, patch",
        ),
        ({"extra": 1}, "extra = 1: unknown key; allowed keys: name, solver, flow"),
    ],
)
def test_case_errors_name_key_value_and_allowed(data, message):
    with pytest.raises(CaseError) as info:
        parse_case(data)
    assert message in str(info.value)


def test_case_models_are_frozen():
    case = parse_case({})
    with pytest.raises(ValueError, match="frozen"):
        case.run.strain = 3.0  # type: ignore[misc]


def test_invalid_toml_and_missing_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("name = \n")
    with pytest.raises(CaseError, match="invalid TOML"):
        load_case(path)
    with pytest.raises(CaseError, match="does not exist"):
        load_case(tmp_path / "missing.toml")
    with pytest.raises(
        CaseError,
        match="built-in cases: bundle_shear, dome_split, dome_split_fibers, jeffery_orbit",
    ):
        load_case("no_such_case")


def test_builtin_cases_are_listed():
    result = runner.invoke(app, ["cases"])
    assert result.exit_code == 0
    for name in builtin_case_names():
        assert name in result.output


ORIENTATION_CASES = [n for n in builtin_case_names() if load_case(n).solver == "orientation"]


@pytest.mark.parametrize("name", ORIENTATION_CASES)
def test_builtin_case_matches_reference(name):
    """Every built-in case at smoke size against fiberoripy's per-point tight solution."""
    case = load_case(name, {"output.count": 11})
    result = run_orientation_case(case)
    function = {
        "folgar_tucker": reference.folgar_tucker_ode,
        "jeffery": reference.jeffery_ode,
        "rsc": reference.rsc_ode,
    }[case.orientation.model]
    from smcsim.orientation import closure as smcsim_closure
    from smcsim.orientation import make_flow

    flow = make_flow(case.flow.function_name, case.flow.rate, case.flow.elongation_rate)
    closure_function = (
        IBOF_closure
        if case.orientation.closure == "ibof"
        else smcsim_closure(case.orientation.closure)
    )
    solution = solve_ivp(
        reference.integrate_ori_ode, (0.0, result.time_s[-1]), case.fibers.initial_tensor().ravel(),
        t_eval=result.time_s, method="DOP853", rtol=1e-11, atol=1e-13,
        args=(lambda t: flow.velocity_gradient, closure_function, function,
              {"xi": case.fibers.xi, **case.orientation.parameters}),
    )  # fmt: skip
    assert np.abs(result.main.A - solution.y.T.reshape(-1, 3, 3)).max() < 1e-6


def test_shear_folgar_tucker_pinned_value():
    """Regression pin of the demo case (FT Ci = 0.01, IBOF, rp = 25 Cox, shear strain 50),
    cross-checked against fiberoripy in test_builtin_case_matches_reference."""
    result = run_orientation_case(load_case("shear_folgar_tucker", {"output.count": 2}))
    assert abs(result.main.A[-1, 0, 0] - 0.7679) < 1e-4


def test_jeffery_orbit_case_follows_the_closed_form():
    """Built-in jeffery_orbit: A22 = cos^2 phi with phi = jeffery_angle (thesis 2.22)."""
    case = load_case("jeffery_orbit")
    result = run_orientation_case(case)
    phi = jeffery_angle(result.time_s, case.flow.rate, case.fibers.equivalent_ratio)
    assert np.abs(result.main.A[:, 1, 1] - np.cos(phi) ** 2).max() < 1e-6
    assert result.time_s[-1] > 2 * jeffery_period(case.flow.rate, case.fibers.equivalent_ratio)


def test_demo_command(tmp_path):
    """`smcsim demo` (what `make demo` runs): press_rheometer_50 with its summary table."""
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "demo")])
    assert result.exit_code == 0, result.output
    assert "press_rheometer_50" in result.output and "max force (kN)" in result.output
    assert (tmp_path / "demo" / "plots" / "rheometer.png").is_file()
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["switch_time_s"] is not None and summary["error"] is None


def test_rheology_trouton_figure(tmp_path):
    """`smcsim rheology --figure trouton` writes the curves of thesis Fig. 2.5 and a plot."""
    result = runner.invoke(app, ["rheology", "--figure", "trouton", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    header, rows = read_history(tmp_path / "trouton.csv")
    assert header[0] == "volume_fraction" and "shaqfeh_fredrickson" in header
    assert np.all(rows[:, 1:] > 3.0) and rows[-1, 1:].max() < 1e3
    assert (tmp_path / "plots" / "trouton.png").stat().st_size > 10_000
    bad = runner.invoke(app, ["rheology", "--figure", "shear", "--out", str(tmp_path)])
    assert bad.exit_code == 2
    assert "--figure = 'shear': unknown figure (expected one of: trouton)" in bad.output


def test_rheometer_command_writes_results(tmp_path):
    """`smcsim rheometer` at smoke size: history with sensor columns, summary, plot."""
    result = runner.invoke(
        app,
        ["rheometer", "press_rheometer_50", "--out", str(tmp_path), "--set", "run.end_time=0.3",
         "--set", "grid.cells=12"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    header, rows = read_history(tmp_path / "history.csv")
    assert header[:4] == ["time_s", "gap_m", "speed_m_s", "force_N"]
    assert header[-1] == "sensor_10_Pa" and rows[-1, 0] == pytest.approx(0.3)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["maximum_force_N"] > 0 and summary["error"] is None
    assert (tmp_path / "plots" / "rheometer.png").is_file()
    assert (tmp_path / "plots" / "press_data.png").is_file()


def test_rheometer_sweep_overlays_runs(tmp_path):
    """--set friction.coefficient=1e6,3e6: one folder per run and an overlay plot; more
    friction, more force."""
    result = runner.invoke(
        app,
        ["rheometer", "linear_compression", "--out", str(tmp_path), "--set", "run.end_time=0.5",
         "--set", "friction={}"],
    )  # fmt: skip
    assert result.exit_code == 2
    result = runner.invoke(
        app,
        ["rheometer", "linear_compression", "--out", str(tmp_path), "--set", "run.end_time=0.5",
         "--set", "fibers.volume_fraction=0,0.01"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    forces = [run["maximum_force_N"] for run in summary["runs"]]
    assert forces[1] > 2 * forces[0]  # 1 % fibers about triple the force (thesis 5.2.3)
    assert (tmp_path / "run_2" / "history.csv").is_file()
    assert (tmp_path / "plots" / "sweep.png").is_file()


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"charge": [{"origin": [0, 0, 0], "size": [0.9, 0.45, 0.005]}]},
            "charge[0].size[0] = 0.9 m: the charge is longer than mold.length = 0.8 m "
            "(expected <= 0.8 m)",
        ),
        (
            {"charge": {"length": 0.3}},
            "charge = {'length': 0.3}: moved to [[charge]] (an array of tables) with origin",
        ),
        ({"mold": {"width": 0.0}}, "mold.width = 0.0: Input should be greater than 0"),
        ({"press": {"max_force": -1.0}}, "press.max_force = -1.0: Input should be greater than 0"),
        ({"friction": {"model": "coulomb"}}, "does not match any of the expected tags"),
        (
            {"sensors": {"positions": [[0.9, 0.2]]}},
            "sensors.positions[0] = (0.9, 0.2) m: outside the mold (expected x in [0, 0.8]",
        ),
        (
            {"sensors": {"positions": [[0.4, 0.5]]}},
            "sensors.positions[0] = (0.4, 0.5) m: outside the mold (expected x in [0, 0.8], "
            "y in [0, 0.45])",
        ),
        ({"sensors": [0.3]}, "sensors = [0.3]: moved to [sensors] positions = [[x, y], ...]"),
        ({"fibers": {"suspension": "pipes", "volume_fraction": 0.9}}, "outside the model's range"),
        ({"run": {"end_time": None}}, "give end_time or final_gap"),
    ],
)
def test_rheometer_case_errors(data, message):
    with pytest.raises(CaseError) as info:
        parse_case({"solver": "rheometer", **data})
    assert message in str(info.value)


def test_rheometer_profile_that_never_closes_is_rejected():
    from smcsim.simulation import build_rheometer_setup

    case = parse_case(
        {"solver": "rheometer", "press": {"profile": [[0.005, 1e-3], [0.004, 0.0]]},
         "run": {"final_gap": 0.003, "end_time": None}}
    )  # fmt: skip
    with pytest.raises(ValueError, match="never reaches the gap"):
        build_rheometer_setup(case)


@pytest.mark.parametrize("name", ["press_rheometer_25", "press_rheometer_50", "press_rheometer_75"])
def test_press_rheometer_cases_run_at_smoke_size(name):
    """Every built-in press rheometer case runs 0.5 s at 10 cells; mass and front sane."""
    from smcsim.simulation import run_rheometer_case

    case = load_case(name, {"run.end_time": 0.5, "grid.cells": 10, "run.time_step": 0.02})
    run = run_rheometer_case([(name, case)])[0]
    assert run.error is None
    summary = run.history.summary
    length, width, thickness = case.stack.size
    assert width == case.mold.width
    expected_mass = case.material.density * length * width * thickness
    assert summary["mass_kg"] == pytest.approx(expected_mass, rel=1e-12)
    assert length < summary["final_front_m"] <= case.mold.length
    assert summary["maximum_force_N"] > 1e5


@pytest.mark.slow
@pytest.mark.parametrize("name", ["press_rheometer_25", "press_rheometer_75"])
def test_other_press_rheometer_cases_run_to_the_end(name):
    """Full 10 s runs of the 25 % and 75 % stacks (about 5 s each): no solver failure, the
    press switches to force control and the front advances beyond 600 mm."""
    from smcsim.simulation import run_rheometer_case

    run = run_rheometer_case([(name, load_case(name))])[0]
    assert run.error is None
    assert run.history.summary["switch_time_s"] is not None
    assert run.history.summary["final_front_m"] > 0.6


def test_press_rheometer_50_runs_through_the_force_controlled_phase():
    """The full built-in case (thesis-like velocity-weakening friction, 50 cells, 10 s):
    no solver failure, the press switches to force control, the front advances beyond
    600 mm and the press never opens. The force from 1 s after the switch: median within
    5 % and 95th percentile within 10 % of 4.4 MN. The stick-slip of the explicit friction
    magnitude makes the path sensitive to rounding (two bitwise-different but equivalent
    codings gave maxima of 9 % and 20 %, the latter with the press stopped at +4 %), so
    the test bounds the distribution, not the single worst step."""
    from smcsim.simulation import run_rheometer_case

    run = run_rheometer_case([("pr50", load_case("press_rheometer_50"))])[0]
    assert run.error is None
    history = run.history
    switch = history.summary["switch_time_s"]
    assert switch is not None
    t, force = history.column("time_s"), history.column("force_N")
    deviation = np.abs(force[t > switch + 1.0] / 4.4e6 - 1)
    assert np.median(deviation) < 0.05
    assert np.percentile(deviation, 95) < 0.10
    assert history.summary["final_front_m"] > 0.6
    assert np.all(history.column("speed_m_s") >= 0.0)
