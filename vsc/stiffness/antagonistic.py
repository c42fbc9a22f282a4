"""Antagonistic variable-stiffness devices: the appendix of the paper, eqs. (36)–(41).

Each joint is driven by two actuators α, β of equal inertia B through two nonlinear
elastic elements. With p = (θα − θβ)/2 (the "generalized joint actuator", stored in the
θ slot of the state) and s = θα + θβ (the "virtual stiffness actuator", stored in the s slot):

    M q̈ + N + F(s) g(q − p) = 0          (39)
    2B p̈ + F(s) g(p − q) = τ              (40)   τ = τα − τβ
    B s̈ + h(q − p, s) = τ_k               (41)   τ_k = τα + τβ

so φ = f(s) g(δ), σ = f(s) g′(δ), the motor inertia factor is c = 2, and the stiffness side
is s̈ = β + γ τ_k with β = −h(δ, s)/B, γ = 1/B (plus −D_m ṡ/B when the actuators have
viscous friction D_m, which enters both (40) and (41) through τα − τβ and τα + τβ).

Three transmissions of the appendix are provided: :class:`ExponentialTransmission`
(the device of refs. [8], [17]), :class:`QuadraticTransmission` (ref. [7]) and
:class:`CubicTransmission` (the VSA of ref. [3], cubic fit of ref. [20]). A real device
with a transmission of its own has its own file that ends with
:func:`register_transmission` (:mod:`vsc.stiffness.qbmove`, the qbmove).

**The paper gives no numbers for a, b, c, d, a_i, b_i.** The defaults below are chosen so
that, at zero deflection, σ spans the 13.2–400 N m/rad of ref. [8] (quoted in Sec. II)
over s ∈ [0, 2] rad of pretension (s ∈ [0.1, 2] rad for the cubic VSA), and so that each
device is conservative: h/2 is the s-derivative of the same elastic potential U whose
δ-derivative is φ (the integrability condition ∂φ/∂s = ½ ∂h/∂δ; the ½ because τ_k = τα + τβ
is twice the generalized force conjugate to s). The total energy is then
½ q̇ᵀMq̇ + B ṗ² + ¼ B ṡ² + U + V_gravity, which :meth:`AntagonisticStiffness.elastic_potential`
and :meth:`AntagonisticStiffness.stiffness_kinetic_energy` supply.

Sign note: in (39)–(41) the link torque φ corresponds to per-actuator coupling torques
ηα = (h − φ)/2, ηβ = (h + φ)/2 satisfying (37), (38) exactly (B θ̈α + ηα = τα, ...), so that
the link sees ηβ − ηα = φ. Eq. (36) as printed writes ηα − ηβ, which is not consistent
with (40); vsc follows (39)–(41), the form the controllers use.

Decoupling: the position/stiffness decoupling block of joint i has determinant
∝ γ f f′ (g′² − g g″). For the exponential transmission g′² − g g″ = b²c² > 0 and f′ > 0,
so it is never singular; for the quadratic one f′ = a1 ≠ 0, never singular; for the cubic
VSA it is singular on f′(s) = 2 a1 s + a2 = 0, i.e. s = −a2/(2 a1) (s = 0 with the
defaults): there the stiffness cannot be changed to first order.
"""

from __future__ import annotations

import inspect
import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.exceptions import ParameterError, StiffnessRangeError
from vsc.stiffness.base import StiffnessModel, _jsonable, as_parameter
from vsc.stiffness.kernels import (
    broadcast_copies,
    column,
    evaluate_beta_gamma,
    evaluate_fg,
    evaluate_slots,
)
from vsc.stiffness.registry import SLOTS_OK, SLOTS_UNREACHABLE, StiffnessKind, register

__all__ = [
    "AntagonisticStiffness",
    "Transmission",
    "register_transmission",
    "ExponentialTransmission",
    "QuadraticTransmission",
    "CubicTransmission",
    "TRANSMISSIONS",
    "ExponentialParams",
    "QuadraticParams",
    "CubicParams",
]

_REF_LOW = 13.2  # [N m/rad], ref. [8] as quoted in Sec. II of the paper
_REF_HIGH = 400.0  # [N m/rad]


class Transmission(ABC):
    """The per-joint functions f(s), g(δ), h(δ, s) of an antagonistic device."""

    name: ClassVar[str] = "abstract"

    @abstractmethod
    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f, f′, f″)`` of the stiffness factor (must be > 0 where used)."""

    @abstractmethod
    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(g, g′, g″, g‴)`` of the odd, increasing deflection function."""

    @abstractmethod
    def h(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Stiffness-side load of eq. (41) in [N m] at (δ, s), zero at (0, 0)."""

    @abstractmethod
    def solve(self, phi: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(delta, s)`` with f(s) g(δ) = φ and f(s) g′(δ) = σ.

        Raises:
            StiffnessRangeError: If some (φ, σ) is unreachable.
        """

    @abstractmethod
    def is_conservative(self) -> bool:
        """Whether ∂φ/∂s = ½ ∂h/∂δ, so that an elastic potential exists."""

    @abstractmethod
    def _potential(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """U(δ, s) in [J], valid when :meth:`is_conservative`."""

    def potential(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Elastic potential U(δ, s) in [J] with ∂U/∂δ = φ, ∂U/∂s = h/2, U(0, 0) = 0.

        Raises:
            ParameterError: If the parameters break the integrability condition.
        """
        if not self.is_conservative():
            raise ParameterError(
                f"{self.name} transmission", self.parameters(),
                f"conservative for an elastic potential: {self.conservative_condition}")
        return self._potential(delta, s)

    conservative_condition: ClassVar[str] = ""

    #: ``(stiffness_min, stiffness_max)`` in [N m/rad] of a joint with this transmission
    #: when :class:`AntagonisticStiffness` is given no range (the span of ref. [8] unless
    #: a transmission sets its own device's range).
    default_stiffness_range: ClassVar[tuple[float, float]] = (_REF_LOW, _REF_HIGH)

    @abstractmethod
    def singular_s(self) -> np.ndarray:
        """The s where f′(s) = 0 (the decoupling matrix is singular there)."""

    @abstractmethod
    def parameters(self) -> dict[str, Any]:
        """The transmission's name and constants, JSON-able."""

    #: The parameter NamedTuple of an antagonistic joint with this transmission (set by
    #: the built-in ones; its fields are the transmission's constants, then
    #: motor_inertia, motor_damping, scale). A subclass does not inherit it.
    _params_class: ClassVar[type | None] = None

    def compiled_params(self, n: int, motor_inertia: Any = 1.0, motor_damping: Any = 0.0,
                        scale: Any = 1.0) -> Any:
        """The parameter NamedTuple of an antagonistic joint with this transmission, or None.

        Only the built-in transmissions (exact classes) have one; a user transmission (or
        a subclass of a built-in one) runs on the Python path.

        Args:
            n: Number of joints.
            motor_inertia: B [kg m²] (1 for the transmission alone).
            motor_damping: D_m [N m s/rad] (0 for the transmission alone).
            scale: Map scale c.
        """
        cls = type(self).__dict__.get("_params_class")
        if cls is None:
            return None
        constants = tuple(getattr(self, name) for name in cls._fields[:-3])
        return cls(*(column(v, n) for v in (*constants, motor_inertia, motor_damping, scale)))

    # The built-in transmissions' f, g, h and solve call their kernels (below) with
    # B = 1, D_m = 0 and c = 1; a subclass inherits these wrappers (not the compiled form).
    def _kernel_params(self, n: int) -> Any:
        cache = self.__dict__.get("_kernel_cache")
        if cache is None or cache[0] != n:
            cls = type(self)._params_class
            constants = tuple(getattr(self, name) for name in cls._fields[:-3])
            cache = (n, cls(*(column(v, n) for v in (*constants, 1.0, 0.0, 1.0))))
            self.__dict__["_kernel_cache"] = cache
        return cache[1]

    def _joint_arrays(self, *arrays: Any) -> list[np.ndarray]:
        sizes = {v.size for v in vars(self).values()
                 if isinstance(v, np.ndarray) and v.ndim == 1 and v.size > 1}
        extra = [np.empty(sizes.pop())] if len(sizes) == 1 else []
        return broadcast_copies(*arrays, *extra)[1][:len(arrays)]

    def _kernel_f(self, s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = evaluate_fg(self._kernel_params, *self._joint_arrays(s, 0.0))
        return out[0], out[1], out[2]

    def _kernel_g(self, delta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        out = evaluate_fg(self._kernel_params, *self._joint_arrays(0.0, delta))
        return out[3], out[4], out[5], out[6]

    def _kernel_h(self, delta: Any, s: Any) -> np.ndarray:
        # with B = 1, D_m = 0 and ṡ = 0 the kernel's β = −(h + 0)/1 is exactly −h
        return -evaluate_beta_gamma(self._kernel_params,
                                    *self._joint_arrays(delta, s, 0.0))[0]

    def _kernel_solve(self, phi: Any, sigma: Any) -> tuple[np.ndarray, np.ndarray]:
        phi, sigma = self._joint_arrays(phi, sigma)
        status, (delta, s, low) = evaluate_slots(self._kernel_params, phi, sigma)
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(bad[0])
            raise self._unreachable(i, sigma.flat[i], low.flat[i], np.inf, phi.flat[i])
        return delta, s

    def _unreachable(self, i: int, sigma: float, low: float, high: float,
                     phi: float) -> StiffnessRangeError:
        return StiffnessRangeError(
            i, sigma, low, high,
            what=f"stiffness (with elastic torque {phi:.6g} N m, {self.name} transmission)")


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.allclose(a, b, rtol=1e-12, atol=1e-300))


# --------------------------------------------------------------------------- kernels
# Per transmission: a parameter NamedTuple (its constants, the actuator inertia B and
# damping D_m, the map scale c) and the three per-joint kernels; eq. (41)'s stiffness side
# β = −(h + D_m ṡ)/B, γ = 1/B is written once, in _stiffness_side.

class ExponentialParams(NamedTuple):
    """Compiled parameters of an exponential antagonistic joint, per joint ``(n,)``."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    motor_inertia: np.ndarray
    motor_damping: np.ndarray
    scale: np.ndarray


class QuadraticParams(NamedTuple):
    """Compiled parameters of a quadratic antagonistic joint, per joint ``(n,)``."""

    a1: np.ndarray
    a2: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    motor_inertia: np.ndarray
    motor_damping: np.ndarray
    scale: np.ndarray


class CubicParams(NamedTuple):
    """Compiled parameters of a cubic (VSA) antagonistic joint, per joint ``(n,)``."""

    a1: np.ndarray
    a2: np.ndarray
    a3: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    b3: np.ndarray
    motor_inertia: np.ndarray
    motor_damping: np.ndarray
    scale: np.ndarray


@njit(cache=True, error_model="numpy")
def stiffness_side(h: Any, motor_inertia: Any, motor_damping: Any,
                   ds: Any) -> tuple[Any, Any]:
    """β = −(h + D_m ṡ)/B, γ = 1/B of eq. (41): scalars in the kernels, arrays from Python.

    Args:
        h: The stiffness-side load h(δ, s) [N m].
        motor_inertia: B [kg m²].
        motor_damping: D_m [N m s/rad].
        ds: ṡ [rad/s].
    """
    return -(h + motor_damping * ds) / motor_inertia, 1.0 / motor_inertia


@njit(cache=True, error_model="numpy")
def _stiffness_side(p: Any, i: int, h: float, ds: float) -> tuple[float, float]:
    """:func:`stiffness_side` for joint i of a parameter NamedTuple."""
    return stiffness_side(h, p.motor_inertia[i], p.motor_damping[i], ds)


@njit(cache=True, error_model="numpy")
def exponential_fg(p: ExponentialParams, i: int, s: float,
                   delta: float) -> tuple[float, float, float, float, float, float, float]:
    """Kernel ``fg``: f = c e^{as} (c the map scale), g = b sinh(cδ) and derivatives."""
    a, b, c, m = p.a[i], p.b[i], p.c[i], p.scale[i]
    e = math.exp(a * s)
    sh = math.sinh(c * delta)
    ch = math.cosh(c * delta)
    return (e * m, a * e * m, a * a * e * m, b * sh, b * c * ch, b * c * c * sh,
            b * c * c * c * ch)


@njit(cache=True, error_model="numpy")
def exponential_beta_gamma(p: ExponentialParams, i: int, delta: float, s: float,
                           ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma`` with h = d [cosh(cδ) e^{as} − 1]."""
    h = p.d[i] * (math.cosh(p.c[i] * delta) * math.exp(p.a[i] * s) - 1.0)
    return _stiffness_side(p, i, h, ds)


@njit(cache=True, error_model="numpy")
def exponential_solve_slots(p: ExponentialParams, i: int, phi: float,
                            sigma: float) -> tuple[int, float, float, float]:
    """Kernel ``solve_slots``: tanh(cδ) = c φ/σ, e^{as} = σ/(b c cosh(cδ)) (φ/c, σ/c nominal).

    ``low`` of an unreachable pair is c|φ| (nominal φ).
    """
    m = p.scale[i]
    phi = phi / m
    sigma = sigma / m
    a, b, c = p.a[i], p.b[i], p.c[i]
    if not sigma > 0.0:
        return SLOTS_UNREACHABLE, 0.0, 0.0, c * abs(phi)
    ratio = c * phi / sigma
    if not abs(ratio) < 1.0:
        return SLOTS_UNREACHABLE, 0.0, 0.0, c * abs(phi)
    delta = math.atanh(ratio) / c
    return SLOTS_OK, delta, math.log(sigma / (b * c * math.cosh(c * delta))) / a, 0.0


@njit(cache=True, error_model="numpy")
def quadratic_fg(p: QuadraticParams, i: int, s: float,
                 delta: float) -> tuple[float, float, float, float, float, float, float]:
    """Kernel ``fg``: f = c (a1 s + a2), g = δ."""
    m = p.scale[i]
    return ((p.a1[i] * s + p.a2[i]) * m, p.a1[i] * m, 0.0, delta, 1.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def quadratic_beta_gamma(p: QuadraticParams, i: int, delta: float, s: float,
                         ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma`` with h = b1 s² + b2 δ²."""
    h = p.b1[i] * s * s + p.b2[i] * delta * delta
    return _stiffness_side(p, i, h, ds)


@njit(cache=True, error_model="numpy")
def quadratic_solve_slots(p: QuadraticParams, i: int, phi: float,
                          sigma: float) -> tuple[int, float, float, float]:
    """Kernel ``solve_slots``: s = (σ − a2)/a1, δ = φ/σ (φ/c, σ/c nominal; ``low`` = 0)."""
    m = p.scale[i]
    phi = phi / m
    sigma = sigma / m
    if not sigma > 0.0:
        return SLOTS_UNREACHABLE, 0.0, 0.0, 0.0
    return SLOTS_OK, phi / sigma, (sigma - p.a2[i]) / p.a1[i], 0.0


@njit(cache=True, error_model="numpy")
def cubic_fg(p: CubicParams, i: int, s: float,
             delta: float) -> tuple[float, float, float, float, float, float, float]:
    """Kernel ``fg``: f = c (a1 s² + a2 s + a3), g = δ."""
    a1, a2, a3, m = p.a1[i], p.a2[i], p.a3[i], p.scale[i]
    return ((a1 * s * s + a2 * s + a3) * m, (2.0 * a1 * s + a2) * m, 2.0 * a1 * m,
            delta, 1.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def cubic_beta_gamma(p: CubicParams, i: int, delta: float, s: float,
                     ds: float) -> tuple[float, float]:
    """Kernel ``beta_gamma`` with h = b1 s³ + b2 δ² s + b3 s."""
    h = p.b1[i] * s ** 3 + p.b2[i] * delta * delta * s + p.b3[i] * s
    return _stiffness_side(p, i, h, ds)


@njit(cache=True, error_model="numpy")
def cubic_solve_slots(p: CubicParams, i: int, phi: float,
                      sigma: float) -> tuple[int, float, float, float]:
    """Kernel ``solve_slots``: the root of a1 s² + a2 s + a3 = σ with f′ ≥ 0, δ = φ/σ.

    φ/c, σ/c nominal; ``low`` of an unreachable pair is max(min f, 0).
    """
    m = p.scale[i]
    phi = phi / m
    sigma = sigma / m
    a1, a2, a3 = p.a1[i], p.a2[i], p.a3[i]
    disc = a2 * a2 - 4.0 * a1 * (a3 - sigma)
    if not (sigma > 0.0 and disc >= 0.0):
        return SLOTS_UNREACHABLE, 0.0, 0.0, max(a3 - a2 * a2 / (4.0 * a1), 0.0)
    return SLOTS_OK, phi / sigma, (-a2 + math.sqrt(disc)) / (2.0 * a1), 0.0


class ExponentialTransmission(Transmission):
    """Exponential force/compression elements, refs. [8], [17].

    f(s) = e^{a s}, g(δ) = b sinh(c δ), h(δ, s) = d [cosh(c δ) e^{a s} − 1].

    Defaults: c = 5 rad⁻¹ (σ grows by cosh(cδ) ≈ 13 % at δ = 0.1 rad), b c = 13.2 N m/rad
    (σ at s = 0, δ = 0, the low end of ref. [8]), a = 1.7 rad⁻¹ so that σ(δ = 0) reaches
    400 N m/rad at s ≈ 2 rad, and d = 2ab/c ≈ 1.80 N m, the conservative choice.

    Args:
        a: [rad⁻¹] (s is in rad), ≠ 0.
        b: [N m], > 0.
        c: [rad⁻¹], > 0.
        d: [N m]; None for the conservative 2ab/c.
    """

    name: ClassVar[str] = "exponential"
    _params_class: ClassVar[type | None] = ExponentialParams
    conservative_condition: ClassVar[str] = "d = 2 a b / c"

    def __init__(self, a: Any = 1.7, b: Any = 2.64, c: Any = 5.0, d: Any = None):
        self.a = as_parameter("a", a)
        if np.any(self.a == 0.0):
            raise ParameterError("a", a, "nonzero")
        self.b = as_parameter("b", b, positive=True)
        self.c = as_parameter("c", c, positive=True)
        self.d = (2.0 * self.a * self.b / self.c if d is None else as_parameter("d", d))

    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness factor e^{as} with f′ = a e^{as}, f″ = a² e^{as}."""
        return self._kernel_f(s)

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Deflection function b sinh(cδ) and its first three derivatives."""
        return self._kernel_g(delta)

    def h(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Stiffness-side load d [cosh(cδ) e^{as} − 1] in [N m]."""
        return self._kernel_h(delta, s)

    def solve(self, phi: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closed form: tanh(cδ) = c φ/σ, then e^{as} = σ/(b c cosh(cδ))."""
        return self._kernel_solve(phi, sigma)

    def is_conservative(self) -> bool:
        """True if d = 2ab/c."""
        return _close(self.d, 2.0 * self.a * self.b / self.c)

    def _potential(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        k = self.b / self.c
        return k * (np.exp(self.a * s) * np.cosh(self.c * delta) - 1.0) - 0.5 * self.d * s

    def singular_s(self) -> np.ndarray:
        """Empty: f′ = a e^{as} never vanishes."""
        return np.empty(0)

    def parameters(self) -> dict[str, Any]:
        """Name and a, b, c, d."""
        return {"name": self.name, "a": _jsonable(self.a), "b": _jsonable(self.b),
                "c": _jsonable(self.c), "d": _jsonable(self.d)}


class QuadraticTransmission(Transmission):
    """Quadratic force/compression elements, refs. [7], [17].

    f(s) = a1 s + a2, g(δ) = δ, h(δ, s) = b1 s² + b2 δ².

    Defaults: a2 = 13.2 N m/rad (σ at s = 0), a1 = 193.4 N m/rad² (σ = 400 N m/rad at
    s = 2 rad), b2 = a1 (the conservative choice) and b1 = 1 N m/rad² (a pretension load
    of a few N m over the s range).

    Args:
        a1: [N m/rad²], ≠ 0.
        a2: [N m/rad].
        b1: [N m/rad²].
        b2: [N m/rad²]; None for the conservative a1.
    """

    name: ClassVar[str] = "quadratic"
    _params_class: ClassVar[type | None] = QuadraticParams
    conservative_condition: ClassVar[str] = "b2 = a1"

    def __init__(self, a1: Any = 193.4, a2: Any = 13.2, b1: Any = 1.0, b2: Any = None):
        self.a1 = as_parameter("a1", a1)
        if np.any(self.a1 == 0.0):
            raise ParameterError("a1", a1, "nonzero (else the stiffness cannot be changed)")
        self.a2 = as_parameter("a2", a2)
        self.b1 = as_parameter("b1", b1)
        self.b2 = self.a1.copy() if b2 is None else as_parameter("b2", b2)

    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness factor a1 s + a2 with f′ = a1, f″ = 0."""
        return self._kernel_f(s)

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Deflection function δ (linear spring) and its derivatives."""
        return self._kernel_g(delta)

    def h(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Stiffness-side load b1 s² + b2 δ² in [N m]."""
        return self._kernel_h(delta, s)

    def solve(self, phi: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closed form: s = (σ − a2)/a1, δ = φ/σ."""
        return self._kernel_solve(phi, sigma)

    def is_conservative(self) -> bool:
        """True if b2 = a1."""
        return _close(self.b2, self.a1)

    def _potential(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return 0.5 * (self.a1 * s + self.a2) * delta * delta + self.b1 * s ** 3 / 6.0

    def singular_s(self) -> np.ndarray:
        """Empty: f′ = a1 ≠ 0."""
        return np.empty(0)

    def parameters(self) -> dict[str, Any]:
        """Name and a1, a2, b1, b2."""
        return {"name": self.name, "a1": _jsonable(self.a1), "a2": _jsonable(self.a2),
                "b1": _jsonable(self.b1), "b2": _jsonable(self.b2)}


class CubicTransmission(Transmission):
    """The VSA of ref. [3] with the cubic fit of ref. [20].

    f(s) = a1 s² + a2 s + a3, g(δ) = δ, h(δ, s) = b1 s³ + b2 δ² s + b3 s.

    Defaults: a3 = 13.2 N m/rad (σ at zero pretension), a1 = 96.7 N m/rad³ (σ = 400 N m/rad
    at s = 2 rad), a2 = 0 and b2 = 2 a1 (the conservative choice, which needs a2 = 0),
    b1 = b3 = 1 (a small pretension load). The decoupling matrix is singular where
    f′(s) = 0, i.e. at s = −a2/(2 a1) = 0 with the defaults, so the default range starts
    at σ = f(0.1 rad) ≈ 14.2 N m/rad. The branch s > −a2/(2 a1) (f′ > 0) is used.

    Args:
        a1: [N m/rad³], > 0.
        a2: [N m/rad²].
        a3: [N m/rad].
        b1: [N m/rad³].
        b2: [N m/rad³]; None for the conservative 2 a1.
        b3: [N m/rad].
    """

    name: ClassVar[str] = "cubic"
    _params_class: ClassVar[type | None] = CubicParams
    conservative_condition: ClassVar[str] = "a2 = 0 and b2 = 2 a1"
    default_stiffness_range: ClassVar[tuple[float, float]] = (13.2 + 96.7 * 0.01, _REF_HIGH)

    def __init__(self, a1: Any = 96.7, a2: Any = 0.0, a3: Any = 13.2, b1: Any = 1.0,
                 b2: Any = None, b3: Any = 1.0):
        self.a1 = as_parameter("a1", a1, positive=True)
        self.a2 = as_parameter("a2", a2)
        self.a3 = as_parameter("a3", a3)
        self.b1 = as_parameter("b1", b1)
        self.b2 = 2.0 * self.a1 if b2 is None else as_parameter("b2", b2)
        self.b3 = as_parameter("b3", b3)

    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stiffness factor a1 s² + a2 s + a3 with f′ = 2 a1 s + a2, f″ = 2 a1."""
        return self._kernel_f(s)

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Deflection function δ (linear spring) and its derivatives."""
        return self._kernel_g(delta)

    def h(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Stiffness-side load b1 s³ + b2 δ² s + b3 s in [N m]."""
        return self._kernel_h(delta, s)

    def solve(self, phi: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closed form: the root of a1 s² + a2 s + a3 = σ with f′(s) ≥ 0, δ = φ/σ."""
        return self._kernel_solve(phi, sigma)

    def is_conservative(self) -> bool:
        """True if a2 = 0 and b2 = 2 a1."""
        return bool(np.all(self.a2 == 0.0)) and _close(self.b2, 2.0 * self.a1)

    def _potential(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return (0.5 * (self.a1 * s * s + self.a3) * delta * delta + self.b1 * s ** 4 / 8.0
                + self.b3 * s * s / 4.0)

    def singular_s(self) -> np.ndarray:
        """The point −a2/(2 a1), where f′ = 0."""
        return -self.a2 / (2.0 * self.a1)

    def parameters(self) -> dict[str, Any]:
        """Name and a1..a3, b1..b3."""
        return {"name": self.name, "a1": _jsonable(self.a1), "a2": _jsonable(self.a2),
                "a3": _jsonable(self.a3), "b1": _jsonable(self.b1),
                "b2": _jsonable(self.b2), "b3": _jsonable(self.b3)}


TRANSMISSIONS: dict[str, type[Transmission]] = {
    "exponential": ExponentialTransmission,
    "quadratic": QuadraticTransmission,
    "cubic": CubicTransmission,
}
"""The built-in transmissions by name (a device file adds its own with
:func:`register_transmission`)."""


class AntagonisticStiffness(StiffnessModel):
    """An antagonistic variable-stiffness joint in the (p, s) coordinates of eqs. (39)–(41).

    The θ slot of the state holds p = (θα − θβ)/2 and the s slot holds s = θα + θβ.

    Args:
        transmission: A :class:`Transmission` or the name of a built-in one
            (:data:`TRANSMISSIONS`: "exponential", "quadratic", "cubic", and the devices
            registered by their own files, e.g. "qbmove"; with default constants).
        motor_inertia: B, the inertia of each of the two actuators in [kg m²]; take it from
            the arm's :class:`vsc.model.VsaParameters` (``params.motor_inertia``).
        motor_damping: D_m, each actuator's viscous friction in [N m s/rad] (enters β as
            −D_m ṡ/B); use the same value as ``params.motor_damping``.
        stiffness_min: Lowest valid σ in [N m/rad] (default: the transmission's
            ``default_stiffness_range``).
        stiffness_max: Highest valid σ in [N m/rad] (default: the same, 400 for the
            transmissions of the appendix).

    Raises:
        ParameterError: For an unknown transmission name or invalid numbers.
    """

    kind: ClassVar[str] = "antagonistic"
    uses_vsa_range: ClassVar[bool] = False  # the transmission's own range
    inertia_factor: ClassVar[float] = 2.0

    def __init__(self, transmission: str | Transmission, motor_inertia: Any,
                 motor_damping: Any = 0.0, stiffness_min: Any = None,
                 stiffness_max: Any = None):
        if isinstance(transmission, str):
            if transmission not in TRANSMISSIONS:
                raise ParameterError("transmission", transmission,
                                     f"one of {sorted(TRANSMISSIONS)} or a Transmission")
            transmission = TRANSMISSIONS[transmission]()
        elif not isinstance(transmission, Transmission):
            raise ParameterError("transmission", transmission,
                                 f"one of {sorted(TRANSMISSIONS)} or a Transmission")
        low_default, high_default = type(transmission).default_stiffness_range
        self.transmission = transmission
        self.motor_inertia = as_parameter("motor_inertia", motor_inertia, positive=True)
        self.motor_damping = as_parameter("motor_damping", motor_damping, nonnegative=True)
        self.stiffness_min = as_parameter(
            "stiffness_min", low_default if stiffness_min is None else stiffness_min,
            positive=True)
        self.stiffness_max = as_parameter(
            "stiffness_max", high_default if stiffness_max is None else stiffness_max,
            positive=True)
        self._check_sizes(self.motor_inertia, self.motor_damping, self.stiffness_min,
                          self.stiffness_max)
        if np.any(self.stiffness_min > self.stiffness_max):
            raise ParameterError("stiffness_max", _jsonable(self.stiffness_max),
                                 f">= stiffness_min = {_jsonable(self.stiffness_min)}")

    # transmission
    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f, f′, f″)`` of the transmission (times the map scale c)."""
        if self._built_in():
            out = self._kernel_fg(s, 0.0)
            return out[0], out[1], out[2]
        out = self.transmission.f(np.asarray(s, dtype=float))
        return out if self._map_scale is StiffnessModel._map_scale else self._scaled(*out)

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(g, g′, g″, g‴)`` of the transmission."""
        if self._built_in():
            out = self._kernel_fg(0.0, delta)
            return out[3], out[4], out[5], out[6]
        return self.transmission.g(np.asarray(delta, dtype=float))

    def h(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Stiffness-side load of eq. (41) in [N m] at δ = q − p and s."""
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self.transmission.h(q - theta, s)

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β = −(h(δ, s) + D_m ṡ)/B, γ = 1/B (eq. (41))."""
        q, theta, s, ds = self._same_shape(q=q, theta=theta, s=s, ds=ds)
        if self._built_in():
            beta, gamma = self._kernel_beta_gamma(q - theta, s, ds)
            return beta, gamma
        beta, gamma = stiffness_side(self.transmission.h(q - theta, s), self.motor_inertia,
                                     self.motor_damping, ds)
        return np.asarray(beta, dtype=float), np.broadcast_to(gamma, s.shape).copy()

    @property
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(stiffness_min, stiffness_max)`` in [N m/rad] (times the map scale c)."""
        return self.stiffness_min * self._map_scale, self.stiffness_max * self._map_scale

    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slots p = q − δ and s with f(s) g(δ) = φ, f(s) g′(δ) = σ, in closed form.

        With a map scale c (:meth:`with_map_scale`) the transmission solves for φ/c, σ/c
        (an unreachable pair is reported in those nominal terms).

        Raises:
            StiffnessRangeError: If (φ, σ) is unreachable (e.g. σ ≤ c|φ| for the
                exponential transmission, σ below the minimum of f for the cubic one).
        """
        q, phi, sigma = self._same_shape(q=q, phi=phi, sigma=sigma)
        if self._built_in():
            return self._kernel_slots(q, phi, sigma)
        c = self._map_scale
        delta, s = self.transmission.solve(phi / c, sigma / c)
        return q - delta, s

    # energy
    def elastic_potential(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """U(δ, s) in [J] with ∂U/∂q = φ and ∂U/∂s = h/2 (zero at δ = s = 0).

        With a map scale c ≠ 1 it is c times the transmission's potential: ∂U/∂q = φ
        still holds, ∂U/∂s = c h/2 does not match the unchanged load h (not conservative).

        Raises:
            ParameterError: If the transmission's constants are not conservative.
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        return self.transmission.potential(q - theta, s) * self._map_scale

    def stiffness_kinetic_energy(self, s: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """¼ B ṡ² in [J]: ½B(θ̇α² + θ̇β²) = B ṗ² + ¼ B ṡ², the first part being c·½Bṗ²."""
        ds = np.asarray(ds, dtype=float)
        return 0.25 * self.motor_inertia * ds * ds

    # actuator coordinates
    @staticmethod
    def to_actuators(p: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Actuator positions θα = p + s/2, θβ = s/2 − p in [rad] from (p, s)."""
        p = np.asarray(p, dtype=float)
        s = np.asarray(s, dtype=float)
        return p + 0.5 * s, 0.5 * s - p

    @staticmethod
    def from_actuators(theta_alpha: np.ndarray,
                       theta_beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slots p = (θα − θβ)/2, s = θα + θβ in [rad] from the actuator positions."""
        ta = np.asarray(theta_alpha, dtype=float)
        tb = np.asarray(theta_beta, dtype=float)
        return 0.5 * (ta - tb), ta + tb

    @staticmethod
    def to_actuator_torques(tau: np.ndarray,
                            tau_k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Actuator torques τα = (τ_k + τ)/2, τβ = (τ_k − τ)/2 in [N m]."""
        tau = np.asarray(tau, dtype=float)
        tau_k = np.asarray(tau_k, dtype=float)
        return 0.5 * (tau_k + tau), 0.5 * (tau_k - tau)

    @staticmethod
    def from_actuator_torques(tau_alpha: np.ndarray,
                              tau_beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """τ = τα − τβ, τ_k = τα + τβ in [N m]."""
        ta = np.asarray(tau_alpha, dtype=float)
        tb = np.asarray(tau_beta, dtype=float)
        return ta - tb, ta + tb

    def coupling_torques(self, q: np.ndarray, theta: np.ndarray,
                         s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-actuator coupling torques ηα = (h − φ)/2, ηβ = (h + φ)/2 in [N m].

        With them B θ̈α + D_m θ̇α + ηα = τα and B θ̈β + D_m θ̇β + ηβ = τβ (eqs. (37), (38))
        reproduce (40), (41) exactly; the link receives ηβ − ηα = φ (see the module note
        on the sign of eq. (36)).
        """
        phi = self.elastic_torque(q, theta, s)
        h = self.h(q, theta, s)
        return 0.5 * (h - phi), 0.5 * (h + phi)

    def with_actuator_scale(self, inertia: Any, damping: Any) -> AntagonisticStiffness:
        """The same joint with B and D_m times the per-joint factors (map scale kept)."""
        n = np.shape(inertia)[0]
        rebuilt = type(self)(
            self.transmission,
            motor_inertia=np.broadcast_to(self.motor_inertia, (n,)) * inertia,
            motor_damping=np.broadcast_to(self.motor_damping, (n,)) * damping,
            stiffness_min=self.stiffness_min, stiffness_max=self.stiffness_max)
        if np.any(self.map_scale != 1.0):
            rebuilt = rebuilt.with_map_scale(self.map_scale)
        return rebuilt

    @classmethod
    def scenario_keys(cls, table: dict[str, Any]) -> dict[str, Any]:
        """``transmission`` (a built-in name), the range (> 0) and its constants (numbers)."""
        out: dict[str, Any] = {"transmission": tuple(TRANSMISSIONS),
                               "stiffness_min": "positive", "stiffness_max": "positive"}
        name = table.get("transmission", "exponential")
        if name in TRANSMISSIONS:
            out.update((p, "number") for p in
                       inspect.signature(TRANSMISSIONS[name].__init__).parameters if p != "self")
        return out

    @classmethod
    def from_scenario(cls, spec: dict[str, Any], params: Any) -> AntagonisticStiffness:
        """The transmission with the table's constants; B and D_m are the VSA file's."""
        spec = dict(spec)
        name = spec.pop("transmission", "exponential")
        limits = {k: spec.pop(k) for k in ("stiffness_min", "stiffness_max") if k in spec}
        transmission = TRANSMISSIONS[name](**spec) if spec else name
        return cls(transmission, motor_inertia=params.motor_inertia,
                   motor_damping=params.motor_damping, **limits)

    def slots_error(self, joint: int, sigma: float, low: float,
                    phi: float) -> StiffnessRangeError:
        """The transmission's error for an unreachable (φ, σ), in the nominal terms φ/c, σ/c.

        ``low`` is the bound of the transmission's solve (already nominal).
        """
        c = np.atleast_1d(self._map_scale)
        ci = float(c[joint if c.size > 1 else 0])
        return self.transmission._unreachable(joint, sigma / ci, low, np.inf, phi / ci)

    def _built_in(self) -> bool:
        """Whether the transmission is a built-in one, exact class (else: the user path)."""
        return type(self.transmission).__dict__.get("_params_class") is not None

    def _compiled_params(self, n: int) -> Any:
        return self.transmission.compiled_params(n, self.motor_inertia, self.motor_damping,
                                                 self._map_scale)

    def parameters(self) -> dict[str, Any]:
        """Kind, transmission constants, B, D_m and range."""
        return {"kind": self.kind, "transmission": self.transmission.parameters(),
                "motor_inertia": _jsonable(self.motor_inertia),
                "motor_damping": _jsonable(self.motor_damping),
                "stiffness_min": _jsonable(self.stiffness_min),
                "stiffness_max": _jsonable(self.stiffness_max)}


KINDS = (
    register(StiffnessKind("antagonistic/exponential", AntagonisticStiffness, ExponentialParams,
                           exponential_fg, exponential_beta_gamma, exponential_solve_slots,
                           example_spec={"transmission": "exponential"})),
    register(StiffnessKind("antagonistic/quadratic", AntagonisticStiffness, QuadraticParams,
                           quadratic_fg, quadratic_beta_gamma, quadratic_solve_slots,
                           example_spec={"transmission": "quadratic"})),
    register(StiffnessKind("antagonistic/cubic", AntagonisticStiffness, CubicParams,
                           cubic_fg, cubic_beta_gamma, cubic_solve_slots,
                           example_spec={"transmission": "cubic"})),
)
"""The compiled families of :class:`AntagonisticStiffness`, one per built-in transmission."""


def register_transmission(transmission: type[Transmission], fg: Any, beta_gamma: Any,
                          solve_slots: Any,
                          example_spec: dict[str, Any] | None = None) -> StiffnessKind:
    """Add a device's transmission: its name in :data:`TRANSMISSIONS` and its compiled family.

    A device file (e.g. :mod:`vsc.stiffness.qbmove`) defines its :class:`Transmission`
    (with ``name`` and ``_params_class``) and its three kernels, and ends with this call.

    Args:
        transmission: The transmission class; its ``name`` becomes the scenario name and
            the family ``"antagonistic/<name>"``.
        fg: The njit kernel ``fg(p, i, s, delta)``.
        beta_gamma: The njit kernel ``beta_gamma(p, i, delta, s, ds)``.
        solve_slots: The njit kernel ``solve_slots(p, i, phi, sigma)``.
        example_spec: The family tests' ``[stiffness]`` table (default: the transmission
            with its default constants and range).

    Returns:
        The registered :class:`~vsc.stiffness.registry.StiffnessKind`.

    Raises:
        ParameterError: If ``transmission`` is not a Transmission class with a parameter
            class of its own, or its name is taken.
    """
    if not (isinstance(transmission, type) and issubclass(transmission, Transmission)
            and transmission.__dict__.get("_params_class") is not None):
        raise ParameterError("transmission", transmission,
                             "a Transmission subclass that sets its own _params_class")
    name = transmission.name
    if name in TRANSMISSIONS:
        raise ParameterError("transmission name", name,
                             f"a name not yet taken (taken: {sorted(TRANSMISSIONS)})")
    kind = register(StiffnessKind(
        f"antagonistic/{name}", AntagonisticStiffness, transmission._params_class, fg,
        beta_gamma, solve_slots,
        example_spec={"transmission": name} if example_spec is None else example_spec))
    TRANSMISSIONS[name] = transmission
    return kind
