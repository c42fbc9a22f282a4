"""The practitioner's baseline: motor-side PD plus the Sec. III feedforward."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from vsc._validation import as_vector, check_plant
from vsc.control.adaptation import (
    DEFAULT_CONFIDENCE,
    DEFAULT_FACTOR_RANGE,
    adaptation_for,
    check_adapt,
)
from vsc.control.base import Controller, law_array, stiffness_range_arrays
from vsc.control.feedforward import compute_feedforward
from vsc.exceptions import ParameterError
from vsc.stiffness.kernels import joint_flag


@njit(cache=True, error_model="numpy")
def nb_motor_pd(ff, x, kp, kv, ks, gamma, stiffness_input, u):  # pragma: no cover - compiled
    """The motor PD plus feedforward u = [τ; u_k] at state x (both backends' law).

    Args:
        ff: The Sec. III feedforward ``(6, n)``: θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d.
        x: State ``(6n,)``.
        kp: K_P ``(n,)`` [N m/rad].
        kv: K_D ``(n,)`` [N m s/rad].
        ks: ``[ω_s², 2 ζ_s ω_s]`` [s⁻², s⁻¹].
        gamma: γ of s̈ = β + γ u_k at x ``(n,)`` (unused without stiffness input).
        stiffness_input: False for a constant stiffness (u_k = 0); a bool, or one 0/1 per
            joint ``(n,)`` for a mixed arm.
        u: Output ``(2n,)``.
    """
    n = kp.shape[0]
    for i in range(n):
        th = x[2 * n + i]
        dth = x[3 * n + i]
        u[i] = ff[4, i] + kp[i] * (ff[0, i] - th) + kv[i] * (ff[1, i] - dth)
        if not joint_flag(stiffness_input, i):
            u[n + i] = 0.0
        else:
            s = x[4 * n + i]
            ds = x[5 * n + i]
            u[n + i] = ff[5, i] + (ks[0] * (ff[2, i] - s) + ks[1] * (ff[3, i] - ds)) / gamma[i]


class MotorPDLaw(NamedTuple):
    """The constants of the compiled motor PD plus feedforward.

    Attributes:
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad] (the feedforward's range check).
        kp: Motor position gains K_P ``(n,)`` [N m/rad].
        kv: Motor velocity gains K_D ``(n,)`` [N m s/rad].
        ks: Stiffness-side PD gains ``[ω_s², 2 ζ_s ω_s]`` [s⁻², s⁻¹].
    """

    k_low: np.ndarray
    k_high: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
    ks: np.ndarray


class MotorPDController(Controller):
    """τ = τ_d + K_P (θ_d − θ) + K_D (θ̇_d − θ̇), plus a PD on the stiffness side.

    τ_d, θ_d, θ̇_d are the inverse-dynamics feedforward of Sec. III, so the
    gravity compensation g(q_d) is inside τ_d (eq. (15), N includes gravity).
    This is the usual joint-level controller of elastic-joint arms: it uses the
    motor positions only, plus the nominal torques. The stiffness side gets
    u_k = u_k,d + (ω_s² (s_d − s) + 2 ζ_s ω_s (ṡ_d − ṡ))/γ, a PD that acts on
    s̈ (for the direct model it shapes τ̈_k = k̈).

    Defaults place the motor loop at ω_m [rad/s] with damping ζ_m on the motor
    inertia: K_P = B ω_m², K_D = 2 ζ_m B ω_m.

    A rigid joint (:class:`vsc.stiffness.RigidJoint`) has no motor position apart from q:
    there τ = τ_d + K_P (q_d − q) + K_D (q̇_d − q̇) with the Sec. III torque τ_d (its row of
    rnea(q_d, q̇_d, q̈_d) plus friction) and u_k = 0.

    Args:
        plant: The arm.
        q_ref: Desired link positions q_d(t) [rad], C⁴ (for the feedforward).
        k_ref: Desired joint stiffness σ_d(t) [N m/rad], C² (None for constant stiffness).
        kp: Motor position gains K_P [N m/rad], scalar or ``(n,)``; default B ω_m².
        kd: Motor velocity gains K_D [N m s/rad], scalar or ``(n,)``; default 2 ζ_m B ω_m.
        motor_bandwidth: ω_m [rad/s] for the default gains.
        motor_damping_ratio: ζ_m for the default gains.
        stiffness_bandwidth: ω_s [rad/s] of the stiffness-side PD.
        stiffness_damping_ratio: ζ_s of the stiffness-side PD.
        adapt: What to estimate online (default none; any of ``"payload"``,
            ``"link_inertia"``, ``"motor_inertia"``,
            :class:`vsc.control.adaptation.ModelEstimator`): the feedforward's model
            carries the estimate, and the default gains follow an estimated B. Sampled
            mode only (the estimator runs at the control samples); a run with it takes
            the Python loop.
        adapt_every: Samples between two updates of the model (default 10).
        adapt_filter_bandwidth: λ [1/s] of the estimator's filter (default 5).
        adapt_forgetting_time: Its forgetting time constant [s] (default inf: none).
        adapt_mass_max: Upper bound of the estimated mass [kg] (default: the link mass).
        adapt_confidence: The gate of the model (a fraction in (0, 1], default 0.01):
            a group's estimate enters it once its standard errors are below this
            fraction of its scale (as ``sampled_data``'s).
        adapt_factor_range: ``[λ_min, λ_max]`` (× nominal; default [0.1, 10]): the
            bounds of the link factors and of B / B_nom.
        adapt_dead_zone: The link side's dead zone [N m] (default None: 1e-5 of the
            largest nominal gravity torque at q = 0).

    Raises:
        ParameterError: If a gain is negative, a bandwidth not positive or ``adapt``
            names an unknown parameter.
    """

    name = "motor_pd"

    def __init__(self, plant, q_ref, k_ref=None, kp=None, kd=None,
                 motor_bandwidth: float = 300.0, motor_damping_ratio: float = 1.0,
                 stiffness_bandwidth: float = 50.0, stiffness_damping_ratio: float = 1.0,
                 adapt: Sequence[str] = (), adapt_every: int = 10,
                 adapt_filter_bandwidth: float = 5.0, adapt_forgetting_time: float = math.inf,
                 adapt_mass_max: float | None = None,
                 adapt_confidence: float = DEFAULT_CONFIDENCE,
                 adapt_factor_range: Sequence[float] = DEFAULT_FACTOR_RANGE,
                 adapt_dead_zone: float | None = None):
        check_plant(plant)
        self.adapt = check_adapt(adapt)
        self._adapt_settings = (adapt_every, adapt_filter_bandwidth, adapt_forgetting_time,
                                adapt_mass_max, adapt_confidence, adapt_factor_range,
                                adapt_dead_zone)
        #: The run's online estimator (made by :meth:`prepare_run`; None without ``adapt``).
        self.adaptation = None
        self.nominal_plant = plant
        self._held_tau: np.ndarray | None = None
        self._default_gains = (kp is None, kd is None)  # redesigned on an estimated B
        self._constant = not getattr(plant.stiffness, "has_stiffness_input", True)
        inputs = plant.stiffness.stiffness_inputs(plant.n)
        # one flag for the arm, or one per joint on a mixed arm (0 on its constant joints)
        self._inputs = bool(inputs[0]) if inputs.all() or not inputs.any() \
            else inputs.astype(np.int64)
        if self._constant:
            self.stiffness_order = 0
            k_ref = None
        super().__init__(plant, q_ref, k_ref)
        for name, value in (("motor_bandwidth", motor_bandwidth),
                            ("stiffness_bandwidth", stiffness_bandwidth),
                            ("motor_damping_ratio", motor_damping_ratio),
                            ("stiffness_damping_ratio", stiffness_damping_ratio)):
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(name, value, "a finite number > 0")
        cB = plant.stiffness.inertia_factors(plant.n) * np.asarray(plant.params.motor_inertia,
                                                                    float)
        self.kp = (cB * motor_bandwidth**2 if kp is None else as_vector("kp", kp, self.n))
        self.kd = (2 * motor_damping_ratio * cB * motor_bandwidth if kd is None
                   else as_vector("kd", kd, self.n))
        for name, gain in (("kp", self.kp), ("kd", self.kd)):
            if np.any(gain < 0):
                raise ParameterError(name, gain.tolist(), "gains >= 0")
        self.ks_p = stiffness_bandwidth**2
        self.ks_d = 2 * stiffness_damping_ratio * stiffness_bandwidth
        #: Which joints are rigid ``(n,)``: there the PD acts on q, q̇ (θ is not a state).
        self.rigid = np.asarray(getattr(plant, "rigid", np.zeros(plant.n, dtype=bool)),
                                dtype=bool)
        law = self.compiled_law()
        self._gains = (law.kp, law.kv, law.ks)
        self._settings = {"motor_bandwidth": motor_bandwidth,
                          "motor_damping_ratio": motor_damping_ratio,
                          "stiffness_bandwidth": stiffness_bandwidth,
                          "stiffness_damping_ratio": stiffness_damping_ratio}

    def prepare_run(self, mode: str, control_period: float, t0: float = 0.0,
                    sensing: Any = None) -> None:
        """With ``adapt``: a fresh estimator at the run's control period (sampled only).

        Raises:
            ParameterError: Named ``mode``, for ``adapt`` in continuous mode.
        """
        self.plant = self.nominal_plant
        self.adaptation = None
        self._held_tau = None
        law = self.compiled_law()
        self._gains = (law.kp, law.kv, law.ks)
        if not self.adapt:
            return
        if mode != "sampled":
            raise ParameterError("mode", mode, "'sampled' for motor_pd with adapt = "
                                 f"{list(self.adapt)} (the estimator runs at the control "
                                 "samples)")
        self.adaptation = adaptation_for(self.nominal_plant, self.adapt, control_period,
                                         *self._adapt_settings)
        self.adaptation.set_sensing(sensing)

    @property
    def backend_note(self) -> str | None:
        """Why ``backend="auto"`` runs the Python loop (recorded in meta), or None."""
        if self.adaptation is None:
            return None
        return ("the online estimation ([controller] adapt) runs in Python: backend 'auto' "
                "ran the Python loop")

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """The PD + feedforward input at time t [s] and state x."""
        n = self.n
        x = self.checked_state(t, x)
        if self.adaptation is not None and self.adaptation.update(
                x[:n], x[n:2 * n], x[2 * n:3 * n], x[4 * n:5 * n], dtheta=x[3 * n:4 * n],
                tau=self._held_tau, ds=x[5 * n:]):
            self._use_model(self.adaptation.plant())
        qd, kd = self.reference_derivatives(t)
        ff = compute_feedforward(self.plant, qd, kd, time=t)
        gamma = np.zeros(n)
        if not self._constant:
            gamma[:] = self.plant.stiffness.dynamics(x[:n], x[2 * n:3 * n], x[4 * n:5 * n],
                                                     x[5 * n:])[1]
        u = np.empty(2 * n)
        nb_motor_pd(np.array([ff.theta, ff.dtheta, ff.s, ff.ds, ff.tau, ff.u_k]), x,
                    self._gains[0], self._gains[1], self._gains[2], gamma,
                    self._inputs, u)
        rigid = self.rigid
        if rigid.any():  # no motor position apart from q: the PD acts on q
            pd = (ff.tau + self._gains[0] * (qd[0] - x[:n])
                  + self._gains[1] * (qd[1] - x[n:2 * n]))
            u[:n][rigid] = pd[rigid]
            u[n:][rigid] = 0.0
        if self.adaptation is not None:
            self._held_tau = u[:n].copy()
        return u

    def _use_model(self, plant: Any) -> None:
        """Take ``plant`` as the model: the feedforward's, and the default gains' B."""
        self.plant = plant
        if self._default_gains != (False, False):
            law = self.compiled_law()
            cB = plant.stiffness.inertia_factors(self.n) * np.asarray(
                plant.params.motor_inertia, float)
            wm, zm = self._settings["motor_bandwidth"], self._settings["motor_damping_ratio"]
            kp = cB * wm ** 2 if self._default_gains[0] else self.kp
            kd = 2 * zm * cB * wm if self._default_gains[1] else self.kd
            self._gains = (law_array(kp, (self.n,)), law_array(kd, (self.n,)), law.ks)

    def compiled_law(self) -> MotorPDLaw:
        """The gains of this law for the compiled loop."""
        n = self.n
        return MotorPDLaw(*stiffness_range_arrays(self.plant), law_array(self.kp, (n,)),
                          law_array(self.kd, (n,)), law_array((self.ks_p, self.ks_d), (2,)))

    def describe(self) -> dict:
        """JSON-able description, with the gains."""
        out = super().describe()
        out.update(self._settings, kp=self.kp.tolist(), kd=self.kd.tolist(),
                   adapt=list(self.adapt))
        return out
