"""The 1D press rheometer case (``solver = "rheometer"``; thesis 4.2, 4.3).

It reads the tables of a 3D flow case and takes what the 1D model needs: from the flat
``[mold]`` its length, width and temperature; from the one ``[[charge]]`` (at the closed
end, over the whole width) its length ``size[0]``, thickness ``size[2]`` and
temperature; from ``[sensors]`` the x of each position; from ``[grid]`` the cell count
along the charge (``cells``, or ``spacing[0]``). The 1D model starts at contact, where
the gap is the charge thickness; a larger ``mold.gap`` adds press travel that carries
no force and is not simulated. The settings of the 3D solver alone
(:data:`THREE_D_SETTINGS`) are dropped with a warning, so a 3D case file runs as a 1D
case with ``solver = "rheometer"`` (its material must be compressible, its mold a
``flat_box``).
"""

from __future__ import annotations

import math
import warnings
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field, model_validator

from smcsim.core import validate
from smcsim.io.schema.base import CaseName, CaseWarning, PositiveFloat, Table, moved_keys
from smcsim.io.schema.molds import FlatBoxShape
from smcsim.io.schema.tables import (
    ChargeConfig,
    FrictionConfig,
    JefferyOrientationConfig,
    MaterialConfig,
    PressConfig,
    SensorsConfig,
    SuspensionFibersConfig,
    check_reachable_profile,
)
from smcsim.rheology.friction import TransitionFriction

__all__ = ["RheometerCase", "RheometerGridConfig", "RheometerOutputConfig", "RheometerRunConfig"]


class RheometerMoldConfig(FlatBoxShape):
    """The flat closed mold of the press rheometer (``kind = "flat_box"``): ``length`` L
    and ``width`` B in m, ``temperature`` K; ``gap`` (m, optional) the initial gap, at
    least the charge thickness (the 1D model starts at contact)."""

    kind: Literal["flat_box"] = "flat_box"
    length: PositiveFloat = 0.8
    width: PositiveFloat = 0.45
    gap: PositiveFloat | None = None


def _default_charge() -> list[ChargeConfig]:
    return [ChargeConfig(size=(0.4, 0.45, 0.005))]


class RheometerGridConfig(Table):
    """The 1D grid: ``cells`` (Lagrangian cells over the charge length), or ``spacing``
    (dx, dy, dz) in m as in a 3D case, of which the 1D model takes dx: cells =
    round(charge length / dx). Give one of them; neither: 50 cells."""

    cells: Annotated[int, Field(ge=2, le=100_000)] | None = None
    spacing: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = None

    @model_validator(mode="after")
    def _one(self) -> RheometerGridConfig:
        if self.cells is not None and self.spacing is not None:
            raise ValueError("give grid.cells or grid.spacing, not both")
        return self


DEFAULT_CELLS = 50
"""Cells of the 1D grid when ``[grid]`` gives neither ``cells`` nor ``spacing``."""


class RheometerRunConfig(Table):
    """The time step (s) and the end of the run: ``end_time`` s and/or ``final_gap`` m."""

    moved: ClassVar[dict[str, str]] = {
        "cells": "grid.cells",
        "checkpoint_interval": "output.checkpoint_interval",
    }

    time_step: Annotated[float, Field(gt=0.0, le=1.0)] = 0.01
    end_time: PositiveFloat | None = 10.0
    final_gap: PositiveFloat | None = None


class RheometerOutputConfig(Table):
    """``checkpoint_interval``: steps between two HDF5 checkpoints (~10 kB each at 50
    cells). The history holds every step."""

    checkpoint_interval: Annotated[int, Field(ge=1)] = 100


THREE_D_SETTINGS = {
    "side_friction": None,
    "run": ("front_fraction", "max_step", "rtol", "max_steps"),
    "output": ("interval",),
}
"""Settings of a 3D flow case that the 1D model has no use for (it has no side walls,
steps with ``run.time_step`` and writes no fields): a 3D case read as a rheometer case
drops them with a :class:`CaseWarning` that names them (None: the whole table)."""


def _without_3d_settings(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` without :data:`THREE_D_SETTINGS`; a warning names those it had."""
    dropped, data = [], dict(data)
    for table, keys in THREE_D_SETTINGS.items():
        if table not in data:
            continue
        if keys is None:
            dropped.append(f"[{table}]")
            del data[table]
        elif isinstance(data[table], dict):
            found = [key for key in keys if key in data[table]]
            dropped.extend(f"{table}.{key}" for key in found)
            data[table] = {k: v for k, v in data[table].items() if k not in found}
    if dropped:
        warnings.warn(
            f"{', '.join(dropped)}: settings of the 3D flow solver; the 1D press rheometer "
            "ignores them",
            CaseWarning, stacklevel=1,
        )  # fmt: skip
    return data


class RheometerCase(Table):
    """A 1D press rheometer case (``solver = "rheometer"``)."""

    name: CaseName = "rheometer"
    solver: Literal["rheometer"] = "rheometer"
    mold: RheometerMoldConfig = Field(default_factory=RheometerMoldConfig)
    charge: list[ChargeConfig] = Field(default_factory=_default_charge, min_length=1)
    material: MaterialConfig = Field(default_factory=MaterialConfig)
    fibers: SuspensionFibersConfig = Field(default_factory=SuspensionFibersConfig)
    orientation: JefferyOrientationConfig = Field(default_factory=JefferyOrientationConfig)
    friction: FrictionConfig = Field(default_factory=TransitionFriction)
    press: PressConfig = Field(default_factory=PressConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    grid: RheometerGridConfig = Field(default_factory=RheometerGridConfig)
    run: RheometerRunConfig = Field(default_factory=RheometerRunConfig)
    output: RheometerOutputConfig = Field(default_factory=RheometerOutputConfig)

    @model_validator(mode="before")
    @classmethod
    def _old_layout(cls, data: Any) -> Any:
        """The 1D case language before the shared tables: ``[charge]`` a table with
        ``length`` and ``thickness``, ``sensors`` a list of x."""
        if not isinstance(data, dict):
            return data
        moves = []
        if isinstance(data.get("charge"), dict):
            moves.append(("charge", data["charge"], "[[charge]] (an array of tables) with "
                          "origin = [0, 0, 0], size = [length, width, thickness]"))  # fmt: skip
        if isinstance(data.get("sensors"), list):
            moves.append(("sensors", data["sensors"], "[sensors] positions = [[x, y], ...]"))
        if moves:
            raise moved_keys(moves)
        return _without_3d_settings(data)

    @property
    def stack(self) -> ChargeConfig:
        """The charge (the one ``[[charge]]``)."""
        return self.charge[0]

    @property
    def stack_length(self) -> float:
        """The charge length X0 along x (m)."""
        return self.stack.size[0]

    @property
    def initial_gap(self) -> float:
        """The gap at contact, the charge thickness h0 (m)."""
        return self.stack.size[2]

    @property
    def cells(self) -> int:
        """Cells of the 1D grid over the charge."""
        if self.grid.spacing is not None:
            return round(self.stack_length / self.grid.spacing[0])
        return DEFAULT_CELLS if self.grid.cells is None else self.grid.cells

    @property
    def sensor_positions(self) -> tuple[float, ...]:
        """The x of each sensor (m)."""
        return tuple(x for x, _y in self.sensors.positions)

    @model_validator(mode="after")
    def _consistent(self) -> RheometerCase:
        mold, stack = self.mold, self.stack
        if len(self.charge) != 1:
            raise validate.error(
                "charge", f"{len(self.charge)} stacks",
                "the 1D press rheometer takes one charge", "one [[charge]]",
            )  # fmt: skip
        if stack.origin != (0.0, 0.0, 0.0):
            raise validate.error(
                "charge[0].origin", stack.origin,
                "the 1D model lays the charge at the closed end x = 0 on the lower mold",
                "[0.0, 0.0, 0.0]", "m",
            )  # fmt: skip
        if not math.isclose(stack.size[1], mold.width, rel_tol=1e-9):
            raise validate.error(
                "charge[0].size[1]", stack.size[1],
                "the 1D model takes a charge over the whole mold width",
                f"mold.width = {mold.width!r} m", "m",
            )  # fmt: skip
        if stack.draped:
            raise validate.error(
                "charge[0].draped", True, "the 1D mold is flat", "false"
            )  # fmt: skip
        if stack.size[0] > mold.length:
            raise validate.error(
                "charge[0].size[0]", stack.size[0],
                f"the charge is longer than mold.length = {mold.length!r} m",
                f"<= {mold.length!r} m", "m",
            )  # fmt: skip
        if mold.gap is not None and mold.gap < stack.size[2]:
            raise validate.error(
                "mold.gap", mold.gap, "the charge is thicker than the gap",
                f">= charge[0].size[2] = {stack.size[2]!r} m", "m",
            )  # fmt: skip
        if not self.material.compressible:
            raise validate.error(
                "material.compressible", False,
                "the 1D press rheometer is compressible (its pressure follows the equation "
                "of state)", "true",
            )  # fmt: skip
        for index, (x, y) in enumerate(self.sensors.positions):
            if not (0.0 <= x <= mold.length and 0.0 <= y <= mold.width):
                raise validate.error(
                    f"sensors.positions[{index}]", (x, y), "outside the mold",
                    f"x in [0, {mold.length!r}], y in [0, {mold.width!r}]", "m",
                )  # fmt: skip
        if self.grid.spacing is not None and self.cells < 2:
            raise validate.error(
                "grid.spacing", self.grid.spacing, "fewer than 2 cells over the charge",
                f"spacing[0] <= {stack.size[0] / 2:.6g} m", "m",
            )  # fmt: skip
        if self.run.end_time is None and self.run.final_gap is None:
            raise ValueError("run: give end_time or final_gap (or both)")
        if self.run.final_gap is not None and self.run.final_gap >= self.initial_gap:
            raise validate.error(
                "run.final_gap", self.run.final_gap, "not below the charge thickness",
                f"< charge[0].size[2] = {self.initial_gap!r} m", "m",
            )  # fmt: skip
        check_reachable_profile(
            self.press, self.run.final_gap, "run.final_gap", self.initial_gap,
            "charge[0].size[2]",
        )  # fmt: skip
        return self
