"""The patch run in the one simulation loop: a restart from a checkpoint reproduces the
uninterrupted run, an interrupted run (Ctrl-C) keeps its history, and a run whose solver
fails keeps its results and raises the loop's error type."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smcsim.io.checkpoint import latest_checkpoint
from smcsim.io.results import ResultsFolderError
from smcsim.io.schema import load_case
from smcsim.patches import PatchModel, PatchSolverError
from smcsim.simulation.loop import SimulationError
from smcsim.simulation.patch import (
    HISTORY_COLUMNS,
    PatchRunError,
    patch_simulation,
    run_patch_case,
)

BIAS = {"run.end_time": 0.36, "run.steps": 18, "output.count": 4, "mesh.element_size": 0.0078}
"""The bias-extension case to 3 mm in 18 steps on 21 x 10 quads: the stitching and the
matrix damage (Newton iterations, viscous strain and damage carried from step to step)."""


def history(folder) -> np.ndarray:
    return np.genfromtxt(folder / "history.csv", delimiter=",", skip_header=1, ndmin=2)


def datasets(folder) -> list[str]:
    text = (folder / "fields.pvd").read_text()
    return [line.split('file="')[1].split('"')[0] for line in text.splitlines() if "file=" in line]


def test_restart_from_a_checkpoint_reproduces_the_uninterrupted_run(tmp_path):
    """Stopped after 12 of 18 steps (checkpoints at steps 5 and 10), restarted: the
    history (every column, every step), the summary numbers and the VTU files listed in
    fields.pvd equal those of the uninterrupted run. A restart with another end_time
    (another step end_time / steps) is refused before any output is touched."""
    case = load_case("patch_bias_extension", BIAS)
    (reference,) = run_patch_case(case, tmp_path / "reference")
    stopped = patch_simulation(case, tmp_path / "restarted", checkpoint_interval=5, max_steps=12)
    first = stopped.run()
    assert len(first.rows) == 13
    assert latest_checkpoint(tmp_path / "restarted" / "checkpoints").name.endswith("10.h5")
    resumed = patch_simulation(case, tmp_path / "restarted", checkpoint_interval=5,
                               restart=True).run()  # fmt: skip
    assert resumed.rows[-1][0] == pytest.approx(0.36)
    assert reference.history[:, 8].sum() > 2 * len(reference.history)  # Newton iterated
    assert reference.summary["max_stitching_damage"] > 0.5
    np.testing.assert_allclose(np.array(resumed.rows), reference.history, rtol=1e-12, atol=0)
    np.testing.assert_allclose(history(tmp_path / "restarted"), reference.history, rtol=1e-12)
    for key in ("max_force_N", "external_work_J", "newton_iterations", "steps", "final_time_s"):
        assert resumed.summary[key] == pytest.approx(reference.summary[key], rel=1e-12)
    assert datasets(tmp_path / "restarted") == datasets(tmp_path / "reference")
    assert datasets(tmp_path / "reference") == [f"fields/patch_{k:04d}.vtu" for k in (0, 6, 12, 18)]
    longer = load_case("patch_bias_extension", BIAS | {"run.end_time": 0.72})
    written = (tmp_path / "restarted" / "history.csv").read_text()
    with pytest.raises(ResultsFolderError, match="expected the end_time and steps"):
        patch_simulation(longer, tmp_path / "restarted", restart=True).run()
    assert (tmp_path / "restarted" / "history.csv").read_text() == written


def test_interrupted_sweep_keeps_its_history_and_restarts(tmp_path):
    """The single-element sweep (three fracture energies, 400 steps each, a checkpoint
    every 50), interrupted by Ctrl-C in its second run at t = 1.2 s: that run's
    history.csv holds every step so far (equal to the uninterrupted run's first 241
    rows) and its summary says where it stopped; restart=True finishes the first run from
    its last checkpoint, the second from step 200 and starts the third: every history
    equals the uninterrupted sweep's."""
    case = load_case("patch_single_element")
    reference = run_patch_case(case, tmp_path / "reference")

    def interrupt(label: str, time: float, end: float) -> None:
        if label == "fracture_energy=25000" and time >= 1.2 - 1e-9:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match="results so far"):
        run_patch_case(case, tmp_path / "sweep", progress=interrupt)
    kept = history(tmp_path / "sweep" / "run_2")
    assert len(kept) == 241
    np.testing.assert_array_equal(kept, history(tmp_path / "reference" / "run_2")[:241])
    summary = json.loads((tmp_path / "sweep" / "run_2" / "summary.json").read_text())
    assert summary["error"].startswith("interrupted at t = 1.2 s")
    assert not (tmp_path / "sweep" / "run_3").exists()
    assert (tmp_path / "sweep" / "run_2" / "plots" / "damage.png").is_file()

    restarted = run_patch_case(case, tmp_path / "sweep", restart=True)
    for run, expected in zip(restarted, reference, strict=True):
        assert run.error is None and run.label == expected.label
        np.testing.assert_allclose(run.history, expected.history, rtol=1e-12, atol=1e-300)
    assert restarted[1].history[-1, 4] == pytest.approx(0.7980769230769207, rel=1e-12)
    combined = json.loads((tmp_path / "sweep" / "summary.json").read_text())["runs"]
    assert [r["steps"] for r in combined] == [400, 400, 400]


def test_a_failed_step_keeps_the_results_so_far(tmp_path, monkeypatch):
    """A step that does not converge (the solver raises PatchSolverError from t = 0.2 s
    on) ends the run at t = 0.2 s: PatchRunError (a SimulationError) carries the run with
    its 11 rows (t = 0 ... 0.2 s, equal to the uninterrupted run's), history.csv,
    summary.json and a checkpoint of that state are written, and the message names the
    failure."""
    case = load_case("patch_bias_extension", BIAS)
    (reference,) = run_patch_case(case, tmp_path / "reference")
    step = PatchModel.step

    def failing(self, state, dt, external_forces=None):
        if state.time >= 0.2 - 1e-9:
            raise PatchSolverError("no convergence (test)")
        return step(self, state, dt, external_forces)

    monkeypatch.setattr(PatchModel, "step", failing)
    with pytest.raises(PatchRunError, match="no convergence") as caught:
        run_patch_case(case, tmp_path / "failed")
    assert isinstance(caught.value, SimulationError)
    (run,) = caught.value.runs
    assert caught.value.result is not None and len(caught.value.result.rows) == 11
    assert run.history.shape == (11, len(HISTORY_COLUMNS))
    np.testing.assert_array_equal(run.history, reference.history[:11])
    np.testing.assert_array_equal(history(tmp_path / "failed"), reference.history[:11])
    summary = json.loads((tmp_path / "failed" / "summary.json").read_text())
    assert summary["steps"] == 10 and summary["final_time_s"] == pytest.approx(0.2)
    assert "no convergence (test)" in summary["error"] and run.error == summary["error"]
    assert latest_checkpoint(tmp_path / "failed" / "checkpoints").name.endswith("10.h5")
