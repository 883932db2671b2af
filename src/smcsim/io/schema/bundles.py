"""Direct Bundle Simulation driven by a prescribed flow (``solver = "bundles"``)."""

from __future__ import annotations

import warnings
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from smcsim.core import validate
from smcsim.io.schema.base import CaseName, CaseWarning, PositiveFloat, Table
from smcsim.io.schema.orientation import check_flow_kind
from smcsim.io.schema.tables import FibersConfig, JefferyOrientationConfig
from smcsim.orientation.sampling import initial_state

__all__ = [
    "BUNDLE_FLOWS",
    "BundleCase",
    "BundleFlowConfig",
    "BundleLineConfig",
    "BundleOutputConfig",
    "BundleRunConfig",
    "BundleStackConfig",
    "BundleStepConfig",
    "CoupledBundlesConfig",
]


BUNDLE_FLOWS = ("simple_shear", "planar_elongation", "uniaxial_elongation", "squeeze", "grid")


class BundleFlowConfig(Table):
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

    @field_validator("kind", mode="before")
    @classmethod
    def _old_kind(cls, value: object) -> object:
        return check_flow_kind(value)

    @model_validator(mode="after")
    def _grid_has_path(self) -> BundleFlowConfig:
        if self.kind == "grid" and not self.path:
            raise ValueError("flow.kind = 'grid' needs flow.path (a fields.pvd file)")
        if self.flow_case is not None and self.kind != "grid":
            raise ValueError("flow.flow_case bounds a grid flow; it needs flow.kind = 'grid'")
        return self


class _BundleShape(Table):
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


class InteractionConfig(Table):
    """Bundle-bundle interaction (thesis 5.23 - 5.41): ``enabled``, penalty ``stiffness``
    (N/m), Coulomb ``friction``, ``lubrication``, ``gap_star0`` (G0*), lubrication
    ``interaction_range`` (multiple of the thickness) and the ``scheme``: ``explicit`` (the
    forces of the last step's velocities, capped for stability), ``implicit`` (friction,
    lubrication and penalty act on the step's own velocities, no caps: the bundles of a
    step are one coupled system) or none: implicit in two-way coupled flow runs, explicit
    otherwise."""

    enabled: bool = True
    stiffness: PositiveFloat | None = None
    friction: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    lubrication: bool = True
    gap_star0: PositiveFloat | None = None
    interaction_range: PositiveFloat | None = None
    scheme: Literal["explicit", "implicit"] | None = None


class BundleStepConfig(Table):
    """The bundles' step control and model: largest step ``max_step`` (s), ``courant``
    (a node moves at most that fraction of the bundle thickness per step), generation
    ``seed``, ``inextensible`` bundles, ``bending`` stiffness (off: thread-like bundles
    as in the thesis), drag ``resistance`` law and its ``drag_aspect``: ``segment`` (each
    segment resists as a cylinder of its own length) or ``bundle`` (each takes its share of
    the resistance of its whole bundle: the segments of a slender bundle screen each
    other)."""

    max_step: PositiveFloat = 1.0e-3
    courant: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    seed: Annotated[int, Field(ge=0)] = 1
    inextensible: bool = False
    bending: bool = False
    resistance: str = "tirado"
    drag_aspect: Literal["segment", "bundle"] = "segment"


class BundleRunConfig(BundleStepConfig):
    """The end of the run, ``end_time`` (s) or after ``max_steps`` steps, and the
    bundles' step control and model (:class:`BundleStepConfig`)."""

    moved: ClassVar[dict[str, str]] = {
        "output_interval": "output.interval",
        "checkpoint_interval": "output.checkpoint_interval",
    }

    end_time: PositiveFloat = 1.0
    max_steps: Annotated[int, Field(ge=1)] = 1_000_000


class BundleOutputConfig(Table):
    """``interval``: time between two outputs of the bundles (s);
    ``checkpoint_interval``: steps between two HDF5 checkpoints."""

    interval: PositiveFloat = 0.1
    checkpoint_interval: Annotated[int, Field(ge=1)] = 200


class MappingConfig(Table):
    """Evaluation grid of the mapped fields: cell ``spacing`` (m) over the bundles'
    bounding box (none: no mapping), fiber-matrix separation ``threshold`` (volume
    fraction)."""

    spacing: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = None
    threshold: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.01


class MacroComparisonConfig(Table):
    """``enabled``: compare the bundles' global orientation tensor with
    ``orientation.evolve`` in the same (homogeneous) flow, with the case's
    ``[orientation]`` model and closure and the ``[fibers]`` aspect ratio."""

    moved: ClassVar[dict[str, str]] = {
        "model": "orientation.model",
        "closure": "orientation.closure",
        "aspect_ratio": "fibers.aspect_ratio",
        "equivalent": "fibers.equivalent_aspect_ratio",
    }

    enabled: bool = False


class MacroFibersConfig(FibersConfig):
    """The fibers of the macroscopic model the bundles are compared with (``[macro]``):
    ``aspect_ratio`` rp (72.9: the thesis's SMC bundles) and the rule for re; the initial
    orientation is the bundles' own."""

    aspect_ratio: Annotated[float, Field(gt=1.0, le=1.0e5, allow_inf_nan=False)] = 72.9


class BundleCase(Table):
    """A Direct Bundle Simulation in a prescribed flow (``solver = "bundles"``)."""

    name: CaseName = "bundles"
    solver: Literal["bundles"] = "bundles"
    flow: BundleFlowConfig = Field(default_factory=BundleFlowConfig)
    line: list[BundleLineConfig] = Field(default_factory=list)
    stack: list[BundleStackConfig] = Field(default_factory=list)
    interaction: InteractionConfig = Field(default_factory=InteractionConfig)
    run: BundleRunConfig = Field(default_factory=BundleRunConfig)
    output: BundleOutputConfig = Field(default_factory=BundleOutputConfig)
    mapping: MappingConfig = Field(default_factory=MappingConfig)
    macro: MacroComparisonConfig = Field(default_factory=MacroComparisonConfig)
    orientation: JefferyOrientationConfig = Field(default_factory=JefferyOrientationConfig)
    fibers: MacroFibersConfig = Field(default_factory=MacroFibersConfig)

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
        orientation = self.orientation
        if self.macro.enabled and orientation.model == "none":
            raise validate.error(
                "orientation.model", "none", "the macro comparison needs an orientation model",
                "a registered model, e.g. 'jeffery'",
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


class CoupledBundlesConfig(Table):
    """Bundles that a 3D flow case drives as it runs (``[bundles]`` of a flow case;
    :mod:`smcsim.simulation.coupled`): ``[[bundles.line]]`` and ``[[bundles.stack]]`` as
    ``[[line]]`` and ``[[stack]]`` of a bundle case, ``[bundles.interaction]``,
    ``[bundles.mapping]`` and ``[bundles.run]``, the bundles' step control (sub-steps
    within each flow step). ``coupling``: ``one_way`` (the SMC does not feel the bundles)
    or ``two_way`` (the bundles in the momentum solve, implicit: the flow step is also
    limited by the bundles' Courant step; contacts and bending are not coupled yet and are
    refused). The flow case sets the end of the run and the outputs."""

    coupling: Literal["one_way", "two_way"] = "one_way"
    line: list[BundleLineConfig] = Field(default_factory=list)
    stack: list[BundleStackConfig] = Field(default_factory=list)
    interaction: InteractionConfig = Field(default_factory=InteractionConfig)
    run: BundleStepConfig = Field(default_factory=BundleStepConfig)
    mapping: MappingConfig = Field(default_factory=MappingConfig)

    @model_validator(mode="after")
    def _some_bundles(self) -> CoupledBundlesConfig:
        if not self.line and not self.stack:
            raise ValueError("give at least one [[bundles.line]] or one [[bundles.stack]]")
        for index, stack in enumerate(self.stack):
            _check_bundle_fits(index, stack)
        return self

    def bundle_case(self, name: str) -> BundleCase:
        """The bundle case of these bundles (its ``[flow]``, end and outputs unused)."""
        return BundleCase(
            name=name, line=self.line, stack=self.stack, interaction=self.interaction,
            run=BundleRunConfig(**self.run.model_dump()), mapping=self.mapping,
        )  # fmt: skip
