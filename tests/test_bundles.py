"""Direct Bundle Simulation core: generation, drag, chains, flows and the grid coupling."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.bundles import Bundles
from smcsim.bundles.chains import enforce_lengths, solve_chains
from smcsim.bundles.data import concatenate, reordered, spatial_order, straight_bundle
from smcsim.bundles.drag import (
    drag_coefficients,
    grid_sample,
    grid_spread,
    node_drag_matrices,
    resistance_law,
)
from smcsim.bundles.flows import (
    GridVelocitySequence,
    PlanarElongation,
    SimpleShear,
    SqueezeFlow,
    UniaxialElongation,
)
from smcsim.bundles.generation import BundleSpec, generate_bundles
from smcsim.bundles.stepping import BundleStepper
from smcsim.geometry.charges import Stack
from smcsim.orientation import cox_aspect_ratio, jeffery_angle
from smcsim.orientation.flows import (
    planar_elongation,
    planar_elongation_gradient,
    simple_shear,
    simple_shear_gradient,
    uniaxial_elongation,
    uniaxial_elongation_gradient,
)

AREA_02 = np.pi * 0.1e-3**2  # equivalent diameter 0.2 mm


def _stack(size=(0.05, 0.05, 0.005)):
    return Stack(origin=(0.0, 0.0, 0.0), size=size, temperature=300.0)


# --- generation (thesis 5.1.2) ---------------------------------------------------------


def test_generation_reaches_the_volume_fraction_within_one_bundle_and_is_reproducible():
    spec = BundleSpec(length=0.025, elements=10, volume_fraction=0.05, area=AREA_02)
    bundles, report = generate_bundles([_stack()], spec, seed=4)
    again, _ = generate_bundles([_stack()], spec, seed=4)
    other, _ = generate_bundles([_stack()], spec, seed=5)
    stack_volume = 0.05 * 0.05 * 0.005
    achieved = bundles.volume() / stack_volume
    assert achieved == pytest.approx(report.achieved_volume_fraction[0], rel=1e-12)
    assert 0.05 <= achieved <= 0.05 + AREA_02 * 0.025 / stack_volume
    np.testing.assert_array_equal(bundles.nodes, again.nodes)
    assert other.node_count != bundles.node_count or not np.allclose(other.nodes, bundles.nodes)
    assert report.segment_count == bundles.segment_count
    assert report.bundle_count == bundles.bundle_count


def test_generated_elements_lie_in_the_stack_with_full_length_and_planar_directions():
    spec = BundleSpec(length=0.025, elements=10, volume_fraction=0.02, area=AREA_02)
    bundles, _ = generate_bundles([_stack()], spec, seed=2)
    start = bundles.segment_start
    middle = 0.5 * (bundles.nodes[start] + bundles.nodes[start + 1])
    assert np.all(middle >= 0.0) and np.all(middle <= [0.05, 0.05, 0.005])
    np.testing.assert_allclose(bundles.segment_lengths(), 0.0025, rtol=1e-12)
    np.testing.assert_allclose(bundles.segment_vectors()[:, 2], 0.0, atol=1e-15)


def test_mean_length_per_placement_is_seven_twelfths_for_the_thesis_stack():
    """Thesis 5.47: 25 mm bundles in the 50 mm square stack give L_mean = 7/12 L (the
    average over placements; continuous clipping gives 0.585 L). 25 % fibers: ~6800
    placements, standard error ~0.4 %; tolerance 1.5 %."""
    spec = BundleSpec(length=0.025, elements=10, volume_fraction=0.25, area=AREA_02)
    _, report = generate_bundles([_stack()], spec, seed=1)
    assert report.mean_length_per_placement / 0.025 == pytest.approx(7 / 12, rel=0.015)
    assert report.mean_length > report.mean_length_per_placement


def test_unidirectional_stack_gives_bundles_along_x():
    spec = BundleSpec(
        length=0.01, elements=4, volume_fraction=0.01, area=AREA_02,
        initial_orientation="unidirectional",
    )  # fmt: skip
    bundles, _ = generate_bundles([_stack((0.025, 0.025, 0.015))], spec, seed=0)
    vectors = bundles.segment_vectors()
    np.testing.assert_allclose(np.abs(vectors[:, 0]), bundles.segment_lengths(), rtol=1e-12)


@pytest.mark.parametrize(
    ("field", "kwargs", "match"),
    [
        ("length", {"length": -1.0}, "length"),
        ("elements", {"elements": 0}, "elements"),
        ("volume_fraction", {"volume_fraction": 1.2}, "volume_fraction"),
        ("area", {"area": 0.0}, "area"),
    ],
)
def test_bad_bundle_specs_name_the_field(field, kwargs, match):
    values = {"length": 0.025, "elements": 10, "volume_fraction": 0.1, "area": AREA_02}
    values.update(kwargs)
    with pytest.raises(ValueError, match=match):
        BundleSpec(**values)


def test_uncut_bundles_lie_wholly_inside_and_too_long_ones_are_an_error():
    spec = BundleSpec(length=0.01, elements=4, volume_fraction=0.01, area=AREA_02, cut=False)
    bundles, _ = generate_bundles([_stack()], spec, seed=0)
    assert np.all(bundles.nodes >= 0.0) and np.all(bundles.nodes <= [0.05, 0.05, 0.005])
    np.testing.assert_allclose(bundles.bundle_lengths(), 0.01, rtol=1e-12)
    long = BundleSpec(length=0.2, elements=4, volume_fraction=0.01, area=AREA_02, cut=False)
    with pytest.raises(
        ValueError,
        match=r"^BundleSpec\.length = 0\.2 m: exceeds the diagonal of stack 0 and cut = False "
        r"\(expected in \(0, 0\.0708872\] m, or cut = True\)$",
    ):
        generate_bundles([_stack()], long, seed=0)


def test_unreachable_volume_fraction_is_an_error():
    spec = BundleSpec(length=0.025, elements=1, volume_fraction=1e-6, area=AREA_02)
    with pytest.raises(
        ValueError, match=r"^BundleSpec\.volume_fraction = 1e-06: stack 0 .* \(expected in \["
    ):
        generate_bundles([_stack((0.001, 0.001, 0.001))], spec, seed=0)


# --- drag law (5.18 - 5.21) ---------------------------------------------------------------


def test_anisotropic_resistance_equals_the_kd_kl_form_of_5_18():
    """f = 6 pi R eta K dv with K = k_par pp + k_perp (I - pp) equals
    6 pi R eta (k_d dv + k_l |dv| q) with k_l = (k_perp - k_par) sin phi cos phi >= 0 and q
    the unit normal to dv in the (p, dv) plane pointing away from p (the lift pushes a
    cylinder sideways, away from its axis; physics.md's "towards p" has the sign flipped)."""
    law = resistance_law("tirado")
    rng = np.random.default_rng(0)
    rp = 12.5
    k_par, k_perp = law.parallel(rp), law.perpendicular(rp)
    for _ in range(20):
        p = rng.normal(size=3)
        p /= np.linalg.norm(p)
        dv = rng.normal(size=3)
        K = k_par * np.outer(p, p) + k_perp * (np.eye(3) - np.outer(p, p))
        direct = K @ dv
        e = dv / np.linalg.norm(dv)
        cos = e @ p
        if cos < 0:  # phi in [0, 90 deg]: measure against -p, same axis
            p, cos = -p, -cos
        phi = np.arccos(np.clip(cos, -1, 1))
        q = cos * e - p
        q /= np.linalg.norm(q)
        k_d, k_l = drag_coefficients(law, rp, phi)
        np.testing.assert_allclose(direct, k_d * dv + k_l * np.linalg.norm(dv) * q, atol=1e-12)


def test_a_law_given_as_kd_kl_is_accepted_in_the_anisotropic_form_only():
    """ResistanceLaw.from_coefficients: k_d, k_l built from Tirado's k_par, k_perp give back
    the same law; a lift of the wrong shape (peaking at 30 degrees) is refused."""
    from smcsim.bundles.drag import ResistanceLaw

    tirado = resistance_law("tirado")

    def drag(rp, phi):
        return drag_coefficients(tirado, rp, phi)[0]

    def lift(rp, phi):
        return drag_coefficients(tirado, rp, phi)[1]

    law = ResistanceLaw.from_coefficients("mine", drag, lift)
    p = np.array([2.0, 12.5, 30.0])
    np.testing.assert_allclose(law.parallel(p), tirado.parallel(p), rtol=1e-12)
    np.testing.assert_allclose(law.perpendicular(p), tirado.perpendicular(p), rtol=1e-12)

    def skewed(rp, phi):
        return lift(rp, phi) * (1.0 + np.sin(3 * phi))

    with pytest.raises(ValueError, match="not of the anisotropic form"):
        ResistanceLaw.from_coefficients("skewed", drag, skewed)


def test_tirado_resistances_near_one_for_a_sphere_like_cylinder_and_ordered():
    law = resistance_law("tirado")
    assert law.parallel(1.0) == pytest.approx(1.0, abs=0.2)
    assert law.perpendicular(1.0) == pytest.approx(1.0, abs=0.2)
    p = np.array([2.0, 5.0, 10.0, 30.0])
    assert np.all(law.perpendicular(p) > law.parallel(p))
    assert np.all(np.diff(law.parallel(p)) > 0)


def test_translating_bundle_feels_n_segment_drags():
    """A straight 10-segment bundle moved through resting paste along and across its axis:
    the node drag sums to 6 pi R eta k l-segment drag per segment."""
    bundle = straight_bundle((0, 0, 0), (1, 0, 0), length=0.025, elements=10, area=AREA_02)
    law = resistance_law("tirado")
    vectors = bundle.segment_vectors()
    lengths = np.linalg.norm(vectors, axis=1)
    R = np.full(10, 0.1e-3)
    drag, _ = node_drag_matrices(
        bundle.segment_start, vectors / lengths[:, None], lengths, R,
        np.full(11, 1e5), 11, law,
    )  # fmt: skip
    total = drag.sum(axis=0)
    single = 6 * np.pi * 0.1e-3 * 1e5
    rp = 0.0025 / 0.2e-3
    assert total[0, 0] == pytest.approx(10 * single * law.parallel(rp), rel=1e-12)
    assert total[1, 1] == pytest.approx(10 * single * law.perpendicular(rp), rel=1e-12)


def test_grid_spread_conserves_momentum_exactly():
    """5.21: sum_i V_i f_hat_i = - sum_j F_j to round-off."""
    rng = np.random.default_rng(3)
    shape, spacing, origin = (12, 10, 6), (1e-3, 1e-3, 0.5e-3), (0.0, 0.0, 0.0)
    active = rng.random(shape) > 0.2
    points = rng.uniform([2e-3, 2e-3, 0.5e-3], [10e-3, 8e-3, 2.5e-3], size=(300, 3))
    forces = rng.normal(size=(300, 3))
    body = grid_spread(points, 2.5e-3, origin, spacing, active, forces)
    total = body.reshape(-1, 3).sum(axis=0) * np.prod(spacing)
    np.testing.assert_allclose(total, -forces.sum(axis=0), rtol=1e-12, atol=1e-12)
    assert np.all(body[~active] == 0.0)


def test_grid_sample_is_exact_for_constant_fields_and_a_weighted_mean_of_cells():
    rng = np.random.default_rng(1)
    shape, spacing = (10, 10, 10), (1e-3, 1e-3, 1e-3)
    active = np.ones(shape, dtype=bool)
    points = rng.uniform(3e-3, 7e-3, size=(50, 3))
    constant = np.broadcast_to([1.5, -2.0, 0.25], (*shape, 3))
    sampled, weight = grid_sample(points, 2e-3, (0, 0, 0), spacing, active, constant)
    np.testing.assert_allclose(sampled, np.broadcast_to([1.5, -2.0, 0.25], (50, 3)))
    assert np.all(weight > 0)
    # one point, brute-force weights of 5.16, 5.17
    values = rng.normal(size=(*shape, 1))
    centres = np.stack(np.meshgrid(*[(np.arange(10) + 0.5) * 1e-3] * 3, indexing="ij"), -1)
    point = points[0]
    r2 = np.sum((centres - point) ** 2, axis=-1)
    w = np.where(r2 <= (2e-3) ** 2, np.exp(-4.5 * r2 / (2e-3) ** 2), 0.0)
    expected = np.sum(w * values[..., 0]) / w.sum()
    got, _ = grid_sample(point[None], 2e-3, (0, 0, 0), spacing, active, values)
    assert got[0, 0] == pytest.approx(expected, rel=1e-12)


# --- chains (physics.md 5.5) ----------------------------------------------------------------


def _outboard_drag_strain(bundle, nodes, eta, rate):
    """Exact steady truss strain of a chain along x in u = rate (x, -y, 0): the nodes rest
    (v = 0), so segment m carries the drag of the nodes beyond it,
    T_m = sum_{n > m} D_n,xx rate x_n, with D_n from the current segment lengths."""
    vectors = bundle.segment_vectors(nodes)
    lengths = np.linalg.norm(vectors, axis=1)
    drag, _ = node_drag_matrices(
        bundle.segment_start, vectors / lengths[:, None], lengths,
        np.full(bundle.segment_count, 0.5 * bundle.equivalent_diameter[0]),
        np.full(bundle.node_count, eta), bundle.node_count, resistance_law("tirado"),
    )  # fmt: skip
    pull = drag[:, 0, 0] * rate * nodes[:, 0]
    tension = np.cumsum(pull[::-1])[::-1][1:]
    return tension / (bundle.youngs_modulus[0] * bundle.area[0])


def test_elastic_chain_in_elongation_reaches_the_exact_steady_tension():
    """Chain along the stretching axis of u = rate (x, -y, 0): after the transient the
    segment strains equal (1/EA) sum of the outboard nodes' drag (the exact force balance
    of the lumped chain, the discrete form of T(s) = c rate (L^2/4 - s^2)/2); the implicit
    truss stays stable at a step with k dt / c ~ 4."""
    n, eta, rate, length, modulus = 10, 1e5, 5.0, 0.025, 72e9  # strain ~5 %
    bundle = straight_bundle(
        (0, 0, 0), (1, 0, 0), length=length, elements=n, area=AREA_02, youngs_modulus=modulus
    )
    stepper = BundleStepper(bundle, PlanarElongation(rate=rate, viscosity=eta))
    state = stepper.initial_state()
    for _ in range(200):
        state, _ = stepper.step(state, 1e-3)
    strain = bundle.segment_lengths(state.nodes) / bundle.rest_length - 1
    expected = _outboard_drag_strain(bundle, state.nodes, eta, rate)
    assert strain.max() > 1e-2  # a strain worth checking
    np.testing.assert_allclose(strain, expected, rtol=1e-6)
    np.testing.assert_allclose(np.abs(state.velocities), 0.0, atol=1e-9)


def test_inextensible_bundles_keep_their_length_in_strong_elongation():
    """Uniaxial elongation at rate 20 1/s for 0.2 s (strain e^4): length drift < 0.1 %
    (in fact < 1e-8) with the length constraint; the bundle aligns with x."""
    bundle = straight_bundle((0, 0, 0), (1, 1, 0.2), length=0.01, elements=8, area=AREA_02)
    stepper = BundleStepper(bundle, UniaxialElongation(rate=20.0, viscosity=1e5), inextensible=True)
    state = stepper.initial_state()
    for _ in range(400):
        state, _ = stepper.step(state, 5e-4)
    drift = bundle.bundle_lengths(state.nodes)[0] / 0.01 - 1
    assert abs(drift) < 1e-8
    e = state.nodes[-1] - state.nodes[0]
    assert abs(e[0]) / np.linalg.norm(e) > 0.999


def test_enforce_lengths_restores_rest_lengths():
    rng = np.random.default_rng(0)
    bundle = straight_bundle((0, 0, 0), (1, 0, 0), length=0.01, elements=5, area=AREA_02)
    nodes = bundle.nodes + rng.normal(scale=1e-4, size=bundle.nodes.shape)
    worst = enforce_lengths(bundle.offsets, nodes, bundle.rest_length)
    assert worst < 1e-9
    np.testing.assert_allclose(bundle.segment_lengths(nodes), 0.002, rtol=1e-8)


def test_chain_solve_translates_a_force_free_bundle_with_uniform_flow():
    bundles = concatenate(
        [straight_bundle((0, 0, 0), (1, 0.3, 0), length=0.01, elements=n, area=AREA_02)
         for n in (1, 3, 7)]
    )  # fmt: skip
    law = resistance_law("tirado")
    vectors = bundles.segment_vectors()
    lengths = np.linalg.norm(vectors, axis=1)
    drag, _ = node_drag_matrices(
        bundles.segment_start, vectors / lengths[:, None], lengths,
        np.full(bundles.segment_count, 0.1e-3), np.full(bundles.node_count, 1e5),
        bundles.node_count, law,
    )  # fmt: skip
    u = np.broadcast_to([0.01, -0.02, 0.003], (bundles.node_count, 3))
    rhs = np.einsum("nij,nj->ni", drag, u)
    v = solve_chains(
        bundles.offsets, bundles.nodes, drag, rhs, bundles.rest_length,
        bundles.youngs_modulus * bundles.area, 1e-3,
    )  # fmt: skip
    np.testing.assert_allclose(v, u, rtol=1e-10, atol=1e-14)


# --- the single bundle in simple shear (thesis 5.2, Fig. 5.14) -------------------------------


@pytest.mark.parametrize("elements", [10, 2])
def test_bundle_shear_follows_jeffery_with_the_cox_aspect_ratio(elements):
    """rp = 25 bundle, v = 10 1/s (y - y0) e_x (80 x 40 mm domain, +-200 mm/s), starting at
    80 degrees to x: the angle follows jeffery_angle with re = Cox(25) = 17.3 within 3
    degrees over 2.5 s. The lumped chain rotates affinely (re -> inf); the difference to
    Cox's re is 1.9 degrees at 2.5 s, inside the tolerance."""
    length = 0.01
    area = np.pi * (length / 25 / 2) ** 2
    angle = np.radians(80.0)
    bundle = straight_bundle(
        (0.04, 0.02, 0.0), (np.cos(angle), np.sin(angle), 0.0), length=length,
        elements=elements, area=area,
    )  # fmt: skip
    stepper = BundleStepper(bundle, SimpleShear(shear_rate=10.0, viscosity=1e5, y0=0.02))
    state = stepper.initial_state()
    re = cox_aspect_ratio(25.0)
    worst = 0.0
    for k in range(1250):
        state, _ = stepper.step(state, 2e-3)
        if (k + 1) % 125 == 0:
            e = state.nodes[-1] - state.nodes[0]
            measured = np.degrees(np.arctan2(e[1], e[0]))
            phi = jeffery_angle(state.time, 10.0, re, phi0=np.radians(10.0))
            worst = max(worst, abs(measured - (90.0 - np.degrees(phi))))
    assert worst < 3.0
    assert measured < 5.0  # it did rotate through to the flow direction


# --- flows -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "flow",
    [
        SimpleShear(shear_rate=3.0, viscosity=1.0),
        PlanarElongation(rate=2.0, viscosity=1.0, center=(0.01, 0.0, 0.0)),
        UniaxialElongation(rate=2.0, viscosity=1.0),
        SqueezeFlow(initial_gap=0.005, speed=1e-3, viscosity=1.0, mode="planar"),
        SqueezeFlow(initial_gap=0.005, speed=1e-3, viscosity=1.0, mode="radial"),
        SqueezeFlow(initial_gap=0.005, speed=1e-3, viscosity=1.0, slip=False),
        SqueezeFlow(initial_gap=0.005, speed=1e-3, viscosity=1.0, mode="radial", slip=False),
    ],
)
def test_prescribed_flows_are_divergence_free(flow):
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.02, -0.02, 0.0005], [0.02, 0.02, 0.004], size=(40, 3))
    h = 1e-7
    divergence = np.zeros(40)
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        divergence += (
            flow.velocity(points + step, 0.5)[:, axis] - flow.velocity(points - step, 0.5)[:, axis]
        ) / (2 * h)
    scale = np.abs(flow.velocity(points, 0.5)).max() / 0.02
    assert np.abs(divergence).max() < 1e-6 * scale


def test_squeeze_flow_moves_the_upper_plate_and_keeps_bundles_between_the_plates():
    flow = SqueezeFlow(initial_gap=0.005, speed=2e-3, viscosity=1e5, center=(0.0, 0.0))
    assert flow.velocity(np.array([[0.01, 0.0, 0.005]]), 0.0)[0, 2] == pytest.approx(-2e-3)
    bundle = straight_bundle(
        (0.01, 0.0, 0.004), (1, 0, 1.5), length=0.004, elements=4, area=AREA_02
    )
    stepper = BundleStepper(bundle, flow)
    state = stepper.initial_state()
    half = 0.5 * bundle.thickness[0]
    for _ in range(200):
        state, _ = stepper.step(state, 5e-3)
        assert np.all(state.nodes[:, 2] >= half - 1e-15)
        assert np.all(state.nodes[:, 2] <= flow.gap(state.time) - half + 1e-15)
    with pytest.raises(ValueError, match="closes the gap"):
        flow.gap(3.0)


def test_grid_sequence_interpolates_in_time_and_reports_uncovered_points():
    shape = (8, 8, 4)
    velocity = np.zeros((2, *shape, 3))
    velocity[0, ..., 0] = 1.0
    velocity[1, ..., 0] = 3.0
    active = np.ones((2, *shape), dtype=bool)
    active[:, 6:] = False
    flow = GridVelocitySequence(
        origin=(0, 0, 0), spacing=(1e-3, 1e-3, 1e-3), times=np.array([0.0, 1.0]),
        velocity=velocity, active=active, viscosity=2e5,
    )  # fmt: skip
    points = np.array([[3e-3, 4e-3, 2e-3], [7.9e-3, 4e-3, 2e-3], [20e-3, 4e-3, 2e-3]])
    u, eta, covered = flow.sample(points, 1e-3, 0.25)
    assert u[0, 0] == pytest.approx(1.5)
    assert eta[0] == pytest.approx(2e5)
    assert covered.tolist() == [True, False, False]
    viscosity = np.where(active, 2e5, 0.0)  # inactive cells may hold any viscosity
    GridVelocitySequence(**{"origin": (0, 0, 0), "spacing": (1e-3, 1e-3, 1e-3),
                            "times": np.array([0.0, 1.0]), "velocity": velocity,
                            "active": active, "viscosity": viscosity})  # fmt: skip
    viscosity[1, 2, 3, 1] = -1.0
    grid = {"origin": (0, 0, 0), "spacing": (1e-3, 1e-3, 1e-3), "times": np.array([0.0, 1.0]),
            "velocity": velocity, "active": active, "viscosity": 2e5}  # fmt: skip
    for change, message in [
        (
            {"times": np.array([0.0, 0.0])},
            r"^GridVelocitySequence\.times\[1\] - GridVelocitySequence\.times\[0\] = 0\.0 s: "
            r"not increasing \(expected > 0 s\)$",
        ),
        (
            {"velocity": velocity[..., :2]},
            r"^GridVelocitySequence\.velocity\.shape = \(2, 8, 8, 4, 2\): wrong shape "
            r"\(expected \(2, nx, ny, nz, 3\)\)$",
        ),
        ({"active": active[:1]}, r"^GridVelocitySequence\.active\.shape = \(1, 8, 8, 4\)"),
        (
            {"viscosity": viscosity},
            r"^GridVelocitySequence\.viscosity\[1, 2, 3, 1\] = -1\.0 Pa s: negative "
            r"\(expected in \(0, inf\] Pa s\)$",
        ),
    ]:
        with pytest.raises(ValueError, match=message):
            GridVelocitySequence(**(grid | change))


def test_bundles_reject_bad_arrays():
    with pytest.raises(ValueError, match="offsets"):
        Bundles(
            nodes=np.zeros((3, 3)), offsets=[0, 1, 3], rest_length=[1.0], width=1, thickness=1,
            area=1, youngs_modulus=1,
        )  # fmt: skip
    with pytest.raises(ValueError, match="width"):
        straight_bundle((0, 0, 0), (1, 0, 0), length=1.0, elements=2, area=1.0, width=-1.0)


# --- contact statistics of a random stack (physics.md section 1) --------------------------


@pytest.mark.parametrize("fraction", [0.10, 0.25])
def test_random_stack_contacts_match_the_excluded_volume_estimate(fraction):
    """Planar isotropic stack of single 2.5 mm segments (0.2 mm round bundles): touching
    partners per segment, counted for the segments at least l + d from the stack faces
    (whose neighbourhood lies inside the stack), against Toll's excluded-volume estimate
    for the same f, l, d and Phi1 = 2/pi (the straight segments are uncorrelated). The
    contact rule excludes only neighbours in a chain, so end contacts count, as in the
    excluded volume of two spherocylinders. Tolerance 6 % (about 3 standard errors at
    ~3000 inner segments; the lower-order term of the estimate is within it)."""
    from smcsim.bundles.contacts import ContactLaw
    from smcsim.orientation.contacts import contacts_per_fiber

    edge, height, length, diameter = 0.03, 0.004, 2.5e-3, 0.2e-3
    stack = Stack(origin=(0.0, 0.0, 0.0), size=(edge, edge, height), temperature=300.0)
    spec = BundleSpec(length=length, elements=1, volume_fraction=fraction, area=AREA_02)
    bundles, _ = generate_bundles([stack], spec, seed=3)
    stepper = BundleStepper(
        bundles, SimpleShear(shear_rate=0.0, viscosity=1e5), contact_law=ContactLaw()
    )
    _, report = stepper.step(stepper.initial_state(), 1e-3)
    start = bundles.segment_start
    middle = 0.5 * (bundles.nodes[start] + bundles.nodes[start + 1])
    margin = length + diameter
    inner = (
        np.all((middle[:, :2] > margin) & (middle[:, :2] < edge - margin), axis=1)
        & (middle[:, 2] > diameter)
        & (middle[:, 2] < height - diameter)
    )
    measured = report.contacts_per_segment[inner].mean()
    estimate = contacts_per_fiber(
        fraction, length, diameter, 2 / np.pi, correction="excluded_volume"
    )
    assert inner.sum() > 1000
    assert measured == pytest.approx(float(estimate), rel=0.06)


def test_reordered_bundles_keep_their_geometry_and_spatial_order_sorts_cells():
    spec = BundleSpec(length=0.01, elements=4, volume_fraction=0.01, area=AREA_02)
    bundles, _ = generate_bundles([_stack()], spec, seed=2)
    order = np.random.default_rng(0).permutation(bundles.bundle_count)
    shuffled = reordered(bundles, order)
    np.testing.assert_allclose(shuffled.bundle_lengths(), bundles.bundle_lengths()[order])
    assert shuffled.volume() == pytest.approx(bundles.volume(), rel=1e-12)
    first = shuffled.nodes[shuffled.offsets[1] : shuffled.offsets[2]]
    original = bundles.nodes[bundles.offsets[order[1]] : bundles.offsets[order[1] + 1]]
    np.testing.assert_array_equal(first, original)
    count = bundles.bundle_count
    with pytest.raises(ValueError, match=rf"^order\.shape = \({count - 1},\): wrong shape"):
        reordered(bundles, order[:-1])
    twice = np.concatenate([order[:-1], order[:1]])
    with pytest.raises(ValueError, match=r"^sorted\(order\)\[\d+\] = \d+: not a permutation"):
        reordered(bundles, twice)
    points = np.random.default_rng(1).random((500, 3))
    cells = np.floor((points[spatial_order(points, 0.25)] - points.min(axis=0)) / 0.25)
    keys = (cells[:, 0] * 10 + cells[:, 1]) * 10 + cells[:, 2]
    assert np.all(np.diff(keys) >= 0)


# --- optional bending stiffness ------------------------------------------------------------


def test_bending_forces_are_the_exact_gradient_of_the_bending_energy():
    """F = -dE_b/dx (central differences of E_b = 2 k (1 - p1 . p2), k = E I / (l1 + l2));
    the forces of a chain sum to zero, so do their moments; small angles give
    E_b = E I theta^2 / (2 l_mean)."""
    from smcsim.bundles.chains import bending_forces

    rng = np.random.default_rng(4)
    nodes = np.cumsum(rng.normal(scale=1e-3, size=(6, 3)), axis=0)
    offsets = np.array([0, 6])
    rest = np.full(5, 1.5e-3)
    stiffness = np.array([2.0e-6])
    forces, _ = bending_forces(offsets, nodes, stiffness, rest)
    numeric = np.zeros_like(nodes)
    h = 1e-9
    for n in range(6):
        for d in range(3):
            plus, minus = nodes.copy(), nodes.copy()
            plus[n, d] += h
            minus[n, d] -= h
            numeric[n, d] = -(
                bending_forces(offsets, plus, stiffness, rest)[1][0]
                - bending_forces(offsets, minus, stiffness, rest)[1][0]
            ) / (2 * h)
    np.testing.assert_allclose(forces, numeric, rtol=1e-5, atol=1e-9 * np.abs(forces).max())
    np.testing.assert_allclose(forces.sum(axis=0), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(nodes, forces).sum(axis=0), 0.0, atol=1e-17)
    theta = 1e-3
    kinked = np.array([[0, 0, 0], [1, 0, 0], [1 + np.cos(theta), np.sin(theta), 0]]) * 1e-3
    _, small = bending_forces(np.array([0, 3]), kinked, stiffness, np.full(2, 1e-3))
    assert small[0] == pytest.approx(2.0e-6 * theta**2 / (2 * 1e-3), rel=1e-6)


def test_a_kinked_stiff_bundle_straightens_in_resting_paste_and_a_thread_does_not():
    """A 3-segment bundle bent by 30 degrees at both joints in still paste: with bending the
    energy falls monotonically and the kink relaxes; a thread-like bundle keeps its shape."""
    from smcsim.bundles.chains import bending_forces

    angle = np.radians(30.0)
    nodes = np.array(
        [[0, 0, 0], [1, 0, 0], [1 + np.cos(angle), np.sin(angle), 0],
         [1 + 2 * np.cos(angle), 2 * np.sin(angle), 0]]
    ) * 2e-3  # fmt: skip
    bundle = Bundles(
        nodes=nodes, offsets=[0, 4], rest_length=np.full(3, 2e-3), width=[0.2e-3],
        thickness=[0.2e-3], area=[AREA_02], youngs_modulus=[72e9],
    )  # fmt: skip
    still = SimpleShear(shear_rate=0.0, viscosity=10.0)
    for bending in (True, False):
        stepper = BundleStepper(bundle, still, bending=bending)
        state = stepper.initial_state()
        dt = min(stepper.stable_step(state), 1e-2)
        energies = []
        for _ in range(400):
            state, _ = stepper.step(state, dt)
            energies.append(
                bending_forces(bundle.offsets, state.nodes, [1e-9], bundle.rest_length)[1][0]
            )
        if bending:
            assert np.all(np.diff(energies) <= 1e-18)
            assert energies[-1] < 0.05 * energies[0]
        else:
            np.testing.assert_allclose(state.nodes, nodes, atol=1e-12)


def test_homogeneous_bundle_flows_take_the_orientation_gradients():
    """The bundles' homogeneous flows use the one definition of each gradient in
    smcsim.orientation.flows (also for zero and negative rates), and their velocity at the
    points is ``u = L (x - center)``."""
    points = np.random.default_rng(5).standard_normal((6, 3))
    center = (0.1, -0.2, 0.3)
    for rate in (2.0, -0.5, 0.0):
        shear = SimpleShear(shear_rate=rate, viscosity=1.0, y0=0.2)
        planar = PlanarElongation(rate=rate, viscosity=1.0, center=center)
        uniaxial = UniaxialElongation(rate=rate, viscosity=1.0, center=center)
        assert np.array_equal(shear.velocity_gradient(0.0), simple_shear_gradient(rate))
        assert np.array_equal(planar.velocity_gradient(0.0), planar_elongation_gradient(rate))
        L = uniaxial_elongation_gradient(rate)
        assert np.array_equal(uniaxial.velocity_gradient(0.0), L)
        np.testing.assert_array_equal(uniaxial.velocity(points, 0.0), (points - center) @ L.T)
        np.testing.assert_allclose(
            shear.velocity(points, 0.0), (points - (0.0, 0.2, 0.0)) @ simple_shear_gradient(rate).T
        )
    assert np.array_equal(
        SimpleShear(shear_rate=2.0, viscosity=1.0).velocity_gradient(0.0),
        simple_shear(2.0).velocity_gradient,
    )
    assert np.array_equal(planar_elongation_gradient(1.5), planar_elongation(1.5).velocity_gradient)
    assert np.array_equal(
        uniaxial_elongation_gradient(1.5), uniaxial_elongation(1.5).velocity_gradient
    )
