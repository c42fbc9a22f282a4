"""The sampled-data law of :class:`vsc.control.sampled_data.SampledDataController` in numba.

One law, one place: these njit functions are the law. The Python class validates and calls
:func:`vsc.simulation._nb_control.nb_sampled_data_control` (the Sec. III feedforward at
t_j, t_j + T and t_j + 2T, then this module's :func:`nb_sampled_data_law`), and the
compiled loop calls the same function from its controller dispatch
(:func:`vsc.simulation._nb_control.nb_control`).

Per joint i and hold interval [t_j, t_j + T]:

- the linear model in e = (q, q̇, θ, θ̇) − nominal at the interval's mean reference
  stiffness k̄ (σ_d averaged over t_j and t_j + T) and the effective link inertia
  m = 1/[M(q̄_d)⁻¹]_ii (q̄_d the mean of q_d over the two ends)::

      m q̈ = −d_l q̇ − k̄ (q − θ),   b θ̈ = τ − d_m θ̇ + k̄ (q − θ)

  (b = c B_i, d_m = c D_m,i, c the stiffness model's ``inertia_factor``);
- its exact zero-order-hold discretisation Φ = e^{AT}, Γ = ∫₀ᵀ e^{As} ds b and the
  response Γ₁ = ∫₀ᵀ e^{A(T−s)} b s ds to a unit torque ramp, all from one 6×6 matrix
  exponential (:func:`nb_expm`, Padé(6) with scaling and squaring) of the generator
  ``[[A, b, 0], [0, 0, 1], [0, 0, 0]]`` in balanced coordinates (velocities over ω,
  torques over k̄, so every entry is of order ω_m = √(k̄/b));
- the held torque is τ̄ + μ − K [e − e*; w]: τ̄ the mean of the feedforward τ_d at
  t_j and t_j + T, w the sum of T (q − q_d) over the past samples (the integrator of the
  position error), K from Ackermann's formula in δ-operator form (:func:`nb_ackermann`)
  for the discrete poles e^{λT}, and (e*, μ) the periodic offset: a held τ̄ misses the
  ramp τ̇_d (t − t_j − T/2) over the interval, which makes the motor–spring subsystem
  ripple; e* (with e*_q = 0) and the torque correction μ solve the one-period map
  (I − Φ) e* − Γ μ = −(Γ₁ − (T/2) Γ) τ̇_d, so the samples of q see no ripple at all;
- the stiffness side s̈ = β + γ u_k (for the direct model s = k = τ_k and u_k = τ̈_k),
  u_k = (v − β)/γ with γ at the sample and β at the sample's s, ṡ and the interval's
  mid-point deflection; over the interval s̈ = v + β_s (s − s_j) + β_ṡ (ṡ − ṡ_j)
  (:func:`nb_stiffness_model`: its exact ZOH model through Ψ = ∫₀ᵀ e^{A_s τ} dτ; the
  double integrator when β = 0), v = v_ff − K_s [s − s_d; ṡ − ρ_j] with K_s for the
  discrete images of the stiffness poles, ρ_j, ρ_{j+1} the rate references that make the
  sampled s_d a trajectory of the model (Ψ⁻¹ of the reference's increments over
  [t_j, t_j + T] and [t_j + T, t_j + 2T]; for the double integrator
  ρ_j = ṡ_d(t_j) + (s_d(t_j + T) − s_d(t_j))/T − (ṡ_d(t_j) + ṡ_d(t_j + T))/2, the
  trapezoid error) and v_ff = (ρ_{j+1} − (1 + Ψ₁₀) ρ_j)/Ψ₁₁.

Gains depend only on (k̄, m, b, d_m, d_l, T) (and β_s, β_ṡ for the stiffness side): they
are computed in every step (a 6×6 exponential and a 5×5 pole placement per joint, a few
µs each).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.control._status import OK
from vsc.control.feedforward import nb_feedforward
from vsc.dynamics.compiled import nb_mass_matrix
from vsc.stiffness.kernels import (
    any_flag,
    has_stiffness_input,
    is_linear_spring,
    joint_beta_gamma,
    joint_fg,
    joint_flag,
)


class SampledDataLaw(NamedTuple):
    """The constants of the compiled sampled-data law.

    Attributes:
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad] (the feedforward's range check).
        design: The period T [s] and the δ-coefficients of the link and stiffness loops
            (:mod:`vsc.control._sampled_data_kernels`, ``DESIGN_SIZE``).
    """

    k_low: np.ndarray
    k_high: np.ndarray
    design: np.ndarray

    @property
    def lookahead(self) -> float:
        """The period T [s]: the law reads the references at t + T and t + 2T."""
        return float(self.design[0])


#: Padé degree of :func:`nb_expm` and the 1-norm it scales down to before squaring.
PADE_DEGREE = 6
PADE_NORM = 0.5

#: Layout of the ``design`` array: [T, 5 link-loop δ-coefficients, 2 stiffness δ-coefficients].
DESIGN_SIZE = 8

# Padé(6, 6) coefficients c_k = (2p − k)! p! / ((2p)! k! (p − k)!).
_PADE = np.array([1.0, 1.0 / 2.0, 5.0 / 44.0, 1.0 / 66.0, 1.0 / 792.0, 1.0 / 15840.0,
                  1.0 / 665280.0])


@njit(cache=True, error_model="numpy")
def nb_solve(A, b):  # pragma: no cover - compiled
    """Solution x of A x = b (:func:`_lu_solve_columns` on copies; A, b are not changed)."""
    M = A.copy()
    x = b.copy().reshape((b.shape[0], 1))
    _lu_solve_columns(M, x)
    return x[:, 0]


@njit(cache=True, error_model="numpy")
def _matmul_into(A, B, C):  # pragma: no cover - compiled
    """C = A B for square matrices of one size (C must not alias A or B).

    Row by row, k outer and j inner (contiguous rows of B and C, which the compiler
    vectorizes): each C[i, j] is still the sum over k in ascending order from 0.0, the
    same rounding as the dot products.
    """
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.0
        for k in range(n):
            a = A[i, k]
            for j in range(n):
                C[i, j] += a * B[k, j]


@njit(cache=True, error_model="numpy")
def _matmul(A, B):  # pragma: no cover - compiled
    C = np.empty((A.shape[0], B.shape[1]))
    _matmul_into(A, B, C)
    return C


@njit(cache=True, error_model="numpy")
def _lu_solve_columns(Q, P):  # pragma: no cover - compiled
    """Overwrite P with Q⁻¹ P (Q is overwritten by its LU factors; partial pivoting)."""
    n = Q.shape[0]
    m = P.shape[1]
    for c in range(n):
        p = c
        big = abs(Q[c, c])
        for r in range(c + 1, n):
            if abs(Q[r, c]) > big:
                big = abs(Q[r, c])
                p = r
        if p != c:
            for j in range(n):
                tmp = Q[c, j]
                Q[c, j] = Q[p, j]
                Q[p, j] = tmp
            for j in range(m):
                tmp = P[c, j]
                P[c, j] = P[p, j]
                P[p, j] = tmp
        piv = Q[c, c]
        for r in range(c + 1, n):
            f = Q[r, c] / piv
            if f != 0.0:
                for j in range(c + 1, n):
                    Q[r, j] -= f * Q[c, j]
                for j in range(m):
                    P[r, j] -= f * P[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / Q[c, c]
        for j in range(m):
            acc = P[c, j]
            for k in range(c + 1, n):
                acc -= Q[c, k] * P[k, j]
            P[c, j] = acc * inv


@njit(cache=True, error_model="numpy")
def nb_expm(A):  # pragma: no cover - compiled
    """e^A of a square matrix: Padé(6, 6) after scaling ‖A‖₁ to ≤ 0.5, then squaring.

    The Padé remainder at ‖A‖₁ ≤ 0.5 is below 1e-16 relative; agreement with
    ``scipy.linalg.expm`` is ~1e-14 on the balanced generators used here.
    """
    n = A.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(A[i, j])
        if col > norm:
            norm = col
    s = 0
    if norm > PADE_NORM:
        s = int(math.ceil(math.log2(norm / PADE_NORM)))
    scale = 0.5 ** s
    work = np.empty((6, n, n))
    X = work[0]
    X2 = work[1]
    X4 = work[2]
    X6 = work[3]
    U0 = work[4]
    V = work[5]
    for i in range(n):
        for j in range(n):
            X[i, j] = A[i, j] * scale
    _matmul_into(X, X, X2)
    _matmul_into(X2, X2, X4)
    _matmul_into(X4, X2, X6)
    for i in range(n):
        for j in range(n):
            eye = 1.0 if i == j else 0.0
            U0[i, j] = _PADE[1] * eye + _PADE[3] * X2[i, j] + _PADE[5] * X4[i, j]
            V[i, j] = (_PADE[0] * eye + _PADE[2] * X2[i, j] + _PADE[4] * X4[i, j]
                       + _PADE[6] * X6[i, j])
    U = X2  # reuse: U = X U0
    _matmul_into(X, U0, U)
    P = X4
    Q = X6
    for i in range(n):
        for j in range(n):
            P[i, j] = V[i, j] + U[i, j]
            Q[i, j] = V[i, j] - U[i, j]
    _lu_solve_columns(Q, P)
    E = P
    F = X
    for _ in range(s):
        _matmul_into(E, E, F)
        E, F = F, E
    return E.copy()


@njit(cache=True, error_model="numpy")
def nb_ackermann(Phi, Gam, T, coeffs):  # pragma: no cover - compiled
    """State-feedback gains K of x⁺ = Φ x + Γ u (one input) for a given characteristic polynomial.

    Ackermann's formula in δ-operator form: with Φ_δ = (Φ − I)/T and Γ_δ = Γ/T, the
    closed loop Φ − Γ K = I + T (Φ_δ − Γ_δ K) has the eigenvalues 1 + T δ_i, where δ_i are
    the roots of the monic polynomial δⁿ + coeffs[n−1] δⁿ⁻¹ + ... + coeffs[0]; the poles
    z_i = e^{λ_i T} give δ_i = (z_i − 1)/T. K = e_nᵀ C⁻¹ p(Φ_δ), C = [Γ_δ, Φ_δ Γ_δ, ...]:
    the δ form keeps C as well conditioned as the continuous-time one when T is small.

    Args:
        Phi: Φ ``(n, n)``.
        Gam: Γ ``(n,)``.
        T: Sample period [s].
        coeffs: ``(n,)`` coefficients c_0 .. c_{n−1} of the δ-polynomial.

    Returns:
        K ``(n,)`` (u = −K x).
    """
    n = Phi.shape[0]
    Pd = Phi.copy()
    for i in range(n):
        Pd[i, i] -= 1.0
    Pd /= T
    Gd = Gam / T
    # Cᵀ (rows Γ_δ, (Φ_δ Γ_δ)ᵀ, ...), solved for y = C⁻ᵀ e_n in place
    Ct = np.empty((n, n + 1))
    for i in range(n):
        Ct[0, i] = Gd[i]
    for j in range(1, n):
        for i in range(n):
            acc = 0.0
            for k in range(n):
                acc += Pd[i, k] * Ct[j - 1, k]
            Ct[j, i] = acc
    for i in range(n):
        Ct[i, n] = 1.0 if i == n - 1 else 0.0
    _lu_solve_columns(Ct[:, :n], Ct[:, n:])
    # K = yᵀ p(Φ_δ) = Σ c_k yᵀ Φ_δᵏ + yᵀ Φ_δⁿ (row vectors only)
    K = np.zeros(n)
    w = np.empty((2, n))
    for i in range(n):
        w[0, i] = Ct[i, n]
    cur = 0
    for k in range(n + 1):
        c = coeffs[k] if k < n else 1.0
        for i in range(n):
            K[i] += c * w[cur, i]
        if k < n:
            for j in range(n):
                acc = 0.0
                for i in range(n):
                    acc += w[cur, i] * Pd[i, j]
                w[1 - cur, j] = acc
            cur = 1 - cur
    return K


@njit(cache=True, error_model="numpy")
def nb_dare(A, G, H, tol, max_iter):  # pragma: no cover - compiled
    """Stabilizing solution X of the DARE X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q by doubling.

    The structure-preserving doubling algorithm: with A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q and
    W_k = I + G_k H_k, A_{k+1} = A_k W_k⁻¹ A_k, G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,
    H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k; H_k → X quadratically (the error falls like
    ρ(A − B K)^{2^k}).

    Args:
        A: ``(m, m)``.
        G: B R⁻¹ Bᵀ ``(m, m)``.
        H: Q ``(m, m)``.
        tol: Relative change of H at which to stop.
        max_iter: Most doublings.

    Returns:
        ``(X, converged)``.
    """
    m = A.shape[0]
    Ak = A.copy()
    Gk = G.copy()
    Hk = H.copy()
    for _ in range(max_iter):
        W = np.eye(m) + _matmul(Gk, Hk)
        Y = np.empty((m, 2 * m))
        Y[:, :m] = Ak
        Y[:, m:] = Gk
        _lu_solve_columns(W, Y)
        Y1 = np.ascontiguousarray(Y[:, :m])
        Y2 = np.ascontiguousarray(Y[:, m:])
        At = np.ascontiguousarray(Ak.T)
        Hn = Hk + _matmul(At, _matmul(Hk, Y1))
        Gn = Gk + _matmul(Ak, _matmul(Y2, At))
        Ak = _matmul(Ak, Y1)
        Hn = 0.5 * (Hn + Hn.T)
        Gk = 0.5 * (Gn + Gn.T)
        change = np.max(np.abs(Hn - Hk))
        Hk = Hn
        if not np.isfinite(change):
            return Hk, False
        if change <= tol * np.max(np.abs(Hk)):
            return Hk, True
    return Hk, False


@njit(cache=True, error_model="numpy")
def nb_joint_discretization(k, m, b, dm, dl, T):  # pragma: no cover - compiled
    """Exact ZOH model of one joint's linear link–spring–motor model, balanced coordinates.

    Args:
        k: Stiffness k̄ [N m/rad].
        m: Effective link inertia [kg m²].
        b: Motor inertia c B [kg m²].
        dm: Motor damping c D_m [N m s/rad].
        dl: Link damping D_l [N m s/rad].
        T: Hold interval [s].

    Returns:
        ``(E, scale)``: E = exp(G' T) ``(6, 6)`` of the balanced generator G' = S⁻¹ G S
        with S = diag(1, ω_l, 1, ω_m, k, k ω_m) (ω_l = √(k/m), ω_m = √(k/b)) over the
        coordinates (q, q̇, θ, θ̇, τ, τ̇), and S's diagonal ``(6,)``. In the original
        coordinates Φ = E[:4, :4] (scaled back), Γ = E[:4, 4], Γ₁ = E[:4, 5].
    """
    wl = math.sqrt(k / m)
    wm = math.sqrt(k / b)
    G = np.zeros((6, 6))
    G[0, 1] = wl
    G[1, 0] = -wl
    G[1, 1] = -dl / m
    G[1, 2] = wl
    G[2, 3] = wm
    G[3, 0] = wm
    G[3, 2] = -wm
    G[3, 3] = -dm / b
    G[3, 4] = wm
    G[4, 5] = wm
    E = nb_expm(G * T)
    scale = np.array([1.0, wl, 1.0, wm, k, k * wm])
    return E, scale


@njit(cache=True, error_model="numpy")
def nb_joint_model(k, m, b, dm, dl, T):  # pragma: no cover - compiled
    """Φ ``(4, 4)``, Γ ``(4,)`` and Γ₁ ``(4,)`` of one joint in the original coordinates.

    See :func:`nb_joint_discretization` for the arguments. Γ is the response at T to a unit
    held torque [N m], Γ₁ = ∫₀ᵀ e^{A(T−s)} b s ds the response to a unit torque ramp [N m/s].
    """
    E, S = nb_joint_discretization(k, m, b, dm, dl, T)
    Phi = np.empty((4, 4))
    Gam = np.empty(4)
    Gam1 = np.empty(4)
    for i in range(4):
        for j in range(4):
            Phi[i, j] = S[i] * E[i, j] / S[j]
        Gam[i] = S[i] * E[i, 4] / S[4]
        Gam1[i] = S[i] * E[i, 5] / S[5]
    return Phi, Gam, Gam1


@njit(cache=True, error_model="numpy")
def nb_augmented(Phi, Gam, T):  # pragma: no cover - compiled
    """Φ_aug ``(5, 5)``, Γ_aug ``(5,)``: the model with the integrator w⁺ = w + T e_q."""
    Pa = np.zeros((5, 5))
    Ga = np.zeros(5)
    for i in range(4):
        for j in range(4):
            Pa[i, j] = Phi[i, j]
        Ga[i] = Gam[i]
    Pa[4, 0] = T
    Pa[4, 4] = 1.0
    return Pa, Ga


@njit(cache=True, error_model="numpy")
def nb_joint_design(k, m, b, dm, dl, T, coeffs, tau_rate):  # pragma: no cover - compiled
    """Gains and ripple offset of one joint for one hold interval.

    Args:
        k: Stiffness k̄ [N m/rad].
        m: Effective link inertia [kg m²].
        b: Motor inertia c B [kg m²].
        dm: Motor damping c D_m [N m s/rad].
        dl: Link damping D_l [N m s/rad].
        T: Hold interval [s].
        coeffs: ``(5,)`` δ-polynomial coefficients of the link loop (:func:`nb_ackermann`).
        tau_rate: τ̇_d over the interval [N m/s] (the secant of the two feedforwards).

    Returns:
        ``(K, offset, mu)``: K ``(5,)`` on [e_q, e_q̇, e_θ, e_θ̇, w] in the original units
        (τ = ... − K · [e − e*; w]); offset e* ``(4,)`` (e*_q = 0); the torque correction μ
        [N m].
    """
    E, S = nb_joint_discretization(k, m, b, dm, dl, T)
    wl = S[1]
    # balanced augmented model: w' = ω_l w, so w'⁺ = w' + ω_l T q
    Pa = np.zeros((5, 5))
    Ga = np.zeros(5)
    for i in range(4):
        for j in range(4):
            Pa[i, j] = E[i, j]
        Ga[i] = E[i, 4]
    Pa[4, 0] = wl * T
    Pa[4, 4] = 1.0
    Kb = nb_ackermann(Pa, Ga, T, coeffs)
    K = np.empty(5)
    for j in range(4):
        K[j] = S[4] * Kb[j] / S[j]
    K[4] = S[4] * Kb[4] * wl
    # one-period map: (I − Φ) e* − Γ μ = −r, r = (Γ₁ − T/2 Γ) τ̇, e*_q = 0 (balanced, / T)
    A = np.empty((4, 4))
    rhs = np.empty(4)
    u1 = tau_rate / S[5]
    u0 = tau_rate / S[4]
    for i in range(4):
        for j in range(3):
            A[i, j] = ((1.0 if i == j + 1 else 0.0) - E[i, j + 1]) / T
        A[i, 3] = -E[i, 4] / T
        rhs[i] = -(E[i, 5] * u1 - 0.5 * T * E[i, 4] * u0) / T
    z = nb_solve(A, rhs)
    offset = np.empty(4)
    offset[0] = 0.0
    for j in range(3):
        offset[j + 1] = S[j + 1] * z[j]
    return K, offset, S[4] * z[3]


@njit(cache=True, error_model="numpy")
def nb_stiffness_model(beta_s, beta_ds, T):  # pragma: no cover - compiled
    """Exact ZOH model of the stiffness side over one interval, linearized at the sample.

    Over [t_j, t_j + T] with a held commanded acceleration v = β_j + γ u_k the stiffness
    side is s̈ = v + β_s (s − s_j) + β_ṡ (ṡ − ṡ_j) (β linearized at the sample). With
    A = [[0, 1], [β_s, β_ṡ]] and Ψ = ∫₀ᵀ e^{Aτ} dτ (from one exponential of
    ``[[A, I], [0, 0]] T`` in balanced coordinates) the samples obey
    s⁺ = s + Ψ₀₀ ṡ + Ψ₀₁ v, ṡ⁺ = ṡ + Ψ₁₀ ṡ + Ψ₁₁ v. For the direct model (β = 0) this is
    the double integrator s⁺ = s + T ṡ + T²/2 v, ṡ⁺ = ṡ + T v.

    Args:
        beta_s: ∂β/∂s at the sample [1/s²].
        beta_ds: ∂β/∂ṡ at the sample [1/s].
        T: Hold interval [s].

    Returns:
        ``(Phi, Gam, Psi)``: Φ ``(2, 2)`` and Γ ``(2,)`` of (s, ṡ) with input v, and Ψ.
    """
    w = math.sqrt(abs(beta_s)) + abs(beta_ds) + 1.0 / T
    G = np.zeros((4, 4))
    G[0, 1] = w * T
    G[1, 0] = beta_s / w * T
    G[1, 1] = beta_ds * T
    G[0, 2] = T
    G[1, 3] = T
    E = nb_expm(G)
    S = (1.0, w)
    Psi = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            Psi[i, j] = S[i] * E[i, 2 + j] / S[j]
    Phi = np.array([[1.0, Psi[0, 0]], [0.0, 1.0 + Psi[1, 0]]])
    Gam = np.array([Psi[0, 1], Psi[1, 1]])
    return Phi, Gam, Psi


@njit(cache=True, error_model="numpy")
def nb_stiffness_gains(beta_s, beta_ds, T, coeffs):  # pragma: no cover - compiled
    """K_s ``(2,)`` of :func:`nb_stiffness_model` for the δ-coefficients of its two poles."""
    Phi, Gam, _ = nb_stiffness_model(beta_s, beta_ds, T)
    return nb_ackermann(Phi, Gam, T, coeffs)


@njit(cache=True, error_model="numpy")
def _rate_reference(Psi, ds_step, dds_step):  # pragma: no cover - compiled
    """The rate and held acceleration (ρ, v̄) = Ψ⁻¹ [Δs_d, Δṡ_d] of one interval.

    They carry the discrete model from s_d(t) to s_d(t + T) and change its rate by Δṡ_d.
    """
    det = Psi[0, 0] * Psi[1, 1] - Psi[0, 1] * Psi[1, 0]
    rho = (Psi[1, 1] * ds_step - Psi[0, 1] * dds_step) / det
    vbar = (Psi[0, 0] * dds_step - Psi[1, 0] * ds_step) / det
    return rho, vbar


@njit(cache=True, error_model="numpy")
def _nominal_stiffness(sp, i, qd, ff):  # pragma: no cover - compiled
    """Joint i's σ = f(s_d) g′(δ_d) at the nominal motion (δ_d = q_d − θ_d) [N m/rad]."""
    f0, _, _, _, g1, _, _ = joint_fg(sp, i, ff[2, i], qd[0, i] - ff[0, i])
    return f0 * g1


@njit(cache=True, error_model="numpy")
def nb_sampled_data_law(model, design, x, qd0, kd0, qd1, kd1, ff0, ff1, ff2, integral,
                        u):  # pragma: no cover - compiled
    """The held input u = [τ; u_k] at a sample, and the integrator update (in place).

    Args:
        model: The controller's model, a :class:`vsc.simulation._nb_control.ModelArrays`
            ``(cm, stiffness, cB, cDm, Dl)``: compiled arm, stiffness parameters
            (:mod:`vsc.stiffness.kernels`), c·B [kg m²], c·D_m and D_l [N m s/rad] ``(n,)``.
        design: ``(DESIGN_SIZE,)``: T [s], the link loop's 5 δ-coefficients, the stiffness
            loop's 2 (:class:`vsc.control.sampled_data.SampledDataController`).
        x: Measured state ``(6n,)`` at t_j.
        qd0: q_d and derivatives 0..4 at t_j ``(5, n)``.
        kd0: σ_d and derivatives 0..2 at t_j ``(3, n)``.
        qd1: The same at t_j + T.
        kd1: The same at t_j + T.
        ff0: :func:`vsc.simulation._nb_control.nb_feedforward` output at t_j ``(6, n)``:
            θ_d, θ̇_d, s_d, ṡ_d, τ_d, u_k,d.
        ff1: The same at t_j + T.
        ff2: The same at t_j + 2T (only s_d, ṡ_d are used: the stiffness loop's rate
            offset at the next sample, so that its reference sequence is consistent with
            the discrete double integrator).
        integral: The integrator states w ``(n,)`` [rad s]: read, then advanced by T e_q.
        u: Output ``(2n,)``, written.
    """
    cm, sp, cB, cDm, Dl = model
    n = cB.shape[0]
    T = design[0]
    lc = design[1:6]
    sc = design[6:8]
    qbar = np.empty(n)
    for i in range(n):
        qbar[i] = 0.5 * (qd0[0, i] + qd1[0, i])
    M = nb_mass_matrix(cm, qbar)
    # diagonal of M⁻¹ (one LU with the identity as right-hand side)
    Minv = np.zeros((n, n))
    for i in range(n):
        Minv[i, i] = 1.0
    _lu_solve_columns(M, Minv)
    inputs = has_stiffness_input(sp)  # a bool, or per joint on a mixed arm
    for i in range(n):
        if joint_flag(inputs, i):
            kbar = 0.5 * (kd0[0, i] + kd1[0, i])
        else:  # no stiffness reference (a constant joint): σ = f(s_d) g′(δ_d), its own k
            kbar = 0.5 * (_nominal_stiffness(sp, i, qd0, ff0)
                          + _nominal_stiffness(sp, i, qd1, ff1))
        tau_bar = 0.5 * (ff0[4, i] + ff1[4, i])
        tau_rate = (ff1[4, i] - ff0[4, i]) / T
        K, off, mu = nb_joint_design(kbar, 1.0 / Minv[i, i], cB[i], cDm[i], Dl[i], T, lc,
                                     tau_rate)
        eq = x[i] - qd0[0, i]
        e1 = x[n + i] - qd0[1, i] - off[1]
        e2 = x[2 * n + i] - ff0[0, i] - off[2]
        e3 = x[3 * n + i] - ff0[1, i] - off[3]
        u[i] = tau_bar + mu - (K[0] * eq + K[1] * e1 + K[2] * e2 + K[3] * e3
                               + K[4] * integral[i])
        integral[i] += T * eq
    nb_stiffness_loop(sp, T, sc, x, qd0, qd1, ff0, ff1, ff2, u)


@njit(cache=True, error_model="numpy")
def nb_stiffness_loop(sp, T, sc, x, qd0, qd1, ff0, ff1, ff2, u):  # pragma: no cover - compiled
    """The stiffness loop's held inputs u_k into ``u[n:]`` (the module doc's last item).

    It reads only the stiffness side (s, ṡ) and, through β, the deflection at the sample,
    so a link/motor law beside it leaves its poles at the designed e^{λT}.

    Args:
        sp: The stiffness model's parameters (:mod:`vsc.stiffness.kernels`).
        T: Hold interval [s].
        sc: The stiffness loop's two δ-coefficients (:func:`nb_ackermann`).
        x: Measured state ``(6n,)`` at t_j.
        qd0: q_d and derivatives 0..4 at t_j ``(5, n)``.
        qd1: The same at t_j + T.
        ff0: The feedforward at t_j ``(6, n)`` (:func:`nb_sampled_data_law`).
        ff1: The same at t_j + T.
        ff2: The same at t_j + 2T (only s_d, ṡ_d are read).
        u: ``(2n,)``: ``u[n:]`` is written (zeros without a stiffness input).
    """
    n = qd0.shape[1]
    # the stiffness side's model only changes with (β_s, β_ṡ): reuse it across joints
    # (for the direct model it is the same double integrator for every joint)
    cached = (np.nan, np.nan)
    Phi_s = np.empty((2, 2))
    Gam_s = np.empty(2)
    Psi = np.empty((2, 2))
    Ks = np.empty(2)
    inputs = has_stiffness_input(sp)  # a bool, or per joint on a mixed arm
    for i in range(n):
        if not joint_flag(inputs, i):  # no stiffness input (a constant joint): no loop
            u[n + i] = 0.0
            continue
        s = x[4 * n + i]
        ds = x[5 * n + i]
        delta = x[i] - x[2 * n + i]
        # β over the interval: its s, ṡ dependence is in the model below; the deflection
        # moves on with the motion, so β is taken at the interval's mid-point deflection
        # (the nominal increment of δ_d = q_d − θ_d over the interval, halved)
        delta_mid = delta + 0.5 * ((qd1[0, i] - ff1[0, i]) - (qd0[0, i] - ff0[0, i]))
        beta, gamma = joint_beta_gamma(sp, i, delta_mid, s, ds)
        hs = 1e-6 * max(abs(s), 1e-3)
        hd = 1e-6 * max(abs(ds), 1.0)
        beta_s = (joint_beta_gamma(sp, i, delta, s + hs, ds)[0]
                  - joint_beta_gamma(sp, i, delta, s - hs, ds)[0]) / (2.0 * hs)
        beta_ds = (joint_beta_gamma(sp, i, delta, s, ds + hd)[0]
                   - joint_beta_gamma(sp, i, delta, s, ds - hd)[0]) / (2.0 * hd)
        if beta_s != cached[0] or beta_ds != cached[1]:
            Phi_s, Gam_s, Psi = nb_stiffness_model(beta_s, beta_ds, T)
            Ks = nb_ackermann(Phi_s, Gam_s, T, sc)
            cached = (beta_s, beta_ds)
        # rate references ρ_j, ρ_{j+1} of the discrete model (Ψ⁻¹ of the reference's exact
        # increments over [t_j, t_j + T] and [t_j + T, t_j + 2T]): the sampled s_d is then
        # a trajectory of the model with v_ff = (ρ_{j+1} − (1 + Ψ₁₀) ρ_j)/Ψ₁₁
        rho0 = _rate_reference(Psi, ff1[2, i] - ff0[2, i], ff1[3, i] - ff0[3, i])[0]
        rho1 = _rate_reference(Psi, ff2[2, i] - ff1[2, i], ff2[3, i] - ff1[3, i])[0]
        v_ff = (rho1 - Phi_s[1, 1] * rho0) / Gam_s[1]
        v = v_ff - (Ks[0] * (s - ff0[2, i]) + Ks[1] * (ds - rho0))
        u[n + i] = (v - beta) / gamma


@njit(cache=True, error_model="numpy")
def nb_sampled_feedforwards(model, k_low, k_high, qd, kd, qd_next, kd_next, ff, err_x, info,
                            bad):
    """The Sec. III feedforward at t_j, t_j + T and t_j + 2T (both sampled-data laws).

    Args:
        model: The controller's :class:`ModelArrays`.
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad].
        qd: q_d and derivatives 0..4 at t_j ``(5, n)``.
        kd: σ_d and derivatives 0..2 at t_j ``(3, n)``.
        qd_next: The same at t_j + T and t_j + 2T ``(2, 5, n)``.
        kd_next: The same ``(2, 3, n)``.
        ff: ``(3, 6, n)``, written: :func:`nb_feedforward` at the three times (at t_j + 2T
            only the rows s_d, ṡ_d the laws read are certain to be filled).
        err_x: As in :func:`nb_feedforward`.
        info: As in :func:`nb_feedforward`.
        bad: As in :func:`nb_feedforward`.

    Returns:
        The status: ``OK`` or a failure code of :func:`nb_feedforward`.
    """
    n = model.cB.shape[0]
    status = nb_feedforward(model, qd, kd, k_low, k_high, ff[0], err_x, info, bad)
    if status != OK:
        return status
    status = nb_feedforward(model, qd_next[0], kd_next[0], k_low, k_high, ff[1], err_x, info,
                            bad)
    if status != OK:
        return status
    if any_flag(has_stiffness_input(model.stiffness)) and is_linear_spring(model.stiffness):
        # linear springs: s_d = σ_d and ṡ_d = σ̇_d (solve_slots), the only rows the laws
        # read at t_j + 2T
        for i in range(n):
            ff[2, 2, i] = kd_next[1, 0, i]
            ff[2, 3, i] = kd_next[1, 1, i]
        return OK
    return nb_feedforward(model, qd_next[1], kd_next[1], k_low, k_high, ff[2], err_x, info,
                          bad)


@njit(cache=True, error_model="numpy")
def nb_sampled_data_control(model, k_low, k_high, design, x, qd, kd, qd_next, kd_next,
                            integral, u, err_x, info, bad):
    """The held input of :class:`vsc.control.SampledDataController` at a sample t_j.

    Evaluates the Sec. III feedforward at t_j, t_j + T and t_j + 2T
    (:func:`nb_sampled_feedforwards`) and calls
    :func:`vsc.control._sampled_data_kernels.nb_sampled_data_law` (which advances the
    integrator states ``integral`` in place).

    Args:
        model: The controller's :class:`ModelArrays`.
        k_low: Lower end of the stiffness model's range ``(n,)`` [N m/rad].
        k_high: Upper end ``(n,)`` [N m/rad].
        design: The controller's design array (period and δ-coefficients, see
            :mod:`vsc.control._sampled_data_kernels`).
        x: Measured state ``(6n,)``.
        qd: q_d and derivatives 0..4 at t_j ``(5, n)``.
        kd: σ_d and derivatives 0..2 at t_j ``(3, n)``.
        qd_next: The same at t_j + T and t_j + 2T ``(2, 5, n)``.
        kd_next: The same ``(2, 3, n)``.
        integral: The integrator states ``(n,)`` (advanced in place).
        u: Output ``(2n,)``.
        err_x: As in :func:`nb_feedforward`.
        info: As in :func:`nb_feedforward`.
        bad: As in :func:`nb_feedforward`.

    Returns:
        The status: ``OK`` or a failure code of :func:`nb_feedforward` (then ``u`` and
        ``integral`` are unchanged).
    """
    n = model.cB.shape[0]
    ff = np.empty((3, 6, n))
    status = nb_sampled_feedforwards(model, k_low, k_high, qd, kd, qd_next, kd_next, ff,
                                     err_x, info, bad)
    if status != OK:
        return status
    nb_sampled_data_law(model, design, x, qd, kd, qd_next[0], kd_next[0], ff[0], ff[1], ff[2],
                        integral, u)
    return OK
