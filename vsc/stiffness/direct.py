"""Directly commanded joint stiffness, k = τ_k: eqs. (6) and (24) of the paper."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.stiffness.base import LinearSpringModel, linear_spring_fg, linear_spring_solve_slots
from vsc.stiffness.kernels import column
from vsc.stiffness.registry import StiffnessKind, register

__all__ = ["DirectStiffness", "DirectParams"]


class DirectParams(NamedTuple):
    """Compiled parameters of :class:`DirectStiffness`, per joint ``(n,)``.

    Attributes:
        scale: Map scale c.
    """

    scale: np.ndarray


@njit(cache=True, error_model="numpy")
def direct_beta_gamma(p: DirectParams, i: int, delta: float, s: float,
                      ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma``: β = 0, γ = 1 (the slot is the double integrator τ̈_k = u_k)."""
    return 0.0, 1.0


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
    linearization: ClassVar[str] = "dynamic"

    def stiffness_command(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The k slot of x ``(..., n)``: the dynamic extension's integrators hold τ_k there."""
        x = np.asarray(x, dtype=float)
        n = x.shape[-1] // 6
        return np.array(x[..., 4 * n:5 * n], dtype=float)

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β = 0, γ = 1: the slot is the double integrator τ̈_k = u_k."""
        s = np.asarray(s, dtype=float)
        return np.zeros_like(s), np.ones_like(s)

    def parameters(self) -> dict[str, Any]:
        """``{"kind": "direct", "stiffness_min": ..., "stiffness_max": ...}``."""
        return {"kind": self.kind, **self._range_parameters()}

    def _compiled_params(self, n: int) -> DirectParams:
        return DirectParams(column(self._map_scale, n))


KIND = register(StiffnessKind("direct", DirectStiffness, DirectParams, linear_spring_fg,
                              direct_beta_gamma, linear_spring_solve_slots))
