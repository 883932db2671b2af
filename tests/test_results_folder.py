"""The results folder of a run (issue 14, reliability): checked before computing, cleared of
an older run's checkpoints, restarted only from a checkpoint of the same case, and its
files readable by others."""

from __future__ import annotations

import json
import os
import stat

import pytest

from smcsim.io.results import (
    ResultsFolderError,
    case_digest,
    check_output_folder,
    prepare_results_folder,
)
from smcsim.io.schema import load_case, parse_case
from smcsim.io.writers import write_json
from smcsim.simulation.bundles import run_bundle_case
from smcsim.simulation.flow import run_flow_case
from tests.test_flow_run import _write_small_case


def tiny_flow(tmp_path, output=None, **run):
    """The small flow case of test_flow_run with fields written only at the end, ``output``
    changes to its [output] table and ``run`` changes to its [run] table."""
    data = load_case(_write_small_case(tmp_path)).model_dump()
    data["run"].update(**run)
    data["output"].update({"interval": 100.0, **(output or {})})
    return parse_case(data)


def test_out_that_is_a_file_is_refused_before_computing(tmp_path):
    target = tmp_path / "results.txt"
    target.write_text("not a folder")
    with pytest.raises(ResultsFolderError, match=r"--out = .*results.txt.*is a file"):
        run_flow_case(tiny_flow(tmp_path), target)
    assert target.read_text() == "not a folder"
    assert check_output_folder(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_out_in_a_read_only_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(ResultsFolderError, match="not writable"):
            check_output_folder(locked / "run")
    finally:
        locked.chmod(0o700)


def test_case_digest_ignores_where_a_run_ends_and_nothing_else(tmp_path):
    case = tiny_flow(tmp_path).model_dump()
    longer = tiny_flow(
        tmp_path, {"interval": 0.5, "checkpoint_interval": 3}, max_steps=7, final_gap=0.0025,
        end_time=2.0,
    )  # fmt: skip
    assert case_digest(longer.model_dump()) == case_digest(case)
    other = tiny_flow(tmp_path).model_dump()
    other["material"]["viscosity"]["viscosity"] = 2.0e5
    assert case_digest(other) != case_digest(case)
    finer = tiny_flow(tmp_path, max_step=0.01).model_dump()
    assert case_digest(finer) != case_digest(case)


def test_a_new_run_clears_the_checkpoints_an_older_run_left(tmp_path):
    """An older run leaves checkpoints; a new run of another case in the same folder writes
    none of its own (interval above its step count): its --restart must not resume the
    older run, so the folder has no checkpoint and the restart is refused."""
    out = tmp_path / "out"
    run_flow_case(tiny_flow(tmp_path, {"checkpoint_interval": 1}, max_steps=4), out)
    assert sorted((out / "checkpoints").glob("checkpoint_*.h5"))
    other = tiny_flow(tmp_path, {"checkpoint_interval": 10_000})
    other = other.model_copy(update={"name": "other"})
    run_flow_case(other, out)
    assert not sorted((out / "checkpoints").glob("checkpoint_*.h5"))
    with pytest.raises(ResultsFolderError, match="no checkpoint"):
        run_flow_case(other, out, restart=True)


def test_restart_refuses_another_cases_checkpoint_and_touches_no_output(tmp_path):
    out = tmp_path / "out"
    run_flow_case(tiny_flow(tmp_path, {"checkpoint_interval": 2}, max_steps=4), out)
    before = {path: path.read_bytes() for path in out.rglob("*") if path.is_file()}
    data = tiny_flow(tmp_path).model_dump()
    data["grid"]["spacing"] = [0.0025, 0.02, 0.001]
    with pytest.raises(ResultsFolderError, match="written by case 'tiny' with other settings"):
        run_flow_case(parse_case(data), out, restart=True)
    after = {path: path.read_bytes() for path in out.rglob("*") if path.is_file()}
    assert after == before
    run_flow_case(tiny_flow(tmp_path), out, restart=True)  # the same case continues


def test_bundle_restart_refuses_another_cases_checkpoint(tmp_path):
    case = load_case("bundle_shear")
    short = case.model_copy(
        update={
            "run": case.run.model_copy(update={"end_time": 0.05}),
            "output": case.output.model_copy(update={"checkpoint_interval": 5}),
        }
    )
    out = tmp_path / "bundles"
    run_bundle_case(short, out)
    data = short.model_dump()
    data["run"]["courant"] = 0.5 * data["run"]["courant"]
    with pytest.raises(ResultsFolderError, match="other settings"):
        run_bundle_case(parse_case(data), out, restart=True)
    assert prepare_results_folder(out, case=short.model_dump(), restart=True) is not None


def test_result_files_are_readable_by_others(tmp_path):
    """Atomic writes give a result file the mode of a new file (0o666 less the umask):
    0644 under the usual umask 022, not the 0600 of a temporary file."""
    previous = os.umask(0o022)
    try:
        path = write_json(tmp_path / "summary.json", {"a": 1})
        run_flow_case(
            tiny_flow(tmp_path, {"checkpoint_interval": 1}, max_steps=2), tmp_path / "run"
        )
    finally:
        os.umask(previous)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    files = [p for p in (tmp_path / "run").rglob("*") if p.is_file()]
    assert {p.suffix for p in files} >= {".csv", ".json", ".vtu", ".pvd", ".png", ".h5"}
    assert {stat.S_IMODE(p.stat().st_mode) for p in files} == {0o644}


def test_out_that_this_user_may_not_write_is_refused(tmp_path, monkeypatch):
    """The same check as the read-only folder above, for a user without write access
    (``os.access`` says no: root passes the chmod test, so it is simulated)."""
    monkeypatch.setattr("smcsim.io.results.os.access", lambda path, mode: False)
    with pytest.raises(ResultsFolderError, match=r"--out = .*is not writable"):
        run_flow_case(tiny_flow(tmp_path), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def interrupt_after(steps: int):
    calls = []

    def progress(values):
        calls.append(values)
        if len(calls) == steps:
            raise KeyboardInterrupt

    return progress


def test_an_interrupted_flow_run_writes_its_history_and_can_restart(tmp_path):
    """Ctrl-C (KeyboardInterrupt from the progress callback after the 3rd step; checkpoints
    every 2 steps): history.csv holds the 3 rows so far, summary.json says where it
    stopped, the interrupt propagates, and --restart continues from the checkpoint of step
    2 to the end of the uninterrupted run, with as many rows."""
    case = tiny_flow(tmp_path, {"checkpoint_interval": 2})
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        run_flow_case(case, out, progress=interrupt_after(3))
    rows = (out / "history.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error"].startswith("interrupted at t = ")
    reference = run_flow_case(case, tmp_path / "reference")
    resumed = run_flow_case(case, out, restart=True)
    assert resumed.column("gap_m")[-1] == pytest.approx(reference.column("gap_m")[-1])
    assert len(resumed.rows) == len(reference.rows)


def test_an_interrupted_bundle_run_writes_its_history(tmp_path):
    case = load_case("bundle_shear")
    short = case.model_copy(update={"run": case.run.model_copy(update={"end_time": 0.05})})
    out = tmp_path / "bundles"
    with pytest.raises(KeyboardInterrupt):
        run_bundle_case(short, out, progress=interrupt_after(3))
    assert len((out / "history.csv").read_text().strip().splitlines()) >= 2
    assert json.loads((out / "summary.json").read_text())["error"].startswith("interrupted")
