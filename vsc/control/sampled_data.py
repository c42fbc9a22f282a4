"""A sampled-data controller designed on the exact zero-order-hold model of the arm.

The paper's laws (Sec. IV) are continuous-time and cancel the motor–spring modes; held by
a zero-order hold at 1 kHz they lose the arm (see ``fig2_sampled``). This controller is
designed for the hold instead: its law is in :mod:`vsc.control._sampled_data_kernels`
(numba), this class only validates and calls it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsc.control._sampled_data_kernels import SampledDataLaw
from vsc.control.base import Controller, law_array, stiffness_range_arrays
from vsc.exceptions import ControlModeError, IncompatibleControllerError, ParameterError

__all__ = ["SampledDataController", "SampledDataLaw", "delta_coefficients"]

#: The paper's Sec. V stiffness gains (P_k0, P_k1): poles at the roots of λ² + 25.1 λ + 316.2.
PAPER_STIFFNESS_GAINS = (316.2, 25.1)


def delta_coefficients(poles: Sequence[complex], period: float) -> np.ndarray:
    """δ-operator polynomial of the discrete images e^{λT} of continuous poles λ.

    Args:
        poles: Continuous-time poles λ in [1/s] (complex ones in conjugate pairs).
        period: The hold interval T in [s].

    Returns:
        The real coefficients c_0 .. c_{m−1} of Π (δ − δ_i), δ_i = (e^{λ_i T} − 1)/T,
        lowest order first (the form :func:`~vsc.control._sampled_data_kernels.nb_ackermann`
        takes).
    """
    lam = np.asarray(poles, dtype=complex)
    delta = np.expm1(lam * period) / period
    return np.ascontiguousarray(np.real(np.poly(delta))[::-1][:-1], dtype=float)


def _negative_reals(name: str, value: Any, count: int) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape != (count,) or not np.all(np.isfinite(arr)) or np.any(arr >= 0.0):
        raise ParameterError(name, value, f"{count} finite negative real poles [1/s]")
    return tuple(float(v) for v in arr)


def check_sampled_data_inputs(name: str, plant: Any, q_ref: Any, k_ref: Any) -> None:
    """Refuse what no sampled-data design of vsc can control (both designs call this).

    A mixed arm (:class:`~vsc.stiffness.PerJointStiffness`) is designed joint by joint
    on its own devices: each joint's chain with its own c B, c D_m and σ, the stiffness
    loop only on the joints whose u_k acts (a constant, series-elastic joint has none:
    its design is the position chain alone, its s stays k). A joint without a motor and
    a spring (``rigid``) has no link–spring–motor chain to design on.

    An arm without any stiffness input (every joint series-elastic) is the position chain
    alone, and needs no ``k_ref``.

    Raises:
        IncompatibleControllerError: If some joint is rigid.
        ParameterError: If ``q_ref`` is None, or ``k_ref`` is None while some joint has
            a stiffness input.
    """
    rigid = np.flatnonzero(getattr(plant, "rigid", np.zeros(0, dtype=bool)))
    if rigid.size:  # their chain has relative degree 2: no sampled-data design for it
        names = [plant.joint_names[i] for i in rigid]
        raise IncompatibleControllerError(
            name, f"rigid joints {names} (a mixed arm)",
            "a continuous law ('static_fl', 'dynamic_fl' or 'motor_pd'): the sampled-data "
            "designs are built on each joint's link-spring-motor chain (eqs. (1)-(2)), which "
            "a rigid joint does not have")
    variable = getattr(plant.stiffness, "has_stiffness_input", True)
    for label, ref in (("q_ref", q_ref), ("k_ref", k_ref)):
        if ref is None and (label == "q_ref" or variable):
            raise ParameterError(label, None, "a reference (the law tracks q_d and σ_d)")


def stiffness_loop_count(plant: Any) -> int:
    """How many joints have a stiffness loop: those whose u_k acts (not constant ones)."""
    return int(np.count_nonzero(plant.stiffness.stiffness_inputs(int(plant.n))))


class IntegratorState:
    """The internal state of a sampled-data controller: its integrators ``integral`` (n,).

    Both sampled-data designs keep the integrators of the position error in
    ``self.integral`` [rad s]; :mod:`vsc.simulation.analysis` reads and restores them through
    :attr:`internal_state`.
    """

    @property
    def internal_state(self) -> np.ndarray:
        """A copy of the integrators of the position error w ``(n,)`` [rad s]."""
        return self.integral.copy()

    @internal_state.setter
    def internal_state(self, value: np.ndarray) -> None:
        self.integral[:] = np.asarray(value, dtype=float).reshape(self.n)


class SampledDataController(IntegratorState, Controller):
    """A digital controller at period T: exact ZOH design per joint, plus integrator.

    At every sample t_j (state measured, input held until t_j + T):

    - position/motor loop, per joint i: the linear model in (q, q̇, θ, θ̇)
      ``m q̈ = −d_l q̇ − k̄ (q − θ)``, ``b θ̈ = τ − d_m θ̇ + k̄ (q − θ)`` at the interval's
      mean reference stiffness k̄ (σ_d at t_j and t_j + T; σ = ∂φ/∂δ, so for an
      antagonistic joint the linearized spring at the reference) and the effective link
      inertia m = 1/[M(q̄_d)⁻¹]_ii, b = c B_i, d_m = c D_m,i (c the model's
      ``inertia_factor``: 2 for antagonistic joints). Its exact discretisation
      Φ = e^{AT}, Γ = ∫₀ᵀ e^{As} ds b comes from one matrix exponential; with the integral
      of the position error it is a 5-state single-input system whose gains place the
      discrete poles e^{λT} (``link_poles``, ``motor_poles``, ``integrator_pole``);
    - feedforward: the Sec. III feedforward (:func:`vsc.control.compute_feedforward`, here
      its compiled twin) averaged over the hold interval (τ_d at t_j and t_j + T), and the
      periodic offset of the error that a held torque leaves (the ramp τ̇_d missed over the
      interval makes the fast motor–spring subsystem ripple): the one-period map of the
      discrete model is solved for it, with zero offset on q;
    - stiffness loop: s̈ = β + γ u_k, u_k = (v − β)/γ with β, γ at the sample and v from
      the exact ZOH model of the stiffness side linearized at the sample (β_s, β_ṡ) with
      the discrete images of the poles of λ² + P_k1 λ + P_k0 (the paper's P_k by
      default) and rate references that make the sampled s_d of the feedforward (at t_j,
      t_j + T, t_j + 2T) a trajectory of that model. For the direct model (s = k = τ_k,
      u_k = τ̈_k, see :class:`vsc.stiffness.DirectStiffness`) it is the exact discrete
      double integrator: the dynamic extension, sampled.

    Limits (issue 16): designed per joint, it ignores the off-diagonal terms of M(q)⁻¹
    and the gravity/Coriolis Jacobians, so on a coupled arm the closed loop's poles are
    not the designed ones (two-link at q = 0, σ = (50, 60): −7.26 ± 38.1j s⁻¹; Panda at
    q = (0.6, −0.3, 0.4, −1.8, 0.3, 1.9, 0.3), σ = 1500/500: +3.60 ± 18.1j s⁻¹, unstable;
    :func:`vsc.simulation.analysis.closed_loop_poles`). Its small errors rely on starting on
    x_d(0). :class:`~vsc.control.coupled_sampled_data.CoupledSampledDataController`
    (``"sampled_data"``) is the design that is stable on the coupled arm.

    Assumptions: the full state x = [q, q̇, θ, θ̇, s, ṡ] is measured at the samples, with
    no delay, and the input is held (ZOH) over [t_j, t_j + T). Differences from the
    paper: the law does not cancel the elastic modes (no feedback linearization); its
    closed-loop poles are its own (around −60…−100 s⁻¹ links, −600 s⁻¹ motors, −30 s⁻¹
    integrator), only the stiffness loop keeps the paper's P_k. It has internal state
    (the integrators), reset by :meth:`prepare_run` at the start of every simulation,
    and it only runs in sampled mode at its own period.

    Args:
        plant: The arm the controller is designed on (its model; the simulated plant may
            differ).
        q_ref: Desired link positions q_d(t) [rad], C⁴.
        k_ref: Desired joint stiffness σ_d(t) [N m/rad], C² (None on an arm without a
            stiffness input: constant stiffness on every joint).
        control_period: The hold interval T [s] the law is designed for.
        link_poles: Two continuous-time poles [1/s] of the link loop (negative reals).
        motor_poles: Two poles [1/s] of the motor loop.
        integrator_pole: The pole [1/s] of the position-error integrator.
        stiffness_gains: ``(P_k0, P_k1)`` [s⁻², s⁻¹]: the stiffness poles are the roots of
            λ² + P_k1 λ + P_k0 (default: the paper's 316.2, 25.1).

    Raises:
        IncompatibleControllerError: For rigid joints (a mixed arm).
        ParameterError: For a missing reference, a non-positive period or poles that are
            not negative reals.
        UnsupportedBackendError: If the arm or the stiffness model has no compiled form
            (the law runs in numba, also under the Python simulation backend).
    """

    name = "sampled_data_per_joint"
    #: Designed on the exact ZOH model: refused at a period that aliases an elastic mode
    #: (:func:`vsc.control.sampling.check_sampling`; pole placement moves every mode).
    zoh_design = True
    #: Modes it tolerates at an alias by their own decay: none (it places every pole).
    tolerated_decay = None

    def __init__(self, plant, q_ref, k_ref, control_period: float = 1e-3,
                 link_poles: Sequence[float] = (-60.0, -90.0),
                 motor_poles: Sequence[float] = (-500.0, -700.0),
                 integrator_pole: float = -30.0,
                 stiffness_gains: Sequence[float] = PAPER_STIFFNESS_GAINS):
        check_sampled_data_inputs(type(self).__name__, plant, q_ref, k_ref)
        super().__init__(plant, q_ref, k_ref)
        period = float(control_period)
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError("control_period", control_period, "a finite number > 0 [s]")
        self.control_period = period
        self.link_poles = _negative_reals("link_poles", link_poles, 2)
        self.motor_poles = _negative_reals("motor_poles", motor_poles, 2)
        self.integrator_pole = _negative_reals("integrator_pole", integrator_pole, 1)[0]
        gains = np.atleast_1d(np.asarray(stiffness_gains, dtype=float))
        if gains.shape != (2,) or not np.all(np.isfinite(gains)) or np.any(gains <= 0.0):
            raise ParameterError("stiffness_gains", stiffness_gains,
                                 "(P_k0, P_k1), both > 0 (a stable λ² + P_k1 λ + P_k0)")
        self.stiffness_gains = (float(gains[0]), float(gains[1]))
        self.stiffness_poles = tuple(np.roots([1.0, gains[1], gains[0]]))
        link = (*self.link_poles, *self.motor_poles, self.integrator_pole)
        self.design = np.ascontiguousarray(np.concatenate((
            [period], delta_coefficients(link, period),
            delta_coefficients(self.stiffness_poles, period))))
        self.integral = np.zeros(self.n)
        self._scratch = (np.zeros(6 * self.n), np.zeros(4), np.zeros(2 * self.n, np.int64))
        from vsc.control._setup import build_setup

        # the compiled arrays of this controller's own model (the kernel's constants)
        self._setup = build_setup(plant, self)

    # ------------------------------------------------------------------ runs
    def prepare_run(self, mode: str, control_period: float, t0: float = 0.0,
                    t_final: float | None = None) -> None:
        """Check a simulation's settings and reset the integrators (called by ``simulate``).

        Args:
            mode: The simulation mode.
            control_period: Its control period [s].
            t0: Its start time [s].
            t_final: Its end [s] (unused: this law's constants do not depend on time).

        Raises:
            ControlModeError: Unless ``mode == "sampled"`` and the period is the design
                period (to 1e-9 relative).
        """
        if mode != "sampled" or not math.isclose(float(control_period), self.control_period,
                                                 rel_tol=1e-9, abs_tol=0.0):
            raise ControlModeError(type(self).__name__, mode, control_period,
                                   self.control_period)
        self.reset()

    def reset(self) -> None:
        """Zero the integrators of the position error."""
        self.integral[:] = 0.0

    def designed_poles(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The designed discrete poles e^{λT}: all ``(5n + 2m,)``, the stiffness loop's ``(2m,)``.

        Per joint, the link loop's five (``link_poles``, ``motor_poles``,
        ``integrator_pole``), and per joint with a stiffness input (m of them: all but a
        mixed arm's constant joints) the stiffness loop's two; the same at every t [s].
        They are the closed loop's only on the decoupled per-joint model (see the class
        doc).
        """
        T = self.control_period
        link = np.exp(np.array([*self.link_poles, *self.motor_poles, self.integrator_pole],
                               dtype=complex) * T)
        stiff = np.tile(np.exp(np.asarray(self.stiffness_poles, dtype=complex) * T),
                        stiffness_loop_count(self.plant))
        return np.concatenate([np.tile(link, self.n), stiff]), stiff

    def references(self, t: float) -> tuple[np.ndarray, ...]:
        """The kernel's reference rows at the sample t [s] (exact, as in the compiled loop).

        Returns:
            ``(qd, kd, qd_next, kd_next)``: q_d and derivatives 0..4 ``(5, n)`` and σ_d and
            derivatives 0..2 ``(3, n)`` at t, and the same at t + T and t + 2T,
            ``(2, 5, n)`` and ``(2, 3, n)``.
        """
        times = np.array([float(t)])
        qd, kd = self._setup.references(times)
        qd_next, kd_next = self._setup.references_ahead(times)
        return qd[0], kd[0], qd_next[0], kd_next[0]

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """The input to hold over [t, t + T) at the sample (t [s], x); advances the integrators.

        Raises:
            StiffnessRangeError: If σ_d leaves the model's range (feedforward).
            SingularDecouplingError: If the feedforward is singular at the reference.
        """
        from vsc.control._sampled_data_kernels import nb_sampled_data_control
        from vsc.control._status import OK
        from vsc.control._status_errors import kernel_error

        x = self.checked_state(t, x)
        u = np.empty(2 * self.n)
        err_x, info, bad = self._scratch
        law = self._setup.law
        status = nb_sampled_data_control(self._setup.models.controller, law.k_low,
                                         law.k_high, law.design, x, *self.references(t),
                                         self.integral, u, err_x, info, bad)
        if status != OK:
            raise kernel_error(self._setup, self.plant, status, float(t), 0.0, x, err_x,
                               info, bad, None, True)
        return u

    def compiled_law(self) -> SampledDataLaw:
        """The design of this law for the compiled loop."""
        return SampledDataLaw(*stiffness_range_arrays(self.plant),
                              law_array(self.design, self.design.shape))

    def describe(self) -> dict:
        """JSON-able description with the design (period and poles)."""
        out = super().describe()
        out.update(control_period=self.control_period, link_poles=list(self.link_poles),
                   motor_poles=list(self.motor_poles), integrator_pole=self.integrator_pole,
                   stiffness_gains=list(self.stiffness_gains))
        return out
