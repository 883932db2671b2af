"""Command-line values: ``--param NAME=VALUE`` and the ``--set KEY=V1,V2`` sweeps, their
combinations and the run labels that name the varied settings."""

from __future__ import annotations

import itertools
import tomllib

from smcsim.cli.common import _fail


def _parse_parameters(items: list[str]) -> dict[str, float]:
    parameters = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            parameters[name.strip()] = float(value)
        except ValueError:
            _fail(f"--param = {item!r}: not NAME=NUMBER (expected e.g. --param kappa=0.1)")
    return parameters


def _split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside square brackets (``[1, 2],[3, 4]`` -> two)."""
    items, depth, start = [], 0, 0
    for position, char in enumerate(text):
        if char == "[":
            depth += 1
        elif char == "]":
            depth -= 1
        elif char == "," and depth == 0:
            items.append(text[start:position])
            start = position + 1
    items.append(text[start:])
    return items


def _sweep_values(text: str) -> list[float | str | list]:
    """The values of one ``--set KEY=V1,V2`` option: numbers, words, and TOML arrays in
    square brackets (``[4e-3, 4e-3, 1e-3]``: one value, however many commas it holds)."""
    values: list[float | str | list] = []
    for item in _split_top_level(text):
        item = item.strip()
        if item.startswith("["):
            try:
                values.append(tomllib.loads(f"value = {item}")["value"])
            except tomllib.TOMLDecodeError:
                _fail(f"--set value {item!r}: not a TOML array (expected e.g. [4e-3, 4e-3, 1e-3])")
            continue
        try:
            values.append(float(item))
        except ValueError:
            values.append(item)
    return values


def _parse_sweep(items: list[str]) -> dict[str, list[float | str]]:
    """``key=v1,v2`` options -> ``{key: [v1, v2]}`` (in the order given)."""
    sweep: dict[str, list[float | str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            _fail(
                f"--set = {item!r}: not KEY=V1,V2,... (expected e.g. "
                "--set friction.coefficient=1e6,3e6)"
            )
        sweep[key.strip()] = _sweep_values(values)
    return sweep


def _combinations(sweep: dict[str, list[float | str]]) -> list[dict[str, float | str]]:
    """One override dictionary per run: the cartesian product of the sweep's values."""
    keys = list(sweep)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*sweep.values())]


def _label(overrides: dict[str, float | str]) -> str:
    return ", ".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in overrides.items()
    )
