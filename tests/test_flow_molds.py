"""The curved molds from case file to results folder: ``ribbed_plate`` (three ribs of
different width and draft filled from a central stack)."""

from __future__ import annotations

import math

import meshio
import numpy as np
import pytest

from smcsim.flow.layout import Layout
from smcsim.io.schema import load_case
from smcsim.simulation.flow import build_flow_model, run_flow_case

MASS_TOLERANCE = 5e-3
"""Issue requirement: the SMC mass is conserved within 0.5 % in every built-in case."""
RIBBED_STACK = 0.04 * 0.04 * 0.009


def final_state(model, result, out):
    """SMC volume (m^3) and mass (kg) per cell (nx, ny, nz) and the layout at the end of a
    run, from the last VTU file (written on the open cells of that layout)."""
    grid = model.grid
    stroke = model.initial_gap - result.summary["final_gap_m"]
    z_lower, z_upper = model.solver.bounds(stroke)
    layout = Layout.build(
        grid.spacing, grid.face_coordinates(2), z_lower, z_upper, np.zeros(grid.shape, bool)
    )
    mesh = meshio.read(sorted((out / "fields").glob("*.vtu"))[-1])
    assert len(mesh.cells[0].data) == layout.is_open.sum()
    fill = np.zeros(grid.shape)
    density = np.zeros(grid.shape)
    fill[layout.is_open] = mesh.cell_data["fill"][0]
    density[layout.is_open] = mesh.cell_data["density_kg_m3"][0]
    volume = fill * layout.volume
    return volume, volume * density, layout


def check_conservation(case, result, volume, mass, stack_volume):
    """Mass within 0.5 % over the whole history and in the last VTU file; incompressible:
    the SMC volume equals the stacks' volume; nothing leaves the closed mold."""
    density = case.material.density
    history = result.column("smc_mass_kg")
    assert np.abs(history / (density * stack_volume) - 1).max() < MASS_TOLERANCE
    assert mass.sum() == pytest.approx(density * stack_volume, rel=MASS_TOLERANCE)
    assert volume.sum() == pytest.approx(stack_volume, rel=MASS_TOLERANCE)
    assert result.summary["outflow_volume_m3"] == pytest.approx(0.0, abs=1e-15)


# --------------------------------------------------------------------------------------
# ribbed plate


def rib_cells(model, layout, rib):
    """Open cells below the plate (z < 0) in the groove columns of ``rib``."""
    x = model.grid.cell_centers(0)
    z = model.grid.cell_centers(2)
    z_lower, _ = model.solver.bounds(0.0)
    columns = (np.abs(x - rib.position) < rib.width)[:, None] & (z_lower < -1e-9)
    return columns[..., None] & (z < 0.0) & layout.is_open


@pytest.mark.parametrize(
    ("spacing", "columns"), [(None, (2, 2, 4)), ((2e-3, 4e-3, 1e-3), (1, 1, 2))]
)
def test_ribbed_plate_grooves_on_the_grid(spacing, columns):
    """The solver sees the cavity at the cell centres: each groove becomes ``columns``
    full-depth columns with vertical flanks (2, 2 and 4 mm wide: the draft lies within a
    cell), so the groove sections are 16, 12 and 28 mm^2 against 17.8, 11.4 and 28 mm^2 of
    the drafted trapezoids; the stack holds exactly its 40 x 40 x 9 mm^3."""
    case = load_case("ribbed_plate")
    if spacing is not None:
        case = load_case("ribbed_plate", {"grid.spacing": list(spacing)})
    model = build_flow_model(case)
    x = model.grid.cell_centers(0)
    z_lower = model.solver.bounds(0.0)[0][:, 0]
    assert np.allclose(model.solver.bounds(0.0)[0], z_lower[:, None])  # ribs run along y
    for rib, count in zip(case.mold.ribs, columns, strict=True):
        near = np.abs(x - rib.position) < rib.width
        groove = near & (z_lower < -1e-9)
        assert groove.sum() == count
        np.testing.assert_allclose(z_lower[groove], -rib.height, rtol=1e-9)
        bottom = rib.width - 2 * rib.height * math.tan(math.radians(rib.draft_deg))
        exact = 0.5 * (rib.width + bottom) * rib.height
        section = -z_lower[near].sum() * model.grid.spacing[0]
        assert section == pytest.approx(exact, rel=0.12)
    assert model.initial.smc_volume.sum() == pytest.approx(RIBBED_STACK, rel=1e-12)
    assert model.initial_gap == pytest.approx(0.009, rel=1e-12)


def run_ribbed_plate(tmp_path, overrides):
    case = load_case("ribbed_plate", {"output.interval": 10.0, **overrides})
    result = run_flow_case(case, tmp_path)
    model = build_flow_model(case)
    volume, mass, layout = final_state(model, result, tmp_path)
    assert result.summary["error"] is None
    assert result.column("gap_m")[-1] == pytest.approx(0.003)
    check_conservation(case, result, volume, mass, RIBBED_STACK)
    fills = []
    for rib in case.mold.ribs:
        cells = rib_cells(model, layout, rib)
        fills.append(volume[cells].sum() / layout.volume[cells].sum())
    # mirror symmetric in y, up to front cells that fill a step apart (solver tolerance)
    thickness = volume.sum(axis=2)
    np.testing.assert_allclose(thickness, thickness[:, ::-1], atol=0.02 * thickness.max())
    half = thickness.shape[1] // 2
    low, high = thickness[:, :half].sum(), thickness[:, half:].sum()
    assert abs(low - high) <= 1e-3 * (low + high)
    mesh = meshio.read(sorted((tmp_path / "fields").glob("*.vtu"))[0])
    for name in ("fill", "velocity_m_s", "pressure_Pa", "density_kg_m3"):
        assert name in mesh.cell_data
    assert len(list((tmp_path / "plots").glob("fill_*.png"))) >= 2
    return np.array(fills)


def test_ribbed_plate_fills_the_ribs(tmp_path):
    """Reduced grid (2 x 4 x 1 mm, about 10 s): every rib gets SMC; the one under the
    stack fills to about 40 % of its groove, the two the front crosses to about 5 %."""
    fills = run_ribbed_plate(tmp_path, {"grid.spacing": [2e-3, 4e-3, 1e-3]})
    assert np.all(fills > 0.02)
    assert fills[1] > 0.25
    assert fills[1] > 4 * max(fills[0], fills[2])


@pytest.mark.slow
def test_ribbed_plate_default_grid(tmp_path):
    """The built-in grid (1 x 4 x 1 mm, 2 - 4 cells across the ribs, about 40 s)."""
    fills = run_ribbed_plate(tmp_path, {})
    assert np.all(fills > 0.02)
    assert fills[1] > 0.25


# --------------------------------------------------------------------------------------
# double curved dome, split stacks

DOME_STACKS = 2 * 0.03 * 0.08 * 0.0053


def run_dome(tmp_path, overrides):
    case = load_case("dome_split", {"output.interval": 10.0, **overrides})
    result = run_flow_case(case, tmp_path)
    model = build_flow_model(case)
    assert result.summary["error"] is None
    volume, mass, layout = final_state(model, result, tmp_path)
    check_conservation(case, result, volume, mass, DOME_STACKS)
    assert len(list((tmp_path / "plots").glob("charge_*.png"))) >= 2  # origin top views
    mesh = meshio.read(sorted((tmp_path / "fields").glob("*.vtu"))[-1])
    charge = np.zeros((2, *model.grid.shape))
    for k in range(2):
        charge[k][layout.is_open] = mesh.cell_data[f"charge_{k}"][0]
    return case, model, result, volume, layout, charge


def test_dome_split_fills_the_dome_with_a_knit_line_in_the_middle(tmp_path):
    """Reduced grid (4 x 3.9 x 0.97 mm, about 10 s): the two draped stacks climb the flanks
    and fill the dome; the press stops when the cavity is full (the stacks' 25.4 cm^3 fill
    the 2 mm cavity at 2.255 mm), the mass is conserved, the fill is mirror symmetric in x
    and y, and the material of each stack stays on its side: the knit line (where the
    stacks' fractions cross 1/2) lies at x = 60 mm within one cell in every row."""
    case, model, result, volume, layout, charge = run_dome(
        tmp_path, {"grid.spacing": [4e-3, 4e-3, 1e-3]}
    )
    initial = model.solver.layout(model.initial)  # draped stacks fill whole open cells
    (dx, dy, _), x, y = model.grid.spacing, model.grid.cell_centers(0), model.grid.cell_centers(1)
    covered = ((x < 0.03 - dx / 2) | (x > 0.09 + dx / 2))[:, None] & (
        (y > 0.007 + dy / 2) & (y < 0.087 - dy / 2)
    )[None, :]
    under = covered[..., None] & initial.is_open
    assert under.sum() > 0 and initial.fluid[under].all()
    assert result.summary["fill_time_s"] is not None
    footprint = case.mold.length * case.mold.width
    assert DOME_STACKS / footprint < result.column("gap_m")[-1] < 1.02 * DOME_STACKS / footprint
    assert volume.sum() == pytest.approx(layout.volume.sum(), rel=1e-6)  # no air left
    thickness = volume.sum(axis=2)
    scale = thickness.max()
    np.testing.assert_allclose(thickness, thickness[::-1], atol=1e-6 * scale)
    np.testing.assert_allclose(thickness, thickness[:, ::-1], atol=1e-6 * scale)
    has = volume > 0
    np.testing.assert_allclose(charge.sum(axis=0)[has], 1.0, atol=1e-9)
    x = model.grid.cell_centers(0)
    mass_0 = (charge[0] * volume).sum(axis=2)  # column sums of stack 0's SMC
    share = mass_0 / np.maximum(thickness, 1e-300)
    dx = model.grid.spacing[0]
    for row in share.T:
        crossing = x[np.argmax(row < 0.5)]
        assert abs(crossing - dx / 2 - 0.06) <= dx + 1e-9
    assert np.all(share[x < 0.06 - dx] > 0.5) and np.all(share[x > 0.06 + dx] < 0.5)
    assert result.column("force_N").max() > case.press.max_force  # the controller acted


@pytest.mark.slow
def test_dome_split_default_grid(tmp_path):
    """The built-in grid (2 x 2 x 0.5 mm, 4 cells across the final gap, about 2 minutes):
    mirror symmetric up to the last air cells near the top, which the case's solver
    tolerance (rtol 1e-6) lets fill a step apart (measured 0.3 % of a column's SMC)."""
    case, model, result, volume, _layout, charge = run_dome(tmp_path, {})
    assert result.summary["fill_time_s"] is not None or result.column("gap_m")[-1] == (
        pytest.approx(case.run.final_gap)
    )
    thickness = volume.sum(axis=2)
    np.testing.assert_allclose(thickness, thickness[::-1], atol=0.01 * thickness.max())
    x = model.grid.cell_centers(0)
    share = (charge[0] * volume).sum(axis=2) / np.maximum(thickness, 1e-300)
    dx = model.grid.spacing[0]
    assert np.all(share[x < 0.06 - dx] > 0.5) and np.all(share[x > 0.06 + dx] < 0.5)
