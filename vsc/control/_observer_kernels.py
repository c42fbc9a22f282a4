"""The state estimator of the coupled sampled-data law in numba (:mod:`vsc.control.observer`).

One law, one place: these njit functions are the estimator's steps. The Python
:class:`vsc.control.observer.StateEstimator` calls them one by one (its ``estimate``,
``predict``, ``record``), :class:`vsc.control.CoupledSampledDataController` calls
:func:`vsc.control._coupled_kernels.nb_estimated_law` (the three steps around the law of
:func:`vsc.control._coupled_kernels.nb_coupled_law`) from ``__call__``, and the compiled
loop calls the same ``nb_estimated_law`` from its controller dispatch
(:func:`vsc.simulation._nb_control.nb_control`), so both backends run the same code.

The controller's model is integrated on its compiled arrays
(:class:`vsc.simulation._nb_control.ModelArrays` of ``controller.plant``, which may differ
from the simulated plant's) by :func:`vsc.model.nb_rk4_held`, the compiled loop's RK4 of
the held input. The observer gain L(t) is read from an :class:`ObserverSchedule`, the
designs of :func:`vsc.control.observer.design_observer` at the law's grid points,
interpolated linearly between them (the rule of
:meth:`vsc.control._coupled_kernels.GainSchedule.grid_position`).

The estimator's state is one flat array ``(6n + 2n d + 1,)``: the prior x̂⁻ of the next
sample ``(6n,)``, the d inputs already sent, oldest first ``(d, 2n)`` (the delay line: a
shift register, each sample drops the oldest, the input now applied, and appends the one
just computed), and a flag (1.0 once the first sample has been taken).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.model import nb_rk4_held

__all__ = ["EstimatorLaw", "GRID_TOLERANCE", "ObserverSchedule", "estimator_state_size",
           "nb_estimate", "nb_grid_point", "nb_observer_gain", "nb_predict", "nb_record"]

#: A time within this fraction of a grid step of a grid point reads that point alone (no
#: interpolation with the next one): the grid rule of both schedules (the observer's here,
#: the law's :class:`vsc.control._coupled_kernels.GainSchedule`), :func:`nb_grid_point`.
GRID_TOLERANCE = 1e-9


class ObserverSchedule(NamedTuple):
    """The observer gains of a stretch of the law's grid t_i = origin + i · step.

    Attributes:
        origin: t_0 of the grid [s] (the run's start).
        step: The grid's spacing [s].
        first: Index i of the first gain held.
        gains: L at t_first, t_first+1, ... ``(G, 6n, 3n)`` [1, 1/s] (G = 0: no
            observer, the velocities are measured).
    """

    origin: float
    step: float
    first: int
    gains: np.ndarray

    @property
    def span(self) -> tuple[float, float]:
        """The times [s] the schedule can serve: its first and last grid points."""
        return (self.origin + self.first * self.step,
                self.origin + (self.first + self.gains.shape[0] - 1) * self.step)


class EstimatorLaw(NamedTuple):
    """The constants of the compiled estimator (a numba namedtuple of the law bundle).

    Attributes:
        active: Whether the law runs the estimator (``velocity = "none"`` or a delay).
        observe: Whether the velocities are estimated (``velocity = "none"``): the
            measurement's rates are not read.
        delay: d, whole periods between a measurement and the input it gives.
        substeps: RK4 steps of the model per interval.
        period: The hold interval T [s].
        u_max: The actuator's limits ``(2n,)`` [N m, stiffness input] (inf: none): the
            inputs the model is carried over are the computed ones clipped to them.
        schedule: The :class:`ObserverSchedule` (read only if ``observe``).
    """

    active: bool
    observe: bool
    delay: int
    substeps: int
    period: float
    u_max: np.ndarray
    schedule: ObserverSchedule


def estimator_state_size(n: int, delay: int) -> int:
    """Entries of the estimator's flat state: prior (6n), sent inputs (2n d), the flag."""
    return 6 * n + 2 * n * int(delay) + 1


@njit(cache=True, error_model="numpy")
def nb_grid_point(origin, step, first, count, t):  # pragma: no cover - compiled
    """Where t [s] falls on a schedule's grid t_i = origin + i · step (i from ``first``).

    Args:
        origin: t_0 [s].
        step: The spacing [s].
        first: Index of the first grid point held.
        count: Grid points held.
        t: The time [s].

    Returns:
        ``(j, a, ok)``: t = t_(first + j) + a · step, a = 0 within :data:`GRID_TOLERANCE`
        of the grid point (then only point j is read, else j and j + 1), and whether the
        points t needs are held.
    """
    r = (t - origin) / step
    i = math.floor(r + GRID_TOLERANCE)
    a = max(0.0, r - i)
    if a < GRID_TOLERANCE:
        a = 0.0
    j = i - first
    ok = not (j < 0 or j >= count or (a > 0.0 and j + 1 >= count))
    return j, a, ok


@njit(cache=True, error_model="numpy")
def nb_observer_gain(schedule, t, L):  # pragma: no cover - compiled
    """L(t) ``(6n, 3n)``, linear between the schedule's grid gains (written into ``L``).

    With t = origin + (i + a) step: L = (1 − a) L_i + a L_{i+1} (L_i alone when a is
    within :data:`GRID_TOLERANCE` of 0).

    Returns:
        Whether the schedule holds the gains t needs (else ``L`` is unchanged).
    """
    j, a, ok = nb_grid_point(schedule.origin, schedule.step, schedule.first,
                             schedule.gains.shape[0], t)
    if not ok:
        return False
    interpolate = a > 0.0
    lo = schedule.gains[j]
    if not interpolate:
        L[:, :] = lo
        return True
    hi = schedule.gains[j + 1]
    b = 1.0 - a
    for r_ in range(L.shape[0]):
        for c in range(L.shape[1]):
            L[r_, c] = b * lo[r_, c] + a * hi[r_, c]
    return True


@njit(cache=True, error_model="numpy")
def _position_index(k, n):  # pragma: no cover - compiled
    """The state index of the k-th measured position (q, θ, s: blocks 0, 2, 4)."""
    return 2 * (k // n) * n + k % n


@njit(cache=True, error_model="numpy")
def nb_estimate(est, t, measured, nominal, state, out):  # pragma: no cover - compiled
    """Step 2 of :mod:`vsc.control.observer`: x̂_j at the sample t_j [s] into ``out``.

    Args:
        est: The :class:`EstimatorLaw`.
        t: The sample time [s] (where L is read).
        measured: The measured state ``(6n,)`` (when observing only q, θ, s are read).
        nominal: x_d(t_j) ``(6n,)``: the first sample's rates when observing.
        state: The estimator's flat state (the prior, the flag).
        out: ``(6n,)``, written.

    Returns:
        False if the observer's schedule does not cover t (``out`` then undefined).
    """
    n6 = measured.shape[0]
    n = n6 // 6
    if not est.observe:
        out[:] = measured
        return True
    if state[state.shape[0] - 1] == 0.0:  # the first sample: the measured positions
        out[:] = nominal
        for k in range(3 * n):
            p = _position_index(k, n)
            out[p] = measured[p]
        return True
    L = np.empty((n6, 3 * n))
    if not nb_observer_gain(est.schedule, t, L):
        return False
    innovation = np.empty(3 * n)
    for k in range(3 * n):
        p = _position_index(k, n)
        innovation[k] = measured[p] - state[p]
    for r in range(n6):
        acc = 0.0
        for k in range(3 * n):
            acc += L[r, k] * innovation[k]
        out[r] = state[r] + acc
    return True


@njit(cache=True, error_model="numpy")
def nb_predict(est, model, x_hat, state, out, first):  # pragma: no cover - compiled
    """Step 3: z, x̂_j carried over the d inputs already sent (none before the first sample).

    The first of those intervals, F(x̂_j, u_applied) under the input the actuator holds
    over [t_j, t_{j+1}), is also the next prior (step 1): it is kept in ``first`` for
    :func:`nb_record` (each interval of the model is integrated once).

    Args:
        est: The :class:`EstimatorLaw`.
        model: The controller's :class:`~vsc.simulation._nb_control.ModelArrays`.
        x_hat: The estimate x̂_j ``(6n,)``.
        state: The estimator's flat state (the sent inputs, the flag).
        out: ``(6n,)``, written (may be ``x_hat``).
        first: ``(6n,)``, written when the return value is True.

    Returns:
        Whether ``first`` holds F(x̂_j, u_applied) (started, d >= 1).

    A model that leaves the finite numbers gives NaN in ``out`` and ``first`` (the law's
    input is then non-finite: a divergence, as the loops report it).
    """
    n6 = x_hat.shape[0]
    m = n6 // 3
    out[:] = x_hat
    if state[state.shape[0] - 1] == 0.0 or est.delay == 0:
        return False
    h = est.period / est.substeps
    for i in range(est.delay):
        sent = state[n6 + i * m:n6 + (i + 1) * m]
        if not nb_rk4_held(model, out, sent, h, est.substeps, out):
            out[:] = np.nan
            first[:] = np.nan
            return True
        if i == 0:
            first[:] = out
    return True


@njit(cache=True, error_model="numpy")
def nb_record(est, model, x_hat, u, state, first, has_first):  # pragma: no cover - compiled
    """Steps 1 and 3 after the law: the next prior and the inputs sent, in ``state``.

    The input just computed is clipped to ``est.u_max`` (as the actuator clips it); the
    first one fills the whole delay line (it acts at once and over the first d periods).
    The input applied over [t_j, t_{j+1}) (the oldest sent one, or the new one without
    delay) carries x̂_j to the prior x̂⁻_{j+1} = F(x̂_j, u_applied), or that prior is
    ``first`` when :func:`nb_predict` computed it (``has_first``).

    Args:
        est: The :class:`EstimatorLaw`.
        model: The controller's :class:`~vsc.simulation._nb_control.ModelArrays`.
        x_hat: The estimate x̂_j ``(6n,)``.
        u: The input just computed ``(2n,)`` (not modified).
        state: The estimator's flat state, updated (a prior that left the finite
            numbers is NaN: the next sample's input is non-finite).
        first: F(x̂_j, u_applied) ``(6n,)`` from :func:`nb_predict` (read if
            ``has_first``).
        has_first: :func:`nb_predict`'s return value on this sample (False: integrate).
    """
    n6 = x_hat.shape[0]
    m = n6 // 3
    d = est.delay
    last = state.shape[0] - 1
    clipped = np.empty(m)
    for e in range(m):
        v = u[e]
        lim = est.u_max[e]
        if v > lim:
            v = lim
        elif v < -lim:
            v = -lim
        clipped[e] = v
    reuse = has_first and d > 0 and state[last] != 0.0
    if state[last] == 0.0:
        for i in range(d):
            for e in range(m):
                state[n6 + i * m + e] = clipped[e]
        state[last] = 1.0
    applied = clipped.copy()
    if d > 0:
        for e in range(m):
            applied[e] = state[n6 + e]
        for i in range(d - 1):
            for e in range(m):
                state[n6 + i * m + e] = state[n6 + (i + 1) * m + e]
        for e in range(m):
            state[n6 + (d - 1) * m + e] = clipped[e]
    if reuse:
        for e in range(n6):
            state[e] = first[e]
        return
    prior = np.empty(n6)
    if not nb_rk4_held(model, x_hat, applied, est.period / est.substeps, est.substeps,
                       prior):
        prior[:] = np.nan
    for e in range(n6):
        state[e] = prior[e]
