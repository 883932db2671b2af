"""Patch cases from the CLI: the built-in single-element and bias-extension cases, their
outputs (history, summary, VTU read back with meshio, plots) and bad input."""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from typer.testing import CliRunner

from smcsim.cli import app
from smcsim.io.schema import CaseError, load_case
from smcsim.simulation.patch import HISTORY_COLUMNS, run_patch_case


def read_history(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def test_single_element_case_overlays_three_fracture_energies(tmp_path):
    """Thesis Fig. 6.4 from the CLI: one run per fracture energy and one overlay; the
    element peaks at S22 = Y22 = 500 MPa (nominal 524.3 MPa, the St. Venant-Kirchhoff
    stretch at E22 = 0.05), W = 12.5 mJ/mm^2 breaks at once, W = 50 keeps the most."""
    result = CliRunner().invoke(app, ["patch", "patch_single_element", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "plots" / "sweep.png").stat().st_size > 0
    runs = json.loads((tmp_path / "summary.json").read_text())["runs"]
    key = "material.matrix.fracture_energy"  # a sweep labels its runs as smcsim run does
    assert [r["label"] for r in runs] == [f"{key}=12500", f"{key}=25000", f"{key}=50000"]
    for run in runs:
        assert run["max_nominal_stress_Pa"] == pytest.approx(524.3e6, rel=1e-3)
        assert run["displacement_at_max_force_m"] == pytest.approx(0.0488e-3, rel=0.01)
    damage = [r["max_matrix_damage"] for r in runs]
    assert damage[0] == pytest.approx(0.999) and damage[0] > damage[1] > damage[2] > 0.0
    history = read_history(tmp_path / "run_2" / "history.csv")
    assert list(history.dtype.names) == list(HISTORY_COLUMNS)
    assert history["nominal_stress_Pa"][-1] == pytest.approx(0.0, abs=1e3)  # unloaded
    for name in ("force_displacement.png", "damage.png"):
        assert (tmp_path / "run_1" / "plots" / name).stat().st_size > 0


def test_bias_extension_smoke_writes_paraview_fields(tmp_path):
    """The bias-extension case to 2 mm in 12 steps: the VTU files read back with meshio
    carry the documented fields; damage starts and never decreases."""
    case = load_case(
        "patch_bias_extension", {"run.end_time": 0.24, "run.steps": 12, "output.count": 3}
    )
    (run,) = run_patch_case(case, tmp_path)
    history = read_history(tmp_path / "history.csv")
    assert len(history) == 13
    assert np.all(np.diff(history["max_matrix_damage"]) >= 0.0)
    assert history["max_matrix_damage"][-1] > 0.5
    assert history["displacement_m"][-1] == pytest.approx(0.002)
    assert 100.0 < run.summary["max_force_N"] < 500.0
    pvd = (tmp_path / "fields.pvd").read_text()
    assert pvd.count("<DataSet") == 3
    mesh = meshio.read(tmp_path / "fields" / "patch_0012.vtu")
    assert mesh.cells[0].type == "quad" and len(mesh.cells[0].data) == run.summary["elements"]
    for name in ("cauchy_stress_Pa", "matrix_damage", "stitching_damage", "fiber_direction",
                 "shear_angle_rad", "green_strain"):  # fmt: skip
        assert name in mesh.cell_data
    assert mesh.cell_data["cauchy_stress_Pa"][0].shape == (run.summary["elements"], 9)
    assert "displacement_m" in mesh.point_data
    direction = mesh.cell_data["fiber_direction"][0]
    np.testing.assert_allclose(np.linalg.norm(direction, axis=1), 1.0, rtol=1e-9)


@pytest.mark.slow
def test_bias_extension_case_force_curve(tmp_path):
    """The shipped case (4 mm quads, 100 steps, about 20 s): the force rises to a peak of
    277.5 N at 2.9 mm, the stitching fails in bands along the rovings and the force
    falls to about 60 % of the peak by 5 mm."""
    (run,) = run_patch_case(load_case("patch_bias_extension"), tmp_path)
    assert run.summary["max_force_N"] == pytest.approx(277.5, rel=0.01)
    history = read_history(tmp_path / "history.csv")
    late = history["force_N"][history["displacement_m"] > 0.005]
    assert late.min() < 0.7 * run.summary["max_force_N"]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"material.matrix.modulus": [0.0, 1e8]},
            r"material.matrix.modulus.0 = 0.0: .*greater than 0",
        ),
        ({"material.matrix.tensile_strength": [-1.0, 1e6]}, r"tensile_strength.0 = -1.0"),
        ({"material.stitching.fracture_energy": 0.0}, r"stitching.fracture_energy = 0.0"),
        ({"mesh.fiber_direction": [0.0, 0.0, 0.0]}, r"fiber_direction = \[0.0, 0.0, 0.0\]"),
        ({"history.boundary": "clamp"}, r"history.boundary = 'clamp' is not a \[\[boundary\]\]"),
        (
            {"load": [{"name": "pull", "nodes": "top", "force": [0.0, 0.0, 0.0]}]},
            r"load.0.force = .*must be a finite, nonzero vector",
        ),
    ],
)
def test_bad_patch_cases_fail_before_computing(overrides, message):
    with pytest.raises(CaseError, match=message):
        load_case("patch_bias_extension", overrides)


def test_cli_refuses_a_mesh_that_would_snap_back(tmp_path):
    result = CliRunner().invoke(
        app, ["patch", "patch_bias_extension", "--out", str(tmp_path), "--set",
              "mesh.element_size=0.01"],
    )  # fmt: skip
    assert result.exit_code == 2
    text = " ".join(result.output.split())
    assert "snap back" in text and "use elements of at most 7.812 mm" in text


def test_a_fiber_direction_normal_to_the_patch_is_refused(tmp_path):
    case = load_case("patch_single_element", {"mesh.fiber_direction": [0.0, 0.0, 1.0]})
    with pytest.raises(ValueError, match="must be tangent to the patch"):
        run_patch_case(case, tmp_path)


def test_a_case_under_force_control_reports_the_applied_force(tmp_path):
    """``[[load]]`` replaces the top clamp: the history gives the applied force and the
    mean displacement of the loaded nodes (the elastic SVK stretch of 400 MPa)."""
    data = load_case("patch_single_element").model_dump()
    data["boundary"] = [b for b in data["boundary"] if b["name"] != "top"]
    data["load"] = [
        {"name": "pull", "nodes": "top", "force": (0.0, 40.0, 0.0), "table": [(0, 0), (1, 1)]}
    ]
    data["history"]["boundary"] = "pull"
    data["run"].update(end_time=1.0, steps=5)
    data["output"]["count"] = 2
    data["sweep"] = {}
    from smcsim.io.schema import parse_case

    (run,) = run_patch_case(parse_case(data), tmp_path)
    history = read_history(tmp_path / "history.csv")
    np.testing.assert_allclose(history["force_N"], np.linspace(0.0, 40.0, 6))
    eps = history["displacement_m"][-1] / 1e-3
    assert (1 + eps) * 1e10 * (eps + eps**2 / 2) == pytest.approx(400e6, rel=1e-8)
    assert run.summary["max_matrix_damage"] == 0.0
