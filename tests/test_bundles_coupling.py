"""Two-way coupling pieces: bundle drag returned to the Stokes solve as a body force."""

from __future__ import annotations

import numpy as np

from smcsim.bundles.data import straight_bundle
from smcsim.bundles.drag import grid_spread
from smcsim.bundles.flows import GridVelocitySequence
from smcsim.bundles.stepping import BundleStepper
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import assemble


def test_bundle_drag_enters_the_stokes_right_hand_side_with_its_momentum():
    """A bundle held at rest in a uniform paste flow on the solver's grid: the drag on its
    nodes, D_n u_n (a free bundle's drag sums to zero, so a held one tests the total),
    spread with the Gaussian weights (5.21) and assembled as the Stokes body force, adds
    exactly minus the total drag to the face forces (the bundle is far from the walls, so
    every receiving face is an unknown)."""
    shape, spacing = (16, 12, 8), (1e-3, 1e-3, 0.5e-3)
    z_edges = np.arange(shape[2] + 1) * spacing[2]
    fluid = np.ones(shape, dtype=bool)
    layout = Layout.build(
        spacing, z_edges, np.zeros(shape[:2]), np.full(shape[:2], shape[2] * spacing[2]),
        fluid,
    )  # fmt: skip
    velocity = np.zeros((1, *shape, 3))
    velocity[..., 0] = 2e-3
    flow = GridVelocitySequence(
        origin=(0, 0, 0), spacing=spacing, times=np.array([0.0]), velocity=velocity,
        active=np.ones((1, *shape), dtype=bool), viscosity=1e5,
    )  # fmt: skip
    bundle = straight_bundle(
        (8e-3, 6e-3, 2e-3), (1.0, 1.0, 0.0), length=2e-3, elements=2, area=np.pi * 0.1e-3**2
    )
    stepper = BundleStepper(bundle, flow)
    state = stepper.initial_state()
    u, _, matrices, _, _ = stepper.node_forces(state)
    drag = np.einsum("nij,nj->ni", matrices, u)  # force of the fluid on the held nodes, N
    assert drag[:, 0].sum() > 0.0 and abs(drag[:, 1].sum()) > 0.0
    body = grid_spread(state.nodes, stepper.kernel_length, (0, 0, 0), spacing, fluid, drag)
    eta = np.full(shape, 1e5)
    plain = assemble(layout, eta, wall_speed=0.0)
    coupled = assemble(layout, eta, wall_speed=0.0, body_force=body)
    added = coupled.f - plain.f
    totals = [added[index[index >= 0]].sum() for index in
              (layout.u_index, layout.v_index, layout.w_index)]  # fmt: skip
    np.testing.assert_allclose(totals, -drag.sum(axis=0), rtol=1e-12, atol=1e-15)
