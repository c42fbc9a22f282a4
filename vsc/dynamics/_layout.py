"""The one owner of the compiled rigid-body kernels' array layouts.

- The model constants: the eight fields of :class:`vsc.dynamics.compiled.CompiledModel`
  (``parent, revolute, axis, rotation, translation, inertia, gravity, armature``) as the
  plain tuple every kernel takes (:func:`plain`), and, for Python callers, packed into two
  flat arrays (:func:`pack`, undone in compiled code by :func:`unpack`).
- The workspaces: each pass allocates one zeroed float64 array (allocations dominate the
  cost on small arms) and carves it into views. :func:`series_workspace` /
  :func:`series_views` serve the series Newton-Euler pass of :mod:`vsc.dynamics._series`
  (the feedback-linearization step's first pass and its resumption share one
  workspace, so both read the views from here); :func:`composite_workspace` /
  :func:`composite_views` serve the composite-inertia and bias passes of
  :mod:`vsc.dynamics._composite`.

Nothing else computes an offset into these arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def plain(cm):  # pragma: no cover - compiled
    """The fields of a ``CompiledModel`` (or of a plain tuple of them) as a plain tuple.

    The kernels take this form, so they compile once whichever of the two callers pass.
    """
    return (cm[0], cm[1], cm[2], cm[3], cm[4], cm[5], cm[6], cm[7])


def pack(cm: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The constants but gravity and armature in two flat arrays (float, int) for Python callers.

    Numba's dispatcher costs about as much per array argument as a small kernel, so the
    Python-facing entry points take these two instead of six arrays (see :func:`unpack`).

    Args:
        cm: A ``CompiledModel``.

    Returns:
        ``(floats, ints)``: axis, rotation, translation, inertia raveled, ``(51 n,)``
        float64; parent and revolute, ``(2 n,)`` int64.
    """
    floats = np.concatenate([cm.axis.ravel(), cm.rotation.ravel(), cm.translation.ravel(),
                             cm.inertia.ravel()])
    ints = np.concatenate([cm.parent, cm.revolute]).astype(np.int64)
    return floats, ints


@njit(cache=True)
def unpack(floats, ints, gravity, armature):  # pragma: no cover - compiled
    """The plain constants tuple from :func:`pack`'s arrays (views, no copies)."""
    n = ints.shape[0] // 2
    return (ints[:n], ints[n:], floats[0:3 * n].reshape((n, 3)),
            floats[3 * n:12 * n].reshape((n, 3, 3)), floats[12 * n:15 * n].reshape((n, 3)),
            floats[15 * n:51 * n].reshape((n, 6, 6)), gravity, armature)


# ------------------------------------------------------------------- series workspace
# per body: qs, qd, cs, sn (4 each), v (4 x 6), g (3 x 6), F (3 x 6); shared: Z (4 x 6),
# h (3 x 6), base_g (6), zero (6), Y (3 x 6), a (3 x 6)
_SERIES_PER_BODY = 4 * 4 + 24 + 18 + 18
_SERIES_SHARED = 24 + 18 + 6 + 6 + 18 + 18


@njit(cache=True)
def series_workspace(n):  # pragma: no cover - compiled
    """A zeroed workspace for :func:`series_views` of an ``n``-body arm."""
    return np.zeros(n * _SERIES_PER_BODY + _SERIES_SHARED)


@njit(cache=True, inline="always")
def series_views(work, n):  # pragma: no cover - compiled
    """The arrays of the series Newton-Euler pass, as views of ``work``.

    Returns:
        ``(qs, qd, cs, sn, v, g, F, Z, h, base_g, zero, Y, a)``: per body the Taylor
        coefficients ``(n, 4)`` of ``q``, ``q'``, ``cos q``, ``sin q``, of the body velocity
        ``v`` ``(n, 4, 6)``, of the gravity acceleration ``g`` and of the subtree force
        ``F`` ``(n, 3, 6)``; scratch ``Z`` ``(4, 6)``, momentum ``h`` ``(3, 6)``, the base's
        acceleration ``-gravity`` ``(6,)``, a zero motion ``(6,)``, ``Y`` ``(3, 6)`` and the
        body acceleration coefficients ``a`` ``(3, 6)``.
    """
    qs = work[0:4 * n].reshape((n, 4))
    qd = work[4 * n:8 * n].reshape((n, 4))
    cs = work[8 * n:12 * n].reshape((n, 4))
    sn = work[12 * n:16 * n].reshape((n, 4))
    v = work[16 * n:40 * n].reshape((n, 4, 6))
    g = work[40 * n:58 * n].reshape((n, 3, 6))
    F = work[58 * n:76 * n].reshape((n, 3, 6))
    o = 76 * n
    Z = work[o:o + 24].reshape((4, 6))
    h = work[o + 24:o + 42].reshape((3, 6))
    base_g = work[o + 42:o + 48]
    zero = work[o + 48:o + 54]
    Y = work[o + 54:o + 72].reshape((3, 6))
    a = work[o + 72:o + 90].reshape((3, 6))
    return qs, qd, cs, sn, v, g, F, Z, h, base_g, zero, Y, a


# ---------------------------------------------------------------- composite workspace
# per body: E (3 x 3), r (3), v, a, F (6 each), Ic (13); shared: base_g, zero, h, sx, tmp,
# f (6 each), T (3 x 3)
_COMPOSITE_PER_BODY = 9 + 3 + 6 + 6 + 6 + 13
_COMPOSITE_SHARED = 6 * 6 + 9


@njit(cache=True)
def composite_workspace(n):  # pragma: no cover - compiled
    """A zeroed workspace for :func:`composite_views` of an ``n``-body arm."""
    return np.zeros(n * _COMPOSITE_PER_BODY + _COMPOSITE_SHARED)


@njit(cache=True, inline="always")
def composite_views(work, n):  # pragma: no cover - compiled
    """The arrays of the composite-inertia and bias passes, as views of ``work``.

    Returns:
        ``(E, r, v, a, F, Ic, base_g, zero, h, sx, tmp, f, T)``: per body the rotation
        ``E`` ``(n, 3, 3)`` and origin ``r`` ``(n, 3)`` of the body frame in its parent's,
        velocity ``v``, acceleration ``a`` and force ``F`` ``(n, 6)``, composite inertia
        ``Ic`` ``(n, 13)`` as ``(m, h = m c, I_o)``; scratch 6-vectors (base acceleration
        ``-gravity``, zero, momentum ``(1, 6)``, ``S q'`` ``(1, 6)``, a transformed force,
        a mass-matrix column force) and ``T`` ``(3, 3)``.
    """
    E = work[0:9 * n].reshape((n, 3, 3))
    r = work[9 * n:12 * n].reshape((n, 3))
    v = work[12 * n:18 * n].reshape((n, 6))
    a = work[18 * n:24 * n].reshape((n, 6))
    F = work[24 * n:30 * n].reshape((n, 6))
    Ic = work[30 * n:43 * n].reshape((n, 13))
    o = 43 * n
    base_g = work[o:o + 6]
    zero = work[o + 6:o + 12]
    h = work[o + 12:o + 18].reshape((1, 6))
    sx = work[o + 18:o + 24].reshape((1, 6))
    tmp = work[o + 24:o + 30]
    f = work[o + 30:o + 36]
    T = work[o + 36:o + 45].reshape((3, 3))
    return E, r, v, a, F, Ic, base_g, zero, h, sx, tmp, f, T
