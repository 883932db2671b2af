"""Case -> solver -> results folder.

The homogeneous-flow orientation case: integrate the orientation model of the
case (and optionally the same case with other closures or models for comparison) and
write ``history.csv``, ``summary.json`` and ``plots/*.png``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smcsim import __version__
from smcsim.io.plots import plot_orientation_comparison, plot_orientation_history
from smcsim.io.schema import OrientationCase
from smcsim.io.schema.tables import check_parameters
from smcsim.io.writers import write_csv, write_json
from smcsim.orientation import CLOSURES, MODELS, IntegrationStats, evolve, make_flow

__all__ = [
    "OrientationResult",
    "OrientationRun",
    "run_orientation_case",
    "write_orientation_results",
]

_HISTORY_COLUMNS = ["strain", "time_s"] + [f"A{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]


@dataclass(frozen=True)
class OrientationRun:
    """One integrated history: A at the output times, ``A (n, 3, 3)``."""

    label: str
    model: str
    closure: str
    parameters: dict[str, float]
    A: np.ndarray
    stats: IntegrationStats
    wall_time_s: float


@dataclass(frozen=True)
class OrientationResult:
    """The case's run and the comparison runs, on common output times."""

    case: OrientationCase
    strain: np.ndarray
    time_s: np.ndarray
    runs: list[OrientationRun] = field(default_factory=list)

    @property
    def main(self) -> OrientationRun:
        return self.runs[0]


def _variant(case: OrientationCase, label: str) -> tuple[str, str, dict[str, float]]:
    """(model, closure, parameters) of a comparison run named by a closure or a model.

    A model variant keeps the case's closure and receives those of the case's parameters
    that it accepts (its other parameters keep their defaults); a variant that would run
    as Jeffery's model under another name (``folgar_tucker`` without ``Ci``) raises
    ``ValueError``, as the case file would.
    """
    config = case.orientation
    if label in CLOSURES:
        return config.model, label, config.resolved_parameters()
    if label in MODELS:
        accepted = MODELS[label].defaults
        given = {k: v for k, v in config.parameters.items() if k in accepted}
        check_parameters(given, label, config.closure)
        return label, config.closure, MODELS[label].resolve(given)
    raise ValueError(
        f"--compare item {label!r} is neither a closure ({', '.join(CLOSURES)}) nor a model "
        f"({', '.join(MODELS)})"
    )


def run_orientation_case(case: OrientationCase, compare: Sequence[str] = ()) -> OrientationResult:
    """Integrate the case and each comparison variant (closure or model names)."""
    flow = make_flow(case.flow.function_name, case.flow.rate, case.flow.elongation_rate)
    strain = np.linspace(0.0, case.run.strain, case.output.count)
    times = flow.time_for_strain(strain)
    A0 = case.fibers.initial_tensor()
    variants = [
        (case.orientation.model, case.orientation.closure, case.orientation.resolved_parameters())
    ]
    labels = [f"{case.orientation.model} + {case.orientation.closure}"]
    for label in compare:
        variant = _variant(case, label)
        if variant[:2] != variants[0][:2]:
            variants.append(variant)
            labels.append(f"{variant[0]} + {variant[1]}")
    runs = []
    for label, (model, closure_name, parameters) in zip(labels, variants, strict=True):
        stats = IntegrationStats()
        start = time.perf_counter()
        A = evolve(
            A0,
            flow.velocity_gradient,
            times,
            model=model,
            xi=case.fibers.xi,
            closure=closure_name,
            rtol=case.run.rtol,
            atol=case.run.atol,
            stats=stats,
            **parameters,
        )
        runs.append(
            OrientationRun(
                label, model, closure_name, parameters, A, stats, time.perf_counter() - start
            )
        )
    return OrientationResult(case=case, strain=strain, time_s=times, runs=runs)


def _strain_label(case: OrientationCase) -> str:
    return "shear strain" if "shear" in case.flow.kind else "Hencky strain"


def _history_rows(result: OrientationResult, run: OrientationRun) -> np.ndarray:
    return np.column_stack([result.strain, result.time_s, run.A.reshape(len(result.strain), 9)])


def _slug(label: str) -> str:
    return label.replace(" + ", "_")


def write_orientation_results(result: OrientationResult, out_dir: str | Path) -> dict:
    """Write ``history.csv`` (+ ``history_<model>_<closure>.csv`` per comparison run),
    ``summary.json`` and ``plots/orientation.png`` (+ ``plots/compare.png``); returns the
    summary dictionary."""
    out = Path(out_dir)
    case = result.case
    write_csv(out / "history.csv", _HISTORY_COLUMNS, _history_rows(result, result.main))
    for run in result.runs[1:]:
        write_csv(
            out / f"history_{_slug(run.label)}.csv", _HISTORY_COLUMNS, _history_rows(result, run)
        )
    title = f"{case.name}: {result.main.label}, {case.flow.kind}"
    plot_orientation_history(
        result.strain,
        result.main.A,
        out / "plots" / "orientation.png",
        title=title,
        strain_label=_strain_label(case),
    )
    if len(result.runs) > 1:
        plot_orientation_comparison(
            result.strain,
            {run.label: run.A for run in result.runs},
            out / "plots" / "compare.png",
            title=f"{case.name}: {case.flow.kind}",
            strain_label=_strain_label(case),
        )
    summary = {
        "smcsim_version": __version__,
        "case": case.model_dump(),
        "equivalent_aspect_ratio": case.fibers.equivalent_ratio,
        "shape_factor_xi": case.fibers.xi,
        "final_strain": float(result.strain[-1]),
        "final_time_s": float(result.time_s[-1]),
        "runs": [
            {
                "label": run.label,
                "model": run.model,
                "closure": run.closure,
                "parameters": run.parameters,
                "final_A": run.A[-1],
                "final_eigenvalues": np.linalg.eigvalsh(run.A[-1])[::-1],
                "accepted_steps": run.stats.accepted_steps,
                "rejected_steps": run.stats.rejected_steps,
                "rate_evaluations": run.stats.rate_evaluations,
                "wall_time_s": run.wall_time_s,
            }
            for run in result.runs
        ],
    }
    write_json(out / "summary.json", summary)
    return summary
