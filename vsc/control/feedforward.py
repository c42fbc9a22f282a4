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
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vsc.control.base import Controller, stiffness_command, stiffness_range_arrays
from vsc.exceptions import SingularDecouplingError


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
            (may be None) for a constant-stiffness model, whose σ is fixed.
        time: The time [s], only for error reports.

    Returns:
        The feedforward.

    Raises:
        SingularDecouplingError: If the 2×2 system of step 3 is singular.
        StiffnessRangeError: If σ_d leaves the stiffness model's range.
    """
    from vsc.stiffness import ConstantStiffness

    model = plant.stiffness
    n = plant.n
    c = float(model.inertia_factor)
    cB = c * np.asarray(plant.params.motor_inertia, dtype=float)
    cDm = c * np.asarray(plant.params.motor_damping, dtype=float)
    Dl = np.asarray(plant.params.link_damping, dtype=float)
    q, dq, ddq, d3q, d4q = qd
    td = plant.dynamics.time_derivatives(q, dq, ddq, d3q, d4q)
    phi = -(td.tau + Dl * dq)
    dphi = -(td.dtau + Dl * ddq)
    ddphi = -(td.ddtau + Dl * d3q)

    constant = isinstance(model, ConstantStiffness)
    if constant:
        s = np.asarray(model.k, dtype=float) * np.ones(n)
        sigma_d = None
    else:
        sigma_d = np.asarray(kd, dtype=float)
        model.check_stiffness(sigma_d[0], time=time)
    if constant:
        f0 = model.f(s)[0]
        g = model.g  # linear spring: g(δ) = δ
        theta = q - phi / f0
        delta = q - theta
        g0, g1, g2, _ = g(delta)
        ddelta = dphi / (f0 * g1)
        dddelta = (ddphi - f0 * g2 * ddelta * ddelta) / (f0 * g1)
        ds = np.zeros(n)
        dds = np.zeros(n)
    else:
        theta, s = model.solve_slots(q, phi, sigma_d[0])
        delta = q - theta
        f0, f1, f2 = model.f(s)
        g0, g1, g2, g3 = model.g(delta)
        # J = [[φ_δ, φ_s], [σ_δ, σ_s]]
        a, b = f0 * g1, f1 * g0
        cc, d = f0 * g2, f1 * g1
        det = a * d - b * cc
        bad = np.flatnonzero(~(np.abs(det) > 1e-14 * (np.abs(a * d) + np.abs(b * cc) + 1e-300)))
        if bad.size:
            x = np.concatenate([q, dq, theta, np.zeros(n), s, np.zeros(n)])
            raise SingularDecouplingError(
                x, bad, "∂(φ, σ)/∂(δ, s) is singular: the desired torque and stiffness "
                "cannot be tracked smoothly here", time)
        r1, r2 = dphi, sigma_d[1]
        ddelta = (d * r1 - b * r2) / det
        ds = (a * r2 - cc * r1) / det
        quad_phi = (f0 * g2) * ddelta**2 + 2 * (f1 * g1) * ddelta * ds + (f2 * g0) * ds**2
        quad_sig = (f0 * g3) * ddelta**2 + 2 * (f1 * g2) * ddelta * ds + (f2 * g1) * ds**2
        r1, r2 = ddphi - quad_phi, sigma_d[2] - quad_sig
        dddelta = (d * r1 - b * r2) / det
        dds = (a * r2 - cc * r1) / det

    dtheta = dq - ddelta
    ddtheta = ddq - dddelta
    tau = cB * ddtheta + cDm * dtheta - phi
    beta, gamma = model.dynamics(q, theta, s, ds)
    if constant:
        u_k = np.zeros(n)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            u_k = (dds - beta) / gamma
        bad = np.flatnonzero(~np.isfinite(u_k))
        if bad.size:
            x = np.concatenate([q, dq, theta, dtheta, s, ds])
            raise SingularDecouplingError(x, bad, "γ = 0: the stiffness input has no effect",
                                          time)
    x_d = np.concatenate([q, dq, theta, dtheta, s, ds])
    u_d = np.concatenate([tau, u_k])
    tau_k = stiffness_command(plant, x_d, u_d)
    return Feedforward(q.copy(), dq.copy(), theta, dtheta, ddtheta, s, ds, dds, tau, u_k, tau_k)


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
        """The nominal input u_d(t); the state is not used."""
        return self.feedforward(t).input()

    def compiled_law(self) -> FeedforwardLaw:
        """The stiffness range of this law for the compiled loop."""
        return FeedforwardLaw(*stiffness_range_arrays(self.plant))
