"""Online estimation of the payload, the links' inertia and the motors inside a controller.

A variable-stiffness arm measures the torque that drives its links: the spring torque
φ(q, θ, s) of the device model at the encoders. The link equation
``M(q) q̈ + C(q, q̇) q̇ + g(q) + D_l q̇ = −φ`` is linear in the inertial parameters π,
and in its momentum (Lagrange) form it needs no acceleration
(:mod:`vsc.dynamics.regressor`):

    d/dt (Y_p π + b_a q̇) − (Y_T − Y_g) π = −φ − D_l q̇.

Filtering both sides with H² = (λ/(s + λ))² (the filter of a derivative is
λ (H[X] − H²[X]), no differentiation; the second order keeps a velocity's
sample-to-sample noise, a backward difference of encoder counts, out of the momentum
term, which H alone would pass as λ (X − H[X])):

    G π = y,   G = λ (H[Y_p] − H²[Y_p]) − H²[Y_T − Y_g],   y = H²[c] − λ (H[a] − H²[a]),

with a = b_a q̇ the armature's momentum and c = −φ − D_l q̇ (each filter state starts at
zero, the filters of the momenta at the first sample's value). The filters are
discretized exactly for signals linear between the samples (first-order hold); the held
motor torque τ exactly as held (zero-order hold).

The estimated π(θ̂) (:class:`ModelEstimator`) is the nominal π with

- ``"link_inertia"``: each link's 10 parameters scaled by a factor λ_i (a change of
  density: the ``[plant] link_mass`` factor of :func:`vsc.model.perturbed_plant`),
  linear in λ;
- ``"payload"``: a point mass's ψ(p) added to the last body, p = (m, h = m c):
  ψ(p) = [m, h, (|h|² 1 − h hᵀ)/m], linear in (m, h), quadratic over m in the
  rotational part.

``"motor_inertia"`` uses the motor equation c B θ̈ + c D_m θ̇ − φ = τ, filtered the same
way and linear in (B, D_m) per joint, with the damping as the derivative of c D_m θ:

    c B λ (H[θ̇] − H²[θ̇]) + c D_m λ (H[θ] − H²[θ]) = H²[τ] + H²[φ].

The estimator is recursive least squares on the regressor linearized at the current
estimate, Φ = G ∂π/∂θ̂ (a Gauss–Newton step per sample; exact in everything but the
payload's rotational part) and the motor rows, with

- a dead zone per side: no update of the link (motor) side while every joint's
  prediction error is below ``dead_zone`` (``motor_dead_zone``) [N m] plus, with
  encoders of quantum Δ (:meth:`ModelEstimator.set_sensing`), the spring torque's
  quantization bound σ_j Δ (σ_j the joint stiffness at the sample: q and θ each rounded
  by Δ/2 move δ = q − θ by at most Δ, φ by about σ Δ; the filter H has a positive
  impulse response of unit integral, so the filtered error obeys the same bound; so
  does H²),
- exponential forgetting (time constant ``forgetting_time``) only while the covariance's
  trace is below its initial value (bounded covariance: no wind-up without excitation),
- a projection after every update onto a physically consistent set: 0 ≤ m ≤ ``mass_max``
  and |c| ≤ ``radius_max`` (the cone |h| ≤ r m: a point mass), λ_i and B_j / B_nom in
  ``factor_range`` (a positive multiple of a consistent inertia is consistent), D_m ≥ 0;
  the estimates the projection does not move then take the correction it discarded
  (the nearest point in the metric P⁻¹ with the moved ones held:
  :meth:`ModelEstimator.project_in_metric`).

docs/adaptive.md states what is proved and what is only measured.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from vsc.dynamics.regressor import inertial_parameters
from vsc.exceptions import ParameterError

__all__ = ["ADAPT_PARAMETERS", "ModelEstimator", "PayloadEstimator", "adaptation_for",
           "check_adapt", "estimated_plant", "estimates_meta", "is_physically_consistent",
           "payload_jacobian", "payload_parameters", "plant_with_payload", "project_payload",
           "true_payload", "true_values"]

#: The names ``[controller] adapt`` accepts (and their order in the estimate vector).
ADAPT_PARAMETERS: tuple[str, ...] = ("payload", "link_inertia", "motor_inertia")

#: Names and units of the payload's logged estimates (mass, then c = h/m).
PAYLOAD_NAMES: tuple[str, ...] = ("payload_mass", "payload_com_x", "payload_com_y",
                                  "payload_com_z")
PAYLOAD_UNITS: tuple[str, ...] = ("kg", "m", "m", "m")

#: Default filter bandwidth λ [1/s] of the filtered momentum form.
DEFAULT_FILTER_BANDWIDTH = 5.0

#: Default forgetting time constant [s] (forgetting factor e^{−T/τ} per sample): none
#: (the parameters are taken as constant; the covariance then only decreases).
DEFAULT_FORGETTING_TIME = math.inf

#: Default samples between two updates of the controller's model.
DEFAULT_UPDATE_EVERY = 10

#: Default dead zone [N m] of the motor equations (their B θ̈ is about 1e-3 of φ).
DEFAULT_MOTOR_DEAD_ZONE = 1e-7

#: Prior standard deviation of a link factor (the initial covariance's): 30 %. It
#: regularizes the first samples, whose few equations cannot tell a payload at the tip
#: from the last link's factor.
LINK_FACTOR_PRIOR = 0.3

#: A link factor's gate is this multiple of ``confidence`` (a standard error of 5 % by
#: default): with r = 1e-3 N m the covariance is pessimistic by the ratio of r to the
#: equations' real error (about 1e-6 N m noise-free), and the dead zone stops it
#: shrinking once the estimate is good (fig2_digital, ×1.1/×0.9 links: factors 2e-4 off
#: after 0.5 s with a standard error of 1.1 %).
LINK_FACTOR_CONFIDENCE = 5.0

#: Default gate of the controller's model (``adapt_confidence``): a group's estimate
#: enters it once its standard errors are below this fraction of the group's scale.
DEFAULT_CONFIDENCE = 0.01

#: Default bounds (λ_min, λ_max) of the link factors and of B / B_nom
#: (``adapt_factor_range``).
DEFAULT_FACTOR_RANGE = (0.1, 10.0)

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
    p = np.concatenate([[float(mass)], float(mass) * np.asarray(position, dtype=float)])
    return estimated_plant(nominal, payload=p)


def estimated_plant(nominal: Any, link_factors: np.ndarray | None = None,
                    payload: np.ndarray | None = None,
                    motor: np.ndarray | None = None) -> Any:
    """The nominal arm with estimated link factors, payload and motor constants.

    Args:
        nominal: The controller's nominal model.
        link_factors: λ ``(n,)``: link i's mass and whole inertia times λ_i (as
            :func:`vsc.model.perturbed_plant`'s ``link_mass``); None: ones.
        payload: (m [kg], h = m c [kg m]) of a point mass on the last link; None: none.
        motor: (B ``(n,)`` [kg m²], D_m ``(n,)`` [N m s/rad]) concatenated; None: the
            nominal ones.

    Returns:
        A :class:`vsc.model.VariableStiffnessArm` sharing the nominal stiffness model
        (rebuilt with the actuator factors when the motors change) and its own
        ``pin.Model`` copy; the nominal is not changed.
    """
    import dataclasses

    from vsc.model import VariableStiffnessArm

    n = nominal.n
    model = nominal.model.copy()
    if link_factors is not None:
        for i, factor in enumerate(np.asarray(link_factors, dtype=float)):
            body = model.inertias[i + 1]
            model.inertias[i + 1] = pin.Inertia(float(body.mass) * factor,
                                                np.array(body.lever, dtype=float),
                                                np.array(body.inertia, dtype=float) * factor)
    if payload is not None and float(payload[0]) > 0.0:
        m = float(payload[0])
        model.inertias[n] = model.inertias[n] + pin.Inertia(
            m, np.asarray(payload[1:4], dtype=float) / m, np.zeros((3, 3)))
    arm = nominal.arm
    try:
        arm = dataclasses.replace(arm, model=model)
    except TypeError:
        import copy

        arm = copy.copy(arm)
        object.__setattr__(arm, "model", model)
    params, stiffness = nominal.params, nominal.stiffness
    if motor is not None:
        motor = np.asarray(motor, dtype=float)
        b0 = np.asarray(params.motor_inertia, float) * np.ones(n)
        d0 = np.asarray(params.motor_damping, float) * np.ones(n)
        params = dataclasses.replace(params, motor_inertia=motor[:n].copy(),
                                     motor_damping=motor[n:].copy())
        stiffness = stiffness.with_actuator_scale(
            motor[:n] / b0, np.where(d0 > 0.0, motor[n:] / np.where(d0 > 0.0, d0, 1.0), 1.0))
    return VariableStiffnessArm(arm, stiffness, params)


def is_physically_consistent(inertia: pin.Inertia, tolerance: float = 0.0) -> bool:
    """Whether a body's inertia is physical: m > 0, I_c ≻ 0 and the triangle inequality.

    Checked on Pinocchio's ``Inertia`` (its rotational inertia I_c about the centre of
    mass): the mass, the principal moments (eigenvalues of I_c) and each below the sum
    of the other two, and Pinocchio's pseudo-inertia matrix positive definite (the
    same condition, Wensing et al. 2017).

    Args:
        inertia: A ``pin.Inertia``.
        tolerance: Slack [kg m²] on the moments' inequalities (0: strict).
    """
    if not float(inertia.mass) > 0.0:
        return False
    moments = np.linalg.eigvalsh(np.asarray(inertia.inertia, dtype=float))
    if np.any(moments <= -tolerance):
        return False
    if np.any(2.0 * moments > moments.sum() + tolerance):
        return False
    pseudo = np.asarray(inertia.toPseudoInertia().toMatrix(), dtype=float)
    return bool(np.linalg.eigvalsh(0.5 * (pseudo + pseudo.T)).min() > -tolerance)


class _Cascade:
    """The filters H and H² = (λ/(s + λ))² of one signal, run sample by sample.

    ``hold="linear"``: the signal is taken linear between the samples (first-order hold,
    the exact discretization for such a signal); ``hold="cubic"``: cubic between the
    samples, the Hermite interpolant of its values and derivatives at both ends (its
    derivative is given, the first filter's follows from ẋ_f = λ (x − x_f)); a sample
    interval then costs (λT)(ωT)⁴/384 of a component at ω instead of (λT)(ωT)²/8;
    ``hold="zero"``: held over each interval at the value given for it (a
    zero-order-held input; exact).
    """

    def __init__(self, bandwidth: float, period: float, hold: str = "linear"):
        lam, e, lt = bandwidth, math.exp(-bandwidth * period), bandwidth * period
        g1 = (1.0 - e) - (1.0 - e - lt * e) / lt
        self._foh = (e, (1.0 - e) - g1, g1)  # x_f ← e x_f + g0 x_prev + g1 x
        self._zoh = (e, lt * e, 1.0 - e, 1.0 - e - lt * e)
        # ∫_0^T λ e^{−λ(T−τ)} h_k(τ/T) dτ of the Hermite basis (value 0, value 1, T·slope
        # 0, T·slope 1), by 8-point Gauss–Legendre (exact to rounding for λT ≪ 1)
        nodes, w = np.polynomial.legendre.leggauss(8)
        u = 0.5 * (nodes + 1.0)
        kernel = 0.5 * period * w * lam * np.exp(-lam * period * (1.0 - u))
        basis = np.array([2 * u ** 3 - 3 * u ** 2 + 1, -2 * u ** 3 + 3 * u ** 2,
                          (u ** 3 - 2 * u ** 2 + u) * period, (u ** 3 - u ** 2) * period])
        self._hermite = (e, *(basis @ kernel))
        self.bandwidth = lam
        self.hold = hold
        self.first: np.ndarray | None = None
        self.second: np.ndarray | None = None
        self._last: tuple | None = None

    def start(self, x: np.ndarray, at_value: bool, dx: np.ndarray | None = None) -> None:
        """The filters' state at the first sample: x itself (a momentum's) or zero."""
        x = np.array(x, dtype=float)
        self.first = x.copy() if at_value else np.zeros_like(x)
        self.second = self.first.copy()
        self._last = (x, self.first.copy(), None if dx is None else np.array(dx, float))

    def step(self, x: np.ndarray, dx: np.ndarray | None = None) -> None:
        """Advance by one sample to the value x (for a held signal: the interval's value).

        ``dx``: the signal's derivative at the sample (``hold="cubic"``).
        """
        x = np.asarray(x, dtype=float)
        if self.hold == "zero":
            e, le, a1, a2 = self._zoh
            self.first, self.second = (e * self.first + a1 * x,
                                       e * self.second + le * self.first + a2 * x)
            return
        x_prev, first_prev, dx_prev = self._last
        if self.hold == "cubic":
            e, w0, w1, v0, v1 = self._hermite
            lam = self.bandwidth
            dx = np.asarray(dx, dtype=float)
            first = e * self.first + w0 * x_prev + w1 * x + v0 * dx_prev + v1 * dx
            self.second = (e * self.second + w0 * first_prev + w1 * first
                           + v0 * lam * (x_prev - first_prev) + v1 * lam * (x - first))
            self.first = first
            self._last = (x.copy(), first.copy(), dx.copy())
            return
        e, g0, g1 = self._foh
        first = e * self.first + g0 * x_prev + g1 * x
        self.second = e * self.second + g0 * first_prev + g1 * first
        self.first = first
        self._last = (x.copy(), first.copy(), None)

    def derivative(self, bandwidth: float) -> np.ndarray:
        """H²[Ẋ] = λ (H[X] − H²[X]) of a signal whose filters started at its value."""
        return bandwidth * (self.first - self.second)


class ModelEstimator:
    """Recursive estimate of the payload, the links' mass factors and the motors' B, D_m.

    The parameter groups (``parameters``, any of :data:`ADAPT_PARAMETERS`, in that order
    in the estimate vector):

    - ``"payload"``: p = (m, h = m c) of a point load on the last link (4);
    - ``"link_inertia"``: λ_i, the factor of link i's mass and whole spatial inertia
      (π_i → λ_i π_i: a ``[plant] link_mass`` factor; n);
    - ``"motor_inertia"``: the motor inertia B_j [kg m²] and damping D_m,j [N m s/rad] of
      each joint (2n) from the motor equation.

    Reads at each control sample the measured q, q̇ (or the controller's estimate of q̇),
    θ, θ̇, s and the torque τ held over the interval that ended there; every
    ``update_every`` samples the controller takes :meth:`plant` as its model. See the
    module doc for the law.

    Args:
        plant: The controller's nominal model.
        control_period: T [s] between two samples.
        parameters: The groups to estimate (default ``("payload",)``).
        filter_bandwidth: λ [1/s] of the filtered momentum form.
        forgetting_time: τ [s]: forgetting factor e^{−T/τ} (applied while the
            covariance's trace is below its initial value; default inf: none).
        mass_max: Upper bound of the estimated payload mass [kg] (default: the arm's
            total link mass).
        radius_max: Bound of the payload's |c| [m] (default: the distance from the last
            joint's origin to the first joint's, plus the last link's centre of mass, at
            q = 0: the arm's size).
        dead_zone: No update of the link side while max |prediction error| is below it
            [N m] (default 1e-5 of the nominal gravity torque at q = 0, at least 1e-9).
        update_every: Samples between two updates of :meth:`plant`.
        torque_scale: r [N m]: the measurement weight of the least squares, R = r² 1
            (default 1e-3 N m; with encoders at least (σ_j Δ)² per joint).
        confidence: The controller takes a group's estimate once its standard errors
            are below this fraction of its scale (the payload: of ``mass_max``; a link
            factor: of 1; B: of the nominal B; default 0.01).
        factor_range: ``(λ_min, λ_max)``, the bounds of the link factors and of B / B_nom
            (default (0.1, 10)); D_m is kept in [0, λ_max · max(D_nom, B_nom / T_1)] with
            T_1 = 0.1 s.
        motor_dead_zone: No update of the motor side while its max |prediction error| is
            below it [N m] (default :data:`DEFAULT_MOTOR_DEAD_ZONE`).
        motor_torque_scale: r_m [N m], the motor equations' measurement weight (default
            1e-5 N m; with encoders at least σ_j Δ).

    Raises:
        ParameterError: For a non-positive period, bandwidth, time, bound or count, or an
            unknown group.
    """

    def __init__(self, plant: Any, control_period: float,
                 parameters: Sequence[str] = ("payload",),
                 filter_bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
                 forgetting_time: float = DEFAULT_FORGETTING_TIME,
                 mass_max: float | None = None, radius_max: float | None = None,
                 dead_zone: float | None = None, update_every: int = DEFAULT_UPDATE_EVERY,
                 torque_scale: float = 1e-3, confidence: float = DEFAULT_CONFIDENCE,
                 factor_range: Sequence[float] = DEFAULT_FACTOR_RANGE,
                 motor_dead_zone: float | None = None, motor_torque_scale: float = 1e-5):
        groups = check_adapt(list(parameters))
        if not groups:
            raise ParameterError("adapt", list(parameters), f"at least one of "
                                 f"{list(ADAPT_PARAMETERS)}")
        self.parameters = tuple(g for g in ADAPT_PARAMETERS if g in groups)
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
        self.motor_torque_scale = _positive("adapt_motor_torque_scale", motor_torque_scale,
                                            "[N m]")
        self.confidence = _positive("adapt_confidence", confidence, "(a fraction)")
        if self.confidence > 1.0:
            raise ParameterError("adapt_confidence", confidence, "a fraction in (0, 1] (a "
                                 "standard error relative to the group's scale)")
        try:
            fr = np.asarray(factor_range, dtype=float).ravel()
        except (TypeError, ValueError):
            fr = np.full(1, math.nan)
        if (isinstance(factor_range, (str, bool)) or fr.shape != (2,)
                or not np.all(np.isfinite(fr)) or not 0.0 < fr[0] < 1.0 < fr[1]):
            raise ParameterError("adapt_factor_range", factor_range,
                                 "(λ_min, λ_max) with 0 < λ_min < 1 < λ_max (× nominal)")
        self.factor_range = (float(fr[0]), float(fr[1]))
        self._data = model.createData()
        self._model = model
        self._pi = inertial_parameters(model)
        self._armature = np.asarray(model.armature, dtype=float).reshape(n)
        self._damping = np.asarray(plant.params.link_damping, dtype=float) * np.ones(n)
        self._c = np.asarray(plant.stiffness.inertia_factors(n), dtype=float) * np.ones(n)
        self.motor_inertia_nominal = np.asarray(plant.params.motor_inertia, float) * np.ones(n)
        self.motor_damping_nominal = np.asarray(plant.params.motor_damping, float) * np.ones(n)
        self.motor_damping_max = self.factor_range[1] * np.maximum(
            self.motor_damping_nominal, self.motor_inertia_nominal / 0.1)
        if dead_zone is None:
            g = pin.computeGeneralizedGravity(model, self._data, pin.neutral(model))
            dead_zone = max(1e-5 * float(np.max(np.abs(g))), 1e-9)
        self.dead_zone = _nonnegative("adapt_dead_zone", dead_zone)
        self.motor_dead_zone = _nonnegative(
            "adapt_motor_dead_zone",
            DEFAULT_MOTOR_DEAD_ZONE if motor_dead_zone is None else motor_dead_zone)
        self.quantum = 0.0
        # the estimate vector's layout, the names and units of logged, the initial P
        names, units, scale, nominal, self._slices = [], [], [], [], {}
        joints = _joint_names(plant)
        count = 0
        for group in self.parameters:
            if group == "payload":
                names += list(PAYLOAD_NAMES)
                units += list(PAYLOAD_UNITS)
                scale += [self.mass_max] + [self.mass_max * self.radius_max] * 3
                nominal += [0.0] * 4
                size = 4
            elif group == "link_inertia":
                names += [f"link_mass[{j}]" for j in joints]
                units += ["x nominal"] * n
                scale += [LINK_FACTOR_PRIOR] * n
                nominal += [1.0] * n
                size = n
            else:
                names += ([f"motor_inertia[{j}]" for j in joints]
                          + [f"motor_damping[{j}]" for j in joints])
                units += ["kg m^2"] * n + ["N m s/rad"] * n
                scale += list(self.motor_inertia_nominal) + list(
                    np.maximum(self.motor_damping_nominal, self.motor_damping_max / 10.0))
                nominal += list(self.motor_inertia_nominal) + list(self.motor_damping_nominal)
                size = 2 * n
            self._slices[group] = slice(count, count + size)
            count += size
        #: Names and units of :attr:`logged` (the payload's centre of mass c = h/m).
        self.names: tuple[str, ...] = tuple(names)
        self.units: tuple[str, ...] = tuple(units)
        self.nominal_values = np.array(nominal)
        self._initial = np.array(nominal)
        self._p0 = np.diag(np.asarray(scale, dtype=float) ** 2)
        self._forget = math.exp(-self.period / self.forgetting_time)
        self.reset()

    def reset(self) -> None:
        """Start afresh: the nominal model, the initial covariance, the filters empty."""
        self.values = self._initial.copy()
        self.cov = self._p0.copy()
        self._trace0 = float(np.trace(self._p0))
        self._filters: dict[str, _Cascade] | None = None
        self.samples = 0
        self.updates = 0
        self.last_error = np.zeros(self.n)
        self.last_regressor = np.zeros((self.n, 10))
        self.last_motor_error = np.zeros(self.n)
        self._used: dict[str, np.ndarray] = {}
        self._joined = np.zeros(self.n, dtype=bool)

    def set_sensing(self, sensing: Any) -> None:
        """Take the run's sensors into the dead zone: the encoder quantum Δ = 2π/counts.

        Args:
            sensing: A :class:`vsc.simulation.sensing.SensingSettings` or None (exact).
        """
        counts = getattr(sensing, "encoder_counts", None)
        self.quantum = 0.0 if counts is None else 2.0 * math.pi / float(counts)

    # ------------------------------------------------------------------ estimate
    def group(self, name: str) -> np.ndarray:
        """The estimate of one group (a view; :data:`ADAPT_PARAMETERS`)."""
        return self.values[self._slices[name]]

    @property
    def p(self) -> np.ndarray:
        """The payload's (m [kg], h = m c [kg m]) (zeros without the payload group)."""
        return self.group("payload") if "payload" in self._slices else np.zeros(4)

    @p.setter
    def p(self, value: np.ndarray) -> None:
        self.values[self._slices["payload"]] = np.asarray(value, dtype=float)

    @property
    def mass(self) -> float:
        """The estimated payload mass m [kg]."""
        return float(self.p[0])

    @property
    def position(self) -> np.ndarray:
        """The estimated centre of mass c = h/m [m] in the last joint's frame (0 if m = 0)."""
        p = self.p
        return p[1:4] / p[0] if p[0] > _MASS_FLOOR else np.zeros(3)

    @property
    def link_factors(self) -> np.ndarray:
        """λ ``(n,)``: the links' mass factors (ones without the link_inertia group)."""
        return (self.group("link_inertia").copy() if "link_inertia" in self._slices
                else np.ones(self.n))

    @property
    def motor_inertia(self) -> np.ndarray:
        """B ``(n,)`` [kg m²] (the nominal without the motor_inertia group)."""
        if "motor_inertia" not in self._slices:
            return self.motor_inertia_nominal.copy()
        return self.group("motor_inertia")[:self.n].copy()

    @property
    def motor_damping(self) -> np.ndarray:
        """D_m ``(n,)`` [N m s/rad] (the nominal without the motor_inertia group)."""
        if "motor_inertia" not in self._slices:
            return self.motor_damping_nominal.copy()
        return self.group("motor_inertia")[self.n:].copy()

    @property
    def logged(self) -> np.ndarray:
        """The estimates as :attr:`names` say, in :attr:`units` (c = h/m, not h)."""
        out = self.values.copy()
        if "payload" in self._slices:
            out[self._slices["payload"]] = np.concatenate([[self.mass], self.position])
        return out

    def inertial_parameters(self, values: np.ndarray | None = None) -> np.ndarray:
        """π(θ̂) ``(10n,)``: the nominal links scaled by λ, the payload on the last one."""
        values = self.values if values is None else values
        pi = self._pi.copy()
        n = self.n
        if "link_inertia" in self._slices:
            pi *= np.repeat(values[self._slices["link_inertia"]], 10)
        if "payload" in self._slices:
            pi[10 * (n - 1):] += payload_parameters(values[self._slices["payload"]])
        return pi

    def _link_jacobian(self) -> np.ndarray:
        """∂π/∂θ̂ ``(10n, p)`` at the estimate (zero columns for the motor group)."""
        n = self.n
        jac = np.zeros((10 * n, self.values.size))
        if "payload" in self._slices:
            jac[10 * (n - 1):, self._slices["payload"]] = payload_jacobian(self.p)
        if "link_inertia" in self._slices:
            first = self._slices["link_inertia"].start
            for i in range(n):
                jac[10 * i:10 * i + 10, first + i] = self._pi[10 * i:10 * i + 10]
        return jac

    def plant(self) -> Any:
        """The nominal model with the estimates the controller takes (:meth:`used`)."""
        used = self.used()
        return estimated_plant(self.nominal, link_factors=used.get("link_inertia"),
                               payload=used.get("payload"),
                               motor=used.get("motor_inertia"))

    def used(self) -> dict[str, np.ndarray]:
        """Per group, the estimate the controller's model carries (confident groups only).

        A group joins once it is :meth:`confident_group` and then stays; the link factors
        join one by one (a link the motion does not excite keeps its nominal factor).
        """
        for group in self.parameters:
            if group == "link_inertia":  # factor by factor: a link that is not excited
                joined = self._joined | self._confident_factors()  # keeps its nominal 1
                self._joined = joined
                if joined.any():
                    self._used[group] = np.where(joined, self.group(group), 1.0)
            elif group in self._used or self.confident_group(group):
                self._used[group] = self.group(group).copy()
        return dict(self._used)

    def _confident_factors(self) -> np.ndarray:
        """Per link factor, whether its standard error is below its gate."""
        if "link_inertia" not in self._slices:
            return np.zeros(self.n, dtype=bool)
        var = np.diag(self.cov)[self._slices["link_inertia"]]
        return var <= (LINK_FACTOR_CONFIDENCE * self.confidence) ** 2

    # ------------------------------------------------------------------ law
    def update(self, q: np.ndarray, dq: np.ndarray, theta: np.ndarray,
               s: np.ndarray, dtheta: np.ndarray | None = None,
               tau: np.ndarray | None = None, ds: np.ndarray | None = None) -> bool:
        """One sample: filter, predict, correct, project.

        Args:
            q: Link positions [rad] ``(n,)``.
            dq: Link velocities [rad/s] ``(n,)`` (measured or estimated).
            theta: Motor positions [rad] ``(n,)``.
            s: Stiffness coordinates ``(n,)``.
            dtheta: Motor velocities [rad/s] ``(n,)`` (the motor_inertia group; the
                motor side is not updated without them).
            tau: The motor torque [N m] ``(n,)`` held over the interval that ends at this
                sample (None at the first sample; the motor side waits for it).
            ds: Stiffness rates ``(n,)``: with ``dtheta`` they give φ̇, and φ, q, θ
                are filtered as cubic between the samples (else as linear).

        Returns:
            Whether the controller's model should be updated now (every
            ``update_every`` samples, once a group is confident).
        """
        from vsc.dynamics.regressor import momentum_regressors

        n = self.n
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        theta, s = np.asarray(theta, float), np.asarray(s, float)
        stiffness = self.nominal.stiffness
        phi = np.asarray(stiffness.elastic_torque(q, theta, s), dtype=float) * np.ones(n)
        cubic = dtheta is not None and ds is not None
        dphi = None
        if cubic:  # φ = f(s) g(δ): φ̇ = f′(s) ṡ g(δ) + f(s) g′(δ) (q̇ − θ̇)
            f, df, _ = stiffness.f(s)
            g, dg, _, _ = stiffness.g(q - theta)
            dphi = (np.asarray(df * np.asarray(ds, float) * g + f * dg
                               * (dq - np.asarray(dtheta, float)), dtype=float) * np.ones(n))
        y_p, y_t, y_g = momentum_regressors(self._model, self._data, q, dq)
        motor = "motor_inertia" in self._slices
        # (value, filters start at it, derivative for the cubic hold or None: linear)
        raw = {"Yp": (y_p, True, None), "Yf": (y_t - y_g, False, None),
               "arm": (self._armature * dq, True, None),
               "phi": (phi, False, dphi), "q": (q, True, dq if cubic else None)}
        if motor and dtheta is not None:
            raw.update(dth=(np.asarray(dtheta, float), True, None),
                       th=(theta, True, np.asarray(dtheta, float) if cubic else None))
        lam = self.bandwidth
        filters = self._filters
        if filters is None:
            filters = self._filters = {}
            for key, (x, at_value, dx) in raw.items():
                filters[key] = _Cascade(lam, self.period, "linear" if dx is None else "cubic")
                filters[key].start(x, at_value, dx)
            if motor:
                filters["tau"] = _Cascade(lam, self.period, hold="zero")
                filters["tau"].start(np.zeros(n), False)
        else:
            for key, (x, _, dx) in raw.items():
                if key in filters:
                    filters[key].step(x, dx)
            if motor and tau is not None:
                filters["tau"].step(np.asarray(tau, float) * np.ones(n))
        self.samples += 1
        G = filters["Yp"].derivative(lam) - filters["Yf"].second
        y = (-filters["phi"].second - self._damping * filters["q"].derivative(lam)
             - filters["arm"].derivative(lam))
        error = y - G @ self.inertial_parameters()
        self.last_error = error  # the link side's prediction error of this sample [N m]
        self.last_regressor = G[:, 10 * (n - 1):]  # the last body's columns of G π = y
        sigma = np.zeros(n)
        if self.quantum > 0.0:
            sigma = np.abs(np.asarray(self.nominal.stiffness.joint_stiffness(q, theta, s),
                                      dtype=float)) * np.ones(n)
        rows, errors, weights = [], [], []
        if self._slices.keys() - {"motor_inertia"}:
            bound = self.dead_zone + sigma * self.quantum
            if self.samples > 1 and bool(np.any(np.abs(error) > bound)):
                rows.append(G @ self._link_jacobian())
                errors.append(error)
                weights.append(np.maximum(self.torque_scale, sigma * self.quantum) ** 2)
        if motor and "dth" in filters and self.samples > 2:
            phi_m = np.zeros((n, self.values.size))
            first = self._slices["motor_inertia"].start
            idx = np.arange(n)
            phi_m[idx, first + idx] = self._c * filters["dth"].derivative(lam)
            phi_m[idx, first + n + idx] = self._c * filters["th"].derivative(lam)
            y_m = filters["tau"].second + filters["phi"].second
            e_m = y_m - phi_m @ self.values
            self.last_motor_error = e_m
            bound = self.motor_dead_zone + sigma * self.quantum
            if bool(np.any(np.abs(e_m) > bound)):
                rows.append(phi_m)
                errors.append(e_m)
                weights.append(np.maximum(self.motor_torque_scale, sigma * self.quantum) ** 2)
        if rows:
            self._correct(np.vstack(rows), np.concatenate(errors), np.concatenate(weights))
        if self.samples % self.update_every == 0 and any(
                g in self._used or self.confident_group(g) for g in self.parameters):
            self.updates += 1
            return True
        return False

    def _correct(self, phi_reg: np.ndarray, error: np.ndarray, weight: np.ndarray) -> None:
        """The RLS step on the rows outside their dead zone, then the projection."""
        P = self.cov
        S = np.diag(weight) + phi_reg @ P @ phi_reg.T
        K = np.linalg.solve(S, phi_reg @ P).T
        P = P - K @ phi_reg @ P
        P = 0.5 * (P + P.T)
        self.values = self.project_in_metric(self.values + K @ error, P)
        if np.trace(P) < self._trace0:
            P = P / self._forget
        self.cov = P

    def project_in_metric(self, values: np.ndarray, cov: np.ndarray) -> np.ndarray:
        """The update projected onto the consistent set, the free estimates corrected.

        :meth:`project` moves the estimates that leave the set (the payload as a block,
        a factor or a motor constant to its bound); the others are then moved to the
        point nearest ``values`` in the metric of ``cov``⁻¹ with those held at the
        projection's values, x_f = v_f + P_fF P_FF⁻¹ (x_F − v_F) (the conditional mean).
        Without it the correction a bound discards is lost for the estimates coupled to
        it: at a payload's apex (m = 0, the truth of an unloaded arm) every update's
        negative mass is clipped, its covariance shrinks, and the link factors it
        should have moved swing to their bounds instead (fig2_digital, links ×0.8: λ =
        10, 10 after 50 samples). Estimates held by the correction and then leaving the
        set are held in turn (at most one pass per estimate); the result is always in
        the set (:meth:`project` last).

        Args:
            values: The unprojected estimate vector (after the RLS step).
            cov: Its covariance P (the metric P⁻¹ of the projection).

        Returns:
            The projected estimate vector (a new array).
        """
        raw = np.asarray(values, dtype=float)
        held = np.zeros(raw.size, dtype=bool)
        target = raw.copy()
        current = raw
        payload = self._slices.get("payload")
        for _ in range(raw.size):
            projected = self.project(current)
            moved = (projected != current) & ~held
            if not moved.any():
                return projected
            if payload is not None and moved[payload].any():
                moved[payload] = True  # the cone's projection moves the block as one
            held |= moved
            target[moved] = projected[moved]
            free = ~held
            current = target.copy()
            if not free.any():
                break
            gap = np.linalg.solve(cov[np.ix_(held, held)], target[held] - raw[held])
            current[free] = raw[free] + cov[np.ix_(free, held)] @ gap
        return self.project(current)

    def project(self, values: np.ndarray) -> np.ndarray:
        """The estimate vector projected onto its physically consistent set (a new array).

        The payload onto the cone (:func:`project_payload`), each link factor and
        B / B_nom into ``factor_range``, D_m into [0, D_max]: the set is a product, so
        this is the Euclidean projection of the whole vector. Every link's inertia is
        then a positive multiple of the nominal one plus a point mass on the last: mass
        > 0, its rotational inertia positive definite and its principal moments meeting
        the triangle inequality (:func:`is_physically_consistent`).
        """
        out = np.array(values, dtype=float)
        lo, hi = self.factor_range
        if "payload" in self._slices:
            sl = self._slices["payload"]
            out[sl] = project_payload(out[sl], self.mass_max, self.radius_max)
        if "link_inertia" in self._slices:
            sl = self._slices["link_inertia"]
            out[sl] = np.clip(out[sl], lo, hi)
        if "motor_inertia" in self._slices:
            sl, n = self._slices["motor_inertia"], self.n
            block = out[sl]
            block[:n] = np.clip(block[:n], lo * self.motor_inertia_nominal,
                                hi * self.motor_inertia_nominal)
            block[n:] = np.clip(block[n:], 0.0, self.motor_damping_max)
            out[sl] = block
        return out

    def confident_group(self, group: str) -> bool:
        """Whether a group's standard errors are all below ``confidence`` · its scale.

        Until then the controller keeps that group's nominal values: early samples,
        before the motion has excited the group's directions, leave estimates that fit
        the few equations seen so far (at a pose held, gravity's) but not the others.
        The payload's scale is ``mass_max`` (its mass only), a link factor's
        :data:`LINK_FACTOR_CONFIDENCE` (5 by default; the group is confident when one
        factor is), a motor inertia's the nominal B (its damping is not gated).
        """
        sl = self._slices[group]
        var = np.diag(self.cov)[sl]
        c2 = self.confidence ** 2
        if group == "payload":
            return bool(var[0] <= c2 * self.mass_max ** 2)
        if group == "link_inertia":  # (the model takes each factor once it is confident)
            return bool(self._confident_factors().any())
        return bool(np.all(var[:self.n] <= c2 * self.motor_inertia_nominal ** 2))

    @property
    def confident(self) -> bool:
        """Whether every group is :meth:`confident_group`."""
        return all(self.confident_group(g) for g in self.parameters)

    def describe(self) -> dict:
        """JSON-able settings."""
        return {"parameters": list(self.parameters), "names": list(self.names),
                "units": list(self.units), "nominal": [float(v) for v in self.nominal_values],
                "filter_bandwidth": self.bandwidth,
                "forgetting_time": self.forgetting_time, "mass_max": self.mass_max,
                "radius_max": self.radius_max, "dead_zone": self.dead_zone,
                "motor_dead_zone": self.motor_dead_zone, "quantum": self.quantum,
                "update_every": self.update_every, "torque_scale": self.torque_scale,
                "motor_torque_scale": self.motor_torque_scale,
                "factor_range": list(self.factor_range), "confidence": self.confidence}


class PayloadEstimator(ModelEstimator):
    """The :class:`ModelEstimator` of the payload alone (``adapt = ["payload"]``).

    Args:
        plant: The controller's nominal model (no payload).
        control_period: T [s] between two samples.
        **options: The :class:`ModelEstimator` settings.
    """

    def __init__(self, plant: Any, control_period: float, **options: Any):
        super().__init__(plant, control_period, ("payload",), **options)


def adaptation_for(plant: Any, adapt: Any, control_period: float, every: int = 10,
                   filter_bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
                   forgetting_time: float = DEFAULT_FORGETTING_TIME,
                   mass_max: float | None = None, confidence: float = DEFAULT_CONFIDENCE,
                   factor_range: Sequence[float] = DEFAULT_FACTOR_RANGE,
                   dead_zone: float | None = None) -> ModelEstimator | None:
    """The estimator a controller's ``adapt`` option asks for, or None for none.

    The settings are the controller's ``adapt_*`` options (:class:`ModelEstimator`'s
    ``update_every``, ``filter_bandwidth`` [1/s], ``forgetting_time`` [s], ``mass_max``
    [kg], ``confidence`` (a fraction), ``factor_range`` (× nominal) and ``dead_zone``
    [N m]).

    Raises:
        ParameterError: For an unknown name in ``adapt`` (the message lists the valid
            ones) or an invalid setting (named by its ``adapt_*`` option).
    """
    names = check_adapt(adapt)
    if not names:
        return None
    return ModelEstimator(plant, control_period, names, filter_bandwidth=filter_bandwidth,
                          forgetting_time=forgetting_time, mass_max=mass_max,
                          update_every=every, confidence=confidence,
                          factor_range=factor_range, dead_zone=dead_zone)


def estimates_meta(controller: Any, plant: Any) -> dict[str, Any] | None:
    """``meta["estimates"]`` of a run: names, units, settings and the plant's true values.

    None when the controller estimates nothing.
    """
    estimator = getattr(controller, "adaptation", None)
    if estimator is None:
        return None
    out = estimator.describe()
    true = true_values(estimator, plant)
    out["true"] = None if true is None else [None if v is None else float(v) for v in true]
    return out


def true_values(estimator: ModelEstimator, plant: Any) -> list[float | None] | None:
    """The simulated plant's values of the estimator's :attr:`~ModelEstimator.names`.

    None if the plant is not perturbed (no ``[plant]`` table). A link factor is the
    plant's ``link_mass`` factor when its ``link_inertia`` and ``com_shift`` are nominal
    (else None: no single factor is the truth); the motors' are the plant's B and D_m.
    """
    pert = getattr(plant, "perturbation", None)
    if not pert:
        return None
    n = estimator.n
    out: list[float | None] = []
    for group in estimator.parameters:
        if group == "payload":
            out += [float(v) for v in true_payload(plant)]
        elif group == "link_inertia":
            mass = np.asarray(pert.get("link_mass", 1.0), float) * np.ones(n)
            rot = np.asarray(pert.get("link_inertia", 1.0), float) * np.ones(n)
            shift = np.asarray(pert.get("com_shift", 0.0), float)
            shift = np.broadcast_to(shift, (n, 3)) if shift.size in (1, 3) else shift
            out += [float(mass[i]) if rot[i] == 1.0 and not np.any(np.asarray(shift)[i])
                    else None for i in range(n)]
        else:
            out += [float(v) for v in np.asarray(plant.params.motor_inertia, float)
                    * np.ones(n)]
            out += [float(v) for v in np.asarray(plant.params.motor_damping, float)
                    * np.ones(n)]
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


def _joint_names(plant: Any) -> list[str]:
    """The arm's joint names in q order (``joint1``… when the model has none)."""
    names = list(plant.model.names)[1:]
    return names if len(names) == plant.n else [f"joint{i + 1}" for i in range(plant.n)]


def _nonnegative(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not (math.isfinite(v) and v >= 0.0):
        raise ParameterError(name, value, "a finite number >= 0 [N m]")
    return v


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
