"""Constant joint stiffness: the series-elastic actuator (SEA) of eqs. (1)–(2)."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.stiffness.base import (
    LinearSpringModel,
    _jsonable,
    as_parameter,
    linear_spring_fg,
)
from vsc.stiffness.kernels import column
from vsc.stiffness.registry import SLOTS_OK, StiffnessKind, register

__all__ = ["ConstantStiffness", "ConstantParams"]


class ConstantParams(NamedTuple):
    """Compiled parameters of :class:`ConstantStiffness`, per joint ``(n,)``.

    Attributes:
        k: Joint stiffness k [N m/rad].
        scale: Map scale c.
    """

    k: np.ndarray
    scale: np.ndarray


@njit(cache=True, error_model="numpy")
def constant_beta_gamma(p: ConstantParams, i: int, delta: float, s: float,
                        ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma``: β = 0, γ = 0 (the stiffness does not move)."""
    return 0.0, 0.0


@njit(cache=True, error_model="numpy")
def constant_solve_slots(p: ConstantParams, i: int, phi: float,
                         sigma: float) -> tuple[int, float, float, float]:
    """Kernel ``solve_slots``: δ = φ/(c k), s = k (σ is not read: it must be c k)."""
    return SLOTS_OK, phi / (p.k[i] * p.scale[i]), p.k[i], 0.0


class ConstantStiffness(LinearSpringModel):
    """A linear spring of fixed stiffness k: φ = k(q − θ), β = γ = 0 (u_k is ignored).

    The k slot of the state is expected to hold k with k̇ = 0; the model keeps it there
    (s̈ = 0). :attr:`stiffness_range` is ``(k, k)``, so a state whose slot has drifted
    away from k fails :meth:`check_stiffness`.

    Args:
        k: Joint stiffness in [N m/rad], scalar or per joint, > 0.
        rtol: Relative tolerance with which a stiffness counts as equal to k.

    Raises:
        ParameterError: If some k ≤ 0 or is not finite.
    """

    kind: ClassVar[str] = "constant"
    has_stiffness_input: ClassVar[bool] = False

    def __init__(self, k: Any, rtol: float = 1e-9):
        self.k = as_parameter("k", k, positive=True)
        self.rtol = float(rtol)
        super().__init__(stiffness_min=self.k, stiffness_max=self.k)

    @property
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(c k (1 − rtol), c k (1 + rtol))`` in [N m/rad] (c = :attr:`map_scale`)."""
        k = self.k * self._map_scale
        return k * (1.0 - self.rtol), k * (1.0 + self.rtol)

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β = 0, γ = 0: the stiffness does not move."""
        beta, gamma = self._kernel_beta_gamma(np.asarray(q, dtype=float) - theta, s, ds)
        return beta, gamma

    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ = q − φ/(c k), s = k; σ must equal c k (c = :attr:`map_scale`, 1 by default).

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            phi: Desired elastic torques in [N m], shape ``(n,)``.
            sigma: Desired joint stiffness in [N m/rad], shape ``(n,)``; must equal c k.

        Returns:
            ``(theta, s)``.

        Raises:
            StiffnessRangeError: If σ differs from c k.
        """
        q, phi, sigma = self._same_shape(q=q, phi=phi, sigma=sigma)
        self.check_stiffness(sigma)
        return self._kernel_slots(q, phi, sigma)

    def fixed_slot(self, n: int) -> np.ndarray:
        """The stiffness k of every joint ``(n,)``: the slot the model keeps (s̈ = 0)."""
        return column(self.k, n)

    def stiffness_command(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Zeros ``(..., n)``: a constant stiffness has no stiffness command."""
        u = np.asarray(u, dtype=float)
        return np.zeros((*u.shape[:-1], u.shape[-1] // 2))

    @classmethod
    def scenario_keys(cls, table: dict[str, Any]) -> dict[str, Any]:
        """``k`` (> 0)."""
        return {"k": "positive"}

    @classmethod
    def from_scenario(cls, spec: dict[str, Any], params: Any) -> ConstantStiffness:
        """The stiffness k from the table, default the VSA file's ``stiffness_nominal``."""
        return cls(spec.get("k", params.stiffness_nominal))

    def parameters(self) -> dict[str, Any]:
        """``{"kind": "constant", "k": ...}``."""
        return {"kind": self.kind, "k": _jsonable(self.k)}

    def _compiled_params(self, n: int) -> ConstantParams:
        return ConstantParams(column(self.k, n), column(self._map_scale, n))


KIND = register(StiffnessKind("constant", ConstantStiffness, ConstantParams, linear_spring_fg,
                              constant_beta_gamma, constant_solve_slots))
