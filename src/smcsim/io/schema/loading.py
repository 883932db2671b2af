"""Reading a case: TOML from a file or a built-in case, overrides, validation into the
solver's case model, and error messages that name each offending key.

A relative path in a case (a mold's STL file, a heightmap) is read relative to the
folder of the case file; that folder reaches the validators as the pydantic validation
context ``{"case_dir": Path}``.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from smcsim.io.schema.base import MOVED, CaseError, Table
from smcsim.io.schema.bundles import BundleCase
from smcsim.io.schema.flow import CavityFlowCase
from smcsim.io.schema.orientation import OrientationCase
from smcsim.io.schema.patch import PatchCase
from smcsim.io.schema.rheometer import RheometerCase

__all__ = [
    "BUILTIN_CASES",
    "SOLVER_CASES",
    "builtin_case_names",
    "format_errors",
    "load_case",
    "parse_case",
    "read_case_data",
]

SOLVER_CASES: dict[str, type[Table]] = {
    "orientation": OrientationCase,
    "rheometer": RheometerCase,
    "flow": CavityFlowCase,
    "bundles": BundleCase,
    "patch": PatchCase,
}
"""The case model of each ``solver``."""

Case = OrientationCase | RheometerCase | CavityFlowCase | BundleCase | PatchCase


def _allowed_keys(model: type[BaseModel], location: tuple[Any, ...]) -> list[str] | None:
    """Field names of the sub-model at ``location`` (for unknown-key messages)."""
    current: Any = model
    for part in location[:-1]:
        field = getattr(current, "model_fields", {}).get(part)
        if field is None:
            return None
        current = field.annotation
    fields = getattr(current, "model_fields", None)
    return list(fields) if fields else None


def _annotation_at(model: type[BaseModel], location: tuple[Any, ...]) -> Any:
    """The type annotation of the entry at ``location`` (field names and list indices),
    or None where the location cannot be followed."""
    current: Any = model
    for part in location:
        candidates, current = _members(current), None
        for candidate in candidates:
            if isinstance(part, int) and get_origin(candidate) in (list, tuple):
                current = get_args(candidate)[0] if get_args(candidate) else None
            elif isinstance(part, str) and hasattr(candidate, "model_fields"):
                field = candidate.model_fields.get(part)
                current = None if field is None else field.annotation
            if current is not None:
                break
        if current is None:
            return None
    return current


def _members(annotation: Any) -> list[Any]:
    """``annotation`` unwrapped from ``Annotated`` and split into its union members."""
    if get_origin(annotation) is Annotated:
        return _members(get_args(annotation)[0])
    if get_origin(annotation) in (Union, UnionType):
        return [member for arg in get_args(annotation) for member in _members(arg)]
    return [annotation]


def _is_table(model: type[BaseModel], location: tuple[Any, ...]) -> bool:
    """Whether ``location`` is the case itself or one of its tables (a sub-model), where
    an error comes from a model validator and its input is the whole table."""
    if not location:
        return True
    annotation = _annotation_at(model, location)
    return annotation is not None and any(
        isinstance(member, type) and issubclass(member, BaseModel)
        for member in _members(annotation)
    )


def _without_tags(model: type[BaseModel], location: tuple[Any, ...]) -> tuple[Any, ...]:
    """``location`` without the tags pydantic inserts after a tagged union (``mold.stl.path``
    is ``mold.path``: the key as the case file writes it)."""
    kept: list[Any] = []
    current: Any = model
    for index, part in enumerate(location):
        members = [m for m in _members(current) if hasattr(m, "model_fields")]
        if (
            isinstance(part, str)
            and len(members) > 1
            and all(part not in m.model_fields for m in members)
        ):
            continue  # a union tag: the next part is a field of the chosen member
        kept.append(part)
        current = _annotation_at(model, tuple(kept))
        if current is None:  # beyond the models (a list entry's item): keep the rest
            return (*kept, *location[index + 1 :])
    return tuple(kept)


def format_errors(error: ValidationError, model: type[BaseModel], source: str) -> str:
    """One line per problem: ``key = value: message``; a check over a whole table (a
    model validator, whose message names its fields and values) gives ``table: message``,
    or the message alone for the case's top level; a key that moved gives ``key = value:
    moved to new.key``."""
    lines = [f"invalid case {source}:"]
    for item in error.errors():
        location = _without_tags(model, tuple(item["loc"]))
        key = ".".join(str(part) for part in location)
        value = item.get("input")
        if item["type"] == MOVED:
            for name, old, where in item["ctx"]["moves"]:
                lines.append(f"  {key + '.' if key else ''}{name} = {old!r}: moved to {where}")
            continue
        if item["type"] == "extra_forbidden":
            allowed = _allowed_keys(model, location)
            hint = f"; allowed keys: {', '.join(allowed)}" if allowed else ""
            lines.append(f"  {key} = {value!r}: unknown key{hint}")
            continue
        message = item["msg"].removeprefix("Value error, ")
        if isinstance(value, dict) and item["type"] == "value_error" and _is_table(model, location):
            lines.append(f"  {key}: {message}" if key else f"  {message}")
        else:
            lines.append(f"  {key or '(top level)'} = {value!r}: {message}")
    return "\n".join(lines)


def parse_case(
    data: dict[str, Any], *, source: str = "<dict>", case_dir: Path | None = None
) -> Case:
    """Validate a case dictionary (as read from TOML) into its frozen model; relative
    paths in it are read from ``case_dir`` (default: the current folder)."""
    solver = data.get("solver", "orientation")
    if solver not in SOLVER_CASES:
        raise CaseError(
            f"invalid case {source}:\n  solver = {solver!r}: allowed: {', '.join(SOLVER_CASES)}"
        )
    model = SOLVER_CASES[solver]
    context = {"case_dir": Path.cwd() if case_dir is None else Path(case_dir)}
    try:
        return model.model_validate(data, context=context)
    except ValidationError as error:
        raise CaseError(format_errors(error, model, source)) from None


BUILTIN_CASES = "smcsim.cases"


def builtin_case_names() -> tuple[str, ...]:
    """Names of the built-in cases shipped with smcsim."""
    folder = resources.files(BUILTIN_CASES)
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def read_case_data(path_or_name: str | Path | None) -> tuple[dict[str, Any], str]:
    """Read TOML from a file path or a built-in case name; returns (data, source label).

    ``None`` gives an empty case (all defaults).
    """
    data, source, _folder = read_case(path_or_name)
    return data, source


def read_case(path_or_name: str | Path | None) -> tuple[dict[str, Any], str, Path | None]:
    """As :func:`read_case_data`, plus the folder the case's relative paths start from
    (the case file's folder, the built-in cases' folder; None for no case)."""
    if path_or_name is None:
        return {}, "(defaults and command-line options)", None
    path = Path(path_or_name)
    if path.is_file() or (path.suffix == ".toml" and str(path_or_name) not in builtin_case_names()):
        if not path.is_file():
            raise CaseError(f"case file {path} does not exist")
        text, source, folder = path.read_text(encoding="utf-8"), str(path), path.resolve().parent
    else:
        name = str(path_or_name)
        if name not in builtin_case_names():
            raise CaseError(
                f"{name!r} is neither a case file nor a built-in case; built-in cases: "
                f"{', '.join(builtin_case_names())}"
            )
        files = resources.files(BUILTIN_CASES)
        text = files.joinpath(f"{name}.toml").read_text("utf-8")
        source, folder = f"built-in case {name!r}", Path(str(files))
    try:
        return tomllib.loads(text), source, folder
    except tomllib.TOMLDecodeError as error:
        raise CaseError(f"invalid TOML in {source}: {error}") from None


def load_case(path_or_name: str | Path | None, overrides: dict[str, Any] | None = None) -> Case:
    """Load and validate a case from a TOML file or a built-in case name.

    ``overrides`` maps dotted keys (``"orientation.model"``) to values applied before
    validation, so command-line options get the same checks and messages as the file.
    """
    data, source, folder = read_case(path_or_name)
    for dotted, value in (overrides or {}).items():
        table = data
        *parents, leaf = dotted.split(".")
        for part in parents:
            table = table.setdefault(part, {})
        table[leaf] = value
    return parse_case(data, source=source, case_dir=folder)
