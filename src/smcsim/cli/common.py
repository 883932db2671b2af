"""What every command shares: the consoles, one-line errors, case loading and the
results-folder check, and the option types of the case commands."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape

from smcsim.io.results import check_output_folder
from smcsim.io.schema import CaseError, CaseWarning, load_case

# wide enough for the result tables when the output is not a terminal (logs, CI)
console = Console(width=None if sys.stdout.isatty() else 120)
errors = Console(stderr=True, width=None if sys.stderr.isatty() else 120)

DEMO_CASE = "press_rheometer_50"
SOLVERS = ("orientation", "rheometer", "flow", "bundles", "patch")
INTERRUPTED = 130  # the shell's exit status of a process stopped by SIGINT (128 + 2)


# -- errors: one line, exit code 2 ------------------------------------------------------------


def _one_line(message: str) -> str:
    """A multi-line message (a :class:`CaseError` lists one problem per line under a
    heading that ends in ``:``) joined into one line: ``heading: problem; problem``."""
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    if len(lines) > 1 and lines[0].endswith(":"):
        return f"{lines[0]} {'; '.join(lines[1:])}"
    return "; ".join(lines) or "unknown error"


def _fail(message: str) -> None:
    errors.print(
        f"[bold red]error:[/] {escape(_one_line(message))}", highlight=False, soft_wrap=True
    )
    raise typer.Exit(code=2)


def _load(case: str | None, overrides: dict[str, Any] | None = None):
    """The validated case, or a one-line error; each warning of the case (a very fine grid,
    every bundle cut) as one line ``warning: ...``."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", CaseWarning)
            loaded = load_case(case, overrides)
    except CaseError as error:
        _fail(str(error))
    for warning in caught:
        if issubclass(warning.category, CaseWarning):
            errors.print(escape(f"warning: {warning.message}"), highlight=False, soft_wrap=True)
        else:
            warnings.warn_explicit(warning.message, warning.category, warning.filename,
                                   warning.lineno)  # fmt: skip
    return loaded


def _check_out(out: Path) -> Path:
    """``out`` if a run may write its results there (before any computing), else an error."""
    try:
        return check_output_folder(out)
    except ValueError as error:
        _fail(str(error))


def _base(case: str) -> Path | None:
    """The folder that relative paths of a case file refer to (None for a built-in)."""
    return Path(case).parent if Path(case).is_file() else None


# -- options shared by the case commands ------------------------------------------------------

SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Sweep a setting: KEY=V1,V2,... (repeatable: all combinations; one value: an "
        "override). Runs go to OUT/run_1, OUT/run_2, ...",
    ),
]
RestartOption = Annotated[
    bool,
    typer.Option(
        "--restart",
        help="Continue from the newest checkpoint in OUT (rheometer, flow, bundles, patch).",
    ),
]
CaseArgument = Annotated[str, typer.Argument(help="Case file (TOML) or built-in case name.")]
