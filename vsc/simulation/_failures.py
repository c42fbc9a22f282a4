"""The errors a simulation stops with, shared by the Python loop and the compiled one.

Both :mod:`vsc.simulation.simulate` and :mod:`vsc.simulation.compiled` import this module,
so neither imports the other for them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vsc.exceptions import StiffnessRangeError

#: A logged joint stiffness may leave the plant's range by this fraction of the range's
#: width before the run stops with StiffnessRangeError (round-off of a reference that
#: touches a bound).
RANGE_SLACK: float = 1e-9


def annotate_time(exc: BaseException, t: float) -> None:
    """Give ``exc`` the simulation time: its ``time`` attribute if None, and a note."""
    if getattr(exc, "_vsc_time_noted", False):
        return
    if hasattr(exc, "time") and exc.time is None:
        try:
            exc.time = float(t)
        except AttributeError:
            pass
    if hasattr(exc, "add_note"):
        exc.add_note(f"(raised during vsc.simulate at t = {t:.9g} s)")
    try:
        exc._vsc_time_noted = True
    except AttributeError:
        pass


def stiffness_range_error(plant: Any, bounds: tuple[np.ndarray, np.ndarray],
                          t: np.ndarray, sigma: np.ndarray,
                          states: np.ndarray) -> BaseException | None:
    """The StiffnessRangeError of the first logged sample whose σ leaves ``bounds``, or None.

    Args:
        plant: The simulated plant (for the joint names).
        bounds: ``(low, high)`` ``(n,)`` in [N m/rad] (``plant.stiffness_bounds()``).
        t: Sample times ``(R,)`` in [s].
        sigma: Logged joint stiffness ``(R, n)`` in [N m/rad].
        states: Logged states ``(R, 6n)``.

    Returns:
        The error (time, joint, value, range and state; annotated with the time) or None.
    """
    low, high = bounds
    slack = RANGE_SLACK * (high - low)
    out = ~(sigma > 0.0) | (sigma < low - slack) | (sigma > high + slack)
    rigid = getattr(plant, "rigid", None)
    if rigid is not None and np.any(rigid):  # a rigid joint's σ is NaN: it has none
        out &= ~np.asarray(rigid, dtype=bool)
    if not out.any():
        return None
    row, joint = (int(v) for v in np.argwhere(out)[0])
    names = getattr(plant, "joint_names", None)
    name = names[joint] if names is not None else joint
    exc = StiffnessRangeError(name, sigma[row, joint], low[joint], high[joint],
                              time=float(t[row]), x=states[row])
    annotate_time(exc, float(t[row]))
    return exc


def nonfinite_input_reason(entries: Any) -> str:
    """Why a run stops when the law's output is not finite at a finite state (both backends)."""
    return (f"the controller output u is non-finite (entries {list(map(int, entries))}) at "
            "this finite state: the closed loop has diverged, or the law is singular here")
