"""The spring torque φ = f(s) g(δ) and its time derivatives along a run (chain rule).

Identification integrates φ over each sample interval with a Hermite rule that needs
φ̇, φ̈, φ⃛ at the interval's ends. With F = f(s(t)) and G = g(δ(t)), δ = q − θ, Leibniz
gives φ⁽ᵏ⁾ = Σ binom(k, j) F⁽ʲ⁾ G⁽ᵏ⁻ʲ⁾, and

    F′ = f′ ṡ,  F″ = f″ ṡ² + f′ s̈,  F‴ = f‴ ṡ³ + 3 f″ ṡ s̈ + f′ s⃛,

likewise for G with g (the stiffness model gives g to g‴ and f to f″; f‴ is a central
difference of the model's f″, which enters only the smallest term of the rule).
"""

from __future__ import annotations

from math import comb
from typing import Any

import numpy as np

__all__ = ["spring_torque_derivatives"]


def _per_sample(function: Any, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """``function`` of ``(N, n)`` arrays, vectorised if the model allows, else row by row."""
    try:
        out = function(*arrays)
        if all(np.shape(o) == arrays[0].shape for o in out):
            return tuple(np.asarray(o, dtype=float) for o in out)
    except Exception:  # noqa: BLE001 - a model written for one joint vector: loop
        pass
    rows = [function(*(a[k] for a in arrays)) for k in range(arrays[0].shape[0])]
    return tuple(np.array([row[i] for row in rows], dtype=float) for i in range(len(rows[0])))


def _chain(values: list[np.ndarray], x: list[np.ndarray]) -> list[np.ndarray]:
    """[h, ḣ, ḧ, h⃛] of h = u(x(t)) from u, u′, u″, u‴ and x, ẋ, ẍ, x⃛ (as far as given)."""
    order = len(x) - 1
    out = [values[0]]
    if order >= 1:
        out.append(values[1] * x[1])
    if order >= 2:
        out.append(values[2] * x[1] ** 2 + values[1] * x[2])
    if order >= 3:
        out.append(values[3] * x[1] ** 3 + 3.0 * values[2] * x[1] * x[2] + values[1] * x[3])
    return out


def spring_torque_derivatives(stiffness: Any, delta: list[np.ndarray],
                              s: list[np.ndarray]) -> list[np.ndarray]:
    """φ and its first derivatives in time, from those of δ and s.

    Args:
        stiffness: The joints' :class:`vsc.stiffness.StiffnessModel`.
        delta: ``[δ, δ̇, …]`` (up to the third derivative), arrays ``(N, n)`` [rad, rad/s, …].
        s: ``[s, ṡ, …]``, as many as ``delta``.

    Returns:
        ``[φ, φ̇, …]`` [N m, N m/s, …], as many as ``delta``.
    """
    order = len(delta) - 1
    f = list(_per_sample(stiffness.f, s[0]))
    if order >= 3:
        step = 1e-5 * np.maximum(1.0, np.abs(s[0]))
        upper = _per_sample(stiffness.f, s[0] + step)[2]
        lower = _per_sample(stiffness.f, s[0] - step)[2]
        f.append((upper - lower) / (2.0 * step))
    g = list(_per_sample(stiffness.g, delta[0]))
    big_f = _chain(f, s)
    big_g = _chain(g, delta)
    return [sum(comb(k, j) * big_f[j] * big_g[k - j] for j in range(k + 1))
            for k in range(order + 1)]
