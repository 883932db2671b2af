"""UD patch fit (thesis 7.2): the matrix shear properties of the patch model from
bias-extension force-displacement curves.

Model: the membrane model smcsim runs for a patch case (no copy):
:class:`smcsim.simulation.patch.PatchRunModel` of a patch case, by default the built-in
``patch_bias_extension`` (160 x 80 mm ply, carbon at 45 degrees, clamps along the rovings,
thesis 7.2.4), stepped to the run's end without writing outputs. Per measured run (told
apart by the run column) the moving boundaries of the case (those with a nonzero
``motion``) keep their direction and travel at the run's crosshead ``speed`` to the run's
largest measured displacement in ``setup.steps`` equal steps; the reaction force of the
reported boundary (the case's ``[history] boundary``) is interpolated to the measured
displacements. ``setup.element_size`` replaces the case's mesh size, ``[material]``
(a partial patch material table) is merged into the case's material.

Fitted: the matrix ``shear_modulus`` G_M (Pa) and ``viscosity`` eta_M (Pa s) at the test
temperature (the case's ``temperature``, 20 C or 80 C: the material gives each matrix
property as a (20 C, 80 C) pair; the fit sets the entry of that temperature and keeps the
other). The matrix damage is not fitted: the curves should end before the matrix damage
starts (``fit.json`` reports the largest matrix damage the fitted model reaches; the
shear strength and fracture energy then do not enter). In a bias-extension test the
elastic matrix shear gives a force that grows with the displacement, the viscous stress
one of the shear rate, nearly constant along a constant-speed ramp, so one curve separates
G_M and eta_M and curves at two speeds separate them better.

Residual ``(m,)``: ``(F_model - F) / w_F`` over all rows of all runs, ``w_F`` (N) the
config's force weight (its noise level).

Measured (tests/test_characterization_patch.py): with 12.3 x 13.3 mm elements (78 quads,
the matrix fracture energy raised to 3 kJ/m^2 so that the coarse mesh passes the
snap-back check) and 8 steps per run one forward run takes about 0.15 s; two curves
(500 and 50 mm/min to 0.6 mm, 2 N noise) give G_M and eta_M with standard errors of 1.0 %
and 4.9 % and a fit takes about 6 s.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smcsim.characterization.config import PatchConfig
from smcsim.characterization.data import DataError, Table
from smcsim.characterization.fitting import FitResult, fit
from smcsim.patches import PatchSolverError
from smcsim.patches.material import T_HIGH, T_LOW

__all__ = ["PARAMETERS", "PatchFit", "PatchRunData", "fit_patch", "run_curve"]

PARAMETERS = ("shear_modulus", "viscosity")
UNITS = {"shear_modulus": "Pa", "viscosity": "Pa s"}
BUILT_IN = "patch_bias_extension"


@dataclass
class PatchRunData:
    """One measured curve: ``run`` number, crosshead ``speed`` (m/s), the rows'
    ``displacement`` (m) and ``force`` (N) ``(n,)``."""

    run: int
    speed: float
    displacement: np.ndarray
    force: np.ndarray


def case_data(case: str | None, base: Path | None = None) -> dict:
    """The patch case ``case`` (a TOML path, relative to ``base``; None: the built-in
    ``patch_bias_extension``) as a dict."""
    if case is None:
        import smcsim.cases

        path = Path(smcsim.cases.__file__).parent / f"{BUILT_IN}.toml"
    else:
        path = Path(case)
        if not path.is_absolute() and base is not None:
            path = base / path
    try:
        return tomllib.loads(path.read_text("utf-8"))
    except OSError as error:
        raise DataError(f"setup.case = {case!r}: {error.strerror or error}") from None


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def temperature_index(temperature: float) -> int:
    """0 for a test at 20 C, 1 at 80 C (the entries of the material's pairs)."""
    if abs(temperature - T_LOW) < 1e-9:
        return 0
    if abs(temperature - T_HIGH) < 1e-9:
        return 1
    raise ValueError(
        f"temperature = {temperature!r} K: the matrix properties are given at {T_LOW!r} K and "
        f"{T_HIGH!r} K (expected a test at one of them)"
    )


def run_case(
    data: dict,
    values: dict[str, float],
    *,
    displacement: float,
    speed: float,
    steps: int,
    element_size: float | None = None,
    material: dict | None = None,
):
    """The validated :class:`smcsim.io.schema.patch.PatchCase` of one bias-extension run:
    the case ``data`` with ``values`` (``shear_modulus``, ``viscosity`` at the case's
    temperature), its moving boundaries to ``displacement`` (m) at ``speed`` (m/s) in
    ``steps`` steps (module docstring)."""
    from smcsim.io.schema.patch import PatchCase

    d = _merge(data, {"material": material or {}})
    end = displacement / speed
    index = temperature_index(float(d.get("temperature", T_LOW)))
    matrix = dict(d["material"].get("matrix", {}))
    defaults = {"shear_modulus": (2.0e8, 2.0e7), "viscosity": (2.0e6, 2.0e5)}
    for name in PARAMETERS:
        pair = list(matrix.get(name, defaults[name]))
        pair[index] = float(values[name])
        matrix[name] = pair
    d["material"] = dict(d["material"]) | {"matrix": matrix}
    boundaries = []
    for boundary in d.get("boundary", []):
        motion = np.asarray(boundary.get("motion", [0.0, 0.0, 0.0]), dtype=float)
        size = float(np.linalg.norm(motion))
        if size > 0.0:
            boundary = dict(boundary) | {
                "motion": (motion / size * displacement).tolist(),
                "table": [[0.0, 0.0], [end, 1.0]],
            }
        boundaries.append(boundary)
    d["boundary"] = boundaries
    d["run"] = dict(d.get("run", {})) | {"end_time": end, "steps": steps}
    d.pop("sweep", None)
    if element_size is not None:
        d["mesh"] = dict(d["mesh"]) | {"element_size": element_size}
    return PatchCase.model_validate(d)


def run_curve(case, displacement: np.ndarray) -> tuple[np.ndarray, float]:
    """Force (N) of the patch ``case`` (:func:`run_case`) at ``displacement`` (m) of its
    reported boundary, and the largest matrix damage of the run: the steps of
    :class:`smcsim.simulation.patch.PatchRunModel`, no outputs written."""
    from smcsim.simulation.patch import HISTORY_COLUMNS, PatchRunModel

    model = PatchRunModel(case)
    state = model.initial_state()
    rows = [model.history_row(state, None)]
    while (step := model.prepare(state, np.inf)).reached is not None:
        state = step.reached
        rows.append(model.history_row(state, step))
    history = np.array(rows, dtype=float)
    d = history[:, HISTORY_COLUMNS.index("displacement_m")]
    f = history[:, HISTORY_COLUMNS.index("force_N")]
    damage = float(history[:, HISTORY_COLUMNS.index("max_matrix_damage")].max())
    return np.interp(displacement, d, f), damage


@dataclass
class PatchFit:
    """The patch fit: ``result``; ``runs`` (:class:`PatchRunData`); ``model_force`` per
    run at the optimum; ``max_matrix_damage`` of the fitted model; the temperature
    ``index`` of the fitted entries; the case's matrix table; ``config``."""

    result: FitResult
    runs: list[PatchRunData]
    model_force: list[np.ndarray]
    max_matrix_damage: float
    index: int
    matrix: dict
    config: PatchConfig
    kind: str = "patch"

    def material(self) -> dict:
        """``[material.matrix]``: the fitted shear modulus and viscosity in their
        (20 C, 80 C) pairs, the other entry as the case had it."""
        defaults = {"shear_modulus": (2.0e8, 2.0e7), "viscosity": (2.0e6, 2.0e5)}
        table = {}
        for name in PARAMETERS:
            pair = [float(x) for x in self.matrix.get(name, defaults[name])]
            pair[self.index] = self.result.values[name]
            table[name] = pair
        return {"matrix": table}

    def summary(self) -> dict:
        """Kind-specific entries of ``fit.json``."""
        residual = np.concatenate(
            [m - r.force for m, r in zip(self.model_force, self.runs, strict=True)]
        )
        return {
            "temperature_K": (T_LOW, T_HIGH)[self.index],
            "runs": [
                {
                    "run": r.run,
                    "speed_m_per_s": r.speed,
                    "rows": int(r.displacement.size),
                    "max_displacement_m": float(r.displacement.max()),
                }
                for r in self.runs
            ],
            "weights": {"force_N": self.config.weights.force},
            "max_matrix_damage": self.max_matrix_damage,
            "rms_force_residual_N": float(np.sqrt(np.mean(residual**2))),
        }

    def plot(self, folder: Path) -> list[Path]:
        from smcsim.characterization.report import _figure, _save

        figure, top, bottom = _figure()
        for k, (run, model) in enumerate(zip(self.runs, self.model_force, strict=True)):
            mm = run.displacement * 1e3
            label = f"run {run.run}: {run.speed * 6e4:.4g} mm/min"
            top.plot(mm, run.force, "o", ms=3, alpha=0.6, color=f"C{k}")
            top.plot(mm, model, "-", color=f"C{k}", label=label)
            bottom.plot(mm, run.force - model, ".", ms=3, color=f"C{k}")
        v = self.result.values
        top.set_title(
            f"UD patch bias extension: G_M = {v['shear_modulus']:.4g} Pa, "
            f"eta_M = {v['viscosity']:.4g} Pa s"
        )
        top.set_ylabel("Force F in N")
        top.legend(fontsize=8)
        bottom.axhline(0.0, color="k", lw=0.6)
        bottom.set_ylabel("measured - fitted in N")
        bottom.set_xlabel("Displacement in mm")
        figure.tight_layout()
        return [_save(figure, folder / "patch.png")]


def _runs(table: Table, config: PatchConfig) -> list[PatchRunData]:
    c = config.columns
    known = [c.displacement, c.force]
    has_run = c.run is not None and c.run in table.columns
    if has_run:
        known.append(c.run)
    table.check_known(known)
    displacement = table.column(c.displacement, "length")
    force = table.column(c.force, "force")
    numbers = table.column(c.run, "dimensionless") if has_run else np.ones(displacement.size)
    runs = []
    for run in config.runs:
        rows = np.flatnonzero(numbers == run.run)
        if rows.size < 3:
            raise DataError(
                f"{table.path}: column {c.run!r}: run {run.run} has {rows.size} rows (expected "
                "at least 3)"
            )
        d = displacement[rows]
        bad = np.flatnonzero(np.diff(d) <= 0.0)
        if bad.size or d[0] < 0.0:
            k = rows[bad[0] + 1] if bad.size else rows[0]
            raise DataError(
                f"{table.path}: column {c.displacement!r}, row {table.line(k)}: displacement "
                f"{float(displacement[k])!r} m does not increase within run {run.run} "
                "(expected increasing displacements >= 0)"
            )
        runs.append(PatchRunData(run.run, run.speed, d, force[rows]))
    return runs


def fit_patch(table: Table, config: PatchConfig) -> PatchFit:
    """Fit the matrix shear modulus and viscosity (module docstring) to the curves of
    ``table``."""
    s = config.setup
    data = case_data(s.case)
    runs = _runs(table, config)
    options = dict(steps=s.steps, element_size=s.element_size, material=config.material)
    try:
        index = temperature_index(float(data.get("temperature", T_LOW)))
        start = {name: getattr(config.parameters, name).value for name in PARAMETERS}
        for run in runs:
            run_case(
                data, start, displacement=float(run.displacement.max()), speed=run.speed, **options
            )
    except ValueError as error:
        message = str(error).splitlines()[0]
        raise DataError(f"setup.case = {s.case or BUILT_IN!r}: {message}") from None
    matrix = _merge(data, {"material": config.material}).get("material", {}).get("matrix", {})

    def model(values: dict[str, float]) -> tuple[list[np.ndarray], float]:
        forces, damage = [], 0.0
        for run in runs:
            case = run_case(
                data, values, displacement=float(run.displacement.max()), speed=run.speed,
                **options,
            )  # fmt: skip
            force, most = run_curve(case, run.displacement)
            forces.append(force)
            damage = max(damage, most)
        return forces, damage

    def residual(values: dict[str, float]) -> np.ndarray:
        try:
            forces, _ = model(values)
        except PatchSolverError:
            # a trial the solver cannot step: a large residual turns the search back
            return np.full(sum(r.force.size for r in runs), 1e6)
        w = config.weights.force
        return np.concatenate([(f - r.force) / w for f, r in zip(forces, runs, strict=True)])

    parameters = [getattr(config.parameters, k).parameter(k, UNITS[k]) for k in PARAMETERS]
    o = config.fit
    result = fit(
        residual,
        parameters,
        loss=o.loss,
        f_scale=o.f_scale,
        max_evaluations=o.max_evaluations,
        diff_step=s.diff_step,
    )
    forces, damage = model(result.values)
    return PatchFit(result, runs, forces, damage, index, matrix, config)
