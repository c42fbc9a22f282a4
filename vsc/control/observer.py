"""What a digital controller knows between its samples: an observer and a delay predictor.

A real arm gives the controller quantised encoder positions q, θ and the stiffness-side
position s at the samples, nothing else, and the input computed at t_j reaches the
motors d samples later. :class:`StateEstimator` turns those measurements into the state
the law needs at the instant its input will act:

1. **Time update** (the controller's nonlinear model, not a linearization): the prior
   x̂⁻_{j+1} = F(x̂_j, u_j^applied), F the model's vector field (eqs. (1)–(2) and the
   stiffness side) integrated over the hold interval T by RK4 under the held input the
   actuator really applies over [t_j, t_{j+1}) (the one computed d samples earlier,
   saturated).
2. **Correction** (``velocity = "none"`` only): x̂_j = x̂⁻_j + L_j (y_j − C x̂⁻_j) with
   y = (q, θ, s) the measured positions and L_j the gain of :func:`design_observer` at
   the reference's instant t_j (gain-scheduled like the controller's). With measured
   velocities (``"true"``, ``"difference"``) the estimate is the measurement itself.
3. **Prediction over the delay**: z = F(…F(x̂_j, u_{j−d})…, u_{j−1}), the model carried
   over the d inputs already sent (they act over [t_j, t_{j+d})), so the law is
   evaluated at (t_j + dT, z): its input is the one for the instant it is applied at.

The three steps are numba kernels (:mod:`vsc.control._observer_kernels`; F is the
compiled loop's RK4 of the held input on the controller model's compiled arrays,
:func:`vsc.model.nb_rk4_held`), run by :class:`StateEstimator`, by the controller's
``__call__`` and by the compiled loop alike; the gains L_j are designed in Python before
a run, on the law's grid over the run's span (an
:class:`~vsc.control._observer_kernels.ObserverSchedule`), and interpolated between grid
points by the kernel.

Observer gain (the dual of the controller's design, with a prescribed degree of stability
α_o): on the controller's model linearized at the reference state x_d(t) and input u_d(t)
(central differences of the vector field, A ``(6n, 6n)``), Φ = e^{AT}, and C picking
(q, θ, s), P the stabilizing solution of the DARE of (ρ Φᵀ, ρ Cᵀ, Q_o, R_o),
ρ = e^{α_o T}, and L = P Cᵀ (C P Cᵀ + R_o/ρ²)⁻¹. Then ρ (Φ − Φ L C) is stable, and the
estimation error of the linearized model, e⁺_{j+1} = (I − L C) Φ e⁺_j (same eigenvalues
as Φ − Φ L C), decays with |z| < e^{−α_o T} whatever the weights. The weights only shape
the response inside that bound: R_o = r I [rad²] on the encoders; Q_o puts
:data:`POSITION_WEIGHT` on the position states (the model's positions follow its rates:
its uncertainty is in the accelerations), 1 on the link and stiffness rates, and
ω_m² = σ/(c B) [1/s²] on the motor rates. The motor–spring mode of a light motor is fast
(ω_m ≈ 2500 rad/s on the two-link arm at 400 N m/rad: 2.5 rad per 1 ms sample), so a
small error in B turns its prediction by a visible angle every sample; weighted by ω_m²
the observer follows the motor encoders closely there, while the link rates, weighted
1, are smoothed over many samples against the quantisation. Measured on fig2_digital
(1 kHz, one sample of delay): 2^16-count encoders 1.2e-4 rad; 2^14 counts with B and the
link masses 10 % off, 3.8e-4 rad (1.5 s); with all rates weighted 1 the second case is
unstable, with the link rates weighted σ/m the first exceeds 2e-4 rad.

Assumed: the controller's model is the plant's (errors in it show as estimation error,
which the controller's integrators then absorb; with ``[controller] adapt`` the model is
the controller's current estimate, :meth:`StateEstimator.use_model`); the measurement
noise is bounded (quantisation, Δ/2). Proved on the linearized model at each instant:
|z| < e^{−α_o T} for the observer, and (separation) the closed loop's eigenvalues are the
controller's and the observer's. Measured on the true nonlinear plant: the eigenvalues
of the one-sample map with the observer and the delay line in the state
(:func:`vsc.simulation.analysis.closed_loop_poles` with ``delay``), and the runs of tests/.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from vsc.control._observer_kernels import (
    EstimatorLaw,
    ObserverSchedule,
    estimator_state_size,
    nb_estimate,
    nb_predict,
    nb_record,
)
from vsc.exceptions import GainError, ParameterError
from vsc.model import model_arrays, nb_rk4_held

__all__ = ["ObserverDesign", "StateEstimator", "design_observer", "measured_positions",
           "model_jacobian"]

#: The process weight on the position states against 1 on the rates: the model's
#: positions follow its rates, the uncertainty is in the accelerations.
POSITION_WEIGHT = 1e-9
#: Relative central-difference step of :func:`model_jacobian` (of max(|x_i|, 1)).
JACOBIAN_STEP = 1e-6


class ObserverDesign(NamedTuple):
    """The observer gain of one instant of the schedule.

    Attributes:
        gain: L ``(6n, 3n)`` on the position innovations (q, θ, s) [1, 1/s].
        poles: The linearized estimation error's eigenvalues z ``(6n,)`` (|z| <
            e^{−α_o T}).
    """

    gain: np.ndarray
    poles: np.ndarray


def measured_positions(n: int) -> np.ndarray:
    """Indices of the measured positions (q, θ, s) in the state ``(6n,)``."""
    return np.concatenate([np.arange(n), np.arange(2 * n, 3 * n), np.arange(4 * n, 5 * n)])


def model_jacobian(plant: Any, x: np.ndarray, u: np.ndarray,
                   step: float = JACOBIAN_STEP) -> np.ndarray:
    """∂ẋ/∂x ``(6n, 6n)`` of the model's vector field at (x, u), by central differences."""
    x = np.asarray(x, dtype=float)
    A = np.empty((x.size, x.size))
    for i in range(x.size):
        h = step * max(abs(x[i]), 1.0)
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        A[:, i] = (plant.derivative(0.0, up, u) - plant.derivative(0.0, down, u)) / (2.0 * h)
    return A


def design_observer(plant: Any, x: np.ndarray, u: np.ndarray, T: float, decay_rate: float,
                    trust: float) -> ObserverDesign:
    """The observer gain at the nominal (x, u) (the module doc's dual DARE).

    Args:
        plant: The controller's model.
        x: The nominal state x_d(t) ``(6n,)``.
        u: The nominal input u_d(t) ``(2n,)`` [N m, stiffness input].
        T: Hold interval [s].
        decay_rate: α_o [1/s]: every estimation-error |z| < e^{−α_o T}.
        trust: r > 0, the measurement weight R_o = r I [rad²] against the model's.

    Returns:
        The :class:`ObserverDesign`.

    Raises:
        GainError: If the DARE has no stabilizing solution (an unobservable mode slower
            than α_o).
    """
    n = plant.n
    A = model_jacobian(plant, x, u)
    Phi = _expm_balanced(A * T)
    C = np.zeros((3 * n, 6 * n))
    C[np.arange(3 * n), measured_positions(n)] = 1.0
    st = plant.split(np.asarray(x, dtype=float))
    sigma = np.abs(np.asarray(plant.stiffness.joint_stiffness(st.q, st.theta, st.s),
                              dtype=float)) * np.ones(n)
    c = plant.stiffness.inertia_factors(n)  # per joint (a mixed arm)
    cB = c * np.broadcast_to(np.asarray(plant.params.motor_inertia, dtype=float), (n,))
    small = np.full(n, POSITION_WEIGHT)
    Qo = np.diag(np.concatenate([small, np.ones(n), small, sigma / cB, small, np.ones(n)]))
    Ro = float(trust) * np.eye(3 * n)
    rho = math.exp(decay_rate * T)
    try:
        P = scipy.linalg.solve_discrete_are(rho * Phi.T, rho * C.T, Qo, Ro)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise GainError("observer (dual discrete Riccati equation)",
                        np.log(np.linalg.eigvals(Phi).astype(complex)) / T,
                        f"no stabilizing solution for observer_decay_rate = {decay_rate} "
                        f"1/s ({exc}): lower it") from None
    CP = C @ P
    L = np.linalg.solve(CP @ C.T + Ro / rho ** 2, CP).T
    poles = np.linalg.eigvals(Phi - Phi @ L @ C)
    return ObserverDesign(np.ascontiguousarray(L), poles)


def _expm_balanced(G: np.ndarray) -> np.ndarray:
    """e^G after a diagonal balancing (the motor and link scales differ by decades)."""
    Gb, (scale, _) = scipy.linalg.matrix_balance(G, permute=False, separate=True)
    return scipy.linalg.expm(Gb) * scale[:, None] / scale[None, :]


class StateEstimator:
    """The runtime of the module doc's steps 1–3 for one controller and one run.

    Each step is a numba kernel of :mod:`vsc.control._observer_kernels` (the compiled
    loop runs the same ones), on the controller's model as compiled arrays
    (:func:`vsc.model.model_arrays`). Its state (:attr:`state`, for the
    analysis) is the prior x̂⁻_j ``(6n,)`` and the d inputs already sent ``(d, 2n)``;
    the kernels' flat array (:attr:`buffer`) holds them and the flag of the first sample.

    Args:
        plant: The controller's model (a ``VariableStiffnessArm`` with compiled forms:
            F is its vector field, :func:`vsc.model.nb_plant`).
        period: Hold interval T [s].
        delay: d, whole periods between a measurement and the input it gives.
        observe: Whether the velocities must be estimated (``velocity = "none"``).
        schedule: ``schedule(t) -> ObserverSchedule``: observer gains on the law's grid
            covering t [s] (read only if ``observe``).
        substeps: RK4 steps of F per interval.
        u_max: The actuator's limits ``(2n,)`` (inf: none): the inputs the model is
            carried over are the computed ones clipped to them, as the actuator does.
    """

    def __init__(self, plant: Any, period: float, delay: int, observe: bool, schedule: Any,
                 substeps: int, u_max: np.ndarray):
        self.plant = plant
        self.n = plant.n
        self.period = float(period)
        self.delay = int(delay)
        self.observe = bool(observe)
        self.schedule = schedule
        self.substeps = int(substeps)
        self.u_max = np.ascontiguousarray(np.broadcast_to(np.asarray(u_max, dtype=float),
                                                          (2 * self.n,)))
        self.model = model_arrays(plant)
        self._positions = measured_positions(self.n)
        self.buffer = np.zeros(estimator_state_size(self.n, self.delay))
        n6 = 6 * self.n
        self._no_gains = ObserverSchedule(0.0, 1.0, 0, np.zeros((0, n6, 3 * self.n)))
        self._no_first = np.zeros(n6)  # record() integrates its own interval

    def use_model(self, plant: Any) -> None:
        """Run the time update and the prediction on ``plant`` from now on (``adapt``)."""
        self.plant = plant
        self.model = model_arrays(plant)

    def constants(self, schedule: ObserverSchedule | None = None) -> EstimatorLaw:
        """The kernels' :class:`EstimatorLaw` with the given observer schedule (None: none)."""
        return EstimatorLaw(True, self.observe, self.delay, self.substeps, self.period,
                            self.u_max, self._no_gains if schedule is None else schedule)

    def _constants_at(self, t: float) -> EstimatorLaw:
        return self.constants(self.schedule(float(t)) if self.observe else None)

    # ------------------------------------------------------------------ state
    @property
    def prior(self) -> np.ndarray:
        """x̂⁻ of the next sample ``(6n,)`` (a view of :attr:`buffer`)."""
        return self.buffer[:6 * self.n]

    @property
    def sent(self) -> np.ndarray:
        """The inputs already sent, oldest first ``(d, 2n)`` (a view of :attr:`buffer`)."""
        return self.buffer[6 * self.n:-1].reshape(self.delay, 2 * self.n)

    @property
    def started(self) -> bool:
        """Whether the first sample has been taken (the estimate runs from the prior)."""
        return bool(self.buffer[-1] != 0.0)

    @property
    def state(self) -> np.ndarray:
        """``[x̂⁻ (6n), sent inputs (d·2n)]`` (a copy)."""
        return self.buffer[:-1].copy()

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self.buffer[:-1] = np.asarray(value, dtype=float).ravel()
        self.buffer[-1] = 1.0

    def equilibrium_state(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state at which the estimator sits on (x, u): prior x, every sent input u."""
        return np.concatenate([np.asarray(x, dtype=float),
                               np.tile(np.asarray(u, dtype=float), self.delay)])

    def reset(self) -> None:
        """Forget the run: the next sample starts the estimate from its measurement."""
        self.buffer[:] = 0.0

    # ------------------------------------------------------------------ steps
    def advance(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """F: the model carried from (t [s], x) over one interval under the held u.

        The kernels' RK4 (:func:`vsc.model.nb_rk4_held`); NaN if it left the finite
        numbers.
        """
        out = np.empty(6 * self.n)
        if not nb_rk4_held(self.model, np.ascontiguousarray(x, dtype=float),
                           np.ascontiguousarray(u, dtype=float), self.period / self.substeps,
                           self.substeps, out):
            out[:] = np.nan
        return out

    def estimate(self, t: float, measured: np.ndarray, nominal: np.ndarray) -> np.ndarray:
        """x̂_j at the sample t_j [s] from the measured state (velocities read unless observing).

        Args:
            t: The sample time [s].
            measured: The measured state ``(6n,)`` (with ``observe`` only its positions
                q, θ, s are read; the rest may be NaN).
            nominal: The reference state x_d(t_j) ``(6n,)``: the first sample's rates
                when observing (the measurement has none).

        Raises:
            ParameterError: If the observer's schedule does not cover t.
        """
        out = np.empty(6 * self.n)
        constants = self._constants_at(t)
        if not nb_estimate(constants, float(t), np.ascontiguousarray(measured, dtype=float),
                           np.ascontiguousarray(nominal, dtype=float), self.buffer, out):
            raise ParameterError("t", t, "a time in the observer's gain schedule "
                                 f"{constants.schedule.span} s")
        return out

    def predict(self, t: float, x: np.ndarray) -> np.ndarray:
        """z: x̂_j (at t_j [s]) carried over the d inputs already sent (step 3)."""
        out = np.empty(6 * self.n)
        nb_predict(self.constants(), self.model, np.ascontiguousarray(x, dtype=float),
                   self.buffer, out, np.empty(6 * self.n))
        return out

    def record(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        """After the law: the prior of the next sample and the inputs sent (steps 1, 3).

        Args:
            t: The sample time t_j [s].
            x: The estimate x̂_j ``(6n,)``.
            u: The input just computed ``(2n,)`` (clipped here as the actuator clips it).
        """
        nb_record(self.constants(), self.model, np.ascontiguousarray(x, dtype=float),
                  np.ascontiguousarray(u, dtype=float), self.buffer, self._no_first, False)
