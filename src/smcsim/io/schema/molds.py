"""The ``[mold]`` table of a 3D case: one table per registered mold shape
(:data:`smcsim.geometry.mold_shapes.MOLD_SHAPES`), chosen by ``kind``. A new shape is one
class in :mod:`smcsim.geometry.mold_shapes` (and its test); the table follows."""

from __future__ import annotations

from smcsim.geometry.mold_shapes import (
    DomeShape,
    FlatBoxShape,
    FlatChannelShape,
    MoldShape,
    RibbedPlateShape,
    mold_shape_union,
)

__all__ = [
    "DomeConfig",
    "FlatBoxShape",
    "FlatMoldConfig",
    "MoldConfig",
    "MoldShape",
    "RibbedPlateConfig",
]

MoldConfig = mold_shape_union()
"""The type of ``[mold]``: every registered shape, discriminated by ``kind``."""

FlatMoldConfig = (FlatBoxShape, FlatChannelShape)
"""The flat mold tables (for ``isinstance``)."""

RibbedPlateConfig = RibbedPlateShape
DomeConfig = DomeShape
