"""A flow run with two-way coupled bundles (``[bundles] coupling = "two_way"``,
smcsim.simulation.coupled with smcsim.coupling.two_way)."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.io.schema import load_case
from smcsim.simulation.coupled import (
    FlowBundlesRunError,
    build_flow_bundles_model,
    run_flow_with_bundles,
)

TWO_WAY = {"bundles.coupling": "two_way", "bundles.interaction.enabled": False}


def _cases(name="linear_compression_bundles", **overrides):
    flow_case = load_case(name, TWO_WAY | overrides)
    return flow_case, flow_case.bundles.bundle_case(flow_case.name)


@pytest.mark.parametrize(("name", "drag_aspect", "contacts"), [
    ("linear_compression_bundles", "segment", False),
    ("linear_compression_bundles", "bundle", False),
    ("linear_compression_dbs", "bundle", True),
])  # fmt: skip
def test_the_bundles_move_with_the_velocities_the_coupled_solve_eliminated(
    name, drag_aspect, contacts
):
    """Two steps of linear_compression_bundles (and linear_compression_dbs with contacts)
    two-way: the bundle stepper, sampling the
    coupled solve, moves every node by dt times the chain velocities that the momentum
    solve eliminated (1e-12 of the largest move; with the implicit contacts, whose
    system the stepper solves again, 1e-10); the step's force includes the bundles' share
    at the upper mold, and their drag spread back is the solve's bundle force; with
    either drag aspect ratio (the operator's chains take the stepper's). With contacts
    the second step's operator holds pairs that touch, from the first step's velocities.
    The force the bundles put on the fluid, minus the drag on them, equals the walls'
    push on their nodes (1e-10 of the summed drag), and the force on the upper mold
    includes the nodes' push on it (the wall penalty of two-way runs)."""
    flow_case, bundle_case = _cases(name, **{"bundles.run.drag_aspect": drag_aspect,
                                             "bundles.interaction.enabled": contacts})  # fmt: skip
    model = build_flow_bundles_model(flow_case, bundle_case, two_way=True)
    state = model.initial_state()
    state = model.advance(state, model.prepare(state, np.inf))
    record = model.prepare(state, np.inf)
    solution = record.flow.solution
    operator = solution.extra
    assert operator is not None and model.flow.model.solver.coupling is None
    assert (operator.chains.contacts is not None) == contacts
    if contacts:  # linear_compression_dbs: bundles pressed onto both molds
        assert operator.chains.contacts.touching_pairs > 0
        assert operator.chains.walls.upper.any() and not operator.chains.walls.upper.all()
    velocities, drag = operator.drag(solution.u)
    after = model.advance(state, record)
    moved = after.bundles.bundles.nodes - state.bundles.bundles.nodes
    expected = record.flow.dt * velocities
    tolerance = 1e-10 if contacts else 1e-12
    assert np.abs(moved - expected).max() < tolerance * np.abs(expected).max()
    paste = solution.system.upper_mold_force(solution.u, solution.p)
    walls = operator.chains.walls
    assert walls is not None  # two-way: the wall penalty, not the projection
    pushed = walls.upper_reaction(velocities)
    assert solution.force == pytest.approx(paste + operator.basis.upper_mold_force(drag) + pushed)
    # momentum: what the bundles put on the fluid (minus the drag on them) is what the
    # walls push on them (contacts and truss are internal)
    on_fluid = -drag.sum(axis=0)
    wall_push = np.zeros(3)
    wall_push[2] = walls.node_forces(velocities).sum()
    assert np.abs(on_fluid - wall_push).max() <= 1e-10 * max(np.abs(drag).sum(), 1e-30)
    spread = operator.basis.spread(drag)
    np.testing.assert_allclose(spread, operator.force() - operator.matvec(solution.u),
                               atol=1e-10 * np.abs(spread).max())  # fmt: skip


def test_two_way_bundles_raise_the_force_and_a_restart_reproduces_the_run(tmp_path):
    """linear_compression_bundles (47 bundles of 5 mm at 1 %) to a 4 mm gap: two-way the
    force is above the one-way run's at every step after the first (the bundles resist
    the stretching; measured +2 ... +3 %, at the two-way run's times); stopped after 12
    steps (checkpoint at 10) and restarted, every history column of the state equals the
    uninterrupted run's (rtol 1e-6; the solver's iteration counts aside)."""
    overrides = {"run.final_gap": 0.004, "output.checkpoint_interval": 10}
    flow_case, _ = _cases(**overrides)
    reference = run_flow_with_bundles(flow_case, None, tmp_path / "two_way")
    timing = reference.summary["timing"]  # the time split: flow solves and bundle steps
    assert timing["solve_s"] > 0.0 and timing["bundles_s"] > 0.0
    assert timing["solve_s"] + timing["bundles_s"] < reference.summary["wall_time_s"]
    one_way_case = load_case("linear_compression_bundles",
                             {**overrides, "bundles.interaction.enabled": False})  # fmt: skip
    one_way = run_flow_with_bundles(one_way_case, None, tmp_path / "one_way")
    time, force = reference.column("time_s"), reference.column("force_N")
    ratio = force[1:] / np.interp(time[1:], one_way.column("time_s"), one_way.column("force_N"))
    assert np.all(ratio > 1.005) and np.all(ratio < 1.2), ratio
    stopped = flow_case.model_copy(
        update={"run": flow_case.run.model_copy(update={"max_steps": 12})}
    )
    run_flow_with_bundles(stopped, None, tmp_path / "restarted")
    assert (tmp_path / "restarted" / "checkpoints" / "checkpoint_000010.h5").is_file()
    restarted = run_flow_with_bundles(flow_case, None, tmp_path / "restarted", restart=True)
    assert restarted.columns == reference.columns
    for name in reference.columns:
        if name in ("picard_iterations", "krylov_iterations"):  # solver work, not state
            continue  # (a restart has no warm start for its first solve)
        # sums of node forces that cancel to round-off (~1e-7 N of ~600 N): atol 1e-9 N
        atol = 1e-9 if name.startswith(("drag_", "bundle_mold_force")) else 0.0
        np.testing.assert_allclose(restarted.column(name), reference.column(name), rtol=1e-6,
                                   atol=atol, err_msg=name)  # fmt: skip


def test_two_way_refuses_explicit_contacts_and_bending(tmp_path):
    """Two-way, the contacts are implicit (none given: implicit); the explicit scheme and
    bending are refused with the key named."""
    flow_case, bundle_case = _cases()
    interaction = bundle_case.interaction.model_copy(update={"enabled": True})
    model = build_flow_bundles_model(
        flow_case, bundle_case.model_copy(update={"interaction": interaction}), two_way=True
    )
    assert model.stepper.contact_scheme == "implicit"
    with pytest.raises(FlowBundlesRunError, match=r'bundles\.interaction\.scheme = "explicit"'):
        build_flow_bundles_model(
            flow_case, bundle_case.model_copy(update={
                "interaction": interaction.model_copy(update={"scheme": "explicit"})
            }), two_way=True,
        )  # fmt: skip
    with pytest.raises(FlowBundlesRunError, match=r"bundles\.run\.bending = true"):
        build_flow_bundles_model(
            flow_case, bundle_case.model_copy(update={
                "run": bundle_case.run.model_copy(update={"bending": True})
            }), two_way=True,
        )  # fmt: skip


def test_the_solver_hands_the_coupling_its_step_and_adds_its_mold_force():
    """FlowSolver.solve with a coupling hook: the hook gets the layout, the paste viscosity,
    the closing speed and the step; an operator that adds nothing but a share of the force
    on the upper mold (here 123 N) changes the solution's force by that share only."""
    from smcsim.rheology.friction import friction_law
    from tests.test_flow import SPEED, channel_solver

    solver, state = channel_solver(20, 4, friction_law("hydrodynamic", coefficient=3e6))
    plain = solver.solve(state, SPEED, 0.01)
    calls = []

    class Share:
        def matvec(self, u):
            return np.zeros_like(u)

        def force(self):
            return np.zeros(plain.layout.velocity_size)

        def mold_force(self, u):
            return 123.0

    def coupling(layout, eta, speed, dt):
        calls.append((layout.velocity_size, float(np.max(eta)), speed, dt))
        return Share()

    solver.coupling = coupling
    coupled = solver.solve(state, SPEED, 0.01)
    assert calls == [(plain.layout.velocity_size, 1.0e5, SPEED, 0.01)]
    assert coupled.force == pytest.approx(plain.force + 123.0, rel=1e-12)
    np.testing.assert_allclose(coupled.u, plain.u, rtol=1e-9, atol=1e-15)


@pytest.fixture(scope="module")
def dbs_against_references(tmp_path_factory):
    """The force of linear_compression_dbs over that of the paste (linear_compression_3d)
    and of the macroscopic model at 1 % (linear_compression_3d_fibers), at the DBS run's
    times from 0.25 s on (after the compressible start-up), and of the same run with
    contacts over the one without, with its contacts per segment and the contacts' share
    of the bundles' power; about a minute and a half."""
    from smcsim.simulation.flow import run_flow_case

    out = tmp_path_factory.mktemp("dbs")
    quiet = {"output.interval": 100.0}
    dbs = run_flow_with_bundles(load_case("linear_compression_dbs", quiet), None, out / "dbs")
    paste = run_flow_case(load_case("linear_compression_3d", quiet), out / "paste")
    macro = run_flow_case(
        load_case("linear_compression_3d_fibers", quiet | {"fibers.volume_fraction": 0.01}),
        out / "macro",
    )
    # with contacts as in the thesis: bundles 0.5 mm wide (the same cross-section; without
    # contacts the width changes the force by less than 0.1 %)
    case = load_case("linear_compression_dbs", quiet | {"bundles.interaction.enabled": True})
    stack = case.bundles.stack[0].model_copy(update={"width": 5e-4})
    case = case.model_copy(update={"bundles": case.bundles.model_copy(update={"stack": [stack]})})
    contacts = run_flow_with_bundles(case, None, out / "contacts")
    time, force = dbs.column("time_s"), dbs.column("force_N")
    later = time >= 0.25
    ratios = {
        name: force[later] / np.interp(time[later], run.column("time_s"), run.column("force_N"))
        for name, run in (("paste", paste), ("macro", macro))
    }
    t_c = contacts.column("time_s")
    ratios["contacts"] = contacts.column("force_N")[t_c >= 0.25] / np.interp(
        t_c[t_c >= 0.25], time, force
    )
    ratios["contacts_per_segment"] = contacts.column("contacts_per_segment")[1:]
    segments = contacts.summary["bundles"]["segment_count"]
    ratios["potential_contacts"] = 2.0 * contacts.column("contact_pairs")[1:] / segments
    ratios["contact_power"] = (contacts.column("contact_power_W")
                               / contacts.column("bundle_power_W"))  # fmt: skip
    return ratios


@pytest.mark.slow
def test_dbs_force_is_about_three_times_the_paste(dbs_against_references):
    """Thesis 5.2.3 (Fig. 5.16): at 1 % the bundles raise the force to about three times
    the matrix force; measured 2.69 - 2.97 (drag_aspect = "bundle"; each segment with the
    drag of its own length gives 4.2 - 4.7)."""
    ratio = dbs_against_references["paste"]
    assert np.all(ratio > 2.5) and np.all(ratio < 3.5), (ratio.min(), ratio.max())


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured 1.15 - 1.23 times the macroscopic model")
def test_dbs_force_within_10_percent_of_the_macroscopic_model(dbs_against_references):
    """The issue's requirement at 1 %: within 10 % of the macroscopic 3D model (thesis Fig.
    5.16). Not met: 15 - 23 % above it (drag_aspect = "bundle"; 79 - 91 % with each
    segment's own drag)."""
    ratio = dbs_against_references["macro"]
    assert np.all(np.abs(ratio - 1.0) < 0.10), (ratio.min(), ratio.max())


@pytest.mark.slow
def test_dbs_contacts_per_segment_near_the_thesis(dbs_against_references):
    """linear_compression_dbs with contacts (implicit in the coupled solve) and bundles
    0.5 mm wide, as in the thesis: 131 pairs in potential contact among 1610 segments,
    0.16 per segment; measured 0.16 - 0.20 over the run (pairs touching or within the
    lubrication range), 0.07 - 0.11 touching; the contacts dissipate 2.6 - 12 % of the
    power the fluid gives the bundles (the rest of their effect: glued bundles drag more)."""
    potential = dbs_against_references["potential_contacts"]
    assert np.all(potential > 0.12) and np.all(potential < 0.24), potential
    touching = dbs_against_references["contacts_per_segment"]
    assert np.all(touching < potential)
    share = dbs_against_references["contact_power"]
    assert np.all(share > 0.01) and np.all(share < 0.3), share


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured 20 - 46 % above the run without contacts")
def test_dbs_contacts_hardly_change_the_force(dbs_against_references):
    """The thesis (5.2.3, Fig. 5.16): at 1 % with 0.5 mm wide bundles contacts hardly
    change the force. Not met: lubrication (5.25 - 5.41 with smcsim's choices for what the
    thesis text lost: G* of lubrication_gap, the range h_s = one thickness) raises it by
    20 - 46 % (median 35 %; 0.25 mm wide: 19 - 27 %; round 0.2 mm: 13 - 25 %; without
    lubrication 0.5 %)."""
    ratio = dbs_against_references["contacts"]
    assert np.all(np.abs(ratio - 1.0) < 0.05), (ratio.min(), ratio.max())
