"""Inverse dynamics of the variable-stiffness arm, Sec. III of the paper.

Given q_d ∈ C⁴ and σ_d ∈ C² the nominal motion of every other state and the
nominal inputs follow without integration. With the transmission written as
φ = f(s) g(δ), δ = q − θ, and σ = f(s) g′(δ) (see :mod:`vsc.stiffness`):

1. The link equation (1) with friction gives the elastic torque the link needs,
   φ_d = −(M q̈_d + N + D_l q̇_d) = −(τ_d^rb + D_l q̇_d), and its first two time
   derivatives from τ̇ and τ̈ of the rigid arm (eqs. (10)–(11)).
2. (θ_d, s_d) solve φ(q_d, θ_d, s_d) = φ_d, σ(q_d, θ_d, s_d) = σ_d; for a linear
   spring this is s_d = k_d and θ_d = q_d + K_d⁻¹(M q̈_d + N + D_l q̇_d), eq. (12).
3. Differentiating those two equations gives a 2×2 linear system per joint for
   (δ̇, ṡ) and then for (δ̈, s̈); for a linear spring its solution is eq. (13).
4. The motor equation (2), c B θ̈ + c D_m θ̇ − φ = τ, gives τ_d (eqs. (15)–(16)),
   and the stiffness side s̈ = β + γ u_k gives u_k,d. For the direct model
   k = τ_k, τ_k,d = k_d and u_k,d = k̈_d (the dynamic extension's input).

A rigid joint (:class:`vsc.stiffness.RigidJoint`) has no steps 2–4: its τ_d is its row of
step 1, τ_d = rnea(q_d, q̇_d, q̈_d) + (D_l + D_m) q̇_d (its rotor in the armature), and its
frozen θ, s slots are 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from vsc.control._status import (
    FEEDFORWARD_GAMMA,
    FEEDFORWARD_SINGULAR,
    OK,
    STIFFNESS_RANGE,
    UNREACHABLE,
)
from vsc.control.base import Controller, stiffness_command, stiffness_range_arrays
from vsc.dynamics.compiled import compiled_model, nb_time_derivatives
from vsc.exceptions import SingularDecouplingError
from vsc.stiffness.kernels import (
    any_flag,
    any_rigid,
    has_stiffness_input,
    joint_beta_gamma,
    joint_fg_into,
    joint_flag,
    joint_rigid,
    joint_solve_slots,
)
from vsc.stiffness.registry import SLOTS_OK

#: Why step 3 fails (the message of SingularDecouplingError, both backends).
SINGULAR_RATES_REASON = ("∂(φ, σ)/∂(δ, s) is singular: the desired torque and stiffness "
                         "cannot be tracked smoothly here")
#: Why step 4 fails (both backends).
GAMMA_ZERO_REASON = "γ = 0: the stiffness input has no effect"
#: Relative tolerance of step 3: ∂(φ, σ)/∂(δ, s) counts as singular when its determinant is
#: at most this fraction of the sum of the magnitudes of its two products.
FEEDFORWARD_TOLERANCE = 1e-14


@njit(cache=True, error_model="numpy")
def nb_feedforward_torque(cm, qd, Dl, out):  # pragma: no cover - compiled
    """Step 1: the elastic torque φ_d the link needs and its rates, eqs. (10)–(11).

    Args:
        cm: The arm's :class:`vsc.dynamics.compiled.CompiledModel`.
        qd: q_d and derivatives 0..4 ``(5, n)``.
        Dl: D_l ``(n,)`` [N m s/rad].
        out: ``(3, n)``, written: φ_d, φ̇_d, φ̈_d [N m, N m/s, N m/s²].
    """
    n = Dl.shape[0]
    tau, dtau, ddtau = nb_time_derivatives(cm, qd[0], qd[1], qd[2], qd[3], qd[4])
    for i in range(n):
        out[0, i] = -(tau[i] + Dl[i] * qd[1, i])
        out[1, i] = -(dtau[i] + Dl[i] * qd[2, i])
        out[2, i] = -(ddtau[i] + Dl[i] * qd[3, i])


@njit(cache=True, error_model="numpy")
def nb_feedforward_rates(fg, elastic, kd, stiffness_input, rates,
                         bad):  # pragma: no cover - compiled
    """Step 3: (δ̇, ṡ) and (δ̈, s̈) from the 2×2 systems per joint (eq. (13) generalized).

    Args:
        fg: f, f′, f″ and g, g′, g″, g‴ at the slots ``(7, n)``.
        elastic: φ_d, φ̇_d, φ̈_d ``(3, n)`` (:func:`nb_feedforward_torque`).
        kd: σ_d and derivatives 0..2 ``(3, n)`` (unused without stiffness input).
        stiffness_input: False for a constant stiffness (then ṡ = s̈ = 0); a bool, or
            one 0/1 per joint ``(n,)`` for a mixed arm (:func:`~vsc.stiffness.kernels.
            joint_flag`).
        rates: ``(4, n)``, written: δ̇, ṡ, δ̈, s̈.
        bad: ``(≥ n,)`` int: set to 1 for the joints whose system is singular.

    Returns:
        Whether some joint's system is singular (relative tolerance
        :data:`FEEDFORWARD_TOLERANCE`).
    """
    n = fg.shape[1]
    singular = False
    for i in range(n):
        f0, f1, f2 = fg[0, i], fg[1, i], fg[2, i]
        g0, g1, g2, g3 = fg[3, i], fg[4, i], fg[5, i], fg[6, i]
        if not joint_flag(stiffness_input, i):
            rates[0, i] = elastic[1, i] / (f0 * g1)
            rates[2, i] = (elastic[2, i] - f0 * g2 * rates[0, i] * rates[0, i]) / (f0 * g1)
            rates[1, i] = 0.0
            rates[3, i] = 0.0
            continue
        # J = [[φ_δ, φ_s], [σ_δ, σ_s]]
        a, b = f0 * g1, f1 * g0
        cc, d = f0 * g2, f1 * g1
        det = a * d - b * cc
        if not np.abs(det) > FEEDFORWARD_TOLERANCE * (np.abs(a * d) + np.abs(b * cc) + 1e-300):
            bad[i] = 1
            singular = True
            continue
        r1, r2 = elastic[1, i], kd[1, i]
        dl = (d * r1 - b * r2) / det
        dsi = (a * r2 - cc * r1) / det
        quad_phi = (f0 * g2) * dl ** 2 + 2 * (f1 * g1) * dl * dsi + (f2 * g0) * dsi ** 2
        quad_sig = (f0 * g3) * dl ** 2 + 2 * (f1 * g2) * dl * dsi + (f2 * g1) * dsi ** 2
        r1, r2 = elastic[2, i] - quad_phi, kd[2, i] - quad_sig
        rates[0, i] = dl
        rates[1, i] = dsi
        rates[2, i] = (d * r1 - b * r2) / det
        rates[3, i] = (a * r2 - cc * r1) / det
    return singular


@njit(cache=True, error_model="numpy")
def nb_feedforward_inputs(qd, theta, s, rates, phi, beta_gamma, cB, cDm, stiffness_input, ff,
                          bad):  # pragma: no cover - compiled
    """Step 4: θ̇_d, τ_d (eqs. (15)–(16)) and u_k,d = (s̈_d − β)/γ into ``ff``.

    Args:
        qd: q_d and derivatives 0..4 ``(5, n)``.
        theta: θ_d ``(n,)``.
        s: s_d ``(n,)``.
        rates: δ̇, ṡ, δ̈, s̈ ``(4, n)`` (:func:`nb_feedforward_rates`).
        phi: φ_d ``(n,)``.
        beta_gamma: β and γ at the nominal state ``(2, n)`` (unused without stiffness
            input).
        cB: c·B ``(n,)`` [kg m²].
        cDm: c·D_m ``(n,)`` [N m s/rad].
        stiffness_input: False for a constant stiffness (u_k,d = 0); a bool or one 0/1
            per joint ``(n,)``.
        ff: ``(6, n)``, written: θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d.
        bad: ``(≥ n,)`` int: set to 1 where u_k,d is not finite (γ = 0).

    Returns:
        Whether some u_k,d is not finite.
    """
    n = theta.shape[0]
    gamma_zero = False
    for i in range(n):
        dth = qd[1, i] - rates[0, i]
        ddth = qd[2, i] - rates[2, i]
        ff[0, i] = theta[i]
        ff[1, i] = dth
        ff[2, i] = s[i]
        ff[3, i] = rates[1, i]
        ff[4, i] = cB[i] * ddth + cDm[i] * dth - phi[i]
        if not joint_flag(stiffness_input, i):
            ff[5, i] = 0.0
        else:
            b, gm = beta_gamma[0, i], beta_gamma[1, i]
            uk = (rates[3, i] - b) / gm if gm != 0.0 else np.nan
            if not np.isfinite(uk):
                bad[i] = 1
                gamma_zero = True
            ff[5, i] = uk
    return gamma_zero


class Feedforward(NamedTuple):
    """The nominal motion and inputs at one instant, each shape ``(n,)``.

    Attributes:
        q, dq: Desired link position [rad] and velocity [rad/s].
        theta, dtheta, ddtheta: Motor-side slot θ_d [rad] (p for antagonistic
            joints) and its first two derivatives.
        s, ds, dds: Stiffness-side slot s_d (k_d for linear springs) and derivatives.
        tau: Nominal motor torque τ_d [N m], eq. (15).
        u_k: Nominal stiffness-model input (τ̈_k for the direct model).
        tau_k: Nominal physical stiffness command τ_k,d.
    """

    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    s: np.ndarray
    ds: np.ndarray
    dds: np.ndarray
    tau: np.ndarray
    u_k: np.ndarray
    tau_k: np.ndarray

    def state(self) -> np.ndarray:
        """The nominal state x_d = [q_d, q̇_d, θ_d, θ̇_d, s_d, ṡ_d], shape ``(6n,)``."""
        return np.concatenate([self.q, self.dq, self.theta, self.dtheta, self.s, self.ds])

    def input(self) -> np.ndarray:
        """The nominal input u_d = [τ_d; u_k,d], shape ``(2n,)``."""
        return np.concatenate([self.tau, self.u_k])


def compute_feedforward(plant, qd: np.ndarray, kd: np.ndarray | None,
                        time: float | None = None) -> Feedforward:
    """Nominal states and inputs for the desired outputs, Sec. III.

    Args:
        plant: The :class:`vsc.model.VariableStiffnessArm`.
        qd: q_d and its derivatives 0..4, shape ``(5, n)`` [rad, rad/s, ..., rad/s⁴].
        kd: σ_d and its derivatives 0..2, shape ``(3, n)`` [N m/rad, ...]; ignored
            (may be None) for a constant-stiffness model, whose σ is fixed. On a mixed
            arm the entries of its constant-stiffness joints are ignored (their σ is k).
        time: The time [s], only for error reports.

    Returns:
        The feedforward.

    Raises:
        SingularDecouplingError: If the 2×2 system of step 3 is singular.
        StiffnessRangeError: If σ_d leaves the stiffness model's range.
    """
    model = plant.stiffness
    n = plant.n
    c = model.inertia_factors(n)  # per joint (a mixed arm)
    cB = _row(c * np.asarray(plant.params.motor_inertia, dtype=float), n)
    cDm = _row(c * np.asarray(plant.params.motor_damping, dtype=float), n)
    # the links' friction (+ D_m on rigid joints) and the plant's model (their armature)
    Dl = _row(getattr(plant, "link_friction", plant.params.link_damping), n)
    rigid = np.asarray(getattr(plant, "rigid", np.zeros(n, dtype=bool)), dtype=bool)
    qd = np.array(qd, dtype=float, order="C")
    q, dq = qd[0], qd[1]
    elastic = np.empty((3, n))
    nb_feedforward_torque(compiled_model(getattr(plant, "model", None) or plant.arm.model),
                          qd, Dl, elastic)
    phi = elastic[0]
    inputs = model.stiffness_inputs(n)
    if inputs.all() or not inputs.any():  # one flag for the arm
        stiffness_input: bool | np.ndarray = bool(inputs[0])
    else:  # a mixed arm: per joint
        stiffness_input = inputs.astype(np.int64)
    if not inputs.any():  # σ is fixed: the model's own
        s = model.fixed_slot(n)
        sigma_d = np.zeros((3, n))
        sigma_d[0] = model.f(s)[0] * model.g(np.zeros(n))[1]
    else:
        sigma_d = np.array(kd, dtype=float, order="C")
        if not inputs.all():  # the fixed joints' σ is their own, whatever σ_d says
            fixed = ~inputs
            s = model.fixed_slot(n)
            sigma_d[:, fixed] = 0.0
            sigma_d[0, fixed] = model.joint_stiffness(q, q, np.where(fixed, s, 1.0))[fixed]
            sigma_d[0, rigid] = np.nan  # no stiffness: not checked, not solved for
        model.check_stiffness(np.where(rigid, 1.0, sigma_d[0]), time=time)
    theta, s = model.solve_slots(q, phi, sigma_d[0])
    delta = q - theta
    fg = np.empty((7, n))
    for row, value in enumerate((*model.f(s), *model.g(delta))):
        fg[row] = value
    if rigid.any():  # a unit spring's values on the rigid columns (overwritten below)
        fg[:, rigid] = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])[:, None]
    rates = np.empty((4, n))
    bad = np.zeros(n, dtype=np.int64)
    if nb_feedforward_rates(fg, elastic, sigma_d, stiffness_input, rates, bad):
        x = np.concatenate([q, dq, theta, np.zeros(n), s, np.zeros(n)])
        raise SingularDecouplingError(x, np.flatnonzero(bad), SINGULAR_RATES_REASON, time)
    ddelta, ds, dddelta, dds = rates
    beta_gamma = np.zeros((2, n))
    if inputs.any():
        for row, value in enumerate(model.dynamics(q, theta, s, ds)):
            beta_gamma[row] = value
    ff = np.empty((6, n))
    if nb_feedforward_inputs(qd, _row(theta, n), _row(s, n), rates, phi, beta_gamma, cB, cDm,
                             stiffness_input, ff, bad):
        x = np.concatenate([q, dq, theta, ff[1], s, ds])
        raise SingularDecouplingError(x, np.flatnonzero(bad), GAMMA_ZERO_REASON, time)
    dtheta, tau, u_k = ff[1].copy(), ff[4].copy(), ff[5].copy()
    ddtheta = qd[2] - dddelta
    if rigid.any():  # τ_d = the link torque row of rnea(q_d, q̇_d, q̈_d) + D q̇_d
        tau[rigid] = -phi[rigid]
        u_k[rigid] = 0.0
        for slot in (theta, dtheta, ddtheta, s, ds, dds):
            slot[rigid] = 0.0  # the frozen slots
    x_d = np.concatenate([q, dq, theta, dtheta, s, ds])
    u_d = np.concatenate([tau, u_k])
    tau_k = stiffness_command(plant, x_d, u_d)
    return Feedforward(q.copy(), dq.copy(), theta, dtheta, ddtheta, s, ds.copy(), dds.copy(),
                       tau, u_k, tau_k)


def _row(value, n: int) -> np.ndarray:
    """A writable C-contiguous float64 ``(n,)`` array (the kernels' one specialization)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not (arr.flags.c_contiguous and arr.flags.writeable):
        arr = np.array(np.broadcast_to(arr, (n,)), order="C")
    return arr


def initial_state(plant, q_ref, k_ref, t0: float = 0.0) -> np.ndarray:
    """The state from which the feedforward reproduces the references exactly.

    Args:
        plant: The arm.
        q_ref: Desired positions (needs 4 derivatives).
        k_ref: Desired joint stiffness (needs 2 derivatives), or None for a
            constant-stiffness model.
        t0: Initial time [s].

    Returns:
        x_d(t0), shape ``(6n,)``.

    Raises:
        ArgumentTypeError: If the plant or a reference is not one (e.g. None).
    """
    from vsc._validation import as_real
    from vsc.control.base import check_controller_arguments

    check_controller_arguments(plant, q_ref, k_ref)
    t0 = as_real("t0", t0, "a finite time [s]")
    qd = q_ref.evaluate(t0, 4)
    kd = k_ref.evaluate(t0, 2) if k_ref is not None else None
    return compute_feedforward(plant, qd, kd, time=t0).state()


class FeedforwardLaw(NamedTuple):
    """The constants of the compiled Sec. III feedforward (the open-loop law).

    Attributes:
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad] (the range check of ``check_stiffness``).
    """

    k_low: np.ndarray
    k_high: np.ndarray


class FeedforwardController(Controller):
    """Open loop: applies the nominal inputs of Sec. III, eqs. (12)–(16).

    Started from :func:`initial_state`, the arm follows q_d(t), σ_d(t) exactly
    (up to the integrator's error); any disturbance is left uncorrected.

    Args:
        plant: The arm.
        q_ref: Desired link positions, C⁴.
        k_ref: Desired joint stiffness, C² (None for constant stiffness).
    """

    name = "feedforward"

    def __init__(self, plant, q_ref, k_ref=None):
        super().__init__(plant, q_ref, k_ref)

    def feedforward(self, t: float) -> Feedforward:
        """The feedforward at time t [s]."""
        qd, kd = self.reference_derivatives(t)
        return compute_feedforward(self.plant, qd, kd, time=t)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """The nominal input u_d(t); the state is only checked (shape, finite)."""
        self.checked_state(t, x)
        return self.feedforward(t).input()

    def compiled_law(self) -> FeedforwardLaw:
        """The stiffness range of this law for the compiled loop."""
        return FeedforwardLaw(*stiffness_range_arrays(self.plant))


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
        joint_fg_into(sp, i, s[i], q[i] - theta[i], fg)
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
    if any_rigid(sp):  # τ_d = the link torque row of step 1; the frozen slots 0
        for i in range(n):
            if joint_rigid(sp, i):
                ff[0, i] = 0.0
                ff[1, i] = 0.0
                ff[2, i] = 0.0
                ff[3, i] = 0.0
                ff[4, i] = -phi[i]
                ff[5, i] = 0.0
    return OK
