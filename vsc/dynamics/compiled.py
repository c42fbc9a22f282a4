"""The compiled (numba) rigid-body kernel: tau, dtau, ddtau, M, N and q'' with no Python per call.

Issue 5's fast path. :func:`compiled_model` reads the constants of a Pinocchio model once
(parents, joint placements, joint axes, body inertias, gravity, armature) into a
:class:`CompiledModel`, a NamedTuple of plain arrays that numba functions take as their
first argument. The ``nb_*`` functions are ``@njit(cache=True)`` (fastmath off) and never
call Pinocchio:

- :func:`nb_time_derivatives` -- ``(tau, dtau, ddtau)`` of ``tau(t) = rnea(q(t), q'(t), q''(t))``
  (eqs. (1), (10), (11) of the paper; rigid bodies, gravity, armature, no friction), what
  :meth:`vsc.dynamics.RigidBodyDynamics.time_derivatives` returns;
- :func:`nb_mass_matrix` (``pin.crba``, full symmetric), :func:`nb_bias` (``rnea(q, q', 0)``),
  :func:`nb_mass_and_bias` (both in one pass), :func:`nb_gravity`,
  :func:`nb_forward_dynamics` (``pin.aba`` as a Cholesky solve of ``M q'' = tau - N``);
- :func:`nb_fl_rigid_terms` -- the whole rigid-body part of one feedback-linearization step
  (q'', q''' and the drift ``ddtau - M q''''`` of eqs. (26)-(29)), as
  :class:`vsc.control.linearization.Linearizer` computes it.

:class:`CompiledDynamics` wraps them with the methods of ``RigidBodyDynamics``.

Method: a recursive Newton-Euler algorithm in the joint frames (Featherstone's RNEA, in
Pinocchio's ``[linear; angular]`` spatial vectors) in which every function of time is a
truncated Taylor series ``x(t) = sum_k x_k t^k``, ``x_k = x^(k)(0)/k!``. With ``X_i(t)`` the
parent-to-body motion transform, ``S_i`` the (constant) joint axis and ``I_i`` the (constant)
body inertia, all in body coordinates:

- body velocity ``v_i = X_i v_parent + S_i q'_i``; since body coordinates move with the body,
  the spatial acceleration is the plain derivative of these coordinates, ``v_i'``;
- the base accelerates by ``-g`` (Pinocchio's gravity trick): ``g_i = X_i g_parent``,
  ``g_0 = -model.gravity``; its higher coefficients follow from ``g_i' = -v_i x g_i`` (the
  body coordinates of a vector fixed in the world);
- body force ``f_i = I_i (v_i' + g_i) + v_i x* I_i v_i``, subtree force
  ``F_i = f_i + sum_children X_c^T F_c``, torque ``tau_i = S_i . F_i`` (+ armature q''_i).

``X_i(t) = X_J(q_i(t)) X_T`` (fixed placement, then the joint): the joint part is a rotation
``cos q(t), sin q(t)`` (revolute) or a shift ``q(t) u`` (prismatic) whose series follow from
``q(t)``'s by the recurrences of ``cos' = -sin q'``, ``sin' = cos q'``. Products become
Cauchy products; carrying ``v`` to degree 3 and ``F`` to degree 2 gives ``tau_0 = tau``,
``tau_1 = dtau/dt``, ``2 tau_2 = d2tau/dt2`` exactly (up to rounding).

Numba caches the machine code where :mod:`vsc._numba_cache` says (a user cache
directory keyed on the content of vsc's sources). The first call
of each entry point compiles (tens of seconds on a small machine, all of them about a
minute; ``scripts/bench.py`` notes), later processes load the cache (~0.5 s).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc._validation import as_vector
from vsc.dynamics import _kernel
from vsc.dynamics.rigid_body import TimeDerivatives
from vsc.exceptions import ModelTypeError, NotPositiveDefiniteError

__all__ = [
    "CompiledDynamics",
    "CompiledModel",
    "compiled_dynamics_for",
    "compiled_model",
    "kernel",
    "nb_bias",
    "nb_fl_rigid_terms",
    "nb_forward_dynamics",
    "nb_gravity",
    "nb_mass_and_bias",
    "nb_mass_matrix",
    "nb_time_derivatives",
]


class CompiledModel(NamedTuple):
    """Model constants for the ``nb_*`` functions (n joints = n bodies, numba-passable).

    Body ``i`` here is Pinocchio joint ``i + 1``; parents precede children.
    """

    parent: np.ndarray
    """Parent body index ``(n,)`` int64, -1 for the fixed base."""
    revolute: np.ndarray
    """1 for revolute joints, 0 for prismatic ones ``(n,)`` int64."""
    axis: np.ndarray
    """Unit joint axis ``u`` in the joint frame ``(n, 3)``."""
    rotation: np.ndarray
    """Rotation of the joint placement (joint frame at q = 0 in the parent frame) ``(n, 3, 3)``."""
    translation: np.ndarray
    """Origin of the joint frame at q = 0 in the parent frame ``(n, 3)`` in [m]."""
    inertia: np.ndarray
    """Body spatial inertia in the joint frame about its origin ``(n, 6, 6)``
    [kg, kg m, kg m²] (Pinocchio's ``Inertia.matrix()``, ``[linear; angular]``)."""
    gravity: np.ndarray
    """``model.gravity`` as a spatial acceleration ``[linear; angular]`` ``(6,)`` in [m/s²]."""
    armature: np.ndarray
    """``model.armature`` ``(n,)`` in [kg m²] (prismatic: [kg])."""


def _extract(model: pin.Model) -> CompiledModel:
    """Read a fixed-base model's constants (the joints checked as the numpy kernel does)."""
    c = _kernel.extract_constants(model)  # validates the joint kinds and numbering
    n = int(model.nv)
    rotation = np.ascontiguousarray(c.placement[:, :3, :3])
    translation = np.ascontiguousarray(c.placement[:, :3, 3])
    return CompiledModel(
        parent=np.ascontiguousarray(c.parent, dtype=np.int64),
        revolute=np.ascontiguousarray(c.revolute.astype(np.int64)),
        axis=np.ascontiguousarray(c.axis, dtype=np.float64),
        rotation=rotation,
        translation=translation,
        inertia=np.ascontiguousarray(c.spatial_inertia, dtype=np.float64),
        gravity=np.ascontiguousarray(c.gravity, dtype=np.float64),
        armature=np.ascontiguousarray(c.armature, dtype=np.float64).reshape(n),
    )


#: Most recently used CompiledModel per model (keyed by ``id``; the entry keeps its model
#: alive, so an ``id`` cannot be reused while cached).
_CACHE: OrderedDict[int, tuple[pin.Model, CompiledModel]] = OrderedDict()
_CACHE_SIZE = 32


def compiled_model(model: pin.Model) -> CompiledModel:
    """The constants of a Pinocchio model for the ``nb_*`` functions, cached per model.

    ``model.gravity`` and ``model.armature`` are compared on every call and the cached
    constants refreshed if they changed; any other change to a model after its first use
    is not seen (build a new model).

    Args:
        model: A fixed-base model whose joints are all one-dof revolute or prismatic
            (``vsc.dynamics.SUPPORTED_JOINT_KINDS``).

    Returns:
        The :class:`CompiledModel` (the same object while the model is unchanged).

    Raises:
        ModelTypeError: If ``model`` is not a ``pin.Model``.
        UnsupportedJointError: If a joint is of another kind (free flyer, spherical, ...).
    """
    if not isinstance(model, pin.Model):
        raise ModelTypeError(model)
    key = id(model)
    entry = _CACHE.get(key)
    if entry is not None and entry[0] is model:
        _CACHE.move_to_end(key)
        cm = entry[1]
        gravity = model.gravity.vector
        armature = model.armature
        if (gravity != cm.gravity).any() or (armature != cm.armature).any():
            cm = cm._replace(gravity=np.array(gravity, dtype=np.float64),
                             armature=np.array(armature, dtype=np.float64).reshape(model.nv))
            _CACHE[key] = (model, cm)
        return cm
    cm = _extract(model)
    _CACHE[key] = (model, cm)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return cm


# ---------------------------------------------------------------------------------------
# Compiled building blocks (3-vectors as scalars, no temporaries)
# ---------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _placement_inverse_motion(R, p, m, out):  # pragma: no cover - compiled
    """``out = placement^-1 . m`` for a motion ``m = [l; w]``: ``[R^T (l - p x w); R^T w]``."""
    lx = m[0] - (p[1] * m[5] - p[2] * m[4])
    ly = m[1] - (p[2] * m[3] - p[0] * m[5])
    lz = m[2] - (p[0] * m[4] - p[1] * m[3])
    for r in range(3):
        out[r] = R[0, r] * lx + R[1, r] * ly + R[2, r] * lz
        out[3 + r] = R[0, r] * m[3] + R[1, r] * m[4] + R[2, r] * m[5]


@njit(cache=True, inline="always")
def _placement_force(R, p, f, out):  # pragma: no cover - compiled
    """``out += placement . f`` for a force ``f = [l; a]``: ``[R l; R a + p x (R l)]``."""
    lx = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    ly = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    lz = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    out[0] += lx
    out[1] += ly
    out[2] += lz
    for r in range(3):
        out[3 + r] += R[r, 0] * f[3] + R[r, 1] * f[4] + R[r, 2] * f[5]
    out[3] += p[1] * lz - p[2] * ly
    out[4] += p[2] * lx - p[0] * lz
    out[5] += p[0] * ly - p[1] * lx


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


@njit(cache=True)
def _plain(cm):  # pragma: no cover - compiled
    """The fields of a :class:`CompiledModel` (or of a plain tuple of them) as a plain tuple.

    The kernels take this form, so they compile once whichever of the two callers pass.
    """
    return (cm[0], cm[1], cm[2], cm[3], cm[4], cm[5], cm[6], cm[7])


def _pack(cm: CompiledModel) -> tuple[np.ndarray, np.ndarray]:
    """The constants but gravity and armature in two flat arrays (float, int) for Python callers.

    Numba's dispatcher costs about as much per array argument as a small kernel, so the
    Python-facing entry points take these two instead of six arrays (see :func:`_unpack`).
    """
    floats = np.concatenate([cm.axis.ravel(), cm.rotation.ravel(), cm.translation.ravel(),
                             cm.inertia.ravel()])
    ints = np.concatenate([cm.parent, cm.revolute]).astype(np.int64)
    return floats, ints


@njit(cache=True)
def _unpack(floats, ints, gravity, armature):  # pragma: no cover - compiled
    """The plain constants tuple from :func:`_pack`'s arrays (views, no copies)."""
    n = ints.shape[0] // 2
    return (ints[:n], ints[n:], floats[0:3 * n].reshape((n, 3)),
            floats[3 * n:12 * n].reshape((n, 3, 3)), floats[12 * n:15 * n].reshape((n, 3)),
            floats[15 * n:51 * n].reshape((n, 6, 6)), gravity, armature)


@njit(cache=True)
def _rnea_series(kc, q, dq, ddq, d3q, d4q, degree, out):  # pragma: no cover - compiled
    """Taylor coefficients ``out[k] = tau^(k)(0)/k!``, ``k = 0..degree``, of rnea along q(t).

    Armature not included. ``degree`` is 0, 1 or 2; only the derivatives it needs are read
    (``d3q`` from degree 1 on, ``d4q`` at degree 2).
    """
    # one zeroed workspace, carved into views (allocations dominate small arms)
    work = np.zeros(q.shape[0] * (16 + 24 + 18 + 18) + 24 + 18 + 18 + 12 + 18)
    _rnea_series_work(kc, q, dq, ddq, d3q, d4q, degree, out, work)


@njit(cache=True)
def _rnea_series_work(kc, q, dq, ddq, d3q, d4q, degree, out, work):  # pragma: no cover
    """:func:`_rnea_series` in a caller's zeroed workspace (read by _rnea_series_resume)."""
    parent, revolute, axis, rotation, translation, inertia, gravity, armature = kc
    n = q.shape[0]
    nv = degree + 2  # velocity coefficients 0..degree+1
    nf = degree + 1  # force / acceleration coefficients 0..degree
    qs = work[0:4 * n].reshape((n, 4))  # q(t) coefficients 0..3
    qd = work[4 * n:8 * n].reshape((n, 4))  # q'(t) coefficients 0..3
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
    cs = work[8 * n:12 * n].reshape((n, 4))
    sn = work[12 * n:16 * n].reshape((n, 4))
    v = work[16 * n:40 * n].reshape((n, 4, 6))
    g = work[40 * n:58 * n].reshape((n, 3, 6))
    F = work[58 * n:76 * n].reshape((n, 3, 6))
    o = 76 * n
    Z = work[o:o + 24].reshape((4, 6))
    a = work[o + 24:o + 42].reshape((3, 6))
    h = work[o + 42:o + 60].reshape((3, 6))
    base_g = work[o + 60:o + 66]
    for r in range(6):
        base_g[r] = -gravity[r]
    zero = work[o + 66:o + 72]
    Y = work[o + 72:o + 90].reshape((3, 6))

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


@njit(cache=True, inline="always")
def _inertia_times(Ii, x0, x1, x2, x3, x4, x5):  # pragma: no cover - compiled
    """``I x`` for a spatial inertia ``[[m, -[c]x], [[c]x, I_o]]`` (c = m com), ``x = [l; w]``."""
    m = Ii[0, 0]
    cx, cy, cz = Ii[5, 1], Ii[3, 2], Ii[4, 0]
    return (m * x0 - (cy * x5 - cz * x4),
            m * x1 - (cz * x3 - cx * x5),
            m * x2 - (cx * x4 - cy * x3),
            (cy * x2 - cz * x1) + (Ii[3, 3] * x3 + Ii[3, 4] * x4 + Ii[3, 5] * x5),
            (cz * x0 - cx * x2) + (Ii[4, 3] * x3 + Ii[4, 4] * x4 + Ii[4, 5] * x5),
            (cx * x1 - cy * x0) + (Ii[5, 3] * x3 + Ii[5, 4] * x4 + Ii[5, 5] * x5))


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


@njit(cache=True)
def _rnea_series_resume(kc, d3q, out, work):  # pragma: no cover - compiled
    """Coefficient 2 of the rnea series, after a degree-1 :func:`_rnea_series_work` at q^(3) = 0.

    Sets q^(3) = ``d3q`` (q^(4) = 0) and recomputes only what depends on it: velocity
    coefficients 2 and 3, gravity coefficient 2, force coefficients 1 and 2 (order-0 forces
    and the coefficients 0, 1 of velocity and gravity are kept). Writes ``out[2]``: what a
    degree-2 pass with the same q^(3) gives, to rounding.
    """
    parent, revolute, axis, rotation, translation, inertia, gravity, armature = kc
    n = d3q.shape[0]
    qs = work[0:4 * n].reshape((n, 4))
    qd = work[4 * n:8 * n].reshape((n, 4))
    cs = work[8 * n:12 * n].reshape((n, 4))
    sn = work[12 * n:16 * n].reshape((n, 4))
    v = work[16 * n:40 * n].reshape((n, 4, 6))
    g = work[40 * n:58 * n].reshape((n, 3, 6))
    F = work[58 * n:76 * n].reshape((n, 3, 6))
    o = 76 * n
    Z = work[o:o + 24].reshape((4, 6))
    a = work[o + 24:o + 42].reshape((3, 6))
    h = work[o + 42:o + 60].reshape((3, 6))
    zero = work[o + 66:o + 72]
    Y = work[o + 72:o + 90].reshape((3, 6))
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
        cm: The model's :class:`CompiledModel`.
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
    _rnea_series(_plain(cm), q, dq, ddq, d3q, d4q, 2, out)
    tau = np.empty(n)
    dtau = np.empty(n)
    ddtau = np.empty(n)
    arm = cm[7]
    for i in range(n):
        tau[i] = out[0, i] + arm[i] * ddq[i]
        dtau[i] = out[1, i] + arm[i] * d3q[i]
        ddtau[i] = 2.0 * out[2, i] + arm[i] * d4q[i]
    return tau, dtau, ddtau


@njit(cache=True)
def _local_transforms(kc, q, E, r):  # pragma: no cover - compiled
    """Body-to-parent rotation ``E[i]`` and origin ``r[i]`` (parent coordinates) at ``q``."""
    parent, revolute, axis, rotation, translation, inertia, gravity, armature = kc
    n = q.shape[0]
    for i in range(n):
        R = rotation[i]
        u = axis[i]
        if revolute[i] != 0:
            c = np.cos(q[i])
            s = np.sin(q[i])
            t = 1.0 - c
            ux, uy, uz = u[0], u[1], u[2]
            j00, j11, j22 = c + t * ux * ux, c + t * uy * uy, c + t * uz * uz
            j01, j10 = t * ux * uy - s * uz, t * uy * ux + s * uz
            j02, j20 = t * ux * uz + s * uy, t * uz * ux - s * uy
            j12, j21 = t * uy * uz - s * ux, t * uz * uy + s * ux
            for a in range(3):
                r0, r1, r2 = R[a, 0], R[a, 1], R[a, 2]
                E[i, a, 0] = r0 * j00 + r1 * j10 + r2 * j20
                E[i, a, 1] = r0 * j01 + r1 * j11 + r2 * j21
                E[i, a, 2] = r0 * j02 + r1 * j12 + r2 * j22
                r[i, a] = translation[i, a]
        else:
            for a in range(3):
                for b in range(3):
                    E[i, a, b] = R[a, b]
                r[i, a] = translation[i, a] + q[i] * (
                    R[a, 0] * u[0] + R[a, 1] * u[1] + R[a, 2] * u[2])


@njit(cache=True, inline="always")
def _motion_to_body(E, r, m, out):  # pragma: no cover - compiled
    """``out = [E^T (l - r x w); E^T w]`` (a parent-frame motion in body coordinates)."""
    lx = m[0] - (r[1] * m[5] - r[2] * m[4])
    ly = m[1] - (r[2] * m[3] - r[0] * m[5])
    lz = m[2] - (r[0] * m[4] - r[1] * m[3])
    for a in range(3):
        out[a] = E[0, a] * lx + E[1, a] * ly + E[2, a] * lz
        out[3 + a] = E[0, a] * m[3] + E[1, a] * m[4] + E[2, a] * m[5]


@njit(cache=True, inline="always")
def _force_to_parent(E, r, f, out):  # pragma: no cover - compiled
    """``out = [E l; E a + r x (E l)]`` (a body-frame force in parent coordinates)."""
    lx = E[0, 0] * f[0] + E[0, 1] * f[1] + E[0, 2] * f[2]
    ly = E[1, 0] * f[0] + E[1, 1] * f[1] + E[1, 2] * f[2]
    lz = E[2, 0] * f[0] + E[2, 1] * f[1] + E[2, 2] * f[2]
    out[0] = lx
    out[1] = ly
    out[2] = lz
    for a in range(3):
        out[3 + a] = E[a, 0] * f[3] + E[a, 1] * f[4] + E[a, 2] * f[5]
    out[3] += r[1] * lz - r[2] * ly
    out[4] += r[2] * lx - r[0] * lz
    out[5] += r[0] * ly - r[1] * lx


@njit(cache=True)
def _mass_and_bias(kc, q, dq, want_mass, want_bias, gravity_only, M, N):  # pragma: no cover
    """CRBA (``M``, with armature, full) and RNEA at ``q'' = 0`` (``N``) sharing the kinematics.

    ``gravity_only`` sets ``q' = 0`` in the bias (then ``N = g(q)``).
    """
    parent, revolute, axis, rotation, translation, inertia, gravity, armature = kc
    n = q.shape[0]
    # one zeroed workspace, carved into views (allocations dominate small arms)
    work = np.zeros(n * (12 + 18 + 36) + 6 * 6 + 72)
    E = work[0:9 * n].reshape((n, 3, 3))
    r = work[9 * n:12 * n].reshape((n, 3))
    v = work[12 * n:18 * n].reshape((n, 6))
    a = work[18 * n:24 * n].reshape((n, 6))
    F = work[24 * n:30 * n].reshape((n, 6))
    Ic = work[30 * n:43 * n].reshape((n, 13))  # composite (m, h, I_o), see below
    w0 = 66 * n
    base_g = work[w0:w0 + 6]
    zero = work[w0 + 6:w0 + 12]
    h = work[w0 + 12:w0 + 18]
    sx = work[w0 + 18:w0 + 24]
    tmp = work[w0 + 24:w0 + 30]
    f = work[w0 + 30:w0 + 36]
    T = work[w0 + 72:w0 + 108].reshape((6, 6))
    _local_transforms(kc, q, E, r)
    if want_bias:
        for k in range(6):
            base_g[k] = -gravity[k]
        for i in range(n):
            j = parent[i]
            u = axis[i]
            o = 3 if revolute[i] != 0 else 0
            w = 0.0 if gravity_only else dq[i]
            _motion_to_body(E[i], r[i], v[j] if j >= 0 else zero, v[i])
            _motion_to_body(E[i], r[i], a[j] if j >= 0 else base_g, a[i])
            v[i, o] += u[0] * w
            v[i, o + 1] += u[1] * w
            v[i, o + 2] += u[2] * w
            # a_i += v_i x (S w)
            for k in range(6):
                sx[k] = 0.0
            sx[o] = u[0] * w
            sx[o + 1] = u[1] * w
            sx[o + 2] = u[2] * w
            lx, ly, lz = v[i, 0], v[i, 1], v[i, 2]
            wx, wy, wz = v[i, 3], v[i, 4], v[i, 5]
            a[i, 0] += wy * sx[2] - wz * sx[1] + ly * sx[5] - lz * sx[4]
            a[i, 1] += wz * sx[0] - wx * sx[2] + lz * sx[3] - lx * sx[5]
            a[i, 2] += wx * sx[1] - wy * sx[0] + lx * sx[4] - ly * sx[3]
            a[i, 3] += wy * sx[5] - wz * sx[4]
            a[i, 4] += wz * sx[3] - wx * sx[5]
            a[i, 5] += wx * sx[4] - wy * sx[3]
            # I x = [m l - c x w; c x l + I_o w] (c = m com), as in _rnea_series
            Ii = inertia[i]
            m = Ii[0, 0]
            cx, cy, cz = Ii[5, 1], Ii[3, 2], Ii[4, 0]
            ax, ay, az = a[i, 0], a[i, 1], a[i, 2]
            bx, by, bz = a[i, 3], a[i, 4], a[i, 5]
            F[i, 0] += m * ax - (cy * bz - cz * by)
            F[i, 1] += m * ay - (cz * bx - cx * bz)
            F[i, 2] += m * az - (cx * by - cy * bx)
            F[i, 3] += (cy * az - cz * ay) + (Ii[3, 3] * bx + Ii[3, 4] * by + Ii[3, 5] * bz)
            F[i, 4] += (cz * ax - cx * az) + (Ii[4, 3] * bx + Ii[4, 4] * by + Ii[4, 5] * bz)
            F[i, 5] += (cx * ay - cy * ax) + (Ii[5, 3] * bx + Ii[5, 4] * by + Ii[5, 5] * bz)
            h[0] = m * lx - (cy * wz - cz * wy)
            h[1] = m * ly - (cz * wx - cx * wz)
            h[2] = m * lz - (cx * wy - cy * wx)
            h[3] = (cy * lz - cz * ly) + (Ii[3, 3] * wx + Ii[3, 4] * wy + Ii[3, 5] * wz)
            h[4] = (cz * lx - cx * lz) + (Ii[4, 3] * wx + Ii[4, 4] * wy + Ii[4, 5] * wz)
            h[5] = (cx * ly - cy * lx) + (Ii[5, 3] * wx + Ii[5, 4] * wy + Ii[5, 5] * wz)
            F[i, 0] += wy * h[2] - wz * h[1]
            F[i, 1] += wz * h[0] - wx * h[2]
            F[i, 2] += wx * h[1] - wy * h[0]
            F[i, 3] += wy * h[5] - wz * h[4] + ly * h[2] - lz * h[1]
            F[i, 4] += wz * h[3] - wx * h[5] + lz * h[0] - lx * h[2]
            F[i, 5] += wx * h[4] - wy * h[3] + lx * h[1] - ly * h[0]
        for i in range(n - 1, -1, -1):
            u = axis[i]
            o = 3 if revolute[i] != 0 else 0
            N[i] = u[0] * F[i, o] + u[1] * F[i, o + 1] + u[2] * F[i, o + 2]
            j = parent[i]
            if j >= 0:
                _force_to_parent(E[i], r[i], F[i], tmp)
                for k in range(6):
                    F[j, k] += tmp[k]
    if want_mass:
        # Composite inertias as (m, h = m c, I_o about the body origin): the 6x6 matrix is
        # [[m 1, -[h]x], [[h]x, I_o]]. Carried to the parent frame (p = r + E rho):
        # h' = E h + m r, I_o' = E I_o E^T + m (|r|^2 1 - r r^T) + 2 (r.Eh) 1 - r (Eh)^T - (Eh) r^T.
        for i in range(n):
            Ii = inertia[i]
            Ic[i, 0] = Ii[0, 0]
            Ic[i, 1] = Ii[5, 1]
            Ic[i, 2] = Ii[3, 2]
            Ic[i, 3] = Ii[4, 0]
            for a in range(3):
                for b in range(3):
                    Ic[i, 4 + 3 * a + b] = Ii[3 + a, 3 + b]
        for i in range(n - 1, -1, -1):
            j = parent[i]
            if j < 0:
                continue
            Ei = E[i]
            rx, ry, rz = r[i, 0], r[i, 1], r[i, 2]
            m = Ic[i, 0]
            hx = Ei[0, 0] * Ic[i, 1] + Ei[0, 1] * Ic[i, 2] + Ei[0, 2] * Ic[i, 3]
            hy = Ei[1, 0] * Ic[i, 1] + Ei[1, 1] * Ic[i, 2] + Ei[1, 2] * Ic[i, 3]
            hz = Ei[2, 0] * Ic[i, 1] + Ei[2, 1] * Ic[i, 2] + Ei[2, 2] * Ic[i, 3]
            for a in range(3):  # T = E I_o (rows a), then (T E^T)[a, b]
                for b in range(3):
                    T[a, b] = (Ei[a, 0] * Ic[i, 4 + b] + Ei[a, 1] * Ic[i, 7 + b]
                               + Ei[a, 2] * Ic[i, 10 + b])
            rr = rx * rx + ry * ry + rz * rz
            rh = rx * hx + ry * hy + rz * hz
            rv = (rx, ry, rz)
            hv = (hx, hy, hz)
            for a in range(3):
                for b in range(3):
                    s = T[a, 0] * Ei[b, 0] + T[a, 1] * Ei[b, 1] + T[a, 2] * Ei[b, 2]
                    s -= m * rv[a] * rv[b] + rv[a] * hv[b] + hv[a] * rv[b]
                    if a == b:
                        s += m * rr + 2.0 * rh
                    Ic[j, 4 + 3 * a + b] += s
            Ic[j, 0] += m
            Ic[j, 1] += hx + m * rx
            Ic[j, 2] += hy + m * ry
            Ic[j, 3] += hz + m * rz
        for i in range(n):
            u = axis[i]
            o = 3 if revolute[i] != 0 else 0
            # f = Ic S: revolute S = [0; u]: [-h x u; I_o u]; prismatic S = [u; 0]: [m u; h x u]
            hx, hy, hz = Ic[i, 1], Ic[i, 2], Ic[i, 3]
            cx = hy * u[2] - hz * u[1]
            cy = hz * u[0] - hx * u[2]
            cz = hx * u[1] - hy * u[0]
            if o == 3:
                f[0] = -cx
                f[1] = -cy
                f[2] = -cz
                for a in range(3):
                    f[3 + a] = (Ic[i, 4 + 3 * a] * u[0] + Ic[i, 5 + 3 * a] * u[1]
                                + Ic[i, 6 + 3 * a] * u[2])
            else:
                m = Ic[i, 0]
                f[0] = m * u[0]
                f[1] = m * u[1]
                f[2] = m * u[2]
                f[3] = cx
                f[4] = cy
                f[5] = cz
            M[i, i] = u[0] * f[o] + u[1] * f[o + 1] + u[2] * f[o + 2] + armature[i]
            k = i
            j = parent[k]
            while j >= 0:
                _force_to_parent(E[k], r[k], f, tmp)
                for a in range(6):
                    f[a] = tmp[a]
                uj = axis[j]
                oj = 3 if revolute[j] != 0 else 0
                m = uj[0] * f[oj] + uj[1] * f[oj + 1] + uj[2] * f[oj + 2]
                M[i, j] = m
                M[j, i] = m
                k = j
                j = parent[k]


@njit(cache=True)
def nb_mass_matrix(cm, q):  # pragma: no cover - compiled
    """Joint-space inertia matrix ``M(q)`` of eq. (1) (``pin.crba``, full symmetric).

    Args:
        cm: The model's :class:`CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

    Returns:
        ``M`` ``(n, n)`` in [kg m²], including ``armature`` on the diagonal.
    """
    n = q.shape[0]
    M = np.zeros((n, n))  # bodies in different branches do not couple
    N = np.empty(0)
    _mass_and_bias(_plain(cm), q, q, True, False, False, M, N)
    return M


@njit(cache=True)
def nb_bias(cm, q, dq):  # pragma: no cover - compiled
    """Centrifugal, Coriolis and gravity torques ``N(q, q') = rnea(q, q', 0)`` of eq. (1).

    Args:
        cm: The model's :class:`CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].

    Returns:
        ``N`` ``(n,)`` in [N m].
    """
    n = q.shape[0]
    N = np.empty(n)
    M = np.empty((0, 0))
    _mass_and_bias(_plain(cm), q, dq, False, True, False, M, N)
    return N


@njit(cache=True)
def nb_gravity(cm, q):  # pragma: no cover - compiled
    """Gravity torques ``g(q) = rnea(q, 0, 0)`` (``pin.computeGeneralizedGravity``).

    Args:
        cm: The model's :class:`CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

    Returns:
        ``g`` ``(n,)`` in [N m].
    """
    n = q.shape[0]
    N = np.empty(n)
    M = np.empty((0, 0))
    _mass_and_bias(_plain(cm), q, q, False, True, True, M, N)
    return N


@njit(cache=True)
def nb_mass_and_bias(cm, q, dq):  # pragma: no cover - compiled
    """``M(q)`` and ``N(q, q')`` of eq. (1) in one pass over the kinematics.

    Args:
        cm: The model's :class:`CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].

    Returns:
        ``(M, N)``: ``(n, n)`` in [kg m²] (with armature) and ``(n,)`` in [N m].
    """
    n = q.shape[0]
    M = np.zeros((n, n))  # bodies in different branches do not couple
    N = np.empty(n)
    _mass_and_bias(_plain(cm), q, dq, True, True, False, M, N)
    return M, N


@njit(cache=True)
def _cholesky(M):  # pragma: no cover - compiled
    """Lower Cholesky factor ``L`` of ``M = L L^T``; ``L[0, 0] = nan`` if not positive definite."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            L[0, 0] = np.nan
            return L
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return L


@njit(cache=True)
def _cholesky_solve(L, b):  # pragma: no cover - compiled
    """``x = (L L^T)^-1 b``."""
    n = b.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def nb_forward_dynamics(cm, q, dq, tau):  # pragma: no cover - compiled
    """Joint accelerations ``q'' = M^-1 (tau - N)`` of eq. (1) (what ``pin.aba`` returns).

    Args:
        cm: The model's :class:`CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].
        tau: Joint torques ``(n,)`` in [N m].

    Returns:
        ``q''`` ``(n,)`` in [rad/s²]; all NaN if ``M`` is not positive definite.
    """
    M, N = nb_mass_and_bias(cm, q, dq)
    L = _cholesky(M)
    return _cholesky_solve(L, tau - N)


@njit(cache=True)
def nb_fl_rigid_terms(cm, q, dq, tau, link_damping, dphi):  # pragma: no cover - compiled
    """The rigid-body part of one feedback-linearization step (eqs. (18)-(19), (26)-(27)).

    With the link equation ``M q'' + N + D_l q' = tau`` (``tau = -phi`` for the elastic
    torque phi) and its derivative ``M q''' + dtau0 + D_l q'' + dphi = 0``:

    - ``ddq = M^-1 (tau - N)`` (``pin.aba(q, q', tau)``),
    - ``d3q = -M^-1 (dtau(q, q', q'', 0) + D_l q'' + dphi)``,
    - ``ddtau0 = ddtau(q, q', q'', q''', 0)``, the drift of eq. (26) without ``M q''''``,

    exactly as :meth:`vsc.control.linearization.Linearizer.terms` computes them.

    Args:
        cm: The model's :class:`CompiledModel`.
        q: Link positions ``(n,)`` in [rad].
        dq: Link velocities ``(n,)`` in [rad/s].
        tau: Torque on the links besides gravity and inertia ``(n,)`` in [N m]
            (the Linearizer passes ``-phi - D_l q'``).
        link_damping: ``D_l`` ``(n,)`` in [N m s/rad].
        dphi: Time derivative of the elastic torque ``(n,)`` in [N m/s].

    Returns:
        ``(M, ddq, d3q, ddtau0)``: ``(n, n)`` [kg m²] and ``(n,)`` in [rad/s²], [rad/s³],
        [N m/s²]; NaN if ``M`` is not positive definite.
    """
    n = q.shape[0]
    M, N = nb_mass_and_bias(cm, q, dq)
    L = _cholesky(M)
    ddq = _cholesky_solve(L, tau - N)
    zero = np.zeros(n)
    out = np.empty((3, n))
    kc = _plain(cm)
    # degree 1 at q''' = 0 gives dtau(q, q', q'', 0); then only the q'''-dependent part of
    # degree 2 is recomputed (_rnea_series_resume), in the same workspace
    work = np.zeros(n * (16 + 24 + 18 + 18) + 24 + 18 + 18 + 12 + 18)
    _rnea_series_work(kc, q, dq, ddq, zero, zero, 1, out, work)
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = -(out[1, i] + link_damping[i] * ddq[i] + dphi[i])
    d3q = _cholesky_solve(L, rhs)
    _rnea_series_resume(kc, d3q, out, work)
    ddtau0 = 2.0 * out[2]  # armature adds armature * d4q = 0 here
    return M, ddq, d3q, ddtau0


@njit(cache=True)
def _finite(a, b, c, d, e):  # pragma: no cover - compiled
    """Whether five float vectors are all finite (one pass, no temporaries)."""
    for x in (a, b, c, d, e):
        for v in x:
            if not np.isfinite(v):
                return False
    return True


@njit(cache=True)
def _checked_time_derivatives(floats, ints, gravity, armature, q, dq, ddq, d3q,
                              d4q):  # pragma: no cover - compiled
    """Rows ``tau, dtau, ddtau`` in one ``(3, n)`` array; ``(0, 0)`` if an input is not finite.

    Constants as :func:`_pack` gives them; one array to box instead of three.
    """
    if not _finite(q, dq, ddq, d3q, d4q):
        return np.empty((0, 0))
    n = q.shape[0]
    out = np.empty((3, n))
    _rnea_series(_unpack(floats, ints, gravity, armature), q, dq, ddq, d3q, d4q, 2, out)
    for i in range(n):
        out[0, i] += armature[i] * ddq[i]
        out[1, i] += armature[i] * d3q[i]
        out[2, i] = 2.0 * out[2, i] + armature[i] * d4q[i]
    return out


@njit(cache=True)
def _checked_mass_and_bias(floats, ints, gravity, armature, q, dq, what):  # pragma: no cover
    """``M`` (what 0), ``N`` (1), ``g`` (2) as ``(n, n)``/``(1, n)``; ``(0, 0)`` if not finite."""
    n = q.shape[0]
    if not _finite(q, dq, q, q, q):
        return np.empty((0, 0))
    kc = _unpack(floats, ints, gravity, armature)
    if what == 0:
        M = np.zeros((n, n))
        _mass_and_bias(kc, q, dq, True, False, False, M, np.empty(0))
        return M
    N = np.empty((1, n))
    _mass_and_bias(kc, q, dq, False, True, what == 2, np.empty((0, 0)), N[0])
    return N


@njit(cache=True)
def _checked_forward_dynamics(floats, ints, gravity, armature, q, dq,
                              tau):  # pragma: no cover - compiled
    """``q''`` as ``(1, n)``, NaN if M is not positive definite; ``(0, 0)`` if not finite."""
    n = q.shape[0]
    if not _finite(q, dq, tau, q, q):
        return np.empty((0, 0))
    M = np.zeros((n, n))
    N = np.empty(n)
    _mass_and_bias(_unpack(floats, ints, gravity, armature), q, dq, True, True, False, M, N)
    out = np.empty((1, n))
    out[0] = _cholesky_solve(_cholesky(M), tau - N)
    return out


_F64 = np.dtype(np.float64)
_NEW_TUPLE = tuple.__new__
_STRIDES = (8,)


def _vector(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` itself if it is a C-contiguous float64 ``(n,)`` array, else ``as_vector``'s copy.

    Finiteness is checked by the compiled callers.
    """
    if (type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,)
            and value.strides == _STRIDES):
        return value
    return as_vector(name, value, n)


#: CompiledModel fields per KernelConstants object (the entry keeps it alive).
_FROM_CONSTANTS: OrderedDict[int, tuple[Any, tuple[np.ndarray, ...]]] = OrderedDict()


def kernel(c: _kernel.KernelConstants, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
           d3q: np.ndarray, d4q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`vsc.dynamics._kernel.kernel` on the compiled kernel (same signature and result).

    ``vsc.dynamics._kernel.kernel = kernel`` swaps it into every ``RigidBodyDynamics``
    (the swap point of DESIGN.md). The constants are converted once per object.

    Args:
        c: The numpy kernel's constants (``_kernel.extract_constants(model)``).
        q: Joint positions ``(n,)`` in [rad] or [m].
        dq: Velocities ``(n,)`` in [rad/s].
        ddq: Accelerations ``(n,)`` in [rad/s²].
        d3q: Jerks ``(n,)`` in [rad/s³].
        d4q: Snaps ``(n,)`` in [rad/s⁴].

    Returns:
        ``(tau, dtau, ddtau)``, each ``(n,)``, eqs. (1), (10), (11).
    """
    entry = _FROM_CONSTANTS.get(id(c))
    if entry is None or entry[0] is not c:
        cm = CompiledModel(
            parent=np.ascontiguousarray(c.parent, dtype=np.int64),
            revolute=np.ascontiguousarray(c.revolute.astype(np.int64)),
            axis=np.ascontiguousarray(c.axis, dtype=np.float64),
            rotation=np.ascontiguousarray(c.placement[:, :3, :3]),
            translation=np.ascontiguousarray(c.placement[:, :3, 3]),
            inertia=np.ascontiguousarray(c.spatial_inertia, dtype=np.float64),
            gravity=np.ascontiguousarray(c.gravity, dtype=np.float64),
            armature=np.ascontiguousarray(c.armature, dtype=np.float64),
        )
        entry = _FROM_CONSTANTS[id(c)] = (c, (*_pack(cm), cm.gravity, cm.armature))
        while len(_FROM_CONSTANTS) > _CACHE_SIZE:
            _FROM_CONSTANTS.popitem(last=False)
    out = _checked_time_derivatives(*entry[1], np.ascontiguousarray(q), np.ascontiguousarray(dq),
                                    np.ascontiguousarray(ddq), np.ascontiguousarray(d3q),
                                    np.ascontiguousarray(d4q))
    if out.shape[0] == 0:
        nan = np.full(q.shape[0], np.nan)
        return nan, nan.copy(), nan.copy()
    return out[0], out[1], out[2]


class CompiledDynamics:
    """Drop-in :class:`vsc.dynamics.RigidBodyDynamics` on the compiled kernel.

    Same methods, arguments, checks and return types; ``model.gravity`` and
    ``model.armature`` are re-read on every call. Plus :meth:`forward_dynamics`.

    Args:
        model: A fixed-base Pinocchio model of one-dof revolute/prismatic joints.

    Attributes:
        model: The Pinocchio model.
        constants: Its :class:`CompiledModel` at construction (gravity and armature are
            read from the model on every call).
        n: Number of joints.

    Raises:
        ModelTypeError: If ``model`` is not a ``pin.Model``.
        UnsupportedJointError: If a joint is not one-dof revolute or prismatic.
    """

    def __init__(self, model: pin.Model) -> None:
        self.constants = compiled_model(model)
        self.model = model
        self.n = int(model.nv)
        self._floats, self._ints = _pack(self.constants)
        self._shape = (self.n,)
        # A view of the model's own gravity (a fixed-size member: its address never
        # changes while self.model lives), so assignments to model.gravity show through.
        # model.armature is re-read per call: a resize could move its storage.
        self._gravity = model.gravity.vector

    def _call(self, function: Any, *args: Any) -> np.ndarray:
        """``function(packed constants, model.gravity, model.armature, *args)``."""
        return function(self._floats, self._ints, self._gravity, self.model.armature, *args)

    def _check(self, **arrays: np.ndarray) -> None:
        """Raise the reference path's error for the first non-finite argument."""
        for name, value in arrays.items():
            as_vector(name, value, self.n)

    def time_derivatives(self, q: Any, dq: Any, ddq: Any, d3q: Any,
                         d4q: Any) -> TimeDerivatives:
        """Torque ``tau = rnea(q, q', q'')`` along a motion and its first two time derivatives.

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].
            ddq: Accelerations ``(n,)`` in [rad/s²].
            d3q: Jerks ``(n,)`` in [rad/s³].
            d4q: Snaps ``(n,)`` in [rad/s⁴].

        Returns:
            ``TimeDerivatives(tau, dtau, ddtau)`` of eqs. (1), (10), (11), exact up to rounding.

        Raises:
            ShapeError: If an argument is not of shape ``(n,)`` (or a scalar).
            NonFiniteError: If an argument has NaN or infinite entries.
        """
        shape = self._shape
        nd = np.ndarray
        if not (type(q) is nd and type(dq) is nd and type(ddq) is nd and type(d3q) is nd
                and type(d4q) is nd and q.shape == shape and dq.shape == shape
                and ddq.shape == shape and d3q.shape == shape and d4q.shape == shape
                and q.dtype is _F64 and dq.dtype is _F64 and ddq.dtype is _F64
                and d3q.dtype is _F64 and d4q.dtype is _F64 and q.strides == _STRIDES
                and dq.strides == _STRIDES and ddq.strides == _STRIDES
                and d3q.strides == _STRIDES and d4q.strides == _STRIDES):
            n = self.n
            q, dq, ddq = _vector("q", q, n), _vector("dq", dq, n), _vector("ddq", ddq, n)
            d3q, d4q = _vector("d3q", d3q, n), _vector("d4q", d4q, n)
        # gravity (a view of the model's fixed-size storage) and armature as they are now
        out = _checked_time_derivatives(self._floats, self._ints, self._gravity,
                                        self.model.armature, q, dq, ddq, d3q, d4q)
        if out.shape[0] == 0:
            self._check(q=q, dq=dq, ddq=ddq, d3q=d3q, d4q=d4q)
        return _NEW_TUPLE(TimeDerivatives, out)

    def mass_matrix(self, q: Any) -> np.ndarray:
        """Joint-space inertia matrix ``M(q)`` of eq. (1), full and symmetric.

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

        Returns:
            ``M`` ``(n, n)`` in [kg m²] (including ``model.armature`` on the diagonal).

        Raises:
            ShapeError: If ``q`` is not of shape ``(n,)``.
            NonFiniteError: If ``q`` has NaN or infinite entries.
        """
        q = _vector("q", q, self.n)
        M = self._call(_checked_mass_and_bias, q, q, 0)
        if M.shape[0] == 0:
            self._check(q=q)
        return M

    def bias(self, q: Any, dq: Any) -> np.ndarray:
        """Centrifugal, Coriolis and gravity torques ``N(q, q') = rnea(q, q', 0)`` of eq. (1).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].

        Returns:
            ``N`` ``(n,)`` in [N m].

        Raises:
            ShapeError: If an argument is not of shape ``(n,)``.
            NonFiniteError: If an argument has NaN or infinite entries.
        """
        n = self.n
        q, dq = _vector("q", q, n), _vector("dq", dq, n)
        N = self._call(_checked_mass_and_bias, q, dq, 1)
        if N.shape[0] == 0:
            self._check(q=q, dq=dq)
        return N[0]

    def gravity(self, q: Any) -> np.ndarray:
        """Gravity torques ``g(q) = rnea(q, 0, 0)``, the static part of ``N`` in eq. (1).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

        Returns:
            ``g`` ``(n,)`` in [N m].

        Raises:
            ShapeError: If ``q`` is not of shape ``(n,)``.
            NonFiniteError: If ``q`` has NaN or infinite entries.
        """
        q = _vector("q", q, self.n)
        g = self._call(_checked_mass_and_bias, q, q, 2)
        if g.shape[0] == 0:
            self._check(q=q)
        return g[0]

    def forward_dynamics(self, q: Any, dq: Any, tau: Any) -> np.ndarray:
        """Joint accelerations ``q'' = M^-1 (tau - N)`` of eq. (1) (``pin.aba``).

        Args:
            q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
            dq: Velocities ``(n,)`` in [rad/s].
            tau: Joint torques ``(n,)`` in [N m].

        Returns:
            ``q''`` ``(n,)`` in [rad/s²].

        Raises:
            ShapeError: If an argument is not of shape ``(n,)``.
            NonFiniteError: If an argument has NaN or infinite entries.
            NotPositiveDefiniteError: If ``M(q)`` is not positive definite.
        """
        n = self.n
        q, dq, tau = _vector("q", q, n), _vector("dq", dq, n), _vector("tau", tau, n)
        out = self._call(_checked_forward_dynamics, q, dq, tau)
        if out.shape[0] == 0:
            self._check(q=q, dq=dq, tau=tau)
        if not np.isfinite(out).all():
            raise NotPositiveDefiniteError("mass matrix", q)
        return out[0]

    def __repr__(self) -> str:
        return f"CompiledDynamics({self.model.name!r}, n={self.n})"


#: Most recently used CompiledDynamics per model (keyed by ``id``, keeps its model alive).
_DYNAMICS: OrderedDict[int, CompiledDynamics] = OrderedDict()


def compiled_dynamics_for(arm_or_model: Any) -> CompiledDynamics:
    """The cached :class:`CompiledDynamics` of a model or of an arm (last 32 models).

    Args:
        arm_or_model: A ``pin.Model``, or an object whose ``.model`` is one.

    Returns:
        The same instance for the same model object.

    Raises:
        ModelTypeError: If neither ``arm_or_model`` nor its ``.model`` is a ``pin.Model``.
        UnsupportedJointError: If the model has an unsupported joint.
    """
    model = arm_or_model if isinstance(arm_or_model, pin.Model) else getattr(
        arm_or_model, "model", None)
    if not isinstance(model, pin.Model):
        raise ModelTypeError(arm_or_model)
    key = id(model)
    dynamics = _DYNAMICS.get(key)
    if dynamics is not None and dynamics.model is model:
        _DYNAMICS.move_to_end(key)
        return dynamics
    dynamics = _DYNAMICS[key] = CompiledDynamics(model)
    while len(_DYNAMICS) > _CACHE_SIZE:
        _DYNAMICS.popitem(last=False)
    return dynamics
