"""One case language: the 1D press rheometer reads a 3D flow case's tables, polygon
charges and STL molds come from a case file, relative paths start at the case file."""

from __future__ import annotations

import shutil
import tomllib
import warnings
from importlib import resources

import numpy as np
import pytest

from smcsim.io.schema import CaseError, CaseWarning, load_case, parse_case
from smcsim.simulation.flow import build_flow_model
from smcsim.simulation.rheometer import build_rheometer_setup, run_rheometer_case


def builtin(name: str) -> dict:
    return tomllib.loads(resources.files("smcsim.cases").joinpath(f"{name}.toml").read_text())


def as_rheometer(data: dict) -> dict:
    data = {**data, "solver": "rheometer"}
    data["mold"] = {**data["mold"], "kind": "flat_box"}
    return data


# -- the 1D model takes what it needs from a 3D description -----------------------------------


def test_a_3d_case_reads_as_a_1d_case_with_the_same_numbers():
    data = builtin("linear_compression_3d")
    data["sensors"] = {"positions": [[0.02, 0.025], [0.1, 0.025]]}
    with pytest.warns(CaseWarning, match=r"\[side_friction\], output.interval: settings of"):
        case = parse_case(as_rheometer(data))
    setup = build_rheometer_setup(case)
    mold, (stack,) = data["mold"], data["charge"]
    assert (setup.mold_length, setup.width) == (mold["length"], mold["width"])
    assert setup.mold_temperature == mold["temperature"]
    assert (setup.stack_length, setup.initial_gap) == (stack["size"][0], stack["size"][2])
    assert setup.initial_temperature == stack["temperature"]
    assert setup.cells == round(stack["size"][0] / data["grid"]["spacing"][0]) == 25
    assert setup.sensors == (0.02, 0.1)
    assert setup.final_gap == data["run"]["final_gap"]
    assert setup.eos.bulk_modulus == data["material"]["eos"]["bulk_modulus"]


def test_a_3d_case_runs_as_a_1d_case_to_its_final_gap(tmp_path):
    data = as_rheometer(builtin("linear_compression_3d"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CaseWarning)
        case = parse_case(data)
    (run,) = run_rheometer_case([("lc", case)], out=tmp_path / "run")
    assert run.error is None
    history = run.history
    gaps = history.array()[:, history.columns.index("gap_m")]
    assert float(np.min(gaps)) == pytest.approx(data["run"]["final_gap"], rel=1e-6)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"mold": {"kind": "flat_channel"}}, r"mold.kind = 'flat_channel'"),
        ({"material": {"compressible": False}}, r"material.compressible = False: the 1D press"),
        ({"charge": [{"origin": [0.01, 0, 0], "size": [0.05, 0.05, 0.005]}]},
         r"charge\[0\].origin = \(0.01, 0.0, 0.0\) m: the 1D model lays the charge at the "
         r"closed end"),
        ({"charge": [{"size": [0.05, 0.04, 0.005]}]},
         r"charge\[0\].size\[1\] = 0.04 m: the 1D model takes a charge over the whole mold "
         r"width \(expected mold.width = 0.05 m\)"),
        ({"charge": [{"size": [0.05, 0.05, 0.005]}, {"size": [0.05, 0.05, 0.005]}]},
         r"charge = '2 stacks': the 1D press rheometer takes one charge"),
        ({"grid": {"cells": 20, "spacing": [0.002, 0.05, 0.0005]}},
         r"give grid.cells or grid.spacing, not both"),
    ],
)  # fmt: skip
def test_a_3d_description_the_1d_model_cannot_take_is_refused(change, message):
    data = as_rheometer(builtin("linear_compression_3d"))
    for table, value in change.items():
        data[table] = {**data[table], **value} if isinstance(value, dict) else value
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CaseWarning)
        with pytest.raises(CaseError, match=message):
            parse_case(data)


# -- polygon charges ------------------------------------------------------------------------


def flat_case(charges: list[dict]) -> dict:
    return {
        "solver": "flow",
        "mold": {"kind": "flat_box", "length": 0.1, "width": 0.06, "gap": 0.005},
        "charge": charges,
        "material": {"viscosity": {"model": "newtonian", "viscosity": 1e5}},
        "grid": {"spacing": [0.005, 0.005, 0.001]},
        "run": {"final_gap": 0.003},
    }


def test_a_square_polygon_charge_is_the_box_charge():
    box = build_flow_model(parse_case(flat_case([{"origin": [0.02, 0.01, 0], "size":
                                                  [0.03, 0.02, 0.004]}])))  # fmt: skip
    square = [[0.02, 0.01], [0.05, 0.01], [0.05, 0.03], [0.02, 0.03]]
    polygon = build_flow_model(parse_case(flat_case([{"kind": "polygon", "vertices": square,
                                                      "thickness": 0.004}])))  # fmt: skip
    np.testing.assert_allclose(polygon.initial.smc_volume, box.initial.smc_volume, atol=1e-18)


def test_a_triangle_charge_holds_its_area_times_its_thickness():
    triangle = [[0.01, 0.01], [0.08, 0.015], [0.03, 0.05]]
    x, y = np.array(triangle).T
    area = 0.5 * abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))
    model = build_flow_model(parse_case(flat_case([{"kind": "polygon", "vertices": triangle,
                                                    "thickness": 0.004}])))  # fmt: skip
    assert model.initial.smc_volume.sum() == pytest.approx(area * 0.004, rel=1e-3)


def test_a_self_crossing_polygon_is_refused():
    bow_tie = [[0.01, 0.01], [0.05, 0.05], [0.05, 0.01], [0.01, 0.05]]
    with pytest.raises(CaseError, match=r"charge\.0"):
        parse_case(flat_case([{"kind": "polygon", "vertices": bow_tie}]))


# -- mold files -------------------------------------------------------------------------------


def test_the_stl_case_reads_its_part_relative_to_the_case_file(tmp_path, monkeypatch):
    folder = tmp_path / "project"
    (folder / "data").mkdir(parents=True)
    cases = resources.files("smcsim.cases")
    shutil.copy(str(cases.joinpath("stl_bracket.toml")), folder / "bracket.toml")
    shutil.copy(str(cases.joinpath("data/ribbed_bracket.stl")), folder / "data")
    monkeypatch.chdir(tmp_path)  # not the case file's folder
    case = load_case(folder / "bracket.toml")
    assert case.mold.path == folder / "data" / "ribbed_bracket.stl"
    builtin_case = load_case("stl_bracket")
    np.testing.assert_array_equal(case.mold.build().lower, builtin_case.mold.build().lower)


def test_a_missing_mold_file_names_mold_path(tmp_path):
    data = builtin("stl_bracket")
    data["mold"]["path"] = "nowhere/part.stl"
    with pytest.raises(CaseError, match=r"mold.path = 'nowhere/part.stl': file not found"):
        parse_case(data, case_dir=tmp_path)


# -- bundles driven by the flow of the same case ----------------------------------------------


def test_the_bundles_table_runs_as_the_same_bundles_given_as_a_bundle_case(tmp_path):
    """linear_compression_bundles ([bundles] in the flow case) equals the flow case without
    it run with a bundle case of the same stack and step control, row for row."""
    from smcsim.simulation.coupled import run_flow_with_bundles

    data = builtin("linear_compression_bundles")
    data["run"] = {"end_time": 0.3}
    own = run_flow_with_bundles(parse_case(data), out=tmp_path / "own")
    bundles = data.pop("bundles")
    bundle_case = parse_case({"solver": "bundles", "stack": bundles["stack"],
                              "run": bundles["run"]})  # fmt: skip
    given = run_flow_with_bundles(parse_case(data), bundle_case, tmp_path / "given")
    assert own.columns == given.columns
    np.testing.assert_array_equal(np.array(own.rows), np.array(given.rows))
    assert own.summary["bundles"]["bundle_count"] > 10


def test_a_bundles_table_without_bundles_is_refused():
    data = builtin("linear_compression_bundles")
    data["bundles"] = {"run": {"max_step": 0.01}}
    with pytest.raises(CaseError, match=r"bundles: give at least one \[\[bundles.line\]\]"):
        parse_case(data)


def test_an_orientation_variant_that_runs_as_jeffery_is_refused_in_the_library():
    from smcsim.simulation.orientation import run_orientation_case

    with pytest.raises(ValueError, match=r"'folgar_tucker' with Ci = 0.0 runs as Jeffery's"):
        run_orientation_case(load_case("jeffery_orbit"), ["folgar_tucker"])


# -- one bad input per shared table, in the 1D and the 3D case alike ---------------------------


@pytest.mark.parametrize("solver", ["rheometer", "flow"])
@pytest.mark.parametrize(
    ("table", "value", "message"),
    [
        ("mold", {"kind": "flat_box", "length": -0.2},
         r"mold.length = -0.2: Input should be greater than 0"),
        ("charge", [{"size": [0.05, 0.05, 0.0]}],
         r"charge.0.size.2 = 0.0: Input should be greater than 0"),
        ("material", {"density": 0.0}, r"material.density = 0.0: Input should be greater than 0"),
        ("friction", {"model": "hydrodynamic", "coefficient": -1.0},
         r"friction.coefficient = -1.0: Input should be greater than or equal to 0"),
        ("press", {"profile": [[0.005, -1e-3]]},
         r"press.profile.0.1 = -0.001: Input should be greater than or equal to 0"),
        ("sensors", {"positions": [[0.02]]}, r"sensors.positions.0"),
        ("run", {"final_gap": -1.0}, r"run.final_gap = -1.0: Input should be greater than 0"),
        ("output", {"checkpoint_interval": 0},
         r"output.checkpoint_interval = 0: Input should be greater than or equal to 1"),
    ],
)  # fmt: skip
def test_a_bad_value_in_a_shared_table_names_its_key(solver, table, value, message):
    data = builtin("linear_compression_3d")
    if solver == "rheometer":
        data = as_rheometer(data)
        data.pop("side_friction")
        data["output"] = {}
    data[table] = value
    with pytest.raises(CaseError, match=message):
        parse_case(data)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ({"volume_fraction": 1.5}, r"fibers.volume_fraction = 1.5: Input should be less than 1"),
        ({"aspect_ratio": 0.5}, r"fibers.aspect_ratio = 0.5: Input should be greater than 1"),
        ({"initial_orientation": "random"}, r"fibers.initial_orientation = 'random'"),
    ],
)
def test_a_bad_value_in_fibers_names_its_key(value, message):
    data = as_rheometer(builtin("linear_compression_3d"))
    data.pop("side_friction")
    data["output"] = {}
    data["fibers"] = value
    with pytest.raises(CaseError, match=message):
        parse_case(data)
