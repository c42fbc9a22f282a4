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

Holds the joint-transform series, the pass (:func:`_series_pass`, written out in one body
for speed, see the comment above it), its entry points :func:`_rnea_series_work`,
:func:`_rnea_series_first` and :func:`_rnea_series_resume` (the workspace layout they share
is :func:`vsc.dynamics._layout.series_views`) and :func:`nb_time_derivatives`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vsc.dynamics._layout import plain, series_views, series_workspace
from vsc.dynamics._spatial import (
    _inertia_times,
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


# ------------------------------------------------------------------------- entry points
@njit(cache=True)
def _rnea_series(kc, q, dq, ddq, d3q, d4q, out):  # pragma: no cover - compiled
    """Taylor coefficients ``out[k] = tau^(k)(0)/k!``, ``k = 0, 1, 2``, of rnea along q(t).

    Armature not included.
    """
    _rnea_series_work(kc, q, dq, ddq, d3q, d4q, out, series_workspace(q.shape[0]))


# _series_pass and _rnea_series_resume are the hot loops of the feedback-linearization step
# and of nb_time_derivatives; they stay written out in one body each (longer than the
# ~80-line guide), as at f42479c. Cut into inlined stages taking row views (v[i], g[i],
# F[i], ...), the same pass gave bitwise-identical results but ran 8-10 % slower (Panda:
# FL 13.0 -> 14.5-15.2 us), and as ordinary calls slower still. The laws are the ones
# documented in the module docstring and in vsc.dynamics._spatial.
@njit(cache=True, inline="always")
def _series_pass(kc, q, dq, ddq, d3q, d4q, degree, out, work):  # pragma: no cover - compiled
    """The pass to ``degree`` (1 or 2, a constant at each call site) in a zeroed workspace.

    Velocity coefficients ``0 .. degree + 1``, the others ``0 .. degree``; ``d3q`` is read
    from degree 1 on, ``d4q`` at degree 2.
    """
    parent, revolute, axis, rotation, translation, inertia, gravity, armature = kc
    n = q.shape[0]
    nv = degree + 2  # velocity coefficients 0..degree+1
    nf = degree + 1  # force / acceleration coefficients 0..degree
    qs, qd, cs, sn, v, g, F, Z, h, base_g, zero, Y, a = series_views(work, n)
    for i in range(n):
        qs[i, 0] = q[i]
        qs[i, 1] = dq[i]
        qs[i, 2] = 0.5 * ddq[i]
        qd[i, 0] = dq[i]
        qd[i, 1] = ddq[i]
        if degree >= 1:
            qs[i, 3] = d3q[i] / 6.0
            qd[i, 2] = 0.5 * d3q[i]
        if degree >= 2:
            qd[i, 3] = d4q[i] / 6.0
    for r in range(6):
        base_g[r] = -gravity[r]

    for i in range(n):
        j = parent[i]
        R = rotation[i]
        p = translation[i]
        u = axis[i]
        rev = revolute[i] != 0
        if rev:
            _trig_series(qs[i], nv, cs[i], sn[i])
        # velocity: v_i = X_J (X_T^-1 v_parent) + S q'
        for k in range(nv):
            _placement_inverse_motion(R, p, v[j, k] if j >= 0 else zero, Z[k])
        _joint_inverse_motion_series(rev, u, qs[i], cs[i], sn[i], Z, nv, v[i])
        o = 3 if rev else 0
        for k in range(nv):
            v[i, k, o] += u[0] * qd[i, k]
            v[i, k, o + 1] += u[1] * qd[i, k]
            v[i, k, o + 2] += u[2] * qd[i, k]
        # gravity: g_i(0) = X_J (X_T^-1 g_parent(0)); g_i holds the body coordinates of a
        # constant world vector, so g_i' = -v_i x g_i: (k+1) g_{k+1} = -sum_a v_a x g_{k-a}
        _placement_inverse_motion(R, p, g[j, 0] if j >= 0 else base_g, Z[0])
        _joint_inverse_motion_series(rev, u, qs[i], cs[i], sn[i], Z, 1, g[i])
        for k in range(nf - 1):
            scale = -1.0 / (k + 1)
            for b in range(k + 1):
                e = k - b
                lx, ly, lz = v[i, b, 0], v[i, b, 1], v[i, b, 2]
                wx, wy, wz = v[i, b, 3], v[i, b, 4], v[i, b, 5]
                ml0, ml1, ml2 = g[i, e, 0], g[i, e, 1], g[i, e, 2]
                mw0, mw1, mw2 = g[i, e, 3], g[i, e, 4], g[i, e, 5]
                g[i, k + 1, 0] += scale * (wy * ml2 - wz * ml1 + ly * mw2 - lz * mw1)
                g[i, k + 1, 1] += scale * (wz * ml0 - wx * ml2 + lz * mw0 - lx * mw2)
                g[i, k + 1, 2] += scale * (wx * ml1 - wy * ml0 + lx * mw1 - ly * mw0)
                g[i, k + 1, 3] += scale * (wy * mw2 - wz * mw1)
                g[i, k + 1, 4] += scale * (wz * mw0 - wx * mw2)
                g[i, k + 1, 5] += scale * (wx * mw1 - wy * mw0)
        # a = v' + g; h = I v; f = I a + v x* h
        for k in range(nf):
            for r in range(6):
                a[k, r] = (k + 1) * v[i, k + 1, r] + g[i, k, r]
        # I x = [m l - c x w; c x l + I_o w] (c = m com: the 6x6 is [[m, -[c]x], [[c]x, I_o]])
        Ii = inertia[i]
        m = Ii[0, 0]
        cx, cy, cz = Ii[5, 1], Ii[3, 2], Ii[4, 0]
        i00, i01, i02 = Ii[3, 3], Ii[3, 4], Ii[3, 5]
        i10, i11, i12 = Ii[4, 3], Ii[4, 4], Ii[4, 5]
        i20, i21, i22 = Ii[5, 3], Ii[5, 4], Ii[5, 5]
        for k in range(nf):
            lx, ly, lz = a[k, 0], a[k, 1], a[k, 2]
            wx, wy, wz = a[k, 3], a[k, 4], a[k, 5]
            F[i, k, 0] += m * lx - (cy * wz - cz * wy)
            F[i, k, 1] += m * ly - (cz * wx - cx * wz)
            F[i, k, 2] += m * lz - (cx * wy - cy * wx)
            F[i, k, 3] += (cy * lz - cz * ly) + (i00 * wx + i01 * wy + i02 * wz)
            F[i, k, 4] += (cz * lx - cx * lz) + (i10 * wx + i11 * wy + i12 * wz)
            F[i, k, 5] += (cx * ly - cy * lx) + (i20 * wx + i21 * wy + i22 * wz)
            lx, ly, lz = v[i, k, 0], v[i, k, 1], v[i, k, 2]
            wx, wy, wz = v[i, k, 3], v[i, k, 4], v[i, k, 5]
            h[k, 0] = m * lx - (cy * wz - cz * wy)
            h[k, 1] = m * ly - (cz * wx - cx * wz)
            h[k, 2] = m * lz - (cx * wy - cy * wx)
            h[k, 3] = (cy * lz - cz * ly) + (i00 * wx + i01 * wy + i02 * wz)
            h[k, 4] = (cz * lx - cx * lz) + (i10 * wx + i11 * wy + i12 * wz)
            h[k, 5] = (cx * ly - cy * lx) + (i20 * wx + i21 * wy + i22 * wz)
        for k in range(nf):
            for b in range(k + 1):
                e = k - b
                lx, ly, lz = v[i, b, 0], v[i, b, 1], v[i, b, 2]
                wx, wy, wz = v[i, b, 3], v[i, b, 4], v[i, b, 5]
                fx, fy, fz = h[e, 0], h[e, 1], h[e, 2]
                mx, my, mz = h[e, 3], h[e, 4], h[e, 5]
                F[i, k, 0] += wy * fz - wz * fy
                F[i, k, 1] += wz * fx - wx * fz
                F[i, k, 2] += wx * fy - wy * fx
                F[i, k, 3] += wy * mz - wz * my + ly * fz - lz * fy
                F[i, k, 4] += wz * mx - wx * mz + lz * fx - lx * fz
                F[i, k, 5] += wx * my - wy * mx + lx * fy - ly * fx

    for i in range(n - 1, -1, -1):
        u = axis[i]
        rev = revolute[i] != 0
        o = 3 if rev else 0
        for k in range(nf):
            out[k, i] = u[0] * F[i, k, o] + u[1] * F[i, k, o + 1] + u[2] * F[i, k, o + 2]
        j = parent[i]
        if j >= 0:
            _joint_force_series(rev, u, qs[i], cs[i], sn[i], F[i], nf, Y)
            for k in range(nf):
                _placement_force(rotation[i], translation[i], Y[k], F[j, k])

@njit(cache=True)
def _rnea_series_work(kc, q, dq, ddq, d3q, d4q, out, work):  # pragma: no cover - compiled
    """:func:`_rnea_series` in a caller's zeroed :func:`series_workspace`.

    Velocity coefficients 0..3; gravity, force and torque coefficients 0..2.
    """
    _series_pass(kc, q, dq, ddq, d3q, d4q, 2, out, work)


@njit(cache=True)
def _rnea_series_first(kc, q, dq, ddq, out, work):  # pragma: no cover - compiled
    """Coefficients 0, 1 of the pass at ``q''' = 0``, in a zeroed :func:`series_workspace`.

    ``out[1] = dtau(q, q', q'', 0)``; :func:`_rnea_series_resume` then gives coefficient 2
    for any ``q'''`` from the same workspace (the feedback-linearization step's first pass).
    """
    zero = np.zeros(q.shape[0])
    _series_pass(kc, q, dq, ddq, zero, zero, 1, out, work)


@njit(cache=True)
def _rnea_series_resume(kc, d3q, out, work):  # pragma: no cover - compiled
    """Coefficient 2 of the rnea series, after :func:`_rnea_series_first`.

    Sets q''' = ``d3q`` (q'''' = 0) and recomputes only what depends on it: velocity
    coefficients 2 and 3, gravity coefficient 2, force coefficients 1 and 2 (order-0 forces
    and the coefficients 0, 1 of velocity and gravity are kept). Writes ``out[2]``: what a
    pass with the same q''' gives, to rounding. (Long on purpose: see above.)
    """
    parent, revolute, axis, rotation, translation, inertia, gravity, armature = kc
    n = d3q.shape[0]
    qs, qd, cs, sn, v, g, F, Z, h, base_g, zero, Y, a = series_views(work, n)
    for i in range(n):
        qs[i, 3] = d3q[i] / 6.0
        qd[i, 2] = 0.5 * d3q[i]
        qd[i, 3] = 0.0
        j = parent[i]
        R = rotation[i]
        p = translation[i]
        u = axis[i]
        rev = revolute[i] != 0
        if rev:
            _trig_series(qs[i], 4, cs[i], sn[i])
        for k in range(4):
            _placement_inverse_motion(R, p, v[j, k] if j >= 0 else zero, Z[k])
        ob = 3 if rev else 0
        for k in range(2, 4):
            _joint_inverse_motion_coefficient(rev, u, qs[i], cs[i], sn[i], Z, k, v[i, k])
            v[i, k, ob] += u[0] * qd[i, k]
            v[i, k, ob + 1] += u[1] * qd[i, k]
            v[i, k, ob + 2] += u[2] * qd[i, k]
        # gravity coefficient 2: 2 g_2 = -(v_0 x g_1 + v_1 x g_0)
        for r in range(6):
            g[i, 2, r] = 0.0
        for b in range(2):
            e = 1 - b
            lx, ly, lz = v[i, b, 0], v[i, b, 1], v[i, b, 2]
            wx, wy, wz = v[i, b, 3], v[i, b, 4], v[i, b, 5]
            ml0, ml1, ml2 = g[i, e, 0], g[i, e, 1], g[i, e, 2]
            mw0, mw1, mw2 = g[i, e, 3], g[i, e, 4], g[i, e, 5]
            g[i, 2, 0] -= 0.5 * (wy * ml2 - wz * ml1 + ly * mw2 - lz * mw1)
            g[i, 2, 1] -= 0.5 * (wz * ml0 - wx * ml2 + lz * mw0 - lx * mw2)
            g[i, 2, 2] -= 0.5 * (wx * ml1 - wy * ml0 + lx * mw1 - ly * mw0)
            g[i, 2, 3] -= 0.5 * (wy * mw2 - wz * mw1)
            g[i, 2, 4] -= 0.5 * (wz * mw0 - wx * mw2)
            g[i, 2, 5] -= 0.5 * (wx * mw1 - wy * mw0)
        # local forces of orders 1, 2 (order 0 keeps its composite value)
        Ii = inertia[i]
        for k in range(3):
            hv = _inertia_times(Ii, v[i, k, 0], v[i, k, 1], v[i, k, 2], v[i, k, 3], v[i, k, 4],
                                v[i, k, 5])
            for r in range(6):
                h[k, r] = hv[r]
        for k in range(1, 3):
            for r in range(6):
                a[k, r] = (k + 1) * v[i, k + 1, r] + g[i, k, r]
            fv = _inertia_times(Ii, a[k, 0], a[k, 1], a[k, 2], a[k, 3], a[k, 4], a[k, 5])
            for r in range(6):
                F[i, k, r] = fv[r]
            for b in range(k + 1):
                e = k - b
                lx, ly, lz = v[i, b, 0], v[i, b, 1], v[i, b, 2]
                wx, wy, wz = v[i, b, 3], v[i, b, 4], v[i, b, 5]
                fx, fy, fz = h[e, 0], h[e, 1], h[e, 2]
                mx, my, mz = h[e, 3], h[e, 4], h[e, 5]
                F[i, k, 0] += wy * fz - wz * fy
                F[i, k, 1] += wz * fx - wx * fz
                F[i, k, 2] += wx * fy - wy * fx
                F[i, k, 3] += wy * mz - wz * my + ly * fz - lz * fy
                F[i, k, 4] += wz * mx - wx * mz + lz * fx - lx * fz
                F[i, k, 5] += wx * my - wy * mx + lx * fy - ly * fx

    for i in range(n - 1, -1, -1):
        u = axis[i]
        rev = revolute[i] != 0
        ob = 3 if rev else 0
        out[2, i] = u[0] * F[i, 2, ob] + u[1] * F[i, 2, ob + 1] + u[2] * F[i, 2, ob + 2]
        j = parent[i]
        if j >= 0:
            _joint_force_series(rev, u, qs[i], cs[i], sn[i], F[i], 3, Y)
            for k in range(1, 3):
                _placement_force(rotation[i], translation[i], Y[k], F[j, k])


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
