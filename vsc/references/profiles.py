"""Non-smooth profiles: raw steps (C^-1) and trapezoidal-velocity moves (C^1).

They exist so that a user who feeds them to a controller that needs C^4
positions or C^2 stiffness gets a clear
:class:`~vsc.exceptions.ReferenceSmoothnessError`, and for the baseline PD
controller, which only needs values. Smooth them with a
:class:`~vsc.references.StateVariableFilter` or a
:class:`~vsc.references.Polynomial`.
"""

from __future__ import annotations

from bisect import bisect_right
from typing import Any

import numpy as np

from vsc._validation import as_real
from vsc.exceptions import ParameterError
from vsc.references.base import (
    Reference,
    as_time,
    broadcast_parameters,
    parse_steps,
    to_json,
)


class Step(Reference):
    """A piecewise-constant signal (right-continuous): smoothness −1, values only.

    Args:
        initial: Value before the first step, scalar or ``(n,)``.
        steps: Sequence of ``(time [s], value)``; the value holds from its time on.
        n: Number of components, if scalars are to be broadcast.

    Raises:
        ParameterError: If a step is malformed or the times decrease.
        ShapeError: If the values do not share one length n.
        NonFiniteError: If an entry is NaN or infinite.
    """

    kind = "step"

    def __init__(self, initial: Any, steps: Any = (), n: int | None = None):
        self._initial, self._times, self._values = parse_steps(initial, steps, n)
        self._n = self._initial.size
        self._times_list = self._times.tolist()
        self._table = np.vstack([self._initial[None, :], self._values])

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """−1: the value jumps at the steps."""
        return -1

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        return self._table[bisect_right(self._times_list, t)][None, :].copy()

    def _parameters(self) -> dict[str, Any]:
        return {
            "initial": to_json(self._initial),
            "steps": [[float(t), to_json(v)] for t, v in zip(self._times, self._values)],
        }


class Trapezoid(Reference):
    """Move from ``start`` to ``end`` on [t0, t1] with a trapezoidal velocity (C^1).

    Constant acceleration for ``blend (t1 − t0)``, cruise, constant deceleration
    for the same time; the acceleration jumps at four instants, so the profile
    is C^1.

    Args:
        start: Value before ``t0``, scalar or ``(n,)``.
        end: Value after ``t1``, scalar or ``(n,)``.
        t0: Start time in [s].
        t1: End time in [s], > ``t0``.
        blend: Fraction of the duration spent accelerating, in (0, 0.5].
        n: Number of components, if scalars are to be broadcast.

    Raises:
        ParameterError: If ``t1 <= t0`` or ``blend`` is out of (0, 0.5].
        ShapeError: If ``start`` and ``end`` do not share one length n.
        NonFiniteError: If an entry is NaN or infinite.
    """

    kind = "trapezoid"

    def __init__(self, start: Any, end: Any, t0: float, t1: float, blend: float = 0.25,
                 n: int | None = None):
        t0 = as_time("t0", t0)
        t1 = as_time("t1", t1)
        if not t1 > t0:
            raise ParameterError("t1", t1, f"> t0 = {t0} s")
        blend = as_real("blend", blend, "a number in (0, 0.5]")
        if not 0.0 < blend <= 0.5:
            raise ParameterError("blend", blend, "a number in (0, 0.5]")
        self._n, p = broadcast_parameters({"start": start, "end": end}, n)
        self._start, self._end = p["start"], p["end"]
        self._t0, self._t1, self._blend = t0, t1, blend
        T = t1 - t0
        self._ta = blend * T
        self._speed = (self._end - self._start) / (T - self._ta)  # cruise velocity
        self._accel = self._speed / self._ta

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """1: velocity continuous, acceleration jumps."""
        return 1

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        out = np.zeros((order + 1, self._n))
        if t <= self._t0:
            out[0] = self._start
            return out
        if t >= self._t1:
            out[0] = self._end
            return out
        tau, rest, ta = t - self._t0, self._t1 - t, self._ta
        if tau < ta:
            pos, vel = self._start + 0.5 * self._accel * tau**2, self._accel * tau
        elif rest < ta:
            pos, vel = self._end - 0.5 * self._accel * rest**2, self._accel * rest
        else:
            pos = self._start + 0.5 * self._accel * ta**2 + self._speed * (tau - ta)
            vel = self._speed
        out[0] = pos
        if order >= 1:
            out[1] = vel
        return out

    def _parameters(self) -> dict[str, Any]:
        return {
            "start": to_json(self._start),
            "end": to_json(self._end),
            "t0": self._t0,
            "t1": self._t1,
            "blend": self._blend,
        }
