"""Direct Bundle Simulation in a prescribed flow: case -> bundles -> results folder.

``run_bundle_case`` builds the bundles (explicit ``[[line]]`` bundles and generated
``[[stack]]`` boxes, thesis 5.1.2), the driving flow (analytic, or a flow run's
``fields.pvd`` read back as a grid sequence) and the contact law, then steps with
:class:`~smcsim.bundles.stepping.BundleStepper`: ``dt = min(max_step, courant x bundle
thickness / largest fluid speed, time to the next output)``. It writes

- ``history.csv``: one row per output time: time, contact pairs, touching pairs, contacts
  per segment, mean curvature, the global orientation tensor, bundle length drift and the
  total drag on the bundles (and, with ``[macro] enabled``, the macro model's A);
- ``bundles.pvd`` + ``bundles/bundles_#####.vtp``: segments as line cells with their
  direction, |p_x|, |p_y|, |p_z|, curvature, contacts and bundle id, nodes with curvature
  and displacement;
- with ``[mapping] spacing``: ``mapped.pvd`` + VTU of the fiber volume fraction, the
  orientation tensor and the fiber-matrix separation on an evaluation grid;
- ``summary.json``, ``plots/*.png`` (bundles top view, A over time, maps) and HDF5
  checkpoints (``--restart`` continues from the newest).
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from smcsim.analysis.bundle_stats import global_orientation, node_displacement
from smcsim.analysis.curvature import node_curvature, segment_curvature
from smcsim.analysis.mapping import map_to_grid, separation_regions
from smcsim.bundles.contacts import ContactLaw
from smcsim.bundles.data import Bundles, concatenate, straight_bundle
from smcsim.bundles.flows import (
    Flow,
    GridVelocitySequence,
    MoldWalls,
    PlanarElongation,
    SimpleShear,
    SqueezeFlow,
    UniaxialElongation,
)
from smcsim.bundles.generation import BundleSpec, generate_bundles
from smcsim.bundles.stepping import BundleState, BundleStepper, StepReport
from smcsim.geometry.charges import Stack
from smcsim.geometry.grid import CartesianGrid
from smcsim.io.fields import (
    PvdCollection,
    read_grid_series,
    write_grid_vtu,
    write_segments_vtp,
)
from smcsim.io.plots import plot_bundle_history, plot_bundles_top_view, plot_top_maps
from smcsim.io.schema import BundleCase
from smcsim.orientation import evolve
from smcsim.orientation.contacts import orientation_functions, spherocylinder_excluded_volume
from smcsim.simulation.loop import Simulation, SimulationError, SimulationResult

__all__ = [
    "HISTORY_COLUMNS",
    "BundleRun",
    "BundleRunError",
    "build_bundle_model",
    "run_bundle_case",
]

HISTORY_COLUMNS = (
    "time_s", "dt_s", "steps", "contact_pairs", "touching_pairs", "contacts_per_segment",
    "mean_curvature_1_m", "A_xx", "A_yy", "A_zz", "A_xy", "A_xz", "A_yz",
    "length_drift_max", "length_drift_mean", "drag_x_N", "drag_y_N", "drag_z_N",
    "uncovered_nodes",
)  # fmt: skip
MACRO_COLUMNS = ("macro_A_xx", "macro_A_yy", "macro_A_zz")


class BundleRunError(SimulationError):
    """A bundle run that cannot start or continue (the message says why)."""


@dataclass
class BundleModel:
    """Everything a run needs: the bundles, the flow, the stepper and the generation
    report (None without stacks)."""

    case: BundleCase
    bundles: Bundles
    flow: Flow
    stepper: BundleStepper
    generation: dict | None


BundleRun = SimulationResult
"""A finished bundle run in memory (history rows by column name, summary)."""


def _line_bundle(config) -> Bundles:
    if config.direction is not None:
        direction = np.asarray(config.direction, dtype=float)
    else:
        angle = np.radians(config.angle)
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
    return straight_bundle(
        config.center, direction, length=config.length, elements=config.elements,
        area=config.area, width=config.width, youngs_modulus=config.youngs_modulus,
    )  # fmt: skip


def _stack_bundles(case: BundleCase) -> tuple[Bundles, dict]:
    stacks = [Stack(origin=s.origin, size=s.size, temperature=300.0) for s in case.stack]
    specs = [
        BundleSpec(
            length=s.length,
            elements=s.elements,
            volume_fraction=s.volume_fraction,
            area=s.area,
            width=s.width,
            youngs_modulus=s.youngs_modulus,
            initial_orientation=s.initial_orientation,
            cut=s.cut,
        )
        for s in case.stack
    ]
    bundles, report = generate_bundles(stacks, specs, seed=case.run.seed)
    return bundles, report.as_dict()


def _flow(case: BundleCase, base: Path | None) -> Flow:
    f = case.flow
    if f.kind == "simple_shear":
        return SimpleShear(shear_rate=f.rate, viscosity=f.viscosity, y0=f.center[1])
    if f.kind == "planar_elongation":
        return PlanarElongation(rate=f.rate, viscosity=f.viscosity, center=f.center)
    if f.kind == "uniaxial_elongation":
        return UniaxialElongation(rate=f.rate, viscosity=f.viscosity, center=f.center)
    if f.kind == "squeeze":
        return SqueezeFlow(
            initial_gap=f.initial_gap, speed=f.speed, viscosity=f.viscosity,
            center=f.center[:2], mode=f.mode, slip=f.slip,
        )  # fmt: skip
    path = Path(f.path)
    if not path.is_absolute() and base is not None:
        path = base / path
    series = read_grid_series(path)
    fields = series.fields
    if "velocity_m_s" not in fields:
        raise BundleRunError(f"{path} has no velocity_m_s cell field")
    active = series.present.copy()
    if "fluid" in fields:
        active &= fields["fluid"] > 0.5
    elif "fill" in fields:
        active &= fields["fill"] > 0.5
    viscosity = fields.get("viscosity_Pa_s")
    if viscosity is None:
        viscosity = f.viscosity
    else:
        viscosity = np.where(active, viscosity, f.viscosity)
    sequence = GridVelocitySequence(
        origin=series.origin, spacing=series.spacing, times=series.times,
        velocity=fields["velocity_m_s"], active=active, viscosity=viscosity,
    )  # fmt: skip
    if f.flow_case is None:
        return sequence
    return _mold_walls(sequence, f.flow_case, path, base)


def _mold_walls(sequence: GridVelocitySequence, flow_case: str, pvd: Path, base) -> MoldWalls:
    """The mold of the flow case whose run wrote ``pvd``, its stroke from the run's
    ``history.csv`` (``stroke = initial gap - gap_m``, linear in time)."""
    from smcsim.io.schema import CavityFlowCase, load_case
    from smcsim.simulation.flow import build_flow_model

    source = Path(flow_case)
    if not source.is_absolute() and base is not None and (base / source).is_file():
        source = base / source
    case = load_case(str(source))
    if not isinstance(case, CavityFlowCase):
        raise BundleRunError(f"flow.flow_case {flow_case!r} is a {case.solver!r} case, not flow")
    model = build_flow_model(case)
    history = pvd.parent / "history.csv"
    if not history.is_file():
        raise BundleRunError(f"{history} (the flow run's gap over time) does not exist")
    with history.open(newline="") as file:
        rows = list(csv.DictReader(file))
    times = np.array([float(row["time_s"]) for row in rows])
    strokes = model.initial_gap - np.array([float(row["gap_m"]) for row in rows])
    return MoldWalls(sequence, model.mold, lambda t: float(np.interp(t, times, strokes)))


def _contact_law(case: BundleCase) -> ContactLaw | None:
    config = case.interaction
    if not config.enabled:
        return None
    given = {
        name: getattr(config, name)
        for name in ("stiffness", "friction", "gap_star0", "interaction_range")
        if getattr(config, name) is not None
    }
    return ContactLaw(lubrication=config.lubrication, **given)


def build_bundle_model(case: BundleCase, base: Path | None = None) -> BundleModel:
    """Bundles, flow and stepper of ``case`` (``base``: folder for a relative flow path)."""
    parts, generation = [_line_bundle(line) for line in case.line], None
    if case.stack:
        generated, generation = _stack_bundles(case)
        parts.append(generated)
    bundles = concatenate(parts)
    flow = _flow(case, base)
    stepper = BundleStepper(
        bundles, flow, resistance=case.run.resistance, contact_law=_contact_law(case),
        inextensible=case.run.inextensible, bending=case.run.bending,
        drag_aspect=case.run.drag_aspect, contact_scheme=case.interaction.scheme or "explicit",
    )  # fmt: skip
    _, _, covered = flow.sample(bundles.nodes, stepper.kernel_length, 0.0)
    if not np.all(covered):
        missing = int(np.count_nonzero(~covered))
        raise BundleRunError(
            f"the velocity field grid does not cover the bundles: {missing} of "
            f"{bundles.node_count} nodes have no filled cell within one segment length at "
            "t = 0; the flow field must cover the stacks"
        )
    return BundleModel(case, bundles, flow, stepper, generation)


def _macro_reference(model: BundleModel, times: np.ndarray) -> np.ndarray | None:
    config = model.case.macro
    if not config.enabled:
        return None
    if model.flow.velocity_gradient(0.0) is None:
        raise BundleRunError("[macro] needs a homogeneous flow (an analytic flow with slip)")
    A0 = global_orientation(model.bundles)
    times = np.asarray(times, dtype=float)
    orientation = model.case.orientation
    return evolve(
        A0, model.flow.velocity_gradient, times, model=orientation.model,
        xi=model.case.fibers.xi, closure=orientation.closure,
        **orientation.resolved_parameters(),
    )  # fmt: skip


def _segment_fields(model: BundleModel, state: BundleState, contacts, curvature) -> dict:
    bundles = model.bundles
    vectors = bundles.segment_vectors(state.nodes)
    directions = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    segments = np.zeros(bundles.segment_count, dtype=np.int32) if contacts is None else contacts
    return {
        "direction": directions,
        "abs_px": np.abs(directions[:, 0]),
        "abs_py": np.abs(directions[:, 1]),
        "abs_pz": np.abs(directions[:, 2]),
        "curvature_1_m": segment_curvature(state.nodes, bundles.offsets, curvature),
        "contacts": segments.astype(np.int32),
        "bundle_id": bundles.segment_bundle.astype(np.int32),
        "area_m2": bundles.area[bundles.segment_bundle],
        "stretch": bundles.segment_lengths(state.nodes) / bundles.rest_length - 1.0,
    }


def _write_bundles(model, state, initial_nodes, contacts, curvature, out, index) -> Path:
    """The VTP of one output; ``curvature`` (N,) is the node curvature (5.42)."""
    bundles = model.bundles
    start = bundles.segment_start
    path = out / "bundles" / f"bundles_{index:05d}.vtp"
    write_segments_vtp(
        path, state.nodes, np.stack([start, start + 1], axis=1),
        point_data={
            "curvature_1_m": curvature,
            "displacement_m": node_displacement(initial_nodes, state.nodes),
        },
        cell_data=_segment_fields(model, state, contacts, curvature),
    )  # fmt: skip
    return path


def _mapping_grid(model: BundleModel, nodes: np.ndarray) -> CartesianGrid:
    spacing = np.asarray(model.case.mapping.spacing, dtype=float)
    low, high = nodes.min(axis=0), nodes.max(axis=0)
    shape = np.maximum(np.ceil((high - low) / spacing - 1e-9).astype(int), 1)
    centre = 0.5 * (low + high)
    origin = centre - 0.5 * shape * spacing
    return CartesianGrid(origin=tuple(origin), spacing=tuple(spacing), shape=tuple(shape))


def _write_mapped(model, state, out: Path, index: int, plots: bool):
    grid = _mapping_grid(model, state.nodes)
    mapped = map_to_grid(model.bundles, grid, state.nodes)
    shape = grid.shape
    fraction = mapped.fiber_volume_fraction.reshape(shape)
    orientation = mapped.orientation.reshape(*shape, 3, 3)
    separation = separation_regions(
        mapped.fiber_volume_fraction, model.case.mapping.threshold, grid_shape=shape,
        cell_volume=grid.cell_volume,
    )  # fmt: skip
    path = out / "mapped" / f"mapped_{index:05d}.vtu"
    write_grid_vtu(
        path, grid.origin, grid.spacing, shape,
        {"fiber_volume_fraction": fraction, "orientation": orientation,
         "separated": separation.below.reshape(shape).astype(np.uint8)},
    )  # fmt: skip
    if plots:
        length = mapped.fiber_length.reshape(shape)
        column = length.sum(axis=2)
        total = np.where(column > 0.0, column, np.nan)  # columns without fiber stay blank
        maps = {
            "A_xx": (orientation[..., 0, 0] * length).sum(axis=2) / total,
            "A_yy": (orientation[..., 1, 1] * length).sum(axis=2) / total,
            "fiber volume fraction": fraction.mean(axis=2),
        }
        plot_top_maps(out / "plots" / "mapped.png", grid.origin, grid.spacing, maps,
                      title=f"{model.case.name}: t = {state.time:.3f} s")  # fmt: skip
    return path, separation


def _history_row(model, state, steps, dt, report, initial_lengths, curvature) -> list:
    bundles = model.bundles
    A = global_orientation(bundles, state.nodes)
    drift = bundles.bundle_lengths(state.nodes) / initial_lengths - 1.0
    contacts = report.contacts_per_segment if report is not None else None
    per_segment = float(np.mean(contacts)) if contacts is not None else 0.0
    drag = report.drag_force.sum(axis=0) if report is not None else np.zeros(3)
    return [
        state.time, dt, steps,
        0 if report is None else report.contact_pairs,
        0 if report is None else report.touching_pairs,
        per_segment, float(curvature.mean()),
        A[0, 0], A[1, 1], A[2, 2], A[0, 1], A[0, 2], A[1, 2],
        float(np.max(np.abs(drift))), float(np.mean(drift)), *drag,
        0 if report is None else report.uncovered_nodes,
    ]  # fmt: skip


def _contact_statistics(model: BundleModel, nodes: np.ndarray, contacts) -> list[dict]:
    """Per ``[[stack]]`` box: touching partners per segment at the start (all segments with
    their midpoint in the box, and the inner ones, at least l + d_b from the side faces and
    l |p_z|max + d_b from the top and bottom, whose neighbourhood lies in the stack) against
    the excluded-volume estimate (physics.md section 1, Toll 1993): number density
    ``n = f / (A_b l)`` times the spherocylinder excluded volume with the contact distance
    d_b and the stack's Phi1."""
    bundles = model.bundles
    start = bundles.segment_start
    middle = 0.5 * (nodes[start] + nodes[start + 1])
    vectors = nodes[start + 1] - nodes[start]
    lengths = np.linalg.norm(vectors, axis=1)
    thickness = bundles.thickness[bundles.segment_bundle]
    area = bundles.area[bundles.segment_bundle]
    statistics = []
    for config in model.case.stack:
        low = np.asarray(config.origin, dtype=float)
        high = low + np.asarray(config.size, dtype=float)
        inside = np.all((middle >= low) & (middle <= high), axis=1)
        if not np.any(inside):
            continue
        l = float(lengths[inside].mean())
        d = float(thickness[inside].mean())
        tilt = float(np.max(np.abs(vectors[inside, 2]) / lengths[inside]))
        margin = np.array([l + d, l + d, l * tilt + d])
        inner = inside & np.all((middle > low + margin) & (middle < high - margin), axis=1)
        phi1 = orientation_functions(vectors[inside] / lengths[inside, None], seed=0)[0]
        density = config.volume_fraction / float(area[inside].mean() * l)
        estimate = density * float(spherocylinder_excluded_volume(l, d, phi1))
        statistics.append({
            "volume_fraction": config.volume_fraction,
            "segments": int(inside.sum()),
            "inner_segments": int(inner.sum()),
            "contacts_per_segment": float(contacts[inside].mean()),
            "contacts_per_segment_inner": float(contacts[inner].mean()) if inner.any() else None,
            "estimate_excluded_volume": estimate,
            "phi1": float(phi1),
        })  # fmt: skip
    return statistics


@dataclass
class BundleRunState:
    """The state of a bundle run between two steps: the bundles, the report and length of
    the last step (None and 0 at the start and after a restart) and the steps so far."""

    bundles: BundleState
    report: Any = None
    dt: float = 0.0
    steps: int = 0


class BundleRunModel:
    """A bundle run for the :class:`~smcsim.simulation.loop.Simulation` loop (see
    :mod:`smcsim.simulation.protocol`): one history row per output time."""

    errors = ()
    history_every_step = False

    def __init__(self, model: BundleModel) -> None:
        self.model = model
        self.case = model.case
        self.name = model.case.name
        self.columns = HISTORY_COLUMNS
        self.initial = model.stepper.initial_state()
        self.initial_lengths = model.bundles.bundle_lengths(self.initial.nodes)
        self.statistics = None
        self.last_separation = None
        self.macro = None

    def initial_state(self) -> BundleRunState:
        return BundleRunState(self.initial)

    def time(self, state: BundleRunState) -> float:
        return state.bundles.time

    def open_outputs(self, out: Path, restart_time: float | None) -> None:
        self.out = out
        paths = (out / "bundles.pvd", out / "mapped.pvd")
        mapped = self.case.mapping.spacing is not None
        if restart_time is None:
            self.pvd = PvdCollection(paths[0])
            self.mapped_pvd = PvdCollection(paths[1]) if mapped else None
        else:
            self.pvd = PvdCollection.from_existing(paths[0], restart_time=restart_time)
            self.mapped_pvd = (
                PvdCollection.from_existing(paths[1], restart_time=restart_time) if mapped else None
            )

    def prepare(self, state: BundleRunState, cap: float) -> float:
        """The next step: ``min(max_step, courant x thickness / fastest flow, cap)`` s."""
        run = self.case.run
        cap = min(cap, max(run.end_time - state.bundles.time, 0.0))
        return min(run.max_step, self.model.stepper.stable_step(state.bundles, run.courant), cap)

    def _curvature(self, state: BundleRunState) -> np.ndarray:
        return node_curvature(state.bundles.nodes, self.model.bundles.offsets)

    def history_row(self, state: BundleRunState, record: float) -> list:
        return _history_row(self.model, state.bundles, state.steps, state.dt, state.report,
                            self.initial_lengths, self._curvature(state))  # fmt: skip

    def finished(self, state: BundleRunState, record: float) -> bool:
        return False  # the loop stops at end_time and max_steps

    def write_output(self, state: BundleRunState, record, index: int, final: bool) -> None:
        report = state.report
        contacts = None if report is None else report.contacts_per_segment
        curvature = self._curvature(state)
        path = _write_bundles(self.model, state.bundles, self.initial.nodes, contacts,
                              curvature, self.out, index)  # fmt: skip
        self.pvd.add(state.bundles.time, path)
        if self.mapped_pvd is not None:
            path, self.last_separation = _write_mapped(
                self.model, state.bundles, self.out, index, plots=final
            )
            self.mapped_pvd.add(state.bundles.time, path)

    def advance(self, state: BundleRunState, record: float) -> BundleRunState:
        bundles, report = self.model.stepper.step(state.bundles, record)
        if state.steps == 0 and report.contacts_per_segment is not None and self.case.stack:
            self.statistics = _contact_statistics(
                self.model, state.bundles.nodes, report.contacts_per_segment
            )
        return BundleRunState(bundles, report, record, state.steps + 1)

    def progress(self, state: BundleRunState, record: float) -> dict:
        pairs = 0 if state.report is None else state.report.contact_pairs
        return {"time": state.bundles.time, "end_time": self.case.run.end_time,
                "contact_pairs": pairs}  # fmt: skip

    def checkpoint(self, state: BundleRunState) -> tuple[dict, dict]:
        """The bundles and the last step's report (its row and contacts are written at the
        next output, which may be the checkpointed state's own)."""
        b, report = state.bundles, state.report
        arrays = {"nodes": b.nodes, "velocities": b.velocities}
        scalars = {"time": b.time, "steps": state.steps, "dt": state.dt}
        if report is not None:
            arrays["report_drag_force"] = report.drag_force
            if report.contacts_per_segment is not None:
                arrays["report_contacts_per_segment"] = report.contacts_per_segment
            scalars.update(
                report_contact_pairs=report.contact_pairs,
                report_touching_pairs=report.touching_pairs,
                report_uncovered_nodes=report.uncovered_nodes,
                report_max_length_error=report.max_length_error,
            )
        return arrays, scalars

    def restore(self, arrays: dict, scalars: dict) -> BundleRunState:
        bundles = BundleState(time=scalars["time"], nodes=arrays["nodes"],
                              velocities=arrays["velocities"])  # fmt: skip
        report = None
        if "report_drag_force" in arrays:
            report = StepReport(
                dt=scalars["dt"], contact_pairs=int(scalars["report_contact_pairs"]),
                touching_pairs=int(scalars["report_touching_pairs"]),
                contacts_per_segment=arrays.get("report_contacts_per_segment"),
                uncovered_nodes=int(scalars["report_uncovered_nodes"]),
                drag_force=arrays["report_drag_force"],
                max_length_error=scalars["report_max_length_error"],
            )  # fmt: skip
        return BundleRunState(bundles, report, scalars["dt"], int(scalars["steps"]))

    def complete_history(self, rows: list) -> tuple[tuple[str, ...], list]:
        """The history with the macro model's A over the output times (``[macro]``)."""
        history = np.array(rows, dtype=float)
        self.macro = _macro_reference(self.model, history[:, 0])
        if self.macro is None:
            return self.columns, rows
        macro = self.macro
        history = np.column_stack([history, macro[:, 0, 0], macro[:, 1, 1], macro[:, 2, 2]])
        return HISTORY_COLUMNS + MACRO_COLUMNS, history.tolist()

    def _tensors(self, rows: list) -> np.ndarray:
        A = np.array(rows, dtype=float)[:, 7:13]
        tensors = np.zeros((len(A), 3, 3))
        for k, (i, j) in enumerate([(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]):
            tensors[:, i, j] = tensors[:, j, i] = A[:, k]
        return tensors

    def summary(self, state: BundleRunState, rows: list) -> dict:
        model, history = self.model, np.array(rows, dtype=float)
        tensors = self._tensors(rows)
        stepper, separation = model.stepper, self.last_separation
        return {
            "end_time_s": state.bundles.time,
            "bundle_count": model.bundles.bundle_count,
            "segment_count": model.bundles.segment_count,
            "node_count": model.bundles.node_count,
            "generation": model.generation,
            "final_orientation": tensors[-1].tolist(),
            "initial_orientation": tensors[0].tolist(),
            "max_length_drift": float(np.max(np.abs(history[:, 13]))),
            "mean_contacts_per_segment": float(np.mean(history[1:, 5]))
            if len(history) > 1
            else 0.0,
            "max_contact_pairs": int(np.max(history[:, 3])),
            "contact_statistics": self.statistics,
            "neighbour_rebuilds": None
            if stepper.neighbours is None
            else stepper.neighbours.rebuilds,
            "macro_final_orientation": None if self.macro is None else self.macro[-1].tolist(),
            "separated_volume_m3": None if separation is None else separation.separated_volume,
        }

    def finish(self, state: BundleRunState, rows: list, out: Path) -> None:
        history = np.array(rows, dtype=float)
        plot_bundle_history(out / "plots" / "orientation.png", history[:, 0],
                            self._tensors(rows), title=self.name,
                            reference=self.macro)  # fmt: skip
        start = self.model.bundles.segment_start
        nodes = state.bundles.nodes
        plot_bundles_top_view(out / "plots" / "bundles_top.png", nodes[start],
                              nodes[start + 1],
                              title=f"{self.name}: t = {state.bundles.time:.3f} s")  # fmt: skip


def run_bundle_case(
    case: BundleCase,
    out: str | Path,
    *,
    restart: bool = False,
    base: Path | None = None,
    progress: Callable[[dict], None] | None = None,
) -> BundleRun:
    """Run a bundle case in the :class:`~smcsim.simulation.loop.Simulation` loop and write
    its results folder (see the module docstring); returns the in-memory result.

    ``progress`` is called after every step with a dict (time, end_time, contact_pairs).
    Raises :class:`BundleRunError` if the case cannot run.
    """
    simulation = Simulation(
        BundleRunModel(build_bundle_model(case, base)), Path(out), case.model_dump(),
        output_interval=case.output.interval,
        checkpoint_interval=case.output.checkpoint_interval, end_time=case.run.end_time,
        max_steps=case.run.max_steps, restart=restart, progress=progress,
        error_type=BundleRunError,
    )  # fmt: skip
    return simulation.run()
