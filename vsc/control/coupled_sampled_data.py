"""A digital controller stable by design on the coupled arm: gain-scheduled discrete LQR.

The per-joint design (:class:`vsc.control.sampled_data.SampledDataController`) ignores
the off-diagonal terms of M(q)⁻¹ and the gravity/Coriolis Jacobians, so its poles are not
the closed loop's on a coupled arm (issue 16: −7.2 ± 38j s⁻¹ on the two-link arm at
q = 0, unstable on the Panda). This one designs on the full coupled linearization
(:mod:`vsc.control.coupled_design`) along the reference, so every closed-loop eigenvalue
of the linearized one-sample map outside the stiffness loop has |z| ≤ e^{−αT}.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsc.control.base import Controller
from vsc.control.coupled_design import ChainDesign, design_at
from vsc.control.feedforward import compute_feedforward
from vsc.control.sampled_data import (
    PAPER_STIFFNESS_GAINS,
    IntegratorState,
    check_sampled_data_inputs,
    delta_coefficients,
)
from vsc.exceptions import ControlModeError, ParameterError

__all__ = ["CoupledSampledDataController", "DEFAULT_WEIGHTS"]

#: LQR state weights per joint on (e_q [rad], e_q̇ [rad/s], e_θ [rad], e_θ̇ [rad/s],
#: w [rad s]) and the torque weight [1/(N m)²], before the scaling by the arm (see the
#: class doc).
DEFAULT_WEIGHTS = (1.0, 0.0, 0.0, 0.0, 10.0)

#: The backend note of ``meta["backend_note"]`` (the law runs in Python).
BACKEND_NOTE = ("CoupledSampledDataController has no compiled form yet: backend 'auto' "
                "ran the Python loop")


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

    Assumptions: the full state is measured at the samples with no delay; the input is
    held (ZOH). Proved (on the design model at each grid instant): |z| < e^{−αT};
    measured (on the true plant): the eigenvalues of the one-sample map at set-points
    (:func:`vsc.control.analysis.closed_loop_poles`) and the runs of tests/.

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

    Raises:
        IncompatibleControllerError: For a constant-stiffness model (no stiffness input).
        ParameterError: For a missing reference, or a non-positive period, decay rate,
            schedule step, weight, stiffness gain or torque limit.
    """

    name = "sampled_data"
    #: Designed on the exact ZOH model: checked before a run
    #: (:func:`vsc.control.sampling.check_sampling`).
    zoh_design = True
    #: Why ``backend="auto"`` runs this law in Python (recorded in meta).
    backend_note = BACKEND_NOTE

    def __init__(self, plant, q_ref, k_ref, control_period: float = 1e-3,
                 decay_rate: float = 30.0, weights: Sequence[float] = DEFAULT_WEIGHTS,
                 stiffness_gains: Sequence[float] = PAPER_STIFFNESS_GAINS,
                 schedule_step: float = 0.01, torque_max: Any = None):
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
        self.integral = np.zeros(self.n)
        self._designs: dict[int, ChainDesign] = {}
        self._feedforwards: dict[int, np.ndarray] = {}
        self._t0 = 0.0
        from vsc.stiffness.kernels import stiffness_table

        # the compiled stiffness parameters nb_stiffness_loop reads (as the compiled loop's)
        self._stiffness_params = stiffness_table(plant.stiffness.compiled_params(self.n))

    @property
    def tolerated_decay(self) -> float:
        """α [1/s]: the decay rate above which an aliased mode costs the design nothing.

        The DARE of (e^{αT} Φ, e^{αT} Γ) only needs such a mode stabilizable, so the
        pre-flight check does not count it (:func:`vsc.control.sampling.check_sampling`).
        """
        return self.decay_rate

    # ------------------------------------------------------------------ state
    def prepare_run(self, mode: str, control_period: float, t0: float = 0.0) -> None:
        """Check a simulation's settings, reset the integrators, anchor the schedule at t0.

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
        self.reset()

    def reset(self) -> None:
        """Zero the integrators of the position error."""
        self.integral[:] = 0.0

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

    def _grid_design(self, index: int) -> ChainDesign:
        found = self._designs.get(index)
        if found is None:
            found = self.design(self._t0 + index * self.schedule_step)
            if len(self._designs) > 4:  # the run moves forward: keep the neighbours only
                for key in [k for k in self._designs if abs(k - index) > 2]:
                    del self._designs[key]
            self._designs[index] = found
        return found

    def scheduled_gains(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(K, offset map) at t [s], interpolated linearly between the grid's designs."""
        r = (float(t) - self._t0) / self.schedule_step
        i = math.floor(r + 1e-9)
        a = max(0.0, r - i)
        lo = self._grid_design(i)
        if a < 1e-9:
            return lo.gain, lo.offset
        hi = self._grid_design(i + 1)
        return ((1.0 - a) * lo.gain + a * hi.gain, (1.0 - a) * lo.offset + a * hi.offset)

    def designed_poles(self, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Designed discrete poles at t [s]: all ``(7n,)`` and the stiffness loop's ``(2n,)``.

        The link/motor ones are the design model's closed-loop eigenvalues at t (each
        |z| < e^{−αT}), the stiffness ones e^{λT} of λ² + P_k1 λ + P_k0 per joint.
        """
        stiff = np.tile(np.exp(np.asarray(self.stiffness_poles, dtype=complex)
                               * self.control_period), self.n)
        return np.concatenate([self.design(t).poles, stiff]), stiff

    # ------------------------------------------------------------------ law
    def _feedforward(self, t: float, cache: bool = True) -> np.ndarray:
        """Rows (x_d, ff (6, n), q_d rows (5, n)) at t: ff = θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d."""
        key = round(float(t) / self.control_period * 1e3)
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
        """The input to hold over [t, t + T) at the sample (t [s], x); advances the integrators.

        Raises:
            ShapeError: If ``x`` is not ``(6n,)``.
            NonFiniteError: If ``x`` has a NaN or infinite entry.
            StiffnessRangeError: If σ_d leaves the model's range (feedforward).
            SingularDecouplingError: If the feedforward is singular at the reference.
        """
        from vsc.control._sampled_data_kernels import nb_stiffness_loop

        n, T = self.n, self.control_period
        x = self.checked_state(t, x)
        _, ff0, qd0 = self._feedforward(t)
        _, ff1, qd1 = self._feedforward(t + T)
        _, ff2, _ = self._feedforward(t + 2 * T)
        K, offset = self.scheduled_gains(t)
        tau_bar = 0.5 * (ff0[4] + ff1[4])
        off = offset @ ((ff1[4] - ff0[4]) / T)
        e = np.concatenate([x[:n] - qd0[0], x[n:2 * n] - qd0[1] - off[:n],
                            x[2 * n:3 * n] - ff0[0] - off[n:2 * n],
                            x[3 * n:4 * n] - ff0[1] - off[2 * n:3 * n], self.integral])
        u = np.empty(2 * n)
        u[:n] = tau_bar + off[3 * n:] - K @ e
        # anti-windup (conditional integration): a joint whose torque is beyond its limit
        # (the actuator clips it) does not integrate its error this sample
        free = np.abs(u[:n]) <= self.torque_max
        self.integral += np.where(free, T * (x[:n] - qd0[0]), 0.0)
        nb_stiffness_loop(self._stiffness_params, T, self._stiffness_coeffs, x, qd0, qd1,
                          ff0, ff1, ff2, u)
        return u

    def describe(self) -> dict:
        """JSON-able description with the design (period, decay rate, weights)."""
        out = super().describe()
        out.update(control_period=self.control_period, decay_rate=self.decay_rate,
                   weights=list(self.weights), stiffness_gains=list(self.stiffness_gains),
                   schedule_step=self.schedule_step,
                   torque_max=[float(v) if np.isfinite(v) else None for v in self.torque_max])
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
