"""Second-order transport of the fiber orientation, limited so that A stays an orientation
tensor.

The donor-cell step (:func:`smcsim.flow.transport.donor_cell_step`) carries ``m A`` through
each face at the donor's A, first order: a knit line, where two flows with different
orientations meet, is smeared over a few cells. Here the orientation that crosses a face
is reconstructed towards the receiving cell,

    A_f = A_d + theta (A_r - A_d),   theta = phi(r) / 2,   phi(r) = max(0, min(1, r)),
    r = <A_d - A_u, A_r - A_d> / |A_r - A_d|^2

(A_d, A_r, A_u: the donor, the receiver and the cell upstream of the donor at the start of
the step; ``<.,.>`` the Frobenius product; phi the minmod limiter: central where A varies
smoothly, donor cell at an extremum), while the SMC volume and mass keep their donor-cell
fluxes. A_f is a convex combination of A_d and A_r, so what a face carries is an
orientation tensor, and the correction ``F_m theta (A_r - A_d)`` (``F_m`` the mass flux)
moves between the two cells: the sum of m A is conserved exactly. Taking more of a
direction out of a cell than it holds could still make its A indefinite, so the
corrections are limited on eigenvalues: a cell whose smallest eigenvalue falls below that
of the donor-cell step (or below 0) halves the corrections of all its faces, up to
:data:`LIMITER_PASSES` times, after which those faces carry the donor's A (the
donor-cell step, which keeps A positive semi-definite).
"""

from __future__ import annotations

import numpy as np

from smcsim.flow.fibers import orientation_of
from smcsim.tensors import to_sym6

__all__ = ["LIMITER_PASSES", "limited_orientation"]

LIMITER_PASSES = 4
"""Halvings of a cell's face corrections before they are dropped."""

_FROBENIUS = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
"""Weights of the sym6 components in the Frobenius product of symmetric tensors."""


def limited_orientation(
    rows_donor_cell: np.ndarray,
    mass_after: np.ndarray,
    rows_before: np.ndarray,
    mass_before: np.ndarray,
    smc_volume_before: np.ndarray,
    inflows,
) -> np.ndarray:
    """Orientation rows ``m A`` (6, nx, ny, nz) kg after a transport step with the
    limited second-order face values (module docstring).

    ``rows_donor_cell`` the rows after the donor-cell step and ``mass_after`` (nx, ny, nz)
    kg the mass after it; ``rows_before``, ``mass_before`` and ``smc_volume_before`` (m^3)
    at the start of the step; ``inflows`` the SMC volumes (m^3) that entered each cell
    through its low and high faces per axis, as
    :func:`~smcsim.flow.transport.donor_cell_step` returns them (the face fluxes follow
    from them: the flux through the face between cells i - 1 and i is the inflow of cell i
    through its low face minus that of cell i - 1 through its high face)."""
    A = np.moveaxis(to_sym6(orientation_of(rows_before, mass_before)), -1, 0)  # (6, ...)
    density = np.divide(
        mass_before, smc_volume_before, out=np.zeros(mass_before.shape),
        where=smc_volume_before > 0,
    )  # fmt: skip
    held = mass_before > 0
    faces = [_face_corrections(A, density, held, low, high, axis)
             for axis, (low, high) in enumerate(inflows)]  # fmt: skip
    floor = np.minimum(_smallest_eigenvalue(rows_donor_cell, mass_after), 0.0) - 1e-14
    alpha = np.ones(mass_after.shape)
    present = mass_after > 0
    rows = rows_donor_cell
    for limiting in range(LIMITER_PASSES + 2):
        rows = rows_donor_cell + sum(
            _apply(correction, donor_low, alpha, axis)
            for axis, (correction, donor_low) in enumerate(faces)
        )
        bad = present & (_smallest_eigenvalue(rows, mass_after) < floor)
        if not np.any(bad):
            return rows
        alpha[bad] = 0.0 if limiting >= LIMITER_PASSES else 0.5 * alpha[bad]
    return rows


def _face_corrections(A, density, held, inflow_low, inflow_high, axis):
    """Per face between cells i - 1 and i along ``axis`` (arrays with one less cell along
    it): the correction ``F_m theta (A_r - A_d)`` (6, ...) kg that moves from the donor to
    the receiver, and whether the donor is the low cell."""
    n = A.shape[1 + axis]
    low = [slice(None)] * 3
    high = [slice(None)] * 3
    low[axis], high[axis] = slice(None, -1), slice(1, None)
    low, high = tuple(low), tuple(high)
    flux = inflow_low[high] - inflow_high[low]  # SMC volume, + from the low to the high cell
    donor_low = flux > 0
    A_low, A_high = A[(slice(None), *low)], A[(slice(None), *high)]
    A_donor = np.where(donor_low, A_low, A_high)
    A_receiver = np.where(donor_low, A_high, A_low)
    # the cell upstream of the donor: low - 1 for a low donor, high + 1 for a high one
    before = np.zeros_like(A)
    after = np.zeros_like(A)
    shift_low = [slice(None)] * 3
    shift_high = [slice(None)] * 3
    shift_low[axis], shift_high[axis] = slice(1, None), slice(None, -1)
    source_low = [slice(None)] * 3
    source_high = [slice(None)] * 3
    source_low[axis], source_high[axis] = slice(None, -1), slice(1, None)
    before[(slice(None), *shift_low)] = A[(slice(None), *source_low)]  # cell i - 1 at i
    after[(slice(None), *shift_high)] = A[(slice(None), *source_high)]  # cell i + 1 at i
    held_before = np.zeros(held.shape, dtype=bool)
    held_after = np.zeros(held.shape, dtype=bool)
    held_before[tuple(shift_low)] = held[tuple(source_low)]
    held_after[tuple(shift_high)] = held[tuple(source_high)]
    A_upstream = np.where(donor_low, before[(slice(None), *low)], after[(slice(None), *high)])
    upstream_held = np.where(donor_low, held_before[low], held_after[high])
    ahead = A_receiver - A_donor
    behind = A_donor - A_upstream
    weights = _FROBENIUS.reshape(6, *([1] * 3))
    size = np.sum(weights * ahead * ahead, axis=0)
    ratio = np.divide(
        np.sum(weights * behind * ahead, axis=0), size, out=np.zeros(size.shape),
        where=size > 1e-30,
    )  # fmt: skip
    theta = 0.5 * np.clip(ratio, 0.0, 1.0)
    both = held[low] & held[high] & upstream_held & (n > 2)
    mass_flux = np.abs(flux) * np.where(donor_low, density[low], density[high])
    correction = np.where(both, mass_flux * theta, 0.0) * ahead
    return correction, donor_low


def _apply(correction, donor_low, alpha, axis):
    """The change of the rows (6, nx, ny, nz) from the face ``correction`` scaled by the
    smaller ``alpha`` of the face's two cells: the donor loses it, the receiver gains it."""
    low = [slice(None)] * 3
    high = [slice(None)] * 3
    low[axis], high[axis] = slice(None, -1), slice(1, None)
    low, high = tuple(low), tuple(high)
    scaled = correction * np.minimum(alpha[low], alpha[high])
    change = np.zeros((6, *alpha.shape))
    sign = np.where(donor_low, 1.0, -1.0)  # + : from the low cell to the high cell
    change[(slice(None), *low)] -= sign * scaled
    change[(slice(None), *high)] += sign * scaled
    return change


def _smallest_eigenvalue(rows: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue of A (nx, ny, nz) where there is mass (+inf elsewhere)."""
    held = mass > 0
    out = np.full(mass.shape, np.inf)
    if np.any(held):
        out[held] = np.linalg.eigvalsh(orientation_of(rows, mass)[held])[:, 0]
    return out
