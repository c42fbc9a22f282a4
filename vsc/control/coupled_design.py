"""The discrete design of :class:`vsc.control.coupled_sampled_data.CoupledSampledDataController`.

At one instant t of the references, on the controller's model:

1. :func:`linearize_chain`: the continuous linearization of the coupled link–spring–motor
   chain in e = (q, q̇, θ, θ̇) − x_d(t) with the torque τ as input, the stiffness side s
   frozen at s_d (it has its own loop): the full M(q) and the Jacobians of the rigid
   arm's forward dynamics (``pin.computeABADerivatives``: gravity, Coriolis), the
   joint stiffness σ = ∂φ/∂δ at the reference, c B, c D_m and D_l (eqs. (1)–(2));
2. :func:`zoh_model`: its exact zero-order-hold discretisation Φ = e^{AT},
   Γ = ∫₀ᵀ e^{As} ds B and the response Γ₁ = ∫₀ᵀ e^{A(T−s)} B s ds to a unit torque ramp,
   from one ``scipy.linalg.expm`` of the augmented generator;
3. :func:`design_gains`: the model with the integrator of the position error,
   w⁺ = w + T e_q, and a discrete LQR with a prescribed degree of stability: the DARE of
   (ρ Φ_a, ρ Γ_a), ρ = e^{αT}, makes ρ (Φ_a − Γ_a K) stable, so every closed-loop
   eigenvalue of the design model has |z| < e^{−αT} (Re λ < −α) whatever the weights;
4. the periodic offset a held torque leaves (the ramp τ̇_d missed over the interval):
   (I − Φ) e* − Γ μ = −(Γ₁ − T/2 Γ) τ̇_d with e*_q = 0, solved for the linear map
   τ̇_d → (e*_q̇, e*_θ, e*_θ̇, μ).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
import scipy.linalg

from vsc.exceptions import GainError

#: Relative change of the doubling iterates of the DARE at which it stops, and the most
#: doublings (each squares the contraction; 60 cover any |z| < 1 - 1e-16).
DARE_TOLERANCE = 1e-14
DARE_MAX_ITER = 60

__all__ = ["ChainDesign", "design_at", "design_gains", "linearize_chain", "zoh_model"]


class ChainDesign(NamedTuple):
    """The gains of one instant of the schedule.

    Attributes:
        gain: K ``(n, 5n)`` on [e_q, e_q̇, e_θ, e_θ̇, w] (τ = τ̄ + μ − K [e − e*; w]),
            [N m/rad, N m s/rad, N m/(rad s)].
        offset: ``(4n, n)``: τ̇_d [N m/s] ↦ (e*_q̇, e*_θ, e*_θ̇, μ) (the periodic offset).
        poles: The design model's closed-loop eigenvalues z ``(5n,)``.
    """

    gain: np.ndarray
    offset: np.ndarray
    poles: np.ndarray


def linearize_chain(plant: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous linearization (A ``(4n, 4n)``, B ``(4n, n)``) of (q, q̇, θ, θ̇) at x.

    Args:
        plant: The controller's model (:class:`vsc.model.VariableStiffnessArm`).
        x: The state ``(6n,)`` (the nominal x_d(t)); s is held at its value there.

    Returns:
        ∂ẋ/∂(q, q̇, θ, θ̇) and ∂ẋ/∂τ of eqs. (1)–(2) [SI units].
    """
    n = plant.n
    st = plant.split(np.asarray(x, dtype=float))
    sigma = np.asarray(plant.stiffness.joint_stiffness(st.q, st.theta, st.s),
                       dtype=float) * np.ones(n)
    phi = np.asarray(plant.stiffness.elastic_torque(st.q, st.theta, st.s), dtype=float)
    Dl = np.broadcast_to(np.asarray(plant.params.link_damping, dtype=float), (n,))
    c = plant.stiffness.inertia_factors(n)  # per joint (a mixed arm)
    cB = c * np.broadcast_to(np.asarray(plant.params.motor_inertia, dtype=float), (n,))
    cDm = c * np.broadcast_to(np.asarray(plant.params.motor_damping, dtype=float), (n,))
    tau_ext = -phi - Dl * st.dq
    data = plant.model.createData()
    pin.computeABADerivatives(plant.model, data, st.q, st.dq, tau_ext)
    ddq_dq, ddq_dv = np.array(data.ddq_dq), np.array(data.ddq_dv)
    Minv = np.array(data.Minv)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T  # pinocchio fills the upper triangle
    A = np.zeros((4 * n, 4 * n))
    eye = np.eye(n)
    A[:n, n:2 * n] = eye
    A[n:2 * n, :n] = ddq_dq - Minv * sigma  # ∂q̈/∂q: −M⁻¹ ∂φ/∂q, ∂φ/∂q = σ
    A[n:2 * n, n:2 * n] = ddq_dv - Minv * Dl
    A[n:2 * n, 2 * n:3 * n] = Minv * sigma
    A[2 * n:3 * n, 3 * n:] = eye
    A[3 * n:, :n] = np.diag(sigma / cB)
    A[3 * n:, 2 * n:3 * n] = -np.diag(sigma / cB)
    A[3 * n:, 3 * n:] = -np.diag(cDm / cB)
    B = np.zeros((4 * n, n))
    B[3 * n:] = np.diag(1.0 / cB)
    return A, B


def zoh_model(A: np.ndarray, B: np.ndarray, T: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH model (Φ, Γ, Γ₁) of ẋ = A x + B u over T [s] (one matrix exponential).

    The exponential of the augmented generator ``[[A, B, 0], [0, 0, I], [0, 0, 0]] T`` is
    :func:`vsc.control._sampled_data_kernels.nb_expm` (Padé(6), scaling and squaring)
    after a diagonal balancing (``scipy.linalg.matrix_balance``), agreeing with
    ``scipy.linalg.expm`` to ~1e-13 relative (tests/test_coupled_sampled_data.py).
    """
    from vsc.control._sampled_data_kernels import nb_expm

    m, k = B.shape
    G = np.zeros((m + 2 * k, m + 2 * k))
    G[:m, :m] = A
    G[:m, m:m + k] = B
    G[m:m + k, m + k:] = np.eye(k)
    Gb, (scale, _) = scipy.linalg.matrix_balance(G * T, permute=False, separate=True)
    E = nb_expm(np.ascontiguousarray(Gb)) * scale[:, None] / scale[None, :]
    return E[:m, :m], E[:m, m:m + k], E[:m, m + k:]


def design_gains(Phi: np.ndarray, Gam: np.ndarray, T: float, decay_rate: float,
                 Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR of the chain with the integrator, prescribed degree of stability α.

    The DARE of (ρ Φ_a, ρ Γ_a, Q, R), ρ = e^{αT}, is solved by doubling
    (:func:`vsc.control._sampled_data_kernels.nb_dare`; the tests check it against
    ``scipy.linalg.solve_discrete_are``).

    Args:
        Phi: Φ ``(4n, 4n)``.
        Gam: Γ ``(4n, n)``.
        T: Period [s].
        decay_rate: α [1/s]: every closed-loop |z| < e^{−αT}.
        Q: State weight ``(5n, 5n)`` on [e; w].
        R: Input weight ``(n, n)``.

    Returns:
        ``(K, poles)``: K ``(n, 5n)`` and the eigenvalues of Φ_a − Γ_a K.

    Raises:
        GainError: If the DARE has no stabilizing solution.
    """
    m, n = Gam.shape
    Pa = np.zeros((m + n, m + n))
    Pa[:m, :m] = Phi
    Pa[m:, :n] = T * np.eye(n)
    Pa[m:, m:] = np.eye(n)
    Ga = np.zeros((m + n, n))
    Ga[:m] = Gam
    rho = math.exp(decay_rate * T)
    from vsc.control._sampled_data_kernels import nb_dare

    G = np.ascontiguousarray(rho ** 2 * Ga @ np.linalg.solve(R, Ga.T))
    P, converged = nb_dare(np.ascontiguousarray(rho * Pa), G, np.ascontiguousarray(Q, float),
                           DARE_TOLERANCE, DARE_MAX_ITER)
    if not converged:
        raise GainError("coupled sampled-data (discrete LQR)",
                        np.log(np.linalg.eigvals(Pa).astype(complex)) / T,
                        "the discrete Riccati equation has no stabilizing solution for "
                        f"decay_rate = {decay_rate} 1/s: lower it")
    BtP = Ga.T @ P
    K = np.linalg.solve(R / rho ** 2 + BtP @ Ga, BtP @ Pa)
    return K, np.linalg.eigvals(Pa - Ga @ K)


def offset_map(Phi: np.ndarray, Gam: np.ndarray, Gam1: np.ndarray, T: float) -> np.ndarray:
    """τ̇_d ↦ (e*_q̇, e*_θ, e*_θ̇, μ) ``(4n, n)``: the held torque's periodic offset.

    Solves (I − Φ) e* − Γ μ = −(Γ₁ − T/2 Γ) τ̇_d with e*_q = 0, so the samples of q see
    no ripple.
    """
    m, n = Gam.shape
    lhs = np.hstack([(np.eye(m) - Phi)[:, n:], -Gam])
    return np.linalg.solve(lhs, -(Gam1 - 0.5 * T * Gam))


def design_at(plant: Any, x: np.ndarray, T: float, decay_rate: float, Q: np.ndarray,
              R: np.ndarray) -> ChainDesign:
    """The whole design (steps 1–4 of the module doc) at the nominal state x ``(6n,)``."""
    A, B = linearize_chain(plant, x)
    Phi, Gam, Gam1 = zoh_model(A, B, T)
    K, poles = design_gains(Phi, Gam, T, decay_rate, Q, R)
    return ChainDesign(K, offset_map(Phi, Gam, Gam1, T), poles)
