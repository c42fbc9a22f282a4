"""Spatial algebra of the compiled rigid-body kernels: placements, cross products, inertias.

Small ``@njit(inline="always")`` building blocks on Pinocchio's ``[linear; angular]``
6-vectors, written out in scalars (no temporaries): a rigid placement ``(R, p)`` (a frame's
rotation and origin in its parent frame) acting on motions and forces, the two spatial
cross products and a spatial inertia times a motion. They are inlined into the series
Newton-Euler pass (:mod:`vsc.dynamics._series`) and the composite-inertia pass
(:mod:`vsc.dynamics._composite`), so each formula exists once.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def _placement_inverse_motion(R, p, m, out):  # pragma: no cover - compiled
    """``out = placement^-1 . m`` for a motion ``m = [l; w]``: ``[R^T (l - p x w); R^T w]``.

    A parent-frame motion in the coordinates of the child frame ``(R, p)``.
    """
    lx = m[0] - (p[1] * m[5] - p[2] * m[4])
    ly = m[1] - (p[2] * m[3] - p[0] * m[5])
    lz = m[2] - (p[0] * m[4] - p[1] * m[3])
    for r in range(3):
        out[r] = R[0, r] * lx + R[1, r] * ly + R[2, r] * lz
        out[3 + r] = R[0, r] * m[3] + R[1, r] * m[4] + R[2, r] * m[5]


@njit(cache=True, inline="always")
def _placement_force(R, p, f, out):  # pragma: no cover - compiled
    """``out += placement . f`` for a force ``f = [l; a]``: ``[R l; R a + p x (R l)]``.

    A child-frame force in the coordinates of the parent frame, added to ``out``.
    """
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
def _motion_cross_add(V, b, M, e, scale, out, k):  # pragma: no cover - compiled
    """``out[k] += scale (V[b] x M[e])`` for motions (rows of ``(., 6)`` arrays, no views).

    ``v x m = [w x m_l + l x m_w; w x m_w]`` for ``v = [l; w]``.
    """
    lx, ly, lz = V[b, 0], V[b, 1], V[b, 2]
    wx, wy, wz = V[b, 3], V[b, 4], V[b, 5]
    ml0, ml1, ml2 = M[e, 0], M[e, 1], M[e, 2]
    mw0, mw1, mw2 = M[e, 3], M[e, 4], M[e, 5]
    out[k, 0] += scale * (wy * ml2 - wz * ml1 + ly * mw2 - lz * mw1)
    out[k, 1] += scale * (wz * ml0 - wx * ml2 + lz * mw0 - lx * mw2)
    out[k, 2] += scale * (wx * ml1 - wy * ml0 + lx * mw1 - ly * mw0)
    out[k, 3] += scale * (wy * mw2 - wz * mw1)
    out[k, 4] += scale * (wz * mw0 - wx * mw2)
    out[k, 5] += scale * (wx * mw1 - wy * mw0)


@njit(cache=True, inline="always")
def _force_cross_add(V, b, H, e, out, k):  # pragma: no cover - compiled
    """``out[k] += V[b] x* H[e]`` for a motion and a force (rows of ``(., 6)`` arrays).

    ``v x* f = [w x fl; w x fa + l x fl]`` for ``v = [l; w]``, ``f = [fl; fa]``.
    """
    lx, ly, lz = V[b, 0], V[b, 1], V[b, 2]
    wx, wy, wz = V[b, 3], V[b, 4], V[b, 5]
    fx, fy, fz = H[e, 0], H[e, 1], H[e, 2]
    mx, my, mz = H[e, 3], H[e, 4], H[e, 5]
    out[k, 0] += wy * fz - wz * fy
    out[k, 1] += wz * fx - wx * fz
    out[k, 2] += wx * fy - wy * fx
    out[k, 3] += wy * mz - wz * my + ly * fz - lz * fy
    out[k, 4] += wz * mx - wx * mz + lz * fx - lx * fz
    out[k, 5] += wx * my - wy * mx + lx * fy - ly * fx


@njit(cache=True, inline="always")
def _inertia_times(Ii, x0, x1, x2, x3, x4, x5):  # pragma: no cover - compiled
    """``I x`` for a spatial inertia ``[[m, -[c]x], [[c]x, I_o]]`` (c = m com), ``x = [l; w]``.

    ``I x = [m l - c x w; c x l + I_o w]``; ``Ii`` is Pinocchio's ``Inertia.matrix()``.
    """
    m = Ii[0, 0]
    cx, cy, cz = Ii[5, 1], Ii[3, 2], Ii[4, 0]
    return (m * x0 - (cy * x5 - cz * x4),
            m * x1 - (cz * x3 - cx * x5),
            m * x2 - (cx * x4 - cy * x3),
            (cy * x2 - cz * x1) + (Ii[3, 3] * x3 + Ii[3, 4] * x4 + Ii[3, 5] * x5),
            (cz * x0 - cx * x2) + (Ii[4, 3] * x3 + Ii[4, 4] * x4 + Ii[4, 5] * x5),
            (cx * x1 - cy * x0) + (Ii[5, 3] * x3 + Ii[5, 4] * x4 + Ii[5, 5] * x5))
