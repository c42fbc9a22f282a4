"""The classical Runge–Kutta tableau, advance and the step a plant needs: shared by all loops.

It lives outside :mod:`vsc.simulation` so a controller that integrates its own model
between samples (:mod:`vsc.control.observer`) and the closed-loop analysis run exactly
the simulation's RK4, at the step a simulation of the model would take, without
importing the simulation package (which imports the controllers back).
:mod:`vsc.simulation.integrators` and :mod:`vsc.simulation.simulate` re-export the names.

The tableau is written once, in :func:`nb_rk4_stage` (the stage states) and
:func:`nb_rk4_combine` (the new state): the compiled loops call them inside numba
(:func:`vsc.model.nb_rk4_step`, the continuous loop of :mod:`vsc.simulation.compiled`),
and :func:`rk4_advance`, the Python loop's RK4 for any ``f(t, x)``, calls the same njit
functions from Python around its calls of ``f``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.exceptions import ParameterError, SimulationDivergedError

__all__ = ["RK4_BOUND", "RK4_NONFINITE_STAGE", "RK4_NONFINITE_STATE", "RK4_OK", "RK4_REASONS",
           "STEP_FACTOR", "Derivative", "default_time_step", "estimate_fastest_mode",
           "nb_over_bound", "nb_rk4_combine", "nb_rk4_stage", "rk4_advance", "rk4_failure"]

Derivative = Callable[[float, np.ndarray], np.ndarray]

#: Default RK4 step is ``STEP_FACTOR / ω_max`` (ω_max the fastest open-loop mode) [rad].
#: At ω h = 0.25 RK4 loses a fraction (ω h)⁶/72 ≈ 3.4e-6 of an undamped mode's energy per
#: step and its phase drifts by (ω h)⁵/120 ≈ 8e-6 rad per step; at ω h = 0.5 these are 64
#: and 32 times larger (≈ 7 % of the motor-mode energy lost in 0.05 s on the two-link arm).
STEP_FACTOR: float = 0.25


@njit(cache=True, error_model="numpy")
def nb_rk4_stage(x, h, m, k1, k2, k3, xt):  # pragma: no cover - compiled
    """The state of the classical RK4 stage after stage m + 1 into ``xt``.

    The one RK4 tableau of every loop (:func:`vsc.model.nb_rk4_step`, the continuous
    loop of :mod:`vsc.simulation.compiled`, which evaluates its law at every stage, and
    :func:`rk4_advance` from Python):
    m = 0: ``x + h/2 k1`` (k2's state), m = 1: ``x + h/2 k2`` (k3's), m = 2: ``x + h k3``
    (k4's), at the times t + h/2, t + h/2, t + h.

    Args:
        x: The step's start state ``(6n,)``.
        h: The step [s].
        m: The stage (0, 1 or 2).
        k1: The stage derivative at x ``(6n,)``.
        k2: The first half-step stage's ``(6n,)`` (read for m >= 1).
        k3: The second half-step stage's ``(6n,)`` (read for m = 2).
        xt: ``(6n,)``, written.

    Returns:
        Whether the stage state is finite.
    """
    if m == 0:
        c = 0.5 * h
        k = k1
    elif m == 1:
        c = 0.5 * h
        k = k2
    else:
        c = h
        k = k3
    for e in range(x.shape[0]):
        xt[e] = x[e] + c * k[e]
    for e in range(x.shape[0]):
        if not np.isfinite(xt[e]):
            return False
    return True


@njit(cache=True, error_model="numpy")
def nb_rk4_combine(x, h, k1, k2, k3, k4, xt):  # pragma: no cover - compiled
    """The RK4 step's new state ``x + h/6 (k1 + 2 k2 + 2 k3 + k4)`` into ``xt``.

    Returns:
        Whether it is finite.
    """
    sixth = h / 6.0
    for e in range(x.shape[0]):
        xt[e] = x[e] + sixth * (k1[e] + 2.0 * (k2[e] + k3[e]) + k4[e])
    for e in range(x.shape[0]):
        if not np.isfinite(xt[e]):
            return False
    return True


#: An RK4 step's result: taken; a stage state was not finite (the field was not
#: evaluated there); the new state is not finite; the new state is beyond the bound.
RK4_OK, RK4_NONFINITE_STAGE, RK4_NONFINITE_STATE, RK4_BOUND = 0, 1, 2, 3

#: Why an RK4 step stops a run, by its result: the one text of both loops (the Python
#: loop's :func:`rk4_advance` raises it, the compiled loops' status codes turn into it in
#: :func:`vsc.control._status_errors.kernel_error`); see :func:`rk4_failure`.
RK4_REASONS: dict[int, str] = {
    RK4_NONFINITE_STAGE: ("RK4 step of {h:.3g} s from here reached a non-finite "
                          "intermediate stage ({detail})"),
    RK4_NONFINITE_STATE: ("RK4 step of {h:.3g} s from here gave a non-finite state "
                          "(unstable closed loop, or the step is too large for the fastest "
                          "mode)"),
    RK4_BOUND: "RK4 step of {h:.3g} s from here gave max |x| = {peak:.6g} > bound {bound:.6g}",
}


def rk4_failure(result: int, t: float, x: np.ndarray, h: float, *, detail: str = "",
                peak: float = math.nan, bound: float = math.nan) -> SimulationDivergedError:
    """The error of an RK4 step that failed with ``result`` (:data:`RK4_REASONS`).

    Args:
        result: :data:`RK4_NONFINITE_STAGE`, :data:`RK4_NONFINITE_STATE` or
            :data:`RK4_BOUND`.
        t: The step's start time in [s] (the last good time).
        x: The step's start state (the last good state).
        h: The step in [s].
        detail: What the stage's evaluation said (``RK4_NONFINITE_STAGE``).
        peak: ``max |x|`` of the new state (``RK4_BOUND``; state units).
        bound: The bound it exceeded (``RK4_BOUND``; state units).

    Returns:
        The :class:`~vsc.exceptions.SimulationDivergedError` with that time and state.
    """
    return SimulationDivergedError(t, x, RK4_REASONS[result].format(
        h=h, detail=detail, peak=peak, bound=bound))


@njit(cache=True, error_model="numpy")
def nb_max_abs(x):  # pragma: no cover - compiled
    """``max |x|`` of a 1-D array (0 for an empty one; NaN entries are skipped)."""
    m = 0.0
    for v in x:
        if abs(v) > m:
            m = abs(v)
    return m


@njit(cache=True, error_model="numpy")
def nb_over_bound(x, bound, info):  # pragma: no cover - compiled
    """Whether ``max |x|`` exceeds ``bound`` (> 0; else no bound), which goes to info[0].

    The bound check of every loop: the compiled ones and :func:`rk4_advance`.
    """
    if bound > 0.0:
        m_abs = nb_max_abs(x)
        if m_abs > bound:
            info[0] = m_abs
            return True
    return False


def rk4_advance(f: Derivative, t: float, x: np.ndarray, h: float, steps: int,
                bound: float | None = None) -> np.ndarray:
    """Advance ``x`` by ``steps`` classical Runge–Kutta steps of size ``h``.

    The times of the steps are ``t + i h`` (computed, not accumulated). The stage states
    and the new state are :func:`nb_rk4_stage` and :func:`nb_rk4_combine`, the compiled
    loops' tableau (called from Python; ``f`` is called on every stage). After each step
    the new state must be finite (and, if ``bound`` is given, satisfy
    ``max |x| <= bound``).

    Args:
        f: The derivative ``f(t, x) -> dx/dt`` (an array of the state's shape, or one
            that broadcasts to it).
        t: Start time in [s].
        x: Start state, float, shape ``(m,)`` (not modified).
        h: Step in [s].
        steps: Number of steps, ``>= 1``.
        bound: Optional bound on ``max |x|`` (state units, > 0).

    Returns:
        The state at ``t + steps * h`` (float64, the shape of ``x``).

    Raises:
        ParameterError: If ``bound`` is given and not > 0.
        SimulationDivergedError: With the last good time and state, if a step produces a
            non-finite state or one beyond ``bound``, or ``f`` raises on a non-finite
            intermediate stage.
        Exception: Whatever ``f`` raises on finite stages propagates unchanged.
    """
    x = np.ascontiguousarray(x, dtype=float)
    shape = x.shape
    h = float(h)
    half = 0.5 * h
    if bound is not None and not bound > 0.0:
        raise ParameterError("bound", bound, "None or a state bound > 0")
    limit = -1.0 if bound is None else float(bound)  # nb_over_bound: <= 0 is no bound
    peak = np.zeros(1)
    for i in range(steps):
        ti = t + i * h
        flat = x.reshape(-1)
        ks: list[np.ndarray] = []
        finite = [bool(np.isfinite(flat).all())]  # the state of each evaluation of f
        stage = x
        try:
            for m, tm in enumerate((ti, ti + half, ti + half, ti + h)):
                if m > 0:  # k_(m+1)'s state from k_m: the tableau's row m − 1
                    xt = np.empty(flat.size)
                    finite.append(bool(nb_rk4_stage(flat, h, m - 1, ks[0], ks[-1],
                                                    ks[-1], xt)))
                    stage = xt.reshape(shape)
                ks.append(_stage_derivative(f(tm, stage), shape))
        except Exception as exc:
            # An error on a non-finite intermediate stage is divergence, not a bug of f.
            if not all(finite):
                raise rk4_failure(RK4_NONFINITE_STAGE, ti, x, h,
                                  detail=f"{type(exc).__name__}: {exc}") from exc
            raise
        new = np.empty(flat.size)
        if not nb_rk4_combine(flat, h, ks[0], ks[1], ks[2], ks[3], new):
            raise rk4_failure(RK4_NONFINITE_STATE, ti, x, h)
        if nb_over_bound(new, limit, peak):
            raise rk4_failure(RK4_BOUND, ti, x, h, peak=float(peak[0]), bound=bound)
        x = new.reshape(shape)
    return x


def _stage_derivative(k: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A stage derivative as the tableau's operand: flat, float64, C-contiguous, fresh.

    Raises:
        ValueError: If ``k`` does not broadcast to the state's ``shape``.
    """
    k = np.asarray(k, dtype=float)
    if k.shape != shape:
        k = np.broadcast_to(k, shape)
    return np.array(k, dtype=float, order="C").reshape(-1)


def estimate_fastest_mode(plant: Any, x0: np.ndarray) -> float:
    """Estimate the fastest natural rate ω_max of the open-loop elastic arm in [rad/s].

    Per joint, the motor–link pair with stiffness k, motor inertia c·B (c the stiffness
    model's ``inertia_factor``) and link inertia m oscillates at ω² = k (1/(cB) + 1/m);
    k is the largest of ``params.stiffness_max``, the model's ``stiffness_range`` upper end
    (where finite) and |σ(x0)|, and m is the smallest eigenvalue of the mass matrix at q0
    (when the plant has ``dynamics.mass_matrix``; otherwise 1/m is dropped). The real
    damping rates D_m/(cB) and D_l/m are included too.

    Args:
        plant: A ``VariableStiffnessArm`` (or any object with the same ``params``,
            ``stiffness`` and ``split``).
        x0: A state (6n), used for σ(x0) and M(q0).

    Returns:
        ω_max in [rad/s], or NaN if no finite stiffness bound is known.
    """
    n = plant.n
    state = plant.split(x0)
    params = plant.params
    factor = np.broadcast_to(np.asarray(getattr(plant.stiffness, "inertia_factor", 1.0),
                                        dtype=float), (n,))  # per joint on a mixed arm
    motor = factor * np.broadcast_to(np.asarray(params.motor_inertia, dtype=float), (n,))
    # a rigid joint has no spring (σ is NaN): no elastic mode, no motor apart from the link
    rigid = np.broadcast_to(np.asarray(getattr(plant, "rigid", False), dtype=bool), (n,))
    candidates = [np.where(rigid, 0.0, np.abs(np.asarray(
        plant.stiffness.joint_stiffness(state.q, state.theta, state.s), dtype=float)))]
    for bound in (getattr(params, "stiffness_max", None),
                  _range_high(plant.stiffness)):
        if bound is not None:
            bound = np.broadcast_to(np.asarray(bound, dtype=float), (n,))
            candidates.append(np.where(np.isfinite(bound) & ~rigid, bound, 0.0))
    k_max = np.max(np.vstack(candidates), axis=0)
    inv_link = 0.0
    mass_matrix = getattr(getattr(plant, "dynamics", None), "mass_matrix", None)
    if mass_matrix is not None:
        smallest = float(np.linalg.eigvalsh(np.asarray(mass_matrix(state.q))).min())
        if smallest > 0.0:
            inv_link = 1.0 / smallest
    rates = [np.sqrt(k_max * (1.0 / motor + inv_link))]
    rates.append(np.where(rigid, 0.0, np.abs(np.asarray(getattr(params, "motor_damping", 0.0),
                                                        dtype=float)) * factor / motor))
    rates.append(np.abs(np.asarray(getattr(plant, "link_friction",
                                           getattr(params, "link_damping", 0.0)), dtype=float))
                 * inv_link * np.ones(n))
    omega = float(max(np.max(r) for r in rates))
    return omega if math.isfinite(omega) and omega > 0.0 else math.nan


def default_time_step(plant: Any, x0: np.ndarray, interval: float) -> tuple[float, int]:
    """Choose the RK4 step for ``plant``: ``STEP_FACTOR / ω_max``, dividing ``interval``.

    ω_max comes from :func:`estimate_fastest_mode`. The step is shortened so that a whole
    number ``m`` of steps fits in ``interval`` (the sample period, or the control period
    in sampled mode). For the two-link arm with k = 400 N m/rad and B = 6.6e-5 kg m²,
    ω_max ≈ 2500 rad/s and the step is 1e-4 s (m = 10 per millisecond).

    Args:
        plant: The plant.
        x0: Initial state (6n).
        interval: The interval the step must divide in [s].

    Returns:
        ``(dt, m)``: the step in [s] and the number of steps per interval.

    Raises:
        ParameterError: If the plant gives no finite stiffness bound (pass ``dt``).
    """
    omega = estimate_fastest_mode(plant, x0)
    if not math.isfinite(omega):
        raise ParameterError("dt", None, "given explicitly: the plant has no finite "
                             "stiffness bound to estimate its fastest mode from")
    steps = max(1, math.ceil(interval * omega / STEP_FACTOR - 1e-9))
    return interval / steps, steps


def _range_high(stiffness: Any) -> np.ndarray | None:
    try:
        return np.asarray(stiffness.stiffness_range[1], dtype=float)
    except (AttributeError, TypeError, IndexError):
        return None
