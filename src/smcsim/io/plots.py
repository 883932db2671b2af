"""Plots of results (matplotlib, written as PNG without a display)."""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smcsim.io.writers import atomic_write_bytes

__all__ = [
    "plot_bundle_history",
    "plot_bundles_top_view",
    "plot_charge_top_view",
    "plot_fill_top_view",
    "plot_orientation_comparison",
    "plot_orientation_history",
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
