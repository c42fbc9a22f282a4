"""The terms of the input–output linearization, eqs. (18)–(21) and (26)–(29).

For every stiffness model vsc writes the transmission of joint i as
φ_i = f(s_i) g(δ_i), δ = q − θ (see :mod:`vsc.stiffness`), its joint stiffness
as σ = f(s) g′(δ), and the stiffness side as s̈ = β + γ u_k. Differentiating
the link equation M q̈ + N + D_l q̇ + φ = 0 twice and σ twice gives

    [q⁽⁴⁾; σ̈] = [α_q; α_σ] + Q(x) [τ; u_k]

with the decoupling matrix

    Q = [[ M⁻¹ A,  −M⁻¹ C ],
         [   −E,       F  ]],
    A = φ_δ /(cB),  C = φ_s γ,  E = σ_δ /(cB),  F = σ_s γ      (all diagonal)

(c is the model's inertia factor, B the motor inertia). For a linear spring
φ = k(q − θ): A = K B⁻¹, C = Φγ, E = 0, F = γ, which is eq. (21) (static, with
γ from eq. (17)) and eq. (28) (dynamic extension, γ = 1). Note the sign: the
paper's eq. (21) prints +M⁻¹Φγ in the upper right block; differentiating (1)
as in eq. (18) gives −M⁻¹Φγ, the sign eq. (28) has. Per joint the 2×2 block
[[A, −C], [−E, F]] has determinant γ/(cB) · (φ_δ σ_s − φ_s σ_δ)
= γ/(cB) · f f′ (g′² − g g″), so Q is singular exactly where γ = 0, f = 0,
f′ = 0 or g′² = g g″ (condition (22) for linear springs: k > 0, γ ≠ 0).

On the valid set of every built-in model f > 0, f′ > 0 (the branch the models use) and
g′² − g g″ > 0, so the determinant has the sign of γ. The laws therefore count a block as
singular where det·sign(γ) is not positive (relative to ``SINGULAR_TOLERANCE``): at the
singular set and beyond it, so a trajectory that steps across the set between two
evaluations (the cubic transmission's s = −a2/(2 a1), or k through 0 for a linear spring)
ends in :class:`~vsc.exceptions.SingularDecouplingError` rather than in an exploding input.

Nothing here divides by M: the law is solved in torque space,
A τ − C u = M v_q + r₀, with r₀ = −M α_q.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from vsc.exceptions import SingularDecouplingError

#: Relative size below which a joint's 2×2 decoupling block counts as singular.
SINGULAR_TOLERANCE = 1e-12

#: Why a block is singular (the message of SingularDecouplingError, both backends).
SINGULAR_REASON = (
    "det of [[φ_δ/(cB), −φ_s γ], [−σ_δ/(cB), σ_s γ]] is zero or has the wrong sign: the "
    "state reached or crossed the singular set (condition (22): k > 0 and γ ≠ 0 for "
    "linear springs; f f′ ≠ 0 for antagonistic joints)")


class LinearizationTerms(NamedTuple):
    """Everything the linearizing laws need at one state x_e.

    Attributes:
        q, dq, ddq, d3q: Link position [rad] and its derivatives up to the third,
            from the state (the map Ψ of Sec. IV-C); shapes ``(n,)``.
        sigma, dsigma: Joint stiffness σ [N m/rad] and its rate [N m/(rad s)].
        M: Link inertia matrix [kg m²], ``(n, n)``.
        r0: Torque-space drift −M α_q [N m/s²], ``(n,)``.
        alpha_sigma: Stiffness drift α_σ [N m/(rad s²)], ``(n,)``.
        A, C, E, F: Diagonals of the decoupling blocks (module docstring).
        det: Per-joint determinant A F − C E of the 2×2 blocks.
        gamma: γ of the stiffness side s̈ = β + γ u_k, ``(n,)`` (its sign is det's on the
            valid set).
    """

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    d3q: np.ndarray
    sigma: np.ndarray
    dsigma: np.ndarray
    M: np.ndarray
    r0: np.ndarray
    alpha_sigma: np.ndarray
    A: np.ndarray
    C: np.ndarray
    E: np.ndarray
    F: np.ndarray
    det: np.ndarray
    gamma: np.ndarray | None = None

    def decoupling_matrix(self) -> np.ndarray:
        """The decoupling matrix Q(x_e), eq. (21)/(28), shape ``(2n, 2n)``."""
        Minv = np.linalg.inv(self.M)
        return np.block([
            [Minv * self.A[None, :], -Minv * self.C[None, :]],
            [np.diag(-self.E), np.diag(self.F)],
        ])

    def alpha(self) -> np.ndarray:
        """The drift [α_q; α_σ] of eq. (19)/(27), shape ``(2n,)``."""
        return np.concatenate([-np.linalg.solve(self.M, self.r0), self.alpha_sigma])


class Linearizer:
    """Computes the linearization terms of a :class:`vsc.model.VariableStiffnessArm`.

    Args:
        plant: The arm; its stiffness model supplies f, g, β, γ.
    """

    def __init__(self, plant):
        self.plant = plant
        self.n = plant.n
        self.model = plant.arm.model
        self.data = self.model.createData()
        self.stiffness = plant.stiffness
        c = float(plant.stiffness.inertia_factor)
        self._cB = c * np.asarray(plant.params.motor_inertia, dtype=float)
        self._cDm = c * np.asarray(plant.params.motor_damping, dtype=float)
        self._Dl = np.asarray(plant.params.link_damping, dtype=float)
        self._dyn = plant.dynamics
        self._zeros = np.zeros(self.n)

    def terms(self, x: np.ndarray) -> LinearizationTerms:
        """Linearization terms at state ``x`` = [q, q̇, θ, θ̇, s, ṡ].

        Args:
            x: The state, shape ``(6n,)``.

        Returns:
            The terms; σ and the derivatives of q are those of the state (Ψ(x_e)).
        """
        n = self.n
        q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
        f0, f1, f2 = self.stiffness.f(s)
        g0, g1, g2, g3 = self.stiffness.g(q - th)
        beta, gamma = self.stiffness.dynamics(q, th, s, ds)
        phi = f0 * g0
        # first and second partials of φ = f g and σ = f g′ in (δ, s)
        phi_d, phi_s = f0 * g1, f1 * g0
        phi_dd, phi_ds, phi_ss = f0 * g2, f1 * g1, f2 * g0
        sigma = f0 * g1
        sig_d, sig_s = f0 * g2, f1 * g1
        sig_dd, sig_ds, sig_ss = f0 * g3, f1 * g2, f2 * g1

        Dl = self._Dl
        ddq = pin.aba(self.model, self.data, q, dq, -phi - Dl * dq)
        M = self._dyn.mass_matrix(q)
        dd = dq - dth
        dphi = phi_d * dd + phi_s * ds
        dsigma = sig_d * dd + sig_s * ds
        dtau0 = self._dyn.time_derivatives(q, dq, ddq, self._zeros, self._zeros).dtau
        d3q = -np.linalg.solve(M, dtau0 + Dl * ddq + dphi)
        ddtau0 = self._dyn.time_derivatives(q, dq, ddq, d3q, self._zeros).ddtau

        # θ̈ = (τ − cD_m θ̇ + φ)/(cB): its τ-free part
        thdd0 = (phi - self._cDm * dth) / self._cB
        quad_phi = phi_dd * dd * dd + 2.0 * phi_ds * dd * ds + phi_ss * ds * ds
        quad_sig = sig_dd * dd * dd + 2.0 * sig_ds * dd * ds + sig_ss * ds * ds
        r0 = ddtau0 + Dl * d3q + phi_d * (ddq - thdd0) + phi_s * beta + quad_phi
        alpha_sigma = sig_d * (ddq - thdd0) + sig_s * beta + quad_sig
        A = phi_d / self._cB
        C = phi_s * gamma
        E = sig_d / self._cB
        F = sig_s * gamma
        return LinearizationTerms(q, dq, ddq, d3q, sigma, dsigma, M, r0, alpha_sigma,
                                  A, C, E, F, A * F - C * E, np.asarray(gamma, dtype=float))

    def solve(self, terms: LinearizationTerms, v_q: np.ndarray, v_k: np.ndarray,
              x: np.ndarray, time: float | None = None,
              stiffness_output: bool = True) -> np.ndarray:
        """The input [τ; u_k] that gives q⁽⁴⁾ = v_q and σ̈ = v_k, eq. (23)/(30).

        Args:
            terms: From :meth:`terms` at ``x``.
            v_q: Desired q⁽⁴⁾ [rad/s⁴], ``(n,)``.
            v_k: Desired σ̈ [N m/(rad s²)], ``(n,)``.
            x: The state (only for the error report).
            time: The time [s] (only for the error report).
            stiffness_output: False for models without a stiffness input (constant
                stiffness): then only q is linearized and u_k = 0.

        Returns:
            The input, shape ``(2n,)``.

        Raises:
            SingularDecouplingError: If a joint's block of Q is singular at ``x``.
        """
        rhs_q = terms.M @ v_q + terms.r0
        if not stiffness_output:
            bad = np.flatnonzero(np.abs(terms.A) <= SINGULAR_TOLERANCE * np.abs(self._cB) ** -1)
            if bad.size:
                raise SingularDecouplingError(x, bad, "joint stiffness σ = 0", time)
            return np.concatenate([rhs_q / terms.A, self._zeros])
        rhs_k = v_k - terms.alpha_sigma
        det = terms.det
        scale = np.abs(terms.A * terms.F) + np.abs(terms.C * terms.E)
        signed = det * np.sign(terms.gamma) if terms.gamma is not None else np.abs(det)
        bad = np.flatnonzero(~(signed > SINGULAR_TOLERANCE * np.maximum(scale, 1e-300)))
        if bad.size:
            raise SingularDecouplingError(x, bad, SINGULAR_REASON, time)
        tau = (terms.F * rhs_q + terms.C * rhs_k) / det
        u_k = (terms.E * rhs_q + terms.A * rhs_k) / det
        return np.concatenate([tau, u_k])
