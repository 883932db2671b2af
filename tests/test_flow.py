"""Verification of the 3D creeping-flow solver (smcsim.flow)."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.flow.krylov import solve
from smcsim.flow.layout import Layout, column_cells, loose_cells
from smcsim.flow.solver import FlowSolver, FlowState
from smcsim.flow.stokes import assemble
from smcsim.flow.transport import _supported, settle_cells
from smcsim.rheology.friction import friction_law
from smcsim.rheology.paste import CrossWLFViscosity, NewtonianViscosity

ETA = 1.0e5
SPEED = 1.667e-3


def channel_layout(nx, ny, nz, spacing, gap, fluid_columns):
    _dx, _dy, dz = spacing
    z_edges = np.arange(nz + 1) * dz
    fluid = np.zeros((nx, ny, nz), dtype=bool)
    fluid[:fluid_columns] = True
    return Layout.build(
        spacing, z_edges, np.zeros((nx, ny)), np.full((nx, ny), gap), fluid
    )  # fmt: skip


def face_field(layout, u, index):
    out = np.zeros(index.shape)
    on = index >= 0
    out[on] = u[index[on]]
    return out


def test_partial_cells_are_merged_and_volumes_add_up():
    z_edges = np.arange(6) * 1.0e-3
    z_lower = np.array([[0.0, 0.3e-3, 0.0]])
    z_upper = np.array([[4.6e-3, 4.3e-3, 0.4e-3]])
    is_open, bottom, top, first, last = column_cells(z_edges, z_lower, z_upper, 1e-6)
    assert is_open[0, 0].tolist() == [True, True, True, True, True]
    assert is_open[0, 1].tolist() == [True, True, True, True, False]  # 0.3 mm top cell merged
    assert top[0, 1, 3] == pytest.approx(4.3e-3) and bottom[0, 1, 0] == pytest.approx(0.3e-3)
    assert is_open[0, 2].tolist() == [True, False, False, False, False]  # one thin cell
    heights = np.nansum(top - bottom, axis=-1)
    np.testing.assert_allclose(heights, (z_upper - z_lower).ravel()[None, :], rtol=1e-12)
    assert first.tolist() == [[0, 0, 0]] and last.tolist() == [[4, 3, 0]]


@pytest.mark.parametrize("compressible", [True, False])
@pytest.mark.parametrize("below", [0.3, 1.0])
def test_a_fluid_top_cell_merged_into_a_partly_filled_cell_leaves_the_fluid(compressible, below):
    """The upper mold moves from 3.6 to 3.4 mm: the full fluid top cells (level 3, 0.6 of
    a cell open) merge into level 2. Where level 2 held only 30 % SMC the merged cell is a
    front cell with the SMC volume and mass the two held (before, a compressible SMC
    kept it fluid and filled it at 0.64 of its density: a tension of 0.45 K that tore a
    25 % fiber run's steps down to 1e-5 s); where level 2 was full it stays fluid."""
    spacing = (1.0e-3, 1.0e-3, 1.0e-3)
    z_edges = np.arange(5) * 1.0e-3
    cell = np.prod(spacing)
    volume = np.zeros((3, 3, 4))
    volume[:, :, :2] = cell
    volume[:, :, 2] = below * cell
    volume[:, :, 3] = 0.6 * cell
    fluid = volume >= 0.6 * cell
    density = 1900.0
    extras = np.stack([density * volume, 300.0 * density * volume])
    z_lower = np.zeros((3, 3))
    capacity = np.full(volume.shape, cell)  # the open volumes before the step
    capacity[..., 3] = 0.6 * cell
    moved, carried, fluid_after, layout = settle_cells(
        volume, extras, fluid, z_lower, np.full((3, 3), 3.4e-3), spacing, z_edges, None,
        compressible=compressible, capacity=capacity,
    )  # fmt: skip
    assert layout.last.tolist() == [[2] * 3] * 3
    np.testing.assert_allclose(layout.volume[..., 2], 1.4 * cell, rtol=1e-12)
    assert carried[0].sum() == pytest.approx(extras[0].sum(), rel=1e-14)
    merged_fluid = below == 1.0
    assert np.all(fluid_after[..., 2] == merged_fluid)
    assert fluid_after[..., :2].all() and not fluid_after[..., 3].any()
    held = 1.4 if compressible and merged_fluid else below + 0.6  # a fluid cell is full
    np.testing.assert_allclose(moved[..., 2], held * cell, rtol=1e-12)


@pytest.mark.parametrize("method", ["direct", "krylov"])
def test_plug_flow_between_free_slip_plates_is_exact(method):
    """Free-slip plates, closed end at x = 0, free front at X: the exact solution is plug
    flow u = hdot x / h, w = -hdot z / h, p = 2 eta hdot / h, and the force on the upper
    mold is F = 4 eta hdot X B / h (eq. 4.49 without inertia, friction and fibers), also
    with a partially open top cell."""
    spacing = (1.25e-3, 1.25e-3, 1.25e-3)
    gap, columns = 4.6e-3, 7
    layout = channel_layout(12, 3, 5, spacing, gap, columns)
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=SPEED)
    u, p, report, _ = solve(system, method=method)
    X, B = columns * spacing[0], 3 * spacing[1]
    ux = face_field(layout, u, layout.u_index)
    x_faces = np.arange(13) * spacing[0]
    exact = SPEED * x_faces[: columns + 1, None, None] / gap
    open_levels = slice(0, 4)
    np.testing.assert_allclose(
        ux[: columns + 1, :, open_levels], np.broadcast_to(exact, (8, 3, 4)), atol=1e-12
    )
    np.testing.assert_allclose(p, 2 * ETA * SPEED / gap, rtol=1e-7)
    force = system.upper_mold_force(u, p)
    assert force == pytest.approx(4 * ETA * SPEED * X * B / gap, rel=1e-8)
    assert report.residual < 1e-8


def squeeze_force(nz, method="direct"):
    """Squeeze flow between no-slip plates, h = 1 mm, X = 40 mm, dx = 1 mm."""
    h, dx, dy = 1.0e-3, 1.0e-3, 1.0e-2
    layout = channel_layout(42, 1, nz, (dx, dy, h / nz), h, 40)
    system = assemble(
        layout, np.full(layout.shape, ETA), wall_speed=SPEED, slip_top=np.inf, slip_bottom=np.inf
    )
    u, p, report, _ = solve(system, method=method)
    return system, u, p, report


def test_squeeze_flow_force_converges_to_lubrication_at_second_order():
    """No-slip squeeze flow: the force tends to the lubrication result
    F = 4 eta hdot X^3 B / h^3 (within the O(h / X) end effect) and the through-thickness
    discretisation error falls at second order."""
    forces = [
        (lambda s, u, p, r: s.upper_mold_force(u, p))(*squeeze_force(nz)) for nz in (4, 8, 16)
    ]
    order = np.log2((forces[1] - forces[0]) / (forces[2] - forces[1]))
    assert 1.7 < order < 2.3
    lubrication = 4 * ETA * SPEED * 0.04**3 * 1.0e-2 / 1.0e-3**3
    assert forces[2] == pytest.approx(lubrication, rel=0.05)


def test_dissipation_equals_press_power():
    """Power balance of creeping flow: F hdot = viscous dissipation + wall friction."""
    system, u, p, _ = squeeze_force(8)
    force = system.upper_mold_force(u, p)
    assert system.dissipation(u) == pytest.approx(force * SPEED, rel=1e-9)


def test_krylov_solve_matches_the_direct_solve_with_a_viscosity_contrast():
    """Random viscosity (1e4 ... 1e6 Pa s), Navier walls, in a 3D box: the preconditioned
    GMRES solution equals the sparse LU solution."""
    rng = np.random.default_rng(4)
    layout = channel_layout(14, 6, 6, (1e-3, 1e-3, 0.25e-3), 1.5e-3, 10)
    eta = 10.0 ** rng.uniform(4, 6, layout.shape)
    system = assemble(layout, eta, wall_speed=1e-3, slip_top=3e6, slip_bottom=3e6)
    u_direct, p_direct, _, _ = solve(system, method="direct")
    u, p, report, _ = solve(system, method="krylov", rtol=1e-10)
    assert report.iterations < 150
    np.testing.assert_allclose(u, u_direct, atol=1e-8 * np.abs(u_direct).max())
    np.testing.assert_allclose(p, p_direct, atol=1e-7 * np.abs(p_direct).max())


def channel_solver(nx, nz, friction, viscosity=None, gap=5e-3, length=0.2):
    dx, dy, dz = length / nx, 0.05, gap / nz

    def bounds(stroke):
        return np.zeros((nx, 1)), np.full((nx, 1), gap - stroke)

    solver = FlowSolver(
        spacing=(dx, dy, dz), z_edges=np.arange(nz + 1) * dz, bounds=bounds,
        viscosity=viscosity or NewtonianViscosity(viscosity=ETA), friction=friction,
    )  # fmt: skip
    centres = (np.arange(nx) + 0.5) * dx
    volume = np.zeros((nx, 1, nz))
    volume[centres < 0.05] = dx * dy * dz
    state = FlowState(
        time=0.0, stroke=0.0, smc_volume=volume, mass=1900.0 * volume, fluid=volume > 0,
        temperature=np.full(volume.shape, 300.0), last_step=1.0,
    )  # fmt: skip
    return solver, state


def compress(solver, state, final_gap, gap=5e-3, tau0=0.0):
    """Close the channel to ``final_gap``; returns (gaps, relative force errors against
    eq. 4.49 without inertia, initial volume, final state)."""
    gaps, errors = [], []
    initial = state.smc_volume.sum()
    while gap - state.stroke > final_gap * (1 + 1e-9):
        h = gap - state.stroke
        solution = solver.solve(state, SPEED)
        X = 0.05 * gap / h
        analytical = 0.05 * (4 * ETA * SPEED * X / h + tau0 * X**2 / h)
        gaps.append(h)
        errors.append(solution.force / analytical - 1)
        dt = min(solver.stable_step(solution, SPEED, 0.25), (h - final_gap) / SPEED)
        state = solver.advance(state, solution, dt, SPEED)
    return np.array(gaps), np.array(errors), initial, state


def test_linear_compression_matches_eq_4_49_and_conserves_volume():
    """Frictionless channel, Newtonian, incompressible: the force follows eq. 4.49 within
    5 % from h0 = 5 mm to 2 mm on a coarse grid (2.5 x 50 x 1 mm), and the SMC volume is
    conserved to rounding; the filled volume equals the stack volume (within the partly
    filled front cells)."""
    solver, state = channel_solver(80, 5, friction_law("free_slip"))
    _gaps, errors, initial, final = compress(solver, state, 2e-3)
    assert np.abs(errors).max() < 0.05
    assert final.smc_volume.sum() == pytest.approx(initial, rel=1e-12)
    layout = solver.layout(final)
    filled = layout.volume[layout.fluid].sum()
    assert filled == pytest.approx(initial, rel=0.05)


def test_linear_compression_error_falls_with_the_grid():
    """Refining dx and dz by two lowers the mean force error against eq. 4.49 (the
    front cell enters the solve only when full: an O(dx / X) error)."""
    coarse = compress(*channel_solver(40, 5, friction_law("free_slip")), 3e-3)[1]
    fine = compress(*channel_solver(80, 10, friction_law("free_slip")), 3e-3)[1]
    assert np.abs(fine).mean() < 0.75 * np.abs(coarse).mean()


def test_constant_wall_friction_adds_the_friction_term_of_eq_4_49():
    """Constant friction tau0 = 10 kPa on both mold faces: the force follows
    F = B (4 eta hdot X / h + tau0 X^2 / h) within 6 % on the coarse grid."""
    friction = friction_law("constant", stress=1.0e4)
    solver, state = channel_solver(80, 5, friction)
    _gaps, errors, _, _ = compress(solver, state, 3e-3, tau0=1.0e4)
    assert np.abs(errors).max() < 0.06


def test_shear_thinning_viscosity_is_iterated_to_convergence():
    """Cross-WLF paste: the Picard iterations converge and the viscosity of every fluid
    cell equals the model at the cell's final shear rate."""
    paste = CrossWLFViscosity()
    solver, state = channel_solver(20, 4, friction_law("hydrodynamic", coefficient=3e6), paste)
    solution = solver.solve(state, SPEED)
    assert 1 < solution.picard_iterations < solver.picard_iterations
    assert solution.picard_converged
    fields = solution.cell_fields()
    fluid = solution.layout.fluid
    expected = paste(300.0, fields["shear_rate"][fluid])
    np.testing.assert_allclose(solution.viscosity[fluid], expected, rtol=1e-3)


def test_a_picard_cap_reached_is_reported():
    """The same shear-thinning solve stopped after one Picard iteration says so."""
    paste = CrossWLFViscosity()
    solver, state = channel_solver(20, 4, friction_law("hydrodynamic", coefficient=3e6), paste)
    solver.picard_iterations = 1
    solution = solver.solve(state, SPEED)
    assert solution.picard_iterations == 1 and not solution.picard_converged


def slab_layout(nz, gap=5e-3, columns=3):
    """A resting slab of ``columns`` x 1 columns between the lower and upper mold, its four
    sides open outlets (no heat through them: conduction through the gap only)."""
    spacing = (2e-3, 2e-3, gap / nz)
    layout = Layout.build(
        spacing, np.arange(nz + 1) * spacing[2], np.zeros((columns, 1)),
        np.full((columns, 1), gap), np.ones((columns, 1, nz), dtype=bool),
        open_sides=frozenset({"x-", "x+", "y-", "y+"}),
    )  # fmt: skip
    volume = np.where(layout.fluid, layout.volume, 0.0)
    return layout, volume


def test_conduction_through_the_gap_matches_the_mean_temperature_series():
    """A resting slab between molds at 145 C with perfect contact: the mean temperature
    follows the series of eq. 4.26 (independent closed form); the implicit step is first
    order in time and the error falls with dt."""
    from smcsim.flow.energy import conduct
    from smcsim.rheology.thermal import ThermalProperties, mean_temperature

    properties = ThermalProperties(gap_conductance=np.inf)
    layout, volume = slab_layout(40)
    means = []
    for dt in (0.1, 0.05, 0.025):
        T = np.full(layout.shape, 298.15)
        for _ in range(round(4.0 / dt)):
            T = conduct(T, volume, layout, dt, properties, 418.15)
        means.append(np.sum(T * volume) / volume.sum())
    exact = mean_temperature(
        4.0, mold_temperature=418.15, initial_temperature=298.15, thickness=5e-3,
        properties=properties,
    )  # fmt: skip
    assert abs(means[2] - exact) < 0.005 * (418.15 - 298.15)
    order = np.log2((means[0] - means[1]) / (means[1] - means[2]))
    assert 0.8 < order < 1.2


def test_conduction_conserves_energy_without_mold_contact():
    """With a negligible gap conductance the in-plane and through-thickness conduction of
    a hot spot conserves the energy (to rounding) and flattens the field."""
    from smcsim.flow.energy import conduct
    from smcsim.rheology.thermal import ThermalProperties

    properties = ThermalProperties(gap_conductance=1e-12)
    layout, volume = slab_layout(6, columns=5)
    T = np.full(layout.shape, 300.0)
    T[2, 0, 3] = 400.0
    start = np.sum(T * volume)
    for _ in range(50):
        T = conduct(T, volume, layout, 0.5, properties, 418.15)
    assert np.sum(T * volume) == pytest.approx(start, rel=1e-12)
    assert T.max() - T.min() < 0.2 * 100.0


def test_advected_temperature_is_conserved_and_bounded():
    """Two stacks at 300 K and 350 K compressed together without conduction: the energy
    (sum T V) moves with the SMC exactly, and the donor-cell transport keeps every cell's
    temperature within [300, 350] K."""
    solver, state = channel_solver(40, 5, friction_law("free_slip"))
    centres = (np.arange(40) + 0.5) * 0.2 / 40
    temperature = np.where(centres[:, None, None] < 0.025, 300.0, 350.0) * np.ones(
        state.smc_volume.shape
    )
    state = FlowState(
        time=0.0, stroke=0.0, smc_volume=state.smc_volume, mass=state.mass, fluid=state.fluid,
        temperature=temperature, last_step=1.0,
    )  # fmt: skip
    start = np.sum(state.temperature * state.mass)
    _, _, _, final = compress(solver, state, 3e-3)
    assert np.sum(final.temperature * final.mass) == pytest.approx(start, rel=1e-12)
    held = final.smc_volume > 0
    assert final.temperature[held].min() >= 300.0 - 1e-9
    assert final.temperature[held].max() <= 350.0 + 1e-9


def test_fiber_viscosity_tensor_gives_the_fiber_term_of_eq_4_49():
    """Plug flow with the full viscosity tensor V (Shaqfeh-Fredrickson, f = 0.1, rp = 25,
    planar isotropic A, IBOF): the force on the upper mold equals the plug-flow stress
    contraction F = (sigma'_xx - sigma'_zz) X B with sigma' = V : D exactly, and eq. 4.49
    with its fiber term eta2 A_xxxx within 0.1 % (the closed form keeps A_xxxx only)."""
    from smcsim.flow.stokes import fiber_viscosity_matrix
    from smcsim.orientation import closure
    from smcsim.rheology.suspension import eta2, viscosity_tensor
    from smcsim.rheometer.analytical import analytical_force

    A = np.diag([0.5, 0.5, 0.0])
    A4 = closure("ibof")(A)
    V = viscosity_tensor(
        A, A4, viscosity=ETA, volume_fraction=0.1, aspect_ratio=25.0,
        suspension="shaqfeh_fredrickson",
    )  # fmt: skip
    spacing, gap, columns = (1.25e-3, 1.25e-3, 1.25e-3), 4.6e-3, 7
    layout = channel_layout(12, 3, 5, spacing, gap, columns)
    fiber = np.broadcast_to(fiber_viscosity_matrix(V, ETA), (*layout.shape, 6, 6))
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=SPEED, fiber_viscosity=fiber)
    u, p, _, _ = solve(system, method="direct")
    force = system.upper_mold_force(u, p)
    X, B = columns * spacing[0], 3 * spacing[1]
    D = np.diag([SPEED / gap, 0.0, -SPEED / gap])
    stress = np.einsum("ijkl,kl->ij", V, D)
    assert force == pytest.approx((stress[0, 0] - stress[2, 2]) * X * B, rel=1e-9)
    closed_form = analytical_force(
        gap, width=B, initial_gap=gap, initial_length=X, closing_speed=SPEED, viscosity=ETA,
        eta2=eta2("shaqfeh_fredrickson", 0.1, 25.0, ETA), A_xxxx=A4[0, 0, 0, 0],
    )  # fmt: skip
    assert force == pytest.approx(closed_form, rel=1e-3)
    assert force > 1.5 * 4 * ETA * SPEED * X * B / gap  # the fibers stiffen the charge
    assert system.dissipation(u) == pytest.approx(force * SPEED, rel=1e-9)


def test_coupling_hooks_of_a_solve_body_force_and_fiber_viscosity():
    """The per-step hooks of ``FlowSolver.solve`` (bundles' forces, macroscopic fiber
    viscosity). A uniform body force f_x = -1e6 N/m^3 towards the closed end with the press
    at rest is balanced by the hydrostatic pressure p = f_x (x - X) (exact on the staggered
    grid, the free front at X carrying p = 0) and no flow; a fiber viscosity passed to the
    solve changes the force exactly as passed to ``assemble`` directly."""
    solver, state = channel_solver(20, 4, friction_law("free_slip"))
    body = np.zeros((*state.smc_volume.shape, 3))
    body[..., 0] = -1.0e6
    solution = solver.solve(state, 0.0, body_force=body)
    layout = solution.layout
    x = (np.nonzero(layout.fluid)[0] + 0.5) * solver.spacing[0]
    front = 0.05
    np.testing.assert_allclose(solution.p, -1.0e6 * (x - front), rtol=1e-7)
    assert np.abs(solution.u).max() < 1e-9 * 1.0e6 * front**2 / ETA
    still = solver.solve(state, 0.0)
    assert np.abs(still.p).max() < 1e-6 and np.abs(still.u).max() < 1e-12
    plain = solver.solve(state, SPEED)
    fiber = np.zeros((*state.smc_volume.shape, 6, 6))
    fiber[..., 0, 0] = fiber[..., 2, 2] = 0.5 * ETA  # stiffer in xx and zz stretching
    fiber[..., 0, 2] = fiber[..., 2, 0] = -0.5 * ETA  # zero on the volumetric rate
    stiff = solver.solve(state, SPEED, fiber_viscosity=fiber)
    direct = assemble(
        stiff.layout, stiff.viscosity, wall_speed=SPEED, fiber_viscosity=fiber
    )  # fmt: skip
    u, p, _, _ = solve(direct, method="direct")
    assert stiff.force == pytest.approx(direct.upper_mold_force(u, p), rel=1e-6)
    assert stiff.force == pytest.approx(plain.force * 1.5, rel=1e-6)  # 4 eta -> 6 eta


def test_indefinite_viscosity_tensor_is_rejected():
    from smcsim.flow.stokes import fiber_viscosity_matrix

    identity = 0.5 * (
        np.einsum("ik,jl->ijkl", np.eye(3), np.eye(3))
        + np.einsum("il,jk->ijkl", np.eye(3), np.eye(3))
    )
    with pytest.raises(
        ValueError,
        match=r"^smallest eigenvalue of the fiber part of V = -\S+ Pa s: below -eta: V is not "
        r"positive definite on deviatoric strain rates "
        r"\(expected >= -eta Pa s, eta the paste viscosity\)$",
    ):
        fiber_viscosity_matrix(2 * 0.2 * ETA * identity, ETA)


def loose_cell_layout():
    """Channel 6 x 2 x 6 cells, fluid in the first three columns and one front cell per row
    (level 2 of column 3) with air above and below it: a loose cell along z."""
    spacing = (1.0e-3, 1.0e-3, 0.5e-3)
    nx, ny, nz = 6, 2, 6
    fluid = np.zeros((nx, ny, nz), dtype=bool)
    fluid[:3] = True
    fluid[3, :, 2] = True
    z_edges = np.arange(nz + 1) * spacing[2]
    gap = np.full((nx, ny), nz * spacing[2])
    return Layout.build(spacing, z_edges, np.zeros((nx, ny)), gap, fluid)


def test_a_loose_front_cell_is_tied_to_the_smc():
    """A fluid cell with air above and below shares no edge of four fluid cells with the
    SMC; without its corner edges it could translate vertically at no dissipation (two
    zero eigenvalues of A here, one per cell). With them A is positive definite."""
    layout = loose_cell_layout()
    loose = loose_cells(layout.fluid, layout.is_open)
    assert loose[2].sum() == 2 and not loose[0].any() and not loose[1].any()
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=SPEED)
    eigenvalues = np.linalg.eigvalsh(system.A.toarray())
    assert eigenvalues[0] > 1e-3 * eigenvalues[-1]


def test_a_full_front_cell_waits_while_it_would_be_loose():
    """A full front cell with air above and below stays a front cell (its SMC is kept)
    until a neighbour in its column fills; then both turn fluid."""
    layout = loose_cell_layout()
    kept = layout.fluid.copy()
    kept[3] = False
    candidates = np.zeros_like(kept)
    candidates[3, :, 2] = True
    fluid = _supported(kept, candidates, layout.is_open)
    assert not fluid[3].any() and np.array_equal(fluid, kept)
    candidates[3, :, 1] = True
    fluid = _supported(kept, candidates, layout.is_open)
    assert fluid[3, :, 1:3].all() and fluid.sum() == kept.sum() + 4


def stepped_system(slip_mold, slip_side):
    """A 6 x 2 x 6 channel open on all four sides whose lower mold steps up by two cells
    at x = 3 mm (the only closed cells are the step's), full of SMC."""
    spacing = (1.0e-3, 1.0e-3, 0.5e-3)
    nx, ny, nz = 6, 2, 6
    z_lower = np.where(np.arange(nx)[:, None] < 3, 0.0, 1.0e-3) * np.ones((1, ny))
    layout = Layout.build(
        spacing, np.arange(nz + 1) * spacing[2], z_lower, np.full((nx, ny), nz * spacing[2]),
        np.ones((nx, ny, nz), dtype=bool), open_sides=frozenset({"x-", "x+", "y-", "y+"}),
    )  # fmt: skip
    return assemble(
        layout, np.full(layout.shape, ETA), wall_speed=SPEED, slip_top=slip_mold,
        slip_bottom=slip_mold, slip_side=slip_side,
    )  # fmt: skip


def test_mold_stair_faces_take_the_mold_friction():
    """The vertical faces of a stepped lower mold are mold surface: they carry the mold's
    slip coefficient whatever the side walls' (here there are no side walls), and with
    free-slip molds no friction at all."""
    lam = 3.0e6
    free_sides = stepped_system(lam, 0.0).A
    sticky_sides = stepped_system(lam, lam).A
    assert abs(free_sides - sticky_sides).max() == 0.0
    frictionless = stepped_system(0.0, 0.0).A
    riser = abs(free_sides - frictionless).max()
    assert riser > 0.0
    np.testing.assert_array_equal(stepped_system(0.0, lam).A.toarray(), frictionless.toarray())
