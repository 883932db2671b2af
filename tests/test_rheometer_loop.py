"""The 1D press rheometer in the one simulation loop (smcsim.simulation.rheometer): the
same rows as :func:`smcsim.rheometer.model.simulate` (one step implementation), a restart
from a checkpoint equal to the uninterrupted run, Ctrl-C and a solver failure keep the
history so far.

The case is press_rheometer_50 at 10 cells and 0.02 s steps: the press switches to force
control at 1.1 s (1.4 s with the thesis press stiffness 2.2e10 N/m), so a restart from the
checkpoint at step 100 (t = 2 s) must restore the controller's integral and damping terms."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from smcsim.io.checkpoint import latest_checkpoint
from smcsim.io.schema import load_case
from smcsim.rheometer import model as rheometer_model
from smcsim.rheometer.model import simulate
from smcsim.simulation.rheometer import (
    CHECKPOINT_INTERVAL,
    build_rheometer_setup,
    run_rheometer_case,
)

SMALL = {"grid.cells": 10, "run.time_step": 0.02}
STIFF = {"press.stiffness": 2.2e10}


def small_case(end_time: float, **changes):
    return load_case("press_rheometer_50", {**SMALL, "run.end_time": end_time, **changes})


def read_history(path) -> np.ndarray:
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    return np.array(rows[1:], dtype=float)


def test_loop_rows_equal_simulate_and_sweeps_write_one_folder_per_run(tmp_path):
    """Each run of a two-case sweep (rigid, and a press of 2.2e10 N/m) writes
    ``run_<k>/history.csv`` with one row at t = 0 and one per step, equal to the rows of
    ``simulate`` on the same setup (bit for bit: the loop and simulate take the same
    :class:`RheometerStepper` steps), the same summary numbers, and a checkpoint every
    100 steps."""
    cases = [
        ("rigid", small_case(2.2)),
        ("compliant", small_case(2.2, **STIFF)),
    ]
    runs = run_rheometer_case(cases, out=tmp_path)
    for k, (run, (_, case)) in enumerate(zip(runs, cases, strict=True)):
        reference = simulate(build_rheometer_setup(case))
        folder = tmp_path / f"run_{k + 1}"
        assert run.error is None and run.out == folder
        expected = reference.table()[1]
        assert expected.shape[0] == reference.summary["steps"] + 1 == 111
        np.testing.assert_array_equal(run.history.table()[1], expected)
        np.testing.assert_allclose(read_history(folder / "history.csv"), expected, rtol=1e-15)
        assert run.history.summary == reference.summary
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["steps"] == 110 and summary["label"] == run.label
        assert summary["maximum_force_N"] == reference.summary["maximum_force_N"]
        assert latest_checkpoint(folder / "checkpoints").name == "checkpoint_000100.h5"
        assert (folder / "plots" / "rheometer.png").is_file()


@pytest.mark.parametrize(
    ("changes", "rows"),
    [({}, 121), ({**STIFF, "run.final_gap": 0.0034}, 123)],
    ids=["rigid", "compliant_to_final_gap"],
)
def test_restart_reproduces_the_uninterrupted_run(tmp_path, changes, rows):
    """A run stopped at 2.2 s and restarted with end_time = 2.4 s resumes at the checkpoint
    of step 100 (t = 2 s, after the switch to force control) and gives the rows and
    summary of the uninterrupted 2.4 s run (rows to 1e-10 relative; the state is
    restored exactly, so they are equal). With press compliance, run to a final gap of
    3.4 mm (reached at 2.37 s), the checkpoint must also restore the true gap and the true
    closing speed, from which the steps to the final gap are found."""
    full = run_rheometer_case([("run", small_case(2.4, **changes))])[0]
    run_rheometer_case([("run", small_case(2.2, **changes))], out=tmp_path)
    assert latest_checkpoint(tmp_path / "checkpoints").name == "checkpoint_000100.h5"
    seen = []
    again = run_rheometer_case(
        [("run", small_case(2.4, **changes))], out=tmp_path, restart=True,
        progress=lambda index, time, gap: seen.append(time),
    )[0]  # fmt: skip
    assert CHECKPOINT_INTERVAL == 100
    assert seen[0] == pytest.approx(2.0, abs=1e-9)  # resumed, not recomputed from t = 0
    switch = full.history.summary["switch_time_s"]
    assert switch is not None and switch < 2.0
    expected = full.history.table()[1]
    assert expected.shape == (rows, 19)
    np.testing.assert_allclose(again.history.table()[1], expected, rtol=1e-10, atol=0)
    np.testing.assert_allclose(read_history(tmp_path / "history.csv"), expected, rtol=1e-10)
    assert again.history.summary == full.history.summary


def test_interrupted_sweep_keeps_its_history_and_restarts(tmp_path):
    """Ctrl-C (a KeyboardInterrupt from the progress callback at t = 0.5 s of the second
    run of a two-run sweep) re-raises; run_1/ holds the whole first run, run_2/history.csv
    the rows t = 0 ... 0.5 s of the uninterrupted run and a summary whose error says where
    it stopped. Neither run reached a checkpoint (50 steps), so restarting the sweep
    starts both afresh and completes them."""
    cases = [("first", small_case(1.0)), ("second", small_case(1.0, **{"grid.cells": 12}))]
    full = [simulate(build_rheometer_setup(case)).table()[1] for _, case in cases]

    def stop(index, time, gap):
        if index == 1 and time >= 0.5 - 1e-9:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match=r"interrupted at t = 0\.5 s"):
        run_rheometer_case(cases, out=tmp_path, progress=stop)
    np.testing.assert_allclose(read_history(tmp_path / "run_1" / "history.csv"), full[0])
    rows = read_history(tmp_path / "run_2" / "history.csv")
    assert rows.shape == (26, 19)
    np.testing.assert_allclose(rows, full[1][:26], rtol=1e-15)
    summary = json.loads((tmp_path / "run_2" / "summary.json").read_text())
    assert summary["error"] == "interrupted at t = 0.5 s"
    assert summary["steps"] == 25
    runs = run_rheometer_case(cases, out=tmp_path, restart=True)
    for k, run in enumerate(runs):
        assert run.error is None
        np.testing.assert_allclose(read_history(tmp_path / f"run_{k + 1}" / "history.csv"),
                                   full[k], rtol=1e-15)  # fmt: skip


def test_solver_failure_keeps_the_results(tmp_path, monkeypatch):
    """A step that cannot be solved (every Newton solve from t = 0.3 s fails, halved ten
    times) ends the run with its error: the run returns the rows to t = 0.3 s (those of
    the uninterrupted run), history.csv and summary.json hold them and the error, and a
    checkpoint of the last state is written, from which a restart (the solver mended)
    gives the uninterrupted run."""
    full = simulate(build_rheometer_setup(small_case(1.0))).table()[1]
    solve = rheometer_model._advance

    def failing(s, state, masses, dt, counts):
        return None if state.time >= 0.3 - 1e-9 else solve(s, state, masses, dt, counts)

    monkeypatch.setattr(rheometer_model, "_advance", failing)
    run = run_rheometer_case([("run", small_case(1.0))], out=tmp_path)[0]
    assert "did not converge at t = 0.3 s" in run.error
    np.testing.assert_array_equal(run.history.table()[1], full[:16])
    np.testing.assert_allclose(read_history(tmp_path / "history.csv"), full[:16], rtol=1e-15)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "did not converge" in summary["error"] and summary["steps"] == 15
    assert latest_checkpoint(tmp_path / "checkpoints").name == "checkpoint_000015.h5"
    monkeypatch.undo()
    again = run_rheometer_case([("run", small_case(1.0))], out=tmp_path, restart=True)[0]
    assert again.error is None
    np.testing.assert_allclose(again.history.table()[1], full, rtol=1e-10, atol=0)
