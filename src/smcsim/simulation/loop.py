"""The one simulation loop every solver runs in (the shape of Oceananigans'
``Simulation`` and Dedalus' solver loop: a model, a stop condition and schedules).

``Simulation(model, out, ...).run()`` drives a :class:`~smcsim.simulation.protocol.Model`
from its initial state (or the newest checkpoint of the same case, ``restart=True``) to
``end_time`` s, ``max_steps`` steps or the model's own end, and writes

- ``history.csv``: the model's columns, one row per step or per output
  (``model.history_every_step``);
- the model's output files every ``output_interval`` s of simulated time, at the start
  and at the end (``model.write_output``);
- HDF5 checkpoints every ``checkpoint_interval`` steps (the newest two kept) with the
  resolved case, which a restart must match (:mod:`smcsim.io.results`);
- ``summary.json``: the case name, the version, ``steps``, the model's numbers,
  ``wall_time_s`` and ``error``.

A step error of the model (``model.errors``, raised by ``prepare`` or ``advance``) ends
the run with a checkpoint of the last good state and every
result so far written, then raises :class:`SimulationError`, which carries the
in-memory :class:`SimulationResult`; Ctrl-C writes the results so far and re-raises
:class:`KeyboardInterrupt` (a restart resumes from the last checkpoint).
"""

from __future__ import annotations

import time as clock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smcsim import __version__
from smcsim.io.checkpoint import checkpoint_name, load_checkpoint, save_checkpoint
from smcsim.io.results import CHECKPOINT_FOLDER, ResultsFolderError, prepare_results_folder
from smcsim.io.writers import write_csv, write_json
from smcsim.simulation.protocol import Model

__all__ = ["KEPT_CHECKPOINTS", "Simulation", "SimulationError", "SimulationResult"]

KEPT_CHECKPOINTS = 2
OUTPUT_TOLERANCE = 1e-12
"""An output is due once the time is within this (absolute, s) of its scheduled time."""


@dataclass
class SimulationResult:
    """A finished (or stopped) run in memory: the history ``columns`` and ``rows``, the
    ``summary`` also written to ``summary.json``, the results folder ``out`` and the
    ``error`` that stopped it early (None)."""

    columns: tuple[str, ...]
    rows: list[list[float]]
    summary: dict
    out: Path
    error: str | None = None

    def column(self, name: str) -> np.ndarray:
        """The history column ``name`` (one value per row)."""
        if name not in self.columns:
            raise KeyError(f"history column {name!r}: not written (columns: {self.columns})")
        index = self.columns.index(name)
        return np.array([row[index] for row in self.rows], dtype=float)


class SimulationError(RuntimeError):
    """The run stopped early; its results so far are written and in ``result``."""

    def __init__(self, message: str, result: SimulationResult | None = None) -> None:
        super().__init__(message)
        self.result = result


@dataclass
class _Clock:
    """Where the loop stands besides the model's state (checkpointed)."""

    step: int = 0
    output_index: int = 0
    next_output: float = 0.0
    rows: list[list[float]] = field(default_factory=list)


@dataclass
class Simulation:
    """Drives ``model`` (module docstring). ``case`` is the resolved case's
    ``model_dump`` (stored in checkpoints, matched on restart); ``progress`` is called
    after every step with ``model.progress(state, record)``."""

    model: Model
    out: Path
    case: dict
    output_interval: float
    checkpoint_interval: int
    end_time: float | None = None
    max_steps: int | None = None
    restart: bool = False
    progress: Callable[[dict], None] | None = None
    error_type: type[SimulationError] = SimulationError

    def run(self) -> SimulationResult:
        start = clock.perf_counter()
        out = Path(self.out)
        found = prepare_results_folder(out, case=self.case, restart=self.restart)
        out.mkdir(parents=True, exist_ok=True)
        model = self.model
        if found is None:
            state, position = model.initial_state(), _Clock()
        else:
            state, position = self._restore(found)
        model.open_outputs(out, None if found is None else model.time(state))
        error = interrupted = None
        try:
            error = self._loop(state, position)
        except KeyboardInterrupt:
            interrupted = f"interrupted at t = {model.time(self._state):.6g} s"
        state = self._state
        columns, rows = model.complete_history(position.rows)
        summary = {
            "case": model.name,
            "smcsim_version": __version__,
            "steps": position.step,
            **model.summary(state, rows),
            "wall_time_s": clock.perf_counter() - start,
            "error": interrupted or error,
        }
        write_csv(out / "history.csv", columns,
                  np.array(rows, dtype=float).reshape(-1, len(columns)))  # fmt: skip
        write_json(out / "summary.json", summary)
        if rows:
            model.finish(state, rows, out)
        result = SimulationResult(tuple(columns), rows, summary, out, error)
        if interrupted is not None:
            raise KeyboardInterrupt(f"{interrupted}; results so far are in {out}")
        if error is not None:
            raise self.error_type(
                f"the run stopped at {error}; results so far are in {out}", result
            )
        return result

    def _loop(self, state, position: _Clock) -> str | None:
        """Step until the end; the error message that stopped the run, or None."""
        model = self.model
        self._state = state
        while True:
            now = model.time(state)
            upcoming = position.next_output
            if upcoming <= now + OUTPUT_TOLERANCE:  # this state is written below: aim past
                upcoming = position.next_output + self.output_interval
            cap = upcoming - now
            if self.end_time is not None:
                cap = min(cap, self.end_time - now)
            try:
                record = model.prepare(state, cap)
            except model.errors as failure:
                self._checkpoint(state, position)
                return f"t = {now:.6g} s: {failure}"
            if record is None:  # the model has nothing more to do
                model.write_output(state, None, position.output_index, final=True)
                position.output_index += 1
                return None
            if model.history_every_step:
                position.rows.append(list(model.history_row(state, record)))
            done = (
                model.finished(state, record)
                or (self.end_time is not None and now >= self.end_time * (1 - 1e-12))
                or (self.max_steps is not None and position.step >= self.max_steps)
            )
            if now >= position.next_output - OUTPUT_TOLERANCE or done:
                if not model.history_every_step:
                    position.rows.append(list(model.history_row(state, record)))
                model.write_output(state, record, position.output_index, final=done)
                position.output_index += 1
                position.next_output = position.output_index * self.output_interval
            if self.progress is not None:
                self.progress(model.progress(state, record))
            if done:
                return None
            try:
                state = model.advance(state, record)
            except model.errors as failure:
                self._checkpoint(state, position)
                return f"t = {now:.6g} s: {failure}"
            self._state = state
            position.step += 1
            if position.step % self.checkpoint_interval == 0:
                self._checkpoint(state, position)

    def _checkpoint(self, state, position: _Clock) -> None:
        folder = Path(self.out) / CHECKPOINT_FOLDER
        arrays, scalars = self.model.checkpoint(state)
        rows = np.array(position.rows, dtype=float).reshape(-1, len(self.model.columns))
        loop = {"loop_step": position.step, "loop_output_index": position.output_index,
                "loop_next_output": position.next_output}  # fmt: skip
        save_checkpoint(
            folder / checkpoint_name(position.step), {**arrays, "loop_history": rows},
            {**scalars, **loop}, {"case": self.case},
        )  # fmt: skip
        for old in sorted(folder.glob("checkpoint_*.h5"))[:-KEPT_CHECKPOINTS]:
            old.unlink(missing_ok=True)

    def _restore(self, path: Path):
        checkpoint = load_checkpoint(path)
        arrays, scalars = dict(checkpoint.arrays), dict(checkpoint.scalars)
        if "loop_history" not in arrays:
            raise ResultsFolderError(
                f"--restart: {str(path)!r} was written by an older smcsim (expected a "
                "checkpoint of this version's loop: run without --restart)"
            )
        rows = arrays.pop("loop_history")
        position = _Clock(
            step=int(scalars.pop("loop_step")),
            output_index=int(scalars.pop("loop_output_index")),
            next_output=float(scalars.pop("loop_next_output")),
            rows=[list(row) for row in rows],
        )
        return self.model.restore(arrays, scalars), position
