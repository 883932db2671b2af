"""Couplings between the physics packages: one-way (a live or stored 3D flow as the
bundles' flow, :mod:`smcsim.coupling.one_way`) and two-way (the bundles in the momentum
solve on the solver's own cells, :mod:`smcsim.coupling.two_way`). ``coupling`` imports
``flow``, ``bundles``, ``analysis`` and ``geometry``; ``simulation`` builds the coupled
models from it."""

from smcsim.coupling.one_way import LinearStroke, LiveFlow
from smcsim.coupling.two_way import (
    CellBasis,
    ChainResponse,
    TwoWayOperator,
    kernel_lengths,
    macroscopic_viscosity,
)

__all__ = [
    "CellBasis",
    "ChainResponse",
    "LinearStroke",
    "LiveFlow",
    "TwoWayOperator",
    "kernel_lengths",
    "macroscopic_viscosity",
]
