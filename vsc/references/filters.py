"""State-variable filters: the paper's "proper filters" (Sec. V) in closed form.

A piecewise-constant input ``u(t)`` (an initial value and a list of steps) is
passed through the order-m low-pass with m repeated real poles at −ω,

    (d/dt + ω)^m y = ω^m u,   i.e.   y^(m) = ω^m u − Σ_{j<m} C(m, j) ω^(m−j) y^(j),

started at rest (``y = u(−∞)``, all derivatives zero). The filter states are
``y, ẏ, ..., y^(m−1)``, which are continuous, so the output is C^(m−1); the
m-th derivative follows from the filter equation and jumps at each step. The
paper needs q_d ∈ C^4 and k_d ∈ C^2 (Sec. III), so use m >= 5 for positions
and m >= 3 for the stiffness when a controller checks continuity of every
derivative it uses (see :func:`vsc.references.require_smoothness`).

The output is evaluated exactly, by superposition of step responses,

    y(t) = u_0 + Σ_{t_i <= t} Δ_i h(t − t_i),
    h(τ) = 1 − e^(−ωτ) Σ_{j<m} (ωτ)^j / j!      (the Erlang distribution function),
    h^(k)(τ) = ω^k e^(−x) Σ_{i<=min(k−1, m−1)} C(k−1, i) (−1)^(k−1−i) x^(m−1−i)/(m−1−i)!,

with x = ωτ. This equals integrating the filter ODE above (the tests check it
against ``scipy.integrate.solve_ivp``), but costs no integration error.
"""

from __future__ import annotations

import functools
import math
from bisect import bisect_right
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError
from vsc.references.base import (
    Reference,
    as_int,
    broadcast_parameters,
    parse_steps,
    to_json,
)

#: Contributions of steps older than this many time constants are below 1e-17
#: of ω^k Δ and are replaced by their settled value (see ``_settle_time``).
_SETTLE_TOLERANCE = 1e-17

#: Largest filter order accepted.
MAX_FILTER_ORDER = 30


def _step_response_coefficients(m: int) -> np.ndarray:
    """Polynomial coefficients of the step response and its derivatives.

    Returns:
        ``C`` of shape ``(m + 1, m)`` such that, with x = ωτ,
        ``h(τ) = 1 + e^(−x) Σ_j C[0, j] x^j`` and
        ``h^(k)(τ) = ω^k e^(−x) Σ_j C[k, j] x^j`` for k = 1..m.
    """
    coef = np.zeros((m + 1, m))
    for j in range(m):
        coef[0, j] = -1.0 / math.factorial(j)
    for k in range(1, m + 1):
        p = k - 1
        for i in range(min(p, m - 1) + 1):
            coef[k, m - 1 - i] = (
                math.comb(p, i) * (-1.0) ** (p - i) / math.factorial(m - 1 - i)
            )
    return coef


@functools.lru_cache(maxsize=None)
def _settle_ratio(m: int) -> float:
    """Smallest x = ωτ beyond which every ``e^(−x) Σ_j |C[k, j]| x^j`` < tolerance.

    Each term x^j e^(−x) decreases for x > j, so the bound decreases for
    x > m − 1 and bisection finds the crossing.
    """
    coef = np.abs(_step_response_coefficients(m))
    powers = np.arange(m)

    def log_excess(x: float) -> float:
        # log max_k Σ_j |C_kj| x^j e^(−x) − log(tolerance), as a log-sum-exp over j.
        terms = np.log(coef + 1e-300) + powers * math.log(x)
        peak = terms.max(axis=1, keepdims=True)
        log_sums = peak[:, 0] + np.log(np.exp(terms - peak).sum(axis=1))
        return float(log_sums.max()) - x - math.log(_SETTLE_TOLERANCE)

    low, high = float(m), 4000.0
    if log_excess(low) < 0:
        return low
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if log_excess(mid) >= 0 else (low, mid)
    return high


class StateVariableFilter(Reference):
    """Steps smoothed by an order-m filter with m real poles at −ω (C^(m−1)).

    Args:
        initial: Input (and output) value before the first step, scalar or ``(n,)``.
        steps: Sequence of ``(time [s], value)``; from ``time`` on the filter
            input is ``value`` (scalar or ``(n,)``). Times non-decreasing.
        bandwidth: The pole frequency ω in [rad/s], scalar or ``(n,)``, > 0.
            The −3 dB bandwidth is ω sqrt(2^(1/m) − 1); the step response
            settles to 1 % in about (m + 2.5)/ω s for m = 5.
        order: The filter order m (>= 1); the output is C^(m−1).
        n: Number of components, if scalars are to be broadcast.

    Raises:
        ParameterError: If ``order`` or ``bandwidth`` is out of range, or a step is malformed.
        ShapeError: If the parameters do not share one length n.
        NonFiniteError: If a parameter is NaN or infinite.
    """

    kind = "filtered_steps"

    def __init__(self, initial: Any, steps: Any = (), *, bandwidth: Any, order: int = 5,
                 n: int | None = None):
        m = as_int("order", order, 1)
        if m > MAX_FILTER_ORDER:
            raise ParameterError("order", m, f"an integer in [1, {MAX_FILTER_ORDER}]")
        initial, times, values = parse_steps(initial, steps, n)
        n, p = broadcast_parameters({"bandwidth": bandwidth}, initial.size)
        omega = p["bandwidth"]
        if np.any(omega <= 0):
            raise ParameterError("bandwidth", to_json(omega), "> 0 rad/s for every component")
        self._n = n
        self._m = m
        self._omega = omega
        self._initial = initial
        self._times = times
        self._times_list = times.tolist()
        self._values = values
        previous = np.vstack([initial[None, :], values[:-1]]) if len(times) else values
        self._delta = values - previous
        self._cum = np.vstack([np.zeros((1, n)), np.cumsum(self._delta, axis=0)])
        self._coef = _step_response_coefficients(m)
        self._powers = np.arange(m, dtype=float)
        self._omega_pow = omega[None, :] ** np.arange(m + 1)[:, None]
        self._settle_time = _settle_ratio(m) / float(omega.min())
        # Filter equation y^(m) = ω^m u − Σ_{j<m} C(m, j) ω^(m−j) y^(j).
        self._ode = np.array([math.comb(m, j) for j in range(m)], dtype=float)[:, None] * (
            omega[None, :] ** (m - np.arange(m))[:, None]
        )

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def order(self) -> int:
        """The filter order m."""
        return self._m

    @property
    def bandwidth(self) -> np.ndarray:
        """The pole frequency ω in [rad/s], shape ``(n,)``."""
        return self._omega.copy()

    @property
    def smoothness(self) -> int:
        """The order minus one (m − 1): the states are continuous, y^(m) jumps."""
        return self._m - 1

    def input(self, t: float) -> np.ndarray:
        """The piecewise-constant filter input u(t), shape ``(n,)`` (right-continuous)."""
        a = bisect_right(self._times_list, float(t))
        return self._initial + self._cum[a]

    def derivatives(self, t: float, order: int) -> np.ndarray:
        """Derivatives 0..order, up to order m, without the smoothness check.

        Row m (if asked) is the m-th derivative from the filter equation, which
        jumps at the steps (right-continuous: the value just after a step).

        Args:
            t: Time in [s].
            order: Highest derivative, 0..m.

        Returns:
            Array ``(order + 1, n)``.

        Raises:
            ParameterError: If ``order`` is not in 0..m.
        """
        order = as_int("order", order, 0)
        if order > self._m:
            raise ParameterError("order", order, f"an integer in [0, {self._m}] (the filter order)")
        return self._evaluate(float(t), order)

    def filter_rate(self, t: float) -> np.ndarray:
        """y^(m) from the filter ODE and the states, shape ``(n,)`` (for checks).

        Args:
            t: Time in [s].
        """
        states = self._evaluate(float(t), self._m - 1)
        return self._omega_pow[self._m] * self.input(t) - np.sum(self._ode * states, axis=0)

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        a = bisect_right(self._times_list, t)
        s0 = bisect_right(self._times_list, t - self._settle_time, 0, a)
        out = np.zeros((order + 1, self._n))
        out[0] = self._initial + self._cum[a]
        if a > s0:
            x = (t - self._times[s0:a])[:, None] * self._omega  # (r, n)
            weight = self._delta[s0:a] * np.exp(-x)  # (r, n)
            # moments[i, j] = Σ_steps Δ e^(−x) x^j, then the polynomial rows C[k, j].
            moments = (weight[..., None] * x[..., None] ** self._powers).sum(axis=0)  # (n, m)
            out += self._coef[: order + 1] @ moments.T * self._omega_pow[: order + 1]
        return out

    def _parameters(self) -> dict[str, Any]:
        return {
            "order": self._m,
            "bandwidth": to_json(self._omega),
            "initial": to_json(self._initial),
            "steps": [[float(t), to_json(v)] for t, v in zip(self._times, self._values)],
        }
