"""Benchmark of smcsim's fiber orientation kernels against fiberoripy, in the same run.

What it measures
----------------
(a) IBOF closure throughput. ``smcsim.orientation.closure("ibof")`` and
    ``fiberoripy.closures.IBOF_closure`` map the same batch of random valid orientation
    tensors (seeded; Dirichlet(1, 1, 1) eigenvalues in Haar-random principal frames) to
    fourth order tensors. Reported: tensors/s from the median wall time of the repeats
    (each side gets an untimed warm-up call first, so numba compilation / cache loading
    is excluded), and the max abs difference of the two outputs as a correctness check.
    Goal: smcsim >= 5e6 tensors/s on 2 cores for 1e5 tensors. Timed twice: returning a
    new 65 MB output per call (the previous result still alive, as in a loop), and
    writing into a reused ``out=`` buffer. A new output costs first-touch page faults
    (smcsim allocates it without numpy's huge-page advice, whose memory compaction
    stalled parallel first touches here), which on a 2-core VM cost more than the
    arithmetic.

(b) Folgar-Tucker (Ci = 0.01) with the IBOF closure in simple shear (shear rate 1/s) up
    to shear strain 50 for a batch of independent material points (every 4th point
    isotropic, the others random as in (a)), shape factor xi of a long fiber (Cox
    equivalent aspect ratio of rp = 25 unless ``--xi`` is given), the same output times
    for both codes. smcsim integrates the whole batch in one ``evolve`` call (batched
    Dormand-Prince 5(4), one step size for the batch); fiberoripy integrates one point
    per ``scipy.integrate.solve_ivp`` call (RK45) with ``integrate_ori_ode``. Both run at
    the SAME rtol/atol ("matched accuracy"); the accuracy each achieves is reported as
    the max abs error of all A components at all output times against a tight per-point
    reference (``solve_ivp``, DOP853, rtol = 1e-11, atol = 1e-13, fiberoripy's
    right-hand side, so the reference does not depend on smcsim) on a subset of points.
    fiberoripy is timed on a subset of points (``--ref-points``); its time for the whole
    batch is that per-point time times the number of points and is labelled
    EXTRAPOLATED. ``evolve`` picks its numba thread count from the batch size (one thread
    per 4096 points, so 1 thread for 1000 points); it is also timed with all numba
    threads forced. Goal: smcsim 1000 points in <= 0.2 s, i.e. >= 150x fiberoripy.

How to read it
--------------
All times are ``time.perf_counter`` wall times; the machine is shared and noisy, so
only medians over repeats and ratios of medians are reported. "speed-up" is fiberoripy
time / smcsim time for the same work. An error column compares each code with the tight
reference on the same points: similar errors mean the timings compare like with like.
Goals are evaluated only for the full-size run (not with ``--quick`` or changed sizes).
BLAS runs single-threaded (OPENBLAS_NUM_THREADS=1 unless set by the caller), see the
comment at the imports. The closure is also timed with numba limited to 1 thread: if another
process keeps a core busy, every parallel region of the default-thread kernels waits
for the descheduled thread, so those numbers collapse while the 1-thread ones do not.
The 1-minute load average before the run is printed for this reason; trust a run that
starts near 0.
The numbers are printed as tables and written, with the machine facts (CPU count, numba
threads, versions) and the date, to ``<out>/orientation.json``.

Run ``python bench/orientation.py`` from the repository root (``--quick`` for a smoke
run: 1e4 tensors, 100 points, 5 reference points; ``--help`` for all options).
"""

from __future__ import annotations

import os

# OpenBLAS worker threads keep spinning after a LAPACK call (here: the QR factorisations
# that build the random inputs) and take the cores that numba's parallel kernels run on;
# measured here: IBOF 1.0e6 tensors/s on 2 threads instead of 7.9e6. The benchmark times
# smcsim's kernels, so it runs BLAS single-threaded unless the caller set the variable.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import datetime
import importlib.metadata
import json
import platform
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numba
import numpy as np
from fiberoripy.closures import IBOF_closure
from fiberoripy.orientation import folgar_tucker_ode, integrate_ori_ode
from scipy.integrate import solve_ivp

import smcsim
from _common import cores_available, cpu_model, load_average, render, timed
from smcsim.orientation import (
    IntegrationStats,
    closure,
    cox_aspect_ratio,
    evolve,
    shape_factor,
    simple_shear,
)

RESULTS_DIR = Path(__file__).resolve().parent / "results"

# Goals from the issue, and the problem sizes they refer to.
CLOSURE_GOAL_TENSORS_PER_S = 5e6
CLOSURE_GOAL_TENSORS = 100_000
EVOLVE_GOAL_SECONDS = 0.2
EVOLVE_GOAL_SPEEDUP = 150.0
EVOLVE_GOAL_POINTS = 1000

# Tight per-point reference for the accuracy check.
REFERENCE_METHOD = "DOP853"
REFERENCE_RTOL = 1e-11
REFERENCE_ATOL = 1e-13

FULL = {"tensors": 100_000, "points": 1000, "ref_points": 50, "accuracy_points": 20}
QUICK = {"tensors": 10_000, "points": 100, "ref_points": 5, "accuracy_points": 5}


# --------------------------------------------------------------------------------------
# Inputs


def random_orientation_tensors(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` valid orientation tensors ``(n, 3, 3)``: ``R diag(lambda) R^T``.

    ``lambda ~ Dirichlet(1, 1, 1)`` (non-negative, sum 1) and ``R`` Haar-random rotations
    (QR of Gaussian matrices with the sign convention that makes Q uniform).
    """
    eigenvalues = rng.dirichlet(np.ones(3), size=n)
    q, r = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    A = np.einsum("nik,nk,njk->nij", q, eigenvalues, q)
    A = 0.5 * (A + np.swapaxes(A, 1, 2))
    return np.ascontiguousarray(A)


def initial_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """Every 4th point isotropic (I/3), the others random (see above); ``(n, 3, 3)``."""
    A0 = random_orientation_tensors(n, rng)
    A0[::4] = np.eye(3) / 3.0
    return A0


# --------------------------------------------------------------------------------------
# Timing helpers


def repeat_times(function: Callable[[], object], repeats: int) -> tuple[list[float], object]:
    times, result = [], None
    for _ in range(repeats):
        elapsed, result = timed(function)
        times.append(elapsed)
    return times, result


def single_thread_times(function: Callable[[], object], repeats: int) -> list[float] | None:
    """Timed repeats with numba limited to 1 thread (``None`` if it already uses 1).

    Shown next to the default-thread numbers: on a shared machine a busy core stalls every
    parallel region of the default-thread kernels, the 1-thread numbers are not affected.
    """
    threads = numba.get_num_threads()
    if threads == 1:
        return None
    numba.set_num_threads(1)
    try:
        function()  # warm-up with the new thread count
        return repeat_times(function, repeats)[0]
    finally:
        numba.set_num_threads(threads)


def single_thread_summary(times: list[float] | None, work: int, key: str) -> dict | None:
    """Repeats, times, median and ``work / median`` under ``key`` (``None`` for no times)."""
    if times is None:
        return None
    median = statistics.median(times)
    return {"repeats": len(times), "times_s": times, "median_s": median, key: work / median}


# --------------------------------------------------------------------------------------
# (a) closure throughput


def bench_closure(n: int, repeats: int, ref_repeats: int, seed: int) -> dict:
    A = random_orientation_tensors(n, np.random.default_rng(seed))
    ibof = closure("ibof")

    ibof(A)  # warm-up on the full batch: compilation / cache load and first-touch memory
    smc_times, smc_out = repeat_times(lambda: ibof(A), repeats)
    one_thread = single_thread_times(lambda: ibof(A), repeats)
    buffer = np.empty((n, 3, 3, 3, 3))
    ibof(A, out=buffer)
    reused_times, _ = repeat_times(lambda: ibof(A, out=buffer), repeats)

    IBOF_closure(A[:16])  # warm-up (imports, einsum paths)
    ref_times, ref_out = repeat_times(lambda: IBOF_closure(A), ref_repeats)

    smc_median = statistics.median(smc_times)
    ref_median = statistics.median(ref_times)
    smc_rate = n / smc_median
    ref_rate = n / ref_median
    full_size = n == CLOSURE_GOAL_TENSORS
    return {
        "tensors": n,
        "seed": seed,
        "warm_up": "one untimed call per code before the timed repeats",
        "smcsim": {
            "repeats": repeats,
            "times_s": smc_times,
            "median_s": smc_median,
            "tensors_per_s": smc_rate,
        },
        "smcsim_1_thread": single_thread_summary(one_thread, n, "tensors_per_s"),
        "smcsim_reused_output": {
            "note": "closure(A, out=buffer): no allocation and no first-touch page faults",
            "repeats": repeats,
            "times_s": reused_times,
            "median_s": statistics.median(reused_times),
            "tensors_per_s": n / statistics.median(reused_times),
        },
        "fiberoripy": {
            "repeats": ref_repeats,
            "times_s": ref_times,
            "median_s": ref_median,
            "tensors_per_s": ref_rate,
        },
        "speedup": smc_rate / ref_rate,
        "max_abs_difference": float(np.abs(np.asarray(smc_out) - np.asarray(ref_out)).max()),
        "goal": {
            "tensors_per_s": CLOSURE_GOAL_TENSORS_PER_S,
            "evaluated": full_size,
            "met": bool(smc_rate >= CLOSURE_GOAL_TENSORS_PER_S) if full_size else None,
            "met_with_out": (
                bool(n / statistics.median(reused_times) >= CLOSURE_GOAL_TENSORS_PER_S)
                if full_size
                else None
            ),
        },
    }


# --------------------------------------------------------------------------------------
# (b) Folgar-Tucker + IBOF in simple shear


def fiberoripy_point(
    a0: np.ndarray,
    t: np.ndarray,
    L: np.ndarray,
    xi: float,
    ci: float,
    rtol: float,
    atol: float,
    method: str = "RK45",
) -> tuple[np.ndarray, int]:
    """One material point with fiberoripy + solve_ivp: A at ``t`` ``(len(t), 3, 3)``, nfev."""
    solution = solve_ivp(
        integrate_ori_ode,
        (t[0], t[-1]),
        a0.ravel(),
        method=method,
        t_eval=t,
        rtol=rtol,
        atol=atol,
        args=(lambda _time: L, IBOF_closure, folgar_tucker_ode, {"xi": xi, "Ci": ci}),
    )
    if not solution.success:
        raise RuntimeError(f"solve_ivp ({method}) failed: {solution.message}")
    return solution.y.T.reshape(t.size, 3, 3), int(solution.nfev)


def bench_evolve(args: argparse.Namespace, xi: float) -> dict:
    n = args.points
    ref_points = min(args.ref_points, n)
    accuracy_points = min(args.accuracy_points, n)
    flow = simple_shear(args.shear_rate)
    L = flow.velocity_gradient
    t = np.linspace(0.0, float(flow.time_for_strain(args.strain)), args.times)
    A0 = initial_states(n, np.random.default_rng(args.seed + 1))
    options = {"model": "folgar_tucker", "xi": xi, "closure": "ibof", "Ci": args.ci}

    # smcsim: the whole batch per call.
    evolve(A0[:8], L, t[:3], rtol=args.rtol, atol=args.atol, **options)  # warm-up (numba)
    smc_times, smc_stats, smc_out = [], None, None
    for _ in range(args.repeats):
        smc_stats = IntegrationStats()
        run = partial(evolve, A0, L, t, rtol=args.rtol, atol=args.atol, stats=smc_stats)
        elapsed, smc_out = timed(partial(run, **options))
        smc_times.append(elapsed)
    smc_median = statistics.median(smc_times)
    # evolve picks its thread count from the batch size (1 thread below 4096 points per
    # thread); also time it forced onto all numba threads.
    all_threads = numba.get_num_threads()
    run = partial(evolve, A0, L, t, rtol=args.rtol, atol=args.atol, threads=all_threads)
    forced_times = repeat_times(partial(run, **options), args.repeats)[0]
    forced_summary = {
        "threads": all_threads,
        **single_thread_summary(forced_times, n, "points_per_s"),
    }

    # fiberoripy: one solve_ivp per point (per point by nature), on the first ref_points.
    fiberoripy_point(A0[0], t[:3], L, xi, args.ci, args.rtol, args.atol)  # warm-up
    ref_solutions: list[np.ndarray] = []
    ref_nfev: list[int] = []
    ref_subset_times = []
    for repeat in range(args.ref_repeats):
        start = time.perf_counter()
        for i in range(ref_points):
            y, nfev = fiberoripy_point(A0[i], t, L, xi, args.ci, args.rtol, args.atol)
            if repeat == 0:
                ref_solutions.append(y)
                ref_nfev.append(nfev)
        ref_subset_times.append(time.perf_counter() - start)
    per_point_times = [elapsed / ref_points for elapsed in ref_subset_times]
    ref_per_point = statistics.median(per_point_times)
    ref_extrapolated = ref_per_point * n
    for i in range(ref_points, accuracy_points):  # untimed, only if accuracy > ref points
        ref_solutions.append(fiberoripy_point(A0[i], t, L, xi, args.ci, args.rtol, args.atol)[0])
    fib_out = np.stack(ref_solutions, axis=1)  # (len(t), max(ref, accuracy) points, 3, 3)

    # Tight reference on the first accuracy_points points.
    reference, reference_nfev = [], []
    reference_start = time.perf_counter()
    for i in range(accuracy_points):
        y, nfev = fiberoripy_point(
            A0[i], t, L, xi, args.ci, REFERENCE_RTOL, REFERENCE_ATOL, REFERENCE_METHOD
        )
        reference.append(y)
        reference_nfev.append(nfev)
    reference_time = time.perf_counter() - reference_start
    reference = np.stack(reference, axis=1)
    # Self-check of the reference on point 0: RK45 at the same tight tolerances.
    rk45_tight = fiberoripy_point(A0[0], t, L, xi, args.ci, REFERENCE_RTOL, REFERENCE_ATOL)[0]
    reference_self_check = float(np.abs(rk45_tight - reference[:, 0]).max())

    smc_error = float(np.abs(smc_out[:, :accuracy_points] - reference).max())
    fib_error = float(np.abs(fib_out[:, :accuracy_points] - reference).max())
    smc_vs_fib = float(np.abs(smc_out[:, :ref_points] - fib_out[:, :ref_points]).max())

    speedup = ref_extrapolated / smc_median
    full_size = n == EVOLVE_GOAL_POINTS
    return {
        "problem": {
            "model": "folgar_tucker",
            "closure": "ibof",
            "Ci": args.ci,
            "xi": xi,
            "xi_source": "--xi" if args.xi is not None else f"Cox aspect ratio of rp = {args.rp}",
            "flow": flow.description,
            "shear_rate_per_s": args.shear_rate,
            "strain": args.strain,
            "output_times": t.size,
            "t_end_s": float(t[-1]),
            "points": n,
            "initial_states": "every 4th point isotropic, the others random (Dirichlet/Haar)",
            "seed": args.seed + 1,
            "rtol": args.rtol,
            "atol": args.atol,
        },
        "smcsim": {
            "method": "evolve: batched Dormand-Prince 5(4), one step size for the batch",
            "repeats": args.repeats,
            "times_s": smc_times,
            "median_s": smc_median,
            "per_point_s": smc_median / n,
            "accepted_steps": smc_stats.accepted_steps,
            "rejected_steps": smc_stats.rejected_steps,
            "rate_evaluations": smc_stats.rate_evaluations,
            "max_abs_error_vs_reference": smc_error,
        },
        "smcsim_all_threads": forced_summary,
        "fiberoripy": {
            "method": "solve_ivp(RK45, integrate_ori_ode, IBOF_closure, folgar_tucker_ode)",
            "timed_points": ref_points,
            "repeats": args.ref_repeats,
            "subset_times_s": ref_subset_times,
            "per_point_s": ref_per_point,
            "extrapolated_s": ref_extrapolated,
            "extrapolated_to_points": n,
            "nfev_median_per_point": statistics.median(ref_nfev),
            "max_abs_error_vs_reference": fib_error,
        },
        "reference": {
            "method": f"solve_ivp({REFERENCE_METHOD}) with fiberoripy's right-hand side",
            "rtol": REFERENCE_RTOL,
            "atol": REFERENCE_ATOL,
            "points": accuracy_points,
            "time_s": reference_time,
            "nfev_median_per_point": statistics.median(reference_nfev),
            "self_check_rk45_vs_reference_point0": reference_self_check,
        },
        "max_abs_difference_smcsim_vs_fiberoripy": smc_vs_fib,
        "speedup": speedup,
        "goal": {
            "seconds": EVOLVE_GOAL_SECONDS,
            "speedup": EVOLVE_GOAL_SPEEDUP,
            "evaluated": full_size,
            "time_met": bool(smc_median <= EVOLVE_GOAL_SECONDS) if full_size else None,
            "speedup_met": bool(speedup >= EVOLVE_GOAL_SPEEDUP) if full_size else None,
        },
    }


# --------------------------------------------------------------------------------------
# Machine facts and output


def machine_facts() -> dict:
    try:
        threading_layer = numba.threading_layer()
    except ValueError:  # no parallel kernel ran yet
        threading_layer = None
    return {
        "cpu_count": os.cpu_count(),
        "cpus_available": cores_available(),
        "cpu_model": cpu_model(),
        "numba_threads": numba.get_num_threads(),
        "numba_threading_layer": threading_layer,
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": {
            "smcsim": smcsim.__version__,
            "numpy": np.__version__,
            "numba": numba.__version__,
            "scipy": importlib.metadata.version("scipy"),
            "fiberoripy": importlib.metadata.version("fiberoripy"),
        },
    }


def goal_text(met: bool | None) -> str:
    return "n/a (not the full-size run)" if met is None else ("MET" if met else "NOT MET")


def report(results: dict) -> None:
    m = results["machine"]
    print(
        f"smcsim orientation benchmark, {results['date']}: {m['cpus_available']} CPUs "
        f"available ({m['cpu_count']} total, {m['cpu_model']}), numba {m['versions']['numba']} "
        f"with {m['numba_threads']} threads, numpy {m['versions']['numpy']}, "
        f"fiberoripy {m['versions']['fiberoripy']}. Medians over repeats, wall time."
    )
    load = m["load_average_1min"]
    if load["start"] is not None:
        print(
            f"1-min load average before the run: {load['start']:.2f}, after it (this "
            f"benchmark included): {load['end']:.2f}"
            + (
                " -- other processes were running, timings may be disturbed"
                if load["start"] > 0.5
                else ""
            )
        )
    c = results["closure"]
    smc, fib, one = c["smcsim"], c["fiberoripy"], c["smcsim_1_thread"]
    render(
        f"(a) IBOF closure, {c['tensors']:.0e} random tensors (warm-up call excluded from timing)",
        ["quantity", f"smcsim ({m['numba_threads']} numba threads)", "fiberoripy", "ratio"],
        [
            [
                "tensors/s",
                f"{smc['tensors_per_s']:.3e}",
                f"{fib['tensors_per_s']:.3e}",
                f"{c['speedup']:.0f}x",
            ],
            [
                "median time per call",
                f"{smc['median_s'] * 1e3:.2f} ms ({smc['repeats']} repeats)",
                f"{fib['median_s'] * 1e3:.1f} ms ({fib['repeats']} repeats)",
                "",
            ],
            [
                "tensors/s writing into out= (no allocation)",
                f"{c['smcsim_reused_output']['tensors_per_s']:.3e}",
                "",
                f"{c['smcsim_reused_output']['tensors_per_s'] / fib['tensors_per_s']:.0f}x",
            ],
            *(
                []
                if one is None
                else [
                    [
                        "tensors/s with 1 numba thread",
                        f"{one['tensors_per_s']:.3e} ({one['median_s'] * 1e3:.2f} ms)",
                        "",
                        f"{one['tensors_per_s'] / fib['tensors_per_s']:.0f}x",
                    ]
                ]
            ),
            ["max |A4_smcsim - A4_fiberoripy|", f"{c['max_abs_difference']:.2e}", "", ""],
            [
                f"goal >= {c['goal']['tensors_per_s']:.0e} tensors/s on 2 cores",
                f"{goal_text(c['goal']['met'])} (new output), "
                f"{goal_text(c['goal']['met_with_out'])} (out=)",
                "",
                f"(numba threads: {m['numba_threads']})",
            ],
        ],
    )
    e = results["evolve"]
    p, smc, fib, ref = e["problem"], e["smcsim"], e["fiberoripy"], e["reference"]
    forced = e["smcsim_all_threads"]
    print(
        f"\n(b) Folgar-Tucker, Ci = {p['Ci']:g}, IBOF closure, xi = {p['xi']:.4f}; simple shear "
        f"{p['shear_rate_per_s']:g}/s to strain {p['strain']:g}; {p['points']} points, "
        f"{p['output_times']} output times; rtol = {p['rtol']:g}, atol = {p['atol']:g} for both"
    )
    render(
        "(b) orientation evolution (warm-up call excluded from timing)",
        [
            "quantity",
            "smcsim (batched evolve, automatic threads)",
            "fiberoripy (RK45 per point)",
            "ratio",
        ],
        [
            [
                f"time for {p['points']} points",
                f"{smc['median_s']:.4f} s (measured, {smc['repeats']} repeats)",
                f"{fib['extrapolated_s']:.2f} s (EXTRAPOLATED from {fib['timed_points']} "
                f"points, {fib['repeats']} repeats)",
                f"speed-up {e['speedup']:.0f}x",
            ],
            [
                f"time for {p['points']} points, threads={forced['threads']} forced",
                f"{forced['median_s']:.4f} s (measured, {forced['repeats']} repeats)",
                "",
                f"speed-up {fib['extrapolated_s'] / forced['median_s']:.0f}x",
            ],
            [
                "time per point",
                f"{smc['per_point_s'] * 1e6:.1f} us",
                f"{fib['per_point_s'] * 1e3:.1f} ms (measured)",
                "",
            ],
            [
                f"max abs error of A vs reference ({ref['points']} points, all times)",
                f"{smc['max_abs_error_vs_reference']:.2e}",
                f"{fib['max_abs_error_vs_reference']:.2e}",
                "",
            ],
            [
                "steps / rate evaluations",
                f"{smc['accepted_steps']} accepted + {smc['rejected_steps']} rejected "
                f"(batch) / {smc['rate_evaluations']} batch evaluations",
                f"median {fib['nfev_median_per_point']:.0f} evaluations per point",
                "",
            ],
            [
                f"max |A_smcsim - A_fiberoripy| ({fib['timed_points']} points)",
                f"{e['max_abs_difference_smcsim_vs_fiberoripy']:.2e}",
                "",
                "",
            ],
            [
                f"goal <= {e['goal']['seconds']:g} s for 1000 points",
                goal_text(e["goal"]["time_met"]),
                "",
                "",
            ],
            [
                f"goal speed-up >= {e['goal']['speedup']:.0f}x",
                goal_text(e["goal"]["speedup_met"]),
                "",
                "",
            ],
        ],
    )
    print(
        f"\nreference: solve_ivp {REFERENCE_METHOD}, rtol = {ref['rtol']:g}, "
        f"atol = {ref['atol']:g}, fiberoripy right-hand side, {ref['points']} points in "
        f"{ref['time_s']:.1f} s; its own accuracy (vs RK45 at the same tolerances, point 0): "
        f"{ref['self_check_rk45_vs_reference_point0']:.1e}"
    )


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: 1e4 tensors, 100 points")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="output folder")
    parser.add_argument("--tensors", type=int, help="closure batch size (default 1e5)")
    parser.add_argument("--points", type=int, help="material points for (b) (default 1000)")
    parser.add_argument(
        "--ref-points", type=int, help="points fiberoripy integrates and is timed on (default 50)"
    )
    parser.add_argument(
        "--accuracy-points",
        type=int,
        help="points with a tight reference for the error columns (default 20)",
    )
    parser.add_argument("--rtol", type=float, default=1e-6, help="rtol for both codes")
    parser.add_argument("--atol", type=float, default=1e-8, help="atol for both codes")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats, smcsim")
    parser.add_argument("--ref-repeats", type=int, default=3, help="timed repeats, fiberoripy")
    parser.add_argument("--ci", type=float, default=0.01, help="Folgar-Tucker Ci")
    parser.add_argument("--rp", type=float, default=25.0, help="fiber aspect ratio (Cox -> xi)")
    parser.add_argument("--xi", type=float, help="shape factor (overrides --rp)")
    parser.add_argument("--shear-rate", type=float, default=1.0, help="shear rate in 1/s")
    parser.add_argument("--strain", type=float, default=50.0, help="final shear strain")
    parser.add_argument("--times", type=int, default=51, help="number of output times")
    parser.add_argument("--seed", type=int, default=20240601, help="random seed")
    parser.add_argument("--threads", type=int, help="numba threads (default: numba's default)")
    args = parser.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    for key, value in sizes.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    for key in ("tensors", "points", "ref_points", "accuracy_points", "repeats", "ref_repeats"):
        if getattr(args, key) < 1:
            parser.error(f"--{key.replace('_', '-')} must be >= 1")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    if args.threads is not None:
        numba.set_num_threads(args.threads)
    load_start = load_average()
    xi = float(args.xi) if args.xi is not None else float(shape_factor(cox_aspect_ratio(args.rp)))
    results = {
        "benchmark": "smcsim orientation (IBOF closure, Folgar-Tucker in simple shear)",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "quick": args.quick,
        "timer": "time.perf_counter, wall time; medians over repeats",
        "closure": bench_closure(args.tensors, args.repeats, args.ref_repeats, args.seed),
        "evolve": bench_evolve(args, xi),
    }
    results["machine"] = machine_facts()  # after the kernels ran (numba threading layer)
    results["machine"]["load_average_1min"] = {"start": load_start, "end": load_average()}
    report(results)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "orientation.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {path}")
    return results


if __name__ == "__main__":
    main()
