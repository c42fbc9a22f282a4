"""What identification reads from a run: the exact logged states, or encoder positions.

A results file logs the plant's true state. ``"state"`` signals use it as it is: the
positions and velocities q, q̇, θ, θ̇, s, ṡ of every sample (a noise-free run, or a test
bench with perfect sensors). ``"encoders"`` signals use only what a real arm measures:
q and θ rounded to the encoder quantum Δ = 2π/counts (the same rounding as
:mod:`vsc.simulation.sensing`), the stiffness slot s, and the command τ, u_k; positions are
smoothed and velocities estimated from them by one Savitzky–Golay filter (a cubic fitted
to 2m + 1 samples), so no logged velocity is used.

The run's input must be known on every interval: in sampled mode the logged τ, u_k at a
sample is the input held until the next one (the sample period must equal the control
period); in continuous mode the input is a smooth function sampled at the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsc.exceptions import IdentificationError

__all__ = ["SIGNAL_SOURCES", "Signals", "run_signals"]

#: The signal sources :func:`run_signals` knows.
SIGNAL_SOURCES: tuple[str, ...] = ("auto", "state", "encoders")

#: Default half-width m of the Savitzky–Golay window of encoder signals [samples].
SMOOTHING_HALF_WIDTH: int = 10


@dataclass(frozen=True, eq=False)
class Signals:
    """The sampled signals of a run, each ``(N, n)`` but ``t`` ``(N,)``.

    Attributes:
        t: Sample times [s], uniform with step ``h``.
        h: The sample interval [s].
        q, dq, theta, dtheta, s, ds: Positions and velocities (logged or estimated).
        tau: Motor torque τ [N m]; ``u_k`` the stiffness-side input.
        held: Whether τ, u_k are held over each interval (sampled mode).
        source: ``"state"`` or ``"encoders"``.
        quantum: The encoder quantum Δ [rad] (0 for ``"state"``).
    """

    t: np.ndarray
    h: float
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    s: np.ndarray
    ds: np.ndarray
    tau: np.ndarray
    u_k: np.ndarray
    held: bool
    source: str
    quantum: float

    def derivatives(self, values: np.ndarray, count: int) -> list[np.ndarray]:
        """``[x, ẋ, …]``: ``count`` numerical derivatives of ``values`` (central differences)."""
        out = [values]
        for _ in range(count):
            out.append(np.gradient(out[-1], self.h, axis=0, edge_order=2))
        return out


def _uniform_grid(results: Any, where: str) -> tuple[int, float]:
    """The number of samples on a uniform grid (a last shorter interval is dropped)."""
    t = np.asarray(results.t, dtype=float)
    if t.size < 3:
        raise IdentificationError(where, f"it has {t.size} samples: identification needs a "
                                  "run of many samples")
    steps = np.diff(t)
    h = float(steps[0])
    count = t.size
    if count > 2 and abs(steps[-1] - h) > 1e-9 * h:
        count -= 1  # the run's last, shorter interval
    if not np.all(np.abs(steps[:count - 1] - h) <= 1e-9 * h) or h <= 0.0:
        raise IdentificationError(where, "its samples are not evenly spaced (log with a fixed "
                                  "[simulation] sample_period)")
    return count, h


def run_signals(results: Any, source: str = "auto", encoder_counts: int | None = None,
                half_width: int = SMOOTHING_HALF_WIDTH, where: str = "<results>") -> Signals:
    """The signals identification reads from a run.

    Args:
        results: A :class:`vsc.simulation.Results`.
        source: ``"state"`` (the logged states), ``"encoders"`` (quantised positions,
            velocities estimated) or ``"auto"``: ``"encoders"`` when the run had
            ``[sensing] encoder_counts`` or ``encoder_counts`` is given, else ``"state"``.
        encoder_counts: Counts per revolution to quantise with (default: the run's).
        half_width: m of the 2m + 1 samples of the smoothing filter (encoders).
        where: The file's name, for errors.

    Returns:
        The signals.

    Raises:
        IdentificationError: If the grid is not uniform, the run is too short, the
            input is not known between samples (sampled mode with a sample period other
            than the control period) or ``"encoders"`` has no encoder count.
        ParameterError: If ``source`` is not one of :data:`SIGNAL_SOURCES`.
    """
    from vsc.exceptions import ParameterError

    if source not in SIGNAL_SOURCES:
        raise ParameterError("signals", source, f"one of {list(SIGNAL_SOURCES)}")
    meta = results.meta if isinstance(results.meta, dict) else {}
    count, h = _uniform_grid(results, where)
    control = meta.get("control") or {}
    held = control.get("mode") == "sampled"
    if held:
        period = float(control.get("period", h))
        if abs(period - h) > 1e-9 * h:
            raise IdentificationError(
                where, f"it logs every {h:g} s under a zero-order hold of {period:g} s: the "
                "held input is known on every interval only when the sample period equals "
                "the control period (log with sample_period = control_period)")
    sensing = meta.get("sensing") or {}
    counts = encoder_counts if encoder_counts is not None else sensing.get("encoder_counts")
    if source == "auto":
        source = "encoders" if counts else "state"
    if source == "encoders" and not counts:
        raise IdentificationError(where, "encoder signals need an encoder count: the run had "
                                  "no [sensing] encoder_counts (give encoder_counts)")
    if isinstance(half_width, bool) or int(half_width) != half_width or half_width < 2:
        raise ParameterError("half_width", half_width, "an integer >= 2 [samples]")
    arrays = {name: np.asarray(getattr(results, name), dtype=float)[:count]
              for name in ("q", "dq", "theta", "dtheta", "s", "ds", "tau", "u_k")}
    quantum = 0.0
    if source == "encoders":
        from scipy.signal import savgol_filter

        width = 2 * int(half_width) + 1
        if count < 2 * width:
            raise IdentificationError(where, f"it has {count} samples: encoder signals need "
                                      f"at least {2 * width}")
        quantum = 2.0 * math.pi / int(counts)
        for name, rate in (("q", "dq"), ("theta", "dtheta"), ("s", "ds")):
            raw = arrays[name]
            if name != "s":
                raw = np.floor(raw / quantum + 0.5) * quantum
            arrays[name] = savgol_filter(raw, width, 3, axis=0)
            arrays[rate] = savgol_filter(raw, width, 3, deriv=1, delta=h, axis=0)
    t = np.asarray(results.t, dtype=float)[:count]
    return Signals(t=t, h=h, held=held, source=source, quantum=quantum, **arrays)
