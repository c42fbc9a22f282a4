"""The compiled entry points behind :class:`vsc.dynamics.compiled.CompiledDynamics`.

Each takes the constants packed by :func:`vsc.dynamics._layout.pack` (two flat arrays, plus
gravity and armature as the model holds them now), checks that its inputs are finite in the
same pass and returns one array (one object to box): an empty ``(0, 0)`` array signals a
non-finite input, so the Python wrapper raises the reference path's error.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vsc.dynamics._composite import (
    _bias_pass,
    _forward_dynamics,
    _kinematics,
    _mass_matrix_into,
)
from vsc.dynamics._layout import unpack
from vsc.dynamics._series import _rnea_series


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
    """Rows ``tau, dtau, ddtau`` in one ``(3, n)`` array; ``(0, 0)`` if an input is not finite."""
    if not _finite(q, dq, ddq, d3q, d4q):
        return np.empty((0, 0))
    n = q.shape[0]
    out = np.empty((3, n))
    _rnea_series(unpack(floats, ints, gravity, armature), q, dq, ddq, d3q, d4q, out)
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
    kc = unpack(floats, ints, gravity, armature)
    views = _kinematics(kc, q)
    if what == 0:
        M = np.zeros((n, n))
        _mass_matrix_into(kc, views, M)
        return M
    N = np.empty((1, n))
    _bias_pass(kc, np.zeros(n) if what == 2 else dq, views, N[0])
    return N


@njit(cache=True)
def _checked_forward_dynamics(floats, ints, gravity, armature, q, dq,
                              tau):  # pragma: no cover - compiled
    """``q''`` as ``(1, n)``, NaN if M is not positive definite; ``(0, 0)`` if not finite."""
    n = q.shape[0]
    if not _finite(q, dq, tau, q, q):
        return np.empty((0, 0))
    out = np.empty((1, n))
    out[0] = _forward_dynamics(unpack(floats, ints, gravity, armature), q, dq, tau)
    return out
