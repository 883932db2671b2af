"""Case files: TOML parsed into frozen, validated pydantic models.

One schema module serves every solver. A case file that is wrong fails before any
computation with :class:`CaseError`, whose message names each offending key (as a
dotted path), its value and what is allowed; unknown keys are errors.

The orientation case (``solver = "orientation"``)::

    name = "shear_folgar_tucker"
    solver = "orientation"

    [flow]                      # shear | planar_elongation | uniaxial_elongation | shear_elongation
    kind = "shear"
    rate = 1.0                  # 1/s (shear rate, or elongation rate for elongations)
    elongation_rate = 0.1       # 1/s, used by shear_elongation only

    [fibers]
    aspect_ratio = 25.0         # rp = L/d of the fibers
    equivalent_aspect_ratio = "cox"   # cox | zhang | none (re = rp)
    initial_orientation = "isotropic" # a named state or a 3x3 array

    [orientation]
    model = "folgar_tucker"
    closure = "ibof"
    parameters = { Ci = 0.01 }

    [run]
    strain = 50.0               # shear or Hencky strain
    outputs = 201               # number of output times, including t = 0
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from smcsim.core import validate
from smcsim.orientation import (
    CLOSURES,
    FLOWS,
    MODELS,
    cox_aspect_ratio,
    rate,
    shape_factor,
    zhang_aspect_ratio,
)
from smcsim.orientation.sampling import initial_state
from smcsim.patches.material import T_HIGH, T_LOW, PatchMaterial
from smcsim.rheology.eos import LinearEOS, TabulatedEOS
from smcsim.rheology.friction import (
    FRICTION_LAWS,
    FreeSlip,
    HydrodynamicFriction,
    NoSlip,
    TransitionFriction,
)
from smcsim.rheology.paste import CrossWLFViscosity, NewtonianViscosity
from smcsim.rheology.suspension import SUSPENSION_MODELS, eta2

__all__ = [
    "BUILTIN_CASES",
    "CaseError",
    "CaseWarning",
    "CavityFlowCase",
    "FibersConfig",
    "FlowConfig",
    "OrientationCase",
    "OrientationConfig",
    "PatchCase",
    "RheometerCase",
    "RunConfig",
    "SOLVER_CASES",
    "builtin_case_names",
    "load_case",
    "parse_case",
]


class CaseError(ValueError):
    """A case file or case dictionary that does not validate; the message lists every problem."""


class CaseWarning(UserWarning):
    """A case that validates but is suspicious (it runs, perhaps not as meant); issued with
    :func:`warnings.warn` when the case is validated."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class FlowConfig(_Frozen):
    """Homogeneous flow: kind and rates in 1/s."""

    kind: str = "shear"
    rate: PositiveFloat = 1.0
    elongation_rate: PositiveFloat = 0.1

    @field_validator("kind")
    @classmethod
    def _known_flow(cls, value: str) -> str:
        if value not in FLOWS:
            raise ValueError(f"unknown flow {value!r}; allowed: {', '.join(FLOWS)}")
        return value


_EQUIVALENT = {"cox": cox_aspect_ratio, "zhang": zhang_aspect_ratio, "none": np.asarray}


def _check_state(value: str | list[list[float]]) -> str | list[list[float]]:
    initial_state(value)
    return value


def _check_closure(value: str) -> str:
    CLOSURES[value]
    return value


def _check_model(value: str) -> str:
    MODELS[value]
    return value


_PROBE_STATE = np.array([[0.5, 0.1, 0.05], [0.1, 0.3, 0.02], [0.05, 0.02, 0.2]])
"""An orientation tensor (3, 3) with three distinct eigenvalues off the coordinate axes, at
which every interaction term of the registered models is nonzero (I - 3A != 0)."""
_PROBE_GRADIENT = np.array([[0.3, 1.0, 0.0], [0.0, -0.1, 0.0], [0.0, 0.0, -0.2]])
"""A velocity gradient (3, 3) in 1/s: shear plus a triaxial elongation."""
_PROBE_VALUE = 0.01
"""The value tried for a zero parameter to see whether it is an interaction parameter."""


def _differs_from_jeffery(model: str, values: dict[str, float], closure: str) -> bool:
    """Whether ``dA/dt`` of ``model`` with the resolved ``values`` differs from Jeffery's
    (thesis 2.29) at the probe state (beyond rounding, 1e-12 of Jeffery's rate)."""
    probe = {"xi": 0.9, "closure": closure}
    own = rate(model, _PROBE_STATE, _PROBE_GRADIENT, **probe, **values)
    jeffery = rate("jeffery", _PROBE_STATE, _PROBE_GRADIENT, **probe)
    return bool(np.max(np.abs(own - jeffery)) > 1e-12 * np.max(np.abs(jeffery)))


def _check_interaction(model: str, parameters: dict[str, float], closure: str) -> None:
    """``ValueError`` when ``model`` (not ``jeffery``) with ``parameters`` (defaults filled
    in: the Jeffery limit) has the same rate as Jeffery's model, so that it would run as
    Jeffery under its own name; the message names the zero parameters each of which,
    nonzero, makes it differ (its interaction parameters, e.g. ``Ci``)."""
    if model == "jeffery":
        return
    values = MODELS[model].resolve(parameters)
    if _differs_from_jeffery(model, values, closure):
        return
    needed = [
        name
        for name, value in values.items()
        if value == 0.0 and _differs_from_jeffery(model, values | {name: _PROBE_VALUE}, closure)
    ]
    given = ", ".join(f"{k} = {v!r}" for k, v in values.items()) or "no parameters"
    if len(needed) == 1:
        wanted = f"a nonzero {needed[0]}, e.g. parameters = {{ {needed[0]} = {_PROBE_VALUE} }}"
    else:
        wanted = f"a nonzero one of {', '.join(needed)}" if needed else "nonzero parameters"
    raise ValueError(
        f"model {model!r} with {given} runs as Jeffery's model, its interaction terms "
        f"vanish (expected {wanted}; or the model 'jeffery')"
    )


def _check_parameters(
    parameters: dict[str, float], model: str | None, closure: str | None = None
) -> dict[str, float]:
    """The model's parameters must be known to it (TypeError -> validation error) and,
    for a model other than ``jeffery``, give it a nonzero interaction term
    (:func:`_check_interaction`)."""
    if model is not None and model in MODELS:
        try:
            MODELS[model].resolve(parameters)
        except TypeError as error:
            raise ValueError(str(error)) from None
        _check_interaction(model, parameters, closure if closure in CLOSURES else "ibof")
    return parameters


InitialOrientation = Annotated[str | list[list[float]], AfterValidator(_check_state)]
ClosureName = Annotated[str, AfterValidator(_check_closure)]
ModelName = Annotated[str, AfterValidator(_check_model)]


class FibersConfig(_Frozen):
    """Fiber geometry and the initial orientation state."""

    aspect_ratio: Annotated[float, Field(gt=1.0, le=1.0e5, allow_inf_nan=False)] = 25.0
    equivalent_aspect_ratio: Literal["cox", "zhang", "none"] = "cox"
    initial_orientation: InitialOrientation = "isotropic"

    @property
    def equivalent_ratio(self) -> float:
        """Equivalent ellipsoid aspect ratio re."""
        return float(_EQUIVALENT[self.equivalent_aspect_ratio](self.aspect_ratio))

    @property
    def xi(self) -> float:
        """Shape factor ``(re^2 - 1)/(re^2 + 1)``."""
        return float(shape_factor(self.equivalent_ratio))

    def initial_tensor(self) -> np.ndarray:
        """The initial orientation tensor (3, 3)."""
        return initial_state(self.initial_orientation)


DEFAULT_ORIENTATION = {"model": "folgar_tucker", "parameters": {"Ci": 0.01}}
"""The orientation table when it gives neither ``model`` nor ``parameters``: Folgar-Tucker
with Ci = 0.01, as the built-in case ``shear_folgar_tucker`` and the orientation template."""


class OrientationConfig(_Frozen):
    """Orientation model, closure and the model's literature parameters. A model other
    than ``jeffery`` needs its interaction parameter (e.g. ``Ci``): without it the model
    is Jeffery's and is refused. A table without ``model`` and ``parameters`` is
    :data:`DEFAULT_ORIENTATION`; a model given without parameters has none set."""

    model: ModelName = "folgar_tucker"
    closure: ClosureName = "ibof"
    parameters: dict[str, float] = Field(default_factory=dict)

    @field_validator("parameters")
    @classmethod
    def _valid_parameters(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        return _check_parameters(value, info.data.get("model"), info.data.get("closure"))

    @model_validator(mode="before")
    @classmethod
    def _default_orientation(cls, data: Any) -> Any:
        if isinstance(data, dict) and "model" not in data and "parameters" not in data:
            return {**DEFAULT_ORIENTATION, **data}
        return data

    def resolved_parameters(self) -> dict[str, float]:
        """All parameters of the model, defaults filled in."""
        return MODELS[self.model].resolve(self.parameters)


class RunConfig(_Frozen):
    """Extent and accuracy of the integration."""

    strain: Annotated[float, Field(gt=0.0, le=1.0e6, allow_inf_nan=False)] = 50.0
    outputs: Annotated[int, Field(ge=2, le=100_000)] = 201
    rtol: Annotated[float, Field(gt=0.0, le=1.0e-2)] = 1.0e-8
    atol: Annotated[float, Field(gt=0.0, le=1.0e-2)] = 1.0e-10


class OrientationCase(_Frozen):
    """A homogeneous-flow orientation case (``solver = "orientation"``)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")] = "orientation"
    solver: Literal["orientation"] = "orientation"
    flow: FlowConfig = Field(default_factory=FlowConfig)
    fibers: FibersConfig = Field(default_factory=FibersConfig)
    orientation: OrientationConfig = Field(default_factory=OrientationConfig)
    run: RunConfig = Field(default_factory=RunConfig)


# --------------------------------------------------------------------------------------
# The 1D press rheometer case (solver = "rheometer")


class MoldConfig(_Frozen):
    """Flat plaque mold: ``length`` L and ``width`` B in m, ``temperature`` in K."""

    length: PositiveFloat = 0.8
    width: PositiveFloat = 0.45
    temperature: PositiveFloat = 418.15


class ChargeConfig(_Frozen):
    """The stack at the closed end: ``length`` X0 and ``thickness`` h0 in m, temperature K."""

    length: PositiveFloat = 0.4
    thickness: PositiveFloat = 0.005
    temperature: PositiveFloat = 298.15


class ThermalConfig(_Frozen):
    """Thermal properties: conductivity W/(m K), heat capacity J/(kg K), gap conductance
    to the molds W/(m^2 K) (``inf``: perfect contact) and, for the 3D solver, viscous
    heating. The 1D model uses them for the mean temperature (4.26); without them (the
    default) a run is isothermal at the charge temperature."""

    conductivity: PositiveFloat = 0.5
    heat_capacity: PositiveFloat = 1530.0
    gap_conductance: Annotated[float, Field(gt=0.0)] = 1000.0
    viscous_heating: bool = False


class MaterialConfig(_Frozen):
    """Density (kg/m^3), paste viscosity model, equation of state, thermal properties."""

    density: PositiveFloat = 1900.0
    viscosity: Annotated[NewtonianViscosity | CrossWLFViscosity, Field(discriminator="model")] = (
        Field(default_factory=CrossWLFViscosity)
    )
    eos: Annotated[LinearEOS | TabulatedEOS, Field(discriminator="model")] = Field(
        default_factory=LinearEOS
    )
    thermal: ThermalConfig | None = None


class RheometerFibersConfig(_Frozen):
    """Fibers: volume fraction, aspect ratio, eta2 model, interaction terms, orientation."""

    volume_fraction: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0
    aspect_ratio: Annotated[float, Field(gt=1.0, le=1.0e5)] = 25.0
    equivalent_aspect_ratio: Literal["cox", "zhang", "none"] = "cox"
    suspension: str = "none"
    suspension_parameters: dict[str, float | str] = Field(default_factory=dict)
    shear_number: Annotated[float, Field(ge=0.0)] = 0.0
    interaction_coefficient: Annotated[float, Field(ge=0.0)] = 0.0
    initial_orientation: InitialOrientation = "planar_isotropic"
    orientation_model: Literal["none"] | ModelName = "jeffery"
    closure: ClosureName = "ibof"
    parameters: dict[str, float] = Field(default_factory=dict)

    @field_validator("suspension")
    @classmethod
    def _known_suspension(cls, value: str) -> str:
        SUSPENSION_MODELS[value]
        return value

    @field_validator("parameters")
    @classmethod
    def _valid_parameters(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        model = info.data.get("orientation_model")
        if model == "none":
            return value
        return _check_parameters(value, model, info.data.get("closure"))

    @property
    def xi(self) -> float:
        """Shape factor from the equivalent aspect ratio of ``aspect_ratio``."""
        return float(shape_factor(_EQUIVALENT[self.equivalent_aspect_ratio](self.aspect_ratio)))


#: Every registered friction law (``rheology.friction.FRICTION_LAWS``), by its ``model``.
FrictionConfig = Annotated[
    Union[tuple(FRICTION_LAWS[name] for name in FRICTION_LAWS)],  # noqa: UP007
    Field(discriminator="model"),
]


class PressConfig(_Frozen):
    """Press: ``profile`` of (gap m, closing speed m/s) pairs, optional ``max_force`` (N)
    for the force controller with its gains and ``error_scale`` (see
    :class:`smcsim.press.ForceController`), optional ``stiffness`` (N/m) for compliance.
    ``damping_gain`` P_d (>= 0): unset takes the default for the charge (5 for a
    compressible one: the 1D rheometer and compressible 3D runs; 0, the physics.md form,
    for an incompressible 3D charge, a viscous plant on which damping is unstable)."""

    profile: list[tuple[PositiveFloat, Annotated[float, Field(ge=0.0)]]] = Field(
        default_factory=lambda: [(0.005, 1.0e-3)], min_length=1
    )
    max_force: PositiveFloat | None = None
    proportional_gain: Annotated[float, Field(ge=0.0)] = 0.5
    integral_gain: Annotated[float, Field(ge=0.0)] = 0.5
    error_scale: Literal["final_speed", "current_speed"] = "final_speed"
    damping_gain: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    stiffness: PositiveFloat | None = None

    @field_validator("profile")
    @classmethod
    def _monotone(cls, value: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """Gaps strictly decreasing (the press closes); strictly increasing ones are read
        sorted by gap (:class:`smcsim.press.PressProfile`) with a :class:`CaseWarning`;
        a repeated or reversed gap is refused with the pair's index."""
        gaps = np.array([gap for gap, _ in value])
        steps = np.diff(gaps)
        if steps.size == 0 or np.all(steps < 0.0):
            return value
        if np.all(steps > 0.0):
            warnings.warn(
                f"press.profile = {value}: the gaps increase; the profile is read sorted by "
                "gap, from the largest (the press closes), as if written in decreasing order",
                CaseWarning, stacklevel=1,
            )  # fmt: skip
            return value
        sign = np.sign(steps[0]) if steps[0] != 0.0 else -1.0
        bad = int(np.flatnonzero(np.sign(steps) != sign)[0]) + 1
        raise ValueError(
            f"pair [{bad}] has the gap {float(gaps[bad])!r} m after {float(gaps[bad - 1])!r} m "
            f"of pair [{bad - 1}]: the gaps are not strictly monotone (expected strictly "
            "decreasing gaps, [[gap m, closing speed m/s], ...])"
        )


def _check_reachable_profile(
    press: PressConfig, stop: float | None, stop_name: str, start: float | None, start_name: str
) -> None:
    """``ValueError`` naming a ``press.profile`` pair that sets no speed the run can use.

    The press moves between the gap ``start`` (m, None: unknown) and ``stop`` (m, None:
    unknown), where the run ends. :class:`smcsim.press.PressProfile` interpolates the
    speed linearly in the gap between the pairs and extrapolates outside with the slope
    of the end segment, so over ``[stop, start]`` the speed depends on the pairs there,
    the nearest pair below ``stop``, the nearest above ``start`` (at least two pairs in
    all); a pair further out is never reached and changes nothing (a mistake, such as
    a profile written to a smaller gap than ``run.final_gap``). A profile of two or more
    pairs with none in ``[stop, start]`` gives a :class:`CaseWarning` (the speed of the
    whole run is extrapolated)."""
    pairs = press.profile
    order = sorted(range(len(pairs)), key=lambda k: pairs[k][0])  # increasing gap
    gaps = [pairs[k][0] for k in order]
    low = 0.0 if stop is None else stop * (1.0 - 1e-12)
    high = math.inf if start is None else start * (1.0 + 1e-12)
    below = [i for i, gap in enumerate(gaps) if gap < low]
    above = [i for i, gap in enumerate(gaps) if gap > high]
    first = below[-1] if below else 0
    last = above[0] if above else len(gaps) - 1
    if first == last:
        first, last = max(min(first, len(gaps) - 2), 0), min(max(last, 1), len(gaps) - 1)
    for sorted_index in range(len(gaps)):
        k = order[sorted_index]
        if first <= sorted_index <= last:
            continue
        if sorted_index < first:
            where = f"below {stop_name} = {stop!r} m, where the run stops"
            nearer = order[first]
        else:
            where = f"above {start_name} = {start!r} m, where the press starts"
            nearer = order[last]
        raise validate.error(
            f"press.profile[{k}]", tuple(pairs[k]),
            f"the gap {pairs[k][0]!r} m is never reached and sets no speed: it lies {where}, "
            f"beyond press.profile[{nearer}] (gap {pairs[nearer][0]!r} m), the last pair "
            "the speed depends on",
            f"gaps between {pairs[order[first]][0]!r} m and {pairs[order[last]][0]!r} m; "
            "remove the pair",
        )  # fmt: skip
    if len(gaps) >= 2 and not any(low <= gap <= high for gap in gaps):
        reach = f"[{stop!r}, {start!r}] m" if start is not None else f">= {stop!r} m"
        warnings.warn(
            f"press.profile = {pairs}: no pair lies in the gaps the run reaches, {reach}; "
            "the closing speed of the whole run is extrapolated from the pairs",
            CaseWarning, stacklevel=1,
        )  # fmt: skip


class RheometerRunConfig(_Frozen):
    """Discretisation and end of the run (``end_time`` s and/or ``final_gap`` m);
    ``checkpoint_interval``: steps between two HDF5 checkpoints (~10 kB each at 50 cells)."""

    cells: Annotated[int, Field(ge=2, le=100_000)] = 50
    time_step: Annotated[float, Field(gt=0.0, le=1.0)] = 0.01
    end_time: PositiveFloat | None = 10.0
    final_gap: PositiveFloat | None = None
    checkpoint_interval: Annotated[int, Field(ge=1)] = 100


class RheometerCase(_Frozen):
    """A 1D press rheometer case (``solver = "rheometer"``)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")] = "rheometer"
    solver: Literal["rheometer"] = "rheometer"
    mold: MoldConfig = Field(default_factory=MoldConfig)
    charge: ChargeConfig = Field(default_factory=ChargeConfig)
    material: MaterialConfig = Field(default_factory=MaterialConfig)
    fibers: RheometerFibersConfig = Field(default_factory=RheometerFibersConfig)
    friction: FrictionConfig = Field(default_factory=TransitionFriction)
    press: PressConfig = Field(default_factory=PressConfig)
    sensors: list[Annotated[float, Field(ge=0.0)]] = Field(default_factory=list)
    run: RheometerRunConfig = Field(default_factory=RheometerRunConfig)

    @model_validator(mode="after")
    def _consistent(self) -> RheometerCase:
        if self.charge.length > self.mold.length:
            raise ValueError(
                f"charge.length = {self.charge.length!r} m is longer than mold.length = "
                f"{self.mold.length!r} m"
            )
        beyond = [x for x in self.sensors if x > self.mold.length]
        if beyond:
            raise ValueError(
                f"sensors: position {beyond[0]!r} m is outside the mold [0, {self.mold.length!r}] m"
            )
        fibers = self.fibers
        try:
            eta2(
                fibers.suspension, fibers.volume_fraction, fibers.aspect_ratio, 1.0,
                **fibers.suspension_parameters,
            )  # fmt: skip
        except (TypeError, ValueError) as error:
            raise ValueError(f"fibers: {error}") from None
        if self.run.end_time is None and self.run.final_gap is None:
            raise ValueError("run: give end_time or final_gap (or both)")
        if self.run.final_gap is not None and self.run.final_gap >= self.charge.thickness:
            raise ValueError(
                f"run.final_gap = {self.run.final_gap!r} m must be below charge.thickness = "
                f"{self.charge.thickness!r} m"
            )
        _check_reachable_profile(
            self.press, self.run.final_gap, "run.final_gap", self.charge.thickness,
            "charge.thickness",
        )  # fmt: skip
        return self


# --------------------------------------------------------------------------------------
# The 3D creeping flow in a mold cavity (solver = "flow")


class _MoldBase(_Frozen):
    temperature: PositiveFloat = 418.15


class FlatMoldConfig(_MoldBase):
    """Flat plates: ``flat_channel`` (open at x = length) or ``flat_box`` (closed);
    ``length`` x ``width`` in m, ``gap`` the initial gap in m; mold ``temperature`` K."""

    kind: Literal["flat_channel", "flat_box"] = "flat_box"
    length: PositiveFloat = 0.1
    width: PositiveFloat = 0.1
    gap: PositiveFloat = 0.005


class RibConfig(_Frozen):
    """A rib groove in the lower mold (see :class:`smcsim.geometry.Rib`)."""

    position: float
    direction: Literal["x", "y"] = "y"
    width: PositiveFloat
    height: PositiveFloat
    draft_deg: Annotated[float, Field(ge=0.0, lt=45.0)] = 0.0


class RibbedPlateConfig(_MoldBase):
    """A plate of ``thickness`` (m, the final gap) with rib grooves; ``resolution`` of the
    height-field raster in m."""

    kind: Literal["ribbed_plate"] = "ribbed_plate"
    length: PositiveFloat = 0.1
    width: PositiveFloat = 0.1
    thickness: PositiveFloat = 0.003
    ribs: list[RibConfig] = Field(default_factory=list)
    resolution: PositiveFloat = 0.0005


class DomeConfig(_MoldBase):
    """The double curved dome (thesis 8.1): footprint, wall thickness, height in m."""

    kind: Literal["dome"] = "dome"
    length: PositiveFloat = 0.120
    width: PositiveFloat = 0.094
    thickness: PositiveFloat = 0.002
    height: PositiveFloat = 0.020
    resolution: PositiveFloat = 0.001


MoldShape = Annotated[FlatMoldConfig | RibbedPlateConfig | DomeConfig, Field(discriminator="kind")]


class StackConfig(_Frozen):
    """A rectangular stack: lower corner ``origin`` and ``size`` in m, ``temperature`` K;
    ``draped = true`` lays it on the lower mold (``origin[2]`` its distance above the lower
    mold, ``size[2]`` its thickness; for curved molds)."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.05, 0.05, 0.005)
    temperature: PositiveFloat = 298.15
    draped: bool = False


class GridConfig(_Frozen):
    """Cartesian grid spacing (dx, dy, dz) in m (rounded down to fit the mold)."""

    spacing: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (2.5e-3, 2.5e-3, 0.5e-3)


class CavityRunConfig(_Frozen):
    """End of the run (``end_time`` s and/or ``final_gap`` m), output interval s,
    checkpoint interval in steps, front step fraction, linear solver tolerance."""

    end_time: PositiveFloat | None = None
    final_gap: PositiveFloat | None = None
    output_interval: PositiveFloat = 0.1
    checkpoint_interval: Annotated[int, Field(ge=1)] = 50
    front_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    max_step: PositiveFloat = 0.1
    rtol: Annotated[float, Field(gt=0.0, lt=1e-2)] = 1.0e-8
    max_steps: Annotated[int, Field(ge=1)] = 100_000


SideFriction = Annotated[HydrodynamicFriction | FreeSlip | NoSlip, Field(discriminator="model")]


class CavityMaterialConfig(MaterialConfig):
    """Material of a 3D case: as for the 1D model, plus ``compressible`` (true: the
    equation of state ``eos`` acts, the mass is conserved; false: incompressible)."""

    compressible: bool = True


class CavityFlowCase(_Frozen):
    """A 3D creeping-flow case (``solver = "flow"``): mold, stacks, material, friction on
    the mold faces and the side walls, press, grid, run and sensors ((x, y) in m)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")] = "flow"
    solver: Literal["flow"] = "flow"
    mold: MoldShape = Field(default_factory=FlatMoldConfig)
    charge: list[StackConfig] = Field(default_factory=lambda: [StackConfig()], min_length=1)
    material: CavityMaterialConfig = Field(default_factory=CavityMaterialConfig)
    friction: FrictionConfig = Field(default_factory=FreeSlip)
    side_friction: SideFriction = Field(default_factory=FreeSlip)
    press: PressConfig = Field(default_factory=PressConfig)
    grid: GridConfig = Field(default_factory=GridConfig)
    run: CavityRunConfig = Field(default_factory=CavityRunConfig)
    sensors: list[tuple[float, float]] = Field(default_factory=list)

    @model_validator(mode="after")
    def _consistent(self) -> CavityFlowCase:
        if self.run.end_time is None and self.run.final_gap is None:
            raise ValueError("run: give end_time or final_gap (or both)")
        if isinstance(self.friction, NoSlip):
            raise ValueError("friction: no_slip on the mold faces stops the flow; use "
                             "hydrodynamic with a large coefficient")  # fmt: skip
        mold, final_gap = self.mold, self.run.final_gap
        if isinstance(mold, FlatMoldConfig):
            start, start_name = mold.gap, "mold.gap"
            stop, stop_name = final_gap, "run.final_gap"
        else:  # the opened mold's start gap follows from the stacks; it closes at thickness
            start, start_name = None, ""
            if final_gap is not None and final_gap < mold.thickness:
                raise validate.error(
                    "run.final_gap", final_gap,
                    f"below mold.thickness = {mold.thickness!r} m, where the {mold.kind} mold "
                    "is closed", f">= {mold.thickness!r} m", "m",
                )  # fmt: skip
            stop = mold.thickness if final_gap is None else final_gap
            stop_name = "mold.thickness" if final_gap is None else "run.final_gap"
        _check_reachable_profile(self.press, stop, stop_name, start, start_name)
        _check_grid_memory(self)
        return self


BYTES_PER_CELL = 11_000
"""Peak memory of the 3D flow solver per grid cell (bytes): the slope of the peak resident
memory over the cell count of two-step runs of a flat box filled with a compressible
charge, 16 000 to 128 000 cells, is 10.1 - 10.9 kB per cell (Picard iterations on the
momentum system, its AMG hierarchy and Krylov vectors, the transport and the fields);
an incompressible charge needs about half. An upper estimate for the largest runs."""

LARGE_GRID_CELLS = 2_000_000
"""Cell count above which a 3D case gives a :class:`CaseWarning` (a run of hours)."""


def _grid_cells(case: CavityFlowCase) -> tuple[int, int, int]:
    """Estimated cell counts (nx, ny, nz) of the flow grid: the grid covers the mold's
    bounding box (:meth:`smcsim.geometry.grid.CartesianGrid.covering`), whose height is
    the gap of a flat mold; for a ribbed plate or a dome, the relief (the deepest rib, the
    dome height) plus the larger of the thickness and the highest stack top, as the mold
    opens to the stacks."""
    mold, (dx, dy, dz) = case.mold, case.grid.spacing
    if isinstance(mold, FlatMoldConfig):
        height = mold.gap
    else:
        relief = mold.height if isinstance(mold, DomeConfig) else max(
            (rib.height for rib in mold.ribs), default=0.0
        )  # fmt: skip
        top = max(stack.origin[2] + stack.size[2] for stack in case.charge)
        height = relief + max(mold.thickness, top)
    return tuple(
        max(math.ceil(extent / step * (1.0 - 1e-9)), 1)
        for extent, step in ((mold.length, dx), (mold.width, dy), (height, dz))
    )


def _check_grid_memory(case: CavityFlowCase) -> None:
    """``ValueError`` when the estimated memory of the grid, cells x
    :data:`BYTES_PER_CELL`, exceeds this machine's physical memory; a
    :class:`CaseWarning` above :data:`LARGE_GRID_CELLS` cells."""
    shape = _grid_cells(case)
    cells = math.prod(shape)
    need = cells * BYTES_PER_CELL
    memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    counts = " x ".join(str(n) for n in shape)
    estimate = (
        f"{cells:.3g} cells ({counts}) need about {need / 1e9:.3g} GB for the flow solver "
        f"({BYTES_PER_CELL / 1e3:g} kB per cell)"
    )
    if need > memory:
        largest = memory // BYTES_PER_CELL
        raise validate.error(
            "grid.spacing", case.grid.spacing,
            f"{estimate}, more than this machine's memory, {memory / 1e9:.3g} GB",
            f"a coarser spacing, at most {largest:.3g} cells", "m",
        )  # fmt: skip
    if cells > LARGE_GRID_CELLS:
        warnings.warn(
            f"grid.spacing = {validate.show(case.grid.spacing, 'm')}: {estimate}, more than "
            f"{LARGE_GRID_CELLS:.3g} cells; the run will take long",
            CaseWarning, stacklevel=1,
        )  # fmt: skip


# ---------------------------------------------------------------------------------------
# Direct Bundle Simulation driven by a prescribed flow (solver = "bundles")

BUNDLE_FLOWS = ("simple_shear", "planar_elongation", "uniaxial_elongation", "squeeze", "grid")


class BundleFlowConfig(_Frozen):
    """The driving flow: ``kind`` (simple_shear, planar_elongation, uniaxial_elongation,
    squeeze, grid), ``rate`` (1/s, shear or elongation), paste ``viscosity`` (Pa s),
    ``center`` (m); squeeze: ``initial_gap`` (m), ``speed`` (m/s), ``mode`` (planar,
    radial), ``slip``; grid: ``path`` to a flow run's ``fields.pvd`` and optionally the
    ``flow_case`` (file or built-in name) that run solved: its mold then bounds the
    bundles, its upper half moving with the run's ``history.csv`` gap."""

    kind: Literal["simple_shear", "planar_elongation", "uniaxial_elongation", "squeeze", "grid"] = (
        "simple_shear"
    )
    rate: Annotated[float, Field(allow_inf_nan=False)] = 1.0
    viscosity: PositiveFloat = 1.0e5
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_gap: PositiveFloat = 5.0e-3
    speed: PositiveFloat = 1.667e-3
    mode: Literal["planar", "radial"] = "planar"
    slip: bool = True
    path: str | None = None
    flow_case: str | None = None

    @model_validator(mode="after")
    def _grid_has_path(self) -> BundleFlowConfig:
        if self.kind == "grid" and not self.path:
            raise ValueError("flow.kind = 'grid' needs flow.path (a fields.pvd file)")
        if self.flow_case is not None and self.kind != "grid":
            raise ValueError("flow.flow_case bounds a grid flow; it needs flow.kind = 'grid'")
        return self


class _BundleShape(_Frozen):
    length: PositiveFloat = 0.025
    elements: Annotated[int, Field(ge=1, le=1000)] = 10
    area: PositiveFloat = 3.14159e-8
    width: PositiveFloat | None = None
    youngs_modulus: PositiveFloat = 72.0e9


class BundleLineConfig(_BundleShape):
    """One straight bundle: ``center`` (m), in-plane ``angle`` (degrees from x towards y)
    or a ``direction`` vector, nominal ``length`` (m) in ``elements`` segments, area
    (m^2), width (m; default the equivalent diameter), Young's modulus (Pa)."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angle: Annotated[float, Field(allow_inf_nan=False)] | None = None
    direction: tuple[float, float, float] | None = None

    @model_validator(mode="after")
    def _one_direction(self) -> BundleLineConfig:
        if (self.angle is None) == (self.direction is None):
            raise ValueError("give either angle (degrees) or direction (a vector)")
        if self.direction is not None and not np.linalg.norm(self.direction) > 0.0:
            raise ValueError("direction must be a non-zero vector")
        return self


class BundleStackConfig(_BundleShape):
    """A stack box filled with generated bundles (thesis 5.1.2): ``origin``, ``size`` (m),
    target ``volume_fraction``, ``initial_orientation`` (a state name), ``cut`` (delete
    the elements outside the box; false: only bundles wholly inside)."""

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.05, 0.05, 0.005)
    volume_fraction: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.01
    initial_orientation: str = "planar_isotropic"
    cut: bool = True

    @field_validator("initial_orientation")
    @classmethod
    def _known_state(cls, value: str) -> str:
        initial_state(value)
        return value


class InteractionConfig(_Frozen):
    """Bundle-bundle interaction (thesis 5.23 - 5.41): ``enabled``, penalty ``stiffness``
    (N/m), Coulomb ``friction``, ``lubrication``, ``gap_star0`` (G0*), lubrication
    ``interaction_range`` (multiple of the thickness)."""

    enabled: bool = True
    stiffness: PositiveFloat | None = None
    friction: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    lubrication: bool = True
    gap_star0: PositiveFloat | None = None
    interaction_range: PositiveFloat | None = None


class BundleRunConfig(_Frozen):
    """``end_time`` (s), largest step ``max_step`` (s), ``courant`` (a node moves at most
    that fraction of the bundle thickness per step), ``output_interval`` (s), generation
    ``seed``, ``inextensible`` bundles, ``bending`` stiffness (off: thread-like bundles as
    in the thesis), drag ``resistance`` law, checkpoint interval (steps), ``max_steps``."""

    end_time: PositiveFloat = 1.0
    max_step: PositiveFloat = 1.0e-3
    courant: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    output_interval: PositiveFloat = 0.1
    seed: Annotated[int, Field(ge=0)] = 1
    inextensible: bool = False
    bending: bool = False
    resistance: str = "tirado"
    checkpoint_interval: Annotated[int, Field(ge=1)] = 200
    max_steps: Annotated[int, Field(ge=1)] = 1_000_000


class MappingConfig(_Frozen):
    """Evaluation grid of the mapped fields: cell ``spacing`` (m) over the bundles'
    bounding box (none: no mapping), fiber-matrix separation ``threshold`` (volume
    fraction)."""

    spacing: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = None
    threshold: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.01


class MacroComparisonConfig(_Frozen):
    """Compare the bundles' global orientation tensor with ``orientation.evolve`` in the
    same (homogeneous) flow: ``model``, ``closure`` and the aspect ratio ``rp`` (the
    equivalent aspect ratio follows from ``equivalent``)."""

    enabled: bool = False
    model: str = "jeffery"
    closure: str = "ibof"
    aspect_ratio: PositiveFloat = 72.9
    equivalent: Literal["cox", "zhang", "none"] = "cox"

    @property
    def xi(self) -> float:
        """Shape factor from the equivalent aspect ratio of ``aspect_ratio``."""
        return float(shape_factor(_EQUIVALENT[self.equivalent](self.aspect_ratio)))

    @field_validator("model")
    @classmethod
    def _model(cls, value: str) -> str:
        return _check_model(value)

    @field_validator("closure")
    @classmethod
    def _closure(cls, value: str) -> str:
        return _check_closure(value)


class BundleCase(_Frozen):
    """A Direct Bundle Simulation in a prescribed flow (``solver = "bundles"``)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")] = "bundles"
    solver: Literal["bundles"] = "bundles"
    flow: BundleFlowConfig = Field(default_factory=BundleFlowConfig)
    line: list[BundleLineConfig] = Field(default_factory=list)
    stack: list[BundleStackConfig] = Field(default_factory=list)
    interaction: InteractionConfig = Field(default_factory=InteractionConfig)
    run: BundleRunConfig = Field(default_factory=BundleRunConfig)
    mapping: MappingConfig = Field(default_factory=MappingConfig)
    macro: MacroComparisonConfig = Field(default_factory=MacroComparisonConfig)

    @model_validator(mode="after")
    def _consistent(self) -> BundleCase:
        if not self.line and not self.stack:
            raise ValueError("give at least one [[line]] bundle or one [[stack]] of bundles")
        flow = self.flow
        if flow.kind == "squeeze":
            meeting = flow.initial_gap / flow.speed
            if self.run.end_time >= meeting:
                raise validate.error(
                    "run.end_time", self.run.end_time,
                    f"the squeeze flow's plates meet at t = flow.initial_gap / flow.speed = "
                    f"{flow.initial_gap!r} m / {flow.speed!r} m/s = {meeting:.6g} s",
                    f"end_time < {meeting:.6g} s", "s",
                )  # fmt: skip
        homogeneous = flow.kind != "grid" and (flow.kind != "squeeze" or flow.slip)
        if self.macro.enabled and not homogeneous:
            flow_text = "a flow field" if flow.kind == "grid" else "a no-slip squeeze flow"
            raise validate.error(
                "macro.enabled", True,
                f"the macro comparison needs a homogeneous flow, flow.kind = {flow.kind!r} "
                f"is {flow_text}",
                "false, or simple_shear, planar_elongation, uniaxial_elongation or a "
                "squeeze flow with slip = true",
            )  # fmt: skip
        macro = self.macro
        if (
            macro.enabled
            and macro.model != "jeffery"
            and not _differs_from_jeffery(macro.model, MODELS[macro.model].resolve({}),
                                          macro.closure)
        ):  # fmt: skip
            raise validate.error(
                "macro.model", macro.model,
                "runs as Jeffery's model: [macro] takes no model parameters and its "
                "interaction terms vanish at their defaults", "'jeffery'",
            )  # fmt: skip
        for index, stack in enumerate(self.stack):
            _check_bundle_fits(index, stack)
        return self


def _longest_whole_bundle(stack: BundleStackConfig) -> float:
    """The longest straight bundle (m) that fits wholly in the stack box: directions
    ``p = A0 . p_hat / |A0 . p_hat|`` (thesis 5.2) have ``p_i = 0`` where ``A0_ii = 0``,
    and a segment ``L p`` fits the box ``size`` iff ``L |p_i| <= size_i``, so ``L`` is at
    most the diagonal of the box over the axes with ``A0_ii > 0`` (the in-plane diagonal
    for ``planar_isotropic``, the length along x for ``unidirectional``)."""
    used = np.diag(initial_state(stack.initial_orientation)) > 0.0
    return float(np.linalg.norm(np.asarray(stack.size)[used]))


def _check_bundle_fits(index: int, stack: BundleStackConfig) -> None:
    """A stack's bundles longer than :func:`_longest_whole_bundle`: refused with ``cut =
    false`` (generation keeps only whole bundles, so none could be placed), a
    :class:`CaseWarning` with ``cut = true`` (every bundle is cut at the stack faces)."""
    longest = _longest_whole_bundle(stack)
    if stack.length <= longest * (1.0 + 1e-12):
        return
    where = (
        f"longer than the longest straight bundle that fits in the stack, {longest:.6g} m "
        f"(size {validate.show(stack.size, 'm')}, {stack.initial_orientation} directions)"
    )
    name = f"stack[{index}].length"
    if not stack.cut:
        raise validate.error(
            name, stack.length, f"{where}: with cut = false no bundle can be placed",
            f"length <= {longest:.6g} m, or cut = true", "m",
        )  # fmt: skip
    warnings.warn(
        str(validate.error(
            name, stack.length, f"{where}: every bundle is cut at the stack's faces",
            f"length <= {longest:.6g} m for whole bundles", "m",
        )),
        CaseWarning, stacklevel=1,
    )  # fmt: skip


class PatchMeshConfig(_Frozen):
    """The patch mesh: ``kind = "rectangle"`` (``length`` along x, ``width`` along y in
    m, ``element_size`` in m, ``element`` quad or triangle) or ``kind = "file"`` (``path``
    read by meshio, ``scale`` to m); fibers at ``fiber_angle`` degrees from x, or along
    ``fiber_direction`` [x, y, z] when given."""

    kind: Literal["rectangle", "file"] = "rectangle"
    length: PositiveFloat = 0.16
    width: PositiveFloat = 0.08
    element_size: PositiveFloat = 0.004
    element: Literal["quad", "triangle"] = "quad"
    path: str | None = None
    scale: PositiveFloat = 1.0
    fiber_angle: Annotated[float, Field(allow_inf_nan=False)] = 0.0
    fiber_direction: tuple[float, float, float] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> PatchMeshConfig:
        if self.kind == "file" and not self.path:
            raise ValueError("path: a mesh of kind 'file' needs the path of a mesh file")
        if self.fiber_direction is not None:
            norm = float(np.linalg.norm(self.fiber_direction))
            if not np.isfinite(norm) or norm == 0.0:
                raise ValueError(
                    f"fiber_direction = {list(self.fiber_direction)}: must be a finite, "
                    f"nonzero vector"
                )
        for name in ("length", "width"):
            if self.kind == "rectangle" and getattr(self, name) < self.element_size * (1 - 1e-9):
                raise ValueError(
                    f"element_size = {self.element_size} m is larger than the {name} "
                    f"{getattr(self, name)} m"
                )
        return self


class NodeSetConfig(_Frozen):
    """A named node set: the nodes in ``box = [[x0, y0], [x1, y1]]`` (m; or 3D corners)."""

    name: Annotated[str, Field(min_length=1)]
    box: tuple[tuple[float, ...], tuple[float, ...]]


PatchDirection = Literal["fiber", "transverse", "x", "y", "z"] | tuple[float, float, float]


class BoundaryConfig(_Frozen):
    """A clamp or support: the nodes of the set ``nodes`` follow a reference point along
    ``directions`` ("fiber", "transverse", "x", "y", "z" or vectors; "fixed" = x, y, z),
    which moves by ``motion`` (m) times the factor of ``table`` ([[time s, factor], ...]);
    other directions stay free."""

    name: Annotated[str, Field(min_length=1)]
    nodes: Annotated[str, Field(min_length=1)]
    directions: Literal["fixed"] | list[PatchDirection] = "fixed"
    motion: tuple[float, float, float] = (0.0, 0.0, 0.0)
    table: list[tuple[float, float]] = [(0.0, 0.0), (1.0, 1.0)]


class LoadConfig(_Frozen):
    """Force control: a total ``force`` (N, a vector) times the factor of ``table``
    ([[time s, factor], ...]), shared equally by the nodes of the set ``nodes``."""

    name: Annotated[str, Field(min_length=1)]
    nodes: Annotated[str, Field(min_length=1)]
    force: tuple[float, float, float]
    table: list[tuple[float, float]] = [(0.0, 0.0), (1.0, 1.0)]

    @field_validator("force")
    @classmethod
    def _nonzero(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        norm = float(np.linalg.norm(value))
        if not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"must be a finite, nonzero vector, got {list(value)}")
        return value


class PatchHistoryConfig(_Frozen):
    """What ``history.csv`` records: for a ``[[boundary]]``, its displacement along its
    motion and the reaction force there; for a ``[[load]]``, the mean displacement of its
    nodes along the force and the applied force. ``cross_section`` (m^2) adds the
    nominal stress."""

    boundary: str | None = None
    cross_section: PositiveFloat | None = None


class PatchRunConfig(_Frozen):
    """Time stepping: ``end_time`` s in ``steps`` equal steps, ``outputs`` VTU files
    (including t = 0); ``planar`` holds every node in its z plane; ``checkpoint_interval``
    steps between two HDF5 checkpoints; ``max_steps`` (optional) ends the run after that
    many steps (before ``end_time``)."""

    end_time: PositiveFloat = 1.0
    steps: Annotated[int, Field(ge=1, le=1_000_000)] = 100
    outputs: Annotated[int, Field(ge=1)] = 11
    planar: bool = True
    checkpoint_interval: Annotated[int, Field(ge=1)] = 50
    max_steps: Annotated[int, Field(ge=1)] | None = None


class PatchCase(_Frozen):
    """A UD patch under prescribed motion (``solver = "patch"``; smcsim.patches)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")] = "patch"
    solver: Literal["patch"] = "patch"
    temperature: PositiveFloat = 293.15
    mesh: PatchMeshConfig = Field(default_factory=PatchMeshConfig)
    node_set: list[NodeSetConfig] = Field(default_factory=list)
    boundary: list[BoundaryConfig] = Field(default_factory=list)
    load: list[LoadConfig] = Field(default_factory=list)
    material: PatchMaterial = Field(default_factory=PatchMaterial)
    run: PatchRunConfig = Field(default_factory=PatchRunConfig)
    history: PatchHistoryConfig = Field(default_factory=PatchHistoryConfig)
    sweep: dict[str, list[float | str]] = Field(default_factory=dict)

    @field_validator("temperature")
    @classmethod
    def _within_material_data(cls, value: float) -> float:
        """The material's matrix properties are given at 20 C and 80 C
        (:data:`~smcsim.patches.material.T_LOW`, ``T_HIGH``) and interpolated between
        them (held constant outside): a temperature outside is refused."""
        if not T_LOW <= value <= T_HIGH:
            raise ValueError(
                f"outside the material data, which is given at {T_LOW - 273.15:g} C and "
                f"{T_HIGH - 273.15:g} C and interpolated between them (expected in "
                f"[{T_LOW:g}, {T_HIGH:g}] K)"
            )
        return value

    @model_validator(mode="after")
    def _references(self) -> PatchCase:
        names = [b.name for b in self.boundary] + [load.name for load in self.load]
        if len(set(names)) != len(names):
            raise ValueError(f"boundary and load names must be unique, got {names}")
        if self.history.boundary is not None and self.history.boundary not in names:
            raise ValueError(
                f"history.boundary = {self.history.boundary!r} is not a [[boundary]] or "
                f"[[load]]; names: {', '.join(names) or 'none'}"
            )
        for key, values in self.sweep.items():
            if not values:
                raise ValueError(f"sweep.{key}: give at least one value")
        return self

    def runs(self) -> list[tuple[str, PatchCase]]:
        """One (label, case) per combination of the ``sweep`` values (the case itself
        when there is no sweep); every combination is validated like a case file."""
        if not self.sweep:
            return [(self.name, self)]
        combinations: list[dict[str, float | str]] = [{}]
        for key, values in self.sweep.items():
            combinations = [c | {key: v} for c in combinations for v in values]
        runs = []
        for overrides in combinations:
            data = self.model_dump(mode="python")
            data["sweep"] = {}
            for dotted, value in overrides.items():
                table = data
                *parents, leaf = dotted.split(".")
                for part in parents:
                    table = table.setdefault(part, {})
                table[leaf] = value
            label = ", ".join(f"{k.rsplit('.', 1)[-1]}={v:g}" if isinstance(v, float)
                              else f"{k}={v}" for k, v in overrides.items())  # fmt: skip
            try:
                runs.append((label, PatchCase.model_validate(data)))
            except ValidationError as error:
                raise CaseError(_format_errors(error, PatchCase, f"sweep run {label}")) from None
        return runs


SOLVER_CASES: dict[str, type[_Frozen]] = {
    "orientation": OrientationCase,
    "rheometer": RheometerCase,
    "flow": CavityFlowCase,
    "bundles": BundleCase,
    "patch": PatchCase,
}
"""The case model of each ``solver``."""

_SOLVERS = SOLVER_CASES


def _allowed_keys(model: type[BaseModel], location: tuple[Any, ...]) -> list[str] | None:
    """Field names of the sub-model at ``location`` (for unknown-key messages)."""
    current: Any = model
    for part in location[:-1]:
        field = getattr(current, "model_fields", {}).get(part)
        if field is None:
            return None
        current = field.annotation
    fields = getattr(current, "model_fields", None)
    return list(fields) if fields else None


def _annotation_at(model: type[BaseModel], location: tuple[Any, ...]) -> Any:
    """The type annotation of the entry at ``location`` (field names and list indices),
    or None where the location cannot be followed."""
    current: Any = model
    for part in location:
        candidates, current = _members(current), None
        for candidate in candidates:
            if isinstance(part, int) and get_origin(candidate) in (list, tuple):
                current = get_args(candidate)[0] if get_args(candidate) else None
            elif isinstance(part, str) and hasattr(candidate, "model_fields"):
                field = candidate.model_fields.get(part)
                current = None if field is None else field.annotation
            if current is not None:
                break
        if current is None:
            return None
    return current


def _members(annotation: Any) -> list[Any]:
    """``annotation`` unwrapped from ``Annotated`` and split into its union members."""
    if get_origin(annotation) is Annotated:
        return _members(get_args(annotation)[0])
    if get_origin(annotation) in (Union, UnionType):
        return [member for arg in get_args(annotation) for member in _members(arg)]
    return [annotation]


def _is_table(model: type[BaseModel], location: tuple[Any, ...]) -> bool:
    """Whether ``location`` is the case itself or one of its tables (a sub-model), where
    an error comes from a model validator and its input is the whole table."""
    if not location:
        return True
    annotation = _annotation_at(model, location)
    return annotation is not None and any(
        isinstance(member, type) and issubclass(member, BaseModel)
        for member in _members(annotation)
    )


def _format_errors(error: ValidationError, model: type[BaseModel], source: str) -> str:
    """One line per problem: ``key = value: message``; a check over a whole table (a
    model validator, whose message names its fields and values) gives ``table: message``,
    or the message alone for the case's top level."""
    lines = [f"invalid case {source}:"]
    for item in error.errors():
        location = tuple(item["loc"])
        key = ".".join(str(part) for part in location)
        value = item.get("input")
        if item["type"] == "extra_forbidden":
            allowed = _allowed_keys(model, location)
            hint = f"; allowed keys: {', '.join(allowed)}" if allowed else ""
            lines.append(f"  {key} = {value!r}: unknown key{hint}")
            continue
        message = item["msg"].removeprefix("Value error, ")
        if isinstance(value, dict) and item["type"] == "value_error" and _is_table(model, location):
            lines.append(f"  {key}: {message}" if key else f"  {message}")
        else:
            lines.append(f"  {key or '(top level)'} = {value!r}: {message}")
    return "\n".join(lines)


def parse_case(
    data: dict[str, Any], *, source: str = "<dict>"
) -> OrientationCase | RheometerCase | CavityFlowCase | BundleCase | PatchCase:
    """Validate a case dictionary (as read from TOML) into its frozen model."""
    solver = data.get("solver", "orientation")
    if solver not in _SOLVERS:
        raise CaseError(
            f"invalid case {source}:\n  solver = {solver!r}: allowed: {', '.join(_SOLVERS)}"
        )
    model = _SOLVERS[solver]
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise CaseError(_format_errors(error, model, source)) from None


BUILTIN_CASES = "smcsim.cases"


def builtin_case_names() -> tuple[str, ...]:
    """Names of the built-in cases shipped with smcsim."""
    folder = resources.files(BUILTIN_CASES)
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def read_case_data(path_or_name: str | Path | None) -> tuple[dict[str, Any], str]:
    """Read TOML from a file path or a built-in case name; returns (data, source label).

    ``None`` gives an empty case (all defaults).
    """
    if path_or_name is None:
        return {}, "(defaults and command-line options)"
    path = Path(path_or_name)
    if path.is_file() or (path.suffix == ".toml" and str(path_or_name) not in builtin_case_names()):
        if not path.is_file():
            raise CaseError(f"case file {path} does not exist")
        text, source = path.read_text(encoding="utf-8"), str(path)
    else:
        name = str(path_or_name)
        if name not in builtin_case_names():
            raise CaseError(
                f"{name!r} is neither a case file nor a built-in case; built-in cases: "
                f"{', '.join(builtin_case_names())}"
            )
        text = resources.files(BUILTIN_CASES).joinpath(f"{name}.toml").read_text("utf-8")
        source = f"built-in case {name!r}"
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as error:
        raise CaseError(f"invalid TOML in {source}: {error}") from None


def load_case(
    path_or_name: str | Path | None, overrides: dict[str, Any] | None = None
) -> OrientationCase:
    """Load and validate a case from a TOML file or a built-in case name.

    ``overrides`` maps dotted keys (``"orientation.model"``) to values applied before
    validation, so command-line options get the same checks and messages as the file.
    """
    data, source = read_case_data(path_or_name)
    for dotted, value in (overrides or {}).items():
        table = data
        *parents, leaf = dotted.split(".")
        for part in parents:
            table = table.setdefault(part, {})
        table[leaf] = value
    return parse_case(data, source=source)
