"""UD patch model: membrane elements, ply law with damage, solver, single-element and
bias-extension verification (thesis chapter 6, 7.2; physics.md section 6)."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.patches import (
    Constraint,
    MatrixProperties,
    MembraneElements,
    PatchMaterial,
    PatchMesh,
    PatchModel,
    TimeTable,
    element_fields,
    from_meshio,
    rectangle,
)
from smcsim.patches.constraints import ConstrainedBasis
from smcsim.patches.material import ply_stress

# The single element of thesis 6.2 with the inferred generic parameters
# (patch_single_element.toml): E = 10 GPa, Y22 = 500 MPa, l_c = 1 mm, t = 0.1 mm.
MODULUS, STRENGTH, SIZE, THICKNESS = 1.0e10, 5.0e8, 1.0e-3, 1.0e-4


def generic_material(fracture_energy: float, **changes) -> PatchMaterial:
    matrix = MatrixProperties(
        modulus=(MODULUS, MODULUS), shear_modulus=(5e9, 5e9), viscosity=(0.0, 0.0),
        tensile_strength=(STRENGTH, STRENGTH), shear_strength=(3e8, 3e8),
        fracture_energy=fracture_energy,
    )  # fmt: skip
    return PatchMaterial(thickness=THICKNESS, matrix=matrix, stitching=None, **changes)


def single_element(material: PatchMaterial, peak: float, times, factors, steps: int):
    """Load the element transverse to its fibers (along y) following the table; returns
    the nominal strain u/L, the nominal stress F/(width t) and the damage per step."""
    mesh = rectangle(SIZE, SIZE, 1, 1, fiber_angle=0.0)
    top = mesh.node_set("top")
    constraints = [
        Constraint(mesh.node_set("bottom"), (0, 1, 0)),
        Constraint(mesh.node_set("left"), (1, 0, 0)),
        Constraint(top, (0, 1, 0), amplitude=peak, table=TimeTable(times, factors)),
    ]
    model = PatchModel(mesh, material, constraints)
    state, rows = model.initial_state(), [(0.0, 0.0, 0.0)]
    for _ in range(steps):
        state, _ = model.step(state, times[-1] / steps)
        stretch = state.positions[top, 1].mean() / SIZE - 1.0
        stress = model.reaction(state, top, (0, 1, 0)) / (SIZE * THICKNESS)
        rows.append((stretch, stress, state.damage[..., 0].max()))
    return np.array(rows).T


# --- elements -------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["quad", "triangle"])
def test_membrane_forces_and_tangent_are_the_energy_derivatives(kind):
    """For the energy ``U = sum w e.D.e / 2`` the forces equal dU/dx and the tangent the
    derivative of the forces (central differences), and the tangent is symmetric."""
    rng = np.random.default_rng(3)
    mesh = rectangle(2e-3, 1e-3, 2, 2, kind=kind, fiber_angle=30.0)
    elements = MembraneElements.build(mesh)
    moduli = np.array([[3.0, 1.0, 0.2], [1.0, 2.0, 0.1], [0.2, 0.1, 0.7]]) * 1e3
    assert elements.areas.sum() == pytest.approx(2e-6, rel=1e-12)

    def energy(x):
        e = MembraneElements.green_strains(elements.deformation_gradients(x))
        return 0.5 * np.einsum("eq,eqv,vw,eqw->", elements.weights, e, moduli, e)

    def forces(x):
        f = elements.deformation_gradients(x)
        return elements.internal_forces(f, MembraneElements.green_strains(f) @ moduli)

    x = mesh.nodes + 1e-4 * rng.standard_normal(mesh.nodes.shape)
    h = 1e-9
    gradient = np.zeros(x.size)
    columns = np.zeros((x.size, x.size))
    for i in range(x.size):
        plus, minus = x.copy(), x.copy()
        plus.flat[i] += h
        minus.flat[i] -= h
        gradient[i] = (energy(plus) - energy(minus)) / (2 * h)
        columns[:, i] = (forces(plus) - forces(minus)).ravel() / (2 * h)
    f = forces(x)
    assert np.abs(f.ravel() - gradient).max() < 1e-8 * np.abs(f).max()
    deformation = elements.deformation_gradients(x)
    stiffness = elements.tangent(
        deformation,
        MembraneElements.green_strains(deformation) @ moduli,
        np.broadcast_to(moduli, (*deformation.shape[:2], 3, 3)),
    ).toarray()
    assert np.abs(stiffness - columns).max() < 1e-8 * np.abs(stiffness).max()
    assert np.abs(stiffness - stiffness.T).max() < 1e-12 * np.abs(stiffness).max()


def rotation(angle_x, angle_z):
    cx, sx, cz, sz = np.cos(angle_x), np.sin(angle_x), np.cos(angle_z), np.sin(angle_z)
    return np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]) @ np.array(
        [[1, 0, 0], [0, cx, -sx], [0, sx, cx]]
    )


def test_rigid_motion_produces_no_strain_and_no_stress():
    mesh = rectangle(3e-3, 2e-3, 3, 2, fiber_angle=20.0)
    model = PatchModel(mesh, PatchMaterial(), [], planar=False)
    moved = mesh.nodes @ rotation(0.7, 2.1).T + np.array([1e-3, -2e-3, 5e-4])
    forces, stress, damage, strain, _, _ = model.evaluate(moved, model.initial_state(), 0.1)
    assert np.abs(strain).max() < 1e-12
    assert np.abs(stress).max() < 1e-12 * 1e9
    assert np.abs(forces).max() < 1e-9
    assert np.all(damage == 0.0)


def test_rotating_a_stressed_patch_rotates_its_cauchy_stress_and_keeps_its_damage():
    """Objectivity: x -> R x leaves E, S and D unchanged and gives sigma -> R sigma R^T."""
    mesh = rectangle(2e-3, 2e-3, 2, 2, fiber_angle=35.0)
    material = PatchMaterial(matrix=MatrixProperties(fracture_energy=1e4))
    model = PatchModel(mesh, material, [], planar=False)
    deformation = np.array([[1.04, 0.03, 0.0], [0.05, 1.06, 0.0], [0.0, 0.0, 1.0]])
    stretched = mesh.nodes @ deformation.T
    first = model.evaluate(stretched, model.initial_state(), 1.0)
    assert first[2].max() > 0.1  # the matrix is damaged
    turn = rotation(0.4, 1.3)
    second = model.evaluate(stretched @ turn.T, model.initial_state(), 1.0)
    for a, b in ((first[1], second[1]), (first[2], second[2]), (first[3], second[3])):
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9 * np.abs(a).max())
    state = model.initial_state()

    def cauchy(positions, result):
        snapshot = type(state)(1.0, positions, result[3], result[2], result[1], result[0])
        return element_fields(model, snapshot)["cauchy_stress_Pa"]

    expected = turn @ cauchy(stretched, first) @ turn.T
    np.testing.assert_allclose(cauchy(stretched @ turn.T, second), expected, atol=1e-6 * 1e7)


# --- single element (thesis 6.2, Fig. 6.4) ----------------------------------------


def test_single_element_rises_with_the_transverse_modulus_to_the_strength():
    """Before damage the St. Venant-Kirchhoff element gives exactly
    ``F / A0 = (1 + eps) E (eps + eps^2 / 2)``; damage starts where S22 = Y22."""
    strain, stress, damage = single_element(
        generic_material(25e3), 1e-4, (0.0, 1.0), (0.0, 0.8), steps=160
    )
    elastic = damage == 0.0
    green = strain + 0.5 * strain**2
    np.testing.assert_allclose(
        stress[elastic], (1 + strain[elastic]) * MODULUS * green[elastic], rtol=1e-9, atol=1.0
    )
    onset = green[np.flatnonzero(damage > 0.0)[0]]
    assert green[elastic].max() <= STRENGTH / MODULUS < onset


@pytest.mark.parametrize("energy", [25e3, 50e3])
def test_single_element_dissipates_its_fracture_energy(energy):
    """Loaded to complete failure, the work per crack area (width x thickness) is the
    fracture energy W within 2 %; the softening slope is -E for W = 25 (delta_f =
    2 delta_0) and -E/3 for W = 50 (delta_f = 4 delta_0), as Fig. 6.4 describes."""
    material = generic_material(energy, max_damage=1.0)
    strain, stress, damage = single_element(material, 3e-4, (0.0, 1.0), (0.0, 1.0), steps=1500)
    work = np.trapezoid(stress, strain) * SIZE  # J per m^2 of crack
    assert damage[-1] == 1.0 and abs(stress[-1]) < 1e-6 * STRENGTH
    assert work == pytest.approx(energy, rel=0.02)
    green = strain + 0.5 * strain**2
    softening = (damage > 0.05) & (damage < 0.95)
    second_pk = stress[softening] / (1 + strain[softening])
    slope = np.polyfit(green[softening], second_pk, 1)[0]
    onset = STRENGTH / MODULUS * SIZE
    expected = -STRENGTH / (2 * energy / STRENGTH - onset) * SIZE
    assert slope == pytest.approx(expected, rel=0.01)


def test_single_element_fails_suddenly_when_the_fracture_energy_equals_the_onset_energy():
    """W = Y^2 l_c / (2 E) = 12.5 mJ/mm^2: the stress drops from the strength to zero
    within one step."""
    assert STRENGTH**2 * SIZE / (2 * MODULUS) == pytest.approx(12.5e3)
    _strain, stress, damage = single_element(
        generic_material(12.5e3, max_damage=1.0), 1e-4, (0.0, 1.0), (0.0, 0.8), steps=400
    )
    peak = int(np.argmax(stress))
    assert stress[peak] > 0.99 * STRENGTH
    assert np.all(np.abs(stress[peak + 1 :]) < 1e-9 * STRENGTH)
    assert damage[peak + 1] == 1.0


def test_unloading_follows_the_secant_and_reloading_retraces_it():
    """After partial damage D the element unloads and reloads on S = (1 - D) E E22 and
    only softens again beyond its previous maximum; D never decreases."""
    times, factors = (0.0, 1.0, 2.0, 3.0, 3.5), (0.0, 0.8, 0.1, 0.8, 0.9)
    strain, stress, damage = single_element(generic_material(50e3), 1e-4, times, factors, steps=700)
    assert np.all(np.diff(damage) >= 0.0)
    green = strain + 0.5 * strain**2
    second_pk = stress / (1 + strain)
    t = np.linspace(0.0, 3.5, 701)
    reached = damage[np.argmin(np.abs(t - 1.0))]
    assert 0.3 < reached < 0.7
    cycle = (t > 1.0) & (t <= 3.0)
    np.testing.assert_allclose(damage[cycle], reached)
    np.testing.assert_allclose(
        second_pk[cycle], (1 - reached) * MODULUS * green[cycle], rtol=1e-8, atol=1.0
    )
    assert damage[-1] > reached  # loading past the old maximum damages further


# --- viscosity, temperature ---------------------------------------------------------


def test_viscous_stress_is_the_pull_back_of_two_eta_d():
    """Uniaxial stretch lambda(t): ``S_v = 2 eta C^-1 E_dot C^-1`` gives the Cauchy stress
    ``2 eta D / J`` with D = lambda_dot / lambda and J = lambda (6.4)."""
    material = PatchMaterial(stitching=None, carbon={"modulus": 1e3})
    props = material.properties(np.array([293.15]))
    props = {k: v for k, v in props.items()} | {"matrix_modulus": np.array([1e-3])}
    props["shear_modulus"] = np.array([1e-3])
    stretch, rate, dt = 1.3, 0.2, 1e-7
    strain = np.array([[0.5 * (stretch**2 - 1), 0.0, 0.0]])
    before = np.array([[0.5 * ((stretch - rate * dt) ** 2 - 1), 0.0, 0.0]])
    stress, _, _ = ply_stress(strain, before, dt, np.zeros((1, 2)), props, np.array([1e-3]))
    cauchy = stretch**2 * stress[0, 0] / stretch
    eta = props["viscosity"][0]
    expected = 2 * eta * (rate / stretch) / stretch
    elastic = stretch * (1e3 + 1e-3) * strain[0, 0]  # the tiny elastic parts
    assert cauchy - elastic == pytest.approx(expected, rel=1e-5)


def test_rate_dependence_vanishes_as_the_rate_goes_to_zero():
    """The same stretch at 1, 1/10 and 1/100 of a rate: the force above the purely
    elastic one scales with the rate (viscous, linear) and vanishes with it."""
    excess = []
    for duration in (1.0, 10.0, 100.0):
        forces = []
        for viscosity in ((2e9, 2e9), (0.0, 0.0)):
            material = PatchMaterial(
                stitching=None, matrix=MatrixProperties(viscosity=viscosity, fracture_energy=1e4)
            )
            mesh = rectangle(1e-3, 1e-3, 1, 1, fiber_angle=0.0)
            top = mesh.node_set("top")
            constraints = [
                Constraint(mesh.node_set("bottom"), (0, 1, 0)),
                Constraint(mesh.node_set("left"), (1, 0, 0)),
                Constraint(top, (0, 1, 0), 5e-6, TimeTable((0.0, duration), (0.0, 1.0))),
            ]
            model = PatchModel(mesh, material, constraints)
            state = model.initial_state()
            for _ in range(10):
                state, _ = model.step(state, duration / 10)
            forces.append(model.reaction(state, top, (0, 1, 0)))
        excess.append(forces[0] - forces[1])
    assert excess[0] > 0.0
    assert excess[1] == pytest.approx(excess[0] / 10, rel=1e-3)
    assert excess[2] == pytest.approx(excess[0] / 100, rel=1e-3)


def test_matrix_properties_are_linear_in_temperature_between_20_and_80_c():
    material = PatchMaterial()
    props = material.properties(np.array([273.15, 293.15, 323.15, 353.15, 373.15]))
    np.testing.assert_allclose(props["matrix_modulus"], [1e9, 1e9, 5.5e8, 1e8, 1e8])
    np.testing.assert_allclose(props["tensile_strength"], [16e6, 16e6, 8.8e6, 1.6e6, 1.6e6])
    np.testing.assert_allclose(props["yarn_modulus"], 0.3e9)  # temperature independent
    np.testing.assert_allclose(props["carbon_modulus"], 14e9)


def test_the_stitching_yarn_carries_tension_only_and_fails_at_its_strength():
    material = PatchMaterial(matrix=MatrixProperties(fracture_energy=1e5))
    props = material.properties(np.full(3, 293.15))
    props["matrix_modulus"] = props["shear_modulus"] = np.full(3, 1e-6)
    strain = np.array([[0.0, -0.01, 0.0], [0.0, 0.005, 0.0], [0.0, 0.02, 0.0]])
    stress, damage, _ = ply_stress(strain, strain, 1.0, np.zeros((3, 2)), props, np.full(3, 4e-3))
    assert abs(stress[0, 1]) < 1e-3
    assert stress[1, 1] == pytest.approx(0.3e9 * 0.005, rel=1e-6)
    assert damage[1, 1] == 0.0 and damage[2, 1] > 0.0  # 3 MPa at E22 = 0.01


# --- bias extension (thesis 7.2.4, Figs. 7.21 - 7.23) -----------------------------


def bias_force(nx: int, displacement: float = 2e-4, clamp: float = 0.01) -> float:
    """Elastic force of a 160 x 80 mm bias-extension specimen with clamps of ``clamp``
    held along the 45 degree rovings, at a small clamp displacement."""
    length, width = 0.16, 0.08
    mesh = rectangle(length, width, nx, nx // 2, fiber_angle=45.0)
    lower = mesh.nodes_in_box((0, 0), (clamp, width))
    upper = mesh.nodes_in_box((length - clamp, 0), (length, width))
    fiber = (np.sqrt(0.5), np.sqrt(0.5), 0.0)
    constraints = [
        Constraint(lower, fiber),
        Constraint(upper, fiber, displacement * fiber[0]),
        Constraint(np.intersect1d(lower, mesh.node_set("bottom")), (0, 1, 0)),
        Constraint(np.intersect1d(upper, mesh.node_set("top")), (0, 1, 0)),
    ]
    material = PatchMaterial(matrix=MatrixProperties(viscosity=(0.0, 0.0), fracture_energy=1e4))
    model = PatchModel(mesh, material, constraints)
    state, _ = model.step(model.initial_state(), 1.0)
    assert state.damage.max() == 0.0
    return model.reaction(state, upper, (1, 0, 0))


def test_bias_extension_force_converges_with_the_mesh_at_small_strain():
    """Halving the elements twice (10, 5, 2.5 mm): the differences shrink with an
    observed order > 1 (measured 1.43: the clamp corners are singular; forces 32.8,
    28.3, 26.6 N, Richardson estimate 25.6 N, so the 2.5 mm mesh is 3.8 % stiff)."""
    coarse, medium, fine = (bias_force(nx) for nx in (16, 32, 64))
    assert coarse > medium > fine > 0.0
    order = np.log2((coarse - medium) / (medium - fine))
    assert order > 1.0


# --- constraints, meshes, bad input ---------------------------------------------------


def test_oblique_constraints_prescribe_the_motion_along_their_directions():
    oblique = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    constraints = [
        Constraint([0, 2], tuple(oblique), 3e-3, TimeTable((0.0, 2.0), (0.0, 1.0))),
        Constraint([2], (0.0, 0.0, 1.0), -1e-3),
    ]
    basis = ConstrainedBasis(3, constraints)
    rotated = np.zeros(9)
    rotated[basis.prescribed] = basis.prescribed_values(1.0)
    rotated[basis.free] = np.random.default_rng(0).standard_normal(basis.free.size)
    u = basis.to_global(rotated)
    assert u[0] @ oblique == pytest.approx(1.5e-3)
    assert u[2] @ oblique == pytest.approx(1.5e-3)
    assert u[2, 2] == pytest.approx(-1e-3)
    assert basis.free.size == 9 - 3
    with pytest.raises(ValueError, match="linearly dependent"):
        ConstrainedBasis(1, [Constraint([0], (1, 0, 0)), Constraint([0], (2, 0, 0))])


def test_meshes_read_through_meshio_keep_cells_and_fiber_directions(tmp_path):
    import meshio

    mesh = rectangle(0.02, 0.01, 4, 2, kind="triangle")
    path = tmp_path / "patch.vtu"
    meshio.write(
        path,
        meshio.Mesh(mesh.nodes * 1e3, [("triangle", mesh.elements)],
                    cell_data={"fiber_direction": [np.tile([0.0, 1.0, 0.0], (16, 1))]}),
    )  # fmt: skip
    read = from_meshio(path, scale=1e-3)
    np.testing.assert_allclose(read.nodes, mesh.nodes, atol=1e-12)
    np.testing.assert_array_equal(read.elements, mesh.elements)
    np.testing.assert_allclose(read.fiber_directions, np.tile([0.0, 1.0, 0.0], (16, 1)))
    assert MembraneElements.build(read).areas.sum() == pytest.approx(2e-4)


@pytest.mark.parametrize(
    ("direction", "message"),
    [((0.0, 0.0, 1.0), "no component in the plane"), ((0.0, 0.0, 0.0), "no component")],
)
def test_fiber_directions_must_lie_in_the_patch(direction, message):
    mesh = rectangle(1e-3, 1e-3, 1, 1)
    with pytest.raises(ValueError, match=message):
        PatchMesh(mesh.nodes, mesh.elements, direction)


def test_fracture_energy_too_small_for_the_element_size_names_a_size_that_works():
    material = generic_material(12.5e3)
    mesh = rectangle(2e-3, 2e-3, 1, 1)
    with pytest.raises(ValueError, match=r"snap back.*at most 1 mm") as error:
        PatchModel(mesh, material, [])
    assert "matrix tension (matrix.fracture_energy)" in str(error.value)
    PatchModel(rectangle(2e-3, 2e-3, 2, 2), material, [])  # 1 mm elements work


def test_force_control_reaches_the_st_venant_kirchhoff_stretch():
    """A total force F on the top edge (NodalLoad) below the strength: the element
    stretches to the eps with ``F / A0 = (1 + eps) E (eps + eps^2 / 2)``; the same force
    given as ``external_forces`` gives the same state."""
    from scipy.optimize import brentq

    from smcsim.patches import NodalLoad

    mesh = rectangle(SIZE, SIZE, 1, 1, fiber_angle=0.0)
    top = mesh.node_set("top")
    supports = [
        Constraint(mesh.node_set("bottom"), (0, 1, 0)),
        Constraint(mesh.node_set("left"), (1, 0, 0)),
    ]
    force = 0.8 * STRENGTH * SIZE * THICKNESS
    material = generic_material(25e3)
    loaded = PatchModel(mesh, material, supports, loads=[NodalLoad(top, (0, 1, 0), force)])
    state = loaded.initial_state()
    for _ in range(4):
        state, report = loaded.step(state, 0.25)
    expected = brentq(
        lambda e: (1 + e) * MODULUS * (e + e**2 / 2) - force / (SIZE * THICKNESS), 0.0, 0.1
    )
    assert state.positions[top, 1].mean() / SIZE - 1 == pytest.approx(expected, rel=1e-8)
    assert state.damage.max() == 0.0 and report.iterations > 0
    direct = PatchModel(mesh, material, supports)
    external = np.zeros_like(mesh.nodes)
    external[top, 1] = force / len(top)
    other, _ = direct.step(direct.initial_state(), 1.0, external_forces=external)
    np.testing.assert_allclose(other.positions, state.positions, rtol=0, atol=1e-12)


def test_fixed_nodes_of_a_planar_patch_are_not_held_twice_along_z():
    from smcsim.patches import fixed

    mesh = rectangle(2e-3, 1e-3, 2, 1)
    model = PatchModel(mesh, PatchMaterial(), fixed(mesh.node_set("left")))
    assert model.basis.prescribed.size == 3 * 2 + 4  # left fixed, the others held in z


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: TimeTable((0.0, 1.0, 1.0), (0.0, 1.0, 2.0)),
            r"^TimeTable\.times\[2\] - TimeTable\.times\[1\] = 0\.0 s: not increasing "
            r"\(expected > 0 s\)$",
        ),
        (
            lambda: TimeTable((0.0, 1.0), (0.0,)),
            r"^TimeTable\.values\.shape = \(1,\): wrong shape \(expected \(2,\)\)$",
        ),
        (
            lambda: Constraint([0], (0.0, 0.0, 0.0)),
            r"^Constraint\.direction = \[0\.0, 0\.0, 0\.0\]: zero \(expected a nonzero 3-vector\)$",
        ),
        (
            lambda: Constraint([0], (1.0, 0.0, 0.0), amplitude=np.nan),
            r"^Constraint\.amplitude = nan m: not a number",
        ),
        (
            lambda: ConstrainedBasis(2, [Constraint([5], (1.0, 0.0, 0.0), name="pull")]),
            r"^constraints\[0\]\.nodes = 5: outside the mesh, constraint 'pull' "
            r"\(expected node numbers in \[0, 2\)\)$",
        ),
        (
            lambda: PatchMesh(np.zeros((3, 3)), [[0, 1, 2]], (1.0, 0.0, 0.0)),
            r"^PatchMesh\.elements\[0\] = \[0, 1, 2\]: degenerate: zero area",
        ),
        (
            lambda: PatchMesh(np.eye(3), [[0, 1, 3]], (1.0, 0.0, 0.0)),
            r"^PatchMesh\.elements\[0, 2\] = 3: too large \(expected an integer in \[0, 3\)\)$",
        ),
        (
            lambda: rectangle(1e-3, 1e-3, 1, 1).nodes_in_box((0.0, 1.0), (1.0, 0.0)),
            r"^upper\[1\] = 0\.0 m: below lower \(expected >= lower\[1\] = 1\.0 m\)$",
        ),
    ],
)
def test_patch_inputs_are_refused_with_name_value_and_range(build, message):
    with pytest.raises(ValueError, match=message):
        build()
