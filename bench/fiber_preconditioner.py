"""Benchmark of the velocity preconditioners of the 3D momentum solve with fibers
(smcsim.flow.krylov), side by side.

What it measures
----------------
A fluid block of nx x ny x nz cells (1.25 x 1.25 x 0.25 mm, AIR_COLUMNS air columns ahead
of its front, Navier mold walls 3e6 N s/m^3, paste 1e5 Pa s, closing at 1.667 mm/s) with
the fiber viscosity of Shaqfeh-Fredrickson (rp = 72.9, IBOF closure) at the volume
fractions FRACTIONS, for two orientation fields: uniform planar isotropic
(A = diag(1/2, 1/2, 0)) and a random planar A per cell (eigenvalue 0.5 - 0.95 along a
random in-plane direction). Each candidate solves every system once with
``smcsim.flow.krylov.solve`` (right GMRES on the scaled system, rtol 1e-8, at most
``--maxiter`` iterations), cold start; the table gives the iterations ("> cap" with the
final residual where it stops short), the setup and the solve seconds. Candidates
(``schur / velocity``):

- ``columns / columns``: the column method (the paste's default; the reference);
- ``columns / amg``: one smoothed-aggregation V-cycle per velocity component;
- ``columns / column-modes``: the coupled column two-level method (candidate (a) of the
  issue, defined below): tridiagonal column solves of every component and a Galerkin
  coarse space of MODES Legendre profiles per u and v column (one per w column), the
  coarse problem coupling u, v and w, sparse LU;
- ``columns / coupled``: :class:`smcsim.flow.krylov.CoupledAMG` (smoothed aggregation on
  the whole velocity block with the plate's rigid motions) with the column Schur part;
- ``bfbt / columns``: the column velocity part with the scaled BFBT Schur part;
- ``bfbt / coupled``: the default with fibers (the V-cycle on ``A`` without its couplings
  below COUPLED_DROP of the diagonal scale);
- ``bfbt / coupled-whole``: the same V-cycle on the whole ``A`` (the default before the
  weak couplings were dropped; the reference for COUPLED_DROP).

How to read it
--------------
Wall times (``time.perf_counter``) on a shared machine (the 1-minute load average before
and after is printed), after an untimed warm-up solve (numba compilation); BLAS runs
single-threaded (OPENBLAS_NUM_THREADS=1 unless set by the caller, as in bench/flow.py).
Run from the repository root: ``python bench/fiber_preconditioner.py`` (``--quick``: one
small grid); writes ``<out>/fiber_preconditioner.json``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see bench/flow.py

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.polynomial import legendre

from _common import load_average, render
from smcsim.core.tridiagonal import tridiagonal_factor, tridiagonal_gather_solve
from smcsim.flow.krylov import (
    FlowSolverError,
    Preconditioner,
    column_structure,
    column_tridiagonal,
    solve,
)
from smcsim.flow.krylov.columns import velocity_columns
from smcsim.flow.krylov.coupled import CoupledAMG, bfbt_schur, near_null_space
from smcsim.flow.krylov.preconditioner import active_set_signature
from smcsim.flow.krylov.schur import column_schur, pressure_block
from smcsim.flow.layout import Layout
from smcsim.flow.stokes import assemble, fiber_viscosity_matrix
from smcsim.orientation import closure
from smcsim.rheology.suspension import viscosity_tensor

RESULTS_DIR = Path(__file__).resolve().parent / "results"
SPACING = (1.25e-3, 1.25e-3, 0.25e-3)
AIR_COLUMNS = 4
VISCOSITY = 1.0e5
WALL_SPEED = 1.667e-3
SLIP = 3.0e6
ASPECT_RATIO = 72.9
FRACTIONS = (0.0, 0.01, 0.10, 0.25)
ORIENTATIONS = ("planar isotropic", "random planar")
RTOL = 1e-8
MODES = 3
GRIDS = {True: [(16, 16, 4)], False: [(32, 32, 8), (64, 64, 8)]}
CANDIDATES = (
    ("columns", "columns"),
    ("columns", "amg"),
    ("columns", "column-modes"),
    ("columns", "coupled"),
    ("bfbt", "columns"),
    ("bfbt", "coupled"),
    ("bfbt", "coupled-whole"),
)


def log(message: str) -> None:
    print(f"  [{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def channel(fluid_shape: tuple[int, int, int]) -> Layout:
    nx, ny, nz = fluid_shape
    fluid = np.zeros((nx + AIR_COLUMNS, ny, nz), dtype=bool)
    fluid[:nx] = True
    dz = SPACING[2]
    shape = (nx + AIR_COLUMNS, ny)
    return Layout.build(
        SPACING, np.arange(nz + 1) * dz, np.zeros(shape), np.full(shape, nz * dz), fluid
    )


def orientation(name: str, shape: tuple[int, int, int]) -> np.ndarray:
    if name == "planar isotropic":
        return np.array(np.broadcast_to(np.diag([0.5, 0.5, 0.0]), (*shape, 3, 3)))
    rng = np.random.default_rng(0)
    phi = rng.uniform(0.0, np.pi, shape)
    a = rng.uniform(0.5, 0.95, shape)
    c, s = np.cos(phi), np.sin(phi)
    A = np.zeros((*shape, 3, 3))
    A[..., 0, 0] = a * c * c + (1 - a) * s * s
    A[..., 1, 1] = a * s * s + (1 - a) * c * c
    A[..., 0, 1] = A[..., 1, 0] = (2 * a - 1) * c * s
    return A


def build_system(layout: Layout, fraction: float, field: str):
    eta = np.full(layout.shape, VISCOSITY)
    fiber = None
    if fraction > 0:
        A = orientation(field, layout.shape)
        V = viscosity_tensor(
            A, closure("ibof")(A), viscosity=VISCOSITY, volume_fraction=fraction,
            aspect_ratio=ASPECT_RATIO, suspension="shaqfeh_fredrickson",
        )  # fmt: skip
        fiber = fiber_viscosity_matrix(V, eta)
    return assemble(
        layout, eta, wall_speed=WALL_SPEED, slip_top=SLIP, slip_bottom=SLIP,
        fiber_viscosity=fiber,
    )  # fmt: skip


class ColumnModes:
    """Candidate (a): a two-level column method on the whole velocity block. Smoother:
    the tridiagonal vertical-column blocks of every component (exact, batched Thomas);
    coarse space: per u and v face column ``modes`` functions ``T^-1 1 * P_j(zeta)``
    (Legendre polynomials of the normalised level), per w column one, Galerkin
    ``P^T A P`` (u, v and w coupled, the depth-resolved plate problem), sparse LU; one
    symmetric multiplicative cycle as in ``ColumnTwoLevel``."""

    def __init__(self, system, modes: int = MODES) -> None:
        A = sp.csr_matrix(system.A)
        self.A = A
        n = A.shape[0]
        columns = velocity_columns(system)
        counts = system.layout.velocity_count
        offset = np.cumsum((0, *[int(c.max()) + 1 if c.size else 0 for c, _ in columns]))
        column = np.concatenate([c + offset[k] for k, (c, _) in enumerate(columns)])
        level = np.concatenate([lv for _, lv in columns])
        self.members, block, local = column_structure(column, level)
        lower, diagonal, upper = column_tridiagonal(A, block, local, self.members.shape)
        self.lower = lower
        self.c, self.inverse = tridiagonal_factor(lower, diagonal, upper)
        size = (self.members >= 0).sum(axis=1)[block]
        zeta = np.where(size > 1, 2.0 * (local + 0.5) / np.maximum(size, 1) - 1.0, 0.0)
        profile = self.smooth(np.ones(n))
        count = np.repeat(np.array([modes, modes, 1]), counts)
        per_block = np.zeros(self.members.shape[0], dtype=np.int64)
        per_block[block] = count
        start = np.r_[0, np.cumsum(per_block)]
        rows, cols, vals = [], [], []
        for j in range(modes):
            on = count > j
            coefficients = np.zeros(j + 1)
            coefficients[j] = 1.0
            rows.append(np.flatnonzero(on))
            cols.append(start[block[on]] + j)
            vals.append(profile[on] * legendre.legval(zeta[on], coefficients))
        self.P = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n, int(start[-1])),
        )
        self.PT = self.P.T.tocsr()
        self.coarse = spla.splu((self.PT @ A @ self.P).tocsc()).solve

    def smooth(self, r):
        return tridiagonal_gather_solve(self.lower, self.c, self.inverse, self.members, r)

    def __call__(self, b):
        A = self.A
        x = self.smooth(b)
        x += self.P @ self.coarse(self.PT @ (b - A @ x))
        x += self.smooth(b - A @ x)
        return x


def column_modes_preconditioner(system) -> Preconditioner:
    fluid = system.layout.fluid
    return Preconditioner(
        signature=active_set_signature(system),
        velocity=[ColumnModes(system)],
        velocity_slices=[slice(0, system.A.shape[0])],
        pressure=column_schur(system),
        viscous=1.0 / (system.layout.volume[fluid] / system.viscosity[fluid]
                       + pressure_block(system)),
    )  # fmt: skip


def coupled_whole_preconditioner(system) -> Preconditioner:
    """BFBT and :class:`CoupledAMG` on the whole velocity block (no weak couplings dropped)."""
    return Preconditioner(
        signature=active_set_signature(system),
        velocity=[CoupledAMG(system.A, near_null_space(system))],
        velocity_slices=[slice(0, system.A.shape[0])],
        pressure=bfbt_schur(system),
        viscous=np.zeros(system.B.shape[0]),
    )


def run_candidate(system, schur: str, velocity: str, maxiter: int) -> dict:
    preconditioner, setup = None, 0.0
    if velocity in ("column-modes", "coupled-whole"):
        start = time.perf_counter()
        if velocity == "column-modes":
            preconditioner = column_modes_preconditioner(system)
        else:
            preconditioner = coupled_whole_preconditioner(system)
        setup = time.perf_counter() - start
    try:
        _, _, report, _ = solve(
            system, rtol=RTOL, maxiter=maxiter, schur=schur,
            velocity=None if preconditioner is not None else velocity,
            preconditioner=preconditioner,
        )  # fmt: skip
    except FlowSolverError as error:
        return {"converged": False, "message": str(error), "setup_s": None}
    return {
        "converged": True,
        "iterations": report.iterations,
        "residual": report.residual,
        "setup_s": setup if report.reused else report.setup_s,
        "solve_s": report.solve_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one small grid")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="output folder")
    parser.add_argument("--maxiter", type=int, default=300, help="GMRES iteration cap")
    parser.add_argument(
        "--grid", action="append", default=None, metavar="NX,NY,NZ",
        help="fluid grid (repeatable; replaces the default grids)",
    )  # fmt: skip
    parser.add_argument(
        "--candidates", default=None,
        help="comma-separated schur/velocity pairs, e.g. bfbt/coupled,columns/columns",
    )  # fmt: skip
    parser.add_argument("--fractions", default=None, help="comma-separated fiber volume fractions")
    parser.add_argument(
        "--orientations", default=None, help="comma-separated: planar isotropic, random planar"
    )
    args = parser.parse_args()
    grids = GRIDS[args.quick]
    fractions = FRACTIONS
    if args.fractions:
        fractions = tuple(float(v) for v in args.fractions.split(","))
    orientations = ORIENTATIONS
    if args.orientations:
        orientations = tuple(v.strip() for v in args.orientations.split(","))
        for name in orientations:
            if name not in ORIENTATIONS:
                parser.error(f"unknown orientation {name!r} (expected one of {ORIENTATIONS})")
    if args.grid:
        grids = [tuple(int(v) for v in g.split(",")) for g in args.grid]
    candidates = CANDIDATES
    if args.candidates:
        candidates = tuple(tuple(c.split("/")) for c in args.candidates.split(","))
    load_before = load_average()
    warm = build_system(channel((8, 8, 4)), 0.1, "random planar")
    for schur, velocity in candidates:  # numba compilation, untimed
        run_candidate(warm, schur, velocity, 50)
    results = []
    rows = []
    for grid in grids:
        layout = channel(grid)
        for fraction in fractions:
            for field in orientations if fraction > 0 else orientations[:1]:
                start = time.perf_counter()
                system = build_system(layout, fraction, field)
                assemble_s = time.perf_counter() - start
                label = field if fraction > 0 else "none"
                for schur, velocity in candidates:
                    outcome = run_candidate(system, schur, velocity, args.maxiter)
                    entry = {
                        "grid": list(grid), "cells": int(np.prod(grid)), "fraction": fraction,
                        "orientation": label, "schur": schur, "velocity": velocity,
                        "assemble_s": assemble_s, "velocity_unknowns": int(system.A.shape[0]),
                        "velocity_nnz": int(system.A.nnz), **outcome,
                    }  # fmt: skip
                    results.append(entry)
                    if outcome["converged"]:
                        iterations = str(outcome["iterations"])
                        solve_s = f"{outcome['solve_s']:.2f}"
                    else:
                        iterations = f"> {args.maxiter}"
                        solve_s = "-"
                    rows.append([
                        "x".join(map(str, grid)), f"{fraction:g}", label, f"{schur}/{velocity}",
                        iterations,
                        "-" if outcome["setup_s"] is None else f"{outcome['setup_s']:.2f}",
                        solve_s,
                    ])  # fmt: skip
                    log(" ".join(rows[-1]))
    load_after = load_average()
    render(
        "GMRES (rtol 1e-8) with fibers: iterations, setup and solve seconds",
        ["grid", "f", "orientation", "schur/velocity", "iterations", "setup s", "solve s"],
        rows,
    )
    print(f"\nload average before {load_before}, after {load_after}")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "fiber_preconditioner.json"
    summary = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "rtol": RTOL,
        "maxiter": args.maxiter,
        "spacing_m": SPACING,
        "slip_N_s_m3": SLIP,
        "load_average": [load_before, load_after],
        "results": results,
    }
    path.write_text(json.dumps(summary, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
