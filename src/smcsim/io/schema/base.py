"""The machinery every case table shares: the frozen table model, the errors and
warnings of a case, and keys that moved.

A table is a frozen pydantic model that forbids unknown keys (:class:`Table`). A key
that an earlier version of the case language used and that now lives elsewhere is listed
in the table's :attr:`Table.moved` (``old key -> where it is now``); such a key is
refused with ``table.old = value: moved to new.key``, so an old case file says what to
write instead.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

__all__ = [
    "CaseError",
    "CaseName",
    "CaseWarning",
    "PositiveFloat",
    "Table",
    "moved_keys",
]


class CaseError(ValueError):
    """A case file or case dictionary that does not validate; the message lists every problem."""


class CaseWarning(UserWarning):
    """A case that validates but is suspicious (it runs, perhaps not as meant); issued with
    :func:`warnings.warn` when the case is validated."""


PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
CaseName = Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]

MOVED = "moved_key"
"""The pydantic error type of a key that moved (its context holds ``moves``)."""


def moved_keys(moves: list[tuple[str, Any, str]]) -> PydanticCustomError:
    """The error for keys that moved: ``moves`` holds (key relative to the table, its
    value, where it is now); :func:`smcsim.io.schema.loading.format_errors` prints one
    line ``table.key = value: moved to ...`` per entry."""
    return PydanticCustomError(MOVED, "moved keys", {"moves": moves})


class Table(BaseModel):
    """A case table: frozen, unknown keys refused, defaults validated. ``moved`` maps a
    key that moved to its new place (text such as ``"grid.cells"``)."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)
    moved: ClassVar[dict[str, str]] = {}

    @model_validator(mode="before")
    @classmethod
    def _moved_keys(cls, data: Any) -> Any:
        if isinstance(data, dict) and cls.moved:
            moves = [(key, data[key], cls.moved[key]) for key in cls.moved if key in data]
            if moves:
                raise moved_keys(moves)
        return data
