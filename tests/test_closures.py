"""Closures against fiberoripy (reference implementation) and analytical properties."""

from __future__ import annotations

import numpy as np
import pytest
from fiberoripy import closures as reference

from smcsim.orientation import closure, closure_names
from smcsim.tensors import symmetrize4_reference

from .conftest import SPECIAL_STATES, random_orientation_tensors

#: fiberoripy's name of each registered closure; a new closure must be added here.
FIBERORIPY_NAMES = {
    "linear": "LINEAR",
    "quadratic": "QUADRATIC",
    "hybrid": "HYBRID",
    "ibof": "IBOF",
    "orf": "ORF",
    "orw": "ORW",
    "orw3": "ORW3",
}
FULLY_SYMMETRIC = {"linear", "ibof", "orf", "orw", "orw3"}


def test_registry_holds_the_documented_closures():
    assert set(closure_names()) == set(FIBERORIPY_NAMES)


@pytest.mark.parametrize("name", closure_names())
def test_closure_matches_fiberoripy(name, orientation_batch):
    """Every closure agrees with fiberoripy's to 1e-10 on random and special states."""
    ours = closure(name)(orientation_batch)
    theirs = reference.compute_closure(orientation_batch, FIBERORIPY_NAMES[name])
    assert ours.shape == (len(orientation_batch), 3, 3, 3, 3)
    assert np.abs(ours - theirs).max() < 1e-10


@pytest.mark.parametrize("name", closure_names())
def test_closure_contracts_to_second_order(name, orientation_batch):
    """Normalisation A4_ijkk = A_ij for every closure."""
    A4 = closure(name)(orientation_batch)
    assert np.abs(np.einsum("nijkk->nij", A4) - orientation_batch).max() < 1e-10


@pytest.mark.parametrize("name", sorted(FULLY_SYMMETRIC))
def test_closure_is_fully_symmetric(name, orientation_batch):
    A4 = closure(name)(orientation_batch)
    assert np.abs(symmetrize4_reference(A4) - A4).max() < 1e-13


@pytest.mark.parametrize("name", closure_names())
def test_closure_keeps_batch_shape(name):
    A = random_orientation_tensors(24, seed=3)
    flat = closure(name)(A)
    shaped = closure(name)(A.reshape(2, 3, 4, 3, 3))
    assert shaped.shape == (2, 3, 4, 3, 3, 3, 3)
    assert np.array_equal(shaped.reshape(flat.shape), flat)
    assert closure(name)(A[0]).shape == (3, 3, 3, 3)


def test_ibof_isotropic_values():
    """A = I/3: A1111 = 1/5, A1122 = 1/15 (exact isotropic A4, Chung & Kwon 2002)."""
    A4 = closure("ibof")(SPECIAL_STATES["isotropic"])
    assert abs(A4[0, 0, 0, 0] - 1 / 5) < 1e-12
    assert abs(A4[0, 0, 1, 1] - 1 / 15) < 1e-12
    assert abs(A4[2, 2, 2, 2] - 1 / 5) < 1e-12


def test_ibof_planar_isotropic_value():
    """A = diag(1/2, 1/2, 0): IBOF gives A1111 = 0.375007 (physics.md; exact 3/8)."""
    A4 = closure("ibof")(SPECIAL_STATES["planar_isotropic"])
    assert abs(A4[0, 0, 0, 0] - 0.375007) < 5e-7


def test_linear_closure_is_exact_for_isotropic_state():
    """The isotropic A4 = (d_ij d_kl + d_ik d_jl + d_il d_jk)/15."""
    d = np.eye(3)
    exact = (
        np.einsum("ij,kl->ijkl", d, d)
        + np.einsum("ik,jl->ijkl", d, d)
        + np.einsum("il,jk->ijkl", d, d)
    ) / 15
    assert np.abs(closure("linear")(SPECIAL_STATES["isotropic"]) - exact).max() < 1e-15


@pytest.mark.parametrize("name", ["quadratic", "hybrid"])
def test_quadratic_and_hybrid_exact_for_one_direction(name):
    """A = p p: A4 = p p p p exactly (hybrid has f = 1 there)."""
    p = np.array([1.0, 2.0, 2.0]) / 3.0
    A = np.outer(p, p)
    assert np.abs(closure(name)(A) - np.einsum("i,j,k,l->ijkl", p, p, p, p)).max() < 1e-14


def test_unknown_closure_lists_allowed_names():
    with pytest.raises(ValueError, match="allowed: linear, quadratic, hybrid, ibof"):
        closure("IBOF")


@pytest.mark.parametrize("name", closure_names())
def test_closure_writes_into_out(name):
    A = random_orientation_tensors(6, seed=4).reshape(2, 3, 3, 3)
    out = np.empty((2, 3, 3, 3, 3, 3))
    result = closure(name)(A, out=out)
    assert np.shares_memory(result, out)
    assert np.array_equal(out, closure(name)(A))
    with pytest.raises(
        ValueError,
        match=r"^out\.shape = \(6, 3, 3, 3, 3\): wrong shape \(expected \(2, 3, 3, 3, 3, 3\)\)$",
    ):
        closure(name)(A, out=np.empty((6, 3, 3, 3, 3)))
    with pytest.raises(ValueError, match=r"^out\.dtype = 'float32': not float64"):
        closure(name)(A, out=np.empty(out.shape, dtype=np.float32))
    with pytest.raises(ValueError, match=r"^out\.flags\.c_contiguous = False: not C-contiguous"):
        closure(name)(A, out=np.empty((*out.shape[:-1], 6))[..., ::2])


def test_new_output_restores_numpy_huge_page_setting():
    """New outputs are allocated without huge-page advice; numpy's switch is restored."""
    from smcsim.orientation import closures

    switch = closures._SET_HUGEPAGE
    if switch is None:
        pytest.skip("this numpy has no huge-page switch")
    original = switch(True)
    try:
        closure("ibof")(random_orientation_tensors(4, seed=1))
        assert switch(True) is True
    finally:
        switch(original)
