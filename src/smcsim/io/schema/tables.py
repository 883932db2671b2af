"""The tables every solver shares, with one vocabulary for the same physics:
``[mold]`` (its shapes: :mod:`smcsim.io.schema.molds`), ``[[charge]]``, ``[material]``,
``[fibers]``, ``[orientation]``, ``[friction]``, ``[press]``, ``[sensors]`` and the
base of ``[run]`` and ``[output]``. A solver's case takes the tables it needs; where a
solver needs other defaults it subclasses the table (the class says which)."""

from __future__ import annotations

import math
import warnings
from typing import Annotated, Any, ClassVar, Literal, Union

import numpy as np
from pydantic import (
    AfterValidator,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)

from smcsim.core import validate
from smcsim.geometry.charges import PolygonStack, Stack
from smcsim.io.schema.base import CaseWarning, PositiveFloat, Table
from smcsim.orientation import (
    CLOSURES,
    MODELS,
    cox_aspect_ratio,
    rate,
    shape_factor,
    zhang_aspect_ratio,
)
from smcsim.orientation.sampling import initial_state
from smcsim.rheology.eos import LinearEOS, TabulatedEOS
from smcsim.rheology.friction import FRICTION_LAWS
from smcsim.rheology.paste import CrossWLFViscosity, NewtonianViscosity
from smcsim.rheology.suspension import SUSPENSION_MODELS, eta2

__all__ = [
    "DEFAULT_ORIENTATION",
    "AnyCharge",
    "ChargeConfig",
    "FibersConfig",
    "FrictionConfig",
    "MaterialConfig",
    "OrientationConfig",
    "PolygonChargeConfig",
    "PressConfig",
    "SensorsConfig",
    "StackConfig",
    "SuspensionFibersConfig",
    "ThermalConfig",
    "check_reachable_profile",
]

# -- fibers and their orientation -----------------------------------------------------------

_EQUIVALENT = {"cox": cox_aspect_ratio, "zhang": zhang_aspect_ratio, "none": np.asarray}


def _check_state(value: str | list[list[float]]) -> str | list[list[float]]:
    initial_state(value)  # raises ValueError with the allowed names / the problem
    return value


def check_closure(value: str) -> str:
    """``value`` if it names a registered closure (ValueError listing them otherwise)."""
    CLOSURES[value]
    return value


def check_model(value: str) -> str:
    """``value`` if it names a registered orientation model."""
    MODELS[value]
    return value


_PROBE_STATE = np.array([[0.5, 0.1, 0.05], [0.1, 0.3, 0.02], [0.05, 0.02, 0.2]])
"""An orientation tensor (3, 3) with three distinct eigenvalues off the coordinate axes, at
which every interaction term of the registered models is nonzero (I - 3A != 0)."""
_PROBE_GRADIENT = np.array([[0.3, 1.0, 0.0], [0.0, -0.1, 0.0], [0.0, 0.0, -0.2]])
"""A velocity gradient (3, 3) in 1/s: shear plus a triaxial elongation."""
_PROBE_VALUE = 0.01
"""The value tried for a zero parameter to see whether it is an interaction parameter."""


def differs_from_jeffery(model: str, values: dict[str, float], closure: str) -> bool:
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
    if differs_from_jeffery(model, values, closure):
        return
    needed = [
        name
        for name, value in values.items()
        if value == 0.0 and differs_from_jeffery(model, values | {name: _PROBE_VALUE}, closure)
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


def check_parameters(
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
ClosureName = Annotated[str, AfterValidator(check_closure)]
ModelName = Annotated[str, AfterValidator(check_model)]
EquivalentRule = Literal["cox", "zhang", "none"]


class FibersConfig(Table):
    """The fibers: ``aspect_ratio`` rp = L/d, the rule for the equivalent ellipsoid's
    aspect ratio re (``cox``, ``zhang`` or ``none``: re = rp) and the
    ``initial_orientation`` (a named state or a 3 x 3 tensor)."""

    aspect_ratio: Annotated[float, Field(gt=1.0, le=1.0e5, allow_inf_nan=False)] = 25.0
    equivalent_aspect_ratio: EquivalentRule = "cox"
    initial_orientation: InitialOrientation = "isotropic"

    @property
    def equivalent_ratio(self) -> float:
        """Equivalent ellipsoid aspect ratio re."""
        return float(_EQUIVALENT[self.equivalent_aspect_ratio](self.aspect_ratio))

    @property
    def xi(self) -> float:
        """Shape factor ``(re^2 - 1)/(re^2 + 1)`` of the equivalent ellipsoid."""
        return float(shape_factor(self.equivalent_ratio))

    def initial_tensor(self) -> np.ndarray:
        """The initial orientation tensor (3, 3)."""
        return initial_state(self.initial_orientation)


class SuspensionFibersConfig(FibersConfig):
    """The fibers in a suspension (the press rheometer, the 3D flow): as
    :class:`FibersConfig`, plus the fiber ``volume_fraction``, the ``suspension`` model of
    eta2 (Shaqfeh-Fredrickson by default, with the isotropic C = -0.6634 unless
    ``suspension_parameters`` state another) and its ``suspension_parameters``, the
    ``shear_number`` and the ``interaction_coefficient`` of the anisotropic suspension
    stress; the aspect ratio is ``aspect_ratio`` or the fiber (bundle) ``length`` and
    ``diameter`` in m (rp = length / diameter); the initial orientation defaults to
    ``planar_isotropic`` (a laid-up SMC sheet)."""

    moved: ClassVar[dict[str, str]] = {
        "orientation_model": "orientation.model",
        "closure": "orientation.closure",
        "parameters": "orientation.parameters",
    }

    volume_fraction: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0
    suspension: str = "shaqfeh_fredrickson"
    suspension_parameters: dict[str, float | str] = Field(default_factory=dict)
    shear_number: Annotated[float, Field(ge=0.0)] = 0.0
    interaction_coefficient: Annotated[float, Field(ge=0.0)] = 0.0
    initial_orientation: InitialOrientation = "planar_isotropic"
    length: PositiveFloat | None = None
    diameter: PositiveFloat | None = None

    @field_validator("suspension")
    @classmethod
    def _known_suspension(cls, value: str) -> str:
        SUSPENSION_MODELS[value]
        return value

    @model_validator(mode="before")
    @classmethod
    def _length_and_diameter(cls, data: Any) -> Any:
        if not isinstance(data, dict) or ("length" not in data and "diameter" not in data):
            return data
        if "length" not in data or "diameter" not in data:
            given = "length" if "length" in data else "diameter"
            raise ValueError(
                f"{given} alone: give both length and diameter (rp = length / diameter), "
                "or aspect_ratio"
            )
        length, diameter = data["length"], data["diameter"]
        if not (isinstance(length, (int, float)) and isinstance(diameter, (int, float))) or (
            diameter <= 0
        ):
            return data  # the fields' own checks name the bad value
        ratio = length / diameter
        given = data.get("aspect_ratio")
        if given is not None and not math.isclose(given, ratio, rel_tol=1e-12):
            raise ValueError(
                f"aspect_ratio = {given!r} differs from length / diameter = {ratio!r}: give "
                "aspect_ratio or length and diameter"
            )
        return {**data, "aspect_ratio": ratio}

    @model_validator(mode="after")
    def _valid_suspension(self) -> SuspensionFibersConfig:
        try:
            eta2(
                self.suspension, self.volume_fraction, self.aspect_ratio, 1.0,
                **self.suspension_parameters,
            )  # fmt: skip
        except TypeError as error:  # an unknown parameter of the suspension model
            raise ValueError(str(error)) from None
        return self


DEFAULT_ORIENTATION = {"model": "folgar_tucker", "parameters": {"Ci": 0.01}}
"""The orientation table of an orientation case when it gives neither ``model`` nor
``parameters``: Folgar-Tucker with Ci = 0.01, as the built-in case ``shear_folgar_tucker``
and the orientation template."""


class OrientationConfig(Table):
    """The orientation model, its closure and the model's literature parameters. A model
    other than ``jeffery`` needs its interaction parameter (e.g. ``Ci``): without it the
    model is Jeffery's and is refused. In an orientation case a table without ``model``
    and ``parameters`` is :data:`DEFAULT_ORIENTATION`; elsewhere the default is
    ``jeffery``."""

    model: ModelName = "folgar_tucker"
    closure: ClosureName = "ibof"
    parameters: dict[str, float] = Field(default_factory=dict)

    @field_validator("parameters")
    @classmethod
    def _valid_parameters(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        return check_parameters(value, info.data.get("model"), info.data.get("closure"))

    @model_validator(mode="before")
    @classmethod
    def _default_orientation(cls, data: Any) -> Any:
        if isinstance(data, dict) and "model" not in data and "parameters" not in data:
            return {**DEFAULT_ORIENTATION, **data}
        return data

    def resolved_parameters(self) -> dict[str, float]:
        """All parameters of the model, defaults filled in."""
        return MODELS[self.model].resolve(self.parameters)


class JefferyOrientationConfig(Table):
    """The orientation model carried by a flow (the press rheometer's, or the model the
    bundles are compared with): as :class:`OrientationConfig` with ``jeffery`` as the
    default; ``model = "none"`` keeps the initial orientation (rheometer only)."""

    model: Literal["none"] | ModelName = "jeffery"
    closure: ClosureName = "ibof"
    parameters: dict[str, float] = Field(default_factory=dict)

    @field_validator("parameters")
    @classmethod
    def _valid_parameters(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        model = info.data.get("model")
        if model == "none":
            return value
        return check_parameters(value, model, info.data.get("closure"))

    def resolved_parameters(self) -> dict[str, float]:
        """All parameters of the model, defaults filled in (none for ``model = "none"``)."""
        return {} if self.model == "none" else MODELS[self.model].resolve(self.parameters)


# -- material -----------------------------------------------------------------------------


class ThermalConfig(Table):
    """Thermal properties: conductivity W/(m K), heat capacity J/(kg K), gap conductance
    to the molds W/(m^2 K) (``inf``: perfect contact) and, for the 3D solver, viscous
    heating. The 1D model uses them for the mean temperature (4.26); without them (the
    default) a run is isothermal at the charge temperature."""

    conductivity: PositiveFloat = 0.5
    heat_capacity: PositiveFloat = 1530.0
    gap_conductance: Annotated[float, Field(gt=0.0)] = 1000.0
    viscous_heating: bool = False


class MaterialConfig(Table):
    """The SMC: ``density`` (kg/m^3), paste ``viscosity`` model, equation of state
    ``eos``, ``thermal`` properties and ``compressible`` (true: the equation of state
    acts and the mass is conserved; false: incompressible; the 1D press rheometer is
    compressible)."""

    density: PositiveFloat = 1900.0
    viscosity: Annotated[NewtonianViscosity | CrossWLFViscosity, Field(discriminator="model")] = (
        Field(default_factory=CrossWLFViscosity)
    )
    eos: Annotated[LinearEOS | TabulatedEOS, Field(discriminator="model")] = Field(
        default_factory=LinearEOS
    )
    thermal: ThermalConfig | None = None
    compressible: bool = True


# -- charge, sensors ----------------------------------------------------------------------


class ChargeConfig(Table):
    """A rectangular stack of SMC (``kind = "box"``, the default): lower corner
    ``origin`` and ``size`` (length, width, thickness) in m, ``temperature`` K;
    ``draped = true`` lays it on the lower mold (``origin[2]`` its distance above the
    lower mold, ``size[2]`` its thickness; for curved molds); ``initial_orientation`` the
    fiber orientation of this stack (a named state or a 3 x 3 tensor; default: the
    ``[fibers]`` table's)."""

    moved: ClassVar[dict[str, str]] = {"length": "size[0]", "thickness": "size[2]"}

    kind: Literal["box"] = "box"
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.05, 0.05, 0.005)
    temperature: PositiveFloat = 298.15
    draped: bool = False
    initial_orientation: InitialOrientation | None = None

    def build(self) -> Stack:
        """The stack of the geometry layer."""
        return Stack(
            origin=self.origin, size=self.size, temperature=self.temperature, draped=self.draped
        )


class PolygonChargeConfig(Table):
    """A stack whose footprint is a polygon in the plane (``kind = "polygon"``):
    ``vertices`` [[x, y], ...] in m (either orientation, not self-crossing), lower
    ``z`` and ``thickness`` in m, ``temperature`` K, ``draped`` and
    ``initial_orientation`` as for a box."""

    kind: Literal["polygon"]
    vertices: Annotated[list[tuple[float, float]], Field(min_length=3)]
    z: float = 0.0
    thickness: PositiveFloat = 0.005
    temperature: PositiveFloat = 298.15
    draped: bool = False
    initial_orientation: InitialOrientation | None = None

    @model_validator(mode="after")
    def _valid_outline(self) -> PolygonChargeConfig:
        self.build()  # refuses self-crossing or zero-area outlines
        return self

    def build(self) -> PolygonStack:
        """The stack of the geometry layer."""
        return PolygonStack(
            vertices=np.asarray(self.vertices, dtype=float), thickness=self.thickness,
            temperature=self.temperature, origin_z=self.z, draped=self.draped,
        )  # fmt: skip

    @property
    def origin(self) -> tuple[float, float, float]:
        """Lower corner (m) of the bounding box."""
        low = np.min(np.asarray(self.vertices), axis=0)
        return (float(low[0]), float(low[1]), self.z)

    @property
    def size(self) -> tuple[float, float, float]:
        """Extent (m) of the bounding box; ``size[2]`` the thickness."""
        points = np.asarray(self.vertices)
        extent = np.max(points, axis=0) - np.min(points, axis=0)
        return (float(extent[0]), float(extent[1]), self.thickness)


def _charge_kind(value: Any) -> str:
    if isinstance(value, dict):
        return value.get("kind", "box")
    return getattr(value, "kind", "box")


#: A ``[[charge]]`` entry of a 3D case: a box (the default) or a polygon, by ``kind``.
AnyCharge = Annotated[
    Annotated[ChargeConfig, Tag("box")] | Annotated[PolygonChargeConfig, Tag("polygon")],
    Discriminator(_charge_kind),
]

StackConfig = ChargeConfig


class SensorsConfig(Table):
    """Pressure sensors in the lower mold: ``positions`` [[x, y], ...] in m (the 1D
    model reads the pressure at x)."""

    positions: list[tuple[float, float]] = Field(default_factory=list)


# -- friction, press ------------------------------------------------------------------------

#: Every registered friction law (``rheology.friction.FRICTION_LAWS``), by its ``model``.
FrictionConfig = Annotated[
    Union[tuple(FRICTION_LAWS[name] for name in FRICTION_LAWS)],  # noqa: UP007
    Field(discriminator="model"),
]


class PressConfig(Table):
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


def check_reachable_profile(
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
