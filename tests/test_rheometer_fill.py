"""The step of the 1D press rheometer in which the flow front reaches the mold end
(thesis 4.41, 4.43; physics.md 4.1): the front ends exactly at the mold length."""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.rheology.eos import LinearEOS
from smcsim.rheometer.model import simulate
from tests.test_rheometer import H0, SPEED, WIDTH, X0, analytical_setup

MOLD_LENGTH = 0.3


def simulate_setup(**changes):
    """The analytical setup (constant friction and speed) in a 0.3 m mold, dt = 0.01 s."""
    return simulate(analytical_setup(mold_length=MOLD_LENGTH, time_step=0.01, **changes))


def test_incompressible_fill_time_is_volume_conservation():
    """Incompressible charge (K = 1e15 Pa) at constant speed s: the front ``X = X0 h0 / h``
    reaches L at ``h = X0 h0 / L``, ``t_fill = h0 (1 - X0 / L) / s`` = 3.3333 s, reported to
    1e-7 relative (measured 1.36e-8, the compaction p / K of the charge, which scales with
    1/K; a fill time on the 0.01 s step grid would be off by up to 3e-3); the front is L at
    the fill time and after it to rounding, never beyond."""
    history = simulate_setup(final_gap=H0 * 0.5, eos=LinearEOS(bulk_modulus=1e15))
    fill = history.summary["fill_time_s"]
    assert fill == pytest.approx(H0 * (1.0 - X0 / MOLD_LENGTH) / SPEED, rel=1e-7)
    t, front = history.column("time_s"), history.column("front_m")
    np.testing.assert_allclose(front[t >= fill], MOLD_LENGTH, rtol=1e-13, atol=0)
    assert np.all(front[t < fill] < MOLD_LENGTH)
    assert history.summary["final_front_m"] == pytest.approx(MOLD_LENGTH, rel=1e-13)


def test_compressible_fill_ends_at_the_mold_length_and_conserves_mass():
    """Compressible charge (K = 1.9e8 Pa): the fill step is shortened, ``t_n < t_fill <
    t_n + dt``, the front is the mold length to rounding (1e-13 relative) from the fill time
    to the end, and the mass ``sum rho_i B h l_i`` equals ``rho0 B h0 X0`` to 1e-12; the
    packed charge is compacted, ``mean rho = rho0 h0 X0 / (h L)``."""
    history = simulate_setup(eos=LinearEOS(bulk_modulus=1.9e8), final_gap=H0 * 0.6)
    fill = history.summary["fill_time_s"]
    t, front = history.column("time_s"), history.column("front_m")
    before = t[t < fill]
    assert before[-1] < fill < before[-1] + 0.01 * (1.0 - 1e-9)
    assert np.all(front[t < fill] < MOLD_LENGTH)
    np.testing.assert_allclose(front[t >= fill], MOLD_LENGTH, rtol=1e-13, atol=0)
    cells = history.cells
    gap = history.column("gap_m")[-1]
    assert np.sum(cells["length_m"]) == pytest.approx(MOLD_LENGTH, rel=1e-13)
    mass = np.sum(cells["density_kg_m3"] * WIDTH * gap * cells["length_m"])
    assert mass == pytest.approx(1900.0 * WIDTH * H0 * X0, rel=1e-12)
    mean_density = mass / (WIDTH * gap * MOLD_LENGTH)
    assert mean_density == pytest.approx(1900.0 * H0 * X0 / (gap * MOLD_LENGTH), rel=1e-12)
    assert mean_density > 1900.0 * 1.05


def test_a_stack_covering_the_mold_starts_filled():
    """A compaction run (the stack as long as the mold, K = 1.9e8 Pa): the charge is filled
    from t = 0 (fill time 0, the front at the mold end to rounding in every step), and its
    force equals that of a stack 1e-6 of the mold length shorter (which fills in its
    first step) from the third step on within 1e-4 plus twice the force of its smaller
    compaction, K 1e-6 L B (the shorter stack is less compressed by a strain of 1e-6).
    Before, the fill-step search of the first step began with a zero bracket and the run
    stopped ("did not converge ... step of 0 s")."""
    eos = LinearEOS(bulk_modulus=1.9e8)
    full = simulate_setup(stack_length=MOLD_LENGTH, final_gap=H0 * 0.9, eos=eos)
    assert full.summary["fill_time_s"] == 0.0
    np.testing.assert_allclose(full.column("front_m"), MOLD_LENGTH, rtol=1e-13, atol=0)
    nearly = simulate_setup(stack_length=MOLD_LENGTH * (1 - 1e-6), final_gap=H0 * 0.9, eos=eos)
    gap = full.column("gap_m")[3:]
    reference = np.interp(gap[::-1], nearly.column("gap_m")[::-1], nearly.column("force_N")[::-1])
    offset = 2 * 1.9e8 * 1e-6 * MOLD_LENGTH * WIDTH
    np.testing.assert_allclose(full.column("force_N")[3:], reference[::-1], rtol=1e-4, atol=offset)
    assert full.column("force_N")[-1] > 0.0
