"""Paste viscosity, suspension viscosity tensor, equation of state and mold friction."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from smcsim.orientation import closure
from smcsim.rheology.eos import LinearEOS, TabulatedEOS, volumetric_strain
from smcsim.rheology.friction import FRICTION_LAWS, friction_law, relaxed_friction, weakens
from smcsim.rheology.paste import CrossWLFViscosity, NewtonianViscosity, fit_cross_wlf
from smcsim.rheology.suspension import (
    SHAQFEH_FREDRICKSON_C_ALIGNED,
    SUSPENSION_MODELS,
    deviatoric_projection,
    deviatoric_stress,
    eta2,
    interaction_tensors,
    strip_longitudinal_shear,
    trouton_ratio_aligned,
    viscosity_tensor,
)
from smcsim.tensors import P2, deviator, symmetrize4_reference, to_mandel4

from .conftest import random_orientation_tensors

# --------------------------------------------------------------------------------------
# paste viscosity


def test_cross_wlf_hand_value():
    """eta0(T*) = D1 = 2e6; at 1/s: eta = 2e6 / (1 + (2e6 / 3e4)^0.7) = 1.0044e5 Pa s."""
    model = CrossWLFViscosity()
    expected = 2e6 / (1 + (2e6 / 3e4) ** 0.7)
    assert model(293.15, 1.0) == pytest.approx(expected, rel=1e-14)
    assert model.zero_shear(293.15) == pytest.approx(2e6, rel=1e-14)
    T = 353.15
    eta0 = 2e6 * np.exp(-10.0 * 60.0 / (51.6 + 60.0))
    assert model(T, 10.0) == pytest.approx(eta0 / (1 + (eta0 * 10 / 3e4) ** 0.7), rel=1e-14)


def test_cross_wlf_defaults_match_the_documented_range():
    """About 100 kPa s at 20 C and 1 1/s; 0.1 ... 1000 kPa s for 20 ... 80 C, 0.1 ... 100 1/s."""
    model = CrossWLFViscosity()
    assert model(293.15, 1.0) == pytest.approx(1e5, rel=0.05)
    T, rate = np.meshgrid([293.15, 313.15, 333.15, 353.15], np.logspace(-1, 2, 7))
    eta = model(T, rate)
    assert np.all(np.diff(eta, axis=0) < 0)  # shear thinning
    assert np.all(np.diff(eta, axis=1) < 0)  # thinner when hotter
    assert 1e2 < eta.min() and eta.max() < 1e6


def test_cross_wlf_low_shear_rate_cut_off():
    """Below shear_rate_min the viscosity no longer rises (thesis: 0.1 1/s)."""
    model = CrossWLFViscosity()
    assert model(300.0, 1e-6) == model(300.0, 0.1) == model(300.0, 0.0)
    assert model(300.0, 0.2) < model(300.0, 0.1)


def test_cross_wlf_rejects_temperature_outside_wlf_range():
    with pytest.raises(
        ValueError,
        match=r"^temperature = 200\.0 K: outside the Cross-WLF range "
        r"\(expected > T_star - A2 = 241\.55 K\)$",
    ):
        CrossWLFViscosity()(200.0, 1.0)


def test_cross_wlf_parameter_validation_names_field():
    with pytest.raises(ValidationError, match="n\n  Input should be less than or equal to 1"):
        CrossWLFViscosity(n=1.5)


def test_fit_cross_wlf_recovers_parameters():
    """Synthetic data from known parameters: the log least-squares fit recovers them."""
    truth = CrossWLFViscosity(D1=3e6, A1=8.0, n=0.35, tau_star=5e4)
    T, rate = np.meshgrid([293.15, 313.15, 333.15, 353.15], np.logspace(-1, 2, 8))
    fitted = fit_cross_wlf(T, rate, truth(T, rate), initial=CrossWLFViscosity())
    for name in ("D1", "A1", "n", "tau_star"):
        assert getattr(fitted, name) == pytest.approx(getattr(truth, name), rel=1e-6), name


def test_newtonian_broadcasts():
    eta = NewtonianViscosity(viscosity=2.0)(np.zeros((2, 1)), np.zeros(3))
    assert eta.shape == (2, 3)
    assert np.all(eta == 2.0)


# --------------------------------------------------------------------------------------
# eta2 models


@pytest.mark.parametrize(
    ("model", "parameters", "expected"),
    [
        ("batchelor", {}, 4 * 0.1 * 625 / (3 * np.log(np.pi / 0.1))),
        ("dinh_armstrong", {}, 2 * 0.1 * 625 / (3 * np.log(np.sqrt(np.pi / 0.1)))),
        (
            "shaqfeh_fredrickson",
            {"C": 0.1585},
            4 * 0.1 * 625 / (3 * (np.log(10.0) + np.log(np.log(10.0)) + 0.1585)),
        ),
        (
            "pipes",
            {"packing": "square"},
            0.1 / 2 * np.sqrt(4 / np.pi * 0.1) / (1 - np.sqrt(4 / np.pi * 0.1)) * 625,
        ),
        (
            "pipes",
            {"packing": "hexagonal"},
            0.1
            / 2
            * np.sqrt(np.sqrt(12) / np.pi * 0.1)
            / (1 - np.sqrt(np.sqrt(12) / np.pi * 0.1))
            * 625,
        ),
        ("tucker", {"particle_number": 7.0}, 14.0),
        ("none", {}, 0.0),
    ],
)
def test_eta2_hand_values(model, parameters, expected):
    """f = 0.1, rp = 25, eta = 1 Pa s against the formulas of physics.md section 2."""
    assert eta2(model, 0.1, 25.0, 1.0, **parameters) == pytest.approx(expected, rel=1e-14)


def test_batchelor_numbers():
    """Batchelor at f = 0.1, rp = 25: 250 / (3 ln(10 pi)) = 24.1734 (hand calculation)."""
    assert eta2("batchelor", 0.1, 25.0, 1.0) == pytest.approx(24.1734, abs=1e-4)


def test_pipes_diverges_at_the_packing_limit():
    """a sqrt(f) -> 1: square packing limit f = pi/4, hexagonal pi / sqrt(12)."""
    assert eta2("pipes", np.pi / 4 * (1 - 1e-9), 25.0, 1.0) > 1e9
    with pytest.raises(ValueError, match="outside the model's range"):
        eta2("pipes", 0.8, 25.0, 1.0)
    assert eta2("pipes", 0.9, 25.0, 1.0, packing="hexagonal") > 0


PIPES_SHEAR = [strip_longitudinal_shear]


def test_pipes_shear_hand_values():
    """f = 0.1, eta = 2 Pa s. Square: xi = sqrt(4/pi * 0.1) = sqrt(0.1273240) = 0.3568248,
    sqrt((1 + xi)/(1 - xi)) = sqrt(1.3568248 / 0.6431752) = sqrt(2.1095727) = 1.4524368,
    arctan = 0.9678315, sqrt(1 - xi^2) = sqrt(0.8726760) = 0.9341713, so
    eta_12 / eta = 1 - 0.3568248 - 1.5707963 + 2 * 0.9678315 / 0.9341713 = 1.1444432.
    Hexagonal: xi = sqrt(sqrt(12)/pi * 0.1) = sqrt(0.1102658) = 0.3320629,
    sqrt(1.3320629 / 0.6679371) = sqrt(1.9942940) = 1.4121947, arctan = 0.9546430,
    sqrt(1 - xi^2) = sqrt(0.8897342) = 0.9432572,
    eta_12 / eta = 1 - 0.3320629 - 1.5707963 + 2 * 0.9546430 / 0.9432572 = 1.1212823."""
    for function in PIPES_SHEAR:
        assert function(0.1, 2.0) == pytest.approx(2 * 1.1444432, rel=2e-7)
        assert function(0.1, 2.0, packing="hexagonal") == pytest.approx(2 * 1.1212823, rel=2e-7)


def test_pipes_shear_is_the_strip_integral():
    """The closed form equals the strip integral (1/s) int s / (s - c(y)) dy over one cell
    (s = 1, fiber radius R = xi/2, chord c = 2 sqrt(R^2 - y^2)), by midpoint quadrature."""
    f = np.array([0.02, 0.3, 0.7])
    xi = np.sqrt(4 / np.pi * f)
    n = 200_000
    y = (np.arange(n) + 0.5) / n - 0.5
    for f_k, xi_k, value in zip(f, xi, strip_longitudinal_shear(f, 1.0), strict=True):
        chord = 2 * np.sqrt(np.clip((xi_k / 2) ** 2 - y**2, 0.0, None))
        assert value == pytest.approx(np.mean(1 / (1 - chord)), rel=1e-6), f_k


def test_pipes_shear_limits():
    """f = 0 gives the matrix viscosity; the dilute slope is pi a^2 / 4 (1 square,
    sqrt(3)/2 hexagonal); at the packing limit the viscosity diverges like
    pi / sqrt(2 (1 - xi))."""
    for function in PIPES_SHEAR:
        assert function(0.0, 3.0) == 3.0
        f = 1e-8  # next term of the expansion is O(f^1.5)
        assert (function(f, 1.0) - 1) / f == pytest.approx(1.0, rel=1e-3)
        assert (function(f, 1.0, packing="hexagonal") - 1) / f == pytest.approx(
            np.sqrt(3) / 2, rel=1e-3
        )
        for packing, limit in [("square", np.pi / 4), ("hexagonal", np.pi / np.sqrt(12))]:
            gap = 1e-10
            xi = np.sqrt(1 - gap)  # f = limit * (1 - gap), xi = a sqrt(f)
            value = function(limit * (1 - gap), 1.0, packing=packing)
            assert value > 1e5
            assert value == pytest.approx(np.pi / np.sqrt(2 * (1 - xi)), rel=1e-3)


def test_pipes_shear_vectorised_and_increasing():
    f = np.linspace(0.0, 0.78, 40).reshape(4, 10)
    values = strip_longitudinal_shear(f, 1e5)
    assert values.shape == (4, 10)
    assert np.all(np.diff(values.ravel()) > 0)
    eta = np.array([1.0, 2.0])
    assert np.allclose(strip_longitudinal_shear(0.3, eta), eta * strip_longitudinal_shear(0.3, 1))


@pytest.mark.parametrize("function", PIPES_SHEAR)
def test_pipes_shear_rejects_bad_arguments(function):
    with pytest.raises(
        ValueError, match=r"volume_fraction = 0\.8: too large \(expected in \[0, 0\.785398\)\)"
    ):
        function(0.8, 1.0)
    with pytest.raises(
        ValueError, match=r"volume_fraction\[1\] = -0\.1: negative \(expected in \[0, 0\.9069"
    ):
        function(np.array([0.1, -0.1]), 1.0, packing="hexagonal")
    with pytest.raises(
        ValueError, match=r"volume_fraction = nan: not a number \(expected in \[0, 0\.785398\)\)"
    ):
        function(np.nan, 1.0)
    with pytest.raises(ValueError, match=r"viscosity = 0\.0 Pa s: zero \(expected > 0 Pa s\)"):
        function(0.1, 0.0)
    with pytest.raises(
        ValueError, match=r"packing = 'cubic': unknown \(expected one of square, hexagonal\)"
    ):
        function(0.1, 1.0, packing="cubic")
    assert function(0.85, 1.0, packing="hexagonal") > 0


@pytest.mark.parametrize("model", [m for m in SUSPENSION_MODELS.names() if m != "none"])
def test_eta2_rejects_bad_volume_fraction(model):
    with pytest.raises(
        ValueError, match=r"volume_fraction = 1\.5: too large \(expected in \[0, 1\)\)"
    ):
        eta2(model, 1.5, 25.0, 1.0)


def test_eta2_unknown_parameter_raises_type_error():
    with pytest.raises(TypeError):
        eta2("batchelor", 0.1, 25.0, 1.0, C=0.1)


def test_trouton_ratio_aligned_is_three_plus_eta2():
    """Aligned fibers in uniaxial elongation along them: Trouton ratio = 3 + eta2/eta, the
    quantity of thesis Fig. 2.5 (rp = 25, f up to 0.45)."""
    f = np.linspace(0.01, 0.45, 12)
    ratio = trouton_ratio_aligned(f, 25.0, "shaqfeh_fredrickson", C=SHAQFEH_FREDRICKSON_C_ALIGNED)
    expected = 3 + eta2("shaqfeh_fredrickson", f, 25.0, 1.0, C=SHAQFEH_FREDRICKSON_C_ALIGNED)
    assert np.allclose(ratio, expected, rtol=1e-13)
    assert ratio[0] > 3 and ratio[-1] > 100


# --------------------------------------------------------------------------------------
# viscosity tensor


@pytest.fixture(scope="module")
def suspension_state():
    A = random_orientation_tensors(20, seed=31)
    return A, closure("ibof")(A)


FULL = {
    "viscosity": 1e5,
    "volume_fraction": 0.25,
    "aspect_ratio": 72.9,
    "suspension": "shaqfeh_fredrickson",
    "shear_number": 2.0,
    "interaction_coefficient": 5.0,
}


def test_newtonian_viscosity_tensor_is_2_eta_P2():
    A = random_orientation_tensors(3, seed=1)
    V = viscosity_tensor(A, closure("ibof")(A), viscosity=3.0)
    assert np.allclose(V, 6.0 * P2, atol=1e-15)


def test_viscosity_tensor_symmetries(suspension_state):
    """Minor (ij), (kl) and major (ij)<->(kl) symmetry; V : I = 0 and I : V = 0."""
    A, A4 = suspension_state
    V = viscosity_tensor(A, A4, **FULL)
    assert np.abs(V - np.swapaxes(V, -4, -3)).max() < 1e-9 * np.abs(V).max()
    assert np.abs(V - np.swapaxes(V, -2, -1)).max() < 1e-9 * np.abs(V).max()
    major = np.swapaxes(np.swapaxes(V, -4, -2), -3, -1)
    assert np.abs(V - major).max() < 1e-9 * np.abs(V).max()
    assert np.abs(np.einsum("...ijkk->...ij", V)).max() < 1e-9 * np.abs(V).max()


def test_viscosity_tensor_positive_definite_on_deviators(suspension_state):
    """All eigenvalues of V on the 5-dimensional deviator space >= 2 eta (matrix part)."""
    A, A4 = suspension_state
    M = to_mandel4(viscosity_tensor(A, A4, **FULL))
    basis, _ = np.linalg.qr(
        np.array(
            [
                [1, -1, 0, 0, 0, 0],
                [1, 1, -2, 0, 0, 0],
                [0, 0, 0, 1, 0, 0],
                [0, 0, 0, 0, 1, 0],
                [0, 0, 0, 0, 0, 1],
            ],
            dtype=float,
        ).T
    )
    eigenvalues = np.linalg.eigvalsh(basis.T @ M @ basis)
    assert eigenvalues.min() >= 2 * FULL["viscosity"] * (1 - 1e-10)


def test_viscosity_tensor_stress_equals_term_by_term_formula(suspension_state):
    """V : D' = 2 eta D' + eta2 dev(A4:D') + 2 ns eta dev(A.D' + D'.A) + c dev(B4:D')."""
    A, A4 = suspension_state
    rng = np.random.default_rng(5)
    D = rng.normal(size=(len(A), 3, 3))
    D = D + np.swapaxes(D, 1, 2)
    Dd = deviator(D)
    eta, f, rp = FULL["viscosity"], FULL["volume_fraction"], FULL["aspect_ratio"]
    e2 = eta2("shaqfeh_fredrickson", f, rp, eta)
    _, B4 = interaction_tensors(A, A4)
    c = 4 * 5.0 * rp**2 * eta * f**2 / (3 * np.pi**2)
    expected = (
        2 * eta * Dd
        + e2 * deviator(np.einsum("nijkl,nkl->nij", A4, Dd))
        + 2 * 2.0 * eta * deviator(A @ Dd + Dd @ A)
        + c * deviator(np.einsum("nijkl,nkl->nij", B4, Dd))
    )
    assert np.allclose(
        deviatoric_stress(viscosity_tensor(A, A4, **FULL), D), expected, rtol=1e-12, atol=1e-6
    )


def test_deviatoric_projection_matches_explicit_double_contraction(suspension_state):
    _, A4 = suspension_state
    explicit = np.einsum("ijmn,...mnop,opkl->...ijkl", P2, A4, P2)
    assert np.allclose(deviatoric_projection(A4), explicit, atol=1e-15)


def test_viscosity_tensor_broadcasts_field_of_viscosities():
    A = random_orientation_tensors(4, seed=2)
    eta = np.array([1.0, 2.0, 3.0, 4.0])
    V = viscosity_tensor(
        A,
        closure("ibof")(A),
        viscosity=eta,
        volume_fraction=0.1,
        aspect_ratio=20.0,
        suspension="batchelor",
    )
    single = viscosity_tensor(
        A[2],
        closure("ibof")(A[2]),
        viscosity=3.0,
        volume_fraction=0.1,
        aspect_ratio=20.0,
        suspension="batchelor",
    )
    assert np.allclose(V[2], single)


def test_interaction_tensors_limits():
    """Isotropic: tr B2 = pi/4 (= Phi1); aligned fibers: B2 = 0 and B4 = 0 (no NaN)."""
    iso = np.eye(3) / 3
    B2, B4 = interaction_tensors(iso, closure("ibof")(iso))
    assert np.trace(B2) == pytest.approx(np.pi / 4, rel=1e-12)
    assert np.allclose(B2, np.pi / 12 * np.eye(3), atol=1e-12)
    ud = np.diag([1.0, 0.0, 0.0])
    B2, B4 = interaction_tensors(ud, closure("quadratic")(ud))
    assert np.all(B2 == 0.0) and np.all(B4 == 0.0)
    A = random_orientation_tensors(3, seed=4)
    B2, B4 = interaction_tensors(A, closure("ibof")(A))
    assert np.allclose(np.einsum("nijkk->nij", B4), B2)
    assert np.allclose(
        symmetrize4_reference(B4), symmetrize4_reference(np.swapaxes(np.swapaxes(B4, 1, 3), 2, 4))
    )


def test_viscosity_tensor_rejects_negative_numbers():
    A = np.eye(3) / 3
    with pytest.raises(ValueError, match=r"shear_number = -1\.0: negative \(expected >= 0\)"):
        viscosity_tensor(A, closure("ibof")(A), viscosity=1.0, shear_number=-1.0)
    with pytest.raises(ValueError, match=r"viscosity = -1\.0 Pa s: negative \(expected > 0 Pa s\)"):
        viscosity_tensor(A, closure("ibof")(A), viscosity=-1.0)


# --------------------------------------------------------------------------------------
# equation of state


def test_linear_eos():
    """p = -K0 de, de = ln(rho0 / rho): 1 % denser than rho0 gives K0 ln(1.01)."""
    eos = LinearEOS()
    assert eos.pressure_from_density(1900 * 1.01, 1900) == pytest.approx(1.9e8 * np.log(1.01))
    assert volumetric_strain(1900.0, 1900.0) == 0.0
    assert np.all(eos.stiffness(np.zeros(3)) == 1.9e8)


def test_tabulated_eos_interpolates_and_extrapolates():
    """Linear inside the table, end segments continued outside (hand values)."""
    eos = TabulatedEOS(strains=[-0.3, -0.1, 0.0], pressures=[15e6, 2e6, 0.0])
    assert eos.pressure(-0.2) == pytest.approx(8.5e6)
    assert eos.pressure(-0.05) == pytest.approx(1e6)
    assert eos.pressure(-0.4) == pytest.approx(15e6 + 6.5e6)
    assert eos.pressure(0.1) == pytest.approx(-2e6)
    assert np.allclose(
        eos.stiffness(np.array([-0.35, -0.2, -0.05, 0.05])), [65e6, 65e6, 20e6, 20e6]
    )


def test_tabulated_eos_equals_linear_for_a_linear_table():
    table = TabulatedEOS(strains=[-0.2, 0.0, 0.1], pressures=[0.2 * 1.9e8, 0.0, -0.1 * 1.9e8])
    de = np.linspace(-0.5, 0.5, 11)
    assert np.allclose(table.pressure(de), LinearEOS().pressure(de))


@pytest.mark.parametrize(
    ("strains", "pressures", "message"),
    [
        ([0.0, -0.1], [0.0, 1e6], r"strains\[1\] - strains\[0\] = -0\.1: not increasing"),
        (
            [-0.1, 0.0],
            [0.0, 1e6],
            r"pressures\[1\] - pressures\[0\] = 1000000\.0 Pa: the pressure increases "
            r"with the strain \(expected <= 0 Pa\)",
        ),
        ([-0.1, 0.0, 0.1], [1e6, 0.0], r"len\(pressures\) = 2: not one pressure per strain"),
    ],
)
def test_tabulated_eos_validation(strains, pressures, message):
    with pytest.raises(ValidationError, match=message):
        TabulatedEOS(strains=strains, pressures=pressures)


# --------------------------------------------------------------------------------------
# friction


def test_friction_hand_values():
    speed = np.array([0.0, 1e-3, 1e-2])
    assert np.allclose(
        friction_law("hydrodynamic", coefficient=3e6).magnitude(speed), [0, 3e3, 3e4]
    )
    assert np.allclose(friction_law("constant", stress=1e5).magnitude(speed), 1e5)
    psi = 1 - np.exp(-speed / 1e-3)
    blend = friction_law("transition")
    assert blend.form == "blend"  # the physics.md form is the default
    assert np.allclose(blend.magnitude(speed), (1 - psi) * 1.5e5 + psi * 3e6 * speed)
    monotone = friction_law("transition", form="monotone")
    fast = np.array([0.1, 1.0])
    assert np.allclose(monotone.magnitude(speed), 1.5e5)  # lambda v < tau0 here
    assert np.allclose(
        monotone.magnitude(fast), 1.5e5 + (1 - np.exp(-fast / 1e-3)) * (3e6 * fast - 1.5e5)
    )


def test_transition_forms_monotone_and_velocity_weakening():
    """The monotone form never decreases with the slip speed; the blend of physics.md
    does (velocity weakening between 0 and about 1 cm/s with the defaults)."""
    speed = np.linspace(0.0, 0.2, 2001)
    assert np.all(np.diff(friction_law("transition", form="monotone").magnitude(speed)) >= 0.0)
    blend = friction_law("transition").magnitude(speed)
    assert blend.min() < 0.25 * blend[0]


def test_transition_limits():
    """Sticking at vanishing slip (tau -> tau0); hydrodynamic power law at large slip."""
    for form in ("monotone", "blend"):
        law = friction_law(
            "transition", sticking_stress=1.5e5, coefficient=3e6, exponent=0.8, form=form
        )
        assert law.magnitude(1e-12) == pytest.approx(1.5e5, rel=1e-8)
        assert law.magnitude(1.0) == pytest.approx(3e6, rel=1e-12)


def test_no_slip_and_free_slip_are_limits_of_hydrodynamic():
    speed = np.array([1e-4, 1e-2])
    assert np.all(
        friction_law("free_slip").magnitude(speed)
        == friction_law("hydrodynamic", coefficient=0).magnitude(speed)
    )
    assert friction_law("no_slip").no_slip and not friction_law("hydrodynamic").no_slip
    assert np.all(np.isinf(friction_law("no_slip").magnitude(speed)))
    assert np.all(friction_law("hydrodynamic", coefficient=1e30).magnitude(speed) > 1e25)


@pytest.mark.parametrize("name", FRICTION_LAWS.names())
def test_friction_traction_opposes_slip(name):
    """t = -tau(|v|) v/|v|, zero at v = 0 for every law."""
    law = friction_law(name)
    v = np.array([[3e-3, -4e-3], [0.0, 0.0]])
    t = law.traction(v)
    assert np.all(t[1] == 0.0)
    if not law.no_slip:
        assert np.allclose(t[0], -law.magnitude(5e-3) * v[0] / 5e-3)


def test_friction_rejects_bad_parameters():
    with pytest.raises(ValidationError, match="coefficient"):
        friction_law("hydrodynamic", coefficient=-1.0)
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        friction_law("constant", tau=1.0)
    with pytest.raises(ValueError, match="allowed: hydrodynamic, constant, threshold, transition"):
        friction_law("coulomb")


def blend_potential(speed, tau0=1.5e5, coefficient=3e6, vt=1e-3):
    """phi(s) = int_0^s tau of the blend law with m = 1, in closed form:
    tau0 vt (1 - e) + lambda s^2 / 2 - lambda vt (vt - e (s + vt)), e = exp(-s / vt)."""
    e = np.exp(-speed / vt)
    return (
        tau0 * vt * (1 - e)
        + coefficient * speed**2 / 2
        - coefficient * vt * (vt - e * (speed + vt))
    )


def test_relaxed_blend_is_the_convex_envelope_hand_values():
    """Defaults (tau0 = 150 kPa, lambda = 3 MN s/m^3, m = 1, v_t = 1 mm/s): the tangent
    speed s* solves tau(s*) s* = phi(s*) with the closed-form phi; since exp(-s*/v_t) ~ 5e-5,
    s* ~ sqrt(2 (tau0 v_t - lambda v_t^2) / lambda) = 9.899 mm/s and tau_c ~ lambda s* =
    29.70 kPa. The relaxed law is tau_c below s*, the blend above, continuous and
    non-decreasing; its potential lies below phi (an envelope) and touches it at s*."""
    blend = friction_law("transition")
    relaxed = relaxed_friction(blend)
    star, plateau = relaxed.plateau_speed, relaxed.plateau_stress
    assert star == pytest.approx(9.897e-3, rel=2e-4)
    assert star == pytest.approx(np.sqrt(2 * (150.0 - 3.0) / 3e6), rel=1e-3)
    assert plateau == pytest.approx(29.70e3, rel=2e-4)
    assert plateau * star == pytest.approx(blend_potential(star), rel=1e-10)
    assert float(blend.magnitude(star)) == pytest.approx(plateau, rel=1e-10)
    speed = np.linspace(0.0, 0.05, 5001)
    tau = relaxed.magnitude(speed)
    assert np.all(np.diff(tau) >= 0.0) and not weakens(relaxed)
    assert np.all(tau[speed < star] == plateau)
    assert np.array_equal(tau[speed >= star], blend.magnitude(speed[speed >= star]))
    envelope = np.where(speed < star, plateau * speed, blend_potential(speed))
    assert np.all(envelope <= blend_potential(speed) * (1 + 1e-12) + 1e-12)


def test_relaxed_friction_keeps_laws_that_do_not_weaken():
    for law in (
        friction_law("transition", form="monotone"),
        friction_law("hydrodynamic"),
        friction_law("constant"),
        friction_law("free_slip"),
    ):
        assert not weakens(law)
        assert relaxed_friction(law) is law
    assert weakens(friction_law("transition"))


def test_volumetric_strain_and_fit_inputs_are_refused_with_name_value_and_range():
    with pytest.raises(
        ValueError, match=r"^density\[1\] = 0\.0 kg/m\^3: not positive \(expected > 0 kg/m\^3\)$"
    ):
        volumetric_strain(np.array([1900.0, 0.0]), 1900.0)
    with pytest.raises(ValueError, match=r"^reference_density = -1\.0 kg/m\^3: not positive"):
        volumetric_strain(1900.0, -1.0)
    with pytest.raises(
        ValueError, match=r"^viscosity\[1\] = 0\.0 Pa s: zero \(expected > 0 Pa s\)$"
    ):
        fit_cross_wlf([300.0, 310.0], [1.0, 1.0], [1e5, 0.0])
    with pytest.raises(ValueError, match=r"^shear_rate\.size = 1: not one value per temperature"):
        fit_cross_wlf([300.0, 310.0], [1.0], [1e5, 1e5])
