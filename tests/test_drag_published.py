"""Segment drag laws against published values (thesis 5.3; physics.md section 5.3).

Tirado's law: the translational friction of a cylinder of aspect ratio p = L / (2R)
(Tirado, Martinez & Garcia de la Torre, J. Chem. Phys. 81 (1984) 2047) is
``f_par = 2 pi eta L / (ln p + gamma_par)``, ``f_perp = 4 pi eta L / (ln p + gamma_perp)``
with the end corrections gamma computed for 2 <= p <= 30. smcsim's ``k = f / (6 pi eta R)``
gives them back as ``gamma_par = 2p / (3 k_par) - ln p`` and
``gamma_perp = 4p / (3 k_perp) - ln p``.
"""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.bundles.drag import drag_coefficients, node_drag_matrices, resistance_law

# Tirado & Garcia de la Torre, J. Chem. Phys. 71 (1979) 2581, Table 1: the end corrections
# of the translational friction of cylinders computed with their bead-shell model,
# (1/p, gamma_perp, gamma_par), two decimals; the rows with 2 <= p <= 30, the range the
# 1984 polynomials were fitted to. (Transcribed from the table as reproduced in the
# Optical Tweezers Toolbox, ilent2/ott, +ott/+drag/StokesCylinder.m; the paper itself
# could not be consulted here.)
TIRADO_1979_TABLE_1 = np.array([
    (0.50, 0.99, 0.25),
    (0.46, 0.97, 0.21),
    (0.42, 0.96, 0.18),
    (0.38, 0.94, 0.14),
    (0.33, 0.92, 0.10),
    (0.30, 0.91, 0.07),
    (0.25, 0.90, 0.03),
    (0.20, 0.88, -0.02),
    (0.17, 0.87, -0.05),
    (0.10, 0.86, -0.11),
    (0.06, 0.85, -0.15),
])  # fmt: skip


def _end_corrections(p):
    law = resistance_law("tirado")
    gamma_par = 2.0 * p / (3.0 * law.parallel(p)) - np.log(p)
    gamma_perp = 4.0 * p / (3.0 * law.perpendicular(p)) - np.log(p)
    return gamma_par, gamma_perp


def test_tirado_end_corrections_match_the_published_bead_model_table():
    """The end corrections of smcsim's law agree with Table 1 of Tirado & Garcia de la
    Torre (1979) within 0.01: the table's rounding (0.005) plus the largest deviation of
    the 1984 polynomial fit from the tabulated values (0.0072 at 1/p = 0.17). One
    coefficient changed by 0.1 (e.g. 0.839 -> 0.739 in gamma_perp, 12 % more drag at
    p = 2 ... 30) moves gamma by 0.1 / p^k, at least 0.025 at p = 2."""
    p = 1.0 / TIRADO_1979_TABLE_1[:, 0]
    gamma_par, gamma_perp = _end_corrections(p)
    np.testing.assert_allclose(gamma_perp, TIRADO_1979_TABLE_1[:, 1], rtol=0, atol=0.01)
    np.testing.assert_allclose(gamma_par, TIRADO_1979_TABLE_1[:, 2], rtol=0, atol=0.01)


@pytest.mark.parametrize("p", [2.0, 3.0, 5.0, 8.0, 12.5, 20.0, 30.0])
def test_tirado_resistances_are_the_1984_polynomials(p):
    """Tirado, Martinez & Garcia de la Torre (1984), written out here independently:
    ``gamma_par = -0.207 + 0.980/p - 0.133/p^2``, ``gamma_perp = 0.839 + 0.185/p +
    0.233/p^2``; with L = 2 R p, ``k_par = 2 pi L / ((ln p + gamma_par) 6 pi R)``
    ``= 2 p / (3 (ln p + gamma_par))`` and ``k_perp = 4 p / (3 (ln p + gamma_perp))``."""
    law = resistance_law("tirado")
    radius, viscosity = 0.1e-3, 50.0
    length = 2.0 * radius * p
    gamma_par = -0.207 + 0.980 / p - 0.133 / p**2
    gamma_perp = 0.839 + 0.185 / p + 0.233 / p**2
    f_par = 2.0 * np.pi * viscosity * length / (np.log(p) + gamma_par)
    f_perp = 4.0 * np.pi * viscosity * length / (np.log(p) + gamma_perp)
    stokes = 6.0 * np.pi * viscosity * radius
    assert law.parallel(p) == pytest.approx(f_par / stokes, rel=1e-13)
    assert law.perpendicular(p) == pytest.approx(f_perp / stokes, rel=1e-13)


def test_segment_drag_across_and_along_its_axis_is_the_published_cylinder_friction():
    """One straight segment (l = 2.5 mm, R = 0.1 mm, p = 12.5) moved through resting paste
    (eta = 1e5 Pa s) across and along its axis: the drag of its two nodes adds up to the
    published friction ``4 pi eta l / (ln p + gamma_perp)`` and
    ``2 pi eta l / (ln p + gamma_par)`` (1984 polynomials), and at 30 deg between the
    motion and the axis to their projections (k_d, k_l of 5.18)."""
    l, R, eta = 2.5e-3, 0.1e-3, 1.0e5
    p = l / (2.0 * R)
    drag, _ = node_drag_matrices(
        np.array([0]), np.array([[1.0, 0.0, 0.0]]), np.array([l]), np.array([R]),
        np.full(2, eta), 2, resistance_law("tirado"),
    )  # fmt: skip
    total = drag.sum(axis=0)
    f_par = 2.0 * np.pi * eta * l / (np.log(p) - 0.207 + 0.980 / p - 0.133 / p**2)
    f_perp = 4.0 * np.pi * eta * l / (np.log(p) + 0.839 + 0.185 / p + 0.233 / p**2)
    np.testing.assert_allclose(np.diag(total), [f_par, f_perp, f_perp], rtol=1e-12)
    phi = np.radians(30.0)
    k_d, k_l = drag_coefficients(resistance_law("tirado"), p, phi)
    force = total @ np.array([np.cos(phi), np.sin(phi), 0.0])
    stokes = 6.0 * np.pi * eta * R
    along = force @ np.array([np.cos(phi), np.sin(phi), 0.0])
    assert along == pytest.approx(stokes * k_d, rel=1e-12)
    assert along == pytest.approx(f_par * np.cos(phi) ** 2 + f_perp * np.sin(phi) ** 2, rel=1e-12)
    assert k_l == pytest.approx((f_perp - f_par) / stokes * np.sin(phi) * np.cos(phi), rel=1e-12)


@pytest.mark.parametrize("p", [50.0, 200.0, 1000.0])
def test_slender_body_law_is_the_prolate_spheroid_asymptote(p):
    """The ``slender_body`` law, ``k_par = 2p / (3 (ln 2p - 1/2))``,
    ``k_perp = 4p / (3 (ln 2p + 1/2))``, is the slender-body limit of the exact Stokes
    resistance of a prolate spheroid of length l = 2 a and equatorial radius R = b
    (p = a / b, eccentricity e = sqrt(1 - 1/p^2), L = ln((1 + e) / (1 - e))):
    ``F_par = 16 pi eta a e^3 / ((1 + e^2) L - 2 e)``,
    ``F_perp = 32 pi eta a e^3 / (2 e + (3 e^2 - 1) L)`` (Oberbeck; Chwang & Wu 1975),
    to O(ln p / p^2)."""
    law = resistance_law("slender_body")
    e = np.sqrt(1.0 - 1.0 / p**2)
    L = np.log((1.0 + e) / (1.0 - e))
    k_par = 16.0 * p * e**3 / ((1.0 + e**2) * L - 2.0 * e) / 6.0
    k_perp = 32.0 * p * e**3 / (2.0 * e + (3.0 * e**2 - 1.0) * L) / 6.0
    tolerance = np.log(p) / p**2
    assert law.parallel(p) == pytest.approx(k_par, rel=tolerance)
    assert law.perpendicular(p) == pytest.approx(k_perp, rel=tolerance)


def test_bundle_aspect_drag_of_a_straight_chain_is_the_whole_cylinder_friction():
    """``drag_aspect = "bundle"``: a straight chain of 10 segments (l = 2.5 mm, R = 0.1 mm,
    a 25 mm bundle, p = 125) moved through resting paste along and across its axis has the
    published friction of the whole cylinder, ``2 pi eta L / (ln p + gamma_par(p))`` and
    ``4 pi eta L / (ln p + gamma_perp(p))`` (1e-12); the chain of independent segments
    (``"segment"``, the default) resists 1.93 times as much along its axis and 1.68 times
    across it. Unequal segments share the bundle's resistance in proportion to their
    length."""
    from smcsim.bundles.data import Bundles
    from smcsim.bundles.stepping import bundle_lengths

    n, l, R, eta = 10, 2.5e-3, 0.1e-3, 1.0e5
    L = n * l
    nodes = np.column_stack([np.arange(n + 1) * l, np.zeros(n + 1), np.zeros(n + 1)])
    bundles = Bundles(
        nodes=nodes,
        offsets=np.array([0, n + 1]),
        rest_length=np.full(n, l),
        width=2 * R,
        thickness=2 * R,
        area=np.pi * R**2,
        youngs_modulus=72e9,
    )
    np.testing.assert_allclose(bundle_lengths(bundles), L, rtol=1e-15)
    args = (np.arange(n), np.tile([1.0, 0.0, 0.0], (n, 1)), np.full(n, l), np.full(n, R),
            np.full(n + 1, eta), n + 1, resistance_law("tirado"))  # fmt: skip
    whole, _ = node_drag_matrices(*args, bundle_length=bundle_lengths(bundles))
    own, _ = node_drag_matrices(*args)
    p = L / (2.0 * R)
    f_par = 2.0 * np.pi * eta * L / (np.log(p) - 0.207 + 0.980 / p - 0.133 / p**2)
    f_perp = 4.0 * np.pi * eta * L / (np.log(p) + 0.839 + 0.185 / p + 0.233 / p**2)
    np.testing.assert_allclose(np.diag(whole.sum(axis=0)), [f_par, f_perp, f_perp], rtol=1e-12)
    ratio = np.diag(own.sum(axis=0)) / np.diag(whole.sum(axis=0))
    np.testing.assert_allclose(
        ratio, [1.93, 1.68, 1.68], rtol=5e-3
    )  # by hand: 4.63 / 2.40, 5.67 / 3.38
    uneven = np.array([1e-3, 4e-3])
    two, _ = node_drag_matrices(np.array([0, 1]), np.tile([1.0, 0.0, 0.0], (2, 1)), uneven,
                                np.full(2, R), np.full(3, eta), 3, resistance_law("tirado"),
                                bundle_length=np.full(2, 5e-3))  # fmt: skip
    share = np.array([two[0, 0, 0] * 2, two[2, 0, 0] * 2])  # end nodes: half a segment each
    np.testing.assert_allclose(share / share.sum(), uneven / 5e-3, rtol=1e-12)
