"""The errors a simulation stops with, shared by the Python loop and the compiled one.

Both :mod:`vsc.simulation.simulate` and :mod:`vsc.simulation.compiled` import this module,
so neither imports the other for them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vsc.control._status_errors import annotate_time as annotate_time  # re-exported
from vsc.control._status_errors import nonfinite_input_error as nonfinite_input_error
from vsc.control._status_errors import nonfinite_input_reason as nonfinite_input_reason
from vsc.control._status_errors import nonfinite_law_reason as nonfinite_law_reason
from vsc.control._status_errors import nonfinite_state_reason as nonfinite_state_reason
from vsc.exceptions import StiffnessRangeError

#: A logged joint stiffness may leave the plant's range by this fraction of the range's
#: width before the run stops with StiffnessRangeError (round-off of a reference that
#: touches a bound).
RANGE_SLACK: float = 1e-9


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


