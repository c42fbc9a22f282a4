"""A digital controller stable by design on the coupled arm: gain-scheduled discrete LQR.

The per-joint design (:class:`vsc.control.sampled_data.SampledDataController`) ignores
the off-diagonal terms of M(q)⁻¹ and the gravity/Coriolis Jacobians, so its poles are not
the closed loop's on a coupled arm (issue 16: −7.2 ± 38j s⁻¹ on the two-link arm at
q = 0, unstable on the Panda). This one designs on the full coupled linearization
(:mod:`vsc.control.coupled_design`) along the reference, so every closed-loop eigenvalue
of the linearized one-sample map outside the stiffness loop has |z| ≤ e^{−αT}.

The design is Python (:mod:`vsc.control.coupled_design`); the law a sample runs is numba
(:mod:`vsc.control._coupled_kernels`), called by this class and by the compiled loop alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsc.control._coupled_kernels import CoupledSampledDataLaw, GainSchedule
from vsc.control._observer_kernels import EstimatorLaw, ObserverSchedule
from vsc.control.adaptation import DEFAULT_CONFIDENCE, DEFAULT_FACTOR_RANGE, adaptation_for
from vsc.control.base import Controller, law_array, stiffness_range_arrays
from vsc.control.coupled_design import ChainDesign, design_at
from vsc.control.feedforward import compute_feedforward
from vsc.control.observer import ObserverDesign, StateEstimator, design_observer
from vsc.control.sampled_data import (
    PAPER_STIFFNESS_GAINS,
    IntegratorState,
    check_sampled_data_inputs,
    delta_coefficients,
    stiffness_loop_count,
)
from vsc.exceptions import ControlModeError, ParameterError

__all__ = ["CoupledSampledDataController", "DEFAULT_WEIGHTS"]

#: LQR state weights per joint on (e_q [rad], e_q̇ [rad/s], e_θ [rad], e_θ̇ [rad/s],
#: w [rad s]) and the torque weight [1/(N m)²], before the scaling by the arm (see the
#: class doc).
DEFAULT_WEIGHTS = (1.0, 0.0, 0.0, 0.0, 10.0)

#: Default observer decay rate α_o [1/s] and measurement weight r [rad²]
#: (:mod:`vsc.control.observer`).
DEFAULT_OBSERVER_DECAY_RATE = 100.0
DEFAULT_OBSERVER_TRUST = 1e-4


class CoupledSampledDataController(IntegratorState, Controller):
    """A digital controller at period T: discrete LQR of the coupled arm, gain-scheduled.

    At every sample t_j (state measured, input held until t_j + T):

    - link/motor loop (all joints together): on the controller's model linearized at the
      reference (q, q̇, θ, θ̇ with the full M(q), the forward dynamics' Jacobians, σ_d,
      c B, c D_m, D_l; s frozen at s_d), discretized exactly for the zero-order hold
      (``scipy.linalg.expm``), augmented with the integrators w of the position error, a
      discrete LQR with prescribed degree of stability α (the DARE of e^{αT} Φ_a,
      e^{αT} Γ_a): the design model's closed-loop |z| < e^{−αT}. Designed on a time grid
      (``schedule_step``) when the run first reaches it and interpolated linearly between
      grid points, so a step is an interpolation and a matrix-vector product;
    - feedforward: the Sec. III inverse dynamics (:func:`vsc.control.compute_feedforward`)
      averaged over the hold interval, plus the periodic offset (e*, μ) of the coupled
      ZOH model for the torque ramp the hold misses
      (:func:`~vsc.control.coupled_design.offset_map`);
    - stiffness loop: the same law as the per-joint design
      (:func:`vsc.control._sampled_data_kernels.nb_stiffness_loop`) on (s, ṡ) only, with
      the poles of λ² + P_k1 λ + P_k0: the closed loop is block-triangular (the link
      block reads s, the stiffness block not the link states, up to β's deflection
      dependence for antagonistic joints), so its poles are the designed ones.

    Weights: Q = diag(w_q S_q, w_q̇ S_q̇, w_θ S_q, w_θ̇ S_q̇, w_w S_w) per joint and R = I /
    τ_s², with the scales chosen from the arm so the defaults suit arms of any size:
    τ_s = σ_d,i (a torque per radian of deflection), S_q = 1, S_q̇ = 1/ω_l², S_w = ω_l²,
    ω_l = √(σ_d/m_i) with m_i = M_ii(q_d). Whatever the weights, the bound holds on the
    design model; they shape the response inside it.

    What it sees (the run's ``[sensing]``, given to :meth:`prepare_run`): with
    ``velocity = "none"`` only the encoders' q, θ and the measured s, and its own observer
    (:mod:`vsc.control.observer`: the model's vector field between the samples, a
    gain-scheduled correction with |z| < e^{−α_o T}) estimates the rest; with
    ``delay = d`` it carries its estimate over the d inputs already sent and evaluates the
    law at t_j + dT, the instant its input acts. With ``"true"`` or ``"difference"``
    velocities and no delay the law reads the measurement as it is.

    Compiled: the law of a sample (interpolation, feedback, anti-windup, stiffness loop) is
    the numba kernel :func:`vsc.control._coupled_kernels.nb_coupled_law`, which this
    class's ``__call__`` and the compiled loop both run; the grid designs of a run's span
    are computed in Python before it (:meth:`prepare_run` with ``t_final``, then
    :meth:`compiled_law`; 4–9 ms per grid point on the Panda: 1.5–3.6 s for a 4 s run at
    the default 10 ms grid, several times the compiled loop's own 0.4–0.75 s) and travel
    in the law bundle (:class:`~vsc.control._coupled_kernels.GainSchedule`). A call at a
    time outside that span (e.g. by :func:`vsc.simulation.analysis.closed_loop_poles`)
    designs the grid points it needs. The observer and the delay predictor are compiled
    too (:mod:`vsc.control._observer_kernels`, inside
    :func:`~vsc.control._coupled_kernels.nb_estimated_law`, which ``__call__`` and the
    compiled loop both run): the model's RK4 on its compiled arrays
    (:func:`vsc.model.nb_rk4_held`), the observer gains designed over the run's span
    before it like the law's (:meth:`observer_schedule`), the inputs already sent in the
    loop's controller state.

    Assumptions: the input is held (ZOH); the delay is whole periods and known.
    Proved (on the design model at each grid instant): |z| < e^{−αT} for the loop,
    |z| < e^{−α_o T} for the observer; measured (on the true plant): the eigenvalues of
    the one-sample map at set-points, with the observer and the delay line in the state
    (:func:`vsc.simulation.analysis.closed_loop_poles`), and the runs of tests/.

    Args:
        plant: The controller's model of the arm.
        q_ref: Desired link positions q_d(t) [rad], C⁴.
        k_ref: Desired joint stiffness σ_d(t) [N m/rad], C².
        control_period: The hold interval T [s].
        decay_rate: α [1/s]: the prescribed degree of stability (default 30).
        weights: Five LQR weights (see above; default :data:`DEFAULT_WEIGHTS`).
        stiffness_gains: ``(P_k0, P_k1)`` [s⁻², s⁻¹] of the stiffness loop (the paper's).
        schedule_step: Spacing [s] of the gain schedule's grid (default 0.01).
        torque_max: Motor torque limit [N m] (a number or ``(n,)``; default the model's
            ``params.torque_max``, else unlimited): anti-windup, a joint whose computed
            torque exceeds it does not integrate its position error at that sample.
        observer_decay_rate: α_o [1/s] of the observer (``velocity = "none"``; default
            :data:`DEFAULT_OBSERVER_DECAY_RATE`).
        observer_trust: r [rad²]: the observer's measurement weight R_o = r I against
            its model (smaller: it follows the encoders more closely; default
            :data:`DEFAULT_OBSERVER_TRUST`).
        observer_substeps: RK4 steps of the observer's and the delay predictor's model
            per interval (default None: as a simulation of the model would take,
            :func:`vsc._rk4.default_time_step` at the start's reference;
            the model must be integrated as accurately as the plant, or its error acts
            as a model error on the loop).
        adapt: What to estimate online (:data:`vsc.control.adaptation.ADAPT_PARAMETERS`;
            default none): any of ``"payload"`` (a point payload's mass and centre of
            mass on the last link), ``"link_inertia"`` (each link's mass factor) and
            ``"motor_inertia"`` (B and D_m), :class:`vsc.control.adaptation.ModelEstimator`;
            the model of the feedforward and of the grid designs reached after an update
            carries the estimate. A run with it takes the Python loop.
        adapt_every: Samples between two updates of the controller's model (default 10).
        adapt_filter_bandwidth: λ [1/s] of the estimator's filtered momentum form
            (default 5).
        adapt_forgetting_time: Its forgetting time constant [s] (default inf: none).
        adapt_mass_max: Upper bound of the estimated mass [kg] (default: the arm's link
            mass).
        adapt_confidence: The gate of the controller's model (a fraction in (0, 1],
            default 0.01): a group's estimate enters the model once its standard errors
            are below this fraction of its scale (the payload's mass: of
            ``adapt_mass_max``; a link factor: five times it, of 1; B: of the nominal B).
            Smaller keeps the early, poorly conditioned estimates out longer.
        adapt_factor_range: ``[λ_min, λ_max]`` (× nominal, 0 < λ_min < 1 < λ_max;
            default [0.1, 10]): the projection's bounds of the link factors and of
            B / B_nom.
        adapt_dead_zone: The link side's dead zone [N m] (>= 0; default None: 1e-5 of
            the largest nominal gravity torque at q = 0): no update while every joint's
            prediction error is below it (plus the encoders' bound). Smaller lets a
            noise-free run keep learning (and its covariance shrinking) once the
            estimate is good; with noisy sensors it must cover the noise.
        adapt_start: Time [s] after the run's start before the estimator is fed
            (default None: 5/``observer_decay_rate`` with the observer, when its error
            from the first sample has decayed by e^{−5}; 0 with measured rates). With the
            observer or a delay the estimator reads the observer's x̂_j (its q̇, θ̇, ṡ),
            and the observer and the predictor run on the estimated model.

    Raises:
        IncompatibleControllerError: For rigid joints (a mixed arm).
        ParameterError: For a missing reference, or a non-positive period, decay rate,
            schedule step, weight, stiffness gain, torque limit or observer setting.
    """

    name = "sampled_data"
    #: Designed on the exact ZOH model: checked before a run
    #: (:func:`vsc.control.sampling.check_sampling`).
    zoh_design = True

    def __init__(self, plant, q_ref, k_ref, control_period: float = 1e-3,
                 decay_rate: float = 30.0, weights: Sequence[float] = DEFAULT_WEIGHTS,
                 stiffness_gains: Sequence[float] = PAPER_STIFFNESS_GAINS,
                 schedule_step: float = 0.01, torque_max: Any = None,
                 observer_decay_rate: float = DEFAULT_OBSERVER_DECAY_RATE,
                 observer_trust: float = DEFAULT_OBSERVER_TRUST,
                 observer_substeps: int | None = None, adapt: Sequence[str] = (),
                 adapt_every: int = 10, adapt_filter_bandwidth: float = 5.0,
                 adapt_forgetting_time: float = math.inf, adapt_mass_max: float | None = None,
                 adapt_start: float | None = None,
                 adapt_confidence: float = DEFAULT_CONFIDENCE,
                 adapt_factor_range: Sequence[float] = DEFAULT_FACTOR_RANGE,
                 adapt_dead_zone: float | None = None):
        check_sampled_data_inputs(type(self).__name__, plant, q_ref, k_ref)
        super().__init__(plant, q_ref, k_ref)
        self.control_period = _positive("control_period", control_period, "[s]")
        self.decay_rate = _positive("decay_rate", decay_rate, "[1/s]")
        self.schedule_step = _positive("schedule_step", schedule_step, "[s]")
        w = np.atleast_1d(np.asarray(weights, dtype=float))
        if w.shape != (5,) or not np.all(np.isfinite(w)) or np.any(w < 0.0) or w[0] <= 0:
            raise ParameterError("weights", weights, "five finite weights >= 0 (the first, "
                                 "on the position error, > 0)")
        self.weights = tuple(float(v) for v in w)
        gains = np.atleast_1d(np.asarray(stiffness_gains, dtype=float))
        if gains.shape != (2,) or not np.all(np.isfinite(gains)) or np.any(gains <= 0.0):
            raise ParameterError("stiffness_gains", stiffness_gains,
                                 "(P_k0, P_k1), both > 0 (a stable λ² + P_k1 λ + P_k0)")
        self.stiffness_gains = (float(gains[0]), float(gains[1]))
        self.stiffness_poles = tuple(np.roots([1.0, gains[1], gains[0]]))
        self._stiffness_coeffs = delta_coefficients(self.stiffness_poles, self.control_period)
        self.torque_max = _limits(plant, torque_max, self.n)
        self.observer_decay_rate = _positive("observer_decay_rate", observer_decay_rate,
                                             "[1/s]")
        self.observer_trust = _positive("observer_trust", observer_trust, "[rad²]")
        if observer_substeps is not None and (
                isinstance(observer_substeps, bool) or not isinstance(observer_substeps, int)
                or observer_substeps < 1):
            raise ParameterError("observer_substeps", observer_substeps,
                                 "an integer >= 1, or None (chosen from the model)")
        self.observer_substeps = observer_substeps
        self.integral = np.zeros(self.n)
        #: The run's state estimator (None: the law reads the measurement as it is).
        self.estimator: StateEstimator | None = None
        self._designs: dict[int, ChainDesign] = {}
        self._observers: dict[int, ObserverDesign] = {}
        self._feedforwards: dict[float, tuple] = {}
        self._t0 = 0.0
        self._t_final: float | None = None
        self._span_end: float | None = None  # the law's last instant: t_final + dT
        self._run_schedule: GainSchedule | None = None  # the designs of the run's span
        self._run_observers: ObserverSchedule | None = None  # the observer gains there
        from vsc.stiffness.kernels import stiffness_table

        # the compiled stiffness parameters nb_stiffness_loop reads (as the compiled loop's)
        self._stiffness_params = stiffness_table(plant.stiffness.compiled_params(self.n))
        self._stiffness_range = stiffness_range_arrays(plant)  # (k_low, k_high) of the law
        #: The online estimator (``adapt``; None: the model stays the nominal one).
        self.adaptation = adaptation_for(plant, adapt, control_period, adapt_every,
                                         adapt_filter_bandwidth, adapt_forgetting_time,
                                         adapt_mass_max, adapt_confidence,
                                         adapt_factor_range, adapt_dead_zone)
        self.nominal_plant = plant
        try:
            start = math.nan if adapt_start is None else float(adapt_start)
        except (TypeError, ValueError):
            start = math.nan
        if adapt_start is not None and (isinstance(adapt_start, bool) or not (
                math.isfinite(start) and start >= 0.0)):
            raise ParameterError("adapt_start", adapt_start, "a finite number >= 0 [s], or "
                                 "None (5/observer_decay_rate with the observer, else 0)")
        self.adapt_start = None if adapt_start is None else float(adapt_start)
        self._held_tau: np.ndarray | None = None

    @property
    def tolerated_decay(self) -> float:
        """α [1/s]: the decay rate above which an aliased mode costs the design nothing.

        The DARE of (e^{αT} Φ, e^{αT} Γ) only needs such a mode stabilizable, so the
        pre-flight check does not count it (:func:`vsc.control.sampling.check_sampling`).
        """
        return self.decay_rate

    # ------------------------------------------------------------------ state
    #: It estimates what it does not measure (``[sensing] velocity = "none"`` is allowed).
    observes_velocities = True

    @property
    def backend_note(self) -> str | None:
        """Why ``backend="auto"`` runs the Python loop (recorded in meta), or None."""
        if self.adaptation is not None:
            return ("the online estimation ([controller] adapt) runs in Python: backend "
                    "'auto' ran the Python loop")
        return None

    def prepare_run(self, mode: str, control_period: float, t0: float = 0.0,
                    t_final: float | None = None, sensing: Any = None,
                    u_max: Any = None) -> None:
        """Check a simulation's settings, reset the state, anchor the schedule at t0.

        Args:
            mode: The simulation mode (must be ``"sampled"``).
            control_period: Its control period [s] (must be the design period).
            t0: Its start time [s] (the schedule's grid starts there).
            t_final: Its end [s]: :meth:`compiled_law` designs the schedule over
                [t0, t_final + dT] (the law's last instant with a delay d; the observer
                gains over [t0, t_final]; None: over the grid point at t0 only).
            sensing: The run's :class:`vsc.simulation.sensing.SensingSettings` (None:
                the true state, undelayed): its ``velocity`` and ``delay`` choose the
                estimator.
            u_max: The actuator's limits ``(2n,)`` [N m, stiffness input] (default: the
                controller's ``torque_max`` on τ, none on u_k).

        Raises:
            ControlModeError: Unless ``mode == "sampled"`` at the design period.
        """
        if mode != "sampled" or not math.isclose(float(control_period), self.control_period,
                                                 rel_tol=1e-9, abs_tol=0.0):
            raise ControlModeError(type(self).__name__, mode, control_period,
                                   self.control_period)
        if float(t0) != self._t0:
            self._t0 = float(t0)
            self._designs.clear()
            self._observers.clear()
            self._run_schedule = None
            self._run_observers = None
        self._t_final = None if t_final is None else float(t_final)
        observe = sensing is not None and sensing.velocity == "none"
        delay = 0 if sensing is None else int(sensing.delay)
        self._span_end = (None if t_final is None
                          else float(t_final) + delay * self.control_period)
        self.estimator = None
        if observe or delay:
            if u_max is None:
                u_max = np.concatenate([self.torque_max, np.full(self.n, np.inf)])
            substeps = self.observer_substeps
            if substeps is None:
                from vsc._rk4 import default_time_step

                substeps = default_time_step(self.plant, self._feedforward(t0)[0],
                                             self.control_period)[1]
            self.estimator = StateEstimator(self.plant, self.control_period, delay, observe,
                                            self._observer_schedule_at, substeps,
                                            np.broadcast_to(np.asarray(u_max, float),
                                                            (2 * self.n,)))
        if self.adaptation is not None:
            self.adaptation.set_sensing(sensing)
        self.reset()

    def reset(self) -> None:
        """Zero the integrators of the position error; the estimator starts afresh."""
        self.integral[:] = 0.0
        if self.estimator is not None:
            self.estimator.reset()
        self._held_tau = None  # the last input's torque (the estimator's motor side)
        if self.adaptation is not None:  # the run starts from the nominal model
            self.adaptation.reset()
            self._use_model(self.nominal_plant)
            self._designs.clear()
            self._observers.clear()

    @property
    def internal_state(self) -> np.ndarray:
        """The integrators w ``(n,)`` [rad s], then the estimator's state (if any)."""
        if self.estimator is None:
            return self.integral.copy()
        return np.concatenate([self.integral, self.estimator.state])

    @internal_state.setter
    def internal_state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float).ravel()
        self.integral[:] = value[:self.n]
        if self.estimator is not None:
            self.estimator.state = value[self.n:]

    def equilibrium_internal_state(self, t: float, x: np.ndarray) -> np.ndarray:
        """The internal state of a loop resting at the sample (t [s], x ``(6n,)``).

        Zero integrators and, with an estimator, the prior x and every sent input the
        law's output there (:func:`vsc.simulation.analysis.closed_loop_poles` linearizes
        about it).
        """
        if self.estimator is None:
            return np.zeros(self.n)
        saved, estimator = self.integral.copy(), self.estimator
        self.estimator = None
        try:
            self.integral[:] = 0.0
            u = np.clip(self._evaluate(t, x), -estimator.u_max, estimator.u_max)
        finally:
            self.integral[:], self.estimator = saved, estimator
        return np.concatenate([np.zeros(self.n), estimator.equilibrium_state(x, u)])

    # ------------------------------------------------------------------ design
    def _weights(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        st = self.plant.split(x)
        sigma = np.abs(np.asarray(self.plant.stiffness.joint_stiffness(st.q, st.theta, st.s),
                                  dtype=float)) * np.ones(n)
        m = np.diag(self.plant.dynamics.mass_matrix(st.q))
        wl2 = sigma / m
        wq, wdq, wth, wdth, ww = self.weights
        Q = np.diag(np.concatenate([wq * np.ones(n), wdq / wl2, wth * np.ones(n),
                                    wdth / wl2, ww * wl2]))
        R = np.diag(1.0 / sigma ** 2)
        return Q, R

    def design(self, t: float) -> ChainDesign:
        """The link/motor design at the instant t [s] of the references (not cached)."""
        x = self._feedforward(t, cache=False)[0]
        Q, R = self._weights(x)
        return design_at(self.plant, x, self.control_period, self.decay_rate, Q, R)

    def _grid_design(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(K, offset map) of grid point ``index``: the run's schedule's, else designed."""
        run = self._run_schedule
        if run is not None and 0 <= index - run.first < run.gains.shape[0]:
            return run.gains[index - run.first], run.offsets[index - run.first]
        found = self._grid_point(self._designs, index, self.design)
        return found.gain, found.offset

    def _grid_point(self, cache: dict, index: int, make: Any) -> Any:
        """``make(t_index)`` of grid point ``index``, cached with its neighbours only."""
        found = cache.get(index)
        if found is None:
            found = make(self._t0 + index * self.schedule_step)
            if len(cache) > 4:  # the run moves forward: keep the neighbours only
                for key in [k for k in cache if abs(k - index) > 2]:
                    del cache[key]
            cache[index] = found
        return found

    def gain_schedule(self, t_start: float, t_end: float) -> GainSchedule:
        """The grid designs a law evaluated anywhere in [t_start, t_end] [s] reads.

        Grid points origin + i · ``schedule_step`` (origin: the run's t0), from the one at
        or before t_start to the one at or after t_end.
        """
        step = self.schedule_step
        first, _ = GainSchedule.grid_position(self._t0, step, t_start)
        last, a = GainSchedule.grid_position(self._t0, step, max(t_end, t_start))
        last += 1 if a > 0.0 else 0
        n = self.n
        gains = np.empty((last - first + 1, n, 5 * n))
        offsets = np.empty((last - first + 1, 4 * n, n))
        for j in range(last - first + 1):
            gains[j], offsets[j] = self._grid_design(first + j)
        return GainSchedule(self._t0, step, int(first), gains, offsets)

    @staticmethod
    def _covers(schedule: GainSchedule | None, first: int, last: int) -> bool:
        return (schedule is not None and schedule.first <= first
                and last < schedule.first + schedule.gains.shape[0])

    def _run_span_schedule(self) -> GainSchedule:
        """The schedule of the prepared run's span [t0, t_final + dT] (designed once)."""
        t_end = self._t0 if self._span_end is None else self._span_end
        first, _ = GainSchedule.grid_position(self._t0, self.schedule_step, self._t0)
        last, a = GainSchedule.grid_position(self._t0, self.schedule_step, t_end)
        if not self._covers(self._run_schedule, first, last + (1 if a > 0.0 else 0)):
            self._run_schedule = self.gain_schedule(self._t0, t_end)
        return self._run_schedule

    def _schedule_at(self, t: float) -> GainSchedule:
        """A schedule holding the designs the law reads at t: the run's if t is in it."""
        if self.adaptation is not None:  # designed on demand, on the model of the moment
            return self.gain_schedule(t, t)
        i, a = GainSchedule.grid_position(self._t0, self.schedule_step, t)
        last = i + (1 if a > 0.0 else 0)
        if self._covers(self._run_schedule, i, last):
            return self._run_schedule
        if self._span_end is not None and self._t0 <= t <= self._span_end:
            return self._run_span_schedule()
        return self.gain_schedule(t, t)

    def scheduled_gains(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(K, offset map) at t [s], interpolated linearly between the grid's designs.

        The law's own interpolation (:func:`vsc.control._coupled_kernels.nb_scheduled_gains`).
        """
        from vsc.control._coupled_kernels import nb_scheduled_gains

        n = self.n
        K, offset = np.empty((n, 5 * n)), np.empty((4 * n, n))
        nb_scheduled_gains(self._schedule_at(float(t)), float(t), K, offset)
        return K, offset

    def compiled_law(self) -> CoupledSampledDataLaw:
        """The law's constants for the compiled loop, with the schedules of the run's span.

        The span is [t0, t_final] of the last :meth:`prepare_run` (the grid point at t0
        alone without ``t_final``; the law's to t_final + dT with a delay d); its designs
        (and with ``velocity = "none"`` the observer's) are computed here once (kept for
        the run and reused by ``__call__``). With an estimator the bundle carries its
        constants (:class:`~vsc.control._observer_kernels.EstimatorLaw`) and the loop
        runs it (:func:`~vsc.control._coupled_kernels.nb_estimated_law`).
        """
        estimator = self.estimator
        if estimator is None:
            constants = self._no_estimator()
        else:
            constants = estimator.constants(self._run_observer_schedule()
                                            if estimator.observe else None)
        return self._law(self._run_span_schedule(), constants)

    def _no_estimator(self) -> EstimatorLaw:
        """The inactive estimator constants (the law reads the measurement as it is)."""
        n = self.n
        return EstimatorLaw(False, False, 0, 1, self.control_period, np.zeros(2 * n),
                            ObserverSchedule(self._t0, self.schedule_step, 0,
                                             np.zeros((0, 6 * n, 3 * n))))

    def _law(self, schedule: GainSchedule,
             estimator: EstimatorLaw | None = None) -> CoupledSampledDataLaw:
        """The law's constants with the given schedule (and estimator: None, inactive)."""
        return CoupledSampledDataLaw(
            *self._stiffness_range,
            law_array([self.control_period, *self._stiffness_coeffs], (3,)),
            law_array(self.torque_max, (self.n,)), schedule,
            self._no_estimator() if estimator is None else estimator)

    def designed_poles(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Designed discrete poles at t [s]: all, and the stiffness loop's ``(2n,)``.

        The link/motor ones are the design model's closed-loop eigenvalues at t (each
        |z| < e^{−αT}, ``(5n,)``), the stiffness ones e^{λT} of λ² + P_k1 λ + P_k0 per
        joint with a stiffness input (``(2m,)``: a mixed arm's constant joints have
        none); with the observer on, its ``(6n,)`` (each |z| < e^{−α_o T}) follow.
        """
        stiff = np.tile(np.exp(np.asarray(self.stiffness_poles, dtype=complex)
                               * self.control_period), stiffness_loop_count(self.plant))
        parts = [self.design(t).poles, stiff]
        if self.estimator is not None and self.estimator.observe:
            parts.append(self.observer_design(t).poles)
        return np.concatenate(parts), stiff

    # ------------------------------------------------------------------ observer
    def observer_design(self, t: float) -> ObserverDesign:
        """The observer's gain at the instant t [s] of the references (not cached)."""
        x, ff, _ = self._feedforward(t, cache=False)
        return design_observer(self.plant, x, np.concatenate([ff[4], ff[5]]),
                               self.control_period, self.observer_decay_rate,
                               self.observer_trust)

    def observer_gain(self, t: float) -> np.ndarray:
        """L ``(6n, 3n)`` at t [s], interpolated linearly between the grid's designs.

        The grid interval is the law's (:meth:`GainSchedule.grid_position`); the
        interpolation is the estimator's kernel
        (:func:`vsc.control._observer_kernels.nb_observer_gain`).
        """
        from vsc.control._observer_kernels import nb_observer_gain

        L = np.empty((6 * self.n, 3 * self.n))
        nb_observer_gain(self._observer_schedule_at(float(t)), float(t), L)
        return L

    def observer_schedule(self, t_start: float, t_end: float) -> ObserverSchedule:
        """The observer gains an estimate anywhere in [t_start, t_end] [s] reads.

        On the law's grid (:meth:`gain_schedule`), from the point at or before t_start to
        the one at or after t_end.
        """
        step = self.schedule_step
        first, _ = GainSchedule.grid_position(self._t0, step, t_start)
        last, a = GainSchedule.grid_position(self._t0, step, max(t_end, t_start))
        last += 1 if a > 0.0 else 0
        n = self.n
        gains = np.empty((last - first + 1, 6 * n, 3 * n))
        for j in range(last - first + 1):
            gains[j] = self._grid_point(self._observers, first + j,
                                        self.observer_design).gain
        return ObserverSchedule(self._t0, step, int(first), gains)

    def _run_observer_schedule(self) -> ObserverSchedule:
        """The observer gains of the prepared run's span [t0, t_final] (designed once)."""
        t_end = self._t0 if self._t_final is None else self._t_final
        first, _ = GainSchedule.grid_position(self._t0, self.schedule_step, self._t0)
        last, a = GainSchedule.grid_position(self._t0, self.schedule_step, t_end)
        if not self._covers(self._run_observers, first, last + (1 if a > 0.0 else 0)):
            self._run_observers = self.observer_schedule(self._t0, t_end)
        return self._run_observers

    def _observer_schedule_at(self, t: float) -> ObserverSchedule:
        """Observer gains covering t [s]: the run's if t is in its span, else designed.

        With ``adapt`` designed on demand, on the model of the moment (as the law's).
        """
        if self.adaptation is not None:
            return self.observer_schedule(t, t)
        i, a = GainSchedule.grid_position(self._t0, self.schedule_step, t)
        last = i + (1 if a > 0.0 else 0)
        if self._covers(self._run_observers, i, last):
            return self._run_observers
        if self._t_final is not None and self._t0 <= t <= self._t_final:
            return self._run_observer_schedule()
        return self.observer_schedule(t, t)

    # ------------------------------------------------------------------ law
    def _feedforward(self, t: float, cache: bool = True) -> np.ndarray:
        """Rows (x_d, ff (6, n), q_d rows (5, n)) at t: ff = θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d.

        Cached by the exact time: t_j + T and the next sample t_{j+1} may differ in the last
        bit, and the stiffness loop's rate references (differences of s_d over T) would
        show it (the compiled loop evaluates each instant exactly).
        """
        key = float(t)
        found = self._feedforwards.get(key) if cache else None
        if found is None:
            qd, kd = self.reference_derivatives(t)
            ff = compute_feedforward(self.plant, qd, kd, time=t)
            rows = np.ascontiguousarray(np.vstack([ff.theta, ff.dtheta, ff.s, ff.ds, ff.tau,
                                                   ff.u_k]))
            found = (ff.state(), rows, np.ascontiguousarray(qd))
            if cache:
                if len(self._feedforwards) > 8:
                    self._feedforwards.clear()
                self._feedforwards[key] = found
        return found

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """The input computed at the sample (t [s], x); advances the integrators.

        Without an estimator (:meth:`prepare_run`) it is the input to hold over
        [t, t + T) for the measured state x; with one, x's velocities are not read when
        observing (they may be NaN) and the input is the one for [t + dT, t + (d+1)T).

        The law is the compiled loop's kernel
        (:func:`vsc.control._coupled_kernels.nb_coupled_law`), on the feedforward rows of
        :func:`vsc.control.compute_feedforward` at t, t + T and t + 2T (the compiled loop
        computes the same rows with its twin,
        :func:`vsc.simulation._nb_control.nb_feedforward`).

        Raises:
            ShapeError: If ``x`` is not ``(6n,)``.
            NonFiniteError: If ``x`` has a NaN or infinite entry (a position, when
                observing).
            StiffnessRangeError: If σ_d leaves the model's range (feedforward).
            SingularDecouplingError: If the feedforward is singular at the reference.
        """
        estimator = self.estimator
        if estimator is None:
            x = self.checked_state(t, x)
            self._adapt(x)
            u = self._evaluate(t, x)
            if self.adaptation is not None:  # the torque the motors get over [t, t + T)
                self._held_tau = np.clip(u[:self.n], -self.torque_max, self.torque_max)
            return u
        x = np.array(x, dtype=float)
        if estimator.observe:
            y = x[:5 * self.n].copy()
            y[self.n:2 * self.n] = y[3 * self.n:4 * self.n] = 0.0
            self.checked_state(t, np.concatenate([y, np.zeros(self.n)]))
        else:
            x = self.checked_state(t, x)
        if self.adaptation is not None:
            self._adapt_estimated(float(t), x)
        t_law = float(t) + (estimator.delay * self.control_period if estimator.started
                            else 0.0)
        # the torque the motors get over [t, t + T) (the estimator's motor side): with a
        # delay the oldest input already sent (clipped when it was sent), else this one
        acting = (estimator.sent[0, :self.n].copy()
                  if estimator.delay and estimator.started else None)
        u = self._evaluate(t_law, np.ascontiguousarray(x, dtype=float), t_sample=float(t))
        if self.adaptation is not None:
            self._held_tau = (acting if estimator.delay else
                              np.clip(u[:self.n], -self.torque_max, self.torque_max))
        return u

    def _adapt(self, x: np.ndarray) -> None:
        """The estimator's sample at the state x (measured or estimated); the model update."""
        if self.adaptation is None:
            return
        n = self.n
        if self.adaptation.update(x[:n], x[n:2 * n], x[2 * n:3 * n], x[4 * n:5 * n],
                                  dtheta=x[3 * n:4 * n], tau=self._held_tau,
                                  ds=x[5 * n:]):
            self._use_model(self.adaptation.plant())

    def _adapt_estimated(self, t: float, measured: np.ndarray) -> None:
        """The estimator's sample on the observer's x̂_j (its q̇, θ̇, ṡ), once it has settled.

        x̂_j is the estimate the law's kernel computes next from the same prior and gain
        (:meth:`StateEstimator.estimate`: it reads the estimator's state, changes
        nothing). The estimator is fed from ``adapt_start`` [s] after the run's start
        (default 5/α_o with the observer, 0 with measured rates): before, the observer's
        error from its first sample (the reference's rates) still dominates its rates.
        """
        estimator = self.estimator
        if t - self._t0 < self._adapt_start():
            return
        nominal = self._feedforward(t)[0]
        self._adapt(estimator.estimate(t, measured, nominal))

    def _adapt_start(self) -> float:
        """The delay [s] after the run's start before the estimator is fed (``adapt_start``)."""
        if self.adapt_start is not None:
            return self.adapt_start
        if self.estimator is not None and self.estimator.observe:
            return 5.0 / self.observer_decay_rate
        return 0.0

    def _use_model(self, plant: Any) -> None:
        """Take ``plant`` as the controller's model: the feedforward's cache is dropped.

        Grid designs already made are kept (the law interpolates between two of them);
        those reached later are designed on the new model. The state estimator's model
        (the observer's time update and the delay predictor) is the new one from the
        next sample, and so are its gains at the grid points reached later.
        """
        self.plant = plant
        self._feedforwards.clear()
        if self.estimator is not None:
            self.estimator.use_model(plant)

    def _evaluate(self, t: float, x: np.ndarray, t_sample: float | None = None) -> np.ndarray:
        """The law's kernel at (t [s], x ``(6n,)`` checked): u ``(2n,)``.

        With ``t_sample`` (the sample time t_j; t is then the law's instant t_j + dT) the
        kernel with the estimator (:func:`vsc.control._coupled_kernels.nb_estimated_law`)
        on the measurement x, else the law alone
        (:func:`vsc.control._coupled_kernels.nb_coupled_law`).
        """
        from vsc.control._coupled_kernels import nb_coupled_law, nb_estimated_law

        T = self.control_period
        _, ff0, qd0 = self._feedforward(t)
        _, ff1, qd1 = self._feedforward(t + T)
        _, ff2, _ = self._feedforward(t + 2 * T)
        schedule = self._schedule_at(float(t))
        u = np.empty(2 * self.n)
        estimator = self.estimator
        if t_sample is None or estimator is None:
            ok = nb_coupled_law(self._law(schedule), self._stiffness_params, float(t), x,
                                qd0, qd1, ff0, ff1, ff2, self.integral, u)
        else:
            constants = estimator.constants(self._observer_schedule_at(t_sample)
                                            if estimator.observe else None)
            ok = nb_estimated_law(self._law(schedule, constants), estimator.model, t_sample,
                                  float(t), x, qd0, qd1, ff0, ff1, ff2, self.integral,
                                  estimator.buffer, u)
        if not ok:  # (not reached: the schedules are designed for t)
            raise ParameterError("t", t, f"a time in the gain schedule {schedule.span} s")
        return u

    def describe(self) -> dict:
        """JSON-able description with the design (period, decay rate, weights)."""
        out = super().describe()
        out.update(control_period=self.control_period, decay_rate=self.decay_rate,
                   weights=list(self.weights), stiffness_gains=list(self.stiffness_gains),
                   schedule_step=self.schedule_step,
                   torque_max=[float(v) if np.isfinite(v) else None for v in self.torque_max],
                   observer_decay_rate=self.observer_decay_rate,
                   observer_trust=self.observer_trust,
                   observer_substeps=self.observer_substeps,
                   estimator=None if self.estimator is None else {
                       "observer": self.estimator.observe, "delay": self.estimator.delay},
                   adapt=None if self.adaptation is None else self.adaptation.describe())
        return out


def _positive(name: str, value: Any, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0.0):
        raise ParameterError(name, value, f"a finite number > 0 {unit}")
    return v


def _limits(plant: Any, value: Any, n: int) -> np.ndarray:
    """The torque limits ``(n,)`` [N m] (inf: unlimited), default the model's VSA file's."""
    if value is None:
        value = getattr(getattr(plant, "params", None), "torque_max", None)
    if value is None:
        return np.full(n, np.inf)
    try:
        arr = np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)))
    except (TypeError, ValueError):
        arr = np.full(n, np.nan)
    if isinstance(value, bool) or np.any(np.isnan(arr)) or np.any(arr <= 0.0):
        raise ParameterError("torque_max", value, f"a number or {n} numbers > 0 [N m] "
                             "(inf: unlimited)")
    return arr
