"""The fit configuration ``FIT.toml`` of each kind (pydantic models; unknown keys are
refused). SI units throughout: m, s, K, Pa, Pa s, W/(m K), W/(m^2 K), kg/m^3, J/(kg K).

Every kind has ``kind`` (``"heat"``, ``"viscosity"``, ``"compaction"``), its own setup
tables, and ``[fit]`` options (``loss``, ``f_scale``, ``max_evaluations``). A model
parameter is a table ``[parameters.NAME]`` with ``value`` (the start, or the fixed value
with ``fit = false``), ``lower``, ``upper`` and ``fit``; keys left out keep the defaults.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from smcsim.characterization.fitting import LOSSES, Parameter

__all__ = [
    "CompactionConfig",
    "ConfigError",
    "FitOptions",
    "FrictionConfig",
    "HeatConfig",
    "ParameterConfig",
    "PatchConfig",
    "ViscosityConfig",
    "load_config",
]

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class ConfigError(ValueError):
    """A bad fit configuration; the message is one line naming the key."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ParameterConfig(_Strict):
    """One parameter: start (or fixed) ``value``, bounds, whether to ``fit`` it."""

    value: float
    lower: float = -math.inf
    upper: float = math.inf
    fit: bool = True

    @model_validator(mode="after")
    def _bounds(self) -> ParameterConfig:
        if not self.lower < self.upper:
            raise ValueError(f"lower = {self.lower!r} is not below upper = {self.upper!r}")
        if self.fit and not self.lower <= self.value <= self.upper:
            raise ValueError(
                f"value = {self.value!r} outside [lower, upper] = [{self.lower!r}, {self.upper!r}]"
            )
        return self

    def parameter(self, name: str, unit: str) -> Parameter:
        return Parameter(name, self.value, self.lower, self.upper, self.fit, unit)


def _parameter(value: float, lower: float, upper: float, fit: bool = True):
    return Field(
        default_factory=lambda: ParameterConfig(value=value, lower=lower, upper=upper, fit=fit)
    )


class FitOptions(_Strict):
    """``loss``: ``linear`` (least squares) or a robust ``soft_l1``, ``huber``, ``cauchy``,
    ``arctan``; ``f_scale``: the residual size (in the residual's units: K for heat, the
    normalized error for viscosity, N for compaction) beyond which a robust loss weighs
    less; ``max_evaluations`` of the model (None: scipy's default)."""

    loss: Literal[LOSSES] = "linear"  # type: ignore[valid-type]
    f_scale: Positive = 1.0
    max_evaluations: Annotated[int, Field(ge=1)] | None = None


# -- heat (thesis 7.1.1) -----------------------------------------------------------------------


class HeatSetup(_Strict):
    """The stack on the heated plate: ``thickness`` D_s (m), ``density`` (kg/m^3),
    ``heat_capacity`` c_p (J/(kg K)), ``plate_temperature`` T_M (K), ``initial_temperature``
    (K; omitted: the mean of the used sensors in the first row), ``cells`` of the 1D
    model, ``time_column`` (the name of the time column in the data)."""

    thickness: Positive
    density: Positive = 1900.0
    heat_capacity: Positive = 1530.0
    plate_temperature: Positive
    initial_temperature: Positive | None = None
    cells: Annotated[int, Field(ge=4, le=4096)] = 64
    time_column: str = "time"


class HeatParameters(_Strict):
    """``conductivity`` kappa (W/(m K)) and ``gap_conductance`` k_T to the plate
    (W/(m^2 K))."""

    conductivity: ParameterConfig = _parameter(0.5, 1e-3, 100.0)
    gap_conductance: ParameterConfig = _parameter(1000.0, 1.0, 1e6)


class HeatConfig(_Strict):
    """Heat fit: ``[setup]``, ``[sensors]`` (column name -> height z above the plate in
    m, in [0, thickness]), ``exclude`` (sensor names left out of the fit, e.g. the
    thesis's T9 and T10), ``[parameters]``, ``[fit]``."""

    kind: Literal["heat"]
    setup: HeatSetup
    sensors: dict[str, NonNegative] = Field(min_length=1)
    exclude: list[str] = Field(default_factory=list)
    parameters: HeatParameters = Field(default_factory=HeatParameters)
    fit: FitOptions = Field(default_factory=FitOptions)

    @model_validator(mode="after")
    def _sensors(self) -> HeatConfig:
        for name, z in self.sensors.items():
            if z > self.setup.thickness:
                raise ValueError(
                    f"sensors.{name} = {z!r} m is above the stack (expected in [0, "
                    f"setup.thickness = {self.setup.thickness!r}] m)"
                )
        for name in self.exclude:
            if name not in self.sensors:
                raise ValueError(
                    f"exclude names {name!r}, which is not a sensor (expected one of "
                    f"{', '.join(self.sensors)})"
                )
        if set(self.exclude) >= set(self.sensors):
            raise ValueError("exclude leaves no sensor to fit (expected at least one used)")
        return self


# -- paste viscosity (thesis 7.1.2) ------------------------------------------------------------


class ViscosityColumns(_Strict):
    """Names of the data columns: temperature, shear rate, viscosity and (optional, for
    the plots) the specimen number."""

    temperature: str = "temperature"
    shear_rate: str = "shear_rate"
    viscosity: str = "viscosity"
    specimen: str | None = "specimen"


class ViscosityParameters(_Strict):
    """Cross-WLF (:class:`smcsim.rheology.paste.CrossWLFViscosity`): ``D1`` (Pa s), ``A1``
    (-), ``A2`` (K), ``T_star`` (K), ``n`` (-), ``tau_star`` (Pa), ``shear_rate_min``
    (1/s, the fixed transition rate, 0.1 in the thesis)."""

    D1: ParameterConfig = _parameter(2.0e6, 1.0, 1e15)
    A1: ParameterConfig = _parameter(10.0, 0.0, 200.0)
    A2: ParameterConfig = _parameter(51.6, 1.0, 1000.0)
    T_star: ParameterConfig = _parameter(293.15, 100.0, 500.0, fit=False)
    n: ParameterConfig = _parameter(0.3, 1e-3, 1.0)
    tau_star: ParameterConfig = _parameter(3.0e4, 1.0, 1e9)
    shear_rate_min: ParameterConfig = _parameter(0.1, 0.0, 10.0, fit=False)


class ViscosityConfig(_Strict):
    """Viscosity fit: ``[columns]``, ``error`` (``normalized``: the thesis's normalized
    least-squares error per temperature; ``log``: differences of log viscosities),
    ``temperature_tolerance`` (K: measurements closer than this form one temperature
    group), ``[parameters]``, ``[fit]``."""

    kind: Literal["viscosity"]
    columns: ViscosityColumns = Field(default_factory=ViscosityColumns)
    error: Literal["normalized", "log"] = "normalized"
    temperature_tolerance: Positive = 0.5
    parameters: ViscosityParameters = Field(default_factory=ViscosityParameters)
    fit: FitOptions = Field(default_factory=FitOptions)


# -- compaction (thesis 7.1.3) -----------------------------------------------------------------


class CompactionColumns(_Strict):
    """Names of the data columns: time, gap and force."""

    time: str = "time"
    gap: str = "gap"
    force: str = "force"


class CompactionSetup(_Strict):
    """The full-coverage compaction run: mold ``length`` and ``width`` (m; the stack
    covers the whole mold), ``initial_gap`` h0 (m, the stack height at first contact;
    omitted: the gap of the first row), ``paste_viscosity`` (Pa s; the viscous stress of
    the paste in the closing gap is subtracted from the measured pressure; 0: none),
    ``knots`` (number of table points from the largest compaction to zero strain) or
    ``strains`` (the table's strains, increasing, the last 0)."""

    length: Positive
    width: Positive
    initial_gap: Positive | None = None
    paste_viscosity: NonNegative = 0.0
    knots: Annotated[int, Field(ge=2, le=200)] = 8
    strains: list[float] | None = None

    @model_validator(mode="after")
    def _strains(self) -> CompactionSetup:
        if self.strains is not None:
            de = self.strains
            if len(de) < 2 or any(b <= a for a, b in itertools.pairwise(de)):
                raise ValueError("strains must be at least two increasing values")
            if de[-1] != 0.0:
                raise ValueError(f"strains[-1] = {de[-1]!r} (expected 0, first contact)")
        return self


class CompactionConfig(_Strict):
    """Compaction fit: ``[columns]``, ``[setup]``, ``[fit]``."""

    kind: Literal["compaction"]
    columns: CompactionColumns = Field(default_factory=CompactionColumns)
    setup: CompactionSetup
    fit: FitOptions = Field(default_factory=FitOptions)


# -- friction (thesis 7.1.4) -------------------------------------------------------------------


class FrictionColumns(_Strict):
    """Names of the data columns: ``run`` (the run number of each row; None or a column
    the data lack: one run), time, gap and force."""

    run: str | None = "run"
    time: str = "time"
    gap: str = "gap"
    force: str = "force"


class FrictionMold(_Strict):
    """The press rheometer's plaque mold: ``length`` and ``width`` (m)."""

    length: Positive
    width: Positive


class FrictionRun(_Strict):
    """One press rheometer run: its number ``run`` in the data's run column, the
    ``coverage`` (stack length / mold length, in (0, 1]) and the stack thickness
    ``initial_gap`` h0 (m; omitted: the gap of the run's first row)."""

    run: int = 1
    coverage: Annotated[float, Field(gt=0.0, le=1.0)]
    initial_gap: Positive | None = None


class FrictionSetup(_Strict):
    """The 1D model of each run (:func:`smcsim.rheometer.model.simulate`): ``density``
    (kg/m^3), ``cells``, ``time_step`` (s), the ``form`` of the transition law
    (``blend`` or ``monotone``), ``diff_step`` (the relative step of the finite-difference
    Jacobian)."""

    density: Positive = 1900.0
    cells: Annotated[int, Field(ge=2, le=2000)] = 20
    time_step: Positive = 0.02
    form: Literal["blend", "monotone"] = "blend"
    diff_step: Annotated[float, Field(gt=0.0, lt=0.1)] = 1e-4


class FrictionWeights(_Strict):
    """The residuals are divided by these (their measurement noise): ``force`` (N) and
    ``pressure`` (Pa, the sensor pressures)."""

    force: Positive = 1e4
    pressure: Positive = 1e5


class FrictionParameters(_Strict):
    """Friction (:mod:`smcsim.rheology.friction`): ``coefficient`` lambda (Pa s/m, used by
    ``hydrodynamic`` and ``transition``), ``sticking_stress`` tau0 (Pa, ``constant`` and
    ``transition``), ``exponent`` m and ``transition_speed`` v_t (m/s, ``transition``);
    the SMC's own behaviour: the Newtonian paste ``viscosity`` (Pa s) and the
    ``bulk_modulus`` of the linear equation of state (Pa). Parameters the law does not use
    are not fitted."""

    coefficient: ParameterConfig = _parameter(2.0e6, 1e3, 1e9)
    sticking_stress: ParameterConfig = _parameter(1.0e5, 0.0, 1e7)
    exponent: ParameterConfig = _parameter(1.0, 0.1, 3.0, fit=False)
    transition_speed: ParameterConfig = _parameter(1.0e-3, 1e-6, 1.0, fit=False)
    viscosity: ParameterConfig = _parameter(1.0e4, 1.0, 1e9, fit=False)
    bulk_modulus: ParameterConfig = _parameter(1.9e8, 1e6, 1e11, fit=False)


class FrictionStudy(_Strict):
    """The parametric study (thesis Figs. 7.7 - 7.9): the model at each of ``values`` of
    ``parameter`` (the others at the fitted values) for the run ``run``."""

    parameter: Literal[
        "coefficient",
        "sticking_stress",
        "exponent",
        "transition_speed",
        "viscosity",
        "bulk_modulus",
    ] = "coefficient"
    values: list[Annotated[float, Field(ge=0.0, allow_inf_nan=False)]] = Field(
        min_length=1, max_length=12
    )
    run: int | None = None


class FrictionConfig(_Strict):
    """Friction fit: ``law`` (``hydrodynamic``, ``constant`` or ``transition``),
    ``[columns]``, ``[mold]``, ``[[runs]]``, ``[sensors]`` (column name -> position x from
    the closed end in m, in [0, mold.length]; none: force only), ``exclude`` (sensors left
    out), ``[setup]``, ``[weights]``, ``[parameters]``, ``[study]`` (optional), ``[fit]``."""

    kind: Literal["friction"]
    law: Literal["hydrodynamic", "constant", "transition"] = "hydrodynamic"
    columns: FrictionColumns = Field(default_factory=FrictionColumns)
    mold: FrictionMold
    runs: list[FrictionRun] = Field(min_length=1)
    sensors: dict[str, NonNegative] = Field(default_factory=dict)
    exclude: list[str] = Field(default_factory=list)
    setup: FrictionSetup = Field(default_factory=FrictionSetup)
    weights: FrictionWeights = Field(default_factory=FrictionWeights)
    parameters: FrictionParameters = Field(default_factory=FrictionParameters)
    study: FrictionStudy | None = None
    fit: FitOptions = Field(default_factory=FitOptions)

    @model_validator(mode="after")
    def _checks(self) -> FrictionConfig:
        for name, x in self.sensors.items():
            if x > self.mold.length:
                raise ValueError(
                    f"sensors.{name} = {x!r} m is outside the mold (expected in [0, "
                    f"mold.length = {self.mold.length!r}] m)"
                )
        for name in self.exclude:
            if name not in self.sensors:
                raise ValueError(f"exclude names {name!r}, which is not a sensor")
        numbers = [r.run for r in self.runs]
        if len(set(numbers)) != len(numbers):
            raise ValueError(f"runs: run numbers {numbers} repeat (expected unique)")
        if self.study is not None and self.study.run is not None:
            if self.study.run not in numbers:
                raise ValueError(f"study.run = {self.study.run!r} is not one of the runs")
        return self


# -- UD patch (thesis 7.2) ---------------------------------------------------------------------


class PatchColumns(_Strict):
    """Names of the data columns: ``run`` (the run number of each row; None or a column
    the data lack: one run), displacement and force."""

    run: str | None = "run"
    displacement: str = "displacement"
    force: str = "force"


class PatchRun(_Strict):
    """One bias-extension curve: its number ``run`` in the data's run column and the
    crosshead ``speed`` (m/s)."""

    run: int = 1
    speed: Positive


class PatchSetup(_Strict):
    """The patch model of each run (:mod:`smcsim.characterization.patch`): ``case`` (a
    patch case TOML, relative to the working folder; omitted: the built-in
    ``patch_bias_extension``), ``element_size`` (m; omitted: the case's), ``steps`` per
    run, ``diff_step`` (the relative step of the finite-difference Jacobian)."""

    case: str | None = None
    element_size: Positive | None = None
    steps: Annotated[int, Field(ge=2, le=2000)] = 8
    diff_step: Annotated[float, Field(gt=0.0, lt=0.1)] = 1e-4


class PatchWeights(_Strict):
    """The force residual is divided by ``force`` (N, its measurement noise)."""

    force: Positive = 1.0


class PatchParameters(_Strict):
    """The matrix ``shear_modulus`` G_M (Pa) and ``viscosity`` eta_M (Pa s) at the test
    temperature."""

    shear_modulus: ParameterConfig = _parameter(2.0e8, 1e5, 1e11)
    viscosity: ParameterConfig = _parameter(2.0e6, 0.0, 1e10)


class PatchConfig(_Strict):
    """UD patch fit: ``[columns]``, ``[[runs]]``, ``[setup]``, ``[material]`` (a partial
    patch material table merged into the case's), ``[weights]``, ``[parameters]``,
    ``[fit]``."""

    kind: Literal["patch"]
    columns: PatchColumns = Field(default_factory=PatchColumns)
    runs: list[PatchRun] = Field(min_length=1)
    setup: PatchSetup = Field(default_factory=PatchSetup)
    material: dict = Field(default_factory=dict)
    weights: PatchWeights = Field(default_factory=PatchWeights)
    parameters: PatchParameters = Field(default_factory=PatchParameters)
    fit: FitOptions = Field(default_factory=FitOptions)

    @model_validator(mode="after")
    def _checks(self) -> PatchConfig:
        numbers = [r.run for r in self.runs]
        if len(set(numbers)) != len(numbers):
            raise ValueError(f"runs: run numbers {numbers} repeat (expected unique)")
        return self


CONFIGS = {
    "heat": HeatConfig,
    "viscosity": ViscosityConfig,
    "compaction": CompactionConfig,
    "friction": FrictionConfig,
    "patch": PatchConfig,
}


def _location(loc: tuple) -> str:
    return ".".join(str(part) for part in loc) or "(top level)"


def load_config(
    path: str | Path, kind: str
) -> HeatConfig | ViscosityConfig | CompactionConfig | FrictionConfig | PatchConfig:
    """The validated config of ``kind`` from the TOML file ``path``; raises
    :class:`ConfigError` with one line naming the key."""
    path = Path(path)
    if kind not in CONFIGS:
        raise ConfigError(f"KIND = {kind!r}: unknown kind (expected one of {', '.join(CONFIGS)})")
    try:
        data = tomllib.loads(path.read_text("utf-8"))
    except OSError as error:
        raise ConfigError(
            f"{path}: {error.strerror or error} (expected a readable TOML file)"
        ) from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not TOML: {error}") from None
    if data.get("kind", kind) != kind:
        raise ConfigError(
            f"{path}: kind = {data['kind']!r}, but the command fits {kind!r} (expected "
            f"kind = {kind!r})"
        )
    data.setdefault("kind", kind)
    try:
        return CONFIGS[kind].model_validate(data)
    except ValidationError as error:
        problems = []
        for item in error.errors():
            where = _location(item["loc"])
            message = item["msg"].removeprefix("Value error, ")
            if item["type"] == "extra_forbidden":
                problems.append(f"{where}: unknown key")
            elif item["type"] == "missing":
                problems.append(f"{where}: missing")
            else:
                problems.append(f"{where} = {item.get('input')!r}: {message}")
        raise ConfigError(f"{path}: {'; '.join(problems)}") from None
