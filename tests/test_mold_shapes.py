"""The mold-shape registry (every kind a case's [mold] table names) and polygon stacks."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import trimesh
from pydantic import ValidationError

import smcsim
from smcsim.geometry import (
    Bead,
    PolygonStack,
    Rib,
    Stack,
    beaded_plate,
    check_charges,
    dome,
    flat_box,
    flat_channel,
    from_image,
    polygon_overlap_area,
    ribbed_plate,
    stack_fractions,
)
from smcsim.geometry.grid import CartesianGrid
from smcsim.geometry.mold_shapes import (
    MOLD_SHAPES,
    BeadedPlateShape,
    DomeShape,
    FlatBoxShape,
    HeightmapShape,
    RibbedPlateShape,
    StlShape,
    mold_shape_union,
    parse_mold_shape,
)

CASES = Path(smcsim.__file__).parent / "cases"
BRACKET = CASES / "data" / "ribbed_bracket.stl"
SCRIPT = Path(__file__).parents[1] / "scripts" / "make_bracket_stl.py"
ROOM = 298.15  # K

RIBS = [
    {"position": 0.031, "direction": "y", "width": 0.0025, "height": 0.008, "draft_deg": 2.0},
    {"position": 0.05, "direction": "x", "width": 0.002, "height": 0.006, "draft_deg": 1.0},
]
BEADS = [{"position": 0.06, "direction": "y", "width": 0.01, "depth": 0.002}]


def assert_same_mold(mold, expected):
    for name in ("x", "y", "lower", "upper", "inside"):
        np.testing.assert_array_equal(getattr(mold, name), getattr(expected, name), err_msg=name)
    assert mold.open_sides == expected.open_sides
    assert mold.name == expected.name


# --- the existing kinds build today's molds -----------------------------------------------------


def test_flat_kinds_build_the_flat_molds():
    box = parse_mold_shape({"kind": "flat_box", "length": 0.2, "width": 0.1, "gap": 0.004})
    assert_same_mold(box.build(), flat_box(0.2, 0.1, 0.004))
    channel = parse_mold_shape({"kind": "flat_channel", "length": 0.8, "width": 0.45})
    assert_same_mold(channel.build(), flat_channel(0.8, 0.45, 0.005))
    assert channel.build().open_sides == {"x+"}
    assert (box.start_gap, box.closed_thickness, box.footprint) == (0.004, None, (0.2, 0.1))


def test_ribbed_plate_builds_the_ribbed_plate_from_its_rib_tables():
    shape = parse_mold_shape(
        {"kind": "ribbed_plate", "length": 0.12, "width": 0.08, "thickness": 0.003,
         "ribs": RIBS, "resolution": 0.0005}
    )  # fmt: skip
    ribs = [Rib(**rib) for rib in RIBS]
    assert_same_mold(shape.build(), ribbed_plate(0.12, 0.08, 0.003, ribs, resolution=0.0005))
    assert (shape.start_gap, shape.closed_thickness) == (None, 0.003)


def test_dome_and_defaults_match_the_schema_defaults():
    shape = parse_mold_shape({"kind": "dome"})
    assert_same_mold(shape.build(), dome(0.120, 0.094, 0.002, 0.020, 0.001))
    assert shape.temperature == 418.15
    assert FlatBoxShape().model_dump() == {
        "kind": "flat_box", "temperature": 418.15, "length": 0.1, "width": 0.1, "gap": 0.005
    }  # fmt: skip
    ribbed = RibbedPlateShape()
    assert (ribbed.length, ribbed.width, ribbed.thickness, ribbed.resolution) == (
        0.1, 0.1, 0.003, 0.0005,
    )  # fmt: skip
    assert parse_mold_shape({"kind": "ribbed_plate", "ribs": [RIBS[0]]}).ribs[0].draft_deg == 2.0
    assert parse_mold_shape(
        {"kind": "ribbed_plate", "ribs": [{"position": 0.05, "width": 0.002, "height": 0.004}]}
    ).ribs[0].model_dump() == {
        "position": 0.05, "direction": "y", "width": 0.002, "height": 0.004, "draft_deg": 0.0
    }  # fmt: skip


def test_beaded_plate_builds_the_beaded_plate():
    shape = BeadedPlateShape(length=0.12, width=0.08, beads=BEADS)
    expected = beaded_plate(0.12, 0.08, 0.003, [Bead(**b) for b in BEADS], resolution=0.0005)
    assert_same_mold(shape.build(), expected)
    assert shape.grid_height(0.009) == pytest.approx(0.002 + 0.009)


def reference_grid_height(kind: str, mold: dict, stack_top: float) -> float:
    """The grid height of the schema's ``_grid_cells``: the gap of a flat mold, else the
    relief (deepest rib, dome height) plus the larger of thickness and stack top."""
    if kind in ("flat_box", "flat_channel"):
        return mold["gap"]
    if kind == "dome":
        relief = mold["height"]
    else:
        relief = max((rib["height"] for rib in mold.get("ribs", [])), default=0.0)
    return relief + max(mold["thickness"], stack_top)


@pytest.mark.parametrize(
    ("kind", "table"),
    [
        ("flat_box", {"gap": 0.004}),
        ("flat_channel", {"gap": 0.006}),
        ("ribbed_plate", {"thickness": 0.003, "ribs": RIBS}),
        ("ribbed_plate", {"thickness": 0.003, "ribs": []}),
        ("dome", {"thickness": 0.002, "height": 0.015}),
    ],
)
@pytest.mark.parametrize("stack_top", [0.001, 0.009])
def test_grid_height_is_the_schemas_estimate(kind, table, stack_top):
    shape = parse_mold_shape({"kind": kind, **table})
    assert shape.grid_height(stack_top) == reference_grid_height(kind, table, stack_top)


# --- the registry and its union ---------------------------------------------------------------


def test_every_registered_kind_is_its_class_kind_and_builds(tmp_path):
    np.save(tmp_path / "depth.npy", np.linspace(0.0, 1.0, 12).reshape(4, 3))
    tables = {
        "heightmap": {"path": "depth.npy"},
        "stl": {"path": str(BRACKET), "scale": 0.001, "resolution": 0.002},
    }
    assert set(MOLD_SHAPES.names()) == {
        "flat_box", "flat_channel", "ribbed_plate", "beaded_plate", "dome", "heightmap", "stl"
    }  # fmt: skip
    for kind in MOLD_SHAPES:
        cls = MOLD_SHAPES[kind]
        assert cls.model_fields["kind"].default == kind
        shape = parse_mold_shape({"kind": kind, **tables.get(kind, {})}, case_dir=tmp_path)
        assert type(shape) is cls
        mold = shape.build()
        assert mold.lower.shape == (mold.x.size, mold.y.size)
        assert shape.grid_height(0.0) > 0.0
        assert (shape.start_gap is None) != (shape.closed_thickness is None)
        with pytest.raises(ValidationError):
            cls(**{**shape.model_dump(), "temperature": 0.0})


def test_union_discriminates_on_kind_and_lists_the_kinds_for_an_unknown_one():
    from pydantic import BaseModel

    class Case(BaseModel):
        mold: mold_shape_union()

    assert isinstance(Case.model_validate({"mold": {"kind": "dome"}}).mold, DomeShape)
    with pytest.raises(ValidationError) as caught:
        Case.model_validate({"mold": {"kind": "cone"}})
    message = str(caught.value)
    assert "'cone'" in message
    assert all(f"'{kind}'" in message for kind in MOLD_SHAPES)
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        Case.model_validate({"mold": {"kind": "dome", "gap": 0.01}})


def test_rib_outside_the_plate_is_refused_at_validation():
    with pytest.raises(ValidationError, match=r"ribs\[0\]\.position = 0\.0 m: puts the"):
        parse_mold_shape({"kind": "ribbed_plate", "ribs": [{**RIBS[0], "position": 0.0}]})
    with pytest.raises(ValidationError, match=r"beads\[0\]\.position = 0\.2 m"):
        parse_mold_shape({"kind": "beaded_plate", "beads": [{**BEADS[0], "position": 0.2}]})


# --- molds from files --------------------------------------------------------------------------


def test_shipped_bracket_casts_to_the_ribbed_plate_it_was_drawn_as():
    """Plate 3 mm thick with two 6 mm deep ribs (3 mm wide, 2 deg draft) at x = 35, 85 mm:
    the cast raster equals the analytic ribbed plate on the same raster to rounding, so
    the thickness, the rib depth and the rib edges are those of the drawing."""
    shape = parse_mold_shape(
        {"kind": "stl", "path": "data/ribbed_bracket.stl", "scale": 0.001}, case_dir=CASES
    )
    mold = shape.build()
    resolution = shape.resolution
    assert shape.footprint == pytest.approx((0.12, 0.08), abs=1e-15)
    assert shape.closed_thickness == pytest.approx(0.003, abs=1e-15)
    assert float(mold.lower.min()) == pytest.approx(-0.006, abs=1e-15)
    assert mold.inside.all()
    ribs = [Rib(position=p, direction="y", width=0.003, height=0.006, draft_deg=2.0)
            for p in (0.035, 0.085)]  # fmt: skip
    expected = ribbed_plate(0.12, 0.08, 0.003, ribs, resolution=resolution)
    np.testing.assert_array_equal(mold.x, expected.x)
    np.testing.assert_array_equal(mold.y, expected.y)
    np.testing.assert_allclose(mold.lower, expected.lower, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(mold.upper, expected.upper, rtol=0.0, atol=1e-12)
    deep = mold.x[(mold.lower < -1e-9).all(axis=1)]
    for centre in (0.035, 0.085):
        near = deep[np.abs(deep - centre) < 0.01]
        assert near.min() >= centre - 0.0015 - resolution
        assert near.max() <= centre + 0.0015 + resolution
        assert near.max() - near.min() >= 0.003 - 2 * resolution
    assert shape.grid_height(0.006) == pytest.approx(0.006 + 0.006)
    assert shape.grid_height(0.001) == pytest.approx(0.006 + 0.003)


def test_shipped_bracket_is_what_the_script_writes():
    spec = importlib.util.spec_from_file_location("make_bracket_stl", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    written = trimesh.exchange.stl.export_stl(script.bracket())
    assert written == BRACKET.read_bytes()
    assert len(written) < 50_000
    mesh = trimesh.load(BRACKET, force="mesh")
    assert mesh.is_watertight and mesh.is_volume
    drawn = 120 * 80 * 3 + 2 * 80 * 6 * (3 - 6 * math.tan(math.radians(2.0)))  # mm^3
    assert mesh.volume == pytest.approx(drawn, rel=1e-6)  # binary STL holds float32


def test_builtin_stl_case_reads_the_shipped_body():
    import tomllib

    data = tomllib.loads((CASES / "stl_bracket.toml").read_text(encoding="utf-8"))
    assert data["solver"] == "flow"
    shape = parse_mold_shape(data["mold"], case_dir=CASES)
    assert isinstance(shape, StlShape)
    assert shape.path == BRACKET
    assert shape.closed_thickness == pytest.approx(data["run"]["final_gap"])


def test_heightmap_from_a_npy_array_in_raster_layout(tmp_path):
    gray = np.linspace(0.0, 1.0, 35).reshape(7, 5) ** 2  # (nx, ny), not symmetric
    np.save(tmp_path / "depth.npy", gray)
    shape = parse_mold_shape(
        {"kind": "heightmap", "path": "depth.npy", "length": 0.06, "width": 0.04,
         "depth": 0.003, "thickness": 0.002},
        case_dir=tmp_path,
    )  # fmt: skip
    assert shape.path == tmp_path / "depth.npy"
    mold = shape.build()
    np.testing.assert_array_equal(mold.x, np.linspace(0.0, 0.06, 7))
    np.testing.assert_array_equal(mold.y, np.linspace(0.0, 0.04, 5))
    np.testing.assert_array_equal(mold.lower, -0.003 * gray)
    np.testing.assert_allclose(mold.upper - mold.lower, 0.002, rtol=1e-15)
    assert float(mold.lower_at(0.06, 0.0)) == pytest.approx(-0.003 * gray[-1, 0], abs=1e-15)
    assert shape.closed_thickness == 0.002
    assert shape.footprint == (0.06, 0.04)
    assert shape.grid_height(0.005) == pytest.approx(0.003 + 0.005)


def test_heightmap_from_a_png_is_the_image_mold(tmp_path, monkeypatch):
    gray = np.linspace(0.0, 0.5, 35).reshape(5, 7)
    plt.imsave(tmp_path / "relief.png", gray, cmap="gray", vmin=0.0, vmax=1.0)
    monkeypatch.chdir(tmp_path)  # without case_dir a relative path is the current folder's
    shape = HeightmapShape(path="relief.png", length=0.06, width=0.04, depth=0.003)
    assert shape.path == tmp_path / "relief.png"
    expected = from_image(tmp_path / "relief.png", 0.06, 0.04, 0.003, 0.003)
    assert_same_mold(shape.build(), expected)
    quantum = 2.0 / 255
    assert shape.relief == pytest.approx(0.003 * 0.5, abs=0.003 * quantum)


def test_missing_file_is_refused_naming_mold_path(tmp_path):
    expected = (
        f"mold.path = 'parts/missing.stl': file not found (expected an existing file at "
        f"{tmp_path / 'parts' / 'missing.stl'})"
    )
    with pytest.raises(ValidationError) as caught:
        parse_mold_shape({"kind": "stl", "path": "parts/missing.stl"}, case_dir=tmp_path)
    assert expected in str(caught.value)
    assert caught.value.errors()[0]["loc"] == ("stl", "path")
    with pytest.raises(ValidationError, match=r"mold\.path = 'gone\.png': file not found"):
        parse_mold_shape({"kind": "heightmap", "path": "gone.png"}, case_dir=tmp_path)


def test_unreadable_files_are_refused_naming_mold_path(tmp_path):
    (tmp_path / "junk.stl").write_bytes(b"not an stl at all")
    with pytest.raises(ValidationError, match=r"mold\.path = '.*junk\.stl': not a readable STL"):
        parse_mold_shape({"kind": "stl", "path": "junk.stl"}, case_dir=tmp_path)
    open_body = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]])
    open_body.export(tmp_path / "sheet.stl")
    with pytest.raises(ValidationError, match=r"mold\.path = .*sheet\.stl.*is not closed"):
        parse_mold_shape({"kind": "stl", "path": "sheet.stl"}, case_dir=tmp_path)
    np.save(tmp_path / "bright.npy", np.full((3, 3), 1.5))
    with pytest.raises(ValidationError, match=r"mold\.path = .*bright\.npy.*outside the gray"):
        parse_mold_shape({"kind": "heightmap", "path": "bright.npy"}, case_dir=tmp_path)
    (tmp_path / "text.png").write_text("no image")
    with pytest.raises(ValidationError, match=r"mold\.path = .*text\.png.*not a readable gray"):
        parse_mold_shape({"kind": "heightmap", "path": "text.png"}, case_dir=tmp_path)


# --- polygon stacks -------------------------------------------------------------------------------


def filled_volume(mold, grid, stack, samples=4):
    return float(stack_fractions(mold, grid, [stack], samples=samples).sum()) * grid.cell_volume


def test_square_polygon_fills_as_the_box_stack():
    mold = flat_box(0.1, 0.08, 0.006)
    grid = CartesianGrid.covering(mold, (2.5e-3, 2.5e-3, 1e-3))
    box = Stack(origin=(0.0213, 0.0117, 0.0004), size=(0.0371, 0.0292, 0.0041), temperature=ROOM)
    (x0, y0, z0), (x1, y1, _) = box.origin, box.top_corner
    square = PolygonStack(
        vertices=[[x0, y0], [x0, y1], [x1, y1], [x1, y0]],  # clockwise: stored reversed
        origin_z=z0, thickness=box.size[2], temperature=ROOM,
    )  # fmt: skip
    assert square.area > 0.0
    assert square.origin == pytest.approx(box.origin, abs=1e-18)
    np.testing.assert_array_equal(
        stack_fractions(mold, grid, [square]), stack_fractions(mold, grid, [box])
    )


def test_polygon_fractions_hold_its_area_times_thickness():
    """An L-shaped polygon with edges on the sub-sample grid fills exactly its area x
    thickness; an oblique hexagon does to within the sub-sampling error, which shrinks as
    the sampling refines (bounded by perimeter x sub-sample spacing x thickness)."""
    mold = flat_box(0.1, 0.08, 0.006)
    grid = CartesianGrid.covering(mold, (2.5e-3, 2.5e-3, 1e-3))
    ell = PolygonStack(
        vertices=[[0.01, 0.01], [0.06, 0.01], [0.06, 0.03], [0.03, 0.03], [0.03, 0.07],
                  [0.01, 0.07]],
        origin_z=0.0005, thickness=0.004, temperature=ROOM,
    )  # fmt: skip
    area = 0.05 * 0.02 + 0.02 * 0.04
    assert ell.area == pytest.approx(area, rel=1e-14)
    assert filled_volume(mold, grid, ell) == pytest.approx(area * 0.004, rel=1e-12)
    angles = np.linspace(0.0, 2.0 * np.pi, 7)[:-1] + 0.3
    hexagon = PolygonStack(
        vertices=np.column_stack([0.05 + 0.025 * np.cos(angles), 0.04 + 0.025 * np.sin(angles)]),
        thickness=0.003, temperature=ROOM,
    )  # fmt: skip
    exact = 1.5 * math.sqrt(3.0) * 0.025**2 * 0.003
    assert hexagon.area * 0.003 == pytest.approx(exact, rel=1e-14)
    errors = []
    for samples in (4, 16):
        error = abs(filled_volume(mold, grid, hexagon, samples) - exact)
        perimeter = 6 * 0.025
        assert error <= perimeter * (2.5e-3 / samples) * 0.003
        errors.append(error)
    assert errors[1] < 0.5 * errors[0]
    assert errors[1] / exact < 2e-3


def test_polygon_contains_is_closed_and_handles_concave_outlines():
    ell = PolygonStack(
        vertices=[[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], thickness=1.0, temperature=ROOM
    )
    x = np.array([0.5, 1.5, 1.5, 0.5, 2.0, 1.0, 2.0001, 1.0])
    y = np.array([0.5, 0.5, 1.5, 1.5, 0.5, 1.5, 0.5, 2.0])
    np.testing.assert_array_equal(
        ell.contains(x, y), [True, True, False, True, True, True, False, True]
    )
    assert ell.contains(np.zeros((3, 1)) + 0.5, np.full((1, 4), 0.5)).shape == (3, 4)


def test_polygon_stacks_in_check_charges():
    mold = flat_box(0.1, 0.08, 0.005)
    lower = PolygonStack(vertices=[[0.01, 0.01], [0.05, 0.01], [0.01, 0.05]], thickness=0.004,
                         temperature=ROOM)  # fmt: skip
    upper = PolygonStack(vertices=[[0.05, 0.01], [0.05, 0.05], [0.01, 0.05]], thickness=0.004,
                         temperature=ROOM)  # fmt: skip
    check_charges(mold, [lower, upper])  # the two halves of a square touch along its diagonal
    assert polygon_overlap_area(lower.vertices, upper.vertices) == pytest.approx(0.0, abs=1e-18)
    shifted = PolygonStack(vertices=upper.vertices - np.array([0.005, 0.0]), thickness=0.004,
                           temperature=ROOM)  # fmt: skip
    with pytest.raises(ValueError, match=r"stacks\[1\]\.vertices = .*puts stacks\[1\] into "
                       r"stacks\[0\] over 0\.000175 m\^2 of their footprints"):  # fmt: skip
        check_charges(mold, [lower, shifted])
    box = Stack(origin=(0.03, 0.03, 0.0), size=(0.01, 0.01, 0.004), temperature=ROOM)
    with pytest.raises(ValueError, match=r"stacks\[1\]\.origin = .* over 0\.0001 m\^2"):
        check_charges(mold, [upper, box])
    check_charges(mold, [lower, box])  # the box lies beyond the lower triangle's diagonal
    thick = PolygonStack(vertices=lower.vertices, thickness=0.006, temperature=ROOM)
    with pytest.raises(ValueError, match=r"stacks\[0\]\.thickness = 0\.006 m: thicker than"):
        check_charges(mold, [thick])
    outside = PolygonStack(vertices=lower.vertices + np.array([0.07, 0.0]), thickness=0.004,
                           temperature=ROOM)  # fmt: skip
    leaves = r"stacks\[0\]\.vertices\[1, 0\] = 0\.12\d* m: the polygon leaves the mold"
    with pytest.raises(ValueError, match=leaves):
        check_charges(mold, [outside])
    raised = PolygonStack(vertices=lower.vertices, origin_z=0.002, thickness=0.004,
                          temperature=ROOM)  # fmt: skip
    with pytest.raises(ValueError, match=r"stacks\[0\]\.origin_z = 0\.002 m: the box leaves"):
        check_charges(mold, [raised])


def test_polygon_overlap_area_of_concave_polygons():
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    square = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 2.5], [0.5, 2.5]])
    # the L's part above y = 0.5 and right of x = 0.5: 1.5 x 0.5 + 0.5 x 1.5 - 0 overlap
    for start in range(len(ell)):  # fans from a vertex the L is not star-shaped about, too
        rolled = np.roll(ell, -start, axis=0)
        overlap = polygon_overlap_area(rolled, square)
        assert overlap == pytest.approx(1.5 * 0.5 + 0.5 * 1.0, rel=1e-14)
        assert polygon_overlap_area(square, rolled) == pytest.approx(overlap, rel=1e-14)
        assert polygon_overlap_area(rolled, ell) == pytest.approx(3.0, rel=1e-14)


def test_draped_polygon_on_the_dome_is_checked_over_its_polygon():
    mold = dome(0.12, 0.094, 0.002, 0.015, 0.001)
    grid = CartesianGrid.covering(mold, (2e-3, 2e-3, 0.5e-3))
    triangle = PolygonStack(vertices=[[0.0, 0.01], [0.04, 0.047], [0.0, 0.084]],
                            thickness=0.002, temperature=ROOM, draped=True)  # fmt: skip
    check_charges(mold, [triangle])
    filled = stack_fractions(mold, grid, [triangle], samples=8)
    assert 0.0 < filled.max() <= 1.0
    too_thick = PolygonStack(vertices=triangle.vertices, thickness=0.0021, temperature=ROOM,
                             draped=True)  # fmt: skip
    with pytest.raises(ValueError, match=r"stacks\[0\]\.thickness = 0\.0021 m: the draped"):
        check_charges(mold, [too_thick])


def test_bad_polygons_are_refused():
    with pytest.raises(ValueError, match=r"PolygonStack\.vertices\.shape = \(2, 2\)"):
        PolygonStack(vertices=[[0, 0], [1, 0]], thickness=1.0, temperature=ROOM)
    with pytest.raises(ValueError, match=r"PolygonStack\.vertices = .*no area"):
        PolygonStack(vertices=[[0, 0], [1, 0], [2, 0]], thickness=1.0, temperature=ROOM)
    with pytest.raises(ValueError, match=r"PolygonStack\.vertices\[0\] = .*crosses itself"):
        PolygonStack(vertices=[[0, 0], [1, 1], [1, 0], [0, 1]], thickness=1.0, temperature=ROOM)
    with pytest.raises(ValueError, match=r"PolygonStack\.vertices\[0\] = .*crosses itself"):
        PolygonStack(vertices=[[0, 0], [2, 2], [2, 0], [0, 1]], thickness=1.0, temperature=ROOM)
    with pytest.raises(ValueError, match=r"PolygonStack\.thickness = 0\.0 m: zero"):
        PolygonStack(vertices=[[0, 0], [1, 0], [0, 1]], thickness=0.0, temperature=ROOM)
