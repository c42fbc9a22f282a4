"""What a Dask worker does for one run of a study: build, simulate, measure, return a row.

:func:`execute_run` is the task a sweep submits. It never raises for a run that fails in
vsc's terms: a :class:`~vsc.exceptions.VscError` (divergence, a stiffness out of range, a
singular decoupling matrix, a scenario the robot cannot build) gives a row with
``diverged = True``, the time and the message; any other exception gives a row with
``status = "error"`` (a bug in vsc, reported by the sweep).

Compiled kernels are loaded once per worker process: numba's dispatchers are module-level
objects, so the first run of a process loads them from numba's disk cache (or compiles
them, the first time on a machine; the row's ``compile_time`` says how long) and every
later run in that process reuses them (``compile_time`` 0).
"""

from __future__ import annotations

import math
import os
import socket
import time
from typing import Any

from vsc._version import __version__
from vsc.exceptions import SimulationDivergedError, VscError
from vsc.scenario import Scenario, run_scenario
from vsc.sweep.metrics import compute_metrics

__all__ = ["compile_kernels", "execute_run", "failure_row", "worker_name"]

#: Runs done by this process (a module-level cache of the worker's state).
_STATE: dict[str, Any] = {"runs": 0}


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def failure_row(task: dict[str, Any], status: str, exc: BaseException | str,
                time_s: float = math.nan) -> dict[str, Any]:
    """The row of a run that did not finish.

    Args:
        task: The task (see :func:`execute_run`).
        status: ``"diverged"``, ``"failed"`` or ``"error"``.
        exc: The exception (or a message).
        time_s: Simulated time [s] at which it happened, if known.

    Returns:
        The row (metrics NaN).
    """
    message = (f"{type(exc).__name__}: {' '.join(str(exc).split())}"
               if isinstance(exc, BaseException) else str(exc))
    row = _row_base(task)
    row.update(status=status, diverged=status in ("diverged", "failed"),
               diverged_time=float(time_s) if time_s is not None else math.nan,
               error=message[:2000])
    return row


def _row_base(task: dict[str, Any]) -> dict[str, Any]:
    row = {"run_id": task["run_id"], "run": task["index"], "repeat": task["repeat"],
           "seed": task["seed"], **task["columns"], "controller": task.get("controller"),
           "status": "ok", "diverged": False, "diverged_time": math.nan, "error": None,
           "worker": worker_name(), "vsc_version": task.get("vsc_version", __version__)}
    return row


def compile_kernels(task: dict[str, Any]) -> bool:
    """Run a few steps of a task's scenario, so that numba compiles (or loads) its kernels.

    The simulated time is cut to ``max(0.01 s, 10 control or sample periods)`` (at most
    the run's own duration): the same functions run, so the same kernels are compiled
    and written to numba's disk cache, where every later process finds them.

    Args:
        task: A task (see :func:`execute_run`).

    Returns:
        Whether the short run finished; a run that fails here is left to the worker,
        which reports it as its row.
    """
    data = dict(task["scenario"])
    simulation = dict(data.get("simulation", {}))
    periods = [simulation.get(k) for k in ("control_period", "sample_period", "dt")]
    longest = max([p for p in periods if isinstance(p, (int, float))] + [0.0])
    duration = simulation.get("duration")
    if isinstance(duration, (int, float)):
        simulation["duration"] = min(float(duration), max(0.01, 10.0 * longest))
    data["simulation"] = simulation
    try:
        run_scenario(Scenario.from_dict(data, task.get("scenario_path")))
    except Exception:  # noqa: BLE001 - the worker runs it again and reports the failure
        return False
    return True


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Run one scenario of a study and return its row.

    Args:
        task: ``{"run_id", "index", "repeat", "seed", "columns" (axis column values),
            "controller", "scenario" (the scenario table), "scenario_path" (the base
            scenario file, for relative paths; or None), "settling_time" ([s] or None),
            "vsc_version" (of the sweep; the row's ``vsc_version``)}``.

    Returns:
        The row: the task's identifiers and columns, ``status`` (``"ok"``,
        ``"diverged"`` (:class:`~vsc.exceptions.SimulationDivergedError`), ``"failed"``
        (another :class:`~vsc.exceptions.VscError`) or ``"error"``), ``diverged``,
        ``diverged_time`` [s], ``error``, ``worker``, ``vsc_version`` and the metrics of
        :mod:`vsc.sweep.metrics`.
    """
    start = time.perf_counter()
    cpu = time.process_time()
    _STATE["runs"] += 1
    try:
        scenario = Scenario.from_dict(task["scenario"], task.get("scenario_path"))
        results = run_scenario(scenario)
    except SimulationDivergedError as exc:
        row = failure_row(task, "diverged", exc, exc.time)
    except VscError as exc:
        row = failure_row(task, "failed", exc, getattr(exc, "time", None))
    except Exception as exc:  # a bug: still a row, the sweep reports it
        row = failure_row(task, "error", exc)
    else:
        row = _row_base(task)
        row.update(compute_metrics(results, task.get("settling_time")))
    row["run_time"] = time.perf_counter() - start
    row["cpu_time"] = time.process_time() - cpu
    return row
