"""Outputs of a fit: ``fit.json``, ``material.toml`` and the plots (measured as markers,
fitted as lines, a residual panel), all written atomically
(:mod:`smcsim.io.writers`)."""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smcsim import __version__
from smcsim.characterization.data import Table
from smcsim.io.writers import atomic_write_bytes, atomic_write_text, write_json

__all__ = [
    "fit_json",
    "material_toml",
    "plot_compaction",
    "plot_friction",
    "plot_friction_study",
    "plot_heat",
    "plot_viscosity",
    "write_outputs",
]


def _save(figure, path: Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=130)
    plt.close(figure)
    return atomic_write_bytes(path, buffer.getvalue())


def _number(value: float) -> str:
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return _number(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def material_toml(material: dict, header: str) -> str:
    """``[material]`` and its sub-tables as TOML text, preceded by ``header`` comments."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    scalars = {k: v for k, v in material.items() if not isinstance(v, dict)}
    lines += ["", "[material]"] + [f"{k} = {_toml_value(v)}" for k, v in scalars.items()]
    for name, table in material.items():
        if isinstance(table, dict):
            lines += ["", f"[material.{name}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def fit_json(result, table: Table, config_path: str | None) -> dict:
    """The contents of ``fit.json``: the kind, every parameter (value, standard error,
    unit, fitted, at bound), the correlation matrix of the fitted ones, the residual norm,
    the number of points, convergence, the data file and its digest, the warnings and the
    kind's own entries."""
    r = result.result
    correlation = np.where(np.isfinite(r.correlation), r.correlation, np.nan)
    return {
        "kind": result.kind,
        "smcsim_version": __version__,
        "data": {"path": table.path, "digest": table.digest, "rows": table.rows},
        "config": config_path,
        "parameters": r.parameters_json(),
        "correlation": {
            "parameters": r.fitted,
            "matrix": [
                [None if not np.isfinite(x) else float(x) for x in row] for row in correlation
            ],
        },
        "residual_norm": r.residual_norm,
        "points": r.points,
        "loss": r.loss,
        "converged": r.converged,
        "status": r.status,
        "message": r.message,
        "evaluations": r.evaluations,
        "warnings": r.warnings(),
        **result.summary(),
    }


def write_outputs(result, table: Table, out: str | Path, config_path: str | None) -> list[Path]:
    """Write ``fit.json``, ``material.toml`` and ``plots/*.png`` of ``result`` (a kind's
    fit) into the folder ``out``; returns the paths written."""
    out = Path(out)
    paths = [write_json(out / "fit.json", fit_json(result, table, config_path))]
    header = (
        f"smcsim fit {result.kind}: fitted to {table.path} ({table.digest})\n"
        "paste the tables below into the [material] table of a case"
    )
    if hasattr(result, "material_text"):
        text = result.material_text(header)
    else:
        text = material_toml(result.material(), header)
    paths.append(atomic_write_text(out / "material.toml", text))
    paths += result.plot(out / "plots")
    return paths


# -- plots ------------------------------------------------------------------------------------


def _figure(rows: tuple[int, int] = (3, 1)):
    figure, (top, bottom) = plt.subplots(
        2, 1, figsize=(7.0, 6.5), sharex=True, gridspec_kw={"height_ratios": rows}
    )
    return figure, top, bottom


def plot_heat(fit, path: Path) -> Path:
    """Thesis Fig. 7.2: measured temperatures (markers) and the fit (lines) per sensor in
    C over time, excluded sensors in grey; residuals below."""
    figure, top, bottom = _figure()
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(fit.sensors)))
    every = max(1, fit.times.size // 40)
    for j, (name, used) in enumerate(zip(fit.sensors, fit.used, strict=True)):
        colour = colours[j] if used else "0.6"
        label = name if used else f"{name} (excluded)"
        top.plot(
            fit.times[::every],
            fit.measured[::every, j] - 273.15,
            "o",
            ms=3,
            color=colour,
            alpha=0.6,
        )
        top.plot(fit.times, fit.fitted[:, j] - 273.15, "-", color=colour, label=label)
        if used:
            bottom.plot(fit.times, fit.measured[:, j] - fit.fitted[:, j], ".", ms=2, color=colour)
    v = fit.result.values
    top.set_title(
        f"heat: kappa = {v['conductivity']:.4g} W/(m K), k_T = {v['gap_conductance']:.4g} W/(m^2 K)"
    )
    top.set_ylabel("Temperature T in °C")
    top.legend(fontsize=7, ncol=2)
    bottom.axhline(0.0, color="k", lw=0.6)
    bottom.set_ylabel("measured - fitted in K")
    bottom.set_xlabel("Time t in s")
    figure.tight_layout()
    return _save(figure, path)


def plot_viscosity(fit, path: Path) -> Path:
    """Thesis Fig. 7.3: viscosity in kPa s over the shear rate (log-log) per temperature,
    measured as markers, the Cross-WLF fit as lines; relative residuals below."""
    figure, top, bottom = _figure()
    colours = plt.cm.plasma(np.linspace(0.0, 0.8, fit.group_temperatures.size))
    for g, T in enumerate(fit.group_temperatures):
        mine = fit.groups == g
        rate = fit.shear_rate[mine]
        top.loglog(rate, fit.viscosity[mine] / 1e3, "o", ms=4, color=colours[g], alpha=0.6)
        line = np.geomspace(rate.min(), rate.max(), 100)
        top.loglog(
            line,
            fit.model(np.full_like(line, T), line) / 1e3,
            "-",
            color=colours[g],
            label=f"{T - 273.15:.0f} °C",
        )
        bottom.semilogx(
            rate, fit.viscosity[mine] / fit.fitted[mine] - 1.0, "o", ms=3, color=colours[g]
        )
    top.set_title(f"paste viscosity: Cross-WLF, {fit.config.error} error")
    top.set_ylabel("Viscosity eta in kPa s")
    top.legend(fontsize=8)
    bottom.axhline(0.0, color="k", lw=0.6)
    bottom.set_ylabel("measured / fitted - 1")
    bottom.set_xlabel("Shear rate in 1/s")
    figure.tight_layout()
    return _save(figure, path)


def plot_compaction(fit, path: Path) -> Path:
    """Thesis Fig. 7.5: pressure in bar over the gap (mm; the whole record in grey, the
    loading branch as markers, the fit as a line) and over the Hencky strain with the table
    points; force residuals below."""
    figure, axes = plt.subplots(
        2, 2, figsize=(10.0, 6.5), sharex="col", gridspec_kw={"height_ratios": (3, 1)}
    )
    (gap_ax, strain_ax), (gap_res, strain_res) = axes
    bar = 1e5 * fit.area
    gap_ax.plot(
        fit.all_gap * 1e3, fit.all_force / bar, "-", color="0.7", lw=0.8, label="whole record"
    )
    gap_ax.plot(fit.gap * 1e3, fit.force / bar, "o", ms=3, alpha=0.6, label="loading branch")
    gap_ax.plot(fit.gap * 1e3, fit.fitted / bar, "-", color="C3", label="fit")
    gap_ax.set_ylabel("Pressure F / A in bar")
    gap_ax.legend(fontsize=8)
    measured_p = fit.force / fit.area + fit.normal_viscosity * fit.rate
    strain_ax.plot(fit.strain, measured_p / 1e5, "o", ms=3, alpha=0.6, label="measured p")
    strain_ax.plot(
        fit.eos.strains, np.asarray(fit.eos.pressures) / 1e5, "s-", color="C3", label="table p(de)"
    )
    strain_ax.set_ylabel("Pressure p in bar")
    strain_ax.legend(fontsize=8)
    residual = (fit.force - fit.fitted) / bar
    for ax, x in ((gap_res, fit.gap * 1e3), (strain_res, fit.strain)):
        ax.plot(x, residual, ".", ms=3)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel("measured - fitted in bar")
    gap_res.set_xlabel("Gap h in mm")
    strain_res.set_xlabel("Hencky strain de")
    figure.suptitle("compaction: equation of state p(de)")
    figure.tight_layout()
    return _save(figure, path)


def _pressure_lines(ax, time, measured, model, names, every):
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(names), 1)))
    for j, name in enumerate(names):
        ax.plot(time[::every], measured[::every, j] / 1e5, "o", ms=3, alpha=0.45, color=colours[j])
        ax.plot(time, model[:, j] / 1e5, "-", color=colours[j], label=name)


def plot_friction(fit, path: Path) -> Path:
    """Thesis Figs. 7.7 - 7.9 (the fit): per run, the force in MN over time (measured as
    markers, the fit as a line) and the sensor pressures in bar; force residuals below."""
    runs = fit.runs
    figure, axes = plt.subplots(
        2,
        len(runs) * (2 if fit.sensor_names else 1),
        figsize=(6.0 * len(runs) * 1.6, 6.5),
        squeeze=False,
        gridspec_kw={"height_ratios": (3, 1)},
    )
    columns = 2 if fit.sensor_names else 1
    for k, run in enumerate(runs):
        every = max(1, run.time.size // 40)
        top, bottom = axes[0, columns * k], axes[1, columns * k]
        top.plot(
            run.time[::every], run.force[::every] / 1e6, "o", ms=3, alpha=0.6, label="measured"
        )
        top.plot(run.time, fit.model_force[k] / 1e6, "-", color="C3", label="fit")
        top.set_title(f"run {run.run}: {100 * run.coverage:.0f} % coverage")
        top.set_ylabel("Compression force in MN")
        top.legend(fontsize=8)
        bottom.plot(run.time, (run.force - fit.model_force[k]) / 1e6, ".", ms=3)
        bottom.axhline(0.0, color="k", lw=0.6)
        bottom.set_ylabel("measured - fitted in MN")
        bottom.set_xlabel("Time t in s")
        if fit.sensor_names:
            ax = axes[0, columns * k + 1]
            _pressure_lines(
                ax, run.time, run.pressures, fit.model_pressures[k], fit.sensor_names, every
            )
            ax.set_ylabel("Pressure in bar")
            ax.legend(fontsize=6, ncol=2)
            res = axes[1, columns * k + 1]
            res.plot(run.time, (run.pressures - fit.model_pressures[k]) / 1e5, ".", ms=2)
            res.axhline(0.0, color="k", lw=0.6)
            res.set_ylabel("measured - fitted in bar")
            res.set_xlabel("Time t in s")
    figure.suptitle(f"friction: {fit.config.law} law")
    figure.tight_layout()
    return _save(figure, path)


def plot_friction_study(fit, path: Path) -> Path:
    """Thesis Figs. 7.7 - 7.9 (the parametric study): the force in MN of every candidate
    value (lines) beside the measured force (markers), then one panel per candidate value
    with the sensor pressures in bar (model lines, measured markers; the force where no
    sensor is used)."""
    run = fit._study_run()
    name = fit.config.study.parameter
    unit = fit.result.units.get(name, "")
    count = len(fit.study) + 1
    columns = min(count, 3)
    rows = -(-count // columns)
    figure, axes = plt.subplots(
        rows, columns, figsize=(4.6 * columns, 3.6 * rows), squeeze=False, sharex=True
    )
    every = max(1, run.time.size // 40)
    first = axes[0, 0]
    first.plot(
        run.time[::every], run.force[::every] / 1e6, "o", ms=3, color="0.5", label="measured"
    )
    colours = plt.cm.plasma(np.linspace(0.0, 0.8, len(fit.study)))
    for colour, (value, (force, _)) in zip(colours, fit.study.items(), strict=True):
        first.plot(run.time, force / 1e6, "-", color=colour, label=f"{value:.3g} {unit}")
    first.set_ylabel("Compression force in MN")
    first.set_title(f"run {run.run}: {100 * run.coverage:.0f} % coverage")
    first.legend(fontsize=7)
    for index, (value, (force, pressures)) in enumerate(fit.study.items(), start=1):
        ax = axes.flat[index]
        if fit.sensor_names:
            _pressure_lines(ax, run.time, run.pressures, pressures, fit.sensor_names, every)
            ax.set_ylabel("Pressure in bar")
        else:
            ax.plot(run.time[::every], run.force[::every] / 1e6, "o", ms=3, color="0.5")
            ax.plot(run.time, force / 1e6, "-", color="C3")
            ax.set_ylabel("Compression force in MN")
        ax.set_title(f"{name} = {value:.3g} {unit}")
    for ax in axes.flat[count:]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("Time t in s")
    figure.suptitle("friction: parametric study, model (lines) and experiment (markers)")
    figure.tight_layout()
    return _save(figure, path)
