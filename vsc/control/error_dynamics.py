"""The designed linear error dynamics (33)–(34), solved in closed form.

Under exact linearization and the outer loop (35), the tracking errors
e_q = q_d − q and e_k = σ_d − σ obey, joint by joint,

    e_q⁽⁴⁾ + P_q3 e_q⁽³⁾ + P_q2 ë_q + P_q1 ė_q + P_q0 e_q = 0,
    ë_k + P_k1 ė_k + P_k0 e_k = 0,

whatever the references. This module gives their solution from any initial
error, e(t) = C exp(A_c t) e(0) with the companion matrix A_c, so that a
simulated arm can be compared with what was designed.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from vsc.control.gains import OuterLoopGains


def companion_matrix(gains_row: np.ndarray) -> np.ndarray:
    """A_c of e⁽ᵐ⁾ = −Σ P_i e⁽ⁱ⁾ with the state [e, ė, ..., e⁽ᵐ⁻¹⁾].

    Args:
        gains_row: [P_0, ..., P_{m-1}].

    Returns:
        The ``(m, m)`` companion matrix.
    """
    m = len(gains_row)
    A = np.eye(m, k=1)
    A[-1, :] = -np.asarray(gains_row, dtype=float)
    return A


def predicted_errors(gains: OuterLoopGains, e0_q: np.ndarray, e0_k: np.ndarray | None,
                     t: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Tracking errors the designed dynamics (33)–(34) predict from initial errors.

    Args:
        gains: The outer-loop gains (n joints).
        e0_q: Initial position error and its derivatives, shape ``(4, n)``:
            [q_d − q, q̇_d − q̇, q̈_d − q̈, q_d⁽³⁾ − q⁽³⁾] at t[0] (from Ψ(x_e)).
        e0_k: Initial stiffness error [σ_d − σ, σ̇_d − σ̇], shape ``(2, n)``, or None.
        t: Sample times [s], shape ``(N,)``, measured from the initial instant t[0].

    Returns:
        e_q(t) of shape ``(N, n)`` [rad] and e_k(t) ``(N, n)`` [N m/rad] (or None).
    """
    t = np.asarray(t, dtype=float) - float(t[0])
    n = gains.n

    def solve(rows: np.ndarray, e0: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, n))
        for j in range(n):
            A = companion_matrix(rows[j])
            steps: dict[float, np.ndarray] = {}
            x = np.array(e0[:, j], dtype=float)
            out[0, j] = x[0]
            for i in range(1, t.size):
                h = float(t[i] - t[i - 1])
                if h not in steps:
                    steps[h] = scipy.linalg.expm(A * h)
                x = steps[h] @ x
                out[i, j] = x[0]
        return out

    e_q = solve(gains.position, np.asarray(e0_q, dtype=float))
    e_k = solve(gains.stiffness, np.asarray(e0_k, dtype=float)) if e0_k is not None else None
    return e_q, e_k
