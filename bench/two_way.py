"""Benchmark of the implicit two-way coupled momentum solve (smcsim.coupling.two_way):
GMRES iterations and time of ``(A + S^T C S) u + B^T p = f - S^T F(0)`` with the bundles'
operator applied matrix-free, preconditioned two ways side by side on the same systems:

- ``paste``: the paste's own preconditioner (the column method; the bundles unseen);
- ``macro V``: the preconditioner of the paste plus the macroscopic fiber viscosity V(A)
  of the bundles mapped to the cells (:func:`smcsim.coupling.two_way.macroscopic_viscosity`),
  with the fiber flow's coupled AMG and BFBT;
- ``macro V columns``: the same system with the column method and its Schur part.

The direct solve (the bundle operator assembled column by column) is the reference each
Krylov solution is compared with.

Plus the lagged coupling (the bundle force of the previous iterate, paste solves by LU):
its growth factor of the iterate changes over 6 iterations (above 1: it diverges).

A flat cavity of ``--cells`` x ``--cells`` x 6 cells (1 x 1 x 0.5 mm), SMC in all but the
three outer columns on each side (a free front), closing at
1 mm/s, hydrodynamic friction 3e6 N s/m^3, 1e5 Pa s; planar isotropic bundles of 10 mm,
10 elements, the thesis's cross-section 1.768e-7 m^2 (0.47 mm equivalent diameter), E = 72 GPa,
dt = 0.01 s, at fiber volume fractions 1 %, 10 % and 25 %. Times are medians of
``--repeats`` solves (preconditioner setup included). Prints a table and writes
``<out>/two_way.json``. Run from the repository root: ``python bench/two_way.py``
(``--quick``: 16 cells, 1 repeat).
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import statistics
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import cores_available, load_average, render, timed
from smcsim.bundles.generation import BundleSpec, generate_bundles
from smcsim.coupling.two_way import (
    CellBasis,
    ChainResponse,
    TwoWayOperator,
    kernel_lengths,
    macroscopic_viscosity,
)
from smcsim.flow.krylov import FlowSolverError, solve
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import assemble
from smcsim.geometry.charges import Stack
from smcsim.geometry.grid import CartesianGrid

RESULTS_DIR = Path(__file__).resolve().parent / "results"
ETA, SPEED, SLIP, DT = 1.0e5, 1.0e-3, 3.0e6, 0.01
SPACING = (1.0e-3, 1.0e-3, 0.5e-3)
LEVELS = 6
MARGIN = 3


CANDIDATES = (
    ("paste", None, {}),
    ("macro V", "macroscopic", {}),
    ("macro V columns", "macroscopic", {"velocity": "columns", "schur": "columns"}),
)
"""Preconditioners compared: name, the system they are built from (None: the paste's;
"macroscopic": with the bundles' fiber viscosity), and the solve's choice of parts (the
default for a fiber system: coupled AMG and BFBT)."""


def problem(cells: int, fraction: float, seed: int = 1):
    """The layout, grid, paste system, bundles and their two-way operator."""
    shape = (cells, cells, LEVELS)
    grid = CartesianGrid(origin=(0.0, 0.0, 0.0), spacing=SPACING, shape=shape)
    gap = LEVELS * SPACING[2]
    z_edges = np.arange(LEVELS + 1) * SPACING[2]
    fluid = np.zeros(shape, dtype=bool)
    fluid[MARGIN:-MARGIN, MARGIN:-MARGIN] = True  # a stack with air around it (free front)
    layout = Layout.build(SPACING, z_edges, np.zeros(shape[:2]), np.full(shape[:2], gap), fluid)
    origin = (MARGIN * SPACING[0], MARGIN * SPACING[1], 0.0)
    size = ((cells - 2 * MARGIN) * SPACING[0], (cells - 2 * MARGIN) * SPACING[1], gap)
    spec = BundleSpec(length=0.01, elements=10, volume_fraction=fraction, area=1.768e-7)
    stack = Stack(origin=origin, size=size, temperature=298.15)
    bundles, _ = generate_bundles([stack], spec, seed=seed)
    system = assemble(
        layout, np.full(shape, ETA), wall_speed=SPEED, slip_top=SLIP, slip_bottom=SLIP
    )
    basis = CellBasis.build(layout, grid.origin, bundles.nodes, kernel_lengths(bundles), SPEED)
    viscosity = basis.node_viscosity(np.full(layout.pressure_size, ETA))
    chains = ChainResponse.from_bundles(bundles, bundles.nodes, viscosity, DT)
    return layout, grid, system, bundles, TwoWayOperator(basis, chains)


def preconditioning(layout, grid, system, bundles):
    """The paste system with the bundles' macroscopic fiber viscosity."""
    fiber = macroscopic_viscosity(layout, grid, bundles, bundles.nodes, np.full(layout.shape, ETA))
    return assemble(
        layout, np.full(layout.shape, ETA), wall_speed=SPEED, slip_top=SLIP, slip_bottom=SLIP,
        fiber_viscosity=fiber,
    )  # fmt: skip


def lagged_growth(system, operator, iterations: int = 6) -> float:
    """Geometric mean growth factor of max |u_k+1 - u_k| of the lagged coupling."""
    u = np.zeros(system.layout.velocity_size)
    changes = []
    for _ in range(iterations):
        _, F = operator.chains.drag_forces(
            operator.basis.sample(u), np.zeros((operator.basis.size, 3))
        )
        lagged = replace(system, f=system.f + operator.basis.spread(F))
        new, _, _, _ = solve(lagged, method="direct")
        changes.append(float(np.abs(new - u).max()))
        u = new
    return float((changes[-1] / changes[1]) ** (1.0 / (len(changes) - 2)))


def _solve_timed(coupled, operator, preconditioning, choice, repeats: int, exact):
    """Median time, iterations and error against ``exact`` of one Krylov candidate."""
    times, iterations, u = [], None, None
    for _ in range(repeats):
        try:
            seconds, (u, _p, report, _pre) = timed(
                lambda: solve(
                    coupled,
                    extra=operator,
                    preconditioning=preconditioning,
                    rtol=1e-8,
                    maxiter=3000,
                    **choice,
                )
            )
        except FlowSolverError:
            return {"converged": False, "iterations": None, "median_s": None,
                    "error_vs_direct": None}  # fmt: skip
        times.append(seconds)
        iterations = report.iterations
    return {
        "converged": True, "iterations": iterations, "median_s": statistics.median(times),
        "error_vs_direct": float(np.abs(u - exact).max() / np.abs(exact).max()),
    }  # fmt: skip


def measure(cells: int, fraction: float, repeats: int) -> dict:
    """One row: the candidates, the direct reference, the lagged growth, one product."""
    layout, grid, system, bundles, operator = problem(cells, fraction)
    coupled = replace(system, f=system.f + operator.force())
    reference = preconditioning(layout, grid, system, bundles)
    record = {
        "fraction": fraction, "cells": int(layout.fluid.sum()),
        "bundles": bundles.bundle_count, "segments": bundles.segment_count,
    }  # fmt: skip
    direct_s, (exact, _p, _r, _pre) = timed(lambda: solve(coupled, extra=operator, method="direct"))
    record["direct_s"] = direct_s
    for name, built_from, choice in CANDIDATES:
        other = None if built_from is None else reference
        record[name] = _solve_timed(coupled, operator, other, choice, repeats, exact)
    record["lagged_growth"] = lagged_growth(system, operator)
    ones = np.ones(layout.velocity_size)
    record["matvec_s"], _ = timed(lambda: operator.matvec(ones))
    return record


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    if args.quick:
        args.cells, args.repeats = 16, 1
    rows, records = [], []

    def cell(entry):
        if not entry["converged"]:
            return "no convergence", "-"
        return str(entry["iterations"]), f"{entry['median_s']:.2f}"

    for fraction in (0.01, 0.10, 0.25):
        record = measure(args.cells, fraction, args.repeats)
        records.append(record)
        row = [f"{100 * fraction:.0f} %", str(record["segments"])]
        for name, _, _ in CANDIDATES:
            row.extend(cell(record[name]))
        row += [f"{record['direct_s']:.2f}", f"{record['lagged_growth']:.3g}",
                f"{1e3 * record['matvec_s']:.1f}"]  # fmt: skip
        rows.append(row)
    header = ["fibers", "segments"]
    for name, _, _ in CANDIDATES:
        header += [f"{name}: its", f"{name}: s"]
    header += ["direct s", "lagged growth", "S^T C S ms"]
    render(
        f"implicit two-way solve, {args.cells} x {args.cells} x {LEVELS} cells, rtol 1e-8",
        header, rows, width=160,
    )  # fmt: skip
    result = {
        "benchmark": "two_way", "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": {"python": platform.python_version(), "cores": cores_available(),
                    "load_average": load_average()},
        "cells": args.cells, "repeats": args.repeats, "records": records,
    }  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "two_way.json").write_text(json.dumps(result, indent=2), encoding="utf-8")
    return result


if __name__ == "__main__":
    main()
