"""The law of :class:`vsc.control.coupled_sampled_data.CoupledSampledDataController` in numba.

One law, one place: these njit functions are the law. The Python class designs the gain
schedule (:mod:`vsc.control.coupled_design`, in Python: ``scipy``/Pinocchio), validates,
computes the Sec. III feedforward rows at t_j, t_j + T and t_j + 2T and calls this
module's :func:`nb_coupled_law` (or :func:`nb_estimated_law`) on them; the compiled loop
calls the same kernels through
:func:`vsc.simulation._nb_control.nb_coupled_sampled_data_control`, from its controller
dispatch (:func:`vsc.simulation._nb_control.nb_control`).

At a sample t_j, with the schedule's gains interpolated at t_j (:func:`nb_scheduled_gains`):

- τ = τ̄_d + μ − K [e − e*; w], τ̄_d = (τ_d(t_j) + τ_d(t_j + T))/2, (e*, μ) the offset
  map times the secant τ̇_d = (τ_d(t_j + T) − τ_d(t_j))/T, e = (q, q̇, θ, θ̇) − x_d(t_j);
- anti-windup (conditional integration): a joint whose |τ| exceeds its limit does not
  integrate its position error at this sample, the others do, w⁺ = w + T e_q;
- the stiffness loop: :func:`vsc.control._sampled_data_kernels.nb_stiffness_loop` (the
  per-joint design's, unchanged).

With ``[sensing] velocity = "none"`` or a delay, :func:`nb_estimated_law` runs the law
inside the state estimator of :mod:`vsc.control._observer_kernels` (observer correction,
prediction over the inputs already sent, the next prior), on the constants the bundle
carries (:class:`~vsc.control._observer_kernels.EstimatorLaw`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.control._observer_kernels import (
    GRID_TOLERANCE,
    EstimatorLaw,
    estimator_state_size,
    nb_estimate,
    nb_grid_point,
    nb_predict,
    nb_record,
)
from vsc.control._sampled_data_kernels import nb_stiffness_loop

__all__ = ["CoupledSampledDataLaw", "GainSchedule", "GRID_TOLERANCE", "nb_coupled_law",
           "nb_estimated_law", "nb_scheduled_gains"]



class GainSchedule(NamedTuple):
    """The designs of a stretch of the schedule's grid t_i = origin + i · step.

    Attributes:
        origin: t_0 of the grid [s] (the run's start).
        step: The grid's spacing [s].
        first: Index i of the first design held.
        gains: K at t_first, t_first+1, ... ``(G, n, 5n)`` (:class:`~vsc.control.
            coupled_design.ChainDesign`'s ``gain``).
        offsets: The offset maps there ``(G, 4n, n)``.
    """

    origin: float
    step: float
    first: int
    gains: np.ndarray
    offsets: np.ndarray

    @property
    def span(self) -> tuple[float, float]:
        """The times [s] the schedule can serve: its first and last grid points."""
        return (self.origin + self.first * self.step,
                self.origin + (self.first + self.gains.shape[0] - 1) * self.step)

    @staticmethod
    def grid_position(origin: float, step: float, t: float) -> tuple[int, float]:
        """The grid interval (index i, weight a ∈ [0, 1)) of t [s], as the kernel finds it.

        ``a`` is 0 within :data:`GRID_TOLERANCE` of t_i (then only design i is read).
        """
        i, a, _ = nb_grid_point.py_func(origin, step, 0, 0, float(t))  # the kernels' rule
        return i, a


class CoupledSampledDataLaw(NamedTuple):
    """The constants of the compiled coupled sampled-data law (a numba namedtuple).

    Attributes:
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad] (the feedforward's range check).
        design: ``(3,)``: the period T [s] and the stiffness loop's two δ-coefficients
            (:func:`vsc.control._sampled_data_kernels.nb_ackermann`).
        torque_max: The anti-windup's torque limits ``(n,)`` [N m] (inf: unlimited).
        schedule: The :class:`GainSchedule` of the run's span (with a delay d, to
            t_final + dT: the law acts d periods after the sample).
        estimator: The :class:`~vsc.control._observer_kernels.EstimatorLaw` (its
            ``active`` False: the law reads the measurement as it is).
    """

    k_low: np.ndarray
    k_high: np.ndarray
    design: np.ndarray
    torque_max: np.ndarray
    schedule: GainSchedule
    estimator: EstimatorLaw

    @property
    def lookahead(self) -> float:
        """The period T [s]: the law reads the references at t + T and t + 2T."""
        return float(self.design[0])

    @property
    def lookahead_steps(self) -> int:
        """Rows ahead the law reads, at t + iT, i = 1 … d + 2 (d the estimator's delay)."""
        return 2 + (int(self.estimator.delay) if self.estimator.active else 0)

    @property
    def state_size(self) -> int:
        """Entries of the controller's state in the loop.

        The integrators ``(n,)``, then the estimator's flat state
        (:mod:`vsc.control._observer_kernels`) if active.
        """
        n = self.torque_max.shape[0]
        if not self.estimator.active:
            return n
        return n + estimator_state_size(n, self.estimator.delay)


@njit(cache=True, error_model="numpy")
def nb_scheduled_gains(schedule, t, K, offset):  # pragma: no cover - compiled
    """K and the offset map at t [s], linear between the schedule's grid designs.

    With t = origin + (i + a) step (:meth:`GainSchedule.grid_position`):
    K = (1 − a) K_i + a K_{i+1}, and the same for the offset map.

    Args:
        schedule: The :class:`GainSchedule`.
        t: The sample time [s].
        K: ``(n, 5n)``, written.
        offset: ``(4n, n)``, written.

    Returns:
        Whether the schedule holds the designs t needs (else K, offset are unchanged).
    """
    j, a, ok = nb_grid_point(schedule.origin, schedule.step, schedule.first,
                             schedule.gains.shape[0], t)
    if not ok:
        return False
    interpolate = a > 0.0
    lo_K = schedule.gains[j]
    lo_off = schedule.offsets[j]
    if not interpolate:
        K[:, :] = lo_K
        offset[:, :] = lo_off
        return True
    hi_K = schedule.gains[j + 1]
    hi_off = schedule.offsets[j + 1]
    b = 1.0 - a
    for r_ in range(K.shape[0]):
        for c in range(K.shape[1]):
            K[r_, c] = b * lo_K[r_, c] + a * hi_K[r_, c]
    for r_ in range(offset.shape[0]):
        for c in range(offset.shape[1]):
            offset[r_, c] = b * lo_off[r_, c] + a * hi_off[r_, c]
    return True


@njit(cache=True, error_model="numpy")
def nb_coupled_law(law, sp, t, x, qd0, qd1, ff0, ff1, ff2, integral,
                   u):  # pragma: no cover - compiled
    """The held input u = [τ; u_k] at the sample t_j (the module doc), integrators in place.

    Args:
        law: The :class:`CoupledSampledDataLaw`.
        sp: The controller model's stiffness parameters (:mod:`vsc.stiffness.kernels`).
        t: The sample time t_j [s] (where the schedule is read).
        x: The state the law acts on ``(6n,)`` at t_j.
        qd0: q_d and derivatives 0..4 at t_j ``(5, n)``.
        qd1: The same at t_j + T.
        ff0: :func:`vsc.simulation._nb_control.nb_feedforward` output at t_j ``(6, n)``:
            θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d.
        ff1: The same at t_j + T.
        ff2: The same at t_j + 2T (only s_d, ṡ_d are read: the stiffness loop).
        integral: The integrators w ``(n,)`` [rad s]: read, then advanced (anti-windup).
        u: Output ``(2n,)``, written.

    Returns:
        False if the schedule does not cover t (then ``u`` and ``integral`` are unchanged).
    """
    n = qd0.shape[1]
    T = law.design[0]
    K = np.empty((n, 5 * n))
    offset = np.empty((4 * n, n))
    if not nb_scheduled_gains(law.schedule, t, K, offset):
        return False
    # the periodic offset (e*_q̇, e*_θ, e*_θ̇, μ) of the secant τ̇_d
    rate = np.empty(n)
    for i in range(n):
        rate[i] = (ff1[4, i] - ff0[4, i]) / T
    off = np.zeros(4 * n)
    for r in range(4 * n):
        acc = 0.0
        for c in range(n):
            acc += offset[r, c] * rate[c]
        off[r] = acc
    e = np.empty(5 * n)
    for i in range(n):
        e[i] = x[i] - qd0[0, i]
        e[n + i] = x[n + i] - qd0[1, i] - off[i]
        e[2 * n + i] = x[2 * n + i] - ff0[0, i] - off[n + i]
        e[3 * n + i] = x[3 * n + i] - ff0[1, i] - off[2 * n + i]
        e[4 * n + i] = integral[i]
    for i in range(n):
        acc = 0.0
        for c in range(5 * n):
            acc += K[i, c] * e[c]
        u[i] = 0.5 * (ff0[4, i] + ff1[4, i]) + off[3 * n + i] - acc
    # anti-windup (conditional integration): a joint whose torque is beyond its limit (the
    # actuator clips it) does not integrate its error this sample
    for i in range(n):
        if abs(u[i]) <= law.torque_max[i]:
            integral[i] += T * e[i]
    nb_stiffness_loop(sp, T, law.design[1:3], x, qd0, qd1, ff0, ff1, ff2, u)
    return True


@njit(cache=True, error_model="numpy")
def nb_estimated_law(law, model, t, t_law, measured, qd0, qd1, ff0, ff1, ff2, integral,
                     state, u):  # pragma: no cover - compiled
    """The input of a sample with the estimator: estimate, predict, the law, record.

    The steps of :mod:`vsc.control.observer` around :func:`nb_coupled_law`, each a kernel
    of :mod:`vsc.control._observer_kernels`: x̂_j (:func:`~vsc.control._observer_kernels.
    nb_estimate`), z carried over the inputs already sent (``nb_predict``), the law at
    (t_law, z), then the next prior and the delay line (``nb_record``).

    Args:
        law: The :class:`CoupledSampledDataLaw` (its ``estimator`` active).
        model: The controller's :class:`~vsc.simulation._nb_control.ModelArrays`.
        t: The sample time t_j [s] (where the observer gain is read).
        t_law: The law's instant [s]: t_j + dT once started (the flag of ``state``),
            t_j at the first sample.
        measured: The measured state ``(6n,)`` (rates NaN when observing).
        qd0: q_d and derivatives 0..4 at t_law ``(5, n)``.
        qd1: The same at t_law + T.
        ff0: The Sec. III feedforward rows at t_law ``(6, n)`` (θ_d, θ̇_d, s_d, ṡ_d, τ_d,
            u_k,d; with ``qd0`` the first sample's nominal state, read when t_law = t_j).
        ff1: The same at t_law + T.
        ff2: The same at t_law + 2T.
        integral: The law's integrators ``(n,)`` [rad s] (advanced).
        state: The estimator's flat state (updated).
        u: Output ``(2n,)``: the input computed for [t_law, t_law + T) (NaN where the
            model's integration left the finite numbers).

    Returns:
        False if a schedule does not cover t (observer) or t_law (law); then ``u``,
        ``integral`` and ``state`` are unchanged.
    """
    n = qd0.shape[1]
    n6 = 6 * n
    nominal = np.empty(n6)
    for i in range(n):
        nominal[i] = qd0[0, i]
        nominal[n + i] = qd0[1, i]
        nominal[2 * n + i] = ff0[0, i]
        nominal[3 * n + i] = ff0[1, i]
        nominal[4 * n + i] = ff0[2, i]
        nominal[5 * n + i] = ff0[3, i]
    est = law.estimator
    x_hat = np.empty(n6)
    if not nb_estimate(est, t, measured, nominal, state, x_hat):
        return False
    z = np.empty(n6)
    first = np.empty(n6)  # the model over [t_j, t_j+1): the prediction's first interval
    has_first = nb_predict(est, model, x_hat, state, z, first)
    if not nb_coupled_law(law, model.stiffness, t_law, z, qd0, qd1, ff0, ff1, ff2, integral,
                          u):
        return False
    nb_record(est, model, x_hat, u, state, first, has_first)  # its next prior
    return True
