"""Characterization: fit the material models to a user's own measurements (thesis 7.1).

``smcsim fit KIND DATA --config FIT.toml --out DIR`` for the kinds

* ``heat`` (7.1.1, eqs. 7.1, 7.2): transverse conductivity and gap conductance to the plate
  from temperatures between the sheets of a stack on a heated plate (:mod:`.heat`);
* ``viscosity`` (7.1.2): Cross-WLF to plate-plate data at several temperatures, the
  normalized least-squares error per temperature (:mod:`.viscosity`);
* ``compaction`` (7.1.3): the equation of state as a monotone table ``p(de)`` from force
  and gap of a full-coverage compaction run (:mod:`.compaction`);
* ``friction`` (7.1.4): the mold friction law from force, gap and sensor pressures of press
  rheometer runs with the 1D model, and the parametric study (:mod:`.friction`);
* ``patch`` (7.2): the matrix shear modulus and viscosity of the UD patch model from
  bias-extension force-displacement curves (:mod:`.patch`).

Modules: :mod:`.data` (CSV with units -> SI, one-line errors naming column and row),
:mod:`.config` (FIT.toml per kind), :mod:`.fitting` (``least_squares`` with bounds, robust
loss, standard errors and correlations), :mod:`.report` (fit.json, material.toml, plots).
A driver-level package: it imports the physics layers and io; they never import it.
"""

from __future__ import annotations

from pathlib import Path

from smcsim.characterization.config import ConfigError, load_config
from smcsim.characterization.data import DataError, read_table

__all__ = ["KINDS", "ConfigError", "DataError", "fit_kind", "run_fit"]

KINDS = ("heat", "viscosity", "compaction", "friction", "patch")


def fit_kind(kind: str, table, config):
    """The fit of ``kind`` (one of :data:`KINDS`) to a read
    ``table`` with a validated ``config``: a ``HeatFit``, ``ViscosityFit``,
    ``CompactionFit``, ``FrictionFit`` or ``PatchFit``."""
    if kind == "heat":
        from smcsim.characterization.heat import fit_heat

        return fit_heat(table, config)
    if kind == "viscosity":
        from smcsim.characterization.viscosity import fit_viscosity

        return fit_viscosity(table, config)
    if kind == "compaction":
        from smcsim.characterization.compaction import fit_compaction

        return fit_compaction(table, config)
    if kind == "friction":
        from smcsim.characterization.friction import fit_friction

        return fit_friction(table, config)
    if kind == "patch":
        from smcsim.characterization.patch import fit_patch

        return fit_patch(table, config)
    raise ConfigError(f"KIND = {kind!r}: unknown kind (expected one of {', '.join(KINDS)})")


def run_fit(kind: str, data: str | Path, config: str | Path, out: str | Path):
    """Read ``config`` and ``data``, fit, write ``fit.json``, ``material.toml`` and
    ``plots/`` to ``out``; returns ``(fit, paths)``. Raises :class:`ConfigError` or
    :class:`DataError` (one-line messages) for bad input."""
    from smcsim.characterization.report import write_outputs

    if kind not in KINDS:
        raise ConfigError(f"KIND = {kind!r}: unknown kind (expected one of {', '.join(KINDS)})")
    settings = load_config(config, kind)
    table = read_table(data)
    result = fit_kind(kind, table, settings)
    return result, write_outputs(result, table, out, str(config))
