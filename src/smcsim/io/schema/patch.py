"""A UD patch under prescribed motion (``solver = "patch"``; :mod:`smcsim.patches`)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from smcsim.io.schema.base import CaseError, CaseName, PositiveFloat, Table
from smcsim.patches.material import T_HIGH, T_LOW, PatchMaterial

__all__ = [
    "BoundaryConfig",
    "LoadConfig",
    "NodeSetConfig",
    "PatchCase",
    "PatchHistoryConfig",
    "PatchMeshConfig",
    "PatchOutputConfig",
    "PatchRunConfig",
]


class PatchMeshConfig(Table):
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


class NodeSetConfig(Table):
    """A named node set: the nodes in ``box = [[x0, y0], [x1, y1]]`` (m; or 3D corners)."""

    name: Annotated[str, Field(min_length=1)]
    box: tuple[tuple[float, ...], tuple[float, ...]]


PatchDirection = Literal["fiber", "transverse", "x", "y", "z"] | tuple[float, float, float]


class BoundaryConfig(Table):
    """A clamp or support: the nodes of the set ``nodes`` follow a reference point along
    ``directions`` ("fiber", "transverse", "x", "y", "z" or vectors; "fixed" = x, y, z),
    which moves by ``motion`` (m) times the factor of ``table`` ([[time s, factor], ...]);
    other directions stay free."""

    name: Annotated[str, Field(min_length=1)]
    nodes: Annotated[str, Field(min_length=1)]
    directions: Literal["fixed"] | list[PatchDirection] = "fixed"
    motion: tuple[float, float, float] = (0.0, 0.0, 0.0)
    table: list[tuple[float, float]] = Field(default_factory=lambda: [(0.0, 0.0), (1.0, 1.0)])


class LoadConfig(Table):
    """Force control: a total ``force`` (N, a vector) times the factor of ``table``
    ([[time s, factor], ...]), shared equally by the nodes of the set ``nodes``."""

    name: Annotated[str, Field(min_length=1)]
    nodes: Annotated[str, Field(min_length=1)]
    force: tuple[float, float, float]
    table: list[tuple[float, float]] = Field(default_factory=lambda: [(0.0, 0.0), (1.0, 1.0)])

    @field_validator("force")
    @classmethod
    def _nonzero(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        norm = float(np.linalg.norm(value))
        if not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"must be a finite, nonzero vector, got {list(value)}")
        return value


class PatchHistoryConfig(Table):
    """What ``history.csv`` records: for a ``[[boundary]]``, its displacement along its
    motion and the reaction force there; for a ``[[load]]``, the mean displacement of its
    nodes along the force and the applied force. ``cross_section`` (m^2) adds the
    nominal stress."""

    boundary: str | None = None
    cross_section: PositiveFloat | None = None


class PatchRunConfig(Table):
    """Time stepping: ``end_time`` s in ``steps`` equal steps; ``planar`` holds every node
    in its z plane; ``max_steps`` (optional) ends the run after that many steps (before
    ``end_time``)."""

    moved: ClassVar[dict[str, str]] = {
        "outputs": "output.count",
        "checkpoint_interval": "output.checkpoint_interval",
    }

    end_time: PositiveFloat = 1.0
    steps: Annotated[int, Field(ge=1, le=1_000_000)] = 100
    planar: bool = True
    max_steps: Annotated[int, Field(ge=1)] | None = None


class PatchOutputConfig(Table):
    """``count``: VTU files written (including t = 0); ``checkpoint_interval``: steps
    between two HDF5 checkpoints."""

    count: Annotated[int, Field(ge=1)] = 11
    checkpoint_interval: Annotated[int, Field(ge=1)] = 50


class PatchCase(Table):
    """A UD patch under prescribed motion (``solver = "patch"``; smcsim.patches)."""

    name: CaseName = "patch"
    solver: Literal["patch"] = "patch"
    temperature: PositiveFloat = 293.15
    mesh: PatchMeshConfig = Field(default_factory=PatchMeshConfig)
    node_set: list[NodeSetConfig] = Field(default_factory=list)
    boundary: list[BoundaryConfig] = Field(default_factory=list)
    load: list[LoadConfig] = Field(default_factory=list)
    material: PatchMaterial = Field(default_factory=PatchMaterial)
    run: PatchRunConfig = Field(default_factory=PatchRunConfig)
    output: PatchOutputConfig = Field(default_factory=PatchOutputConfig)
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
                from smcsim.io.schema.loading import format_errors

                raise CaseError(format_errors(error, PatchCase, f"sweep run {label}")) from None
        return runs
