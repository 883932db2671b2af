"""`smcsim run` for every solver, `check`, `cases`, `new`, the results-folder checks,
Ctrl-C and the one-line errors of the command line."""

from __future__ import annotations

import csv
import json
import os
import re
import tomllib
from importlib import resources

import numpy as np
import pytest
from typer.testing import CliRunner

from smcsim.bundles.drag import RESISTANCE_LAWS
from smcsim.cli import SOLVERS, app, to_toml
from smcsim.cli.progress import _Tracker
from smcsim.cli.run import _first_sentence
from smcsim.io.schema import BUNDLE_FLOWS, builtin_case_names, load_case, parse_case
from smcsim.orientation import CLOSURES, FLOWS, MODELS
from smcsim.orientation.sampling import INITIAL_STATES
from smcsim.rheology.friction import FRICTION_LAWS
from smcsim.rheology.suspension import SUSPENSION_MODELS

runner = CliRunner()


def invoke(*arguments: str):
    return runner.invoke(app, [str(argument) for argument in arguments])


def new_case(tmp_path, solver: str):
    """`smcsim new` of the solver's template into tmp_path; returns the file."""
    result = invoke("new", f"my_{solver}", "--solver", solver, "--out", tmp_path)
    assert result.exit_code == 0, result.output
    return tmp_path / f"my_{solver}.toml"


def history(path):
    with open(path, newline="") as stream:
        rows = list(csv.reader(stream))
    return rows[0], np.array(rows[1:], dtype=float)


def assert_one_line_error(result, *parts: str) -> None:
    """Exit code 2, one line on the output, no traceback, every part in it."""
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith("error: ") and "Traceback" not in result.output
    for part in parts:
        assert part in lines[0], lines[0]


@pytest.mark.parametrize("solver", SOLVERS)
def test_new_template_checks_and_runs_with_its_solver(tmp_path, solver):
    """Each template written by `smcsim new` loads with load_case, passes `smcsim check`
    (whose TOML loads back to the same case) and runs with `smcsim run`, which dispatches
    on its solver and writes history.csv and summary.json."""
    path = new_case(tmp_path, solver)
    case = load_case(path)
    assert case.solver == solver and case.name == f"my_{solver}"
    checked = invoke("check", path)
    assert checked.exit_code == 0, checked.output
    assert parse_case(tomllib.loads(checked.output)) == case
    out = tmp_path / "out"
    result = invoke("run", path, "--out", out)
    assert result.exit_code == 0, result.output
    assert f"my_{solver}" in result.output and str(out) in result.output
    header, rows = history(out / "history.csv")
    assert header[0] in ("time_s", "strain") and len(rows) >= 2
    assert json.loads((out / "summary.json").read_text())
    assert not list(out.glob("run_*"))


def test_templates_name_every_allowed_value():
    """The comments of each template list every registered choice of the keys it shows,
    so a new friction law, closure or model is documented where users start."""
    folder = resources.files("smcsim.cases").joinpath("templates")
    text = {solver: folder.joinpath(f"{solver}.toml").read_text("utf-8") for solver in SOLVERS}
    choices = {
        "flow": [*FRICTION_LAWS, *SUSPENSION_MODELS, *MODELS, *CLOSURES, *INITIAL_STATES,
                 "newtonian", "cross_wlf", "linear", "table", "flat_channel", "flat_box",
                 "ribbed_plate", "dome"],
        "rheometer": [*FRICTION_LAWS, *SUSPENSION_MODELS, *MODELS, *CLOSURES, *INITIAL_STATES,
                      "newtonian", "cross_wlf"],
        "orientation": [*FLOWS, *MODELS, *CLOSURES, *INITIAL_STATES, "cox", "zhang"],
        "bundles": [*BUNDLE_FLOWS, *RESISTANCE_LAWS],
        "patch": ["rectangle", "file", "quad", "triangle", "fiber", "transverse", "fixed"],
    }  # fmt: skip
    for solver, names in choices.items():
        words = set(re.findall(r"[A-Za-z0-9_]+", text[solver]))
        assert f'solver = "{solver}"' in text[solver]
        for name in [*names, *SOLVERS]:
            short = "_" + name.removeprefix("unidirectional_")  # unidirectional_x | _y | _z
            assert name in words or (name.startswith("unidirectional_") and short in words), (
                solver, name,
            )  # fmt: skip


def test_new_refuses_to_overwrite_and_checks_its_arguments(tmp_path):
    path = new_case(tmp_path, "flow")
    path.write_text("# mine\n")
    result = invoke("new", "my_flow", "--solver", "flow", "--out", tmp_path)
    assert_one_line_error(result, f"{path}: exists")
    assert path.read_text() == "# mine\n"
    assert_one_line_error(
        invoke("new", "x", "--solver", "fem", "--out", tmp_path),
        "--solver = 'fem': unknown solver (expected one of orientation, rheometer, flow",
    )
    assert_one_line_error(
        invoke("new", "my case", "--out", tmp_path), "CASE_NAME = 'my case': not a case name"
    )


@pytest.mark.parametrize("name", builtin_case_names())
def test_check_prints_every_builtin_case_resolved(name):
    """`smcsim check NAME` prints TOML that parses back into the same validated case,
    defaults included (e.g. the run table's tolerances)."""
    result = invoke("check", name)
    assert result.exit_code == 0, result.output
    data = tomllib.loads(result.output)
    assert parse_case(data) == load_case(name)
    assert set(data["run"]) >= {key for key, value in load_case(name).run if value is not None}


def test_check_reports_an_invalid_case_on_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('solver = "rheometer"\n[mold]\nwidth = 0.0\n[run]\ncels = 3\n')
    assert_one_line_error(
        invoke("check", path),
        "mold.width = 0.0: Input should be greater than 0; run.cels = 3: unknown key",
    )
    charge = tmp_path / "outside.toml"  # valid schema, but the model it builds is not
    charge.write_text(
        'solver = "flow"\n[mold]\nkind = "flat_box"\nlength = 0.1\n[[charge]]\n'
        "origin = [0.09, 0.0, 0.0]\nsize = [0.03, 0.02, 0.004]\n[run]\nfinal_gap = 0.003\n"
    )
    result = invoke("check", charge)
    assert_one_line_error(result, str(charge))


def test_to_toml_round_trips_tables_arrays_and_special_floats():
    data = {
        "name": 'a "quoted" name',
        "values": [1, 2.5, float("inf"), -1e-300],
        "flag": False,
        "unset": None,
        "table": {"x": (0.0, 1.0), "inline": [{"a": 1, "b": None}], "empty": {}},
        "stack": [{"size": [1.0, 2.0], "nested": {"k": "v"}}, {"size": [3.0, 4.0]}],
        "sweep": {"material.matrix.fracture_energy": [1.0, 2.0]},
    }
    expected = {key: value for key, value in data.items() if key != "unset"}
    expected["table"] = {"x": [0.0, 1.0], "inline": [{"a": 1}], "empty": {}}
    text = to_toml(data)
    assert tomllib.loads(text) == expected
    assert "# unset: unset" in text


def test_cases_lists_solver_and_one_line_each():
    result = invoke("cases")
    assert result.exit_code == 0, result.output
    rows = [line for line in result.output.splitlines() if line.startswith("│")]
    assert len(rows) == len(builtin_case_names())
    for row, name in zip(rows, builtin_case_names(), strict=True):
        cells = [cell.strip() for cell in row.strip("│").split("│")]
        assert cells[:2] == [name, load_case(name).solver]
        assert 10 < len(cells[2]) <= 76


def test_first_sentence_cuts_outside_parentheses():
    text = (
        "Press rheometer (thesis 7.1.4): 800 x 450 mm plaque, stack 0.4 m long (50 % of the "
        "mold) and 0.005 m thick. Second sentence."
    )
    assert _first_sentence(text, width=200) == text.split(". Second")[0] + "."
    short = _first_sentence(text, width=76)
    assert short == "Press rheometer (thesis 7.1.4): 800 x 450 mm plaque, stack 0.4 m long..."


def test_run_sweeps_any_solver_into_numbered_folders(tmp_path):
    """`--set` sweeps: runs in run_1, run_2, ... for every solver, one summary.json naming
    each run's folder and label; a patch case's own [sweep] combines with --set (three
    fracture energies at 20 steps), and a single value is an override (no folders)."""
    out = tmp_path / "orientation"
    result = invoke("run", "shear_folgar_tucker", "--out", out, "--set", "output.count=5",
                    "--set", "orientation.parameters.Ci=0.001,0.01")  # fmt: skip
    assert result.exit_code == 0, result.output
    runs = json.loads((out / "summary.json").read_text())["runs"]
    assert [(r["folder"], r["label"]) for r in runs] == [
        ("run_1", "orientation.parameters.Ci=0.001"), ("run_2", "orientation.parameters.Ci=0.01")
    ]  # fmt: skip
    A11 = [history(out / r["folder"] / "history.csv")[1][-1, 2] for r in runs]
    assert A11[0] > A11[1]  # more rotary diffusion, less alignment
    out = tmp_path / "patch"
    result = invoke("run", "patch_single_element", "--out", out, "--set", "run.steps=20")
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert [r["folder"] for r in summary["runs"]] == ["run_1", "run_2", "run_3"]
    assert summary["sweep"]["run.steps"] == [20.0]
    assert len(history(out / "run_3" / "history.csv")[1]) == 21
    assert (out / "plots" / "sweep.png").stat().st_size > 0
    out = tmp_path / "single"
    result = invoke("run", "jeffery_orbit", "--out", out, "--set", "output.count=3")
    assert result.exit_code == 0, result.output
    assert len(history(out / "history.csv")[1]) == 3 and not list(out.glob("run_*"))


def test_patch_command_numbers_sweep_folders_like_run(tmp_path):
    """`smcsim patch` runs a case's [sweep] (three fracture energies) into run_1, run_2,
    run_3, as `smcsim run` does: the same folders, labels and summary.json."""
    folders = {}
    for command in ("patch", "run"):
        out = tmp_path / command
        result = invoke(command, "patch_single_element", "--out", out, "--set", "run.steps=20")
        assert result.exit_code == 0, result.output
        folders[command] = sorted(path.name for path in out.glob("run_*"))
        assert folders[command] == ["run_1", "run_2", "run_3"]
        assert len(history(out / "run_1" / "history.csv")[1]) == 21
    runs = {c: json.loads((tmp_path / c / "summary.json").read_text())["runs"] for c in folders}
    assert [(r["folder"], r["label"]) for r in runs["patch"]] == [
        (r["folder"], r["label"]) for r in runs["run"]
    ]


def test_patch_run_restarts_from_its_checkpoints(tmp_path):
    """A patch case (three sweep runs) run, then continued with --restart: each run resumes
    from its newest checkpoint and ends with the same history."""
    out = tmp_path / "patch"
    assert invoke("run", "patch_single_element", "--out", out).exit_code == 0
    before = (out / "run_1" / "history.csv").read_text()
    result = invoke("run", "patch_single_element", "--out", out, "--restart")
    assert result.exit_code == 0, result.output
    assert (out / "run_1" / "history.csv").read_text() == before


BUNDLE_COLUMNS = ("bundle_dt_s", "bundle_steps", "contact_pairs", "A_xx", "A_yy", "drag_x_N",
                  "uncovered_nodes")  # fmt: skip
"""Columns of the bundles in the history of a coupled run (after the flow's)."""


def test_run_of_a_flow_case_with_bundles_runs_them_with_the_flow(tmp_path):
    """`smcsim run linear_compression_bundles` (a flow case with a [bundles] table) runs
    the coupled run: fields.pvd and bundles.pvd, one history.csv of the flow's columns and
    the bundles', the bundles' numbers under "bundles" in summary.json and the bundle count
    in the table; the plug flow turns the planar isotropic bundles towards x. Stopped after
    15 steps (checkpoint at step 10) and continued with --restart, the run ends with the
    uninterrupted run's history (rtol 1e-6, the flow solver's tolerance; the total drag
    on the free bundles cancels to round-off, a few 1e-9 N, compared with atol 1e-8 N),
    but for the solver's iteration counts (the first step after the restart solves from
    another Krylov start)."""
    out = tmp_path / "reference"
    result = invoke("run", "linear_compression_bundles", "--out", out)
    assert result.exit_code == 0, result.output
    assert (out / "fields.pvd").is_file() and (out / "bundles.pvd").is_file()
    header, rows = history(out / "history.csv")
    assert header[:2] == ["time_s", "gap_m"] and "picard_converged" in header
    assert set(BUNDLE_COLUMNS) <= set(header) and "dt_s" not in header
    summary = json.loads((out / "summary.json").read_text())
    count = summary["bundles"]["bundle_count"]
    assert count > 10 and summary["steps"] == len(rows) - 1 and summary["error"] is None
    assert re.search(rf"│ linear_compression_bundles │ .* │ +{count} │", result.output), (
        result.output
    )
    assert "bundles" in result.output.split("┃ run")[1].splitlines()[0]
    A_xx = rows[:, header.index("A_xx")]
    assert A_xx[-1] > A_xx[0] + 0.05
    assert rows[-1, header.index("gap_m")] == pytest.approx(0.0035, rel=1e-9)

    restarted = tmp_path / "restarted"
    every_10 = ("--set", "output.checkpoint_interval=10")
    stopped = invoke("run", "linear_compression_bundles", "--out", restarted, *every_10,
                     "--set", "run.max_steps=15")  # fmt: skip
    assert stopped.exit_code == 0, stopped.output
    assert len(history(restarted / "history.csv")[1]) == 16
    assert (restarted / "checkpoints" / "checkpoint_000010.h5").is_file()
    result = invoke("run", "linear_compression_bundles", "--out", restarted, *every_10,
                    "--restart")  # fmt: skip
    assert result.exit_code == 0, result.output
    resumed_header, resumed = history(restarted / "history.csv")
    assert resumed_header == header and resumed.shape == rows.shape
    for index, name in enumerate(header):
        if name in ("picard_iterations", "krylov_iterations"):  # solver work, not state
            continue
        atol = 1e-8 if name.startswith("drag_") else 0.0
        np.testing.assert_allclose(resumed[:, index], rows[:, index], rtol=1e-6, atol=atol,
                                   err_msg=name)  # fmt: skip
    assert (restarted / "bundles.pvd").read_text().count("<DataSet") == (
        out / "bundles.pvd"
    ).read_text().count("<DataSet")


def test_sweep_of_a_flow_case_with_bundles_runs_each_coupled(tmp_path):
    """`--set run.final_gap=...` sweeps a coupled case like any flow case: run_1, run_2,
    each with bundles.pvd and the bundles' columns, and summary.json with each run's
    bundles; the table has the bundle count of each run."""
    out = tmp_path / "sweep"
    result = invoke("run", "linear_compression_bundles", "--out", out,
                    "--set", "run.final_gap=0.0045,0.004")  # fmt: skip
    assert result.exit_code == 0, result.output
    runs = json.loads((out / "summary.json").read_text())["runs"]
    assert [(r["folder"], r["final_gap_m"]) for r in runs] == [
        ("run_1", pytest.approx(0.0045)), ("run_2", pytest.approx(0.004))
    ]  # fmt: skip
    for run in runs:
        folder = out / run["folder"]
        assert (folder / "bundles.pvd").is_file()
        header, rows = history(folder / "history.csv")
        assert set(BUNDLE_COLUMNS) <= set(header) and len(rows) == run["steps"] + 1
        count = run["bundles"]["bundle_count"]
        label = re.escape(run["label"])
        assert re.search(rf"│ {label} +│ .* │ +{count} │", result.output), result.output


def test_orientation_run_restarts_from_its_checkpoint(tmp_path):
    """An orientation run (in the loop since its checkpoints exist) restarted with
    --restart from its newest checkpoint ends with the uninterrupted history; without a
    checkpoint --restart is refused with one line."""
    refused = invoke("run", "shear_folgar_tucker", "--out", tmp_path / "none", "--restart")
    assert refused.exit_code == 2 and "--restart: no checkpoint" in refused.output
    args = ("--set", "output.count=61", "--set", "output.checkpoint_interval=20",
            "--set", "run.strain=10")  # fmt: skip
    full = invoke("run", "shear_folgar_tucker", "--out", tmp_path / "full", *args)
    assert full.exit_code == 0, full.output
    out = tmp_path / "r"
    assert invoke("run", "shear_folgar_tucker", "--out", out, *args).exit_code == 0
    (out / "history.csv").unlink()
    (out / "checkpoints" / "checkpoint_000060.h5").unlink(missing_ok=True)
    again = invoke("run", "shear_folgar_tucker", "--out", out, "--restart", *args)
    assert again.exit_code == 0, again.output
    assert (out / "history.csv").read_text() == (tmp_path / "full" / "history.csv").read_text()


def test_rheometer_run_restarts_from_its_checkpoint(tmp_path):
    """A 1D run stopped early (end time 2.05 s: checkpoints at steps 100 and 200) and
    continued to 3 s with --restart ends with the history of the uninterrupted 3 s run.
    (The checkpoint must be of a step the longer run takes too: a step cut short to end
    the shorter run at 2 s exactly would not be.)"""
    out, reference = tmp_path / "r", tmp_path / "reference"
    full = ["--set", "run.end_time=3.0"]
    assert invoke("run", "press_rheometer_50", "--out", reference, *full).exit_code == 0
    assert invoke("run", "press_rheometer_50", "--out", out, "--set", "run.end_time=2.05"
                  ).exit_code == 0  # fmt: skip
    result = invoke("run", "press_rheometer_50", "--out", out, "--restart", *full)
    assert result.exit_code == 0, result.output
    assert (out / "history.csv").read_text() == (reference / "history.csv").read_text()


@pytest.mark.parametrize(
    "command",
    [
        ["run", "jeffery_orbit"],
        ["run", "patch_single_element"],
        ["rheometer", "linear_compression"],
        ["bundles", "bundle_shear"],
        ["patch", "patch_single_element"],
        ["orientation", "--strain", "1"],
        ["demo"],
        ["rheology", "--figure", "trouton"],
        ["new", "x"],
    ],
)
def test_out_that_is_a_file_is_refused_before_computing(tmp_path, command):
    target = tmp_path / "results.txt"
    target.write_text("keep")
    assert_one_line_error(invoke(*command, "--out", target), f"--out = '{target}': is a file")
    assert target.read_text() == "keep" and sorted(tmp_path.iterdir()) == [target]


def test_out_that_is_not_writable_is_refused_before_computing(tmp_path, monkeypatch):
    """os.access decides (root may write anywhere, so the folder's mode alone cannot
    show it here): a folder that denies writing fails before the run starts."""
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access

    def access(path, mode, *args, **kwargs):
        return False if str(path) == str(locked) else real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)
    for command in (["run", "linear_compression"], ["run", "bundle_shear"]):
        result = invoke(*command, "--out", locked / "run")
        assert_one_line_error(result, f"--out = '{locked / 'run'}'", "is not writable")
    assert list(locked.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_out_in_a_read_only_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert_one_line_error(invoke("run", "jeffery_orbit", "--out", locked), "not writable")
    finally:
        locked.chmod(0o700)


def interrupt_at(monkeypatch, stop: float) -> None:
    """Make the progress report raise KeyboardInterrupt (Ctrl-C) once a run reports a
    time of ``stop`` s or later."""
    update = _Tracker.update

    def interrupting(self, index, time, *args, **kwargs):
        update(self, index, time, *args, **kwargs)
        if time >= stop * (1 - 1e-9):
            raise KeyboardInterrupt

    monkeypatch.setattr(_Tracker, "update", interrupting)


def test_ctrl_c_names_the_folder_and_the_restart_that_continues(tmp_path, monkeypatch):
    """A bundle run (10 steps, checkpoints every 2) interrupted at step 4 exits with 130
    and one line naming the time, the folder and the restart command (after the progress
    lines, the output not being a terminal); `--restart`
    completes it: every row's time, step count and orientation and the whole last row
    are those of an uninterrupted run."""
    path = new_case(tmp_path, "bundles")
    text = path.read_text()
    edited = text.replace("checkpoint_interval = 200", "checkpoint_interval = 2").replace(
        "\ninterval = 0.05", "\ninterval = 0.01"
    )
    assert "\ninterval = 0.01 " in edited and "\ncheckpoint_interval = 2 " in edited
    path.write_text(edited)
    reference = invoke("run", path, "--out", tmp_path / "reference")
    assert reference.exit_code == 0, reference.output
    out = tmp_path / "out"
    with monkeypatch.context() as patch:
        interrupt_at(patch, 0.02)
        result = invoke("run", path, "--out", out)
    assert result.exit_code == 130, result.output
    *progress, last = result.output.strip().splitlines()
    assert progress and all(line.startswith("my_bundles: ") for line in progress), progress
    assert last == (
        f"interrupted at t = 0.02 s; results so far in {out} (smcsim run {path} --out {out} "
        "--restart continues from the last checkpoint)"
    )
    result = invoke("run", path, "--out", out, "--restart")
    assert result.exit_code == 0, result.output
    header, expected = history(tmp_path / "reference" / "history.csv")
    _, restarted = history(out / "history.csv")
    state = [header.index(name) for name in ("time_s", "steps", "A_xx", "A_yy", "A_xy")]
    np.testing.assert_allclose(restarted[:, state], expected[:, state], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(restarted[-1], expected[-1], rtol=1e-12, atol=1e-15)


def test_ctrl_c_in_a_rheometer_run_keeps_its_history(tmp_path, monkeypatch):
    """A 1D run interrupted at 0.1 s: the one-line message with the --restart hint, and
    the history of its 21 rows (0 ... 0.1 s every 5 ms) written."""
    interrupt_at(monkeypatch, 0.1)
    out = tmp_path / "r"
    result = invoke("run", "linear_compression", "--out", out, "--set", "run.end_time=0.5")
    assert result.exit_code == 130, result.output
    assert re.fullmatch(
        rf"interrupted at t = 0.1 s; results so far in {re.escape(str(out))} \(smcsim run "
        rf"linear_compression --out {re.escape(str(out))} --restart continues from the last "
        r"checkpoint\)",
        result.output.strip().splitlines()[-1],
    ), result.output
    _, rows = history(out / "history.csv")
    assert rows[-1, 0] == pytest.approx(0.1) and len(rows) == 21


def test_errors_are_one_line_with_exit_code_2(tmp_path):
    assert_one_line_error(invoke("run", "no_such_case"), "'no_such_case' is neither")
    assert_one_line_error(
        invoke("run", "linear_compression", "--set", "grid.cells"), "--set = 'grid.cells': not KEY="
    )
    assert_one_line_error(
        invoke("run", "linear_compression", "--out", tmp_path, "--set", "grid.cells=1,12"),
        "grid.cells = 1.0: Input should be greater than or equal to 2",
    )
    assert not list(tmp_path.iterdir())  # every sweep run is validated before the first runs
    assert_one_line_error(  # a key of the old case language names its new place
        invoke("run", "linear_compression", "--out", tmp_path, "--set", "run.cells=12"),
        "invalid case built-in case 'linear_compression': run.cells = 12.0: moved to grid.cells",
    )
    assert not list(tmp_path.iterdir())
    assert_one_line_error(
        invoke("bundles", "linear_compression"),
        "'linear_compression' is a 'rheometer' case; smcsim bundles needs a bundles case",
    )
    path = tmp_path / "two.toml"
    path.write_text('solver = "rheometer"\n[mold]\nwidth = 0.0\n[grid]\ncells = 1\n')
    assert_one_line_error(
        invoke("run", path),
        f"invalid case {path}: mold.width = 0.0: Input should be greater than 0; grid.cells = 1: "
        "Input should be greater than or equal to 2",
    )
    path.write_text('solver = "bundles"\n')  # square brackets are text, not markup
    assert_one_line_error(invoke("run", path), "give at least one [[line]] bundle or one [[stack]]")


def test_case_warnings_print_one_line_each(monkeypatch, capsys):
    """A case's CaseWarning (e.g. every bundle cut) reaches the user as one stderr line
    ``warning: ...``, not Python's two-line warning with the source line."""
    import warnings

    from smcsim.cli import common
    from smcsim.io.schema import CaseWarning, load_case

    def warned(name, overrides=None):
        warnings.warn("stack[0].length = 0.08 m: every bundle is cut", CaseWarning, stacklevel=1)
        return load_case(name, overrides)

    monkeypatch.setattr(common, "load_case", warned)
    assert common._load("jeffery_orbit").name == "jeffery_orbit"
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == ["warning: stack[0].length = 0.08 m: every bundle is cut"]


def test_set_takes_toml_arrays_as_single_values(tmp_path):
    """`--set KEY=[a, b, c]` is one value (a list), however many commas it holds; arrays
    separated by commas are a sweep; a broken array is a one-line error. A flow case runs
    with a grid spacing given this way."""
    from smcsim.cli.sweep import _parse_sweep

    assert _parse_sweep(["grid.spacing=[4e-3, 4e-3, 1e-3]"]) == {
        "grid.spacing": [[4e-3, 4e-3, 1e-3]]
    }
    assert _parse_sweep(["grid.spacing=[1, 2],[3, 4]", "a=1,b"]) == {
        "grid.spacing": [[1, 2], [3, 4]], "a": [1.0, "b"]
    }  # fmt: skip
    out = tmp_path / "coarse"
    result = invoke("run", "square_stack", "--out", out, "--set", "run.end_time=0.05",
                    "--set", "grid.spacing=[5e-3, 5e-3, 2.5e-3]")  # fmt: skip
    assert result.exit_code == 0, result.output
    assert json.loads((out / "summary.json").read_text())["grid_spacing_m"] == [5e-3, 5e-3, 2.5e-3]
    assert_one_line_error(
        invoke("run", "square_stack", "--out", out, "--set", "grid.spacing=[5e-3, 5e-3"),
        "not a TOML array",
    )
