"""The 3D creeping flow in a mold cavity (``solver = "flow"``)."""

from __future__ import annotations

import math
import os
import warnings
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field, model_validator

from smcsim.core import validate
from smcsim.geometry.charges import Insert
from smcsim.io.schema.base import CaseName, CaseWarning, PositiveFloat, Table, moved_keys
from smcsim.io.schema.bundles import CoupledBundlesConfig
from smcsim.io.schema.molds import FlatBoxShape, MoldConfig
from smcsim.io.schema.tables import (
    AnyCharge,
    ChargeConfig,
    FrictionConfig,
    JefferyOrientationConfig,
    MaterialConfig,
    PressConfig,
    SensorsConfig,
    SuspensionFibersConfig,
    check_reachable_profile,
)
from smcsim.rheology.friction import FreeSlip, HydrodynamicFriction, NoSlip

__all__ = [
    "BYTES_PER_CELL",
    "LARGE_GRID_CELLS",
    "CavityFlowCase",
    "CavityOutputConfig",
    "CavityRunConfig",
    "GridConfig",
    "InsertConfig",
]


class GridConfig(Table):
    """Cartesian grid spacing (dx, dy, dz) in m (rounded down to fit the mold)."""

    spacing: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (2.5e-3, 2.5e-3, 0.5e-3)


class InsertConfig(Table):
    """A metal insert resting on the lower mold (one ``[[insert]]`` table each): a box
    with lower corner ``origin`` [x, y, z] and ``size`` [lx, ly, lz] in m. Its bottom lies
    at or below the lower mold over its whole footprint (it may reach into the mold) and
    its top below the upper mold at stroke 0 and at the final gap; it raises the cavity's
    floor to its top, and the SMC flows around and over it (its sides are fixed walls).
    Inserts may not overlap each other or a stack."""

    origin: tuple[float, float, float]
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat]

    def build(self) -> Insert:
        """The insert of the geometry layer."""
        return Insert(origin=self.origin, size=self.size)


class CavityRunConfig(Table):
    """End of the run (``end_time`` s and/or ``final_gap`` m; ``max_steps``), the front
    step fraction, the largest time step (s), the linear solver tolerance and, with
    fibers, how their orientation is carried (``orientation_transport``: ``first_order``,
    donor cell as the mass, or ``second_order``, limited face values that keep a knit line
    sharper)."""

    moved: ClassVar[dict[str, str]] = {
        "output_interval": "output.interval",
        "checkpoint_interval": "output.checkpoint_interval",
    }

    end_time: PositiveFloat | None = None
    final_gap: PositiveFloat | None = None
    front_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.25
    max_step: PositiveFloat = 0.1
    rtol: Annotated[float, Field(gt=0.0, lt=1e-2)] = 1.0e-8
    max_steps: Annotated[int, Field(ge=1)] = 100_000
    orientation_transport: Literal["first_order", "second_order"] = "first_order"


class CavityOutputConfig(Table):
    """``interval``: time between two field outputs (s); ``checkpoint_interval``: steps
    between two HDF5 checkpoints."""

    interval: PositiveFloat = 0.1
    checkpoint_interval: Annotated[int, Field(ge=1)] = 50


SideFriction = Annotated[HydrodynamicFriction | FreeSlip | NoSlip, Field(discriminator="model")]


class CavityFlowCase(Table):
    """A 3D creeping-flow case (``solver = "flow"``): mold, stacks, inserts resting on
    the lower mold (``[[insert]]``, none by default), material, friction on the mold faces
    and the side walls, press, grid, run, output and sensors; optional ``[fibers]`` whose
    orientation the flow carries and evolves with ``[orientation]`` and whose anisotropic
    viscosity acts in the momentum balance (:class:`SuspensionFibersConfig`; none: the
    paste alone), and optional ``[bundles]`` that the flow drives as it runs
    (:class:`CoupledBundlesConfig`)."""

    @property
    def orientation_model(self) -> JefferyOrientationConfig:
        """The ``[orientation]`` table, Jeffery with IBOF where the case gives none."""
        return self.orientation if self.orientation is not None else JefferyOrientationConfig()

    name: CaseName = "flow"
    solver: Literal["flow"] = "flow"
    mold: MoldConfig = Field(default_factory=FlatBoxShape)
    charge: list[AnyCharge] = Field(default_factory=lambda: [ChargeConfig()], min_length=1)
    insert: list[InsertConfig] = Field(default_factory=list)
    material: MaterialConfig = Field(default_factory=MaterialConfig)
    friction: FrictionConfig = Field(default_factory=FreeSlip)
    side_friction: SideFriction = Field(default_factory=FreeSlip)
    press: PressConfig = Field(default_factory=PressConfig)
    grid: GridConfig = Field(default_factory=GridConfig)
    run: CavityRunConfig = Field(default_factory=CavityRunConfig)
    output: CavityOutputConfig = Field(default_factory=CavityOutputConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    fibers: SuspensionFibersConfig | None = None
    orientation: JefferyOrientationConfig | None = None
    bundles: CoupledBundlesConfig | None = None

    @model_validator(mode="before")
    @classmethod
    def _old_layout(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("sensors"), list):
            raise moved_keys([("sensors", data["sensors"], "[sensors] positions = [[x, y], ...]")])
        return data

    @model_validator(mode="after")
    def _consistent(self) -> CavityFlowCase:
        if self.run.end_time is None and self.run.final_gap is None:
            raise ValueError("run: give end_time or final_gap (or both)")
        if self.orientation is not None and self.fibers is None:
            raise ValueError("orientation: the orientation model needs the [fibers] it acts on")
        if isinstance(self.friction, NoSlip):
            raise ValueError("friction: no_slip on the mold faces stops the flow; use "
                             "hydrodynamic with a large coefficient")  # fmt: skip
        mold, final_gap = self.mold, self.run.final_gap
        if mold.start_gap is not None:
            start, start_name = mold.start_gap, "mold.gap"
            stop, stop_name = final_gap, "run.final_gap"
        else:  # the opened mold's start gap follows from the stacks; it closes at thickness
            start, start_name = None, ""
            closed = mold.closed_thickness
            closed_name = "mold.thickness" if "thickness" in type(mold).model_fields else (
                f"the {mold.kind} mold's thinnest wall"
            )  # fmt: skip
            if final_gap is not None and final_gap < closed:
                raise validate.error(
                    "run.final_gap", final_gap,
                    f"below {closed_name} = {closed!r} m, where the {mold.kind} mold "
                    "is closed", f">= {closed!r} m", "m",
                )  # fmt: skip
            stop = closed if final_gap is None else final_gap
            stop_name = closed_name if final_gap is None else "run.final_gap"
        check_reachable_profile(self.press, stop, stop_name, start, start_name)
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
    the gap of a flat mold; for a mold given by its closed shape, the relief plus the
    larger of the thickness and the highest stack top, as the mold opens to the stacks
    (:meth:`smcsim.geometry.mold_shapes.MoldShape.grid_height`)."""
    mold, (dx, dy, dz) = case.mold, case.grid.spacing
    top = max(stack.origin[2] + stack.size[2] for stack in case.charge)
    height = mold.grid_height(top)
    length, width = mold.footprint
    return tuple(
        max(math.ceil(extent / step * (1.0 - 1e-9)), 1)
        for extent, step in ((length, dx), (width, dy), (height, dz))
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
