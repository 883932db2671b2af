"""Benchmark of a whole 3D run with fibers against the same run of the paste alone, side by
side in one run: the built-in ``linear_compression_3d_fibers`` (25 % fibers, rp = 72.9,
Jeffery + IBOF, kD = 5) and the same case without ``[fibers]``.

What it measures
----------------
For each fiber fraction of ``--fractions`` (default 0.25) and for the paste: wall time,
steps, Krylov iterations (total, median and maximum per step), Picard iterations and the
share of the time in the assembly, the preconditioner setup and GMRES (wrappers around the
solver's calls, as bench/flow.py), plus the final force and mean A_xx. The ratio column is
the fiber run's wall time and Krylov iterations over the paste's (the issue's goal: at most
2 on the benchmark grid). ``--grid case`` (default) runs the case's own grid
(2 x 50 x 0.5 mm, one cell across the width), ``--grid bench`` the benchmark grid of
bench/flow.py (1.25 x 1.25 x 0.25 mm, 40 cells across the width, to a 1 mm gap: tens of
minutes a run on 2 cores). ``--velocity`` and ``--schur`` force a preconditioner for the
fiber runs (default: the solver's choice for a system with fibers).

Run from the repository root: ``python bench/flow_fibers.py [--grid case|bench]
[--fractions 0.01,0.25]``. Prints a table and writes ``<out>/flow_fibers.json``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as bench/flow.py: see the note there

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import smcsim.flow.momentum as flow_momentum
from _common import cores_available, cpu_model, load_average, render
from smcsim.io.schema import CavityFlowCase, load_case
from smcsim.simulation.flow import run_flow_case

RESULTS_DIR = Path(__file__).resolve().parent / "results"
GRIDS = {
    "case": {"spacing": None, "final_gap": None},
    "bench": {"spacing": (1.25e-3, 1.25e-3, 0.25e-3), "final_gap": 1.0e-3},
}
GOAL_RATIO = 2.0


class Timers:
    """Wall time of the assembly, the preconditioner setup and GMRES within the momentum
    solves (wrappers around the solver's calls, removed on exit)."""

    def __init__(self) -> None:
        self.assemble = 0.0
        self.linear = 0.0
        self.setup = 0.0
        self.gmres = 0.0

    def __enter__(self) -> Timers:
        self._assemble, self._solve = flow_momentum.assemble, flow_momentum.solve

        def assemble(*args, **kwargs):
            start = time.perf_counter()
            try:
                return self._assemble(*args, **kwargs)
            finally:
                self.assemble += time.perf_counter() - start

        def solve(*args, **kwargs):
            start = time.perf_counter()
            try:
                result = self._solve(*args, **kwargs)
            finally:
                self.linear += time.perf_counter() - start
            report = result[2]
            self.setup += getattr(report, "setup_s", 0.0) or 0.0
            self.gmres += getattr(report, "solve_s", 0.0) or 0.0
            return result

        flow_momentum.assemble, flow_momentum.solve = assemble, solve
        return self

    def __exit__(self, *exc) -> None:
        flow_momentum.assemble, flow_momentum.solve = self._assemble, self._solve


def case_for(grid: str, fraction: float | None) -> CavityFlowCase:
    """``linear_compression_3d_fibers`` on ``grid`` with ``fraction`` fibers (None: the
    paste alone, no ``[fibers]``); the mold lengthened to hold the front at the final gap."""
    data = load_case("linear_compression_3d_fibers").model_dump()
    settings = GRIDS[grid]
    if settings["spacing"] is not None:
        data["grid"]["spacing"] = list(settings["spacing"])
        data["run"]["final_gap"] = settings["final_gap"]
        front = 0.05 * data["mold"]["gap"] / settings["final_gap"]
        data["mold"]["length"] = math.ceil(1.2 * front / 0.05 - 1e-9) * 0.05
        data["output"]["interval"] = 1.0
    if fraction is None:
        data.pop("fibers")
        data.pop("orientation")
        data["name"] = "paste"
    else:
        data["fibers"]["volume_fraction"] = fraction
    return CavityFlowCase.model_validate(data)


def bench_run(case: CavityFlowCase, preconditioner: dict) -> dict:
    """One run of ``case`` into a temporary folder, with its timings."""
    load = load_average()
    original = flow_momentum.solve
    if preconditioner:

        def forced(*args, **kwargs):
            if kwargs.get("method", "krylov") == "krylov":
                kwargs = {**kwargs, **preconditioner}
            return original(*args, **kwargs)

        flow_momentum.solve = forced
    try:
        with tempfile.TemporaryDirectory(prefix="smcsim-bench-fibers-") as tmp, Timers() as t:
            start = time.perf_counter()
            run = run_flow_case(case, Path(tmp) / "run")
            wall = time.perf_counter() - start
    finally:
        flow_momentum.solve = original
    krylov = run.column("krylov_iterations")
    A_xx = run.column("mean_A_xx") if "mean_A_xx" in run.columns else None
    return {
        "name": case.name,
        "fiber_fraction": None if case.fibers is None else case.fibers.volume_fraction,
        "grid_spacing_m": list(case.grid.spacing),
        "load_average_1min_start": load,
        "wall_time_s": wall,
        "steps": len(krylov),
        "krylov_iterations": int(np.sum(krylov)),
        "krylov_per_step_median": float(statistics.median(krylov)),
        "krylov_per_step_max": int(np.max(krylov)),
        "picard_iterations": int(np.sum(run.column("picard_iterations"))),
        "assemble_s": t.assemble,
        "linear_solve_s": t.linear,
        "setup_s": t.setup,
        "gmres_s": t.gmres,
        "final_force_N": float(run.column("force_N")[-1]),
        "final_mean_A_xx": None if A_xx is None else float(A_xx[-1]),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", choices=tuple(GRIDS), default="case")
    parser.add_argument("--fractions", default="0.25", help="comma-separated fiber fractions")
    parser.add_argument("--velocity", help="velocity preconditioner of the fiber runs")
    parser.add_argument("--schur", help="Schur approximation of the fiber runs")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    forced = {k: v for k, v in (("velocity", args.velocity), ("schur", args.schur)) if v}
    paste = bench_run(case_for(args.grid, None), {})
    runs = [paste]
    for fraction in (float(f) for f in args.fractions.split(",")):
        runs.append(bench_run(case_for(args.grid, fraction), forced))
    rows = []
    for run in runs:
        rows.append([
            run["name"] if run["fiber_fraction"] is None else f"{run['fiber_fraction']:g} fibers",
            f"{run['wall_time_s']:.1f}", str(run["steps"]), str(run["krylov_iterations"]),
            f"{run['krylov_per_step_median']:g} / {run['krylov_per_step_max']}",
            f"{run['assemble_s']:.1f} / {run['setup_s']:.1f} / {run['gmres_s']:.1f}",
            f"{run['wall_time_s'] / paste['wall_time_s']:.2f}",
            f"{run['krylov_iterations'] / paste['krylov_iterations']:.2f}",
            f"{run['final_force_N']:.4g}",
        ])  # fmt: skip
    render(
        f"linear_compression_3d_fibers, grid {args.grid}, preconditioner "
        f"{forced or 'default'} (load {paste['load_average_1min_start']})",
        ["run", "wall s", "steps", "Krylov", "per step med / max", "assemble / setup / GMRES s",
         "time ratio", "Krylov ratio", "final force N"],
        rows,
    )  # fmt: skip
    result = {
        "grid": args.grid,
        "preconditioner": forced or "default",
        "goal_ratio": GOAL_RATIO,
        "runs": runs,
        "machine": {"cpu_count": os.cpu_count(), "cpus_available": cores_available(),
                    "cpu_model": cpu_model(), "python": sys.version.split()[0]},
    }  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "flow_fibers.json").write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
