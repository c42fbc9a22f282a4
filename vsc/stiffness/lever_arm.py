"""A variable lever-arm stiffness device (AwAS / vsaUT style): k = k_s r², r set by a motor.

Each joint's link is coupled to its motor through a lever that pivots with the motor
shaft. Two antagonistic linear springs of stiffness k_s [N/m] sit on a carriage at
distance r [m] from the pivot; a second (stiffness) motor moves the carriage along the
lever and so sets r. At the deflection δ = q − θ each spring is compressed by r sin δ,
so the elastic potential and the link torque are

    U(δ, r) = 2 · ½ k_s (r sin δ)² = k_s r² sin²δ,
    φ = ∂U/∂δ = k_s r² sin 2δ = f(r) g(δ),   f(r) = k_s r²,  g(δ) = sin 2δ,

and the joint stiffness is σ = ∂φ/∂δ = f g′ = 2 k_s r² cos 2δ (2 k_s r² at δ = 0). The
stiffness slot of the state is s = r. The carriage (reflected mass B_r [kg] of the
stiffness motor and its screw, viscous friction D_r [N s/m]) obeys

    B_r r̈ + D_r ṙ + ∂U/∂r = u_k,   ∂U/∂r = 2 k_s r sin²δ,

with u_k the carriage force [N]: s̈ = β + γ u_k with β = −(2 k_s r sin²δ + D_r ṙ)/B_r,
γ = 1/B_r (eq. (17) of the paper, generalized as in eq. (41)). Without damping and input
the total energy ½ q̇ᵀMq̇ + ½ B θ̇² + ½ B_r ṙ² + U + V_gravity is conserved
(:meth:`LeverArmStiffness.elastic_potential`, :meth:`LeverArmStiffness.
stiffness_kinetic_energy`).

Inverse map (:meth:`LeverArmStiffness.solve_slots`): for σ > 0, tan 2δ = 2φ/σ with
|δ| < π/4, and f = √(φ² + σ²/4), i.e. r = √(σ / (2 k_s cos 2δ)). The lever reaches
r ∈ [r_min, r_max], so at zero torque σ ∈ [2 k_s r_min², 2 k_s r_max²]; at torque φ the
reachable σ is 2√(max(f_min² − φ², 0)) … 2√(f_max² − φ²) (empty if |φ| > f_max).

Decoupling: g′² − g g″ = 4 cos²2δ + 4 sin²2δ = 4 > 0 everywhere and f′ = 2 k_s r > 0 for
r > 0, so the determinant γ f f′ (g′² − g g″) = 8 k_s² r³ / B_r of the position/stiffness
block has the sign of γ on the whole valid set (r > 0), as the laws of
:mod:`vsc.control.linearization` assume; it vanishes only at r = 0 (outside the range).
The device has a stiffness input of second order, so static feedback linearization
(Sec. IV-A of the paper) applies.

**Defaults** (the paper gives no lever device): k_s = 20 kN/m (AwAS-class springs lie in
10–100 kN/m) and r ∈ [0.018, 0.1] m make σ(δ = 0) = 2 k_s r² span 12.96–400 N m/rad,
which covers the 13.2–400 N m/rad of the paper's ref. [8] (quoted in Sec. II) used by the
two-link arm of Table I. B_r = 10 kg is the mass a small motor's rotor and screw
(≈ 1.1e-6 kg m²) reflect through a 2 mm-lead ball screw, J (2π/ℓ)², plus the carriage;
D_r = 200 N s/m gives a carriage time constant B_r/D_r = 50 ms (as the preload
mechanism's default). Moving r by 0.05 m in 0.1 s then takes a few hundred newtons,
≈ 0.1 N m at the screw.

The laws live once, as the numba kernels :func:`lever_arm_fg`, :func:`lever_arm_beta_gamma`
and :func:`lever_arm_solve_slots` of one joint over the per-joint parameter record
:class:`LeverArmParams`; the Python class validates and calls the same kernels.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from vsc.exceptions import ParameterError, StiffnessRangeError
from vsc.stiffness.base import StiffnessModel, _jsonable, as_parameter
from vsc.stiffness.kernels import column
from vsc.stiffness.registry import SLOTS_OK, SLOTS_UNREACHABLE, StiffnessKind, register

__all__ = [
    "LeverArmStiffness",
    "LeverArmParams",
    "lever_arm_fg",
    "lever_arm_beta_gamma",
    "lever_arm_solve_slots",
    "lever_arm_sigma_bounds",
    "KIND",
]

#: Relative slack with which a solved lever arm counts as inside [r_min, r_max]
#: (a σ_d exactly on the range's end must not fail on rounding).
LEVER_SLACK = 1e-12


class LeverArmParams(NamedTuple):
    """Per-joint constants of the lever-arm device, each a float64 array of shape ``(n,)``.

    Attributes:
        spring_stiffness: k_s, each of the two springs in [N/m].
        lever_min: r_min, the shortest lever arm in [m].
        lever_max: r_max, the longest lever arm in [m].
        carriage_mass: B_r, the reflected mass of the carriage in [kg].
        carriage_damping: D_r, the carriage's viscous friction in [N s/m].
        scale: The map scale c (f, f′, f″ are multiplied by it; see
            :meth:`~vsc.stiffness.StiffnessModel.with_map_scale`).
    """

    spring_stiffness: np.ndarray
    lever_min: np.ndarray
    lever_max: np.ndarray
    carriage_mass: np.ndarray
    carriage_damping: np.ndarray
    scale: np.ndarray


# ---------------------------------------------------------------------- kernels (one joint)
@njit(cache=True, error_model="numpy")
def lever_arm_fg(p: LeverArmParams, i: int, s: float,
                 delta: float) -> tuple[float, float, float, float, float, float, float]:
    """``(f, f′, f″, g, g′, g″, g‴)`` of joint i at lever arm s = r [m] and deflection δ [rad].

    f = c k_s r², f′ = 2 c k_s r, f″ = 2 c k_s (c the map scale); g = sin 2δ,
    g′ = 2 cos 2δ, g″ = −4 sin 2δ, g‴ = −8 cos 2δ.
    """
    ks = p.spring_stiffness[i] * p.scale[i]
    s2 = math.sin(2.0 * delta)
    c2 = math.cos(2.0 * delta)
    return (ks * s * s, 2.0 * ks * s, 2.0 * ks, s2, 2.0 * c2, -4.0 * s2, -8.0 * c2)


@njit(cache=True, error_model="numpy")
def lever_arm_beta_gamma(p: LeverArmParams, i: int, delta: float, s: float,
                         ds: float) -> tuple[float, float]:
    """Drift β [m/s²] and gain γ [1/kg] of joint i's carriage, s̈ = β + γ u_k.

    β = −(2 k_s r sin²δ + D_r ṙ)/B_r (the spring reaction ∂U/∂r of the nominal map and
    the friction), γ = 1/B_r.
    """
    sd = math.sin(delta)
    B = p.carriage_mass[i]
    reaction = 2.0 * p.spring_stiffness[i] * s * sd * sd
    return -(reaction + p.carriage_damping[i] * ds) / B, 1.0 / B


@njit(cache=True, error_model="numpy")
def lever_arm_sigma_bounds(p: LeverArmParams, i: int, phi: float) -> tuple[float, float]:
    """The σ [N m/rad] joint i can reach at elastic torque φ [N m] (nominal map, c = 1).

    With f = √(φ² + σ²/4) ∈ [k_s r_min², k_s r_max²]: σ ∈ [2√(max(f_min² − φ², 0)),
    2√(max(f_max² − φ², 0))] (both 0 if |φ| > f_max: no σ can carry that torque).
    """
    ks = p.spring_stiffness[i]
    f_min = ks * p.lever_min[i] ** 2
    f_max = ks * p.lever_max[i] ** 2
    high = 2.0 * math.sqrt(max(f_max * f_max - phi * phi, 0.0))
    low = 2.0 * math.sqrt(max(f_min * f_min - phi * phi, 0.0)) if high > 0.0 else 0.0
    return low, high


@njit(cache=True, error_model="numpy")
def lever_arm_solve_slots(p: LeverArmParams, i: int, phi: float,
                          sigma: float) -> tuple[int, float, float, float]:
    """Deflection δ and lever arm s = r of joint i with f(r) g(δ) = φ, f(r) g′(δ) = σ.

    The map scale c is divided out first (the nominal map is solved for φ/c, σ/c). For
    σ > 0: δ = ½ atan2(2φ, σ) (so |δ| < π/4) and r = √(√(φ² + σ²/4)/k_s), which must lie
    in [r_min, r_max] (to :data:`LEVER_SLACK`).

    Returns:
        ``(status, delta, s, low)``: status :data:`SLOTS_OK`, or :data:`SLOTS_UNREACHABLE`
        with ``low`` the lowest σ reachable at φ (nominal terms,
        :func:`lever_arm_sigma_bounds`). θ = q − δ.
    """
    m = p.scale[i]
    phi = phi / m
    sigma = sigma / m
    if not sigma > 0.0:
        return SLOTS_UNREACHABLE, 0.0, 0.0, lever_arm_sigma_bounds(p, i, phi)[0]
    delta = 0.5 * math.atan2(2.0 * phi, sigma)
    r = math.sqrt(math.hypot(phi, 0.5 * sigma) / p.spring_stiffness[i])
    if not (p.lever_min[i] * (1.0 - LEVER_SLACK) <= r <= p.lever_max[i] * (1.0 + LEVER_SLACK)):
        return SLOTS_UNREACHABLE, 0.0, 0.0, lever_arm_sigma_bounds(p, i, phi)[0]
    return SLOTS_OK, delta, r, 0.0


# ---------------------------------------------------------------------- the model
class LeverArmStiffness(StiffnessModel):
    """A variable lever-arm joint: φ = k_s r² sin 2δ, σ = 2 k_s r² cos 2δ, s = r [m].

    See the module docstring for the derivation, the inverse map and the defaults.
    The s slot of the state holds the lever arm r [m] and ṡ its rate [m/s]; u_k is the
    force [N] on the carriage. One motor per joint drives the lever (inertia factor 1).
    A perturbed plant's motor factors (:func:`vsc.model.perturbed_plant`) scale that
    motor (the VSA file's B, D_m), not the carriage's B_r, D_r; its stiffness factor
    scales the map (:meth:`with_map_scale`).

    Args:
        spring_stiffness: k_s, each spring's stiffness in [N/m], > 0.
        lever_min: r_min, the shortest lever arm in [m], > 0.
        lever_max: r_max, the longest lever arm in [m], >= lever_min.
        carriage_mass: B_r, the carriage's reflected mass in [kg], > 0.
        carriage_damping: D_r, its viscous friction in [N s/m], >= 0.

    Raises:
        ParameterError: If a constant is not finite, breaks its sign, lever_max <
            lever_min, or the per-joint lengths differ.
    """

    kind: ClassVar[str] = "lever_arm"
    #: Its range is the lever's, 2 k_s [r_min², r_max²], not the VSA file's.
    uses_vsa_range: ClassVar[bool] = False

    def __init__(self, spring_stiffness: Any = 2.0e4, lever_min: Any = 0.018,
                 lever_max: Any = 0.1, carriage_mass: Any = 10.0,
                 carriage_damping: Any = 200.0):
        self.spring_stiffness = as_parameter("spring_stiffness", spring_stiffness,
                                             positive=True)
        self.lever_min = as_parameter("lever_min", lever_min, positive=True)
        self.lever_max = as_parameter("lever_max", lever_max, positive=True)
        self.carriage_mass = as_parameter("carriage_mass", carriage_mass, positive=True)
        self.carriage_damping = as_parameter("carriage_damping", carriage_damping,
                                             nonnegative=True)
        self._check_sizes(self.spring_stiffness, self.lever_min, self.lever_max,
                          self.carriage_mass, self.carriage_damping)
        if np.any(self.lever_max < self.lever_min):
            raise ParameterError("lever_max", _jsonable(self.lever_max),
                                 f">= lever_min = {_jsonable(self.lever_min)} [m]")

    # ------------------------------------------------------------------ compiled form
    def _compiled_params(self, n: int) -> LeverArmParams:
        """The per-joint constants and map scale as a :class:`LeverArmParams` of n joints."""
        return LeverArmParams(column(self.spring_stiffness, n), column(self.lever_min, n),
                              column(self.lever_max, n), column(self.carriage_mass, n),
                              column(self.carriage_damping, n), column(self._map_scale, n))

    # ------------------------------------------------------------------ transmission
    def f(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(c k_s r², 2 c k_s r, 2 c k_s)`` at lever arm s = r [m] (c the map scale)."""
        out = self._kernel_fg(s, 0.0)
        return out[0], out[1], out[2]

    def g(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(sin 2δ, 2 cos 2δ, −4 sin 2δ, −8 cos 2δ)`` at deflection δ [rad]."""
        out = self._kernel_fg(1.0, delta)
        return out[3], out[4], out[5], out[6]

    def dynamics(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray,
                 ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """β = −(2 k_s r sin²δ + D_r ṙ)/B_r [m/s²], γ = 1/B_r [1/kg]."""
        q, theta, s, ds = self._same_shape(q=q, theta=theta, s=s, ds=ds)
        beta, gamma = self._kernel_beta_gamma(q - theta, s, ds)
        return beta, gamma

    # ------------------------------------------------------------------ range
    @property
    def stiffness_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(2 c k_s r_min², 2 c k_s r_max²)`` in [N m/rad]: σ at zero deflection."""
        k = 2.0 * self.spring_stiffness * self._map_scale
        return k * self.lever_min ** 2, k * self.lever_max ** 2

    def solve_slots(self, q: np.ndarray, phi: np.ndarray,
                    sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ = q − δ and s = r with φ = c k_s r² sin 2δ, σ = 2 c k_s r² cos 2δ (closed form).

        Args:
            q: Link positions in [rad], shape ``(n,)``.
            phi: Desired elastic torques in [N m], shape ``(n,)``.
            sigma: Desired joint stiffness in [N m/rad], shape ``(n,)``.

        Returns:
            ``(theta, s)``: motor positions [rad] and lever arms [m].

        Raises:
            StiffnessRangeError: If some σ ≤ 0, or the lever arm it needs at that φ is
                outside [r_min, r_max] (the message gives the σ reachable at that φ).
        """
        q, phi, sigma = self._same_shape(q=q, phi=phi, sigma=sigma)
        return self._kernel_slots(q, phi, sigma)

    def slots_error(self, joint: int, sigma: float, low: float,
                    phi: float) -> StiffnessRangeError:
        """The error for a (φ, σ) of a joint that the lever cannot produce.

        :meth:`solve_slots` and the compiled loop's report of the same kernel's status
        both raise it, so the backends say the same thing. The range it gives is the σ
        reachable at φ (:func:`lever_arm_sigma_bounds`, in device terms: times the map
        scale), and the message names the lever arm that σ would need.

        Args:
            joint: The joint's index.
            sigma: The desired joint stiffness in [N m/rad].
            low: The kernel's reported bound (recomputed here with the upper one).
            phi: The desired elastic torque in [N m].

        Returns:
            A :class:`~vsc.exceptions.StiffnessRangeError`.
        """
        p = self._kernel_params(self.n if self.n is not None else 1)
        j = int(joint) % p.scale.shape[0]
        c = float(p.scale[j])
        low, high = lever_arm_sigma_bounds(p, j, phi / c)
        valid = f"valid [{p.lever_min[j]:.6g}, {p.lever_max[j]:.6g}] m"
        if sigma > 0.0:
            need = math.sqrt(math.hypot(phi / c, 0.5 * sigma / c) / p.spring_stiffness[j])
            what = (f"stiffness (with elastic torque {phi:.6g} N m the lever arm would be "
                    f"{need:.6g} m, {valid})")
        else:
            what = (f"stiffness (with elastic torque {phi:.6g} N m; no lever arm gives "
                    f"σ <= 0, {valid})")
        return StiffnessRangeError(int(joint), sigma, c * low, c * high, what=what)

    # ------------------------------------------------------------------ energy
    def elastic_potential(self, q: np.ndarray, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """U = c k_s r² sin²δ in [J] (∂U/∂δ = φ; with c = 1 also ∂U/∂r = −B_r β at ṙ = 0).

        With a map scale c ≠ 1 the carriage still feels the nominal reaction 2 k_s r sin²δ,
        so the scaled device is not conservative (as for the antagonistic joints).
        """
        q, theta, s = self._same_shape(q=q, theta=theta, s=s)
        fv = self.f(s)[0]
        sd = np.sin(q - theta)
        return fv * sd * sd

    def stiffness_kinetic_energy(self, s: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """½ B_r ṙ² in [J], the carriage's kinetic energy."""
        ds = np.asarray(ds, dtype=float)
        return 0.5 * self.carriage_mass * ds * ds

    # ------------------------------------------------------------------ scenarios
    @classmethod
    def scenario_keys(cls, table: dict[str, Any]) -> dict[str, Any]:
        """The constants: k_s, r_min, r_max, B_r (> 0) and D_r (>= 0), numbers or lists."""
        return {"spring_stiffness": "positive", "lever_min": "positive",
                "lever_max": "positive", "carriage_mass": "positive",
                "carriage_damping": "nonnegative"}

    @classmethod
    def from_scenario(cls, spec: dict[str, Any], params: Any) -> LeverArmStiffness:
        """The device with the table's constants (unset ones: the defaults above).

        The range is the lever's own, 2 k_s [r_min², r_max²]; the arm's VSA-file range
        still bounds the plant (:class:`vsc.model.VariableStiffnessArm` intersects them).
        """
        return cls(**spec)

    # ------------------------------------------------------------------ meta
    def parameters(self) -> dict[str, Any]:
        """Kind, k_s, r_min, r_max, B_r and D_r (JSON-able)."""
        return {"kind": self.kind,
                "spring_stiffness": _jsonable(self.spring_stiffness),
                "lever_min": _jsonable(self.lever_min),
                "lever_max": _jsonable(self.lever_max),
                "carriage_mass": _jsonable(self.carriage_mass),
                "carriage_damping": _jsonable(self.carriage_damping)}


KIND = register(StiffnessKind("lever_arm", LeverArmStiffness, LeverArmParams, lever_arm_fg,
                              lever_arm_beta_gamma, lever_arm_solve_slots))
"""The registry entry of the lever-arm device (name, class, parameters, kernels)."""
