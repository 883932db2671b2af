"""HDF5 checkpoints of long runs, written atomically so that a crash while writing never
corrupts the previous checkpoint.

Layout of a checkpoint file:

- root attributes ``format`` (``"smcsim-checkpoint"``), ``format_version`` (integer),
  ``smcsim_version`` (the writing ``smcsim.__version__``) and ``metadata`` (a JSON string,
  e.g. the case);
- group ``/arrays``: one dataset per array, with its shape and dtype;
- group ``/scalars``: one attribute per scalar (float, int, str or bool).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from smcsim import __version__
from smcsim.core import validate
from smcsim.io.writers import atomic_output_path

__all__ = [
    "FORMAT_VERSION",
    "Checkpoint",
    "CheckpointError",
    "checkpoint_name",
    "latest_checkpoint",
    "load_checkpoint",
    "save_checkpoint",
]

FORMAT_NAME = "smcsim-checkpoint"
FORMAT_VERSION = 1
"""Version of the file layout; :func:`load_checkpoint` refuses files with a newer one."""

_STEP_NUMBER = re.compile(r"(\d+)")

Scalar = float | int | str | bool


class CheckpointError(ValueError):
    """A checkpoint is missing, is not an smcsim checkpoint, is damaged or is too new."""


@dataclass(frozen=True)
class Checkpoint:
    """The content of a checkpoint file.

    Attributes:
        arrays: name -> array, with the shape and dtype it was saved with.
        scalars: name -> Python ``float``, ``int``, ``str`` or ``bool``.
        metadata: the JSON-serialisable dict given to :func:`save_checkpoint`.
        version: format version of the file (at most :data:`FORMAT_VERSION`).
        smcsim_version: ``smcsim.__version__`` of the program that wrote it.
    """

    arrays: dict[str, np.ndarray]
    scalars: dict[str, Scalar]
    metadata: dict[str, Any] = field(default_factory=dict)
    version: int = FORMAT_VERSION
    smcsim_version: str = __version__


def _check_name(kind: str, name: object) -> str:
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        raise validate.error(
            f"{kind} name", name, "not a valid name", "a non-empty string without '/', not . or .."
        )
    return name


def _check_scalar(name: str, value: object) -> Scalar:
    """``value`` as a Python scalar; NumPy scalars are accepted and converted."""
    if isinstance(value, np.generic):
        value = value.item()
    if not isinstance(value, float | int | str | bool):
        raise TypeError(
            f"scalars[{name!r}] is a {type(value).__name__}; expected float, int, str or bool"
        )
    return value


def _check_array(name: str, value: object) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "biufc":
        raise TypeError(
            f"arrays[{name!r}] has dtype {array.dtype}; only bool and numeric arrays are saved"
        )
    return array


def save_checkpoint(
    path: str | Path,
    arrays: Mapping[str, np.ndarray],
    scalars: Mapping[str, Scalar],
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Save a checkpoint to the HDF5 file ``path``, atomically.

    Args:
        path: the file to write (for a series, ``folder / checkpoint_name(step)``).
        arrays: name -> bool or numeric array of any shape (the solver state).
        scalars: name -> float, int, str or bool (time [s], step, ...).
        metadata: JSON-serialisable dict (e.g. the case), stored as a JSON string.

    The previous content of ``path`` is replaced only once the new file is complete and
    on disk; if writing fails, ``path`` is unchanged and no temporary file is left.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: an array or scalar name is empty or contains '/'.
        TypeError: an array, scalar or the metadata cannot be saved.
    """
    checked_arrays = {
        _check_name("array", name): _check_array(name, value) for name, value in arrays.items()
    }
    checked_scalars = {
        _check_name("scalar", name): _check_scalar(name, value) for name, value in scalars.items()
    }
    if metadata is not None and not isinstance(metadata, Mapping):
        raise TypeError(f"metadata must be a dict, got {type(metadata).__name__}")
    try:
        metadata_text = json.dumps(dict(metadata or {}))
    except TypeError as error:
        raise TypeError(f"metadata is not JSON-serialisable: {error}") from error

    path = Path(path)
    with atomic_output_path(path) as temporary, h5py.File(temporary, "w") as file:
        file.attrs["format"] = FORMAT_NAME
        file.attrs["format_version"] = FORMAT_VERSION
        file.attrs["smcsim_version"] = __version__
        file.attrs["metadata"] = metadata_text
        array_group = file.create_group("arrays")
        for name, array in checked_arrays.items():
            array_group.create_dataset(name, data=array)
        scalar_group = file.create_group("scalars")
        for name, value in checked_scalars.items():
            scalar_group.attrs[name] = value
    return path


def _python_scalar(value: Any) -> Scalar:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _text_attribute(file: h5py.File, name: str) -> str | None:
    value = file.attrs.get(name)
    if isinstance(value, bytes):
        return value.decode("utf-8")
    return value if isinstance(value, str) else None


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load the checkpoint ``path`` written by :func:`save_checkpoint`.

    Raises:
        CheckpointError: the file does not exist, is not an smcsim checkpoint (not HDF5,
            or HDF5 without the smcsim layout), is damaged, or has a format version newer
            than :data:`FORMAT_VERSION`.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        file = h5py.File(path, "r")
    except OSError as error:
        raise CheckpointError(f"{path} is not an smcsim checkpoint (not HDF5): {error}") from error
    with file:
        if _text_attribute(file, "format") != FORMAT_NAME:
            raise CheckpointError(f"{path} is not an smcsim checkpoint (no format attribute)")
        version = file.attrs.get("format_version")
        if not isinstance(version, int | np.integer):
            raise CheckpointError(f"{path} has no integer format_version")
        version = int(version)
        if version > FORMAT_VERSION:
            raise CheckpointError(
                f"{path} has checkpoint format version {version}, newer than the version "
                f"{FORMAT_VERSION} this smcsim {__version__} reads; update smcsim"
            )
        try:
            metadata = json.loads(_text_attribute(file, "metadata") or "")
            array_group, scalar_group = file["arrays"], file["scalars"]
            arrays = {name: dataset[()] for name, dataset in array_group.items()}
            scalars = {name: _python_scalar(value) for name, value in scalar_group.attrs.items()}
        except (KeyError, OSError, ValueError) as error:
            raise CheckpointError(f"checkpoint {path} is damaged: {error}") from error
        if not isinstance(metadata, dict):
            raise CheckpointError(f"checkpoint {path} is damaged: metadata is not a dict")
        return Checkpoint(
            arrays={name: np.asarray(value) for name, value in arrays.items()},
            scalars=scalars,
            metadata=metadata,
            version=version,
            smcsim_version=_text_attribute(file, "smcsim_version") or "unknown",
        )


def checkpoint_name(step: int) -> str:
    """File name of the checkpoint of time step ``step`` (>= 0): ``checkpoint_000120.h5``."""
    step = validate.integer_in_range("step", step, lower=0)
    return f"checkpoint_{step:06d}.h5"


def latest_checkpoint(folder: str | Path, pattern: str = "checkpoint_*.h5") -> Path | None:
    """The file in ``folder`` matching the glob ``pattern`` with the highest step number
    (the last run of digits in its name
    before the extension), or ``None`` when there is none.

    Steps are compared as numbers, so ``checkpoint_1000000.h5`` is newer than
    ``checkpoint_999999.h5``; names without digits are ignored.
    """
    candidates = []
    for candidate in Path(folder).glob(pattern):
        numbers = _STEP_NUMBER.findall(candidate.stem)
        if candidate.is_file() and numbers:
            candidates.append((int(numbers[-1]), candidate.name, candidate))
    return max(candidates)[2] if candidates else None
