"""A built-in second-order stiffness mechanism: a preload slider with inertia and damping."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.stiffness.base import (
    _jsonable,
    as_parameter,
    linear_spring_fg,
    linear_spring_solve_slots,
)
from vsc.stiffness.kernels import column
from vsc.stiffness.registry import StiffnessKind, register
from vsc.stiffness.second_order import SecondOrderStiffness

__all__ = ["PreloadMechanism", "PreloadParams"]


class PreloadParams(NamedTuple):
    """Compiled parameters of :class:`PreloadMechanism`, per joint ``(n,)``.

    Attributes:
        inertia: J_k.
        damping: c_k.
        reaction: ε.
        scale: Map scale c.
    """

    inertia: np.ndarray
    damping: np.ndarray
    reaction: np.ndarray
    scale: np.ndarray


@njit(cache=True, error_model="numpy")
def preload_beta_gamma(p: PreloadParams, i: int, delta: float, s: float,
                       ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma``: β = −(c_k k̇ + ε δ²)/J_k, γ = 1/J_k."""
    return -(p.damping[i] * ds + p.reaction[i] * delta * delta) / p.inertia[i], 1.0 / p.inertia[i]


class PreloadMechanism(SecondOrderStiffness):
    """Stiffness set by a preload mechanism of inertia J_k, damping c_k and spring reaction.

    The joint spring is linear in the deflection, φ = k δ, with a stiffness k that is the
    generalized coordinate of a small stiffness-adjusting mechanism (e.g. a slider that
    changes the active length of a leaf spring, written in the k coordinate). The
    mechanism obeys eq. (17) of the paper with

        J_k k̈ = τ_k − c_k k̇ − ε δ²,   i.e.  β = −(c_k k̇ + ε δ²)/J_k,  γ = 1/J_k.

    The term ε δ² is the reaction of the deflected spring on the mechanism: the force
    conjugate to k of the spring energy U = ½ k δ² is ∂U/∂k = ½ δ², so ε = ½ (the default)
    makes the mechanism exactly conservative — with c_k = 0 and τ_k = 0 the total energy
    including ½ J_k k̇² is constant. Units follow from the k coordinate: k in [N m/rad],
    the generalized force τ_k and the reaction ε δ² in [J/(N m/rad)] = [rad²], J_k in
    [rad² s²/(N m/rad)], c_k in [rad² s/(N m/rad)].

    The defaults J_k = 1e-6, c_k = 2e-5 give a mechanical time constant J_k/c_k = 50 ms
    (a small, fast actuator): moving k by 100 N m/rad in 0.1 s needs |τ_k| of the order of
    J_k · 2·10⁴ + c_k · 10³ ≈ 0.04 rad².

    Args:
        inertia: J_k, > 0.
        damping: c_k, >= 0.
        reaction: ε, >= 0.
        stiffness_min: Lowest valid stiffness in [N m/rad].
        stiffness_max: Highest valid stiffness in [N m/rad].

    Raises:
        ParameterError: If a parameter breaks its sign requirement.
    """

    kind: ClassVar[str] = "preload"

    def __init__(self, inertia: Any = 1e-6, damping: Any = 2e-5, reaction: Any = 0.5,
                 stiffness_min: Any = 13.2, stiffness_max: Any = 400.0):
        self.inertia = as_parameter("inertia", inertia, positive=True)
        self.damping = as_parameter("damping", damping, nonnegative=True)
        self.reaction = as_parameter("reaction", reaction, nonnegative=True)
        super().__init__(self._drift, self._gain, stiffness_min=stiffness_min,
                         stiffness_max=stiffness_max, name="preload mechanism")
        self._check_sizes(self.inertia, self.damping, self.reaction, self.stiffness_min,
                          self.stiffness_max)

    def _drift(self, q: np.ndarray, theta: np.ndarray, k: np.ndarray,
               dk: np.ndarray) -> np.ndarray:
        delta = q - theta
        return -(self.damping * dk + self.reaction * delta * delta) / self.inertia

    def _gain(self, q: np.ndarray, theta: np.ndarray, k: np.ndarray,
              dk: np.ndarray) -> np.ndarray:
        return np.broadcast_to(1.0 / self.inertia, np.shape(k)).copy()

    def stiffness_kinetic_energy(self, s: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """½ J_k k̇² in [J]."""
        ds = np.asarray(ds, dtype=float)
        return 0.5 * self.inertia * ds * ds

    def parameters(self) -> dict[str, Any]:
        """Kind, J_k, c_k, ε and range."""
        return {"kind": self.kind, "inertia": _jsonable(self.inertia),
                "damping": _jsonable(self.damping), "reaction": _jsonable(self.reaction),
                **self._range_parameters()}

    def _compiled_params(self, n: int) -> PreloadParams:
        return PreloadParams(column(self.inertia, n), column(self.damping, n),
                             column(self.reaction, n), column(self._map_scale, n))


KIND = register(StiffnessKind("preload", PreloadMechanism, PreloadParams, linear_spring_fg,
                              preload_beta_gamma, linear_spring_solve_slots))
