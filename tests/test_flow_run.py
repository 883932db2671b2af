"""The 3D flow cases from case file to results folder (smcsim run)."""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from typer.testing import CliRunner

from smcsim.cli import app
from smcsim.io.schema import builtin_case_names, load_case, parse_case
from smcsim.simulation.flow import build_flow_model, run_flow_case

FLOW_CASES = [name for name in builtin_case_names() if load_case(name).solver == "flow"]


def test_flow_cases_are_built_in():
    assert {"linear_compression_3d", "square_stack"} <= set(FLOW_CASES)


def test_linear_compression_3d_case_matches_eq_4_49(tmp_path):
    """The built-in case at its default grid (2 x 50 x 0.5 mm, K0 = 190 MPa): force
    within 5 % of eq. 4.49 (no inertia) from 5 mm to 1.5 mm, SMC mass conserved to
    rounding, the volume compacted by no more than p_max / K0, and the VTU files open
    with meshio with the expected cells and fields."""
    case = load_case("linear_compression_3d")
    result = run_flow_case(case, tmp_path)
    gap = result.column("gap_m")
    force = result.column("force_N")
    X = 0.05 * 0.005 / gap
    analytical = 4 * 1.0e5 * 1.667e-3 * X * 0.05 / gap
    assert gap[-1] == pytest.approx(0.0015)
    assert np.abs(force / analytical - 1).max() < 0.05
    mass = result.column("smc_mass_kg")
    assert np.abs(mass / mass[0] - 1).max() < 1e-12
    volume = result.column("smc_volume_m3")
    pressure = 2 * 1.0e5 * 1.667e-3 / 0.0015  # plug-flow pressure at the end
    assert 0 < 1 - volume[-1] / volume[0] < 1.5 * pressure / 1.9e8
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["fill_time_s"] is None and summary["error"] is None
    pvd = (tmp_path / "fields.pvd").read_text()
    files = sorted((tmp_path / "fields").glob("*.vtu"))
    assert len(files) >= 5 and all(f.name in pvd for f in files)
    mesh = meshio.read(files[-1])
    fill = mesh.cell_data["fill"][0]
    open_volume = 0.2 * 0.05 * 0.0015
    cell_volume = 0.002 * 0.05 * 0.0005
    assert len(fill) == pytest.approx(open_volume / cell_volume, rel=1e-9)
    for name in ("velocity_m_s", "pressure_Pa", "density_kg_m3", "temperature_K",
                 "viscosity_Pa_s", "shear_rate_1_s"):  # fmt: skip
        assert name in mesh.cell_data
    assert np.sum(fill) * cell_volume == pytest.approx(volume[-1], rel=1e-9)
    assert (tmp_path / "plots" / "press.png").stat().st_size > 0
    assert len(list((tmp_path / "plots").glob("fill_*.png"))) == len(files)


def small_square_stack():
    case = load_case("square_stack")
    return case.model_copy(
        update={
            "run": case.run.model_copy(update={"final_gap": 0.009}),
            "output": case.output.model_copy(update={"interval": 10.0}),
        }
    )


def test_square_stack_spreads_symmetrically(tmp_path):
    """The square stack in the middle of flat plates spreads alike in x and y: the extents
    of the SMC agree within one cell, and so do the two halves of each axis."""
    result = run_flow_case(small_square_stack(), tmp_path)
    model = build_flow_model(small_square_stack())
    mesh = meshio.read(sorted((tmp_path / "fields").glob("*.vtu"))[-1])
    fill = mesh.cell_data["fill"][0]
    centres = mesh.points[mesh.cells[0].data].mean(axis=1)
    full = centres[fill > 0.5]
    dx = model.grid.spacing[0]
    extent = full.max(axis=0) - full.min(axis=0)
    assert abs(extent[0] - extent[1]) <= dx * (1 + 1e-9)
    assert extent[0] > 0.025 + dx  # it did spread
    middle = 0.04
    for axis in (0, 1):
        assert abs((full[:, axis].max() - middle) - (middle - full[:, axis].min())) <= dx
    mass = result.column("smc_mass_kg")
    assert mass[-1] == pytest.approx(mass[0], rel=1e-12)


def test_restart_reproduces_the_uninterrupted_run(tmp_path):
    """Stop after 30 steps (checkpoint at step 20), restart: the history equals that of an
    uninterrupted run to within the solver tolerance."""
    case = load_case("linear_compression_3d")
    short = case.model_copy(
        update={
            "run": case.run.model_copy(update={"final_gap": 0.004}),
            "output": case.output.model_copy(update={"checkpoint_interval": 20}),
        }
    )
    reference = run_flow_case(short, tmp_path / "reference")
    stopped = short.model_copy(update={"run": short.run.model_copy(update={"max_steps": 30})})
    run_flow_case(stopped, tmp_path / "restarted")
    assert (tmp_path / "restarted" / "checkpoints" / "checkpoint_000020.h5").is_file()
    restarted = run_flow_case(short, tmp_path / "restarted", restart=True)
    assert len(restarted.rows) == len(reference.rows)
    for name in ("time_s", "gap_m", "force_N"):
        np.testing.assert_allclose(restarted.column(name), reference.column(name), rtol=1e-6)
    pvd = (tmp_path / "restarted" / "fields.pvd").read_text()
    assert pvd.count("<DataSet") == (tmp_path / "reference" / "fields.pvd").read_text().count(
        "<DataSet"
    )


def test_restart_keeps_the_charge_tracer(tmp_path):
    """Two stacks at the ends of a closed box squeezed together: the stacks' shares
    (``charge_k``) in the last VTU file of a restarted run equal the uninterrupted run's;
    they add up to 1 wherever there is SMC."""
    case = load_case(_write_small_case(tmp_path))
    data = case.model_dump()
    data["mold"]["kind"] = "flat_box"
    data["charge"] = [
        {"origin": [0.0, 0.0, 0.0], "size": [0.02, 0.02, 0.004]},
        {"origin": [0.08, 0.0, 0.0], "size": [0.02, 0.02, 0.004]},
    ]
    data["run"].update(final_gap=0.0025)
    data["output"].update(checkpoint_interval=10, interval=100.0)
    two = parse_case(data)
    run_flow_case(two, tmp_path / "reference")
    stopped = two.model_copy(update={"run": two.run.model_copy(update={"max_steps": 15})})
    run_flow_case(stopped, tmp_path / "restarted")
    run_flow_case(two, tmp_path / "restarted", restart=True)
    shares = []
    for folder in ("reference", "restarted"):
        mesh = meshio.read(sorted((tmp_path / folder / "fields").glob("*.vtu"))[-1])
        shares.append([mesh.cell_data[f"charge_{k}"][0] for k in range(2)])
    np.testing.assert_allclose(shares[1], shares[0], atol=1e-6)
    total = shares[0][0] + shares[0][1]
    np.testing.assert_allclose(total[total > 0], 1.0, atol=1e-9)
    assert 0.0 < shares[0][0].max() and shares[0][1].max() > 0.0


def test_run_command_prints_the_summary(tmp_path):
    runner = CliRunner()
    result = runner.invoke(
        app, ["run", str(_write_small_case(tmp_path)), "--out", str(tmp_path / "out")]
    )
    assert result.exit_code == 0, result.output
    assert "3D flow" in result.output
    assert (tmp_path / "out" / "history.csv").is_file()


def _write_small_case(tmp_path):
    text = """
name = "tiny"
solver = "flow"
[mold]
kind = "flat_channel"
length = 0.1
width = 0.02
gap = 0.004
[[charge]]
size = [0.03, 0.02, 0.004]
[material]
viscosity = { model = "newtonian", viscosity = 1.0e5 }
[press]
profile = [[0.004, 1.0e-3]]
[grid]
spacing = [0.005, 0.02, 0.001]
[run]
final_gap = 0.003
"""
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"charge": [{"origin": [0.09, 0.0, 0.0], "size": [0.03, 0.02, 0.004]}]}, "stack"),
        ({"charge": [{"size": [0.03, 0.02, 0.006]}]}, "thicker|gap"),
        (
            {
                "charge": [
                    {"size": [0.03, 0.02, 0.004]},
                    {"origin": [0.02, 0.0, 0.0], "size": [0.03, 0.02, 0.004]},
                ]
            },
            "overlap",
        ),
        ({"grid": {"spacing": [0.005, 0.02, 0.002]}}, r"expected dz in \(0, 0\.0015\] m"),
    ],
)
def test_cases_that_cannot_work_fail_before_computing(tmp_path, changes, message):
    path = _write_small_case(tmp_path)
    data_case = load_case(path)
    data = data_case.model_dump()
    data.update(changes)
    from smcsim.io.schema import parse_case

    with pytest.raises(ValueError, match=message):
        build_flow_model(parse_case(data))


def test_non_positive_viscosity_is_a_case_error(tmp_path):
    from smcsim.io.schema import CaseError

    with pytest.raises(CaseError, match=r"material\.viscosity"):
        load_case(
            _write_small_case(tmp_path), {"material.viscosity": {"model": "newtonian",
                                                                 "viscosity": 0.0}}
        )  # fmt: skip


def test_heated_charge_warms_towards_the_mold_temperature(tmp_path):
    """With [material.thermal] the SMC exchanges heat with the 145 C molds: the mean
    temperature rises monotonically, stays below the mold temperature, and the hotter,
    thinner-flowing charge needs less force than an adiabatic one at the same gap."""
    base = load_case(_write_small_case(tmp_path))
    thermal = {"conductivity": 0.5, "heat_capacity": 1530.0, "gap_conductance": 1000.0}
    data = base.model_dump()
    data["mold"]["temperature"] = 418.15
    data["material"]["viscosity"] = {"model": "cross_wlf"}
    from smcsim.io.schema import parse_case

    cold = run_flow_case(parse_case(data), tmp_path / "cold")
    data["material"]["thermal"] = thermal
    warm = run_flow_case(parse_case(data), tmp_path / "warm")
    temperature = warm.column("mean_temperature_K")
    assert np.all(np.diff(temperature) > 0) and temperature[-1] < 418.15
    assert temperature[-1] > temperature[0] + 1.0
    assert np.allclose(cold.column("mean_temperature_K"), 298.15)
    assert warm.column("force_N")[-1] < cold.column("force_N")[-1]


def test_compressible_charge_packs_a_closed_cavity(tmp_path):
    """A stack that fills a closed box: after the fill the compressible SMC is packed (the
    press goes on closing, the density and force rise; the force tends to the equation of
    state's K0 ln(V0 / V) times the mold area), the mass stays exact; an incompressible
    charge ends the run at the fill. A compressible row carries the force of its step's
    backward-Euler solve, i.e. the pressure at the end of the step: the row before the last
    is compared with the packing force at the final state."""
    from smcsim.io.schema import parse_case

    data = load_case(_write_small_case(tmp_path)).model_dump()
    data["mold"] = {"kind": "flat_box", "length": 0.04, "width": 0.02, "gap": 0.004}
    data["charge"] = [{"size": [0.03, 0.02, 0.004]}]
    data["run"]["final_gap"] = 0.0028
    packed = run_flow_case(parse_case(data), tmp_path / "packed")
    fill = packed.summary["fill_time_s"]
    assert fill is not None and packed.column("gap_m")[-1] == pytest.approx(0.0028)
    time, force = packed.column("time_s"), packed.column("force_N")
    assert force[-1] > 1.5 * force[time <= fill][-1]
    mass = packed.column("smc_mass_kg")
    assert mass[-1] == pytest.approx(mass[0], rel=1e-12)
    volume = packed.column("smc_volume_m3")
    assert volume[-1] < 0.95 * volume[0]
    packing = 1.9e8 * np.log(volume[0] / volume[-1]) * 0.04 * 0.02
    assert force[-2] == pytest.approx(packing, rel=0.01)  # measured 0.13 %
    data["material"]["compressible"] = False
    stopped = run_flow_case(parse_case(data), tmp_path / "stopped")
    assert stopped.column("gap_m")[-1] > 0.0028
    assert stopped.column("smc_volume_m3")[-1] == pytest.approx(volume[0], rel=1e-12)
