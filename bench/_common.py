"""Helpers shared by the benchmark scripts: timing, load average, table output."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["cores_available", "cpu_model", "load_average", "render", "timed"]


def timed(function: Callable[[], object]) -> tuple[float, object]:
    """Wall time in s of one call of ``function`` and its result."""
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def load_average() -> float | None:
    """1-minute load average (other processes compete with the kernels)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def render(title: str, header: list[str], rows: list[list[str]], width: int = 120) -> None:
    """Print a table with rich when it is installed, else as aligned plain text;
    ``width`` columns when the output is not a terminal."""
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
        print(f"\n{title}")
        for r in [header, ["-" * w for w in widths], *rows]:
            print("  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)))
        return
    table = Table(title=title, title_justify="left")
    for name in header:
        table.add_column(name, overflow="fold")
    for r in rows:
        table.add_row(*r)
    console = Console(width=None if os.isatty(1) else width)
    console.print()
    console.print(table)


def cores_available() -> int | None:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count()


def cpu_model() -> str | None:
    """The CPU's model name (from /proc/cpuinfo on Linux)."""
    model = platform.processor() or None
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return model
