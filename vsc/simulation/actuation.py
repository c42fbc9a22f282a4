"""What the motors can do: torque and stiffness-input limits, and the saturation of u.

The plant takes the input ``u = [τ, u_k]`` clipped to ``|τ_i| <= torque_max_i`` [N m] and
``|u_k,i| <= stiffness_input_max_i`` (in the units of u_k); ``inf`` is unlimited. The
limits default to the VSA file's optional keys ``torque_max`` / ``stiffness_input_max``
(:class:`vsc.model.VsaParameters`) and a scenario's ``[actuation]`` table overrides them.

The law is written once, :func:`clip_input`, and applied where the plant takes u: by
:func:`saturate` in the Python loop of :mod:`vsc.simulation.simulate`, and in the
compiled loop as :data:`vsc.simulation._nb_control.nb_saturate` (the same function under
numba, next to ``nb_plant``). Continuous mode
clips at every RK4 stage; sampled mode clips the held input once per control period. The
results log the applied τ and u_k and, per sample and joint, whether the law's output was
beyond its limit (``tau_saturated``, ``u_k_saturated``): in sampled mode the held input's
flags, in continuous mode whether it was clipped at the sample or at any integrator stage
of the interval after it (stage states of a fast closed loop can saturate while the
sample instants do not; with the scipy integrators only the sample instants count);
``meta["actuation"]`` (:func:`saturation_summary`) has the limits and the time each joint
spent saturated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsc import _numba_cache  # noqa: F401 - vsc's numba cache locator, before any @njit
from vsc.exceptions import ParameterError

__all__ = ["ActuationLimits", "actuation_limits", "saturate", "saturation_summary"]


@dataclass(frozen=True)
class ActuationLimits:
    """The actuators' limits of one run, one value per joint (inf: unlimited).

    Attributes:
        torque_max: Motor torque limit ``(n,)`` in [N m], > 0.
        stiffness_input_max: Stiffness-input limit ``(n,)`` (units of u_k), > 0.
    """

    torque_max: np.ndarray
    stiffness_input_max: np.ndarray

    @property
    def u_max(self) -> np.ndarray:
        """The limits of ``u = [τ, u_k]`` as one ``(2n,)`` array."""
        return np.concatenate([self.torque_max, self.stiffness_input_max])

    @property
    def limited(self) -> bool:
        """Whether any limit is finite."""
        return bool(np.isfinite(self.u_max).any())

    def describe(self) -> dict[str, Any]:
        """The limits as JSON-able lists (None for an unlimited joint)."""
        return {name: [None if math.isinf(v) else float(v) for v in getattr(self, name)]
                for name in ("torque_max", "stiffness_input_max")}


def _limit(name: str, value: Any, n: int) -> np.ndarray:
    if value is None:
        return np.full(n, np.inf)
    if isinstance(value, (bool, str)):
        raise ParameterError(name, value, f"a number > 0 or a list of {n} (inf: unlimited)")
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, value, f"a number > 0 or a list of {n} numbers > 0 "
                             "(inf: unlimited)") from exc
    if not np.all((arr > 0.0) & ~np.isnan(arr)):
        raise ParameterError(name, arr.tolist(), "> 0 for every joint (inf: unlimited)")
    return arr


def actuation_limits(plant: Any, torque_max: Any = None,
                     stiffness_input_max: Any = None) -> ActuationLimits:
    """The limits of a run: the given ones, else the plant's VSA parameters', else none.

    Args:
        plant: The simulated plant (its ``params.torque_max`` and
            ``params.stiffness_input_max`` are the defaults).
        torque_max: A number or ``(n,)`` list in [N m] (> 0, inf: unlimited), or None.
        stiffness_input_max: Likewise for |u_k| (units of u_k), or None.

    Returns:
        The limits, ``(n,)`` each.

    Raises:
        ParameterError: If a limit is not a positive number (or list of n) or inf.
    """
    n = int(plant.n)
    params = getattr(plant, "params", None)
    if torque_max is None:
        torque_max = getattr(params, "torque_max", None)
    if stiffness_input_max is None:
        stiffness_input_max = getattr(params, "stiffness_input_max", None)
    return ActuationLimits(_limit("torque_max", torque_max, n),
                           _limit("stiffness_input_max", stiffness_input_max, n))


def clip_input(u, u_max, saturated):  # pragma: no cover - njit too
    """The saturation law, in place: u ← clip(u, −u_max, u_max), ``saturated`` ← |u| > u_max.

    Written once: the Python loop runs it as it is (:func:`saturate`), the compiled loops
    as ``vsc.simulation._nb_control.nb_saturate`` (the same function under numba).

    Args:
        u: The law's output ``(2n,)`` ``[τ, u_k]``, overwritten by the applied input.
        u_max: The limits ``(2n,)`` [N m; units of u_k] (inf: unlimited).
        saturated: ``(2n,)`` bool, written: whether each entry was beyond its limit.
    """
    for i in range(u.shape[0]):
        limit = u_max[i]
        if u[i] > limit:
            u[i] = limit
            saturated[i] = True
        elif u[i] < -limit:
            u[i] = -limit
            saturated[i] = True
        else:
            saturated[i] = False


def saturate(u: np.ndarray, u_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The applied input clip(u, −u_max, u_max) and where u was beyond its limit.

    Args:
        u: The law's output ``(2n,)`` ``[τ, u_k]`` (not changed).
        u_max: The limits ``(2n,)`` (:attr:`ActuationLimits.u_max`, inf: unlimited).

    Returns:
        ``(applied, saturated)``: the clipped input ``(2n,)`` (a new array) and a bool
        ``(2n,)`` mask of the entries with ``|u| > u_max`` (:func:`clip_input`).
    """
    applied = np.array(u, dtype=float)
    saturated = np.zeros(applied.shape, dtype=bool)
    clip_input(applied, np.asarray(u_max, dtype=float), saturated)
    return applied, saturated


def saturation_summary(t: np.ndarray, tau_saturated: np.ndarray,
                       u_k_saturated: np.ndarray, limits: ActuationLimits) -> dict[str, Any]:
    """``meta["actuation"]``: the limits and how long each joint saturated.

    A sample's flag counts for the interval to the next sample (``t[i+1] − t[i]``; the
    last sample's for none), so in sampled mode with ``sample_period = control_period``
    the times are those of the held inputs beyond their limits.

    Args:
        t: Sample times ``(N,)`` in [s].
        tau_saturated: ``(N, n)`` bool flags of τ.
        u_k_saturated: ``(N, n)`` bool flags of u_k.
        limits: The run's limits.

    Returns:
        ``{"torque_max", "stiffness_input_max"`` (lists, None = unlimited),
        ``"tau_saturated_time"``, ``"u_k_saturated_time"`` [s] and
        ``"tau_saturated_percent"``, ``"u_k_saturated_percent"`` [%] per joint,
        ``"saturation_fraction"``: the fraction of the run during which some actuator
        saturated}``.
    """
    out = limits.describe()
    weights = np.diff(np.asarray(t, dtype=float))
    duration = float(t[-1] - t[0])
    for name, flags in (("tau", tau_saturated), ("u_k", u_k_saturated)):
        seconds = np.asarray(flags[:-1], dtype=float).T @ weights
        out[f"{name}_saturated_time"] = seconds.tolist()
        out[f"{name}_saturated_percent"] = (
            (100.0 * seconds / duration).tolist() if duration > 0.0 else [0.0] * seconds.size)
    some = np.asarray(tau_saturated[:-1] | u_k_saturated[:-1], dtype=bool).any(axis=1)
    out["saturation_fraction"] = (float(some.astype(float) @ weights / duration)
                                  if duration > 0.0 else 0.0)
    return out
