"""Case -> solver -> results folder.

The homogeneous-flow orientation case: integrate the orientation model of the
case (and optionally the same case with other closures or models for comparison) and
write ``history.csv``, ``summary.json`` and ``plots/*.png``.

With a results folder the integration runs in the
:class:`~smcsim.simulation.loop.Simulation` loop (:class:`OrientationRunModel`): one step
per output interval, every variant advanced by :func:`~smcsim.orientation.evolve` from the
last output with the step size the integrator carried on (``first_step``), so the run
takes the same steps as one call over all outputs and gives the same numbers; HDF5
checkpoints every ``output.checkpoint_interval`` outputs and ``restart=True`` continue it.
Without a folder it is one batched call per variant, in memory.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smcsim import __version__
from smcsim.io.plots import plot_orientation_comparison, plot_orientation_history
from smcsim.io.schema import OrientationCase
from smcsim.io.schema.tables import check_parameters
from smcsim.io.writers import write_csv, write_json
from smcsim.orientation import CLOSURES, MODELS, IntegrationStats, evolve, make_flow
from smcsim.orientation.flows import HomogeneousFlow
from smcsim.simulation.loop import Simulation, SimulationError

__all__ = [
    "OrientationResult",
    "OrientationRun",
    "OrientationRunError",
    "OrientationRunModel",
    "run_orientation_case",
    "write_orientation_results",
]

_HISTORY_COLUMNS = ["strain", "time_s"] + [f"A{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]


@dataclass(frozen=True)
class OrientationRun:
    """One integrated history: A at the output times, ``A (n, 3, 3)``."""

    label: str
    model: str
    closure: str
    parameters: dict[str, float]
    A: np.ndarray
    stats: IntegrationStats
    wall_time_s: float


@dataclass(frozen=True)
class OrientationResult:
    """The case's run and the comparison runs, on common output times."""

    case: OrientationCase
    strain: np.ndarray
    time_s: np.ndarray
    runs: list[OrientationRun] = field(default_factory=list)

    @property
    def main(self) -> OrientationRun:
        return self.runs[0]


def _variant(case: OrientationCase, label: str) -> tuple[str, str, dict[str, float]]:
    """(model, closure, parameters) of a comparison run named by a closure or a model.

    A model variant keeps the case's closure and receives those of the case's parameters
    that it accepts (its other parameters keep their defaults); a variant that would run
    as Jeffery's model under another name (``folgar_tucker`` without ``Ci``) raises
    ``ValueError``, as the case file would.
    """
    config = case.orientation
    if label in CLOSURES:
        return config.model, label, config.resolved_parameters()
    if label in MODELS:
        accepted = MODELS[label].defaults
        given = {k: v for k, v in config.parameters.items() if k in accepted}
        check_parameters(given, label, config.closure)
        return label, config.closure, MODELS[label].resolve(given)
    raise ValueError(
        f"--compare item {label!r} is neither a closure ({', '.join(CLOSURES)}) nor a model "
        f"({', '.join(MODELS)})"
    )


def _variants(case: OrientationCase, compare: Sequence[str]) -> tuple[list[str], list]:
    """Labels and (model, closure, parameters) of the case and its comparison variants."""
    variants = [
        (case.orientation.model, case.orientation.closure, case.orientation.resolved_parameters())
    ]
    labels = [f"{case.orientation.model} + {case.orientation.closure}"]
    for label in compare:
        variant = _variant(case, label)
        if variant[:2] != variants[0][:2]:
            variants.append(variant)
            labels.append(f"{variant[0]} + {variant[1]}")
    return labels, variants


def _output_times(case: OrientationCase) -> tuple[HomogeneousFlow, np.ndarray, np.ndarray]:
    flow = make_flow(case.flow.function_name, case.flow.rate, case.flow.elongation_rate)
    strain = np.linspace(0.0, case.run.strain, case.output.count)
    return flow, strain, flow.time_for_strain(strain)


def run_orientation_case(
    case: OrientationCase,
    compare: Sequence[str] = (),
    *,
    out: str | Path | None = None,
    restart: bool = False,
    progress=None,
) -> OrientationResult:
    """Integrate the case and each comparison variant (closure or model names).

    ``out`` None: in memory, one :func:`evolve` call per variant. A folder: in the
    simulation loop (module docstring), which writes the results folder as
    :func:`write_orientation_results` does and checkpoints; ``restart=True`` continues
    from the newest checkpoint; ``progress`` gets ``{"time", "end_time", "strain"}`` after
    every output. Raises :class:`OrientationRunError` if the integration fails."""
    if out is not None:
        return _run_in_loop(case, compare, Path(out), restart, progress)
    flow, strain, times = _output_times(case)
    A0 = case.fibers.initial_tensor()
    labels, variants = _variants(case, compare)
    runs = []
    for label, (model, closure_name, parameters) in zip(labels, variants, strict=True):
        stats = IntegrationStats()
        start = time.perf_counter()
        A = evolve(
            A0,
            flow.velocity_gradient,
            times,
            model=model,
            xi=case.fibers.xi,
            closure=closure_name,
            rtol=case.run.rtol,
            atol=case.run.atol,
            stats=stats,
            **parameters,
        )
        runs.append(
            OrientationRun(
                label, model, closure_name, parameters, A, stats, time.perf_counter() - start
            )
        )
    return OrientationResult(case=case, strain=strain, time_s=times, runs=runs)


class OrientationRunError(SimulationError):
    """An orientation run that stopped early (the integrator exceeded its steps)."""


@dataclass
class OrientationRunState:
    """The loop's state: output ``index``, time (s), A of every variant ``(V, 3, 3)``, the
    step size (s) and the rate ``(V, 6)`` each variant's integrator carries on, and its
    counts ``(V, 3)`` (accepted, rejected steps, rate evaluations)."""

    index: int
    time: float
    A: np.ndarray
    next_step: np.ndarray
    next_rate: np.ndarray
    counts: np.ndarray


class OrientationRunModel:
    """The orientation case as a :class:`~smcsim.simulation.protocol.Model`: one step per
    output interval; the history row holds the strain, the time and A of every variant
    (``history.csv`` gets the case's, ``history_<model>_<closure>.csv`` the others')."""

    errors = (RuntimeError,)
    history_every_step = False

    def __init__(self, case: OrientationCase, compare: Sequence[str] = ()) -> None:
        self.case, self.name = case, case.name
        self.flow, self.strain, self.times = _output_times(case)
        self.labels, self.variants = _variants(case, compare)
        self.columns = tuple(
            name for k in range(len(self.variants))
            for name in (_HISTORY_COLUMNS if k == 0 else _HISTORY_COLUMNS[2:])
        )  # fmt: skip
        self.interval = float(self.times[-1]) / (self.strain.size - 1)
        self._rows: list[list[float]] = []

    def initial_state(self) -> OrientationRunState:
        n = len(self.variants)
        A0 = np.broadcast_to(self.case.fibers.initial_tensor(), (n, 3, 3)).copy()
        return OrientationRunState(
            0, 0.0, A0, np.full(n, np.nan), np.full((n, 6), np.nan), np.zeros((n, 3), int)
        )

    def time(self, state: OrientationRunState) -> float:
        return state.time

    def open_outputs(self, out: Path, restart_time: float | None) -> None:
        self.out = out

    def prepare(self, state: OrientationRunState, cap: float) -> int:
        """The next output index: the step ends there."""
        return state.index + 1

    def history_row(self, state: OrientationRunState, record) -> list[float]:
        row = [float(self.strain[state.index]), state.time]
        for A in state.A:
            row.extend(A.reshape(9).tolist())
        return row

    def finished(self, state: OrientationRunState, record) -> bool:
        return state.index + 1 >= self.times.size  # the last output

    def write_output(self, state, record, index: int, final: bool) -> None:
        """Nothing per output: the history holds every output."""

    def advance(self, state: OrientationRunState, record: int) -> OrientationRunState:
        t = np.array([state.time, self.times[record]])
        A, steps, counts = state.A.copy(), state.next_step.copy(), state.counts.copy()
        rates = state.next_rate.copy()
        for k, (model, closure_name, parameters) in enumerate(self.variants):
            stats = IntegrationStats()
            A[k] = evolve(
                state.A[k], self.flow.velocity_gradient, t, model=model, xi=self.case.fibers.xi,
                closure=closure_name, rtol=self.case.run.rtol, atol=self.case.run.atol,
                stats=stats, first_step=None if np.isnan(steps[k]) else float(steps[k]),
                first_rate=None if np.isnan(steps[k]) else rates[k : k + 1], **parameters,
            )[-1]  # fmt: skip
            steps[k], rates[k] = stats.next_step, stats.next_rate[0]
            counts[k] += (stats.accepted_steps, stats.rejected_steps, stats.rate_evaluations)
        return OrientationRunState(record, float(self.times[record]), A, steps, rates, counts)

    def progress(self, state: OrientationRunState, record) -> dict[str, float]:
        return {"time": state.time, "end_time": float(self.times[-1]),
                "strain": float(self.strain[state.index])}  # fmt: skip

    def checkpoint(self, state: OrientationRunState) -> tuple[dict, dict]:
        arrays = {"A": state.A, "next_step": state.next_step, "next_rate": state.next_rate,
                  "counts": state.counts}  # fmt: skip
        return arrays, {"index": state.index, "time": state.time}

    def restore(self, arrays: dict, scalars: dict) -> OrientationRunState:
        return OrientationRunState(
            int(scalars["index"]), float(scalars["time"]), np.asarray(arrays["A"]),
            np.asarray(arrays["next_step"]), np.asarray(arrays["next_rate"]),
            np.asarray(arrays["counts"]).astype(int),
        )  # fmt: skip

    def complete_history(self, rows: list[list[float]]) -> tuple[tuple[str, ...], list]:
        """``history.csv`` holds the case's run; the variants' columns are kept for
        :meth:`finish`."""
        self._rows = rows
        return tuple(_HISTORY_COLUMNS), [row[: len(_HISTORY_COLUMNS)] for row in rows]

    def result(self, state: OrientationRunState, wall_time_s: float) -> OrientationResult:
        """The in-memory result of the rows so far."""
        table = np.array(self._rows, dtype=float).reshape(len(self._rows), -1)
        runs = []
        for k, (label, (model, closure_name, parameters)) in enumerate(
            zip(self.labels, self.variants, strict=True)
        ):
            A = table[:, 2 + 9 * k : 11 + 9 * k].reshape(-1, 3, 3)
            accepted, rejected, evaluations = (int(n) for n in state.counts[k])
            stats = IntegrationStats(accepted, rejected, evaluations, float(state.next_step[k]))
            runs.append(OrientationRun(label, model, closure_name, parameters, A, stats,
                                       wall_time_s))  # fmt: skip
        return OrientationResult(self.case, table[:, 0], table[:, 1], runs)

    def summary(self, state: OrientationRunState, rows: list[list[float]]) -> dict:
        return {}

    def finish(self, state: OrientationRunState, rows: list[list[float]], out: Path) -> None:
        """Nothing: :func:`run_orientation_case` writes the files of the result."""


def _run_in_loop(
    case: OrientationCase, compare: Sequence[str], out: Path, restart: bool, progress
) -> OrientationResult:
    model = OrientationRunModel(case, compare)
    start = time.perf_counter()
    simulation = Simulation(
        model, out, {**case.model_dump(mode="json"), "compare": list(model.labels[1:])},
        output_interval=model.interval, checkpoint_interval=case.output.checkpoint_interval,
        restart=restart, progress=progress, error_type=OrientationRunError,
    )  # fmt: skip
    try:
        simulation.run()
    finally:
        if model._rows:
            result = model.result(simulation._state, time.perf_counter() - start)
            write_orientation_results(result, out)
    return result


def _strain_label(case: OrientationCase) -> str:
    return "shear strain" if "shear" in case.flow.kind else "Hencky strain"


def _history_rows(result: OrientationResult, run: OrientationRun) -> np.ndarray:
    return np.column_stack([result.strain, result.time_s, run.A.reshape(len(result.strain), 9)])


def _slug(label: str) -> str:
    return label.replace(" + ", "_")


def write_orientation_results(result: OrientationResult, out_dir: str | Path) -> dict:
    """Write ``history.csv`` (+ ``history_<model>_<closure>.csv`` per comparison run),
    ``summary.json`` and ``plots/orientation.png`` (+ ``plots/compare.png``); returns the
    summary dictionary."""
    out = Path(out_dir)
    case = result.case
    write_csv(out / "history.csv", _HISTORY_COLUMNS, _history_rows(result, result.main))
    for run in result.runs[1:]:
        write_csv(
            out / f"history_{_slug(run.label)}.csv", _HISTORY_COLUMNS, _history_rows(result, run)
        )
    title = f"{case.name}: {result.main.label}, {case.flow.kind}"
    plot_orientation_history(
        result.strain,
        result.main.A,
        out / "plots" / "orientation.png",
        title=title,
        strain_label=_strain_label(case),
    )
    if len(result.runs) > 1:
        plot_orientation_comparison(
            result.strain,
            {run.label: run.A for run in result.runs},
            out / "plots" / "compare.png",
            title=f"{case.name}: {case.flow.kind}",
            strain_label=_strain_label(case),
        )
    summary = {
        "smcsim_version": __version__,
        "case": case.model_dump(),
        "equivalent_aspect_ratio": case.fibers.equivalent_ratio,
        "shape_factor_xi": case.fibers.xi,
        "final_strain": float(result.strain[-1]),
        "final_time_s": float(result.time_s[-1]),
        "runs": [
            {
                "label": run.label,
                "model": run.model,
                "closure": run.closure,
                "parameters": run.parameters,
                "final_A": run.A[-1],
                "final_eigenvalues": np.linalg.eigvalsh(run.A[-1])[::-1],
                "accepted_steps": run.stats.accepted_steps,
                "rejected_steps": run.stats.rejected_steps,
                "rate_evaluations": run.stats.rate_evaluations,
                "wall_time_s": run.wall_time_s,
            }
            for run in result.runs
        ],
    }
    write_json(out / "summary.json", summary)
    return summary
