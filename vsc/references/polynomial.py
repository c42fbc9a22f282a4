"""Rest-to-rest polynomials: a smooth point-to-point move of degree 2r + 1."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError
from vsc.references.base import Reference, as_int, as_time, broadcast_parameters, to_json

#: Largest continuity order r accepted (degree 2r + 1 = 41).
MAX_POLYNOMIAL_SMOOTHNESS = 20


def rest_to_rest_coefficients(r: int) -> np.ndarray:
    """Coefficients of the normalized rest-to-rest polynomial of degree 2r + 1.

    p(s) on s ∈ [0, 1] with p(0) = 0, p(1) = 1 and p^(k)(0) = p^(k)(1) = 0 for
    k = 1..r. Its derivative is p'(s) = s^r (1 − s)^r / B(r + 1, r + 1), so

        p(s) = (2r + 1)!/(r!)^2 Σ_{i=0}^{r} C(r, i) (−1)^i s^(r+i+1) / (r + i + 1).

    Args:
        r: The continuity order (>= 0); r = 4 gives the 9th-order polynomial.

    Returns:
        Array ``(2r + 2,)``: the coefficient of s^j at index j.
    """
    c = Fraction(math.factorial(2 * r + 1), math.factorial(r) ** 2)
    coef = [Fraction(0)] * (2 * r + 2)
    for i in range(r + 1):
        coef[r + i + 1] = c * math.comb(r, i) * (-1) ** i / (r + i + 1)
    return np.array([float(a) for a in coef])


class Polynomial(Reference):
    """Move from ``start`` at ``t0`` to ``end`` at ``t1``, at rest up to derivative r at both ends.

    The profile is ``start + (end − start) p((t − t0)/(t1 − t0))`` with the
    degree-(2r + 1) polynomial p of :func:`rest_to_rest_coefficients`, constant
    before ``t0`` and after ``t1``. Derivatives 1..r vanish at both ends, so the
    whole signal is C^r (r = 4, the 9th-order polynomial, gives the C^4 the paper
    asks of q_d); derivative r + 1 jumps at ``t0`` and ``t1``.

    Args:
        start: Value before ``t0``, scalar or ``(n,)``.
        end: Value after ``t1``, scalar or ``(n,)``.
        t0: Start time in [s].
        t1: End time in [s], > ``t0``.
        smoothness: The continuity order r (>= 0), degree 2r + 1.
        n: Number of components, if scalars are to be broadcast.

    Raises:
        ParameterError: If ``t1 <= t0`` or ``smoothness`` is out of range.
        ShapeError: If ``start`` and ``end`` do not share one length n.
        NonFiniteError: If an entry is NaN or infinite.
    """

    kind = "polynomial"

    def __init__(self, start: Any, end: Any, t0: float, t1: float, smoothness: int = 4,
                 n: int | None = None):
        r = as_int("smoothness", smoothness, 0)
        if r > MAX_POLYNOMIAL_SMOOTHNESS:
            raise ParameterError(
                "smoothness", r, f"an integer in [0, {MAX_POLYNOMIAL_SMOOTHNESS}]"
            )
        t0 = as_time("t0", t0)
        t1 = as_time("t1", t1)
        if not t1 > t0:
            raise ParameterError("t1", t1, f"> t0 = {t0} s")
        self._n, p = broadcast_parameters({"start": start, "end": end}, n)
        self._start = p["start"]
        self._end = p["end"]
        self._t0, self._t1, self._r = t0, t1, r
        self._duration = t1 - t0
        deg = 2 * r + 1
        a = rest_to_rest_coefficients(r)
        # D[k, j]: coefficient of s^j in p^(k)(s), for k = 0..deg.
        D = np.zeros((deg + 1, deg + 1))
        for k in range(deg + 1):
            for j in range(deg + 1 - k):
                D[k, j] = a[j + k] * math.perm(j + k, k)
        self._D = D
        self._powers = np.arange(deg + 1, dtype=float)
        # d^k/ds^k [1 − p(1 − s)] = −(−1)^k p^(k)(1 − s).
        self._mirror = -((-1.0) ** np.arange(deg + 1))
        self._time_scale = self._duration ** -np.arange(deg + 1, dtype=float)
        self._span = self._end - self._start

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """The continuity order r."""
        return self._r

    @property
    def degree(self) -> int:
        """The polynomial degree 2r + 1."""
        return 2 * self._r + 1

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        if t <= self._t0 or t >= self._t1:
            out = np.zeros((order + 1, self._n))
            out[0] = self._start if t <= self._t0 else self._end
            return out
        s = (t - self._t0) / self._duration
        if s <= 0.5:
            shape = self._D[: order + 1] @ s**self._powers
        else:
            # Symmetry p(s) = 1 − p(1 − s) keeps the vanishing end derivatives accurate.
            shape = self._D[: order + 1] @ (1.0 - s) ** self._powers
            shape *= self._mirror[: order + 1]
            shape[0] += 1.0
        shape *= self._time_scale[: order + 1]
        out = shape[:, None] * self._span
        out[0] += self._start
        return out

    def _parameters(self) -> dict[str, Any]:
        return {
            "start": to_json(self._start),
            "end": to_json(self._end),
            "t0": self._t0,
            "t1": self._t1,
            "smoothness": self._r,
        }
