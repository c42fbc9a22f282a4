"""The link equation's regressors in momentum form, from Pinocchio's spatial algebra.

With the inertial parameters π (10 per link, Pinocchio's order: m, m c, the rotational
inertia about the joint frame's origin) the rigid-body dynamics are linear in π,
``M(q) q̈ + C(q, q̇) q̇ + g(q) = Y(q, q̇, q̈) π`` (:func:`torque_regressor`, Pinocchio's
``computeJointTorqueRegressor``). Identification avoids q̈ with the momentum form of the
same law (Lagrange's equation):

    d/dt p − ∂T/∂q + ∂V/∂q = τ,   p = M(q) q̇ = Y_p π,   ∂T/∂q = C(q, q̇)ᵀ q̇ = Y_T π,
    ∂V/∂q = g(q) = Y_g π,

so that over a window [a, b] ``(Y_p(b) − Y_p(a) − ∫ (Y_T − Y_g) dt) π = ∫ τ dt`` needs
positions and velocities only. Per body i, with its spatial velocity v_i in its own
frame and ∂v_i/∂q, ∂v_i/∂q̇ = J_i from Pinocchio's kinematic derivatives, the body
momentum is ``h_i = I_i v_i = A(v_i) π_i`` (``bodyRegressor`` at zero velocity), and
``Y_p = Σ J_iᵀ A(v_i)``, ``Y_T = Σ (∂v_i/∂q)ᵀ A(v_i)`` exactly (no finite differences).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["inertial_parameters", "link_factor_columns", "momentum_regressors",
           "point_mass_parameters", "torque_regressor"]


def inertial_parameters(model: pin.Model) -> np.ndarray:
    """The model's inertial parameters π, ``(10n,)``, link by link in q order.

    Each block is Pinocchio's ``Inertia.toDynamicParameters()``: [m, m c_x, m c_y, m c_z,
    I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] in [kg], [kg m] and [kg m²] (about the joint
    frame's origin, in its axes).
    """
    return np.concatenate([np.asarray(model.inertias[j].toDynamicParameters(), dtype=float)
                           for j in range(1, model.njoints)])


def point_mass_parameters(mass: float, position: np.ndarray) -> np.ndarray:
    """The 10 inertial parameters of a point mass [kg] at ``position`` [m] (a body's frame)."""
    return np.asarray(pin.Inertia(float(mass), np.asarray(position, dtype=float),
                                  np.zeros((3, 3))).toDynamicParameters(), dtype=float)


def torque_regressor(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray) -> np.ndarray:
    """Y(q, q̇, q̈) ``(n, 10n)`` with ``Y π = M q̈ + C q̇ + g`` (= ``pin.rnea``) [N m]."""
    return np.array(pin.computeJointTorqueRegressor(model, data, q, v, a))


def momentum_regressors(model: pin.Model, data: pin.Data, q: np.ndarray,
                        v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The regressors of the momentum form at one state, each ``(n, 10n)``.

    Args:
        model: The arm's model (one-dof joints, nq == nv == n).
        data: Its data (overwritten).
        q: Link positions [rad], ``(n,)``.
        v: Link velocities [rad/s], ``(n,)``.

    Returns:
        ``(Y_p, Y_T, Y_g)``: ``Y_p π = M(q) q̇`` (generalized momentum [N m s]),
        ``Y_T π = ∂T/∂q = C(q, q̇)ᵀ q̇`` and ``Y_g π = g(q)`` [N m].
    """
    n = model.nv
    pin.computeForwardKinematicsDerivatives(model, data, q, v, np.zeros(n))
    y_p = np.zeros((n, 10 * (model.njoints - 1)))
    y_t = np.zeros_like(y_p)
    zero = pin.Motion.Zero()
    for j in range(1, model.njoints):
        dv_dq, dv_dv = pin.getJointVelocityDerivatives(model, data, j, pin.LOCAL)
        momentum = np.asarray(pin.bodyRegressor(zero, data.v[j]))  # h_j = I_j v_j
        y_p[:, 10 * (j - 1):10 * j] = np.asarray(dv_dv).T @ momentum
        y_t[:, 10 * (j - 1):10 * j] = np.asarray(dv_dq).T @ momentum
    y_g = torque_regressor(model, data, q, np.zeros(n), np.zeros(n))
    return y_p, y_t, y_g


def link_factor_columns(model: pin.Model, q: np.ndarray, dq: np.ndarray,
                        extra: list[tuple[int, np.ndarray]] | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Per-link columns of the momentum form along a trajectory, at the model's π.

    A link whose mass and whole inertia are scaled by λ_i (a ``[plant] link_mass``
    factor) contributes ``λ_i Y_i π_i``: one column per link.

    Args:
        model: The arm's (nominal) model.
        q: Link positions ``(N, n)`` [rad].
        dq: Link velocities ``(N, n)`` [rad/s].
        extra: Further columns ``(link index, 10 parameters)``, e.g. a payload's
            (:func:`point_mass_parameters`) on the last link, appended after the links'.

    Returns:
        ``(P, F)``, each ``(N, n, links + extras)``: ``P[k, :, i]`` is link i's part of the
        momentum M q̇ [N m s] and ``F[k, :, i]`` its part of ∂T/∂q − g(q) [N m] at sample k.
    """
    data = model.createData()
    blocks = [(j - 1, np.asarray(model.inertias[j].toDynamicParameters(), dtype=float))
              for j in range(1, model.njoints)] + list(extra or [])
    count, n = q.shape
    p_cols = np.empty((count, n, len(blocks)))
    f_cols = np.empty((count, n, len(blocks)))
    for k in range(count):
        y_p, y_t, y_g = momentum_regressors(model, data, q[k], dq[k])
        y_f = y_t - y_g
        for c, (i, pi) in enumerate(blocks):
            p_cols[k, :, c] = y_p[:, 10 * i:10 * i + 10] @ pi
            f_cols[k, :, c] = y_f[:, 10 * i:10 * i + 10] @ pi
    return p_cols, f_cols
