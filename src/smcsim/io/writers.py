"""Result writers that never leave a half-written file: write to a temporary file in the
same folder, flush to disk, then rename over the target (atomic on POSIX and Windows).
Every result file gets the permissions of a file the user creates (``0o666`` less the
umask, usually 0644: readable by others), not the 0600 of a temporary file."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from smcsim.core import validate

__all__ = [
    "atomic_output_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_csv",
    "write_json",
]


def _file_mode() -> int:
    """``0o666`` less the process umask: the mode ``open()`` gives a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_output_path(path: str | Path) -> Iterator[Path]:
    """Give a temporary path for a library that writes files by name (meshio, h5py).

    The temporary file lies in the folder of ``path`` (created if missing) and is named
    ``.<name>.<random>.tmp``. When the ``with`` block ends normally, the file is flushed to
    disk and renamed over ``path``; when it raises, the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        descriptor = os.open(temporary, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
        os.chmod(temporary, _file_mode())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; creates missing parent folders."""
    with atomic_output_path(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_csv(path: str | Path, columns: Sequence[str], rows: np.ndarray) -> Path:
    """Write a CSV with a header line and one row per line of ``rows (n, len(columns))``.

    Numbers are written with 17 significant digits, so they read back bit for bit.
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    validate.array_shape("rows", rows, ("n", len(columns)))
    lines = [",".join(columns)]
    lines += [",".join(f"{value:.17g}" for value in row) for row in rows]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON (NumPy arrays and scalars converted)."""
    return atomic_write_text(path, json.dumps(data, indent=2, default=_jsonable) + "\n")
