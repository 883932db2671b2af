"""Progress of a command's runs and the message of a run stopped by Ctrl-C.

On a terminal the runs show a live rich progress bar. When stdout is not a terminal (a
log file, ``smcsim run CASE > log.txt``), each run prints one plain line instead at its
first report, then at most every :data:`PROGRESS_INTERVAL` seconds of wall time, and at
its end, with what the bar shows::

    press_rheometer_50: 42% t = 4.2 s / 10 s, gap 3.210 mm, elapsed 0:00:03, eta 0:00:04

The environment variable ``SMCSIM_PROGRESS_INTERVAL`` (seconds, >= 0) overrides the
interval; 0 prints every report.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path
from time import perf_counter
from typing import Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from smcsim.cli.common import INTERRUPTED, _fail, console, errors
from smcsim.core import validate

PROGRESS_INTERVAL = 5.0
"""Wall time in s between two progress lines of a run when stdout is not a terminal."""
PROGRESS_INTERVAL_VARIABLE = "SMCSIM_PROGRESS_INTERVAL"
"""The environment variable that overrides :data:`PROGRESS_INTERVAL` (s)."""


class _Tracker:
    """The progress of a command's runs: a rich progress ``bar`` (or, with ``bar`` None,
    one log line per report at most every ``interval`` s of wall time, and the first and
    last of each run) and the last time a run reported (for the message when the run is
    interrupted). ``totals`` are the extents of the runs in the units of their
    ``completed`` reports (None: unknown), ``ends`` their end times in s (None: unknown)."""

    def __init__(
        self,
        bar: Progress | None,
        labelled: list[tuple[str, Any]],
        totals: list,
        ends: list | None = None,
        interval: float = PROGRESS_INTERVAL,
    ) -> None:
        self.bar = bar
        self.labels = [label for label, _ in labelled]
        self.totals = list(totals)
        self.ends = list(ends) if ends is not None else [None] * len(self.labels)
        self.interval = interval
        self.tasks = []
        if bar is not None:
            self.tasks = [
                bar.add_task(escape(label), total=total, time=0.0, info="")
                for (label, _), total in zip(labelled, totals, strict=True)
            ]
        self.index = 0
        self.time: float | None = None
        self._shown = 0.0
        self._started: dict[int, float] = {}  # wall clock (perf_counter s) at each run's start
        self._logged: dict[int, float] = {}  # wall clock of each run's last log line
        self._last: dict[int, tuple[float, float, str]] = {}  # each run's last report
        self._pending: set[int] = set()  # runs whose last report has no log line yet

    def start(self, index: int) -> None:
        """Run ``index`` starts now (its elapsed time counts from here)."""
        self._started[index] = perf_counter()

    def update(self, index: int, time: float, completed: float, info: str = "") -> None:
        """Run ``index`` reached ``time`` (s); ``completed`` in the units of its total."""
        self.index, self.time = index, time
        now = perf_counter()
        if self.bar is None:
            self._started.setdefault(index, now)
            self._last[index] = (time, completed, info)
            if index not in self._logged or now - self._logged[index] >= self.interval:
                self._log(index, now)
            else:
                self._pending.add(index)
        elif now - self._shown > 0.1:  # a few updates per second are enough
            self._shown = now
            self.bar.update(self.tasks[index], completed=completed, time=time, info=info)

    def finish(self, index: int) -> None:
        """Run ``index`` ended: without a bar, its last report as a log line (or a line
        ``label: done`` for a run that reported nothing)."""
        if self.bar is not None:
            return
        if index in self._pending or index not in self._logged:
            self._log(index, perf_counter())

    def stop(self) -> None:
        """End the live bar (before a message that must not be drawn over)."""
        if self.bar is not None:
            self.bar.stop()

    def line(self, index: int, now: float) -> str:
        """The log line of run ``index`` at wall clock ``now`` (perf_counter s)."""
        elapsed = now - self._started.setdefault(index, now)
        if index not in self._last:
            return f"{self.labels[index]}: done, elapsed {_clock(elapsed)}"
        time, completed, info = self._last[index]
        total, end = self.totals[index], self.ends[index]
        fraction = completed / total if total else None
        parts = [f"{self.labels[index]}:"]
        if fraction is not None:
            parts.append(f"{min(max(fraction, 0.0), 1.0):.0%}")
        parts.append(f"t = {time:.4g} s" + ("" if end is None else f" / {end:.4g} s") + ",")
        if info:
            parts.append(f"{info},")
        parts.append(f"elapsed {_clock(elapsed)}")
        if fraction is not None:
            eta = elapsed * (1.0 - fraction) / fraction if 0.0 < fraction <= 1.0 else None
            parts[-1] += f", eta {'-:--:--' if eta is None else _clock(eta)}"
        return " ".join(parts)

    def _log(self, index: int, now: float) -> None:
        console.print(self.line(index, now), markup=False, highlight=False, soft_wrap=True)
        self._logged[index] = now
        self._pending.discard(index)


def _clock(seconds: float) -> str:
    """``seconds`` as ``H:MM:SS`` (whole seconds), as rich's progress columns show time."""
    return str(timedelta(seconds=round(seconds)))


def _progress_interval() -> float:
    """The wall time in s between two log lines of a run: ``SMCSIM_PROGRESS_INTERVAL``
    when set (a one-line error when it is not a number >= 0), else
    :data:`PROGRESS_INTERVAL`."""
    text = os.environ.get(PROGRESS_INTERVAL_VARIABLE)
    if text is None:
        return PROGRESS_INTERVAL
    try:
        try:
            value = float(text)
        except ValueError:
            raise validate.error(
                PROGRESS_INTERVAL_VARIABLE, text, "not a number", "a wall time >= 0 s"
            ) from None
        return validate.non_negative(PROGRESS_INTERVAL_VARIABLE, value, "s")
    except ValueError as error:
        _fail(str(error))


def _progress_bar() -> Progress:
    return Progress(
        TextColumn("{task.description}"), BarColumn(), TextColumn("t = {task.fields[time]:.4g} s"),
        TextColumn("{task.fields[info]}"), TimeRemainingColumn(), console=console, transient=True,
    )  # fmt: skip


@contextmanager
def _progress(
    labelled: list[tuple[str, Any]], totals: list, ends: list | None = None
) -> Iterator[_Tracker]:
    """The tracker of the runs ``labelled``: a live bar while it is open when stdout is
    a terminal, else log lines (see the module docstring)."""
    if sys.stdout.isatty():
        with _progress_bar() as bar:
            yield _Tracker(bar, labelled, totals, ends)
    else:
        yield _Tracker(None, labelled, totals, ends, interval=_progress_interval())


def _interrupted(
    tracker: _Tracker, case: str, solver: str, out: Path, folders: list[Path], restartable: bool
) -> None:
    """One line naming where the run stopped and what is kept; exit code 130."""
    where = "before the first step" if tracker.time is None else f"t = {tracker.time:.6g} s"
    if len(folders) > 1:
        where += f" of run {tracker.index + 1}/{len(folders)}"
    folder = folders[min(tracker.index, len(folders) - 1)]
    if restartable:
        message = (
            f"interrupted at {where}; results so far in {folder} (smcsim run {case} --out "
            f"{out} --restart continues from the last checkpoint)"
        )
    elif out.is_dir() and any(out.iterdir()):
        message = f"interrupted at {where}; results so far in {out} (this {solver} run cannot "
        message += "restart: run it again)"
    else:
        message = f"interrupted at {where}; nothing written to {out} (this {solver} run writes "
        message += "its results when it ends: run it again)"
    errors.print(escape(message), highlight=False, soft_wrap=True)
    raise typer.Exit(code=INTERRUPTED)
