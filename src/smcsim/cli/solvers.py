"""One run of each solver from the command line: the runners (case -> results folder,
progress reports), the rows of the summary tables and the overlay plots of a sweep,
collected in :data:`_SOLVERS` by solver name."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.markup import escape
from rich.table import Table

from smcsim.io.plots import plot_patch_curves, plot_rheometer_sweep
from smcsim.simulation import run_orientation_case, run_rheometer_case
from smcsim.simulation.orientation import OrientationRunModel


@dataclass(frozen=True)
class _Outcome:
    """One finished run: its results ``folder``, ``summary``, the solver's ``error`` (the
    run stopped early; what it computed is written) and the runner's result."""

    label: str
    folder: Path
    summary: dict
    error: str | None
    result: Any


Report = Callable[[float, float, str], None]  # (time s, completed, progress text)


def _run_orientation(label, case, folder, restart, base, report: Report) -> _Outcome:
    """An orientation case in the simulation loop (checkpoints, ``--restart``)."""
    result = run_orientation_case(
        case, out=folder, restart=restart,
        progress=lambda values: report(
            values["time"], values["time"], f"strain {values['strain']:.4g}"
        ),
    )  # fmt: skip
    summary = json.loads((Path(folder) / "summary.json").read_text())
    return _Outcome(label, folder, summary, None, result)


def _run_rheometer(label, case, folder, restart, base, report: Report) -> _Outcome:
    runs = run_rheometer_case(
        [(label, case)], out=folder, restart=restart,
        progress=lambda _, t, gap: report(t, t, f"gap {gap * 1e3:.3f} mm"),
    )  # fmt: skip
    summary = json.loads((Path(folder) / "summary.json").read_text())
    return _Outcome(label, folder, summary, runs[0].error, runs[0])


def _run_flow(label, case, folder, restart, base, report: Report) -> _Outcome:
    """A flow case; one with a ``[bundles]`` table runs the coupled run of
    :func:`smcsim.simulation.coupled.run_flow_with_bundles` (the bundles' numbers under
    ``bundles`` in the summary), one without :func:`smcsim.simulation.flow.run_flow_case`."""
    from smcsim.simulation.flow import run_flow_case
    from smcsim.simulation.loop import SimulationError

    total, final_gap = case.run.end_time, case.run.final_gap
    first_gap: list[float] = []

    def progress(values: dict) -> None:
        if not first_gap:
            first_gap.append(values["gap"])
        parts = []
        if total is not None:
            parts.append(values["time"] / total)
        if final_gap is not None and first_gap[0] > final_gap:
            parts.append((first_gap[0] - values["gap"]) / (first_gap[0] - final_gap))
        text = (f"gap {values['gap'] * 1e3:.3f} mm  F {values['force'] * 1e-3:.1f} kN  "
                f"fill {values['fill']:.0%}")  # fmt: skip
        if "contact_pairs" in values:
            text += f"  {values['contact_pairs']} contact pairs"
        report(values["time"], max(parts or [0.0]), text)

    try:
        if case.bundles is None:
            result = run_flow_case(case, folder, restart=restart, progress=progress)
        else:
            from smcsim.simulation.coupled import run_flow_with_bundles

            result = run_flow_with_bundles(case, None, folder, restart=restart, progress=progress)
    except SimulationError as error:
        if error.result is None:  # the run did not start: nothing written
            raise
        summary = json.loads((folder / "summary.json").read_text("utf-8"))
        return _Outcome(label, folder, summary, str(error), None)
    return _Outcome(label, folder, result.summary, None, result)


def _run_bundles(label, case, folder, restart, base, report: Report) -> _Outcome:
    from smcsim.simulation.bundles import run_bundle_case

    def progress(values: dict) -> None:
        report(values["time"], values["time"], f"{values['contact_pairs']} contact pairs")

    result = run_bundle_case(case, folder, restart=restart, base=base, progress=progress)
    return _Outcome(label, folder, result.summary, None, result)


def _run_patch(label, case, folder, restart, base, report: Report) -> _Outcome:
    from smcsim.simulation.patch import PatchRunError, run_patch_case

    try:
        runs = run_patch_case(case, folder, base=base, restart=restart,
                              progress=lambda _, t, end: report(t, t, ""))  # fmt: skip
        error = None
    except PatchRunError as failure:
        runs, error = failure.runs, str(failure)
    return _Outcome(label, folder, runs[0].summary, error, runs[0])


def _number(value: Any, scale: float = 1.0, spec: str = ".3f") -> str:
    return "-" if value is None else format(value * scale, spec)


def _orientation_cells(run) -> list[str]:
    A = run.A[-1]
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    return [*(f"{A[i, j]:.4f}" for i, j in pairs), str(run.stats.accepted_steps),
            f"{run.wall_time_s:.3f}"]  # fmt: skip


def _rheometer_row(o: _Outcome) -> list[str]:
    s = o.summary
    return [
        _number(s.get("maximum_force_N"), 1e-3, ".1f"), _number(s.get("switch_time_s"), 1, ".2f"),
        _number(s.get("fill_time_s"), 1, ".2f"), _number(s.get("final_gap_m"), 1e3),
        _number(s.get("final_front_m"), 1e3, ".1f"), f"{o.result.wall_time_s:.2f}",
    ]  # fmt: skip


def _flow_row(o: _Outcome) -> list[str]:
    s = o.summary
    cells = [
        str(s["steps"]), _number(s["max_force_N"], 1e-3), _number(s["switch_time_s"], 1, ".2f"),
        _number(s["fill_time_s"], 1, ".2f"), _number(s["final_gap_m"], 1e3),
        f"{s['smc_volume_change']:.1e}", f"{s['wall_time_s']:.1f}",
    ]  # fmt: skip
    if "bundles" in s:  # a coupled run: the bundle count (more would not fit 120 characters)
        cells.append(str(s["bundles"]["bundle_count"]))
    return cells


def _flow_columns(outcomes: list[_Outcome]) -> tuple[str, ...]:
    """The bundles' column of :func:`_flow_row` where a run is coupled."""
    return FLOW_BUNDLE_COLUMNS if any("bundles" in o.summary for o in outcomes) else ()


FLOW_BUNDLE_COLUMNS = ("bundles",)


def _bundles_row(o: _Outcome) -> list[str]:
    s = o.summary
    A = s["final_orientation"]
    return [
        str(s["bundle_count"]), str(s["segment_count"]), str(s["steps"]), f"{A[0][0]:.3f}",
        f"{A[1][1]:.3f}", f"{s['mean_contacts_per_segment']:.2f}",
        f"{s['max_length_drift']:.1e}", f"{s['wall_time_s']:.1f}",
    ]  # fmt: skip


def _patch_row(o: _Outcome) -> list[str]:
    s = o.summary
    return [
        str(s["elements"]), f"{s.get('max_force_N', float('nan')):.4g}",
        f"{s.get('displacement_at_max_force_m', float('nan')) * 1e3:.4g}",
        f"{s['max_matrix_damage']:.3f}", f"{s['max_stitching_damage']:.3f}",
        str(s["newton_iterations"]), f"{s['wall_time_s']:.1f}",
    ]  # fmt: skip


def _rheometer_overlay(outcomes: list[_Outcome], out: Path) -> None:
    histories = {o.label: o.result.history for o in outcomes}
    plot_rheometer_sweep(
        histories, outcomes[0].result.case.sensor_positions, out / "plots" / "sweep.png"
    )


def _patch_overlay(outcomes: list[_Outcome], out: Path) -> None:
    case = outcomes[0].result.case
    if case.history.boundary is None:
        return
    stress = case.history.cross_section is not None
    curves = {o.label: (o.result.history[:, 1], o.result.history[:, 3 if stress else 2])
              for o in outcomes}  # fmt: skip
    plot_patch_curves(curves, out / "plots" / "sweep.png", stress=stress)


@dataclass(frozen=True)
class _Solver:
    """How the command line runs one solver: the runner, whether it restarts from
    checkpoints, the extent of the progress bar, the summary table and the sweep overlay."""

    title: str
    run: Callable[..., _Outcome]
    restartable: bool
    total: Callable[[Any], float | None]
    columns: tuple[str, ...]
    row: Callable[[_Outcome], list[str]]
    files: str
    overlay: Callable[[list[_Outcome], Path], None] | None = None
    more_columns: Callable[[list[_Outcome]], tuple[str, ...]] | None = None
    """Columns after ``columns`` that depend on the runs (their cells end ``row``'s)."""


_SOLVERS: dict[str, _Solver] = {
    "orientation": _Solver(
        "orientation", _run_orientation, True,
        lambda case: float(OrientationRunModel(case).times[-1]),
        ("A11", "A22", "A33", "A12", "A13", "A23", "steps", "wall time (s)"),
        lambda o: _orientation_cells(o.result.main),
        "history.csv, summary.json, plots/",
    ),
    "rheometer": _Solver(
        "press rheometer", _run_rheometer, True, lambda case: case.run.end_time,
        ("max force (kN)", "switch (s)", "fill (s)", "final gap (mm)", "front (mm)", "wall (s)"),
        _rheometer_row, "history.csv, summary.json, plots/", _rheometer_overlay,
    ),
    "flow": _Solver(
        "3D flow", _run_flow, True, lambda case: 1.0,
        ("steps", "max force (kN)", "switch (s)", "fill (s)", "final gap (mm)", "volume change",
         "wall (s)"), _flow_row, "open fields.pvd (and bundles.pvd of a coupled run) in ParaView",
        more_columns=_flow_columns,
    ),
    "bundles": _Solver(
        "bundles", _run_bundles, True, lambda case: case.run.end_time,
        ("bundles", "segments", "steps", "A_xx", "A_yy", "contacts/segment", "length drift",
         "wall (s)"), _bundles_row, "open bundles.pvd in ParaView",
    ),
    "patch": _Solver(
        "patch", _run_patch, True, lambda case: case.run.end_time,
        ("elements", "max force (N)", "at (mm)", "max D_M", "max D_S", "Newton its", "wall (s)"),
        _patch_row, "open fields.pvd in ParaView", _patch_overlay,
    ),
}  # fmt: skip


def _summary_table(spec: _Solver, name: str, outcomes: list[_Outcome]) -> Table:
    table = Table(title=f"{spec.title}: {escape(name)}")
    table.add_column("run", no_wrap=True)
    columns = spec.columns + (spec.more_columns(outcomes) if spec.more_columns else ())
    for column in columns:
        table.add_column(column, justify="right")
    for outcome in outcomes:
        cells = spec.row(outcome)
        table.add_row(escape(outcome.label), *cells, *["-"] * (len(columns) - len(cells)))
    return table
