"""One overdamped step of all bundles in a prescribed or coupled flow (physics.md 5.5).

Per step, at the positions ``x`` and time ``t``:

1. the flow gives the paste velocity ``u_n`` and viscosity ``eta_n`` at every node
   (analytic, or the Gaussian average of grid cells, 5.16, 5.17);
2. segment directions and lengths give the node drag matrices ``D_n`` (5.18, lumped to
   the nodes, :mod:`smcsim.bundles.drag`);
3. contact candidates (pairs whose axis segments are within the contact and lubrication
   reach) come from the cell list's Verlet list of segment pairs (rebuilt only when a
   segment end moved more than half the skin), the contact forces (5.23 - 5.41) from the
   positions and the node velocities of the previous step (:mod:`smcsim.bundles.contacts`);
4. each chain's force balance with the implicit truss gives the node velocities ``v_n``
   (:mod:`smcsim.bundles.chains`), ``x_new = x + dt v``; the optional bending stiffness
   enters as an explicit node force;
5. nodes are kept inside the mold: the node centre lies at least half the bundle
   thickness from the lower and upper surfaces (a hard wall contact, [smcsim choice]:
   a projection along z, exact for flat molds; or, with ``wall_contact = "penalty"``, an
   implicit penalty in the step's system whose reaction is reported,
   :class:`~smcsim.bundles.system.WallCoupling`); optionally segments return to their
   rest lengths (inextensible bundles).

The force of the fluid on the bundles, ``F_n = D_n (u_n - v_n)``, is kept for two-way
coupling (:func:`smcsim.bundles.drag.grid_spread` turns it into the fluid's body force).
Units: m, s, N, Pa s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from smcsim.bundles.chains import bending_forces, enforce_lengths, solve_chains
from smcsim.bundles.contacts import ContactCoupling, ContactLaw, contact_couplings, contact_forces
from smcsim.bundles.data import Bundles
from smcsim.bundles.drag import (
    ResistanceLaw,
    drag_products,
    node_drag_matrices,
    perpendicular_resistance,
    resistance_law,
)
from smcsim.bundles.flows import Flow
from smcsim.bundles.neighbours import SegmentNeighbours
from smcsim.bundles.system import BundleSystem, WallCoupling
from smcsim.core import validate

__all__ = [
    "CONTACT_SCHEMES",
    "DRAG_ASPECTS",
    "WALL_CONTACTS",
    "BundleState",
    "BundleStepper",
    "StepReport",
    "bundle_lengths",
]


DRAG_ASPECTS = ("segment", "bundle")
"""Aspect ratio of a segment's drag: its own, or its bundle's (:class:`BundleStepper`)."""
CONTACT_SCHEMES = ("explicit", "implicit")
"""How the contact forces enter a step (:class:`BundleStepper`)."""
WALL_CONTACTS = ("projection", "penalty")
"""How the molds keep the nodes in (:class:`BundleStepper`)."""


def bundle_lengths(bundles: Bundles) -> NDArray[np.float64]:
    """Rest length (S,) m of the bundle each segment belongs to."""
    first = bundles.offsets[:-1] - np.arange(bundles.bundle_count)
    return np.add.reduceat(bundles.rest_length, first)[bundles.segment_bundle]


@dataclass
class BundleState:
    """Positions (N, 3) m, node velocities of the last step (N, 3) m/s, time s."""

    time: float
    nodes: NDArray[np.float64]
    velocities: NDArray[np.float64]


@dataclass(frozen=True)
class StepReport:
    """Diagnostics of one step."""

    dt: float
    contact_pairs: int
    touching_pairs: int
    contacts_per_segment: NDArray[np.int32] | None
    uncovered_nodes: int
    drag_force: NDArray[np.float64]
    max_length_error: float
    contact_iterations: int = 0
    """Conjugate-gradient iterations of the implicit contact system (0: none solved)."""
    contact_power: float = 0.0
    """Power (W) the implicit contacts' velocity terms take from the bundles, ``v . L v``."""
    upper_wall_force: float = 0.0
    """Force (N, pressing) of the nodes on the upper mold (wall penalty; 0 with projection)."""
    lower_wall_force: float = 0.0
    """Force (N, downwards) of the nodes on the lower mold (wall penalty)."""


class BundleStepper:
    """Advances :class:`BundleState` by overdamped steps.

    Args:
        bundles: the bundles (their cross-sections, rest lengths and moduli).
        flow: the driving flow (:class:`~smcsim.bundles.flows.Flow`).
        resistance: a registered resistance law name or a
            :class:`~smcsim.bundles.drag.ResistanceLaw`.
        contact_law: bundle-bundle interaction, or ``None`` to switch it off.
        inextensible: restore rest lengths after each step (to 1e-9).
        bending: add the bending stiffness ``E I``, ``I = pi d_a d_b^3 / 64`` about the
            soft axis (:func:`~smcsim.bundles.chains.bending_forces`; [smcsim choice], off
            by default as in the thesis's thread-like bundles).
        drag_aspect: ``"segment"`` (each segment resists as a cylinder of its own length)
            or ``"bundle"`` (its share of its whole bundle's resistance,
            :func:`~smcsim.bundles.drag.node_drag_matrices`).
        skin: Verlet skin of the contact candidates as a multiple of the largest bundle
            thickness (>= 0): pairs within ``reach + skin`` are stored and the list is
            rebuilt once a segment end moved more than ``skin / 2``; a step moves a node
            at most ``courant`` thicknesses, so the default 2 rebuilds every few steps.
        contact_scheme: ``"explicit"`` (step 3: the forces of the last step's velocities
            with the stability caps of :mod:`smcsim.bundles.contacts`) or ``"implicit"``
            (the tangential and normal forces act on the step's own velocities, no caps:
            :func:`~smcsim.bundles.contacts.contact_couplings` and the coupled system of
            :mod:`smcsim.bundles.system`).
        wall_contact: ``"projection"`` (step 5: nodes moved back between the molds after
            the step; the walls' reaction is lost) or ``"penalty"`` (the implicit penalty
            of :class:`~smcsim.bundles.system.WallCoupling` with the contact law's
            stiffness, or the default law's without contacts; its reaction is reported).
    """

    def __init__(
        self,
        bundles: Bundles,
        flow: Flow,
        *,
        resistance: str | ResistanceLaw = "tirado",
        contact_law: ContactLaw | None = None,
        inextensible: bool = False,
        bending: bool = False,
        skin: float = 2.0,
        drag_aspect: str = "segment",
        contact_scheme: str = "explicit",
        wall_contact: str = "projection",
    ) -> None:
        validate.non_negative("BundleStepper.skin", skin, "m")
        validate.one_of("BundleStepper.drag_aspect", drag_aspect, DRAG_ASPECTS)
        validate.one_of("BundleStepper.contact_scheme", contact_scheme, CONTACT_SCHEMES)
        self.contact_scheme = contact_scheme
        validate.one_of("BundleStepper.wall_contact", wall_contact, WALL_CONTACTS)
        self.wall_contact = wall_contact
        self.bundles = bundles
        self.flow = flow
        self.law = resistance_law(resistance) if isinstance(resistance, str) else resistance
        self.contact_law = contact_law
        self.inextensible = bool(inextensible)
        # E I about the bundle's soft axis (bending through its thickness), N m^2
        self.bending_stiffness = (
            bundles.youngs_modulus * np.pi * bundles.width * bundles.thickness**3 / 64.0
            if bending
            else None
        )
        self.segment_start = bundles.segment_start
        self.segment_bundle = bundles.segment_bundle
        self.node_bundle = bundles.node_bundle
        self.segment_radius = 0.5 * bundles.equivalent_diameter[self.segment_bundle]
        self.axial_stiffness = bundles.youngs_modulus * bundles.area
        self.segment_width = bundles.width[self.segment_bundle]
        self.segment_thickness = bundles.thickness[self.segment_bundle]
        self.node_thickness = bundles.thickness[self.node_bundle]
        self.kernel_length = self._kernel_length()
        self.drag_length = None if drag_aspect == "segment" else bundle_lengths(bundles)
        self._sample: tuple | None = None  # (time, nodes, fluid sample) of the last state
        self.neighbours = None
        if contact_law is not None and bundles.segment_count > 1:
            longest = float(bundles.rest_length.max())
            thickest = float(self.segment_thickness.max())
            # touching at an axis distance <= d_b, lubricated below d_b + h_s
            self.reach = thickest * (1.0 + contact_law.interaction_range)
            self.neighbours = SegmentNeighbours(
                cutoff=longest * 1.05 + float(self.segment_width.max()) + self.reach,
                skin=skin * thickest,
            )

    def _kernel_length(self) -> NDArray[np.float64]:
        """Gaussian kernel length ``l`` per node: the longest adjacent rest length."""
        length = np.zeros(self.bundles.node_count)
        rest = self.bundles.rest_length
        np.maximum.at(length, self.segment_start, rest)
        np.maximum.at(length, self.segment_start + 1, rest)
        return length

    def initial_state(self, time: float = 0.0) -> BundleState:
        nodes = self.bundles.nodes.copy()
        self._project_walls(nodes, time)
        return BundleState(time=float(time), nodes=nodes, velocities=np.zeros_like(nodes))

    def stable_step(self, state: BundleState, courant: float = 0.25) -> float:
        """``courant`` times the smallest bundle thickness over the largest fluid speed at
        the nodes (s): no node moves through a neighbour or a wall in one step."""
        velocity, viscosity, _ = self._fluid(state)
        speed = float(np.max(np.linalg.norm(velocity, axis=1), initial=0.0))
        thickness = float(self.bundles.thickness.min())
        step = np.inf if speed == 0.0 else courant * thickness / speed
        if self.bending_stiffness is not None and self.bundles.segment_count:
            # explicit bending: a node moved by delta bends its own joint by 2 delta / l and
            # its neighbours' by delta / l, a stiffness of at most 12 k / l^2 (k = E I /
            # (2 l)); an end node has half a segment's drag, mobility m = 2 / (6 pi R eta
            # k_perp). Stable below dt = 2 / (12 k m / l^2); half of that is taken.
            start = self.segment_start
            eta = 0.5 * (viscosity[start] + viscosity[start + 1])
            rest = self.bundles.rest_length
            resistance = eta * perpendicular_resistance(
                self.law, rest, self.segment_radius, self.drag_length
            )
            k = self.bending_stiffness[self.segment_bundle] / (2.0 * rest)
            step = min(step, float(np.min(rest**2 * resistance / (24.0 * k))))
        return step

    def _project_walls(self, nodes: NDArray[np.float64], time: float) -> None:
        walls = self.flow.walls(nodes[:, 0], nodes[:, 1], time)
        if walls is None:
            return
        lower, upper = walls
        half = 0.5 * self.node_thickness
        low, high = lower + half, upper - half
        middle = 0.5 * (lower + upper)
        low, high = np.minimum(low, middle), np.maximum(high, middle)
        np.clip(nodes[:, 2], low, high, out=nodes[:, 2])

    def _fluid(self, state: BundleState):
        """Paste velocity (N, 3) and viscosity (N,) at the nodes and the count of nodes
        outside the fluid (they get velocity 0 and the median viscosity). The sample of the
        last state is kept, so ``stable_step`` and ``step`` of one state sample once."""
        cached = self._sample
        if cached is not None and cached[0] == state.time and cached[1] is state.nodes:
            return cached[2]
        velocity, viscosity, covered = self.flow.sample(state.nodes, self.kernel_length, state.time)
        uncovered = int(np.count_nonzero(~covered))
        if uncovered:
            fallback = float(np.median(viscosity[covered])) if np.any(covered) else 1.0
            viscosity = np.where(covered, viscosity, fallback)
            velocity = np.where(covered[:, None], velocity, 0.0)
        self._sample = (state.time, state.nodes, (velocity, viscosity, uncovered))
        return velocity, viscosity, uncovered

    def node_forces(self, state: BundleState):
        """Fluid sample, drag matrices and the contact result at ``state``."""
        nodes = state.nodes
        velocity, viscosity, uncovered = self._fluid(state)
        vectors = self.bundles.segment_vectors(nodes)
        lengths = np.linalg.norm(vectors, axis=1)
        directions = vectors / lengths[:, None]
        drag, resistance = node_drag_matrices(
            self.segment_start,
            directions,
            lengths,
            self.segment_radius,
            viscosity,
            self.bundles.node_count,
            self.law,
            self.drag_length,
        )
        return velocity, viscosity, drag, resistance, uncovered

    def contact_coupling(
        self, nodes: NDArray[np.float64], velocities: NDArray[np.float64],
        viscosity: NDArray[np.float64], dt: float,
    ) -> ContactCoupling | None:  # fmt: skip
        """The implicit contacts of a step from ``nodes`` (N, 3) m with the last step's node
        ``velocities`` (N, 3) m/s in paste of ``viscosity`` (N,) Pa s at the nodes over
        ``dt`` s (None without contacts)."""
        if self.neighbours is None:
            return None
        start = self.segment_start
        candidates = self.neighbours.segment_pairs(
            nodes[start], nodes[start + 1], self.segment_bundle, self.reach
        )
        return contact_couplings(
            nodes, velocities, start, self.segment_bundle, self.segment_width,
            self.segment_thickness, 0.5 * (viscosity[start] + viscosity[start + 1]),
            candidates, self.contact_law, dt,
        )  # fmt: skip

    def wall_coupling(
        self, nodes: NDArray[np.float64], time: float, dt: float, flow: Flow | None = None
    ) -> WallCoupling | None:
        """The wall penalty of a step from ``nodes`` (N, 3) m at ``time`` over ``dt`` s in
        ``flow``'s molds (default the stepper's flow; None with projection or no walls)."""
        if self.wall_contact != "penalty":
            return None
        flow = self.flow if flow is None else flow
        start = flow.walls(nodes[:, 0], nodes[:, 1], time)
        if start is None:
            return None
        _, upper = flow.walls(nodes[:, 0], nodes[:, 1], time + dt)
        stiffness = (self.contact_law or ContactLaw()).stiffness
        return WallCoupling.build(nodes, self.node_thickness, np.asarray(start[0], dtype=float),
                                  np.asarray(upper, dtype=float), stiffness, dt)  # fmt: skip

    def system(
        self, nodes: NDArray[np.float64], drag: NDArray[np.float64], dt: float,
        coupling: ContactCoupling | None, walls: WallCoupling | None = None,
    ) -> BundleSystem:  # fmt: skip
        """The bundles' linear system of a step (:class:`~smcsim.bundles.system.BundleSystem`)
        at ``nodes`` with the node ``drag`` (N, 3, 3) N s/m, the implicit contacts and the
        wall penalty."""
        return BundleSystem(self.bundles.offsets, nodes, drag, self.bundles.rest_length,
                            self.axial_stiffness, dt, coupling, walls=walls)  # fmt: skip

    def step(self, state: BundleState, dt: float) -> tuple[BundleState, StepReport]:
        """Advance ``state`` by ``dt`` (s); returns the new state and the step's report."""
        validate.positive("dt", dt, "s")
        nodes = state.nodes
        velocity, viscosity, drag, resistance, uncovered = self.node_forces(state)
        rhs = np.einsum("nij,nj->ni", drag, velocity)
        bending = None
        if self.bending_stiffness is not None:
            bending, _ = bending_forces(
                self.bundles.offsets, nodes, self.bending_stiffness, self.bundles.rest_length
            )
            rhs += bending
        pairs = touching = iterations = 0
        per_segment = None
        power = 0.0
        coupling = None
        # the implicit terms' explicit forces are summed first, as the two-way coupled
        # solve sums them (ChainResponse.drag_forces): the same bits
        implicit = np.zeros_like(rhs)
        if self.neighbours is not None and self.contact_scheme == "implicit":
            coupling = self.contact_coupling(nodes, state.velocities, viscosity, dt)
            implicit += coupling.forces
            pairs, touching = coupling.pair_count, coupling.touching_pairs
            per_segment = coupling.contacts_per_segment
        elif self.neighbours is not None:
            start = self.segment_start
            segment_viscosity = 0.5 * (viscosity[start] + viscosity[start + 1])
            candidates = self.neighbours.segment_pairs(
                nodes[start], nodes[start + 1], self.segment_bundle, self.reach
            )
            result = contact_forces(
                nodes,
                state.velocities,
                start,
                self.segment_bundle,
                self.segment_width,
                self.segment_thickness,
                segment_viscosity,
                1.0 / (resistance * segment_viscosity),
                candidates,
                self.contact_law,
                dt,
            )
            rhs += result.forces
            pairs, touching = result.pair_count, result.touching_pairs
            per_segment = result.contacts_per_segment
        walls = self.wall_coupling(nodes, state.time, dt)
        upper_force = lower_force = 0.0
        if walls is not None:
            implicit += walls.forces
        if coupling is not None or walls is not None:
            system = self.system(nodes, drag, dt, coupling, walls)
            if bending is not None:
                implicit += bending
            velocities = system.velocities(drag_products(drag, velocity) + implicit)
            iterations = system.iterations[-1] if system.iterations else 0
            power = 0.0 if coupling is None else coupling.dissipation(velocities)
            if walls is not None:
                upper_force = walls.upper_reaction(velocities)
                lower_force = walls.lower_reaction(velocities)
        else:
            velocities = solve_chains(
                self.bundles.offsets,
                nodes,
                drag,
                rhs,
                self.bundles.rest_length,
                self.axial_stiffness,
                dt,
            )
        drag_force = np.einsum("nij,nj->ni", drag, velocity - velocities)
        new_nodes = nodes + dt * velocities
        time = state.time + dt
        if walls is None:
            self._project_walls(new_nodes, time)
        error = 0.0
        if self.inextensible:
            error = enforce_lengths(self.bundles.offsets, new_nodes, self.bundles.rest_length)
        new_velocities = (new_nodes - nodes) / dt
        report = StepReport(
            dt=dt,
            contact_pairs=pairs,
            touching_pairs=touching,
            contacts_per_segment=per_segment,
            uncovered_nodes=uncovered,
            drag_force=drag_force,
            max_length_error=error,
            contact_iterations=iterations,
            contact_power=power,
            upper_wall_force=upper_force,
            lower_wall_force=lower_force,
        )
        return BundleState(time=time, nodes=new_nodes, velocities=new_velocities), report
