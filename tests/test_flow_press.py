"""The 3D press rheometer (built-in case ``press_rheometer_50_3d``): the force against the
1D press rheometer model with the same physics, the force controller and the sensors.

The 1D counterpart is ``press_rheometer_50`` with the physics of the 3D case: the same
plaque, stack, Newtonian viscosity, friction law and press (profile, F_max, gains,
error scale); isothermal (no thermal table), without fibers, and incompressible enough
(linear EOS with a bulk modulus of 1e11 Pa: the front ends 0.2 % short of the mold end).

The default tests share one run of the case to the filled cavity (about 330 steps,
9 - 11 s on a 2-core machine with OPENBLAS_NUM_THREADS=1, 30 - 65 s with threaded BLAS
on a busy machine: pyamg's dense coarse-level pinv; see :func:`quiet`) and one 1D run
(about 2 s).
"""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.io.schema import CavityFlowCase, RheometerCase, load_case, parse_case
from smcsim.rheometer.model import RheometerHistory, simulate
from smcsim.simulation.flow import FlowRun, build_flow_model, run_flow_case
from smcsim.simulation.rheometer import build_rheometer_setup

CASE = "press_rheometer_50_3d"
STIFF_BULK_MODULUS = 1.0e11  # Pa: the 1D model has no incompressible option
TRANSITION = {  # physics.md section 7 / press_rheometer_50: sticking to hydrodynamic
    "model": "transition",
    "sticking_stress": 1.5e5,
    "coefficient": 3.0e6,
    "exponent": 1.0,
    "transition_speed": 1.0e-3,
    "form": "blend",
}


def rheometer_counterpart(case: CavityFlowCase) -> RheometerCase:
    """The 1D press rheometer with the physics of the 3D ``case`` (module docstring)."""
    (stack,) = case.charge
    assert stack.origin == (0.0, 0.0, 0.0) and stack.size[1] == case.mold.width
    data = load_case("press_rheometer_50").model_dump()
    data["mold"].update(length=case.mold.length, width=case.mold.width)
    data["charge"] = [
        {
            "origin": [0.0, 0.0, 0.0],
            "size": [stack.size[0], case.mold.width, stack.size[2]],
            "temperature": stack.temperature,
        }
    ]
    data["material"] = {
        "density": case.material.density,
        "viscosity": case.material.viscosity.model_dump(),
        "eos": {"model": "linear", "bulk_modulus": STIFF_BULK_MODULUS},
        "thermal": None,
    }
    data["fibers"] = {"volume_fraction": 0.0, "suspension": "none"}
    data["orientation"] = {"model": "none"}
    data["friction"] = case.friction.model_dump()
    data["press"] = case.press.model_dump()
    if data["press"]["damping_gain"] is None:  # the 3D default of an incompressible charge
        data["press"]["damping_gain"] = 0.0
    data["sensors"] = {"positions": case.sensors.positions}
    data["run"].update(end_time=case.run.end_time, final_gap=case.run.final_gap)
    return parse_case(data, source="1D counterpart of " + case.name)


def with_changes(case: CavityFlowCase, **tables) -> CavityFlowCase:
    """``case`` with some of its tables updated (``press={"max_force": None}``), validated."""
    data = case.model_dump()
    for table, changes in tables.items():
        if isinstance(data[table], dict) and "model" not in changes:
            data[table].update(changes)
        else:
            data[table] = changes
    return parse_case(data)


def force_deviation(run: FlowRun, history: RheometerHistory) -> tuple[np.ndarray, np.ndarray]:
    """Gaps of the 3D steps inside the gap range of the 1D history and the relative
    difference of the 3D force from the 1D force interpolated at those gaps. The 1D row
    at t = 0 is left out: it records the state before the first step, with force 0."""
    gap_1d, force_1d = history.column("gap_m")[1:], history.column("force_N")[1:]
    assert np.all(np.diff(gap_1d) < 0)  # the press closes all the time: F(h) is a function
    gap, force = run.column("gap_m"), run.column("force_N")
    inside = (gap <= gap_1d[0]) & (gap >= gap_1d[-1])
    reference = np.interp(gap[inside], gap_1d[::-1], force_1d[::-1])
    return gap[inside], force[inside] / reference - 1.0


@pytest.fixture(scope="module")
def case() -> CavityFlowCase:
    return load_case(CASE)


def quiet(case: CavityFlowCase) -> CavityFlowCase:
    """``case`` writing fields only at the end and no checkpoints (a third less run time;
    the output times also cap the steps, which changes the forces by < 0.1 %)."""
    return with_changes(
        case, output={"interval": case.run.end_time, "checkpoint_interval": 100_000}
    )


@pytest.fixture(scope="module")
def run_3d(case, tmp_path_factory) -> FlowRun:
    return run_flow_case(quiet(case), tmp_path_factory.mktemp("press_rheometer_50_3d"))


@pytest.fixture(scope="module")
def history_1d(case) -> RheometerHistory:
    return simulate(build_rheometer_setup(rheometer_counterpart(case)))


def test_case_is_the_isothermal_incompressible_rheometer(case):
    """The case describes the thesis rheometer with the 1D-comparable physics, and its
    grid resolves the final gap with two cells."""
    assert case.solver == "flow" and case.mold.kind == "flat_box"
    assert (case.mold.length, case.mold.width) == (0.8, 0.45)
    (stack,) = case.charge
    assert stack.size == (0.4, 0.45, 0.005)
    assert stack.size[0] * stack.size[2] / case.mold.length == pytest.approx(case.run.final_gap)
    assert case.material.thermal is None and not case.material.compressible
    assert case.press.max_force == 4.4e6 and case.press.profile[0][1] == 1.0e-3
    assert case.sensors.positions == load_case("press_rheometer_50").sensors.positions
    assert all(y == 0.225 for _, y in case.sensors.positions)
    model = build_flow_model(case)  # runs grid.check_gap_resolution(final_gap)
    assert case.run.final_gap / model.grid.spacing[2] >= 2 - 1e-9


def test_force_agrees_with_the_1d_model_while_filling(case, run_3d, history_1d):
    """3D and 1D force at the same gaps within 10 % (the issue's requirement) from the
    first step to the filled cavity at 2.5 mm, and the press switches to force control at
    about the same gap.

    Measured (dx = 5 mm): the 3D force is 4 - 6 % lower before the switch, for two reasons:
    a front cell counts only once it is full (up to ``3 dx / X``, 3.5 % at the switch) and
    the through-thickness shear lowers the slip velocity below the mean velocity the 1D
    plug flow has at the wall (``lambda h / (6 eta)`` = 2.5 % at 5 mm); after the switch
    both hold F_max, within +-1.5 %, with +2 ... 3 % single steps where a 3D front column
    turns fluid. Range -6.3 % ... +2 % (+3.8 % with the fill step of an earlier solver).
    The first 3D step (5 mm) lies outside the compared range, as the 1D history starts
    with force 0 before its first step (see :func:`force_deviation`)."""
    gap, deviation = force_deviation(run_3d, history_1d)
    assert gap.size >= run_3d.column("gap_m").size - 1
    assert gap.max() > 0.00495 and gap.min() < 1.01 * case.run.final_gap
    assert np.abs(deviation).max() < 0.10
    F_max = case.press.max_force
    switch_gap_3d = run_3d.column("gap_m")[np.argmax(run_3d.column("force_N") >= F_max)]
    switch_gap_1d = history_1d.column("gap_m")[np.argmax(history_1d.column("force_N") >= F_max)]
    assert switch_gap_3d == pytest.approx(switch_gap_1d, rel=0.03)


def test_force_controller_holds_max_force_after_the_switch(case, run_3d):
    """After the switch (at 0.66 s, 4.34 mm, early in the 9.6 s filling) the force stays
    within 3 % of F_max (the issue's requirement) once a transient of 0.2 s has passed,
    the step at the closing gap (where the last front cells fill) left out; the speed
    never becomes negative and never stops the press before the cavity is full.

    What remains are single-step spikes of +2 ... 2.7 % (+3.1 % in the first 0.2 s; +3.7 %
    at the fill step with an earlier solver) each time a 3D front column turns fluid (a
    cell counts once full: a jump of about ``3 dx / X`` in force that the controller can
    only correct in the next step), not an oscillation: the rms deviation is about 1 %.
    (``summary["switch_time_s"]`` is not compared: it runs ``run.max_step`` late.)"""
    F_max = case.press.max_force
    time, gap = run_3d.column("time_s"), run_3d.column("gap_m")
    speed, force = run_3d.column("speed_m_s"), run_3d.column("force_N")
    assert np.all(speed >= 0.0) and np.all(np.diff(gap) <= 0.0)
    switch = int(np.argmax(force >= F_max))
    assert force[switch] >= F_max and run_3d.summary["switch_time_s"] is not None
    assert time[switch] < 1.0 and time[-1] - time[switch] > 5.0  # early switch, long hold
    assert np.all(speed[switch:] > 0.0)
    deviation = force[switch:] / F_max - 1.0
    held = time[switch:-1] >= time[switch] + 0.2
    assert np.abs(deviation[:-1][held]).max() < 0.03
    assert np.abs(deviation).max() < 0.05
    assert np.sqrt(np.mean(deviation**2)) < 0.015


def test_sensors_read_zero_before_the_front_and_positive_after(case, run_3d):
    """Each sensor reads exactly 0 while the front (thickness-averaged, ``X = V / (B h)``)
    is more than two cells short of it and a positive pressure once the front is more than
    two cells past it. Within those cells the reading turns on as its column gets fluid
    cells (the middle layers run ahead; a lone fluid cell may read about 0, slightly
    negative: -26 kPa once, at x = 450 mm)."""
    dx = build_flow_model(case).grid.spacing[0]
    (stack,) = case.charge
    front = stack.size[0] * stack.size[2] / run_3d.column("gap_m")
    reached = 0
    for k, (x, _) in enumerate(case.sensors.positions):
        reading = run_3d.column(f"sensor_{k + 1}_Pa")
        assert np.all(reading[front < x - 2 * dx] == 0.0), x
        assert np.all(reading[front > x + 2 * dx] > 0.0), x
        assert reading[-1] > 0.0, x
        reached += bool(np.any(front < x - 2 * dx))
    assert reached == 6  # the sensors from x = 450 mm on lie beyond the stack


@pytest.mark.slow
def test_force_without_controller_agrees_with_the_1d_model(case, tmp_path):
    """Without force control (1 mm/s all the way to the filled cavity, up to about 75 MN)
    the 3D force stays within 10 % of the 1D force at the same gaps (measured -6.3 % ...
    +0.4 %, mean -3.4 %: see test_force_agrees_with_the_1d_model_while_filling)."""
    profile_only = with_changes(case, press={"max_force": None})
    run = run_flow_case(quiet(profile_only), tmp_path)
    history = simulate(build_rheometer_setup(rheometer_counterpart(profile_only)))
    gap, deviation = force_deviation(run, history)
    assert gap.min() < 1.01 * case.run.final_gap
    assert run.column("force_N").max() > 10 * case.press.max_force
    assert np.abs(deviation).max() < 0.10


@pytest.mark.slow
def test_transition_friction_converges_and_agrees_with_the_1d_model(case, tmp_path):
    """With the physics.md sticking-to-hydrodynamic blend (150 kPa, 3 MN s/m^3, v_t =
    1 mm/s; velocity weakening) the secant Picard iterations of every 3D step converge
    before the cap (measured 3 ... 10 iterations), and the force stays within 10 % of the
    1D model with the same law (which lags the weakening magnitude by one step). The slip
    is fast (up to 0.1 m/s) except near the closed end, so the law acts almost as the
    hydrodynamic one here."""
    transition = with_changes(case, friction=TRANSITION)
    cap = build_flow_model(transition).solver.picard_iterations
    run = run_flow_case(quiet(transition), tmp_path)
    assert run.column("picard_iterations").max() < cap
    history = simulate(build_rheometer_setup(rheometer_counterpart(transition)))
    _, deviation = force_deviation(run, history)
    assert np.abs(deviation).max() < 0.10


def compressible_hold(case: CavityFlowCase, tmp_path, damping: float | None) -> float:
    """Max |F / F_max - 1| from 0.5 s after the switch of the case made compressible
    (K = 190 MPa) with the physics.md ``final_speed`` error scale."""
    press = {"error_scale": "final_speed", "damping_gain": damping}
    changed = with_changes(quiet(case), material={"compressible": True}, press=press)
    run = run_flow_case(changed, tmp_path)
    time, force = run.column("time_s"), run.column("force_N")
    assert np.all(run.column("speed_m_s") >= 0.0)
    switch = run.summary["switch_time_s"]
    assert switch is not None and time[-1] > switch + 5.0
    return float(np.abs(force[time > switch + 0.5] / case.press.max_force - 1.0).max())


def test_compressible_charge_holds_max_force_with_the_default_damping(case, tmp_path):
    """A compressible charge gets the damping gain P_d = 5 by default (its force follows
    the gap like a spring): within 3 % of F_max from 0.5 s after the switch (the issue's
    requirement; measured 1.39 %)."""
    assert (
        build_flow_model(
            with_changes(case, material={"compressible": True})
        ).press.controller.damping
        == 5.0
    )
    assert compressible_hold(case, tmp_path, None) < 0.03


@pytest.mark.slow
def test_compressible_charge_swings_without_damping(case, tmp_path):
    """The undamped physics.md update on the same compressible charge: measured 13.3 %."""
    assert compressible_hold(case, tmp_path, 0.0) > 0.05
