"""Online estimation of a payload on the last link, inside a digital controller.

A variable-stiffness arm measures the torque that drives its links: the spring torque
φ(q, θ, s) of the device model at the encoders. The link equation
``M(q) q̈ + C(q, q̇) q̇ + g(q) + D_l q̇ = −φ`` is linear in the inertial parameters π,
and in its momentum (Lagrange) form it needs no acceleration
(:mod:`vsc.dynamics.regressor`):

    d/dt (Y_p π + b_a q̇) − (Y_T − Y_g) π = −φ − D_l q̇.

A payload adds ψ (10 parameters) to the last body's π. Filtering both sides with
H² = (λ/(s + λ))² (the filter of a derivative is λ (H[X] − H²[X]), no differentiation;
the second order keeps a velocity's sample-to-sample noise, a backward difference of
encoder counts, out of the momentum term, which H alone would pass as λ (X − H[X])):

    G ψ = y,   G = λ (H[A] − H²[A]) − H²[B],   y = H²[c] − λ (H[a] − H²[a]) + H²[b],

with A, B the last body's columns of Y_p and Y_T − Y_g, a, b the nominal model's
momentum and ∂T/∂q − g, and c = −φ − D_l q̇ (each filter state starts at zero, the
filters of the momenta at the first sample's value). The filters are discretized
exactly for signals linear between the samples (first-order hold).

A point payload of mass m at c (the last joint's frame) has ψ(p) = [m, h, (|h|² 1 − h hᵀ)/m]
with p = (m, h = m c): linear in (m, h), quadratic over m in the rotational part. The
estimator (:class:`PayloadEstimator`) is recursive least squares on the linearized
regressor Φ = G ∂ψ/∂p at the current estimate (a Gauss–Newton step per sample; exact in
m and h, whose columns alone a purely linear law would use), with

- a dead zone: no update while every joint's prediction error is below ``dead_zone``
  [N m] plus, with encoders of quantum Δ (:meth:`PayloadEstimator.set_sensing`), the
  spring torque's quantization bound σ_j Δ (σ_j the joint stiffness at the sample: q and
  θ each rounded by Δ/2 move δ = q − θ by at most Δ, φ by about σ Δ; the filter H has a
  positive impulse response of unit integral, so the filtered error obeys the same
  bound; so does H²),
- exponential forgetting (time constant ``forgetting_time``) only while the covariance's
  trace is below its initial value (bounded covariance: no wind-up without excitation),
- a projection after every update onto 0 ≤ m ≤ ``mass_max`` and |c| ≤ ``radius_max``
  (the cone |h| ≤ r m: a physically consistent point mass).

docs/adaptive.md states what is proved and what is only measured.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from vsc.exceptions import ParameterError

__all__ = ["ADAPT_PARAMETERS", "PayloadEstimator", "adaptation_for", "check_adapt",
           "estimates_meta", "payload_jacobian",
           "payload_parameters", "plant_with_payload", "project_payload", "true_payload"]

#: The names ``[controller] adapt`` accepts.
ADAPT_PARAMETERS: tuple[str, ...] = ("payload",)

#: Default filter bandwidth λ [1/s] of the filtered momentum form.
DEFAULT_FILTER_BANDWIDTH = 5.0

#: Default forgetting time constant [s] (forgetting factor e^{−T/τ} per sample): none
#: (the payload is taken as constant; the covariance then only decreases).
DEFAULT_FORGETTING_TIME = math.inf

#: Default samples between two updates of the controller's model.
DEFAULT_UPDATE_EVERY = 10

#: Mass floor [kg] of the rotational part's 1/m (|h| ≤ r m keeps it bounded anyway).
_MASS_FLOOR = 1e-9


def check_adapt(value: Any) -> tuple[str, ...]:
    """The names of ``adapt``, checked: a list (or tuple) of :data:`ADAPT_PARAMETERS`.

    Raises:
        ParameterError: For a value that is not a list of strings, or an unknown or
            repeated name (the message lists the valid ones).
    """
    if value is None:
        return ()
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ParameterError("adapt", value, f"a list of names from {list(ADAPT_PARAMETERS)} "
                             "(e.g. [\"payload\"])")
    names = []
    for item in value:
        if not isinstance(item, str) or item not in ADAPT_PARAMETERS:
            raise ParameterError("adapt", item, f"one of {list(ADAPT_PARAMETERS)}")
        if item in names:
            raise ParameterError("adapt", list(value), "names given once each")
        names.append(item)
    return tuple(names)


def payload_parameters(p: np.ndarray) -> np.ndarray:
    """ψ(p): the 10 inertial parameters of a point mass from p = (m [kg], h = m c [kg m]).

    Pinocchio's order (``Inertia.toDynamicParameters``): m, m c, then I_xx, I_xy, I_yy,
    I_xz, I_yz, I_zz about the frame's origin [kg m²] (0 for m = 0).
    """
    m, h = float(p[0]), np.asarray(p[1:4], dtype=float)
    inv = 1.0 / max(m, _MASS_FLOOR)
    hx, hy, hz = h
    return np.array([m, hx, hy, hz, (hy * hy + hz * hz) * inv, -hx * hy * inv,
                     (hx * hx + hz * hz) * inv, -hx * hz * inv, -hy * hz * inv,
                     (hx * hx + hy * hy) * inv])


def payload_jacobian(p: np.ndarray) -> np.ndarray:
    """∂ψ/∂p ``(10, 4)`` at p = (m, h) (:func:`payload_parameters`)."""
    m, (hx, hy, hz) = float(p[0]), np.asarray(p[1:4], dtype=float)
    inv = 1.0 / max(m, _MASS_FLOOR)
    inv2 = inv * inv
    jac = np.zeros((10, 4))
    jac[0, 0] = 1.0
    jac[1, 1] = jac[2, 2] = jac[3, 3] = 1.0
    # rows 4..9: I_xx, I_xy, I_yy, I_xz, I_yz, I_zz; columns m, h_x, h_y, h_z
    jac[4] = [-(hy * hy + hz * hz) * inv2, 0.0, 2 * hy * inv, 2 * hz * inv]
    jac[5] = [hx * hy * inv2, -hy * inv, -hx * inv, 0.0]
    jac[6] = [-(hx * hx + hz * hz) * inv2, 2 * hx * inv, 0.0, 2 * hz * inv]
    jac[7] = [hx * hz * inv2, -hz * inv, 0.0, -hx * inv]
    jac[8] = [hy * hz * inv2, 0.0, -hz * inv, -hy * inv]
    jac[9] = [-(hx * hx + hy * hy) * inv2, 2 * hx * inv, 2 * hy * inv, 0.0]
    return jac


def project_payload(p: np.ndarray, mass_max: float, radius_max: float) -> np.ndarray:
    """The payload p = (m, h) projected onto 0 ≤ m ≤ mass_max, |h| ≤ radius_max · m.

    Returns a new array.

    The Euclidean projection onto the cone |h| ≤ r m (a second-order cone), then m
    clipped to ``mass_max`` with h scaled to stay inside the cone.
    """
    m, h = float(p[0]), np.array(p[1:4], dtype=float)
    r = float(radius_max)
    norm = float(np.linalg.norm(h))
    if norm > r * m:
        if r * norm <= -m:  # in the polar cone: the apex
            m, h = 0.0, np.zeros(3)
        else:
            scale = (m + r * norm) / (1.0 + r * r)  # the cone's point nearest (m, h)
            m, h = scale, h * (r * scale / norm)
    if m > mass_max:
        h = h * (mass_max / m)
        m = mass_max
    return np.array([max(m, 0.0), *h])


def plant_with_payload(nominal: Any, mass: float, position: np.ndarray) -> Any:
    """The nominal arm with a point mass [kg] at ``position`` [m] on its last link.

    The nominal plant's stiffness model and parameters are shared (the controller's own
    model, :func:`vsc.model.perturbed_plant` adds the payload the same way to a plant).
    """
    from vsc.model import VariableStiffnessArm

    model = nominal.model.copy()
    n = nominal.n
    if mass > 0.0:
        model.inertias[n] = model.inertias[n] + pin.Inertia(
            float(mass), np.asarray(position, dtype=float), np.zeros((3, 3)))
    arm = nominal.arm
    try:
        import dataclasses

        arm = dataclasses.replace(arm, model=model)
    except TypeError:
        import copy

        arm = copy.copy(arm)
        object.__setattr__(arm, "model", model)
    return VariableStiffnessArm(arm, nominal.stiffness, nominal.params)


class PayloadEstimator:
    """Recursive estimate of a point payload's mass and centre of mass on the last link.

    Reads at each control sample the measured q, q̇ (or the controller's estimate of q̇),
    θ and s; every ``update_every`` samples the controller takes :meth:`plant` as its
    model. See the module doc for the law.

    Args:
        plant: The controller's nominal model (no payload).
        control_period: T [s] between two samples.
        filter_bandwidth: λ [1/s] of the filtered momentum form.
        forgetting_time: τ [s]: forgetting factor e^{−T/τ} (applied while the
            covariance's trace is below its initial value; default inf: none).
        mass_max: Upper bound of the estimated mass [kg] (default: the arm's total link
            mass).
        radius_max: Bound of |c| [m] (default: the distance from the last joint's
            origin to the first joint's, plus the last link's centre of mass, at q = 0:
            the arm's size).
        dead_zone: No update while max |prediction error| is below it [N m] (default
            1e-4 of the nominal gravity torque at q = 0, at least 1e-9).
        update_every: Samples between two updates of :meth:`plant`.
        torque_scale: r [N m]: the measurement weight of the least squares, R = r² 1
            (default 1e-3 N m; with encoders at least (σ_j Δ)² per joint).
        confidence: The controller takes the estimate once the mass's standard error
            √P_mm is below this fraction of ``mass_max`` (default 0.01).

    Raises:
        ParameterError: For a non-positive period, bandwidth, time, bound or count.
    """

    #: Names and units of :attr:`logged` (mass, then the centre of mass c = h/m).
    names: tuple[str, ...] = ("payload_mass", "payload_com_x", "payload_com_y",
                              "payload_com_z")
    units: tuple[str, ...] = ("kg", "m", "m", "m")

    def __init__(self, plant: Any, control_period: float,
                 filter_bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
                 forgetting_time: float = DEFAULT_FORGETTING_TIME,
                 mass_max: float | None = None, radius_max: float | None = None,
                 dead_zone: float | None = None, update_every: int = DEFAULT_UPDATE_EVERY,
                 torque_scale: float = 1e-3, confidence: float = 0.01):
        self.nominal = plant
        self.n = n = plant.n
        model = plant.model
        self.period = _positive("control_period", control_period, "[s]")
        self.bandwidth = _positive("adapt_filter_bandwidth", filter_bandwidth, "[1/s]")
        self.forgetting_time = _positive("adapt_forgetting_time", forgetting_time, "[s]",
                                         infinite=True)
        masses = [float(model.inertias[j].mass) for j in range(1, model.njoints)]
        if mass_max is None:
            mass_max = sum(masses)
        self.mass_max = _positive("adapt_mass_max", mass_max, "[kg]")
        if radius_max is None:
            data = model.createData()
            pin.forwardKinematics(model, data, pin.neutral(model))
            reach = float(np.linalg.norm(data.oMi[n].translation - data.oMi[1].translation))
            radius_max = reach + float(np.linalg.norm(model.inertias[n].lever)) + 0.1
        self.radius_max = _positive("adapt_radius_max", radius_max, "[m]")
        if (isinstance(update_every, bool) or int(update_every) != update_every
                or update_every < 1):
            raise ParameterError("adapt_every", update_every, "an integer >= 1 (samples)")
        self.update_every = int(update_every)
        self.torque_scale = _positive("adapt_torque_scale", torque_scale, "[N m]")
        self.confidence = _positive("adapt_confidence", confidence, "(a fraction)")
        self._data = model.createData()
        self._model = model
        self._pi = np.concatenate([np.asarray(model.inertias[j].toDynamicParameters(),
                                              dtype=float) for j in range(1, model.njoints)])
        self._armature = np.asarray(model.armature, dtype=float).reshape(n)
        self._damping = np.asarray(plant.params.link_damping, dtype=float) * np.ones(n)
        if dead_zone is None:
            g = pin.computeGeneralizedGravity(model, self._data, pin.neutral(model))
            dead_zone = max(1e-4 * float(np.max(np.abs(g))), 1e-9)
        self.dead_zone = float(dead_zone)
        if not (math.isfinite(self.dead_zone) and self.dead_zone >= 0.0):
            raise ParameterError("adapt_dead_zone", dead_zone, "a finite number >= 0 [N m]")
        e = math.exp(-self.bandwidth * self.period)
        lt = self.bandwidth * self.period
        g1 = (1.0 - e) - (1.0 - e - lt * e) / lt
        self._filter = (e, (1.0 - e) - g1, g1)  # x_f ← e x_f + g0 x_prev + g1 x
        self._forget = math.exp(-self.period / self.forgetting_time)
        self.quantum = 0.0
        self._p0 = np.diag([self.mass_max ** 2] + [(self.mass_max * self.radius_max) ** 2] * 3)
        self.reset()

    def reset(self) -> None:
        """Start afresh: no payload, the initial covariance, the filters empty."""
        self.p = np.zeros(4)
        self.cov = self._p0.copy()
        self._trace0 = float(np.trace(self._p0))
        self._previous: tuple | None = None
        self._filtered: tuple | None = None
        self.samples = 0
        self.updates = 0
        self.last_error = np.zeros(self.n)
        self.last_regressor = np.zeros((self.n, 10))

    def set_sensing(self, sensing: Any) -> None:
        """Take the run's sensors into the dead zone: the encoder quantum Δ = 2π/counts.

        Args:
            sensing: A :class:`vsc.simulation.sensing.SensingSettings` or None (exact).
        """
        counts = getattr(sensing, "encoder_counts", None)
        self.quantum = 0.0 if counts is None else 2.0 * math.pi / float(counts)

    # ------------------------------------------------------------------ estimate
    @property
    def mass(self) -> float:
        """The estimated mass m [kg]."""
        return float(self.p[0])

    @property
    def position(self) -> np.ndarray:
        """The estimated centre of mass c = h/m [m] in the last joint's frame (0 if m = 0)."""
        m = self.p[0]
        return self.p[1:4] / m if m > _MASS_FLOOR else np.zeros(3)

    @property
    def logged(self) -> np.ndarray:
        """``(4,)``: m [kg], c_x, c_y, c_z [m] (:attr:`names`, :attr:`units`)."""
        return np.concatenate([[self.mass], self.position])

    def plant(self) -> Any:
        """The nominal model with the estimated payload (:func:`plant_with_payload`)."""
        return plant_with_payload(self.nominal, self.mass, self.position)

    # ------------------------------------------------------------------ law
    def _signals(self, q: np.ndarray, dq: np.ndarray, phi: np.ndarray) -> tuple:
        """(A, B, a, b, c) at one sample: the regressor's raw signals (module doc)."""
        from vsc.dynamics.regressor import momentum_regressors

        n = self.n
        y_p, y_t, y_g = momentum_regressors(self._model, self._data, q, dq)
        y_f = y_t - y_g
        last = slice(10 * (n - 1), 10 * n)
        a = y_p @ self._pi + self._armature * dq
        b = y_f @ self._pi
        c = -phi - self._damping * dq
        return y_p[:, last].copy(), y_f[:, last].copy(), a, b, c

    def update(self, q: np.ndarray, dq: np.ndarray, theta: np.ndarray,
               s: np.ndarray) -> bool:
        """One sample: filter, predict, correct, project.

        Args:
            q: Link positions [rad] ``(n,)``.
            dq: Link velocities [rad/s] ``(n,)`` (measured or estimated).
            theta: Motor positions [rad] ``(n,)``.
            s: Stiffness coordinates ``(n,)``.

        Returns:
            Whether the controller's model should be updated now (every
            ``update_every`` samples).
        """
        phi = np.asarray(self.nominal.stiffness.elastic_torque(q, theta, s),
                         dtype=float) * np.ones(self.n)
        raw = self._signals(np.asarray(q, float), np.asarray(dq, float), phi)
        e_f, g0, g1 = self._filter
        if self._filtered is None:  # momenta's filters start at their value, the rest at 0
            A, B, a, b, c = raw
            first = (A.copy(), np.zeros_like(B), a.copy(), np.zeros_like(b), np.zeros_like(c))
            self._filtered = (first, tuple(f.copy() for f in first))
        else:
            previous = self._previous
            first = tuple(e_f * f + g0 * x0 + g1 * x1 for f, x0, x1 in
                          zip(self._filtered[0], previous[0], raw))
            second = tuple(e_f * f + g0 * x0 + g1 * x1 for f, x0, x1 in
                           zip(self._filtered[1], previous[1], first))
            self._filtered = (first, second)
        self._previous = (raw, self._filtered[0])
        self.samples += 1
        (A1, _, a1, _, _), (A2, B2, a2, b2, c2) = self._filtered
        lam = self.bandwidth
        G = lam * (A1 - A2) - B2
        y = c2 - lam * (a1 - a2) + b2
        error = y - G @ payload_parameters(self.p)
        self.last_error = error  # the prediction error of this sample [N m]
        self.last_regressor = G  # G (n, 10): the filtered equation is G ψ = y
        bound = self.dead_zone
        weight = np.full(self.n, self.torque_scale ** 2)
        if self.quantum > 0.0:
            sigma = np.abs(np.asarray(self.nominal.stiffness.joint_stiffness(q, theta, s),
                                      dtype=float)) * np.ones(self.n)
            bound = bound + sigma * self.quantum
            weight = np.maximum(weight, (sigma * self.quantum) ** 2)
        if self.samples > 1 and bool(np.any(np.abs(error) > bound)):
            phi_reg = G @ payload_jacobian(self.p)
            P = self.cov
            S = np.diag(weight) + phi_reg @ P @ phi_reg.T
            K = np.linalg.solve(S, phi_reg @ P).T
            self.p = project_payload(self.p + K @ error, self.mass_max, self.radius_max)
            P = P - K @ phi_reg @ P
            P = 0.5 * (P + P.T)
            if np.trace(P) < self._trace0:
                P = P / self._forget
            self.cov = P
        if self.samples % self.update_every == 0 and self.confident:
            self.updates += 1
            return True
        return False

    @property
    def confident(self) -> bool:
        """Whether the mass's standard error √P_mm is below ``confidence`` · m_max.

        Until then the controller keeps the nominal model: early samples, before the
        motion has excited the payload's directions, leave estimates that fit the few
        equations seen so far (at a pose held, gravity's) but not the others.
        """
        return bool(self.cov[0, 0] <= (self.confidence * self.mass_max) ** 2)

    def describe(self) -> dict:
        """JSON-able settings."""
        return {"parameters": ["payload"], "names": list(self.names),
                "units": list(self.units), "filter_bandwidth": self.bandwidth,
                "forgetting_time": self.forgetting_time, "mass_max": self.mass_max,
                "radius_max": self.radius_max, "dead_zone": self.dead_zone,
                "quantum": self.quantum,
                "update_every": self.update_every, "torque_scale": self.torque_scale,
                "confidence": self.confidence}


def adaptation_for(plant: Any, adapt: Any, control_period: float, every: int = 10,
                   filter_bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
                   forgetting_time: float = DEFAULT_FORGETTING_TIME,
                   mass_max: float | None = None) -> PayloadEstimator | None:
    """The estimator a controller's ``adapt`` option asks for, or None for none.

    Raises:
        ParameterError: For an unknown name in ``adapt`` (the message lists the valid
            ones) or an invalid setting.
    """
    names = check_adapt(adapt)
    if not names:
        return None
    return PayloadEstimator(plant, control_period, filter_bandwidth=filter_bandwidth,
                            forgetting_time=forgetting_time, mass_max=mass_max,
                            update_every=every)


def estimates_meta(controller: Any, plant: Any) -> dict[str, Any] | None:
    """``meta["estimates"]`` of a run: names, units, settings and the plant's true values.

    None when the controller estimates nothing.
    """
    estimator = getattr(controller, "adaptation", None)
    if estimator is None:
        return None
    true = true_payload(plant)
    out = estimator.describe()
    out["true"] = None if true is None else [float(v) for v in true]
    return out


def true_payload(plant: Any) -> np.ndarray | None:
    """The simulated plant's payload as logged: (m [kg], c [m]), or None if not perturbed.

    From ``plant.perturbation`` (:func:`vsc.model.perturbed_plant`). A payload without a
    position sits at the last link's centre of mass, which the combined body's centre of
    mass then is too; no payload logs m = 0 at the origin.
    """
    pert = getattr(plant, "perturbation", None)
    if not pert:
        return None
    mass = float(pert.get("payload", 0.0))
    where = pert.get("payload_position")
    if where is None:
        where = (np.asarray(plant.model.inertias[plant.n].lever, dtype=float) if mass > 0.0
                 else np.zeros(3))
    return np.concatenate([[mass], np.asarray(where, dtype=float)])


def _positive(name: str, value: Any, unit: str, infinite: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not ((math.isfinite(v) or (infinite and v == math.inf))
                                       and v > 0.0):
        what = "a number > 0 (inf: none)" if infinite else "a finite number > 0"
        raise ParameterError(name, value, f"{what} {unit}")
    return v
