"""The one simulation loop (smcsim.simulation.loop) on a toy model with a known answer:
explicit Euler of ``dy/dt = -y`` with the step ``min(0.1 s, cap)``, so
``y_n = prod (1 - dt_k)`` exactly, whatever the outputs cut the steps to."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from smcsim.io.checkpoint import latest_checkpoint, load_checkpoint
from smcsim.io.results import ResultsFolderError
from smcsim.simulation.loop import Simulation, SimulationError


class Diverged(RuntimeError):
    pass


@dataclass
class Decay:
    """``dy/dt = -y``, explicit Euler; fails at ``fail_at`` s if given; writes one text
    file per output."""

    name: str = "decay"
    columns: tuple = ("time_s", "y", "dt_s")
    errors: tuple = (Diverged,)
    history_every_step: bool = True
    fail_at: float | None = None
    largest_step: float = 0.1

    def initial_state(self):
        return (0.0, 1.0)

    def time(self, state):
        return state[0]

    def open_outputs(self, out, restart_time):
        self.out, self.restart_time = Path(out), restart_time

    def prepare(self, state, cap):
        if self.fail_at is not None and state[0] >= self.fail_at - 1e-12:
            raise Diverged("y ran away")
        return min(self.largest_step, cap)

    def history_row(self, state, dt):
        return [state[0], state[1], dt]

    def finished(self, state, dt):
        return False

    def write_output(self, state, dt, index, final):
        (self.out / f"output_{index:03d}.txt").write_text(f"{state[0]!r} {state[1]!r} {final}")

    def advance(self, state, dt):
        return (state[0] + dt, state[1] * (1.0 - dt))

    def progress(self, state, dt):
        return {"time": state[0]}

    def checkpoint(self, state):
        return {}, {"time": state[0], "y": state[1]}

    def restore(self, arrays, scalars):
        return (scalars["time"], scalars["y"])

    def complete_history(self, rows):
        return self.columns, rows

    def summary(self, state, rows):
        return {"final_y": state[1]}

    def finish(self, state, rows, out):
        (out / "finished.txt").write_text("done")


CASE = {"name": "decay", "run": {"end_time": 1.0}, "output": {"interval": 0.25}}


def simulate(out, model=None, **options):
    settings = {"output_interval": 0.25, "checkpoint_interval": 3, "end_time": 1.0}
    settings.update(options)
    return Simulation(model or Decay(), out, CASE, **settings).run()


def test_decay_follows_its_exact_product_and_outputs_on_schedule(tmp_path):
    """Steps of 0.1 s cut at the outputs 0.25, 0.5, 0.75 and the end 1.0: 12 steps,
    y(1) = prod (1 - dt) exactly; outputs at 0, 0.25, 0.5, 0.75, 1.0 (the last final);
    history and summary written; the in-memory result reads columns by name."""
    result = simulate(tmp_path)
    time, y, dt = result.column("time_s"), result.column("y"), result.column("dt_s")
    assert len(result.rows) == 13 and time[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(y[1:], np.cumprod(1.0 - dt[:-1]), rtol=1e-15)
    outputs = sorted(tmp_path.glob("output_*.txt"))
    written = [float(path.read_text().split()[0]) for path in outputs]
    np.testing.assert_allclose(written, [0.0, 0.25, 0.5, 0.75, 1.0], atol=1e-12)
    assert outputs[-1].read_text().endswith("True")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 12 and summary["error"] is None
    assert summary["final_y"] == pytest.approx(y[-1], rel=1e-15)
    assert (tmp_path / "history.csv").read_text().splitlines()[0] == "time_s,y,dt_s"
    assert (tmp_path / "finished.txt").read_text() == "done"
    with pytest.raises(KeyError, match="not written"):
        result.column("force_N")


def test_restart_from_a_checkpoint_reproduces_the_uninterrupted_run(tmp_path):
    reference = simulate(tmp_path / "reference")
    simulate(tmp_path / "restarted", max_steps=7)  # checkpoints at steps 3 and 6
    assert latest_checkpoint(tmp_path / "restarted" / "checkpoints").name.endswith("6.h5")
    resumed = simulate(tmp_path / "restarted", restart=True)
    assert resumed.rows == reference.rows
    assert resumed.summary["steps"] == reference.summary["steps"]


def test_a_model_error_keeps_the_results_and_a_checkpoint(tmp_path):
    with pytest.raises(SimulationError, match="y ran away") as caught:
        simulate(tmp_path, model=Decay(fail_at=0.5))
    result = caught.value.result
    assert result.error is not None and result.column("time_s")[-1] == pytest.approx(0.45)
    assert json.loads((tmp_path / "summary.json").read_text())["error"].startswith("t = 0.5")
    assert latest_checkpoint(tmp_path / "checkpoints") is not None


def test_ctrl_c_writes_the_history_so_far(tmp_path):
    def interrupt(values):
        if values["time"] >= 0.3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match="results so far"):
        simulate(tmp_path, progress=interrupt)
    assert len((tmp_path / "history.csv").read_text().splitlines()) == 1 + 5  # to t = 0.35
    assert json.loads((tmp_path / "summary.json").read_text())["error"].startswith("interr")


def test_restart_refuses_another_case_and_an_empty_folder(tmp_path):
    simulate(tmp_path, max_steps=4)
    other = {"name": "decay", "run": {"end_time": 1.0, "rtol": 1e-6}}
    with pytest.raises(ResultsFolderError, match="other settings"):
        Simulation(Decay(), tmp_path, other, output_interval=0.25, checkpoint_interval=3,
                   end_time=1.0, restart=True).run()  # fmt: skip
    with pytest.raises(ResultsFolderError, match="no checkpoint"):
        simulate(tmp_path / "empty", restart=True)


class FailsInAdvance(Decay):
    def advance(self, state, dt):
        if state[0] >= 0.5 - 1e-12:
            raise Diverged("the step from 0.5 s failed")
        return super().advance(state, dt)


def test_an_error_in_the_step_keeps_the_results_and_checkpoints_the_last_good_state(tmp_path):
    with pytest.raises(SimulationError, match=r"the step from 0\.5 s failed") as caught:
        simulate(tmp_path, model=FailsInAdvance())
    assert caught.value.result.column("time_s")[-1] == pytest.approx(0.5)
    path = latest_checkpoint(tmp_path / "checkpoints")
    assert load_checkpoint(path).scalars["time"] == pytest.approx(0.5)


def test_the_press_controller_state_survives_a_checkpoint_whole():
    """Every field of ControllerState (the damping term's last error included, which a
    restart after the switch needs) through the checkpoint scalars and back."""
    from smcsim.press import ControllerState
    from smcsim.simulation._common import controller_from_scalars, controller_scalars

    for state in (
        ControllerState(),
        ControllerState(
            step=7,
            time=1.25,
            speed=2e-4,
            switch_step=3,
            switch_time=0.5,
            error_sum=-1.5e-4,
            last_error=3e-5,
        ),
    ):
        assert controller_from_scalars(controller_scalars(state)) == state
