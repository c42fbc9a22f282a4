"""The qbmove: an antagonistic device with two sinh springs, φ = 2k sinh(aδ) cosh(a s/2).

The qbmove (qbrobotics; Catalano et al., ICRA 2011) drives its output shaft with two
motors, each through a nonlinear elastic element. The open qbmove Gazebo plugin
(``qbmove_plugin.cc`` of github.com/nickparnenzini/qbmove_plugin, the "open-source qbmove
plugin" of qbrobotics' E. Piaggio centre) models motor i's element as

    τ_i = k sinh(a (q − θ_i)),   k = 0.022 N m,   a = 6.85 rad⁻¹,   τ_link = −τ_1 − τ_2,

and commands the motors as θ_1 = q_e + q_p, θ_2 = q_e − q_p (q_e the equilibrium
position, q_p the stiffness preset); its magnetic encoders have 2^16 counts/rev and it
runs at 1 kHz.

**Coordinates.** Both elements act on the shaft in the same sense, so in vsc's
antagonistic coordinates (:mod:`vsc.stiffness.antagonistic`: p = (θα − θβ)/2,
s = θα + θβ, δ = q − p) the qbmove's motors are θα = θ_1 and θβ = −θ_2 (motor 2's angle
measured the other way round). Then p = (θ_1 + θ_2)/2 = q_e, s = θ_1 − θ_2 = 2 q_p and,
with sinh x + sinh y = 2 sinh((x + y)/2) cosh((x − y)/2),

    φ = τ_1 + τ_2 = 2k sinh(aδ) cosh(a s/2)     (the link sees −φ, as in eq. (39)),
    σ = ∂φ/∂δ = 2k a cosh(aδ) cosh(a s/2),

i.e. f(s) = cosh(a s/2) and g(δ) = 2k sinh(aδ): f is a cosh of the preset, not the
exponential transmission's e^{as}. The motor torques map as τ = τα − τβ = τ_m1 + τ_m2 and
τ_k = τα + τβ = τ_m1 − τ_m2. The motors' reactions are ηα = −τ_1 and ηβ = τ_2
(B θ̈α + ηα = τα, B θ̈β + ηβ = τβ), so the stiffness-side load of eq. (41) is

    h = ηα + ηβ = τ_2 − τ_1 = 2k cosh(aδ) sinh(a s/2),

and the device is conservative with U = (k/a)[cosh(a(q − θ_1)) + cosh(a(q − θ_2))] − 2k/a
= (2k/a)[cosh(aδ) cosh(a s/2) − 1] (∂U/∂δ = φ, ∂U/∂s = h/2) for any k, a.

**Range.** σ at δ = 0 is 2ka cosh(a q_p): 0.3014 N m/rad at q_p = 0, 0.3749, 0.6314 and
1.1958 N m/rad at q_p = 0.1, 0.2, 0.3 rad. f′(s) = (a/2) sinh(a s/2) vanishes at s = 0,
where the position/stiffness decoupling matrix is singular (no first-order change of
stiffness from zero preset), so the default range starts above it, at q_p = 0.05 rad
(σ = 0.3193 N m/rad), and ends at q_p = 0.5 rad (σ = 4.635 N m/rad): **these two limits
are chosen, not from the plugin** (it gives no preset limit). Since σ/φ = a coth(aδ), a
joint at stiffness σ carries at most |φ| < σ/a: about 0.68 N m at the top of that range.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.stiffness.antagonistic import Transmission, _stiffness_side, register_transmission
from vsc.stiffness.base import _jsonable, as_parameter
from vsc.stiffness.registry import SLOTS_OK, SLOTS_UNREACHABLE, StiffnessKind

__all__ = ["QbmoveTransmission", "QbmoveParams", "KIND", "PLUGIN_K", "PLUGIN_A"]

#: k of the qbmove Gazebo plugin's elastic elements [N m] (k1 = k2 = 0.022).
PLUGIN_K = 0.022
#: a of the qbmove Gazebo plugin's elastic elements [rad⁻¹] (a1 = a2 = 6.85).
PLUGIN_A = 6.85

# The default range: σ(δ = 0) at the presets q_p = s/2 = 0.05 rad and 0.5 rad (chosen).
_PRESET_LOW = 0.05  # [rad]
_PRESET_HIGH = 0.5  # [rad]


class QbmoveParams(NamedTuple):
    """Compiled parameters of a qbmove joint, per joint ``(n,)``."""

    k: np.ndarray
    a: np.ndarray
    motor_inertia: np.ndarray
    motor_damping: np.ndarray
    scale: np.ndarray


@njit(cache=True, error_model="numpy")
def qbmove_fg(p: QbmoveParams, i: int, s: float,
              delta: float) -> tuple[float, float, float, float, float, float, float]:
    """Kernel ``fg``: f = c cosh(a s/2) (c the map scale), g = 2k sinh(aδ) and derivatives."""
    k, a, m = p.k[i], p.a[i], p.scale[i]
    half = 0.5 * a
    ch_s = math.cosh(half * s)
    sh_s = math.sinh(half * s)
    sh = math.sinh(a * delta)
    ch = math.cosh(a * delta)
    kk = 2.0 * k
    return (ch_s * m, half * sh_s * m, half * half * ch_s * m,
            kk * sh, kk * a * ch, kk * a * a * sh, kk * a * a * a * ch)


@njit(cache=True, error_model="numpy")
def qbmove_beta_gamma(p: QbmoveParams, i: int, delta: float, s: float,
                      ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma`` with h = 2k cosh(aδ) sinh(a s/2) (= τ_2 − τ_1)."""
    a = p.a[i]
    h = 2.0 * p.k[i] * math.cosh(a * delta) * math.sinh(0.5 * a * s)
    return _stiffness_side(p, i, h, ds)


@njit(cache=True, error_model="numpy")
def qbmove_solve_slots(p: QbmoveParams, i: int, phi: float,
                       sigma: float) -> tuple[int, float, float, float]:
    """Kernel ``solve_slots``: tanh(aδ) = aφ/σ, cosh(a s/2) = √(σ² − (aφ)²)/(2ka), s ≥ 0.

    φ/c, σ/c nominal. (φ, σ) is reachable iff σ ≥ √((2ka)² + (aφ)²), which is ``low``
    of an unreachable pair (the least stiffness that carries φ).
    """
    m = p.scale[i]
    phi = phi / m
    sigma = sigma / m
    k, a = p.k[i], p.a[i]
    a_phi = a * phi
    low = math.sqrt((2.0 * k * a) ** 2 + a_phi * a_phi)
    if not (sigma > 0.0 and abs(a_phi) < sigma):
        return SLOTS_UNREACHABLE, 0.0, 0.0, low
    preset_cosh = math.sqrt((sigma - a_phi) * (sigma + a_phi)) / (2.0 * k * a)
    if not preset_cosh >= 1.0:
        return SLOTS_UNREACHABLE, 0.0, 0.0, low
    return SLOTS_OK, math.atanh(a_phi / sigma) / a, 2.0 * math.acosh(preset_cosh) / a, 0.0


class QbmoveTransmission(Transmission):
    """The qbmove's two sinh springs in vsc's antagonistic coordinates (module docstring).

    f(s) = cosh(a s/2), g(δ) = 2k sinh(aδ), h(δ, s) = 2k cosh(aδ) sinh(a s/2), with
    θα = θ_1, θβ = −θ_2 the qbmove's motors (so s/2 is the plugin's stiffness preset and
    p its equilibrium position).

    Defaults: k = 0.022 N m, a = 6.85 rad⁻¹, the constants of the open qbmove Gazebo
    plugin; default range σ ∈ [0.3193, 4.635] N m/rad (presets 0.05–0.5 rad, chosen).

    Args:
        k: Torque constant of each spring [N m], > 0.
        a: Its rate [rad⁻¹], > 0.
    """

    name: ClassVar[str] = "qbmove"
    _params_class: ClassVar[type | None] = QbmoveParams
    conservative_condition: ClassVar[str] = "always (h is the load of the same two springs)"
    default_stiffness_range: ClassVar[tuple[float, float]] = (
        2.0 * PLUGIN_K * PLUGIN_A * math.cosh(PLUGIN_A * _PRESET_LOW),
        2.0 * PLUGIN_K * PLUGIN_A * math.cosh(PLUGIN_A * _PRESET_HIGH))

    def __init__(self, k: Any = PLUGIN_K, a: Any = PLUGIN_A):
        self.k = as_parameter("k", k, positive=True)
        self.a = as_parameter("a", a, positive=True)

    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness factor cosh(a s/2) with f′ = (a/2) sinh(a s/2), f″ = (a/2)² cosh(a s/2)."""
        return self._kernel_f(s)

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Deflection function 2k sinh(aδ) [N m] and its first three derivatives."""
        return self._kernel_g(delta)

    def h(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Stiffness-side load 2k cosh(aδ) sinh(a s/2) in [N m]."""
        return self._kernel_h(delta, s)

    def solve(self, phi: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closed form: tanh(aδ) = aφ/σ, cosh(a s/2) = √(σ² − (aφ)²)/(2ka), s ≥ 0.

        Raises:
            StiffnessRangeError: If σ < √((2ka)² + (aφ)²) (no preset carries φ at σ).
        """
        return self._kernel_solve(phi, sigma)

    def is_conservative(self) -> bool:
        """True: φ and h derive from the springs' potential for every k, a."""
        return True

    def _potential(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return 2.0 * self.k / self.a * (np.cosh(self.a * delta) * np.cosh(0.5 * self.a * s)
                                        - 1.0)

    def singular_s(self) -> np.ndarray:
        """The point s = 0 (zero preset), where f′ = (a/2) sinh(a s/2) = 0."""
        return np.zeros(1)

    def parameters(self) -> dict[str, Any]:
        """Name and k, a."""
        return {"name": self.name, "k": _jsonable(self.k), "a": _jsonable(self.a)}


#: The compiled family "antagonistic/qbmove". The family tests run it on the two-link arm
#: and the Panda, whose loads exceed what a qbmove carries (|φ| < σ/a), so their example
#: keeps the plugin's k and a and widens the preset range to σ ∈ [13.2, 400] N m/rad
#: (presets 0.65–1.15 rad), the span of the other antagonistic examples.
KIND: StiffnessKind = register_transmission(
    QbmoveTransmission, qbmove_fg, qbmove_beta_gamma, qbmove_solve_slots,
    example_spec={"transmission": "qbmove", "stiffness_min": 13.2, "stiffness_max": 400.0})
