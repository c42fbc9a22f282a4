"""Time scaling: the smallest uniform slow-down that keeps the feedforward within the limits.

The paper's Sec. III remark (its ref. [18], Hollerbach 1984): a trajectory the actuators
cannot follow is traversed more slowly. Replacing q_d(t), σ_d(t) by q_d(t/λ), σ_d(t/λ)
(:class:`vsc.references.TimeScaled`) divides derivative k by λ^k; the Sec. III
feedforward τ_d, u_k,d (eqs. (10)–(16), :func:`vsc.simulation._nb_control.nb_feedforward`,
called here on the whole sample grid) then shrinks towards the static, gravity-holding
input. :func:`find_time_scale` finds, by doubling and then bisection on λ >= 1, the
smallest λ with ``max |τ_d| <= torque_max`` and ``max |u_k,d| <= stiffness_input_max`` on
the grid of the slowed run (its samples ``t0 + j T_s`` up to ``t0 + λ D``). The peak is
assumed to fall as λ grows (true when gravity and the static spring load do not dominate
the motion's dynamic part; the search checks every λ it returns).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.exceptions import ParameterError, TimeScalingError
from vsc.simulation import _nb_control as C

__all__ = ["MAX_TIME_SCALE", "TimeScale", "feedforward_peaks", "find_time_scale"]

#: The largest slow-down :func:`find_time_scale` tries.
MAX_TIME_SCALE: float = 100.0
#: Relative width of the final bisection bracket.
TOLERANCE: float = 1e-6
#: Grid rows evaluated at once (bounds the reference tables' memory).
_CHUNK = 20000


class TimeScale(NamedTuple):
    """The slow-down :func:`find_time_scale` chose.

    Attributes:
        factor: λ >= 1.
        peak_tau: max |τ_d| per joint at λ ``(n,)`` [N m].
        peak_u_k: max |u_k,d| per joint at λ ``(n,)`` (units of u_k).
        evaluations: Grid passes of the feedforward the search made.
    """

    factor: float
    peak_tau: np.ndarray
    peak_u_k: np.ndarray
    evaluations: int


@njit(cache=True, error_model="numpy")
def _nb_peaks(model, qd, kd, k_low, k_high, peaks, err_x, info, bad):  # pragma: no cover
    """Running max |τ_d|, |u_k,d| ``(2, n)`` of nb_feedforward over rows; (status, row)."""
    n = model.cB.shape[0]
    ff = np.empty((6, n))
    for j in range(qd.shape[0]):
        status = C.nb_feedforward(model, qd[j], kd[j], k_low, k_high, ff, err_x, info, bad)
        if status != C.OK:
            return status, j
        for i in range(n):
            peaks[0, i] = max(peaks[0, i], abs(ff[4, i]))
            peaks[1, i] = max(peaks[1, i], abs(ff[5, i]))
    return C.OK, -1


def feedforward_peaks(model: Any, q_ref: Any, k_ref: Any, times: np.ndarray,
                      factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The peaks max |τ_d|, max |u_k,d| per joint of the slowed Sec. III feedforward.

    Args:
        model: The controller's :class:`vsc.model.VariableStiffnessArm`.
        q_ref: The position reference (C⁴).
        k_ref: The stiffness reference (C²), or None for constant stiffness.
        times: Times of the slowed run [s] (its sample grid).
        factor: The slow-down λ (the references are evaluated at t/λ, derivative k
            divided by λ^k).

    Returns:
        ``(peak_tau, peak_u_k)``, ``(n,)`` each.

    Raises:
        StiffnessRangeError: If σ_d leaves the model's range.
        SingularDecouplingError: If the feedforward is singular somewhere.
    """
    from vsc.control._setup import _array, build_setup
    from vsc.references._grid import grid_evaluator
    from vsc.simulation.compiled import _failure, model_arrays

    n = int(model.n)
    arrays = model_arrays(model)
    low, high = model.stiffness.stiffness_range
    k_low, k_high = _array(low, n), _array(high, n)
    q_eval = grid_evaluator(q_ref, 4)
    k_eval = grid_evaluator(k_ref, 2) if k_ref is not None else None
    q_pow = (factor ** -np.arange(5, dtype=float))[None, :, None]
    k_pow = (factor ** -np.arange(3, dtype=float))[None, :, None]
    peaks = np.zeros((2, n))
    err_x, info, bad = np.zeros(6 * n), np.zeros(4), np.zeros(2 * n, dtype=np.int64)
    times = np.asarray(times, dtype=float)
    for start in range(0, times.size, _CHUNK):
        tau = times[start:start + _CHUNK] / factor
        qd = np.ascontiguousarray(q_eval(tau) * q_pow)
        kd = (np.ascontiguousarray(k_eval(tau) * k_pow) if k_eval is not None
              else np.ones((tau.size, 3, n)))
        status, row = _nb_peaks(arrays, qd, kd, k_low, k_high, peaks, err_x, info, bad)
        if status != C.OK:
            from vsc.control import FeedforwardController

            setup = build_setup(model, FeedforwardController(model, q_ref, k_ref))
            raise _failure(setup, model, status, float(times[start + row]), 0.0,
                           err_x.copy(), err_x, info, bad, None, False)
    return peaks[0].copy(), peaks[1].copy()


def find_time_scale(model: Any, q_ref: Any, k_ref: Any, duration: float,
                    sample_period: float, torque_max: Any, stiffness_input_max: Any = None,
                    t0: float = 0.0, cap: float = MAX_TIME_SCALE) -> TimeScale:
    """The smallest λ in [1, cap] whose slowed feedforward stays within the limits.

    Args:
        model: The controller's :class:`vsc.model.VariableStiffnessArm`.
        q_ref: The position reference.
        k_ref: The stiffness reference, or None (constant stiffness).
        duration: The original run's duration D [s] (the slowed run lasts λ D).
        sample_period: The run's sample interval [s] (the grid ``t0 + j T_s``).
        torque_max: |τ| limit [N m] (number or ``(n,)``; inf: unlimited).
        stiffness_input_max: |u_k| limit (number or ``(n,)``, None/inf: unlimited).
        t0: The run's start time [s] (the references are slowed about t = 0).
        cap: The largest λ tried.

    Returns:
        The :class:`TimeScale` (λ = 1 when the original already fits).

    Raises:
        ParameterError: If no limit is finite, or the periods are not positive.
        TimeScalingError: If even λ = cap exceeds a limit (e.g. gravity alone needs more
            torque than ``torque_max``).
    """
    from vsc.simulation.actuation import actuation_limits
    from vsc.simulation.integrators import sample_grid

    limits = actuation_limits(model, torque_max, stiffness_input_max)
    if not limits.limited:
        raise ParameterError("torque_max", torque_max, "a finite limit (time scaling slows "
                             "the references until the feedforward fits it)")
    for name, value in (("duration", duration), ("sample_period", sample_period)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(name, value, "a finite number > 0 [s]")
    count = [0]

    def peaks(factor: float) -> tuple[np.ndarray, np.ndarray]:
        count[0] += 1
        grid = sample_grid(t0, t0 + factor * duration, sample_period)
        return feedforward_peaks(model, q_ref, k_ref, grid, factor)

    def fits(p: tuple[np.ndarray, np.ndarray]) -> bool:
        return bool(np.all(p[0] <= limits.torque_max)
                    and np.all(p[1] <= limits.stiffness_input_max))

    best = peaks(1.0)
    if fits(best):
        return TimeScale(1.0, best[0], best[1], count[0])
    low, high = 1.0, 2.0
    while True:
        trial = peaks(min(high, cap))
        if fits(trial):
            high = min(high, cap)
            best = trial
            break
        if high >= cap:
            raise TimeScalingError(cap, limits.torque_max, trial[0],
                                   limits.stiffness_input_max, trial[1])
        low, high = high, 2.0 * high
    while high / low - 1.0 > TOLERANCE:
        middle = math.sqrt(low * high)
        trial = peaks(middle)
        if fits(trial):
            high, best = middle, trial
        else:
            low = middle
    return TimeScale(high, best[0], best[1], count[0])
