"""Bundle cases from case file to results folder (smcsim bundles)."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
from typer.testing import CliRunner

from smcsim.cli import app
from smcsim.io.fields import read_grid_series, write_grid_vtu
from smcsim.io.schema import CaseError, builtin_case_names, load_case
from smcsim.simulation.bundles import BundleRunError, run_bundle_case
from tests.test_io_fields import _decode_data_array

BUNDLE_CASES = [name for name in builtin_case_names() if load_case(name).solver == "bundles"]


def read_vtp(path) -> meshio.Mesh:
    """A VTP file of line cells as a meshio.Mesh (meshio reads no PolyData): the XML is
    decoded array by array, as ParaView's reader does."""
    root = ET.parse(path).getroot()
    assert root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")
    points = _decode_data_array(piece.find("Points/DataArray"))
    lines = {element.get("Name"): element for element in piece.find("Lines")}
    connectivity = _decode_data_array(lines["connectivity"])
    offsets = _decode_data_array(lines["offsets"])
    assert np.all(np.diff(np.concatenate([[0], offsets])) == 2)
    point_data = {
        e.get("Name"): _decode_data_array(e) for e in piece.findall("PointData/DataArray")
    }
    cell_data = {
        e.get("Name"): [_decode_data_array(e)] for e in piece.findall("CellData/DataArray")
    }
    return meshio.Mesh(
        points, [("line", connectivity.reshape(-1, 2))], point_data=point_data,
        cell_data=cell_data,
    )  # fmt: skip


def _history(out):
    with open(out / "history.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    return {key: np.array([float(row[key]) for row in rows]) for key in rows[0]}


def test_bundle_cases_are_built_in():
    assert {"bundle_shear", "random_stack", "squeeze_bundles"} <= set(BUNDLE_CASES)


def test_bundle_shear_outputs_open_in_meshio(tmp_path):
    """The built-in case at a shorter end time: the VTP files open with meshio (line
    cells, per-segment and per-node fields) and the PVD lists every output."""
    case = load_case("bundle_shear", {"run.end_time": 0.5, "output.interval": 0.1})
    run_bundle_case(case, tmp_path)
    out = tmp_path
    assert (out / "history.csv").is_file() and (out / "summary.json").is_file()
    assert (out / "plots" / "bundles_top.png").is_file()
    assert (out / "plots" / "orientation.png").is_file()
    assert (out / "bundles.pvd").read_text().count("<DataSet") == 6
    mesh = read_vtp(out / "bundles" / "bundles_00005.vtp")
    assert mesh.cells[0].type == "line" and len(mesh.cells[0].data) == 10
    assert mesh.points.shape == (11, 3)
    for name in ("direction", "abs_px", "curvature_1_m", "contacts", "bundle_id", "stretch"):
        assert name in mesh.cell_data
    assert {"curvature_1_m", "displacement_m"} <= set(mesh.point_data)
    np.testing.assert_array_equal(mesh.cells[0].data[:, 1] - mesh.cells[0].data[:, 0], 1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["segment_count"] == 10
    history = _history(out)
    assert history["A_xx"][-1] > 0.9  # rotated towards the flow direction
    np.testing.assert_allclose(history["drag_x_N"], 0.0, atol=1e-9)  # a force-free bundle


def test_squeeze_bundles_follow_jeffery_ibof_and_map_the_fibers(tmp_path):
    """squeeze_bundles (1 % fibers, contacts with friction and lubrication) for 0.4 s: the
    bundles' global A_xx, A_yy, A_zz follow Jeffery + IBOF for the same flow within 0.03,
    bundle lengths stay within 1 % and the fibers are mapped."""
    case = load_case("squeeze_bundles", {"run.end_time": 0.4, "output.checkpoint_interval": 50})
    result = run_bundle_case(case, tmp_path)
    history = _history(tmp_path)
    for component in ("A_xx", "A_yy", "A_zz"):
        assert np.abs(history[component] - history[f"macro_{component}"]).max() < 0.03
    assert history["A_xx"][-1] > history["A_xx"][0] + 0.01
    assert history["contact_pairs"][1:].min() > 0
    # contacts with lubrication stay stable: only the elastic stretch (~0.3 %) remains
    assert history["length_drift_max"].max() < 0.01
    mesh = meshio.read(tmp_path / "mapped" / "mapped_00004.vtu")
    fraction = mesh.cell_data["fiber_volume_fraction"][0]
    assert fraction.max() > 0
    summary = result.summary
    assert summary["generation"]["segment_count"] == summary["segment_count"]


def test_bundle_run_restarts_from_its_checkpoint(tmp_path):
    case = load_case("bundle_shear", {"run.end_time": 0.3, "output.checkpoint_interval": 100})
    first = run_bundle_case(case, tmp_path / "a")
    (tmp_path / "b").mkdir()
    partial = load_case("bundle_shear", {"run.end_time": 0.1, "output.checkpoint_interval": 100})
    run_bundle_case(partial, tmp_path / "b")
    resumed = run_bundle_case(case, tmp_path / "b", restart=True)
    assert len(resumed.rows) == len(first.rows)
    # every column of every row, the step length and drag of the restored step included
    np.testing.assert_allclose(np.array(resumed.rows), np.array(first.rows), rtol=1e-10, atol=0)


def test_grid_series_roundtrip_drives_bundles(tmp_path):
    """A flow written as VTU frames (uniform 1 mm/s along x in the filled cells) read back
    with read_grid_series drives a bundle one way: it translates with the flow."""
    from smcsim.io.fields import PvdCollection

    shape, spacing = (20, 6, 4), (1e-3, 1e-3, 1e-3)
    pvd = PvdCollection(tmp_path / "fields.pvd")
    for k, time in enumerate((0.0, 1.0)):
        velocity = np.zeros((*shape, 3))
        velocity[..., 0] = 1e-3
        active = np.ones(shape, dtype=bool)
        active[:, :, 3] = False  # an air layer, masked on writing
        path = write_grid_vtu(
            tmp_path / f"f_{k}.vtu", (0, 0, 0), spacing, shape,
            {"velocity_m_s": velocity, "fluid": active.astype(np.uint8),
             "viscosity_Pa_s": np.full(shape, 1e5)},
            active=active,
        )  # fmt: skip
        pvd.add(time, path)
    series = read_grid_series(tmp_path / "fields.pvd")
    assert series.shape == (20, 6, 3)
    assert series.present.all()
    case = load_case(
        "bundle_shear",
        {"flow": {"kind": "grid", "path": str(tmp_path / "fields.pvd")},
         "line": [{"center": [0.005, 0.003, 0.0015], "angle": 30.0, "length": 0.002,
                   "elements": 2, "area": 3.1416e-8}],
         "run.end_time": 0.5, "run.max_step": 0.01, "output.interval": 0.1},
    )  # fmt: skip
    result = run_bundle_case(case, tmp_path / "run")
    moved = np.array(result.rows)[-1]
    assert moved[0] == pytest.approx(0.5)
    mesh = read_vtp(tmp_path / "run" / "bundles" / "bundles_00005.vtp")
    np.testing.assert_allclose(
        mesh.point_data["displacement_m"], np.broadcast_to([0.5e-3, 0, 0], (3, 3)), atol=1e-9
    )


def test_grid_flow_that_misses_the_bundles_is_an_error(tmp_path):
    from smcsim.io.fields import PvdCollection

    shape = (4, 4, 2)
    pvd = PvdCollection(tmp_path / "fields.pvd")
    path = write_grid_vtu(
        tmp_path / "f.vtu", (0, 0, 0), (1e-3, 1e-3, 1e-3), shape,
        {"velocity_m_s": np.zeros((*shape, 3))},
    )  # fmt: skip
    pvd.add(0.0, path)
    case = load_case(
        "bundle_shear",
        {"flow": {"kind": "grid", "path": str(tmp_path / "fields.pvd")},
         "line": [{"center": [0.05, 0.05, 0.0], "angle": 0.0, "length": 0.002,
                   "elements": 2, "area": 3.1416e-8}]},
    )  # fmt: skip
    with pytest.raises(BundleRunError, match="does not cover"):
        run_bundle_case(case, tmp_path / "run")


def test_bad_bundle_cases_name_the_field():
    with pytest.raises(CaseError, match="at least one"):
        load_case("bundle_shear", {"line": []})
    with pytest.raises(CaseError, match="angle"):
        load_case("bundle_shear", {"line": [{"angle": 10.0, "direction": [1, 0, 0]}]})
    with pytest.raises(CaseError, match="volume_fraction"):
        load_case("random_stack", {"stack": [{"volume_fraction": 1.5}]})
    with pytest.raises(CaseError, match=r"flow\.path"):
        load_case("bundle_shear", {"flow": {"kind": "grid"}})


def test_cli_bundles_runs_a_case_file(tmp_path):
    case = tmp_path / "one.toml"
    case.write_text(
        'name = "one"\nsolver = "bundles"\n[flow]\nkind = "planar_elongation"\nrate = 1.0\n'
        "[[line]]\nangle = 30.0\nlength = 0.005\nelements = 3\n"
        "[interaction]\nenabled = false\n[run]\nend_time = 0.05\nmax_step = 0.005\n"
        "[output]\ninterval = 0.05\n"
    )
    result = CliRunner().invoke(app, ["bundles", str(case), "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "r" / "bundles.pvd").is_file()
    wrong = CliRunner().invoke(app, ["bundles", "linear_compression_3d"])
    assert wrong.exit_code != 0 and "bundles case" in wrong.output


def test_bundles_ride_a_3d_flow_run_inside_its_mold(tmp_path):
    """One-way coupling to the 3D solver's output: linear_compression_3d run to a 4 mm gap
    (plug flow, x(t) = x0 h0 / h(t), z(t) = z0 h / h0), then bundles driven by its
    fields.pvd inside the case's mold: a bundle at x0 = 30 mm ends at x0 h0 / h within 1 %
    (measured 0.1 %), nodes stay between the plates, and a bundle at 45 degrees turns
    affinely to atan(h / h0) (measured 38.81 against 38.78 degrees) while sinking to
    z0 h / h0."""
    from smcsim.simulation.flow import run_flow_case

    flow_case = load_case("linear_compression_3d", {"run.final_gap": 0.004, "output.interval": 0.1})
    run_flow_case(flow_case, tmp_path / "flow")
    case = load_case(
        "bundle_shear",
        {"flow": {"kind": "grid", "path": str(tmp_path / "flow" / "fields.pvd"),
                  "flow_case": "linear_compression_3d"},
         "line": [{"center": [0.03, 0.025, 0.0025], "angle": 0.0, "length": 0.005,
                   "elements": 4, "area": 3.1416e-8},
                  {"center": [0.02, 0.025, 0.004], "angle": 45.0, "length": 0.005,
                   "elements": 4, "area": 3.1416e-8}],
         "run.end_time": 0.59, "run.max_step": 0.005, "output.interval": 0.59},
    )  # fmt: skip
    result = run_bundle_case(case, tmp_path / "bundles")
    mesh = read_vtp(tmp_path / "bundles" / "bundles" / "bundles_00001.vtp")
    nodes = mesh.points
    first = nodes[:5]
    gap = 0.005 - 1.667e-3 * 0.59
    stretch = 0.005 / gap
    assert first[:, 0].mean() == pytest.approx(0.03 * stretch, rel=0.01)
    half = 0.5 * 0.2e-3
    assert nodes[:, 2].min() >= half - 1e-12 and nodes[:, 2].max() <= gap - half + 1e-12
    second = nodes[5:]
    e = second[-1] - second[0]
    affine = np.degrees(np.arctan(1.0 / stretch))  # x stretched, y unchanged in the channel
    assert np.degrees(np.arctan2(e[1], e[0])) == pytest.approx(affine, abs=0.5)
    assert second[:, 2].mean() == pytest.approx(0.004 / stretch, rel=0.01)
    assert result.summary["bundle_count"] == 2


def test_random_stack_case_reports_contacts_against_the_estimate(tmp_path):
    """The built-in case: three planar isotropic stacks of single 2.5 mm segments at 1, 10
    and 25 % fibers; the inner segments' touching partners against the excluded-volume
    estimate in summary.json (measured 0.260 / 0.287, 2.870 / 2.869, 7.184 / 7.172; the 1 %
    stack has about 180 contact pairs, so its standard error is 7 %)."""
    result = run_bundle_case(load_case("random_stack"), tmp_path)
    statistics = result.summary["contact_statistics"]
    assert [item["volume_fraction"] for item in statistics] == [0.01, 0.10, 0.25]
    tolerance = {0.01: 0.25, 0.10: 0.06, 0.25: 0.06}
    for item in statistics:
        measured, estimate = item["contacts_per_segment_inner"], item["estimate_excluded_volume"]
        assert measured == pytest.approx(estimate, rel=tolerance[item["volume_fraction"]])
        assert item["phi1"] == pytest.approx(2 / np.pi, abs=0.01)
    assert (tmp_path / "mapped.pvd").is_file()


@pytest.mark.slow
def test_squeeze_bundles_at_25_percent_match_the_thesis_contact_count(tmp_path):
    """The linear compression stack with 25 % bundles (0.5 mm wide) for 0.3 s: the thesis
    reports 87120 contact pairs among 37577 segments (4.63 per segment); counting pairs that
    touch or lubricate (within h_s = d_b) smcsim has 4.55 (within 10 %); A_xx follows Jeffery
    + IBOF within 0.03 despite the contacts."""
    stack = {"origin": [0, 0, 0], "size": [0.05, 0.05, 0.005], "length": 0.025,
             "elements": 10, "volume_fraction": 0.25, "area": 3.1416e-8, "width": 5e-4}  # fmt: skip
    case = load_case(
        "squeeze_bundles",
        {"stack": [stack], "run.end_time": 0.3, "output.interval": 0.1,
         "mapping.spacing": None},
    )  # fmt: skip
    result = run_bundle_case(case, tmp_path)
    history = _history(tmp_path)
    segments = result.summary["segment_count"]
    per_segment = 2.0 * history["contact_pairs"][1:] / segments
    assert np.all(np.abs(per_segment / (2 * 87120 / 37577) - 1) < 0.10)
    assert np.abs(history["A_xx"] - history["macro_A_xx"]).max() < 0.03


def test_implicit_contact_scheme_runs_a_bundle_case(tmp_path):
    """``[interaction] scheme = "implicit"`` reaches the stepper (none given: explicit in a
    bundle run) and a random_stack run (its 10 % stack, 20 x 20 mm) with it finishes with
    contacts counted; the touching partners at the start are the explicit scheme's (the
    same positions). (Its 25 % stack of single segments, 115000 pairs among 17900
    segments, takes 14 - 30 s per implicit step with any solver: a limit of the scheme.)"""
    from smcsim.simulation.bundles import build_bundle_model

    assert build_bundle_model(load_case("random_stack")).stepper.contact_scheme == "explicit"
    stack = {"origin": [0.07, 0.0, 0.0], "size": [0.02, 0.02, 0.004], "length": 0.0025,
             "elements": 1, "volume_fraction": 0.10, "area": 3.1416e-8}  # fmt: skip
    overrides = {"interaction.scheme": "implicit", "run.max_steps": 3, "stack": [stack],
                 "output.interval": 1e-4, "mapping.spacing": None}  # fmt: skip
    case = load_case("random_stack", overrides)
    assert build_bundle_model(case).stepper.contact_scheme == "implicit"
    implicit = run_bundle_case(case, tmp_path / "implicit")
    explicit = run_bundle_case(load_case("random_stack", overrides | {"interaction.scheme":
                                                                      "explicit"}),
                               tmp_path / "explicit")  # fmt: skip
    first = [item["contacts_per_segment"] for item in implicit.summary["contact_statistics"]]
    assert first == [item["contacts_per_segment"]
                     for item in explicit.summary["contact_statistics"]]  # fmt: skip
    assert _history(tmp_path / "implicit")["contact_pairs"][-1] > 0
