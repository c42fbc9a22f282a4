"""The classical Runge–Kutta advance and the step a plant needs: shared by simulation and control.

It lives outside :mod:`vsc.simulation` so a controller that integrates its own model
between samples (:mod:`vsc.control.observer`) and the closed-loop analysis run exactly
the simulation's RK4, at the step a simulation of the model would take, without
importing the simulation package (which imports the controllers back).
:mod:`vsc.simulation.integrators` and :mod:`vsc.simulation.simulate` re-export the names.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from vsc.exceptions import ParameterError, SimulationDivergedError

__all__ = ["STEP_FACTOR", "Derivative", "default_time_step", "estimate_fastest_mode",
           "rk4_advance"]

Derivative = Callable[[float, np.ndarray], np.ndarray]

#: Default RK4 step is ``STEP_FACTOR / ω_max`` (ω_max the fastest open-loop mode) [rad].
#: At ω h = 0.25 RK4 loses a fraction (ω h)⁶/72 ≈ 3.4e-6 of an undamped mode's energy per
#: step and its phase drifts by (ω h)⁵/120 ≈ 8e-6 rad per step; at ω h = 0.5 these are 64
#: and 32 times larger (≈ 7 % of the motor-mode energy lost in 0.05 s on the two-link arm).
STEP_FACTOR: float = 0.25


def rk4_advance(f: Derivative, t: float, x: np.ndarray, h: float, steps: int,
                bound: float | None = None) -> np.ndarray:
    """Advance ``x`` by ``steps`` classical Runge–Kutta steps of size ``h``.

    The times of the steps are ``t + i h`` (computed, not accumulated). After each step the
    new state must be finite (and, if ``bound`` is given, satisfy ``max |x| <= bound``).

    Args:
        f: The derivative ``f(t, x) -> dx/dt``.
        t: Start time in [s].
        x: Start state, shape ``(m,)`` (not modified).
        h: Step in [s].
        steps: Number of steps, ``>= 1``.
        bound: Optional bound on ``max |x|`` (state units).

    Returns:
        The state at ``t + steps * h``.

    Raises:
        SimulationDivergedError: With the last good time and state, if a step produces a
            non-finite state or one beyond ``bound``, or ``f`` raises on a non-finite
            intermediate stage.
        Exception: Whatever ``f`` raises on finite stages propagates unchanged.
    """
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(steps):
        ti = t + i * h
        k1 = k2 = k3 = None
        try:
            k1 = f(ti, x)
            k2 = f(ti + half, x + half * k1)
            k3 = f(ti + half, x + half * k2)
            k4 = f(ti + h, x + h * k3)
        except Exception as exc:
            # An error on a non-finite intermediate stage is divergence, not a bug of f.
            stages = [x] + [x + c * k for c, k in ((half, k1), (half, k2), (h, k3))
                            if k is not None]
            if any(not np.isfinite(z).all() for z in stages):
                raise SimulationDivergedError(
                    ti, x, f"RK4 step of {h:.3g} s from here reached a non-finite "
                    f"intermediate stage ({type(exc).__name__}: {exc})") from exc
            raise
        x_new = x + sixth * (k1 + 2.0 * (k2 + k3) + k4)
        if not math.isfinite(x_new.sum()):
            raise SimulationDivergedError(
                ti, x, f"RK4 step of {h:.3g} s from here gave a non-finite state "
                "(unstable closed loop, or the step is too large for the fastest mode)")
        if bound is not None and np.abs(x_new).max() > bound:
            raise SimulationDivergedError(
                ti, x, f"RK4 step of {h:.3g} s from here gave max |x| = "
                f"{np.abs(x_new).max():.6g} > bound {bound:.6g}")
        x = x_new
    return x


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
