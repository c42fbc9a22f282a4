"""The exceptions the compiled kernels' status codes stand for (both backends raise them).

:func:`kernel_error` is the one table from a code of :mod:`vsc.control._status` to the
exception of the Python classes; :mod:`vsc.simulation.compiled` raises it for its loop, a
controller whose Python call runs a kernel (:class:`vsc.control.SampledDataController`)
for its own. :func:`annotate_time` gives an error the simulation time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from vsc._rk4 import RK4_BOUND, RK4_NONFINITE_STAGE, RK4_NONFINITE_STATE, rk4_failure
from vsc.control._status import (
    BOUND,
    DIVERGED,
    FEEDFORWARD_GAMMA,
    FEEDFORWARD_SINGULAR,
    NONFINITE_INPUT,
    NONFINITE_STAGE,
    SCHEDULE_RANGE,
    STIFFNESS_RANGE,
    UNREACHABLE,
)
from vsc.control.feedforward import GAMMA_ZERO_REASON as _GAMMA_ZERO_REASON
from vsc.control.feedforward import SINGULAR_RATES_REASON as _FF_SINGULAR_REASON
from vsc.control.linearization import SINGULAR_DECOUPLING, SINGULAR_STIFFNESS
from vsc.control.linearization import SINGULAR_REASON as _SINGULAR_REASON
from vsc.control.linearization import SINGULAR_STIFFNESS_REASON as _STIFFNESS_REASON
from vsc.exceptions import (
    ParameterError,
    SimulationDivergedError,
    SingularDecouplingError,
    StiffnessRangeError,
)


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


def nonfinite_input_reason(entries: Any) -> str:
    """Why a run stops when the law's output is not finite at a finite state (both backends)."""
    return (f"the controller output u is non-finite (entries {list(map(int, entries))}) at "
            "this finite state: the closed loop has diverged, or the law is singular here")


def nonfinite_state_reason(entries: Any) -> str:
    """Why the law is not evaluated at a non-finite state (the Python loop's check)."""
    return (f"the state is non-finite at indices {list(map(int, entries))} (an integration "
            "stage overflowed): the closed loop has diverged")


def nonfinite_law_reason(exc: BaseException) -> str:
    """Why a run stops when the law's computation overflows at a finite state."""
    return (f"the controller's computation is non-finite at this finite state ({exc}): the "
            "closed loop has diverged, or the law is singular here")


def nonfinite_input_error(t: float, x: np.ndarray, u: np.ndarray) -> SimulationDivergedError:
    """The divergence of a non-finite law output u at a finite state x (both loops).

    The Python loop raises it when an output is not finite, the compiled loop for its
    status ``NONFINITE_INPUT`` (u evaluated again for the report).

    Args:
        t: The time [s].
        x: The state ``(6n,)``.
        u: The law's output ``(2n,)``.

    Returns:
        The :class:`~vsc.exceptions.SimulationDivergedError` (time, state, the entries).
    """
    bad = np.flatnonzero(~np.isfinite(np.asarray(u, dtype=float)))
    return SimulationDivergedError(t, x, nonfinite_input_reason(bad))


def _annotated(exc: BaseException, t: float) -> BaseException:
    annotate_time(exc, t)
    return exc


def kernel_error(setup: Any, plant: Any, status: int, t: float, h: float,
                 x: np.ndarray, err_x: np.ndarray, info: np.ndarray, bad: np.ndarray,
                 bound: float | None, sampled: bool,
                 evaluate_input: Callable[[Any, float, np.ndarray], np.ndarray] | None = None
                 ) -> BaseException:
    """The exception the Python path raises for a status of a compiled kernel.

    Args:
        setup: The run's :class:`vsc.control._setup.CompiledSetup` (its ``n``).
        plant: The plant (its stiffness model words an unreachable pair).
        status: A code of :mod:`vsc.control._status` (or of the linearization).
        t: The time [s].
        h: The RK4 step [s] (for the loop's codes).
        x: The state ``(6n,)``.
        err_x: The state the kernel reported ``(6n,)`` (the feedforward's nominal one).
        info: The kernel's numbers ``(4,)``.
        bad: The failing joints or input entries ``(2n,)`` (0/1).
        bound: The loop's bound on max |x|, or None.
        sampled: Whether the run is in sampled mode.
        evaluate_input: ``(setup, t, x) -> u``, the law's output for ``NONFINITE_INPUT``
            (the compiled loop's; the other codes do not need it).
    """
    n = setup.n
    joints = np.flatnonzero(bad[:n])
    if status == DIVERGED:
        return rk4_failure(RK4_NONFINITE_STATE, t, x, h)
    if status == BOUND:
        return rk4_failure(RK4_BOUND, t, x, h, peak=float(info[0]), bound=bound)
    if status == NONFINITE_STAGE:
        return rk4_failure(RK4_NONFINITE_STAGE, t, x, h, detail="compiled backend")
    if status == SINGULAR_DECOUPLING:
        return _annotated(SingularDecouplingError(x, joints, _SINGULAR_REASON, t), t)
    if status == SINGULAR_STIFFNESS:
        return _annotated(SingularDecouplingError(x, joints, _STIFFNESS_REASON, t), t)
    if status == FEEDFORWARD_SINGULAR:
        return _annotated(SingularDecouplingError(err_x, joints, _FF_SINGULAR_REASON, t), t)
    if status == FEEDFORWARD_GAMMA:
        return _annotated(SingularDecouplingError(
            err_x, joints, _GAMMA_ZERO_REASON, t), t)
    if status == STIFFNESS_RANGE:
        return _annotated(StiffnessRangeError(int(info[0]), info[1], info[2], info[3],
                                              time=t), t)
    if status == UNREACHABLE:
        i, sigma, low, phi = int(info[0]), float(info[1]), float(info[2]), float(info[3])
        return _annotated(plant.stiffness.slots_error(i, sigma, low, phi), t)
    if status == SCHEDULE_RANGE:
        return ParameterError("t", t, f"a time in the law's gain schedule [{info[1]:.9g}, "
                              f"{info[2]:.9g}] s (grid step {info[3]:.3g} s; "
                              "prepare_run(..., t_final=...) designs the schedule of a run)")
    if status == NONFINITE_INPUT:  # mid-run: simulate checked the first output itself
        return nonfinite_input_error(t, x, evaluate_input(setup, t, x))
    raise AssertionError(f"unknown status {status} of the compiled loop")  # pragma: no cover
