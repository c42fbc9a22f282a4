"""Fixed-step RK4 and adaptive scipy integrators sampled on a fixed time grid.

Both families integrate ``dx/dt = f(t, x)`` from ``t0`` to ``t_final`` and return the state
at the sample instants ``t0, t0 + dt, t0 + 2 dt, ...`` (plus ``t_final`` when the span is not
a whole number of sample intervals). RK4 takes ``substeps`` equal steps inside every sample
interval; the scipy methods choose their own steps and are read at the samples through their
dense output.

After every RK4 step (and every scipy derivative evaluation) the state is checked for
non-finite entries, and optionally against a bound on ``max |x|``; a failure raises
:class:`~vsc.exceptions.SimulationDivergedError` with the last good time and state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp

from vsc._rk4 import Derivative, rk4_advance
from vsc.exceptions import ParameterError, SimulationDivergedError

#: The adaptive methods of :func:`scipy.integrate.solve_ivp` that vsc accepts.
SCIPY_METHODS: tuple[str, ...] = ("RK45", "DOP853", "Radau", "LSODA")

#: Every integrator name :func:`integrate` accepts.
METHODS: tuple[str, ...] = ("rk4",) + SCIPY_METHODS

SampleCallback = Callable[[int, float, np.ndarray], None]


class Trajectory(NamedTuple):
    """States sampled on a time grid.

    Attributes:
        t: Sample times in [s], shape ``(N,)``.
        x: States at those times, shape ``(N, m)``.
    """

    t: np.ndarray
    x: np.ndarray


def sample_grid(t0: float, t_final: float, dt: float) -> np.ndarray:
    """Return the sample instants ``t0 + i dt`` up to ``t_final``, with ``t_final`` last.

    Times are computed as ``t0 + i * dt`` (no accumulated round-off). If the span is not a
    whole number of intervals (to a relative tolerance of 1e-9), ``t_final`` is appended
    as a shorter last interval.

    Args:
        t0: Start time in [s].
        t_final: End time in [s], ``> t0``.
        dt: Sample interval in [s], ``> 0``.

    Returns:
        The sample times in [s], shape ``(N,)`` with ``N >= 2``.

    Raises:
        ParameterError: If ``dt <= 0`` or ``t_final <= t0`` (or either is not finite).
    """
    _check_span(t0, t_final)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ParameterError("dt", dt, "a finite sample interval > 0 s")
    span = t_final - t0
    ratio = span / dt
    whole = round(ratio)
    if abs(ratio - whole) <= 1e-9 * max(1.0, ratio):
        grid = t0 + dt * np.arange(whole + 1, dtype=float)
        grid[-1] = t_final
        return grid
    count = math.floor(ratio)
    grid = t0 + dt * np.arange(count + 1, dtype=float)
    return np.append(grid, t_final)


def integrate_rk4(f: Derivative, t0: float, x0: np.ndarray, t_final: float, dt: float,
                  substeps: int = 1, on_sample: SampleCallback | None = None,
                  bound: float | None = None) -> Trajectory:
    """Integrate ``dx/dt = f(t, x)`` with fixed-step RK4, sampled every ``dt``.

    Every sample interval of length ``dt`` is split into ``substeps`` equal RK4 steps, so
    the integration step is ``dt / substeps`` (a shorter last interval, when the span is
    not a multiple of ``dt``, is split into ``substeps`` shorter steps). The global error
    is O(step⁴).

    Args:
        f: The derivative ``f(t, x) -> dx/dt``, returning an ``(m,)`` array.
        t0: Start time in [s].
        x0: Initial state, shape ``(m,)``.
        t_final: End time in [s], ``> t0``.
        dt: Sample interval in [s], ``> 0``.
        substeps: RK4 steps per sample interval, ``>= 1``.
        on_sample: Optional ``on_sample(i, t, x)`` called at every sample, in order,
            including the initial one (``i = 0``).
        bound: Optional bound on ``max |x|``; exceeding it counts as divergence.

    Returns:
        The sampled :class:`Trajectory`.

    Raises:
        ParameterError: If ``dt``, ``substeps``, the span or ``bound`` is invalid.
        SimulationDivergedError: If the state becomes non-finite or exceeds ``bound``.
    """
    substeps = _check_substeps(substeps)
    _check_bound(bound)
    grid = sample_grid(t0, t_final, dt)
    x = np.array(x0, dtype=float, copy=True)
    out = np.empty((grid.size, x.size))
    out[0] = x
    if on_sample is not None:
        on_sample(0, float(grid[0]), x)
    for i in range(1, grid.size):
        t_start = float(grid[i - 1])
        x = rk4_advance(f, t_start, x, (float(grid[i]) - t_start) / substeps, substeps, bound)
        out[i] = x
        if on_sample is not None:
            on_sample(i, float(grid[i]), x)
    return Trajectory(grid, out)


class _NonFiniteDerivative(Exception):
    """Internal: a derivative evaluation returned non-finite values."""

    def __init__(self, t: float, x: np.ndarray):
        self.t = t
        self.x = np.array(x, dtype=float, copy=True)


def integrate_scipy(f: Derivative, t0: float, x0: np.ndarray, t_final: float, dt: float,
                    method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-10,
                    max_step: float = math.inf, on_sample: SampleCallback | None = None,
                    bound: float | None = None,
                    sample_times: np.ndarray | None = None) -> Trajectory:
    """Integrate ``dx/dt = f(t, x)`` with an adaptive scipy method, sampled every ``dt``.

    Uses :func:`scipy.integrate.solve_ivp` in one call over the whole span and reads the
    state at the sample instants from its dense output (``t_eval``).

    Args:
        f: The derivative ``f(t, x) -> dx/dt``, returning an ``(m,)`` array.
        t0: Start time in [s].
        x0: Initial state, shape ``(m,)``.
        t_final: End time in [s], ``> t0``.
        dt: Sample interval in [s], ``> 0`` (ignored when ``sample_times`` is given).
        method: One of :data:`SCIPY_METHODS`.
        rtol: Relative tolerance, ``> 0``.
        atol: Absolute tolerance (state units), ``> 0``.
        max_step: Largest step the method may take in [s].
        on_sample: Optional ``on_sample(i, t, x)`` called for every sample after the
            integration, in order.
        bound: Optional bound on ``max |x|``; crossing it counts as divergence.
        sample_times: Optional explicit increasing sample times in [s], first ``t0`` and
            last ``t_final``, instead of the regular grid.

    Returns:
        The sampled :class:`Trajectory`.

    Raises:
        ParameterError: If the method, tolerances, span or ``bound`` is invalid.
        SimulationDivergedError: If the solver fails, a derivative is non-finite or the
            state crosses ``bound``; carries the last time and state the solver reached.
    """
    if method not in SCIPY_METHODS:
        raise ParameterError("method", method, f"one of {list(SCIPY_METHODS)}")
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(name, value, "a finite tolerance > 0")
    if not max_step > 0.0:
        raise ParameterError("max_step", max_step, "> 0 s")
    _check_bound(bound)
    if sample_times is None:
        grid = sample_grid(t0, t_final, dt)
    else:
        _check_span(t0, t_final)
        grid = np.asarray(sample_times, dtype=float)
    x0 = np.array(x0, dtype=float, copy=True)

    def checked(t: float, x: np.ndarray) -> np.ndarray:
        dx = f(t, x)
        if not math.isfinite(dx.sum()):
            raise _NonFiniteDerivative(t, x)
        return dx

    events = None
    if bound is not None:
        def beyond(t: float, x: np.ndarray) -> float:
            return bound - np.abs(x).max()
        beyond.terminal = True
        beyond.direction = -1
        events = beyond

    try:
        sol = solve_ivp(checked, (float(grid[0]), float(grid[-1])), x0, method=method,
                        t_eval=grid, rtol=rtol, atol=atol, max_step=max_step, events=events)
    except _NonFiniteDerivative as exc:
        raise SimulationDivergedError(
            exc.t, exc.x, f"{method}: the derivative is non-finite here") from None
    if sol.status == 1:
        t_hit = float(sol.t_events[0][0])
        x_hit = sol.y_events[0][0]
        raise SimulationDivergedError(t_hit, x_hit, f"{method}: max |x| crossed the bound "
                                      f"{bound:.6g}")
    if sol.status != 0 or sol.t.size != grid.size:
        t_last = float(sol.t[-1]) if sol.t.size else float(grid[0])
        x_last = sol.y[:, -1] if sol.t.size else x0
        raise SimulationDivergedError(t_last, x_last, f"{method} failed: {sol.message}")
    out = np.ascontiguousarray(sol.y.T)
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise SimulationDivergedError(float(grid[i - 1]), out[i - 1],
                                      f"{method}: non-finite state at t = {grid[i]:.6g} s")
    if on_sample is not None:
        for i in range(grid.size):
            on_sample(i, float(grid[i]), out[i])
    return Trajectory(grid, out)


def integrate(f: Derivative, t0: float, x0: np.ndarray, t_final: float, dt: float,
              method: str = "rk4", substeps: int = 1, rtol: float = 1e-10,
              atol: float = 1e-10, on_sample: SampleCallback | None = None,
              bound: float | None = None) -> Trajectory:
    """Integrate with any method of :data:`METHODS`, sampled every ``dt``.

    Args:
        f: The derivative ``f(t, x) -> dx/dt``.
        t0: Start time in [s].
        x0: Initial state, shape ``(m,)``.
        t_final: End time in [s].
        dt: Sample interval in [s].
        method: ``"rk4"`` (fixed step ``dt / substeps``) or a scipy method.
        substeps: RK4 steps per sample interval (RK4 only).
        rtol: Relative tolerance (scipy methods only).
        atol: Absolute tolerance (scipy methods only).
        on_sample: Optional ``on_sample(i, t, x)`` called at every sample.
        bound: Optional bound on ``max |x|``.

    Returns:
        The sampled :class:`Trajectory`.

    Raises:
        ParameterError: If ``method`` is not one of :data:`METHODS` or an argument is invalid.
        SimulationDivergedError: If the integration diverges.
    """
    if method == "rk4":
        return integrate_rk4(f, t0, x0, t_final, dt, substeps, on_sample, bound)
    if method in SCIPY_METHODS:
        return integrate_scipy(f, t0, x0, t_final, dt, method, rtol, atol,
                               on_sample=on_sample, bound=bound)
    raise ParameterError("method", method, f"one of {list(METHODS)}")


def _check_span(t0: float, t_final: float) -> None:
    if not (math.isfinite(t0) and math.isfinite(t_final) and t_final > t0):
        raise ParameterError("t_final", t_final, f"a finite time > t0 = {t0!r} s")


def _check_substeps(substeps: int) -> int:
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ParameterError("substeps", substeps, "an integer >= 1")
    return int(substeps)


def _check_bound(bound: float | None) -> None:
    if bound is not None and not bound > 0.0:
        raise ParameterError("bound", bound, "None or a state bound > 0")


def on_grid(points: np.ndarray, grid: np.ndarray, tol: float) -> np.ndarray:
    """Boolean mask of the ``points`` within ``tol`` of some entry of the sorted ``grid``."""
    right = np.clip(np.searchsorted(grid, points), 1, grid.size - 1)
    left = right - 1
    return np.minimum(np.abs(points - grid[left]), np.abs(points - grid[right])) <= tol


class HoldGrid(NamedTuple):
    """The points of sampled mode, :func:`hold_grid` (both loops; a numba namedtuple).

    Attributes:
        points: Control and sample instants ``(P,)`` [s], merged and sorted.
        is_sample: ``(P,)`` bool: the state is logged there.
        is_control: ``(P,)`` bool: the controller runs there.
        counts: RK4 steps of each interval between two points ``(P - 1,)`` int64.
    """

    points: np.ndarray
    is_sample: np.ndarray
    is_control: np.ndarray
    counts: np.ndarray


def hold_grid(t0: float, t_final: float, control_period: float, samples: np.ndarray,
              step: float | None, sample_period: float | None = None) -> HoldGrid:
    """The merged control and sample instants of sampled mode and the RK4 steps between them.

    The control instants are :func:`sample_grid` ``(t0, t_final, control_period)``; a
    control and a sample instant closer than 1e-9 of the shorter period are one point.
    Each interval between two points gets ``max(1, ceil(length / step))`` RK4 steps (to
    1e-9 of a step), so it is integrated on its own with a whole number of steps. The
    Python loop and the compiled one both walk this grid.

    Args:
        t0: Start time in [s].
        t_final: End time in [s].
        control_period: Hold interval T in [s].
        samples: The sample times (:func:`sample_grid`) in [s].
        step: The longest RK4 step in [s] (None: a scipy method, one "step" per interval).
        sample_period: The nominal sample interval in [s] (default: the first interval of
            ``samples``).

    Returns:
        The :class:`HoldGrid`.
    """
    control_times = sample_grid(t0, t_final, control_period)
    nominal = float(samples[1] - samples[0]) if sample_period is None else sample_period
    tol = 1e-9 * min(control_period, nominal)
    points = np.sort(np.concatenate([control_times, samples]))
    points = points[np.concatenate([[True], np.diff(points) > tol])]
    if step is None:
        counts = np.ones(points.size - 1, dtype=np.int64)
    else:
        counts = np.maximum(1, np.ceil(np.diff(points) / step - 1e-9)).astype(np.int64)
    return HoldGrid(points, on_grid(points, samples, tol), on_grid(points, control_times, tol),
                    counts)
