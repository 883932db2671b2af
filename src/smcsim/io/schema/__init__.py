"""Case files: TOML parsed into frozen, validated pydantic models.

A case file that is wrong fails before any computation with :class:`CaseError`, whose
message names each offending key (as a dotted path), its value and what is allowed;
unknown keys are errors, and a key that moved names its new place.

The package is split by concern: :mod:`.base` (the table model, errors, moved keys),
:mod:`.tables` (the tables every solver shares: charge, material, fibers, orientation,
friction, press, sensors), :mod:`.molds` (the mold shapes), one module per solver
(:mod:`.orientation`, :mod:`.rheometer`, :mod:`.flow`, :mod:`.bundles`, :mod:`.patch`)
and :mod:`.loading` (reading, overrides, validation, messages). The full reference of
every key is ``docs/case-reference.md``, generated from these models.
"""

from smcsim.io.schema.base import CaseError, CaseWarning, Table
from smcsim.io.schema.bundles import (
    BUNDLE_FLOWS,
    BundleCase,
    BundleFlowConfig,
    BundleLineConfig,
    BundleOutputConfig,
    BundleRunConfig,
    BundleStackConfig,
)
from smcsim.io.schema.flow import (
    BYTES_PER_CELL,
    LARGE_GRID_CELLS,
    CavityFlowCase,
    CavityOutputConfig,
    CavityRunConfig,
    GridConfig,
)
from smcsim.io.schema.loading import (
    BUILTIN_CASES,
    SOLVER_CASES,
    builtin_case_names,
    format_errors,
    load_case,
    parse_case,
    read_case,
    read_case_data,
)
from smcsim.io.schema.molds import (
    DomeConfig,
    FlatMoldConfig,
    MoldConfig,
    MoldShape,
    RibbedPlateConfig,
)
from smcsim.io.schema.orientation import FlowConfig, OrientationCase, RunConfig
from smcsim.io.schema.patch import BoundaryConfig, PatchCase, PatchRunConfig
from smcsim.io.schema.rheometer import RheometerCase, RheometerRunConfig
from smcsim.io.schema.tables import (
    ChargeConfig,
    FibersConfig,
    MaterialConfig,
    OrientationConfig,
    PressConfig,
    SensorsConfig,
    StackConfig,
    SuspensionFibersConfig,
)

__all__ = [
    "BUILTIN_CASES",
    "BUNDLE_FLOWS",
    "BYTES_PER_CELL",
    "LARGE_GRID_CELLS",
    "SOLVER_CASES",
    "BoundaryConfig",
    "BundleCase",
    "BundleFlowConfig",
    "BundleLineConfig",
    "BundleOutputConfig",
    "BundleRunConfig",
    "BundleStackConfig",
    "CaseError",
    "CaseWarning",
    "CavityFlowCase",
    "CavityOutputConfig",
    "CavityRunConfig",
    "ChargeConfig",
    "DomeConfig",
    "FibersConfig",
    "FlatMoldConfig",
    "FlowConfig",
    "GridConfig",
    "MaterialConfig",
    "MoldConfig",
    "MoldShape",
    "OrientationCase",
    "OrientationConfig",
    "PatchCase",
    "PatchRunConfig",
    "PressConfig",
    "RheometerCase",
    "RheometerRunConfig",
    "RibbedPlateConfig",
    "RunConfig",
    "SensorsConfig",
    "StackConfig",
    "SuspensionFibersConfig",
    "Table",
    "builtin_case_names",
    "format_errors",
    "load_case",
    "parse_case",
    "read_case",
    "read_case_data",
]
