"""The compiled loop's dispatch of the control laws, and the plant derivative under one.

The laws' kernels live in their own files of :mod:`vsc.control`; this module calls them:

- :func:`nb_fl_law`: the exact linearization terms of
  :class:`vsc.control.linearization.Linearizer` (eqs. (18)–(21), (26)–(29)), the outer loop
  (35) of :func:`vsc.control.outer_loop.outer_loop` and the per-joint 2×2 solve of
  ``Linearizer.solve`` (law (23) static, (30) dynamic);
- the Sec. III feedforward :func:`vsc.control.feedforward.nb_feedforward` and the
  sampled-data law :func:`vsc.control._sampled_data_kernels.nb_sampled_data_control`
  (imported here, with the status codes of :mod:`vsc.control._status`);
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
:class:`Failure`. Failures are reported as a status code (``OK`` = 0, the codes of
:mod:`vsc.control._status`) with the offending joints in ``Failure.bad`` (0/1 per joint),
numbers in ``Failure.info`` and a state in ``Failure.err_x``;
:func:`vsc.control._status_errors.kernel_error` turns them into the exceptions the Python
classes raise.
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
from vsc.control._sampled_data_kernels import (
    SampledDataLaw,
    nb_sampled_data_control,
    nb_sampled_feedforwards,
)
from vsc.control._setup import Models as Models  # re-exported: C.Models
from vsc.control._status import BOUND as BOUND  # re-exported: C.OK, C.DIVERGED, ...
from vsc.control._status import DIVERGED as DIVERGED
from vsc.control._status import FEEDFORWARD_GAMMA as FEEDFORWARD_GAMMA
from vsc.control._status import FEEDFORWARD_SINGULAR as FEEDFORWARD_SINGULAR
from vsc.control._status import NONFINITE_INPUT as NONFINITE_INPUT
from vsc.control._status import NONFINITE_STAGE as NONFINITE_STAGE
from vsc.control._status import OK as OK
from vsc.control._status import SCHEDULE_RANGE as SCHEDULE_RANGE
from vsc.control._status import STIFFNESS_RANGE as STIFFNESS_RANGE
from vsc.control._status import UNREACHABLE as UNREACHABLE
from vsc.control.baseline import MotorPDLaw, nb_motor_pd
from vsc.control.feedback_linearization import FeedbackLinearizationLaw
from vsc.control.feedforward import (
    FeedforwardLaw,
    nb_feedforward,
)
from vsc.control.linearization import SINGULAR_DECOUPLING as SINGULAR_DECOUPLING
from vsc.control.linearization import SINGULAR_STIFFNESS as SINGULAR_STIFFNESS
from vsc.control.linearization import nb_fl_solve, nb_fl_terms, nb_fl_terms_rigid
from vsc.control.outer_loop import nb_outer_loop
from vsc.model import ModelArrays, nb_plant  # noqa: F401 - re-exported here
from vsc.simulation.actuation import clip_input
from vsc.stiffness.kernels import (
    any_flag,
    any_rigid,
    has_stiffness_input,
    joint_beta_gamma,
    joint_partition,
    joint_rigid,
    stiffness_values_into,
)


@njit(cache=True, error_model="numpy")
def _all_finite(x: np.ndarray) -> bool:
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True, error_model="numpy")
def nb_fl_law(model, x, qd, kd, Pq, Pk, Pr, stiffness_output, u, bad):
    """Feedback-linearizing input u = [τ; u_k] at state x, eqs. (23)/(30) with (35).

    Args:
        model: The controller's :class:`ModelArrays`.
        x: State ``(6n,)``.
        qd: q_d and derivatives 0..4 ``(5, n)``.
        kd: σ_d and derivatives 0..2 ``(3, n)``.
        Pq: Position gains ``(n, 4)`` of eq. (35).
        Pk: Stiffness gains ``(n, 2)`` of eq. (35).
        Pr: Rigid joints' gains [K_p, K_d] ``(n, 2)`` (read on rigid joints only).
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
    sv = np.empty((9, n))  # the stiffness values of nb_fl_terms (rigid columns 0)
    stiffness_values_into(sp, x, sv)
    terms = np.empty((10, n))
    rigid = any_rigid(sp)
    v = np.empty((2, n))
    v_q = v[0]
    v_k = v[1]
    if rigid:  # mixed relative degrees (nb_fl_terms_rigid): v_r = q̈_d + K_d ė + K_p e
        order, ne = joint_partition(sp)  # the table's constant index sets
        motion = np.empty((4, n))  # v_r, v̇_r, v̈_r, then τ_r
        for c in range(ne, n):
            i = order[c]
            kp, kv = Pr[i, 0], Pr[i, 1]
            e, de = qd[0, i] - q[i], qd[1, i] - dq[i]
            vi = qd[2, i] + kv * de + kp * e
            dv = qd[3, i] + kv * (qd[2, i] - vi) + kp * de
            motion[0, i] = vi
            motion[1, i] = dv
            motion[2, i] = qd[4, i] + kv * (qd[3, i] - dv) + kp * (qd[2, i] - vi)
        tau_r = motion[3]
        M = nb_fl_terms_rigid(cm, x, sv, cB, cDm, Dl, order, ne, motion[0:3], terms, tau_r)
        # the outer loop and the solve on the spring rows only (r0 holds the rigid motion)
        nb_outer_loop(Pq, Pk, qd, kd, q, dq, terms[0], terms[1], terms[2], terms[3],
                      stiffness_output, v_q, v_k, order[:ne])
        status = nb_fl_solve(M, terms[4], terms[5], terms[6], terms[7], terms[8], terms[9],
                             sv[8], cB, v_q, v_k, stiffness_output, u, bad, order[:ne])
        for c in range(ne, n):
            i = order[c]
            u[i] = tau_r[i]
            u[n + i] = 0.0
            bad[i] = 0
        return status, terms[0]
    M = nb_fl_terms(cm, x, sv, cB, cDm, Dl, terms)
    ddq = terms[0]
    d3q = terms[1]
    nb_outer_loop(Pq, Pk, qd, kd, q, dq, ddq, d3q, terms[2], terms[3], stiffness_output, v_q,
                  v_k)
    status = nb_fl_solve(M, terms[4], terms[5], terms[6], terms[7], terms[8], terms[9], sv[8],
                         cB, v_q, v_k, stiffness_output, u, bad)
    return status, ddq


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
    status, ddq = nb_fl_law(model, x, refs.qd, refs.kd, law.Pq, law.Pk, law.Pr,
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
    if any_rigid(sp):  # the PD acts on q, q̇ of a rigid joint
        for i in range(n):
            if joint_rigid(sp, i):
                u[i] = (ff[4, i] + law.kp[i] * (refs.qd[0, i] - x[i])
                        + law.kv[i] * (refs.qd[1, i] - x[n + i]))
                u[n + i] = 0.0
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
