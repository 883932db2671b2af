"""Implicit bundle contacts (smcsim.bundles.contacts.contact_couplings) and the bundles'
coupled system (smcsim.bundles.system): the pair operator against the explicit contact
forces it replaces, its symmetry and momentum balance, an analytic lubricated pair (the
width dependence the explicit scheme's cap hid), every solver against the exact solution,
and the bundle stepper's implicit scheme."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from smcsim.bundles.chains import solve_chains
from smcsim.bundles.contacts import ContactLaw, contact_couplings, contact_forces
from smcsim.bundles.data import concatenate, straight_bundle
from smcsim.bundles.drag import node_drag_matrices, resistance_law
from smcsim.bundles.flows import SimpleShear
from smcsim.bundles.stepping import BundleState, BundleStepper
from smcsim.bundles.system import SOLVERS, BundleSystem, truss_forces

MM = 1e-3
ETA = 1.0e5


def random_network(count=12, nodes=4, seed=5, thickness=0.2 * MM):
    """``count`` random chains of ``nodes`` nodes (0.8 mm segments) crowded in a
    2.5 x 2.5 x 0.6 mm box, so that some pairs touch and more are lubricated: offsets,
    nodes, segment starts and bundles, all candidate pairs of different bundles."""
    rng = np.random.default_rng(seed)
    points = []
    for _ in range(count):
        centre = rng.uniform([0.5 * MM, 0.5 * MM, 0.1 * MM], [2.0 * MM, 2.0 * MM, 0.5 * MM])
        angle = rng.uniform(0.0, np.pi)
        p = np.array([np.cos(angle), np.sin(angle), rng.uniform(-0.2, 0.2)])
        p /= np.linalg.norm(p)
        s = (np.arange(nodes) - (nodes - 1) / 2) * 0.8 * MM
        points.append(centre + s[:, None] * p)
    offsets = np.arange(count + 1) * nodes
    starts = np.concatenate([np.arange(a, b - 1) for a, b in itertools.pairwise(offsets)])
    owner = np.repeat(np.arange(count), nodes - 1)
    i, j = np.triu_indices(len(starts), k=1)
    pairs = np.column_stack([i, j])[owner[i] != owner[j]]
    return offsets, np.concatenate(points), starts, owner, pairs


def network_coupling(law=None, dt=0.01, seed=5, velocity_scale=1.0e-3):
    offsets, nodes, starts, owner, pairs = random_network(seed=seed)
    rng = np.random.default_rng(seed + 1)
    last = velocity_scale * rng.normal(size=nodes.shape)
    segments = len(starts)
    law = law or ContactLaw(interaction_range=2.0)
    coupling = contact_couplings(
        nodes, last, starts, owner, np.full(segments, 0.5 * MM), np.full(segments, 0.2 * MM),
        np.full(segments, ETA), pairs, law, dt,
    )  # fmt: skip
    return offsets, nodes, starts, owner, pairs, last, coupling


def test_pair_operator_is_the_explicit_contact_force_law_acting_on_the_new_velocities():
    """At a vanishing step (no penalty damping K dt) and with the explicit caps far away
    (tiny mobilities), the implicit contact forces ``forces - L v`` at the last step's
    velocities equal the explicit contact_forces of those velocities (1e-12): both codes
    give the same penalty, friction and lubrication; and in the random network some pairs
    touch and more are only lubricated."""
    _offsets, nodes, starts, owner, pairs, last, _ = network_coupling()
    segments = len(starts)
    law = ContactLaw(interaction_range=2.0)
    args = (starts, owner, np.full(segments, 0.5 * MM), np.full(segments, 0.2 * MM),
            np.full(segments, ETA))  # fmt: skip
    implicit = contact_couplings(nodes, last, *args, pairs, law, 1e-14)
    explicit = contact_forces(nodes, last, *args, np.full(segments, 1e-12), pairs, law, 1e-14)
    expected = explicit.forces
    np.testing.assert_allclose(implicit.contact_forces(last), expected,
                               atol=1e-12 * np.abs(expected).max())  # fmt: skip
    assert implicit.pair_count == explicit.pair_count > implicit.touching_pairs > 3
    np.testing.assert_array_equal(implicit.contacts_per_segment, explicit.contacts_per_segment)


def test_pair_operator_is_symmetric_positive_and_conserves_momentum():
    """L (assembled) is symmetric positive semi-definite and its blocks and products equal
    the matrix; a rigid translation of all nodes costs nothing; the contact forces sum to
    zero for any velocities (each pair pushes both segments equally and oppositely)."""
    *_, _last, coupling = network_coupling()
    n = coupling.node_count
    L = coupling.matrix().toarray()
    scale = np.abs(L).max()
    np.testing.assert_allclose(L, L.T, atol=1e-12 * scale)
    assert np.linalg.eigvalsh(L).min() > -1e-9 * scale
    x = np.random.default_rng(0).normal(size=(n, 3))
    np.testing.assert_allclose(coupling.apply(x).ravel(), L @ x.ravel(), atol=1e-10 * scale)
    blocks = np.array([L[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] for k in range(n)])
    np.testing.assert_allclose(coupling.node_blocks(), blocks, atol=1e-12 * scale)
    translation = np.tile([1e-3, -2e-3, 0.5e-3], (n, 1))
    assert np.abs(coupling.apply(translation)).max() < 1e-12 * scale * 1e-3
    forces = coupling.contact_forces(x)
    assert np.abs(forces.sum(axis=0)).max() < 1e-12 * np.abs(forces).max()
    assert coupling.dissipation(x) > 0.0


def two_stacked_segments(width, gap=0.0, length=2.5 * MM, area=3.1416e-8):
    """Two single-segment bundles of cross-section ``area``, ``width`` wide (thickness
    ``4 area / (pi width)``), parallel along x, one above the other at a surface ``gap``."""
    thickness = 4.0 * area / (np.pi * width)
    z = thickness + gap
    nodes = np.array([[0, 0, 0], [length, 0, 0], [0, 0, z], [length, 0, z]], dtype=float)
    return nodes, thickness


@pytest.mark.parametrize("width_mm", [0.25, 0.5, 1.5])
def test_lubricated_pair_slides_as_the_analytic_balance_and_not_as_the_capped_scheme(width_mm):
    """Two parallel segments lubricated over their whole length (A_c = d_a l, G = d_b G0*
    at contact, c = eta A_c / G), the paste moving at U along the upper one only: the
    force balances D (U - v1) = c (v1 - v2) = D v2 give the sliding v1 - v2 = D U / (D + 2 c)
    (D the segment's axial drag). The implicit system gives it to 1e-10 with every solver;
    the explicit scheme's tangential cap lets the pair slide at least 5 times faster for
    every width (the cap binds), while implicitly the sliding falls with the width as
    c grows (thesis Fig. 5.16)."""
    width = width_mm * MM
    nodes, thickness = two_stacked_segments(width)
    offsets, starts, owner = np.array([0, 2, 4]), np.array([0, 2]), np.array([0, 1])
    law = ContactLaw(friction=0.0)
    coupling = contact_couplings(nodes, np.zeros_like(nodes), starts, owner, np.full(2, width),
                                 np.full(2, thickness), np.full(2, ETA), np.array([[0, 1]]),
                                 law, 1e-3)  # fmt: skip
    c = ETA * width * 2.5 * MM / (thickness * law.gap_star0)
    assert coupling.tangential[0] == pytest.approx(c, rel=1e-12)
    vectors = nodes[[1, 3]] - nodes[[0, 2]]
    lengths = np.linalg.norm(vectors, axis=1)
    drag, resistance = node_drag_matrices(
        starts, vectors / lengths[:, None], lengths, np.full(2, np.sqrt(3.1416e-8 / np.pi)),
        np.full(4, ETA), 4, resistance_law("tirado"),
    )  # fmt: skip
    D = 2.0 * drag[0, 0, 0]  # the segment's axial resistance (N s/m)
    U = 1e-3
    fluid = np.zeros((4, 3))
    fluid[:2, 0] = U
    rhs = np.einsum("nij,nj->ni", drag, fluid) + coupling.forces
    expected = D * U / (D + 2.0 * c)
    for solver in SOLVERS:
        system = BundleSystem(offsets, nodes, drag, np.full(2, 2.5 * MM), np.full(2, 2e3), 1e-3,
                              coupling, solver)  # fmt: skip
        v = system.velocities(rhs)
        assert v[0, 0] - v[2, 0] == pytest.approx(expected, rel=1e-9), solver
        assert v[0, 0] + v[2, 0] == pytest.approx(U, rel=1e-9), solver
    explicit = contact_forces(nodes, np.zeros_like(nodes), starts, owner, np.full(2, width),
                              np.full(2, thickness), np.full(2, ETA), 1.0 / (resistance * ETA),
                              np.array([[0, 1]]), law, 1e-3)  # fmt: skip
    # one explicit step from rest feels the cap; iterate the explicit scheme to its
    # steady sliding (the delayed feedback settles with the capped coefficient)
    last = np.zeros_like(nodes)
    for _ in range(200):
        explicit = contact_forces(nodes, last, starts, owner, np.full(2, width),
                                  np.full(2, thickness), np.full(2, ETA),
                                  1.0 / (resistance * ETA), np.array([[0, 1]]), law,
                                  1e-3)  # fmt: skip
        last = solve_chains(offsets, nodes, drag, np.einsum("nij,nj->ni", drag, fluid)
                            + explicit.forces, np.full(2, 2.5 * MM), np.full(2, 2e3), 1e-3,
                            tension=False)  # fmt: skip
    assert last[0, 0] - last[2, 0] > 5.0 * expected


def test_every_solver_solves_the_network_and_without_contacts_is_the_chain_solve():
    """The random network's system (D + K + L) v = r: each solver's v has a relative
    residual below 1e-9 and equals the dense solve (1e-8); without contacts the system is
    the chain solve (bitwise, with the truss forces of truss_forces equal to its own)."""
    offsets, nodes, starts, _owner, _pairs, _last, coupling = network_coupling()
    vectors = nodes[starts + 1] - nodes[starts]
    lengths = np.linalg.norm(vectors, axis=1)
    drag, _ = node_drag_matrices(starts, vectors / lengths[:, None], lengths,
                                 np.full(len(starts), 0.1 * MM), np.full(len(nodes), ETA),
                                 len(nodes), resistance_law("tirado"))  # fmt: skip
    rest = 0.99 * lengths
    axial = np.full(len(offsets) - 1, 2e3)
    rhs = np.random.default_rng(2).normal(size=nodes.shape) * 0.1 + coupling.forces
    dense = BundleSystem(offsets, nodes, drag, rest, axial, 0.01, coupling).matrix().toarray()
    full = rhs + truss_forces(offsets, nodes, rest, axial)
    reference = np.linalg.solve(dense, full.ravel()).reshape(nodes.shape)
    for solver in SOLVERS:
        system = BundleSystem(offsets, nodes, drag, rest, axial, 0.01, coupling, solver)
        v = system.velocities(rhs)
        residual = np.linalg.norm(system.apply(v) - full) / np.linalg.norm(full)
        assert residual < 1e-9, solver
        assert np.abs(v - reference).max() < 1e-8 * np.abs(reference).max(), solver
    plain = BundleSystem(offsets, nodes, drag, rest, axial, 0.01)
    chains = solve_chains(offsets, nodes, drag, rhs, rest, axial, 0.01)
    np.testing.assert_array_equal(plain.velocities(rhs), chains)
    no_truss = solve_chains(offsets, nodes, drag, rhs, rest, axial, 0.01, tension=False)
    with_truss = solve_chains(offsets, nodes, drag, rhs + truss_forces(offsets, nodes, rest, axial),
                              rest, axial, 0.01, tension=False)  # fmt: skip
    np.testing.assert_allclose(with_truss, chains, atol=1e-12 * np.abs(chains).max())
    assert np.abs(no_truss - chains).max() > 1e-3 * np.abs(chains).max()


def test_a_solver_that_cannot_converge_says_so():
    *_, coupling = network_coupling()
    offsets, nodes, starts, *_ = random_network()
    drag = np.repeat(np.eye(3)[None] * 1e-3, len(nodes), axis=0)
    system = BundleSystem(offsets, nodes, drag, np.full(len(starts), 0.8 * MM),
                          np.full(len(offsets) - 1, 2e3), 0.01, coupling, "chains",
                          max_iterations=2)  # fmt: skip
    with pytest.raises(RuntimeError, match=r"did not converge in 2 conjugate-gradient"):
        system.solve(np.ones_like(nodes))
    with pytest.raises(ValueError, match=r"BundleSystem\.solver"):
        BundleSystem(offsets, nodes, drag, np.full(len(starts), 0.8 * MM),
                     np.full(len(offsets) - 1, 2e3), 0.01, coupling, "cholesky")  # fmt: skip


def test_implicit_stepper_balances_forces_with_the_contacts_of_the_new_velocities():
    """A step of the bundle stepper with the implicit scheme in a shear flow (two bundles
    crossing at 60 degrees, the upper lying on the lower and sliding over it): the node
    velocities satisfy the force balance with the contact forces of the step's own
    velocities, (D + K + L) v = D u + forces + T, to 1e-9; the explicit scheme's do not
    (its contacts lag a step and are capped: measured residual 5.9)."""
    area, width = 3.1416e-8, 0.5 * MM
    thickness = 4.0 * area / (np.pi * width)
    shape = {"length": 5 * MM, "elements": 5, "area": area, "width": width}
    lower = straight_bundle((0.0, 0.0, 1.0 * MM), (1.0, 0.0, 0.0), **shape)
    direction = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3), 0.0])
    # the crossing 1.5 mm from the upper bundle's centre: the flow slides it over the lower
    upper = straight_bundle(np.array([0.0, 0.0, 1.0 * MM + thickness]) + 1.5 * MM * direction,
                            direction, **shape)  # fmt: skip
    bundles = concatenate([lower, upper])
    flow = SimpleShear(shear_rate=1.0, viscosity=ETA)
    results = {}
    for scheme in ("explicit", "implicit"):
        stepper = BundleStepper(bundles, flow, contact_law=ContactLaw(), contact_scheme=scheme)
        state = stepper.initial_state()
        state, _ = stepper.step(state, 1e-3)  # a first step sets the last velocities
        velocity, viscosity, drag, _, _ = stepper.node_forces(state)
        coupling = stepper.contact_coupling(state.nodes, state.velocities, viscosity, 1e-3)
        new, report = stepper.step(state, 1e-3)
        v = (new.nodes - state.nodes) / 1e-3
        system = stepper.system(state.nodes, drag, 1e-3, coupling)
        full = (np.einsum("nij,nj->ni", drag, velocity) + coupling.forces
                + truss_forces(bundles.offsets, state.nodes, bundles.rest_length,
                               stepper.axial_stiffness))  # fmt: skip
        results[scheme] = np.linalg.norm(system.apply(v) - full) / np.linalg.norm(full)
        if scheme == "implicit":
            assert report.contact_pairs >= 1 and report.contact_iterations == 0
            assert report.contact_power == pytest.approx(coupling.dissipation(v), rel=1e-9)
    assert results["implicit"] < 1e-9
    assert results["explicit"] > 1e-3


def test_penalty_acts_at_the_end_of_the_step_backward_euler():
    """Two parallel segments overlapping by g0 in paste at rest: the penalty at the end of
    the step, f = -K (g0 + dt n . (v1 - v2)), with D_perp v1 = f = -D_perp v2, gives
    f = -K g0 / (1 + 2 K dt / D_perp) for every step length, no cap (to 1e-9); the step
    never pushes the pair further apart than the overlap (dt (v1 - v2) <= -g0)."""
    width = 0.5 * MM
    nodes, thickness = two_stacked_segments(width, gap=-0.01 * MM)
    offsets, starts, owner = np.array([0, 2, 4]), np.array([0, 2]), np.array([0, 1])
    law = ContactLaw(friction=0.0, lubrication=False)
    vectors = nodes[[1, 3]] - nodes[[0, 2]]
    lengths = np.linalg.norm(vectors, axis=1)
    drag, _ = node_drag_matrices(
        starts, vectors / lengths[:, None], lengths, np.full(2, np.sqrt(3.1416e-8 / np.pi)),
        np.full(4, ETA), 4, resistance_law("tirado"),
    )  # fmt: skip
    perpendicular = 2.0 * drag[0, 2, 2]
    for dt in (1e-4, 1e-2, 1.0):
        coupling = contact_couplings(nodes, np.zeros_like(nodes), starts, owner,
                                     np.full(2, width), np.full(2, thickness), np.full(2, ETA),
                                     np.array([[0, 1]]), law, dt)  # fmt: skip
        assert coupling.normal_coefficient[0] == pytest.approx(law.stiffness * dt, rel=1e-12)
        system = BundleSystem(offsets, nodes, drag, np.full(2, 2.5 * MM), np.full(2, 2e3), dt,
                              coupling)  # fmt: skip
        v = system.velocities(coupling.forces)
        force = law.stiffness * 0.01 * MM / (1.0 + 2.0 * law.stiffness * dt / perpendicular)
        assert perpendicular * v[2, 2] == pytest.approx(force, rel=1e-9)
        assert perpendicular * v[0, 2] == pytest.approx(-force, rel=1e-9)
        assert dt * (v[2, 2] - v[0, 2]) <= 0.01 * MM * (1 + 1e-12)


def test_wall_penalty_pushes_at_the_end_of_the_step_and_reports_the_reaction():
    """A 4-segment bundle lying flat, 0.01 mm into the lower mold, under an upper mold
    closing onto its far end (the end node 0.02 mm into the mold's position at the step's
    end), in paste at rest: with the wall penalty each touching node balances its drag,
    D_zz v_z = K (z_t - z) - K dt v_z (backward Euler: the overlap it would have after
    the step); the truss couples the nodes, so the check is the assembled balance
    (D + W + K) v = D u + F_w to 1e-10 and the reactions equal the walls' forces: the
    upper mold is pushed up by what pushes the node down, the lower one down by what
    pushes the nodes up; the drag balances the walls' push. Nodes are not projected
    afterwards; with projection they land on the surfaces (the end node, in a gap thinner
    than the bundle, in its middle) and no reaction is reported."""
    from smcsim.bundles.flows import Flow

    area, width = 3.1416e-8, 0.5 * MM
    thickness = 4.0 * area / (np.pi * width)
    bundle = straight_bundle((2.0 * MM, 0.0, 0.5 * thickness - 0.01 * MM), (1.0, 0.0, 0.0),
                             length=4 * MM, elements=4, area=area, width=width)  # fmt: skip
    dt, speed = 0.01, 1e-3

    class Rest(Flow):
        viscosity = ETA

        def sample(self, points, radius, time):
            n = len(points)
            return np.zeros((n, 3)), np.full(n, ETA), np.ones(n, dtype=bool)

        def velocity(self, points, time):
            return np.zeros((len(points), 3))

        def velocity_gradient(self, time):
            return np.zeros((3, 3))

        def walls(self, x, y, time):
            # the upper mold sinks at ``speed``; over x > 3.5 mm it reaches the end node
            far = thickness - 0.03 * MM + speed * (dt - time)
            return np.zeros_like(x), np.where(x > 3.5 * MM, far, 1.0 * MM)

    flow = Rest()
    results = {}
    for mode in ("penalty", "projection"):
        stepper = BundleStepper(bundle, flow, wall_contact=mode)
        state = BundleState(0.0, bundle.nodes.copy(), np.zeros_like(bundle.nodes))
        walls = stepper.wall_coupling(state.nodes, 0.0, dt)
        new, report = stepper.step(state, dt)
        results[mode] = (walls, new, report)
    walls, new, report = results["penalty"]
    assert walls is not None and walls.upper.sum() == 1 and (~walls.upper).sum() == 5
    # the upper target is the mold's position at the step's end, less half the thickness
    assert walls.target[walls.upper][0] == pytest.approx(0.5 * thickness - 0.03 * MM, rel=1e-9)
    v = (new.nodes - bundle.nodes) / dt
    _, _, drag, _, _ = BundleStepper(bundle, flow).node_forces(state)
    system = BundleSystem(bundle.offsets, bundle.nodes, drag, bundle.rest_length,
                          bundle.youngs_modulus * bundle.area, dt, walls=walls)  # fmt: skip
    full = walls.forces + truss_forces(bundle.offsets, bundle.nodes, bundle.rest_length,
                                       bundle.youngs_modulus * bundle.area)  # fmt: skip
    residual = np.linalg.norm(system.apply(v) - full) / np.linalg.norm(full)
    assert residual < 1e-10
    f = walls.node_forces(v)
    overlap_after = walls.target - walls.positions - dt * v[walls.nodes, 2]
    np.testing.assert_allclose(f, walls.stiffness * overlap_after, rtol=1e-12)
    assert f[walls.upper][0] < 0.0 and np.all(f[~walls.upper] > 0.0)
    assert report.upper_wall_force == pytest.approx(-f[walls.upper].sum(), rel=1e-12)
    assert report.lower_wall_force == pytest.approx(f[~walls.upper].sum(), rel=1e-12)
    # momentum: paste at rest, so the drag on the bundle balances the walls' push
    assert np.abs(report.drag_force.sum(axis=0)[2] + f.sum()) < 1e-10 * np.abs(f).max()
    _, projected, plain = results["projection"]
    assert plain.upper_wall_force == 0.0 and plain.lower_wall_force == 0.0
    np.testing.assert_allclose(projected.nodes[:-1, 2], 0.5 * thickness, rtol=1e-12)
    # the end node's gap is thinner than the bundle: projected to its middle
    assert projected.nodes[-1, 2] == pytest.approx(0.5 * (thickness - 0.03 * MM), rel=1e-12)
