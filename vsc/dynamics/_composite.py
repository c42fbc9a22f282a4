"""Composite inertia, bias and forward dynamics of the rigid arm (compiled).

At one configuration (no series): the body-to-parent transforms (:func:`_local_transforms`),
the RNEA at ``q'' = 0`` for the bias ``N(q, q')`` (:func:`_bias_pass`), the composite
rigid-body inertias and the mass matrix from them (CRBA: :func:`_composite_inertias`,
:func:`_mass_columns`), a Cholesky factorization and solve for ``q'' = M^-1 (tau - N)``,
and the rigid-body part of one feedback-linearization step (:func:`nb_fl_rigid_terms`,
which also runs the series pass of :mod:`vsc.dynamics._series`). The public ``nb_*``
functions are re-exported by :mod:`vsc.dynamics.compiled`; all take the model's
``CompiledModel`` (or the plain tuple of its fields) first. The workspace layout is
:func:`vsc.dynamics._layout.composite_views`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vsc.dynamics._layout import composite_views, composite_workspace, plain, series_workspace
from vsc.dynamics._series import _rnea_series_first, _rnea_series_resume
from vsc.dynamics._spatial import (
    _force_cross_add,
    _inertia_times,
    _motion_cross_add,
    _placement_force,
    _placement_inverse_motion,
)


@njit(cache=True, inline="always")
def _local_transforms(kc, q, E, r):  # pragma: no cover - compiled
    """Body-to-parent rotation ``E[i]`` and origin ``r[i]`` (parent coordinates) at ``q``."""
    revolute, axis, rotation, translation = kc[1], kc[2], kc[3], kc[4]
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
def _bias_pass(kc, dq, views, N):  # pragma: no cover - compiled
    """RNEA at ``q'' = 0``: ``N = rnea(q, q', 0)`` (``q' = 0``: ``g(q)``), after the transforms.

    Forward: ``v_i = X_i v_parent + S w``, ``a_i = X_i a_parent + v_i x (S w)`` from
    ``a_base = -gravity``, ``F_i = I a_i + v_i x* (I v_i)``; backward: ``N_i = S_i . F_i``,
    ``F_parent += X_i^T F_i``.
    """
    parent, revolute, axis, inertia, gravity = kc[0], kc[1], kc[2], kc[5], kc[6]
    n = dq.shape[0]
    E, r, v, a, F, _, base_g, zero, h, sx, tmp = views[:11]
    for k in range(6):
        base_g[k] = -gravity[k]
    for i in range(n):
        j = parent[i]
        u = axis[i]
        o = 3 if revolute[i] != 0 else 0
        w = dq[i]
        _placement_inverse_motion(E[i], r[i], v[j] if j >= 0 else zero, v[i])
        _placement_inverse_motion(E[i], r[i], a[j] if j >= 0 else base_g, a[i])
        v[i, o] += u[0] * w
        v[i, o + 1] += u[1] * w
        v[i, o + 2] += u[2] * w
        for k in range(6):
            sx[0, k] = 0.0
        sx[0, o] = u[0] * w
        sx[0, o + 1] = u[1] * w
        sx[0, o + 2] = u[2] * w
        _motion_cross_add(v, i, sx, 0, 1.0, a, i)
        Ii = inertia[i]
        fv = _inertia_times(Ii, a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5])
        hv = _inertia_times(Ii, v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5])
        for k in range(6):
            F[i, k] = fv[k]
            h[0, k] = hv[k]
        _force_cross_add(v, i, h, 0, F, i)
    for i in range(n - 1, -1, -1):
        u = axis[i]
        o = 3 if revolute[i] != 0 else 0
        N[i] = u[0] * F[i, o] + u[1] * F[i, o + 1] + u[2] * F[i, o + 2]
        j = parent[i]
        if j >= 0:
            for k in range(6):
                tmp[k] = 0.0
            _placement_force(E[i], r[i], F[i], tmp)
            for k in range(6):
                F[j, k] += tmp[k]


@njit(cache=True, inline="always")
def _composite_inertias(kc, views):  # pragma: no cover - compiled
    """Composite inertias ``Ic`` of every subtree, in body coordinates, after the transforms.

    Stored as ``(m, h = m c, I_o about the body origin)``: the 6x6 matrix is
    ``[[m 1, -[h]x], [[h]x, I_o]]``. Carried to the parent frame (``p = r + E rho``):
    ``h' = E h + m r``,
    ``I_o' = E I_o E^T + m (|r|^2 1 - r r^T) + 2 (r.Eh) 1 - r (Eh)^T - (Eh) r^T``.
    """
    parent, inertia = kc[0], kc[5]
    E, r, Ic, T = views[0], views[1], views[5], views[12]
    n = E.shape[0]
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


@njit(cache=True, inline="always")
def _mass_columns(kc, views, M):  # pragma: no cover - compiled
    """``M`` (full, with armature) from the composite inertias: ``M[i, j] = S_j . X Ic_i S_i``.

    For each body ``i``, ``f = Ic_i S_i`` is carried up to the root; at each ancestor ``j``
    it gives ``M[i, j] = M[j, i]``. Entries of bodies in other branches are left as they are
    (the caller passes zeros).
    """
    parent, revolute, axis, armature = kc[0], kc[1], kc[2], kc[7]
    E, r, Ic, tmp, f = views[0], views[1], views[5], views[10], views[11]
    n = M.shape[0]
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
            for b in range(3):
                f[3 + b] = (Ic[i, 4 + 3 * b] * u[0] + Ic[i, 5 + 3 * b] * u[1]
                            + Ic[i, 6 + 3 * b] * u[2])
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
            for b in range(6):
                tmp[b] = 0.0
            _placement_force(E[k], r[k], f, tmp)
            for b in range(6):
                f[b] = tmp[b]
            uj = axis[j]
            oj = 3 if revolute[j] != 0 else 0
            m = uj[0] * f[oj] + uj[1] * f[oj + 1] + uj[2] * f[oj + 2]
            M[i, j] = m
            M[j, i] = m
            k = j
            j = parent[k]


@njit(cache=True, inline="always")
def _kinematics(kc, q):  # pragma: no cover - compiled
    """A fresh :func:`composite_views` tuple with the transforms ``E``, ``r`` set for ``q``."""
    n = q.shape[0]
    views = composite_views(composite_workspace(n), n)
    _local_transforms(kc, q, views[0], views[1])
    return views


@njit(cache=True, inline="always")
def _mass_matrix_into(kc, views, M):  # pragma: no cover - compiled
    """CRBA into a zeroed ``M`` (other branches do not couple), after the transforms."""
    _composite_inertias(kc, views)
    _mass_columns(kc, views, M)


@njit(cache=True)
def nb_mass_matrix(cm, q):  # pragma: no cover - compiled
    """Joint-space inertia matrix ``M(q)`` of eq. (1) (``pin.crba``, full symmetric).

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

    Returns:
        ``M`` ``(n, n)`` in [kg m²], including ``armature`` on the diagonal.
    """
    kc = plain(cm)
    n = q.shape[0]
    M = np.zeros((n, n))
    _mass_matrix_into(kc, _kinematics(kc, q), M)
    return M


@njit(cache=True)
def nb_bias(cm, q, dq):  # pragma: no cover - compiled
    """Centrifugal, Coriolis and gravity torques ``N(q, q') = rnea(q, q', 0)`` of eq. (1).

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].

    Returns:
        ``N`` ``(n,)`` in [N m].
    """
    kc = plain(cm)
    N = np.empty(q.shape[0])
    _bias_pass(kc, dq, _kinematics(kc, q), N)
    return N


@njit(cache=True)
def nb_gravity(cm, q):  # pragma: no cover - compiled
    """Gravity torques ``g(q) = rnea(q, 0, 0)`` (``pin.computeGeneralizedGravity``).

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).

    Returns:
        ``g`` ``(n,)`` in [N m].
    """
    kc = plain(cm)
    n = q.shape[0]
    N = np.empty(n)
    _bias_pass(kc, np.zeros(n), _kinematics(kc, q), N)
    return N


@njit(cache=True)
def _mass_and_bias(kc, q, dq):  # pragma: no cover - compiled
    """``(M, N)`` sharing one set of transforms (CRBA and RNEA at ``q'' = 0``)."""
    n = q.shape[0]
    views = _kinematics(kc, q)
    N = np.empty(n)
    _bias_pass(kc, dq, views, N)
    M = np.zeros((n, n))
    _mass_matrix_into(kc, views, M)
    return M, N


@njit(cache=True)
def nb_mass_and_bias(cm, q, dq):  # pragma: no cover - compiled
    """``M(q)`` and ``N(q, q')`` of eq. (1) in one pass over the kinematics.

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].

    Returns:
        ``(M, N)``: ``(n, n)`` in [kg m²] (with armature) and ``(n,)`` in [N m].
    """
    return _mass_and_bias(plain(cm), q, dq)


@njit(cache=True)
def _cholesky_into(M, L):  # pragma: no cover - compiled
    """The lower Cholesky factor of ``M = L L^T`` into the lower triangle of ``L``.

    The strict upper triangle of ``L`` is not written. Returns False (with
    ``L[0, 0] = nan``) if ``M`` is not positive definite.
    """
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            L[0, 0] = np.nan
            return False
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return True


@njit(cache=True)
def _cholesky(M):  # pragma: no cover - compiled
    """Lower Cholesky factor ``L`` of ``M = L L^T``; ``L[0, 0] = nan`` if not positive definite."""
    L = np.zeros(M.shape)
    _cholesky_into(M, L)
    return L


@njit(cache=True)
def _cholesky_solve_into(L, b, y, x):  # pragma: no cover - compiled
    """``x = (L L^T)^-1 b`` (``y``: scratch of the forward substitution; ``x`` may be ``b``)."""
    n = b.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(cache=True)
def _cholesky_solve(L, b):  # pragma: no cover - compiled
    """``x = (L L^T)^-1 b``."""
    n = b.shape[0]
    y = np.empty(n)
    x = np.empty(n)
    _cholesky_solve_into(L, b, y, x)
    return x


@njit(cache=True)
def _forward_dynamics(kc, q, dq, tau):  # pragma: no cover - compiled
    """``q'' = M^-1 (tau - N)`` by a Cholesky solve; all NaN if ``M`` is not positive definite."""
    M, N = _mass_and_bias(kc, q, dq)
    return _cholesky_solve(_cholesky(M), tau - N)


@njit(cache=True)
def nb_forward_dynamics(cm, q, dq, tau):  # pragma: no cover - compiled
    """Joint accelerations ``q'' = M^-1 (tau - N)`` of eq. (1) (what ``pin.aba`` returns).

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Joint positions ``(n,)`` in [rad] (prismatic: [m]).
        dq: Velocities ``(n,)`` in [rad/s].
        tau: Joint torques ``(n,)`` in [N m].

    Returns:
        ``q''`` ``(n,)`` in [rad/s²]; all NaN if ``M`` is not positive definite.
    """
    return _forward_dynamics(plain(cm), q, dq, tau)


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
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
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
    kc = plain(cm)
    M, N = _mass_and_bias(kc, q, dq)
    L = _cholesky(M)
    ddq = _cholesky_solve(L, tau - N)
    out = np.empty((3, n))
    # the pass at q''' = 0 gives dtau(q, q', q'', 0); then only the part of coefficient 2
    # that depends on q''' is recomputed (_rnea_series_resume), in the same workspace
    work = series_workspace(n)
    _rnea_series_first(kc, q, dq, ddq, out, work)
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = -(out[1, i] + link_damping[i] * ddq[i] + dphi[i])
    d3q = _cholesky_solve(L, rhs)
    _rnea_series_resume(kc, d3q, out, work)
    ddtau0 = 2.0 * out[2]  # armature adds armature * d4q = 0 here
    return M, ddq, d3q, ddtau0


@njit(cache=True)
def nb_fl_rigid_terms_mixed(cm, q, dq, tau, link_damping, dphi, order, ne, vr,
                            res):  # pragma: no cover - compiled
    """:func:`nb_fl_rigid_terms` on an arm with rigid joints (mixed relative degrees).

    Joints e (with a spring, ``order[:ne]``) and r (rigid, ``order[ne:]``). The rigid rows
    follow their law q̈_r = v_r, q⁽³⁾_r = v̇_r, q⁽⁴⁾_r = v̈_r (``vr``); the spring rows their
    link equation ``M q̈ + N + D q̇ = tau`` and its derivatives:

    - ``ddq_e = M_ee⁻¹ (tau_e − N_e − M_er v_r)``,
    - ``d3q_e = −M_ee⁻¹ (τ̇(q, q̇, q̈, 0)_e + M_er v̇_r + D_e q̈_e + dphi_e)``,
    - ``ddtau0_e = τ̈(q, q̇, q̈, q⁽³⁾, 0)_e + M_er v̈_r`` (the drift without M_ee q⁽⁴⁾_e),
    - ``tau_r = (M q̈ + N)_r + D_r q̇_r``, the torque that gives q̈_r = v_r.

    One series pass, as :func:`nb_fl_rigid_terms` (τ̇ and τ̈ are linear in q⁽³⁾, q⁽⁴⁾), and
    one Cholesky factor of the ne × ne block M_ee, solved twice; the index sets are the
    caller's (constant for an arm), so nothing here searches for them.

    Args:
        cm: The model's :class:`vsc.dynamics.compiled.CompiledModel`.
        q: Link positions ``(n,)`` [rad].
        dq: Link velocities ``(n,)`` [rad/s].
        tau: Torque on the spring joints' links besides gravity and inertia ``(n,)`` [N m]
            (−φ − D q̇; the rigid entries are not read).
        link_damping: D ``(n,)`` [N m s/rad].
        dphi: Time derivative of the elastic torque ``(n,)`` [N m/s] (e entries read).
        order: ``(n,)`` int: the spring joints' indices, then the rigid joints'.
        ne: The number of spring joints.
        vr: v_r, v̇_r, v̈_r ``(3, n)`` (r columns read).
        res: ``(4, n)``, written: rows ddq, d3q, ddtau0 (0 on the r entries) and tau_r
            (0 on the e entries).

    Returns:
        M ``(n, n)`` [kg m²] at q.
    """
    n = q.shape[0]
    kc = plain(cm)
    M, N = _mass_and_bias(kc, q, dq)
    # M_ee, its factor and the two vectors of the solves in one allocation
    buf = np.zeros(2 * ne * ne + 2 * ne)
    Mee = buf[0:ne * ne].reshape((ne, ne))
    L = buf[ne * ne:2 * ne * ne].reshape((ne, ne))
    rhs = buf[2 * ne * ne:2 * ne * ne + ne]
    y = buf[2 * ne * ne + ne:]
    for a in range(ne):
        for b in range(ne):
            Mee[a, b] = M[order[a], order[b]]
    if ne > 0:
        _cholesky_into(Mee, L)
    ddq = res[0]
    d3q = res[1]
    ddtau0 = res[2]
    tau_r = res[3]
    for c in range(ne, n):
        j = order[c]
        ddq[j] = vr[0, j]
        d3q[j] = vr[1, j]
        ddtau0[j] = 0.0
    for a in range(ne):
        i = order[a]
        acc = tau[i] - N[i]
        for c in range(ne, n):
            j = order[c]
            acc -= M[i, j] * vr[0, j]
        rhs[a] = acc
        tau_r[i] = 0.0
    _cholesky_solve_into(L, rhs, y, rhs)
    for a in range(ne):
        ddq[order[a]] = rhs[a]
    for c in range(ne, n):
        i = order[c]
        acc = N[i] + link_damping[i] * dq[i]
        for j in range(n):
            acc += M[i, j] * ddq[j]
        tau_r[i] = acc
    out = np.empty((3, n))
    work = series_workspace(n)
    _rnea_series_first(kc, q, dq, ddq, out, work)
    for a in range(ne):
        i = order[a]
        acc = out[1, i] + link_damping[i] * ddq[i] + dphi[i]
        for c in range(ne, n):
            j = order[c]
            acc += M[i, j] * vr[1, j]
        rhs[a] = -acc
    _cholesky_solve_into(L, rhs, y, rhs)
    for a in range(ne):
        d3q[order[a]] = rhs[a]
    _rnea_series_resume(kc, d3q, out, work)
    for a in range(ne):
        i = order[a]
        acc = 2.0 * out[2, i]
        for c in range(ne, n):
            j = order[c]
            acc += M[i, j] * vr[2, j]
        ddtau0[i] = acc
    return M
