"""Progress of `smcsim run` when stdout is not a terminal (a log file; typer's CliRunner):
plain lines at the first report, every SMCSIM_PROGRESS_INTERVAL seconds of wall time and
at the end of each run, with the quantities of the progress bar."""

from __future__ import annotations

import itertools
import re

import pytest
from typer.testing import CliRunner

from smcsim.cli import app, progress

runner = CliRunner()

CLOCK = r"\d+:\d\d:\d\d"
LINE = re.compile(
    rf"(?P<label>.+): (?P<percent>\d+)% t = (?P<time>\S+) s / (?P<end>\S+) s, "
    rf"gap (?P<gap>\d+\.\d{{3}}) mm, elapsed (?P<elapsed>{CLOCK}), "
    rf"eta (?P<eta>{CLOCK}|-:--:--)"
)
"""A progress line of a rheometer run."""


def progress_lines(output: str) -> list[re.Match]:
    return [match for line in output.splitlines() if (match := LINE.fullmatch(line))]


def run(*arguments: str):
    result = runner.invoke(app, ["run", *map(str, arguments)])
    assert result.exit_code == 0, result.output
    return result


def test_every_report_is_a_line_at_interval_zero(tmp_path, monkeypatch):
    """linear_compression to 0.05 s in steps of 5 ms: 11 reports (t = 0 ... 0.05 s), each
    one line with its percentage of the end time, the gap and the times; the last at
    100 %, t = 0.05 s and the final gap of the summary table."""
    monkeypatch.setenv("SMCSIM_PROGRESS_INTERVAL", "0")
    result = run("linear_compression", "--out", tmp_path, "--set", "run.end_time=0.05")
    lines = progress_lines(result.output)
    assert len(lines) == 11, result.output
    assert {line["label"] for line in lines} == {"linear_compression"}
    assert {line["end"] for line in lines} == {"0.05"}
    times = [float(line["time"]) for line in lines]
    assert times == pytest.approx([0.005 * k for k in range(11)])
    assert [int(line["percent"]) for line in lines] == [10 * k for k in range(11)]
    assert lines[0]["eta"] == "-:--:--" and lines[-1]["eta"] == "0:00:00"
    assert f" {lines[-1]['gap']} │" in result.output  # final gap (mm) of the summary table
    assert result.output.index(lines[-1][0]) < result.output.index("press rheometer")


def test_a_long_interval_leaves_the_first_and_the_last_line_of_each_run(tmp_path, monkeypatch):
    """A sweep of two runs with an interval longer than the runs: two lines per run, its
    first report (0 %) and its last (100 %), labelled with the run."""
    monkeypatch.setenv("SMCSIM_PROGRESS_INTERVAL", "1e9")
    result = run("linear_compression", "--out", tmp_path, "--set", "run.end_time=0.05,0.1")
    lines = progress_lines(result.output)
    assert [(line["label"], line["percent"], line["time"]) for line in lines] == [
        ("run.end_time=0.05", "0", "0"), ("run.end_time=0.05", "100", "0.05"),
        ("run.end_time=0.1", "0", "0"), ("run.end_time=0.1", "100", "0.1"),
    ]  # fmt: skip


def test_lines_follow_the_wall_clock_interval(tmp_path, monkeypatch):
    """With a clock that advances 1 s per reading and an interval of 2.5 s, a run logs its
    first report (1 s after its start), then the first report 2.5 s or more after the
    previous line (every third), and its last report at its end."""
    monkeypatch.setenv("SMCSIM_PROGRESS_INTERVAL", "2.5")
    clock = itertools.count()
    monkeypatch.setattr(progress, "perf_counter", lambda: float(next(clock)))
    result = run("linear_compression", "--out", tmp_path, "--set", "run.end_time=0.05")
    lines = progress_lines(result.output)
    # start at 0 s; report k (k = 0 ... 10) at k + 1 s; the end reads the clock at 12 s
    assert [line["time"] for line in lines] == ["0", "0.015", "0.03", "0.045", "0.05"]
    assert [line["elapsed"] for line in lines] == [
        "0:00:01", "0:00:04", "0:00:07", "0:00:10", "0:00:12",
    ]  # fmt: skip
    assert lines[1]["eta"] == "0:00:09"  # 4 s for 30 %: 70 % more take 9.3 s


def test_the_module_attribute_is_the_default_interval(tmp_path, monkeypatch):
    """Without the environment variable, PROGRESS_INTERVAL (s) is the interval."""
    monkeypatch.delenv("SMCSIM_PROGRESS_INTERVAL", raising=False)
    monkeypatch.setattr(progress, "PROGRESS_INTERVAL", 0.0)
    result = run("linear_compression", "--out", tmp_path, "--set", "run.end_time=0.05")
    assert len(progress_lines(result.output)) == 11


def test_an_orientation_run_logs_its_strain(tmp_path, monkeypatch):
    """An orientation run (in the loop) logs a line per output with its strain, the last
    at 100 %."""
    monkeypatch.setenv("SMCSIM_PROGRESS_INTERVAL", "0")
    result = run("jeffery_orbit", "--out", tmp_path, "--set", "output.count=3")
    lines = result.output.splitlines()[:3]
    assert re.fullmatch(rf"jeffery_orbit: 50% t = 70 s, strain 70, elapsed {CLOCK}, eta .*",
                        lines[1])  # fmt: skip
    assert lines[2].startswith("jeffery_orbit: 100% t = 140 s, strain 140, elapsed")


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("soon", "SMCSIM_PROGRESS_INTERVAL = 'soon': not a number (expected a wall time >= 0 s)"),
        ("-1", "SMCSIM_PROGRESS_INTERVAL = -1.0 s: negative (expected >= 0 s)"),
    ],
)
def test_a_bad_interval_is_a_one_line_error_before_computing(tmp_path, monkeypatch, value,
                                                             message):  # fmt: skip
    monkeypatch.setenv("SMCSIM_PROGRESS_INTERVAL", value)
    out = tmp_path / "r"
    result = runner.invoke(app, ["run", "linear_compression", "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert result.output.strip() == f"error: {message}"
    assert not out.exists()
