"""Series Newton-Euler: tau, dtau, ddtau of the rigid arm as Taylor coefficients (compiled).

A recursive Newton-Euler algorithm in the joint frames (Featherstone's RNEA, Pinocchio's
``[linear; angular]`` spatial vectors) in which every function of time is a truncated
Taylor series ``x(t) = sum_k x_k t^k``, ``x_k = x^(k)(0)/k!``. With ``X_i(t)`` the
parent-to-body motion transform, ``S_i`` the (constant) joint axis and ``I_i`` the
(constant) body inertia, all in body coordinates:

- body velocity ``v_i = X_i v_parent + S_i q'_i``; since body coordinates move with the
  body, the spatial acceleration is the plain derivative of these coordinates, ``v_i'``;
- the base accelerates by ``-g`` (Pinocchio's gravity trick): ``g_i = X_i g_parent``,
  ``g_0 = -model.gravity``; its higher coefficients follow from ``g_i' = -v_i x g_i`` (the
  body coordinates of a vector fixed in the world);
- body force ``f_i = I_i (v_i' + g_i) + v_i x* I_i v_i``, subtree force
  ``F_i = f_i + sum_children X_c^T F_c``, torque ``tau_i = S_i . F_i`` (+ armature q''_i).

``X_i(t) = X_J(q_i(t)) X_T`` (fixed placement, then the joint): the joint part is a
rotation ``cos q(t), sin q(t)`` (revolute) or a shift ``q(t) u`` (prismatic) whose series
follow from ``q(t)``'s by the recurrences of ``cos' = -sin q'``, ``sin' = cos q'``.
Products become Cauchy products; carrying ``v`` to degree 3 and ``F`` to degree 2 gives
``tau_0 = tau``, ``tau_1 = dtau/dt``, ``2 tau_2 = d2tau/dt2`` exactly (up to rounding).

Holds the joint-transform series, the pass in named stages (:func:`_motion_series`,
:func:`_parent_velocity`, :func:`_add_joint_rate`, :func:`_body_gravity`, :func:`_body_forces`,
:func:`_backward_series`), its entry points :func:`_rnea_series_work` and
:func:`_rnea_series_resume` (the workspace layout they share is
:func:`vsc.dynamics._layout.series_views`) and :func:`nb_time_derivatives`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vsc.dynamics._layout import plain, series_views, series_workspace
from vsc.dynamics._spatial import (
    _force_cross_add,
    _inertia_times,
    _motion_cross_add,
    _placement_force,
    _placement_inverse_motion,
)


# ------------------------------------------------------------------ joint-transform series
@njit(cache=True, inline="always")
def _trig_series(qs, nc, cs, sn):  # pragma: no cover - compiled
    """Taylor coefficients of ``cos q(t)``, ``sin q(t)`` (``nc`` of them) from those of ``q(t)``."""
    cs[0] = np.cos(qs[0])
    sn[0] = np.sin(qs[0])
    for k in range(1, nc):
        c = 0.0
        s = 0.0
        for j in range(1, k + 1):
            w = j * qs[j]
            c -= w * sn[k - j]
            s += w * cs[k - j]
        cs[k] = c / k
        sn[k] = s / k


@njit(cache=True, inline="always")
def _joint_inverse_motion_series(revolute, u, qs, cs, sn, Z, nc, out):  # pragma: no cover
    """``out_k`` = coefficients of ``X_J(q(t))^-1 . Z(t)`` (motion, parent joint frame to body).

    Revolute: ``R^T m = (u.m) u + cos q (m - (u.m) u) - sin q (u x m)`` on both halves.
    Prismatic: ``[l - q (u x w); w]``.
    """
    ux, uy, uz = u[0], u[1], u[2]
    for k in range(nc):
        for r in range(6):
            out[k, r] = 0.0
    if revolute:
        for b in range(nc):
            for h in range(2):
                o = 3 * h
                mx, my, mz = Z[b, o], Z[b, o + 1], Z[b, o + 2]
                d = ux * mx + uy * my + uz * mz
                px, py, pz = mx - d * ux, my - d * uy, mz - d * uz
                cx, cy, cz = uy * mz - uz * my, uz * mx - ux * mz, ux * my - uy * mx
                out[b, o] += d * ux
                out[b, o + 1] += d * uy
                out[b, o + 2] += d * uz
                for a in range(nc - b):
                    c = cs[a]
                    s = sn[a]
                    out[a + b, o] += c * px - s * cx
                    out[a + b, o + 1] += c * py - s * cy
                    out[a + b, o + 2] += c * pz - s * cz
    else:
        for b in range(nc):
            wx, wy, wz = Z[b, 3], Z[b, 4], Z[b, 5]
            cx, cy, cz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            for r in range(6):
                out[b, r] += Z[b, r]
            for a in range(nc - b):
                qa = qs[a]
                out[a + b, 0] -= qa * cx
                out[a + b, 1] -= qa * cy
                out[a + b, 2] -= qa * cz


@njit(cache=True, inline="always")
def _joint_inverse_motion_coefficient(revolute, u, qs, cs, sn, Z, k, out):  # pragma: no cover
    """Coefficient ``k`` alone of :func:`_joint_inverse_motion_series` (into ``out`` (6,))."""
    ux, uy, uz = u[0], u[1], u[2]
    if revolute:
        for r in range(6):
            out[r] = 0.0
        for h in range(2):
            o = 3 * h
            mx, my, mz = Z[k, o], Z[k, o + 1], Z[k, o + 2]
            d = ux * mx + uy * my + uz * mz
            out[o] += d * ux
            out[o + 1] += d * uy
            out[o + 2] += d * uz
            for b in range(k + 1):
                mx, my, mz = Z[b, o], Z[b, o + 1], Z[b, o + 2]
                d = ux * mx + uy * my + uz * mz
                px, py, pz = mx - d * ux, my - d * uy, mz - d * uz
                cx, cy, cz = uy * mz - uz * my, uz * mx - ux * mz, ux * my - uy * mx
                c = cs[k - b]
                s = sn[k - b]
                out[o] += c * px - s * cx
                out[o + 1] += c * py - s * cy
                out[o + 2] += c * pz - s * cz
    else:
        for r in range(6):
            out[r] = Z[k, r]
        for b in range(k + 1):
            wx, wy, wz = Z[b, 3], Z[b, 4], Z[b, 5]
            qa = qs[k - b]
            out[0] -= qa * (uy * wz - uz * wy)
            out[1] -= qa * (uz * wx - ux * wz)
            out[2] -= qa * (ux * wy - uy * wx)


@njit(cache=True, inline="always")
def _joint_force_series(revolute, u, qs, cs, sn, F, nc, out):  # pragma: no cover - compiled
    """``out_k`` = coefficients of ``X_J(q(t)) . F(t)`` (force, body to parent joint frame).

    Revolute: ``R f = (u.f) u + cos q (f - (u.f) u) + sin q (u x f)`` on both halves.
    Prismatic: ``[l; a + q (u x l)]``.
    """
    ux, uy, uz = u[0], u[1], u[2]
    for k in range(nc):
        for r in range(6):
            out[k, r] = 0.0
    if revolute:
        for b in range(nc):
            for h in range(2):
                o = 3 * h
                mx, my, mz = F[b, o], F[b, o + 1], F[b, o + 2]
                d = ux * mx + uy * my + uz * mz
                px, py, pz = mx - d * ux, my - d * uy, mz - d * uz
                cx, cy, cz = uy * mz - uz * my, uz * mx - ux * mz, ux * my - uy * mx
                out[b, o] += d * ux
                out[b, o + 1] += d * uy
                out[b, o + 2] += d * uz
                for a in range(nc - b):
                    c = cs[a]
                    s = sn[a]
                    out[a + b, o] += c * px + s * cx
                    out[a + b, o + 1] += c * py + s * cy
                    out[a + b, o + 2] += c * pz + s * cz
    else:
        for b in range(nc):
            lx, ly, lz = F[b, 0], F[b, 1], F[b, 2]
            cx, cy, cz = uy * lz - uz * ly, uz * lx - ux * lz, ux * ly - uy * lx
            for r in range(6):
                out[b, r] += F[b, r]
            for a in range(nc - b):
                qa = qs[a]
                out[a + b, 3] += qa * cx
                out[a + b, 4] += qa * cy
                out[a + b, 5] += qa * cz


# ------------------------------------------------------------------------- pass stages
@njit(cache=True, inline="always")
def _motion_series(q, dq, ddq, d3q, d4q, qs, qd):  # pragma: no cover - compiled
    """Taylor coefficients 0..3 of ``q(t)`` and ``q'(t)`` from the derivatives at the instant."""
    for i in range(q.shape[0]):
        qs[i, 0] = q[i]
        qs[i, 1] = dq[i]
        qs[i, 2] = 0.5 * ddq[i]
        qs[i, 3] = d3q[i] / 6.0
        qd[i, 0] = dq[i]
        qd[i, 1] = ddq[i]
        qd[i, 2] = 0.5 * d3q[i]
        qd[i, 3] = d4q[i] / 6.0


@njit(cache=True, inline="always")
def _parent_velocity(j, R, p, v, zero, nv, Z):  # pragma: no cover - compiled
    """``Z[k] = X_T^-1 v_j[k]``, ``k < nv``: the parent's velocity in the joint's fixed frame.

    ``j`` is the parent body (-1: the base, at rest) and ``(R, p)`` the joint placement.
    """
    for k in range(nv):
        _placement_inverse_motion(R, p, v[j, k] if j >= 0 else zero, Z[k])


@njit(cache=True, inline="always")
def _add_joint_rate(u, rev, qdi, vi, k0, nv):  # pragma: no cover - compiled
    """``vi[k] += S q'_k``, ``k = k0 .. nv - 1``; ``S = [0; u]`` revolute, ``[u; 0]`` prismatic."""
    o = 3 if rev else 0
    for k in range(k0, nv):
        vi[k, o] += u[0] * qdi[k]
        vi[k, o + 1] += u[1] * qdi[k]
        vi[k, o + 2] += u[2] * qdi[k]


@njit(cache=True, inline="always")
def _body_gravity(j, R, p, u, rev, qsi, csi, sni, vi, g, i, Z, base_g,
                  nf):  # pragma: no cover - compiled
    """Gravity coefficients ``0 .. nf - 1`` of body ``i`` (parent ``j``, placement ``(R, p)``).

    ``g_i(0) = X_J (X_T^-1 g_j(0))``; ``g_i`` holds the body coordinates of a constant
    world vector, so ``g_i' = -v_i x g_i``: ``(k+1) g_{k+1} = -sum_a v_a x g_{k-a}``
    (:func:`_gravity_coefficient`). Overwrites ``Z[0]``.
    """
    _placement_inverse_motion(R, p, g[j, 0] if j >= 0 else base_g, Z[0])
    gi = g[i]
    _joint_inverse_motion_series(rev, u, qsi, csi, sni, Z, 1, gi)
    for k in range(1, nf):
        _gravity_coefficient(vi, gi, k)


@njit(cache=True, inline="always")
def _gravity_coefficient(vi, gi, k):  # pragma: no cover - compiled
    """``gi[k] = -(1/k) sum_{b < k} vi[b] x gi[k-1-b]`` (coefficient ``k`` of ``g' = -v x g``)."""
    for r in range(6):
        gi[k, r] = 0.0
    scale = -1.0 / k
    for b in range(k):
        _motion_cross_add(vi, b, gi, k - 1 - b, scale, gi, k)


@njit(cache=True, inline="always")
def _body_forces(Ii, vi, gi, h, Fi, k0, nf):  # pragma: no cover - compiled
    """Body force coefficients ``k0 .. nf - 1``: ``f = I (v' + g) + v x* (I v)``, into ``Fi``.

    Momentum ``h_k = I v_k`` for ``k < nf`` (into ``h``), then per coefficient
    ``f_k = I ((k+1) v_{k+1} + g_k) + sum_b v_b x* h_{k-b}``. ``Fi[k]`` is overwritten.
    """
    for k in range(nf):
        hv = _inertia_times(Ii, vi[k, 0], vi[k, 1], vi[k, 2], vi[k, 3], vi[k, 4], vi[k, 5])
        for r in range(6):
            h[k, r] = hv[r]
    for k in range(k0, nf):
        c = k + 1.0
        fv = _inertia_times(Ii, c * vi[k + 1, 0] + gi[k, 0], c * vi[k + 1, 1] + gi[k, 1],
                            c * vi[k + 1, 2] + gi[k, 2], c * vi[k + 1, 3] + gi[k, 3],
                            c * vi[k + 1, 4] + gi[k, 4], c * vi[k + 1, 5] + gi[k, 5])
        for r in range(6):
            Fi[k, r] = fv[r]
        for b in range(k + 1):
            _force_cross_add(vi, b, h, k - b, Fi, k)


@njit(cache=True, inline="always")
def _backward_series(kc, qs, cs, sn, F, Y, k0, nf, out):  # pragma: no cover - compiled
    """Leaves to root: ``out[k, i] = S_i . F_i[k]`` and ``F_parent[k] += X_i^T F_i[k]``.

    For the coefficients ``k = k0 .. nf - 1`` (armature not included).
    """
    parent, revolute, axis, rotation, translation = kc[0], kc[1], kc[2], kc[3], kc[4]
    for i in range(F.shape[0] - 1, -1, -1):
        u = axis[i]
        rev = revolute[i] != 0
        o = 3 if rev else 0
        for k in range(k0, nf):
            out[k, i] = u[0] * F[i, k, o] + u[1] * F[i, k, o + 1] + u[2] * F[i, k, o + 2]
        j = parent[i]
        if j >= 0:
            _joint_force_series(rev, u, qs[i], cs[i], sn[i], F[i], nf, Y)
            for k in range(k0, nf):
                _placement_force(rotation[i], translation[i], Y[k], F[j, k])


# ------------------------------------------------------------------------- entry points
@njit(cache=True)
def _rnea_series(kc, q, dq, ddq, d3q, d4q, out):  # pragma: no cover - compiled
    """Taylor coefficients ``out[k] = tau^(k)(0)/k!``, ``k = 0, 1, 2``, of rnea along q(t).

    Armature not included.
    """
    _rnea_series_work(kc, q, dq, ddq, d3q, d4q, out, series_workspace(q.shape[0]))


@njit(cache=True, inline="always")
def _series_pass(kc, q, dq, ddq, d3q, d4q, out, work, nv, nf):  # pragma: no cover - compiled
    """The whole pass: velocity coefficients ``0 .. nv - 1``, the others ``0 .. nf - 1``."""
    parent, revolute, axis, rotation, translation = kc[0], kc[1], kc[2], kc[3], kc[4]
    inertia, gravity = kc[5], kc[6]
    n = q.shape[0]
    qs, qd, cs, sn, v, g, F, Z, h, base_g, zero, Y = series_views(work, n)
    _motion_series(q, dq, ddq, d3q, d4q, qs, qd)
    for r in range(6):
        base_g[r] = -gravity[r]
    for i in range(n):
        j, R, p, u, rev = parent[i], rotation[i], translation[i], axis[i], revolute[i] != 0
        qsi, csi, sni, vi = qs[i], cs[i], sn[i], v[i]
        if rev:
            _trig_series(qsi, nv, csi, sni)
        # velocity: v_i = X_J (X_T^-1 v_j) + S q'
        _parent_velocity(j, R, p, v, zero, nv, Z)
        _joint_inverse_motion_series(rev, u, qsi, csi, sni, Z, nv, vi)
        _add_joint_rate(u, rev, qd[i], vi, 0, nv)
        _body_gravity(j, R, p, u, rev, qsi, csi, sni, vi, g, i, Z, base_g, nf)
        _body_forces(inertia[i], vi, g[i], h, F[i], 0, nf)
    _backward_series(kc, qs, cs, sn, F, Y, 0, nf, out)


@njit(cache=True)
def _rnea_series_work(kc, q, dq, ddq, d3q, d4q, out, work):  # pragma: no cover - compiled
    """:func:`_rnea_series` in a caller's zeroed :func:`series_workspace`.

    Velocity coefficients 0..3; gravity, force and torque coefficients 0..2.
    """
    _series_pass(kc, q, dq, ddq, d3q, d4q, out, work, 4, 3)


@njit(cache=True)
def _rnea_series_first(kc, q, dq, ddq, out, work):  # pragma: no cover - compiled
    """Coefficients 0, 1 of the pass at ``q''' = 0``, in a zeroed :func:`series_workspace`.

    ``out[1] = dtau(q, q', q'', 0)``; :func:`_rnea_series_resume` then gives coefficient 2
    for any ``q'''`` from the same workspace. (One coefficient fewer than
    :func:`_rnea_series_work`, specialised by constants: the feedback-linearization step's
    first pass.)
    """
    zero = np.zeros(q.shape[0])
    _series_pass(kc, q, dq, ddq, zero, zero, out, work, 3, 2)


@njit(cache=True)
def _rnea_series_resume(kc, d3q, out, work):  # pragma: no cover - compiled
    """Coefficients 1, 2 of the rnea series, after :func:`_rnea_series_first`.

    Sets q''' = ``d3q`` (q'''' = 0) and recomputes only what depends on it: velocity
    coefficients 2 and 3, gravity coefficient 2, force coefficients 1 and 2 (order-0 forces
    and the coefficients 0, 1 of velocity and gravity are kept). Writes ``out[1]`` and
    ``out[2]``: what a pass with the same q''' gives, to rounding.
    """
    parent, revolute, axis, rotation, translation = kc[0], kc[1], kc[2], kc[3], kc[4]
    inertia = kc[5]
    n = d3q.shape[0]
    qs, qd, cs, sn, v, g, F, Z, h, base_g, zero, Y = series_views(work, n)
    for i in range(n):
        qs[i, 3] = d3q[i] / 6.0
        qd[i, 2] = 0.5 * d3q[i]
        qd[i, 3] = 0.0
        j, R, p, u, rev = parent[i], rotation[i], translation[i], axis[i], revolute[i] != 0
        qsi, csi, sni, vi = qs[i], cs[i], sn[i], v[i]
        if rev:
            _trig_series(qsi, 4, csi, sni)
        # velocity coefficients 2, 3 (0, 1 do not depend on q''')
        _parent_velocity(j, R, p, v, zero, 4, Z)
        for k in range(2, 4):
            _joint_inverse_motion_coefficient(rev, u, qsi, csi, sni, Z, k, vi[k])
        _add_joint_rate(u, rev, qd[i], vi, 2, 4)
        _gravity_coefficient(vi, g[i], 2)
        _body_forces(inertia[i], vi, g[i], h, F[i], 1, 3)
    _backward_series(kc, qs, cs, sn, F, Y, 1, 3, out)


@njit(cache=True)
def nb_time_derivatives(cm, q, dq, ddq, d3q, d4q):  # pragma: no cover - compiled
    """Torque ``tau = rnea(q, q', q'')`` along a motion and its first two time derivatives.

    Exactly what :meth:`vsc.dynamics.RigidBodyDynamics.time_derivatives` returns; no
    argument checks (the caller passes float64 ``(n,)`` arrays).

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].
        ddq: Accelerations ``(n,)`` in [rad/s²].
        d3q: Jerks ``(n,)`` in [rad/s³].
        d4q: Snaps ``(n,)`` in [rad/s⁴].

    Returns:
        ``(tau, dtau, ddtau)``, each ``(n,)``: ``tau = M q'' + N`` (eq. (1) without the
        elastic term) in [N m], ``dtau = M q''' + dM q'' + dN`` (eq. (10)) in [N m/s],
        ``ddtau = M q'''' + 2 dM q''' + ddM q'' + ddN`` (eq. (11)) in [N m/s²].
    """
    n = q.shape[0]
    out = np.empty((3, n))
    _rnea_series(plain(cm), q, dq, ddq, d3q, d4q, out)
    tau = np.empty(n)
    dtau = np.empty(n)
    ddtau = np.empty(n)
    arm = cm[7]
    for i in range(n):
        tau[i] = out[0, i] + arm[i] * ddq[i]
        dtau[i] = out[1, i] + arm[i] * d3q[i]
        ddtau[i] = 2.0 * out[2, i] + arm[i] * d4q[i]
    return tau, dtau, ddtau
