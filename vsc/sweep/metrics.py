"""The metrics of one run of a study, computed from its :class:`vsc.simulation.Results`.

Every error is over all logged samples and all joints (``e = q − q_des``, ``k − k_des``):

- ``q_max`` [rad], ``k_max`` [N m/rad]: max |e| (:meth:`Results.max_error`).
- ``q_rms`` [rad], ``k_rms`` [N m/rad]: sqrt(mean(e²)).
- ``q_settled`` [rad], ``k_settled`` [N m/rad]: max |e| over the samples at t ≥ the settling
  time (default: half of the run's duration), NaN if no sample is that late.
- ``saturation``: the fraction of the run during which some actuator saturated
  (``meta["saturation_fraction"]``, :mod:`vsc.simulation.actuation`; 0 without limits,
  NaN for results that do not record it).
- ``wall_time`` [s]: the simulation loop (``meta["wall_time"]``, without compiling);
  ``run_time`` [s]: the whole run in the worker (build, simulate, metrics);
  ``cpu_time`` [s]: the CPU time of the worker process during the run (less than
  ``run_time`` when the machine is shared);
  ``compile_time`` [s]: numba compile or cache load paid by this run (the first run of a
  worker process, 0 afterwards).

``k_*`` are NaN for a constant-stiffness model (no stiffness reference).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["compute_metrics", "error_metrics"]


def _finite(err: np.ndarray) -> np.ndarray:
    return err[np.isfinite(err)]


def error_metrics(results: Any, settling_time: float | None = None) -> dict[str, float]:
    """Max, RMS and settled errors of q and k.

    Args:
        results: A :class:`vsc.simulation.Results`.
        settling_time: Start of the settled window [s] (absolute time), or None for
            ``t0 + duration / 2``.

    Returns:
        ``{"q_max", "q_rms", "q_settled", "k_max", "k_rms", "k_settled"}``.
    """
    t = np.asarray(results.t)
    if settling_time is None:
        settling_time = float(t[0]) + 0.5 * float(t[-1] - t[0])
    late = t >= settling_time - 1e-12
    biggest = results.max_error()
    out: dict[str, float] = {}
    for name, value, desired in (("q", results.q, results.q_des),
                                 ("k", results.k, results.k_des)):
        err = np.abs(np.asarray(value) - np.asarray(desired))
        every = _finite(err)
        settled = _finite(err[late])
        out[f"{name}_max"] = biggest[name]
        out[f"{name}_rms"] = float(np.sqrt(np.mean(every ** 2))) if every.size else math.nan
        out[f"{name}_settled"] = float(settled.max()) if settled.size else math.nan
    return out


def compute_metrics(results: Any, settling_time: float | None = None) -> dict[str, float]:
    """Every metric of :data:`vsc.sweep.METRICS` but ``run_time``, ``cpu_time`` (the caller's).

    Args:
        results: A :class:`vsc.simulation.Results`.
        settling_time: See :func:`error_metrics`.

    Returns:
        ``{metric: value}``.
    """
    out = error_metrics(results, settling_time)
    meta = results.meta if isinstance(results.meta, dict) else {}
    saturation = meta.get("saturation_fraction")
    out["saturation"] = float(saturation) if isinstance(saturation, (int, float)) else math.nan
    out["wall_time"] = float(meta["wall_time"]) if "wall_time" in meta else math.nan
    out["compile_time"] = float(meta.get("compile_time") or 0.0)
    return out
