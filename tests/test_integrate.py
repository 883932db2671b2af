"""Batched integration against per-point references and Jeffery's analytical orbit."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from fiberoripy import orientation as reference
from fiberoripy.closures import IBOF_closure, quadratic_closure
from scipy.integrate import solve_ivp

from smcsim.orientation import (
    IntegrationStats,
    evolve,
    jeffery_angle,
    jeffery_period,
    model_names,
    shape_factor,
    shear_elongation,
    simple_shear,
)

from .conftest import random_orientation_tensors
from .test_models import REFERENCE


def reference_solution(A0, L_of_t, t, model, xi, closure=IBOF_closure, **parameters):
    """Tight per-point solution with fiberoripy's right-hand side (rtol 1e-11, atol 1e-13)."""
    function = REFERENCE[model][0]
    out = []
    for a0 in A0:
        solution = solve_ivp(
            reference.integrate_ori_ode,
            (t[0], t[-1]),
            a0.ravel(),
            t_eval=t,
            method="DOP853",
            rtol=1e-11,
            atol=1e-13,
            args=(L_of_t, closure, function, {"xi": xi, **parameters}),
        )
        assert solution.success
        out.append(solution.y.T.reshape(len(t), 3, 3))
    return np.stack(out, axis=1)


@pytest.mark.parametrize(
    ("model", "parameters", "flow"),
    [
        ("folgar_tucker", {"Ci": 0.01}, simple_shear(1.0)),
        ("rsc", {"Ci": 0.01, "kappa": 0.2}, shear_elongation(1.0, 0.2)),
        ("iard", {"Ci": 0.02, "Cm": 0.5}, simple_shear(2.0)),
    ],
)
def test_evolve_matches_tight_reference_per_point(model, parameters, flow):
    """Batched adaptive DP5(4) at default tolerances == per-point DOP853 at 1e-11, to 1e-6."""
    A0 = np.concatenate([[np.eye(3) / 3], random_orientation_tensors(5, seed=21)])
    t = flow.time_for_strain(np.linspace(0.0, 20.0, 21))
    ours = evolve(A0, flow.velocity_gradient, t, model=model, xi=0.95, **parameters)
    theirs = reference_solution(A0, lambda s: flow.velocity_gradient, t, model, 0.95, **parameters)
    assert ours.shape == (len(t), len(A0), 3, 3)
    assert np.abs(ours - theirs).max() < 1e-6


def test_evolve_with_time_dependent_velocity_gradient():
    """L(t) callable: oscillating shear plus elongation, against the tight reference."""

    def L(t):
        out = np.zeros((3, 3))
        out[0, 1] = np.cos(t)
        out[0, 0], out[1, 1] = 0.3 * np.sin(2 * t), -0.3 * np.sin(2 * t)
        return out

    A0 = random_orientation_tensors(4, seed=5)
    t = np.linspace(0.0, 10.0, 11)
    ours = evolve(A0, L, t, model="folgar_tucker", xi=0.9, Ci=0.005)
    theirs = reference_solution(A0, L, t, "folgar_tucker", 0.9, Ci=0.005)
    assert np.abs(ours - theirs).max() < 1e-6


def test_error_decreases_with_tolerance():
    """The global error follows the requested tolerance (not a fixed small error)."""
    flow = simple_shear(1.0)
    A0 = np.eye(3)[None] / 3
    t = np.array([0.0, 30.0])
    exact = reference_solution(
        A0, lambda s: flow.velocity_gradient, t, "folgar_tucker", 1.0, Ci=0.01
    )
    errors = []
    for rtol in (1e-4, 1e-6, 1e-8):
        A = evolve(
            A0,
            flow.velocity_gradient,
            t,
            model="folgar_tucker",
            xi=1.0,
            Ci=0.01,
            rtol=rtol,
            atol=rtol * 1e-2,
        )
        errors.append(np.abs(A - exact).max())
    assert errors[0] > errors[1] > errors[2]
    assert all(e < 100 * r for e, r in zip(errors, (1e-4, 1e-6, 1e-8), strict=True))


@pytest.mark.parametrize(("re", "phi0"), [(5.0, 0.0), (20.0, 0.3)])
def test_jeffery_orbit_single_fiber(re, phi0):
    """A0 = p0 p0, Jeffery + quadratic closure (exact for one direction), v = g y e_x:
    A stays rank one, A = p p with p = (sin phi, cos phi, 0) and phi = jeffery_angle
    (thesis 2.22), and A returns to A0 after the period T = 2 pi (re + 1/re) / g."""
    g = 2.0
    period = jeffery_period(g, re)
    t = np.linspace(0.0, 1.5 * period, 61)
    t = np.sort(np.append(t, period))
    p0 = np.array([np.sin(phi0), np.cos(phi0), 0.0])
    A = evolve(
        np.outer(p0, p0),
        simple_shear(g).velocity_gradient,
        t,
        model="jeffery",
        xi=float(shape_factor(re)),
        closure="quadratic",
        rtol=1e-10,
        atol=1e-12,
    )
    phi = jeffery_angle(t, g, re, phi0)
    p = np.stack([np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=-1)
    assert np.abs(A - np.einsum("ti,tj->tij", p, p)).max() < 1e-7
    eigenvalues = np.linalg.eigvalsh(A)
    assert np.abs(eigenvalues[:, :2]).max() < 1e-7
    at_period = A[np.searchsorted(t, period)]
    assert np.abs(at_period - np.outer(p0, p0)).max() < 1e-7


@pytest.mark.parametrize("model", model_names())
def test_trace_stays_one(model):
    _, parameters = REFERENCE[model]
    A0 = random_orientation_tensors(6, seed=2)
    flow = shear_elongation(1.0, 0.3)
    A = evolve(A0, flow.velocity_gradient, np.linspace(0, 10, 6), model=model, xi=0.9, **parameters)
    assert np.abs(np.trace(A, axis1=-2, axis2=-1) - 1.0).max() < 1e-12


def test_batched_equals_individual_runs():
    """One batch-wide step size: each point agrees with its own run within the tolerance."""
    A0 = random_orientation_tensors(8, seed=9)
    flow = simple_shear(1.0)
    t = np.linspace(0.0, 10.0, 5)
    batched = evolve(
        A0.reshape(2, 4, 3, 3), flow.velocity_gradient, t, model="folgar_tucker", xi=0.9, Ci=0.01
    )
    single = evolve(A0[5], flow.velocity_gradient, t, model="folgar_tucker", xi=0.9, Ci=0.01)
    assert batched.shape == (5, 2, 4, 3, 3)
    assert single.shape == (5, 3, 3)
    assert np.abs(batched[:, 1, 1] - single).max() < 1e-7


def test_per_point_velocity_gradients():
    """L may differ per point: (N, 3, 3) with A0 (N, 3, 3)."""
    A0 = np.broadcast_to(np.eye(3) / 3, (2, 3, 3))
    L = np.zeros((2, 3, 3))
    L[0, 0, 1] = 1.0
    L[1, 1, 0] = 1.0
    A = evolve(A0, L, np.array([0.0, 5.0]), model="jeffery", xi=1.0)
    swap = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]])
    assert np.allclose(A[-1, 1], swap @ A[-1, 0] @ swap, atol=1e-8)


def test_stats_are_counted():
    stats = IntegrationStats()
    evolve(
        np.eye(3) / 3,
        simple_shear().velocity_gradient,
        np.linspace(0, 5, 3),
        model="jeffery",
        xi=1.0,
        stats=stats,
    )
    assert stats.accepted_steps > 0
    assert stats.rate_evaluations >= 6 * stats.accepted_steps


def test_fiber_at_rest_does_not_move():
    A0 = random_orientation_tensors(3, seed=1)
    A = evolve(A0, np.zeros((3, 3)), np.array([0.0, 100.0]), model="iard", xi=1.0, Ci=0.1, Cm=0.5)
    assert np.array_equal(A[-1], A0)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"A0": np.eye(3)}, ValueError, r"trace of A0 = 3\.0: not 1 \(expected 1 within"),
        (
            {"t": np.array([1.0, 0.0])},
            ValueError,
            r"^t\[1\] - t\[0\] = -1\.0 s: decreasing \(expected >= 0 s\)$",
        ),
        ({"t": np.array([])}, ValueError, r"^len\(t\) = 0: no times"),
        ({"Ci": 0.1, "model": "jeffery"}, TypeError, "unexpected parameter"),
        ({"rtol": 0.0}, ValueError, r"^rtol = 0\.0: zero \(expected > 0\)$"),
        ({"model": "jefery"}, ValueError, "allowed: jeffery"),
        ({"threads": 0}, ValueError, r"^threads = 0: too small \(expected an integer in \[1, "),
    ],
)
def test_evolve_rejects_bad_input(kwargs, error, match):
    arguments = {"A0": np.eye(3) / 3, "t": np.array([0.0, 1.0]), "model": "folgar_tucker"}
    arguments.update(kwargs)
    A0, t = arguments.pop("A0"), arguments.pop("t")
    with pytest.raises(error, match=match):
        evolve(A0, simple_shear().velocity_gradient, t, xi=1.0, **arguments)


def test_quadratic_closure_reference_is_fiberoripy():
    """Guard for the orbit test: fiberoripy's quadratic closure is A_ij A_kl."""
    A = random_orientation_tensors(2, seed=0)
    assert np.allclose(quadratic_closure(A), np.einsum("nij,nkl->nijkl", A, A))


def test_explicit_thread_count_gives_the_same_result():
    """threads only changes the parallel split, not the arithmetic per point."""
    A0 = random_orientation_tensors(16, seed=3)
    L = simple_shear().velocity_gradient
    t = np.linspace(0.0, 5.0, 3)
    one = evolve(A0, L, t, model="folgar_tucker", xi=0.9, Ci=0.01, threads=1)
    most = numba.config.NUMBA_NUM_THREADS
    two = evolve(A0, L, t, model="folgar_tucker", xi=0.9, Ci=0.01, threads=most)
    assert np.array_equal(one, two)
