"""The 3D press rheometer with fibers (built-in case ``press_rheometer_50_3d_fibers``): the
force against the 1D press rheometer model with the same physics and the same fibers.

The 1D counterpart is the one of ``tests/test_flow_press.py`` (the plaque, stack,
Newtonian viscosity, friction law and press of the 3D case, isothermal, incompressible
enough) with the 3D case's ``[fibers]`` and ``[orientation]`` tables: both models carry
A with Jeffery's model from the planar isotropic state and add the Shaqfeh-Fredrickson
fiber stress of the same A to the paste's.
"""

from __future__ import annotations

import numpy as np
import pytest

from smcsim.io.schema import CavityFlowCase, RheometerCase, load_case, parse_case
from smcsim.rheometer.model import RheometerHistory, simulate
from smcsim.simulation.flow import FlowRun, run_flow_case
from smcsim.simulation.rheometer import build_rheometer_setup
from tests.test_flow_press import force_deviation, quiet, rheometer_counterpart, with_changes

CASE = "press_rheometer_50_3d_fibers"


def fiber_counterpart(case: CavityFlowCase) -> RheometerCase:
    """The 1D press rheometer of ``case`` with its fibers and orientation model."""
    data = rheometer_counterpart(case).model_dump()
    data["fibers"] = case.fibers.model_dump()
    data["orientation"] = case.orientation.model_dump()
    return parse_case(data, source="1D counterpart of " + case.name)


@pytest.fixture(scope="module")
def case() -> CavityFlowCase:
    return load_case(CASE)


@pytest.fixture(scope="module")
def run_3d(case, tmp_path_factory) -> FlowRun:
    return run_flow_case(quiet(case), tmp_path_factory.mktemp(CASE))


@pytest.fixture(scope="module")
def history_1d(case) -> RheometerHistory:
    return simulate(build_rheometer_setup(fiber_counterpart(case)))


def test_case_is_the_paste_rheometer_with_the_1d_cases_fibers(case):
    """Everything but the fibers is ``press_rheometer_50_3d``; the fibers are those of the
    1D ``press_rheometer_50``."""
    paste = load_case("press_rheometer_50_3d").model_dump()
    data = case.model_dump()
    for table in ("mold", "charge", "material", "friction", "side_friction", "press", "grid"):
        assert data[table] == paste[table], table
    assert paste["fibers"] is None
    one_d = load_case("press_rheometer_50").fibers
    assert case.fibers.volume_fraction == one_d.volume_fraction == 0.23
    assert case.fibers.aspect_ratio == one_d.aspect_ratio
    assert case.fibers.suspension_parameters == one_d.suspension_parameters
    assert case.orientation_model.model == "jeffery"


def test_fibers_raise_the_force_and_agree_with_the_1d_model(case, run_3d, history_1d):
    """The fibers raise the force above the paste's (the 1D models at the start: 1.8
    times; the friction carries most of the paste's force), and the 3D force with fibers
    stays within 5 % of the 1D force with fibers at the same gaps while filling (measured
    -3.1 ... +1.9 %; the fiber viscosity of the 3D model scaled by 1.12 / 0.88 gives
    +7.4 / -8.4 %: the paste's 10 % of tests/test_flow_press.py would pass both), up to
    the fill step.

    The fill step (the front column meets the mold end) is left out: there the SMC,
    flowing at about 17 mm/s, stops within the last 5 mm cell, and the fibers (A_xx =
    0.66) resist that compression along x about 150 times the paste: the pressure at the
    end reaches 51 MPa and the force 3.9 F_max for that one step (the paste's own fill
    step: +3.6 %). The 1D model's front stops at the wall without such a zone."""
    gap, deviation = force_deviation(run_3d, history_1d)
    assert gap.size >= run_3d.column("gap_m").size - 1
    assert gap.min() < 1.01 * case.run.final_gap
    assert np.abs(deviation[:-1]).max() < 0.05
    assert deviation[-1] > 1.0  # the fill step
    paste = simulate(build_rheometer_setup(rheometer_counterpart(case)))
    first = history_1d.column("gap_m")[1:6]
    paste_force = np.interp(
        first[::-1], paste.column("gap_m")[1:][::-1], paste.column("force_N")[1:][::-1]
    )[::-1]
    assert np.all(history_1d.column("force_N")[1:6] > 1.5 * paste_force)  # measured 1.8


def test_orientation_follows_the_1d_model(run_3d, history_1d):
    """The squeeze flow along x aligns the fibers as in the 1D model: the mass-weighted
    mean A_xx of the 3D run equals the 1D model's A_xx at the same gap within 0.005 (from
    1/2 to 0.666 at the filled cavity; measured max 0.0015), the orientation stays in
    the plane with trace one, and its smallest eigenvalue is IBOF's, as in the 1D model:
    Jeffery's model with IBOF in a planar flow leaves A_zz slightly negative (about -4e-5;
    the 3D run's smallest eigenvalue at the end equals the 1D model's within 2 %, measured
    0.2 %, and its minimum over the run is -4.03e-5)."""
    gap, mean_xx = run_3d.column("gap_m"), run_3d.column("mean_A_xx")
    mean_yy, mean_zz = run_3d.column("mean_A_yy"), run_3d.column("mean_A_zz")
    gap_1d, xx_1d = history_1d.column("gap_m"), history_1d.column("A_xx")
    reference = np.interp(gap[::-1], gap_1d[::-1], xx_1d[::-1])[::-1]
    assert np.abs(mean_xx - reference).max() < 0.005
    assert mean_xx[-1] > 0.65
    assert np.abs(mean_xx + mean_yy + mean_zz - 1.0).max() < 1e-9
    assert np.abs(mean_zz).max() < 1e-3
    floor = np.linalg.eigvalsh(history_1d.cells["orientation"]).min()
    assert -1e-4 < floor < 0.0
    smallest = run_3d.column("min_eigenvalue_A")
    assert smallest[-1] == pytest.approx(floor, rel=0.02)
    assert smallest.min() > -1e-4


@pytest.mark.slow
def test_force_without_controller_agrees_with_the_1d_model(case, tmp_path):
    """Without force control (1 mm/s to the filled cavity) the 3D force with fibers stays
    within 10 % of the 1D force with fibers at the same gaps."""
    profile_only = with_changes(case, press={"max_force": None})
    run = run_flow_case(quiet(profile_only), tmp_path)
    history = simulate(build_rheometer_setup(fiber_counterpart(profile_only)))
    gap, deviation = force_deviation(run, history)
    assert gap.min() < 1.01 * case.run.final_gap
    assert np.abs(deviation[:-1]).max() < 0.10  # the fill step left out, as above
