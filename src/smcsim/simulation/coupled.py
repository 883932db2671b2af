"""A 3D flow run with bundles in it: one-way (the flow drives them, the fluid does not feel
them) or two-way (the bundles in the momentum solve).

:class:`FlowBundlesModel` runs in the :class:`~smcsim.simulation.loop.Simulation` loop
with a :class:`~smcsim.simulation.flow.FlowRunModel` and a
:class:`~smcsim.simulation.bundles.BundleRunModel`. Each step from a state at ``t_k``

1. solves the flow at the state (``FlowRunModel.prepare``) and turns the solution into
   the bundles' flow, :class:`~smcsim.coupling.one_way.LiveFlow` (cell velocities and
   viscosities of the fluid cells, the mold's walls with the upper mold closing at the
   step's true speed);
2. advances the flow by its step ``dt`` (the SMC and the mold, the press controller);
3. steps the bundles over the same ``[t_k, t_k + dt]`` in that flow, in ``n`` equal
   sub-steps where the bundles' own step ``min(max_step, courant x thickness / fastest
   flow)`` is shorter than ``dt`` (``n`` is chosen again after each sub-step).

Two-way (``[bundles] coupling = "two_way"``), step 1 is the implicit coupled solve of
:mod:`smcsim.coupling.two_way` with the bundles at their nodes (the solver's coupling
hook; the force on the upper mold includes the bundles' share), solved again at the
bundles' step ``min(max_step, courant x thickness / fastest node)`` where that is shorter
than the flow's; step 3 is one bundle step with the velocities that solve eliminated
(:class:`~smcsim.coupling.two_way.CoupledSample`). Contacts enter the coupled solve
implicitly (:func:`~smcsim.bundles.contacts.contact_couplings`: the chains' matrix
becomes ``D + K + L``, factorised once per solve and applied in every Krylov product,
:mod:`smcsim.bundles.system`), and so do the molds: nodes touching one get the implicit
wall penalty of :class:`~smcsim.bundles.system.WallCoupling` (no projection), whose push
on the upper mold is part of the press force; the explicit contact scheme and bending
are refused.

The bundles come from the flow case's own ``[bundles]`` table
(:class:`~smcsim.io.schema.bundles.CoupledBundlesConfig`; ``smcsim run`` runs such a case
this way) or from a separate bundle case. The flow case sets the run: its end (final
gap, end time), output interval, checkpoint interval and steps. The bundle case supplies
the bundles (``[[line]]``, ``[[stack]]``), ``[interaction]``, ``[mapping]`` and, of its
``[run]`` table, ``max_step``, ``courant``, ``seed``, ``inextensible``, ``bending``,
``resistance`` and ``drag_aspect``; its ``[flow]`` table, its ``end_time`` and ``max_steps`` and its
``[output]`` table are ignored, and ``[macro]`` is refused (the macro comparison needs a
homogeneous flow).

The results folder holds both runs' files: ``history.csv`` (one row per flow step: the
flow's columns, then the bundles' after their ``time_s``, with ``dt_s`` and ``steps``
renamed ``bundle_dt_s`` (the last sub-step) and ``bundle_steps``, and two-way
:data:`TWO_WAY_COLUMNS`), ``fields.pvd`` + VTU and
``bundles.pvd`` + VTP at the flow case's output times (the same index), ``mapped.pvd``
with ``[mapping] spacing``, the plots of both, ``summary.json`` (the flow's numbers, the
bundles' under ``bundles``, and under ``timing`` this process's wall time in the flow's
solves, ``solve_s``, and in the bundles' steps, ``bundles_s``) and HDF5 checkpoints of
both states (``restart=True``).
"""

from __future__ import annotations

import math
import time as clock
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from smcsim.bundles.flows import Flow, MoldWalls
from smcsim.coupling.one_way import LinearStroke, LiveFlow
from smcsim.coupling.two_way import CellBasis, ChainResponse, CoupledSample, TwoWayOperator
from smcsim.io.schema import BundleCase, BundleFlowConfig, CavityFlowCase
from smcsim.simulation.bundles import (
    HISTORY_COLUMNS as BUNDLE_COLUMNS,
)
from smcsim.simulation.bundles import (
    BundleRunModel,
    BundleRunState,
    build_bundle_model,
)
from smcsim.simulation.flow import FlowModel, FlowRunModel, FlowRunState, build_flow_model
from smcsim.simulation.loop import Simulation, SimulationError, SimulationResult

__all__ = [
    "FlowBundlesModel",
    "FlowBundlesRunError",
    "FlowBundlesState",
    "build_flow_bundles_model",
    "coupled_case",
    "run_flow_with_bundles",
]

BUNDLE_RUN_KEYS = (
    "max_step", "courant", "seed", "inextensible", "bending", "resistance", "drag_aspect",
)  # fmt: skip
"""The keys of the bundle case's ``[run]`` table a coupled run uses (the rest are the flow
case's)."""
RENAMED = {"dt_s": "bundle_dt_s", "steps": "bundle_steps"}
TWO_WAY_COLUMNS = (
    "bundle_power_W", "bundle_mold_force_N", "bundle_wall_force_N", "contact_power_W",
    "contact_cg_iterations",
)  # fmt: skip
"""History columns a two-way run adds: the power the fluid gives the bundles (drag times
the fluid velocity at the nodes: their drag dissipation, contact dissipation, truss and
wall power), the bundles' share of the force on the upper mold (in ``force_N``: what
their reaction passes through the cells under it plus their nodes' push on it), that
push alone (the wall penalty), the part of the power the implicit contacts dissipate
(``v . L v``) and the conjugate-gradient iterations of the contact system in the last
Picard iteration's coupled solve (all its Krylov products; 0 for the direct solver)."""
BUNDLE_PREFIX = "bundles_"
"""Checkpoint names of the bundle state (the flow's keep their own names)."""


class FlowBundlesRunError(SimulationError):
    """The coupled run cannot start, or stopped early (outputs and a checkpoint stay)."""


@dataclass
class FlowBundlesState:
    """The state of a coupled run between two steps: the flow run's and the bundles'."""

    flow: FlowRunState
    bundles: BundleRunState


@dataclass
class _CoupledStep:
    """What :meth:`FlowBundlesModel.prepare` found at a state: the flow's step record and
    the bundles' flow of that step."""

    flow: Any
    live: Flow


def coupled_case(flow_case: CavityFlowCase, bundle_case: BundleCase) -> dict:
    """The resolved case of a coupled run (stored in its checkpoints, matched on restart):
    the flow case's ``model_dump`` with a ``bundles`` table of the parts of the bundle
    case the run uses (module docstring)."""
    bundles = bundle_case.model_dump(exclude={"flow", "macro"})
    bundles["run"] = {key: bundles["run"][key] for key in BUNDLE_RUN_KEYS}
    return {**flow_case.model_dump(), "bundles": bundles}


def _resting_flow(model: FlowModel) -> LiveFlow:
    """The SMC of the initial state at rest (velocity 0, the paste viscosity at its
    temperature and zero shear rate, the solver's first Picard guess) in the mold at
    stroke 0: the bundles' walls and fluid cells before the first solve."""
    state, solver = model.initial, model.solver
    layout = solver.layout(state)
    viscosity = np.broadcast_to(
        np.asarray(solver.viscosity(state.temperature, np.zeros(layout.shape)), dtype=float),
        layout.shape,
    )
    return LiveFlow.from_cells(
        model.grid, model.mold, velocity=np.zeros((*layout.shape, 3)), viscosity=viscosity,
        fluid=layout.fluid, time=state.time, stroke=state.stroke, speed=0.0,
    )  # fmt: skip


class FlowBundlesModel:
    """A flow run with bundles for the :class:`~smcsim.simulation.loop.Simulation` loop
    (module docstring; the protocol is :mod:`smcsim.simulation.protocol`)."""

    history_every_step = True

    def __init__(self, flow: FlowRunModel, bundles: BundleRunModel, two_way: bool = False) -> None:
        self.flow = flow
        self.bundles = bundles
        self.two_way = bool(two_way)
        self.errors = flow.errors
        self.name = flow.name
        self.flow_columns = len(flow.columns)
        self.columns = flow.columns + tuple(RENAMED.get(name, name) for name in BUNDLE_COLUMNS[1:])
        self.bundle_columns = len(BUNDLE_COLUMNS) - 1
        if self.two_way:
            self.columns += TWO_WAY_COLUMNS
        self.stepper = bundles.model.stepper
        self.run = bundles.case.run
        self.timing = {"solve_s": 0.0, "bundles_s": 0.0}
        """Wall time of this process in the flow's solves (two-way: with the bundles and
        their contacts in them) and in the bundles' steps, s (``summary.json``)."""

    def _split(self, rows: list[list[float]]) -> tuple[list, list]:
        """The flow's rows and the bundles' rows (``time_s`` first) of the history."""
        n, m = self.flow_columns, self.bundle_columns
        return [row[:n] for row in rows], [[row[0], *row[n : n + m]] for row in rows]

    def initial_state(self) -> FlowBundlesState:
        return FlowBundlesState(self.flow.initial_state(), self.bundles.initial_state())

    def time(self, state: FlowBundlesState) -> float:
        return self.flow.time(state.flow)

    def open_outputs(self, out: Path, restart_time: float | None) -> None:
        self.flow.open_outputs(out, restart_time)
        self.bundles.open_outputs(out, restart_time)

    def prepare(self, state: FlowBundlesState, cap: float) -> _CoupledStep | None:
        """The flow's solve at the state (None once the press stops) and its LiveFlow;
        two-way, the coupled solve with the bundles at their nodes, solved again at the
        bundles' stable step where the step was longer (module docstring)."""
        start = clock.perf_counter()
        try:
            return self._prepare(state, cap)
        finally:
            self.timing["solve_s"] += clock.perf_counter() - start

    def _prepare(self, state: FlowBundlesState, cap: float) -> _CoupledStep | None:
        if self.two_way:
            return self._prepare_two_way(state, cap)
        record = self.flow.prepare(state.flow, cap)
        if record is None:
            return None
        flow = state.flow.flow
        live = LiveFlow.from_solution(
            record.solution, self.flow.model.grid, self.flow.model.mold, time=flow.time,
            stroke=flow.stroke, speed=record.speed,
        )  # fmt: skip
        return _CoupledStep(record, live)

    def _operator(self, state: FlowBundlesState, layout, eta, speed, dt) -> TwoWayOperator:
        """The bundles of ``state`` in the momentum solve on ``layout`` (the solver's
        coupling hook): their basis on its fluid cells and their response over ``dt`` s in
        the paste of viscosity ``eta`` (nx, ny, nz) Pa s, with the implicit contacts of
        their positions and last velocities and the wall penalty of the molds at the
        step's end (the upper one closing at ``speed`` m/s)."""
        stepper, bundles, flow = self.stepper, state.bundles.bundles, state.flow.flow
        nodes = bundles.nodes
        basis = CellBasis.build(
            layout, self.flow.model.grid.origin, nodes, stepper.kernel_length, speed
        )
        viscosity = basis.node_viscosity(np.asarray(eta)[layout.fluid])
        contacts = stepper.contact_coupling(nodes, bundles.velocities, viscosity, dt)
        molds = MoldWalls(stepper.flow, self.flow.model.mold,
                          LinearStroke(flow.time, flow.stroke, speed))  # fmt: skip
        walls = stepper.wall_coupling(nodes, flow.time, dt, molds)
        chains = ChainResponse.from_bundles(
            stepper.bundles, nodes, viscosity, dt, stepper.law, stepper.drag_length, contacts,
            walls,
        )  # fmt: skip
        return TwoWayOperator(basis, chains)

    def _prepare_two_way(self, state: FlowBundlesState, cap: float) -> _CoupledStep | None:
        solver = self.flow.model.solver
        solver.coupling = lambda layout, eta, speed, dt: self._operator(
            state, layout, eta, speed, dt
        )
        try:
            record = self.flow.prepare(state.flow, cap)
            if record is None:
                return None
            velocities, _ = record.solution.extra.drag(record.solution.u)
            fastest = float(np.max(np.linalg.norm(velocities, axis=1), initial=0.0))
            thickness = float(self.stepper.bundles.thickness.min())
            stable = min(self.run.max_step, np.inf if fastest == 0 else
                         self.run.courant * thickness / fastest)  # fmt: skip
            if stable < record.dt * (1.0 - 1e-9):
                record = self.flow.prepare(state.flow, stable)
        finally:
            solver.coupling = None
        operator = record.solution.extra
        flow = state.flow.flow
        sample = CoupledSample.of(operator, record.solution.u, operator.chains.viscosity)
        walls = MoldWalls(sample, self.flow.model.mold,
                          LinearStroke(flow.time, flow.stroke, record.speed))  # fmt: skip
        return _CoupledStep(record, walls)

    def history_row(self, state: FlowBundlesState, record: _CoupledStep) -> list[float]:
        flow = self.flow.history_row(state.flow, record.flow)
        bundles = self.bundles.history_row(state.bundles, None)
        row = [*flow, *bundles[1:]]
        if self.two_way:
            solution = record.flow.solution
            operator = solution.extra
            contacts = operator.chains.contacts
            iterations = 0 if contacts is None else sum(operator.chains.system.iterations)
            velocities, drag = operator.drag(solution.u)
            power = float(np.sum(operator.basis.sample(solution.u) * drag))
            contact_power = 0.0 if contacts is None else contacts.dissipation(velocities)
            walls = operator.chains.walls
            wall = 0.0 if walls is None else walls.upper_reaction(velocities)
            row += [power, operator.mold_force(solution.u), wall, contact_power, iterations]
        return row

    def finished(self, state: FlowBundlesState, record: _CoupledStep) -> bool:
        return self.flow.finished(state.flow, record.flow)

    def write_output(self, state: FlowBundlesState, record, index: int, final: bool) -> None:
        self.flow.write_output(state.flow, None if record is None else record.flow, index, final)
        self.bundles.write_output(state.bundles, None, index, final)

    def advance(self, state: FlowBundlesState, record: _CoupledStep) -> FlowBundlesState:
        """The flow's step, then the bundles' sub-steps over the same interval in the
        step's LiveFlow (the bundles end at the flow's new time exactly).

        The stepper keeps the fluid sample of the last bundle state it sampled; each flow
        step starts from the end of the last sub-step, a state not sampled before, so the
        new flow is sampled afresh."""
        flow = self.flow.advance(state.flow, record.flow)
        start = clock.perf_counter()
        try:
            return self._advance_bundles(state, record, flow)
        finally:
            self.timing["bundles_s"] += clock.perf_counter() - start

    def _advance_bundles(self, state: FlowBundlesState, record: _CoupledStep, flow):
        end = self.flow.time(flow)
        self.stepper.flow = record.live
        bundles = state.bundles
        if self.two_way:  # one step: the velocities the coupled solve eliminated
            step = end - bundles.bundles.time
            if abs(step - record.flow.dt) <= 1e-9 * record.flow.dt:
                step = record.flow.dt  # the solve's own dt, not its rounded difference
            bundles = self.bundles.advance(bundles, step)
            bundles = replace(bundles, bundles=replace(bundles.bundles, time=end))
            return FlowBundlesState(flow, bundles)
        while True:
            remaining = end - bundles.bundles.time
            longest = min(
                self.run.max_step, self.stepper.stable_step(bundles.bundles, self.run.courant)
            )
            count = max(1, math.ceil(remaining / longest * (1.0 - 1e-12)))
            bundles = self.bundles.advance(bundles, remaining / count)
            if count == 1:
                break
        bundles = replace(bundles, bundles=replace(bundles.bundles, time=end))
        return FlowBundlesState(flow, bundles)

    def progress(self, state: FlowBundlesState, record: _CoupledStep) -> dict[str, float]:
        report = state.bundles.report
        return {**self.flow.progress(state.flow, record.flow),
                "contact_pairs": 0 if report is None else report.contact_pairs}  # fmt: skip

    def checkpoint(self, state: FlowBundlesState) -> tuple[dict, dict]:
        """The flow's arrays and scalars, and the bundles' with the prefix ``bundles_``."""
        arrays, scalars = self.flow.checkpoint(state.flow)
        bundle_arrays, bundle_scalars = self.bundles.checkpoint(state.bundles)
        arrays.update({BUNDLE_PREFIX + name: value for name, value in bundle_arrays.items()})
        scalars.update({BUNDLE_PREFIX + name: value for name, value in bundle_scalars.items()})
        return arrays, scalars

    def restore(self, arrays: dict, scalars: dict) -> FlowBundlesState:
        def part(saved: dict, bundles: bool) -> dict:
            n = len(BUNDLE_PREFIX)
            return {(name[n:] if bundles else name): value for name, value in saved.items()
                    if name.startswith(BUNDLE_PREFIX) == bundles}  # fmt: skip

        flow = self.flow.restore(part(arrays, False), part(scalars, False))
        bundles = self.bundles.restore(part(arrays, True), part(scalars, True))
        return FlowBundlesState(flow, bundles)

    def complete_history(self, rows: list[list[float]]) -> tuple[tuple[str, ...], list]:
        return self.columns, rows

    def summary(self, state: FlowBundlesState, rows: list[list[float]]) -> dict:
        flow_rows, bundle_rows = self._split(rows)
        return {**self.flow.summary(state.flow, flow_rows),
                "bundles": self.bundles.summary(state.bundles, bundle_rows),
                "timing": dict(self.timing)}  # fmt: skip

    def finish(self, state: FlowBundlesState, rows: list[list[float]], out: Path) -> None:
        flow_rows, bundle_rows = self._split(rows)
        self.flow.finish(state.flow, flow_rows, out)
        self.bundles.finish(state.bundles, bundle_rows, out)


def build_flow_bundles_model(
    flow_case: CavityFlowCase, bundle_case: BundleCase, two_way: bool = False
) -> FlowBundlesModel:
    """The coupled model of a flow case and a bundle case (module docstring), ``two_way``
    or one way. Raises :class:`FlowBundlesRunError` for ``[macro] enabled``, for bundles
    with a node that has no fluid cell of the initial state within one segment length, and,
    two-way, for the explicit contact scheme or bending (not in the coupled solve)."""
    if two_way:
        interaction = bundle_case.interaction
        if interaction.enabled and interaction.scheme == "explicit":
            raise FlowBundlesRunError(
                'bundles.interaction.scheme = "explicit": the two-way coupled solve takes '
                'the contacts implicitly (expected scheme = "implicit" or none, or '
                'coupling = "one_way")'
            )
        bundle_case = bundle_case.model_copy(
            update={"interaction": interaction.model_copy(update={"scheme": "implicit"})}
        )
        if bundle_case.run.bending:
            raise FlowBundlesRunError(
                "bundles.run.bending = true: bending is not part of the two-way coupled "
                'solve yet (expected bending = false, or coupling = "one_way")'
            )
    if bundle_case.macro.enabled:
        raise FlowBundlesRunError(
            "macro.enabled = true: the macro comparison needs a homogeneous flow, and the "
            "3D flow of a coupled run is not (expected macro.enabled = false)"
        )
    flow_model = build_flow_model(flow_case)
    bundle_model = build_bundle_model(bundle_case.model_copy(update={"flow": BundleFlowConfig()}))
    if two_way:  # the walls' reaction belongs in the mold force: penalty, not projection
        bundle_model.stepper.wall_contact = "penalty"
    resting = _resting_flow(flow_model)
    bundle_model.flow = bundle_model.stepper.flow = resting
    bundles = bundle_model.bundles
    _, _, covered = resting.sample(bundles.nodes, bundle_model.stepper.kernel_length, 0.0)
    if not np.all(covered):
        missing = int(np.count_nonzero(~covered))
        raise FlowBundlesRunError(
            f"the SMC does not cover the bundles: {missing} of {bundles.node_count} nodes "
            "have no cell full of SMC within one segment length at t = 0 (expected the "
            "bundles inside the charge)"
        )
    return FlowBundlesModel(FlowRunModel(flow_model), BundleRunModel(bundle_model), two_way)


def run_flow_with_bundles(
    flow_case: CavityFlowCase,
    bundle_case: BundleCase | None = None,
    out: str | Path = "results",
    *,
    restart: bool = False,
    progress: Callable[[dict], None] | None = None,
) -> SimulationResult:
    """Run the flow case with the bundles of the bundle case (None: the flow case's own
    ``[bundles]`` table) in the :class:`~smcsim.simulation.loop.Simulation` loop and write
    the results folder (module docstring); returns the in-memory result. The bundle
    case's ``[flow]`` table is ignored: the 3D flow drives the bundles.

    ``progress`` is called after every step with a dict (time, gap, force, fill,
    contact_pairs). Raises :class:`FlowBundlesRunError` if the run cannot start or the
    flow solver stops (outputs and a checkpoint stay), and for a flow case without
    ``[bundles]`` and no bundle case. BLAS runs single-threaded, as in
    :func:`~smcsim.simulation.flow.run_flow_case`.
    """
    if bundle_case is None:
        if flow_case.bundles is None:
            raise FlowBundlesRunError(
                "bundles = None: the flow case has no [bundles] table and no bundle case "
                "was given (expected a [bundles] table with [[bundles.stack]] or "
                "[[bundles.line]])"
            )
        bundle_case = flow_case.bundles.bundle_case(flow_case.name)
    two_way = flow_case.bundles is not None and flow_case.bundles.coupling == "two_way"
    run = flow_case.run
    with threadpool_limits(limits=1, user_api="blas"):
        simulation = Simulation(
            build_flow_bundles_model(flow_case, bundle_case, two_way), Path(out),
            coupled_case(flow_case, bundle_case), output_interval=flow_case.output.interval,
            checkpoint_interval=flow_case.output.checkpoint_interval, end_time=run.end_time,
            max_steps=run.max_steps, restart=restart, progress=progress,
            error_type=FlowBundlesRunError,
        )  # fmt: skip
        return simulation.run()
