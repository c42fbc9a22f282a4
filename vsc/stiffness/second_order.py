"""Joint stiffness driven by a second-order mechanism, k̈ = β + γ τ_k: eq. (17)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from vsc._validation import as_vector
from vsc.stiffness.base import LinearSpringModel

__all__ = ["SecondOrderStiffness", "StiffnessFunction"]

StiffnessFunction = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], Any]
"""A callable (q, θ, k, k̇) -> (n,) array (or scalar, broadcast)."""


class SecondOrderStiffness(LinearSpringModel):
    """A linear spring whose stiffness k obeys k̈ = β(q, θ, k, k̇) + γ(q, θ, k, k̇) u_k.

    Eq. (17) of the paper (with the dependence on k, k̇ of eq. (7) allowed). The user
    supplies β and γ; their outputs are checked to be finite ``(n,)`` arrays (a scalar
    is broadcast).

    Args:
        beta: Drift β(q, θ, k, k̇) in [N m/(rad s²)].
        gamma: Input gain γ(q, θ, k, k̇) in [N m/(rad s²)] per unit of u_k.
        stiffness_min: Lowest valid stiffness in [N m/rad] (scalar or per joint).
        stiffness_max: Highest valid stiffness in [N m/rad] (scalar or per joint).
        name: A description for :meth:`parameters` (callables are not JSON-able).

    Raises:
        ParameterError: If β or γ is not callable, or the range is invalid.
    """

    kind: ClassVar[str] = "second_order"

    def __init__(self, beta: StiffnessFunction, gamma: StiffnessFunction,
                 stiffness_min: Any = 13.2, stiffness_max: Any = 400.0,
                 name: str | None = None):
        from vsc.exceptions import ParameterError

        for label, fun in (("beta", beta), ("gamma", gamma)):
            if not callable(fun):
                raise ParameterError(label, fun, "a callable (q, theta, k, dk) -> (n,) array")
        super().__init__(stiffness_min=stiffness_min, stiffness_max=stiffness_max)
        self._beta = beta
        self._gamma = gamma
        self.name = name

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β and γ from the user's callables, validated.

        Raises:
            ShapeError: If a callable returns an array that is not ``(n,)`` or a scalar.
            NonFiniteError: If it returns NaN or infinite entries.
        """
        q, theta, s, ds = self._same_shape(q=q, theta=theta, s=s, ds=ds)
        n = q.shape[0]
        beta = as_vector("beta(q, theta, k, dk)", self._beta(q, theta, s, ds), n)
        gamma = as_vector("gamma(q, theta, k, dk)", self._gamma(q, theta, s, ds), n)
        return beta, gamma

    def parameters(self) -> dict[str, Any]:
        """Kind, range and a description of the callables."""
        return {
            "kind": self.kind,
            "beta": self.name or getattr(self._beta, "__qualname__", repr(self._beta)),
            "gamma": self.name or getattr(self._gamma, "__qualname__", repr(self._gamma)),
            **self._range_parameters(),
        }
