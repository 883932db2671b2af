"""Patch case -> membrane model -> results folder, in the
:class:`~smcsim.simulation.loop.Simulation` loop.

A run takes ``run.steps`` equal steps of ``run.end_time / run.steps`` s (a step whose
Newton iterations fail is cut in halves inside :meth:`PatchModel.step`). Per run:
``history.csv`` (one row per step: time, displacement and reaction force of the reported
boundary, nominal stress when a cross-section is given, the largest and mean damage,
Newton iterations and step cuts), ``summary.json``, ``fields.pvd`` + VTU files at
``run.outputs`` steps spread evenly over the run, t = 0 and the end included (point
displacements; per element Cauchy stress, Green strain, damage, current fiber
direction, shear angle), ``plots/force_displacement.png``, ``plots/damage.png`` and HDF5
checkpoints every ``output.checkpoint_interval`` steps (``restart=True`` continues from the
newest). A sweep writes each run to ``run_<k>/`` plus an overlay ``plots/sweep.png`` and
a combined ``summary.json``. A run whose solver fails, or that is interrupted (Ctrl-C),
keeps the history so far, its last row the state it stopped at.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smcsim.io.checkpoint import latest_checkpoint
from smcsim.io.fields import PvdCollection, write_surface_vtu
from smcsim.io.plots import plot_patch_curves, plot_patch_damage
from smcsim.io.results import CHECKPOINT_FOLDER, ResultsFolderError
from smcsim.io.schema.patch import BoundaryConfig, PatchCase, PatchOutputConfig
from smcsim.io.writers import write_json
from smcsim.patches import (
    Constraint,
    NodalLoad,
    PatchMesh,
    PatchModel,
    PatchSolverError,
    PatchState,
    TimeTable,
    element_fields,
    from_meshio,
    rectangle,
)
from smcsim.simulation.loop import Simulation, SimulationError, SimulationResult

__all__ = [
    "CHECKPOINT_INTERVAL",
    "HISTORY_COLUMNS",
    "PatchRun",
    "PatchRunError",
    "PatchRunModel",
    "build_patch_model",
    "patch_simulation",
    "run_patch_case",
]

HISTORY_COLUMNS = (
    "time_s", "displacement_m", "force_N", "nominal_stress_Pa", "max_matrix_damage",
    "max_stitching_damage", "mean_matrix_damage", "mean_stitching_damage",
    "newton_iterations", "step_cuts",
)  # fmt: skip
CHECKPOINT_INTERVAL: int = PatchOutputConfig.model_fields["checkpoint_interval"].default
"""Steps between two checkpoints of a patch run unless the case's ``[output]
checkpoint_interval`` says otherwise (the schema's default)."""


class PatchRunError(SimulationError):
    """A patch run stopped early. ``runs`` holds every run of the case so far (histories
    written); ``result`` the in-memory result of the run that stopped (None when the
    error names several runs of a sweep)."""

    def __init__(
        self, message: str, result: SimulationResult | None = None, runs: list | None = None
    ) -> None:
        super().__init__(message, result)
        self.runs = [] if runs is None else runs


@dataclass(frozen=True)
class PatchRun:
    """One run: label, case, history rows (len(HISTORY_COLUMNS) columns), summary and
    the error message when the solver stopped early."""

    label: str
    case: PatchCase
    history: np.ndarray
    summary: dict
    error: str | None = None


def _mesh(case: PatchCase, base: Path | None) -> PatchMesh:
    config = case.mesh
    if config.kind == "file":
        path = Path(config.path)
        if not path.is_absolute() and base is not None:
            path = base / path
        if not path.is_file():
            raise FileNotFoundError(f"mesh.path = {config.path!r}: no such file")
        direction = config.fiber_direction or (
            np.cos(np.deg2rad(config.fiber_angle)), np.sin(np.deg2rad(config.fiber_angle)), 0.0,
        )  # fmt: skip
        mesh = from_meshio(path, fiber_direction_vector=direction, scale=config.scale)
    else:
        nx = max(1, round(config.length / config.element_size))
        ny = max(1, round(config.width / config.element_size))
        mesh = rectangle(
            config.length, config.width, nx, ny, kind=config.element,
            fiber_angle=config.fiber_angle,
        )  # fmt: skip
        if config.fiber_direction is not None:
            mesh = PatchMesh(mesh.nodes, mesh.elements, config.fiber_direction, mesh.node_sets)
    sets = {}
    for node_set in case.node_set:
        nodes = mesh.nodes_in_box(*node_set.box)
        if nodes.size == 0:
            raise ValueError(f"node_set {node_set.name!r}: the box {node_set.box} holds no node")
        sets[node_set.name] = nodes
    return mesh.with_node_sets(**sets) if sets else mesh


def _directions(mesh: PatchMesh, boundary: BoundaryConfig, nodes: np.ndarray) -> list[np.ndarray]:
    """Unit directions of a boundary; "fiber"/"transverse" use the mean reference fiber
    direction of the elements at its nodes."""
    if boundary.directions == "fixed":
        return list(np.eye(3))
    touching = np.isin(mesh.elements, nodes).any(axis=1)
    fiber = mesh.fiber_directions[touching].mean(axis=0)
    fiber /= np.linalg.norm(fiber)
    normal = PatchMesh.reference_normals(mesh.nodes, mesh.elements)[touching].mean(axis=0)
    named = {
        "fiber": fiber,
        "transverse": np.cross(normal / np.linalg.norm(normal), fiber),
        "x": np.eye(3)[0],
        "y": np.eye(3)[1],
        "z": np.eye(3)[2],
    }
    directions = []
    for item in boundary.directions:
        vector = named[item] if isinstance(item, str) else np.asarray(item, dtype=float)
        norm = np.linalg.norm(vector)
        if not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"boundary {boundary.name!r}: direction {item!r} is not a vector")
        directions.append(vector / norm)
    return directions


def build_patch_model(case: PatchCase, base: Path | None = None) -> PatchModel:
    """The :class:`PatchModel` of a validated case (mesh, node sets, clamps, loads)."""
    mesh = _mesh(case, base)
    constraints, loads = [], []
    for boundary in case.boundary:
        nodes = _node_set(mesh, "boundary", boundary.name, boundary.nodes)
        table = _table(boundary.table)
        motion = np.asarray(boundary.motion, dtype=float)
        for direction in _directions(mesh, boundary, nodes):
            amplitude = float(motion @ direction)
            constraints.append(Constraint(nodes, tuple(direction), amplitude, table, boundary.name))
    for load in case.load:
        nodes = _node_set(mesh, "load", load.name, load.nodes)
        force = np.asarray(load.force, dtype=float)
        magnitude = float(np.linalg.norm(force))
        direction = tuple(force / magnitude)
        loads.append(NodalLoad(nodes, direction, magnitude, _table(load.table), load.name))
    return PatchModel(
        mesh, case.material, constraints, loads=loads, temperature=case.temperature,
        planar=case.run.planar,
    )  # fmt: skip


def _node_set(mesh: PatchMesh, kind: str, name: str, set_name: str) -> np.ndarray:
    try:
        return mesh.node_set(set_name)
    except KeyError as error:
        raise ValueError(f"{kind} {name!r}: {error.args[0]}") from None


def _table(pairs) -> TimeTable:
    times, factors = zip(*pairs, strict=True)
    return TimeTable(times, factors)


def _reported(case: PatchCase, model: PatchModel):
    """``(state) -> (displacement m, force N)`` of the reported boundary or load."""
    name = case.history.boundary
    if name is None:
        return None
    load = next((item for item in model.loads if item.name == name), None)
    if load is not None:
        direction = np.asarray(load.direction)

        def measure_load(state):
            moved = state.positions[load.nodes] - model.mesh.nodes[load.nodes]
            return float(np.mean(moved @ direction)), load.amplitude * load.table(state.time)

        return measure_load
    boundary = next(b for b in case.boundary if b.name == name)
    motion = np.asarray(boundary.motion, dtype=float)
    magnitude = float(np.linalg.norm(motion))
    direction = motion / magnitude if magnitude > 0.0 else np.eye(3)[0]
    nodes, table = model.mesh.node_set(boundary.nodes), _table(boundary.table)

    def measure_boundary(state):
        return magnitude * table(state.time), model.reaction(state, nodes, direction)

    return measure_boundary


def _row(case, model, state, reported, iterations, cuts) -> list[float]:
    displacement = force = stress = np.nan
    if reported is not None:
        displacement, force = reported(state)
        if case.history.cross_section is not None:
            stress = force / case.history.cross_section
    d = state.damage
    return [
        state.time, displacement, force, stress, d[..., 0].max(), d[..., 1].max(),
        d[..., 0].mean(), d[..., 1].mean(), iterations, cuts,
    ]  # fmt: skip


def _write_fields(model, state, folder: Path, index: int, pvd: PvdCollection) -> None:
    fields = element_fields(model, state)
    path = folder / "fields" / f"patch_{index:04d}.vtu"
    write_surface_vtu(
        path, state.positions, model.mesh.elements, cell_data=fields,
        point_data={"displacement_m": state.positions - model.mesh.nodes},
    )  # fmt: skip
    pvd.add(state.time, path)


def _curve(case: PatchCase, history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    column = 3 if case.history.cross_section is not None else 2
    return history[:, 1], history[:, column]


def _plot(case: PatchCase, label: str, model: PatchModel, state: PatchState, history, out):
    """``plots/force_displacement.png`` (with a reported boundary) and ``plots/damage.png``."""
    if case.history.boundary is not None:
        plot_patch_curves({label: _curve(case, history)}, out / "plots" / "force_displacement.png",
                          stress=case.history.cross_section is not None)  # fmt: skip
    fields = element_fields(model, state)
    plot_patch_damage(
        state.positions, model.mesh.elements,
        {"matrix damage D_M": fields["matrix_damage"],
         "stitching damage D_S": fields["stitching_damage"]},
        out / "plots" / "damage.png", title=f"{label}: t = {state.time:.3g} s",
    )  # fmt: skip


def _summary(case: PatchCase, model: PatchModel, state: PatchState, history) -> dict:
    """The numbers of ``summary.json`` (the loop adds case, version, wall time and error):
    mesh size, steps, final time, damage, Newton iterations and cuts, and with a reported
    boundary the peak force, its displacement, the external work (trapezoidal integral of
    force over displacement, J) and the peak nominal stress."""
    force = history[:, 2]
    summary = {
        "nodes": model.mesh.node_count,
        "elements": model.mesh.element_count,
        "element_kind": model.mesh.kind,
        "steps": len(history) - 1,
        "final_time_s": state.time,
        "max_matrix_damage": float(state.damage[..., 0].max()),
        "max_stitching_damage": float(state.damage[..., 1].max()),
        "newton_iterations": int(history[:, 8].sum()),
        "step_cuts": int(history[:, 9].sum()),
    }
    if np.all(np.isfinite(force)):
        peak = int(np.argmax(np.abs(force)))
        displacement = history[:, 1]
        summary |= {
            "max_force_N": float(force[peak]),
            "displacement_at_max_force_m": float(displacement[peak]),
            "external_work_J": float(np.trapezoid(force, displacement)),
        }
        if case.history.cross_section is not None:
            summary["max_nominal_stress_Pa"] = float(history[peak, 3])
    return summary


@dataclass(frozen=True)
class PatchRunState:
    """A patch run between two steps: the converged ``patch`` state, the ``steps`` taken
    and the Newton ``iterations`` and time-step ``cuts`` of the step that reached it
    (0 at the start)."""

    patch: PatchState
    steps: int = 0
    iterations: int = 0
    cuts: int = 0


@dataclass(frozen=True)
class _Step:
    """The step planned at a state: the state it reaches (None once the run has taken
    its ``run.steps`` steps)."""

    reached: PatchRunState | None


class PatchRunModel:
    """A patch run for the :class:`~smcsim.simulation.loop.Simulation` loop (see
    :mod:`smcsim.simulation.protocol`): one history row per step.

    The step is ``run.end_time / run.steps`` s whatever the loop's cap, which the
    schedules it is given keep at one step: outputs every step (``output_interval``
    = :attr:`dt`, the VTU files written at :attr:`output_steps`) and the end at
    ``run.end_time``. :meth:`time` is the nominal time ``steps x dt`` those schedules
    count in; the state's own time sums the steps (equal to it up to rounding).
    :meth:`prepare` solves the step (Newton, cut in halves where it fails), so a step
    that cannot converge raises :class:`PatchSolverError` there and the run stops with
    the results so far.

    ``dt`` is the step in s, ``output_steps`` the step numbers whose state is written as
    VTU (``run.outputs`` of them, rounded from an even spacing, 0 and ``run.steps``
    included).
    """

    errors = (PatchSolverError,)
    history_every_step = True

    def __init__(self, case: PatchCase, label: str | None = None, base: Path | None = None):
        self.case = case
        self.name = case.name
        self.label = case.name if label is None else label
        self.columns = HISTORY_COLUMNS
        self.model = build_patch_model(case, base)
        self.reported = _reported(case, self.model)
        run = case.run
        self.dt = run.end_time / run.steps
        self.output_steps = frozenset(
            np.linspace(0, run.steps, case.output.count).round().astype(int).tolist()
        )
        self._stopped_row: list[float] | None = None

    def initial_state(self) -> PatchRunState:
        return PatchRunState(self.model.initial_state())

    def time(self, state: PatchRunState) -> float:
        """The nominal time ``steps x dt`` s of ``state`` (class docstring)."""
        return state.steps * self.dt

    def open_outputs(self, out: Path, restart_time: float | None) -> None:
        self.out = out
        path = out / "fields.pvd"
        self.pvd = (
            PvdCollection(path)
            if restart_time is None
            else PvdCollection.from_existing(path, restart_time=restart_time)
        )

    def prepare(self, state: PatchRunState, cap: float) -> _Step:
        """The step from ``state`` (class docstring); ``cap`` is not used. A step that
        fails or is interrupted leaves the row of ``state`` for :meth:`complete_history`."""
        if state.steps >= self.case.run.steps:
            return _Step(None)
        try:
            patch, report = self.model.step(state.patch, self.dt)
        except (PatchSolverError, KeyboardInterrupt):
            self._stopped_row = self.history_row(state, None)
            raise
        return _Step(PatchRunState(patch, state.steps + 1, report.iterations, report.cuts))

    def history_row(self, state: PatchRunState, record: _Step | None) -> list[float]:
        return _row(self.case, self.model, state.patch, self.reported, state.iterations,
                    state.cuts)  # fmt: skip

    def finished(self, state: PatchRunState, record: _Step) -> bool:
        """All ``run.steps`` steps are taken."""
        return record.reached is None

    def write_output(self, state: PatchRunState, record, index: int, final: bool) -> None:
        """The VTU of ``state`` at an output step, and of the last state of a run stopped
        before its end; named by the step number."""
        early = final and state.steps < self.case.run.steps
        if state.steps in self.output_steps or early:
            _write_fields(self.model, state.patch, self.out, state.steps, self.pvd)

    def advance(self, state: PatchRunState, record: _Step) -> PatchRunState:
        return record.reached

    def progress(self, state: PatchRunState, record: _Step) -> dict[str, float]:
        return {"time": state.patch.time, "end_time": self.case.run.end_time,
                "steps": state.steps, "newton_iterations": state.iterations}  # fmt: skip

    def checkpoint(self, state: PatchRunState) -> tuple[dict, dict]:
        p = state.patch
        arrays = {"positions": p.positions, "strain": p.strain, "damage": p.damage,
                  "stress": p.stress, "forces": p.forces}  # fmt: skip
        scalars = {"time": p.time, "steps": state.steps, "iterations": state.iterations,
                   "cuts": state.cuts, "dt": self.dt}  # fmt: skip
        return arrays, scalars

    def restore(self, arrays: dict, scalars: dict) -> PatchRunState:
        """The checkpointed state; refused (:class:`ResultsFolderError`) when the case's
        step ``end_time / steps`` is not the checkpoint's."""
        if scalars["dt"] != self.dt:
            raise ResultsFolderError(
                f"--restart: the checkpoint's run steps dt = {scalars['dt']:.6g} s, this case "
                f"run.end_time / run.steps = {self.dt:.6g} s (expected the end_time and steps "
                "the run was started with)"
            )
        patch = PatchState(
            time=float(scalars["time"]), positions=arrays["positions"],
            strain=arrays["strain"], damage=arrays["damage"], stress=arrays["stress"],
            forces=arrays["forces"],
        )  # fmt: skip
        return PatchRunState(patch, int(scalars["steps"]), int(scalars["iterations"]),
                             int(scalars["cuts"]))  # fmt: skip

    def complete_history(self, rows: list) -> tuple[tuple[str, ...], list]:
        """The rows, and the row of the state a failed or interrupted step started from."""
        if self._stopped_row is not None:
            rows = [*rows, self._stopped_row]
        return self.columns, rows

    def summary(self, state: PatchRunState, rows: list) -> dict:
        return _summary(self.case, self.model, state.patch, np.array(rows, dtype=float))

    def finish(self, state: PatchRunState, rows: list, out: Path) -> None:
        _plot(self.case, self.label, self.model, state.patch, np.array(rows, dtype=float), out)


def patch_simulation(
    case: PatchCase,
    out: str | Path,
    *,
    label: str | None = None,
    base: Path | None = None,
    restart: bool = False,
    progress: Callable[[dict], None] | None = None,
    checkpoint_interval: int | None = None,
    max_steps: int | None = None,
) -> Simulation:
    """The :class:`Simulation` of one patch run (no sweep) into ``out``: a
    :class:`PatchRunModel`, outputs offered every step, checkpoints every
    ``checkpoint_interval`` steps (None: the case's ``output.checkpoint_interval``), the end
    at ``run.end_time`` or after ``max_steps`` steps (None: the case's ``run.max_steps``,
    unset: no limit); it raises :class:`PatchRunError` when a step fails."""
    model = PatchRunModel(case, label, base)
    if checkpoint_interval is None:
        checkpoint_interval = case.output.checkpoint_interval
    if max_steps is None:
        max_steps = case.run.max_steps
    return Simulation(
        model, Path(out), case.model_dump(), output_interval=model.dt,
        checkpoint_interval=checkpoint_interval, end_time=case.run.end_time,
        max_steps=max_steps, restart=restart, progress=progress, error_type=PatchRunError,
    )  # fmt: skip


def run_patch_case(
    case: PatchCase,
    out_dir: str | Path,
    *,
    base: Path | None = None,
    progress: Callable[[str, float, float], None] | None = None,
    restart: bool = False,
) -> list[PatchRun]:
    """Run a patch case (or each run of its sweep) into ``out_dir``; returns the runs.

    ``progress(label, time s, end time s)`` is called at every step. ``restart``
    continues each run from the newest checkpoint in its folder (in a sweep, a run
    folder without a checkpoint starts from the beginning). Raises
    :class:`PatchRunError` (with the runs so far, all written) when a solver stops
    early, ``ValueError``/``FileNotFoundError`` for a case that cannot be built or a
    folder that cannot be restarted; Ctrl-C writes the results of the run under way and
    re-raises ``KeyboardInterrupt``.
    """
    out = Path(out_dir)
    labelled = case.runs()
    runs, stopped = [], []
    for index, (label, run_case) in enumerate(labelled):
        folder = out if len(labelled) == 1 else out / f"run_{index + 1}"
        resume = restart and (
            len(labelled) == 1 or latest_checkpoint(folder / CHECKPOINT_FOLDER) is not None
        )
        report = None
        if progress is not None:

            def report(values: dict, label: str = label) -> None:
                progress(label, values["time"], values["end_time"])

        simulation = patch_simulation(run_case, folder, label=label, base=base,
                                      restart=resume, progress=report)  # fmt: skip
        try:
            result, error = simulation.run(), None
        except PatchRunError as failure:
            result, error = failure.result, failure.result.summary["error"]
            stopped.append(result)
        history = np.array(result.rows, dtype=float).reshape(-1, len(HISTORY_COLUMNS))
        runs.append(PatchRun(label, run_case, history, result.summary, error))
    if len(labelled) > 1:
        write_json(out / "summary.json", {"runs": [{"label": r.label} | r.summary for r in runs]})
        if case.history.boundary is not None:
            plot_patch_curves({r.label: _curve(r.case, r.history) for r in runs},
                              out / "plots" / "sweep.png",
                              stress=case.history.cross_section is not None)  # fmt: skip
    failed = [r for r in runs if r.error]
    if failed:
        message = "; ".join(f"{r.label}: {r.error}" for r in failed)
        raise PatchRunError(message, stopped[0] if len(stopped) == 1 else None, runs)
    return runs
