"""Integrals over the samples of a run: two-point Hermite rules on every interval.

Between two samples the state of a run under a zero-order hold is smooth (the input is
constant there), but its higher derivatives jump at the control instants, so a rule that
spans several intervals (Simpson's) is not accurate there. On each interval [0, h] the
two-point Hermite rule with the end values and m − 1 derivatives at both ends,

    ∫₀ʰ f dt ≈ Σ_{k<m} c_k h^{k+1} (f⁽ᵏ⁾(0⁺) + (−1)ᵏ f⁽ᵏ⁾(h⁻)),

is exact for polynomials of degree 2m − 1 and uses the one-sided derivatives of that
interval (m = 1 is the trapezoid rule, m = 2 its end-corrected form, m = 4 the rule
:func:`vsc.identification.identify` uses on a run's exact states).
"""

from __future__ import annotations

from math import factorial

import numpy as np

__all__ = ["cumulative", "hermite_coefficients", "hermite_increments"]


def hermite_coefficients(m: int) -> tuple[float, ...]:
    """The weights c_0 … c_{m−1} of the two-point Hermite rule of degree 2m − 1.

    c_k = m! (2m − k − 1)! / ((2m)! (k + 1)! (m − k − 1)!): 1/2; 1/2, 1/12;
    1/2, 1/10, 1/120; 1/2, 3/28, 1/84, 1/1680.
    """
    if isinstance(m, bool) or int(m) != m or m < 1:
        raise ValueError(f"m = {m!r}: must be an integer >= 1")
    m = int(m)
    return tuple(factorial(m) * factorial(2 * m - k - 1)
                 / (factorial(2 * m) * factorial(k + 1) * factorial(m - k - 1))
                 for k in range(m))


def hermite_increments(h: float, start: list[np.ndarray], end: list[np.ndarray]) -> np.ndarray:
    """∫ f over each interval by the Hermite rule.

    Args:
        h: The interval [s].
        start: ``[f, f′, …, f⁽ᵐ⁻¹⁾]`` at the start of each interval (right limits),
            arrays of one shape ``(N − 1, ...)``.
        end: The same at the end of each interval (left limits).

    Returns:
        The integrals over the N − 1 intervals, the shape of ``start[0]``.
    """
    weights = hermite_coefficients(len(start))
    out = np.zeros_like(np.asarray(start[0], dtype=float))
    for k, (c, a, b) in enumerate(zip(weights, start, end)):
        out = out + c * h ** (k + 1) * (a + (-1) ** k * b)
    return out


def cumulative(increments: np.ndarray) -> np.ndarray:
    """The running integral from the first sample, ``(N, ...)`` from ``(N − 1, ...)``."""
    increments = np.asarray(increments, dtype=float)
    return np.concatenate([np.zeros_like(increments[:1]), np.cumsum(increments, axis=0)])
