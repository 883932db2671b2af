"""The limited second-order transport of the fiber orientation
(smcsim.flow.orientation_transport, ``[run] orientation_transport = "second_order"``)."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.flow.fibers import orientation_of, orientation_rows
from smcsim.flow.orientation_transport import limited_orientation
from smcsim.io.schema import load_case, parse_case
from smcsim.simulation.flow import FlowRunModel, build_flow_model


def random_orientation(shape, rng, rank=3):
    p = rng.normal(size=(*shape, rank, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    w = rng.uniform(size=(*shape, rank))
    w /= w.sum(axis=-1, keepdims=True)
    return np.einsum("...k,...ki,...kj->...ij", w, p, p)


def one_row_step(A, flux, mass):
    """Donor-cell step of a row of cells (n, 1, 1) along x with the face fluxes ``flux``
    (n - 1,) (SMC volume, + towards higher x; density 1): the rows after the donor-cell
    step, the mass after it and the inflows per axis as donor_cell_step returns them."""
    n = A.shape[0]
    rows = orientation_rows(mass, A)
    low = np.zeros((n, 1, 1))
    high = np.zeros((n, 1, 1))
    low[1:, 0, 0] = np.clip(flux, 0, None)
    high[:-1, 0, 0] = np.clip(-flux, 0, None)
    donor = np.where(flux > 0, np.arange(n - 1), np.arange(1, n))
    receiver = np.where(flux > 0, np.arange(1, n), np.arange(n - 1))
    new_rows, new_mass = rows.copy(), mass.copy()
    carried = np.abs(flux)[None, :] * rows[:, donor, 0, 0] / mass[donor, 0, 0]
    np.add.at(new_rows[:, :, 0, 0], (slice(None), donor), -carried)
    np.add.at(new_rows[:, :, 0, 0], (slice(None), receiver), carried)
    np.add.at(new_mass[:, 0, 0], donor, -np.abs(flux))
    np.add.at(new_mass[:, 0, 0], receiver, np.abs(flux))
    empty = (np.zeros((n, 1, 1)), np.zeros((n, 1, 1)))
    return new_rows, new_mass, [(low, high), empty, empty]


@pytest.mark.parametrize("seed", range(6))
def test_limited_step_conserves_and_keeps_orientation_tensors(seed):
    """Random orientation tensors (rank 1 to 3) in a row of 40 cells and random face fluxes
    up to 45 % of a cell's mass each way: the limited second-order step conserves the sum
    of m A to rounding, keeps tr A = 1 and no eigenvalue below the donor-cell step's
    smallest (or 0)."""
    rng = np.random.default_rng(seed)
    n = 40
    A = random_orientation((n, 1, 1), rng, rank=int(rng.integers(1, 4)))
    mass = np.ones((n, 1, 1))
    flux = rng.uniform(-0.45, 0.45, size=n - 1)
    first, mass_after, inflows = one_row_step(A, flux, mass)
    rows = limited_orientation(first, mass_after, orientation_rows(mass, A), mass, mass, inflows)
    np.testing.assert_allclose(rows.sum(axis=(1, 2, 3)), first.sum(axis=(1, 2, 3)), atol=1e-13)
    new = orientation_of(rows, mass_after)
    np.testing.assert_allclose(np.trace(new, axis1=-2, axis2=-1), 1.0, atol=1e-13)
    floor = min(np.linalg.eigvalsh(orientation_of(first, mass_after)).min(), 0.0)
    assert np.linalg.eigvalsh(new).min() >= floor - 1e-13


def test_smooth_profile_moves_with_less_smearing():
    """A smooth A_xx profile (a tanh step over 8 cells, fibers turning from x to y) moved
    by a uniform flux of 0.3 cells per step over 40 steps: the second-order result stays
    closer to the exact translation than the donor-cell one (half its error or less)."""
    n, courant, steps = 120, 0.3, 40

    def profile(x):
        s = 0.5 * (1 + np.tanh((x - 40.0) / 4.0))
        A = np.zeros((x.size, 1, 1, 3, 3))
        A[:, 0, 0, 0, 0] = 1 - s
        A[:, 0, 0, 1, 1] = s
        return A

    x = np.arange(n, dtype=float)
    errors = {}
    for order in ("first", "second"):
        A = profile(x)
        mass = np.ones((n, 1, 1))
        for _ in range(steps):
            flux = np.full(n - 1, courant)
            flux[:5] = 0.0  # the inflow end: no SMC enters from outside the row
            first, mass_after, inflows = one_row_step(A, flux, mass)
            rows = first
            if order == "second":
                rows = limited_orientation(
                    first, mass_after, orientation_rows(mass, A), mass, mass, inflows
                )
            A = orientation_of(rows, mass_after)
            mass = mass_after
        exact = profile(x - courant * steps)
        inner = slice(20, 100)
        errors[order] = np.abs(A[inner, ..., 0, 0] - exact[inner, ..., 0, 0]).max()
    assert errors["second"] < 0.5 * errors["first"]


def two_stack_case(transport: str):
    """Two stacks side by side at the closed end of a frictionless channel, fibers along
    x in the first 16 mm and along y in the next 16 mm, the orientation only carried
    (``model = "none"``), closed from 6 to 2.5 mm: the interface between them travels
    out with the SMC."""
    data = load_case("square_stack").model_dump()
    data.update(
        name="two_orientations",
        mold={"kind": "flat_channel", "length": 0.1, "width": 0.02, "gap": 0.006,
              "temperature": 298.15},
        charge=[
            {"origin": [0.0, 0.0, 0.0], "size": [0.016, 0.02, 0.006],
             "initial_orientation": "unidirectional_x"},
            {"origin": [0.016, 0.0, 0.0], "size": [0.016, 0.02, 0.006],
             "initial_orientation": "unidirectional_y"},
        ],
        fibers={"volume_fraction": 0.0, "aspect_ratio": 20.0},
        orientation={"model": "none"},
        friction={"model": "free_slip"},
        grid={"spacing": [2.0e-3, 0.02, 1.0e-3]},
        run={"final_gap": 0.0025, "orientation_transport": transport},
        press={"profile": [[0.006, 1.0e-3]]},
    )  # fmt: skip
    data["material"]["compressible"] = False
    return parse_case(data)


def run_to_the_end(case):
    model = build_flow_model(case)
    run = FlowRunModel(model)
    state = run.initial_state()
    while True:
        step = run.prepare(state, np.inf)
        if step is None or run.finished(state, step):
            return state.flow
        state = run.advance(state, step)


def test_interface_between_two_orientations_stays_sharper_in_the_channel():
    """The two-stack channel: with the second-order transport the columns where the
    mass-weighted A_xx lies between 0.05 and 0.95 are at most 10 (measured 8) against at
    least 14 with the donor-cell transport (measured 16), while the sum of m A is the same
    and every A keeps trace 1 and no negative eigenvalue."""
    mixed, totals = {}, {}
    for transport in ("first_order", "second_order"):
        flow = run_to_the_end(two_stack_case(transport))
        A = flow.orientation_tensor()
        column_mass = flow.mass.sum(axis=(1, 2))
        A_xx = np.einsum("ijk,ijk->i", flow.mass, A[..., 0, 0]) / np.maximum(column_mass, 1e-300)
        mixed[transport] = int(((A_xx > 0.05) & (A_xx < 0.95) & (column_mass > 0)).sum())
        totals[transport] = flow.orientation.reshape(6, -1).sum(axis=1)
        held = flow.mass > 0
        np.testing.assert_allclose(np.trace(A[held], axis1=1, axis2=2), 1.0, atol=1e-12)
        assert np.linalg.eigvalsh(A[held]).min() >= -1e-12
    assert mixed["second_order"] <= 10 and mixed["first_order"] >= 14
    np.testing.assert_allclose(totals["second_order"], totals["first_order"], rtol=1e-12,
                               atol=1e-12 * np.abs(totals["first_order"]).max())  # fmt: skip
