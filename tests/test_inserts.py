"""Mold inserts in the 3D flow: a box resting on the lower mold raises the cavity's floor
in its footprint (:func:`smcsim.geometry.fractions.column_bounds`), the flow solver meets
its sides as fixed stair-face walls, and a case file gives it as ``[[insert]]``.

The small case: a 60 x 40 mm flat box closed from 6 mm to 3 mm, cells 5 x 5 x 1 mm
(12 x 8 x 6), a 15 x 20 x 6 mm stack at x = 10 .. 25 mm and a 10 x 20 x 2 mm insert at
x = 30 .. 40 mm, y = 10 .. 30 mm (its footprint holds the centres of the cells i = 6, 7,
j = 2 .. 5)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from smcsim.geometry import (
    CartesianGrid,
    Insert,
    Stack,
    cell_open_fractions,
    check_charges,
    column_bounds,
    flat_box,
    from_arrays,
    stack_fractions,
)
from smcsim.geometry.shapes import Rib, ribbed_plate
from smcsim.io.schema import load_case, parse_case
from smcsim.simulation.flow import build_flow_model, run_flow_case

ROOM = 298.15
TOP = 0.002
"""Height (m) of the insert's top above the flat lower mold."""

CASE = {
    "name": "insert_box",
    "solver": "flow",
    "mold": {"kind": "flat_box", "length": 0.06, "width": 0.04, "gap": 0.006},
    "charge": [{"origin": [0.01, 0.01, 0.0], "size": [0.015, 0.02, 0.006]}],
    "insert": [{"origin": [0.03, 0.01, 0.0], "size": [0.01, 0.02, TOP]}],
    "material": {"viscosity": {"model": "newtonian", "viscosity": 1.0e5}, "compressible": False},
    "friction": {"model": "hydrodynamic", "coefficient": 3.0e6},
    "press": {"profile": [[0.006, 1.0e-3]]},
    "grid": {"spacing": [0.005, 0.005, 0.001]},
    "run": {"final_gap": 0.003},
    "output": {"interval": 100.0},
}


def case_with(**tables):
    """The small case with some top-level tables replaced."""
    data = copy.deepcopy(CASE)
    data.update(copy.deepcopy(tables))
    return parse_case(data)


def plate():
    """The 60 x 40 x 6 mm flat box and its 12 x 8 x 6 grid."""
    mold = flat_box(0.06, 0.04, 0.006)
    return mold, CartesianGrid.covering(mold, (0.005, 0.005, 0.001))


# --- column bounds --------------------------------------------------------------------------


def test_column_bounds_rise_onto_the_insert_inside_its_footprint_only():
    """An insert at x = 31 .. 44 mm, y = 10 .. 30 mm (not on the cell faces), 2 mm high:
    the cell bounds are raised at the centres x = 32.5, 37.5, 42.5 mm, y = 12.5 .. 27.5 mm,
    the x face bounds at x = 35, 40 mm (not 30, 45 mm), the y face bounds at y = 10 .. 30 mm
    (closed footprint: its edges are in); the upper bound stays; outside nothing moves.
    Closed to a 1.5 mm gap the insert reaches the upper mold: those columns have no gap."""
    mold, grid = plate()
    insert = Insert(origin=(0.031, 0.01, 0.0), size=(0.013, 0.02, TOP))
    expected_cells = np.zeros((12, 8), bool)
    expected_cells[6:9, 2:6] = True
    expected = {
        "cells": expected_cells,
        "x_faces": np.zeros((13, 8), bool),
        "y_faces": np.zeros((12, 9), bool),
    }
    expected["x_faces"][7:9, 2:6] = True
    expected["y_faces"][6:9, 2:7] = True
    for where, raised in expected.items():
        lower, upper = column_bounds(mold, grid, 0.001, where=where, inserts=[insert])
        plain_lower, plain_upper = column_bounds(mold, grid, 0.001, where=where)
        np.testing.assert_array_equal(lower, np.where(raised, TOP, plain_lower), err_msg=where)
        np.testing.assert_array_equal(upper, plain_upper, err_msg=where)
    lower, upper = column_bounds(mold, grid, 0.0045, inserts=[insert])
    np.testing.assert_allclose((upper - lower)[expected_cells], 0.0, atol=1e-15)
    np.testing.assert_allclose((upper - lower)[~expected_cells], 0.0015, rtol=1e-12)


def test_cell_bounds_agree_with_the_open_fractions():
    """The insert on the cell faces: the cells below its top are closed exactly in the
    columns whose bounds are raised, and the open volume of the raised bounds is the open
    fraction volume (cavity less the insert)."""
    mold, grid = plate()
    insert = Insert(origin=(0.03, 0.01, 0.0), size=(0.01, 0.02, TOP))
    lower, upper = column_bounds(mold, grid, 0.0, inserts=[insert])
    fractions = cell_open_fractions(mold, grid, inserts=[insert])
    raised = lower > 0.0
    assert raised.sum() == 8
    np.testing.assert_array_equal(fractions[..., :2] == 0.0, np.repeat(raised[..., None], 2, -1))
    volume = (upper - lower).sum() * grid.spacing[0] * grid.spacing[1]
    assert volume == pytest.approx(fractions.sum() * grid.cell_volume, rel=1e-12)


def test_draped_stack_next_to_an_insert_lies_on_the_cavity_the_solver_sees():
    """A 3 mm draped stack at x = 20 .. 31.25 mm touching an insert at x = 31.25 .. 41.25
    mm: the cells i = 6 (centre 32.5 mm, in the insert's footprint) get the stack's share
    of x = 30 .. 31.25 mm (one of four sub-columns) on the insert's top, from z = 2 mm, so
    none below it, as the solver's cavity there starts at the insert's top; the stack
    holds its volume."""
    mold, grid = plate()
    insert = Insert(origin=(0.03125, 0.01, 0.0), size=(0.01, 0.02, TOP))
    stack = Stack(
        origin=(0.02, 0.01, 0.0), size=(0.01125, 0.02, 0.003), temperature=ROOM, draped=True
    )
    check_charges(mold, [stack], [insert])
    filled = stack_fractions(mold, grid, [stack], inserts=[insert])[0]
    assert filled.sum() * grid.cell_volume == pytest.approx(0.01125 * 0.02 * 0.003, rel=1e-12)
    np.testing.assert_array_equal(filled[6, :, :2], 0.0)
    np.testing.assert_allclose(filled[6, 2:6, 2:5], 0.25, rtol=1e-12)
    without = stack_fractions(mold, grid, [stack])[0]  # on the lower mold, below the top
    np.testing.assert_allclose(without[6, 2:6, :3], 0.25, rtol=1e-12)


# --- the same cavity as a raised lower mold -----------------------------------------------


def raised_mold(grid: CartesianGrid, insert: Insert):
    """The flat box with its lower surface raised to the insert's top at the cell centres
    in the footprint: a raster on the cell centres and the cell faces (lower surface 0 on
    the faces), so the surface is flat up to the faces next to the raised cells."""
    axes = [np.union1d(grid.cell_centers(axis), grid.face_coordinates(axis)) for axis in range(2)]
    x, y = np.meshgrid(*axes, indexing="ij")
    centre = np.zeros(x.shape, bool)
    centre[1::2, 1::2] = True
    lower = np.where(centre & insert.contains(x, y), insert.top_corner[2], 0.0)
    return from_arrays(*axes, lower, np.full(x.shape, 0.006), name="raised")


def test_insert_is_the_same_cavity_as_a_raised_lower_mold(monkeypatch):
    """The stack touches the insert's side (x = 30 mm). Built with the insert, and built
    without it on a mold whose lower surface is raised on the same columns, the model has
    the same cell bounds (at stroke 0 and 2 mm), the same initial SMC and the same force
    in the first solve; without either the force differs (the insert's wall matters)."""
    data = copy.deepcopy(CASE)
    data["charge"][0]["origin"] = [0.015, 0.01, 0.0]
    with_insert = build_flow_model(parse_case(data))
    grid = with_insert.grid
    raised = raised_mold(grid, with_insert.case.insert[0].build())
    data["insert"] = []
    plain_case = parse_case(data)
    plain = build_flow_model(plain_case)
    monkeypatch.setattr(type(plain_case.mold), "build", lambda self: raised)
    on_raised = build_flow_model(plain_case)
    assert on_raised.grid == grid
    for stroke in (0.0, 0.002):
        for got, want in zip(
            with_insert.solver.bounds(stroke), on_raised.solver.bounds(stroke), strict=True
        ):
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-15)
    assert np.any(with_insert.solver.bounds(0.0)[0] != plain.solver.bounds(0.0)[0])
    np.testing.assert_allclose(
        with_insert.initial.smc_volume, on_raised.initial.smc_volume, rtol=0.0, atol=1e-18
    )
    forces = [
        model.solver.solve(model.initial, 1.0e-3, 0.01).force
        for model in (with_insert, on_raised, plain)
    ]
    assert forces[0] > 0.0
    assert forces[0] == pytest.approx(forces[1], rel=1e-7)
    assert abs(forces[2] / forces[0] - 1.0) > 1e-4


# --- a run ----------------------------------------------------------------------------------


def test_incompressible_run_with_an_insert_conserves_the_volume(tmp_path):
    """The stack against the insert, closed by 20 steps of the run: the SMC volume stays
    the stack's 1.8 x 10^-6 m^3 to 1e-9 in every row."""
    data = copy.deepcopy(CASE)
    data["charge"][0]["origin"] = [0.015, 0.01, 0.0]
    data["run"] = {"final_gap": 0.003, "max_steps": 20}
    case = parse_case(data)
    result = run_flow_case(case, tmp_path)
    volume = result.column("smc_volume_m3")
    assert len(volume) >= 20
    assert np.abs(volume / (0.015 * 0.02 * 0.006) - 1.0).max() < 1e-9
    assert abs(result.summary["smc_volume_change"]) < 1e-9
    assert result.column("gap_m")[-1] < 0.006
    assert result.summary["max_force_N"] > 0.0


def test_smc_flows_over_the_insert():
    """Stepping the solver directly: after a few steps the stack against the insert puts
    SMC into the open cells above it, none below its top, and the volume is conserved."""
    data = copy.deepcopy(CASE)
    data["charge"][0]["origin"] = [0.015, 0.01, 0.0]
    model = build_flow_model(parse_case(data))
    solver, state = model.solver, model.initial
    start = state.smc_volume.sum()
    for _ in range(12):
        solution = solver.solve(state, 1.0e-3, 0.05)
        dt = min(solver.stable_step(solution, 1.0e-3, 0.25), 0.05)
        state = solver.advance(state, solution, dt, 1.0e-3)
    assert state.smc_volume.sum() == pytest.approx(start, rel=1e-9)
    assert state.smc_volume[6:8, 2:6, :2].sum() == 0.0
    assert state.smc_volume[6:8, 2:6, 2:].sum() > 0.0


# --- refusals -------------------------------------------------------------------------------


def test_floating_insert_is_refused():
    """Above the flat lower mold by 1 mm, and at the plate level over a rib groove of the
    ribbed plate (its bottom lies above the groove's floor)."""
    mold, _ = plate()
    floating = Insert(origin=(0.03, 0.01, 0.001), size=(0.01, 0.02, TOP))
    with pytest.raises(
        ValueError,
        match=r"inserts\[0\]\.origin\[2\] = 0\.001 m: the insert floats: its bottom lies "
        r"above the lower mold .* \(expected <= 0 m\)",
    ):
        check_charges(mold, [], [floating])
    rib = Rib(position=0.03, direction="y", width=0.004, height=0.002)
    ribbed = ribbed_plate(0.06, 0.04, 0.003, [rib], resolution=0.001)
    over = Insert(origin=(0.025, 0.01, 0.0), size=(0.01, 0.02, 0.001))
    with pytest.raises(
        ValueError, match=r"inserts\[0\]\.origin\[2\] = 0\.0 m: the insert floats.*-0\.002 m"
    ):
        check_charges(ribbed, [], [over])
    filling = Insert(origin=(0.025, 0.01, -0.002), size=(0.01, 0.02, 0.003))
    check_charges(ribbed, [], [filling])  # down to the groove's floor: it rests


def test_insert_reaching_the_upper_mold_is_refused():
    """As high as the 6 mm gap at stroke 0; 3.5 mm high with the final gap 3 mm (stroke
    3 mm) in a case."""
    mold, _ = plate()
    tall = Insert(origin=(0.03, 0.01, 0.0), size=(0.01, 0.02, 0.006))
    with pytest.raises(
        ValueError,
        match=r"inserts\[0\]\.size\[2\] = 0\.006 m: the insert's top z = 0\.006 m reaches the "
        r"upper mold .* at stroke 0 m \(expected < 0\.006 m\)",
    ):
        check_charges(mold, [], [tall])
    case = case_with(insert=[{"origin": [0.03, 0.01, 0.0], "size": [0.01, 0.02, 0.0035]}])
    with pytest.raises(
        ValueError,
        match=r"inserts\[0\]\.size\[2\] = 0\.0035 m: .* reaches the upper mold .* at the final "
        r"gap \(stroke 0\.003 m\) \(expected < 0\.003 m\)",
    ):
        build_flow_model(case)


def test_overlapping_inserts_and_stacks_are_refused():
    """Two inserts sharing x = 35 .. 40 mm, and the stack reaching into the insert; an
    insert touching the stack is fine."""
    two = [
        {"origin": [0.03, 0.01, 0.0], "size": [0.01, 0.02, TOP]},
        {"origin": [0.035, 0.01, 0.0], "size": [0.01, 0.02, TOP]},
    ]
    with pytest.raises(
        ValueError, match=r"inserts\[1\]\.origin = .*: puts inserts\[1\] into inserts\[0\]"
    ):
        build_flow_model(case_with(insert=two))
    into = [{"origin": [0.02, 0.01, 0.0], "size": [0.01, 0.02, TOP]}]
    with pytest.raises(
        ValueError, match=r"inserts\[0\]\.origin = .*: puts inserts\[0\] into stacks\[0\]"
    ):
        build_flow_model(case_with(insert=into))
    mold, _ = plate()
    stack = Stack(origin=(0.01, 0.01, 0.0), size=(0.02, 0.02, 0.006), temperature=ROOM)
    check_charges(mold, [stack], [Insert(origin=(0.03, 0.01, 0.0), size=(0.01, 0.02, TOP))])


# --- the case file --------------------------------------------------------------------------


CASE_FILE = """
name = "insert_file"
solver = "flow"

[mold]
kind = "flat_box"
length = 0.06
width = 0.04
gap = 0.006

[[charge]]
origin = [0.015, 0.01, 0.0]
size = [0.015, 0.02, 0.006]

[[insert]]
origin = [0.03, 0.01, 0.0]
size = [0.01, 0.02, 0.002]

[[insert]]
origin = [0.045, 0.015, 0.0]
size = [0.01, 0.01, 0.001]

[material]
viscosity = { model = "newtonian", viscosity = 1.0e5 }

[press]
profile = [[0.006, 1.0e-3]]

[grid]
spacing = [0.005, 0.005, 0.001]

[run]
final_gap = 0.003
max_steps = 4
"""


def test_case_file_with_inserts_loads_and_runs(tmp_path):
    """Two ``[[insert]]`` tables become two inserts, the run stops after ``max_steps``
    and the summary and the stored case keep the inserts."""
    path = tmp_path / "inserts.toml"
    path.write_text(CASE_FILE, encoding="utf-8")
    case = load_case(path)
    assert [insert.build() for insert in case.insert] == [
        Insert(origin=(0.03, 0.01, 0.0), size=(0.01, 0.02, 0.002)),
        Insert(origin=(0.045, 0.015, 0.0), size=(0.01, 0.01, 0.001)),
    ]
    result = run_flow_case(case, tmp_path / "out")
    assert 4 <= len(result.rows) <= 5
    assert np.all(np.isfinite(result.column("force_N")))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["final_gap_m"] < 0.006
    z_lower, _ = build_flow_model(case).solver.bounds(0.0)
    assert z_lower[9, 3:5].tolist() == [0.001, 0.001]
