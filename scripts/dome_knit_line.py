"""The knit line of ``dome_split_fibers`` with the first- and the second-order orientation
transport side by side.

Runs the built-in case twice (``[run] orientation_transport = "first_order"`` and
``"second_order"``) to its end and reads the final orientation in the frame of the lower
mold's surface (smcsim.analysis.surface_frame: A_t1 across the knit line, in the x-z
plane; A_t2 along it; A_n across the part), mass-weighted over each column. Writes
``<out>/dome_knit_line.png`` (top views of the three components per transport, and their
profiles along x averaged over the columns 12 mm clear of the side walls) and
``<out>/dome_knit_line.json`` (the knit band means: the columns within one cell of
x = 60 mm; the means more than 20 mm from it; the run times).

Run from the repository root (the case's grid 4 x 4 x 1 mm takes about a minute per
transport; ``--spacing 2e-3,2e-3,0.5e-3``, dome_split's grid, about half an hour each)::

    .venv/bin/python scripts/dome_knit_line.py --out results/knit_line
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smcsim.analysis import column_mean, frame_components, lower_surface, surface_frame
from smcsim.io.schema import load_case
from smcsim.simulation.flow import FlowRunModel, build_flow_model

TRANSPORTS = ("first_order", "second_order")
COMPONENTS = ("A_t1 (across the knit line)", "A_t2 (along it)", "A_n (across the part)")


def run(order: str, spacing: list[float]):
    """Model, final flow state and wall seconds of ``dome_split_fibers`` with ``order``."""
    overrides = {"run.orientation_transport": order, "grid.spacing": spacing}
    model = build_flow_model(load_case("dome_split_fibers", overrides))
    runner = FlowRunModel(model)
    state = runner.initial_state()
    start = time.perf_counter()
    while True:
        step = runner.prepare(state, np.inf)
        if step is None or runner.finished(state, step):
            return model, state.flow, time.perf_counter() - start
        state = runner.advance(state, step)


def surface_components(model, flow) -> np.ndarray:
    """Column means (nx, ny, 3) of (A_t1, A_t2, A_n), NaN in empty columns."""
    layout = model.solver.layout(flow)
    frame = surface_frame(lower_surface(layout.is_open, layout.bottom), model.grid.spacing[:2])
    return column_mean(frame_components(flow.orientation_tensor(), frame), flow.mass)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/knit_line"))
    parser.add_argument("--spacing", default="4e-3,4e-3,1e-3", help="dx,dy,dz in m")
    args = parser.parse_args()
    spacing = [float(v) for v in args.spacing.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(3, 3, figsize=(13, 10), constrained_layout=True)
    summary = {"spacing_m": spacing, "transports": {}}
    for row, order in enumerate(TRANSPORTS):
        model, flow, seconds = run(order, spacing)
        parts = surface_components(model, flow)
        x, y = model.grid.cell_centers(0), model.grid.cell_centers(1)
        dx = model.grid.spacing[0]
        length, width = model.case.mold.length, model.case.mold.width
        inner = (y > 0.012) & (y < width - 0.012)
        mass = flow.mass.sum(axis=2)
        band = (np.abs(x - length / 2) < dx)[:, None] & inner[None, :]
        away = (np.abs(x - length / 2) > 0.02)[:, None] & inner[None, :]

        def mean(where, parts=parts, mass=mass):
            return (parts[where] * mass[where, None]).sum(axis=0) / mass[where].sum()

        summary["transports"][order] = {
            "knit_band": dict(
                zip(("A_t1", "A_t2", "A_n"), mean(band).round(4).tolist(), strict=True)
            ),
            "away": dict(zip(("A_t1", "A_t2", "A_n"), mean(away).round(4).tolist(), strict=True)),
            "wall_s": round(seconds, 1),
        }
        print(order, summary["transports"][order], flush=True)
        extent = (0, length * 1e3, 0, width * 1e3)
        for c in range(3):
            image = axes[row, c].imshow(
                parts[..., c].T, origin="lower", extent=extent, vmin=0, vmax=1, cmap="viridis"
            )
            axes[row, c].set_title(f"{order.replace('_', ' ')}: {COMPONENTS[c]}")
            axes[row, c].set_xlabel("x (mm)")
            axes[row, c].set_ylabel("y (mm)")
        profile = (parts[:, inner] * mass[:, inner, None]).sum(axis=1) / mass[:, inner].sum(axis=1)[
            :, None
        ]
        for c, style in enumerate(("-", "--", ":")):
            axes[2, row].plot(x * 1e3, profile[:, c], style, label=COMPONENTS[c])
        axes[2, row].axvline(length / 2 * 1e3, color="grey", lw=0.5)
        axes[2, row].set_title(f"{order.replace('_', ' ')}: mean over y")
        axes[2, row].set_xlabel("x (mm)")
        axes[2, row].set_ylim(0, 1)
        axes[2, row].legend(fontsize=8)
    figure.colorbar(image, ax=axes[:2, :], shrink=0.6, label="orientation component")
    for order, style in zip(TRANSPORTS, ("-", "--"), strict=True):
        knit = summary["transports"][order]["knit_band"]
        axes[2, 2].bar(
            np.arange(3) + (0.2 if style == "--" else -0.2), list(knit.values()), width=0.4,
            label=order.replace("_", " "),
        )  # fmt: skip
    axes[2, 2].set_xticks(range(3), ["A_t1", "A_t2", "A_n"])
    axes[2, 2].set_title("knit band (|x - 60 mm| < dx)")
    axes[2, 2].legend(fontsize=8)
    figure.suptitle("dome_split_fibers: orientation at the knit line, first against second order")
    figure.savefig(args.out / "dome_knit_line.png", dpi=110)
    (args.out / "dome_knit_line.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {args.out / 'dome_knit_line.png'} and dome_knit_line.json")


if __name__ == "__main__":
    main()
