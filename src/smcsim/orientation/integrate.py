"""Batched integration of orientation models in homogeneous flows.

:func:`evolve` advances a whole batch of material points at once with the explicit
Dormand-Prince 5(4) pair (Dormand & Prince 1980) and one adaptive step size for the
batch, chosen by the worst point's error estimate. The state is the symmetric
6-component form ``(A11, A22, A33, A23, A13, A12)``, so A stays exactly symmetric.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from smcsim._parallel import batch_threads
from smcsim.core import validate
from smcsim.orientation.closures import closure as get_closure
from smcsim.orientation.models import MODELS
from smcsim.tensors import check_orientation_tensor, from_sym6, to_sym6

__all__ = ["IntegrationStats", "evolve"]

# Dormand-Prince 5(4) tableau (Dormand & Prince 1980, J. Comput. Appl. Math. 6:19).
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_B5 = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_B4 = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
_E = _B5 - _B4


@dataclass
class IntegrationStats:
    """Counts of one :func:`evolve` call."""

    accepted_steps: int = 0
    rejected_steps: int = 0
    rate_evaluations: int = 0
    next_step: float = math.nan
    """The step size (s) the integrator would try next: pass it as ``first_step`` (and
    :attr:`next_rate` as ``first_rate``) to a call that continues from the last output,
    and the continued integration takes the same steps as one call over both time spans."""
    next_rate: np.ndarray | None = None
    """The rate ``dA/dt`` at the last output, ``(N, 6)`` in :func:`smcsim.tensors.to_sym6`
    order (the first stage of the next step)."""


def _velocity_gradient_function(
    L: np.ndarray | Callable[[float], np.ndarray], batch: tuple[int, ...]
) -> Callable[[float], np.ndarray]:
    """Return ``t -> L (N, 3, 3)`` contiguous, broadcast to the flattened batch."""
    n = int(np.prod(batch, dtype=int))

    def broadcast(value: np.ndarray) -> np.ndarray:
        value = validate.array_shape("L", np.asarray(value, dtype=float), (..., 3, 3))
        return np.ascontiguousarray(np.broadcast_to(value, (*batch, 3, 3)).reshape(n, 3, 3))

    if callable(L):
        return lambda t: broadcast(L(t))
    constant = broadcast(L)
    return lambda t: constant


def evolve(
    A0: np.ndarray,
    L: np.ndarray | Callable[[float], np.ndarray],
    t: np.ndarray,
    *,
    model: str,
    xi: float,
    closure: str | Callable[[np.ndarray], np.ndarray] = "ibof",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 1_000_000,
    threads: int | None = None,
    stats: IntegrationStats | None = None,
    first_step: float | None = None,
    first_rate: np.ndarray | None = None,
    orientation_tolerance: float = 1e-8,
    **params: float,
) -> np.ndarray:
    """Integrate ``dA/dt = rate(model, A, L(t))`` for a batch of initial states.

    Parameters
    ----------
    A0 : initial orientation tensors ``(..., 3, 3)`` at time ``t[0]`` (validated).
    L : velocity gradient in 1/s: ``(3, 3)`` or broadcastable to ``A0``, or a callable
        ``t -> (..., 3, 3)``.
    t : output times in s, 1D and non-decreasing; ``t[0]`` is the start time.
    model, xi, closure, **params : as for :func:`smcsim.orientation.rate`.
    rtol, atol : error control per component, ``|err| <= atol + rtol |A|`` in the RMS norm
        over the 6 components, for every point of the batch.
    max_steps : the integration stops with ``RuntimeError`` past this many steps.
    threads : numba threads for the kernels; ``None`` picks one thread per
        :data:`smcsim._parallel.POINTS_PER_THREAD` points (see there why).
    stats : an :class:`IntegrationStats` to fill with step counts and the next step size.
    first_step : the first step size tried (s); None: estimated (Hairer, Norsett & Wanner).
    first_rate : the rate at ``t[0]`` as ``stats.next_rate`` gives it, ``(N, 6)``; None:
        evaluated (a continued integration then costs one rate evaluation more).
    orientation_tolerance : tolerance of the checks of ``A0`` (symmetry, trace 1, smallest
        eigenvalue ``>= -tolerance``); a continuation from states that a closure drove
        slightly negative (IBOF: A_zz about -8e-5 in planar elongation) passes a larger one.

    Returns
    -------
    A at the times t, ``(len(t), ..., 3, 3)``.
    """
    spec = MODELS[model]
    values = spec.resolve(params)
    validate.in_range("xi", xi, lower=-1.0, upper=1.0)
    validate.positive("rtol", rtol)
    validate.positive("atol", atol)
    A0 = check_orientation_tensor(A0, name="A0", tol=orientation_tolerance)
    t = validate.increasing("t", t, "s", strict=False)
    if t.size == 0:
        raise validate.error("len(t)", 0, "no times", "at least one time")
    batch = A0.shape[:-2]
    velocity_gradient = _velocity_gradient_function(L, batch)
    closure_function = get_closure(closure) if isinstance(closure, str) else closure
    counts = stats if stats is not None else IntegrationStats()
    xi = float(xi)
    n_points = int(np.prod(batch, dtype=int))

    # registered closures write into one reused buffer instead of allocating per stage
    buffer = np.empty((n_points, 3, 3, 3, 3)) if isinstance(closure, str) else None

    def f(time: float, y: np.ndarray) -> np.ndarray:
        A = from_sym6(y)
        A4 = closure_function(A) if buffer is None else closure_function(A, out=buffer)
        counts.rate_evaluations += 1
        return to_sym6(spec.evaluate(A, A4, velocity_gradient(time), xi, **values))

    with batch_threads(n_points, threads):
        out = _dormand_prince(
            f,
            to_sym6(A0.reshape(-1, 3, 3)),
            t,
            rtol,
            atol,
            max_steps,
            counts,
            first_step,
            first_rate,
        )
    return from_sym6(out).reshape(t.size, *batch, 3, 3)


def _combine(weights: np.ndarray, stages: np.ndarray, count: int) -> np.ndarray:
    """``sum_j weights_j stages_j`` over the first ``count`` stages (zero weights skipped)."""
    total = np.zeros_like(stages[0])
    for j in range(count):
        if weights[j] != 0.0:
            total += weights[j] * stages[j]
    return total


def _dormand_prince(
    f, y, t, rtol, atol, max_steps, counts, first_step=None, first_rate=None
) -> np.ndarray:
    """Adaptive DP5(4) with one step size for the batch ``y (N, 6)``; returns (len(t), N, 6).

    A step is accepted when the largest per-point RMS norm of ``error / (atol + rtol |y|)``
    is at most 1; the step size follows ``0.9 norm^(-1/5)`` within [0.2, 5]. Steps are cut
    to land on the output times without shrinking the step size carried on; the step size
    carried on at the end is ``counts.next_step``.
    """
    out = np.empty((t.size, *y.shape))
    out[0] = y
    time = t[0]
    if first_rate is None:
        k_first = f(time, y)
    else:
        k_first = validate.array_shape("first_rate", first_rate, y.shape).astype(float)
    if first_step is None:
        h = _initial_step(f, time, y, k_first, rtol, atol, t[-1] - t[0])
    else:
        h = validate.positive("first_step", first_step, "s")
    stages = np.empty((7, *y.shape))
    steps = 0
    for index in range(1, t.size):
        target = t[index]
        while time < target:
            if steps >= max_steps:
                raise RuntimeError(
                    f"evolve: more than max_steps = {max_steps} steps before t = {target:g} s"
                )
            steps += 1
            step = min(h, target - time)
            last = step >= target - time
            stages[0] = k_first
            for s in range(1, 7):
                increment = _combine(_A[s], stages, s)
                stages[s] = f(time + _C[s] * step, y + step * increment)
            y_new = y + step * _combine(_B5, stages, 7)
            error = step * _combine(_E, stages, 7)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            norm = float(np.sqrt(np.mean((error / scale) ** 2, axis=-1)).max()) if y.size else 0.0
            factor = 5.0 if norm == 0.0 else min(5.0, max(0.2, 0.9 * norm**-0.2))
            if norm <= 1.0:
                time = target if last else time + step
                y = y_new
                k_first = stages[6].copy()
                counts.accepted_steps += 1
                if not last or step >= h:
                    h = step * factor
            else:
                counts.rejected_steps += 1
                h = step * factor
        out[index] = y
    counts.next_step, counts.next_rate = float(h), k_first.copy()
    return out


def _initial_step(f, time, y, k0, rtol, atol, span) -> float:
    """Starting step size of Hairer, Norsett & Wanner (Solving ODEs I, II.4)."""
    if span <= 0.0:
        return 1.0
    scale = atol + rtol * np.abs(y)
    d0 = float(np.sqrt(np.mean((y / scale) ** 2)))
    d1 = float(np.sqrt(np.mean((k0 / scale) ** 2)))
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, span)
    k1 = f(time + h0, y + h0 * k0)
    d2 = float(np.sqrt(np.mean(((k1 - k0) / scale) ** 2))) / h0
    if max(d1, d2) <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.2
    return min(100.0 * h0, h1, span)
