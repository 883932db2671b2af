"""The per-solver and figure commands: ``orientation`` (with ``--compare`` variants),
``demo``, ``rheology``, ``rheometer``, ``bundles`` and ``patch``; ``fit`` (characterization,
thesis 7.1) and :func:`new_fit`, the ``fit-KIND`` templates of ``new``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from smcsim.cli.common import (
    DEMO_CASE,
    INTERRUPTED,
    CaseArgument,
    RestartOption,
    SetOption,
    _check_out,
    _fail,
    _load,
    console,
    errors,
)
from smcsim.cli.run import _execute
from smcsim.cli.solvers import _SOLVERS, _orientation_cells
from smcsim.cli.sweep import _parse_parameters
from smcsim.io.plots import plot_trouton_ratio
from smcsim.io.schema import CaseError, OrientationCase, parse_case
from smcsim.io.writers import write_csv
from smcsim.orientation import CLOSURES, MODELS
from smcsim.rheology.suspension import trouton_ratio_aligned
from smcsim.simulation import run_orientation_case, write_orientation_results

FLOW_ALIASES = {"shear": "simple_shear"}
"""Short names that ``smcsim orientation --flow`` takes besides the case files' names of
the flows (``flow.kind``)."""


def _print_result(result, out: Path) -> None:
    spec = _SOLVERS["orientation"]
    table = Table(title=f"{result.case.name}: A at strain {result.strain[-1]:g}")
    table.add_column("run", no_wrap=True)
    for column in spec.columns:
        table.add_column(column, justify="right")
    for variant in result.runs:
        table.add_row(variant.label, *_orientation_cells(variant))
    console.print(table)
    console.print(f"results written to [bold]{escape(str(out))}[/] ({spec.files})")


def _check_variant(case: OrientationCase, item: str) -> None:
    """A one-line error unless the ``--compare`` ``item`` of ``case`` passes the validation
    of a case file: the case with the item's closure, or with the item's model and those of
    the case's parameters that the model accepts (how ``run_orientation_case`` runs it), so
    that e.g. a ``folgar_tucker`` item without ``Ci`` is refused, not run as Jeffery's
    model. An item that is neither a closure nor a model is left to the runner's message."""
    config = case.orientation
    if item in CLOSURES:
        orientation = {"model": config.model, "closure": item, "parameters": config.parameters}
    elif item in MODELS:
        accepted = MODELS[item].defaults
        parameters = {k: v for k, v in config.parameters.items() if k in accepted}
        orientation = {"model": item, "closure": config.closure, "parameters": parameters}
    else:
        return
    try:
        parse_case(case.model_dump() | {"orientation": orientation},
                   source=f"{case.name} with --compare {item}")  # fmt: skip
    except CaseError as error:
        _fail(str(error))


def orientation(
    case: Annotated[
        str | None,
        typer.Argument(help="Case file (TOML) or built-in case name; omitted: defaults."),
    ] = None,
    flow: Annotated[
        str | None,
        typer.Option(
            help="simple_shear (or shear) | planar_elongation | uniaxial_elongation | "
            "shear_elongation"
        ),
    ] = None,
    rate: Annotated[float | None, typer.Option(help="Shear or elongation rate [1/s].")] = None,
    elongation_rate: Annotated[
        float | None, typer.Option(help="Elongation rate of shear_elongation [1/s].")
    ] = None,
    model: Annotated[str | None, typer.Option(help="Orientation model, e.g. rsc.")] = None,
    closure: Annotated[str | None, typer.Option(help="Closure, e.g. ibof.")] = None,
    ci: Annotated[float | None, typer.Option("--ci", help="Interaction coefficient Ci.")] = None,
    param: Annotated[
        list[str] | None, typer.Option(help="Model parameter NAME=VALUE (repeatable).")
    ] = None,
    aspect_ratio: Annotated[float | None, typer.Option(help="Fiber aspect ratio L/d.")] = None,
    equivalent: Annotated[
        str | None, typer.Option(help="Equivalent aspect ratio: cox | zhang | none.")
    ] = None,
    initial: Annotated[
        str | None, typer.Option(help="Initial state: isotropic, planar_isotropic, ...")
    ] = None,
    strain: Annotated[float | None, typer.Option(help="Final shear or Hencky strain.")] = None,
    outputs: Annotated[int | None, typer.Option(help="Number of output times.")] = None,
    compare: Annotated[
        str | None,
        typer.Option(help="Comma-separated closures or models to overlay, e.g. ibof,orw3,hybrid."),
    ] = None,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/orientation"),
) -> None:
    """Orientation evolution in a homogeneous flow: history.csv, summary.json, plots/."""
    overrides: dict[str, Any] = {
        key: value
        for key, value in {
            "flow.kind": FLOW_ALIASES.get(flow, flow) if flow is not None else None,
            "flow.rate": rate,
            "flow.elongation_rate": elongation_rate,
            "orientation.model": model,
            "orientation.closure": closure,
            "orientation.parameters.Ci": ci,
            "fibers.aspect_ratio": aspect_ratio,
            "fibers.equivalent_aspect_ratio": equivalent,
            "fibers.initial_orientation": initial,
            "run.strain": strain,
            "output.count": outputs,
        }.items()
        if value is not None
    }
    for name, value in _parse_parameters(param or []).items():
        overrides[f"orientation.parameters.{name}"] = value
    loaded = _load(case, overrides)
    if loaded.solver != "orientation":
        _fail(f"{case!r} is a {loaded.solver!r} case; smcsim orientation needs an orientation case")
    variants = [item.strip() for item in (compare or "").split(",") if item.strip()]
    for variant in variants:
        _check_variant(loaded, variant)
    _check_out(out)
    try:
        result = run_orientation_case(loaded, variants)
    except KeyboardInterrupt:
        errors.print(f"interrupted; nothing written to {escape(str(out))}", soft_wrap=True)
        raise typer.Exit(code=INTERRUPTED) from None
    except (CaseError, ValueError) as error:
        _fail(str(error))
    write_orientation_results(result, out)
    _print_result(result, out)


def demo(
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/demo"),
) -> None:
    """Run the built-in default case, the press rheometer at 50 % mold coverage."""
    _execute(DEMO_CASE, out, command="rheometer")


#: Trouton-ratio curves of thesis Fig. 2.5: CSV column, legend label, eta2 model, parameters.
TROUTON_CURVES = (
    ("batchelor", "Batchelor", "batchelor", {}),
    ("dinh_armstrong", "Dinh-Armstrong", "dinh_armstrong", {}),
    (
        "shaqfeh_fredrickson",
        "Shaqfeh-Fredrickson (aligned C)",
        "shaqfeh_fredrickson",
        {"C": 0.1585},
    ),
    ("pipes_square", "Pipes, square packing", "pipes", {"packing": "square"}),
    ("pipes_hexagonal", "Pipes, hexagonal packing", "pipes", {"packing": "hexagonal"}),
)


def rheology(
    figure: Annotated[str, typer.Option(help="Figure to draw: trouton (thesis Fig. 2.5).")],
    aspect_ratio: Annotated[float, typer.Option(help="Fiber aspect ratio L/d.")] = 25.0,
    max_volume_fraction: Annotated[float, typer.Option(help="Largest volume fraction.")] = 0.45,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/rheology"),
) -> None:
    """Rheology figures: the Trouton ratio of aligned fibers for every eta2 model."""
    if figure != "trouton":
        _fail(f"--figure = {figure!r}: unknown figure (expected one of: trouton)")
    if not aspect_ratio > 0.0:
        _fail(f"--aspect-ratio = {aspect_ratio!r}: not positive (expected > 0)")
    if not 0.0 < max_volume_fraction < np.pi / 4:
        _fail(f"--max-volume-fraction = {max_volume_fraction!r}: outside (0, pi/4) "
              "(expected the volume fraction of fibers that can pack)")  # fmt: skip
    _check_out(out)
    f = np.linspace(max_volume_fraction / 200.0, max_volume_fraction, 200)
    curves = {
        label: trouton_ratio_aligned(f, aspect_ratio, model, **parameters)
        for _, label, model, parameters in TROUTON_CURVES
    }
    columns = ["volume_fraction"] + [column for column, *_ in TROUTON_CURVES]
    write_csv(out / "trouton.csv", columns, np.column_stack([f, *curves.values()]))
    plot_trouton_ratio(f, curves, out / "plots" / "trouton.png", aspect_ratio=aspect_ratio)
    console.print(f"Trouton ratios written to [bold]{out}[/] (trouton.csv, plots/trouton.png)")


def rheometer(
    case: CaseArgument,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/rheometer"),
    set_: SetOption = None,
) -> None:
    """1D press rheometer: history.csv, summary.json, plots/ (smcsim run, rheometer only).

    A --set sweep writes one folder per run, OUT/run_1, OUT/run_2, ..."""
    _execute(case, out, sets=set_, command="rheometer")


def bundles(
    case: CaseArgument,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/bundles"),
    restart: RestartOption = False,
) -> None:
    """Direct Bundle Simulation in a prescribed flow (smcsim run, bundles cases only).

    Writes history.csv, bundles.pvd + VTP, mapped fields, plots/ and checkpoints."""
    _execute(case, out, restart=restart, command="bundles")


def patch(
    case: CaseArgument,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/patch"),
    set_: SetOption = None,
) -> None:
    """UD patch (membrane with damage): history.csv, summary.json, fields.pvd + VTU, plots/.

    A sweep (the case's sweep table and --set) writes one folder per run, OUT/run_1,
    OUT/run_2, ... (smcsim run, patch cases only)."""
    _execute(case, out, sets=set_, command="patch")


# -- smcsim fit KIND DATA --config FIT.toml --out DIR (characterization, thesis 7.1) ----------

#: ``smcsim new`` names of the fit templates: name -> (kind, data file of the example).
FIT_TEMPLATES = {
    f"fit-{kind}": (kind, f"{kind}.csv")
    for kind in ("heat", "viscosity", "compaction", "friction", "patch")
}


def fit(
    kind: Annotated[str, typer.Argument(help="heat | viscosity | compaction | friction | patch")],
    data: Annotated[Path, typer.Argument(help="CSV file, header 'name [unit]' per column.")],
    config: Annotated[Path, typer.Option(help="FIT.toml: what was measured, what to fit.")],
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("results/fit"),
) -> None:
    """Fit a material model to measurements: fit.json, material.toml, plots/.

    heat (thesis 7.1.1): conductivity and gap conductance; viscosity (7.1.2): Cross-WLF;
    compaction (7.1.3): the equation of state as a table; patch (7.2): the matrix shear
    modulus and viscosity from bias-extension curves. smcsim new fit-KIND writes a
    config and example data to start from."""
    from smcsim.characterization import KINDS, ConfigError, DataError, run_fit

    if kind not in KINDS:
        _fail(f"KIND = {kind!r}: unknown kind (expected one of {', '.join(KINDS)})")
    _check_out(out)
    try:
        result, _ = run_fit(kind, data, config, out)
    except (ConfigError, DataError) as error:
        _fail(str(error))
    r = result.result
    for line in r.warnings():
        errors.print(escape(f"warning: {line}"), highlight=False, soft_wrap=True)
    table = Table(
        title=f"smcsim fit {kind}: {r.points} points, residual norm {r.residual_norm:.4g}"
    )
    for column in ("parameter", "value", "standard error", "unit"):
        table.add_column(column, justify="left" if column == "parameter" else "right")
    for name in r.fitted:
        table.add_row(
            name, f"{r.values[name]:.6g}", f"{r.standard_errors[name]:.3g}", r.units.get(name, "")
        )
    console.print(table)
    console.print(
        f"results written to [bold]{escape(str(out))}[/] (fit.json, material.toml, plots/)"
    )


def new_fit(name: str, out: Path) -> None:
    """Write the template ``fit-KIND.toml`` and its example data ``KIND.csv`` into ``out``
    for ``name`` = ``fit-heat``, ``fit-viscosity`` or ``fit-compaction`` (what ``smcsim new
    fit-KIND`` writes); an existing file is a one-line error."""
    from importlib import resources

    if name not in FIT_TEMPLATES:
        _fail(f"{name!r}: unknown fit template (expected one of {', '.join(FIT_TEMPLATES)})")
    kind, data = FIT_TEMPLATES[name]
    folder = resources.files("smcsim.characterization").joinpath("templates")
    targets = [_check_out(out) / f"{name}.toml", out / data]
    for target in targets:
        if target.exists():
            _fail(f"{target}: exists (expected a new file; remove it or choose another --out)")
    out.mkdir(parents=True, exist_ok=True)
    for target, source in zip(targets, (f"{name}.toml", data), strict=True):
        try:
            with open(target, "x", encoding="utf-8") as stream:
                stream.write(folder.joinpath(source).read_text("utf-8"))
        except OSError as error:
            _fail(f"{target}: {error.strerror or error} (expected a folder this user may write)")
    console.print(
        f"wrote [bold]{escape(str(targets[0]))}[/] and [bold]{escape(str(targets[1]))}[/] "
        f"({kind} fit): smcsim fit {kind} {escape(str(targets[1]))} --config "
        f"{escape(str(targets[0]))} --out results/{name}"
    )
