"""What the controller sees: encoders, a noisy stiffness sensor, estimated velocities, delay.

Sampled mode only (the controller reads its sensors at the control instants t_j). The
plant integrates the true state; the controller is evaluated at the *measured* one:

- ``q`` and ``θ`` are quantised by encoders of ``encoder_counts`` counts per revolution:
  ``round(p / Δ) Δ``, Δ = 2π/counts [rad] (rounding half up, ``floor(p/Δ + 1/2)``).
- the stiffness slot ``s`` of the state (``x[4n:5n]``; = k for the linear ``direct`` and
  ``preload`` models) gets Gaussian noise of standard deviation ``stiffness_noise``
  [N m/rad]. For antagonistic joints ``s`` is the common-mode (co-contraction)
  coordinate of the two motors, so the noise perturbs that coordinate, in its own units
  (not σ directly; σ = f(s) g′(δ) then moves by f′(s) g′(δ) times it).
- velocities: ``velocity = "true"`` passes q̇, θ̇, ṡ through; ``"none"`` gives the
  controller no velocities at all (NaN in their slots: only a controller with its own
  observer, ``observes_velocities``, accepts it; :mod:`vsc.control.observer`);
  ``"difference"`` estimates
  each from the measured positions (q, θ quantised, s noisy) by a backward difference
  ``(p_j − p_{j−1})/(t_j − t_{j−1})`` through a first-order low-pass of cut-off
  ``velocity_filter`` ω_c [rad/s], discretised exactly for a held input:
  ``v_j = a v_{j−1} + (1 − a) (p_j − p_{j−1})/Δt``, ``a = exp(−ω_c Δt)`` (ω_c = inf:
  the raw difference). The estimator starts at the initial state's true velocities.
- ``delay`` whole control periods: the input computed from the measurement at t_j is
  applied over [t_{j+d}, t_{j+d+1}); before t_d the input computed at t_0 is held.
- ``seed``: the noise is drawn from ``numpy.random.default_rng(seed)``, n normals per
  control instant in order; the compiled loop draws the same numbers in Python before
  each chunk, so both backends see the same noise and agree.

The measurement law is written once, :func:`measure` (and :func:`delay_input`); the
compiled loop runs the same functions under numba (:data:`nb_measure`,
:data:`nb_delay_input`). ``meta["sensing"]`` records the settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.exceptions import ParameterError

__all__ = ["ENCODER_COUNTS_REASON", "MIN_ENCODER_COUNTS", "SENSING_KEYS",
           "VELOCITY_CODES", "VELOCITY_ESTIMATORS", "SensingSettings", "check_delay",
           "delay_input", "measure", "sensing_arrays", "sensing_settings"]

#: Keys of :class:`SensingSettings` (and of a scenario's ``[sensing]`` table).
SENSING_KEYS: tuple[str, ...] = ("encoder_counts", "stiffness_noise", "velocity",
                                 "velocity_filter", "delay", "seed")
#: The velocity estimators.
VELOCITY_ESTIMATORS: tuple[str, ...] = ("true", "difference", "none")
#: The code of each estimator in :meth:`SensingSettings.array` (its third entry).
VELOCITY_CODES: dict[str, float] = {"true": 0.0, "difference": 1.0, "none": 2.0}
#: Fewest encoder counts per revolution: 256 counts are a quantum 2π/256 ≈ 0.025 rad
#: (1.4°). A coarser encoder measures steps larger than the position errors the laws
#: track (1e-3 rad and below) and a sizeable fraction of the motions themselves (tenths
#: of a radian), so such a run shows the quantisation, not the controller.
MIN_ENCODER_COUNTS: int = 256
#: Why :data:`MIN_ENCODER_COUNTS` (for the error messages).
ENCODER_COUNTS_REASON: str = (
    f"an integer >= {MIN_ENCODER_COUNTS} counts per revolution, or none (exact positions): "
    f"below it the quantum 2π/counts exceeds {2 * math.pi / MIN_ENCODER_COUNTS:.3g} rad, "
    "coarser than the tracking errors (1e-3 rad and below) and a sizeable part of the "
    "motions, so the run would show the quantisation, not the controller")


@dataclass(frozen=True)
class SensingSettings:
    """The sensors of a sampled-mode run (defaults: ideal, the true state).

    Attributes:
        encoder_counts: Counts per revolution of the q and θ encoders (int >=
            :data:`MIN_ENCODER_COUNTS`), or None for exact positions.
        stiffness_noise: Standard deviation of the noise on the measured s [N m/rad for
            linear springs; the units of s], >= 0.
        velocity: ``"true"``, ``"difference"`` (filtered backward difference) or
            ``"none"`` (positions only: the controller's observer estimates the rest).
        velocity_filter: Cut-off ω_c of the difference's low-pass [rad/s], > 0
            (inf: none).
        delay: Computation delay in whole control periods, int >= 0.
        seed: Seed of the noise generator (int >= 0).

    Raises:
        ParameterError: If a value is out of its range.
    """

    encoder_counts: int | None = None
    stiffness_noise: float = 0.0
    velocity: str = "true"
    velocity_filter: float = math.inf
    delay: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        counts = self.encoder_counts
        if counts is not None and (isinstance(counts, bool) or int(counts) != counts
                                   or counts < MIN_ENCODER_COUNTS):
            raise ParameterError("encoder_counts", counts, ENCODER_COUNTS_REASON)
        noise = float(self.stiffness_noise)
        if not (math.isfinite(noise) and noise >= 0.0):
            raise ParameterError("stiffness_noise", self.stiffness_noise, "a finite number "
                                 ">= 0 (standard deviation)")
        if self.velocity not in VELOCITY_ESTIMATORS:
            raise ParameterError("velocity", self.velocity, f"one of {list(VELOCITY_ESTIMATORS)}")
        cutoff = float(self.velocity_filter)
        if not cutoff > 0.0:
            raise ParameterError("velocity_filter", self.velocity_filter, "a cut-off > 0 "
                                 "[rad/s] (inf: no filter)")
        for name in ("delay", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ParameterError(name, value, "an integer >= 0")
        object.__setattr__(self, "encoder_counts", None if counts is None else int(counts))
        object.__setattr__(self, "stiffness_noise", noise)
        object.__setattr__(self, "velocity_filter", cutoff)
        object.__setattr__(self, "delay", int(self.delay))
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def quantum(self) -> float:
        """Encoder resolution Δ = 2π/counts [rad] (0: exact)."""
        return 0.0 if self.encoder_counts is None else 2.0 * math.pi / self.encoder_counts

    @property
    def ideal(self) -> bool:
        """Whether the controller sees the true state, undelayed."""
        return (self.encoder_counts is None and self.stiffness_noise == 0.0
                and self.velocity == "true" and self.delay == 0)

    def array(self) -> np.ndarray:
        """The measurement constants ``[Δ, noise std, velocity code, ω_c]``.

        The code is the estimator's :data:`VELOCITY_CODES` entry.
        """
        return np.array([self.quantum, self.stiffness_noise, VELOCITY_CODES[self.velocity],
                         self.velocity_filter])

    def describe(self) -> dict[str, Any]:
        """The settings as a JSON-able dict (``meta["sensing"]``)."""
        return {"encoder_counts": self.encoder_counts, "quantum": self.quantum,
                "stiffness_noise": self.stiffness_noise, "velocity": self.velocity,
                "velocity_filter": (None if math.isinf(self.velocity_filter)
                                    else self.velocity_filter),
                "velocity_estimator": {
                    "true": "true velocities",
                    "difference": "backward difference of the measured positions through "
                                  "a first-order low-pass",
                    "none": "none measured (NaN): the controller's own observer"}[
                        self.velocity],
                "delay": self.delay, "seed": self.seed}


def sensing_settings(value: Any) -> SensingSettings | None:
    """A :class:`SensingSettings` from None, itself or a dict of its keys.

    Raises:
        ParameterError: If a key is unknown or a value invalid.
    """
    if value is None or isinstance(value, SensingSettings):
        return value
    if not isinstance(value, dict):
        raise ParameterError("sensing", value, "None, a SensingSettings or a dict with keys "
                             f"{list(SENSING_KEYS)}")
    unknown = sorted(set(value) - set(SENSING_KEYS))
    if unknown:
        raise ParameterError("sensing", unknown, f"keys of {list(SENSING_KEYS)}")
    return SensingSettings(**value)


def check_delay(sensing: SensingSettings | None, duration: float,
                control_period: float) -> None:
    """Refuse a delay of as many control periods as the run has, or more.

    Args:
        sensing: The settings (None: ideal).
        duration: Simulated time in [s].
        control_period: The hold interval T in [s].

    Raises:
        ParameterError: Named ``sensing.delay``, with the valid range.
    """
    if sensing is None or sensing.delay == 0:
        return
    periods = max(1, math.ceil(duration / control_period - 1e-9))
    if sensing.delay >= periods:
        raise ParameterError("sensing.delay", sensing.delay, (
            f"an integer in [0, {periods - 1}] control periods for this {duration:.6g} s run "
            f"of {periods} periods of {control_period:.6g} s: with a longer delay no input "
            "computed from a measurement is ever applied (the whole run holds the first "
            "input)"))


def sensing_arrays(sensing: SensingSettings | None, n: int, points: int) -> tuple:
    """The loops' sensing arrays ``(sense, noise, estimate, delay_u, delay_sat, counter)``.

    Args:
        sensing: The settings (None: ideal).
        n: Number of joints.
        points: Rows of the (zero) noise table.

    Returns:
        :meth:`SensingSettings.array`, zeros ``(points, n)``, the estimator state
        ``(6n + 1,)`` (its last entry the previous instant's time), the delay buffers
        ``(d + 1, 2n)`` (float, bool) and the instant counter ``(1,)`` int64.
    """
    sensing = SensingSettings() if sensing is None else sensing
    slots = sensing.delay + 1
    return (sensing.array(), np.zeros((points, n)), np.zeros(6 * n + 1),
            np.zeros((slots, 2 * n)), np.zeros((slots, 2 * n), dtype=np.bool_),
            np.zeros(1, dtype=np.int64))


def measure(x, sense, noise, estimate, dt, initialize, measured):  # pragma: no cover - njit too
    """The measured state the controller sees at a control instant (written in ``measured``).

    Plain loops: the same function runs in Python and under numba (:data:`nb_measure`).

    Args:
        x: True state ``(6n,)``.
        sense: :meth:`SensingSettings.array` ``(4,)``.
        noise: Standard normal draws ``(n,)`` of this instant.
        estimate: ``(6n,)``, updated: the previous measured positions [q, θ, s] and
            velocity estimates [q̇, θ̇, ṡ].
        dt: Time since the previous control instant [s] (unused when ``initialize``).
        initialize: Whether this is the first instant (velocity estimates start at the
            true ones).
        measured: Output ``(6n,)``.
    """
    n = x.shape[0] // 6
    quantum = sense[0]
    std = sense[1]
    difference = sense[2] == 1.0
    unmeasured = sense[2] == 2.0
    a = 0.0
    if difference and not initialize:
        a = math.exp(-sense[3] * dt)
    for k in range(3):
        for i in range(n):
            p = x[2 * k * n + i]
            v = x[(2 * k + 1) * n + i]
            if k < 2:
                if quantum > 0.0:
                    p = math.floor(p / quantum + 0.5) * quantum
            else:
                p = p + std * noise[i]
            if difference:
                if not initialize:
                    raw = (p - estimate[k * n + i]) / dt
                    v = a * estimate[3 * n + k * n + i] + (1.0 - a) * raw
            elif unmeasured:
                v = math.nan
            estimate[k * n + i] = p
            estimate[3 * n + k * n + i] = v
            measured[2 * k * n + i] = p
            measured[(2 * k + 1) * n + i] = v


def delay_input(buffer, flag_buffer, count, u, saturated):  # pragma: no cover - njit too
    """Push the input computed at control instant ``count``, overwrite u with the applied one.

    ``buffer`` ``(d + 1, 2n)`` and ``flag_buffer`` (bool, same shape) hold the last d + 1
    computed inputs and their saturation flags (d the delay); ``u``/``saturated`` become
    those computed d instants ago (the first one while fewer exist).
    """
    slots = buffer.shape[0]
    slot = count % slots
    for e in range(u.shape[0]):
        buffer[slot, e] = u[e]
        flag_buffer[slot, e] = saturated[e]
    source = 0 if count < slots - 1 else (count - (slots - 1)) % slots
    for e in range(u.shape[0]):
        u[e] = buffer[source, e]
        saturated[e] = flag_buffer[source, e]


# the compiled loop's forms of the same functions (numba is a dependency of vsc)
#: :func:`measure` under numba (inlined by the compiled sampled loop).
nb_measure = njit(cache=True, error_model="numpy")(measure)
#: :func:`delay_input` under numba.
nb_delay_input = njit(cache=True, error_model="numpy")(delay_input)
