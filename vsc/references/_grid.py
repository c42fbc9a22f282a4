"""References evaluated at many times at once, for the compiled simulation.

:func:`grid_evaluator` turns a reference into a function ``times -> (T, order + 1, n)`` that
returns what ``[ref.evaluate(t, order) for t in times]`` returns, as one array. The
built-in kinds of :mod:`vsc.references` (constants, sinusoids, rest-to-rest polynomials,
state-variable filters, steps and the sums, scalings, stacks and sequences of them) are
evaluated vectorized over the times with the same closed forms, their constants computed
once; any other reference (a user subclass) is evaluated time by time through its own
``evaluate``. The compiled loop indexes these arrays, so the controller sees the exact
reference values (no interpolation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from vsc import references as R
from vsc.references import rest_to_rest_coefficients

Evaluator = Callable[[np.ndarray], np.ndarray]


def evaluate_on_grid(ref: Any, times: np.ndarray, order: int) -> np.ndarray:
    """Derivatives 0..order of ``ref`` at every time.

    Args:
        ref: A :class:`vsc.references.Reference`.
        times: Times in [s], shape ``(T,)``.
        order: Highest derivative (checked by the reference's smoothness).

    Returns:
        Array ``(T, order + 1, n)``: row ``[i, k]`` is the k-th derivative at ``times[i]``.

    Raises:
        ReferenceSmoothnessError: If ``order`` exceeds what ``ref`` has.
    """
    return grid_evaluator(ref, order)(np.ascontiguousarray(times, dtype=float))


def grid_evaluator(ref: Any, order: int) -> Evaluator:
    """A vectorized evaluator of ``ref``'s derivatives 0..order (see the module doc).

    Raises:
        ReferenceSmoothnessError: If ``order`` exceeds what ``ref`` has.
    """
    ref.evaluate(0.0, order)  # the reference's own argument and smoothness checks
    return _plan(ref, int(order))


def _plan(ref: Any, order: int) -> Evaluator:
    kind = type(ref)
    if kind is R.Sum:
        parts = [_plan(term, order) for term in ref.terms]

        def total(t: np.ndarray) -> np.ndarray:
            out = parts[0](t)
            for part in parts[1:]:
                out += part(t)
            return out
        return total
    if kind is R.Stack:
        parts = [_plan(c, order) for c in ref.components]
        return lambda t: np.concatenate([part(t) for part in parts], axis=2)
    if kind is R.Scaled:
        p = ref.describe()
        gain = np.asarray(p["gain"], dtype=float)
        offset = np.asarray(p["offset"], dtype=float)
        delay = float(p["delay"])
        inner = _plan(ref._ref, order)

        def scaled(t: np.ndarray) -> np.ndarray:
            out = inner(t - delay) * gain
            out[:, 0] += offset
            return out
        return scaled
    if kind is R.TimeScaled:
        factor = ref.factor
        powers = (factor ** -np.arange(order + 1, dtype=float))[None, :, None]
        inner = _plan(ref.reference, order)
        return lambda t: inner(t / factor) * powers
    if kind is R.Sequence:
        switch = np.asarray(ref.switch_times, dtype=float)
        parts = [_plan(segment, order) for segment in ref.segments]
        n = ref.n

        def sequence(t: np.ndarray) -> np.ndarray:
            out = np.empty((t.size, order + 1, n))
            which = np.searchsorted(switch, t, side="right")
            for i, part in enumerate(parts):
                mask = which == i
                if mask.any():
                    out[mask] = part(t[mask])
            return out
        return sequence
    if kind is R.Constant:
        value = np.asarray(ref.describe()["value"], dtype=float)

        def constant(t: np.ndarray) -> np.ndarray:
            out = np.zeros((t.size, order + 1, value.size))
            out[:, 0] = value
            return out
        return constant
    if kind is R.Sinusoid:
        return _sinusoid(ref, order)
    if kind is R.Polynomial:
        return _polynomial(ref, order)
    if kind is R.StateVariableFilter:
        return _filtered_steps(ref, order)
    if kind is R.Step:
        p = ref.describe()
        table = np.vstack([np.asarray(p["initial"], dtype=float)[None]]
                          + [np.asarray(v, dtype=float)[None] for _, v in p["steps"]])
        times = np.array([s for s, _ in p["steps"]], dtype=float)
        return lambda t: table[np.searchsorted(times, t, side="right")][:, None, :].copy()

    def generic(t: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, order + 1, ref.n))
        for i, ti in enumerate(t):
            out[i] = ref.evaluate(float(ti), order)
        return out
    return generic


def _sinusoid(ref: Any, order: int) -> Evaluator:
    """``offset + amplitude w^k sin(w t + phase + k π/2)``."""
    p = ref.describe()
    amplitude, phase, offset = (np.asarray(p[k], dtype=float)
                                for k in ("amplitude", "phase", "offset"))
    w = 2.0 * math.pi * np.asarray(p["frequency"], dtype=float)
    k = np.arange(order + 1)[:, None]
    gain = amplitude * w ** k  # (k, n)
    shift = k * (0.5 * math.pi)  # (k, 1)

    def sinusoid(t: np.ndarray) -> np.ndarray:
        arg = (w * t[:, None] + phase)[:, None, :] + shift
        out = gain * np.sin(arg)
        out[:, 0] += offset
        return out
    return sinusoid


def _polynomial(ref: Any, order: int) -> Evaluator:
    """Rest-to-rest polynomial start + (end − start) p((t − t0)/(t1 − t0))."""
    p = ref.describe()
    start = np.asarray(p["start"], dtype=float)
    end = np.asarray(p["end"], dtype=float)
    t0, t1, r = float(p["t0"]), float(p["t1"]), int(p["smoothness"])
    duration = t1 - t0
    deg = 2 * r + 1
    a = rest_to_rest_coefficients(r)
    D = np.zeros((deg + 1, deg + 1))
    for k in range(deg + 1):
        for j in range(deg + 1 - k):
            D[k, j] = a[j + k] * math.perm(j + k, k)
    DT = np.ascontiguousarray(D[: order + 1].T)
    powers = np.arange(deg + 1, dtype=float)
    scale = (duration ** -np.arange(deg + 1, dtype=float))[: order + 1]
    span = end - start

    def polynomial(t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, order + 1, start.size))
        out[:, 0] = np.where((t <= t0)[:, None], start, end)
        inside = (t > t0) & (t < t1)
        if inside.any():
            s = (t[inside] - t0) / duration
            shape = (s[:, None] ** powers @ DT) * scale
            block = shape[:, :, None] * span
            block[:, 0] += start
            out[inside] = block
        return out
    return polynomial


def _filtered_steps(ref: Any, order: int) -> Evaluator:
    """Superposition of Erlang step responses (see :mod:`vsc.references.filters`)."""
    p = ref.describe()
    m = int(p["order"])
    omega = np.asarray(p["bandwidth"], dtype=float)
    initial = np.asarray(p["initial"], dtype=float)
    n = initial.size
    step_times = np.array([s for s, _ in p["steps"]], dtype=float)
    values = np.array([np.asarray(v, dtype=float) for _, v in p["steps"]]).reshape(-1, n)
    previous = np.vstack([initial[None], values[:-1]]) if step_times.size else values
    delta = values - previous
    # h(τ) = 1 + e^(−x) Σ_j C[0, j] x^j, h^(k)(τ) = ω^k e^(−x) Σ_j C[k, j] x^j, x = ωτ.
    coef = np.zeros((m + 1, m))
    for j in range(m):
        coef[0, j] = -1.0 / math.factorial(j)
    for k in range(1, m + 1):
        for i in range(min(k - 1, m - 1) + 1):
            coef[k, m - 1 - i] = (math.comb(k - 1, i) * (-1.0) ** (k - 1 - i)
                                  / math.factorial(m - 1 - i))
    coefT = np.ascontiguousarray(coef[: order + 1].T)
    omega_pow = omega[None, :] ** np.arange(order + 1)[:, None]  # (k, n)
    powers = np.arange(m, dtype=float)

    def filtered(t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, order + 1, n))
        out[:, 0] = initial
        for step_time, jump in zip(step_times, delta):
            after = t >= step_time
            if not after.any():
                continue
            # e^(−x) underflows to exactly 0 long before x^(m−1) could overflow.
            x = np.minimum((t[after] - step_time)[:, None] * omega, 1e4)  # (T', n)
            poly = (x[..., None] ** powers) @ coefT  # (T', n, k)
            weight = jump * np.exp(-x)  # (T', n)
            contribution = np.swapaxes(weight[..., None] * poly, 1, 2) * omega_pow
            contribution[:, 0] += jump
            out[after] += contribution
        return out
    return filtered
