"""References built from other references: sums, gains, stacks and sequences in time."""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence as SequenceABC
from typing import Any

import numpy as np

from vsc._validation import as_real
from vsc.exceptions import ParameterError
from vsc.references.base import (  # noqa: F401 - Sum: defined with Reference (its + operator)
    Reference,
    Sum,
    _references,
    _same_n,
    as_time,
    broadcast_parameters,
    to_json,
)

#: Highest derivative :class:`Sequence` compares at a join.
JOIN_CHECK_ORDER = 8


class Scaled(Reference):
    """``gain ⊙ reference(t − delay) + offset``, componentwise.

    Args:
        reference: The reference to scale.
        gain: Factor, scalar or ``(n,)``.
        offset: Added value, scalar or ``(n,)``.
        delay: Time shift in [s]; the output at t is the input at t − delay.

    Raises:
        ParameterError: If ``reference`` is not a Reference or ``delay`` is not finite.
        ShapeError: If ``gain`` or ``offset`` is not a scalar or ``(n,)``.
        NonFiniteError: If an entry is NaN or infinite.
    """

    kind = "scaled"

    def __init__(self, reference: Reference, gain: Any = 1.0, offset: Any = 0.0,
                 delay: float = 0.0):
        (self._ref,) = _references("reference", [reference])
        self._n, p = broadcast_parameters({"gain": gain, "offset": offset}, self._ref.n)
        self._gain, self._offset = p["gain"], p["offset"]
        self._delay = as_time("delay", delay)

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """The smoothness of the scaled reference."""
        return self._ref.smoothness

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        out = self._ref._evaluate(t - self._delay, order) * self._gain
        out[0] += self._offset
        return out

    def _parameters(self) -> dict[str, Any]:
        return {
            "reference": self._ref.describe(),
            "gain": to_json(self._gain),
            "offset": to_json(self._offset),
            "delay": self._delay,
        }


class TimeScaled(Reference):
    """A uniform slow-down of a reference: ``reference(t / factor)``.

    The time scaling of Hollerbach (1984), the paper's ref. [18] (Sec. III remark): the
    same path traversed ``factor`` times slower. Derivative k is
    ``factor^-k reference^(k)(t / factor)`` exactly, so the smoothness is kept.

    Args:
        reference: The reference to slow down.
        factor: λ >= 1 would slow it down (any finite λ > 0 is accepted; < 1 speeds up).

    Raises:
        ParameterError: If ``reference`` is not a Reference or ``factor`` is not a finite
            number > 0.
    """

    kind = "time_scaled"

    def __init__(self, reference: Reference, factor: float):
        (self._ref,) = _references("reference", [reference])
        factor = as_real("factor", factor)
        if not (np.isfinite(factor) and factor > 0.0):
            raise ParameterError("factor", factor, "a finite number > 0 (the slow-down λ)")
        self._factor = float(factor)

    @property
    def reference(self) -> Reference:
        """The reference that is slowed down."""
        return self._ref

    @property
    def factor(self) -> float:
        """The slow-down λ."""
        return self._factor

    @property
    def n(self) -> int:
        """Number of components."""
        return self._ref.n

    @property
    def smoothness(self) -> int:
        """The smoothness of the original reference (time scaling keeps it)."""
        return self._ref.smoothness

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        out = self._ref._evaluate(t / self._factor, order)
        out *= (self._factor ** -np.arange(order + 1, dtype=float))[:, None]
        return out

    def _parameters(self) -> dict[str, Any]:
        return {"reference": self._ref.describe(), "factor": self._factor}


class Stack(Reference):
    """Concatenate references (e.g. one scalar reference per joint) into one vector.

    Args:
        components: The references, in joint order; n is the sum of their n.

    Raises:
        ParameterError: If a component is not a Reference.
    """

    kind = "stack"

    def __init__(self, components: SequenceABC[Reference]):
        self._components = _references("components", components)
        self._n = sum(r.n for r in self._components)
        self._smoothness = min(r.smoothness for r in self._components)

    @property
    def components(self) -> tuple[Reference, ...]:
        """The stacked references."""
        return self._components

    @property
    def n(self) -> int:
        """Number of components (sum over the stacked references)."""
        return self._n

    @property
    def smoothness(self) -> int:
        """The lowest smoothness of the components."""
        return self._smoothness

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        return np.concatenate([r._evaluate(t, order) for r in self._components], axis=1)

    def _parameters(self) -> dict[str, Any]:
        return {"components": [r.describe() for r in self._components]}


#: Alias: a vector reference built per joint.
PerJoint = Stack


class Sequence(Reference):
    """Segments that follow one another in time (in absolute time).

    ``segments[0]`` is used for t < ``switch_times[0]``, ``segments[i]`` on
    ``[switch_times[i−1], switch_times[i])`` and the last one after the last
    switch. At each switch time τ the left and right members' derivatives
    0..k are compared (up to :data:`JOIN_CHECK_ORDER` and the members'
    smoothness); the join's continuity is the highest k for which all agree
    within ``tol · max(1, |left|, |right|)`` (−1 if the values differ). The
    sequence's smoothness is the minimum over members and joins.

    Args:
        segments: The references, in time order (at least one), of equal n.
        switch_times: ``len(segments) − 1`` strictly increasing times in [s].
        tol: Relative tolerance of the join comparison.

    Raises:
        ParameterError: If the numbers of segments and switch times do not
            match, the times do not increase, or the n differ.
    """

    kind = "sequence"

    def __init__(self, segments: SequenceABC[Reference], switch_times: SequenceABC[float],
                 tol: float = 1e-9):
        self._segments = _references("segments", segments)
        self._n = _same_n("segments", self._segments)
        try:
            times = [as_time(f"switch_times[{i}]", t) for i, t in enumerate(switch_times)]
        except TypeError:
            raise ParameterError("switch_times", switch_times, "a sequence of times [s]") from None
        if len(times) != len(self._segments) - 1:
            raise ParameterError(
                "switch_times", times,
                f"{len(self._segments) - 1} time(s), one fewer than the segments",
            )
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ParameterError(
                    f"switch_times[{i}]", times[i], f"> switch_times[{i - 1}] = {times[i - 1]} s"
                )
        tol = as_real("tol", tol, "a number > 0")
        if not tol > 0:
            raise ParameterError("tol", tol, "> 0")
        self._times = times
        self._tol = tol
        self._joins = tuple(
            self._join_continuity(self._segments[i], self._segments[i + 1], t)
            for i, t in enumerate(times)
        )
        self._smoothness = min(
            [r.smoothness for r in self._segments] + list(self._joins)
        )

    def _join_continuity(self, left: Reference, right: Reference, t: float) -> int:
        top = min(left.max_order, right.max_order, JOIN_CHECK_ORDER)
        a = left._evaluate(t, top)
        b = right._evaluate(t, top)
        scale = np.maximum(1.0, np.maximum(np.abs(a), np.abs(b)))
        ok = np.all(np.abs(a - b) <= self._tol * scale, axis=1)
        bad = np.flatnonzero(~ok)
        return int(bad[0]) - 1 if bad.size else top

    @property
    def segments(self) -> tuple[Reference, ...]:
        """The segments in time order."""
        return self._segments

    @property
    def switch_times(self) -> tuple[float, ...]:
        """The switch times in [s]."""
        return tuple(self._times)

    @property
    def join_continuity(self) -> tuple[int, ...]:
        """Continuity order achieved at each switch time (−1: the value jumps)."""
        return self._joins

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """Minimum of the members' smoothness and the joins' continuity."""
        return self._smoothness

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        return self._segments[bisect_right(self._times, t)]._evaluate(t, order)

    def _parameters(self) -> dict[str, Any]:
        return {
            "segments": [r.describe() for r in self._segments],
            "switch_times": list(self._times),
            "tol": self._tol,
            "join_continuity": list(self._joins),
        }
