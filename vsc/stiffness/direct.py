"""Directly commanded joint stiffness, k = τ_k: eqs. (6) and (24) of the paper."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from vsc.stiffness.base import LinearSpringModel

__all__ = ["DirectStiffness"]


class DirectStiffness(LinearSpringModel):
    """A linear spring whose stiffness equals the stiffness command, k = τ_k (eq. (6)/(24)).

    Here k is algebraic: it has no dynamics of its own and jumps with τ_k. Static feedback
    cannot linearize such an arm (Table II); the paper's dynamic feedback of Sec. IV-B
    adds a double integrator on τ_k (the dynamic extension). vsc realizes that extension
    as the command path of the plant: the k and k̇ slots of the state hold the stiffness
    command and its rate (τ_k, τ̇_k), and the model's input u_k is τ̈_k. Hence β = 0, γ = 1
    and the physical stiffness command for logging is the k slot itself.

    Args:
        stiffness_min: Lowest valid stiffness in [N m/rad] (scalar or per joint).
        stiffness_max: Highest valid stiffness in [N m/rad] (scalar or per joint).

    Raises:
        ParameterError: Unless 0 < stiffness_min <= stiffness_max.
    """

    kind: ClassVar[str] = "direct"

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β = 0, γ = 1: the slot is the double integrator τ̈_k = u_k."""
        s = np.asarray(s, dtype=float)
        return np.zeros_like(s), np.ones_like(s)

    def parameters(self) -> dict[str, Any]:
        """``{"kind": "direct", "stiffness_min": ..., "stiffness_max": ...}``."""
        return {"kind": self.kind, **self._range_parameters()}
