"""Friction fit (thesis 7.1.4, Figs. 7.7 - 7.9): the mold friction law from press rheometer
runs with the 1D press model :func:`smcsim.rheometer.model.simulate`.

Data: per run (one or more coverages, told apart by the run column) the time, gap and force
of the press and the pressures of the sensors along the centre line. Each run is
simulated with the model smcsim runs (no copy): the mold ``length x width`` of the config,
a stack of ``coverage * length`` and thickness ``h0`` (``initial_gap``), a rigid press
that follows the measured gap (a :class:`smcsim.press.PressProfile` of the measured gaps
and closing speeds ``-dh/dt``) from the first row to the last, an isothermal Newtonian
paste of ``viscosity`` (fibers and orientation off), the linear equation of state of
``bulk_modulus`` and the friction law of the config (:mod:`smcsim.rheology.friction`:
``hydrodynamic`` tau = lambda |v|, ``constant`` tau = tau0, ``transition`` tau0 to
lambda |v|^m; a weakening blend is solved with its monotone relaxation, as in every run).
The model's force (4.44) and sensor readings ``-sigma_zz`` (0 before the front reaches a
sensor) are interpolated to the measured times.

Residual ``(m,)``: ``(F_model - F) / w_F`` over all rows of all runs, then
``(p_model - p) / w_p`` over all rows and used sensors, ``w_F`` (N) and ``w_p`` (Pa) the
config's weights (their noise levels; no sensors: the force alone).

Force alone does not separate friction from the SMC's own behaviour (thesis 7.1.4, "the
compression force is a holistic measure"): fitting lambda with a parameter of the SMC
(the paste viscosity or the bulk modulus), the force-only fit correlates the two closely.
:attr:`FrictionFit.force_only` holds the correlation and standard errors the force rows
alone give at the optimum (from the Jacobian's force rows), next to those of the whole
fit. Measured (tests/test_characterization_friction.py: 75 % coverage, 12 cells, 0.05 s
steps, lambda = 3 MN s/m^3, bulk modulus 190 MPa, 1 % noise): the correlation of lambda and
the bulk modulus is -0.993 from force alone and -0.91 with the ten sensors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smcsim.characterization.config import FrictionConfig
from smcsim.characterization.data import DataError, Table
from smcsim.characterization.fitting import FitResult, Parameter, fit
from smcsim.press import Press, PressProfile
from smcsim.rheology.eos import LinearEOS
from smcsim.rheology.friction import friction_law
from smcsim.rheology.paste import NewtonianViscosity
from smcsim.rheometer.model import RheometerError, RheometerSetup, simulate

__all__ = ["LAW_PARAMETERS", "FrictionFit", "RunData", "fit_friction", "run_model"]

#: The friction parameters each law uses (the others are not fitted).
LAW_PARAMETERS = {
    "hydrodynamic": ("coefficient",),
    "constant": ("sticking_stress",),
    "transition": ("sticking_stress", "coefficient", "exponent", "transition_speed"),
}
MATERIAL_PARAMETERS = ("viscosity", "bulk_modulus")
UNITS = {
    "coefficient": "Pa s/m",
    "sticking_stress": "Pa",
    "exponent": "-",
    "transition_speed": "m/s",
    "viscosity": "Pa s",
    "bulk_modulus": "Pa",
}


@dataclass
class RunData:
    """One measured run: ``run`` number, ``coverage``, ``initial_gap`` h0 (m), the rows'
    ``time`` (s, from the run's first row), ``gap`` (m), ``force`` (N) ``(n,)`` and the
    ``pressures`` ``(n, k)`` (Pa) of the used sensors."""

    run: int
    coverage: float
    initial_gap: float
    time: np.ndarray
    gap: np.ndarray
    force: np.ndarray
    pressures: np.ndarray


def law_of(law: str, values: dict[str, float], form: str = "blend"):
    """The friction law ``law`` with the parameters of ``values`` (SI)."""
    if law == "hydrodynamic":
        return friction_law("hydrodynamic", coefficient=values["coefficient"])
    if law == "constant":
        return friction_law("constant", stress=values["sticking_stress"])
    return friction_law(
        "transition",
        sticking_stress=values["sticking_stress"],
        coefficient=values["coefficient"],
        exponent=values["exponent"],
        transition_speed=values["transition_speed"],
        form=form,
    )


def run_setup(
    run: RunData,
    values: dict[str, float],
    *,
    law: str,
    length: float,
    width: float,
    sensors: tuple[float, ...],
    density: float = 1900.0,
    cells: int = 20,
    time_step: float = 0.02,
    form: str = "blend",
) -> RheometerSetup:
    """The :class:`RheometerSetup` of ``run`` with the parameters ``values`` (module
    docstring): the press follows the measured gap, closing speed ``-dh/dt``."""
    speed = np.maximum(-np.gradient(run.gap, run.time), 0.0)
    return RheometerSetup(
        mold_length=length,
        width=width,
        stack_length=run.coverage * length,
        initial_gap=run.initial_gap,
        press=Press(profile=PressProfile(gaps=tuple(run.gap), speeds=tuple(speed))),
        density=density,
        viscosity=NewtonianViscosity(viscosity=values["viscosity"]),
        eos=LinearEOS(bulk_modulus=values["bulk_modulus"]),
        friction=law_of(law, values, form),
        orientation_model=None,
        sensors=sensors,
        cells=cells,
        time_step=time_step,
        final_gap=float(run.gap[-1]),
    )


def run_model(setup: RheometerSetup, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Force (N) ``(n,)`` and sensor pressures (Pa) ``(n, k)`` of the 1D model ``setup`` at
    ``times`` (s from the start; the model's last row beyond its end)."""
    history = simulate(setup)
    t = history.column("time_s")
    force = np.interp(times, t, history.column("force_N"))
    readings = history.sensors()
    pressures = np.zeros((times.size, readings.shape[1]))
    for j in range(readings.shape[1]):
        pressures[:, j] = np.interp(times, t, readings[:, j])
    return force, pressures


@dataclass
class FrictionFit:
    """The friction fit: ``result``; ``runs`` (:class:`RunData`), the ``sensor_names`` and
    ``positions`` (m) used; ``model_force`` and ``model_pressures`` per run at the
    optimum; ``force_only`` (the correlation matrix and standard errors the force rows give
    alone, in the order of ``result.fitted``); ``study`` (candidate value -> per run
    ``(force, pressures)``) of ``config.study``; ``config``."""

    result: FitResult
    runs: list[RunData]
    sensor_names: list[str]
    positions: tuple[float, ...]
    model_force: list[np.ndarray]
    model_pressures: list[np.ndarray]
    force_only: dict
    config: FrictionConfig
    study: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    kind: str = "friction"

    def material(self) -> dict:
        """The case tables: ``friction`` (the fitted law) and, for ``material``, the paste
        viscosity and equation of state the fit used."""
        v = self.result.values
        law = law_of(self.config.law, v, self.config.setup.form)
        return {
            "friction": law.model_dump(exclude={"relaxed"}),
            "viscosity": {"model": "newtonian", "viscosity": v["viscosity"]},
            "eos": {"model": "linear", "bulk_modulus": v["bulk_modulus"]},
        }

    def material_text(self, header: str) -> str:
        """``material.toml``: ``[friction]`` (the case's top-level table) and
        ``[material.viscosity]``, ``[material.eos]``."""
        from smcsim.characterization.report import material_toml

        tables = self.material()
        header = header.replace("into the [material] table", "into the case ([friction] as it is)")
        friction = material_toml({"friction": tables.pop("friction")}, header)
        friction = friction.replace("[material]\n\n[material.friction]", "[friction]")
        rest = material_toml(tables, "paste viscosity and equation of state the fit used")
        return friction + "\n" + rest

    def summary(self) -> dict:
        """Kind-specific entries of ``fit.json``: law, runs, sensors, the force-only
        correlation, rms residuals, the study."""
        force_residual = np.concatenate(
            [m - r.force for m, r in zip(self.model_force, self.runs, strict=True)]
        )
        pressure_residual = np.concatenate(
            [
                (m - r.pressures).ravel()
                for m, r in zip(self.model_pressures, self.runs, strict=True)
            ]
        )
        return {
            "law": self.config.law,
            "runs": [
                {
                    "run": r.run,
                    "coverage": r.coverage,
                    "initial_gap_m": r.initial_gap,
                    "rows": int(r.time.size),
                }
                for r in self.runs
            ],
            "sensors": dict(zip(self.sensor_names, self.positions, strict=True)),
            "weights": {
                "force_N": self.config.weights.force,
                "pressure_Pa": self.config.weights.pressure,
            },
            "force_only": self.force_only,
            "rms_force_residual_N": float(np.sqrt(np.mean(force_residual**2))),
            "rms_pressure_residual_Pa": (
                float(np.sqrt(np.mean(pressure_residual**2))) if pressure_residual.size else None
            ),
            "study": (
                None
                if self.config.study is None
                else {
                    "parameter": self.config.study.parameter,
                    "values": list(self.study),
                    "rms_force_residual_N": [
                        float(np.sqrt(np.mean((f - self._study_run().force) ** 2)))
                        for f, _ in self.study.values()
                    ],
                }
            ),
        }

    def _study_run(self) -> RunData:
        number = self.config.study.run if self.config.study.run is not None else self.runs[0].run
        return next(r for r in self.runs if r.run == number)

    def plot(self, folder: Path) -> list[Path]:
        from smcsim.characterization.report import plot_friction, plot_friction_study

        paths = [plot_friction(self, folder / "friction.png")]
        if self.study:
            paths.append(plot_friction_study(self, folder / "friction_study.png"))
        return paths


def _runs(table: Table, config: FrictionConfig, used: list[str]) -> list[RunData]:
    c = config.columns
    known = [c.time, c.gap, c.force, *config.sensors]
    has_run = c.run is not None and c.run in table.columns
    if has_run:
        known.append(c.run)
    table.check_known(known)
    time = table.column(c.time, "time")
    gap = table.column(c.gap, "length")
    force = table.column(c.force, "force")
    pressures = np.zeros((time.size, len(used)))
    for j, name in enumerate(used):
        pressures[:, j] = table.column(name, "pressure")
    numbers = table.column(c.run, "dimensionless") if has_run else np.ones(time.size)
    runs = []
    for run in config.runs:
        rows = np.flatnonzero(numbers == run.run)
        if rows.size < 3:
            raise DataError(
                f"{table.path}: column {c.run!r}: run {run.run} has {rows.size} rows (expected "
                "at least 3)"
            )
        t = time[rows]
        if np.any(np.diff(t) <= 0.0):
            k = rows[int(np.argmax(np.diff(t) <= 0.0)) + 1]
            raise DataError(
                f"{table.path}: column {c.time!r}, row {table.line(k)}: time does not increase "
                f"within run {run.run} (expected strictly increasing time)"
            )
        h = gap[rows]
        if np.any(np.diff(h) >= 0.0) or np.any(h <= 0.0):
            k = (
                rows[int(np.argmax(np.diff(h) >= 0.0)) + 1]
                if np.any(np.diff(h) >= 0.0)
                else rows[0]
            )
            raise DataError(
                f"{table.path}: column {c.gap!r}, row {table.line(k)}: gap {float(gap[k])!r} m "
                f"does not decrease within run {run.run} (expected a closing mold, gap > 0)"
            )
        h0 = run.initial_gap if run.initial_gap is not None else float(h[0])
        if h[-1] >= h0:
            raise DataError(
                f"{table.path}: column {c.gap!r}: run {run.run} ends at {float(h[-1])!r} m, not "
                f"below initial_gap = {h0!r} m (expected a closing mold)"
            )
        runs.append(RunData(run.run, run.coverage, h0, t - t[0], h, force[rows], pressures[rows]))
    return runs


def _force_only(jacobian: np.ndarray, residual: np.ndarray, n_force: int, names: list[str]) -> dict:
    """Correlation and standard errors of the force rows alone (``jacobian (m, n)`` of the
    residual in the fitted parameters, SI)."""
    J, r = jacobian[:n_force], residual[:n_force]
    n = J.shape[1]
    variance = float(np.sum(r**2) / (n_force - n)) if n_force > n else float("nan")
    try:
        C = variance * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        C = np.full((n, n), np.nan)
    errors = np.sqrt(np.abs(np.diag(C)))
    with np.errstate(invalid="ignore", divide="ignore"):
        R = C / np.outer(errors, errors)
    return {
        "parameters": names,
        "correlation": [[float(x) if np.isfinite(x) else None for x in row] for row in R],
        "standard_errors": {k: float(e) for k, e in zip(names, errors, strict=True)},
    }


def fit_friction(table: Table, config: FrictionConfig) -> FrictionFit:
    """Fit the friction law (module docstring) to the runs of ``table``."""
    used = [n for n in config.sensors if n not in config.exclude]
    positions = tuple(float(config.sensors[n]) for n in used)
    runs = _runs(table, config, used)
    s, w = config.setup, config.weights
    active = set(LAW_PARAMETERS[config.law]) | set(MATERIAL_PARAMETERS)
    parameters = [getattr(config.parameters, name).parameter(name, UNITS[name]) for name in UNITS]
    parameters = [
        p if p.name in active else Parameter(p.name, p.value, p.lower, p.upper, False, p.unit)
        for p in parameters
    ]
    options = dict(
        law=config.law,
        length=config.mold.length,
        width=config.mold.width,
        sensors=positions,
        density=s.density,
        cells=s.cells,
        time_step=s.time_step,
        form=s.form,
    )

    def model(values: dict[str, float]):
        return [run_model(run_setup(run, values, **options), run.time) for run in runs]

    def residual_of(outputs) -> np.ndarray:
        force = [(f - r.force) / w.force for (f, _), r in zip(outputs, runs, strict=True)]
        pressure = [
            ((p - r.pressures) / w.pressure).ravel()
            for (_, p), r in zip(outputs, runs, strict=True)
        ]
        return np.concatenate(force + pressure)

    def residual(values: dict[str, float]) -> np.ndarray:
        try:
            return residual_of(model(values))
        except RheometerError:
            # a trial the solver cannot step: a large residual turns the search back
            return np.full(sum(r.time.size * (1 + len(used)) for r in runs), 1e6)

    o = config.fit
    result = fit(
        residual,
        parameters,
        loss=o.loss,
        f_scale=o.f_scale,
        max_evaluations=o.max_evaluations,
        diff_step=s.diff_step,
    )
    outputs = model(result.values)
    base = residual_of(outputs)
    columns = []
    for name in result.fitted:
        step = s.diff_step * max(abs(result.values[name]), 1e-300)
        shifted = dict(result.values) | {name: result.values[name] + step}
        columns.append((residual_of(model(shifted)) - base) / step)
    jacobian = np.stack(columns, 1)
    n_force = sum(r.time.size for r in runs)
    force_only = _force_only(jacobian, base, n_force, result.fitted)
    study = {}
    if config.study is not None:
        fit_ = FrictionFit(result, runs, used, positions, [], [], force_only, config)
        run = fit_._study_run()
        for value in config.study.values:
            values = dict(result.values) | {config.study.parameter: float(value)}
            study[float(value)] = run_model(run_setup(run, values, **options), run.time)
    return FrictionFit(
        result,
        runs,
        used,
        positions,
        [f for f, _ in outputs],
        [p for _, p in outputs],
        force_only,
        config,
        study,
    )
