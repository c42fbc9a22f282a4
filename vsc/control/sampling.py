"""Pre-flight check of the sampling: does a control period alias the arm's elastic modes?

The elastic modes. Linearized at the reference (q_d(t), σ_d(t)), without damping and
without the gravity/Coriolis Jacobians, the link–spring–motor chain of eqs. (1)–(2) is

    M q̈ + Σ (q − θ) = 0,    C θ̈ − Σ (q − θ) = 0,    Σ = diag(σ_d), C = c B

(σ = ∂φ/∂δ, the joint stiffness the feedforward puts at the reference; c the stiffness
model's ``inertia_factor``). Its modes are n rigid ones (q = θ, ω = 0) and n elastic ones:
with δ = q − θ, M q ω² = Σ δ and C θ ω² = −Σ δ give

    ω² δ = (M⁻¹ + C⁻¹) Σ δ,

so ω_k² are the eigenvalues of the symmetric S = Σ^{1/2} (M⁻¹ + C⁻¹) Σ^{1/2} (positive:
S is positive definite). For one joint it is the two-mass spring, ω² = σ (1/m + 1/(c B));
on an arm whose motors are light (c B ≪ M_ii, the two-link arm of the paper) it is the
motor–spring mode ω ≈ √(σ/(c B)), on one whose motors are heavy the link–spring mode.
The diagonal S_ii = σ_i ([M⁻¹]_ii + 1/(c B_i)) is the per-joint model of
:class:`~vsc.control.sampled_data.SampledDataController` (its ω exactly). Each mode is
given to the joint whose spring stores the largest share of its energy: with y_k the
unit eigenvector of S, joint i's spring holds ½ σ_i δ_i² ∝ y_{k,i}², and the modes are
assigned one to one to the joints maximising the sum of the shares
(``scipy.optimize.linear_sum_assignment``). Damping is added to first order: the mode
(q, θ) = (M⁻¹ f, −C⁻¹ f), f = Σ δ, decays at the rate

    ζω = ½ (fᵀ M⁻¹ D_l M⁻¹ f + fᵀ C⁻¹ (c D_m) C⁻¹ f) / (fᵀ M⁻¹ f + fᵀ C⁻¹ f)   [1/s]

(for the two-link arm D_m/(2B) = 35 s⁻¹). The tests check ω against the eigenvalues of
the full linearization (:func:`vsc.control.coupled_design.linearize_chain`) on Panda poses.

The margin. Under a zero-order hold at period T the mode λ = −ζω ± jω becomes
z = e^{λT}. The hold's model is pathological (Kalman–Ho–Narendra: a single-input mode
loses controllability) where two eigenvalues of e^{AT} meet. The rigid modes and the
integrators of a tracking design sit at z ≈ 1, so the elastic mode meets them where
ωT = 2πj (j = 1, 2, ...; the issue's k ≈ j² c B (2π/T)² for light motors); a design that
places every pole with one torque per joint needs gains growing like 1/|z − 1|,
|e^{jωT} − 1| = 2 |sin(ωT/2)|, and its closed loop loses all robustness to what its model
leaves out long before the exact point. The margin is the chord |e^{jωT} − 1| < 1, i.e.

    |sin(ωT/2)| < 1/2   ⟺   |ωT − 2πj| < π/3   (:data:`ALIAS_MARGIN`):

the aliased mode is then nearer to the link modes it must be separated from than to the
origin where a fast design puts it. Measured (the per-joint design, two-link arm at
q = (0.3, 0.5), T = 5 ms, constant σ on both joints): stable for ωT/π ≤ 1.64 and
≥ 2.32, unstable (spectral radius 1.45–3.2) for 1.75 ≤ ωT/π ≤ 2.15; at the second alias
stable at 3.39, unstable from 3.67: every failure lies inside the margin
(|ωT − 2π| < π/3 is 1.67 < ωT/π < 2.33). The pair's own meeting at ωT = πj (z₊ = z₋ on the
negative axis) is also pathological in theory but measured harmless for both designs
(σ = 26 and 234 N m/rad at T = 5 ms, ωT/π = 0.999 and 2.997: designed rates kept), so it
is not refused. A design that does not have to move the aliased mode tolerates the
alias: the discrete LQR with prescribed degree of stability α
(:class:`~vsc.control.coupled_sampled_data.CoupledSampledDataController`) needs only
(e^{αT} Φ, e^{αT} Γ) stabilizable, so an aliased mode that decays faster than α by itself
(ζω > α) costs it nothing (two-link arm at T = 5 ms: every σ in 26..400 N m/rad keeps
−35 s⁻¹ with α = 30).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from vsc.exceptions import ParameterError, SamplingAliasWarning, format_periods

__all__ = ["ALIAS_MARGIN", "ElasticModes", "SamplingReport", "check_sampling",
           "compute_elastic_modes", "sampling_report"]

#: Half-width [rad] of the refused neighbourhood of ωT = 2πj: |e^{jωT} − 1| < 1.
ALIAS_MARGIN = math.pi / 3

#: Reference samples of :func:`sampling_report`: one every 10 ms, between 101 and 4001.
SAMPLE_SPACING = 0.01
MIN_SAMPLES = 101
MAX_SAMPLES = 4001

#: Highest alias index j reported in the periods that work.
MAX_HARMONIC = 20


@dataclass(frozen=True)
class ElasticModes:
    """The elastic modes of the chain at a stack of reference points, one per joint.

    Attributes:
        frequencies: ω ``(m, n)`` [rad/s], column i the mode assigned to joint i.
        decay_rates: Their first-order decay rates ζω ``(m, n)`` [1/s].
        stiffness: σ_d ``(m, n)`` [N m/rad] at the points.
        shares: The share of each mode's spring energy in its joint's spring ``(m, n)``.
    """

    frequencies: np.ndarray
    decay_rates: np.ndarray
    stiffness: np.ndarray
    shares: np.ndarray

    def __post_init__(self) -> None:
        shape = np.shape(self.frequencies)
        for name in ("decay_rates", "stiffness", "shares"):
            if np.shape(getattr(self, name)) != shape:
                raise ParameterError(name, np.shape(getattr(self, name)),
                                     f"the shape of frequencies {shape}")


def compute_elastic_modes(plant: Any, q: np.ndarray, sigma: np.ndarray) -> ElasticModes:
    """The n elastic modes of the chain at each row (q, σ) (see the module doc).

    Args:
        plant: A :class:`vsc.model.VariableStiffnessArm` (M(q), c B, c D_m, D_l).
        q: Link positions ``(m, n)`` or ``(n,)`` [rad].
        sigma: Joint stiffness σ = ∂φ/∂δ at those points ``(m, n)`` or ``(n,)`` [N m/rad],
            > 0.

    Returns:
        The modes, each assigned to the joint whose spring holds most of its energy.

    Raises:
        ParameterError: If the shapes differ from ``(m, n)`` or a σ is not > 0.
    """
    from scipy.optimize import linear_sum_assignment

    n = int(plant.n)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    sigma = np.atleast_2d(np.asarray(sigma, dtype=float))
    if q.ndim != 2 or q.shape[1] != n or sigma.shape != q.shape:
        raise ParameterError("q, sigma", (q.shape, sigma.shape), f"two (m, {n}) arrays")
    if not np.all(np.isfinite(sigma) & (sigma > 0.0)):
        raise ParameterError("sigma", sigma.tolist(), "joint stiffness > 0 [N m/rad]")
    c = plant.stiffness.inertia_factors(n)  # per joint (a mixed arm)
    params = plant.params
    inv_c = 1.0 / (c * np.broadcast_to(np.asarray(params.motor_inertia, float), (n,)))
    dm = c * np.broadcast_to(np.asarray(params.motor_damping, float), (n,))
    dl = np.broadcast_to(np.asarray(params.link_damping, float), (n,))
    m = q.shape[0]
    model, data = plant.model, plant.model.createData()
    M = np.empty((m, n, n))
    for r in range(m):  # pin.crba fills the upper triangle (as RigidBodyDynamics.mass_matrix)
        M[r] = pin.crba(model, data, np.ascontiguousarray(q[r]))
    M = np.triu(M) + np.swapaxes(np.triu(M, 1), 1, 2)
    Minv = np.linalg.inv(M)
    Minv = 0.5 * (Minv + np.swapaxes(Minv, 1, 2))
    root = np.sqrt(sigma)  # (m, n)
    S = root[:, :, None] * (Minv + np.diag(inv_c)) * root[:, None, :]
    w2, Y = np.linalg.eigh(S)  # Y[r, i, k]: joint i's component of mode k
    energy = Y ** 2  # joint i's share of mode k's spring energy
    F = root[:, :, None] * Y  # f = Σ δ = Σ^{1/2} y, one column per mode
    a = Minv @ F
    b = inv_c[None, :, None] * F
    num = (np.einsum("rik,i,rik->rk", a, dl, a) + np.einsum("rik,i,rik->rk", b, dm, b))
    den = np.einsum("rik,rik->rk", F, a) + np.einsum("rik,rik->rk", F, b)
    rates = 0.5 * num / den
    freq = np.empty((m, n))
    decay = np.empty((m, n))
    share = np.empty((m, n))
    for r in range(m):
        joints, modes = linear_sum_assignment(-energy[r])
        freq[r, joints] = np.sqrt(np.maximum(w2[r, modes], 0.0))
        decay[r, joints] = rates[r, modes]
        share[r, joints] = energy[r, joints, modes]
    return ElasticModes(freq, decay, sigma.copy(), share)


def alias_distance(phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance [rad] of ωT from the nearest 2πj (j ≥ 1) and that j.

    Args:
        phase: ωT values [rad] (≥ 0).

    Returns:
        ``(distance, j)``, same shape as ``phase``.
    """
    phase = np.asarray(phase, dtype=float)
    j = np.maximum(np.rint(phase / (2.0 * math.pi)), 1.0)
    return np.abs(phase - 2.0 * math.pi * j), j.astype(int)


def _working_periods(bands: list[tuple[float, float]]) -> tuple[tuple[float, float], ...]:
    """The periods [s] (intervals (lo, hi), lo = 0 first) keeping every band outside the margin.

    A band [a, b] of ω [rad/s] stays out of every (2πj − μ, 2πj + μ) iff
    T ≤ (2π − μ)/b, or (2πj + μ)/a ≤ T ≤ (2π(j + 1) − μ)/b for some j ≥ 1.
    """
    mu = ALIAS_MARGIN
    windows: list[tuple[float, float]] = [(0.0, math.inf)]
    for a, b in bands:
        allowed = [(0.0, (2.0 * math.pi - mu) / b)]
        for j in range(1, MAX_HARMONIC + 1):
            lo, hi = (2.0 * math.pi * j + mu) / a, (2.0 * math.pi * (j + 1) - mu) / b
            if lo > hi:  # the windows only shrink with j
                break
            allowed.append((lo, hi))
        windows = [(max(w0, a0), min(w1, a1)) for w0, w1 in windows for a0, a1 in allowed
                   if max(w0, a0) < min(w1, a1)]
    return tuple(windows)


@dataclass(frozen=True)
class SamplingReport:
    """The elastic modes over a run's references and what the period T does to them.

    Attributes:
        control_period: T [s].
        joint_names: The joints, in q order.
        frequency_band: ``(n, 2)`` min and max ω of each joint's elastic mode [rad/s].
        stiffness_band: ``(n, 2)`` min and max σ_d of each joint [N m/rad].
        decay_band: ``(n, 2)`` min and max decay rate ζω of each joint's mode [1/s].
        pathological_periods: Per joint, the intervals of T [s] over which ωT = 2πj
            for some ω of its band, j = 1.. (``(2πj/ω_max, 2πj/ω_min)``, the first
            three).
        aliased: Per joint, whether ωT is within :data:`ALIAS_MARGIN` of a 2πj at some
            reference point (and, with ``tolerated_decay``, the mode decays slower).
        aliased_stiffness: ``(n, 2)`` the σ_d band of the aliasing points [N m/rad] (NaN
            where none).
        aliased_frequency: ``(n, 2)`` their ω band [rad/s] (NaN where none).
        harmonic: Per joint, the alias index j of the aliasing points (0 where none).
        working_periods: The periods T [s] keeping every counted mode out of the margin:
            intervals ``(lo, hi)``, the first ``(0, hi)``.
        tolerated_decay: A mode decaying faster than this [1/s] by itself is not counted
            (None: every mode counts).
    """

    control_period: float
    joint_names: tuple[str, ...]
    frequency_band: np.ndarray
    stiffness_band: np.ndarray
    decay_band: np.ndarray
    pathological_periods: tuple[tuple[tuple[float, float], ...], ...]
    aliased: np.ndarray
    aliased_stiffness: np.ndarray
    aliased_frequency: np.ndarray
    harmonic: np.ndarray
    working_periods: tuple[tuple[float, float], ...]
    tolerated_decay: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_period) and self.control_period > 0.0):
            raise ParameterError("control_period", self.control_period, "a period > 0 [s]")
        n = len(self.joint_names)
        for name in ("frequency_band", "stiffness_band", "decay_band", "aliased_stiffness",
                     "aliased_frequency"):
            if np.shape(getattr(self, name)) != (n, 2):
                raise ParameterError(name, np.shape(getattr(self, name)), f"({n}, 2)")

    @property
    def aliases(self) -> bool:
        """Whether T is within the margin of an alias for some joint."""
        return bool(np.any(self.aliased))

    def first_aliased(self) -> int | None:
        """The first aliasing joint's index, or None."""
        found = np.flatnonzero(self.aliased)
        return int(found[0]) if found.size else None

    def describe_periods(self) -> str:
        """The periods that work, as text (:func:`format_periods`)."""
        return format_periods(self.working_periods)


def _values(ref: Any, times: np.ndarray) -> np.ndarray:
    """The reference's values ``(m, n)`` at the times (its own ``evaluate``)."""
    return np.array([np.asarray(ref.evaluate(float(t), 0), dtype=float)[0] for t in times])


def sample_times(t0: float, duration: float, samples: int | None = None) -> np.ndarray:
    """The reference points [s] of the check: t0 .. t0 + duration, evenly spaced.

    Default count: one every :data:`SAMPLE_SPACING` s, within [:data:`MIN_SAMPLES`,
    :data:`MAX_SAMPLES`].
    """
    if samples is None:
        samples = int(min(MAX_SAMPLES, max(MIN_SAMPLES,
                                           math.ceil(float(duration) / SAMPLE_SPACING) + 1)))
    return np.linspace(float(t0), float(t0) + float(duration), int(samples))


def sampling_report(plant: Any, q_ref: Any, k_ref: Any, t0: float, duration: float,
                    control_period: float, tolerated_decay: float | None = None,
                    samples: int | None = None) -> SamplingReport:
    """The elastic modes along the references and whether T aliases them (module doc).

    Args:
        plant: The model the controller is designed on
            (:class:`vsc.model.VariableStiffnessArm`).
        q_ref: Desired link positions q_d(t) [rad] (a :mod:`vsc.references` reference).
        k_ref: Desired joint stiffness σ_d(t) [N m/rad].
        t0: Start [s].
        duration: Length of the run [s], > 0.
        control_period: The hold interval T [s], > 0.
        tolerated_decay: Modes decaying by themselves faster than this [1/s] are not
            counted (a design that need not move them, e.g. the LQR's α); None: all.
        samples: Reference points (default one every :data:`SAMPLE_SPACING` s, within
            [:data:`MIN_SAMPLES`, :data:`MAX_SAMPLES`]), t0 and t0 + duration included.

    Returns:
        The :class:`SamplingReport`.

    Raises:
        ParameterError: For a non-positive duration or period, or samples < 2.
    """
    T = float(control_period)
    if not (math.isfinite(T) and T > 0.0):
        raise ParameterError("control_period", control_period, "a finite period > 0 [s]")
    length = float(duration)
    if not (math.isfinite(length) and length > 0.0):
        raise ParameterError("duration", duration, "a finite duration > 0 [s]")
    if samples is not None and (isinstance(samples, bool) or int(samples) != samples
                                or samples < 2):
        raise ParameterError("samples", samples, "an integer >= 2")
    times = sample_times(t0, length, samples)
    return _report(plant, _values(q_ref, times), _values(k_ref, times), T, tolerated_decay)


def _report(plant: Any, q: np.ndarray, sigma: np.ndarray, T: float,
            tolerated_decay: float | None) -> SamplingReport:
    """:func:`sampling_report` from the sampled references q, σ_d ``(m, n)``."""
    n = int(plant.n)
    modes = compute_elastic_modes(plant, q, sigma)
    w, s, d = modes.frequencies, modes.stiffness, modes.decay_rates
    counted = (np.ones_like(w, dtype=bool) if tolerated_decay is None
               else d <= float(tolerated_decay))
    distance, j = alias_distance(w * T)
    hit = counted & (distance < ALIAS_MARGIN)
    nan2 = np.full((n, 2), np.nan)
    al_s, al_w = nan2.copy(), nan2.copy()
    harmonic = np.zeros(n, dtype=int)
    bands, patho = [], []
    for i in range(n):
        if hit[:, i].any():
            al_s[i] = s[hit[:, i], i].min(), s[hit[:, i], i].max()
            al_w[i] = w[hit[:, i], i].min(), w[hit[:, i], i].max()
            harmonic[i] = int(np.min(j[hit[:, i], i]))
        lo, hi = float(w[:, i].min()), float(w[:, i].max())
        patho.append(tuple((2.0 * math.pi * k / hi, 2.0 * math.pi * k / lo)
                           for k in range(1, 4)))
        if counted[:, i].any():
            bands.append((float(w[counted[:, i], i].min()), float(w[counted[:, i], i].max())))
    names = tuple(str(v) for v in (getattr(plant, "joint_names", ()) or range(n)))
    return SamplingReport(
        control_period=T, joint_names=names,
        frequency_band=np.column_stack([w.min(0), w.max(0)]),
        stiffness_band=np.column_stack([s.min(0), s.max(0)]),
        decay_band=np.column_stack([d.min(0), d.max(0)]),
        pathological_periods=tuple(patho), aliased=hit.any(axis=0),
        aliased_stiffness=al_s, aliased_frequency=al_w, harmonic=harmonic,
        working_periods=_working_periods(bands),
        tolerated_decay=None if tolerated_decay is None else float(tolerated_decay))


def check_sampling(plant: Any, controller: Any, mode: str, control_period: float,
                   t0: float, duration: float,
                   evaluate: Callable[[Any, np.ndarray], np.ndarray] | None = None
                   ) -> SamplingAliasWarning | None:
    """The pre-flight of a sampled run (called by :func:`vsc.simulation.simulate`).

    A controller designed on the exact ZOH model (``zoh_design = True``: both sampled-data
    designs) is refused at a period that aliases a mode it must move; for a continuous law
    held by the hold (``dynamic_fl``, ``static_fl``, ``motor_pd``, a user's law) a
    :class:`~vsc.exceptions.SamplingAliasWarning` is returned, which ``simulate`` emits
    once its other checks passed, and the law runs: its gains are fixed, nothing in it
    blows up at the alias, and whether the held loop survives is what a study like
    ``control_rate`` measures. Skipped outside sampled mode and for a controller without
    ``q_ref`` and ``k_ref`` references.

    Args:
        plant: The simulated plant (the controller's model ``controller.plant`` is used
            when it has one: the design's modes).
        controller: The controller.
        mode: The simulation mode.
        control_period: T [s].
        t0: Start [s].
        duration: Run length [s].
        evaluate: ``(reference, times) -> values (m, n)`` (default: the reference's own
            ``evaluate`` time by time; ``simulate`` passes its vectorized grid evaluator).

    Returns:
        The :class:`~vsc.exceptions.SamplingAliasWarning` to emit, or None (no alias,
        or skipped).

    Raises:
        SamplingAliasError: For a ZOH design at an aliasing period (the joint, the σ_d
            band that aliases and the periods that work).
    """
    from vsc.exceptions import SamplingAliasError

    q_ref, k_ref = getattr(controller, "q_ref", None), getattr(controller, "k_ref", None)
    if mode != "sampled" or q_ref is None or k_ref is None:
        return None
    model = getattr(controller, "plant", None) or plant
    if getattr(model, "model", None) is None or getattr(model, "params", None) is None:
        return None
    zoh = bool(getattr(controller, "zoh_design", False))
    tolerated = getattr(controller, "tolerated_decay", None) if zoh else None
    bounds = getattr(model, "stiffness_bounds", None)
    if bounds is None:
        return None
    times = sample_times(t0, duration)
    count = times.size
    evaluate = evaluate or _values
    q, sigma = evaluate(q_ref, times), evaluate(k_ref, times)
    n = int(model.n)
    low, high = (np.broadcast_to(np.asarray(b, dtype=float), (n,)) for b in bounds())
    if (q.shape != (count, n) or sigma.shape != (count, n) or not np.all(np.isfinite(q))
            or not np.all((sigma >= low) & (sigma <= high) & (sigma > 0.0))):
        return None  # the run's own checks report wrong shapes or σ_d out of range
    report = _report(model, q, sigma, float(control_period), tolerated)
    i = report.first_aliased()
    if i is None:
        return None
    args = (getattr(controller, "name", type(controller).__name__), report.control_period,
            report.joint_names[i], tuple(report.aliased_stiffness[i]),
            tuple(report.aliased_frequency[i]), int(report.harmonic[i]),
            report.working_periods)
    if zoh:
        raise SamplingAliasError(*args)
    return SamplingAliasWarning(*args)
