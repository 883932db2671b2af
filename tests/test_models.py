"""Orientation models against fiberoripy, the Jeffery limit and rest states."""

from __future__ import annotations

import numpy as np
import pytest
from fiberoripy import orientation as reference
from fiberoripy.closures import IBOF_closure

from smcsim.orientation import MODELS, model_names, rate

from .conftest import SPECIAL_STATES, random_orientation_tensors

#: fiberoripy's function of each model and non-trivial literature parameters to test with.
#: A new model must be added here.
REFERENCE = {
    "jeffery": (reference.jeffery_ode, {}),
    "folgar_tucker": (reference.folgar_tucker_ode, {"Ci": 0.01}),
    "maier_saupe": (reference.maier_saupe_ode, {"Ci": 0.01, "U0": 0.05}),
    "iard": (reference.iard_ode, {"Ci": 0.02, "Cm": 0.5}),
    "pard": (reference.pard_ode, {"Ci": 0.02, "Omega": 0.8}),
    "mrd": (reference.mrd_ode, {"Ci": 0.02, "D1": 1.0, "D2": 0.7, "D3": 0.2}),
    "rsc": (reference.rsc_ode, {"Ci": 0.01, "kappa": 0.2}),
    "ard_rsc": (
        reference.ard_rsc_ode,
        {"b1": 1e-3, "b2": -2e-3, "b3": 3e-3, "b4": 1e-4, "b5": -1e-4, "kappa": 0.3},
    ),
}


@pytest.fixture(scope="module")
def random_state():
    rng = np.random.default_rng(11)
    A = random_orientation_tensors(40, seed=12)
    L = rng.normal(size=(40, 3, 3))
    return A, L


def test_registry_holds_the_documented_models():
    assert set(model_names()) == set(REFERENCE)


@pytest.mark.parametrize("name", model_names())
def test_rate_matches_fiberoripy(name, random_state):
    """dA/dt agrees with fiberoripy's per-point ODE to 1e-10 for random (A, L), IBOF closure."""
    A, L = random_state
    function, parameters = REFERENCE[name]
    ours = rate(name, A, L, xi=0.93, closure="ibof", **parameters)
    A4 = IBOF_closure(A)
    theirs = np.array(
        [
            function(A[n], A4[n], 0.5 * (L[n] + L[n].T), 0.5 * (L[n] - L[n].T), 0.93, **parameters)
            for n in range(len(A))
        ]
    )
    assert np.abs(ours - theirs).max() < 1e-10


@pytest.mark.parametrize("name", model_names())
def test_default_parameters_reduce_to_jeffery(name, random_state):
    """Every model with its default (literature-limit) parameters is Jeffery's equation."""
    A, L = random_state
    assert np.abs(rate(name, A, L, xi=0.8) - rate("jeffery", A, L, xi=0.8)).max() < 1e-13


@pytest.mark.parametrize("closure_name", ["ibof", "quadratic", "orw3"])
@pytest.mark.parametrize("name", model_names())
def test_no_nan_at_rest(name, closure_name):
    """L = 0 gives dA/dt = 0 (finite) for every model, also at degenerate eigenvalues."""
    A = np.concatenate([np.stack(list(SPECIAL_STATES.values())), random_orientation_tensors(5, 1)])
    _, parameters = REFERENCE[name]
    result = rate(name, A, np.zeros((3, 3)), xi=0.9, closure=closure_name, **parameters)
    assert np.all(np.isfinite(result))
    assert np.abs(result).max() == 0.0


@pytest.mark.parametrize("name", model_names())
def test_rate_is_traceless_and_symmetric(name, random_state):
    """tr(dA/dt) = 0 keeps tr A = 1; dA/dt is symmetric."""
    A, L = random_state
    _, parameters = REFERENCE[name]
    result = rate(name, A, L, xi=0.9, **parameters)
    assert np.abs(np.trace(result, axis1=1, axis2=2)).max() < 1e-12
    assert np.abs(result - np.swapaxes(result, 1, 2)).max() < 1e-12


@pytest.mark.parametrize("name", model_names())
def test_rate_broadcasts_constant_velocity_gradient(name, random_state):
    A, L = random_state
    _, parameters = REFERENCE[name]
    batched = rate(name, A.reshape(4, 10, 3, 3), L[0], xi=0.9, **parameters)
    single = rate(name, A[13], L[0], xi=0.9, **parameters)
    assert batched.shape == (4, 10, 3, 3)
    assert np.allclose(batched[1, 3], single, atol=1e-15)


@pytest.mark.parametrize("name", model_names())
def test_unknown_parameter_raises_type_error(name):
    with pytest.raises(TypeError, match="unexpected parameter"):
        rate(name, np.eye(3) / 3, np.zeros((3, 3)), xi=1.0, Cii=0.1)


def test_out_of_range_parameter_names_field_and_range():
    with pytest.raises(ValueError, match=r"kappa = 1.5 is outside the allowed range \[0.0, 1.0\]"):
        rate("rsc", np.eye(3) / 3, np.zeros((3, 3)), xi=1.0, kappa=1.5)
    with pytest.raises(ValueError, match=r"^xi = 1\.5: too large \(expected in \[-1, 1\]\)$"):
        rate("jeffery", np.eye(3) / 3, np.zeros((3, 3)), xi=1.5)


def test_folgar_tucker_isotropic_diffusion_term():
    """Folgar-Tucker minus Jeffery = 2 Ci gamma_dot (I - 3A) (thesis 2.30)."""
    A = random_orientation_tensors(3, 5)
    L = np.zeros((3, 3))
    L[0, 1] = 2.0
    difference = rate("folgar_tucker", A, L, xi=0.9, Ci=0.05) - rate("jeffery", A, L, xi=0.9)
    assert np.allclose(difference, 2 * 0.05 * 2.0 * (np.eye(3) - 3 * A), atol=1e-14)


def test_model_parameters_are_documented():
    for name in model_names():
        spec = MODELS[name]
        assert spec.reference, name
        assert set(spec.bounds) <= set(spec.defaults), name
