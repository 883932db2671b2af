"""Fibers on the double curved dome (built-in case ``dome_split_fibers``, thesis 8.1): the
orientation at the knit line of the two stacks, first- and second-order transport side by
side, and the surface frame it is read in (smcsim.analysis.surface_frame)."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.analysis import column_mean, frame_components, lower_surface, surface_frame
from smcsim.io.schema import load_case
from smcsim.simulation.flow import FlowRunModel, build_flow_model

COARSE = {"grid.spacing": [4e-3, 4e-3, 1e-3]}
"""The case's own grid, the reduced grid of tests/test_flow_molds.py (30 x 24 x 21 cells,
about a minute a run with fibers), stated so that the measured numbers keep their grid."""


# -- the surface frame ------------------------------------------------------------------


def test_frame_of_a_flat_surface_is_the_grid_axes():
    frame = surface_frame(np.full((4, 3), 0.002), (1e-3, 1e-3))
    np.testing.assert_allclose(frame, np.broadcast_to(np.eye(3), (4, 3, 3, 3)), atol=1e-15)


def test_frame_of_an_inclined_plane():
    """``z = a x + b y``: t1 along (1, 0, a), n along (-a, -b, 1), the frame orthonormal,
    and a fiber along t1 (or along n) reads 1 in that component and 0 in the others."""
    a, b = 0.3, -0.2
    x, y = np.meshgrid(np.arange(5) * 1e-3, np.arange(4) * 1e-3, indexing="ij")
    frame = surface_frame(a * x + b * y, (1e-3, 1e-3))
    t1 = np.array([1, 0, a]) / np.hypot(1, a)
    np.testing.assert_allclose(frame[..., 0, :], np.broadcast_to(t1, (5, 4, 3)))
    normal = np.array([-a, -b, 1.0]) / np.linalg.norm([-a, -b, 1.0])
    np.testing.assert_allclose(frame[..., 2, :], np.broadcast_to(normal, (5, 4, 3)), atol=1e-12)
    np.testing.assert_allclose(
        frame @ np.swapaxes(frame, -1, -2), np.broadcast_to(np.eye(3), (5, 4, 3, 3)), atol=1e-12
    )
    for row in (0, 2):
        p = frame[..., row, :]
        A = np.einsum("ija,ijb->ijab", p, p)[:, :, None]  # nz = 1
        parts = frame_components(A, frame)
        expected = np.zeros(3)
        expected[row] = 1.0
        np.testing.assert_allclose(parts[:, :, 0], np.broadcast_to(expected, (5, 4, 3)), atol=1e-12)


def test_components_sum_to_the_trace_and_column_mean_weights_by_mass():
    rng = np.random.default_rng(1)
    M = rng.normal(size=(3, 3, 2, 3, 3))
    A = M @ np.swapaxes(M, -1, -2)
    A /= np.trace(A, axis1=-2, axis2=-1)[..., None, None]
    frame = surface_frame(rng.normal(size=(3, 3)) * 1e-3, (1e-3, 2e-3))
    parts = frame_components(A, frame)
    np.testing.assert_allclose(parts.sum(axis=-1), 1.0, atol=1e-12)
    mass = np.zeros((3, 3, 2))
    mass[..., 0], mass[..., 1] = 1.0, 3.0
    mass[0, 0] = 0.0
    mean = column_mean(parts, mass)
    np.testing.assert_allclose(mean[1:, 1:], 0.25 * parts[1:, 1:, 0] + 0.75 * parts[1:, 1:, 1])
    assert np.isnan(mean[0, 0]).all()
    with pytest.raises(ValueError, match="height"):
        surface_frame(np.zeros((1, 3)), (1e-3, 1e-3))


def test_lower_surface_is_the_bottom_of_the_lowest_open_cell():
    is_open = np.array([[[False, True, True], [True, True, False]]])
    bottom = np.array([[[np.nan, 1e-3, 2e-3], [0.0, 1e-3, np.nan]]])
    np.testing.assert_array_equal(lower_surface(is_open, bottom), [[1e-3, 0.0]])
    with pytest.raises(ValueError, match="open cell"):
        lower_surface(np.zeros((1, 1, 2), dtype=bool), np.zeros((1, 1, 2)))


# -- the knit line ----------------------------------------------------------------------


def final_flow(**overrides):
    """Model and flow state at the end of ``dome_split_fibers`` on the reduced grid."""
    model = build_flow_model(load_case("dome_split_fibers", COARSE | overrides))
    run = FlowRunModel(model)
    state = run.initial_state()
    while True:
        step = run.prepare(state, np.inf)
        if step is None or run.finished(state, step):
            return model, state.flow
        state = run.advance(state, step)


def knit_line_orientation(model, flow):
    """Mass-weighted mean ``(A_across, A_along, A_normal)`` in the knit band (the columns
    within one cell of x = 60 mm, 12 mm clear of the side walls) and in the columns more
    than 20 mm from it, read in the frame of the lower mold's surface (across the knit
    line: t1, in the x-z plane; along it: t2), and the share of knit columns whose mean
    A_along exceeds A_across."""
    layout = model.solver.layout(flow)
    surface = lower_surface(layout.is_open, layout.bottom)
    dx, dy, _ = model.grid.spacing
    parts = frame_components(flow.orientation_tensor(), surface_frame(surface, (dx, dy)))
    x, y = model.grid.cell_centers(0), model.grid.cell_centers(1)
    length, width = model.case.mold.length, model.case.mold.width
    inner = ((y > 0.012) & (y < width - 0.012))[None, :]
    band = (np.abs(x - length / 2) < dx)[:, None] & inner
    away = (np.abs(x - length / 2) > 0.02)[:, None] & inner

    def mean(where):
        w = flow.mass[where]  # (columns, nz)
        return (parts[where] * w[..., None]).sum(axis=(0, 1)) / w.sum()

    columns = column_mean(parts, flow.mass)[band]
    return mean(band), mean(away), float(np.mean(columns[:, 1] > columns[:, 0]))


@pytest.fixture(scope="module")
def transports():
    return {
        order: final_flow(**{"run.orientation_transport": order})
        for order in ("first_order", "second_order")
    }


@pytest.mark.slow
def test_knit_line_orientation_lies_along_the_knit_line(transports):
    """Where the two flows meet the fibers lie along the knit line rather than across it
    (thesis 8.1: the µCT and the DBS show bundles parallel to the knit line), with a large
    share across the part (A_n about 0.4: the thesis's macroscopic model, Jeffery's
    equation, shows the normal component dominant at the knit line; its DBS does not),
    while away from it the flow along x aligns them across (measured on this grid:
    knit band A_t1 / A_t2 / A_n = 0.18 / 0.42 / 0.41 first order, 0.14 / 0.44 / 0.42
    second order; away 0.44 / 0.38 / 0.19). The second-order transport keeps the knit
    line sharper: less of the orientation from either side is smeared into it."""
    results = {}
    for order, (model, flow) in transports.items():
        knit, away, share = knit_line_orientation(model, flow)
        assert knit[1] > 2.0 * knit[0], order
        assert share > 0.85, order
        assert knit[2] > 0.3 and knit[2] > 1.5 * away[2], order
        assert away[0] > away[1], order
        results[order] = knit
    assert results["second_order"][0] < 0.9 * results["first_order"][0]


@pytest.mark.slow
def test_dome_with_fibers_conserves_mass_and_orientation(transports):
    """Both transports end with the cavity filled (the run stops at the final gap of
    2.26 mm, where a few air cells may remain: at least 99 % of the open volume), the
    SMC volume of the start (incompressible), trace A = 1 in every SMC cell and A positive
    semi-definite up to IBOF's own dip (smallest eigenvalue > -1e-3)."""
    for order, (model, flow) in transports.items():
        layout = model.solver.layout(flow)
        filled = layout.volume[layout.fluid].sum() / layout.volume[layout.is_open].sum()
        assert filled > 0.99, order
        assert flow.smc_volume.sum() == pytest.approx(model.initial.smc_volume.sum(), rel=1e-9)
        A = flow.orientation_tensor()[flow.mass > 0]
        np.testing.assert_allclose(np.trace(A, axis1=-2, axis2=-1), 1.0, atol=1e-9)
        assert np.linalg.eigvalsh(A).min() > -1e-3, order
