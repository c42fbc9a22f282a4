"""The numpy reference kernel (the test oracle) behind :class:`vsc.dynamics.RigidBodyDynamics`.

An implementation of tau, dtau, ddtau independent of the compiled one
(:mod:`vsc.dynamics._series`: joint-frame recursion there, world-frame algebra over all
bodies at once here), kept so that the tests can hold the fast path to it (1e-12) and
both to Pinocchio. Plain float64 arrays; model data is read from Pinocchio once, by
:func:`vsc.dynamics._constants.extract_constants` (which the compiled path uses too);
:func:`kernel` does its own forward kinematics and never calls Pinocchio.

Method: world-frame spatial algebra over all bodies at once, with every
function of time carried as a truncated Taylor series ``x(t) = sum_k x_k t^k``,
``x_k = x^(k)(0) / k!``. Spatial vectors are Pinocchio's ``[linear; angular]``,
expressed in the world frame at the world origin. For body ``i`` with world
joint axis ``S_i``, world spatial inertia ``I_i`` (about the world origin) and
velocity ``v_i = sum_{j <= i} S_j qdot_j``:

- ``dS_i/dt = v_i x S_i`` (an axis fixed in the body moves with it),
- ``dI_i/dt = v_i x* I_i - I_i (v_i x)``,
- momentum ``h_i = I_i v_i``, body force ``f_i = dh_i/dt - I_i a_g``
  (``a_g`` is ``model.gravity`` as a spatial acceleration),
- ``tau_j = S_j . sum_{i >= j} f_i`` (+ ``armature_j * qddot_j``).

This is the Newton-Euler form of ``M(q) q'' + N(q, q') = tau``, eq. (1) of the
paper without the elastic term. Products become Cauchy products of the series
and the two ODEs become ``(k+1) x_{k+1} = sum_{a+b=k} ...``; carrying ``S`` and
``v`` to degree 3 gives ``f`` and ``tau`` to degree 2, i.e. the exact ``tau``,
``dtau/dt`` and ``d2tau/dt2`` that eqs. (10), (11), (26) and (29) need.
"""

from __future__ import annotations

import numpy as np

# KernelConstants, extract_constants and the joint table live in vsc.dynamics._constants
# (the compiled path reads the model through them too); re-exported here for the oracle.
from vsc.dynamics._constants import (  # noqa: F401
    SUPPORTED_JOINT_KINDS,
    KernelConstants,
    extract_constants,
)


def _levi_civita() -> np.ndarray:
    """The permutation tensor: ``(a x b)_i = eps[i, j, k] a_j b_k``."""
    eps = np.zeros((3, 3, 3))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[i, j, k] = 1.0
        eps[i, k, j] = -1.0
    return eps


_EPS = _levi_civita()
#: ``[x]x = _SKEW @ x`` contracted on the last index: ``[x]x_ij = -eps[i, j, k] x_k``.
_SKEW = -_EPS
#: Motion cross-product generator: ``(v x)_ij = _MOTION_CROSS[i, j, k] v_k`` for
#: ``v = [l; w]`` (Pinocchio order), i.e. ``v x = [[W, L], [0, W]]``.
_MOTION_CROSS = np.zeros((6, 6, 6))
_MOTION_CROSS[:3, :3, 3:] = _SKEW
_MOTION_CROSS[3:, 3:, 3:] = _SKEW
_MOTION_CROSS[:3, 3:, :3] = _SKEW
_MOTION_CROSS_FLAT = _MOTION_CROSS.reshape(36, 6)


_SKEW_FLAT_T = _SKEW.reshape(9, 3).T.copy()


def _skew(x: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[x]x`` of a stack of 3-vectors ``(m, 3) -> (m, 3, 3)``."""
    return (x @ _SKEW_FLAT_T).reshape(x.shape[0], 3, 3)


def _motion_cross(v: np.ndarray) -> np.ndarray:
    """Motion cross-product matrices ``v x`` for ``[linear; angular]`` vectors ``(m, 6)``.

    ``v x m = [w x m_lin + l x m_ang; w x m_ang]`` for ``v = [l; w]``, so the
    matrix is ``[[W, L], [0, W]]``; the force cross product is ``-(v x)^T``.
    """
    return (_MOTION_CROSS_FLAT @ v.T).T.reshape(v.shape[0], 6, 6)


def forward_kinematics(c: KernelConstants, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World placement of every joint frame.

    Args:
        c: The model constants.
        q: Joint positions ``(n,)`` in [rad] or [m].

    Returns:
        ``(R, p)``: rotations ``(n, 3, 3)`` and origins ``(n, 3)`` in [m] of the
        joint frames in the world (Pinocchio's ``data.oMi[1:]``).
    """
    n = q.shape[0]
    # Rodrigues' formula R = I + sin(q) K + (1 - cos(q)) K^2 (K = 0 for prismatic joints).
    local = np.zeros((n, 4, 4))
    local[:, :3, :3] = (np.eye(3) + np.sin(q)[:, None, None] * c.axis_skew
                        + (1.0 - np.cos(q))[:, None, None] * c.axis_skew2)
    local[:, :3, 3] = (1.0 - c.revolute)[:, None] * q[:, None] * c.axis
    local[:, 3, 3] = 1.0
    local = c.placement @ local
    world: list[np.ndarray] = []
    for j, local_i in zip(c.parent.tolist(), local):
        world.append(local_i if j < 0 else world[j] @ local_i)
    stacked = np.array(world).reshape(n, 4, 4)
    return stacked[:, :3, :3], stacked[:, :3, 3]


def kernel(c: KernelConstants, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
           d3q: np.ndarray, d4q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint torque and its first two time derivatives along a motion.

    The motion is any smooth ``q(t)`` whose derivatives at ``t = 0`` are the
    arguments; ``tau(t) = M(q) q'' + N(q, q')`` (eq. (1) of the paper without
    the elastic term; rigid bodies, gravity and armature, no friction).

    Args:
        c: The model constants.
        q: Joint positions ``(n,)`` in [rad] or [m].
        dq: Velocities ``(n,)`` in [rad/s] or [m/s].
        ddq: Accelerations ``(n,)`` in [rad/s²].
        d3q: Jerks ``(n,)`` in [rad/s³].
        d4q: Snaps ``(n,)`` in [rad/s⁴].

    Returns:
        ``(tau, dtau, ddtau)``, each ``(n,)``: ``tau`` in [N m] (or [N]),
        ``dtau/dt`` in [N m/s], ``d2tau/dt2`` in [N m/s²]. Exact up to rounding:
        ``dtau = M q''' + dM q'' + dN`` and
        ``ddtau = M q'''' + 2 dM q''' + ddM q'' + ddN`` (eqs. (10)-(11)).
    """
    n = q.shape[0]
    R, p = forward_kinematics(c, q)
    A = c.ancestors

    # Series coefficients, index 0 = value at t = 0: axes S, inertias I, velocities v.
    S = np.empty((4, n, 6))
    I = np.empty((4, n, 6, 6))
    v = np.empty((4, n, 6))
    X = np.empty((3, n, 6, 6))

    # Degree 0: world joint axes and world spatial inertias about the world origin, by the
    # joint-to-world force transform Xf = [[R, 0], [[p]x R, R]]; the motion transform is
    # Xm = Xf^-T = [[R, [p]x R], [0, R]], and inertias map as Xf I Xf^T.
    Xf = np.zeros((n, 6, 6))
    Xf[:, :3, :3] = R
    Xf[:, 3:, 3:] = R
    Xf[:, 3:, :3] = _skew(p) @ R
    XfT = np.swapaxes(Xf, 1, 2)
    Xm = Xf.copy()
    Xm[:, :3, 3:] = Xf[:, 3:, :3]
    Xm[:, 3:, :3] = 0.0
    S[0] = (Xm @ c.motion_subspace)[:, :, 0]
    I[0] = Xf @ c.spatial_inertia @ XfT

    # Taylor coefficients of qdot(t): qdot_k = q^(k+1)(0) / k!.
    qd = np.stack((dq, ddq, 0.5 * d3q, d4q / 6.0))
    for k in range(4):
        # v_k = A (sum_i qdot_i S_{k-i}): each body sums the joint rates of its ancestry.
        v[k] = A @ (qd[:k + 1, :, None] * S[k::-1]).sum(axis=0)
        if k == 3:
            break
        X[k] = _motion_cross(v[k])
        # (k+1) S_{k+1} = sum_i v_i x S_{k-i};  (k+1) I_{k+1} = sum_i (v_i x* I - I v_i x)_{k-i}.
        S[k + 1] = (X[:k + 1] @ S[k::-1, :, :, None]).sum(axis=0)[:, :, 0] / (k + 1)
        Y = (np.swapaxes(X[:k + 1], 2, 3) @ I[k::-1]).sum(axis=0)
        I[k + 1] = (Y + np.swapaxes(Y, 1, 2)) / (-(k + 1))
    # Momentum h = I v, body force f = dh/dt - I a_g, subtree force F_j = sum_{i >= j} f_i.
    h = np.stack([(I[:k + 1] @ v[k::-1, :, :, None]).sum(axis=0)[:, :, 0]
                  for k in range(1, 4)])
    f = np.array([1.0, 2.0, 3.0])[:, None, None] * h - I[:3] @ c.gravity
    F = np.matmul(A.T, f)
    # tau_k = sum_i S_i . F_{k-i}.
    S0, S1, S2 = S[0], S[1], S[2]
    F0, F1, F2 = F
    arm = c.armature
    return ((S0 * F0).sum(axis=1) + arm * ddq,
            (S0 * F1 + S1 * F0).sum(axis=1) + arm * d3q,
            2.0 * (S0 * F2 + S1 * F1 + S2 * F0).sum(axis=1) + arm * d4q)
