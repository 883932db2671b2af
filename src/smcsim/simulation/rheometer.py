"""Press rheometer case -> 1D model -> results folder (history.csv, summary.json, plots).

Each run of a case (a sweep: each labelled case) steps the 1D model
(:class:`~smcsim.rheometer.model.RheometerStepper`) in the
:class:`~smcsim.simulation.loop.Simulation` loop as :class:`RheometerRunModel`: one history
row per step (the row at t = 0 included), no field files, HDF5 checkpoints every
``output.checkpoint_interval`` steps in ``checkpoints/``; ``restart=True`` continues from the
newest one (the same rows as the uninterrupted run), Ctrl-C writes the history so far and
a solver failure keeps it (the run's ``error``).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from smcsim import __version__
from smcsim.io.checkpoint import latest_checkpoint
from smcsim.io.plots import plot_rheometer_history, plot_rheometer_sweep
from smcsim.io.results import CHECKPOINT_FOLDER
from smcsim.io.schema.rheometer import RheometerCase, RheometerOutputConfig
from smcsim.io.writers import write_csv, write_json
from smcsim.orientation import initial_state
from smcsim.press import ControllerState
from smcsim.rheometer.model import (
    HISTORY_COLUMNS,
    ChargeState,
    RheometerError,
    RheometerHistory,
    RheometerSetup,
    RheometerState,
    RheometerStepper,
)
from smcsim.simulation._common import (
    COMPRESSIBLE_DAMPING,
    press_from_config,
    thermal_from_material,
)
from smcsim.simulation.loop import Simulation, SimulationError

__all__ = [
    "CHECKPOINT_INTERVAL",
    "RheometerRun",
    "RheometerRunError",
    "RheometerRunModel",
    "build_rheometer_setup",
    "rheometer_simulation",
    "run_rheometer_case",
    "write_rheometer_results",
]

CHECKPOINT_INTERVAL: int = RheometerOutputConfig.model_fields["checkpoint_interval"].default
"""Steps between two checkpoints of a rheometer run unless the case's ``[output]
checkpoint_interval`` says otherwise (the schema's default); a checkpoint is ~10 kB at 50
cells."""

OUTPUT_INTERVAL = math.inf
"""The rheometer writes no field files: the loop's outputs are the start and the end
only, so no output time shortens a step."""


class RheometerRunError(SimulationError):
    """A rheometer run stopped early (the momentum balance did not converge); its history
    so far, its summary and a checkpoint are written."""


@dataclass(frozen=True)
class RheometerRun:
    """One run of a case: its label (the swept setting, or the case name), the history,
    the wall time, the error message if the solver stopped early, and the results folder
    the loop wrote (None when run without one)."""

    label: str
    case: RheometerCase
    history: RheometerHistory
    wall_time_s: float
    error: str | None = None
    out: Path | None = None


def build_rheometer_setup(case: RheometerCase) -> RheometerSetup:
    """The model's :class:`RheometerSetup` from a validated case; a force controller gets
    the damping gain :data:`~smcsim.simulation._common.COMPRESSIBLE_DAMPING` (the 1D
    charge is always compressible) unless the case sets ``damping_gain``."""
    press = press_from_config(case.press, default_damping=COMPRESSIBLE_DAMPING)
    thermal = thermal_from_material(case.material)
    fibers, orientation = case.fibers, case.orientation
    return RheometerSetup(
        mold_length=case.mold.length,
        width=case.mold.width,
        stack_length=case.stack_length,
        initial_gap=case.initial_gap,
        press=press,
        density=case.material.density,
        viscosity=case.material.viscosity,
        eos=case.material.eos,
        friction=case.friction,
        volume_fraction=fibers.volume_fraction,
        aspect_ratio=fibers.aspect_ratio,
        suspension=fibers.suspension,
        suspension_parameters=dict(fibers.suspension_parameters),
        shear_number=fibers.shear_number,
        interaction_coefficient=fibers.interaction_coefficient,
        initial_orientation=initial_state(
            case.stack.initial_orientation or fibers.initial_orientation
        ),
        orientation_model=None if orientation.model == "none" else orientation.model,
        closure=orientation.closure,
        orientation_parameters=dict(orientation.parameters),
        shape_factor=fibers.xi,
        thermal=thermal,
        mold_temperature=case.mold.temperature,
        initial_temperature=case.stack.temperature,
        sensors=case.sensor_positions,
        cells=case.cells,
        time_step=case.run.time_step,
        final_gap=case.run.final_gap,
        end_time=case.run.end_time,
    )


@dataclass(frozen=True)
class _Step:
    """What :meth:`RheometerRunModel.prepare` found at a state: the state one step later,
    or None at the end of the run (``final_gap`` or ``end_time`` reached)."""

    after: RheometerState | None


def _flatten(prefix: str, state: Any, arrays: dict, scalars: dict) -> None:
    """The fields of the dataclass ``state`` as checkpoint entries ``<prefix><field>``:
    arrays, numbers and flags; a nested dataclass under ``<prefix><field>.``; a None field
    is left out (restored as None)."""
    for item in fields(state):
        value, key = getattr(state, item.name), prefix + item.name
        if isinstance(value, np.ndarray):
            arrays[key] = value
        elif isinstance(value, ChargeState | ControllerState):
            _flatten(key + ".", value, arrays, scalars)
        elif value is not None:
            scalars[key] = value


def _unflatten(kind: type, prefix: str, arrays: dict, scalars: dict) -> dict:
    """The constructor arguments of ``kind`` from the entries :func:`_flatten` wrote."""
    values = {}
    for item in fields(kind):
        key = prefix + item.name
        values[item.name] = arrays.get(key, scalars.get(key))
    return values


class RheometerRunModel:
    """A 1D press-rheometer run for the :class:`~smcsim.simulation.loop.Simulation` loop
    (see :mod:`smcsim.simulation.protocol`): ``prepare`` takes the model's step
    (:meth:`~smcsim.rheometer.model.RheometerStepper.step`, capped at the loop's step),
    ``advance`` moves to it; one history row per step. ``label`` names the run in the
    summary and the plots; ``plots`` whether :meth:`finish` draws them."""

    errors = (RheometerError,)
    history_every_step = True

    def __init__(self, case: RheometerCase, label: str | None = None, *, plots: bool = True):
        self.case = case
        self.name = case.name
        self.label = case.name if label is None else label
        self.plots = plots
        self.stepper = RheometerStepper(build_rheometer_setup(case))
        self.columns = self.stepper.columns
        self.final: RheometerState | None = None
        self.failed: RheometerState | None = None

    def initial_state(self) -> RheometerState:
        return self.stepper.initial_state()

    def time(self, state: RheometerState) -> float:
        return state.charge.time

    def open_outputs(self, out: Path, restart_time: float | None) -> None:
        """Nothing to open: the rheometer writes no field files."""

    def prepare(self, state: RheometerState, cap: float) -> _Step:
        """The step from ``state`` of at most ``cap`` s (none once the run has ended);
        raises :class:`~smcsim.rheometer.model.RheometerError` if it cannot be solved
        (``state`` is then the run's last, see :meth:`complete_history`)."""
        if self.stepper.finished(state):
            return _Step(None)
        try:
            return _Step(self.stepper.step(state, cap))
        except RheometerError:
            self.failed = state
            raise

    def history_row(self, state: RheometerState, record: _Step) -> list[float]:
        return self.stepper.row(state)

    def finished(self, state: RheometerState, record: _Step) -> bool:
        return record.after is None

    def write_output(self, state: RheometerState, record, index: int, final: bool) -> None:
        """Nothing: the rheometer writes no field files."""

    def advance(self, state: RheometerState, record: _Step) -> RheometerState:
        return record.after

    def progress(self, state: RheometerState, record: _Step) -> dict[str, float]:
        charge = state.charge
        return {"time": charge.time, "gap": charge.gap, "force": charge.force}

    def checkpoint(self, state: RheometerState) -> tuple[dict, dict]:
        arrays: dict[str, np.ndarray] = {}
        scalars: dict[str, Any] = {}
        _flatten("", state, arrays, scalars)
        return arrays, scalars

    def restore(self, arrays: dict, scalars: dict) -> RheometerState:
        values = _unflatten(RheometerState, "", arrays, scalars)
        values["charge"] = ChargeState(**_unflatten(ChargeState, "charge.", arrays, scalars))
        values["press"] = ControllerState(**_unflatten(ControllerState, "press.", arrays, scalars))
        return RheometerState(**values)

    def complete_history(self, rows: list[list[float]]) -> tuple[tuple[str, ...], list]:
        """The rows, and after a failed step the row of the state it started from (the loop
        writes a row once the state's step is found; the rheometer's row needs no step, so
        the history ends at the last solved state, as :func:`simulate`'s does)."""
        if self.failed is None:
            return self.columns, rows
        return self.columns, [*rows, self.stepper.row(self.failed)]

    def history(self, rows: list[list[float]]) -> RheometerHistory:
        """The rows as a :class:`~smcsim.rheometer.model.RheometerHistory`, with the
        summary and the cell fields of the last state :meth:`summary` saw."""
        history = RheometerHistory(HISTORY_COLUMNS, self.stepper.sensor_columns)
        for row in rows:
            history.append(row)
        if self.final is not None:
            forces = history.column("force_N")
            maximum = float(forces.max()) if forces.size else None
            history.summary = self.stepper.summary(self.final, maximum)
            history.cells = self.stepper.cell_fields(self.final)
        return history

    def summary(self, state: RheometerState, rows: list[list[float]]) -> dict:
        """The run's label, the resolved case, the sensor positions m and the model's
        numbers (:meth:`~smcsim.rheometer.model.RheometerStepper.summary`)."""
        self.final = state
        return {
            "label": self.label,
            "case": self.case.model_dump(mode="json"),
            "sensor_positions_m": list(self.case.sensor_positions),
            **self.history(rows).summary,
        }

    def finish(self, state: RheometerState, rows: list[list[float]], out: Path) -> None:
        """``plots/rheometer.png`` and ``plots/press_data.png`` (when ``plots``)."""
        if self.plots:
            _plot_run(self.label, self.case, self.history(rows), out)


def _plot_run(label: str, case: RheometerCase, history: RheometerHistory, folder: Path) -> None:
    plot_rheometer_history(
        history, case.sensor_positions, folder / "plots" / "rheometer.png", title=label
    )
    plot_rheometer_sweep(
        {label: history}, case.sensor_positions, folder / "plots" / "press_data.png"
    )


def rheometer_simulation(
    case: RheometerCase,
    out: str | Path,
    *,
    label: str | None = None,
    restart: bool = False,
    plots: bool = True,
    progress: Callable[[dict], None] | None = None,
) -> tuple[Simulation, RheometerRunModel]:
    """The :class:`~smcsim.simulation.loop.Simulation` of one run of ``case`` into the
    folder ``out`` and its model: outputs at the start and the end only
    (:data:`OUTPUT_INTERVAL`), checkpoints every ``output.checkpoint_interval`` steps, the end
    at ``run.end_time`` (or the model's final gap); a solver failure raises
    :class:`RheometerRunError`. ``progress`` gets ``{"time", "gap", "force"}`` after every
    row."""
    model = RheometerRunModel(case, label, plots=plots)
    simulation = Simulation(
        model, Path(out), case.model_dump(), output_interval=OUTPUT_INTERVAL,
        checkpoint_interval=case.output.checkpoint_interval, end_time=case.run.end_time,
        restart=restart, progress=progress, error_type=RheometerRunError,
    )  # fmt: skip
    return simulation, model


def run_rheometer_case(
    cases: Sequence[tuple[str, RheometerCase]],
    *,
    out: str | Path | None = None,
    restart: bool = False,
    progress: Callable[[int, float, float], None] | None = None,
) -> list[RheometerRun]:
    """Run each labelled case in the :class:`~smcsim.simulation.loop.Simulation` loop
    (:func:`rheometer_simulation`); a solver failure is kept as the run's ``error``
    together with the history computed until then. ``progress(run_index, time, gap)``
    after every row (t = 0 included).

    With ``out``, a single case writes its results folder (``history.csv``,
    ``summary.json``, ``plots/``, ``checkpoints/``) in ``out``, a sweep one per run in
    ``out/run_<k>/`` (k from 1). ``restart=True`` continues each run from the newest
    checkpoint in its folder (:class:`~smcsim.io.results.ResultsFolderError` if a single
    run has none; in a sweep a run folder without a checkpoint starts afresh). Ctrl-C
    writes the history so far into the run's folder and re-raises. Without ``out`` the
    loop writes into a temporary folder that is removed (write the results with
    :func:`write_rheometer_results`), so nothing of an interrupted run is kept."""
    runs = []
    with ExitStack() as stack:
        if out is None:
            base = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="smcsim-")))
        else:
            base = Path(out)
        for index, (label, case) in enumerate(cases):
            folder = base if len(cases) == 1 else base / f"run_{index + 1}"
            resume = restart and (
                len(cases) == 1 or latest_checkpoint(folder / CHECKPOINT_FOLDER) is not None
            )
            callback = None
            if progress is not None:

                def callback(values: dict, index: int = index) -> None:
                    progress(index, values["time"], values["gap"])

            simulation, model = rheometer_simulation(
                case, folder, label=label, restart=resume, plots=out is not None,
                progress=callback,
            )  # fmt: skip
            try:
                result, error = simulation.run(), None
            except RheometerRunError as failure:
                result, error = failure.result, failure.result.error
            except KeyboardInterrupt as stop:
                if out is None:  # the temporary folder goes with the results so far
                    where = str(stop).split("; results so far")[0]
                    raise KeyboardInterrupt(where) from None
                raise
            runs.append(RheometerRun(
                label, case, model.history(result.rows), result.summary["wall_time_s"], error,
                None if out is None else folder,
            ))  # fmt: skip
    return runs


def _summary(run: RheometerRun) -> dict:
    return {
        "label": run.label,
        "case": run.case.model_dump(mode="json"),
        "wall_time_s": run.wall_time_s,
        "error": run.error,
        "sensor_positions_m": list(run.case.sensor_positions),
        **run.history.summary,
    }


def _write_run(run: RheometerRun, folder: Path) -> dict:
    columns, values = run.history.table()
    write_csv(folder / "history.csv", columns, values)
    summary = _summary(run)
    write_json(folder / "summary.json", summary)
    _plot_run(run.label, run.case, run.history, folder)
    return summary


def write_rheometer_results(runs: Sequence[RheometerRun], out_dir: str | Path) -> list[dict]:
    """One run: ``history.csv``, ``summary.json``, ``plots/rheometer.png`` (thesis Fig. 4.5
    style) and ``plots/press_data.png`` (Fig. 7.7 style: force, gap, sensor pressures) in
    ``out_dir``. A sweep: the same per run in ``run_<k>/`` plus ``summary.json`` and
    ``plots/sweep.png`` overlaying force, gap and sensor pressures. Returns the summaries."""
    out = Path(out_dir)
    if len(runs) == 1:
        summaries = [_write_run(runs[0], out)]
    else:
        summaries = [_write_run(run, out / f"run_{k + 1}") for k, run in enumerate(runs)]
        write_json(out / "summary.json", {"smcsim_version": __version__, "runs": summaries})
        plot_rheometer_sweep(
            {run.label: run.history for run in runs},
            runs[0].case.sensor_positions,
            out / "plots" / "sweep.png",
        )
    return summaries
