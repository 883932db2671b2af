"""Digests of every built-in case's results, to show that a refactoring changes no result.

Usage (from the repository root, with the project's virtual environment)::

    .venv/bin/python tests/case_digests.py store     # run every built-in case, write the digests
    .venv/bin/python tests/case_digests.py compare   # run them again and compare
    .venv/bin/python tests/case_digests.py compare --cases square_stack,press_rheometer_50

Each case runs through the command line (``smcsim <command> CASE --out DIR``) into a
temporary folder. The digest of a case holds, for every numeric column of each
``history*.csv`` (sweeps: every ``run_<k>/``), the row count and the first, last,
minimum, maximum, mean and root-mean-square value, and every number of ``summary.json``
except wall times and versions. ``compare`` reports each number that moved by more than
``--rtol`` (relative to the column's scale; summary numbers also allow an absolute
:data:`ROUNDING`), so a change is listed with its size. The
stored file is ``tests/data/case_digests.json``; an intended change of results is stored
again after the change and listed in the README with its reason.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STORE = ROOT / "tests" / "data" / "case_digests.json"
COMMANDS = {  # solver of the case -> smcsim command that runs it
    "orientation": "orientation",
    "rheometer": "rheometer",
    "flow": "run",
    "bundles": "bundles",
    "patch": "patch",
}
IGNORED = {"wall_time_s", "smcsim_version", "setup_s", "solve_s", "bundles_s"}
ROUNDING = 1e-14
"""Absolute difference of a summary number that is rounding (a mass change of 0 against
2.2e-16 between a cold and a warm numba cache), on top of ``--rtol``."""


def column_digest(values: list[float]) -> dict[str, float]:
    """Count, first, last, min, max, mean and rms of one column (NaN-free values)."""
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return {"count": len(values)}
    n = len(finite)
    return {
        "count": len(values),
        "first": finite[0],
        "last": finite[-1],
        "min": min(finite),
        "max": max(finite),
        "mean": sum(finite) / n,
        "rms": math.sqrt(sum(v * v for v in finite) / n),
    }


def history_digest(path: Path) -> dict[str, dict[str, float]]:
    """Digest of every numeric column of a CSV file, by column name."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    digest = {}
    for j, name in enumerate(header):
        try:
            values = [float(row[j]) for row in body]
        except ValueError:
            continue
        digest[name] = column_digest(values)
    return digest


def summary_numbers(data, prefix: str = "") -> dict[str, float]:
    """Every number (not bool) of a JSON document, by dotted path, without wall times."""
    numbers: dict[str, float] = {}
    items = data.items() if isinstance(data, dict) else enumerate(data)
    for key, value in items:
        name = f"{prefix}{key}"
        if str(key) in IGNORED or key == "case":
            continue
        if isinstance(value, (dict, list)):
            numbers.update(summary_numbers(value, name + "."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            numbers[name] = float(value)
    return numbers


def results_digest(folder: Path) -> dict:
    """Digest of one results folder: its histories and summaries, by relative path."""
    digest = {}
    for path in sorted(folder.rglob("history*.csv")):
        digest[str(path.relative_to(folder))] = history_digest(path)
    for path in sorted(folder.rglob("summary.json")):
        digest[str(path.relative_to(folder))] = summary_numbers(json.loads(path.read_text()))
    return digest


def builtin_cases() -> dict[str, str]:
    """Built-in case name -> its solver."""
    from smcsim.io.schema import builtin_case_names, load_case

    return {name: load_case(name).solver for name in builtin_case_names()}


def run_case(name: str, solver: str, out: Path) -> float:
    """Run one built-in case through the command line into ``out``; wall time in s."""
    start = time.perf_counter()
    command = [sys.executable, "-c", "from smcsim.cli import main; main()",
               COMMANDS[solver], name, "--out", str(out)]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{name} failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    return time.perf_counter() - start


def differences(old, new, rtol: float, path: str = "") -> list[str]:
    """Lines naming every number of ``new`` that differs from ``old`` by more than
    ``rtol`` relative to the larger magnitude of the pair's column (or of the pair)."""
    lines = []
    if isinstance(old, dict) and isinstance(new, dict):
        scale = None
        if {"min", "max"} <= set(old):
            scale = max(abs(old["min"]), abs(old["max"]), abs(new.get("min", 0.0)),
                        abs(new.get("max", 0.0)))  # fmt: skip
        for key in sorted(set(old) | set(new)):
            name = f"{path}{key}"
            if key not in new or key not in old:
                lines.append(f"{name}: {'removed' if key not in new else 'added'}")
            elif scale is not None and not isinstance(old[key], dict):
                a, b = old[key], new[key]
                if abs(a - b) > rtol * max(scale, 1e-300):
                    lines.append(f"{name}: {a:.10g} -> {b:.10g}")
            else:
                lines.extend(differences(old[key], new[key], rtol, name + "."))
        return lines
    a, b = float(old), float(new)
    if abs(a - b) > rtol * max(abs(a), abs(b)) + ROUNDING:
        lines.append(f"{path[:-1]}: {a:.10g} -> {b:.10g}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=("store", "compare"))
    parser.add_argument("--cases", default="", help="comma-separated names (default: all)")
    parser.add_argument("--rtol", type=float, default=1e-9)
    parser.add_argument("--store", type=Path, default=STORE)
    args = parser.parse_args(argv)
    cases = builtin_cases()
    if args.cases:
        chosen = args.cases.split(",")
        unknown = sorted(set(chosen) - set(cases))
        if unknown:
            parser.error(f"--cases: unknown built-in cases {unknown} (known: {sorted(cases)})")
        cases = {name: cases[name] for name in chosen}
    stored = json.loads(args.store.read_text()) if args.store.exists() else {}
    failures = 0
    with tempfile.TemporaryDirectory(prefix="smcsim-digests-") as tmp:
        for name, solver in cases.items():
            out = Path(tmp) / name
            seconds = run_case(name, solver, out)
            digest = results_digest(out)
            if args.action == "store":
                stored[name] = digest
                print(f"{name}: stored ({seconds:.1f} s)")
                continue
            if name not in stored:
                print(f"{name}: no stored digest")
                failures += 1
                continue
            lines = differences(stored[name], digest, args.rtol)
            print(f"{name}: {'same' if not lines else 'CHANGED'} ({seconds:.1f} s)")
            for line in lines:
                print(f"    {line}")
            failures += bool(lines)
    if args.action == "store":
        args.store.parent.mkdir(parents=True, exist_ok=True)
        args.store.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
