"""The orientation case (``solver = "orientation"``): a fiber orientation tensor in a
homogeneous flow::

    name = "shear_folgar_tucker"
    solver = "orientation"

    [flow]                      # simple_shear | planar_elongation | uniaxial_elongation
                                # | shear_elongation
    kind = "simple_shear"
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

    [output]
    count = 201                 # number of output times, including t = 0
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, field_validator

from smcsim.io.schema.base import CaseName, PositiveFloat, Table
from smcsim.io.schema.tables import FibersConfig, OrientationConfig

__all__ = ["FlowConfig", "OrientationCase", "OrientationOutputConfig", "RunConfig"]

HOMOGENEOUS_FLOWS = ("simple_shear", "planar_elongation", "uniaxial_elongation", "shear_elongation")
"""The homogeneous flows of a case, by ``flow.kind``."""

_FLOW_FUNCTIONS = {"simple_shear": "shear"}
"""``flow.kind`` -> the name in :data:`smcsim.orientation.FLOWS` where they differ."""


def check_flow_kind(value: object) -> object:
    """Refuse the old name ``shear`` of ``simple_shear`` (before validation)."""
    if value == "shear":
        raise ValueError("renamed: write 'simple_shear'")
    return value


class FlowConfig(Table):
    """A homogeneous flow: ``kind``, ``rate`` (1/s: the shear rate, or the elongation
    rate of an elongation) and ``elongation_rate`` (1/s, shear_elongation only)."""

    kind: Literal[HOMOGENEOUS_FLOWS] = "simple_shear"
    rate: PositiveFloat = 1.0
    elongation_rate: PositiveFloat = 0.1

    @field_validator("kind", mode="before")
    @classmethod
    def _old_kind(cls, value: object) -> object:
        return check_flow_kind(value)

    @property
    def function_name(self) -> str:
        """The flow's name in :data:`smcsim.orientation.FLOWS` (for ``make_flow``)."""
        return _FLOW_FUNCTIONS.get(self.kind, self.kind)


class RunConfig(Table):
    """Extent and accuracy of the integration: the shear or Hencky ``strain``, relative
    and absolute tolerances of the integrator."""

    moved: ClassVar[dict[str, str]] = {"outputs": "output.count"}

    strain: Annotated[float, Field(gt=0.0, le=1.0e6, allow_inf_nan=False)] = 50.0
    rtol: Annotated[float, Field(gt=0.0, le=1.0e-2)] = 1.0e-8
    atol: Annotated[float, Field(gt=0.0, le=1.0e-2)] = 1.0e-10


class OrientationOutputConfig(Table):
    """``count``: the number of output times, equally spaced in strain, including 0;
    ``checkpoint_interval``: outputs between two HDF5 checkpoints of a run with a results
    folder."""

    count: Annotated[int, Field(ge=2, le=100_000)] = 201
    checkpoint_interval: Annotated[int, Field(ge=1)] = 50


class OrientationCase(Table):
    """A homogeneous-flow orientation case (``solver = "orientation"``)."""

    name: CaseName = "orientation"
    solver: Literal["orientation"] = "orientation"
    flow: FlowConfig = Field(default_factory=FlowConfig)
    fibers: FibersConfig = Field(default_factory=FibersConfig)
    orientation: OrientationConfig = Field(default_factory=OrientationConfig)
    run: RunConfig = Field(default_factory=RunConfig)
    output: OrientationOutputConfig = Field(default_factory=OrientationOutputConfig)
