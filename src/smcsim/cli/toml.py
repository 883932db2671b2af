"""TOML output of a resolved case (``smcsim check``): :func:`to_toml` writes nested
dictionaries as a TOML document and :func:`_resolved` dumps a validated case with every
default."""

from __future__ import annotations

import json
import math
import re
from pathlib import PurePath
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: object) -> str:
    return str(key) if _BARE_KEY.match(str(key)) else json.dumps(str(key))


def _toml_value(value: Any) -> str:
    """One TOML value: booleans, numbers (``inf``, ``nan``), strings and paths, arrays,
    inline tables (``None`` entries of inline tables are left out: TOML has no null)."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        value = float(value)
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str | PurePath):
        return json.dumps(str(value))
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    if isinstance(value, dict):
        items = (f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{" + ", ".join(items) + "}"
    raise TypeError(f"{value!r} ({type(value).__name__}) has no TOML form")


def _is_table(value: Any) -> bool:
    return isinstance(value, dict) and bool(value)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list | tuple) and bool(value) and all(map(_is_table, value))


def _toml_tables(table: dict, path: tuple[str, ...], lines: list[str]) -> None:
    for key, value in table.items():
        if value is None:
            lines.append(f"# {_toml_key(key)}: unset")
        elif not (_is_table(value) or _is_table_array(value)):
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in table.items():
        name = ".".join(_toml_key(part) for part in (*path, key))
        if _is_table(value):
            lines.extend(["", f"[{name}]"])
            _toml_tables(value, (*path, key), lines)
        elif _is_table_array(value):
            for item in value:
                lines.extend(["", f"[[{name}]]"])
                _toml_tables(item, (*path, key), lines)


def _resolved(model: BaseModel) -> dict:
    """``model.model_dump()`` in which a ``None`` the file cannot leave out (the field's
    default is not None) is ``false`` where the schema reads ``false`` as unset."""
    data = model.model_dump(mode="python")
    for name, field in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            data[name] = _resolved(value)
        elif isinstance(value, list | tuple) and value and isinstance(value[0], BaseModel):
            data[name] = [_resolved(item) for item in value]
        elif value is None and field.get_default(call_default_factory=True) is not None:
            try:
                probe = type(model).model_validate(model.model_dump() | {name: False})
            except ValidationError:
                continue
            if getattr(probe, name) is None:
                data[name] = False
    return data


def to_toml(data: dict) -> str:
    """``data`` (nested dicts, lists, tuples, scalars) as a TOML document: scalars and
    arrays first, then one ``[table]`` per nested dict and ``[[table]]`` per dict of a list
    of dicts; ``None`` values are written as ``# key: unset`` comments."""
    lines: list[str] = []
    _toml_tables(data, (), lines)
    return "\n".join(lines).strip("\n") + "\n"
