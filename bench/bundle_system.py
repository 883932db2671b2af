"""Benchmark of the bundles' system with implicit contacts, ``(D + K + L) v = r``
(smcsim.bundles.system): the preconditioners of the conjugate gradients side by side on
the same systems, and the sparse direct solve as the reference.

- ``direct``: SuperLU of the assembled matrix in METIS's nested-dissection order (the
  reference; its time is the factorisation plus a solve, ``resolve_s`` a further solve);
- ``direct_colamd``: SuperLU in its own column order (up to 60000 unknowns);
- conjugate gradients preconditioned by ``amg`` (smoothed aggregation), ``chains`` (the
  chains' elimination ``(D + K)^-1``) or ``chains_diagonal`` (the elimination with ``L``'s
  node-diagonal blocks added to the drag).

Setting (thesis 5.2.3 at the size of Tables A.4/A.5): a 50 x 50 x 5 mm stack of planar
isotropic bundles of 25 mm in ten elements, cross-section 3.1416e-8 m^2 (0.2 mm
equivalent diameter) of width 0.25, 0.5 or 1.5 mm (the thickness follows), E = 72 GPa,
generated at 1 %, 10 % and 25 % (about 1600, 16000 and 40000 segments); paste 1e5 Pa s
in the squeeze flow of a 5 mm gap closing at 1 mm/s, the bundles' last velocities that
flow's, step 0.01 s, the default contact law (penalty 1e4 N/m, Coulomb 0.3, G0* 0.04,
lubrication range one thickness). Times are medians of ``--repeats`` solves of one
right-hand side (setup included: the preconditioner's factorisation). Prints a table and
writes ``<out>/bundle_system.json``. Run from the repository root:
``python bench/bundle_system.py`` (``--quick``: 1 % and 10 %, 0.5 mm only, 1 repeat).
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import cores_available, load_average, render, timed
from smcsim.bundles.contacts import ContactLaw, contact_couplings
from smcsim.bundles.drag import node_drag_matrices, resistance_law
from smcsim.bundles.generation import BundleSpec, generate_bundles
from smcsim.bundles.neighbours import SegmentNeighbours
from smcsim.bundles.system import BundleSystem, truss_forces
from smcsim.geometry.charges import Stack

RESULTS_DIR = Path(__file__).resolve().parent / "results"
ETA, DT, SPEED, GAP = 1.0e5, 0.01, 1.0e-3, 5.0e-3
AREA, LENGTH = 3.1416e-8, 0.025


def squeeze(nodes: np.ndarray) -> np.ndarray:
    """The squeeze flow of the gap closing at SPEED about the stack's centre (N, 3) m/s."""
    rate = SPEED / GAP
    centre = np.array([0.025, 0.025, 0.0])
    r = nodes - centre
    return np.column_stack([0.5 * rate * r[:, 0], 0.5 * rate * r[:, 1], -rate * r[:, 2]])


def problem(fraction: float, width: float, seed: int = 1) -> tuple[BundleSystem, np.ndarray, dict]:
    """The system, its right-hand side and the contact counts."""
    spec = BundleSpec(length=LENGTH, elements=10, volume_fraction=fraction, area=AREA,
                      width=width)  # fmt: skip
    stack = Stack(origin=(0.0, 0.0, 0.0), size=(0.05, 0.05, GAP), temperature=298.15)
    bundles, _ = generate_bundles([stack], spec, seed=seed)
    nodes = bundles.nodes
    start, owner = bundles.segment_start, bundles.segment_bundle
    thickness = bundles.thickness[owner]
    law = ContactLaw()
    reach = float(thickness.max()) * (1.0 + law.interaction_range)
    neighbours = SegmentNeighbours(cutoff=float(bundles.rest_length.max()) * 1.05 + width + reach,
                                   skin=2.0 * float(thickness.max()))  # fmt: skip
    pairs = neighbours.segment_pairs(nodes[start], nodes[start + 1], owner, reach)
    fluid = squeeze(nodes)
    coupling = contact_couplings(
        nodes, fluid, start, owner, bundles.width[owner], thickness,
        np.full(len(start), ETA), pairs, law, DT,
    )  # fmt: skip
    vectors = bundles.segment_vectors(nodes)
    lengths = np.linalg.norm(vectors, axis=1)
    drag, _ = node_drag_matrices(
        start, vectors / lengths[:, None], lengths, 0.5 * bundles.equivalent_diameter[owner],
        np.full(bundles.node_count, ETA), bundles.node_count, resistance_law("tirado"),
    )  # fmt: skip
    axial = bundles.youngs_modulus * bundles.area
    system = BundleSystem(bundles.offsets, nodes, drag, bundles.rest_length, axial, DT, coupling)
    rhs = (np.einsum("nij,nj->ni", drag, fluid) + coupling.forces
           + truss_forces(bundles.offsets, nodes, bundles.rest_length, axial))  # fmt: skip
    counts = {
        "segments": int(bundles.segment_count), "acting_pairs": int(coupling.pair_count),
        "touching_pairs": int(coupling.touching_pairs),
        "contacts_per_segment": float(np.mean(coupling.contacts_per_segment)),
        "median_tangential_over_segment_drag": float(
            np.median(coupling.tangential) / np.median(np.trace(drag, axis1=1, axis2=2) * 2 / 3)
        ) if coupling.pair_count else None,
    }  # fmt: skip
    return system, rhs, counts


CANDIDATES = ("direct", "direct_colamd", "amg", "chains", "chains_diagonal")
"""Columns of the table: the library's solvers and SuperLU in its own (COLAMD) order."""
COLAMD_LIMIT = 60_000
"""Largest unknown count SuperLU's COLAMD order is tried for (at 25 %, 123000 unknowns, it
took 612 s and 733e6 factor entries)."""


def _fresh(system: BundleSystem, solver: str) -> BundleSystem:
    return BundleSystem(system.offsets, system.nodes, system.drag, system.rest_length,
                        system.axial_stiffness, system.dt, system.contacts, solver,
                        max_iterations=5000)  # fmt: skip


def measure(fraction: float, width: float, repeats: int) -> dict:
    system, rhs, record = problem(fraction, width)
    record.update({"fraction": fraction, "width_mm": 1e3 * width})
    unknowns = 3 * len(system.nodes)
    record["unknowns"] = unknowns
    direct = _fresh(system, "direct")
    seconds, reference = timed(lambda: direct.solve(rhs))
    resolve, _ = timed(lambda: direct.solve(rhs))
    residual = np.linalg.norm(system.apply(reference) - rhs) / np.linalg.norm(rhs)
    record["direct"] = {"median_s": seconds, "resolve_s": resolve, "iterations": 0,
                        "residual": float(residual)}  # fmt: skip
    if unknowns <= COLAMD_LIMIT:
        from scipy.sparse.linalg import splu

        matrix = system.matrix().tocsc()
        seconds, lu = timed(lambda: splu(matrix))
        resolve, _ = timed(lambda: lu.solve(rhs.ravel()))
        record["direct_colamd"] = {"median_s": seconds + resolve, "resolve_s": resolve,
                                   "iterations": 0}  # fmt: skip
    for name in CANDIDATES[2:]:
        times, v, fresh = [], None, None
        for _ in range(repeats):
            fresh = _fresh(system, name)
            seconds, v = timed(lambda fresh=fresh: fresh.solve(rhs))
            times.append(seconds)
        error = float(np.abs(v - reference).max() / np.abs(reference).max())
        record[name] = {"median_s": statistics.median(times), "iterations": fresh.iterations[-1],
                        "error_vs_direct": error}  # fmt: skip
    return record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    fractions = (0.01, 0.10) if args.quick else (0.01, 0.10, 0.25)
    widths = (0.5e-3,) if args.quick else (0.25e-3, 0.5e-3, 1.5e-3)
    repeats = 1 if args.quick else args.repeats
    records, rows = [], []
    for fraction in fractions:
        for width in widths:
            record = measure(fraction, width, repeats)
            records.append(record)
            row = [f"{100 * fraction:.0f} %", f"{1e3 * width:.2f}", str(record["segments"]),
                   f"{record['contacts_per_segment']:.2f}",
                   f"{record['median_tangential_over_segment_drag'] or 0:.3g}"]  # fmt: skip
            for name in CANDIDATES:
                part = record.get(name)
                row.append("-" if part is None else
                           f"{part['iterations']} its {part['median_s']:.3f} s")  # fmt: skip
            rows.append(row)
    render("bundles' contact system (D + K + L) v = r: CG preconditioners against direct",
           ["fibers", "width mm", "segments", "contacts/seg", "c_t/D seg",
            *CANDIDATES], rows)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "bundle_system", "date": datetime.datetime.now().isoformat(),
        "machine": platform.platform(), "cores": cores_available(),
        "load_average": load_average(), "repeats": repeats, "records": records,
    }  # fmt: skip
    path = args.out / "bundle_system.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
