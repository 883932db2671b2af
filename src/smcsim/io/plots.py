"""Plots of results (matplotlib, written as PNG without a display)."""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smcsim.core import validate
from smcsim.io.writers import atomic_write_bytes

__all__ = [
    "plot_bundle_history",
    "plot_bundles_top_view",
    "plot_charge_top_view",
    "plot_fill_top_view",
    "plot_orientation_comparison",
    "plot_orientation_history",
    "plot_orientation_through_thickness",
    "plot_orientation_top_view",
    "plot_patch_curves",
    "plot_patch_damage",
    "plot_press_history",
    "plot_rheometer_history",
    "plot_rheometer_sweep",
    "plot_top_maps",
    "plot_trouton_ratio",
]

_COMPONENTS = (
    ("A11", 0, 0),
    ("A22", 1, 1),
    ("A33", 2, 2),
    ("A12", 0, 1),
    ("A13", 0, 2),
    ("A23", 1, 2),
)


def _save(figure: plt.Figure, path: str | Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=130)
    plt.close(figure)
    return atomic_write_bytes(path, buffer.getvalue())


def plot_orientation_history(
    strain: np.ndarray, A: np.ndarray, path: str | Path, *, title: str, strain_label: str
) -> Path:
    """Components of ``A (n, 3, 3)`` over ``strain (n,)`` in one axes."""
    figure, axes = plt.subplots(figsize=(7.0, 4.5))
    for name, i, j in _COMPONENTS:
        axes.plot(strain, A[:, i, j], label=name)
    axes.set_xlabel(strain_label)
    axes.set_ylabel("orientation tensor component")
    axes.set_title(title)
    axes.set_xlim(strain[0], strain[-1])
    axes.grid(alpha=0.3)
    axes.legend(ncols=3, fontsize="small")
    figure.tight_layout()
    return _save(figure, path)


def plot_orientation_comparison(
    strain: np.ndarray,
    histories: Mapping[str, np.ndarray],
    path: str | Path,
    *,
    title: str,
    strain_label: str,
) -> Path:
    """Overlay several runs: one panel per component A11, A22, A33, A12, one line per run."""
    figure, axes = plt.subplots(2, 2, figsize=(9.0, 6.5), sharex=True)
    for panel, (name, i, j) in zip(axes.ravel(), _COMPONENTS[:4], strict=True):
        for label, A in histories.items():
            panel.plot(strain, A[:, i, j], label=label)
        panel.set_ylabel(name)
        panel.grid(alpha=0.3)
    for panel in axes[1]:
        panel.set_xlabel(strain_label)
    axes[0, 0].legend(fontsize="small")
    figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def plot_trouton_ratio(
    volume_fraction: np.ndarray,
    curves: Mapping[str, np.ndarray],
    path: str | Path,
    *,
    aspect_ratio: float,
) -> Path:
    """Trouton ratio of aligned fibers over the volume fraction, log scale (thesis Fig. 2.5)."""
    figure, axes = plt.subplots(figsize=(7.0, 4.5))
    styles = ("-", "--", "-.", ":")
    for index, (label, values) in enumerate(curves.items()):
        axes.semilogy(volume_fraction, values, styles[index % len(styles)], label=label)
    axes.set_xlabel("fiber volume fraction")
    axes.set_ylabel("Trouton ratio (sigma_xx - sigma_yy) / (eta eps_dot)")
    axes.set_title(f"aligned fibers in uniaxial elongation, rp = {aspect_ratio:g}")
    axes.set_xlim(0.0, float(volume_fraction[-1]))
    axes.set_ylim(1.0, 1e3)
    axes.grid(alpha=0.3, which="both")
    axes.legend(fontsize="small")
    figure.tight_layout()
    return _save(figure, path)


def plot_rheometer_history(history, sensors, path: str | Path, *, title: str) -> Path:
    """Press rheometer run like thesis Fig. 4.5: gap, flow front, force, sensor pressures,
    mean temperature and mean orientation over time. ``history`` is a
    :class:`smcsim.rheometer.model.RheometerHistory`."""
    t = history.column("time_s")
    figure, axes = plt.subplots(2, 3, figsize=(12.0, 6.5), sharex=True)
    axes[0, 0].plot(t, history.column("gap_m") * 1e3)
    axes[0, 0].set_ylabel("gap (mm)")
    axes[0, 1].plot(t, history.column("front_m") * 1e3)
    axes[0, 1].set_ylabel("flow front (mm)")
    axes[0, 2].plot(t, history.column("force_N") * 1e-3)
    axes[0, 2].set_ylabel("force (kN)")
    readings = history.sensors()
    for k, position in enumerate(sensors):
        axes[1, 0].plot(t, readings[:, k] * 1e-6, label=f"{position * 1e3:.0f} mm")
    axes[1, 0].set_ylabel("sensor pressure -sigma_zz (MPa)")
    if len(sensors):
        axes[1, 0].legend(fontsize="x-small", ncols=2)
    axes[1, 1].plot(t, history.column("mean_temperature_K") - 273.15)
    axes[1, 1].set_ylabel("mean temperature (C)")
    for name in ("A_xx", "A_yy", "A_xy"):
        axes[1, 2].plot(t, history.column(name), label=name)
    axes[1, 2].set_ylabel("mean orientation")
    axes[1, 2].legend(fontsize="small")
    for panel in axes.ravel():
        panel.grid(alpha=0.3)
    for panel in axes[1]:
        panel.set_xlabel("time (s)")
    figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def plot_rheometer_sweep(histories: Mapping[str, object], sensors, path: str | Path) -> Path:
    """Overlay of several press rheometer runs like thesis Fig. 7.7: force, gap and the
    pressures of up to three sensors (first, middle, last) over time."""
    chosen = sorted({0, len(sensors) // 2, len(sensors) - 1}) if len(sensors) else []
    figure, axes = plt.subplots(1, 2 + len(chosen), figsize=(4.0 * (2 + len(chosen)), 4.0))
    for label, history in histories.items():
        t = history.column("time_s")
        axes[0].plot(t, history.column("force_N") * 1e-3, label=label)
        axes[1].plot(t, history.column("gap_m") * 1e3, label=label)
        readings = history.sensors()
        for panel, k in zip(axes[2:], chosen, strict=True):
            panel.plot(t, readings[:, k] * 1e-6, label=label)
    axes[0].set_ylabel("force (kN)")
    axes[1].set_ylabel("gap (mm)")
    for panel, k in zip(axes[2:], chosen, strict=True):
        panel.set_ylabel(f"pressure at {sensors[k] * 1e3:.0f} mm (MPa)")
    for panel in axes:
        panel.set_xlabel("time (s)")
        panel.grid(alpha=0.3)
    axes[0].legend(fontsize="x-small")
    figure.tight_layout()
    return _save(figure, path)


def plot_fill_top_view(
    path: str | Path, origin, spacing, thickness: np.ndarray, *, title: str
) -> Path:
    """Top view of the SMC in the cavity: ``thickness`` (nx, ny) m of SMC per column (the
    column's SMC volume over its footprint), in mm, on the grid's (x, y) extent."""
    x0, y0 = origin[0], origin[1]
    nx, ny = thickness.shape
    extent = [x0 * 1e3, (x0 + nx * spacing[0]) * 1e3, y0 * 1e3, (y0 + ny * spacing[1]) * 1e3]
    figure, axes = plt.subplots(figsize=(6.0, 4.2))
    image = axes.imshow(
        thickness.T * 1e3, origin="lower", extent=extent, cmap="viridis", aspect="equal",
        vmin=0.0, interpolation="nearest",
    )  # fmt: skip
    figure.colorbar(image, ax=axes, label="SMC thickness (mm)")
    axes.set(xlabel="x (mm)", ylabel="y (mm)", title=title)
    figure.tight_layout()
    return _save(figure, path)


def plot_charge_top_view(
    path: str | Path, origin, spacing, charge: np.ndarray, *, title: str
) -> Path:
    """Top view of where each stack's SMC went: ``charge`` (n_stacks, nx, ny) kg of SMC
    per column from each stack (n_stacks >= 2). Two stacks: the fraction of the column's
    SMC from the first (a knit line is where it crosses 1/2); more: the stack that holds
    most of the column. Columns without SMC stay blank."""
    charge = np.asarray(charge, dtype=float)
    total = charge.sum(axis=0)
    empty = total <= 0
    x0, y0 = origin[0], origin[1]
    _, nx, ny = charge.shape
    extent = [x0 * 1e3, (x0 + nx * spacing[0]) * 1e3, y0 * 1e3, (y0 + ny * spacing[1]) * 1e3]
    figure, axes = plt.subplots(figsize=(6.0, 4.2))
    if charge.shape[0] == 2:
        share = np.ma.masked_where(empty, charge[0] / np.where(empty, 1.0, total))
        image = axes.imshow(
            share.T, origin="lower", extent=extent, cmap="coolwarm_r", aspect="equal",
            vmin=0.0, vmax=1.0, interpolation="nearest",
        )  # fmt: skip
        figure.colorbar(image, ax=axes, label="share of stack 0 (stack 1: the rest)")
        if min(nx, ny) >= 2 and share.min() < 0.5 < share.max():  # the knit line
            axes.contour(
                share.filled(np.nan).T, levels=[0.5], colors="k", linewidths=1.0,
                origin="lower", extent=extent,
            )  # fmt: skip
    else:
        dominant = np.ma.masked_where(empty, np.argmax(charge, axis=0))
        image = axes.imshow(
            dominant.T, origin="lower", extent=extent, cmap="tab10", aspect="equal",
            vmin=-0.5, vmax=9.5, interpolation="nearest",
        )  # fmt: skip
        figure.colorbar(image, ax=axes, label="stack holding most of the column")
    axes.set(xlabel="x (mm)", ylabel="y (mm)", title=title)
    figure.tight_layout()
    return _save(figure, path)


def plot_press_history(
    path: str | Path, time: np.ndarray, gap: np.ndarray, force: np.ndarray, *, title: str
) -> Path:
    """Press force (kN) and gap (mm) over time (s) of a 3D run."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(6.0, 5.0), sharex=True)
    top.plot(time, force * 1e-3, color="C3")
    top.set(ylabel="force (kN)", title=title)
    bottom.plot(time, gap * 1e3, color="C0")
    bottom.set(xlabel="time (s)", ylabel="gap (mm)")
    for axes in (top, bottom):
        axes.grid(alpha=0.3)
    figure.tight_layout()
    return _save(figure, path)


def plot_bundles_top_view(
    path: str | Path, starts: np.ndarray, ends: np.ndarray, *, title: str
) -> Path:
    """Top view of bundle segments (``starts``, ``ends`` (S, 3) m), coloured by the in-plane
    angle of each segment to the x axis (0 to 90 degrees; 0: along x)."""
    from matplotlib.collections import LineCollection

    vector = ends - starts
    angle = np.degrees(np.arctan2(np.abs(vector[:, 1]), np.abs(vector[:, 0])))
    lines = np.stack([starts[:, :2], ends[:, :2]], axis=1) * 1e3
    figure, axes = plt.subplots(figsize=(6.4, 4.8))
    collection = LineCollection(lines, array=angle, cmap="coolwarm", linewidths=0.8)
    collection.set_clim(0.0, 90.0)
    axes.add_collection(collection)
    if len(lines):
        low, high = lines.reshape(-1, 2).min(axis=0), lines.reshape(-1, 2).max(axis=0)
        pad = 0.03 * max(float(np.max(high - low)), 1e-6)
        axes.set_xlim(low[0] - pad, high[0] + pad)
        axes.set_ylim(low[1] - pad, high[1] + pad)
    axes.set_aspect("equal")
    figure.colorbar(collection, ax=axes, label="angle to x (degrees)")
    axes.set(xlabel="x (mm)", ylabel="y (mm)", title=title)
    figure.tight_layout()
    return _save(figure, path)


def plot_top_maps(
    path: str | Path, origin, spacing, maps: Mapping[str, np.ndarray], *, title: str
) -> Path:
    """Side-by-side top-view maps (each (nx, ny)) on the grid's (x, y) extent."""
    x0, y0 = origin[0], origin[1]
    count = len(maps)
    figure, axes_list = plt.subplots(1, count, figsize=(4.2 * count, 3.8), squeeze=False)
    for axes, (label, values) in zip(axes_list[0], maps.items(), strict=True):
        nx, ny = values.shape
        extent = [x0 * 1e3, (x0 + nx * spacing[0]) * 1e3, y0 * 1e3, (y0 + ny * spacing[1]) * 1e3]
        image = axes.imshow(
            values.T, origin="lower", extent=extent, cmap="viridis", aspect="equal",
            interpolation="nearest",
        )  # fmt: skip
        figure.colorbar(image, ax=axes, label=label, shrink=0.8)
        axes.set(xlabel="x (mm)", ylabel="y (mm)")
    figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def plot_bundle_history(
    path: str | Path,
    time: np.ndarray,
    orientation: np.ndarray,
    *,
    title: str,
    reference: np.ndarray | None = None,
    reference_label: str = "macro model",
) -> Path:
    """Global orientation components A11, A22, A33 of the bundles over time (s), with an
    optional reference (n, 3, 3) at the same times (dashed)."""
    figure, axes = plt.subplots(figsize=(6.4, 4.2))
    for (name, i, j), color in zip(_COMPONENTS[:3], ("C0", "C1", "C2"), strict=True):
        axes.plot(time, orientation[:, i, j], color=color, label=f"{name} bundles")
        if reference is not None:
            axes.plot(
                time, reference[:, i, j], "--", color=color, label=f"{name} {reference_label}"
            )
    axes.set(xlabel="time (s)", ylabel="orientation tensor component", title=title)
    axes.grid(alpha=0.3)
    axes.legend(fontsize="small", ncols=2)
    figure.tight_layout()
    return _save(figure, path)


def plot_patch_curves(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: str | Path, *, stress: bool
) -> Path:
    """Force (N) or nominal stress (MPa, ``stress = True``) against the displacement (mm)
    of the loaded boundary, one line per run (thesis Figs. 6.4, 7.23)."""
    figure, axes = plt.subplots(figsize=(6.0, 4.2))
    scale, label = (1e-6, "nominal stress (MPa)") if stress else (1.0, "force (N)")
    for name, (displacement, value) in curves.items():
        axes.plot(np.asarray(displacement) * 1e3, np.asarray(value) * scale, label=name)
    axes.set_xlabel("displacement (mm)")
    axes.set_ylabel(label)
    axes.grid(alpha=0.3)
    if len(curves) > 1:
        axes.legend()
    figure.tight_layout()
    return _save(figure, path)


def plot_patch_damage(
    positions: np.ndarray,
    cells: np.ndarray,
    fields: Mapping[str, np.ndarray],
    path: str | Path,
    *,
    title: str,
) -> Path:
    """Top view of the deformed patch (x, y in mm), one panel per element field in [0, 1]."""
    from matplotlib.collections import PolyCollection

    figure, axes = plt.subplots(
        len(fields), 1, figsize=(7.0, 2.8 * len(fields)), squeeze=False, sharex=True
    )
    polygons = np.asarray(positions)[np.asarray(cells)][..., :2] * 1e3
    for axis, (name, values) in zip(axes[:, 0], fields.items(), strict=True):
        collection = PolyCollection(polygons, array=np.asarray(values), cmap="inferno",
                                    edgecolors="none")  # fmt: skip
        collection.set_clim(0.0, 1.0)
        axis.add_collection(collection)
        axis.autoscale_view()
        axis.set_aspect("equal")
        axis.set_ylabel("y (mm)")
        figure.colorbar(collection, ax=axis, label=name)
    axes[-1, 0].set_xlabel("x (mm)")
    axes[0, 0].set_title(title)
    figure.tight_layout()
    return _save(figure, path)


#: At most about this many orientation ellipses per side of a top view; finer grids draw
#: every k-th column.
_ELLIPSES_PER_SIDE = 40


def _real_or_nan(name: str, values, shape) -> np.ndarray:
    """``values`` as float64 of ``shape`` (as in :func:`validate.array_shape`) with real
    entries that are finite or NaN (NaN: no SMC); ``ValueError`` naming ``name``."""
    values = validate.array_shape(name, values, shape)
    if values.dtype.kind not in "iuf":
        raise validate.error(f"{name}.dtype", str(values.dtype), "not real numbers", "floats")
    values = np.asarray(values, dtype=np.float64)
    infinite = np.isinf(values)
    if infinite.any():
        index = np.unravel_index(int(np.flatnonzero(infinite)[0]), values.shape)
        label = f"{name}[{', '.join(str(int(i)) for i in index)}]"
        raise validate.error(label, float(values[index]), "not finite", "finite, or NaN: no SMC")
    return values


def plot_orientation_top_view(
    path: str | Path, origin, spacing, A_top: np.ndarray, mask: np.ndarray, *, title: str
) -> Path:
    """Top view of the fiber orientation: maps of A_xx and A_yy and orientation ellipses.

    Parameters
    ----------
    path : PNG file to write (atomically).
    origin : (3,) m, the grid's lower corner (x0, y0, z0); only x0, y0 are used.
    spacing : (3,) m, the cell size (dx, dy, dz) > 0; only dx, dy are used.
    A_top : (nx, ny, 3, 3) orientation tensor of each column, averaged over its thickness
        (the caller weights the average, e.g. by SMC mass). Entries outside ``mask`` are
        not used (NaN is fine there); inside they must be finite.
    mask : (nx, ny) bool, True where the column holds SMC; the rest stays blank.
    title : figure title.

    Three panels, x and y in mm with equal axes: A_xx and A_yy on the cells
    (``pcolormesh`` over the cell edges ``x0 + i dx``) with one colour scale 0..1, and one
    ellipse per column (per k-th column in x and y, k = ceil(max(nx, ny) / 40), when the
    grid is finer) from :func:`smcsim.orientation.orientation_ellipse`: semi-axes
    proportional to the in-plane eigenvalues, the major one along the principal in-plane
    direction. An eigenvalue of 1 (all fibers along one direction) gives a semi-axis of
    0.45 times the spacing of the ellipses, so neighbours never overlap; planar isotropic
    columns are circles of half that radius. The ellipse panel shades the columns with SMC
    light grey, so the part's outline shows; the rest stays white in every panel.

    Raises
    ------
    ValueError naming the argument for wrong shapes (nx, ny >= 1), a non-boolean
    ``mask``, a spacing that is not > 0 or a non-finite tensor inside ``mask``.
    """
    from matplotlib.collections import EllipseCollection

    # here, not at the top: importing smcsim.orientation loads numba and scipy.spatial
    from smcsim.orientation.principal import orientation_ellipse

    origin = validate.finite_array("origin", origin, (3,), unit="m")
    spacing = validate.positive("spacing", validate.array_shape("spacing", spacing, (3,)), "m")
    A_top = validate.array_shape("A_top", A_top, ("nx", "ny", 3, 3))
    nx, ny = A_top.shape[:2]
    if nx == 0 or ny == 0:
        raise validate.error("A_top.shape", A_top.shape, "no columns", "nx, ny >= 1")
    mask = validate.array_shape("mask", mask, (nx, ny))
    if mask.dtype != np.bool_:
        raise validate.error("mask.dtype", str(mask.dtype), "not boolean", "bool")
    if A_top.dtype.kind not in "iuf":
        raise validate.error("A_top.dtype", str(A_top.dtype), "not real numbers", "floats")
    A_top = np.asarray(A_top, dtype=np.float64)
    bad = mask[:, :, None, None] & ~np.isfinite(A_top)
    if bad.any():
        index = np.unravel_index(int(np.flatnonzero(bad)[0]), A_top.shape)
        raise validate.error(
            f"A_top[{', '.join(str(int(i)) for i in index)}]", float(A_top[index]),
            "not finite inside mask", "finite where mask is True",
        )  # fmt: skip
    # Only columns with SMC count; the others become NaN (blank in every panel).
    A_top = np.where(mask[:, :, None, None], A_top, np.nan)
    x_edges = (origin[0] + spacing[0] * np.arange(nx + 1)) * 1e3
    y_edges = (origin[1] + spacing[1] * np.arange(ny + 1)) * 1e3
    figure, panels = plt.subplots(1, 3, figsize=(15.0, 4.8), layout="constrained")
    for panel, (name, i) in zip(panels[:2], (("A_xx", 0), ("A_yy", 1)), strict=True):
        mesh = panel.pcolormesh(
            x_edges, y_edges, np.ma.masked_invalid(A_top[:, :, i, i].T), cmap="viridis",
            vmin=0.0, vmax=1.0, shading="flat",
        )  # fmt: skip
        panel.set_title(name)
    figure.colorbar(mesh, ax=list(panels[:2]), label="orientation tensor component", shrink=0.7)
    # Ellipses: every k-th column, starting half a stride in so that they sit centred.
    stride = max(1, int(np.ceil(max(nx, ny) / _ELLIPSES_PER_SIDE)))
    i = np.arange(stride // 2, nx, stride)
    j = np.arange(stride // 2, ny, stride)
    semi_axes, angle = orientation_ellipse(A_top[np.ix_(i, j)])  # (ni, nj, 2), (ni, nj)
    centres_x = (origin[0] + spacing[0] * (i + 0.5)) * 1e3
    centres_y = (origin[1] + spacing[1] * (j + 0.5)) * 1e3
    centres = np.stack(np.meshgrid(centres_x, centres_y, indexing="ij"), axis=-1)
    shown = mask[np.ix_(i, j)]
    scale = 0.45 * stride * min(spacing[0], spacing[1]) * 1e3  # mm per unit eigenvalue
    ellipses = panels[2]
    ellipses.pcolormesh(
        x_edges, y_edges, np.ma.masked_where(~mask.T, np.ones((ny, nx))), cmap="Greys",
        vmin=0.0, vmax=8.0, shading="flat",
    )  # fmt: skip
    collection = EllipseCollection(
        widths=2.0 * scale * semi_axes[shown][:, 0],  # full axis lengths in mm
        heights=2.0 * scale * semi_axes[shown][:, 1],
        angles=np.degrees(angle[shown]),
        units="xy",
        offsets=centres[shown],
        offset_transform=ellipses.transData,
        facecolors="C0",
        edgecolors="k",
        linewidths=0.6,
        alpha=0.8,
    )
    ellipses.add_collection(collection)
    ellipses.set_title("orientation ellipses (in-plane eigenvalues)")
    if not mask.any():
        for panel in panels:
            panel.text(0.5, 0.5, "no SMC", ha="center", va="center", transform=panel.transAxes)
    for panel in panels:
        panel.set_xlim(x_edges[0], x_edges[-1])
        panel.set_ylim(y_edges[0], y_edges[-1])
        panel.set_aspect("equal")
        panel.set(xlabel="x (mm)", ylabel="y (mm)")
    figure.suptitle(title)
    return _save(figure, path)


def plot_orientation_through_thickness(
    path: str | Path, z: np.ndarray, A_columns: np.ndarray, labels, *, title: str
) -> Path:
    """Orientation through the thickness at sensor columns: A_xx, A_yy, A_zz and A_xy
    against the height z in mm, one panel per sensor (at most four panels a row).

    Parameters
    ----------
    path : PNG file to write (atomically).
    z : (nz,) m, increasing cell-centre heights of the grid's levels.
    A_columns : (n_sensors, nz, 3, 3) orientation tensor per sensor column and level, NaN
        where the level holds no SMC (a gap in the line); n_sensors >= 1.
    labels : n_sensors texts, the panel titles (e.g. the sensor name and its x, y).
    title : figure title.

    The component is on the horizontal axis (-0.5 to 1; A_xy lies in [-1/2, 1/2] and the
    diagonal in [0, 1]) and z on the vertical one, as the thickness direction is vertical
    in the mold; panels share both axes. A column without SMC reads "no SMC".

    Raises
    ------
    ValueError naming the argument for wrong shapes, ``z`` not increasing, no sensors,
    the wrong number of labels or infinite entries in ``A_columns``.
    """
    z = validate.increasing("z", z, "m")
    if len(z) == 0:
        raise validate.error("z.shape", z.shape, "no levels", "(nz,) with nz >= 1")
    A_columns = _real_or_nan("A_columns", A_columns, ("n_sensors", len(z), 3, 3))
    count = A_columns.shape[0]
    if count == 0:
        raise validate.error("A_columns.shape", A_columns.shape, "no sensors", ">= 1 sensor")
    labels = [str(label) for label in labels]
    if len(labels) != count:
        raise validate.error(
            "len(labels)", len(labels), "not one label per sensor", f"{count} (A_columns)"
        )
    columns = min(count, 4)
    rows = -(-count // columns)
    figure, panels = plt.subplots(
        rows, columns, figsize=(3.4 * columns, 3.6 * rows), sharex=True, sharey=True,
        squeeze=False, layout="constrained",
    )  # fmt: skip
    heights = z * 1e3  # mm
    # Axis limits: the cell faces half a step outside the first and the last centre.
    below = 0.5 * (heights[1] - heights[0]) if len(z) > 1 else 0.5
    above = 0.5 * (heights[-1] - heights[-2]) if len(z) > 1 else 0.5
    components = (("A_xx", 0, 0), ("A_yy", 1, 1), ("A_zz", 2, 2), ("A_xy", 0, 1))
    for panel, label, A in zip(panels.ravel(), labels, A_columns, strict=False):
        for (name, i, j), color in zip(components, ("C0", "C1", "C2", "C3"), strict=True):
            panel.plot(A[:, i, j], heights, ".-", color=color, label=name)
        if np.isnan(A).any(axis=(1, 2)).all():
            panel.text(0.5, 0.5, "no SMC", ha="center", va="center", transform=panel.transAxes)
        panel.axvline(0.0, color="0.6", linewidth=0.6)
        panel.set_title(label, fontsize="medium")
        panel.grid(alpha=0.3)
    for panel in panels.ravel()[count:]:  # the unused end of the last row
        panel.set_visible(False)
        panels[-2, list(panels[-1]).index(panel)].xaxis.set_tick_params(labelbottom=True)
    panels[0, 0].set_xlim(-0.5, 1.0)
    panels[0, 0].set_ylim(heights[0] - below, heights[-1] + above)
    panels[0, 0].legend(fontsize="small")
    figure.supxlabel("orientation tensor component")
    figure.supylabel("z (mm)")
    figure.suptitle(title)
    return _save(figure, path)
