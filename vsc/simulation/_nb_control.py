"""The control laws and the plant derivative of vsc as numba functions.

These reproduce, on plain arrays and without Python calls, what the Python classes compute:

- :func:`nb_fl_law`: the exact linearization terms of
  :class:`vsc.control.linearization.Linearizer` (eqs. (18)–(21), (26)–(29)), the outer loop
  (35) of :func:`vsc.control.outer_loop.outer_loop` and the per-joint 2×2 solve of
  ``Linearizer.solve`` (law (23) static, (30) dynamic);
- :func:`nb_feedforward`: the Sec. III inverse dynamics of
  :func:`vsc.control.feedforward.compute_feedforward` (eqs. (10)–(16));
- :func:`nb_sampled_data_control`: the feedforwards (at t_j, t_j + T and t_j + 2T) and the
  law of :class:`vsc.control.SampledDataController` (:mod:`vsc.control._sampled_data_kernels`);
- :func:`nb_coupled_sampled_data_control`: the same feedforwards and the gain-scheduled law
  of :class:`vsc.control.CoupledSampledDataController` (:mod:`vsc.control._coupled_kernels`);
- :func:`nb_control`: one controller output, dispatched at compile time on the type of the
  controller's law bundle (``controller.compiled_law()``: feedback linearization, the
  open-loop feedforward, the motor PD of :class:`vsc.control.MotorPDController` or one of
  the two sampled-data laws), so numba compiles only the law a run uses;
- :func:`nb_closed_loop`: ẋ = F(x, κ(t, x)) of :meth:`vsc.model.VariableStiffnessArm.derivative`
  (link eq. (1) with friction, motor eq. (2), stiffness side eq. (17)) under one controller;
- :func:`nb_saturate`: the actuators' limits on u (torque and stiffness input).

The arguments travel in named bundles (numba namedtuples): :class:`ModelArrays` (one arm
model), :class:`Models` (plant and controller), :class:`ReferenceRows` and
:class:`Failure`. Failures are reported as a status code (``OK`` = 0, see the constants
below) with the offending joints in ``Failure.bad`` (0/1 per joint), numbers in
``Failure.info`` and a state in ``Failure.err_x``;
:mod:`vsc.simulation.compiled` turns them into the exceptions the Python classes raise.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.control._coupled_kernels import (
    CoupledSampledDataLaw,
    nb_coupled_law,
    nb_estimated_law,
)
from vsc.control._sampled_data_kernels import SampledDataLaw, nb_sampled_data_law
from vsc.control.baseline import MotorPDLaw, nb_motor_pd
from vsc.control.feedback_linearization import FeedbackLinearizationLaw
from vsc.control.feedforward import (
    FeedforwardLaw,
    nb_feedforward_inputs,
    nb_feedforward_rates,
    nb_feedforward_torque,
)
from vsc.control.linearization import SINGULAR_DECOUPLING as SINGULAR_DECOUPLING
from vsc.control.linearization import SINGULAR_STIFFNESS as SINGULAR_STIFFNESS
from vsc.control.linearization import nb_fl_solve, nb_fl_terms
from vsc.control.outer_loop import nb_outer_loop
from vsc.model import ModelArrays, nb_plant  # noqa: F401 - re-exported here
from vsc.simulation.actuation import clip_input
from vsc.stiffness.kernels import (
    any_flag,
    has_stiffness_input,
    is_linear_spring,
    joint_beta_gamma,
    joint_fg,
    joint_flag,
    joint_solve_slots,
)
from vsc.stiffness.registry import SLOTS_OK

#: The feedforward's tolerance on ∂(φ, σ)/∂(δ, s) (as in feedforward.py).
FEEDFORWARD_TOLERANCE = 1e-14

# Status codes.
OK = 0
# SINGULAR_DECOUPLING = 1: nb_fl_solve, 2×2 blocks (bad joints)
# SINGULAR_STIFFNESS = 2: nb_fl_solve without stiffness output: σ = 0 (bad joints)
STIFFNESS_RANGE = 3  # check_stiffness in compute_feedforward: info = [joint, σ, low, high]
UNREACHABLE = 4  # solve_slots: info = [joint, σ, low, φ]
FEEDFORWARD_SINGULAR = 5  # ∂(φ, σ)/∂(δ, s) singular (bad joints, err_x nominal state)
FEEDFORWARD_GAMMA = 6  # γ = 0 in the feedforward (bad joints, err_x nominal state)
DIVERGED = 7  # non-finite state after an RK4 step
BOUND = 8  # max |x| beyond the bound after an RK4 step (info[0] = max |x|)
NONFINITE_STAGE = 9  # an RK4 stage state is non-finite
NONFINITE_INPUT = 10  # the controller output is non-finite at a finite state (bad entries)
SCHEDULE_RANGE = 11  # a gain-scheduled law read outside its schedule: info = [t, start, end]


@njit(cache=True, error_model="numpy")
def _all_finite(x: np.ndarray) -> bool:
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True, error_model="numpy")
def _joint_fg_into(sp, i, s, delta, out):
    """Joint i's f, f′, f″, g, g′, g″, g‴ (the compiled stiffness kernel) into out[0:7, i]."""
    f0, f1, f2, g0, g1, g2, g3 = joint_fg(sp, i, s, delta)
    out[0, i] = f0
    out[1, i] = f1
    out[2, i] = f2
    out[3, i] = g0
    out[4, i] = g1
    out[5, i] = g2
    out[6, i] = g3


@njit(cache=True, error_model="numpy")
def nb_fl_law(model, x, qd, kd, Pq, Pk, stiffness_output, u, bad):
    """Feedback-linearizing input u = [τ; u_k] at state x, eqs. (23)/(30) with (35).

    Args:
        model: The controller's :class:`ModelArrays`.
        x: State ``(6n,)``.
        qd: q_d and derivatives 0..4 ``(5, n)``.
        kd: σ_d and derivatives 0..2 ``(3, n)``.
        Pq: Position gains ``(n, 4)`` of eq. (35).
        Pk: Stiffness gains ``(n, 2)`` of eq. (35).
        stiffness_output: False for constant stiffness (only q is linearized, u_k = 0).
        u: Output ``(2n,)``, written.
        bad: ``(n,)`` int, written: 1 for joints with a singular block.

    Returns:
        ``(status, ddq)``: ``OK``, ``SINGULAR_DECOUPLING`` or ``SINGULAR_STIFFNESS``, and
        the link acceleration q̈ at x (independent of u; the plant reuses it).
    """
    cm, sp, cB, cDm, Dl = model
    n = cB.shape[0]
    q = x[0:n]
    dq = x[n:2 * n]
    sv = np.empty((9, n))  # the stiffness values of nb_fl_terms
    for i in range(n):
        th = x[2 * n + i]
        s = x[4 * n + i]
        ds = x[5 * n + i]
        delta = q[i] - th
        _joint_fg_into(sp, i, s, delta, sv)
        b, gm = joint_beta_gamma(sp, i, delta, s, ds)
        sv[7, i] = b
        sv[8, i] = gm
    terms = np.empty((10, n))
    M = nb_fl_terms(cm, x, sv, cB, cDm, Dl, terms)
    ddq = terms[0]
    d3q = terms[1]
    sigma = terms[2]
    dsigma = terms[3]
    v = np.empty((2, n))
    v_q = v[0]
    v_k = v[1]
    nb_outer_loop(Pq, Pk, qd, kd, q, dq, ddq, d3q, sigma, dsigma, stiffness_output, v_q, v_k)
    status = nb_fl_solve(M, terms[4], terms[5], terms[6], terms[7], terms[8], terms[9], sv[8],
                         cB, v_q, v_k, stiffness_output, u, bad)
    return status, ddq


@njit(cache=True, error_model="numpy")
def nb_feedforward(model, qd, kd, k_low, k_high, ff, err_x, info, bad):
    """The Sec. III nominal motion and inputs for q_d (C⁴) and σ_d (C²), eqs. (10)–(16).

    Args:
        model: The controller's :class:`ModelArrays`.
        qd: q_d and derivatives 0..4 ``(5, n)``.
        kd: σ_d and derivatives 0..2 ``(3, n)`` (unused for constant stiffness and on a
            mixed arm's constant joints).
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end of the range ``(n,)`` [N m/rad] (``check_stiffness``).
        ff: Output ``(6, n)``: θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d.
        err_x: ``(6n,)``, written with the nominal state on a singular system.
        info: ``(4,)`` float, written on a range error.
        bad: ``(n,)`` int, written.

    Returns:
        The status: ``OK``, ``STIFFNESS_RANGE``, ``UNREACHABLE``, ``FEEDFORWARD_SINGULAR`` or
        ``FEEDFORWARD_GAMMA``.
    """
    cm, sp, cB, cDm, Dl = model
    n = cB.shape[0]
    q = qd[0]
    dq = qd[1]
    elastic = np.empty((3, n))
    nb_feedforward_torque(cm, qd, Dl, elastic)
    phi = elastic[0]
    theta = np.empty(n)
    s = np.empty(n)
    for i in range(n):
        bad[i] = 0
    stiffness_input = has_stiffness_input(sp)  # a bool, or per joint on a mixed arm
    if not any_flag(stiffness_input):
        for i in range(n):
            _, delta, s[i], _ = joint_solve_slots(sp, i, phi[i], kd[0, i])
            theta[i] = q[i] - delta
    else:
        for i in range(n):
            if not joint_flag(stiffness_input, i):
                continue  # a constant joint of a mixed arm: its σ is its own k
            sig = kd[0, i]
            if (not np.isfinite(sig)) or sig <= 0.0 or sig < k_low[i] or sig > k_high[i]:
                info[0] = i
                info[1] = sig
                info[2] = k_low[i]
                info[3] = k_high[i]
                return STIFFNESS_RANGE
        for i in range(n):
            st, delta, si, low = joint_solve_slots(sp, i, phi[i], kd[0, i])
            if st != SLOTS_OK:
                info[0] = i
                info[1] = kd[0, i]
                info[2] = low
                info[3] = phi[i]
                return UNREACHABLE
            theta[i] = q[i] - delta
            s[i] = si
    fg = np.empty((7, n))
    for i in range(n):
        _joint_fg_into(sp, i, s[i], q[i] - theta[i], fg)
    rates = np.empty((4, n))
    if nb_feedforward_rates(fg, elastic, kd, stiffness_input, rates, bad):
        for i in range(n):
            err_x[i] = q[i]
            err_x[n + i] = dq[i]
            err_x[2 * n + i] = theta[i]
            err_x[3 * n + i] = 0.0
            err_x[4 * n + i] = s[i]
            err_x[5 * n + i] = 0.0
        return FEEDFORWARD_SINGULAR
    beta_gamma = np.zeros((2, n))
    if any_flag(stiffness_input):
        for i in range(n):
            b, gm = joint_beta_gamma(sp, i, q[i] - theta[i], s[i], rates[1, i])
            beta_gamma[0, i] = b
            beta_gamma[1, i] = gm
    if nb_feedforward_inputs(qd, theta, s, rates, phi, beta_gamma, cB, cDm, stiffness_input,
                             ff, bad):
        for i in range(n):
            err_x[i] = q[i]
            err_x[n + i] = dq[i]
            err_x[2 * n + i] = ff[0, i]
            err_x[3 * n + i] = ff[1, i]
            err_x[4 * n + i] = s[i]
            err_x[5 * n + i] = rates[1, i]
        return FEEDFORWARD_GAMMA
    return OK


@njit(cache=True, error_model="numpy")
def nb_sampled_feedforwards(model, k_low, k_high, qd, kd, qd_next, kd_next, ff, err_x, info,
                            bad):
    """The Sec. III feedforward at t_j, t_j + T and t_j + 2T (both sampled-data laws).

    Args:
        model: The controller's :class:`ModelArrays`.
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad].
        qd: q_d and derivatives 0..4 at t_j ``(5, n)``.
        kd: σ_d and derivatives 0..2 at t_j ``(3, n)``.
        qd_next: The same at t_j + T and t_j + 2T ``(2, 5, n)``.
        kd_next: The same ``(2, 3, n)``.
        ff: ``(3, 6, n)``, written: :func:`nb_feedforward` at the three times (at t_j + 2T
            only the rows s_d, ṡ_d the laws read are certain to be filled).
        err_x: As in :func:`nb_feedforward`.
        info: As in :func:`nb_feedforward`.
        bad: As in :func:`nb_feedforward`.

    Returns:
        The status: ``OK`` or a failure code of :func:`nb_feedforward`.
    """
    n = model.cB.shape[0]
    status = nb_feedforward(model, qd, kd, k_low, k_high, ff[0], err_x, info, bad)
    if status != OK:
        return status
    status = nb_feedforward(model, qd_next[0], kd_next[0], k_low, k_high, ff[1], err_x, info,
                            bad)
    if status != OK:
        return status
    if any_flag(has_stiffness_input(model.stiffness)) and is_linear_spring(model.stiffness):
        # linear springs: s_d = σ_d and ṡ_d = σ̇_d (solve_slots), the only rows the laws
        # read at t_j + 2T
        for i in range(n):
            ff[2, 2, i] = kd_next[1, 0, i]
            ff[2, 3, i] = kd_next[1, 1, i]
        return OK
    return nb_feedforward(model, qd_next[1], kd_next[1], k_low, k_high, ff[2], err_x, info,
                          bad)


@njit(cache=True, error_model="numpy")
def nb_sampled_data_control(model, k_low, k_high, design, x, qd, kd, qd_next, kd_next,
                            integral, u, err_x, info, bad):
    """The held input of :class:`vsc.control.SampledDataController` at a sample t_j.

    Evaluates the Sec. III feedforward at t_j, t_j + T and t_j + 2T
    (:func:`nb_sampled_feedforwards`) and calls
    :func:`vsc.control._sampled_data_kernels.nb_sampled_data_law` (which advances the
    integrator states ``integral`` in place).

    Args:
        model: The controller's :class:`ModelArrays`.
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad].
        design: The controller's design array (period and δ-coefficients, see
            :mod:`vsc.control._sampled_data_kernels`).
        x: Measured state ``(6n,)``.
        qd: q_d and derivatives 0..4 at t_j ``(5, n)``.
        kd: σ_d and derivatives 0..2 at t_j ``(3, n)``.
        qd_next: The same at t_j + T and t_j + 2T ``(2, 5, n)``.
        kd_next: The same ``(2, 3, n)``.
        integral: The integrator states ``(n,)`` (advanced in place).
        u: Output ``(2n,)``.
        err_x: As in :func:`nb_feedforward`.
        info: As in :func:`nb_feedforward`.
        bad: As in :func:`nb_feedforward`.

    Returns:
        The status: ``OK`` or a failure code of :func:`nb_feedforward` (then ``u`` and
        ``integral`` are unchanged).
    """
    n = model.cB.shape[0]
    ff = np.empty((3, 6, n))
    status = nb_sampled_feedforwards(model, k_low, k_high, qd, kd, qd_next, kd_next, ff,
                                     err_x, info, bad)
    if status != OK:
        return status
    nb_sampled_data_law(model, design, x, qd, kd, qd_next[0], kd_next[0], ff[0], ff[1], ff[2],
                        integral, u)
    return OK


@njit(cache=True, error_model="numpy")
def nb_coupled_sampled_data_control(model, law, t, x, qd, kd, qd_next, kd_next, cstate, u,
                                    err_x, info, bad):
    """The held input of :class:`vsc.control.CoupledSampledDataController` at t_j = t.

    The feedforwards of :func:`nb_sampled_feedforwards` at the law's instant t_law, then
    :func:`vsc.control._coupled_kernels.nb_coupled_law` (gain schedule read at t_law,
    integrators advanced in place). With the law's estimator active
    (:class:`~vsc.control._observer_kernels.EstimatorLaw`: ``velocity = "none"`` or a
    delay d) the law runs inside :func:`vsc.control._coupled_kernels.nb_estimated_law`
    (observer, delay predictor) on the estimator's state, the tail of ``cstate``, and
    once started t_law = t + dT (the rows there are ``qd_next[d − 1]``, …).

    Args:
        model: The controller's :class:`ModelArrays`.
        law: Its :class:`~vsc.control._coupled_kernels.CoupledSampledDataLaw`.
        t: The sample time [s].
        x: The measured state ``(6n,)`` (rates NaN when observing).
        qd: q_d and derivatives 0..4 at t ``(5, n)``.
        kd: σ_d and derivatives 0..2 at t ``(3, n)``.
        qd_next: The same at t + iT, i = 1 … d + 2 ``(d + 2, 5, n)`` (the law's
            ``lookahead_steps``; i = 1, 2 without a delay).
        kd_next: The same ``(d + 2, 3, n)``.
        cstate: The controller's state (``law.state_size``): the integrators ``(n,)``,
            then the estimator's (advanced in place).
        u: Output ``(2n,)``.
        err_x: As in :func:`nb_feedforward`.
        info: As in :func:`nb_feedforward`; for ``SCHEDULE_RANGE`` [t, first, last time
            of the schedule].
        bad: As in :func:`nb_feedforward`.

    Returns:
        The status: ``OK``, a failure code of :func:`nb_feedforward` or ``SCHEDULE_RANGE``
        (t outside the law's gain schedule); on a failure ``u`` and ``cstate`` are
        unchanged.
    """
    n = model.cB.shape[0]
    est = law.estimator
    t_law = t
    q_now = qd
    k_now = kd
    q_ahead = qd_next[0:2]
    k_ahead = kd_next[0:2]
    if est.active and est.delay > 0 and cstate[cstate.shape[0] - 1] != 0.0:
        d = est.delay
        t_law = t + d * law.design[0]
        q_now = qd_next[d - 1]
        k_now = kd_next[d - 1]
        q_ahead = qd_next[d:d + 2]
        k_ahead = kd_next[d:d + 2]
    ff = np.empty((3, 6, n))
    status = nb_sampled_feedforwards(model, law.k_low, law.k_high, q_now, k_now, q_ahead,
                                     k_ahead, ff, err_x, info, bad)
    if status != OK:
        return status
    if est.active:
        ok = nb_estimated_law(law, model, t, t_law, x, q_now, q_ahead[0], ff[0], ff[1],
                              ff[2], cstate[0:n], cstate[n:], u)
    else:
        ok = nb_coupled_law(law, model.stiffness, t, x, q_now, q_ahead[0], ff[0], ff[1],
                            ff[2], cstate, u)
    if not ok:
        sched = law.schedule
        info[0] = t_law
        info[1] = sched.origin + sched.first * sched.step
        info[2] = sched.origin + (sched.first + sched.gains.shape[0] - 1) * sched.step
        info[3] = sched.step
        return SCHEDULE_RANGE
    return OK


class ReferenceRows(NamedTuple):
    """The reference rows one evaluation of a law reads (a numba namedtuple).

    Attributes:
        qd: q_d and derivatives 0..4 ``(5, n)`` [rad, rad/s, ...].
        kd: σ_d and derivatives 0..2 ``(3, n)`` [N m/rad, ...].
        qd_next: The q_d rows at t + T and t + 2T ``(2, 5, n)`` (read by the sampled-data
            laws only, T their period).
        kd_next: The σ_d rows at t + T and t + 2T ``(2, 3, n)`` (likewise).
        t: The time of the rows [s] (read by the gain-scheduled coupled sampled-data law
            only; the sampled loop's tables of rows hold the times ``(P,)`` here).
    """

    qd: np.ndarray
    kd: np.ndarray
    qd_next: np.ndarray
    kd_next: np.ndarray
    t: float = 0.0


class Failure(NamedTuple):
    """Where a compiled law reports a failure besides its status (a numba namedtuple).

    Attributes:
        err_x: ``(6n,)``: the state to report (the feedforward's nominal state).
        info: ``(4,)``: numbers of a range error (joint, σ, low, high or φ) or the bound.
        bad: ``(2n,)`` int64: 1 for the joints (or input entries) that failed.
    """

    err_x: np.ndarray
    info: np.ndarray
    bad: np.ndarray


class Models(NamedTuple):
    """The two models of a closed loop (a numba namedtuple).

    Attributes:
        plant: The simulated plant's :class:`ModelArrays` (the vector field F).
        controller: The controller's own :class:`ModelArrays` (the law κ).
        same: Whether both hold equal arrays (then the q̈ the law computed on the way is
            the plant's and is reused).
    """

    plant: ModelArrays
    controller: ModelArrays
    same: bool


def nb_control(law, model, x, refs, cstate, u, fail):  # pragma: no cover - numba only
    """One controller output u = κ(t, x) ``(2n,)`` (written into ``u``); numba only.

    The implementation is chosen by the type of ``law`` when numba compiles the caller
    (:func:`_nb_control_of`), so a run compiles only its own law.

    Args:
        law: The controller's bundle (``controller.compiled_law()``):
            :class:`~vsc.control.feedback_linearization.FeedbackLinearizationLaw`,
            :class:`~vsc.control.feedforward.FeedforwardLaw`,
            :class:`~vsc.control.baseline.MotorPDLaw`,
            :class:`~vsc.control._sampled_data_kernels.SampledDataLaw` or
            :class:`~vsc.control._coupled_kernels.CoupledSampledDataLaw`.
        model: The controller's own :class:`ModelArrays` (the law's model).
        x: State ``(6n,)``.
        refs: The :class:`ReferenceRows` at t.
        cstate: The controller's internal state (sampled data: the integrators ``(n,)``,
            and the coupled law's estimator state after them, ``law.state_size``;
            advanced in place at every call).
        u: Output ``(2n,)``.
        fail: The :class:`Failure` arrays, written on a failure.

    Returns:
        ``(status, has_ddq, ddq)``: when ``has_ddq`` the law computed q̈ at x on the way.
    """
    raise TypeError("nb_control is compiled code: call it from numba (nb_evaluate_law)")


def _feedback_linearization_control(law, model, x, refs, cstate, u, fail):
    """Law (23)/(30) with the outer loop (35) (:func:`nb_fl_law`)."""
    status, ddq = nb_fl_law(model, x, refs.qd, refs.kd, law.Pq, law.Pk,
                            law.stiffness_output, u, fail.bad)
    return status, True, ddq


def _feedforward_control(law, model, x, refs, cstate, u, fail):
    """The open-loop nominal input of Sec. III (:func:`nb_feedforward`)."""
    n = model.cB.shape[0]
    ff = np.empty((6, n))
    status = nb_feedforward(model, refs.qd, refs.kd, law.k_low, law.k_high, ff, fail.err_x,
                            fail.info, fail.bad)
    if status == OK:
        for i in range(n):
            u[i] = ff[4, i]
            u[n + i] = ff[5, i]
    return status, False, np.empty(0)


def _motor_pd_control(law, model, x, refs, cstate, u, fail):
    """The motor PD plus feedforward of :class:`vsc.control.MotorPDController`."""
    cm, sp, cB, cDm, Dl = model
    n = cB.shape[0]
    ff = np.empty((6, n))
    status = nb_feedforward(model, refs.qd, refs.kd, law.k_low, law.k_high, ff, fail.err_x,
                            fail.info, fail.bad)
    empty = np.empty(0)
    if status != OK:
        return status, False, empty
    stiffness_input = has_stiffness_input(sp)  # a bool, or per joint on a mixed arm
    gamma = np.zeros(n)
    if any_flag(stiffness_input):
        for i in range(n):
            th = x[2 * n + i]
            _, gamma[i] = joint_beta_gamma(sp, i, x[i] - th, x[4 * n + i], x[5 * n + i])
    nb_motor_pd(ff, x, law.kp, law.kv, law.ks, gamma, stiffness_input, u)
    return OK, False, empty


def _sampled_data_control(law, model, x, refs, cstate, u, fail):
    """The held input of the sampled-data law (:func:`nb_sampled_data_control`)."""
    status = nb_sampled_data_control(model, law.k_low, law.k_high, law.design, x, refs.qd,
                                     refs.kd, refs.qd_next, refs.kd_next, cstate, u,
                                     fail.err_x, fail.info, fail.bad)
    return status, False, np.empty(0)


def _coupled_sampled_data_control(law, model, x, refs, cstate, u, fail):
    """The held input of the coupled sampled-data law (:func:`nb_coupled_sampled_data_control`)."""
    status = nb_coupled_sampled_data_control(model, law, refs.t, x, refs.qd, refs.kd,
                                             refs.qd_next, refs.kd_next, cstate, u,
                                             fail.err_x, fail.info, fail.bad)
    return status, False, np.empty(0)


#: The compiled implementation of each law bundle class (read by :func:`_nb_control_of`).
LAWS = {
    FeedbackLinearizationLaw: _feedback_linearization_control,
    FeedforwardLaw: _feedforward_control,
    MotorPDLaw: _motor_pd_control,
    SampledDataLaw: _sampled_data_control,
    CoupledSampledDataLaw: _coupled_sampled_data_control,
}


@overload(nb_control, jit_options={"cache": True, "error_model": "numpy"})
def _nb_control_of(law, model, x, refs, cstate, u, fail):
    """The typing of :func:`nb_control` for numba: the implementation of ``law``'s class."""
    return LAWS.get(getattr(law, "instance_class", None))


@njit(cache=True, error_model="numpy")
def nb_evaluate_law(law, model, x, refs, cstate, u, fail):
    """:func:`nb_control` for Python callers; returns the status only."""
    return nb_control(law, model, x, refs, cstate, u, fail)[0]


#: The saturation law :func:`vsc.simulation.actuation.clip_input` under numba: u ←
#: clip(u, −u_max, u_max) in place, ``saturated`` ← |u| > u_max (the compiled loops' use).
nb_saturate = njit(cache=True, error_model="numpy")(clip_input)


@njit(cache=True, error_model="numpy")
def nb_closed_loop(law, models, x, refs, cstate, u_max, saturated, u, dx, fail):
    """Closed-loop ẋ = F(x, sat(κ(t, x))) into ``dx`` (and the applied u into ``u``).

    Args:
        law: The controller's law bundle (:func:`nb_control`).
        models: The :class:`Models`: the plant's arrays give the vector field F, the
            controller's the law κ (q̈ is reused when they are the same).
        x: State ``(6n,)``.
        refs: The :class:`ReferenceRows` at t.
        cstate: The controller's internal state (see :func:`nb_control`).
        u_max: The actuator limits ``(2n,)``: the law's output is saturated by
            :func:`nb_saturate` (flags in ``saturated``) before the plant takes it.
        saturated: ``(2n,)`` bool, written.
        u: The applied input ``(2n,)``, written.
        dx: ẋ ``(6n,)``, written.
        fail: The :class:`Failure` arrays.

    Returns:
        The status: ``OK``, a failure of the law, or ``NONFINITE_INPUT`` (with
        ``fail.bad`` marking the entries of u: the first n are τ) when u is not finite.
    """
    status, has_ddq, ddq = nb_control(law, models.controller, x, refs, cstate, u, fail)
    if status != OK:
        return status
    if not _all_finite(u):
        return NONFINITE_INPUT
    nb_saturate(u, u_max, saturated)
    nb_plant(models.plant, x, u, has_ddq and models.same, ddq, dx)
    return OK


def pack_model(model: ModelArrays) -> tuple[np.ndarray, np.ndarray]:
    """A :class:`ModelArrays` in two flat arrays (int, float), for Python callers.

    numba's dispatcher costs per argument (a CompiledModel alone is eight arrays), so the
    single-step entry point :func:`nb_control_packed` takes these two and unpacks views.

    The stiffness parameters (a NamedTuple whose class selects the kernels) are passed to
    :func:`nb_control_packed` beside the two arrays.

    Args:
        model: The controller's :class:`ModelArrays` (``CompiledSetup.models.controller``).

    Returns:
        ``(ints, floats)``: ``ints = [n, parent (n), revolute (n)]``; ``floats`` = the
        model's axis, rotation, translation, inertia, gravity (6), armature, then cB, cDm,
        Dl, each raveled in C order (the stiffness parameters travel beside them).
    """
    cm, sp, cB, cDm, Dl = model
    n = cB.shape[0]
    ints = np.concatenate([np.array([n]), cm.parent, cm.revolute]).astype(np.int64)
    floats = np.concatenate([np.ravel(a) for a in (
        cm.axis, cm.rotation, cm.translation, cm.inertia, cm.gravity, cm.armature, cB, cDm,
        Dl)]).astype(np.float64)
    return np.ascontiguousarray(ints), np.ascontiguousarray(floats)


@njit(cache=True, error_model="numpy")
def nb_control_packed(law, ints, floats, stiffness, x, qd, kd, qd_next, kd_next, cstate, out,
                      bad, t):
    """:func:`nb_control` with the model of :func:`pack_model` (one call, few arguments).

    Args:
        law: The controller's law bundle.
        ints: The int arrays of :func:`pack_model`.
        floats: Its float arrays.
        stiffness: The model's stiffness parameters (``ModelArrays.stiffness``).
        x: State ``(6n,)``.
        qd: q_d and derivatives 0..4 ``(5, n)``.
        kd: σ_d and derivatives 0..2 ``(3, n)``.
        qd_next: q_d at t + T and t + 2T ``(2, 5, n)`` (read by the sampled-data law only).
        kd_next: σ_d at t + T and t + 2T ``(2, 3, n)`` (likewise).
        cstate: The controller state (the sampled-data integrators, the coupled law's
            estimator state after them: ``law.state_size``; advanced).
        out: ``(8n + 4,)`` float, written: u ``(2n,)``, then err_x ``(6n,)``, then info
            ``(4,)`` (the :class:`Failure` arrays of :func:`nb_control`).
        bad: ``(2n,)`` int, written.
        t: The time of the rows [s] (read by the gain-scheduled law only).

    Returns:
        The status (``OK`` or a failure code of :func:`nb_control`).
    """
    n = ints[0]
    o = 0
    axis = floats[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    rotation = floats[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    translation = floats[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    inertia = floats[o:o + 36 * n].reshape((n, 6, 6))
    o += 36 * n
    gravity = floats[o:o + 6]
    o += 6
    armature = floats[o:o + n]
    o += n
    cB = floats[o:o + n]
    cDm = floats[o + n:o + 2 * n]
    Dl = floats[o + 2 * n:o + 3 * n]
    cm = (ints[1:1 + n], ints[1 + n:1 + 2 * n], axis, rotation, translation, inertia, gravity,
          armature)
    u = out[0:2 * n]
    fail = Failure(out[2 * n:8 * n], out[8 * n:8 * n + 4], bad)
    model = ModelArrays(cm, stiffness, cB, cDm, Dl)
    status, _, _ = nb_control(law, model, x, ReferenceRows(qd, kd, qd_next, kd_next, t),
                              cstate, u, fail)
    return status
