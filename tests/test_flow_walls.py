"""Moving walls of the 3D creeping-flow operator (smcsim.flow.stokes): the stair faces of
the upper mold move with it, so their friction acts on the slip relative to the mold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smcsim.flow.krylov import solve
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import _Rows, _wall_rows, assemble

ETA = 1.0e5
SPEED = 1.0e-3
SPACING = (1.0e-3, 1.0e-3, 0.5e-3)
NX, NY, NZ = 8, 3, 8
SLIPS = (0.0, 3.0e6, math.inf)  # free slip, hydrodynamic (Navier), no slip


def pocket_layout(full: bool = False) -> Layout:
    """An 8 x 3 x 8 cavity (0.5 mm levels) whose upper mold steps down by 2 mm at x = 4 mm:
    4 mm gap for x < 4 mm, 2 mm beyond. SMC in the upper mold's pocket (the upper 2 mm of
    the tall columns, air below it and in the short columns), or everywhere (``full``,
    with an outlet at x = 8 mm)."""
    z_upper = np.full((NX, NY), NZ * SPACING[2])
    z_upper[NX // 2 :] -= 4 * SPACING[2]
    fluid = np.ones((NX, NY, NZ), dtype=bool)
    if not full:
        fluid[:] = False
        fluid[: NX // 2, :, NZ // 2 :] = True
    z_edges = np.arange(NZ + 1) * SPACING[2]
    sides = frozenset({"x+"}) if full else frozenset()
    return Layout.build(SPACING, z_edges, np.zeros((NX, NY)), z_upper, fluid, sides)


def rigid_with_the_upper_mold(layout: Layout) -> np.ndarray:
    """Face velocities of a rigid motion with the upper mold: w = -hdot, u = v = 0."""
    u = np.zeros(layout.velocity_size)
    u[layout.w_index[layout.w_index >= 0]] = -SPEED
    return u


def pocket_system(slip_top: float, slip_side: float = 0.0):
    layout = pocket_layout()
    return assemble(
        layout, np.full(layout.shape, ETA), wall_speed=SPEED, slip_top=slip_top,
        slip_side=slip_side,
    )  # fmt: skip


@pytest.mark.parametrize("slip_side", [0.0, 3.0e6])
def test_smc_moving_with_the_upper_mold_has_no_stair_friction(slip_side):
    """SMC carried rigidly by the upper mold (w = -hdot, u = v = 0) next to the mold's step:
    every strain rate is zero and the SMC does not slip on the step's vertical face, so
    the dissipation is the same with free-slip, Navier (3e6 N s/m^3) and no-slip stair
    faces: zero with free-slip side walls, and only the friction of the side walls at rest
    (the SMC slides down along them) with Navier side walls."""
    layout = pocket_layout()
    u = rigid_with_the_upper_mold(layout)
    assert np.abs(pocket_system(0.0).strain_rates(u)).max() < 1e-12 * SPEED / SPACING[2]
    reference = pocket_system(0.0, slip_side).dissipation(u)
    for slip_top in SLIPS:
        assert pocket_system(slip_top, slip_side).dissipation(u) == pytest.approx(
            reference, rel=1e-12, abs=1e-18
        )
    if slip_side == 0.0:
        assert reference == 0.0
    else:
        assert reference > 0.0  # the SMC slides down along the side walls


@pytest.mark.parametrize("method", ["direct", "krylov"])
@pytest.mark.parametrize("slip_top", [3.0e6, math.inf])
def test_pocket_of_the_closing_upper_mold_moves_with_it(method, slip_top):
    """SMC in the pocket of the closing upper mold, air below it, no-slip (or Navier) stair
    face and top: the exact solution is the rigid motion with the mold, w = -hdot on every
    face (the stair face included), u = v = 0, p = 0, no force and no dissipation."""
    system = pocket_system(slip_top)
    u, p, report, _ = solve(system, method=method, rtol=1e-12)
    layout = system.layout
    np.testing.assert_allclose(u, rigid_with_the_upper_mold(layout), rtol=0, atol=1e-9 * SPEED)
    stair = layout.w_index[NX // 2 - 1, :, NZ // 2 + 1 :]
    np.testing.assert_allclose(u[stair], -SPEED, rtol=1e-9)
    scale = ETA * SPEED / SPACING[2]
    assert np.abs(p).max() < 1e-8 * scale
    assert abs(system.upper_mold_force(u, p)) < 1e-8 * scale * NX * NY * SPACING[0] * SPACING[1]
    assert system.dissipation(u) < 1e-14 * scale * SPEED * NX * NY * NZ * np.prod(SPACING)
    assert report.residual < 1e-9


@pytest.mark.parametrize("fibers", [False, True])
@pytest.mark.parametrize("slip_top", [3.0e6, math.inf])
def test_closing_stepped_mold_dissipates_the_press_power(slip_top, fibers):
    """A full cavity with an upper-mold step, closing, friction on the mold (no-slip or
    Navier, stair faces included), free-slip lower mold and side walls, with or without an
    anisotropic fiber viscosity: the press power F hdot (F: the normal stress on the upper
    mold's horizontal faces plus the friction on its moving stair faces) equals the
    dissipation, and the stair faces push the mold open."""
    layout = pocket_layout(full=True)
    fiber = None
    if fibers:
        fiber = np.zeros((*layout.shape, 6, 6))
        fiber[..., 0, 0] = fiber[..., 2, 2] = 0.5 * ETA
        fiber[..., 0, 2] = fiber[..., 2, 0] = -0.5 * ETA
        fiber[..., 4, 4] = 0.8 * ETA  # xz shear: the stair faces' component
    system = assemble(
        layout, np.full(layout.shape, ETA), wall_speed=SPEED, slip_top=slip_top,
        fiber_viscosity=fiber,
    )  # fmt: skip
    u, p, _, _ = solve(system, method="direct")
    force = system.upper_mold_force(u, p)
    assert force > 0
    assert system.dissipation(u) == pytest.approx(force * SPEED, rel=1e-9)
    stair = (system.kind >= 0) & (system.closing_lift != 0)
    assert stair.sum() == 3 * NY  # three w faces along the step per row of cells
    # their share of the force: beta (w - w_wall) A
    friction = system.closing_lift * system.weights * system.strain_rates(u)
    assert np.sum(friction[stair]) > 0  # the SMC lags behind the mold at the step


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_wall_rows_take_a_wall_velocity_per_row(sign):
    """``gamma = -sign (u - u_wall) / (d + eta / lambda)`` per row (sign +1: the wall on
    the high side of the cell, -1: on its low side, so that ``gamma`` is the velocity
    derivative there), with its weight ``eta A (d + eta / lambda)`` and the per-speed lift
    ``sign closing / reach``."""
    rows = _Rows()
    unknown = np.array([0, 1, 2])
    distance = np.full(3, 0.5e-3)
    eta = np.full(3, ETA)
    slip = np.array([math.inf, 1.0e8, 0.0])
    area = np.full(3, 1.0e-6)
    wall_velocity = np.array([-2.0e-3, 1.0e-3, 5.0e-3])
    _wall_rows(
        rows, unknown, distance, eta, slip, area, [], 2, 8, sign, wall_velocity=wall_velocity,
        closing=np.array([-1.0, 0.0, -1.0]),
    )  # fmt: skip
    E = rows.matrix(rows.entries, 3)
    reach = distance[:2] + np.array([0.0, ETA / 1.0e8])
    velocity = np.array([1.0e-3, -3.0e-3, 7.0e-3])
    gamma = E @ velocity + np.concatenate(rows.lifts)
    expected = -sign * (velocity[:2] - wall_velocity[:2]) / reach
    np.testing.assert_allclose(gamma, expected, rtol=1e-14)
    np.testing.assert_allclose(np.concatenate(rows.weights), ETA * area[:2] * reach, rtol=1e-14)
    closing = np.concatenate(rows.closing_lifts)
    np.testing.assert_allclose(closing, [-sign / reach[0], 0.0])
