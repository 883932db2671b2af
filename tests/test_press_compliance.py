"""Press compliance (thesis 8.3; issue 13, item 5): the true gap is the commanded gap plus
``F / k_press``, stepped implicitly by :meth:`smcsim.press.Press.compliant_step` in the 1D
rheometer and in the 3D solver.

Reference: linear compression of an incompressible Newtonian charge without friction
(eq. 4.49 without inertia, ``F = 4 eta B X0 h0 v / h^2`` at the true closing speed
``v = -dh/dt``) in a press of stiffness k commanded at constant speed ``v_c`` from ``h0``:
the constraint ``h = h0 - v_c t + F / k`` gives the ODE
``dh/dt = -k h^2 (h - h0 + v_c t) / (4 eta B X0 h0)``, integrated here with scipy's Radau
to 1e-10 (the plant's time constant ``4 eta B X0 h0 / (k h^2)`` runs from 0.02 s at 5 mm
to 0.22 s at 1.5 mm for k = 1e7 N/m, the lag F / k reaches 0.28 mm).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smcsim.io.schema import load_case, parse_case
from smcsim.press import Press, PressComplianceError, PressProfile
from smcsim.rheometer.model import simulate
from smcsim.simulation.flow import run_flow_case
from smcsim.simulation.rheometer import build_rheometer_setup

VISCOSITY, WIDTH, LENGTH, THICKNESS, SPEED = 1.0e5, 0.05, 0.05, 0.005, 1.667e-3
STIFFNESS = 1.0e7  # N/m


def reference(times: np.ndarray, stiffness: float = STIFFNESS) -> tuple[np.ndarray, ...]:
    """True gap (m), closing speed (m/s) and force (N) of the compliant linear compression
    at ``times`` (module docstring)."""
    c = 4.0 * VISCOSITY * WIDTH * LENGTH * THICKNESS

    def rate(t, h):
        return -stiffness * h**2 * (h - THICKNESS + SPEED * t) / c

    solution = solve_ivp(
        rate, (0.0, float(times[-1])), [THICKNESS], method="Radau", t_eval=times,
        rtol=1e-10, atol=1e-14,
    )  # fmt: skip
    gap = solution.y[0]
    speed = -rate(times, gap)
    return gap, speed, c * speed / gap**2


def compliant_linear_compression():
    data = load_case("linear_compression_3d").model_dump()
    data["material"]["compressible"] = False
    data["press"]["stiffness"] = STIFFNESS
    data["output"]["interval"] = 10.0
    return parse_case(data)


def test_compliant_step_solves_the_constraint_of_a_linear_plant():
    """Plant ``F = F0 + K v`` (F0 = 500 N, K = 1e9 N s/m, k = 1e8 N/m, dt = 1 ms, gap 5 mm,
    commanded 4.99 mm): ``v = (h - h_c - F0 / k) / (dt + K / k)`` = 5 um / 10.001 s exactly,
    settled in the second solve and confirmed in the third; a rigid press is refused."""
    calls = []

    def plant(speed):
        calls.append(speed)
        return 500.0 + 1e9 * speed, speed

    press = Press(profile=PressProfile(gaps=[0.005], speeds=[1e-3]), compliance=1e8)
    speed, force, result = press.compliant_step(
        plant, gap=5e-3, commanded_gap=4.99e-3, dt=1e-3, guess=1e-3
    )
    exact = (5e-3 - 4.99e-3 - 500.0 / 1e8) / (1e-3 + 1e9 / 1e8)
    assert exact == pytest.approx(5e-6 / 10.001, rel=1e-12)
    assert speed == pytest.approx(exact, rel=1e-9) and result == speed
    assert force == pytest.approx(500.0 + 1e9 * exact, rel=1e-9)
    assert len(calls) == 3
    rigid = Press(profile=PressProfile(gaps=[0.005], speeds=[1e-3]))
    with pytest.raises(ValueError, match="compliant press"):
        rigid.compliant_step(plant, gap=5e-3, commanded_gap=4.99e-3, dt=1e-3, guess=0.0)


def test_compliant_step_reports_a_gap_that_does_not_settle():
    press = Press(profile=PressProfile(gaps=[0.005], speeds=[1e-3]), compliance=1e8)
    with pytest.raises(PressComplianceError, match="did not settle"):
        press.compliant_step(
            lambda v: (np.sign(v) * 1e6, None), gap=5e-3, commanded_gap=4.99e-3, dt=1e-3,
            guess=1e-3,
        )  # fmt: skip


def test_compliant_3d_linear_compression_follows_the_reference(tmp_path):
    """``linear_compression_3d`` made incompressible in a press of k = 1e7 N/m, to a true
    gap of 1.5 mm: the true gap follows the reference ODE (module docstring) within 5 % of
    the largest lag ``h - h_c`` behind the commanded gap (measured 2.3 %; a rigid press
    misses it by 100 %), and the force within 5 % after the 0.02 s start-up (the rigid
    case's bound against eq. 4.49; measured 3.6 %, the O(dx / X) front bias)."""
    run = run_flow_case(compliant_linear_compression(), tmp_path)
    time, gap, force = run.column("time_s"), run.column("gap_m"), run.column("force_N")
    ref_gap, _, ref_force = reference(time)
    assert gap[-1] == pytest.approx(0.0015)
    lag = ref_gap - (THICKNESS - SPEED * time)
    assert lag[-1] > 0.2e-3  # the compliance matters: 0.28 mm at the end
    assert np.abs(gap - ref_gap).max() < 0.05 * lag.max()
    later = time > 0.1  # the first steps resolve the 0.02 s start-up
    assert np.abs(force[later] / ref_force[later] - 1).max() < 0.05


def compliant_1d(stiffness: float = STIFFNESS):
    data = load_case("linear_compression").model_dump()
    data["material"]["eos"] = {"model": "linear", "bulk_modulus": 1.0e11}  # ~incompressible
    data["press"]["stiffness"] = stiffness
    data["run"].update(end_time=None, final_gap=0.0015)
    return parse_case(data)


def test_compliant_1d_linear_compression_follows_the_reference():
    """The 1D rheometer (``linear_compression``, nearly incompressible: K = 1e11 Pa) in a
    press of k = 1e7 N/m to a true gap of 1.5 mm: the gap within 1 % of the largest lag
    behind the commanded gap and the force within 1 % of the reference ODE after the
    0.02 s start-up (the rigid 1D model meets eq. 4.49 within 6e-4)."""
    history = simulate(build_rheometer_setup(compliant_1d()))
    time, gap, force = (history.column(c) for c in ("time_s", "gap_m", "force_N"))
    ref_gap, _, ref_force = reference(time)
    lag = ref_gap - (THICKNESS - SPEED * time)
    assert gap[-1] == pytest.approx(0.0015, rel=1e-6) and lag[-1] > 0.2e-3
    assert np.abs(gap - ref_gap).max() < 0.01 * lag.max()
    later = time > 0.1
    assert np.abs(force[later] / ref_force[later] - 1).max() < 0.01


def test_thesis_press_compliance_runs_the_press_rheometer():
    """``press_rheometer_50`` with the thesis press (0.2 mm at 4.4 MN: k = 2.2e10 N/m) runs
    its 10 s (the explicit compliance with the force before the step stopped at 1.04 s, as
    the steps shrank below the plant's time constant) and the controller holds 4.4 MN
    within 3 % from 1 s after the switch."""
    data = load_case("press_rheometer_50").model_dump()
    data["press"]["stiffness"] = 2.2e10
    setup = build_rheometer_setup(parse_case(data))
    history = simulate(setup)
    time, force = history.column("time_s"), history.column("force_N")
    assert time[-1] == pytest.approx(10.0)
    held = time > history.summary["switch_time_s"] + 1.0
    assert np.abs(force[held] / 4.4e6 - 1.0).max() < 0.03


def test_compliant_3d_force_agrees_with_the_1d_model(tmp_path):
    """The same compliant linear compression in 3D and 1D: the true gaps at the same times
    within 5 % of the largest lag, the forces within 5 % (the 3D front bias)."""
    run = run_flow_case(compliant_linear_compression(), tmp_path)
    history = simulate(build_rheometer_setup(compliant_1d()))
    time = run.column("time_s")
    gap_1d = np.interp(time, history.column("time_s"), history.column("gap_m"))
    force_1d = np.interp(time, history.column("time_s"), history.column("force_N"))
    lag = gap_1d - (THICKNESS - SPEED * time)
    assert np.abs(run.column("gap_m") - gap_1d).max() < 0.05 * lag.max()
    later = time > 0.1
    assert np.abs(run.column("force_N")[later] / force_1d[later] - 1).max() < 0.05
