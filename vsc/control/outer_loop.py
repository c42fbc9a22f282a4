"""The outer linear loop, Sec. IV-C: v_c = v_f + P (z_d − z), eq. (35)."""

from __future__ import annotations

import numpy as np

from vsc.control.gains import OuterLoopGains


def outer_loop(gains: OuterLoopGains, z_q: np.ndarray, z_k: np.ndarray,
               qd: np.ndarray, kd: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """New inputs v_q, v_k of the linearized arm, eqs. (31)–(32).

    Note that eq. (35) prints v_f = [q_d⁽⁴⁾; k̇_d]; eq. (32) and the relative
    degree 2 of the stiffness make the stiffness feedforward k̈_d, which is used here.

    Args:
        gains: Outer-loop gains for n joints.
        z_q: [q, q̇, q̈, q⁽³⁾] of the arm, shape ``(4, n)`` (from Ψ(x_e)).
        z_k: [σ, σ̇] of the arm, shape ``(2, n)``.
        qd: [q_d, ..., q_d⁽⁴⁾], shape ``(5, n)``.
        kd: [σ_d, σ̇_d, σ̈_d], shape ``(3, n)``, or None (no stiffness output).

    Returns:
        v_q [rad/s⁴] and v_k [N m/(rad s²)], shapes ``(n,)`` (v_k zero without kd).
    """
    Pq = gains.position
    v_q = qd[4] + np.einsum("ji,ij->j", Pq, qd[:4] - z_q)
    if kd is None:
        return v_q, np.zeros_like(v_q)
    Pk = gains.stiffness
    v_k = kd[2] + np.einsum("ji,ij->j", Pk, kd[:2] - z_k)
    return v_q, v_k
