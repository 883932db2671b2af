"""Measured data: a CSV file whose header names every column with its unit,
``time [s], T3 [C], force [kN]``, read into SI arrays.

:func:`read_table` parses the file, converts every column to SI (:func:`parse_unit`) and
refuses, in one line that names the file, the column and the row, what cannot be used:
a header cell without a unit in brackets, a unit that does not parse, a cell that is not a
number or is NaN/inf, a row with the wrong number of cells. :meth:`Table.column` asks for a
column of a kind of quantity (a missing column or one of another quantity is an error),
:meth:`Table.check_known` refuses columns a fit does not use, and :meth:`Table.time`
checks that time increases strictly. Rows are numbered as in the file (the header is
line 1, the first data row line 2).
"""

from __future__ import annotations

import csv
import hashlib
import io
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["QUANTITIES", "DataError", "Table", "parse_unit", "read_table"]


class DataError(ValueError):
    """Bad measured data; the message is one line naming the file, column and row."""


#: Quantity -> {unit spelling: (scale, offset)}: ``SI = value * scale + offset``.
QUANTITIES: dict[str, dict[str, tuple[float, float]]] = {
    "time": {"s": (1.0, 0.0), "min": (60.0, 0.0), "h": (3600.0, 0.0)},
    "temperature": {"k": (1.0, 0.0), "c": (1.0, 273.15), "degc": (1.0, 273.15)},
    "length": {"m": (1.0, 0.0), "mm": (1e-3, 0.0), "um": (1e-6, 0.0)},
    "pressure": {
        "pa": (1.0, 0.0),
        "kpa": (1e3, 0.0),
        "mpa": (1e6, 0.0),
        "gpa": (1e9, 0.0),
        "bar": (1e5, 0.0),
    },
    "force": {"n": (1.0, 0.0), "kn": (1e3, 0.0)},
    "viscosity": {"pas": (1.0, 0.0), "mpas": (1e-3, 0.0), "kpas": (1e3, 0.0)},
    "rate": {"1/s": (1.0, 0.0), "s^-1": (1.0, 0.0)},
    "conductivity": {"w/(mk)": (1.0, 0.0)},
    "gap_conductance": {"w/(m^2k)": (1.0, 0.0), "w/(m2k)": (1.0, 0.0)},
    "dimensionless": {"-": (1.0, 0.0), "1": (1.0, 0.0)},
}

#: SI unit of each quantity, as messages and output files write it.
SI_UNITS = {
    "time": "s",
    "temperature": "K",
    "length": "m",
    "pressure": "Pa",
    "force": "N",
    "viscosity": "Pa s",
    "rate": "1/s",
    "conductivity": "W/(m K)",
    "gap_conductance": "W/(m^2 K)",
    "dimensionless": "-",
}

_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*\[(?P<unit>[^\[\]]*)\]\s*$")


def _normal_unit(text: str) -> str:
    """Lower case, degree signs and micro signs spelled out, spaces, ``*`` and ``.``
    between factors dropped: ``Pa s``, ``Pa*s``, ``Pa.s`` -> ``pas``; ``°C`` -> ``degc``;
    ``µm`` -> ``um``; ``W/(m K)`` -> ``w/(mk)``."""
    text = text.strip().replace("°", "deg").replace("µ", "u").replace("μ", "u")
    text = text.lower().replace("deg c", "degc")
    if text in {"-", "1"}:
        return text
    return re.sub(r"[\s*·]|(?<=[a-z])\.(?=[a-z])", "", text)


def parse_unit(unit: str) -> tuple[str, float, float]:
    """``(quantity, scale, offset)`` of a unit spelling (``SI = value * scale + offset``).

    Accepted (case-insensitive, spaces or ``*`` between factors): time s, min, h;
    temperature K, C, degC, °C; length m, mm, um; pressure Pa, kPa, MPa, GPa, bar; force N,
    kN; viscosity Pa s, mPa s, kPa s; rate 1/s, s^-1; W/(m K); W/(m^2 K); dimensionless
    ``-`` or ``1``. Raises :class:`DataError` for anything else."""
    key = _normal_unit(unit)
    for quantity, units in QUANTITIES.items():
        if key in units:
            scale, offset = units[key]
            return quantity, scale, offset
    raise DataError(f"unit {unit!r} does not parse")


@dataclass(frozen=True)
class Column:
    """One column: ``name`` (header without unit), ``unit`` as written, ``quantity``,
    ``values (n_rows,)`` in SI units."""

    name: str
    unit: str
    quantity: str
    values: np.ndarray


@dataclass
class Table:
    """A parsed data file: ``columns`` by name (in file order), ``path`` and the SHA-256
    ``digest`` of its bytes."""

    path: str
    digest: str
    columns: dict[str, Column] = field(default_factory=dict)
    line_numbers: list[int] = field(default_factory=list)

    def line(self, row: int) -> int:
        """The file line of data row ``row`` (0-based)."""
        return self.line_numbers[row]

    @property
    def rows(self) -> int:
        """Number of data rows."""
        return len(next(iter(self.columns.values())).values) if self.columns else 0

    def _where(self, name: str) -> str:
        column = self.columns[name]
        return f"{self.path}: column '{column.name} [{column.unit}]'"

    def column(self, name: str, quantity: str) -> np.ndarray:
        """The SI values ``(rows,)`` of column ``name``, which must hold ``quantity``."""
        if name not in self.columns:
            raise DataError(
                f"{self.path}: column {name!r} is missing (expected a column "
                f"'{name} [{SI_UNITS[quantity]}]' or another {quantity} unit; the file has "
                f"{', '.join(repr(c) for c in self.columns) or 'no columns'})"
            )
        column = self.columns[name]
        if column.quantity != quantity:
            raise DataError(
                f"{self._where(name)}: unit {column.unit!r} is a {column.quantity}, "
                f"expected a {quantity} unit such as {SI_UNITS[quantity]!r}"
            )
        return column.values

    def time(self, name: str = "time") -> np.ndarray:
        """The time column (s), which must increase strictly from row to row."""
        t = self.column(name, "time")
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0)) + 1
            raise DataError(
                f"{self._where(name)}, row {self.line(k)}: time {float(t[k])!r} s is not after the "
                f"previous row's {float(t[k - 1])!r} s (expected strictly increasing time)"
            )
        return t

    def check_known(self, known: Iterable[str]) -> None:
        """Refuse a column whose name is not in ``known``."""
        known = list(known)
        for name in self.columns:
            if name not in known:
                raise DataError(
                    f"{self._where(name)}: unknown column (expected one of "
                    f"{', '.join(repr(k) for k in known)}; name it in the config or remove it)"
                )


def _parse_header(path: str, cells: list[str]) -> list[tuple[str, str, str, float, float]]:
    parsed, seen = [], set()
    for index, cell in enumerate(cells):
        match = _HEADER.match(cell)
        if not match or not match["name"]:
            raise DataError(
                f"{path}: column {index + 1} header {cell.strip()!r} has no unit (expected "
                "'name [unit]', e.g. 'time [s]')"
            )
        name, unit = match["name"], match["unit"].strip()
        if name in seen:
            raise DataError(f"{path}: column {name!r} appears twice (expected unique names)")
        seen.add(name)
        try:
            quantity, scale, offset = parse_unit(unit)
        except DataError:
            raise DataError(
                f"{path}: column '{name} [{unit}]': unit {unit!r} does not parse (expected "
                "s, min, h; K, C; m, mm, um; Pa, kPa, MPa, GPa, bar; N, kN; Pa s, mPa s, "
                "kPa s; 1/s; W/(m K); W/(m^2 K); -)"
            ) from None
        parsed.append((name, unit, quantity, scale, offset))
    return parsed


def read_table(path: str | Path) -> Table:
    """Read a CSV data file (comma separated, ``#`` comment lines allowed before the
    header) into a :class:`Table` of SI columns; raises :class:`DataError` (one line)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise DataError(
            f"{path}: {error.strerror or error} (expected a readable CSV file)"
        ) from None
    label = str(path)
    text = raw.decode("utf-8-sig", errors="replace")
    lines = [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise DataError(f"{label}: empty (expected a header 'name [unit], ...' and data rows)")
    records = list(csv.reader(io.StringIO("\n".join(line for _, line in lines))))
    header = _parse_header(label, records[0])
    if len(lines) < 2:
        raise DataError(f"{label}: no data rows (expected at least one row under the header)")
    values = np.empty((len(lines) - 1, len(header)))
    for row, ((number, _), cells) in enumerate(zip(lines[1:], records[1:], strict=True)):
        if len(cells) != len(header):
            raise DataError(
                f"{label}, row {number}: {len(cells)} cells (expected {len(header)}, one per "
                "column of the header)"
            )
        for j, cell in enumerate(cells):
            name, unit = header[j][:2]
            try:
                value = float(cell)
            except ValueError:
                raise DataError(
                    f"{label}: column '{name} [{unit}]', row {number}: {cell.strip()!r} is "
                    "not a number"
                ) from None
            if not np.isfinite(value):
                raise DataError(
                    f"{label}: column '{name} [{unit}]', row {number}: {cell.strip()!r} "
                    "(expected a finite number)"
                )
            values[row, j] = value
    table = Table(
        path=label,
        digest="sha256:" + hashlib.sha256(raw).hexdigest(),
        line_numbers=[number for number, _ in lines[1:]],
    )
    for j, (name, unit, quantity, scale, offset) in enumerate(header):
        table.columns[name] = Column(name, unit, quantity, values[:, j] * scale + offset)
    return table
