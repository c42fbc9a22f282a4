"""A small text progress bar for long simulations (written to stderr)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """A one-line progress bar over simulated time, redrawn at most ``rate`` times a second.

    Example line: ``vsc [##########----------]  50.0% t = 1.000/2.000 s, 0.8 s, eta 0.8 s``.

    Args:
        t0: Start of the simulated span in [s].
        t_final: End of the simulated span in [s].
        stream: Where to write; ``sys.stderr`` (looked up at construction) by default.
        width: Number of characters of the bar.
        rate: Largest number of redraws per wall-clock second.
        label: Text in front of the bar.
    """

    def __init__(self, t0: float, t_final: float, stream: TextIO | None = None,
                 width: int = 30, rate: float = 10.0, label: str = "vsc"):
        self.t0 = float(t0)
        self.span = max(float(t_final) - self.t0, 1e-300)
        self.stream = sys.stderr if stream is None else stream
        self.width = int(width)
        self.min_interval = 1.0 / float(rate)
        self.label = label
        self._start = time.perf_counter()
        self._last = -float("inf")
        self._closed = False

    def update(self, t: float) -> None:
        """Redraw for simulated time ``t`` [s] if the last redraw is old enough."""
        now = time.perf_counter()
        if now - self._last < self.min_interval:
            return
        self._last = now
        self._draw(t, now)

    def close(self, t: float | None = None) -> None:
        """Draw the final state (simulated time ``t`` [s], the end by default) and a newline."""
        if self._closed:
            return
        self._closed = True
        self._draw(self.t0 + self.span if t is None else t, time.perf_counter())
        self.stream.write("\n")
        self.stream.flush()

    def abort(self) -> None:
        """End the line after a failure, leaving the last drawn state as it was."""
        if self._closed:
            return
        self._closed = True
        self.stream.write("\n")
        self.stream.flush()

    def _draw(self, t: float, now: float) -> None:
        fraction = min(max((t - self.t0) / self.span, 0.0), 1.0)
        filled = int(round(fraction * self.width))
        elapsed = now - self._start
        if fraction > 0.0:
            eta = f"eta {elapsed * (1.0 - fraction) / fraction:.1f} s"
        else:
            eta = "eta ?"
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(
            f"\r{self.label} [{bar}] {100.0 * fraction:5.1f}% "
            f"t = {t:.3f}/{self.t0 + self.span:.3f} s, {elapsed:.1f} s, {eta}")
        self.stream.flush()
