"""Two-way bundle-flow coupling on the solver's cells (smcsim.coupling.two_way): the
sampling and its exact adjoint on merged partial cells, the chains' implicit response, and
the coupled momentum solve against an independent dense reference."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from smcsim.bundles.drag import node_drag_matrices, resistance_law
from smcsim.coupling.two_way import CellBasis, ChainResponse, TwoWayOperator
from smcsim.flow.krylov import solve
from smcsim.flow.layout import Layout
from smcsim.flow.solver import FlowSolution
from smcsim.flow.stokes import assemble

ETA = 1.0e5
SPEED = 1.0e-3
SPACING = (1.0e-3, 1.0e-3, 0.5e-3)
ORIGIN = np.zeros(3)


def small_layout():
    """10 x 6 x 4 cells of 1 x 1 x 0.5 mm; the upper mold at 1.8 mm (a 0.6 open top cell)
    over x < 5 mm and at 1.7 mm beyond (its 0.4 top cell merged into the one below), the
    lower mold at 0.2 mm for y >= 4 mm (a 0.6 open bottom cell); SMC in the 8 first columns
    along x (a free front, air beyond)."""
    nx, ny, nz = 10, 6, 4
    z_edges = np.arange(nz + 1) * SPACING[2]
    z_upper = np.where(np.arange(nx)[:, None] < 5, 1.8e-3, 1.7e-3) * np.ones((nx, ny))
    fluid = np.zeros((nx, ny, nz), dtype=bool)
    fluid[:8] = True
    z_lower = np.where(np.arange(ny)[None, :] >= 4, 0.2e-3, 0.0) * np.ones((nx, ny))
    layout = Layout.build(SPACING, z_edges, z_lower, z_upper, fluid)
    assert layout.last[7, 0] == 2 and layout.last[0, 0] == 3  # merged and partial top cells
    return layout


def chains(count=5, nodes=5, seed=3, rest_length=0.78e-3):
    """``count`` straight bundles of ``nodes`` nodes, 0.8 mm segments (rest length 0.78
    mm: stretched, in tension), random in-plane directions, inside the SMC: offsets, nodes
    (N, 3) m, rest lengths (S,) m."""
    rng = np.random.default_rng(seed)
    points, rest = [], []
    for _ in range(count):
        centre = np.array([rng.uniform(2e-3, 6e-3), rng.uniform(2e-3, 4e-3),
                           rng.uniform(0.4e-3, 1.3e-3)])  # fmt: skip
        angle = rng.uniform(0, np.pi)
        p = np.array([np.cos(angle), np.sin(angle), rng.uniform(-0.1, 0.1)])
        p /= np.linalg.norm(p)
        s = (np.arange(nodes) - (nodes - 1) / 2) * 0.8e-3
        points.append(centre + s[:, None] * p)
        rest.append(np.full(nodes - 1, rest_length))
    offsets = np.arange(count + 1) * nodes
    return offsets, np.concatenate(points), np.concatenate(rest)


def response(offsets, nodes, rest, basis_viscosity, drag_scale=1.0, dt=0.01, axial=50.0):
    """The chains' response with the Tirado drag of 0.2 mm thick segments at the sampled
    paste viscosity (N,), scaled by ``drag_scale``, and bundles of ``axial`` = E A N."""
    bundles = len(offsets) - 1
    starts = np.concatenate([np.arange(a, b - 1) for a, b in itertools.pairwise(offsets)])
    e = nodes[starts + 1] - nodes[starts]
    lengths = np.linalg.norm(e, axis=1)
    drag, _ = node_drag_matrices(
        starts, e / lengths[:, None], lengths, np.full(starts.size, 1e-4), basis_viscosity,
        len(nodes), resistance_law("tirado"),
    )  # fmt: skip
    return ChainResponse(offsets, nodes, drag_scale * drag, rest, np.full(bundles, axial), dt)


def component_of_faces(layout):
    """Component (0, 1, 2) of every face unknown (n_u,)."""
    out = np.empty(layout.velocity_size, dtype=int)
    for a, index in enumerate((layout.u_index, layout.v_index, layout.w_index)):
        out[index[index >= 0]] = a
    return out


def test_sampling_is_the_solver_cell_velocity_averaged_with_volume_weights():
    """S u + s0 equals the kernel average, computed here cell by cell, of the solver's own
    cell velocities (FlowSolution.cell_fields, the mold's speed in the top cells) with the
    weights V_c exp(-9/2 r^2 / l^2) over the effective (merged) cells' centres; a point
    outside the SMC samples nothing."""
    layout = small_layout()
    _, nodes, _ = chains()
    near_molds = [[2.5e-3, 4.5e-3, 1.7e-3], [2.5e-3, 4.5e-3, 1.5e-3], [6.5e-3, 1.5e-3, 0.05e-3]]
    nodes = np.vstack([nodes, near_molds, [[9.5e-3, 3e-3, 1e-3]]])  # partial cells; air
    radius = 1.2e-3
    basis = CellBasis.build(layout, ORIGIN, nodes, radius, wall_speed=SPEED)
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=SPEED)
    u = np.random.default_rng(0).normal(size=layout.velocity_size)
    solution = FlowSolution(layout, system, u, np.zeros(layout.pressure_size), 0.0, [],
                            np.full(layout.shape, ETA), 1)  # fmt: skip
    cells = solution.cell_fields()["velocity"]
    ii, jj, kk = np.nonzero(layout.fluid)
    centres = np.stack([(ii + 0.5) * SPACING[0], (jj + 0.5) * SPACING[1],
                        0.5 * (layout.top + layout.bottom)[ii, jj, kk]], axis=1)  # fmt: skip
    lengths = np.maximum(radius, np.array(SPACING))
    expected = np.zeros((len(nodes), 3))
    for n, x in enumerate(nodes):
        d2 = (((centres - x) / lengths) ** 2).sum(axis=1)
        w = np.where(d2 <= 1.0, layout.volume[ii, jj, kk] * np.exp(-4.5 * d2), 0.0)
        if w.sum() > 0:
            expected[n] = (w[:, None] * cells[ii, jj, kk]).sum(axis=0) / w.sum()
    np.testing.assert_allclose(basis.sample(u), expected, rtol=1e-12, atol=1e-14)
    assert basis.weight_sum[-1] == 0.0 and np.all(basis.weight_sum[:-1] > 0)
    np.testing.assert_allclose(np.asarray(basis.weights.sum(axis=1)).ravel()[:-1], 1.0)


def test_spreading_is_the_exact_adjoint_and_conserves_momentum():
    """u . (S^T F) = (S u) . F to rounding for any u and F; the face forces per component
    plus what the cells pass to the walls equal minus the sum of the bundle forces (1e-12),
    and the upper mold receives half the z force of the cells under it."""
    layout = small_layout()
    _, nodes, _ = chains()
    basis = CellBasis.build(layout, ORIGIN, nodes, 1.2e-3, wall_speed=SPEED)
    rng = np.random.default_rng(1)
    for _ in range(3):
        u = rng.normal(size=layout.velocity_size)
        F = rng.normal(size=(basis.size, 3))
        lhs = -u @ basis.spread(F)
        rhs = ((basis.sample(u) - basis.offset) * F).sum()
        assert lhs == pytest.approx(rhs, rel=1e-13)
    faces = basis.spread(F)
    component = component_of_faces(layout)
    total = np.array([faces[component == a].sum() for a in range(3)]) + basis.wall_forces(F)
    np.testing.assert_allclose(total, -F.sum(axis=0), rtol=1e-12)
    cells = basis.cell_forces(F)
    top = layout.pressure_index[layout.fluid & (np.arange(4) == layout.last[..., None])]
    assert basis.upper_mold_force(F) == pytest.approx(0.5 * cells[top, 2].sum(), rel=1e-12)


def dense_stiffness(response_: ChainResponse):
    """D + K (3N, 3N) assembled here from its definition: the node drag blocks plus
    k_s p_s p_s (k_s = dt E A / l0) on the segment's two diagonal and off-diagonal blocks."""
    n = len(response_.nodes)
    M = np.zeros((3 * n, 3 * n))
    for a in range(n):
        M[3 * a : 3 * a + 3, 3 * a : 3 * a + 3] = response_.drag[a]
    segment = 0
    for b, (first, end) in enumerate(itertools.pairwise(response_.offsets)):
        for a in range(first, end - 1):
            e = response_.nodes[a + 1] - response_.nodes[a]
            p = e / np.linalg.norm(e)
            k = response_.dt * response_.axial_stiffness[b] / response_.rest_length[segment]
            block = k * np.outer(p, p)
            for i, j, sign in ((a, a, 1), (a + 1, a + 1, 1), (a, a + 1, -1), (a + 1, a, -1)):
                M[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] += sign * block
            segment += 1
    return M


def test_chain_response_is_symmetric_positive_and_free_for_rigid_motion():
    """C = D - D (D + K)^-1 D from the chain solves equals the dense reference built from
    the definition of D and K (1e-10); it is symmetric positive semi-definite, zero for a
    rigid translation and a rigid rotation of every chain (1e-10 of D x) and positive for
    stretching along a bundle."""
    offsets, nodes, rest = chains()
    chain = response(offsets, nodes, rest, np.full(len(nodes), ETA))
    n = len(nodes)
    columns = np.column_stack([chain.apply(np.eye(1, 3 * n, k).reshape(n, 3)).ravel()
                               for k in range(3 * n)])  # fmt: skip
    D = np.zeros((3 * n, 3 * n))
    for a in range(n):
        D[3 * a : 3 * a + 3, 3 * a : 3 * a + 3] = chain.drag[a]
    reference = D - D @ np.linalg.solve(dense_stiffness(chain), D)
    scale = np.abs(D).max()
    np.testing.assert_allclose(columns, reference, atol=1e-10 * scale)
    np.testing.assert_allclose(columns, columns.T, atol=1e-10 * scale)
    assert np.linalg.eigvalsh(0.5 * (columns + columns.T)).min() > -1e-10 * scale
    translation = np.tile([1.0e-3, -2.0e-3, 0.5e-3], (n, 1))
    omega = np.array([0.3, -0.2, 1.0])
    rotation = np.cross(omega, nodes - nodes.mean(axis=0))
    for x in (translation, rotation):
        assert np.abs(chain.apply(x)).max() < 1e-10 * np.abs(chain.dragged(x)).max()
    first = slice(offsets[0], offsets[1])
    stretch = np.zeros((n, 3))
    stretch[first] = nodes[first] - nodes[first].mean(axis=0)
    assert (stretch * chain.apply(stretch)).sum() > 0.1 * (stretch * chain.dragged(stretch)).sum()


def coupled_problem(drag_scale=1.0, axial=50.0, rest_length=0.78e-3):
    layout = small_layout()
    offsets, nodes, rest = chains(rest_length=rest_length)
    basis = CellBasis.build(layout, ORIGIN, nodes, 1.2e-3, wall_speed=SPEED)
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=SPEED, slip_top=3e6,
                      slip_bottom=3e6)  # fmt: skip
    viscosity = basis.sample_cells(np.full(layout.pressure_size, ETA))
    chain = response(offsets, nodes, rest, viscosity, drag_scale, axial=axial)
    return layout, basis, system, TwoWayOperator(basis, chain)


def test_implicit_coupling_matches_a_dense_reference_and_balances_momentum():
    """The coupled solve (A + S^T C S) u + B^T p = f - S^T F(0), by GMRES with the
    bundle operator matrix-free, equals the direct solve of the system assembled here with
    the dense C of the definition (1e-7); after it the drag on the bundles, spread back,
    is the bundle force of the solve (1e-10), and the power the fluid gives the bundles,
    -u . S^T F, equals the drag dissipation (u_n - v_n) D (u_n - v_n) plus the truss
    power v K v (1e-9)."""
    _, basis, system, operator = coupled_problem()
    coupled = replace(system, f=system.f + operator.force())
    u, p, report, _ = solve(coupled, extra=operator, rtol=1e-11, maxiter=800)
    chain = operator.chains
    D = np.zeros((3 * basis.size,) * 2)
    for a in range(basis.size):
        D[3 * a : 3 * a + 3, 3 * a : 3 * a + 3] = chain.drag[a]
    C = D - D @ np.linalg.solve(dense_stiffness(chain), D)
    S = basis.matrix.toarray()
    dense = replace(coupled, A=coupled.A + S.T @ C @ S)
    u_ref, p_ref, _, _ = solve(dense, method="direct")
    assert np.abs(u - u_ref).max() < 1e-7 * np.abs(u_ref).max()
    assert np.abs(p - p_ref).max() < 1e-7 * np.abs(p_ref).max()
    u_direct, _, _, _ = solve(coupled, extra=operator, method="direct")
    assert np.abs(u_direct - u_ref).max() < 1e-9 * np.abs(u_ref).max()
    v, F = chain.drag_forces(basis.sample(u), np.zeros((basis.size, 3)))
    np.testing.assert_allclose(basis.spread(F), operator.force() - operator.matvec(u),
                               atol=1e-10 * np.abs(operator.force()).max())  # fmt: skip
    relative = basis.sample(u) - v
    dissipation = (relative * chain.dragged(relative)).sum()
    truss = (v * (chain.dragged(basis.sample(u)) - chain.dragged(v))).sum()  # v K v
    power = (basis.sample(u) * F).sum()
    assert power == pytest.approx(dissipation + truss, rel=1e-9)
    assert report.iterations > 0


def test_press_power_equals_the_dissipation_of_paste_and_bundles():
    """Bundles at their rest length (no truss force): the press force, the paste's
    (:meth:`StokesSystem.upper_mold_force`) plus what the bundles' reaction passes to the
    upper mold (:meth:`CellBasis.upper_mold_force`), times the closing speed, equals the
    paste's dissipation plus the bundles' (drag and truss, ``x . C x`` with ``x`` the fluid
    velocity at the nodes) to 1e-9; the bundles raise the force."""
    _, basis, system, operator = coupled_problem(drag_scale=5.0, rest_length=0.8e-3)
    coupled = replace(system, f=system.f + operator.force())
    u, p, _, _ = solve(coupled, extra=operator, method="direct")
    x = basis.sample(u)
    _, F = operator.chains.drag_forces(x, np.zeros((basis.size, 3)))
    force = system.upper_mold_force(u, p) + basis.upper_mold_force(F)
    dissipation = system.dissipation(u) + (x * operator.chains.apply(x)).sum()
    assert force * SPEED == pytest.approx(dissipation, rel=1e-9)
    u0, p0, _, _ = solve(system, method="direct")
    assert force > system.upper_mold_force(u0, p0) * (1 + 1e-3)


def lagged(system, operator, iterations):
    """The lagged coupling: solve the paste with the bundle force of the previous iterate.
    Returns the iterates' changes max |u_k+1 - u_k| and the last iterate."""
    u = np.zeros(system.layout.velocity_size)
    changes = []
    for _ in range(iterations):
        _, F = operator.chains.drag_forces(
            operator.basis.sample(u), np.zeros((operator.basis.size, 3))
        )
        lagged_system = replace(system, f=system.f + operator.basis.spread(F))
        new, _, _, _ = solve(lagged_system, method="direct")
        changes.append(np.abs(new - u).max())
        u = new
    return np.array(changes), u


@pytest.mark.parametrize("drag_scale", [0.02, 20.0])
def test_lagged_coupling_converges_only_when_dilute(drag_scale):
    """Glass bundles (E A = 2300 N). Dilute (drag scaled by 0.02): the lagged fixed point
    converges to the implicit solution (1e-8). Dense (drag x 20, as 20 times the bundles):
    its changes grow by more than 100 in 8 iterations (measured: x 1900), while the
    implicit solve converges, by GMRES with the paste's preconditioner too (the notes'
    contraction factor of order eta_fiber / eta)."""
    _, _, system, operator = coupled_problem(drag_scale, axial=2300.0)
    coupled = replace(system, f=system.f + operator.force())
    u, _, _, _ = solve(coupled, extra=operator, method="direct")
    changes, u_lagged = lagged(system, operator, 30 if drag_scale < 1 else 8)
    if drag_scale < 1:
        assert changes[-1] < 1e-8 * changes[0]
        assert np.abs(u_lagged - u).max() < 1e-8 * np.abs(u).max()
    else:
        assert changes[-1] > 100 * changes[0]
        u_krylov, _, report, _ = solve(coupled, extra=operator, rtol=1e-10, maxiter=2000)
        assert np.abs(u_krylov - u).max() < 1e-6 * np.abs(u).max()
        assert report.iterations < 2000


def test_macroscopic_viscosity_of_aligned_bundles():
    """Bundles along x through the lower row of cells, one per (y, z = 0) row, 6 mm long in
    6 elements of 5e-8 m^2 on a 1 mm grid: every lower cell holds f = 0.05 with A = e_x e_x
    and gets the fiber viscosity of :func:`viscosity_tensor` with those, rp = L / d_e and
    the IBOF A4 (1e-12); the upper cells, without fiber, get none."""
    from smcsim.bundles.data import Bundles
    from smcsim.coupling.two_way import macroscopic_viscosity
    from smcsim.flow.stokes import fiber_viscosity_matrix
    from smcsim.geometry.grid import CartesianGrid
    from smcsim.orientation import closure
    from smcsim.rheology.suspension import viscosity_tensor

    shape, spacing = (6, 4, 2), (1e-3, 1e-3, 1e-3)
    grid = CartesianGrid(origin=(0.0, 0.0, 0.0), spacing=spacing, shape=shape)
    layout = Layout.build(spacing, np.arange(3) * 1e-3, np.zeros((6, 4)), np.full((6, 4), 2e-3),
                          np.ones(shape, dtype=bool))  # fmt: skip
    x = np.arange(7) * 1e-3
    nodes = np.concatenate([np.column_stack([x, np.full(7, (j + 0.5) * 1e-3), np.full(7, 0.5e-3)])
                            for j in range(4)])  # fmt: skip
    area = 5e-8
    bundles = Bundles(nodes=nodes, offsets=np.arange(5) * 7, rest_length=np.full(24, 1e-3),
                      width=np.sqrt(4 * area / np.pi), thickness=np.sqrt(4 * area / np.pi),
                      area=area, youngs_modulus=72e9)  # fmt: skip
    eta = np.full(shape, ETA)
    fiber = macroscopic_viscosity(layout, grid, bundles, nodes, eta)
    A = np.zeros((1, 3, 3))
    A[0, 0, 0] = 1.0
    V = viscosity_tensor(A, closure("ibof")(A), viscosity=np.array([ETA]),
                         volume_fraction=np.array([0.05]),
                         aspect_ratio=6e-3 / np.sqrt(4 * area / np.pi),
                         suspension="shaqfeh_fredrickson")  # fmt: skip
    expected = fiber_viscosity_matrix(V, np.array([ETA]))[0]
    np.testing.assert_allclose(fiber[:, :, 0], np.broadcast_to(expected, (6, 4, 6, 6)),
                               rtol=1e-12, atol=1e-12 * np.abs(expected).max())  # fmt: skip
    assert not fiber[:, :, 1].any()


def test_picard_iterations_take_the_coupling_hook():
    """``picard_solve(coupling=...)`` (the hook :class:`FlowSolver` passes the coupled
    model's operator through) adds the bundles' operator and force (here with tension in
    the chains, so that their force is not small) and gives the coupled direct solution
    (1e-8); the result keeps the operator."""
    from smcsim.flow.momentum import WarmStart, picard_solve
    from smcsim.rheology.friction import friction_law

    layout, _, system, operator = coupled_problem()
    coupled = replace(system, f=system.f + operator.force())
    u_ref, p_ref, _, _ = solve(coupled, extra=operator, method="direct")
    assert np.abs(operator.force()).max() > 1e-3 * np.abs(coupled.f).max()
    result = picard_solve(
        layout, SPEED, np.full(layout.shape, 300.0), viscosity=lambda T, rate: np.full_like(T, ETA),
        friction=friction_law("hydrodynamic", coefficient=3e6),
        side_friction=friction_law("free_slip"), body_force=None, fiber_viscosity=None,
        outflow=None, compressibility=None, eos_pressure=None, rtol=1e-12, method="direct",
        tolerance=1e-6, iterations=3, warm=WarmStart(),
        coupling=lambda layout_, eta, speed: operator,
    )  # fmt: skip
    assert result.extra is operator
    assert np.abs(result.u - u_ref).max() < 1e-8 * np.abs(u_ref).max()
    assert np.abs(result.p - p_ref).max() < 1e-8 * np.abs(p_ref).max()


def test_stored_chain_elimination_equals_the_chain_solve():
    """ChainFactors (the elimination of D + K done once, applied in every Krylov product)
    gives exactly the numbers of solve_chains(tension=False) for random chains, drags and
    right-hand sides, and is linear."""
    from smcsim.bundles.chains import ChainFactors, solve_chains

    rng = np.random.default_rng(0)
    offsets = np.array([0, 5, 9, 15, 16])  # the last bundle: one node, no segment
    nodes = np.cumsum(rng.normal(size=(16, 3)) * 1e-3, axis=0)
    rest = np.concatenate([0.97 * np.linalg.norm(np.diff(nodes[a:b], axis=0), axis=1)
                           for a, b in itertools.pairwise(offsets)])  # fmt: skip
    M = rng.normal(size=(16, 3, 3))
    drag = np.einsum("nij,nkj->nik", M, M) + np.eye(3)
    axial = np.array([50.0, 2300.0, 10.0, 1.0])
    factors = ChainFactors(offsets, nodes, drag, rest, axial, 0.01)
    for _ in range(3):
        rhs = rng.normal(size=(16, 3))
        reference = solve_chains(offsets, nodes, drag, rhs, rest, axial, 0.01, tension=False)
        np.testing.assert_array_equal(factors.solve(rhs), reference)
    a, b = rng.normal(size=(2, 16, 3))
    np.testing.assert_allclose(
        factors.solve(2 * a + b),
        2 * factors.solve(a) + factors.solve(b),
        rtol=1e-12,
        atol=1e-12 * np.abs(factors.solve(a)).max(),
    )


def dense_pair_operator(coupling, n):
    """L (3N, 3N) assembled here from its definition: per pair sum_kl w_k w_l B on the
    blocks of its nodes, B = c_t (I - n n) + c_n n n."""
    L = np.zeros((3 * n, 3 * n))
    for q in range(len(coupling.weights)):
        normal = coupling.normal[q]
        B = (coupling.tangential[q] * (np.eye(3) - np.outer(normal, normal))
             + coupling.normal_coefficient[q] * np.outer(normal, normal))  # fmt: skip
        for k in range(4):
            for m in range(4):
                a, b = coupling.nodes[q, k], coupling.nodes[q, m]
                L[3 * a : 3 * a + 3, 3 * b : 3 * b + 3] += (
                    coupling.weights[q, k] * coupling.weights[q, m] * B
                )
    return L


def test_implicit_contacts_in_the_coupled_solve_match_a_dense_reference_and_balance_power():
    """The five chains lubricating and touching each other (implicit contacts of 0.4 mm
    thick segments: 18 pairs within three thicknesses, 3 touching; the last velocities
    random): the coupled GMRES with
    C = D - D (D + K + L)^-1 D matrix-free equals the direct solve with the dense C built
    here from the definitions of D, K and L (1e-7); the power the fluid gives the bundles
    equals their drag dissipation plus truss and contact dissipation v (K + L) v minus the
    work v . F of the penalty forces (1e-9); the contacts raise the bundles' force."""
    from smcsim.bundles.contacts import ContactLaw, contact_couplings

    _layout, basis, system, plain = coupled_problem(rest_length=0.8e-3)
    chain = plain.chains
    offsets, nodes = chain.offsets, chain.nodes
    starts = np.concatenate([np.arange(a, b - 1) for a, b in itertools.pairwise(offsets)])
    owner = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets) - 1)
    i, j = np.triu_indices(len(starts), k=1)
    pairs = np.column_stack([i, j])[owner[i] != owner[j]]
    last = 1e-4 * np.random.default_rng(4).normal(size=nodes.shape)
    segments = len(starts)
    coupling = contact_couplings(
        nodes, last, starts, owner, np.full(segments, 0.6e-3), np.full(segments, 0.4e-3),
        np.full(segments, ETA), pairs, ContactLaw(interaction_range=3.0), chain.dt,
    )  # fmt: skip
    assert coupling.pair_count > coupling.touching_pairs >= 3
    operator = TwoWayOperator(basis, replace(chain, contacts=coupling))
    coupled = replace(system, f=system.f + operator.force())
    u, p, _, _ = solve(coupled, extra=operator, rtol=1e-11, maxiter=800)
    n = basis.size
    D = np.zeros((3 * n, 3 * n))
    for a in range(n):
        D[3 * a : 3 * a + 3, 3 * a : 3 * a + 3] = chain.drag[a]
    A_b = dense_stiffness(chain) + dense_pair_operator(coupling, n)
    C = D - D @ np.linalg.solve(A_b, D)
    S = basis.matrix.toarray()
    # the reference right-hand side: the drag of the chains pushed by the penalty forces
    # alone at u = 0 (the walls' s0 included), from the dense system
    x0 = basis.offset.ravel()
    v0 = np.linalg.solve(A_b, D @ x0 + coupling.forces.ravel())
    F0 = (D @ (x0 - v0)).reshape(n, 3)
    dense = replace(system, f=system.f + basis.spread(F0), A=system.A + S.T @ C @ S)
    u_ref, p_ref, _, _ = solve(dense, method="direct")
    assert np.abs(u - u_ref).max() < 1e-7 * np.abs(u_ref).max()
    assert np.abs(p - p_ref).max() < 1e-7 * np.abs(p_ref).max()
    x = basis.sample(u)
    v, F = operator.chains.drag_forces(x, np.zeros((n, 3)))
    relative = x - v
    dissipation = (relative * chain.dragged(relative)).sum()
    truss_contacts = v.ravel() @ (A_b - D) @ v.ravel()
    power = (x * F).sum()
    assert power == pytest.approx(dissipation + truss_contacts - (v * coupling.forces).sum(),
                                  rel=1e-9)  # fmt: skip
    u_plain, _, _, _ = solve(replace(system, f=system.f + plain.force()), extra=plain,
                             method="direct")  # fmt: skip
    assert np.abs(basis.upper_mold_force(F)) > 0.0
    assert (x * F).sum() > (basis.sample(u_plain) * plain.drag(u_plain)[1]).sum()
