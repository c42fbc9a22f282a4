"""The outer linear loop, Sec. IV-C: v_c = v_f + P (z_d − z), eq. (35)."""

from __future__ import annotations

import numpy as np
from numba import njit

from vsc.control.gains import OuterLoopGains
from vsc.stiffness.kernels import joint_flag


@njit(cache=True, error_model="numpy")
def nb_outer_loop(Pq, Pk, qd, kd, q, dq, ddq, d3q, sigma, dsigma, stiffness_output, v_q,
                  v_k, joints=None):  # pragma: no cover - compiled
    """Eq. (35) per joint: v_q = q_d⁽⁴⁾ + P_q (z_d − z), v_k = σ̈_d + P_k (σ_d − σ, σ̇_d − σ̇).

    Args:
        Pq: Position gains ``(n, 4)``.
        Pk: Stiffness gains ``(n, 2)``.
        qd: q_d and derivatives 0..4 ``(5, n)``.
        kd: σ_d and derivatives 0..2 ``(3, n)`` (unused without stiffness output).
        q: Link position ``(n,)`` [rad] (Ψ(x_e)).
        dq: Its first derivative ``(n,)``.
        ddq: Its second derivative ``(n,)``.
        d3q: Its third derivative ``(n,)``.
        sigma: Joint stiffness ``(n,)`` [N m/rad].
        dsigma: Its rate ``(n,)``.
        stiffness_output: False: v_k = 0 (a bool, or one 0/1 per joint ``(n,)``).
        v_q: Output ``(n,)`` [rad/s⁴].
        v_k: Output ``(n,)`` [N m/(rad s²)].
        joints: The joints to compute ``(m,)`` int (the others' entries are not written);
            None: all (a mixed arm's law passes its spring joints: the rigid ones have
            their own order-2 loop).
    """
    m = q.shape[0]
    if joints is not None:
        m = joints.shape[0]
    for c in range(m):
        j = c
        if joints is not None:
            j = joints[c]
        v_q[j] = qd[4, j] + (Pq[j, 0] * (qd[0, j] - q[j]) + Pq[j, 1] * (qd[1, j] - dq[j])
                             + Pq[j, 2] * (qd[2, j] - ddq[j]) + Pq[j, 3] * (qd[3, j] - d3q[j]))
        if joint_flag(stiffness_output, j):
            v_k[j] = kd[2, j] + (Pk[j, 0] * (kd[0, j] - sigma[j])
                                 + Pk[j, 1] * (kd[1, j] - dsigma[j]))
        else:
            v_k[j] = 0.0


def outer_loop(gains: OuterLoopGains, z_q: np.ndarray, z_k: np.ndarray,
               qd: np.ndarray, kd: np.ndarray | None,
               stiffness_output: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """New inputs v_q, v_k of the linearized arm, eqs. (31)–(32).

    Note that eq. (35) prints v_f = [q_d⁽⁴⁾; k̇_d]; eq. (32) and the relative
    degree 2 of the stiffness make the stiffness feedforward k̈_d, which is used here.

    Args:
        gains: Outer-loop gains for n joints.
        z_q: [q, q̇, q̈, q⁽³⁾] of the arm, shape ``(4, n)`` (from Ψ(x_e)).
        z_k: [σ, σ̇] of the arm, shape ``(2, n)``.
        qd: [q_d, ..., q_d⁽⁴⁾], shape ``(5, n)``.
        kd: [σ_d, σ̇_d, σ̈_d], shape ``(3, n)``, or None (no stiffness output).
        stiffness_output: Which joints have a stiffness output, ``(n,)`` 0/1 (a mixed arm:
            v_k = 0 on the others); None: every joint when ``kd`` is given.

    Returns:
        v_q [rad/s⁴] and v_k [N m/(rad s²)], shapes ``(n,)`` (v_k zero without kd).
    """
    n = qd.shape[1]
    z_q = np.array(z_q, dtype=float, order="C")
    z_k = np.array(z_k, dtype=float, order="C")
    v_q = np.empty(n)
    v_k = np.empty(n)
    nb_outer_loop(np.array(gains.position, dtype=float, order="C"),
                  np.array(gains.stiffness, dtype=float, order="C"),
                  np.array(qd, dtype=float, order="C"),
                  np.zeros((3, n)) if kd is None else np.array(kd, dtype=float, order="C"),
                  z_q[0], z_q[1], z_q[2], z_q[3], z_k[0], z_k[1],
                  _output_flag(kd, stiffness_output), v_q, v_k)
    return v_q, v_k


def _output_flag(kd: np.ndarray | None, stiffness_output: np.ndarray | None) -> bool | np.ndarray:
    """The kernel's flag: False without kd, else the per-joint mask (int64) or True."""
    if kd is None:
        return False
    if stiffness_output is None:
        return True
    return np.ascontiguousarray(stiffness_output, dtype=np.int64)
