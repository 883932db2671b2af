"""Benchmark of the Direct Bundle Simulation kernels.

1. Contact search and contact forces for 1e5 and 1e6 random segments (10 % fibers), with
   scipy's ``cKDTree`` (build + ``query_pairs``) as the reference side by side
   (``bench/_bundle_contacts.py``; goal: 1e6 segments' search + forces within 1.5 s): the
   midpoint candidate list and the segment-distance Verlet list the stepper uses, each for
   a step that rebuilds the list and one that reuses it.
2. One full overdamped step of about 1e5 segments (generated 25 mm bundles in 2.5 mm
   elements, 10 % fibers, squeeze flow): fluid sample, drag matrices, neighbour list,
   contact forces, implicit chain solve, walls. Median of ``repeats`` steps after warm-up
   steps (which compile or load the numba kernels and build the first neighbour list);
   the step without contacts is the reference beside it (goal: the full step within
   0.3 s on 2 cores).

Writes ``<out>/bundles.json``; prints tables. Run from the repository root:
``python bench/bundles.py --out bench/results``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import statistics
import time
from pathlib import Path

import numba
import numpy as np

from _bundle_contacts import run as run_contacts
from _common import cores_available, cpu_model, load_average, render
from smcsim.bundles.contacts import ContactLaw
from smcsim.bundles.flows import SqueezeFlow
from smcsim.bundles.generation import BundleSpec, generate_bundles
from smcsim.bundles.stepping import BundleStepper
from smcsim.geometry.charges import Stack

GOAL_STEP_SECONDS = 0.3


def _step_times(stepper: BundleStepper, warmup: int, repeats: int) -> tuple[float, object]:
    state = stepper.initial_state()
    dt = 1e-3
    for _ in range(warmup):
        state, report = stepper.step(state, dt)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        state, report = stepper.step(state, dt)
        times.append(time.perf_counter() - start)
    return float(statistics.median(times)), report


def full_step(segments: int, repeats: int) -> dict:
    """Median step time with and without contacts for about ``segments`` segments."""
    fraction = 0.10
    element_volume = np.pi * 0.1e-3**2 * 2.5e-3
    edge_xy = (segments * element_volume / (fraction * 0.005) * 1.1) ** 0.5
    stack = Stack(origin=(0.0, 0.0, 0.0), size=(edge_xy, edge_xy, 0.005), temperature=300.0)
    spec = BundleSpec(
        length=0.025, elements=10, volume_fraction=fraction, area=np.pi * 0.1e-3**2, width=5e-4
    )
    bundles, _ = generate_bundles([stack], spec, seed=1)
    flow = SqueezeFlow(initial_gap=0.005, speed=1.667e-3, viscosity=1e5, center=(0.0, 0.0))
    with_contacts = BundleStepper(bundles, flow, contact_law=ContactLaw())
    without = BundleStepper(bundles, flow)
    load = load_average()
    full_s, report = _step_times(with_contacts, warmup=3, repeats=repeats)
    reference_s, _ = _step_times(without, warmup=2, repeats=repeats)
    return {
        "segments": bundles.segment_count,
        "bundles": bundles.bundle_count,
        "volume_fraction": fraction,
        "contact_pairs": report.contact_pairs,
        "touching_pairs": report.touching_pairs,
        "step_s": full_s,
        "step_without_contacts_s": reference_s,
        "ratio": full_s / reference_s,
        "goal_met": full_s <= GOAL_STEP_SECONDS,
        "repeats": repeats,
        "load_average": load,
    }


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("bench/results"))
    parser.add_argument("--segments", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--step-segments", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3)
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    contacts = run_contacts(tuple(args.segments), repeats=args.repeats)
    step = full_step(args.step_segments, args.repeats)
    results = {
        "machine": {"cpu": cpu_model(), "cores": cores_available(),
                    "numba_threads": numba.get_num_threads()},
        "contacts": contacts,
        "step": step,
    }  # fmt: skip
    columns = ["segments", "candidate_pairs", "build_s", "reuse_s", "forces_s",
               "build_plus_forces_s", "kdtree_s", "pairs_match_kdtree", "goal_met"]  # fmt: skip
    render(
        "contact search + forces vs cKDTree (median s)", columns,
        [[f"{row[c]:.3g}" if isinstance(row[c], float) else str(row[c]) for c in columns]
         for row in contacts],
    )  # fmt: skip
    segment_columns = ["segments", "segment_pairs", "segment_build_s", "segment_reuse_s",
                       "segment_forces_s", "search_plus_forces_build_s",
                       "search_plus_forces_reuse_s", "segment_goal_met",
                       "segment_reuse_goal_met"]  # fmt: skip
    render(
        "segment-distance Verlet list + forces (the stepper's path; median s)",
        segment_columns,
        [[f"{row[c]:.3g}" if isinstance(row[c], float) else str(row[c])
          for c in segment_columns] for row in contacts],
    )  # fmt: skip
    step_columns = ["segments", "contact_pairs", "step_s", "step_without_contacts_s", "ratio",
                    "goal_met"]  # fmt: skip
    render(
        "one full step (median s)", step_columns,
        [[f"{step[c]:.3g}" if isinstance(step[c], float) else str(step[c])
          for c in step_columns]],
    )  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bundles.json").write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main()
