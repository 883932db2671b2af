"""Benchmark of the 3D creeping-flow solver (smcsim.flow): one momentum solve and a whole
``linear_compression_3d`` run at the thesis's element size, against references in the
same run.

What it measures
----------------
(a) ``--case solve``: one momentum solve on a hand-built channel (``Layout.build``, as in
    tests/test_flow.py): 1.25 x 1.25 x 0.25 mm cells, 20 cells across a 5 mm gap, a block of fluid
    (120 x 80 x 20 = 192 000 filled cells) at the closed end with 8 air columns ahead of its free
    front, Newtonian 1e5 Pa s, upper mold closing at 1.667 mm/s, free-slip side walls and Navier
    mold walls (3e6 N s/m^3) or no-slip mold walls. Timed: ``assemble``, the preconditioner setup
    and the GMRES solve of ``smcsim.flow.krylov.solve`` for ``schur="columns"`` (smcsim's default)
    and the reference ``schur="full"`` (the prototype's AMG on B Cz^-1 B^T), at rtol 1e-8 (the case
    default) and 1e-6. Both use smcsim's default velocity preconditioner (``velocity="columns"``:
    column tridiagonal solves + a 2D coarse problem of one profile per column; ``velocity="amg"``,
    the earlier AMG V-cycles, took 49 against 38 iterations here with Navier walls). One
    preconditioner per repeat serves both tolerances (its setup is reported once; "total" = assemble
    + setup + solve + other). A small size is also solved with ``method="direct"`` (sparse LU, the
    second reference), and every Krylov solution is compared with it: relative max difference of the
    velocities and pressures and of the mold force. The small channel is long and thin (150 x 20 x
    10 = 30 000 filled cells, 10 cells across a 2.5 mm gap): SuperLU's fill-in grows with the
    cross-section, and 60 x 25 x 20 took 513 s for one LU here (150 x 20 x 10: about 1 minute, 1.9e8
    nonzeros in L + U). At the large size the reference for these columns is the ``schur="full"``
    solution at rtol 1e-8. "other" is the rest of the ``solve`` call (saddle-point matrix, scaling,
    final residual), which ``SolveReport`` does not time. Goal: one momentum solve (assemble + the
    whole ``solve`` call, rtol 1e-8, columns) with ~2e5 filled cells under 5 s.

(b) ``--case full``: the built-in ``linear_compression_3d`` (frictionless channel 50 mm
    wide, a 50 x 50 x 5 mm stack, 1.667 mm/s) with ``model_copy(update=...)``: grid
    1.25 x 1.25 x 0.25 mm (40 cells across the width), closed to a 1 mm gap, the mold
    lengthened to hold the front (X = X0 h0 / h = 250 mm: 0.3 m), output every 1 s (so
    writing fields does not dominate), run by ``run_flow_case`` into a temporary folder.
    Reported: grid cells, filled cells, steps, Krylov iterations, wall time (with the
    share spent in assemble, preconditioner setup and GMRES, from wrappers around the
    solver's calls) and the force error against eq. 4.49 without inertia and friction,
    F = B 4 eta hdot X / h with X = X0 h0 / h: max and median |relative error| over the
    run and at h = 5, 3, 2, 1.5, 1 mm (the step nearest each gap). Goal: under 10 minutes
    on 2 cores. A run past ``--max-wall`` seconds is stopped (an exception from the
    progress callback) and the gap reached and the projected total (steps scale with the
    front travel, i.e. with 1/h - 1/h0) are reported.

How to read it
--------------
Wall times (``time.perf_counter``), medians over ``--repeats`` (3) repeats after an
untimed warm-up solve; the references are slow (``schur="full"``: a minute a repeat at the
large size; the LU: a minute), so they get ``--ref-repeats`` (1) and
``--direct-repeats`` (1) repeats; the "reps" column says how many.
The machine is shared: the 1-minute load average before and after each part is printed,
trust runs that start near 0. BLAS runs single-threaded (OPENBLAS_NUM_THREADS=1 unless set
by the caller, see the comment at the imports; the value is printed and stored).

Run from the repository root: ``python bench/flow.py`` (both parts), ``--case solve`` or
``--case full`` for one, ``--quick`` for a smoke run (seconds: small channels, 1 repeat;
the case at 2.5 x 2.5 x 0.5 mm cells to a 1.5 mm gap). Prints tables and writes
``<out>/flow.json``.
"""

from __future__ import annotations

import os

# OpenBLAS worker threads spin after each call and, on a 2-core machine that other
# processes share, a descheduled worker stalls every dense call: measured here (load
# average 4), a 1000-cell solve took 0.4 - 1.6 s with 2 BLAS threads against 0.035 s with
# 1 (pyamg's coarse-grid pinv on the first V-cycle, the GMRES Gram-Schmidt products), the
# 192 000-cell no-slip preconditioner setup 10.6 s against 1.9 s. So the benchmark runs
# BLAS single-threaded unless the caller set the variable (as bench/orientation.py does).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import datetime
import importlib.metadata
import json
import math
import platform
import statistics
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

import smcsim
import smcsim.flow.momentum as flow_momentum
from _common import cores_available, cpu_model, load_average, render, timed
from smcsim.flow.krylov import solve
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import assemble
from smcsim.io.schema import CavityFlowCase, load_case
from smcsim.simulation.flow import FlowRunError, run_flow_case

RESULTS_DIR = Path(__file__).resolve().parent / "results"

# Goals from the issue.
GOAL_RUN_SECONDS = 600.0
GOAL_SOLVE_SECONDS = 5.0
GOAL_SOLVE_CELLS = 192_000

# (a) the channel of the single momentum solve
SPACING = (1.25e-3, 1.25e-3, 0.25e-3)
AIR_COLUMNS = 8
VISCOSITY = 1.0e5
WALL_SPEED = 1.667e-3
WALLS = {"navier 3e6": 3.0e6, "no-slip": math.inf}
SCHURS = ("columns", "full")
RTOLS = (1e-8, 1e-6)
SIZES = {
    False: {"large": (120, 80, 20), "small": (150, 20, 10)},
    True: {"large": (32, 16, 10), "small": (16, 8, 8)},
}

# (b) the case: (in-plane spacing, vertical spacing, final gap)
CASE_GRIDS = {False: (1.25e-3, 0.25e-3, 1.0e-3), True: (2.5e-3, 0.5e-3, 1.5e-3)}
REPORT_GAPS = (5e-3, 3e-3, 2e-3, 1.5e-3, 1e-3)
LENGTH_MARGIN = 1.2
"""Mold length: the front position at the final gap times this, rounded up to 50 mm."""


# --------------------------------------------------------------------------------------
# Helpers


def median(values: list[float]) -> float:
    return float(statistics.median(values))


def relative_max_difference(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.abs(b).max())
    return float(np.abs(a - b).max() / scale) if scale > 0 else float(np.abs(a - b).max())


def log(message: str) -> None:
    """Progress line on stderr (the tables go to stdout)."""
    print(f"  [{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------
# (a) one momentum solve


def channel_layout(fluid_shape: tuple[int, int, int]) -> Layout:
    """Fluid block ``fluid_shape`` at x = 0 of a channel with AIR_COLUMNS air columns
    ahead of the front; the gap is nz * dz."""
    nx_fluid, ny, nz = fluid_shape
    nx = nx_fluid + AIR_COLUMNS
    dz = SPACING[2]
    fluid = np.zeros((nx, ny, nz), dtype=bool)
    fluid[:nx_fluid] = True
    return Layout.build(
        SPACING, np.arange(nz + 1) * dz, np.zeros((nx, ny)), np.full((nx, ny), nz * dz), fluid
    )  # fmt: skip


def build_system(layout: Layout, slip: float):
    return assemble(
        layout, np.full(layout.shape, VISCOSITY), wall_speed=WALL_SPEED, slip_top=slip,
        slip_bottom=slip,
    )  # fmt: skip


def compare(u, p, force, reference: dict | None) -> dict:
    if reference is None:
        return {"du": None, "dp": None, "dforce": None}
    return {
        "du": relative_max_difference(u, reference["u"]),
        "dp": relative_max_difference(p, reference["p"]),
        "dforce": abs(force / reference["force"] - 1.0),
    }


def bench_krylov(system, schur: str, repeats: int) -> tuple[dict, dict]:
    """``repeats`` times: a new preconditioner and the solve at RTOLS[0], then the solve
    at each further rtol with that preconditioner. Returns (row data, last solutions)."""
    setups: list[float] = []
    per_rtol = {
        rtol: {"solve_s": [], "other_s": [], "iterations": [], "residual": []} for rtol in RTOLS
    }
    solutions = {}
    for repeat in range(repeats):
        preconditioner = None
        for rtol in RTOLS:
            call, (u, p, report, preconditioner) = timed(
                partial(solve, system, rtol=rtol, schur=schur, preconditioner=preconditioner)
            )
            if not report.reused:
                setups.append(report.setup_s)
            entry = per_rtol[rtol]
            entry["solve_s"].append(report.solve_s)
            entry["other_s"].append(call - report.setup_s - report.solve_s)
            entry["iterations"].append(report.iterations)
            entry["residual"].append(report.residual)
            solutions[rtol] = {"u": u, "p": p, "force": system.upper_mold_force(u, p)}
            log(
                f"schur={schur} rtol={rtol:g} repeat {repeat + 1}/{repeats}: "
                f"{report.iterations} iterations, setup {report.setup_s:.2f} s, solve "
                f"{report.solve_s:.2f} s, call {call:.2f} s"
            )
    data = {"repeats": repeats, "setup_s": setups, "setup_median_s": median(setups), "rtol": {}}
    for rtol, entry in per_rtol.items():
        data["rtol"][f"{rtol:g}"] = {
            "solve_s": entry["solve_s"],
            "solve_median_s": median(entry["solve_s"]),
            "other_s": entry["other_s"],
            "other_median_s": median(entry["other_s"]),
            "iterations": entry["iterations"][-1],
            "residual": entry["residual"][-1],
            "force_N": solutions[rtol]["force"],
        }
    return data, solutions


def bench_direct(system, repeats: int) -> tuple[dict, dict]:
    times, solution = [], None
    for repeat in range(repeats):
        call, (u, p, report, _) = timed(partial(solve, system, method="direct"))
        times.append(call)
        solution = {"u": u, "p": p, "force": system.upper_mold_force(u, p)}
        log(f"direct repeat {repeat + 1}/{repeats}: {call:.2f} s")
    return {
        "repeats": repeats,
        "solve_s": times,
        "solve_median_s": median(times),
        "residual": report.residual,
        "force_N": solution["force"],
    }, solution


def bench_solve(quick: bool, repeats: int, ref_repeats: int, direct_repeats: int) -> dict:
    load_start = load_average()
    build_system(channel_layout((4, 3, 4)), 3e6)  # warm-up: imports, first calls
    solve(build_system(channel_layout((12, 4, 4)), 3e6), rtol=1e-8)
    sizes = {}
    for size, fluid_shape in SIZES[quick].items():
        layout = channel_layout(fluid_shape)
        walls = {}
        for wall, slip in WALLS.items():
            log(f"{size}: {layout.pressure_size} filled cells, {wall}")
            assemble_times, system = [], None
            for _ in range(repeats):
                elapsed, system = timed(partial(build_system, layout, slip))
                assemble_times.append(elapsed)
            entry = {
                "slip_N_s_m3": "inf" if math.isinf(slip) else slip,
                "assemble_s": assemble_times,
                "assemble_median_s": median(assemble_times),
            }
            solutions = {}
            reference = None
            if size == "small":
                entry["direct"], reference = bench_direct(system, direct_repeats)
                entry["reference"] = "direct"
            for schur in reversed(SCHURS):  # the reference first
                n = ref_repeats if schur == "full" else repeats
                entry[schur], solutions[schur] = bench_krylov(system, schur, n)
            if reference is None:
                reference = solutions["full"][RTOLS[0]]
                entry["reference"] = f"schur=full, rtol {RTOLS[0]:g}"
            for schur in SCHURS:
                for rtol in RTOLS:
                    s = solutions[schur][rtol]
                    entry[schur]["rtol"][f"{rtol:g}"].update(
                        compare(s["u"], s["p"], s["force"], reference)
                    )
            for schur in SCHURS:
                k = entry[schur]
                for r in k["rtol"].values():
                    r["total_s"] = (
                        entry["assemble_median_s"]
                        + k["setup_median_s"]
                        + r["solve_median_s"]
                        + r["other_median_s"]
                    )
            entry["one_solve_s"] = entry["columns"]["rtol"][f"{RTOLS[0]:g}"]["total_s"]
            walls[wall] = entry
        sizes[size] = {
            "fluid_shape": list(fluid_shape),
            "grid_shape": list(layout.shape),
            "filled_cells": layout.pressure_size,
            "velocity_unknowns": layout.velocity_size,
            "spacing_m": list(SPACING),
            "gap_m": fluid_shape[2] * SPACING[2],
            "walls": walls,
        }
    large = sizes["large"]
    full_size = large["filled_cells"] >= GOAL_SOLVE_CELLS
    worst = max(entry["one_solve_s"] for entry in large["walls"].values())
    return {
        "load_average_1min": {"start": load_start, "end": load_average()},
        "sizes": sizes,
        "goal": {
            "seconds": GOAL_SOLVE_SECONDS,
            "filled_cells": GOAL_SOLVE_CELLS,
            "definition": f"assemble + solve() call (setup, GMRES, other), schur=columns, "
            f"rtol {RTOLS[0]:g}, the slower of the two wall conditions",
            "evaluated": full_size,
            "seconds_measured": worst,
            "met": bool(worst < GOAL_SOLVE_SECONDS) if full_size else None,
        },
    }


# --------------------------------------------------------------------------------------
# (b) the linear compression run


class WallLimitReached(RuntimeError):
    """Raised from the progress callback to stop a run past ``--max-wall``."""


class SolverCalls:
    """Wraps ``assemble`` and ``solve`` as :mod:`smcsim.flow.momentum` sees them and sums the
    time, Krylov iterations and solves of each step (the step ends at the progress
    callback)."""

    def __init__(self) -> None:
        self.step = self._empty()
        self.grid_shape: list[int] | None = None

    @staticmethod
    def _empty() -> dict:
        return {"assemble_s": 0.0, "setup_s": 0.0, "solve_s": 0.0, "krylov": 0, "solves": 0,
                "filled_cells": 0}  # fmt: skip

    def take(self) -> dict:
        step, self.step = self.step, self._empty()
        return step

    def __enter__(self) -> SolverCalls:
        self._assemble, self._solve = flow_momentum.assemble, flow_momentum.solve

        def assemble_wrapper(layout, *args, **kwargs):
            start = time.perf_counter()
            system = self._assemble(layout, *args, **kwargs)
            self.step["assemble_s"] += time.perf_counter() - start
            self.step["filled_cells"] = layout.pressure_size
            self.grid_shape = list(layout.shape)
            return system

        def solve_wrapper(*args, **kwargs):
            result = self._solve(*args, **kwargs)
            report = result[2]
            self.step["setup_s"] += report.setup_s
            self.step["solve_s"] += report.solve_s
            self.step["krylov"] += report.iterations
            self.step["solves"] += 1
            return result

        flow_momentum.assemble, flow_momentum.solve = assemble_wrapper, solve_wrapper
        return self

    def __exit__(self, *exc) -> None:
        flow_momentum.assemble, flow_momentum.solve = self._assemble, self._solve


def compression_case(quick: bool, compressible: str = "case") -> CavityFlowCase:
    """The built-in case with the benchmark's grid, length, final gap and output interval;
    ``compressible`` "case" keeps the case's ``material.compressible``, "true"/"false"
    set it."""
    base = load_case("linear_compression_3d")
    in_plane, vertical, final_gap = CASE_GRIDS[quick]
    stack = base.charge[0]
    front = stack.size[0] * base.mold.gap / final_gap
    length = math.ceil(LENGTH_MARGIN * front / 0.05 - 1e-9) * 0.05
    material = base.material
    if compressible != "case":
        if not hasattr(material, "compressible"):
            raise ValueError("this smcsim has no material.compressible option")
        material = material.model_copy(update={"compressible": compressible == "true"})
    case = base.model_copy(
        update={
            "material": material,
            "mold": base.mold.model_copy(update={"length": length}),
            "grid": base.grid.model_copy(update={"spacing": (in_plane, in_plane, vertical)}),
            "run": base.run.model_copy(update={"final_gap": final_gap}),
            "output": base.output.model_copy(update={"interval": 1.0}),
        }
    )
    return CavityFlowCase.model_validate(case.model_dump())  # validate the updates


def analytical_force(case: CavityFlowCase, gap: np.ndarray) -> np.ndarray:
    """Eq. 4.49 without inertia, friction and fibers: F = B 4 eta hdot X / h."""
    eta = case.material.viscosity.viscosity
    (_, hdot), *rest = case.press.profile
    if rest:
        raise ValueError("the benchmark expects a constant closing speed")
    width, h0 = case.mold.width, case.mold.gap
    X = case.charge[0].size[0] * h0 / gap
    return width * 4.0 * eta * hdot * X / gap


def bench_full(quick: bool, max_wall: float, run_dir: Path | None, compressible: str) -> dict:
    load_start = load_average()
    case = compression_case(quick, compressible)
    h0, final_gap = case.mold.gap, case.run.final_gap
    steps: list[dict] = []
    start = time.perf_counter()
    calls = SolverCalls()

    def progress(info: dict) -> None:
        steps.append({"wall_s": time.perf_counter() - start, **info, **calls.take()})
        done = info["gap"] <= final_gap * (1 + 1e-9)
        if len(steps) % 50 == 1 or done:
            s = steps[-1]
            log(f"step {len(steps) - 1}: gap {info['gap'] * 1e3:.4f} mm, wall {s['wall_s']:.1f} s, "
                f"{s['filled_cells']} filled cells, {s['krylov']} Krylov iterations")  # fmt: skip
        if not done and steps[-1]["wall_s"] > max_wall:
            raise WallLimitReached

    stopped, error, summary = False, None, None
    with tempfile.TemporaryDirectory(prefix="smcsim-bench-flow-") as tmp:
        out = Path(run_dir) if run_dir is not None else Path(tmp) / "run"
        try:
            with calls:
                run = run_flow_case(case, out, progress=progress)
            summary = run.summary
        except WallLimitReached:
            stopped = True
        except FlowRunError as failure:
            error = str(failure)
        wall = time.perf_counter() - start
    if not steps:
        raise RuntimeError(f"the run made no step: {error}")
    gap = np.array([s["gap"] for s in steps])
    force = np.array([s["force"] for s in steps])
    errors = force / analytical_force(case, gap) - 1.0
    at_gaps = {}
    for h in REPORT_GAPS:
        if h < gap.min() * (1 - 1e-6) or h < final_gap * (1 - 1e-9):
            continue
        k = int(np.argmin(np.abs(gap - h)))
        at_gaps[f"{h * 1e3:g}"] = {"gap_m": float(gap[k]), "relative_error": float(errors[k])}
    krylov = [s["krylov"] for s in steps]
    first_step = steps[0]["wall_s"]
    reached = float(gap[-1])
    progress_fraction = (1 / reached - 1 / h0) / (1 / final_gap - 1 / h0)
    projected = (
        wall if not stopped else first_step + (wall - first_step) / max(progress_fraction, 1e-12)
    )
    spacing = list(case.grid.spacing)
    grid_shape = summary["grid_shape"] if summary else calls.grid_shape
    filled = [s["filled_cells"] for s in steps]
    full_size = not quick
    return {
        "case": {
            "name": case.name,
            "grid_spacing_m": spacing,
            "mold_length_m": case.mold.length,
            "initial_gap_m": h0,
            "final_gap_m": final_gap,
            "output_interval_s": case.output.interval,
            "rtol": case.run.rtol,
            "compressible": getattr(case.material, "compressible", None),
        },
        "load_average_1min": {"start": load_start, "end": load_average()},
        "grid_shape": grid_shape,
        "grid_cells": int(np.prod(grid_shape)),
        "filled_cells": {"min": min(filled), "median": median(filled), "max": max(filled)},
        "steps": summary["steps"] if summary else len(steps) - 1,
        "solves": len(steps),
        "krylov_iterations": int(sum(krylov)),
        "krylov_per_step": {"median": median(krylov), "max": max(krylov)},
        "picard_solves": int(sum(s["solves"] for s in steps)),
        "summary_krylov_iterations": summary["krylov_iterations"] if summary else None,
        "wall_time_s": wall,
        "run_wall_time_s": summary["wall_time_s"] if summary else None,
        "first_step_wall_s": first_step,
        "assemble_s": float(sum(s["assemble_s"] for s in steps)),
        "setup_s": float(sum(s["setup_s"] for s in steps)),
        "gmres_s": float(sum(s["solve_s"] for s in steps)),
        "stopped_at_max_wall": stopped,
        "max_wall_s": max_wall,
        "error": error,
        "gap_reached_m": reached,
        "projected_wall_time_s": projected,
        "force_error": {
            "reference": "eq. 4.49 without inertia: F = B 4 eta hdot X / h, X = X0 h0 / h",
            "max_abs": float(np.abs(errors).max()),
            "median_abs": float(np.median(np.abs(errors))),
            "at_gap_mm": at_gaps,
        },
        "goal": {
            "seconds": GOAL_RUN_SECONDS,
            "evaluated": full_size,
            "met": bool(projected < GOAL_RUN_SECONDS and error is None) if full_size else None,
        },
    }


# --------------------------------------------------------------------------------------
# Output


def machine_facts() -> dict:
    return {
        "cpu_count": os.cpu_count(),
        "cpus_available": cores_available(),
        "cpu_model": cpu_model(),
        "blas_threads_env": {
            key: os.environ.get(key) for key in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
        },
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": {
            "smcsim": smcsim.__version__,
            "numpy": np.__version__,
            "scipy": importlib.metadata.version("scipy"),
            "pyamg": importlib.metadata.version("pyamg"),
        },
    }


def fmt(value: float | None, spec: str = ".2e") -> str:
    return "-" if value is None else format(value, spec)


def goal_text(met: bool | None) -> str:
    return "n/a (not the full-size run)" if met is None else ("MET" if met else "NOT MET")


def load_text(load: dict) -> str:
    start, end = load["start"], load["end"]
    if start is None:
        return "load average unknown"
    busy = " -- other processes were running, timings may be disturbed" if start > 0.5 else ""
    return f"1-min load average {start:.2f} before, {end:.2f} after{busy}"


def report_solve(part: dict) -> None:
    header = ["size", "walls", "schur", "rtol", "reps", "assemble s", "setup s", "solve s",
              "other s", "total s", "iters", "residual", "du", "dp", "dF"]  # fmt: skip
    for size, data in part["sizes"].items():
        rows = []
        for wall, entry in data["walls"].items():
            assemble_s = entry["assemble_median_s"]
            if "direct" in entry:
                d = entry["direct"]
                rows.append([
                    size, wall, "direct LU", "-", str(d["repeats"]),
                    f"{assemble_s:.3f}", "-", f"{d['solve_median_s']:.3f}", "(incl.)",
                    f"{assemble_s + d['solve_median_s']:.3f}", "-", fmt(d["residual"]),
                    "ref", "ref", "ref",
                ])  # fmt: skip
            for schur in SCHURS:
                k = entry[schur]
                for rtol, r in k["rtol"].items():
                    first = rtol == f"{RTOLS[0]:g}"
                    setup = k["setup_median_s"]
                    rows.append([
                        size, wall, schur, rtol, str(k["repeats"]),
                        f"{assemble_s:.3f}", f"{setup:.3f}" if first else "(reused)",
                        f"{r['solve_median_s']:.3f}", f"{r['other_median_s']:.3f}",
                        f"{r['total_s']:.3f}", str(r["iterations"]),
                        fmt(r["residual"]), fmt(r["du"]), fmt(r["dp"]), fmt(r["dforce"]),
                    ])  # fmt: skip
        render(
            f"(a) one momentum solve, {size}: fluid {' x '.join(map(str, data['fluid_shape']))} "
            f"= {data['filled_cells']} filled cells, grid "
            f"{' x '.join(map(str, data['grid_shape']))}, {data['velocity_unknowns']} velocity "
            f"unknowns; GMRES with schur=columns (smcsim) or full (reference), or the direct "
            f"LU; medians; du, dp, dF: relative max difference to "
            f"{next(iter(data['walls'].values()))['reference']}",
            header,
            rows,
            width=180,
        )
    goal = part["goal"]
    print(
        f"{load_text(part['load_average_1min'])}\n"
        f"goal one solve ({goal['definition']}) with ~{goal['filled_cells']:.0e} filled cells "
        f"< {goal['seconds']:g} s: {goal['seconds_measured']:.2f} s, {goal_text(goal['met'])}"
    )


def report_full(part: dict) -> None:
    c = part["case"]
    f = part["force_error"]
    shape = part["grid_shape"]
    per_step = part.get("krylov_per_step", part.get("krylov_per_solve"))  # older files
    wall = part["wall_time_s"]
    rows = [
        ["grid", f"{' x '.join(map(str, shape))} = {part['grid_cells']} cells, spacing "
         f"{' x '.join(f'{s * 1e3:g}' for s in c['grid_spacing_m'])} mm, mold length "
         f"{c['mold_length_m'] * 1e3:g} mm"],
        ["filled cells (min / median / max)", " / ".join(
            f"{part['filled_cells'][k]:.0f}" for k in ("min", "median", "max"))],
        ["steps (history rows; linear solves)",
         f"{part['steps']} ({part['solves']}; {part['picard_solves']})"],
        ["Krylov iterations (total; median / max per step)",
         f"{part['krylov_iterations']} ({per_step['median']:.0f} / {per_step['max']})"],
        ["wall time", f"{wall:.1f} s"],
        ["  of which assemble / precond. setup / GMRES",
         f"{part['assemble_s']:.1f} / {part['setup_s']:.1f} / {part['gmres_s']:.1f} s "
         f"({100 * (part['assemble_s'] + part['setup_s'] + part['gmres_s']) / wall:.0f} %)"],
        ["gap reached", f"{part['gap_reached_m'] * 1e3:.4g} mm of {c['final_gap_m'] * 1e3:g} mm"
         + (f" (STOPPED after --max-wall {part['max_wall_s']:g} s)"
            if part["stopped_at_max_wall"] else "")],
        ["projected wall time to the final gap", f"{part['projected_wall_time_s']:.1f} s"
         + (" (projected: steps ~ 1/h - 1/h0)" if part["stopped_at_max_wall"] else "")],
        ["|force error| vs eq. 4.49, max / median", f"{f['max_abs']:.2e} / {f['median_abs']:.2e}"],
        *[[f"force error at h = {h} mm", f"{g['relative_error']:+.2e} (step at "
           f"{g['gap_m'] * 1e3:.4g} mm)"] for h, g in f["at_gap_mm"].items()],
        [f"goal < {part['goal']['seconds']:g} s", goal_text(part["goal"]["met"])],
    ]  # fmt: skip
    if part["error"]:
        rows.append(["solver error", part["error"]])
    render(
        f"(b) {c['name']} to {c['final_gap_m'] * 1e3:g} mm gap, run_flow_case, "
        f"rtol {c['rtol']:g}, output every {c['output_interval_s']:g} s, compressible "
        f"{c['compressible']}",
        ["quantity", "value"],
        rows,
        width=180,
    )
    print(load_text(part["load_average_1min"]))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--case", choices=("solve", "full"), help="one part (default: both)")
    parser.add_argument("--quick", action="store_true", help="smoke run (seconds)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="output folder")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (a)")
    parser.add_argument(
        "--ref-repeats", type=int, default=1, help="repeats of the reference schur=full (a)"
    )
    parser.add_argument("--direct-repeats", type=int, default=1, help="repeats of the LU (a)")
    parser.add_argument(
        "--max-wall", type=float, default=900.0, help="stop the run (b) after this many s"
    )
    parser.add_argument("--run-dir", type=Path, help="keep the results folder of (b) here")
    parser.add_argument("--show", type=Path, help="print the tables of a flow.json, run nothing")
    parser.add_argument(
        "--compressible",
        choices=("case", "true", "false"),
        default="case",
        help="material.compressible of (b): as in the built-in case (default) or set",
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.repeats = args.ref_repeats = args.direct_repeats = 1
    for key in ("repeats", "ref_repeats", "direct_repeats"):
        if getattr(args, key) < 1:
            parser.error(f"--{key.replace('_', '-')} must be >= 1")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    if args.show is not None:
        results = json.loads(args.show.read_text())
        print(f"{args.show}: {results['date']}, machine {results['machine']}")
        if "solve" in results:
            report_solve(results["solve"])
        if "full" in results:
            report_full(results["full"])
        return results
    results = {
        "benchmark": "smcsim 3D creeping flow (one momentum solve; linear_compression_3d)",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "quick": args.quick,
        "timer": "time.perf_counter, wall time; medians over repeats",
        "machine": machine_facts(),
    }
    m = results["machine"]
    print(
        f"smcsim flow benchmark, {results['date']}: {m['cpus_available']} CPUs available "
        f"({m['cpu_count']} total, {m['cpu_model']}), numpy {m['versions']['numpy']}, scipy "
        f"{m['versions']['scipy']}, pyamg {m['versions']['pyamg']}, OPENBLAS_NUM_THREADS="
        f"{m['blas_threads_env']['OPENBLAS_NUM_THREADS']}"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "flow.json"
    if args.case in (None, "solve"):
        results["solve"] = bench_solve(
            args.quick, args.repeats, args.ref_repeats, args.direct_repeats
        )
        report_solve(results["solve"])
        path.write_text(json.dumps(results, indent=2) + "\n")  # keep (a) if (b) fails
    if args.case in (None, "full"):
        results["full"] = bench_full(args.quick, args.max_wall, args.run_dir, args.compressible)
        report_full(results["full"])
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {path}")
    return results


if __name__ == "__main__":
    main()
