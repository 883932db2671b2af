"""Case files that are accepted today but cannot run as written are refused (or warned
about) when the case is loaded (:func:`smcsim.io.schema.parse_case`, which ``smcsim check``
and ``smcsim run`` call), with one line that names the field, the value and the reason.

Each test builds the smallest case dictionary that shows one problem; the messages follow
``name = value unit: what is wrong (expected ...)`` (smcsim.core.validate)."""

from __future__ import annotations

import os
import warnings

import pytest

from smcsim.io.schema import (
    BYTES_PER_CELL,
    LARGE_GRID_CELLS,
    CaseError,
    CaseWarning,
    load_case,
    parse_case,
)
from smcsim.orientation import MODELS
from smcsim.simulation import patch as patch_driver
from smcsim.simulation import rheometer as rheometer_driver

LINE = [{"angle": 0.0}]
"""One straight bundle: the smallest bundle case."""


def refusal(data: dict) -> str:
    """The message of the CaseError that ``data`` raises."""
    with pytest.raises(CaseError) as caught:
        parse_case(data)
    return str(caught.value)


def accepted(data: dict) -> list[str]:
    """Validate ``data`` (it must pass); the CaseWarning messages it gives."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parse_case(data)
    return [str(w.message) for w in caught if issubclass(w.category, CaseWarning)]


# -- 1. orientation models without their interaction parameter ------------------------------


@pytest.mark.parametrize("model", [name for name in MODELS.names() if name != "jeffery"])
def test_every_model_at_its_default_parameters_is_refused_as_jeffery(model):
    """The registry's defaults are the Jeffery limit (Ci = 0, ...), so a model named
    without parameters would run as Jeffery under its own label."""
    message = refusal({"orientation": {"model": model}})
    assert f"orientation.parameters = {{}}: model {model!r} with " in message
    assert "runs as Jeffery's model" in message
    assert "or the model 'jeffery'" in message


@pytest.mark.parametrize(
    ("orientation", "needed"),
    [
        ({"model": "folgar_tucker"}, "a nonzero Ci, e.g. parameters = { Ci = 0.01 }"),
        ({"model": "folgar_tucker", "parameters": {"Ci": 0.0}}, "a nonzero Ci"),
        ({"model": "iard", "parameters": {"Cm": 0.5}}, "a nonzero Ci"),  # Dr = Ci (...)
        ({"model": "pard", "parameters": {"Omega": 0.3}}, "a nonzero Ci"),
        ({"model": "rsc"}, "a nonzero Ci, e.g."),  # kappa = 1 is not an interaction term
        ({"model": "mrd"}, "a nonzero Ci, e.g."),
        ({"model": "maier_saupe"}, "a nonzero one of Ci, U0"),
        ({"model": "ard_rsc"}, "a nonzero one of b1, b2, b3, b4, b5"),
    ],
)
def test_model_without_interaction_parameter_names_the_parameter(orientation, needed):
    assert f"(expected {needed}" in refusal({"orientation": orientation})


@pytest.mark.parametrize(
    "orientation",
    [
        {"model": "jeffery"},
        {"model": "folgar_tucker", "parameters": {"Ci": 0.01}},
        {"model": "maier_saupe", "parameters": {"U0": 0.5}},
        {"model": "rsc", "parameters": {"kappa": 0.1}},  # Ci = 0: a slowed Jeffery, not Jeffery
        {"model": "ard_rsc", "parameters": {"b3": -0.1}},
    ],
)
def test_model_with_an_interaction_term_is_accepted(orientation):
    assert accepted({"orientation": orientation}) == []


def test_the_default_orientation_is_folgar_tucker_with_ci():
    """Without model and parameters: Folgar-Tucker, Ci = 0.01; parameters alone keep the
    default model; a model alone has no parameters set."""
    orientation = parse_case({}).orientation
    assert (orientation.model, orientation.parameters) == ("folgar_tucker", {"Ci": 0.01})
    alone = parse_case({"orientation": {"parameters": {"Ci": 0.02}}}).orientation
    assert (alone.model, alone.parameters) == ("folgar_tucker", {"Ci": 0.02})
    assert parse_case({"orientation": {"model": "jeffery"}}).orientation.parameters == {}
    assert "runs as Jeffery's model" in refusal({"orientation": {"parameters": {}}})


def test_rheometer_orientation_model_without_ci_is_refused():
    message = refusal({"solver": "rheometer", "orientation": {"model": "folgar_tucker"}})
    assert (
        "orientation.parameters = {}: model 'folgar_tucker' with Ci = 0.0 runs as Jeffery's"
        in message
    )
    orientation = {"model": "folgar_tucker", "parameters": {"Ci": 0.01}}
    assert accepted({"solver": "rheometer", "orientation": orientation}) == []
    assert accepted({"solver": "rheometer", "orientation": {"model": "none"}}) == []


def test_macro_comparison_with_a_model_that_has_no_parameters_is_refused():
    """The macro comparison runs orientation.evolve with the case's [orientation] model and
    parameters: a model other than Jeffery's without its interaction parameter would run
    as Jeffery there; with the parameter it is accepted."""
    message = refusal({"solver": "bundles", "line": LINE, "macro": {"enabled": True},
                       "orientation": {"model": "folgar_tucker"}})  # fmt: skip
    assert (
        "orientation.parameters = {}: model 'folgar_tucker' with Ci = 0.0 runs as Jeffery's model"
    ) in message
    assert "or the model 'jeffery')" in message
    orientation = {"model": "folgar_tucker", "parameters": {"Ci": 0.01}}
    for enabled in (True, False):
        assert accepted({"solver": "bundles", "line": LINE, "macro": {"enabled": enabled},
                         "orientation": orientation}) == []  # fmt: skip


def test_macro_comparison_without_an_orientation_model_is_refused():
    message = refusal({"solver": "bundles", "line": LINE, "macro": {"enabled": True},
                       "orientation": {"model": "none"}})  # fmt: skip
    assert (
        "orientation.model = 'none': the macro comparison needs an orientation model "
        "(expected a registered model, e.g. 'jeffery')"
    ) in message
    assert accepted({"solver": "bundles", "line": LINE, "macro": {"enabled": False},
                     "orientation": {"model": "none"}}) == []  # fmt: skip


# -- 2. squeeze flow whose plates meet before the end ----------------------------------------


def test_squeeze_flow_whose_plates_meet_before_end_time_is_refused():
    """h(t) = h0 - s t closes at t = h0 / s = 0.005 / 0.001 = 5 s."""
    flow = {"kind": "squeeze", "initial_gap": 0.005, "speed": 0.001}
    message = refusal({"solver": "bundles", "line": LINE, "flow": flow, "run": {"end_time": 6.0}})
    assert (
        "run.end_time = 6.0 s: the squeeze flow's plates meet at t = flow.initial_gap / "
        "flow.speed = 0.005 m / 0.001 m/s = 5 s (expected end_time < 5 s)"
    ) in message
    assert "run.end_time = 5.0 s" in refusal(
        {"solver": "bundles", "line": LINE, "flow": flow, "run": {"end_time": 5.0}}
    )
    assert accepted({"solver": "bundles", "line": LINE, "flow": flow,
                     "run": {"end_time": 4.9}}) == []  # fmt: skip


# -- 3. the macro comparison in a flow that is not homogeneous -------------------------------


@pytest.mark.parametrize(
    ("flow", "what"),
    [
        ({"kind": "grid", "path": "run/fields.pvd"}, "flow.kind = 'grid' is a flow field"),
        ({"kind": "squeeze", "slip": False}, "flow.kind = 'squeeze' is a no-slip squeeze flow"),
    ],
)
def test_macro_comparison_in_an_inhomogeneous_flow_is_refused(flow, what):
    message = refusal({"solver": "bundles", "line": LINE, "flow": flow,
                       "macro": {"enabled": True}})  # fmt: skip
    assert f"macro.enabled = True: the macro comparison needs a homogeneous flow, {what}" in message


# -- 4. 3D grids too large for the machine ---------------------------------------------------


def flow_case(spacing: float) -> dict:
    """A 0.1 x 0.1 x 0.005 m flat box at a cubic ``spacing`` (m)."""
    return {"solver": "flow", "run": {"final_gap": 0.004},
            "grid": {"spacing": [spacing, spacing, spacing]}}  # fmt: skip


def fake_memory(monkeypatch, total_bytes: int) -> None:
    real = os.sysconf
    sizes = {"SC_PHYS_PAGES": total_bytes // 4096, "SC_PAGE_SIZE": 4096}
    monkeypatch.setattr(os, "sysconf", lambda name: sizes.get(name) or real(name))


def test_grid_larger_than_memory_is_refused_with_cells_and_estimate(monkeypatch):
    """0.1 / 2.5e-4 = 400 cells along x and y, 0.005 / 2.5e-4 = 20 in z: 3.2e6 cells,
    at BYTES_PER_CELL = 11 kB about 35.2 GB, more than a machine of 16 GB."""
    fake_memory(monkeypatch, 16 * 10**9)
    message = refusal(flow_case(2.5e-4))
    assert BYTES_PER_CELL == 11_000
    assert (
        "grid.spacing = (0.00025, 0.00025, 0.00025) m: 3.2e+06 cells (400 x 400 x 20) need "
        "about 35.2 GB for the flow solver (11 kB per cell), more than this machine's memory, "
        "16 GB (expected a coarser spacing, at most 1.45e+06 cells)"
    ) in message


def test_grid_above_two_million_cells_warns(monkeypatch):
    fake_memory(monkeypatch, 10**12)
    (message,) = accepted(flow_case(2.5e-4))
    assert LARGE_GRID_CELLS == 2_000_000
    assert message.startswith("grid.spacing = (0.00025, 0.00025, 0.00025) m: 3.2e+06 cells")
    assert "more than 2e+06 cells" in message
    assert accepted(flow_case(1e-3)) == []  # 100 x 100 x 5 cells


# -- 5. press profiles -----------------------------------------------------------------------


def rheometer(profile, **run) -> dict:
    """The default rheometer case (charge 5 mm thick) with ``profile`` and ``run`` keys."""
    return {"solver": "rheometer", "press": {"profile": profile}, "run": run}


@pytest.mark.parametrize(
    ("profile", "text"),
    [
        ([[0.005, 1e-3], [0.003, 1e-3], [0.004, 1e-3]], "pair [2] has the gap 0.004 m after 0.003"),
        ([[0.005, 1e-3], [0.005, 2e-3]], "pair [1] has the gap 0.005 m after 0.005 m"),
    ],
)
def test_press_profile_with_repeated_or_reversed_gaps_is_refused(profile, text):
    """press.PressProfile refuses them when the run builds the press; the case must not
    pass ``smcsim check``."""
    message = refusal(rheometer(profile))
    assert f"press.profile = {profile}: {text}" in message
    assert "not strictly monotone (expected strictly decreasing gaps" in message


def test_press_profile_in_increasing_gap_order_warns():
    (message,) = accepted(rheometer([[0.002, 1e-3], [0.005, 1e-3]]))
    assert "press.profile = [(0.002, 0.001), (0.005, 0.001)]: the gaps increase" in message


def test_press_pair_below_the_final_gap_beyond_the_last_one_used_is_refused():
    """The run stops at 2 mm; the pair at 1.5 mm still sets the speed between 2 and 5 mm
    (interpolation), the one at 1 mm sets nothing."""
    profile = [[0.005, 1e-3], [0.0015, 1e-3], [0.001, 1e-3]]
    message = refusal(rheometer(profile, final_gap=0.002))
    assert (
        "press.profile[2] = (0.001, 0.001): the gap 0.001 m is never reached and sets no "
        "speed: it lies below run.final_gap = 0.002 m, where the run stops, beyond "
        "press.profile[1] (gap 0.0015 m)"
    ) in message
    assert accepted(rheometer(profile[:2], final_gap=0.002)) == []


def test_press_pair_above_the_charge_beyond_the_last_one_used_is_refused():
    message = refusal(rheometer([[0.02, 1e-3], [0.01, 1e-3], [0.004, 1e-3]]))
    assert (
        "press.profile[0] = (0.02, 0.001): the gap 0.02 m is never reached and sets no speed: "
        "it lies above charge[0].size[2] = 0.005 m, where the press starts"
    ) in message


def test_press_profile_with_every_pair_outside_the_run_warns():
    (message,) = accepted(rheometer([[0.003, 1e-3], [0.001, 1e-3]], final_gap=0.004))
    assert "no pair lies in the gaps the run reaches, [0.004, 0.005] m" in message


def test_ribbed_plate_final_gap_below_its_thickness_is_refused():
    message = refusal({"solver": "flow", "mold": {"kind": "ribbed_plate", "thickness": 0.003},
                       "run": {"final_gap": 0.002}})  # fmt: skip
    assert (
        "run.final_gap = 0.002 m: below mold.thickness = 0.003 m, where the ribbed_plate mold "
        "is closed (expected >= 0.003 m)"
    ) in message


def test_press_pair_below_a_ribbed_plates_thickness_is_refused():
    profile = [[0.005, 1e-3], [0.002, 1e-3], [0.001, 1e-3]]
    message = refusal({"solver": "flow", "mold": {"kind": "ribbed_plate", "thickness": 0.003},
                       "press": {"profile": profile}, "run": {"end_time": 1.0}})  # fmt: skip
    assert "press.profile[2] = (0.001, 0.001): the gap 0.001 m is never reached" in message
    assert "below mold.thickness = 0.003 m, where the run stops" in message


# -- 6. bundles longer than their stack, patch temperatures outside the data -----------------


def test_bundle_longer_than_the_stack_with_cut_false_is_refused():
    """Planar isotropic directions lie in the xy plane: the longest whole bundle in a
    0.05 x 0.05 x 0.005 m stack is the in-plane diagonal 0.05 sqrt(2) = 0.0707107 m, below
    the box diagonal 0.0708872 m; generation would place bundles without end."""
    stack = {"length": 0.0708, "cut": False, "size": [0.05, 0.05, 0.005]}
    message = refusal({"solver": "bundles", "stack": [stack]})
    assert (
        "stack[0].length = 0.0708 m: longer than the longest straight bundle that fits in the "
        "stack, 0.0707107 m (size (0.05, 0.05, 0.005) m, planar_isotropic directions): with "
        "cut = false no bundle can be placed (expected length <= 0.0707107 m, or cut = true)"
    ) in message
    isotropic = stack | {"initial_orientation": "isotropic"}
    assert accepted({"solver": "bundles", "stack": [isotropic]}) == []


def test_bundle_longer_than_the_stack_with_cut_warns_that_every_bundle_is_cut():
    stack = {"length": 0.06, "initial_orientation": "unidirectional", "size": [0.05, 0.05, 0.005]}
    (message,) = accepted({"solver": "bundles", "stack": [stack]})
    assert message.startswith("stack[0].length = 0.06 m: longer than the longest straight "
                              "bundle that fits in the stack, 0.05 m")  # fmt: skip
    assert "every bundle is cut at the stack's faces" in message


@pytest.mark.parametrize("temperature", [283.15, 373.15])
def test_patch_temperature_outside_the_material_data_is_refused(temperature):
    message = refusal({"solver": "patch", "temperature": temperature})
    assert (
        f"temperature = {temperature!r}: outside the material data, which is given at 20 C "
        "and 80 C and interpolated between them (expected in [293.15, 353.15] K)"
    ) in message
    assert accepted({"solver": "patch", "temperature": 353.15}) == []


def test_patch_swept_temperature_outside_the_material_data_is_refused():
    case = load_case("patch_single_element", {"sweep": {"temperature": [300.0, 400.0]}})
    with pytest.raises(CaseError, match=r"sweep run temperature=400:\n  temperature = 400.0"):
        case.runs()


# -- 7. checkpoint_interval and max_steps of the rheometer and the patch ---------------------


def test_rheometer_checkpoint_interval_comes_from_the_case(tmp_path):
    assert rheometer_driver.CHECKPOINT_INTERVAL == 100
    assert load_case("press_rheometer_50").output.checkpoint_interval == 100
    changes = {"grid.cells": 10, "run.time_step": 0.02, "run.end_time": 0.14,
               "output.checkpoint_interval": 3}  # fmt: skip
    simulation, _ = rheometer_driver.rheometer_simulation(
        load_case("press_rheometer_50", changes), tmp_path, plots=False
    )
    assert simulation.checkpoint_interval == 3
    assert len(simulation.run().rows) == 8  # t = 0 and 7 steps
    names = sorted(p.name for p in (tmp_path / "checkpoints").glob("checkpoint_*.h5"))
    assert names == ["checkpoint_000003.h5", "checkpoint_000006.h5"]
    assert "output.checkpoint_interval = 0: Input should be greater than or equal to 1" in (
        refusal({"solver": "rheometer", "output": {"checkpoint_interval": 0}})
    )


def test_patch_checkpoint_interval_and_max_steps_come_from_the_case(tmp_path):
    assert patch_driver.CHECKPOINT_INTERVAL == 50
    assert parse_case({"solver": "patch"}).run.max_steps is None
    changes = {"sweep": {}, "run.steps": 20, "output.checkpoint_interval": 2, "run.max_steps": 5}
    simulation = patch_driver.patch_simulation(load_case("patch_single_element", changes), tmp_path)
    assert (simulation.checkpoint_interval, simulation.max_steps) == (2, 5)
    result = simulation.run()
    assert len(result.rows) == 6  # t = 0 and 5 steps of 20
    names = sorted(p.name for p in (tmp_path / "checkpoints").glob("checkpoint_*.h5"))
    assert names == ["checkpoint_000002.h5", "checkpoint_000004.h5"]


# -- messages of checks over a whole table ---------------------------------------------------


def test_top_level_check_prints_its_message_without_the_case():
    message = refusal({"solver": "bundles", "name": "nothing"})
    assert message == (
        "invalid case <dict>:\n  give at least one [[line]] bundle or one [[stack]] of bundles"
    )


def test_table_check_prints_the_table_name_without_its_contents():
    message = refusal({"solver": "patch", "mesh": {"kind": "file", "element_size": 0.004}})
    assert message == (
        "invalid case <dict>:\n  mesh: path: a mesh of kind 'file' needs the path of a mesh file"
    )


def test_dict_valued_key_still_shows_its_value():
    message = refusal({"orientation": {"model": "jeffery", "parameters": {"Ci": 0.1}}})
    assert "orientation.parameters = {'Ci': 0.1}: orientation model 'jeffery' got" in message


# -- keys that moved name their new place ----------------------------------------------------

LINE_CASE = {"solver": "bundles", "line": LINE}
"""The smallest bundle case, to which a test adds one old key."""


@pytest.mark.parametrize(
    ("data", "line"),
    [
        ({"solver": "flow", "run": {"final_gap": 0.004, "output_interval": 1.0}},
         "run.output_interval = 1.0: moved to output.interval"),
        (LINE_CASE | {"run": {"output_interval": 0.5}},
         "run.output_interval = 0.5: moved to output.interval"),
        ({"solver": "rheometer", "run": {"checkpoint_interval": 5}},
         "run.checkpoint_interval = 5: moved to output.checkpoint_interval"),
        ({"solver": "orientation", "run": {"outputs": 11}},
         "run.outputs = 11: moved to output.count"),
        ({"solver": "patch", "run": {"outputs": 3}}, "run.outputs = 3: moved to output.count"),
        ({"solver": "rheometer", "charge": {"length": 0.4, "thickness": 0.005}},
         "charge = {'length': 0.4, 'thickness': 0.005}: moved to [[charge]] (an array of "
         "tables) with origin = [0, 0, 0], size = [length, width, thickness]"),
        ({"solver": "rheometer", "sensors": [0.1, 0.3]},
         "sensors = [0.1, 0.3]: moved to [sensors] positions = [[x, y], ...]"),
        ({"solver": "rheometer", "run": {"cells": 30}}, "run.cells = 30: moved to grid.cells"),
        ({"solver": "rheometer", "fibers": {"orientation_model": "jeffery"}},
         "fibers.orientation_model = 'jeffery': moved to orientation.model"),
        ({"solver": "rheometer", "fibers": {"closure": "hybrid"}},
         "fibers.closure = 'hybrid': moved to orientation.closure"),
        ({"solver": "rheometer", "fibers": {"parameters": {"Ci": 0.01}}},
         "fibers.parameters = {'Ci': 0.01}: moved to orientation.parameters"),
        ({"solver": "flow", "run": {"final_gap": 0.004}, "sensors": [[0.01, 0.02]]},
         "sensors = [[0.01, 0.02]]: moved to [sensors] positions = [[x, y], ...]"),
        (LINE_CASE | {"macro": {"enabled": True, "model": "jeffery"}},
         "macro.model = 'jeffery': moved to orientation.model"),
        (LINE_CASE | {"macro": {"closure": "ibof"}},
         "macro.closure = 'ibof': moved to orientation.closure"),
        (LINE_CASE | {"macro": {"aspect_ratio": 50.0}},
         "macro.aspect_ratio = 50.0: moved to fibers.aspect_ratio"),
        (LINE_CASE | {"macro": {"equivalent": "zhang"}},
         "macro.equivalent = 'zhang': moved to fibers.equivalent_aspect_ratio"),
    ],
)  # fmt: skip
def test_old_keys_name_the_new_key(data, line):
    """A key of the case language before the shared tables is refused with one line that
    names its new place (``table.old = value: moved to new.key``)."""
    assert f"  {line}" in refusal(data).splitlines()


@pytest.mark.parametrize("solver", ["orientation", "bundles"])
def test_old_shear_flow_kind_names_the_new_name(solver):
    data = {"solver": solver, "flow": {"kind": "shear"}} | (
        {"line": LINE} if solver == "bundles" else {}
    )
    assert "  flow.kind = 'shear': renamed: write 'simple_shear'" in refusal(data).splitlines()
    assert parse_case({**data, "flow": {"kind": "simple_shear"}}).flow.kind == "simple_shear"


# -- the 1D press rheometer takes one charge at the closed end over the mold width ------------


def one_charge(**changes) -> dict:
    """The default rheometer charge (0.4 x 0.45 x 0.005 m at the origin) with ``changes``."""
    return {"origin": [0.0, 0.0, 0.0], "size": [0.4, 0.45, 0.005]} | changes


@pytest.mark.parametrize(
    ("data", "text"),
    [
        ({"charge": [one_charge(origin=[0.1, 0.0, 0.0])]},
         "charge[0].origin = (0.1, 0.0, 0.0) m: the 1D model lays the charge at the closed end "
         "x = 0 on the lower mold (expected [0.0, 0.0, 0.0])"),
        ({"charge": [one_charge(origin=[0.0, 0.0, 0.001])]},
         "charge[0].origin = (0.0, 0.0, 0.001) m: the 1D model lays the charge at the closed end"),
        ({"charge": [one_charge(size=[0.4, 0.3, 0.005])]},
         "charge[0].size[1] = 0.3 m: the 1D model takes a charge over the whole mold width "
         "(expected mold.width = 0.45 m)"),
        ({"charge": [one_charge(), one_charge()]},
         "charge = '2 stacks': the 1D press rheometer takes one charge "
         "(expected one [[charge]])"),
        ({"material": {"compressible": False}},
         "material.compressible = False: the 1D press rheometer is compressible (its pressure "
         "follows the equation of state) (expected true)"),
        ({"charge": [one_charge(size=[0.9, 0.45, 0.005])]},
         "charge[0].size[0] = 0.9 m: the charge is longer than mold.length = 0.8 m "
         "(expected <= 0.8 m)"),
        ({"charge": [one_charge(draped=True)]},
         "charge[0].draped = True: the 1D mold is flat (expected false)"),
        ({"mold": {"gap": 0.004}},
         "mold.gap = 0.004 m: the charge is thicker than the gap "
         "(expected >= charge[0].size[2] = 0.005 m)"),
        ({"run": {"final_gap": 0.006}},
         "run.final_gap = 0.006 m: not below the charge thickness "
         "(expected < charge[0].size[2] = 0.005 m)"),
        ({"sensors": {"positions": [[0.3, 0.2], [0.3, 0.5]]}},
         "sensors.positions[1] = (0.3, 0.5) m: outside the mold "
         "(expected x in [0, 0.8], y in [0, 0.45])"),
        ({"grid": {"spacing": [0.3, 0.45, 0.001]}},
         "grid.spacing = (0.3, 0.45, 0.001) m: fewer than 2 cells over the charge "
         "(expected spacing[0] <= 0.2 m)"),
    ],
)  # fmt: skip
def test_rheometer_refuses_what_the_1d_model_cannot_run(data, text):
    """The 1D model (thesis 4.2) lays one compressible charge at the closed end x = 0 over
    the whole mold width; the field that breaks this is named."""
    assert text in refusal({"solver": "rheometer"} | data)


def test_rheometer_reads_the_shared_tables():
    """The one charge, the sensors' x and the grid as the 1D model takes them; ``spacing``
    gives cells = round(charge length / dx)."""
    case = parse_case({"solver": "rheometer", "charge": [one_charge(size=[0.3, 0.45, 0.004])],
                       "sensors": {"positions": [[0.1, 0.225], [0.5, 0.0]]},
                       "grid": {"spacing": [0.007, 0.45, 0.001]}})  # fmt: skip
    assert (case.stack_length, case.initial_gap) == (0.3, 0.004)
    assert case.sensor_positions == (0.1, 0.5)
    assert case.cells == 43  # 0.3 / 0.007 = 42.9
    assert parse_case({"solver": "rheometer", "grid": {"cells": 12}}).cells == 12
    assert parse_case({"solver": "rheometer"}).cells == 50
    assert "give grid.cells or grid.spacing, not both" in refusal(
        {"solver": "rheometer", "grid": {"cells": 12, "spacing": [0.01, 0.45, 0.001]}}
    )
