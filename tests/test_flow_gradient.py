"""The cell velocity gradient of the 3D solver and the staggered fiber viscosity term
(smcsim.flow.stokes)."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.flow.layout import Layout
from smcsim.flow.stokes import assemble, fiber_viscosity_matrix
from smcsim.orientation import closure
from smcsim.rheology.suspension import viscosity_tensor

ETA = 1.0e5
SPACING = (1.0e-3, 1.5e-3, 0.5e-3)


def box_layout(shape=(6, 5, 4), fluid_columns=None):
    nx, ny, nz = shape
    dz = SPACING[2]
    fluid = np.ones(shape, dtype=bool)
    if fluid_columns is not None:
        fluid[fluid_columns:] = False
    return Layout.build(
        SPACING, np.arange(nz + 1) * dz, np.zeros((nx, ny)), np.full((nx, ny), nz * dz), fluid
    )


def face_values(layout, gradient, speed=0.0):
    """Face velocities (n_u,) of the linear field ``v = G x`` (x from the grid origin)."""
    dx, dy, dz = layout.spacing
    nx, ny, nz = layout.shape
    u = np.zeros(layout.velocity_size)
    centres = [(np.arange(n) + 0.5) * h for n, h in zip((nx, ny, nz), (dx, dy, dz), strict=True)]
    faces = [np.arange(n + 1) * h for n, h in zip((nx, ny, nz), (dx, dy, dz), strict=True)]
    for component, index in enumerate((layout.u_index, layout.v_index, layout.w_index)):
        axes = [faces[a] if a == component else centres[a] for a in range(3)]
        x, y, z = np.meshgrid(*axes, indexing="ij")
        value = gradient[component, 0] * x + gradient[component, 1] * y + gradient[component, 2] * z
        on = index >= 0
        u[index[on]] = value[on]
    return u


def test_linear_field_gives_its_gradient_in_every_inner_cell():
    """v = G x with a general G (rotation, shear and stretching, tr G = 0): every fluid cell
    whose edges all lie inside the SMC gets L = G to rounding, and in every cell tr L is
    the outflow per volume of the constraint rows, B u / V."""
    rng = np.random.default_rng(4)
    G = rng.normal(size=(3, 3))
    G -= np.trace(G) / 3 * np.eye(3)
    layout = box_layout()
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=0.0)
    L = system.velocity_gradient(face_values(layout, G)).reshape(*layout.shape, 3, 3)
    inner = L[1:-1, 1:-1, 1:-1]
    np.testing.assert_allclose(inner, np.broadcast_to(G, inner.shape), atol=1e-12)
    u = face_values(layout, G)
    trace = np.trace(system.velocity_gradient(u), axis1=1, axis2=2)
    np.testing.assert_allclose(trace, system.B @ u / layout.volume[layout.fluid], atol=1e-12)


def test_rigid_rotation_has_vorticity_and_no_strain_rate():
    """A rigid rotation about z, v = omega (-y, x, 0): L = omega (e_y e_x - e_x e_y), so W
    is the rotation and the strain rate (cell_strain) vanishes."""
    omega = 0.7
    G = np.array([[0.0, -omega, 0.0], [omega, 0.0, 0.0], [0.0, 0.0, 0.0]])
    layout = box_layout()
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=0.0)
    u = face_values(layout, G)
    L = system.velocity_gradient(u).reshape(*layout.shape, 3, 3)
    np.testing.assert_allclose(L[1:-1, 1:-1], np.broadcast_to(G, L[1:-1, 1:-1].shape), atol=1e-12)
    strain = system.cell_strain(u).reshape(*layout.shape, 6)
    assert np.abs(strain[1:-1, 1:-1]).max() < 1e-12 * omega


@pytest.mark.parametrize("wall", ["lower", "upper"])
def test_shear_between_no_slip_molds_has_the_right_sign_at_both_walls(wall):
    """Couette flow between no-slip molds, v = gamma z e_x with the lower mold at rest (or
    v = gamma (z - h) e_x, the upper mold at rest): du/dz = gamma in every cell, the cells
    at the molds included (the wall rows carry the wall's derivative with its sign), and
    the cell strain rate sqrt2 D_xz = gamma / sqrt2 (Mandel) everywhere."""
    gamma = 2.0
    layout = box_layout()
    nz = layout.shape[2]
    h = nz * SPACING[2]
    system = assemble(
        layout, np.full(layout.shape, ETA), wall_speed=0.0, slip_top=np.inf, slip_bottom=np.inf
    )
    G = np.zeros((3, 3))
    G[0, 2] = gamma
    u = face_values(layout, G)
    if wall == "upper":  # shift the field so the upper mold is at rest: u = gamma (z - h)
        on = layout.u_index >= 0
        u[layout.u_index[on]] -= gamma * h
    # the mold at rest is where the field vanishes: only its wall rows are exact
    L = system.velocity_gradient(u).reshape(*layout.shape, 3, 3)
    strain = system.cell_strain(u).reshape(*layout.shape, 6)
    level = 0 if wall == "lower" else nz - 1
    np.testing.assert_allclose(L[1:-1, :, level, 0, 2], gamma, rtol=1e-12)
    np.testing.assert_allclose(strain[1:-1, :, level, 4], gamma / np.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(L[1:-1, :, 1:-1, 0, 2], gamma, rtol=1e-12)


def test_upper_mold_enters_the_normal_rate_of_the_top_cells():
    """Plug squeeze flow u = hdot x / h, w = -hdot z / h from a closed end at x = 0 to a
    free front: D_zz = -hdot / h in every fluid cell, the top cells included (their upper
    face is the mold moving at -hdot), and D_xx = hdot / h."""
    speed = 1.0e-3
    layout = box_layout(fluid_columns=4)
    h = layout.shape[2] * SPACING[2]
    system = assemble(layout, np.full(layout.shape, ETA), wall_speed=speed)
    G = np.diag([speed / h, 0.0, -speed / h])
    L = system.velocity_gradient(face_values(layout, G))
    np.testing.assert_allclose(L[:, 2, 2], -speed / h, rtol=1e-12)
    np.testing.assert_allclose(L[:, 0, 0], speed / h, rtol=1e-12)
    assert L.shape == (layout.pressure_size, 3, 3)


def _rayleigh_quotient(system, u, plain):
    return float(u @ (system.A @ u)) / float(u @ (plain.A @ u))


def _fiber_systems(cells):
    A = np.diag([0.5, 0.5, 0.0])
    V = viscosity_tensor(
        A, closure("ibof")(A), viscosity=ETA, volume_fraction=0.25, aspect_ratio=72.9,
        suspension="shaqfeh_fredrickson",
    )  # fmt: skip
    shape = (cells, cells, 2)
    dz = 0.25e-3
    layout = Layout.build(
        (1.0e-3, 1.0e-3, dz), np.arange(3) * dz, np.zeros(shape[:2]), np.full(shape[:2], 2 * dz),
        np.ones(shape, dtype=bool),
    )  # fmt: skip
    fiber = np.broadcast_to(fiber_viscosity_matrix(V, ETA), (*shape, 6, 6))
    eta = np.full(shape, ETA)
    plain = assemble(layout, eta, wall_speed=0.0)
    return layout, plain, assemble(layout, eta, wall_speed=0.0, fiber_viscosity=fiber), V


@pytest.mark.parametrize("cells", [12, 24])
def test_in_plane_checkerboard_is_resisted_as_a_smooth_shear(cells):
    """At 25 % fibers (planar isotropic, Shaqfeh-Fredrickson, rp = 72.9) the fiber term
    resists an in-plane checkerboard u = (-1)^j of the x faces as it does a smooth shear
    u = sin(pi y / W): their Rayleigh quotients over the paste alone agree within 20 %, and
    both are near the continuum value 1 + V_xyxy^fiber / eta (the checkerboard's cell-mean
    shear vanishes: a cell-centred fiber term would not see it)."""
    layout, plain, system, V = _fiber_systems(cells)
    dy = layout.spacing[1]
    j = np.broadcast_to(np.arange(cells)[None, :, None], layout.u_index.shape)
    y = (j + 0.5) * dy
    on = layout.u_index >= 0
    checker = np.zeros(layout.velocity_size)
    checker[layout.u_index[on]] = ((-1.0) ** j)[on]
    smooth = np.zeros(layout.velocity_size)
    smooth[layout.u_index[on]] = np.sin(np.pi * y / (cells * dy))[on]
    q_checker = _rayleigh_quotient(system, checker, plain)
    q_smooth = _rayleigh_quotient(system, smooth, plain)
    continuum = V[0, 1, 0, 1] / ETA
    assert abs(q_checker / q_smooth - 1.0) < 0.2
    assert q_checker == pytest.approx(continuum, rel=0.2)
    assert q_smooth == pytest.approx(continuum, rel=0.2)


def test_staggered_fiber_term_keeps_the_operator_positive_semidefinite():
    """A random (positive semidefinite) orientation per cell at 25 %: the velocity block
    with the staggered fiber term has no negative eigenvalue beyond rounding and is at least
    the paste's on random velocities (the fiber part is positive semidefinite)."""
    rng = np.random.default_rng(1)
    layout, plain, _, _ = _fiber_systems(6)
    shape = layout.shape
    angle = rng.uniform(0, np.pi, size=shape)
    p = np.stack([np.cos(angle), np.sin(angle), np.zeros(shape)], axis=-1)
    A = 0.8 * np.einsum("...i,...j->...ij", p, p) + 0.1 * np.diag([1.0, 1.0, 0.0])
    V = viscosity_tensor(
        A, closure("ibof")(A), viscosity=ETA, volume_fraction=0.25, aspect_ratio=72.9,
        suspension="shaqfeh_fredrickson",
    )  # fmt: skip
    fiber = fiber_viscosity_matrix(V, np.full(shape, ETA))
    system = assemble(layout, np.full(shape, ETA), wall_speed=0.0, fiber_viscosity=fiber)
    dense = system.A.toarray()
    eigenvalues = np.linalg.eigvalsh(0.5 * (dense + dense.T))
    assert eigenvalues.min() > -1e-10 * eigenvalues.max()
    for _ in range(5):
        u = rng.normal(size=layout.velocity_size)
        assert u @ (system.A @ u) >= u @ (plain.A @ u)
