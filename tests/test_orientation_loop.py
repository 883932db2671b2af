"""The orientation case in the simulation loop: continued integrations take the same steps
as one call, the loop gives the in-memory numbers, and a restart continues a stopped run."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from smcsim.io.results import ResultsFolderError
from smcsim.io.schema import load_case
from smcsim.orientation import evolve
from smcsim.orientation.integrate import IntegrationStats
from smcsim.orientation.sampling import initial_state
from smcsim.simulation.orientation import run_orientation_case

SHEAR = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def test_a_continued_integration_takes_the_steps_of_one_call():
    """evolve over 0..20 in 40 calls, each from the last output with the step size and
    rate the previous call carried on, equals one call over all outputs bit for bit, with
    the same step and rate-evaluation counts."""
    A0 = np.stack([initial_state("isotropic"), initial_state("planar_isotropic")])
    t = np.linspace(0.0, 20.0, 41)
    options = {"model": "folgar_tucker", "xi": 0.98, "closure": "orf", "Ci": 0.01}
    whole = IntegrationStats()
    reference = evolve(A0, SHEAR, t, stats=whole, **options)
    A, step, rate = A0, None, None
    accepted = evaluations = 0
    for k in range(1, t.size):
        stats = IntegrationStats()
        A = evolve(A, SHEAR, t[k - 1 : k + 1], stats=stats, first_step=step,
                   first_rate=rate, **options)[-1]  # fmt: skip
        step, rate = stats.next_step, stats.next_rate
        accepted += stats.accepted_steps
        evaluations += stats.rate_evaluations
        np.testing.assert_array_equal(A, reference[k])
    assert (accepted, evaluations) == (whole.accepted_steps, whole.rate_evaluations)


def test_without_the_carried_step_a_continued_integration_differs():
    """The test above can fail: restarting each output with a fresh step estimate moves A."""
    A0 = initial_state("isotropic")
    t = np.linspace(0.0, 20.0, 41)
    options = {"model": "folgar_tucker", "xi": 0.98, "Ci": 0.01}
    reference = evolve(A0, SHEAR, t, **options)
    A = A0
    for k in range(1, t.size):
        A = evolve(A, SHEAR, t[k - 1 : k + 1], **options)[-1]
    assert np.abs(A - reference[-1]).max() > 0.0


def test_the_loop_gives_the_numbers_of_the_call_in_memory(tmp_path):
    case = load_case(
        "shear_folgar_tucker",
        {"output.count": 41, "run.strain": 10.0, "output.checkpoint_interval": 10},
    )
    memory = run_orientation_case(case, ["orw3", "rsc"])
    looped = run_orientation_case(case, ["orw3", "rsc"], out=tmp_path)
    for a, b in zip(memory.runs, looped.runs, strict=True):
        np.testing.assert_array_equal(a.A, b.A)
        assert (a.stats.accepted_steps, a.stats.rate_evaluations) == (
            b.stats.accepted_steps, b.stats.rate_evaluations)  # fmt: skip
    np.testing.assert_array_equal(memory.time_s, looped.time_s)
    with open(tmp_path / "history.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 41
    assert float(rows[-1]["A11"]) == pytest.approx(memory.main.A[-1, 0, 0], rel=1e-15)
    assert (tmp_path / "history_folgar_tucker_orw3.csv").is_file()
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.h5"))


def test_a_stopped_run_restarts_to_the_uninterrupted_result(tmp_path):
    case = load_case("shear_folgar_tucker", {"output.count": 61, "run.strain": 10.0,
                                             "output.checkpoint_interval": 10})  # fmt: skip
    reference = run_orientation_case(case, ["orw3"])

    def stop(report: dict) -> None:
        if report["strain"] > 0.45 * case.run.strain:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_orientation_case(case, ["orw3"], out=tmp_path, progress=stop)
    with open(tmp_path / "history.csv", newline="") as handle:
        assert 20 < len(list(csv.DictReader(handle))) < 61  # the history so far is written
    resumed = run_orientation_case(case, ["orw3"], out=tmp_path, restart=True)
    for a, b in zip(reference.runs, resumed.runs, strict=True):
        np.testing.assert_array_equal(a.A, b.A)
    with pytest.raises(ResultsFolderError, match="checkpoint"):
        run_orientation_case(case, ["hybrid"], out=tmp_path, restart=True)
