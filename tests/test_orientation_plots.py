"""Orientation plots of the 3D solver: top view (maps + ellipses) and through thickness."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import EllipseCollection

from smcsim.io import plots
from smcsim.io.plots import plot_orientation_through_thickness, plot_orientation_top_view

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ORIGIN = (-0.01, 0.02, 0.0)
SPACING = (0.004, 0.002, 0.001)


def _in_plane(angle: np.ndarray, along: np.ndarray) -> np.ndarray:
    """(..., 3, 3): a fraction ``along`` of the fibers at ``angle`` (rad) from x in the x-y
    plane, the rest perpendicular to it in that plane."""
    p = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=-1)
    q = np.stack([-np.sin(angle), np.cos(angle), np.zeros_like(angle)], axis=-1)
    along = np.asarray(along)[..., None, None]
    pp = p[..., :, None] * p[..., None, :]
    qq = q[..., :, None] * q[..., None, :]
    return along * pp + (1.0 - along) * qq


def _top_state(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """A fan of orientations over an (nx, ny) grid, SMC in a disc; NaN outside it."""
    x, y = np.meshgrid(np.linspace(-1, 1, nx), np.linspace(-1, 1, ny), indexing="ij")
    A = _in_plane(np.arctan2(y, x), np.clip(0.5 + 0.5 * np.hypot(x, y), 0.5, 1.0))
    mask = np.hypot(x, y) < 0.9
    A[~mask] = np.nan
    return A, mask


def _assert_png(path) -> None:
    data = path.read_bytes()
    assert len(data) > 1000
    assert data[:8] == PNG_SIGNATURE


@pytest.fixture
def figures(monkeypatch):
    """The figures the plots save, kept open for inspection."""
    kept = []
    save = plots._save

    def keep(figure, path):
        kept.append(figure)
        return save(figure, path)

    monkeypatch.setattr(plots, "_save", keep)
    return kept


def test_top_view_writes_a_png(tmp_path):
    A, mask = _top_state(12, 9)
    written = plot_orientation_top_view(
        tmp_path / "top.png", ORIGIN, SPACING, A, mask, title="orientation"
    )
    assert written == tmp_path / "top.png"
    _assert_png(written)


def test_top_view_draws_one_ellipse_per_column_with_smc(tmp_path, figures):
    """Small grids: every column with SMC gets an ellipse at its centre, axes 2 x 0.45 x
    min(dx, dy) times the in-plane eigenvalues, along the major direction."""
    nx, ny = 5, 4
    angle = np.radians(30.0)
    A = np.broadcast_to(_in_plane(np.array(angle), np.array(0.8)), (nx, ny, 3, 3)).copy()
    mask = np.ones((nx, ny), dtype=bool)
    mask[0, 0] = False
    A[0, 0] = np.nan
    plot_orientation_top_view(tmp_path / "top.png", ORIGIN, SPACING, A, mask, title="t")
    (collection,) = [
        c for axes in figures[0].axes for c in axes.collections if isinstance(c, EllipseCollection)
    ]
    assert len(collection.get_offsets()) == nx * ny - 1
    scale = 2.0 * 0.45 * min(SPACING[:2]) * 1e3  # full axis length in mm per eigenvalue
    assert np.allclose(collection.get_widths(), 0.8 * scale)
    assert np.allclose(collection.get_heights(), 0.2 * scale)
    assert np.allclose(collection.get_angles(), 30.0)  # degrees, counterclockwise from x
    centres = collection.get_offsets()
    assert np.allclose(centres.min(axis=0), [(-0.01 + 0.002) * 1e3, (0.02 + 0.001) * 1e3])
    # column (0, 0) has no SMC: no ellipse at its centre
    assert not np.any(np.all(np.isclose(centres, [-8.0, 21.0]), axis=1))
    maps = [axes for axes in figures[0].axes if axes.get_title() in ("A_xx", "A_yy")]
    assert len(maps) == 2
    values = maps[0].collections[0].get_array()
    assert values.mask[0, 0] and np.isclose(values[0, 1], A[1, 0, 0, 0])  # (ny, nx)
    assert maps[0].collections[0].get_clim() == (0.0, 1.0)


def test_top_view_thins_the_ellipses_of_fine_grids(tmp_path, figures):
    A, _ = _top_state(100, 10)
    mask = np.ones((100, 10), dtype=bool)
    A = np.where(mask[:, :, None, None], np.nan_to_num(A, nan=0.5), 0.0)
    plot_orientation_top_view(tmp_path / "top.png", ORIGIN, SPACING, A, mask, title="fine")
    (collection,) = [
        c for axes in figures[0].axes for c in axes.collections if isinstance(c, EllipseCollection)
    ]
    stride = 3  # ceil(100 / 40)
    assert len(collection.get_offsets()) == len(range(1, 100, stride)) * len(range(1, 10, stride))
    assert collection.get_widths().max() <= 2.0 * 0.45 * stride * min(SPACING[:2]) * 1e3 + 1e-9


def test_top_view_all_masked(tmp_path):
    A, mask = _top_state(6, 7)
    _assert_png(
        plot_orientation_top_view(
            tmp_path / "empty.png", ORIGIN, SPACING, np.full_like(A, np.nan), ~np.ones_like(mask),
            title="no SMC",
        )
    )  # fmt: skip


@pytest.mark.parametrize(
    "change, words",
    [
        ({"A_top": np.zeros((4, 5, 3))}, "A_top.shape = (4, 5, 3): wrong shape"),
        ({"A_top": np.zeros((4, 5, 2, 2))}, "A_top.shape = (4, 5, 2, 2): wrong shape"),
        ({"mask": np.ones((5, 4), dtype=bool)}, "mask.shape = (5, 4): wrong shape"),
        ({"mask": np.ones((4, 5))}, "mask.dtype"),
        ({"origin": (0.0, 0.0)}, "origin.shape = (2,): wrong shape"),
        ({"spacing": (0.001, 0.0, 0.001)}, "spacing[1] = 0.0 m: zero"),
        ({"A_top": np.full((4, 5, 3, 3), np.nan)}, "A_top[0, 0, 0, 0] = nan: not finite inside"),
        ({"A_top": np.zeros((0, 5, 3, 3)), "mask": np.ones((0, 5), bool)}, "A_top.shape"),
    ],
)
def test_top_view_rejects_bad_input(tmp_path, change, words):
    arguments = {
        "origin": ORIGIN,
        "spacing": SPACING,
        "A_top": np.broadcast_to(np.diag([0.5, 0.5, 0.0]), (4, 5, 3, 3)),
        "mask": np.ones((4, 5), dtype=bool),
    } | change
    with pytest.raises(ValueError) as raised:
        plot_orientation_top_view(tmp_path / "bad.png", **arguments, title="bad")
    assert words in str(raised.value)
    assert not (tmp_path / "bad.png").exists()


def _columns(n_sensors: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    z = (np.arange(nz) + 0.5) * 0.0005
    A = _in_plane(np.linspace(0.0, 1.0, n_sensors * nz).reshape(n_sensors, nz), 0.7)
    A[0, -2:] = np.nan  # the top levels of the first column hold no SMC
    return z, A


@pytest.mark.parametrize("n_sensors", [1, 3, 6])
def test_through_thickness_writes_a_png(tmp_path, figures, n_sensors):
    z, A = _columns(n_sensors, 8)
    labels = [f"sensor {k}" for k in range(n_sensors)]
    written = plot_orientation_through_thickness(
        tmp_path / "columns.png", z, A, labels, title="through the thickness"
    )
    _assert_png(written)
    shown = [axes for axes in figures[0].axes if axes.get_visible()]
    assert [axes.get_title() for axes in shown] == labels
    lines = shown[0].get_lines()
    xy = next(line for line in lines if line.get_label() == "A_xy")
    assert np.allclose(xy.get_ydata(), z * 1e3)  # z in mm on the vertical axis
    assert np.array_equal(np.isnan(xy.get_xdata()), np.isnan(A[0, :, 0, 1]))


def test_through_thickness_all_nan(tmp_path):
    z, A = _columns(2, 5)
    _assert_png(
        plot_orientation_through_thickness(
            tmp_path / "empty.png", z, np.full_like(A, np.nan), ["a", "b"], title="no SMC"
        )
    )


@pytest.mark.parametrize(
    "change, words",
    [
        ({"A_columns": np.zeros((2, 7, 3, 3))}, "A_columns.shape = (2, 7, 3, 3): wrong shape"),
        ({"A_columns": np.zeros((2, 8, 3))}, "A_columns.shape = (2, 8, 3): wrong shape"),
        ({"A_columns": np.zeros((0, 8, 3, 3)), "labels": []}, "no sensors"),
        ({"z": np.zeros((8, 1))}, "z.shape = (8, 1): wrong shape"),
        ({"z": np.linspace(1e-3, 0.0, 8)}, "z[1] - z[0]"),
        ({"labels": ["only one"]}, "len(labels) = 1"),
        ({"A_columns": np.full((2, 8, 3, 3), np.inf)}, "A_columns[0, 0, 0, 0] = inf"),
    ],
)
def test_through_thickness_rejects_bad_input(tmp_path, change, words):
    z, A = _columns(2, 8)
    arguments = {"z": z, "A_columns": A, "labels": ["a", "b"]} | change
    with pytest.raises(ValueError) as raised:
        plot_orientation_through_thickness(tmp_path / "bad.png", **arguments, title="bad")
    assert words in str(raised.value)
    assert not (tmp_path / "bad.png").exists()
