"""A run's results folder: checked before computing, cleared of an older run's checkpoints,
and restarted only from a checkpoint of the same case.

- :func:`check_output_folder`: ``--out`` must be a folder (or not exist yet) that this
  process can write; a one-line :class:`ResultsFolderError` otherwise.
- :func:`case_digest`: SHA-256 of the resolved case (its ``model_dump``) without the keys
  that end or pace a run (:data:`RESTART_FREE_KEYS` of ``[run]``), so a run stopped early
  (``max_steps``) or continued further (``end_time``) restarts, and any other change does
  not.
- :func:`prepare_results_folder`: for a new run, remove the checkpoints an older run left
  (a later ``--restart`` would resume *that* run); for a restart, find the newest
  checkpoint and refuse it unless it was written by the same case, before any output is
  touched.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from smcsim.io.checkpoint import latest_checkpoint, load_checkpoint

__all__ = [
    "CHECKPOINT_FOLDER",
    "RESTART_FREE_KEYS",
    "ResultsFolderError",
    "case_digest",
    "check_output_folder",
    "prepare_results_folder",
]

CHECKPOINT_FOLDER = "checkpoints"
RESTART_FREE_KEYS = ("end_time", "final_gap", "max_steps")
"""Keys of a case's ``[run]`` table that a restart may change: where the run ends. The
``[output]`` table (how often the run writes) may change too; the physics, the grid and
the step control must stay."""

RESTART_FREE_TABLES = ("output",)
"""Tables of a case that a restart may change wholly."""


class ResultsFolderError(ValueError):
    """The results folder cannot take this run (a file, not writable, wrong checkpoint)."""


def check_output_folder(out: str | Path) -> Path:
    """``out`` as a Path if it is a folder this process may write into, or does not exist
    and its nearest existing parent is a writable folder; else :class:`ResultsFolderError`."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ResultsFolderError(f"--out = {str(out)!r}: is a file (expected a folder)")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ResultsFolderError(
            f"--out = {str(out)!r}: {str(probe)!r} is not writable (expected a folder this "
            "user may write)"
        )
    return out


def case_digest(case: dict[str, Any]) -> str:
    """SHA-256 (hex) of the resolved case ``case`` (a ``model_dump``) without the
    :data:`RESTART_FREE_KEYS` of its ``run`` table and the :data:`RESTART_FREE_TABLES`;
    keys in sorted order, floats as JSON."""
    data = copy.deepcopy(case)
    for table in RESTART_FREE_TABLES:
        data.pop(table, None)
    run = data.get("run")
    if isinstance(run, dict):
        for key in RESTART_FREE_KEYS:
            run.pop(key, None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def prepare_results_folder(
    out: str | Path, *, case: dict[str, Any], restart: bool, checkpoints: str = CHECKPOINT_FOLDER
) -> Path | None:
    """Check ``out`` (:func:`check_output_folder`) and its checkpoints for a run of
    ``case`` (the resolved case's ``model_dump``).

    New run (``restart=False``): delete ``out/checkpoints/checkpoint_*.h5`` of an older run
    and return None. Restart: return the newest checkpoint, after checking that it was
    written for the same case (:func:`case_digest` of the case stored in its metadata);
    :class:`ResultsFolderError` (one line, naming the folder) if there is none or it
    belongs to another case. Nothing in ``out`` is changed on a restart."""
    out = check_output_folder(out)
    folder = out / checkpoints
    if not restart:
        for old in folder.glob("checkpoint_*.h5"):
            old.unlink(missing_ok=True)
        return None
    latest = latest_checkpoint(folder)
    if latest is None:
        raise ResultsFolderError(
            f"--restart: no checkpoint in {str(folder)!r} (expected a folder of an earlier "
            "run of this case; run without --restart to start it)"
        )
    stored = load_checkpoint(latest).metadata.get("case")
    if not isinstance(stored, dict) or case_digest(stored) != case_digest(case):
        name = stored.get("name") if isinstance(stored, dict) else None
        raise ResultsFolderError(
            f"--restart: {str(latest)!r} was written by "
            f"{'case ' + repr(name) if name else 'another run'} with other settings "
            "(expected a checkpoint of this case: run without --restart, or choose another "
            "--out)"
        )
    return latest
