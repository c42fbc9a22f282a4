"""Analytic references: constants and sinusoids (C^∞, any number of derivatives)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError
from vsc.references.base import ANALYTIC, Reference, broadcast_parameters, to_json


class Constant(Reference):
    """A constant value; every derivative is zero.

    Args:
        value: The value, scalar or ``(n,)``.
        n: Number of components, if a scalar is to be broadcast.

    Raises:
        ShapeError: If ``value`` is not a scalar or a vector of length n.
        NonFiniteError: If an entry is NaN or infinite.
    """

    kind = "constant"

    def __init__(self, value: Any, n: int | None = None):
        self._n, p = broadcast_parameters({"value": value}, n)
        self._value = p["value"]

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """:data:`~vsc.references.ANALYTIC`."""
        return ANALYTIC

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        out = np.zeros((order + 1, self._n))
        out[0] = self._value
        return out

    def _parameters(self) -> dict[str, Any]:
        return {"value": to_json(self._value)}


class Sinusoid(Reference):
    """``offset + amplitude sin(2π frequency t + phase)``, componentwise.

    The k-th derivative is ``amplitude w^k sin(w t + phase + k π/2)``, w = 2π frequency.

    Args:
        amplitude: Amplitude in [unit], scalar or ``(n,)``.
        frequency: Frequency in [Hz], >= 0, scalar or ``(n,)``.
        phase: Phase in [rad], scalar or ``(n,)``.
        offset: Mean value in [unit], scalar or ``(n,)``.
        n: Number of components, if scalars are to be broadcast.

    Raises:
        ParameterError: If a frequency is negative.
        ShapeError: If the parameters do not share one length n.
        NonFiniteError: If an entry is NaN or infinite.
    """

    kind = "sine"

    def __init__(self, amplitude: Any, frequency: Any, phase: Any = 0.0, offset: Any = 0.0,
                 n: int | None = None):
        self._n, p = broadcast_parameters(
            {"amplitude": amplitude, "frequency": frequency, "phase": phase, "offset": offset}, n
        )
        if np.any(p["frequency"] < 0):
            raise ParameterError(
                "frequency", to_json(p["frequency"]), ">= 0 Hz for every component"
            )
        self._amplitude = p["amplitude"]
        self._frequency = p["frequency"]
        self._phase = p["phase"]
        self._offset = p["offset"]
        self._w = 2.0 * math.pi * self._frequency
        self._grow(8)

    def _grow(self, order: int) -> None:
        """Precompute A w^k and k π/2 for k = 0..order."""
        k = np.arange(order + 1, dtype=float)[:, None]
        self._gains = self._amplitude * self._w**k
        self._quarter_turns = k * (0.5 * math.pi)

    @property
    def n(self) -> int:
        """Number of components."""
        return self._n

    @property
    def smoothness(self) -> int:
        """:data:`~vsc.references.ANALYTIC`."""
        return ANALYTIC

    def _evaluate(self, t: float, order: int) -> np.ndarray:
        if order >= len(self._gains):
            self._grow(order)
        out = self._gains[: order + 1] * np.sin(
            (self._w * t + self._phase) + self._quarter_turns[: order + 1]
        )
        out[0] += self._offset
        return out

    def _parameters(self) -> dict[str, Any]:
        return {
            "amplitude": to_json(self._amplitude),
            "frequency": to_json(self._frequency),
            "phase": to_json(self._phase),
            "offset": to_json(self._offset),
        }
